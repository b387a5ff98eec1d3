"""Scenario suites: run the entries of a manifest and check their criteria.

A manifest (TOML, e.g. the shipped ``helicosim/scenarios/suite.toml``) lists entries: a
scenario (``scenario`` = a shipped scenario's name, or ``csv`` = a path relative to the
manifest), a system, a controller choice, a parameter set, a metric window, start-value
overrides and bounds (``max`` / ``min``) on metrics; ``[defaults]`` apply to every entry,
``[table]`` names the metrics the summary table shows (default: those the criteria bound).
:func:`run_suite` runs the entries in parallel processes, prints one table, writes every
run's results under ``out/<id>/`` and returns 1 if any criterion fails, naming which and by
how much.
"""

from __future__ import annotations

import math
import multiprocessing
import os
import signal
import sys
import threading
from concurrent.futures import ProcessPoolExecutor, as_completed, wait
from dataclasses import dataclass, field
from multiprocessing import get_context
from pathlib import Path

from helicosim.paths import default_system, package_dir

from . import lifeline
from .api import parse_assignment, run, strict_json
from .errors import HelicosimError, SystemFileError
from .pathrule import check_name, holds_out_lock, inside
from .system import read_toml

_ENTRY_KEYS = {
    "id",
    "scenario",
    "csv",
    "system",
    "controller",
    "params",
    "window",
    "set",
    "max",
    "min",
    "stop_time",
}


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

    @property
    def source(self) -> str | Path:
        """What :func:`helicosim.harness.run` takes: the CSV path or the shipped name."""
        return self.csv if self.csv is not None else self.scenario


@dataclass
class Manifest:
    path: Path
    entries: list[Entry]
    table: dict[str, str]  # column heading -> metric name


def _bounds(path: Path, i: int, key: str, value) -> dict[str, float]:
    if not isinstance(value, dict) or not all(
        isinstance(v, (int, float)) and not isinstance(v, bool) for v in value.values()
    ):
        raise SystemFileError(f"{path}: entry[{i}].{key} must be a table metric = number")
    return {k: float(v) for k, v in value.items()}


def load_manifest(path: str | Path | None = None, fmus: str | None = None) -> Manifest:
    path = Path(path or default_manifest())
    doc = read_toml(path, "suite manifest")
    unknown_top = sorted(set(doc) - {"defaults", "entry", "table"})
    if unknown_top:
        raise SystemFileError(
            f"{path}: unknown key(s) {', '.join(unknown_top)} (known: defaults, entry, table)"
        )
    defaults = doc.get("defaults", {})
    entries, seen = [], set()
    for i, raw in enumerate(doc.get("entry", [])):
        merged = {**defaults, **raw}
        merged["max"] = {**defaults.get("max", {}), **raw.get("max", {})}
        merged["min"] = {**defaults.get("min", {}), **raw.get("min", {})}
        unknown = sorted(set(merged) - _ENTRY_KEYS)
        if unknown:
            raise SystemFileError(f"{path}: entry[{i}]: unknown key(s) {', '.join(unknown)}")
        if "id" not in merged:
            raise SystemFileError(f"{path}: entry[{i}]: missing 'id'")
        if ("scenario" in merged) == ("csv" in merged):
            raise SystemFileError(
                f"{path}: entry[{i}]: give either 'scenario' (a shipped scenario's name) or 'csv' (a path)"
            )
        check_name(merged["id"], f"{path}: entry[{i}].id")  # it names the entry's folder
        if merged["id"] in seen:
            raise SystemFileError(f"{path}: entry[{i}]: id {merged['id']!r} appears twice")
        seen.add(merged["id"])
        csv = (path.parent / merged["csv"]).resolve() if "csv" in merged else None
        system = (path.parent / merged["system"]).resolve() if "system" in merged else default_system()
        if fmus is not None and system == default_system().resolve():
            system = default_system(fmus)  # the shipped loop on the chosen FMU variant
        window = merged.get("window")
        if window is not None and (not isinstance(window, list) or len(window) != 2):
            raise SystemFileError(f"{path}: entry[{i}].window must be [T0, T1] in seconds")
        entries.append(
            Entry(
                id=merged["id"],
                scenario=merged.get("scenario") or csv.stem,
                system=system,
                csv=csv,
                controller=merged.get("controller"),
                params=merged.get("params"),
                window=tuple(float(x) for x in window) if window is not None else None,
                set=dict(merged.get("set", {})),
                max=_bounds(path, i, "max", merged["max"]),
                min=_bounds(path, i, "min", merged["min"]),
                stop_time=merged.get("stop_time"),
            )
        )
    if not entries:
        raise SystemFileError(f"{path}: no [[entry]] tables")
    table = doc.get("table", {}).get("columns") if isinstance(doc.get("table"), dict) else None
    if table is None:
        names = dict.fromkeys(m for e in entries for m in (*e.max, *e.min))
        table = {m: m for m in names}
    elif not isinstance(table, dict) or not all(isinstance(v, str) for v in table.values()):
        raise SystemFileError(f'{path}: table.columns must be a table heading = "metric name"')
    return Manifest(path=path, entries=entries, table=dict(table))


def evaluate(entry: Entry, metrics: dict) -> list[str]:
    """Failed criteria of an entry, each naming the metric, bound and excess."""
    failures = []
    for name, bound in entry.max.items():
        value = metrics.get(name, "missing")
        if value is None:
            value = math.inf
        if not isinstance(value, (int, float)):
            failures.append(f"{name}: metric missing")
        elif not value <= bound:
            failures.append(f"{name} = {value:.4g} > {bound:g} (by {value - bound:.3g})")
    for name, bound in entry.min.items():
        value = metrics.get(name)
        if not isinstance(value, (int, float)):
            failures.append(f"{name}: metric missing")
        elif not value >= bound:
            failures.append(f"{name} = {value:.4g} < {bound:g} (by {bound - value:.3g})")
    return failures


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
        overrides = dict(parse_assignment(f"{k}={v}") for k, v in entry.set.items())
        # a suite owns its output folder: each entry's folder is replaced (atomically)
        res = run(
            entry.source,
            system=entry.system,
            controller=entry.controller,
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
            "out": None,
        }
    failures = evaluate(entry, res.metrics)
    if res.status != "complete":
        failures.insert(0, f"run {res.status}: {res.message}")
    return {
        **base,
        "status": res.status,
        "message": res.message,
        "metrics": res.metrics,
        "failures": failures,
        "out": str(res.out) if res.out else None,
    }


_STOP = None  # in a worker: the parent's "stop" event


def _run_entry_job(args):
    if _STOP is not None and _STOP.is_set():
        return None  # the suite was interrupted before this entry started
    return run_entry(*args)


def _worker_init(stop):
    # workers leave Ctrl-C to the parent between runs (a run catches it itself, see
    # master._catch_signals); the parent forwards it to the runs in flight
    global _STOP
    from . import master

    _STOP = master.EXTERNAL_STOP = stop
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    parent = multiprocessing.parent_process()
    lifeline.die_with_parent(parent.pid if parent is not None else None)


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
    ctx = get_context("spawn")
    stop = ctx.Event()
    pool = ProcessPoolExecutor(
        max_workers=min(jobs, len(entries)), mp_context=ctx, initializer=_worker_init, initargs=(stop,)
    )
    restore = _sigterm_as_interrupt()
    finished = False
    try:
        futures = {pool.submit(_run_entry_job, (e, out)): e.id for e in entries}
        for fut in as_completed(futures):
            r = fut.result()
            by_id[r["id"]] = r
            if progress:
                progress(r)
            if r["status"] == "interrupted":
                raise KeyboardInterrupt
        finished = True
    except KeyboardInterrupt:
        stop.set()
        raise Interrupted(_stop(pool, futures, by_id)) from None
    finally:
        restore()
        # done: wait for the idle workers to exit (one still starting up would otherwise
        # find the pool's semaphores gone with its parent and print a traceback)
        pool.shutdown(wait=finished, cancel_futures=True)
    return [by_id[e.id] for e in entries]


def _stop(pool: ProcessPoolExecutor, futures: dict, by_id: dict) -> list[dict]:
    """Cancel what has not started; the runs in flight see the stop event within 64 steps
    and keep their partial records. Wait for them at most 1 s; a worker still busy then
    (stuck in an FMU) is ended."""
    for fut in futures:
        fut.cancel()
    workers = list(getattr(pool, "_processes", {}).values())  # no public handle on the workers
    pending = [f for f in futures if not f.cancelled()]
    done, not_done = wait(pending, timeout=1.0)
    for fut in done:
        try:
            r = fut.result()
        except Exception:  # noqa: BLE001 - a worker that died has no result to keep
            continue
        if r is not None:
            by_id[r["id"]] = r
    if not_done:
        for proc in workers:
            if proc.is_alive():
                proc.kill()
    order = {fid: i for i, fid in enumerate(futures.values())}
    return sorted(by_id.values(), key=lambda r: order[r["id"]])


def _sigterm_as_interrupt():
    """SIGTERM stops a suite as Ctrl-C does (main thread only); returns the restorer."""
    if threading.current_thread() is not threading.main_thread():
        return lambda: None
    previous = signal.getsignal(signal.SIGTERM)

    def handler(signum, frame):
        lifeline.note(signum)
        raise KeyboardInterrupt

    signal.signal(signal.SIGTERM, handler)
    return lambda: signal.signal(signal.SIGTERM, previous)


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
    return "\n".join(lines)


@holds_out_lock  # one suite at a time writes into a folder
def run_suite(
    manifest: str | Path | None = None,
    jobs: int | None = None,
    out: Path | None = Path("out/suite"),
    fmus: str | None = None,
) -> int:
    """Run a suite manifest; ``fmus`` (python | native | fmi3) runs the entries on the
    shipped system with that FMU variant instead."""
    from .sweep_checks import check_jobs

    check_jobs(jobs)
    man = load_manifest(manifest, fmus)
    entries = man.entries
    print(f"running {len(entries)} suite entries on {jobs or os.cpu_count()} process(es)...", file=sys.stderr)
    interrupted = False
    restore = _sigterm_as_interrupt()  # between runs too (a run catches signals itself)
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
    if results:
        print(format_table(results, man.table))
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
        (out / "suite.json").write_text(strict_json({"interrupted": interrupted, "entries": results}))
        print(f"results in {out}")
    if interrupted:
        print(
            f"helicosim: suite interrupted by {lifeline.signal_name()}: {len(results)} of "
            f"{len(entries)} entries recorded" + (f" in {out / 'suite.json'}" if out else ""),
            file=sys.stderr,
        )
        return lifeline.exit_code()
    return 1 if any(r["failures"] for r in results) else 0
