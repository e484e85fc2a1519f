"""The `flexdrake` command line.

    flexdrake estimate LINK.yaml STRAINS.csv [-o OUT.csv] [--order first|second|exact]
                       [--selfweight none|tare|model] [--tare-rows K]
    flexdrake demo

`estimate` streams a recorded gauge log (any size, bounded memory) through the core estimator; `demo` estimates the
paper's two load cases against the exact rod and prints the accuracy table.
"""

from __future__ import annotations

import argparse
import contextlib
import csv
import sys
from collections.abc import Iterator

import numpy as np

from flexdrake.estimator import ORDERS, SELFWEIGHT_MODES, LinkEstimator
from flexdrake.gauge_log import OUTPUT_COLUMNS, GaugeLogChunk, GaugeLogError, read_gauge_log, write_estimates
from flexdrake.params import FlexibleLinkParams

__all__ = ["main"]


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="flexdrake", description=__doc__.split("\n\n")[0])
    sub = p.add_subparsers(dest="command", required=True)
    e = sub.add_parser("estimate", help="estimate endpoint pose and wrench from a recorded gauge log")
    e.add_argument("link", help="link parameter file (YAML), e.g. models/links/paper_link.yaml")
    e.add_argument("strains", help="gauge log (CSV): optional t, eps_alpha_i, eps_y_i, eps_z_i[, g_x, g_y, g_z]")
    e.add_argument("-o", "--output", help="output CSV (default: standard output)")
    e.add_argument("--order", choices=ORDERS, default="second", help="pose order (default: second)")
    e.add_argument("--selfweight", choices=SELFWEIGHT_MODES, default="none", help="self-weight handling")
    e.add_argument(
        "--tare-rows", type=int, default=None, metavar="K", help="tare: the mean of the first K rows is unloaded"
    )
    sub.add_parser("demo", help="the paper's two load cases against the exact rod: accuracy table")
    return p


def _with_tare(chunks: Iterator[GaugeLogChunk], k: int, path: str) -> tuple[np.ndarray, Iterator[GaugeLogChunk]]:
    """Reads ahead until the first k rows are seen; returns their per-channel mean and the full chunk stream."""
    seen: list[GaugeLogChunk] = []
    count = 0
    for chunk in chunks:
        seen.append(chunk)
        count += chunk.t.shape[0]
        if count >= k:
            break
    if count < k:
        raise GaugeLogError(f"{path}: --tare-rows {k} but the file has only {count} data rows")
    rows = np.concatenate([c.strains for c in seen])[:k]
    with np.errstate(invalid="ignore"):
        tare = np.nanmean(rows, axis=0) if np.isfinite(rows).any() else np.full(rows.shape[1:], np.nan)

    def stream() -> Iterator[GaugeLogChunk]:
        yield from seen
        yield from chunks

    return tare, stream()


def _estimate(args: argparse.Namespace) -> int:
    link = FlexibleLinkParams.from_yaml(args.link)
    if args.selfweight == "tare" and (args.tare_rows is None or args.tare_rows < 1):
        raise GaugeLogError(f"--selfweight tare needs --tare-rows K with K >= 1, got {args.tare_rows!r}")
    estimator = LinkEstimator(link, order=args.order, selfweight=args.selfweight)
    chunks = read_gauge_log(args.strains, link.num_stations, need_gravity=args.selfweight == "model")
    tare = None
    if args.selfweight == "tare":
        tare, chunks = _with_tare(chunks, args.tare_rows, args.strains)
    with contextlib.ExitStack() as stack:
        out = sys.stdout if args.output is None else stack.enter_context(open(args.output, "w", newline=""))
        writer = csv.writer(out, lineterminator="\n")
        writer.writerow(OUTPUT_COLUMNS)
        for chunk in chunks:
            est = estimator.estimate(chunk.strains, gravity_C0=chunk.gravity_C0, tare_strains=tare)
            write_estimates(writer, chunk.t, est)
    return 0


def _demo() -> int:
    from flexdrake import paper
    from flexdrake.paper_study import accuracy_rows, format_accuracy_table, paper_load_solution

    link = FlexibleLinkParams()
    cases = {f"paper {m} kg": paper_load_solution(link, m) for m in paper.PAPER_MASSES}
    print("flexdrake: the paper's static tests (Gu & Piedboeuf, Tables 1-2) against the exact Kirchhoff rod")
    print("estimate vs truth, noise-free strains at the four stations, selfweight 'none':\n")
    print(format_accuracy_table(accuracy_rows(link, cases)))
    return 0


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    try:
        if args.command == "estimate":
            return _estimate(args)
        return _demo()
    except (GaugeLogError, ValueError, FileNotFoundError) as e:
        print(f"flexdrake: error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
