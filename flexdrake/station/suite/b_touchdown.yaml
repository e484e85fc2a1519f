# (b) Touchdown at speed: a position-targeted approach, then force control.
description: >
  The probe is driven straight down at 5 cm/s in position control to where the controller believes it touches
  the table, then force control takes over at 10 N at once. A controller that does not see the link's 2.5 mm sag
  (the rigid-link baseline) hits early, at speed, and keeps pushing in position control. A bounce is a separation
  of 8 ms or more; the probe's own rebound at impact (a few ms, restitution ~0.8 at 5 cm/s, whatever the arm
  does) is reported apart as impact_rebounds.
task: touchdown
thresholds:
  impact_overshoot_N: {max: 10.0}
  bounces: {max: 0}
  contact_losses: {max: 0}
  settling_time_s: {max: 1.0}
  force_rms_error_N: {max: 0.5}
  estimate_vs_true_rms_N: {max: 0.3}
scenario:
  name: b_touchdown
  extra: {touchdown_speed: 0.05, touchdown_height: 0.02, hold_time: 2.5}
