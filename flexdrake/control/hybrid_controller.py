"""A reference hybrid position/force controller (Raibert–Craig) acting through the flexible link's estimates.

Task frame T is rigidly attached to the endpoint, X_WT = X_WCn · X_CnT; its desired pose X_WT_desired comes from a
trajectory, and a 6-axis selection (in the axes of the desired task frame, Drake's [rotation; translation] order)
makes each axis force- or motion-controlled. With S the selection and everything expressed in T_desired:

    motion:  W_m = K_p e_X + K_i ∫e_X + K_d (V_desired − V)             (PID on the estimated pose X_WCn)
    force:   W_f = F_desired + k_f (F_desired − F_press) + k_i ∫(F_desired − F_press) − D V
    τ = J_WTᵀ · [S W_f + (I − S) W_m]  +  τ_gravity(q)  +  N(q) (−d_null v)  −  c M_jj(q) (v_j − v_ref,j)
                                                                          (per joint j; saturated at effort limits)
    v_ref = J_WTᵀ (J_WT J_WTᵀ + λ² I)⁻¹ V_WT_desired   (damped least squares, λ = 0.01; 0 when V_WT_desired = 0)

W is the wrench the arm applies **on the environment** through the endpoint (it drives the endpoint in free space
and presses with it in contact). Sign convention: the estimators output F_Cno_W, the wrench the environment applies
**on the link**; the press wrench is its negative, F_press = −F_Cno_W (shifted to T's origin). So "press 10 N down
onto the table" is F_desired_T = [0, 0, 0, 0, 0, −10] when T's z axis points up (away from the table).

Anti-windup: both integrators are clamped, and they do not integrate during a step whose torque saturated.
Faults: while `valid` is 0 (a dropout, too few stations, or readings that failed the estimator's consistency test,
`residual_ratio` > 1, that no single station explains), the estimates are not used at all. The controller holds
the joint positions it had when the estimates became invalid (joint-space PD plus gravity), freezes both
integrators, and keeps pressing: on the last valid update's force axes it applies F_desired plus the frozen force
integral (and the force damping) through the Jacobian of T at T's last valid place on the flange, from the joint
kinematics alone, so that a dropout in contact does not let go of the surface. The motion targets are not tracked
meanwhile. When `valid` returns, the task-space law resumes from the frozen integrators.

The controller is a discrete system at `control_period`: each update computes the torque from the inputs and stores
it in the `tau` state group; the `actuation` output is that group (zero-order hold, as on hardware, served by
Drake's C++). An update crosses into Python once: it reads the inputs and runs the law above as one compiled (numba,
`cache=True`) kernel, `_control_step`, that writes the state groups in place. The flange's pose and spatial
Jacobian are computed inside that kernel (`flexdrake.core.serial_chain`) when the control plant's path to the flange
is a serial chain of revolute, prismatic and weld joints, else by Drake (`CalcPoseInWorld`,
`CalcJacobianSpatialVelocity`); every point Jacobian it needs is the flange's shifted to that point. Gravity's
generalized forces and (only when `joint_damping_rate` uses it) the mass matrix's diagonal come from the same pose
pass when every moving body of the control plant moves with that chain (`core.serial_chain.
gravity_and_mass_diagonal`, equal to Drake's to 1e-12), else from Drake (`CalcGravityGeneralizedForces`,
`CalcMassMatrix`) before the kernel. The estimates
are read from the vector inputs `X_WCn_vector`, `F_Cno_W_vector`, `J_WCn_vector` when they are connected (the fused
sensor's C++ outputs: no Python on the sensor's side), else from the Drake-typed `X_WCn`, `F_Cno_W`, `J_WCn`.
The first torque is computed at initialisation; the deflection low-pass starts at the first periodic update (see
`_initialize`). The last term of τ is joint damping scaled by each joint's inertia (`joint_damping_rate` c, M_jj the
diagonal of the mass matrix) on the deviation from the joint velocity v_ref that the desired motion V_WT_desired
asks for: damping v itself opposed the commanded motion (sliding 5 cm/s along the link's axis, the suite's
e_axial_slide, lagged 17 mm, 7.2 mm RMS), damping v − v_ref does not. While the estimates are invalid (the hold)
there is no task-space motion to follow and the hold's own damping acts on v.
"""

import dataclasses as dc
import math
import typing

import numba
import numpy as np
from pydrake.common.value import AbstractValue, Value
from pydrake.math import RigidTransform
from pydrake.multibody.math import SpatialForce
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import Frame, JacobianWrtVariable
from pydrake.systems.framework import Context, DiscreteValues, LeafSystem, ValueProducer

from flexdrake.control.task_schedule import TASK_VECTOR_LAYOUT, TASK_VECTOR_SIZE
from flexdrake.core import flat_arguments
from flexdrake.core._packed_kernel import _rotation_from_vector
from flexdrake.core.flat_arguments import borrowed, item, view1, view2, view3
from flexdrake.core.params import FlexibleLinkParams
from flexdrake.core.serial_chain import (
    CHAIN_SLOTS,
    INERTIA_SLOTS,
    gravity_and_mass_diagonal,
    jacobian_from_frames,
    joint_frames,
)
from flexdrake.core.small_linalg import damped_gram_solve, matmul, matvec
from flexdrake.systems.serial_chain import chain_inertia_from_plant, serial_chain_from_plant

__all__ = ["HybridControllerGains", "HybridPositionForceController"]


@dc.dataclass
class HybridControllerGains:
    """Gains of `HybridPositionForceController` (SI units; loadable with yaml_load_typed)."""

    kp_translation: float = 800.0
    """Motion axes, translation: stiffness (N/m)."""
    kp_rotation: float = 30.0
    """Motion axes, rotation: stiffness (N·m/rad)."""
    ki_translation: float = 1500.0
    """Motion axes, translation: integral gain (N/(m·s)); removes the steady friction drag while sliding."""
    ki_rotation: float = 10.0
    """Motion axes, rotation: integral gain (N·m/(rad·s))."""
    kd_translation: float = 30.0
    """Motion axes, translation: damping (N·s/m); small, for the reason given at joint_damping_rate."""
    kd_rotation: float = 2.0
    """Motion axes, rotation: damping (N·m·s/rad)."""
    kf: float = 0.5
    """Force axes: proportional gain on the force error (N per N, dimensionless)."""
    ki_force: float = 8.0
    """Force axes: integral gain on the force error (1/s)."""
    force_damping_translation: float = 20.0
    """Force axes, translation: velocity damping (N·s/m). Small: like kd_translation it maps into large damping on the
    wrist joints (see joint_damping_rate), which damp the free-space approach instead."""
    force_damping_rotation: float = 2.0
    """Force axes, rotation: velocity damping (N·m·s/rad)."""
    integral_limit_force: float = 30.0
    """Anti-windup clamp of each translational integral term (N)."""
    integral_limit_moment: float = 5.0
    """Anti-windup clamp of each rotational integral term (N·m)."""
    null_space_damping: float = 0.0
    """Joint damping in the null space of J_WTᵀ (N·m·s/rad); for redundant arms."""
    joint_damping_rate: float = 30.0
    """Collocated joint damping τ = −c · diag(M(q)) · (v − v_ref), as a rate c (1/s) on the control plant's joint
    inertias; v_ref = J_WT⁺ V_WT_desired (damped least squares), the joint velocity of the desired motion, so the
    damping resists deviations from the commanded motion, not the motion itself.

    Task-space damping at an endpoint 1.5 m beyond the wrist maps into large damping on the light wrist joints,
    which a sampled controller cannot apply stably; joint damping scaled by each joint's inertia can."""
    deflection_filter_hz: float = 2.0
    """Cut-off (Hz) of the first-order low-pass on the link's deflection in the pose feedback; 0 disables it.

    The pose fed back is X_WF(q)·X_FC0·(straight link) corrected by the low-passed difference between the
    estimated X_WCn and that rigid pose: fast feedback stays collocated (joint kinematics) and the deflection,
    seen through the soft link, is corrected below its first bending mode (non-collocated tip feedback above
    the link's own stiffness would otherwise sustain the first mode). Needs `link`."""
    hold_kp: float = 300.0
    """Joint-space hold stiffness while the estimates are invalid (N·m/rad)."""
    hold_kd: float = 30.0
    """Joint-space hold damping while the estimates are invalid (N·m·s/rad)."""

    def validate(self) -> None:
        for f in dc.fields(self):
            value = getattr(self, f.name)
            if not np.isfinite(value) or value < 0:
                raise ValueError(f"HybridControllerGains: {f.name}={value!r}; expected a finite value >= 0")


_ZERO3 = np.zeros(3)
_TASK = TASK_VECTOR_LAYOUT
_ZERO6 = np.zeros(6)
_DLS_DAMPING = 1e-2  # λ of v_ref's damped least squares (m or rad per unit of V_WT_desired's entries)


@numba.njit(cache=True)
def _rotation_vector(R: np.ndarray, out: np.ndarray) -> None:
    """φ (3,) with exp([φ]×) = R (3, 3), |φ| ≤ π: Drake's (Eigen's) `ToAngleAxis` — the quaternion of R (Eigen's
    branch on the trace and the largest diagonal entry), then 2 atan2(|v|, |w|) about ±v/|v|."""
    trace = R[0, 0] + R[1, 1] + R[2, 2]
    if trace > 0.0:
        t = math.sqrt(trace + 1.0)
        w = 0.5 * t
        t = 0.5 / t
        x, y, z = (R[2, 1] - R[1, 2]) * t, (R[0, 2] - R[2, 0]) * t, (R[1, 0] - R[0, 1]) * t
    else:
        i = 0
        if R[1, 1] > R[0, 0]:
            i = 1
        if R[2, 2] > R[i, i]:
            i = 2
        j, k = (i + 1) % 3, (i + 2) % 3
        t = math.sqrt(R[i, i] - R[j, j] - R[k, k] + 1.0)
        v = np.empty(3)
        v[i] = 0.5 * t
        t = 0.5 / t
        w = (R[k, j] - R[j, k]) * t
        v[j] = (R[j, i] + R[i, j]) * t
        v[k] = (R[k, i] + R[i, k]) * t
        x, y, z = v[0], v[1], v[2]
    n = math.sqrt(x * x + y * y + z * z)
    if n == 0.0:
        out[0] = out[1] = out[2] = 0.0
        return
    scale = 2.0 * math.atan2(n, abs(w)) / n
    if w < 0.0:
        scale = -scale
    out[0], out[1], out[2] = scale * x, scale * y, scale * z


@numba.njit(cache=True)
def _point_jacobian(J_F: np.ndarray, r: np.ndarray, out: np.ndarray) -> None:
    """out (6, n) ← the spatial Jacobian (rows [ω; v], world) of the point P of the flange body at r = p_FoP in
    world components, from the flange origin's J_F: J_ω alike, J_v(P) = J_v(Fo) − [r]× J_ω (v_P = v_Fo + ω × r)."""
    for c in range(J_F.shape[1]):
        w0, w1, w2 = J_F[0, c], J_F[1, c], J_F[2, c]
        out[0, c], out[1, c], out[2, c] = w0, w1, w2
        out[3, c] = J_F[3, c] - (r[1] * w2 - r[2] * w1)
        out[4, c] = J_F[4, c] - (r[2] * w0 - r[0] * w2)
        out[5, c] = J_F[5, c] - (r[0] * w1 - r[1] * w0)


@numba.njit(cache=True)
def _in_frame(R: np.ndarray, x: np.ndarray, out: np.ndarray, transpose: bool) -> None:
    """out ← [R a; R b] (or Rᵀ) for the 6-vector x = [a; b]: both halves rotated."""
    for half in range(2):
        o = 3 * half
        for r in range(3):
            acc = 0.0
            for c in range(3):
                acc += (R[c, r] if transpose else R[r, c]) * x[o + c]
            out[o + r] = acc


@numba.njit(cache=True)
def _control_step(
    q, v, valid, X_WCn, F_W, J_in, has_J, X_WTd, V_des_W, F_des, S_in,
    use_chain, X_WF_given, J_F_given, fixed, kinds, axes, position_index, velocity_index,
    generalized_gravity, mass_diagonal, inertia_on, body_joint, body_mass, body_com, body_inertia, reflected,
    gravity_vector,
    X_FC0, X_CnT, p_F_centroid, weight_W, p_C0Cn_straight, gains6, scalars, effort,
    tau_out, memory,
):  # fmt: skip
    """One control step (the class docstring's law) on arrays, writing the state in place: `tau_out` (n,) and
    `memory`, the other state groups concatenated in `STATE_GROUPS`' order (motion_integral, force_integral,
    q_hold, hold_active, last_selection, p_FT, deflection, filter_initialised).

    X_WCn is [p (3); R row-major (9)] in world, other poses [R | p] (3, 4); F_W the wrench on the link [m; f] at
    Cno, world; J_in (6 n,) the endpoint Jacobian column-major if `has_J`; the flange's pose and its origin's
    spatial Jacobian at q: `flange_kinematics` on the chain (fixed ... velocity_index) if `use_chain`, else
    X_WF_given (3, 4) and J_F_given (6, n); the generalized gravity forces and the mass matrix's diagonal (read
    only with a joint damping rate) from the same pose pass if `inertia_on` (`core.serial_chain.
    gravity_and_mass_diagonal` with the `ChainInertia` arrays body_joint ... reflected and `gravity_vector`),
    else `generalized_gravity` and `mass_diagonal` as given (Drake's);
    gains6 (5, 6): K_p, K_i, K_d, D, integral limits; scalars: [filter α, k_f, k_i force, period, hold k_p,
    hold k_d, joint damping rate, null-space damping]."""
    n = q.shape[0]
    I_m, I_f = memory[0:6], memory[6:12]
    q_hold, hold_active = memory[12 : 12 + n], memory[12 + n : 13 + n]
    last_selection, p_FT = memory[13 + n : 19 + n], memory[19 + n : 22 + n]
    deflection, filter_initialised = memory[22 + n : 28 + n], memory[28 + n : 29 + n]
    X_WF = np.empty((3, 4))
    J_F = np.empty((6, J_F_given.shape[1]))
    if use_chain:
        m = kinds.shape[0]
        w, o = np.empty((m, 3)), np.empty((m, 3))
        if inertia_on:  # the pose pass keeps the joints' child frames for the bodies' positions
            children = np.empty((m, 3, 4))
            joint_frames(q, fixed, kinds, axes, position_index, w, o, X_WF, children)
            generalized_gravity = np.empty(J_F.shape[1])
            wants_mass = scalars[6] > 0.0  # the joint damping rate: the only reader of the diagonal
            mass_diagonal = np.empty(J_F.shape[1] if wants_mass else 0)
            gravity_and_mass_diagonal(
                children, w, o, kinds, velocity_index, body_joint, body_mass, body_com, body_inertia, reflected,
                gravity_vector, generalized_gravity, mass_diagonal,
            )  # fmt: skip
        else:
            joint_frames(q, fixed, kinds, axes, position_index, w, o, X_WF)
        jacobian_from_frames(w, o, X_WF, kinds, velocity_index, J_F)
    else:
        X_WF[:, :] = X_WF_given
        J_F[:, :] = J_F_given
    R_WF = X_WF[:, :3].copy()
    p_WF = X_WF[:, 3].copy()
    R_FC0, p_FC0 = X_FC0[:, :3].copy(), X_FC0[:, 3].copy()
    R_CnT, p_CnT_Cn = X_CnT[:, :3].copy(), X_CnT[:, 3].copy()
    R_WTd, p_WTd = X_WTd[:, :3].copy(), X_WTd[:, 3].copy()
    alpha, kf, ki_force, period = scalars[0], scalars[1], scalars[2], scalars[3]
    hold_kp, hold_kd, damping_rate, null_damping = scalars[4], scalars[5], scalars[6], scalars[7]
    # Gravity: the arm's, and the link's weight at its undeformed centroid through the flange.
    J = np.empty((6, n))
    r = matvec(R_WF, p_F_centroid)
    _point_jacobian(J_F, r, J)
    tau = np.empty(n)
    for c in range(n):
        tau[c] = -generalized_gravity[c] - (J[3, c] * weight_W[0] + J[4, c] * weight_W[1] + J[5, c] * weight_W[2])
    saturated = False
    for c in range(n):
        if abs(tau_out[c]) >= effort[c] - 1e-9:
            saturated = True
    R_TdW = R_WTd.T.copy()
    if not valid:
        if not hold_active[0] > 0.5:
            q_hold[:] = q
        hold_active[0] = 1.0
        for c in range(n):
            tau[c] += hold_kp * (q_hold[c] - q[c]) - hold_kd * v[c]
        pressing = False
        for k in range(6):
            if last_selection[k] > 0.5:
                pressing = True
        if pressing:  # keep pressing on the last valid force axes, through T's last valid place on the flange
            _point_jacobian(J_F, matvec(R_WF, p_FT), J)
            V = np.empty(6)
            _in_frame(R_TdW, matvec(J, v), V, False)
            W = np.empty(6)
            for k in range(6):
                W[k] = last_selection[k] * (F_des[k] + I_f[k] - gains6[3, k] * V[k])
            W_W = np.empty(6)
            _in_frame(R_TdW, W, W_W, True)
            tau += matvec(J.T, W_W)
    else:
        hold_active[0] = 0.0
        S = np.empty(6)
        for k in range(6):
            S[k] = 1.0 if S_in[k] > 0.5 else 0.0
            if S[k] != last_selection[k]:  # an axis switching control starts its new integrator from zero
                I_m[k] = 0.0
                I_f[k] = 0.0
            last_selection[k] = S[k]
        # The pose fed back: the rigid pose plus the low-passed deflection (or the estimate itself).
        R_Cn = np.empty((3, 3))
        p_Cn = np.empty(3)
        for r in range(3):
            p_Cn[r] = X_WCn[r]
            for c in range(3):
                R_Cn[r, c] = X_WCn[3 + 3 * r + c]
        if alpha >= 1.0:
            R_fb = R_Cn.copy()
            p_fb = p_Cn.copy()
        else:
            R_WC0 = matmul(R_WF, R_FC0)
            p_rigid = p_WF + matvec(R_WF, p_FC0 + matvec(R_FC0, p_C0Cn_straight))
            measured = np.empty(6)
            _rotation_vector(matmul(R_Cn, R_WC0.T), measured[:3])
            measured[3:] = p_Cn - p_rigid
            if filter_initialised[0] > 0.5:
                for k in range(6):
                    deflection[k] = deflection[k] + alpha * (measured[k] - deflection[k])
            else:
                deflection[:] = measured
            R_d = np.empty((3, 3))
            _rotation_from_vector(deflection[:3].copy(), R_d)
            R_fb = matmul(R_d, R_WC0)
            p_fb = p_rigid + deflection[3:]
        filter_initialised[0] = 1.0
        R_WT = matmul(R_fb, R_CnT)
        p_WT = p_fb + matvec(R_fb, p_CnT_Cn)
        p_FT[:] = matvec(R_WF.T, p_WT - p_WF)  # where T is on the flange body, for pressing on through a hold
        J_Cn = np.empty((6, n))
        if has_J:
            for c in range(n):
                for k in range(6):
                    J_Cn[k, c] = J_in[6 * c + k]
        else:
            _point_jacobian(J_F, p_Cn - p_WF, J_Cn)
        # Jacobian of T's origin (fixed to the endpoint's body): v_T = v_Cn + ω × p_CnT = v_Cn − p_CnT × ω.
        p_CnT = p_WT - p_fb
        J_T = J_Cn.copy()
        for c in range(n):
            w0, w1, w2 = J_Cn[0, c], J_Cn[1, c], J_Cn[2, c]
            J_T[3, c] -= p_CnT[1] * w2 - p_CnT[2] * w1
            J_T[4, c] -= p_CnT[2] * w0 - p_CnT[0] * w2
            J_T[5, c] -= p_CnT[0] * w1 - p_CnT[1] * w0
        # Everything below in T_desired axes.
        V_T = np.empty(6)
        _in_frame(R_TdW, matvec(J_T, v), V_T, False)
        V_des = np.empty(6)
        _in_frame(R_TdW, V_des_W, V_des, False)
        e_W = np.empty(6)
        _rotation_vector(matmul(R_WTd, R_WT.T), e_W[:3])
        e_W[3:] = p_WTd - p_WT
        e_X = np.empty(6)
        _in_frame(R_TdW, e_W, e_X, False)
        # The wrench on the link about T's origin (m_T = m_Cn − p_CnT × f), then the press: its negative.
        f0, f1, f2 = F_W[3], F_W[4], F_W[5]
        F_T = np.empty(6)
        F_T[0] = F_W[0] - (p_CnT[1] * f2 - p_CnT[2] * f1)
        F_T[1] = F_W[1] - (p_CnT[2] * f0 - p_CnT[0] * f2)
        F_T[2] = F_W[2] - (p_CnT[0] * f1 - p_CnT[1] * f0)
        F_T[3], F_T[4], F_T[5] = f0, f1, f2
        F_on = np.empty(6)
        _in_frame(R_TdW, F_T, F_on, False)
        W = np.empty(6)
        for k in range(6):
            e_F = F_des[k] + F_on[k]  # F_desired − F_press, F_press = −F_on
            if not saturated:
                limit = gains6[4, k]
                I_m[k] = min(max(I_m[k] + gains6[1, k] * e_X[k] * period, -limit), limit)
                I_f[k] = min(max(I_f[k] + ki_force * e_F * period, -limit), limit)
            I_m[k] *= 1.0 - S[k]
            I_f[k] *= S[k]
            W_m = gains6[0, k] * e_X[k] + I_m[k] + gains6[2, k] * (V_des[k] - V_T[k])
            W_f = F_des[k] + kf * e_F + I_f[k] - gains6[3, k] * V_T[k]
            W[k] = S[k] * W_f + (1.0 - S[k]) * W_m
        W_W = np.empty(6)
        _in_frame(R_TdW, W, W_W, True)
        tau += matvec(J_T.T, W_W)
        if null_damping > 0.0:
            # Damping in the null space of J_WTᵀ (empty for a 6-DoF arm away from singularities).
            # N v = v − J_Tᵀ (J_T J_Tᵀ + 10⁻⁶ I)⁻¹ J_T v, N not formed.
            damped = null_damping * v
            tau -= damped - matvec(J_T.T, damped_gram_solve(J_T, 1e-6, matvec(J_T, damped)))
        if damping_rate > 0.0:
            # On the deviation from v_ref = J_Tᵀ (J_T J_Tᵀ + λ² I)⁻¹ V_WT_desired, the desired motion's joint velocity.
            v_ref = np.zeros(n)
            moving = False
            for k in range(6):
                if V_des_W[k] != 0.0:
                    moving = True
            if moving:
                v_ref = matvec(J_T.T, damped_gram_solve(J_T, _DLS_DAMPING**2, V_des_W))
            for c in range(n):
                tau[c] -= damping_rate * mass_diagonal[c] * (v[c] - v_ref[c])
    for c in range(n):
        tau_out[c] = min(max(tau[c], -effort[c]), effort[c])


_CONTROL_CONSTANTS = (
    ("use_chain", "b0"),
    *CHAIN_SLOTS,
    ("inertia_on", "b0"),
    *INERTIA_SLOTS,
    ("gravity_vector", "f1"),
    ("X_FC0", "f2"),
    ("X_CnT", "f2"),
    ("p_F_centroid", "f1"),
    ("weight_W", "f1"),
    ("p_C0Cn_straight", "f1"),
    ("gains6", "f2"),
    ("scalars", "f1"),
    ("effort", "f1"),
)
"""`_control_step`'s arguments that a controller keeps from call to call, in its order, with their kinds
(`core.flat_arguments.pack`): what `_control_step_flat` reads from the packed buffers."""


@numba.njit(cache=True)
def _control_step_flat(
    q, v, valid, X_WCn, F_W, J_in, has_J, X_WTd, V_des_W, F_des, S_in, X_WF_given, J_F_given, generalized_gravity,
    mass_diagonal, tau_out, memory, floats, ints, flags, spec,
):  # fmt: skip
    """`_control_step` with the arguments of `_CONTROL_CONSTANTS` read from `core.flat_arguments.pack`'s buffers
    (a call unboxes 21 arguments instead of 38); the others as `_control_step` takes them, in its order. The arrays
    are passed on without their owners (`core.flat_arguments.borrowed`: no reference counting on the way down)."""
    q, v, X_WCn, F_W, J_in = borrowed(q), borrowed(v), borrowed(X_WCn), borrowed(F_W), borrowed(J_in)
    X_WTd, V_des_W, F_des, S_in = borrowed(X_WTd), borrowed(V_des_W), borrowed(F_des), borrowed(S_in)
    X_WF_given, J_F_given = borrowed(X_WF_given), borrowed(J_F_given)
    generalized_gravity, mass_diagonal = borrowed(generalized_gravity), borrowed(mass_diagonal)
    tau_out, memory = borrowed(tau_out), borrowed(memory)
    floats, ints, flags, spec = borrowed(floats), borrowed(ints), borrowed(flags), borrowed(spec)
    _control_step(
        q, v, valid, X_WCn, F_W, J_in, has_J, X_WTd, V_des_W, F_des, S_in, item(flags, spec, 0), X_WF_given,
        J_F_given, view3(floats, spec, 1), view1(ints, spec, 2), view2(floats, spec, 3), view1(ints, spec, 4),
        view1(ints, spec, 5), generalized_gravity, mass_diagonal, item(flags, spec, 6), view1(ints, spec, 7),
        view1(floats, spec, 8), view2(floats, spec, 9), view3(floats, spec, 10), view1(floats, spec, 11),
        view1(floats, spec, 12), view2(floats, spec, 13), view2(floats, spec, 14), view1(floats, spec, 15),
        view1(floats, spec, 16), view1(floats, spec, 17), view2(floats, spec, 18), view1(floats, spec, 19),
        view1(floats, spec, 20), tau_out, memory,
    )  # fmt: skip


class HybridPositionForceController(LeafSystem):
    """Raibert–Craig hybrid position/force control of the endpoint of a flexible link (see module docstring).

    .. pydrake_system::

        name: HybridPositionForceController
        input_ports:
        - arm_state
        - X_WCn
        - F_Cno_W
        - J_WCn
        - valid
        - X_WT_desired
        - V_WT_desired
        - F_desired_T
        - force_selection
        - X_WCn_vector (optional)
        - F_Cno_W_vector (optional)
        - J_WCn_vector (optional)
        - X_WT_desired_vector (optional)
        - task_vector (optional)
        output_ports:
        - actuation

    Args:
        control_plant: the arm's model (finalised, nq == nv), for gravity compensation and effort limits.
        flange_frame: the frame of `control_plant` to which the link's base is fixed.
        X_FC0: pose of the link base {C0} in the flange frame.
        link: if given, the link's own weight (q L, at the middle of the undeformed link) is compensated too,
            through the flange; the arm-only control plant does not know about it.
        X_CnT: task frame T in the endpoint frame (e.g. a rotation so that T's z is the pressing direction).
        gains: `HybridControllerGains`.
        force_selection: default 6-axis selection [rx, ry, rz, x, y, z] in T (True = force-controlled), used when
            the `force_selection` input is not connected.
        control_period: update period (s).

    Inputs: `arm_state` [q; v]; `X_WCn` (RigidTransform); `F_Cno_W` (SpatialForce, on the link, about Cno, world
    components); `J_WCn` (6 × n ndarray, rows [ω; v]; optional: when unconnected it is computed from the control
    plant for the point of the flange body at X_WCn's origin); `valid` (1 = the estimates may be used);
    `X_WT_desired` (RigidTransform); `V_WT_desired` (6, [ω; v] of T in world, optional, default zero);
    `F_desired_T` (6, the press wrench [m; f] at T's origin in T_desired axes); `force_selection` (6, 0/1,
    optional). `X_WCn_vector` ([p (3); R row-major (9)]), `F_Cno_W_vector` ([torque; force]) and `J_WCn_vector`
    (6·n, column-major): the same estimates as vectors (`FlexibleLinkSensor`'s C++ outputs); each, when connected,
    is read instead of its Drake-typed twin, which may then be left unconnected; likewise `X_WT_desired_vector`
    ([p (3); R row-major (9)], `TaskScheduleSource`'s C++ output) for `X_WT_desired`. `task_vector`
    (`TASK_VECTOR_SIZE`, the rows of `control.task_schedule.TASK_VECTOR_LAYOUT`: `TaskScheduleSource`'s, offered by
    a schedule that never turns T), when connected, is read instead of `V_WT_desired`, `F_desired_T`,
    `force_selection` and `X_WT_desired_vector` (one read for the four).
    Output: `actuation` (n, N·m), saturated at the control plant's effort limits: the `tau` state group.

    Discrete state, one named group per quantity (read them with `state_group`; in the context `tau` is Drake's
    group 0 and the others, concatenated in this order, group 1: one state access per update); wrench-like
    6-vectors are in Drake's [rotation; translation] order, in the axes of the desired task frame unless said
    otherwise:

    - `tau` (n, N·m): the torque of the last update, saturated; served as `actuation`.
    - `motion_integral` (6, [N·m; N]): the motion axes' clamped integral term K_i ∫e_X.
    - `force_integral` (6, [N·m; N]): the force axes' clamped integral term k_i ∫(F_desired − F_press).
    - `q_hold` (n, rad): the joint positions held while the estimates are invalid.
    - `hold_active` (1, 0/1): 1 while the joint hold runs (the estimates are invalid).
    - `last_selection` (6, 0/1): the force selection of the last valid update (the hold keeps pressing on its axes).
    - `p_FT` (3, m): T's origin in the flange frame at the last valid update (where the hold presses).
    - `deflection` (6, [rad; m]): the low-passed deflection of the estimated X_WCn from the rigid pose: rotation
      vector, then position offset, both in world.
    - `filter_initialised` (1, 0/1): 1 once `deflection` holds a measurement (from the first periodic update).
    """

    STATE_GROUPS = (
        "tau",
        "motion_integral",
        "force_integral",
        "q_hold",
        "hold_active",
        "last_selection",
        "p_FT",
        "deflection",
        "filter_initialised",
    )

    def __init__(
        self,
        control_plant: MultibodyPlant,
        *,
        flange_frame: Frame,
        X_FC0: RigidTransform,
        link: FlexibleLinkParams | None = None,
        X_CnT: RigidTransform | None = None,
        gains: HybridControllerGains | None = None,
        force_selection: typing.Sequence[bool] = (False, False, False, False, False, True),
        control_period: float = 1e-3,
    ) -> None:
        super().__init__()
        if not control_plant.is_finalized():
            raise ValueError("HybridPositionForceController: control_plant must be finalised")
        if not control_period > 0:
            raise ValueError(f"HybridPositionForceController: control_period={control_period!r}; expected > 0")
        selection = np.asarray(force_selection, dtype=float)
        if selection.shape != (6,):
            raise ValueError(
                f"HybridPositionForceController: force_selection={force_selection!r}; expected 6 flags "
                "[rx, ry, rz, x, y, z]"
            )
        self._gains = gains or HybridControllerGains()
        self._gains.validate()
        self._plant = control_plant
        self._plant_context = control_plant.CreateDefaultContext()
        self._n = control_plant.num_velocities()
        if control_plant.num_positions() != self._n:
            raise ValueError("HybridPositionForceController: the control plant must have nq == nv (an arm)")
        if not isinstance(flange_frame, Frame):
            raise ValueError(
                f"HybridPositionForceController: flange_frame={flange_frame!r}; expected a Frame of control_plant "
                "(control_plant.GetFrameByName(name))"
            )
        if flange_frame.GetParentPlant() is not control_plant:
            raise ValueError(
                f"HybridPositionForceController: flange_frame {flange_frame.scoped_name().get_full()!r} belongs to "
                "another plant; expected a frame of control_plant"
            )
        self._flange = flange_frame
        self._X_FC0 = RigidTransform(X_FC0)
        # The link's weight, as a force at its undeformed centroid, in the flange frame.
        self._link_weight = 0.0 if link is None else link.mass
        self._p_F_link_centroid = X_FC0 @ np.array([0.0 if link is None else 0.5 * link.length, 0.0, 0.0])
        self._gravity_W = control_plant.gravity_field().gravity_vector()
        self._X_CnT = X_CnT or RigidTransform()
        self._default_selection = selection
        self._effort = self._effort_limits(control_plant)
        self._period = control_period
        g = self._gains
        self._kp = np.array([g.kp_rotation] * 3 + [g.kp_translation] * 3)
        self._ki = np.array([g.ki_rotation] * 3 + [g.ki_translation] * 3)
        self._kd = np.array([g.kd_rotation] * 3 + [g.kd_translation] * 3)
        self._df = np.array([g.force_damping_rotation] * 3 + [g.force_damping_translation] * 3)
        self._ilim = np.array([g.integral_limit_moment] * 3 + [g.integral_limit_force] * 3)

        n = self._n
        self._arm_state = self.DeclareVectorInputPort("arm_state", 2 * n)
        self._X_WCn = self.DeclareAbstractInputPort("X_WCn", Value(RigidTransform()))
        self._F_Cno_W = self.DeclareAbstractInputPort("F_Cno_W", Value(SpatialForce.Zero()))
        self._J_WCn = self.DeclareAbstractInputPort("J_WCn", AbstractValue.Make(np.zeros((6, n))))
        self._valid = self.DeclareVectorInputPort("valid", 1)
        self._X_WT_desired = self.DeclareAbstractInputPort("X_WT_desired", Value(RigidTransform()))
        self._V_WT_desired = self.DeclareVectorInputPort("V_WT_desired", 6)
        self._F_desired_T = self.DeclareVectorInputPort("F_desired_T", 6)
        self._selection = self.DeclareVectorInputPort("force_selection", 6)
        self._X_WCn_vector = self.DeclareVectorInputPort("X_WCn_vector", 12)
        self._F_Cno_W_vector = self.DeclareVectorInputPort("F_Cno_W_vector", 6)
        self._J_WCn_vector = self.DeclareVectorInputPort("J_WCn_vector", 6 * n)
        self._X_WT_desired_vector = self.DeclareVectorInputPort("X_WT_desired_vector", 12)
        self._task_vector = self.DeclareVectorInputPort("task_vector", TASK_VECTOR_SIZE)
        # Which optional inputs have a value, as first seen in a context: one cache entry computed once per context
        # (it depends on nothing), so that a connected input is read without a `HasValue` at every update (0.6 µs
        # each). Having a value never ends (a connection is fixed, a fixed value cannot be removed); an input
        # without one is asked again at every update, so a value fixed later is seen.
        self._optional = (self._X_WCn_vector, self._F_Cno_W_vector, self._J_WCn_vector, self._J_WCn,
                          self._V_WT_desired, self._selection, self._X_WT_desired_vector,
                          self._task_vector)  # fmt: skip
        self._present = self.DeclareCacheEntry(
            "optional_inputs_present",
            ValueProducer(
                allocate=lambda: AbstractValue.Make(()),
                calc=lambda c, value: value.set_value(tuple(port.HasValue(c) for port in self._optional)),
            ),
            prerequisites_of_calc={self.nothing_ticket()},
        )
        fc = self._gains.deflection_filter_hz
        self._filter_alpha = 1.0 if (fc == 0 or link is None) else 1.0 - np.exp(-2.0 * np.pi * fc * control_period)
        self._p_C0Cn_straight = np.array([0.0 if link is None else link.length, 0.0, 0.0])
        # The discrete state groups (class docstring), all starting at zero: `tau` its own (served by C++ as
        # `actuation`), the others one vector (`_control_step`'s `memory`: one state access per update).
        self._tau = self.DeclareDiscreteState(n)
        sizes = {"motion_integral": 6, "force_integral": 6, "q_hold": n, "hold_active": 1, "last_selection": 6,
                 "p_FT": 3, "deflection": 6, "filter_initialised": 1}  # fmt: skip
        self._memory = self.DeclareDiscreteState(sum(sizes.values()))
        self._slices, start = {}, 0
        for name in self.STATE_GROUPS[1:]:
            self._slices[name] = slice(start, start + sizes[name])
            start += sizes[name]
        self._X_WTd = np.zeros((3, 4), order="F")  # the target pose as [R | p], filled from its vector input
        self._world = control_plant.world_frame()
        # The flange's kinematics compiled, or Drake's (`_control_step`'s kinematics arguments).
        self._chain = serial_chain_from_plant(control_plant, flange_frame)
        self._X_WF = np.zeros((3, 4))
        self._J_F = np.zeros((6, n))
        # Gravity and the mass matrix's diagonal compiled from the same pose pass where the bodies allow (every body
        # moving with the chain), else Drake's from Python (`_control_step`'s inertia arguments).
        inertia = None if self._chain is None else chain_inertia_from_plant(control_plant, flange_frame)
        self._compiled_inertia = inertia is not None
        self._no_gravity = np.zeros(n)
        # `_control_step`'s constant arguments by name, packed once (`_CONTROL_CONSTANTS`).
        named = {
            "use_chain": self._chain is not None,
            "inertia_on": self._compiled_inertia,
            "gravity_vector": np.asarray(self._gravity_W, dtype=float),
            "X_FC0": np.ascontiguousarray(self._X_FC0.GetAsMatrix34()),
            "X_CnT": np.ascontiguousarray(self._X_CnT.GetAsMatrix34()),
            "p_F_centroid": np.asarray(self._p_F_link_centroid, dtype=float),
            "weight_W": self._link_weight * np.asarray(self._gravity_W, dtype=float),
            "p_C0Cn_straight": self._p_C0Cn_straight,
            "gains6": np.stack([self._kp, self._ki, self._kd, self._df, self._ilim]),
            "scalars": np.array(
                [
                    self._filter_alpha,
                    g.kf,
                    g.ki_force,
                    control_period,
                    g.hold_kp,
                    g.hold_kd,
                    g.joint_damping_rate,
                    g.null_space_damping,
                ],
                dtype=float,
            ),
            "effort": self._effort,
        }
        chain, empty = self._chain, flat_arguments.empty  # the slots a step without them never reads: empty
        named.update(empty(CHAIN_SLOTS) if chain is None else flat_arguments.named(CHAIN_SLOTS, chain.arrays))
        named.update(empty(INERTIA_SLOTS) if inertia is None else flat_arguments.named(INERTIA_SLOTS, inertia.arrays))
        self._constants = flat_arguments.pack(_CONTROL_CONSTANTS, named).arguments()
        self._no_J = np.zeros(6 * n)  # placeholders of the inputs a step does not read
        self._no_mass = np.zeros(n)
        self._X_rest = np.asfortranarray(RigidTransform().GetAsMatrix34())  # the layout pydrake returns
        self._X_rest_vector = np.concatenate([np.zeros(3), np.eye(3).ravel()])
        self.DeclarePeriodicDiscreteUpdateEvent(control_period, 0.0, self._update)
        # The first torque is computed at initialisation, so the arm does not drop for one period.
        self.DeclareInitializationDiscreteUpdateEvent(self._initialize)
        self.DeclareStateOutputPort("actuation", self._tau)

    @staticmethod
    def _effort_limits(plant: MultibodyPlant) -> np.ndarray:
        limits = np.full(plant.num_velocities(), np.inf)
        for index in plant.GetJointActuatorIndices():
            actuator = plant.get_joint_actuator(index)
            limit = actuator.effort_limit()
            limits[actuator.joint().velocity_start()] = limit if np.isfinite(limit) and limit > 0 else np.inf
        return limits

    @property
    def gains(self) -> HybridControllerGains:
        return self._gains

    def state_group(self, state: Context | DiscreteValues, name: str) -> np.ndarray:
        """A copy of the discrete state group `name` (one of `STATE_GROUPS`, see the class docstring), from this
        system's context or from a DiscreteValues of it (e.g. `EvalUniquePeriodicDiscreteUpdate`'s result)."""
        if name not in self.STATE_GROUPS:
            raise ValueError(
                f"HybridPositionForceController: state group {name!r}; expected one of {self.STATE_GROUPS}"
            )
        values = state.get_discrete_state() if isinstance(state, Context) else state
        if name == "tau":
            return values.value(self._tau).copy()
        return values.value(self._memory)[self._slices[name]].copy()

    @staticmethod
    def _eval_or(port, context: Context, default, present: bool = False):
        """`port`'s value, or `default` if it has none (unconnected and not fixed); `present`: it is known to have
        one (`optional_inputs_present`). (HasValue evaluates the port; Eval then reads the cached value: an
        exception instead, for the unconnected case, costs ~50 µs.)"""
        return port.Eval(context) if present or port.HasValue(context) else default

    def _initialize(self, context: Context, discrete_state: DiscreteValues) -> None:
        """`_update` at initialisation, with the deflection filter left uninitialised: every initialisation
        update is computed from the same, not yet initialised context, so sampled inputs (gauge strains, the held
        gravity) may still read their zeros here. The first periodic update starts the filter from the measured
        deflection instead."""
        self._update(context, discrete_state)
        discrete_state.get_mutable_value(self._memory)[self._slices["filter_initialised"]] = 0.0

    def _update(self, context: Context, discrete_state: DiscreteValues) -> None:
        """One control step. `discrete_state` holds the current state on entry (LeafSystem initialises it from the
        context; Drake's in/out argument): `_control_step` updates the groups the step changes in place, and a group
        it does not touch keeps its value (while invalid: the integrators, `last_selection`, `p_FT` and the filter
        are frozen). Inputs that the step does not use are not read (the estimates while invalid, the schedule's
        targets during a hold without force axes); the first update in a context asks every optional input once
        whether it has a value (`optional_inputs_present`), which evaluates what is connected to it."""
        n = self._n
        state = self._arm_state.Eval(context)
        plant, pc = self._plant, self._plant_context
        compiled = self._compiled_inertia  # gravity and the mass diagonal in `_control_step`: no Drake call here
        if not compiled:
            plant.SetPositions(pc, state[:n])
        if self._chain is None:
            self._X_WF[:] = self._flange.CalcPoseInWorld(pc).GetAsMatrix34()
            self._J_F[:] = plant.CalcJacobianSpatialVelocity(
                pc, JacobianWrtVariable.kV, self._flange, _ZERO3, self._world, self._world
            )
        gravity = self._no_gravity if compiled else plant.CalcGravityGeneralizedForces(pc)
        valid = self._valid.Eval(context)[0] > 0.5
        xd = discrete_state
        X_WCn, F_W, J, has_J = self._X_rest_vector, _ZERO6, self._no_J, False
        V_des, S, mass = _ZERO6, _ZERO6, self._no_mass
        memory = xd.get_mutable_value(self._memory)
        present = self._present.Eval(context)
        # The targets are read while valid and while a hold presses on its last force axes.
        uses_targets = valid or bool(np.any(memory[self._slices["last_selection"]] > 0.5))
        task = self._eval_or(self._task_vector, context, None, present[7]) if uses_targets else None
        if valid:  # the vector inputs where connected (no Python upstream), else the Drake-typed ones
            X_WCn = self._eval_or(self._X_WCn_vector, context, None, present[0])
            if X_WCn is None:
                X = self._X_WCn.Eval(context)
                X_WCn = np.concatenate([X.translation(), X.rotation().matrix().ravel()])
            F_W = self._eval_or(self._F_Cno_W_vector, context, None, present[1])
            if F_W is None:
                F_W = self._F_Cno_W.Eval(context).get_coeffs()
            J = self._eval_or(self._J_WCn_vector, context, None, present[2])
            if J is None:
                J = self._eval_or(self._J_WCn, context, None, present[3])
                J = self._no_J if J is None else np.ravel(np.asarray(J, dtype=float), order="F")
            has_J = J is not self._no_J
            if task is None:
                V_des = self._eval_or(self._V_WT_desired, context, _ZERO6, present[4])
                S = self._eval_or(self._selection, context, self._default_selection, present[5])
            else:
                V_des, S = task[_TASK["V_WT_desired"]], task[_TASK["force_selection"]]
            if self._gains.joint_damping_rate and not compiled:
                mass = plant.CalcMassMatrix(pc).diagonal().copy()
        X_WTd, F_des = self._X_rest, _ZERO6
        if uses_targets:
            if task is None:
                X = self._eval_or(self._X_WT_desired_vector, context, None, present[6])
                F_des = self._F_desired_T.Eval(context)
            else:
                X, F_des = task[_TASK["X_WT_desired_vector"]], task[_TASK["F_desired_T"]]
            if X is None:
                X_WTd = self._X_WT_desired.Eval(context).GetAsMatrix34()
            else:  # [R | p], as GetAsMatrix34 (column-major, as pydrake returns it: one compiled specialisation)
                X_WTd = self._X_WTd
                X_WTd[:, :3] = X[3:12].reshape(3, 3)
                X_WTd[:, 3] = X[:3]
        _control_step_flat(
            state[:n], state[n:], valid, X_WCn, F_W, J, has_J, X_WTd, V_des, F_des, S, self._X_WF, self._J_F,
            gravity, mass, xd.get_mutable_value(self._tau), memory, *self._constants,
        )  # fmt: skip
