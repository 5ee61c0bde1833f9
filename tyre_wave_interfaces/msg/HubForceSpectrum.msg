# Vertical force transmitted to the hub; header copied from the input spectrum.
#
# Sign: positive towards the hub (the direction of a positive contact-patch
# displacement). Units: newtons, complex amplitude at each frequency, time
# convention exp(+j*omega*t). All arrays have the length of frequencies_hz.
# total_n = contact_patch_n + free_belt_n + free_acoustic_n + forced_acoustic_n
#           + circumferential_n
# (paper Eq. 49, with the forced acoustic wave of Appendix A.2 kept separate).
# circumferential_n is the side-wall circumferential term of Eq. (50), which the
# paper drops: all zeros unless the node's coupling.include_circumferential_term
# parameter is true.
std_msgs/Header header
float64[] frequencies_hz
ComplexSpectrum total_n
ComplexSpectrum contact_patch_n
ComplexSpectrum free_belt_n
ComplexSpectrum free_acoustic_n
ComplexSpectrum forced_acoustic_n
ComplexSpectrum circumferential_n
