"""The clamp's motion from the arm's joints, inside the fused sensor's one update (no IMU).

For users without an IMU the body-force model's [a_C0, ω, α] comes from the arm's joint state through its
kinematics: ω and the velocity terms from (q, v), the accelerations from v̇, which encoders do not measure: v̇ is the
difference of v between samples, low-passed (first order, time constant τ: v̇_k = v̇_(k−1) + γ ((v_k − v_(k−1))/T −
v̇_(k−1)), γ = 1 − exp(−T/τ); zero at the first sample). These are the equations of
`flexdrake.systems.clamp_motion.ClampMotionFromJoints` (a separate Python system, one more crossing per sample);
`JointMotionReadout` lets the fused sensor (`flexdrake.systems.link_sensor.FlexibleLinkSensor`) evaluate them in its
own compiled update (`filtered_joint_acceleration` here, the kinematics `core.serial_chain.motion_from_frames`),
tests/station/test_simulated_imu.py holding the two equal. The lag: about τ + T/2 on v̇ (stated, not hidden: a
faster filter passes more of the encoders' noise), and by default one sample more (`aligned`), as the separate
system's reader sees it.

The processing state (`joint_state_size(n_v)` numbers: the previous v, the filtered v̇, whether a sample was taken,
the held motion, the last sample's time and a copy of all of these before that sample) lives in the sensor's state
vector (`core._sample_state`: a repeated call at one instant processes the sample again instead of advancing
twice).
"""

from __future__ import annotations

import dataclasses as dc
import math

import numba
import numpy as np

from flexdrake.core._sample_state import begin_sample
from flexdrake.core.checks import is_finite_real

__all__ = ["JointMotionReadout", "filtered_joint_acceleration", "joint_state_size"]

_P_GAIN, _P_PERIOD, _P_ALIGNED, _P_SIZE = 0, 1, 2, 3


@numba.njit(cache=True)
def joint_state_size(num_velocities: int) -> int:
    """Size of the processing state for an arm with `num_velocities` velocities (module docstring)."""
    live = 2 * num_velocities + 1 + 9
    return 2 * live + 1


@dc.dataclass(frozen=True)
class JointMotionReadout:
    """How the fused sensor turns the arm's joint velocities into the clamp's motion (module docstring).

    Attributes:
        sample_period: T (s), the sensor's (the gauges') period.
        filter_time_constant: τ (s) of the v̇ low-pass (`ClampMotionFromJoints`' default); 0 for the raw
            difference.
        aligned: False: the sample at t_k is compensated with the motion of t_(k−1) (zeros at the first sample), as
            the separate `ClampMotionFromJoints`' reader sees it; True: with the motion of t_k.
    """

    sample_period: float
    filter_time_constant: float = 0.01
    aligned: bool = False

    def __post_init__(self) -> None:
        T, tau = self.sample_period, self.filter_time_constant
        if not (is_finite_real(T) and T > 0):
            raise ValueError(f"JointMotionReadout: sample_period={T!r}; expected a positive time (s)")
        if not (is_finite_real(tau) and tau >= 0):
            raise ValueError(f"JointMotionReadout: filter_time_constant={tau!r}; expected a time >= 0 (s)")
        if not isinstance(self.aligned, bool):
            raise ValueError(f"JointMotionReadout: aligned={self.aligned!r}; expected True or False")

    def kernel_params(self) -> np.ndarray:
        """`filtered_joint_acceleration`'s parameters: [γ, T, aligned]."""
        T, tau = float(self.sample_period), self.filter_time_constant
        params = np.zeros(_P_SIZE)
        params[_P_GAIN] = 1.0 if tau == 0 else 1.0 - math.exp(-T / tau)
        params[_P_PERIOD] = T
        params[_P_ALIGNED] = 1.0 if self.aligned else 0.0
        return params

    def initial_state(self, num_velocities: int) -> np.ndarray:
        """The processing state before the first sample: nothing sampled, zero motion held."""
        state = np.zeros(joint_state_size(num_velocities))
        state[2 * num_velocities + 1 + 9] = np.nan  # the last sample's time: none yet
        return state


@numba.njit(cache=True)
def filtered_joint_acceleration(v: np.ndarray, time: float, params: np.ndarray, state: np.ndarray, vdot: np.ndarray):
    """vdot (n_v,) ← the filtered difference of v at this sample (module docstring); `state` advanced (a repeat of
    the last sample's `time` starts again from the state before it). Returns the processing state's held-motion
    slot (9,), a view, for the caller's `aligned` exchange."""
    n = v.shape[0]
    begin_sample(state, 2 * n + 1 + 9, time)
    gain, T = params[_P_GAIN], params[_P_PERIOD]
    started = state[2 * n] > 0.5
    for k in range(n):
        if started:
            state[n + k] += gain * ((v[k] - state[k]) / T - state[n + k])
        state[k] = v[k]
        vdot[k] = state[n + k]
    state[2 * n] = 1.0
    return state[2 * n + 1 : 2 * n + 10]
