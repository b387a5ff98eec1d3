"""The record beside results.csv as Parquet or an Arrow IPC file (``helicosim run --format``,
``run(..., formats=...)``): pandas reads back the record's doubles bit for bit, streamed over
several buffers or written whole, thinned by an output interval as results.csv is, cut at a
non-finite output where results.csv is; units in the fields' metadata; bad formats refused."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pyarrow.ipc
import pyarrow.parquet as pq
import pytest

from helicosim import harness

pytestmark = pytest.mark.integration

READ = {"parquet": pd.read_parquet, "arrow": pd.read_feather}


def _bits(df: pd.DataFrame) -> np.ndarray:
    return np.ascontiguousarray(df.to_numpy(dtype=np.float64)).view(np.uint64)


def _csv(path) -> pd.DataFrame:
    return pd.read_csv(path, dtype=np.float64)


@pytest.mark.parametrize("stream", [True, False])
def test_the_columnar_files_hold_the_records_doubles(fmus, tmp_path, monkeypatch, stream):
    whole = harness.run("tracking_gust", stop_time=30.0, window=(1.0, 29.0))  # held in memory
    monkeypatch.setenv("HELICOSIM_RECORD_CHUNK_ROWS", "700")  # several buffers: several row groups
    res = harness.run(
        "tracking_gust",
        out=tmp_path / "o",
        stop_time=30.0,
        window=(1.0, 29.0),
        stream=stream,
        formats=["parquet", "arrow"],
    )
    out = tmp_path / "o"
    for kind, read in READ.items():
        got = read(out / f"results.{kind}")
        assert list(got.columns) == whole.columns, kind
        assert np.array_equal(_bits(got), whole.data.view(np.uint64)), kind
    assert np.array_equal(_bits(_csv(out / "results.csv")), whole.data.view(np.uint64))
    assert pq.ParquetFile(out / "results.parquet").num_row_groups == 5  # 3001 rows, 700 a group
    if stream:
        assert np.array_equal(_bits(res.df), whole.data.view(np.uint64))  # df reads the Parquet file
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["record_files"] == ["results.parquet", "results.arrow"]
    assert res.metrics == whole.metrics


def test_each_field_carries_its_unit(fmus, tmp_path):
    out = tmp_path / "o"
    harness.run(
        "tracking_gust", out=out, stop_time=2.0, window=(0, 2), stream=True, formats=["parquet", "arrow"]
    )
    with pyarrow.ipc.open_file(out / "results.arrow") as f:
        schemas = {"parquet": pq.read_schema(out / "results.parquet"), "arrow": f.schema}
    for kind, schema in schemas.items():
        units = {f.name: (f.metadata or {}).get(b"unit", b"").decode() for f in schema}
        assert units["time"] == "s" and units["plant.eps_meas"] == "rad", kind
        assert units["controller.Vf"] == "V" and units["scenario.eps_ref"] == "", kind


def test_an_output_interval_thins_the_columnar_files_as_results_csv(fmus, tmp_path, monkeypatch):
    monkeypatch.setenv("HELICOSIM_RECORD_CHUNK_ROWS", "97")
    harness.run(
        "tracking_gust",
        out=tmp_path / "o",
        stop_time=20.0,
        window=(1.0, 20.0),
        stream=True,
        output_interval=0.07,  # 20 s is not on it: the last row is written as well
        formats=["arrow", "parquet"],
    )
    csv = _csv(tmp_path / "o" / "results.csv")
    assert csv["time"].iloc[-1] == 20.0 and len(csv) == 2000 // 7 + 2
    for kind, read in READ.items():
        assert np.array_equal(_bits(read(tmp_path / "o" / f"results.{kind}")), _bits(csv)), kind


def test_a_run_cut_at_a_non_finite_output_keeps_the_same_rows(fmus, tmp_path, monkeypatch):
    csv = tmp_path / "big.csv"
    csv.write_text("time,eps_ref,psi_ref\n0,0,0\n0.5,0,0\n0.51,1e308,0\n2,1e308,0\n")
    monkeypatch.setenv("HELICOSIM_RECORD_CHUNK_ROWS", "16")
    res = harness.run(
        csv, out=tmp_path / "o", window=(0, 2), raise_on_failure=False, stream=True, formats=["parquet"]
    )
    assert res.status == "error" and res.rows == 52
    got = pd.read_parquet(tmp_path / "o" / "results.parquet")
    assert len(got) == 52 and np.array_equal(_bits(got), _bits(_csv(tmp_path / "o" / "results.csv")))


def test_a_run_without_formats_writes_results_csv_alone(fmus, tmp_path):
    res = harness.run("tracking_gust", out=tmp_path / "o", stop_time=1.0, window=(0, 1), stream=True)
    assert sorted(p.name for p in (tmp_path / "o").iterdir()) == [
        "manifest.json",
        "metrics.json",
        "results.csv",
    ]
    assert "record_files" not in res.manifest


def test_an_unknown_format_or_one_without_a_folder_is_refused(fmus, tmp_path):
    with pytest.raises(harness.HelicosimError, match="record format 'xlsx': not one of csv, parquet, arrow"):
        harness.run("tracking_gust", out=tmp_path / "o", stop_time=1.0, formats=["xlsx"])
    with pytest.raises(harness.HelicosimError, match="output folder"):
        harness.run("tracking_gust", stop_time=1.0, formats=["parquet"])
    assert not (tmp_path / "o").exists()


def test_the_run_command_writes_and_names_the_files(fmus, tmp_path, capsys):
    from helicosim.app import main

    out = tmp_path / "o"
    argv = ["run", "tracking_gust", "--out", str(out), "--stop-time", "2", "--window", "0", "2"]
    assert main([*argv, "--format", "parquet"]) == 0
    assert "results.csv, results.parquet, metrics.json" in capsys.readouterr().out
    assert (out / "results.parquet").is_file() and not (out / "results.arrow").exists()
    with pytest.raises(SystemExit) as exc:  # argparse's choices: usage and exit 2
        main([*argv, "--format", "feather"])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "--format" in err and "invalid choice: 'feather'" in err and "Traceback" not in err


def test_force_replaces_a_run_that_wrote_columnar_files(fmus, tmp_path):
    """A run's columnar files are its own: --force replaces the folder, and a run without
    them leaves none of the old ones behind."""
    out = tmp_path / "o"
    kw = {"out": out, "stop_time": 1.0, "window": (0, 1), "stream": True}
    harness.run("tracking_gust", formats=["parquet", "arrow"], **kw)
    harness.run("tracking_gust", force=True, **kw)
    assert sorted(p.name for p in out.iterdir()) == ["manifest.json", "metrics.json", "results.csv"]


def test_a_full_disk_while_a_whole_record_is_written_is_one_error_and_no_leftover(
    fmus, tmp_path, monkeypatch
):
    """A record held in memory is written at the end: a columnar file that cannot be written
    fails the run as results.csv would (SimulationError naming the folder), the temporary
    folder is removed and the folder keeps the run it held."""
    from helicosim.harness.engine import recorder

    out = tmp_path / "o"
    harness.run("tracking_gust", out=out, stop_time=1.0, window=(0, 1))
    before = (out / "results.csv").read_bytes()

    def full(self, block):
        raise recorder.RecordWriteError("No space left on device")

    monkeypatch.setattr(recorder.ColumnarFile, "write", full)
    with pytest.raises(
        harness.SimulationError, match=r"could not write the results into .*No space left on device"
    ):
        harness.run("tracking_gust", out=out, stop_time=2.0, window=(0, 2), force=True, formats=["arrow"])
    assert (out / "results.csv").read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["o"]  # no temporary folder left


def test_a_full_disk_under_the_spool_names_the_reason(fmus, tmp_path, monkeypatch):
    from helicosim.harness.engine import recorder

    opened = recorder.RecordFile.open

    def open_on_a_full_device(self, columns, n_scenario):
        opened(self, columns, n_scenario)
        self._spool.close()
        self._spool = open("/dev/full", "w+b")  # noqa: SIM115 - closed by the record file

    monkeypatch.setattr(recorder.RecordFile, "open", open_on_a_full_device)
    with pytest.raises(harness.SimulationError, match="No space left on device"):
        harness.run("tracking_gust", out=tmp_path / "o", stop_time=100.0, window=(0, 100), stream=True)


def test_force_keeps_a_results_parquet_the_run_did_not_write(fmus, tmp_path):
    """A results.parquet in a run folder whose manifest does not list it is someone else's:
    replacing the run would delete it, so the folder is refused (as for any other file)."""
    out = tmp_path / "o"
    kw = {"out": out, "stop_time": 1.0, "window": (0, 1), "stream": True}
    harness.run("tracking_gust", **kw)
    pd.read_csv(out / "results.csv").to_parquet(out / "results.parquet")
    with pytest.raises(harness.HelicosimError, match=r"holds files that are not a run's \(results.parquet\)"):
        harness.run("tracking_gust", force=True, **kw)
    assert (out / "results.parquet").is_file()


@pytest.mark.parametrize("bad", [3, [["parquet"]], [None], ["Parquet"], "parquet,arrow"])
def test_bad_formats_are_one_error(fmus, tmp_path, bad):
    with pytest.raises(harness.HelicosimError, match="record format|expected a list of record formats"):
        harness.run("tracking_gust", out=tmp_path / "o", stop_time=1.0, window=(0, 1), formats=bad)
    assert not (tmp_path / "o").exists()


def test_formats_none_is_the_default(fmus, tmp_path):
    res = harness.run("tracking_gust", out=tmp_path / "o", stop_time=1.0, window=(0, 1), formats=None)
    assert "record_files" not in res.manifest


def test_the_disk_space_refusal_names_the_columnar_files(fmus, tmp_path, monkeypatch):
    import collections

    from helicosim.harness.engine import outputs

    usage = collections.namedtuple("usage", "total used free")
    monkeypatch.setattr(outputs.shutil, "disk_usage", lambda path: usage(10**6, 10**6 - 1000, 1000))
    with pytest.raises(harness.HelicosimError, match=r"\(results.csv, results.arrow and the spool"):
        harness.run(
            "tracking_gust", out=tmp_path / "o", stop_time=1.0, window=(0, 1), stream=True, formats=["arrow"]
        )


def test_a_run_with_a_columnar_format_imports_no_pandas(fmus, tmp_path):
    import subprocess
    import sys

    code = (
        "import sys\n"
        "from helicosim.app import main\n"
        f"assert main(['run', 'tracking_gust', '--out', {str(tmp_path / 'o')!r}, '--stop-time', '1',"
        " '--window', '0', '1', '--format', 'parquet', '--format', 'arrow']) == 0\n"
        "print('pandas' in sys.modules, 'pyarrow' in sys.modules)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.splitlines()[-1] == "False True"


def test_a_failed_last_row_still_closes_every_file(tmp_path):
    """RecordFile.close writes a thinned record's last row into every file; when a columnar
    file refuses it, results.csv, the spool and the columnar files are closed all the same and
    the first error is raised."""
    from helicosim.harness.engine import recorder

    rf = recorder.RecordFile(tmp_path, ["a.x"], every=3, formats=["parquet"])
    rf.open(["time", "a.x"], 0)
    rf.write(np.array([[0.0, 1.0], [0.1, 2.0], [0.2, 3.0], [0.3, 4.0], [0.4, 5.0]]))  # row 4 is the last
    csv_file, spool, (columnar,) = rf._csv, rf._spool, rf.columnar

    def refuse(block):
        raise recorder.RecordWriteError("No space left on device")

    columnar.write = refuse
    with pytest.raises(recorder.RecordWriteError, match="No space left on device"):
        rf.close()
    assert csv_file.closed and spool.closed and not columnar.is_open and not rf.is_open
    assert not (tmp_path / recorder.SPOOL).exists()
