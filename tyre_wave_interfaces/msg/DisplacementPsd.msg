# One-sided power spectral density of the radial belt displacement at the
# centre of the contact patch (positive into the tyre), for example a Welch
# estimate of DisplacementSamples or an ISO 8608 road at a speed.
#
# header.stamp: time the estimate refers to (spectrum_estimator_node: the first
#   sample of the newest segment, as the DisplacementSpectrum it publishes with it).
# header.frame_id: the wheel, for example "front_left".
# frequencies_hz: frequencies in Hz, each 0 or from 1e-6 to 1e6, any order.
# psd_m2_per_hz: one-sided PSD in m^2/Hz (same length as frequencies_hz), finite
#   and >= 0; the mean square in a band is the sum of psd * bin width over it.
# averages: number of segments averaged (0 if not an estimate, e.g. a road model).
# window: the window applied to each segment ("hann", ...; "" if none applies).
std_msgs/Header header
float64[] frequencies_hz
float64[] psd_m2_per_hz
uint32 averages
string window
