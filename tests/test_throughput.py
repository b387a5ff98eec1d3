"""The per-run savings keep every record: garbage is collected at an instance's close only
where the FMU can hold Python objects, and the records are the same either way."""

from __future__ import annotations

import gc
import os
import statistics
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

from helicosim import harness
from helicosim.harness.engine import loop as master
from helicosim.harness.fmi import libinfo
from helicosim.paths import default_system

pytestmark = pytest.mark.integration


def _binary(fmu: Path, tmp_path: Path) -> Path:
    with zipfile.ZipFile(fmu) as z:
        z.extractall(tmp_path)
    return next(p for p in tmp_path.glob("binaries/*linux*/*.so") if "_pythonfmu" not in p.name)


@pytest.mark.parametrize("variant, expected", [("native", False), ("fmi3", False), ("python", True)])
def test_which_binaries_may_run_python(variant_fmus, variant, expected, tmp_path):
    for fmu in variant_fmus[variant].values():
        assert libinfo.may_run_python(_binary(fmu, tmp_path / fmu.stem)) is expected


def test_not_elf_counts_as_running_python(tmp_path):
    lib = tmp_path / "lib.dylib"
    lib.write_bytes(b"\xcf\xfa\xed\xfe" + bytes(64))
    assert libinfo.may_run_python(lib) is True
    assert libinfo.may_run_python(tmp_path / "absent.so") is True


@pytest.mark.parametrize("variant, collects", [("native", False), ("python", True)])
def test_close_collects_only_where_python_lives(variant_fmus, variant, collects, monkeypatch):
    from helicosim.harness.engine import reuse as instances

    monkeypatch.setattr(instances, "ENABLED", False)
    instances.free_all()
    calls = []
    real = gc.collect
    monkeypatch.setattr(master.gc, "collect", lambda *a: calls.append(1) or real(*a))
    res = harness.run("tracking_gust", system=default_system(variant), stop_time=2.0, window=(0.0, 2.0))
    assert res.ok
    assert bool(calls) is collects


def test_native_record_same_with_and_without_the_collection(variant_fmus, monkeypatch):
    from helicosim.harness.engine import reuse as instances

    monkeypatch.setattr(instances, "ENABLED", False)
    instances.free_all()
    system = default_system("native")
    plain = harness.run("tracking_gust", system=system, stop_time=20.0, window=(0.0, 20.0))
    monkeypatch.setattr(libinfo, "may_run_python", lambda library: True)
    collected = harness.run("tracking_gust", system=system, stop_time=20.0, window=(0.0, 20.0))
    assert plain.columns == collected.columns
    assert np.array_equal(plain.data.view(np.int64), collected.data.view(np.int64))


def _digest(res) -> bytes:
    return np.ascontiguousarray(res.data).tobytes()


def test_native_folders_are_reused_and_give_the_same_record(variant_fmus, monkeypatch):
    from helicosim.harness.engine import reuse as instances
    from helicosim.harness.fmi import unpacked

    monkeypatch.setattr(instances, "ENABLED", False)  # folders alone (no instance kept)
    instances.free_all()
    system = default_system("native")
    unpacked.remove_free()
    extracted = []
    real = unpacked.extract
    monkeypatch.setattr(unpacked, "extract", lambda p, **kw: extracted.append(p) or real(p, **kw))
    first = harness.run("tracking_gust", system=system, stop_time=20.0, window=(0.0, 20.0))
    assert len(extracted) == 2 and sum(len(v) for v in unpacked._FREE.values()) == 2
    again = harness.run("tracking_gust", system=system, stop_time=20.0, window=(0.0, 20.0))
    assert len(extracted) == 2  # the second run unpacked nothing
    unpacked.remove_free()
    fresh = harness.run("tracking_gust", system=system, stop_time=20.0, window=(0.0, 20.0))
    assert len(extracted) == 4
    assert _digest(first) == _digest(again) == _digest(fresh)


@pytest.mark.parametrize("variant", ["python", "native", "fmi3"])
def test_a_run_unpacks_its_own_platforms_binaries_and_no_sources(variant_fmus, variant, tmp_path):
    from helicosim.harness.fmi import unpacked

    fmu = variant_fmus[variant]["plant"]
    extra = tmp_path / "Extra.fmu"  # the FMU with documentation and another platform's binary
    with zipfile.ZipFile(fmu) as src, zipfile.ZipFile(extra, "w") as dst:
        for item in src.infolist():
            dst.writestr(item, src.read(item))
        dst.writestr("documentation/index.html", "<html></html>")
        dst.writestr("binaries/riscv64-linux/Heli3Dof.so", b"not for this machine")
        names = dst.namelist()
    taken = unpacked.take(extra)
    folder = Path(taken)
    try:
        got = sorted(str(p.relative_to(folder)) for p in folder.rglob("*") if p.is_file())
    finally:
        unpacked.give_back(taken, None, reusable=False)
    own = ("binaries/linux64/", "binaries/x86_64-linux/")
    expected = sorted(
        n
        for n in names
        if not n.endswith("/")
        and not n.startswith(("sources/", "documentation/"))
        and (not n.startswith("binaries/") or n.startswith(own))
    )
    assert got == expected
    assert "modelDescription.xml" in got and any(n.startswith(own) for n in got)
    assert not any(n.startswith(("sources/", "documentation/", "binaries/riscv64")) for n in got)
    if variant == "python":
        assert any(n.startswith("resources/") for n in got)


def test_pythonfmu_folders_are_not_kept(variant_fmus):
    from helicosim.harness.fmi import unpacked

    unpacked.remove_free()
    # what earlier tests of this worker keep (instances of native FMUs kept for reuse hold
    # their folders) is not this run's
    taken = set(unpacked._TAKEN)
    res = harness.run("tracking_gust", system=default_system("python"), stop_time=1.0, window=(0.0, 1.0))
    assert res.ok and not any(unpacked._FREE.values()) and set(unpacked._TAKEN) == taken


def test_a_loaded_library_is_seen_as_loaded(variant_fmus, tmp_path):
    import ctypes

    from helicosim.harness.fmi import unpacked

    lib = _binary(variant_fmus["native"]["plant"], tmp_path)
    assert not unpacked.still_loaded(str(lib))
    handle = ctypes.CDLL(str(lib))
    assert unpacked.still_loaded(str(lib))
    del handle


def test_results_csv_in_blocks_is_the_whole_text(tmp_path, monkeypatch):
    from helicosim.harness import api

    rng = np.random.default_rng(7)
    data = rng.normal(size=(1000, 5)) * 10.0 ** rng.integers(-300, 300, size=(1000, 5))
    data[17, 2], data[500, 0], data[999, 4] = np.nan, np.inf, -0.0
    res = api.RunResult(columns=list("abcde"), data=data, metrics={}, manifest={}, status="complete")
    whole = "a,b,c,d,e\n" + api.format_csv_rows(data)
    for block in (1, 7, 64, 4096):
        monkeypatch.setattr(api, "CSV_BLOCK_ROWS", block)
        api.write_results(res, tmp_path / str(block))
        assert (tmp_path / str(block) / "results.csv").read_text() == whole


@pytest.mark.parametrize("width", [1, 2, 5, 30])
def test_csv_rows_are_orjsons_digits_row_by_row_and_reprs_for_a_row_with_non_finite_values(width):
    """Each finite row is orjson's formatting of that row alone (its digits, no brackets);
    a row with NaN or an infinity is repr's; the rows in their order, each ended by a newline."""
    import orjson

    from helicosim.harness.engine.recorder import csv_bytes, format_csv_rows

    rng = np.random.default_rng(width)
    data = rng.normal(size=(600, width)) * 10.0 ** rng.integers(-300, 300, size=(600, width))
    data[3, 0], data[4, width - 1] = -0.0, 5e-324

    def row_text(r: np.ndarray) -> str:
        return orjson.dumps(np.ascontiguousarray(r), option=orjson.OPT_SERIALIZE_NUMPY).decode()[1:-1]

    for rows in (data[:1], data[:2], data, data[::3], data[:, ::-1]):
        want = "".join(row_text(r) + "\n" for r in rows)
        assert format_csv_rows(rows) == want == bytes(csv_bytes(rows)).decode()
    data[10, width // 2], data[11, 0] = np.nan, -np.inf
    want = "".join(
        (row_text(r) if np.isfinite(r).all() else ",".join(map(repr, r.tolist()))) + "\n" for r in data
    )
    assert format_csv_rows(data) == want


def test_fmpy_ssp_inputs_are_the_interpolation_of_the_rows():
    from helicosim.harness.hosts.others import input_functions

    rng = np.random.default_rng(3)
    h, n = 0.01, 5000
    grid = h * np.arange(n + 1)
    rows = rng.normal(size=(n + 1, 3))
    fns = input_functions(grid, rows, ["a", "b", "a"])
    assert sorted(fns) == ["a", "b"]
    times = np.concatenate([grid[::37], rng.uniform(-1.0, n * h + 1.0, size=500)])
    for t in times:
        for j, col in ((0, "a"), (1, "b")):
            want = float(np.interp(t, grid[: len(rows)], rows[:, j]))
            assert np.float64(fns[col](t)).tobytes() == np.float64(want).tobytes()


@pytest.mark.parametrize("variant", ["native", "fmi3"])
def test_reset_instances_give_the_record_of_fresh_ones(variant_fmus, variant, monkeypatch):
    from helicosim.harness.engine import reuse as instances
    from helicosim.harness.fmi import unpacked

    system = default_system(variant)
    kw = dict(system=system, stop_time=20.0, window=(0.0, 20.0))
    instances.free_all()
    unpacked.remove_free()
    made = []
    cls = master.FMI3Instance if variant == "fmi3" else master.FMI2Instance
    real = cls.slave_class
    monkeypatch.setattr(cls, "slave_class", staticmethod(lambda *a, **k: made.append(1) or real(*a, **k)))
    first = harness.run("tracking_gust", **kw)
    assert len(made) == 2 and len(instances._KEPT) == 2
    # a different start value, then the shipped ones again: the reset leaves nothing behind
    other = harness.run("tracking_gust", choices={"controller": "pid"}, **kw)
    again = harness.run("tracking_gust", **kw)
    assert len(made) == 2  # the later runs reused the reset instances
    monkeypatch.setattr(instances, "ENABLED", False)
    instances.free_all()
    fresh = harness.run("tracking_gust", **kw)
    fresh_pid = harness.run("tracking_gust", choices={"controller": "pid"}, **kw)
    assert len(made) == 6 and not instances._KEPT
    assert _digest(first) == _digest(again) == _digest(fresh)
    assert _digest(other) == _digest(fresh_pid) != _digest(fresh)


def test_a_failed_reset_frees_the_instance(variant_fmus, monkeypatch):
    from helicosim.harness.engine import reuse as instances

    instances.free_all()
    kw = dict(system=default_system("native"), stop_time=2.0, window=(0.0, 2.0))
    real_c = master.Instance.__dict__["_c"]
    monkeypatch.setattr(
        master.Instance, "_c", lambda self, f: (lambda c: 3) if f.endswith("Reset") else real_c(self, f)
    )
    res = harness.run("tracking_gust", **kw)
    assert res.ok and not instances._KEPT


_REFAULT = """
import resource, sys
from helicosim.harness.batch import sweep
from helicosim.harness.engine import heap
from helicosim.paths import package_dir
if sys.argv[1] == "kept":
    assert heap.keep_freed_memory()
spec = sweep.load_spec(package_dir("helicosim.scenarios") / "robustness.toml")
jobs, _, _ = sweep.jobs_of(spec)
bundle = sweep.make_bundle(spec)
faults = []
for job in jobs[:8]:
    before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
    assert sweep.run_job(job, bundle)["status"] == "complete"
    faults.append(resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before)
print(*faults[2:])
"""


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc's mallopt")
def test_a_sweep_worker_keeps_the_pages_a_run_freed_for_the_next():
    """With the pool workers' allocator settings, a sweep run (200 s of the shipped robustness
    sweep) faults almost no page in once runs before it have freed theirs; with glibc's
    defaults a run faults its record and metrics' pages in again (most runs: now and then one
    finds its pages still mapped, the more often the more the machine is loaded)."""

    def faults(mode: str) -> list[int]:
        out = subprocess.run(
            [sys.executable, "-c", _REFAULT, mode], capture_output=True, text=True, check=True
        )
        return [int(x) for x in out.stdout.split()]

    default, kept = faults("default"), faults("kept")
    assert statistics.median(default) > 1000, default  # about 1,300-1,800 on Linux x86-64 (4 KiB pages)
    assert max(kept) < 100, kept  # every run


def test_pool_workers_keep_freed_memory(monkeypatch):
    from helicosim.harness.batch import pool

    calls = []
    monkeypatch.setattr(pool.heap, "keep_freed_memory", lambda: calls.append("heap"))
    monkeypatch.setattr(pool.gc, "freeze", lambda: calls.append("freeze"))  # not this process's
    monkeypatch.setattr(pool.lifeline, "die_with_parent", lambda parent=None: None)
    monkeypatch.setattr(pool.signal, "signal", lambda *a: None)
    pool._worker_init(None, (), lambda: calls.append("setup"), ())
    assert calls == ["heap", "setup", "freeze"]  # what the setup made is frozen with the rest


def test_a_command_raises_the_collectors_thresholds(capsys):
    import gc

    from helicosim.__main__ import GC_THRESHOLDS, main

    assert gc.get_threshold() != GC_THRESHOLDS  # CPython's, restored after each test
    assert main(["scenarios"]) == 0
    assert gc.get_threshold() == GC_THRESHOLDS


def test_a_c_chunk_doubles_or_halves_towards_its_time():
    from helicosim.harness.engine import fastloop

    aim = fastloop.CHUNK_SECONDS
    assert fastloop.next_chunk(64, aim / 4) == 128
    assert fastloop.next_chunk(64, aim) == 64
    assert fastloop.next_chunk(64, aim * 4) == 32
    assert fastloop.next_chunk(1, aim * 100) == 1
    assert fastloop.next_chunk(fastloop.CHUNK_MAX, 0.0) == fastloop.CHUNK_MAX


@pytest.mark.parametrize("aim", [1e-9, 10.0])
def test_the_record_does_not_depend_on_the_c_chunks(variant_fmus, monkeypatch, aim):
    """Chunks of one step each (an aim no chunk meets) or as long as they grow: the same
    record as the shipped chunking, byte for byte (the C loop keeps no state between chunks)."""
    from helicosim.harness.engine import fastloop

    kw = dict(system=default_system("native"), stop_time=20.0, window=(0.0, 20.0))
    shipped = harness.run("tracking_gust", **kw)
    sizes = []
    real = fastloop.next_chunk
    monkeypatch.setattr(fastloop, "CHUNK_SECONDS", aim)
    monkeypatch.setattr(
        fastloop, "next_chunk", lambda steps, seconds: sizes.append(steps) or real(steps, seconds)
    )
    other = harness.run("tracking_gust", **kw)
    assert (min(sizes) == 1) if aim < 1e-6 else (max(sizes) >= 1024)
    assert _digest(other) == _digest(shipped)


@pytest.mark.parametrize(
    "value, row",
    [(1e308, None), (np.nan, 7), (np.inf, 7), (-np.inf, 7)],
    ids=["overflowing", "nan", "inf", "-inf"],
)
def test_the_quick_finite_test_cuts_at_the_first_non_finite_row_and_only_there(value, row):
    """The record's sum decides that every output is finite; a sum that overflowed (finite
    values near the largest double) is looked at row by row and not cut."""
    from types import SimpleNamespace

    from helicosim.harness import api

    data = np.ones((12, 5))
    data[:, 0] = np.arange(12) * 0.01
    data[7:, 2] = value  # outputs are columns 1..3, column 4 a scenario input
    if value == 1e308:
        data[:, 1] = 1e308
    rec = SimpleNamespace(data=data, columns=["time", "a", "b", "c", "ref"], status="complete", message="")
    api._end_at_non_finite(rec, n_scenario=1)
    if row is None:
        assert rec.status == "complete" and len(rec.data) == 12
    else:
        assert rec.status == "error" and len(rec.data) == row
        assert rec.message.startswith(f"b is {value!r} at t = 0.07 s")


def test_a_saved_figure_is_drawn_once_and_has_the_bytes_of_tight_layout_then_savefig(monkeypatch):
    """figures.save drops the placeholder layout engine tight_layout leaves: savefig then
    draws the figure once (not once more to lay it out), and the PNG's bytes are those of
    ``tight_layout(); savefig()``."""
    import io

    from matplotlib.figure import Figure

    from helicosim import figures

    def drawn() -> Figure:
        fig, (a, b) = figures.subplots(2, 1, figsize=(5, 4), sharex=True)
        a.plot([0, 1, 2], [1, 3, 2], label="x")
        a.legend()
        b.semilogy([0, 1, 2], [1e-3, 1e-1, 1.0])
        b.set_xlabel("time [s]")
        return fig

    draws = []
    real = Figure.draw
    monkeypatch.setattr(Figure, "draw", lambda self, r: draws.append(1) or real(self, r))
    ours = io.BytesIO()
    figures.save(drawn(), ours, dpi=80)
    ours_draws = len(draws)
    draws.clear()
    plain = io.BytesIO()
    fig = drawn()
    fig.tight_layout()
    fig.savefig(plain, format="png", dpi=80)
    assert ours.getvalue() == plain.getvalue()
    assert (ours_draws, len(draws)) == (1, 2)


SWEEP = """
fmus = "native"
scenarios = ["tracking_gust"]
controllers = ["astw", "pid"]
params = "paper"
samples = 2
stop_time = 1.0
window = [0.0, 1.0]
[vary]
"plant.K_F" = { relative = 0.1 }
"""


@pytest.mark.parametrize("command", ["run", "sweep"])
def test_a_command_leaves_no_unpacked_fmu_behind(variant_fmus, tmp_path, command):
    """The instances kept for the next run are freed and their folders removed as the
    process ends: at exit in the command's process, and, in a sweep's workers (which end
    past the atexit handlers), by multiprocessing's finalizers."""
    own_tmp = tmp_path / "tmp"
    own_tmp.mkdir()
    if command == "run":
        args = ["run", "tracking_gust", "--fmus", "native", "--stop-time", "1", "--window", "0", "1"]
    else:
        (tmp_path / "s.toml").write_text(SWEEP)
        args = ["sweep", str(tmp_path / "s.toml"), "--jobs", "2"]
    proc = subprocess.run(
        [sys.executable, "-m", "helicosim", *args, "--out", str(tmp_path / "o")],
        capture_output=True,
        text=True,
        env={**os.environ, "TMPDIR": str(own_tmp)},
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr
    assert sorted(p.name for p in own_tmp.iterdir()) == []
