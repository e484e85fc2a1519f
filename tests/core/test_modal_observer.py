"""The modal observer's model against independent truths: the Euler–Bernoulli modes' orthogonality (quadrature of
the closed-form shapes), the exact rod's strains under body forces (`core.rod`, which shares no code with the
estimator), and the filter at rest returning the exact rod's endpoint load; configuration errors in one line."""

import numpy as np
import pytest

from flexdrake.core.estimator import LinkEstimator
from flexdrake.core.estimator_config import EstimatorConfig
from flexdrake.core.modal_observer import (
    CLAMPED_FREE_BETA_L,
    ModalWrenchObserver,
    clamped_free_mode,
    motion_input,
)
from flexdrake.core.params import FlexibleLinkParams
from flexdrake.core.rod import RodLoad, solve_rod

LINK = FlexibleLinkParams.paper_link()
G = np.array([0.3, -0.4, -9.8])


def test_modes_are_mass_and_stiffness_orthonormal():
    L, q, EI = LINK.length, LINK.mass_per_length, LINK.bending_stiffness
    nodes, weights = np.polynomial.legendre.leggauss(200)  # independent of the model's 48-point rule
    s, w = 0.5 * L * (nodes + 1), 0.5 * L * weights
    shapes = [clamped_free_mode(b, L, q, s) for b in CLAMPED_FREE_BETA_L]
    mass = np.array([[w @ (q * a[0] * b[0]) for b in shapes] for a in shapes])
    stiffness = np.array([[w @ (EI * a[2] * b[2]) for b in shapes] for a in shapes])
    omega = np.array(CLAMPED_FREE_BETA_L) ** 2 * np.sqrt(EI / (q * L**4))
    # Quadrature of smooth closed forms: round-off level (the largest entries are ω₄² ≈ 7e6).
    np.testing.assert_allclose(mass, np.eye(4), atol=1e-9)
    np.testing.assert_allclose(stiffness, np.diag(omega**2), rtol=1e-9, atol=1e-6 * omega[-1] ** 2)
    # Free-end conditions φ''(L) = 0 (no moment) and φ(0) = φ'(0) = 0 (clamped).
    for b in CLAMPED_FREE_BETA_L:
        phi = clamped_free_mode(b, L, q, np.array([0.0, L]))
        assert abs(phi[0, 0]) < 1e-12 and abs(phi[1, 0]) < 1e-12
        assert abs(phi[2, 1]) < 1e-9 * np.abs(phi[2]).max()


@pytest.mark.parametrize("motion", [np.zeros(9), np.array([0.4, -0.6, 0.3, 0.2, -0.3, 0.25, 0.5, -0.8, 0.6])])
def test_body_force_strains_equal_the_exact_rods(motion):
    """E ν (the straight link's quasi-static body-force strains) against the exact rod under the same load (its own
    deflected centreline): small loads, so the rod is nearly straight and the two agree to the load's nonlinearity."""
    model = ModalWrenchObserver.from_config(LINK, EstimatorConfig(dynamics="modal")).model
    g = 0.05 * G  # a light load: 4 mm of sag would make the rod's nonlinearity 1e-3 relative
    rod = solve_rod(LINK, RodLoad(), gravity_C0=g, self_weight=True, clamp_motion=motion)
    got = model.body_strains @ motion_input(g, motion)[0]
    truth = rod.strains().ravel()
    # The linearisation's error is O(deflection / L) of the strains: 2e-4 at this load.
    np.testing.assert_allclose(got, truth, rtol=0, atol=2e-3 * np.abs(truth).max())


def test_the_filter_at_rest_returns_the_exact_rods_load():
    """A link at rest under gravity and a tip load: the filter starts at rest and stays on the static estimate,
    which is the exact rod's load (no phantom from the modal part)."""
    config = EstimatorConfig(dynamics="modal")
    observer = ModalWrenchObserver.from_config(LINK, config)
    load = RodLoad(force=np.array([0.0, 2.0, -3.0]), moment=np.array([0.1, 0.2, -0.3]))
    rod = solve_rod(LINK, load, gravity_C0=G, self_weight=True)
    strains = rod.strains()
    static = LinkEstimator.from_config(LINK, config).estimate(strains, gravity_C0=G).F_Cno_C0[0]
    T = 300
    F = observer.filter(np.tile(static, (T, 1)), np.tile(strains.ravel(), (T, 1)), G)
    # The static estimate's own error (second order, axial prior) is ~1e-3 N on this 25 mm-class load; the filter
    # adds < 1e-3 N: its quasi-static start and the rod's nonlinearity left in the residual.
    np.testing.assert_allclose(F[-1], static, atol=2e-3)
    np.testing.assert_allclose(F[:, [1, 2, 4, 5]], np.tile(rod.F_Cno_C0[[1, 2, 4, 5]], (T, 1)), atol=5e-3)


@pytest.mark.parametrize(
    ("force_random_walk", "half", "ninety", "peak", "peak_at"),
    [(30.0, 11, 16, 1.525, 29), (100.0, 7, 11, 1.505, 21)],
)
def test_step_response_of_the_filter(force_random_walk, half, ninety, peak, peak_at):
    """In its own model (noise-free, 1 ms samples) the filter (wrench_model "rate") reaches half a unit step at
    sample `half` and 90 % at `ninety`, overshoots to `peak` at `peak_at` (the price of following ramps without
    lag), and settles without a steady error: the latencies stated in docs/math.md 3.9 for the default (30) and
    the faster 100 N/s/√s, measured here."""
    config = EstimatorConfig(dynamics="modal", force_random_walk=force_random_walk)
    observer = ModalWrenchObserver.from_config(LINK, config)
    response = observer.step_response(150)
    assert np.argmax(response >= 0.5) == half and np.argmax(response >= 0.9) == ninety
    assert peak - 0.005 < response.max() < peak + 0.005 and np.argmax(response) == peak_at
    np.testing.assert_allclose(response[-20:], 1.0, atol=0.01)
    assert np.all(np.isfinite(observer.gain)) and np.all(observer.transverse_std > 0)


def _rod_sample(force_z: float):
    """A link at rest under gravity and a tip force F_z (the exact rod): its strains and the static estimate."""
    config = EstimatorConfig(dynamics="modal")
    rod = solve_rod(LINK, RodLoad(force=np.array([0.0, 0.0, force_z])), gravity_C0=G, self_weight=True)
    static = LinkEstimator.from_config(LINK, config).estimate(rod.strains(), gravity_C0=G).F_Cno_C0[0]
    return rod.strains().ravel(), static


def test_contact_gate_hands_over_to_the_static_estimate_and_back():
    """The contact gate (docs/math.md 3.9): above modal_contact_force (3 N) of static transverse force, after
    modal_contact_delay (6 ms = 6 samples at 1 ms), the output is the static estimate itself; it stays so down to
    half the threshold; below it the filter restarts at rest on the last held (static) estimate and settles on the
    new load as its step response does. The samples are the exact rod's at rest (free: 1 N; pressed: 5 N, then
    2 N; released: 1 N, a step of −1 N at the release)."""
    config = EstimatorConfig(dynamics="modal")
    observer = ModalWrenchObserver.from_config(LINK, config)
    assert observer.contact_force == 3.0 and observer.contact_delay_samples == 6
    nu = motion_input(G, None)[0]
    phases = [(1.0, 50), (5.0, 40), (2.0, 40), (1.0, 300)]
    state, out, statics, held = observer.initial_state(), [], [], []
    for force, count in phases:
        strains, static = _rod_sample(force)
        for _ in range(count):
            state, F = observer.step(state, static, strains, nu)
            out.append(F)
            statics.append(static)
            held.append(observer.in_contact(state))
    out, statics, held = np.array(out), np.array(statics), np.array(held)
    # Free at 1 N: the filter's own estimate (at rest it is the static one to the model's linearisation).
    assert not held[:50].any()
    # Pressed: the gate opens at the first 5 N sample; the filter for 6 samples, then the static estimate exactly.
    assert not held[50:56].any() and held[56:130].all()
    np.testing.assert_array_equal(out[56:130], statics[56:130])
    # Released at 1 N (below 1.5 N): the filter again, from the held 2 N: its first output is the held estimate
    # corrected by one update (the −1 N step seen through the gain: between the two loads, nearer the held one, as
    # the unit step response's first samples), then it settles on 1 N (within 5 % in ~66 samples, to 2e-3 N in 300).
    assert not held[130:].any()
    assert statics[130, 5] < out[130, 5] < statics[129, 5]
    np.testing.assert_allclose(out[-20:, [4, 5]], statics[-20:, [4, 5]], atol=2e-3)


def test_no_contact_gate_for_a_free_tip():
    """modal_contact_force None: a 5 N tip load is the filter's (an applied load on a free tip)."""
    observer = ModalWrenchObserver.from_config(LINK, EstimatorConfig(dynamics="modal", modal_contact_force=None))
    strains, static = _rod_sample(5.0)
    state = observer.initial_state()
    nu = motion_input(G, None)[0]
    for _ in range(30):
        state, F = observer.step(state, static, strains, nu)
        assert not observer.in_contact(state)
    np.testing.assert_allclose(F[[4, 5]], static[[4, 5]], atol=2e-3)


@pytest.mark.parametrize(
    ("key", "value", "message"),
    [
        ("dynamics", "kalman", r"EstimatorConfig.dynamics='kalman'; expected one of \['static', 'modal'\]"),
        ("modal_modes", 0, r"EstimatorConfig.modal_modes=0; expected an integer from 1 to 4"),
        ("modal_damping", "rayleigh", r"EstimatorConfig.modal_damping='rayleigh'; expected one of"),
        ("modal_damping_ratio", -0.1, r"EstimatorConfig.modal_damping_ratio=-0.1; expected a finite positive"),
        ("force_random_walk", float("inf"), r"EstimatorConfig.force_random_walk=inf; expected a finite positive"),
        ("modal_acceleration_noise", -1.0, r"EstimatorConfig.modal_acceleration_noise=-1.0; expected a finite"),
        ("wrench_model", "walk", r"EstimatorConfig.wrench_model='walk'; expected one of"),
        ("modal_contact_force", 0.0, r"EstimatorConfig.modal_contact_force=0.0; expected null or a finite positive"),
        ("modal_contact_delay", -0.001, r"EstimatorConfig.modal_contact_delay=-0.001; expected a finite number >= 0"),
    ],
)
def test_configuration_errors_name_key_value_and_expected(key, value, message):
    config = EstimatorConfig(dynamics="modal", **{key: value}) if key != "dynamics" else EstimatorConfig(dynamics=value)
    with pytest.raises(ValueError, match=message) as error:
        config.validate()
    assert "\n" not in str(error.value)


def test_modal_dynamics_needs_the_self_weight_model():
    with pytest.raises(ValueError, match=r"dynamics='modal' needs selfweight='model'"):
        EstimatorConfig(dynamics="modal", selfweight="none").validate()
