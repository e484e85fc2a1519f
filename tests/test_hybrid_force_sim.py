"""The main simulation (sims/hybrid_force.py): a smoke run of the embedded scenario, and atomic outputs."""

import json
import sys

import numpy as np
import pytest

from flexdrake.sim_support import SimulationDiverged
from tests.conftest import REPO

sys.path.insert(0, str(REPO / "sims"))
import hybrid_force
import sim_common


def test_smoke_run_writes_every_output(tmp_path, capsys):
    assert hybrid_force.main(["--duration", "0.3", "--output-folder", str(tmp_path), "--quiet"]) == 0
    folder = tmp_path / "hybrid_force"
    for name in ("recording.html", "force.png", "tracking.png", "log_flexdrake.npz", "log_baseline.npz"):
        assert (folder / name).stat().st_size > 1000, name
    summary = json.loads((folder / "summary.json").read_text())
    assert set(summary["runs"]) == {"flexdrake", "baseline"}
    for run in summary["runs"].values():
        assert run["real_time_factor"] > 0 and run["slide_samples"] == 0  # 0.3 s: still settling, no slide yet
        assert run["slide_normal_force_rms_error_N"] is None and run["estimate_valid_fraction"] == 1.0
    log = np.load(folder / "log_flexdrake.npz")
    assert log["t"].shape == (76,)  # 4 ms logging over 0.3 s
    # Still in the settle phase: the tip is held where it started (well inside the approach's 3 cm).
    assert np.abs(log["X_WCn_true"][:, :3] - log["X_WCn_true"][0, :3]).max() < 0.01
    assert np.all(log["contact_force_W"] == 0.0)
    html = (folder / "recording.html").read_text()
    assert "meshcat" in html.lower() and "animation" in html.lower()
    assert "outputs:" in capsys.readouterr().out


def test_a_failed_run_leaves_the_previous_result(tmp_path, monkeypatch):
    assert hybrid_force.main(["--duration", "0.05", "--output-folder", str(tmp_path), "--quiet", "--no-recording"]) == 0
    folder = tmp_path / "hybrid_force"
    before = (folder / "summary.json").read_text()

    def broken(*args, **kwargs):
        raise SimulationDiverged("hybrid_force/flexdrake: the state is not finite at t = 0.010 s")

    monkeypatch.setattr(sim_common, "simulate", broken)
    with pytest.raises(SimulationDiverged):
        hybrid_force.main(["--duration", "0.05", "--output-folder", str(tmp_path), "--quiet", "--no-recording"])
    assert (folder / "summary.json").read_text() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["hybrid_force"]  # no half-written temporary folder


@pytest.mark.parametrize("name", ["hybrid_force_noisy", "hybrid_force_dead_gauge"])
def test_shipped_scenarios_smoke(tmp_path, name):
    scenarios = str(REPO / "sims" / "scenarios.yaml")
    argv = ["--scenario", scenarios, "--scenario-name", name, "--duration", "0.1"]
    assert hybrid_force.main([*argv, "--output-folder", str(tmp_path), "--quiet", "--no-recording"]) == 0
    summary = json.loads((tmp_path / name / "summary.json").read_text())
    assert summary["scenario"] == name and summary["duration_s"] == 0.1
    log = np.load(tmp_path / name / "log_flexdrake.npz")
    assert np.all(np.isfinite(log["X_WCn_est"])) and np.all(log["valid"] == 1.0)


def test_dead_gauge_is_survived(tmp_path):
    """A bridge that dies mid-slide: the estimate stays valid (re-fit on three stations) and contact holds."""
    scenarios = str(REPO / "sims" / "scenarios.yaml")
    argv = ["--scenario", scenarios, "--scenario-name", "hybrid_force_dead_gauge", "--output-folder", str(tmp_path)]
    # Only the part around the fault: settle + approach + press + 3 s of slide, flexdrake only.
    assert hybrid_force.main([*argv, "--duration", "8.0", "--quiet", "--no-recording", "--no-baseline"]) == 0
    log = np.load(tmp_path / "hybrid_force_dead_gauge" / "log_flexdrake.npz")
    t, normal = log["t"], log["contact_force_W"][:, 2]
    after = t > 7.1
    assert np.all(log["valid"][after] == 1.0)
    # With three stations the force estimate is noisier but unbiased: within 0.5 N of the 10 N setpoint.
    assert np.abs(normal[after] - 10.0).max() < 0.5
