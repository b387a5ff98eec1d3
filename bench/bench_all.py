"""Benchmark of issue 22 (``make bench``): every throughput figure in one run, in a few
minutes on two cores, as a short table and then ONE JSON line.

    python bench/bench_all.py [--seconds 200] [--pythonfmu-seconds 40] [--repeats 9]
                              [--sweep-runs 16] [--rss-stops 2000 20000] [--no-libcosim]
                              [--sweeps 5] [--no-sweep]

Stepping (CPU time of the loop alone, per pair, tracking_gust, 10 ms Gauss-Seidel):

- ``c_loop``: ``bench/c_loop.c``, compiled with :func:`helicosim.toolchain.cached_build`:
  a C program with no Python in it that dlopens the pair's two linux64 binaries (unpacked
  into a temporary folder), wires them as ``systems/closed_loop*.toml`` says, reads the
  scenario sampled on the step grid from a file of doubles and times its loop with
  ``CLOCK_THREAD_CPUTIME_ID``; its record of the 8 exchanged values is compared bit for bit
  with ``harness.run`` of the same length (``c_loop_record_identical``);
- ``python_floor``: :func:`bench_loop.floor_loop` (the FMI calls alone from Python);
- ``harness_c``: :func:`bench_loop.harness_loop` (``helicosim.harness.run``, the C loop);
- ``harness_python``: the same in a child process with ``HELICOSIM_LOOP=python``;
- ``libcosim``: :func:`bench_loop.libcosim_loop` (libcosimpy in a child process).

Runs: :func:`bench_runs.main` (CPU per sweep run of 200 s and 20 s, with the per-process
savings and without them, and the stepping CPU inside); the peak RSS of
``helicosim run tracking_gust --fmus native --stop-time T``; the CPU time of
``helicosim --version`` and of ``helicosim run tracking_gust --fmus native``; the CPU time
of ``helicosim sweep`` of the shipped robustness spec (``--jobs 2``, ``--sweeps`` times),
each against its floor: the same runs in the pure C loop (each with the start values and
scenario factors its sweep job sets: ``c_loop ... RUNS STARTS``; one job's record is
compared bit for bit with its run in the harness), two processes at a time as the sweep's
two workers, their loops' CPU measured just before and just after it; the median ratio
counts; the ratio to the floor at the components' own start values is reported beside it;
one more sweep with timers inside says where its CPU went (:mod:`sweep_parts`). The
issue's 7 s for 128 runs was 1.38x the floor of then, 128 runs at one C loop's 1.98
us/step; two C loops at a time run at the speed of one within this machine's noise (four
alternations: 0.90x to 1.23x, median 1.01x); the
CPU of ``import numpy, fmpy.fmi2`` (what every run imports first: the floor of the run
command's CPU); the 20k-row scenario's parse (:mod:`bench_scenario`).
Each command runs in a fresh Python process that runs it as its only child and reports
``resource.getrusage(RUSAGE_CHILDREN)`` (user + sys CPU, ``ru_maxrss``: the command's
workers included).

Every measurement except the peak RSS (one run) and the shipped sweep is repeated ``--repeats``
times, interleaved (every measurement once per round), and the medians are reported; the
two stepping ratios of the targets are the medians of their rounds' ratios (the harness's C
loop is timed right after the pure C loop in each round). The
JSON line holds the figures, the settings and ``targets``: each of the issue's targets
with the measured value and whether it is met.
"""

from __future__ import annotations

import argparse
import copy
import dataclasses
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import bench_loop
import bench_runs
import bench_scenario
import numpy as np
from fmpy import extract, read_model_description

from helicosim import harness
from helicosim.paths import default_system
from helicosim.scenarios import library
from helicosim.toolchain import cached_build

HERE = Path(__file__).resolve().parent
BIN = Path(sys.executable).parent
#: the order of c_loop.c's value references: plant outputs, controller inputs and outputs, plant inputs
VR_ORDER = [
    ("plant", bench_loop.MEAS),
    ("controller", bench_loop.MEAS + bench_loop.REFS),
    ("controller", ["Vf", "Vb"]),
    ("plant", ["Vf", "Vb"] + bench_loop.DIST),
]
RECORD = [f"plant.{m}" for m in bench_loop.MEAS] + ["controller.Vf", "controller.Vb"]
#: runs ``argv[1:]`` as its only child, prints its exit status, CPU seconds and peak RSS [KiB]
USAGE = (
    "import json, resource, subprocess, sys\n"
    "p = subprocess.run(sys.argv[1:], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)\n"
    "r = resource.getrusage(resource.RUSAGE_CHILDREN)\n"
    "print(json.dumps([p.returncode, r.ru_utime + r.ru_stime, r.ru_maxrss, p.stderr[-2000:]]))\n"
)
#: the Python loop of the harness in a child process: a warm-up run, then the measured one
PY_LOOP = (
    "import sys; sys.path.insert(0, sys.argv[1]); import bench_loop\n"
    "bench_loop.harness_loop(sys.argv[2], 2.0)\n"
    "print(bench_loop.harness_loop(sys.argv[2], float(sys.argv[3])))\n"
)


class CLoop:
    """One pair's binaries unpacked, the scenario file written and ``c_loop`` built."""

    def __init__(self, pair: str, seconds: float, tmp: Path):
        self.exe = cached_build(HERE / "c_loop.c", "c_loop", shared=False, libs=("-ldl",))
        self.n = int(round(seconds / bench_loop.H))
        self.tmp = tmp
        self.args: list[str] = []
        vrs: dict[str, dict[str, int]] = {}
        #: {(component, variable): (value reference, type letter R/I/B)}: a run's start values
        self.variables: dict[tuple[str, str], tuple[int, str]] = {}
        for name, fmu in bench_loop.fmu_paths(pair).items():
            md = read_model_description(str(fmu))
            vrs[name] = {v.name: v.valueReference for v in md.modelVariables}
            self.variables.update(((name, v.name), (v.valueReference, v.type[0])) for v in md.modelVariables)
            where = Path(extract(str(fmu), unzipdir=str(tmp / f"{pair}_{name}")))
            so = where / "binaries" / "linux64" / f"{md.coSimulation.modelIdentifier}.so"
            self.args += [name, str(so), md.guid, (where / "resources").as_uri()]
        c, p = self.args.index("controller"), self.args.index("plant")
        self.args = self.args[c + 1 : c + 4] + self.args[p + 1 : p + 4]
        self.vrs = ",".join(str(vrs[comp][v]) for comp, names in VR_ORDER for v in names)
        self.scenario = tmp / f"{pair}_scenario.bin"
        np.ascontiguousarray(bench_loop.scenario_grid(seconds)[: self.n], dtype="<f8").tofile(self.scenario)
        self.record = tmp / f"{pair}_record.bin"

    def command(self, record: Path | None = None, runs: int = 1, starts: Path | None = None) -> list[str]:
        cmd = [
            str(self.exe),
            *self.args,
            self.vrs,
            str(self.scenario),
            str(self.n),
            str(record or self.record),
        ]
        return cmd + ([str(runs)] if runs != 1 or starts else []) + ([str(starts)] if starts else [])

    def write_starts(self, path: Path, sweep_jobs: list) -> Path:
        """c_loop's STARTS file: one line per sweep job, its start values (``Job.start``)
        and its scenario factors (``Job.scale``), as the job's run sets them."""
        columns = bench_loop.REFS + bench_loop.DIST
        lines = []
        for job in sweep_jobs:
            items = []
            for (comp, var), value in job.start:
                vr, kind = self.variables[(comp, var)]
                items.append(f"{comp[0]}:{kind}:{vr}:{float(value)!r}")
            items += [f"s:{columns.index(col)}:{float(f)!r}" for col, f in job.scale]
            lines.append(" ".join(items) + "\n")
        path.write_text("".join(lines))
        return path

    @staticmethod
    def _us_per_step(proc) -> float:
        out, err = (
            proc.communicate(timeout=600)
            if isinstance(proc, subprocess.Popen)
            else (proc.stdout, proc.stderr)
        )
        if proc.returncode != 0 or not out.startswith("us_per_step "):
            raise RuntimeError(f"c_loop failed (exit {proc.returncode}): {err[-2000:]}")
        return float(out.split()[1])

    def run(self) -> float:
        """µs per step of the C loop (raises RuntimeError with its complaint)."""
        return self._us_per_step(subprocess.run(self.command(), capture_output=True, text=True, timeout=600))

    def runs_in_parallel(self, runs: int, jobs: int, sweep_jobs: list | None = None) -> float:
        """CPU seconds of the loops of ``runs`` runs of the C loop, ``jobs`` processes at a
        time (each its share of the runs one after another), as a sweep's workers run them;
        with ``sweep_jobs`` (``runs`` of them), each run sets what that job sets: the same
        plants and controllers (process i runs jobs i, i + jobs, ...)."""
        shares = [runs // jobs + (1 if i < runs % jobs else 0) for i in range(jobs)]
        starts = [
            self.write_starts(self.tmp / f"starts_{i}.txt", sweep_jobs[i::jobs]) if sweep_jobs else None
            for i in range(jobs)
        ]
        procs = [
            (k, subprocess.Popen(
                self.command(self.tmp / f"record_{i}.bin", k, starts[i]),
                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
            ))
            for i, k in enumerate(shares) if k
        ]  # fmt: skip
        return sum(self._us_per_step(p) * 1e-6 * self.n * k for k, p in procs)

    def identical_to_sweep_run(self, spec, job) -> bool:
        """The C loop's record of one sweep job (its start values and scenario factors)
        equals the columns of the job's run in the harness bit for bit (rows 1 .. n)."""
        from helicosim.harness.batch import sweep  # noqa: PLC0415

        self._us_per_step(subprocess.run(
            self.command(self.record, 1, self.write_starts(self.tmp / "starts_check.txt", [job])),
            capture_output=True, text=True, timeout=600,
        ))  # fmt: skip
        mine = np.fromfile(self.record, dtype="<f8").reshape(self.n, len(RECORD))
        bundle = sweep.make_bundle(spec)
        system = copy.copy(bundle.system)  # with its FMUs where the job's run finds them
        system.components = {
            name: dataclasses.replace(c, fmu=sweep.materialize(bundle, str(c.fmu)))
            for name, c in bundle.system.components.items()
        }
        res = harness.run(
            sweep.materialize(bundle, bundle.scenarios[job.scenario]),
            system=system,
            set_values=dict(job.start),
            stop_time=bundle.stop_time,
            window=bundle.windows[0][1],
            scenario_scale=dict(job.scale),
        )
        theirs = res.data[1 : self.n + 1, [res.columns.index(c) for c in RECORD]]
        return theirs.shape == mine.shape and bool(
            np.array_equal(theirs.view(np.uint64), mine.view(np.uint64))
        )

    def identical_to_harness(self, pair: str, seconds: float) -> bool:
        """The C loop's record equals ``harness.run``'s columns bit for bit (rows 1 .. n)."""
        self.run()
        mine = np.fromfile(self.record, dtype="<f8").reshape(self.n, len(RECORD))
        res = harness.run(
            bench_loop.SCENARIO,
            system=default_system(bench_loop.PAIRS[pair]),
            stop_time=seconds,
            window=(0.0, seconds),
        )
        theirs = res.data[1 : self.n + 1, [res.columns.index(c) for c in RECORD]]
        return theirs.shape == mine.shape and bool(
            np.array_equal(theirs.view(np.uint64), mine.view(np.uint64))
        )


def usage(cmd: list[str], env: dict | None = None) -> tuple[float, int]:
    """CPU seconds (user + sys) and peak RSS [KiB] of ``cmd`` in a fresh parent process."""
    proc = subprocess.run(
        [sys.executable, "-c", USAGE, *cmd], capture_output=True, text=True, env=env, timeout=900
    )
    if proc.returncode != 0:
        raise RuntimeError(f"usage probe failed: {proc.stderr[-2000:]}")
    rc, cpu, rss, err = json.loads(proc.stdout.strip().splitlines()[-1])
    if rc != 0:
        raise RuntimeError(f"{' '.join(cmd)} exited {rc}: {err}")
    return float(cpu), int(rss)


def harness_python(pair: str, seconds: float) -> float:
    """Loop CPU seconds of the harness's Python loop (HELICOSIM_LOOP=python, child process)."""
    env = dict(os.environ, HELICOSIM_LOOP="python")
    proc = subprocess.run(
        [sys.executable, "-c", PY_LOOP, str(HERE), pair, repr(seconds)],
        capture_output=True,
        text=True,
        env=env,
        timeout=900,
    )
    if proc.returncode != 0:
        raise RuntimeError(f"harness Python loop failed: {proc.stderr[-2000:]}")
    return float(proc.stdout.strip().splitlines()[-1])


def helicosim_run(out: Path, stop: float | None = None) -> list[str]:
    cmd = [
        str(BIN / "helicosim"),
        "run",
        bench_loop.SCENARIO,
        "--fmus",
        "native",
        "--out",
        str(out),
        "--force",
    ]
    return cmd + (["--stop-time", repr(stop)] if stop is not None else [])


def stepping_tasks(pairs: dict[str, float], tmp: Path, libcosim: bool) -> dict[str, Callable[[], float]]:
    """name -> a callable returning µs per step, for every master of every pair."""
    tasks: dict[str, Callable[[], float]] = {}
    for pair, seconds in pairs.items():
        n = int(round(seconds / bench_loop.H))
        paths = bench_loop.fmu_paths(pair)
        c = CLoop(pair, seconds, tmp)
        # the harness's C loop right after the pure C loop: their ratio is taken per round
        tasks[f"{pair}/c_loop"] = c.run
        tasks[f"{pair}/harness_c"] = lambda q=pair, s=seconds, n=n: 1e6 * bench_loop.harness_loop(q, s) / n
        tasks[f"{pair}/python_floor"] = lambda p=paths, s=seconds, n=n: 1e6 * bench_loop.floor_loop(p, s) / n
        tasks[f"{pair}/harness_python"] = lambda q=pair, s=seconds, n=n: 1e6 * harness_python(q, s) / n
        if libcosim:
            tasks[f"{pair}/libcosim"] = lambda p=paths, s=seconds, n=n: _libcosim(p, s, n)
    return tasks


def _libcosim(paths: dict, seconds: float, n: int) -> float:
    t = bench_loop.libcosim_loop(paths, seconds)
    if t is None:
        raise RuntimeError("libcosimpy is not installed")
    return 1e6 * t / n


#: what every run imports before it does anything: the Python start, NumPy and fmpy (its
#: FMI classes), OpenBLAS on one thread as the helicosim command runs it
IMPORT_FLOOR = [sys.executable, "-c", "import numpy, fmpy.fmi2"]


def command_tasks(tmp: Path) -> dict[str, Callable[[], float]]:
    """name -> a callable returning CPU seconds of a helicosim command (and of the imports
    every run makes first: ``import_floor_cpu_s``)."""
    floor_env = dict(os.environ, OPENBLAS_NUM_THREADS="1")
    return {
        "version_cpu_s": lambda: usage([str(BIN / "helicosim"), "--version"])[0],
        "run_tracking_gust_native_cpu_s": lambda: usage(helicosim_run(tmp / "run_cpu"))[0],
        "import_floor_cpu_s": lambda: usage(IMPORT_FLOOR, env=floor_env)[0],
    }


def interleaved(tasks: dict[str, Callable[[], float]], repeats: int) -> dict[str, dict]:
    """Every task once per round, ``repeats`` rounds: median, min, max, repeats and the
    values in round order."""
    got: dict[str, list[float]] = {name: [] for name in tasks}
    for _ in range(repeats):
        for name, fn in tasks.items():
            got[name].append(fn())
    return {
        k: {"median": statistics.median(v), "min": min(v), "max": max(v), "repeats": len(v), "values": v}
        for k, v in got.items()
    }


def round_ratio(measured: dict, a: str, b: str) -> float:
    """The median over the rounds of ``a / b``, both measured in the same round one after the
    other (this machine's speed drifts within minutes: a ratio of two medians taken minutes
    apart carries that drift)."""
    return statistics.median(x / y for x, y in zip(measured[a]["values"], measured[b]["values"], strict=True))


def long_scenario(seconds: float, path: Path) -> Path:
    """The shipped tracking_gust scenario repeated back to back up to ``seconds`` (its 200 s
    period on the same 10 ms grid: the references restart every 200 s), written as a CSV."""
    shipped = library.path(bench_loop.SCENARIO)
    header = shipped.read_text().split("\n", 1)[0]
    period = np.loadtxt(shipped, delimiter=",", skiprows=1)[:-1]
    n = int(round(seconds / bench_loop.H))
    rows = np.tile(period, (n // len(period) + 1, 1))[: n + 1]
    rows[:, 0] = np.arange(n + 1) * bench_loop.H
    path.write_text(header + "\n" + harness.api.format_csv_rows(rows))
    return path


def peak_rss(stops: list[float], tmp: Path) -> dict[str, dict]:
    """Peak RSS [MB] and CPU [s] of ``helicosim run`` over a long tracking_gust, per stop time."""
    out = {}
    for stop in stops:
        csv = long_scenario(stop, tmp / f"tracking_gust_{stop:g}s.csv")
        cmd = helicosim_run(tmp / f"rss_{stop:g}")
        cmd[2] = str(csv)
        cpu, rss = usage(cmd)
        out[f"{stop:g}s"] = {"peak_rss_mb": round(rss / 1024, 1), "cpu_s": round(cpu, 2)}
        shutil.rmtree(tmp / f"rss_{stop:g}", ignore_errors=True)
        csv.unlink()
    return out


#: the issue's sweep target: the shipped 128-run sweep in 7 s of CPU, when its stepping floor
#: (128 runs x 20,000 steps x the pure C loop's 1.98 us/step) was 5.07 s: CPU / floor <= 1.38,
#: kept as a ratio to the floor measured here (the sweep now has 256 runs)
SWEEP_FLOOR_RATIO = round(7.0 / (128 * 20_000 * 1.98e-6), 2)


def shipped_sweep(tmp: Path, sweeps: int, jobs: int = 2) -> dict:
    """CPU [s] of ``helicosim sweep`` of the shipped robustness spec (``--jobs 2``: the
    parent's and its workers' CPU, summary and figures included), ``sweeps`` times, each
    against its own floors, measured just before and just after it (the mean of the two;
    this machine's speed drifts within seconds, a few short C loops around a sweep of several
    seconds did not follow it: ratios from 0.88 to 1.62 in one bench): the same number of
    runs of the same steps in the pure C loop, two processes at a time as the sweep's
    workers, their loops' CPU,

    - ``floor_s``: each run with the sweep's own start values and scenario factors (the same
      plants and controllers: c_loop's STARTS; its record of one job equals that job's run
      bit for bit, ``floor_record_identical``): the target's floor;
    - ``floor_own_start_s``: each run at the components' own start values, as the stepping
      measurement runs them (the floor the issue's 1.98 us/step was measured on; the sweep's
      plants with motor lag take about 6 % more instructions, counted by callgrind).

    Reports each sweep's CPU, floors and ratios and their medians, the floors' speed per
    step, and where one more sweep's CPU went (``parts_over_floor``: :mod:`sweep_parts`, each
    part over that sweep's own floor)."""
    from helicosim.harness.batch import sweep  # noqa: PLC0415 (the spec's runs)
    from helicosim.paths import package_dir  # noqa: PLC0415

    spec_path = package_dir("helicosim.scenarios") / "robustness.toml"
    spec = sweep.load_spec(spec_path)
    runs, _values, _screens = sweep.jobs_of(spec)
    system = sweep.make_bundle(spec).system
    stop = spec.stop_time if spec.stop_time is not None else _last_time(spec.scenarios[0])
    steps = int(round((stop - system.start_time) / system.step))
    (tmp / "sweep_floor").mkdir(exist_ok=True)
    c_loop = CLoop("native", steps * bench_loop.H, tmp / "sweep_floor")
    identical = c_loop.identical_to_sweep_run(spec, runs[len(runs) // 2])

    def floors() -> tuple[float, float]:  # (the sweep's plants, own start values)
        return c_loop.runs_in_parallel(len(runs), jobs, runs), c_loop.runs_in_parallel(len(runs), jobs)

    around = [floors()]
    cpus = []
    for _ in range(sweeps):
        cpu, _rss = usage(
            [
                str(BIN / "helicosim"),
                "sweep",
                str(spec_path),
                "--jobs",
                str(jobs),
                "--out",
                str(tmp / "sweep"),
            ]
        )
        shutil.rmtree(tmp / "sweep", ignore_errors=True)
        cpus.append(cpu)
        around.append(floors())
    mean = [[(around[i][j] + around[i + 1][j]) / 2 for i in range(sweeps)] for j in (0, 1)]
    ratios = [[c / f for c, f in zip(cpus, mean[j], strict=True)] for j in (0, 1)]
    # one more sweep with timers inside (bench/sweep_parts.py), each part over its own floor
    proc = subprocess.run(
        [sys.executable, str(HERE / "sweep_parts.py"), str(spec_path), str(tmp / "sweep_parts"), str(jobs)],
        capture_output=True,
        text=True,
        timeout=900,
    )
    if proc.returncode != 0:
        raise RuntimeError(f"sweep_parts failed: {proc.stderr[-2000:]}")
    around.append(floors())
    shutil.rmtree(tmp / "sweep_parts", ignore_errors=True)
    parts = json.loads(proc.stdout.strip().splitlines()[-1])
    floor = (around[-2][0] + around[-1][0]) / 2
    over = {k: round(v / floor, 3) for k, v in parts.items() if k != "runs"}
    over["total"] = round((parts["parent"] + parts["workers"]) / floor, 3)
    per_step = len(runs) * steps * 1e-6
    return {
        "runs": len(runs),
        "steps_per_run": steps,
        "sweeps": sweeps,
        "jobs": jobs,
        "cpu_s": round(statistics.median(cpus), 2),
        "floor_s": round(statistics.median(mean[0]), 2),
        "floor_us_per_step": round(statistics.median(a for a, _ in around) / per_step, 3),
        "floor_record_identical": identical,
        "ratio": round(statistics.median(ratios[0]), 3),
        "ratios": [round(r, 3) for r in ratios[0]],
        "floor_own_start_s": round(statistics.median(mean[1]), 2),
        "floor_own_start_us_per_step": round(statistics.median(b for _, b in around) / per_step, 3),
        "ratio_own_start": round(statistics.median(ratios[1]), 3),
        "ratios_own_start": [round(r, 3) for r in ratios[1]],
        "parts_over_floor": over,
    }


def _last_time(scenario: str) -> float:
    """The last row's time of a shipped scenario (a sweep without a stop time runs to it)."""
    last = library.path(scenario).read_text().rstrip("\n").rsplit("\n", 1)[-1]
    return float(last.split(",", 1)[0])


def target(value: float, limit: float) -> dict:
    return {"value": value, "target": f"<= {limit:g}", "met": bool(value <= limit)}


def targets(
    stepping: dict, runs: dict, rss: dict, commands: dict, stops: list[float], sweep_cpu: dict, parse: dict
) -> dict:
    """The issue's targets, each with the value measured in this run."""
    out = {}
    if "native/c_loop" in stepping:
        ratio = round_ratio(stepping, "native/harness_c", "native/c_loop")
        out["native harness_c / c_loop"] = target(round(ratio, 3), 1.15)
    if "pythonfmu/c_loop" in stepping:  # the pythonfmu pair in a C host against the harness
        ratio = round_ratio(stepping, "pythonfmu/c_loop", "pythonfmu/harness_c")
        out["pythonfmu c_loop / harness_c"] = target(round(ratio, 3), 1.2)
    out["sweep run / stepping, 200 s"] = target(runs["run_over_stepping_200s"], 1.3)
    out["sweep run / stepping, 20 s"] = target(runs["run_over_stepping_20s"], 2.0)
    big, small = f"{max(stops):g}s", f"{min(stops):g}s"
    if big in rss:
        out[f"peak RSS {big} [MB]"] = target(rss[big]["peak_rss_mb"], 300.0)
    if big in rss and small in rss and big != small:
        r = rss[small]["peak_rss_mb"] / rss[big]["peak_rss_mb"]
        out[f"peak RSS {small} / {big} (within 10 %)"] = {
            "value": round(r, 3),
            "target": "0.9 .. 1.1",
            "met": bool(abs(r - 1.0) <= 0.1),
        }
    if sweep_cpu:  # the median of the sweeps' ratios, each to its own floor
        out["shipped sweep CPU / its pure C loop floor"] = target(sweep_cpu["ratio"], SWEEP_FLOOR_RATIO)
        out["shipped sweep CPU / its pure C loop floor"]["own_start_values"] = sweep_cpu["ratio_own_start"]
    out["20k-row scenario parse [ms]"] = target(parse["parse_ms"], 25.0)
    out["helicosim --version CPU [s]"] = target(round(commands["version_cpu_s"]["median"], 3), 0.1)
    run_cpu = target(round(commands["run_tracking_gust_native_cpu_s"]["median"], 3), 0.4)
    run_cpu["import_floor_s"] = round(commands["import_floor_cpu_s"]["median"], 3)
    out["helicosim run tracking_gust --fmus native CPU [s]"] = run_cpu
    return out


def warm_up(pairs: dict[str, float]) -> None:
    """Imports, first instantiations, the compiled loops: outside every measurement."""
    for pair in pairs:
        bench_loop.floor_loop(bench_loop.fmu_paths(pair), 2.0)
        bench_loop.harness_loop(pair, 2.0)


def table(result: dict) -> str:
    lines = [f"{'master':<26}" + "".join(f"{p:>12}" for p in result["settings"]["pair_seconds"])]
    masters = ["c_loop", "python_floor", "harness_c", "harness_python", "libcosim"]
    for m in masters:
        cells = [result["stepping_us_per_step"].get(p, {}).get(m) for p in result["settings"]["pair_seconds"]]
        lines.append(f"{m + ' [us/step]':<26}" + "".join(f"{c:>12.2f}" if c else f"{'-':>12}" for c in cells))
    r = result["sweep_runs"]
    for s in ("200s", "20s"):
        lines.append(
            f"sweep run {s:>4}: {r[f'run_cpu_ms_{s}']} ms CPU, stepping {r[f'stepping_cpu_ms_{s}']} ms"
            f" ({r[f'run_over_stepping_{s}']}x; without the per-process savings {r[f'run_cpu_ms_{s}_before']} ms)"
        )
    for s, v in result["peak_rss"].items():
        lines.append(f"helicosim run, {s:>7}: peak RSS {v['peak_rss_mb']} MB, {v['cpu_s']} s CPU")
    for k, v in result["commands_cpu_s"].items():
        lines.append(f"{k}: {v} s CPU (median)")
    sw = result["shipped_sweep"]
    if sw:
        lines.append(
            f"shipped sweep: {sw['runs']} runs of {sw['steps_per_run']} steps, {sw['cpu_s']} s CPU"
            f" (floor: the same runs in the pure C loop, {sw['jobs']} at a time, {sw['floor_us_per_step']} us/step,"
            f" {sw['floor_s']} s, record identical {sw['floor_record_identical']}; medians"
            f" of {sw['sweeps']}, ratios {', '.join(map(str, sw['ratios']))})"
        )
        lines.append(
            f"shipped sweep over the floor at the components' own start values ({sw['floor_own_start_us_per_step']}"
            f" us/step, {sw['floor_own_start_s']} s): {sw['ratio_own_start']}"
            f" (ratios {', '.join(map(str, sw['ratios_own_start']))})"
        )
        parts = ", ".join(f"{k} {v}" for k, v in sw["parts_over_floor"].items())
        lines.append(f"shipped sweep, one more with timers, over its floor: {parts}")
    p = result["scenario_parse"]
    lines.append(
        f"scenario parse, {p['scenario_rows']} rows: {p['parse_ms']} ms CPU (cell walk {p['cell_walk_ms']} ms)"
    )
    for k, v in result["targets"].items():
        lines.append(f"target {k}: {v['value']} ({v['target']}) {'met' if v['met'] else 'MISSED'}")
    lines.append(f"wall time {result['wall_s']} s")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=200.0, help="native pair's run length [s]")
    ap.add_argument("--pythonfmu-seconds", type=float, default=40.0, help="pythonfmu pair's run length [s]")
    ap.add_argument(
        "--repeats",
        type=int,
        default=9,
        help="rounds of the interleaved measurements (medians of their values and ratios)",
    )
    ap.add_argument("--sweep-runs", type=int, default=16, help="sweep runs per length (bench_runs)")
    ap.add_argument("--rss-stops", type=float, nargs="+", default=[2000.0, 20000.0])
    ap.add_argument("--no-libcosim", action="store_true")
    ap.add_argument("--no-sweep", action="store_true", help="leave out the shipped sweep's CPU")
    ap.add_argument("--sweeps", type=int, default=5, help="shipped sweeps (each against its own floor)")
    a = ap.parse_args(argv)
    wall = time.perf_counter()
    pairs = {"native": a.seconds, "pythonfmu": a.pythonfmu_seconds}
    tmp = Path(tempfile.mkdtemp(prefix="bench_all_"))
    try:
        warm_up(pairs)
        loops = {pair: CLoop(pair, s, tmp) for pair, s in pairs.items()}
        identical = {pair: c.identical_to_harness(pair, pairs[pair]) for pair, c in loops.items()}
        tasks = stepping_tasks(pairs, tmp, not a.no_libcosim) | command_tasks(tmp)
        measured = interleaved(tasks, a.repeats)
        runs = bench_runs.main(a.sweep_runs)
        rss = peak_rss(a.rss_stops, tmp)
        sweep_cpu = {} if a.no_sweep else shipped_sweep(tmp, a.sweeps)
        parse = bench_scenario.main(a.repeats)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    stepping: dict[str, dict] = {}
    for name, v in measured.items():
        if "/" in name:
            pair, master = name.split("/")
            stepping.setdefault(pair, {})[master] = round(v["median"], 3)
    commands = {k: round(v["median"], 3) for k, v in measured.items() if "/" not in k}
    flat = {k: v for k, v in measured.items() if "/" in k}
    result = {
        "stepping_us_per_step": stepping,
        "c_loop_record_identical": identical,
        "sweep_runs": runs,
        "peak_rss": rss,
        "commands_cpu_s": commands,
        "shipped_sweep": sweep_cpu,
        "scenario_parse": parse,
        "targets": targets(flat, runs, rss, measured, a.rss_stops, sweep_cpu, parse),
        "settings": {
            "scenario": bench_loop.SCENARIO,
            "pair_seconds": pairs,
            "repeats": a.repeats,
            "sweep_runs": a.sweep_runs,
            "rss_stop_times_s": a.rss_stops,
            "rss_repeats": 1,
            "cpus": os.cpu_count(),
        },
    }
    result["wall_s"] = round(time.perf_counter() - wall, 1)
    print(table(result))
    print(json.dumps(result))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
