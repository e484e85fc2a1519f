# (h) Sensor faults in mid-contact, 1 of 3: a dead bridge, then an acquisition dropout.
description: >
  During the slide station 2's bending bridge (ε_z, the one that carries the press) dies at 6 s (reads NaN: a
  broken wire), and at 8 s the acquisition drops out for 50 ms (every channel NaN). The estimator re-fits without
  the dead station and flags the dropout's samples `valid` = 0; the controller must keep the contact through both.
task: slide
thresholds:
  force_rms_error_N: {max: 0.5}
  force_max_error_N: {max: 2.0}
  estimate_vs_true_rms_N: {max: 0.3}
  contact_losses: {max: 0}
  tangential_rms_error_mm: {max: 3.0}
scenario:
  name: h1_dead_and_dropout
  gauges:
    white_noise_stddev: [1.0e-6]
    dead_channels: [{channel: 8, start_time: 6.0}]
    dropouts: [{start_time: 8.0, end_time: 8.05}]
