"""The lean sensing chain: estimate and world composition in one periodic update, every output held in state.

`FlexibleLinkSensor` does what `FlexibleLinkEstimator` followed by `FlexibleEndpoint` do (the same core estimator,
`LinkEstimator.estimate_packed`, whose common case is one compiled kernel; the same control-plant kinematics), but
crosses into Python once per gauge sample: its periodic update reads the strains and q, estimates, composes
X_WCn = X_WF(q) · X_FC0 · X_C0Cn, the wrench in the world and J_WCn, and stores them in its state. Every output a
controller or a logger reads each sample is that state, served by Drake's C++ (`DeclareStateOutputPort`): the
Drake-typed `X_WCn`, `F_Cno_W`, `J_WCn` are abstract state, their vector forms and `valid`, `residual_ratio`,
`gravity_C0` discrete state. The rarely read `X_WC0`, `X_C0Cn`, `F_Cno_Cn`, `F_Cno_C0` are built from the state
when evaluated (cached: once per sample at most); `shape_C0` and `F_Cno_C0_std` are computed only when evaluated
(display and error bars).

Timing (docs/simulation.md, "Update order at one instant"). The update is an *unrestricted* update at t_k = offset
+ k · sample_period: Drake applies it before the discrete updates of the same instant, which therefore see its
result. It reads the strains and q of the same plant state x_k, the state before the plant's step at t_k, when its
`strains` input is the gauges' reading of that instant (`StrainGaugeArray.strains_now` in simulation; on hardware,
a driver sampling strains and encoders together). So the outputs are the estimate of the instant t_k, link and arm
alike, and a discrete controller updating at t_k (the plant's actuation) already uses them: no sample of delay
between the gauges and the control. Its latency against the plant is that of the sampling: the estimate of t_k
holds until t_(k+1); an observer of the state after the step at t_k (a logger, a publish event, an on-demand
output such as `FlexibleEndpoint`'s, which composes the q after the step) sees x_(k+1), one plant step later. To
compare the estimate with the truth, compare it with the truth of the same instant (the truth sampled at the gauge
instants). Invalid samples keep the last valid X_C0Cn and wrench (composed with the current q) and set `valid` to
0, as the separate systems do. The clamp motion input (`config.inertia` "imu"/"joints") is read as it is at t_k,
i.e. the sources' sample of the previous gauge instant (they are discrete systems): one sample older than the
strains.
"""

from __future__ import annotations

import dataclasses as dc
import math

import numba
import numpy as np
from pydrake.common.value import AbstractValue, Value
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.math import SpatialForce
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import Frame, JacobianWrtVariable
from pydrake.systems.framework import BasicVector, Context, InputPort, LeafSystem, State

from flexdrake.core.estimator import LinkEstimator
from flexdrake.core.estimator_config import EstimatorConfig
from flexdrake.core.params import FlexibleLinkParams
from flexdrake.systems.link_estimator import (
    _F_C0,
    _F_CN,
    _HAS_VALID,
    _NUM_SHAPE_POINTS,
    _P,
    _R,
    _STRAINS,
    shape_poses,
    wrench_std,
)

__all__ = ["FlexibleLinkSensor"]


@numba.njit(cache=True)
def _compose(X_WF, R_FC0, p_FC0, gravity_W, packed, valid, strains, held, X_WCn, F_W, X_WC0, gravity_C0, p_FCn):
    """The composition of one update on arrays, written in place: a valid `packed` estimate ([p, R row-major,
    F_Cn, F_C0], 24) is stored in `held` with its strains; then X_WC0 = X_WF·X_FC0, gravity in {C0}, X_WCn =
    X_WC0·X_C0Cn (held), F_Cno_W = blockdiag(R_WC0, R_WC0)·F_Cno_C0 (held), p_FoCn_F (the Jacobian's point);
    poses as [p (3); R row-major (9)], X_WF as [R | p] (3, 4)."""
    if valid:
        held[:_HAS_VALID] = packed
        held[_HAS_VALID] = 1.0
        held[_STRAINS:] = strains
    R_WC0 = np.empty((3, 3))
    for r in range(3):
        for c in range(3):
            R_WC0[r, c] = X_WF[r, 0] * R_FC0[0, c] + X_WF[r, 1] * R_FC0[1, c] + X_WF[r, 2] * R_FC0[2, c]
    for r in range(3):
        X_WC0[r] = X_WF[r, 3] + X_WF[r, 0] * p_FC0[0] + X_WF[r, 1] * p_FC0[1] + X_WF[r, 2] * p_FC0[2]
        gravity_C0[r] = R_WC0[0, r] * gravity_W[0] + R_WC0[1, r] * gravity_W[1] + R_WC0[2, r] * gravity_W[2]
        for c in range(3):
            X_WC0[3 + 3 * r + c] = R_WC0[r, c]
    for r in range(3):
        X_WCn[r] = X_WC0[r] + R_WC0[r, 0] * held[0] + R_WC0[r, 1] * held[1] + R_WC0[r, 2] * held[2]
        p_FCn[r] = p_FC0[r] + R_FC0[r, 0] * held[0] + R_FC0[r, 1] * held[1] + R_FC0[r, 2] * held[2]
        for c in range(3):
            X_WCn[3 + 3 * r + c] = R_WC0[r, 0] * held[3 + c] + R_WC0[r, 1] * held[6 + c] + R_WC0[r, 2] * held[9 + c]
        F_W[r] = R_WC0[r, 0] * held[18] + R_WC0[r, 1] * held[19] + R_WC0[r, 2] * held[20]
        F_W[3 + r] = R_WC0[r, 0] * held[21] + R_WC0[r, 1] * held[22] + R_WC0[r, 2] * held[23]


def _pose(vector: np.ndarray) -> RigidTransform:
    """[p (3), R row-major (9)] -> RigidTransform (R is a rotation to round-off by construction)."""
    return RigidTransform(RotationMatrix.MakeUnchecked(vector[3:12].reshape(3, 3)), vector[:3])


class FlexibleLinkSensor(LeafSystem):
    """Endpoint pose, wrench and Jacobian in the world from the gauge strains and the arm's q, in one update.

    .. pydrake_system::

        name: FlexibleLinkSensor
        input_ports:
        - strains
        - arm_position
        - clamp_motion (config.inertia "imu" or "joints")
        output_ports:
        - X_WCn
        - F_Cno_W
        - J_WCn
        - valid
        - residual_ratio
        - gravity_C0
        - X_WCn_vector
        - F_Cno_W_vector
        - J_WCn_vector
        - X_WC0_vector
        - X_WC0
        - X_C0Cn
        - F_Cno_Cn
        - F_Cno_C0
        - shape_C0
        - F_Cno_C0_std

    Ports (wrenches: applied by the environment on the link at the endpoint origin Cno, moment about Cno, Drake's
    [torque; force] order; poses as vectors: [p (3, m); R row-major (9)]):
    - `strains`: [ε_α, ε_y, ε_z] per station, size 3·N_e, the reading of the update's instant (module docstring);
      `arm_position`: q of `control_plant`; `clamp_motion`: [a_C0, ω, α] in {C0} (size 9), as on
      `FlexibleLinkEstimator`.
    - `X_WCn`, `F_Cno_W`, `J_WCn`, `X_WC0`, `X_C0Cn`, `F_Cno_Cn`, `F_Cno_C0`, `shape_C0`, `F_Cno_C0_std`,
      `residual_ratio`, `valid`, `gravity_C0`: as on `FlexibleLinkEstimator` and `FlexibleEndpoint` (J_WCn rows
      [ω; v], shape (6, n_v), for the point Cn fixed to the flange at the current deflection).
    - `X_WCn`, `F_Cno_W`, `J_WCn`, `X_WCn_vector` (12), `F_Cno_W_vector` (6), `J_WCn_vector` (6·n_v, row-major),
      `X_WC0_vector` (12), `valid`, `residual_ratio`, `gravity_C0`: the state itself, served without Python.
    """

    def __init__(
        self,
        link: FlexibleLinkParams,
        control_plant: MultibodyPlant,
        *,
        flange_frame: Frame,
        X_FC0: RigidTransform,
        config: EstimatorConfig | None = None,
        offset: float = 0.0,
        saturation_limit: float | None = None,
        tare_strains: np.ndarray | None = None,
        shape_arc_lengths: np.ndarray | None = None,
    ) -> None:
        """Args:
        link: the link and its gauge stations.
        control_plant: the arm alone, finalised.
        flange_frame: the frame F of `control_plant` that {C0} is fixed to; X_FC0: {C0}'s pose in F.
        config: the estimator's settings (`EstimatorConfig()` if None); its `sample_period` is the update's.
        offset: time of the first update (s; then every sample period): 0, the gauges' instants, for a
            `strains` input that reads the gauges at the update's instant (module docstring).
        saturation_limit, tare_strains, shape_arc_lengths: see `FlexibleLinkEstimator`.
        """
        super().__init__()
        config = EstimatorConfig() if config is None else config
        config.validate("FlexibleLinkSensor: config")
        if not control_plant.is_finalized():
            raise ValueError("FlexibleLinkSensor: control_plant must be finalised")
        if not isinstance(flange_frame, Frame) or flange_frame.GetParentPlant() is not control_plant:
            raise ValueError(f"FlexibleLinkSensor: flange_frame={flange_frame!r} must be a frame of control_plant")
        if not (isinstance(offset, (int, float)) and math.isfinite(offset) and 0 <= offset < config.sample_period):
            raise ValueError(
                f"FlexibleLinkSensor: offset={offset!r}; expected a time in [0, sample_period="
                f"{config.sample_period!r}) s"
            )
        link.validate()
        self._link = link
        self._config = config
        self._core = LinkEstimator.from_config(
            link, config, tare_strains=tare_strains, saturation_limit=saturation_limit
        )
        shape = np.linspace(0.0, link.length, _NUM_SHAPE_POINTS) if shape_arc_lengths is None else shape_arc_lengths
        self._shape_s = np.asarray(shape, dtype=float).ravel()
        self._core.shape(np.zeros((link.num_stations, 3)), self._shape_s)  # builds (and checks) the evaluator
        self._model = config.selfweight == "model"
        self._plant = control_plant
        self._plant_context = control_plant.CreateDefaultContext()
        self._flange = flange_frame
        self._world = control_plant.world_frame()
        self._X_FC0 = RigidTransform(X_FC0)
        self._R_FC0 = self._X_FC0.rotation().matrix()
        self._p_FC0 = self._X_FC0.translation()
        self._gravity_W = np.array(control_plant.gravity_field().gravity_vector())
        self._R_FC0 = np.ascontiguousarray(self._R_FC0)
        self._p_FC0 = np.ascontiguousarray(self._p_FC0)
        self._p_FCn = np.zeros(3)  # the Jacobian's point p_FoCn_F of the last update
        self._no_packed = np.zeros(24)  # `_compose`'s placeholder for an invalid sample
        self._num_stations = link.num_stations
        nv = control_plant.num_velocities()
        self._nv = nv

        self._strains = self.DeclareVectorInputPort("strains", 3 * link.num_stations)
        self._arm_position = self.DeclareVectorInputPort("arm_position", control_plant.num_positions())
        self._motion = None if config.inertia == "none" else self.DeclareVectorInputPort("clamp_motion", 9)
        held = np.zeros(_STRAINS + 3 * link.num_stations)
        held[_P] = [link.length, 0.0, 0.0]
        held[_R] = np.eye(3).ravel()
        identity = np.concatenate([np.zeros(3), np.eye(3).ravel()])
        self._held = self.DeclareDiscreteState(held)
        self._valid = self.DeclareDiscreteState(1)
        self._ratio = self.DeclareDiscreteState(1)
        self._gravity = self.DeclareDiscreteState(3)
        self._X_WCn = self.DeclareDiscreteState(identity)
        self._F_W = self.DeclareDiscreteState(6)
        self._J = self.DeclareDiscreteState(6 * nv)
        self._X_WC0 = self.DeclareDiscreteState(identity)
        self._X_WCn_value = self.DeclareAbstractState(Value(RigidTransform()))
        self._F_W_value = self.DeclareAbstractState(Value(SpatialForce.Zero()))
        self._J_value = self.DeclareAbstractState(AbstractValue.Make(np.zeros((6, nv))))
        self.DeclarePeriodicUnrestrictedUpdateEvent(config.sample_period, float(offset), self._update)
        self.DeclareInitializationUnrestrictedUpdateEvent(self._update)

        for name, index in (
            ("X_WCn", self._X_WCn_value),
            ("F_Cno_W", self._F_W_value),
            ("J_WCn", self._J_value),
            ("valid", self._valid),
            ("residual_ratio", self._ratio),
            ("gravity_C0", self._gravity),
            ("X_WCn_vector", self._X_WCn),
            ("F_Cno_W_vector", self._F_W),
            ("J_WCn_vector", self._J),
            ("X_WC0_vector", self._X_WC0),
        ):
            self.DeclareStateOutputPort(name, index)
        on = {self.discrete_state_ticket(self._held)}
        world = {self.discrete_state_ticket(self._X_WC0)}
        self.DeclareAbstractOutputPort(
            "X_WC0", lambda: Value(RigidTransform()), self._output(self._X_WC0, _pose), prerequisites_of_calc=world
        )
        self.DeclareAbstractOutputPort(
            "X_C0Cn", lambda: Value(RigidTransform()), self._output(self._held, _pose), prerequisites_of_calc=on
        )
        self.DeclareAbstractOutputPort(
            "F_Cno_Cn",
            lambda: Value(SpatialForce.Zero()),
            self._output(self._held, lambda v: SpatialForce(v[_F_CN])),
            prerequisites_of_calc=on,
        )
        self.DeclareAbstractOutputPort(
            "F_Cno_C0",
            lambda: Value(SpatialForce.Zero()),
            self._output(self._held, lambda v: SpatialForce(v[_F_C0])),
            prerequisites_of_calc=on,
        )
        self.DeclareAbstractOutputPort(
            "shape_C0",
            lambda: AbstractValue.Make([RigidTransform()] * self._shape_s.size),
            self._calc_shape,
            prerequisites_of_calc=on,
        )
        self.DeclareVectorOutputPort("F_Cno_C0_std", 6, self._calc_std, prerequisites_of_calc=on)

    # ------------------------------------------------------------------ properties
    @property
    def link(self) -> FlexibleLinkParams:
        return self._link

    @property
    def config(self) -> EstimatorConfig:
        """The estimator's settings (a copy)."""
        return dc.replace(self._config)

    @property
    def shape_arc_lengths(self) -> np.ndarray:
        """Arc lengths of the `shape_C0` poses (m), shape (S,)."""
        return self._shape_s.copy()

    def get_strains_input_port(self) -> InputPort:
        return self._strains

    def get_arm_position_input_port(self) -> InputPort:
        return self._arm_position

    # ------------------------------------------------------------------ computation
    def _output(self, index, convert):
        def calc(context: Context, out: AbstractValue) -> None:
            out.set_value(convert(context.get_discrete_state(index).value()))

        return calc

    def _update(self, context: Context, state: State) -> None:
        q = self._arm_position.Eval(context)
        self._plant.SetPositions(self._plant_context, q)
        X_WF = self._flange.CalcPoseInWorld(self._plant_context).GetAsMatrix34()
        # Gravity in {C0} for the estimate (written to its state group below, with the same numbers).
        gravity_C0 = (X_WF[:, :3] @ self._R_FC0).T @ self._gravity_W if self._model else None
        strains = self._strains.Eval(context)
        motion = None if self._motion is None else self._motion.Eval(context)
        packed, ratio = self._core.estimate_packed(strains, gravity_C0=gravity_C0, clamp_motion=motion)
        discrete = state.get_mutable_discrete_state()
        valid = packed is not None
        X = discrete.get_mutable_value(self._X_WCn)
        F = discrete.get_mutable_value(self._F_W)
        _compose(
            X_WF,
            self._R_FC0,
            self._p_FC0,
            self._gravity_W,
            packed if valid else self._no_packed,
            valid,
            np.asarray(strains, dtype=float),
            discrete.get_mutable_value(self._held),
            X,
            F,
            discrete.get_mutable_value(self._X_WC0),
            discrete.get_mutable_value(self._gravity),
            self._p_FCn,
        )
        discrete.get_mutable_value(self._valid)[0] = 1.0 if valid else 0.0
        discrete.get_mutable_value(self._ratio)[0] = ratio
        # J of the point Cn fixed to the flange: p_FoCn = X_FC0 p_C0Cn (so v_Cn = v_Fo + ω × p_FoCn).
        J = self._plant.CalcJacobianSpatialVelocity(
            self._plant_context, JacobianWrtVariable.kV, self._flange, self._p_FCn, self._world, self._world
        )
        discrete.set_value(self._J, J.ravel())
        state.get_mutable_abstract_state(self._X_WCn_value).set_value(
            RigidTransform(RotationMatrix.MakeUnchecked(X[3:].reshape(3, 3)), X[:3])
        )
        state.get_mutable_abstract_state(self._F_W_value).set_value(SpatialForce(F))
        state.get_mutable_abstract_state(self._J_value).set_value(J)

    def _calc_shape(self, context: Context, value: AbstractValue) -> None:
        value.set_value(shape_poses(self._core, context.get_discrete_state(self._held).value(), self._shape_s))

    def _calc_std(self, context: Context, out: BasicVector) -> None:
        out.SetFromVector(wrench_std(self._core, context.get_discrete_state(self._held).value()))
