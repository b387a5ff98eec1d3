"""CLI and harness tier, reliability: nothing outside --out is touched, exports replace
only on request, run folders are locked, values are what the FMU gets, absurd inputs are
refused, processes end with their parent. Each test is named after its case.

The signal tests wait for evidence of progress (a lock file, the child's CPU time, a
record) instead of a fixed sleep, and none asserts a wall-clock bound."""

from __future__ import annotations

import json
import os
import re
import signal
import stat
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import pandas as pd
import pytest
from waiting import alive, children, finish, popen, wait_for

from conftest import ROOT
from helicosim import harness
from helicosim.errors import HelicosimError
from helicosim.harness.cli.main import main

pytestmark = pytest.mark.integration

SYSTEM = ROOT / "systems" / "closed_loop.toml"


def _short(tmp_path, t_end=2.0, name="s.csv"):
    p = tmp_path / name
    p.write_text(f"time,eps_ref,psi_ref\n0,0,0\n{t_end},0,0\n")
    return p


def _cli(*args, **kwargs):
    return popen(
        [sys.executable, "-m", "helicosim", *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        **kwargs,
    )


def _suite(tmp_path, *entries: str) -> Path:
    p = tmp_path / "suite.toml"
    p.write_text("".join(f"[[entry]]\n{e}\nstop_time = 1.0\nwindow = [0.0, 1.0]\n\n" for e in entries))
    return p


def test_suite_fmus_on_an_entry_of_another_system_is_refused_and_switches_a_shipped_one(
    variant_fmus, tmp_path, capsys
):
    """--fmus chooses the FMUs of the shipped system: an entry on a system file of its own
    would run its own FMUs whatever --fmus says, so that is refused; an entry naming a
    shipped variant runs on the variant asked for."""
    from helicosim.harness.batch import suite

    own = tmp_path / "own.toml"
    own.write_text(f'extends = "{ROOT / "systems" / "closed_loop_native.toml"}"\n')
    manifest = _suite(tmp_path, f'id = "a"\nscenario = "stabilization"\nsystem = "{own}"')
    assert main(["suite", str(manifest), "--fmus", "fmi3", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert (
        f"{manifest}: entry[0] (a).system = '{own}': --fmus fmi3 chooses the FMUs of the shipped system"
        in err
    )
    shipped = _suite(
        tmp_path,
        f'id = "a"\nscenario = "stabilization"\nsystem = "{ROOT / "systems" / "closed_loop_native.toml"}"',
    )
    (entry,) = suite.load_manifest(shipped, "fmi3").entries
    assert Path(entry.system).name == "closed_loop_fmi3.toml"


# -- 1. paths: nothing outside --out -----------------------------------------------------------
@pytest.mark.parametrize("bad_id", ["../victim/precious", "..", ".", "", "a/b", "/abs", ".hidden"])
def test_suite_id_that_is_not_a_name_is_refused_and_nothing_outside_out_is_touched(
    fmus, tmp_path, capsys, bad_id
):
    victim = tmp_path / "victim" / "precious"
    victim.mkdir(parents=True)
    (victim / "keep.txt").write_text("mine")
    out = tmp_path / "work" / "out"
    manifest = _suite(tmp_path, f'id = {json.dumps(bad_id)}\nscenario = "stabilization"')
    before = sorted(str(p) for p in tmp_path.rglob("*"))
    assert main(["suite", str(manifest), "--jobs", "1", "--out", str(out)]) == 2
    assert "not a valid name" in capsys.readouterr().err
    assert sorted(str(p) for p in tmp_path.rglob("*")) == before, "nothing was created or removed"
    assert (victim / "keep.txt").read_text() == "mine"


def test_path_rule_refuses_every_escape(tmp_path):
    from helicosim.pathrule import inside

    (tmp_path / "root").mkdir()
    (tmp_path / "root" / "link").symlink_to(tmp_path)
    for name in ["../x", "/etc/passwd", "link/x", "a/../../x", ".", ""]:
        with pytest.raises(HelicosimError):
            inside(tmp_path / "root", name, "name")
    assert inside(tmp_path / "root", "a/b.json", "name") == (tmp_path / "root" / "a" / "b.json").resolve()


@pytest.mark.parametrize("value", ["0", "1", "-1", "abc", "1e9", "²", " 64"])
def test_a_record_chunk_size_that_is_not_a_whole_number_of_rows_is_refused(
    fmus, tmp_path, capsys, monkeypatch, value
):
    monkeypatch.setenv("HELICOSIM_RECORD_CHUNK_ROWS", value)
    out = tmp_path / "o"
    assert main(["run", str(_short(tmp_path)), "--window", "0", "2", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert f"HELICOSIM_RECORD_CHUNK_ROWS={value!r}: expected a whole number of rows, at least 2" in err, err
    assert not out.exists() and "Traceback" not in err


@pytest.mark.parametrize("damage", ["crc", "member-path"])
def test_an_fmu_that_cannot_be_unpacked_is_an_input_error_leaving_nothing(variant_fmus, tmp_path, damage):
    fmu = tmp_path / "Heli3Dof.fmu"
    source = variant_fmus["native"]["plant"]
    if damage == "crc":
        data = bytearray(source.read_bytes())
        with zipfile.ZipFile(source) as z:
            info = z.getinfo("binaries/linux64/Heli3Dof.so")
            at = (
                info.header_offset
                + 30
                + len(info.filename.encode())
                + len(info.extra)
                + info.compress_size // 2
            )
        data[at] ^= 0xFF  # one byte of the compressed binary: its CRC no longer matches
        fmu.write_bytes(bytes(data))
        expected = "Bad CRC-32 for file 'binaries/linux64/Heli3Dof.so'"
    else:
        fmu.write_bytes(source.read_bytes())
        with zipfile.ZipFile(fmu, "a") as z:
            z.writestr("resources/a:b.txt", "x")
        expected = "Illegal path resources/a:b.txt"
    system = tmp_path / "s.toml"
    system.write_text(
        f'extends = "{ROOT / "systems" / "closed_loop_native.toml"}"\n[components.plant]\nfmu = "{fmu}"\n'
    )
    own_tmp = tmp_path / "tmp"
    own_tmp.mkdir()
    proc = subprocess.run(
        [sys.executable, "-m", "helicosim", "run", str(_short(tmp_path)), "--system", str(system)]
        + ["--window", "0", "2", "--out", str(tmp_path / "o")],
        capture_output=True,
        text=True,
        env={**os.environ, "TMPDIR": str(own_tmp)},
        timeout=300,
    )
    assert proc.returncode == 2, proc.stderr
    assert f"{fmu}: cannot unpack the FMU: {expected}" in proc.stderr and "Traceback" not in proc.stderr
    assert list(own_tmp.iterdir()) == [] and not (tmp_path / "o").exists()


def test_a_stepping_loop_that_is_neither_c_nor_python_is_refused(fmus, tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("HELICOSIM_LOOP", "pyhton")
    out = tmp_path / "o"
    assert main(["run", str(_short(tmp_path)), "--window", "0", "2", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "HELICOSIM_LOOP='pyhton': expected c or python" in err and "Traceback" not in err, err
    assert not out.exists()


def test_a_lock_file_that_is_a_symbolic_link_is_refused_and_its_target_left_alone(fmus, tmp_path, capsys):
    victim = tmp_path / "victim.txt"
    victim.write_text("precious")
    (tmp_path / ".o.lock").symlink_to(victim)
    out = tmp_path / "o"
    assert main(["run", str(_short(tmp_path)), "--window", "0", "2", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert f"--out {out}: its lock file {tmp_path / '.o.lock'} is a symbolic link" in err, err
    assert victim.read_text() == "precious" and not out.exists()


def test_a_mount_point_is_told_from_a_folder():
    from helicosim.harness.engine import outputs

    assert outputs._mount_point(Path("/proc")) and outputs._mount_point(Path("/"))
    assert not outputs._mount_point(ROOT)


def test_an_out_that_is_a_mount_point_is_refused_before_the_run(fmus, tmp_path, capsys):
    """A run is written beside ``--out`` and moved into place: a mounted folder (a volume in
    a container, say) cannot be replaced, which is said before the run starts."""
    mnt = tmp_path / "mnt"
    mnt.mkdir()
    proc = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=4m", "tmpfs", str(mnt)], capture_output=True)
    if proc.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {proc.stderr.decode().strip()}")
    try:
        assert main(["run", str(_short(tmp_path)), "--window", "0", "2", "--out", str(mnt)]) == 2
        err = capsys.readouterr().err
        assert f"--out {mnt}: is a mount point" in err and f"(e.g. {mnt / 'run'})" in err, err
        assert list(mnt.iterdir()) == [] and sorted(p.name for p in tmp_path.iterdir()) == ["mnt", "s.csv"]
        assert main(["run", str(_short(tmp_path)), "--window", "0", "2", "--out", str(mnt / "run")]) == 0
    finally:
        subprocess.run(["umount", str(mnt)], check=False)


def test_a_run_that_cannot_be_moved_into_place_says_where_its_record_is(fmus, tmp_path, capsys, monkeypatch):
    from helicosim.harness.engine import outputs

    out = tmp_path / "o"
    real = os.replace

    def busy(src, dst):
        if Path(dst) == out:
            raise OSError(16, "Device or resource busy")
        return real(src, dst)

    monkeypatch.setattr(outputs.os, "replace", busy)
    assert main(["run", str(_short(tmp_path)), "--window", "0", "2", "--out", str(out)]) != 0
    err = capsys.readouterr().err
    assert f"could not move the results into {out}: Device or resource busy; they are in" in err, err
    assert "Traceback" not in err
    (kept,) = tmp_path.glob(".o.partial*")
    assert json.loads((kept / "manifest.json").read_text())["status"] == "complete"


@pytest.mark.parametrize("command", ["export-ssp", "export-fmu"])
def test_export_target_dev_null_is_refused(fmus, command, capsys):
    before = os.stat("/dev/null")
    assert main([command, "--out", "/dev/null", "--force"]) == 2
    assert "not a regular file" in capsys.readouterr().err
    after = os.stat("/dev/null")
    assert stat.S_ISCHR(after.st_mode) and after.st_ino == before.st_ino


@pytest.mark.parametrize("command", ["export-ssp", "export-fmu"])
def test_export_target_directory_is_refused(fmus, tmp_path, command, capsys):
    target = tmp_path / "dir"
    target.mkdir()
    assert main([command, "--out", str(target)]) == 2
    assert "is a folder" in capsys.readouterr().err
    assert list(target.iterdir()) == [] and sorted(p.name for p in tmp_path.iterdir()) == ["dir"]


def test_export_target_existing_file_needs_force(fmus, tmp_path, capsys):
    target = tmp_path / "loop.ssp"
    target.write_text("a user's file")
    assert main(["export-ssp", "--out", str(target)]) == 2
    assert "exists; pass --force to replace it" in capsys.readouterr().err
    assert target.read_text() == "a user's file"
    assert main(["export-ssp", "--out", str(target), "--force"]) == 0
    assert "SystemStructure.ssd" in zipfile.ZipFile(target).namelist()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["loop.ssp"], "no temporary file is left"


def test_export_target_in_proc_is_an_input_error(fmus, capsys):
    assert main(["export-ssp", "--out", "/proc/helicosim-nope/x.ssp"]) == 2
    err = capsys.readouterr().err
    assert "cannot write it" in err and "Traceback" not in err


def test_two_concurrent_runs_into_one_out_one_refused_other_complete(fmus, tmp_path):
    out = tmp_path / "same"
    first = _cli("run", str(_short(tmp_path, 20.0)), "--window", "0", "10", "--out", str(out))
    lock = tmp_path / ".same.lock"
    wait_for("the first run's lock", lambda: lock.is_file() and lock.read_text().strip(), first)
    os.kill(first.pid, signal.SIGSTOP)  # the first writer holds the folder for as long as needed
    try:
        second = subprocess.run(
            [
                sys.executable,
                "-m",
                "helicosim",
                "run",
                str(_short(tmp_path, 1.0, "t.csv")),
                "--window",
                "0",
                "1",
            ]
            + ["--out", str(out)],
            capture_output=True,
            text=True,
        )
    finally:
        os.kill(first.pid, signal.SIGCONT)
    assert second.returncode == 2, second.stderr
    assert f"another process (pid {first.pid}" in second.stderr and "Traceback" not in second.stderr
    _, err = finish(first)
    assert first.returncode == 0, err
    man = json.loads((out / "manifest.json").read_text())
    assert man["status"] == "complete" and man["stop_time"] == 20.0
    assert not lock.exists() and not list(tmp_path.glob(".same.*"))


def test_failed_run_folder_with_a_users_file_is_not_replaced(fmus, tmp_path, capsys):
    out = tmp_path / "o"
    out.mkdir()
    (out / "manifest.json").write_text(json.dumps({"status": "failed"}))
    (out / "results.csv").write_text("time\n0\n")
    (out / "notes.txt").write_text("my notes")
    csv = _short(tmp_path)
    for extra in ([], ["--force"]):
        assert main(["run", str(csv), "--window", "0", "2", "--out", str(out), *extra]) == 2
        assert "notes.txt" in capsys.readouterr().err
    assert (out / "notes.txt").read_text() == "my notes"
    assert (out / "results.csv").read_text() == "time\n0\n"
    (out / "notes.txt").unlink()
    assert main(["run", str(csv), "--window", "0", "2", "--out", str(out)]) == 0  # a failed run alone
    assert sorted(p.name for p in out.iterdir()) == ["manifest.json", "metrics.json", "results.csv"]


def test_result_folder_mode_follows_the_umask_not_0700(fmus, tmp_path):
    old = os.umask(0o022)
    try:
        harness.run(_short(tmp_path), out=tmp_path / "o", window=(0, 2))
    finally:
        os.umask(old)
    assert stat.S_IMODE((tmp_path / "o").stat().st_mode) == 0o755


def test_ssp_component_source_outside_the_archive_is_refused(fmus, tmp_path):
    from helicosim.harness.exchange.ssp_export import export_ssp
    from helicosim.harness.system.load import load_system

    good = export_ssp(SYSTEM, tmp_path / "good.ssp")
    bad = tmp_path / "bad.ssp"
    with zipfile.ZipFile(good) as zin, zipfile.ZipFile(bad, "w") as zout:
        for item in zin.infolist():
            data = zin.read(item.filename)
            if item.filename == "SystemStructure.ssd":
                text = data.decode()
                first = text.index('source="resources/', text.index("<ssd:Component"))
                end = text.index('"', first + len('source="'))
                data = (text[:first] + 'source="../../../../../etc/passwd' + text[end:]).encode()
            zout.writestr(item, data)
    with pytest.raises(HelicosimError, match="leaves the SSP"):
        load_system(bad)


# -- 2. values are what the FMU gets -------------------------------------------------------------
@pytest.mark.parametrize(
    "value", ["4294968296", "2147483648", "-2147483649"], ids=["2^32+1000", "2^31", "-2^31-1"]
)
def test_integer_2_32_and_beyond_int32_is_refused_before_running(fmus, tmp_path, capsys, value):
    out = tmp_path / "o"
    args = ["run", str(_short(tmp_path)), "--window", "0", "2", "--out", str(out)]
    assert main([*args, "--set", f"plant.encoder_counts_eps={value}"]) == 2
    err = capsys.readouterr().err
    assert (
        f"plant.encoder_counts_eps = {value} does not fit an FMI Integer ([-2147483648, 2147483647], 32-bit"
        in err
    )
    assert not out.exists() and not list(tmp_path.glob(".o*"))


def test_integer_in_int32_but_outside_declared_range_is_refused(fmus, tmp_path, capsys):
    assert main(["run", str(_short(tmp_path)), "--window", "0", "2", "--out", str(tmp_path / "o"),
                 "--set", "plant.encoder_counts_eps=-5"]) == 2  # fmt: skip
    assert "outside its declared range" in capsys.readouterr().err


def test_controller_pid_with_set_controller_mode_1_is_refused_naming_both(fmus, tmp_path, capsys):
    out = tmp_path / "o"
    args = ["run", str(_short(tmp_path)), "--window", "0", "2", "--out", str(out), "--controller", "pid"]
    assert main([*args, "--set", "controller.mode=1"]) == 2
    err = capsys.readouterr().err
    assert "--set controller.mode=1 contradicts --controller pid" in err and "controller.mode = 2" in err
    assert not out.exists()
    assert main([*args, "--set", "controller.mode=2"]) == 0, "agreeing with the choice is fine"


def test_manifest_records_the_start_values_the_fmu_reports(fmus, tmp_path):
    from interop_fmus import steps_fmu

    res = harness.run(_short(tmp_path), choices={"controller": "pid"}, out=tmp_path / "o", window=(0, 2))
    man = json.loads((tmp_path / "o" / "manifest.json").read_text())
    assert man["start_values"]["controller.mode"] == 2 and res.warnings == []
    # the Steps test FMU (tests/c/steps_fmi2.c) takes a stop_count above 100 as 100, silently
    fmu = steps_fmu(2, tmp_path / "steps")
    system = tmp_path / "steps.toml"
    system.write_text(f'step = 0.01\n[components.steps]\nfmu = "{fmu}"\n')
    for asked, got in ((50, 50), (500, 100)):
        out = tmp_path / f"p{asked}"
        res = harness.run(
            None, system=system, stop_time=1.0, out=out, set_values=[f"steps.stop_count={asked}"]
        )
        man = json.loads((out / "manifest.json").read_text())
        assert man["start_values"]["steps.stop_count"] == got
        clamped = [w for w in res.warnings if "steps.stop_count" in w]
        assert clamped == (
            [] if asked == got else [f"start value steps.stop_count = {asked}: the FMU reports {got}"]
        ), clamped


# -- 5. finite but absurd inputs ----------------------------------------------------------------
@pytest.mark.parametrize("where", ["set", "csv"])
def test_number_with_underscore_1_000_is_refused(fmus, tmp_path, capsys, where):
    if where == "set":
        args = [str(_short(tmp_path)), "--set", "plant.J_eps=1_000"]
        expected = "'1_000' is not a decimal number"
    else:
        csv = tmp_path / "u.csv"
        csv.write_text("time,eps_ref,psi_ref\n0,0,0\n2,1_000,0\n")
        args, expected = [str(csv)], "row 3, column 'eps_ref'"
    assert main(["run", *args, "--window", "0", "2", "--out", str(tmp_path / "o")]) == 2
    assert expected in capsys.readouterr().err


@pytest.mark.parametrize("value", ["٠.٠٥", "０.05", "0.0٥"])
def test_a_number_in_other_digits_than_0_to_9_is_refused(fmus, tmp_path, capsys, value):
    """``float`` reads every script's decimal digits (``float("٠.٠٥") == 0.05``); a value
    written so is refused, in ``--set`` and in a scenario cell."""
    args = [str(_short(tmp_path)), "--set", f"controller.mu_eps={value}"]
    assert main(["run", *args, "--window", "0", "2", "--out", str(tmp_path / "o")]) == 2
    assert f"{value!r} is not a decimal number (write numbers in the digits 0-9)" in capsys.readouterr().err
    csv = tmp_path / "u.csv"
    csv.write_text(f"time,eps_ref,psi_ref\n0,0,0\n2,{value},0\n")
    assert main(["run", str(csv), "--window", "0", "2", "--out", str(tmp_path / "o2")]) == 2
    assert f"row 3, column 'eps_ref': non-numeric value {value!r}" in capsys.readouterr().err


# -- 3. sweeps refuse what cannot work ----------------------------------------------------------
SWEEP = """
fmus = "native"
scenarios = ["tracking_gust"]
controllers = {controllers}
params = "paper"
samples = {samples}
stop_time = 2.0
window = [0.0, 2.0]

[vary]
{vary}
"""


def _sweep_spec(tmp_path, vary: str, controllers='["astw", "pid"]', samples=4, name="spec.toml") -> Path:
    p = tmp_path / name
    p.write_text(SWEEP.format(vary=vary, controllers=controllers, samples=samples))
    return p


@pytest.mark.parametrize(
    "mean,sd,lo,hi", [(0.0, 1.0, 5.0, 6.0), (0.0, 0.01, 0.05, 0.06), (0.0, 1.0, -31.0, -30.0), (2.0, 0.5, -1e9, 0.0),
                      (0.01, 0.02, 0.0, 1e9), (0.0, 1.0, -1.0, 2.0)],
)  # fmt: skip
def test_truncated_normal_samples_inside_its_bounds_as_scipy_truncnorm(tmp_path, mean, sd, lo, hi):
    from scipy.stats import truncnorm

    from helicosim.harness.batch.sweep import load_spec

    spec = load_spec(
        _sweep_spec(tmp_path, f'"plant.r_psi" = {{ normal = [{mean}, {sd}], min = {lo}, max = {hi} }}')
    )
    (v,) = spec.varied
    a, b = (lo - mean) / sd, (hi - mean) / sd
    for u in [1e-6, 0.01, 0.25, 0.5, 0.75, 0.99, 0.999999]:
        x = v.value(u, None)
        assert lo <= x <= hi
        assert x == pytest.approx(truncnorm.ppf(u, a, b, loc=mean, scale=sd), rel=1e-9, abs=1e-12 * sd)
    assert len({v.value(u, None) for u in (0.1, 0.5, 0.9)}) == 3, "samples differ"


@pytest.mark.parametrize(
    "bounds,expected",
    [("min = 6.0, max = 5.0", "empty or inverted"), ("min = 5.0, max = 5.0", "empty or inverted"),
     ("min = 50.0, max = 60.0", "no representable probability")],
    ids=["inverted", "empty", "beyond-the-tail"],
)  # fmt: skip
def test_truncated_normal_empty_or_inverted_truncation_is_refused(tmp_path, bounds, expected):
    from helicosim.errors import SystemFileError
    from helicosim.harness.batch.sweep import load_spec

    with pytest.raises(SystemFileError, match=expected):
        load_spec(_sweep_spec(tmp_path, f'"plant.r_psi" = {{ normal = [0.0, 0.01], {bounds} }}'))


def test_sweep_varying_controller_mode_with_controller_choices_is_refused_naming_both(fmus, tmp_path, capsys):
    spec = _sweep_spec(tmp_path, '"controller.mode" = { choice = [1, 2] }')
    assert main(["sweep", str(spec), "--out", str(tmp_path / "o"), "--jobs", "1"]) == 2
    err = capsys.readouterr().err
    assert "vary.controller.mode contradicts controllers" in err and "'astw' sets controller.mode = 1" in err
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("variant", ["", "_native", "_fmi3"], ids=["python", "native", "fmi3"])
def test_plant_do_step_1e6_s_needs_too_many_substeps_and_returns_error_with_the_reason(
    variant_fmus, tmp_path, variant
):
    """A doStep over the substep limit is refused as a call (fmi2Error / fmi3Error, the
    instance usable) in every build, with the reason, instead of running for hours."""
    from helicosim.core.plant import MAX_SUBSTEPS

    system = tmp_path / "long_step.toml"
    system.write_text(f'extends = "{ROOT / "systems" / f"closed_loop{variant}.toml"}"\nstep = 1000000.0\n')
    res = harness.run(
        _short(tmp_path, 1e6), system=system, window=(0, 1e6), raise_on_failure=False, out=tmp_path / "o"
    )
    assert res.status == "failed" and "plant" in res.message
    assert "DoStep at t = 0 s returned Error" in res.message, res.message
    assert f"needs more than {MAX_SUBSTEPS} RK4 substeps of at most h_int = 0.001 s" in res.message


def test_plant_substep_limit_leaves_the_shipped_steps_alone():
    from helicosim.core.plant import MAX_SUBSTEPS, HeliPlant, PlantParams

    plant = HeliPlant(PlantParams(h_int=1e-6))
    plant.advance(0.01)  # 10^4 substeps: inside the limit
    with pytest.raises(ValueError, match="needs more than"):
        plant.advance(1e-6 * (MAX_SUBSTEPS + 1))
    with pytest.raises(ValueError, match="needs more than"):
        HeliPlant(PlantParams()).advance(1e308)


def test_run_larger_than_the_disk_is_refused_before_allocating_with_peak_rss_under_budget(fmus, tmp_path):
    """The streamed record of 10^11 steps (about 80 TB) does not fit the output folder's
    disk: refused before anything runs, naming the folder and the bytes needed and free;
    the whole process stays under a budget of 1 GiB of resident memory."""
    budget_kib = 2**20
    probe = (
        "import resource, subprocess, sys\n"
        "p = subprocess.run(sys.argv[1:], capture_output=True, text=True)\n"
        "print(p.returncode, resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss)\n"
        "sys.stderr.write(p.stderr)\n"
    )
    proc = subprocess.run(
        [sys.executable, "-c", probe, sys.executable, "-m", "helicosim", "run", str(_short(tmp_path, 1e9)),
         "--window", "0", "10", "--out", str(tmp_path / "o")],
        capture_output=True, text=True,
    )  # fmt: skip
    code, rss_kib = map(int, proc.stdout.split())
    assert code == 2 and f"--out {tmp_path / 'o'}: the run [0, 1e+09] s needs 1e+11 steps" in proc.stderr, (
        proc.stderr
    )
    assert " bytes (" in proc.stderr and "GiB) are free" in proc.stderr
    assert rss_kib < budget_kib, f"peak RSS {rss_kib} KiB"
    assert "Traceback" not in proc.stderr


def test_eps_ref_1e308_gives_status_error_naming_component_and_variable(fmus, tmp_path, capsys):
    csv = tmp_path / "big.csv"
    csv.write_text("time,eps_ref,psi_ref\n0,1e308,0\n2,1e308,0\n")
    out = tmp_path / "o"
    assert main(["run", str(csv), "--window", "0", "2", "--out", str(out)]) == 1
    err = capsys.readouterr().err
    assert "run error: controller.u1 is inf at t = 0 s, from finite inputs" in err and "Warning" not in err
    man = json.loads((out / "manifest.json").read_text())
    assert man["status"] == "error" and "controller.u1" in man["message"]
    with pytest.raises(harness.SimulationError, match="controller.u1 is inf"):
        harness.run(csv, window=(0, 2))


# -- 4. processes ---------------------------------------------------------------------------------
def _sweep_cli(spec, out, jobs="2"):
    return _cli("sweep", str(spec), "--out", str(out), "--jobs", jobs)


def _long_sweep(tmp_path) -> Path:
    return _sweep_spec(tmp_path, '"plant.tau_m" = { uniform = [0.0, 0.05] }', samples=64).parent / "spec.toml"


@pytest.mark.parametrize("what", ["sweep", "sweep-dask", "suite"])
def test_workers_gone_within_5_s_of_the_parents_sigkill(variant_fmus, tmp_path, what):
    out = tmp_path / "o"
    quiet = {"stdout": subprocess.DEVNULL, "stderr": subprocess.DEVNULL}  # no pipe a worker could hold
    if what.startswith("sweep"):
        args = ["sweep", str(_long_sweep(tmp_path)), "--out", str(out), "--jobs", "2"]
        if what == "sweep-dask":  # a Dask LocalCluster's worker processes
            args += ["--scheduler", "local"]
    else:
        args = ["suite", "--jobs", "2", "--out", str(out)]
    proc = popen([sys.executable, "-m", "helicosim", *args], **quiet)
    wait_for("two workers", lambda: len(children(proc.pid)) >= 2, proc)
    if what.startswith("sweep"):
        wait_for("a finished sweep run", lambda: len(list((out / "runs").glob("*.json"))) >= 1, proc)
    workers = children(proc.pid)
    assert len(workers) >= 2, workers
    proc.kill()
    proc.wait()
    # the kernel sends each worker SIGKILL when the parent dies (PR_SET_PDEATHSIG)
    deadline = time.monotonic() + 5.0
    while any(alive(w) for w in workers) and time.monotonic() < deadline:
        time.sleep(0.05)
    survivors = [w for w in workers if alive(w)]
    for w in survivors:  # a failed test leaves no process behind
        os.kill(w, signal.SIGKILL)
    assert not survivors, "workers outlived their parent"


def test_sigterm_sweep_exits_143_with_a_message_and_keeps_finished_records(variant_fmus, tmp_path):
    out = tmp_path / "o"
    proc = _sweep_cli(_long_sweep(tmp_path), out)
    wait_for("2 finished runs", lambda: len(list((out / "runs").glob("*.json"))) >= 2, proc)
    workers = children(proc.pid)
    proc.send_signal(signal.SIGTERM)
    _, err = finish(proc)
    assert proc.returncode == 143, err
    wait_for("the workers to end", lambda: not any(alive(w) for w in workers))  # none outlives the sweep
    assert "sweep interrupted by SIGTERM" in err and "rerun the same command to resume" in err
    assert "Traceback" not in err
    records = list((out / "runs").glob("*.json"))
    assert len(records) >= 2 and all(json.loads(p.read_text())["status"] == "complete" for p in records)
    assert (out / "sweep.parquet").is_file()


# `helicosim sweep` interrupted, then signalled again while it writes its table and summary
# (from inside build_table, and from inside the summary): the second signal waits for them
_SIGNAL_WHILE_WRITING = """
import os, sys
from helicosim.harness.batch import sweep, sweep_report
from helicosim.app import main

first, again = int(sys.argv[1]), int(sys.argv[2])
real_table, real_summary = sweep.build_table, sweep_report.write_summary

def table(*args, **kwargs):
    os.kill(os.getpid(), again)
    return real_table(*args, **kwargs)

def summary(*args, **kwargs):
    os.kill(os.getpid(), again)
    return real_summary(*args, **kwargs)

real_run_todo = sweep._run_todo
def run_todo(paths, spec, todo, *args):
    # the first signal once two runs are recorded (the pool stops, the sweep is interrupted)
    import threading, time
    runs = next(iter(paths.values())).parent
    def watch():
        while len(list(runs.glob("*.json"))) < 2:
            time.sleep(0.01)
        os.kill(os.getpid(), first)
    threading.Thread(target=watch, daemon=True).start()
    return real_run_todo(paths, spec, todo, *args)

sweep._run_todo, sweep.build_table, sweep_report.write_summary = run_todo, table, summary
sys.exit(main(sys.argv[3:]))
"""


@pytest.mark.parametrize(
    "first, again",
    [(signal.SIGINT, signal.SIGINT), (signal.SIGTERM, signal.SIGTERM), (signal.SIGINT, signal.SIGTERM)],
)
def test_a_second_signal_while_the_table_is_written_waits_for_it(variant_fmus, tmp_path, first, again):
    out = tmp_path / "o"
    args = ["sweep", str(_long_sweep(tmp_path)), "--out", str(out), "--jobs", "2"]
    proc = popen(
        [sys.executable, "-c", _SIGNAL_WHILE_WRITING, str(int(first)), str(int(again)), *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    _, err = finish(proc)
    assert proc.returncode == (143 if signal.SIGTERM in (first, again) else 130), err
    assert "rerun the same command to resume" in err and "Traceback" not in err, err
    records = list((out / "runs").glob("*.json"))
    table = pd.read_parquet(out / "sweep.parquet")
    assert len(records) >= 2 and len(table) == len(records)
    assert len(pd.read_csv(out / "sweep.csv")) == len(records)
    assert "runs recorded" in (out / "summary.md").read_text()
    assert not list(out.glob(".*.part"))


# `helicosim run` signalled after its last step: inside the metrics' pass over the record, or
# while its files are written
_RUN_SIGNAL_AFTER_THE_LOOP = """
import os, sys
from helicosim.harness import api
from helicosim.app import main

sig, where = int(sys.argv[1]), sys.argv[2]
real = getattr(api, where)

def signalled(*args, **kwargs):
    os.kill(os.getpid(), sig)
    return real(*args, **kwargs)

setattr(api, where, signalled)
sys.exit(main(sys.argv[3:]))
"""


@pytest.mark.parametrize("where", ["compute_metrics", "write_results"])
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_a_signal_after_the_runs_last_step_waits_for_its_record(fmus, tmp_path, sig, where):
    """The loop catches a signal itself (the partial record kept); after its last step the
    signal waits until the metrics and files are written whole, then the command exits 130."""
    out = tmp_path / "o"
    args = ["run", str(_short(tmp_path)), "--window", "0", "2", "--out", str(out)]
    proc = popen(
        [sys.executable, "-c", _RUN_SIGNAL_AFTER_THE_LOOP, str(int(sig)), where, *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    _, err = finish(proc)
    assert proc.returncode == 130, err
    assert (
        f"interrupted ({signal.Signals(sig).name}) after the run (complete)" in err and "Traceback" not in err
    )
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["status"] == "complete" and manifest["recorded_until"] == 2.0
    assert len((out / "results.csv").read_text().splitlines()) == 202
    assert json.loads((out / "metrics.json").read_text())
    assert not list(tmp_path.glob(".o.*"))  # no temporary folder left beside it


# `helicosim suite` interrupted, then signalled again while it prints its table and writes
# suite.json: the second signal waits for them
_SUITE_SIGNAL_WHILE_WRITING = """
import os, sys, threading, time
from pathlib import Path
from helicosim.harness.batch import suite
from helicosim.app import main

first, again, out = int(sys.argv[1]), int(sys.argv[2]), Path(sys.argv[3])
real_table = suite.format_table

def table(*args, **kwargs):
    os.kill(os.getpid(), again)
    return real_table(*args, **kwargs)

def watch():
    while len(list(out.glob("*/manifest.json"))) < 3:
        time.sleep(0.01)
    os.kill(os.getpid(), first)

suite.format_table = table
threading.Thread(target=watch, daemon=True).start()
sys.exit(main(["suite", "--jobs", "2", "--out", str(out)]))
"""


@pytest.mark.parametrize("first, again", [(signal.SIGINT, signal.SIGINT), (signal.SIGTERM, signal.SIGTERM)])
def test_a_second_signal_while_the_suite_writes_suite_json_waits_for_it(fmus, tmp_path, first, again):
    out = tmp_path / "suite"
    proc = popen(
        [sys.executable, "-c", _SUITE_SIGNAL_WHILE_WRITING, str(int(first)), str(int(again)), str(out)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    _, err = finish(proc)
    assert proc.returncode == (143 if again == signal.SIGTERM else 130), err
    assert "suite interrupted by" in err and "Traceback" not in err, err
    doc = json.loads((out / "suite.json").read_text())
    assert doc["interrupted"] is True and len(doc["entries"]) >= 1


# `helicosim sweep` with the signal sent while the parent waits for the next run to end,
# from inside the wait (the queue the ended runs are put on, blocked in its C code), and
# while the pool's thread puts an ended run on it. Raised inside a wait on other threads'
# locks (concurrent.futures.wait() takes every future's lock in turn), a KeyboardInterrupt
# once left a lock held, and the pool's manager thread, which the interpreter joins at exit,
# waited for it forever: the pool now raises it only between two waits
_SIGNAL_INSIDE_WAIT = """
import multiprocessing, os, queue, sys, threading
from helicosim.harness.batch import pool
from helicosim.app import main

calls = puts = 0

class Queue(queue.SimpleQueue):
    def _signal(self):
        workers = [p.pid for p in multiprocessing.active_children()]
        print("workers:", *workers, file=sys.stderr, flush=True)
        os.kill(os.getpid(), int(sys.argv[1]))

    def get(self, *args, **kwargs):
        global calls
        calls += 1
        if calls == 3 and sys.argv[2] == "get":
            # from another thread, 50 ms on: the main thread is blocked in get() by then
            threading.Timer(0.05, self._signal).start()
        return super().get(*args, **kwargs)

    def put(self, item, *args, **kwargs):
        global puts
        puts += 1
        if puts == 2 and sys.argv[2] == "put":
            self._signal()  # in the pool's thread, on its way to the queue
        return super().put(item, *args, **kwargs)

pool.queue.SimpleQueue = Queue
sys.exit(main(sys.argv[3:]))
"""


@pytest.mark.parametrize("where", ["get", "put"])
@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT], ids=["sigterm", "sigint"])
def test_sweep_signalled_inside_the_pools_wait_exits_and_leaves_no_process(
    variant_fmus, tmp_path, sig, where
):
    out = tmp_path / "o"
    args = ["sweep", str(_long_sweep(tmp_path)), "--out", str(out), "--jobs", "2"]
    proc = popen(
        [sys.executable, "-c", _SIGNAL_INSIDE_WAIT, str(int(sig)), where, *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    _, err = finish(proc)  # a hang is killed and fails here
    assert proc.returncode == (143 if sig == signal.SIGTERM else 130), err
    assert f"sweep interrupted by {sig.name}" in err and "Traceback" not in err, err
    workers = [int(w) for w in re.search(r"^workers:(.*)$", err, re.M).group(1).split()]
    assert len(workers) == 2, err
    wait_for("the workers to end", lambda: not any(alive(w) for w in workers))


@pytest.mark.parametrize("jobs", ["1", "2"])
def test_sigterm_suite_exits_143_with_a_message_and_keeps_finished_entries(fmus, tmp_path, jobs):
    out = tmp_path / "suite"
    proc = _cli("suite", "--jobs", jobs, "--out", str(out))
    # a worker writes its next entry's run only after it returned the previous entry: with
    # one more run folder than workers, at least one entry is finished in the parent
    n = int(jobs) + 1
    wait_for(f"{n} suite runs written", lambda: len(list(out.glob("*/manifest.json"))) >= n, proc)
    workers = children(proc.pid)
    proc.send_signal(signal.SIGTERM)
    _, err = finish(proc)
    assert proc.returncode == 143, err
    wait_for("the workers to end", lambda: not any(alive(w) for w in workers))  # none outlives the suite
    assert "suite interrupted by SIGTERM" in err and "Traceback" not in err
    doc = json.loads((out / "suite.json").read_text())
    assert doc["interrupted"] is True and len(doc["entries"]) >= 1


def test_stale_partial_folder_of_a_sigkilled_run_is_cleaned_by_the_next_run(fmus, tmp_path):
    from waiting import cpu_seconds

    out = tmp_path / "o"
    proc = _cli("run", str(_short(tmp_path, 2000.0)), "--window", "0", "10", "--out", str(out))
    wait_for("the run's temporary folder", lambda: list(tmp_path.glob(".o.partial-*")), proc)
    cpu0 = cpu_seconds(proc.pid)
    wait_for("the run's loop", lambda: cpu_seconds(proc.pid) > cpu0 + 0.5, proc)
    proc.kill()
    proc.communicate()
    assert list(tmp_path.glob(".o.partial-*")), "the killed run left its temporary folder"
    assert main(["run", str(_short(tmp_path)), "--window", "0", "2", "--out", str(out)]) == 0
    assert not list(tmp_path.glob(".o.*")), "the next run into the same place removed it"


@pytest.mark.parametrize(
    "vary,expected",
    [
        ('"plant.eps" = { uniform = [0.0, 0.1] }', "plant.eps is an output"),
        ('"plant.Vf" = { uniform = [0.0, 1.0] }', "driven by the connection controller.Vf"),
        ('"plant.F_psi" = { uniform = [0.0, 1.0] }', "driven by the scenario column 'F_psi'"),
        ('gust = { scale = ["F_nope"], uniform = [0.5, 2.0] }', "scale column 'F_nope' is not a column"),
        (
            '"plant.M_hh" = { uniform = [1.0, 2.0] }',
            "vary.plant.M_hh: no variable 'M_hh' in component 'plant'",
        ),
        (
            '"plant.K_F" = { uniform = [-1.0, 0.1] }',
            "vary.plant.K_F: uniform = [-1, 0.1] reaches outside the declared range [0, inf] N/V of plant.K_F",
        ),
        ('"plant.Ts_eps" = { choice = [0.0, 6.0] }', "outside the declared range [0, 5] N.m of plant.Ts_eps"),
        (
            '"plant.r_psi" = { normal = [0.01, 0.005] }',
            "reaches outside the declared range [0, inf] N.m.s/rad of plant.r_psi: give min and max",
        ),
        (
            '"plant.r_psi" = { normal = [0.01, 0.005], min = -0.001 }',
            "normal = [0.01, 0.005] truncated to [-0.001, inf] reaches outside the declared range",
        ),
    ],
    ids=[
        "varied-output",
        "varied-connected-input",
        "varied-driven-input",
        "absent-column",
        "unknown-variable",
        "uniform-outside-range",
        "choice-outside-range",
        "normal-untruncated",
        "normal-truncated-outside",
    ],
)
def test_sweep_varying_what_cannot_work_is_refused_before_the_first_sample(
    variant_fmus, tmp_path, capsys, vary, expected
):
    spec = _sweep_spec(tmp_path, vary)
    assert main(["sweep", str(spec), "--out", str(tmp_path / "o"), "--jobs", "1"]) == 2
    assert expected in capsys.readouterr().err
    assert not (tmp_path / "o" / "runs").exists(), "no sample ran"


def test_sweep_distributions_inside_the_declared_range_pass_the_check(variant_fmus, tmp_path):
    """A normal truncated inside the range and a relative band around a positive base are
    no problem of the range check (nothing runs: jobs_of is the check and the sampling)."""
    from helicosim.harness.batch import sweep

    vary = '"plant.r_psi" = { normal = [0.01, 0.005], min = 0.0 }\n"plant.K_F" = { relative = 0.2 }'
    jobs, values, _ = sweep.jobs_of(sweep.load_spec(_sweep_spec(tmp_path, vary)))
    assert len(jobs) == 8 and all(v["plant.r_psi"] >= 0.0 and v["plant.K_F"] > 0.0 for v in values)


@pytest.mark.parametrize(
    "name", ["sample", "controller", "status", "feasible", "passed a", "a/max_abs_e_eps_deg"]
)
def test_sweep_factor_named_as_a_table_column_is_refused_at_load(tmp_path, capsys, name):
    spec = _sweep_spec(tmp_path, f'"{name}" = {{ scale = ["F_theta"], uniform = [0.5, 2.0] }}')
    assert main(["sweep", str(spec), "--out", str(tmp_path / "o"), "--jobs", "1"]) == 2
    err = capsys.readouterr().err
    assert f"{spec}: vary.{name}: this name is one of the sweep table's own columns" in err, err


def test_sweep_factor_listing_a_column_twice_is_refused_at_load(tmp_path, capsys):
    spec = _sweep_spec(tmp_path, 'gust = { scale = ["F_theta", "F_theta"], uniform = [0.5, 2.0] }')
    assert main(["sweep", str(spec), "--out", str(tmp_path / "o"), "--jobs", "1"]) == 2
    assert f"{spec}: vary.gust.scale: 'F_theta' is listed twice" in capsys.readouterr().err


def test_two_runs_that_would_share_a_record_file_are_refused():
    from helicosim.harness.batch import sweep

    spec = type("Spec", (), {"path": Path("spec.toml")})()
    jobs = [sweep.Job(0, "s.csv", "x_y", (), ()), sweep.Job(0, "s_x.csv", "y", (), ())]
    with pytest.raises(HelicosimError, match=r"spec.toml: scenario 's.csv' with controller 'x_y' and scenario "
                       r"'s_x.csv' with controller 'y' would share the record file runs/00000_s_x_y.json"):  # fmt: skip
        sweep._check_keys(spec, jobs)
    sweep._check_keys(spec, jobs[:1])


def test_a_screen_that_raises_is_an_input_error_naming_it_and_the_sample(fmus, tmp_path, capsys, monkeypatch):
    (tmp_path / "myscreen.py").write_text(
        "def screen(start, columns):\n    raise RuntimeError('no model here')\n"
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    spec = _sweep_spec(tmp_path, '"plant.tau_m" = { uniform = [0.01, 0.05] }')
    spec.write_text(spec.read_text().replace("[vary]", '[feasibility]\nscreen = "myscreen:screen"\n\n[vary]'))
    assert main(["sweep", str(spec), "--out", str(tmp_path / "o"), "--jobs", "1"]) == 2
    err = capsys.readouterr().err
    assert f"{spec}: feasibility: myscreen:screen, sample 0: it raised RuntimeError: no model here" in err, (
        err
    )
    assert "Traceback" not in err


def test_a_sweep_summary_names_the_defaults_that_ran_and_counts_only_the_runs_that_ran(fmus, tmp_path):
    from helicosim.harness.batch import sweep_report

    spec = _sweep_spec(tmp_path, '"plant.tau_m" = { uniform = [0.01, 0.05] }', samples=1)
    text = "\n".join(
        ln for ln in spec.read_text().splitlines() if not ln.startswith(("controllers", "params"))
    )
    spec.write_text(text)
    assert main(["sweep", str(spec), "--out", str(tmp_path / "o"), "--jobs", "1"]) == 0
    summary = (tmp_path / "o" / "summary.md").read_text()
    assert "controllers the system's default (`default`) on the same samples" in summary
    assert "base parameter set the system's default;" in summary and "None" not in summary
    assert "1 runs recorded" in summary
    table = pd.DataFrame({"status": ["complete", "not run", "failed"]})
    assert sweep_report._recorded(table) == 2


def test_a_resumed_sweep_runs_again_the_records_that_are_not_a_finished_runs(fmus, tmp_path, capsys):
    """Records are written whole (a temporary file moved into place): one that does not
    read as the run's record was damaged or edited by hand, and is run again."""
    spec = _sweep_spec(tmp_path, '"plant.tau_m" = { uniform = [0.01, 0.05] }', samples=2)
    out = tmp_path / "o"
    assert main(["sweep", str(spec), "--out", str(out), "--jobs", "1"]) == 0
    before = pd.read_csv(out / "sweep.csv")
    runs = sorted((out / "runs").glob("*.json"))
    assert len(runs) == 4
    runs[0].write_text(runs[0].read_text()[:40])  # truncated
    edited = json.loads(runs[1].read_text())
    runs[1].write_text(json.dumps({**edited, "sample": 7}))
    runs[2].write_text(json.dumps({**edited, "status": "bogus"}))
    capsys.readouterr()
    assert main(["sweep", str(spec), "--out", str(out), "--jobs", "1"]) == 0
    err = capsys.readouterr().err
    assert "3 record(s) in" in err and "are not a finished run's record (damaged or edited" in err, err
    assert "3 to run" in err and "Traceback" not in err
    after = pd.read_csv(out / "sweep.csv")
    metrics = [c for c in before.columns if "/" in c]
    assert metrics and after[metrics].equals(before[metrics])


@pytest.mark.parametrize(
    "vary, expected",
    [
        ('"plant.tau_m" = { choice = [0.01, "b"] }', None),  # mixed: refused at load
        ('"plant.tau_m" = { choice = ["a", "b"] }', "choice lists 'a', which is not a valid finite Real value of plant.tau_m"),
        ('"plant.tau_m" = { choice = [0.01, nan] }', "choice lists nan, which is not a valid finite Real value of plant.tau_m"),
        ('"controller.prefilter" = { uniform = [0.0, 1.0] }', "which is not a valid Boolean value of controller.prefilter"),
    ],
    ids=["mixed", "strings", "nan", "uniform-boolean"],
)  # fmt: skip
def test_sweep_values_that_are_not_of_the_variables_type_are_refused_before_the_first_run(
    fmus, tmp_path, capsys, vary, expected
):
    spec = _sweep_spec(tmp_path, vary)
    assert main(["sweep", str(spec), "--out", str(tmp_path / "o"), "--jobs", "1"]) == 2
    err = capsys.readouterr().err
    assert f"{spec}: vary." in err and (expected is None or expected in err), err
    assert not (tmp_path / "o" / "runs").exists(), "no sample ran"


@pytest.mark.parametrize(
    "edit, expected",
    [
        (("stop_time = 2.0", "stop_time = -1.0"), "stop_time = -1: must lie after the system's start time 0 s"),
        (("stop_time = 2.0", "stop_time = 0.0"), "stop_time = 0: must lie after the system's start time 0 s"),
        (("stop_time = 2.0", "stop_time = 999.0"), "stop_time = 999: the scenario tracking_gust ends at 200 s"),
        (("window = [0.0, 2.0]\n", ""), "the system's metric window (give window = [T0, T1] in the spec): span "
                                        "[80, 200] s lies outside the run [0, 2] s of tracking_gust"),
        (('params = "paper"', 'params = "papr"'), "params = 'papr': not a parameter set of"),
        (('["tracking_gust"]', '["trackng_gust"]'), "scenarios[0]: trackng_gust: no such scenario file"),
        (('fmus = "native"', 'fmus = "nativ"'), "fmus = 'nativ': expected 'python' or 'native' or 'fmi3'"),
    ],
    ids=["negative", "zero", "past-the-scenario", "system-window", "params", "scenario", "fmus"],
)  # fmt: skip
def test_a_sweep_key_no_run_can_meet_or_naming_nothing_is_refused_naming_the_spec_and_key(
    fmus, tmp_path, capsys, edit, expected
):
    spec = _sweep_spec(tmp_path, '"plant.tau_m" = { uniform = [0.01, 0.05] }')
    assert edit[0] in spec.read_text()
    spec.write_text(spec.read_text().replace(*edit))
    assert main(["sweep", str(spec), "--out", str(tmp_path / "o"), "--jobs", "1"]) == 2
    err = capsys.readouterr().err
    assert f"{spec}: {expected}" in err, err
    assert not (tmp_path / "o" / "runs").exists(), "no sample ran"


@pytest.mark.parametrize("key, table", [("metrics", 'metrics = ["nope"]'), ("compare", 'compare = "nope"'),
                                        ("worst", 'worst = "nope"')])  # fmt: skip
def test_sweep_report_naming_a_metric_the_system_does_not_compute_is_refused(
    fmus, tmp_path, capsys, key, table
):
    spec = _sweep_spec(tmp_path, '"plant.tau_m" = { uniform = [0.01, 0.05] }')
    spec.write_text(spec.read_text() + f"\n[report]\n{table}\n")
    assert main(["sweep", str(spec), "--out", str(tmp_path / "o"), "--jobs", "1"]) == 2
    assert f"{spec}: report.{key}: the system computes no metric 'nope'" in capsys.readouterr().err
    assert not (tmp_path / "o" / "runs").exists()


def test_a_screens_numpy_numbers_are_kept_and_no_reason_is_an_empty_one(fmus, tmp_path, monkeypatch):
    (tmp_path / "npscreen.py").write_text(
        "import numpy as np\n"
        "def screen(start, columns):\n"
        "    return {'feasible': np.bool_(True), 'reason': None, 'a': np.float32(0.5), 'b': np.int64(3)}\n"
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    spec = _sweep_spec(tmp_path, '"plant.tau_m" = { uniform = [0.01, 0.05] }', samples=1)
    spec.write_text(spec.read_text().replace("[vary]", '[feasibility]\nscreen = "npscreen:screen"\n\n[vary]'))
    assert main(["sweep", str(spec), "--out", str(tmp_path / "o"), "--jobs", "1"]) == 0
    table = pd.read_parquet(tmp_path / "o" / "sweep.parquet")
    assert table["screen.a"].tolist() == [0.5, 0.5] and table["screen.b"].tolist() == [3.0, 3.0]
    assert table["screen_reason"].tolist() == ["", ""]


def test_sweep_listing_a_controller_twice_is_refused_at_load(tmp_path, capsys):
    spec = _sweep_spec(tmp_path, '"plant.tau_m" = { uniform = [0.0, 0.05] }', controllers='["astw", "astw"]')
    assert main(["sweep", str(spec), "--out", str(tmp_path / "o"), "--jobs", "1"]) == 2
    err = capsys.readouterr().err
    assert f"{spec}: controllers: 'astw' twice" in err and "Traceback" not in err
    assert len(err.strip().splitlines()) == 1
    assert not (tmp_path / "o").exists()


def test_sweep_controller_the_system_does_not_offer_is_named_in_the_specification(
    variant_fmus, tmp_path, capsys
):
    """An unknown controller is the specification's mistake: the error names its file and
    key (it named the system file, as if a choice were missing there)."""
    spec = _sweep_spec(tmp_path, '"plant.tau_m" = { uniform = [0.0, 0.05] }', controllers='["astw", "ASTW"]')
    assert main(["sweep", str(spec), "--out", str(tmp_path / "o"), "--jobs", "1"]) == 2
    err = capsys.readouterr().err
    assert f"{spec}: controllers: 'ASTW' is not a [choices.controller] option of " in err, err
    assert "(known: astw, astw-retuned, astw-robust, pid)" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "o").exists()


def test_sweep_criterion_on_an_unknown_metric_is_refused(variant_fmus, tmp_path, capsys):
    spec = _sweep_spec(tmp_path, '"plant.tau_m" = { uniform = [0.0, 0.05] }')
    spec.write_text(spec.read_text() + "\n[criteria]\nmax = { max_abs_e_nope_deg = 5.0 }\n")
    assert main(["sweep", str(spec), "--out", str(tmp_path / "o"), "--jobs", "1"]) == 2
    err = capsys.readouterr().err
    assert "criteria.max.max_abs_e_nope_deg: the system computes no metric" in err
    assert "max_abs_e_eps_deg" in err, "the known metrics are listed"


def test_sweep_samples_or_jobs_beyond_the_stated_limits_are_refused(variant_fmus, tmp_path, capsys):
    from helicosim.harness.batch.sweep_checks import MAX_SAMPLES, max_jobs

    vary = '"plant.tau_m" = { uniform = [0.0, 0.05] }'
    spec = _sweep_spec(tmp_path, vary, samples=MAX_SAMPLES + 1)
    assert main(["sweep", str(spec), "--out", str(tmp_path / "o")]) == 2
    assert f"more than the {MAX_SAMPLES} a sweep may draw" in capsys.readouterr().err
    spec = _sweep_spec(tmp_path, vary, samples=100_000_000_000, name="huge.toml")
    assert main(["sweep", str(spec), "--out", str(tmp_path / "o")]) == 2
    assert "a sweep may draw" in capsys.readouterr().err
    spec = _sweep_spec(tmp_path, vary, name="ok.toml")
    for command in (["sweep", str(spec)], ["suite"]):
        assert main([*command, "--out", str(tmp_path / "o"), "--jobs", str(max_jobs() + 1)]) == 2
        assert f"more than {max_jobs()} processes" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


def test_sweep_choice_of_mixed_types_1_5_and_x_is_refused(tmp_path, capsys):
    spec = _sweep_spec(tmp_path, '"plant.tau_m" = { choice = [1.5, "x"] }')
    assert main(["sweep", str(spec), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "mixes number and string values" in err and "Traceback" not in err


def test_sweep_resume_after_a_scenario_edit_is_refused_and_keeps_the_records(variant_fmus, tmp_path, capsys):
    csv = _short(tmp_path, 2.0, "mine.csv")
    spec = tmp_path / "spec.toml"
    spec.write_text(
        SWEEP.format(vary='"plant.tau_m" = { uniform = [0.0, 0.05] }', controllers='["astw"]', samples=2)
        .replace('scenarios = ["tracking_gust"]', 'scenarios = ["mine.csv"]')
    )  # fmt: skip
    out = tmp_path / "o"
    assert main(["sweep", str(spec), "--out", str(out), "--jobs", "1"]) == 0
    records = {p: p.read_bytes() for p in (out / "runs").glob("*.json")}
    assert len(records) == 2
    csv.write_text("time,eps_ref,psi_ref\n0,0.1,0\n2,0.1,0\n")  # the same spec text, another scenario
    capsys.readouterr()
    assert main(["sweep", str(spec), "--out", str(out), "--jobs", "1"]) == 2
    err = capsys.readouterr().err
    assert "its finished runs were made from other inputs" in err and "mine.csv" in err
    assert {p: p.read_bytes() for p in (out / "runs").glob("*.json")} == records


def test_sweep_resume_after_a_system_edit_is_refused_and_keeps_the_records(variant_fmus, tmp_path, capsys):
    system = tmp_path / "mine.toml"
    system.write_text(f'extends = "{ROOT / "systems" / "closed_loop_native.toml"}"\nstep = 0.01\n')
    spec = tmp_path / "spec.toml"
    spec.write_text(
        SWEEP.format(vary='"plant.tau_m" = { uniform = [0.0, 0.05] }', controllers='["astw"]', samples=2)
        .replace('fmus = "native"', f'system = "{system}"')
    )  # fmt: skip
    out = tmp_path / "o"
    assert main(["sweep", str(spec), "--out", str(out), "--jobs", "1"]) == 0
    records = {p: p.read_bytes() for p in (out / "runs").glob("*.json")}
    assert len(records) == 2
    system.write_text(system.read_text().replace("step = 0.01", "step = 0.02"))  # the same spec text
    capsys.readouterr()
    assert main(["sweep", str(spec), "--out", str(out), "--jobs", "1"]) == 2
    err = capsys.readouterr().err
    assert "its finished runs were made from other inputs" in err and "mine.toml" in err, err
    assert {p: p.read_bytes() for p in (out / "runs").glob("*.json")} == records


@pytest.mark.parametrize(
    "names", [["d1/x.csv", "d2/x.csv"], ["d1/x.csv", "d1/x.csv"], ["tracking", "tracking"]]
)
def test_sweep_with_two_scenarios_of_one_name_is_refused(tmp_path, capsys, names):
    for folder in ("d1", "d2"):
        (tmp_path / folder).mkdir()
        _short(tmp_path / folder, 2.0, "x.csv")
    spec = _sweep_spec(tmp_path, '"plant.tau_m" = { uniform = [0.0, 0.05] }', samples=2)
    spec.write_text(
        spec.read_text().replace('scenarios = ["tracking_gust"]', f"scenarios = {names!r}".replace("'", '"'))
    )
    assert main(["sweep", str(spec), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "a sweep's records are named after their scenario" in err and "Traceback" not in err, err
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize(
    "vary,expected",
    [
        ('"plant.encoder_counts_eps" = { uniform = [0, 5e9] }', ": sample "),  # a drawn value
        ('"plant.encoder_counts_eps" = { uniform = [-50, 50] }', ": uniform = [-50, 50] reaches outside"),
    ],
)
def test_sweep_drawing_values_a_variable_cannot_take_is_refused_before_the_first_sample(
    variant_fmus, tmp_path, capsys, vary, expected
):
    out = tmp_path / "o"
    assert main(["sweep", str(_sweep_spec(tmp_path, vary, samples=8)), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    what = "does not fit an FMI Integer" if "5e9" in vary else "the declared range [0, inf]"
    assert expected in err and what in err and "Traceback" not in err, err
    assert not (out / "runs").exists()


@pytest.mark.parametrize(
    "args",
    [
        ["run", "tracking", "--stop-time", "1_0e-1"],
        ["run", "tracking", "--window", "0", "1_0"],
        ["sweep", "x.toml", "--jobs", "1_000"],
        ["suite", "--jobs", "1_0"],
        ["study", "--jobs", "1_0"],
        ["compare", "tracking", "--rtol", "1_0"],
        ["compare", "tracking", "--stop-time", " 2"],
    ],
)
def test_number_with_underscore_1_000_in_an_option_is_refused(tmp_path, capsys, args):
    with pytest.raises(SystemExit) as exc:
        main([*args, "--out", str(tmp_path / "o")])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "is not a decimal number" in err or "is not a whole number" in err, err
    assert not (tmp_path / "o").exists()


def test_study_jobs_beyond_the_limit_is_refused_before_the_tables_run(tmp_path, capsys):
    assert main(["study", "--jobs", "1000", "--out", str(tmp_path / "o")]) == 2
    assert "--jobs 1000: more than" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


# -- 7. smaller items and tracebacks --------------------------------------------------------------
def test_scenario_time_1e308_is_an_input_error_not_an_overflow(fmus, tmp_path, capsys):
    csv = tmp_path / "t.csv"
    csv.write_text("time,eps_ref,psi_ref\n0,0,0\n1e308,0,0\n")
    assert main(["run", str(csv), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "more steps of 0.01 s than can be counted" in err and "Traceback" not in err


def test_binary_file_as_system_toml_is_an_input_error(tmp_path, capsys):
    binary = tmp_path / "system.toml"
    binary.write_bytes(bytes(range(256)))
    assert main(["check", str(binary)]) == 2
    assert "not a text file (UTF-8 TOML expected)" in capsys.readouterr().err


def test_scheduler_foo_is_an_input_error(tmp_path, capsys):
    assert main(["sweep", "--scheduler", "foo", "--out", str(tmp_path / "o")]) == 2
    assert "--scheduler 'foo': expected 'local' or a Dask scheduler's address" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


def test_scenarios_out_existing_file_is_an_input_error(tmp_path, capsys):
    target = tmp_path / "file"
    target.write_text("mine")
    assert main(["scenarios", "--out", str(target)]) == 2
    assert "is an existing file, not a folder" in capsys.readouterr().err
    assert target.read_text() == "mine"


def test_window_that_starts_before_the_run_is_refused(fmus, tmp_path, capsys):
    assert main(["run", str(_short(tmp_path)), "--window", "-5", "2", "--out", str(tmp_path / "o")]) == 2
    assert "metric window [-5, 2] s starts before the run [0, 2] s" in capsys.readouterr().err


def test_study_help_says_what_no_robustness_does_without_default_true(capsys):
    with pytest.raises(SystemExit):
        main(["study", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "--no-robustness leave out the robustness sweep" in text and "(default: True)" not in text


def test_compare_masters_libcosim_alone_has_no_key_error(fmus, tmp_path, capsys):
    pytest.importorskip("libcosimpy")
    code = main(
        [
            "compare",
            str(_short(tmp_path)),
            "--masters",
            "libcosim",
            "--stop-time",
            "2",
            "--out",
            str(tmp_path / "c"),
        ]
    )
    err = capsys.readouterr().err
    assert code in (0, 1) and "Traceback" not in err and "KeyError" not in err
    assert (tmp_path / "c" / "compare.png").is_file()


def test_suite_with_a_missing_csv_and_two_workers_is_refused_before_any_run(fmus, tmp_path):
    manifest = _suite(tmp_path, 'id = "a"\ncsv = "missing.csv"', 'id = "b"\nscenario = "stabilization"')
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "helicosim",
            "suite",
            str(manifest),
            "--jobs",
            "2",
            "--out",
            str(tmp_path / "o"),
        ],
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 2, proc.stderr  # entry a is refused before any run: its CSV is missing
    assert f"{manifest}: entry[0] (a): {tmp_path / 'missing.csv'}: no such scenario file" in proc.stderr
    assert "Traceback" not in proc.stderr and "FileNotFoundError" not in proc.stderr, proc.stderr
    assert not (tmp_path / "o" / "b").exists(), "no entry ran"


def test_sweep_piped_prints_progress_lines(variant_fmus, tmp_path):
    spec = _sweep_spec(tmp_path, '"plant.tau_m" = { uniform = [0.0, 0.05] }', samples=2)
    proc = subprocess.run(
        [sys.executable, "-m", "helicosim", "sweep", str(spec), "--out", str(tmp_path / "o"), "--jobs", "1"],
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 0, proc.stderr
    assert "sweep: 4 of 4 runs done" in proc.stderr


def _edited_ssp(tmp_path, old: str, new: str) -> Path:
    from helicosim.harness.exchange.ssp_export import export_ssp

    good = export_ssp(SYSTEM, tmp_path / "good.ssp")
    bad = tmp_path / "bad.ssp"
    with zipfile.ZipFile(good) as zin, zipfile.ZipFile(bad, "w") as zout:
        for item in zin.infolist():
            data = zin.read(item.filename)
            if item.filename == "SystemStructure.ssd":
                text = data.decode()
                assert text.count(old) == 1
                data = text.replace(old, new).encode()
            zout.writestr(item, data)
    return bad


@pytest.mark.parametrize(
    "new,expected",
    [
        ('<ssd:Connector name="Vf" kind="input">\n            <ssc:Integer />',
         "connector 'Vf' is declared Integer, the FMU's variable is Real"),
        ('<ssd:Connector name="Vf" kind="input">\n            <ssc:Real unit="rad" />',
         "connector 'Vf' is declared in rad, the FMU's variable is in V"),
        ('<ssd:Connector name="Vf" kind="output">\n            <ssc:Real unit="V" />',
         "connector 'Vf' is declared output, the FMU's variable is input"),
    ],
    ids=["declared-integer", "rad-for-a-V-port", "wrong-kind"],
)  # fmt: skip
def test_ssp_connector_that_contradicts_the_fmu_fails_the_contract_check(
    fmus, tmp_path, capsys, new, expected
):
    old = '<ssd:Connector name="Vf" kind="input">\n            <ssc:Real unit="V" />'
    bad = _edited_ssp(tmp_path, old, new)
    assert main(["check", str(bad)]) == 2
    assert expected in capsys.readouterr().out


def test_pythonfmu_controller_refuses_the_plants_fmu_state(fmus, slave_factory):
    from fmpy.fmi1 import FMICallException

    plant = slave_factory(fmus["plant"], name="plant")
    controller = slave_factory(fmus["controller"], name="controller")
    blob = plant.fmu.serializeFMUstate(plant.fmu.getFMUstate())
    with pytest.raises(FMICallException):
        controller.fmu.setFMUstate(controller.fmu.deSerializeFMUstate(blob))
    assert any(
        "the FMU state is one of Heli3Dof, not of Heli3DofController" in m for _, m in controller.messages
    )
    own = controller.fmu.getFMUstate()  # its own state is still taken
    controller.fmu.setFMUstate(controller.fmu.deSerializeFMUstate(controller.fmu.serializeFMUstate(own)))
    assert controller.step() == 0


@pytest.mark.parametrize("command", ["sweep", "suite"])
def test_two_concurrent_sweeps_or_suites_into_one_out_one_refused(fmus, tmp_path, capsys, command):
    from helicosim.pathrule import FolderLock

    out = tmp_path / "o"
    with FolderLock(out):  # another process writing there
        args = [command, *([str(_sweep_spec(tmp_path, '"plant.tau_m" = { uniform = [0.0, 0.05] }'))]
                          if command == "sweep" else []), "--out", str(out), "--jobs", "1"]  # fmt: skip
        assert main(args) == 2
        assert f"another process (pid {os.getpid()}" in capsys.readouterr().err
    assert not out.exists()


def test_dask_sweep_ctrl_c_to_the_process_group_shuts_down_quietly(variant_fmus, tmp_path):
    pytest.importorskip("distributed")
    out = tmp_path / "o"
    spec = _long_sweep(tmp_path)
    proc = popen(
        [sys.executable, "-m", "helicosim", "sweep", str(spec), "--scheduler", "local", "--jobs", "2"]
        + ["--out", str(out)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,  # its own process group, as a shell gives a command
    )
    wait_for("2 finished runs", lambda: len(list((out / "runs").glob("*.json"))) >= 2, proc)
    os.killpg(proc.pid, signal.SIGINT)  # a terminal's Ctrl-C reaches every process of the group
    _, err = finish(proc)
    assert proc.returncode == 130, err
    assert "Traceback" not in err and "KeyboardInterrupt" not in err and "INFO" not in err, err
    assert "sweep interrupted by SIGINT" in err


@pytest.mark.slow
def test_compare_readme_example_on_tracking_is_not_flagged_for_last_bit_voltage_differences(fmus, tmp_path):
    pytest.importorskip("libcosimpy")
    from helicosim.harness.hosts.compare import compare

    result = compare("tracking", ["helicosim", "helicosim-jacobi", "libcosim"], out=None)
    label = result["masters"]["libcosim"]["label"]
    assert label.startswith("explained: same semantics as helicosim-jacobi"), label


def test_run_files_are_the_files_write_results_writes(tmp_path):
    """The files a replaced run may lose are exactly those a run writes (strings.csv and the
    columnar record files too)."""
    import inspect

    from helicosim.harness import api
    from helicosim.harness.engine.outputs import COLUMNAR_FILES, RUN_FILES
    from helicosim.harness.engine.recorder import RECORD_FORMATS

    written = set(re.findall(r'out / "([^"]+)"', inspect.getsource(api.write_results)))
    assert written == set(RUN_FILES) and set(RECORD_FORMATS.values()) == set(COLUMNAR_FILES)


@pytest.mark.parametrize("variant", ["python", "native"])
def test_plant_refused_long_step_leaves_the_instance_usable(variant_fmus, tmp_path, variant):
    """fmi2DoStep over the substep limit returns fmi2Error and changes nothing: the same
    instance then takes the step in shorter pieces from the same communication point."""
    from fmpy import extract, read_model_description
    from fmpy.fmi1 import FMICallException
    from fmpy.fmi2 import FMU2Slave

    fmu = variant_fmus[variant]["plant"]
    md = read_model_description(str(fmu))
    slave = FMU2Slave(
        guid=md.guid,
        unzipDirectory=extract(str(fmu), str(tmp_path / "u")),
        modelIdentifier=md.coSimulation.modelIdentifier,
        instanceName="plant",
    )
    slave.instantiate()
    try:
        slave.setupExperiment(startTime=0.0)
        slave.enterInitializationMode()
        slave.exitInitializationMode()
        with pytest.raises(FMICallException) as refused:
            slave.doStep(0.0, 1e6)
        assert refused.value.status == 3  # fmi2Error
        slave.doStep(0.0, 0.01)  # fmpy raises unless fmi2OK
        slave.doStep(0.01, 0.01)
    finally:
        slave.terminate()
        slave.freeInstance()


def test_stale_folders_are_found_for_a_target_whose_name_holds_glob_characters(tmp_path):
    from helicosim.harness.engine import outputs

    out = tmp_path / "run[1]*"
    stale = [tmp_path / ".run[1]*.partial-abc", tmp_path / ".run[1]*.old-def"]
    for folder in stale:
        folder.mkdir()
        (folder / "results.csv").write_text("time\n")
    foreign = tmp_path / ".run[1]*.partial-xyz"  # holds something a run never writes: kept
    foreign.mkdir()
    (foreign / "notes.txt").write_text("mine")
    other = tmp_path / ".run1.partial-abc"  # another target's: kept
    other.mkdir()
    target = outputs.prepare(out)
    try:
        assert not any(f.exists() for f in stale)
        assert (foreign / "notes.txt").is_file() and other.is_dir()
    finally:
        outputs.discard(target)


_FOLDER_COMMANDS = {
    "run": ["run", "tracking_gust", "--fmus", "native", "--stop-time", "1", "--window", "0", "1"],
    "sweep": ["sweep", "--only", "0"],
    "suite": ["suite", "--only", "astw-paper-stabilization"],
    "calibrate": ["calibrate"],
    "study": ["study", "--no-robustness"],
    "compare": ["compare", "tracking_gust", "--masters", "helicosim", "--stop-time", "1"],
    "scenarios": ["scenarios"],
}


@pytest.mark.parametrize("command", sorted(_FOLDER_COMMANDS))
@pytest.mark.parametrize(
    "where,expected",
    [
        ("file", "is an existing file, not a folder"),
        ("below-a-file", "is a file, not a folder"),
        ("proc", "cannot write there"),
        ("proc-itself", "cannot write into it"),
        ("dangling-link", "is a symbolic link; name the folder itself"),
    ],
)
def test_an_out_folder_that_cannot_be_written_is_one_line_for_every_command(
    tmp_path, capsys, command, where, expected
):
    if where.startswith("proc") and not Path("/proc/self").is_dir():
        pytest.skip("no /proc here")
    afile = tmp_path / "afile"
    afile.write_text("mine")
    (tmp_path / "link").symlink_to(tmp_path / "nowhere")
    out = {
        "file": afile,
        "below-a-file": afile / "x",
        "proc": Path("/proc/helicosim-out"),
        "proc-itself": Path("/proc"),
        "dangling-link": tmp_path / "link",
    }[where]
    assert main([*_FOLDER_COMMANDS[command], "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert f"--out {out}: " in err and expected in err and "Traceback" not in err, err
    assert afile.read_text() == "mine" and not (tmp_path / "nowhere").exists()


def test_scenarios_replaces_csvs_of_the_same_names_only_with_force(tmp_path, capsys):
    out = tmp_path / "sc"
    out.mkdir()
    (out / "tracking.csv").write_text("mine")
    assert main(["scenarios", "--out", str(out)]) == 2
    assert "holds tracking.csv; pass --force to replace them" in capsys.readouterr().err
    assert (out / "tracking.csv").read_text() == "mine" and len(list(out.iterdir())) == 1
    assert main(["scenarios", "--out", str(out), "--force"]) == 0
    assert (out / "tracking.csv").read_text().startswith("time,")
    assert not [p for p in out.iterdir() if p.name.startswith(".")]  # no temporary file left


def test_scenarios_refuses_a_folder_in_the_place_of_a_csv_before_writing_any(tmp_path, capsys):
    out = tmp_path / "sc"
    (out / "tracking.csv").mkdir(parents=True)
    assert main(["scenarios", "--out", str(out), "--force"]) == 2
    assert "tracking.csv is not a file; move it or choose another folder" in capsys.readouterr().err
    assert sorted(p.name for p in out.iterdir()) == ["tracking.csv"]


def test_output_into_a_pipe_whose_reader_left_ends_quietly_with_141(tmp_path):
    import os
    import subprocess

    read, write = os.pipe()
    os.close(read)  # the reader has left before the first line
    cmd = [sys.executable, "-m", "helicosim", "scenarios", "--out", str(tmp_path / "sc")]
    try:
        proc = subprocess.run(cmd, stdout=write, stderr=subprocess.PIPE, text=True, timeout=120)
    finally:
        os.close(write)
    assert proc.returncode == 141, proc.stderr
    assert "Traceback" not in proc.stderr and "BrokenPipeError" not in proc.stderr, proc.stderr


@pytest.mark.skipif(not Path("/dev/full").exists(), reason="no /dev/full here")
@pytest.mark.parametrize("args", [["--version"], ["scenarios"]])
def test_output_onto_a_full_device_is_one_line_and_exit_1(args):
    import subprocess

    with open("/dev/full", "w") as full:
        proc = subprocess.run(
            [sys.executable, "-m", "helicosim", *args],
            stdout=full,
            stderr=subprocess.PIPE,
            text=True,
            timeout=120,
        )
    assert proc.returncode == 1, proc.stderr
    assert proc.stderr == "helicosim: error: cannot write the output: No space left on device\n", proc.stderr


@pytest.mark.parametrize(
    "command,marker",
    [
        (["suite", "--only", "astw-paper-stabilization"], "sweep.json"),
        (["suite", "--only", "astw-paper-stabilization"], "manifest.json"),
        (["study", "--no-robustness"], "suite.json"),
        (["study", "--no-robustness"], "calibration.json"),
    ],
)
def test_suite_and_study_refuse_a_folder_of_another_commands_results(tmp_path, capsys, command, marker):
    from helicosim.harness.engine.outputs import MARKERS

    out = tmp_path / "o"
    out.mkdir()
    (out / marker).write_text("{}")
    assert main([*command, "--out", str(out)]) == 2
    assert (
        f"--out {out}: holds {MARKERS[marker]} results ({marker}); choose another folder"
        in capsys.readouterr().err
    )
    assert sorted(p.name for p in out.iterdir()) == [marker], "nothing was written into it"
