"""The core estimator against the exact rod (the accuracy targets of issue 'Core estimator'), faults, batches,
properties."""

import dataclasses as dc
import math

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from flexdrake.core import paper
from flexdrake.core.estimator import LinkEstimator
from flexdrake.core.paper_study import paper_load_solution, rotation_angle_deg
from flexdrake.core.params import FlexibleLinkParams
from flexdrake.core.rod import RodLoad, solve_rod
from flexdrake.core.spatial import quaternion_from_rotation, so3_exp

E_Y = np.array([0.0, 1.0, 0.0])
FY, MX, MZ = 4, 0, 2  # indices in [torque; force]


def _rel_errors(F, truth):
    return np.abs((F[[FY, MX, MZ]] - truth[[FY, MX, MZ]]) / truth[[FY, MX, MZ]])


@pytest.fixture(scope="module")
def paper_solutions():
    link = FlexibleLinkParams.paper_link()
    return {m: paper_load_solution(link, m) for m in paper.PAPER_MASSES}


# ---------------------------------------------------------------- accuracy at the paper loads
def test_second_order_at_paper_loads(link, paper_solutions):
    est = LinkEstimator(link, order="second", selfweight="none", axial_force_prior=None)
    errors = {}
    for m, sol in paper_solutions.items():
        e = est.estimate(sol.strains())
        errors[m] = np.linalg.norm(e.p_C0Cno[0] - sol.p_C0Cno)
        # Wrench: ≤ 0.01 % on F_y, M_x, M_z (issue target) at both loads.
        assert np.all(_rel_errors(e.F_Cno_C0[0], sol.F_Cno_C0) <= 1e-4), m
    # Position: ≤ 0.01 mm at the 1.357 kg load (25 mm deflection; docs/math.md gives 3e-3 mm).
    assert errors[1.357] <= 1e-5
    # At 2.273 kg the second-order truncation has grown as the cube of the load (docs/math.md section 2); the ratio
    # pins that down to 10 % (the fit error, ~1e-7 m, is negligible against it).
    ratio = errors[2.273] / errors[1.357]
    assert ratio == pytest.approx((2.273 / 1.357) ** 3, rel=0.10)


def test_exact_integration_at_paper_loads(link, paper_solutions):
    est = LinkEstimator(link, order="exact", selfweight="none", axial_force_prior=None)
    for sol in paper_solutions.values():
        e = est.estimate(sol.strains())
        assert np.linalg.norm(e.p_C0Cno[0] - sol.p_C0Cno) <= 1e-6  # ≤ 0.001 mm (issue target)
        assert rotation_angle_deg(e.R_C0Cn[0], sol.R_C0Cn) <= 1e-4
        assert np.all(_rel_errors(e.F_Cno_C0[0], sol.F_Cno_C0) <= 1e-4)


def test_exact_integration_at_twenty_percent_deflection(link):
    P = 170.0  # N: tip deflection 0.2 L (checked below)
    sol = solve_rod(link, RodLoad(force=P * E_Y))
    assert sol.p_C0Cno[1] / link.length == pytest.approx(0.20, abs=0.005)
    exact = LinkEstimator(link, order="exact", selfweight="none", axial_force_prior=None).estimate(sol.strains())
    series = LinkEstimator(
        link, order="second", series_error_limit=None, selfweight="none", axial_force_prior=None
    ).estimate(sol.strains())
    guarded = LinkEstimator(link, order="second", selfweight="none", axial_force_prior=None).estimate(sol.strains())
    assert np.linalg.norm(exact.p_C0Cno[0] - sol.p_C0Cno) <= 1e-4  # ≤ 0.1 mm (issue target)
    assert np.linalg.norm(series.p_C0Cno[0] - sol.p_C0Cno) >= 1e-3  # the second-order series is off by millimetres
    # ... which its error estimate sees, so the default estimator integrates this sample exactly.
    assert guarded.exact_pose[0] and np.linalg.norm(guarded.p_C0Cno[0] - sol.p_C0Cno) <= 1e-4


def test_first_order_shows_the_missing_foreshortening(link, paper_solutions):
    sol = paper_solutions[1.357]
    from flexdrake.core.curvature_fit import CurvatureFit
    from flexdrake.core.pose_series import SeriesPose

    fit = CurvatureFit(link)
    a, _ = fit.fit(sol.strains()[None], None)
    p_first = SeriesPose(fit, np.array([link.length]), "first").poses(a)[0][0, 0]
    dp = p_first - sol.p_C0Cno
    # ≈ 0.3 mm (docs/math.md: 0.33 mm), mostly along x: P1 has p_x = L, the truth is shortened by ~0.27 mm.
    assert 0.25e-3 <= np.linalg.norm(dp) <= 0.40e-3
    assert abs(dp[0]) >= 0.8 * np.linalg.norm(dp)
    # So the first-order tip lies beyond the link's reach. By default the estimator sees its 0.3 mm truncation
    # error and integrates the sample exactly instead.
    assert np.linalg.norm(p_first) > link.length
    default = LinkEstimator(link, order="first", selfweight="none", axial_force_prior=None).estimate(sol.strains())
    assert default.valid[0] and default.exact_pose[0] and np.linalg.norm(default.p_C0Cno[0] - sol.p_C0Cno) < 1e-6


# ---------------------------------------------------------------- self-weight
@pytest.mark.parametrize("mass", paper.PAPER_MASSES)
def test_selfweight_model_matches_tare(link, mass):
    g = paper.gravity_C0()
    loaded = paper_load_solution(link, mass, self_weight=True)
    unloaded = solve_rod(link, RodLoad(), gravity_C0=g, self_weight=True)
    tare = LinkEstimator(link, selfweight="tare", tare_strains=unloaded.strains(), axial_force_prior=None).estimate(
        loaded.strains()
    )
    model = LinkEstimator(link, selfweight="model", axial_force_prior=None).estimate(loaded.strains(), gravity_C0=g)
    # Issue target: the two agree to within 0.05 N (forces) at the paper loads.
    assert np.all(np.abs(model.F_Cno_C0[0, 3:] - tare.F_Cno_C0[0, 3:]) <= 0.05)
    # Both recover the dead weight (the truth) to 0.5 % on F_y, M_x, M_z; the model does better.
    truth = loaded.F_Cno_C0
    assert np.all(_rel_errors(model.F_Cno_C0[0], truth) <= 5e-3)
    assert np.all(_rel_errors(tare.F_Cno_C0[0], truth) <= 5e-3)
    # The pose always comes from the full strains (the real, sagging shape): right to the second-order truncation,
    # 3e-3 mm at 25 mm deflection growing as its cube, 0.02 mm at the 44 mm of the heavier weight plus sag.
    assert np.linalg.norm(model.p_C0Cno[0] - loaded.p_C0Cno) <= 2.5e-5
    np.testing.assert_array_equal(model.p_C0Cno, tare.p_C0Cno)


def test_selfweight_model_beats_tare_when_link_rolls(link):
    g0 = paper.gravity_C0()
    tare_strains = solve_rod(link, RodLoad(), gravity_C0=g0, self_weight=True).strains()
    g_rolled = np.array([0.0, 0.0, -paper.PAPER_GRAVITY])  # link turned 90° about its axis since the tare
    loaded = paper_load_solution(link, 1.357, self_weight=True, gravity_C0=g_rolled)
    tare = LinkEstimator(link, selfweight="tare", tare_strains=tare_strains, axial_force_prior=None).estimate(
        loaded.strains()
    )
    model = LinkEstimator(link, selfweight="model", axial_force_prior=None).estimate(
        loaded.strains(), gravity_C0=g_rolled
    )
    observable = [0, 1, 2, 4, 5]  # all but F_x, which absorbs any misfit (docs/math.md section 3)
    err_tare = np.abs(tare.F_Cno_C0[0, observable] - loaded.F_Cno_C0[observable]).max()
    err_model = np.abs(model.F_Cno_C0[0, observable] - loaded.F_Cno_C0[observable]).max()
    assert err_tare > 1.0  # the stale tare is wrong by about the link's own weight (3.9 N)
    assert err_model < 0.05 * err_tare


def test_selfweight_model_exact_order(link):
    g = paper.gravity_C0()
    loaded = paper_load_solution(link, 2.273, self_weight=True)
    e = LinkEstimator(link, order="exact", selfweight="model", axial_force_prior=None).estimate(
        loaded.strains(), gravity_C0=g
    )
    assert np.all(_rel_errors(e.F_Cno_C0[0], loaded.F_Cno_C0) <= 5e-4)


def test_selfweight_modes_require_their_inputs(link):
    eps = np.zeros((4, 3))
    with pytest.raises(ValueError, match="gravity_C0"):
        LinkEstimator(link, selfweight="model", axial_force_prior=None).estimate(eps)
    with pytest.raises(ValueError, match="tare_strains"):
        LinkEstimator(link, selfweight="tare", axial_force_prior=None).estimate(eps)
    with pytest.raises(ValueError, match=r"tare_strains has shape \(3,\)"):
        LinkEstimator(link, selfweight="tare", tare_strains=np.zeros(3), axial_force_prior=None)
    with pytest.raises(ValueError, match="order='third'"):
        LinkEstimator(link, order="third", selfweight="none", axial_force_prior=None)
    with pytest.raises(ValueError, match="selfweight='auto'"):
        LinkEstimator(link, selfweight="auto", axial_force_prior=None)


def test_nan_gravity_invalidates_the_sample(link):
    e = LinkEstimator(link, selfweight="model", axial_force_prior=None).estimate(
        np.zeros((2, 4, 3)), gravity_C0=[[0, -9.8, 0], [np.nan] * 3]
    )
    np.testing.assert_array_equal(e.valid, [True, False])
    assert np.all(np.isnan(e.F_Cno_C0[1]))


# ---------------------------------------------------------------- noise
def test_monte_carlo_matches_linearised_wrench_std(link, paper_solutions, rng):
    sigma = 1e-6  # 1 µε white noise
    sol = paper_solutions[1.357]
    est = LinkEstimator(
        link, false_alarm_rate=None, selfweight="none", axial_force_prior=None
    )  # linear noise propagation; the fault test is tested below
    eps0 = sol.strains()
    # Linearised: central-difference Jacobian of the full estimate (pose and wrench) in the 12 strains.
    h = 1e-9
    J = np.empty((6, 12))
    for j in range(12):
        d = np.zeros(12)
        d[j] = h
        plus = est.estimate(eps0 + d.reshape(4, 3)).F_Cno_C0[0]
        minus = est.estimate(eps0 - d.reshape(4, 3)).F_Cno_C0[0]
        J[:, j] = (plus - minus) / (2 * h)
    std_lin = sigma * np.linalg.norm(J, axis=1)
    samples = est.estimate(eps0 + sigma * rng.standard_normal((4000, 4, 3))).F_Cno_C0
    std_mc = samples.std(axis=0)
    # 4000 samples estimate a std to ~1.1 % (1/√(2N)); the issue asks for agreement within 10 %.
    np.testing.assert_allclose(std_mc, std_lin, rtol=0.10)
    # docs/math.md section 3: ≈ 0.3 N in F_y, 0.016 N·m in M_x, 0.07 N·m in M_z per µε; F_x is poorly observable.
    assert std_lin[FY] == pytest.approx(0.3, rel=0.3)
    assert std_lin[MX] == pytest.approx(0.016, rel=0.3)
    assert std_lin[MZ] == pytest.approx(0.07, rel=0.3)
    assert std_lin[3] > 10 * std_lin[FY]
    # The estimator's own covariance (the least squares at the estimated pose, its pose noise neglected: a 1e-4
    # relative effect) gives the same stds: to 2 % of the full linearisation, to 10 % of the Monte Carlo.
    cov = est.estimate(eps0, with_covariance=True).F_Cno_C0_cov[0]
    std_cov = sigma * np.sqrt(np.diag(cov)) / est.strain_noise
    np.testing.assert_allclose(std_cov, std_lin, rtol=0.02)
    np.testing.assert_allclose(cov, cov.T, rtol=1e-12, atol=1e-12 * np.abs(cov).max())


def test_covariance_reports_the_poorly_observed_axial_force(link, paper_solutions, rng):
    """docs/math.md section 3: F_x is poorly observable; the covariance says so, and the MAP prior's posterior
    covariance matches its Monte Carlo."""
    eps0 = paper_solutions[1.357].strains()
    sigma = 1e-6
    straight = (
        LinkEstimator(link, selfweight="none", axial_force_prior=None)
        .estimate(np.zeros((4, 3)), with_covariance=True)
        .F_Cno_C0_cov[0]
    )
    assert np.sqrt(straight[3, 3]) > 1e3  # N: undeformed link, F_x unobservable (rank 5; the ridge bounds it)
    prior = LinkEstimator(
        link, axial_force_prior=5.0, strain_noise=sigma, false_alarm_rate=None, selfweight="none"
    )  # noise only
    cov = prior.estimate(eps0, with_covariance=True).F_Cno_C0_cov[0]
    samples = prior.estimate(eps0 + sigma * rng.standard_normal((4000, 4, 3))).F_Cno_C0
    # The posterior covariance is the spread of repeated readings plus the uncertainty the prior admits on F_x
    # (σ_axial = 5 N) and on what correlates with it: the moments M_x, M_z, uncorrelated with F_x, match the Monte
    # Carlo to its ~1.1 % (+ margin) accuracy; F_y (correlated) is larger than the spread; F_x is bounded by the
    # prior, and far above the spread (~0.1 N: the prior pins the reading near zero).
    std_mc, std_post = samples.std(axis=0), np.sqrt(np.diag(cov))
    np.testing.assert_allclose(std_mc[[MX, MZ]], std_post[[MX, MZ]], rtol=0.05)
    assert std_mc[FY] < std_post[FY] < 3 * std_mc[FY]
    assert std_mc[3] < std_post[3] < 5.0
    # Invalid samples get NaN covariances, as every other output.
    dead = eps0.copy()
    dead[[0, 3], 0] = np.nan
    assert np.all(np.isnan(prior.estimate(dead, with_covariance=True).F_Cno_C0_cov[0]))


# ---------------------------------------------------------------- faults
def test_dead_station_is_dropped_and_the_rest_refit(link, paper_solutions):
    sol = paper_solutions[1.357]
    eps = sol.strains()
    dead = eps.copy()
    dead[1, 2] = np.nan
    reduced = dc.replace(FlexibleLinkParams.paper_link(), gauge_positions=[0.15, 0.85, 1.2])
    expect = LinkEstimator(reduced, selfweight="none", axial_force_prior=None).estimate(np.delete(eps, 1, axis=0))
    got = LinkEstimator(link, selfweight="none", axial_force_prior=None).estimate(dead)
    assert got.valid[0]
    np.testing.assert_array_equal(got.stations_used[0], [True, False, True, True])
    np.testing.assert_allclose(got.p_C0Cno, expect.p_C0Cno, rtol=0, atol=1e-13)
    # Same least-squares problem, solved with different equilibration: equal to rounding, except the axial force
    # F_x (index 3), the nearly unobservable direction (docs/math.md section 3), which agrees to 1e-7 N.
    np.testing.assert_allclose(np.delete(got.F_Cno_C0, 3, 1), np.delete(expect.F_Cno_C0, 3, 1), rtol=1e-9, atol=1e-10)
    assert abs(got.F_Cno_C0[0, 3] - expect.F_Cno_C0[0, 3]) <= 1e-7
    # The caller's mask does the same as a NaN reading.
    masked = LinkEstimator(link, selfweight="none", axial_force_prior=None).estimate(
        eps, mask=[True, False, True, True]
    )
    np.testing.assert_allclose(masked.F_Cno_C0, got.F_Cno_C0, rtol=1e-12)


def test_too_few_stations_give_nan_and_invalid(link, paper_solutions):
    eps = np.repeat(paper_solutions[1.357].strains()[None], 3, axis=0)
    eps[1, 0, 0] = np.nan
    eps[1, 2, 1] = np.inf  # two dead stations leave two: too few for a quadratic fit
    e = LinkEstimator(link, selfweight="none", axial_force_prior=None).estimate(eps)
    np.testing.assert_array_equal(e.valid, [True, False, True])
    for value in (e.p_C0Cno, e.R_C0Cn, e.F_Cno_Cn, e.F_Cno_C0):
        assert np.all(np.isnan(value[1])) and np.all(np.isfinite(value[[0, 2]]))
    # The neighbours are untouched: each equals the estimate of its sample alone, to round-off (identical rows at
    # other positions of a batch go through BLAS kernels with other vector tails, numpy >= 2.4: last bits differ;
    # F_x, the poorly observed axis, carries ~1e-11 N of it).
    alone = LinkEstimator(link, selfweight="none", axial_force_prior=None).estimate(eps[:1])
    np.testing.assert_allclose(e.F_Cno_C0[[0, 2]], alone.F_Cno_C0[[0, 0]], rtol=1e-12, atol=1e-10)
    np.testing.assert_allclose(e.p_C0Cno[[0, 2]], alone.p_C0Cno[[0, 0]], rtol=0, atol=1e-15)


def test_batch_equals_single_and_chunks(link, rng):
    est = LinkEstimator(
        link, order="second", shape_arc_lengths=np.linspace(0, 1.4, 5), selfweight="none", axial_force_prior=None
    )
    eps = 3e-4 * rng.standard_normal((5000, 4, 3))  # > one internal chunk of 2048
    eps[17, 3] = np.nan
    batch = est.estimate(eps)
    for i in (0, 17, 2047, 2048, 4999):
        single = est.estimate(eps[i])
        # Identical arithmetic but for BLAS blocking, which differs with the batch size: ~100 ulp.
        np.testing.assert_allclose(single.F_Cno_C0[0], batch.F_Cno_C0[i], rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(single.shape_p[0], batch.shape_p[i], rtol=1e-12, atol=1e-15)
    assert batch.shape_R.shape == (5000, 5, 3, 3)


def _packed(est):
    """`estimate`'s single sample in `estimate_packed`'s layout, or None if invalid."""
    if not est.valid[0]:
        return None
    return np.concatenate([est.p_C0Cno[0], est.R_C0Cn[0].ravel(), est.F_Cno_Cn[0], est.F_Cno_C0[0]])


@pytest.mark.parametrize(
    ("kwargs", "call"),
    [
        ({"order": "second"}, {}),
        ({"order": "second", "axial_force_prior": 5.0}, {}),
        ({"order": "first"}, {}),
        ({"order": "exact"}, {}),  # always through `estimate`
        ({"selfweight": "model"}, {"gravity_C0": np.array([0.3, -9.7, 1.0])}),
        ({"selfweight": "tare", "tare_strains": np.full((4, 3), 2e-5)}, {}),
        ({"selfweight": "tare"}, {"tare_strains": np.full((4, 3), -1e-5)}),
    ],
)
def test_packed_single_sample_equals_estimate(link, paper_solutions, kwargs, call):
    est = LinkEstimator(link, **{"selfweight": "none", "axial_force_prior": None, **kwargs})
    eps = paper_solutions[2.273].strains()
    dead = eps.copy()
    dead[1, 0] = np.nan  # a dead station: the re-fit of the general path
    too_few = dead.copy()
    too_few[2, 1] = np.nan  # two left: invalid
    for strains in (eps, dead, too_few, np.zeros_like(eps)):
        full = est.estimate(strains, **call)
        expect = _packed(full)
        got, ratio = est.estimate_packed(strains.ravel(), **call)
        assert ratio == pytest.approx(full.residual_ratio[0], rel=1e-6, abs=1e-12)
        if expect is None:
            assert got is None
        else:
            # The compiled kernel against the numpy reference: the same equations summed in another order, equal
            # to round-off (1e-10 of each output's scale: the bound for the lean systems).
            scale = np.maximum(np.abs(expect), 1.0)
            np.testing.assert_array_less(np.abs(got - expect), 1e-10 * scale)


def test_packed_single_sample_faulty_inputs(link, paper_solutions):
    eps = paper_solutions[1.357].strains()
    model = LinkEstimator(link, selfweight="model", axial_force_prior=None)
    assert model.estimate_packed(eps, gravity_C0=np.array([0.0, np.nan, 0.0]))[0] is None  # as `estimate`: invalid
    tare = LinkEstimator(link, selfweight="tare", axial_force_prior=None)
    bad_tare = np.zeros((4, 3))
    bad_tare[3, 2] = np.nan  # a non-finite tare reading drops that station, as in `estimate`
    expect = _packed(tare.estimate(eps, tare_strains=bad_tare))
    np.testing.assert_array_equal(tare.estimate_packed(eps, tare_strains=bad_tare)[0], expect)
    with pytest.raises(ValueError, match="strains have 11 entries; expected 3·N_e = 12"):
        model.estimate_packed(np.zeros(11), gravity_C0=np.zeros(3))


def test_bad_strain_shape_is_named(link):
    with pytest.raises(ValueError, match=r"strains have shape \(2, 3, 3\)"):
        LinkEstimator(link, selfweight="none", axial_force_prior=None).estimate(np.zeros((2, 3, 3)))


# ---------------------------------------------------------------- shape and the paper's matrices
def test_shape_follows_the_rod(link, paper_solutions):
    sol = paper_solutions[2.273]
    s = np.linspace(0, link.length, 15)
    e = LinkEstimator(link, order="exact", selfweight="none", axial_force_prior=None).shape(sol.strains(), s)
    # Shape error at interior points is the curvature fit's only: ~1e-7 m for this load.
    np.testing.assert_allclose(e.p_C0C[0], sol.positions(s), atol=1e-6)
    np.testing.assert_allclose(e.R_C0C[0], sol.rotations(s), atol=1e-6)


def test_paper_rotation_is_orthonormal_to_second_order(link, paper_solutions):
    from flexdrake.core.curvature_fit import CurvatureFit
    from flexdrake.core.pose_series import SeriesPose
    from tests.core.paper_rotation import paper_rotation

    fit = CurvatureFit(link)
    pose = SeriesPose(fit, np.array([link.length]))
    deviations = []
    for scale in (1.0, 0.5):
        a, _ = fit.fit(scale * paper_solutions[1.357].strains()[None], None)
        R12 = paper_rotation(fit, link.length, a)[0]
        R = pose.poses(a)[1][0, 0]
        deviations.append([np.linalg.norm(R12.T @ R12 - np.eye(3)), np.linalg.norm(R12 - R)])
    deviations = np.asarray(deviations)
    # R1 + R2 is orthonormal, and equal to exp(φ), only to O(κ³): small (< 1e-4 at the paper load) and shrinking
    # 8-fold when the load halves (±15 %: the O(κ⁴) terms are ~ 2 % of the O(κ³) ones here).
    assert np.all(deviations[0] < 1e-4)
    np.testing.assert_allclose(deviations[0] / deviations[1], 8.0, rtol=0.15)


# ---------------------------------------------------------------- properties
@st.composite
def link_params(draw) -> FlexibleLinkParams:
    length = draw(st.floats(0.3, 3.0))
    fractions = draw(st.lists(st.floats(0.0, 1.0), min_size=3, max_size=6, unique=True))
    if min(np.diff(sorted(fractions)), default=1.0) < 0.05:
        fractions = [0.1, 0.4, 0.7, 0.95]
    return FlexibleLinkParams(
        length=length,
        outer_diameter=draw(st.floats(0.01, 0.05)),
        inner_diameter=0.0,
        youngs_modulus=draw(st.floats(1e9, 3e11)),
        shear_modulus=draw(st.floats(1e9, 1e11)),
        density=2700.0,
        gauge_positions=[f * length for f in fractions],
    )


@settings(max_examples=30, deadline=None)
@given(p=link_params(), order=st.sampled_from(["first", "second", "exact"]))
def test_zero_strain_gives_straight_link_and_zero_wrench(p, order):
    s = np.linspace(0, p.length, 4)
    e = LinkEstimator(p, order=order, shape_arc_lengths=s, selfweight="none", axial_force_prior=None).estimate(
        np.zeros((p.num_stations, 3))
    )
    assert e.valid[0]
    np.testing.assert_allclose(e.shape_p[0], np.outer(s, [1, 0, 0]), atol=1e-15)
    np.testing.assert_allclose(e.R_C0Cn[0], np.eye(3), atol=1e-15)
    np.testing.assert_allclose(e.F_Cno_C0[0], 0.0, atol=1e-15)


@settings(max_examples=30, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    alpha=st.floats(-3, 3).filter(lambda x: x == 0 or abs(x) > 1e-6),
    beta=st.floats(-3, 3).filter(lambda x: x == 0 or abs(x) > 1e-6),
)
def test_wrench_is_linear_in_the_strains_for_a_fixed_pose(seed, alpha, beta):
    link = FlexibleLinkParams.paper_link()
    n = link.num_stations
    est = LinkEstimator(
        link, shape_arc_lengths=[*link.gauge_positions, link.length], selfweight="none", axial_force_prior=None
    )
    rng = np.random.default_rng(seed)
    e = est.estimate(5e-4 * rng.standard_normal((1, n, 3)))  # fixes the shape: station and endpoint poses
    p, R = e.shape_p, e.shape_R
    solver = est.wrench_solver
    C = solver.strain_matrix(p[:, :n], R[:, :n], p[:, n])
    d1, d2 = 1e-4 * rng.standard_normal((2, 1, n, 3))
    F1, F2 = solver.solve(C, d1), solver.solve(C, d2)
    F = solver.solve(C, alpha * d1 + beta * d2)
    # Rounding of a 6 × 6 solve with condition ~1e8 (the weak axial direction): 1e-7 of the inputs' scale.
    scale = abs(alpha) * np.abs(F1).max() + abs(beta) * np.abs(F2).max()
    np.testing.assert_allclose(F, alpha * F1 + beta * F2, rtol=0, atol=1e-7 * scale + 1e-300)


@settings(max_examples=10, deadline=None)
@given(direction=st.tuples(st.floats(-1, 1), st.floats(-1, 1), st.floats(-1, 1), st.floats(-1, 1)))
@example(direction=(0.0, 0.0, 1.0, 0.0))  # pure torsion: no truncation of its own
@example(direction=(0.0, 0.0, 0.0, -1.0))  # pure M_z bending
def test_second_order_converges_to_exact_as_cube_of_load(direction):
    link = FlexibleLinkParams.paper_link()
    d = np.asarray(direction)
    # The truncation is a bending effect (pure torsion has none: 0/0 below); keep a bending part (F_y, F_z, M_z).
    if np.linalg.norm(d[[0, 1, 3]]) < 0.1:
        d = d + np.array([0.3, 1.0, 0.0, 0.2])
    d = d / np.linalg.norm(d)
    second, exact = (
        LinkEstimator(link, order="second", selfweight="none", axial_force_prior=None),
        LinkEstimator(link, order="exact", selfweight="none", axial_force_prior=None),
    )
    errors = []
    for scale in (2.0, 4.0):  # N and N·m: tip deflections of a few mm
        load = RodLoad(force=scale * np.array([0.0, d[0], d[1]]), moment=scale * np.array([d[2], 0.0, d[3]]))
        eps = solve_rod(link, load).strains()
        errors.append(np.linalg.norm(second.estimate(eps).p_C0Cno - exact.estimate(eps).p_C0Cno))
    # Doubling the load multiplies the truncation by 8 (next-order terms are 1/8 smaller: ±15 % allowed).
    assert errors[1] / errors[0] == pytest.approx(8.0, rel=0.15)


def test_so3_exp_against_series():
    rng = np.random.default_rng(3)
    for phi in [np.zeros(3), 1e-9 * rng.standard_normal(3), 0.3 * rng.standard_normal(3), np.array([3.0, 0, 0])]:
        W = np.array([[0, -phi[2], phi[1]], [phi[2], 0, -phi[0]], [-phi[1], phi[0], 0]])
        expect, term = np.eye(3), np.eye(3)
        for k in range(1, 40):
            term = term @ W / k
            expect = expect + term
        np.testing.assert_allclose(so3_exp(phi), expect, atol=1e-14)


def test_quaternions_round_trip_every_rotation():
    """Shepperd's method against scipy's independent conversion, including the near-π rotations where a naive
    trace formula fails (each of its four cases is hit)."""
    from scipy.spatial.transform import Rotation

    rng = np.random.default_rng(11)
    rotations = Rotation.random(2000, random_state=rng)
    near_pi = Rotation.from_rotvec((np.pi - 1e-9) * np.eye(3))  # 180° about x, y, z: the w ≈ 0 cases
    R = np.concatenate([rotations.as_matrix(), near_pi.as_matrix(), np.eye(3)[None]])
    q = quaternion_from_rotation(R)
    scipy_q = Rotation.from_matrix(R).as_quat(scalar_first=True)
    scipy_q *= np.where(scipy_q[:, :1] < 0, -1.0, 1.0)  # the same hemisphere (w ≥ 0)
    # ~1e-15 except where w ≈ 0, where q and −q are both valid: compare the rotations there.
    ok = scipy_q[:, 0] > 1e-6
    np.testing.assert_allclose(q[ok], scipy_q[ok], atol=1e-13)
    np.testing.assert_allclose(Rotation.from_quat(q, scalar_first=True).as_matrix(), R, atol=1e-13)
    assert np.all(q[:, 0] >= 0) and np.allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-14)


def test_mixed_curvature_orders_against_the_rod(link):
    """Orders [n_x, n_y, n_z] = [1, 2, 3] (distinct block sizes in the coefficient vector, where an offset slip would
    show) on a 3-D tip load, against the exact rod: six stations to fit the cubic."""
    mixed = dc.replace(
        FlexibleLinkParams.paper_link(), gauge_positions=[0.1, 0.3, 0.5, 0.75, 1.0, 1.25], curvature_order=[1, 2, 3]
    )
    sol = solve_rod(mixed, RodLoad(force=np.array([0.0, 6.0, -4.0]), moment=np.array([0.8, 0.0, 1.5])))
    exact = LinkEstimator(mixed, order="exact", selfweight="none", axial_force_prior=None).estimate(sol.strains())
    # A tip load makes the bending curvature linear and the twist constant, which orders 1-3 fit exactly (the
    # rod's own small geometric nonlinearity aside): position to 1e-6 m, wrench to 1e-5 relative.
    assert exact.valid[0]
    np.testing.assert_allclose(exact.p_C0Cno[0], sol.p_C0Cno, atol=1e-6)
    np.testing.assert_allclose(exact.F_Cno_C0[0], sol.F_Cno_C0, rtol=1e-5, atol=1e-4)
    assert rotation_angle_deg(exact.R_C0Cn[0], sol.R_C0Cn) <= 1e-4


def test_over_range_readings_are_dropped_like_dead_ones(link, paper_solutions):
    eps = paper_solutions[1.357].strains()
    limit = 0.9 * np.abs(eps).max()  # below the largest reading only (the root ε_z, 40 % above the next)
    clipped = np.clip(eps, -limit, limit)  # what a saturating acquisition delivers
    assert np.sum(np.abs(clipped) >= limit) == 1
    dead = clipped.copy()
    dead[np.abs(clipped) >= limit] = np.nan
    with_limit = LinkEstimator(link, saturation_limit=limit, selfweight="none", axial_force_prior=None)
    expect = LinkEstimator(link, selfweight="none", axial_force_prior=None).estimate(dead)
    got = with_limit.estimate(clipped)
    assert got.valid[0] and not got.stations_used[0].all()
    np.testing.assert_array_equal(got.F_Cno_C0, expect.F_Cno_C0)
    np.testing.assert_array_equal(with_limit.estimate_packed(clipped)[0], _packed(expect))
    # Without the limit the clipped reading disagrees with the others: the consistency test flags it (four
    # stations cannot say which one is wrong, so the sample is invalid) ...
    flagged = LinkEstimator(link, selfweight="none", axial_force_prior=None).estimate(clipped)
    assert flagged.residual_ratio[0] > 1.0 and not flagged.valid[0]
    # ... and without the test it is believed: F_y off by more than its noise floor, with valid = 1.
    believed = LinkEstimator(link, false_alarm_rate=None, selfweight="none", axial_force_prior=None).estimate(clipped)
    assert believed.valid[0] and np.abs(believed.F_Cno_C0[0, FY] - expect.F_Cno_C0[0, FY]) > 0.3  # N, 1 µε floor
    with pytest.raises(ValueError, match=r"saturation_limit=-1\.0; expected None or > 0"):
        LinkEstimator(link, saturation_limit=-1.0, selfweight="none", axial_force_prior=None)


@pytest.mark.parametrize("order", ["first", "second", "exact"])
def test_shape_and_covariance_are_those_of_estimate(link, paper_solutions, order):
    """`shape` and `wrench_covariance` give what `estimate` gives with shape points and with_covariance, whatever
    the self-weight handling (the covariance depends on the pose and the stations only), with a dead station too."""
    strains = np.stack([paper_solutions[m].strains() for m in (1.357, 2.273)])
    strains[1, 2, 1] = np.nan  # one dead channel drops station 3 in the second sample
    s = np.linspace(0.0, link.length, 9)
    g = paper.gravity_C0()
    # The default series error limit sends first order to exact integration at these loads (0.3-0.6 mm errors):
    # both sides follow the same rule.
    reference = LinkEstimator(
        link, order=order, selfweight="none", shape_arc_lengths=s, axial_force_prior=5.0
    ).estimate(strains, with_covariance=True)
    for selfweight in ("none", "model"):
        estimator = LinkEstimator(link, order=order, selfweight=selfweight, axial_force_prior=5.0)
        shape = estimator.shape(strains, s)
        # Series orders: the same forms on the same coefficients, equal to round-off. Exact order: the integration
        # grid contains every evaluation point, so it differs between the two evaluators by the integrator's own
        # error (< 1e-8 m on this link, pose_exact's docstring; measured 3e-11 m here).
        integrated = bool(reference.exact_pose.any())
        tol = 1e-9 if integrated else 1e-15
        np.testing.assert_allclose(shape.p_C0C, reference.shape_p, rtol=0, atol=tol)
        np.testing.assert_allclose(shape.R_C0C, reference.shape_R, rtol=0, atol=tol)
        covariance = estimator.wrench_covariance(strains)
        # The covariance follows the pose: exact order's 3e-11 m shows as ~3e-9 relative (F_x's variance goes as
        # 1/deflection²), the series' round-off as ~1e-15.
        np.testing.assert_allclose(covariance, reference.F_Cno_C0_cov, rtol=1e-7 if integrated else 1e-12)
        if selfweight == "model":  # and estimate itself agrees with its own covariance output
            full = estimator.estimate(strains, gravity_C0=g, with_covariance=True)
            np.testing.assert_allclose(full.F_Cno_C0_cov, covariance, rtol=1e-12, atol=0)
    assert reference.valid.all() and shape.valid.all()


@pytest.mark.parametrize("tip_angle_deg", [45.0, 90.0])
@pytest.mark.parametrize("order", ["first", "second"])
def test_large_bends_switch_to_exact_integration(link, order, tip_angle_deg):
    """A tip moment bends the rod into an arc of the given tip angle. The series orders would be off by tens of
    mm (second order: 28 mm at 45°, 0.22 m at 90°, the tip farther out than the link is long); the estimator
    sees its own truncation error and integrates those samples exactly, in `estimate` and `estimate_packed`."""
    kappa = math.radians(tip_angle_deg) / link.length
    rod = solve_rod(link, RodLoad(moment=np.array([0.0, 0.0, link.bending_stiffness * kappa])))
    strains = rod.strains()
    series = LinkEstimator(
        link, order=order, selfweight="none", series_error_limit=None, axial_force_prior=None
    ).estimate(strains)
    guarded = LinkEstimator(link, order=order, selfweight="none", axial_force_prior=None).estimate(strains)
    exact = LinkEstimator(link, order="exact", selfweight="none", axial_force_prior=None).estimate(strains)
    # The series of a uniform arc in closed form: p = (L − [θ²L/6 at second order], θL/2), against the arc
    # (L sin θ/θ, L (1 − cos θ)/θ); the estimate of the truncation error is that arc's next series term.
    L, theta = link.length, kappa * link.length
    p_series = np.array([L - (theta**2 * L / 6.0 if order == "second" else 0.0), theta * L / 2.0])
    actual = np.linalg.norm(p_series - np.array([L * math.sin(theta) / theta, L * (1.0 - math.cos(theta)) / theta]))
    assert guarded.series_error[0] == pytest.approx(actual, rel=0.1)
    assert actual > 0.02 and guarded.exact_pose[0] and not series.exact_pose[0]
    # The guarded estimate is the exact one (fit error only: < 1 µm for a constant curvature).
    np.testing.assert_allclose(guarded.p_C0Cno, exact.p_C0Cno, rtol=0, atol=1e-15)
    np.testing.assert_allclose(guarded.F_Cno_C0, exact.F_Cno_C0, rtol=0, atol=1e-9)
    # Against the rod: the exact integrator's own error at this curvature (default step L/24, fourth order):
    # 1e-6 m at 45°, 8e-6 m at 90°, below the 1 µε noise floor of ~4e-5 m.
    assert np.linalg.norm(guarded.p_C0Cno[0] - rod.p_C0Cno) < 2e-5 and guarded.valid[0]
    packed, _ = LinkEstimator(link, order=order, selfweight="none", axial_force_prior=None).estimate_packed(strains)
    np.testing.assert_allclose(packed[:3], exact.p_C0Cno[0], rtol=0, atol=1e-15)
    # Without the switch, a second-order tip beyond the link's length is impossible and never valid (90°: the
    # tip 1.45 m out on a 1.4 m link); first order never foreshortens, its error is what the switch is for.
    if order == "second":
        reach = np.linalg.norm(series.p_C0Cno[0]) if series.valid[0] else np.inf
        assert series.valid[0] == (reach <= link.length)


@pytest.mark.parametrize("mass", [1.357, 2.273])
def test_small_bends_stay_on_the_series(link, paper_solutions, mass):
    # The paper's loads: second-order errors of 3 µm and 15 µm, estimated within 20 % (bending and twist), below
    # the default 50 µm limit, so the series serves them.
    strains = paper_solutions[mass].strains()
    estimate = LinkEstimator(link, selfweight="none", axial_force_prior=None).estimate(strains)
    exact = LinkEstimator(link, order="exact", selfweight="none", axial_force_prior=None).estimate(strains)
    actual = np.linalg.norm(estimate.p_C0Cno[0] - exact.p_C0Cno[0])
    assert not estimate.exact_pose[0] and estimate.series_error[0] == pytest.approx(actual, rel=0.2)
    assert estimate.series_error[0] < 5e-5


def test_dead_stations_leaving_an_ill_conditioned_fit_invalidate(link):
    """Five stations, three bunched within 4 cm: all five fit well, but with both outer ones dead the bunch alone
    would amplify the noise ~2400-fold (extrapolating 0.8 m to the tip), so those samples are invalid instead."""
    bunched = dc.replace(link, gauge_positions=[0.1, 0.5, 0.52, 0.54, 1.3])
    strains = solve_rod(bunched, RodLoad(force=np.array([0.0, -10.0, 0.0]))).strains()
    samples = np.stack([strains] * 3)
    samples[1, 0, :] = np.nan  # one outer station dead: the other four still span the link
    samples[2, [0, 4], :] = np.nan  # both outer stations dead
    estimate = LinkEstimator(bunched, selfweight="none", axial_force_prior=None).estimate(samples)
    assert estimate.valid.tolist() == [True, True, False]
    assert np.isnan(estimate.p_C0Cno[2]).all()


def test_consistency_test_false_alarms_at_the_stated_rate(link, paper_solutions):
    """Clean 1 µε readings at the paper's load: the fraction flagged is the false-alarm rate asked for (the test
    is the union of three χ² tests at α/3, so at most α). 200 000 samples count a rate of 1e-3 to ±7 %."""
    rng = np.random.default_rng(11)
    eps = paper_solutions[1.357].strains()[None] + 1e-6 * rng.standard_normal((200_000, 4, 3))
    for alpha in (1e-3, 1e-4):
        estimate = LinkEstimator(link, selfweight="none", false_alarm_rate=alpha).estimate(eps)
        flagged = np.mean(estimate.residual_ratio > 1.0)
        assert flagged <= 1.25 * alpha  # 1.25: above 3σ of the count at 1e-3, 1.8σ at 1e-4 (20 expected)
        assert flagged >= 0.5 * alpha  # and the test is not blind (the χ² quantiles are the right ones)
        assert np.array_equal(estimate.valid, estimate.residual_ratio <= 1.0)  # four stations: flagged = invalid


@pytest.mark.parametrize("fault", ["stuck", "gain_2_percent", "bias_20_microstrain"])
def test_faulty_channels_are_caught_not_believed(link, paper_solutions, fault):
    """A channel stuck at its unloaded value while the 2.273 kg weight hangs, read 2 % high, or 20 µε off: without
    the test the estimate is biased (by 0.27 N to newtons in F_y, against 0.02 N of noise left in a 200-sample
    mean) with valid = 1; with it the samples are flagged invalid (four stations), and six stations isolate the
    channel's station and re-fit without it."""
    unloaded = solve_rod(link, RodLoad()).strains()
    for stations in ([0.15, 0.5, 0.85, 1.2], [0.1, 0.35, 0.6, 0.85, 1.1, 1.35]):
        layout = dc.replace(link, gauge_positions=stations)
        rod = paper_load_solution(layout, 2.273)
        eps = rod.strains()
        channel = (1, 2)  # station 2, ε_z: the bending channel of the load
        if fault == "stuck":
            eps[channel] = solve_rod(layout, RodLoad()).strains()[channel] if len(stations) == 6 else unloaded[channel]
        elif fault == "gain_2_percent":
            eps[channel] *= 1.02
        else:
            eps[channel] += 20e-6
        rng = np.random.default_rng(5)
        samples = eps[None] + 1e-6 * rng.standard_normal((200, len(stations), 3))
        plain = LinkEstimator(layout, selfweight="none", false_alarm_rate=None).estimate(samples)
        tested = LinkEstimator(layout, selfweight="none").estimate(samples)
        error_plain = np.abs(plain.F_Cno_C0[:, 4] - rod.F_Cno_C0[4]).mean()  # F_y, N
        assert np.mean(tested.residual_ratio > 1.0) > 0.95
        if len(stations) == 4:
            assert error_plain > 0.2 and plain.valid.all()  # a bias 10× the mean's noise, believed
            assert np.mean(tested.valid) < 0.05
        else:
            # Never believed: every valid sample was re-fitted without the faulty station. The large faults are
            # isolated nearly always; the marginal 2 % gain error (~6 µε here) often leaves two candidate stations
            # that explain it, and those samples are invalid instead.
            assert not tested.stations_used[tested.valid][:, 1].any()
            assert np.mean(tested.valid) > (0.25 if fault == "gain_2_percent" else 0.95)
            # Re-fitted on the five good stations: F_y to its 1 µε noise floor (~0.3 N; 5 stations ~0.35 N).
            assert np.abs(tested.F_Cno_C0[tested.valid, 4] - rod.F_Cno_C0[4]).mean() < 0.3
