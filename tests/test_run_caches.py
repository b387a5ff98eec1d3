"""What a process keeps between the runs of a sweep or suite gives what a fresh process gives:
the contract check's copy (a deep copy, the model descriptions shared), the scenario's grid
weights (the values of the per-column interpolation, bit for bit), a scenario file read again
only when it changed, file keys, and a sweep's window metrics with the run's own metrics as
the first window's."""

from __future__ import annotations

import copy
import dataclasses
import os
import sys
from pathlib import Path

import numpy as np
import pytest

from helicosim import filehash, paths
from helicosim.harness.engine import scenario as sc
from helicosim.harness.engine.metrics import compute_metrics
from helicosim.harness.system import contract
from helicosim.harness.system.model import ErrorMetric, MetricSpec

pytestmark = pytest.mark.unit


def _sample_per_column(s: sc.Scenario, grid: np.ndarray) -> np.ndarray:
    """The interpolation one column at a time, as the reader did before its weights were kept."""
    t = s.time
    out = np.empty((len(grid), len(s.columns)))
    hi = np.clip(np.searchsorted(t, grid, side="right"), 1, len(t) - 1)
    lo = hi - 1
    dt = t[hi] - t[lo]
    with np.errstate(invalid="ignore", divide="ignore"):
        w = np.where(dt > 0, (grid - t[lo]) / np.where(dt > 0, dt, 1.0), 1.0)
    w = np.clip(w, 0.0, 1.0)
    exact_hi = grid >= t[-1]
    last = np.clip(np.searchsorted(t, grid, side="right") - 1, 0, len(t) - 1)
    for j, name in enumerate(s.columns):
        v = s.values[:, j]
        if name in s.held:
            out[:, j] = v[last]
            continue
        col = v[lo] + w * (v[hi] - v[lo])
        col[exact_hi] = v[-1]
        out[:, j] = col
    return out


def _table(rng, n: int) -> sc.Scenario:
    t = np.cumsum(rng.choice([0.0, 0.003, 0.01, 0.037], size=n, p=[0.1, 0.3, 0.4, 0.2]))
    t[1] = t[2] = t[0] + 0.01  # a jump
    t[3] = max(t[3], t[2] + 0.01)
    t = np.maximum.accumulate(t)
    keep = np.ones(n, bool)
    keep[2:] = ~((t[2:] == t[1:-1]) & (t[1:-1] == t[:-2]))  # no time three times
    t = t[keep]
    values = rng.normal(size=(len(t), 4)) * 10.0 ** rng.integers(-5, 5, size=(len(t), 4))
    values[:, 3] = rng.integers(-3, 4, size=len(t))
    values[5, 0] = -0.0
    return sc.Scenario(Path("x.csv"), ["a", "b", "c", "k"], t, values, "", frozenset({"k"}))


def test_kept_weights_give_the_per_column_interpolation_bit_for_bit():
    rng = np.random.default_rng(11)
    for _ in range(5):
        s = _table(rng, 400)
        for grid in (
            0.01 * np.arange(int(s.time[-1] / 0.01) + 1),
            np.linspace(s.time[0] - 1.0, s.time[-1] + 1.0, 777),
            np.array([s.time[0], s.time[1], s.time[-1], s.time[-1] + 5.0]),
        ):
            sc._WEIGHTS.clear()
            fresh = s.sample(grid)
            kept = s.sample(grid.copy())  # the weights found by the grid's bits
            want = _sample_per_column(s, grid)
            assert fresh.tobytes() == want.tobytes() == kept.tobytes()
            scaled = sc.Scenario(s.path, s.columns, s.time.copy(), s.values * 1.7, "", s.held)
            assert scaled.sample(grid).tobytes() == _sample_per_column(scaled, grid).tobytes()


def test_a_grid_on_the_rows_of_a_table_takes_slices_with_the_same_bits():
    rng = np.random.default_rng(12)
    n = 2001
    t = 0.01 * np.arange(n)
    values = rng.normal(size=(n, 3)) * 10.0 ** rng.integers(-300, 300, size=(n, 3))
    values[7, 0], values[8, 0], values[9, 1] = -0.0, 1e308, -1e308  # signed zero, overflow
    values[10, 1] = 1e308
    s = sc.Scenario(Path("x.csv"), ["a", "b", "k"], t, values, "", frozenset({"k"}))
    for grid in (0.01 * np.arange(n), 0.01 * np.arange(5, 3000), t[100:400].copy()):
        sc._WEIGHTS.clear()
        with np.errstate(invalid="ignore", over="ignore"):
            got, want = s.sample(grid), _sample_per_column(s, grid)
        assert sc._weights(t, grid).run is not None  # the slices, not the gathers
        assert got.tobytes() == want.tobytes()


def test_weights_are_kept_by_bits_not_by_equality():
    t = np.array([-1.0, 0.0, 1.0])
    s = sc.Scenario(Path("x.csv"), ["a"], t, np.array([[-0.0], [-0.0], [2.0]]), "")
    sc._WEIGHTS.clear()
    a = s.sample(np.array([0.0, 0.5]))
    b = s.sample(np.array([-0.0, 0.5]))
    assert a.tobytes() == _sample_per_column(s, np.array([0.0, 0.5])).tobytes()
    assert b.tobytes() == _sample_per_column(s, np.array([-0.0, 0.5])).tobytes()
    assert len(sc._WEIGHTS) == 2


def _write(path: Path, rows: list[tuple[float, float]], mtime_ns: int) -> None:
    path.write_text("time,a\n" + "".join(f"{t!r},{a!r}\n" for t, a in rows))
    os.utime(path, ns=(mtime_ns, mtime_ns))


def test_a_scenario_file_is_read_again_when_it_changes(tmp_path, monkeypatch):
    monkeypatch.setattr(filehash, "_RACY_NS", 0)  # the file below was written just now
    path = tmp_path / "s.csv"
    _write(path, [(0.0, 1.0), (1.0, 2.0)], 10**18)
    reads = []
    real = filehash.sha256_bytes
    monkeypatch.setattr(sc, "sha256_bytes", lambda p: reads.append(p) or real(p))
    first = sc.read_scenario(path, optional=["a"])
    again = sc.read_scenario(path, optional=["a"])
    assert len(reads) == 1 and first.sha256 == again.sha256 == filehash.sha256_file(path)
    again.values[:] = 7.0  # each caller's own copy
    assert sc.read_scenario(path, optional=["a"]).values.tolist() == [[1.0], [2.0]]
    _write(path, [(0.0, 1.0), (1.0, 3.0)], 10**18 + 1)
    changed = sc.read_scenario(path, optional=["a"])
    assert len(reads) == 2 and changed.values.tolist() == [[1.0], [3.0]]
    assert changed.sha256 == filehash.sha256_file(path) != first.sha256


def test_file_keys_name_one_file_by_every_path_and_change_with_it(tmp_path):
    a = tmp_path / "f.bin"
    a.write_bytes(b"one")
    (tmp_path / "link").symlink_to(a)
    assert (
        filehash.file_key(a)
        == filehash.file_key(tmp_path / "link")
        == filehash.file_key(f"{tmp_path}/./f.bin")
    )
    before = filehash.file_key(a)
    a.write_bytes(b"other")
    os.utime(a, ns=(1, 1))
    assert filehash.file_key(a) != before
    assert filehash.file_key(tmp_path / "absent") is None
    assert filehash.sha256_file(a) == filehash.sha256_bytes(a)[1]


def test_a_file_whose_status_changed_just_now_is_not_remembered_by_its_times(tmp_path, monkeypatch):
    """A file copied in with an old modification time (``cp -p``, ``shutil.copy2``) and
    rewritten in place within one tick of a coarse clock, its times restored, keeps its size and
    both times: a digest remembered by them would name the old content. Its status change
    time is recent, so it is hashed again at each use until that is :data:`_RACY_NS` ago."""
    monkeypatch.setenv("HELICOSIM_CACHE_DIR", str(tmp_path / "cache"))
    path = tmp_path / "s.csv"
    path.write_bytes(b"time,a\n0,1\n")
    os.utime(path, ns=(10**18, 10**18))
    digest = filehash.sha256_file(path)
    assert filehash.known_sha256(path) is None  # not remembered: its status changed just now
    path.write_bytes(b"time,a\n0,2\n")  # the same size
    os.utime(path, ns=(10**18, 10**18))
    assert filehash.sha256_file(path) != digest
    assert filehash.file_key(path) == filehash.sha256_file(path)


def test_a_rewritten_fmu_of_the_same_size_and_times_is_read_again_in_the_process(
    variant_fmus, tmp_path, monkeypatch
):
    """The caches of one process (the model descriptions, the contract check, unpacked
    folders, kept instances) are keyed by the FMU's content: an FMU file rewritten in place
    with another model description, the same size and its modification time restored, is
    read again (here its output ``eps_meas`` is renamed, and the run is refused)."""
    import shutil
    import zipfile

    from helicosim.errors import HelicosimError
    from helicosim.harness import api
    from helicosim.harness.system.load import load_system
    from helicosim.paths import default_system
    from helicosim.scenarios import library

    monkeypatch.setenv("HELICOSIM_CACHE_DIR", str(tmp_path / "cache"))
    orig, variant = tmp_path / "orig.fmu", tmp_path / "variant.fmu"
    shutil.copyfile(variant_fmus["native"]["plant"], orig)
    with zipfile.ZipFile(orig) as zi, zipfile.ZipFile(variant, "w") as zo:
        for info in zi.infolist():
            data = zi.read(info)
            if info.filename == "modelDescription.xml":
                data = data.replace(b'name="eps_meas"', b'name="eps_mezs"')
            zo.writestr(info, data, compress_type=zipfile.ZIP_DEFLATED, compresslevel=9)
    pad = orig.stat().st_size - variant.stat().st_size
    assert pad >= 0
    with zipfile.ZipFile(variant, "a") as zo:
        zo.comment = b"x" * pad
    assert variant.stat().st_size == orig.stat().st_size
    plant = tmp_path / "plant.fmu"
    system = load_system(default_system("native"))
    system.components["plant"] = dataclasses.replace(system.components["plant"], fmu=plant)
    scenario = library.path("stabilization")
    shutil.copyfile(orig, plant)
    os.utime(plant, ns=(10**18, 10**18))
    assert api.run(scenario, system=system, stop_time=1.0, window=(0.0, 1.0)).status == "complete"
    with open(plant, "r+b") as f:  # in place: the same inode
        f.write(variant.read_bytes())
    os.utime(plant, ns=(10**18, 10**18))
    with pytest.raises(HelicosimError, match="eps_meas"):
        api.run(scenario, system=system, stop_time=1.0, window=(0.0, 1.0))


def test_the_checks_copy_is_a_deep_copy_sharing_the_descriptions():
    md = object()
    link = contract.Link("a", "y", "b", "u", 2.0, 1.0)
    plan = contract.Plan(
        links=[link],
        scenario_links={"r": [contract.Link("scenario", "r", "b", "v")]},
        descriptions={"a": md},
        units={"a.y": "rad"},
        to_base={"a.y": (1.0, 0.0)},
        types={"a.y": "Real"},
        error_factor=57.0,
        scenario_types={"r": "Real"},
        loops=[["a.y", "b.u"]],
    )
    rep = contract.Report(["p"], ["b.w"], ["a.z"], ["a.s"], ["a.t"], plan)
    own = contract._own_copy(rep)
    assert own == copy.deepcopy(rep, {id(md): md})
    assert own.plan.descriptions["a"] is md
    # nothing but the descriptions is shared: every field of both dataclasses is copied
    assert {f.name for f in dataclasses.fields(contract.Plan)} == {
        "links", "scenario_links", "descriptions", "units", "to_base", "types", "error_factor",
        "scenario_types", "loops",
    }  # fmt: skip
    assert len(dataclasses.fields(contract.Report)) == 6
    own.plan.links[0].gain = 5.0
    own.plan.scenario_links["r"].append(link)
    own.plan.loops[0].append("x")
    own.problems.append("q")
    own.plan.units["b.u"] = "deg"
    assert rep == contract.Report(["p"], ["b.w"], ["a.z"], ["a.s"], ["a.t"], plan) and link.gain == 2.0
    assert len(rep.plan.scenario_links["r"]) == 1 and rep.plan.loops == [["a.y", "b.u"]]


def test_windows_read_the_errors_rows_computed_once_and_give_the_same_figures():
    """compute_metrics given the record's error rows and settling times (error_rows,
    settling_times) gives the figures it computes alone, bit for bit, for every window; the
    settling inside a window from rows of them is compute_metrics' of the window's rows alone."""
    import json

    from helicosim.harness.engine.metrics import error_rows, settling_times

    rng = np.random.default_rng(5)
    n = 3001
    t = 0.01 * np.arange(n)
    cols = ["time", "p.x", "p.y", "p.z", "scenario.r"]
    data = np.column_stack([t, *(rng.normal(size=(4, n)) * np.exp(-t / 2.0))])
    data[1500, 2] = np.nan
    spec = MetricSpec(
        errors=[
            ErrorMetric("x", "p.x", "scenario.r"),
            ErrorMetric("y", "p.y", 0.001),
            ErrorMetric("q", "p.q", 0.0),
        ],
        error_unit="deg",
        settle_threshold=1.0,
        signals=["p.z"],
        limit=0.5,
        ranges=["p.y"],
    )
    plan = contract.Plan(to_base={"p.x": (2.0, 1e-4)}, error_factor=57.29577951308232)
    errors = error_rows(cols, data, spec, plan.to_base, plan.error_factor)
    assert list(errors) == ["x", "y"]
    settled_all = settling_times(t, errors, 1.0)
    inside = []
    for w0, w1 in ((0.0, 30.0), (5.0, 12.5), (29.0, 30.0), (14.0, 16.0)):
        alone = compute_metrics(cols, data, spec, plan.to_base, (w0, w1), 0.01, plan.error_factor)
        given = compute_metrics(
            cols, data, spec, plan.to_base, (w0, w1), 0.01, plan.error_factor, errors, settled_all
        )
        assert json.dumps(given) == json.dumps(alone)
        rows = (t >= w0 - 1e-9) & (t <= w1 + 1e-9)
        full = compute_metrics(cols, data[rows], spec, plan.to_base, (w0, w1), 0.01, plan.error_factor)
        part = settling_times(t[rows], {k: (e[rows], a[rows]) for k, (e, a) in errors.items()}, 1.0)
        assert part == {e: full[f"settling_time_{e}_s"] for e in ("x", "y")}
        inside += part.values()
    assert any(x is not None and x > w for x, w in zip(inside, [0.0, 0.0, 5.0, 5.0, 29.0, 29.0]))
    assert inside[-1] >= 15.01 - 1e-9  # y's NaN at 15 s counts as outside the threshold


def test_versions_from_the_dist_info_folders_are_importlib_metadatas(tmp_path, monkeypatch):
    from importlib import metadata

    from helicosim import distinfo

    names = sorted({d.metadata["Name"] for d in metadata.distributions()})
    assert len(names) > 10
    assert [distinfo.version(n) for n in names] == [metadata.version(n) for n in names]
    assert distinfo.version("Typing.Extensions") == metadata.version("typing_extensions")
    assert distinfo.version("no-such-distribution-here") is None
    # the first folder on the path that holds the distribution wins, as in importlib.metadata
    (tmp_path / "NumPy-0.0.1.dist-info").mkdir()
    (tmp_path / "NumPy-0.0.1.dist-info" / "METADATA").write_text(
        "Metadata-Version: 2.1\nName: numpy\nVersion: 0.0.1\n\nbody\n"
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    assert distinfo.version("numpy") == metadata.version("numpy") == "0.0.1"


def _big_table(path: Path, rows: int = 6000, bad: str | None = None) -> Path:
    rng = np.random.default_rng(rows)
    lines = ["time,a,k"] + [f"{0.01 * i!r},{rng.normal()!r},{int(rng.integers(0, 3))}" for i in range(rows)]
    if bad is not None:
        lines[4000] = bad
    path.write_text("\n".join(lines) + "\n")
    return path


def _fresh_process_state() -> None:
    sc._PARSED.clear()
    filehash._DIGESTS.clear()


def test_a_parsed_table_is_kept_by_its_bytes_hash_and_loaded_with_the_same_bits(tmp_path, monkeypatch):
    monkeypatch.setenv("HELICOSIM_CACHE_DIR", str(tmp_path / "cache"))
    path = _big_table(tmp_path / "s.csv")
    assert path.stat().st_size >= sc.KEEP_TABLE_BYTES
    _fresh_process_state()
    first = sc.read_scenario(path, optional=["a", "k"], types={"k": "Integer"})
    kept = list((tmp_path / "cache" / "tables").glob("*.bin"))
    assert [p.stem for p in kept] == [first.sha256]
    parsed = []
    monkeypatch.setattr(sc, "_parse_fast", lambda text, raw: parsed.append(1))
    _fresh_process_state()
    again = sc.read_scenario(path, optional=["a", "k"], types={"k": "Integer"})
    assert not parsed  # loaded, not parsed
    assert (again.columns, again.held, again.sha256) == (first.columns, first.held, first.sha256)
    assert again.time.tobytes() == first.time.tobytes() and again.values.tobytes() == first.values.tobytes()
    # the expectations are checked on the kept table as on a parsed one
    _fresh_process_state()
    with pytest.raises(sc.ScenarioError, match=r"column 'a': value .* is not an integer"):
        sc.read_scenario(path, optional=["a", "k"], types={"a": "Integer"})


@pytest.mark.parametrize("damage", ["truncate", "flip", "magic", "json"])
def test_a_damaged_kept_table_is_parsed_again(tmp_path, monkeypatch, damage):
    monkeypatch.setenv("HELICOSIM_CACHE_DIR", str(tmp_path / "cache"))
    path = _big_table(tmp_path / "s.csv")
    _fresh_process_state()
    first = sc.read_scenario(path, optional=["a", "k"])
    kept = next((tmp_path / "cache" / "tables").glob("*.bin"))
    blob = bytearray(kept.read_bytes())
    if damage == "truncate":
        blob = blob[:-8]
    elif damage == "flip":
        blob[-3] ^= 0x10
    elif damage == "magic":
        blob[0:4] = b"xxxx"
    else:
        blob[len(sc._TABLE_MAGIC)] = ord("[")
    kept.write_bytes(bytes(blob))
    assert sc._kept_table(first.sha256) is None
    _fresh_process_state()
    again = sc.read_scenario(path, optional=["a", "k"])
    assert again.values.tobytes() == first.values.tobytes()
    assert sc._kept_table(first.sha256) is not None  # kept anew


def test_small_tables_and_rejected_cells_are_not_kept(tmp_path, monkeypatch):
    monkeypatch.setenv("HELICOSIM_CACHE_DIR", str(tmp_path / "cache"))
    small = tmp_path / "small.csv"
    small.write_text("time,a\n0,1\n1,2\n")
    bad = _big_table(tmp_path / "bad.csv", bad="40.0,x,1")
    _fresh_process_state()
    sc.read_scenario(small, optional=["a"])
    with pytest.raises(sc.ScenarioError, match=r"row 4001, column 'a': non-numeric value 'x'"):
        sc.read_scenario(bad, optional=["a", "k"])
    assert not list((tmp_path / "cache").glob("tables/*.bin"))


def test_a_file_rewritten_within_the_timestamp_granularity_is_hashed_again(tmp_path):
    path = tmp_path / "s.csv"
    path.write_text("time,a\n0.0,1.0\n1.0,2.0\n")
    stamp = os.stat(path).st_mtime_ns
    first = sc.read_scenario(path, optional=["a"])
    path.write_text("time,a\n0.0,1.0\n1.0,3.0\n")  # the same size
    os.utime(path, ns=(stamp, stamp))  # and the same stamp, as a coarse clock may give
    again = sc.read_scenario(path, optional=["a"])
    assert again.values.tolist() == [[1.0], [3.0]] and again.sha256 != first.sha256
    assert filehash.sha256_file(path) == again.sha256


def test_a_cache_that_cannot_be_written_leaves_the_read_alone(tmp_path, monkeypatch):
    blocker = tmp_path / "not_a_folder"
    blocker.write_text("")
    monkeypatch.setenv("HELICOSIM_CACHE_DIR", str(blocker))
    path = _big_table(tmp_path / "s.csv")
    _fresh_process_state()
    scen = sc.read_scenario(path, optional=["a", "k"])
    assert scen.values.shape == (6000, 2) and blocker.is_file()


def _mapping_rss_kb(path: Path) -> int:
    """The resident kB of this process's mappings of ``path`` (Linux smaps)."""
    total, inside = 0, False
    for line in Path("/proc/self/smaps").read_text().splitlines():
        if "-" in line.split(" ", 1)[0] and len(line.split()) >= 5:
            inside = line.split()[-1] == str(path)
        elif inside and line.startswith("Rss:"):
            total += int(line.split()[1])
    return total


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc/self/smaps")
def test_a_long_table_is_read_where_it_lies_in_the_cache_and_its_pages_given_back(tmp_path, monkeypatch):
    """A scenario file of STREAM_PARSE_BYTES or more is parsed into the cache and used there
    (mapped, read-only): the same bits as a table parsed into memory, sampled a window at a
    time with the same bits as sampled whole, and the pages a scan or a window read are given
    back (the table holds no resident memory that grows with its length)."""
    monkeypatch.setenv("HELICOSIM_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.setattr(sc, "STREAM_PARSE_BYTES", 1024)
    rng = np.random.default_rng(5)
    n = 60_000
    values = rng.standard_normal((n, 2)) * 10.0 ** rng.integers(-6, 6, (n, 2))
    lines = [f"{0.01 * i!r},{float(a)!r},{float(b)!r}" for i, (a, b) in enumerate(values)]
    path = tmp_path / "long.csv"
    path.write_text("\n".join(["time,a,b", *lines]) + "\n")
    expected = sc._parse_fast(path.read_bytes())
    assert expected is not None
    _fresh_process_state()
    first = sc.read_scenario(path, optional=["a", "b"])
    kept = sc._table_path(first.sha256)
    assert _mapping_rss_kb(kept) <= 128  # the scans gave their pages back (the ends' are read)
    assert first.pages is not None and not first.values.flags.writeable
    assert first.values.tobytes() == expected[1][:, 1:].tobytes()
    assert first.time.tobytes() == expected[1][:, 0].tobytes()
    first.pages.release(0, n)  # what the comparisons read
    monkeypatch.setattr(sc, "_arrow_rows", lambda *a, **k: pytest.fail("parsed again"))
    _fresh_process_state()
    again = sc.read_scenario(path, optional=["a", "b"])
    assert again.pages is not None
    grid = np.arange(int((n - 1) * 0.01 / 0.003)) * 0.003
    windows = [again.sample(grid[i : i + 1000], keep=False) for i in range(0, len(grid), 1000)]
    assert _mapping_rss_kb(kept) <= 128  # each window gave back what it read
    whole = sc.Scenario(path, ["a", "b"], expected[1][:, 0].copy(), expected[1][:, 1:].copy(), first.sha256)
    assert np.concatenate(windows).tobytes() == whole.sample(grid, keep=False).tobytes()
    assert again.values.tobytes() == first.values.tobytes()
    scaled = again.in_memory()
    assert scaled.pages is None and scaled.values.flags.writeable
    assert scaled.values.tobytes() == again.values.tobytes()


def test_a_window_is_looked_up_from_the_last_one_with_the_indices_of_a_whole_search():
    rng = np.random.default_rng(9)
    for _ in range(2000):
        t = np.sort(rng.integers(0, 40, int(rng.integers(1, 200))).astype(float))
        x = float(rng.integers(-3, 44)) + float(rng.choice([0.0, 0.5]))
        hint = int(rng.integers(-2, len(t) + 3))
        assert sc._right_of(t, x, hint) == int(np.searchsorted(t, x, side="right"))


def _new_process(monkeypatch) -> None:
    """What a new process knows of files hashed and model descriptions read: nothing."""
    monkeypatch.setattr(filehash, "_DIGESTS", {})
    monkeypatch.setattr(contract, "_DESCRIPTIONS", {})


def test_a_digest_is_kept_across_processes_while_the_file_keeps_its_size_and_times(tmp_path, monkeypatch):
    import time

    monkeypatch.setenv("HELICOSIM_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.setattr(filehash, "_RACY_NS", 0)  # the file below was changed just now
    path = tmp_path / "f.bin"
    path.write_bytes(b"a" * 1000)
    os.utime(path, ns=(10**18, 10**18))
    first = filehash.sha256_file(path)
    assert len(list((tmp_path / "cache" / "digests").iterdir())) == 1
    _new_process(monkeypatch)
    monkeypatch.setattr(filehash.hashlib, "sha256", lambda *a: pytest.fail("hashed again"))
    assert filehash.known_sha256(path) == filehash.sha256_file(path) == first
    monkeypatch.undo()
    monkeypatch.setenv("HELICOSIM_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.setattr(filehash, "_RACY_NS", 0)
    # the same size and modification time, other bytes: the status change time tells
    time.sleep(0.05)
    path.write_bytes(b"b" * 1000)
    os.utime(path, ns=(10**18, 10**18))
    _new_process(monkeypatch)
    assert filehash.known_sha256(path) is None
    assert filehash.sha256_file(path) == filehash.sha256_bytes(path)[1] != first


def test_a_digest_of_a_file_changed_just_before_is_not_kept_and_an_unwritable_cache_keeps_none(
    tmp_path, monkeypatch
):
    monkeypatch.setenv("HELICOSIM_CACHE_DIR", str(tmp_path / "cache"))
    path = tmp_path / "f.bin"
    path.write_bytes(b"a" * 1000)
    digest = filehash.sha256_file(path)  # changed less than _RACY_NS ago
    assert not (tmp_path / "cache" / "digests").exists() and filehash.known_sha256(path) is None
    blocker = tmp_path / "blocker"
    blocker.write_text("a file where the cache's folder would be")
    monkeypatch.setenv("HELICOSIM_CACHE_DIR", str(blocker))
    monkeypatch.setattr(filehash, "_RACY_NS", 0)
    assert filehash.sha256_file(path) == digest  # hashed, nothing kept on disk
    _new_process(monkeypatch)
    assert filehash.known_sha256(path) is None


@pytest.mark.parametrize("variant", ["native", "fmi3"])
def test_a_model_description_is_read_from_the_cache_by_the_fmus_digest(
    variant_fmus, tmp_path, monkeypatch, variant
):
    import shutil

    monkeypatch.setenv("HELICOSIM_CACHE_DIR", str(tmp_path / "cache"))
    fmu = tmp_path / "plant.fmu"
    shutil.copyfile(variant_fmus[variant]["plant"], fmu)
    os.utime(fmu, ns=(10**18, 10**18))
    monkeypatch.setattr(filehash, "_RACY_NS", 0)
    _new_process(monkeypatch)
    parsed = contract.read_description(fmu)
    assert len(list((tmp_path / "cache" / "descriptions").iterdir())) == 1
    _new_process(monkeypatch)
    monkeypatch.setattr(contract, "read_model_description", lambda p: pytest.fail("parsed again"))
    kept = contract.read_description(fmu)
    assert kept is not parsed and kept.guid == parsed.guid and kept.fmiVersion == parsed.fmiVersion
    got = [(v.name, v.type, v.causality, v.valueReference, v.unit, v.start) for v in kept.modelVariables]
    assert got == [
        (v.name, v.type, v.causality, v.valueReference, v.unit, v.start) for v in parsed.modelVariables
    ]
    assert {v.type for v in kept.modelVariables} <= {"Real", "Integer", "Boolean", "Enumeration", "String"}
    # a damaged entry: the FMU is read again
    for entry in (tmp_path / "cache" / "descriptions").iterdir():
        entry.write_bytes(b"not a pickle")
    monkeypatch.undo()
    monkeypatch.setenv("HELICOSIM_CACHE_DIR", str(tmp_path / "cache"))
    _new_process(monkeypatch)
    assert contract.read_description(fmu).guid == parsed.guid


def test_the_cache_keeps_the_most_recent_entries(tmp_path, monkeypatch):
    folder = tmp_path / "digests"
    folder.mkdir()
    for i in range(6):
        (folder / f"e{i}").write_text("x")
        os.utime(folder / f"e{i}", ns=(10**18 + i, 10**18 + i))
    (folder / ".e9.123").write_text("a temporary file: not an entry")
    paths.prune_oldest(folder, 4, "[!.]*")
    assert sorted(p.name for p in folder.iterdir()) == [".e9.123", "e2", "e3", "e4", "e5"]
    monkeypatch.setenv("HELICOSIM_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.setattr(filehash, "_RACY_NS", 0)
    monkeypatch.setattr(filehash, "KEPT_DIGESTS", 3)
    for i in range(5):
        f = tmp_path / f"f{i}"
        f.write_bytes(bytes([i]))
        filehash.sha256_file(f)
    assert len(list((tmp_path / "cache" / "digests").iterdir())) == 3
