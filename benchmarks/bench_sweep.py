"""Speed of a sweep on Ray (`flexdrake.station.sweep`): a 4-run hybrid_force sweep (2 noise levels × 2 seeds,
flexdrake's run only, no recording) on 2 Ray workers against the same 4 runs one after another in this process.

Two Ray set-ups, both end to end for the sweep (the workers' start and imports, the runs, the disconnect):
- **local** (the default of `flexdrake sweep`): the sweep starts its own Ray (`ray.init(num_cpus=workers)`) and
  stops it (`ray.shutdown`), both timed;
- **running**: a local Ray started once beforehand, as `ray start --head --num-cpus 2` would (not timed), the
  sweep given its address (`--address`): what a session of many sweeps pays per sweep.
The sequential time is the cheaper baseline: the runs in a process that has already imported everything (the
scenarios are built by `expand` before any is timed). Target (issue 13): Ray / sequential <= 0.65 with 2 workers
(ideal 0.5). The runs are the main job's whole schedule (16.8 s simulated, ~4 s each) unless `--duration` shortens
them. Ray's own fixed cost when the sweep starts it (measured: `ray.init` 2-3 s, the workers' imports ~1 s in
parallel, `ray.shutdown` 1.1-1.3 s) is a full run's time: no sweep of 4 such runs that starts its own Ray can meet
the target; with Ray already running only the workers' start and imports remain.

    ./run python -m benchmarks.bench_sweep [--duration S] [--workers 2]
"""

from __future__ import annotations

import argparse
import time

from benchmarks._common import print_table, write_json
from flexdrake.station.sweep import Sweep, expand, local_ray_head, run_ray, run_sequential

TARGET = 0.65


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument(
        "--duration", type=float, default=None, help="simulated time of each run (s; default the whole schedule)"
    )
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args(argv)
    spec = {
        "simulation": "hybrid_force",
        "seeds": [1, 2],
        "grid": {"gauges.white_noise_stddev": [[1.0e-6], [5.0e-6]]},
        "baseline": False,
    }
    if args.duration is not None:
        spec["duration"] = args.duration
    sweep = Sweep.from_dict(spec, where="bench_sweep")
    runs = expand(sweep)
    start = time.perf_counter()
    seq, _ = run_sequential(sweep, runs, quiet=True)
    t_seq = time.perf_counter() - start
    start = time.perf_counter()
    local, info = run_ray(sweep, runs, workers=args.workers, quiet=True)
    t_local = time.perf_counter() - start
    with local_ray_head(num_cpus=args.workers) as address:
        start = time.perf_counter()
        running, _ = run_ray(sweep, runs, workers=args.workers, address=address, quiet=True)
        t_running = time.perf_counter() - start
    ok = all(r["status"] == "ok" for r in seq + local + running)
    rows, cases = [["sequential", 1, t_seq, sum(r["wall_time_s"] for r in seq) / len(seq), 1.0, ""]], {}
    for label, wall, results in (("local", t_local, local), ("running", t_running, running)):
        ratio = wall / t_seq
        passed = ok and ratio <= TARGET
        mean_run = sum(r["wall_time_s"] for r in results) / len(results)
        rows.append([f"ray {info['engine_version']}, {label}", args.workers, wall, mean_run, ratio,
                     "pass" if passed else "FAIL"])  # fmt: skip
        cases[label] = {"ray_s": wall, "ratio": ratio, "passed": passed}
    print_table(
        f"4-run sweep ({'the whole schedule' if args.duration is None else f'{args.duration:g} s'} each): Ray with "
        f"{args.workers} workers (started by the sweep: local; already running: running) vs in sequence",
        ["engine", "workers", "wall (s)", "mean run (s)", "ratio", f"<= {TARGET}"],
        rows,
    )
    results = {
        "runs": len(runs),
        "duration_s": args.duration,
        "workers": args.workers,
        "engine_version": info["engine_version"],
        "sequential_s": t_seq,
        "ray_s": t_local,
        "ratio": cases["local"]["ratio"],
        "target": TARGET,
        "all_runs_ok": ok,
        "passed": cases["local"]["passed"],
        "running_ray": cases["running"],
    }
    write_json("sweep", results)
    return results


if __name__ == "__main__":
    main()
