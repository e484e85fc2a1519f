"""The fused sensor's clamp motion computed in its own update against the separate systems, on an arm moving
through a fast joint move: the simulated IMU (`imu_from_kinematics`: the ideal readings at C0 from the arm's q, v
and the plant's v̇) against Drake's `Accelerometer` and `Gyroscope` at C0 on the link's base body, with the
station's MEMS noise on both; the joint readout against `ClampMotionFromJoints`. The same motion, so the same
estimates, sample by sample."""

import dataclasses as dc

import numpy as np
import pytest
from pydrake.math import RigidTransform
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, Multiplexer

from flexdrake.core.estimator_config import EstimatorConfig
from flexdrake.core.imu_readout import ImuReadout
from flexdrake.core.joint_motion import JointMotionReadout
from flexdrake.sim.imu import ImuNoiseConfig, imu_readout
from flexdrake.sim.models import UR5E_HOME_Q
from flexdrake.station.scenario import Scenario, load_scenario
from flexdrake.station.simulated_sensing import (
    ALPHA_FILTER_TIME_CONSTANT,
    GYRO_PREFILTER_TIME_CONSTANT,
    JOINTS_FILTER_TIME_CONSTANT,
    AddIdealImu,
)
from flexdrake.systems.clamp_motion import ClampMotionFromJoints
from flexdrake.systems.sensing import AddFlexibleLinkSensing
from tests.sampling import MidPeriodSampler
from tests.station.moving_rig import PERIOD, moving_rig, run_rig, station_sensing


def test_the_kinematic_imu_reads_what_drakes_accelerometer_and_gyroscope_read():
    builder, plant, arm, model, link, control_plant, X_FC0, gauges, split = moving_rig()
    specific_force, angular_velocity = AddIdealImu(builder, plant, model)
    readings = builder.AddSystem(Multiplexer([3, 3]))
    builder.Connect(specific_force, readings.get_input_port(0))
    builder.Connect(angular_velocity, readings.get_input_port(1))
    config = EstimatorConfig(sample_period=PERIOD, inertia="imu")
    readout = imu_readout(
        ImuNoiseConfig.mems(seed=2), sample_period=PERIOD, alpha_filter_time_constant=ALPHA_FILTER_TIME_CONSTANT,
        gyro_prefilter_time_constant=GYRO_PREFILTER_TIME_CONSTANT,
    )  # fmt: skip
    common = dict(
        builder=builder, link=link, control_plant=control_plant, flange_frame=control_plant.GetFrameByName("flange"),
        X_FC0=X_FC0, strains_port=gauges.GetOutputPort("strains_now"),
        config=config, fused=True, imu_readout=readout,
    )  # fmt: skip
    kinematic = AddFlexibleLinkSensing(
        **common, name="kinematic", arm_position_port=None, arm_state_port=plant.get_state_output_port(arm),
        arm_acceleration_port=plant.get_generalized_acceleration_output_port(arm),
    ).sensor  # fmt: skip
    drake = AddFlexibleLinkSensing(
        **common, name="drake", arm_position_port=split.get_output_port(0), imu_readings_port=readings.get_output_port()
    ).sensor
    runs = run_rig(builder, plant, arm, {"kinematic": kinematic, "drake": drake})
    ours, theirs = runs["kinematic"], runs["drake"]
    motion = ours["clamp_motion_used"]
    assert len(motion) == 150 and np.all(np.array(ours["valid"]) == 1.0)
    assert np.abs(motion[:, :3] - motion[0, :3]).max() > 1.0  # the clamp really accelerates (m/s²)
    # The same kinematics (Drake's CalcSpatialAccelerationsFromVdot against the compiled chain, 1e-12 on their own:
    # tests/core/test_serial_chain.py); α = Δω/T scales ω's round-off by 1/T; the wrench moves by ~1e-9 of that.
    np.testing.assert_allclose(motion[:, :6], np.array(theirs["clamp_motion_used"])[:, :6], rtol=0, atol=1e-9)
    np.testing.assert_allclose(motion[:, 6:], np.array(theirs["clamp_motion_used"])[:, 6:], rtol=0, atol=1e-7)
    np.testing.assert_allclose(ours["F_Cno_W_vector"], theirs["F_Cno_W_vector"], rtol=0, atol=1e-8)


def _vdot_port_and_difference(order="second", noise=None):
    """The moving rig at 1 kHz (the plant's step h) with two fused sensors simulating the same IMU (the station's
    MEMS part unless `noise`), one reading the plant's v̇ port, one taking v̇ by difference (`imu_vdot_step`);
    returns (builder, plant, arm, {"port": sensor, "difference": sensor}, h)."""
    h = Scenario().plant_config.time_step
    builder, plant, arm, _, link, control_plant, X_FC0, gauges, _ = moving_rig(period=h)
    config = EstimatorConfig(sample_period=h, inertia="imu", order=order)
    readout = imu_readout(
        ImuNoiseConfig.mems(seed=3) if noise is None else noise, sample_period=h,
        alpha_filter_time_constant=ALPHA_FILTER_TIME_CONSTANT,
        gyro_prefilter_time_constant=GYRO_PREFILTER_TIME_CONSTANT,
    )  # fmt: skip
    common = dict(
        builder=builder, link=link, control_plant=control_plant, flange_frame=control_plant.GetFrameByName("flange"),
        X_FC0=X_FC0, strains_port=gauges.GetOutputPort("strains_now"), config=config, fused=True,
        imu_readout=readout, arm_position_port=None, arm_state_port=plant.get_state_output_port(arm),
    )  # fmt: skip
    port = AddFlexibleLinkSensing(
        **common, name="port", arm_acceleration_port=plant.get_generalized_acceleration_output_port(arm)
    ).sensor
    difference = AddFlexibleLinkSensing(**common, name="difference", imu_vdot_step=h).sensor
    assert difference.GetInputPort("arm_state") and not difference.HasInputPort("arm_acceleration")
    return builder, plant, arm, {"port": port, "difference": difference}, h


@pytest.mark.parametrize("order", ["second", "exact"])
def test_at_every_plant_step_the_imu_takes_vdot_from_the_difference_of_v_with_the_same_motion(order):
    """At a sample period equal to the plant's step, v̇ by the difference of two samples' v (`imu_vdot_step`, no
    acceleration port read) against the plant's v̇ port: the same motion and estimates sample by sample, with the
    station's MEMS noise (the same draws), through the arm's fast move; also with order "exact", whose samples the
    kernel hands to the numpy path and then processes again at the same instant."""
    builder, plant, arm, sensors, h = _vdot_port_and_difference(order)
    runs = run_rig(builder, plant, arm, sensors, period=h)
    ours, theirs = runs["difference"], runs["port"]
    motion = ours["clamp_motion_used"]
    assert len(motion) == 300 and np.all(ours["valid"] == 1.0)
    assert np.abs(motion[:, :3] - motion[0, :3]).max() > 1.0  # the clamp really accelerates (m/s²)
    # Bit for bit today: Drake's discrete v̇ is (v_next − v) / h of the same two doubles. The tolerance admits a v̇
    # a few ulp off (e.g. v's difference times 1/h): ~1e-15 of the ~10 m/s² motion, through the same filters.
    np.testing.assert_allclose(motion, theirs["clamp_motion_used"], rtol=0, atol=1e-12)
    np.testing.assert_allclose(ours["F_Cno_W_vector"], theirs["F_Cno_W_vector"], rtol=0, atol=1e-12)


def _sampled(simulator, sensors, times):
    """{name: (len(times), 9) clamp_motion_used} read from `sensors` at `times` (s), advancing `simulator`."""
    out = {name: [] for name in sensors}
    for t in times:
        simulator.AdvanceTo(t)
        for name, sensor in sensors.items():
            context = sensor.GetMyContextFromRoot(simulator.get_context())
            out[name].append(sensor.GetOutputPort("clamp_motion_used").Eval(context).copy())
    return {name: np.array(v) for name, v in out.items()}


def test_a_state_set_after_initialize_is_the_sample_the_imu_takes():
    """The state set between `Simulator.Initialize` (whose initialisation event already sampled the default state)
    and `AdvanceTo`: the periodic update at the same instant t = 0 is a repeat, and both sensors take the new state
    for that sample (the port mode processes it again from the same start; the difference mode rewrites its record)."""
    builder, plant, arm, sensors, h = _vdot_port_and_difference()
    simulator = Simulator(builder.Build())
    simulator.Initialize()  # the sensors sample q = 0, v = 0
    plant_context = plant.GetMyMutableContextFromRoot(simulator.get_mutable_context())
    plant.SetPositions(plant_context, arm, UR5E_HOME_Q)
    plant.SetVelocities(plant_context, arm, np.full(6, 0.3))  # rad/s: a moving start, so v̇ and ω matter
    motion = _sampled(simulator, sensors, (np.arange(60) + 0.5) * h)
    assert np.abs(motion["port"][1:, 3:6]).max() > 0.1  # ω from the new state's 0.3 rad/s joints
    np.testing.assert_allclose(motion["difference"], motion["port"], rtol=0, atol=1e-12)  # as in the test above


def test_after_a_start_off_the_sample_grid_the_first_grid_sample_has_no_motion():
    """Initialised at t0 = 13.7 ms, between plant steps: the difference mode has no v̇ for the sample of t0 (the
    plant has not stepped from it), so the first grid sample (14 ms) has no motion, as a first sample; from the
    next one on its a_C0 is the port mode's (an ideal IMU: a_C0 = m + g of that sample alone, whatever the filters
    hold)."""
    builder, plant, arm, sensors, h = _vdot_port_and_difference(noise=ImuNoiseConfig())
    simulator = Simulator(builder.Build())
    context = simulator.get_mutable_context()
    context.SetTime(0.0137)
    plant_context = plant.GetMyMutableContextFromRoot(context)
    plant.SetPositions(plant_context, arm, UR5E_HOME_Q)
    plant.SetVelocities(plant_context, arm, np.full(6, 0.3))  # rad/s: ω and the centripetal a_C0 are not zero
    motion = _sampled(simulator, sensors, 0.014 + (np.arange(40) + 0.5) * h)
    np.testing.assert_array_equal(motion["difference"][0], 0.0)
    assert np.abs(motion["port"][0, 3:6]).max() > 0.1  # the port mode used the sample of t0: ω of 0.3 rad/s joints
    np.testing.assert_allclose(motion["difference"][1:, :3], motion["port"][1:, :3], rtol=0, atol=1e-12)


def test_the_mean_accelerometer_reads_the_mean_of_the_plant_steps_over_its_period():
    """At 500 Hz on the 1 kHz plant, v̇ by difference (`imu_vdot_step`, the station's `accelerometer_sampling:
    mean`): the motion used at t_k is the ideal IMU's sample of t_(k−1), the clamp's acceleration at that sample's
    (q, v) with the mean of the plant's two steps' v̇ over [t_(k−1), t_k]; against Drake's kinematics
    (`CalcSpatialAccelerationsFromVdot` on the control plant, shifted to C0) on the plant's own states, recorded at
    every step. It differs from the instant (the port's v̇ of the step at t_(k−1) alone) by what the second step
    adds."""
    h = Scenario().plant_config.time_step
    builder, plant, arm, _, link, control_plant, X_FC0, gauges, _ = moving_rig(period=2 * h)
    config = EstimatorConfig(sample_period=2 * h, inertia="imu")
    readout = imu_readout(
        ImuNoiseConfig(), sample_period=2 * h, alpha_filter_time_constant=ALPHA_FILTER_TIME_CONSTANT,
        gyro_prefilter_time_constant=GYRO_PREFILTER_TIME_CONSTANT,
    )  # fmt: skip
    flange = control_plant.GetFrameByName("flange")
    sensor = AddFlexibleLinkSensing(
        builder=builder, link=link, control_plant=control_plant, flange_frame=flange, X_FC0=X_FC0,
        strains_port=gauges.GetOutputPort("strains_now"), config=config, fused=True, imu_readout=readout,
        arm_position_port=None, arm_state_port=plant.get_state_output_port(arm), imu_vdot_step=h, name="mean",
    ).sensor  # fmt: skip
    states = builder.AddSystem(MidPeriodSampler({"x": 12}, h))  # x(t_(j+1)) recorded at (j + 1/2) h
    builder.Connect(plant.get_state_output_port(arm), states.inputs["x"])
    runs = run_rig(builder, plant, arm, {"mean": sensor}, period=2 * h)
    used = runs["mean"]["clamp_motion_used"][:, :3]  # a_C0 in {C0} used at t_k (the ideal IMU: m + g_C0 exactly)
    x = np.vstack([np.concatenate([UR5E_HOME_Q, np.zeros(6)]), np.array(states.samples["x"])])  # x[j] = x(j h)
    context = control_plant.CreateDefaultContext()
    body = flange.body()
    p_BC0 = (flange.GetFixedPoseInBodyFrame() @ X_FC0).translation()

    def a_C0(state, vdot):
        control_plant.SetPositions(context, state[:6])
        control_plant.SetVelocities(context, state[6:])
        A_WB = control_plant.CalcSpatialAccelerationsFromVdot(context, vdot)[body.index()]
        X_WB = body.EvalPoseInWorld(context)
        w_WB = body.EvalSpatialVelocityInWorld(context).rotational()
        R_WC0 = X_WB.rotation() @ (flange.GetFixedPoseInBodyFrame() @ X_FC0).rotation()
        return R_WC0.inverse() @ A_WB.Shift(X_WB.rotation() @ p_BC0, w_WB).translational()

    k = np.arange(2, len(used))  # the sample of t_(k−1) = 2 (k−1) h, its window up to t_k (t_0's needs x(−h))
    mean = np.array([a_C0(x[2 * j - 2], (x[2 * j, 6:] - x[2 * j - 2, 6:]) / (2 * h)) for j in k])
    first_step = np.array([a_C0(x[2 * j - 2], (x[2 * j - 1, 6:] - x[2 * j - 2, 6:]) / h) for j in k])
    assert np.abs(mean).max() > 1.0  # m/s²: the clamp really accelerates
    # Drake's kinematics against the compiled chain (1e-12 on their own, tests/core/test_serial_chain.py), the same
    # v̇ to round-off (a difference of v over 2 ms: ~1e-15 / 2e-3 rad/s²).
    np.testing.assert_allclose(used[k], mean, rtol=0, atol=1e-9)
    assert np.abs(first_step - mean).max() > 1e-3  # the second step is in the sample: not the instant
    # And the sample is the mean of the clamp's acceleration over the period to first order in T: against the mean
    # of the two steps' own accelerations, each at its own (q, v) and expressed in its own {C0}, it differs by what
    # the pose's and velocity's change within the period (one step h) do to J v̇ + J̇ v, the frame's turn above all:
    # ~h |ω| |a| (measured: |Δ| ≤ 0.029 m/s² of an 8.7 m/s² peak, against h |ω|max |a|max = 0.031 m/s² on this move; the
    # run is deterministic: an ideal IMU, the gauges' noise seeded).
    second_step = np.array([a_C0(x[2 * j - 1], (x[2 * j, 6:] - x[2 * j - 1, 6:]) / h) for j in k])
    true_mean = 0.5 * (first_step + second_step)
    w_max = 0.0
    for state in x:
        control_plant.SetPositions(context, state[:6])
        control_plant.SetVelocities(context, state[6:])
        w_max = max(w_max, np.linalg.norm(body.EvalSpatialVelocityInWorld(context).rotational()))
    bound = h * w_max * np.linalg.norm(true_mean, axis=1).max()
    assert np.linalg.norm(used[k] - true_mean, axis=1).max() <= bound


@pytest.mark.parametrize(
    ("period", "sampling", "by_difference"),
    [(0.001, "mean", True), (0.001, "instant", True), (0.002, "mean", True), (0.002, "instant", False)],
)
def test_the_simulated_sensing_reads_the_acceleration_port_only_for_an_instant_between_samples(
    period, sampling, by_difference
):
    """The station's fused sensing with the IMU takes v̇ by difference when it samples at every plant step (1 ms:
    the plant's v̇ itself) and for the mean accelerometer at any whole number of steps, and from the plant's port
    for an instant between steps (the difference of its samples' v spans two steps)."""
    imu = dc.replace(ImuNoiseConfig.mems(), accelerometer_sampling=sampling)
    sensor = station_sensing(DiagramBuilder(), sample_period=period, inertia="imu", imu=imu).sensing.sensor
    assert sensor.HasInputPort("arm_acceleration") is not by_difference
    # the arm's [q; v] and the strains from the plant's state, one input
    assert sensor.HasInputPort("plant_state") and not sensor.HasInputPort("arm_state")


def test_the_joint_motion_in_the_sensor_equals_clamp_motion_from_joints():
    """The fused sensor's own joint readout (v̇ the filtered difference of v, the compiled chain) against the same
    sensor fed by the separate Python `ClampMotionFromJoints` (Drake's Jacobian and bias acceleration)."""
    builder, plant, arm, _, link, control_plant, X_FC0, gauges, split = moving_rig()
    config = EstimatorConfig(sample_period=PERIOD, inertia="joints")
    flange = control_plant.GetFrameByName("flange")
    common = dict(
        builder=builder, link=link, control_plant=control_plant, flange_frame=flange, X_FC0=X_FC0,
        strains_port=gauges.GetOutputPort("strains_now"), config=config,
        fused=True,
    )  # fmt: skip
    readout = JointMotionReadout(sample_period=PERIOD, filter_time_constant=JOINTS_FILTER_TIME_CONSTANT)
    own = AddFlexibleLinkSensing(
        **common,
        name="own",
        arm_position_port=None,
        arm_state_port=plant.get_state_output_port(arm),
        joint_motion=readout,
    )
    source = builder.AddSystem(
        ClampMotionFromJoints(control_plant, flange_frame=flange, X_FC0=X_FC0, sample_period=PERIOD,
                              filter_time_constant=JOINTS_FILTER_TIME_CONSTANT)
    )  # fmt: skip
    builder.Connect(plant.get_state_output_port(arm), source.GetInputPort("arm_state"))
    separate = AddFlexibleLinkSensing(
        **common, name="separate", arm_position_port=split.get_output_port(0),
        clamp_motion_port=source.GetOutputPort("clamp_motion"),
    )  # fmt: skip
    runs = run_rig(builder, plant, arm, {"own": own.sensor, "separate": separate.sensor})
    ours, theirs = runs["own"], runs["separate"]
    assert len(ours["valid"]) == 150 and np.all(ours["valid"] == 1.0)
    assert np.abs(ours["clamp_motion_used"][:, :3]).max() > 1.0  # the clamp really accelerates (m/s²)
    # The compiled chain against Drake's Jacobian and bias acceleration (1e-10 on their own), through the same
    # filter: round-off amplified by 1/T in v̇.
    np.testing.assert_allclose(ours["clamp_motion_used"], theirs["clamp_motion_used"], rtol=0, atol=1e-8)
    np.testing.assert_allclose(ours["F_Cno_W_vector"], theirs["F_Cno_W_vector"], rtol=0, atol=1e-8)


def test_the_motion_sources_are_refused_when_they_do_not_fit(ur5e, link):
    """One line naming what does not fit, before anything is built."""
    builder = DiagramBuilder()
    q = builder.AddSystem(ConstantVectorSource(np.zeros(6))).get_output_port()
    state = builder.AddSystem(ConstantVectorSource(np.zeros(12))).get_output_port()
    strains = builder.AddSystem(ConstantVectorSource(np.zeros(3 * link.num_stations))).get_output_port()
    common = dict(builder=builder, link=link, control_plant=ur5e, flange_frame=ur5e.GetFrameByName("flange"),
                  X_FC0=RigidTransform(), strains_port=strains)  # fmt: skip
    joints = JointMotionReadout(sample_period=0.002)
    cases = [
        (dict(arm_position_port=q, config=EstimatorConfig(inertia="joints"), joint_motion=joints), "fused=True"),
        (dict(arm_position_port=q, config=EstimatorConfig(inertia="imu"), fused=True, joint_motion=joints),
         "config.inertia='joints'"),
        (dict(arm_position_port=q, config=EstimatorConfig(inertia="joints"), fused=True, joint_motion=joints),
         "arm_state_port"),
        (dict(arm_position_port=None, arm_state_port=q, config=EstimatorConfig(inertia="joints"), fused=True,
              joint_motion=joints), "size 6; expected control_plant's \\[q; v\\]"),
        (dict(arm_position_port=q, config=EstimatorConfig(inertia="imu"), fused=True,
              imu_readout=ImuReadout(sample_period=0.002)), "exactly one of imu_readings_port"),
        (dict(arm_position_port=None, arm_state_port=state, config=EstimatorConfig(inertia="imu"), fused=True,
              arm_acceleration_port=q), "need an imu_readout"),
        (dict(arm_position_port=q, config=EstimatorConfig(inertia="imu")), "needs clamp_motion_port"),
        (dict(arm_position_port=None, arm_state_port=state, config=EstimatorConfig(inertia="imu"), fused=True,
              imu_readout=ImuReadout(sample_period=0.002), arm_acceleration_port=q, imu_vdot_step=0.002),
         "arm_acceleration_port or imu_vdot_step"),
        (dict(arm_position_port=None, arm_state_port=state, config=EstimatorConfig(inertia="joints"), fused=True,
              joint_motion=joints, imu_vdot_step=0.002), "imu_vdot_step need an imu_readout"),
    ]  # fmt: skip
    for kwargs, match in cases:
        with pytest.raises(ValueError, match=match) as error:
            AddFlexibleLinkSensing(**common, **kwargs)
        assert "\n" not in str(error.value) and str(error.value).startswith("AddFlexibleLinkSensing: ")


def test_a_mean_accelerometer_is_refused_where_the_separate_chain_samples_instants():
    """The separate systems' IMU chain (Drake's `Accelerometer`) samples instants: "mean" over two plant steps is
    refused there, at construction and in a scenario (the modal observer's sensing), with one line naming the key;
    at one plant step per sample the two are the same sample and both are taken."""
    for period, fused, refused in ((0.002, False, True), (0.001, False, False), (0.002, True, False)):
        builder = DiagramBuilder()
        if refused:
            with pytest.raises(
                ValueError, match=r"^AddSimulatedFlexibleLinkSensing: imu.accelerometer_sampling='mean'"
            ):
                station_sensing(builder, sample_period=period, inertia="imu", fused=fused)
        else:
            station_sensing(builder, sample_period=period, inertia="imu", fused=fused)
    instant = dc.replace(ImuNoiseConfig.mems(), accelerometer_sampling="instant")
    station_sensing(DiagramBuilder(), sample_period=0.002, inertia="imu", fused=False, imu=instant)
    modal = "estimator: {dynamics: modal, inertia: imu, sample_period: 0.002}\n"
    with pytest.raises(
        ValueError,
        match=r"^Scenario: imu.accelerometer_sampling='mean' at estimator.sample_period=0.002 s \(2 steps of plant_",
    ):
        load_scenario(data=modal)
    assert (
        load_scenario(data=modal + "imu: {accelerometer_sampling: instant}\n").imu.accelerometer_sampling == "instant"
    )
    with pytest.raises(ValueError, match=r"^Scenario: imu.accelerometer_sampling='average'; expected one of"):
        load_scenario(data="imu: {accelerometer_sampling: average}\n")
