"""Scenario suites: run the entries of a manifest and check their criteria.

A manifest (TOML, see ``scenarios/suite.toml``) lists entries: scenario CSV, system,
controller, parameter set, metric window, start-value overrides and bounds (``max`` /
``min``) on metrics. :func:`run_suite` runs the entries in parallel processes, prints one
table, writes every run's results under ``out/<id>/`` and returns 1 if any criterion
fails, naming which and by how much.
"""

from __future__ import annotations

import math
import os
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from multiprocessing import get_context
from pathlib import Path

from .errors import HelicosimError, SystemFileError
from .system import read_toml

ROOT = Path(__file__).resolve().parent.parent
DEFAULT_MANIFEST = ROOT / "scenarios" / "suite.toml"
_ENTRY_KEYS = {"id", "csv", "system", "controller", "params", "window", "set", "max", "min", "stop_time"}


@dataclass
class Entry:
    id: str
    csv: Path
    system: Path
    controller: str | None = None
    params: str | None = None
    window: tuple[float, float] | None = None
    set: dict = field(default_factory=dict)
    max: dict = field(default_factory=dict)
    min: dict = field(default_factory=dict)
    stop_time: float | None = None


def load_manifest(path: str | Path | None = None) -> list[Entry]:
    path = Path(path or DEFAULT_MANIFEST)
    doc = read_toml(path, "suite manifest")
    defaults = doc.get("defaults", {})
    entries, seen = [], set()
    for i, raw in enumerate(doc.get("entry", [])):
        merged = {**defaults, **raw}
        merged["max"] = {**defaults.get("max", {}), **raw.get("max", {})}
        merged["min"] = {**defaults.get("min", {}), **raw.get("min", {})}
        unknown = sorted(set(merged) - _ENTRY_KEYS)
        if unknown:
            raise SystemFileError(f"{path}: entry[{i}]: unknown key(s) {', '.join(unknown)}")
        for key in ("id", "csv", "system"):
            if key not in merged:
                raise SystemFileError(f"{path}: entry[{i}]: missing '{key}'")
        if merged["id"] in seen:
            raise SystemFileError(f"{path}: entry[{i}]: id {merged['id']!r} appears twice")
        seen.add(merged["id"])
        entries.append(Entry(id=merged["id"], csv=(path.parent / merged["csv"]).resolve(),
                             system=(path.parent / merged["system"]).resolve(),
                             controller=merged.get("controller"), params=merged.get("params"),
                             window=tuple(merged["window"]) if "window" in merged else None,
                             set=dict(merged.get("set", {})), max=merged["max"], min=merged["min"],
                             stop_time=merged.get("stop_time")))
    if not entries:
        raise SystemFileError(f"{path}: no [[entry]] tables")
    return entries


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


def run_entry(entry: Entry, out: Path | None) -> dict:
    """Run one entry in this process; returns a JSON-ready summary."""
    from .api import parse_assignment, run
    overrides = dict(parse_assignment(f"{k}={v}") for k, v in entry.set.items())
    try:
        res = run(entry.csv, system=entry.system, controller=entry.controller, params=entry.params,
                  set_values=overrides, out=(out / entry.id) if out else None,
                  stop_time=entry.stop_time, window=entry.window, raise_on_failure=False)
    except HelicosimError as exc:
        return {"id": entry.id, "status": "error", "message": str(exc), "metrics": {},
                "failures": [f"run not started: {exc}"]}
    failures = evaluate(entry, res.metrics)
    if res.status != "complete":
        failures.insert(0, f"run {res.status}: {res.message}")
    return {"id": entry.id, "status": res.status, "message": res.message, "metrics": res.metrics,
            "failures": failures, "out": str(res.out) if res.out else None}


def _run_entry_job(args):
    return run_entry(*args)


def run_entries(entries: list[Entry], out: Path | None, jobs: int | None = None,
                progress=None) -> list[dict]:
    jobs = jobs or os.cpu_count() or 1
    if jobs <= 1 or len(entries) == 1:
        results = []
        for e in entries:
            results.append(run_entry(e, out))
            if progress:
                progress(results[-1])
        return results
    by_id = {}
    with ProcessPoolExecutor(max_workers=min(jobs, len(entries)), mp_context=get_context("spawn")) as pool:
        futures = {pool.submit(_run_entry_job, (e, out)): e.id for e in entries}
        from concurrent.futures import as_completed
        for fut in as_completed(futures):
            r = fut.result()
            by_id[r["id"]] = r
            if progress:
                progress(r)
    return [by_id[e.id] for e in entries]


def format_table(results: list[dict]) -> str:
    cols = ("mean_abs_e_eps_deg", "mean_abs_e_theta_deg", "mean_abs_e_psi_deg",
            "max_abs_e_psi_deg", "std_Vf", "saturation_time_s")
    short = ("|e_eps|", "|e_theta|", "|e_psi|", "max|e_psi|", "std Vf", "sat [s]")
    width = max(len(r["id"]) for r in results)
    lines = [f"{'entry':<{width}}  {'result':<6}  " + "  ".join(f"{s:>10}" for s in short)]
    for r in results:
        m = r["metrics"]
        vals = "  ".join(f"{m[c]:>10.4f}" if isinstance(m.get(c), (int, float)) else f"{'-':>10}" for c in cols)
        lines.append(f"{r['id']:<{width}}  {'PASS' if not r['failures'] else 'FAIL':<6}  {vals}")
    for r in results:
        for f in r["failures"]:
            lines.append(f"FAIL {r['id']}: {f}")
    return "\n".join(lines)


def run_suite(manifest: str | Path | None = None, jobs: int | None = None,
              out: Path | None = Path("out/suite")) -> int:
    import json
    import sys
    entries = load_manifest(manifest)
    print(f"running {len(entries)} suite entries on {jobs or os.cpu_count()} process(es)...", file=sys.stderr)
    results = run_entries(entries, out, jobs,
                          progress=lambda r: print(f"  {'done' if not r['failures'] else 'FAIL'} {r['id']}",
                                                   file=sys.stderr))
    print(format_table(results))
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
        (out / "suite.json").write_text(json.dumps(results, indent=2, default=str) + "\n")
        print(f"results in {out}")
    return 1 if any(r["failures"] for r in results) else 0
