"""The fused sensor's IMU readout (`flexdrake.core.imu_readout`) against the C++ chain it replaces in the fused
sensor: `ImuNoise` (the MRG32k3a generator and the piecewise-linear inverse CDF in Drake primitives) → the gyro
pre-filter (a Drake `LinearSystem`) → `ClampMotionFromImu` (Drake's `DiscreteDerivative` and `LinearSystem`s), run
by Drake's simulator on the same readings. The chain is independent code (Drake's primitives do the arithmetic), so
agreement to round-off checks the generator's recurrences and wrap, the inverse CDF's clipped sum, the filters and
the timing of the first samples."""

import math

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from pydrake.systems.primitives import ConstantVectorSource, LinearSystem

from flexdrake.core.imu_readout import IMU_STATE_SIZE, ImuReadout, imu_sample, lower_half_pwl
from flexdrake.sim.imu import ImuNoise, ImuNoiseConfig, imu_readout
from flexdrake.systems.clamp_motion import ClampMotionFromImu

PERIOD = 2e-3
TAU_ALPHA, TAU_PRE = 4e-3, 6e-3
GRAVITY_C0 = np.array([0.3, -9.7, 1.2])  # m/s², constant (the chain's gravity input)


def _readings(t: float) -> np.ndarray:
    """Ideal [m (m/s²); ω (rad/s)]: smooth, moving from t = 0 (so the filters' start-up is visible)."""
    return np.array(
        [
            0.5 + 3.0 * math.sin(7.0 * t),
            -9.8 + 2.0 * math.cos(5.0 * t),
            1.0 * t,
            0.4 + 2.0 * math.sin(11.0 * t),
            -0.3 * math.cos(3.0 * t),
            1.5 * t * t,
        ]
    )


class _Readings(LeafSystem):
    def __init__(self) -> None:
        super().__init__()
        self.DeclareVectorOutputPort("m", 3, lambda c, out: out.SetFromVector(_readings(c.get_time())[:3]))
        self.DeclareVectorOutputPort("w", 3, lambda c, out: out.SetFromVector(_readings(c.get_time())[3:]))


class _Sampler(LeafSystem):
    """Records the chain's motion output just after each sample instant (its held value for (t_k, t_(k+1)))."""

    def __init__(self) -> None:
        super().__init__()
        self.u = self.DeclareVectorInputPort("motion", 9)
        self.samples: list[np.ndarray] = []
        # Offset by half a period: the value held since t_k.
        self.DeclarePeriodicPublishEvent(PERIOD, PERIOD / 2, lambda c: self.samples.append(self.u.Eval(c).copy()))


def _chain_motion(config: ImuNoiseConfig | None, samples: int) -> np.ndarray:
    """(samples, 9) motion of the separate C++ chain, sample k being that of t_k."""
    builder = DiagramBuilder()
    source = builder.AddSystem(_Readings())
    m, w = source.GetOutputPort("m"), source.GetOutputPort("w")
    if config is not None:
        noise = builder.AddSystem(ImuNoise(config, sample_period=PERIOD))
        builder.Connect(m, noise.GetInputPort("specific_force_true"))
        builder.Connect(w, noise.GetInputPort("angular_velocity_true"))
        m, w = noise.GetOutputPort("specific_force"), noise.GetOutputPort("angular_velocity")
    a = math.exp(-PERIOD / TAU_PRE)
    I3 = np.eye(3)
    prefilter = builder.AddSystem(LinearSystem(a * I3, (1 - a) * I3, a * I3, (1 - a) * I3, PERIOD))
    builder.Connect(w, prefilter.get_input_port())
    motion = builder.AddSystem(ClampMotionFromImu(sample_period=PERIOD, filter_time_constant=TAU_ALPHA))
    builder.Connect(m, motion.GetInputPort("specific_force"))
    builder.Connect(prefilter.get_output_port(), motion.GetInputPort("angular_velocity"))
    gravity = builder.AddSystem(ConstantVectorSource(GRAVITY_C0))
    builder.Connect(gravity.get_output_port(), motion.GetInputPort("gravity_C0"))
    sampler = builder.AddSystem(_Sampler())
    builder.Connect(motion.GetOutputPort("clamp_motion"), sampler.get_input_port())
    simulator = Simulator(builder.Build())
    simulator.AdvanceTo((samples - 0.25) * PERIOD)
    return np.array(sampler.samples[:samples])


def _readout(config: ImuNoiseConfig | None, aligned: bool = True) -> ImuReadout:
    return imu_readout(
        config,
        sample_period=PERIOD,
        alpha_filter_time_constant=TAU_ALPHA,
        gyro_prefilter_time_constant=TAU_PRE,
        aligned=aligned,
    )


def _kernel_motion(readout: ImuReadout, samples: int, repeat_first: bool = False) -> np.ndarray:
    params, (knots, slopes) = readout.kernel_params(), lower_half_pwl()
    state = readout.initial_state()
    out = np.empty((samples, 9))
    for k in range(samples):
        t = k * PERIOD
        calls = 2 if (repeat_first and k == 0) or k == 5 else 1  # a repeated instant must not advance twice
        for _ in range(calls):
            imu_sample(_readings(t), GRAVITY_C0, t, params, knots, slopes, state, out[k])
    return out


@pytest.mark.parametrize("config", [None, ImuNoiseConfig.mems(seed=3)], ids=["ideal", "mems"])
def test_the_readout_is_the_cpp_chain_sample_by_sample(config):
    samples = 60
    chain = _chain_motion(config, samples)
    kernel = _kernel_motion(_readout(config), samples, repeat_first=True)
    # Round-off: the chain sums the inverse CDF's 64 clipped ramps in Eigen's order and its filters in matrix
    # products; the kernel in loops. Readings are O(10) m/s², O(1) rad/s; α = Δω/T amplifies ω's round-off by 1/T.
    np.testing.assert_allclose(kernel[:, :6], chain[:, :6], rtol=0, atol=1e-12)
    np.testing.assert_allclose(kernel[:, 6:], chain[:, 6:], rtol=0, atol=1e-9)
    if config is not None:  # the noise is really there: the readings differ from the ideal ones by ~σ
        ideal = _kernel_motion(_readout(None), samples)
        spread = np.std(kernel[:, :3] - ideal[:, :3] - np.asarray(config.accelerometer_bias), axis=0)
        sigma = _readout(config).noise_stddev[0]
        assert np.all((0.6 * sigma < spread) & (spread < 1.5 * sigma))  # 60 samples: ±25 % at 2.3 σ of the spread


def test_by_default_the_motion_is_the_previous_samples_as_the_chains_reader_sees_it():
    samples = 30
    chain = _chain_motion(ImuNoiseConfig.mems(seed=1), samples)
    kernel = _kernel_motion(_readout(ImuNoiseConfig.mems(seed=1), aligned=False), samples, repeat_first=True)
    np.testing.assert_array_equal(kernel[0], 0.0)  # before the IMU's first sample: the arm at rest, as the chain
    np.testing.assert_allclose(kernel[1:, :6], chain[:-1, :6], rtol=0, atol=1e-12)  # tolerances: as above
    np.testing.assert_allclose(kernel[1:, 6:], chain[:-1, 6:], rtol=0, atol=1e-9)


def test_the_first_sample_has_no_angular_acceleration_and_the_state_has_its_size():
    readout = _readout(None)
    assert readout.initial_state().shape == (IMU_STATE_SIZE,)
    motion = _kernel_motion(readout, 2)
    np.testing.assert_array_equal(motion[0, 6:], 0.0)  # no earlier sample to difference
    assert np.all(np.abs(motion[1, 6:]) > 0)
    np.testing.assert_allclose(motion[0, :3], _readings(0.0)[:3] + GRAVITY_C0, rtol=0, atol=1e-15)


@pytest.mark.parametrize(
    "kwargs, key",
    [
        ({"sample_period": 0.0}, "sample_period"),
        ({"sample_period": 1e-3, "alpha_filter_time_constant": -1.0}, "alpha_filter_time_constant"),
        ({"sample_period": 1e-3, "gyro_prefilter_time_constant": math.nan}, "gyro_prefilter_time_constant"),
        ({"sample_period": 1e-3, "noise_stddev": (1.0,) * 5}, "noise_stddev"),
        ({"sample_period": 1e-3, "noise_stddev": (-1.0,) * 6}, "noise_stddev"),
        ({"sample_period": 1e-3, "bias": (math.inf,) * 6}, "bias"),
        ({"sample_period": 1e-3, "seed": -2}, "seed"),
        ({"sample_period": 1e-3, "aligned": 1}, "aligned"),
    ],
)
def test_bad_readouts_are_refused_in_one_line_naming_the_key(kwargs, key):
    with pytest.raises(ValueError, match=key) as error:
        ImuReadout(**kwargs)
    assert "\n" not in str(error.value)


def test_the_readout_of_an_imu_config_has_its_sigma_and_bias():
    config = ImuNoiseConfig.mems(seed=5)
    readout = _readout(config)
    noise = ImuNoise(config, sample_period=PERIOD)
    np.testing.assert_array_equal(readout.noise_stddev, noise.noise_stddev)
    np.testing.assert_array_equal(readout.bias, noise.bias)
    assert readout.seed == 5 and readout.noisy and not _readout(None).noisy
    with pytest.raises(ValueError, match="seed"):
        imu_readout(ImuNoiseConfig(seed=-1), sample_period=PERIOD, alpha_filter_time_constant=0.0,
                    gyro_prefilter_time_constant=0.0)  # fmt: skip
