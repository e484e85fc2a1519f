"""A `MultibodyPlant`'s serial chain to a frame, as the plain arrays of `flexdrake.core.serial_chain.SerialChain`.

`serial_chain_from_plant(plant, frame)` walks from `frame`'s body to the world through the joints whose child is
each body and reads each joint's fixed frames (`frame_on_parent`, `frame_on_child`), kind and axis; welds are
folded into the fixed poses. It returns None when that path is not a serial chain of revolute, prismatic and weld
joints (a floating base, a ball or universal joint, a planar joint, a body reached only through a reversed joint, a
plant that is not finalised): the callers then use Drake's own kinematics.

`pose_chain_from_plant(plant, frame)` also accepts `BallRpyJoint`s, each unrolled into three revolute rotations
(R_FM = Rz(yaw) Ry(pitch) Rx(roll), Drake's roll-pitch-yaw): a `SerialChain` with `pose_only` set, for the pose
pass alone (the simulated link's ball nodes; `flexdrake.sim.truth.FramePoseTruth`).

`chain_inertia_from_plant(plant, frame)` reads, for every body that moves, its mass, centre of mass and rotational
inertia (its default spatial inertia) in the child frame of the last moving joint it follows, and each moving
joint's reflected actuator inertia (`flexdrake.core.serial_chain.ChainInertia`, for the compiled gravity and
mass-matrix diagonal); None when some body moves by a joint off the chain (a branch), or the path is not a serial
chain.
"""

from __future__ import annotations

import numpy as np
from pydrake.math import RigidTransform
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import BodyIndex, Frame

from flexdrake.core.serial_chain import PRISMATIC, REVOLUTE, ChainInertia, SerialChain

__all__ = ["chain_inertia_from_plant", "pose_chain_from_plant", "serial_chain_from_plant"]

_RPY_UNROLLED = ((2, (0.0, 0.0, 1.0)), (1, (0.0, 1.0, 0.0)), (0, (1.0, 0.0, 0.0)))
"""A BallRpyJoint's rotation as three revolute ones, parent to child: (its coordinate, the axis): yaw about z,
pitch about y, roll about x."""


_CHAIN_KINDS = ("revolute", "prismatic", "weld")


def _joints_by_child(plant: MultibodyPlant) -> dict:
    by_child = {}
    for index in plant.GetJointIndices():
        joint = plant.get_joint(index)
        by_child.setdefault(joint.child_body().index(), []).append(joint)
    return by_child


def _path_to_world(
    plant: MultibodyPlant, body, by_child: dict, stop_at_moving: bool = False, kinds: tuple = _CHAIN_KINDS
) -> list | None:
    """The joints from `body` down to the world (or to the first moving one, with `stop_at_moving`), or None if
    that is not a path of joints of `kinds` (type names)."""
    world = plant.world_body().index()
    path = []
    while body != world:
        joints = by_child.get(body, [])
        if len(joints) != 1:
            return None
        joint = joints[0]
        if joint.type_name() not in kinds:
            return None
        path.append(joint)
        if stop_at_moving and joint.type_name() != "weld":
            break
        body = joint.parent_body().index()
        if len(path) > plant.num_bodies():  # a loop: not a tree path
            return None
    return path


def serial_chain_from_plant(plant: MultibodyPlant, frame: Frame) -> SerialChain | None:
    """The chain from the world to `frame` of the finalised `plant` (module docstring), or None if it is not a
    serial chain of revolute, prismatic and weld joints."""
    return _chain(plant, frame, pose_only=False)


def pose_chain_from_plant(plant: MultibodyPlant, frame: Frame) -> SerialChain | None:
    """The chain from the world to `frame` for the pose pass alone, `BallRpyJoint`s unrolled (module docstring):
    `serial_chain_from_plant`'s chain where the path has no ball joint, else a `pose_only` one; None if the path
    is not a serial chain of revolute, prismatic, ball (roll-pitch-yaw) and weld joints."""
    return _chain(plant, frame, pose_only=True)


def _chain(plant: MultibodyPlant, frame: Frame, pose_only: bool) -> SerialChain | None:
    if not plant.is_finalized() or frame.GetParentPlant() is not plant:
        return None
    kinds_allowed = (*_CHAIN_KINDS, "ball_rpy") if pose_only else _CHAIN_KINDS
    path = _path_to_world(plant, frame.body().index(), _joints_by_child(plant), kinds=kinds_allowed)
    if path is None:
        return None
    fixed, kinds, axes, positions, velocities = [], [], [], [], []
    T = RigidTransform()  # the pose accumulated since the last moving joint's child frame
    unrolled = False
    for joint in reversed(path):
        X_PJp = joint.frame_on_parent().GetFixedPoseInBodyFrame()
        X_JcC = joint.frame_on_child().GetFixedPoseInBodyFrame().inverse()
        if joint.type_name() == "weld":
            T = T @ X_PJp @ joint.X_FM() @ X_JcC
            continue
        if joint.type_name() == "ball_rpy":
            unrolled = True
            for i, (coordinate, axis) in enumerate(_RPY_UNROLLED):
                fixed.append((T @ X_PJp).GetAsMatrix34() if i == 0 else RigidTransform().GetAsMatrix34())
                kinds.append(REVOLUTE)
                axes.append(np.array(axis))
                positions.append(joint.position_start() + coordinate)  # no velocity: a pose-only chain
            T = X_JcC
            continue
        fixed.append((T @ X_PJp).GetAsMatrix34())
        if joint.type_name() == "revolute":
            kinds.append(REVOLUTE)
            axis = np.asarray(joint.revolute_axis(), dtype=float)
        else:
            kinds.append(PRISMATIC)
            axis = np.asarray(joint.translation_axis(), dtype=float)
        axes.append(axis / np.linalg.norm(axis))
        positions.append(joint.position_start())
        velocities.append(joint.velocity_start())
        T = X_JcC
    fixed.append((T @ frame.GetFixedPoseInBodyFrame()).GetAsMatrix34())
    n = len(kinds)
    return SerialChain(
        fixed=np.array(fixed).reshape(n + 1, 3, 4),
        kinds=np.array(kinds, dtype=np.int64),
        axes=np.array(axes, dtype=float).reshape(n, 3),
        position_index=np.array(positions, dtype=np.int64),
        velocity_index=np.full(n, -1, dtype=np.int64) if unrolled else np.array(velocities, dtype=np.int64),
        num_positions=plant.num_positions(),
        num_velocities=plant.num_velocities(),
        pose_only=unrolled,
    )


def chain_inertia_from_plant(plant: MultibodyPlant, frame: Frame) -> ChainInertia | None:
    """The inertias of the bodies moving with the chain from the world to `frame` (module docstring), in the order
    of `serial_chain_from_plant(plant, frame)`'s moving joints, or None."""
    if serial_chain_from_plant(plant, frame) is None:
        return None
    by_child = _joints_by_child(plant)
    moving = [j for j in reversed(_path_to_world(plant, frame.body().index(), by_child)) if j.type_name() != "weld"]
    order = {int(joint.index()): k for k, joint in enumerate(moving)}
    context = plant.CreateDefaultContext()
    rows = []
    for b in range(1, plant.num_bodies()):  # every body but the world
        body = plant.get_body(BodyIndex(b))
        path = _path_to_world(plant, body.index(), by_child, stop_at_moving=True)
        if path is None:
            return None
        if not path or path[-1].type_name() == "weld":  # fixed to the world: no generalized force, no inertia
            continue
        k = order.get(int(path[-1].index()))
        if k is None:  # moves by a joint off the chain
            return None
        X_JB = path[-1].frame_on_child().CalcPoseInWorld(context).inverse() @ body.EvalPoseInWorld(context)
        M_BBo_B = body.default_spatial_inertia()
        p_BoBcm_B = M_BBo_B.get_com()
        I_Bcm_B = M_BBo_B.Shift(p_BoBcm_B).CalcRotationalInertia().CopyToFullMatrix3()
        R = X_JB.rotation().matrix()
        rows.append((k, M_BBo_B.get_mass(), X_JB @ p_BoBcm_B, R @ I_Bcm_B @ R.T))
    reflected = np.zeros(len(moving))
    for index in plant.GetJointActuatorIndices():
        actuator = plant.get_joint_actuator(index)
        k = order.get(int(actuator.joint().index()))
        if k is not None:
            reflected[k] += actuator.default_reflected_inertia()
    return ChainInertia(
        body_joint=np.array([r[0] for r in rows], dtype=np.int64),
        body_mass=np.array([r[1] for r in rows], dtype=float),
        body_com=np.array([r[2] for r in rows], dtype=float).reshape(-1, 3),
        body_inertia=np.array([r[3] for r in rows], dtype=float).reshape(-1, 3, 3),
        reflected=reflected,
    )
