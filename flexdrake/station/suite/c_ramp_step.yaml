# (c) A fast force ramp onto the table, then steps of the setpoint.
description: >
  From 4 mm above the table the press force ramps to 10 N in 0.1 s (force control drives the probe onto the
  surface at ~0.3 m/s), then steps to 15 N and back to 10 N. Scores the phantom force before contact, the estimate
  after the impact, and the tracking of the steps. The fast approach needs the estimator's dynamic terms: the clamp's
  motion from the IMU and the modal (ringing-link) observer.
task: ramp_step
thresholds:
  precontact_phantom_max_N: {max: 0.5}
  after_impact_estimate_rms_N: {max: 0.3}
  force_rms_error_N: {max: 0.5}
  estimate_vs_true_rms_N: {max: 0.3}
  contact_losses: {max: 0}
limits:
  after_contact_estimate_rms_N: >
    the impact is a 13 N spike of ~1 ms, then ~5 N; the gauges see a change of the tip force only as the link
    responds (their first response is reversed), so no causal estimator can follow the window's first samples: an
    exact estimate two gauge samples (4 ms) late scores 0.9 N RMS over the 0.5 s on the suite's 4 ms log samples
    (0.54 N on 1 ms samples, docs/math.md section 3.9); the modal observer is at that floor. Scored instead from 20 ms after contact on
    (after_impact_estimate_rms_N); a slower approach would lower it, 1 kHz gauges do not (0.64-0.87 N RMS: the
    link's reversed response lasts ~8 ms, docs/math.md section 3.9)
scenario:
  name: c_ramp_step
  estimator: {order: second, selfweight: model, sample_period: 0.002, axial_force_prior: 5.0, strain_noise: 1.0e-6,
              inertia: imu, dynamics: modal}
  imu: {accelerometer_sampling: instant}  # the modal observer's IMU chain: Drake's Accelerometer, at instants
  extra: {press_ramp: 0.1, step_force: 15.0, hold_time: 1.5}
