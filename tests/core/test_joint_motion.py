"""The fused sensor's joint readout (`core.joint_motion`): v̇ the low-passed difference of v, against its closed
form on a constant acceleration, a repeated instant processed once, and bad settings refused in one line."""

import math

import numpy as np
import pytest

from flexdrake.core.joint_motion import JointMotionReadout, filtered_joint_acceleration, joint_state_size

A = np.array([2.0, -1.5, 3.0, -2.5, 4.0, 1.0])  # rad/s², constant: v is linear in t and its difference is A exactly


def test_the_filtered_difference_of_a_ramp_is_its_closed_form():
    T, tau = 0.002, 0.01
    readout = JointMotionReadout(sample_period=T, filter_time_constant=tau)
    params, state = readout.kernel_params(), readout.initial_state(6)
    assert state.shape == (joint_state_size(6),)
    gamma = 1.0 - math.exp(-T / tau)
    vdot = np.empty(6)
    for k in range(40):
        v = 0.3 + A * k * T
        calls = 2 if k in (0, 7) else 1  # a repeated instant (initialisation, the numpy fallback) must not advance
        for _ in range(calls):
            filtered_joint_acceleration(v, k * T, params, state, vdot)
        # First order on a step of the difference: v̇_k = A (1 − (1 − γ)^k), zero at the first sample; the
        # differences of a linear v are exact to round-off (1e-16 relative, scaled by 1/T).
        np.testing.assert_allclose(vdot, A * (1.0 - (1.0 - gamma) ** k), rtol=0, atol=1e-10)


@pytest.mark.parametrize(
    "kwargs, key",
    [
        ({"sample_period": -1.0}, "sample_period"),
        ({"sample_period": 0.002, "filter_time_constant": math.inf}, "filter_time_constant"),
        ({"sample_period": 0.002, "aligned": "yes"}, "aligned"),
    ],
)
def test_bad_settings_are_refused_in_one_line_naming_the_key(kwargs, key):
    with pytest.raises(ValueError, match=key) as error:
        JointMotionReadout(**kwargs)
    assert "\n" not in str(error.value)
