"""The record of a run: :class:`Recorder` (rows filled by the loop), :class:`RecordFile`
(a streamed record: ``results.csv`` written as the rows come, the columns the metrics read
in a spool file, and on request ``results.parquet`` or ``results.arrow``: :class:`ColumnarFile`)
and :class:`RunRecord` (what a run returns).

A recorder holds either the whole record (``sink=None``: the rows of every step, as the
step-by-step API, sweeps and suites use it) or a buffer of :func:`chunk_rows` rows that the
loop fills in segments: after each segment the buffer's rows go to the sink and the buffer
is reused, so the memory a run holds for its record does not grow with its length.
"""

from __future__ import annotations

import bisect
import os
from collections.abc import Callable
from dataclasses import dataclass, field
from io import BufferedRandom
from pathlib import Path
from typing import BinaryIO

import numpy as np
import orjson

from helicosim.errors import HelicosimError

#: rows of a streamed record's buffer (``HELICOSIM_RECORD_CHUNK_ROWS`` overrides it)
CHUNK_ROWS = 8192
#: rows formatted and written at a time to results.csv
CSV_BLOCK_ROWS = 4096
#: the spool file of a streamed record, in the run's temporary folder (removed at the end)
SPOOL = "record.spool"
#: an upper bound of the characters one value takes in results.csv (``repr`` of a double
#: is at most 24 characters) with its separator
CSV_VALUE_BYTES = 25


def chunk_rows() -> int:
    """The rows of a streamed record's buffer (at least 2: row k and row k + 1);
    ``HELICOSIM_RECORD_CHUNK_ROWS``, when set, a whole number of rows in the digits 0-9."""
    text = os.environ.get("HELICOSIM_RECORD_CHUNK_ROWS", "")
    if not text:  # unset or empty
        return CHUNK_ROWS
    rows = int(text) if text.isascii() and text.isdigit() else 0
    if rows < 2:
        raise HelicosimError(
            f"HELICOSIM_RECORD_CHUNK_ROWS={text!r}: expected a whole number of rows, at least 2 "
            f"(unset: {CHUNK_ROWS})"
        )
    return rows


def csv_bytes(data: np.ndarray) -> bytes | memoryview:
    """The rows of ``data`` as CSV text (ASCII bytes), each double in the shortest digits that
    read back bit for bit. Finite rows go through orjson's C float formatter (``repr``'s
    digits, about 6x faster than ``repr`` per value in Python; its exponent without a
    leading zero: ``1e-7`` where ``repr`` writes ``1e-07``) as one flat JSON array, whose
    every n-th comma (n columns) becomes a row's end; rows with NaN or infinities, which JSON
    cannot hold, are formatted with ``repr``."""
    if len(data) == 0:
        return b""
    finite = np.isfinite(data).all(axis=1)
    if finite.all():
        flat = np.ascontiguousarray(data, dtype=np.float64).reshape(-1)
        text = bytearray(orjson.dumps(flat, option=orjson.OPT_SERIALIZE_NUMPY))  # [v,v,...,v]
        chars = np.frombuffer(text, dtype=np.uint8)
        chars[np.flatnonzero(chars == _COMMA)[data.shape[1] - 1 :: data.shape[1]]] = _NEWLINE
        chars[-1] = _NEWLINE  # the closing bracket
        return memoryview(text)[1:]  # after the opening one
    return b"".join(
        csv_bytes(data[i : i + 1]) if ok else (",".join(map(repr, data[i].tolist())) + "\n").encode("ascii")
        for i, ok in enumerate(finite)
    )


_COMMA, _NEWLINE = ord(","), ord("\n")


def format_csv_rows(data: np.ndarray) -> str:
    """:func:`csv_bytes` as text."""
    return bytes(csv_bytes(data)).decode("ascii")


def write_csv_rows(f: BinaryIO, data: np.ndarray, block_rows: int = CSV_BLOCK_ROWS) -> None:
    """``data`` appended to the open binary file ``f`` in blocks of rows (the text of one
    block exists at a time); the same bytes as :func:`csv_bytes` of the whole."""
    for i in range(0, len(data), block_rows):
        f.write(csv_bytes(data[i : i + block_rows]))


def csv_header(columns: list[str]) -> bytes:
    """The header line of results.csv (UTF-8)."""
    return (",".join(columns) + "\n").encode("utf-8")


class RecordWriteError(Exception):
    """A streamed record's files could not be written (its text: the system's reason)."""


#: the record's columnar formats beside results.csv: name -> file name
RECORD_FORMATS = {"parquet": "results.parquet", "arrow": "results.arrow"}
#: upper bound of the bytes a columnar file takes beyond its doubles, per block written
#: (a Parquet row group's or an Arrow record batch's metadata) and per column
COLUMNAR_BLOCK_BYTES = 512


class ColumnarFile:
    """The record as ``results.parquet`` (Parquet, plain-encoded, Snappy-compressed) or ``results.arrow``
    (an Arrow IPC file, as pandas' ``read_feather`` reads it): the columns of results.csv as
    float64 columns, each field carrying its unit (``unit`` in its metadata, where the record
    has one); each block of rows written is a row group or record batch. Doubles are stored
    as they are: pandas reads back the record bit for bit."""

    def __init__(self, path: Path, kind: str, units: dict[str, str] | None = None):
        self.path, self.kind, self.units = Path(path), kind, units or {}
        self._writer = None
        self._schema = None

    def open(self, columns: list[str]) -> None:
        import pyarrow as pa  # noqa: PLC0415 (lazy: only a run that asks for the format loads Arrow)

        fields = []
        for c in columns:
            unit = "s" if c == "time" else self.units.get(c, "")
            fields.append(pa.field(c, pa.float64(), metadata={"unit": unit} if unit else None))
        self._schema = pa.schema(fields)
        try:
            if self.kind == "parquet":
                import pyarrow.parquet as pq  # noqa: PLC0415 (lazy: as above)

                # plain encoding: a column of distinct doubles takes 8 bytes a value (a dictionary
                # over a row group's values would add its indices to them)
                self._writer = pq.ParquetWriter(
                    str(self.path), self._schema, compression="snappy", use_dictionary=False
                )
            else:
                import pyarrow.ipc  # noqa: PLC0415 (lazy: as above)

                self._writer = pa.ipc.new_file(str(self.path), self._schema)
        except OSError as exc:
            raise RecordWriteError(exc.strerror or str(exc)) from None

    def write(self, block: np.ndarray) -> None:
        """Append the rows ``block`` (one row group or record batch)."""
        if not len(block):
            return
        import pyarrow as pa  # noqa: PLC0415 (lazy: as above)

        assert self._writer is not None and self._schema is not None, "open() comes first"
        # each column's doubles as the array's buffer (pa.array of a NumPy array would import pandas)
        arrays = [
            pa.Array.from_buffers(pa.float64(), len(block), [None, pa.py_buffer(_column(block, j))])
            for j in range(block.shape[1])
        ]
        batch = pa.RecordBatch.from_arrays(arrays, schema=self._schema)
        try:
            self._writer.write_batch(batch)
        except OSError as exc:
            raise RecordWriteError(exc.strerror or str(exc)) from None

    @property
    def is_open(self) -> bool:
        return self._writer is not None

    def close(self) -> None:
        if self._writer is None:
            return
        try:
            self._writer.close()
        except OSError as exc:
            raise RecordWriteError(exc.strerror or str(exc)) from None
        finally:
            self._writer = None


def kept_rows(n: int, every: int) -> np.ndarray | None:
    """The rows of a record of n rows that results.csv holds at ``every``: 0, every, 2 every,
    ... and the last (None: every row). A record held whole is written at these rows;
    :class:`RecordFile` keeps the same ones block by block."""
    if every == 1 or n == 0:
        return None
    rows = np.arange(0, n, every)
    return rows if rows[-1] == n - 1 else np.append(rows, n - 1)


def _column(block: np.ndarray, j: int) -> np.ndarray:
    return np.ascontiguousarray(block[:, j], dtype=np.float64)


def write_columnar(
    folder: Path,
    formats,
    columns: list[str],
    data: np.ndarray,
    units=None,
    block_rows: int | None = None,
) -> None:
    """A whole record (``data``) as each of ``formats`` into ``folder``, a block of rows at a
    time (a row group or record batch each; default: :func:`chunk_rows`, a streamed record's)."""
    block_rows = block_rows or chunk_rows()
    for kind in formats:
        f = ColumnarFile(Path(folder) / RECORD_FORMATS[kind], kind, units)
        f.open(columns)
        try:
            for i in range(0, len(data), block_rows):
                f.write(data[i : i + block_rows])
        finally:
            f.close()


@dataclass
class Cut:
    """The first row of a streamed record with a non-finite output: the record ends before it."""

    row: int  # index in the record
    column: str
    value: float
    time: float


class RecordFile:
    """A record streamed into ``folder``: ``results.csv`` (the header, then each block of
    rows as it comes, the same bytes as a whole record written at once) and the spool of
    the columns ``spooled`` names (the metrics' columns), block by block, each block's
    columns one after another, read back one whole column at a time (:meth:`column`).

    Rows from the first one with a non-finite output on are not kept (:attr:`cut`): a run
    that produces one ends with status ``error`` and the rows before it.

    With ``every`` > 1, ``results.csv`` and the columnar files hold the rows k = 0, every,
    2 every, ... and the last row kept (:func:`kept_rows`; the spool, and so the metrics, every
    row).
    """

    def __init__(
        self,
        folder: Path,
        spooled: list[str],
        every: int = 1,
        formats=(),
        units: dict[str, str] | None = None,
    ):
        self.folder = Path(folder)
        self.every = every
        #: the record's columnar files beside results.csv (``formats``: keys of RECORD_FORMATS)
        self.columnar = [ColumnarFile(self.folder / RECORD_FORMATS[k], k, units) for k in formats]
        self._last: np.ndarray | None = None  # the last row kept, when results.csv does not hold it
        self.wanted = list(spooled)
        self.columns: list[str] = []
        self.outputs = slice(1, 1)  # the record's output columns (not time, not the scenario's)
        self.spooled: list[int] = []  # record column of each spooled column
        self.blocks: list[int] = []  # rows of each spooled block
        self._firsts: list[int] = []  # the first row of each spooled block
        self.rows = 0  # rows kept
        self.last_time: float | None = None
        self.cut: Cut | None = None
        self._csv: BinaryIO | None = None
        self._spool: BufferedRandom | None = None

    def open(self, columns: list[str], n_scenario: int) -> None:
        """Start the files of a record with ``columns`` (the last ``n_scenario`` the scenario's)."""
        self.columns = list(columns)
        self.outputs = slice(1, len(columns) - n_scenario)
        idx = {c: i for i, c in enumerate(columns)}
        self.spooled = sorted({0, *(idx[c] for c in self.wanted if c in idx)})
        try:
            self.folder.mkdir(parents=True, exist_ok=True)
            self._csv = open(self.folder / "results.csv", "wb")  # noqa: SIM115 - closed in close()
            self._csv.write(csv_header(columns))
            self._spool = open(self.folder / SPOOL, "w+b")  # noqa: SIM115 - closed in close()
        except OSError as exc:
            raise RecordWriteError(exc.strerror or str(exc)) from None
        for f in self.columnar:
            f.open(self.columns)

    def write(self, block: np.ndarray) -> None:
        """Append the record rows ``block`` (after the rows written before)."""
        if self.cut is not None or not len(block):
            return
        outs = block[:, self.outputs]
        bad = np.nonzero(~np.isfinite(outs).all(axis=1))[0]
        if len(bad):
            i = int(bad[0])
            j = int(np.nonzero(~np.isfinite(outs[i]))[0][0])
            self.cut = Cut(
                self.rows + i, self.columns[self.outputs.start + j], float(outs[i, j]), float(block[i, 0])
            )
            block = block[:i]
            if not len(block):
                return
        assert self._csv is not None and self._spool is not None, "open() comes first"
        try:
            # every row, or the rows whose index is a multiple of every
            kept = block if self.every == 1 else block[(-self.rows) % self.every :: self.every]
            write_csv_rows(self._csv, kept)
            for f in self.columnar:
                f.write(kept)
            if self.every != 1:
                last = self.rows + len(block) - 1
                self._last = None if last % self.every == 0 else block[-1].copy()
            # through the file object, whose error names the reason (ndarray.tofile's does not)
            self._spool.write(np.ascontiguousarray(block[:, self.spooled].T).data)
        except OSError as exc:
            raise RecordWriteError(exc.strerror or str(exc)) from None
        self.blocks.append(len(block))
        self._firsts.append(self.rows)
        self.rows += len(block)
        self.last_time = float(block[-1, 0])

    def column(self, j: int, a: int = 0, b: int | None = None) -> np.ndarray:
        """Rows [a, b) (default: every row kept) of record column ``j`` (one the spool
        holds), as one array."""
        assert self._spool is not None, "open() comes first"
        try:
            self._spool.flush()
        except OSError as exc:
            raise RecordWriteError(exc.strerror or str(exc)) from None
        b = self.rows if b is None else b
        at = self.spooled.index(j)
        out = np.empty(max(b - a, 0))
        width = len(self.spooled)
        first = max(bisect.bisect_right(self._firsts, a) - 1, 0)  # the block that holds row a
        row = self._firsts[first] if self._firsts else 0
        pos = width * row * 8
        for n in self.blocks[first:]:
            lo, hi = max(a, row), min(b, row + n)  # the block's rows that are asked for
            if lo < hi:
                self._spool.seek(pos + (at * n + lo - row) * 8)
                got = self._spool.readinto(out[lo - a : hi - a].data.cast("B"))
                if got != (hi - lo) * 8:
                    raise RecordWriteError(f"{self.folder / SPOOL}: the spool ended early")
            pos += width * n * 8
            row += n
            if row >= b:
                break
        return out

    @property
    def is_open(self) -> bool:
        return self._csv is not None or self._spool is not None or any(c.is_open for c in self.columnar)

    def close(self) -> None:
        """Write the last row kept into results.csv (and the columnar files) if it holds only
        every n-th row and not that one; close results.csv and the columnar files and remove
        the spool."""
        error: RecordWriteError | None = None
        try:
            try:
                if self._csv is not None and self._last is not None:
                    self._csv.write(csv_bytes(self._last[None, :]))
                    for c in self.columnar:
                        c.write(self._last[None, :])
                    self._last = None
            except OSError as exc:  # results.csv's last text could not be written
                error = RecordWriteError(exc.strerror or str(exc))
            except RecordWriteError as exc:  # nor a columnar file's last row
                error = exc
        finally:  # every file closed, whatever happened before (the first error is raised)
            for f in (self._csv, self._spool):
                try:
                    if f is not None:
                        f.close()
                except OSError as exc:
                    error = error or RecordWriteError(exc.strerror or str(exc))
            self._csv = self._spool = None
            (self.folder / SPOOL).unlink(missing_ok=True)
            for c in self.columnar:
                try:
                    c.close()
                except RecordWriteError as exc:
                    error = error or exc
        if error is not None:
            raise error


class Columns:
    """A streamed record's columns for the metrics: ``columns`` (every column's name),
    ``column(j, a, b)`` rows [a, b) of a column read back from the spool, ``len()`` the rows."""

    def __init__(self, sink: RecordFile):
        self.sink = sink
        self.columns = sink.columns

    def __len__(self) -> int:
        return self.sink.rows

    def column(self, j: int, a: int = 0, b: int | None = None) -> np.ndarray:
        return self.sink.column(j, a, b)


@dataclass
class RunRecord:
    """What a run recorded: ``data[k]`` is the row at ``data[k, 0]`` (time). A streamed
    record (``sink`` set) holds no rows here: they are in the sink's folder."""

    columns: list[str]
    data: np.ndarray
    status: str = "complete"  # complete | terminated (by an FMU) | incomplete | failed | interrupted
    message: str = ""
    warnings: list[str] = field(default_factory=list)
    log: dict[str, list[str]] = field(default_factory=dict)
    units: dict[str, str] = field(default_factory=dict)
    loop_seconds: float = 0.0  # wall time of the stepping loop alone
    loop_cpu_seconds: float = 0.0  # CPU time of this thread in the stepping loop (the FMUs' too)
    reported: dict = field(default_factory=dict)  # {(component, variable): start value read back}
    algebraic: dict | None = None  # the algebraic loops' iterations and residuals, when solved
    text: dict[str, list[str]] = field(default_factory=dict)  # String/Binary outputs, one value a row
    sink: RecordFile | None = None  # where a streamed record's rows went

    @property
    def rows(self) -> int:
        return self.sink.rows if self.sink is not None else len(self.data)

    @property
    def last_time(self) -> float | None:
        if self.sink is not None:
            return self.sink.last_time
        return float(self.data[-1, 0]) if len(self.data) else None


class Recorder:
    """The record: row k holds t_k, every component's outputs at t_k and the scenario row
    k (FMPy keeps the same split of input and recorder).

    Without a sink the whole record is preallocated (``data[k]`` is row k). With a sink the
    buffer ``data`` holds rows ``base .. base + len(data) - 1``: the loop steps while the
    row it records fits (:meth:`last_step`), then :meth:`flush` hands the rows recorded to
    the sink and the buffer starts again at the next row (its time and scenario columns
    filled, the outputs NaN until recorded).
    """

    def __init__(
        self,
        grid: np.ndarray | None,
        instances: dict,
        scenario_columns: list[str],
        scen: np.ndarray | None,
        sink: RecordFile | None = None,
        span: tuple[float, float, int] | None = None,
        sample: Callable[[np.ndarray], np.ndarray] | None = None,
    ):
        """``grid`` and ``scen``: the whole record's times and scenario rows; or, with a
        ``sink``, ``span = (t0, h, n)`` and ``sample(times)`` the scenario rows at times."""
        self.columns = ["time"]
        self.starts = []
        for name, inst in instances.items():
            self.starts.append((inst, len(self.columns)))
            self.columns += [f"{name}.{v}" for v in inst.output_names]
        self.first_scen = len(self.columns)
        self.columns += [f"scenario.{c}" for c in scenario_columns]
        self.sink = sink
        self.base = 0  # record row of data[0]
        self.rows = 0  # rows recorded
        if sink is None:
            assert grid is not None and scen is not None, "an unstreamed record takes the grid and scenario"
            self.data = np.full((len(grid), len(self.columns)), np.nan)
            self.data[:, 0] = grid
            self.data[:, self.first_scen :] = scen
        else:
            assert span is not None, "a streamed record takes the span"
            self.span, self.sample = span, sample
            self.data = np.empty((min(chunk_rows(), span[2] + 1), len(self.columns)))
            sink.open(self.columns, len(scenario_columns))
            self._fill()
        # String and Binary outputs (Binary as hexadecimal text): one list of values a column
        self.text: dict[str, list[str]] = {
            f"{name}.{v.name}": [] for name, inst in instances.items() for v in inst.text_outputs
        }

    def _fill(self) -> None:
        """The buffer's rows from ``base`` on: times and scenario rows; outputs NaN."""
        t0, h, n = self.span
        rows = min(len(self.data), n + 1 - self.base)
        self.data[:, 1 : self.first_scen] = np.nan
        grid = t0 + np.arange(self.base, self.base + rows) * h
        self.data[:rows, 0] = grid
        if self.first_scen < len(self.columns) and self.sample is not None:
            self.data[:rows, self.first_scen :] = self.sample(grid)

    def last_step(self, k: int, n: int) -> int:
        """The end (exclusive) of the steps from k on whose rows fit the buffer, at most n;
        with a sink, the buffer is flushed first when step k's row does not fit."""
        if self.sink is None:
            return n
        if k + 1 >= self.base + len(self.data):
            self.flush()
        return min(n, self.base + len(self.data) - 1)

    def flush(self) -> None:
        """Hand the rows recorded in the buffer to the sink; the buffer starts at the next row."""
        if self.sink is None or self.rows <= self.base:
            return
        self.sink.write(self.data[: self.rows - self.base])
        self.base = self.rows
        self._fill()

    def row(self, k: int) -> np.ndarray:
        """Row k of the record (in the buffer)."""
        return self.data[k - self.base]

    def record(self, k: int) -> None:
        row = self.data[k - self.base]
        for inst, start in self.starts:
            inst.record_into(row, start)
        self.rows = k + 1
        if self.text:
            for inst, _ in self.starts:
                for v, value in zip(inst.text_outputs, inst.read_text(), strict=True):
                    values = self.text[f"{inst.name}.{v.name}"]
                    del values[k:]
                    values.append(value)
