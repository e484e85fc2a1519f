"""Tests of the virtual strain gauges: sampling, every non-ideality and fault, seeding, the plant hook-up."""

from __future__ import annotations

import dataclasses as dc
import math
from collections.abc import Callable

import numpy as np
import pytest
from pydrake.common.yaml import yaml_load_typed
from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlantConfig
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import TrajectorySource
from pydrake.trajectories import PiecewisePolynomial

from flexdrake.core.params import FlexibleLinkParams
from flexdrake.sim.simulated_link import AddFlexibleLink, SolveLinkStaticEquilibrium
from flexdrake.sim.strain_gauges import ChannelFault, ChannelSaturation, Dropout, GaugeNoiseConfig, StrainGaugeArray

NUM_STATIONS = 4
NUM_CHANNELS = 3 * NUM_STATIONS
PERIOD = 1e-3
# A stand-in read-out of a 2-element "state" x(t) = [1, t / 1 s]: every channel is a distinct ramp of ~1e-4 strain.
READOUT = 1e-4 * np.random.default_rng(7).standard_normal((NUM_CHANNELS, 2))


def _state(t: np.ndarray | float) -> np.ndarray:
    """x(t), shape (2, len(t))."""
    t = np.atleast_1d(t)
    return np.vstack([np.ones_like(t), t])


def _record(
    noise: GaugeNoiseConfig | None = None, *, num_samples: int = 20, sample_period: float = PERIOD
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Runs the gauges on the ramp and reads both outputs half-way between samples.

    Returns the sample times t_k (k = 0 … num_samples−1) and the held `strains` and `strains_true`, each of shape
    (3·N_e, num_samples): column k is what the outputs show on (t_k, t_k+1].
    """
    builder = DiagramBuilder()
    ramp = PiecewisePolynomial.FirstOrderHold([0.0, 100.0], _state(np.array([0.0, 100.0])))
    source = builder.AddSystem(TrajectorySource(ramp))
    gauges = builder.AddSystem(StrainGaugeArray(READOUT, noise=noise, sample_period=sample_period))
    builder.Connect(source.get_output_port(), gauges.GetInputPort("plant_state"))
    simulator = Simulator(builder.Build())
    context = gauges.GetMyContextFromRoot(simulator.get_context())
    t_k = sample_period * np.arange(num_samples)
    measured, true = [], []
    for t in t_k:
        simulator.AdvanceTo(t + 0.5 * sample_period)
        measured.append(gauges.GetOutputPort("strains").Eval(context))
        true.append(gauges.GetOutputPort("strains_true").Eval(context))
    return t_k, np.array(measured).T, np.array(true).T


def _assert_ideal(strains: np.ndarray, t_k: np.ndarray) -> None:
    """`strains` (3·N_e, K) are the noise-free samples K_ε x(t_k) (to round-off of the ramp's evaluation)."""
    np.testing.assert_allclose(strains, READOUT @ _state(t_k), rtol=1e-12, atol=1e-20)


def _tiled(per_channel: list[float]) -> np.ndarray:
    return np.tile(per_channel, NUM_STATIONS)[:, None]


def test_ports_and_sizes() -> None:
    gauges = StrainGaugeArray(READOUT)
    assert gauges.num_input_ports() == 1 and gauges.get_input_port(0).get_name() == "plant_state"
    assert gauges.get_input_port(0).size() == READOUT.shape[1]
    assert [gauges.get_output_port(i).get_name() for i in range(2)] == ["strains", "strains_true"]
    assert gauges.GetOutputPort("strains").size() == NUM_CHANNELS
    assert (gauges.num_channels, gauges.num_stations, gauges.sample_period) == (NUM_CHANNELS, NUM_STATIONS, PERIOD)


def test_ideal_gauges_sample_and_hold() -> None:
    t_k, measured, true = _record()
    _assert_ideal(true, t_k)
    np.testing.assert_array_equal(measured, true)


def test_sample_period_is_configurable() -> None:
    t_k, measured, _ = _record(num_samples=10, sample_period=2.5e-3)
    _assert_ideal(measured, t_k)  # the value of t_k is held until t_k + 2.5 ms
    with pytest.raises(ValueError, match=r"sample_period=0\.0"):
        StrainGaugeArray(READOUT, sample_period=0.0)


# Every non-ideality, with the reading it must produce from the true strains (3·N_e, K) at the sample times.
def _rotate_bending(true: np.ndarray, phi: np.ndarray) -> np.ndarray:
    out = true.copy()
    c, s = np.cos(phi)[:, None], np.sin(phi)[:, None]
    out[1::3] = c * true[1::3] + s * true[2::3]
    out[2::3] = -s * true[1::3] + c * true[2::3]
    return out


MISALIGNMENT = [0.01, -0.02, 0.03, 0.0175]  # rad per station (≈ 1°: the paper's suspected error)
EFFECTS: dict[str, tuple[GaugeNoiseConfig, Callable[[np.ndarray, np.ndarray], np.ndarray]]] = {
    "bias": (GaugeNoiseConfig(bias=[1e-6, -2e-6, 3e-6]), lambda true, t: true + _tiled([1e-6, -2e-6, 3e-6])),
    "gain_error": (GaugeNoiseConfig(gain_error=0.02), lambda true, t: 1.02 * true),
    "misalignment": (
        GaugeNoiseConfig(bending_misalignment=MISALIGNMENT),
        lambda true, t: _rotate_bending(true, np.array(MISALIGNMENT)),
    ),
    "quantization": (GaugeNoiseConfig(quantization_step=1e-6), lambda true, t: 1e-6 * np.round(true / 1e-6)),
    "saturation": (GaugeNoiseConfig(saturation_limit=5e-5), lambda true, t: np.clip(true, -5e-5, 5e-5)),
}


@pytest.mark.parametrize("option", sorted(EFFECTS))
def test_each_deterministic_non_ideality_changes_strains_not_strains_true(option: str) -> None:
    noise, expected = EFFECTS[option]
    t_k, measured, true = _record(noise)
    _assert_ideal(true, t_k)  # strains_true untouched
    np.testing.assert_allclose(measured, expected(true, t_k), rtol=1e-12, atol=1e-18)
    assert np.abs(measured - true).max() > 1e-8  # and the option does change the reading


def test_options_compose_in_hardware_order() -> None:
    noise = GaugeNoiseConfig(gain_error=0.05, bias=2e-6, saturation_limit=6e-5, quantization_step=1e-6)
    _, measured, true = _record(noise)
    np.testing.assert_allclose(measured, np.clip(1e-6 * np.round((1.05 * true + 2e-6) / 1e-6), -6e-5, 6e-5))
    assert np.any(np.abs(measured) == 6e-5)  # clipped readings sit exactly at full scale


def test_white_noise_statistics_and_seeding() -> None:
    sigma = [1e-6, 2e-6, 3e-6]  # per channel kind [ε_α, ε_y, ε_z]
    n = 1500
    t_k, measured, true = _record(GaugeNoiseConfig(white_noise_stddev=sigma, seed=11), num_samples=n)
    _assert_ideal(true, t_k)
    residual = measured - true
    # 4 stations x 1500 samples per kind: the std estimate is good to 1/√(2·6000) ≈ 0.9 %; allow 4 %.
    for kind in range(3):
        r = residual[kind::3]
        assert r.std() == pytest.approx(sigma[kind], rel=0.04)
        assert abs(r.mean()) < 4 * sigma[kind] / math.sqrt(r.size)
    lag1 = np.mean([np.corrcoef(r[:-1], r[1:])[0, 1] for r in residual])
    assert abs(lag1) < 0.03  # white: no correlation between successive samples (1/√n ≈ 0.026 per channel)
    # Same seed, same readings (also across the 1024-sample noise blocks); another seed, other readings.
    _, again, _ = _record(GaugeNoiseConfig(white_noise_stddev=sigma, seed=11), num_samples=n)
    np.testing.assert_array_equal(again, measured)
    _, other, _ = _record(GaugeNoiseConfig(white_noise_stddev=sigma, seed=12), num_samples=50)
    assert np.abs(other - measured[:, :50]).min() > 0


def test_dead_channel_reads_nan_from_its_start_time() -> None:
    noise = GaugeNoiseConfig(dead_channels=[ChannelFault(channel=5, start_time=0.0075)])
    t_k, measured, true = _record(noise)
    _assert_ideal(true, t_k)
    dead = t_k >= 0.0075
    assert np.all(np.isnan(measured[5, dead])) and np.all(np.isfinite(measured[5, ~dead]))
    np.testing.assert_array_equal(measured[5, ~dead], true[5, ~dead])
    others = np.arange(NUM_CHANNELS) != 5
    np.testing.assert_array_equal(measured[others], true[others])


def test_stuck_channel_repeats_its_last_reading() -> None:
    noise = GaugeNoiseConfig(stuck_channels=[ChannelFault(channel=7, start_time=0.0075)], white_noise_stddev=1e-7)
    t_k, measured, true = _record(noise)
    _assert_ideal(true, t_k)
    stuck = t_k >= 0.0075
    last = np.nonzero(~stuck)[0][-1]  # the sample at 7 ms
    np.testing.assert_array_equal(measured[7, stuck], measured[7, last])
    assert np.all(np.diff(true[7, stuck]) != 0)  # while the true strain moves on
    assert np.ptp(np.diff(measured[6, stuck])) > 0  # and the neighbouring channel stays live (noisy)


def test_saturated_channel_reads_its_rail_from_its_start_time() -> None:
    # Exact comparisons: the railed reading is the configured constant, the other channels the ideal samples.
    noise = GaugeNoiseConfig(
        saturation_limit=2e-3,
        saturated_channels=[ChannelSaturation(channel=4, start_time=0.0075), ChannelSaturation(channel=9, value=-1e-4)],
    )
    t_k, measured, true = _record(noise)
    _assert_ideal(true, t_k)
    railed = t_k >= 0.0075
    assert np.all(measured[4, railed] == 2e-3)  # None: the positive full scale
    np.testing.assert_array_equal(measured[4, ~railed], true[4, ~railed])
    assert np.all(measured[9] == -1e-4)  # from t = 0 on, a reading inside the full scale
    others = ~np.isin(np.arange(NUM_CHANNELS), [4, 9])
    np.testing.assert_array_equal(measured[others], true[others])


def test_dropout_blanks_every_channel_in_its_window() -> None:
    noise = GaugeNoiseConfig(dropouts=[Dropout(start_time=0.004, end_time=0.009)])
    t_k, measured, true = _record(noise)
    _assert_ideal(true, t_k)
    window = (t_k >= 0.004) & (t_k < 0.009)
    assert window.sum() == 5
    assert np.all(np.isnan(measured[:, window]))
    np.testing.assert_array_equal(measured[:, ~window], true[:, ~window])


@pytest.mark.parametrize("noisy", [False, True])
def test_strains_now_read_at_a_sample_instant_is_that_sample(noisy: bool) -> None:
    """An update at t_k reading `strains_now` sees the sample of t_k (the read-out of the state at t_k), which
    `strains` then holds; `strains` read by the same update is still the previous sample."""
    from pydrake.systems.framework import LeafSystem

    class Reader(LeafSystem):
        def __init__(self):
            super().__init__()
            self.now = self.DeclareVectorInputPort("now", NUM_CHANNELS)
            self.held = self.DeclareVectorInputPort("held", NUM_CHANNELS)
            self.seen_now, self.seen_held = [], []
            self.DeclarePeriodicUnrestrictedUpdateEvent(PERIOD, 0.0, self._read)

        def _read(self, context, state):
            self.seen_now.append(self.now.Eval(context).copy())
            self.seen_held.append(self.held.Eval(context).copy())

    noise = GaugeNoiseConfig(white_noise_stddev=1e-6, seed=3) if noisy else None
    builder = DiagramBuilder()
    ramp = PiecewisePolynomial.FirstOrderHold([0.0, 100.0], _state(np.array([0.0, 100.0])))
    source = builder.AddSystem(TrajectorySource(ramp))
    gauges = builder.AddSystem(StrainGaugeArray(READOUT, noise=noise, sample_period=PERIOD))
    reader = builder.AddSystem(Reader())
    builder.Connect(source.get_output_port(), gauges.GetInputPort("plant_state"))
    builder.Connect(gauges.GetOutputPort("strains_now"), reader.GetInputPort("now"))
    builder.Connect(gauges.GetOutputPort("strains"), reader.GetInputPort("held"))
    simulator = Simulator(builder.Build())
    context = gauges.GetMyContextFromRoot(simulator.get_context())
    held = []
    for k in range(6):
        simulator.AdvanceTo((k + 0.5) * PERIOD)
        held.append(gauges.GetOutputPort("strains").Eval(context).copy())
    # Exact: the same sample computed once (the output's cache) or by the same function of (x(t_k), k).
    np.testing.assert_array_equal(np.array(reader.seen_now[:6]), np.array(held))
    np.testing.assert_array_equal(np.array(reader.seen_held[1:6]), np.array(held[:5]))
    if not noisy:
        _assert_ideal(np.array(held).T, PERIOD * np.arange(6))


def test_config_loads_from_yaml_and_is_not_aliased() -> None:
    config = yaml_load_typed(
        schema=GaugeNoiseConfig,
        data="""
        seed: 4
        white_noise_stddev: [1.0e-6, 2.0e-6, 2.0e-6]
        gain_error: 0.01
        saturation_limit: 0.002
        dead_channels: [{channel: 3, start_time: 1.5}]
        """,
    )
    assert config.seed == 4 and config.white_noise_stddev == [1e-6, 2e-6, 2e-6]
    assert config.dead_channels == [ChannelFault(channel=3, start_time=1.5)]
    assert config.quantization_step is None and config.stuck_channels == []
    gauges = StrainGaugeArray(READOUT, noise=config)
    config.dead_channels.clear()  # the system holds its own copy
    assert gauges._noise.dead_channels == [ChannelFault(channel=3, start_time=1.5)]


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"bias": [1.0, 2.0]}, "bias=.*1, 3 or 3·N_e = 12"),
        ({"white_noise_stddev": -1e-6}, "white_noise_stddev=-1e-06 must be >= 0"),
        ({"bending_misalignment": [0.1, 0.2]}, "bending_misalignment"),
        ({"quantization_step": 0.0}, "quantization_step=0.0"),
        ({"saturation_limit": -1.0}, "saturation_limit=-1.0"),
        (
            {"dead_channels": [ChannelFault(channel=12)]},
            r"dead_channels\[0\].channel=12; expected 0 <= channel < 3·N_e = 12",
        ),
        (
            {"stuck_channels": [ChannelFault(channel=1), ChannelFault(channel=4.5)]},
            r"stuck_channels\[1\].channel=4.5; .*integer",
        ),
        ({"dead_channels": [ChannelFault(channel=True)]}, r"dead_channels\[0\].channel=True; .*integer"),
        ({"dead_channels": [ChannelFault(channel=2, start_time=float("nan"))]}, r"dead_channels\[0\].start_time=nan"),
        ({"seed": -1}, "seed=-1"),
        ({"bias": "2e-6"}, "bias='2e-6' must hold numbers"),
        ({"saturation_limit": True}, "saturation_limit=True"),
        (
            {"saturated_channels": [ChannelSaturation(channel=3)]},
            r"saturated_channels\[0\].value=None; expected a reading \(strain\), or set saturation_limit",
        ),
        (
            {"saturated_channels": [ChannelSaturation(channel=3, value=float("inf"))]},
            r"saturated_channels\[0\].value=inf; expected a finite reading",
        ),
        ({"saturated_channels": [ChannelSaturation(channel=-1, value=1e-3)]}, r"saturated_channels\[0\].channel=-1"),
        (
            {"dropouts": [Dropout(start_time=0.5, end_time=0.5)]},
            r"dropouts\[0\].end_time=0.5; expected a finite time \(s\) > start_time=0.5",
        ),
        ({"dropouts": [Dropout(start_time=float("nan"), end_time=1.0)]}, r"dropouts\[0\].start_time=nan"),
    ],
)
def test_invalid_configs_are_rejected(change: dict, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        StrainGaugeArray(READOUT, noise=dc.replace(GaugeNoiseConfig(), **change))


def test_add_to_builder_reads_the_plant_link() -> None:
    link = FlexibleLinkParams.paper_link()
    builder = DiagramBuilder()
    plant, _ = AddMultibodyPlant(MultibodyPlantConfig(), builder)
    model = AddFlexibleLink(plant, link, num_segments=10)
    plant.Finalize()
    gauges = StrainGaugeArray.AddToBuilder(
        builder=builder, plant=plant, link_model=model, noise=GaugeNoiseConfig(bias=1e-6)
    )
    assert gauges.get_name() == "flexible_link_gauges"
    diagram = builder.Build()
    simulator = Simulator(diagram)
    root = simulator.get_mutable_context()
    plant_context = plant.GetMyMutableContextFromRoot(root)
    SolveLinkStaticEquilibrium(plant, plant_context, model)  # sagging under its own weight
    simulator.Initialize()  # takes the t = 0 sample
    context = gauges.GetMyContextFromRoot(root)
    expected = model.station_strains(plant_context)
    assert expected[1::3].max() > 1e-5  # ε_y ≈ +5e-5 at the first station: the link really sags (κ_y > 0)
    np.testing.assert_allclose(gauges.GetOutputPort("strains_true").Eval(context), expected, rtol=1e-12)
    np.testing.assert_allclose(gauges.GetOutputPort("strains").Eval(context), expected + 1e-6, rtol=1e-12)
