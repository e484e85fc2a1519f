"""The `flexdrake` command line.

    flexdrake estimate LINK.yaml STRAINS.csv [-o OUT.csv] [--order first|second|exact]
                       [--selfweight none|tare|model] [--tare-rows K]
                       [--axial-force-prior SIGMA_N|none] [--strain-noise SIGMA_EPS]
                       [--series-error-limit METRES|none] [--false-alarm-rate RATE|none] [--with-std]
                       [--inertia none|imu] [--alpha-time-constant S] [--gyro-prefilter-time-constant S]
    flexdrake demo

The defaults are `EstimatorConfig()`'s, flexdrake's one set of defaults (self-weight modelled from g_x, g_y, g_z;
a 5 N prior on the axial force; large bends integrated exactly; inconsistent readings caught).

`estimate` streams a recorded gauge log (any size, bounded memory) through the core estimator; `demo` estimates the
paper's two load cases against the exact rod and prints the accuracy table. Nothing is written (to standard output
or `-o`) before the log's header and first chunk are read and checked. A file `-o` is written to a temporary file in
its folder (through a symbolic link: the link's target's folder) and renamed into place when complete, so a failed
or interrupted run (Ctrl-C, SIGTERM) leaves a previous result intact and no temporary file; devices and FIFOs
(`-o /dev/null`, `-o /dev/stdout`) are written directly (`flexdrake.core.atomic_output`). Every error is one line on
standard error and exit status 2.
`--inertia imu` removes the link's inertial loads on a moving arm (the body-force model, docs/math.md section 3.8)
with the motion of the clamp read from an IMU at C0 in the log (columns acc_x.. and gyro_x..); the station's other
source, the arm's joint states, needs the arm's kinematic model and is not offered here. The systems' contact gate
(`EstimatorConfig.inertia_contact_force`) is off here: the log's gravity is in the accelerometer's reading, so a
sample held by a contact could not be estimated again with gravity alone.
The axial force F_x is poorly observable from bending and torsion gauges (docs/math.md section 3): `--with-std` adds
each {C0} wrench component's σ for the gauges' noise, and `--axial-force-prior` stops F_x from being amplified noise.
"""

from __future__ import annotations

import argparse
import itertools
import os
import sys
from collections.abc import Iterator

import numpy as np

from flexdrake.core.atomic_output import atomic_text_output
from flexdrake.core.estimator import LinkEstimator
from flexdrake.core.estimator_config import ORDERS, SELFWEIGHT_MODES, EstimatorConfig
from flexdrake.core.gauge_log import (
    MAX_ACCELERATION,
    MAX_ANGULAR_RATE,
    MAX_GRAVITY,
    MAX_STRAIN,
    OUTPUT_COLUMNS,
    STD_COLUMNS,
    GaugeLogChunk,
    GaugeLogError,
    read_gauge_log,
    write_estimates,
)
from flexdrake.core.params import FlexibleLinkParams

__all__ = ["main"]


_ESTIMATE_EPILOG = f"""\
input (comma-separated, UTF-8, a header row naming each column once):
  t                  optional time stamps (s): finite in every row, copied as they are (they
                     need not increase; each row is estimated on its own); else the row index
  eps_alpha_i, eps_y_i, eps_z_i
                     strains (dimensionless) of stations i = 1..N_e; an empty or NaN cell, ±inf or
                     |eps| > {MAX_STRAIN:g} is a missing reading: that station is dropped for the row
  g_x, g_y, g_z      gravity in {{C0}} (m/s²) for --selfweight model: a row whose gravity is
                     missing, not finite or |g| > {MAX_GRAVITY:g} m/s² is estimated as valid = 0
  acc_x, acc_y, acc_z, gyro_x, gyro_y, gyro_z
                     for --inertia imu: an IMU at the clamp, at C0 in {{C0}} axes: the accelerometer's
                     specific force a − g (m/s²; +9.81 up at rest) and the angular velocity (rad/s);
                     t is then required and must increase (α is the filtered difference of ω over t);
                     the accelerometer carries gravity, so g_x, g_y, g_z are not needed (and not
                     used). A row with a missing, non-finite or implausible reading (|acc| >
                     {MAX_ACCELERATION:g} m/s², |gyro| > {MAX_ANGULAR_RATE:g} rad/s) is estimated as valid = 0
Malformed files (a column given twice, a missing column, another delimiter, a cell that is not a number, a
non-finite t, a row of the wrong length, no data rows) are errors: one line naming the file, row and column,
exit status 2, and nothing written."""


_DEFAULTS = EstimatorConfig()
ALPHA_TIME_CONSTANT = 0.005
"""s: the low-pass on dω/dt, as the station's `ClampMotionFromImu`."""
GYRO_PREFILTER_TIME_CONSTANT = 0.005
"""s: the low-pass on ω before its difference, as the station's gyro pre-filter (α then sees a second-order
filter: docs/math.md section 3.8)."""


class _ImuMotion:
    """The clamp's motion [a_C0, ω, α] of each row from the log's IMU columns, streamed chunk by chunk.

    a_C0 is the accelerometer's specific force m = a − g with gravity 0 given to the estimator, so that the body
    force q (g − a_C0) is −q m, exactly the estimator's g_C0 − (m + g_C0) of the station. As in the station, ω is
    first low-passed (time constant τ_p; gain 1 − exp(−Δt/τ_p) per row; the filter starts from the first usable
    reading, where the station's starts from rest) and α is the difference of that ω between consecutive rows over
    their t, low-passed (time constant τ; gain 1 − exp(−Δt/τ) per row), 0 at the first row and after a row without a
    usable ω (both filters restart)."""

    def __init__(self, path: str, time_constant: float, prefilter_time_constant: float = 0.0) -> None:
        if not (np.isfinite(time_constant) and time_constant >= 0):
            raise GaugeLogError(f"--alpha-time-constant {time_constant!r}; expected a time >= 0 (s)")
        if not (np.isfinite(prefilter_time_constant) and prefilter_time_constant >= 0):
            raise GaugeLogError(f"--gyro-prefilter-time-constant {prefilter_time_constant!r}; expected a time >= 0 (s)")
        self._tau_p = prefilter_time_constant
        self._path = path
        self._tau = time_constant
        self._previous: tuple[int, float, np.ndarray] | None = None  # (row, t, ω) of the last row with a usable ω
        self._last: tuple[int, float] | None = None  # (row, t) of the last row
        self._alpha = np.zeros(3)

    def motion(self, chunk: GaugeLogChunk) -> np.ndarray:
        """(T, 9): [a_C0, ω, α] per row, NaN where a reading is missing; GaugeLogError if t does not increase."""
        t, m, omega, rows = chunk.t, chunk.specific_force, chunk.angular_velocity, chunk.row_numbers
        out = np.empty((t.size, 9))
        out[:, :3] = m
        usable = np.all(np.isfinite(omega), axis=1)
        for k in range(t.size):
            if self._last is not None and not t[k] > self._last[1]:
                raise GaugeLogError(
                    f"{self._path}: row {rows[k]}, column 't': {float(t[k])!r} does not increase (row {self._last[0]}: "
                    f"{self._last[1]!r}); --inertia imu differentiates the gyroscope over t"
                )
            self._last = (int(rows[k]), float(t[k]))
            if not usable[k]:
                self._previous = None
                out[k, 3:] = np.nan
                continue
            if self._previous is None:
                self._alpha = np.zeros(3)
                filtered = omega[k].copy()
            else:
                dt = t[k] - self._previous[1]
                pre = 1.0 if self._tau_p == 0 else -np.expm1(-dt / self._tau_p)
                filtered = self._previous[2] + pre * (omega[k] - self._previous[2])
                gain = 1.0 if self._tau == 0 else -np.expm1(-dt / self._tau)
                self._alpha = self._alpha + gain * ((filtered - self._previous[2]) / dt - self._alpha)
            self._previous = (int(rows[k]), float(t[k]), filtered)
            out[k, 3:6] = filtered
            out[k, 6:] = self._alpha
        return out


def _optional_float(text: str) -> float | None:
    """A number, or 'none' (any case) for None: options whose default is a number but that can be switched off."""
    if text.strip().lower() in ("none", "null", "off"):
        return None
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number or 'none'") from None


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="flexdrake", description=__doc__.split("\n\n")[0])
    sub = p.add_subparsers(dest="command", required=True)
    e = sub.add_parser(
        "estimate",
        help="estimate endpoint pose and wrench from a recorded gauge log",
        description="Estimates the endpoint pose and wrench of every row of a recorded gauge log.",
        epilog=_ESTIMATE_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    e.add_argument("link", help="link parameter file (YAML), e.g. models/links/paper_link.yaml")
    e.add_argument("strains", help="gauge log (CSV): optional t, eps_alpha_i, eps_y_i, eps_z_i[, g_x, g_y, g_z]")
    e.add_argument(
        "-o",
        "--output",
        help="output CSV ('-' or omitted: standard output); a file is replaced atomically when complete (keeping "
        "its permissions; through a symbolic link, its target), a device or FIFO is written directly",
    )
    e.add_argument("--order", choices=ORDERS, default=_DEFAULTS.order, help=f"pose order (default: {_DEFAULTS.order})")
    e.add_argument(
        "--selfweight",
        choices=SELFWEIGHT_MODES,
        default=_DEFAULTS.selfweight,
        help=f"self-weight handling (default: {_DEFAULTS.selfweight}, from the g_x, g_y, g_z columns)",
    )
    e.add_argument(
        "--tare-rows", type=int, default=None, metavar="K", help="tare: the mean of the first K rows is unloaded"
    )
    e.add_argument(
        "--axial-force-prior",
        type=_optional_float,
        default=_DEFAULTS.axial_force_prior,
        metavar="SIGMA_N",
        help=f"σ (N) of a zero-mean prior on the poorly observable axial force F_x (default: "
        f"{_DEFAULTS.axial_force_prior:g}; 'none': the paper's plain least squares, F_x then amplified noise)",
    )
    e.add_argument(
        "--strain-noise",
        type=float,
        default=_DEFAULTS.strain_noise,
        metavar="SIGMA_EPS",
        help=f"the gauges' white-noise σ (strain) for the prior, the consistency test and --with-std (default: "
        f"{_DEFAULTS.strain_noise:g})",
    )
    e.add_argument(
        "--series-error-limit",
        type=_optional_float,
        default=_DEFAULTS.series_error_limit,
        metavar="METRES",
        help=f"rows whose series pose may be off by more than this are integrated exactly (default: "
        f"{_DEFAULTS.series_error_limit:g} m; 'none': never)",
    )
    e.add_argument(
        "--false-alarm-rate",
        type=_optional_float,
        default=_DEFAULTS.false_alarm_rate,
        metavar="RATE",
        help=f"the readings' consistency test: fraction of clean rows flagged (default: "
        f"{_DEFAULTS.false_alarm_rate:g}; "
        "'none': no test); a flagged row is re-fitted without the one station that explains it, else valid = 0; "
        "the residual_ratio column is the test (> 1: flagged)",
    )
    e.add_argument(
        "--inertia",
        choices=("none", "imu"),
        default="none",
        help="the clamp's motion for the body-force model: none (a link at rest, the default) or imu (the log's "
        "acc_x.. and gyro_x.. columns; --selfweight model). The station's 'joints' source needs the arm's model: "
        "not available here",
    )
    e.add_argument(
        "--alpha-time-constant",
        type=float,
        default=ALPHA_TIME_CONSTANT,
        metavar="S",
        help=f"--inertia imu: time constant (s) of the first-order low-pass on the difference of ω that gives α "
        f"(default: {ALPHA_TIME_CONSTANT:g}; 0: the raw difference)",
    )
    e.add_argument(
        "--gyro-prefilter-time-constant",
        type=float,
        default=GYRO_PREFILTER_TIME_CONSTANT,
        metavar="S",
        help=f"--inertia imu: time constant (s) of the first-order low-pass on ω before its difference, as the "
        f"station's (default: {GYRO_PREFILTER_TIME_CONSTANT:g}; 0: none)",
    )
    e.add_argument("--with-std", action="store_true", help="add σ columns " + ", ".join(STD_COLUMNS) + " after valid")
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
    if args.selfweight != "tare" and args.tare_rows is not None:
        raise GaugeLogError(f"--tare-rows {args.tare_rows} is only used with --selfweight tare, not {args.selfweight}")
    config = EstimatorConfig(
        order=args.order,
        selfweight=args.selfweight,
        axial_force_prior=args.axial_force_prior,
        strain_noise=args.strain_noise,
        series_error_limit=args.series_error_limit,
        false_alarm_rate=args.false_alarm_rate,
        inertia=args.inertia,
        # No contact gate from a log: its gravity is the accelerometer's (below), so a sample held by a contact
        # could not be estimated again with gravity alone.
        inertia_contact_force=None,
    )
    config.validate("flexdrake estimate: option")
    estimator = LinkEstimator.from_config(link, config)
    imu = (
        _ImuMotion(args.strains, args.alpha_time_constant, args.gyro_prefilter_time_constant)
        if args.inertia == "imu"
        else None
    )
    chunks = read_gauge_log(
        args.strains,
        link.num_stations,
        need_gravity=args.selfweight == "model" and imu is None,
        need_imu=imu is not None,
    )
    tare = None
    if args.selfweight == "tare":
        tare, chunks = _with_tare(chunks, args.tare_rows, args.strains)
    # The header and the first chunk are read (and checked) before anything is written: a malformed file writes
    # nothing to standard output, and creates no temporary file.
    first = next(chunks)  # the reader raises for a file without data rows
    chunks = itertools.chain([first], chunks)
    del first  # memory: held by the chain only until it is written
    with atomic_text_output(args.output) as out:
        out.write(",".join(OUTPUT_COLUMNS + (STD_COLUMNS if args.with_std else ())) + "\n")  # plain names: no quoting
        for chunk in chunks:
            if imu is None:
                gravity, motion = chunk.gravity_C0, None
            else:  # the accelerometer carries gravity (see _ImuMotion)
                gravity, motion = np.zeros((chunk.t.size, 3)), imu.motion(chunk)
            est = estimator.estimate(
                chunk.strains,
                gravity_C0=gravity,
                tare_strains=tare,
                with_covariance=args.with_std,
                clamp_motion=motion,
            )
            write_estimates(out, chunk.t, est, with_std=args.with_std)
    return 0


def _demo() -> int:
    from flexdrake.core import paper
    from flexdrake.core.paper_study import accuracy_rows, format_accuracy_table, paper_load_solution

    link = FlexibleLinkParams.paper_link()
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
    except BrokenPipeError:  # e.g. `flexdrake estimate ... | head`: the reader has all it wants
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())  # no second error when Python flushes
        return 1
    except (GaugeLogError, ValueError, OSError) as e:  # OSError: missing file, a directory, no permission, ...
        message = " ".join(str(e).split("\n"))  # one line, whatever the message
        print(f"flexdrake: error: {message}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:  # Ctrl-C: no traceback (an output file is left as it was)
        print("flexdrake: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
