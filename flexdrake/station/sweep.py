"""Parameter sweeps: many runs of one simulation over a grid of scenario keys × seeds, in parallel on Ray.

A sweep file (YAML):

    simulation: hybrid_force          # hybrid_force, arm_motion, static_load, or a suite scenario (b_touchdown)
    scenario: my_scenarios.yaml       # optional: a scenario file layered over the simulation's embedded default
    scenario_name: hybrid_force_noisy # optional: its scenario, in a file of several
    duration: 2.0                     # optional: the simulated time of every run (s)
    seeds: [1, 2]                     # optional (default: the scenario's random_seed)
    grid:                             # dotted scenario keys -> the values to try
      gauges.white_noise_stddev: [[1.0e-6], [5.0e-6]]
    random:                           # optional: `draws` random values of each key, from a seeded generator
      extra.force_setpoint: {uniform: [5.0, 15.0]}   # or {log_uniform: [lo, hi]}, {choice: [...]}
    draws: 3
    random_seed: 0                    # the draws' generator
    record: false                     # optional: each run's Meshcat recording (off by default)
    baseline: true                    # optional, hybrid_force and suite scenarios: also run the baseline sensing
    plot_metrics: [flexdrake.]        # optional: plot only the metrics starting with one of these

A suite scenario (`flexdrake.station.suite`, named by its file: a_slide, b_touchdown, ...) is its own base (no
`scenario` key): the grid's keys go over it, its task then fills the schedule (so `extra.touchdown_speed` changes
the touchdown), and each run is scored as the suite scores it (its summary's `pass`, `failed` and the task's
metrics; `baseline: false` by default).

Every grid combination × every draw × every seed is one run. Each run's scenario is built in the driver (so a bad
key fails before any simulation, naming it), sent to a worker as YAML text (`yaml_dump_typed`), loaded and run
there (no pydrake object crosses a process), with its outputs in a temporary folder of the worker; the worker
returns the run's summary. A failed run is recorded with its error and the sweep goes on; Ctrl-C cancels the
pending runs and writes nothing.

Writes `OUT/` atomically (`flexdrake.core.atomic_output.atomic_folder`): `results.csv` (one row per run: `run`,
`seed`, a column per swept key named by its dotted key, `status`, then every number of the run's summary flattened
with dots, e.g. `flexdrake.slide_estimated_vs_true_force_rms_N`), `sweep.json` (engine, its version, workers, the
sweep file, every run's parameters, status, error and wall time) and `plots/METRIC__vs__KEY.png`.
"""

from __future__ import annotations

import contextlib
import csv
import dataclasses as dc
import importlib
import io
import itertools
import json
import math
import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
import traceback
import typing
from pathlib import Path

import numpy as np
import yaml

from flexdrake.core.atomic_output import atomic_folder, check_result_folder

SIMULATIONS = {
    "hybrid_force": "flexdrake.station.hybrid_force_run",
    "arm_motion": "flexdrake.station.arm_motion_run",
    "static_load": "flexdrake.station.static_load_run",
}
"""The simulations a sweep can run: name -> the station module with `DEFAULT_SCENARIO`, `EXTRA_KEYS`, `run`."""

_KEYS = {
    "simulation", "scenario", "scenario_name", "duration", "seeds", "grid", "random", "draws", "random_seed",
    "record", "baseline", "plot_metrics",
}  # fmt: skip
_DISTRIBUTIONS = ("uniform", "log_uniform", "choice")


class SweepError(ValueError):
    """A sweep file's problem (one line, naming the key)."""


@dc.dataclass
class Sweep:
    """A sweep file, validated (`Sweep.from_dict`)."""

    simulation: str
    scenario: str | None = None
    scenario_name: str | None = None
    duration: float | None = None
    seeds: list[int] | None = None
    grid: dict[str, list] = dc.field(default_factory=dict)
    random: dict[str, dict] = dc.field(default_factory=dict)
    draws: int = 0
    random_seed: int = 0
    record: bool = False
    baseline: bool = True
    plot_metrics: list[str] | None = None
    source: str = ""
    """Where it was read from (for messages and sweep.json)."""

    @classmethod
    def from_dict(cls, raw: object, *, where: str = "<sweep>", base_dir: Path | None = None) -> Sweep:
        def fail(key: str, problem: str) -> typing.NoReturn:
            raise SweepError(f"sweep {where}: {key}: {problem}")

        if not isinstance(raw, dict):
            raise SweepError(f"sweep {where}: expected a map of keys, got {type(raw).__name__}")
        for key in raw:
            if key not in _KEYS:
                fail(str(key), f"unknown key; a sweep file has {sorted(_KEYS)}")
        from flexdrake.station.suite import suite_scenario_names

        simulations = sorted(SIMULATIONS) + suite_scenario_names()
        if "simulation" not in raw:
            fail("simulation", f"missing; one of {simulations}")
        sim = raw["simulation"]
        if sim not in simulations:
            fail("simulation", f"{sim!r} is not one of {simulations} (a simulation or a suite scenario)")
        out = cls(simulation=sim, source=where, baseline=sim in SIMULATIONS)
        if sim not in SIMULATIONS and (raw.get("scenario") is not None or raw.get("scenario_name") is not None):
            fail("scenario", f"{sim!r} is a suite scenario, its own base; expected no scenario file (use grid)")
        for key in ("scenario", "scenario_name"):
            value = raw.get(key)
            if value is not None and not (isinstance(value, str) and value):
                fail(key, f"{value!r}; expected a non-empty string")
            setattr(out, key, value)
        if out.scenario is not None and base_dir is not None and not Path(out.scenario).is_absolute():
            out.scenario = str(base_dir / out.scenario)
        if out.scenario_name is not None and out.scenario is None:
            fail("scenario_name", "given without `scenario` (the file that holds it)")
        if raw.get("duration") is not None:
            d = raw["duration"]
            if isinstance(d, bool) or not isinstance(d, (int, float)) or not (math.isfinite(d) and d > 0):
                fail("duration", f"{d!r}; expected a positive time (s)")
            out.duration = float(d)
        if raw.get("seeds") is not None:
            seeds = raw["seeds"]
            if not isinstance(seeds, list) or not seeds:
                fail("seeds", f"{seeds!r}; expected a non-empty list of integers")
            for s in seeds:
                if isinstance(s, bool) or not isinstance(s, int) or s < 0:
                    fail("seeds", f"{s!r}; expected non-negative integers")
            if len(set(seeds)) != len(seeds):
                fail("seeds", f"{seeds!r} repeats a seed")
            out.seeds = list(seeds)
        grid = raw.get("grid") or {}
        if not isinstance(grid, dict):
            fail("grid", "expected a map of dotted scenario keys to lists of values")
        for key, values in grid.items():
            _check_key(key, f"grid.{key}", fail)
            if not isinstance(values, list) or not values:
                fail(f"grid.{key}", f"{values!r}; expected a non-empty list of values")
        out.grid = dict(grid)
        rand = raw.get("random") or {}
        if not isinstance(rand, dict):
            fail("random", "expected a map of dotted scenario keys to distributions")
        for key, dist in rand.items():
            _check_key(key, f"random.{key}", fail)
            if key in out.grid:
                fail(f"random.{key}", "also in grid; a key is swept one way")
            if not (isinstance(dist, dict) and len(dist) == 1 and next(iter(dist)) in _DISTRIBUTIONS):
                fail(f"random.{key}", f"{dist!r}; expected one of {{uniform: [lo, hi]}}, {{log_uniform: [lo, hi]}}, "
                     "{choice: [values]}")  # fmt: skip
            ((kind, arg),) = dist.items()
            if not isinstance(arg, list) or not arg:
                fail(f"random.{key}.{kind}", f"{arg!r}; expected a non-empty list")
            if kind != "choice":
                ok = len(arg) == 2 and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in arg)
                if not ok or not arg[0] < arg[1] or (kind == "log_uniform" and arg[0] <= 0):
                    fail(f"random.{key}.{kind}", f"{arg!r}; expected [lo, hi] with lo < hi"
                         + (" and lo > 0" if kind == "log_uniform" else ""))  # fmt: skip
        out.random = dict(rand)
        draws = raw.get("draws", 1 if rand else 0)
        if isinstance(draws, bool) or not isinstance(draws, int) or draws < 0:
            fail("draws", f"{draws!r}; expected a non-negative integer")
        if rand and draws == 0:
            fail("draws", "0 with random keys; expected at least 1")
        if draws and not rand:
            fail("draws", f"{draws} without `random` keys to draw")
        out.draws = draws
        for key in ("random_seed",):
            v = raw.get(key, 0)
            if isinstance(v, bool) or not isinstance(v, int) or v < 0:
                fail(key, f"{v!r}; expected a non-negative integer")
            out.random_seed = v
        for key in ("record", "baseline"):
            v = raw.get(key, getattr(out, key))
            if not isinstance(v, bool):
                fail(key, f"{v!r}; expected true or false")
            setattr(out, key, v)
        if "baseline" in raw and sim in SIMULATIONS and sim != "hybrid_force":
            fail("baseline", f"only for hybrid_force and suite scenarios (this sweep runs {sim})")
        pm = raw.get("plot_metrics")
        if pm is not None:
            if not isinstance(pm, list) or not all(isinstance(p, str) and p for p in pm):
                fail("plot_metrics", f"{pm!r}; expected a list of metric names or prefixes")
            out.plot_metrics = list(pm)
        return out

    @classmethod
    def load(cls, filename: str | Path) -> Sweep:
        path = Path(filename)
        if not path.is_file():
            raise FileNotFoundError(f"sweep: no such file {str(filename)!r}")
        try:
            raw = yaml.safe_load(path.read_text())
        except yaml.YAMLError as e:
            raise SweepError(f"sweep {str(filename)!r} is not valid YAML: {str(e).splitlines()[0]}") from None
        return cls.from_dict(raw, where=repr(str(filename)), base_dir=path.parent)

    @property
    def swept_keys(self) -> list[str]:
        return list(self.grid) + list(self.random)


def _check_key(key: object, where: str, fail) -> None:
    parts = key.split(".") if isinstance(key, str) else []
    if not parts or not all(p.isidentifier() for p in parts):
        fail(where, "expected a dotted scenario key such as gauges.white_noise_stddev")
    if key in ("name", "output_folder", "random_seed", "simulation_duration"):
        fail(where, "set by the sweep itself (use `seeds`, `duration`, `-o`)")


@dc.dataclass
class RunSpec:
    """One run of a sweep: its index, seed, swept values and scenario (YAML text, `yaml_dump_typed`)."""

    index: int
    seed: int
    params: dict[str, typing.Any]
    scenario_yaml: str

    @property
    def name(self) -> str:
        return f"run{self.index:04d}"


def _nested(dotted: dict[str, typing.Any]) -> dict:
    out: dict = {}
    for key, value in dotted.items():
        node = out
        *head, last = key.split(".")
        for part in head:
            node = node.setdefault(part, {})
            if not isinstance(node, dict):
                raise SweepError(f"sweep: {key}: a value is also given for a key above it")
        node[last] = value
    return out


def _draw(rng: np.random.Generator, dist: dict) -> typing.Any:
    ((kind, arg),) = dist.items()
    if kind == "uniform":
        return float(rng.uniform(arg[0], arg[1]))
    if kind == "log_uniform":
        return float(np.exp(rng.uniform(np.log(arg[0]), np.log(arg[1]))))
    return arg[int(rng.integers(len(arg)))]


def base_scenario(sweep: Sweep):
    """(the sweep's base scenario, the extra keys its runs may set, a function scheduling a run's scenario): the
    simulation's embedded default layered with the sweep's scenario file, or the suite scenario before its task."""
    from flexdrake.station.hybrid_force_run import load
    from flexdrake.station.scenario import load_scenario

    if sweep.simulation not in SIMULATIONS:
        from flexdrake.station.contact_tasks import TASK_EXTRA_KEYS, contact_schedule
        from flexdrake.station.suite import load_suite_scenario

        entry = load_suite_scenario(sweep.simulation)
        base = load_scenario(data=entry.base_yaml)
        return base, set(TASK_EXTRA_KEYS[entry.task]), lambda scenario: contact_schedule(scenario, entry.task)
    module = importlib.import_module(SIMULATIONS[sweep.simulation])
    args = _Args(scenario=sweep.scenario, scenario_name=sweep.scenario_name, output_folder=None, duration=None)
    base = load(args, module.DEFAULT_SCENARIO, module.EXTRA_KEYS)
    return base, set(base.extra) | set(module.EXTRA_KEYS), lambda scenario: scenario


@dc.dataclass
class _Args:
    scenario: str | None
    scenario_name: str | None
    output_folder: str | None
    duration: float | None


def expand(sweep: Sweep) -> list[RunSpec]:
    """Every run of the sweep (grid × draws × seeds), each scenario built and checked here, before any run."""
    from pydrake.common.yaml import yaml_dump_typed

    from flexdrake.station.scenario import load_scenario

    base, allowed_extra, schedule = base_scenario(sweep)
    seeds = sweep.seeds if sweep.seeds is not None else [base.random_seed]
    rng = np.random.default_rng(sweep.random_seed)
    draws = [{key: _draw(rng, dist) for key, dist in sweep.random.items()} for _ in range(sweep.draws)] or [{}]
    combos = list(itertools.product(*sweep.grid.values())) if sweep.grid else [()]
    runs: list[RunSpec] = []
    for combo in combos:
        for drawn in draws:
            params = dict(zip(sweep.grid, combo, strict=True)) | drawn
            for key in params:
                if key.startswith("extra.") and key.split(".")[1] not in allowed_extra:
                    raise SweepError(
                        f"sweep {sweep.source}: {key}: {sweep.simulation} reads no such extra key; it reads "
                        f"{sorted(allowed_extra)}"
                    )
            for seed in seeds:
                index = len(runs)
                overlay = _nested(params) | {"name": f"run{index:04d}", "random_seed": seed}
                if sweep.duration is not None:
                    overlay["simulation_duration"] = sweep.duration
                try:
                    scenario = schedule(load_scenario(data=yaml.safe_dump(overlay), defaults=base))
                    scenario.validate()
                except ValueError as e:
                    where = ", ".join(f"{k}={v!r}" for k, v in params.items()) or "the base scenario"
                    raise SweepError(f"sweep {sweep.source}: run with {where}, seed {seed}: {e}") from None
                runs.append(RunSpec(index, seed, params, yaml_dump_typed(scenario)))
    return runs


def run_one(simulation: str, scenario_yaml: str, record: bool, baseline: bool) -> dict:
    """One run, in a worker: loads the scenario from its YAML text, runs it with its outputs in a temporary folder,
    returns {"status": "ok", "summary", "wall_time_s"} or {"status": "failed", "error", "traceback"}."""
    start = time.perf_counter()
    try:
        import matplotlib

        matplotlib.use("Agg")
        from flexdrake.station.scenario import load_scenario

        if simulation in SIMULATIONS:
            module = importlib.import_module(SIMULATIONS[simulation])
            scenario = load_scenario(data=scenario_yaml)
            kwargs = {"baseline": baseline} if simulation == "hybrid_force" else {}
            with tempfile.TemporaryDirectory(prefix="flexdrake-sweep-") as tmp:
                scenario.output_folder = tmp
                summary = module.run(scenario, quiet=True, record=record, live=False, plots=False, **kwargs)
            summary.pop("output_folder", None)
        else:
            from flexdrake.station.suite import run_for_sweep

            summary = run_for_sweep(simulation, scenario_yaml, record=record, baseline=baseline)
        return {"status": "ok", "summary": _plain(summary), "wall_time_s": time.perf_counter() - start}
    except Exception as e:  # a failed run is a result, not the end of the sweep
        return failed_result(e, start)


def failed_result(error: Exception, start: float) -> dict:
    """A task's result for an exception (in the worker, inside its `except`): one-line error, short traceback."""
    return {
        "status": "failed",
        "error": f"{type(error).__name__}: {' '.join(str(error).split())}",
        "traceback": traceback.format_exc(limit=8),
        "wall_time_s": time.perf_counter() - start,
    }


def _plain(x):
    """JSON-ready copy: numpy arrays and scalars as lists and numbers."""
    if isinstance(x, dict):
        return {str(k): _plain(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_plain(v) for v in x]
    if isinstance(x, np.ndarray):
        return _plain(x.tolist())
    if isinstance(x, np.generic):
        return x.item()
    return x


def flatten(summary: dict, prefix: str = "") -> dict[str, float | int | bool | None]:
    """The numbers of a run's summary, keyed by dotted paths (list items by index). A hybrid_force summary's `runs`
    level is dropped (`flexdrake.slide_...`, `baseline.slide_...`); strings are left out."""
    if not prefix and isinstance(summary.get("runs"), dict):
        summary = {k: v for k, v in summary.items() if k not in ("runs", "phases")} | summary["runs"]
    out: dict = {}
    items = summary.items() if isinstance(summary, dict) else enumerate(summary)
    for key, value in items:
        name = f"{prefix}{key}"
        if isinstance(value, (dict, list)):
            out.update(flatten(value, name + "."))
        elif value is None or isinstance(value, (bool, int, float)):
            out[name] = value
    return out


class Progress:
    """A one-line progress bar on a stream (redrawn in place on a terminal, a line per run otherwise)."""

    def __init__(self, total: int, stream: typing.TextIO | None = None, quiet: bool = False, label: str = "sweep"):
        self.total, self.done, self.failed = total, 0, 0
        self.label = label
        self.stream = stream or sys.stderr
        self.quiet = quiet
        self.start = time.perf_counter()
        self.tty = hasattr(self.stream, "isatty") and self.stream.isatty()
        self.draw()

    def update(self, ok: bool) -> None:
        self.done += 1
        self.failed += 0 if ok else 1
        self.draw()

    def draw(self) -> None:
        if self.quiet:
            return
        width = 30
        filled = int(width * self.done / max(self.total, 1))
        failed = f", {self.failed} failed" if self.failed else ""
        line = (f"{self.label} [{'#' * filled}{'.' * (width - filled)}] {self.done}/{self.total} runs{failed} "
                f"{time.perf_counter() - self.start:.1f} s")  # fmt: skip
        if self.tty:
            self.stream.write("\r" + line + ("\n" if self.done == self.total else ""))
        elif self.done:
            self.stream.write(line + "\n")
        self.stream.flush()


def ray_init_arguments(address: str | None, workers: int) -> dict:
    """`ray.init`'s keyword arguments for a sweep: a new local Ray of `workers` CPUs, or the Ray at `address`. Joining
    one by address, the workers get this process's `GLIBC_TUNABLES` (the allocator setting `./run` exports,
    docs/simulation.md section 3) through the job's runtime environment: a cluster's workers are started by its own
    nodes, not from this process's environment, and glibc reads the variable only when a process starts."""
    kwargs: dict = {"include_dashboard": False, "log_to_driver": False, "configure_logging": False}
    if not address:
        return {"address": "local", "num_cpus": workers, **kwargs}
    tunables = os.environ.get("GLIBC_TUNABLES")
    if tunables:
        kwargs["runtime_env"] = {"env_vars": {"GLIBC_TUNABLES": tunables}}
    return {"address": address, **kwargs}


def run_tasks_on_ray(
    function: typing.Callable[..., dict],
    jobs: list[tuple],
    *,
    workers: int,
    address: str | None = None,
    quiet: bool = False,
    label: str = "sweep",
) -> tuple[list[dict], dict]:
    """Runs `function(*job)` for every job on Ray, at most `workers` at a time; returns (results in job order,
    engine info). Each result is a dict with a "status" ("ok" or "failed"); a worker that dies or a task Ray fails
    gives {"status": "failed", "error"}. A new local Ray (`ray.init(address="local", num_cpus=workers)`: not one that
    `ray start` left running, which a bare `ray.init()` would join) unless `address` (any of Ray's
    forms: "auto", "HOST:PORT", "ray://HOST:PORT"). Ctrl-C cancels the pending tasks and re-raises."""
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
    import ray

    started_here = not ray.is_initialized()
    if started_here:
        ray.init(**ray_init_arguments(address, workers))
    info = {"engine": "ray", "engine_version": ray.__version__, "workers": workers, "address": address or "local"}
    task = ray.remote(num_cpus=1, max_retries=0)(function)
    results: list[dict | None] = [None] * len(jobs)
    pending: dict = {}
    queue = list(enumerate(jobs))
    progress = Progress(len(jobs), quiet=quiet, label=label)
    try:
        while queue or pending:
            while queue and len(pending) < workers:
                index, job = queue.pop(0)
                pending[task.remote(*job)] = index
            ready, _ = ray.wait(list(pending), num_returns=1)
            for ref in ready:
                index = pending.pop(ref)
                try:
                    result = ray.get(ref)
                except Exception as e:  # the worker died, or Ray failed the task
                    result = {"status": "failed", "error": f"{type(e).__name__}: {' '.join(str(e).split())[:500]}"}
                results[index] = result
                progress.update(result["status"] == "ok")
    except KeyboardInterrupt:
        for ref in pending:
            ray.cancel(ref, force=True)
        raise
    finally:
        if started_here:
            ray.shutdown()
    return typing.cast(list[dict], results), info


@contextlib.contextmanager
def local_ray_head(*, num_cpus: int, timeout: float = 60.0) -> typing.Iterator[str]:
    """A Ray of its own on this machine for the duration of the block, as `ray start --head --num-cpus N` would
    start one (its own session, on 127.0.0.1, a free port, no dashboard); yields its address for `--address` /
    `run_tasks_on_ray(address=)`. For a session of many sweeps in Python, and for the tests and benchmarks: the
    sweeps then skip Ray's start and stop (docs/simulation.md). Stopped at the end by signalling its own process
    group (not `ray stop`, which would stop every Ray on the machine)."""
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    command = [sys.executable, "-m", "ray.scripts.scripts", "start", "--head", "--block", f"--port={port}",
               f"--num-cpus={num_cpus}", "--node-ip-address=127.0.0.1", "--include-dashboard=false",
               "--disable-usage-stats"]  # fmt: skip
    env = {**os.environ, "RAY_USAGE_STATS_ENABLED": "0"}
    head = subprocess.Popen(
        command, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True, env=env
    )
    address = f"127.0.0.1:{port}"
    try:
        import ray

        deadline = time.monotonic() + timeout
        while True:  # up once a driver can connect
            try:
                ray.init(address=address, include_dashboard=False, log_to_driver=False, configure_logging=False)
                ray.shutdown()
                break
            except Exception:
                if head.poll() is not None or time.monotonic() > deadline:
                    raise RuntimeError(f"local_ray_head: `ray start --head` on port {port} did not start") from None
                time.sleep(0.2)
        yield address
    finally:
        for sig in (signal.SIGTERM, signal.SIGKILL):
            try:
                os.killpg(head.pid, sig)
                head.wait(timeout=10.0)
                break
            except ProcessLookupError:
                break
            except subprocess.TimeoutExpired:
                continue


def run_ray(
    sweep: Sweep,
    runs: list[RunSpec],
    *,
    workers: int,
    address: str | None = None,
    quiet: bool = False,
) -> tuple[list[dict], dict]:
    """Runs the sweep's `runs` on Ray (`run_tasks_on_ray`); returns (results in run order, engine info)."""
    jobs = [(sweep.simulation, spec.scenario_yaml, sweep.record, sweep.baseline) for spec in runs]
    return run_tasks_on_ray(run_one, jobs, workers=workers, address=address, quiet=quiet)


def run_sequential(sweep: Sweep, runs: list[RunSpec], *, quiet: bool = False) -> tuple[list[dict], dict]:
    """The same runs one after another in this process (for comparison: benchmarks/bench_sweep.py)."""
    progress = Progress(len(runs), quiet=quiet)
    results = []
    for spec in runs:
        results.append(run_one(sweep.simulation, spec.scenario_yaml, sweep.record, sweep.baseline))
        progress.update(results[-1]["status"] == "ok")
    return results, {"engine": "sequential", "engine_version": None, "workers": 1, "address": None}


def _cell(value) -> str:
    if value is None:
        return ""
    if isinstance(value, (list, dict)):
        return json.dumps(value)
    return repr(value) if isinstance(value, float) else str(value)


def results_table(sweep: Sweep, runs: list[RunSpec], results: list[dict]) -> tuple[list[str], list[dict]]:
    """(columns, rows) of results.csv."""
    rows, metric_names = [], {}
    for spec, result in zip(runs, results, strict=True):
        metrics = flatten(result.get("summary") or {})
        metric_names.update(dict.fromkeys(metrics))
        rows.append({"run": spec.name, "seed": spec.seed, **spec.params, "status": result["status"], **metrics})
    return ["run", "seed", *sweep.swept_keys, "status", *metric_names], rows


def _as_number(value) -> float | None:
    while isinstance(value, list) and len(value) == 1:
        value = value[0]
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return None
    return float(value)


def plot_results(sweep: Sweep, columns: list[str], rows: list[dict], folder: Path) -> list[str]:
    """plots/METRIC__vs__KEY.png: each numeric metric against each swept key (a point per run, the mean over the
    seeds joined). Returns the file names."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    keys = sweep.swept_keys
    metrics = [c for c in columns[len(keys) + 3 :]]
    if sweep.plot_metrics is not None:
        metrics = [m for m in metrics if any(m == p or m.startswith(p) for p in sweep.plot_metrics)]
    folder.mkdir()
    written = []
    for metric in metrics:
        ys = [_as_number(r.get(metric)) for r in rows]
        if all(y is None for y in ys):
            continue
        for key in keys:
            values = [r[key] for r in rows]
            xs = [_as_number(v) for v in values]
            categorical = any(x is None for x in xs)
            if categorical:
                labels = list(dict.fromkeys(json.dumps(v) for v in values))
                xs = [float(labels.index(json.dumps(v))) for v in values]
            fig, ax = plt.subplots(figsize=(6, 4))
            pts = [(x, y) for x, y in zip(xs, ys, strict=True) if y is not None]
            ax.plot([p[0] for p in pts], [p[1] for p in pts], "o", color="tab:blue", alpha=0.6, label="runs")
            means = {}
            for x, y in pts:
                means.setdefault(x, []).append(y)
            mx = sorted(means)
            ax.plot(mx, [float(np.mean(means[x])) for x in mx], "-", color="black", lw=1.0, label="mean over seeds")
            if categorical:
                ax.set_xticks(range(len(labels)), labels, rotation=20, fontsize=7)
            ax.set_xlabel(key)
            ax.set_ylabel(metric, fontsize=8)
            ax.set_title(f"{sweep.simulation}: {metric} vs {key}", fontsize=9)
            ax.legend(fontsize=7)
            fig.tight_layout()
            name = f"{_safe(metric)}__vs__{_safe(key)}.png"
            fig.savefig(folder / name, dpi=90)
            plt.close(fig)
            written.append(name)
    return written


def _safe(name: str) -> str:
    return "".join(c if c.isalnum() or c in "._-" else "_" for c in name)[:120]


def write_outputs(
    out: Path, sweep: Sweep, runs: list[RunSpec], results: list[dict], info: dict, *, wall_time_s: float,
    sweep_text: str,
) -> None:  # fmt: skip
    """results.csv, sweep.json and plots/, into `out` atomically (complete or absent)."""
    columns, rows = results_table(sweep, runs, results)
    check_result_folder(out, marker="sweep.json")  # again, just before the swap
    with atomic_folder(out) as folder:
        buffer = io.StringIO()
        writer = csv.DictWriter(buffer, fieldnames=columns, lineterminator="\n")
        writer.writeheader()
        for row in rows:
            writer.writerow({c: _cell(row.get(c)) for c in columns})
        (folder / "results.csv").write_text(buffer.getvalue())
        plots = plot_results(sweep, columns, rows, folder / "plots")
        record = {
            **info,
            "simulation": sweep.simulation,
            "sweep_file": sweep.source,
            "sweep": yaml.safe_load(sweep_text) if sweep_text else None,
            "swept_keys": sweep.swept_keys,
            "wall_time_s": wall_time_s,
            "runs_ok": sum(r["status"] == "ok" for r in results),
            "runs_failed": sum(r["status"] != "ok" for r in results),
            "plots": plots,
            "runs": [
                {
                    "run": spec.name,
                    "seed": spec.seed,
                    "params": spec.params,
                    "status": result["status"],
                    "error": result.get("error"),
                    "wall_time_s": result.get("wall_time_s"),
                }
                for spec, result in zip(runs, results, strict=True)
            ],
        }
        (folder / "sweep.json").write_text(json.dumps(record, indent=2, sort_keys=True, default=str) + "\n")


def sweep_main(filename: str, *, out: str | None, workers: int, address: str | None, quiet: bool = False) -> dict:
    """The `flexdrake sweep` command: load, expand, run on Ray, write. Returns sweep.json's record summary."""
    if workers < 1:
        raise SweepError(f"--workers={workers}; expected at least 1")
    sweep = Sweep.load(filename)
    runs = expand(sweep)
    target = Path(out) if out else Path("out") / "sweeps" / Path(filename).stem
    check_result_folder(target, marker="sweep.json")  # an existing folder is replaced only if it is a sweep's
    start = time.perf_counter()
    results, info = run_ray(sweep, runs, workers=workers, address=address, quiet=quiet)
    wall = time.perf_counter() - start
    write_outputs(target, sweep, runs, results, info, wall_time_s=wall, sweep_text=Path(filename).read_text())
    failed = [(spec.name, r["error"]) for spec, r in zip(runs, results, strict=True) if r["status"] != "ok"]
    return {"output": str(target.resolve()), "runs": len(runs), "failed": failed, "wall_time_s": wall, **info}
