"""Per-run cost of a sweep run on the native pair, with the per-process savings and without
them, interleaved in blocks of :data:`BLOCK` runs in one process (CPU time, medians). Without them, as before: a fresh
instance for every run, garbage collected at every close, FMUs unpacked, model descriptions
read (nothing kept across processes either), the contract checked, files hashed and version
information read for every run. (The
scenario parsed once a process and its grid weights are not switched off: both columns have
them.) What a process keeps between runs is set aside while a run without the savings runs
and put back after it, so that each run with them finds what the previous one left, as in a
sweep's worker; a block with the savings starts with a run that is not counted: it loads
again what the block before it unloaded (a worker runs one run after another, with the
savings). The process keeps the memory a run frees, as a worker does (both columns: glibc's
thresholds cannot be set back to their adaptive defaults). Prints one JSON line: CPU ms per
run, the stepping CPU, their ratios.

    .venv/bin/python bench/bench_runs.py [--runs N]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import statistics
import time

from helicosim import filehash
from helicosim.harness import api
from helicosim.harness.batch import sweep
from helicosim.harness.engine import heap
from helicosim.harness.engine import reuse as instances
from helicosim.harness.fmi import libinfo, unpacked
from helicosim.harness.system import contract
from helicosim.paths import package_dir

#: runs of a block (with the savings, then without)
BLOCK = 8


def _spec():
    return sweep.load_spec(package_dir("helicosim.scenarios") / "robustness.toml")


def _inside(window, stop: float):
    """``window`` inside a run that ends at ``stop`` [s] (a span past the run is refused): a
    span that starts there or later becomes [0, stop], one that ends later ends there."""
    if window.span is None:
        return window
    t0, t1 = window.span
    return dataclasses.replace(window, span=(0.0, stop) if t0 >= stop else (t0, min(t1, stop)))


def _one(job, bundle, saving: bool) -> float:
    if not saving:
        return _without_savings(job, bundle)
    t0 = time.process_time()
    rec = sweep.run_job(job, bundle)
    cpu = time.process_time() - t0
    assert rec["status"] == "complete", rec["message"]
    return cpu


#: what a process keeps between runs: set aside while a run without the savings runs, so
#: that the runs with them, interleaved, find what their previous run left (as in a worker)
_KEPT_STATE = (
    contract._DESCRIPTIONS,
    contract._CHECKS,
    filehash._DIGESTS,
    instances._KEPT,
    unpacked._FREE,
)


def _without_savings(job, bundle) -> float:
    kept = [dict(d) for d in _KEPT_STATE]
    for d in _KEPT_STATE:
        d.clear()
    api._versions_once.cache_clear()
    saved = libinfo.may_run_python, contract._kept_description
    instances.ENABLED = False
    filehash.PERSISTENT = False
    libinfo.may_run_python = lambda library: True
    contract._kept_description = lambda digest: None
    try:
        t0 = time.process_time()
        rec = sweep.run_job(job, bundle)
        cpu = time.process_time() - t0
    finally:
        libinfo.may_run_python, contract._kept_description = saved
        instances.ENABLED = True
        filehash.PERSISTENT = True
        instances.free_all()
        unpacked.remove_free()
        for d, before in zip(_KEPT_STATE, kept, strict=True):
            d.clear()
            d.update(before)
    assert rec["status"] == "complete", rec["message"]
    return cpu


def main(runs: int) -> dict:
    heap.keep_freed_memory()  # as a sweep's worker runs (pool._worker_init), for both columns
    out = {}
    spec = _spec()
    jobs, _values, _screens = sweep.jobs_of(spec)
    shipped = list(spec.windows)
    for stop in (200.0, 20.0):
        spec.stop_time = stop
        spec.windows = [_inside(w, stop) for w in shipped]
        bundle = sweep.make_bundle(spec)
        loop = []
        real_simulate = api.simulate

        def timed_simulate(*a, _real=real_simulate, _loop=loop, **k):
            rec = _real(*a, **k)
            _loop.append(rec.loop_cpu_seconds)
            return rec

        api.simulate = timed_simulate
        try:
            sweep.run_job(jobs[0], bundle)  # warm: imports, caches
            new, old, stepping = [], [], []
            i = 0
            while len(new) < runs:  # blocks of runs with the savings and without, in turn
                block = [jobs[(i + j) % len(jobs)] for j in range(min(BLOCK, runs - len(new)))]
                i += len(block)
                _one(block[0], bundle, True)  # loads again what the block without unloaded: not counted
                del loop[:]
                new += [_one(job, bundle, True) for job in block]
                stepping += loop  # the stepping of the runs counted
                old += [_one(job, bundle, False) for job in block]
        finally:
            api.simulate = real_simulate
        step = statistics.median(stepping)
        key = f"{stop:g}s"
        out[f"run_cpu_ms_{key}"] = round(1e3 * statistics.median(new), 1)
        out[f"run_cpu_ms_{key}_before"] = round(1e3 * statistics.median(old), 1)
        out[f"stepping_cpu_ms_{key}"] = round(1e3 * step, 1)
        out[f"run_over_stepping_{key}"] = round(statistics.median(new) / step, 2)
        out[f"run_over_stepping_{key}_before"] = round(statistics.median(old) / step, 2)
    return out


if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=16)
    print(json.dumps(main(ap.parse_args().runs)))
