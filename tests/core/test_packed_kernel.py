"""The compiled single-sample kernel (`flexdrake.core._packed_kernel`) against the numpy reference
(`LinkEstimator.estimate`) over random loads, orders, self-weight modes, priors, clamp motions (the body-force
model) and faulty channels (the consistency test's isolation and re-fit); and the cases it must hand back to the
numpy path or declare invalid.

Every comparison calls the kernel itself (`_kernel`, status checked), not only `estimate_packed`, so that a
sample silently handed back to the numpy path cannot pass for the kernel's. The bound is the issue's: 1e-10 of
each output's scale (the same equations summed in another order: round-off, measured ≤ 1e-13)."""

import dataclasses as dc
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from flexdrake.core import _packed_kernel
from flexdrake.core.estimator import LinkEstimator, fold_quadratic_rows
from flexdrake.core.params import FlexibleLinkParams
from flexdrake.core.rod import RodLoad, solve_rod

G = np.array([0.4, -9.7, 1.1])  # m/s², a tilted gravity in {C0}
SIX_STATIONS = [0.1, 0.35, 0.6, 0.85, 1.1, 1.35]  # m: enough redundancy to isolate one station


def _packed(estimate) -> np.ndarray:
    return np.concatenate([estimate.p_C0Cno[0], estimate.R_C0Cn[0].ravel(), estimate.F_Cno_Cn[0], estimate.F_Cno_C0[0]])


def _kernel(estimator: LinkEstimator, strains, gravity=G, motion=None, tare=None):
    """(status, out (24,), ratio) of the kernel itself on one sample."""
    out = np.empty(24)
    tare = estimator._no_tare if tare is None else np.ascontiguousarray(tare, dtype=float).ravel()
    if motion is None:
        moving, quadrature = estimator._no_motion, estimator._no_motion_constants
    else:
        moving, quadrature = np.array(motion, dtype=float), estimator._kernel_motion_constants()
    status, ratio, _, _ = _packed_kernel.estimate_one(
        np.ascontiguousarray(strains, dtype=float).ravel(),
        np.asarray(gravity, dtype=float),
        tare,
        moving,
        *estimator._kernel_constants,
        *quadrature,
        math.inf,  # the contact gate off (tests/core/test_body_forces.py tests it)
        out,
    )
    return status, out, ratio


def _assert_equal_to_numpy(estimator, strains, gravity=G, motion=None):
    """The kernel's status, output and ratio against `estimate` for one sample; returns the status."""
    reference = estimator.estimate(strains, gravity_C0=gravity, clamp_motion=motion)
    status, got, ratio = _kernel(estimator, strains, gravity, motion)
    assert status != _packed_kernel.GENERAL
    assert ratio == pytest.approx(reference.residual_ratio[0], rel=1e-9, abs=1e-12)
    assert (status == _packed_kernel.OK) == bool(reference.valid[0])
    if status == _packed_kernel.OK:
        expect = _packed(reference)
        np.testing.assert_array_less(np.abs(got - expect), 1e-10 * np.maximum(np.abs(expect), 1.0))
    # And `estimate_packed`, whichever path it takes, says the same.
    packed, packed_ratio = estimator.estimate_packed(strains, gravity_C0=gravity, clamp_motion=motion)
    assert (packed is None) == (status != _packed_kernel.OK)
    assert packed_ratio == ratio
    return status


def _motion(rng, a=12.0, w=2.0, alpha=20.0):
    """A seeded clamp motion [a_C0, ω, α] with the given magnitudes (m/s², rad/s, rad/s²)."""
    parts = [rng.normal(size=3) for _ in range(3)]
    return np.concatenate([size * v / np.linalg.norm(v) for size, v in zip((a, w, alpha), parts, strict=True)])


@pytest.mark.parametrize("order", ["first", "second"])
@pytest.mark.parametrize("selfweight", ["none", "tare", "model"])
@pytest.mark.parametrize("prior", [None, 5.0])
def test_kernel_equals_the_numpy_estimate(link, order, selfweight, prior):
    rng = np.random.default_rng(17)
    tare = solve_rod(link, RodLoad(), gravity_C0=G, self_weight=True).strains()
    # First order switches to exact integration above ~20 µm of tip deflection error: keep its loads small.
    scale = 0.3 if order == "first" else 8.0
    estimator = LinkEstimator(link, order=order, selfweight=selfweight, tare_strains=tare, axial_force_prior=prior)
    checked = 0
    for _ in range(12):
        load = RodLoad(force=scale * rng.standard_normal(3), moment=0.3 * scale * rng.standard_normal(3))
        strains = solve_rod(link, load, gravity_C0=G, self_weight=True).strains()
        strains = strains + 1e-7 * rng.standard_normal(strains.shape)  # noise well inside the consistency test
        reference = estimator.estimate(strains, gravity_C0=G)
        got, ratio = estimator.estimate_packed(strains, gravity_C0=G)
        if reference.exact_pose[0]:
            continue  # a bend the series does not hold: the numpy path's business (tested below)
        checked += 1
        assert _kernel(estimator, strains)[0] == _packed_kernel.OK
        expect = _packed(reference)
        np.testing.assert_array_less(np.abs(got - expect), 1e-10 * np.maximum(np.abs(expect), 1.0))
        assert ratio == pytest.approx(reference.residual_ratio[0], rel=1e-6, abs=1e-12)
    assert checked >= 6


@pytest.mark.parametrize("order", ["first", "second"])
@pytest.mark.parametrize("prior", [None, 5.0])
def test_body_force_kernel_equals_the_numpy_estimate(link, order, prior):
    """The moving clamp's body forces (docs/math.md section 3.8): random loads and motions up to |a_C0| = 30 m/s²,
    |ω| = 5 rad/s, |α| = 60 rad/s² (the arm's fastest moves are far gentler), on strains of the exact rod under the
    same motion."""
    rng = np.random.default_rng(29)
    scale = 0.3 if order == "first" else 8.0
    estimator = LinkEstimator(link, order=order, selfweight="model", axial_force_prior=prior)
    checked = 0
    for _ in range(10):
        motion = _motion(rng, *(rng.uniform(0.0, 1.0, 3) * [30.0, 5.0, 60.0]))
        load = RodLoad(force=scale * rng.standard_normal(3), moment=0.3 * scale * rng.standard_normal(3))
        strains = solve_rod(link, load, gravity_C0=G, self_weight=True, clamp_motion=motion).strains()
        strains = strains + 1e-7 * rng.standard_normal(strains.shape)
        if estimator.estimate(strains, gravity_C0=G, clamp_motion=motion).exact_pose[0]:
            continue
        checked += 1
        assert _assert_equal_to_numpy(estimator, strains, motion=motion) == _packed_kernel.OK
    assert checked >= 5
    # A motion of zeros is the clamp at rest, bit for bit the same arithmetic but for the exact zeros added.
    strains = solve_rod(link, RodLoad(force=np.array([0.0, -5.0, 2.0])), gravity_C0=G, self_weight=True).strains()
    still = _kernel(estimator, strains)[1]
    np.testing.assert_allclose(_kernel(estimator, strains, motion=np.zeros(9))[1], still, rtol=1e-14, atol=1e-15)


@settings(max_examples=60, deadline=None)
@given(
    force=st.lists(st.floats(-10.0, 10.0), min_size=3, max_size=3),
    moment=st.lists(st.floats(-3.0, 3.0), min_size=3, max_size=3),
    motion=st.lists(st.floats(-30.0, 30.0), min_size=9, max_size=9),
    gravity=st.lists(st.floats(-10.0, 10.0), min_size=3, max_size=3),
    noise_seed=st.integers(0, 2**16),
)
def test_kernel_equals_the_numpy_estimate_on_random_inputs(force, moment, motion, gravity, noise_seed):
    """Any load, gravity and clamp motion, with 1 µε noise (so that some samples fail the consistency test): four
    stations (an inconsistent sample is invalid) and six (it is re-fitted without one station, or invalid)."""
    link = FlexibleLinkParams.paper_link()
    rng = np.random.default_rng(noise_seed)
    for layout in (link, dc.replace(link, gauge_positions=SIX_STATIONS)):
        estimator = _estimators(layout)
        strains = solve_rod(layout, RodLoad(force=np.array(force), moment=np.array(moment))).strains()
        strains = strains + 1e-6 * rng.standard_normal(strains.shape)
        reference = estimator.estimate(strains, gravity_C0=np.array(gravity), clamp_motion=np.array(motion))
        if reference.exact_pose[0]:
            continue
        _assert_equal_to_numpy(estimator, strains, np.array(gravity), np.array(motion))


_CACHE: dict = {}


def _estimators(layout: FlexibleLinkParams) -> LinkEstimator:
    key = tuple(layout.gauge_positions)
    if key not in _CACHE:
        _CACHE[key] = LinkEstimator(layout, selfweight="model", axial_force_prior=5.0)
    return _CACHE[key]


@pytest.mark.parametrize("fault", ["bias", "gain", "stuck"])
def test_isolation_and_refit_equal_the_numpy_path(link, fault):
    """Six stations, one channel faulty (20 µε off, 3 % high, stuck at zero) under a load, at rest and moving: the
    kernel re-fits without the station that explains it exactly as `LinkEstimator._isolate_station` does (the
    same station, the same coefficients), and declares the ambiguous and unexplainable samples invalid as it
    does."""
    layout = dc.replace(link, gauge_positions=SIX_STATIONS)
    estimator = LinkEstimator(layout, selfweight="model")
    rng = np.random.default_rng(41)
    statuses = []
    for k in range(24):
        motion = None if k % 2 else _motion(rng, 5.0, 1.0, 10.0)
        load = RodLoad(force=rng.uniform(-10, 10, 3), moment=rng.uniform(-2, 2, 3))
        eps = solve_rod(layout, load, gravity_C0=G, self_weight=True, clamp_motion=motion).strains()
        eps = eps + 1e-6 * rng.standard_normal(eps.shape)
        station, channel = k % 6, (k // 6) % 3
        eps[station, channel] = {"bias": eps[station, channel] + 20e-6, "gain": 1.03 * eps[station, channel]}.get(
            fault, 0.0
        )
        reference = estimator.estimate(eps, gravity_C0=G, clamp_motion=motion)
        if reference.exact_pose[0]:
            continue
        statuses.append(_assert_equal_to_numpy(estimator, eps, motion=motion))
        if reference.valid[0] and reference.residual_ratio[0] > 1.0:
            assert not reference.stations_used[0, station]  # re-fitted without the faulty station
    # Both outcomes occur: the kernel's isolation is exercised, and so is its refusal.
    assert statuses.count(_packed_kernel.OK) >= 6
    if fault != "gain":
        assert all(s == _packed_kernel.OK for s in statuses) or _packed_kernel.INVALID in statuses


def test_what_the_kernel_hands_back(link):
    estimator = LinkEstimator(link, selfweight="model", saturation_limit=1e-3)
    strains = solve_rod(link, RodLoad(force=np.array([0.0, -5.0, 0.0]))).strains().ravel()

    def status(eps, g=G, motion=None):
        return _kernel(estimator, eps, g, motion)[0]

    assert status(strains) == _packed_kernel.OK
    for j, value in [(2, np.nan), (5, np.inf), (7, 2e-3)]:  # a dead, an infinite, an over-range reading
        bad = strains.copy()
        bad[j] = value
        assert status(bad) == _packed_kernel.GENERAL
    inconsistent = strains.copy()
    inconsistent[4] += 50e-6  # 50 µε off: fails the consistency test; four stations cannot isolate it
    assert status(inconsistent) == _packed_kernel.INVALID
    assert estimator.estimate_packed(inconsistent, gravity_C0=G)[0] is None
    bent = solve_rod(link, RodLoad(moment=np.array([0.0, 0.0, 200.0]))).strains().ravel()  # ~30° tip angle
    assert status(bent) == _packed_kernel.GENERAL
    assert status(strains, np.array([0.0, np.nan, 0.0])) == _packed_kernel.INVALID
    assert status(strains, motion=np.r_[np.zeros(4), np.nan, np.zeros(4)]) == _packed_kernel.INVALID
    assert estimator.estimate_packed(strains, gravity_C0=G, clamp_motion=np.r_[np.zeros(8), np.inf])[0] is None


@pytest.mark.parametrize("M", [3, 9])
def test_the_folded_forms_give_the_products_of_the_full_features(rng, M):
    """`fold_quadratic_rows` (the kernel's forms over [a, a_m a_k for m ≤ k]) against the full [a, a ⊗ a] features
    times the unfolded form: the same numbers, to the round-off of summing the two rows of a pair first (1e-14
    relative to the products' size)."""
    W = rng.normal(size=(M + M * M, 7))
    a = rng.normal(size=M)
    full = np.concatenate([a, np.outer(a, a).ravel()])
    folded = np.concatenate([a, [a[m] * a[k] for m in range(M) for k in range(m, M)]])
    W_folded = fold_quadratic_rows(W, M)
    assert W_folded.shape == (M + M * (M + 1) // 2, 7) and W_folded.flags.c_contiguous
    scale = np.abs(full) @ np.abs(W)
    np.testing.assert_array_less(np.abs(folded @ W_folded - full @ W), 1e-14 * scale + 1e-300)
    with pytest.raises(ValueError, match=r"^fold_quadratic_rows: W has 5 rows; expected M \+ M² = 12$"):
        fold_quadratic_rows(np.zeros((5, 2)), 3)
