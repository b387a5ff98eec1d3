"""Scenario CSV files: reading, validation and interpolation on the communication grid.

Format (FMI cross-check CSV): a header row whose first column is ``time`` [s], then one
row per sample. Values are linearly interpolated between rows; a repeated time marks a
jump (the later row holds from that instant on). Columns carry SI base units (rad, rad/s,
N.m ...); the harness converts them to the unit each input declares.

Columns that drive Integer, Enumeration or Boolean inputs hold integer values (Boolean:
0/1 or true/false) and are not interpolated: each holds its last row's value until the next.

Every rejection names the file, the row (file line number) and the column.
"""

from __future__ import annotations

import csv
import hashlib
import math
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from .errors import ScenarioError
from .numbers import is_decimal, parse_decimal


@dataclass
class Scenario:
    path: Path
    columns: list[str]  # data columns, without time
    time: np.ndarray  # [s], non-decreasing
    values: np.ndarray  # shape (n_rows, n_columns)
    sha256: str
    held: frozenset[str] = frozenset()  # columns sampled and held, not interpolated

    def sample(self, grid: np.ndarray) -> np.ndarray:
        """Values at each grid time, shape (len(grid), n_columns); jumps take the later row."""
        t = self.time
        out = np.empty((len(grid), len(self.columns)))
        # index of the last row with time <= g (right side: at a jump, the later row)
        hi = np.searchsorted(t, grid, side="right")
        hi = np.clip(hi, 1, len(t) - 1)
        lo = hi - 1
        t0, t1 = t[lo], t[hi]
        dt = t1 - t0
        with np.errstate(invalid="ignore", divide="ignore"):
            w = np.where(dt > 0, (grid - t0) / np.where(dt > 0, dt, 1.0), 1.0)
        w = np.clip(w, 0.0, 1.0)
        exact_hi = grid >= t[-1]
        last = np.clip(np.searchsorted(t, grid, side="right") - 1, 0, len(t) - 1)
        for j, name in enumerate(self.columns):
            v = self.values[:, j]
            if name in self.held:
                out[:, j] = v[last]
                continue
            col = v[lo] + w * (v[hi] - v[lo])
            col[exact_hi] = v[-1]
            out[:, j] = col
        return out


def _fail(path: Path, row: int | None, column: str | None, message: str):
    where = f"{path}"
    if row is not None:
        where += f", row {row}"
    if column is not None:
        where += f", column '{column}'"
    raise ScenarioError(f"{where}: {message}")


def read_scenario(
    path: str | Path,
    required: list[str] | tuple[str, ...] = (),
    optional: list[str] | tuple[str, ...] = (),
    t_start: float | None = None,
    t_stop: float | None = None,
    types: dict[str, str] | None = None,
) -> Scenario:
    """Read and validate a scenario CSV.

    ``required`` columns must be present, ``optional`` ones may be; any other column is
    rejected. If ``t_start``/``t_stop`` are given, the table must cover [t_start, t_stop].
    ``types`` maps a column to the FMI type of the inputs it drives (``Integer``,
    ``Enumeration``, ``Boolean``; Real when absent). Rows are numbered as lines of the file
    (the header is row 1).
    """
    types = types or {}
    path = Path(path)
    if path.is_dir():
        raise ScenarioError(f"{path}: is a directory, not a scenario file")
    if not path.is_file():
        raise ScenarioError(f"{path}: no such scenario file")
    raw = path.read_bytes()
    key = (
        hashlib.sha256(raw).hexdigest(),
        tuple(required),
        tuple(optional),
        t_start,
        t_stop,
        tuple(sorted(types.items())),
    )
    if key in _PARSED:  # a file read before with the same expectations: validated already
        hit = _PARSED[key]
        return replace(hit, path=path, time=hit.time.copy(), values=hit.values.copy())
    scen = _parse(path, raw, required, optional, t_start, t_stop, types)
    _PARSED[key] = scen
    while len(_PARSED) > 8:
        del _PARSED[next(iter(_PARSED))]
    return replace(scen, time=scen.time.copy(), values=scen.values.copy())


#: parsed scenarios by (content hash, expectations): sweeps and suites read one file many times
_PARSED: dict[tuple, Scenario] = {}


_INT_RANGES = {
    "Int8": (-(2**7), 2**7 - 1),
    "UInt8": (0, 2**8 - 1),
    "Int16": (-(2**15), 2**15 - 1),
    "UInt16": (0, 2**16 - 1),
    "UInt32": (0, 2**32 - 1),
    "Int64": (-(2**63), 2**63 - 1),
    "UInt64": (0, 2**64 - 1),
}


def _parse(path: Path, raw: bytes, required, optional, t_start, t_stop, types) -> Scenario:
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise ScenarioError(f"{path}: not a UTF-8 text file ({exc.reason})") from None
    rows = list(csv.reader(text.splitlines()))
    while rows and not any(cell.strip() for cell in rows[-1]):
        rows.pop()
    if not rows:
        _fail(path, None, None, "the file is empty")
    header = [h.strip().strip('"') for h in rows[0]]
    if header[0] != "time":
        _fail(path, 1, header[0] if header else None, "the first column must be 'time'")
    seen = set()
    for name in header:
        if not name:
            _fail(path, 1, None, "a column has an empty name")
        if name in seen:
            _fail(path, 1, name, "the column appears twice")
        seen.add(name)
    columns = header[1:]
    allowed = set(required) | set(optional)
    unknown = [c for c in columns if c not in allowed]
    if unknown:
        _fail(
            path,
            1,
            unknown[0],
            "unknown column; the system's scenario inputs are: " + ", ".join(sorted(allowed)),
        )
    missing = [c for c in required if c not in columns]
    if missing:
        _fail(path, 1, missing[0], "required column is missing")
    if len(rows) < 2:
        _fail(path, None, None, "the table has no data rows")
    data = np.empty((len(rows) - 1, len(header)))
    for i, row in enumerate(rows[1:]):
        line = i + 2
        if len(row) != len(header):
            _fail(path, line, None, f"{len(row)} cells, expected {len(header)}")
        for j, cell in enumerate(row):
            cell = cell.strip()
            if cell == "":
                _fail(path, line, header[j], "empty cell")
            kind = types.get(header[j], "Real")
            if kind == "Boolean" and cell.lower() in ("true", "false"):
                data[i, j] = 1.0 if cell.lower() == "true" else 0.0
                continue
            try:
                value = parse_decimal(cell)  # not 1_000
            except ValueError:
                if i == 0 and not _is_number(row[0]):
                    _fail(
                        path,
                        line,
                        header[j],
                        f"non-numeric value {cell!r}: a units row is "
                        "not part of the format (units are SI base units)",
                    )
                _fail(path, line, header[j], f"non-numeric value {cell!r}")
            if not math.isfinite(value):
                _fail(path, line, header[j], f"value {cell!r} is not finite")
            if kind == "Boolean" and value not in (0.0, 1.0):
                _fail(path, line, header[j], f"value {cell!r} is not a Boolean (0, 1, true or false)")
            if kind in ("Integer", "Enumeration") and not value.is_integer():
                _fail(path, line, header[j], f"value {cell!r} is not an integer ({kind} input)")
            if kind in ("Integer", "Enumeration") and abs(value) > 2**31 - 1:
                _fail(path, line, header[j], f"value {cell!r} does not fit a 32-bit {kind}")
            if kind in _INT_RANGES:  # FMI 3.0's other integer types
                if not value.is_integer():
                    _fail(path, line, header[j], f"value {cell!r} is not an integer ({kind} input)")
                lo, hi = _INT_RANGES[kind]
                if not lo <= value <= hi:
                    _fail(path, line, header[j], f"value {cell!r} does not fit an {kind} [{lo}, {hi}]")
            data[i, j] = value
    time = data[:, 0]
    for i in range(1, len(time)):
        if time[i] < time[i - 1]:
            _fail(path, i + 2, "time", f"time decreases ({time[i]:.10g} after {time[i - 1]:.10g})")
        if i >= 2 and time[i] == time[i - 1] == time[i - 2]:
            _fail(path, i + 2, "time", f"time {time[i]:.10g} appears three times (a jump is two rows)")
    if t_start is not None and time[0] > t_start + 1e-12:
        _fail(path, 2, "time", f"the table starts at {time[0]:.10g} s, after the run start {t_start:.10g} s")
    if t_stop is not None and time[-1] < t_stop - 1e-12:
        _fail(
            path,
            len(rows),
            "time",
            f"the table ends at {time[-1]:.10g} s, before the run end {t_stop:.10g} s",
        )
    if not time[-1] > time[0]:
        _fail(path, len(rows), "time", "the table spans no time: it needs rows at two different times")
    return Scenario(
        path=path,
        columns=columns,
        time=time,
        values=data[:, 1:],
        sha256=hashlib.sha256(raw).hexdigest(),
        held=frozenset(c for c in columns if types.get(c, "Real") not in ("Real", "Float32")),
    )


def _is_number(cell: str) -> bool:
    return is_decimal(cell)


def write_scenario(path: str | Path, columns: dict[str, np.ndarray]) -> None:
    """Write a scenario CSV (``time`` first) with values that read back bit for bit."""
    names = ["time"] + [c for c in columns if c != "time"]
    n = len(columns["time"])
    with open(path, "w", newline="") as f:
        f.write(",".join(names) + "\n")
        cols = [np.asarray(columns[c], dtype=float) for c in names]
        for i in range(n):
            f.write(",".join(repr(float(c[i])) for c in cols) + "\n")
