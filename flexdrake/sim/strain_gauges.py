"""Virtual strain gauges on the simulated flexible link, with the non-idealities of real bridges.

`StrainGaugeArray` samples the link's ideal gauge strains (a constant linear read-out of the plant state, see
`FlexibleLinkModel.strain_readout`) at a fixed rate and holds them (zero-order hold) in its discrete state, once
as the hardware would deliver them (`strains`) and once noise-free (`strains_true`, the same sampling instants).

The signal chain of one sample, in the order the hardware applies it (`GaugeNoiseConfig`, every stage off by
default): misalignment of the bending bridges (rotates each station's (ε_y, ε_z) pair) → gain (gauge-factor)
error → constant bias → white noise → quantisation → saturation at full scale (an over-range reading is exactly
±saturation_limit, as an ADC's end code) → faults (a dead channel reads NaN, a stuck channel repeats its last
reading, a saturated channel reads a fixed rail value, a dropout blanks every channel for a window). An estimator
told the full scale (`saturation_limit` of `LinkEstimator`, which `AddFlexibleLinkSensing`
passes on) drops over-range readings like dead ones; a stuck channel cannot be told from a steady reading by any
estimator and gives wrong numbers while `valid` stays 1, as it would on hardware. Channel index c ∈ [0, 3·N_e) is
station c // 3, component c % 3 of [ε_α, ε_y, ε_z].

The noise of sample k (taken at t = k·sample_period) is a pure function of (seed, k), so the same seed gives the
same readings, and re-evaluating a context gives the same result.

Timing. A sample taken at t_k reads the plant state of the instant t_k (the state before the plant's step at t_k,
the one every update event at t_k sees). `strains` holds it from t_k on, like any Drake discrete state: an update
event at t_k still reads the previous sample there. `strains_now` is the reading the gauges take *now*: read by an
update event at a gauge instant t_k it is the sample of t_k itself, the value `strains` then holds; a consumer that
samples at the gauge instants (`FlexibleLinkSensor`) reads it to see the strains and the arm of the same instant.

Cost. `StrainGaugeArray` is a small diagram. The noise-free read-out ε = K_ε x is a C++ `MatrixGain`. With ideal
gauges (the default) it is sampled by a C++ `ZeroOrderHold`, and a Python system only supplies the initialisation
sample (once, at initialisation: a `ZeroOrderHold` takes its first sample at the first step), so no Python code
runs per step, `strains` is `strains_true` and `strains_now` is the read-out itself. With any non-ideality
configured, a Python system applies the non-idealities: its `strains_now` output computes the reading of the
current sample, and its periodic update stores that same value (one evaluation per sample when both happen at the
sample instant: the output is cached). The non-idealities themselves are `flexdrake.core.gauge_bridges`
(`gauge_bridges` builds the model from a `GaugeNoiseConfig`), which the fused sensor also runs compiled inside its
own update: a fused sensor can read the array built `sampled_by_consumer` (the C++ read-out alone), or, as the
station's fused wiring does, the plant's state itself (`systems.link_sensor.PlantStateReadout`, with this module's
read-out matrix K_ε): no system of the gauges runs at all then.
"""

# No `from __future__ import annotations`: yaml_load_typed reads the dataclass field types at run time.
import copy
import dataclasses as dc
import math
import typing

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.framework import Context, Diagram, DiagramBuilder, DiscreteValues, LeafSystem, ValueProducer
from pydrake.systems.primitives import MatrixGain

from flexdrake.core.checks import is_finite_real, is_real
from flexdrake.core.gauge_bridges import GaugeBridges
from flexdrake.systems.primitives import InitializedZeroOrderHold

if typing.TYPE_CHECKING:
    from flexdrake.sim.simulated_link import FlexibleLinkModel

__all__ = ["ChannelFault", "ChannelSaturation", "Dropout", "GaugeNoiseConfig", "StrainGaugeArray", "gauge_bridges"]

_FloatOrList = list[float] | float  # list first: yaml_load_typed tries the union members in order


@dc.dataclass
class ChannelFault:
    """A fault of one strain channel from a given time on."""

    channel: int = 0
    """Channel index in [0, 3·N_e): station channel // 3, component channel % 3 of [ε_α, ε_y, ε_z]."""
    start_time: float = 0.0
    """Time from which the fault is present (s); samples taken at t ≥ start_time are affected."""


@dc.dataclass
class ChannelSaturation:
    """A channel whose amplifier is driven to a rail from a given time on (e.g. a broken half-bridge, or a gauge
    debonded under load): it reads the constant `value` whatever the strain."""

    channel: int = 0
    """Channel index in [0, 3·N_e), as for `ChannelFault`."""
    start_time: float = 0.0
    """Time from which the channel is railed (s); samples taken at t ≥ start_time read `value`."""
    value: float | None = None
    """The railed reading (strain); None for +saturation_limit (the amplifier's positive full scale, which an
    estimator told the full scale drops as over-range). A value inside the full scale is a wrong but plausible
    reading, which the estimator's consistency test has to catch."""


@dc.dataclass
class Dropout:
    """An acquisition dropout: every channel reads NaN for the samples taken at start_time ≤ t < end_time (a lost
    bus or a driver restart); the estimator flags those samples invalid (`valid` 0) and holds its last estimate."""

    start_time: float = 0.0
    """Start of the window (s)."""
    end_time: float = 0.0
    """End of the window (s), > start_time; the sample at end_time reads again."""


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
    """Full scale (strain): readings are clipped to ±saturation_limit (after quantisation); None for no limit."""
    dead_channels: list[ChannelFault] = dc.field(default_factory=list)
    """Channels that read NaN from their start_time on (a broken wire)."""
    stuck_channels: list[ChannelFault] = dc.field(default_factory=list)
    """Channels that repeat their last reading before start_time from then on (a frozen acquisition). No estimator
    can tell a frozen reading from a steady one: the estimates are wrong with `valid` = 1, as on hardware."""
    saturated_channels: list[ChannelSaturation] = dc.field(default_factory=list)
    """Channels railed at a fixed reading from their start_time on (`ChannelSaturation`), applied after `stuck`."""
    dropouts: list[Dropout] = dc.field(default_factory=list)
    """Windows in which every channel reads NaN (`Dropout`), applied last."""


def _per_channel(key: str, value: _FloatOrList, num_stations: int) -> np.ndarray:
    """Expands a per-channel setting to shape (3·N_e,)."""
    items = value if isinstance(value, (list, tuple, np.ndarray)) else [value]
    if not all(is_real(v) for v in np.ravel(np.asarray(items, dtype=object))):
        raise ValueError(f"GaugeNoiseConfig: {key}={value!r} must hold numbers")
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
    if not (is_finite_real(value) and value > 0.0):
        raise ValueError(f"GaugeNoiseConfig: {key}={value!r} must be None or a finite positive number")
    return float(value)


def gauge_bridges(noise: GaugeNoiseConfig, num_channels: int, sample_period: float) -> GaugeBridges:
    """The bridges' model of `noise` for `num_channels` (3·N_e) channels sampled every `sample_period` (s): `noise`
    validated (ValueError naming the field) and expanded per channel (`flexdrake.core.gauge_bridges.GaugeBridges`,
    e.g. for `FlexibleLinkSensor(gauge_bridges=...)`)."""
    num_stations = num_channels // 3
    if isinstance(noise.seed, bool) or not isinstance(noise.seed, int) or noise.seed < 0:
        raise ValueError(f"GaugeNoiseConfig: seed={noise.seed!r} must be an integer >= 0")
    sigma = _per_channel("white_noise_stddev", noise.white_noise_stddev, num_stations)
    if np.any(sigma < 0):
        raise ValueError(f"GaugeNoiseConfig: white_noise_stddev={noise.white_noise_stddev!r} must be >= 0")
    bias = _per_channel("bias", noise.bias, num_stations)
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
    quantum = _optional_positive("quantization_step", noise.quantization_step)
    limit = _optional_positive("saturation_limit", noise.saturation_limit)
    for key in ("dead_channels", "stuck_channels", "saturated_channels"):
        for k, fault in enumerate(getattr(noise, key)):
            channel, start = fault.channel, fault.start_time
            if not (is_real(channel) and isinstance(channel, (int, np.integer))):
                raise ValueError(f"GaugeNoiseConfig: {key}[{k}].channel={channel!r}; expected an integer channel index")
            if not 0 <= channel < num_channels:
                raise ValueError(
                    f"GaugeNoiseConfig: {key}[{k}].channel={channel!r}; expected 0 <= channel < 3·N_e = {num_channels}"
                )
            if not is_finite_real(start):
                raise ValueError(f"GaugeNoiseConfig: {key}[{k}].start_time={start!r}; expected a finite time (s)")
    saturated = []
    for k, fault in enumerate(noise.saturated_channels):
        value = fault.value
        if value is None:
            if not limit:
                raise ValueError(
                    f"GaugeNoiseConfig: saturated_channels[{k}].value=None; expected a reading (strain), or set "
                    "saturation_limit (None reads +saturation_limit)"
                )
            value = limit
        elif not is_finite_real(value):
            raise ValueError(
                f"GaugeNoiseConfig: saturated_channels[{k}].value={value!r}; expected a finite reading (strain) or None"
            )
        saturated.append(ChannelSaturation(channel=fault.channel, start_time=fault.start_time, value=float(value)))
    for k, window in enumerate(noise.dropouts):
        start, end = window.start_time, window.end_time
        if not is_finite_real(start):
            raise ValueError(f"GaugeNoiseConfig: dropouts[{k}].start_time={start!r}; expected a finite time (s)")
        if not (is_finite_real(end) and end > start):
            raise ValueError(
                f"GaugeNoiseConfig: dropouts[{k}].end_time={end!r}; expected a finite time (s) > start_time={start!r}"
            )
    return GaugeBridges(
        sample_period=sample_period,
        bridge=gain[:, None] * bridge,
        bias=bias,
        sigma=sigma,
        seed=noise.seed,
        quantum=quantum,
        limit=limit,
        stuck=[(f.channel, f.start_time) for f in noise.stuck_channels],
        dead=[(f.channel, f.start_time) for f in noise.dead_channels],
        saturated=[(f.channel, f.start_time, f.value) for f in saturated],
        dropouts=[(w.start_time, w.end_time) for w in noise.dropouts],
    )


class _GaugeBridges(LeafSystem):
    """The bridges' and acquisition's non-idealities applied to the noise-free strains (its input, the read-out
    ε = K_ε x of the plant state): `strains_now` is the reading of the current sample, computed when evaluated;
    the periodic update stores it (`strains`) with the noise-free input (`strains_true`)."""

    def __init__(self, bridges: GaugeBridges) -> None:
        super().__init__()
        self._bridges = bridges
        num_channels = bridges.num_channels
        self._true_input = self.DeclareVectorInputPort("strains_true_now", num_channels)
        self._measured_index = self.DeclareDiscreteState(num_channels)
        self._true_index = self.DeclareDiscreteState(num_channels)
        self._frozen_index = self.DeclareDiscreteState(num_channels)  # the stuck channels' frozen readings
        self.DeclareStateOutputPort("strains", self._measured_index)
        self.DeclareStateOutputPort("strains_true", self._true_index)
        # The reading of the current sample and the frozen values after it, computed once for the output and the
        # update that stores both.
        self._reading = self.DeclareCacheEntry(
            "reading",
            ValueProducer(allocate=lambda: AbstractValue.Make((np.zeros(0), np.zeros(0))), calc=self._calc_reading),
            prerequisites_of_calc={
                self._true_input.ticket(),
                self.time_ticket(),
                self.discrete_state_ticket(self._frozen_index),
            },
        )
        self.DeclareVectorOutputPort(
            "strains_now",
            num_channels,
            lambda context, out: out.SetFromVector(self._reading.Eval(context)[0]),
            prerequisites_of_calc={self._reading.ticket()},
        )
        self.DeclareInitializationDiscreteUpdateEvent(self._sample)
        self.DeclarePeriodicDiscreteUpdateEvent(bridges.sample_period, 0.0, self._sample)

    def _calc_reading(self, context: Context, value: AbstractValue) -> None:
        frozen = context.get_discrete_state(self._frozen_index).get_value()
        value.set_value(self._bridges.reading(self._true_input.Eval(context), context.get_time(), frozen))

    def _sample(self, context: Context, discrete_state: DiscreteValues) -> None:
        reading, frozen = self._reading.Eval(context)
        discrete_state.set_value(self._measured_index, reading)
        discrete_state.set_value(self._true_index, self._true_input.Eval(context))
        discrete_state.set_value(self._frozen_index, frozen)


class StrainGaugeArray(Diagram):
    """The gauge bridges of a flexible link: sampled, held, non-ideal strain readings from the plant state.

    .. pydrake_system::

        name: StrainGaugeArray
        input_ports:
        - plant_state
        output_ports:
        - strains
        - strains_true
        - strains_now
        - strains_true_now (sampled_by_consumer: its only output)

    `plant_state` is the plant's [q; v] (size plant.num_multibody_states()); `strains`, `strains_true` and
    `strains_now` have size 3·N_e (channels [ε_α, ε_y, ε_z] per station, stations concatenated), dimensionless.
    Samples are taken at t_k = k·sample_period (and at initialisation) from the plant state of that instant; as
    with every Drake discrete update, the sample taken at t_k is visible on `strains` for t_k < t ≤ t_(k+1)
    (zero-order hold), and the initialisation sample from the start. `strains_true` holds the same samples without
    any non-ideality, for evaluation only. `strains_now` is the reading the gauges would take now (the read-out
    itself for ideal gauges): an update event at t_k that reads it gets the sample of t_k, the strains of the same
    plant state as its other inputs (module docstring); it is not held between samples.

    With `sampled_by_consumer`, the array is the noise-free read-out alone, its one output `strains_true_now`
    (ε = K_ε x now, C++): the sampling and the non-idealities are the consumer's, which reads it at the gauge
    instants and applies `bridges` itself (the fused sensor: `FlexibleLinkSensor(gauge_bridges=...)`, whose
    `gauge_readings` and `gauge_strains_true` are then what `strains` and `strains_true` would be): the gauges then
    cost no Python per sample of their own. (The station's fused wiring goes one step further and builds no gauge
    system: its sensor reads the plant's state and computes K_ε x itself, `PlantStateReadout`.)

    A diagram (see the module docstring): with ideal gauges it runs no Python code per step.
    """

    def __init__(
        self,
        strain_readout: np.ndarray,
        *,
        noise: GaugeNoiseConfig | None = None,
        sample_period: float = 1e-3,
        sampled_by_consumer: bool = False,
    ) -> None:
        """Args:
        strain_readout: K_ε of shape (3·N_e, n_x) with ε = K_ε [q; v] (`FlexibleLinkModel.strain_readout`).
        noise: the non-idealities; none if None.
        sample_period: time between samples (s); 1 kHz by default.
        sampled_by_consumer: the read-out alone (`strains_true_now`); the consumer samples it and applies
            `bridges` (class docstring).
        """
        super().__init__()
        K = np.array(strain_readout, dtype=float)
        if K.ndim != 2 or K.shape[0] % 3 != 0 or K.shape[0] == 0:
            raise ValueError(f"StrainGaugeArray: strain_readout has shape {K.shape}; expected (3·N_e, n_x)")
        if not (math.isfinite(sample_period) and sample_period > 0.0):
            raise ValueError(f"StrainGaugeArray: sample_period={sample_period!r} must be positive (s)")
        noise = GaugeNoiseConfig() if noise is None else noise
        num_channels = K.shape[0]
        self._K = K
        self._period = float(sample_period)
        self._noise = copy.deepcopy(noise)  # a private copy: never alias (or let the caller mutate) the config
        bridges = gauge_bridges(self._noise, num_channels, self._period)
        self._sampled_by_consumer = bool(sampled_by_consumer)

        builder = DiagramBuilder()
        readout = builder.AddNamedSystem("readout", MatrixGain(K))  # ε(t) = K_ε x(t), not sampled
        builder.ExportInput(readout.get_input_port(), "plant_state")
        if self._sampled_by_consumer:
            builder.ExportOutput(readout.get_output_port(), "strains_true_now")
        elif bridges.ideal:
            # strains = strains_true = the read-out held from the last sample, all in C++ but for the
            # initialisation sample (see `InitializedZeroOrderHold`).
            held = builder.AddNamedSystem("held_strains", InitializedZeroOrderHold(self._period, num_channels))
            builder.Connect(readout.get_output_port(), held.get_input_port())
            builder.ExportOutput(held.get_output_port(), "strains")
            builder.ExportOutput(held.get_output_port(), "strains_true")
            builder.ExportOutput(readout.get_output_port(), "strains_now")
        else:
            system = builder.AddNamedSystem("bridges", _GaugeBridges(bridges))
            builder.Connect(readout.get_output_port(), system.get_input_port())
            for name in ("strains", "strains_true", "strains_now"):
                builder.ExportOutput(system.GetOutputPort(name), name)
        builder.BuildInto(self)

    @staticmethod
    def AddToBuilder(
        *,
        builder: DiagramBuilder,
        plant: MultibodyPlant,
        link_model: "FlexibleLinkModel",
        noise: GaugeNoiseConfig | None = None,
        sample_period: float = 1e-3,
        name: str | None = None,
        sampled_by_consumer: bool = False,
    ) -> "StrainGaugeArray":
        """Adds the gauges of `link_model` (on the finalised `plant` in `builder`) and connects the plant state."""
        gauges = builder.AddSystem(
            StrainGaugeArray(
                link_model.strain_readout(plant),
                noise=noise,
                sample_period=sample_period,
                sampled_by_consumer=sampled_by_consumer,
            )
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

    @property
    def sampled_by_consumer(self) -> bool:
        """True if the array is the read-out alone (`strains_true_now`) and its consumer samples it."""
        return self._sampled_by_consumer

    def bridges(self) -> GaugeBridges:
        """The bridges' model of this array's non-idealities (a new instance: `flexdrake.core.gauge_bridges`),
        for a consumer that applies them itself (`sampled_by_consumer`)."""
        return gauge_bridges(self._noise, self.num_channels, self._period)
