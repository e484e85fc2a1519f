"""The core estimator: station strains -> link shape, endpoint pose and endpoint wrench (batched numpy).

`LinkEstimator` composes the curvature fit (`curvature_fit`), the pose (`pose_series` for first/second order,
`pose_exact` for exact integration) and the wrench (`wrench`). All constant matrices are built at construction;
`estimate` takes strains of shape (T, N_e, 3) (a single sample is T = 1, or pass (N_e, 3)).

Self-weight handling affects the wrench only; the pose always comes from the full measured strains (the real
shape):
- "none": the strains are due to the endpoint load alone;
- "tare": subtract unloaded strains (given at construction or per call);
- "model": subtract the self-weight strains computed on the estimated shape for gravity expressed in {C0}; on a
  moving arm, given the clamp frame's motion (`clamp_motion`), the strains of the whole body-force load
  q (g − a(s)) (docs/math.md section 3.8).

Faults: a station with a non-finite channel (or masked out by the caller) is dropped for that sample and the fit
uses the others; a sample with too few usable stations gets NaN outputs and valid = False. No output is ever a
silently wrong number: any non-finite result also clears `valid`.
"""

from __future__ import annotations

import dataclasses as dc
import itertools
import math
import typing

import numpy as np

from flexdrake.core import _packed_kernel
from flexdrake.core.checks import is_finite_real
from flexdrake.core.curvature_fit import CurvatureFit
from flexdrake.core.estimator_config import ORDERS, SELFWEIGHT_MODES, EstimatorConfig
from flexdrake.core.params import FlexibleLinkParams
from flexdrake.core.pose_exact import ExactPose
from flexdrake.core.pose_series import SeriesPose
from flexdrake.core.wrench import EndpointWrenchSolver

__all__ = ["ORDERS", "SELFWEIGHT_MODES", "LinkEstimate", "LinkEstimator", "LinkShape", "fold_quadratic_rows"]

_CHUNK = 2048  # samples per internal batch
_DEFAULTS = EstimatorConfig()  # flexdrake's one set of defaults


@dc.dataclass
class LinkShape:
    """Poses of the estimated centreline at S arc lengths, for T samples (`LinkEstimator.shape`)."""

    p_C0C: np.ndarray
    """Positions p_C0oCo in {C0} (m), (T, S, 3); NaN where invalid."""
    R_C0C: np.ndarray
    """Section orientations R_C0C, (T, S, 3, 3); NaN where invalid."""
    valid: np.ndarray
    """False where too few stations were usable for the curvature fit, (T,)."""


@dc.dataclass
class LinkEstimate:
    """A batch of T estimates. Wrenches are [torque; force] (N·m, N), applied by the environment on the link at
    the endpoint, moment about the endpoint."""

    p_C0Cno: np.ndarray
    """Endpoint position in {C0} (m), (T, 3)."""
    R_C0Cn: np.ndarray
    """Endpoint orientation, (T, 3, 3)."""
    F_Cno_Cn: np.ndarray
    """Endpoint wrench in {Cn}, (T, 6)."""
    F_Cno_C0: np.ndarray
    """Endpoint wrench in {C0}, (T, 6)."""
    valid: np.ndarray
    """False where too few stations were usable (outputs NaN there), (T,)."""
    stations_used: np.ndarray
    """Which stations entered the fit, (T, N_e) bool."""
    coefficients: np.ndarray
    """Curvature polynomial coefficients [a_x; a_y; a_z], (T, M)."""
    shape_p: np.ndarray | None = None
    """Centreline positions at the estimator's shape arc lengths, (T, S, 3), if requested."""
    shape_R: np.ndarray | None = None
    """Section orientations at the shape arc lengths, (T, S, 3, 3), if requested."""
    residual_ratio: np.ndarray | None = None
    """The readings' consistency test, (T,): the fit residual's χ² over its 1 − false_alarm_rate quantile (the
    worst component); above 1 the readings disagree with each other beyond the gauges' noise (0 where the fit has
    no redundancy or the test is off). Taken before any station is isolated: `stations_used` shows the re-fit."""
    series_error: np.ndarray | None = None
    """Estimated truncation error (m) of the series pose, (T,) (`LinkEstimator.series_error`); 0 for "exact"."""
    exact_pose: np.ndarray | None = None
    """Where the pose (and so the wrench) came from exact integration, (T,) bool: order "exact", or a series
    error over `series_error_limit`."""
    held_by_contact: np.ndarray | None = None
    """With a clamp motion: the samples estimated without it, (T,) bool: their compensated estimate's transverse
    force exceeded `inertia_contact_force` (`held_by_contact`); None without a motion."""
    F_Cno_C0_cov: np.ndarray | None = None
    """Covariance of F_Cno_C0 for white gauge noise of the estimator's `strain_noise`, (T, 6, 6), if requested
    (`estimate(..., with_covariance=True)`); its diagonal says how well each component is observed (the axial
    force F_x poorly, docs/math.md section 3)."""


def _interval_quadrature(s_st: np.ndarray, L: float, points: int) -> tuple[np.ndarray, np.ndarray]:
    """Gauss–Legendre nodes (K,) of `points` per interval between the stations and the endpoint, and the weights
    W (N_e, K) with ∫_{s_i}^L f dξ ≈ Σ_k W[i, k] f(ξ_k) (exact for polynomials of degree ≤ 2 points − 1)."""
    knots = np.unique(np.concatenate([s_st, [L]]))
    nodes, weights = np.polynomial.legendre.leggauss(points)
    qs, qw = [], []
    for a, b in itertools.pairwise(knots):
        qs.append(0.5 * (a + b) + 0.5 * (b - a) * nodes)
        qw.append(0.5 * (b - a) * weights)
    qs_all = np.concatenate(qs)
    return qs_all, np.where(qs_all[None, :] >= s_st[:, None], np.concatenate(qw)[None, :], 0.0)


def held_by_contact(F_Cno_C0: np.ndarray, threshold: float | None) -> np.ndarray | bool:
    """Whether an estimate compensated for the clamp's motion says that its tip is held by a contact: the
    transverse force |(F_y, F_z)| of F_Cno_C0 ([torque; force] in {C0}, (..., 6)) above `threshold` (N; never if
    None). Such a sample is estimated again without the motion (`EstimatorConfig.inertia_contact_force`)."""
    F = np.asarray(F_Cno_C0, dtype=float)
    if threshold is None:
        return np.zeros(F.shape[:-1], dtype=bool) if F.ndim > 1 else False
    return np.hypot(F[..., 4], F[..., 5]) > threshold


def fold_quadratic_rows(W: np.ndarray, M: int) -> np.ndarray:
    """The rows of a series form W over the features [a (M), a ⊗ a (M²)] folded by a_m a_k = a_k a_m: rows [a (M),
    then a_m a_k for m ≤ k in row-major order (M (M + 1) / 2)], the off-diagonal pairs' two rows summed; so that
    the compiled kernel reads 54 rows instead of 90 for M = 9 (the same products to round-off)."""
    W = np.asarray(W, dtype=float)
    if W.shape[0] != M + M * M:
        raise ValueError(f"fold_quadratic_rows: W has {W.shape[0]} rows; expected M + M² = {M + M * M}")
    rows = [W[:M]]
    quadratic = W[M:].reshape(M, M, *W.shape[1:])
    for m in range(M):
        rows.append(quadratic[m, m][np.newaxis])
        if m + 1 < M:
            rows.append(quadratic[m, m + 1 :] + quadratic[m + 1 :, m])
    return np.ascontiguousarray(np.concatenate(rows))


def _check_choice(name: str, value: str, choices: tuple[str, ...]) -> str:
    if value not in choices:
        raise ValueError(f"LinkEstimator: {name}={value!r}; expected one of {list(choices)}")
    return value


class LinkEstimator:
    """Strains -> pose and wrench for one link.

    The keyword defaults are `EstimatorConfig()`'s (flexdrake's one set of defaults); `from_config` builds one from
    a config record.

    Args:
        link: link description.
        order: "first" (P1, exp Θ), "second" (P1 + P2, exp(Θ + ½∫Θ×κ): the paper, mapped to SO(3)) or "exact"
            (the fitted curvature integrated on SE(3)).
        selfweight: "none", "tare" or "model" (see module docstring). With "model", `estimate(...,
            clamp_motion=[a_C0, ω, α])` generalises the self-weight to the body-force load q (g − a(s)) of a link
            whose clamp frame {C0} accelerates and rotates (a(s) = a_C0 + α × p(s) + ω × (ω × p(s)), all in {C0},
            the link's own deflection rates neglected; docs/math.md section 3.8).
        tare_strains: unloaded strains (N_e, 3) for selfweight="tare" (may also be given per call).
        shape_arc_lengths: arc lengths (m) at which `estimate` also returns the shape, (S,).
        max_step: integration step bound for order="exact" (m).
        axial_force_prior: if given, σ_axial (N): the axial endpoint force gets a zero-mean Gaussian prior of this
            standard deviation (a MAP estimate, see `EndpointWrenchSolver.solve`). The axial force is poorly
            observable from bending and torsion gauges (docs/math.md section 3); on a nearly straight link its
            least-squares estimate is noise amplified ~100-fold, which leaks into the other components once the
            wrench is re-expressed in another frame. None (default) is the paper's plain least squares.
        strain_noise: σ_ε, the gauges' white-noise level (strain), which sets the prior's weight and the scale of
            the wrench covariance.
        saturation_limit: the gauges' full scale (strain), if known: a reading at or beyond ±saturation_limit is
            over range (the acquisition clipped it) and is dropped with its station, as a dead reading is. None
            (default): every finite reading is used.
        series_error_limit: for the series orders, the largest estimated truncation error of the pose (m) that is
            accepted: a sample whose estimate exceeds it (a large bend) is computed by exact integration instead
            (docs/math.md section 2.6). None: never switch (such samples are then invalid, see `estimate`).
        false_alarm_rate: the consistency test of the readings (docs/math.md section 3.7): where the fit has
            redundancy, its residual is tested against white gauge noise of `strain_noise` (χ², at most this
            fraction of clean samples flagged). An inconsistent sample (a stuck, biased or mis-scaled channel) is
            re-fitted without the one station that explains it, where enough stations remain to confirm that,
            else it is invalid. None: no test.
    """

    def __init__(
        self,
        link: FlexibleLinkParams,
        *,
        order: str = _DEFAULTS.order,
        selfweight: str = _DEFAULTS.selfweight,
        tare_strains: np.ndarray | None = None,
        shape_arc_lengths: np.ndarray | None = None,
        max_step: float | None = None,
        axial_force_prior: float | None = _DEFAULTS.axial_force_prior,
        strain_noise: float = _DEFAULTS.strain_noise,
        saturation_limit: float | None = None,
        series_error_limit: float | None = _DEFAULTS.series_error_limit,
        false_alarm_rate: float | None = _DEFAULTS.false_alarm_rate,
        inertia_contact_force: float | None = _DEFAULTS.inertia_contact_force,
    ):
        link.validate()
        if saturation_limit is not None and not (is_finite_real(saturation_limit) and saturation_limit > 0):
            raise ValueError(f"LinkEstimator: saturation_limit={saturation_limit!r}; expected None or > 0 (strain)")
        self.saturation_limit = None if saturation_limit is None else float(saturation_limit)
        if axial_force_prior is not None and not (np.isfinite(axial_force_prior) and axial_force_prior > 0):
            raise ValueError(f"LinkEstimator: axial_force_prior={axial_force_prior!r}; expected None or > 0 (N)")
        if not (np.isfinite(strain_noise) and strain_noise > 0):
            raise ValueError(f"LinkEstimator: strain_noise={strain_noise!r}; expected > 0 (strain)")
        self._axial_weight = 0.0 if axial_force_prior is None else (strain_noise / axial_force_prior) ** 2
        self.strain_noise = float(strain_noise)
        self.link = link
        self.order = _check_choice("order", order, ORDERS)
        self.selfweight = _check_choice("selfweight", selfweight, SELFWEIGHT_MODES)
        self.fit = CurvatureFit(link)
        self.wrench_solver = EndpointWrenchSolver(link)
        self.num_stations = link.num_stations
        self._tare = None if tare_strains is None else self._check_tare(tare_strains)
        L = link.length
        s_st = link.station_arc_lengths
        shape = np.zeros(0) if shape_arc_lengths is None else np.asarray(shape_arc_lengths, dtype=float).ravel()
        if shape.size and (not np.all(np.isfinite(shape)) or shape.min() < 0 or shape.max() > L):
            raise ValueError(f"LinkEstimator: shape_arc_lengths={shape_arc_lengths!r} must lie in [0, L={L!r}]")
        self.shape_arc_lengths = shape
        # Evaluation points: stations, endpoint, shape points, then (exact + model) quadrature nodes.
        points = [s_st, [L], shape]
        intervals = [(float(s), L) for s in s_st]
        self._quad = None
        if self.order == "exact" and self.selfweight == "model":
            qs_all, W = _interval_quadrature(s_st, L, 6)  # W[i, q]: weight of node q in ∫_{s_i}^L
            self._quad = (len(s_st) + 1 + shape.size, W)
            points.append(qs_all)
        # Series orders: the body-force quadrature's own pose evaluator, built on the first call with clamp_motion
        # (the default path's evaluation points and cost stay as they are).
        self._motion_quad: tuple[SeriesPose, np.ndarray] | None = None
        s_eval = np.concatenate(points)
        self._n_st = len(s_st)
        self._n_shape = shape.size
        if self.order == "exact":
            self._exact = ExactPose(self.fit, s_eval, max_step=max_step)
        if self.order != "exact" or self.selfweight == "model":
            self._series = SeriesPose(
                self.fit,
                s_eval,
                "first" if self.order == "first" else "second",
                integrals=intervals if self.selfweight == "model" else None,
            )
        self._min_stations = max(max(self.fit.sizes), 2)
        self._max_step = max_step
        if series_error_limit is not None and not (is_finite_real(series_error_limit) and series_error_limit > 0):
            raise ValueError(
                f"LinkEstimator: series_error_limit={series_error_limit!r}; expected None or a positive length (m)"
            )
        self.series_error_limit = None if series_error_limit is None else float(series_error_limit)
        if false_alarm_rate is not None and not (is_finite_real(false_alarm_rate) and 0 < false_alarm_rate < 1):
            raise ValueError(f"LinkEstimator: false_alarm_rate={false_alarm_rate!r}; expected None or in (0, 1)")
        self.false_alarm_rate = None if false_alarm_rate is None else float(false_alarm_rate)
        if inertia_contact_force is not None and not (
            is_finite_real(inertia_contact_force) and inertia_contact_force > 0
        ):
            raise ValueError(
                f"LinkEstimator: inertia_contact_force={inertia_contact_force!r}; expected None or a positive force (N)"
            )
        self.inertia_contact_force = None if inertia_contact_force is None else float(inertia_contact_force)
        """With a clamp motion: the transverse force (N) above which a sample is estimated without it
        (`EstimatorConfig.inertia_contact_force`, `held_by_contact`); None: never."""
        self._theta_map = None  # a -> Θ at the stations and the endpoint, (M, 3 (N_e + 1)): the error estimate's
        self._exact_fallback: LinkEstimator | None = None  # built on first need
        self._fallback_settings = dict(
            order="exact",
            selfweight=selfweight,
            tare_strains=tare_strains,
            shape_arc_lengths=shape_arc_lengths,
            max_step=max_step,
            axial_force_prior=axial_force_prior,
            strain_noise=strain_noise,
            saturation_limit=saturation_limit,
            series_error_limit=None,
            false_alarm_rate=false_alarm_rate,
            inertia_contact_force=None,  # the gate is applied once, by the estimator that calls the fallback
        )
        if self.order != "exact":
            s_theta = np.concatenate([s_st, [L]])
            blocks = np.zeros((self.fit.num_coefficients, s_theta.size, 3))
            for k in range(3):
                rows = slice(self.fit.offsets[k], self.fit.offsets[k + 1])
                blocks[rows, :, k] = (s_theta[None, :] ** np.arange(1, self.fit.sizes[k] + 1)[:, None]) / np.arange(
                    1, self.fit.sizes[k] + 1
                )[:, None]
            self._theta_map = blocks.reshape(self.fit.num_coefficients, -1)
        # `shape`'s pose evaluators (series or None, exact) for the last s.
        self._shape_evaluators: tuple[bytes, typing.Callable | None, typing.Callable] | None = None
        self._kernel_constants = None if self.order == "exact" else self._make_kernel_constants()
        self._kernel_motion: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None  # built on first need
        M = self.fit.num_coefficients
        # Placeholders of the kernel's unused inputs (a clamp at rest: no motion, no quadrature).
        self._no_tare = np.zeros(3 * self.num_stations)
        self._no_gravity = np.zeros(3)
        self._no_motion = np.zeros(0)
        self._no_motion_constants = (
            np.zeros((M + M * (M + 1) // 2, 0)),  # the folded forms' rows (`fold_quadratic_rows`)
            np.zeros(0),
            np.zeros((self.num_stations, 0)),
            np.zeros((0, 0)),
        )

    @classmethod
    def from_config(
        cls,
        link: FlexibleLinkParams,
        config: EstimatorConfig,
        *,
        tare_strains: np.ndarray | None = None,
        shape_arc_lengths: np.ndarray | None = None,
        saturation_limit: float | None = None,
    ) -> LinkEstimator:
        """The estimator of `config` (its `sample_period` is the Drake systems' and plays no part here)."""
        config.validate("LinkEstimator: config")
        return cls(
            link,
            order=config.order,
            selfweight=config.selfweight,
            tare_strains=tare_strains,
            shape_arc_lengths=shape_arc_lengths,
            axial_force_prior=config.axial_force_prior,
            strain_noise=config.strain_noise,
            saturation_limit=saturation_limit,
            series_error_limit=config.series_error_limit,
            false_alarm_rate=config.false_alarm_rate,
            inertia_contact_force=config.inertia_contact_force,
        )

    def series_error(self, a: np.ndarray) -> np.ndarray:
        """Estimated truncation error (m) of this estimator's series pose for curvature coefficients a (T, M): the
        size of the series' next term, L θ²/6 (first order) or L θ³/24 (second), with θ the largest angle |Θ(s)|
        at the stations and the endpoint (exact for a uniformly bent link; docs/math.md section 2.6). Zero for
        order="exact"."""
        if self._theta_map is None:
            return np.zeros(a.shape[0])
        theta = np.sqrt(np.max(np.add.reduce((a @ self._theta_map).reshape(a.shape[0], -1, 3) ** 2, axis=-1), axis=1))
        L = self.link.length
        return L * theta**2 / 6.0 if self.order == "first" else L * theta**3 / 24.0

    def _isolate_station(self, eps: np.ndarray, use: np.ndarray) -> tuple[int, np.ndarray] | None:
        """The one station j whose removal makes the readings (N_e, 3) of one inconsistent sample consistent, with
        the re-fitted coefficients (M,); None if no single station does, if several do (ambiguous), or if too few
        stations would remain to test the re-fit (no redundancy left to confirm it)."""
        if use.sum() - 1 <= max(self.fit.sizes):
            return None
        passing = []
        for j in np.flatnonzero(use):
            reduced = use.copy()
            reduced[j] = False
            a, ok = self.fit.fit(eps[None], reduced[None])
            if not ok[0]:
                continue
            ratio = self.fit.residual_ratio(eps[None], a, reduced[None], self.strain_noise, self.false_alarm_rate)[0]
            if ratio <= 1.0:
                passing.append((int(j), a[0]))
        return passing[0] if len(passing) == 1 else None

    def _make_kernel_constants(self) -> tuple:
        """The constant matrices of the series path, in `_packed_kernel.estimate_one`'s argument order (after the
        sample's strains, gravity, tare and motion, before the body-force quadrature's `_kernel_motion_constants`):
        the numpy path's own matrices, so that both evaluate one set of equations."""
        N = self.num_stations
        M = self.fit.num_coefficients
        # The consistency test's re-fits without one station j (`_isolate_station`): the fit's pattern matrices.
        isolation_T = np.zeros((N, 3 * N, M))
        isolation_ok = np.zeros(N, dtype=bool)
        if self.false_alarm_rate is not None and N - 1 > max(self.fit.sizes):
            everything = (1 << N) - 1
            for j in range(N):
                P = self.fit._pattern_matrix(everything & ~(1 << j))
                if P is not None:
                    isolation_T[j], isolation_ok[j] = P.T, True
        forms = self._series._forms
        integrals = self._series._integrals
        return (
            {"none": 0, "tare": 1, "model": 2}[self.selfweight],
            np.inf if self.saturation_limit is None else self.saturation_limit,
            np.ascontiguousarray(self.fit.all_stations_matrix),
            self.fit._reconstruction,
            np.asarray(self.fit.sizes, dtype=np.int64),
            np.ascontiguousarray(self.fit._chi2_limits(self.false_alarm_rate or 0.5), dtype=float),
            self.strain_noise,
            self.false_alarm_rate is not None,
            isolation_T,
            isolation_ok,
            self._theta_map,
            2.0 if self.order == "first" else 3.0,
            6.0 if self.order == "first" else 24.0,
            np.inf if self.series_error_limit is None else self.series_error_limit,
            fold_quadratic_rows(forms._W, M),
            forms.const,
            np.zeros((M + M * (M + 1) // 2, 0)) if integrals is None else fold_quadratic_rows(integrals._W, M),
            np.zeros(0) if integrals is None else integrals.const,
            self.wrench_solver._arm.ravel().copy(),
            self.link.mass_per_length,
            self.wrench_solver._inv_ce,
            self.wrench_solver._scale,
            self._axial_weight,
            self.link.length,
            self.link.length if self.order == "second" else np.inf,  # the farthest a valid tip may lie
        )

    def _kernel_motion_constants(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The body-force quadrature for `_packed_kernel.estimate_one` (built on the first sample with a motion): the
        position forms at D + 1 Chebyshev points of [0, L], folded (`fold_quadratic_rows`: (M + M (M + 1) / 2, 3
        (D + 1))) and (3 (D + 1),), the numpy path's weights (N_e, K) at its nodes (`_motion_quadrature`) and
        the Lagrange matrix (K, D + 1) from the points to the nodes. The series' positions are polynomials of
        degree D = 2 max(sizes) + 1 in s, so the interpolation is exact (to 1e-15 m on the paper link) and costs
        (D + 1)·3 form columns instead of 3 K."""
        if self._kernel_motion is None:
            pose, W = self._motion_quadrature()
            degree = 2 * max(self.fit.sizes) + 1
            L = self.link.length
            points = 0.5 * L * (1.0 - np.cos(np.pi * (np.arange(degree + 1) + 0.5) / (degree + 1)))
            at_points = SeriesPose(self.fit, points, "first" if self.order == "first" else "second")
            forms = at_points._forms
            columns = (6 * np.arange(points.size)[:, None] + np.arange(3)[None, :]).ravel()  # [p] of [p; φ]
            lagrange = np.ones((pose.s_eval.size, points.size))
            for j in range(points.size):
                for m in range(points.size):
                    if m != j:
                        lagrange[:, j] *= (pose.s_eval - points[m]) / (points[j] - points[m])
            self._kernel_motion = (
                fold_quadratic_rows(forms._W[:, columns], self.fit.num_coefficients),
                np.ascontiguousarray(forms.const[columns]),
                np.ascontiguousarray(W),
                lagrange,
            )
        return self._kernel_motion

    def _exact_estimator(self) -> LinkEstimator:
        """The same estimator with exact integration, for the samples whose series error is over the limit."""
        if self._exact_fallback is None:
            self._exact_fallback = LinkEstimator(self.link, **self._fallback_settings)
        return self._exact_fallback

    def _check_tare(self, tare: np.ndarray) -> np.ndarray:
        tare = np.asarray(tare, dtype=float)
        if tare.shape[-2:] != (self.num_stations, 3):
            raise ValueError(
                f"LinkEstimator: tare_strains has shape {tare.shape}; expected (N_e, 3) = ({self.num_stations}, 3)"
                " or (T, N_e, 3)"
            )
        return tare

    def _as_batch(self, strains: np.ndarray) -> tuple[np.ndarray, bool]:
        strains = np.asarray(strains, dtype=float)
        single = strains.ndim == 2
        if single:
            strains = strains[None]
        if strains.ndim != 3 or strains.shape[1:] != (self.num_stations, 3):
            raise ValueError(
                f"LinkEstimator: strains have shape {strains.shape}; expected (T, N_e, 3) or (N_e, 3) with "
                f"N_e = {self.num_stations}"
            )
        return strains, single

    def _drop_over_range(self, strains: np.ndarray) -> np.ndarray:
        """The strains with over-range readings (|ε| ≥ saturation_limit) replaced by NaN (a new array); unchanged
        without a limit."""
        if self.saturation_limit is None:
            return strains
        with np.errstate(invalid="ignore"):
            return np.where(np.abs(strains) >= self.saturation_limit, np.nan, strains)

    def _poses(self, a: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        """(p, R) at the evaluation points and, for a series pose with selfweight="model", the position integrals
        ∫_{s_i}^L p (from the same evaluation of the forms)."""
        if self.order == "exact":
            return (*self._exact.poses(a), None)
        return self._series.evaluate(a)

    def estimate(
        self,
        strains: np.ndarray,
        *,
        mask: np.ndarray | None = None,
        gravity_C0: np.ndarray | None = None,
        tare_strains: np.ndarray | None = None,
        with_covariance: bool = False,
        clamp_motion: np.ndarray | None = None,
    ) -> LinkEstimate:
        """Estimates pose and wrench for every sample.

        Args:
            strains: [ε_α, ε_y, ε_z] per station (dimensionless), (T, N_e, 3) or (N_e, 3).
            mask: stations to use, (T, N_e) or (N_e,) bool; default all (non-finite readings are dropped anyway).
            gravity_C0: gravity in {C0} (m/s²), (3,) or (T, 3); required for selfweight="model".
            tare_strains: unloaded strains (N_e, 3) or (T, N_e, 3) for selfweight="tare" (overrides the
                constructor's).
            with_covariance: also return `F_Cno_C0_cov` (see `EndpointWrenchSolver.covariance`).
            clamp_motion: the motion of the clamp frame {C0}, [a_C0 (3, m/s²), ω (3, rad/s), α (3, rad/s²)] in
                {C0} components ((9,) or (T, 9)): a_C0 the linear acceleration of C0's origin, ω and α the frame's
                angular velocity and acceleration. With selfweight="model" only: the wrench then removes the
                strains of the link's whole body-force load q (g − a(s)), a(s) = a_C0 + α × p(s) + ω × (ω × p(s))
                on the estimated shape (the link's own deflection rates neglected; docs/math.md section 3.8). A
                sample with a non-finite motion is invalid. None: a link at rest (gravity alone). A sample whose
                compensated estimate says its tip is held by a contact (`held_by_contact`, transverse force above
                `inertia_contact_force`) is estimated again without the motion (`LinkEstimate.held_by_contact`).
        """
        return self._estimate(
            strains, mask, gravity_C0, tare_strains, with_covariance, clamp_motion, self.inertia_contact_force
        )

    def _estimate(
        self, strains, mask, gravity_C0, tare_strains, with_covariance, clamp_motion, gate: float | None
    ) -> LinkEstimate:
        """`estimate` with the contact gate's threshold `gate` (N; None: off) given."""
        eps, _ = self._as_batch(strains)
        eps = self._drop_over_range(eps)
        T = eps.shape[0]
        if mask is not None:
            mask = np.broadcast_to(np.asarray(mask, dtype=bool), (T, self.num_stations))
        g = None if gravity_C0 is None else np.broadcast_to(np.asarray(gravity_C0, dtype=float), (T, 3))
        tare = tare_strains
        if tare is not None and np.ndim(tare) == 3:
            tare = np.broadcast_to(np.asarray(tare, dtype=float), eps.shape)
        motion = self._check_motion(clamp_motion, T)
        est = self._estimate_batch(eps, mask, g, tare, with_covariance, motion)
        if motion is None:
            return est
        # A tip held by a contact does not move with the clamp: those samples again without the motion.
        held = est.valid & held_by_contact(est.F_Cno_C0, gate)
        est.held_by_contact = held
        if held.any():
            rows = np.nonzero(held)[0]
            static = self._estimate_batch(
                eps[rows],
                None if mask is None else mask[rows],
                None if g is None else g[rows],
                tare[rows] if tare is not None and np.ndim(tare) == 3 else tare,
                with_covariance,
                None,
            )
            for f in dc.fields(LinkEstimate):
                value, target = getattr(static, f.name), getattr(est, f.name)
                if value is not None and target is not None and f.name != "held_by_contact":
                    target[rows] = value
        return est

    def _estimate_batch(self, eps, mask, g, tare, with_covariance, motion) -> LinkEstimate:
        """`estimate` of prepared arrays (eps (T, N_e, 3) with over-range readings dropped; mask, g, tare broadcast
        to T where given; motion (T, 9) or None), in chunks, without the contact gate."""
        T = eps.shape[0]
        if T <= _CHUNK:
            return self._estimate_chunk(eps, mask, g, tare, with_covariance, motion)
        # Chunks keep the temporaries in cache (large fresh arrays cost more in page faults than in arithmetic).
        parts = [
            self._estimate_chunk(
                eps[i : i + _CHUNK],
                None if mask is None else mask[i : i + _CHUNK],
                None if g is None else g[i : i + _CHUNK],
                tare[i : i + _CHUNK] if tare is not None and np.ndim(tare) == 3 else tare,
                with_covariance,
                None if motion is None else motion[i : i + _CHUNK],
            )
            for i in range(0, T, _CHUNK)
        ]
        return LinkEstimate(
            **{
                f.name: None
                if getattr(parts[0], f.name) is None
                else np.concatenate([getattr(part, f.name) for part in parts])
                for f in dc.fields(LinkEstimate)
            }
        )

    def estimate_packed(
        self,
        strains: np.ndarray,
        *,
        gravity_C0: np.ndarray | None = None,
        tare_strains: np.ndarray | None = None,
        clamp_motion: np.ndarray | None = None,
        contact_gate: bool = True,
    ) -> tuple[np.ndarray | None, float]:
        """One sample, packed: ([p_C0Cno (3), R_C0Cn row-major (9), F_Cno_Cn (6), F_Cno_C0 (6)] of shape (24,), or
        None if the sample is invalid; its `residual_ratio`).

        The same numbers as `estimate` for that sample, for callers that estimate one sample at a time (the Drake
        systems, at every gauge sample): the common cases skip the batch bookkeeping in one compiled kernel
        (`flexdrake.core._packed_kernel`, held equal to `estimate` by the tests): a series order with every reading
        finite and in range, gravity alone or the body forces of a moving clamp (`clamp_motion`), readings that
        pass the consistency test or that fail it (re-fitted without the one station that explains them, or
        invalid). Any other case (non-finite or over-range readings, which need the re-fit on the usable stations;
        a bend beyond the series' limit; order="exact") goes through `estimate`.

        Args:
            strains: (N_e, 3) or (3·N_e,), channel order of `estimate`.
            gravity_C0, tare_strains, clamp_motion: as for `estimate`, one sample ((3,), (N_e, 3), (9,)); a sample
                held by a contact (`held_by_contact`) is estimated again without the motion, as `estimate` does.
            contact_gate: False: compensated whatever the load (`inertia_contact_force` ignored; for a caller with a
                contact gate of its own, the modal observer, or one that applies this gate itself, the fused sensor).
        """
        packed, ratio, _ = self.estimate_packed_with_gate(
            strains,
            gravity_C0=gravity_C0,
            tare_strains=tare_strains,
            clamp_motion=clamp_motion,
            contact_force=self.inertia_contact_force if contact_gate else None,
        )
        return packed, ratio

    def estimate_packed_with_gate(
        self,
        strains: np.ndarray,
        *,
        gravity_C0: np.ndarray | None = None,
        tare_strains: np.ndarray | None = None,
        clamp_motion: np.ndarray | None = None,
        contact_force: float | None = None,
    ) -> tuple[np.ndarray | None, float, bool]:
        """`estimate_packed` with the contact gate's threshold given (N; None: off) and whether it held the sample:
        (packed or None, ratio, held by a contact). The kernel decides the gate in the same call (the wrench is
        linear in the body-force strains: one fit, one shape, two right-hand sides)."""
        flat = np.asarray(strains, dtype=float).reshape(-1)
        if flat.shape[0] != 3 * self.num_stations:
            raise ValueError(
                f"LinkEstimator: strains have {flat.shape[0]} entries; expected 3·N_e = {3 * self.num_stations}"
            )
        motion = None if clamp_motion is None else self._check_motion(clamp_motion, 1)
        if self.order == "exact":
            return self._estimate_packed_general(
                flat.reshape(1, -1, 3), gravity_C0, tare_strains, motion, contact_force
            )
        if tare_strains is not None:
            tare = np.asarray(tare_strains, dtype=float).reshape(-1)
        elif self._tare is not None:
            tare = self._tare.reshape(-1)
        elif self.selfweight == "tare":
            raise ValueError("LinkEstimator: selfweight='tare' needs tare_strains (constructor or call)")
        else:
            tare = self._no_tare
        if self.selfweight == "model":
            if gravity_C0 is None:
                raise ValueError("LinkEstimator: selfweight='model' needs gravity_C0 (m/s², expressed in {C0})")
            gravity = np.asarray(gravity_C0, dtype=float).reshape(3)
        else:
            gravity = self._no_gravity
        if motion is None:
            moving, quadrature = self._no_motion, self._no_motion_constants
        else:
            moving, quadrature = np.array(motion[0], dtype=float), self._kernel_motion_constants()  # a (9,) copy
        out = np.empty(24)
        status, ratio, _, held = _packed_kernel.estimate_one(
            flat, gravity, tare, moving, *self._kernel_constants, *quadrature,
            math.inf if contact_force is None else contact_force, out,
        )  # fmt: skip
        if status == _packed_kernel.GENERAL:  # dropped or over-range readings, a large bend: the numpy path
            return self._estimate_packed_general(
                flat.reshape(1, -1, 3), gravity_C0, tare_strains, motion, contact_force
            )
        return (out if status == _packed_kernel.OK else None), ratio, held

    def _estimate_packed_general(
        self,
        strains: np.ndarray,
        gravity_C0: np.ndarray | None,
        tare_strains: np.ndarray | None,
        clamp_motion: np.ndarray | None,
        contact_force: float | None,
    ) -> tuple[np.ndarray | None, float, bool]:
        """`estimate_packed_with_gate` through the batch path (any case); strains (1, N_e, 3)."""
        est = self._estimate(strains, None, gravity_C0, tare_strains, False, clamp_motion, contact_force)
        ratio = float(est.residual_ratio[0])
        held = bool(est.held_by_contact is not None and est.held_by_contact[0])
        if not est.valid[0]:
            return None, ratio, held
        packed = np.concatenate([est.p_C0Cno[0], est.R_C0Cn[0].ravel(), est.F_Cno_Cn[0], est.F_Cno_C0[0]])
        return packed, ratio, held

    def _estimate_chunk(
        self,
        eps: np.ndarray,
        mask: np.ndarray | None,
        gravity_C0: np.ndarray | None,
        tare_strains: np.ndarray | None,
        with_covariance: bool = False,
        clamp_motion: np.ndarray | None = None,
    ) -> LinkEstimate:
        use, all_used = self.fit.usable_stations(eps, mask)
        if all_used:  # the common case, kept lean: a single-sample call is dominated by per-call overhead
            a, valid = self.fit.fit(eps, None)
        else:
            a, valid = self.fit.fit(eps, use)
        residual_ratio = np.zeros(eps.shape[0])
        if self.false_alarm_rate is not None:
            residual_ratio = self.fit.residual_ratio(
                eps, a, None if all_used else use, self.strain_noise, self.false_alarm_rate
            )
            faulty = valid & (residual_ratio > 1.0)
            if np.logical_or.reduce(faulty):
                use, all_used = use.copy(), False
                for t in np.flatnonzero(faulty):
                    isolated = self._isolate_station(eps[t], use[t])
                    if isolated is None:
                        valid[t] = False
                    else:
                        use[t, isolated[0]], a[t] = False, isolated[1]
        if not all_used:
            valid &= use.sum(axis=1) >= self._min_stations
            a = np.where(valid[:, None], a, 0.0)  # evaluate on zeros, blank out afterwards

        p, R, int_p = self._poses(a)
        n = self._n_st
        p_i, R_i, p_n, R_n = p[:, :n], R[:, :n], p[:, n], R[:, n]

        delta, use_w = self._strain_change(
            eps, use, all_used, a, p, R, int_p, gravity_C0, tare_strains, valid, clamp_motion
        )
        F_0 = self.wrench_solver.wrench(
            p_i, R_i, p_n, delta, use_w, axial=R_n[:, :, 0], axial_weight=self._axial_weight
        )
        cov = None
        if with_covariance:
            cov = self.wrench_solver.covariance(
                p_i, R_i, p_n, self.strain_noise, use_w, axial=R_n[:, :, 0], axial_weight=self._axial_weight
            )
        # F_Cn = blockdiag(R_nᵀ, R_nᵀ) F_C0, i.e. each 3-vector (row) times R_n.
        F_n = (F_0.reshape(-1, 2, 3) @ R_n).reshape(-1, 6)

        if use_w is not None:
            valid &= use_w.sum(axis=1) >= self._min_stations
        # NaN and ±inf survive the sum, so one test covers every output entry.
        valid &= np.isfinite(np.add.reduce(F_0, axis=1) + np.add.reduce(p_n, axis=1))
        # An inextensible centreline cannot reach farther than its length: a second-order pose that does is a
        # series artefact, never valid. (First order never foreshortens, so every bent first-order tip lies a
        # little beyond L by construction; its error is the series error, which `series_error_limit` governs.)
        series_error = self.series_error(a)
        if self.order == "second":
            valid &= np.einsum("ti,ti->t", p_n, p_n) <= (self.link.length * (1.0 + 1e-9)) ** 2
        shape = slice(n + 1, n + 1 + self._n_shape)
        out = LinkEstimate(
            p_C0Cno=p_n,
            R_C0Cn=R_n,
            F_Cno_Cn=F_n,
            F_Cno_C0=F_0,
            valid=valid,
            stations_used=use,
            coefficients=a,
            shape_p=p[:, shape] if self._n_shape else None,
            shape_R=R[:, shape] if self._n_shape else None,
            F_Cno_C0_cov=cov,
            residual_ratio=residual_ratio,
            series_error=series_error,
            exact_pose=np.full(eps.shape[0], self.order == "exact"),
        )
        if self.series_error_limit is not None:
            over = series_error > self.series_error_limit
            if np.logical_or.reduce(over):  # large bends: those samples by exact integration
                exact = self._exact_estimator()._estimate_chunk(
                    eps[over],
                    None if mask is None else mask[over],
                    None if gravity_C0 is None else gravity_C0[over],
                    tare_strains[over] if tare_strains is not None and np.ndim(tare_strains) == 3 else tare_strains,
                    with_covariance,
                    None if clamp_motion is None else clamp_motion[over],
                )
                for f in dc.fields(LinkEstimate):
                    if f.name not in ("series_error", "residual_ratio") and getattr(out, f.name) is not None:
                        getattr(out, f.name)[over] = getattr(exact, f.name)
                valid = out.valid
        if not np.logical_and.reduce(valid):
            bad = ~valid
            for name in (
                "p_C0Cno",
                "R_C0Cn",
                "F_Cno_Cn",
                "F_Cno_C0",
                "coefficients",
                "shape_p",
                "shape_R",
                "F_Cno_C0_cov",
            ):
                value = getattr(out, name)
                if value is not None:
                    value[bad] = np.nan
        return out

    def _strain_change(
        self,
        eps: np.ndarray,
        use: np.ndarray,
        all_used: bool,
        a: np.ndarray,
        p: np.ndarray,
        R: np.ndarray,
        int_p: np.ndarray | None,
        gravity_C0: np.ndarray | None,
        tare_strains: np.ndarray | None,
        valid: np.ndarray,
        clamp_motion: np.ndarray | None = None,
    ) -> tuple[np.ndarray, np.ndarray | None]:
        """Δε (T, N_e, 3), the strains due to the endpoint load, and the stations usable for the wrench
        (None: all)."""
        if self.selfweight == "none":
            return eps, None if all_used else use
        if self.selfweight == "tare":
            tare = self._tare if tare_strains is None else self._check_tare(tare_strains)
            if tare is None:
                raise ValueError("LinkEstimator: selfweight='tare' needs tare_strains (constructor or call)")
            delta = eps - tare
            use_w = use & np.all(np.isfinite(delta), axis=-1)
            return delta, None if use_w.all() else use_w
        if gravity_C0 is None:
            raise ValueError("LinkEstimator: selfweight='model' needs gravity_C0 (m/s², expressed in {C0})")
        g = np.broadcast_to(np.asarray(gravity_C0, dtype=float), (eps.shape[0], 3))
        g_ok = np.logical_and.reduce(np.isfinite(g), axis=1)
        if not np.logical_and.reduce(g_ok):
            valid &= g_ok
            g = np.where(g_ok[:, None], g, 0.0)
        n = self._n_st
        if self._quad is not None:
            start, W = self._quad
            int_p = np.einsum("iq,tqj->tij", W, p[:, start:])
        if clamp_motion is None:
            eps_sw = self.wrench_solver.self_weight_strains(p[:, :n], R[:, :n], int_p, g)
            return eps - eps_sw, None if all_used else use
        # Body forces q (g − a(s)) on a moving arm (docs/math.md section 3.8): the uniform part g − a_C0 is the
        # self-weight term; the rotational part by quadrature on the estimated shape.
        motion_ok = np.logical_and.reduce(np.isfinite(clamp_motion), axis=1)
        if not np.logical_and.reduce(motion_ok):
            valid &= motion_ok
            clamp_motion = np.where(motion_ok[:, None], clamp_motion, 0.0)
        eps_sw = self.wrench_solver.self_weight_strains(p[:, :n], R[:, :n], int_p, g - clamp_motion[:, :3])
        if self._quad is not None:
            p_nodes, W = p[:, self._quad[0] :], self._quad[1]
        else:
            pose, W = self._motion_quadrature()
            p_nodes = pose.poses(a)[0]
        eps_sw = eps_sw + self.wrench_solver.rotating_frame_strains(
            p[:, :n], R[:, :n], p_nodes, W, clamp_motion[:, 3:6], clamp_motion[:, 6:9]
        )
        return eps - eps_sw, None if all_used else use

    def _motion_quadrature(self) -> tuple[SeriesPose, np.ndarray]:
        """The series orders' body-force quadrature (built on first use): the pose evaluator at its nodes and the
        weights (N_e, K) of ∫_{s_i}^L."""
        if self._motion_quad is None:
            # Positions are polynomials of degree ≤ 2 max(sizes) + 1 in s (second order), so the integrand,
            # bilinear in p, has degree ≤ 4 max(sizes) + 2: 2 max(sizes) + 2 Gauss points per interval are exact.
            nodes, Wm = _interval_quadrature(
                self.link.station_arc_lengths, self.link.length, 2 * max(self.fit.sizes) + 2
            )
            self._motion_quad = (SeriesPose(self.fit, nodes, "first" if self.order == "first" else "second"), Wm)
        return self._motion_quad

    def _check_motion(self, clamp_motion: np.ndarray | None, T: int) -> np.ndarray | None:
        """clamp_motion as a (T, 9) array (None stays None); refused unless selfweight="model"."""
        if clamp_motion is None:
            return None
        if self.selfweight != "model":
            raise ValueError(
                f"LinkEstimator: clamp_motion needs selfweight='model' (body forces on the modelled shape); this "
                f"estimator has selfweight={self.selfweight!r}"
            )
        motion = np.asarray(clamp_motion, dtype=float)
        if motion.shape not in ((9,), (T, 9)):
            raise ValueError(
                f"LinkEstimator: clamp_motion has shape {motion.shape}; expected (9,) or (T, 9) = ({T}, 9): "
                "[a_C0 (m/s²), ω (rad/s), α (rad/s²)] in {C0}"
            )
        return np.broadcast_to(motion, (T, 9))

    def _fit(self, strains: np.ndarray, mask: np.ndarray | None) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        """Curvature coefficients (T, M), validity (T,) and the usable stations (T, N_e; None: all) of strains (T,
        N_e, 3) or (N_e, 3), after dropping over-range readings; the pose-only part of `estimate`."""
        eps = self._drop_over_range(self._as_batch(strains)[0])
        if mask is not None:
            mask = np.broadcast_to(np.asarray(mask, dtype=bool), eps.shape[:2])
        use, all_used = self.fit.usable_stations(eps, mask)
        if all_used:
            a, valid = self.fit.fit(eps, None)
            return a, valid, None
        a, valid = self.fit.fit(eps, use)  # invalid where too few stations are usable for the fit
        return np.where(valid[:, None], a, 0.0), valid, use

    def shape(self, strains: np.ndarray, s: np.ndarray, *, mask: np.ndarray | None = None) -> LinkShape:
        """The estimated shape at arc lengths s (S,), in m: poses X_C0C(s) of the fitted curvature, integrated in
        this estimator's order (the pose of `estimate` at other points, for plotting and display).

        Builds the pose evaluators for `s` once and keeps them for the last `s` (call it with a fixed s); samples
        whose series error is over `series_error_limit` are integrated exactly, as `estimate` does. The wrench and
        the self-weight handling play no part.
        """
        a, valid, _ = self._fit(strains, mask)
        s = np.asarray(s, dtype=float).ravel()
        key = s.tobytes()
        if self._shape_evaluators is None or self._shape_evaluators[0] != key:
            L = self.link.length
            if s.size == 0 or not np.all(np.isfinite(s)) or s.min() < 0 or s.max() > L:
                raise ValueError(f"LinkEstimator.shape: s={s!r} must be non-empty and lie in [0, L={L!r}]")
            exact = ExactPose(self.fit, s, max_step=self._max_step).poses
            series = None if self.order == "exact" else SeriesPose(self.fit, s, self.order).poses
            self._shape_evaluators = (key, series, exact)
        _, series, exact = self._shape_evaluators
        if series is None:
            p, R = exact(a)
        else:
            p, R = series(a)
            if self.series_error_limit is not None:  # large bends: exact integration, as in `estimate`
                over = self.series_error(a) > self.series_error_limit
                if np.logical_or.reduce(over):
                    p[over], R[over] = exact(a[over])
        p[~valid] = np.nan
        R[~valid] = np.nan
        return LinkShape(p_C0C=p, R_C0C=R, valid=valid)

    def wrench_covariance(self, strains: np.ndarray, *, mask: np.ndarray | None = None) -> np.ndarray:
        """Covariance of F_Cno_C0 (T, 6, 6) for white gauge noise of `strain_noise`, at the pose the strains give
        (what `estimate(..., with_covariance=True)` returns, without the wrench itself): it depends on the pose,
        the stations used and the axial-force prior, not on the self-weight handling. NaN where invalid."""
        eps = self._as_batch(strains)[0]
        if mask is not None:
            mask = np.broadcast_to(np.asarray(mask, dtype=bool), eps.shape[:2])
        a, valid, use = self._fit(eps, mask)
        p, R, _ = self._poses(a)
        n = self._n_st
        cov = self.wrench_solver.covariance(
            p[:, :n], R[:, :n], p[:, n], self.strain_noise, use, axial=R[:, n, :, 0], axial_weight=self._axial_weight
        )
        if use is not None:
            valid &= use.sum(axis=1) >= self._min_stations
        if self.series_error_limit is not None:  # large bends: at the exact pose, as in `estimate`
            over = self.series_error(a) > self.series_error_limit
            if np.logical_or.reduce(over):
                cov[over] = self._exact_estimator().wrench_covariance(
                    eps[over], mask=None if mask is None else mask[over]
                )
        cov[~valid] = np.nan
        return cov
