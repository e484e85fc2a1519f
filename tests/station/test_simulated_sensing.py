"""The whole sensing chain in a simulated diagram: UR5e + 20-segment flexible link + gauges → estimator → endpoint.

The scene is the paper's static test on a robot: the arm holds the link horizontal with {C0}'s y axis up (gravity
along −y of {C0}), the paper's fixture with 1.357 kg hangs from the endpoint, the link starts in its exact static
equilibrium (`SolveLinkStaticEquilibrium`) and the arm's joints are locked, so the plant is at rest. Truth: the
plant's endpoint frame, and the fixture's weight (checked against the plant's reaction force at the fixture weld).
"""

from __future__ import annotations

import copy
import dataclasses as dc
import math

import numpy as np
import pytest
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.math import SpatialForce
from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlant, MultibodyPlantConfig
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import Context, DiagramBuilder

from flexdrake.core import paper
from flexdrake.core.estimator_config import EstimatorConfig
from flexdrake.core.params import FlexibleLinkParams
from flexdrake.sim.models import UR5E_HOME_Q, AddUr5e
from flexdrake.sim.simulated_link import (
    AddFlexibleLink,
    AddPaperLoadFixture,
    FlexibleLinkModel,
    PaperLoadFixture,
    SolveLinkStaticEquilibrium,
)
from flexdrake.sim.strain_gauges import ChannelFault, GaugeNoiseConfig
from flexdrake.station.simulated_sensing import AddSimulatedFlexibleLinkSensing, SimulatedFlexibleLinkSensing
from flexdrake.systems.sensing import FlexibleLinkSensing

# Home with wrist_1 = 0: the flange's z axis is horizontal (+x of the world) and its y axis points up.
Q_HORIZONTAL = np.array(UR5E_HOME_Q)
Q_HORIZONTAL[3] = 0.0
# The link continues the flange's axis (x_C0 = z_F) with y_C0 = y_F (up).
X_FC0 = RigidTransform(RotationMatrix.MakeYRotation(-math.pi / 2.0))
SIM_TIME = 0.005  # s: a few gauge samples after initialisation (the plant is at rest)


@dc.dataclass
class Scene:
    """A built and simulated scene, kept alive together (the endpoint owns a control-plant context)."""

    plant: MultibodyPlant
    control_plant: MultibodyPlant
    link_model: FlexibleLinkModel
    fixture: PaperLoadFixture
    sim: SimulatedFlexibleLinkSensing
    sensing: FlexibleLinkSensing
    simulator: Simulator

    def context(self, system) -> Context:
        return system.GetMyContextFromRoot(self.simulator.get_context())

    def output(self, system, name: str):
        """A copy of the output's value (`Eval` of an abstract port returns the cached object itself, which a
        later evaluation overwrites in place)."""
        return copy.deepcopy(system.GetOutputPort(name).Eval(self.context(system)))

    def strains(self) -> np.ndarray:
        """The gauge readings (`SimulatedFlexibleLinkSensing.strains`: the gauges' own, or the fused sensor's)."""
        return self.sim.strains.Eval(self.context(self.sim.strains.get_system())).copy()


def build_static_scene(
    *, selfweight: str = "model", noise: GaugeNoiseConfig | None = None, sim_time: float = SIM_TIME, fused=False
) -> Scene:
    """Arm + link + paper fixture + sensing (with both baselines), at rest in static equilibrium, simulated."""
    link = FlexibleLinkParams.paper_link()
    builder = DiagramBuilder()
    plant, _ = AddMultibodyPlant(MultibodyPlantConfig(time_step=1e-3, discrete_contact_approximation="lagged"), builder)
    arm = AddUr5e(plant)
    link_model = AddFlexibleLink(plant, link, flange_frame=plant.GetFrameByName("flange", arm), X_FC0=X_FC0)
    fixture = AddPaperLoadFixture(plant, link_model, paper.PAPER_MASSES[0])
    plant.Finalize()
    control_plant = MultibodyPlant(0.0)
    AddUr5e(control_plant)
    control_plant.Finalize()
    sim = AddSimulatedFlexibleLinkSensing(
        builder=builder,
        plant=plant,
        control_plant=control_plant,
        link_model=link_model,
        flange_frame=plant.GetFrameByName("flange", arm),
        gauges=noise,
        estimator=EstimatorConfig(selfweight=selfweight, axial_force_prior=None),  # plain LS: truth to 0.05 N
        add_baselines=True,
        subtract_link_weight=True,
        fused=fused,
    )
    simulator = Simulator(builder.Build())
    plant_context = plant.GetMyMutableContextFromRoot(simulator.get_mutable_context())
    plant.SetPositions(plant_context, arm, Q_HORIZONTAL)
    for index in plant.GetJointIndices(arm):
        if plant.get_joint(index).num_positions() > 0:
            plant.get_joint(index).Lock(plant_context)
    SolveLinkStaticEquilibrium(plant, plant_context, link_model)
    simulator.Initialize()
    simulator.AdvanceTo(sim_time)
    return Scene(plant, control_plant, link_model, fixture, sim, sim.sensing, simulator)


@pytest.fixture(scope="module")
def scene() -> Scene:
    return build_static_scene()


def _plant_context(scene: Scene) -> Context:
    return scene.context(scene.plant)


def _true_X_WCn(scene: Scene) -> RigidTransform:
    return scene.link_model.endpoint_frame.CalcPoseInWorld(_plant_context(scene))


def _true_F_Cno_W(scene: Scene) -> np.ndarray:
    """The fixture's load on the link at the endpoint, [torque; force] in the world: its weight m g acting at the
    hanging point B (the link is at rest)."""
    X_WCn = _true_X_WCn(scene)
    f_W = scene.fixture.mass * scene.plant.gravity_field().gravity_vector()
    p_CnoB_W = X_WCn.rotation() @ scene.fixture.p_CnoB_Cn
    return np.concatenate([np.cross(p_CnoB_W, f_W), f_W])


def _in_C0(scene: Scene, F_W: np.ndarray) -> np.ndarray:
    """F_W re-expressed in {C0}, with the plant's own base frame (truth, not the endpoint system's X_WC0)."""
    R_C0W = scene.link_model.base_frame.CalcRotationMatrixInWorld(_plant_context(scene)).inverse().matrix()
    return np.concatenate([R_C0W @ F_W[:3], R_C0W @ F_W[3:]])


def _vector(F: SpatialForce) -> np.ndarray:
    return np.concatenate([F.rotational(), F.translational()])


def test_scene_holds_link_horizontal_with_y_up(scene: Scene) -> None:
    R_WC0 = scene.output(scene.sensing.endpoint, "X_WC0").rotation().matrix()
    np.testing.assert_allclose(R_WC0[:, 1], [0.0, 0.0, 1.0], atol=1e-12)  # y_C0 up: gravity along −y_C0
    np.testing.assert_allclose(R_WC0[2, 0], 0.0, atol=1e-12)  # x_C0 horizontal
    g_C0 = scene.output(scene.sensing.endpoint, "gravity_C0")
    np.testing.assert_allclose(g_C0, [0.0, -9.81, 0.0], atol=1e-12)
    # At rest: the endpoint has not moved since the equilibrium was set (to round-off of the discrete step).
    assert np.max(np.abs(scene.plant.GetVelocities(_plant_context(scene)))) < 1e-9


def test_truth_matches_plant_reaction_at_fixture(scene: Scene) -> None:
    """The hand-computed true wrench equals −(reaction on the fixture's bar at Cn), validating the truth itself."""
    plant, fixture = scene.plant, scene.fixture
    (weld,) = [
        plant.get_joint(j)
        for j in plant.GetJointIndices(fixture.model_instance)
        if plant.get_joint(j).child_body().index() == fixture.bar_body.index()
    ]
    F_bar_Cn = plant.get_reaction_forces_output_port().Eval(_plant_context(scene))[weld.index()]
    R_WCn = _true_X_WCn(scene).rotation()
    F_link_W = -_vector(F_bar_Cn.Rotate(R_WCn))  # Newton's third law, same point Cno
    np.testing.assert_allclose(F_link_W, _true_F_Cno_W(scene), atol=1e-9)  # N, N·m: round-off of the solve


def test_estimated_endpoint_pose_matches_plant(scene: Scene) -> None:
    assert scene.output(scene.sensing.estimator, "valid")[0] == 1.0
    X_est = scene.output(scene.sensing.endpoint, "X_WCn")
    X_true = _true_X_WCn(scene)
    position_error = np.linalg.norm(X_est.translation() - X_true.translation())
    angle_error = math.degrees(X_est.rotation().InvertAndCompose(X_true.rotation()).ToAngleAxis().angle())
    assert position_error < 0.05e-3, f"{position_error * 1e3:.4f} mm"  # issue 4: 0.05 mm (measured 0.024 mm)
    assert angle_error < 0.01, f"{angle_error:.5f} deg"  # issue 4: 0.01° (measured 0.0003°)


def test_estimated_endpoint_wrench_matches_applied_load(scene: Scene) -> None:
    F_est = _in_C0(scene, _vector(scene.output(scene.sensing.endpoint, "F_Cno_W")))
    F_true = _in_C0(scene, _true_F_Cno_W(scene))
    # The estimator's own {C0} output says the same as the world output re-expressed.
    np.testing.assert_allclose(_vector(scene.output(scene.sensing.estimator, "F_Cno_C0")), F_est, atol=1e-12)
    for index, label in ((4, "F_y"), (0, "M_x"), (2, "M_z")):  # [M_x, M_y, M_z, F_x, F_y, F_z] in {C0}
        relative = abs(F_est[index] - F_true[index]) / abs(F_true[index])
        assert relative < 0.005, f"{label}: {F_est[index]:.5f} vs {F_true[index]:.5f}"  # issue 4: 0.5 %
    # In world components directly (no frame change on either side): the weight's force and its moment about Cn,
    # to 0.5 % of their magnitudes (the gauges are noise-free here, so the poorly observed axial force carries no
    # amplified noise into the world components).
    F_est_W = _vector(scene.output(scene.sensing.endpoint, "F_Cno_W"))
    F_true_W = _true_F_Cno_W(scene)
    np.testing.assert_allclose(F_est_W[3:], F_true_W[3:], rtol=0, atol=0.005 * np.linalg.norm(F_true_W[3:]))
    np.testing.assert_allclose(F_est_W[:3], F_true_W[:3], rtol=0, atol=0.005 * np.linalg.norm(F_true_W[:3]))


def test_rigid_baseline_misses_the_whole_deflection(scene: Scene) -> None:
    X_rigid = scene.output(scene.sim.rigid_baseline, "X_WCn")
    X_true = _true_X_WCn(scene)
    rigid_error = np.linalg.norm(X_rigid.translation() - X_true.translation())
    deflection = np.linalg.norm(
        scene.link_model.calc_X_C0Cn(_plant_context(scene)).translation() - [scene.link_model.link.length, 0, 0]
    )
    assert deflection > 0.02  # m: the paper's load bends the 1.4 m tube by ~27 mm
    np.testing.assert_allclose(rigid_error, deflection, rtol=1e-9)  # the baseline's error is the deflection
    estimate_error = np.linalg.norm(scene.output(scene.sensing.endpoint, "X_WCn").translation() - X_true.translation())
    assert rigid_error > 500 * estimate_error


def test_wrist_baseline_sees_the_load_through_rigid_geometry(scene: Scene) -> None:
    F_wrist = _in_C0(scene, _vector(scene.output(scene.sim.wrist_baseline, "F_Cno_W")))
    F_true = _in_C0(scene, _true_F_Cno_W(scene))
    F_est = _in_C0(scene, _vector(scene.output(scene.sensing.endpoint, "F_Cno_W")))
    # With the link's static weight removed, the force is exact at rest (the reaction balances both weights) ...
    np.testing.assert_allclose(F_wrist[3:], F_true[3:], atol=1e-8)
    # ... but the moment is taken about the straight link's tip, not the deflected endpoint: worse than the
    # strain-gauge estimate on M_x and M_z.
    for index in (0, 2):
        assert abs(F_wrist[index] - F_true[index]) > abs(F_est[index] - F_true[index])


def test_selfweight_none_attributes_the_link_weight_to_the_endpoint() -> None:
    """Without the self-weight model, the link's own weight (1.43 kg, half of it felt at the tip) biases F_y."""
    scene = build_static_scene(selfweight="none", sim_time=0.002)
    F_est = _in_C0(scene, _vector(scene.output(scene.sensing.endpoint, "F_Cno_W")))
    F_true = _in_C0(scene, _true_F_Cno_W(scene))
    link = scene.link_model.link
    # Statically equivalent: a uniform load q g over L, seen from the fit, looks like ~ a tip force of ~q g L/2.
    assert abs(F_est[4] - F_true[4]) > 0.2 * link.mass * 9.81
    # The pose does not depend on the self-weight mode.
    X_true = _true_X_WCn(scene)
    assert np.linalg.norm(scene.output(scene.sensing.endpoint, "X_WCn").translation() - X_true.translation()) < 5e-5


@pytest.mark.parametrize("fused", [False, True], ids=["separate", "fused"])
def test_dead_gauges_refit_then_invalidate_and_hold(fused: bool) -> None:
    """One dead station: re-fit on three, still valid and accurate. Two dead: valid = 0 and the last valid estimate
    is held (never NaN). Alike with the gauges' faults applied in the fused sensor's update."""
    one_dead = GaugeNoiseConfig(dead_channels=[ChannelFault(channel=4, start_time=0.0)])
    scene = build_static_scene(noise=one_dead, sim_time=0.002, fused=fused)
    assert np.isnan(scene.strains()[4]) and np.isfinite(np.delete(scene.strains(), 4)).all()
    assert scene.output(scene.sensing.estimator, "valid")[0] == 1.0
    error = np.linalg.norm(
        scene.output(scene.sensing.endpoint, "X_WCn").translation() - _true_X_WCn(scene).translation()
    )
    assert error < 0.1e-3  # m: three stations fit the quadratic curvature of tip load + self-weight

    two_dead = GaugeNoiseConfig(
        dead_channels=[ChannelFault(channel=1, start_time=0.0025), ChannelFault(channel=7, start_time=0.0025)]
    )
    scene = build_static_scene(noise=two_dead, sim_time=0.002, fused=fused)
    X_before = scene.output(scene.sensing.endpoint, "X_WCn")
    F_before = _vector(scene.output(scene.sensing.endpoint, "F_Cno_W"))
    J_before = scene.output(scene.sensing.endpoint, "J_WCn")
    assert scene.output(scene.sensing.estimator, "valid")[0] == 1.0
    scene.simulator.AdvanceTo(0.006)
    assert np.isnan(scene.strains()[[1, 7]]).all()
    assert scene.output(scene.sensing.estimator, "valid")[0] == 0.0
    X_held = scene.output(scene.sensing.endpoint, "X_WCn")
    F_held = _vector(scene.output(scene.sensing.endpoint, "F_Cno_W"))
    J_held = scene.output(scene.sensing.endpoint, "J_WCn")
    assert np.all(np.isfinite(X_held.GetAsMatrix4())) and np.all(np.isfinite(F_held)) and np.all(np.isfinite(J_held))
    np.testing.assert_allclose(X_held.GetAsMatrix4(), X_before.GetAsMatrix4(), atol=1e-15)  # held, unchanged
    np.testing.assert_allclose(F_held, F_before, atol=1e-12)
    np.testing.assert_allclose(J_held, J_before, atol=1e-12)  # the held deflection's Jacobian (the arm is locked)


@pytest.mark.parametrize("fused", [False, True], ids=["separate", "fused"])
def test_over_range_readings_are_dropped_not_believed(fused: bool) -> None:
    """A saturated bridge reads exactly full scale: the estimator, told the gauges' full scale, drops that station
    like a dead one. (Taken at face value, a 200 µε full scale gave a 12.7 mm position error with valid = 1.)"""
    # Station 0's ε_z is −477 µε and every station's torsion −258 µε (printed by the scene's strains_true).
    one_over = build_static_scene(noise=GaugeNoiseConfig(saturation_limit=4e-4), sim_time=0.002, fused=fused)
    strains = one_over.strains()
    assert np.sum(np.abs(strains) >= 4e-4) == 1 and strains[2] == -4e-4  # clipped at full scale, exactly
    assert one_over.output(one_over.sensing.estimator, "valid")[0] == 1.0  # re-fit on the other three stations
    error = np.linalg.norm(
        one_over.output(one_over.sensing.endpoint, "X_WCn").translation() - _true_X_WCn(one_over).translation()
    )
    assert error < 0.1e-3  # m: as with one dead station (test_dead_gauges_refit_then_invalidate_and_hold)
    all_over = build_static_scene(noise=GaugeNoiseConfig(saturation_limit=2e-4), sim_time=0.002, fused=fused)
    assert all_over.output(all_over.sensing.estimator, "valid")[0] == 0.0  # every torsion channel clipped
    X = all_over.output(all_over.sensing.endpoint, "X_WCn")
    assert np.all(np.isfinite(X.GetAsMatrix4()))  # held (here: the undeformed link), flagged, never NaN


def test_sensing_systems_ports(scene: Scene) -> None:
    sim, sensing = scene.sim, scene.sensing
    n_e = scene.link_model.link.num_stations
    nq = scene.control_plant.num_positions()
    assert sim.gauges.GetOutputPort("strains").size() == 3 * n_e
    assert [sensing.estimator.get_input_port(i).get_name() for i in range(sensing.estimator.num_input_ports())] == [
        "strains",
        "gravity_C0",
    ]
    assert sensing.endpoint.GetInputPort("arm_position").size() == nq
    assert sim.arm_position.get_output_port(0).size() == nq
    np.testing.assert_allclose(sensing.X_FC0.GetAsMatrix4(), X_FC0.GetAsMatrix4(), atol=1e-15)
    assert sensing.estimator.get_name() == "flexible_link_estimator"
    assert sensing.endpoint.get_name() == "flexible_link_endpoint"
    assert sensing.gravity_C0_port().get_system() is sensing.gravity_hold


def test_add_sensing_rejects_mismatched_plants() -> None:
    link = FlexibleLinkParams.paper_link()

    def make(flange_name: str, control_arm: bool) -> None:
        builder = DiagramBuilder()
        plant, _ = AddMultibodyPlant(MultibodyPlantConfig(time_step=1e-3), builder)
        arm = AddUr5e(plant)
        model = AddFlexibleLink(plant, link, flange_frame=plant.GetFrameByName("flange", arm), X_FC0=X_FC0)
        plant.Finalize()
        control_plant = MultibodyPlant(0.0)
        if control_arm:
            AddUr5e(control_plant)
        control_plant.Finalize()
        AddSimulatedFlexibleLinkSensing(
            builder=builder,
            plant=plant,
            control_plant=control_plant,
            link_model=model,
            flange_frame=plant.GetFrameByName(flange_name, arm),
        )

    # The link is welded to the flange, not to the forearm: without X_FC0 the pose cannot be inferred.
    with pytest.raises(ValueError, match=r"welded to .*flange.*not fixed to .*forearm_link.*pass X_FC0"):
        make("forearm_link", True)
    with pytest.raises(ValueError, match="flange_frame='flange' is not a frame of control_plant"):
        make("flange", False)
