"""Robustness sweeps: Monte Carlo over start values and scenario disturbances.

A sweep specification (TOML; the shipped ``helicosim/scenarios/robustness.toml`` is a
complete one)::

    system = "../systems/closed_loop.toml"   # relative to this file; or fmus = "native"
    scenarios = ["tracking_gust"]            # shipped names or CSV paths
    controllers = ["astw", "pid"]            # every controller sees the same samples
    params = "paper"                         # the base parameter set
    samples = 64
    sampling = "lhs"                         # or "random"
    seed = 2026
    window = [80.0, 200.0]                   # [s] metric window (default: the system's)

    [vary]                                   # name = distribution; the name is the target
    "plant.J_eps" = { relative = 0.2 }       # base value +-20 % (uniform)
    "plant.tau_m" = { uniform = [0.0, 0.08] }
    "plant.r_psi" = { normal = [0.01, 0.005], min = 0.0 }  # truncated normal (mean, sd)
    "plant.encoder_counts_eps" = { choice = [1024, 2048, 4096] }
    gust = { scale = ["F_theta", "F_psi"], uniform = [0.5, 2.0] }  # scenario columns x factor

    [criteria]                               # the suite's bounds on metrics
    max = { max_abs_e_eps_deg = 5.0, saturation_time_s = 2.0 }

    [report]
    metrics = ["mean_abs_e_psi_deg", "max_abs_e_eps_deg"]  # percentiles (default: criteria)
    worst = "max_abs_e_psi_deg"              # ranks the worst sample (default: metrics[0])
    compare = "mean_abs_e_psi_deg"           # paired comparison of the controllers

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
import json
import math
import os
import statistics
import sys
import tempfile
import time
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import dataclass, field, replace
from multiprocessing import get_context
from pathlib import Path

import numpy as np

from helicosim.paths import cache_dir, default_system

from . import sweep_checks
from .errors import HelicosimError, SystemFileError
from .pathrule import holds_out_lock, inside
from .system import System, load_system, read_toml

_TOP_KEYS = {
    "description",
    "system",
    "fmus",
    "scenarios",
    "controllers",
    "params",
    "samples",
    "sampling",
    "seed",
    "window",
    "stop_time",
    "vary",
    "criteria",
    "report",
}
_DISTRIBUTIONS = ("uniform", "normal", "relative", "choice")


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
    window: tuple[float, float] | None = None
    stop_time: float | None = None
    max: dict[str, float] = field(default_factory=dict)
    min: dict[str, float] = field(default_factory=dict)
    metrics: list[str] = field(default_factory=list)
    worst: str | None = None
    compare: str | None = None
    description: str = ""


def _err(path: Path, key: str, text: str) -> SystemFileError:
    return SystemFileError(f"{path}: {key}: {text}")


def _num(path: Path, key: str, x) -> float:
    if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x):
        raise _err(path, key, f"{x!r} must be a finite number")
    return float(x)


def _parse_varied(path: Path, name: str, spec) -> Varied:
    key = f"vary.{name}"
    if not isinstance(spec, dict):
        raise _err(path, key, "must be a table, e.g. { uniform = [lo, hi] }")
    dists = [d for d in _DISTRIBUTIONS if d in spec]
    if len(dists) != 1:
        raise _err(path, key, f"give exactly one distribution of {', '.join(_DISTRIBUTIONS)}")
    extra = sorted(set(spec) - {*_DISTRIBUTIONS, "scale", "min", "max"})
    if extra:
        raise _err(path, key, f"unknown key(s) {', '.join(extra)}")
    dist, raw = dists[0], spec[dists[0]]
    if dist in ("uniform", "normal"):
        if not isinstance(raw, list) or len(raw) != 2:
            what = "[lo, hi]" if dist == "uniform" else "[mean, sd]"
            raise _err(path, key, f"{dist} must be {what}")
        a, b = (_num(path, f"{key}.{dist}", x) for x in raw)
        if dist == "uniform" and not a <= b:
            raise _err(path, key, f"uniform = {raw!r}: lo must not exceed hi")
        if dist == "normal" and not b > 0:
            raise _err(path, key, f"normal = {raw!r}: sd must be > 0")
        args = (a, b)
    elif dist == "relative":
        r = _num(path, f"{key}.relative", raw)
        if not 0 <= r < 1:
            raise _err(path, key, f"relative = {raw!r} must be in [0, 1) (0.2 = +-20 %)")
        args = (r,)
    else:
        if not isinstance(raw, list) or not raw:
            raise _err(path, key, "choice must be a non-empty list of values")
        sweep_checks.check_choice(path, key, raw)
        args = tuple(raw)
    lo = _num(path, f"{key}.min", spec["min"]) if "min" in spec else -math.inf
    hi = _num(path, f"{key}.max", spec["max"]) if "max" in spec else math.inf
    if ("min" in spec or "max" in spec) and dist != "normal":
        raise _err(path, key, "min and max truncate a normal distribution only")
    if dist == "normal":
        if not lo < hi:
            raise _err(path, key, f"the truncation [min, max] = [{lo:g}, {hi:g}] is empty or inverted")
        mass = _truncated_mass((lo - args[0]) / args[1], (hi - args[0]) / args[1])
        if not mass > 0.0:
            raise _err(
                path,
                key,
                f"normal = {raw!r} puts no representable probability in [{lo:g}, {hi:g}] "
                "(the bounds lie too many standard deviations from the mean)",
            )
    if "scale" in spec:
        cols = spec["scale"]
        if isinstance(cols, str):
            cols = [cols]
        if not isinstance(cols, list) or not cols or not all(isinstance(c, str) for c in cols):
            raise _err(path, key, "scale must list scenario columns")
        if dist == "relative":
            raise _err(path, key, "a scenario factor has no base value: use uniform, normal or choice")
        return Varied(
            name, dist, args, scale=tuple(c.removeprefix("scenario.") for c in cols), bounds=(lo, hi)
        )
    if name.count(".") < 1:
        raise _err(path, key, "name a start value as component.variable, or give scale = [columns]")
    comp, var = name.split(".", 1)
    return Varied(name, dist, args, start=(comp, var), bounds=(lo, hi))


def load_spec(path: str | Path) -> SweepSpec:
    """Parse a sweep specification; every error names the file and the key."""
    path = Path(path).resolve()
    doc = read_toml(path, "sweep specification")
    unknown = sorted(set(doc) - _TOP_KEYS)
    if unknown:
        raise SystemFileError(
            f"{path}: unknown key(s) {', '.join(unknown)} (known: {', '.join(sorted(_TOP_KEYS))})"
        )
    if "system" in doc and "fmus" in doc:
        raise SystemFileError(f"{path}: give system or fmus, not both")
    if "system" in doc:
        system = (path.parent / doc["system"]).resolve()
    else:
        system = default_system(doc.get("fmus", "python"))
    scenarios = doc.get("scenarios")
    if not isinstance(scenarios, list) or not scenarios or not all(isinstance(s, str) for s in scenarios):
        raise SystemFileError(f"{path}: scenarios must list shipped scenario names or CSV paths")
    scenarios = [str((path.parent / s).resolve()) if s.endswith(".csv") else s for s in scenarios]
    controllers = doc.get("controllers", [None])
    if not isinstance(controllers, list) or not controllers:
        raise SystemFileError(f"{path}: controllers must list controller choices of the system")
    samples = doc.get("samples")
    if isinstance(samples, bool) or not isinstance(samples, int) or samples < 1:
        raise SystemFileError(f"{path}: samples = {samples!r} must be a positive integer")
    sweep_checks.check_counts(
        path, samples, samples * len(scenarios) * len(controllers)
    )  # before anything is drawn
    sampling = doc.get("sampling", "random")
    if sampling not in ("random", "lhs"):
        raise SystemFileError(f"{path}: sampling = {sampling!r}: expected 'random' or 'lhs'")
    seed = doc.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise SystemFileError(f"{path}: seed = {seed!r} must be a non-negative integer")
    vary = doc.get("vary", {})
    if not isinstance(vary, dict) or not vary:
        raise SystemFileError(f"{path}: [vary] must name at least one varied quantity")
    varied = [_parse_varied(path, name, spec) for name, spec in vary.items()]
    window = doc.get("window")
    if window is not None:
        if not isinstance(window, list) or len(window) != 2:
            raise SystemFileError(f"{path}: window must be [T0, T1] in seconds")
        window = tuple(_num(path, "window", x) for x in window)
    criteria = doc.get("criteria", {})
    bounds = {}
    for kind in ("max", "min"):
        table = criteria.get(kind, {})
        if not isinstance(table, dict):
            raise SystemFileError(f"{path}: criteria.{kind} must be a table metric = number")
        bounds[kind] = {k: _num(path, f"criteria.{kind}.{k}", v) for k, v in table.items()}
    report = doc.get("report", {})
    metrics = list(report.get("metrics", list(dict.fromkeys([*bounds["max"], *bounds["min"]]))))
    normalized = {k: doc[k] for k in sorted(doc) if k not in ("description", "report")}
    normalized["system"] = str(system)
    normalized["scenarios"] = scenarios
    digest = hashlib.sha256(json.dumps(normalized, sort_keys=True, default=str).encode()).hexdigest()
    return SweepSpec(
        path=path,
        digest=digest,
        system=system,
        scenarios=scenarios,
        controllers=list(controllers),
        params=doc.get("params"),
        samples=samples,
        sampling=sampling,
        seed=seed,
        varied=varied,
        window=window,
        stop_time=doc.get("stop_time"),
        max=bounds["max"],
        min=bounds["min"],
        metrics=metrics,
        worst=report.get("worst", metrics[0] if metrics else None),
        compare=report.get("compare"),
        description=doc.get("description", ""),
    )


# -- sampling ------------------------------------------------------------------------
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
    replaced by their SHA-256), the FMUs' and scenarios' bytes by SHA-256, the window."""

    system: System
    blobs: dict[str, bytes]  # sha256 -> bytes
    names: dict[str, str]  # sha256 -> file name
    scenarios: dict[str, str]  # scenario (as in the spec) -> sha256 of its CSV
    window: tuple[float, float] | None
    stop_time: float | None


def _sha(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def make_bundle(spec: SweepSpec) -> Bundle:
    from .api import resolve_scenario

    system = copy.deepcopy(load_system(spec.system))
    blobs, names = {}, {}
    for comp in system.components.values():
        data = comp.fmu.read_bytes()
        h = _sha(data)
        blobs[h], names[h] = data, comp.fmu.name
        comp.fmu = Path(h)  # resolved on the worker
    scen = {}
    for s in spec.scenarios:
        data = resolve_scenario(s).read_bytes()
        h = _sha(data)
        blobs[h], names[h], scen[s] = data, Path(resolve_scenario(s)).name, h
    system.parameter_sets, system.default_parameter_set = {}, None  # start values come resolved
    return Bundle(system, blobs, names, scen, spec.window, spec.stop_time)


def materialize(bundle: Bundle, key: str) -> Path:
    """The local file of blob ``key`` (cached by hash in this machine's cache; the hash of
    the file is checked before every use, and a damaged file is written again)."""
    path = cache_dir() / "sweep" / key / bundle.names[key]
    if path.is_file() and _sha(path.read_bytes()) == key:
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

    @property
    def key(self) -> str:
        return f"{self.sample:05d}_{Path(self.scenario).stem}_{self.controller or 'default'}"


def run_job(job: Job, bundle: Bundle) -> dict:
    """One run of a sweep on this worker; never raises (a failure is a record)."""
    from .api import run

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
            window=bundle.window,
            stop_time=bundle.stop_time,
            raise_on_failure=False,
            scenario_scale=dict(job.scale),
        )
        status, message, metrics = res.status, res.message, res.metrics
    except HelicosimError as exc:
        status, message, metrics = "failed", str(exc), {}
    except Exception as exc:  # noqa: BLE001 - one broken sample must not stop the sweep
        status, message, metrics = "failed", f"{type(exc).__name__}: {exc}", {}
    return {
        **base,
        "status": status,
        "message": message,
        "metrics": metrics,
        "seconds": time.perf_counter() - t0,
    }


# -- the sweep -----------------------------------------------------------------------
def jobs_of(spec: SweepSpec) -> tuple[list[Job], list[dict]]:
    """Every run of the sweep (sample-major) and the sampled values of each sample."""
    from .api import start_values
    from .contract import check

    system = load_system(spec.system)
    rep = check(system)
    if rep.problems:
        raise HelicosimError(f"{system.path}: " + "; ".join(rep.problems[:3]))
    for v in spec.varied:
        if v.start is not None:
            comp, var = v.start
            md = rep.plan.descriptions.get(comp)
            if md is None or var not in {x.name for x in md.modelVariables}:
                raise SystemFileError(
                    f"{spec.path}: vary.{v.name}: no variable {var!r} in component {comp!r}"
                )
    sweep_checks.check_targets(spec, system, rep.plan)
    sweep_checks.check_criteria(spec, system, rep.plan)
    for v in spec.varied:
        for ctrl in spec.controllers:
            chosen = system.choices.get("controller", {}).get(ctrl, {}) if ctrl is not None else {}
            if v.start in chosen:
                raise SystemFileError(
                    f"{spec.path}: vary.{v.name} contradicts controllers = {spec.controllers!r}: the "
                    f"choice {ctrl!r} sets {v.name} = {chosen[v.start]!r}; vary it or choose it, not both"
                )
    base = {}
    for md_name, md in rep.plan.descriptions.items():
        for x in md.modelVariables:
            if x.start is not None and x.type in ("Real", "Integer", "Enumeration"):
                base[(md_name, x.name)] = float(x.start)
    base.update({k: v for k, v in start_values(system, None, spec.params).items()})
    for v in spec.varied:
        if v.dist == "relative" and base.get(v.start) is None:
            raise SystemFileError(f"{spec.path}: vary.{v.name}: no base value for a relative variation")
    values = sample_values(spec, base, rep.plan.types)
    jobs = []
    for k, vals in enumerate(values):
        overrides = {v.start: vals[v.name] for v in spec.varied if v.start}
        scale: dict[str, float] = {}
        for v in spec.varied:
            for col in v.scale:
                scale[col] = scale.get(col, 1.0) * float(vals[v.name])
        for scen in spec.scenarios:
            for ctrl in spec.controllers:
                start = start_values(system, ctrl, spec.params, overrides)
                jobs.append(Job(k, scen, ctrl, tuple(sorted(start.items())), tuple(sorted(scale.items()))))
    return jobs, values


def evaluate(spec: SweepSpec, metrics: dict) -> dict[str, bool]:
    """pass/fail of each criterion (``max:<metric>`` / ``min:<metric>``)."""
    out = {}
    for name, bound in spec.max.items():
        v = metrics.get(name)
        out[f"max:{name}"] = isinstance(v, (int, float)) and v <= bound
    for name, bound in spec.min.items():
        v = metrics.get(name)
        out[f"min:{name}"] = isinstance(v, (int, float)) and v >= bound
    return out


_BUNDLE: Bundle | None = None  # in a pool worker: what every job needs, sent once


def _pool_init(bundle: Bundle, stop) -> None:
    from .suite import _worker_init

    global _BUNDLE
    _BUNDLE = bundle
    _worker_init(stop)  # as the suite's workers: runs stop through `stop`, Ctrl-C is the parent's


def _pool_job(job: Job) -> dict | None:
    from . import suite

    if suite._STOP is not None and suite._STOP.is_set():
        return None
    return run_job(job, _BUNDLE)


def _run_local(jobs: list[Job], bundle: Bundle, n_jobs: int, done) -> None:
    if n_jobs <= 1:
        for job in jobs:
            r = run_job(job, bundle)
            if r["status"] == "interrupted":
                raise KeyboardInterrupt
            done(r)
        return
    # fork where there is one and this process runs no other thread (a fork copies only the
    # calling thread, and a lock another thread holds would stay locked in the child): the
    # sweep itself loads no FMU here, and forked workers start without importing anything
    import threading

    fork = sys.platform.startswith("linux") and threading.active_count() == 1
    ctx = get_context("fork" if fork else "spawn")
    stop = ctx.Event()
    pool = ProcessPoolExecutor(
        max_workers=n_jobs, mp_context=ctx, initializer=_pool_init, initargs=(bundle, stop)
    )
    futures = {pool.submit(_pool_job, job) for job in jobs}
    try:
        while futures:
            finished, futures = wait(futures, return_when=FIRST_COMPLETED)
            for fut in finished:
                r = fut.result()
                if r is None or r["status"] == "interrupted":
                    raise KeyboardInterrupt
                done(r)
    except KeyboardInterrupt:
        stop.set()
        for fut in futures:
            fut.cancel()
        raise
    finally:
        pool.shutdown(wait=True, cancel_futures=True)


def _run_dask(jobs: list[Job], bundle: Bundle, scheduler: str, n_jobs: int, done) -> None:
    try:
        from dask.distributed import Client, LocalCluster, as_completed
    except ImportError:
        raise HelicosimError(
            "--scheduler needs Dask's distributed scheduler: pip install 'helicosim[dask]'"
        ) from None
    cluster = None
    if scheduler == "local":
        import logging

        from .lifeline import quiet_dask, sigint_ignored

        quiet_dask()  # its own shutdown (also after Ctrl-C) is no news to the user
        with sigint_ignored():  # the workers inherit it: Ctrl-C is the parent's to handle
            cluster = LocalCluster(
                n_workers=max(1, n_jobs),
                threads_per_worker=1,
                processes=True,
                dashboard_address=None,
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
            for fut in as_completed(futures):
                r = fut.result()
                if r["status"] == "interrupted":
                    raise KeyboardInterrupt
                done(r)
        except KeyboardInterrupt:
            client.cancel(futures)
            raise
    finally:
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
    from .api import strict_json

    spec = load_spec(spec_path)
    out = Path(out)
    sweep_checks.check_jobs(jobs)
    sweep_checks.check_scheduler(scheduler)
    n_jobs = jobs or os.cpu_count() or 1
    if only:
        bad = [k for k in only if not 0 <= k < spec.samples]
        if bad:
            raise HelicosimError(f"--only {bad[0]}: samples are numbered 0 to {spec.samples - 1}")
    marker = out / "sweep.json"
    known = None
    if marker.exists():
        try:
            known = json.loads(marker.read_text())
        except (OSError, json.JSONDecodeError):
            known = {}
        if known.get("digest") != spec.digest or known.get("only") != (sorted(only) if only else None):
            raise HelicosimError(
                f"{out} holds a sweep of another specification ({known.get('spec', '?')}): "
                "give another --out, or remove that folder"
            )
    elif out.exists() and any(out.iterdir()):
        raise HelicosimError(f"{out} exists and is not a sweep folder: give another --out")
    all_jobs, values = jobs_of(spec)
    if only:
        all_jobs = [j for j in all_jobs if j.sample in set(only)]
    inputs = sweep_checks.inputs_digest(spec, all_jobs)
    if known is not None:
        sweep_checks.check_resume(out, known, inputs)
    (out / "runs").mkdir(parents=True, exist_ok=True)
    marker.write_text(
        strict_json(
            {
                "spec": str(spec.path),
                "digest": spec.digest,
                "only": sorted(only) if only else None,
                "inputs": inputs,
            }
        )
    )
    todo = [j for j in all_jobs if not _record_path(out, j.key).is_file()]
    skipped = len(all_jobs) - len(todo)
    print(
        f"sweep: {spec.samples} samples x {len(spec.scenarios)} scenario(s) x {len(spec.controllers)} "
        f"controller(s) = {len(all_jobs)} runs"
        + (f"; {skipped} already done, {len(todo)} to run" if skipped else "")
        + (f" on {scheduler if scheduler else f'{n_jobs} local process(es)'}" if todo else ""),
        file=sys.stderr,
    )
    bar = _bar(len(todo), progress)
    failed = []

    def done(r: dict) -> None:
        job_key = Job(r["sample"], r["scenario"], r["controller"], (), ()).key
        path = _record_path(out, job_key)
        tmp = path.with_suffix(".part")
        tmp.write_text(strict_json(r))
        os.replace(tmp, path)  # a record is either complete or absent
        if r["status"] != "complete":
            failed.append(r)
        if bar is not None:
            bar.update(1)

    t0 = time.perf_counter()
    interrupted = False
    bundle = make_bundle(spec) if todo else None
    from .suite import _sigterm_as_interrupt

    restore = _sigterm_as_interrupt()  # SIGTERM stops the sweep as Ctrl-C does (exit 143)
    try:
        if todo and scheduler:
            _run_dask(todo, bundle, scheduler, n_jobs, done)
        elif todo:
            _run_local(todo, bundle, n_jobs, done)
    except KeyboardInterrupt:
        interrupted = True
    finally:
        restore()
        if bar is not None:
            bar.close()
    seconds = time.perf_counter() - t0
    records = [
        json.loads(_record_path(out, j.key).read_text())
        for j in all_jobs
        if _record_path(out, j.key).is_file()
    ]
    table = build_table(spec, records, values)
    write_table(table, out)
    from .sweep_report import write_summary

    write_summary(spec, table, out, seconds)
    for r in failed[:5]:
        print(
            f"  sample {r['sample']} {r['controller']}: {r['status']}: {r['message'][:200]}", file=sys.stderr
        )
    if interrupted:
        from . import lifeline

        print(
            f"helicosim: sweep interrupted by {lifeline.signal_name()}: {len(records)} of "
            f"{len(all_jobs)} runs recorded in {out}; rerun the same command to resume",
            file=sys.stderr,
        )
        return lifeline.exit_code()
    print(f"sweep: {len(records)} runs in {seconds:.1f} s; results in {out} (sweep.parquet, summary.html)")
    return 0


def _bar(n: int, enabled: bool):
    if not enabled or n == 0:
        return None
    if not sys.stderr.isatty():
        return _Lines(n)  # piped: a line now and then instead of a bar
    try:
        from tqdm import tqdm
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


def build_table(spec: SweepSpec, records: list[dict], values: list[dict]):
    """One row per run: sample, scenario, controller, the varied values, every metric,
    each criterion's pass/fail, passed, status, message (sorted by sample, scenario,
    controller as the specification lists them)."""
    import pandas as pd

    order = {(s, c): i for i, (s, c) in enumerate((s, c) for s in spec.scenarios for c in spec.controllers)}
    rows = []
    for r in sorted(records, key=lambda r: (r["sample"], order[(r["scenario"], r["controller"])])):
        metrics = r["metrics"] or {}
        criteria = evaluate(spec, metrics)
        row = {
            "sample": r["sample"],
            "scenario": Path(r["scenario"]).stem if r["scenario"].endswith(".csv") else r["scenario"],
            "controller": r["controller"] or "default",
            **{v.name: values[r["sample"]][v.name] for v in spec.varied},
        }
        for k, v in metrics.items():
            if isinstance(v, (int, float)) and not isinstance(v, bool) or v is None:
                row[k] = np.nan if v is None else float(v)
        row.update({f"pass {k}": ok for k, ok in criteria.items()})
        row["passed"] = r["status"] == "complete" and all(criteria.values())
        row["status"] = r["status"]
        row["message"] = r["message"]
        rows.append(row)
    return pd.DataFrame(rows)


def write_table(table, out: Path) -> None:
    table.to_parquet(out / "sweep.parquet", index=False)
    table.to_csv(out / "sweep.csv", index=False)
