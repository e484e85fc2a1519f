"""`core.serial_chain` (the compiled forward kinematics and flange Jacobian) equals Drake's own kinematics
(`CalcRelativeTransform`, `CalcJacobianSpatialVelocity`) on the shipped UR5e and on a chain with prismatic joints,
offset joint frames, welds and an off-path branch; `systems.serial_chain_from_plant` refuses what is not a serial
chain."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import (
    BallRpyJoint,
    FixedOffsetFrame,
    JacobianWrtVariable,
    PrismaticJoint,
    RevoluteJoint,
    RotationalInertia,
    SpatialInertia,
    UnitInertia,
    WeldJoint,
)

from flexdrake.systems.serial_chain import chain_inertia_from_plant, serial_chain_from_plant

# Both sides compose the same few transforms in double precision (|q| ≤ 2π, lengths ≤ 1 m): a few ulps of 1.
TOLERANCE = 1e-12


def _pose(rng: np.random.Generator) -> RigidTransform:
    return RigidTransform(RollPitchYaw(rng.uniform(-np.pi, np.pi, 3)), rng.uniform(-0.5, 0.5, 3))


def _mixed_chain(branch: str = "revolute"):
    """world ─weld(offset)─ b0 ─revolute─ b1 ─prismatic─ b2 ─weld─ b3 ─revolute─ b4 ─prismatic─ b5, plus a branch
    world ─revolute─ branch_body (its velocity is off the path; or, with `branch` "weld", a body welded to b3 off
    the path), joint frames at random offsets in both bodies, random axes, random masses, centres of mass and
    inertias; the target an offset frame on b5."""
    rng = np.random.default_rng(7)
    plant = MultibodyPlant(0.0)

    def inertia():  # a box of random size and mass about a random centre of mass, turned at random
        m, (a, b, c) = rng.uniform(0.5, 3.0), rng.uniform(0.05, 0.4, 3)
        I_box = RotationalInertia(m * (b * b + c * c) / 12, m * (a * a + c * c) / 12, m * (a * a + b * b) / 12)
        return SpatialInertia.MakeFromCentralInertia(
            m, rng.uniform(-0.2, 0.2, 3), I_box.ReExpress(_pose(rng).rotation())
        )

    branch_body = plant.AddRigidBody("branch_body", inertia())
    bodies = [plant.AddRigidBody(f"b{k}", inertia()) for k in range(6)]
    if branch == "revolute":
        plant.AddJoint(RevoluteJoint("branch", plant.world_frame(), branch_body.body_frame(), [0.0, 0.0, 1.0]))
    else:
        plant.AddJoint(WeldJoint("branch", bodies[3].body_frame(), branch_body.body_frame(), _pose(rng)))
    kinds = ["weld", "revolute", "prismatic", "weld", "revolute", "prismatic"]
    parent = plant.world_body()
    for k, (body, kind) in enumerate(zip(bodies, kinds, strict=True)):
        frame_p = plant.AddFrame(FixedOffsetFrame(f"p{k}", parent.body_frame(), _pose(rng)))
        frame_c = plant.AddFrame(FixedOffsetFrame(f"c{k}", body.body_frame(), _pose(rng)))
        axis = rng.normal(size=3)
        if kind == "weld":
            plant.AddJoint(WeldJoint(f"j{k}", frame_p, frame_c, _pose(rng)))
        elif kind == "revolute":
            plant.AddJoint(RevoluteJoint(f"j{k}", frame_p, frame_c, axis))
        else:
            plant.AddJoint(PrismaticJoint(f"j{k}", frame_p, frame_c, axis))
        parent = body
    target = plant.AddFrame(FixedOffsetFrame("target", bodies[-1].body_frame(), _pose(rng)))
    plant.Finalize()
    return plant, target


def _check(plant, frame, q):
    chain = serial_chain_from_plant(plant, frame)
    assert chain is not None
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, q)
    X_WF, J_F = chain.kinematics(q)
    X = plant.CalcRelativeTransform(context, plant.world_frame(), frame).GetAsMatrix34()
    J = plant.CalcJacobianSpatialVelocity(
        context, JacobianWrtVariable.kV, frame, np.zeros(3), plant.world_frame(), plant.world_frame()
    )
    np.testing.assert_allclose(X_WF, X, rtol=0, atol=TOLERANCE)
    np.testing.assert_allclose(J_F, J, rtol=0, atol=TOLERANCE)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.floats(-2 * np.pi, 2 * np.pi), min_size=6, max_size=6))
def test_the_ur5e_flange_equals_drakes_kinematics(ur5e, q):
    _check(ur5e, ur5e.GetFrameByName("flange"), np.array(q))


_MIXED = _mixed_chain()


@settings(max_examples=60, deadline=None)
@given(st.lists(st.floats(-2 * np.pi, 2 * np.pi), min_size=5, max_size=5))
def test_a_chain_with_prismatic_joints_welds_and_a_branch_equals_drakes_kinematics(q):
    plant, target = _MIXED
    q = np.array(q)
    q[[2, 4]] *= 0.1  # the prismatic joints: ±0.6 m
    _check(plant, target, q)
    chain = serial_chain_from_plant(plant, target)
    assert chain.kinds.size == 4  # the welds are folded into the fixed poses
    assert not np.any(chain.kinematics(q)[1][:, plant.GetJointByName("branch").velocity_start()])


def _check_motion(plant, frame, q, v, vdot, p_FP):
    """`point_motion` against Drake's J · v and J · v̇ + bias acceleration of the point P fixed to `frame`."""
    chain = serial_chain_from_plant(plant, frame)
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, q)
    plant.SetVelocities(context, v)
    world = plant.world_frame()
    J = plant.CalcJacobianSpatialVelocity(context, JacobianWrtVariable.kV, frame, p_FP, world, world)
    bias = plant.CalcBiasSpatialAcceleration(context, JacobianWrtVariable.kV, frame, p_FP, world, world).get_coeffs()
    V, A = J @ v, J @ vdot + bias  # [ω; v], [α; a] of P
    X_WF, omega, alpha, v_P, a_P = chain.motion(q, v, vdot, p_FP)
    np.testing.assert_allclose(X_WF, plant.CalcRelativeTransform(context, world, frame).GetAsMatrix34(), atol=TOLERANCE)
    # Velocities ≤ 3 rad/s, accelerations ≤ 20 rad/s², lengths ≤ 2 m: terms up to ~100 m/s², summed in another order.
    np.testing.assert_allclose(np.concatenate([omega, v_P]), V, rtol=0, atol=1e-11)
    np.testing.assert_allclose(np.concatenate([alpha, a_P]), A, rtol=0, atol=1e-10)


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_the_motion_of_a_point_on_the_flange_equals_drakes_bias_acceleration_and_jacobian(ur5e, seed):
    rng = np.random.default_rng(seed)
    q, v, vdot = rng.uniform(-np.pi, np.pi, 6), rng.uniform(-3, 3, 6), rng.uniform(-20, 20, 6)
    _check_motion(ur5e, ur5e.GetFrameByName("flange"), q, v, vdot, rng.uniform(-0.5, 0.5, 3))


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_the_motion_through_prismatic_joints_and_welds_equals_drakes(seed):
    plant, target = _MIXED
    rng = np.random.default_rng(seed)
    q = rng.uniform(-np.pi, np.pi, 5)
    q[[2, 4]] *= 0.1  # the prismatic joints: ±0.3 m
    v, vdot = rng.uniform(-3, 3, 5), rng.uniform(-20, 20, 5)
    _check_motion(plant, target, q, v, vdot, rng.uniform(-0.5, 0.5, 3))


def test_what_is_not_a_serial_chain_is_refused(ur5e):
    inertia = SpatialInertia(1.0, np.zeros(3), UnitInertia.SolidSphere(0.1))
    floating = MultibodyPlant(0.0)
    body = floating.AddRigidBody("free", inertia)
    floating.Finalize()
    assert serial_chain_from_plant(floating, body.body_frame()) is None  # a floating base
    ball = MultibodyPlant(0.0)
    body = ball.AddRigidBody("ball", inertia)
    ball.AddJoint(BallRpyJoint("ball", ball.world_frame(), body.body_frame()))
    ball.Finalize()
    assert serial_chain_from_plant(ball, body.body_frame()) is None
    assert serial_chain_from_plant(ball, ur5e.GetFrameByName("flange")) is None  # another plant's frame


def test_the_chain_refuses_bad_arrays(ur5e):
    chain = serial_chain_from_plant(ur5e, ur5e.GetFrameByName("flange"))
    with pytest.raises(ValueError, match=r"q has shape \(5,\); expected \(6,\)"):
        chain.kinematics(np.zeros(5))


def _check_inertia(plant, frame, q):
    """The compiled gravity forces and mass-matrix diagonal against Drake's."""
    chain, inertia = serial_chain_from_plant(plant, frame), chain_inertia_from_plant(plant, frame)
    assert inertia is not None
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, q)
    tau_g, diagonal = chain.gravity_and_mass_diagonal(q, inertia, plant.gravity_field().gravity_vector())
    # Sums of a few bodies' m g · (â × r) (≤ 10 kg, 9.81 m/s², ≤ 1 m): round-off ~1e-14 N·m; M_jj likewise.
    np.testing.assert_allclose(tau_g, plant.CalcGravityGeneralizedForces(context), rtol=0, atol=1e-12)
    np.testing.assert_allclose(diagonal, plant.CalcMassMatrix(context).diagonal(), rtol=0, atol=1e-12)


@settings(max_examples=40, deadline=None)
@given(st.lists(st.floats(-2 * np.pi, 2 * np.pi), min_size=6, max_size=6))
def test_the_ur5e_gravity_forces_and_mass_diagonal_equal_drakes(ur5e, q):
    """The shipped UR5e, its actuators' reflected inertias included."""
    assert np.any(chain_inertia_from_plant(ur5e, ur5e.GetFrameByName("flange")).reflected > 0)
    _check_inertia(ur5e, ur5e.GetFrameByName("flange"), np.array(q))


@settings(max_examples=40, deadline=None)
@given(st.lists(st.floats(-2 * np.pi, 2 * np.pi), min_size=4, max_size=4))
def test_gravity_and_mass_through_prismatic_joints_welds_and_a_welded_branch_equal_drakes(q):
    plant, target = _mixed_chain(branch="weld")
    _check_inertia(plant, target, np.array(q))


def test_no_compiled_inertia_when_a_body_moves_off_the_chain():
    plant, target = _mixed_chain()  # the revolute branch: its body's gravity is not the chain's
    assert serial_chain_from_plant(plant, target) is not None and chain_inertia_from_plant(plant, target) is None
