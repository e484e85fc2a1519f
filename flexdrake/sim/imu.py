"""The non-idealities of a simulated IMU at the clamp: white noise and a constant bias, per axis, for the
accelerometer and the gyroscope.

Drake's `Accelerometer` and `Gyroscope` (pydrake.systems.sensors) are ideal sensors. `ImuNoise` sits after them and
adds, to each axis of each, a constant bias and white noise of a given noise density (the number a data sheet
gives). The noise of sample k (the sample interval [k·T, (k+1)·T) that the context time falls in, T the
`sample_period`) is a pure function of (seed, k), as the gauges' noise is (`flexdrake.sim.strain_gauges`): the same
seed gives the same readings, and re-evaluating a context gives the same result. The IMU's streams are drawn
from their own seed sequence, independent of the gauges' for the same seed.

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
"""

# No `from __future__ import annotations`: yaml_load_typed reads the dataclass field types at run time.
import dataclasses as dc
import math

import numpy as np
from pydrake.systems.framework import BasicVector, Context, LeafSystem

from flexdrake.core.checks import is_finite_real, is_real

__all__ = ["G0", "ImuNoise", "ImuNoiseConfig", "imu_noise_problem"]

_FloatOrList = list[float] | float  # list first: yaml_load_typed tries the union members in order
_NOISE_BLOCK = 1024  # samples drawn at once (the noise stays a pure function of (seed, k))
_STREAM = 0x1A0  # the IMU's seed-sequence key, so that its draws are independent of the gauges' for one seed
G0 = 9.80665
"""Standard gravity (m/s²): 1 g, the unit of accelerometer data sheets."""
_DEG = math.pi / 180.0
_AXES = ("accelerometer", "gyroscope")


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
    return None


class ImuNoise(LeafSystem):
    """Adds an IMU's bias and white noise (`ImuNoiseConfig`) to ideal accelerometer and gyroscope readings.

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
    bias and the white noise of the sample interval that the context's time falls in (module docstring), computed
    on demand (a consumer sampling at `sample_period`, such as `ClampMotionFromImu`, sees one draw per sample).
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
        scale = math.sqrt(1.0 / (2.0 * self._period))
        sigma = [
            scale * _per_axis("", "", config.accelerometer_noise_density, non_negative=True),
            scale * _per_axis("", "", config.gyroscope_noise_density, non_negative=True),
        ]
        bias = [
            _per_axis("", "", config.accelerometer_bias, non_negative=False),
            _per_axis("", "", config.gyroscope_bias, non_negative=False),
        ]
        self._sigma = np.concatenate(sigma)
        self._bias = np.concatenate(bias)
        self._block_index: int | None = None
        self._block = np.zeros((0, 6))
        inputs = [
            self.DeclareVectorInputPort("specific_force_true", 3),
            self.DeclareVectorInputPort("angular_velocity_true", 3),
        ]
        for i, name in enumerate(("specific_force", "angular_velocity")):
            self.DeclareVectorOutputPort(
                name,
                3,
                lambda context, output, i=i: self._calc(context, output, i, inputs[i]),
                prerequisites_of_calc={self.time_ticket(), inputs[i].ticket()},
            )

    @property
    def noise_stddev(self) -> np.ndarray:
        """σ per sample of [accelerometer x, y, z (m/s²); gyroscope x, y, z (rad/s)], (6,)."""
        return self._sigma.copy()

    @property
    def bias(self) -> np.ndarray:
        """The biases, in the order of `noise_stddev`, (6,)."""
        return self._bias.copy()

    def sample_index(self, t: float) -> int:
        """k of the sample interval [k·T, (k+1)·T) holding time t (a sample instant belongs to its own interval)."""
        return max(0, math.floor(t / self._period + 1e-9))

    def _draws(self, k: int) -> np.ndarray:
        """Standard-normal draws of sample k, (6,), a pure function of (seed, k)."""
        block, row = divmod(k, _NOISE_BLOCK)
        if block != self._block_index:
            self._block = np.random.default_rng([self._seed, _STREAM, block]).standard_normal((_NOISE_BLOCK, 6))
            self._block_index = block
        return self._block[row]

    def _calc(self, context: Context, output: BasicVector, i: int, port) -> None:
        sl = slice(3 * i, 3 * i + 3)
        value = port.Eval(context) + self._bias[sl]
        if np.any(self._sigma[sl]):
            value = value + self._sigma[sl] * self._draws(self.sample_index(context.get_time()))[sl]
        output.SetFromVector(value)
