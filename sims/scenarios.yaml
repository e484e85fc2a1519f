# Named scenarios for the sims. Each is layered over the script's embedded default scenario:
#   ./run python sims/static_load.py --scenario sims/scenarios.yaml --scenario-name static_load_misaligned
#   ./run python sims/arm_motion.py  --scenario sims/scenarios.yaml --scenario-name arm_motion
# Fields: flexdrake.scenario.Scenario; simulation-specific `extra` keys are documented in each script.

# The paper's static test (Fig. 4, Tables 1-3): two weights hung in turn, 1 µε white gauge noise.
static_load: &static_load
  name: static_load
  random_seed: 11
  simulation_duration: 10.5
  arm:
    # The wrist is turned (q5 ≈ 0.67 rad) so that the 2.273 kg weight's bending moment is carried by the
    # shoulder and elbow rather than by the 28 N·m wrist 1; {C0} x is world −x, {C0} y is world z (up).
    initial_flange_pose: {translation: [-0.4216, 0.1918, 0.45], rotation: !Rpy {deg: [90, 0, -90]}}
    q0: [-0.9, -1.666, 1.757, -0.092, 0.67, 0.0]
  link: {file: "package://flexdrake/links/paper_link.yaml", probe_radius: null}
  gauges:
    white_noise_stddev: [1.0e-6]
  estimator: {order: second, selfweight: model, sample_period: 0.001, axial_force_prior: null, inertia: none}
  loads:
    - {mass: 1.357, start: 2.0, end: 5.5, ramp: 0.3}
    - {mass: 2.273, start: 7.0, end: 10.5, ramp: 0.3}
  extra: {settle_time: 1.5, tare_time: 0.5, kp: 2500.0, kd: 100.0, ki: 20000.0}

# The same with imperfect bridges: every station's bending pair turned by 1° and a 2 µε offset on the bending
# channels (the paper's Fig. 5 p_z and θ_y suggest about 1° of misalignment, docs/math.md section 4 item 11).
static_load_misaligned:
  <<: *static_load
  name: static_load_misaligned
  gauges:
    white_noise_stddev: [1.0e-6]
    bending_misalignment: 0.017453292519943295
    bias: [0.0, 2.0e-6, 2.0e-6]

# All six joints through four waypoints (C², rest to rest), the link bending under its inertial loads.
arm_motion: &arm_motion
  name: arm_motion
  random_seed: 5
  simulation_duration: 5.5
  arm:
    initial_flange_pose: {translation: [-0.45, -0.133, 0.45], rotation: !Rpy {deg: [90, 0, -90]}}
    q0: [0.0, -1.57, 1.57, 0.0, 1.57, 0.0]
  link: {file: "package://flexdrake/links/paper_link.yaml", probe_radius: null}
  gauges:
    white_noise_stddev: [1.0e-6]
  estimator: {order: second, selfweight: model, sample_period: 0.001, axial_force_prior: 5.0}
  extra: {motion_start: 0.5, segment_time: 0.8, motion_scale: 1.0, kp: 2500.0, kd: 100.0, ki: 20000.0}

# The motion cases of issue 12 (nothing touches the tip: the estimated wrench is phantom; summary.json reports it).
# arm_motion's default clamp motion is the IMU (`inertia: imu`); add `estimator: {..., inertia: none}` (or joints) to
# compare. benchmarks/bench_dynamic_wrench.py runs each with none, joints and imu.
# At rest: the same arm, not moving (the gauges' noise floor).
arm_motion_rest:
  <<: *arm_motion
  name: arm_motion_rest
  simulation_duration: 3.0
  extra: {motion_start: 0.5, segment_time: 0.8, motion_scale: 0.0, kp: 2500.0, kd: 100.0, ki: 20000.0}

# Faster waypoints: 0.566 s per segment, twice the shipped peak joint acceleration (21 rad/s² against 10.5).
arm_motion_fast:
  <<: *arm_motion
  name: arm_motion_fast
  extra: {motion_start: 0.5, segment_time: 0.566, motion_scale: 1.0, kp: 2500.0, kd: 100.0, ki: 20000.0}

# The base joint alone swings 90° rest to rest (a quintic): in 1.0 s (peak 9.1 rad/s²) and in 0.6 s (25 rad/s²).
arm_motion_swing_1s:
  <<: *arm_motion
  name: arm_motion_swing_1s
  simulation_duration: 3.5
  extra: {motion_start: 0.5, segment_time: 1.0, base_swing: 1.5707963267948966, kp: 2500.0, kd: 100.0, ki: 20000.0}

arm_motion_swing_0p6s:
  <<: *arm_motion
  name: arm_motion_swing_0p6s
  simulation_duration: 3.5
  extra: {motion_start: 0.5, segment_time: 0.6, base_swing: 1.5707963267948966, kp: 2500.0, kd: 100.0, ki: 20000.0}

# The main job (sims/hybrid_force.py) with harsher gauges: 3 µε white noise, 1° bridge misalignment.
hybrid_force_noisy:
  name: hybrid_force_noisy
  gauges:
    white_noise_stddev: [3.0e-6]
    bending_misalignment: 0.017453292519943295
  estimator: {order: second, selfweight: model, sample_period: 0.002, axial_force_prior: 5.0, strain_noise: 3.0e-6}

# The main job with a fault: station 2's ε_y bridge dies half-way through the slide. The estimator drops that
# station and re-fits on the other three (valid stays 1); the controller keeps pressing.
hybrid_force_dead_gauge:
  name: hybrid_force_dead_gauge
  gauges:
    white_noise_stddev: [1.0e-6]
    dead_channels: [{channel: 4, start_time: 7.0}]
