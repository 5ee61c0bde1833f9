# Radial belt displacement at the centre of the contact patch, positive into the tyre.
#
# header.stamp: time the spectrum refers to (spectrum_estimator_node: the first sample of the
#   newest segment, i.e. the start of its analysis window and the phase reference of displacement_m;
#   a tyre_wave_node copies it unchanged into its HubForceSpectrum).
# header.frame_id: the wheel, for example "front_left".
# frequencies_hz: analysis frequencies in Hz, each 0 or from 1e-6 to 1e6, any order.
# displacement_m: complex displacement amplitude in metres at each frequency
#   (same length as frequencies_hz), time convention exp(+j*omega*t).
std_msgs/Header header
float64[] frequencies_hz
ComplexSpectrum displacement_m
