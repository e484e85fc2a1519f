"""The IMU's noise and bias (`flexdrake.sim.imu`): the C++ generator against an independent MRG32k3a, statistics
against the configured numbers, reproducibility, the scenario's validation."""

import math

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput, Multiplexer

from flexdrake.sim.imu import (
    G0,
    MRG32K3A_M1,
    ImuNoise,
    ImuNoiseConfig,
    imu_noise_problem,
    mrg32k3a_start_states,
    pwl_normal_stddev,
)
from flexdrake.station.scenario import load_scenario

PERIOD = 1e-3


def _readings(config: ImuNoiseConfig, true_m, true_w, n: int) -> np.ndarray:
    """(n, 6) outputs [specific force; angular velocity] from constant true inputs, logged at t = k·T (k < n):
    draw k (the log at t_k is taken before the update of t_k)."""
    builder = DiagramBuilder()
    noise = builder.AddSystem(ImuNoise(config, sample_period=PERIOD))
    for value, port in ((true_m, "specific_force_true"), (true_w, "angular_velocity_true")):
        source = builder.AddSystem(ConstantVectorSource(np.asarray(value, dtype=float)))
        builder.Connect(source.get_output_port(), noise.GetInputPort(port))
    both = builder.AddSystem(Multiplexer([3, 3]))
    builder.Connect(noise.GetOutputPort("specific_force"), both.get_input_port(0))
    builder.Connect(noise.GetOutputPort("angular_velocity"), both.get_input_port(1))
    logger = LogVectorOutput(both.get_output_port(), builder, PERIOD)
    simulator = Simulator(builder.Build())
    simulator.AdvanceTo((n - 1) * PERIOD)
    data = logger.FindLog(simulator.get_context()).data().T
    assert data.shape == (n, 6)
    return data


def _reference_draws(seed: int, n: int) -> np.ndarray:
    """(n, 6) MRG32k3a outputs z = (x1 − x2) mod m1 (integers) of the six streams from `mrg32k3a_start_states`, in
    Python integers (independent of the Diagram: L'Ecuyer's recurrences as published). Row k is draw k: the output
    of the state after k steps."""
    states = [[int(v) for v in row] for row in mrg32k3a_start_states(seed, 6)]
    m1, m2 = 4294967087, 4294944443
    out = np.empty((n, 6), dtype=np.int64)
    for k in range(n):
        for j, s in enumerate(states):
            out[k, j] = (s[0] - s[3]) % m1
            x1 = (1403580 * s[1] - 810728 * s[2]) % m1
            x2 = (527612 * s[3] - 1370589 * s[5]) % m2
            states[j] = [x1, s[0], s[1], x2, s[3], s[4]]
    return out


def _reference_normals(z: np.ndarray) -> np.ndarray:
    """The module docstring's inverse CDF by numpy interpolation: piecewise linear between the knots (Φ(ζ_i), ζ_i),
    ζ_i 65 evenly spaced on [−6, 6], rescaled to unit variance; the upper half by symmetry, Φ⁻¹(u) = −Φ⁻¹(1 − u),
    with 1 − u from the integers, (m1 + 1 − z) / (m1 + 1)."""
    zeta = np.linspace(-6.0, 0.0, 33)
    cdf = np.array([0.5 * (1.0 + math.erf(v / math.sqrt(2.0))) for v in zeta])
    cdf[-1] = 0.5
    m1 = 4294967087
    u, w = z / (m1 + 1), (m1 + 1 - z) / (m1 + 1)
    return np.where(u <= 0.5, np.interp(u, cdf, zeta), -np.interp(w, cdf, zeta)) / pwl_normal_stddev()


def test_the_generator_is_mrg32k3a_and_the_readings_its_normals():
    """The Diagram's integer recurrences equal L'Ecuyer's in exact integers, and each reading is u + bias + σ·n of
    that draw: 5000 samples of six streams, to 1e-12 σ (the rounding of the two affine maps: ~64 terms of order 1,
    the steepest used segment's slope ~1e4 times a 1e-16 rounding of u)."""
    config = ImuNoiseConfig.mems(seed=11)
    true = np.array([0.3, -9.8, 1.2, 0.5, -0.2, 0.1])
    x = _readings(config, true[:3], true[3:], 5000)
    noise = ImuNoise(config, sample_period=PERIOD)
    normals = (x - true - noise.bias) / noise.noise_stddev
    np.testing.assert_allclose(normals, _reference_normals(_reference_draws(11, 5000)), rtol=0, atol=1e-12)
    assert MRG32K3A_M1 == 2**32 - 209  # L'Ecuyer's m1


def test_bias_and_white_noise_match_the_configuration():
    config = ImuNoiseConfig.mems(seed=3)
    true_m, true_w = [0.3, -9.8, 1.2], [0.5, -0.2, 0.1]
    x = _readings(config, true_m, true_w, 20000)
    bias = np.concatenate([config.accelerometer_bias, config.gyroscope_bias])
    sigma = math.sqrt(1 / (2 * PERIOD)) * np.repeat(
        [config.accelerometer_noise_density, config.gyroscope_noise_density], 3
    )
    error = x - np.concatenate([true_m, true_w])
    # 20 000 independent draws: the sample mean is within 5 σ/√n of the bias, the sample σ within 5 % of σ
    # (its relative standard error is 1/√(2n) = 0.5 %; the piecewise-linear inverse CDF is rescaled to unit
    # variance exactly, so its approximation adds nothing to that).
    np.testing.assert_array_less(np.abs(error.mean(axis=0) - bias), 5 * sigma / math.sqrt(len(x)))
    np.testing.assert_allclose(error.std(axis=0), sigma, rtol=0.05)
    # The data-sheet numbers: 150 µg/√Hz is 3.35 mg per sample at 1 kHz; 0.005 °/s/√Hz is 0.112 °/s.
    assert sigma[0] == pytest.approx(150e-6 * G0 * math.sqrt(500))
    assert math.degrees(sigma[3]) == pytest.approx(0.005 * math.sqrt(500))
    # Independent axes and samples: correlations within 5/√n.
    corr = np.corrcoef(error[1:].T, error[:-1].T)
    assert np.max(np.abs(corr - np.eye(12))[:6]) < 5 / math.sqrt(len(x))


def test_the_noise_is_a_pure_function_of_seed_and_sample():
    config = ImuNoiseConfig(seed=7, accelerometer_noise_density=1e-3, gyroscope_noise_density=[1e-4, 2e-4, 3e-4])
    a = _readings(config, [0, 0, 9.81], [0, 0, 0], 1500)
    b = _readings(config, [0, 0, 9.81], [0, 0, 0], 1500)  # a new Diagram, a default context: the same draws
    np.testing.assert_array_equal(a, b)
    other = _readings(ImuNoiseConfig(seed=8, accelerometer_noise_density=1e-3), [0, 0, 9.81], [0, 0, 0], 10)
    assert not np.allclose(a[:10, :3], other[:, :3])
    # Held between samples: a reader inside (t_(k−1), t_k] sees draw k, then the update of t_k draws anew.
    builder = DiagramBuilder()
    noise = builder.AddSystem(ImuNoise(config, sample_period=PERIOD))
    for value, port in (([0, 0, 9.81], "specific_force_true"), ([0, 0, 0], "angular_velocity_true")):
        source = builder.AddSystem(ConstantVectorSource(np.asarray(value, dtype=float)))
        builder.Connect(source.get_output_port(), noise.GetInputPort(port))
    simulator = Simulator(builder.Build())
    reading = noise.GetOutputPort("specific_force")
    seen = []
    for t in (0.2e-3, 0.9e-3, 1.0e-3, 1.5e-3):
        simulator.AdvanceTo(t)
        seen.append(reading.Eval(noise.GetMyContextFromRoot(simulator.get_context())).copy())
    np.testing.assert_array_equal(seen[0], seen[1])
    np.testing.assert_array_equal(seen[1], seen[2])  # AdvanceTo(t_1) stops before the events of t_1
    np.testing.assert_array_equal(seen[0], a[1, :3])  # draw 1, after the update of t = 0
    assert not np.allclose(seen[2], seen[3])


def test_an_ideal_imu_passes_the_readings_through():
    x = _readings(ImuNoiseConfig(), [1.0, 2.0, 3.0], [4.0, 5.0, 6.0], 3)
    np.testing.assert_array_equal(x, np.tile([1.0, 2.0, 3.0, 4.0, 5.0, 6.0], (3, 1)))


@pytest.mark.parametrize(
    ("text", "message"),
    [
        (
            "imu: {accelerometer_noise_density: [1.0, 2.0]}",
            r"^Scenario: imu.accelerometer_noise_density=\[1.0, 2.0\]; expected one finite number or three",
        ),
        (
            "imu: {gyroscope_noise_density: -1.0}",
            r"^Scenario: imu.gyroscope_noise_density=-1.0; expected .* each >= 0$",
        ),
        ("imu: {gyroscope_bias: .nan}", r"^Scenario: imu.gyroscope_bias=nan; expected one finite number or three"),
        ("random_seed: 2\nimu: {seed: 3}", r"^Scenario: imu.seed=3; expected 0 or random_seed=2"),
    ],
)
def test_bad_imu_settings_are_one_line_errors(text, message):
    with pytest.raises(ValueError, match=message):
        load_scenario(data=text)


def test_the_station_imu_is_the_mems_part():
    scenario = load_scenario(data="name: x")
    assert scenario.imu == ImuNoiseConfig.mems()
    assert imu_noise_problem(ImuNoiseConfig(seed=-1)) == "ImuNoiseConfig.seed=-1; expected an integer >= 0"
    with pytest.raises(ValueError, match=r"ImuNoise: sample_period=0.0; expected a positive time"):
        ImuNoise(ImuNoiseConfig(), sample_period=0.0)


def test_the_normals_are_normal():
    """The shape, beyond σ: 200 000 draws of one stream against the normal's CDF Φ and its fourth moment. The
    Kolmogorov–Smirnov distance to Φ is at most the distance to the piecewise-linear model's own CDF (below
    1.63/√n at the 1 % level for a sample of it) plus the model's largest deviation from Φ, computed here on a fine
    grid (7.1e-4: linear between knots 0.19 σ apart, rescaled to unit variance); the fourth moment 3 ± 5·√(96/n)."""
    config = ImuNoiseConfig(seed=5, accelerometer_noise_density=1.0)
    sigma = ImuNoise(config, sample_period=PERIOD).noise_stddev[0]
    x = np.sort(_readings(config, [0, 0, 0], [0, 0, 0], 200_000)[:, 0] / sigma)
    n = len(x)
    phi = np.vectorize(lambda v: 0.5 * (1.0 + math.erf(v / math.sqrt(2.0))))
    ks = max(np.max(np.arange(1, n + 1) / n - phi(x)), np.max(phi(x) - np.arange(n) / n))
    s = pwl_normal_stddev()
    zeta = np.linspace(-6.0, 6.0, 65)
    grid = np.linspace(-6.0, 6.0, 100_001) / s
    model_deviation = np.max(np.abs(np.interp(grid, zeta / s, phi(zeta)) - phi(grid)))
    assert model_deviation < 7.1e-4
    assert ks < 1.63 / math.sqrt(n) + model_deviation
    assert abs(np.mean(x**4) - 3.0) < 5 * math.sqrt(96 / n)
