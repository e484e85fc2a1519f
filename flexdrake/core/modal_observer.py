"""A Kalman filter on the link's first bending modes: the endpoint wrench of a ringing link (docs/math.md 3.9).

The static estimator (`flexdrake.core.estimator.LinkEstimator`) reads the strains as loads at rest: the section
moments of the endpoint wrench and of the body forces q (g − a(s)) of the clamp's motion, the link carried rigidly
by {C0}. A link that vibrates relative to its clamp adds the moments of its own elastic inertia, −q ẅ(s), which
that model reads as endpoint wrench: the phantom force of a link ringing after a stop or at an impact. This module
estimates that dynamic part with a linear modal model and removes it.

The model (docs/math.md section 3.9 derives it), linear about the straight link, per bending plane (x–y, deflection
v, curvature κ_z = v''; x–z, deflection w, κ_y = −w''):

- the clamped-free Euler–Bernoulli modes φ_k of the uniform link (no tip mass: a payload's inertia is part of the
  endpoint wrench), mass-normalised (∫ q φ_k² ds = 1), m per plane; modal coordinates η_k with
  η̈_k + 2 ζ_k ω_k η̇_k + ω_k² η_k = f_k, f_k = ∫ φ_k p ds + φ_k(L) F + φ_k'(L) M (the plane's tip force and moment),
  p = q (g − a) the body load of gravity and the clamp's motion on the straight link;
- the strains split as ε = ε_qs + Σ_k Φ_k (η_k − f_k / ω_k²): the quasi-static part ε_qs (what the static
  estimator models: C⁰ F plus the body-force strains) is exact, the modal sum holds the dynamic remainder only
  (mode-acceleration form), so that a link at rest has no modal part and the truncation to m modes touches only
  the vibration;
- the transverse endpoint wrench F_t = [M_x, M_y, M_z, F_y, F_z] (in {C0}, Drake's order less F_x) is an unknown
  input, a random walk; the axial force F_x, unobservable on the straight link, is the static estimate's.

State x = [η (2m: the x–y plane's modes, then the x–z plane's), η̇ (2m), F_t (5)] (units: η in kg^½·m, η̇ in
kg^½·m/s, F_t in N·m and N). Input ν = [g − a_C0 (3, m/s²), α (3, rad/s²), vec(ω ωᵀ) (9, rad²/s²)], all in {C0}:
the body load is linear in it. Measurement z (12 for N_e = 4; 5 + 3 N_e − 5 in general) = [F_static,t (5); Uᵀ
(ε − ε_bf,lin(ν)) (3 N_e − 5)]: the static estimator's own transverse wrench (its nonlinear geometry, prior and
body forces on the estimated shape included), and the least-squares residual of the strains after the straight
link's body-force strains, in an orthonormal basis U of the complement of C⁰'s range (where the modes show
directly). For the linear model this pair is an invertible transform of the strains with independent noise
(σ_ε² (C⁰ᵀC⁰)⁻¹ and σ_ε² I), so nothing the gauges say is lost.

Filter: discrete, exact zero-order-hold discretisation at the gauges' period T (the input and the modal forces held
over a sample, the process noise by Van Loan's method), steady-state gain from `scipy.linalg.solve_discrete_are`.
One sample: predict with the previous sample's input, update with this sample's measurement, so the estimate of
sample k uses the strains of sample k (no added sample of delay). Its latency is the filter's: set by
`force_random_walk` against the gauges' noise (`ModalWrenchObserver.step_response`).
"""

from __future__ import annotations

import dataclasses as dc
import math

import numpy as np
import scipy.linalg

from flexdrake.core.estimator import _interval_quadrature
from flexdrake.core.estimator_config import WRENCH_MODELS, EstimatorConfig
from flexdrake.core.params import FlexibleLinkParams
from flexdrake.core.wrench import EndpointWrenchSolver

__all__ = ["CLAMPED_FREE_BETA_L", "TRANSVERSE", "ModalLinkModel", "ModalWrenchObserver"]

CLAMPED_FREE_BETA_L = (1.8751040687119611, 4.6940911329741746, 7.8547574382376126, 10.995540734875467)
"""β_k L of the first clamped-free Euler–Bernoulli modes: the roots of 1 + cos x cosh x = 0."""
TRANSVERSE = np.array([0, 1, 2, 4, 5])
"""Indices of the transverse wrench F_t = [M_x, M_y, M_z, F_y, F_z] in a [torque; force] 6-vector."""
NUM_INPUTS = 15
"""Size of the input ν = [g − a_C0, α, vec(ω ωᵀ)]."""


def motion_input(gravity_C0: np.ndarray, clamp_motion: np.ndarray | None) -> np.ndarray:
    """ν = [g − a_C0, α, vec(ω ωᵀ)] (T, 15) from gravity in {C0} (T, 3) or (3,) (m/s²) and the clamp's motion
    [a_C0, ω, α] (T, 9) or (9,) in {C0} (None: at rest)."""
    g = np.atleast_2d(np.asarray(gravity_C0, dtype=float))
    if clamp_motion is None:
        motion = np.zeros((g.shape[0], 9))
    else:
        motion = np.atleast_2d(np.asarray(clamp_motion, dtype=float))
    T = max(g.shape[0], motion.shape[0])
    g, motion = np.broadcast_to(g, (T, 3)), np.broadcast_to(motion, (T, 9))
    omega = motion[:, 3:6]
    return np.concatenate([g - motion[:, :3], motion[:, 6:9], (omega[:, :, None] * omega[:, None, :]).reshape(T, 9)], 1)


def clamped_free_mode(beta_l: float, length: float, mass_per_length: float, s: np.ndarray) -> np.ndarray:
    """φ, φ', φ'' (3, S) of the clamped-free mode with β L = `beta_l` at arc lengths s (S,) (m), mass-normalised:
    ∫₀ᴸ q φ² ds = 1 (φ in kg^-½, φ' in kg^-½/m, φ'' in kg^-½/m²)."""
    b = beta_l / length
    x = b * np.asarray(s, dtype=float)
    sigma = (math.cosh(beta_l) + math.cos(beta_l)) / (math.sinh(beta_l) + math.sin(beta_l))
    ch, c, sh, sn = np.cosh(x), np.cos(x), np.sinh(x), np.sin(x)
    shape = np.stack(
        [ch - c - sigma * (sh - sn), b * (sh + sn - sigma * (ch - c)), b * b * (ch + c - sigma * (sh + sn))]
    )
    return shape / math.sqrt(mass_per_length * length)  # the unit shape has ∫₀ᴸ φ² ds = L


@dc.dataclass(frozen=True, eq=False)
class ModalLinkModel:
    """The linear modal model of one link (module docstring), continuous and discretised at `sample_period`.

    n = 4 m + 5 states, 15 inputs ν, n_z = 3 N_e measurements. Matrices act on column vectors:
    x⁺ = A x + B ν (+ w, Cov Q), z = H x + D ν (+ v, Cov R).
    """

    link: FlexibleLinkParams
    num_modes: int
    """m, modes per bending plane."""
    sample_period: float
    """T (s)."""
    omega: np.ndarray
    """ω_k (rad/s), (m,)."""
    zeta: np.ndarray
    """ζ_k, (m,)."""
    A: np.ndarray
    """(n, n)."""
    B: np.ndarray
    """(n, 15)."""
    Q: np.ndarray
    """(n, n): the random walk of F_t and the modal acceleration noise over one sample."""
    H: np.ndarray
    """(n_z, n)."""
    D: np.ndarray
    """(n_z, 15)."""
    R: np.ndarray
    """(n_z, n_z)."""
    modal_forces: np.ndarray
    """[Ψ | Γ] (2m, 5 + 15): f = Ψ F_t + Γ ν, the modal forces of the wrench and of the body load."""
    mode_strains: np.ndarray
    """Φ (3 N_e, 2m): the strains of each mode at unit modal coordinate (channels [ε_α, ε_y, ε_z] per station)."""
    C_t: np.ndarray
    """C⁰ of the straight link on F_t (3 N_e, 5)."""
    body_strains: np.ndarray
    """E (3 N_e, 15): the straight link's quasi-static body-force strains, ε_bf,lin = E ν."""
    U: np.ndarray
    """(3 N_e, 3 N_e − 5): orthonormal basis of the complement of C_t's range."""

    wrench_model: str = "random_walk"
    """"random_walk" (x ends with F_t) or "rate" (x ends with F_t, then its rate Ḟ_t)."""

    @property
    def num_states(self) -> int:
        """n = 4 m + 5, or 4 m + 10 with the rate."""
        return self.A.shape[0]

    @property
    def wrench(self) -> slice:
        """Where F_t lies in the state x."""
        return slice(4 * self.num_modes, 4 * self.num_modes + len(TRANSVERSE))

    def measurement(self, F_static: np.ndarray, strains: np.ndarray, nu: np.ndarray) -> np.ndarray:
        """z (T, n_z) from the static estimate F_Cno_C0 (T, 6), the strains (T, 3 N_e) and the input ν (T, 15)."""
        residual = np.asarray(strains, dtype=float).reshape(len(nu), -1) - nu @ self.body_strains.T
        return np.concatenate([F_static[:, TRANSVERSE], residual @ self.U], axis=1)

    def quasi_static_state(self, F_t: np.ndarray, nu: np.ndarray) -> np.ndarray:
        """The state of a link at rest under F_t (5,) and the steady input ν (15,): η = f / ω², η̇ = 0."""
        m2 = 2 * self.num_modes
        f = self.modal_forces @ np.concatenate([F_t, nu])
        x = np.zeros(self.num_states)
        x[:m2] = f / np.tile(self.omega, 2) ** 2
        x[self.wrench] = F_t
        return x

    @classmethod
    def build(
        cls,
        link: FlexibleLinkParams,
        *,
        num_modes: int,
        damping_ratio: float,
        damping: str,
        sample_period: float,
        force_random_walk: float,
        acceleration_noise: float,
        strain_noise: float,
        wrench_model: str = "random_walk",
    ) -> ModalLinkModel:
        """The model of `link` (arguments: `EstimatorConfig`'s modal fields, docs/math.md section 3.9)."""
        if damping not in ("proportional", "uniform"):
            raise ValueError(f"ModalLinkModel: damping={damping!r}; expected 'proportional' or 'uniform'")
        if not 1 <= num_modes <= len(CLAMPED_FREE_BETA_L):
            raise ValueError(f"ModalLinkModel: num_modes={num_modes!r}; expected 1 to {len(CLAMPED_FREE_BETA_L)}")
        m, L, q, EI = num_modes, link.length, link.mass_per_length, link.bending_stiffness
        beta_l = np.array(CLAMPED_FREE_BETA_L[:m])
        omega = beta_l**2 * math.sqrt(EI / (q * L**4))
        zeta = damping_ratio * (omega / omega[0] if damping == "proportional" else np.ones(m))
        s_st = link.station_arc_lengths
        N = link.num_stations
        c = link.active_radii
        # Mode shapes at the stations and the tip; ∫φ and ∫sφ by 48-point Gauss–Legendre (the shapes are smooth:
        # exact to round-off).
        nodes, weights = np.polynomial.legendre.leggauss(48)
        s_q, w_q = 0.5 * L * (nodes + 1.0), 0.5 * L * weights
        Phi = np.zeros((3 * N, 2 * m))
        Psi = np.zeros((2 * m, 5))  # columns F_t = [M_x, M_y, M_z, F_y, F_z]
        Gamma = np.zeros((2 * m, NUM_INPUTS))
        for k in range(m):
            at_stations = clamped_free_mode(beta_l[k], L, q, s_st)[2]
            phi_L, dphi_L = clamped_free_mode(beta_l[k], L, q, np.array([L]))[:2, 0]
            phi_q = clamped_free_mode(beta_l[k], L, q, s_q)[0]
            I0, I1 = w_q @ phi_q, w_q @ (s_q * phi_q)
            v, w = k, m + k  # x–y plane (v, κ_z = v''), x–z plane (w, κ_y = −w'')
            Phi[2::3, v] = c[2] * at_stations
            Phi[1::3, w] = -c[1] * at_stations
            Psi[v, [2, 3]] = dphi_L, phi_L  # M_z on v'(L), F_y on v(L)
            Psi[w, [1, 4]] = -dphi_L, phi_L  # M_y on −w'(L), F_z on w(L)
            # p_y = q (G_y − s (α_z + ω_x ω_y)), p_z = q (G_z − s (−α_y + ω_x ω_z)); ν = [G, α, vec(ωωᵀ)].
            Gamma[v, 1] = q * I0
            Gamma[v, [5, 6 + 1]] = -q * I1  # α_z, ω_x ω_y
            Gamma[w, 2] = q * I0
            Gamma[w, [4, 6 + 2]] = q * I1, -q * I1  # −α_y, ω_x ω_z

        # The straight link's strain matrix and body-force strains, from the core's own functions.
        solver = EndpointWrenchSolver(link)
        p_i = (s_st[:, None] * np.array([1.0, 0.0, 0.0]))[None]
        R_i = np.broadcast_to(np.eye(3), (1, N, 3, 3))
        C_t = solver.strain_matrix(p_i, R_i, np.array([[L, 0.0, 0.0]]))[0][:, TRANSVERSE]
        int_p = (0.5 * (L**2 - s_st**2))[None, :, None] * np.array([1.0, 0.0, 0.0])
        q_nodes, W = _interval_quadrature(s_st, L, 2)  # the straight link's integrands are quadratic in s: exact
        p_nodes = (q_nodes[:, None] * np.array([1.0, 0.0, 0.0]))[None]

        def bf(G, alpha, omega_vec):
            eps = solver.self_weight_strains(p_i, R_i, int_p, np.asarray(G, float)[None])
            eps = eps + solver.rotating_frame_strains(
                p_i, R_i, p_nodes, W, np.asarray(omega_vec, float)[None], np.asarray(alpha, float)[None]
            )
            return eps.reshape(-1)

        E = np.zeros((3 * N, NUM_INPUTS))
        eye, zero = np.eye(3), np.zeros(3)
        for j in range(3):
            E[:, j] = bf(eye[j], zero, zero)
            E[:, 3 + j] = bf(zero, eye[j], zero)
        for i in range(3):  # ε(ω) = Σ_ij ω_i ω_j B_ij, B symmetric (ω × (ω × p) is linear in ω ωᵀ)
            for j in range(3):
                if i == j:
                    E[:, 6 + 3 * i + j] = bf(zero, zero, eye[i])
                else:
                    both = bf(zero, zero, eye[i] + eye[j]) - bf(zero, zero, eye[i]) - bf(zero, zero, eye[j])
                    E[:, 6 + 3 * i + j] = 0.5 * both

        # Continuous model, then the exact ZOH discretisation and Van Loan's process noise.
        if wrench_model not in WRENCH_MODELS:
            raise ValueError(f"ModalLinkModel: wrench_model={wrench_model!r}; expected one of {list(WRENCH_MODELS)}")
        rate = wrench_model == "rate"
        m2 = 2 * m
        n = 2 * m2 + (10 if rate else 5)
        F = slice(2 * m2, 2 * m2 + 5)
        om2, z2 = np.tile(omega, 2), np.tile(zeta, 2)
        Ac = np.zeros((n, n))
        Ac[:m2, m2 : 2 * m2] = np.eye(m2)
        Ac[m2 : 2 * m2, :m2] = -np.diag(om2**2)
        Ac[m2 : 2 * m2, m2 : 2 * m2] = -np.diag(2.0 * z2 * om2)
        Ac[m2 : 2 * m2, F] = Psi
        if rate:
            Ac[F, 2 * m2 + 5 :] = np.eye(5)
        Bc = np.zeros((n, NUM_INPUTS))
        Bc[m2 : 2 * m2] = Gamma
        # Noise: F_t a random walk (forces force_random_walk, moments × L), the modes a white modal force from a
        # uniform acceleration noise q σ_a (∫φ_k ds) per plane.
        Wc = np.zeros((n, n))
        modal_gain = acceleration_noise * np.abs(Gamma[:, 1] + Gamma[:, 2])  # q σ_a ∫φ_k, each mode in its plane
        Wc[m2 : 2 * m2, m2 : 2 * m2] = np.outer(modal_gain, modal_gain) * np.kron(np.eye(2), np.ones((m, m)))
        walk = force_random_walk * np.array([L, L, L, 1.0, 1.0])
        Wc[n - 5 :, n - 5 :] = np.diag(walk**2)  # on F_t, or on its rate
        T = float(sample_period)
        big = np.zeros((n + NUM_INPUTS, n + NUM_INPUTS))
        big[:n, :n], big[:n, n:] = Ac, Bc
        Phi_d = scipy.linalg.expm(big * T)
        A, B = Phi_d[:n, :n], Phi_d[:n, n:]
        van_loan = scipy.linalg.expm(np.block([[-Ac, Wc], [np.zeros((n, n)), Ac.T]]) * T)
        Q = A @ van_loan[:n, n:]
        Q = 0.5 * (Q + Q.T)

        # Measurement: [F_static,t; Uᵀ (ε − E ν)] of ε = C_t F_t + E ν + Φ (η − (Ψ F_t + Γ ν) / ω²).
        S0 = np.linalg.solve(C_t.T @ C_t, C_t.T)
        U = scipy.linalg.null_space(C_t.T)
        Phi_qs = Phi / om2**2  # Φ diag(1/ω²)
        strains_H = np.zeros((3 * N, n))
        strains_H[:, :m2] = Phi
        strains_H[:, F] = C_t - Phi_qs @ Psi
        strains_D = -Phi_qs @ Gamma
        H = np.concatenate([S0 @ strains_H, U.T @ strains_H])
        D = np.concatenate([S0 @ strains_D, U.T @ strains_D])
        R = scipy.linalg.block_diag(strain_noise**2 * np.linalg.inv(C_t.T @ C_t), strain_noise**2 * np.eye(U.shape[1]))
        return cls(
            link=link,
            num_modes=m,
            sample_period=T,
            omega=omega,
            zeta=zeta,
            A=A,
            B=B,
            Q=Q,
            H=H,
            D=D,
            R=R,
            modal_forces=np.concatenate([Psi, Gamma], axis=1),
            mode_strains=Phi,
            C_t=C_t,
            body_strains=E,
            U=U,
            wrench_model=wrench_model,
        )


class ModalWrenchObserver:
    """The steady-state Kalman filter of `ModalLinkModel` (module docstring): one sample at a time (`step`) or a
    batch (`filter`).

    The filter's state is a plain vector (`initial_state`, `step`), so that a Drake system can keep it in its
    discrete state: [x (n), ν of the previous sample (15), in contact (1), samples since the contact gate opened
    (1), started (1)].

    The contact gate (`contact_force`, docs/math.md section 3.9): the model's modes are those of a free tip. A tip
    pressed on a stiff surface is pinned (its lowest mode ~4× higher, well damped: 54 Hz, ζ ≈ 13 % on the paper's
    link in the station), and the free-tip filter, which reads a quick change of the strains as the start of a
    12.4 Hz ring, lags it. While the static estimate's transverse force exceeds `contact_force` (released below half
    of it) and `contact_delay_samples` have passed, the output is the static estimate and the filter is held at
    rest on it (so that it restarts from the static estimate when the tip leaves).
    """

    def __init__(
        self, model: ModalLinkModel, *, contact_force: float | None = None, contact_delay_samples: int = 0
    ) -> None:
        """Args:
        model: the link's modal model.
        contact_force: the contact gate (N, `EstimatorConfig.modal_contact_force`): while the static transverse
            force exceeds it (released below half of it) the tip is taken as held; None: never.
        contact_delay_samples: samples after the gate opens during which the filter's estimate is still used
            (`EstimatorConfig.modal_contact_delay` / T).
        """
        if contact_force is not None and not (math.isfinite(contact_force) and contact_force > 0):
            raise ValueError(f"ModalWrenchObserver: contact_force={contact_force!r}; expected None or a positive N")
        if contact_delay_samples < 0:
            raise ValueError(f"ModalWrenchObserver: contact_delay_samples={contact_delay_samples!r}; expected >= 0")
        self.model = model
        self.contact_force = contact_force
        """The contact gate's threshold (N), or None."""
        self.contact_delay_samples = int(contact_delay_samples)
        n, nz = model.num_states, model.H.shape[0]
        # Whitened measurement (R = I): the DARE's scales stay sane (strains ~1e-4, forces ~10).
        Lr = np.linalg.cholesky(model.R)
        Hw = scipy.linalg.solve_triangular(Lr, model.H, lower=True)
        P = scipy.linalg.solve_discrete_are(model.A.T, Hw.T, model.Q, np.eye(nz))
        P = 0.5 * (P + P.T)
        S = Hw @ P @ Hw.T + np.eye(nz)
        Kw = np.linalg.solve(S, Hw @ P).T  # (n, nz) on the whitened innovation
        self.gain = Kw @ scipy.linalg.solve_triangular(Lr, np.eye(nz), lower=True)
        """K (n, n_z): the steady-state gain on the innovation z − H x⁻ − D ν."""
        self.prior_covariance = P
        self.posterior_covariance = (np.eye(n) - Kw @ Hw) @ P
        """Steady-state covariance of the state after an update (n, n)."""
        # F_static alone (a sample whose residual is not available: a dropped station): its own steady gain.
        nf = len(TRANSVERSE)
        Hf = Hw[:nf]
        Pf = scipy.linalg.solve_discrete_are(model.A.T, Hf.T, model.Q, np.eye(nf))
        Kf = np.linalg.solve(Hf @ Pf @ Hf.T + np.eye(nf), Hf @ Pf).T
        self._gain_static_only = Kf @ scipy.linalg.solve_triangular(Lr[:nf, :nf], np.eye(nf), lower=True)
        self._n = n
        self._A, self._B, self._H, self._D = model.A, model.B, model.H, model.D
        self._F = model.wrench
        self._transverse_std = np.sqrt(np.diag(self.posterior_covariance)[self._F])

    @classmethod
    def from_config(cls, link: FlexibleLinkParams, config: EstimatorConfig) -> ModalWrenchObserver:
        """The observer of `config`'s modal fields and `strain_noise`, at its `sample_period`."""
        config.validate("ModalWrenchObserver: config")
        delay = round(config.modal_contact_delay / config.sample_period)
        return cls(
            ModalLinkModel.build(
                link,
                num_modes=config.modal_modes,
                damping_ratio=config.modal_damping_ratio,
                damping=config.modal_damping,
                sample_period=config.sample_period,
                force_random_walk=config.force_random_walk,
                acceleration_noise=config.modal_acceleration_noise,
                strain_noise=config.strain_noise,
                wrench_model=config.wrench_model,
            ),
            contact_force=config.modal_contact_force,
            contact_delay_samples=delay,
        )

    @property
    def state_size(self) -> int:
        """Size of the filter's state vector: n + 15 + 3."""
        return self._n + NUM_INPUTS + 3

    def in_contact(self, state: np.ndarray) -> bool:
        """Whether the output of the sample that produced `state` is the static estimate (the contact gate)."""
        n = self._n + NUM_INPUTS
        return bool(state[n] > 0.5 and state[n + 1] > self.contact_delay_samples)

    @property
    def transverse_std(self) -> np.ndarray:
        """Steady-state posterior σ of F_t = [M_x, M_y, M_z, F_y, F_z] (N·m, N), (5,)."""
        return self._transverse_std.copy()

    def initial_state(self) -> np.ndarray:
        """The state before any sample (not started: the first valid sample starts the filter at rest)."""
        return np.zeros(self.state_size)

    def step(
        self,
        state: np.ndarray,
        F_static: np.ndarray | None,
        strains: np.ndarray,
        nu: np.ndarray,
        F_contact: np.ndarray | None = None,
    ) -> tuple[np.ndarray, np.ndarray | None]:
        """One sample: (the new state, F_Cno_C0 (6,) or None while the filter has not started).

        Args:
            state: the filter's state after the previous sample (`state_size`,), not modified.
            F_static: the static estimate F_Cno_C0 (6,) of this sample, [torque; force] (N·m, N); None if the static
                estimate is invalid (then the filter predicts only, and returns None for the wrench).
            strains: this sample's strains (3 N_e,); a non-finite one leaves the residual out of the update.
            nu: this sample's input ν (15,) (`motion_input`).
            F_contact: the static estimate to output while the contact gate holds (6,); default F_static. The Drake
                system passes the estimate without the clamp's motion: a tip held by a surface does not move with
                the clamp, so the rigid body-force model of the motion (docs/math.md 3.8) does not apply there.

        A filter that has not started starts at the first valid sample, at rest (η = f / ω², η̇ = 0, F_t static).
        The output's F_x (axial, index 3) is the static estimate's; the transverse components are the filter's,
        or the static estimate's while the contact gate holds (class docstring).
        """
        n = self._n
        new = state.copy()
        x, nu_prev = new[:n], new[n : n + NUM_INPUTS]
        gate = new[n + NUM_INPUTS : n + NUM_INPUTS + 2]  # [in contact, samples since it opened]
        started = state[-1] > 0.5
        if F_static is None:
            if started:
                x[:] = self._A @ x + self._B @ nu_prev
                nu_prev[:] = nu
            return new, None
        if not started:
            x[:] = self.model.quasi_static_state(F_static[TRANSVERSE], nu)
            new[-1] = 1.0
        else:
            x_prior = self._A @ x + self._B @ nu_prev
            z_pred = self._H @ x_prior + self._D @ nu
            z = self.model.measurement(F_static[None], strains[None], nu[None])[0]
            if np.isfinite(z).all():
                x[:] = x_prior + self.gain @ (z - z_pred)
            else:
                nf = len(TRANSVERSE)
                x[:] = x_prior + self._gain_static_only @ (z[:nf] - z_pred[:nf])
        nu_prev[:] = nu
        F = np.array(F_static, dtype=float)
        if self.contact_force is not None:
            load = math.hypot(F_static[4], F_static[5])
            if gate[0] < 0.5 and load > self.contact_force:
                gate[:] = 1.0, 0.0
            elif gate[0] > 0.5 and load < 0.5 * self.contact_force:
                gate[:] = 0.0, 0.0
            if gate[0] > 0.5:
                gate[1] += 1.0
                if gate[1] > self.contact_delay_samples:  # held: the static estimate, the filter at rest on it
                    held = F if F_contact is None else np.array(F_contact, dtype=float)
                    x[:] = self.model.quasi_static_state(held[TRANSVERSE], nu)
                    return new, held
        F[TRANSVERSE] = x[self._F]
        return new, F

    def filter(
        self,
        F_static: np.ndarray,
        strains: np.ndarray,
        gravity_C0: np.ndarray,
        clamp_motion: np.ndarray | None = None,
        *,
        valid: np.ndarray | None = None,
    ) -> np.ndarray:
        """The filtered F_Cno_C0 (T, 6) of T consecutive samples at the model's period.

        Args:
            F_static: the static estimates F_Cno_C0 (T, 6) (`LinkEstimate.F_Cno_C0`).
            strains: (T, N_e, 3) or (T, 3 N_e).
            gravity_C0: (T, 3) or (3,) in {C0} (m/s²); clamp_motion: (T, 9) or None (at rest).
            valid: (T,) the static estimates' validity (default: where F_static is finite). NaN rows where the
                static estimate is invalid or the filter has not started.
        """
        F_static = np.asarray(F_static, dtype=float)
        T = F_static.shape[0]
        eps = np.asarray(strains, dtype=float).reshape(T, -1)
        nu = np.broadcast_to(motion_input(gravity_C0, clamp_motion), (T, NUM_INPUTS))
        ok = np.isfinite(F_static).all(axis=1) if valid is None else np.asarray(valid, dtype=bool)
        out = np.full((T, 6), np.nan)
        state = self.initial_state()
        for t in range(T):
            state, F = self.step(state, F_static[t] if ok[t] else None, eps[t], nu[t])
            if F is not None:
                out[t] = F
        return out

    def step_response(self, num_samples: int) -> np.ndarray:
        """F_y estimate (num_samples,) after a unit step of the true F_y at sample 0 on a link at rest, noise-free,
        in the filter's own model (its latency: e.g. the first sample at which it passes 0.9)."""
        model = self.model
        m2 = 2 * model.num_modes
        unit = np.zeros(5)
        unit[3] = 1.0
        # The true link: its modes [η; η̇] driven by the step (the modal forces held over each sample).
        eta = np.zeros(2 * m2)
        rest = np.zeros(3 * model.link.num_stations)
        state, _ = self.step(self.initial_state(), np.zeros(6), rest, np.zeros(NUM_INPUTS))
        out = np.zeros(num_samples)
        quasi_static = model.modal_forces[:, :5] @ unit / np.tile(model.omega, 2) ** 2
        for k in range(num_samples):
            if k > 0:
                eta = model.A[: 2 * m2, : 2 * m2] @ eta + model.A[: 2 * m2, model.wrench] @ unit
            strains = model.C_t @ unit + model.mode_strains @ (eta[:m2] - quasi_static)
            F_meas = np.zeros(6)
            F_meas[TRANSVERSE] = np.linalg.lstsq(model.C_t, strains, rcond=None)[0]
            state, F = self.step(state, F_meas, strains, np.zeros(NUM_INPUTS))
            out[k] = F[4]
        return out
