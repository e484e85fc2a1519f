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
from flexdrake.systems.serial_chain import serial_chain_from_plant


def _arm_with_link():
    plant = MultibodyPlant(1e-3)
    arm = AddUr5e(plant)
    X_FC0 = Scenario().link.X_FC0.GetDeterministicValue()
    model = AddFlexibleLink(
        plant, FlexibleLinkParams.paper_link(), flange_frame=plant.GetFrameByName("flange", arm), X_FC0=X_FC0
    )
    plant.Finalize()
    return plant, arm, model


def test_the_compiled_truth_pose_is_drakes() -> None:
    plant, arm, model = _arm_with_link()
    frame = model.endpoint_frame
    chain = serial_chain_from_plant(plant, frame)
    assert chain is not None  # the arm's and the link's revolute joints: one serial chain to the tip
    builder = DiagramBuilder()
    builder.AddSystem(plant)
    compiled = builder.AddSystem(FramePoseTruth(plant, frame, chain=chain))
    reference = builder.AddSystem(FramePoseTruth(plant, frame))
    for truth in (compiled, reference):
        builder.Connect(plant.get_body_poses_output_port(), truth.GetInputPort("body_poses"))
    builder.Connect(plant.get_state_output_port(), compiled.GetInputPort("plant_state"))
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    rng = np.random.default_rng(4)
    for _ in range(5):  # the arm anywhere, the link bent by up to 0.05 rad per joint in every direction
        q = rng.uniform(-0.05, 0.05, plant.num_positions())
        plant.SetPositions(plant.GetMyMutableContextFromRoot(context), q)
        plant.SetPositions(plant.GetMyMutableContextFromRoot(context), arm, UR5E_HOME_Q + rng.uniform(-1, 1, 6))
        ours = compiled.GetOutputPort("X_WF_vector").Eval(compiled.GetMyContextFromRoot(context))
        theirs = reference.GetOutputPort("X_WF_vector").Eval(reference.GetMyContextFromRoot(context))
        X = plant.CalcRelativeTransform(plant.GetMyContextFromRoot(context), plant.world_frame(), frame)
        np.testing.assert_allclose(theirs, np.concatenate([X.translation(), X.rotation().matrix().ravel()]), atol=1e-15)
        # Round-off of two products of ~30 joint transforms each (m and dimensionless, ~1 m reach).
        np.testing.assert_allclose(ours, theirs, rtol=0, atol=1e-14)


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
