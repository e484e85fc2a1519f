"""Contour following: turn the task frame so that its force axis follows the estimated surface normal.

A schedule written for a level surface (T's z the normal, a slide along T's x or y) meets a surface the controller
does not know (inclined, curved). `ContourFollower` sits between the schedule and the hybrid controller and, while
T's z axis is force-controlled and the estimated press is firm, estimates the surface's normal n̂ from the
estimated contact force and hands the controller a task frame turned onto it:

- normal: the estimated force on the link f = F_Cno_W's force, without its component along the link's axis at the
  endpoint (Cn's x: the gauges see an axial force only through the link's bend, so that component of the estimate
  is noise of several newtons; following it would pitch the link), and without its component along the endpoint's
  actual
  direction of motion t̂ (J_WCn · v from the arm's joint velocities, low-passed: a tip sliding on the surface moves
  in its tangent plane, and friction acts along that motion), normalised and low-passed (time constant
  `filter_time_constant`); updated only while the tip slides faster than `min_speed` (at rest the friction's
  direction is unknown: a slope and friction tilt the force alike); the turn from the schedule's z axis to n̂ is
  limited to `max_tilt`;
- orientation: R_WT' = R_tilt · R_WT_desired, R_tilt the smallest rotation taking the schedule's z axis onto n̂;
  F_desired_T and the force selection are in T's axes, so the press now acts along n̂;
- position: the desired origin is moved along the schedule's z axis onto the tangent plane through the estimated
  endpoint (a level path drawn over the surface), and the desired velocity along the same axis into that plane.

While T's z is force-controlled, n̂ is held when the press is below `min_normal_force`, the tip slower than
`min_speed`, or the estimate invalid. When T's z is position-controlled (the approach, the lift) the schedule's
position and velocity pass unchanged and n̂ relaxes back to the schedule's axis (the orientation target with it), so
free-space motion is the schedule's own.

Limits: the normal is estimated across the link's axis only (the axial force is not observed), so a surface that
tilts along the link (a slope climbed by sliding along the link's axis) is not followed; and a slide along the
link gives no tangent across it, so n̂ is held there. Latency: n̂ is the low-passed
estimate, `filter_time_constant` behind (0.5 s by default) on top of the sensing's own latency: the follower suits
surfaces whose normal turns slowly along the path (the suite's incline and 0.4 m cylinder at 4 cm/s), not edges.
"""

import dataclasses as dc

import numpy as np
from pydrake.common.value import AbstractValue, Value
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.math import SpatialForce
from pydrake.systems.framework import BasicVector, Context, DiscreteValues, LeafSystem

from flexdrake.core.checks import is_finite_real

__all__ = ["ContourFollower", "ContourFollowingConfig"]


@dc.dataclass
class ContourFollowingConfig:
    """Settings of `ContourFollower` (loadable with yaml_load_typed)."""

    enabled: bool = False
    """Follow the estimated normal (the reference controller adds a `ContourFollower` only when True)."""
    filter_time_constant: float = 0.5
    """Low-pass time constant of the estimated normal (s). Slow on purpose: the turned task frame changes the force
    it is estimated from (turning T rolls the link, which moves the tip); at 50 ms the loop fell into stick–slip on
    the suite's incline (the force swinging 8–14 N), at 0.5 s it follows the incline and the cylinder smoothly."""
    min_normal_force: float = 3.0
    """Estimated press (N) below which the normal is not updated (the estimate's direction is noise)."""
    max_tilt: float = 0.7
    """Largest turn of the force axis away from the schedule's (rad)."""
    min_speed: float = 0.02
    """Speed of the endpoint (m/s) below which the normal is held (static friction's direction is unknown)."""

    def validate(self, where: str = "ContourFollowingConfig") -> None:
        for key in ("filter_time_constant", "min_normal_force", "max_tilt", "min_speed"):
            value = getattr(self, key)
            if not (is_finite_real(value) and value > 0):
                raise ValueError(f"{where}: {key}={value!r}; expected a finite positive number")
        if self.max_tilt >= np.pi / 2:
            raise ValueError(f"{where}: max_tilt={self.max_tilt!r}; expected below π/2 rad")


_VELOCITY_TIME_CONSTANT = 0.05
"""s: low-pass of the endpoint's velocity J v (joint velocities are clean; this only smooths the sampling)."""


def _tilt(z: np.ndarray, n: np.ndarray) -> RotationMatrix:
    """The smallest rotation taking unit vector z onto unit vector n (|angle| < π)."""
    axis = np.cross(z, n)
    s, c = np.linalg.norm(axis), float(np.clip(z @ n, -1.0, 1.0))
    if s < 1e-12:
        return RotationMatrix()
    k = axis / s
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return RotationMatrix(np.eye(3) + s * K + (1 - c) * K @ K)


class ContourFollower(LeafSystem):
    """The schedule's task frame turned onto the estimated surface normal (see the module docstring).

    .. pydrake_system::

        name: ContourFollower
        input_ports:
        - X_WT_desired
        - V_WT_desired
        - F_desired_T
        - force_selection
        - F_Cno_W
        - X_WCn
        - J_WCn
        - arm_state
        - valid
        output_ports:
        - X_WT_desired
        - V_WT_desired
        - F_desired_T
        - force_selection
        - n_W

    The pass-through ports (`F_desired_T`, `force_selection`) are the schedule's; `n_W` is the normal in use.
    `J_WCn` is the endpoint's 6 × nv Jacobian (rows [ω; v]), `arm_state` the arm's [q; v].

    Args:
        config: the settings.
        period: update period (s), the controller's.
        num_velocities: nv of the arm.
    """

    def __init__(self, config: ContourFollowingConfig, *, period: float, num_velocities: int) -> None:
        super().__init__()
        config.validate()
        if not (is_finite_real(period) and period > 0):
            raise ValueError(f"ContourFollower: period={period!r}; expected a positive time (s)")
        self._config = config
        self._alpha = period / (config.filter_time_constant + period)
        self._alpha_v = period / (_VELOCITY_TIME_CONSTANT + period)
        self._X_des = self.DeclareAbstractInputPort("X_WT_desired", Value(RigidTransform()))
        self._V_des = self.DeclareVectorInputPort("V_WT_desired", 6)
        self._F_des = self.DeclareVectorInputPort("F_desired_T", 6)
        self._selection = self.DeclareVectorInputPort("force_selection", 6)
        self._F = self.DeclareAbstractInputPort("F_Cno_W", Value(SpatialForce()))
        self._X_WCn = self.DeclareAbstractInputPort("X_WCn", Value(RigidTransform()))
        self._J = self.DeclareAbstractInputPort("J_WCn", AbstractValue.Make(np.zeros((6, num_velocities))))
        self._arm_state = self.DeclareVectorInputPort("arm_state", 2 * num_velocities)
        self._valid = self.DeclareVectorInputPort("valid", 1)
        self._nv = num_velocities
        self._n = self.DeclareDiscreteState(BasicVector([0.0, 0.0, 1.0]))
        self._v_tip = self.DeclareDiscreteState(3)
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update)
        self.DeclareInitializationDiscreteUpdateEvent(self._initialize)
        self.DeclareAbstractOutputPort(
            "X_WT_desired", lambda: Value(RigidTransform()), lambda c, out: out.set_value(self._turned(c)[0])
        )
        self.DeclareVectorOutputPort("V_WT_desired", 6, lambda c, out: out.SetFromVector(self._turned(c)[1]))
        self.DeclareVectorOutputPort("F_desired_T", 6, lambda c, out: out.SetFromVector(self._F_des.Eval(c)))
        self.DeclareVectorOutputPort("force_selection", 6, lambda c, out: out.SetFromVector(self._selection.Eval(c)))
        self.DeclareStateOutputPort("n_W", self._n)

    def _schedule_axis(self, context: Context) -> np.ndarray:
        return self._X_des.Eval(context).rotation().col(2)

    def _initialize(self, context: Context, state: DiscreteValues) -> None:
        state.set_value(self._n, self._schedule_axis(context))

    def _update(self, context: Context, state: DiscreteValues) -> None:
        cfg = self._config
        z = self._schedule_axis(context)
        n = context.get_discrete_state(self._n).CopyToVector()
        v_arm = self._arm_state.Eval(context)[self._nv :]
        v_now = (self._J.Eval(context) @ v_arm)[3:]
        v_tip = context.get_discrete_state(self._v_tip).CopyToVector()
        v_tip = v_tip + self._alpha_v * (v_now - v_tip)
        state.set_value(self._v_tip, v_tip)
        target = z  # not pressing: back to the schedule's axis
        if self._selection.Eval(context)[5] > 0.5:
            target = n  # pressing: hold (also while the estimate is invalid), unless the press and motion tell it
            speed = float(np.linalg.norm(v_tip))
            if self._valid.Eval(context)[0] > 0.5 and speed >= cfg.min_speed:  # at rest: slope and friction alike
                f = self._F.Eval(context).translational()
                axis = self._X_WCn.Eval(context).rotation().col(0)
                f = f - (f @ axis) * axis  # the poorly observed axial component
                t = v_tip - (v_tip @ axis) * axis  # the motion across the link's axis
                if np.linalg.norm(t) >= 0.5 * speed:  # else (a slide along the link) t is the loop's jitter
                    t = t / np.linalg.norm(t)
                    f = f - (f @ t) * t  # friction acts along the motion, which is tangent to the surface
                    if np.linalg.norm(f) >= cfg.min_normal_force:
                        target = self._limited(f / np.linalg.norm(f), z)
        n = n + self._alpha * (target - n)
        state.set_value(self._n, n / np.linalg.norm(n))

    def _limited(self, target: np.ndarray, z: np.ndarray) -> np.ndarray:
        """`target`, turned back towards z to at most `max_tilt` away from it."""
        if target @ z >= np.cos(self._config.max_tilt):
            return target
        off = target - (target @ z) * z
        off = off / max(np.linalg.norm(off), 1e-300)
        return np.cos(self._config.max_tilt) * z + np.sin(self._config.max_tilt) * off

    def _turned(self, context: Context) -> tuple[RigidTransform, np.ndarray]:
        X_des = self._X_des.Eval(context)
        V_des = self._V_des.Eval(context)
        n = context.get_discrete_state(self._n).CopyToVector()
        z = X_des.rotation().col(2)
        if n @ z > 1.0 - 1e-12:
            return X_des, V_des
        R = _tilt(z, n) @ X_des.rotation()
        if self._selection.Eval(context)[5] <= 0.5:
            # T's z is position-controlled (e.g. the lift after a release): the schedule's motion as it is, only
            # the orientation still turned while n̂ relaxes back (no jump of the orientation target).
            return RigidTransform(R, X_des.translation()), V_des
        p_tip = self._X_WCn.Eval(context).translation()
        p_des = X_des.translation()
        # Along the schedule's axis z onto the tangent plane through the estimated endpoint.
        p = p_des + ((p_tip - p_des) @ n) / (z @ n) * z
        v = V_des[3:] - (V_des[3:] @ n) / (z @ n) * z
        return RigidTransform(R, p), np.concatenate([V_des[:3], v])
