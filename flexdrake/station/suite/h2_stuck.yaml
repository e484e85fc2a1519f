# (h) Sensor faults in mid-contact, 2 of 3: a stuck bridge, then the load changes.
description: >
  Pressing 10 N, station 1's bending bridge (ε_z) freezes at 3 s (it repeats its last reading: a hung acquisition
  channel); at 3.5 s the setpoint steps to 15 N and back to 10 N at 5 s. A frozen channel is invisible while the
  load is steady; once the load changes its reading no longer fits the others' and the consistency test flags the
  samples. The estimate must never be wrong while it says `valid` = 1; the controller must keep the contact.
task: ramp_step
thresholds:
  estimate_vs_true_max_while_valid_N: {max: 0.5}
  contact_losses: {max: 0}
  force_max_error_N: {max: 1.5}
limits:
  estimate_vs_true_rms_N: >
    the paper's four stations at the second-order fit have one redundant equation per component: a stuck channel
    is detected (the samples are flagged invalid, and the estimate held) but not identified, so no re-fit is
    possible (docs/math.md section 3.7); a fifth station, or a lower order, would let the estimator drop it
  force_rms_error_N: >
    while the estimate is invalid the reference controller holds the joints and presses open loop on its frozen
    force integral (its documented fault behaviour): the 15 N step is followed by the open-loop press only
scenario:
  name: h2_stuck
  gauges:
    white_noise_stddev: [1.0e-6]
    stuck_channels: [{channel: 5, start_time: 3.0}]
  extra: {press_ramp: 1.0, step_force: 15.0, hold_time: 1.5}
