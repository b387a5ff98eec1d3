"""A streamed record (``run(..., out=..., stream=True)``, what ``helicosim run`` does):
results.csv and metrics.json byte for byte those of the record held in memory, over
several chunks of a small buffer, in the C loop and the Python loop; a run cut at a
non-finite output; the disk-space check that replaces the in-memory record's size limit."""

from __future__ import annotations

import hashlib
import json
import shutil

import numpy as np
import pytest

from helicosim import harness
from helicosim.harness import api
from helicosim.harness.engine import fastloop, metrics, outputs, recorder
from helicosim.harness.engine.metrics import compute_metrics
from helicosim.harness.engine.recorder import Columns, RecordFile

pytestmark = pytest.mark.integration


def _digest(path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _both(tmp_path, monkeypatch, chunk: str, **kw):
    """The same run with its record in memory and streamed in buffers of ``chunk`` rows."""
    whole = harness.run("tracking_gust", out=tmp_path / "memory", **kw)
    monkeypatch.setenv("HELICOSIM_RECORD_CHUNK_ROWS", chunk)
    streamed = harness.run("tracking_gust", out=tmp_path / "stream", stream=True, **kw)
    return whole, streamed


@pytest.mark.parametrize(
    ("loop", "chunk", "stop"), [("c", "97", 30.0), ("c", "2", 3.0), ("python", "50", 4.0)]
)
def test_streamed_files_are_the_bytes_of_the_record_in_memory(fmus, tmp_path, monkeypatch, loop, chunk, stop):
    if loop == "python":
        monkeypatch.setattr(fastloop, "library", lambda: None)
    whole, streamed = _both(tmp_path, monkeypatch, chunk, stop_time=stop, window=(0.5, stop - 0.5))
    assert streamed.rows == whole.rows == round(stop / 0.01) + 1 > 2 * int(chunk)  # several buffers
    for name in ("results.csv", "metrics.json"):
        assert _digest(tmp_path / "stream" / name) == _digest(tmp_path / "memory" / name), name
    assert sorted(p.name for p in (tmp_path / "stream").iterdir()) == [
        "manifest.json",
        "metrics.json",
        "results.csv",
    ]  # the spool is gone
    assert streamed.data.shape == (0, len(whole.columns)) and streamed.metrics == whole.metrics
    a, b = (json.loads((tmp_path / d / "manifest.json").read_text()) for d in ("memory", "stream"))
    assert a["recorded_until"] == b["recorded_until"] == stop and a["status"] == b["status"] == "complete"
    got = streamed.df.to_numpy()  # read back from results.csv, bit for bit
    assert np.array_equal(got.view(np.uint64), whole.data.view(np.uint64))


def test_streamed_run_cut_at_a_non_finite_output(fmus, tmp_path, monkeypatch):
    """A non-finite output ends the run with status error and the rows before it, streamed or not."""
    csv = tmp_path / "big.csv"
    csv.write_text("time,eps_ref,psi_ref\n0,0,0\n0.5,0,0\n0.51,1e308,0\n2,1e308,0\n")
    kw = {"window": (0, 2), "raise_on_failure": False}
    whole = harness.run(csv, out=tmp_path / "memory", **kw)
    monkeypatch.setenv("HELICOSIM_RECORD_CHUNK_ROWS", "16")
    streamed = harness.run(csv, out=tmp_path / "stream", stream=True, **kw)
    assert whole.status == streamed.status == "error" and whole.message == streamed.message
    assert "is inf at t = 0.52 s" in streamed.message, streamed.message  # the output of the step at 0.51 s
    assert streamed.rows == whole.rows == 52  # rows 0 .. 51 (t = 0.51 s), over several buffers
    for name in ("results.csv", "metrics.json"):
        assert _digest(tmp_path / "stream" / name) == _digest(tmp_path / "memory" / name), name


def test_streamed_metrics_read_the_spool_column_by_column(tmp_path, monkeypatch):
    """compute_metrics over a spooled record (blocks of unequal rows) gives the bits of the array's."""
    from helicosim.harness.system.model import ErrorMetric, MetricSpec

    rng = np.random.default_rng(11)
    n = 1000
    data = np.column_stack([np.arange(n) * 0.01, rng.normal(size=(n, 3)), rng.normal(size=(n, 2))])
    columns = ["time", "a.x", "a.y", "a.u", "scenario.r", "scenario.s"]
    errors = [ErrorMetric("x", "a.x", "scenario.r"), ErrorMetric("y", "a.y", 0.0)]
    spec = MetricSpec(errors=errors, settle_threshold=2.0, signals=["a.u"], ranges=["a.y"], limit=1.5)
    sink = RecordFile(tmp_path, ["a.x", "scenario.r", "a.u", "a.y"])
    sink.open(columns, 2)
    for a, b in ((0, 1), (1, 300), (300, 301), (301, 999), (999, 1000)):
        sink.write(data[a:b])
    try:
        assert sink.spooled == [0, 1, 2, 3, 4] and sink.rows == n
        for j in sink.spooled:
            assert np.array_equal(sink.column(j), data[:, j])
            for a, b in ((0, 0), (0, 1), (1, 300), (299, 302), (250, 1000), (999, 1000), (5, 4)):
                assert np.array_equal(sink.column(j, a, b), data[a:b, j]), (j, a, b)
        kept = Columns(sink)
        to_base = {"a.x": (2.0, 0.5)}
        got = compute_metrics(columns, kept, spec, to_base, window=(1.0, 8.0), error_factor=3.0)
        want = compute_metrics(columns, data, spec, to_base, window=(1.0, 8.0), error_factor=3.0)
        assert json.dumps(got) == json.dumps(want) and "mean_abs_e_x" in got and "settling_time_y_s" in got
        monkeypatch.setattr(metrics, "CHUNK_ROWS", 128)  # read back in chunks across the blocks
        chunked = compute_metrics(columns, kept, spec, to_base, window=(1.0, 8.0), error_factor=3.0)
        assert json.dumps(chunked) == json.dumps(want)
    finally:
        sink.close()
    assert not (tmp_path / recorder.SPOOL).exists()
    assert (tmp_path / "results.csv").read_text() == ",".join(columns) + "\n" + recorder.format_csv_rows(data)


def test_a_streamed_run_that_does_not_fit_the_disk_is_refused_before_it_starts(fmus, tmp_path, monkeypatch):
    real = shutil.disk_usage

    def small(path):
        return real(path)._replace(free=10**6)

    monkeypatch.setattr(outputs.shutil, "disk_usage", small)
    out = tmp_path / "o"
    with pytest.raises(harness.HelicosimError) as err:
        harness.run("tracking_gust", out=out, stream=True)
    text = str(err.value)
    assert (
        f"--out {out}: the run [0, 200] s needs 2e+04 steps of 0.01 s: its record needs up to " in text
        and "1000000 bytes (0.000931 GiB) are free" in text
    )
    needed = int(text.split("needs up to ")[1].split()[0])
    assert needed >= 20001 * 30 * 8  # at least the doubles themselves
    assert not out.exists() and not list(tmp_path.iterdir())  # nothing left behind, the lock released
    monkeypatch.setattr(outputs.shutil, "disk_usage", real)
    assert harness.run("tracking_gust", out=out, stream=True, stop_time=2.0, window=(0, 2)).ok


def test_cli_run_streams_and_refuses_a_run_larger_than_the_disk(fmus, tmp_path, monkeypatch, capsys):
    from helicosim.app import main

    csv = tmp_path / "long.csv"
    csv.write_text("time,eps_ref,psi_ref\n0,0,0\n1e6,0,0\n")
    monkeypatch.setattr(
        outputs.shutil, "disk_usage", lambda p: shutil._ntuple_diskusage(10**12, 10**11, 10**9)
    )
    assert main(["run", str(csv), "--window", "0", "10", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "needs 1e+08 steps of 0.01 s: its record needs up to" in err, err
    assert "1000000000 bytes (0.931 GiB) are free" in err, err
    assert "Traceback" not in err


def test_stream_needs_an_output_folder_and_a_record_in_memory_keeps_its_limit(fmus, tmp_path, monkeypatch):
    with pytest.raises(harness.HelicosimError, match="pass out="):
        harness.run("tracking_gust", stream=True)
    monkeypatch.setattr(api, "MAX_RECORD_BYTES", 1000)
    with pytest.raises(harness.HelicosimError, match="streams it to disk"):
        harness.run("tracking_gust")


@pytest.mark.parametrize("coupling", ["gauss-seidel", "jacobi"])
@pytest.mark.parametrize("version", [2, 3])
def test_a_streamed_run_an_fmu_terminates_is_the_bytes_of_the_one_in_memory(
    tmp_path, monkeypatch, version, coupling
):
    """Two Steps FMUs driven by the scenario; the first ends the run at 4 s, in the seventh
    buffer of 64 rows: the second finishes that step in Python on the window's rows."""
    from interop_fmus import steps_fmu

    fmu = steps_fmu(version, tmp_path / "fmus")
    p = tmp_path / "chain.toml"
    p.write_text(
        f'step = 0.01\ncoupling = "{coupling}"\norder = ["first", "second"]\n'
        f'[components.first]\nfmu = "{fmu}"\n[components.second]\nfmu = "{fmu}"\n'
        "[scenario]\nu = ['first.u', 'second.u']\n"
    )
    csv = tmp_path / "u.csv"
    csv.write_text("time,u\n0,1\n3,2.5\n3,4\n20,-1\n")
    kw = {"system": p, "set_values": ["first.stop_count=5"], "raise_on_failure": False}
    whole = harness.run(csv, out=tmp_path / "memory", **kw)
    monkeypatch.setenv("HELICOSIM_RECORD_CHUNK_ROWS", "64")
    streamed = harness.run(csv, out=tmp_path / "stream", stream=True, **kw)
    assert whole.status == streamed.status == "terminated" and whole.message == streamed.message
    assert streamed.rows == whole.rows == 401
    for name in ("results.csv", "metrics.json"):
        assert _digest(tmp_path / "stream" / name) == _digest(tmp_path / "memory" / name), name


def test_a_run_with_text_outputs_keeps_its_record_whole_when_asked_to_stream(counter_fmu, tmp_path):
    """String outputs are read in Python at every row: such a run is not streamed, and
    writes the same files as without ``stream``."""
    p = tmp_path / "alone.toml"
    p.write_text(f'step = 0.01\n[components.counter]\nfmu = "{counter_fmu}"\n')
    whole = harness.run(None, system=p, stop_time=0.5, out=tmp_path / "memory")
    kept = harness.run(None, system=p, stop_time=0.5, out=tmp_path / "stream", stream=True)
    assert kept.streamed_rows is None and kept.rows == len(kept.data) == whole.rows == 51
    assert kept.text == whole.text and len(kept.text["counter.label"]) == 51
    for name in ("results.csv", "strings.csv", "metrics.json"):
        assert _digest(tmp_path / "stream" / name) == _digest(tmp_path / "memory" / name), name
    assert not (tmp_path / "stream" / recorder.SPOOL).exists()


@pytest.mark.parametrize(("interval", "chunk"), [(0.07, "97"), (0.5, "13"), (0.01, "97")])
def test_an_output_interval_writes_every_nth_row_and_the_last_and_measures_every_step(
    fmus, tmp_path, monkeypatch, interval, chunk
):
    """``--output-interval``: results.csv holds rows 0, n, 2n, ... and the last row, each the
    bytes of that row of the full record; metrics.json is the full run's (every step)."""
    stop = 20.0
    whole = harness.run("tracking_gust", out=tmp_path / "memory", stop_time=stop, window=(1.0, stop))
    monkeypatch.setenv("HELICOSIM_RECORD_CHUNK_ROWS", chunk)
    thin = harness.run(
        "tracking_gust",
        out=tmp_path / "thin",
        stop_time=stop,
        window=(1.0, stop),
        stream=True,
        output_interval=interval,
    )
    every = round(interval / 0.01)
    lines = (tmp_path / "memory" / "results.csv").read_text().splitlines()
    rows = list(range(0, len(lines) - 1, every))
    if rows[-1] != len(lines) - 2:
        rows.append(len(lines) - 2)  # the last row, also when the interval does not end there
    assert (tmp_path / "thin" / "results.csv").read_text().splitlines() == [lines[0]] + [
        lines[1 + r] for r in rows
    ]
    assert _digest(tmp_path / "thin" / "metrics.json") == _digest(tmp_path / "memory" / "metrics.json")
    assert thin.rows == whole.rows and thin.manifest["output_interval"] == interval
    assert "output_interval" not in whole.manifest


@pytest.mark.parametrize("value", ["0", "-0.5", "0.015", "nan", "1e400"])
def test_a_bad_output_interval_is_refused_before_the_run(fmus, tmp_path, capsys, value):
    from helicosim.app import main

    assert main(["run", "tracking_gust", "--out", str(tmp_path / "o"), "--output-interval", value]) == 2
    err = capsys.readouterr().err
    assert "--output-interval" in err and "Traceback" not in err
    assert not (tmp_path / "o").exists()


def test_an_output_interval_needs_a_streamed_run(fmus, tmp_path):
    with pytest.raises(harness.HelicosimError, match="output_interval .* stream=True"):
        harness.run("tracking_gust", out=tmp_path / "o", stop_time=1.0, output_interval=0.1)
