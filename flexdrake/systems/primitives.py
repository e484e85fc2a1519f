"""Small Drake building blocks shared by the simulated gauges and the sensing systems.

- `InitializedZeroOrderHold`: a zero-order hold that also samples at initialisation (Drake's holds start at zero
  until their first sample). Built from C++ primitives, so it costs no Python per step: a Python leaf runs once,
  at initialisation.
- `PoseToVector`, `SpatialForceToVector`: abstract-to-vector converters for logging.
- `xyz_rpy_from_pose_vectors`, `pose_logs_as_xyz_rpy`: logged [p; R row-major] rows (the fused sensor's `*_vector`
  ports, logged without a converter) to `PoseToVector`'s [x, y, z, roll, pitch, yaw], after the run.
"""

from __future__ import annotations

import numpy as np
from pydrake.common.value import Value
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix
from pydrake.multibody.math import SpatialForce
from pydrake.systems.framework import BasicVector, Context, Diagram, DiagramBuilder, LeafSystem, State
from pydrake.systems.primitives import Adder, PassThrough, ZeroOrderHold

__all__ = [
    "InitializedZeroOrderHold",
    "PoseToVector",
    "SpatialForceToVector",
    "pose_logs_as_xyz_rpy",
    "xyz_rpy_from_pose_vectors",
]


class _InitialOffset(LeafSystem):
    """Set once, at initialisation, to a = (u − h) − c, from the input u and the holds h (of u) and c (of −a).

    An unrestricted update: Drake applies the initialisation unrestricted updates before the discrete ones, so a
    system that samples the hold's output in its own initialisation (discrete) update sees y = u already."""

    def __init__(self, size: int) -> None:
        super().__init__()
        self._u = self.DeclareVectorInputPort("u", size)
        self._held = self.DeclareVectorInputPort("held", size)
        self._offset_held = self.DeclareVectorInputPort("offset_held", size)
        self._offset = self.DeclareDiscreteState(size)
        self._negated = self.DeclareDiscreteState(size)
        self.DeclareStateOutputPort("offset", self._offset)
        self.DeclareStateOutputPort("negated_offset", self._negated)
        self.DeclareInitializationUnrestrictedUpdateEvent(self._latch)

    def _latch(self, context: Context, state: State) -> None:
        offset = (self._u.Eval(context) - self._held.Eval(context)) - self._offset_held.Eval(context)
        state.get_mutable_discrete_state(self._offset).SetFromVector(offset)
        state.get_mutable_discrete_state(self._negated).SetFromVector(-offset)


class InitializedZeroOrderHold(Diagram):
    """Holds its input u, sampled every `period` s from t = 0 and once at initialisation.

    .. pydrake_system::

        name: InitializedZeroOrderHold
        input_ports:
        - u
        output_ports:
        - y

    `systems.primitives.ZeroOrderHold` outputs zeros until its first periodic sample, which lands inside the first
    step, after anything evaluated at initialisation (publishers, loggers, initialisation publish events) has
    already read it: gauge strains or gravity that read zero would be silently wrong for that sample. This hold
    outputs the input from initialisation on. (Not for other systems' initialisation *update* events, though:
    Drake computes every initialisation update from the same context, before any of them is applied, so those
    still read zeros; a consumer's own initialisation update must not trust a sampled input, as
    `HybridPositionForceController` does not.)

    Inside: y = (a + c) + h, summed in that order, where h is the ZeroOrderHold of u, c the ZeroOrderHold of −a,
    and a a state set once, at initialisation, to (u − h) − c. Before the holds' first sample (h = c = 0 in a new
    context) y = u; from then on a + c = a − a = 0 exactly, so y = h exactly, bit for bit.
    """

    def __init__(self, period: float, size: int) -> None:
        super().__init__()
        if not period > 0:
            raise ValueError(f"InitializedZeroOrderHold: period={period!r}; expected > 0 (s)")
        builder = DiagramBuilder()
        u = builder.AddNamedSystem("u", PassThrough(size))
        hold = builder.AddNamedSystem("hold", ZeroOrderHold(period, size))
        initial = builder.AddNamedSystem("initial_offset", _InitialOffset(size))
        offset_hold = builder.AddNamedSystem("offset_hold", ZeroOrderHold(period, size))
        y = builder.AddNamedSystem("y", Adder(3, size))
        builder.ExportInput(u.get_input_port(), "u")
        builder.Connect(u.get_output_port(), hold.get_input_port())
        builder.Connect(u.get_output_port(), initial.GetInputPort("u"))
        builder.Connect(hold.get_output_port(), initial.GetInputPort("held"))
        builder.Connect(offset_hold.get_output_port(), initial.GetInputPort("offset_held"))
        builder.Connect(initial.GetOutputPort("negated_offset"), offset_hold.get_input_port())
        builder.Connect(initial.GetOutputPort("offset"), y.get_input_port(0))
        builder.Connect(offset_hold.get_output_port(), y.get_input_port(1))
        builder.Connect(hold.get_output_port(), y.get_input_port(2))
        builder.ExportOutput(y.get_output_port(), "y")
        builder.BuildInto(self)


class PoseToVector(LeafSystem):
    """RigidTransform -> [x, y, z, roll, pitch, yaw] (m, rad), for logging.

    .. pydrake_system::

        name: PoseToVector
        input_ports:
        - X
        output_ports:
        - xyz_rpy
    """

    def __init__(self) -> None:
        super().__init__()
        port = self.DeclareAbstractInputPort("X", Value(RigidTransform()))

        def calc(context: Context, out: BasicVector) -> None:
            X = port.Eval(context)
            out.SetFromVector(np.concatenate([X.translation(), RollPitchYaw(X.rotation()).vector()]))

        self.DeclareVectorOutputPort("xyz_rpy", 6, calc, prerequisites_of_calc={port.ticket()})


class SpatialForceToVector(LeafSystem):
    """SpatialForce -> [torque; force] 6-vector (Drake's order), for logging.

    .. pydrake_system::

        name: SpatialForceToVector
        input_ports:
        - F
        output_ports:
        - F_vector
    """

    def __init__(self) -> None:
        super().__init__()
        port = self.DeclareAbstractInputPort("F", Value(SpatialForce.Zero()))
        self.DeclareVectorOutputPort(
            "F_vector",
            6,
            lambda c, out: out.SetFromVector(port.Eval(c).get_coeffs()),
            prerequisites_of_calc={port.ticket()},
        )


def xyz_rpy_from_pose_vectors(poses: np.ndarray) -> np.ndarray:
    """(T, 6) [x, y, z, roll, pitch, yaw] rows, `PoseToVector`'s layout (Drake's `RollPitchYaw`), from (T, 12)
    [p (3); R row-major (9)] rows: a logged vector port converted after the run instead of by a Python converter
    at every log sample."""
    poses = np.asarray(poses, dtype=float)
    if poses.ndim != 2 or poses.shape[1] != 12:
        raise ValueError(f"xyz_rpy_from_pose_vectors: poses have shape {poses.shape}; expected (T, 12)")
    out = np.empty((poses.shape[0], 6))
    out[:, :3] = poses[:, :3]
    for k, row in enumerate(poses):
        out[k, 3:] = RollPitchYaw(RotationMatrix.MakeUnchecked(row[3:].reshape(3, 3))).vector()
    return out


def pose_logs_as_xyz_rpy(logs: dict[str, np.ndarray], names: tuple[str, ...]) -> dict[str, np.ndarray]:
    """`logs` ({name: (T, size)}) with each of `names` that has 12 columns ([p; R row-major], a logged vector port)
    as [x, y, z, roll, pitch, yaw] (`xyz_rpy_from_pose_vectors`); the other entries as they are."""
    return {
        name: xyz_rpy_from_pose_vectors(value) if name in names and np.shape(value)[-1] == 12 else value
        for name, value in logs.items()
    }
