"""Least-squares polynomial fit of the local curvatures to the station strains (docs/math.md section 2).

For each component k ∈ {x, y, z}, κ_k(s) = Σ_{i=1}^{n_k+1} a_k[i] s^(i−1), a_k = S⁺ κ_k with S[j, i] = s_j^(i−1).
The three coefficient vectors are stacked into one vector a = [a_x; a_y; a_z] of size M = Σ (n_k + 1), so that
a = P ε (ε the 3·N_e strains) with one constant matrix P per pattern of usable stations. Those matrices are
computed once per pattern (all stations at construction; other patterns on first sight) and cached, so a batch with
dead gauges costs one matrix product per distinct pattern.
"""

from __future__ import annotations

import numpy as np
from scipy.special import chdtri

from flexdrake.core.fit_conditioning import MAX_NOISE_AMPLIFICATION, noise_amplification
from flexdrake.core.params import FlexibleLinkParams

__all__ = ["CurvatureFit"]


class CurvatureFit:
    """Strains (T, N_e, 3) -> stacked curvature-polynomial coefficients a (T, M).

    Attributes:
        orders: (n_x, n_y, n_z).
        sizes: (n_x + 1, n_y + 1, n_z + 1).
        offsets: start of each component's block in a, shape (4,) (offsets[k]:offsets[k + 1]).
        num_coefficients: M.
    """

    def __init__(self, link: FlexibleLinkParams):
        self.link = link
        self.orders = link.curvature_orders
        self.sizes = tuple(n + 1 for n in self.orders)
        self.offsets = np.concatenate([[0], np.cumsum(self.sizes)]).astype(int)
        self.num_coefficients = int(self.offsets[-1])
        self.num_stations = link.num_stations
        self._s = link.station_arc_lengths
        self._inv_c = 1.0 / link.active_radii
        self._min_stations = max(self.sizes)
        self._cache: dict[int, np.ndarray | None] = {}
        self._all = (1 << self.num_stations) - 1
        self._all_T = np.ascontiguousarray(self._pattern_matrix(self._all).T)  # type: ignore[union-attr]
        self._all_T.flags.writeable = False
        # a -> the fitted polynomials' strains at the stations (M, 3 N_e): ε̂_jk = c_k Σ_i a_k[i] s_j^(i−1).
        reconstruction = np.zeros((self.num_coefficients, self.num_stations, 3))
        for k in range(3):
            basis = np.vander(self._s, self.sizes[k], increasing=True)  # (N_e, n_k + 1)
            reconstruction[self.offsets[k] : self.offsets[k + 1], :, k] = basis.T * link.active_radii[k]
        self._reconstruction = reconstruction.reshape(self.num_coefficients, 3 * self.num_stations)
        self._limits: tuple[float, np.ndarray] | None = None

    def _pattern_matrix(self, code: int) -> np.ndarray | None:
        """P for the stations whose bits are set in `code`: flattened strains (3 N_e) -> a; None if too few, or too
        ill-conditioned (`fit_conditioning`)."""
        if code in self._cache:
            return self._cache[code]
        use = np.array([(code >> j) & 1 for j in range(self.num_stations)], dtype=bool)
        P = None
        # Too few stations, or stations left so close together (after others dropped out) that the fit would
        # amplify the noise past the limit the link's own layout must meet: no fit, the sample is invalid.
        if use.sum() >= self._min_stations and (
            noise_amplification(self._s[use], self.orders, self.link.length) <= MAX_NOISE_AMPLIFICATION
        ):
            P = np.zeros((self.num_coefficients, self.num_stations, 3))
            for k in range(3):
                S = np.vander(self._s[use], self.sizes[k], increasing=True)
                # Strain -> curvature (1/c_k) folded into the pseudo-inverse of the Vandermonde matrix.
                P[self.offsets[k] : self.offsets[k + 1], use, k] = np.linalg.pinv(S) * self._inv_c[k]
            P = P.reshape(self.num_coefficients, 3 * self.num_stations)
        self._cache[code] = P
        return P

    @property
    def all_stations_matrix(self) -> np.ndarray:
        """Pᵀ for every station usable, (3 N_e, M): a = flattened strains @ this (read-only)."""
        return self._all_T

    def usable_stations(self, strains: np.ndarray, mask: np.ndarray | None = None) -> tuple[np.ndarray, bool]:
        """Stations used per sample, (T, N_e) bool: all three channels finite and not masked out; and whether
        that is every station of every sample."""
        use = np.logical_and.reduce(np.isfinite(strains), axis=-1)
        if mask is not None:
            use &= mask
        return use, bool(np.logical_and.reduce(use, axis=None))

    def fit(self, strains: np.ndarray, use: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
        """Coefficients a (T, M) and validity (T,) for strains (T, N_e, 3) and usable stations `use` (T, N_e),
        None meaning all.

        Samples with too few usable stations get NaN coefficients and valid False.
        """
        T = strains.shape[0]
        flat = strains.reshape(T, 3 * self.num_stations)
        if use is None:
            return flat @ self._all_T, np.ones(T, dtype=bool)
        codes = use.astype(np.int64) @ (1 << np.arange(self.num_stations, dtype=np.int64))
        a = np.full((T, self.num_coefficients), np.nan)
        valid = np.zeros(T, dtype=bool)
        clean = np.where(np.repeat(use, 3, axis=1), flat, 0.0)
        for code in np.unique(codes):
            P = self._pattern_matrix(int(code))
            if P is None:
                continue
            rows = codes == code
            a[rows] = clean[rows] @ P.T
            valid[rows] = True
        return a, valid

    def residual_ratio(
        self, strains: np.ndarray, a: np.ndarray, use: np.ndarray | None, strain_noise: float, false_alarm: float
    ) -> np.ndarray:
        """The fit's consistency test (docs/math.md section 3.7), (T,): max over the components k of χ²_k / c_k.

        χ²_k = Σ_j (ε_jk − ε̂_jk)² / σ² over the usable stations j, the least-squares residual of component k in
        strain units (ε̂ = the fitted polynomial's strain at the station), with σ = `strain_noise`. For white noise
        of σ it follows χ² with N_used − (n_k + 1) degrees of freedom; c_k is that distribution's 1 − false_alarm/3
        quantile, so a clean sample exceeds 1 with probability ≤ `false_alarm`. Components without redundancy
        (no degrees of freedom left) contribute 0: nothing there can be tested.
        """
        T = strains.shape[0]
        residual = (strains.reshape(T, 3 * self.num_stations) - a @ self._reconstruction).reshape(T, -1, 3)
        if use is not None:
            residual = np.where(use[:, :, None], residual, 0.0)
            used = use.sum(axis=1)
        else:
            used = np.full(T, self.num_stations)
        chi2 = np.add.reduce(residual * residual, axis=1) / strain_noise**2  # (T, 3)
        dof = used[:, None] - np.asarray(self.sizes)[None, :]  # (T, 3)
        limits = self._chi2_limits(false_alarm)
        ratio = np.where(dof > 0, chi2 / limits[np.clip(dof, 0, None)], 0.0)
        return np.max(ratio, axis=1)

    def _chi2_limits(self, false_alarm: float) -> np.ndarray:
        """The χ² quantiles c(dof) for dof = 0 … N_e (index 0 unused: +inf)."""
        if self._limits is None or self._limits[0] != false_alarm:
            dof = np.arange(1, self.num_stations + 1)
            # chdtri(dof, p) is χ²'s inverse survival function: the quantile of 1 − p without forming 1 − p (more
            # accurate for small false-alarm rates); scipy.special instead of scipy.stats (0.3 s less to import).
            self._limits = (false_alarm, np.concatenate([[np.inf], chdtri(dof, false_alarm / 3.0)]))
        return self._limits[1]
