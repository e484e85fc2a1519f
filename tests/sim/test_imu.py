"""The IMU's noise and bias (`flexdrake.sim.imu`): statistics against the configured numbers, reproducibility,
the scenario's validation."""

import math

import numpy as np
import pytest
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from flexdrake.sim.imu import G0, ImuNoise, ImuNoiseConfig, imu_noise_problem
from flexdrake.station.scenario import load_scenario

PERIOD = 1e-3


def _readings(config: ImuNoiseConfig, true_m, true_w, n: int) -> np.ndarray:
    """(n, 6) outputs at the n sample instants k·T, from constant true inputs."""
    builder = DiagramBuilder()
    noise = builder.AddSystem(ImuNoise(config, sample_period=PERIOD))
    for value, port in ((true_m, "specific_force_true"), (true_w, "angular_velocity_true")):
        source = builder.AddSystem(ConstantVectorSource(np.asarray(value, dtype=float)))
        builder.Connect(source.get_output_port(), noise.GetInputPort(port))
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    sub = noise.GetMyContextFromRoot(context)
    out = np.empty((n, 6))
    for k in range(n):
        context.SetTime(k * PERIOD)
        out[k, :3] = noise.GetOutputPort("specific_force").Eval(sub)
        out[k, 3:] = noise.GetOutputPort("angular_velocity").Eval(sub)
    return out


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
    # (its relative standard error is 1/√(2n) = 0.5 %).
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
    b = _readings(config, [0, 0, 9.81], [0, 0, 0], 1500)
    np.testing.assert_array_equal(a, b)
    other = _readings(ImuNoiseConfig(seed=8, accelerometer_noise_density=1e-3), [0, 0, 9.81], [0, 0, 0], 10)
    assert not np.allclose(a[:10, :3], other[:, :3])
    # Within one sample interval the reading does not change; the next interval draws anew.
    noise = ImuNoise(config, sample_period=PERIOD)
    assert noise.sample_index(0.0) == 0 and noise.sample_index(0.99e-3) == 0 and noise.sample_index(1e-3) == 1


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
