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

import codecs
import csv
import json
import math
import mmap
import os
import re
import zlib
from collections.abc import Iterator
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import NoReturn

import numpy as np

from helicosim.errors import ScenarioError
from helicosim.filehash import known_sha256, sha256_bytes, sha256_file
from helicosim.harness.fmi.numbers import how_to_write, parse_decimal
from helicosim.harness.fmi.types import FMI3_INT_RANGES
from helicosim.paths import cache_dir, keep_in_cache


@dataclass
class Scenario:
    path: Path
    columns: list[str]  # data columns, without time
    time: np.ndarray  # [s], non-decreasing
    values: np.ndarray  # shape (n_rows, n_columns)
    sha256: str
    held: frozenset[str] = frozenset()  # columns sampled and held, not interpolated
    #: a long table used where it lies in the cache (``time`` and ``values`` are read-only
    #: views of the mapped file): None for a table in memory
    pages: _Pages | None = field(default=None, repr=False, compare=False)
    #: where the last window sampled began (a row): the next window is looked up from there
    _hint: int = field(default=0, init=False, repr=False, compare=False)

    def row_blocks(self) -> Iterator[tuple[int, int]]:
        """Row ranges [a, b) covering the table in order, a block at a time; a mapped table's
        pages of a block are given back when the next is asked for (a scan of the whole table
        holds one block)."""
        return _row_blocks(len(self.time), self.pages)

    def in_memory(self) -> Scenario:
        """This table with its rows in (writable) memory."""
        if self.pages is None:
            return self
        return replace(self, time=np.array(self.time), values=np.array(self.values), pages=None)

    def sample(self, grid: np.ndarray, keep: bool = True) -> np.ndarray:
        """Values at each grid time, shape (len(grid), n_columns); jumps take the later row.
        ``keep=False`` neither looks up nor keeps the grid's weights (a streamed run samples a
        window of its grid at a time: no window comes twice; a mapped table's rows before the
        window are given back after it reads them)."""
        if keep:
            wt = _weights(self.time, grid)
        else:
            wt = _weights_of(self.time, grid, self._hint)
            self._hint = int(wt.lo[0]) if len(wt.lo) else 0
        v = self.values
        if wt.run is not None:
            # rows a, a + 1, ... for the first m grid times: slices of the table, no gathers;
            # lo + w * (hi - lo) computed in place (the same operations, so the same bits)
            a, m = wt.run
            out = np.empty((len(grid), v.shape[1]))
            head = out[:m]
            np.subtract(v[a + 1 : a + 1 + m], v[a : a + m], out=head)
            head *= wt.w[:m, None]
            head += v[a : a + m]
            out[m:] = v[-1]
        else:
            v_lo = v[wt.lo]
            out = v_lo + wt.w[:, None] * (v[wt.hi] - v_lo)
            out[wt.exact_hi] = v[-1]
        for j, name in enumerate(self.columns):
            if name in self.held:
                out[:, j] = v[wt.last, j]
        if not keep and self.pages is not None:
            # all it read: its rows, and the rows its look-ups touched on the way (binary
            # searches, and the pages the kernel maps around each); a page read again comes
            # from the page cache
            self.pages.release(0, len(self.time))
        return out


@dataclass(frozen=True)
class _Weights:
    """Where each grid time falls in a table: rows ``lo`` and ``hi = lo + 1`` around it, the
    weight ``w`` of ``hi``, the grid times at or past the last row (``exact_hi``: they take
    it), the last row at or before each (``last``, for held columns); ``run`` = (a, m) when
    the first m grid times fall in rows a, a + 1, ... and the others at or past the end."""

    lo: np.ndarray
    hi: np.ndarray
    w: np.ndarray
    exact_hi: np.ndarray
    last: np.ndarray
    run: tuple[int, int] | None


def _weights(time: np.ndarray, grid: np.ndarray) -> _Weights:
    """The :class:`_Weights` of ``grid`` in ``time``, kept for the tables and grids of the
    last runs (a sweep's runs sample one table on one grid, with other scales)."""
    for t_kept, g_kept, found in _WEIGHTS:
        if _same_bits(t_kept, time) and _same_bits(g_kept, grid):
            return found
    found = _weights_of(time, grid)
    _WEIGHTS.insert(0, (np.array(time, dtype=np.float64), np.array(grid, dtype=np.float64), found))
    del _WEIGHTS[4:]
    return found


def _weights_of(time: np.ndarray, grid: np.ndarray, hint: int = 0) -> _Weights:
    t = time
    # index of the last row with time <= g (right side: at a jump, the later row); the grid
    # is non-decreasing, so its times are looked up among the rows its ends bound, found
    # from ``hint`` (the same indices; a long mapped table is touched only near the window)
    if len(grid) > 1 and bool((grid[1:] >= grid[:-1]).all()):
        r0 = _right_of(t, float(grid[0]), hint)
        r1 = _right_of(t, float(grid[-1]), r0)
        right = np.searchsorted(t[r0:r1], grid, side="right") + r0
    else:
        right = np.searchsorted(t, grid, side="right")
    hi = np.clip(right, 1, len(t) - 1)
    lo = hi - 1
    t0, t1 = t[lo], t[hi]
    dt = t1 - t0
    with np.errstate(invalid="ignore", divide="ignore"):
        w = np.where(dt > 0, (grid - t0) / np.where(dt > 0, dt, 1.0), 1.0)
    w = np.clip(w, 0.0, 1.0)
    exact_hi = grid >= t[-1]
    last = np.clip(right - 1, 0, len(t) - 1)
    found = _Weights(lo, hi, w, exact_hi, last, _run(lo, exact_hi))
    for x in (lo, hi, w, exact_hi, last):
        x.flags.writeable = False
    return found


def _right_of(t: np.ndarray, x: float, hint: int) -> int:
    """``np.searchsorted(t, x, side="right")`` (t non-decreasing), found by galloping from
    row ``hint``: the rows it reads lie near the answer and the hint."""
    n = len(t)
    lo = min(max(hint, 0), n)  # invariant below: every t[:lo] <= x
    step = 1
    while lo > 0 and t[lo - 1] > x:  # the hint is past the answer: back
        lo = max(lo - step, 0)
        step *= 2
    hi, step = lo, 1
    while hi < n and t[hi] <= x:  # forward until a row above x (or the end)
        lo = hi + 1
        hi = min(lo + step, n)
        step *= 2
    return lo + int(np.searchsorted(t[lo:hi], x, side="right"))


def _run(lo: np.ndarray, exact_hi: np.ndarray) -> tuple[int, int] | None:
    """(a, m) when ``lo[:m]`` is a, a + 1, ..., a + m - 1 and exactly the grid times from m
    on are at or past the table's end; else None."""
    m = int(np.count_nonzero(~exact_hi))
    if exact_hi[:m].any() or m == 0:
        return None
    a = int(lo[0])
    if not np.array_equal(lo[:m], np.arange(a, a + m)):
        return None
    return a, m


#: (table times, grid, weights) of the last samplings, newest first
_WEIGHTS: list[tuple[np.ndarray, np.ndarray, _Weights]] = []


class _Pages:
    """A kept table's file mapped read-only (rows of ``row_bytes`` from byte ``data_at``):
    the pages of rows a run or a scan has passed are given back to the kernel (madvise
    DONTNEED; a page touched again is read again from the page cache), so that a long table
    holds no resident memory that grows with its length."""

    def __init__(self, mm: mmap.mmap, data_at: int, row_bytes: int):
        self.mm, self.data_at, self.row_bytes = mm, data_at, row_bytes

    def release(self, a: int, b: int) -> None:
        """Give back the whole pages that rows [a, b) lie on."""
        page = mmap.PAGESIZE
        start = -(-(self.data_at + a * self.row_bytes) // page) * page
        end = (self.data_at + b * self.row_bytes) // page * page
        if end > start:
            self.mm.madvise(mmap.MADV_DONTNEED, start, end - start)


#: rows of one block of a scan over a table (see :meth:`Scenario.row_blocks`)
SCAN_ROWS = 1 << 14


def _row_blocks(n: int, pages: _Pages | None, rows: int = SCAN_ROWS) -> Iterator[tuple[int, int]]:
    for a in range(0, n, rows):
        b = min(a + rows, n)
        yield a, b
        if pages is not None:  # from the start: a scan may have read rows before its block
            pages.release(0, b)


def _same_bits(a: np.ndarray, b: np.ndarray) -> bool:
    """Whether two float arrays hold the same doubles bit for bit (-0.0 is not 0.0)."""
    if a.shape != b.shape or b.dtype != np.float64:
        return False
    return bool(np.array_equal(a.view(np.int64), np.ascontiguousarray(b).view(np.int64)))


def _fail(path: Path, row: int | None, column: str | None, message: str) -> NoReturn:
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
    expects = (tuple(required), tuple(optional), t_start, t_stop, tuple(sorted(types.items())))
    # the file's hash as known while it keeps its size and modification time: a file read
    # before with the same expectations is validated already, and is not read again
    known = known_sha256(path)
    hit = _PARSED.get((known, *expects)) if known is not None else None
    if hit is not None:
        return replace(hit, path=path, time=hit.time.copy(), values=hit.values.copy())
    kept = raw = None
    size = path.stat().st_size
    if size >= KEEP_TABLE_BYTES:  # a table kept in the cache needs no bytes held
        long = size >= STREAM_PARSE_BYTES  # used where it lies in the cache, never whole in memory
        if long or known is not None:
            digest = sha256_file(path)
        else:  # read once and hashed once, whether the cache holds the table or not
            raw, digest = sha256_bytes(path)
        kept = _kept_table(digest, mapped=long)
        if kept is not None:
            raw = None
        checked = _plain_file(path) if kept is None and long else None  # None: the bytes path words why
        if checked is not None:
            kept = _parse_into_cache(path, digest, checked)
            if kept is None:  # a cache that cannot be written: parsed into memory
                parsed = _parse_fast_file(path, checked)
                kept = None if parsed is None else (*parsed, None)
    if kept is None and raw is None:
        raw, digest = sha256_bytes(path)
    key = (digest, *expects)
    scen = _parse(path, raw, digest, required, optional, t_start, t_stop, types, kept)
    del raw  # the file's bytes go before the copy below is made
    if scen.values.nbytes > KEEP_IN_PROCESS_BYTES or scen.pages is not None:  # one long run's table
        return scen
    _PARSED[key] = scen
    while len(_PARSED) > 8:
        del _PARSED[next(iter(_PARSED))]
    return replace(scen, time=scen.time.copy(), values=scen.values.copy())


#: a parsed table larger than this [bytes] is not kept for the next read in this process
#: (a sweep's or suite's scenarios are far smaller; a long run's is read once)
KEEP_IN_PROCESS_BYTES = 1 << 24
#: parsed scenarios by (content hash, expectations): sweeps and suites read one file many times
_PARSED: dict[tuple, Scenario] = {}


def _parse(
    path: Path, raw: bytes | None, digest: str, required, optional, t_start, t_stop, types, kept=None
) -> Scenario:
    """``raw`` is the file's bytes, or None when ``kept`` (the table kept for ``digest``:
    header cells, array, its pages when mapped) is given."""
    fast = kept  # these bytes parsed before: no parser
    if fast is None:
        assert raw is not None, "a scenario without a kept table is parsed from its bytes"
        parsed = _parse_fast(raw)  # a plain table is UTF-8 (an ASCII body): no text copy of the file
        if parsed is not None and len(raw) >= KEEP_TABLE_BYTES:
            _keep_table(digest, *parsed)
        fast = None if parsed is None else (*parsed, None)
    if fast is not None:
        header_cells, data, pages = fast
        header = _check_header(path, header_cells, required, optional)
        if _values_valid(data, header, types, pages):
            return _finish(path, digest, header, data, data.shape[0] + 1, t_start, t_stop, types, pages)
        # some cell is rejected: the cell walk below words the first error, row and column
    if raw is None:  # a kept table these expectations refuse: the cell walk words why
        raw = path.read_bytes()
    text = _text(path, raw)
    rows = _rows(path, text)
    while rows and not any(cell.strip(_BLANK) for cell in rows[-1]):
        rows.pop()
    if not rows:
        _fail(path, None, None, "the file is empty")
    header = _check_header(path, rows[0], required, optional)
    if len(rows) < 2:
        _fail(path, None, None, "the table has no data rows")
    data = np.empty((len(rows) - 1, len(header)))
    for i, row in enumerate(rows[1:]):
        line = i + 2
        if len(row) != len(header):
            _fail(path, line, None, f"{len(row)} cells, expected {len(header)}")
        for j, cell in enumerate(row):
            data[i, j] = _cell_value(path, line, header[j], cell, types, i == 0 and _words(row[0]))
    return _finish(path, digest, header, data, len(rows), t_start, t_stop, types)


#: a line ends at "\n", "\r\n" or "\r" (and nowhere else: a form feed or U+2028 is a character
#: of its cell, which is then refused where it stands)
_LINE_END = re.compile(r"\r\n|\r|\n")
#: what may stand around a cell: spaces and tabs (the fast path's set)
_BLANK = " \t"


def _rows(path: Path, text: str) -> list[list[str]]:
    """The file's rows of cells, one per line (row k is line k); a quoted cell that goes on
    past the end of its line is refused at the row it starts on."""
    lines = _LINE_END.split(text)
    if lines and lines[-1] == "":
        lines.pop()  # the final line's end
    reader = csv.reader(lines)
    rows = []
    for row in reader:
        rows.append(row)
        if reader.line_num != len(rows):
            _fail(path, len(rows), None, "a quoted cell runs past the end of its line")
    return rows


def _text(path: Path, raw: bytes) -> str:
    body = raw[len(codecs.BOM_UTF8) :] if raw.startswith(codecs.BOM_UTF8) else raw
    try:
        return body.decode("utf-8")
    except UnicodeDecodeError as exc:
        at, reason = exc.start, exc.reason
    # where: the text before the bad byte is UTF-8; its lines and commas give row and column
    before = _LINE_END.split(body[:at].decode("utf-8"))
    column = None
    if len(before) > 1:  # a data row: the header's name of its cell
        names = next(csv.reader([_LINE_END.split(body.decode("utf-8", "replace"), 1)[0]]), [])
        j = before[-1].count(",")
        column = names[j].strip(_BLANK).strip('"') if j < len(names) else None
    _fail(
        path, len(before), column, f"not UTF-8 text: byte 0x{body[at]:02X} ({reason}); save the file as UTF-8"
    )


def _check_header(path: Path, cells: list[str], required, optional) -> list[str]:
    header = [h.strip(_BLANK).strip('"') for h in cells]
    if not header:
        _fail(path, 1, None, "the first line is empty: it must be the header, its first column 'time'")
    if header[0] != "time":
        _fail(path, 1, header[0], "the first column must be 'time'")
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
    return header


def _cell_value(path: Path, line: int, column: str, cell: str, types, units_row: bool) -> float:
    """One cell's value, or the error that names its row and column."""
    cell = cell.strip(_BLANK)
    if cell == "":
        _fail(path, line, column, "empty cell")
    kind = types.get(column, "Real")
    if kind == "Boolean" and cell.lower() in ("true", "false"):
        return 1.0 if cell.lower() == "true" else 0.0
    try:
        value = parse_decimal(cell)  # not 1_000
    except ValueError:
        if units_row:
            _fail(
                path,
                line,
                column,
                f"non-numeric value {cell!r}: a units row is not part of the format (units are SI base units)",
            )
        if any(c.isdigit() and not c.isascii() for c in cell):
            _fail(path, line, column, f"non-numeric value {cell!r}: {how_to_write(cell)}")
        _fail(path, line, column, f"non-numeric value {cell!r}")
    if not math.isfinite(value):
        _fail(path, line, column, f"value {cell!r} is not finite")
    if kind == "Boolean" and value not in (0.0, 1.0):
        _fail(path, line, column, f"value {cell!r} is not a Boolean (0, 1, true or false)")
    if kind in ("Integer", "Enumeration") and not value.is_integer():
        _fail(path, line, column, f"value {cell!r} is not an integer ({kind} input)")
    if kind in ("Integer", "Enumeration") and abs(value) > 2**31 - 1:
        _fail(path, line, column, f"value {cell!r} does not fit a 32-bit {kind}")
    if kind in FMI3_INT_RANGES:  # FMI 3.0's other integer types
        if not value.is_integer():
            _fail(path, line, column, f"value {cell!r} is not an integer ({kind} input)")
        lo, hi = FMI3_INT_RANGES[kind]
        if not lo <= value <= hi:
            _fail(path, line, column, f"value {cell!r} does not fit an {kind} [{lo}, {hi}]")
    return value


#: the bytes a data row of plain decimal numbers is made of; anything else takes the cell walk
_PLAIN = b"0123456789.eE+-, \t\n"
#: characters str.splitlines breaks a line at, besides "\n"
_LINE_BREAKS = "\r\x0b\x0c\x1c\x1d\x1e\x85\u2028\u2029"


def _parse_fast(raw: bytes) -> tuple[list[str], np.ndarray] | None:
    """Header cells and the data as an array, parsed by Arrow's C CSV reader; None when the
    file is not a plain numeric table (quotes, words, blank or short rows, line breaks other
    than "\n" and "\r\n", a header that is not UTF-8) or any cell fails to parse: the cell
    walk then reads it and words the error. Arrow's number parser (fast_float) rounds
    correctly, as Python's ``float`` does, so both give the same bits for every cell this
    path accepts. The body is parsed where it lies in ``raw`` (no copy of the file)."""
    first = raw.find(b"\n")
    if first < 0:
        return None
    try:
        head = raw[:first].decode("utf-8-sig").removesuffix("\r")
    except UnicodeDecodeError:
        return None
    if '"' in head or any(c in head for c in _LINE_BREAKS):
        return None
    body: bytes | memoryview
    end = len(raw)
    if raw.find(b"\r", first + 1) >= 0:
        body = raw[first + 1 :].replace(b"\r\n", b"\n")
        if b"\r" in body:
            return None
        body = body.rstrip(b"\n")
    else:
        while end > first + 1 and raw[end - 1] == 0x0A:  # bytes.rstrip(b"\n"), without the copy
            end -= 1
        body = memoryview(raw)[first + 1 : end]
    if not body or not _only(body, _PLAIN):
        return None
    header_cells = next(csv.reader([head]))
    n_rows = (raw.count(b"\n", first + 1, end) if isinstance(body, memoryview) else body.count(b"\n")) + 1
    import pyarrow as pa  # noqa: PLC0415 (lazy: pyarrow only for a large plain CSV)

    data = _arrow_rows(pa.py_buffer(body), len(header_cells), n_rows)
    return None if data is None else (header_cells, data)


#: bytes of CSV text Arrow parses into one batch (its buffers and read-ahead are a few of these)
_ARROW_BLOCK = 1 << 18


def _arrow_rows(
    source, n_cols: int, n_rows: int, skip_rows: int = 0, out: np.ndarray | None = None, written=None
) -> np.ndarray | None:
    """The ``n_rows`` x ``n_cols`` doubles of a plain CSV body (after ``skip_rows`` lines)
    read by Arrow batch by batch into one array (``out`` when given; ``written(a, b)`` is
    called when rows [a, b) are filled); None if a cell does not parse, a row is short or
    the count differs."""
    import pyarrow as pa  # noqa: PLC0415 (lazy: pyarrow only for a large plain CSV)
    import pyarrow.csv as pcsv  # noqa: PLC0415 (lazy: as above)

    names = [f"c{j}" for j in range(n_cols)]
    data = np.empty((n_rows, n_cols)) if out is None else out
    row = 0
    try:  # batch by batch into the array: the parsed table never exists whole beside it
        reader = pcsv.open_csv(
            source,
            read_options=pcsv.ReadOptions(
                column_names=names, use_threads=False, skip_rows=skip_rows, block_size=_ARROW_BLOCK
            ),
            parse_options=pcsv.ParseOptions(ignore_empty_lines=False),
            convert_options=pcsv.ConvertOptions(
                column_types={n: pa.float64() for n in names},
                null_values=[],
                strings_can_be_null=False,
                quoted_strings_can_be_null=False,
            ),
        )
        for batch in reader:
            m = batch.num_rows
            if row + m > n_rows:
                return None
            for j, column in enumerate(batch.columns):
                if column.null_count:
                    return None
                # the batch's value buffers as they are (no pandas in between)
                data[row : row + m, j] = np.frombuffer(column.buffers()[1], np.float64, m, 8 * column.offset)
            if written is not None:
                written(row, row + m)
            row += m
    except pa.ArrowException:
        return None
    return data if row == n_rows else None


#: a scenario file of this size [bytes] or more is parsed from the file, block by block,
#: never held whole in memory (when it is a plain table)
STREAM_PARSE_BYTES = 1 << 23
_BLOCK = 1 << 24


def _parse_fast_file(path: Path, checked=None) -> tuple[list[str], np.ndarray] | None:
    """:func:`_parse_fast` on a file, reading it a block at a time: the same header and body
    checks, the same array; None (the caller then reads the bytes) for what that path
    refuses and also for carriage returns or blank lines at the end. ``checked``: what
    :func:`_plain_file` found for it, when already asked."""
    checked = checked if checked is not None else _plain_file(path)
    if checked is None:
        return None
    header_cells, n_rows, st = checked
    data = _arrow_rows(str(path), len(header_cells), n_rows, skip_rows=1)
    if not _unchanged(path, st):  # rewritten meanwhile
        return None
    return None if data is None else (header_cells, data)


def _unchanged(path: Path, st: os.stat_result) -> bool:
    """Whether the file keeps the size and both times ``st`` saw (its status change time
    moves with every write, even one that restores the modification time)."""
    after = path.stat()
    return all(getattr(after, k) == getattr(st, k) for k in ("st_size", "st_mtime_ns", "st_ctime_ns"))


def _plain_file(path: Path) -> tuple[list[str], int, os.stat_result] | None:
    """The header cells and the number of data rows of a file :func:`_parse_fast_file` can
    parse, and its status before it was read; None for one it cannot."""
    st = path.stat()
    with open(path, "rb") as f:
        first = f.readline()
        if not first.endswith(b"\n"):
            return None
        try:
            head = first[:-1].decode("utf-8-sig").removesuffix("\r")
        except UnicodeDecodeError:
            return None
        if '"' in head or any(c in head for c in _LINE_BREAKS):
            return None
        newlines, trailing, content = 0, 0, False
        for block in iter(lambda: f.read(_BLOCK), b""):
            if b"\r" in block or block.translate(None, _PLAIN):
                return None
            newlines += block.count(b"\n")
            kept = block.rstrip(b"\n")
            trailing = trailing + len(block) if not kept else len(block) - len(kept)
            content = content or bool(kept)
    if not content or trailing > 1:
        return None
    return next(csv.reader([head])), newlines - trailing + 1, st


def _only(body: bytes | memoryview, allowed: bytes, block: int = 1 << 24) -> bool:
    """Whether ``body`` holds only the bytes ``allowed`` (checked a block at a time)."""
    return not any(bytes(body[i : i + block]).translate(None, allowed) for i in range(0, len(body), block))


#: tables parsed by the C parser from files of this size [bytes] and more are kept in the cache
#: (``<cache>/tables``) by their bytes' SHA-256, so that the next process that reads the same
#: bytes loads the array instead of loading pyarrow and parsing; the most recent are kept
KEEP_TABLE_BYTES = 1 << 16
_KEPT_TABLES = 32
#: a kept table: this line, a JSON line (header, rows, cols, crc32 of the data, data_at) padded
#: to ``data_at`` (a multiple of the page size), then the rows as little-endian doubles
_TABLE_MAGIC = b"helicosim-table 2\n"
_TABLE_HEAD = 1 << 12


def _table_path(digest: str) -> Path:
    return cache_dir() / "tables" / f"{digest}.bin"


def _table_meta(f) -> tuple[list[str], int, int, int, int] | None:
    """(header cells, rows, cols, crc32, data_at) of a kept table's file, or None."""
    if f.read(len(_TABLE_MAGIC)) != _TABLE_MAGIC:
        return None
    meta = json.loads(f.readline())
    rows, cols, crc, at = (int(meta[k]) for k in ("rows", "cols", "crc32", "data_at"))
    cells = list(meta["header"])
    if rows < 0 or cols < 1 or len(cells) != cols or at < f.tell() or at % _TABLE_HEAD:
        return None
    return [str(c) for c in cells], rows, cols, crc, at


def _kept_table(digest: str, mapped: bool = False) -> tuple[list[str], np.ndarray, _Pages | None] | None:
    """The header cells and the array :func:`_parse_fast` gave for the bytes of SHA-256
    ``digest``, as kept by :func:`_keep_table`; None when none is kept, or it is damaged.
    ``mapped``: the array is a read-only view of the file mapped, with its :class:`_Pages`
    (its check sum read a block at a time, the pages given back behind)."""
    try:
        with open(_table_path(digest), "rb") as f:
            found = _table_meta(f)
            if found is None:
                return None
            cells, rows, cols, crc, at = found
            if os.fstat(f.fileno()).st_size != at + rows * cols * 8:
                return None
            if mapped and rows:
                mm = mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ)
                data = np.frombuffer(mm, dtype="<f8", count=rows * cols, offset=at).reshape(rows, cols)
                pages = _Pages(mm, at, cols * 8)
                got = 0
                for a, b in _row_blocks(rows, pages):
                    got = zlib.crc32(data[a:b].data.cast("B"), got)
                if got != crc:
                    return None
                return cells, data, pages
            f.seek(at)
            data = np.empty((rows, cols), dtype="<f8")  # read into the array: no copy of the file
            if f.readinto(data.data.cast("B")) != data.nbytes or f.read(1):
                return None
    except (OSError, RuntimeError, ValueError, KeyError, TypeError):  # RuntimeError: no home folder
        return None
    if zlib.crc32(data.data.cast("B")) != crc:
        return None
    return cells, data.astype(np.float64, copy=False), None


def _table_head(header_cells: list[str], rows: int, cols: int, crc: int) -> bytes:
    """A kept table's magic and JSON line, padded with spaces to its ``data_at``."""
    meta = {"header": header_cells, "rows": rows, "cols": cols, "crc32": crc, "data_at": 0}
    size = len(_TABLE_MAGIC) + len(json.dumps(meta)) + 16
    meta["data_at"] = at = -(-size // _TABLE_HEAD) * _TABLE_HEAD
    line = _TABLE_MAGIC + json.dumps(meta).encode()
    return line + b" " * (at - len(line) - 1) + b"\n"


def _into_cache(digest: str, write) -> bool:
    """Write a kept table through ``write(file)`` (:func:`~helicosim.paths.keep_in_cache`: whole
    or not at all, the oldest beyond the most recent few removed); False when the cache
    cannot be written."""
    try:
        path = _table_path(digest)
    except RuntimeError:  # no home folder: no cache
        return False
    return keep_in_cache(path, write, _KEPT_TABLES, "*.bin")


def _keep_table(digest: str, header_cells: list[str], data: np.ndarray) -> None:
    """Keep a parsed table in the cache; a cache that cannot be written is left alone."""
    body = np.ascontiguousarray(data, dtype="<f8")  # written as it lies (no copy on little-endian)

    def write(f) -> bool:
        f.write(_table_head(header_cells, data.shape[0], data.shape[1], zlib.crc32(body.data.cast("B"))))
        f.write(body.data.cast("B"))
        return True

    _into_cache(digest, write)


def _parse_into_cache(path: Path, digest: str, checked) -> tuple[list[str], np.ndarray, _Pages | None] | None:
    """:func:`_parse_fast_file` of a plain table (``checked``: what :func:`_plain_file`
    found) with the array written where it is kept in the cache (the file mapped while
    Arrow's batches fill it, the rows' pages given back as they are written), then that
    table mapped (:func:`_kept_table`): a long table is never whole in memory. None when a
    cell does not parse, the file changed meanwhile or the cache cannot be written."""
    header_cells, n_rows, checked_stat = checked
    cols = len(header_cells)
    head = _table_head(header_cells, n_rows, cols, 0)

    def write(f) -> bool:
        f.truncate(len(head) + n_rows * cols * 8)
        mm = mmap.mmap(f.fileno(), 0)  # closed when the last view of it goes
        out = np.frombuffer(mm, dtype="<f8", count=n_rows * cols, offset=len(head)).reshape(n_rows, cols)
        pages = _Pages(mm, len(head), cols * 8)
        crc = 0

        def written(a: int, b: int) -> None:
            nonlocal crc
            crc = zlib.crc32(out[a:b].data.cast("B"), crc)
            pages.release(a, b)

        ok = _arrow_rows(str(path), cols, n_rows, skip_rows=1, out=out, written=written) is not None
        mm[: len(head)] = _table_head(header_cells, n_rows, cols, crc)
        mm.flush()
        return ok and _unchanged(path, checked_stat)

    if n_rows == 0 or not _into_cache(digest, write):
        return None
    return _kept_table(digest, mapped=True)


def _values_valid(data: np.ndarray, header: list[str], types, pages: _Pages | None = None) -> bool:
    """Whether every cell passes :func:`_cell_value`'s checks (a block of rows at a time)."""
    return all(_block_valid(data[a:b], header, types) for a, b in _row_blocks(len(data), pages))


def _block_valid(data: np.ndarray, header: list[str], types) -> bool:
    if not np.isfinite(data).all():
        return False
    for j, name in enumerate(header):
        kind = types.get(name, "Real")
        v = data[:, j]
        if kind == "Boolean" and not ((v == 0.0) | (v == 1.0)).all():
            return False
        if kind in ("Integer", "Enumeration") and not ((v == np.floor(v)) & (np.abs(v) <= 2**31 - 1)).all():
            return False
        if kind in FMI3_INT_RANGES:
            lo, hi = FMI3_INT_RANGES[kind]  # compared as Python numbers: 2**64 - 1 is no float
            if not all(x.is_integer() and lo <= x <= hi for x in v.tolist()):
                return False
    return True


def _first_bad_time(time: np.ndarray, pages: _Pages | None) -> int | None:
    """The first row index whose time decreases or appears a third time, a block at a time."""
    for a, b in _row_blocks(len(time), pages):
        lo = max(a - 2, 0)  # the two rows before the block: its first rows' predecessors
        t = time[lo:b]
        firsts = [np.flatnonzero(t[1:] < t[:-1]) + 1 + lo]
        if len(t) > 2:
            firsts.append(np.flatnonzero((t[2:] == t[1:-1]) & (t[1:-1] == t[:-2])) + 2 + lo)
        bad = [int(x[0]) for x in (f[f >= a] for f in firsts) if len(x)]
        if bad:
            return min(bad)  # the first bad row (numpy.ma, which union1d loads, is not needed)
    return None


def _finish(
    path: Path, digest: str, header, data, n_lines: int, t_start, t_stop, types, pages: _Pages | None = None
) -> Scenario:
    """Check the time column of a parsed table (``n_lines``: its last row's line number)."""
    columns = header[1:]
    time = data[:, 0]
    i = _first_bad_time(time, pages) if len(time) > 1 else None
    if i is not None:
        if time[i] < time[i - 1]:
            _fail(path, i + 2, "time", f"time decreases ({time[i]:.10g} after {time[i - 1]:.10g})")
        _fail(path, i + 2, "time", f"time {time[i]:.10g} appears three times (a jump is two rows)")
    if t_start is not None and time[0] > t_start + 1e-12:
        _fail(path, 2, "time", f"the table starts at {time[0]:.10g} s, after the run start {t_start:.10g} s")
    if t_stop is not None and time[-1] < t_stop - 1e-12:
        _fail(
            path,
            n_lines,
            "time",
            f"the table ends at {time[-1]:.10g} s, before the run end {t_stop:.10g} s",
        )
    if not time[-1] > time[0]:
        _fail(path, n_lines, "time", "the table spans no time: it needs rows at two different times")
    return Scenario(
        path=path,
        columns=columns,
        time=time,
        values=data[:, 1:],
        sha256=digest,
        held=frozenset(c for c in columns if types.get(c, "Real") not in ("Real", "Float32")),
        pages=pages,
    )


def _words(cell: str) -> bool:
    """Whether a first data row's first cell reads as a unit (no digit at all: ``s``, ``[s]``)."""
    return not any(c.isdigit() for c in cell)


def write_scenario(path: str | Path, columns: dict[str, np.ndarray]) -> None:
    """Write a scenario CSV (``time`` first) with values that read back bit for bit."""
    names = ["time"] + [c for c in columns if c != "time"]
    n = len(columns["time"])
    with open(path, "w", newline="") as f:
        f.write(",".join(names) + "\n")
        cols = [np.asarray(columns[c], dtype=float) for c in names]
        for i in range(n):
            f.write(",".join(repr(float(c[i])) for c in cols) + "\n")
