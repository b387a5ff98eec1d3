"""What a sweep specification must satisfy before its first sample runs, and what a resume
must find unchanged.

- every varied start value names a parameter or an input that nothing drives (a connection
  or a column of the sweep's scenarios would overwrite it at every step), and every value its
  distribution can draw lies in the variable's declared range (a normal distribution on a
  variable with a declared minimum or maximum needs its truncation ``min``/``max`` inside);
- each controller is listed once;
- every scaled column is a column of every scenario of the sweep;
- every metric a criterion bounds is one the system computes;
- ``choice`` lists values of one kind; samples, runs and processes stay under stated limits;
- a resumed sweep was made from the same bytes: the FMUs, the scenario CSVs and every
  start value of every run (parameter sets included), by SHA-256.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import re

import numpy as np

from helicosim.errors import HelicosimError, SystemFileError
from helicosim.harness.api import resolve_scenario
from helicosim.harness.engine.metrics import compute_metrics
from helicosim.harness.engine.scenario import read_scenario
from helicosim.harness.fmi.types import INT_RANGES, INTEGER_RANGES, integer_problem
from helicosim.harness.system import contract
from helicosim.harness.system.contract import declared_range
from helicosim.harness.system.load import load_system
from helicosim.pathrule import check_name

#: the most samples a sweep may draw, and runs (samples x scenarios x controllers) it may record
MAX_SAMPLES = 100_000
MAX_RUNS = 200_000
#: the most local processes (or LocalCluster workers) per CPU
MAX_JOBS_PER_CPU = 4


def max_jobs() -> int:
    return MAX_JOBS_PER_CPU * (os.cpu_count() or 1)


def check_jobs(jobs: int | None) -> None:
    """``--jobs``: at least 1, at most :func:`max_jobs` (more would only compete for the CPUs)."""
    if jobs is None:
        return
    if jobs < 1:
        raise HelicosimError(f"--jobs {jobs}: needs at least 1 process")
    if jobs > max_jobs():
        raise HelicosimError(
            f"--jobs {jobs}: more than {max_jobs()} processes ({MAX_JOBS_PER_CPU} per CPU of "
            f"the {os.cpu_count()} here) would only compete for the CPUs"
        )


def check_choice(path, key: str, values: list) -> None:
    """A choice lists numbers only, Booleans only, or strings only."""

    def kind(x):
        if isinstance(x, bool):
            return "Boolean"
        if isinstance(x, (int, float)):
            return "number"
        if isinstance(x, str):
            return "string"
        return type(x).__name__

    kinds = sorted({kind(x) for x in values})
    if len(kinds) > 1 or kinds[0] not in ("Boolean", "number", "string"):
        raise SystemFileError(
            f"{path}: {key}: choice = {values!r} mixes {' and '.join(kinds)} values: give values of one type"
        )


def check_scenario_names(path, scenarios: list[str]) -> None:
    """A run's record is named after its scenario's file name without the folder and
    suffix: two scenarios of one name would share records."""
    seen: dict[str, str] = {}
    for s in scenarios:
        name = os.path.splitext(os.path.basename(s))[0]
        if name in seen:
            other = seen[name]
            what = "twice" if other == s else f"and {other!r}: two scenarios of the name {name!r}"
            raise SystemFileError(
                f"{path}: scenarios: {s!r} {what}; a sweep's records are named after their scenario: "
                "give each scenario file a name of its own"
            )
        seen[name] = s


def check_counts(path, samples: int, runs: int) -> None:
    if samples > MAX_SAMPLES:
        raise SystemFileError(f"{path}: samples = {samples}: more than the {MAX_SAMPLES} a sweep may draw")
    if runs > MAX_RUNS:
        raise SystemFileError(
            f"{path}: {runs} runs (samples x scenarios x controllers): more than the {MAX_RUNS} "
            "a sweep may record"
        )


def check_controller_names(path, controllers: list) -> None:
    """A sweep's records and its paired tables are keyed by controller: each one once."""
    seen = []
    for c in controllers:
        if c in seen:
            raise SystemFileError(
                f"{path}: controllers: {c!r} twice; a sweep's records are named after their controller: "
                "list each controller once"
            )
        seen.append(c)


def scenario_columns(system, plan, scenarios) -> dict[str, list[str]]:
    """{scenario (as the specification names it): its columns}."""
    return {
        s: read_scenario(
            resolve_scenario(s), system.required_columns, system.optional_columns, types=plan.scenario_types
        ).columns
        for s in dict.fromkeys(scenarios)
    }


def driven_inputs(plan, columns: dict[str, list[str]]) -> dict[tuple[str, str], str]:
    """{(component, input): what drives it} in runs of scenarios of ``columns``: a
    connection, or a column any of those scenarios has."""
    return contract.driven_inputs(plan, {c for cols in columns.values() for c in cols})


def _variable(plan, target: tuple[str, str]):
    comp, var = target
    md = plan.descriptions.get(comp)
    return next((x for x in md.modelVariables if x.name == var), None) if md is not None else None


def check_start_target(key: str, plan, target: tuple[str, str], driven: dict) -> None:
    """A start value set at ``key`` names a variable that takes it: one of its component,
    a parameter or an input, and no input a connection or a scenario column drives (it
    would overwrite the value at every step)."""
    comp, var = target
    if comp not in plan.descriptions:
        raise SystemFileError(f"{key}: no component {comp!r} (components: {', '.join(plan.descriptions)})")
    x = _variable(plan, target)
    if x is None:
        raise SystemFileError(f"{key}: no variable {var!r} in component {comp!r}")
    if x.causality not in ("parameter", "input"):
        article = "an" if x.causality[:1] in "aeiou" else "a"
        raise SystemFileError(
            f"{key}: {comp}.{var} is {article} {x.causality}; only parameters and inputs take start values"
        )
    if target in driven:
        raise SystemFileError(
            f"{key}: {comp}.{var} is driven by {driven[target]}, which overwrites its start value at every step"
        )


def outside_declared_range(plan, target: tuple[str, str], lo: float, hi: float) -> str | None:
    """Why values from ``lo`` to ``hi`` do not all lie in the declared range of the variable
    ``target`` (None if they do, or if it declares none)."""
    x = _variable(plan, target)
    if x is None or x.type not in ("Real", "Float64", "Float32", *INTEGER_RANGES, *INT_RANGES):
        return None
    dlo, dhi = declared_range(x)
    if dlo <= lo and hi <= dhi:
        return None
    unit = f" {x.unit}" if getattr(x, "unit", None) else ""
    return f"outside the declared range [{dlo:g}, {dhi:g}]{unit} of {target[0]}.{target[1]}"


def check_targets(spec, system, plan) -> None:
    """Varied start values and scaled columns that cannot work, before anything runs."""
    for ctrl in spec.controllers:  # they name the sweep's records
        if ctrl is not None:
            check_name(ctrl, f"{spec.path}: controllers: {ctrl!r}")
    columns = scenario_columns(system, plan, spec.scenarios)
    driven = driven_inputs(plan, columns)
    for v in spec.varied:
        key = f"{spec.path}: vary.{v.name}"
        if v.start is not None:
            check_start_target(key, plan, v.start, driven)
        for col in v.scale:
            missing = [s for s, cols in columns.items() if col not in cols]
            if missing:
                raise SystemFileError(
                    f"{key}: scale column {col!r} is not a column of the scenario {missing[0]} "
                    f"(columns: {', '.join(columns[missing[0]])})"
                )


def _support(v, base) -> tuple[float, float, str] | None:
    """(lowest, highest value a varied start value can draw, the distribution as written);
    None for a choice of values that are not numbers."""
    if v.dist == "uniform":
        return v.args[0], v.args[1], f"uniform = [{v.args[0]:g}, {v.args[1]:g}]"
    if v.dist == "relative":
        (r,) = v.args
        a, b = sorted((base * (1.0 - r), base * (1.0 + r)))
        return a, b, f"relative = {r:g} of the base value {base:g} (from {a:g} to {b:g})"
    if v.dist == "choice":
        numbers = [x for x in v.args if isinstance(x, (int, float)) and not isinstance(x, bool)]
        if len(numbers) != len(v.args):
            return None
        return min(numbers), max(numbers), f"choice = {list(v.args)!r}"
    mean, sd = v.args
    lo, hi = v.bounds
    cut = "" if v.bounds == (-math.inf, math.inf) else f" truncated to [{lo:g}, {hi:g}]"
    return lo, hi, f"normal = [{mean:g}, {sd:g}]{cut}"


def check_support(spec, plan, base: dict) -> None:
    """Every value a varied start value's distribution can draw lies in the variable's
    declared range, before the first sample runs. A normal distribution reaches every
    number: on a variable with a declared minimum or maximum it needs ``min``/``max`` (its
    truncation) inside that range."""
    for v in spec.varied:
        if v.start is None:
            continue
        support = _support(v, base.get(v.start))
        if support is None:
            continue
        lo, hi, written = support
        problem = outside_declared_range(plan, v.start, lo, hi)
        if problem is not None:
            hint = (
                "give min and max inside that range (the truncation)"
                if v.dist == "normal"
                else "narrow the distribution to values the variable takes"
            )
            raise SystemFileError(f"{spec.path}: vary.{v.name}: {written} reaches {problem}: {hint}")


def check_sampled(spec, plan, values: list[dict]) -> None:
    """Every drawn integer start value fits its variable's type (an Integer: 32 bits) and
    declared range, before the first sample runs (:func:`check_support` has held every
    distribution's values to the declared range already; this is the check of the values
    as rounded)."""
    for v in spec.varied:
        if v.start is None:
            continue
        comp, var = v.start
        x = next(x for x in plan.descriptions[comp].modelVariables if x.name == var)
        listed = [("lists", value) for value in v.args] if v.dist == "choice" else []
        integer = x.type in INTEGER_RANGES or x.type in INT_RANGES
        for what, value in [*listed, *((f"sample {k} draws", row[v.name]) for k, row in enumerate(values))]:
            number = isinstance(value, (int, float)) and not isinstance(value, bool)
            if integer and number:
                continue  # its range and roundness: below, worded for its type
            if not (contract.fits(x.type, value) and (not number or math.isfinite(value))):
                real = x.type in ("Real", "Float32", "Float64")
                raise SystemFileError(
                    f"{spec.path}: vary.{v.name}: {'choice ' if what == 'lists' else ''}{what} {value!r}, which is "
                    f"not a valid {'finite ' if real else ''}{x.type} value of {comp}.{var}: give values of its type"
                )
        if x.type not in INTEGER_RANGES and x.type not in INT_RANGES:
            continue
        lo = float(x.min) if x.min is not None else -math.inf
        hi = float(x.max) if x.max is not None else math.inf
        for k, row in enumerate(values):
            value = row[v.name]
            problem = integer_problem(x.type, value)
            if problem is None and not lo <= value <= hi:
                problem = (
                    f"lies outside the declared range [{x.min or '-inf'}, {x.max or 'inf'}] of {comp}.{var}"
                )
            if problem is not None:
                raise SystemFileError(
                    f"{spec.path}: vary.{v.name}: sample {k} draws {value!r}, which {problem}: "
                    "narrow the distribution to values the variable takes"
                )


def run_columns(system, plan, scenario_columns=None) -> list[str]:
    """The columns of a run's record (:func:`~..system.contract.record_columns`) with the
    scenario's columns ``scenario_columns`` (None: every column the system reads)."""
    if scenario_columns is None:
        scenario_columns = (*system.required_columns, *system.optional_columns)
    return contract.record_columns(plan, scenario_columns)


def metric_names(system, plan, windowed: bool = True) -> set[str] | None:
    """The metrics the system computes (from a record of zeros), with (``windowed``) a sweep
    window's own; None if that cannot be told."""
    columns = run_columns(system, plan)  # every column a run can have: every metric
    data = np.zeros((3, len(columns)))
    data[:, 0] = [0.0, system.step, 2 * system.step]
    try:
        with np.errstate(all="ignore"):
            m = compute_metrics(
                columns,
                data,
                system.metrics,
                plan.to_base,
                (0.0, 2 * system.step),
                system.step,
                plan.error_factor,
            )
    except Exception:  # noqa: BLE001 - a metric that cannot be computed on zeros: no check
        return None
    names = set(m) - {"window", "samples", "note"}
    if windowed:  # a sweep window's own metric (harness.sweep.window_metrics)
        names |= {f"settling_in_window_{e.name}_s" for e in system.metrics.errors}
    return names


def check_bounds(names: set[str], where: str, maxima: dict, minima: dict) -> None:
    """Every metric ``maxima`` and ``minima`` bound is one of ``names``; ``where`` names the
    file and the table (``FILE: criteria``)."""
    for kind, table in (("max", maxima), ("min", minima)):
        for metric in table:
            if metric not in names:
                raise SystemFileError(
                    f"{where}.{kind}.{metric}: the system computes no metric "
                    f"{metric!r} (metrics: {', '.join(sorted(names))})"
                )


def check_criteria(spec, system, plan) -> None:
    """Every criterion of every window bounds a metric the system computes."""
    names = metric_names(system, plan)
    if names is None:
        return
    windows = getattr(spec, "windows", None) or [spec]
    for w in windows:
        where = f"windows.{w.name}" if hasattr(w, "span") and w.name != "window" else "criteria"
        check_bounds(names, f"{spec.path}: {where}", w.max, w.min)
    # the summary's metrics: [report] metrics, worst and compare
    reported = [("metrics", m) for m in getattr(spec, "metrics", None) or []]
    reported += [(key, getattr(spec, key, None)) for key in ("worst", "compare")]
    for key, metric in reported:
        if metric is not None and metric not in names:
            raise SystemFileError(
                f"{spec.path}: report.{key}: the system computes no metric {metric!r} "
                f"(metrics: {', '.join(sorted(names))})"
            )


def check_span_inside(where: str, span, t0: float, t1: float, scenario) -> None:
    """A metric window ``span`` lies inside the run [t0, t1] of ``scenario``; ``where`` names
    the file and the key."""
    if span is not None and not (t0 - 1e-9 <= span[0] and span[1] <= t1 + 1e-9):
        raise SystemFileError(
            f"{where}: span [{span[0]:g}, {span[1]:g}] s lies outside the run [{t0:g}, {t1:g}] s of {scenario}"
        )


def inputs_digest(spec, jobs) -> dict:
    """The SHA-256 of every input of the sweep's runs: FMUs, scenario CSVs, start values."""
    system = load_system(spec.system)
    files = {}
    for name, comp in sorted(system.components.items()):
        files[f"FMU of {name} ({comp.fmu})"] = _file_sha(comp.fmu)
    for s in spec.scenarios:
        files[f"scenario {s}"] = _file_sha(resolve_scenario(s))
    files[f"system {spec.system}"] = _system_sha(system)
    runs = json.dumps([[j.sample, j.scenario, j.controller, j.start, j.scale] for j in jobs], default=str)
    files["start values of the runs (parameter sets, choices, samples)"] = hashlib.sha256(
        runs.encode()
    ).hexdigest()
    return files


def _system_sha(system) -> str:
    """The SHA-256 of what the system says (step, coupling, order, connections, scenario
    inputs, start values, choices, metrics, ...), its FMUs by name (their bytes are hashed
    apart) and its parameter set files by content: not where the files lie."""
    said = {k: v for k, v in vars(system).items() if k not in ("path", "components", "parameter_sets")}
    said["components"] = [(n, sorted(c.start.items(), key=str)) for n, c in sorted(system.components.items())]
    said["parameter_sets"] = sorted((n, _file_sha(p)) for n, p in system.parameter_sets.items())
    return hashlib.sha256(repr(said).encode()).hexdigest()


def check_resume(out, known: dict, current: dict) -> None:
    """A folder whose finished runs were made from other inputs cannot be resumed."""
    before = known.get("inputs")
    if not isinstance(before, dict):
        return
    changed = [k for k in current if before.get(k) != current[k]]
    if changed:
        raise StaleSweepError(
            f"{out}: its finished runs were made from other inputs ({'; '.join(changed[:3])} changed "
            "since): give another --out, or remove that folder"
        )


class StaleSweepError(HelicosimError):
    """A sweep folder holds runs of other inputs than the specification's now."""


def _file_sha(path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


_ADDRESS = re.compile(r"(?:tcp|tls|ucx|ws|wss)://[^\s/]+:\d+|[^\s/:]+:\d+")


def check_scheduler(scheduler: str | None) -> None:
    """``--scheduler``: ``local`` or a Dask scheduler's address with its port."""
    if scheduler is None or scheduler == "local" or _ADDRESS.fullmatch(scheduler):
        return
    raise HelicosimError(
        f"--scheduler {scheduler!r}: expected 'local' or a Dask scheduler's address "
        "(tcp://HOST:PORT, or HOST:PORT)"
    )
