"""The test bench for hybrid force controllers: the standard suite of contact scenarios, scored against thresholds.

Each scenario of the suite is one YAML file in `flexdrake/station/suite/` (shipped with the package):

    description: what it tests, in a sentence or two
    task: slide                    # a contact task of flexdrake.station.contact_tasks (slide, touchdown, ...)
    thresholds:                    # metric (flexdrake.station.contact_tasks.contact_metrics) -> its bound
      force_rms_error_N: {max: 0.5}
      contact_losses: {max: 0}
    limits:                        # optional: metrics reported but not scored, and why (beyond any controller
      estimate_vs_true_vector_rms_N: "the axial force is seen only through the bend"   # on this sensing)
    scenario:                      # a scenario, layered over the main job's embedded default (hybrid_force)
      name: a_slide
      ...

A scenario passes when every threshold holds (a metric with no value, e.g. no contact at all, fails it). Runs go
through the same machinery as sweeps (`flexdrake.station.sweep.run_tasks_on_ray`): each scenario is built and
checked in the driver, sent to a worker as YAML text, simulated there with the controller the factory builds
(`flexdrake.control.controller_factory`), and its outputs (summary, plots, recording, log) come back as bytes, so
a Ray cluster needs no shared file system. `OUT/` is written atomically: `scorecard.json`
(`{"scenarios": {name: {"pass": bool, <metric>: number, ...}}, ...}`), `scorecard.md` (the table a person reads)
and `OUT/<name>/` per scenario.
"""

from __future__ import annotations

import dataclasses as dc
import json
import math
import os
import sys
import tempfile
import time
from pathlib import Path

import yaml

from flexdrake.core.atomic_output import atomic_folder, check_result_folder
from flexdrake.station.sweep import failed_result, run_tasks_on_ray

__all__ = ["SUITE_DIR", "SuiteEntry", "load_suite", "run_suite", "score", "suite_main"]

SUITE_DIR = Path(__file__).parent / "suite"
"""The standard suite's scenario files."""
SENSINGS = ("flexdrake", "baseline")
_ENTRY_KEYS = {"description", "task", "thresholds", "limits", "scenario"}
_BOUNDS = ("max", "min")


class _TagTolerantLoader(yaml.SafeLoader):
    """PyYAML's safe loader reading Drake's tags (`!Rpy {...}`) as plain maps: for the suite file's own keys; the
    scenario itself is loaded by Drake's loader (`load_scenario`)."""


_TagTolerantLoader.add_multi_constructor(
    "!",
    lambda loader, _suffix, node: (
        loader.construct_mapping(node) if isinstance(node, yaml.MappingNode) else loader.construct_object(node)
    ),
)


@dc.dataclass(frozen=True)
class SuiteEntry:
    """One scenario of the suite, validated (`SuiteEntry.load`)."""

    name: str
    description: str
    task: str
    thresholds: dict[str, dict[str, float]]
    limits: dict[str, str]
    scenario_yaml: str
    """The scenario, loaded over the main job's default, filled by its task and dumped (`yaml_dump_typed`)."""
    source: str
    base_yaml: str = ""
    """The same scenario before its task filled the schedule (a sweep's base: its keys change the task's numbers)."""

    @classmethod
    def load(cls, path: Path) -> SuiteEntry:
        from pydrake.common.yaml import yaml_dump_typed

        from flexdrake.station import hybrid_force_run
        from flexdrake.station.contact_tasks import METRICS, TASK_EXTRA_KEYS, contact_schedule
        from flexdrake.station.scenario import load_scenario

        where = f"suite file {str(path)!r}"
        try:
            raw = yaml.load(path.read_text(), Loader=_TagTolerantLoader)
        except yaml.YAMLError as e:
            raise ValueError(f"{where} is not valid YAML: {' '.join(str(e).split())}") from None
        if not isinstance(raw, dict) or set(raw) - _ENTRY_KEYS or not {"task", "thresholds", "scenario"} <= set(raw):
            keys = sorted(raw) if isinstance(raw, dict) else raw
            raise ValueError(f"{where}: keys {keys!r}; expected task, thresholds, scenario (and description, limits)")
        task = raw["task"]
        if task not in TASK_EXTRA_KEYS:
            raise ValueError(f"{where}: task={task!r}; expected one of {sorted(TASK_EXTRA_KEYS)}")
        thresholds = raw["thresholds"]
        if not isinstance(thresholds, dict) or not thresholds:
            raise ValueError(f"{where}: thresholds={thresholds!r}; expected a map metric -> {{max: x}} or {{min: x}}")
        for metric, bound in thresholds.items():
            ok = isinstance(bound, dict) and len(bound) == 1 and next(iter(bound)) in _BOUNDS
            value = next(iter(bound.values())) if ok else None
            if not ok or isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
                raise ValueError(f"{where}: thresholds.{metric}={bound!r}; expected {{max: number}} or {{min: number}}")
        limits = raw.get("limits") or {}
        if not isinstance(limits, dict) or not all(isinstance(v, str) for v in limits.values()):
            raise ValueError(f"{where}: limits={limits!r}; expected a map metric -> the reason it is not scored")
        known = set(METRICS) | {"real_time_factor", "wall_time_s"}
        for key, names in (("thresholds", thresholds), ("limits", limits)):
            unknown = sorted(set(names) - known)
            if unknown:
                raise ValueError(f"{where}: {key} names unknown metric(s) {unknown}; expected some of {sorted(known)}")
        both = sorted(set(thresholds) & set(limits))
        if both:
            raise ValueError(f"{where}: {both} are both scored (thresholds) and not (limits); expected one of them")
        if isinstance(raw["scenario"], dict) and (raw["scenario"].get("schedule") or {}).get("phases"):
            raise ValueError(
                f"{where}: scenario.schedule.phases is given; a suite scenario's schedule is its task's ({task!r}: "
                "set the task's numbers in scenario.extra)"
            )
        default = load_scenario(data=hybrid_force_run.DEFAULT_SCENARIO)
        default.extra = {}  # every task's extra key has its default in contact_tasks
        scenario = load_scenario(filename=path, scenario_name="scenario", defaults=default)
        unknown = sorted(set(scenario.extra) - set(TASK_EXTRA_KEYS[task]))
        if unknown:
            raise ValueError(
                f"{where}: scenario.extra has unknown key(s) {unknown}; task {task!r} reads "
                f"{list(TASK_EXTRA_KEYS[task])}"
            )
        scheduled = contact_schedule(scenario, task)
        return cls(
            name=scheduled.name,
            description=" ".join(str(raw.get("description", "")).split()),
            task=task,
            thresholds={m: dict(b) for m, b in thresholds.items()},
            limits=dict(limits),
            scenario_yaml=yaml_dump_typed(scheduled),
            source=str(path),
            base_yaml=yaml_dump_typed(scenario),
        )


def suite_files(directory: Path = SUITE_DIR) -> list[Path]:
    return sorted(directory.glob("*.yaml"))


def suite_scenario_names(directory: Path = SUITE_DIR) -> list[str]:
    """The names a sweep's `simulation` may give for a suite scenario: its file's name without `.yaml`."""
    return [path.stem for path in suite_files(directory)]


def load_suite_scenario(name: str) -> SuiteEntry:
    """The shipped suite scenario `name` (`suite_scenario_names`)."""
    return SuiteEntry.load(SUITE_DIR / f"{name}.yaml")


def load_suite(names: list[str] | None = None, directory: Path = SUITE_DIR) -> list[SuiteEntry]:
    """The suite's scenarios (all, or those `names`, in the suite's order), each validated and scheduled here."""
    entries = [SuiteEntry.load(path) for path in suite_files(directory)]
    seen: dict[str, str] = {}
    for entry in entries:
        if entry.name in seen:
            raise ValueError(
                f"suite {str(directory)!r}: scenario name {entry.name!r} in both {seen[entry.name]!r} and "
                f"{entry.source!r}; expected one name per scenario (its outputs folder)"
            )
        seen[entry.name] = entry.source
    if names:
        known = [e.name for e in entries]
        unknown = [n for n in names if n not in known]
        if unknown:
            raise ValueError(f"--scenarios: unknown scenario(s) {unknown}; the suite has {known}")
        entries = [e for e in entries if e.name in names]
    return entries


def score(entry: SuiteEntry, metrics: dict) -> dict:
    """{"pass": bool, "failed": [metric, ...], **metrics}: every threshold checked (no value fails)."""
    failed = []
    for metric, bound in entry.thresholds.items():
        (kind, limit), value = next(iter(bound.items())), metrics.get(metric)
        if value is None or not (value <= limit if kind == "max" else value >= limit):
            failed.append(metric)
    return {"pass": not failed, "failed": failed, **metrics}


def _effort_limits(scenario):
    from flexdrake.station.flexible_arm_station import MakeControlPlant

    plant = MakeControlPlant(scenario)
    return [plant.get_joint_actuator(i).effort_limit() for i in plant.GetJointActuatorIndices()]


def run_entry(
    name: str, scenario_yaml: str, sensing: str, controller: str | None, record: bool, sys_path: list[str]
) -> dict:
    """One suite scenario, in a worker: {"status": "ok", "metrics", "files": {relative path: bytes}, "wall_time_s"}
    or {"status": "failed", "error", "traceback"}. `sys_path`: the driver's import path (so that a controller
    module the driver can import, the worker can too)."""
    start = time.perf_counter()
    added = [entry for entry in sys_path if entry not in sys.path]
    sys.path[:0] = added  # for this run only: a reused worker's path is put back below
    try:
        import matplotlib

        matplotlib.use("Agg")
        from flexdrake.control.controller_factory import load_controller_factory
        from flexdrake.station.contact_tasks import contact_metrics
        from flexdrake.station.hybrid_force_run import run_hybrid_force
        from flexdrake.station.scenario import load_scenario

        scenario = load_scenario(data=scenario_yaml)
        factory = load_controller_factory(controller) if controller else None
        limits = _effort_limits(scenario)
        with tempfile.TemporaryDirectory(prefix="flexdrake-suite-") as tmp:
            scenario.output_folder = tmp
            summary = run_hybrid_force(
                scenario,
                runs=[sensing],
                quiet=True,
                record=record,
                metrics=lambda s, log: contact_metrics(s, log, effort_limits=limits),
                controller_factory=factory,
            )
            folder = Path(tmp) / name
            files = {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}
        metrics = summary["runs"][sensing]
        return {"status": "ok", "metrics": metrics, "files": files, "wall_time_s": time.perf_counter() - start}
    except Exception as e:  # a failed scenario is a result, not the end of the suite
        return failed_result(e, start)
    finally:
        for entry in added:
            if entry in sys.path:
                sys.path.remove(entry)


def run_for_sweep(name: str, scenario_yaml: str, *, record: bool, baseline: bool) -> dict:
    """A sweep's run of the suite scenario `name`, in a worker: `scenario_yaml` (the sweep's keys over the suite's
    scenario, its schedule filled by the task) run with flexdrake's sensing and, if `baseline`, the baselines', each
    scored as the suite scores it. Returns the summary: {"runs": {sensing: {"pass", "failed", metric: value}}, ...}
    (no plots: the sweep reads only the summary)."""
    from flexdrake.station.contact_tasks import contact_metrics
    from flexdrake.station.hybrid_force_run import run_hybrid_force
    from flexdrake.station.scenario import load_scenario

    entry = load_suite_scenario(name)
    scenario = load_scenario(data=scenario_yaml)
    limits = _effort_limits(scenario)
    with tempfile.TemporaryDirectory(prefix="flexdrake-sweep-") as tmp:
        scenario.output_folder = tmp
        summary = run_hybrid_force(
            scenario,
            runs=list(SENSINGS) if baseline else ["flexdrake"],
            quiet=True,
            record=record,
            metrics=lambda s, log: contact_metrics(s, log, effort_limits=limits),
            plots=False,
        )
    summary["runs"] = {sensing: score(entry, metrics) for sensing, metrics in summary["runs"].items()}
    summary.pop("output_folder", None)
    return summary


def check_controller(controller: str, entry: SuiteEntry, sensing: str) -> None:
    """Imports the factory `controller` names and builds its controller once for `entry`'s scenario, in the driver:
    raises ValueError (one line) if it cannot be imported or built, or declares an input port the bench does not
    offer with `sensing` (the same rule `hybrid_force_run.connect_controller` applies in each run)."""
    from flexdrake.control.controller_factory import (
        ARM_INPUTS,
        FLEXDRAKE_ONLY_INPUTS,
        OPTIONAL_INPUTS,
        SCHEDULE_INPUTS,
        SENSING_INPUTS,
        load_controller_factory,
    )
    from flexdrake.station.flexible_arm_station import MakeControlPlant
    from flexdrake.station.hybrid_force_run import controller_setup
    from flexdrake.station.scenario import load_scenario

    factory = load_controller_factory(controller)
    scenario = load_scenario(data=entry.scenario_yaml)
    control_plant = MakeControlPlant(scenario)
    try:
        system = factory(controller_setup(scenario, control_plant))
    except Exception as e:  # the user's code: one line, not a traceback
        raise ValueError(
            f"--controller={controller!r}: the factory failed for scenario {entry.name!r}: {type(e).__name__}: "
            f"{' '.join(str(e).split())}"
        ) from None
    offered = set(ARM_INPUTS + SENSING_INPUTS + SCHEDULE_INPUTS + OPTIONAL_INPUTS)
    if sensing == "flexdrake":
        offered |= set(FLEXDRAKE_ONLY_INPUTS)
    names = [system.get_input_port(k).get_name() for k in range(system.num_input_ports())]
    unknown = [name for name in names if name not in offered]
    if unknown:
        raise ValueError(
            f"--controller={controller!r}: input port(s) {unknown} are not offered to controllers with --sensing "
            f"{sensing}; expected a subset of {sorted(offered)}"
        )
    if not system.HasOutputPort("actuation"):
        raise ValueError(f"--controller={controller!r}: the system has no output port 'actuation' (the arm's torques)")


def run_suite(
    entries: list[SuiteEntry],
    *,
    sensing: str = "flexdrake",
    controller: str | None = None,
    workers: int = 2,
    address: str | None = None,
    record: bool = True,
    quiet: bool = False,
) -> tuple[list[dict], dict]:
    """Runs `entries` on Ray; returns (results in order, engine info)."""
    if sensing not in SENSINGS:
        raise ValueError(f"--sensing={sensing!r}; expected one of {SENSINGS}")
    if controller and entries:  # fail here, in the driver, rather than in every worker
        check_controller(controller, entries[0], sensing)
    # The driver's import path, absolute (a worker's working folder is Ray's own), so that a controller module the
    # driver imports (from PYTHONPATH or the working folder) imports in the workers too.
    path = [os.path.abspath(p) if p else os.getcwd() for p in sys.path]
    jobs = [(e.name, e.scenario_yaml, sensing, controller, record, path) for e in entries]
    return run_tasks_on_ray(run_entry, jobs, workers=workers, address=address, quiet=quiet, label="suite")


def _cell(value) -> str:
    if value is None:
        return "–"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, int):
        return str(value)
    return f"{value:.4g}"  # scorecard.json's digits: a bound missed is visible (0.5001 against 0.5)


def scorecard_markdown(card: dict, entries: list[SuiteEntry]) -> str:
    """The scorecard a person reads: one row per scenario (pass, then each thresholded metric with its bound)."""
    lines = [
        f"# flexdrake suite: {card['passed']}/{len(entries)} passed",
        "",
        f"controller `{card['controller']}`, sensing `{card['sensing']}`, {card['engine']['engine']} "
        f"{card['engine']['engine_version'] or ''} on {card['engine']['workers']} workers, {card['wall_time_s']:.0f} s",
        "",
        "| scenario | pass | metric: value (bound) |",
        "|---|---|---|",
    ]
    for entry in entries:
        result = card["scenarios"][entry.name]
        if "error" in result:
            error = result["error"][:200].replace("|", "\\|")
            lines.append(f"| {entry.name} | **error** | {error} |")
            continue
        cells = []
        for metric, bound in entry.thresholds.items():
            kind, limit = next(iter(bound.items()))
            mark = " **✗**" if metric in result["failed"] else ""
            cells.append(
                f"{metric}: {_cell(result.get(metric))} ({'≤' if kind == 'max' else '≥'} {_cell(limit)}){mark}"
            )
        lines.append(f"| {entry.name} | {'pass' if result['pass'] else '**FAIL**'} | {'<br>'.join(cells)} |")
    lines += ["", "## The scenarios", ""]
    for entry in entries:
        lines.append(f"- **{entry.name}** ({entry.task}): {entry.description}")
        for metric, why in entry.limits.items():
            value = card["scenarios"][entry.name].get(metric)
            lines.append(f"  - not scored: `{metric}` = {_cell(value)}: {why}")
    return "\n".join(lines) + "\n"


def check_suite_target(out_dir: Path) -> None:
    """Raises ValueError unless `out_dir` may take the suite's output: absent, empty, or a previous suite result (it
    holds scorecard.json), not the working folder or a parent of it (`check_result_folder`)."""
    check_result_folder(out_dir, marker="scorecard.json")


def suite_main(
    *,
    controller: str | None = None,
    sensing: str = "flexdrake",
    scenarios: list[str] | None = None,
    out: str | None = None,
    workers: int = 2,
    address: str | None = None,
    record: bool = True,
    quiet: bool = False,
    directory: Path | str | None = None,
) -> dict:
    """`flexdrake suite`: loads, runs, scores and writes the suite (the standard one, or the scenario files in
    `directory`); returns the scorecard."""
    from flexdrake.station.run_support import json_ready

    started = time.perf_counter()
    if workers < 1:
        raise ValueError(f"--workers={workers}; expected at least 1")
    entries = load_suite(scenarios, SUITE_DIR if directory is None else Path(directory))
    if not entries:
        raise ValueError(f"--suite {str(directory)!r}: no scenario files (*.yaml) there")
    out_dir = Path(out) if out else Path("out") / "suite"
    check_suite_target(out_dir)
    results, info = run_suite(
        entries, sensing=sensing, controller=controller, workers=workers, address=address, record=record, quiet=quiet
    )
    card: dict = {
        "controller": controller or "flexdrake.control.controller_factory:make_reference_controller",
        "sensing": sensing,
        "engine": info,
        "scenarios": {},
    }
    for entry, result in zip(entries, results, strict=True):
        if result["status"] == "ok":
            card["scenarios"][entry.name] = json_ready(score(entry, result["metrics"]))
        else:
            card["scenarios"][entry.name] = {"pass": False, "failed": [], "error": result["error"]}
    card["passed"] = sum(1 for r in card["scenarios"].values() if r["pass"])
    card["wall_time_s"] = round(time.perf_counter() - started, 1)
    check_suite_target(out_dir)  # again, just before the swap: nothing of the user's appeared there meanwhile
    with atomic_folder(out_dir) as folder:
        for entry, result in zip(entries, results, strict=True):
            for relative, data in result.get("files", {}).items():
                target = folder / entry.name / relative
                target.parent.mkdir(parents=True, exist_ok=True)
                target.write_bytes(data)
        (folder / "scorecard.json").write_text(json.dumps(card, indent=2, allow_nan=False) + "\n")
        (folder / "scorecard.md").write_text(scorecard_markdown(card, entries))
    card["output"] = str(out_dir.resolve())
    return card
