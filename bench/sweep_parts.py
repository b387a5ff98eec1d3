"""Where a sweep's CPU goes: ``helicosim sweep SPEC --jobs N --out OUT`` run in this process
(the command's own ``main``), with timers around each job of the workers, its stepping loop
and its window metrics. Prints one JSON line of CPU seconds:

- ``parent``: the sweep's own process (imports, sampling, the pool's bookkeeping, the
  records written, the table, the summary and its figures);
- ``workers``: the worker processes, of which
  - ``stepping``: the runs' stepping loops (``RunRecord.loop_cpu_seconds``),
  - ``window_metrics``: the metrics of the sweep's windows,
  - ``runs_rest``: the rest of each job (its preparation, the record's checks, the result),
  - ``outside_jobs``: a worker's start, its waits for jobs and its exit.

The timers add a few microseconds to a job of about 50 ms. Each record written gets a key
``_bench`` with the job's figures (OUT is a scratch folder).

    .venv/bin/python bench/sweep_parts.py SPEC OUT [JOBS]
"""

from __future__ import annotations

import json
import resource
import shutil
import sys
import time
from pathlib import Path


def main(spec: str, out: str, jobs: int = 2) -> dict:
    from helicosim.__main__ import main as helicosim  # noqa: PLC0415 (the command measured)
    from helicosim.harness import api  # noqa: PLC0415
    from helicosim.harness.batch import sweep  # noqa: PLC0415

    run_job, simulate, window_metrics = sweep.run_job, api.simulate, sweep.window_metrics
    last: dict[str, float] = {}

    def timed_simulate(*a, **k):
        rec = simulate(*a, **k)
        last["stepping"] = rec.loop_cpu_seconds
        return rec

    def timed_metrics(*a, **k):
        t = time.process_time()
        try:
            return window_metrics(*a, **k)
        finally:
            last["window_metrics"] = time.process_time() - t

    def timed_job(job, bundle):
        last.clear()
        t = time.process_time()
        rec = run_job(job, bundle)
        rec["_bench"] = [time.process_time() - t, last.get("stepping", 0.0), last.get("window_metrics", 0.0)]
        return rec

    api.simulate, sweep.window_metrics, sweep.run_job = timed_simulate, timed_metrics, timed_job
    shutil.rmtree(out, ignore_errors=True)
    try:
        helicosim(["sweep", spec, "--jobs", str(jobs), "--out", out])
    except SystemExit as exc:
        if exc.code not in (0, None):
            raise RuntimeError(f"helicosim sweep exited {exc.code}") from None
    me = resource.getrusage(resource.RUSAGE_SELF)
    kids = resource.getrusage(resource.RUSAGE_CHILDREN)
    parts = [json.loads(p.read_text())["_bench"] for p in Path(out, "runs").glob("*.json")]
    job, stepping, metrics = (sum(p[i] for p in parts) for i in range(3))
    workers = kids.ru_utime + kids.ru_stime
    return {
        "runs": len(parts),
        "parent": round(me.ru_utime + me.ru_stime, 3),
        "workers": round(workers, 3),
        "stepping": round(stepping, 3),
        "window_metrics": round(metrics, 3),
        "runs_rest": round(job - stepping - metrics, 3),
        "outside_jobs": round(workers - job, 3),
    }


if __name__ == "__main__":
    args = sys.argv[1:]
    if len(args) not in (2, 3):
        sys.exit(__doc__)
    print(json.dumps(main(args[0], args[1], int(args[2]) if len(args) == 3 else 2)))
