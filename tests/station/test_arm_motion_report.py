"""arm_motion's summary.json reports the phantom wrench (nothing touches the tip) of both estimates, per window."""

import json

import numpy as np

from tests.station.sim_scripts import load_sim

arm_motion = load_sim("arm_motion")


def test_summary_reports_the_phantom_wrench_of_both_estimates(tmp_path):
    path = tmp_path / "s.yaml"
    # inertia none: the cheapest chain; the report does not depend on the source. The motion starts at 0.3 s, so the
    # 1.0 s run has a rest part and a moving part.
    path.write_text("name: report\nestimator: {inertia: none}\nextra: {motion_start: 0.3}\n")
    argv = ["--output-folder", str(tmp_path), "--quiet", "--no-recording", "--duration", "1.0", "--scenario", str(path)]
    assert arm_motion.main(argv) == 0
    folder = tmp_path / "report"
    summary = json.loads((folder / "summary.json").read_text())
    log = np.load(folder / "log.npz")
    t = log["t"]
    start, end = summary["motion_window_s"]
    windows = {"all": np.ones_like(t, dtype=bool), "moving": (t >= start) & (t <= end)}
    for name, key in (("flexdrake", "F_Cno_W_est"), ("baseline", "F_Cno_W_baseline")):
        F = log[key]  # [torque; force]: the true endpoint wrench is zero, so all of it is phantom
        for window, mask in windows.items():
            report = summary[name][window]
            force, moment = np.linalg.norm(F[mask, 3:], axis=1), np.linalg.norm(F[mask, :3], axis=1)
            # summary.json rounds to 4 significant digits: agreement to 1e-3 relative.
            np.testing.assert_allclose(report["phantom_force_rms_N"], np.sqrt(np.mean(force**2)), rtol=1e-3)
            np.testing.assert_allclose(report["phantom_force_max_N"], force.max(), rtol=1e-3)
            np.testing.assert_allclose(report["phantom_moment_rms_Nm"], np.sqrt(np.mean(moment**2)), rtol=1e-3)
            assert "position_rms_mm" in report  # the pose metrics stay
    # Physics, not bookkeeping: without the clamp's motion both estimates read the link's inertia as a tip force
    # once the arm moves (the wrist baseline reads exactly 0 at rest: it is tared on the straight link's weight).
    assert summary["flexdrake"]["moving"]["phantom_force_max_N"] > 0.3
    assert summary["baseline"]["moving"]["phantom_force_max_N"] > 0.3
    # The saved log holds the per-sample phantom magnitudes that the summary reduces.
    np.testing.assert_allclose(log["flexdrake_phantom_force_N"], np.linalg.norm(log["F_Cno_W_est"][:, 3:], axis=1))
