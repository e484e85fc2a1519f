"""A task schedule for hybrid position/force control: phases of motion and force setpoints, as a Drake source.

A schedule is a start pose of the task frame and a list of `TaskPhase`s. Each phase moves the desired
task-frame origin to `position` (world, m) with a smooth (minimum-jerk) profile over `duration`, ramps the desired
press wrench to `wrench_T` over `force_ramp`, and selects which axes are force-controlled. The orientation of T
is the start pose's unless a phase gives `rpy_WT`: then it turns from the previous orientation to that one about a
fixed axis, with the phase's profile (a pivot about T's origin when the position is kept, e.g. reorienting the arm
while the tip stays in contact). `TaskScheduleSource` evaluates it at the context time, its vector outputs in C++
(the schedule is an exact piecewise polynomial of time); its outputs match the inputs of
`HybridPositionForceController`.
"""

import dataclasses as dc
import math

import numpy as np
from pydrake.common.eigen_geometry import AngleAxis
from pydrake.common.value import AbstractValue, Value
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix
from pydrake.polynomial import Polynomial
from pydrake.systems.framework import Context, Diagram, DiagramBuilder, LeafSystem, ValueProducer
from pydrake.systems.primitives import Demultiplexer, TrajectorySource
from pydrake.trajectories import PiecewisePolynomial

__all__ = [
    "TASK_VECTOR_LAYOUT",
    "TASK_VECTOR_SIZE",
    "TaskPhase",
    "TaskSchedule",
    "TaskScheduleSource",
    "schedule_trajectory",
]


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


# Rows of the schedule's trajectory, in order: V_WT_desired [ω_WT (3), v_WT (3)], F_desired_T (6), force_selection
# (6), phase (1), [p_WT (3), R_k (9, row-major: the phase's start orientation, constant in the phase)], ϑ (1): the
# angle turned so far in the phase about its fixed axis. Without a turn (ϑ ≡ 0) [p_WT; R_k] is
# `X_WT_desired_vector` exactly.
_ROW_GROUPS = (("V_WT_desired", 6), ("F_desired_T", 6), ("force_selection", 6), ("phase", 1),
               ("X_WT_desired_vector", 12), ("theta", 1))  # fmt: skip
_SPLIT = [size for _, size in _ROW_GROUPS]  # the `outputs` Demultiplexer's
_ROWS = sum(_SPLIT)
_STARTS = dict(zip((name for name, _ in _ROW_GROUPS), np.cumsum([0, *_SPLIT[:-1]]).tolist(), strict=True))
_THETA = _STARTS["theta"]
_W, _V = _STARTS["V_WT_desired"], _STARTS["V_WT_desired"] + 3  # ω_WT's first row, v_WT's
_F, _SELECTION, _PHASE = _STARTS["F_desired_T"], _STARTS["force_selection"], _STARTS["phase"]
_P, _R = _STARTS["X_WT_desired_vector"], _STARTS["X_WT_desired_vector"] + 3  # p_WT's first row, R_k's
TASK_VECTOR_SIZE = _ROWS
TASK_VECTOR_LAYOUT = {name: slice(_STARTS[name], _STARTS[name] + size) for name, size in _ROW_GROUPS if name != "theta"}
"""The rows of `TaskScheduleSource`'s `task_vector` (offered by a schedule that never turns T): the four vector
ports and `phase` in one vector, for a reader that reads them all at each update (one port read instead of five);
the last row is the turned angle, 0."""
_HOLD = 1.0  # s: the constant segment after the schedule's end (a PiecewisePolynomial holds its end value beyond)


def _shifted(coefficients: np.ndarray, delta: float) -> np.ndarray:
    """Ascending coefficients of q(u) = c(δ + u), c given by ascending `coefficients`."""
    composed = np.polynomial.Polynomial(coefficients)(np.polynomial.Polynomial([delta, 1.0]))
    return np.pad(composed.coef, (0, max(0, len(coefficients) - len(composed.coef))))


def _profile_coefficients(phase: TaskPhase) -> tuple[np.ndarray, np.ndarray]:
    """Ascending coefficients in the phase's local time u = t − t0 of s(u) and ds/dt (u), `TaskSchedule._profile`."""
    d = phase.duration
    if phase.profile == "linear":
        return np.array([0.0, 1.0 / d]), np.array([1.0 / d])
    s = np.array([0.0, 0.0, 0.0, 10.0 / d**3, -15.0 / d**4, 6.0 / d**5])  # 10τ³ − 15τ⁴ + 6τ⁵
    return s, np.polynomial.polynomial.polyder(s)


class _PhaseOrientation:
    """A phase's start orientation R_k, its turn's axis (in R_k's axes) and angle (`TaskSchedule.orientation`)."""

    def __init__(self, R: RotationMatrix, target: RotationMatrix) -> None:
        self.R = R
        if np.array_equal(R.matrix(), target.matrix()):  # no turn: exactly none (R_k, not R_k · exp of round-off)
            self.axis, self.angle = np.array([0.0, 0.0, 1.0]), 0.0
        else:
            turn = (R.inverse() @ target).ToAngleAxis()
            self.axis, self.angle = turn.axis(), turn.angle()
        self.axis_W = R.matrix() @ self.axis


def schedule_trajectory(schedule: TaskSchedule) -> tuple[PiecewisePolynomial, list[_PhaseOrientation]]:
    """The schedule as an exact piecewise polynomial of time (rows `_ROWS`) and each phase's orientation data.

    Breaks at every phase start and at the end of every force ramp shorter than its phase; within a segment the
    position is the phase's quintic (min-jerk) or line, v its derivative, ω = ṡ θ (R_k u_k), ϑ = s θ, the wrench
    linear (ramp) or constant, the selection and phase index constant; one constant segment from the end on. A
    break belongs to the segment that starts there, as in `TaskSchedule.evaluate` (t < t0 + duration)."""
    p = np.asarray(schedule.start_position, dtype=float)
    wrench = np.zeros(6)
    R = RollPitchYaw(schedule.rpy_WT).ToRotationMatrix()
    breaks: list[float] = []
    segments: list[np.ndarray] = []
    orientations: list[_PhaseOrientation] = []
    t0 = 0.0
    for k, phase in enumerate(schedule.phases):
        target = p if phase.position is None else np.asarray(phase.position, dtype=float)
        w_target = np.asarray(phase.wrench_T, dtype=float)
        R_target = R if phase.rpy_WT is None else RollPitchYaw(phase.rpy_WT).ToRotationMatrix()
        turn = _PhaseOrientation(R, R_target)
        orientations.append(turn)
        s, ds = _profile_coefficients(phase)
        ramp = phase.force_ramp
        starts = [0.0] + ([ramp] if 0.0 < ramp < phase.duration else [])
        for delta in starts:
            rows = [np.zeros(1)] * _ROWS
            s_k, ds_k = _shifted(s, delta), _shifted(ds, delta)
            for i in range(3):
                rows[_W + i] = ds_k * turn.angle * turn.axis_W[i]
                rows[_V + i] = ds_k * (target[i] - p[i])
                rows[_P + i] = np.concatenate([[p[i]], np.zeros(len(s_k) - 1)]) + s_k * (target[i] - p[i])
            for i, r in enumerate(turn.R.matrix().ravel()):
                rows[_R + i] = np.array([r])
            for i in range(6):
                if ramp > 0.0 and delta == 0.0:  # the ramp, linear from the previous phase's wrench
                    rows[_F + i] = np.array([wrench[i], (w_target[i] - wrench[i]) / ramp])
                else:
                    rows[_F + i] = np.array([w_target[i]])
                rows[_SELECTION + i] = np.array([float(phase.force_axes[i])])
            rows[_PHASE] = np.array([float(k)])
            rows[_THETA] = s_k * turn.angle
            breaks.append(t0 + delta)
            segments.append(_polynomial_column(rows))
        p, wrench, R, t0 = target, w_target, R_target, t0 + phase.duration
    last, last_turn = schedule.phases[-1], orientations[-1]  # its start orientation and whole turn: the end's
    rows = [np.zeros(1)] * _ROWS  # at rest (V_WT_desired 0) at the end's pose, wrench, selection and phase
    for i in range(3):
        rows[_P + i] = np.array([p[i]])
    for i, r in enumerate(last_turn.R.matrix().ravel()):
        rows[_R + i] = np.array([r])
    for i in range(6):
        rows[_F + i] = np.array([wrench[i]])
        rows[_SELECTION + i] = np.array([float(last.force_axes[i])])
    rows[_PHASE] = np.array([float(len(schedule.phases) - 1)])
    rows[_THETA] = np.array([last_turn.angle])
    breaks += [t0, t0 + _HOLD]
    segments.append(_polynomial_column(rows))
    return PiecewisePolynomial(segments, breaks), orientations


def _polynomial_column(rows: list[np.ndarray]) -> np.ndarray:
    column = np.empty((len(rows), 1), dtype=object)
    for i, c in enumerate(rows):
        column[i, 0] = Polynomial(np.asarray(c, dtype=float))
    return column


class _TaskPose(LeafSystem):
    """X_WT_desired from the schedule trajectory's row: p_WT and R_WT = R_k · exp(ϑ u_k), k the phase.

    The pose is computed as the vector [p (3); R row-major (9)] with numpy (Rodrigues' formula, R_k and the turn's
    skew matrix precomputed per phase): the controller reads that vector every control step; the RigidTransform
    output is built from it only when read."""

    def __init__(self, orientations: list[_PhaseOrientation]) -> None:
        super().__init__()
        # Per phase: R_k, R_k K and R_k K², K the skew matrix of its unit turn axis u_k, flattened row-major:
        # R_k exp(ϑ u_k) = R_k + sin ϑ R_k K + (1 − cos ϑ) R_k K² (Rodrigues), three 9-vectors per sample.
        self._turns = []
        for turn in orientations:
            u = np.asarray(turn.axis, dtype=float)
            K = np.array([[0.0, -u[2], u[1]], [u[2], 0.0, -u[0]], [-u[1], u[0], 0.0]])
            R_k = turn.R.matrix()
            self._turns.append(np.stack([R_k.ravel(), (R_k @ K).ravel(), (R_k @ K @ K).ravel()]))  # (3, 9)
        self._coefficients = np.empty(3)  # [1, sin ϑ, 1 − cos ϑ]
        self._input = self.DeclareVectorInputPort("schedule", _ROWS)
        self._cache = self.DeclareCacheEntry(
            "pose",
            ValueProducer(allocate=lambda: AbstractValue.Make(np.zeros(12)), calc=self._calc_pose),
            prerequisites_of_calc={self._input.ticket()},
        )
        pose = {self._cache.ticket()}
        self.DeclareAbstractOutputPort(
            "X_WT_desired",
            lambda: Value(RigidTransform()),
            lambda c, out: out.set_value(_pose_from_vector(self._cache.Eval(c))),
            prerequisites_of_calc=pose,
        )
        self.DeclareVectorOutputPort(
            "X_WT_desired_vector",
            12,
            lambda c, out: out.SetFromVector(self._cache.Eval(c)),
            prerequisites_of_calc=pose,
        )

    def _calc_pose(self, context: Context, value: AbstractValue) -> None:
        y = self._input.Eval(context)
        turn, angle, a = self._turns[int(y[_PHASE] + 0.5)], y[_THETA], self._coefficients
        a[0], a[1], a[2] = 1.0, math.sin(angle), 1.0 - math.cos(angle)
        pose = value.get_mutable_value()  # [p; R row-major], written in place
        pose[:3] = y[_P:_R]
        np.dot(a, turn, out=pose[3:])


def _pose_from_vector(vector: np.ndarray) -> RigidTransform:
    return RigidTransform(RotationMatrix(vector[3:].reshape(3, 3)), vector[:3])


class TaskScheduleSource(Diagram):
    """Desired task-frame pose, velocity, press wrench and force selection from a `TaskSchedule`.

    .. pydrake_system::

        name: TaskScheduleSource
        output_ports:
        - X_WT_desired
        - V_WT_desired
        - F_desired_T
        - force_selection
        - phase
        - X_WT_desired_vector
        - task_vector (without a turn)

    `X_WT_desired` (RigidTransform), `V_WT_desired` ([ω; v] of T in world, 6), `F_desired_T` ([m; f] in T, 6),
    `force_selection` (6, 1 for a force-controlled axis), `phase` (the running phase's index) and
    `X_WT_desired_vector` ([p_WT; R_WT row-major], 12): `TaskSchedule.evaluate` and `orientation` at the context's
    time, at any time (nothing is held or sampled: a reader between control instants sees the schedule of its
    own instant; at the last phase's end instant itself, `evaluate`'s τ = (t − t0)/d can round to just below 1 and
    keep that phase's feed-forward velocity for that one instant, where this source is already at rest).

    Inside: `trajectory`, a C++ `TrajectorySource` of the schedule as an exact piecewise polynomial
    (`schedule_trajectory`: min-jerk positions are quintics, linear slides and force ramps lines, selections and
    the phase constants; the orientation as the phase's start orientation R_k, constant, and ϑ, the angle turned
    about the phase's fixed axis, polynomial too) → `outputs` (`Demultiplexer`): the vector ports, in C++; `pose`
    (a Python LeafSystem: R_WT = R_k · exp(ϑ u_k), which is not polynomial, and the abstract RigidTransform), one
    cache entry per time read. A schedule that never turns T (no phase's `rpy_WT` differs from the orientation
    before it) has R_WT = R_k: its `X_WT_desired_vector` is the trajectory's [p_WT; R_k] rows, served in C++ (no
    Python per read, the same numbers), and `pose` serves only the RigidTransform. Such a schedule also offers
    `task_vector` (`TASK_VECTOR_SIZE`): the trajectory's rows themselves, `V_WT_desired`, `F_desired_T`,
    `force_selection`, `phase` and `X_WT_desired_vector` at the rows of `TASK_VECTOR_LAYOUT`, so that a controller
    reads its targets in one port read.
    """

    def __init__(self, schedule: TaskSchedule) -> None:
        super().__init__()
        if not schedule.phases:
            raise ValueError("TaskScheduleSource: schedule.phases is empty; expected at least one phase")
        schedule.validate()
        self._schedule = schedule
        trajectory, orientations = schedule_trajectory(schedule)
        builder = DiagramBuilder()
        source = builder.AddNamedSystem("trajectory", TrajectorySource(trajectory, 0, True))
        outputs = builder.AddNamedSystem("outputs", Demultiplexer(_SPLIT))
        pose = builder.AddNamedSystem("pose", _TaskPose(orientations))
        builder.Connect(source.get_output_port(), outputs.get_input_port())
        builder.Connect(source.get_output_port(), pose.get_input_port())
        builder.ExportOutput(pose.GetOutputPort("X_WT_desired"), "X_WT_desired")
        for i, name in enumerate(("V_WT_desired", "F_desired_T", "force_selection", "phase")):
            builder.ExportOutput(outputs.get_output_port(i), name)
        self._turns = any(turn.angle != 0.0 for turn in orientations)
        # Without a turn the trajectory's [p_WT; R_k] rows are the pose vector itself, served in C++.
        vector = pose.GetOutputPort("X_WT_desired_vector") if self._turns else outputs.get_output_port(4)
        builder.ExportOutput(vector, "X_WT_desired_vector")
        if not self._turns:
            builder.ExportOutput(source.get_output_port(), "task_vector")
        builder.BuildInto(self)

    @property
    def schedule(self) -> TaskSchedule:
        return self._schedule

    @property
    def turns(self) -> bool:
        """Whether some phase turns T (then `X_WT_desired_vector` is computed in Python, `_TaskPose`)."""
        return self._turns
