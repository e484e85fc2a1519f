"""The test bench's suite: its wall time on a local Ray with 2 workers, and what each sensing passes.

Runs `flexdrake suite` (the standard suite, the reference controller, recordings on) with flexdrake's sensing and
then with the baselines' (rigid link + wrist F/T), end to end: Ray's start-up, every scenario, the scorecard. Target:
each suite run ≤ 10 minutes with 2 workers (issue 13). The table gives, per scenario, pass/fail for each sensing and
the metrics that decided it, so that the scorecard shows where the baseline falls short.

    ./run python -m benchmarks.bench_suite [--workers 2] [--no-recording]
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

from benchmarks._common import print_table, write_json
from flexdrake.station.suite import suite_main

TARGET_S = 600.0


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--no-recording", action="store_true")
    args = parser.parse_args(argv)
    cards = {}
    with tempfile.TemporaryDirectory(prefix="bench-suite-") as tmp:
        for sensing in ("flexdrake", "baseline"):
            cards[sensing] = suite_main(
                sensing=sensing,
                out=str(Path(tmp) / sensing),
                workers=args.workers,
                record=not args.no_recording,
                quiet=True,
            )
    names = list(cards["flexdrake"]["scenarios"])
    rows = []
    for name in names:
        row = [name]
        for sensing in ("flexdrake", "baseline"):
            result = cards[sensing]["scenarios"][name]
            if "error" in result:
                row.append("error: " + result["error"][:60])
            else:
                row.append("pass" if result["pass"] else "FAIL " + ",".join(result["failed"]))
        rows.append(row)
    print_table("the suite: pass/fail per sensing (the reference controller)", ["scenario", "flexdrake", "baseline"],
                rows)  # fmt: skip
    timing = [[s, cards[s]["wall_time_s"], cards[s]["passed"], len(names), cards[s]["wall_time_s"] <= TARGET_S]
              for s in cards]  # fmt: skip
    print_table(f"wall time on {args.workers} workers (target <= {TARGET_S:.0f} s)",
                ["sensing", "wall (s)", "passed", "scenarios", "within target"], timing)  # fmt: skip
    passed = all(cards[s]["wall_time_s"] <= TARGET_S for s in cards)
    print(f"target suite <= {TARGET_S:.0f} s on {args.workers} workers: {'PASS' if passed else 'FAIL'}")
    results = {
        "workers": args.workers,
        "recording": not args.no_recording,
        "target_s": TARGET_S,
        "passed": passed,
        "sensings": {
            s: {
                "wall_time_s": cards[s]["wall_time_s"],
                "passed": cards[s]["passed"],
                "scenarios": {n: {"pass": r["pass"], "failed": r.get("failed", [])} for n, r in
                              cards[s]["scenarios"].items()},
            }
            for s in cards
        },
    }  # fmt: skip
    write_json("suite", results)
    return results


if __name__ == "__main__":
    main()
