"""Validation of the simulated flexible link (issues 3 and 11): statics, dynamics, read-out, stability guard, arm.

Both joint placements are tested: "gauss" (the default, N = DEFAULT_NUM_SEGMENTS) and "midpoint" (the layout
before issue 11, whose lumping errors are known in closed form: the tests pin them at N = 20). Where a test
pins one layout's specifics it names the placement explicitly.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
import scipy.linalg
from pydrake.geometry import AddContactMaterial, Box, ProximityProperties
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.math import SpatialForce
from pydrake.multibody.plant import (
    AddMultibodyPlant,
    CoulombFriction,
    DiscreteContactApproximation,
    ExternallyAppliedSpatialForce,
    MultibodyPlant,
    MultibodyPlantConfig,
)
from pydrake.systems.analysis import Simulator
from pydrake.systems.controllers import InverseDynamicsController
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput, TrajectorySource
from pydrake.trajectories import PiecewisePolynomial

from flexdrake.core import paper
from flexdrake.core.params import FlexibleLinkParams
from flexdrake.core.rod import RodLoad, solve_rod
from flexdrake.sim.models import UR5E_HOME_Q, AddUr5e, inertia_scaled_pid_gains
from flexdrake.sim.simulated_link import (
    DEFAULT_JOINT_PLACEMENT,
    DEFAULT_NODE_JOINT,
    DEFAULT_NUM_SEGMENTS,
    NODE_JOINTS,
    AddFlexibleLink,
    AddPaperLoadFixture,
    FlexibleLinkModel,
    SolveLinkStaticEquilibrium,
    gauss_alternating_degree,
    joint_layout,
    minimum_stable_damping_ratio,
    station_fit_matrix,
    station_interpolation_matrix,
)

LINK = FlexibleLinkParams.paper_link()  # the paper's aluminium tube, L = 1.4 m
L = LINK.length
EI = LINK.bending_stiffness
GJ = LINK.torsional_stiffness
TIME_STEP = 1e-3
NO_GRAVITY = np.zeros(3)
DEFAULT = (DEFAULT_JOINT_PLACEMENT, DEFAULT_NUM_SEGMENTS)  # gauss, 5
MIDPOINT_20 = ("midpoint", 20)  # the layout before issue 11, which the closed-form midpoint biases pin
LAYOUTS = [DEFAULT, MIDPOINT_20]


def _make_link(
    num_segments: int = 20,
    *,
    joint_placement: str = "midpoint",
    gravity_W: np.ndarray = NO_GRAVITY,
    X_WC0: RigidTransform | None = None,
    damping_ratio: float = 0.03,
    fixture_mass: float | None = None,
    node_joint: str = DEFAULT_NODE_JOINT,
) -> tuple[MultibodyPlant, FlexibleLinkModel]:
    """A finalised discrete plant holding one link clamped to the world (and the paper's fixture)."""
    plant = MultibodyPlant(TIME_STEP)
    plant.mutable_gravity_field().set_gravity_vector(gravity_W)
    model = AddFlexibleLink(
        plant,
        LINK,
        X_FC0=X_WC0,
        num_segments=num_segments,
        joint_placement=joint_placement,
        damping_ratio=damping_ratio,
        node_joint=node_joint,
    )
    if fixture_mass is not None:
        AddPaperLoadFixture(plant, model, fixture_mass)
    plant.Finalize()
    return plant, model


def _endpoint_load(model: FlexibleLinkModel, *, force=(0.0, 0.0, 0.0), torque=(0.0, 0.0, 0.0)):
    """A dead load at the endpoint Cno (world-fixed directions; the link is clamped at X_WC0 = I)."""
    load = ExternallyAppliedSpatialForce()
    load.body_index = model.bodies[-1].index()
    load.p_BoBq_B = model.endpoint_frame.GetFixedPoseInBodyFrame().translation()
    load.F_Bq_W = SpatialForce(np.asarray(torque, float), np.asarray(force, float))
    return load


def _static_pose(
    num_segments: int, joint_placement: str = "midpoint", **load
) -> tuple[RigidTransform, MultibodyPlant, FlexibleLinkModel, object]:
    plant, model = _make_link(num_segments, joint_placement=joint_placement)
    context = plant.CreateDefaultContext()
    SolveLinkStaticEquilibrium(plant, context, model, external_forces=[_endpoint_load(model, **load)])
    return model.calc_X_C0Cn(context), plant, model, context


def _lumped_tip_bias(model: FlexibleLinkModel) -> float:
    """The lumped link's small-deflection tip deflection under a tip force over FL³/(3EI), minus 1: the joints'
    quadrature of ∫(L − s)² ds / (L³/3). Midpoint: exactly −1/(4N²); Gauss–Legendre: 0 (exact for degree ≤ 2N − 1)."""
    return 3.0 * float(np.sum(model.node_weights * (L - model.node_arc_lengths) ** 2)) / L**3 - 1.0


def _lumped_sag_bias(model: FlexibleLinkModel) -> float:
    """The same for the self-weight sag against qL⁴/(8EI): the quadrature of ∫(L − s)³ ds / (L⁴/4). Midpoint:
    exactly −1/(2N²); Gauss–Legendre: 0."""
    return 4.0 * float(np.sum(model.node_weights * (L - model.node_arc_lengths) ** 3)) / L**4 - 1.0


# --------------------------------------------------------------------------------------------- statics
TIP_FORCE = 0.5  # N along +y: 0.86 mm deflection, so the geometric nonlinearity (δ/L)² ~ 4e-7 is negligible
TIP_TORQUE = 1.0  # N·m about +x: 3.5 mrad of twist


def _tip_errors(num_segments: int, joint_placement: str = "midpoint") -> tuple[float, float, FlexibleLinkModel]:
    """Relative errors of the static tip deflection and twist against FL³/(3EI) and TL/(GJ), and the model."""
    X_bend, _, model, _ = _static_pose(num_segments, joint_placement, force=(0.0, TIP_FORCE, 0.0))
    X_twist, *_ = _static_pose(num_segments, joint_placement, torque=(TIP_TORQUE, 0.0, 0.0))
    deflection = X_bend.translation()[1] / (TIP_FORCE * L**3 / (3 * EI)) - 1.0
    R = X_twist.rotation().matrix()
    twist = math.atan2(R[2, 1], R[1, 1]) / (TIP_TORQUE * L / GJ) - 1.0
    return deflection, twist, model


@pytest.mark.parametrize("joint_placement", ["midpoint", "gauss"])
@pytest.mark.parametrize("num_segments", [3, 5, 10, 20, 40])
def test_static_tip_deflection_and_twist_vs_closed_form(joint_placement: str, num_segments: int) -> None:
    deflection, twist, model = _tip_errors(num_segments, joint_placement)
    lumped_bias = _lumped_tip_bias(model)
    if joint_placement == "midpoint":
        assert lumped_bias == pytest.approx(-1.0 / (4 * num_segments**2), rel=1e-12)
    else:  # Gauss–Legendre quadrature of a quadratic: exact for N ≥ 2
        assert abs(lumped_bias) < 1e-14
    # The plant's static deflection is the lumped one: allow 2 % of the midpoint bias plus 1e-6 for the geometric
    # nonlinearity ((δ/L)² ~ 4e-7), which pins the second-order convergence rate of the midpoint layout.
    assert deflection == pytest.approx(lumped_bias, abs=0.02 * abs(lumped_bias) + 1e-6)
    # Per-node twist joints carry the exact torque GJ/w_k·Δφ (Σ w_k = L): only the nonlinearity (~1e-6) remains.
    assert abs(twist) < 1e-5
    if num_segments == 20 or (joint_placement, num_segments) == DEFAULT:
        assert abs(deflection) <= 1e-3  # issue 3: ≤ 0.1 % (measured −0.063 % midpoint N = 20, 1e-7 Gauss N = 5)
        assert abs(twist) <= 1e-4  # issue 3: ≤ 0.01 %


def test_static_deflection_error_shrinks_with_segments() -> None:
    """Midpoint joints: the small-deflection error is the 1/(4N²) lumping bias, second order in N."""
    errors = np.array([abs(_tip_errors(n)[0]) for n in (5, 10, 20, 40)])
    assert np.all(np.diff(errors) < 0)
    # Doubling N divides the error by 4 (second order); 3.8-4.2 leaves room for the 1e-6 nonlinearity.
    assert np.all((errors[:-1] / errors[1:] > 3.8) & (errors[:-1] / errors[1:] < 4.2))


COMBINED_FORCE = np.array([3.0, 12.0, -9.0])  # N, in {C0}: 25 mm (1.8 % of L) with 1.5 N·m of torsion
COMBINED_MOMENT = np.array([1.5, 0.5, -0.8])  # N·m


def _combined_load_errors(num_segments: int, joint_placement: str) -> tuple[float, float, float]:
    """Tip position (over the deflection), rotation (over the tip rotation) and gauge-strain (over the largest
    strain) errors against the exact rod under the 3-D tip load of benchmarks/bench_link_accuracy.py."""
    rod = solve_rod(LINK, RodLoad(force=COMBINED_FORCE, moment=COMBINED_MOMENT))
    X, _, model, context = _static_pose(num_segments, joint_placement, force=COMBINED_FORCE, torque=COMBINED_MOMENT)
    angle = lambda R: math.acos(min(1.0, (np.trace(R) - 1.0) / 2.0))  # noqa: E731
    position = np.linalg.norm(X.translation() - rod.p_C0Cno) / np.linalg.norm(rod.p_C0Cno - [L, 0, 0])
    rotation = angle(rod.R_C0Cn.T @ X.rotation().matrix()) / angle(rod.R_C0Cn)
    strains = model.station_strains(context).reshape(-1, 3)
    strain = np.abs(strains - rod.strains()).max() / np.abs(rod.strains()).max()
    return position, rotation, strain


def test_gauss_layout_converges_at_second_order_under_a_combined_3d_load() -> None:
    """Gauss–Legendre joints are exact in the small-deflection limit; what remains under a combined 3-D load is the
    lumping of the large-rotation (torsion–bending) coupling, which converges at second order: the log-log slope of
    the tip-position error over N = 5, 10, 20 (PyElastica's convergence check; measured −1.96)."""
    N = np.array([5, 10, 20])
    errors = np.array([_combined_load_errors(n, "gauss") for n in N])
    slope = np.polyfit(np.log(N), np.log(errors[:, 0]), 1)[0]
    assert -2.3 < slope < -1.7
    # Issue 11's targets at the default N (no worse than the N = 20 midpoint link): position ≤ 0.2 % of the
    # deflection, rotation ≤ 0.5 %, strains ≤ 0.2 % (measured 0.014 / 0.012 / 0.010 % at Gauss N = 5).
    position, rotation, strain = _combined_load_errors(DEFAULT_NUM_SEGMENTS, DEFAULT_JOINT_PLACEMENT)
    assert position <= 2e-3 and rotation <= 5e-3 and strain <= 2e-3
    # And better than the midpoint layout with four times the nodes (measured 0.064 / 0.003 / 0.006 % at N = 20):
    # a margin of 2x on the position error.
    assert position < 0.5 * _combined_load_errors(20, "midpoint")[0]


@pytest.mark.parametrize(("joint_placement", "num_segments"), [*LAYOUTS, ("gauss", 3), ("gauss", 8)])
@pytest.mark.parametrize(("force", "torque"), [((0.0, 0.4, -0.3), (0.0, 0.0, 0.0)), ((0.0, 0.0, 0.0), (0.8, 0.0, 0.0))])
def test_gauge_curvature_and_strain_vs_beam_moment(
    force: tuple, torque: tuple, joint_placement: str, num_segments: int
) -> None:
    """A tip force (bending about y and z) or a tip torque (twist): N(s) = [T, −F_z (L − s), F_y (L − s)]."""
    _, plant, model, context = _static_pose(num_segments, joint_placement, force=force, torque=torque)
    s = LINK.station_arc_lengths
    moment = np.column_stack([np.full_like(s, torque[0]), -force[2] * (L - s), force[1] * (L - s)])
    kappa_exact = moment / LINK.section_stiffness
    kappa = model.station_curvatures(context)
    # Both read-outs (linear for midpoint, the Gauss fit exact to degree ≥ 2) are exact for a linear moment; issue 3
    # asks for 0.1 % (measured 2e-6, the geometric nonlinearity of a 0.7 mm deflection). Channels with no load must
    # read zero (to 1e-6 of the max).
    scale = np.abs(kappa_exact).max()
    np.testing.assert_allclose(kappa, kappa_exact, rtol=1e-3, atol=1e-6 * scale)
    strains_exact = (kappa_exact * LINK.active_radii).ravel()
    np.testing.assert_allclose(model.station_strains(context), strains_exact, rtol=1e-3, atol=1e-6 * scale * 0.0127)
    # The constant state read-out matrices give the same numbers as the joint-angle read-out.
    x = plant.GetPositionsAndVelocities(context)
    np.testing.assert_allclose(model.curvature_readout(plant) @ x, kappa.ravel(), rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(model.strain_readout(plant) @ x, model.station_strains(context), rtol=1e-12, atol=1e-18)


def test_station_interpolation_is_exact_for_linear_fields_and_extrapolates() -> None:
    nodes = np.array([0.1, 0.4, 0.7, 1.0])
    stations = np.array([0.0, 0.25, 0.7, 1.2])  # before, between, on and after the nodes
    W = station_interpolation_matrix(nodes, stations)
    np.testing.assert_allclose(W.sum(axis=1), 1.0)
    np.testing.assert_allclose(W @ (3.0 - 2.0 * nodes), 3.0 - 2.0 * stations, atol=1e-14)
    assert W[2].tolist() == [0.0, 0.0, 1.0, 0.0]


def test_station_fit_is_exact_for_polynomials_and_blind_to_the_alternating_artefact() -> None:
    stations = LINK.station_arc_lengths
    for N in (3, 4, 5, 6, 8, 20):
        nodes, weights = joint_layout(L, N, "gauss")
        m = gauss_alternating_degree(N)
        d = N - 2 - m
        W = station_fit_matrix(nodes, weights, stations, alternating_degree=m)
        assert d >= 2  # the moments of tip loads (degree 1) and the self-weight (degree 2) are read exactly
        for p in range(d + 1):
            np.testing.assert_allclose(W @ (nodes / L) ** p, (stations / L) ** p, rtol=0, atol=1e-12)
        sign = (-1.0) ** np.arange(N)  # x-y-z at even nodes, z-y-x at odd ones
        for p in range(m + 1):
            np.testing.assert_allclose(W @ (sign * weights * (nodes / L) ** p), 0.0, atol=1e-12)
        # Noise gain: no station weighs the nodes by more than 2.2 in total (measured ≤ 2.15 up to N = 20).
        assert np.abs(W).sum(axis=1).max() < 2.2
    # m = −1 is the Lagrange interpolation: ℓ_k(s) = Π_{j≠k} (s − s_j)/(s_k − s_j).
    nodes, weights = joint_layout(L, 5, "gauss")
    lagrange = np.array(
        [
            [np.prod([(s - nodes[j]) / (nodes[k] - nodes[j]) for j in range(5) if j != k]) for k in range(5)]
            for s in stations
        ]
    )
    np.testing.assert_allclose(
        station_fit_matrix(nodes, weights, stations, alternating_degree=-1), lagrange, atol=1e-12
    )
    np.testing.assert_allclose(station_interpolation_matrix(nodes, stations, kind="lagrange"), lagrange, atol=1e-12)
    with pytest.raises(ValueError, match="alternating_degree=4"):
        station_fit_matrix(nodes, weights, stations, alternating_degree=4)
    with pytest.raises(ValueError, match="kind='cubic'"):
        station_interpolation_matrix(nodes, stations, kind="cubic")


def test_joint_layout_gauss_and_midpoint() -> None:
    nodes, weights = joint_layout(L, 5, "gauss")
    xi, omega = np.polynomial.legendre.leggauss(5)
    np.testing.assert_allclose(nodes, L * (xi + 1) / 2, rtol=1e-15)
    np.testing.assert_allclose(weights, L * omega / 2, rtol=1e-15)
    assert weights.sum() == pytest.approx(L, rel=1e-15)
    nodes, weights = joint_layout(L, 4, "midpoint")
    np.testing.assert_allclose(nodes, (np.arange(4) + 0.5) * L / 4)
    np.testing.assert_allclose(weights, L / 4)
    with pytest.raises(ValueError, match="joint_placement='chebyshev'"):
        joint_layout(L, 4, "chebyshev")


@pytest.mark.parametrize("num_segments", [3, 5, 8])
def test_gauss_readout_vs_beam_moment_under_self_weight(num_segments: int) -> None:
    """Self-weight: N(s) = q g (L − s)²/2, a quadratic the Gauss read-out is exact for (degree ≥ 2 from N = 3)."""
    gravity = np.array([0.0, -4.0, -8.0])  # bends about y and z, no twist
    plant, model = _make_link(num_segments, joint_placement="gauss", gravity_W=gravity)
    context = plant.CreateDefaultContext()
    SolveLinkStaticEquilibrium(plant, context, model)
    s = LINK.station_arc_lengths
    q = LINK.mass_per_length
    moment = np.column_stack([np.zeros_like(s), -q * gravity[2] * (L - s) ** 2 / 2, q * gravity[1] * (L - s) ** 2 / 2])
    kappa_exact = moment / LINK.section_stiffness
    # Exact up to the geometric nonlinearity of a 2 mm sag ((δ/L)² ~ 2e-6; measured 1.4e-6 of the largest value).
    np.testing.assert_allclose(
        model.station_curvatures(context), kappa_exact, rtol=0, atol=1e-5 * np.abs(kappa_exact).max()
    )


@pytest.mark.parametrize(("joint_placement", "num_segments"), LAYOUTS)
def test_paper_loading_vs_exact_rod(joint_placement: str, num_segments: int) -> None:
    # {C0} turned so that gravity is −y of {C0}, as in the paper's set-up (Fig. 4).
    X_WC0 = RigidTransform(RotationMatrix.MakeXRotation(math.pi / 2), [0.0, 0.0, 1.0])
    for mass in paper.PAPER_MASSES:
        plant, model = _make_link(
            num_segments,
            joint_placement=joint_placement,
            gravity_W=[0, 0, -paper.PAPER_GRAVITY],
            X_WC0=X_WC0,
            fixture_mass=mass,
        )
        context = plant.CreateDefaultContext()
        SolveLinkStaticEquilibrium(plant, context, model)
        rod = solve_rod(
            LINK,
            RodLoad(dead_mass=mass, p_CnoB_Cn=paper.p_CnoB_Cn),
            gravity_C0=paper.gravity_C0(),
            self_weight=True,
        )
        p = model.calc_X_C0Cn(context).translation()
        deflection = np.linalg.norm(rod.p_C0Cno - [L, 0.0, 0.0])  # 27.5 mm / 44.3 mm
        # Issue 3: tip position within 1 % of the deflection (measured 0.06 % midpoint N = 20, the 1/(4N²) bias;
        # 0.03 % Gauss N = 5, the large-rotation coupling). Issue 11 asks ≤ 0.2 % of the default.
        assert np.linalg.norm(p - rod.p_C0Cno) <= (0.01 if joint_placement == "midpoint" else 2e-3) * deflection
        # The torsion–bending coupling p_z (0.22 mm / 0.59 mm) within 10 % (measured −0.5 % midpoint N = 20,
        # +1.6 % Gauss N = 5).
        assert rod.p_C0Cno[2] > 1e-4
        assert p[2] == pytest.approx(rod.p_C0Cno[2], rel=0.10)
        # Gauge strains vs the rod's within 0.1 % of the largest strain (measured 0.05 % midpoint N = 20, 0.025 %
        # Gauss N = 5). The small coupling channel ε_y (~1-9 µε) is off by up to 0.4 µε (midpoint N = 20, 0.2 µε
        # Gauss N = 5): the joint angles over w_k differ from the curvature by ±½ w_k κ_x κ_z (1 + GJ/EI), with the
        # sign of the node's joint order (x-y-z or z-y-x). Midpoint's linear read-out averages neighbouring nodes
        # and so cancels most of it; the Gauss read-out is fitted to ignore it (`station_fit_matrix`; a plain
        # Lagrange read-out is off by 5 µε at N = 5). Both are under the gauges' own 1 µε noise; the estimator
        # tests against the plant truth include it.
        strains = model.station_strains(context).reshape(-1, 3)
        assert np.abs(strains - rod.strains()).max() <= 1e-3 * np.abs(rod.strains()).max()
        assert np.abs(strains[:, 1] - rod.strains()[:, 1]).max() <= 0.5e-6

        # The base weld reports the wrist wrench: the parent holds the weight of link + fixture at C0.
        # (The port is sampled: it holds the wrench of the last step, so take one step from the equilibrium.)
        simulator = Simulator(plant, context)
        simulator.AdvanceTo(TIME_STEP)
        reaction = plant.get_reaction_forces_output_port().Eval(context)[int(model.base_weld.index())]
        weight_C0 = (LINK.mass + mass) * paper.gravity_C0()
        p_WCm = plant.CalcCenterOfMassPositionInWorld(
            context, [model.model_instance, plant.GetModelInstanceByName("paper_load")]
        )
        p_C0Cm = X_WC0.inverse() @ p_WCm
        np.testing.assert_allclose(reaction.translational(), -weight_C0, rtol=1e-6, atol=1e-9)
        np.testing.assert_allclose(reaction.rotational(), -np.cross(p_C0Cm, weight_C0), rtol=1e-6, atol=1e-9)


@pytest.mark.parametrize(("joint_placement", "num_segments"), LAYOUTS)
def test_self_weight_sag_clamped_horizontally(joint_placement: str, num_segments: int) -> None:
    plant, model = _make_link(num_segments, joint_placement=joint_placement, gravity_W=[0, 0, -9.81], damping_ratio=1.0)
    q_g = LINK.mass_per_length * 9.81
    sag_exact = q_g * L**4 / (8 * EI)  # 2.5 mm
    context = plant.CreateDefaultContext()
    SolveLinkStaticEquilibrium(plant, context, model)
    sag_static = -model.calc_X_C0Cn(context).translation()[2]
    # The lumped model's own bias: −1/(2N²) = −0.125 % for midpoint N = 20, 0 for Gauss (a cubic integrand).
    bias = _lumped_sag_bias(model)
    if joint_placement == "midpoint":
        assert bias == pytest.approx(-1 / (2 * num_segments**2), rel=1e-12)
    else:
        assert abs(bias) < 1e-14
    # Issue 3: within 1 %; and the plant's sag is the lumped one up to the nonlinearity ((δ/L)² ~ 3e-6).
    assert sag_static == pytest.approx(sag_exact, rel=0.01)
    assert sag_static == pytest.approx(sag_exact * (1 + bias), rel=1e-4)
    # The simulated plant, released undeformed, comes to rest in the same shape (ζ₁ = 1: every mode decays at
    # ≥ ω₁/2 = 39 /s, so 1 s leaves e⁻³⁹).
    simulator = Simulator(plant)
    simulator.AdvanceTo(1.0)
    sag_simulated = -model.calc_X_C0Cn(simulator.get_context()).translation()[2]
    assert sag_simulated == pytest.approx(sag_static, rel=1e-6)


# -------------------------------------------------------------------------------------------- dynamics
@pytest.mark.parametrize(("joint_placement", "num_segments"), LAYOUTS)
def test_first_bending_frequency_from_free_vibration(joint_placement: str, num_segments: int) -> None:
    zeta = 0.03
    plant, model = _make_link(num_segments, joint_placement=joint_placement, damping_ratio=zeta)
    builder = DiagramBuilder()
    builder.AddSystem(plant)
    logger = LogVectorOutput(plant.get_state_output_port(), builder, TIME_STEP)
    diagram = builder.Build()
    simulator = Simulator(diagram)
    context = plant.GetMyMutableContextFromRoot(simulator.get_mutable_context())
    load = _endpoint_load(model, force=(0.0, 1.0, 0.0))
    SolveLinkStaticEquilibrium(plant, context, model, external_forces=[load])  # release from a tip-load shape
    simulator.AdvanceTo(2.5)
    log = logger.FindLog(simulator.get_context())
    strain = (model.strain_readout(plant) @ log.data())[2]  # ε_z at the first station
    t = log.sample_times()
    keep = t > 0.3  # higher modes (ζ_k = ζ ω_k/ω₁ ≥ 19 %) have died out by then
    t, strain = t[keep], strain[keep]
    up = np.nonzero((strain[:-1] < 0) & (strain[1:] >= 0))[0]
    crossings = t[up] - strain[up] * (t[up + 1] - t[up]) / (strain[up + 1] - strain[up])
    assert crossings.size >= 20
    period = np.polyfit(np.arange(crossings.size), crossings, 1)[0]
    f_natural = 1.0 / period / math.sqrt(1 - zeta**2)  # undo the damped-frequency shift (−0.045 %)
    f_exact = 1.875104068711961**2 / (2 * math.pi) * math.sqrt(EI / (LINK.mass_per_length * L**4))
    assert model.first_bending_frequency == pytest.approx(f_exact, rel=1e-12)
    # Issue 3: within 0.5 % (measured at N = 20 midpoint −0.04 %: +0.05 % lumping, −0.1 % time discretisation;
    # Gauss N = 5 −0.11 %: −0.01 % lumping).
    assert f_natural == pytest.approx(f_exact, rel=5e-3)
    # The free vibration decays with the designed damping ratio (log decrement; 10 % for the estimate's noise).
    peaks = np.array([np.abs(strain[(t >= c0) & (t < c1)]).max() for c0, c1 in itertools.pairwise(crossings)])
    zeta_measured = np.polyfit(crossings[:-1], np.log(peaks), 1)[0] / (-2 * math.pi * f_natural)
    assert zeta_measured == pytest.approx(zeta, rel=0.10)


def _bending_frequencies(model: FlexibleLinkModel, plant: MultibodyPlant) -> np.ndarray:
    """All bending frequencies (Hz) of the lumped link about its straight shape, exact for the lumped model: the
    generalized eigenvalues of the joint stiffness and the mass matrix over the bend-z joints (the straight,
    axisymmetric chain decouples them from the others; no gravity, so no geometric stiffness)."""
    context = plant.CreateDefaultContext()
    v, sign = model.channel_velocities.ravel(), model.channel_signs.ravel()
    M = sign[:, None] * plant.CalcMassMatrix(context)[np.ix_(v, v)] * sign[None, :]  # in the channels' rates
    bend_z = np.arange(2, 3 * model.num_segments, 3)
    others = np.setdiff1d(np.arange(3 * model.num_segments), bend_z)
    assert np.abs(M[np.ix_(bend_z, others)]).max() <= 1e-12 * np.abs(M).max()
    K = np.diag(model.joint_stiffness[bend_z])
    omega_squared = scipy.linalg.eigh(K, M[np.ix_(bend_z, bend_z)], eigvals_only=True)
    return np.sqrt(omega_squared) / (2 * math.pi)


def _gauss_frequencies(num_segments: int) -> np.ndarray:
    plant, model = _make_link(num_segments, joint_placement="gauss")
    return _bending_frequencies(model, plant)[:3]


CLAMPED_FREE_BETA_L = np.array([1.8751040687119611, 4.694091132974175, 7.854757438237613])


@pytest.mark.parametrize(
    ("joint_placement", "num_segments", "tolerances"),
    [
        # Measured (benchmarks/bench_link_accuracy.py): Gauss N = 5 −0.011 / −0.34 / +1.9 %, N = 8 −0.009 / −0.09 /
        # −0.43 %, midpoint N = 20 +0.049 / +0.14 / +0.18 %. Issue 11: f₁ ≤ 0.1 %; f₂, f₃ ≤ 5 % (the modes under the
        # 500 Hz loops' Nyquist frequency). Tolerances: about 1.5-3x the measured errors.
        ("gauss", 5, (1e-3, 1e-2, 3e-2)),
        ("gauss", 8, (1e-3, 2e-3, 1e-2)),
        ("midpoint", 20, (1e-3, 3e-3, 5e-3)),
    ],
)
def test_bending_frequencies_vs_beam_theory(joint_placement: str, num_segments: int, tolerances: tuple) -> None:
    plant, model = _make_link(num_segments, joint_placement=joint_placement)
    f = _bending_frequencies(model, plant)[:3]
    f_beam = CLAMPED_FREE_BETA_L**2 / (2 * math.pi) * math.sqrt(EI / (LINK.mass_per_length * L**4))
    assert np.all(np.abs(f / f_beam - 1) <= tolerances), f / f_beam - 1


def test_gauss_frequencies_converge_to_the_tube_with_rotary_inertia() -> None:
    """Gauss–Legendre joints converge fast, to the Rayleigh beam (the plant's segments have the tube's rotary
    inertia, which Euler–Bernoulli lacks: −0.009 / −0.060 / −0.14 % at N → ∞): against N = 40, f₃ is within 2 %
    at N = 5, 0.5 % at N = 8 and 0.01 % at N = 20 (measured 2.1 / 0.29 / 0.007 %), and f₁ within 0.005 % from N = 5."""
    reference = _gauss_frequencies(40)
    f_beam = CLAMPED_FREE_BETA_L**2 / (2 * math.pi) * math.sqrt(EI / (LINK.mass_per_length * L**4))
    assert np.all((reference / f_beam - 1 < 0) & (reference / f_beam - 1 > -2e-3))  # the rotary-inertia floor
    for N, f3_tolerance in ((5, 0.025), (8, 5e-3), (20, 1e-4)):
        errors = _gauss_frequencies(N) / reference - 1
        assert abs(errors[0]) < 5e-5 and abs(errors[2]) < f3_tolerance, (N, errors)


# ------------------------------------------------------------------------------------- stability guard
def test_guard_rejects_continuous_plant() -> None:
    with pytest.raises(ValueError, match=r"continuous.*time_step=1e-3"):
        AddFlexibleLink(MultibodyPlant(0.0), LINK)


def test_guard_rejects_tamsi_which_really_blows_up() -> None:
    plant = MultibodyPlant(TIME_STEP)
    plant.set_discrete_contact_approximation(DiscreteContactApproximation.kTamsi)
    with pytest.raises(ValueError, match=r"kTamsi.*'lagged' or 'sap'"):
        AddFlexibleLink(plant, LINK)
    # Why: switched to TAMSI after the (accepted) construction, a 0.1 mrad kick blows up within 10 ms (to NaN at
    # midpoint N = 20, to ~1e244 rad at the default Gauss N = 5).
    plant = MultibodyPlant(TIME_STEP)
    model = AddFlexibleLink(plant, LINK)
    plant.set_discrete_contact_approximation(DiscreteContactApproximation.kTamsi)
    plant.Finalize()
    simulator = Simulator(plant)
    model.set_channel_angles(simulator.get_mutable_context(), _kick(model))
    simulator.AdvanceTo(0.01)
    q = plant.GetPositions(simulator.get_context())
    assert not np.all(np.isfinite(q)) or np.abs(q).max() > 1e6


@pytest.mark.parametrize(("joint_placement", "num_segments"), LAYOUTS)
def test_guard_rejects_underdamped_joints_and_names_the_fix(joint_placement: str, num_segments: int) -> None:
    """With stiffness-proportional damping d = βk the rule d ≥ k h/2 is β ≥ h/2 for every joint alike, however
    unequal the stiffnesses (Gauss: EI/w_k, 2.4x stiffer at the ends than in the middle at N = 5): the threshold
    and the fix are the same for both placements and any N."""
    omega_1 = 2 * math.pi * 1.875104068711961**2 / (2 * math.pi) * math.sqrt(EI / (LINK.mass_per_length * L**4))
    zeta_min = omega_1 * TIME_STEP / 4  # d = (2ζ/ω₁)·k ≥ k·h/2  ⇔  ζ ≥ ω₁ h / 4 = 0.0194
    kw = {"joint_placement": joint_placement, "num_segments": num_segments}
    with pytest.raises(ValueError, match=r"damping_ratio=0\.01 .*raise damping_ratio to at least 0\.0194"):
        AddFlexibleLink(MultibodyPlant(TIME_STEP), LINK, damping_ratio=0.01, **kw)
    with pytest.raises(ValueError, match=r"shorten the time step to at most 0\.000515"):
        AddFlexibleLink(MultibodyPlant(TIME_STEP), LINK, damping_ratio=0.01, **kw)
    with pytest.raises(ValueError, match="damping_ratio"):
        AddFlexibleLink(MultibodyPlant(TIME_STEP), LINK, damping_ratio=0.999 * zeta_min, **kw)
    model = AddFlexibleLink(MultibodyPlant(TIME_STEP), LINK, damping_ratio=1.001 * zeta_min, **kw)
    ratio = (model.joint_damping / (model.joint_stiffness * TIME_STEP / 2)).reshape(-1, 3)
    np.testing.assert_allclose(ratio[:, 1:], 1.001, rtol=1e-12)  # every bending joint has the same margin
    # The twist: the same (revolute nodes) or more (a ball node's one coefficient is its bending damping).
    assert np.all(ratio[:, 0] >= 1.001 * (1 - 1e-12))
    assert minimum_stable_damping_ratio(LINK, TIME_STEP) == pytest.approx(zeta_min, rel=1e-12)
    if joint_placement == "gauss":
        stiffness = model.joint_stiffness.reshape(-1, 3)
        assert stiffness[0, 2] / stiffness[num_segments // 2, 2] > 2  # unequal, yet one threshold


@pytest.mark.parametrize("approximation", ["lagged", "sap", "similar"])
def test_guard_accepts_sap_family_and_the_default(approximation: str) -> None:
    builder = DiagramBuilder()
    config = MultibodyPlantConfig(discrete_contact_approximation=approximation)
    plant, _ = AddMultibodyPlant(config, builder)
    model = AddFlexibleLink(plant, LINK)  # default damping_ratio 0.03 at the default 1 ms step
    assert model.damping_ratio == 0.03
    assert np.all(model.joint_damping >= model.joint_stiffness * config.time_step / 2)
    # And it is stable: the same kick that TAMSI turns into NaN within 10 ms rings down.
    plant.Finalize()
    diagram = builder.Build()
    simulator = Simulator(diagram)
    model.set_channel_angles(plant.GetMyMutableContextFromRoot(simulator.get_mutable_context()), _kick(model))
    simulator.AdvanceTo(0.1)
    q = plant.GetPositions(plant.GetMyContextFromRoot(simulator.get_context()))
    assert np.all(np.isfinite(q)) and np.abs(q).max() < 1e-3


def _kick(model: FlexibleLinkModel) -> np.ndarray:
    """Node angles, shape (N, 3): 0.1 mrad on the first node's bend_z channel."""
    angles = np.zeros((model.num_segments, 3))
    angles[0, 2] = 1e-4
    return angles


def _ring_down(damping_scale: float, joint_placement: str, num_segments: int, node_joint: str) -> np.ndarray:
    """The link at 1 ms, its joint damping scaled from the guard's threshold stiffness × h / 2 (set after the guard,
    before Finalize), kicked from its static sag and simulated for 3 s: the final positions minus the sag's."""
    plant = MultibodyPlant(TIME_STEP)
    model = AddFlexibleLink(
        plant, LINK, joint_placement=joint_placement, num_segments=num_segments, node_joint=node_joint
    )
    stiffness = model.joint_stiffness.reshape(-1, 3)
    if node_joint == "ball":  # one coefficient per node: the bending's threshold (the twist's is lower)
        stiffness = np.repeat(stiffness.max(axis=1, keepdims=True), 3, axis=1)
    model.set_joint_damping(damping_scale * stiffness.ravel() * TIME_STEP / 2)
    plant.Finalize()
    simulator = Simulator(plant)
    context = simulator.get_mutable_context()
    SolveLinkStaticEquilibrium(plant, context, model)
    q_sag = plant.GetPositions(context).copy()
    model.set_channel_angles(context, model.channel_angles(context) + _kick(model))
    simulator.AdvanceTo(3.0)
    return plant.GetPositions(simulator.get_context()) - q_sag


@pytest.mark.parametrize("node_joint", NODE_JOINTS)
@pytest.mark.parametrize(("joint_placement", "num_segments"), LAYOUTS)
def test_the_guards_damping_threshold_is_where_the_simulation_becomes_unstable(
    joint_placement: str, num_segments: int, node_joint: str
) -> None:
    """The rule d ≥ k h / 2 is not only a formula: just above it the kicked link rings down, just below it the
    simulation diverges (measured: NaN within 3 s at 0.99× for midpoint N = 20), for both placements. Derived
    (docs/simulation.md, section 2): with d = βk every mode of M q̈ + βK q̇ + K q = 0 is stable under explicit
    springs and implicit damping iff ω²(h² − 2hβ) < 4, for all ω iff β ≥ h/2, whatever the joint stiffnesses."""
    above = _ring_down(1.02, joint_placement, num_segments, node_joint)
    # The first mode decays at ζ₁ω₁ ≥ 1.5 /s: the 0.1 mrad kick is under 1e-5 rad after 3 s.
    assert np.all(np.isfinite(above)) and np.abs(above).max() < 1e-5
    below = 0.98
    if node_joint == "ball":
        # A ball node's twist gets its bending's damping (more than β GJ), so the twist modes, the highest and the
        # first to diverge in the revolute chain, keep a margin; the bending modes' own bound is s > 1 − 4/(ωh)²
        # (the derivation above, per mode), for the highest lumped bending mode 0.980 at Gauss N = 5 and 0.9991
        # at midpoint N = 20: 3 % under it diverges within 3 s.
        plant, model = _make_link(num_segments, joint_placement=joint_placement, node_joint=node_joint)
        omega_max = 2 * math.pi * _bending_frequencies(model, plant).max()
        below = 0.97 * (1 - 4 / (omega_max * TIME_STEP) ** 2)
    try:
        diverged = not np.all(np.isfinite(_ring_down(below, joint_placement, num_segments, node_joint)))
    except RuntimeError as error:  # a ball node's bushing refuses the gimbal lock a blow-up runs into
        diverged = "gimbal-lock" in str(error)
    assert diverged


def test_low_damping_accepted_and_stable_with_a_short_time_step() -> None:
    plant = MultibodyPlant(1e-4)  # docs/simulation.md: 1 % is stable at 0.1 ms
    model = AddFlexibleLink(plant, LINK, num_segments=10, damping_ratio=0.01)
    plant.Finalize()
    simulator = Simulator(plant)
    rng = np.random.default_rng(3)
    plant.SetVelocities(simulator.get_mutable_context(), 0.5 * rng.standard_normal(plant.num_velocities()))
    simulator.AdvanceTo(0.2)
    q = plant.GetPositions(simulator.get_context())
    assert np.all(np.isfinite(q)) and np.abs(q).max() < 0.05
    assert model.damping_per_stiffness == pytest.approx(2 * 0.01 / (2 * math.pi * model.first_bending_frequency))


def test_invalid_arguments_are_rejected() -> None:
    with pytest.raises(ValueError, match="num_segments=1"):
        AddFlexibleLink(MultibodyPlant(TIME_STEP), LINK, num_segments=1)
    with pytest.raises(ValueError, match="joint_placement='equal'"):
        AddFlexibleLink(MultibodyPlant(TIME_STEP), LINK, joint_placement="equal")
    with pytest.raises(ValueError, match=r"probe_radius=-0\.01"):
        AddFlexibleLink(MultibodyPlant(TIME_STEP), LINK, probe_radius=-0.01)
    with pytest.raises(ValueError, match=r"damping_ratio='0\.03'"):  # a string is named, not a TypeError
        AddFlexibleLink(MultibodyPlant(TIME_STEP), LINK, damping_ratio="0.03")
    plant = MultibodyPlant(TIME_STEP)
    plant.Finalize()
    with pytest.raises(ValueError, match="finalised"):
        AddFlexibleLink(plant, LINK)


# ------------------------------------------------------------------------------------- model structure
@pytest.mark.parametrize("node_joint", NODE_JOINTS)
@pytest.mark.parametrize("joint_placement", ["midpoint", "gauss"])
def test_model_structure_frames_and_readout_shape(joint_placement: str, node_joint: str) -> None:
    N = 8
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlant(MultibodyPlantConfig(), builder)
    X_WC0 = RigidTransform(RotationMatrix.MakeZRotation(0.3), [0.1, 0.2, 0.3])
    model = AddFlexibleLink(
        plant,
        LINK,
        X_FC0=X_WC0,
        num_segments=N,
        joint_placement=joint_placement,
        probe_radius=0.01,
        name="probe_link",
        node_joint=node_joint,
    )
    plant.Finalize()
    joints_per_node = 1 if node_joint == "ball" else 3
    assert (len(model.bodies), len(model.joints), len(model.springs)) == (
        N + 1,
        joints_per_node * N,
        joints_per_node * N,
    )
    assert model.joint_placement == joint_placement and model.node_joint == node_joint
    # The channels are 3N distinct plant coordinates, whatever the joints.
    assert np.unique(model.channel_positions).size == np.unique(model.channel_velocities).size == 3 * N
    if joint_placement == "midpoint":
        ds = L / N
        np.testing.assert_allclose(model.node_arc_lengths, (np.arange(N) + 0.5) * ds)
        np.testing.assert_allclose(model.node_weights, ds)
    else:
        xi, omega = np.polynomial.legendre.leggauss(N)
        np.testing.assert_allclose(model.node_arc_lengths, L * (xi + 1) / 2)
        np.testing.assert_allclose(model.node_weights, L * omega / 2)
    assert model.node_weights.sum() == pytest.approx(L, rel=1e-14)
    if node_joint == "revolute":
        assert [j.name() for j in model.joints[3:6]] == ["node_1_twist", "node_1_bend_y", "node_1_bend_z"]
    else:
        assert [j.name() for j in model.joints[:2]] == ["node_0", "node_1"]
    # Node k's springs are [GJ, EI, EI] / w_k; the damping is β × stiffness (a ball node: its bending's on all three).
    np.testing.assert_allclose(
        model.joint_stiffness.reshape(N, 3), LINK.section_stiffness / model.node_weights[:, None], rtol=1e-14
    )
    bending_damping = model.damping_per_stiffness * model.joint_stiffness.reshape(N, 3)[:, 1:]
    np.testing.assert_allclose(model.joint_damping.reshape(N, 3)[:, 1:], bending_damping, rtol=1e-14)
    expected_twist = model.damping_per_stiffness * model.joint_stiffness[0::3]
    if node_joint == "ball":
        expected_twist = bending_damping[:, 0]
    np.testing.assert_allclose(model.joint_damping[0::3], expected_twist, rtol=1e-14)
    # Segments: clamp → node 0, between nodes, node N−1 → tip; each with the mass of its length.
    lengths = np.diff(np.concatenate([[0.0], model.node_arc_lengths, [L]]))
    masses = np.array([body.default_mass() for body in model.bodies])
    np.testing.assert_allclose(masses, LINK.mass_per_length * lengths, rtol=1e-12)
    assert masses.sum() == pytest.approx(LINK.mass, rel=1e-12)
    context = plant.CreateDefaultContext()
    for k in range(N):  # node k's first joint sits at arc length s_k
        frame = model.joints[model.channel_joints[k, 0 if k % 2 == 0 else 2]].frame_on_parent()
        assert frame.CalcPose(context, model.base_frame).translation() == pytest.approx(
            [model.node_arc_lengths[k], 0, 0]
        )
    assert model.base_frame.CalcPoseInWorld(context).IsNearlyEqualTo(X_WC0, 1e-14)
    assert model.calc_X_C0Cn(context).IsNearlyEqualTo(RigidTransform([L, 0.0, 0.0]), 1e-14)
    assert model.curvature_readout(plant).shape == (3 * LINK.num_stations, plant.num_multibody_states())
    # Geometry: a tube per segment, a ring per gauge station, and the probe sphere (the only collision shape).
    visuals = sum(len(plant.GetVisualGeometriesForBody(b)) for b in model.bodies)
    assert visuals == (N + 1) + LINK.num_stations + 1
    collisions = [g for b in model.bodies for g in plant.GetCollisionGeometriesForBody(b)]
    assert collisions == [model.probe_geometry]
    sphere = scene_graph.model_inspector().GetShape(model.probe_geometry)
    assert sphere.radius() == 0.01


def test_probe_tip_contact_force_equals_beam_stiffness_times_lift() -> None:
    builder = DiagramBuilder()
    plant, _ = AddMultibodyPlant(MultibodyPlantConfig(contact_model="point"), builder)
    plant.mutable_gravity_field().set_gravity_vector(NO_GRAVITY)
    radius, interference = 0.01, 2e-3  # m: the box top is 2 mm above the undeformed sphere's bottom
    model = AddFlexibleLink(plant, LINK, probe_radius=radius, damping_ratio=1.0)
    box = Box(0.2, 0.2, 0.1)
    X_WBox = RigidTransform([L, 0.0, -radius + interference - 0.05])
    properties = ProximityProperties()
    AddContactMaterial(friction=CoulombFriction(0.0, 0.0), properties=properties)
    plant.RegisterCollisionGeometry(plant.world_body(), X_WBox, box, "box", properties)
    plant.Finalize()
    simulator = Simulator(builder.Build())
    simulator.AdvanceTo(1.0)  # ζ₁ = 1: at rest
    context = plant.GetMyContextFromRoot(simulator.get_context())
    lift = model.calc_X_C0Cn(context).translation()[2]
    (contact,) = [plant.get_contact_results_output_port().Eval(context).point_pair_contact_info(0)]
    force = abs(contact.contact_force()[2])
    stiffness = 3 * EI / L**3 / (1 + _lumped_tip_bias(model))  # the lumped beam's tip stiffness (Gauss: exact)
    assert 0.5 * interference < lift < interference  # pushed up, with some penetration into the box
    # Statics of the lumped beam: force = stiffness × lift, up to the nonlinearity (lift/L)² ≈ 2e-6 (measured
    # 1.7e-6; docs/simulation.md measured 0.05 % on its prototype); allow 0.1 %.
    assert force == pytest.approx(stiffness * lift, rel=1e-3)


# ------------------------------------------------------------------------------------------- arm + link
@pytest.mark.slow
def test_arm_with_link_stable_through_joint_space_move() -> None:
    builder = DiagramBuilder()
    plant, _ = AddMultibodyPlant(MultibodyPlantConfig(time_step=TIME_STEP), builder)
    arm = AddUr5e(plant)
    flange = plant.GetFrameByName("flange", arm)
    X_FC0 = RigidTransform(RotationMatrix.MakeYRotation(-math.pi / 2))  # link along the flange's z axis
    model = AddFlexibleLink(plant, LINK, flange_frame=flange, X_FC0=X_FC0)
    plant.Finalize()
    control_plant = MultibodyPlant(0.0)  # arm only: the controller knows nothing of the link
    AddUr5e(control_plant)
    control_plant.Finalize()
    # The arm-only model underestimates the wrist inertia ~60x (the link is 0.32 kg·m² about wrist 2); scaling
    # the acceleration gains by the true/model inertia ratio gives every joint a PID with a triple pole at
    # ω_c = 12 rad/s, well below the link's 78 rad/s first mode.
    kp, ki, kd = inertia_scaled_pid_gains(plant, arm, control_plant, UR5E_HOME_Q, bandwidth=12.0)
    controller = builder.AddSystem(InverseDynamicsController(control_plant, kp, ki, kd, False))
    q_end = np.array([0.5, -math.pi / 2, math.pi / 2, -math.pi / 2, 0.0, 0.0])  # link horizontal, along −y_W
    move = PiecewisePolynomial.CubicShapePreserving([0.0, 5.0], np.column_stack([UR5E_HOME_Q, q_end]), True)
    reference = builder.AddSystem(TrajectorySource(move, output_derivative_order=1))
    builder.Connect(plant.get_state_output_port(arm), controller.get_input_port_estimated_state())
    builder.Connect(reference.get_output_port(), controller.get_input_port_desired_state())
    builder.Connect(controller.get_output_port_control(), plant.get_actuation_input_port(arm))
    logger = LogVectorOutput(plant.get_state_output_port(), builder, 0.01)
    diagram = builder.Build()
    simulator = Simulator(diagram)
    root = simulator.get_mutable_context()
    plant.SetPositions(plant.GetMyMutableContextFromRoot(root), arm, UR5E_HOME_Q)
    simulator.AdvanceTo(6.5)  # the 5 s move and 1.5 s of hold (control_plant must outlive this: docs/simulation.md)

    log = logger.FindLog(root)
    x = log.data()
    assert np.all(np.isfinite(x))
    arm_q = [
        plant.get_joint(j).position_start() for j in plant.GetJointIndices(arm) if plant.get_joint(j).num_positions()
    ]
    desired = np.column_stack([move.value(t).ravel() for t in log.sample_times()])
    assert np.abs(x[arm_q] - desired).max() < 0.02  # rad: stable tracking (measured 0.0017 rad; 10x margin)
    curvature = np.abs(model.curvature_readout(plant) @ x)  # at the stations, over the whole run (rad/m)
    root_sag_curvature = LINK.mass_per_length * 9.81 * L**2 / (2 * EI)  # 5.1e-3 rad/m, horizontal
    assert curvature.max() < 10 * root_sag_curvature  # the link never flails (measured peak: its static sag)
    # At rest, the sag relative to {C0} is the self-weight sag for gravity's component across the link: issue 3
    # asks for 1 % of qL⁴/(8EI); the lumped bias is 0 with Gauss–Legendre joints (−1/(2N²) with midpoint ones).
    plant_context = plant.GetMyContextFromRoot(root)
    g_C0 = model.base_frame.CalcRotationMatrixInWorld(plant_context).inverse() @ plant.gravity_field().gravity_vector()
    sag_exact = LINK.mass_per_length * g_C0[1:] * L**4 / (8 * EI)
    sag = model.calc_X_C0Cn(plant_context).translation()[1:]
    assert np.linalg.norm(g_C0[1:]) > 9.7  # the move ends with the link horizontal
    np.testing.assert_allclose(sag, sag_exact, rtol=0, atol=0.01 * np.linalg.norm(sag_exact))  # the 1 %
    # and the lumped model's own bias explains the rest (to 0.1 % of the sag).
    bias = _lumped_sag_bias(model)
    np.testing.assert_allclose(sag, sag_exact * (1 + bias), rtol=0, atol=1e-3 * np.linalg.norm(sag_exact))


def test_probe_contact_properties_are_the_callers() -> None:
    from pydrake.geometry import AddContactMaterial, ProximityProperties
    from pydrake.multibody.plant import CoulombFriction

    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlant(MultibodyPlantConfig(), builder)
    custom = ProximityProperties()
    AddContactMaterial(dissipation=2.0, point_stiffness=3e5, friction=CoulombFriction(0.8, 0.7), properties=custom)
    model = AddFlexibleLink(plant, LINK, num_segments=5, probe_radius=0.015, probe_contact=custom)
    plant.Finalize()
    inspector = scene_graph.model_inspector()
    properties = inspector.GetProximityProperties(model.probe_geometry)
    friction = properties.GetProperty("material", "coulomb_friction")
    assert (friction.static_friction(), friction.dynamic_friction()) == (0.8, 0.7)
    assert properties.GetProperty("material", "point_contact_stiffness") == 3e5
    assert inspector.GetShape(model.probe_geometry).radius() == 0.015
    # The default (None): Coulomb friction 0.5.
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlant(MultibodyPlantConfig(), builder)
    model = AddFlexibleLink(plant, LINK, num_segments=5, probe_radius=0.01)
    plant.Finalize()
    default = scene_graph.model_inspector().GetProximityProperties(model.probe_geometry)
    assert default.GetProperty("material", "coulomb_friction").static_friction() == 0.5


# ------------------------------------------------------------------------------- ball vs revolute nodes
def _both_node_joints(**kw) -> list[tuple[MultibodyPlant, FlexibleLinkModel]]:
    return [_make_link(5, joint_placement="gauss", node_joint=node_joint, **kw) for node_joint in NODE_JOINTS]


def test_ball_nodes_have_the_revolute_chains_statics() -> None:
    """A ball node composes the same three rotations as the revolute chain (x-y-z or z-y-x) and its bushing's
    gimbal springs have the same energy ½ Σ k θ², so the lumped plant's equilibrium is the same function of the
    load. The combined 3-D load with torsion and gravity in a skew direction (large rotations, every channel
    loaded); the only difference left is the fixed-point iteration's tolerance (1e-13 rad per step)."""
    gravity = 9.81 * np.array([0.2, -0.6, -0.77]) / np.linalg.norm([0.2, -0.6, -0.77])
    poses, strains = [], []
    for plant, model in _both_node_joints(gravity_W=gravity):
        context = plant.CreateDefaultContext()
        load = _endpoint_load(model, force=(3.0, 12.0, -9.0), torque=(1.5, 0.5, -0.8))
        SolveLinkStaticEquilibrium(plant, context, model, external_forces=[load])
        poses.append(model.calc_X_C0Cn(context))
        strains.append(model.station_strains(context))
        np.testing.assert_allclose(  # the read-out matrix gives the same strains as the angles
            model.strain_readout(plant) @ plant.GetPositionsAndVelocities(context), strains[-1], rtol=0, atol=1e-15
        )
    deflection = np.linalg.norm(poses[0].translation() - [L, 0, 0])
    assert deflection > 0.02  # 25 mm: a large enough bend for the second-order terms to matter
    assert np.linalg.norm(poses[1].translation() - poses[0].translation()) < 1e-10 * deflection
    assert np.abs(poses[1].rotation().matrix() - poses[0].rotation().matrix()).max() < 1e-11
    np.testing.assert_allclose(strains[1], strains[0], rtol=0, atol=1e-10 * np.abs(strains[0]).max())


def test_ball_nodes_have_the_revolute_chains_vibration() -> None:
    """The same mass and stiffness about the straight link, so the same bending frequencies (to round-off); and,
    released from a tip-load shape, the same free vibration: the gauges' strains over 0.5 s agree to 2e-4 of
    their peak (measured 4.8e-5, ~4x margin). What differs is second order in the node angles (~1 mrad here: the
    ball damps its angular velocity, the chain the angles' rates) and the twist's damping (a ball node's is its
    bending's), which this bending-only release barely excites."""
    frequencies = [_bending_frequencies(model, plant) for plant, model in _both_node_joints()]
    np.testing.assert_allclose(frequencies[1], frequencies[0], rtol=1e-10)
    histories = []
    for plant, model in _both_node_joints():
        builder = DiagramBuilder()
        builder.AddSystem(plant)
        logger = LogVectorOutput(plant.get_state_output_port(), builder, TIME_STEP)
        simulator = Simulator(builder.Build())
        context = plant.GetMyMutableContextFromRoot(simulator.get_mutable_context())
        load = _endpoint_load(model, force=(0.0, 5.0, -3.0))
        SolveLinkStaticEquilibrium(plant, context, model, external_forces=[load])
        simulator.AdvanceTo(0.5)
        histories.append(model.strain_readout(plant) @ logger.FindLog(simulator.get_context()).data())
    peak = np.abs(histories[0]).max()
    assert np.abs(histories[1] - histories[0]).max() < 2e-4 * peak


def test_ball_node_damping_must_be_one_coefficient() -> None:
    plant = MultibodyPlant(TIME_STEP)
    model = AddFlexibleLink(plant, LINK, node_joint="ball")
    with pytest.raises(ValueError, match=r"damping\[0:3\]=\[1\.0, 2\.0, 2\.0\] must be equal"):
        model.set_joint_damping(np.tile([1.0, 2.0, 2.0], model.num_segments))
    with pytest.raises(ValueError, match="node_joint='universal' must be one of"):
        AddFlexibleLink(MultibodyPlant(TIME_STEP), LINK, node_joint="universal")
