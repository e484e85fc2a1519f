"""A task schedule for hybrid position/force control: phases of motion and force setpoints, as a Drake source.

A schedule is a start pose of the task frame and a list of `TaskPhase`s. Each phase moves the desired
task-frame origin to `position` (world, m) with a smooth (minimum-jerk) profile over `duration`, ramps the desired
press wrench to `wrench_T` over `force_ramp`, and selects which axes are force-controlled. The orientation of T
is the start pose's unless a phase gives `rpy_WT`: then it turns from the previous orientation to that one about a
fixed axis, with the phase's profile (a pivot about T's origin when the position is kept, e.g. reorienting the arm
while the tip stays in contact). `TaskScheduleSource` evaluates it at the context time; its outputs match the inputs
of `HybridPositionForceController`.
"""

import dataclasses as dc

import numpy as np
from pydrake.common.eigen_geometry import AngleAxis
from pydrake.common.value import AbstractValue, Value
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix
from pydrake.systems.framework import BasicVector, Context, LeafSystem, ValueProducer

__all__ = ["TaskPhase", "TaskSchedule", "TaskScheduleSource"]


@dc.dataclass
class TaskPhase:
    """One phase of a schedule (loadable with yaml_load_typed)."""

    name: str = "hold"
    """A label for logs and plots."""
    duration: float = 1.0
    """Length of the phase (s)."""
    position: list[float] | None = None
    """Desired task-frame origin at the end of the phase, in world (m); None keeps the previous one."""
    wrench_T: list[float] = dc.field(default_factory=lambda: [0.0] * 6)
    """Desired press wrench [m; f] at T's origin in T axes at the end of the force ramp (N·m, N)."""
    force_ramp: float = 0.0
    """Time over which the wrench setpoint moves linearly from the previous phase's to this one's (s)."""
    force_axes: list[bool] = dc.field(default_factory=lambda: [False] * 6)
    """Force-controlled axes [rx, ry, rz, x, y, z] of T during the phase."""
    profile: str = "min_jerk"
    """Position profile: "min_jerk" (rest to rest) or "linear" (constant speed, e.g. a slide)."""
    rpy_WT: list[float] | None = None
    """Desired orientation of T in world at the end of the phase, roll-pitch-yaw (rad); None keeps the previous one.
    The rotation between the two is about one fixed axis, timed by `profile` like the position."""


@dc.dataclass
class TaskSchedule:
    """The whole schedule: evaluated by time; `phases` run one after the other from t = 0.

    (This module has no `from __future__ import annotations`: the YAML loader reads the field types at run time.)
    """

    start_position: list[float] = dc.field(default_factory=lambda: [0.0, 0.0, 0.0])
    """Task-frame origin at t = 0 (world, m)."""
    rpy_WT: list[float] = dc.field(default_factory=lambda: [0.0, 0.0, 0.0])
    """Orientation of the task frame in world, roll-pitch-yaw (rad)."""
    phases: list[TaskPhase] = dc.field(default_factory=list)

    def validate(self) -> None:
        for k, phase in enumerate(self.phases):
            where = f"TaskSchedule.phases[{k}] ({phase.name!r})"
            if not phase.duration > 0:
                raise ValueError(f"{where}: duration={phase.duration!r}; expected > 0 (s)")
            if phase.position is not None and len(phase.position) != 3:
                raise ValueError(f"{where}: position={phase.position!r}; expected 3 numbers (m)")
            if phase.rpy_WT is not None and (
                len(phase.rpy_WT) != 3 or not np.all(np.isfinite(np.asarray(phase.rpy_WT, dtype=float)))
            ):
                raise ValueError(f"{where}: rpy_WT={phase.rpy_WT!r}; expected 3 finite angles (rad) or null")
            if len(phase.wrench_T) != 6 or len(phase.force_axes) != 6:
                raise ValueError(f"{where}: wrench_T and force_axes need 6 entries [rx, ry, rz, x, y, z]")
            if phase.profile not in ("min_jerk", "linear"):
                raise ValueError(f"{where}: profile={phase.profile!r}; expected 'min_jerk' or 'linear'")
            if not 0 <= phase.force_ramp <= phase.duration:
                raise ValueError(
                    f"{where}: force_ramp={phase.force_ramp!r}; expected 0 <= force_ramp <= duration="
                    f"{phase.duration!r} (s): a ramp that outlasts its phase would step at the phase's end"
                )

    @property
    def duration(self) -> float:
        return float(sum(p.duration for p in self.phases))

    def phase_start(self, index: int) -> float:
        """Start time of phase `index` (s)."""
        return float(sum(p.duration for p in self.phases[:index]))

    def phase_index(self, name: str) -> int:
        """Index of the first phase called `name`."""
        for k, p in enumerate(self.phases):
            if p.name == name:
                return k
        raise ValueError(f"TaskSchedule: no phase named {name!r}; phases are {[p.name for p in self.phases]}")

    def phase_at(self, t: float) -> int:
        """Index of the phase running at time t (the last one after the end)."""
        ends = np.cumsum([p.duration for p in self.phases])
        return int(min(np.searchsorted(ends, t, side="right"), len(self.phases) - 1))

    @staticmethod
    def _profile(phase: TaskPhase, tau: float) -> tuple[float, float]:
        """(s, ds/dt) of `phase`'s profile at normalised time τ ∈ [0, 1]."""
        inside = 0.0 <= tau < 1.0  # the phase starting at t has its velocity at t (no zero sample there)
        if phase.profile == "linear":
            return tau, (1.0 / phase.duration if inside else 0.0)
        # minimum jerk: s(τ) = 10τ³ − 15τ⁴ + 6τ⁵
        return tau**3 * (10 - 15 * tau + 6 * tau * tau), (
            30 * tau * tau * (1 - tau) ** 2 / phase.duration if inside else 0.0
        )

    def evaluate(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(p_WT (3), v_WT (3), wrench_T (6), force_axes (6)) at time t."""
        p = np.asarray(self.start_position, dtype=float)
        wrench = np.zeros(6)
        t0 = 0.0
        for k, phase in enumerate(self.phases):
            target = p if phase.position is None else np.asarray(phase.position, dtype=float)
            w_target = np.asarray(phase.wrench_T, dtype=float)
            last = k == len(self.phases) - 1
            if t < t0 + phase.duration or last:
                tau = float(np.clip((t - t0) / phase.duration, 0.0, 1.0))
                s, ds = self._profile(phase, tau)
                ramp = 1.0 if phase.force_ramp == 0 else float(np.clip((t - t0) / phase.force_ramp, 0.0, 1.0))
                return (
                    p + s * (target - p),
                    ds * (target - p),
                    wrench + ramp * (w_target - wrench),
                    np.asarray(phase.force_axes, dtype=float),
                )
            p, wrench, t0 = target, w_target, t0 + phase.duration
        return p, np.zeros(3), wrench, np.zeros(6)

    def orientation(self, t: float) -> tuple[RotationMatrix, np.ndarray]:
        """(R_WT, w_WT (3, rad/s)): T's desired orientation in world and its angular velocity at time t."""
        R = RollPitchYaw(self.rpy_WT).ToRotationMatrix()
        t0 = 0.0
        for k, phase in enumerate(self.phases):
            target = R if phase.rpy_WT is None else RollPitchYaw(phase.rpy_WT).ToRotationMatrix()
            if t < t0 + phase.duration or k == len(self.phases) - 1:
                s, ds = self._profile(phase, float(np.clip((t - t0) / phase.duration, 0.0, 1.0)))
                turn = (R.inverse() @ target).ToAngleAxis()  # in the previous orientation's axes
                axis_W = R.matrix() @ turn.axis()
                return R @ RotationMatrix(AngleAxis(s * turn.angle(), turn.axis())), ds * turn.angle() * axis_W
            R, t0 = target, t0 + phase.duration
        return R, np.zeros(3)


class TaskScheduleSource(LeafSystem):
    """Desired task-frame pose, velocity, press wrench and force selection from a `TaskSchedule`.

    .. pydrake_system::

        name: TaskScheduleSource
        output_ports:
        - X_WT_desired
        - V_WT_desired
        - F_desired_T
        - force_selection
        - phase
    """

    def __init__(self, schedule: TaskSchedule) -> None:
        super().__init__()
        if not schedule.phases:
            raise ValueError("TaskScheduleSource: schedule.phases is empty; expected at least one phase")
        schedule.validate()
        self._schedule = schedule
        # One evaluation per time serves all four outputs.
        self._cache = self.DeclareCacheEntry(
            "setpoints",
            ValueProducer(
                allocate=lambda: AbstractValue.Make((np.zeros(3), np.zeros(3), np.zeros(6), np.zeros(6), None, None)),
                calc=lambda c, value: value.set_value(
                    self._schedule.evaluate(c.get_time()) + self._schedule.orientation(c.get_time())
                ),
            ),
            prerequisites_of_calc={self.time_ticket()},
        )
        time = {self._cache.ticket()}
        self.DeclareAbstractOutputPort(
            "X_WT_desired",
            lambda: Value(RigidTransform()),
            lambda c, out: out.set_value(RigidTransform(self._eval(c)[4], self._eval(c)[0])),
            prerequisites_of_calc=time,
        )
        self.DeclareVectorOutputPort(
            "V_WT_desired",
            6,
            lambda c, out: out.SetFromVector(np.concatenate([self._eval(c)[5], self._eval(c)[1]])),
            prerequisites_of_calc=time,
        )
        self.DeclareVectorOutputPort(
            "F_desired_T", 6, lambda c, out: out.SetFromVector(self._eval(c)[2]), prerequisites_of_calc=time
        )
        self.DeclareVectorOutputPort(
            "force_selection", 6, lambda c, out: out.SetFromVector(self._eval(c)[3]), prerequisites_of_calc=time
        )
        self.DeclareVectorOutputPort(
            "phase",
            BasicVector(1),
            lambda c, out: out.SetAtIndex(0, schedule.phase_at(c.get_time())),
            prerequisites_of_calc={self.time_ticket()},
        )

    @property
    def schedule(self) -> TaskSchedule:
        return self._schedule

    def _eval(self, context: Context) -> tuple:
        return self._cache.Eval(context)
