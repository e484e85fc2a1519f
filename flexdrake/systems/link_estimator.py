"""The core estimator (`flexdrake.core.estimator.LinkEstimator`) as a Drake LeafSystem.

`FlexibleLinkEstimator` turns the held gauge strains into the endpoint pose X_C0Cn and the endpoint wrench (the
wrench applied by the environment on the link at the endpoint origin Cno, moment about Cno, Drake's
[torque; force] order) in {Cn} and in {C0}.

Evaluation cost and timing. One cache entry computes the estimate from the current inputs; the pose, wrench and
validity outputs all read it, so the core runs once per distinct input sample, not once per port or per
evaluation (the cache also remembers the last inputs it saw, so a plant stepping faster than the gauges sample
does not trigger recomputations of an unchanged sample). Outputs have direct feedthrough from the inputs: there
is no extra sample of delay between the gauges and the estimate. The display-only `shape_C0` output has its own
cache entry, computed only when something evaluates it (e.g. the visualizer at 32 Hz), because the extra shape
points cost about 20 % of an estimate.

Invalid estimates (e.g. dead gauges leaving too few stations, or a non-finite gravity input). The core re-fits on
the remaining stations where it can; where it cannot, `valid` is 0.0 and the pose, wrench and shape outputs hold
the *last valid estimate* (they are never NaN). The last valid estimate is kept in this system's discrete state,
updated by a periodic event at `sample_period` (the gauges' rate); before any valid sample it is the undeformed
link (X_C0Cn = translation L e_x, straight shape) with zero wrench. A consumer must therefore gate on `valid`:
a held estimate is a stale measurement, not a current one.
"""

from __future__ import annotations

import dataclasses as dc

import numpy as np
from pydrake.common.value import AbstractValue, Value
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.math import SpatialForce
from pydrake.systems.framework import (
    BasicVector,
    Context,
    DiagramBuilder,
    DiscreteValues,
    InputPort,
    LeafSystem,
    OutputPort,
    ValueProducer,
)

from flexdrake.core.estimator import LinkEstimator
from flexdrake.core.estimator_config import EstimatorConfig
from flexdrake.core.params import FlexibleLinkParams

__all__ = ["FlexibleLinkEstimator"]

_NUM_SHAPE_POINTS = 21  # default number of shape points (20 display segments)

# Layout of one packed estimate (the discrete state and the cache's `values`).
_P = slice(0, 3)  # p_C0Cno_C0 (m)
_R = slice(3, 12)  # R_C0Cn, row-major
_F_CN = slice(12, 18)  # F_Cno_Cn, [torque; force] (N·m, N)
_F_C0 = slice(18, 24)  # F_Cno_C0, [torque; force] (N·m, N)
_HAS_VALID = 24  # 1.0 once a valid estimate has been stored
_STRAINS = 25  # the strains of that estimate follow (3·N_e), for the shape


@dc.dataclass
class _Estimate:
    """The cached estimate: what every output reads (the outputs build their Drake values from it, so a sample
    pays only for the ports that are evaluated)."""

    values: np.ndarray
    """Packed estimate (layout above) of the current sample, or the last valid one if this one is invalid."""
    valid: bool
    """Whether the current sample gave a valid estimate."""
    residual_ratio: float
    """The current sample's consistency test (`LinkEstimate.residual_ratio`), even when it is invalid."""
    p_C0Cno: np.ndarray
    R_C0Cn: np.ndarray
    F_Cno_Cn: np.ndarray
    F_Cno_C0: np.ndarray


class FlexibleLinkEstimator(LeafSystem):
    """Endpoint pose and wrench of a strain-gauged flexible link from its gauge strains.

    .. pydrake_system::

        name: FlexibleLinkEstimator
        input_ports:
        - strains
        - gravity_C0 (selfweight="model" only)
        - tare_strains (selfweight="tare" only, optional)
        - clamp_motion (config.inertia "imu" or "joints")
        output_ports:
        - X_C0Cn
        - F_Cno_Cn
        - F_Cno_C0
        - shape_C0
        - valid
        - F_Cno_C0_std
        - residual_ratio

    Ports:
    - `strains`: [ε_α, ε_y, ε_z] per station, stations concatenated, size 3·N_e (dimensionless).
    - `gravity_C0`: gravity expressed in {C0} (m/s²), size 3; declared only when selfweight="model", and then
      it must be connected (e.g. `FlexibleEndpoint`'s `gravity_C0` output).
    - `tare_strains`: unloaded strains, size 3·N_e; declared only when selfweight="tare"; if unconnected, the
      constructor's `tare_strains` are used.
    - `clamp_motion`: [a_C0 (m/s²), ω (rad/s), α (rad/s²)] of the clamp frame {C0}, expressed in {C0}, size 9;
      declared when `config.inertia` is "imu" or "joints": the body-force model removes the link's inertial loads
      on a moving arm (docs/math.md section 3.8).
    - `X_C0Cn`: endpoint pose in {C0} (AbstractValue RigidTransform; m).
    - `F_Cno_Cn`, `F_Cno_C0`: the wrench applied by the environment on the link at the endpoint origin Cno, moment
      about Cno, expressed in {Cn} and in {C0} (AbstractValue SpatialForce, [torque; force], N·m and N).
    - `shape_C0`: poses X_C0C(s) at `shape_arc_lengths` (AbstractValue list of RigidTransform), for display.
    - `valid`: 1.0 if the current sample gave a valid estimate, else 0.0 (size 1). While it is 0.0 the other
      outputs hold the last valid estimate (see the module docstring); they are never NaN.
    - `F_Cno_C0_std`: standard deviation of each `F_Cno_C0` component for white gauge noise of `strain_noise`
      (size 6, [torque; force], N·m and N), from `LinkEstimator`'s wrench covariance at the (held) estimate's
      pose: how well each component is observed. The axial force F_x is poorly observed on a nearly straight
      link (docs/math.md section 3); this output says how poorly. +inf before any valid estimate. Computed only
      when evaluated.
    - `residual_ratio`: the current sample's consistency test (size 1, dimensionless; `LinkEstimate.residual_ratio`):
      above 1 the readings disagree beyond the gauges' noise (`strain_noise`): a stuck, biased or mis-scaled
      channel. Such a sample is re-fitted without the one station that explains it where enough stations remain,
      else it is invalid (`valid` 0). 0 where the fit has no redundancy or the test is off.
    """

    def __init__(
        self,
        link: FlexibleLinkParams,
        *,
        config: EstimatorConfig | None = None,
        shape_arc_lengths: np.ndarray | None = None,
        tare_strains: np.ndarray | None = None,
        saturation_limit: float | None = None,
    ) -> None:
        """Args:
        link: the link and its gauge stations.
        config: order, self-weight mode (it decides which extra input is declared), axial-force prior, strain
            noise and sample period (the period of the event that stores the last valid estimate: the gauges'
            sample period); `EstimatorConfig()` if None.
        shape_arc_lengths: arc lengths (m) of the `shape_C0` poses, in [0, L]; 21 evenly spaced points from 0 to
            L if None.
        tare_strains: unloaded strains, shape (N_e, 3) or (3·N_e,), for selfweight="tare" when the
            `tare_strains` input is not connected.
        saturation_limit: the gauges' full scale (strain): over-range readings are dropped like dead ones (see
            `LinkEstimator`); None to use every finite reading.
        """
        super().__init__()
        config = EstimatorConfig() if config is None else dc.replace(config)
        config.validate("FlexibleLinkEstimator: config")
        order, selfweight, sample_period = config.order, config.selfweight, config.sample_period
        link.validate()
        self._link = link
        self._num_stations = link.num_stations
        num_channels = 3 * link.num_stations
        if tare_strains is not None:
            tare = np.asarray(tare_strains, dtype=float)
            if tare.size != num_channels or not np.all(np.isfinite(tare)):
                raise ValueError(
                    f"FlexibleLinkEstimator: tare_strains has shape {tare.shape}; expected {num_channels} finite "
                    f"strains, (N_e, 3) = ({link.num_stations}, 3) or (3·N_e,)"
                )
            tare_strains = tare.reshape(link.num_stations, 3)
        self._tare = tare_strains
        shape = shape_arc_lengths_for(link, shape_arc_lengths, owner="FlexibleLinkEstimator")
        self._core = LinkEstimator.from_config(
            link, config, tare_strains=tare_strains, saturation_limit=saturation_limit
        )
        # The core's shape evaluator for these arc lengths, built (and the arc lengths validated) now.
        self._core.shape(np.zeros((link.num_stations, 3)), shape)
        self._shape_s = shape
        self._order = order
        self._selfweight = selfweight
        self._sample_period = float(sample_period)
        self._one = np.ones(1)  # the _HAS_VALID flag of a valid estimate
        # (key, estimate) of the last sample, one tuple so that it is replaced in one store.
        self._memo: tuple[bytes, _Estimate | None] | None = None

        self._strains = self.DeclareVectorInputPort("strains", num_channels)
        self._gravity: InputPort | None = None
        self._tare_input: InputPort | None = None
        tickets = {self._strains.ticket()}
        self._motion: InputPort | None = None
        if selfweight == "model":
            self._gravity = self.DeclareVectorInputPort("gravity_C0", 3)
            tickets.add(self._gravity.ticket())
            if config.inertia != "none":
                self._motion = self.DeclareVectorInputPort("clamp_motion", 9)
                tickets.add(self._motion.ticket())
        elif selfweight == "tare":
            self._tare_input = self.DeclareVectorInputPort("tare_strains", num_channels)
            tickets.add(self._tare_input.ticket())

        default = np.zeros(_STRAINS + num_channels)
        default[_P] = [link.length, 0.0, 0.0]
        default[_R] = np.eye(3).ravel()
        self._last_valid = self.DeclareDiscreteState(default)
        tickets.add(self.discrete_state_ticket(self._last_valid))
        self._estimate = self.DeclareCacheEntry(
            "estimate",
            ValueProducer(allocate=lambda: Value(self._make_estimate(default, False)), calc=self._calc_estimate),
            prerequisites_of_calc=tickets,
        )
        estimate = {self._estimate.ticket()}
        self.DeclareAbstractOutputPort(
            "X_C0Cn",
            lambda: Value(RigidTransform()),
            self._calc_X_C0Cn,
            prerequisites_of_calc=estimate,
        )
        self.DeclareAbstractOutputPort(
            "F_Cno_Cn",
            lambda: Value(SpatialForce.Zero()),
            lambda context, out: out.set_value(SpatialForce(self._estimate.Eval(context).F_Cno_Cn)),
            prerequisites_of_calc=estimate,
        )
        self.DeclareAbstractOutputPort(
            "F_Cno_C0",
            lambda: Value(SpatialForce.Zero()),
            lambda context, out: out.set_value(SpatialForce(self._estimate.Eval(context).F_Cno_C0)),
            prerequisites_of_calc=estimate,
        )
        self._shape = self.DeclareCacheEntry(
            "shape",
            ValueProducer(allocate=lambda: AbstractValue.Make([RigidTransform()]), calc=self._calc_shape),
            prerequisites_of_calc=estimate,
        )
        self.DeclareAbstractOutputPort(
            "shape_C0",
            lambda: AbstractValue.Make([RigidTransform()] * shape.size),
            lambda context, out: out.set_value(self._shape.Eval(context)),
            prerequisites_of_calc={self._shape.ticket()},
        )
        self.DeclareVectorOutputPort(
            "valid",
            1,
            lambda context, out: out.SetAtIndex(0, 1.0 if self._estimate.Eval(context).valid else 0.0),
            prerequisites_of_calc=estimate,
        )
        self.DeclareVectorOutputPort("F_Cno_C0_std", 6, self._calc_F_Cno_C0_std, prerequisites_of_calc=estimate)
        self.DeclareVectorOutputPort(
            "residual_ratio",
            1,
            lambda context, out: out.SetAtIndex(0, self._estimate.Eval(context).residual_ratio),
            prerequisites_of_calc=estimate,
        )
        self.DeclarePeriodicDiscreteUpdateEvent(self._sample_period, 0.0, self._store_last_valid)

    @staticmethod
    def AddToBuilder(
        *,
        builder: DiagramBuilder,
        link: FlexibleLinkParams,
        strains_port: OutputPort,
        gravity_C0_port: OutputPort | None = None,
        tare_strains_port: OutputPort | None = None,
        config: EstimatorConfig | None = None,
        shape_arc_lengths: np.ndarray | None = None,
        tare_strains: np.ndarray | None = None,
        saturation_limit: float | None = None,
        name: str | None = None,
    ) -> FlexibleLinkEstimator:
        """Adds an estimator to `builder` and connects its inputs.

        Args:
            builder: the diagram builder.
            link, config, shape_arc_lengths, tare_strains, saturation_limit: see the constructor.
            strains_port: the gauges' `strains` output (size 3·N_e).
            gravity_C0_port: gravity in {C0} (size 3); required when selfweight="model".
            tare_strains_port: unloaded strains (size 3·N_e) for selfweight="tare"; optional.
            name: system name; "flexible_link_estimator" if None.
        """
        estimator = FlexibleLinkEstimator(
            link,
            config=config,
            shape_arc_lengths=shape_arc_lengths,
            tare_strains=tare_strains,
            saturation_limit=saturation_limit,
        )
        if estimator.selfweight == "model" and gravity_C0_port is None:
            raise ValueError("FlexibleLinkEstimator.AddToBuilder: selfweight='model' needs gravity_C0_port")
        for port, port_name, mode in (
            (gravity_C0_port, "gravity_C0", "model"),
            (tare_strains_port, "tare_strains", "tare"),
        ):
            if port is not None and estimator.selfweight != mode:
                raise ValueError(
                    f"FlexibleLinkEstimator.AddToBuilder: {port_name}_port is only used with selfweight={mode!r}, "
                    f"not selfweight={estimator.selfweight!r}"
                )
        builder.AddSystem(estimator)
        estimator.set_name(name if name is not None else "flexible_link_estimator")
        builder.Connect(strains_port, estimator.get_strains_input_port())
        if gravity_C0_port is not None:
            builder.Connect(gravity_C0_port, estimator.GetInputPort("gravity_C0"))
        if tare_strains_port is not None:
            builder.Connect(tare_strains_port, estimator.GetInputPort("tare_strains"))
        return estimator

    # ------------------------------------------------------------------ properties
    @property
    def link(self) -> FlexibleLinkParams:
        """The link."""
        return self._link

    @property
    def order(self) -> str:
        """The pose order ("first", "second" or "exact")."""
        return self._order

    @property
    def selfweight(self) -> str:
        """The self-weight mode ("none", "tare" or "model")."""
        return self._selfweight

    @property
    def sample_period(self) -> float:
        """Period of the last-valid-estimate update (s)."""
        return self._sample_period

    @property
    def shape_arc_lengths(self) -> np.ndarray:
        """Arc lengths of the `shape_C0` poses (m), shape (S,)."""
        return self._shape_s.copy()

    def get_strains_input_port(self) -> InputPort:
        """The `strains` input port."""
        return self._strains

    # ------------------------------------------------------------------ computation
    def _inputs(self, context: Context) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None, np.ndarray | None]:
        strains = self._strains.Eval(context)
        gravity = None
        tare = None
        if self._gravity is not None:
            if not self._gravity.HasValue(context):
                raise RuntimeError(
                    "FlexibleLinkEstimator: selfweight='model' needs the gravity_C0 input (m/s², in {C0}) connected"
                )
            gravity = self._gravity.Eval(context)
        if self._tare_input is not None:
            if self._tare_input.HasValue(context):
                tare = self._tare_input.Eval(context).reshape(self._num_stations, 3)
            elif self._tare is None:
                raise RuntimeError(
                    "FlexibleLinkEstimator: selfweight='tare' needs the tare_strains input connected or "
                    "tare_strains given to the constructor"
                )
        motion = None
        if self._motion is not None:
            if not self._motion.HasValue(context):
                raise RuntimeError("FlexibleLinkEstimator: the clamp_motion input (declared) must be connected")
            motion = self._motion.Eval(context)
        return strains, gravity, tare, motion

    def _core_estimate(
        self, strains: np.ndarray, gravity: np.ndarray | None, tare: np.ndarray | None, motion: np.ndarray | None
    ) -> tuple[_Estimate | None, float]:
        """The estimate of one sample, or None if it is invalid, and its residual ratio. A pure function of the
        sample: the last sample
        and its result are remembered, so re-evaluations of an unchanged sample (e.g. a plant stepping faster
        than the gauges) cost a comparison."""
        key = strains.tobytes()
        if gravity is not None:
            key += gravity.tobytes()
        if tare is not None:
            key += tare.tobytes()
        if motion is not None:
            key += motion.tobytes()
        memo = self._memo
        if memo is not None and memo[0] == key:
            return memo[1]
        packed, ratio = self._core.estimate_packed(strains, gravity_C0=gravity, tare_strains=tare, clamp_motion=motion)
        result = None
        if packed is not None:
            result = self._make_estimate(np.concatenate([packed, self._one, strains]), True, ratio)
        self._memo = (key, (result, ratio))
        return result, ratio

    @staticmethod
    def _make_estimate(values: np.ndarray, valid: bool, residual_ratio: float = 0.0) -> _Estimate:
        return _Estimate(
            values=values,
            valid=valid,
            residual_ratio=residual_ratio,
            p_C0Cno=values[_P],
            R_C0Cn=values[_R].reshape(3, 3),
            F_Cno_Cn=values[_F_CN],
            F_Cno_C0=values[_F_C0],
        )

    def _calc_X_C0Cn(self, context: Context, out: AbstractValue) -> None:
        estimate: _Estimate = self._estimate.Eval(context)
        # R_C0Cn is a rotation to round-off by construction (the exponential map): no validity check needed.
        out.set_value(RigidTransform(RotationMatrix.MakeUnchecked(estimate.R_C0Cn), estimate.p_C0Cno))

    def _calc_estimate(self, context: Context, value: AbstractValue) -> None:
        estimate, ratio = self._core_estimate(*self._inputs(context))
        if estimate is None:  # invalid: the last valid estimate (a copy of the state), flagged invalid
            held = np.array(context.get_discrete_state(self._last_valid).get_value())
            estimate = self._make_estimate(held, False, ratio)
        value.set_value(estimate)

    def _calc_shape(self, context: Context, value: AbstractValue) -> None:
        estimate: _Estimate = self._estimate.Eval(context)
        value.set_value(shape_poses(self._core, estimate.values, self._shape_s))

    def _calc_F_Cno_C0_std(self, context: Context, out: BasicVector) -> None:
        out.SetFromVector(wrench_std(self._core, self._estimate.Eval(context).values))

    def _store_last_valid(self, context: Context, discrete_state: DiscreteValues) -> None:
        estimate: _Estimate = self._estimate.Eval(context)
        if estimate.valid:
            discrete_state.set_value(self._last_valid, estimate.values)


def shape_arc_lengths_for(link: FlexibleLinkParams, given: np.ndarray | None, *, owner: str) -> np.ndarray:
    """The arc lengths (m, shape (S,)) of an estimator system's `shape_C0` poses: `given`, checked to lie in [0, L],
    or 21 evenly spaced from 0 to L if None. Raises ValueError naming `owner`, the value and the range."""
    shape = np.linspace(0.0, link.length, _NUM_SHAPE_POINTS) if given is None else given
    shape = np.asarray(shape, dtype=float).ravel()
    if shape.size == 0 or not np.all(np.isfinite(shape)) or shape.min() < 0 or shape.max() > link.length:
        raise ValueError(f"{owner}: shape_arc_lengths={given!r}; expected arc lengths in [0, L={link.length!r}] m")
    return shape


def shape_poses(core: LinkEstimator, held: np.ndarray, s: np.ndarray) -> list[RigidTransform]:
    """X_C0C(s) of a held estimate (the packed layout above: its strains after `_STRAINS`), or of the undeformed
    link before any valid one (`_HAS_VALID` 0): the `shape_C0` output of the estimator systems."""
    if held[_HAS_VALID] == 0.0:
        return [RigidTransform([si, 0.0, 0.0]) for si in s]
    shape = core.shape(held[_STRAINS:].reshape(-1, 3), s)
    return [RigidTransform(RotationMatrix(R), p) for p, R in zip(shape.p_C0C[0], shape.R_C0C[0], strict=True)]


def wrench_std(core: LinkEstimator, held: np.ndarray) -> np.ndarray:
    """σ of each F_Cno_C0 component (6,) at a held estimate's pose (layout above); +inf before any valid one."""
    if held[_HAS_VALID] == 0.0:
        return np.full(6, np.inf)
    return np.sqrt(np.diag(core.wrench_covariance(held[_STRAINS:].reshape(-1, 3))[0]))
