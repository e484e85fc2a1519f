"""The gauges' non-idealities applied in the fused sensor's update (`gauge_bridges`) against the simulated gauges'
own Python system, on an arm moving through a fast joint move: the same readings, so the same estimates, sample
by sample, with every non-ideality on at once (noise, bias, gain and misalignment errors, quantisation, full
scale, a stuck, a dead and a railed channel, a dropout)."""

import numpy as np
import pytest

from flexdrake.core.estimator_config import EstimatorConfig
from flexdrake.sim.strain_gauges import (
    ChannelFault,
    ChannelSaturation,
    Dropout,
    GaugeNoiseConfig,
    StrainGaugeArray,
)
from flexdrake.systems.sensing import AddFlexibleLinkSensing
from tests.sampling import MidPeriodSampler
from tests.station.moving_rig import PERIOD, moving_rig, run_rig

EVERYTHING = GaugeNoiseConfig(
    seed=5,
    white_noise_stddev=[1e-6, 2e-6, 1.5e-6],
    bias=3e-7,
    gain_error=[0.01, -0.02, 0.005],
    bending_misalignment=0.02,
    quantization_step=2e-8,
    saturation_limit=9e-4,
    stuck_channels=[ChannelFault(channel=4, start_time=0.05)],
    dead_channels=[ChannelFault(channel=10, start_time=0.12)],
    saturated_channels=[ChannelSaturation(channel=2, start_time=0.2, value=5e-5)],
    dropouts=[Dropout(start_time=0.15, end_time=0.16)],
)


@pytest.mark.parametrize("selfweight", ["model", "none"])
def test_the_sensor_reads_the_gauges_as_their_own_system_does(selfweight: str) -> None:
    builder, plant, arm, model, link, control_plant, X_FC0, gauges, split = moving_rig(noise=EVERYTHING)
    read_out = StrainGaugeArray.AddToBuilder(
        builder=builder, plant=plant, link_model=model, noise=EVERYTHING, sample_period=PERIOD,
        sampled_by_consumer=True, name="read_out",
    )  # fmt: skip
    assert [read_out.get_output_port(i).get_name() for i in range(read_out.num_output_ports())] == ["strains_true_now"]
    common = dict(
        builder=builder, link=link, control_plant=control_plant, flange_frame=control_plant.GetFrameByName("flange"),
        X_FC0=X_FC0, arm_position_port=split.get_output_port(0), fused=True,
        config=EstimatorConfig(sample_period=PERIOD, selfweight=selfweight, strain_noise=2e-6),
        saturation_limit=EVERYTHING.saturation_limit,
    )  # fmt: skip
    own = AddFlexibleLinkSensing(
        **common, name="own", strains_port=read_out.GetOutputPort("strains_true_now"), gauge_bridges=read_out.bridges()
    ).sensor
    separate = AddFlexibleLinkSensing(
        **common, name="separate", strains_port=gauges.GetOutputPort("strains_now")
    ).sensor
    ports = {"F_Cno_W_vector": 6, "X_WCn_vector": 12, "valid": 1, "residual_ratio": 1}
    runs = run_rig(builder, plant, arm, {"own": own, "separate": separate}, ports=ports)
    ours, theirs = runs["own"], runs["separate"]
    valid = ours["valid"][:, 0]
    # Every fault is exercised: the dropout and the two faults that remove channels flag samples or re-fit.
    assert len(valid) == 150 and valid.min() == 0.0 and valid.max() == 1.0
    np.testing.assert_array_equal(valid, theirs["valid"][:, 0])
    # The same readings (the kernel and numpy agree to round-off: tests/core/test_gauge_bridges.py), so the same
    # estimates; 1e-10 of the wrench (N) and the pose (m) is round-off through the fit.
    np.testing.assert_allclose(ours["F_Cno_W_vector"], theirs["F_Cno_W_vector"], rtol=0, atol=1e-10)
    np.testing.assert_allclose(ours["X_WCn_vector"], theirs["X_WCn_vector"], rtol=0, atol=1e-12)
    np.testing.assert_allclose(ours["residual_ratio"], theirs["residual_ratio"], rtol=1e-9, atol=1e-12)


def test_the_sensors_readings_are_the_gauges_strains() -> None:
    """`gauge_readings` and `gauge_strains_true` are, sample by sample, the gauges' `strains` and `strains_true`
    (held from each sample: NaN where dead or dropped, the stuck channel's frozen value, the rail)."""
    builder, plant, arm, model, link, control_plant, X_FC0, gauges, split = moving_rig(noise=EVERYTHING)
    read_out = StrainGaugeArray.AddToBuilder(
        builder=builder, plant=plant, link_model=model, noise=EVERYTHING, sample_period=PERIOD,
        sampled_by_consumer=True, name="read_out",
    )  # fmt: skip
    own = AddFlexibleLinkSensing(
        builder=builder, link=link, control_plant=control_plant, flange_frame=control_plant.GetFrameByName("flange"),
        X_FC0=X_FC0, arm_position_port=split.get_output_port(0), fused=True, name="own",
        config=EstimatorConfig(sample_period=PERIOD), strains_port=read_out.GetOutputPort("strains_true_now"),
        gauge_bridges=read_out.bridges(),
    ).sensor  # fmt: skip
    n3 = 3 * link.num_stations
    sampler = builder.AddSystem(
        MidPeriodSampler({"ours": n3, "ours_true": n3, "theirs": n3, "theirs_true": n3}, PERIOD)
    )
    builder.Connect(own.GetOutputPort("gauge_readings"), sampler.inputs["ours"])
    builder.Connect(own.GetOutputPort("gauge_strains_true"), sampler.inputs["ours_true"])
    builder.Connect(gauges.GetOutputPort("strains"), sampler.inputs["theirs"])
    builder.Connect(gauges.GetOutputPort("strains_true"), sampler.inputs["theirs_true"])
    run_rig(builder, plant, arm, {})
    ours, theirs = np.array(sampler.samples["ours"]), np.array(sampler.samples["theirs"])
    assert ours.shape == (150, n3)
    np.testing.assert_array_equal(np.isnan(ours), np.isnan(theirs))
    assert np.isnan(ours[:, 10]).sum() > 0 and np.isnan(ours).all(axis=1).sum() == 5  # dead; the 10 ms dropout
    assert np.all(ours[101:, 2] == 5e-5)  # railed from 0.2 s (sample 100, held from then on)
    frozen = ours[26:, 4]  # stuck from 0.05 s: the reading before it, repeated, blanked by the dropout alone
    assert np.isnan(frozen).sum() == 5 and np.all(frozen[~np.isnan(frozen)] == frozen[0]) and frozen[-1] == frozen[0]
    # strain (dimensionless, ~1e-4): the kernel's 3 × 3 blocks against numpy's dense B·ε, round-off
    np.testing.assert_allclose(ours, theirs, rtol=0, atol=1e-16)
    np.testing.assert_array_equal(np.array(sampler.samples["ours_true"]), np.array(sampler.samples["theirs_true"]))
