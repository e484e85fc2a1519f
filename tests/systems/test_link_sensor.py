"""`FlexibleLinkSensor` (estimate and world composition in one update, outputs in state) equals the separate
`FlexibleLinkEstimator` + `FlexibleEndpoint` chain on the same inputs, and serves its vector outputs from state."""

import dataclasses as dc
import math

import numpy as np
import pytest
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from pydrake.systems.primitives import ConstantVectorSource, LinearSystem, Multiplexer

from flexdrake.core import _packed_kernel
from flexdrake.core.estimator import LinkEstimator
from flexdrake.core.estimator_config import EstimatorConfig
from flexdrake.core.gauge_bridges import GaugeBridges
from flexdrake.core.imu_readout import ImuReadout
from flexdrake.core.joint_motion import JointMotionReadout
from flexdrake.core.paper_study import paper_load_solution
from flexdrake.sim.imu import ImuNoise, ImuNoiseConfig, imu_readout
from flexdrake.sim.models import UR5E_HOME_Q
from flexdrake.station.simulated_sensing import ALPHA_FILTER_TIME_CONSTANT, GYRO_PREFILTER_TIME_CONSTANT
from flexdrake.systems.clamp_motion import ClampMotionFromImu
from flexdrake.systems.endpoint import FlexibleEndpoint
from flexdrake.systems.link_estimator import FlexibleLinkEstimator
from flexdrake.systems.link_sensor import FlexibleLinkSensor
from tests.flat_kernels import checked
from tests.sampling import sample_outputs

X_FC0 = RigidTransform(RotationMatrix.MakeYRotation(-np.pi / 2), [0.0, 0.0, 0.02])
Q = np.array(UR5E_HOME_Q) + 0.3


@pytest.mark.parametrize(
    "selfweight, order, jit_kinematics, dropped, inertia, gate",
    [
        ("none", "second", True, False, "none", None),
        ("model", "second", True, False, "none", None),
        ("model", "second", False, False, "none", None),  # Drake's kinematics (the fallback for other plants)
        ("model", "second", True, True, "none", None),  # a dropped reading: the kernel hands the sample to numpy
        ("model", "exact", True, False, "none", None),  # no kernel: the numpy path, then the compiled composition
        ("model", "second", True, False, "joints", None),  # a moving clamp: the body-force model in the kernel
        # The contact gate: the 13 N tip load is above 2 N (held: estimated again without the motion), below 50 N
        ("model", "second", True, False, "joints", 2.0),
        ("model", "second", True, False, "joints", 50.0),
        ("model", "second", True, True, "joints", 2.0),  # held, through the numpy path
    ],
)
def test_the_sensor_equals_the_separate_chain(ur5e, link, selfweight, order, jit_kinematics, dropped, inertia, gate):
    config = EstimatorConfig(selfweight=selfweight, order=order, inertia=inertia, inertia_contact_force=gate)
    strains = paper_load_solution(link, 1.357).strains().ravel()
    if dropped:
        strains[4] = np.nan
    builder = DiagramBuilder()
    source = builder.AddSystem(ConstantVectorSource(strains))
    q = builder.AddSystem(ConstantVectorSource(Q))
    flange = ur5e.GetFrameByName("flange")
    sensor = builder.AddSystem(
        FlexibleLinkSensor(link, ur5e, flange_frame=flange, X_FC0=X_FC0, config=config, jit_kinematics=jit_kinematics)
    )
    assert sensor.uses_jit_kinematics == jit_kinematics
    builder.Connect(source.get_output_port(), sensor.get_strains_input_port())
    builder.Connect(q.get_output_port(), sensor.get_arm_position_input_port())
    endpoint = builder.AddSystem(FlexibleEndpoint(ur5e, flange_frame=flange, X_FC0=X_FC0))
    builder.Connect(q.get_output_port(), endpoint.get_arm_position_input_port())
    estimator = FlexibleLinkEstimator.AddToBuilder(
        builder=builder,
        link=link,
        strains_port=source.get_output_port(),
        gravity_C0_port=endpoint.GetOutputPort("gravity_C0") if selfweight == "model" else None,
        config=config,
    )
    for name in ("X_C0Cn", "F_Cno_C0"):
        builder.Connect(estimator.GetOutputPort(name), endpoint.GetInputPort(name))
    if inertia != "none":  # [a_C0, ω, α] in {C0}: a clamp accelerating and turning
        motion = builder.AddSystem(ConstantVectorSource([0.4, -1.1, 0.3, 0.5, -0.2, 0.8, 2.0, 1.0, -3.0]))
        builder.Connect(motion.get_output_port(), sensor.GetInputPort("clamp_motion"))
        builder.Connect(motion.get_output_port(), estimator.GetInputPort("clamp_motion"))
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    diagram.ExecuteInitializationEvents(context)  # the sensor estimates at initialisation too
    sc, ec, xc = (system.GetMyContextFromRoot(context) for system in (sensor, endpoint, estimator))

    def out(system, c, name):
        value = system.GetOutputPort(name).Eval(c)
        return (
            value.GetAsMatrix4()
            if hasattr(value, "GetAsMatrix4")
            else np.asarray(getattr(value, "get_coeffs", lambda: value)())
        )

    # The same core estimate and the same control-plant kinematics, composed in another order: round-off.
    for name, system, c in [("X_WCn", endpoint, ec), ("F_Cno_W", endpoint, ec), ("J_WCn", endpoint, ec),
                            ("X_WC0", endpoint, ec), ("X_C0Cn", estimator, xc), ("F_Cno_C0", estimator, xc),
                            ("F_Cno_C0_std", estimator, xc), ("residual_ratio", estimator, xc),
                            ("gravity_C0", endpoint, ec), ("valid", estimator, xc)]:  # fmt: skip
        np.testing.assert_allclose(out(sensor, sc, name), out(system, c, name), rtol=0, atol=1e-10, err_msg=name)
    assert out(sensor, sc, "valid")[0] == 1.0
    if inertia != "none":  # compensated unless held by the contact gate; then equal to the estimate at rest
        still = LinkEstimator.from_config(link, dc.replace(config, inertia="none")).estimate_packed(
            strains, gravity_C0=out(sensor, sc, "gravity_C0")
        )[0][18:]
        difference = np.abs(out(sensor, sc, "F_Cno_C0") - still).max()
        assert difference < 1e-10 if gate == 2.0 else difference > 0.1, difference
        assert out(sensor, sc, "held_by_contact")[0] == (1.0 if gate == 2.0 else 0.0)
        np.testing.assert_array_equal(
            out(sensor, sc, "clamp_motion_used"), [0.4, -1.1, 0.3, 0.5, -0.2, 0.8, 2.0, 1.0, -3.0]
        )
    # The vector forms are the state, and the Drake-typed outputs are built from it: poses [p; R row-major],
    # wrenches [torque; force], J column-major; and the state's slots are the vector ports.
    state = sensor.GetOutputPort("state").Eval(sc)
    for name in ("X_WCn", "X_WC0", "X_C0Cn"):
        X = out(sensor, sc, name)
        vector = sensor.GetOutputPort(f"{name}_vector").Eval(sc)
        np.testing.assert_array_equal(vector, np.concatenate([X[:3, 3], X[:3, :3].ravel()]), err_msg=name)
        np.testing.assert_array_equal(vector, state[sensor.state_layout[name]], err_msg=name)
    for name in ("F_Cno_W", "F_Cno_Cn", "F_Cno_C0"):
        vector = sensor.GetOutputPort(f"{name}_vector").Eval(sc)
        np.testing.assert_array_equal(vector, out(sensor, sc, name), err_msg=name)
        np.testing.assert_array_equal(vector, state[sensor.state_layout[name]], err_msg=name)
    J = out(sensor, sc, "J_WCn")
    np.testing.assert_array_equal(sensor.GetOutputPort("J_WCn_vector").Eval(sc), J.ravel(order="F"))


def test_the_sensor_refuses_bad_arguments(ur5e, link):
    flange = ur5e.GetFrameByName("flange")
    with pytest.raises(ValueError, match=r"offset=0.002; expected a time in \[0, sample_period=0.002\)"):
        FlexibleLinkSensor(
            link, ur5e, flange_frame=flange, X_FC0=X_FC0, config=EstimatorConfig(sample_period=0.002), offset=0.002
        )
    with pytest.raises(ValueError, match=r"config.order='third'"):
        FlexibleLinkSensor(link, ur5e, flange_frame=flange, X_FC0=X_FC0, config=EstimatorConfig(order="third"))
    n3 = 3 * link.num_stations
    ideal = dict(bridge=np.eye(n3), bias=np.zeros(n3), sigma=np.zeros(n3))
    for bridges, offset in (
        (GaugeBridges(sample_period=0.002, **ideal), 0.0),  # the gauges' period is not the sensor's
        (GaugeBridges(sample_period=0.001, **ideal), 0.0005),
    ):  # off the gauge instants
        with pytest.raises(ValueError, match=r"^FlexibleLinkSensor: gauge_bridges=GaugeBridges\(num_channels=12, "
                           r"sample_period=0.00[12].*expected GaugeBridges of 3·N_e = 12 channels with sample_period="
                           r"config.sample_period=0.001 and offset=0 \(got 0.0(005)?\)"):  # fmt: skip
            FlexibleLinkSensor(link, ur5e, flange_frame=flange, X_FC0=X_FC0, gauge_bridges=bridges, offset=offset)


def test_a_dropout_flags_invalid_and_holds_and_a_same_instant_update_sees_the_new_estimate(ur5e, link):
    """Strains that turn NaN at 5 ms (an acquisition dropout) and return at 9 ms: `valid` is 0 exactly for the
    dropout's samples and the pose and wrench hold the last valid estimate meanwhile; a discrete update at a gauge
    instant (a controller) already reads the estimate of that instant (the sensor's update is unrestricted)."""
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import LeafSystem

    strains = paper_load_solution(link, 1.357).strains().ravel()
    period = 1e-3

    class Strains(LeafSystem):
        def __init__(self):
            super().__init__()
            self.DeclareVectorOutputPort("strains", strains.size, self._calc)

        def _calc(self, context, out):
            k = round(context.get_time() / period)
            out.SetFromVector(np.full(strains.size, np.nan) if 5 <= k < 9 else strains * (1.0 + 0.01 * k))

    class Reader(LeafSystem):
        def __init__(self):
            super().__init__()
            self.valid = self.DeclareVectorInputPort("valid", 1)
            self.F = self.DeclareVectorInputPort("F", 6)
            self.seen = []
            self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._read)

        def _read(self, context, discrete_state):
            self.seen.append((self.valid.Eval(context)[0], self.F.Eval(context).copy()))

    config = EstimatorConfig(selfweight="none", sample_period=period)
    builder = DiagramBuilder()
    source = builder.AddSystem(Strains())
    q = builder.AddSystem(ConstantVectorSource(Q))
    sensor = builder.AddSystem(
        FlexibleLinkSensor(link, ur5e, flange_frame=ur5e.GetFrameByName("flange"), X_FC0=X_FC0, config=config)
    )
    reader = builder.AddSystem(Reader())
    builder.Connect(source.get_output_port(), sensor.get_strains_input_port())
    builder.Connect(q.get_output_port(), sensor.get_arm_position_input_port())
    builder.Connect(sensor.GetOutputPort("valid"), reader.GetInputPort("valid"))
    builder.Connect(sensor.GetOutputPort("F_Cno_W_vector"), reader.GetInputPort("F"))
    simulator = Simulator(builder.Build())
    simulator.AdvanceTo(11.5 * period)
    valid = np.array([v for v, _ in reader.seen[:12]])
    np.testing.assert_array_equal(valid, [1, 1, 1, 1, 1, 0, 0, 0, 0, 1, 1, 1])
    F = np.array([f for _, f in reader.seen[:12]])
    assert np.all(np.isfinite(F))
    for k in range(5, 9):  # held: exactly the last valid sample's wrench (k = 4)
        np.testing.assert_array_equal(F[k], F[4])
    # Each instant's wrench is that instant's (the strains scale by 1 + 0.01 k): the reader at t_k sees the core's
    # estimate of sample k itself, rotated to the world; the same arithmetic in another order, so round-off only.
    core = sensor._core
    for k in (3, 9):
        packed, _ = core.estimate_packed(strains * (1.0 + 0.01 * k))
        R_WC0 = sensor.GetOutputPort("X_WC0_vector").Eval(sensor.GetMyContextFromRoot(simulator.get_context()))[3:]
        R_WC0 = R_WC0.reshape(3, 3)
        expected = np.concatenate([R_WC0 @ packed[18:21], R_WC0 @ packed[21:24]])
        np.testing.assert_allclose(F[k], expected, rtol=0, atol=1e-10 * np.abs(expected).max())


class _Signals(LeafSystem):
    """Time-varying strains (the paper's load, scaled) and IMU readings [m; ω] in {C0}: a moving, loaded link."""

    def __init__(self, strains: np.ndarray) -> None:
        super().__init__()
        self._strains = strains
        self.DeclareVectorOutputPort(
            "strains",
            strains.size,
            lambda c, out: out.SetFromVector(strains * (1.0 + 0.2 * np.sin(9.0 * c.get_time()))),
        )
        self.DeclareVectorOutputPort("m", 3, lambda c, out: out.SetFromVector(self.readings(c.get_time())[:3]))
        self.DeclareVectorOutputPort("w", 3, lambda c, out: out.SetFromVector(self.readings(c.get_time())[3:]))

    @staticmethod
    def readings(t: float) -> np.ndarray:
        return np.array(
            [1.0 + 2.0 * np.sin(6.0 * t), -9.6 + np.cos(4.0 * t), 0.5 * t, 0.6 * np.sin(8.0 * t), -0.4, 0.9 * t]
        )


@pytest.mark.parametrize("gate", [None, 2.0])
def test_the_sensor_reading_the_imu_itself_equals_it_fed_by_the_cpp_chain(ur5e, link, gate):
    """The `imu` readout (noise, pre-filter, α filter in the sensor's update) against the same sensor fed by the
    separate C++ chain `ImuNoise` → pre-filter → `ClampMotionFromImu`, in a simulation: the same motion (by
    default one sample older than the strains, as the chain's) and so the same estimates, sample by sample."""
    period = 0.002
    config = EstimatorConfig(selfweight="model", inertia="imu", inertia_contact_force=gate, sample_period=period)
    imu = ImuNoiseConfig.mems(seed=4)
    readout = imu_readout(imu, sample_period=period, alpha_filter_time_constant=ALPHA_FILTER_TIME_CONSTANT,
                          gyro_prefilter_time_constant=GYRO_PREFILTER_TIME_CONSTANT)  # fmt: skip
    builder = DiagramBuilder()
    signals = builder.AddSystem(_Signals(paper_load_solution(link, 1.357).strains().ravel()))
    q = builder.AddSystem(ConstantVectorSource(Q))
    flange = ur5e.GetFrameByName("flange")
    sensors = {}
    for name, kwargs in (("own", {"imu": readout}), ("chain", {})):
        sensor = builder.AddNamedSystem(
            name, FlexibleLinkSensor(link, ur5e, flange_frame=flange, X_FC0=X_FC0, config=config, **kwargs)
        )
        builder.Connect(signals.GetOutputPort("strains"), sensor.get_strains_input_port())
        builder.Connect(q.get_output_port(), sensor.get_arm_position_input_port())
        sensors[name] = sensor
    readings = builder.AddSystem(Multiplexer([3, 3]))
    builder.Connect(signals.GetOutputPort("m"), readings.get_input_port(0))
    builder.Connect(signals.GetOutputPort("w"), readings.get_input_port(1))
    builder.Connect(readings.get_output_port(), sensors["own"].GetInputPort("imu_readings"))
    noise = builder.AddSystem(ImuNoise(imu, sample_period=period))
    builder.Connect(signals.GetOutputPort("m"), noise.GetInputPort("specific_force_true"))
    builder.Connect(signals.GetOutputPort("w"), noise.GetInputPort("angular_velocity_true"))
    a = np.exp(-period / GYRO_PREFILTER_TIME_CONSTANT)
    prefilter = builder.AddSystem(
        LinearSystem(a * np.eye(3), (1 - a) * np.eye(3), a * np.eye(3), (1 - a) * np.eye(3), period)
    )
    builder.Connect(noise.GetOutputPort("angular_velocity"), prefilter.get_input_port())
    motion = builder.AddSystem(
        ClampMotionFromImu(sample_period=period, filter_time_constant=ALPHA_FILTER_TIME_CONSTANT)
    )
    builder.Connect(noise.GetOutputPort("specific_force"), motion.GetInputPort("specific_force"))
    builder.Connect(prefilter.get_output_port(), motion.GetInputPort("angular_velocity"))
    builder.Connect(sensors["chain"].GetOutputPort("gravity_C0"), motion.GetInputPort("gravity_C0"))
    builder.Connect(motion.GetOutputPort("clamp_motion"), sensors["chain"].GetInputPort("clamp_motion"))
    ports = {"F_Cno_W_vector": 6, "X_WCn_vector": 12, "clamp_motion_used": 9, "held_by_contact": 1, "valid": 1}
    samplers = sample_outputs(builder, sensors, ports, period)
    simulator = Simulator(builder.Build())
    simulator.AdvanceTo(0.2)
    own, chain = samplers["own"].samples, samplers["chain"].samples
    assert len(own["valid"]) == 100 and np.all(np.array(own["valid"]) == 1.0)
    # Round-off only: the same equations evaluated by Drake's primitives and by the kernel; α = Δω/T amplifies ω's
    # 1e-16 relative round-off by 1/T (~1e-12 rad/s²), which moves the compensated wrench by far less than 1e-10 N.
    for port in ports:
        np.testing.assert_allclose(np.array(own[port]), np.array(chain[port]), rtol=0, atol=1e-10, err_msg=port)
    held = np.array(own["held_by_contact"])[:, 0]
    assert np.all(held == 1.0) if gate == 2.0 else np.all(held == 0.0)  # the paper's 13 N tip load: held at 2 N
    assert np.abs(np.array(own["clamp_motion_used"])[1:]).max() > 0.1  # the motion is really there


def test_the_sensor_refuses_an_imu_readout_it_cannot_use(ur5e, link):
    flange = ur5e.GetFrameByName("flange")
    readout = ImuReadout(sample_period=0.002)
    with pytest.raises(ValueError, match=r"config.inertia='joints'; expected 'imu'"):
        FlexibleLinkSensor(link, ur5e, flange_frame=flange, X_FC0=X_FC0, imu=readout,
                           config=EstimatorConfig(inertia="joints", selfweight="model"))  # fmt: skip
    with pytest.raises(ValueError, match=r"sample_period=config.sample_period=0.001"):
        FlexibleLinkSensor(link, ur5e, flange_frame=flange, X_FC0=X_FC0, imu=readout,
                           config=EstimatorConfig(inertia="imu", selfweight="model", sample_period=0.001))  # fmt: skip
    imu = EstimatorConfig(inertia="imu", sample_period=0.002)
    FlexibleLinkSensor(
        link,
        ur5e,
        flange_frame=flange,
        X_FC0=X_FC0,
        config=imu,
        imu=readout,
        imu_from_kinematics=True,
        imu_vdot_step=0.001,
    )  # two plant steps per sample: taken
    for kwargs in (
        dict(imu=readout, imu_from_kinematics=True, imu_vdot_step=0.0015),  # not a whole fraction of the period
        dict(imu=readout, imu_from_kinematics=True, imu_vdot_step=0.003),  # longer than the period
        dict(imu=readout, imu_vdot_step=0.002),  # the IMU's readings given, not computed
        dict(imu=dc.replace(readout, aligned=True), imu_from_kinematics=True, imu_vdot_step=0.002),  # needs v̇ now
        dict(imu=readout, imu_from_kinematics=True, imu_vdot_step=math.nan),
    ):
        with pytest.raises(ValueError, match=r"^FlexibleLinkSensor: imu_vdot_step=.*expected the plant's") as error:
            FlexibleLinkSensor(link, ur5e, flange_frame=flange, X_FC0=X_FC0, config=imu, **kwargs)
        assert "\n" not in str(error.value)


@pytest.mark.parametrize("case", ["imu_and_noisy_gauges", "joints_gated", "drake_kinematics"])
def test_the_packed_kernel_equals_the_kernel_it_wraps(ur5e, link, monkeypatch, case):
    """`sensor_step_flat` (the sensor's constants from packed buffers) against `sensor_step` given the same
    constants read back with numpy, at every sample of a short run: the state and the status bitwise equal (the
    46 hand-written slot indices; each configuration fills other slots: the IMU's noise and filters and the gauges'
    bridges, the joints' readout and the contact gate, Drake's kinematics)."""
    calls: list = []
    monkeypatch.setattr(
        _packed_kernel,
        "sensor_step_flat",
        checked(_packed_kernel.sensor_step_flat, _packed_kernel.sensor_step, _packed_kernel.SENSOR_CONSTANTS,
                ("state",), calls),
    )  # fmt: skip
    n3, nv = 3 * link.num_stations, ur5e.num_velocities()
    kwargs: dict = {}
    if case == "imu_and_noisy_gauges":
        config = EstimatorConfig(selfweight="model", inertia="imu", sample_period=0.002)
        kwargs = dict(
            imu=ImuReadout(sample_period=0.002, noise_stddev=(0.02,) * 3 + (0.001,) * 3, bias=(0.01,) * 6, seed=3),
            imu_from_kinematics=True,
            gauge_bridges=GaugeBridges(sample_period=0.002, bridge=np.eye(n3), bias=np.full(n3, 1e-6),
                                       sigma=np.full(n3, 1e-6), seed=5, quantum=1e-7),
        )  # fmt: skip
    elif case == "joints_gated":
        config = EstimatorConfig(selfweight="model", inertia="joints", inertia_contact_force=2.0)
        kwargs = dict(joint_motion=JointMotionReadout(sample_period=0.001))
    else:
        config = EstimatorConfig(selfweight="model")
        kwargs = dict(jit_kinematics=False)
    builder = DiagramBuilder()
    sensor = builder.AddSystem(
        FlexibleLinkSensor(link, ur5e, flange_frame=ur5e.GetFrameByName("flange"), X_FC0=X_FC0, config=config,
                           **kwargs)
    )  # fmt: skip
    strains = paper_load_solution(link, 1.357).strains().ravel()
    rng = np.random.default_rng(11)
    sources = {"strains": strains, "arm_state": np.concatenate([Q, rng.normal(0, 0.5, nv)]), "arm_position": Q,
               "arm_acceleration": rng.normal(0, 3.0, nv)}  # fmt: skip
    for name, value in sources.items():
        if sensor.HasInputPort(name):
            builder.Connect(builder.AddSystem(ConstantVectorSource(value)).get_output_port(), sensor.GetInputPort(name))
    simulator = Simulator(builder.Build())
    simulator.AdvanceTo(0.02)
    assert len(calls) >= 10  # every sample went through the check
    assert all(status == _packed_kernel.OK for status, _ in calls[1:])  # estimated in the kernel, not handed back
