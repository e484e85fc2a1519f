"""Forward kinematics and the spatial Jacobian of a serial chain of revolute and prismatic joints, compiled (numba).

A `SerialChain` is the plain-array description of the path from the world to one frame F of an arm (the flange):
for each moving joint i (from the world outward) the fixed pose X_Ai of its joint frame J_i in the previous moving
frame A_(i−1) (the world for i = 0: the child frame of joint i−1, with every weld in between folded in), its kind
(revolute: X_(J_i)(J_i')(q) a rotation by q about the unit axis a_i; prismatic: a translation by q a_i; the axis in
J_i, which the motion leaves unchanged) and the index of its position in q and of its velocity in v; and finally
F's fixed pose in the last moving frame. Then

    X_WF(q) = X_A0 · M_0(q_0) · X_A1 · M_1(q_1) ⋯ X_An,

and the spatial Jacobian of F's origin Fo (rows [ω; v], world, with respect to v = q̇) has, for joint i with its
axis â_i = R_WJi a_i in the world and its frame's origin o_i: column [â_i; â_i × (p_WFo − o_i)] (revolute) or
[0; â_i] (prismatic); velocities of joints off the path have zero columns. This is Drake's `CalcRelativeTransform`
and `CalcJacobianSpatialVelocity` (kV, about Fo, world) for such a chain (tests/core/test_serial_chain.py holds them
equal to 1e-12). No pydrake here: `flexdrake.systems.serial_chain.serial_chain_from_plant` builds the description
from a `MultibodyPlant`.

`flange_kinematics` is the compiled kernel (`cache=True`); the hot paths (the fused sensor, the reference
controller) call it from inside their own kernels.
"""

from __future__ import annotations

import dataclasses as dc
import math

import numba
import numpy as np

__all__ = ["PRISMATIC", "REVOLUTE", "SerialChain", "flange_kinematics"]

REVOLUTE, PRISMATIC = 0, 1
"""Joint kinds of `SerialChain.kinds`."""


@numba.njit(cache=True)
def _compose_into(A: np.ndarray, B: np.ndarray, out: np.ndarray) -> None:
    """out (3, 4) ← A · B for poses as [R | p] (3, 4); out may not alias A or B."""
    for r in range(3):
        for c in range(3):
            out[r, c] = A[r, 0] * B[0, c] + A[r, 1] * B[1, c] + A[r, 2] * B[2, c]
        out[r, 3] = A[r, 3] + A[r, 0] * B[0, 3] + A[r, 1] * B[1, 3] + A[r, 2] * B[2, 3]


@numba.njit(cache=True)
def flange_kinematics(
    q: np.ndarray,
    fixed: np.ndarray,
    kinds: np.ndarray,
    axes: np.ndarray,
    position_index: np.ndarray,
    velocity_index: np.ndarray,
    X_WF: np.ndarray,
    J_F: np.ndarray,
) -> None:
    """X_WF (3, 4) ← F's pose [R | p] in the world at q; J_F (6, n_v) ← the spatial Jacobian of F's origin (rows
    [ω; v], world, w.r.t. v), written in place (columns of joints off the path set to zero).

    Args: q (n_q,); the chain (`SerialChain`'s arrays): fixed (n + 1, 3, 4), kinds (n,), axes (n, 3),
    position_index (n,), velocity_index (n,).
    """
    n = kinds.shape[0]
    X = np.empty((3, 4))
    T = np.empty((3, 4))
    for r in range(3):
        for c in range(4):
            X[r, c] = fixed[0, r, c]
    w = np.empty((n, 3))  # the joints' axes in the world
    o = np.empty((n, 3))  # their frames' origins
    for i in range(n):
        a0, a1, a2 = axes[i, 0], axes[i, 1], axes[i, 2]
        for r in range(3):
            w[i, r] = X[r, 0] * a0 + X[r, 1] * a1 + X[r, 2] * a2
            o[i, r] = X[r, 3]
        x = q[position_index[i]]
        M = np.zeros((3, 4))
        if kinds[i] == REVOLUTE:  # Rodrigues: R = I + sin x [a]× + (1 − cos x) [a]×²
            s, v = math.sin(x), 1.0 - math.cos(x)
            M[0, 0] = 1.0 - v * (a1 * a1 + a2 * a2)
            M[0, 1] = -s * a2 + v * a0 * a1
            M[0, 2] = s * a1 + v * a0 * a2
            M[1, 0] = s * a2 + v * a0 * a1
            M[1, 1] = 1.0 - v * (a0 * a0 + a2 * a2)
            M[1, 2] = -s * a0 + v * a1 * a2
            M[2, 0] = -s * a1 + v * a0 * a2
            M[2, 1] = s * a0 + v * a1 * a2
            M[2, 2] = 1.0 - v * (a0 * a0 + a1 * a1)
        else:
            M[0, 0] = M[1, 1] = M[2, 2] = 1.0
            M[0, 3], M[1, 3], M[2, 3] = x * a0, x * a1, x * a2
        _compose_into(X, M, T)
        _compose_into(T, fixed[i + 1], X)
    for r in range(3):
        for c in range(4):
            X_WF[r, c] = X[r, c]
    for k in range(6):
        for c in range(J_F.shape[1]):
            J_F[k, c] = 0.0
    for i in range(n):
        c = velocity_index[i]
        if kinds[i] == REVOLUTE:
            d0, d1, d2 = X[0, 3] - o[i, 0], X[1, 3] - o[i, 1], X[2, 3] - o[i, 2]
            J_F[0, c], J_F[1, c], J_F[2, c] = w[i, 0], w[i, 1], w[i, 2]
            J_F[3, c] = w[i, 1] * d2 - w[i, 2] * d1
            J_F[4, c] = w[i, 2] * d0 - w[i, 0] * d2
            J_F[5, c] = w[i, 0] * d1 - w[i, 1] * d0
        else:
            J_F[3, c], J_F[4, c], J_F[5, c] = w[i, 0], w[i, 1], w[i, 2]


@dc.dataclass(frozen=True)
class SerialChain:
    """The path from the world to a frame F through revolute and prismatic joints (module docstring).

    Arrays (C-contiguous, float64 unless said): `fixed` (n + 1, 3, 4) the fixed poses [R | p] between the moving
    joints, `kinds` (n,) int64 (`REVOLUTE`, `PRISMATIC`), `axes` (n, 3) unit axes in the joints' frames,
    `position_index` and `velocity_index` (n,) int64 into q and v; `num_positions`, `num_velocities` of the whole
    plant (the sizes of q and of the Jacobian's rows)."""

    fixed: np.ndarray
    kinds: np.ndarray
    axes: np.ndarray
    position_index: np.ndarray
    velocity_index: np.ndarray
    num_positions: int
    num_velocities: int

    def __post_init__(self) -> None:
        n = len(self.kinds)
        for name, shape in (("fixed", (n + 1, 3, 4)), ("axes", (n, 3)), ("position_index", (n,)),
                            ("velocity_index", (n,))):  # fmt: skip
            if np.shape(getattr(self, name)) != shape:
                raise ValueError(f"SerialChain: {name} has shape {np.shape(getattr(self, name))}; expected {shape}")
        if not np.all(np.isin(self.kinds, (REVOLUTE, PRISMATIC))):
            raise ValueError(f"SerialChain: kinds={self.kinds!r}; expected REVOLUTE (0) or PRISMATIC (1) each")
        if not np.allclose(np.linalg.norm(self.axes, axis=1), 1.0, rtol=0, atol=1e-12):
            raise ValueError("SerialChain: every joint axis must be a unit vector")
        if n and (
            np.max(self.position_index) >= self.num_positions or np.max(self.velocity_index) >= self.num_velocities
        ):
            raise ValueError("SerialChain: a position or velocity index is out of range")
        for name, dtype in (("fixed", np.float64), ("kinds", np.int64), ("axes", np.float64),
                            ("position_index", np.int64), ("velocity_index", np.int64)):  # fmt: skip
            object.__setattr__(self, name, np.ascontiguousarray(getattr(self, name), dtype=dtype))

    @property
    def arrays(self) -> tuple[np.ndarray, ...]:
        """(fixed, kinds, axes, position_index, velocity_index): `flange_kinematics`' chain arguments."""
        return self.fixed, self.kinds, self.axes, self.position_index, self.velocity_index

    def kinematics(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(X_WF as [R | p] (3, 4), J_F (6, n_v)) at q (n_q,)."""
        q = np.ascontiguousarray(q, dtype=float)
        if q.shape != (self.num_positions,):
            raise ValueError(f"SerialChain: q has shape {q.shape}; expected ({self.num_positions},)")
        X_WF = np.empty((3, 4))
        J_F = np.empty((6, self.num_velocities))
        flange_kinematics(q, *self.arrays, X_WF, J_F)
        return X_WF, J_F
