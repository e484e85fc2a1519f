"""The endpoint wrench of a ringing link: the static estimate corrected by the modal Kalman filter, as a LeafSystem.

`DynamicLinkEstimator` has `FlexibleLinkEstimator`'s ports (strains, gravity_C0, clamp_motion in; X_C0Cn, F_Cno_Cn,
F_Cno_C0, shape_C0, valid, F_Cno_C0_std, residual_ratio out), so it can take its place in a diagram, plus
`F_Cno_C0_static` (the static estimate it corrects, for comparison). Per gauge sample it runs the core's static
estimate (`LinkEstimator.estimate_packed`: pose, body forces on the estimated shape, prior, faults) and one step of
`flexdrake.core.modal_observer.ModalWrenchObserver` (docs/math.md section 3.9). The pose is the static estimate's
(the real shape, from the full strains); the transverse wrench [M_x, M_y, M_z, F_y, F_z] in {C0} is the filter's,
the poorly observable axial F_x the static estimate's; F_Cno_Cn is F_Cno_C0 re-expressed with the estimated R_C0Cn.

Timing. The filter's state (after the previous sample) is discrete state, updated at `sample_period`; the outputs
are one filter step from it with the current inputs, computed in a cache entry (direct feedthrough, as
`FlexibleLinkEstimator`): no sample of delay beyond the filter's own latency. Connect it to inputs held at the
gauge instants (the gauges' hold, gravity's hold, the clamp-motion source's state), at the same period.

Invalid samples: the filter predicts without an update; `valid` is 0 and the outputs hold the last valid estimate.
A sample with a dropped station but a valid static estimate updates the filter from the static wrench alone.

Contact: while the observer's contact gate holds (`EstimatorConfig.modal_contact_force`: a tip pressed on a surface
is pinned, and the free-tip modal model does not apply), F_Cno_C0 is the static estimate and `F_Cno_C0_std` its σ;
with a clamp motion (inertia "imu", "joints") the static estimate without it (the held tip does not move rigidly
with the clamp; `F_Cno_C0_static` stays the one with it).
"""

from __future__ import annotations

import dataclasses as dc

import numpy as np
from pydrake.common.value import AbstractValue, Value
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.math import SpatialForce
from pydrake.systems.framework import BasicVector, Context, DiscreteValues, InputPort, LeafSystem, ValueProducer

from flexdrake.core.estimator import LinkEstimator
from flexdrake.core.estimator_config import EstimatorConfig
from flexdrake.core.modal_observer import ModalWrenchObserver, motion_input
from flexdrake.core.params import FlexibleLinkParams
from flexdrake.systems.link_estimator import _HAS_VALID, _STRAINS, shape_arc_lengths_for, shape_poses

__all__ = ["DynamicLinkEstimator"]

# The held estimate: FlexibleLinkEstimator's packed layout (p 0:3, R 3:12, F_Cno_Cn 12:18, F_Cno_C0 18:24, has-valid
# 24, strains 25:), so that its shape helper reads it; then F_Cno_C0_static (6).
_F_CN = slice(12, 18)
_F_C0 = slice(18, 24)


@dc.dataclass
class _Sample:
    """The cached result of one sample."""

    held: np.ndarray
    """The held estimate (layout above) of this sample, or the last valid one."""
    filter_state: np.ndarray
    """The filter's state after this sample."""
    valid: bool
    residual_ratio: float


class DynamicLinkEstimator(LeafSystem):
    """Endpoint pose and wrench of a strain-gauged link, the wrench corrected for the link's vibration.

    .. pydrake_system::

        name: DynamicLinkEstimator
        input_ports:
        - strains
        - gravity_C0
        - clamp_motion (config.inertia "imu" or "joints")
        output_ports:
        - X_C0Cn
        - F_Cno_Cn
        - F_Cno_C0
        - shape_C0
        - valid
        - F_Cno_C0_std
        - residual_ratio
        - F_Cno_C0_static

    Ports: as `FlexibleLinkEstimator`'s (strains 3·N_e; gravity_C0 in {C0}, m/s², 3; clamp_motion [a_C0, ω, α]
    in {C0}, 9; X_C0Cn a RigidTransform; F_Cno_Cn, F_Cno_C0 SpatialForces [torque; force], N·m and N, the wrench of
    the environment on the link at Cno; shape_C0 a list of RigidTransform; valid, residual_ratio size 1), with
    - `F_Cno_C0_std` (6, [torque; force]): the filter's steady-state posterior σ for the transverse components, the
      static estimate's σ for F_x (+inf before any valid estimate);
    - `F_Cno_C0_static` (SpatialForce): the static estimate of the same sample (the held one while invalid).
    """

    def __init__(
        self,
        link: FlexibleLinkParams,
        *,
        config: EstimatorConfig | None = None,
        shape_arc_lengths: np.ndarray | None = None,
        saturation_limit: float | None = None,
    ) -> None:
        """Args:
        link: the link and its gauge stations.
        config: the estimator's settings (`EstimatorConfig(dynamics="modal")` if None): selfweight must be "model"
            (the filter models gravity); the modal fields tune the filter; `sample_period` is the gauges' period
            and the filter's.
        shape_arc_lengths: arc lengths (m) of `shape_C0`, in [0, L]; 21 evenly spaced if None.
        saturation_limit: the gauges' full scale (strain), see `LinkEstimator`.
        """
        super().__init__()
        config = EstimatorConfig(dynamics="modal") if config is None else dc.replace(config)
        config.validate("DynamicLinkEstimator: config")
        if config.selfweight != "model":
            raise ValueError(
                f"DynamicLinkEstimator: config.selfweight={config.selfweight!r}; expected 'model' (the filter models "
                "gravity and the clamp's motion)"
            )
        link.validate()
        self._link = link
        num_channels = 3 * link.num_stations
        shape = shape_arc_lengths_for(link, shape_arc_lengths, owner="DynamicLinkEstimator")
        self._shape_s = shape
        self._core = LinkEstimator.from_config(link, config, saturation_limit=saturation_limit)
        self._core.shape(np.zeros((link.num_stations, 3)), shape)  # builds the shape evaluator now
        self._observer = ModalWrenchObserver.from_config(link, config)
        self._memo: tuple[bytes, _Sample] | None = None

        self._strains = self.DeclareVectorInputPort("strains", num_channels)
        self._gravity = self.DeclareVectorInputPort("gravity_C0", 3)
        self._motion: InputPort | None = None
        if config.inertia != "none":
            self._motion = self.DeclareVectorInputPort("clamp_motion", 9)
        held = np.zeros(_STRAINS + num_channels + 6)
        held[:3] = [link.length, 0.0, 0.0]
        held[3:12] = np.eye(3).ravel()
        self._held = self.DeclareDiscreteState(held)
        self._filter = self.DeclareDiscreteState(self._observer.initial_state())
        tickets = {
            self._strains.ticket(),
            self._gravity.ticket(),
            self.discrete_state_ticket(self._held),
            self.discrete_state_ticket(self._filter),
        }
        if self._motion is not None:
            tickets.add(self._motion.ticket())
        default = _Sample(held, self._observer.initial_state(), False, 0.0)
        self._sample = self.DeclareCacheEntry(
            "sample",
            ValueProducer(allocate=lambda: Value(default), calc=self._calc_sample),
            prerequisites_of_calc=tickets,
        )
        sample = {self._sample.ticket()}

        def wrench_port(name: str, rows: slice) -> None:
            self.DeclareAbstractOutputPort(
                name,
                lambda: Value(SpatialForce.Zero()),
                lambda context, out: out.set_value(SpatialForce(self._sample.Eval(context).held[rows])),
                prerequisites_of_calc=sample,
            )

        self.DeclareAbstractOutputPort(
            "X_C0Cn", lambda: Value(RigidTransform()), self._calc_X_C0Cn, prerequisites_of_calc=sample
        )
        wrench_port("F_Cno_Cn", _F_CN)
        wrench_port("F_Cno_C0", _F_C0)
        self.DeclareAbstractOutputPort(
            "shape_C0",
            lambda: AbstractValue.Make([RigidTransform()] * shape.size),
            lambda context, out: out.set_value(
                shape_poses(self._core, self._sample.Eval(context).held[: _STRAINS + num_channels], shape)
            ),
            prerequisites_of_calc=sample,
        )
        self.DeclareVectorOutputPort(
            "valid",
            1,
            lambda context, out: out.SetAtIndex(0, 1.0 if self._sample.Eval(context).valid else 0.0),
            prerequisites_of_calc=sample,
        )
        self.DeclareVectorOutputPort("F_Cno_C0_std", 6, self._calc_std, prerequisites_of_calc=sample)
        self.DeclareVectorOutputPort(
            "residual_ratio",
            1,
            lambda context, out: out.SetAtIndex(0, self._sample.Eval(context).residual_ratio),
            prerequisites_of_calc=sample,
        )
        wrench_port("F_Cno_C0_static", slice(_STRAINS + num_channels, _STRAINS + num_channels + 6))
        # No initialisation event: Drake's initialisation updates read the gauges' hold before it has latched (zero
        # strains, a straight link); the filter starts at the first periodic sample, at rest (t = 0).
        self.DeclarePeriodicDiscreteUpdateEvent(config.sample_period, 0.0, self._store)

    @property
    def observer(self) -> ModalWrenchObserver:
        """The modal filter (its model, gain and covariances)."""
        return self._observer

    @property
    def link(self) -> FlexibleLinkParams:
        return self._link

    @property
    def shape_arc_lengths(self) -> np.ndarray:
        """Arc lengths of the `shape_C0` poses (m), shape (S,)."""
        return self._shape_s.copy()

    def _calc_sample(self, context: Context, value: AbstractValue) -> None:
        strains = self._strains.Eval(context)
        if not self._gravity.HasValue(context):
            raise RuntimeError("DynamicLinkEstimator: the gravity_C0 input (m/s², in {C0}) must be connected")
        gravity = self._gravity.Eval(context)
        motion = None
        if self._motion is not None:
            if not self._motion.HasValue(context):
                raise RuntimeError("DynamicLinkEstimator: the clamp_motion input (declared) must be connected")
            motion = self._motion.Eval(context)
        state = context.get_discrete_state(self._filter).get_value()
        key = strains.tobytes() + gravity.tobytes() + state.tobytes() + (b"" if motion is None else motion.tobytes())
        memo = self._memo
        if memo is not None and memo[0] == key:
            value.set_value(memo[1])
            return
        # The static estimate compensated whatever its load: the observer's own contact gate (below) replaces
        # `LinkEstimator.inertia_contact_force`'s, its filter's measurement model being the compensated one.
        packed, ratio = self._core.estimate_packed(strains, gravity_C0=gravity, clamp_motion=motion, contact_gate=False)
        nu = motion_input(gravity, motion)[0]
        F_static = None if packed is None else packed[_F_C0]
        F_contact = None
        if motion is not None and packed is not None and self._observer.contact_force is not None:
            # While the contact gate holds, the static estimate without the clamp's motion (the held tip does not
            # move with the clamp): the compiled kernel's gravity-only path.
            still, _ = self._core.estimate_packed(strains, gravity_C0=gravity)
            F_contact = None if still is None else still[_F_C0]
        new_state, F = self._observer.step(state, F_static, strains, nu, F_contact)
        if packed is None or F is None:
            held = np.array(context.get_discrete_state(self._held).get_value())
            result = _Sample(held, new_state, False, ratio)
        else:
            R_C0Cn = packed[3:12].reshape(3, 3)
            held = np.concatenate([packed[:12], (F.reshape(2, 3) @ R_C0Cn).ravel(), F, [1.0], strains, F_static])
            result = _Sample(held, new_state, True, ratio)
        self._memo = (key, result)
        value.set_value(result)

    def _calc_X_C0Cn(self, context: Context, out: AbstractValue) -> None:
        held = self._sample.Eval(context).held
        out.set_value(RigidTransform(RotationMatrix.MakeUnchecked(held[3:12].reshape(3, 3)), held[:3]))

    def _calc_std(self, context: Context, out: BasicVector) -> None:
        sample = self._sample.Eval(context)
        held = sample.held
        if held[_HAS_VALID] == 0.0:
            out.SetFromVector(np.full(6, np.inf))
            return
        eps = held[_STRAINS : _STRAINS + 3 * self._link.num_stations].reshape(-1, 3)
        std = np.sqrt(np.diag(self._core.wrench_covariance(eps)[0]))
        if not self._observer.in_contact(sample.filter_state):  # held by a contact: the static estimate's σ
            std[[0, 1, 2, 4, 5]] = self._observer.transverse_std
        out.SetFromVector(std)

    def _store(self, context: Context, discrete_state: DiscreteValues) -> None:
        sample: _Sample = self._sample.Eval(context)
        discrete_state.set_value(self._filter, sample.filter_state)
        if sample.valid:
            discrete_state.set_value(self._held, sample.held)
