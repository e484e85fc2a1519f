# (h) Sensor faults in mid-contact: a dead bridge, a stuck bridge, an acquisition dropout.
description: >
  During the slide station 2's ε_y bridge dies (reads NaN) at 6.5 s, station 0's ε_z bridge freezes at 8 s, and
  the acquisition drops out for 50 ms at 9.5 s. The estimator must re-fit without the failed channels or say
  `valid` = 0; the controller must keep the contact through all three.
task: slide
thresholds:
  force_rms_error_N: {max: 0.6}
  force_max_error_N: {max: 3.0}
  estimate_vs_true_rms_N: {max: 0.5}
  contact_losses: {max: 0}
  tangential_rms_error_mm: {max: 4.0}
scenario:
  name: h_sensor_faults
  gauges:
    white_noise_stddev: [1.0e-6]
    dead_channels: [{channel: 7, start_time: 6.5}]
    stuck_channels: [{channel: 2, start_time: 8.0}]
  extra: {slide_distance: 0.30}
