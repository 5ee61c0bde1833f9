# Vertical force transmitted to the hub; header copied from the input spectrum.
#
# Sign: positive towards the hub (the direction of a positive contact-patch
# displacement). Units: newtons, complex amplitude at each frequency, time
# convention exp(+j*omega*t). All arrays have the length of frequencies_hz.
# Every value is finite: a spectrum whose force would overflow or be undefined
# is refused by the node (no message), never published as inf or NaN.
#
# contact_patch_n   side-walls under the contact patch, F_ct (paper Eq. 49).
# free_belt_n       radial side-wall term of the free belt, F_b (Eqs. 50, 53, 55).
# free_acoustic_n   free acoustic wave in the cavity, F_a (Appendix A.19).
# forced_acoustic_n the K_a part of (2 K_r + K_a) in Eq. (50), the acoustic
#                   wave forced by the belt (Appendix A.23), kept separate.
# circumferential_n circumferential side-wall term of Eq. (50), which the paper
#                   drops: this term when the node's parameter
#                   coupling.include_circumferential_term is true, and all
#                   zeros when it is false (the default).
# total_n           exactly the sum of the five fields above, added in this
#                   order: contact_patch_n + free_belt_n + free_acoustic_n
#                   + forced_acoustic_n + circumferential_n (paper Eq. 49).
std_msgs/Header header
float64[] frequencies_hz
ComplexSpectrum total_n
ComplexSpectrum contact_patch_n
ComplexSpectrum free_belt_n
ComplexSpectrum free_acoustic_n
ComplexSpectrum forced_acoustic_n
ComplexSpectrum circumferential_n
