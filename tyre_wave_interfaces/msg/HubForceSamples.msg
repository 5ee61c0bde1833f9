# Vertical force transmitted to the hub, as time samples: one message per
# DisplacementSamples chunk, header copied from that chunk (header.stamp is the
# time of the FIRST sample; sample i is at header.stamp + i / sample_rate_hz).
#
# Sign: positive towards the hub (as HubForceSpectrum). Units: newtons. All
# arrays have the length of the input chunk's displacement_m. The components are
# those of HubForceSpectrum (see there), computed by the node's streaming filter
# of the tyre's causal twin (docs/time_domain.md), state kept from one chunk to
# the next of a stream; total_n is exactly the sum of the five component fields,
# added in this order: contact_patch_n + free_belt_n + free_acoustic_n
# + forced_acoustic_n + circumferential_n.
# sample_rate_hz: copied from the input chunk, Hz.
std_msgs/Header header
float64 sample_rate_hz
float64[] total_n
float64[] contact_patch_n
float64[] free_belt_n
float64[] free_acoustic_n
float64[] forced_acoustic_n
float64[] circumferential_n
