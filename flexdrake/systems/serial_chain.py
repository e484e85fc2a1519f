"""A `MultibodyPlant`'s serial chain to a frame, as the plain arrays of `flexdrake.core.serial_chain.SerialChain`.

`serial_chain_from_plant(plant, frame)` walks from `frame`'s body to the world through the joints whose child is
each body and reads each joint's fixed frames (`frame_on_parent`, `frame_on_child`), kind and axis; welds are
folded into the fixed poses. It returns None when that path is not a serial chain of revolute, prismatic and weld
joints (a floating base, a ball or universal joint, a planar joint, a body reached only through a reversed joint, a
plant that is not finalised): the callers then use Drake's own kinematics.
"""

from __future__ import annotations

import numpy as np
from pydrake.math import RigidTransform
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import Frame

from flexdrake.core.serial_chain import PRISMATIC, REVOLUTE, SerialChain

__all__ = ["serial_chain_from_plant"]


def serial_chain_from_plant(plant: MultibodyPlant, frame: Frame) -> SerialChain | None:
    """The chain from the world to `frame` of the finalised `plant` (module docstring), or None if it is not a
    serial chain of revolute, prismatic and weld joints."""
    if not plant.is_finalized() or frame.GetParentPlant() is not plant:
        return None
    by_child = {}
    for index in plant.GetJointIndices():
        joint = plant.get_joint(index)
        by_child.setdefault(joint.child_body().index(), []).append(joint)
    world = plant.world_body().index()
    path = []  # from the frame's body down to the world
    body = frame.body().index()
    while body != world:
        joints = by_child.get(body, [])
        if len(joints) != 1:
            return None
        joint = joints[0]
        if joint.type_name() not in ("revolute", "prismatic", "weld"):
            return None
        path.append(joint)
        body = joint.parent_body().index()
        if len(path) > plant.num_bodies():  # a loop: not a tree path
            return None
    fixed, kinds, axes, positions, velocities = [], [], [], [], []
    T = RigidTransform()  # the pose accumulated since the last moving joint's child frame
    for joint in reversed(path):
        X_PJp = joint.frame_on_parent().GetFixedPoseInBodyFrame()
        X_JcC = joint.frame_on_child().GetFixedPoseInBodyFrame().inverse()
        if joint.type_name() == "weld":
            T = T @ X_PJp @ joint.X_FM() @ X_JcC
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
        velocity_index=np.array(velocities, dtype=np.int64),
        num_positions=plant.num_positions(),
        num_velocities=plant.num_velocities(),
    )
