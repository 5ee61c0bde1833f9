# One-sided PSD of the vertical hub force for a displacement PSD
# (DisplacementPsd); header and frequencies_hz copied from that input.
#
# Units N^2/Hz; all arrays have the length of frequencies_hz. Each
# <component>_n2_per_hz = |H_component|^2 * psd_m2_per_hz, with H_component the
# transfer (N/m) of the HubForceSpectrum component of the same name
# (total_n -> total_n2_per_hz, contact_patch_n -> contact_patch_n2_per_hz, ...).
# The components' PSDs do NOT add up to total_n2_per_hz: the PSD of a sum
# has cross terms 2 Re(H_a conj(H_b)) S_xx that no single component holds.
# circumferential_n2_per_hz is the PSD of the side-wall circumferential term of
# Eq. (50), which the paper drops; it is part of total_n2_per_hz only if the
# node's coupling.include_circumferential_term parameter is true.
# total_level_db = 10 log10(total_n2_per_hz / 1 N^2/Hz), for plotting tools;
#   -inf where the total is 0.
# total_level_db_lower, total_level_db_upper (added fields): the uncertainty band of
#   total_level_db at the two-sided confidence band_confidence, by the delta method on
#   the fitted covariance; empty (and band_confidence 0) unless the node's
#   uncertainty.file parameter is set (docs/uncertainty.md).
std_msgs/Header header
float64[] frequencies_hz
float64[] total_n2_per_hz
float64[] contact_patch_n2_per_hz
float64[] free_belt_n2_per_hz
float64[] free_acoustic_n2_per_hz
float64[] forced_acoustic_n2_per_hz
float64[] circumferential_n2_per_hz
float64[] total_level_db
float64[] total_level_db_lower
float64[] total_level_db_upper
float64 band_confidence
