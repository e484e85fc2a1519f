"""Virtual strain gauges on the simulated flexible link, with the non-idealities of real bridges.

`StrainGaugeArray` samples the link's ideal gauge strains (a constant linear read-out of the plant state, see
`FlexibleLinkModel.strain_readout`) at a fixed rate and holds them (zero-order hold) in its discrete state, once
as the hardware would deliver them (`strains`) and once noise-free (`strains_true`, the same sampling instants).

The signal chain of one sample, in the order the hardware applies it (`GaugeNoiseConfig`, every stage off by
default): misalignment of the bending bridges (rotates each station's (ε_y, ε_z) pair) → gain (gauge-factor)
error → constant bias → white noise → saturation → quantisation → faults (a dead channel reads NaN, a stuck channel
repeats its last reading). Channel index c ∈ [0, 3·N_e) is station c // 3, component c % 3 of [ε_α, ε_y, ε_z].

The noise of sample k (taken at t = k·sample_period) is a pure function of (seed, k), so the same seed gives the
same readings, and re-evaluating a context gives the same result.
"""

# No `from __future__ import annotations`: yaml_load_typed reads the dataclass field types at run time.
import copy
import dataclasses as dc
import math
import typing

import numpy as np
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.framework import Context, DiagramBuilder, DiscreteValues, LeafSystem

if typing.TYPE_CHECKING:
    from flexdrake.simulated_link import FlexibleLinkModel

__all__ = ["ChannelFault", "GaugeNoiseConfig", "StrainGaugeArray"]

_FloatOrList = list[float] | float  # list first: yaml_load_typed tries the union members in order
_NOISE_BLOCK = 1024  # samples of white noise drawn at once (noise stays a pure function of (seed, k))


@dc.dataclass
class ChannelFault:
    """A fault of one strain channel from a given time on."""

    channel: int = 0
    """Channel index in [0, 3·N_e): station channel // 3, component channel % 3 of [ε_α, ε_y, ε_z]."""
    start_time: float = 0.0
    """Time from which the fault is present (s); samples taken at t ≥ start_time are affected."""


@dc.dataclass
class GaugeNoiseConfig:
    """Non-idealities of the strain-gauge bridges and their acquisition; every one is off by default.

    Per-channel fields take one number for every channel, three for [ε_α, ε_y, ε_z] at every station, or 3·N_e
    for every channel separately.
    """

    seed: int = 0
    """Seed of the white noise."""
    white_noise_stddev: _FloatOrList = 0.0
    """σ of the additive white noise per sample (strain, dimensionless)."""
    bias: _FloatOrList = 0.0
    """Constant offset added to every reading (strain)."""
    gain_error: _FloatOrList = 0.0
    """Relative gauge-factor error g: the reading is (1 + g)·ε (dimensionless)."""
    bending_misalignment: _FloatOrList = 0.0
    """Angle φ (rad) by which each station's bending bridges are turned about the local +x axis: one value or one
    per station. The bridges read ε_y' = cos φ ε_y + sin φ ε_z and ε_z' = −sin φ ε_y + cos φ ε_z."""
    quantization_step: float | None = None
    """Resolution of the acquisition (strain per count); None for none."""
    saturation_limit: float | None = None
    """Readings are clipped to ±saturation_limit (strain); None for no limit."""
    dead_channels: list[ChannelFault] = dc.field(default_factory=list)
    """Channels that read NaN from their start_time on (a broken wire)."""
    stuck_channels: list[ChannelFault] = dc.field(default_factory=list)
    """Channels that repeat their last reading before start_time from then on (a frozen acquisition)."""


def _per_channel(key: str, value: _FloatOrList, num_stations: int) -> np.ndarray:
    """Expands a per-channel setting to shape (3·N_e,)."""
    x = np.atleast_1d(np.asarray(value, dtype=float))
    if x.size == 1:
        x = np.full(3 * num_stations, x[0])
    elif x.size == 3:
        x = np.tile(x, num_stations)
    elif x.size != 3 * num_stations:
        raise ValueError(f"GaugeNoiseConfig: {key}={value!r} must hold 1, 3 or 3·N_e = {3 * num_stations} numbers")
    if not np.all(np.isfinite(x)):
        raise ValueError(f"GaugeNoiseConfig: {key}={value!r} must be finite")
    return x


def _optional_positive(key: str, value: float | None) -> float:
    """0 stands for 'off'."""
    if value is None:
        return 0.0
    if not (math.isfinite(value) and value > 0.0):
        raise ValueError(f"GaugeNoiseConfig: {key}={value!r} must be None or a finite positive number")
    return float(value)


class StrainGaugeArray(LeafSystem):
    """The gauge bridges of a flexible link: sampled, held, non-ideal strain readings from the plant state.

    .. pydrake_system::

        name: StrainGaugeArray
        input_ports:
        - plant_state
        output_ports:
        - strains
        - strains_true

    `plant_state` is the plant's [q; v] (size plant.num_multibody_states()); `strains` and `strains_true` have size
    3·N_e (channels [ε_α, ε_y, ε_z] per station, stations concatenated), dimensionless. Samples are taken at
    t_k = k·sample_period (and at initialisation); as with every Drake discrete update, the sample taken at t_k
    is visible on the outputs for t_k < t ≤ t_(k+1) (zero-order hold), and the initialisation sample from the
    start. `strains_true` holds the same samples without any non-ideality, for evaluation only.
    """

    def __init__(
        self,
        strain_readout: np.ndarray,
        *,
        noise: GaugeNoiseConfig | None = None,
        sample_period: float = 1e-3,
    ) -> None:
        """Args:
        strain_readout: K_ε of shape (3·N_e, n_x) with ε = K_ε [q; v] (`FlexibleLinkModel.strain_readout`).
        noise: the non-idealities; none if None.
        sample_period: time between samples (s); 1 kHz by default.
        """
        super().__init__()
        K = np.array(strain_readout, dtype=float)
        if K.ndim != 2 or K.shape[0] % 3 != 0 or K.shape[0] == 0:
            raise ValueError(f"StrainGaugeArray: strain_readout has shape {K.shape}; expected (3·N_e, n_x)")
        if not (math.isfinite(sample_period) and sample_period > 0.0):
            raise ValueError(f"StrainGaugeArray: sample_period={sample_period!r} must be positive (s)")
        noise = GaugeNoiseConfig() if noise is None else noise
        num_channels = K.shape[0]
        num_stations = num_channels // 3
        self._K = K
        self._period = float(sample_period)
        noise = copy.deepcopy(noise)  # a private copy: never alias (or let the caller mutate) the config
        self._noise = noise
        if isinstance(noise.seed, bool) or not isinstance(noise.seed, int) or noise.seed < 0:
            raise ValueError(f"GaugeNoiseConfig: seed={noise.seed!r} must be an integer >= 0")
        self._sigma = _per_channel("white_noise_stddev", noise.white_noise_stddev, num_stations)
        if np.any(self._sigma < 0):
            raise ValueError(f"GaugeNoiseConfig: white_noise_stddev={noise.white_noise_stddev!r} must be >= 0")
        self._noisy = bool(np.any(self._sigma))
        self._bias = _per_channel("bias", noise.bias, num_stations)
        gain = 1.0 + _per_channel("gain_error", noise.gain_error, num_stations)
        phi = np.atleast_1d(np.asarray(noise.bending_misalignment, dtype=float))
        if phi.size not in (1, num_stations) or not np.all(np.isfinite(phi)):
            raise ValueError(
                f"GaugeNoiseConfig: bending_misalignment={noise.bending_misalignment!r} must be finite, one "
                f"angle or N_e = {num_stations} angles (rad)"
            )
        # The bridges' linear response: gain × (misalignment rotation of each station's (ε_y, ε_z)).
        bridge = np.eye(num_channels)
        for i, angle in enumerate(np.broadcast_to(phi, (num_stations,))):
            c, s = math.cos(angle), math.sin(angle)
            bridge[3 * i + 1 : 3 * i + 3, 3 * i + 1 : 3 * i + 3] = [[c, s], [-s, c]]
        self._bridge = gain[:, None] * bridge
        self._quantum = _optional_positive("quantization_step", noise.quantization_step)
        self._limit = _optional_positive("saturation_limit", noise.saturation_limit)
        for key in ("dead_channels", "stuck_channels"):
            for fault in getattr(noise, key):
                if not (0 <= fault.channel < num_channels) or not math.isfinite(fault.start_time):
                    raise ValueError(
                        f"GaugeNoiseConfig: {key} entry {fault!r} needs 0 <= channel < {num_channels} and a "
                        "finite start_time"
                    )
        self._dead = noise.dead_channels
        self._stuck = noise.stuck_channels
        self._noise_block_index: int | None = None
        self._noise_block = np.zeros((0, num_channels))

        self._state = self.DeclareVectorInputPort("plant_state", K.shape[1])
        measured = self.DeclareDiscreteState(num_channels)
        true = self.DeclareDiscreteState(num_channels)
        self._measured_index, self._true_index = measured, true
        self.DeclareStateOutputPort("strains", measured)
        self.DeclareStateOutputPort("strains_true", true)
        self.DeclareInitializationDiscreteUpdateEvent(self._sample)
        self.DeclarePeriodicDiscreteUpdateEvent(self._period, 0.0, self._sample)

    @staticmethod
    def AddToBuilder(
        *,
        builder: DiagramBuilder,
        plant: MultibodyPlant,
        link_model: "FlexibleLinkModel",
        noise: GaugeNoiseConfig | None = None,
        sample_period: float = 1e-3,
        name: str | None = None,
    ) -> "StrainGaugeArray":
        """Adds the gauges of `link_model` (on the finalised `plant` in `builder`) and connects the plant state."""
        gauges = builder.AddSystem(
            StrainGaugeArray(link_model.strain_readout(plant), noise=noise, sample_period=sample_period)
        )
        gauges.set_name(name if name is not None else f"{plant.GetModelInstanceName(link_model.model_instance)}_gauges")
        builder.Connect(plant.get_state_output_port(), gauges.get_input_port(0))
        return gauges

    # ------------------------------------------------------------------ properties
    @property
    def num_channels(self) -> int:
        """3·N_e."""
        return self._K.shape[0]

    @property
    def num_stations(self) -> int:
        """N_e."""
        return self._K.shape[0] // 3

    @property
    def sample_period(self) -> float:
        """Time between samples (s)."""
        return self._period

    # -------------------------------------------------------------------- sampling
    def _white_noise(self, k: int) -> np.ndarray:
        """Standard-normal draws of sample k, shape (3·N_e,), a pure function of (seed, k)."""
        block, row = divmod(k, _NOISE_BLOCK)
        if block != self._noise_block_index:
            rng = np.random.default_rng([self._noise.seed, block])
            self._noise_block = rng.standard_normal((_NOISE_BLOCK, self.num_channels))
            self._noise_block_index = block
        return self._noise_block[row]

    def _measure(self, true: np.ndarray, k: int) -> np.ndarray:
        """The bridges' and acquisition's reading of the true strains `true` (3·N_e,) at sample k."""
        eps = self._bridge @ true + self._bias
        if self._noisy:
            eps += self._sigma * self._white_noise(k)
        if self._limit:
            np.clip(eps, -self._limit, self._limit, out=eps)
        if self._quantum:
            eps = self._quantum * np.round(eps / self._quantum)
        return eps

    def _sample(self, context: Context, discrete_state: DiscreteValues) -> None:
        t = context.get_time()
        k = max(0, round(t / self._period))
        true = self._K @ self._state.Eval(context)
        measured = self._measure(true, k)
        if self._stuck and k > 0:
            previous = context.get_discrete_state(self._measured_index).get_value()
            for fault in self._stuck:
                if t >= fault.start_time:
                    measured[fault.channel] = previous[fault.channel]
        for fault in self._dead:
            if t >= fault.start_time:
                measured[fault.channel] = np.nan
        discrete_state.set_value(self._measured_index, measured)
        discrete_state.set_value(self._true_index, true)
