"""Robustness sweeps: Monte Carlo over start values and scenario disturbances.

A sweep specification (TOML; the shipped ``helicosim/scenarios/robustness.toml`` is a
complete one)::

    system = "../systems/closed_loop.toml"   # relative to this file; or fmus = "native"
    scenarios = ["tracking_gust"]            # shipped names or CSV paths
    controllers = ["fast", "robust"]         # options of the choice group: all see the same samples
    params = "paper"                         # the base parameter set
    samples = 64
    sampling = "lhs"                         # or "random"
    seed = 2026

    [vary]                                   # name = distribution; the name is the target
    "plant.J_eps" = { relative = 0.2 }       # base value +-20 % (uniform)
    "plant.tau_m" = { uniform = [0.0, 0.08] }
    "plant.r_psi" = { normal = [0.01, 0.005], min = 0.0 }  # truncated normal (mean, sd)
    "plant.encoder_counts_eps" = { choice = [1024, 2048, 4096] }
    gust = { scale = ["F_theta", "F_psi"], uniform = [0.5, 2.0] }  # scenario columns x factor

    [feasibility]                            # optional: a screen of every sample
    screen = "package.module:function"       # called once per sample and scenario
    run_infeasible = true                    # run infeasible samples too (never counted)
    options = { margin = 1.0 }               # keyword arguments of the screen

    [windows.early]                          # metric windows, each with its criteria
    span = [20.0, 100.0]                     # [s]
    max = { max_abs_e_eps_deg = 5.0, saturation_time_s = 2.0 }
    [windows.late]
    span = [100.0, 200.0]
    max = { max_abs_e_eps_deg = 5.0, settling_in_window_psi_s = 30.0 }

    [report]
    metrics = ["mean_abs_e_psi_deg", "max_abs_e_eps_deg"]  # percentiles per window
    worst = "max_abs_e_psi_deg"              # ranks the worst sample (default: metrics[0])
    compare = "mean_abs_e_psi_deg"           # paired comparison of the controllers
    protections = { robust = "clamp" }       # a line per option: what protects it

Each controller is listed once. A varied start value names a parameter or an input that no
connection and no column of the sweep's scenarios drives, and every value its distribution
can draw lies in the variable's declared range (a uniform's [lo, hi], a relative band around
the base value, every choice): both are checked before the first sample. A normal reaches
every number: on a variable with a declared minimum or maximum it needs ``min`` and ``max``
(its truncation) inside that range.

Instead of ``[windows]``, ``window = [T0, T1]`` and ``[criteria]`` (``max``/``min`` tables)
give one window named ``window``. Each window's metrics are the system's metrics over that
span of the run (those of ``helicosim run --window T0 T1``; ``settling_time_*`` count from
the run's start as there), plus ``settling_in_window_<error>_s``: the time from the window's
start after which the error stays within the system's ``settle_threshold`` up to the window's
end (absent when it never does). Table columns are ``<window>/<metric>``; a run passes a
window when it completes and meets every criterion of it, and passes when it passes every
window.

The screen is ``function(start, scenario, **options)``: ``start`` maps every start value
``component.variable`` of the sample (before a controller choice) to its value, ``scenario``
maps ``time`` and every scenario column to an array, as the run sees them (factors applied).
It returns a mapping with ``feasible`` (bool), ``reason`` (text) and any numbers, recorded as
``screen.<name>``. A sample the screen finds infeasible is reported as such with its reason
and is left out of every pass rate (``passed`` is empty for it), whether or not it ran.

Sample k's values depend only on the seed and k (``random``), or on the seed, k and the
number of samples (``lhs``: a Latin hypercube over all of them): any sample reruns alone
(``--only K``) with the same values. Every run is recorded, with its status and message;
a failed run does not stop the sweep. Results go into ``--out``: ``sweep.parquet`` and
``sweep.csv`` (one row per sample, scenario and controller), ``summary.md`` and
``summary.html``, and ``runs/`` (one JSON per finished run), from which a rerun with the
same specification resumes.

The runs execute on a local process pool (``--jobs``), on a Dask ``LocalCluster``
(``--scheduler local``) or on an existing Dask cluster (``--scheduler tcp://...``). The
FMUs and scenario CSVs travel as bytes, once per worker, and are cached there by their
SHA-256, which is checked before every use: workers need not share a file system.
"""

from __future__ import annotations

import copy
import hashlib
import importlib
import json
import logging
import math
import os
import statistics
import sys
import tempfile
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Annotated, Any, Literal

import msgspec
import numpy as np

from helicosim.errors import HelicosimError, ScenarioError, SystemFileError
from helicosim.filehash import sha256_file
from helicosim.harness.api import resolve_scenario, run, start_values, strict_json
from helicosim.harness.batch import pool, sweep_checks
from helicosim.harness.batch.criteria import metric_bounds
from helicosim.harness.composition import current as application
from helicosim.harness.engine import lifeline
from helicosim.harness.engine.metrics import compute_metrics, error_rows, settling_times
from helicosim.harness.engine.scenario import read_scenario
from helicosim.harness.system.contract import Plan, check
from helicosim.harness.system.load import load_system
from helicosim.harness.system.model import System
from helicosim.harness.system.toml import read_toml
from helicosim.harness.system.typed import convert, finite_number, key_error
from helicosim.pathrule import export, holds_out_lock, inside
from helicosim.paths import cache_dir, default_system

_DISTRIBUTIONS = ("uniform", "normal", "relative", "choice")
_SPAN = msgspec.Meta(description="[T0, T1] in seconds")
_BOUNDS = msgspec.Meta(description="metric = number")


class VaryTable(msgspec.Struct, forbid_unknown_fields=True):
    """``[vary]``'s entry: one distribution, the scenario columns it scales, a truncation."""

    uniform: Annotated[tuple[float, float], msgspec.Meta(description="[lo, hi]")] | None = None
    normal: Annotated[tuple[float, float], msgspec.Meta(description="[mean, sd]")] | None = None
    relative: Annotated[float, msgspec.Meta(description="0.2 = +-20 %")] | None = None
    choice: Annotated[list[Any], msgspec.Meta(description="a non-empty list of values")] | None = None
    scale: Annotated[str | list[str], msgspec.Meta(description="scenario columns")] | None = None
    min: float | None = None
    max: float | None = None


class WindowTable(msgspec.Struct, forbid_unknown_fields=True):
    """``[windows.NAME]``."""

    span: Annotated[tuple[float, float], _SPAN]
    max: Annotated[dict[str, float], _BOUNDS] = {}
    min: Annotated[dict[str, float], _BOUNDS] = {}


class CriteriaTable(msgspec.Struct, forbid_unknown_fields=True):
    """``[criteria]`` (of the single ``window``)."""

    max: Annotated[dict[str, float], _BOUNDS] = {}
    min: Annotated[dict[str, float], _BOUNDS] = {}


class FeasibilityTable(msgspec.Struct, forbid_unknown_fields=True):
    """``[feasibility]``."""

    screen: Annotated[str, msgspec.Meta(description='"module:function"')]
    options: Annotated[dict[str, Any], msgspec.Meta(description="keyword arguments")] = {}
    run_infeasible: bool = True


class ReportTable(msgspec.Struct, forbid_unknown_fields=True):
    """``[report]``."""

    metrics: list[str] | None = None
    worst: str | None = None
    compare: str | None = None
    protections: Annotated[dict[str, str], msgspec.Meta(description='controller = "text"')] = {}


class SweepTable(msgspec.Struct, forbid_unknown_fields=True):
    """A sweep specification as written (see the module docstring)."""

    scenarios: Annotated[
        list[str], msgspec.Meta(min_length=1, description="shipped scenario names or CSV paths")
    ]
    samples: Annotated[int, msgspec.Meta(ge=1, description="the number of samples")]
    vary: Annotated[
        dict[str, VaryTable], msgspec.Meta(min_length=1, description="at least one varied quantity")
    ]
    description: str = ""
    system: Annotated[str, msgspec.Meta(description="a system file, relative to this file")] | None = None
    fmus: Annotated[
        Literal["python", "native", "fmi3"] | None, msgspec.Meta(description="the shipped system's FMU build")
    ] = None
    controllers: Any = None  # read below as written
    params: str | None = None
    sampling: Literal["random", "lhs"] = "random"
    seed: Annotated[int, msgspec.Meta(ge=0)] = 0
    window: Annotated[tuple[float, float], _SPAN] | None = None
    stop_time: Annotated[float, msgspec.Meta(description="[s]")] | None = None
    criteria: CriteriaTable | None = None
    windows: Annotated[dict[str, WindowTable], msgspec.Meta(min_length=1)] | None = None
    feasibility: FeasibilityTable | None = None
    report: ReportTable = msgspec.field(default_factory=ReportTable)


@dataclass(frozen=True)
class Varied:
    """One varied quantity: a start value (``component.variable``) or a factor on scenario
    columns, with its distribution."""

    name: str
    dist: str  # uniform | normal | relative | choice
    args: tuple
    start: tuple[str, str] | None = None  # (component, variable)
    scale: tuple[str, ...] = ()  # scenario columns multiplied by the value
    bounds: tuple[float, float] = (-math.inf, math.inf)  # truncation of the normal

    def value(self, u: float, base: float | None):
        """The value at the quantile ``u`` in [0, 1) (``base``: the base value, for relative)."""
        if self.dist == "uniform":
            lo, hi = self.args
            return lo + u * (hi - lo)
        if self.dist == "relative":
            (r,) = self.args
            return base * (1.0 - r + 2.0 * r * u)
        if self.dist == "choice":
            return self.args[min(int(u * len(self.args)), len(self.args) - 1)]
        mean, sd = self.args
        a, b = ((x - mean) / sd for x in self.bounds)  # the truncation in standard units
        if a > 0.0 or b <= 0.0:  # one tail: there, sample the lower tail's mirror image precisely
            sign = -1.0 if a > 0.0 else 1.0
            a, b = sorted((sign * a, sign * b))
            lo, hi = _lower_tail_cdf(a), _lower_tail_cdf(b)
            q = lo + u * (hi - lo) if sign > 0 else hi - u * (hi - lo)  # quantile u, mirrored
            z = statistics.NormalDist().inv_cdf(min(max(q, 5e-324), 0.5))
            return mean + sd * sign * min(max(z, a), b)
        nd = statistics.NormalDist(mean, sd)
        lo, hi = (nd.cdf(b) if math.isfinite(b) else float(b > 0) for b in self.bounds)
        q = lo + u * (hi - lo)
        return nd.inv_cdf(min(max(q, 1e-15), 1.0 - 1e-15))


def _truncated_mass(a: float, b: float) -> float:
    """The standard normal's probability in [a, b] (computed in the tail it lies in)."""
    if a > 0.0:
        a, b = -b, -a
    if b <= 0.0:
        return _lower_tail_cdf(b) - _lower_tail_cdf(a)
    return 1.0 - _lower_tail_cdf(a) - _lower_tail_cdf(-b)


def _lower_tail_cdf(z: float) -> float:
    """The standard normal's cdf at z <= 0, without the cancellation of 1 + erf (exact to
    the last digits far into the tail, down to about -38)."""
    return 0.5 * math.erfc(-z / math.sqrt(2.0)) if math.isfinite(z) else 0.0


@dataclass(frozen=True)
class Window:
    """A metric window of every run, with the criteria on its metrics."""

    name: str
    span: tuple[float, float] | None  # [s]; None: the system's metric window
    max: dict = field(default_factory=dict)
    min: dict = field(default_factory=dict)


@dataclass(frozen=True)
class Screen:
    """The feasibility screen: ``module:function`` and its keyword arguments."""

    target: str
    options: dict = field(default_factory=dict)
    run_infeasible: bool = True

    def function(self):
        module, _, name = self.target.partition(":")
        return getattr(importlib.import_module(module), name)


def criterion_kind(metric: str) -> str:
    """What a metric measures, by the family the harness computes it in (harness/metrics.py
    and the windows of this module): peak, mean, spread, saturation, settling or range."""
    if metric.startswith("max_abs_"):
        return "peak"
    if metric.startswith("saturation_time"):
        return "saturation"
    if metric.startswith("settling_"):
        return "settling"
    if metric.startswith("std_"):
        return "spread (std)"
    if metric.startswith("mean_"):
        return "mean"
    if metric.endswith("_min") or metric.endswith("_max"):
        return "range"
    return "other"


@dataclass
class SweepSpec:
    path: Path
    digest: str  # of the parsed specification: a resumed sweep must have the same
    system: Path
    scenarios: list[str]
    controllers: list[str | None]
    params: str | None
    samples: int
    sampling: str
    seed: int
    varied: list[Varied]
    windows: list[Window] = field(default_factory=list)
    stop_time: float | None = None
    screen: Screen | None = None
    metrics: list[str] = field(default_factory=list)
    worst: str | None = None
    compare: str | None = None
    protections: dict[str, str] = field(default_factory=dict)
    description: str = ""

    @property
    def window(self) -> tuple[float, float] | None:
        """The span the run itself is checked against (the first window's)."""
        return self.windows[0].span if self.windows else None


_err, _num = key_error, finite_number


def _distribution(path: Path, key: str, t: VaryTable) -> tuple[str, tuple]:
    """(the one distribution of a [vary] entry, its arguments)."""
    dists = [d for d in _DISTRIBUTIONS if getattr(t, d) is not None]
    if len(dists) != 1:
        raise _err(path, key, f"give exactly one distribution of {', '.join(_DISTRIBUTIONS)}")
    dist = dists[0]
    raw = getattr(t, dist)
    if dist in ("uniform", "normal"):
        a, b = (_num(path, f"{key}.{dist}", x) for x in raw)
        if dist == "uniform" and not a <= b:
            raise _err(path, key, f"uniform = {list(raw)!r}: lo must not exceed hi")
        if dist == "normal" and not b > 0:
            raise _err(path, key, f"normal = {list(raw)!r}: sd must be > 0")
        return dist, (a, b)
    if dist == "relative":
        r = _num(path, f"{key}.relative", raw)
        if not 0 <= r < 1:
            raise _err(path, key, f"relative = {raw!r} must be in [0, 1) (0.2 = +-20 %)")
        return dist, (r,)
    if not raw:
        raise _err(path, key, "choice must be a non-empty list of values")
    sweep_checks.check_choice(path, key, raw)
    return dist, tuple(raw)


#: the sweep table's own columns: a varied quantity is a column of its name too
TABLE_COLUMNS = frozenset(
    {
        "sample",
        "scenario",
        "controller",
        "feasible",
        "screen_reason",
        "passed",
        "outcome",
        "status",
        "message",
    }
)


def _parse_varied(path: Path, name: str, t: VaryTable) -> Varied:
    key = f"vary.{name}"
    if name in TABLE_COLUMNS or name.startswith(("passed ", "screen.")) or "/" in name:
        raise _err(
            path,
            key,
            "this name is one of the sweep table's own columns (sample, scenario, controller, feasible, "
            "screen_reason, passed, outcome, status, message, passed <window>, screen.<quantity>, "
            "<window>/<metric>): name the quantity otherwise",
        )
    dist, args = _distribution(path, key, t)
    lo = _num(path, f"{key}.min", t.min) if t.min is not None else -math.inf
    hi = _num(path, f"{key}.max", t.max) if t.max is not None else math.inf
    if (t.min is not None or t.max is not None) and dist != "normal":
        raise _err(path, key, "min and max truncate a normal distribution only")
    if dist == "normal":
        if not lo < hi:
            raise _err(path, key, f"the truncation [min, max] = [{lo:g}, {hi:g}] is empty or inverted")
        mass = _truncated_mass((lo - args[0]) / args[1], (hi - args[0]) / args[1])
        if not mass > 0.0:
            raise _err(
                path,
                key,
                f"normal = {list(t.normal or ())!r} puts no representable probability in [{lo:g}, {hi:g}] "
                "(the bounds lie too many standard deviations from the mean)",
            )
    if t.scale is not None:
        cols = [t.scale] if isinstance(t.scale, str) else t.scale
        if not cols:
            raise _err(path, key, "scale must list scenario columns")
        twice = sorted({c for c in cols if cols.count(c) > 1})
        if twice:
            raise _err(path, f"{key}.scale", f"{twice[0]!r} is listed twice (it would be multiplied twice)")
        if dist == "relative":
            raise _err(path, key, "a scenario factor has no base value: use uniform, normal or choice")
        return Varied(
            name, dist, args, scale=tuple(c.removeprefix("scenario.") for c in cols), bounds=(lo, hi)
        )
    if name.count(".") < 1:
        raise _err(path, key, "name a start value as component.variable, or give scale = [columns]")
    comp, var = name.split(".", 1)
    return Varied(name, dist, args, start=(comp, var), bounds=(lo, hi))


def _bounds(path: Path, key: str, table: WindowTable | CriteriaTable) -> tuple[dict, dict]:
    return (
        {k: _num(path, f"{key}.max.{k}", v) for k, v in table.max.items()},
        {k: _num(path, f"{key}.min.{k}", v) for k, v in table.min.items()},
    )


def _span(path: Path, key: str, span: tuple[float, float]) -> tuple[float, float]:
    t0, t1 = (_num(path, key, x) for x in span)
    if not t0 < t1:
        raise _err(path, key, f"{list(span)!r}: T0 must be below T1")
    return (t0, t1)


def _parse_windows(path: Path, t: SweepTable) -> list[Window]:
    """[windows.NAME] tables, or the single ``window`` with ``[criteria]``."""
    if t.windows is not None:
        if t.window is not None or t.criteria is not None:
            raise SystemFileError(f"{path}: give [windows.NAME] tables or window and [criteria], not both")
        out = []
        for name, w in t.windows.items():
            key = f"windows.{name}"
            if "/" in name or not name:
                raise _err(path, key, "a window name must be non-empty and hold no '/'")
            hi, lo = _bounds(path, key, w)
            out.append(Window(name, _span(path, f"{key}.span", w.span), hi, lo))
        return out
    span = _span(path, "window", t.window) if t.window is not None else None
    hi, lo = _bounds(path, "criteria", t.criteria or CriteriaTable())
    return [Window("window", span, hi, lo)]


def _parse_screen(path: Path, table: FeasibilityTable | None) -> Screen | None:
    if table is None:
        return None
    target = table.screen
    if target.count(":") != 1 or not all(target.split(":")):
        raise _err(path, "feasibility.screen", f'{target!r} must be "module:function"')
    screen = Screen(target, dict(table.options), table.run_infeasible)
    try:
        fn = screen.function()
    except ImportError as exc:
        raise _err(path, "feasibility.screen", f"cannot import {target.split(':')[0]!r}: {exc}") from None
    except AttributeError:
        raise _err(
            path, "feasibility.screen", f"no function {target.split(':')[1]!r} in that module"
        ) from None
    if not callable(fn):
        raise _err(path, "feasibility.screen", f"{target} is not a function")
    return screen


def _digest(doc: dict, system: Path, scenarios: list[str]) -> str:
    """Of the specification as written (its description and report aside), with the system
    and the scenario files as absolute paths: a resumed sweep must have the same."""
    normalized = {k: doc[k] for k in sorted(doc) if k not in ("description", "report")}
    normalized["system"] = str(system)
    normalized["scenarios"] = scenarios
    return hashlib.sha256(json.dumps(normalized, sort_keys=True, default=str).encode()).hexdigest()


def load_spec(path: str | Path) -> SweepSpec:
    """Parse a sweep specification; every error names the file and the key."""
    path = Path(path).resolve()
    doc = read_toml(path, "sweep specification")
    t = convert(doc, SweepTable, path)
    if t.system is not None and t.fmus is not None:
        raise SystemFileError(f"{path}: give system or fmus, not both")
    system = (
        (path.parent / t.system).resolve() if t.system is not None else default_system(t.fmus or "python")
    )
    scenarios = [str((path.parent / s).resolve()) if s.endswith(".csv") else s for s in t.scenarios]
    sweep_checks.check_scenario_names(path, t.scenarios)
    for i, s in enumerate(scenarios):
        try:
            resolve_scenario(s)
        except ScenarioError as exc:
            raise SystemFileError(f"{path}: scenarios[{i}]: {exc}") from None
    controllers = doc.get("controllers", [None])
    if not isinstance(controllers, list) or not controllers:
        raise SystemFileError(f"{path}: controllers must list controller choices of the system")
    sweep_checks.check_controller_names(path, controllers)
    sweep_checks.check_counts(path, t.samples, t.samples * len(scenarios) * len(controllers))
    varied = [_parse_varied(path, name, spec) for name, spec in t.vary.items()]
    windows = _parse_windows(path, t)
    screen = _parse_screen(path, t.feasibility)
    criteria = [m for w in windows for m in (*w.max, *w.min)]
    metrics = list(t.report.metrics if t.report.metrics is not None else dict.fromkeys(criteria))
    unknown_ctrl = sorted(set(t.report.protections) - {str(c) for c in controllers})
    if unknown_ctrl:
        raise SystemFileError(
            f"{path}: report.protections: {', '.join(unknown_ctrl)} is not one of the controllers"
        )
    return SweepSpec(
        path=path,
        digest=_digest(doc, system, scenarios),
        system=system,
        scenarios=scenarios,
        controllers=list(controllers),
        params=t.params,
        samples=t.samples,
        sampling=t.sampling,
        seed=t.seed,
        varied=varied,
        windows=windows,
        stop_time=_num(path, "stop_time", t.stop_time) if t.stop_time is not None else None,
        screen=screen,
        metrics=metrics,
        worst=t.report.worst if t.report.worst is not None else (metrics[0] if metrics else None),
        compare=t.report.compare,
        protections=dict(t.report.protections),
        description=t.description,
    )


def quantiles(spec: SweepSpec) -> np.ndarray:
    """(samples, varied) quantiles in [0, 1): row k from the seed and k only (random), or
    from a Latin hypercube of all the samples (lhs: one stratum per sample and quantity)."""
    n, d = spec.samples, len(spec.varied)
    jitter = np.array([np.random.default_rng([spec.seed, k]).random(d) for k in range(n)]).reshape(n, d)
    if spec.sampling == "random":
        return jitter
    strata = np.column_stack([np.random.default_rng([spec.seed, n, j]).permutation(n) for j in range(d)])
    return (strata + jitter) / n


def sample_values(spec: SweepSpec, base: dict, types: dict) -> list[dict[str, object]]:
    """{name: value} of every sample (Integer start values rounded to integers)."""
    out = []
    for row in quantiles(spec):
        values = {}
        for u, v in zip(row, spec.varied, strict=True):
            b = base.get(v.start) if v.start else None
            x = v.value(float(u), None if b is None else float(b))
            if v.start and types.get(f"{v.start[0]}.{v.start[1]}") in ("Integer", "Enumeration"):
                x = int(round(x))
            values[v.name] = x
        out.append(values)
    return out


# -- what a worker needs -----------------------------------------------------------------
@dataclass
class Bundle:
    """Everything a run needs, without the client's file system: the system (its FMU paths
    replaced by their SHA-256), the FMUs' and scenarios' bytes by SHA-256, the windows."""

    system: System
    blobs: dict[str, bytes]  # sha256 -> bytes
    names: dict[str, str]  # sha256 -> file name
    scenarios: dict[str, str]  # scenario (as in the spec) -> sha256 of its CSV
    windows: tuple[tuple[str, tuple[float, float] | None], ...]  # (name, span)
    stop_time: float | None


def _sha(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def make_bundle(spec: SweepSpec) -> Bundle:
    """The bundle of a sweep: its system, scenarios, windows and stop time."""
    return bundle_of(spec.system, spec.scenarios, spec.windows, spec.stop_time)


def bundle_of(
    system_path: Path, scenarios: list[str], windows: list[Window], stop_time: float | None
) -> Bundle:
    """The bundle of runs of the system at ``system_path`` on ``scenarios`` (names or CSV
    paths), their metrics over ``windows``, up to ``stop_time`` [s] (None: each scenario's end)."""
    system = copy.deepcopy(load_system(system_path))
    blobs, names = {}, {}
    for comp in system.components.values():
        data = comp.fmu.read_bytes()
        h = _sha(data)
        blobs[h], names[h] = data, comp.fmu.name
        comp.fmu = Path(h)  # resolved on the worker
    scen = {}
    for s in scenarios:
        data = resolve_scenario(s).read_bytes()
        h = _sha(data)
        blobs[h], names[h], scen[s] = data, Path(resolve_scenario(s)).name, h
    system.parameter_sets, system.default_parameter_set = {}, None  # start values come resolved
    spans = tuple((w.name, w.span) for w in windows)
    return Bundle(system, blobs, names, scen, spans, stop_time)


def materialize(bundle: Bundle, key: str) -> Path:
    """The local file of blob ``key`` (cached by hash in this machine's cache; the hash of
    the file is checked before every use (hashed again when its size or modification time
    changed), and a damaged file is written again)."""
    path = cache_dir() / "sweep" / key / bundle.names[key]
    if path.is_file() and sha256_file(path) == key:
        return path
    data = bundle.blobs[key]
    if _sha(data) != key:
        raise HelicosimError(f"{bundle.names[key]}: the bytes received do not match their SHA-256 {key}")
    path.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.NamedTemporaryFile(dir=path.parent, delete=False) as tmp:
        tmp.write(data)
    os.replace(tmp.name, path)
    if _sha(path.read_bytes()) != key:
        raise HelicosimError(f"{path}: the cached file does not match its SHA-256 {key}")
    return path


@dataclass(frozen=True)
class Job:
    sample: int
    scenario: str
    controller: str | None
    start: tuple  # ((component, variable), value), every start value of the run
    scale: tuple  # (column, factor)
    trace: tuple = ()  # (record columns, times [s]): the run's record sampled there, returned

    @property
    def key(self) -> str:
        return f"{self.sample:05d}_{Path(self.scenario).stem}_{self.controller or 'default'}"


def run_job(job: Job, bundle: Bundle) -> dict:
    """One run of a sweep on this worker; never raises (a failure is a record)."""
    base = {"sample": job.sample, "scenario": job.scenario, "controller": job.controller}
    t0 = time.perf_counter()
    try:
        system = copy.copy(bundle.system)
        system.components = {
            name: replace(c, fmu=materialize(bundle, str(c.fmu)))
            for name, c in bundle.system.components.items()
        }
        csv = materialize(bundle, bundle.scenarios[job.scenario])
        res = run(
            csv,
            system=system,
            set_values=dict(job.start),
            window=bundle.windows[0][1],
            stop_time=bundle.stop_time,
            raise_on_failure=False,
            scenario_scale=dict(job.scale),
            measure=False,  # the windows' metrics are measured below
        )
        status, message = res.status, res.message
        metrics = window_metrics(system, res.columns, res.data, bundle.windows) if len(res.data) else {}
        trace = _sample_trace(res, job.trace) if job.trace else None
    except HelicosimError as exc:
        status, message, metrics, trace = "failed", str(exc), {}, None
    except Exception as exc:  # noqa: BLE001 - one broken sample must not stop the sweep
        status, message, metrics, trace = "failed", f"{type(exc).__name__}: {exc}", {}, None
    out = {
        **base,
        "status": status,
        "message": message,
        "metrics": metrics,
        "seconds": time.perf_counter() - t0,
    }
    if job.trace:
        out["trace"] = trace
    return out


def _sample_trace(res, trace: tuple) -> dict[str, list[float]] | None:
    """The record's ``columns`` at ``times`` (linear interpolation; None past the record's end)."""
    columns, times = trace
    idx = {c: i for i, c in enumerate(res.columns)}
    missing = [c for c in columns if c not in idx]
    if missing:
        raise HelicosimError(f"no recorded column {missing[0]!r} (recorded: {', '.join(res.columns)})")
    t = res.data[:, 0]
    if len(t) == 0 or times[-1] > t[-1] + 1e-9:
        return None  # the run ended before the last sample time
    return {c: np.interp(np.asarray(times), t, res.data[:, idx[c]]).tolist() for c in columns}


def window_metrics(system: System, columns: list[str], data: np.ndarray, windows) -> dict[str, dict]:
    """{window: metrics} of one recorded run: the system's metrics over each span (as a run
    with that window gives them) plus ``settling_in_window_<error>_s`` (see the module). The
    errors' rows are computed once for every window (:func:`~.metrics.error_rows`)."""
    plan = check(system).plan
    spec = system.metrics
    idx = {c: i for i, c in enumerate(columns)}
    keep = [0, *sorted({idx[c] for _, c in spec.columns() if c in idx} - {0})]
    cols = [columns[i] for i in keep]
    part = _columns_apart(data, keep)
    out = {}
    t = part[:, 0]
    with np.errstate(over="ignore", invalid="ignore"):  # absurd scenario values: inf/null
        errors = error_rows(cols, part, spec, plan.to_base, plan.error_factor)
        threshold = spec.settle_threshold
        settled = settling_times(t, errors, threshold) if threshold is not None else None
    for name, span in windows:
        with np.errstate(over="ignore", invalid="ignore"):
            m = compute_metrics(
                cols, part, spec, plan.to_base, span, system.step, plan.error_factor, errors, settled
            )
        w0, w1 = m["window"]
        rows = np.flatnonzero((t >= w0 - 1e-9) & (t <= w1 + 1e-9))
        if threshold is not None and len(rows):
            # the settling times measured on the window's rows alone (a run of rows)
            a, b = int(rows[0]), int(rows[-1]) + 1
            sub = slice(a, b) if b - a == len(rows) else rows
            inside = settling_times(t[sub], {k: (e[sub], x[sub]) for k, (e, x) in errors.items()}, threshold)
            for e, settled_at in inside.items():
                m[f"settling_in_window_{e}_s"] = None if settled_at is None else settled_at - w0
        out[name] = m
    return out


def _columns_apart(data: np.ndarray, keep: list[int]) -> np.ndarray:
    """``data[:, keep]`` with each column contiguous: one gather of the transposed record's
    rows (0.30 ms for 14 of 30 columns of 20,001 rows, against 0.48 ms a block of rows at a
    time)."""
    return np.ascontiguousarray(data.T[keep]).T


# -- the sweep -----------------------------------------------------------------------
def _check_windows(spec: SweepSpec, system: System) -> None:
    """The stop time after the start and inside every scenario, and every window inside
    every scenario's run span (the system's metric window where the spec gives no span),
    found before anything runs."""
    t0 = system.start_time
    if spec.stop_time is not None and not spec.stop_time > t0:
        raise SystemFileError(
            f"{spec.path}: stop_time = {spec.stop_time:g}: must lie after the system's start time {t0:g} s"
        )
    for scen in spec.scenarios:
        sc = read_scenario(
            resolve_scenario(scen), system.required_columns, system.optional_columns, t_start=t0
        )  # fmt: skip
        end = float(sc.time[-1])
        if spec.stop_time is not None and spec.stop_time > end + 1e-9:
            raise SystemFileError(
                f"{spec.path}: stop_time = {spec.stop_time:g}: the scenario {scen} ends at {end:g} s"
            )
        t1 = spec.stop_time if spec.stop_time is not None else end
        for w in spec.windows:
            if w.span is not None:
                sweep_checks.check_span_inside(f"{spec.path}: windows.{w.name}", w.span, t0, t1, scen)
            else:  # the system's metric window
                sweep_checks.check_span_inside(
                    f"{spec.path}: the system's metric window (give window = [T0, T1] in the spec)",
                    system.metrics.window, t0, t1, scen,
                )  # fmt: skip


def _screen_all(spec: SweepSpec, system: System, base: dict, values: list[dict]) -> dict:
    """{(sample, scenario): screen result} (empty without a screen). ``base``: every start
    value of the base set by (component, variable)."""
    if spec.screen is None:
        return {}
    fn = spec.screen.function()
    out = {}
    for scen in spec.scenarios:
        sc = read_scenario(
            resolve_scenario(scen), system.required_columns, system.optional_columns,
            t_start=system.start_time, t_stop=spec.stop_time,
        )  # fmt: skip
        rows = sc.time <= spec.stop_time + 1e-9 if spec.stop_time is not None else slice(None)
        for k, vals in enumerate(values):
            start = {f"{c}.{v}": x for (c, v), x in base.items()}
            columns = {"time": sc.time[rows].copy()}
            for j, col in enumerate(sc.columns):
                columns[col] = sc.values[rows, j].copy()
            for v in spec.varied:
                if v.start:
                    start[v.name] = vals[v.name]
                for col in v.scale:
                    if col not in columns:
                        raise SystemFileError(
                            f"{spec.path}: vary.{v.name}: no scenario column {col!r} in {scen}"
                        )
                    columns[col] = columns[col] * float(vals[v.name])
            try:
                r = fn(start, columns, **spec.screen.options)
            except TypeError as exc:
                raise SystemFileError(f"{spec.path}: feasibility: {spec.screen.target}: {exc}") from None
            except (ValueError, KeyError) as exc:
                raise HelicosimError(
                    f"{spec.path}: feasibility: {spec.screen.target}, sample {k}: {exc}"
                ) from None
            except HelicosimError:
                raise
            except Exception as exc:  # noqa: BLE001 - the user's screen failed: say where, not how
                raise HelicosimError(
                    f"{spec.path}: feasibility: {spec.screen.target}, sample {k}: it raised "
                    f"{type(exc).__name__}: {exc}"
                ) from None
            if not isinstance(r, dict) or not isinstance(r.get("feasible"), (bool, np.bool_)):
                raise HelicosimError(
                    f"{spec.screen.target}: must return a mapping with feasible = True/False (got {r!r:.200})"
                )
            reason = r.get("reason")
            out[(k, scen)] = {
                "feasible": bool(r["feasible"]),
                "reason": "" if reason is None else str(reason),
                **{
                    f"screen.{name}": float(x)
                    for name, x in r.items()
                    if name not in ("feasible", "reason")
                    and isinstance(x, (int, float, np.integer, np.floating))  # NumPy's numbers too
                    and not isinstance(x, (bool, np.bool_))
                },
            }
    return out


def _check_choices(spec: SweepSpec, system: System) -> None:
    """Every controller is an option of the system's choice group (named as the
    specification's), and no varied start value is also set by a chosen controller."""
    choice_group = application().choice_group
    name = choice_group or ""
    group = system.choices.get(name, {})
    for ctrl in spec.controllers if choice_group is not None else []:
        if ctrl is not None and ctrl not in group:
            known = ", ".join(sorted(group)) or "none"
            raise SystemFileError(
                f"{spec.path}: controllers: {ctrl!r} is not a [choices.{name}] option of {system.path} "
                f"(known: {known})"
            )
    for v in spec.varied:
        for ctrl in spec.controllers:
            chosen = group.get(ctrl, {}) if ctrl is not None else {}
            if v.start is not None and v.start in chosen:
                raise SystemFileError(
                    f"{spec.path}: vary.{v.name} contradicts controllers = {spec.controllers!r}: the "
                    f"choice {ctrl!r} sets {v.name} = {chosen[v.start]!r}; vary it or choose it, not both"
                )


def _base_values(spec: SweepSpec, system: System, plan: Plan) -> dict[tuple[str, str], float]:
    """The base value of every numeric start value by (component, variable): the FMUs' starts,
    then the system's and the sweep's parameters; a relative variation needs one."""
    base: dict[tuple[str, str], float] = {}
    for md_name, md in plan.descriptions.items():
        for x in md.modelVariables:
            if x.start is not None and x.type in ("Real", "Integer", "Enumeration"):
                base[(md_name, x.name)] = float(x.start)
    base.update(start_values(system, None, spec.params))
    for v in spec.varied:
        if v.dist == "relative" and (v.start is None or base.get(v.start) is None):
            raise SystemFileError(f"{spec.path}: vary.{v.name}: no base value for a relative variation")
    return base


def _jobs(spec: SweepSpec, system: System, values: list[dict], screens: dict) -> list[Job]:
    """The runs of the sampled values, sample-major, less those the screen keeps from running."""
    skip_infeasible = spec.screen is not None and not spec.screen.run_infeasible
    jobs = []
    for k, vals in enumerate(values):
        overrides = {v.start: vals[v.name] for v in spec.varied if v.start}
        scale: dict[str, float] = {}
        for v in spec.varied:
            for col in v.scale:
                scale[col] = scale.get(col, 1.0) * float(vals[v.name])
        for scen in spec.scenarios:
            if screens and not screens[(k, scen)]["feasible"] and skip_infeasible:
                continue
            for ctrl in spec.controllers:
                start = start_values(system, application().choices(ctrl), spec.params, overrides)
                jobs.append(Job(k, scen, ctrl, tuple(sorted(start.items())), tuple(sorted(scale.items()))))
    return jobs


def jobs_of(spec: SweepSpec) -> tuple[list[Job], list[dict], dict]:
    """Every run of the sweep (sample-major), the sampled values of each sample and the
    feasibility screen's verdict on each (sample, scenario)."""
    system = load_system(spec.system)
    if spec.params is not None and spec.params not in system.parameter_sets:
        known = ", ".join(sorted(system.parameter_sets)) or "none"
        raise SystemFileError(
            f"{spec.path}: params = {spec.params!r}: not a parameter set of {system.path} (known: {known})"
        )
    rep = check(system)
    if rep.problems:
        raise HelicosimError(f"{system.path}: " + "; ".join(rep.problems[:3]))
    sweep_checks.check_targets(spec, system, rep.plan)
    sweep_checks.check_criteria(spec, system, rep.plan)
    _check_choices(spec, system)
    base = _base_values(spec, system, rep.plan)
    sweep_checks.check_support(spec, rep.plan, base)
    _check_windows(spec, system)
    values = sample_values(spec, base, rep.plan.types)
    sweep_checks.check_sampled(spec, rep.plan, values)
    screens = _screen_all(spec, system, base, values)
    jobs = _jobs(spec, system, values, screens)
    _check_keys(spec, jobs)
    return jobs, values, screens


def _check_keys(spec: SweepSpec, jobs: list[Job]) -> None:
    """Every run has a record file of its own (``runs/<sample>_<scenario>_<controller>.json``)."""
    seen: dict[str, Job] = {}
    for job in jobs:
        other = seen.setdefault(job.key, job)
        if other is not job:
            raise SystemFileError(
                f"{spec.path}: scenario {other.scenario!r} with controller {other.controller!r} and scenario "
                f"{job.scenario!r} with controller {job.controller!r} would share the record file "
                f"runs/{job.key}.json: rename a scenario or a controller"
            )


def evaluate(window: Window, metrics: dict) -> dict[str, bool]:
    """pass/fail of each criterion of a window (``max:<metric>`` / ``min:<metric>``) on
    that window's metrics; a metric that is absent or not a number fails."""
    return {f"{v.kind}:{v.metric}": v.ok for v in metric_bounds(window.max, window.min, metrics)}


_BUNDLE: Bundle | None = None  # in a pool worker: what every job needs, sent once


def _set_bundle(bundle: Bundle) -> None:
    global _BUNDLE
    _BUNDLE = bundle


def _pool_job(job: Job) -> dict:
    assert _BUNDLE is not None, "the pool's setup sends the bundle"
    return run_job(job, _BUNDLE)


def _run_local(jobs: list[Job], bundle: Bundle, n_jobs: int, done) -> None:
    def record(r: dict) -> None:
        if r["status"] == "interrupted":
            raise KeyboardInterrupt
        done(r)

    if n_jobs <= 1:
        for job in jobs:
            record(run_job(job, bundle))
        return
    # forked workers start without importing anything: the sweep itself loads no FMU here
    try:
        pool.run_pool(
            _pool_job, jobs, n_jobs, record, fork=pool.fork_is_safe(), setup=_set_bundle, setup_args=(bundle,)
        )
    except pool.PoolInterrupted:  # the runs in flight ended partial: not recorded
        raise KeyboardInterrupt from None


def _run_dask(jobs: list[Job], bundle: Bundle, scheduler: str, n_jobs: int, done) -> None:
    try:
        from dask.distributed import Client, LocalCluster  # noqa: PLC0415 (lazy: dask is optional, the dask extra)
        from dask.distributed import TimeoutError as DaskTimeout  # noqa: PLC0415 (lazy: as above)
        from dask.distributed import wait as dask_wait  # noqa: PLC0415 (lazy: as above)
    except ImportError:
        raise HelicosimError(
            "--scheduler needs Dask's distributed scheduler: pip install 'helicosim[dask]'"
        ) from None
    cluster = None
    if scheduler == "local":
        lifeline.quiet_dask()  # its own shutdown (also after Ctrl-C) is no news to the user
        with lifeline.sigint_ignored():  # the workers inherit it: Ctrl-C is the parent's to handle
            cluster = LocalCluster(
                n_workers=max(1, n_jobs),
                threads_per_worker=1,
                processes=True,
                dashboard_address=":0",  # a free port (None is Dask's default, 8787, one cluster only)
                silence_logs=logging.CRITICAL,
            )
        client = Client(cluster)
    else:
        try:
            client = Client(scheduler, timeout=10)
        except (OSError, ValueError) as exc:  # ValueError: not an address
            raise HelicosimError(f"--scheduler {scheduler}: cannot connect: {exc}") from None
    try:
        remote = client.scatter(bundle, broadcast=True)  # the bytes go to each worker once
        futures = [
            client.submit(run_job, job, remote, key=f"helicosim-sweep-{job.key}", pure=False) for job in jobs
        ]
        try:
            with lifeline.Deferred() as signals:  # Ctrl-C and SIGTERM between the waits, not inside Dask's
                left = set(futures)
                while left:
                    try:
                        ended = dask_wait(list(left), timeout=pool.POLL, return_when="FIRST_COMPLETED").done
                    except DaskTimeout:
                        ended = set()
                    signals.deliver()
                    for fut in [f for f in futures if f in ended]:  # in submission order
                        left.discard(fut)
                        r = fut.result()
                        if r["status"] == "interrupted":
                            raise KeyboardInterrupt
                        done(r)
        except KeyboardInterrupt:
            client.cancel(futures)
            raise
    finally:
        if sys.exc_info()[0] is not None:  # interrupted or failed: the scheduler's complaints about
            lifeline.quiet_dask(logging.CRITICAL + 1)  # the comms the shutdown closes: no news
        client.close()
        if cluster is not None:
            cluster.close()


def _record_path(out: Path, job_key: str) -> Path:
    return inside(out / "runs", f"{job_key}.json", "sweep record")


@holds_out_lock  # one sweep at a time writes into a folder
def run_sweep(
    spec_path: str | Path,
    out: str | Path = "out/sweep",
    jobs: int | None = None,
    scheduler: str | None = None,
    only: list[int] | None = None,
    progress: bool = True,
) -> int:
    """Run (or resume) a sweep; write the table and the summary. Exit code: 0, or 130 when
    interrupted (every finished run is kept and a rerun resumes)."""
    spec = load_spec(spec_path)
    out = Path(out)
    sweep_checks.check_jobs(jobs)
    sweep_checks.check_scheduler(scheduler)
    n_jobs = jobs or os.cpu_count() or 1
    if only:
        bad = [k for k in only if not 0 <= k < spec.samples]
        if bad:
            raise HelicosimError(f"--only {bad[0]}: samples are numbered 0 to {spec.samples - 1}")
    known = _sweep_folder(out, spec, only)
    all_jobs, values, screens = jobs_of(spec)
    if only:
        all_jobs = [j for j in all_jobs if j.sample in set(only)]
    _mark(out, spec, only, known, all_jobs)
    paths = {j.key: _record_path(out, j.key) for j in all_jobs}  # each checked once
    done = {j.key for j in all_jobs if paths[j.key].is_file()}
    damaged = [j for j in all_jobs if j.key in done and not _is_record_of(paths[j.key], j)]
    if damaged:
        print(
            f"sweep: {len(damaged)} record(s) in {out / 'runs'} are not a finished run's record (damaged or "
            f"edited: {', '.join(paths[j.key].name for j in damaged[:3])}{', ...' if len(damaged) > 3 else ''}): "
            "run again",
            file=sys.stderr,
        )
        for j in damaged:
            paths[j.key].unlink()
            done.discard(j.key)
    todo = [j for j in all_jobs if j.key not in done]
    skipped = len(all_jobs) - len(todo)
    print(
        f"sweep: {spec.samples} samples x {len(spec.scenarios)} scenario(s) x {len(spec.controllers)} "
        f"controller(s) = {len(all_jobs)} runs"
        + (f"; {skipped} already done, {len(todo)} to run" if skipped else "")
        + (f" on {scheduler if scheduler else f'{n_jobs} local process(es)'}" if todo else ""),
        file=sys.stderr,
    )
    t0 = time.perf_counter()
    failed, interrupted = _run_todo(paths, spec, todo, scheduler, n_jobs, progress)
    seconds = time.perf_counter() - t0
    # Ctrl-C or SIGTERM now (a second one, after the runs stopped) waits for the table and
    # the summary: they are written whole, then the sweep ends as interrupted
    with lifeline.Finishing() as finishing:
        records = [json.loads(paths[j.key].read_text()) for j in all_jobs if paths[j.key].is_file()]
        table = build_table(spec, records, values, screens, only)
        write_table(table, out)
        from helicosim.harness.batch.sweep_report import write_summary  # noqa: PLC0415 (lazy: the summary brings pandas, which a worker never needs)

        write_summary(spec, table, out, seconds)
    interrupted = interrupted or finishing.interrupted
    for r in failed[:5]:
        print(
            f"  sample {r['sample']} {r['controller']}: {r['status']}: {r['message'][:200]}", file=sys.stderr
        )
    if interrupted:
        print(
            f"helicosim: sweep interrupted by {lifeline.signal_name()}: {len(records)} of "
            f"{len(all_jobs)} runs recorded in {out}; rerun the same command to resume",
            file=sys.stderr,
        )
        return lifeline.exit_code()
    print(f"sweep: {len(records)} runs in {seconds:.1f} s; results in {out} (sweep.parquet, summary.html)")
    return 0


#: the statuses a finished run's record holds (an interrupted run is not recorded)
_RECORDED = ("complete", "terminated", "failed", "error")


def _is_record_of(path: Path, job: Job) -> bool:
    """Whether ``path`` holds a finished run's record of ``job``, as :func:`run_job` wrote it."""
    try:
        r = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError):
        return False
    return (
        isinstance(r, dict)
        and (r.get("sample"), r.get("scenario"), r.get("controller"))
        == (job.sample, job.scenario, job.controller)
        and r.get("status") in _RECORDED
        and isinstance(r.get("message"), str)
        and isinstance(r.get("metrics"), dict)
        and all(isinstance(m, dict) for m in r["metrics"].values())
        and (not job.trace or "trace" in r)
    )


def _sweep_folder(out: Path, spec: SweepSpec, only: list[int] | None) -> dict | None:
    """The marker of the sweep ``out`` holds (None for a new folder); another
    specification's folder, or a folder that is not a sweep's, is refused."""
    marker = out / "sweep.json"
    if marker.exists():
        try:
            known = json.loads(marker.read_text())
        except (OSError, json.JSONDecodeError):
            known = {}
        if known.get("digest") != spec.digest:
            raise HelicosimError(
                f"{out} holds a sweep of another specification ({known.get('spec', '?')}): "
                "give another --out, or remove that folder"
            )
        wanted = sorted(set(only)) if only else None
        if known.get("only") != wanted:

            def said(samples: list[int] | None) -> str:
                return "--only " + " ".join(map(str, samples)) if samples else "every sample (no --only)"

            raise HelicosimError(
                f"{out} holds this specification's sweep of {said(known.get('only'))}, not of {said(wanted)}: "
                "give the same samples to resume it, another --out, or remove that folder"
            )
        return known
    if out.exists() and any(out.iterdir()):
        raise HelicosimError(f"{out} exists and is not a sweep folder: give another --out")
    return None


def _mark(
    out: Path, spec: SweepSpec, only: list[int] | None, known: dict | None, all_jobs: list[Job]
) -> None:
    """Write the folder's marker (a resume must have the same inputs)."""
    inputs = sweep_checks.inputs_digest(spec, all_jobs)
    if known is not None:
        sweep_checks.check_resume(out, known, inputs)
    (out / "runs").mkdir(parents=True, exist_ok=True)
    (out / "sweep.json").write_text(
        strict_json(
            {
                "spec": str(spec.path),
                "digest": spec.digest,
                "only": sorted(set(only)) if only else None,
                "inputs": inputs,
            }
        )
    )


def _run_todo(
    paths: dict[str, Path],
    spec: SweepSpec,
    todo: list[Job],
    scheduler: str | None,
    n_jobs: int,
    progress: bool,
) -> tuple[list[dict], bool]:
    """Run the jobs not yet recorded, each record written as it ends (at ``paths[job key]``);
    returns the records that did not complete and whether the sweep was interrupted."""
    bar = _bar(len(todo), progress)
    failed: list[dict] = []

    def done(r: dict) -> None:
        path = paths[Job(r["sample"], r["scenario"], r["controller"], (), ()).key]
        tmp = path.with_suffix(".part")
        tmp.write_text(strict_json(r))
        os.replace(tmp, path)  # a record is either complete or absent
        if r["status"] != "complete":
            failed.append(r)
        if bar is not None:
            bar.update(1)

    interrupted = False
    restore = lifeline.sigterm_as_interrupt()  # SIGTERM stops the sweep as Ctrl-C does (exit 143)
    try:
        if todo:
            bundle = make_bundle(spec)
            if scheduler:
                _run_dask(todo, bundle, scheduler, n_jobs, done)
            else:
                _run_local(todo, bundle, n_jobs, done)
    except KeyboardInterrupt:
        interrupted = True
    finally:
        restore()
        if bar is not None:
            bar.close()
    return failed, interrupted


def _bar(n: int, enabled: bool):
    if not enabled or n == 0:
        return None
    if not sys.stderr.isatty():
        return _Lines(n)  # piped: a line now and then instead of a bar
    try:
        from tqdm import tqdm  # noqa: PLC0415 (lazy: tqdm is optional here, no bar without it)
    except ImportError:
        return None
    return tqdm(total=n, unit="run", desc="sweep", file=sys.stderr)


class _Lines:
    """Progress as plain lines on stderr (a log, a pipe): at most one every 10 s, and the last."""

    def __init__(self, total: int, every: float = 10.0):
        self.total, self.n, self.every = total, 0, every
        self.t0 = self.last = time.monotonic()

    def update(self, k: int) -> None:
        self.n += k
        now = time.monotonic()
        if now - self.last >= self.every or self.n == self.total:
            self.last = now
            print(
                f"sweep: {self.n} of {self.total} runs done ({now - self.t0:.0f} s)",
                file=sys.stderr,
                flush=True,
            )

    def close(self) -> None:
        pass


def build_table(
    spec: SweepSpec, records: list[dict], values: list[dict], screens: dict | None = None, only=None
):
    """One row per run: sample, scenario, controller, the varied values, the screen's
    verdict (``feasible``, ``screen_reason``, ``screen.*``), every metric of every window
    (``<window>/<metric>``), each criterion's pass/fail (``pass <window>/max:<metric>``),
    ``passed <window>``, ``passed`` (every window), ``outcome`` (pass, fail, infeasible or the
    run's status), status, message; sorted by sample, scenario, controller as the
    specification lists them. An infeasible sample has empty ``passed*`` columns; one the
    screen kept from running has a row per controller with status ``not run``."""
    import pandas as pd  # noqa: PLC0415 (lazy: pandas, only for the table)

    screens = screens or {}
    order = {(s, c): i for i, (s, c) in enumerate((s, c) for s in spec.scenarios for c in spec.controllers)}
    recorded = {(r["sample"], r["scenario"], r["controller"]) for r in records}
    samples = sorted(set(only)) if only else range(len(values))
    skipped: list[dict[str, Any]] = [
        {"sample": k, "scenario": scen, "controller": ctrl, "status": "not run", "metrics": {},
         "message": "infeasible: not run (feasibility.run_infeasible = false)"}
        for k in samples
        for scen in spec.scenarios
        if screens and not screens[(k, scen)]["feasible"]
        for ctrl in spec.controllers
        if (k, scen, ctrl) not in recorded
    ]  # fmt: skip
    rows = []
    for r in sorted(
        [*records, *skipped], key=lambda r: (r["sample"], order[(r["scenario"], r["controller"])])
    ):
        row = {
            "sample": r["sample"],
            "scenario": Path(r["scenario"]).stem if r["scenario"].endswith(".csv") else r["scenario"],
            "controller": r["controller"] or "default",
            **{v.name: values[r["sample"]][v.name] for v in spec.varied},
        }
        verdict = screens.get((r["sample"], r["scenario"]))
        feasible = True if verdict is None else verdict["feasible"]
        row["feasible"] = feasible
        row["screen_reason"] = "" if verdict is None else verdict["reason"]
        if verdict is not None:
            row.update({k: v for k, v in verdict.items() if k.startswith("screen.")})
        complete = r["status"] == "complete"
        every = []
        for w in spec.windows:
            metrics = (r["metrics"] or {}).get(w.name, {})
            for k, v in metrics.items():
                if isinstance(v, (int, float)) and not isinstance(v, bool) or v is None:
                    row[f"{w.name}/{k}"] = np.nan if v is None else float(v)
            criteria = evaluate(w, metrics)
            row.update({f"pass {w.name}/{k}": ok for k, ok in criteria.items()})
            ok = complete and all(criteria.values())
            every.append(ok)
            row[f"passed {w.name}"] = ok if feasible else None
        row["passed"] = all(every) if feasible else None
        row["outcome"] = (
            "infeasible"
            if not feasible
            else r["status"]
            if not complete
            else "pass"
            if all(every)
            else "fail"
        )
        row["status"] = r["status"]
        row["message"] = r["message"]
        rows.append(row)
    table = pd.DataFrame(rows)
    for c in [c for c in table.columns if c == "passed" or c.startswith("passed ")]:
        table[c] = table[c].astype("boolean")
    return table


def write_table(table, out: Path) -> None:
    """sweep.parquet and sweep.csv, each written beside and moved into place (whole or the
    one before)."""
    export(out / "sweep.parquet", lambda tmp: table.to_parquet(tmp, index=False), "sweep table")
    export(out / "sweep.csv", lambda tmp: table.to_csv(tmp, index=False), "sweep table")
