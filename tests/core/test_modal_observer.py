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


def test_step_response_of_the_default_filter():
    observer = ModalWrenchObserver.from_config(LINK, EstimatorConfig(dynamics="modal"))
    response = observer.step_response(150)
    # In its own model (noise-free) the default filter (wrench_model "rate") reaches half a unit step at sample 7
    # and 90 % at sample 11 (1 ms samples), overshoots to 1.505 at sample 21 (the price of following ramps without
    # lag), and settles without a steady error: the latency stated in docs/math.md 3.9, measured here.
    assert np.argmax(response >= 0.5) == 7 and np.argmax(response >= 0.9) == 11
    assert 1.5 < response.max() < 1.51 and np.argmax(response) == 21
    np.testing.assert_allclose(response[-20:], 1.0, atol=0.01)
    assert np.all(np.isfinite(observer.gain)) and np.all(observer.transverse_std > 0)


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
