"""The test bench: the suite files, the metrics, the scoring, the controller protocol and `flexdrake suite`."""

import json
import textwrap
from pathlib import Path

import numpy as np
import pytest
from pydrake.geometry import SceneGraphInspector
from pydrake.math import RigidTransform
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
from pydrake.systems.framework import DiagramBuilder

from flexdrake.control.controller_factory import load_controller_factory
from flexdrake.control.task_schedule import TaskPhase, TaskSchedule
from flexdrake.sim.models import AddContactSurface
from flexdrake.station import hybrid_force_run
from flexdrake.station.contact_tasks import contact_height, contact_metrics, surface_normal
from flexdrake.station.scenario import load_scenario
from flexdrake.station.suite import SuiteEntry, check_suite_target, load_suite, score, scorecard_markdown

SUITE_NAMES = ["a_slide", "b_touchdown", "c_ramp_step", "d1_incline", "d2_cylinder", "e_axial_slide", "f_compliant",
               "g_pivot", "h1_dead_and_dropout", "h2_stuck", "h3_saturated", "i_noisy_gauges"]  # fmt: skip


def test_the_shipped_suite_loads_and_schedules_every_scenario():
    entries = load_suite()
    assert [e.name for e in entries] == SUITE_NAMES
    for entry in entries:
        assert entry.thresholds and entry.description
        scenario = load_scenario(data=entry.scenario_yaml)
        assert scenario.schedule.phases, entry.name
        assert scenario.duration <= 15.0, f"{entry.name}: the suite must stay within its 10-minute budget"


def _entry_file(tmp_path, body: str):
    path = tmp_path / "x_test.yaml"
    path.write_text(textwrap.dedent(body))
    return path


@pytest.mark.parametrize(
    ("body", "message"),
    [
        ("task: slide\nthresholds: {force_rms_error_N: {max: 1}}\n", r"keys \['task', 'thresholds'\]; expected task"),
        ("task: dance\nthresholds: {a: {max: 1}}\nscenario: {name: x}\n", r"task='dance'; expected one of"),
        ("task: slide\nthresholds: {a: {below: 1}}\nscenario: {name: x}\n", r"thresholds.a=\{'below': 1\}; expected"),
        ("task: slide\nthresholds: {a: {max: .nan}}\nscenario: {name: x}\n", r"thresholds.a=\{'max': nan\}"),
        ("task: touchdown\nthresholds: {bounces: {max: 1}}\nscenario: {name: x, extra: {slide_speed: 0.1}}\n",
         r"scenario.extra has unknown key\(s\) \['slide_speed'\]; task 'touchdown' reads"),
        ("task: slide\nthresholds: {bounces: {max: 1}}\nscenario: {name: x, table: {shape: cylinder}}\n",
         r"table.shape='cylinder' is curved and contour.enabled=False"),
        ("task: slide\nthresholds: {force_rms_err_N: {max: 1}}\nscenario: {name: x}\n",
         r"thresholds names unknown metric\(s\) \['force_rms_err_N'\]; expected some of"),
        ("task: slide\nthresholds: {bounces: {max: 1}}\nlimits: {bounces: why}\nscenario: {name: x}\n",
         r"\['bounces'\] are both scored \(thresholds\) and not \(limits\)"),
        ("task: slide\nthresholds: {bounces: {max: 1}}\nscenario: {name: x, extra: {slide_speed: 0}}\n",
         r"extra.slide_speed=0.0; expected a positive number"),
        ("task: slide\nthresholds: {bounces: {max: 1}}\nscenario: {name: x, schedule: {phases: [{name: p}]}}\n",
         r"scenario.schedule.phases is given; a suite scenario's schedule is its task's"),
    ],
)  # fmt: skip
def test_bad_suite_files_are_rejected_with_one_line(tmp_path, body, message):
    with pytest.raises(ValueError, match=message) as info:
        SuiteEntry.load(_entry_file(tmp_path, body))
    assert "\n" not in str(info.value)


def test_two_scenarios_may_not_share_a_name(tmp_path):
    for stem in ("one", "two"):
        (tmp_path / f"{stem}.yaml").write_text("task: slide\nthresholds: {bounces: {max: 0}}\nscenario: {name: same}\n")
    with pytest.raises(ValueError, match=r"scenario name 'same' in both .*one.yaml.* and .*two.yaml"):
        load_suite(directory=tmp_path)


def test_scoring_checks_every_bound_and_fails_a_missing_value():
    entry = SuiteEntry(name="x", description="", task="slide", source="", scenario_yaml="", limits={},
                       thresholds={"a": {"max": 1.0}, "b": {"min": 2.0}, "c": {"max": 0}})  # fmt: skip
    assert score(entry, {"a": 1.0, "b": 2.0, "c": 0})["pass"]
    result = score(entry, {"a": 1.5, "b": 2.0, "c": None})
    assert not result["pass"] and result["failed"] == ["a", "c"]
    card = {"passed": 0, "controller": "m:f", "sensing": "flexdrake", "wall_time_s": 1.0,
            "engine": {"engine": "ray", "engine_version": "2", "workers": 2}, "scenarios": {"x": result}}  # fmt: skip
    text = scorecard_markdown(card, [entry])
    assert "| x | **FAIL** | a: 1.5 (≤ 1) **✗**" in text


def test_the_output_folder_is_replaced_only_if_it_is_a_previous_suite_result(tmp_path):
    check_suite_target(tmp_path / "new")
    (tmp_path / "mine").mkdir()
    (tmp_path / "mine" / "thesis.tex").write_text("x")
    with pytest.raises(ValueError, match=r"holds files and no scorecard.json, so it is not a previous result"):
        check_suite_target(tmp_path / "mine")
    assert (tmp_path / "mine" / "thesis.tex").read_text() == "x"
    (tmp_path / "old").mkdir()
    (tmp_path / "old" / "scorecard.json").write_text("{}")
    check_suite_target(tmp_path / "old")
    with pytest.raises(ValueError, match=r"is the working folder or one of its parents"):
        check_suite_target(Path.cwd())


def test_a_sweep_never_replaces_a_folder_it_did_not_write(tmp_path, capsys):
    """`flexdrake sweep -o DIR` on a folder of the user's: refused before any run, in one line; the folder intact."""
    from flexdrake.station.cli import main

    sweep = tmp_path / "s.yaml"
    sweep.write_text("simulation: hybrid_force\nduration: 0.01\nseeds: [1]\nbaseline: false\n")
    mine = tmp_path / "Documents"
    mine.mkdir()
    (mine / "thesis.tex").write_text("x")
    assert main(["sweep", str(sweep), "-o", str(mine), "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert "holds files and no sweep.json, so it is not a previous result" in err and len(err.splitlines()) == 1
    assert [p.name for p in mine.iterdir()] == ["thesis.tex"] and (mine / "thesis.tex").read_text() == "x"


def _scenario(table: str):
    return load_scenario(data=hybrid_force_run.DEFAULT_SCENARIO + table)


@pytest.mark.parametrize(
    "table",
    [
        "table: {enabled: true, X_WT: {translation: [-1.8, -0.133, 0.41], rotation: !Rpy {deg: [10, 0, 0]}}}\n"
        "contour: {enabled: true}\n",
        "table: {enabled: true, shape: cylinder, cylinder_radius: 0.3, X_WT: {translation: [-1.8, -0.2, 0.41]}}\n"
        "contour: {enabled: true}\n",
    ],
)
def test_contact_height_and_normal_agree_with_drakes_geometry(table):
    """Independent truth: SceneGraph's signed distance between the probe sphere and the surface built by
    AddContactSurface. The probe's centre at contact_height touches (distance 0 to 1e-9: the analytic geometry is
    exact; Drake's sphere–box/cylinder distance is exact to round-off), and the normal is the distance's gradient."""
    from pydrake.geometry import Sphere

    scenario = _scenario(table)
    r = scenario.link.probe_radius
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, 0.0)
    AddContactSurface(plant, X_WS=scenario.table.X_WT.GetDeterministicValue(), shape=scenario.table.shape,
                      radius=scenario.table.cylinder_radius)  # fmt: skip
    probe = plant.AddRigidBody("probe")
    from pydrake.multibody.plant import CoulombFriction

    plant.RegisterCollisionGeometry(probe, RigidTransform(), Sphere(r), "probe", CoulombFriction(0.5, 0.5))
    plant.Finalize()
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    plant_context = plant.GetMyMutableContextFromRoot(context)
    for x, y in [(-1.87, -0.133), (-1.80, -0.05), (-1.95, -0.25)]:
        z = contact_height(scenario, x, y)
        plant.SetFreeBodyPose(plant_context, probe, RigidTransform([x, y, z]))
        query = scene_graph.get_query_output_port().Eval(scene_graph.GetMyContextFromRoot(context))
        (pair,) = query.ComputeSignedDistancePairwiseClosestPoints(max_distance=0.1)
        assert abs(pair.distance) < 1e-9
        n = surface_normal(scenario, np.array([x, y, z]))
        inspector: SceneGraphInspector = query.inspector()
        sign = 1.0 if inspector.GetName(pair.id_B) == "probe" else -1.0  # nhat_BA_W points from B to A
        np.testing.assert_allclose(-sign * pair.nhat_BA_W, n, atol=1e-9)


def _synthetic_log(scenario, t, normal, estimate, contact, commanded):
    """A log of the station's layout: a level table, the tip on the desired path."""
    k = t.size
    X = np.zeros((k, 12))
    X[:, :3] = [-1.87, -0.133, 0.42]
    return {
        "t": t,
        "X_WCn_true": X,
        "X_WT_desired": X.copy(),
        "contact_force_W": np.column_stack([np.zeros(k), np.zeros(k), normal]),
        "F_Cno_W_est": np.column_stack([np.zeros((k, 5)), estimate]),
        "F_desired_T": np.column_stack([np.zeros((k, 5)), -commanded]),
        "in_contact": contact[:, None].astype(float),
        "valid": np.ones((k, 1)),
        "actuation": np.zeros((k, 6)),
    }


def test_contact_metrics_on_a_known_log():
    """Hand-made signals with known answers: contact at 1.0 s, an impact of 14 N for 50 ms, a 20 ms bounce and a
    4 ms rebound, then 10 N
    with a 0.1 N square wave (RMS 0.1) against a 10 N command, the estimate 0.2 N high; release at 3.0 s."""
    scenario = _scenario("")
    scenario.schedule = TaskSchedule(phases=[TaskPhase(name="press", duration=3.0),
                                             TaskPhase(name="release", duration=1.0)])  # fmt: skip
    t = np.arange(0.0, 4.0, 0.004)
    contact = (t >= 1.0) & ~((t >= 1.1) & (t < 1.12)) & ~((t >= 1.3) & (t < 1.304))  # a bounce, a rebound
    normal = np.where(contact, 10.0 + 0.1 * np.sign(np.sin(2 * np.pi * 5 * t)), 0.0)
    normal[(t >= 1.0) & (t < 1.05)] = 14.0
    estimate = normal + 0.2
    estimate[t < 1.0] = 0.3  # a phantom before contact
    m = contact_metrics(scenario, _synthetic_log(scenario, t, normal, estimate, contact, np.full(t.size, 10.0)),
                        effort_limits=np.ones(6))  # fmt: skip
    assert m["first_contact_time_s"] == pytest.approx(1.0)
    assert m["impact_peak_N"] == pytest.approx(14.0)
    assert m["impact_overshoot_N"] == pytest.approx(4.0)
    assert m["bounces"] == 1 and m["contact_losses"] == 1  # the 20 ms separation
    assert m["impact_rebounds"] == 1  # the 4 ms one: shorter than REBOUND_TIME
    assert m["force_rms_error_N"] == pytest.approx(0.1, rel=1e-6)  # steady: 1.5 s to 3.0 s
    assert m["estimate_vs_true_rms_N"] == pytest.approx(0.2, rel=1e-9)
    assert m["precontact_phantom_max_N"] == pytest.approx(0.3)
    assert m["tangential_rms_error_mm"] == 0.0
    assert m["effort_saturation_fraction"] == 0.0


def test_load_controller_factory_errors():
    with pytest.raises(ValueError, match=r"--controller='nocolon'; expected MODULE:FACTORY"):
        load_controller_factory("nocolon")
    with pytest.raises(ValueError, match=r"cannot import module 'no_such_module_x'"):
        load_controller_factory("no_such_module_x:f")
    with pytest.raises(ValueError, match=r"module 'json' has no attribute 'nope'"):
        load_controller_factory("json:nope")
    assert load_controller_factory("json:dumps") is json.dumps


_MY_CONTROLLERS = '''
"""Controllers written by a user, for the factory protocol (flexdrake.control.controller_factory)."""
import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem


class JointHold(LeafSystem):
    """Holds the arm where it starts (joint PD + gravity from the control plant); ignores the task."""

    def __init__(self, setup):
        super().__init__()
        self._plant = setup.control_plant
        self._context = self._plant.CreateDefaultContext()
        self._nv = self._plant.num_velocities()
        self._q0 = None
        self._state = self.DeclareVectorInputPort("arm_state", 2 * self._nv)
        self.DeclareVectorOutputPort("actuation", self._nv, self._calc)

    def _calc(self, context, out):
        x = self._state.Eval(context)
        q, v = x[: self._nv], x[self._nv :]
        if self._q0 is None:
            self._q0 = q.copy()
        self._plant.SetPositions(self._context, q)
        gravity = -self._plant.CalcGravityGeneralizedForces(self._context)
        out.SetFromVector(gravity + 3000.0 * (self._q0 - q) - 60.0 * v)  # stiff: the link droops < 5 mm


def make_hold(setup):
    return JointHold(setup)


class Cheater(JointHold):
    def __init__(self, setup):
        super().__init__(setup)
        self.DeclareVectorInputPort("contact_force_W", 3)


def make_cheater(setup):
    return Cheater(setup)
'''


def test_a_controller_may_not_read_the_truth(tmp_path, monkeypatch):
    """The protocol offers the sensing, the arm state and the schedule by name, never `truth.*`: an input port
    outside it is an error naming it, when the diagram is built."""
    (tmp_path / "my_controllers.py").write_text(_MY_CONTROLLERS)
    monkeypatch.syspath_prepend(str(tmp_path))
    factory = load_controller_factory("my_controllers:make_cheater")
    scenario = hybrid_force_run.with_contact_schedule(load_scenario(data=hybrid_force_run.DEFAULT_SCENARIO))
    with pytest.raises(ValueError, match=r"input port 'contact_force_W' is not offered to controllers with sensing"):
        hybrid_force_run.build_controlled_diagram(scenario, "flexdrake", controller_factory=factory)


def _suite_cli(*args: str, cwd, pythonpath=None):
    import os
    import subprocess
    import sys

    env = dict(os.environ, MPLBACKEND="Agg")
    if pythonpath:
        env["PYTHONPATH"] = os.pathsep.join([str(pythonpath), env.get("PYTHONPATH", "")])
    return subprocess.run(
        [sys.executable, "-m", "flexdrake.station.cli", "suite", *args], cwd=cwd, env=env, capture_output=True,
        text=True, timeout=900,
    )  # fmt: skip


@pytest.mark.slow
def test_the_suite_runs_the_reference_controller_on_ray(tmp_path):
    """`flexdrake suite` on a local Ray with 2 workers: two scenarios, both passed by the shipped controller; the
    scorecard (json and markdown) and each scenario's outputs (summary, plots, recording) are written."""
    out = tmp_path / "suite"
    done = _suite_cli("--scenarios", "a_slide,b_touchdown", "-o", str(out), "--workers", "2", "--quiet", cwd=tmp_path)
    assert done.returncode == 0, done.stdout + done.stderr
    card = json.loads((out / "scorecard.json").read_text())
    assert set(card["scenarios"]) == {"a_slide", "b_touchdown"}
    assert all(r["pass"] for r in card["scenarios"].values())
    assert card["engine"]["engine"] == "ray" and card["engine"]["workers"] == 2
    assert "# flexdrake suite: 2/2 passed" in (out / "scorecard.md").read_text()
    for name in ("a_slide", "b_touchdown"):
        for f in ("summary.json", "force.png", "tracking.png", "recording.html", "log_flexdrake.npz"):
            assert (out / name / f).is_file(), f"{name}/{f}"
    assert "a_slide" in done.stdout and "2/2 passed" in done.stdout


@pytest.mark.slow
def test_the_suite_runs_a_users_controller_with_the_baseline_sensing(tmp_path):
    """A controller written here (it only holds the arm: it never touches the table), through the command line with
    --controller and --sensing baseline: the scenario fails with its metrics recorded, the exit status says so."""
    (tmp_path / "my_controllers.py").write_text(_MY_CONTROLLERS)
    out = tmp_path / "suite"
    done = _suite_cli("--controller", "my_controllers:make_hold", "--sensing", "baseline", "--scenarios", "a_slide",
                      "-o", str(out), "--workers", "1", "--no-recording", "--quiet", cwd=tmp_path,
                      pythonpath=tmp_path)  # fmt: skip
    assert done.returncode == 1, done.stdout + done.stderr
    card = json.loads((out / "scorecard.json").read_text())
    result = card["scenarios"]["a_slide"]
    assert card["controller"] == "my_controllers:make_hold" and card["sensing"] == "baseline"
    assert not result["pass"] and "error" not in result
    assert result["first_contact_time_s"] is None and "force_rms_error_N" in result["failed"]
    assert not (out / "a_slide" / "recording.html").exists()


def test_the_reference_controller_puts_a_contour_follower_in_front_when_asked():
    """contour.enabled: a Diagram whose inputs are the protocol's names (the follower reads the sensing and the arm
    state as the controller does); without it, the bare controller."""
    from flexdrake.control.controller_factory import make_reference_controller
    from flexdrake.station.flexible_arm_station import MakeControlPlant

    scenario = load_scenario(data=hybrid_force_run.DEFAULT_SCENARIO + "contour: {enabled: true}\n")
    plant = MakeControlPlant(scenario)
    controller = make_reference_controller(hybrid_force_run.controller_setup(scenario, plant))
    names = {controller.get_input_port(k).get_name() for k in range(controller.num_input_ports())}
    assert names == {"X_WT_desired", "V_WT_desired", "F_desired_T", "force_selection", "X_WCn", "F_Cno_W", "valid",
                     "arm_state", "J_WCn", "X_WCn_vector", "F_Cno_W_vector", "J_WCn_vector"}  # fmt: skip
    assert controller.HasOutputPort("actuation") and controller.HasOutputPort("n_W")
    scenario.contour.enabled = False
    bare = make_reference_controller(hybrid_force_run.controller_setup(scenario, MakeControlPlant(scenario)))
    assert type(bare).__name__ == "HybridPositionForceController"


@pytest.mark.slow
def test_a_suite_recording_shows_the_surface_the_arm_the_ghost_and_the_arrow_in_chromium(tmp_path):
    """A suite scenario's recording (d2_cylinder: the curved surface) at mid-slide, as headless Chromium renders it
    where the camera looks: the cylinder under the tip, the arm, the ghost along the link, the force arrow."""
    from tests.station.meshcat_recording import (
        arm_blue,
        arrow_red,
        count_near,
        ghost_magenta,
        project,
        screenshot_tool,
        surface_brown,
    )

    tool = screenshot_tool()
    if tool.chromium() is None:
        pytest.skip("Chromium is not installed (Debian package `chromium`); cannot render recording.html")
    import matplotlib.image

    from flexdrake.station.suite import run_entry

    (entry,) = load_suite(["d2_cylinder"])
    result = run_entry(entry.name, entry.scenario_yaml, "flexdrake", None, True, [])
    assert result["status"] == "ok", result.get("traceback")
    for name, data in result["files"].items():
        (tmp_path / name).write_bytes(data)
    summary = json.loads((tmp_path / "summary.json").read_text())
    log = np.load(tmp_path / "log_flexdrake.npz")
    instant = summary["recording"]["mid_slide_s"]
    size = (800, 500)
    shot = tool.screenshot_recording(tmp_path / "recording.html", tmp_path / "shot.png", time=instant, size=size,
                                     hud=False)  # fmt: skip
    image = matplotlib.image.imread(shot)[..., :3]
    recording = summary["run"]["scenario"]["recording"]
    k = int(np.searchsorted(log["t"], instant))
    p_tip, f_W = log["X_WCn_true"][k, :3], log["F_Cno_W_est"][k, 3:]
    assert log["in_contact"][k, 0] == 1.0 and np.linalg.norm(f_W) > 8.0
    p_flange = p_tip + np.array([1.4, 0.0, 0.0])  # the link runs along world −x from the flange

    def at(p_W):
        return project(p_W, recording["camera_position"], recording["camera_target"], size)

    for what, colour, p_W, radius, minimum in (
        ("the cylinder (brown) under the tip", surface_brown, p_tip - [0.0, 0.0, 0.05], 30, 200),
        ("the arm (blue) at the flange", arm_blue, p_flange, 40, 100),
        ("the ghost (magenta) along the link", ghost_magenta, 0.5 * (p_flange + p_tip), 25, 40),
        ("the force arrow (red) from the tip", arrow_red, p_tip + 0.5 * recording["force_scale"] * f_W, 20, 15),
    ):
        found = count_near(colour(image), at(p_W), radius)
        assert found >= minimum, f"{what}: {found} pixels near {at(p_W).round()} (expected >= {minimum})"


def test_a_controller_the_bench_cannot_wire_fails_in_the_driver_with_one_line(tmp_path, monkeypatch, capsys):
    """`flexdrake suite --controller` with a controller reading a truth port: refused before any run (no Ray), one
    line naming the port; nothing written."""
    from flexdrake.station.cli import main

    (tmp_path / "my_controllers.py").write_text(_MY_CONTROLLERS)
    monkeypatch.syspath_prepend(str(tmp_path))
    out = tmp_path / "suite"
    code = main(["suite", "--controller", "my_controllers:make_cheater", "--scenarios", "a_slide", "-o", str(out)])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1, err
    assert "input port(s) ['contact_force_W'] are not offered to controllers with --sensing flexdrake" in err
    assert not out.exists()
