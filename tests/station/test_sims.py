"""Short runs of `sims/static_load.py` and `sims/arm_motion.py` (every shipped scenario of theirs), and the browser
check: a produced `recording.html` is rendered by headless Chromium and the screenshot must show the scene.

Each run goes through the script's `main(argv)` into a temporary output folder. The browser checks render what a
person sees: the recording at an instant, where the camera looks, each thing in its colour where it projects.
"""

import json
import math
import re
from pathlib import Path

import matplotlib.image
import numpy as np
import pytest

from flexdrake.core import paper
from flexdrake.station import static_load_run
from flexdrake.station.joint_space_run import LOG_PERIOD, poses_from_log
from tests.station.meshcat_recording import (
    arm_blue,
    arrow_red,
    count_near,
    ghost_magenta,
    project,
    screenshot_tool,
    weight_teal,
)
from tests.station.sim_scripts import SCENARIOS, load_sim

arm_motion = load_sim("arm_motion")
static_load = load_sim("static_load")

STATIC_LOAD_FILES = {"fig5_endpoint_response.png", "fig6_nFn.png", "fig7_0Fn.png", "log.npz", "summary.json"}
ARM_MOTION_FILES = {"tracking.png", "endpoint.png", "log.npz", "summary.json"}


def _run(module, out: Path, *args: str) -> tuple[Path, dict, dict[str, np.ndarray]]:
    """Runs `module.main` into `out`; returns (its output folder, summary.json, log.npz)."""
    assert module.main(["--output-folder", str(out), "--quiet", *args]) == 0
    (folder,) = [p for p in out.iterdir() if not p.name.startswith(".")]  # one result, no temporaries left
    with np.load(folder / "log.npz") as data:
        log = dict(data)
    return folder, json.loads((folder / "summary.json").read_text()), log


def _check_log(log: dict[str, np.ndarray], duration: float) -> None:
    """Every logged signal has one row per log sample over the run, and the gauges read finite strains."""
    n = round(duration / LOG_PERIOD) + 1
    assert log["t"].shape == (n,)
    assert log["t"][-1] == pytest.approx(duration)
    for name, value in log.items():
        assert value.shape[0] == n, name
    assert log["strains"].shape == (n, 12) and np.all(np.isfinite(log["strains"]))
    for name in ("X_WCn_true", "X_WCn_est", "X_WCn_baseline", "X_WC0", "X_C0Cn_est"):
        assert log[name].shape == (n, 6), name
    assert log["arm_state"].shape == (n, 12)


@pytest.mark.parametrize("scenario_name", [None, "static_load", "static_load_misaligned"])
def test_static_load_smoke(tmp_path: Path, scenario_name: str | None) -> None:
    args = ["--duration", "0.2", "--no-recording"]
    if scenario_name is not None:
        args += ["--scenario", str(SCENARIOS), "--scenario-name", scenario_name]
    folder, summary, log = _run(static_load, tmp_path, *args)
    assert folder.name == (scenario_name or "static_load")
    assert {p.name for p in folder.iterdir()} == STATIC_LOAD_FILES
    _check_log(log, 0.2)
    # Too short for the weights: they are listed, not evaluated; nothing hangs yet.
    assert [entry["mass_kg"] for entry in summary["loads"]] == list(paper.PAPER_MASSES)
    assert not any(entry["covered"] for entry in summary["loads"])
    np.testing.assert_array_equal(log["load_mass"], 0.0)
    np.testing.assert_array_equal(log["F_a_C0"], 0.0)
    # The arm holds still from the link's static equilibrium: the true endpoint moves by well under a millimetre.
    assert np.ptp(log["X_WCn_true"][:, :3], axis=0).max() < 2e-4
    assert np.all(np.isfinite(summary["effort_utilisation"])) and max(summary["effort_utilisation"]) < 1.0
    assert math.isfinite(summary["real_time_factor"]) and summary["real_time_factor"] > 0


def test_static_load_tables(tmp_path: Path) -> None:
    """One weight on a compressed schedule: the tables are filled, the actual wrench is the weight's, and our
    relative errors are below the paper's."""
    scenarios = tmp_path / "quick.yaml"
    scenarios.write_text(
        "quick:\n"
        "  simulation_duration: 1.5\n"
        "  loads: [{mass: 2.273, start: 0.4, end: 1.5, ramp: 0.15}]\n"
        "  extra: {settle_time: 0.45, tare_time: 0.3}\n"
    )
    _, summary, log = _run(
        static_load, tmp_path / "out", "--scenario", str(scenarios), "--scenario-name", "quick", "--no-recording"
    )
    _check_log(log, 1.5)
    (entry,) = summary["loads"]
    assert entry["covered"] and entry["paper"]["table"] == 2
    actual = np.array(entry["0F_a"])  # [F_x, F_y, F_z, M_x, M_y, M_z] in {C0}
    # The weight, along −y of {C0} (summary.json carries 4 significant digits: run_support.SIGNIFICANT_DIGITS).
    assert actual[1] == pytest.approx(-2.273 * 9.81, rel=1e-4)
    np.testing.assert_allclose(actual[[3, 5]], paper.PAPER_TABLE2_F_C0[[3, 5]], rtol=0.02)
    for mode in static_load_run.MODES:
        errors = entry["estimates"][mode]["rel_error_pct"]
        for k, name in enumerate(("F_y", "M_x", "M_z")):
            assert abs(errors[name]) < paper.PAPER_TABLE3_ERRORS[1, k], (mode, name, errors[name])
    assert summary["below_paper_table3"] == {"tare": True, "model": True}
    # The table's "model" estimate, recomputed offline from the logged strains, is the station's live estimate,
    # from the first sample on (the gravity hold samples at initialisation), wherever it is valid; the live system
    # holds its last valid estimate where the offline one is NaN (the consistency test's rare false alarms).
    valid = np.isfinite(log["F_Cno_C0_model"][:, 0])
    assert valid.mean() > 0.99
    np.testing.assert_allclose(log["F_Cno_C0_model"][valid], log["F_Cno_C0_est"][valid], atol=1e-8)
    # The tare estimate is computed on the loaded window only (there valid but for the rare false alarms).
    loaded = (log["t"] >= entry["loaded_window_s"][0]) & (log["t"] < entry["loaded_window_s"][1])
    assert np.mean(np.isfinite(log["F_Cno_C0_tare"][loaded, 0])) > 0.99 and np.all(
        np.isnan(log["F_Cno_C0_tare"][~loaded])
    )


def test_arm_motion_smoke(tmp_path: Path) -> None:
    folder, summary, log = _run(
        arm_motion, tmp_path, "--scenario", str(SCENARIOS), "--scenario-name", "arm_motion", "--duration", "1.0",
        "--no-recording",
    )  # fmt: skip
    assert {p.name for p in folder.iterdir()} == ARM_MOTION_FILES
    _check_log(log, 1.0)
    assert summary["motion_window_s"][0] < 1.0  # the arm has started moving
    assert np.ptp(log["q_desired"][:, :6], axis=0).max() > 0.05
    assert summary["valid_fraction"] == 1.0
    for window in ("all", "moving"):
        ours, rigid = summary["flexdrake"][window], summary["baseline"][window]
        assert all(math.isfinite(v) for v in (*ours.values(), *rigid.values()))
        # The link sags ~2.5 mm under its own weight: the straight-link baseline cannot see it, the gauges can.
        assert ours["position_rms_mm"] < 0.2 < 1.5 < rigid["position_rms_mm"]
        assert ours["orientation_rms_deg"] < 0.2 * rigid["orientation_rms_deg"]
    # flexdrake's estimate is scored against the truth of its gauge instant (the plant state it was computed from),
    # which the logged truth leads by one plant step (the logger runs after the step).
    np.testing.assert_allclose(
        log["flexdrake_position_error_mm"],
        1e3 * np.linalg.norm(log["X_WCn_est"][:, :3] - log["X_WCn_true_at_gauges"][:, :3], axis=1),
    )
    moving = (log["t"] > 0.6) & (log["t"] < 0.95)
    lead = np.linalg.norm(log["X_WCn_true"][moving, :3] - log["X_WCn_true_at_gauges"][moving, :3], axis=1)
    assert np.all(lead > 0.0)  # the sampled truth is another instant's: the tip moves between the two


def _chromium_or_skip():
    tool = screenshot_tool()
    if tool.chromium() is None:
        pytest.skip("Chromium is not installed (Debian package `chromium`); cannot render recording.html")
    return tool


@pytest.fixture(scope="module")
def static_load_recording(tmp_path_factory) -> tuple[Path, dict, dict[str, np.ndarray]]:
    """A short static_load run with its recording: the 2.273 kg weight hung from 0.05 s (on in 0.1 s), 0.4 s."""
    tmp = tmp_path_factory.mktemp("static_load_recording")
    scenarios = tmp / "quick.yaml"
    scenarios.write_text(
        "quick:\n"
        "  simulation_duration: 0.4\n"
        "  loads: [{mass: 2.273, start: 0.05, end: 0.4, ramp: 0.1}]\n"
        "  extra: {settle_time: 0.1, tare_time: 0.05}\n"
    )
    return _run(static_load, tmp / "out", "--scenario", str(scenarios), "--scenario-name", "quick")


def test_static_load_recording_shows_the_scene_in_chromium(static_load_recording, tmp_path: Path) -> None:
    """Headless Chromium renders the recording at t = 0.35 s (the weight on) where the camera looks: the arm, the
    estimated-shape ghost along the link, the force arrow down from the tip and the hanging weight, each in its own
    colour where its geometry projects (not only a page that is not blank)."""
    tool = _chromium_or_skip()
    folder, summary, log = static_load_recording
    html = folder / "recording.html"
    assert html.stat().st_size > 1_000_000  # StaticHtml inlines Meshcat's JavaScript: it opens offline
    size = (800, 500)
    shot = tool.screenshot_recording(html, tmp_path / "shot.png", time=0.35, size=size, hud=False)
    image = matplotlib.image.imread(shot)[..., :3]
    assert image.shape == (size[1], size[0], 3)
    recording = summary["run"]["scenario"]["recording"]  # the camera, as the run used it

    def at(p_W: np.ndarray) -> np.ndarray:
        return project(p_W, recording["camera_position"], recording["camera_target"], size)

    k = int(np.searchsorted(log["t"], 0.35))
    p_tip = log["X_WCn_true"][k, :3]
    p_base = log["X_WC0"][k, :3]
    _, R_WCn = poses_from_log(log["X_WCn_true"][k : k + 1])
    f_W = log["F_Cno_W_est"][k, 3:]
    weight = p_tip + R_WCn[0] @ paper.p_CnoB_Cn - np.array([0.0, 0.0, 0.12 + 0.04])  # below the cord
    checks = [
        ("the arm (blue) at the flange", arm_blue, p_base, 40, 100),
        ("the ghost (magenta) along the link", ghost_magenta, 0.5 * (p_base + p_tip), 25, 40),
        ("the force arrow (red) down from the tip", arrow_red, p_tip + 0.5 * recording["force_scale"] * f_W, 25, 20),
        ("the hanging weight (teal)", weight_teal, weight, 25, 20),
    ]
    for what, colour, p_W, radius, minimum in checks:
        found = count_near(colour(image), at(p_W), radius)
        assert found >= minimum, f"{what}: {found} pixels near {at(p_W).round()} (expected >= {minimum})"
    assert f_W[2] < -10.0  # the arrow points down: the weight's pull (22 N once on)


def test_recording_panel_reads_the_run_at_the_opened_instant(static_load_recording) -> None:
    """`recording.html?t=0.35` opens paused at 0.35 s, and the panel shows that instant's numbers from the log."""
    tool = _chromium_or_skip()
    folder, _, log = static_load_recording
    dom = tool.recording_dom(folder / "recording.html", time=0.35)
    assert 'data-flexdrake-ready="1"' in dom  # the hook found the animation
    now = re.search(r'id="flexdrake-now">([^<]*)<', dom).group(1)
    assert now.startswith("t = 0.35 s") and "hanging 2.273 kg" in now, now
    values = [float(v) for v in re.findall(r'id="flexdrake-readout-\d">([-0-9.]+)<', dom)]
    # The panel holds each number at the recording's frames (32 per s) and interpolates between them.
    t, frames = log["t"], np.arange(0.0, 0.4 + 1e-9, 1.0 / 32.0)
    series = [log["load_mass"][:, 0], log["F_Cno_W_est"][:, 5], -9.81 * log["load_mass"][:, 0]]
    expected = [np.interp(0.35, frames, np.interp(frames, t, x)) for x in series]
    np.testing.assert_allclose(values, expected, atol=0.006)  # shown with 2-3 decimals
