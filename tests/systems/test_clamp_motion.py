"""The clamp motion sources against an independent truth: the clamp frame's pose differentiated numerically along
an analytic joint trajectory (joints source), and an analytic gyroscope/accelerometer signal (IMU source); the C++
IMU source against the per-sample Python LeafSystem it replaced."""

import math

import numpy as np
import pytest
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import BasicVector, DiagramBuilder, LeafSystem
from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput

from flexdrake.sim.models import UR5E_HOME_Q
from flexdrake.systems.clamp_motion import ClampMotionFromImu, ClampMotionFromJoints

X_FC0 = RigidTransform(RotationMatrix.MakeYRotation(-np.pi / 2), [0.0, 0.0, 0.02])
Q0 = np.array(UR5E_HOME_Q)
V0 = np.array([0.4, -0.3, 0.5, 0.2, -0.6, 0.3])  # rad/s
A = np.array([2.0, -1.5, 3.0, -2.5, 4.0, 1.0])  # rad/s², constant: v̇ is exact from a difference of v


def _q(t: float) -> np.ndarray:
    return Q0 + V0 * t + 0.5 * A * t * t


class _Trajectory(LeafSystem):
    """[q(t); v(t)] of the quadratic trajectory."""

    def __init__(self) -> None:
        super().__init__()
        self.DeclareVectorOutputPort("x", 12, self._calc)

    def _calc(self, context, out: BasicVector) -> None:
        t = context.get_time()
        out.SetFromVector(np.concatenate([_q(t), V0 + A * t]))


def _pose_C0(plant, context, q):
    plant.SetPositions(context, q)
    X = plant.GetFrameByName("flange").CalcPoseInWorld(context) @ X_FC0
    return X.translation(), X.rotation().matrix()


def _true_motion(plant, t: float, h: float = 1e-4) -> np.ndarray:
    """a_C0, ω, α in {C0} by central differences of the clamp frame's pose along the trajectory."""
    context = plant.CreateDefaultContext()
    poses = [_pose_C0(plant, context, _q(t + k * h)) for k in (-2, -1, 0, 1, 2)]
    p = [pose[0] for pose in poses]
    R = [pose[1] for pose in poses]

    def omega(k):  # ω_W at sample k from (R(k+1) − R(k−1)) / 2h · R(k)ᵀ
        W = (R[k + 1] - R[k - 1]) / (2 * h) @ R[k].T
        return np.array([W[2, 1], W[0, 2], W[1, 0]])

    a = (p[3] - 2 * p[2] + p[1]) / h**2
    alpha = (omega(3) - omega(1)) / (2 * h)
    R_C0W = R[2].T
    return np.concatenate([R_C0W @ a, R_C0W @ omega(2), R_C0W @ alpha])


def test_joints_source_equals_the_differentiated_kinematics(ur5e):
    period, tau = 1e-3, 5e-3
    builder = DiagramBuilder()
    source = builder.AddSystem(_Trajectory())
    motion = builder.AddSystem(
        ClampMotionFromJoints(
            ur5e, flange_frame=ur5e.GetFrameByName("flange"), X_FC0=X_FC0, sample_period=period,
            filter_time_constant=tau,
        )
    )  # fmt: skip
    builder.Connect(source.get_output_port(), motion.get_input_port())
    simulator = Simulator(builder.Build())
    t = 0.1  # 20 τ: the filter has converged on the constant v̇ (e^-20 of the start-up transient left)
    simulator.AdvanceTo(t)
    got = motion.get_output_port().Eval(motion.GetMyContextFromRoot(simulator.get_context()))
    # AdvanceTo(t) stops before handling the events at t: the held output is the update of t − period's sample.
    truth = _true_motion(ur5e, t - period)
    # Central differences with h = 1e-4 s: O(h²) ≈ 1e-7 relative on these smooth signals; the source's own error
    # is round-off once the filter has converged.
    np.testing.assert_allclose(got, truth, rtol=0, atol=1e-5 * np.abs(truth).max())
    assert np.linalg.norm(truth[:3]) > 1.0 and np.linalg.norm(truth[6:]) > 1.0  # a real motion, not zeros


def test_imu_source_adds_gravity_and_differentiates_omega():
    period = 1e-3
    m = np.array([0.3, 9.6, -0.2])  # specific force a − g in {C0}: the link held nearly still, gravity along −y
    g = np.array([0.0, -9.81, 0.0])
    slope = np.array([1.0, -2.0, 3.0])  # rad/s²

    class _Gyro(LeafSystem):
        def __init__(self):
            super().__init__()
            self.DeclareVectorOutputPort("w", 3, lambda c, out: out.SetFromVector(0.1 + slope * c.get_time()))

    builder = DiagramBuilder()
    imu = builder.AddSystem(ClampMotionFromImu(sample_period=period, filter_time_constant=2e-3))
    builder.Connect(builder.AddSystem(ConstantVectorSource(m)).get_output_port(), imu.GetInputPort("specific_force"))
    builder.Connect(builder.AddSystem(_Gyro()).get_output_port(), imu.GetInputPort("angular_velocity"))
    builder.Connect(builder.AddSystem(ConstantVectorSource(g)).get_output_port(), imu.GetInputPort("gravity_C0"))
    simulator = Simulator(builder.Build())
    simulator.AdvanceTo(0.05)  # 25 τ
    out = imu.get_output_port().Eval(imu.GetMyContextFromRoot(simulator.get_context()))
    np.testing.assert_allclose(out[:3], m + g, atol=1e-15)  # a_C0 = m + g, so that g − a_C0 = −m
    np.testing.assert_allclose(out[3:6], 0.1 + slope * (0.05 - period), atol=1e-12)  # the sample of t − period
    np.testing.assert_allclose(out[6:], slope, rtol=1e-9)  # a linear ω: its difference is exact


def test_bad_arguments_are_refused(ur5e):
    with pytest.raises(ValueError, match=r"filter_time_constant=-1.0; expected a time >= 0"):
        ClampMotionFromImu(sample_period=1e-3, filter_time_constant=-1.0)
    with pytest.raises(ValueError, match=r"sample_period=0.0; expected a positive time"):
        ClampMotionFromJoints(ur5e, flange_frame=ur5e.GetFrameByName("flange"), X_FC0=X_FC0, sample_period=0.0)


class _PythonClampMotionFromImu(LeafSystem):
    """The Python LeafSystem that `ClampMotionFromImu` replaced (flexdrake before the C++ Diagram), verbatim in its
    arithmetic: one periodic discrete update per sample and one at initialisation, the output held in state."""

    def __init__(self, *, sample_period: float, filter_time_constant: float) -> None:
        super().__init__()
        self._period = sample_period
        self._gain = 1.0 if filter_time_constant == 0 else 1.0 - math.exp(-sample_period / filter_time_constant)
        self._m = self.DeclareVectorInputPort("specific_force", 3)
        self._w = self.DeclareVectorInputPort("angular_velocity", 3)
        self._g = self.DeclareVectorInputPort("gravity_C0", 3)
        self._filter = self.DeclareDiscreteState(7)  # [previous ω, filtered derivative, started]
        self._motion = self.DeclareDiscreteState(9)
        self.DeclareStateOutputPort("clamp_motion", self._motion)
        self.DeclarePeriodicDiscreteUpdateEvent(sample_period, 0.0, self._update)
        self.DeclareInitializationDiscreteUpdateEvent(self._update)

    def _update(self, context, discrete_state) -> None:
        omega = self._w.Eval(context)
        state = discrete_state.get_mutable_value(self._filter)
        previous, derivative = state[:3], state[3:6]
        if state[6] > 0.5:
            derivative += self._gain * ((omega - previous) / self._period - derivative)
        state[6] = 1.0
        previous[:] = omega
        motion = discrete_state.get_mutable_value(self._motion)
        motion[:3] = self._m.Eval(context) + self._g.Eval(context)
        motion[3:6] = omega
        motion[6:] = derivative


@pytest.mark.parametrize("tau", [5e-3, 0.0])
def test_imu_source_equals_the_python_system_it_replaced(tau):
    """Both on the same smooth, time-varying m, ω and g (sinusoids at 0.5–3 Hz, sampled at 500 Hz), logged every
    1 ms for 1 s: equal to 1e-12 of the output's scale (the same arithmetic in another order: (1 − γ)α + γΔ
    against α + γ(Δ − α)) from the sample of t = 0 on. Before it, at initialisation, the Python system had sampled
    its inputs already; the Diagram outputs zeros (the documented difference)."""
    period = 2e-3

    class _Signals(LeafSystem):
        def __init__(self):
            super().__init__()
            w = 2 * np.pi * np.array([0.5, 1.3, 3.0])
            self.DeclareVectorOutputPort(
                "m", 3, lambda c, o: o.SetFromVector(4 * np.sin(w * c.get_time()) + [0, 0, 9.8])
            )
            self.DeclareVectorOutputPort("w", 3, lambda c, o: o.SetFromVector(2 * np.cos(w * c.get_time() + 0.3)))
            self.DeclareVectorOutputPort("g", 3, lambda c, o: o.SetFromVector([0.1 * np.sin(c.get_time()), 0, -9.81]))

    builder = DiagramBuilder()
    signals = builder.AddSystem(_Signals())
    systems = [
        builder.AddSystem(ClampMotionFromImu(sample_period=period, filter_time_constant=tau)),
        builder.AddSystem(_PythonClampMotionFromImu(sample_period=period, filter_time_constant=tau)),
    ]
    logs = []
    for system in systems:
        for port, signal in (("specific_force", "m"), ("angular_velocity", "w"), ("gravity_C0", "g")):
            builder.Connect(signals.GetOutputPort(signal), system.GetInputPort(port))
        logs.append(LogVectorOutput(system.GetOutputPort("clamp_motion"), builder, 1e-3))
    simulator = Simulator(builder.Build())
    simulator.AdvanceTo(1.0)
    new, old = (log.FindLog(simulator.get_context()) for log in logs)
    assert new.sample_times()[0] == 0.0  # the initialisation publish: zeros against the Python system's sample
    np.testing.assert_array_equal(new.data()[:, 0], 0.0)
    assert np.abs(old.data()[:, 0]).max() > 1.0
    scale = np.abs(old.data()).max()
    np.testing.assert_allclose(new.data()[:, 1:], old.data()[:, 1:], rtol=0, atol=1e-12 * scale)
    assert np.abs(old.data()[6:, 2:]).max() > 1.0  # α is exercised, not zero
