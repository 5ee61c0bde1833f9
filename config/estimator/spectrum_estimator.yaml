# spectrum_estimator_node settings (ROS 2 params YAML). Keyed "/**/spectrum_estimator_node" so that it
# reaches the estimator in any namespace (one per wheel) and never a tyre_wave_node, which refuses
# parameters it does not know.  Ranges: `spectrum_estimator_node --ros-args -p segment_length:=...`
# refuses a bad value with one line; docs/signal.md lists them.
/**/spectrum_estimator_node:
  ros__parameters:
    segment_length: 4096        # samples per Welch segment; bin spacing = sample_rate_hz / segment_length
    overlap: 0.5                # fraction of a segment shared with the next
    averages: 8                 # segments per PSD estimate
    hop: 2048                   # samples between two estimates
    window: hann                # hann, hamming, blackman, blackmanharris, nuttall, flattop, boxcar, bartlett
    detrend: constant           # constant, linear, none
    gap_tolerance_samples: 0.5  # stamp mismatch (sample periods) still continuous
