"""Endpoint wrench from the station strains and the estimated poses (math.md section 3, corrected).

In Drake's [torque; force] order the wrench applied by the environment on the link at the endpoint origin Cno,
expressed in {Cn}, is F = [m; f]. At station i, with ip_n = R_iᵀ (p_n − p_i) and inR = R_iᵀ R_n,

    Δε_i = C_e⁻¹ (inR m + [ip_n]× inR f) = C_i F,      C_i = C_e⁻¹ [inR, [ip_n]× inR]      (3 × 6)

and F is the least-squares solution of the stacked system over the usable stations. It is solved from the
normal equations after equilibration (by the column norms of the straight link), with a ridge of 1e-14 on the
equilibrated diagonal: that leaves every
well-observed component untouched (< 1e-10 relative) and returns the minimum-norm answer (F_x = 0) where the
axial force is not observable at all (an undeformed link, where C has rank 5).

The self-weight strains of math.md section 3 are computed here too, from the estimated shape.
"""

from __future__ import annotations

import numpy as np

from flexdrake.params import FlexibleLinkParams
from flexdrake.spatial import cross, skew

__all__ = ["EndpointWrenchSolver"]

_RIDGE_EYE = 1e-14 * np.eye(6)


class EndpointWrenchSolver:
    """Batched least-squares endpoint wrench for one link."""

    def __init__(self, link: FlexibleLinkParams):
        self.link = link
        self._inv_ce = 1.0 / link.strain_to_moment  # (3,) C_e⁻¹ diagonal (1/(N·m))
        self._s = link.station_arc_lengths
        self._q = link.mass_per_length
        # Constant equilibration: column norms of C⁰ on the straight link, where the axial-force column vanishes
        # (it takes the mean of the transverse-force columns instead).
        L, N = link.length, link.num_stations
        p_i = (self._s[:, None] * np.array([1.0, 0.0, 0.0]))[None]
        C = self.strain_matrix(p_i, np.broadcast_to(np.eye(3), (1, N, 3, 3)), np.array([[L, 0.0, 0.0]]))
        diag = np.einsum("tij,tij->j", C, C)
        diag[3] = 0.5 * (diag[4] + diag[5])
        self._scale = 1.0 / np.sqrt(diag)
        self._scale2 = np.outer(self._scale, self._scale)

    def strain_matrix(self, p_i: np.ndarray, R_i: np.ndarray, p_n: np.ndarray) -> np.ndarray:
        """C⁰ = [C⁰_1; …; C⁰_Ne] (T, 3 N_e, 6) mapping the wrench in {C0}, [m₀; f₀], to station strains.

        C⁰_i = C_e⁻¹ R_iᵀ [I, [p_n − p_i]×] is C_i of math.md (Eq 30) with the unknown re-expressed in {C0}
        (F_Cno_Cn = blockdiag(R_nᵀ, R_nᵀ) F_Cno_C0): the same least-squares problem, without forming R_iᵀ R_n.
        Inputs: station poses (T, N_e, 3), (T, N_e, 3, 3), endpoint (T, 3).
        """
        R_iT = np.swapaxes(R_i, -1, -2)
        C = np.concatenate([R_iT, R_iT @ skew(p_n[:, None] - p_i)], axis=-1) * self._inv_ce[:, None]
        return C.reshape(C.shape[0], -1, 6)

    def solve(
        self,
        C: np.ndarray,
        delta_eps: np.ndarray,
        use: np.ndarray | None = None,
        *,
        axial: np.ndarray | None = None,
        axial_weight: float = 0.0,
    ) -> np.ndarray:
        """Least-squares wrench (T, 6), [torque; force], from C (T, 3 N_e, 6) and Δε (T, N_e, 3).

        `use` (T, N_e) marks usable stations; the others (and NaN entries in their rows) carry zero weight.
        The wrench is expressed in whatever frame C maps from ({C0} for `strain_matrix`).

        With `axial` (T, 3) unit vectors (the endpoint tangent) and `axial_weight` = (σ_ε / σ_axial)² > 0, the
        estimate is the MAP one under a zero-mean Gaussian prior of std σ_axial on the axial force (axial · f):
        minimise |C F − Δε|² + axial_weight (axial · f)². Where the axial force is observable this changes little;
        where it is not (a nearly straight link), it returns ~0 instead of amplified noise.
        """
        T = C.shape[0]
        d = delta_eps.reshape(T, -1)
        if use is not None and not use.all():
            w = np.repeat(use, 3, axis=1)
            d = np.where(w, d, 0.0)
            C = np.where(w[..., None], C, 0.0)
        Ab = np.swapaxes(C, -1, -2) @ np.concatenate([C, d[..., None]], axis=-1)  # [CᵀC | Cᵀd], (T, 6, 7)
        As = Ab[..., :6] * self._scale2 + _RIDGE_EYE
        if axial is not None and axial_weight > 0:
            u = axial * self._scale[3:]
            As[..., 3:, 3:] += axial_weight * (u[..., :, None] * u[..., None, :])
        return np.linalg.solve(As, Ab[..., 6:] * self._scale[:, None])[..., 0] * self._scale

    def self_weight_strains(
        self,
        p_i: np.ndarray,
        R_i: np.ndarray,
        int_p: np.ndarray,
        gravity_C0: np.ndarray,
    ) -> np.ndarray:
        """ε_sw,i = C_e⁻¹ R_iᵀ [(∫_{s_i}^L p dξ − (L − s_i) p_i) × (q g_C0)]; (T, N_e, 3).

        Args:
            p_i, R_i: station poses (T, N_e, 3), (T, N_e, 3, 3).
            int_p: ∫_{s_i}^L p dξ (T, N_e, 3) in m².
            gravity_C0: gravity in {C0} (T, 3) or (3,) (m/s²).
        """
        lever = int_p - (self.link.length - self._s)[None, :, None] * p_i
        w = self._q * np.broadcast_to(gravity_C0, (p_i.shape[0], 3))
        moment_C0 = cross(lever, w[:, None, :])
        return np.einsum("tnji,tnj->tni", R_i, moment_C0) * self._inv_ce
