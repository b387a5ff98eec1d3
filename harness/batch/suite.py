"""Scenario suites: run the entries of a manifest and check their criteria.

A manifest (TOML, e.g. the shipped ``helicosim/scenarios/suite.toml``) lists entries: a
scenario (``scenario`` = a shipped scenario's name, or ``csv`` = a path relative to the
manifest), a system, a controller choice, a parameter set, a metric window, start-value
overrides and bounds (``max`` / ``min``) on metrics; ``[defaults]`` apply to every entry,
``[table]`` names the metrics the summary table shows (default: those the criteria bound).

Trajectory criteria (an entry's ``check`` list, see :mod:`helicosim.harness.batch.criteria`)
compare a run with the entry's accepted baseline (:mod:`helicosim.harness.batch.baseline`) in
the folder ``baselines`` names (relative to the manifest); an entry's baseline holds the
signals its criteria compare and those of its ``record`` list. ``[defaults]`` criteria
come before each entry's own.

:func:`run_suite` runs the entries in parallel processes, prints one table, writes every
run's results under ``out/<id>/`` and returns 1 if any criterion fails, naming which and by
how much; it accepts baselines (``accept``), lists what changed against them (``diff``),
and writes JUnit XML (:mod:`helicosim.harness.batch.junit`) and an HTML dashboard
(:mod:`helicosim.harness.batch.dashboard`).
"""

from __future__ import annotations

import contextlib
import dataclasses
import os
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Any

import msgspec

from helicosim.errors import ContractError, HelicosimError, SystemFileError
from helicosim.harness.api import parse_assignment, parse_assignments, prepare, run, strict_json
from helicosim.harness.batch import baseline as baselines_
from helicosim.harness.batch import criteria, pool
from helicosim.harness.batch.dashboard import write_dashboard
from helicosim.harness.batch.junit import write_junit
from helicosim.harness.batch.sweep_checks import (
    check_bounds,
    check_jobs,
    metric_names,
    run_columns,
)
from helicosim.harness.composition import current as application
from helicosim.harness.engine import lifeline, outputs
from helicosim.harness.engine.recorder import kept_rows
from helicosim.harness.system.contract import check, start_value_problems
from helicosim.harness.system.load import load_system
from helicosim.harness.system.toml import read_toml
from helicosim.harness.system.typed import convert, finite_number
from helicosim.pathrule import (
    FolderLock,
    check_name,
    check_writable,
    export,
    export_target,
    holds_out_lock,
    inside,
)
from helicosim.paths import SYSTEM_VARIANTS, default_system, package_dir

_SPAN = msgspec.Meta(description="[T0, T1] in seconds")
_BOUNDS = msgspec.Meta(description="metric = number")


class EntryTable(msgspec.Struct, forbid_unknown_fields=True):
    """An ``[[entry]]`` table with ``[defaults]`` under it (see the module docstring)."""

    id: Annotated[str, msgspec.Meta(description="the entry's name, which names its folder")]
    scenario: Annotated[str, msgspec.Meta(description="a shipped scenario's name")] | None = None
    csv: Annotated[str, msgspec.Meta(description="a scenario CSV, relative to the manifest")] | None = None
    system: Annotated[str, msgspec.Meta(description="a system file, relative to the manifest")] | None = None
    controller: str | None = None
    params: str | None = None
    window: Annotated[tuple[float, float], _SPAN] | None = None
    set: Annotated[dict[str, Any], msgspec.Meta(description='"component.variable" = value')] = {}
    max: Annotated[dict[str, float], _BOUNDS] = {}
    min: Annotated[dict[str, float], _BOUNDS] = {}
    stop_time: Annotated[float, msgspec.Meta(description="[s]")] | None = None
    check: Annotated[list[Any], msgspec.Meta(description="trajectory criteria")] = []
    record: Annotated[list[str], msgspec.Meta(description="component.variable names")] = []
    baseline_interval: Annotated[float, msgspec.Meta(gt=0, description="[s]")] | None = None


class ColumnsTable(msgspec.Struct, forbid_unknown_fields=True):
    """``[table]``: the summary table's columns."""

    columns: Annotated[dict[str, str], msgspec.Meta(description='heading = "metric name"')] | None = None


class ManifestTable(msgspec.Struct, forbid_unknown_fields=True):
    """A suite manifest as written; entries are read with the defaults under them."""

    entry: Annotated[list[dict[str, Any]], msgspec.Meta(description="[[entry]] tables")] = []
    defaults: Annotated[dict[str, Any], msgspec.Meta(description="keys of every entry")] = {}
    table: ColumnsTable | None = None
    baselines: Annotated[str, msgspec.Meta(description='a folder name (baselines = "DIR")')] | None = None


def default_manifest() -> Path:
    return package_dir("helicosim.scenarios") / "suite.toml"


@dataclass
class Entry:
    """One suite entry. ``scenario`` is its scenario's name (a shipped name or the CSV's stem);
    ``csv`` the file, when the entry names one."""

    id: str
    scenario: str
    system: Path
    csv: Path | None = None
    controller: str | None = None
    params: str | None = None
    window: tuple[float, float] | None = None
    set: dict = field(default_factory=dict)
    max: dict = field(default_factory=dict)
    min: dict = field(default_factory=dict)
    stop_time: float | None = None
    checks: list = field(default_factory=list)  # trajectory criteria (criteria.Criterion / Group)
    record: list = field(default_factory=list)  # further signals the baseline stores
    baseline_interval: float | None = None  # [s] the baseline keeps the samples at this interval
    baselines: Path | None = None  # the suite's baseline folder
    accept: bool = False  # store this run as the entry's baseline
    diff: bool = False  # list what the run changes against the baseline
    key: str = ""  # where the manifest gives it, for errors: entry[0] (ID)

    @property
    def baseline_signals(self) -> list[str]:
        return list(dict.fromkeys([*criteria.signals_of(self.checks), *self.record]))

    @property
    def source(self) -> str | Path:
        """What :func:`helicosim.harness.run` takes: the CSV path or the shipped name."""
        return self.csv if self.csv is not None else self.scenario


@dataclass
class Manifest:
    path: Path
    entries: list[Entry]
    table: dict[str, str]  # column heading -> metric name
    baselines: Path | None = None


def load_manifest(path: str | Path | None = None, fmus: str | None = None) -> Manifest:
    """A suite manifest; every error names the file and the key (``entry[2].window``)."""
    path = Path(path or default_manifest())
    doc = convert(read_toml(path, "suite manifest"), ManifestTable, path)
    folder = (path.parent / doc.baselines).resolve() if doc.baselines is not None else None
    default_checks = criteria.parse_checks(doc.defaults.get("check", []), f"{path}: defaults.check")
    entries, seen = [], set()
    for i, raw in enumerate(doc.entry):
        entry = _entry(path, i, doc.defaults, raw, default_checks, fmus)
        if entry.id in seen:
            raise SystemFileError(f"{path}: entry[{i}]: id {entry.id!r} appears twice")
        seen.add(entry.id)
        entry.baselines = folder
        entries.append(entry)
    if not entries:
        raise SystemFileError(f"{path}: no [[entry]] tables")
    table = doc.table.columns if doc.table is not None else None
    if table is None:
        names = dict.fromkeys(m for e in entries for m in (*e.max, *e.min))
        table = {m: m for m in names}
    return Manifest(path=path, entries=entries, table=dict(table), baselines=folder)


def _entry(path: Path, i: int, defaults: dict, raw: dict, default_checks: list, fmus: str | None) -> Entry:
    """Entry ``i``: its table with the defaults under it (``max``, ``min`` and ``record``
    merged with the defaults')."""
    merged = {**defaults, **raw}
    merged["max"] = {**defaults.get("max", {}), **raw.get("max", {})}
    merged["min"] = {**defaults.get("min", {}), **raw.get("min", {})}
    merged["record"] = list(dict.fromkeys([*defaults.get("record", []), *raw.get("record", [])]))
    t = convert(merged, EntryTable, path, f"entry[{i}]")
    if (t.scenario is None) == (t.csv is None):
        raise SystemFileError(
            f"{path}: entry[{i}]: give either 'scenario' (a shipped scenario's name) or 'csv' (a path)"
        )
    check_name(t.id, f"{path}: entry[{i}].id")  # it names the entry's folder
    csv = (path.parent / t.csv).resolve() if t.csv is not None else None
    system = (path.parent / t.system).resolve() if t.system is not None else default_system()
    if fmus is not None:
        shipped = {default_system(v).resolve() for v in SYSTEM_VARIANTS}
        if system.resolve() not in shipped and system.is_file():  # (a missing file: said below)
            raise SystemFileError(
                f"{path}: entry[{i}] ({t.id}).system = {t.system!r}: --fmus {fmus} chooses the FMUs of the "
                "shipped system only; leave --fmus out, or give the entry the shipped system"
            )
        if system.resolve() in shipped:
            system = default_system(fmus)  # the shipped loop on the chosen FMU variant
    checks = default_checks + criteria.parse_checks(
        raw.get("check", []), f"{path}: entry[{i}] ({t.id}).check"
    )
    key = f"entry[{i}] ({t.id})"
    for kind, table in (("max", t.max), ("min", t.min)):  # as a sweep's criteria
        for name, bound in table.items():
            finite_number(path, f"{key}.{kind}.{name}", bound)
    return Entry(
        id=t.id,
        scenario=csv.stem if csv is not None else str(t.scenario),
        system=system,
        csv=csv,
        controller=t.controller,
        params=t.params,
        window=t.window,
        set=dict(t.set),
        max=dict(t.max),
        min=dict(t.min),
        stop_time=t.stop_time,
        checks=checks,
        record=list(t.record),
        baseline_interval=t.baseline_interval,
        key=key,
    )


def _thin(entry: Entry, data, step: float):
    """The rows a baseline keeps: every one, or those at multiples of ``baseline_interval``
    (a multiple of the system step), and the last."""
    if entry.baseline_interval is None or len(data) == 0:
        return data
    rows = kept_rows(len(data), _thinning(entry, step, f"entry {entry.id}: baseline_interval"))
    return data if rows is None else data[rows]


def _thinning(entry: Entry, step: float, where: str) -> int:
    """Every how many steps of ``step`` a baseline keeps a sample; raises SystemFileError,
    naming ``where``, when ``baseline_interval`` is not a multiple of the step."""
    interval = entry.baseline_interval or step
    k = round(interval / step)
    if k < 1 or abs(k * step - interval) > 1e-9 * interval:
        raise SystemFileError(f"{where}: {interval:g} s is not a multiple of the system's step {step:g} s")
    return k


def bound_outcomes(entry: Entry, metrics: dict) -> list[dict]:
    """One verdict per metric bound: its name (``max NAME`` / ``min NAME``), ok, and a
    message naming the metric, bound and excess."""
    return [
        {
            "name": f"{v.kind} {v.metric}",
            "kind": "bound",
            "severity": "fail",
            "ok": v.ok,
            "message": v.message,
        }
        for v in criteria.metric_bounds(entry.max, entry.min, metrics)
    ]


def evaluate(entry: Entry, metrics: dict) -> list[str]:
    """Failed criteria of an entry, each naming the metric, bound and excess."""
    return [b["message"] for b in bound_outcomes(entry, metrics) if not b["ok"]]


def _trajectory(entry: Entry, res) -> dict:
    """Accept the run as the baseline (``entry.accept``), list what it changes
    (``entry.diff``), evaluate the trajectory criteria against the baseline."""
    out: dict[str, Any] = {"checks": [], "failures": [], "warnings": [], "diff": None, "accepted": False}
    signals = entry.baseline_signals
    if not (entry.checks or (entry.accept and signals) or (entry.diff and signals)):
        return out
    if entry.baselines is None:
        out["failures"].append(
            'no baseline folder: the suite file needs baselines = "DIR" (or pass --baselines DIR)'
        )
        return out
    try:
        old = baselines_.read_baseline(entry.baselines, entry.id)
    except baselines_.BaselineError as exc:
        old = None
        if not entry.accept:
            out["failures"].append(str(exc))
            return out
    missing = [s for s in signals if s not in res.columns]
    if missing and (entry.accept or entry.diff):
        out["failures"].append(f"the run records no {', '.join(missing)}: no baseline of it can be stored")
        return out
    cols = ["time", *signals]
    data = res.data[:, [res.columns.index(c) for c in cols]] if len(res.data) else res.data
    data = _thin(entry, data, float(res.manifest["step"]))
    if entry.diff:
        out["diff"] = baselines_.diff(old, cols, data, res.manifest)
    if entry.accept:
        if res.status != "complete":
            out["failures"].append(f"not accepted as the baseline: the run is {res.status}")
        elif signals:
            baselines_.write_baseline(
                entry.baselines, entry.id, cols, data, res.manifest, {"metrics": res.metrics}
            )
            old = baselines_.read_baseline(entry.baselines, entry.id)
            out["accepted"] = True
    if not entry.checks:
        return out
    if old is None:
        out["failures"].append(
            f"no baseline for {entry.id} in {entry.baselines}: accept one (helicosim suite MANIFEST --accept {entry.id})"
        )
        return out
    units = None
    if any(c.unit for c in criteria.leaves(entry.checks)):
        units = criteria.UnitTable(entry.system)
    for o in criteria.evaluate(entry.checks, res.columns, res.data, old, res.metrics, units):
        out["checks"].append(o.as_dict())
        if not o.ok:
            out["failures" if o.severity == "fail" else "warnings"].append(f"{o.name}: {o.message}")
    return out


class Interrupted(HelicosimError):
    """SIGINT or SIGTERM stopped a set of runs; ``results`` holds those that finished."""

    def __init__(self, results: list[dict]):
        self.results = results
        super().__init__(
            f"interrupted after {len(results)} finished entr{'y' if len(results) == 1 else 'ies'}"
        )


def run_entry(entry: Entry, out: Path | None) -> dict:
    """Run one entry in this process; returns a JSON-ready summary."""
    base = {
        "id": entry.id,
        "scenario": entry.scenario,
        "controller": entry.controller,
        "params": entry.params,
    }
    try:
        overrides = _overrides(entry)
        # a suite owns its output folder: each entry's folder is replaced (atomically)
        res = run(
            entry.source,
            system=entry.system,
            choices=application().choices(entry.controller),
            params=entry.params,
            set_values=overrides,
            out=inside(out, entry.id, "suite entry id") if out else None,
            stop_time=entry.stop_time,
            window=entry.window,
            raise_on_failure=False,
            force=True,
        )
    except HelicosimError as exc:
        return {
            **base,
            "status": "error",
            "message": str(exc),
            "metrics": {},
            "failures": [f"run not started: {exc}"],
            "bounds": [],
            "checks": [],
            "warnings": [],
            "diff": None,
            "accepted": False,
            "wall_time_s": 0.0,
            "out": None,
        }
    bounds = bound_outcomes(entry, res.metrics)
    failures = [b["message"] for b in bounds if not b["ok"]]
    if res.status != "complete":
        failures.insert(0, f"run {res.status}: {res.message}")
    try:
        traj = _trajectory(entry, res)
    except HelicosimError as exc:
        traj = {"checks": [], "failures": [str(exc)], "warnings": [], "diff": None, "accepted": False}
    return {
        **base,
        "status": res.status,
        "message": res.message,
        "metrics": res.metrics,
        "failures": failures + traj["failures"],
        "bounds": bounds,
        "checks": traj["checks"],
        "warnings": traj["warnings"],
        "diff": traj["diff"],
        "accepted": traj["accepted"],
        "wall_time_s": res.manifest.get("wall_time_s") or 0.0,
        "out": str(res.out) if res.out else None,
    }


def _overrides(entry: Entry) -> dict:
    return dict(parse_assignment(f"{k}={v}") for k, v in entry.set.items())


def _entry_job(args: tuple) -> dict:
    return run_entry(*args)


def run_entries(entries: list[Entry], out: Path | None, jobs: int | None = None, progress=None) -> list[dict]:
    """Run the entries (in ``jobs`` processes); raises :class:`Interrupted` on SIGINT/SIGTERM."""
    if jobs is None:
        jobs = os.cpu_count() or 1
    if jobs < 1:
        raise HelicosimError(f"--jobs {jobs}: needs at least 1 process")
    if jobs <= 1 or len(entries) == 1:
        results = []
        try:
            for e in entries:
                results.append(run_entry(e, out))
                if progress:
                    progress(results[-1])
                if results[-1]["status"] == "interrupted":
                    raise Interrupted(results)
        except KeyboardInterrupt:  # between two runs
            raise Interrupted(results) from None
        return results
    by_id: dict[str, dict] = {}

    def done(r: dict) -> None:
        by_id[r["id"]] = r
        if progress:
            progress(r)
        if r["status"] == "interrupted":
            raise KeyboardInterrupt

    preload = ("pyarrow.parquet",) if any(e.checks or e.accept or e.diff for e in entries) else ()
    restore = lifeline.sigterm_as_interrupt()
    try:
        pool.run_pool(_entry_job, [(e, out) for e in entries], min(jobs, len(entries)), done, preload=preload)
    except pool.PoolInterrupted as exc:
        for r in exc.results:
            by_id[r["id"]] = r
        order = {e.id: i for i, e in enumerate(entries)}
        raise Interrupted(sorted(by_id.values(), key=lambda r: order[r["id"]])) from None
    finally:
        restore()
    return [by_id[e.id] for e in entries]


def format_table(results: list[dict], table: dict[str, str]) -> str:
    """One row per entry: PASS/FAIL and the ``table`` metrics; then every failure."""
    width = max([len("entry")] + [len(r["id"]) for r in results])
    widths = [max(10, len(h)) for h in table]
    lines = [f"{'entry':<{width}}  {'result':<6}  " + "  ".join(f"{h:>{w}}" for h, w in zip(table, widths))]
    for r in results:
        m = r["metrics"]
        vals = "  ".join(
            f"{m[c]:>{w}.4f}" if isinstance(m.get(c), (int, float)) else f"{'-':>{w}}"
            for c, w in zip(table.values(), widths)
        )
        lines.append(f"{r['id']:<{width}}  {'PASS' if not r['failures'] else 'FAIL':<6}  {vals}")
    for r in results:
        for f in r["failures"]:
            lines.append(f"FAIL {r['id']}: {f}")
    for r in results:
        for w in r.get("warnings", []):
            lines.append(f"WARN {r['id']}: {w}")
    return "\n".join(lines)


def select(
    man: Manifest, only: list[str] | None, accept: list[str] | None, option: str = "--accept"
) -> list[Entry]:
    """The entries to run (``only``: these ids; default all), those named in ``accept``
    (an empty list: every entry run) marked to be stored as baselines."""
    known = [e.id for e in man.entries]
    for ids, opt in ((only, "--only"), (accept, option)):
        bad = [i for i in ids or [] if i not in known]
        if bad:
            raise HelicosimError(
                f"{opt} {' '.join(bad)}: no such entr{'y' if len(bad) == 1 else 'ies'} in {man.path} "
                f"(entries: {', '.join(known)})"
            )
    entries = [e for e in man.entries if not only or e.id in only]
    left_out = [i for i in accept or [] if only and i not in only]
    if left_out:
        raise HelicosimError(f"{option} {' '.join(left_out)}: not among the entries --only runs")
    if accept is not None:
        entries = [dataclasses.replace(e, accept=not accept or e.id in accept) for e in entries]
    return entries


def override(entries: list[Entry], set_values: list[str] | None) -> list[Entry]:
    """``component.variable=value`` start values for every entry (over the entry's own ``set``)."""
    if not set_values:
        return entries
    extra = {}
    for text in set_values:
        parse_assignment(text)  # a clear error for a malformed one
        k, v = text.split("=", 1)
        extra[k.strip()] = v.strip()
    return [dataclasses.replace(e, set={**e.set, **extra}) for e in entries]


def check_set_values(entries: list[Entry], set_values: list[str] | None) -> None:
    """``--set`` values against the system of every entry they go to, before the entries'
    own checks: an error in one names ``--set`` (merged into each entry's ``set``, the
    entry's check would name the first entry). A system whose check fails is left to it."""
    if not set_values:
        return
    values = parse_assignments(set_values)
    seen: set[Path] = set()
    for e in entries:
        if e.system in seen:
            continue
        seen.add(e.system)
        system = load_system(e.system)
        rep = check(system)
        problems = [] if rep.problems else start_value_problems(rep.plan, system, values, "--set")
        if problems:
            where = f" (system {system.path})" if len({x.system for x in entries}) > 1 else ""
            raise HelicosimError("; ".join(problems) + where)


def check_units(entries: list[Entry]) -> None:
    """Every criterion's ``unit`` is a unit of its signal (from the FMUs' model descriptions),
    found before anything runs; systems whose FMUs are missing are left to the run's check."""
    tables: dict[Path, criteria.UnitTable] = {}
    for e in entries:
        if not any(c.unit for c in criteria.leaves(e.checks)):
            continue
        if e.system not in tables:
            if not all(c.fmu.is_file() for c in load_system(e.system).components.values()):
                continue
            tables[e.system] = criteria.UnitTable(e.system)
        criteria.check_units(e.checks, tables[e.system], f"entry {e.id}")


def check_entries(man: Manifest, entries: list[Entry]) -> None:
    """What every entry's run needs, found before the first one starts (each error names
    the manifest and the entry): the checks a run makes before it simulates (system and
    scenario files, start values, the span), its metric window inside the run (as a
    sweep's), bounds and criteria on metrics the system computes, criteria and ``record``
    on signals the run records, ``baseline_interval`` a multiple of the step."""
    names: dict[Path, set[str] | None] = {}
    for e in entries:
        where = f"{man.path}: {e.key or 'entry ' + e.id}"
        try:
            prep = prepare(
                e.system,
                e.source,
                choices=application().choices(e.controller),
                params=e.params,
                set_values=_overrides(e),
                stop_time=e.stop_time,
                window=e.window,
            )
        except ContractError as exc:
            raise SystemFileError(f"{where}: {'; '.join(exc.problems)}") from None
        except HelicosimError as exc:
            raise SystemFileError(f"{where}: {exc}") from None
        if e.system not in names:
            names[e.system] = metric_names(prep.system, prep.plan, windowed=False)
        known = names[e.system]
        if known is not None:
            check_bounds(known, where, e.max, e.min)
        columns = run_columns(prep.system, prep.plan, prep.scenario.columns if prep.scenario else [])
        _check_signals(where, e, columns, known)
        if e.baseline_interval is not None:
            _thinning(e, prep.system.step, f"{where}.baseline_interval")


def _check_signals(where: str, e: Entry, columns: list[str], metrics: set[str] | None) -> None:
    """The criteria's signals and the ``record`` list are columns of the run's record; a
    criterion of kind ``metric`` names a metric the system computes."""
    recorded = set(columns)
    for c in criteria.leaves(e.checks):
        if c.kind == "metric":
            if metrics is not None and c.signal not in metrics:
                raise SystemFileError(
                    f"{where}.check: {c.name}: the system computes no metric {c.signal!r} "
                    f"(metrics: {', '.join(sorted(metrics))})"
                )
        elif c.signal not in recorded:
            raise SystemFileError(
                f"{where}.check: {c.name}: the run records no signal {c.signal!r} "
                f"(signals: {', '.join(columns[1:])})"
            )
    for signal in e.record:
        if signal not in recorded:
            raise SystemFileError(
                f"{where}.record: the run records no signal {signal!r} (signals: {', '.join(columns[1:])})"
            )


def check_ids(
    man: Manifest, entries: list[Entry], out: Path | None, junit: Path | None, html: Path | None
) -> None:
    """No entry's folder takes the name of a file or folder the suite itself writes at the
    top of ``out``: ``suite.json``, the JUnit file, the dashboard (its pages, when it is
    ``out`` itself), the baseline folder."""
    if out is None:
        return
    top = out.resolve()
    taken = {"suite.json": "the suite's summary"}
    for path, what in ((junit, "the JUnit file (--junit)"), (html, "the dashboard (--html)"),
                       (man.baselines, "the baseline folder")):  # fmt: skip
        if path is not None and Path(path).resolve().parent == top:
            taken[Path(path).name] = what
    if html is not None and Path(html).resolve() == top:
        taken["index.html"] = "the dashboard's index (--html)"
        taken.update({f"{e.id}.html": f"the dashboard's page of {e.id} (--html)" for e in entries})
    for e in entries:
        if e.id in taken:
            raise SystemFileError(
                f"{man.path}: {e.key or 'entry ' + e.id}.id = {e.id!r}: --out {out} holds {taken[e.id]} "
                "under that name; give the entry another id"
            )
        if html is not None and e.id == "index":  # its page would be the dashboard's index
            raise SystemFileError(
                f"{man.path}: {e.key or 'entry ' + e.id}.id = 'index': the dashboard (--html {html}) "
                "writes its index as index.html; give the entry another id"
            )
    _check_junit_place(entries, top, junit, html)


def _check_junit_place(entries: list[Entry], top: Path, junit: Path | None, html: Path | None) -> None:
    """The JUnit file is none of the files the suite writes itself: not in an entry's run
    folder, not one of the dashboard's pages."""
    if junit is None:
        return
    target = Path(junit).resolve()
    for e in entries:
        if target.is_relative_to(top / e.id):
            raise HelicosimError(f"--junit {junit}: inside the run folder of entry {e.id!r} (--out {top})")
    if html is not None and target.parent == Path(html).resolve():
        pages = {"index.html", *(f"{e.id}.html" for e in entries)}
        if target.name in pages:
            raise HelicosimError(
                f"--junit {junit}: the dashboard (--html {html}) writes its page {target.name} there"
            )


def check_targets(out: Path | None, junit: Path | None, html: Path | None) -> Path | None:
    """``--junit`` a file that can be written (not a folder, not --out's ``suite.json``),
    ``--html`` a folder (not a file) in --out; returns the JUnit file as an absolute path."""
    if html is not None and out is None:
        raise HelicosimError("--html needs the runs' records: give --out")
    if junit is None:
        return None
    target = export_target(junit, force=True, what="--junit", example="suite.xml")
    if out is not None and target.resolve() in (out.resolve(), out.resolve() / "suite.json"):
        raise HelicosimError(f"--junit {junit}: the suite writes its results there (--out {out})")
    check_writable(target, "--junit")
    return target


@holds_out_lock  # one suite at a time writes into a folder
def run_suite(
    manifest: str | Path | None = None,
    jobs: int | None = None,
    out: Path | None = Path("out/suite"),
    fmus: str | None = None,
    accept: list[str] | None = None,
    diff: bool = False,
    junit: Path | None = None,
    html: Path | None = None,
    baselines: Path | None = None,
    set_values: list[str] | None = None,
    only: list[str] | None = None,
) -> int:
    """Run a suite manifest; ``fmus`` (python | native | fmi3) runs the entries on the
    shipped system with that FMU variant instead. ``accept``: store the runs of these
    entries (an empty list: of all) as their baselines; ``diff``: list what each run changes
    against its baseline; ``junit``: write JUnit XML there; ``html``: the dashboard into
    that folder (needs ``out``); ``baselines``: another baseline folder than the
    manifest's; ``set_values``: start values for every entry; ``only``: run these entries."""
    check_jobs(jobs)
    junit = check_targets(out, junit, html)
    if out is not None:
        outputs.check_not_another_commands(Path(out), "suite.json")
    man = load_manifest(manifest, fmus)
    if baselines is not None:
        man.baselines = Path(baselines).resolve()
        man.entries = [dataclasses.replace(e, baselines=man.baselines) for e in man.entries]
    entries = override(select(man, only, accept), set_values)
    check_set_values(entries, set_values)
    if diff:
        entries = [dataclasses.replace(e, diff=True) for e in entries]
    check_units(entries)
    check_ids(man, entries, out, junit, html)
    check_entries(man, entries)
    # the dashboard's folder is written under a lock as --out is (it is --out's, if the same)
    lock: contextlib.AbstractContextManager = contextlib.nullcontext()
    if html is not None and out is not None and Path(html).resolve() != out.resolve():
        lock = FolderLock(Path(html), "--html")
    with lock:
        return _run_checked(man, entries, out, jobs, accept, junit, html)


def _run_checked(
    man: Manifest,
    entries: list[Entry],
    out: Path | None,
    jobs: int | None,
    accept: list[str] | None,
    junit: Path | None,
    html: Path | None,
) -> int:
    """Run the checked entries, print the table, write suite.json and the reports."""
    print(f"running {len(entries)} suite entries on {jobs or os.cpu_count()} process(es)...", file=sys.stderr)
    interrupted = False
    restore = lifeline.sigterm_as_interrupt()  # between runs too (a run catches signals itself)
    try:
        results = run_entries(
            entries,
            out,
            jobs,
            progress=lambda r: print(
                f"  {'done' if not r['failures'] else 'FAIL'} {r['id']}", file=sys.stderr
            ),
        )
    except Interrupted as exc:
        results, interrupted = exc.results, True
    finally:
        restore()
    # Ctrl-C or SIGTERM now (a second one, after the runs stopped) waits for suite.json and
    # the reports: they are written whole, then the suite ends as interrupted
    with lifeline.Finishing() as finishing:
        for r in results:
            if r.get("diff") is not None:
                print(f"changes of {r['id']} against its baseline:")
                print("\n".join(f"  {line}" for line in r["diff"]))
        if results:
            print(format_table(results, man.table))
        signals = {e.id: e.baseline_signals for e in entries}
        for r in results:
            if r.get("accepted"):
                print(f"accepted {r['id']} as its baseline in {man.baselines / r['id']}")
            elif accept is not None and (not accept or r["id"] in accept) and not signals.get(r["id"]):
                print(f"nothing to accept for {r['id']}: it has no check and no record signals")
        if out is not None:
            out.mkdir(parents=True, exist_ok=True)
            (out / "suite.json").write_text(strict_json({"interrupted": interrupted, "entries": results}))
            print(f"results in {out}")
        if junit is not None:
            export(junit, lambda tmp: write_junit(results, tmp, man.path.stem), "--junit")
            print(f"JUnit XML in {junit}")
        if html is not None and results:
            print(f"dashboard in {write_dashboard(results, entries, man, Path(html))}")
    interrupted = interrupted or finishing.interrupted
    if interrupted:
        print(
            f"helicosim: suite interrupted by {lifeline.signal_name()}: {len(results)} of "
            f"{len(entries)} entries recorded" + (f" in {out / 'suite.json'}" if out else ""),
            file=sys.stderr,
        )
        return lifeline.exit_code()
    return 1 if any(r["failures"] for r in results) else 0
