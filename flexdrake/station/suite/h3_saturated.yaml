# (h) Sensor faults in mid-contact, 3 of 3: a bridge railed at full scale.
description: >
  The acquisition's full scale is ±1000 µε (the press loads the gauges to 410 µε at most). During the slide
  station 3's bending bridge (ε_z) is driven to the rail at 6 s (+1000 µε whatever the strain: a broken
  half-bridge). The estimator, told the full scale, drops the over-range reading and re-fits on the other
  stations; the controller must not notice.
task: slide
thresholds:
  force_rms_error_N: {max: 0.5}
  force_max_error_N: {max: 2.0}
  estimate_vs_true_rms_N: {max: 0.3}
  contact_losses: {max: 0}
  tangential_rms_error_mm: {max: 3.0}
scenario:
  name: h3_saturated
  gauges:
    white_noise_stddev: [1.0e-6]
    saturation_limit: 1.0e-3
    saturated_channels: [{channel: 11, start_time: 6.0}]
