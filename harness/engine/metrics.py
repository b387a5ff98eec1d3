"""Evaluation metrics computed from a recorded run, as the system file's ``[metrics]`` says.

The table (:class:`~helicosim.harness.system.MetricSpec`) names the recorded columns, so
a third-party FMU with other names or units is measured the same way. Over the window
(both ends included):

- per tracking error ``name = [signal, reference]`` (the reference a column or a constant
  in SI base units): both are converted to SI base units through the unit definitions
  their FMUs declare (scenario columns are in base units), then ``e = signal - reference``
  is reported in ``error_unit``: ``mean_abs_e_<name>_<unit>`` (mean of ``|e|``),
  ``std_abs_e_<name>_<unit>`` (standard deviation of ``|e|``), ``std_e_<name>_<unit>``
  (standard deviation of ``e`` itself: the two differ whenever ``e`` changes sign),
  ``max_abs_e_<name>_<unit>``; and, over the whole run, ``settling_time_<name>_s``, after
  which ``|e|`` stays within ``settle_threshold``;
- per signal: ``mean_<var>``, ``std_<var>``, ``tv_<var>_per_s`` (total variation per second,
  ``sum |v[k+1] - v[k]| / (t_last - t_first)`` over the window, in the signal's unit per
  second: a chattering index that a slow swing of the same std does not reach) and, with
  ``limit``, ``saturation_time_<var>_s`` (time at ``|signal| >= limit``) and
  ``saturation_time_s`` (any signal at its limit);
- per range column: ``<var>_min``, ``<var>_max``.

Metric values are finite numbers or ``None`` (``null`` in metrics.json).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from helicosim.harness.system.model import MetricSpec


def _suffix(unit: str | None) -> str:
    return f"_{unit.replace('/', '_per_')}" if unit else ""


def _finite(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


def columns_read(spec: MetricSpec) -> list[str]:
    """The recorded columns the metrics of ``spec`` read (besides time)."""
    return list(dict.fromkeys(column for _, column in spec.columns()))


#: rows of a column measured at a time: a longer record is measured a chunk at a time (the
#: same figures, bit for bit: see :func:`_sum`), so that measuring it holds no array that
#: grows with its length
CHUNK_ROWS = 1 << 17


#: rows [a, b) of a record column (or of a figure computed from columns), as an array
Part = Callable[[int, int], np.ndarray]


class _Rows:
    """Row ranges of a record's columns: ``get(j, a, b)`` is column j's rows [a, b), from a
    2-D array, or from a streamed record (an object with ``column(j, a, b)``)."""

    def __init__(self, data):
        self.n = len(data)
        self.get: Callable[[int, int, int], np.ndarray] = (
            (lambda j, a, b: data[a:b, j]) if isinstance(data, np.ndarray) else data.column
        )

    def column(self, j: int) -> Part:
        return lambda a, b: self.get(j, a, b)

    def chunks(self, a: int, b: int) -> list[tuple[int, int]]:
        return [(x, min(x + CHUNK_ROWS, b)) for x in range(a, b, CHUNK_ROWS)]


def _sum(part: Part, a: int, n: int) -> np.float64:
    """``np.add.reduce`` of the n values ``part(a, a + n)`` (contiguous float64), a chunk at a
    time, with NumPy's own pairwise summation: a range longer than a chunk is split where
    NumPy splits it (half, rounded down to a multiple of 8) and the halves' sums added, so
    the result has the same bits as one reduction over the whole range."""
    if n <= CHUNK_ROWS:
        return np.add.reduce(np.ascontiguousarray(part(a, a + n)))
    half = n // 2
    half -= half % 8
    return _sum(part, a, half) + _sum(part, a + half, n - half)


def _mean_std(part: Part, a: int, n: int) -> tuple[np.float64, np.float64]:
    """``x.mean()`` and ``x.std()`` of the n values ``part(a, a + n)``, as NumPy computes
    them (the mean, then the mean square of the deviations from it), a chunk at a time."""
    mean = _sum(part, a, n) / n

    def squares(x0: int, x1: int) -> np.ndarray:
        d = part(x0, x1) - mean
        return np.multiply(d, d, out=d)

    return mean, np.sqrt(_sum(squares, a, n) / n)


def _extreme(rows: _Rows, part: Part, a: int, b: int, ufunc) -> float:
    """``ufunc.reduce`` (maximum or minimum: exact, NaN-propagating) of ``part`` over [a, b)."""
    return float(ufunc.reduce(np.array([ufunc.reduce(part(x0, x1)) for x0, x1 in rows.chunks(a, b)])))


def _window_rows(rows: _Rows, lo: float, hi: float) -> tuple[int, int]:
    """The rows [i0, i1) whose time lies in [lo, hi] (a record's times increase: they are one
    run of rows)."""
    i0 = i1 = 0
    for a, b in rows.chunks(0, rows.n):
        t = rows.get(0, a, b)
        i0 += int(np.count_nonzero(t < lo))
        i1 += int(np.count_nonzero(t <= hi))
    return i0, max(i0, i1)


#: {error name: (e, |e|)}: an error's rows, signed and absolute (see :func:`error_rows`)
Errors = dict[str, tuple[np.ndarray, np.ndarray]]


def _base(rows: _Rows, idx: dict[str, int], to_base: dict, name: str) -> Part:
    """Rows of column ``name`` in SI base units."""
    f, o = to_base.get(name, (1.0, 0.0))
    j = idx[name]
    return lambda a, b: rows.get(j, a, b) * f + o


def _error_parts(rows: _Rows, idx: dict[str, int], spec: MetricSpec, to_base: dict, error_factor: float):
    """(error, e, |e|) of every error whose columns the record has; e and |e| as parts."""
    for e in spec.errors:
        reference = e.reference
        if e.signal not in idx or (isinstance(reference, str) and reference not in idx):
            continue
        ref = _base(rows, idx, to_base, reference) if isinstance(reference, str) else _constant(reference)
        signed = _remembered(_signed(_base(rows, idx, to_base, e.signal), ref, error_factor))
        yield e, signed, _remembered(_absolute(signed))


def error_rows(
    columns: list[str],
    data: np.ndarray,
    spec: MetricSpec,
    to_base: dict[str, tuple[float, float]] | None = None,
    error_factor: float = 1.0,
) -> Errors:
    """{error name: (e, |e|)} over every row of an in-memory record, computed as
    :func:`compute_metrics` computes them. The operations are element-wise, so any rows of
    these arrays have the bits of those rows computed alone: the metrics of several windows
    of one record (:func:`compute_metrics` with ``errors``) and the settling inside each
    (:func:`settling_times`) read them instead of computing them again per window."""
    rows = _Rows(data)
    idx = {c: i for i, c in enumerate(columns)}
    return {
        e.name: (signed(0, rows.n), err(0, rows.n))
        for e, signed, err in _error_parts(rows, idx, spec, to_base or {}, error_factor)
    }


def settling_times(time: np.ndarray, errors: Errors, threshold: float) -> dict[str, float | None]:
    """{error name: the time after which |e| stays within ``threshold``} over the rows of
    ``time`` and of each error's rows (:func:`error_rows`, or rows of them), as
    :func:`compute_metrics` measures ``settling_time_<name>_s``."""
    rows = _Rows(time[:, None])
    return {name: _settled(rows, _rows_of(err), threshold) for name, (_signed_e, err) in errors.items()}


def _rows_of(x: np.ndarray) -> Part:
    return lambda a, b: x[a:b]


def compute_metrics(
    columns: list[str],
    data,
    spec: MetricSpec,
    to_base: dict[str, tuple[float, float]] | None = None,
    window: tuple[float, float] | None = None,
    step: float = 0.01,
    error_factor: float = 1.0,
    errors: Errors | None = None,
    settled: dict[str, float | None] | None = None,
) -> dict:
    """Metrics dict (JSON-ready) for a record ``data`` with ``columns``: a 2-D array, or a
    streamed record's :class:`~.recorder.Columns` (read one whole column at a time; the
    same operations on the same values, so the same bits).

    ``error_factor`` converts an error in SI base units into ``spec.error_unit``.
    ``errors`` (:func:`error_rows` of the same record, spec, ``to_base`` and factor) and
    ``settled`` (:func:`settling_times` of them over the whole record) are read instead of
    computed: the same figures.
    """
    to_base = to_base or {}
    idx = {c: i for i, c in enumerate(columns)}
    rows = _Rows(data)
    n = rows.n
    win = tuple(window or spec.window or (float(rows.get(0, 0, 1)[0]), float(rows.get(0, n - 1, n)[0])))
    i0, i1 = _window_rows(rows, win[0] - 1e-9, win[1] + 1e-9)
    m = i1 - i0
    out: dict = {"window": [float(win[0]), float(win[1])], "samples": m}
    last = float(rows.get(0, n - 1, n)[0]) if n else win[1]
    if m and win[1] > last + 1e-9:  # a window the record ends inside: the span measured
        out = {
            "window": [float(win[0]), last],
            "window_requested": [float(win[0]), float(win[1])],
            "samples": m,
        }
    if not m:
        out["note"] = "no recorded sample inside the window"
        return out

    unit = _suffix(spec.error_unit)
    for e, signed, err in _error_parts(rows, idx, spec, to_base, error_factor):
        if errors is not None:
            signed, err = (_rows_of(x) for x in errors[e.name])
        if spec.settle_threshold is not None:  # over the whole run
            out[f"settling_time_{e.name}_s"] = (
                settled[e.name] if settled is not None else _settled(rows, err, spec.settle_threshold)
            )
        _error_metrics(out, rows, e.name + unit, signed, err, (i0, i1))
    measured = [c for c in spec.signals if c in idx]
    span = float(rows.get(0, i1 - 1, i1)[0] - rows.get(0, i0, i0 + 1)[0])
    for name in measured:
        v = rows.column(idx[name])
        short = name.split(".", 1)[-1]
        mean, std = _mean_std(v, i0, m)
        out[f"mean_{short}"] = _finite(mean)
        out[f"std_{short}"] = _finite(std)

        def steps(a: int, b: int, v=v) -> np.ndarray:
            return np.abs(np.diff(v(a, b + 1)))

        out[f"tv_{short}_per_s"] = _finite(_sum(steps, i0, m - 1) / span) if span > 0 else None
        if spec.limit is not None:
            at = _count_at_limit(rows, [idx[name]], spec.limit, i0, i1)
            out[f"saturation_time_{short}_s"] = float(at * step)
    if measured and spec.limit is not None:
        at_any = _count_at_limit(rows, [idx[c] for c in measured], spec.limit, i0, i1)
        out["saturation_time_s"] = float(at_any * step)
    for name in spec.ranges:
        if name in idx:
            g = rows.column(idx[name])
            short = name.split(".", 1)[-1]
            out[f"{short}_min"] = _finite(_extreme(rows, g, i0, i1, np.minimum))
            out[f"{short}_max"] = _finite(_extreme(rows, g, i0, i1, np.maximum))
    return out


def _constant(value: float) -> Part:
    c = np.asarray(value)  # 0-d: broadcast as the scalar was
    return lambda a, b: c


def _signed(signal: Part, ref: Part, factor: float) -> Part:
    """The error e = (signal - reference) * factor, rows [a, b)."""
    return lambda a, b: (signal(a, b) - ref(a, b)) * factor


def _absolute(part: Part) -> Part:
    return lambda a, b: np.abs(part(a, b))


def _remembered(part: Part) -> Part:
    """``part``, computed once for the rows asked for twice in a row (the passes over a
    window that is one chunk: the mean, then the deviations, then the maximum)."""
    last: list = [None, None]

    def again(a: int, b: int) -> np.ndarray:
        if last[0] != (a, b):
            last[0], last[1] = (a, b), part(a, b)
        return last[1]

    return again


def _error_metrics(out: dict, rows: _Rows, key: str, signed: Part, err: Part, window) -> None:
    """mean, std and max of |e| and std of e over the window's rows [i0, i1) (``signed``:
    the rows of e, ``err`` those of |e|; neither is written to)."""
    i0, i1 = window
    mean_abs, std_abs = _mean_std(err, i0, i1 - i0)
    out[f"mean_abs_e_{key}"] = _finite(mean_abs)
    out[f"std_abs_e_{key}"] = _finite(std_abs)
    out[f"std_e_{key}"] = _finite(_mean_std(signed, i0, i1 - i0)[1])
    out[f"max_abs_e_{key}"] = _finite(_extreme(rows, err, i0, i1, np.maximum))


def _settled(rows: _Rows, err: Part, threshold: float) -> float | None:
    """The time after which ``err`` stays within ``threshold`` over the whole record (the
    first row's time when it always does; None when it never settles)."""
    last_out = -1
    for a, b in rows.chunks(0, rows.n):
        outside = np.flatnonzero(~(err(a, b) <= threshold))
        if len(outside):
            last_out = a + int(outside[-1])
    if last_out + 1 < rows.n:
        return float(rows.get(0, last_out + 1, last_out + 2)[0])
    return None  # never settled within the run


def _count_at_limit(rows: _Rows, cols: list[int], limit: float, i0: int, i1: int) -> int:
    """Rows in [i0, i1) where any of ``cols`` is at ``|v| >= limit`` (to 1e-9 relative)."""
    count = 0
    for a, b in rows.chunks(i0, i1):
        at = np.zeros(b - a, dtype=bool)
        for j in cols:
            at |= np.abs(rows.get(j, a, b)) >= limit * (1 - 1e-9)
        count += int(at.sum())
    return count
