"""Body forces on a moving arm (docs/math.md section 3.8): the estimator's clamp_motion against the exact rod."""

import numpy as np
import pytest

from flexdrake.core import paper
from flexdrake.core.estimator import LinkEstimator
from flexdrake.core.rod import RodLoad, solve_rod

TRANSVERSE = [0, 1, 2, 4, 5]  # M_x, M_y, M_z, F_y, F_z of [torque; force]: all but the poorly observed F_x
TIP = RodLoad(force=np.array([0.0, -8.0, 3.0]), moment=np.array([0.5, 0.0, -1.0]))


def _motion(rng, a=12.0, w=2.0, alpha=20.0):
    """A seeded clamp motion [a_C0, ω, α] with the given magnitudes (m/s², rad/s, rad/s²)."""
    parts = [rng.normal(size=3) for _ in range(3)]
    return np.concatenate([size * v / np.linalg.norm(v) for size, v in zip((a, w, alpha), parts, strict=True)])


def test_rod_angular_acceleration_matches_the_straight_rod_formula(link):
    # A small α about z on the straight rod: load −q α × p = −q α s e_y per length, clamp moment
    # ∫ s e_x × (−q α s e_y) ds = −q α L³/3 e_z. α = 1e-3 rad/s² keeps the deflection ~1e-8 m (linear to ~1e-8).
    q, L, alpha = link.mass_per_length, link.length, 1e-3
    sol = solve_rod(
        link, RodLoad(), gravity_C0=np.zeros(3), self_weight=True, clamp_motion=np.r_[0, 0, 0, 0, 0, 0, 0, 0, alpha]
    )
    np.testing.assert_allclose(sol.internal_moments(np.array([0.0]))[0], [0, 0, -q * alpha * L**3 / 3], atol=1e-12)


def test_rod_linear_acceleration_is_gravity_minus_it(link):
    g, a0 = paper.gravity_C0(), np.array([3.0, 5.0, -4.0])
    moving = solve_rod(link, TIP, gravity_C0=g, self_weight=True, clamp_motion=np.r_[a0, np.zeros(6)])
    still = solve_rod(link, TIP, gravity_C0=g - a0, self_weight=True)
    np.testing.assert_allclose(moving.strains(), still.strains(), rtol=1e-8, atol=1e-13)


@pytest.mark.parametrize("order", ["first", "second", "exact"])
def test_pure_linear_acceleration_is_selfweight_with_g_minus_a(link, order, rng):
    g, a0 = paper.gravity_C0(), np.array([3.0, 5.0, -4.0])
    strains = solve_rod(link, TIP, gravity_C0=g, self_weight=True, clamp_motion=np.r_[a0, np.zeros(6)]).strains()
    e = LinkEstimator(link, order=order, selfweight="model", axial_force_prior=None)
    moving = e.estimate(strains, gravity_C0=g, clamp_motion=np.r_[a0, np.zeros(6)])
    still = e.estimate(strains, gravity_C0=g - a0)
    # The same arithmetic (the rotational term adds exact zeros): equal to round-off.
    np.testing.assert_allclose(moving.F_Cno_C0, still.F_Cno_C0, rtol=1e-12, atol=1e-12)
    np.testing.assert_array_equal(moving.p_C0Cno, still.p_C0Cno)


@pytest.mark.parametrize("order", ["second", "exact"])
@pytest.mark.parametrize("seed", [1, 2, 3])
def test_combined_motion_against_the_rod(link, order, seed):
    rng = np.random.default_rng(seed)
    g, motion = paper.gravity_C0(), _motion(rng)
    sol = solve_rod(link, TIP, gravity_C0=g, self_weight=True, clamp_motion=motion)
    truth = sol.F_Cno_C0
    e = LinkEstimator(link, order=order, selfweight="model", axial_force_prior=None)
    est = e.estimate(sol.strains(), gravity_C0=g, clamp_motion=motion)
    assert est.valid[0]
    # Tolerance: 1e-3 of the wrench's size (|f| for forces, |m| for moments). Measured ≤ 1e-5 of it: what is left
    # is the order-2 curvature fit of the rod's true, higher-order curvature (the same error as at rest, docs/math.md
    # section 2.6); the quadrature itself is exact for the series' polynomial positions.
    err = np.abs(est.F_Cno_C0[0] - truth)
    assert np.all(err[[4, 5]] <= 1e-3 * np.linalg.norm(truth[3:]))
    assert np.all(err[[0, 1, 2]] <= 1e-3 * np.linalg.norm(truth[:3]))
    # The rotational part matters: the uniform part alone (a_C0 only) is wrong by far more.
    uniform = e.estimate(sol.strains(), gravity_C0=g, clamp_motion=np.r_[motion[:3], np.zeros(6)])
    assert np.abs(uniform.F_Cno_C0[0] - truth)[TRANSVERSE].max() > 100 * err[TRANSVERSE].max()


def test_phantom_force_of_an_accelerating_clamp_is_removed(link):
    # 10 m/s² sideways (+z) on the 0.398 kg link: without the motion term the estimate reads part of its
    # d'Alembert load, q L |a| = 3.98 N, as an endpoint wrench (measured F_z 2.12 N, M_y 0.52 N·m off: the least-
    # squares fit of a tip wrench to the load's quadratic moment along the span); with it, only the curvature fit's
    # error is left (measured 6e-9 N), so ≤ 0.01 N holds with a wide margin.
    g, motion = paper.gravity_C0(), np.r_[0.0, 0.0, 10.0, np.zeros(6)]
    sol = solve_rod(link, TIP, gravity_C0=g, self_weight=True, clamp_motion=motion)
    e = LinkEstimator(link, selfweight="model", axial_force_prior=None)
    before = np.abs(e.estimate(sol.strains(), gravity_C0=g).F_Cno_C0[0] - sol.F_Cno_C0)
    after = np.abs(e.estimate(sol.strains(), gravity_C0=g, clamp_motion=motion).F_Cno_C0[0] - sol.F_Cno_C0)
    qLa = link.mass_per_length * link.length * 10.0
    assert 0.4 * qLa < before[5] < qLa
    assert after[[4, 5]].max() <= 0.01 and after[:3].max() <= 0.01
    # Spinning about z (ω = 2 rad/s, α = 20 rad/s²): the tangential load q α s reads as 7.5 N of F_y, 2e-5 N after.
    motion = np.r_[0.0, 0.0, 0.0, 0.0, 0.0, 2.0, 0.0, 0.0, 20.0]
    sol = solve_rod(link, TIP, gravity_C0=g, self_weight=True, clamp_motion=motion)
    before = np.abs(e.estimate(sol.strains(), gravity_C0=g).F_Cno_C0[0] - sol.F_Cno_C0)
    after = np.abs(e.estimate(sol.strains(), gravity_C0=g, clamp_motion=motion).F_Cno_C0[0] - sol.F_Cno_C0)
    assert before[4] > 5.0 and after[TRANSVERSE].max() <= 0.01


def test_packed_series_fallback_and_batch_agree(link, rng):
    g = paper.gravity_C0()
    motions = np.stack([_motion(rng) for _ in range(3)])
    strains = np.stack(
        [solve_rod(link, TIP, gravity_C0=g, self_weight=True, clamp_motion=m).strains() for m in motions]
    )
    e = LinkEstimator(link, selfweight="model", axial_force_prior=None)
    batch = e.estimate(strains, gravity_C0=g, clamp_motion=motions)
    for t in range(3):
        packed, _ = e.estimate_packed(strains[t], gravity_C0=g, clamp_motion=motions[t])
        # batched vs single LU solves: round-off, amplified in the poorly conditioned F_x (~1e-11 N)
        np.testing.assert_allclose(packed[18:], batch.F_Cno_C0[t], rtol=1e-10, atol=1e-9)
    # Samples past the series limit go to exact integration, with their motion.
    forced = LinkEstimator(link, selfweight="model", axial_force_prior=None, series_error_limit=1e-15)
    exact = LinkEstimator(link, order="exact", selfweight="model", axial_force_prior=None)
    a = forced.estimate(strains, gravity_C0=g, clamp_motion=motions)
    b = exact.estimate(strains, gravity_C0=g, clamp_motion=motions)
    assert a.exact_pose.all()
    np.testing.assert_allclose(a.F_Cno_C0, b.F_Cno_C0, rtol=1e-12, atol=1e-12)


def test_bad_motion_is_refused(link):
    g = paper.gravity_C0()
    strains = solve_rod(link, TIP, gravity_C0=g, self_weight=True).strains()
    e = LinkEstimator(link, selfweight="model")
    with pytest.raises(ValueError, match="clamp_motion"):
        e.estimate(strains, gravity_C0=g, clamp_motion=np.zeros(6))
    with pytest.raises(ValueError, match="clamp_motion"):
        e.estimate(np.stack([strains] * 2), gravity_C0=g, clamp_motion=np.zeros((3, 9)))
    with pytest.raises(ValueError, match="clamp_motion"):
        e.estimate_packed(strains, gravity_C0=g, clamp_motion=np.zeros(8))
    for mode, kwargs in (("none", {}), ("tare", {"tare_strains": strains})):
        other = LinkEstimator(link, selfweight=mode, **kwargs)
        with pytest.raises(ValueError, match="clamp_motion"):
            other.estimate(strains, clamp_motion=np.zeros(9))
        with pytest.raises(ValueError, match="clamp_motion"):
            other.estimate_packed(strains, clamp_motion=np.zeros(9))
    # A non-finite motion invalidates its sample only.
    motions = np.zeros((3, 9))
    motions[1, 4] = np.nan
    motions[2, 0] = np.inf
    est = e.estimate(np.stack([strains] * 3), gravity_C0=g, clamp_motion=motions)
    assert est.valid.tolist() == [True, False, False]
    assert np.all(np.isnan(est.F_Cno_C0[1:])) and np.all(np.isfinite(est.F_Cno_C0[0]))
    assert e.estimate_packed(strains, gravity_C0=g, clamp_motion=motions[1])[0] is None
    with pytest.raises(ValueError, match="clamp_motion"):
        solve_rod(link, TIP, gravity_C0=g, self_weight=True, clamp_motion=np.r_[np.nan, np.zeros(8)])
    with pytest.raises(ValueError, match="clamp_motion"):
        solve_rod(link, TIP, gravity_C0=g, clamp_motion=np.zeros(9))


def test_series_quadrature_is_exact(link):
    # 2 n + 2 Gauss points per interval integrate the series' polynomial integrand exactly (docs/math.md 3.8): a
    # 20-point rule changes nothing beyond round-off (measured 4e-12 N in the ill-conditioned F_x, < 3e-14 else).
    from flexdrake.core import estimator as est_mod
    from flexdrake.core.pose_series import SeriesPose

    g, motion = paper.gravity_C0(), np.r_[1.0, 2.0, 3.0, 1.0, -1.0, 1.5, 10.0, -12.0, 9.0]
    sol = solve_rod(
        link, RodLoad(force=np.array([0.0, -30.0, 20.0])), gravity_C0=g, self_weight=True, clamp_motion=motion
    )
    e = LinkEstimator(link, selfweight="model", axial_force_prior=None)
    default = e.estimate(sol.strains(), gravity_C0=g, clamp_motion=motion).F_Cno_C0[0]
    nodes, W = est_mod._interval_quadrature(link.station_arc_lengths, link.length, 20)
    e._motion_quad = (SeriesPose(e.fit, nodes, "second"), W)
    fine = e.estimate(sol.strains(), gravity_C0=g, clamp_motion=motion).F_Cno_C0[0]
    np.testing.assert_allclose(default[TRANSVERSE], fine[TRANSVERSE], rtol=0, atol=1e-12)
    assert abs(default[3] - fine[3]) <= 1e-10


def test_the_contact_gate_estimates_a_held_tip_without_the_clamp_motion(link):
    # A clamp decelerating at 30 m/s² (an impact): a free link moving with it under a 0.5 N tip load, and a tip held
    # by a 10 N contact (its strains those of the link at rest under that force: the held tip does not follow the
    # clamp). The gate (2 N) keeps the first compensated and estimates the second without the motion.
    g, motion = paper.gravity_C0(), np.r_[0.0, 0.0, -30.0, np.zeros(6)]
    free = solve_rod(link, RodLoad(force=np.array([0.0, 0.5, 0.0])), gravity_C0=g, self_weight=True,
                     clamp_motion=motion).strains()  # fmt: skip
    held = solve_rod(link, RodLoad(force=np.array([0.0, -10.0, 0.0])), gravity_C0=g, self_weight=True).strains()
    both = np.stack([free, held])
    gated = LinkEstimator(link, order="second", selfweight="model", axial_force_prior=None, inertia_contact_force=2.0)
    ungated = LinkEstimator(link, order="second", selfweight="model", axial_force_prior=None)
    est = gated.estimate(both, gravity_C0=g, clamp_motion=motion)
    compensated = ungated.estimate(both, gravity_C0=g, clamp_motion=motion)
    at_rest = ungated.estimate(held, gravity_C0=g)
    assert list(est.held_by_contact) == [False, True] and not compensated.held_by_contact.any()
    assert at_rest.held_by_contact is None  # no motion, no gate
    np.testing.assert_array_equal(est.F_Cno_C0[0], compensated.F_Cno_C0[0])
    np.testing.assert_allclose(est.F_Cno_C0[1], at_rest.F_Cno_C0[0], rtol=0, atol=1e-12)
    np.testing.assert_allclose(est.p_C0Cno[1], at_rest.p_C0Cno[0], rtol=0, atol=1e-15)
    # Tolerance 0.05 N: the order-2 fit against the rod, as at rest (measured ~1e-3 N). The compensated estimate
    # reads the clamp's deceleration on the 0.4 kg link as a load of several newtons.
    truth = np.array([-10.0, 0.0])  # (F_y, F_z) on the link at its tip
    assert np.linalg.norm(est.F_Cno_C0[1, 4:6] - truth) < 0.05
    assert np.linalg.norm(compensated.F_Cno_C0[1, 4:6] - truth) > 1.0
    for k in range(2):  # the single-sample path gates the same way
        packed, _ = gated.estimate_packed(both[k], gravity_C0=g, clamp_motion=motion)
        np.testing.assert_allclose(packed[18:], est.F_Cno_C0[k], rtol=0, atol=1e-10)


def test_a_bad_contact_gate_is_one_line_naming_it(link):
    from flexdrake.core.estimator_config import EstimatorConfig

    for bad in (0.0, -1.0, float("nan"), "2"):
        with pytest.raises(ValueError, match=r"inertia_contact_force=") as e:
            EstimatorConfig(inertia_contact_force=bad).validate("estimator")
        assert "\n" not in str(e.value)
        with pytest.raises(ValueError, match=r"inertia_contact_force="):
            LinkEstimator(link, inertia_contact_force=bad)
