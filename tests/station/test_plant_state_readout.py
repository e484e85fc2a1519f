"""The fused sensor reading the simulation plant's state in one input (`PlantStateReadout`: the strains K_ε x and
the arm's q, v taken in its compiled call) against the same sensor wired to the gauges' C++ read-out and the arm's
state port, on the arm's fast move: the same state vector sample by sample, for each way the sensor gets the
clamp's motion, with the gauges' non-idealities in the update, Drake's kinematics and the numpy path."""

import dataclasses as dc

import numpy as np
import pytest
from pydrake.systems.framework import DiagramBuilder

from flexdrake.core.estimator_config import EstimatorConfig
from flexdrake.core.joint_motion import JointMotionReadout
from flexdrake.sim.imu import ImuNoiseConfig, imu_readout
from flexdrake.sim.strain_gauges import GaugeNoiseConfig, StrainGaugeArray, gauge_bridges
from flexdrake.station.scenario import Scenario
from flexdrake.station.simulated_sensing import (
    ALPHA_FILTER_TIME_CONSTANT,
    GYRO_PREFILTER_TIME_CONSTANT,
)
from flexdrake.systems.link_sensor import FlexibleLinkSensor, PlantStateReadout
from flexdrake.systems.sensing import AddFlexibleLinkSensing
from tests.station.moving_rig import moving_rig, run_rig, station_sensing

NOISE = GaugeNoiseConfig(white_noise_stddev=1e-6, bias=2e-6, quantization_step=1e-7, seed=4)


def test_the_readout_indices_are_the_arms_entries_of_the_plant_state():
    """`for_model_instance` against the plant's own per-instance accessors, on a random state."""
    _, plant, arm, model, link, *_ = moving_rig()
    readout = PlantStateReadout.for_model_instance(plant, arm, model.strain_readout(plant))
    context = plant.CreateDefaultContext()
    x = np.random.default_rng(0).normal(size=plant.num_multibody_states())
    plant.SetPositionsAndVelocities(context, x)
    np.testing.assert_array_equal(x[readout.arm_positions], plant.GetPositions(context, arm))
    np.testing.assert_array_equal(x[readout.arm_velocities], plant.GetVelocities(context, arm))
    assert readout.problem(3 * link.num_stations, 6, 6) is None


def _rig_with_two_sensors(case: str):
    """The moving rig (1 kHz for the IMU by difference, else 500 Hz) with two fused sensors of the same settings
    and draws: `plant_state` (one input) and `ports` (the gauges' `StrainGaugeArray(sampled_by_consumer=True)`
    read-out and the arm's [q; v] or q)."""
    h = Scenario().plant_config.time_step
    period = h if case == "imu_by_difference" else 0.002
    builder, plant, arm, model, link, control_plant, X_FC0, _, split = moving_rig(period=period)
    read_out = StrainGaugeArray.AddToBuilder(
        builder=builder, plant=plant, link_model=model, sample_period=period, sampled_by_consumer=True, name="read"
    )
    config = EstimatorConfig(sample_period=period, selfweight="model")
    sources: dict = {}
    reads_state = True
    if case == "imu_by_difference":
        config = dc.replace(config, inertia="imu")
        sources = dict(imu_vdot_step=h)
    elif case == "imu_port":
        config = dc.replace(config, inertia="imu")
        sources = dict(arm_acceleration_port=plant.get_generalized_acceleration_output_port(arm))
    elif case == "joints":
        config = dc.replace(config, inertia="joints", inertia_contact_force=2.0)
    elif case in ("exact", "exact_without_bridges"):  # every sample through the numpy path
        config = dc.replace(config, order="exact")
        reads_state = False
    else:
        reads_state = False
    sensors = {}
    for name in ("plant_state", "ports"):
        if config.inertia == "imu":  # a new readout per sensor: the same draws from the same seed
            sources["imu_readout"] = imu_readout(
                ImuNoiseConfig.mems(seed=5), sample_period=period,
                alpha_filter_time_constant=ALPHA_FILTER_TIME_CONSTANT,
                gyro_prefilter_time_constant=GYRO_PREFILTER_TIME_CONSTANT,
            )  # fmt: skip
        if config.inertia == "joints":
            sources["joint_motion"] = JointMotionReadout(sample_period=period, filter_time_constant=0.01)
        if name == "plant_state":
            wiring = dict(
                strains_port=None, arm_position_port=None, plant_state_port=plant.get_state_output_port(),
                plant_state_readout=PlantStateReadout.for_model_instance(plant, arm, model.strain_readout(plant)),
            )  # fmt: skip
        else:
            wiring = dict(
                strains_port=read_out.GetOutputPort("strains_true_now"),
                arm_position_port=None if reads_state else split.get_output_port(0),
                arm_state_port=plant.get_state_output_port(arm) if reads_state else None,
            )  # fmt: skip
        sensors[name] = AddFlexibleLinkSensing(
            builder=builder, link=link, control_plant=control_plant, X_FC0=X_FC0, config=config, fused=True,
            flange_frame=control_plant.GetFrameByName("flange"), name=name,
            gauge_bridges=None if case == "exact_without_bridges" else gauge_bridges(NOISE, 3 * link.num_stations,
                                                                                        period),
            **wiring, **sources,
        ).sensor  # fmt: skip
    return builder, plant, arm, sensors, period


@pytest.mark.parametrize(
    "case", ["static", "imu_by_difference", "imu_port", "joints", "exact", "exact_without_bridges"]
)
def test_one_read_of_the_plant_state_gives_the_sensor_the_same_samples(case):
    """The whole state vector (estimate, composition, J_WCn, the gauges' readings, the motion and its filters)
    of the sensor reading the plant's state against the one reading the two ports, at every sample of the move;
    "exact" takes the numpy path at every sample, also without the bridges (the read-out's strains estimated as
    they are)."""
    builder, plant, arm, sensors, period = _rig_with_two_sensors(case)
    size = sensors["ports"].GetOutputPort("state").size()
    assert sensors["plant_state"].GetOutputPort("state").size() == size
    assert not sensors["plant_state"].HasInputPort("strains")
    runs = run_rig(builder, plant, arm, sensors, ports={"state": size, "valid": 1}, period=period)
    ours, theirs = runs["plant_state"], runs["ports"]
    assert len(ours["state"]) == round(0.3 / period) and np.all(ours["valid"] == 1.0)
    layout = sensors["ports"].state_layout
    assert np.ptp(ours["state"][:, layout["X_WCn"]][:, :3], axis=0).max() > 0.1  # the tip moves (m)
    # Equal bit for bit today (K_ε's rows have few non-zeros). The strains K_ε x may be summed in another order
    # than Drake's MatrixGain (Eigen): ~1e-16 of ~1e-4 strains, which the quantised gauges' reading keeps (or moves
    # by one quantum at a rounding boundary: never in these runs, so the readings are compared exactly); without
    # the bridges the fit scales that round-off by its conditioning (~1e3): well below 1e-12 in m, N and rad.
    np.testing.assert_allclose(ours["state"], theirs["state"], rtol=0, atol=1e-12)
    readings = layout["gauge_readings"]
    np.testing.assert_array_equal(ours["state"][:, readings], theirs["state"][:, readings])


def test_the_station_reads_the_plant_state_once_and_builds_no_gauge_system():
    """`AddSimulatedFlexibleLinkSensing(fused=True)`: the sensor's inputs are the plant's state alone (and the v̇
    port with an instant accelerometer at 500 Hz); no `StrainGaugeArray` (nor q split) is built; the separate chain
    keeps both."""
    instant = dc.replace(ImuNoiseConfig.mems(), accelerometer_sampling="instant")
    for fused, inertia, imu in (
        (True, "imu", None),
        (True, "imu", instant),
        (True, "none", None),
        (False, "none", None),
    ):
        builder = DiagramBuilder()
        parts = station_sensing(builder, sample_period=0.002, inertia=inertia, fused=fused, imu=imu)
        names = [system.get_name() for system in builder.GetSystems()]
        if fused:
            sensor = parts.sensing.sensor
            inputs = sorted(sensor.get_input_port(i).get_name() for i in range(sensor.num_input_ports()))
            assert inputs == (["arm_acceleration", "plant_state"] if imu is instant else ["plant_state"])
            assert parts.gauges is None and not any(name.endswith("_gauges") for name in names)
            assert parts.arm_position is None
        else:
            assert parts.gauges is not None and parts.arm_position is not None


def test_a_readout_that_does_not_fit_is_a_one_line_error():
    builder, plant, arm, model, link, control_plant, X_FC0, gauges, split = moving_rig()
    good = PlantStateReadout.for_model_instance(plant, arm, model.strain_readout(plant))
    flange = control_plant.GetFrameByName("flange")
    K = good.strain_readout
    n_x = K.shape[1]
    bad = {
        r"strain_readout has shape \(11, \d+\) and dtype float64; expected real": dc.replace(
            good, strain_readout=K[:-1]
        ),
        rf"strain_readout has {K.size} non-finite entries": dc.replace(good, strain_readout=K * np.nan),
        "strain_readout has .* dtype complex128; expected real": dc.replace(good, strain_readout=K + 0j),
        "strain_readout has .* dtype <U1": dc.replace(good, strain_readout=np.full(K.shape, "a")),
        r"arm_positions has shape \(5,\) and dtype int64; expected 6 integer indices": dc.replace(
            good, arm_positions=good.arm_positions[:5]
        ),
        r"arm_velocities has values in .*; expected indices in \[0, n_x": dc.replace(
            good, arm_velocities=good.arm_velocities + n_x
        ),
        r"arm_positions has shape \(6,\) and dtype float64": dc.replace(
            good, arm_positions=good.arm_positions.astype(float)
        ),
        r"arm_positions has shape \(6,\) and dtype bool": dc.replace(good, arm_positions=np.ones(6, dtype=bool)),
    }
    common = dict(builder=builder, link=link, control_plant=control_plant, flange_frame=flange, X_FC0=X_FC0)
    state = plant.get_state_output_port()
    for message, readout in bad.items():
        with pytest.raises(ValueError, match=f"^FlexibleLinkSensor: plant_state_readout.{message}") as error:
            FlexibleLinkSensor(link, control_plant, flange_frame=flange, X_FC0=X_FC0, plant_state_readout=readout)
        assert "\n" not in str(error.value)
        with pytest.raises(ValueError, match=f"^AddFlexibleLinkSensing: plant_state_readout.{message}") as error:
            AddFlexibleLinkSensing(**common, strains_port=None, arm_position_port=None, plant_state_port=state,
                                   plant_state_readout=readout, fused=True)  # fmt: skip
        assert "\n" not in str(error.value)
    with pytest.raises(ValueError, match=r"^FlexibleLinkSensor: plant_state_readout='x'; expected a PlantStateReadout"):
        FlexibleLinkSensor(link, control_plant, flange_frame=flange, X_FC0=X_FC0, plant_state_readout="x")
    for kwargs, message in (
        (dict(strains_port=None, arm_position_port=None, plant_state_port=state), "go together"),
        (dict(strains_port=None, arm_position_port=None, plant_state_readout=good), "go together"),
        (dict(strains_port=None, arm_position_port=None, plant_state_port=state, plant_state_readout=good),
         "needs fused=True; got fused=False"),
        (dict(strains_port=gauges.GetOutputPort("strains"), arm_position_port=None, plant_state_port=state,
              plant_state_readout=good, fused=True), "strains_port is given with plant_state_readout; expected None"),
        (dict(strains_port=None, arm_position_port=None, plant_state_port=state, plant_state_readout="x",
              fused=True), "plant_state_readout='x'; expected a PlantStateReadout"),
        (dict(strains_port=None, arm_position_port=split.get_output_port(0), plant_state_port=state,
              plant_state_readout=good, fused=True), "reads the arm from plant_state_port"),
        (dict(strains_port=None, arm_position_port=None, plant_state_port=split.get_output_port(0),
              plant_state_readout=good, fused=True), rf"has size 6; expected the n_x = {n_x} columns"),
        (dict(strains_port=None, arm_position_port=split.get_output_port(0)), "strains_port is None"),
    ):  # fmt: skip
        with pytest.raises(ValueError, match=f"^AddFlexibleLinkSensing: .*{message}") as error:
            AddFlexibleLinkSensing(**common, **kwargs)
        assert "\n" not in str(error.value)


def test_the_sensor_keeps_its_own_copy_of_the_readout():
    """The caller's arrays changed after construction (to values the kernel, which indexes x with them unchecked,
    must never see) change nothing: the same samples as a sensor built from an untouched readout."""
    builder, plant, arm, model, link, control_plant, X_FC0, _, _ = moving_rig()
    sensors, readouts = {}, {}
    for name in ("changed", "untouched"):
        readouts[name] = PlantStateReadout.for_model_instance(plant, arm, model.strain_readout(plant))
        sensors[name] = builder.AddNamedSystem(
            name,
            FlexibleLinkSensor(link, control_plant, flange_frame=control_plant.GetFrameByName("flange"), X_FC0=X_FC0,
                               config=EstimatorConfig(sample_period=0.002), plant_state_readout=readouts[name]),
        )  # fmt: skip
        builder.Connect(plant.get_state_output_port(), sensors[name].get_plant_state_input_port())
    readouts["changed"].arm_positions[:] = 10**9
    readouts["changed"].strain_readout[:] = np.nan
    runs = run_rig(builder, plant, arm, sensors, ports={"X_WCn_vector": 12, "F_Cno_W_vector": 6, "valid": 1})
    assert np.all(runs["changed"]["valid"] == 1.0)
    for port in ("X_WCn_vector", "F_Cno_W_vector"):
        np.testing.assert_array_equal(runs["changed"][port], runs["untouched"][port])


def test_drakes_kinematics_read_q_from_the_plant_state_too():
    """A sensor on Drake's kinematics (`jit_kinematics=False`) reads q from the plant's state before its
    kinematics: the same samples as the compiled chain's sensor on the same input."""
    builder, plant, arm, model, link, control_plant, X_FC0, _, _ = moving_rig()
    readout = PlantStateReadout.for_model_instance(plant, arm, model.strain_readout(plant))
    sensors = {}
    for name, jit in (("compiled", True), ("drake", False)):
        sensors[name] = builder.AddNamedSystem(
            name,
            FlexibleLinkSensor(link, control_plant, flange_frame=control_plant.GetFrameByName("flange"), X_FC0=X_FC0,
                               config=EstimatorConfig(sample_period=0.002, selfweight="model"),
                               jit_kinematics=jit, plant_state_readout=readout),
        )  # fmt: skip
        builder.Connect(plant.get_state_output_port(), sensors[name].get_plant_state_input_port())
    assert not sensors["drake"].uses_jit_kinematics
    runs = run_rig(builder, plant, arm, sensors, ports={"X_WCn_vector": 12, "J_WCn_vector": 36, "valid": 1})
    assert np.ptp(runs["drake"]["X_WCn_vector"][:, :3], axis=0).max() > 0.1 and np.all(runs["drake"]["valid"] == 1)
    # Drake's kinematics against the compiled chain: 1e-12 on their own (tests/core/test_serial_chain.py).
    for port in ("X_WCn_vector", "J_WCn_vector"):
        np.testing.assert_allclose(runs["drake"][port], runs["compiled"][port], rtol=0, atol=1e-12)
