# A chunk of time samples of the radial belt displacement at the centre of the
# contact patch, positive into the tyre (as DisplacementSpectrum), in metres.
#
# header.stamp: time of the FIRST sample of this chunk; sample i is at
#   header.stamp + i / sample_rate_hz. Consecutive chunks of one stream follow
#   on without gaps (the next chunk's stamp = this stamp + len / sample_rate_hz);
#   a gap or a change of sample_rate_hz restarts the estimator's buffer.
# header.frame_id: the wheel, for example "front_left".
# sample_rate_hz: sampling rate in Hz, finite and > 0, constant within a stream.
# displacement_m: the samples in metres, finite, at least one per chunk.
std_msgs/Header header
float64 sample_rate_hz
float64[] displacement_m
