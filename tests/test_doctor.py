"""CLI tier, `helicosim doctor`: the right verdict per host kind, and the right advice, for
a third-party pythonfmu FMU, the native FMUs (FMI 2.0 and 3.0), an FMU without a binary for
this platform, and one with a corrupt binary."""

from __future__ import annotations

import os
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

pytestmark = pytest.mark.integration


def doctor(fmu: Path, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "helicosim", "doctor", str(fmu), *args],
        capture_output=True,
        text=True,
        timeout=300,
    )


def _rewrite(
    src: Path, dest: Path, drop: str | None = None, replace: tuple[str, bytes] | None = None
) -> Path:
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dest, "w") as zout:
        for item in zin.infolist():
            if item.filename == drop:
                continue
            data = replace[1] if replace and item.filename == replace[0] else zin.read(item.filename)
            zout.writestr(item, data)
    return dest


def test_a_pythonfmu_fmu_loads_in_python_hosts_and_not_in_c_hosts_without_libpython(counter_fmu):
    proc = doctor(counter_fmu)
    assert proc.returncode == 1, proc.stdout
    out = proc.stdout
    assert "kind: pythonfmu" in out and "of the Python C API" in out
    assert "fmpy - Python hosts (fmpy, helicosim, a Python process): loads" in out
    assert "c - C/C++ hosts" in out and "does not load" in out
    assert "undefined symbol: _Py" in out
    assert "fix: start the C host with LD_PRELOAD=" in out and "libpython3" in out
    assert doctor(counter_fmu, "--host", "fmpy").returncode == 0


@pytest.mark.parametrize("variant", ["native", "fmi3"])
def test_a_native_fmu_loads_in_every_host_kind(variant_fmus, variant):
    proc = doctor(variant_fmus[variant]["plant"])
    assert proc.returncode == 0, proc.stdout
    assert proc.stdout.count(": loads") == 2 and "Python C API" not in proc.stdout
    assert "NEEDED: libm.so.6, libc.so.6" in proc.stdout


def test_an_fmu_without_a_binary_for_this_platform_loads_nowhere_and_says_what_is_there(
    variant_fmus, tmp_path
):
    fmu = _rewrite(
        variant_fmus["native"]["plant"], tmp_path / "Heli3Dof.fmu", drop="binaries/linux64/Heli3Dof.so"
    )
    proc = doctor(fmu)
    assert proc.returncode == 1
    assert (
        "binaries: darwin64, win64; this platform needs binaries/linux64/Heli3Dof.so: MISSING" in proc.stdout
    )
    assert "no binary for this platform (linux64)" in proc.stdout and "compile its sources/" in proc.stdout


def test_a_corrupt_binary_is_reported_and_the_doctor_survives(variant_fmus, tmp_path):
    fmu = _rewrite(
        variant_fmus["native"]["plant"],
        tmp_path / "Heli3Dof.fmu",
        replace=("binaries/linux64/Heli3Dof.so", b"\x7fELF" + bytes(range(256)) * 8),
    )
    proc = doctor(fmu)
    assert proc.returncode == 1, proc.stdout
    assert "Traceback" not in proc.stderr
    assert "is not a shared library for this platform" in proc.stdout
    assert proc.stdout.count("failed to load") == 2 and "damaged or built for another platform" in proc.stdout


def test_a_file_that_is_not_an_fmu_is_an_input_error(tmp_path):
    bad = tmp_path / "x.fmu"
    bad.write_text("not a zip")
    proc = doctor(bad)
    assert proc.returncode == 2 and "not an FMU" in proc.stderr and "Traceback" not in proc.stderr
    assert doctor(tmp_path / "missing.fmu").returncode == 2


def test_the_fmpy_trial_writes_only_inside_its_own_folder(variant_fmus, tmp_path):
    """The trial's archive is made in the doctor's own temporary folder: a link planted in
    TMPDIR under any name is left alone, nothing is left there, and two doctors at once
    do not share a file."""
    own_tmp = tmp_path / "tmp"
    own_tmp.mkdir()
    victim = tmp_path / "victim.txt"
    victim.write_text("precious")
    for name in ("probe.zip", "probe.fmu"):
        (own_tmp / name).symlink_to(victim)
    env = {**os.environ, "TMPDIR": str(own_tmp)}
    cmd = [sys.executable, "-m", "helicosim", "doctor", "--host", "fmpy"]
    procs = [
        subprocess.Popen([*cmd, str(variant_fmus["native"][c])], env=env, stdout=subprocess.PIPE, text=True)
        for c in ("plant", "controller")
    ]
    for proc in procs:
        out, _ = proc.communicate(timeout=300)
        assert proc.returncode == 0 and ": loads" in out, out
    assert victim.read_text() == "precious"
    assert sorted(p.name for p in own_tmp.iterdir()) == ["probe.fmu", "probe.zip"]


def test_an_archive_with_a_damaged_binary_is_reported_without_a_traceback(variant_fmus, tmp_path):
    fmu = tmp_path / "Heli3Dof.fmu"
    fmu.write_bytes(variant_fmus["native"]["plant"].read_bytes())
    with zipfile.ZipFile(fmu) as z:
        info = z.getinfo("binaries/linux64/Heli3Dof.so")
        at = info.header_offset + 30 + len(info.filename.encode()) + len(info.extra) + info.compress_size // 2
    data = bytearray(fmu.read_bytes())
    data[at] ^= 0xFF  # one byte of the compressed binary: its CRC no longer matches
    fmu.write_bytes(bytes(data))
    proc = doctor(fmu)
    assert proc.returncode == 1 and "Traceback" not in proc.stderr, proc.stderr
    assert "binaries/linux64/Heli3Dof.so: cannot be unpacked" in proc.stdout
    assert proc.stdout.count("does not load") == 2 and "the archive is damaged" in proc.stdout
