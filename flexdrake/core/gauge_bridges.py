"""The strain-gauge bridges' non-idealities on arrays: one model for the simulated gauges and the fused sensor.

A reading of the link's true strains ε (3·N_e channels [ε_α, ε_y, ε_z] per station, stations concatenated), in the
order the hardware applies them: the bridges' linear response B (per station a 3 × 3 block: the gauge-factor
errors and the bending bridges' misalignment) → a constant bias → white noise σ·z → quantisation (round half to
even, numpy's `round`) → clipping at ±full scale (an over-range reading is exactly ±limit) → the faults, by time:
a stuck channel repeats its last reading before the fault (its own signal chain's: a dropout or a dead wire in
between does not change the frozen value), a saturated one reads its rail value, a dead one NaN, and a dropout
window blanks every channel. The frozen values are the model's only memory (`frozen`, one number per channel).

`GaugeBridges` holds these settings expanded per channel (built from a `flexdrake.sim.strain_gauges.
GaugeNoiseConfig` by `flexdrake.sim.strain_gauges.gauge_bridges`, which validates the user's keys). Its numpy
`reading` is the reference, used by the simulated gauges' own Python system; `bridge_reading` is the compiled
kernel that the fused sensor (`flexdrake.systems.link_sensor.FlexibleLinkSensor`) calls inside its one update, so
that the gauges' non-idealities cost no system and no crossing of their own (measured in docs/architecture.md).
The two agree to round-off (tests/core/test_gauge_bridges.py).

The white noise of sample k (taken at t = k·sample_period) is a pure function of (seed, k): rows of blocks of
`NOISE_BLOCK` samples drawn from numpy's PCG64 seeded with [seed, block], so that the same seed gives the same
readings in either system and re-evaluating an instant gives the same result.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numba
import numpy as np

from flexdrake.core.checks import is_finite_real

__all__ = ["NOISE_BLOCK", "GaugeBridges", "bridge_reading"]

NOISE_BLOCK = 1024
"""Samples of white noise drawn at once (the noise stays a pure function of (seed, k))."""

_P_PERIOD, _P_QUANTUM, _P_LIMIT, _P_BLOCKS = 0, 1, 2, 3  # `kernel_params`: then bias, σ, the faults


class GaugeBridges:
    """The bridges' and acquisition's non-idealities of 3·N_e channels, expanded per channel (module docstring).

    Args (keyword-only):
        sample_period: time between samples (s), so that sample k is taken at k·sample_period.
        bridge: the bridges' linear response B, (3·N_e, 3·N_e), block-diagonal with 3 × 3 blocks per station
            (the reading is B ε + bias before noise), dimensionless.
        bias: constant offset per channel (3·N_e,), strain; sigma: σ of the white noise per channel (3·N_e,), ≥ 0.
        seed: seed of the white noise (integer ≥ 0).
        quantum: resolution (strain per count), 0 for none; limit: full scale (strain), 0 for none.
        stuck, dead: (channel, start_time) pairs: the channel repeats its last reading before start_time / reads
            NaN for the samples taken at t ≥ start_time (stuck from the second sample on: the first has no
            previous reading).
        saturated: (channel, start_time, value) triples: the channel reads `value` for t ≥ start_time.
        dropouts: (start_time, end_time) pairs: every channel reads NaN for start_time ≤ t < end_time.

    Raises:
        ValueError: naming the argument, if a shape or value does not fit.
    """

    def __init__(
        self,
        *,
        sample_period: float,
        bridge: np.ndarray,
        bias: np.ndarray,
        sigma: np.ndarray,
        seed: int = 0,
        quantum: float = 0.0,
        limit: float = 0.0,
        stuck: Sequence[tuple[int, float]] = (),
        dead: Sequence[tuple[int, float]] = (),
        saturated: Sequence[tuple[int, float, float]] = (),
        dropouts: Sequence[tuple[float, float]] = (),
    ) -> None:
        if not (is_finite_real(sample_period) and sample_period > 0.0):
            raise ValueError(f"GaugeBridges: sample_period={sample_period!r}; expected a finite time > 0 (s)")
        B = np.array(bridge, dtype=float)
        n = B.shape[0] if B.ndim == 2 else 0
        if n == 0 or n % 3 or B.shape != (n, n) or not np.all(np.isfinite(B)):
            raise ValueError(f"GaugeBridges: bridge has shape {B.shape}; expected a finite (3·N_e, 3·N_e) matrix")
        blocks = np.stack([B[3 * i : 3 * i + 3, 3 * i : 3 * i + 3] for i in range(n // 3)])
        off_blocks = B.copy()
        for i in range(n // 3):
            off_blocks[3 * i : 3 * i + 3, 3 * i : 3 * i + 3] = 0.0
        if np.any(off_blocks):
            raise ValueError("GaugeBridges: bridge couples stations; expected one 3 × 3 block per station")
        arrays = {}
        for key, value in (("bias", bias), ("sigma", sigma)):
            x = np.array(value, dtype=float)
            if x.shape != (n,) or not np.all(np.isfinite(x)):
                raise ValueError(f"GaugeBridges: {key} has shape {x.shape}; expected {n} finite numbers")
            arrays[key] = x
        if np.any(arrays["sigma"] < 0):
            raise ValueError(f"GaugeBridges: sigma={sigma!r}; expected σ >= 0")
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
            raise ValueError(f"GaugeBridges: seed={seed!r}; expected an integer >= 0")
        for key, value in (("quantum", quantum), ("limit", limit)):
            if not (is_finite_real(value) and value >= 0.0):
                raise ValueError(f"GaugeBridges: {key}={value!r}; expected a finite number >= 0 (0 for none)")
        self._period = float(sample_period)
        self._bridge = B
        self._blocks = blocks
        self._bias = arrays["bias"]
        self._sigma = arrays["sigma"]
        self._seed = int(seed)
        self._quantum = float(quantum)
        self._limit = float(limit)
        self._stuck = _channel_times("stuck", stuck, n, 2)
        self._dead = _channel_times("dead", dead, n, 2)
        self._saturated = _channel_times("saturated", saturated, n, 3)
        self._dropouts = np.array(dropouts, dtype=float).reshape(-1, 2) if len(dropouts) else np.zeros((0, 2))
        if not np.all(np.isfinite(self._dropouts)) or np.any(self._dropouts[:, 1] <= self._dropouts[:, 0]):
            raise ValueError(f"GaugeBridges: dropouts={dropouts!r}; expected finite (start, end) with end > start")
        self._noisy = bool(np.any(self._sigma))
        self._noise_block_index: int | None = None
        self._noise_block = np.zeros((0, n))
        self._params = self._kernel_params()
        self._no_noise = np.zeros(0)

    def __repr__(self) -> str:
        return (
            f"GaugeBridges(num_channels={self.num_channels}, sample_period={self._period!r}, seed={self._seed}, "
            f"ideal={self.ideal})"
        )

    # ------------------------------------------------------------------ properties
    @property
    def num_channels(self) -> int:
        """3·N_e."""
        return self._bridge.shape[0]

    @property
    def sample_period(self) -> float:
        """Time between samples (s)."""
        return self._period

    @property
    def noisy(self) -> bool:
        """Some channel has white noise."""
        return self._noisy

    @property
    def ideal(self) -> bool:
        """No non-ideality at all: the reading is the true strain, exactly."""
        return (
            not self.noisy
            and not np.any(self._bias)
            and np.array_equal(self._bridge, np.eye(self.num_channels))
            and not self._quantum
            and not self._limit
            and not (len(self._stuck) or len(self._dead) or len(self._saturated) or len(self._dropouts))
        )

    @property
    def kernel_params(self) -> np.ndarray:
        """The settings packed for `bridge_reading` (read-only view)."""
        view = self._params.view()
        view.flags.writeable = False
        return view

    # ------------------------------------------------------------------ the reading
    def sample_index(self, time: float) -> int:
        """k of the sample taken at `time` (s): round(time / sample_period), at least 0."""
        return max(0, round(time / self._period))

    def white_noise(self, k: int) -> np.ndarray:
        """Standard-normal draws of sample k, shape (3·N_e,), a pure function of (seed, k) (a view: do not write)."""
        block, row = divmod(k, NOISE_BLOCK)
        if block != self._noise_block_index:
            rng = np.random.default_rng([self._seed, block])
            self._noise_block = rng.standard_normal((NOISE_BLOCK, self.num_channels))
            self._noise_block_index = block
        return self._noise_block[row]

    def noise_at(self, time: float) -> np.ndarray:
        """`bridge_reading`'s `noise` argument for the sample taken at `time`: its draws, or empty if not noisy."""
        return self.white_noise(self.sample_index(time)) if self._noisy else self._no_noise

    def reading(self, true: np.ndarray, time: float, frozen: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(reading, frozen after this sample), both (3·N_e,): the reading of the true strains `true` (3·N_e,) for
        the sample taken at `time` (s), given the stuck channels' `frozen` values after the previous sample (any
        values before the first; `frozen` is not modified). The reference of `bridge_reading`."""
        k = self.sample_index(time)
        eps = self._bridge @ true + self._bias
        if self._noisy:
            eps += self._sigma * self.white_noise(k)
        if self._quantum:
            eps = self._quantum * np.round(eps / self._quantum)
        if self._limit:  # full scale: an over-range reading is exactly ±limit, which the estimator recognises
            np.clip(eps, -self._limit, self._limit, out=eps)
        frozen = np.array(frozen, dtype=float)
        for channel, start in self._stuck:
            if time >= start and k > 0:
                eps[int(channel)] = frozen[int(channel)]
            else:  # not stuck yet: this reading is the one it would freeze at
                frozen[int(channel)] = eps[int(channel)]
        for channel, start, value in self._saturated:
            if time >= start:
                eps[int(channel)] = value
        for channel, start in self._dead:
            if time >= start:
                eps[int(channel)] = np.nan
        for start, end in self._dropouts:
            if start <= time < end:
                eps[:] = np.nan
        return eps, frozen

    def _kernel_params(self) -> np.ndarray:
        """[period, quantum, limit, B's blocks (9 N_e, station-major, row-major), bias, σ, then each fault list as
        its count followed by its rows: stuck (channel, start), saturated (channel, start, value), dead (channel,
        start), dropouts (start, end)]."""
        parts = [np.array([self._period, self._quantum, self._limit]), self._blocks.ravel(), self._bias, self._sigma]
        for rows in (self._stuck, self._saturated, self._dead, self._dropouts):
            parts += [np.array([float(len(rows))]), rows.ravel()]
        return np.ascontiguousarray(np.concatenate(parts))


def _channel_times(key: str, rows: Sequence, num_channels: int, width: int) -> np.ndarray:
    """(count, width) float array of fault rows (channel, start_time[, value]), validated."""
    out = np.array([tuple(r) for r in rows], dtype=float).reshape(-1, width) if len(rows) else np.zeros((0, width))
    for row in out:
        channel = row[0]
        if not (channel == int(channel) and 0 <= channel < num_channels):
            raise ValueError(f"GaugeBridges: {key} channel {channel:g}; expected an integer in [0, {num_channels})")
    if not np.all(np.isfinite(out)):
        raise ValueError(f"GaugeBridges: {key}={rows!r}; expected finite start times and values")
    return out


@numba.njit(cache=True)
def bridge_reading(true, noise, time, params, frozen, readings) -> None:
    """readings (3·N_e,) ← the reading of the true strains `true` (3·N_e,) for the sample taken at `time` (s), with
    that sample's standard-normal draws `noise` (3·N_e, or empty without noise) and the settings `params`
    (`GaugeBridges.kernel_params`); `frozen` (3·N_e), the stuck channels' frozen values, is updated in place. The
    compiled twin of `GaugeBridges.reading`; calling it again at the same instant gives the same reading."""
    n3 = true.shape[0]
    period, quantum, limit = params[_P_PERIOD], params[_P_QUANTUM], params[_P_LIMIT]
    o_bias = _P_BLOCKS + 3 * n3
    o_sigma = o_bias + n3
    eps = np.empty(n3)
    for i in range(n3 // 3):
        for r in range(3):
            b = _P_BLOCKS + 9 * i + 3 * r
            c = 3 * i
            eps[c + r] = params[b] * true[c] + params[b + 1] * true[c + 1] + params[b + 2] * true[c + 2]
    for j in range(n3):
        x = eps[j] + params[o_bias + j]
        if noise.shape[0] > 0:
            x += params[o_sigma + j] * noise[j]
        if quantum > 0.0:
            x = quantum * np.round(x / quantum)
        if limit > 0.0:
            x = min(max(x, -limit), limit)
        eps[j] = x
    o = o_sigma + n3
    later = round(time / period) > 0  # not the first sample: a stuck channel has a previous reading
    count = int(params[o])
    for f in range(count):
        channel = int(params[o + 1 + 2 * f])
        if later and time >= params[o + 2 + 2 * f]:
            eps[channel] = frozen[channel]
        else:
            frozen[channel] = eps[channel]
    o += 1 + 2 * count
    count = int(params[o])
    for f in range(count):
        if time >= params[o + 2 + 3 * f]:
            eps[int(params[o + 1 + 3 * f])] = params[o + 3 + 3 * f]
    o += 1 + 3 * count
    count = int(params[o])
    for f in range(count):
        if time >= params[o + 2 + 2 * f]:
            eps[int(params[o + 1 + 2 * f])] = math.nan
    o += 1 + 2 * count
    count = int(params[o])
    for f in range(count):
        if params[o + 1 + 2 * f] <= time < params[o + 2 + 2 * f]:
            for j in range(n3):
                eps[j] = math.nan
    for j in range(n3):
        readings[j] = eps[j]
