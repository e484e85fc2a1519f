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

With the bodies' inertias along the chain (`ChainInertia`: each body's mass, centre of mass and rotational inertia
in the child frame of the last moving joint it follows; `flexdrake.systems.serial_chain.chain_inertia_from_plant`),
`gravity_and_mass_diagonal` gives, from the same pose pass, Drake's `CalcGravityGeneralizedForces` τ_g = Σ_b
J_b,cmᵀ m_b g and the diagonal of `CalcMassMatrix`, M_cc = Σ_b [m_b |â_c × (p_b − o_c)|² + â_cᵀ I_b â_c] (revolute
c) or Σ_b m_b (prismatic c), over the bodies b beyond joint c, plus the actuator's reflected inertia: the reference
controller's whole step then runs compiled, without three Drake calls from Python per update.
"""

from __future__ import annotations

import dataclasses as dc
import math

import numba
import numpy as np

__all__ = [
    "CHAIN_SLOTS",
    "INERTIA_SLOTS",
    "PRISMATIC",
    "REVOLUTE",
    "ChainInertia",
    "SerialChain",
    "flange_kinematics",
    "frame_pose_vector",
    "gravity_and_mass_diagonal",
    "jacobian_from_frames",
    "joint_frames",
    "motion_from_frames",
    "point_motion",
]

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
def joint_frames(
    q: np.ndarray,
    fixed: np.ndarray,
    kinds: np.ndarray,
    axes: np.ndarray,
    position_index: np.ndarray,
    w: np.ndarray,
    o: np.ndarray,
    X_WF: np.ndarray,
    children: np.ndarray | None = None,
) -> None:
    """The pose pass: w (n, 3) ← the joints' axes in the world, o (n, 3) ← their frames' origins, X_WF (3, 4) ← F's
    pose [R | p], at q; and children (n, 3, 4) ← each moving joint's child frame pose X_WJi' [R | p] (the joint's
    frame moved by q_i), if given."""
    n = kinds.shape[0]
    X = np.empty((3, 4))
    T = np.empty((3, 4))
    M = np.empty((3, 4))  # one buffer for every joint's motion (allocations dominate a loop this small)
    for r in range(3):
        for c in range(4):
            X[r, c] = fixed[0, r, c]
    for i in range(n):
        a0, a1, a2 = axes[i, 0], axes[i, 1], axes[i, 2]
        for r in range(3):
            w[i, r] = X[r, 0] * a0 + X[r, 1] * a1 + X[r, 2] * a2
            o[i, r] = X[r, 3]
        x = q[position_index[i]]
        M[:, :] = 0.0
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
        if children is not None:  # (numba prunes the branch when it is None)
            children[i, :, :] = T
        _compose_into(T, fixed[i + 1], X)
    for r in range(3):
        for c in range(4):
            X_WF[r, c] = X[r, c]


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
    w = np.empty((n, 3))  # the joints' axes in the world
    o = np.empty((n, 3))  # their frames' origins
    joint_frames(q, fixed, kinds, axes, position_index, w, o, X_WF)
    jacobian_from_frames(w, o, X_WF, kinds, velocity_index, J_F)


@numba.njit(cache=True)
def gravity_and_mass_diagonal(
    children: np.ndarray,
    w: np.ndarray,
    o: np.ndarray,
    kinds: np.ndarray,
    velocity_index: np.ndarray,
    body_joint: np.ndarray,
    body_mass: np.ndarray,
    body_com: np.ndarray,
    body_inertia: np.ndarray,
    reflected: np.ndarray,
    gravity_W: np.ndarray,
    tau_g: np.ndarray,
    mass_diagonal: np.ndarray,
) -> None:
    """tau_g (n_v,) ← the generalized forces of gravity (N·m or N; zero off the path); mass_diagonal (n_v,) ← the
    mass matrix's diagonal (kg·m² or kg), unless empty; from the pose pass's child frames, axes w and origins o
    (`joint_frames` with `children`) and a `ChainInertia`'s arrays (module docstring)."""
    n = kinds.shape[0]
    with_mass = mass_diagonal.shape[0] > 0
    for c in range(tau_g.shape[0]):
        tau_g[c] = 0.0
    for c in range(mass_diagonal.shape[0]):
        mass_diagonal[c] = 0.0
    p = np.empty(3)
    for b in range(body_joint.shape[0]):
        j = body_joint[b]
        m = body_mass[b]
        T = children[j]
        for r in range(3):
            p[r] = T[r, 3] + T[r, 0] * body_com[b, 0] + T[r, 1] * body_com[b, 1] + T[r, 2] * body_com[b, 2]
        f0, f1, f2 = m * gravity_W[0], m * gravity_W[1], m * gravity_W[2]
        for i in range(j + 1):  # the moving joints the body follows: 0 ... j
            u0, u1, u2 = w[i, 0], w[i, 1], w[i, 2]
            c = velocity_index[i]
            if kinds[i] == REVOLUTE:
                d0, d1, d2 = p[0] - o[i, 0], p[1] - o[i, 1], p[2] - o[i, 2]
                x0, x1, x2 = u1 * d2 - u2 * d1, u2 * d0 - u0 * d2, u0 * d1 - u1 * d0  # â × (p − o)
                tau_g[c] += x0 * f0 + x1 * f1 + x2 * f2
                if with_mass:
                    # âᵀ R I Rᵀ â with â in the child frame's axes: Rᵀ â
                    a0 = T[0, 0] * u0 + T[1, 0] * u1 + T[2, 0] * u2
                    a1 = T[0, 1] * u0 + T[1, 1] * u1 + T[2, 1] * u2
                    a2 = T[0, 2] * u0 + T[1, 2] * u1 + T[2, 2] * u2
                    I = body_inertia[b]
                    rot = (a0 * (I[0, 0] * a0 + I[0, 1] * a1 + I[0, 2] * a2)
                           + a1 * (I[1, 0] * a0 + I[1, 1] * a1 + I[1, 2] * a2)
                           + a2 * (I[2, 0] * a0 + I[2, 1] * a1 + I[2, 2] * a2))  # fmt: skip
                    mass_diagonal[c] += m * (x0 * x0 + x1 * x1 + x2 * x2) + rot
            else:
                tau_g[c] += u0 * f0 + u1 * f1 + u2 * f2
                if with_mass:
                    mass_diagonal[c] += m
    if with_mass:
        for i in range(n):
            mass_diagonal[velocity_index[i]] += reflected[i]


@numba.njit(cache=True)
def frame_pose_vector(
    q: np.ndarray, fixed: np.ndarray, kinds: np.ndarray, axes: np.ndarray, position_index: np.ndarray, out: np.ndarray
) -> None:
    """out (12,) ← F's pose in the world at q as [p_WF (3); R_WF row-major (9)]: the pose pass alone."""
    n = kinds.shape[0]
    w = np.empty((n, 3))
    o = np.empty((n, 3))
    X = np.empty((3, 4))
    joint_frames(q, fixed, kinds, axes, position_index, w, o, X)
    for r in range(3):
        out[r] = X[r, 3]
        for c in range(3):
            out[3 + 3 * r + c] = X[r, c]


@numba.njit(cache=True)
def jacobian_from_frames(
    w: np.ndarray, o: np.ndarray, X_WF: np.ndarray, kinds: np.ndarray, velocity_index: np.ndarray, J_F: np.ndarray
) -> None:
    """J_F (6, n_v) ← the spatial Jacobian of F's origin from the pose pass's joint axes w, origins o and X_WF."""
    n = kinds.shape[0]
    for k in range(6):
        for c in range(J_F.shape[1]):
            J_F[k, c] = 0.0
    for i in range(n):
        c = velocity_index[i]
        if kinds[i] == REVOLUTE:
            d0, d1, d2 = X_WF[0, 3] - o[i, 0], X_WF[1, 3] - o[i, 1], X_WF[2, 3] - o[i, 2]
            J_F[0, c], J_F[1, c], J_F[2, c] = w[i, 0], w[i, 1], w[i, 2]
            J_F[3, c] = w[i, 1] * d2 - w[i, 2] * d1
            J_F[4, c] = w[i, 2] * d0 - w[i, 0] * d2
            J_F[5, c] = w[i, 0] * d1 - w[i, 1] * d0
        else:
            J_F[3, c], J_F[4, c], J_F[5, c] = w[i, 0], w[i, 1], w[i, 2]


@numba.njit(cache=True)
def _rigid_shift(omega: np.ndarray, alpha: np.ndarray, d: np.ndarray, v: np.ndarray, a: np.ndarray) -> None:
    """In place: (v, a) of a body's point ← those of the point at offset d from it on a body turning at (ω, α):
    v + ω × d, a + α × d + ω × (ω × d)."""
    w0, w1, w2 = omega[0], omega[1], omega[2]
    d0, d1, d2 = d[0], d[1], d[2]
    x0, x1, x2 = w1 * d2 - w2 * d1, w2 * d0 - w0 * d2, w0 * d1 - w1 * d0  # ω × d
    v[0] += x0
    v[1] += x1
    v[2] += x2
    a[0] += alpha[1] * d2 - alpha[2] * d1 + (w1 * x2 - w2 * x1)
    a[1] += alpha[2] * d0 - alpha[0] * d2 + (w2 * x0 - w0 * x2)
    a[2] += alpha[0] * d1 - alpha[1] * d0 + (w0 * x1 - w1 * x0)


@numba.njit(cache=True)
def point_motion(
    q: np.ndarray,
    v: np.ndarray,
    vdot: np.ndarray,
    fixed: np.ndarray,
    kinds: np.ndarray,
    axes: np.ndarray,
    position_index: np.ndarray,
    velocity_index: np.ndarray,
    p_FP: np.ndarray,
    X_WF: np.ndarray,
    out: np.ndarray,
) -> None:
    """The motion of a point P fixed to F at (q, v, v̇): X_WF (3, 4) ← F's pose; out (12,) ← [ω_WF, α_WF, v_WP,
    a_WP] in the world (rad/s, rad/s², m/s, m/s²): Drake's `CalcJacobianSpatialVelocity` · v and its
    `CalcBiasSpatialAcceleration` + J · v̇ for the point, by one outward pass. Each moving body carries a reference
    point (the last joint frame's origin) with its velocity and acceleration; a joint frame's origin o_i, fixed in
    its parent, moves rigidly with it (`_rigid_shift`); a revolute joint adds â q̇ to ω and â q̈ + ω × â q̇ to α
    (its axis turns with the parent); a prismatic joint moves the child's origin by â q relative to o_i, adding
    â q̇ + ω × â q to its velocity and â q̈ + 2 ω × â q̇ + α × â q + ω × (ω × â q) to its acceleration.

    Args: q (n_q,), v (n_v,), vdot (n_v,); the chain's arrays (`flange_kinematics`); p_FP (3,) P in F (m).
    """
    n = kinds.shape[0]
    w = np.empty((n, 3))
    o = np.empty((n, 3))
    joint_frames(q, fixed, kinds, axes, position_index, w, o, X_WF)
    motion_from_frames(w, o, X_WF, q, v, vdot, kinds, position_index, velocity_index, p_FP, out)


@numba.njit(cache=True)
def motion_from_frames(
    w: np.ndarray,
    o: np.ndarray,
    X_WF: np.ndarray,
    q: np.ndarray,
    v: np.ndarray,
    vdot: np.ndarray,
    kinds: np.ndarray,
    position_index: np.ndarray,
    velocity_index: np.ndarray,
    p_FP: np.ndarray,
    out: np.ndarray,
) -> None:
    """`point_motion`'s out (12,) from the pose pass's joint axes w, origins o and X_WF (for a caller that also
    needs the Jacobian: one pose pass for both)."""
    n = kinds.shape[0]
    buffers = np.zeros((6, 3))  # ω, α, the reference point, its velocity and acceleration; an offset d
    omega, alpha, ref, v_ref, a_ref, d = buffers[0], buffers[1], buffers[2], buffers[3], buffers[4], buffers[5]
    for i in range(n):
        for r in range(3):
            d[r] = o[i, r] - ref[r]
            ref[r] = o[i, r]
        _rigid_shift(omega, alpha, d, v_ref, a_ref)  # the joint frame's origin o_i, fixed in the parent
        x, xd, xdd = q[position_index[i]], v[velocity_index[i]], vdot[velocity_index[i]]
        u0, u1, u2 = w[i, 0], w[i, 1], w[i, 2]
        c0 = omega[1] * u2 - omega[2] * u1  # ω × â (â fixed in the parent)
        c1 = omega[2] * u0 - omega[0] * u2
        c2 = omega[0] * u1 - omega[1] * u0
        if kinds[i] == REVOLUTE:
            alpha[0] += u0 * xdd + c0 * xd
            alpha[1] += u1 * xdd + c1 * xd
            alpha[2] += u2 * xdd + c2 * xd
            omega[0] += u0 * xd
            omega[1] += u1 * xd
            omega[2] += u2 * xd
        else:  # the child's origin at o_i + â q: moved rigidly with the parent, then sliding along â
            d[0], d[1], d[2] = u0 * x, u1 * x, u2 * x
            _rigid_shift(omega, alpha, d, v_ref, a_ref)
            ref[0] += d[0]
            ref[1] += d[1]
            ref[2] += d[2]
            v_ref[0] += u0 * xd
            v_ref[1] += u1 * xd
            v_ref[2] += u2 * xd
            a_ref[0] += u0 * xdd + 2.0 * c0 * xd
            a_ref[1] += u1 * xdd + 2.0 * c1 * xd
            a_ref[2] += u2 * xdd + 2.0 * c2 * xd
    for r in range(3):
        d[r] = X_WF[r, 3] + X_WF[r, 0] * p_FP[0] + X_WF[r, 1] * p_FP[1] + X_WF[r, 2] * p_FP[2] - ref[r]
    _rigid_shift(omega, alpha, d, v_ref, a_ref)
    for r in range(3):
        out[r] = omega[r]
        out[3 + r] = alpha[r]
        out[6 + r] = v_ref[r]
        out[9 + r] = a_ref[r]


@dc.dataclass(frozen=True, eq=False)
class ChainInertia:
    """The inertias of the bodies that move with a `SerialChain` (module docstring): for each body b (every body of
    the plant but those fixed to the world), `body_joint` (B,) int64, the index of the last moving joint of the chain
    it follows; `body_mass` (B,) kg; `body_com` (B, 3) its centre of mass in that joint's child frame (m);
    `body_inertia` (B, 3, 3) its rotational inertia about the centre of mass in that frame's axes (kg·m²); and
    `reflected` (n,) each moving joint's reflected actuator inertia (kg·m² or kg)."""

    body_joint: np.ndarray
    body_mass: np.ndarray
    body_com: np.ndarray
    body_inertia: np.ndarray
    reflected: np.ndarray

    def __post_init__(self) -> None:
        b = len(self.body_joint)
        for name, shape in (("body_mass", (b,)), ("body_com", (b, 3)), ("body_inertia", (b, 3, 3))):
            if np.shape(getattr(self, name)) != shape:
                raise ValueError(f"ChainInertia: {name} has shape {np.shape(getattr(self, name))}; expected {shape}")
        for name, dtype in (("body_joint", np.int64), ("body_mass", np.float64), ("body_com", np.float64),
                            ("body_inertia", np.float64), ("reflected", np.float64)):  # fmt: skip
            object.__setattr__(self, name, np.ascontiguousarray(getattr(self, name), dtype=dtype))

    @property
    def arrays(self) -> tuple[np.ndarray, ...]:
        """(body_joint, body_mass, body_com, body_inertia, reflected): `gravity_and_mass_diagonal`'s arguments."""
        return tuple(getattr(self, name) for name, _ in INERTIA_SLOTS)


INERTIA_SLOTS = (("body_joint", "i1"), ("body_mass", "f1"), ("body_com", "f2"), ("body_inertia", "f3"),
                 ("reflected", "f1"))  # fmt: skip
"""`ChainInertia.arrays`' names and kinds, in order, for a kernel's packed constants (`core.flat_arguments`)."""

CHAIN_SLOTS = (("fixed", "f3"), ("kinds", "i1"), ("axes", "f2"), ("position_index", "i1"), ("velocity_index", "i1"))
"""`SerialChain.arrays`' names and kinds, in order, for a kernel's packed constants (`core.flat_arguments`)."""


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
    pose_only: bool = False
    """True for a chain whose joints stand for rotations of joints that are not revolute in the plant (a
    `BallRpyJoint` unrolled into three: `flexdrake.systems.serial_chain.pose_chain_from_plant`): its positions
    give the pose, but its velocities are not the plant's (a ball's are its angular velocity, not the angles'
    rates), so it has no Jacobian, motion or dynamics; `velocity_index` is −1 throughout."""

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
        if n and self.pose_only != bool(np.all(np.asarray(self.velocity_index) == -1)):
            raise ValueError(
                f"SerialChain: pose_only={self.pose_only!r} with velocity_index={self.velocity_index!r}; expected "
                "−1 throughout exactly for a pose-only chain"
            )
        for name, dtype in (("fixed", np.float64), ("kinds", np.int64), ("axes", np.float64),
                            ("position_index", np.int64), ("velocity_index", np.int64)):  # fmt: skip
            object.__setattr__(self, name, np.ascontiguousarray(getattr(self, name), dtype=dtype))

    @property
    def arrays(self) -> tuple[np.ndarray, ...]:
        """(fixed, kinds, axes, position_index, velocity_index): `flange_kinematics`' chain arguments."""
        if self.pose_only:
            raise ValueError("SerialChain: a pose-only chain has no velocity map; use pose_arrays (the pose pass)")
        return tuple(getattr(self, name) for name, _ in CHAIN_SLOTS)

    @property
    def pose_arrays(self) -> tuple[np.ndarray, ...]:
        """(fixed, kinds, axes, position_index): `frame_pose_vector`'s chain arguments (any chain)."""
        return self.fixed, self.kinds, self.axes, self.position_index

    def gravity_and_mass_diagonal(
        self, q: np.ndarray, inertia: ChainInertia, gravity_W: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """(τ_g (n_v,), the mass matrix's diagonal (n_v,)) at q (n_q,), with the bodies' `inertia` and gravity
        `gravity_W` (3, m/s²): Drake's `CalcGravityGeneralizedForces` and `CalcMassMatrix().diagonal()`."""
        q = np.ascontiguousarray(q, dtype=float)
        n = len(self.kinds)
        w, o, X, children = np.empty((n, 3)), np.empty((n, 3)), np.empty((3, 4)), np.empty((n, 3, 4))
        joint_frames(q, self.fixed, self.kinds, self.axes, self.position_index, w, o, X, children)
        tau, mass = np.empty(self.num_velocities), np.empty(self.num_velocities)
        gravity_and_mass_diagonal(
            children, w, o, self.kinds, self.velocity_index, *inertia.arrays,
            np.asarray(gravity_W, dtype=float), tau, mass,
        )  # fmt: skip
        return tau, mass

    def kinematics(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(X_WF as [R | p] (3, 4), J_F (6, n_v)) at q (n_q,)."""
        q = np.ascontiguousarray(q, dtype=float)
        if q.shape != (self.num_positions,):
            raise ValueError(f"SerialChain: q has shape {q.shape}; expected ({self.num_positions},)")
        X_WF = np.empty((3, 4))
        J_F = np.empty((6, self.num_velocities))
        flange_kinematics(q, *self.arrays, X_WF, J_F)
        return X_WF, J_F

    def motion(self, q: np.ndarray, v: np.ndarray, vdot: np.ndarray, p_FP: np.ndarray) -> tuple[np.ndarray, ...]:
        """(X_WF (3, 4), ω_WF, α_WF, v_WP, a_WP (each (3,), world)) of the point P at p_FP (m) fixed to F, at (q, v,
        v̇) (`point_motion`)."""
        q, v, vdot = (np.ascontiguousarray(x, dtype=float) for x in (q, v, vdot))
        if q.shape != (self.num_positions,) or v.shape != (self.num_velocities,) or vdot.shape != v.shape:
            raise ValueError(
                f"SerialChain: q, v, vdot have shapes {q.shape}, {v.shape}, {vdot.shape}; expected "
                f"({self.num_positions},), ({self.num_velocities},) twice"
            )
        X_WF = np.empty((3, 4))
        out = np.empty(12)
        point_motion(q, v, vdot, *self.arrays, np.ascontiguousarray(p_FP, dtype=float), X_WF, out)
        return X_WF, out[:3], out[3:6], out[6:9], out[9:]
