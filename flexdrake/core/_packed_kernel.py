"""The single-sample estimate as one compiled (numba) kernel: the hot path of the Drake systems.

It computes exactly what `LinkEstimator.estimate` computes for one sample in the common cases (series order,
every reading finite and in range, a bend the series holds), from the constant matrices the numpy estimator builds
at construction (`LinkEstimator._kernel_constants`), so there is one set of equations with two evaluations: the
numpy one (the reference, batched) and this one (one sample, no numpy call overhead). The common cases include a
moving arm's: the body-force model of a clamp that accelerates and rotates (docs/math.md section 3.8: the uniform
part as gravity g − a_C0, the rotational part by the numpy path's own quadrature on the estimated shape), and
readings that fail the consistency test (section 3.7), which are re-fitted without the one station that explains
them (the numpy path's pattern matrices) or declared invalid. Anything else (a dropped or over-range reading, a
non-finite tare difference, a bend beyond the series' limit) it hands back to the numpy path (`status` GENERAL).
`tests/core/test_packed_kernel.py` holds the two equal.

`sensor_step` is the fused sensor's whole update in one call (`flexdrake.systems.link_sensor.FlexibleLinkSensor`):
the arm's kinematics (`core.serial_chain.flange_kinematics`, or the flange's pose and Jacobian given), gravity in
{C0}, `estimate_one`, and the composition with the arm (X_WCn, the wrench in the world, J_WCn), written into one
state vector (`sensor_state_layout`).

Compiled with `cache=True` (the machine code is kept in the folder `core._kernel_cache` names after the kernels'
source, so a process does not recompile and an edit to any kernel module recompiles); the
kernels close over no array, as caching requires.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from flexdrake.core.flat_arguments import borrowed, item, view1, view2, view3
from flexdrake.core.gauge_bridges import bridge_reading
from flexdrake.core.imu_readout import IMU_STATE_SIZE, imu_sample
from flexdrake.core.joint_motion import filtered_joint_acceleration, joint_state_size
from flexdrake.core.serial_chain import CHAIN_SLOTS, jacobian_from_frames, joint_frames, motion_from_frames
from flexdrake.core.small_linalg import cholesky_factor, cholesky_solve

__all__ = [
    "ESTIMATE",
    "GENERAL",
    "GIVEN",
    "GRAVITY_ONLY",
    "INVALID",
    "OK",
    "SENSOR_CONSTANTS",
    "estimate_one",
    "read_plant_state",
    "sensor_state_layout",
    "sensor_step",
    "sensor_step_flat",
    "sensor_step_from_plant_state",
]

OK, GENERAL, INVALID = 0, 1, 2
"""Kernel status: the packed estimate is valid; the sample needs the numpy path (non-finite or over-range
readings, a bend beyond the series' limit); the sample is invalid (including readings that fail the consistency
test and that no single station explains)."""


@numba.njit(cache=True, fastmath=False)
def _rotation_from_vector(phi: np.ndarray, out: np.ndarray) -> None:
    """exp([φ]×) into out (3, 3), Rodrigues with the small-angle series (the same function as scipy's)."""
    t2 = phi[0] * phi[0] + phi[1] * phi[1] + phi[2] * phi[2]
    if t2 < 1e-12:  # Taylor series, as scipy's from_rotvec (to round-off at these angles)
        a = 1.0 - t2 / 6.0 + t2 * t2 / 120.0
        b = 0.5 - t2 / 24.0 + t2 * t2 / 720.0
    else:
        t = math.sqrt(t2)
        a = math.sin(t) / t
        b = (1.0 - math.cos(t)) / t2
    x, y, z = phi[0], phi[1], phi[2]
    out[0, 0] = 1.0 - b * (y * y + z * z)
    out[0, 1] = -a * z + b * x * y
    out[0, 2] = a * y + b * x * z
    out[1, 0] = a * z + b * x * y
    out[1, 1] = 1.0 - b * (x * x + z * z)
    out[1, 2] = -a * x + b * y * z
    out[2, 0] = -a * y + b * x * z
    out[2, 1] = a * x + b * y * z
    out[2, 2] = 1.0 - b * (x * x + y * y)


@numba.njit(cache=True)
def _feature_map(features: np.ndarray, W: np.ndarray, const: np.ndarray) -> np.ndarray:
    """const + featuresᵀ W (shape (K,)), skipping the zero features (most of a + a ⊗ a at small bends)."""
    y = const.copy()
    for f in range(features.shape[0]):
        v = features[f]
        if v != 0.0:
            for k in range(W.shape[1]):
                y[k] += v * W[f, k]
    return y


@numba.njit(cache=True)
def _fit(strains: np.ndarray, fit_T: np.ndarray, a: np.ndarray) -> None:
    """a (M,) ← strains (3 N_e,) @ fit_T (3 N_e, M): `CurvatureFit.fit` for one station pattern."""
    M = fit_T.shape[1]
    for m in range(M):
        a[m] = 0.0
    for j in range(strains.shape[0]):
        e = strains[j]
        for m in range(M):
            a[m] += e * fit_T[j, m]


@numba.njit(cache=True)
def _residual_ratio(
    strains: np.ndarray,
    a: np.ndarray,
    reconstruction: np.ndarray,
    skip: int,
    sizes: np.ndarray,
    chi2_table: np.ndarray,
    strain_noise: float,
) -> float:
    """`CurvatureFit.residual_ratio` for one sample: every station used but `skip` (−1: none); max over the
    components k of χ²_k / c(dof_k), components without redundancy (dof_k ≤ 0) contributing 0."""
    n3 = strains.shape[0]
    M = a.shape[0]
    chi2 = np.zeros(3)
    for j in range(n3):
        if j // 3 == skip:
            continue
        predicted = 0.0
        for m in range(M):
            predicted += a[m] * reconstruction[m, j]
        r = strains[j] - predicted
        chi2[j % 3] += r * r
    used = n3 // 3 - (1 if skip >= 0 else 0)
    ratio = 0.0
    for k in range(3):
        dof = used - sizes[k]
        if dof > 0:
            ratio = max(ratio, chi2[k] / (strain_noise * strain_noise) / chi2_table[dof])
    return ratio


@numba.njit(cache=True)
def estimate_one(
    strains: np.ndarray,
    gravity: np.ndarray,
    tare: np.ndarray,
    motion: np.ndarray,
    mode: int,
    saturation: float,
    fit_T: np.ndarray,
    reconstruction: np.ndarray,
    sizes: np.ndarray,
    chi2_table: np.ndarray,
    strain_noise: float,
    test_consistency: bool,
    isolation_T: np.ndarray,
    isolation_ok: np.ndarray,
    theta_map: np.ndarray,
    series_power: float,
    series_coef: float,
    series_limit: float,
    forms_W: np.ndarray,
    forms_const: np.ndarray,
    integ_W: np.ndarray,
    integ_const: np.ndarray,
    arm: np.ndarray,
    mass_per_length: float,
    inv_ce: np.ndarray,
    scale: np.ndarray,
    axial_weight: float,
    length: float,
    reach: float,
    motion_W: np.ndarray,
    motion_const: np.ndarray,
    motion_weights: np.ndarray,
    motion_lagrange: np.ndarray,
    contact_force: float,
    out: np.ndarray,
) -> tuple[int, float, float, bool]:
    """One sample: `out` (24,) ← [p_C0Cno (3), R_C0Cn row-major (9), F_Cno_Cn (6), F_Cno_C0 (6)].

    Args:
        strains (3 N_e,), gravity (3,) in {C0} (mode 2), tare (3 N_e,) (mode 1); motion: the clamp's motion
        [a_C0, ω, α] in {C0} (9,) (mode 2), or empty for a clamp at rest; mode 0 none, 1 tare, 2 model;
        saturation: full scale (strain), or inf; reach: the farthest a valid tip may lie from the clamp (m; inf
        for first order); motion_W, motion_const, motion_weights, motion_lagrange: the body-force quadrature (the
        position forms at D + 1 Chebyshev points, its nodes' weights, the Lagrange matrix (K, D + 1) from those
        points to its K nodes), needed with a motion only; contact_force: the contact gate's threshold
        (N; inf: off): a sample moving with the clamp whose compensated estimate has |(F_y, F_z)| of F_Cno_C0
        above it is estimated with gravity alone (`held_by_contact`; the wrench is linear in the body-force
        strains, so both come from one fit and one shape); the rest: `LinkEstimator._kernel_constants`.
    Returns:
        (status, residual ratio, series error estimate (m), held by a contact); the ratio is that of the fit on
        every station (the numpy path's `residual_ratio`, taken before any station is isolated).
    """
    n3 = strains.shape[0]
    N = n3 // 3
    for j in range(n3):
        if not (abs(strains[j]) < saturation):  # NaN, ±inf or over range: the numpy path drops the station
            return GENERAL, 0.0, 0.0, False
    M = fit_T.shape[1]
    a = np.empty(M)
    _fit(strains, fit_T, a)
    # The readings' consistency test; an inconsistent sample is re-fitted without the one station that explains
    # it (`LinkEstimator._isolate_station`), else invalid.
    ratio = 0.0
    skip = -1
    if test_consistency:
        ratio = _residual_ratio(strains, a, reconstruction, -1, sizes, chi2_table, strain_noise)
        if ratio > 1.0:
            largest = max(sizes[0], max(sizes[1], sizes[2]))
            if N - 1 <= largest:  # no redundancy left to confirm a re-fit
                return INVALID, ratio, 0.0, False
            candidate = np.empty(M)
            found = 0
            for j in range(N):
                if not isolation_ok[j]:  # too few or too ill-conditioned stations without j: no fit
                    continue
                _fit(strains, isolation_T[j], candidate)
                if _residual_ratio(strains, candidate, reconstruction, j, sizes, chi2_table, strain_noise) <= 1.0:
                    found += 1
                    skip = j
                    for m in range(M):
                        a[m] = candidate[m]
                    if found > 1:  # ambiguous
                        return INVALID, ratio, 0.0, False
            if found != 1:
                return INVALID, ratio, 0.0, False
    # Truncation error estimate of the series: L θ^p / c with θ the largest |Θ| at the stations and the tip.
    P = theta_map.shape[1] // 3
    theta2 = 0.0
    for q in range(P):
        t = 0.0
        for c in range(3):
            v = 0.0
            for m in range(M):
                v += a[m] * theta_map[m, 3 * q + c]
            t += v * v
        theta2 = max(theta2, t)
    series_error = length * math.sqrt(theta2) ** series_power / series_coef
    if series_error > series_limit:
        return GENERAL, ratio, series_error, False
    # Features [a, a_m a_k for m ≤ k] and the forms: positions and rotation vectors at the stations and the tip
    # (the forms' rows of a ⊗ a folded by symmetry, `estimator.fold_quadratic_rows`).
    F = M + M * (M + 1) // 2
    features = np.empty(F)
    for m in range(M):
        features[m] = a[m]
    f = M
    for m in range(M):
        for k in range(m, M):
            features[f] = a[m] * a[k]
            f += 1
    K = forms_W.shape[1]
    y = _feature_map(features, forms_W, forms_const)
    S = K // 6  # evaluation points: stations 0..N-1, then the tip
    p = np.empty((S, 3))
    R = np.empty((S, 3, 3))
    phi = np.empty(3)
    for s in range(S):
        for c in range(3):
            p[s, c] = y[6 * s + c]
            phi[c] = y[6 * s + 3 + c]
        _rotation_from_vector(phi, R[s])
    # Strains due to the endpoint load.
    delta = np.empty(n3)
    for j in range(n3):
        delta[j] = strains[j]
    gate = mode == 2 and motion.shape[0] == 9 and contact_force < math.inf
    delta_g = np.empty(n3 if gate else 0)  # the strains' endpoint part with gravity alone, for the contact gate
    if mode == 1:
        for j in range(n3):
            delta[j] -= tare[j]
            if not math.isfinite(delta[j]):
                return GENERAL, ratio, series_error, False
    elif mode == 2:
        moving = motion.shape[0] == 9
        for c in range(3):
            if not math.isfinite(gravity[c]):
                return INVALID, ratio, series_error, False
        if moving:
            for c in range(9):
                if not math.isfinite(motion[c]):
                    return INVALID, ratio, series_error, False
        int_p = _feature_map(features, integ_W, integ_const)
        # The uniform load q (g − a_C0): the self-weight term with that gravity (EndpointWrenchSolver.
        # self_weight_strains).
        g0, g1, g2 = gravity[0], gravity[1], gravity[2]
        if moving:
            g0, g1, g2 = g0 - motion[0], g1 - motion[1], g2 - motion[2]
        qg0, qg1, qg2 = mass_per_length * g0, mass_per_length * g1, mass_per_length * g2
        body = np.empty((N, 3))  # the body-force moment at each station, in {C0}
        for i in range(N):
            l0 = int_p[3 * i] - arm[i] * p[i, 0]
            l1 = int_p[3 * i + 1] - arm[i] * p[i, 1]
            l2 = int_p[3 * i + 2] - arm[i] * p[i, 2]
            body[i, 0] = l1 * qg2 - l2 * qg1  # lever × (q g), in {C0}
            body[i, 1] = l2 * qg0 - l0 * qg2
            body[i, 2] = l0 * qg1 - l1 * qg0
            if gate:  # the same term with gravity alone (the gate's estimate: that of a clamp at rest)
                h0 = mass_per_length * gravity[0]
                h1 = mass_per_length * gravity[1]
                h2 = mass_per_length * gravity[2]
                b0, b1, b2 = l1 * h2 - l2 * h1, l2 * h0 - l0 * h2, l0 * h1 - l1 * h0
                for c in range(3):
                    delta_g[3 * i + c] = (
                        strains[3 * i + c] - (R[i, 0, c] * b0 + R[i, 1, c] * b1 + R[i, 2, c] * b2) * (inv_ce[c])
                    )
        if moving:
            # The rotational part: −q Σ_k W[i, k] (p_k − p_i) × (α × p_k + ω × (ω × p_k)) over the quadrature's
            # nodes on the estimated shape (EndpointWrenchSolver.rotating_frame_strains).
            w0, w1, w2 = motion[3], motion[4], motion[5]
            al0, al1, al2 = motion[6], motion[7], motion[8]
            ww = w0 * w0 + w1 * w1 + w2 * w2
            # The shape at the nodes: the positions are polynomials of degree D in s, so they are evaluated at
            # D + 1 Chebyshev points (the forms' columns) and interpolated (exactly, Lagrange) to the nodes.
            Kc = motion_W.shape[1]
            pc = motion_const.copy()
            for f in range(F):
                v = features[f]
                if v != 0.0:
                    for k in range(Kc):
                        pc[k] += v * motion_W[f, k]
            nodes, points = motion_lagrange.shape[0], motion_lagrange.shape[1]
            pm = np.zeros(3 * nodes)
            for k in range(nodes):
                for j in range(points):
                    w = motion_lagrange[k, j]
                    pm[3 * k] += w * pc[3 * j]
                    pm[3 * k + 1] += w * pc[3 * j + 1]
                    pm[3 * k + 2] += w * pc[3 * j + 2]
            acc = np.empty((nodes, 3))
            for k in range(nodes):
                x0, x1, x2 = pm[3 * k], pm[3 * k + 1], pm[3 * k + 2]
                wp = w0 * x0 + w1 * x1 + w2 * x2
                acc[k, 0] = (al1 * x2 - al2 * x1) + w0 * wp - ww * x0
                acc[k, 1] = (al2 * x0 - al0 * x2) + w1 * wp - ww * x1
                acc[k, 2] = (al0 * x1 - al1 * x0) + w2 * wp - ww * x2
            for i in range(N):
                m0 = m1 = m2 = 0.0
                for k in range(nodes):
                    w = motion_weights[i, k]
                    if w != 0.0:
                        d0, d1, d2 = pm[3 * k] - p[i, 0], pm[3 * k + 1] - p[i, 1], pm[3 * k + 2] - p[i, 2]
                        m0 += w * (d1 * acc[k, 2] - d2 * acc[k, 1])
                        m1 += w * (d2 * acc[k, 0] - d0 * acc[k, 2])
                        m2 += w * (d0 * acc[k, 1] - d1 * acc[k, 0])
                body[i, 0] -= mass_per_length * m0
                body[i, 1] -= mass_per_length * m1
                body[i, 2] -= mass_per_length * m2
        for i in range(N):
            for c in range(3):  # R_iᵀ m, per channel over C_e
                delta[3 * i + c] -= (R[i, 0, c] * body[i, 0] + R[i, 1, c] * body[i, 1] + R[i, 2, c] * body[i, 2]) * (
                    inv_ce[c]
                )
    # The wrench: equilibrated normal equations (CsᵀCs + ridge [+ axial prior]) x = Csᵀ Δε, F = scale x, over the
    # stations used (an isolated station carries no weight).
    n = N  # the tip's evaluation index
    A = np.zeros((6, 6))
    b = np.zeros(6)
    b_g = np.zeros(6)
    row = np.empty(6)
    for i in range(N):
        if i == skip:
            continue
        r0, r1, r2 = p[n, 0] - p[i, 0], p[n, 1] - p[i, 1], p[n, 2] - p[i, 2]
        for c in range(3):  # channel c of station i: (R_iᵀ column c) · [I | [r]×] / C_e, scaled
            u0, u1, u2 = R[i, 0, c] * inv_ce[c], R[i, 1, c] * inv_ce[c], R[i, 2, c] * inv_ce[c]
            row[0], row[1], row[2] = u0 * scale[0], u1 * scale[1], u2 * scale[2]
            # u · ([r]× f) = (u × r) · f ... written out: [r]× f = r × f, u·(r × f) = (u × r)·f
            row[3] = (u1 * r2 - u2 * r1) * scale[3]
            row[4] = (u2 * r0 - u0 * r2) * scale[4]
            row[5] = (u0 * r1 - u1 * r0) * scale[5]
            d = delta[3 * i + c]
            for k in range(6):
                b[k] += row[k] * d
                for m in range(6):
                    A[k, m] += row[k] * row[m]
            if gate:
                d = delta_g[3 * i + c]
                for k in range(6):
                    b_g[k] += row[k] * d
    for k in range(6):
        A[k, k] += 1e-14
    if axial_weight > 0.0:
        t0, t1, t2 = R[n, 0, 0] * scale[3], R[n, 1, 0] * scale[4], R[n, 2, 0] * scale[5]
        tt = (t0, t1, t2)
        for k in range(3):
            for m in range(3):
                A[3 + k, 3 + m] += axial_weight * tt[k] * tt[m]
    # A = CsᵀCs + ridge (+ the prior's rank one): symmetric positive definite, so a Cholesky factor, shared by the
    # gate's second right-hand side (LU, numpy's solve, only if the factor fails).
    L = np.empty((6, 6))
    spd = cholesky_factor(A, L)
    x = np.empty(6)
    if spd:
        cholesky_solve(L, b, x)
    else:
        x = np.linalg.solve(A, b)
    held = False
    if gate and math.hypot(x[4] * scale[4], x[5] * scale[5]) > contact_force:  # held by a contact: at rest
        held = True
        if spd:
            cholesky_solve(L, b_g, x)
        else:
            x = np.linalg.solve(A, b_g)
    for k in range(6):
        out[18 + k] = x[k] * scale[k]
    # Endpoint pose and the wrench in {Cn}: each 3-vector of F_C0 times R_n (row vector).
    for c in range(3):
        out[c] = p[n, c]
        for k in range(3):
            out[3 + 3 * c + k] = R[n, c, k]
    for half in range(2):
        for k in range(3):
            v = 0.0
            for c in range(3):
                v += out[18 + 3 * half + c] * R[n, c, k]
            out[12 + 3 * half + k] = v
    total = 0.0
    for k in range(24):
        total += out[k]
    limit = reach * (1.0 + 1e-9)  # the link's length (second order) or inf: the numpy path's rule
    if not math.isfinite(total) or out[0] ** 2 + out[1] ** 2 + out[2] ** 2 > limit * limit:
        return INVALID, ratio, series_error, False
    return OK, ratio, series_error, held


@numba.njit(cache=True)
def _clamp_motion_C0(w, o, X_WF, q, v, vdot, kinds, position_index, velocity_index, X_FC0, R_WC0, out) -> None:
    """out (9,) ← [a_C0, ω, α] of the clamp frame {C0} (C0 at X_FC0's origin, fixed to the flange), in {C0}, at
    (q, v, v̇), from the pose pass's joint axes w, origins o and X_WF (`serial_chain.motion_from_frames`)."""
    moving = np.empty(12)  # [ω, α, v, a] in the world
    p_FC0 = np.empty(3)
    for r in range(3):
        p_FC0[r] = X_FC0[r, 3]
    motion_from_frames(w, o, X_WF, q, v, vdot, kinds, position_index, velocity_index, p_FC0, moving)
    for r in range(3):
        out[r] = R_WC0[0, r] * moving[9] + R_WC0[1, r] * moving[10] + R_WC0[2, r] * moving[11]
        out[3 + r] = R_WC0[0, r] * moving[0] + R_WC0[1, r] * moving[1] + R_WC0[2, r] * moving[2]
        out[6 + r] = R_WC0[0, r] * moving[3] + R_WC0[1, r] * moving[4] + R_WC0[2, r] * moving[5]


@numba.njit(cache=True)
def _specific_force(motion: np.ndarray, gravity_C0: np.ndarray, readings: np.ndarray) -> None:
    """readings (6,) ← an ideal IMU's [m = a − g; ω] in {C0} from the clamp's motion [a_C0, ω, α] (9,)."""
    for r in range(3):
        readings[r] = motion[r] - gravity_C0[r]
        readings[3 + r] = motion[3 + r]


@numba.njit(cache=True)
def _clamp_frame(X_WF, X_FC0, gravity_W, R_WC0, gravity_C0) -> None:
    """R_WC0 (3, 3) ← R_WF R_FC0 and gravity_C0 (3,) ← R_WC0ᵀ gravity_W."""
    for r in range(3):
        for c in range(3):
            R_WC0[r, c] = X_WF[r, 0] * X_FC0[0, c] + X_WF[r, 1] * X_FC0[1, c] + X_WF[r, 2] * X_FC0[2, c]
    for r in range(3):
        gravity_C0[r] = R_WC0[0, r] * gravity_W[0] + R_WC0[1, r] * gravity_W[1] + R_WC0[2, r] * gravity_W[2]


@numba.njit(cache=True)
def _previous_sample_imu(
    q, v, time, period, fixed, kinds, axes, position_index, velocity_index, X_FC0, gravity_W, imu_params, imu_knots,
    imu_slopes, samples, imu_state, used,
) -> None:  # fmt: skip
    """used (9,) ← the clamp's motion of the previous sample from the ideal IMU's readings of that sample: its (q, v)
    from `samples` ([t, q, v] of the current sample, then of the previous one: `sensor_state_layout`'s
    `imu_arm_samples`; at a new instant the current record becomes the previous one, and the current one is
    (re)written at every call, so that a repeat at the same instant after the state changed, e.g. a user's state
    set between `Simulator.Initialize` and `AdvanceTo`, sees the new one) and v̇ = (v − v_previous) / `period` (the
    sample period T: the mean of the discrete plant's v̇ over its m steps, that step's v̇ at m = 1). Zeros, and no
    sample processed, when there is no previous sample one period before this one: at the first
    sample, and at the first one on the grid after an initialisation off it (whose v the plant has not stepped
    from: the port's v̇ there is not known either)."""
    nq, nv = q.shape[0], v.shape[0]
    width = 1 + nq + nv
    if time != samples[0]:  # a new instant: the current record becomes the previous
        for k in range(width):
            samples[width + k] = samples[k]
        samples[0] = time
    for k in range(nq):
        samples[1 + k] = q[k]
    for k in range(nv):
        samples[1 + nq + k] = v[k]
    previous = samples[width:]
    if not abs(time - previous[0] - period) <= 1e-6 * period:  # none, or not one period before (NaN: False)
        for k in range(9):
            used[k] = 0.0
        return
    q_p = previous[1 : 1 + nq]
    v_p = previous[1 + nq : width]
    vdot = np.empty(nv)
    for k in range(nv):
        vdot[k] = (v[k] - v_p[k]) / period
    n_joints = kinds.shape[0]
    w = np.empty((n_joints, 3))
    o = np.empty((n_joints, 3))
    X_WF = np.empty((3, 4))
    joint_frames(q_p, fixed, kinds, axes, position_index, w, o, X_WF)
    R_WC0 = np.empty((3, 3))
    gravity_C0 = np.empty(3)
    _clamp_frame(X_WF, X_FC0, gravity_W, R_WC0, gravity_C0)
    readings = np.empty(6)
    _clamp_motion_C0(w, o, X_WF, q_p, v_p, vdot, kinds, position_index, velocity_index, X_FC0, R_WC0, used)
    _specific_force(used, gravity_C0, readings)
    imu_sample(readings, gravity_C0, previous[0], imu_params, imu_knots, imu_slopes, imu_state, used)


GIVEN, ESTIMATE, GRAVITY_ONLY = 0, 1, 2
"""`sensor_step`'s `estimate` argument."""

SENSOR_SLOTS = (
    ("X_WCn", 12),
    ("F_Cno_W", 6),
    ("J_WCn", None),  # 6 n_v
    ("valid", 1),
    ("residual_ratio", 1),
    ("gravity_C0", 3),
    ("X_WC0", 12),
    ("X_C0Cn", 12),
    ("F_Cno_Cn", 6),
    ("F_Cno_C0", 6),
    ("has_valid", 1),
    ("strains", None),  # 3 N_e
    ("clamp_motion", 9),
    ("held_by_contact", 1),
    ("imu", None),  # IMU_STATE_SIZE with an IMU readout, else 0
    ("joints", None),  # joint_state_size(n_v) with a joint-motion readout, else 0
    ("gauge_readings", None),  # 3 N_e with the gauges' bridges in the update, else 0
    ("gauge_strains_true", None),  # 3 N_e likewise
    ("gauge_frozen", None),  # 3 N_e likewise
    ("imu_arm_samples", None),  # 2 (1 + n_q + n_v) with v̇ by difference (`imu_vdot_period`), else 0
)
"""The fused sensor's state vector, in order (`sensor_state_layout`)."""


def sensor_state_layout(
    num_velocities: int,
    num_stations: int,
    imu: bool = False,
    joints: bool = False,
    gauges: bool = False,
    imu_by_difference: bool = False,
    num_positions: int | None = None,
) -> dict[str, slice]:
    """{name: slice} of `sensor_step`'s state vector: `X_WCn` [p_WCno (3, m); R_WCn row-major (9)], `F_Cno_W` (6,
    [torque; force], on the link at Cno, world), `J_WCn` (6 n_v: the 6 × n_v Jacobian of the point Cn fixed to the
    flange, rows [ω; v], world, column-major), `valid` (1/0), `residual_ratio`, `gravity_C0` (3, m/s²), `X_WC0`
    (12, as X_WCn), then the held estimate (the layout of `flexdrake.systems.link_estimator`'s packed state):
    `X_C0Cn` (12), `F_Cno_Cn` (6), `F_Cno_C0` (6), `has_valid` (1 once a valid estimate is held) and `strains` (3
    N_e, those of the held estimate); then `clamp_motion` (9: the [a_C0, ω, α] in {C0} this sample used, zeros
    without a motion), `held_by_contact` (1 if the contact gate estimated this sample with gravity alone) and
    `imu` (the IMU readout's processing state, `imu_readout.IMU_STATE_SIZE` if `imu`, else empty) and `joints`
    (the joint-motion readout's, `joint_motion.joint_state_size` if `joints`); with `gauges` (the bridges applied
    in the update) `gauge_readings` (3 N_e: the gauges' reading of the last sample, faults and NaN included) and
    `gauge_strains_true` (3 N_e: the noise-free strains of that sample) and `gauge_frozen` (3 N_e: the stuck
    channels' frozen readings, `gauge_bridges.bridge_reading`'s memory); with `imu_by_difference` (the IMU's v̇
    by the difference of two samples' v, `sensor_step`'s `imu_vdot_period`) `imu_arm_samples` (2 (1 + n_q + n_v),
    `num_positions` = n_q: [t, q, v] of the current sample, then of the previous one, t NaN before a sample). The
    held estimate is `X_C0Cn`'s start to `strains`' end."""
    if imu_by_difference and (not imu or num_positions is None):
        raise ValueError("sensor_state_layout: imu_by_difference needs imu=True and num_positions")
    sizes = {
        "J_WCn": 6 * num_velocities,
        "strains": 3 * num_stations,
        "imu": IMU_STATE_SIZE if imu else 0,
        "joints": joint_state_size(num_velocities) if joints else 0,
        "gauge_readings": 3 * num_stations if gauges else 0,
        "gauge_strains_true": 3 * num_stations if gauges else 0,
        "gauge_frozen": 3 * num_stations if gauges else 0,
        "imu_arm_samples": 2 * (1 + num_positions + num_velocities) if imu_by_difference else 0,
    }
    out, start = {}, 0
    for name, size in SENSOR_SLOTS:
        size = size if size is not None else sizes[name]
        out[name] = slice(start, start + size)
        start += size
    return out


@numba.njit(cache=True)
def sensor_step(
    q, strains_in, motion, use_chain, X_WF_given, J_F_given, fixed, kinds, axes, position_index, velocity_index,
    X_FC0, gravity_W, imu_on, imu_readings, v, vdot, time, imu_params, imu_knots, imu_slopes, joints_on,
    joint_params, contact_force, bridge_params, bridge_noise,
    estimate, given_packed, given_valid, given_ratio, tare,
    mode, saturation, fit_T, reconstruction, sizes, chi2_table, strain_noise, test_consistency, isolation_T,
    isolation_ok, theta_map, series_power, series_coef, series_limit, forms_W, forms_const, integ_W, integ_const,
    arm, mass_per_length, inv_ce, scale, axial_weight, length, reach, motion_W, motion_const, motion_weights,
    motion_lagrange, imu_vdot_period,
    state,
):  # fmt: skip
    """The fused sensor's update on arrays, written into `state` (`sensor_state_layout`); returns (status, ratio).

    0. With `bridge_params` not empty (`gauge_bridges.GaugeBridges.kernel_params`), `strains_in` are the true
       strains of the sample: the gauges' reading of them (`gauge_bridges.bridge_reading`, with the sample's draws
       `bridge_noise`) is written into the state's `gauge_readings` (the true strains into `gauge_strains_true`)
       and estimated; else `strains_in` are the readings.
    1. The flange's pose X_WF and its origin's spatial Jacobian J_F at q: `flange_kinematics` on the chain (fixed,
       kinds, axes, position_index, velocity_index) if `use_chain`, else X_WF_given (3, 4) and J_F_given (6, n_v).
    2. X_WC0 = X_WF · X_FC0 (X_FC0 as [R | p] (3, 4)); gravity in {C0}, R_WC0ᵀ gravity_W. With `imu_on`, the clamp's
       motion from the IMU's `imu_readings` [m; ω] (6,) (or, if `v` (n_v,) is not empty, the ideal readings at C0
       from (q, v, `vdot`) on the chain: `serial_chain.motion_from_frames`) at `time` (`imu_sample` with
       `imu_params`, `imu_knots`, `imu_slopes` and the state's `imu` slot) replaces `motion`; the motion used is
       written into `clamp_motion`. With `imu_vdot_period` T > 0 (s: the sample period, a whole number m of the plant's
       discrete steps), `vdot` is not read: the ideal readings processed are the previous sample's, at (q, v) of
       that sample (the state's `imu_arm_samples`) and v̇ = (v − v_previous) / T, the mean of the discrete plant's
       v̇ over the m steps from that sample (at m = 1 its v̇ exactly; a mean accelerometer's at m > 1), and
       `imu_params` must ask for that sample's own motion (`aligned`): the motion of the previous sample, what an
       IMU readout that is not aligned uses, from a v̇ that needs no port of the plant (zeros at the first sample,
       as the readout's held motion). With `joints_on`, the motion from (q, v) and v̇ the filtered
       difference of v (`joint_motion.filtered_joint_acceleration` with `joint_params` and the state's `joints`
       slot).
    3. `estimate` 1 (`ESTIMATE`): `estimate_one` on the strains (gravity in {C0} from 2., `tare`, the clamp's
       motion (9,) or empty, the constants `mode` ... `motion_weights` in its order, the gate's
       `contact_force`, N or inf); a GENERAL status returns at
       once, with only `gravity_C0` written (the caller then takes the numpy path and calls again with `GIVEN`).
       `estimate` 2 (`GRAVITY_ONLY`): returns GENERAL at once likewise (for a caller without a kernel, order
       "exact", to read gravity in {C0} first). `estimate` 0 (`GIVEN`): the given estimate, `given_packed` (24,) if
       `given_valid`, with `given_ratio`.
    4. A valid estimate is held (with its strains); X_WCn = X_WC0 · X_C0Cn and F_Cno_W = blockdiag(R_WC0, R_WC0)
       F_Cno_C0 from the held one (an invalid sample composes the last valid estimate with the current q); J_WCn:
       J_F shifted to the point Cn fixed to the flange (v_Cn = v_Fo + ω × p_FoCn), column-major; `valid`,
       `residual_ratio`.
    """
    nv = J_F_given.shape[1]
    n3 = strains_in.shape[0]
    o_F = 12
    o_J = 18
    o_valid = o_J + 6 * nv
    o_ratio = o_valid + 1
    o_g = o_ratio + 1
    o_WC0 = o_g + 3
    o_held = o_WC0 + 12
    o_motion = o_held + 25 + n3
    o_gated = o_motion + 9
    o_imu = o_gated + 1
    o_joints = o_imu + (IMU_STATE_SIZE if imu_on else 0)
    o_readings = o_joints + (joint_state_size(nv) if joints_on else 0)
    o_arm_samples = o_readings + (3 * n3 if bridge_params.shape[0] > 0 else 0)
    strains = np.empty(n3)
    if bridge_params.shape[0] > 0:  # the gauges' bridges: the reading of the true strains of this sample
        readings = state[o_readings : o_readings + n3]
        frozen = state[o_readings + 2 * n3 : o_readings + 3 * n3]
        bridge_reading(strains_in, bridge_noise, time, bridge_params, frozen, readings)
        for j in range(n3):
            strains[j] = readings[j]
            state[o_readings + n3 + j] = strains_in[j]
    else:
        for j in range(n3):
            strains[j] = strains_in[j]
    X_WF = np.empty((3, 4))
    J_F = np.empty((6, nv))
    n_joints = kinds.shape[0]
    w = np.empty((n_joints, 3))  # the pose pass's joint axes and origins, for the Jacobian and the IMU alike
    o = np.empty((n_joints, 3))
    if use_chain:
        joint_frames(q, fixed, kinds, axes, position_index, w, o, X_WF)
        jacobian_from_frames(w, o, X_WF, kinds, velocity_index, J_F)
    else:
        X_WF[:, :] = X_WF_given
        J_F[:, :] = J_F_given
    R_WC0 = np.empty((3, 3))
    gravity_C0 = np.empty(3)
    _clamp_frame(X_WF, X_FC0, gravity_W, R_WC0, gravity_C0)
    for r in range(3):
        state[o_g + r] = gravity_C0[r]
    if imu_on:
        used = np.empty(9)
        readings = imu_readings
        if imu_vdot_period > 0.0:  # the previous sample's readings, v̇ by the difference of v
            _previous_sample_imu(
                q, v, time, imu_vdot_period, fixed, kinds, axes, position_index, velocity_index, X_FC0, gravity_W,
                imu_params, imu_knots, imu_slopes, state[o_arm_samples:], state[o_imu:], used,
            )  # fmt: skip
        else:
            if v.shape[0] > 0:  # the ideal IMU at C0 from the arm's (q, v, v̇): what Drake's Accelerometer reads
                readings = np.empty(6)
                _clamp_motion_C0(w, o, X_WF, q, v, vdot, kinds, position_index, velocity_index, X_FC0, R_WC0, used)
                _specific_force(used, gravity_C0, readings)
            imu_sample(readings, gravity_C0, time, imu_params, imu_knots, imu_slopes, state[o_imu:], used)
    elif joints_on:  # from the joints: v̇ the filtered difference of v, then the chain's motion of C0
        used = np.empty(9)
        accelerations = np.empty(v.shape[0])
        held_motion = filtered_joint_acceleration(v, time, joint_params, state[o_joints:], accelerations)
        _clamp_motion_C0(w, o, X_WF, q, v, accelerations, kinds, position_index, velocity_index, X_FC0, R_WC0, used)
        if joint_params[2] < 0.5:  # not aligned: this sample's motion is held, the previous one used
            for k in range(9):
                previous = held_motion[k]
                held_motion[k] = used[k]
                used[k] = previous
    else:
        used = motion
    for k in range(9):
        state[o_motion + k] = used[k] if used.shape[0] == 9 else 0.0
    status = OK
    if estimate == GRAVITY_ONLY:
        return GENERAL, 0.0
    held_by_contact = False
    if estimate == ESTIMATE:
        packed = np.empty(24)
        status, ratio, _, held_by_contact = estimate_one(
            strains, gravity_C0, tare, used, mode, saturation, fit_T, reconstruction, sizes, chi2_table,
            strain_noise, test_consistency, isolation_T, isolation_ok, theta_map, series_power, series_coef,
            series_limit, forms_W, forms_const, integ_W, integ_const, arm, mass_per_length, inv_ce, scale,
            axial_weight, length, reach, motion_W, motion_const, motion_weights, motion_lagrange, contact_force,
            packed,
        )  # fmt: skip
        if status == GENERAL:
            return status, ratio
        valid = status == OK
    else:
        packed = given_packed
        valid = given_valid
        ratio = given_ratio
        status = OK if valid else INVALID
    state[o_gated] = 1.0 if held_by_contact else 0.0
    held = state[o_held:]
    if valid:
        for k in range(24):
            held[k] = packed[k]
        held[24] = 1.0
        for j in range(n3):
            held[25 + j] = strains[j]
    # X_WC0, X_WCn = X_WC0 · X_C0Cn, F_Cno_W; p_FoCn_F = p_FC0 + R_FC0 p_C0Cn (the Jacobian's point).
    p_FCn = np.empty(3)
    for r in range(3):
        p = X_WF[r, 3] + X_WF[r, 0] * X_FC0[0, 3] + X_WF[r, 1] * X_FC0[1, 3] + X_WF[r, 2] * X_FC0[2, 3]
        state[o_WC0 + r] = p
        for c in range(3):
            state[o_WC0 + 3 + 3 * r + c] = R_WC0[r, c]
        state[r] = p + R_WC0[r, 0] * held[0] + R_WC0[r, 1] * held[1] + R_WC0[r, 2] * held[2]
        p_FCn[r] = X_FC0[r, 3] + X_FC0[r, 0] * held[0] + X_FC0[r, 1] * held[1] + X_FC0[r, 2] * held[2]
        for c in range(3):
            state[3 + 3 * r + c] = R_WC0[r, 0] * held[3 + c] + R_WC0[r, 1] * held[6 + c] + R_WC0[r, 2] * held[9 + c]
        state[o_F + r] = R_WC0[r, 0] * held[18] + R_WC0[r, 1] * held[19] + R_WC0[r, 2] * held[20]
        state[o_F + 3 + r] = R_WC0[r, 0] * held[21] + R_WC0[r, 1] * held[22] + R_WC0[r, 2] * held[23]
    # J of Cn fixed to the flange: J_ω alike, J_v(Cn) = J_v(Fo) − [r]× J_ω, r = R_WF p_FoCn_F; column-major.
    r0 = X_WF[0, 0] * p_FCn[0] + X_WF[0, 1] * p_FCn[1] + X_WF[0, 2] * p_FCn[2]
    r1 = X_WF[1, 0] * p_FCn[0] + X_WF[1, 1] * p_FCn[1] + X_WF[1, 2] * p_FCn[2]
    r2 = X_WF[2, 0] * p_FCn[0] + X_WF[2, 1] * p_FCn[1] + X_WF[2, 2] * p_FCn[2]
    for c in range(nv):
        w0, w1, w2 = J_F[0, c], J_F[1, c], J_F[2, c]
        o = o_J + 6 * c
        state[o], state[o + 1], state[o + 2] = w0, w1, w2
        state[o + 3] = J_F[3, c] - (r1 * w2 - r2 * w1)
        state[o + 4] = J_F[4, c] - (r2 * w0 - r0 * w2)
        state[o + 5] = J_F[5, c] - (r0 * w1 - r1 * w0)
    state[o_valid] = 1.0 if valid else 0.0
    state[o_ratio] = ratio
    return status, ratio


SENSOR_CONSTANTS = (
    ("use_chain", "b0"),
    *CHAIN_SLOTS,
    ("X_FC0", "f2"),
    ("gravity_W", "f1"),
    ("imu_on", "b0"),
    ("imu_params", "f1"),
    ("imu_knots", "f1"),
    ("imu_slopes", "f1"),
    ("joints_on", "b0"),
    ("joint_params", "f1"),
    ("contact_force", "f0"),
    ("bridge_params", "f1"),
    ("tare", "f1"),
    ("mode", "i0"),
    ("saturation", "f0"),
    ("fit_T", "f2"),
    ("reconstruction", "f2"),
    ("sizes", "i1"),
    ("chi2_table", "f1"),
    ("strain_noise", "f0"),
    ("test_consistency", "b0"),
    ("isolation_T", "f3"),
    ("isolation_ok", "b1"),
    ("theta_map", "f2"),
    ("series_power", "f0"),
    ("series_coef", "f0"),
    ("series_limit", "f0"),
    ("forms_W", "f2"),
    ("forms_const", "f1"),
    ("integ_W", "f2"),
    ("integ_const", "f1"),
    ("arm", "f1"),
    ("mass_per_length", "f0"),
    ("inv_ce", "f1"),
    ("scale", "f1"),
    ("axial_weight", "f0"),
    ("length", "f0"),
    ("reach", "f0"),
    ("motion_W", "f2"),
    ("motion_const", "f1"),
    ("motion_weights", "f2"),
    ("motion_lagrange", "f2"),
    ("imu_vdot_period", "f0"),
)
"""`sensor_step`'s arguments that a sensor keeps from call to call, in its order, with their kinds
(`flat_arguments.pack`): what `sensor_step_flat` reads from the packed buffers."""


@numba.njit(cache=True)
def sensor_step_flat(
    q, strains_in, motion, X_WF_given, J_F_given, imu_readings, v, vdot, time, bridge_noise, estimate, given_packed,
    given_valid, given_ratio, floats, ints, flags, spec, state,
):  # fmt: skip
    """`sensor_step` with the arguments of `SENSOR_CONSTANTS` read from `flat_arguments.pack`'s buffers (a call
    unboxes 19 arguments instead of 61; an empty kernel of 61 arguments costs 3.6 µs a call against 1.0 µs for 14);
    the others as `sensor_step` takes them, in its order. The views are C-contiguous, as the arrays the sensor
    used to pass: `sensor_step` computes the same numbers (tests/core/test_flat_arguments.py). The arrays are passed on
    without their owners (`flat_arguments.borrowed`: no reference counting on the way down)."""
    q, strains_in, motion, X_WF_given = borrowed(q), borrowed(strains_in), borrowed(motion), borrowed(X_WF_given)
    J_F_given, imu_readings, v, vdot = borrowed(J_F_given), borrowed(imu_readings), borrowed(v), borrowed(vdot)
    bridge_noise, given_packed, state = borrowed(bridge_noise), borrowed(given_packed), borrowed(state)
    floats, ints, flags, spec = borrowed(floats), borrowed(ints), borrowed(flags), borrowed(spec)
    return sensor_step(
        q, strains_in, motion, item(flags, spec, 0), X_WF_given, J_F_given, view3(floats, spec, 1),
        view1(ints, spec, 2), view2(floats, spec, 3), view1(ints, spec, 4), view1(ints, spec, 5),
        view2(floats, spec, 6), view1(floats, spec, 7), item(flags, spec, 8), imu_readings, v, vdot, time,
        view1(floats, spec, 9), view1(floats, spec, 10), view1(floats, spec, 11), item(flags, spec, 12),
        view1(floats, spec, 13), item(floats, spec, 14), view1(floats, spec, 15), bridge_noise, estimate,
        given_packed, given_valid, given_ratio, view1(floats, spec, 16), item(ints, spec, 17),
        item(floats, spec, 18), view2(floats, spec, 19), view2(floats, spec, 20), view1(ints, spec, 21),
        view1(floats, spec, 22), item(floats, spec, 23), item(flags, spec, 24), view3(floats, spec, 25),
        view1(flags, spec, 26), view2(floats, spec, 27), item(floats, spec, 28), item(floats, spec, 29),
        item(floats, spec, 30), view2(floats, spec, 31), view1(floats, spec, 32), view2(floats, spec, 33),
        view1(floats, spec, 34), view1(floats, spec, 35), item(floats, spec, 36), view1(floats, spec, 37),
        view1(floats, spec, 38), item(floats, spec, 39), item(floats, spec, 40), item(floats, spec, 41),
        view2(floats, spec, 42), view1(floats, spec, 43), view2(floats, spec, 44), view2(floats, spec, 45),
        item(floats, spec, 46), state,
    )  # fmt: skip


@numba.njit(cache=True)
def read_plant_state(x, readout, q_index, v_index, strains, q, v) -> None:
    """The gauges' noise-free strains and the arm's (q, v) from a simulation plant's state x (n_x,): strains
    (3 N_e,) ← readout (3 N_e, n_x) · x (the simulated gauges' read-out, `FlexibleLinkModel.strain_readout`),
    q ← x[q_index], v ← x[v_index] (v_index empty: v is not read)."""
    for j in range(readout.shape[0]):
        total = 0.0
        for k in range(readout.shape[1]):
            total += readout[j, k] * x[k]
        strains[j] = total
    for k in range(q_index.shape[0]):
        q[k] = x[q_index[k]]
    for k in range(v_index.shape[0]):
        v[k] = x[v_index[k]]


@numba.njit(cache=True)
def sensor_step_from_plant_state(
    x, readout, q_index, v_index, strains, q, v, motion, X_WF_given, J_F_given, imu_readings, vdot, time,
    bridge_noise, estimate, given_packed, given_valid, given_ratio, floats, ints, flags, spec, state,
):  # fmt: skip
    """`sensor_step_flat` on the strains and (q, v) read from the plant's state x in the same call
    (`read_plant_state`, into the caller's buffers `strains`, `q`, `v`, which then hold them for a numpy path):
    a simulated sensor that reads one input, the plant's state, instead of the gauges' read-out and the arm's
    state."""
    # The arrays without their owners (`flat_arguments.borrowed`): passed on with no reference counting.
    x, readout, q_index, v_index = borrowed(x), borrowed(readout), borrowed(q_index), borrowed(v_index)
    strains, q, v, motion = borrowed(strains), borrowed(q), borrowed(v), borrowed(motion)
    X_WF_given, J_F_given = borrowed(X_WF_given), borrowed(J_F_given)
    imu_readings, vdot = borrowed(imu_readings), borrowed(vdot)
    bridge_noise, given_packed, state = borrowed(bridge_noise), borrowed(given_packed), borrowed(state)
    floats, ints, flags, spec = borrowed(floats), borrowed(ints), borrowed(flags), borrowed(spec)
    read_plant_state(x, readout, q_index, v_index, strains, q, v)
    return sensor_step_flat(
        q, strains, motion, X_WF_given, J_F_given, imu_readings, v, vdot, time, bridge_noise, estimate, given_packed,
        given_valid, given_ratio, floats, ints, flags, spec, state,
    )  # fmt: skip
