"""The truth pose of a plant frame: the compiled pose pass on the plant's state against Drake's body poses."""

import numpy as np
import pytest
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.framework import DiagramBuilder

from flexdrake.core.params import FlexibleLinkParams
from flexdrake.sim.models import UR5E_HOME_Q, AddUr5e
from flexdrake.sim.simulated_link import AddFlexibleLink
from flexdrake.sim.truth import FramePoseTruth
from flexdrake.station.scenario import Scenario
from flexdrake.systems.serial_chain import pose_chain_from_plant, serial_chain_from_plant


def _arm_with_link():
    plant = MultibodyPlant(1e-3)
    arm = AddUr5e(plant)
    X_FC0 = Scenario().link.X_FC0.GetDeterministicValue()
    model = AddFlexibleLink(
        plant, FlexibleLinkParams.paper_link(), flange_frame=plant.GetFrameByName("flange", arm), X_FC0=X_FC0
    )
    plant.Finalize()
    return plant, arm, model


def _compiled_and_reference_truths(plant, frame, chain):
    """(diagram, its context, the truth of `frame` by the compiled `chain`, the truth from Drake's body poses): one
    diagram with `plant`."""
    builder = DiagramBuilder()
    builder.AddSystem(plant)
    compiled = builder.AddSystem(FramePoseTruth(plant, frame, chain=chain))
    reference = builder.AddSystem(FramePoseTruth(plant, frame))
    for truth in (compiled, reference):
        builder.Connect(plant.get_body_poses_output_port(), truth.GetInputPort("body_poses"))
    builder.Connect(plant.get_state_output_port(), compiled.GetInputPort("plant_state"))
    diagram = builder.Build()
    return diagram, diagram.CreateDefaultContext(), compiled, reference


def test_the_compiled_truth_pose_is_drakes() -> None:
    plant, arm, model = _arm_with_link()
    frame = model.endpoint_frame
    assert serial_chain_from_plant(plant, frame) is None  # the link's ball nodes: no velocity map of revolutes
    chain = pose_chain_from_plant(plant, frame)
    assert chain is not None and chain.pose_only  # the arm's revolute joints and the link's balls, unrolled
    with pytest.raises(ValueError, match="pose-only chain has no velocity map"):  # no Jacobian from it
        chain.arrays
    _diagram, context, compiled, reference = _compiled_and_reference_truths(plant, frame, chain)
    rng = np.random.default_rng(4)
    for _ in range(5):  # the arm anywhere, the link bent by up to 0.05 rad per coordinate in every direction
        q = rng.uniform(-0.05, 0.05, plant.num_positions())
        plant.SetPositions(plant.GetMyMutableContextFromRoot(context), q)
        plant.SetPositions(plant.GetMyMutableContextFromRoot(context), arm, UR5E_HOME_Q + rng.uniform(-1, 1, 6))
        ours = compiled.GetOutputPort("X_WF_vector").Eval(compiled.GetMyContextFromRoot(context))
        theirs = reference.GetOutputPort("X_WF_vector").Eval(reference.GetMyContextFromRoot(context))
        X = plant.CalcRelativeTransform(plant.GetMyContextFromRoot(context), plant.world_frame(), frame)
        np.testing.assert_allclose(theirs, np.concatenate([X.translation(), X.rotation().matrix().ravel()]), atol=1e-15)
        # Round-off of two products of ~30 joint transforms each (m and dimensionless, ~1 m reach).
        np.testing.assert_allclose(ours, theirs, rtol=0, atol=1e-14)


def test_the_poses_of_logged_positions_are_the_ports() -> None:
    """`pose_vectors` (the truth of logged plant positions, after a run) gives each row the pose the system's
    `X_WF_vector` gives at those positions: bit for bit with the compiled pose pass (the same function on the same
    numbers), to round-off with Drake's kinematics (CalcPoseInWorld against the body pose times the frame's fixed
    pose: 1e-15 on a ~1 m reach). A wrong shape is refused in one line."""
    plant, _arm, model = _arm_with_link()
    frame = model.endpoint_frame
    _diagram, context, compiled, reference = _compiled_and_reference_truths(
        plant, frame, pose_chain_from_plant(plant, frame)
    )
    rng = np.random.default_rng(5)
    rows = rng.uniform(-0.05, 0.05, (4, plant.num_positions()))
    rows[:, :6] += UR5E_HOME_Q + rng.uniform(-1, 1, (4, 6))  # the arm's coordinates come first
    for truth, exact in ((compiled, True), (reference, False)):
        poses = truth.pose_vectors(rows)
        assert poses.shape == (4, 12)
        for q, pose in zip(rows, poses, strict=True):
            plant.SetPositions(plant.GetMyMutableContextFromRoot(context), q)
            port = truth.GetOutputPort("X_WF_vector").Eval(truth.GetMyContextFromRoot(context))
            if exact:
                np.testing.assert_array_equal(pose, port)
            else:
                np.testing.assert_allclose(pose, port, rtol=0, atol=1e-15)
    with pytest.raises(ValueError, match=r"positions of shape \(4, 3\); expected \(k, \d+\)"):
        compiled.pose_vectors(rows[:, :3])


def test_a_chain_of_another_plant_or_frame_is_refused() -> None:
    plant, arm, model = _arm_with_link()
    other = MultibodyPlant(0.0)
    AddUr5e(other)
    other.Finalize()
    chain = serial_chain_from_plant(other, other.GetFrameByName("flange"))
    flange_chain = serial_chain_from_plant(plant, plant.GetFrameByName("flange", arm))  # the right plant, not the tip
    with pytest.raises(ValueError, match=r"^FramePoseTruth: chain of \d+ positions; expected the SerialChain"):
        FramePoseTruth(plant, model.endpoint_frame, chain=flange_chain)
    expected = r"^FramePoseTruth: chain of 6 positions; expected the SerialChain of plant's path to the frame \(\d+ "
    with pytest.raises(ValueError, match=expected + r"positions\)$"):
        FramePoseTruth(plant, model.endpoint_frame, chain=chain)


def test_the_sampled_truth_is_a_hold_at_the_gauge_instants() -> None:
    """`X_WF_sampled_vector` (sampled by the truth's own discrete update) against the compiled pose behind a hold
    of the same period, as a 4 ms logger reads them while the arm moves (the plant steps at 1 ms, the samples
    every 2 ms): the same values bit for bit, from t = 0 on; NaN in a context never initialised."""
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput

    from flexdrake.systems.primitives import InitializedZeroOrderHold

    plant, arm, model = _arm_with_link()
    frame = model.endpoint_frame
    builder = DiagramBuilder()
    builder.AddSystem(plant)
    truth = builder.AddSystem(FramePoseTruth(plant, frame, chain=pose_chain_from_plant(plant, frame),
                                             sample_period=2e-3))  # fmt: skip
    builder.Connect(plant.get_body_poses_output_port(), truth.GetInputPort("body_poses"))
    builder.Connect(plant.get_state_output_port(), truth.GetInputPort("plant_state"))
    torques = builder.AddSystem(ConstantVectorSource([8.0, -20.0, 6.0, 2.0, 1.0, 0.5]))  # the arm falls and turns
    builder.Connect(torques.get_output_port(), plant.get_actuation_input_port(arm))
    hold = builder.AddSystem(InitializedZeroOrderHold(2e-3, 12))
    builder.Connect(truth.GetOutputPort("X_WF_vector"), hold.get_input_port())
    logs = [LogVectorOutput(port, builder, 4e-3) for port in (truth.GetOutputPort("X_WF_sampled_vector"),
                                                              hold.get_output_port())]  # fmt: skip
    diagram = builder.Build()
    fresh = truth.GetMyContextFromRoot(diagram.CreateDefaultContext())
    assert np.all(np.isnan(truth.GetOutputPort("X_WF_sampled_vector").Eval(fresh)))
    simulator = Simulator(diagram)
    plant.SetPositions(plant.GetMyMutableContextFromRoot(simulator.get_mutable_context()), arm, UR5E_HOME_Q)
    simulator.AdvanceTo(0.1)
    sampled, held = (log.FindLog(simulator.get_context()).data() for log in logs)
    assert sampled.shape == (12, 26) and np.ptp(sampled[2]) > 1e-3  # every log instant; the tip really moves
    np.testing.assert_array_equal(sampled, held)


def test_a_sample_period_needs_a_chain_and_a_positive_period() -> None:
    plant, _, model = _arm_with_link()
    with pytest.raises(ValueError, match=r"^FramePoseTruth: sample_period=0.002; expected a period > 0 \(s\), with a"):
        FramePoseTruth(plant, model.endpoint_frame, sample_period=0.002)
    chain = pose_chain_from_plant(plant, model.endpoint_frame)
    with pytest.raises(ValueError, match=r"sample_period=0.0; expected a period > 0"):
        FramePoseTruth(plant, model.endpoint_frame, chain=chain, sample_period=0.0)


def test_the_probe_contact_truth_needs_one_collision_geometry_on_the_link():
    """`ProbeContactTruth.for_link` recovers the probe's force only where every contact on the link acts on the
    probe: None for a link without collision geometry or with a second one (on another segment); the probe alone
    gives a truth, for ball and revolute nodes alike."""
    from pydrake.geometry import ProximityProperties, Sphere
    from pydrake.math import RigidTransform
    from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlantConfig

    from flexdrake.sim.truth import ProbeContactTruth

    def link_plant(probe: bool, extra: bool, node_joint: str = "ball"):
        builder = DiagramBuilder()
        plant, _ = AddMultibodyPlant(MultibodyPlantConfig(time_step=1e-3), builder)
        model = AddFlexibleLink(
            plant, FlexibleLinkParams.paper_link(), probe_radius=0.01 if probe else None, node_joint=node_joint
        )
        if extra:
            plant.RegisterCollisionGeometry(
                model.bodies[2], RigidTransform(), Sphere(0.02), "bump", ProximityProperties()
            )
        plant.Finalize()
        return plant, model

    for probe, extra, expected in ((False, False, False), (True, True, False), (True, False, True)):
        plant, model = link_plant(probe, extra)
        assert (ProbeContactTruth.for_link(plant, model.model_instance) is not None) == expected
    plant, model = link_plant(True, False, "revolute")
    truth = ProbeContactTruth.for_link(plant, model.model_instance)
    assert truth is not None
    f_W, contact = truth.forces(np.zeros((2, plant.num_positions())), np.zeros((2, plant.num_velocities())))
    assert not f_W.any() and not contact.any()  # no generalized contact force: no contact
