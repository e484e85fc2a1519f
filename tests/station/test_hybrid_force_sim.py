"""The main simulation (sims/hybrid_force.py): a smoke run of the embedded scenario, and atomic outputs."""

import json
import re

import matplotlib.image
import numpy as np
import pytest
from pydrake.systems.framework import DiagramBuilder

import flexdrake.station.hybrid_force_run as sim_common
from flexdrake.station import hybrid_force_run
from flexdrake.station.flexible_arm_station import probe_contact_truth
from flexdrake.station.run_support import SimulationDiverged, truth_log_ports
from flexdrake.station.scenario import load_scenario
from tests.station.meshcat_recording import (
    animation_tracks,
    arm_blue,
    arrow_red,
    contact_yellow,
    count_near,
    ghost_magenta,
    project,
    screenshot_tool,
)
from tests.station.sim_scripts import SCENARIOS, load_sim

hybrid_force = load_sim("hybrid_force")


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
    # The recording animates the arm, the simulated link, the estimated-shape ghost and the force arrow: every
    # one has a track with a key per published frame (0.3 s at 32 fps: 9 or 10 frames). An empty Meshcat's page
    # would have none of these tracks.
    html = (folder / "recording.html").read_text()
    tracks = animation_tracks(html)
    for path, track in (
        ("/drake/illustration/ur5e/forearm_link", ".quaternion"),
        ("/drake/illustration/flexible_link/segment_4", ".position"),
        ("/drake/flexdrake_estimate/shape/segment_10", ".position"),
        ("/drake/flexdrake_estimate/force/shaft", ".scale"),
        ("/drake/contact_points/point_0", ".visible"),
    ):
        assert len(tracks[path][track]) >= 9, path
    assert not any(key["value"] for key in tracks["/drake/contact_points/point_0"][".visible"])  # no contact yet
    # The panels and the ?t= hook are in the page; Drake's contact-force arrows are not drawn by default.
    assert 'id="flexdrake-hud"' in html and 'params.get("t")' in html and "/drake/contact_forces" not in tracks
    assert "outputs:" in capsys.readouterr().out
    # What ran: the scenario as run (it loads back to the same scenario), the seed, versions, date, cores, time.
    record = summary["run"]
    assert record["seed"] == 7 and record["cores"] >= 1 and record["wall_time_s"] > 0
    assert set(record["versions"]) >= {"flexdrake", "drake", "numpy", "python"}
    assert re.fullmatch(r"\d{4}-\d\d-\d\dT\d\d:\d\d:\d\d\+00:00", record["date"])
    rerun = load_scenario(data=record["scenario_yaml"])
    assert rerun.name == "hybrid_force" and rerun.simulation_duration == 0.3
    assert [p.name for p in rerun.schedule.phases] == [p["name"] for p in summary["phases"]]
    assert record["scenario"]["recording"]["camera_target"] == [-1.2, 0.0, 0.35]
    # Results carry 4 significant digits (the scenario is kept exact).
    for value in _floats(summary["runs"]):
        assert value == float(f"{value:.4g}"), value


def _floats(x):
    if isinstance(x, dict):
        for v in x.values():
            yield from _floats(v)
    elif isinstance(x, list):
        for v in x:
            yield from _floats(v)
    elif isinstance(x, float):
        yield x


def test_a_failed_run_leaves_the_previous_result(tmp_path, monkeypatch, capsys):
    assert hybrid_force.main(["--duration", "0.05", "--output-folder", str(tmp_path), "--quiet", "--no-recording"]) == 0
    folder = tmp_path / "hybrid_force"
    before = (folder / "summary.json").read_text()

    def broken(*args, **kwargs):
        raise SimulationDiverged("hybrid_force/flexdrake: the state is not finite at t = 0.010 s")

    monkeypatch.setattr(sim_common, "simulate", broken)
    code = hybrid_force.main(["--duration", "0.05", "--output-folder", str(tmp_path), "--quiet", "--no-recording"])
    assert code == 1 and "error: hybrid_force/flexdrake: the state is not finite" in capsys.readouterr().err
    assert (folder / "summary.json").read_text() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["hybrid_force"]  # no half-written temporary folder


@pytest.mark.parametrize("name", ["hybrid_force_noisy", "hybrid_force_dead_gauge"])
def test_shipped_scenarios_smoke(tmp_path, name):
    scenarios = str(SCENARIOS)
    argv = ["--scenario", scenarios, "--scenario-name", name, "--duration", "0.1"]
    assert hybrid_force.main([*argv, "--output-folder", str(tmp_path), "--quiet", "--no-recording"]) == 0
    summary = json.loads((tmp_path / name / "summary.json").read_text())
    assert summary["scenario"] == name and summary["duration_s"] == 0.1
    log = np.load(tmp_path / name / "log_flexdrake.npz")
    assert np.all(np.isfinite(log["X_WCn_est"])) and np.all(log["valid"] == 1.0)
    if name == "hybrid_force_noisy":
        # The scenario's 3 µε white noise is on the logged readings: sample-to-sample differences of a slowly
        # varying strain have std √2·σ (the 0.1 s of settling moves the link by far less per 4 ms sample).
        # 25 samples × 12 channels estimate a std to ~4 %; ±15 % separates 3 µε from the default's 1 µε.
        assert np.diff(log["strains"], axis=0).std() / np.sqrt(2) == pytest.approx(3e-6, rel=0.15)


def test_dead_gauge_is_survived(tmp_path):
    """A bridge that dies mid-slide: the estimate stays valid (re-fit on three stations) and contact holds."""
    scenarios = str(SCENARIOS)
    argv = ["--scenario", scenarios, "--scenario-name", "hybrid_force_dead_gauge", "--output-folder", str(tmp_path)]
    # Only the part around the fault: settle + approach + press + 3 s of slide, flexdrake only.
    assert hybrid_force.main([*argv, "--duration", "8.0", "--quiet", "--no-recording", "--no-baseline"]) == 0
    log = np.load(tmp_path / "hybrid_force_dead_gauge" / "log_flexdrake.npz")
    t, normal = log["t"], log["contact_force_W"][:, 2]
    # The fault reached the estimator as hardware would deliver it: channel 4 reads NaN from 7.0 s, not before.
    assert np.all(np.isnan(log["strains"][t > 7.01, 4])) and np.all(np.isfinite(log["strains"][t < 6.99]))
    after = t > 7.1
    assert np.all(log["valid"][after] == 1.0)
    # With three stations the force estimate is noisier but unbiased: within 0.5 N of the 10 N setpoint.
    assert np.abs(normal[after] - 10.0).max() < 0.5
    # The run includes 4 s of slide: the headline metrics are computed, and meet the targets (0.3 N, 2 mm).
    summary = json.loads((tmp_path / "hybrid_force_dead_gauge" / "summary.json").read_text())
    run = summary["runs"]["flexdrake"]
    assert run["slide_samples"] > 900  # 4 s of slide at 4 ms
    assert run["slide_normal_force_rms_error_N"] < 0.3 and run["slide_tangential_rms_error_mm"] < 2.0
    assert run["contact_losses"] == 0
    # The force settles on the commanded (ramped) setpoint within a few control periods of reaching it.
    assert 0.0 <= run["force_settling_time_s"] < 0.2
    assert run["slide_estimated_vs_true_force_rms_N"] < 0.3


@pytest.mark.parametrize(
    ("entry", "message"),
    [
        ("extra: {force_setpiont: 12.0}", r"extra has unknown key\(s\) \['force_setpiont'\]"),
        ("link: {probe_radius: null}", r"link.probe_radius=None; the contact task needs the probe"),
        (
            "table: {enabled: true, X_WT: {translation: [-1.8, 0, 0.41], rotation: !Rpy {deg: [5, 0, 0]}}}",
            r"table.X_WT.rotation \(rpy \[5.0, 0.0, 0.0\] deg\) is not level",
        ),
        ("table: {X_WT: {translation: [-1.8, 0.41]}}", r"table.X_WT.translation=\[-1.8, 0.41\]; expected 3 numbers"),
        ("table: {X_WT: {translation: [.nan, 0, 0.41]}}", r"table.X_WT=.*expected a finite translation"),
        ("visualization: {publish_period: 0}", r"visualization.publish_period=0.0; expected a finite positive number"),
        ("simulation_duration: -3", r"simulation_duration=-3.0; expected a finite non-negative number"),
        ("estimator: {selfweight: tare, inertia: none}", r"estimator.selfweight='tare' needs unloaded strains"),
        ("estimator: {selfweight: tare}", r"estimator.inertia='imu' needs selfweight='model'"),  # the default's imu
    ],
)
def test_bad_scenarios_are_rejected_before_simulating(tmp_path, capsys, entry, message):
    path = tmp_path / "bad.yaml"
    path.write_text(f"bad:\n  {entry}\n")
    argv = ["--scenario", str(path), "--scenario-name", "bad", "--output-folder", str(tmp_path), "--quiet"]
    assert hybrid_force.main([*argv, "--no-recording", "--duration", "0.01"]) == 2
    err = capsys.readouterr().err.strip()
    assert re.search(message, err) and len(err.splitlines()) == 1, err
    assert not (tmp_path / "bad").exists() and not (tmp_path / "hybrid_force").exists()


def test_a_named_entry_without_a_name_is_called_by_its_key(tmp_path):
    path = tmp_path / "mine.yaml"
    path.write_text("mine:\n  gauges: {white_noise_stddev: [2.0e-6]}\n")
    argv = ["--scenario", str(path), "--scenario-name", "mine", "--output-folder", str(tmp_path), "--quiet"]
    assert hybrid_force.main([*argv, "--no-recording", "--no-baseline", "--duration", "0.02"]) == 0
    assert json.loads((tmp_path / "mine" / "summary.json").read_text())["scenario"] == "mine"
    assert not (tmp_path / "hybrid_force").exists()  # the default's outputs are not overwritten


@pytest.mark.parametrize(
    ("entry", "message"),
    [
        ("estimator: {sample_period: 1.0e-9}", r"estimator.sample_period=1e-09; expected a whole multiple of"),
        ("estimator: {sample_period: 0.0015}", r"estimator.sample_period=0.0015; expected a whole multiple"),
        ("control_period: 1.0e+9", r"control_period=1000000000.0; expected at most the run's duration"),
        ("visualization: {publish_period: 1.0e-9}", r"publish_period=1e-09; expected a frame period of at least"),
        ("link: {num_segments: 5000}", r"link.num_segments=5000; expected a whole number in \[2, 100\]"),
        ("plant_config: {time_step: 0.0}", r"plant_config.time_step=0.0; expected a discrete step"),
        ("random_seed: abc", r"random_seed='abc'; expected a whole number"),
        ("link: {num_segments: 2.5}", r"link.num_segments=2.5; expected a whole number"),
        ("link: {node_joint: gimbal}", r"link.node_joint='gimbal'; expected one of 'ball', 'revolute'"),
        ("link: {bogus: 1}", r"unknown key 'link.bogus'; expected one of \['X_FC0'"),
        ("arm: {q0: [0, a]}", r"arm.q0=\[0, 'a'\]; expected a list of numbers"),
        ("name: '.'", r"name='.'"),
        ("name: '../elsewhere'", r"name='../elsewhere'"),
    ],
)
def test_scenario_bounds_are_one_line_errors_before_anything_runs(tmp_path, capsys, entry, message):
    path = tmp_path / "bad.yaml"
    path.write_text(f"bad:\n  {entry}\n")
    code = hybrid_force.main(["--scenario", str(path), "--scenario-name", "bad", "--output-folder", str(tmp_path)])
    err = capsys.readouterr().err.strip()
    assert code == 2 and re.search(message, err), err
    assert len(err.splitlines()) == 1 and "Traceback" not in err
    assert not any(tmp_path.glob("*/")) and not (tmp_path / "hybrid_force").exists()  # nothing written


def test_a_wrong_q0_length_names_the_key(tmp_path, capsys):
    path = tmp_path / "bad.yaml"
    path.write_text("bad:\n  arm: {q0: [0, 1, 2], initial_flange_pose: null}\n")
    code = hybrid_force.main(["--scenario", str(path), "--scenario-name", "bad", "--output-folder", str(tmp_path)])
    err = capsys.readouterr().err.strip()
    assert code == 2 and "arm.q0=[0.0, 1.0, 2.0] has 3 values; the arm 'ur5e' has 6 joint positions" in err, err


def test_main_job_recording_shows_the_work_in_chromium(tmp_path):
    """The main job's recording at t = 2.6 s (pressing, the force ramping up through 4.6 N) as headless Chromium
    renders it where the camera looks: the arm, the ghost along the link, the force arrow up from the tip and the
    contact point under it, each in its colour where its geometry projects."""
    tool = screenshot_tool()
    if tool.chromium() is None:
        pytest.skip("Chromium is not installed (Debian package `chromium`); cannot render recording.html")
    argv = ["--duration", "2.7", "--output-folder", str(tmp_path), "--quiet", "--no-baseline"]
    assert hybrid_force.main(argv) == 0
    folder = tmp_path / "hybrid_force"
    summary = json.loads((folder / "summary.json").read_text())
    log = np.load(folder / "log_flexdrake.npz")
    size = (800, 500)
    shot = tool.screenshot_recording(folder / "recording.html", tmp_path / "shot.png", time=2.6, size=size, hud=False)
    image = matplotlib.image.imread(shot)[..., :3]
    recording = summary["run"]["scenario"]["recording"]
    k = int(np.searchsorted(log["t"], 2.6))
    p_tip, f_W = log["X_WCn_true"][k, :3], log["F_Cno_W_est"][k, 3:]
    assert log["in_contact"][k, 0] == 1.0 and f_W[2] > 3.0  # pressing: the arrow is up, ≥ 6 cm long
    p_flange = p_tip + np.array([1.4, 0.0, 0.0])  # the link runs along world −x from the flange

    def at(p_W):
        return project(p_W, recording["camera_position"], recording["camera_target"], size)

    for what, colour, p_W, radius, minimum in (
        ("the arm (blue) at the flange", arm_blue, p_flange, 40, 100),
        ("the ghost (magenta) along the link", ghost_magenta, 0.5 * (p_flange + p_tip), 25, 40),
        ("the force arrow (red) up from the tip", arrow_red, p_tip + 0.5 * recording["force_scale"] * f_W, 20, 15),
        ("the contact point (yellow) under the tip", contact_yellow, p_tip - [0.0, 0.0, 0.01], 20, 5),
    ):
        found = count_near(colour(image), at(p_W), radius)
        assert found >= minimum, f"{what}: {found} pixels near {at(p_W).round()} (expected >= {minimum})"


@pytest.mark.slow
def test_the_run_starts_at_rest_and_lets_go_without_a_spike(tmp_path):
    """The whole schedule, flexdrake only. Before: the link started straight, fell 4 mm and rang (the estimate
    read 2 N at t = 0, swinging ±1 N for 0.3 s), and the lift stepped the commanded wrench by 13 N in one control
    period (true contact force 11.5-13 N for 5 ms)."""
    argv = ["--output-folder", str(tmp_path), "--quiet", "--no-baseline", "--no-recording"]
    assert hybrid_force.main(argv) == 0
    log = np.load(tmp_path / "hybrid_force" / "log_flexdrake.npz")
    summary = json.loads((tmp_path / "hybrid_force" / "summary.json").read_text())
    t, true, estimate = log["t"], log["contact_force_W"][:, 2], log["F_Cno_W_est"][:, 5]
    settle = t < 0.5
    assert np.abs(estimate[settle]).max() < 0.4  # the gauges' noise (1 µε: ~0.06 N RMS), no 2 N swing
    assert np.ptp(log["X_WCn_true"][settle, 2]) < 5e-4  # the tip at rest: not falling 4 mm
    phases = {p["name"]: p for p in summary["phases"]}
    let_go = t >= phases["release"]["start_s"]
    assert true[let_go].max() < 10.3  # no spike above the 10 N setpoint when letting go
    assert summary["runs"]["flexdrake"]["contact_losses"] == 0


def test_the_logged_contact_truth_is_the_contact_force_sensors():
    """The runs log the plant's state and the link's generalized contact forces (C++ ports) and recover the probe's
    contact force after the run (`ProbeContactTruth`): at every instant of the main job's approach, impact and press
    it equals the station's `truth.contact_force_W` (the contact results summed in Python) to round-off, and the
    contact flag agrees. Tolerance: round-off of a least-squares solve for a ~10 N force (measured 8e-12 N over
    130 instants); 1e-9 N is ~100x that and ~1e-10 of the force."""
    from pydrake.systems.analysis import Simulator

    scenario = hybrid_force_run.with_contact_schedule(load_scenario(data=hybrid_force_run.DEFAULT_SCENARIO))
    diagram, _, _control_plant, station = hybrid_force_run.build_controlled_diagram(
        scenario, "flexdrake", truth="systems"
    )
    truth = probe_contact_truth(station)
    assert truth is not None
    simulator = Simulator(diagram)
    plant = station.GetSubsystemByName("plant")
    q_rest, _ = hybrid_force_run.rest_state(scenario)
    plant.SetPositions(plant.GetMyMutableContextFromRoot(simulator.get_mutable_context()), q_rest)
    simulator.Initialize()
    in_contact = 0
    for t in np.arange(1.9, 3.2, 0.01):  # the press starts at ~2 s: approach, impact, pressing
        simulator.AdvanceTo(t)
        context = station.GetMyContextFromRoot(simulator.get_context())
        expected = station.GetOutputPort("truth.contact_force_W").Eval(context)
        flag = station.GetOutputPort("truth.in_contact").Eval(context)[0]
        state = station.GetOutputPort("plant.state").Eval(context)
        generalized = station.GetOutputPort("plant.link_generalized_contact_forces").Eval(context)
        f_W, contact = truth.forces(state[None, : plant.num_positions()], generalized[None, :])
        np.testing.assert_allclose(f_W[0], expected, rtol=0, atol=1e-9)
        assert contact[0, 0] == flag
        in_contact += int(flag)
    assert in_contact > 50  # most of the window pressed on the table


def test_the_runs_station_has_no_contact_sensor_but_logs_its_ports():
    """The runs build the station with `truth="ports"`: no `ContactForceSensor` (a Python leaf at every step), the
    logged plant state and generalized contact forces instead; a station whose link cannot give the force that way
    keeps the sensor (no probe: neither)."""
    scenario = hybrid_force_run.with_contact_schedule(load_scenario(data=hybrid_force_run.DEFAULT_SCENARIO))
    _, loggers, _control_plant, station = hybrid_force_run.build_controlled_diagram(scenario, "flexdrake")
    assert not station.HasOutputPort("truth.contact_force_W") and probe_contact_truth(station) is not None
    assert {"plant_state", "link_generalized_contact_forces"} <= set(loggers.layout)
    assert "contact_force_W" not in loggers.layout


def test_the_truth_from_logged_ports_is_the_truth_systems():
    """The runs (`truth="ports"`) log the plant's state and its state held at the gauge instants (C++ ports) and
    compute the true poses after the run (`run_support.truth_from_logs`): over the main job's start, approach and
    impact, every logged row equals that of a run whose station computes them as systems (the pose sampled by the
    truth's own update at the gauge instants, the contact sensor), the row of the initial instant included. The two
    runs are the same simulation (the truth systems read, never write), and the poses come from the same compiled
    pose pass on the same state: bit for bit. The contact force: round-off of its least-squares solve (1e-9 N, see
    the test above)."""
    from pydrake.systems.analysis import Simulator

    from flexdrake.station.run_support import TRUTH_POSES, collect_logs, truth_from_logs

    scenario = hybrid_force_run.with_contact_schedule(load_scenario(data=hybrid_force_run.DEFAULT_SCENARIO))
    q_rest, _ = hybrid_force_run.rest_state(scenario)
    logs = {}
    for truth in ("ports", "systems"):
        diagram, loggers, _control_plant, station = hybrid_force_run.build_controlled_diagram(
            scenario, "flexdrake", truth=truth
        )
        assert station.HasOutputPort("truth.plant_state_at_gauges") == (truth == "ports")
        assert station.HasOutputPort("truth.X_WCn_at_gauges_vector") == (truth == "systems")
        logged = set(loggers.layout)  # what each run logs: C++ ports only with "ports"
        assert {"plant_state", "plant_state_at_gauges"} <= logged if truth == "ports" else "plant_state" in logged
        assert ("X_WCn_true_at_gauges" in logged) == (truth == "systems") and "X_WCn_true" not in logged
        assert ("contact_force_W" in logged) == (truth == "systems")
        simulator = Simulator(diagram)
        plant = station.GetSubsystemByName("plant")
        plant.SetPositions(plant.GetMyMutableContextFromRoot(simulator.get_mutable_context()), q_rest)
        simulator.Initialize()
        simulator.AdvanceTo(2.3)  # the press starts at ~2 s: rest, approach, impact
        diagram.ForcedPublish(simulator.get_context())  # one row more, of the context as it stands now
        logs[truth] = truth_from_logs(station, collect_logs(loggers, simulator.get_context()))
        assert logs[truth]["t"][-1] == 2.3
        # No pose truth as a system with "ports" (nothing reads it during the run); with "systems", the last
        # row's pose, from the logged state, is the station's own truth port in the same context.
        assert station.HasSubsystemNamed("truth_endpoint") == (truth == "systems")
        if truth == "systems":
            context = station.GetMyContextFromRoot(simulator.get_context())
            np.testing.assert_array_equal(
                logs[truth]["X_WCn_true"][-1], station.GetOutputPort("truth.X_WCn_vector").Eval(context)
            )
    ports, systems = logs["ports"], logs["systems"]
    assert set(ports) == set(systems)
    for name in TRUTH_POSES:
        np.testing.assert_array_equal(ports[name], systems[name], err_msg=name)
    moved = np.linalg.norm(ports["X_WCn_true"][-1, :3] - ports["X_WCn_true"][0, :3])
    assert moved > 0.01  # the tip moved: the gauge instants' truth lags a moving pose, not a resting one
    assert not np.array_equal(ports["X_WCn_true_at_gauges"], ports["X_WCn_true"])
    np.testing.assert_allclose(ports["contact_force_W"], systems["contact_force_W"], rtol=0, atol=1e-9)
    np.testing.assert_array_equal(ports["in_contact"], systems["in_contact"])
    assert ports["in_contact"].any()


def test_a_baseline_run_logs_no_truth_of_gauge_instants():
    """The baseline's estimates are computed on demand: scored against the truth read at the log instants, its run
    logs no truth of flexdrake's gauge instants, with or without flexdrake's sensing built beside it (a recorded
    baseline run builds both); a station without flexdrake's sensing has no held state at all."""
    from flexdrake.station.flexible_arm_station import MakeFlexibleArmStation

    scenario = hybrid_force_run.with_contact_schedule(load_scenario(data=hybrid_force_run.DEFAULT_SCENARIO))
    _, loggers, _control_plant, station = hybrid_force_run.build_controlled_diagram(scenario, "baseline")
    assert not station.HasOutputPort("truth.plant_state_at_gauges")
    assert not {"plant_state_at_gauges", "X_WCn_true_at_gauges"} & set(loggers.layout)
    assert "plant_state" in loggers.layout  # X_WCn_true from it after the run
    both = MakeFlexibleArmStation(scenario, estimates="both", truth="ports")
    assert both.HasOutputPort("truth.plant_state_at_gauges")  # built, and a baseline run does not log it:
    builder = DiagramBuilder()
    station = builder.AddSystem(both)
    ports = truth_log_ports(builder, station, scenario, at_gauges=False, contact=True)
    assert set(ports) == {"plant_state", "link_generalized_contact_forces"}
    with pytest.raises(ValueError, match=r"truth='sensor'; expected one of \('systems', 'ports'\)"):
        MakeFlexibleArmStation(scenario, truth="sensor")
