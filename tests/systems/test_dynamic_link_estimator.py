"""DynamicLinkEstimator against the simulator's truth (tests/systems/dynamic_rig.py: the link on a cart that a soft
PD drives, so the cart–link system rings at ~3.3 Hz after a stop; a known force applied at the tip; 1 µε gauges,
seeded; the clamp's motion from Drake's Accelerometer and Gyroscope), compared with the static estimator on the
same inputs. Errors are |estimate − truth| of the transverse force (F_y, F_z in {C0} = the world's axes)."""

import numpy as np
import pytest

from flexdrake.core.estimator_config import EstimatorConfig
from flexdrake.core.params import FlexibleLinkParams
from flexdrake.systems.dynamic_link_estimator import DynamicLinkEstimator
from flexdrake.systems.link_estimator import FlexibleLinkEstimator
from tests.systems.dynamic_rig import run_rig

CONTACT = 0.3  # s: the tip force starts here
FREE_TIP = EstimatorConfig(modal_contact_force=None)
"""The rig's tip force is applied to a free tip (no surface holds it): the contact gate is off."""


def _ramp(duration: float, force: float = 10.0):
    def f(t: float) -> np.ndarray:
        x = 1.0 if duration == 0 else min(max((t - CONTACT) / duration, 0.0), 1.0)
        return np.array([0.0, 0.0, force * x if t >= CONTACT else 0.0])

    return f


def _errors(log, F: np.ndarray) -> np.ndarray:
    return np.linalg.norm(F[:, [4, 5]] - log.true_force[:, [1, 2]], axis=1)


def _rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(x * x)))


def test_ports_match_the_static_estimators():
    link = FlexibleLinkParams.paper_link()
    config = EstimatorConfig(dynamics="modal", inertia="imu")
    static = FlexibleLinkEstimator(link, config=config)
    dynamic = DynamicLinkEstimator(link, config=config)
    names = {static.get_output_port(i).get_name() for i in range(static.num_output_ports())}
    assert names <= {dynamic.get_output_port(i).get_name() for i in range(dynamic.num_output_ports())}
    assert [static.get_input_port(i).get_name() for i in range(static.num_input_ports())] == [
        dynamic.get_input_port(i).get_name() for i in range(dynamic.num_input_ports())
    ]
    with pytest.raises(ValueError, match=r"DynamicLinkEstimator: config.dynamics='modal' needs selfweight='model'"):
        DynamicLinkEstimator(link, config=EstimatorConfig(dynamics="modal", selfweight="tare"))


def test_contact_after_a_force_ramp():
    """Issue 12's target on a free tip: after a 0.1 s ramp of an applied 10 N, ≤ 0.3 N RMS in the 0.5 s after it
    starts, no phantom above 0.5 N before. Measured (seed 1, the default force_random_walk 30): modal 0.288 N RMS
    (1.08 N max, at the ramp's corners; 0.18 N with force_random_walk 100, at twice the noise) against the static
    estimate's 0.96 N (1.9 N max: the link rings at 12.4 Hz after the ramp); before it the modal filter's noise is
    0.059 N RMS, 0.13 N max (static 0.075 / 0.18). Bounds: the issue's own targets, and the static estimate's
    ringing kept visible (> 0.6 N), so that the test shows the improvement, not just a pass."""
    log = run_rig(duration=0.9, force=_ramp(0.1), config=FREE_TIP)
    after = (log.t >= CONTACT) & (log.t < CONTACT + 0.5)
    before = log.t < CONTACT
    modal, static = _errors(log, log.modal), _errors(log, log.static)
    assert _rms(modal[after]) <= 0.3 and modal[before].max() <= 0.5
    assert _rms(static[after]) > 0.6
    np.testing.assert_array_equal(log.modal_static, log.static)  # the same static estimate underneath
    np.testing.assert_array_equal(log.pose_modal, log.pose_static)  # the pose is untouched
    assert np.all(log.valid == 1.0)


def test_force_step():
    """A 10 N step applied to the free tip: no estimator follows it within the link's response (the strains see
    the force through the 12.4 Hz mode). Measured (seed 1): over the 0.5 s after the step modal 1.86 N RMS (10.0 N
    max: the step itself), static 5.66 N (12.2 N max); in 0.2–0.5 s after it modal 0.23 N (0.63 N max: the ringing
    the filter's model does not predict, ~5 % of the static estimate's) against static 4.25 N (8.2 N max). Bounds:
    1.3× the measured modal values, the static ones kept well above them."""
    log = run_rig(duration=0.9, force=_ramp(0.0), config=FREE_TIP)
    window = (log.t >= CONTACT) & (log.t < CONTACT + 0.5)
    late = (log.t >= CONTACT + 0.2) & (log.t < CONTACT + 0.5)
    modal, static = _errors(log, log.modal), _errors(log, log.static)
    assert _rms(modal[window]) < 2.4 and _rms(static[window]) > 4.0
    assert _rms(modal[late]) < 0.3 and _rms(static[late]) > 3.0


def test_ringing_after_a_stop():
    """The cart moves 0.3 m in 0.4 s and stops: the cart–link system rings at 3.3 Hz (the body-force model from
    the IMU removes its rigid part; what is left is the link's own dynamic response). Nothing touches the tip.
    Measured over 0.5–1.6 s: modal 0.078 N RMS (0.24 N max; 0.106 / 0.31 N with force_random_walk 100), static
    0.175 N (0.45 N max). Bounds: 1.3× the modal values."""
    log = run_rig(duration=1.6, move=(0.1, 0.4, 0.3))
    after = log.t >= 0.5
    modal, static = _errors(log, log.modal), _errors(log, log.static)
    assert _rms(modal[after]) < 0.1 and _rms(modal[after]) < 0.6 * _rms(static[after])
    assert modal[after].max() < 0.31


def test_contact_gate_outputs_the_static_estimate_while_the_tip_is_loaded():
    """The default contact gate (3 N, 6 ms) on the rig's ramp: before the load the filter's estimate; once the
    static transverse force has exceeded 3 N for 6 samples, F_Cno_C0 is the static estimate, exactly
    (the rig's tip is free, so this is the gate's logic in the Drake system, not its accuracy: that is measured on
    the station's contact scenes, `test_station_contact_scenes`)."""
    log = run_rig(duration=0.6, force=_ramp(0.1), config=EstimatorConfig())
    loaded = np.linalg.norm(log.modal_static[:, 4:6], axis=1) > 3.0
    onset = int(np.argmax(loaded))
    held = np.zeros_like(loaded)
    held[onset + 6 :] = True  # the gate opened at `onset` (its 1st sample): the static output from the 7th (delay 6)
    assert loaded[onset:].all()  # the ramp only rises: the gate, once open, stays so
    np.testing.assert_array_equal(log.modal[held], log.modal_static[held])
    # Before: the filter's own transverse force (from the second sample: the filter starts on the static estimate).
    assert np.all(log.modal[2 : onset + 6, 4:6] != log.modal_static[2 : onset + 6, 4:6])


@pytest.mark.slow
@pytest.mark.parametrize("scene", ["a_slide", "c_ramp_step"])
def test_station_contact_scenes(scene):
    """The station's contact scenes (the test bench's, closed-loop: the reference controller on the estimate,
    1 µε gauges, the MEMS IMU, seed 7) with `estimator: {dynamics: modal, inertia: imu}` and the modal defaults.
    Measured (benchmarks/bench_contact_estimate.py): c_ramp_step (issue 12's 0.1 s force ramp onto the table)
    phantom before contact 0.474 N, after-contact error 0.545 N RMS (an ideal estimator one gauge sample late
    scores 0.31 N on the same impact, two samples late 0.54 N: the impact is not followed faster than the gauges
    sample it), 0.197 N RMS from 20 ms after contact on; a_slide steady estimate 0.056 N RMS. Bounds: the issue's
    phantom target (0.5 N), the slide's accuracy kept (≤ 0.1 N), after contact at most 10 % above the floor of an
    exact estimate two samples late on the same run, and from 20 ms on the measured value + 20 %."""
    import io

    import yaml

    import flexdrake.station.hybrid_force_run as hybrid_force_run
    from flexdrake.station.contact_tasks import contact_metrics
    from flexdrake.station.scenario import load_scenario
    from flexdrake.station.suite import SUITE_DIR, SuiteEntry, run_entry

    raw = yaml.safe_load((SUITE_DIR / f"{scene}.yaml").read_text())
    raw["scenario"]["estimator"] = {"order": "second", "selfweight": "model", "sample_period": 0.002,
                                    "axial_force_prior": 5.0, "strain_noise": 1.0e-6, "dynamics": "modal",
                                    "inertia": "imu"}  # fmt: skip
    # The modal observer's IMU is the separate chain (Drake's Accelerometer, at instants), as in the suite's c.
    raw["scenario"]["imu"] = {**raw["scenario"].get("imu", {}), "accelerometer_sampling": "instant"}
    import tempfile
    from pathlib import Path

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / f"{scene}.yaml"
        path.write_text(yaml.safe_dump(raw))
        entry = SuiteEntry.load(path)
    assert hybrid_force_run.LOG_PERIOD == 4e-3  # the bench's own sampling of the metrics
    result = run_entry(entry.name, entry.scenario_yaml, "flexdrake", None, False, [])
    assert result["status"] == "ok", result.get("traceback")
    log = dict(np.load(io.BytesIO(result["files"]["log_flexdrake.npz"])))
    m = contact_metrics(load_scenario(data=entry.scenario_yaml), log)
    assert m["precontact_phantom_max_N"] <= 0.5
    if scene == "a_slide":
        assert m["estimate_vs_true_rms_N"] <= 0.1
    else:
        t, first = log["t"], m["first_contact_time_s"]
        late = (t >= first + 0.02) & (t < first + 0.5)
        error = log["F_Cno_W_est"][late, 5] - log["contact_force_W"][late, 2]
        # The impact's first samples are beyond any causal estimate: bound the window's RMS by that of an exact
        # estimate two gauge samples (4 ms) late on this run's own true force (the independent floor), + 10 %.
        window = (t >= first) & (t < first + 0.5)
        f = log["contact_force_W"][:, 2]
        floor = np.sqrt(np.mean((np.interp(t - 4e-3, t, f) - f)[window] ** 2))
        assert m["after_contact_estimate_rms_N"] <= 1.1 * floor
        assert np.sqrt(np.mean(error**2)) <= 0.25  # measured 0.197–0.209 N from 20 ms on: the estimator's own error


def test_the_shape_output_is_the_static_estimates_shape():
    """`shape_C0` (what the recording's ghost draws) of the modal estimator is the link's shape from the held
    strains, as `FlexibleLinkEstimator` computes it (the same core): equal to 1e-12."""
    from pydrake.systems.analysis import Simulator

    from flexdrake.core.estimator_config import EstimatorConfig
    from flexdrake.core.params import FlexibleLinkParams
    from flexdrake.systems.dynamic_link_estimator import DynamicLinkEstimator
    from flexdrake.systems.link_estimator import FlexibleLinkEstimator

    link = FlexibleLinkParams.paper_link()
    config = EstimatorConfig(selfweight="model", dynamics="modal", sample_period=1e-3)
    # A bend of the paper's order (a few hundred µε, falling towards the tip), seeded.
    s_j = np.asarray(link.gauge_positions)
    strains = np.zeros((link.num_stations, 3))
    strains[:, 2] = 4e-4 * (1.0 - s_j / link.length) + np.random.default_rng(5).normal(0.0, 1e-6, link.num_stations)
    g_C0 = np.array([0.0, -9.81, 0.0])
    shapes = []
    for system in (DynamicLinkEstimator(link, config=config), FlexibleLinkEstimator(link, config=config)):
        context = system.CreateDefaultContext()
        system.GetInputPort("strains").FixValue(context, strains.ravel())
        system.GetInputPort("gravity_C0").FixValue(context, g_C0)
        simulator = Simulator(system, context)
        simulator.AdvanceTo(3e-3)
        shapes.append(system.GetOutputPort("shape_C0").Eval(simulator.get_context()))
    assert len(shapes[0]) == len(shapes[1])
    for a, b in zip(*shapes, strict=True):
        np.testing.assert_allclose(a.GetAsMatrix34(), b.GetAsMatrix34(), atol=1e-12)
