"""A clamp IMU's readings turned into the clamp's motion [a_C0, ω, α], inside the fused sensor's one update.

The body-force model (docs/math.md section 3.8) needs the clamp frame {C0}'s linear acceleration a_C0, angular
velocity ω and angular acceleration α, in {C0}. An IMU at the clamp measures the specific force m = a − g and ω.
`ImuReadout` describes what the fused sensor (`flexdrake.systems.link_sensor.FlexibleLinkSensor`) does with one
sample of those readings, in its compiled update (`imu_sample`, called from `_packed_kernel.sensor_step`):

1. In simulation only, the IMU's non-idealities: a constant bias and white noise per axis (σ per sample from the
   data sheet's noise density, `flexdrake.sim.imu`), from the same generator as the C++ `flexdrake.sim.imu.ImuNoise`
   (six L'Ecuyer MRG32k3a streams, exact in double precision, and the same piecewise-linear inverse normal CDF):
   draw k at the k-th sample, a pure function of (seed, k). On hardware the readings already carry their noise:
   `noise_stddev` and `bias` zero.
2. ω low-passed (first order, time constant τ_p: ω̃_k = a ω̃_(k−1) + (1 − a) ω_k, a = exp(−T/τ_p), ω̃_(−1) = 0), the
   station's gyro pre-filter, so that α sees a second-order filter.
3. α by the filtered difference of ω̃: Δ_k = (ω̃_k − ω̃_(k−1))/T (0 at the first sample), α_k = α_(k−1) + γ (Δ_k −
   α_(k−1)), γ = 1 − exp(−T/τ_α): `flexdrake.systems.clamp_motion.ClampMotionFromImu`'s filter.
4. a_C0 = m + g_C0 with the estimator's own gravity in {C0} at this sample, so that the model's g − a_C0 = −m.

These are the equations of the C++ chain `ImuNoise` → gyro pre-filter → `ClampMotionFromImu` that the separate
systems use (`tests/core/test_imu_readout.py` holds the two equal); the difference is when: the chain samples at
t_k in the discrete updates and its reader, the sensor's update at t_k, sees the sample of t_(k−1), while the fused
sensor processes the readings of t_k in its own update and pays no extra system per sample (measured in
docs/architecture.md: the chain's C++ systems cost ~half the plant's step at 500 Hz). By default it then compensates
the sample of t_k with the motion of t_(k−1), as the chain's reader does, so that the fused sensor equals the
separate systems; `aligned` uses the motion of t_k itself.

The processing state (`IMU_STATE_SIZE` numbers: the generators, ω̃, ω̃_(k−1), α, the sample count, the held
motion, the last sample's time and a copy of all of these before that sample) lives in the sensor's state vector.
The copy makes a repeated call at the same instant (Drake's initialisation event and the periodic event at t = 0;
the numpy fallback's second call) process the sample again from the same start instead of advancing twice.
"""

from __future__ import annotations

import dataclasses as dc
import math

import numba
import numpy as np

from flexdrake.core._sample_state import begin_sample
from flexdrake.core.checks import is_finite_real

__all__ = [
    "IMU_STATE_SIZE",
    "MRG32K3A_M1",
    "MRG32K3A_M2",
    "ImuReadout",
    "imu_sample",
    "lower_half_pwl",
    "mrg32k3a_start_states",
    "pwl_normal_stddev",
    "reading_offset",
]

# L'Ecuyer's MRG32k3a: x1,n = (A12 x1,n−2 + A13 x1,n−3) mod M1, x2,n = (A21 x2,n−1 + A23 x2,n−3) mod M2, output
# u = ((x1,n − x2,n) mod M1) / (M1 + 1).
MRG32K3A_M1 = 4294967087.0
MRG32K3A_M2 = 4294944443.0
MRG32K3A_A12, MRG32K3A_A13, MRG32K3A_A21, MRG32K3A_A23 = 1403580.0, -810728.0, 527612.0, -1370589.0
PWL_SEGMENTS = 64
"""Segments of the piecewise-linear inverse normal CDF (`flexdrake.sim.imu`'s module docstring)."""
PWL_Z = 6.0
"""Its range: z in [−6, 6] (|z| > 6 has probability 2e-9)."""
_STREAM = 0x1A0  # the IMU's seed-sequence key, so that its draws are independent of the gauges' for one seed

_GEN, _FILT, _PREV, _ALPHA, _COUNT, _HELD, _TIME, _COPY = 0, 36, 39, 42, 45, 46, 55, 56
_LIVE = _TIME  # the processing state proper: [0, 55), then the time and the copy (`core._sample_state`)
IMU_STATE_SIZE = _COPY + _LIVE
"""Size of the processing state in the sensor's state vector (module docstring)."""
_P_SIGMA, _P_OFFSET, _P_NOISE, _P_PREFILTER, _P_GAIN, _P_PERIOD, _P_ALIGNED, _P_SIZE = 0, 6, 12, 13, 14, 15, 16, 17


def mrg32k3a_start_states(seed: int, streams: int) -> np.ndarray:
    """(streams, 6) start states [x1,n−1, x1,n−2, x1,n−3, x2,n−1, x2,n−2, x2,n−3] of independent MRG32k3a streams,
    drawn from (seed, the IMU's stream key): each component's three values in [0, m), not all zero."""
    rng = np.random.default_rng([seed, _STREAM])
    states = np.empty((streams, 6))
    for j in range(streams):
        for k, m in ((0, MRG32K3A_M1), (3, MRG32K3A_M2)):
            x = np.zeros(3)
            while not np.any(x):
                x = rng.integers(0, int(m), size=3).astype(float)
            states[j, k : k + 3] = x
    return states


def pwl_normal_stddev() -> float:
    """σ of the piecewise-linear inverse CDF's samples before its rescaling (z evenly spaced knots): each segment
    [z_i, z_(i+1)] holds the normal's probability p_i, spread uniformly, so E[z²] = Σ p_i (z_i² + z_i z_(i+1) +
    z_(i+1)²) / 3 (the clamped tails, probability 2e-9, at the end knots)."""
    z = np.linspace(-PWL_Z, PWL_Z, PWL_SEGMENTS + 1)
    cdf = np.array([0.5 * (1.0 + math.erf(v / math.sqrt(2.0))) for v in z])
    p = np.diff(cdf)
    second = float(np.sum(p * (z[:-1] ** 2 + z[:-1] * z[1:] + z[1:] ** 2) / 3) + 2 * cdf[0] * PWL_Z**2)
    return math.sqrt(second)


def lower_half_pwl() -> tuple[np.ndarray, np.ndarray]:
    """(v knots (h + 1,), slopes (h,)) of the lower half of the piecewise-linear inverse normal CDF: v_i = Φ(ζ_i) for
    ζ evenly spaced on [−Z, 0] (half of `PWL_SEGMENTS` segments), z_i = ζ_i / `pwl_normal_stddev()` (unit
    variance); F(v) = z_0 + Σ_i s_i (clip(v, v_i, v_(i+1)) − v_i), zero from v = 1/2 on."""
    zeta = np.linspace(-PWL_Z, 0.0, PWL_SEGMENTS // 2 + 1)
    v = np.array([0.5 * (1.0 + math.erf(x / math.sqrt(2.0))) for x in zeta])
    v[-1] = 0.5
    return v, np.diff(zeta / pwl_normal_stddev()) / np.diff(v)


def reading_offset(noise_stddev, bias) -> np.ndarray:
    """The constant part of each noisy reading, bias − σ c Σ s_i (6,): the inverse CDF's two halves are summed
    without their constants (F's z_0 − Σ s_i v_i cancels between them), and the complement's clip limits, shifted
    by c = 1/(m1 + 1), leave c Σ s_i (`flexdrake.sim.imu.ImuNoise` and `imu_sample` alike)."""
    slopes = lower_half_pwl()[1]
    c = 1.0 / (MRG32K3A_M1 + 1.0)
    return np.asarray(bias, dtype=float) - np.asarray(noise_stddev, dtype=float) * (c * float(np.sum(slopes)))


def _six(name: str, value: object) -> np.ndarray:
    x = np.asarray(value, dtype=float)
    if x.shape != (6,) or not np.all(np.isfinite(x)):
        raise ValueError(
            f"ImuReadout: {name}={value!r}; expected 6 finite numbers [accelerometer x, y, z; gyroscope x, y, z]"
        )
    return x


@dc.dataclass(frozen=True)
class ImuReadout:
    """How the fused sensor turns an IMU's readings into the clamp's motion (module docstring).

    Attributes:
        sample_period: T (s), the sensor's (the gauges') period; the IMU is read once per sample.
        alpha_filter_time_constant: τ_α (s) of the low-pass on the difference of ω (`ClampMotionFromImu`'s).
        gyro_prefilter_time_constant: τ_p (s) of the low-pass on ω before its difference; 0: none.
        noise_stddev: σ per sample of [accelerometer x, y, z (m/s²); gyroscope x, y, z (rad/s)] (6,) added in
            simulation (`flexdrake.sim.imu.ImuNoiseConfig.readout`); zeros on hardware.
        bias: the constant offsets added in simulation, in the same order (6,).
        seed: the noise's seed (the generators' start states, `mrg32k3a_start_states`).
        aligned: False (the default): the estimate of the sample at t_k is compensated with the motion of the
            IMU's sample at t_(k−1) (zeros at the first sample), exactly what the separate chain delivers, so that
            the fused sensor equals the separate systems; True: with the motion of t_k itself, one sample (T) less
            latency (measured in docs/architecture.md: at an impact this changes what the controller sees).
    """

    sample_period: float
    alpha_filter_time_constant: float = 0.005
    gyro_prefilter_time_constant: float = 0.005
    noise_stddev: tuple[float, ...] = (0.0,) * 6
    bias: tuple[float, ...] = (0.0,) * 6
    seed: int = 0
    aligned: bool = False

    def __post_init__(self) -> None:
        T = self.sample_period
        if not (is_finite_real(T) and T > 0):
            raise ValueError(f"ImuReadout: sample_period={T!r}; expected a positive time (s)")
        for name in ("alpha_filter_time_constant", "gyro_prefilter_time_constant"):
            tau = getattr(self, name)
            if not (is_finite_real(tau) and tau >= 0):
                raise ValueError(f"ImuReadout: {name}={tau!r}; expected a time >= 0 (s)")
        sigma = _six("noise_stddev", self.noise_stddev)
        if np.any(sigma < 0):
            raise ValueError(f"ImuReadout: noise_stddev={self.noise_stddev!r}; expected 6 numbers >= 0")
        _six("bias", self.bias)
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ValueError(f"ImuReadout: seed={self.seed!r}; expected an integer >= 0")
        if not isinstance(self.aligned, bool):
            raise ValueError(f"ImuReadout: aligned={self.aligned!r}; expected True or False")

    @property
    def noisy(self) -> bool:
        """True if the readout adds noise (any σ > 0)."""
        return bool(np.any(np.asarray(self.noise_stddev, dtype=float) > 0))

    def kernel_params(self) -> np.ndarray:
        """`imu_sample`'s parameter vector: [σ (6), the readings' constant offset (6), noise on, pre-filter a, α gain
        γ, T, aligned]."""
        T = float(self.sample_period)
        params = np.zeros(_P_SIZE)
        params[_P_SIGMA : _P_SIGMA + 6] = self.noise_stddev
        params[_P_OFFSET : _P_OFFSET + 6] = reading_offset(self.noise_stddev, self.bias)
        params[_P_NOISE] = 1.0 if self.noisy else 0.0
        tau_p, tau_a = self.gyro_prefilter_time_constant, self.alpha_filter_time_constant
        params[_P_PREFILTER] = 0.0 if tau_p == 0 else math.exp(-T / tau_p)
        params[_P_GAIN] = 1.0 if tau_a == 0 else 1.0 - math.exp(-T / tau_a)
        params[_P_PERIOD] = T
        params[_P_ALIGNED] = 1.0 if self.aligned else 0.0
        return params

    def initial_state(self) -> np.ndarray:
        """The processing state before the first sample (`IMU_STATE_SIZE`,): the generators' start states, zero
        filters, no sample taken."""
        state = np.zeros(IMU_STATE_SIZE)
        state[_GEN : _GEN + 36] = mrg32k3a_start_states(self.seed, 6).ravel()
        state[_TIME] = np.nan
        return state


@numba.njit(cache=True)
def _wrap(v: float, m: float) -> float:
    """v mod m in [0, m), as Drake's `WrapToSystem`: v − m·floor(v/m) (exact for the generators' integers)."""
    return v - m * math.floor(v / m)


@numba.njit(cache=True)
def _half_inverse_cdf(v: float, lo_shift: float, knots: np.ndarray, slopes: np.ndarray) -> float:
    """Σ_i s_i clip(v, v_i − shift, v_(i+1) − shift): the lower half F less its constant (which cancels)."""
    total = 0.0
    for i in range(slopes.shape[0]):
        lo, hi = knots[i] - lo_shift, knots[i + 1] - lo_shift
        total += slopes[i] * min(max(v, lo), hi)
    return total


@numba.njit(cache=True)
def _draw_and_advance(gen: np.ndarray, knots: np.ndarray, slopes: np.ndarray, z: np.ndarray) -> None:
    """z (6,) ← the standard normals of the generators' current state (F(u) − F(1 − u) less F's constants, as
    `ImuNoise` forms them: the caller adds −c Σ s); then every stream advances by one."""
    c = 1.0 / (MRG32K3A_M1 + 1.0)
    for j in range(6):
        s = 6 * j
        x1, x2 = gen[s], gen[s + 3]
        u = _wrap(x1 - x2, MRG32K3A_M1) * c
        w = _wrap(x2 - x1, MRG32K3A_M1) * c  # 1 − u less c: F(w + c) = its clip with the limits shifted by c
        z[j] = _half_inverse_cdf(u, 0.0, knots, slopes) - _half_inverse_cdf(w, c, knots, slopes)
        new1 = _wrap(MRG32K3A_A12 * gen[s + 1] + MRG32K3A_A13 * gen[s + 2], MRG32K3A_M1)
        new2 = _wrap(MRG32K3A_A21 * gen[s + 3] + MRG32K3A_A23 * gen[s + 5], MRG32K3A_M2)
        gen[s + 2], gen[s + 1], gen[s] = gen[s + 1], gen[s], new1
        gen[s + 5], gen[s + 4], gen[s + 3] = gen[s + 4], gen[s + 3], new2


@numba.njit(cache=True)
def imu_sample(
    readings: np.ndarray,
    gravity_C0: np.ndarray,
    time: float,
    params: np.ndarray,
    knots: np.ndarray,
    slopes: np.ndarray,
    state: np.ndarray,
    motion: np.ndarray,
) -> None:
    """One sample of the readout (module docstring): motion (9,) ← [a_C0, ω̃, α] in {C0}; `state` advanced.

    The motion written is this sample's with `aligned`, else the previous sample's (`ImuReadout.aligned`).

    Args: readings [m (3, m/s²); ω (3, rad/s)] in {C0} (ideal in simulation: the noise is added here); gravity_C0
    (3,) the estimator's gravity in {C0}; time the sample's instant (a repeat of the last one processes it again
    from the same start); params `ImuReadout.kernel_params()`; knots, slopes `lower_half_pwl()`; state
    (`IMU_STATE_SIZE`,), from `ImuReadout.initial_state()`.
    """
    begin_sample(state, _LIVE, time)
    m = np.empty(6)
    for k in range(6):
        m[k] = readings[k]
    if params[_P_NOISE] > 0.5:
        z = np.empty(6)
        _draw_and_advance(state[_GEN : _GEN + 36], knots, slopes, z)
        for k in range(6):
            m[k] += params[_P_SIGMA + k] * z[k]
    for k in range(6):
        m[k] += params[_P_OFFSET + k]
    a = params[_P_PREFILTER]
    gain = params[_P_GAIN]
    T = params[_P_PERIOD]
    started = state[_COUNT] > 0.5
    for k in range(3):
        filtered = a * state[_FILT + k] + (1.0 - a) * m[3 + k]
        state[_FILT + k] = filtered
        difference = (filtered - state[_PREV + k]) / T if started else 0.0
        state[_PREV + k] = filtered
        alpha = (1.0 - gain) * state[_ALPHA + k] + gain * difference
        state[_ALPHA + k] = alpha
        motion[k] = m[k] + gravity_C0[k]
        motion[3 + k] = filtered
        motion[6 + k] = alpha
    state[_COUNT] += 1.0
    if params[_P_ALIGNED] < 0.5:  # the motion of the previous sample is used; this one is held for the next
        for k in range(9):
            used = state[_HELD + k]
            state[_HELD + k] = motion[k]
            motion[k] = used
