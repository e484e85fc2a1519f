"""Recorded strain-gauge logs as CSV: streaming reader and estimate writer (bounded memory for any file size).

Input: comma-separated, UTF-8 (a byte-order mark is ignored), any line endings; a header row naming each column
once; an optional column `t` (s, finite, copied as it is); the strain columns `eps_alpha_i, eps_y_i, eps_z_i` for
stations i = 1..N_e in the order of the link's `gauge_positions` (dimensionless strain); optionally `g_x, g_y, g_z`
(gravity in m/s², expressed in {C0}); optionally (`need_imu`) an IMU at the clamp, `acc_x, acc_y, acc_z` (the
accelerometer's specific force a − g, m/s²) and `gyro_x, gyro_y, gyro_z` (angular velocity, rad/s), both at C0 in
{C0} axes. Empty or NaN cells are missing readings, and so are readings no gauge or accelerometer could give
(|ε| > `MAX_STRAIN`, |g| > `MAX_GRAVITY`, |acc| > `MAX_ACCELERATION`, |gyro| > `MAX_ANGULAR_RATE`, ±inf). Other
columns are ignored.

Output: one row per input row with the columns of `OUTPUT_COLUMNS`; wrenches in the papers' [force, moment] order
(the wrench applied by the environment on the link at the endpoint, moment about the endpoint).

Speed (benchmarks/bench_cli.py): blocks of lines are parsed by numpy's C reader (`numpy.loadtxt`); what it does not
read (a quote, a cell it refuses, a row of another length) the csv module reads as it always did, so the numbers
are the same and every error is the same one line naming the row and column. The numbers are written by a
vectorised formatter (`_g_text`) whose bytes are those of Python's `%` formatting, number for number.
"""

from __future__ import annotations

import csv
import dataclasses as dc
import itertools
import re
import typing
from collections.abc import Iterator

import numpy as np

from flexdrake.core.estimator import LinkEstimate
from flexdrake.core.spatial import quaternion_from_rotation, wrench_to_paper_order

__all__ = [
    "IMU_COLUMNS",
    "MAX_ACCELERATION",
    "MAX_ANGULAR_RATE",
    "MAX_GRAVITY",
    "MAX_STRAIN",
    "OUTPUT_COLUMNS",
    "STD_COLUMNS",
    "GaugeLogChunk",
    "GaugeLogError",
    "read_gauge_log",
    "write_estimates",
]

OUTPUT_COLUMNS = (
    "t",
    "p_x",
    "p_y",
    "p_z",
    "q_w",
    "q_x",
    "q_y",
    "q_z",
    "fx_n",
    "fy_n",
    "fz_n",
    "mx_n",
    "my_n",
    "mz_n",
    "fx_0",
    "fy_0",
    "fz_0",
    "mx_0",
    "my_0",
    "mz_0",
    "valid",
    "residual_ratio",
)
STD_COLUMNS = ("sfx_0", "sfy_0", "sfz_0", "smx_0", "smy_0", "smz_0")
"""σ of each {C0} wrench component for the gauges' noise (`flexdrake estimate --with-std`), after `valid`."""
MAX_GRAVITY = 100.0
"""Largest plausible gravity magnitude |g| (m/s²) in a log: ten times the Earth's; a robot arm accelerating hard
stays far below. A row beyond it (or with a missing or non-finite component) has no usable gravity."""
MAX_STRAIN = 0.05
"""Largest plausible strain magnitude (5 %): beyond a foil gauge's range (typically ±3 %) and any elastic link
(metals yield below 1 %). A reading beyond it (or ±inf) is a missing reading; a log in µε reads as all missing."""
MAX_ACCELERATION = 500.0
"""Largest plausible accelerometer reading |a − g| (m/s², 51 g): beyond the range of the MEMS parts used on robots
(±16 g to ±40 g). A row beyond it (or with a missing or non-finite component) has no usable specific force."""
MAX_ANGULAR_RATE = 100.0
"""Largest plausible gyroscope reading |ω| (rad/s, 5700 °/s): beyond any MEMS gyroscope's range (±2000 °/s is
common); a row beyond it has no usable angular velocity."""
IMU_COLUMNS = ("acc_x", "acc_y", "acc_z", "gyro_x", "gyro_y", "gyro_z")
"""The IMU's columns (`need_imu`): specific force (m/s²) and angular velocity (rad/s), at C0 in {C0} axes."""
_CHANNELS = ("alpha", "y", "z")
_STRAIN_COLUMN = re.compile(r"^eps_(alpha|y|z)_(\d+)$")
_OTHER_COLUMNS = frozenset({"t", "g_x", "g_y", "g_z", *IMU_COLUMNS})


class GaugeLogError(ValueError):
    """A malformed gauge log; the message names the file, the row and the column."""


@dc.dataclass
class GaugeLogChunk:
    """Consecutive rows of a gauge log."""

    t: np.ndarray
    """Time stamps (s), or the row index where the file has no `t` column, (T,)."""
    strains: np.ndarray
    """(T, N_e, 3), NaN where a reading is missing."""
    gravity_C0: np.ndarray | None
    """(T, 3) (m/s²) when the file has g_x, g_y, g_z."""
    specific_force: np.ndarray | None = None
    """(T, 3) (m/s²) the accelerometer's acc_x, acc_y, acc_z (read with `need_imu`), NaN rows where missing."""
    angular_velocity: np.ndarray | None = None
    """(T, 3) (rad/s) the gyroscope's gyro_x, gyro_y, gyro_z (read with `need_imu`), NaN rows where missing."""
    row_numbers: np.ndarray | None = None
    """(T,) each row's number in the file (the header is row 1), for messages about a row."""


def _parse(cell: str, path: str, row: int, column: str) -> float:
    text = cell.strip()
    if not text:
        return np.nan
    try:
        return float(text)
    except ValueError:
        if _not_utf8(cell):
            raise GaugeLogError(f"{path}: row {row}, column {column!r}: cannot read the cell ({_NOT_UTF8})") from None
        raise GaugeLogError(f"{path}: row {row}, column {column!r}: cannot read {cell!r} as a number") from None


_NOT_UTF8 = "not UTF-8 text; flexdrake reads UTF-8 (or ASCII) files"


def _not_utf8(text: str) -> bool:
    """Whether `text` holds bytes that are not UTF-8 (read with errors="surrogateescape": lone surrogates)."""
    return any("\udc80" <= c <= "\udcff" for c in text)


def read_gauge_log(
    path: str, num_stations: int, *, need_gravity: bool = False, need_imu: bool = False, chunk_rows: int = 8192
) -> Iterator[GaugeLogChunk]:
    """Yields the log in chunks of at most `chunk_rows` rows (memory stays bounded for any file size).

    Rows are numbered as in a spreadsheet: the header is row 1, columns from 1. A strain reading beyond
    ±`MAX_STRAIN` is treated as missing (its station is dropped for that row); a row whose gravity is missing, not
    finite or of magnitude beyond `MAX_GRAVITY` gets NaN gravity (an estimate that needs it is then invalid). Time
    stamps are copied as they are: they must be finite, but need not increase (each row is estimated on its own).
    With `need_imu`, the IMU_COLUMNS and `t` are required; a row whose accelerometer or gyroscope reading is missing,
    not finite or implausible gets NaN for that sensor.

    Raises:
        GaugeLogError: an unreadable or empty file, no data rows, a header that is not comma-separated, a column
            given twice, missing or extra strain columns, a station count that differs from the link's, a row of
            the wrong length, a cell that is not a number, or a time stamp that is not finite.
    """
    try:
        # utf-8-sig: a byte-order mark (spreadsheets' "CSV UTF-8") is not part of the first column's name.
        # surrogateescape: bytes that are not UTF-8 reach the cell that holds them, so the message can name its row
        # and column (the decoder reads ahead by blocks, and a decoding error would name the wrong row).
        f = open(path, newline="", encoding="utf-8-sig", errors="surrogateescape")
    except OSError as e:
        raise GaugeLogError(f"{path}: cannot read the file ({e.strerror or e})") from None
    with f:
        try:
            # csv.reader takes lines from `f` one at a time, as the record needs them: the data rows stay in `f`.
            header = [h.strip() for h in next(_rows(csv.reader(f), path, 1))[1]]
        except StopIteration:
            raise GaugeLogError(f"{path}: row 1: the file is empty; expected a header row") from None
        for j, name in enumerate(header):
            if _not_utf8(name):
                utf16 = (
                    " (a UTF-16 file? save it as UTF-8)" if name.startswith(("\udcff\udcfe", "\udcfe\udcff")) else ""
                )
                raise GaugeLogError(f"{path}: row 1, column {j + 1}: cannot read the name ({_NOT_UTF8}){utf16}")
        cols, has_gravity, has_t = _columns(path, header, num_stations, need_gravity, need_imu)
        rows = _DataRows(f, path, cols, len(header))
        buffer = numbers = None  # a chunk gathered from blocks of fewer rows (blank lines, the csv module's path)
        count = 0
        first_index = 0  # data rows before this chunk (the time stamp of files without `t`)
        while (block := rows.read(chunk_rows - count)) is not None:
            values, row_numbers = block
            if count == 0 and values.shape[0] == chunk_rows:  # the usual case: a whole chunk at once, no copy
                yield _chunk(values, num_stations, has_gravity, has_t, first_index, row_numbers, path)
                first_index += chunk_rows
                continue
            if buffer is None or count == 0:
                buffer = np.empty((chunk_rows, len(cols)))
                numbers = np.empty(chunk_rows, dtype=np.int64)  # each buffered row's row number, for the messages
            k = values.shape[0]
            buffer[count : count + k] = values
            numbers[count : count + k] = row_numbers
            count += k
            if count == chunk_rows:
                yield _chunk(buffer, num_stations, has_gravity, has_t, first_index, numbers, path)
                first_index += count
                count = 0
        if count:
            yield _chunk(buffer[:count], num_stations, has_gravity, has_t, first_index, numbers[:count], path)
        elif first_index == 0:
            raise GaugeLogError(f"{path}: row 2: no data rows after the header; expected at least one")


_BLANK_LINES = frozenset({"\n", "\r\n", "\r"})
"""Lines that the csv module reads as an empty record (a blank line: skipped, but counted in the row numbers)."""


class _DataRows:
    """The data rows of an open log after its header, `read` a block at a time.

    Fast path: a block of lines is checked (every line a row of the header's length, or blank) and parsed by
    numpy's C reader (`numpy.loadtxt`), which converts cells exactly as `float` does but refuses more (underscores,
    non-ASCII digits, empty cells: those are filled with "nan" and tried again). Whatever it does not read, the
    csv module reads as before (`_parse_records`): the same values, or the same error naming the row and column.
    A line holding a quote sends the rest of the file through the csv module (a quoted cell may span lines)."""

    def __init__(self, f: typing.TextIO, path: str, cols: list[tuple[str, int]], width: int):
        self._f = f
        self._path = path
        self._cols = cols
        self._usecols = [j for _, j in cols]
        self._width = width
        self._row = 1  # the row number of the last record read (the header's)
        self._records: Iterator[tuple[int, list[str]]] | None = None  # the csv module's, after a quote

    def read(self, n: int) -> tuple[np.ndarray, np.ndarray] | None:
        """(values (k, len(cols)), row numbers (k,)) of the next 1 <= k <= n rows; None at the end of the file."""
        while True:  # a block of blank lines has no rows: read on
            if self._records is not None:
                values, numbers = _parse_records(self._records, n, self._path, self._cols, self._width)
                return (values, numbers) if numbers.size else None
            first = self._row + 1
            try:
                lines = list(itertools.islice(self._f, n))
            except OSError as e:  # e.g. an I/O error of the disk
                raise GaugeLogError(f"{self._path}: row {first}: cannot read the row ({e.strerror or e})") from None
            if not lines:
                return None
            if '"' in "".join(lines):
                self._records = _rows(csv.reader(itertools.chain(lines, self._f)), self._path, first)
                continue
            self._row += len(lines)
            parsed = _parse_lines(lines, self._usecols, self._width)
            if parsed is None:  # the csv module reads these lines, and names the first error
                records = _rows(csv.reader(lines), self._path, first)
                values, numbers = _parse_records(records, len(lines), self._path, self._cols, self._width)
            else:
                values, kept = parsed
                numbers = first + (np.arange(len(lines)) if kept is None else kept)
            if numbers.size:
                return values, numbers


def _parse_lines(lines: list[str], usecols: list[int], width: int) -> tuple[np.ndarray, np.ndarray | None] | None:
    """The `usecols` cells of `lines` (no quotes) as read by numpy's C reader: (values (k, len(usecols)), the index
    of each row's line or None where every line is a row); None where the csv module must read them (a row of
    another length, a cell numpy does not read, a line longer than the csv module reads)."""
    if max(map(len, lines)) > csv.field_size_limit():
        return None
    if len(usecols) == width and lines[0] not in _BLANK_LINES:
        # Every column is read: numpy checks that each row has as many cells as the first (the first is not blank,
        # so numpy has data: it warns of none).
        values = _loadtxt(lines, None, width)
        if values is not None:
            return values[:, usecols], None
    commas = width - 1
    kept = None
    if set(map(str.count, lines, itertools.repeat(","))) != {commas}:
        kept = np.array([i for i, line in enumerate(lines) if line.count(",") == commas], dtype=np.int64)
        if kept.size + sum(line in _BLANK_LINES for line in lines) != len(lines):
            return None
        lines = [lines[i] for i in kept]
        if not lines:
            return np.empty((0, len(usecols))), kept
    values = _loadtxt(lines, usecols, len(usecols))
    if values is None:
        filled = _fill_empty_cells(lines)
        values = None if filled is None else _loadtxt(filled, usecols, len(usecols))
    return None if values is None else (values, kept)


def _loadtxt(lines: list[str], usecols: list[int] | None, columns: int) -> np.ndarray | None:
    """numpy's reading of the lines' cells (`usecols`, or all), None if it fails or skips a line (a blank one)."""
    try:
        values = np.loadtxt(lines, delimiter=",", comments=None, quotechar=None, usecols=usecols, ndmin=2)
    except (ValueError, TypeError):
        return None
    return values if values.shape == (len(lines), columns) else None


def _fill_empty_cells(lines: list[str]) -> list[str] | None:
    """`lines` with "nan" in their empty cells (missing readings), or None if no cell is empty."""
    filled = []
    for line in lines:
        body = line.rstrip("\r\n")
        # Commas around the line make its first and last cells inner ones; two passes fill runs of empty cells.
        new = ("," + body + ",").replace(",,", ",nan,").replace(",,", ",nan,")[1:-1]
        filled.append(new + line[len(body) :])
    return None if filled == lines else filled


def _parse_records(
    records: Iterator[tuple[int, list[str]]], n: int, path: str, cols: list[tuple[str, int]], width: int
) -> tuple[np.ndarray, np.ndarray]:
    """(values, row numbers) of the next at most n data rows of csv records (blank records skipped), each cell
    read by `_parse`; GaugeLogError naming the row and column of the first row or cell that cannot be read."""
    values = np.empty((n, len(cols)))
    numbers = np.empty(n, dtype=np.int64)
    count = 0
    while count < n:
        record = next(records, None)
        if record is None:
            break
        row_number, row = record
        if not row:
            continue
        if len(row) != width:
            if any(_not_utf8(cell) for cell in row):
                raise GaugeLogError(f"{path}: row {row_number}: cannot read the row ({_NOT_UTF8})")
            raise GaugeLogError(f"{path}: row {row_number}: {len(row)} cells; the header has {width}")
        values[count] = [_parse(row[j], path, row_number, name) for name, j in cols]
        numbers[count] = row_number
        count += 1
    return values[:count], numbers[:count]


def _columns(
    path: str, header: list[str], num_stations: int, need_gravity: bool, need_imu: bool = False
) -> tuple[list[tuple[str, int]], bool, bool]:
    """The (name, index) of the columns to read (strains, then g_x, g_y, g_z if present, then t if present),
    whether gravity and t are present; GaugeLogError for a header that cannot be read as the docstring says."""
    seen: dict[str, int] = {}
    stations: set[int] = set()
    for j, name in enumerate(header):
        m = _STRAIN_COLUMN.match(name)
        if m:
            station = int(m.group(2))
            canonical = f"eps_{m.group(1)}_{station}"
            if station < 1 or name != canonical:
                expected = "stations are numbered from 1" if station < 1 else f"write it {canonical!r}"
                raise GaugeLogError(f"{path}: row 1, column {j + 1} {name!r}: not a strain column name; {expected}")
            stations.add(station)
        if name in seen and (m or name in _OTHER_COLUMNS):
            raise GaugeLogError(
                f"{path}: row 1: column {name!r} appears twice (columns {seen[name] + 1} and {j + 1}); "
                "expected each column once"
            )
        seen.setdefault(name, j)
    if stations and max(stations) != num_stations:
        raise GaugeLogError(
            f"{path}: row 1: the header has strain columns for {max(stations)} stations; the link has "
            f"{num_stations} (gauge_positions)"
        )
    wanted = [f"eps_{c}_{i}" for i in range(1, num_stations + 1) for c in _CHANNELS]
    for name in wanted:
        if name not in seen:
            raise GaugeLogError(
                _delimiter_hint(path, header) or f"{path}: row 1, column {name!r}: missing; expected columns {wanted}"
            )
    gravity_cols = ["g_x", "g_y", "g_z"]
    has_gravity = all(g in seen for g in gravity_cols)
    if need_gravity and not has_gravity:
        missing = next(g for g in gravity_cols if g not in seen)
        raise GaugeLogError(
            f"{path}: row 1, column {missing!r}: missing; --selfweight model (the default) needs gravity in {{C0}} "
            "(m/s²) as columns g_x, g_y, g_z; without them give --selfweight tare --tare-rows K (an unloaded start "
            "at a fixed orientation) or --selfweight none (the link's own weight then reads as an endpoint load)"
        )
    cols = [(name, seen[name]) for name in wanted]
    if has_gravity:
        cols += [(g, seen[g]) for g in gravity_cols]
    if need_imu:
        for name in (*IMU_COLUMNS, "t"):
            if name not in seen:
                raise GaugeLogError(
                    f"{path}: row 1, column {name!r}: missing; --inertia imu needs the IMU at the clamp as columns "
                    f"{', '.join(IMU_COLUMNS)} (specific force in m/s², angular velocity in rad/s, at C0 in {{C0}} "
                    "axes) and time stamps t (s)"
                )
        cols += [(name, seen[name]) for name in IMU_COLUMNS]
    has_t = "t" in seen
    if has_t:
        cols.append(("t", seen["t"]))
    return cols, has_gravity, has_t


def _delimiter_hint(path: str, header: list[str]) -> str | None:
    """A message for a header that another delimiter (';', tab, '|') would split into the columns, else None."""
    text = ",".join(header)
    counts = {d: text.count(d) for d in (";", "\t", "|")}
    delimiter = max(counts, key=counts.__getitem__)
    if counts[delimiter] == 0 or not any(_STRAIN_COLUMN.match(c.strip()) for c in text.split(delimiter)):
        return None
    shown = text if len(text) <= 40 else text[:37] + "..."
    what = "tab" if delimiter == "\t" else repr(delimiter)
    cells = f"{len(header)} column{'s' if len(header) != 1 else ''}"
    return (
        f"{path}: row 1: the header has {cells} {shown!r}: is it {what}-delimited? flexdrake reads comma-separated "
        "files"
    )


def _rows(reader: typing.Any, path: str, start: int) -> Iterator[tuple[int, list[str]]]:
    """(row number, cells) of a csv.reader, rows numbered from `start` (the header is row 1); undecodable bytes and
    malformed CSV (e.g. a field over the csv module's size limit) are GaugeLogErrors that name the file and the row."""
    row_number = start - 1
    while True:
        row_number += 1
        try:
            row = next(reader)
        except StopIteration:
            return
        except (UnicodeDecodeError, csv.Error) as e:
            raise GaugeLogError(f"{path}: row {row_number}: cannot read the row ({e})") from None
        except OSError as e:  # e.g. an I/O error of the disk
            raise GaugeLogError(f"{path}: row {row_number}: cannot read the row ({e.strerror or e})") from None
        yield row_number, row


def _chunk(
    data: np.ndarray,
    n: int,
    has_gravity: bool,
    has_t: bool,
    first_index: int,
    numbers: np.ndarray,
    path: str,
) -> GaugeLogChunk:
    strains = data[:, : 3 * n].reshape(-1, n, 3)
    strains[~(np.abs(strains) <= MAX_STRAIN)] = np.nan  # NaN stays NaN; ±inf and impossible readings: missing
    g = None
    if has_gravity:
        g = data[:, 3 * n : 3 * n + 3]
        ok = np.all(np.abs(g) <= MAX_GRAVITY, axis=1)  # False for NaN; no overflow in the norm below
        ok[ok] = np.einsum("ij,ij->i", g[ok], g[ok]) <= MAX_GRAVITY**2
        g[~ok] = np.nan
    if has_t:
        t = data[:, -1]
        finite = np.isfinite(t)
        if not finite.all():
            k = int(np.argmin(finite))
            value = "empty or NaN" if np.isnan(t[k]) else repr(float(t[k]))
            raise GaugeLogError(
                f"{path}: row {numbers[k]}, column 't': {value}; expected a finite time stamp (s) in every row"
            )
    else:
        t = np.arange(first_index, first_index + data.shape[0], dtype=float)
    m = omega = None
    imu_start = 3 * n + (3 if has_gravity else 0)
    if data.shape[1] - imu_start - (1 if has_t else 0) == 6:  # the IMU's columns were read
        m = data[:, imu_start : imu_start + 3]
        omega = data[:, imu_start + 3 : imu_start + 6]
        for x, limit in ((m, MAX_ACCELERATION), (omega, MAX_ANGULAR_RATE)):
            x[~np.all(np.abs(x) <= limit, axis=1)] = np.nan  # a component missing or implausible: the whole row
    return GaugeLogChunk(
        t=t, strains=strains, gravity_C0=g, specific_force=m, angular_velocity=omega, row_numbers=np.array(numbers)
    )


def write_estimates(out: typing.TextIO, t: np.ndarray, estimate: LinkEstimate, *, with_std: bool = False) -> None:
    """Writes one CSV line per sample to the text stream `out` (columns `OUTPUT_COLUMNS`, then `STD_COLUMNS` if
    `with_std`, from the estimate's `F_Cno_C0_cov`): t to full precision (it is copied from the input: epoch time
    stamps need 17 digits; `repr`, the shortest text that reads back exactly), the estimates as `%.12g`, valid as
    0/1, residual_ratio as `%.4g`, the σ as `%.6g` (the bytes of `%`-formatting each number, see `_g_text`)."""
    t = np.asarray(t, dtype=float)
    q = np.full((t.shape[0], 4), np.nan)
    q[estimate.valid] = quaternion_from_rotation(estimate.R_C0Cn[estimate.valid])
    values = np.column_stack(
        [estimate.p_C0Cno, q, wrench_to_paper_order(estimate.F_Cno_Cn), wrench_to_paper_order(estimate.F_Cno_C0)]
    )
    ratio = np.zeros(t.shape[0]) if estimate.residual_ratio is None else estimate.residual_ratio
    std = None
    if with_std:
        if estimate.F_Cno_C0_cov is None:
            raise ValueError("write_estimates: with_std needs an estimate made with with_covariance=True")
        std = wrench_to_paper_order(np.sqrt(np.diagonal(estimate.F_Cno_C0_cov, axis1=1, axis2=2)))
    for start in range(0, t.shape[0], _FORMAT_ROWS):
        rows = slice(start, start + _FORMAT_ROWS)
        n = t[rows].shape[0]
        cells = [
            np.array(list(map(repr, t[rows].tolist())), dtype="S24").view(np.uint8).reshape(n, 24),  # <= 24 chars
            _g_text(values[rows], 12),
            _VALID_TEXT.take(estimate.valid[rows].astype(np.int64), axis=0),
            _g_text(ratio[rows, None], 4),
        ]
        if std is not None:
            cells.append(_g_text(std[rows], 6))
        cells.append(np.full((n, 1), ord("\n"), dtype=np.uint8))
        # Each cell's text is left-aligned in its bytes and padded with NUL: dropping the NULs leaves the lines.
        out.write(np.concatenate(cells, axis=1).tobytes().translate(None, b"\0").decode("ascii"))


_FORMAT_ROWS = 512
"""Rows formatted at once: their temporaries stay in the processor's cache (twice as fast as 2048 rows)."""
_VALID_TEXT = np.frombuffer(b",0,1", dtype=np.uint8).reshape(2, 2)

# `%.Pg` of float arrays, vectorised (P <= 12). The digits of |v| to P places are rint(|v| 10^(P-1-X)), X its
# decimal exponent: 10^k is exact for k <= 22, so the product is within 2 roundings of the exact one, 2.2e-4 of a
# unit in the last place at P = 12. Where it lies within `_ROUNDING_MARGIN` of a rounding tie or of a power of ten
# (which the exact digits could fall on the other side of), and for 0, NaN, ±inf and |v| outside 10^[P-44, P+21),
# the number is formatted by Python's `%` instead: the bytes are `%`'s for every number.
_U64 = np.dtype("<u8")
_POW10 = np.array([float(10**i) for i in range(23)])  # exact: 10**k = 2**k 5**k, and 5**22 < 2**53
_ROUNDING_MARGIN = 1e-3
_WORD = 2**64 - 1


def _packed(text: str) -> int:
    """The ASCII `text` (at most 8 bytes) as a little-endian word: its first character in the lowest byte."""
    return int.from_bytes(text.encode("ascii"), "little")


def _quad_tables() -> tuple[np.ndarray, np.ndarray]:
    """The four digits of 0000..9999 as packed words; 1 + the index of the last non-zero one (0 for 0000)."""
    digits = (np.arange(10_000)[:, None] // np.array([1000, 100, 10, 1])) % 10
    packed = ((digits + ord("0")).astype(_U64) << (8 * np.arange(4, dtype=_U64))).sum(axis=1, dtype=_U64)
    last = np.max(np.where(digits > 0, np.arange(1, 5), 0), axis=1)
    return packed, last


_QUAD, _QUAD_LAST = _quad_tables()


def _layouts(P: int) -> np.ndarray:
    """Where the point, the sign and '0.000' go, per key (c P + n - 1) 2 + s: c = X + 4 in fixed notation
    (-4 <= X < P), P + 4 in exponential; n the digits up to the last non-zero one (1..P); s the sign bit.
    Columns: the digits before the point (mask, 2 words), those after it (2), the point (2), the prefix
    (',' sign '0.'...), its length in bits and 64 minus that, the text's length in bytes (without exponent)."""
    rows = []
    for c in range(P + 5):
        for n in range(1, P + 1):
            for negative in (0, 1):
                X, fixed = c - 4, c < P + 4
                count = max(n, X + 1) if fixed else n  # digits written: trailing zeros only before the point
                point = X + 1 if fixed else 1  # digits before the point (16: no point among the digits)
                if (fixed and X < 0) or n <= point:
                    point = 16
                prefix = "," + "-" * negative + ("0." + "0" * (-X - 1) if fixed and X < 0 else "")
                kept = (1 << (8 * count)) - 1
                before = kept & ((1 << (8 * point)) - 1)
                after = kept & ~before
                dot = ord(".") << (8 * point) if point < 16 else 0
                bits = 8 * len(prefix)
                length = len(prefix) + count + (point < 16)
                rows.append(
                    [before & _WORD, before >> 64, after & _WORD, after >> 64, dot & _WORD, dot >> 64]
                    + [_packed(prefix), bits, 64 - bits, length]
                )
    return np.array(rows, dtype=_U64)


_LAYOUTS = {P: _layouts(P) for P in (4, 6, 12)}
_EXPONENTS = np.array([_packed(f"e{x:+03d}") for x in range(-400, 401)], dtype=_U64)  # e-05, e+100
_SPECIAL_TEXT = {text: _packed(text) for text in (",0", ",-0", ",nan", ",inf", ",-inf")}


def _g_text(x: np.ndarray, precision: int) -> np.ndarray:
    """(rows, cols) floats as the bytes of ',' + `%.{precision}g` % v for every v, (rows, cols · 24) uint8: each
    text left-aligned in its 24 bytes, padded with NUL."""
    P = precision
    rows = x.shape[0]
    x = np.ascontiguousarray(x, dtype=float).ravel()
    a = np.abs(x)
    safe = np.fmin(np.fmax(a, 1e-300), 1e300)  # 0, NaN and ±inf: finite garbage, formatted by Python below
    e = np.floor(np.log10(safe)).astype(np.int64)  # the decimal exponent, or one off near a power of ten
    regular = (a == safe) & (e >= P - 44) & (e <= P + 20)
    scaled = _times_power_of_ten(safe, P - 1 - e)
    low, high = scaled < _POW10[P - 1], scaled >= _POW10[P]
    if low.any() or high.any():
        e += high
        e -= low
        scaled = _times_power_of_ten(safe, P - 1 - e)
    r = np.rint(scaled)  # P digits, or 10^P where the rounding carries into another digit
    exact = regular & (np.abs(np.abs(scaled - r) - 0.5) >= _ROUNDING_MARGIN)
    exact &= scaled >= _POW10[P - 1] + _ROUNDING_MARGIN
    exact &= scaled < _POW10[P] - _ROUNDING_MARGIN
    carry = r >= _POW10[P]
    e += carry
    r -= carry * (_POW10[P] - _POW10[P - 1])
    digits = np.minimum(np.maximum(r, _POW10[P - 1]), _POW10[P] - 1)
    # The digits packed in two words, from quads of 4 (the first one's leading zeros shifted out); count: the
    # digits up to the last non-zero one.
    G = -(-P // 4)
    pad = 4 * G - P
    quads = []
    for i in range(G - 1):
        q = np.floor(digits / _POW10[4 * (G - 1 - i)])
        digits = digits - q * _POW10[4 * (G - 1 - i)]
        quads.append(q.astype(np.int64))
    quads.append(digits.astype(np.int64))
    w0 = _QUAD.take(quads[0])
    w1 = _QUAD.take(quads[2]) if G == 3 else np.zeros(x.shape, dtype=_U64)
    if G >= 2:
        w0 |= _QUAD.take(quads[1]) << np.uint64(32)
    if pad:
        w0 = (w0 >> np.uint64(8 * pad)) | (w1 << np.uint64(64 - 8 * pad))
        w1 >>= np.uint64(8 * pad)
    count = np.zeros(x.shape, dtype=np.int64)
    for i, q in enumerate(quads):
        end = _QUAD_LAST.take(q)
        count = np.maximum(count, end + (end > 0) * (4 * i - pad))
    fixed = (e >= -4) & (e < P)
    key = ((P + 4 + fixed * (e - P)) * P + count - 1) * 2 + np.signbit(x)
    layout = _LAYOUTS[P].take(key, axis=0)
    before0, before1 = w0 & layout[:, 0], w1 & layout[:, 1]
    after0, after1 = w0 & layout[:, 2], w1 & layout[:, 3]
    w1 = before1 | (after1 << np.uint64(8)) | (after0 >> np.uint64(56)) | layout[:, 5]
    w0 = before0 | (after0 << np.uint64(8)) | layout[:, 4]
    bits, rest = layout[:, 7], layout[:, 8]
    out = np.empty((x.shape[0], 3), dtype=_U64)
    out[:, 2] = w1 >> rest  # the prefix shifts the text up by its length
    out[:, 1] = (w1 << bits) | (w0 >> rest)
    out[:, 0] = (w0 << bits) | layout[:, 6]
    sci = np.flatnonzero(~fixed & exact)
    if sci.size:  # the exponent after the text
        length = layout[sci, 9]
        exponent = _EXPONENTS.take(e[sci] + 400)
        word = (length >> np.uint64(3)).astype(np.int64)
        shift = (length & np.uint64(7)) * np.uint64(8)
        out[sci, word] |= exponent << shift
        spill = word < 2  # at most 20 bytes in all: the third word never spills
        out[sci[spill], word[spill] + 1] |= exponent[spill] >> (np.uint64(64) - shift[spill])
    odd = np.flatnonzero(~exact)
    if odd.size:
        out[odd, 1:] = 0
        out[odd, 0] = _special_text(x[odd])
        python = odd[out[odd, 0] == 0]
        if python.size:
            texts = [f",%.{P}g" % v for v in x[python].tolist()]
            out[python] = np.array(texts, dtype="S24").view(_U64).reshape(-1, 3)
    return out.view(np.uint8).reshape(rows, -1)


def _times_power_of_ten(a: np.ndarray, k: np.ndarray) -> np.ndarray:
    """a · 10^k for k in [-22, 44] with at most two roundings (elsewhere finite or infinite garbage)."""
    low, high = k.min(initial=0), k.max(initial=0)
    if low >= 0 and high <= 22:
        return a * _POW10.take(k)
    if low >= -22 and high <= 0:
        return a / _POW10.take(-k)
    wide = k > 22
    k = np.minimum(np.maximum(k - wide * 22, -22), 22)
    with np.errstate(over="ignore"):
        a = a * np.where(wide, 1e22, 1.0)
        return np.where(k >= 0, a * _POW10.take(np.maximum(k, 0)), a / _POW10.take(np.maximum(-k, 0)))


def _special_text(x: np.ndarray) -> np.ndarray:
    """The packed text of 0, -0, NaN and ±inf (`%g`'s), 0 for other numbers."""
    text = np.zeros(x.shape, dtype=_U64)
    text[x == 0] = _SPECIAL_TEXT[",0"]
    text[(x == 0) & np.signbit(x)] = _SPECIAL_TEXT[",-0"]
    text[np.isnan(x)] = _SPECIAL_TEXT[",nan"]
    text[x == np.inf] = _SPECIAL_TEXT[",inf"]
    text[x == -np.inf] = _SPECIAL_TEXT[",-inf"]
    return text
