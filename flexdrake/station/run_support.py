"""What every headless simulation under `sims/` needs: atomic output folders, progress, Meshcat recordings, logs.

- `RunOutputs`: results are written into a temporary folder next to the target and renamed into place only when the
  run succeeded, so a crashed or interrupted (Ctrl-C, SIGTERM) run never leaves a half-written result nor its
  temporary folder (the previous one stays); it replaces nothing but a previous result.
- `make_meshcat()`: the Meshcat that records a run. Drake's Meshcat is always a web server (there is no
  server-less Meshcat: its constructor binds a port, geometry/meshcat.cc), so a headless run binds one on localhost
  only (never all interfaces), on an ephemeral port the OS picks, for the run's duration, and says nothing about
  it (Drake's "Meshcat listening for connections" line is suppressed). `make_meshcat(live=True)` (the sims'
  `--meshcat`) is the one to watch: Drake's usual port (7000 up) and its URL printed.
- `write_recording`: `recording.html` from the Meshcat (`StaticHtml()`, offline), with a legend, live read-outs of
  the run's numbers and a `?t=` hook that opens the recording paused at a time (`recording.html?t=6.5`).
- `simulate_with_progress`: advances a Simulator in chunks, printing progress and the real-time factor, and stops
  with a clear error if the state stops being finite (a diverging simulation).
- `log_vector_ports`: named vector output ports logged by one VectorLogSink, collected into one dict of arrays for
  `.npz` logs.
- `truth_log_ports`, `truth_from_logs`: the truth a run logs as C++ ports (the plant's state, its state held at the
  gauge instants, the link's generalized contact forces) and the true poses and contact force computed from them
  after the run.
- `run_record`, `write_summary`: summary.json with the scenario as run, the seed, the versions, the date, the
  cores and the wall time; results rounded to 4 significant digits.
"""

from __future__ import annotations

import contextlib
import dataclasses as dc
import datetime
import html
import importlib.metadata
import json
import logging
import math
import os
import platform
import sys
import time
import typing
from collections.abc import Iterator
from pathlib import Path

import numpy as np
from pydrake.common.yaml import yaml_dump_typed, yaml_load
from pydrake.geometry import Meshcat, MeshcatParams, Rgba
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import Diagram, DiagramBuilder, OutputPort
from pydrake.systems.primitives import LogVectorOutput, Multiplexer, VectorLogSink

from flexdrake.core.atomic_output import FOLDER_NAME_RULE, atomic_folder, folder_name_problem
from flexdrake.station.flexible_arm_station import endpoint_truth, probe_contact_truth
from flexdrake.station.scenario import Scenario
from flexdrake.systems import visualizer
from flexdrake.systems.primitives import InitializedZeroOrderHold

__all__ = [
    "TRUTH_POSES",
    "Readout",
    "RecordingOverlay",
    "RunOutputs",
    "SimulationDiverged",
    "collect_logs",
    "log_vector_ports",
    "make_meshcat",
    "run_record",
    "scene_legend",
    "simulate_with_progress",
    "truth_from_logs",
    "truth_log_ports",
    "write_recording",
    "write_summary",
]


class SimulationDiverged(RuntimeError):
    """The plant state became non-finite: the run's numbers would be meaningless."""


@contextlib.contextmanager
def RunOutputs(target: str | Path, *, output_folder: str | Path | None = None) -> Iterator[Path]:
    """Yields a fresh temporary folder next to `target`; on success it replaces `target` (two renames: the old
    result aside, the new one in; if the second fails the old one is put back), else (an exception, Ctrl-C, SIGTERM)
    it is deleted. A process killed outright between the two renames leaves the previous result as `.{name}.old.*`
    next to the target. Finished folders get the umask's default mode (`flexdrake.core.atomic_output`).

    Defence in depth (scenario names are checked by `Scenario.validate`): `target` must be a plain folder name
    (`FOLDER_NAME_RULE`) inside `output_folder` (default: the folder `target` names as its parent), with no '..',
    not the working folder or one of its parents; an existing `target` is replaced only if it is a real folder
    holding files only (a result: results hold no sub-folders), so that a folder of other runs is never replaced.

    Raises:
        ValueError: `target` is not such a folder (the message names it and the rule).
    """
    target = Path(target)
    _check_run_target(target, output_folder)
    with atomic_folder(target) as tmp:
        yield tmp


def _check_run_target(target: Path, output_folder: str | Path | None) -> None:
    def refuse(why: str) -> typing.NoReturn:
        raise ValueError(f"RunOutputs: target {str(target)!r}: {why}")

    problem = folder_name_problem(target.name)
    if problem is not None:
        refuse(f"expected {FOLDER_NAME_RULE}; {problem}")
    if ".." in target.parts:
        refuse("has a '..' component; expected a folder strictly inside the output folder")
    parent = Path(os.path.realpath(target.parent))
    if output_folder is not None and parent != Path(os.path.realpath(output_folder)):
        refuse(f"is not directly inside the output folder {str(output_folder)!r}")
    where = parent / target.name
    cwd = Path.cwd().resolve()
    if where == cwd or where in cwd.parents:
        refuse("is the working folder or one of its parents; expected a result folder")
    if target.is_symlink():
        refuse("is a symbolic link; expected a real result folder (or none)")
    if target.exists():
        if not target.is_dir():
            refuse("exists and is not a folder; refusing to replace it")
        sub = min((p.name for p in target.iterdir() if p.is_dir()), default=None)
        if sub is not None:
            refuse(f"holds the sub-folder {sub!r}, so it is not a previous result (results hold files only)")


@contextlib.contextmanager
def _allow_meshcat() -> Iterator[None]:
    """DRAKE_ALLOW_NETWORK=none (the test and run setting) also disables Meshcat; allow only Meshcat meanwhile."""
    old = os.environ.get("DRAKE_ALLOW_NETWORK")
    if old is not None and "meshcat" not in old.split(":"):
        os.environ["DRAKE_ALLOW_NETWORK"] = "meshcat"
    try:
        yield
    finally:
        if old is None:
            os.environ.pop("DRAKE_ALLOW_NETWORK", None)
        else:
            os.environ["DRAKE_ALLOW_NETWORK"] = old


@contextlib.contextmanager
def _quiet_drake_info() -> Iterator[None]:
    """Drake's INFO lines (e.g. "Meshcat listening for connections at ...") off meanwhile; warnings stay."""
    logger = logging.getLogger("drake")
    old = logger.level
    logger.setLevel(logging.WARNING)
    try:
        yield
    finally:
        logger.setLevel(old)


def make_meshcat(*, live: bool = False) -> Meshcat:
    """The Meshcat of a run, on localhost only (no browser is opened).

    Headless (`live=False`): a Meshcat object is a web server, and Drake offers none without one, so it listens on
    localhost on an ephemeral port chosen by the OS, for as long as the object lives (the run), without a word (no
    "listening" line); only the recording it collects is used. `live=True`: Drake's usual port (the first free one
    from 7000) and its URL printed to stderr (in place of Drake's line), to watch the run in a browser while it runs.

    Only the Meshcat component is let through DRAKE_ALLOW_NETWORK, and only while the server is created.
    """
    with _allow_meshcat(), _quiet_drake_info():
        if not live:
            return Meshcat(MeshcatParams(host="localhost", port=0))
        meshcat = Meshcat(MeshcatParams(host="localhost"))
    sys.stderr.write(f"[meshcat] watch the run live at {meshcat.web_url()} (the server closes when the run ends)\n")
    return meshcat


def simulate_with_progress(
    simulator: Simulator,
    duration: float,
    *,
    label: str,
    state_port: OutputPort | None = None,
    chunks: int = 20,
    quiet: bool = False,
    meshcat: Meshcat | None = None,
    fps: float = 32.0,
    live: bool = False,
) -> float:
    """Advances `simulator` to `duration` in `chunks` steps; returns the real-time factor (sim s / wall s).

    With `meshcat`, the run is recorded at `fps` frames per second and the recording published (ready for
    `StaticHtml`); with `live` also shown in the browsers connected to it as it runs, at real time at most.
    Raises SimulationDiverged if `state_port` (evaluated after each chunk) is not finite.
    """
    if live:
        simulator.set_target_realtime_rate(1.0)
    if meshcat is not None:
        meshcat.StartRecording(frames_per_second=fps, set_visualizations_while_recording=live)
    context = simulator.get_context()
    start_wall = time.perf_counter()
    t0 = context.get_time()
    for k in range(1, chunks + 1):
        simulator.AdvanceTo(t0 + duration * k / chunks)
        if state_port is not None:
            x = state_port.Eval(state_port.get_system().GetMyContextFromRoot(context))
            if not np.all(np.isfinite(x)):
                raise SimulationDiverged(f"{label}: the state is not finite at t = {context.get_time():.3f} s")
        if not quiet:
            wall = time.perf_counter() - start_wall
            rtf = (context.get_time() - t0) / max(wall, 1e-9)
            sys.stderr.write(
                f"\r[{label}] t = {context.get_time():6.2f} / {t0 + duration:.2f} s  ({rtf:4.2f}x real time)"
            )
            sys.stderr.flush()
    wall = time.perf_counter() - start_wall
    if not quiet:
        sys.stderr.write("\n")
    if meshcat is not None:
        meshcat.StopRecording()
        meshcat.PublishRecording()
    return duration / max(wall, 1e-9)


@dc.dataclass(frozen=True, eq=False)
class PortLogs:
    """Named vector ports logged together (`log_vector_ports`): `sink`'s rows `layout[name]` are port `name`."""

    sink: VectorLogSink
    layout: dict[str, slice]


def log_vector_ports(builder: DiagramBuilder, ports: dict[str, OutputPort], period: float) -> PortLogs:
    """The named vector ports multiplexed into ONE VectorLogSink sampling every `period` s. (A sink per port costs
    the simulator a system each at every step: measured, the main job's flexdrake run 9 % slower with thirteen.)"""
    if not ports:
        raise ValueError("log_vector_ports: no ports to log")
    sizes = [port.size() for port in ports.values()]
    mux = builder.AddSystem(Multiplexer(sizes))
    mux.set_name(f"logged_ports@{id(mux):x}")
    layout, start = {}, 0
    for k, (name, port) in enumerate(ports.items()):
        builder.Connect(port, mux.get_input_port(k))
        layout[name] = slice(start, start + sizes[k])
        start += sizes[k]
    return PortLogs(LogVectorOutput(mux.get_output_port(), builder, publish_period=period), layout)


TRUTH_POSES = ("X_WCn_true", "X_WCn_true_at_gauges")
"""The logged truth poses (`truth_log_ports`), as [p; R row-major] rows until a run makes them [xyz, rpy]."""
_PLANT_STATE, _HELD_STATE, _LINK_CONTACT = "plant_state", "plant_state_at_gauges", "link_generalized_contact_forces"


def truth_log_ports(
    builder: DiagramBuilder, station: Diagram, scenario: Scenario, *, at_gauges: bool, contact: bool
) -> dict[str, OutputPort]:
    """The ports a run logs for its truth, by name: `truth_from_logs` makes `X_WCn_true` (the true X_WCn at each
    log instant), with `at_gauges` (a run that scores flexdrake's estimate) `X_WCn_true_at_gauges` (the true X_WCn
    at its gauge instants, below), and with `contact` (and a probe) `contact_force_W` and `in_contact`, of them
    after the run.

    `X_WCn_true` always comes from the logged `plant.state` (a C++ port). From a station built with `truth="ports"`
    (`MakeFlexibleArmStation`) the others are C++ ports too: `truth.plant_state_at_gauges` and `plant.
    link_generalized_contact_forces` where the station has them, so no truth is computed in Python during the run;
    else the station's truth systems (`truth.X_WCn_at_gauges_vector`, `truth.contact_force_W`, ...).

    Why the gauge instants: at an instant t_k Drake runs the publish events (the loggers) before the updates of t_k,
    so a logger at t_k sees the plant state of t_k while flexdrake's estimate still holds what its update at the
    previous gauge instant computed from the plant state of that instant (docs/simulation.md, "Update order at one
    instant"). A sample taken at the same instants as the sensor's shows, at t_k, the truth of that same earlier
    state: the truth to score the estimate by. (A sample taken more rarely would show an older state still.)
    Estimates computed on demand, the baselines', are scored against the truth read directly. A station without the
    sampled pose or the held state (a station of another caller) gets `truth.X_WCn_vector` held at that period."""
    ports: dict[str, OutputPort] = {_PLANT_STATE: station.GetOutputPort("plant.state")}
    held = at_gauges and station.HasOutputPort("truth.plant_state_at_gauges")
    contact = contact and scenario.link.probe_radius is not None
    if held:
        ports[_HELD_STATE] = station.GetOutputPort("truth.plant_state_at_gauges")
    elif at_gauges and station.HasOutputPort("truth.X_WCn_at_gauges_vector"):
        ports["X_WCn_true_at_gauges"] = station.GetOutputPort("truth.X_WCn_at_gauges_vector")
    elif at_gauges:  # a station without its own sample of the truth
        if not station.HasOutputPort("truth.X_WCn_vector"):
            raise ValueError(
                "truth_log_ports: at_gauges=True for a station without flexdrake's sensing (no gauge instants)"
            )
        port = station.GetOutputPort("truth.X_WCn_vector")
        hold = builder.AddSystem(InitializedZeroOrderHold(scenario.estimator.sample_period, port.size()))
        builder.Connect(port, hold.get_input_port())
        ports["X_WCn_true_at_gauges"] = hold.get_output_port()
    if contact:
        if station.HasOutputPort("truth.contact_force_W"):
            ports["contact_force_W"] = station.GetOutputPort("truth.contact_force_W")
            ports["in_contact"] = station.GetOutputPort("truth.in_contact")
        else:
            ports[_LINK_CONTACT] = station.GetOutputPort("plant.link_generalized_contact_forces")
    return ports


def truth_from_logs(station: Diagram, log: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """`log` (of `truth_log_ports`) with its truth computed from the logged C++ ports, which it drops: the numbers of
    the station's truth systems at the same instants (`X_WCn_true`, `X_WCn_true_at_gauges` as [p; R] rows by the
    truth's own pose pass, `sim.truth.FramePoseTruth.pose_vectors`: bit for bit where the station has a compiled
    pose chain, else Drake's kinematics to round-off; `contact_force_W`, `in_contact` by `probe_contact_truth`, to
    the round-off of its least squares).

    The held state's rows logged before its first update hold the hold's zeros (`MakeFlexibleArmStation`, note 1):
    in a run from the sample grid, the row of the initial instant; from another start, every row up to the first
    sample instant. They are the leading rows that are exactly zero, and become the state of the first row: the
    state at initialisation, which the sampled truth holds until its first sample, where the log's first row comes
    before the plant's first step (a log from the initial instant, as the runs'; zero state included). A log
    without the plant's state is returned as it is."""
    if _PLANT_STATE not in log:
        return log
    log = dict(log)
    nq = station.GetSubsystemByName("plant").num_positions()
    state = log.pop(_PLANT_STATE)
    pose_truth = endpoint_truth(station)
    log["X_WCn_true"] = pose_truth.pose_vectors(state[:, :nq])
    if _HELD_STATE in log:
        held = log.pop(_HELD_STATE)
        sampled = np.flatnonzero(np.any(held != 0.0, axis=1))
        before = held.shape[0] if sampled.size == 0 else sampled[0]  # the leading rows of the hold's zeros
        held[:before] = state[:1]
        log["X_WCn_true_at_gauges"] = pose_truth.pose_vectors(held[:, :nq])
    if _LINK_CONTACT in log:
        log["contact_force_W"], log["in_contact"] = probe_contact_truth(station).forces(
            state[:, :nq], log.pop(_LINK_CONTACT)
        )
    return log


def collect_logs(logs: PortLogs, root_context) -> dict[str, np.ndarray]:
    """{"t": times, name: (samples, size) data} from `log_vector_ports`' sink."""
    log = logs.sink.FindLog(root_context)
    data = log.data()
    out: dict[str, np.ndarray] = {"t": log.sample_times()}
    for name, rows in logs.layout.items():
        out[name] = np.ascontiguousarray(data[rows].T)
    return out


def _versions() -> dict[str, str]:
    out = {"python": platform.python_version()}
    for package in ("flexdrake", "drake", "numpy", "scipy"):
        try:
            out[package] = importlib.metadata.version(package)
        except importlib.metadata.PackageNotFoundError:  # e.g. a Drake built from source: no pip metadata
            out[package] = "unknown"
    return out


def run_record(scenario: Scenario, *, started: float, argv: list[str] | None = None) -> dict:
    """What ran, for summary.json: `scenario` (the scenario as run, every field, as a mapping: Drake's
    `yaml_dump_typed`, tags such as `!Rpy` as `_tag` keys), `scenario_yaml` (the same as YAML: save it to a file and
    pass it with `--scenario` to run it again), `seed` (`random_seed`, the gauges' noise), `versions`, `date` (UTC,
    ISO 8601, when the record was made), `cores` (the machine's; `cores_usable`: this process's), `platform`,
    `command` and `wall_time_s` (since `started`, a `time.perf_counter()` reading)."""
    text = yaml_dump_typed(scenario, schema=Scenario)
    try:
        usable = len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        usable = os.cpu_count()
    return {
        "scenario": yaml_load(data=text),
        "scenario_yaml": text,
        "seed": scenario.random_seed,
        "versions": _versions(),
        "date": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        "cores": os.cpu_count(),
        "cores_usable": usable,
        "platform": platform.platform(),
        "command": list(sys.argv if argv is None else argv),
        "wall_time_s": time.perf_counter() - started,
    }


SIGNIFICANT_DIGITS = 4
"""Results in summary.json carry 4 significant digits (the runs' numbers are not known better: noise, 4 ms logs)."""


def _round(x: float, digits: int) -> float:
    return float(f"{x:.{digits}g}")


def json_ready(x, *, digits: int | None = SIGNIFICANT_DIGITS):
    """A copy of `x` for strict JSON: numpy arrays and scalars as lists and numbers, floats rounded to `digits`
    significant digits (None: unrounded), NaN and ±inf (no value) as None."""
    if isinstance(x, dict):
        return {k: json_ready(v, digits=digits) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [json_ready(v, digits=digits) for v in x]
    if isinstance(x, np.ndarray):
        return json_ready(x.tolist(), digits=digits)
    if isinstance(x, np.generic):
        x = x.item()
    if isinstance(x, float):
        if not math.isfinite(x):
            return None
        return x if digits is None else _round(x, digits)
    return x


def write_summary(folder: Path, summary: dict, *, record: dict | None = None, digits: int = SIGNIFICANT_DIGITS) -> None:
    """summary.json with sorted keys and plain floats rounded to `digits` significant digits; NaN and ±inf (no
    value) are written as null, so that the file is strict JSON (jq, JSON.parse). `record` (`run_record`) is
    written under "run", its scenario unrounded (exactly as run)."""
    out = json_ready(summary, digits=digits)
    if record is not None:
        out["run"] = {k: json_ready(v, digits=None if k == "scenario" else digits) for k, v in record.items()}
    (folder / "summary.json").write_text(json.dumps(out, indent=2, sort_keys=True, allow_nan=False) + "\n")


# ------------------------------------------------------------------ recordings
def css_color(color: Rgba) -> str:
    """An Rgba as CSS."""
    return f"rgba({round(255 * color.r())}, {round(255 * color.g())}, {round(255 * color.b())}, {color.a():.2f})"


@dc.dataclass
class Readout:
    """A number the recording shows as it plays: `values` at times `t` (s), interpolated, with `unit`."""

    label: str
    t: np.ndarray
    values: np.ndarray
    unit: str = ""
    digits: int = 2
    """Decimals shown."""


@dc.dataclass
class RecordingOverlay:
    """What `write_recording` adds over Meshcat's view: a panel (top left) with a title, the time and phase, the
    read-outs, a legend of colours and notes."""

    title: str
    legend: list[tuple[str, str]] = dc.field(default_factory=list)
    """(CSS colour, what it is) pairs."""
    readouts: list[Readout] = dc.field(default_factory=list)
    phases: list[tuple[float, str]] = dc.field(default_factory=list)
    """(start time (s), description) of each phase, in order."""
    notes: list[str] = dc.field(default_factory=list)
    highlight_time: float | None = None
    """A meaningful instant (s), offered as a link in the panel (e.g. mid-slide)."""


def scene_legend(scenario: Scenario) -> list[tuple[str, str]]:
    """The legend of what the station draws for `scenario` (see `MakeFlexibleArmStation`)."""
    rec = scenario.recording
    k = rec.ghost_deflection_scale
    deflection = "true scale" if k == 1.0 else f"deflection exaggerated ×{k:g}: not where the link is"
    legend = [
        ("rgb(69, 115, 179)", f"the arm ({scenario.arm.name}), as simulated"),
        (
            "rgb(191, 196, 204)",
            "the flexible link as simulated: grey tube, orange rings at the gauge stations"
            + (", blue probe at the tip" if scenario.link.probe_radius is not None else ""),
        ),
        (css_color(visualizer.GHOST_COLOR), f"flexdrake's estimated link shape, from the gauges ({deflection})"),
        (
            css_color(visualizer.FORCE_COLOR),
            f"flexdrake's estimated endpoint force on the link ({100 * rec.force_scale:g} cm per N; the axial part "
            "left out while poorly observed)",
        ),
    ]
    if scenario.link.probe_radius is not None:
        legend.append((css_color(visualizer.CONTACT_POINT_COLOR), "contact point (true), while touching"))
    if scenario.table.enabled:
        legend.append(("rgb(140, 107, 77)", "the table"))
    if scenario.loads:
        legend.append((css_color(visualizer.WEIGHT_COLOR), "hanging weight (height ∝ mass) on its extension bar"))
    return legend


_HUD_STYLE = """
.flexdrake-panel { position: fixed; left: 8px; z-index: 10; padding: 6px 9px; color: #222;
  font: 12px/1.3 sans-serif; background: rgba(255, 255, 255, 0.85); border-radius: 5px; max-width: 48vw; }
#flexdrake-hud { top: 8px; }
#flexdrake-legend { bottom: 8px; font-size: 11px; }
#flexdrake-hud .title { font-weight: 600; font-size: 13px; }
#flexdrake-hud .now, #flexdrake-hud .readout { font-variant-numeric: tabular-nums; }
#flexdrake-legend .swatch { display: inline-block; width: 10px; height: 10px; margin-right: 5px;
  vertical-align: -1px; border: 1px solid rgba(0, 0, 0, 0.25); }
#flexdrake-legend .note { margin-top: 3px; color: #555; }
"""

# Runs after Meshcat's own commands (fetched asynchronously): waits for the animation, then applies `?t=` (pause
# and seek there) and keeps the panel's time, phase and read-outs in step with the animation.
_HUD_SCRIPT = """
(function() {
  const data = JSON.parse(document.getElementById("flexdrake-data").textContent);
  const params = new URLSearchParams(window.location.search);
  if (params.get("hud") === "0") {
    for (const id of ["flexdrake-hud", "flexdrake-legend"]) document.getElementById(id).style.display = "none";
  }
  const at = (series, t) => {
    const k = (t - series.t0) / series.dt;
    if (!(k > 0)) return series.v[0];
    const i = Math.floor(k);
    if (i >= series.v.length - 1) return series.v[series.v.length - 1];
    return series.v[i] + (k - i) * (series.v[i + 1] - series.v[i]);
  };
  const update = () => {
    const t = viewer.animator.time || 0;
    let phase = "";
    for (const [start, name] of data.phases) if (t >= start - 1e-9) phase = name;
    document.getElementById("flexdrake-now").textContent =
      "t = " + t.toFixed(2) + " s" + (phase ? "  ·  " + phase : "");
    data.readouts.forEach((r, i) => {
      document.getElementById("flexdrake-readout-" + i).textContent = at(r, t).toFixed(r.digits);
    });
    requestAnimationFrame(update);
  };
  const start = setInterval(() => {
    const animator = viewer.animator;
    if (!animator || animator.actions.length === 0) return;
    clearInterval(start);
    const t = parseFloat(params.get("t"));
    if (isFinite(t)) {
      animator.pause();
      animator.seek(t);
      animator.display_progress(t);
    }
    document.body.dataset.flexdrakeReady = "1";
  }, 50);
  update();
})();
"""


def _overlay_html(overlay: RecordingOverlay, fps: float) -> str:
    esc = html.escape
    series = []
    for r in overlay.readouts:
        t = np.asarray(r.t, dtype=float)
        values = np.asarray(r.values, dtype=float).ravel()
        frames = np.arange(t[0], t[-1] + 0.5 / fps, 1.0 / fps) if t.size else np.zeros(0)
        sampled = np.round(np.interp(frames, t, values), r.digits + 1) if t.size else np.zeros(0)
        series.append(
            {"t0": float(t[0]) if t.size else 0.0, "dt": 1.0 / fps, "v": sampled.tolist(), "digits": r.digits}
        )
    data = {"readouts": series, "phases": [[float(start), name] for start, name in overlay.phases]}
    rows = [f'<div class="title">{esc(overlay.title)}</div>', '<div class="now" id="flexdrake-now">t = 0.00 s</div>']
    for i, r in enumerate(overlay.readouts):
        rows.append(f'<div class="readout">{esc(r.label)}: <b id="flexdrake-readout-{i}">–</b> {esc(r.unit)}</div>')
    legend = [
        f'<div><span class="swatch" style="background: {esc(color)}"></span>{esc(text)}</div>'
        for color, text in overlay.legend
    ]
    notes = [esc(note) for note in overlay.notes]
    end = max((float(np.max(r.t)) for r in overlay.readouts if np.size(r.t)), default=math.inf)
    if overlay.highlight_time is not None and overlay.highlight_time <= end:  # an instant the run has
        t = overlay.highlight_time
        notes.append(
            f'Open at an instant: <a href="?t={t:g}">recording.html?t={t:g}</a> (paused there); '
            "<code>?hud=0</code> hides these panels. Play, pause, scrub: Open Controls → Animations."
        )
    else:
        notes.append("Play, pause, scrub: Open Controls → Animations; recording.html?t=SECONDS opens paused there.")
    legend += [f'<div class="note">{note}</div>' for note in notes]
    return (
        f"<style>{_HUD_STYLE}</style>\n"
        f'<div class="flexdrake-panel" id="flexdrake-hud">{"".join(rows)}</div>\n'
        f'<div class="flexdrake-panel" id="flexdrake-legend">{"".join(legend)}</div>\n'
        f'<script type="application/json" id="flexdrake-data">{json.dumps(data, separators=(",", ":"))}</script>\n'
        f"<script>{_HUD_SCRIPT}</script>\n"
    )


def write_recording(
    folder: Path, meshcat: Meshcat, overlay: RecordingOverlay | None = None, *, fps: float = 32.0
) -> Path:
    """Writes `folder/recording.html`: Meshcat's `StaticHtml()` (self-contained, offline) with `overlay`'s panel
    and the `?t=SECONDS` hook (opens paused at that time of the animation; `?hud=0` hides the panel). Returns the
    path."""
    page = meshcat.StaticHtml()
    if overlay is not None:
        at = page.rfind("</body>")
        if at < 0:
            raise RuntimeError("write_recording: Meshcat's StaticHtml has no </body>; cannot add the overlay")
        page = page[:at] + _overlay_html(overlay, fps) + page[at:]
    path = folder / "recording.html"
    path.write_text(page)
    return path
