# (g) A large reorientation of the arm while in contact.
description: >
  Pressing 10 N, the task frame turns 20° about the press axis in 4 s with its origin kept: the arm swings the
  1.5 m link round the contact point (the base joint turns 13°, the wrist 16°), the tip staying on the spot.
  The estimate's composition with the moving arm, and the controller's, are on trial.
task: pivot
thresholds:
  force_rms_error_N: {max: 0.6}
  force_max_error_N: {max: 2.5}
  estimate_vs_true_rms_N: {max: 0.4}
  contact_losses: {max: 0}
  tangential_rms_error_mm: {max: 5.0}
scenario:
  name: g_pivot
  extra: {pivot_deg: 20.0, pivot_time: 4.0}
