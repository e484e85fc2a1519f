"""The `flexdrake` command: `sweep` here (it runs simulations, so it lives in the station), `estimate` and `demo`
delegated to `flexdrake.core.cli` (the core's command line, no pydrake).

    flexdrake sweep SWEEP.yaml [-o OUT] [--workers N] [--address ADDR] [--quiet]
    flexdrake suite [--controller MODULE:FACTORY] [--sensing flexdrake|baseline] [--scenarios NAMES] [--suite DIR]
                    [-o OUT] [--workers N] [--address ADDR] [--no-recording] [--quiet]
"""

from __future__ import annotations

import argparse
import os
import sys
import typing

from flexdrake.core import cli as core_cli


def _sweep_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="flexdrake sweep",
        description="Runs a simulation over a grid of scenario keys × seeds, in parallel on Ray; writes "
        "OUT/results.csv, OUT/sweep.json and OUT/plots/ (see flexdrake.station.sweep for the sweep file).",
    )
    parser.add_argument("sweep_file", metavar="SWEEP.yaml", help="the sweep file")
    parser.add_argument("-o", "--output", metavar="OUT", help="output folder (default out/sweeps/<sweep file's stem>)")
    parser.add_argument(
        "--workers", type=int, default=os.cpu_count() or 1, help="runs at a time (default: the machine's cores)"
    )
    parser.add_argument(
        "--address",
        help="a Ray cluster to run on, in any of Ray's forms ('auto', HOST:PORT, ray://HOST:PORT); default: a local "
        "Ray with --workers CPUs",
    )
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    return parser


def _guarded(parser: argparse.ArgumentParser, run: typing.Callable[[], dict]) -> dict | int:
    """`run()`'s result, or the exit status after a one-line error (2: bad input or output; 130: Ctrl-C, nothing
    written)."""
    try:
        return run()
    except (ValueError, OSError) as e:
        print(f"{parser.prog}: error: {' '.join(str(e).split())}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"{parser.prog}: interrupted (nothing written)", file=sys.stderr)
        return 130


def _sweep(argv: list[str]) -> int:
    from flexdrake.station.sweep import sweep_main

    parser = _sweep_parser()
    args = parser.parse_args(argv)
    done = _guarded(
        parser,
        lambda: sweep_main(
            args.sweep_file, out=args.output, workers=args.workers, address=args.address, quiet=args.quiet
        ),
    )
    if isinstance(done, int):
        return done
    for name, error in done["failed"]:
        print(f"{name} failed: {error}", file=sys.stderr)
    print(
        f"sweep: {done['runs']} runs ({len(done['failed'])} failed) on {done['engine']} {done['engine_version']}, "
        f"{done['workers']} workers, {done['wall_time_s']:.1f} s; outputs: {done['output']}"
    )
    return 1 if done["failed"] else 0


def _suite_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="flexdrake suite",
        description="Runs the test bench's standard suite of contact scenarios (flexdrake/station/suite/) with a "
        "controller, in parallel on Ray; writes OUT/scorecard.json, OUT/scorecard.md and OUT/<scenario>/ (summary, "
        "plots, recording, log). Exit status 0 if every scenario passed, 1 if any failed.",
    )
    parser.add_argument(
        "--controller",
        metavar="MODULE:FACTORY",
        help="the controller factory (flexdrake.control.controller_factory: factory(setup) -> System); default "
        "flexdrake's reference hybrid controller",
    )
    parser.add_argument(
        "--sensing",
        choices=("flexdrake", "baseline"),
        default="flexdrake",
        help="the estimates fed to the controller: flexdrake's, or the baselines' (rigid link + wrist F/T)",
    )
    parser.add_argument("--scenarios", metavar="NAMES", help="comma-separated scenario names (default: all)")
    parser.add_argument(
        "--suite",
        metavar="DIR",
        help="a folder of suite scenario files to run instead of the standard suite (the format: flexdrake.station."
        "suite)",
    )
    parser.add_argument("-o", "--output", metavar="OUT", help="output folder (default out/suite)")
    parser.add_argument(
        "--workers", type=int, default=os.cpu_count() or 1, help="scenarios at a time (default: the machine's cores)"
    )
    parser.add_argument("--address", help="a Ray cluster to run on ('auto', HOST:PORT, ray://HOST:PORT)")
    parser.add_argument("--no-recording", action="store_true", help="skip the Meshcat recordings")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    return parser


def _suite(argv: list[str]) -> int:
    from flexdrake.station.suite import suite_main

    parser = _suite_parser()
    args = parser.parse_args(argv)
    if args.workers < 1:
        parser.error(f"--workers={args.workers}; expected at least 1")
    names = [n.strip() for n in args.scenarios.split(",") if n.strip()] if args.scenarios else None
    card = _guarded(
        parser,
        lambda: suite_main(
            controller=args.controller,
            sensing=args.sensing,
            scenarios=names,
            out=args.output,
            workers=args.workers,
            address=args.address,
            record=not args.no_recording,
            quiet=args.quiet,
            directory=args.suite,
        ),
    )
    if isinstance(card, int):
        return card
    for name, result in card["scenarios"].items():
        verdict = "pass" if result["pass"] else ("ERROR " + result["error"] if "error" in result else "FAIL")
        failed = f" ({', '.join(result['failed'])})" if result.get("failed") else ""
        print(f"{name:20s} {verdict}{failed}")
    print(
        f"suite: {card['passed']}/{len(card['scenarios'])} passed, sensing {card['sensing']}, "
        f"{card['wall_time_s']:.0f} s; outputs: {card['output']}"
    )
    return 0 if card["passed"] == len(card["scenarios"]) else 1


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    if argv and argv[0] == "sweep":
        return _sweep(argv[1:])
    if argv and argv[0] == "suite":
        return _suite(argv[1:])
    if argv and argv[0] in ("-h", "--help"):
        code = 0
        try:
            core_cli.main(argv)
        except SystemExit as e:
            code = e.code if isinstance(e.code, int) else 0
        print(
            "\nalso:\n  sweep        a simulation over a grid of scenario keys x seeds, on Ray (flexdrake sweep -h)"
            "\n  suite        the test bench: the standard contact scenarios, scored (flexdrake suite -h)"
        )
        return code
    return core_cli.main(argv)


if __name__ == "__main__":
    sys.exit(main())
