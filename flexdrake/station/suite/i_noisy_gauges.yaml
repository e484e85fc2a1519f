# (i) Noisy and misaligned gauges.
description: >
  The main slide with harsher bridges: 3 µε white noise (3× the default), every station's bending pair turned by
  1°, a 2 µε offset on the bending channels, a ±0.5 % gauge-factor error.
task: slide
thresholds:
  force_rms_error_N: {max: 0.8}
  force_max_error_N: {max: 3.0}
  estimate_vs_true_rms_N: {max: 0.6}
  contact_losses: {max: 0}
  tangential_rms_error_mm: {max: 4.0}
scenario:
  name: i_noisy_gauges
  gauges:
    white_noise_stddev: [3.0e-6]
    bending_misalignment: 0.017453292519943295
    bias: [0.0, 2.0e-6, 2.0e-6]
    gain_error: [0.005, -0.005, 0.005]
  estimator: {order: second, selfweight: model, sample_period: 0.002, axial_force_prior: 5.0, strain_noise: 3.0e-6}
  extra: {slide_distance: 0.20}
