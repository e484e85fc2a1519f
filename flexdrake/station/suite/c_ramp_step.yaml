# (c) A fast force ramp onto the table, then steps of the setpoint.
description: >
  From 4 mm above the table the press force ramps to 10 N in 0.1 s (force control drives the probe onto the
  surface), then steps to 15 N and back to 10 N. Scores the phantom force before contact, the estimate in the
  0.5 s after the impact, and the tracking of the steps.
task: ramp_step
thresholds:
  precontact_phantom_max_N: {max: 0.5}
  after_contact_estimate_rms_N: {max: 0.3}
  force_rms_error_N: {max: 0.5}
  estimate_vs_true_rms_N: {max: 0.3}
  contact_losses: {max: 0}
scenario:
  name: c_ramp_step
  extra: {press_ramp: 0.1, step_force: 15.0, hold_time: 1.5}
