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
    """Issue 12's target: after a 0.1 s ramp to 10 N, ≤ 0.3 N RMS in the 0.5 s after first contact, no phantom
    above 0.5 N before. Measured (seed 1): modal 0.18 N RMS (0.65 N max, at the ramp's corners) against the static
    estimate's 0.96 N (1.9 N max: the link rings at 12.4 Hz after the ramp); before contact the modal filter's
    noise is 0.11 N RMS, 0.28 N max (static 0.075 / 0.18). Bounds: the issue's own targets, and the static
    estimate's ringing kept visible (> 0.6 N), so that the test shows the improvement, not just a pass."""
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
    """A 10 N step: no estimator follows it within the link's response (the strains see the force through the
    12.4 Hz mode). Measured (seed 1): over the 0.5 s after the step modal 1.58 N RMS (10.0 N max: the step itself,
    5.95 N RMS in its first 20 ms), static 5.66 N (12.2 N max); in 0.2–0.5 s after it modal 0.34 N (0.87 N max:
    the ringing the filter's model does not predict, ~4 % of the static estimate's) against static 4.25 N (8.2 N
    max). Bounds: 1.3× the measured modal values, the static ones kept well above them."""
    log = run_rig(duration=0.9, force=_ramp(0.0), config=FREE_TIP)
    window = (log.t >= CONTACT) & (log.t < CONTACT + 0.5)
    late = (log.t >= CONTACT + 0.2) & (log.t < CONTACT + 0.5)
    modal, static = _errors(log, log.modal), _errors(log, log.static)
    assert _rms(modal[window]) < 2.0 and _rms(static[window]) > 4.0
    assert _rms(modal[late]) < 0.45 and _rms(static[late]) > 3.0


def test_ringing_after_a_stop():
    """The cart moves 0.3 m in 0.4 s and stops: the cart–link system rings at 3.3 Hz (the body-force model from
    the IMU removes its rigid part; what is left is the link's own dynamic response). Nothing touches the tip.
    Measured over 0.5–1.6 s: modal 0.106 N RMS (0.31 N max), static 0.175 N (0.45 N max)."""
    log = run_rig(duration=1.6, move=(0.1, 0.4, 0.3))
    after = log.t >= 0.5
    modal, static = _errors(log, log.modal), _errors(log, log.static)
    assert _rms(modal[after]) < 0.13 and _rms(modal[after]) < 0.75 * _rms(static[after])
    assert modal[after].max() < 0.4
