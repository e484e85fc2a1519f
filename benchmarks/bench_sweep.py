"""Speed of a sweep on Ray (`flexdrake.station.sweep`): a 4-run hybrid_force sweep (2 noise levels × 2 seeds,
flexdrake's run only, no recording) on a local Ray with 2 workers against the same 4 runs one after another in
this process.

The Ray time is end to end: `ray.init`, the workers' start and imports (pydrake), the runs, `ray.shutdown`. The
sequential time is the cheaper baseline: the runs in a process that has already imported everything (the
scenarios are built by `expand` before either is timed). Target: Ray / sequential <= 0.65 (2 workers; ideal 0.5).
The runs are the main job's whole schedule (16.8 s simulated) unless `--duration` shortens them: Ray's fixed cost
(measured here: `ray.init` ~4 s, the workers' imports ~2.4 s in parallel, `ray.shutdown` ~1.3 s) is then a
quarter of a run; on runs of a few seconds it dominates and no engine that starts its own workers can meet the
target.

    ./run python -m benchmarks.bench_sweep [--duration S] [--workers 2]
"""

from __future__ import annotations

import argparse
import time

from benchmarks._common import print_table, write_json
from flexdrake.station.sweep import Sweep, expand, run_ray, run_sequential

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
    par, info = run_ray(sweep, runs, workers=args.workers, quiet=True)
    t_ray = time.perf_counter() - start
    ok = all(r["status"] == "ok" for r in seq + par)
    ratio = t_ray / t_seq
    passed = ok and ratio <= TARGET
    print_table(
        f"4-run sweep ({'the whole schedule' if args.duration is None else f'{args.duration:g} s'} each): Ray with "
        f"{args.workers} workers vs in sequence",
        ["engine", "workers", "wall (s)", "mean run (s)", "ratio"],
        [
            ["sequential", 1, t_seq, sum(r["wall_time_s"] for r in seq) / len(seq), 1.0],
            [f"ray {info['engine_version']}", args.workers, t_ray, sum(r["wall_time_s"] for r in par) / len(par),
             ratio],
        ],
    )  # fmt: skip
    print(f"target ray/sequential <= {TARGET}: {'PASS' if passed else 'FAIL'} ({ratio:.3f}; all runs ok: {ok})")
    results = {
        "runs": len(runs),
        "duration_s": args.duration,
        "workers": args.workers,
        "engine_version": info["engine_version"],
        "sequential_s": t_seq,
        "ray_s": t_ray,
        "ratio": ratio,
        "target": TARGET,
        "all_runs_ok": ok,
        "passed": passed,
    }
    write_json("sweep", results)
    return results


if __name__ == "__main__":
    main()
