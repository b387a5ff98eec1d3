"""The Python API behind the CLI: check a system, run a scenario, get the results.

>>> from helicosim.harness import run
>>> result = run("loop_input.csv", system="loop.toml", choices={"mode": "fast"}, out="out/fast")
>>> result.df.describe(), result.metrics

A scenario is a CSV path or the name of a scenario the application ships; the system
defaults to the application's shipped system (:mod:`helicosim.harness.composition`).
"""

from __future__ import annotations

import contextlib
import csv
import datetime as _dt
import functools
import json
import logging
import math
import platform
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from helicosim import __version__, distinfo
from helicosim.errors import (
    ContractError,
    HelicosimError,
    InterruptedAfterRun,
    ScenarioError,
    SimulationError,
    SystemFileError,
)
from helicosim.filehash import sha256_file
from helicosim.harness import composition
from helicosim.harness.engine import lifeline, outputs, recorder
from helicosim.harness.engine.loop import RunRecord, simulate, step_count
from helicosim.harness.engine.metrics import columns_read, compute_metrics
from helicosim.harness.engine.recorder import (
    Columns,
    RecordFile,
    RecordWriteError,
    csv_header,
    write_csv_rows,
)
from helicosim.harness.engine.recorder import format_csv_rows as format_csv_rows  # the API's name
from helicosim.harness.engine.scenario import Scenario, read_scenario
from helicosim.harness.fmi.numbers import how_to_write, is_decimal, parse_decimal
from helicosim.harness.fmi.types import value_range
from helicosim.harness.system.contract import (
    Plan,
    Report,
    check,
    declared_range,
    driven_start_problems,
    record_columns,
    start_value_problems,
)
from helicosim.harness.system.load import load_parameter_set, load_system
from helicosim.harness.system.model import System

log = logging.getLogger("helicosim")


def __getattr__(name: str):
    if name == "DEFAULT_SYSTEM":  # the application's shipped system, asked for when named
        return composition.current().shipped_system()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def _system_path(system: str | Path | None) -> str | Path:
    """``system``, or the application's shipped system when it is ``None``."""
    return system if system is not None else composition.current().shipped_system()


@dataclass
class RunResult:
    """Results of one run: the record, its metrics, its manifest, and where they were written."""

    columns: list[str]
    data: np.ndarray
    metrics: dict
    manifest: dict
    status: str
    message: str = ""
    out: Path | None = None
    warnings: list[str] = field(default_factory=list)
    #: String and Binary outputs (hexadecimal), one value a row of ``data``; in strings.csv
    text: dict[str, list[str]] = field(default_factory=dict)
    #: a streamed run's rows (``data`` is then empty: the record is ``out/results.csv``)
    streamed_rows: int | None = None

    @property
    def rows(self) -> int:
        """Rows of the record (row 0 at the start time, one more a step)."""
        return self.streamed_rows if self.streamed_rows is not None else len(self.data)

    @property
    def df(self):
        """The record as a pandas DataFrame (``time`` plus ``component.variable`` columns);
        a streamed run's is read from its results.parquet or results.arrow when it wrote one,
        else from its results.csv (each bit for bit)."""
        import pandas as pd  # noqa: PLC0415 (lazy: start-up, a run needs no pandas)

        if self.streamed_rows is not None and self.out is not None:
            written = self.manifest.get("record_files", [])  # the columnar files this run wrote
            if recorder.RECORD_FORMATS["parquet"] in written:
                return pd.read_parquet(self.out / recorder.RECORD_FORMATS["parquet"])
            if recorder.RECORD_FORMATS["arrow"] in written:
                return pd.read_feather(self.out / recorder.RECORD_FORMATS["arrow"])
            return pd.read_csv(self.out / "results.csv")
        return pd.DataFrame(self.data, columns=self.columns)

    @property
    def ok(self) -> bool:
        """The run reached its stop time, or an FMU ended it (status ``terminated``)."""
        return self.status in ("complete", "terminated")


def _sha256(path: Path) -> str:
    return sha256_file(path)


def _versions() -> dict:
    """Versions of Python, helicosim and the packages a run depends on (read once a process)."""
    return dict(_versions_once())


@functools.cache
def _versions_once() -> dict:
    out: dict[str, str | None] = {"python": platform.python_version()}
    out["helicosim"] = __version__
    for pkg in ("fmpy", "pythonfmu", "numpy", "pandas"):
        out[pkg] = distinfo.version(pkg)  # importlib.metadata's answer, without loading it
    return out


def resolve_scenario(scenario: str | Path) -> Path:
    """A scenario CSV path, or the CSV of the application's shipped scenario ``scenario``."""
    path = Path(scenario)
    if path.exists() or path.suffix or len(path.parts) > 1:
        return path
    app = composition.current()
    shipped = app.scenario(str(scenario))
    if shipped is not None:
        return shipped
    raise ScenarioError(
        f"{scenario}: no such scenario file, and not a shipped scenario "
        f"(shipped: {', '.join(app.names()) or 'none'})"
    )


def parse_assignment(text: str) -> tuple[tuple[str, str], object]:
    """Parse ``comp.var=value`` (value: number, true/false, or string)."""
    if "=" not in text or "." not in text.split("=", 1)[0]:
        raise HelicosimError(f"--set {text!r}: expected component.variable=value")
    target, value = text.split("=", 1)
    comp, var = target.strip().split(".", 1)
    v = value.strip()
    if v.lower() in ("true", "false"):
        return (comp, var), v.lower() == "true"
    if not is_decimal(v):
        if any(c.isdigit() for c in v) and _looks_numeric(v):
            raise HelicosimError(f"--set {text!r}: {v!r} is not a decimal number ({how_to_write(v)})")
        return (comp, var), v
    if "." not in v and "e" not in v.lower() and v.lstrip("+-").isdigit():
        return (comp, var), int(v)  # exactly: 4294968296 stays 4294968296 to be range-checked
    num = parse_decimal(v)
    return (comp, var), int(num) if num.is_integer() and "." not in v and "e" not in v.lower() else num


def _looks_numeric(text: str) -> bool:
    """A value Python would read as a number though it is not written as one (1_000)."""
    try:
        float(text)
        return True
    except ValueError:
        return False


def start_values(
    system: System,
    choices: Mapping[str, str | None] | None = None,
    params: str | None = None,
    overrides: dict | None = None,
) -> dict:
    """Start values from the component tables, the parameter set, the choices
    (``{group: option}`` of the system's ``[choices.GROUP]`` tables; an option ``None``
    chooses nothing) and --set."""
    values: dict[tuple[str, str], object] = {}
    for name, comp in system.components.items():
        for var, value in comp.start.items():
            values[(name, var)] = value
    pset = params if params is not None else system.default_parameter_set
    if pset is not None:
        values.update(load_parameter_set(system, pset))
    for group_name, option in (choices or {}).items():
        if option is not None:
            values.update(_chosen(system, group_name, option, overrides or {}))
    values.update(overrides or {})
    return values


def _chosen(system: System, group_name: str, option: str, overrides: dict) -> dict:
    """The start values option ``option`` of choice group ``group_name`` sets."""
    group = system.choices.get(group_name)
    if not group or option not in group:
        known = ", ".join(sorted(group)) if group else "none"
        raise SystemFileError(
            f"{system.path}: {group_name} {option!r} is not a [choices.{group_name}] option (known: {known})"
        )
    for key, value in overrides.items():
        if key in group[option] and value != group[option][key]:
            raise HelicosimError(
                f"--set {key[0]}.{key[1]}={value!r} contradicts --{group_name} {option} "
                f"(which sets {key[0]}.{key[1]} = {group[option][key]!r}): give one of them"
            )
    return dict(group[option])


def check_system(system: str | Path | None = None) -> Report:
    """Load a system file (default: the application's shipped one) and check its contract
    (see :mod:`helicosim.harness.system.contract`)."""
    return check(load_system(_system_path(system)))


def _check_span(system: System, t0: float, t_stop: float, window) -> int:
    """Bad run spans and metric windows are input errors, found before anything runs;
    returns the number of steps."""
    if math.isfinite(t_stop) and not math.isfinite((t_stop - t0) / system.step):
        raise HelicosimError(
            f"the run [{t0:.10g}, {t_stop:.10g}] s has more steps of {system.step:.10g} s than can be counted"
        )
    n = step_count(t0, t_stop, system.step)
    if window is not None:
        w0, w1 = (float(x) for x in window)
        if not (math.isfinite(w0) and math.isfinite(w1) and w0 < w1):
            raise HelicosimError(f"metric window [{w0:.10g}, {w1:.10g}] s: T0 must be below T1, both finite")
    if window is not None and window[0] < t0 - 1e-9:
        raise HelicosimError(
            f"metric window [{window[0]:.10g}, {window[1]:.10g}] s starts before the run "
            f"[{t0:.10g}, {t_stop:.10g}] s: pass --window T0 T1 inside it"
        )
    if window is not None and window[1] > t_stop + 1e-9:  # the system's own window may be cut
        raise HelicosimError(
            f"metric window [{window[0]:.10g}, {window[1]:.10g}] s ends after the run "
            f"[{t0:.10g}, {t_stop:.10g}] s: pass --window T0 T1 inside it"
        )
    win = window or system.metrics.window
    if win is not None and (win[0] > t_stop + 1e-9 or win[1] < t0 - 1e-9):
        raise HelicosimError(
            f"metric window [{win[0]:.10g}, {win[1]:.10g}] s lies outside the run "
            f"[{t0:.10g}, {t_stop:.10g}] s: pass --window T0 T1 (or window=) inside it"
        )
    return n


#: the largest record a run may hold in memory [bytes]; a longer span is an input error
#: unless the record streams to disk
MAX_RECORD_BYTES = 8 * 2**30


def parse_assignments(texts: list[str]) -> dict:
    """``--set`` arguments as {(component, variable): value}; a variable given twice is an error."""
    out: dict = {}
    for text in texts:
        key, value = parse_assignment(text)
        if key in out:
            raise HelicosimError(f"--set {key[0]}.{key[1]} is given twice ({out[key]!r} and {value!r})")
        out[key] = value
    return out


def _scenario_range_problems(plan, scen) -> list[str]:
    """Scenario values outside the declared range of an input they drive (hard min/max)."""
    problems = []
    for j, col in enumerate(scen.columns):
        for ln in plan.scenario_links.get(col, []):
            md = plan.descriptions[ln.dst]
            v = next(x for x in md.modelVariables if x.name == ln.dst_var)
            lo, hi = value_range(v.type, declared_range(v))  # an Integer: 32 bits
            if not (math.isfinite(lo) or math.isfinite(hi)):
                continue
            i = _first_out_of_range(scen, j, ln.gain, ln.offset, lo, hi)
            if i is not None:
                problems.append(
                    f"{scen.path}, row {i + 2}, column '{col}': value {scen.values[i, j]:g} "
                    f"drives {ln.dst}.{ln.dst_var} outside its declared range [{lo:g}, {hi:g}]"
                )
    return problems


def _first_out_of_range(scen, j: int, gain: float, offset: float, lo: float, hi: float) -> int | None:
    """The first row whose column ``j`` through the link leaves [lo, hi] (a block at a time)."""
    for a, b in scen.row_blocks():
        values = scen.values[a:b, j] * gain + offset
        bad = np.nonzero((values < lo) | (values > hi))[0]
        if len(bad):
            return a + int(bad[0])
    return None


@dataclass
class Prepared:
    """What a run needs before its first step, checked: the system and its plan, the start
    values, the scenario read and validated, the span [t0, t_stop] of n steps."""

    system: System
    plan: Plan
    report: Report
    values: dict
    scenario: Scenario | None
    t0: float
    t_stop: float
    n: int


def _scenario(plan, sys_: System, scenario, t0: float, stop_time, scenario_scale):
    """The scenario read, scaled and checked against the inputs it drives."""
    scen = read_scenario(
        resolve_scenario(scenario),
        sys_.required_columns,
        sys_.optional_columns,
        t_start=t0,
        t_stop=stop_time,
        types=plan.scenario_types,
    )
    if scenario_scale:
        scen = scen.in_memory()  # scaled in place
    for col, factor in (scenario_scale or {}).items():
        if col not in scen.columns:
            raise ScenarioError(
                f"{scen.path}: no column {col!r} to scale (columns: {', '.join(scen.columns)})"
            )
        scen.values[:, scen.columns.index(col)] *= float(factor)
    problems = _scenario_range_problems(plan, scen)
    if problems:
        raise ScenarioError("; ".join(problems[:3]))
    return scen


def _default_stop(plan, stop_time):
    """``stop_time``, else the first FMU's default experiment's; a run without either is an error."""
    if stop_time is None:
        de = next(iter(plan.descriptions.values())).defaultExperiment
        stop_time = float(de.stopTime) if de is not None and de.stopTime else None
    if stop_time is None:
        raise HelicosimError("no scenario and no stop time given")
    return stop_time


def _record_columns(plan, scen) -> int:
    """Columns of a run's record: time, every recorded output, the scenario's."""
    return len(record_columns(plan, scen.columns if scen else []))


def _check_record_size(plan, sys_: System, scen, t0: float, t_stop: float, n: int) -> None:
    """A record held in memory larger than :data:`MAX_RECORD_BYTES` is an input error (a
    streamed one needs disk space instead: :func:`outputs.check_space`)."""
    n_cols = _record_columns(plan, scen)
    if (n + 1) * n_cols * 8 > MAX_RECORD_BYTES:
        raise HelicosimError(
            f"the run [{t0:g}, {t_stop:g}] s needs {n:.4g} steps of {sys_.step:g} s: a "
            f"record of {(n + 1) * n_cols * 8 / 2**30:.3g} GiB, more than the "
            f"{MAX_RECORD_BYTES / 2**30:g} GiB a run may hold in memory (helicosim run, or "
            "run(..., out=..., stream=True), streams it to disk)"
        )


def prepare(
    system,
    scenario,
    choices: Mapping[str, str | None] | None = None,
    params=None,
    set_values=None,
    stop_time=None,
    window=None,
    scenario_scale=None,
    metrics: bool = True,
    stream: bool = False,
) -> Prepared:
    """Every check :func:`run` makes before it simulates (raises the same errors); also the
    preparation of :class:`helicosim.harness.simulation.Simulation` (``metrics=False``: no
    metric window to check). A record held in memory (not ``stream``) has a size limit."""
    sys_ = system if isinstance(system, System) else load_system(_system_path(system))
    if isinstance(set_values, list):
        set_values = parse_assignments(set_values)
    values = start_values(sys_, choices, params, set_values)
    report = check(sys_)
    if report.problems:
        raise ContractError(report.problems, sys_.path)
    plan = report.plan
    problems = start_value_problems(plan, sys_, values)
    if problems:
        raise ContractError(problems, sys_.path)
    scen = None
    t0 = sys_.start_time
    if stop_time is not None and not math.isfinite(stop_time):  # before the table is read against it
        step_count(t0, stop_time, sys_.step)  # raises: "stop time inf s must be finite ..."
    if scenario is not None:
        scen = _scenario(plan, sys_, scenario, t0, stop_time, scenario_scale)
        t_stop = stop_time if stop_time is not None else float(scen.time[-1])
        if stop_time is None and math.isfinite((t_stop - t0) / sys_.step):  # the run ends at the table's
            try:  # last row: name it where it is off the grid
                step_count(t0, t_stop, sys_.step)
            except HelicosimError as exc:
                raise HelicosimError(
                    f"{scen.path}, row {len(scen.time) + 1}: the table ends at {t_stop:g} s, where the run ends: {exc}; "
                    "end the table on the grid or pass --stop-time"
                ) from None
    else:
        t_stop = _default_stop(plan, stop_time)
    columns = scen.columns if scen else []
    problems = driven_start_problems(plan, set_values or {}, columns, "--set")
    pset = params if params is not None else sys_.default_parameter_set
    if pset is not None:
        source = f"{sys_.parameter_sets[pset]} (parameter set {pset!r}):"
        problems += driven_start_problems(plan, load_parameter_set(sys_, pset), columns, source)
    if problems:
        raise ContractError(problems, sys_.path)
    n = _check_span(sys_, t0, t_stop, window) if metrics else step_count(t0, t_stop, sys_.step)
    if not stream:
        _check_record_size(plan, sys_, scen, t0, t_stop, n)
    return Prepared(sys_, plan, report, values, scen, t0, t_stop, n)


def _manifest(prep: Prepared, rec: RunRecord, choices, params, warnings: list[str]) -> dict:
    """What a run's manifest.json says: status, system, span, choices, start values as the
    FMUs report them, scenario and FMUs with their hashes, units, versions, warnings, times."""
    sys_, plan, values, scen = prep.system, prep.plan, prep.values, prep.scenario
    manifest = {
        "status": rec.status,
        "message": rec.message,
        "created": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
        "system": str(sys_.path),
        "coupling": sys_.coupling,
        "order": sys_.order,
        "step": sys_.step,
        "start_time": prep.t0,
        "stop_time": prep.t_stop,
        "recorded_until": rec.last_time,
        # the option of every choice group the system declares or the run chose (None: none)
        **{group: (choices or {}).get(group) for group in [*sys_.choices, *(choices or {})]},
        "parameter_set": params if params is not None else sys_.default_parameter_set,
        # as the FMUs report them after they were set (what was asked where one cannot say)
        "start_values": {f"{c}.{v}": rec.reported.get((c, v), val) for (c, v), val in sorted(values.items())},
        "scenario": (
            {"path": str(scen.path), "sha256": scen.sha256, "columns": scen.columns} if scen else None
        ),
        "components": {
            name: {
                "fmu": str(comp.fmu),
                "sha256": _sha256(comp.fmu),
                "guid": plan.descriptions[name].guid,
                "model": plan.descriptions[name].modelName,
                "generation_tool": plan.descriptions[name].generationTool,
                "fmi_version": plan.descriptions[name].fmiVersion,
            }
            for name, comp in sys_.components.items()
        },
        "units": rec.units,
        "versions": _versions(),
        "warnings": warnings,
        "wall_time_s": None,
        "loop_wall_time_s": round(rec.loop_seconds, 3),
        "loop_cpu_time_s": round(rec.loop_cpu_seconds, 4),
    }
    if rec.algebraic is not None:
        manifest["algebraic_loops"] = rec.algebraic
    return manifest


def _run_warnings(prep: Prepared, rec: RunRecord) -> list[str]:
    """Undriven inputs, the loop's warnings, start values the FMUs report otherwise."""
    values = prep.values
    return [
        *(
            f"input {name} is not driven by any connection or scenario column: it keeps its start value"
            for name in prep.report.undriven_inputs
        ),
        *rec.warnings,
        *(
            f"start value {c}.{v} = {values[(c, v)]!r}: the FMU reports {got!r}"
            for (c, v), got in sorted(rec.reported.items())
            if got != values[(c, v)]
        ),
    ]


def run(
    scenario: str | Path | None,
    system: str | Path | System | None = None,
    choices: Mapping[str, str | None] | None = None,
    params: str | None = None,
    set_values: dict | list[str] | None = None,
    out: str | Path | None = None,
    stop_time: float | None = None,
    window: tuple[float, float] | None = None,
    progress: bool = False,
    raise_on_failure: bool = True,
    force: bool = False,
    scenario_scale: dict[str, float] | None = None,
    measure: bool = True,
    stream: bool = False,
    output_interval: float | None = None,
    formats: Sequence[str] | None = None,
) -> RunResult:
    """Run a scenario CSV through a system; write results if ``out`` is given.

    Raises :class:`HelicosimError` subclasses for bad input before anything is simulated
    (and before ``out`` is touched), and :class:`SimulationError` after writing the partial
    results of a failed run (unless ``raise_on_failure`` is False). An interrupted run
    (SIGINT, SIGTERM) returns with status ``interrupted`` and its partial record. ``out``
    is written in a temporary folder beside it and moved into place at the end; a folder
    that holds a complete run is replaced only with ``force``.

    ``system`` is a system file or a loaded :class:`System` (default: the application's
    shipped one); ``choices`` maps choice groups to options (``{"mode": "fast"}``);
    ``scenario_scale`` multiplies scenario columns by factors (``{"F": 2.0}``: the
    disturbance twice as large); ``measure=False`` leaves the metrics out (``{}``: a caller
    that measures windows of its own). ``stream`` (with ``out``) writes the record as the run
    goes and keeps none of it in memory (``helicosim run`` does): results.csv and
    metrics.json are the same bytes, the result's ``data`` is empty (``rows`` counts the
    rows, ``df`` reads results.csv), and the run needs disk space, not memory, for its
    record. ``output_interval`` [s] (a whole multiple of the system's step; streamed runs)
    writes results.csv at that interval, and its last row: the metrics are still computed
    from every step. ``formats`` (with ``out``; ``"parquet"``, ``"arrow"``) also writes the
    record as ``results.parquet`` or ``results.arrow`` (an Arrow IPC file) beside results.csv:
    the same rows, the same doubles, each column's unit in its field's metadata.
    """
    wall0 = time.perf_counter()
    if stream and out is None:
        raise HelicosimError("stream=True writes the record into an output folder: pass out=")
    if output_interval is not None and not stream:
        raise HelicosimError(
            "output_interval thins the results.csv of a streamed run: pass stream=True and out="
        )
    formats = _record_formats(formats, out)
    prep = prepare(
        system, scenario, choices, params, set_values, stop_time, window, scenario_scale, stream=stream
    )
    every = _output_every(output_interval, prep.system.step)
    # Ctrl-C and SIGTERM outside the loop (which catches them itself) are held while the
    # output folder is prepared, measured and written: it is written whole, then InterruptedAfterRun
    with lifeline.Finishing() if out is not None else contextlib.nullcontext() as finishing:
        target = outputs.prepare(Path(out), force) if out is not None else None
        rec, metrics = _simulate(prep, target, stream, progress, window, measure, every, formats)
        result = _result(prep, rec, metrics, choices, params, output_interval, formats)
        result.manifest["wall_time_s"] = round(time.perf_counter() - wall0, 3)
        if target is not None:
            outputs.commit(target, lambda folder: write_results(result, folder, formats, rec.units, every))
            result.out = target.final
    if finishing is not None and finishing.interrupted:
        raise InterruptedAfterRun(result)
    if rec.status in ("failed", "error") and raise_on_failure:
        raise SimulationError(rec.message + (f" (partial results in {result.out})" if result.out else ""))
    return result


def _result(
    prep: Prepared, rec: RunRecord, metrics: dict, choices, params, output_interval, formats
) -> RunResult:
    """The run's result, its manifest saying how it was run and what it wrote."""
    warnings = _run_warnings(prep, rec)
    manifest = _manifest(prep, rec, choices, params, warnings)
    if output_interval is not None:  # results.csv holds every n-th row (absent: every row)
        manifest["output_interval"] = output_interval
    if formats:  # the record's files beside results.csv (absent: results.csv alone)
        manifest["record_files"] = [recorder.RECORD_FORMATS[k] for k in formats]
    return RunResult(
        columns=rec.columns,
        data=rec.data,
        metrics=metrics,
        manifest=manifest,
        status=rec.status,
        message=rec.message,
        warnings=warnings,
        text=rec.text,
        streamed_rows=rec.rows if rec.sink is not None else None,
    )


def _record_formats(formats, out) -> tuple[str, ...]:
    """The columnar formats asked for, each once, in their order; an unknown one, or one
    without an output folder, is an error."""
    if formats is None:
        return ()
    if isinstance(formats, str):
        formats = [formats]
    choices = f"csv, {', '.join(recorder.RECORD_FORMATS)}"
    try:
        asked = list(formats)
    except TypeError:
        raise HelicosimError(f"formats={formats!r}: expected a list of record formats ({choices})") from None
    for k in asked:
        if not isinstance(k, str) or (k not in recorder.RECORD_FORMATS and k != "csv"):
            raise HelicosimError(f"record format {k!r}: not one of {choices}")
    kept = tuple(k for k in dict.fromkeys(asked) if k != "csv")  # results.csv is always written
    if kept and out is None:
        raise HelicosimError(f"formats={list(kept)!r} writes files into an output folder: pass out=")
    return kept


def _output_every(interval: float | None, step: float) -> int:
    """The rows between two rows of results.csv for an output interval [s] (None: 1)."""
    if interval is None:
        return 1
    every = round(interval / step) if math.isfinite(interval) and interval > 0 else 0
    if every < 1 or abs(every * step - interval) > 1e-9 * max(interval, step):
        raise HelicosimError(
            f"--output-interval {interval!r}: must be a positive whole multiple of the system's "
            f"step ({step:g} s)"
        )
    return every


def _simulate(
    prep: Prepared,
    target,
    stream: bool,
    progress: bool,
    window,
    measure: bool = True,
    every: int = 1,
    formats: tuple[str, ...] = (),
) -> tuple[RunRecord, dict]:
    """The run's record and metrics; a streamed record goes into ``target``'s temporary
    folder as it is made (after the disk-space check). ``target`` is discarded on any error."""
    sys_, plan, scen = prep.system, prep.plan, prep.scenario
    sink = None
    try:
        if stream and target is not None:
            span = f"the run [{prep.t0:g}, {prep.t_stop:g}] s needs {prep.n:.4g} steps of {sys_.step:g} s: its record"
            files = ", ".join(["results.csv", *(recorder.RECORD_FORMATS[k] for k in formats)])
            files += " and the spool of the metrics' columns"
            outputs.check_space(target, _stream_bytes(prep, every, formats), span, files)
            sink = RecordFile(target.temporary, columns_read(sys_.metrics), every, formats, plan.units)
        rec: RunRecord = simulate(sys_, plan, scen, prep.n, prep.values, progress=progress, sink=sink)
        if rec.sink is None:
            _end_at_non_finite(rec, len(scen.columns) if scen else 0)
        else:
            _end_at_cut(rec)
        metrics = _metrics(prep, rec, window) if measure else {}
        if sink is not None:
            sink.close()  # results.csv complete, the spool removed
    except RecordWriteError as exc:  # the streamed record could not be written
        outputs.discard(target)
        assert target is not None, "only a streamed record writes during the run"
        raise SimulationError(
            f"could not write the results into {target.final}: {exc}; the folder keeps what it held"
        ) from None
    except BaseException:
        outputs.discard(target)
        raise
    finally:
        if sink is not None and sink.is_open:
            with contextlib.suppress(RecordWriteError):  # a failed run's folder is discarded
                sink.close()
    return rec, metrics


def _metrics(prep: Prepared, rec: RunRecord, window) -> dict:
    """The run's metrics, from the record in memory or read back column by column."""
    sys_, plan = prep.system, prep.plan
    if not rec.rows:
        return {}
    data = rec.data if rec.sink is None else Columns(rec.sink)
    with np.errstate(over="ignore", invalid="ignore"):  # absurd scenario values: metrics inf/null
        return compute_metrics(
            rec.columns, data, sys_.metrics, plan.to_base, window, sys_.step, plan.error_factor
        )


def _stream_bytes(prep: Prepared, every: int = 1, formats: tuple[str, ...] = ()) -> int:
    """An upper bound of the bytes a streamed record takes on disk while the run goes:
    results.csv (every value at its longest; every ``every``-th row and the last), the
    columnar files of ``formats`` (their doubles and each block's metadata) and the spool of
    the metrics' columns."""
    n_cols = _record_columns(prep.plan, prep.scenario)
    spooled = 1 + len(columns_read(prep.system.metrics))
    rows = prep.n + 1
    csv_rows = rows if every == 1 else rows // every + 2
    blocks = rows // recorder.chunk_rows() + 2
    columnar = len(formats) * n_cols * (csv_rows * 8 + blocks * recorder.COLUMNAR_BLOCK_BYTES + 1024)
    return csv_rows * n_cols * recorder.CSV_VALUE_BYTES + rows * spooled * 8 + 64 * n_cols + columnar


def _end_at_non_finite(rec: RunRecord, n_scenario: int) -> None:
    """A non-finite output from finite inputs (start values and scenario cells are checked
    finite) ends the run with status ``error`` naming the component and variable; the
    record keeps the rows before the first such one."""
    with np.errstate(over="ignore", invalid="ignore"):
        # a finite sum has only finite terms (a NaN or an infinity makes it non-finite; so may
        # an overflow of finite ones: then the rows are looked at one by one). The sum runs
        # over the whole record, whose rows lie one after another in memory (twice as fast
        # as over the output columns alone): its time and scenario cells are finite already.
        if np.isfinite(rec.data.sum()):
            return
    outs = rec.data[:, 1 : rec.data.shape[1] - n_scenario]
    bad = np.nonzero(~np.isfinite(outs).all(axis=1))[0]
    if not len(bad):
        return
    i = int(bad[0])
    j = int(np.nonzero(~np.isfinite(outs[i]))[0][0])
    name = rec.columns[1 + j]
    t = float(rec.data[i, 0])
    rec.data = rec.data[:i]
    rec.status = "error"
    rec.message = (
        f"{name} is {float(outs[i, j])!r} at t = {t:.6g} s, from finite inputs: the run ends "
        "there (the rows before are recorded)"
    )


def _end_at_cut(rec: RunRecord) -> None:
    """:func:`_end_at_non_finite` for a streamed record: its sink kept the rows before the
    first non-finite output (:attr:`RecordFile.cut`)."""
    cut = rec.sink.cut if rec.sink is not None else None
    if cut is None:
        return
    rec.status = "error"
    rec.message = (
        f"{cut.column} is {cut.value!r} at t = {cut.time:.6g} s, from finite inputs: the run ends "
        "there (the rows before are recorded)"
    )


#: rows formatted and written at a time to results.csv (of a record held whole)
CSV_BLOCK_ROWS = recorder.CSV_BLOCK_ROWS


def strict_json(obj) -> str:
    """JSON text with every non-finite float as null (valid JSON: ``allow_nan=False``)."""

    def clean(x):
        if isinstance(x, float):
            return x if math.isfinite(x) else None
        if isinstance(x, dict):
            return {str(k): clean(v) for k, v in x.items()}
        if isinstance(x, (list, tuple)):
            return [clean(v) for v in x]
        if isinstance(x, (str, int, bool)) or x is None:
            return x
        return str(x)

    return json.dumps(clean(obj), indent=2, sort_keys=True, allow_nan=False) + "\n"


def write_results(
    result: RunResult, out: Path, formats: tuple[str, ...] = (), units=None, every: int = 1
) -> None:
    """results.csv (FMI cross-check CSV, readable by fmpy.util.read_csv), metrics.json,
    manifest.json; the columnar files of ``formats`` (``units``: the columns' units). A
    record held whole (not streamed) is written at ``every`` rows (and its last row), as a
    streamed record's RecordFile writes it."""
    out.mkdir(parents=True, exist_ok=True)
    rows = recorder.kept_rows(len(result.data), every)
    data = result.data if rows is None else result.data[rows]
    if result.streamed_rows is None:  # a streamed record's results.csv is written already
        with open(out / "results.csv", "wb") as f:
            f.write(csv_header(result.columns))
            # in blocks of rows: the text of one block exists at a time, not the whole file's
            write_csv_rows(f, data, CSV_BLOCK_ROWS)
        if formats:
            try:
                recorder.write_columnar(out, formats, result.columns, data, units)
            except RecordWriteError as exc:  # as a failed write of results.csv: the caller's OSError
                raise OSError(str(exc)) from None
    if result.text:
        with open(out / "strings.csv", "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(["time", *result.text])
            for i in range(len(result.data)) if rows is None else rows.tolist():
                w.writerow([repr(float(result.data[i, 0])), *(v[i] for v in result.text.values())])
    (out / "metrics.json").write_text(strict_json(result.metrics))
    (out / "manifest.json").write_text(strict_json(result.manifest))
    result.out = out
