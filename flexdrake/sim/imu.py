"""The non-idealities of a simulated IMU at the clamp: white noise and a constant bias, per axis, for the
accelerometer and the gyroscope.

Drake's `Accelerometer` and `Gyroscope` (pydrake.systems.sensors) are ideal sensors. `ImuNoise` sits after them and
adds, to each axis of each, a constant bias and white noise of a given noise density (the number a data sheet
gives). It is a Diagram of Drake's C++ primitives, so a simulation pays no Python per sample for it.

**The noise stream.** Each of the six axes has its own L'Ecuyer MRG32k3a generator (P. L'Ecuyer, "Good parameters
and implementations for combined multiple recursive random number generators", Operations Research 47(1), 1999:
two order-3 recurrences modulo m1 = 2³² − 209 and m2 = 2³² − 22853, period ≈ 2¹⁹¹, designed to be computed
exactly in double precision), built from a discrete `LinearSystem` (the recurrences' linear combinations and the
shift of the state, every `sample_period`) and a `WrapToSystem` (the reductions modulo m1, m2) in a loop. The
arithmetic is exact: every product and sum is an integer below 2⁵³, and Drake's wrap, v − m·floor(v/m), floors a
quotient below 2²¹ in magnitude whose rounding error (≤ 2⁻³³) is smaller than the distance 1/m ≥ 2⁻³² of any
non-integer quotient from an integer. Each output z = (x1 − x2) mod m1 (an integer; the same `WrapToSystem`),
u = z / (m1 + 1), becomes a standard normal through a piecewise-linear inverse normal CDF: 64 segments, their
knots (Φ(ζ_i), ζ_i) for ζ_i evenly spaced on [−6, 6] (0.19 apart), built as F(u) − F(1 − u), F the lower half
(by symmetry), 1 − u from the complement (x2 − x1) mod m1 so that the steep tail segments multiply accurate small
numbers; F is a sum of clipped ramps (a `SparseMatrixGain` replicating u per segment, a `Saturation` clipping
each to its segment), weighted by the slopes in the `AffineSystem` that also scales by σ and adds the bias and the
true reading. Its samples have the normal's probability in every segment, spread uniformly within it; that adds
ζ-spacing²/12 to the variance, so the knots are divided by √(1 + 0.19²/12) = 1.0029 (`pwl_normal_stddev`): unit
variance, the CDF within 7.1e-4 of Φ everywhere (tests/sim/test_imu.py), tails cut at ±6 σ (probability 2e-9).
(Drake's C++ primitives have no logarithm for Box–Muller: `SymbolicVectorSystem` has, but a stateless one aborts
in any diagram with continuous state, its DoCalcTimeDerivatives demanding dynamics.) The generators' start states
are drawn from (seed, the IMU's own stream key) by numpy and set as the `LinearSystem`'s default state, so a
default context is seeded: the noise of sample k (the k-th update, at t = k·T, T the `sample_period`) is a pure
function of (seed, k), the same seed gives the same readings, and the IMU's streams are independent of the
gauges' (`flexdrake.sim.strain_gauges`) for the same seed. (Drake's `RandomSource` would need the caller to seed
the simulator's context with `SetRandomContext`: its default state is seeded from a per-process construction
counter, and pydrake 1.51 does not bind its `set_fixed_seed`.)

**From noise density to a sample's σ.** A data sheet gives the noise density N (µg/√Hz, °/s/√Hz): the square root
of the one-sided power spectral density of the white noise. An IMU sampled at period T whose output filter passes
the band up to the Nyquist frequency 1/(2T) delivers samples of standard deviation σ = N·√(1/(2T)) (the white
noise integrated over that band); that is what `ImuNoise` adds. An IMU whose output filter is narrower is quieter
than this by √(bandwidth · 2T): give the density scaled accordingly.

**The station's IMU** (`ImuNoiseConfig.mems()`, the scenario's `imu` default) is a consumer-grade 6-axis MEMS IMU
of the kind mounted on robot tools (e.g. Bosch BMI088: 175 µg/√Hz and 0.014 °/s/√Hz; TDK ICM-42688-P: 70 µg/√Hz
and 0.0028 °/s/√Hz; Analog Devices ADIS16470, an industrial part: 0.0066 °/s/√Hz): accelerometer 150 µg/√Hz, gyroscope
0.005 °/s/√Hz (a mid-range part); biases left after the usual turn-on calibration, a few mg and a few tenths of a
°/s, fixed per axis so that runs are reproducible (a real part's bias also drifts with temperature and time: not
modelled). What they do to the body-force model (docs/math.md section 3.8): the accelerometer's bias b reads as a
uniform load q·b on the link, q·L·|b| = 0.4 kg × 4.4 mg ≈ 0.02 N; its noise, 3.4 mg per sample at 1 kHz, 0.013 N
per sample. The gyroscope's noise enters through α, the filtered difference of ω (`ClampMotionFromImu`), which
amplifies it: this, not the accelerometer, is the IMU's main contribution to the wrench's noise. Its bias enters
only the centripetal term ω × (ω × p), quadratically (and α not at all): negligible.

**Sampling.** A discrete plant's acceleration is constant over each of its steps h. Drake's `Accelerometer` reads
the step that starts at its instant (`accelerometer_sampling: instant`). A real accelerometer delivering a sample
every T does not read one instant of a faster signal: its output filter averages over its period (a delta-velocity
output integrates exactly), and the noise above, σ = N·√(1/(2T)), is that of a white noise averaged over T (a
boxcar's noise bandwidth is 1/(2T)). With `accelerometer_sampling: mean` (the default) a sample taken at t_k is
the mean over [t_k, t_k + T]: at a period of m plant steps the mean of their m accelerations, the difference of
the arm's velocities over the period divided by T, evaluated at the sample's pose and velocity (first order in T);
at T = h the two are the same. The fused sensor reads it at t_k + T, when its own update uses that sample
(`flexdrake.core.imu_readout`: it compensates a sample with the motion of the previous one), so the mean needs no
read of the plant's acceleration port (measured: docs/simulation.md section 6). The gyroscope's ω is the value
at the instant in both (the pre-filter and α's filtered difference smooth it). The separate C++ chain
(`ImuNoise` after Drake's systems) samples instants only.
"""

# No `from __future__ import annotations`: yaml_load_typed reads the dataclass field types at run time.
import dataclasses as dc
import math

import numpy as np
import scipy.sparse
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import (
    AffineSystem,
    Demultiplexer,
    LinearSystem,
    Multiplexer,
    Saturation,
    SparseMatrixGain,
    WrapToSystem,
)

from flexdrake.core.checks import is_finite_real, is_real, plant_steps_per_sample
from flexdrake.core.imu_readout import (
    MRG32K3A_A12,
    MRG32K3A_A13,
    MRG32K3A_A21,
    MRG32K3A_A23,
    MRG32K3A_M1,
    MRG32K3A_M2,
    ImuReadout,
    lower_half_pwl,
    mrg32k3a_start_states,
    pwl_normal_stddev,
    reading_offset,
)

__all__ = [
    "ACCELEROMETER_SAMPLINGS",
    "G0",
    "ImuNoise",
    "ImuNoiseConfig",
    "accelerometer_sampling_problem",
    "imu_noise_problem",
    "imu_readout",
    "is_noise_free",
    "mrg32k3a_start_states",
    "pwl_normal_stddev",
]

_FloatOrList = list[float] | float  # list first: yaml_load_typed tries the union members in order
G0 = 9.80665
"""Standard gravity (m/s²): 1 g, the unit of accelerometer data sheets."""
_DEG = math.pi / 180.0
_AXES = ("accelerometer", "gyroscope")
ACCELEROMETER_SAMPLINGS = ("mean", "instant")
"""`ImuNoiseConfig.accelerometer_sampling`'s values."""


@dc.dataclass
class ImuNoiseConfig:
    """Non-idealities of an IMU at the clamp; `ImuNoiseConfig()` is an ideal IMU (every one off).

    Every field but `seed` takes one number for the three axes or three numbers, one per axis of the sensor frame
    (the clamp frame {C0}'s x, y, z). Noise densities are data-sheet numbers in SI units; `mems()` converts a data
    sheet's µg/√Hz and °/s/√Hz.
    """

    seed: int = 0
    """Seed of the white noise (the station sets it from the scenario's `random_seed`)."""
    accelerometer_noise_density: _FloatOrList = 0.0
    """N_a, the accelerometer's white-noise density (m/s²/√Hz): per sample σ = N_a·√(1/(2T)) (module docstring)."""
    accelerometer_bias: _FloatOrList = 0.0
    """Constant offset of the accelerometer's reading (m/s²)."""
    gyroscope_noise_density: _FloatOrList = 0.0
    """N_g, the gyroscope's white-noise density (rad/s/√Hz), per sample σ = N_g·√(1/(2T))."""
    gyroscope_bias: _FloatOrList = 0.0
    """Constant offset of the gyroscope's reading (rad/s)."""
    accelerometer_sampling: str = "mean"
    """What one accelerometer sample is, over the plant's steps (module docstring, "Sampling"): "mean" (the
    default), the mean specific force over the sample period that starts at the sample's instant, as an IMU whose
    output filter averages over its period delivers it (the band the noise's σ assumes); "instant", the value at
    the sample's instant, Drake's `Accelerometer` (the plant's step that starts there). The same at a sample
    period equal to the plant's step; "mean" is simulated in the fused sensor only."""

    @staticmethod
    def mems(seed: int = 0) -> "ImuNoiseConfig":
        """The station's realistic IMU: a mid-range consumer MEMS part after turn-on calibration (module docstring):
        accelerometer 150 µg/√Hz and a bias of (2, −3, 2.5) mg; gyroscope 0.005 °/s/√Hz and (0.2, −0.15, 0.1) °/s."""
        return ImuNoiseConfig(
            seed=seed,
            accelerometer_noise_density=150e-6 * G0,
            accelerometer_bias=[2e-3 * G0, -3e-3 * G0, 2.5e-3 * G0],
            gyroscope_noise_density=0.005 * _DEG,
            gyroscope_bias=[0.2 * _DEG, -0.15 * _DEG, 0.1 * _DEG],
        )


def _sigma_and_bias(config: ImuNoiseConfig, period: float) -> tuple[np.ndarray, np.ndarray]:
    """(σ per sample, bias), each (6,) [accelerometer x, y, z; gyroscope x, y, z], of a valid `config` sampled at
    `period` (s): σ = N·√(1/(2T)) (module docstring)."""
    scale = math.sqrt(1.0 / (2.0 * period))
    sigma = np.concatenate(
        [
            scale * _per_axis("", "", config.accelerometer_noise_density, non_negative=True),
            scale * _per_axis("", "", config.gyroscope_noise_density, non_negative=True),
        ]
    )
    bias = np.concatenate(
        [
            _per_axis("", "", config.accelerometer_bias, non_negative=False),
            _per_axis("", "", config.gyroscope_bias, non_negative=False),
        ]
    )
    return sigma, bias


def imu_readout(
    config: ImuNoiseConfig | None,
    *,
    sample_period: float,
    alpha_filter_time_constant: float,
    gyro_prefilter_time_constant: float,
    aligned: bool = False,
) -> ImuReadout:
    """The fused sensor's IMU readout (`flexdrake.core.imu_readout.ImuReadout`) that simulates this IMU: its bias
    and white noise added in the sensor's own update, from the same generator and seed as `ImuNoise` (so the
    readings equal that chain's); an ideal IMU if `config` is None; `aligned` as `ImuReadout.aligned`. Raises
    ValueError naming a bad field."""
    if config is None:
        config = ImuNoiseConfig()
    if (problem := imu_noise_problem(config)) is not None:
        raise ValueError(problem)
    if not (is_finite_real(sample_period) and sample_period > 0):
        raise ValueError(f"imu_readout: sample_period={sample_period!r}; expected a positive time (s)")
    sigma, bias = _sigma_and_bias(config, float(sample_period))
    return ImuReadout(
        sample_period=float(sample_period),
        alpha_filter_time_constant=alpha_filter_time_constant,
        gyro_prefilter_time_constant=gyro_prefilter_time_constant,
        noise_stddev=tuple(float(v) for v in sigma),
        bias=tuple(float(v) for v in bias),
        seed=config.seed,
        aligned=aligned,
    )


def _per_axis(where: str, key: str, value: object, *, non_negative: bool) -> np.ndarray | str:
    """`value` as (3,) floats, or the one-line problem."""
    items = value if isinstance(value, (list, tuple)) else [value]
    expected = "one finite number or three (x, y, z)" + (", each >= 0" if non_negative else "")
    if len(items) not in (1, 3) or not all(is_real(v) and is_finite_real(v) for v in items):
        return f"{where}.{key}={value!r}; expected {expected}"
    x = np.broadcast_to(np.asarray(items, dtype=float), (3,)).copy()
    if non_negative and np.any(x < 0):
        return f"{where}.{key}={value!r}; expected {expected}"
    return x


def imu_noise_problem(config: object, where: str = "ImuNoiseConfig") -> str | None:
    """The first invalid field of `config` as one line (`where`.key=value; expected ...), or None if it is valid."""
    if not isinstance(config, ImuNoiseConfig):
        return f"{where}={config!r}; expected an ImuNoiseConfig"
    seed = config.seed
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        return f"{where}.seed={seed!r}; expected an integer >= 0"
    for axis in _AXES:
        for key, non_negative in ((f"{axis}_noise_density", True), (f"{axis}_bias", False)):
            result = _per_axis(where, key, getattr(config, key), non_negative=non_negative)
            if isinstance(result, str):
                return result
    if config.accelerometer_sampling not in ACCELEROMETER_SAMPLINGS:
        return (
            f"{where}.accelerometer_sampling={config.accelerometer_sampling!r}; expected one of "
            f"{ACCELEROMETER_SAMPLINGS}"
        )
    return None


def accelerometer_sampling_problem(
    config: ImuNoiseConfig,
    *,
    sample_period: float,
    plant_step: float,
    fused: bool,
    where: str = "imu",
    keys: tuple[str, str, str] = ("sample_period", "time_step", "fused=True"),
) -> str | None:
    """Why `config.accelerometer_sampling` cannot be simulated at this sample period on a plant stepping every
    `plant_step` s, by the fused sensor (`fused`) or the separate C++ chain (Drake's `Accelerometer`: instants), as
    one line naming the caller's `keys` (the sample period's, the plant step's, what chooses the fused sensor), or
    None. "mean" needs whole plant steps per sample; at more than one the separate chain cannot average (at one, the
    mean is the instant)."""
    if config.accelerometer_sampling != "mean":
        return None
    period_key, step_key, fused_key = keys
    m = plant_steps_per_sample(sample_period, plant_step)
    if m is None:
        return (
            f"{where}.accelerometer_sampling='mean' at {period_key}={sample_period!r} s; expected a whole number of "
            f"{step_key}={plant_step!r} s (or accelerometer_sampling: instant)"
        )
    if m > 1 and not fused:
        return (
            f"{where}.accelerometer_sampling='mean' at {period_key}={sample_period!r} s ({m} steps of {step_key}="
            f"{plant_step!r} s) with the separate IMU chain (Drake's Accelerometer), which samples instants; "
            f"expected accelerometer_sampling: instant there, or the fused sensor ({fused_key})"
        )
    return None


def is_noise_free(config: ImuNoiseConfig) -> bool:
    """True if `config` adds no bias and no noise (an ideal IMU however it samples)."""
    ideal = ImuNoiseConfig(seed=config.seed, accelerometer_sampling=config.accelerometer_sampling)
    return config == ideal


class ImuNoise(Diagram):
    """Adds an IMU's bias and white noise (`ImuNoiseConfig`) to ideal accelerometer and gyroscope readings, in C++.
    It samples the readings it is given at its instants (Drake's `Accelerometer` gives instants): the config's
    `accelerometer_sampling` is for whoever builds the chain to honour (`AddSimulatedFlexibleLinkSensing` refuses
    "mean" over more than one plant step for this chain).

    .. pydrake_system::

        name: ImuNoise
        input_ports:
        - specific_force_true
        - angular_velocity_true
        output_ports:
        - specific_force
        - angular_velocity

    Inputs: the ideal readings, each (3,) in the sensor frame: the specific force a − g (m/s², Drake's
    `Accelerometer`) and the angular velocity (rad/s, Drake's `Gyroscope`). Outputs: the same plus each sensor's
    bias and white noise of σ = N·√(1/(2T)) per axis (module docstring), with direct feedthrough of the inputs.
    The noise is held in discrete state: a fresh draw at every t = k·T (k = 0, 1, ...), so a consumer sampling at
    T, such as `ClampMotionFromImu`, sees one draw per sample; a reader at the update instant t_k, before the
    update, and any reader in (t_(k−1), t_k] see draw k (draw 0 from the default context on).

    Inside: `generator` (`LinearSystem`, 36 states: six MRG32k3a streams) ⇄ `wrap` (`WrapToSystem`: the reductions
    modulo m1, m2, the outputs z and their complements) → `replicate`, `clip` (the piecewise-linear inverse CDF's
    segments) → `inputs` (`Multiplexer`, with the true readings) → `readings` (`AffineSystem`: y = u_true + bias +
    σ ⊙ Φ⁻¹(u)) → `outputs` (`Demultiplexer`). Seven C++ systems and no Python, but not cheaper than the previous
    Python system with two on-demand outputs: in a simulation loop each Drake primitive costs ~1.5 µs per sample,
    about what a Python crossing costs, and the seven together ~ the two crossings (benchmarks/bench_imu_chain.py;
    Drake's `RandomSource`, four systems and an unrestricted update, costs the same there).
    """

    def __init__(self, config: ImuNoiseConfig, *, sample_period: float) -> None:
        """Args: config: the non-idealities (validated: ValueError naming the field); sample_period: T (s), the
        period at which the readings are sampled, which sets the noise's σ per sample."""
        super().__init__()
        if (problem := imu_noise_problem(config)) is not None:
            raise ValueError(problem)
        if not (is_finite_real(sample_period) and sample_period > 0):
            raise ValueError(f"ImuNoise: sample_period={sample_period!r}; expected a positive time (s)")
        self._period = float(sample_period)
        self._seed = config.seed
        self._sigma, self._bias = _sigma_and_bias(config, self._period)
        builder = DiagramBuilder()
        generator = builder.AddNamedSystem("generator", _mrg32k3a_generator(6, self._period))
        generator.configure_default_state(mrg32k3a_start_states(self._seed, 6).ravel())
        wrap = builder.AddNamedSystem("wrap", WrapToSystem(24))
        for j in range(6):
            wrap.set_interval(2 * j, 0.0, MRG32K3A_M1)
            wrap.set_interval(2 * j + 1, 0.0, MRG32K3A_M2)
            wrap.set_interval(12 + j, 0.0, MRG32K3A_M1)  # the output z = (x1 − x2) mod m1, an integer in [0, m1)
            wrap.set_interval(18 + j, 0.0, MRG32K3A_M1)  # its complement (x2 − x1) mod m1 = m1 − z (z > 0)
        builder.Connect(generator.get_output_port(), wrap.get_input_port())
        builder.Connect(wrap.get_output_port(), generator.get_input_port())
        # u = z / (m1 + 1) and its complement w = 1 − u = ((x2 − x1) mod m1 + 1) / (m1 + 1), each exact to its own
        # rounding (so the steep tail segments of Φ⁻¹ multiply small, accurate numbers): Φ⁻¹(u) = F(u) − F(w), F
        # the lower half of the piecewise-linear inverse CDF, F(v) = z_0 + Σ_i s_i (clip(v, v_i, v_(i+1)) − v_i) on
        # the knots v_0 < ... < v_h = 1/2 (F = 0 from v = 1/2 on, so one of the two terms is always zero). The
        # complement's "+ 1/(m1 + 1)" moves into its clip limits: clip(v' + c, a, b) − a = clip(v', a − c, b − c)
        # − (a − c), so `replicate` is a plain sparse gain.
        v_knots, slopes = lower_half_pwl()
        h, c = len(slopes), 1.0 / (MRG32K3A_M1 + 1.0)
        rows, cols = np.arange(12 * h), np.empty(12 * h, dtype=int)
        for j in range(6):
            cols[2 * h * j : 2 * h * j + h] = 12 + j
            cols[2 * h * j + h : 2 * h * (j + 1)] = 18 + j
        pick = scipy.sparse.csc_matrix((np.full(12 * h, c), (rows, cols)), shape=(12 * h, 24))
        replicate = builder.AddNamedSystem("replicate", SparseMatrixGain(pick))
        builder.Connect(wrap.get_output_port(), replicate.get_input_port())
        low = np.tile(np.concatenate([v_knots[:-1], v_knots[:-1] - c]), 6)
        high = np.tile(np.concatenate([v_knots[1:], v_knots[1:] - c]), 6)
        clip = builder.AddNamedSystem("clip", Saturation(low, high))
        builder.Connect(replicate.get_output_port(), clip.get_input_port())
        inputs = builder.AddNamedSystem("inputs", Multiplexer([3, 3, 12 * h]))
        builder.Connect(clip.get_output_port(), inputs.get_input_port(2))
        signed = np.concatenate([slopes, -slopes])[np.newaxis, :]
        D = np.hstack([np.eye(6), np.kron(np.diag(self._sigma), signed)])
        # F's constant z_0 − Σ s_i v_i enters both halves and cancels; the complement's shifted limits leave c Σ s_i.
        y0 = reading_offset(self._sigma, self._bias)
        readings = builder.AddNamedSystem("readings", _stateless_affine(D, y0))  # y = u_true + bias + σ ⊙ Φ⁻¹(u)
        builder.Connect(inputs.get_output_port(), readings.get_input_port())
        outputs = builder.AddNamedSystem("outputs", Demultiplexer([3, 3]))
        builder.Connect(readings.get_output_port(), outputs.get_input_port())
        builder.ExportInput(inputs.get_input_port(0), "specific_force_true")
        builder.ExportInput(inputs.get_input_port(1), "angular_velocity_true")
        builder.ExportOutput(outputs.get_output_port(0), "specific_force")
        builder.ExportOutput(outputs.get_output_port(1), "angular_velocity")
        builder.BuildInto(self)

    @property
    def noise_stddev(self) -> np.ndarray:
        """σ per sample of [accelerometer x, y, z (m/s²); gyroscope x, y, z (rad/s)], (6,)."""
        return self._sigma.copy()

    @property
    def bias(self) -> np.ndarray:
        """The biases, in the order of `noise_stddev`, (6,)."""
        return self._bias.copy()

    @property
    def sample_period(self) -> float:
        """T (s): the noise draws a new sample at every t = k·T."""
        return self._period


def _mrg32k3a_generator(streams: int, period: float) -> LinearSystem:
    """The recurrences of `streams` MRG32k3a generators as a discrete LinearSystem (its wrap is outside, in a loop).

    State per stream j (6): [x1,n−1, x1,n−2, x1,n−3, x2,n−1, x2,n−2, x2,n−3]. Output (4·streams): per stream the
    unreduced combinations A12 x1,n−2 + A13 x1,n−3 and A21 x2,n−1 + A23 x2,n−3 (entries 2j, 2j + 1), then per stream
    x1,n−1 − x2,n−1 (entry 2·streams + j), then its negative (entry 3·streams + j). Input: the wrapped output; its
    first 2·streams entries, the new values [x1,n, x2,n], enter slots 0 and 3 at the update while the rest of the
    state shifts by one."""
    n, m = 6 * streams, 4 * streams
    A, B, C = np.zeros((n, n)), np.zeros((n, m)), np.zeros((m, n))
    for j in range(streams):
        s = 6 * j
        for c in (0, 3):  # each component: [new, x_n−1, x_n−2] <- [input, x_n−1, x_n−2]
            B[s + c, 2 * j + c // 3] = 1.0
            A[s + c + 1, s + c] = 1.0
            A[s + c + 2, s + c + 1] = 1.0
        C[2 * j, s + 1], C[2 * j, s + 2] = MRG32K3A_A12, MRG32K3A_A13
        C[2 * j + 1, s + 3], C[2 * j + 1, s + 5] = MRG32K3A_A21, MRG32K3A_A23
        C[2 * streams + j, s], C[2 * streams + j, s + 3] = 1.0, -1.0
        C[3 * streams + j, s], C[3 * streams + j, s + 3] = -1.0, 1.0
    return LinearSystem(A, B, C, np.zeros((m, m)), period)


def _stateless_affine(D: np.ndarray, y0: np.ndarray) -> AffineSystem:
    """y = D u + y0, no state (Drake's AffineSystem with zero states)."""
    return AffineSystem(np.zeros((0, 0)), np.zeros((0, D.shape[1])), np.zeros(0), np.zeros((D.shape[0], 0)), D, y0)
