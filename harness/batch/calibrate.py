"""Calibration: fit named start values of a system to measured metrics or measured traces.

A calibration specification (TOML; the shipped ``helicosim/scenarios/calibration.toml`` is
a complete one)::

    system = "../systems/closed_loop.toml"   # relative to this file; or fmus = "native"
    params = "rig"                           # the base parameter set the fit starts from
    seed = 2026
    method = "least_squares"                 # or "differential_evolution"
    max_evaluations = 60                     # parameter vectors evaluated, at most
    window = [80.0, 200.0]                   # [s] metric window (default: the system's)
    stop_time = 200.0                        # [s] (default: each scenario's last row)
    residual = "log_ratio"                   # ln(sim/target), or "relative": sim/target - 1
    diff_step = 0.01                         # finite-difference step, fraction of each range
    popsize = 8                              # differential_evolution: population per parameter

    [physical]                               # plant parameters: name = {start, bounds}
    "plant.M_h" = { start = 1.6, bounds = [1.4, 1.8] }
    [tuning]                                 # controller parameters the source leaves open
    "controller.lambda_theta" = { start = 1.0, bounds = [0.5, 4.0] }
    [tied]                                   # not fitted: factor x a fitted value
    "plant.Ts_eps" = { to = "plant.Tc_eps", factor = 1.0 }

    [runs.fast_tracking]                     # one run: scenario x option of the choice group
    scenario = "tracking_gust"               # shipped name or CSV path
    controller = "fast"
    role = "fit"                             # or "hold_out": reported, not fitted
    row = { controller = "fast", scenario = "tracking" }  # its row in the target table

    [runs.fast_traces]                       # or: measured traces of the run
    scenario = "tracking_gust"
    controller = "fast"
    traces = "measured.csv"                  # time [s] + signals, in the record's units
    signals = { y = "plant.y" }              # CSV column -> recorded column
    scale = { y = 0.01 }                     # residual scale (default: the signal's std)

    [targets]
    table = "data/paper_tables.csv"          # measured metrics: key columns + metric columns
    hold_out_columns = []                    # columns reported but not fitted, in every run
    weights = { std_Vf = 0.5 }               # residual weight of a column (default 1)
    groups = { errors = ["mean_abs_e_eps_deg"] }  # the report counts each group's cells
    [targets.cells]                          # table column -> the metric that reads it
    mean_abs_e_eps_deg = "mean_abs_e_eps_deg"

Before the first run: each fitted or tied name is a Real parameter, or an input that no
connection and no column of a run's scenario drives; its bounds (a tied value: its factor
times the bounds of the value it follows) lie in the variable's declared range; and every
trace signal is a column of its run's record (``time``, an output, ``scenario.<column>``).

Residuals: a metric cell gives ``w * ln(sim / target)`` (``log_ratio``: a factor k too high
or too low costs the same, which suits a within-x2 criterion) or ``w * (sim / target - 1)``
(``relative``); a trace signal gives ``(sim - measured) / scale / sqrt(n)`` at each of its n
sample times inside the window (each signal weighs as its mean square). A run that fails,
or a metric that is missing or not positive under ``log_ratio``, gives the residual
``PENALTY`` for each of its cells. The cost is half the sum of squares over the fitted cells.

The fit works on each parameter scaled to [0, 1] over its bounds. ``least_squares`` (trust
region reflective) gets its Jacobian from forward differences of ``diff_step``, all columns
evaluated at once; ``differential_evolution`` evaluates each generation at once (Latin
hypercube initial population from the seed, the start vector in it, no polishing). Both
stop at ``max_evaluations`` distinct parameter vectors; the result is the evaluated vector
with the lowest cost, rounded to 6 significant digits, and the report's "after" columns
are the runs of exactly that rounded vector. An interrupted fit (Ctrl-C) writes nothing but
the cache; rerun it to resume.

Every run of an evaluation executes on the sweep engine (:mod:`helicosim.harness.batch.sweep`:
a local process pool, or Dask with ``--scheduler``). Each run's result is cached in
``<out>/cache/`` under the SHA-256 of everything that determines it (the FMUs' and
scenario's bytes, the system, every start value, the window, the sampled trace times):
a rerun, or a resumed interrupted fit, takes cached runs instead of simulating them and
follows the same path to the same result. Outputs in ``--out``: ``calibrated.toml`` (the
base set with the fitted values, a comment on each), ``system.toml`` (the system with the
set named ``calibrated``), ``report.md`` / ``report.html``, ``convergence.png``,
``cells.csv`` and ``history.csv``.
"""

from __future__ import annotations

import csv
import dataclasses
import hashlib
import json
import math
import os
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Any, Literal

import msgspec
import numpy as np

from helicosim import figures
from helicosim.errors import HelicosimError, SystemFileError
from helicosim.harness.api import resolve_scenario, start_values, strict_json
from helicosim.harness.batch import sweep, sweep_checks
from helicosim.harness.batch.sweep import Job
from helicosim.harness.composition import current as application
from helicosim.harness.engine import lifeline
from helicosim.harness.system.contract import check
from helicosim.harness.system.load import load_parameter_set, load_system
from helicosim.harness.system.toml import read_toml
from helicosim.harness.system.typed import convert, finite_number, key_error
from helicosim.pathrule import holds_out_lock
from helicosim.paths import default_system

WINDOW = "calibration"  # the one metric window of a calibration's sweep jobs
PENALTY = 10.0  # residual of a cell whose run failed or whose metric cannot be compared
SIGNIFICANT = 6  # significant digits of a fitted value in the parameter file
KINDS = {"physical": "physical (plant) parameter", "tuning": "controller tuning parameter"}


@dataclass(frozen=True)
class FitParameter:
    name: str  # component.variable
    kind: str  # physical | tuning
    start: float
    lo: float
    hi: float

    @property
    def target(self) -> tuple[str, str]:
        comp, var = self.name.split(".", 1)
        return comp, var

    def value(self, u: float) -> float:
        return self.lo + float(u) * (self.hi - self.lo)

    def unit(self, x: float) -> float:
        return (float(x) - self.lo) / (self.hi - self.lo)

    def bound(self, x: float) -> str:
        """'lower' or 'upper' when ``x`` sits on a bound (within 0.1 % of the range), else ''."""
        tol = 1e-3 * (self.hi - self.lo)
        return "lower" if x - self.lo <= tol else "upper" if self.hi - x <= tol else ""


@dataclass(frozen=True)
class RunSpec:
    name: str
    scenario: str
    controller: str | None
    role: str  # fit | hold_out
    row: tuple = ()  # ((column, value), ...) of the target table
    traces: Path | None = None
    signals: tuple = ()  # ((csv column, record column), ...)
    scale: tuple = ()  # ((csv column, scale), ...)


@dataclass(frozen=True)
class Cell:
    """One target: a metric cell (``metric``) or a trace signal (``signal``) of a run."""

    run: str
    column: str  # table column, or the traces' CSV column
    role: str  # fit | hold_out
    target: float  # the measured value (traces: the scale)
    metric: str = ""
    signal: str = ""  # record column (traces)
    weight: float = 1.0
    times: tuple = ()  # traces: sample times [s]
    values: tuple = ()  # traces: measured values


@dataclass
class CalibrationSpec:
    path: Path
    system: Path
    params: str | None
    seed: int
    method: str
    max_evaluations: int
    residual: str
    diff_step: float
    popsize: int
    parameters: list[FitParameter]
    runs: list[RunSpec]
    tied: dict[str, tuple[str, float]] = field(default_factory=dict)  # name -> (fitted name, factor)
    table: Path | None = None
    cells: dict[str, str] = field(default_factory=dict)  # table column -> metric
    hold_out_columns: list[str] = field(default_factory=list)
    weights: dict[str, float] = field(default_factory=dict)
    groups: dict[str, list[str]] = field(default_factory=dict)
    window: tuple[float, float] | None = None
    stop_time: float | None = None
    description: str = ""


_err, _num = key_error, finite_number


_SPAN = msgspec.Meta(description="[T0, T1] in seconds")


class ParameterTable(msgspec.Struct, forbid_unknown_fields=True):
    """``[physical]`` / ``[tuning]``: ``"component.variable" = { start, bounds }``."""

    bounds: Annotated[tuple[float, float], msgspec.Meta(description="[lo, hi]")]
    start: Annotated[float, msgspec.Meta(description="a value inside the bounds")]


class TiedTable(msgspec.Struct, forbid_unknown_fields=True):
    """``[tied]``: a start value that follows a fitted one, times ``factor``."""

    to: Annotated[str, msgspec.Meta(description="a parameter of [physical] or [tuning]")]
    factor: float = 1.0


class RunTable(msgspec.Struct, forbid_unknown_fields=True):
    """``[runs.NAME]``: a scenario compared with a row of the metrics table or with traces."""

    scenario: Annotated[str, msgspec.Meta(min_length=1, description="a shipped scenario name or a CSV path")]
    controller: Annotated[str, msgspec.Meta(description="a controller choice name")] | None = None
    role: Literal["fit", "hold_out"] = "fit"
    row: (
        Annotated[
            dict[str, Any],
            msgspec.Meta(min_length=1, description="column = value naming one row of the table"),
        ]
        | None
    ) = None
    traces: Annotated[str, msgspec.Meta(description="the path of a CSV of time and signals")] | None = None
    signals: Annotated[dict[str, str], msgspec.Meta(description="CSV column = recorded column")] | None = None
    scale: Annotated[dict[str, float], msgspec.Meta(description="CSV column = factor > 0")] | None = None


class TargetsTable(msgspec.Struct, forbid_unknown_fields=True):
    """``[targets]``: the metrics table and how its cells are compared."""

    table: Annotated[str, msgspec.Meta(description="the path of a metrics table")] | None = None
    cells: Annotated[dict[str, str], msgspec.Meta(description="table column = metric")] = {}
    hold_out_columns: Annotated[list[str], msgspec.Meta(description="table columns")] = []
    weights: Annotated[dict[str, float], msgspec.Meta(description="table column = weight > 0")] = {}
    groups: Annotated[
        dict[str, list[str]], msgspec.Meta(description="name = [columns of [targets.cells]]")
    ] = {}


class CalibrationTable(msgspec.Struct, forbid_unknown_fields=True):
    """A calibration specification as written (see the module docstring)."""

    runs: Annotated[dict[str, RunTable], msgspec.Meta(min_length=1, description="at least one run")]
    description: str = ""
    system: Annotated[str, msgspec.Meta(description="the path of a system file")] | None = None
    fmus: str | None = None
    params: Annotated[str, msgspec.Meta(description="a parameter set of the system")] | None = None
    seed: Annotated[int, msgspec.Meta(ge=0)] = 0
    method: Literal["least_squares", "differential_evolution"] = "least_squares"
    max_evaluations: Annotated[int, msgspec.Meta(ge=1)] = 100
    window: Annotated[tuple[float, float], _SPAN] | None = None
    stop_time: Annotated[float, msgspec.Meta(description="[s]")] | None = None
    residual: Literal["log_ratio", "relative"] = "log_ratio"
    diff_step: Annotated[float, msgspec.Meta(description="a fraction of each range, in (0, 0.5]")] = 0.01
    popsize: Annotated[int, msgspec.Meta(ge=2)] = 8
    physical: dict[str, ParameterTable] = {}
    tuning: dict[str, ParameterTable] = {}
    tied: dict[str, TiedTable] = {}
    targets: TargetsTable = msgspec.field(default_factory=TargetsTable)


def _parse_parameter(path: Path, kind: str, name: str, t: ParameterTable) -> FitParameter:
    key = f"{kind}.{name}"
    if name.count(".") < 1:
        raise _err(path, key, "name a start value as component.variable")
    lo, hi = (_num(path, f"{key}.bounds", b) for b in t.bounds)
    if not lo < hi:
        raise _err(path, key, f"bounds = {list(t.bounds)!r}: lo must be below hi")
    start = _num(path, f"{key}.start", t.start)
    if not lo <= start <= hi:
        raise _err(path, key, f"start = {start:g} lies outside the bounds [{lo:g}, {hi:g}]")
    return FitParameter(name, kind, start, lo, hi)


def _positive(path: Path, key: str, values: dict[str, float]) -> tuple:
    """(name, value) of a table of positive finite numbers."""
    out = []
    for k, v in values.items():
        v = _num(path, f"{key}.{k}", v)
        if not v > 0:
            raise _err(path, f"{key}.{k}", f"{v:g} must be > 0")
        out.append((k, v))
    return tuple(out)


def _parse_run(path: Path, name: str, t: RunTable) -> RunSpec:
    key = f"runs.{name}"
    scenario = str((path.parent / t.scenario).resolve()) if t.scenario.endswith(".csv") else t.scenario
    if (t.row is None) == (t.traces is None):
        raise _err(path, key, "give row = {...} (a row of [targets] table) or traces = CSV, one of them")
    if t.row is not None:
        if t.signals is not None or t.scale is not None:
            raise _err(path, key, "signals and scale belong to a run with traces")
        row = tuple((k, str(v)) for k, v in t.row.items())
        return RunSpec(name, scenario, t.controller, t.role, row=row)
    signals = tuple((t.signals or {}).items())
    if not signals:
        raise _err(path, f"{key}.signals", "must map at least one CSV column to a recorded column")
    scale = _positive(path, f"{key}.scale", t.scale or {})
    bad = [c for c, _ in scale if c not in dict(signals)]
    if bad:
        raise _err(path, f"{key}.scale.{bad[0]}", "is not one of the run's signals")
    traces = (path.parent / str(t.traces)).resolve()
    return RunSpec(name, scenario, t.controller, t.role, traces=traces, signals=signals, scale=scale)


def _system(path: Path, t: CalibrationTable) -> Path:
    if t.system is not None and t.fmus is not None:
        raise SystemFileError(f"{path}: give system or fmus, not both")
    if t.system is not None:
        return (path.parent / t.system).resolve()
    try:
        return default_system(t.fmus or "python")
    except HelicosimError as exc:
        raise _err(path, "fmus", str(exc).removeprefix("--fmus ")) from None


def _parameters(path: Path, t: CalibrationTable) -> tuple[list[FitParameter], dict]:
    """The fitted parameters and the tied values {name: (fitted name, factor)}."""
    parameters = [_parse_parameter(path, "physical", n, p) for n, p in t.physical.items()]
    parameters += [_parse_parameter(path, "tuning", n, p) for n, p in t.tuning.items()]
    if not parameters:
        raise SystemFileError(f"{path}: [physical] or [tuning] must name at least one parameter to fit")
    names = [p.name for p in parameters]
    twice = sorted({n for n in names if names.count(n) > 1})
    if twice:
        raise _err(path, twice[0], "is named in both [physical] and [tuning]")
    tied = {}
    for name, tie in t.tied.items():
        key = f"tied.{name}"
        if name.count(".") < 1:
            raise _err(path, key, "name a start value as component.variable")
        if name in names:
            raise _err(path, key, "is fitted: a tied value follows a fitted one")
        if tie.to not in names:
            raise _err(path, f"{key}.to", f"{tie.to!r} must name a parameter of [physical] or [tuning]")
        tied[name] = (tie.to, _num(path, f"{key}.factor", tie.factor))
    return parameters, tied


def _targets(path: Path, targets: TargetsTable, runs: list[RunSpec]):
    """(the metrics table, its cells, held-out columns, weights, groups)."""
    table = None
    cells: dict[str, str] = {}
    if any(r.row for r in runs):
        if targets.table is None:
            raise _err(path, "targets.table", "runs with row = {...} need the path of a metrics table")
        table = (path.parent / targets.table).resolve()
        cells = dict(targets.cells)
        if not cells:
            raise _err(path, "targets.cells", "must map at least one table column to a metric")
    bad = [c for c in targets.hold_out_columns if c not in cells]
    if bad:
        raise _err(path, f"targets.hold_out_columns: {bad[0]!r}", "is not a column of [targets.cells]")
    weights = dict(_positive(path, "targets.weights", targets.weights))
    bad = [c for c in weights if c not in cells]
    if bad:
        raise _err(path, f"targets.weights.{bad[0]}", "is not a column of [targets.cells]")
    groups = {}
    for g, cols in targets.groups.items():
        if not cols:
            raise _err(path, f"targets.groups.{g}", "must list columns of [targets.cells]")
        bad = [c for c in cols if c not in cells]
        if bad:
            raise _err(path, f"targets.groups.{g}", f"{bad[0]!r} is not a column of [targets.cells]")
        groups[g] = list(cols)
    return table, cells, list(targets.hold_out_columns), weights, groups


def load_spec(path: str | Path) -> CalibrationSpec:
    """Parse a calibration specification; every error names the file and the key."""
    path = Path(path).resolve()
    t = convert(read_toml(path, "calibration specification"), CalibrationTable, path)
    system = _system(path, t)
    diff_step = _num(path, "diff_step", t.diff_step)
    if not 0 < diff_step <= 0.5:
        raise _err(path, "diff_step", f"{diff_step:g} must be in (0, 0.5] (a fraction of each range)")
    parameters, tied = _parameters(path, t)
    runs = [_parse_run(path, name, spec) for name, spec in t.runs.items()]
    if not any(r.role == "fit" for r in runs):
        raise _err(path, "runs", "every run is held out: at least one needs role = 'fit'")
    table, cells, hold, weights, groups = _targets(path, t.targets, runs)
    window: tuple[float, float] | None = None
    if t.window is not None:
        window = (_num(path, "window", t.window[0]), _num(path, "window", t.window[1]))
        if not window[0] < window[1]:
            raise _err(path, "window", f"{list(window)!r}: T0 must be below T1")
    return CalibrationSpec(
        path=path,
        system=system,
        params=t.params,
        seed=t.seed,
        method=t.method,
        max_evaluations=t.max_evaluations,
        residual=t.residual,
        diff_step=diff_step,
        popsize=t.popsize,
        parameters=parameters,
        runs=runs,
        tied=tied,
        table=table,
        cells=cells,
        hold_out_columns=hold,
        weights=weights,
        groups=groups,
        window=window,
        stop_time=_num(path, "stop_time", t.stop_time) if t.stop_time is not None else None,
        description=t.description,
    )


# -- targets -----------------------------------------------------------------------------
def _read_csv(path: Path, what: str) -> tuple[list[str], list[list[str]], list[int]]:
    """Header, rows and each row's line number of a CSV (lines starting with # skipped)."""
    if not path.is_file():
        raise SystemFileError(f"{path}: no such {what}")
    lines = [
        (i + 1, line) for i, line in enumerate(path.read_text().splitlines()) if not line.startswith("#")
    ]
    lines = [(i, line) for i, line in lines if line.strip()]
    if not lines:
        raise SystemFileError(f"{path}: empty {what}")
    parsed = list(csv.reader([line for _, line in lines]))
    header = [h.strip() for h in parsed[0]]
    rows, numbers = [], []
    for (lineno, _), row in zip(lines[1:], parsed[1:], strict=True):
        if len(row) != len(header):
            raise SystemFileError(f"{path}, line {lineno}: {len(row)} fields, the header has {len(header)}")
        rows.append([x.strip() for x in row])
        numbers.append(lineno)
    return header, rows, numbers


def _metric_cells(spec: CalibrationSpec) -> list[Cell]:
    if spec.table is None:
        raise _err(spec.path, "targets.table", "no metrics table to take the cells from")
    header, rows, lines = _read_csv(spec.table, "metrics table")
    for col in [*spec.cells, *(k for r in spec.runs for k, _ in r.row)]:
        if col not in header:
            raise SystemFileError(f"{spec.table}: no column {col!r} (columns: {', '.join(header)})")
    out = []
    for run in spec.runs:
        if not run.row:
            continue
        match = [i for i, row in enumerate(rows) if all(row[header.index(k)] == v for k, v in run.row)]
        if len(match) != 1:
            which = ", ".join(f"{k} = {v}" for k, v in run.row)
            raise SystemFileError(
                f"{spec.table}: {len(match)} rows with {which} (runs.{run.name}.row in {spec.path}); "
                "expected exactly one"
            )
        row, lineno = rows[match[0]], lines[match[0]]
        for col, metric in spec.cells.items():
            text = row[header.index(col)]
            try:
                value = float(text)
            except ValueError:
                raise SystemFileError(
                    f"{spec.table}, line {lineno}, column {col!r}: {text!r} is not a number"
                ) from None
            if not math.isfinite(value) or (spec.residual == "log_ratio" and value <= 0):
                raise SystemFileError(
                    f"{spec.table}, line {lineno}, column {col!r}: {text!r} must be a finite"
                    + (
                        " positive number (residual = 'log_ratio')"
                        if spec.residual == "log_ratio"
                        else " number"
                    )
                )
            if value == 0:
                raise SystemFileError(
                    f"{spec.table}, line {lineno}, column {col!r}: 0 cannot be a relative residual's target"
                )
            role = "hold_out" if run.role == "hold_out" or col in spec.hold_out_columns else "fit"
            out.append(Cell(run.name, col, role, value, metric=metric, weight=spec.weights.get(col, 1.0)))
    return out


def _trace_cells(spec: CalibrationSpec, run: RunSpec, window) -> list[Cell]:
    if run.traces is None:
        raise _err(spec.path, f"runs.{run.name}.traces", "no traces CSV to take the cells from")
    header, rows, lines = _read_csv(run.traces, f"traces CSV (runs.{run.name}.traces in {spec.path})")
    if not header or header[0] != "time":
        raise SystemFileError(f"{run.traces}: the first column must be 'time' [s]")
    for col, _ in run.signals:
        if col not in header:
            raise SystemFileError(f"{run.traces}: no column {col!r} (runs.{run.name}.signals in {spec.path})")
    data = np.empty((len(rows), len(header)))
    for i, row in enumerate(rows):
        for j, text in enumerate(row):
            try:
                data[i, j] = float(text)
            except ValueError:
                data[i, j] = math.nan
            if not math.isfinite(data[i, j]):
                raise SystemFileError(
                    f"{run.traces}, line {lines[i]}, column {header[j]!r}: {text!r} is not a finite number"
                )
    t = data[:, 0]
    if len(t) < 2 or np.any(np.diff(t) <= 0):
        i = int(np.argmax(np.diff(t) <= 0)) + 1 if len(t) >= 2 else 0
        raise SystemFileError(f"{run.traces}, line {lines[i]}, column 'time': times must increase strictly")
    sel = np.ones(len(t), dtype=bool) if window is None else (t >= window[0] - 1e-9) & (t <= window[1] + 1e-9)
    if not sel.any():
        raise SystemFileError(f"{run.traces}: no sample time inside the window {list(window)!r}")
    scale = dict(run.scale)
    out = []
    for col, signal in run.signals:
        v = data[sel, header.index(col)]
        s = scale.get(col, float(v.std()))
        if not s > 0:
            raise SystemFileError(
                f"{run.traces}, column {col!r}: constant inside the window; give runs.{run.name}.scale.{col}"
            )
        out.append(Cell(run.name, col, run.role, s, signal=signal, times=tuple(t[sel]), values=tuple(v)))
    return out


def _metrics(record: dict) -> dict:
    """A run record's metrics over the calibration window."""
    return (record.get("metrics") or {}).get(WINDOW) or {}


def cell_residuals(cells: list[Cell], records: dict[str, dict], residual: str) -> np.ndarray:
    """The residual vector of ``cells`` from each run's record (see the module text)."""
    out = []
    for c in cells:
        r = records[c.run]
        if c.signal:
            n = len(c.times)
            trace = r.get("trace") if r["status"] == "complete" else None
            if not trace or c.signal not in trace:
                out.extend([PENALTY / math.sqrt(n)] * n)
                continue
            sim = np.asarray(trace[c.signal], dtype=float)
            res = (sim - np.asarray(c.values)) / c.target / math.sqrt(n)
            out.extend(np.where(np.isfinite(res), res, PENALTY / math.sqrt(n)).tolist())
            continue
        v = _metrics(r).get(c.metric) if r["status"] == "complete" else None
        if not isinstance(v, (int, float)) or isinstance(v, bool) or not math.isfinite(v):
            out.append(PENALTY)
        elif residual == "log_ratio":
            out.append(c.weight * math.log(v / c.target) if v > 0 else PENALTY)
        else:
            out.append(c.weight * (v / c.target - 1.0))
    return np.asarray(out, dtype=float)


def cell_value(c: Cell, record: dict) -> float:
    """A metric cell's simulated value (NaN when the run failed); a trace signal's RMS error."""
    if record["status"] != "complete":
        return math.nan
    if c.signal:
        trace = record.get("trace") or {}
        if c.signal not in trace:
            return math.nan
        return float(np.sqrt(np.mean((np.asarray(trace[c.signal]) - np.asarray(c.values)) ** 2)))
    v = _metrics(record).get(c.metric)
    return float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) else math.nan


def tied_values(spec: CalibrationSpec, x) -> dict[tuple[str, str], float]:
    """Start-value overrides of a parameter vector: the fitted values and the tied ones."""
    values = {p.name: float(v) for p, v in zip(spec.parameters, x, strict=True)}
    values.update({name: factor * values[to] for name, (to, factor) in spec.tied.items()})
    return {_pair(name): v for name, v in values.items()}


def _pair(name: str) -> tuple[str, str]:
    """(component, variable) of ``component.variable``."""
    comp, _, var = name.partition(".")
    return comp, var


# -- what must hold before the first run ----------------------------------------------------
def check_targets(spec: CalibrationSpec, system, plan) -> None:
    """Fitted and tied start values and trace signals that cannot work, refused before any
    run (each run of them would fail and cost the penalty, and the fit "converge"): as a
    sweep's varied start values (:mod:`.sweep_checks`), each names a Real parameter or an
    input nothing drives in any run's scenario, and its bounds (a tied value: its factor
    times the bounds it follows) lie in the variable's declared range; every trace signal is
    a column of its run's record."""
    columns = sweep_checks.scenario_columns(system, plan, [r.scenario for r in spec.runs])
    driven = sweep_checks.driven_inputs(plan, columns)
    named = [(f"{p.kind}.{p.name}", p.name) for p in spec.parameters] + [(f"tied.{n}", n) for n in spec.tied]
    for key, name in named:
        sweep_checks.check_start_target(f"{spec.path}: {key}", plan, _pair(name), driven)
        if plan.types.get(name) != "Real":
            raise SystemFileError(f"{spec.path}: {key}: only Real parameters can be fitted or tied")
    fitted = {p.name: p for p in spec.parameters}
    for p in spec.parameters:
        problem = sweep_checks.outside_declared_range(plan, p.target, p.lo, p.hi)
        if problem is not None:
            raise SystemFileError(
                f"{spec.path}: {p.kind}.{p.name}: bounds [{p.lo:g}, {p.hi:g}] reach {problem}"
            )
    for name, (to, factor) in spec.tied.items():
        lo, hi = sorted((factor * fitted[to].lo, factor * fitted[to].hi))
        problem = sweep_checks.outside_declared_range(plan, _pair(name), lo, hi)
        if problem is not None:
            raise SystemFileError(
                f"{spec.path}: tied.{name}: {factor:g} x {to} (bounds [{fitted[to].lo:g}, {fitted[to].hi:g}]) "
                f"takes values from {lo:g} to {hi:g}, {problem}"
            )
    for r in spec.runs:
        recorded = sweep_checks.run_columns(system, plan, columns[r.scenario])
        for col, signal in r.signals:
            if signal not in recorded:
                raise SystemFileError(
                    f"{spec.path}: runs.{r.name}.signals.{col}: {signal!r} is not a column of the run's "
                    f"record (columns: {', '.join(recorded)})"
                )


# -- evaluations on the sweep engine -------------------------------------------------------
def _plain(x):
    """``x`` with every mapping's keys as text and tuples as lists (JSON for a digest)."""
    if isinstance(x, dict):
        return {str(k): _plain(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_plain(v) for v in x]
    return x


class _Budget(Exception):
    """The evaluation budget is spent."""


@dataclass
class Counters:
    evaluations: int = 0  # distinct parameter vectors of the fit
    simulated: int = 0  # runs simulated in this process
    cached: int = 0  # runs taken from the cache


class Evaluator:
    """Runs parameter vectors' runs on the sweep engine, through the evaluation cache."""

    def __init__(self, spec: CalibrationSpec, out: Path, jobs: int, scheduler: str | None, bar=None):
        self.spec, self.out, self.jobs, self.scheduler, self.bar = spec, out, jobs, scheduler, bar
        system = load_system(spec.system)
        rep = check(system)
        if rep.problems:
            raise HelicosimError(f"{system.path}: " + "; ".join(rep.problems[:3]))
        self.system = system
        for r in spec.runs:
            start_values(system, application().choices(r.controller), spec.params)  # unknown: an error now
            resolve_scenario(r.scenario)
        check_targets(spec, system, rep.plan)
        self.base = start_values(system, None, spec.params)
        scenarios = list(dict.fromkeys(r.scenario for r in spec.runs))
        self.bundle = sweep.bundle_of(
            spec.system, scenarios, [sweep.Window(name=WINDOW, span=spec.window)], spec.stop_time
        )
        sysdoc = _plain(dataclasses.asdict(self.bundle.system))
        sysdoc["path"] = ""
        self.inputs = hashlib.sha256(
            json.dumps(
                {"record": 2, "system": sysdoc, "window": spec.window, "stop_time": spec.stop_time},
                sort_keys=True,
                default=str,
            ).encode()
        ).hexdigest()
        self.counters = Counters()
        self.next_job = 0  # jobs are numbered across batches: a Dask key is never reused

    def job(self, k: int, run: RunSpec, x: np.ndarray, traces: dict) -> tuple:
        overrides = tied_values(self.spec, x)
        chosen = application().choices(run.controller)
        start = tuple(sorted(start_values(self.system, chosen, self.spec.params, overrides).items()))
        trace = traces.get(run.name, ())
        job = Job(k, run.scenario, run.controller, start, (), trace)
        key = hashlib.sha256(
            json.dumps(
                [self.inputs, self.bundle.scenarios[run.scenario], run.controller, start, trace], default=str
            ).encode()
        ).hexdigest()
        return job, key

    def records(self, xs: list[np.ndarray], runs: list[RunSpec], traces: dict) -> list[dict[str, dict]]:
        """Each vector's records {run name: record}, simulating what the cache lacks (all at once)."""
        cache = self.out / "cache"
        cache.mkdir(parents=True, exist_ok=True)
        results: list[dict[str, dict]] = [{} for _ in xs]
        todo: list[Job] = []
        where: dict[int, tuple[list[tuple[int, str]], Path]] = {}  # job -> (vector, run)s, cache file
        pending: dict[str, int] = {}  # cache key -> its job
        for i, x in enumerate(xs):
            for run in runs:
                job, key = self.job(self.next_job, run, x, traces)
                if key in pending:  # the same run twice in one batch: simulated once
                    where[pending[key]][0].append((i, run.name))
                    continue
                path = cache / f"{key}.json"
                if path.is_file():
                    try:
                        results[i][run.name] = json.loads(path.read_text())
                        self.counters.cached += 1
                        continue
                    except (OSError, json.JSONDecodeError):
                        pass  # a damaged entry is simulated again
                pending[key] = job.sample
                todo.append(job)
                where[job.sample] = ([(i, run.name)], path)
                self.next_job += 1

        def done(r: dict) -> None:
            targets, path = where[r["sample"]]
            for i, name in targets:
                results[i][name] = r
            self.counters.simulated += 1
            if r["status"] != "interrupted":
                tmp = path.with_suffix(".part")
                tmp.write_text(strict_json(r))
                os.replace(tmp, path)  # an entry is complete or absent

        if todo and self.scheduler:
            sweep._run_dask(todo, self.bundle, self.scheduler, self.jobs, done)
        elif todo:
            sweep._run_local(todo, self.bundle, min(self.jobs, len(todo)), done)
        return results


# -- the fit -----------------------------------------------------------------------------
@dataclass
class FitResult:
    x0: np.ndarray
    x: np.ndarray  # rounded best vector
    history: list[tuple[int, float]]  # (evaluation, cost)
    counters: Counters
    before: dict[str, dict]
    after: dict[str, dict]
    cells: list[Cell]
    cost_before: float
    cost_after: float
    stopped: str


def _round(x: float) -> float:
    return float(f"{x:.{SIGNIFICANT}g}")


class _Objective:
    def __init__(self, spec: CalibrationSpec, ev: Evaluator, cells: list[Cell], traces: dict):
        self.spec, self.ev, self.traces = spec, ev, traces
        self.fit_cells = [c for c in cells if c.role == "fit"]
        fit_runs = {c.run for c in self.fit_cells}
        self.runs = [r for r in spec.runs if r.name in fit_runs]
        self.memo: dict[tuple, np.ndarray] = {}
        self.history: list[tuple[tuple, float]] = []

    def xs(self, us: list[np.ndarray]) -> list[np.ndarray]:
        return [
            np.array([p.value(min(max(float(u_j), 0.0), 1.0)) for p, u_j in zip(self.spec.parameters, u)])
            for u in us
        ]

    def residuals(self, us: list[np.ndarray]) -> list[np.ndarray]:
        keys = [tuple(float(v) for v in u) for u in us]
        new = list(dict.fromkeys(k for k in keys if k not in self.memo))
        if new:
            if self.ev.counters.evaluations + len(new) > self.spec.max_evaluations:
                raise _Budget
            recs = self.ev.records(self.xs([np.array(k) for k in new]), self.runs, self.traces)
            for k, rec in zip(new, recs, strict=True):
                r = cell_residuals(self.fit_cells, rec, self.spec.residual)
                self.memo[k] = r
                self.ev.counters.evaluations += 1
                self.history.append((k, 0.5 * float(r @ r)))
                if self.ev.bar is not None:
                    self.ev.bar.update(1)
                    self.ev.bar.set_postfix(best=f"{min(c for _, c in self.history):.4g}")
        return [self.memo[k] for k in keys]

    def fun(self, u):
        return self.residuals([np.asarray(u, dtype=float)])[0]

    def jac(self, u):
        u = np.asarray(u, dtype=float)
        h = self.spec.diff_step
        steps = np.where(u + h <= 1.0, h, -h)
        points = [u]
        for j in range(len(u)):
            p = u.copy()
            p[j] += steps[j]
            points.append(p)
        r = self.residuals(points)
        return np.column_stack([(r[j + 1] - r[0]) / steps[j] for j in range(len(u))])

    def cost(self, u):  # differential_evolution, vectorized: u is (n, S)
        u = np.atleast_2d(np.asarray(u, dtype=float).T)
        return np.array([0.5 * float(r @ r) for r in self.residuals(list(u))])


def _optimize(spec: CalibrationSpec, obj: _Objective, u0: np.ndarray) -> str:
    """Run the optimizer until it converges or the budget is spent; the reason it stopped."""
    try:
        from scipy import optimize  # noqa: PLC0415 (lazy: scipy is optional, the calibrate extra)
    except ImportError:
        raise HelicosimError("helicosim calibrate needs scipy: pip install 'helicosim[calibrate]'") from None
    try:
        if spec.method == "least_squares":
            res = optimize.least_squares(
                obj.fun,
                u0,
                jac=obj.jac,
                bounds=(np.zeros_like(u0), np.ones_like(u0)),
                method="trf",
                x_scale=1.0,
                xtol=1e-4,
                ftol=1e-6,
                gtol=1e-8,
                max_nfev=10 * spec.max_evaluations,
            )
        else:
            res = optimize.differential_evolution(
                obj.cost,
                bounds=[(0.0, 1.0)] * len(u0),
                x0=u0,
                seed=spec.seed,
                popsize=spec.popsize,
                maxiter=10 * spec.max_evaluations,
                init="latinhypercube",
                polish=False,
                updating="deferred",
                vectorized=True,
                tol=1e-6,
            )
        return f"converged: {str(res.message).rstrip('.')}"
    except _Budget:
        return f"stopped: the budget of {spec.max_evaluations} evaluations is spent"


def fit(
    spec: CalibrationSpec,
    out: Path,
    jobs: int,
    scheduler: str | None,
    progress: bool,
    checked: Callable[[], None] | None = None,
) -> FitResult:
    """The fit; ``checked()`` is called once every check has passed, before the first run."""
    ev = Evaluator(spec, out, jobs, scheduler)
    bar = None
    try:
        traces, cells = {}, []
        if spec.table is not None:
            cells += _metric_cells(spec)
        for run in spec.runs:
            if run.traces is not None:
                tc = _trace_cells(spec, run, spec.window)
                cells += tc
                traces[run.name] = (tuple(c.signal for c in tc), tc[0].times)
        obj = _Objective(spec, ev, cells, traces)
        if not obj.fit_cells:
            raise _err(spec.path, "targets", "no cell is fitted: every one is held out")
        if checked is not None:
            checked()
        bar = ev.bar = _bar(spec.max_evaluations, progress)
        u0 = np.array([p.unit(p.start) for p in spec.parameters])
        stopped = _optimize(spec, obj, u0)  # Ctrl-C propagates: the cache keeps every finished run
        if bar is not None:
            bar.close()
        best = min(range(len(obj.history)), key=lambda i: (obj.history[i][1], i))
        x_best = np.array([_round(v) for v in obj.xs([np.array(obj.history[best][0])])[0]])
        x0 = np.array([p.start for p in spec.parameters])
        before, after = ev.records([x0, x_best], spec.runs, traces)
        fit_cells = obj.fit_cells
        r0 = cell_residuals(fit_cells, before, spec.residual)
        r1 = cell_residuals(fit_cells, after, spec.residual)
        return FitResult(
            x0=x0,
            x=x_best,
            history=[(i + 1, c) for i, (_, c) in enumerate(obj.history)],
            counters=ev.counters,
            before=before,
            after=after,
            cells=cells,
            cost_before=0.5 * float(r0 @ r0),
            cost_after=0.5 * float(r1 @ r1),
            stopped=stopped,
        )
    finally:
        if bar is not None:
            bar.close()


def _bar(n: int, enabled: bool):
    if not enabled:
        return None
    try:
        from tqdm import tqdm  # noqa: PLC0415 (lazy: tqdm is optional here, no bar without it)
    except ImportError:
        return None
    tqdm.monitor_interval = 0  # no monitor thread: the local pool forks from a single thread
    return tqdm(total=n, unit="eval", desc="calibrate", file=sys.stderr, disable=not sys.stderr.isatty())


# -- outputs -----------------------------------------------------------------------------
def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return repr(v)
    return json.dumps(str(v))


def parameter_file(spec: CalibrationSpec, base: dict, res: FitResult) -> str:
    """The fitted parameter set: the base set's values with the fitted ones over them, one
    comment per value (deterministic text: the same fit gives the same bytes)."""
    fitted = {p.target: (p, float(x)) for p, x in zip(spec.parameters, res.x, strict=True)}
    values = dict(base)
    values.update(tied_values(spec, res.x))
    tied = {tuple(n.split(".", 1)): t for n, t in spec.tied.items()}
    lines = [
        f"# Parameter set fitted by `helicosim calibrate {spec.path.name}` "
        f"({spec.method}, seed {spec.seed}, {res.counters.evaluations} evaluations).",
        f"# Base set: {spec.params or 'the system default'}; fitted: "
        + ", ".join(p.name for p in spec.parameters)
        + ".",
        f"# Fit cost (half the sum of squared {spec.residual} residuals): "
        f"{res.cost_before:.6g} at the start, {res.cost_after:.6g} fitted.",
    ]
    comps = list(dict.fromkeys(c for c, _ in values))
    for comp in comps:
        lines += ["", f"[{comp}]"]
        for (c, var), v in values.items():
            if c != comp:
                continue
            text = f"{var} = {_toml_value(v)}"
            if (c, var) in fitted:
                p, x = fitted[(c, var)]
                edge = p.bound(x)
                note = f"on its {edge} bound" if edge else "inside the bounds"
                comment = f"fitted {p.kind}: bounds [{p.lo:g}, {p.hi:g}], start {p.start:g}; {note}"
            elif (c, var) in tied:
                to, factor = tied[(c, var)]
                comment = f"tied: {factor:g} x {to}"
            else:
                comment = f"base set {spec.params}" if spec.params else "system start value"
            lines.append(f"{text:<32} # {comment}")
    return "\n".join(lines) + "\n"


def _system_file(spec: CalibrationSpec, system) -> str:
    sets = {**{k: str(v) for k, v in system.parameter_sets.items()}, "calibrated": "calibrated.toml"}
    lines = [
        f"# {spec.system.name} with the fitted parameter set named `calibrated`:",
        "#   helicosim run SCENARIO --system system.toml --params calibrated",
        f"extends = {json.dumps(str(spec.system))}",
        "",
        "[parameter_sets]",
    ]
    lines += [f"{json.dumps(k)} = {json.dumps(v)}" for k, v in sets.items()]
    return "\n".join(lines) + "\n"


def cell_table(spec: CalibrationSpec, res: FitResult):
    """One row per target cell: run, column, metric, target, before/after, ratios, within x2."""
    import pandas as pd  # noqa: PLC0415 (lazy: pandas, only for the report)

    rows = []
    for c in res.cells:
        b, a = cell_value(c, res.before[c.run]), cell_value(c, res.after[c.run])
        row: dict[str, object] = {"role": c.role, "run": c.run, "column": c.column}
        if c.signal:
            row.update({"signal": c.signal, "scale": c.target, "rms before": b, "rms after": a})
        else:
            rb, ra = b / c.target, a / c.target
            row.update(
                {
                    "metric": c.metric,
                    "target": c.target,
                    "before": b,
                    "ratio before": rb,
                    "x2 before": bool(0.5 <= rb <= 2.0),
                    "after": a,
                    "ratio after": ra,
                    "x2 after": bool(0.5 <= ra <= 2.0),
                }
            )
        rows.append(row)
    return pd.DataFrame(rows)


def counts(spec: CalibrationSpec, table) -> list[dict]:
    """Cells within x2 before and after: fitted, held out, all, and per [targets.groups]."""
    if "metric" not in table:
        return []
    t = table[table.metric.notna()]
    selections = [("fitted", t.role == "fit"), ("held out", t.role == "hold_out"), ("all", t.role == t.role)]
    for g, cols in spec.groups.items():
        selections.append((f"group {g}", t.column.isin(cols)))
        for role, label in (("fit", "fitted"), ("hold_out", "held out")):
            selections.append((f"group {g}, {label}", t.column.isin(cols) & (t.role == role)))
    out = []
    for name, sel in selections:
        n = int(sel.sum())
        if n == 0:
            continue
        out.append(
            {
                "cells": name,
                "n": n,
                "within x2 before": int(t[sel]["x2 before"].sum()),
                "within x2 after": int(t[sel]["x2 after"].sum()),
            }
        )
    return out


def _convergence_png(res: FitResult, path: Path) -> None:
    n = [h[0] for h in res.history]
    c = np.array([h[1] for h in res.history])
    fig, ax = figures.subplots(figsize=(7, 3.6))
    ax.semilogy(n, c, ".", color="0.6", label="each evaluation")
    ax.semilogy(n, np.minimum.accumulate(c), "-", color="C0", label="best so far")
    ax.set_xlabel("evaluation")
    ax.set_ylabel("fit cost")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    figures.save(fig, path, dpi=110, metadata={"Software": None})


def _fmt(x: float) -> str:
    return f"{x:.6g}"


def write_outputs(
    spec: CalibrationSpec, res: FitResult, out: Path, base: dict, system, seconds: float
) -> dict:
    import pandas as pd  # noqa: PLC0415 (lazy: pandas, only for the report)

    from helicosim.harness.batch.report import Report  # noqa: PLC0415 (lazy: the report brings pandas)

    (out / "calibrated.toml").write_text(parameter_file(spec, base, res))
    (out / "system.toml").write_text(_system_file(spec, system))
    table = cell_table(spec, res)
    table.to_csv(out / "cells.csv", index=False)
    pd.DataFrame(res.history, columns=["evaluation", "cost"]).to_csv(out / "history.csv", index=False)
    _convergence_png(res, out / "convergence.png")
    cnt = counts(spec, table)
    rep = Report(f"Calibration: {spec.path.name}")
    _method_sections(rep, spec, res, out, seconds, cnt)
    _parameter_sections(rep, spec, res)
    _cell_sections(rep, table, res)
    rep.heading(2, "Convergence")
    rep.figure(out / "convergence.png", "Fit cost of each evaluation and the best so far.")
    (out / "report.md").write_text(rep.markdown())
    (out / "report.html").write_text(rep.html())
    return {"counts": cnt, "table": table}


def _method_sections(rep, spec: CalibrationSpec, res: FitResult, out: Path, seconds: float, cnt) -> None:
    """What was fitted how, how the fit went, the cells within x2 of their targets."""
    import pandas as pd  # noqa: PLC0415 (lazy: pandas, only for the report)

    if spec.description:
        rep.para(spec.description)
    rep.para(
        f"System `{spec.system}`, base parameter set `{spec.params or '(system default)'}`; "
        f"method `{spec.method}`, seed {spec.seed}, at most {spec.max_evaluations} evaluations; "
        f"residual `{spec.residual}` "
        + (
            "(ln(sim/target) per cell: a factor k above or below the target costs the same)"
            if spec.residual == "log_ratio"
            else "(sim/target - 1 per cell)"
        )
        + f"; a failed run or a missing metric counts {PENALTY:g} per cell."
    )
    rep.para(
        f"{res.stopped}. {res.counters.evaluations} evaluations ({res.counters.simulated} runs simulated, "
        f"{res.counters.cached} taken from the cache in `{out / 'cache'}`) in {seconds:.1f} s. "
        f"Fit cost {res.cost_before:.6g} at the start, {res.cost_after:.6g} fitted."
    )
    if cnt:
        rep.heading(2, "Cells within x2 of the target")
        rep.para("A cell is within x2 when 0.5 <= sim/target <= 2.")
        rep.table(pd.DataFrame(cnt))


def _parameter_sections(rep, spec: CalibrationSpec, res: FitResult) -> None:
    """The fitted and the tied parameters."""
    import pandas as pd  # noqa: PLC0415 (lazy: pandas, only for the report)

    rep.heading(2, "Parameters")
    rep.para(
        "The fitted parameter set is `calibrated.toml` (the base set with these values over it); "
        "`system.toml` names it `calibrated`. A value within 0.1 % of its range from a bound sits on it."
    )
    for kind, title in KINDS.items():
        ps = [(p, x) for p, x in zip(spec.parameters, res.x, strict=True) if p.kind == kind]
        if not ps:
            continue
        rep.heading(3, title[0].upper() + title[1:] + "s")
        rep.table(
            pd.DataFrame(
                [
                    {
                        "parameter": p.name,
                        "start": _fmt(p.start),
                        "fitted": _fmt(x),
                        "lower bound": _fmt(p.lo),
                        "upper bound": _fmt(p.hi),
                        "on a bound": p.bound(x) or "no",
                    }
                    for p, x in ps
                ]
            )
        )
    if spec.tied:
        rep.heading(3, "Tied parameters")
        tv = tied_values(spec, res.x)
        rep.table(
            pd.DataFrame(
                [
                    {
                        "parameter": n,
                        "follows": f"{factor:g} x {to}",
                        "value": _fmt(tv[_pair(n)]),
                    }
                    for n, (to, factor) in spec.tied.items()
                ]
            )
        )


def _cell_sections(rep, table, res: FitResult) -> None:
    """The fitted and held-out cells, and the runs that did not complete."""
    for role, title in (("fit", "Fitted cells"), ("hold_out", "Held-out cells (validation, not fitted)")):
        t = table[table.role == role].drop(columns=["role"])
        if len(t):
            rep.heading(2, title)
            t = t.copy()
            for col in ("x2 before", "x2 after"):
                if col in t:
                    t[col] = t[col].map({True: "yes", False: "no"})
            rep.table(t.dropna(axis=1, how="all"), floatfmt=".4g")
    failed = [
        f"{name} ({when}): {r['status']}: {r['message'][:200]}"
        for when, recs in (("start", res.before), ("fitted", res.after))
        for name, r in recs.items()
        if r["status"] != "complete"
    ]
    if failed:
        rep.heading(2, "Runs that did not complete")
        for f in failed:
            rep.para(f"- {f}")


@holds_out_lock  # one calibration at a time writes into a folder
def run_calibration(
    spec_path: str | Path,
    out: str | Path = "out/calibrate",
    jobs: int | None = None,
    scheduler: str | None = None,
    progress: bool = True,
) -> int:
    """Run (or resume) a calibration; write the parameter set and the report. Exit code 0,
    or 130 when interrupted (the cache keeps every finished run: a rerun resumes)."""
    spec = load_spec(spec_path)
    out = Path(out)
    if jobs is not None and jobs < 1:
        raise HelicosimError(f"--jobs {jobs}: needs at least 1 process")
    marker = out / "calibration.json"
    if not marker.exists() and out.exists() and any(out.iterdir()):
        raise HelicosimError(f"{out} exists and is not a calibration folder: give another --out")

    def start() -> None:  # every check passed: the folder is made and marked
        out.mkdir(parents=True, exist_ok=True)
        marker.write_text(strict_json({"spec": str(spec.path)}))
        print(
            f"calibrate: {len(spec.parameters)} parameter(s), {len(spec.runs)} run(s), {spec.method}, "
            f"at most {spec.max_evaluations} evaluations",
            file=sys.stderr,
        )

    t0 = time.perf_counter()
    try:
        res = fit(spec, out, jobs or os.cpu_count() or 1, scheduler, progress, checked=start)
    except KeyboardInterrupt:
        print(
            f"helicosim: calibration interrupted: the finished runs are cached in {out / 'cache'}; "
            "rerun the same command to resume",
            file=sys.stderr,
        )
        return 130
    system = load_system(spec.system)
    base = load_parameter_set(system, spec.params) if spec.params else {}
    # Ctrl-C or SIGTERM while the outputs are written waits for them (written whole)
    with lifeline.Finishing() as finishing:
        written = write_outputs(spec, res, out, base, system, time.perf_counter() - t0)
        marker.write_text(
            strict_json(
                {
                    "spec": str(spec.path),
                    "stopped": res.stopped,
                    **dataclasses.asdict(res.counters),
                    "cost_before": res.cost_before,
                    "cost_after": res.cost_after,
                }
            )
        )
    if finishing.interrupted:
        print(
            f"helicosim: calibration interrupted by {lifeline.signal_name()} after its results were "
            f"written to {out}",
            file=sys.stderr,
        )
        return lifeline.exit_code()
    for c in written["counts"]:
        print(
            f"  {c['cells']:<28} {c['within x2 before']:>3} -> {c['within x2 after']:>3} of {c['n']} within x2",
        )
    for p, x in zip(spec.parameters, res.x, strict=True):
        edge = p.bound(x)
        print(f"  {p.name} = {x:.6g}  [{p.lo:g}, {p.hi:g}]" + (f"  on its {edge} bound" if edge else ""))
    print(
        f"calibrate: {res.stopped}; cost {res.cost_before:.4g} -> {res.cost_after:.4g}; "
        f"{res.counters.evaluations} evaluations ({res.counters.simulated} runs simulated, "
        f"{res.counters.cached} cached); results in {out} (calibrated.toml, report.html)"
    )
    return 0


__all__ = ["CalibrationSpec", "fit", "load_spec", "run_calibration"]
