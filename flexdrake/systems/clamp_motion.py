"""The clamp frame's motion [a_C0, ω, α] in {C0}, the body-force model's input (docs/math.md section 3.8).

Two sources, each sampling at the gauges' period and holding its output (served by C++):

- `ClampMotionFromJoints`: from the arm's joint state [q; v] through the arm-only control plant, for users without
  an IMU. The joint accelerations v̇ come from a finite difference of v between samples, low-passed with time
  constant τ: the output lags the arm by about τ + one sample period / 2 (stated, not hidden: a faster filter passes
  more of the joints' measurement noise).
- `ClampMotionFromImu`: from an IMU at the clamp, which measures the specific force m = a − g (Drake's
  `Accelerometer`: proper acceleration) and ω, both in {C0}: a_C0 = m + g_C0 with the gravity the estimator uses,
  so that the body-force model's g − a_C0 = −m exactly; α by the same filtered difference of ω. A Diagram of three
  Drake C++ primitives: no Python at all.

`ClampMotionFromJoints` stays a Python LeafSystem (one periodic update per sample): its Jacobian and bias
acceleration of C0 need the control plant's kinematics at the sampled (q, v), and no Drake C++ system computes a
frame's spatial acceleration from given (q, v, v̇) (MultibodyPlant's acceleration ports are its own forward
dynamics), so there is no C++ path for it.

**Timing** (both sources). At each sample instant t_k = k·T the source samples its inputs (their values before
the instant's discrete updates) and holds [a_C0, ω, α] of that sample until t_(k+1); the difference-based terms
(α; for the joints also J v̇) are zero until the second sample, there being no earlier one to difference. A
consumer updating at t_k (such as the fused sensor, whose unrestricted update comes before the discrete ones) reads
the sample of t_(k−1): one sample period older than the strains. Before the first sample: `ClampMotionFromJoints`
also samples at initialisation; `ClampMotionFromImu` outputs zeros (the arm at rest).

The output vector, size 9: [a_C0 (m/s²), ω (rad/s), α (rad/s²)], all expressed in {C0}, as
`FlexibleLinkEstimator`'s `clamp_motion` input and `LinkEstimator.estimate(..., clamp_motion=)` take it.
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.math import RigidTransform
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import Frame, JacobianWrtVariable
from pydrake.systems.framework import Context, Diagram, DiagramBuilder, DiscreteValues, LeafSystem
from pydrake.systems.primitives import DiscreteDerivative, LinearSystem, Multiplexer

__all__ = ["ClampMotionFromImu", "ClampMotionFromJoints"]


class _FilteredDerivative:
    """d/dt of a sampled signal: the finite difference between samples, low-passed (first order, time constant τ).

    Its state lives in the owning system's discrete state: [previous value (n), filtered derivative (n), started]."""

    def __init__(self, size: int, period: float, time_constant: float, where: str) -> None:
        if not (math.isfinite(period) and period > 0):
            raise ValueError(f"{where}: sample_period={period!r}; expected a positive time (s)")
        if not (math.isfinite(time_constant) and time_constant >= 0):
            raise ValueError(f"{where}: filter_time_constant={time_constant!r}; expected a time >= 0 (s)")
        self.size = size
        self.period = period
        self.gain = 1.0 if time_constant == 0 else 1.0 - math.exp(-period / time_constant)

    def initial_state(self) -> np.ndarray:
        return np.zeros(2 * self.size + 1)

    def step(self, state: np.ndarray, value: np.ndarray) -> np.ndarray:
        """Updates `state` in place with the new sample `value`; returns the filtered derivative (a view)."""
        n = self.size
        previous, derivative = state[:n], state[n : 2 * n]
        if state[2 * n] > 0.5:
            derivative += self.gain * ((value - previous) / self.period - derivative)
        state[2 * n] = 1.0
        previous[:] = value
        return derivative


class ClampMotionFromJoints(LeafSystem):
    """[a_C0, ω, α] of the clamp frame {C0}, in {C0}, from the arm's joint state through its kinematics.

    .. pydrake_system::

        name: ClampMotionFromJoints
        input_ports:
        - arm_state
        output_ports:
        - clamp_motion

    `arm_state` is [q; v] of `control_plant`. The output is held in state (C++-served): A_WC0 = J_WC0 v̇ + Ȧ(q, v)
    from Drake's Jacobian and bias acceleration of the point C0 fixed to the flange, ω from J v, with v̇ the filtered
    difference of v (module docstring).
    """

    def __init__(
        self,
        control_plant: MultibodyPlant,
        *,
        flange_frame: Frame,
        X_FC0: RigidTransform,
        sample_period: float,
        filter_time_constant: float = 0.01,
    ) -> None:
        """Args:
        control_plant: the arm alone, finalised; flange_frame: its frame F that {C0} is fixed to; X_FC0: {C0} in F.
        sample_period: the update period (s), the gauges'.
        filter_time_constant: τ (s) of the v̇ low-pass; 0 for the raw difference.
        """
        super().__init__()
        if not control_plant.is_finalized():
            raise ValueError("ClampMotionFromJoints: control_plant must be finalised")
        if not isinstance(flange_frame, Frame) or flange_frame.GetParentPlant() is not control_plant:
            raise ValueError(f"ClampMotionFromJoints: flange_frame={flange_frame!r} must be a frame of control_plant")
        self._plant = control_plant
        self._plant_context = control_plant.CreateDefaultContext()
        self._flange = flange_frame
        self._world = control_plant.world_frame()
        self._R_FC0 = X_FC0.rotation().matrix()
        self._p_FC0 = X_FC0.translation()
        nq, nv = control_plant.num_positions(), control_plant.num_velocities()
        self._nq = nq
        self._derivative = _FilteredDerivative(nv, sample_period, filter_time_constant, "ClampMotionFromJoints")
        self._state_input = self.DeclareVectorInputPort("arm_state", nq + nv)
        self._filter = self.DeclareDiscreteState(self._derivative.initial_state())
        self._motion = self.DeclareDiscreteState(9)
        self.DeclareStateOutputPort("clamp_motion", self._motion)
        self.DeclarePeriodicDiscreteUpdateEvent(sample_period, 0.0, self._update)
        self.DeclareInitializationDiscreteUpdateEvent(self._update)

    def _update(self, context: Context, discrete_state: DiscreteValues) -> None:
        x = self._state_input.Eval(context)
        q, v = x[: self._nq], x[self._nq :]
        vdot = self._derivative.step(discrete_state.get_mutable_value(self._filter), v)
        plant, ctx = self._plant, self._plant_context
        plant.SetPositions(ctx, q)
        plant.SetVelocities(ctx, v)
        J = plant.CalcJacobianSpatialVelocity(
            ctx, JacobianWrtVariable.kV, self._flange, self._p_FC0, self._world, self._world
        )
        bias = plant.CalcBiasSpatialAcceleration(
            ctx, JacobianWrtVariable.kV, self._flange, self._p_FC0, self._world, self._world
        ).get_coeffs()
        A = J @ vdot + bias  # [α; a] of C0 in the world
        R_C0W = (self._flange.CalcRotationMatrixInWorld(ctx).matrix() @ self._R_FC0).T
        motion = discrete_state.get_mutable_value(self._motion)
        motion[:3] = R_C0W @ A[3:]
        motion[3:6] = R_C0W @ (J[:3] @ v)
        motion[6:] = R_C0W @ A[:3]


class ClampMotionFromImu(Diagram):
    """[a_C0, ω, α] of the clamp frame {C0}, in {C0}, from an IMU at the clamp, in C++.

    .. pydrake_system::

        name: ClampMotionFromImu
        input_ports:
        - specific_force
        - angular_velocity
        - gravity_C0
        output_ports:
        - clamp_motion

    `specific_force` m = a − g at C0 (an accelerometer's proper acceleration, Drake's `Accelerometer`), and
    `angular_velocity` ω (a gyroscope, Drake's `Gyroscope`), both expressed in {C0}; `gravity_C0` the gravity the
    estimator is given. Output: a_C0 = m + g_C0 and ω of the last sample instant, and α, the difference of ω
    between the last two samples divided by T, low-passed (first order, time constant τ: α_k = α_(k−1) +
    γ (Δ_k − α_(k−1)), γ = 1 − exp(−T/τ)); the module docstring gives the timing. Before the first sample (at
    initialisation, before the events of t = 0) the output is zero: Drake's discrete systems start from their
    default state, and a zero a_C0, ω, α is the arm at rest.

    Inside: `difference` (Drake's `DiscreteDerivative` of ω, period T, its initial transient suppressed: zero
    until two samples), `inputs` (`Multiplexer`: [m; g_C0; ω; Δ]) and `motion`, a discrete `LinearSystem` of period
    T whose state is [a_C0; ω; α_(k−1)]: at t_k it stores m + g_C0, ω and the filtered difference of the previous
    sample; its output [a_C0; ω; (1 − γ) α_(k−1) + γ Δ_k] (the last through feedthrough of the difference, itself a
    state) is α_k after the update of t_k, with no extra sample of delay.
    """

    def __init__(self, *, sample_period: float, filter_time_constant: float = 0.005) -> None:
        """Args: sample_period: the update period (s), the gauges'; filter_time_constant: τ (s) of the α low-pass."""
        super().__init__()
        gain = _FilteredDerivative(3, sample_period, filter_time_constant, "ClampMotionFromImu").gain
        builder = DiagramBuilder()
        I, Z = np.eye(3), np.zeros((3, 3))
        # [a_C0; ω] held: x⁺ = [m + g_C0; ω], y = x (no feedthrough, so reading the output never evaluates the IMU).
        held = builder.AddNamedSystem(
            "held",
            LinearSystem(
                np.zeros((6, 6)), np.block([[I, I, Z], [Z, Z, I]]), np.eye(6), np.zeros((6, 9)), sample_period
            ),
        )
        inputs = builder.AddNamedSystem("inputs", Multiplexer([3, 3, 3]))
        builder.Connect(inputs.get_output_port(), held.get_input_port())
        difference = builder.AddNamedSystem("difference", DiscreteDerivative(3, sample_period, True))
        # α: state α_(k−1); output (1 − γ) α_(k−1) + γ Δ_k, fed through from the difference's state-held output.
        alpha = builder.AddNamedSystem(
            "alpha", LinearSystem((1 - gain) * I, gain * I, (1 - gain) * I, gain * I, sample_period)
        )
        builder.Connect(difference.get_output_port(), alpha.get_input_port())
        outputs = builder.AddNamedSystem("outputs", Multiplexer([6, 3]))
        builder.Connect(held.get_output_port(), outputs.get_input_port(0))
        builder.Connect(alpha.get_output_port(), outputs.get_input_port(1))
        builder.ExportInput(inputs.get_input_port(0), "specific_force")
        builder.ExportInput(inputs.get_input_port(1), "gravity_C0")
        omega = builder.ExportInput(inputs.get_input_port(2), "angular_velocity")
        builder.ConnectInput(omega, difference.get_input_port())
        builder.ExportOutput(outputs.get_output_port(), "clamp_motion")
        builder.BuildInto(self)
