"""The body-force model in the loop: arm_motion (nothing touches the tip, so the true endpoint wrench is zero) with
the clamp's motion from the IMU (Drake's Accelerometer and Gyroscope at {C0}, with the station's realistic MEMS noise
and bias, `ImuNoiseConfig.mems()`) or from the joints, against none."""

import numpy as np
import pytest

from tests.station.sim_scripts import load_sim

arm_motion = load_sim("arm_motion")


def _phantom_rms(tmp_path, inertia: str) -> float:
    path = tmp_path / "s.yaml"
    path.write_text(f"m:\n  name: m_{inertia}\n  estimator: {{inertia: {inertia}}}\n")
    argv = ["--output-folder", str(tmp_path), "--quiet", "--no-recording", "--duration", "2.5"]
    assert arm_motion.main([*argv, "--scenario", str(path), "--scenario-name", "m"]) == 0
    F = np.load(tmp_path / f"m_{inertia}" / "log.npz")["F_Cno_W_est"][:, 3:]
    return float(np.sqrt(np.mean(np.sum(F * F, axis=1))))


@pytest.mark.slow  # three 2.5 s simulations
def test_the_clamp_motion_removes_the_phantom_force(tmp_path):
    none, imu, joints = (_phantom_rms(tmp_path, inertia) for inertia in ("none", "imu", "joints"))
    # Measured: 0.61 N RMS of phantom force without the model (the link's 0.4 kg accelerating), 0.14–0.15 N with
    # it (joints, the ideal IMU and the MEMS IMU alike), the 1 µε gauges' own floor at rest (0.14 N, the issue's
    # table); the bound 0.2 N leaves room for the IMU's noise, not for a missing term.
    assert none > 0.4
    for compensated in (imu, joints):
        assert compensated < 0.2 and compensated < 0.4 * none
