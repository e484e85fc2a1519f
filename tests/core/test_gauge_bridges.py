"""The gauges' bridges model: the compiled `bridge_reading` against the numpy `GaugeBridges.reading`, the noise's
stream, the faults' semantics, and the one-line errors."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from flexdrake.core.gauge_bridges import NOISE_BLOCK, GaugeBridges, bridge_reading

PERIOD = 1e-3


def _bridges(num_stations: int, rng: np.random.Generator, **faults) -> GaugeBridges:
    """Random gains and misalignments per station, bias, noise, 1e-7 quantum, 3e-4 full scale."""
    n = 3 * num_stations
    B = np.eye(n)
    for i in range(num_stations):
        c, s = math.cos(rng.normal(0, 0.05)), math.sin(rng.normal(0, 0.05))
        B[3 * i + 1 : 3 * i + 3, 3 * i + 1 : 3 * i + 3] = [[c, s], [-s, c]]
    B *= (1 + 0.02 * rng.standard_normal(n))[:, None]
    return GaugeBridges(
        sample_period=PERIOD, bridge=B, bias=rng.normal(0, 1e-6, n), sigma=rng.uniform(0, 2e-6, n),
        seed=int(rng.integers(0, 2**31)), quantum=1e-7, limit=3e-4, **faults,
    )  # fmt: skip


def _run(bridges: GaugeBridges, true: np.ndarray, repeat: bool = False):
    """Both models over the samples `true` (K, 3·N_e), sample k at k·PERIOD; the kernel called twice per instant
    with `repeat` (Drake's initialisation and periodic events at t = 0, the numpy fallback's second call)."""
    n = bridges.num_channels
    frozen_ref = np.zeros(n)
    frozen, readings = np.zeros(n), np.zeros(n)
    ours, theirs = [], []
    for k, eps in enumerate(true):
        t = k * PERIOD
        reading, frozen_ref = bridges.reading(eps, t, frozen_ref)
        theirs.append(reading)
        for _ in range(2 if repeat else 1):
            bridge_reading(eps, bridges.noise_at(t), t, bridges.kernel_params, frozen, readings)
        ours.append(readings.copy())
    return np.array(ours), np.array(theirs)


@settings(max_examples=25, deadline=None)
@given(
    num_stations=st.integers(1, 6),
    seed=st.integers(0, 2**32 - 1),
    repeat=st.booleans(),
)
def test_the_kernel_reads_as_the_numpy_reference(num_stations: int, seed: int, repeat: bool) -> None:
    rng = np.random.default_rng(seed)
    n = 3 * num_stations
    faults = {
        "stuck": [(int(rng.integers(n)), float(rng.uniform(0, 0.02)))],
        "dead": [(int(rng.integers(n)), float(rng.uniform(0, 0.03)))],
        "saturated": [(int(rng.integers(n)), float(rng.uniform(0, 0.03)), float(rng.normal(0, 1e-4)))],
        "dropouts": [(0.011, 0.014)],
    }
    bridges = _bridges(num_stations, rng, **faults)
    true = rng.normal(0, 2e-4, (40, n))  # some beyond the 3e-4 full scale
    ours, theirs = _run(bridges, true, repeat)
    np.testing.assert_array_equal(np.isnan(ours), np.isnan(theirs))
    # strain ~1e-4: the kernel's 3 × 3 blocks against numpy's dense B·ε differ by round-off only (a quantised
    # reading could differ by one count only if B·ε fell within round-off of a half count: not at these draws)
    np.testing.assert_allclose(ours, theirs, rtol=0, atol=1e-18)


def test_the_noise_is_a_pure_function_of_seed_and_sample() -> None:
    bridges = _bridges(2, np.random.default_rng(1))
    block = np.random.default_rng([bridges._seed, 1]).standard_normal((NOISE_BLOCK, 6))
    np.testing.assert_array_equal(bridges.white_noise(NOISE_BLOCK + 3), block[3])  # across a block boundary
    first = bridges.white_noise(7).copy()
    bridges.white_noise(5 * NOISE_BLOCK)
    np.testing.assert_array_equal(bridges.white_noise(7), first)  # drawn again, the same
    assert bridges.sample_index(-1e-4) == 0 and bridges.sample_index(0.0104) == 10


def test_faults_and_the_signal_chain() -> None:
    """A stuck channel keeps its last reading before the fault, through a dropout; quantisation rounds half to even;
    the full scale clips exactly."""
    n, q = 3, 2.0**-20  # a quantum (~1 µε) of which k + 1/2 counts are exact in binary
    bridges = GaugeBridges(
        sample_period=PERIOD, bridge=np.eye(n), bias=np.zeros(n), sigma=np.zeros(n), quantum=q, limit=5 * q,
        stuck=[(0, 0.002)], dropouts=[(0.003, 0.004)],
    )  # fmt: skip
    true = q * np.array([[1.0, 2.5, 9.0], [2.0, 3.5, -9.0], [3.0, 0.0, 0.0], [4.0, 0.0, 0.0], [5.0, 0.0, 0.0]])
    ours, theirs = _run(bridges, true)
    np.testing.assert_array_equal(ours[:2], q * np.array([[1, 2, 5], [2, 4, -5]]))  # 2.5 → 2, 3.5 → 4 counts
    assert np.isnan(ours[3]).all()  # the dropout
    np.testing.assert_array_equal(ours[[2, 4], 0], [2 * q, 2 * q])  # frozen at the reading of t = 1 ms
    np.testing.assert_array_equal(ours, theirs)
    ideal = GaugeBridges(sample_period=PERIOD, bridge=np.eye(n), bias=np.zeros(n), sigma=np.zeros(n))
    assert ideal.ideal and not bridges.ideal
    np.testing.assert_array_equal(_run(ideal, true)[0], true)  # the reading is the true strain, exactly


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"sample_period": 0.0}, "sample_period=0.0"),
        ({"bridge": np.eye(4)}, "bridge has shape (4, 4)"),
        ({"bridge": np.ones((6, 6))}, "bridge couples stations"),
        ({"bias": np.zeros(5)}, "bias has shape (5,)"),
        ({"sigma": -np.ones(6)}, "expected σ >= 0"),
        ({"seed": -1}, "seed=-1"),
        ({"quantum": math.nan}, "quantum=nan"),
        ({"stuck": [(6, 0.0)]}, "stuck channel 6;"),
        ({"saturated": [(1, math.inf, 0.0)]}, "saturated="),
        ({"dropouts": [(0.2, 0.1)]}, "dropouts=[(0.2, 0.1)]"),
    ],
)
def test_bad_settings_are_one_line_errors(kwargs: dict, message: str) -> None:
    settings_ = {"sample_period": PERIOD, "bridge": np.eye(6), "bias": np.zeros(6), "sigma": np.zeros(6), **kwargs}
    with pytest.raises(ValueError, match=r"^GaugeBridges: ") as error:
        GaugeBridges(**settings_)
    assert message in str(error.value) and "\n" not in str(error.value)
