"""FMU tier, process exit: pythonfmu's wrapper writes into freed memory at exit (its static
``pyState`` is destroyed before its ELF destructor resets it). The FMUs' C front releases
the state first; valgrind finds no invalid access in the FMU binaries, and a process that
has loaded them hundreds of times exits normally."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys

import pytest

from conftest import ROOT

pytestmark = pytest.mark.fmu

SCRIPT = ROOT / "tests" / "exercise_fmus.py"


def fmu_invalid_accesses(log: str) -> list[str]:
    """valgrind reports of an invalid read or write with a frame in an FMU binary."""
    blocks = re.split(r"\n==\d+== \n", log)
    return [
        b
        for b in blocks
        if re.search(r"Invalid (read|write)", b) and re.search(r"binaries/linux64/|_pythonfmu\.so", b)
    ]


def _valgrind(fmus: list, tmp_path, must_exit_cleanly: bool = True, *extra: str) -> str:
    env = {**os.environ, "PYTHONMALLOC": "malloc"}
    log = tmp_path / "valgrind.log"
    proc = subprocess.run(
        ["valgrind", f"--log-file={log}", sys.executable, str(SCRIPT), "1", *map(str, fmus), *extra],
        capture_output=True,
        text=True,
        env=env,
        timeout=900,
    )
    assert "exercised 1" in proc.stdout, proc.stderr[-2000:]
    if must_exit_cleanly:
        assert proc.returncode == 0, (proc.returncode, proc.stderr[-2000:])
    return log.read_text()


@pytest.mark.slow
@pytest.mark.skipif(shutil.which("valgrind") is None, reason="valgrind is not installed")
def test_valgrind_finds_no_invalid_access_in_the_fmu_binaries(fmus, tmp_path):
    bad = fmu_invalid_accesses(_valgrind([fmus["plant"], fmus["controller"]], tmp_path))
    assert bad == [], bad[0][:3000]


@pytest.mark.slow
@pytest.mark.skipif(shutil.which("valgrind") is None, reason="valgrind is not installed")
def test_valgrind_finds_the_invalid_write_without_the_c_front(tmp_path):
    """The same check on FMUs built without the C front, and without the harness's own
    protection: the defect is there (the test can fail)."""
    from helicosim.build import build_fmu, models

    plain = [build_fmu(script, tmp_path / "plain", shim=False) for script, _ in models()]
    # the corrupted heap may also crash the process at exit (SIGSEGV under valgrind)
    bad = fmu_invalid_accesses(_valgrind(plain, tmp_path, False, "--unprotected"))
    assert bad, "expected pythonfmu's invalid write at exit"
    assert any("finalizePythonInterpreter" in b or "onLibraryUnload" in b or "_dl_fini" in b for b in bad)


@pytest.mark.slow
def test_three_hundred_loads_in_one_process_exit_normally_three_times_in_a_row(fmus):
    """Three processes in a row, each loading the pythonfmu pair 300 times (about 45 s each),
    exit normally (the invalid write at exit itself is found by valgrind above)."""
    for run in range(3):
        proc = subprocess.run(
            [sys.executable, str(SCRIPT), "300", str(fmus["plant"]), str(fmus["controller"])],
            capture_output=True,
            text=True,
            timeout=900,
        )
        assert proc.returncode == 0 and "exercised 300" in proc.stdout, (
            run,
            proc.returncode,
            proc.stderr[-2000:],
        )


@pytest.mark.slow
@pytest.mark.skipif(shutil.which("valgrind") is None, reason="valgrind is not installed")
def test_harness_protects_itself_from_a_third_party_pythonfmu_fmu(counter_fmu, tmp_path):
    """A pythonfmu FMU without helicosim's C front, run by the harness: the harness releases
    the wrapper's state at exit (no invalid access); unprotected, valgrind finds the write."""
    fmu = counter_fmu
    found = {}
    for mode in ("protected", "--unprotected"):
        log = tmp_path / f"valgrind{mode}.log"
        run = subprocess.run(
            [
                "valgrind",
                f"--log-file={log}",
                sys.executable,
                str(ROOT / "tests" / "run_alone.py"),
                str(fmu),
                mode,
            ],
            capture_output=True,
            text=True,
            timeout=900,
            env={**os.environ, "PYTHONMALLOC": "malloc"},
        )
        assert run.returncode == 0 and "watched 1" in run.stdout, run.stderr[-2000:]
        found[mode] = fmu_invalid_accesses(log.read_text())
    assert found["protected"] == [], found["protected"][0][:3000]
    assert found["--unprotected"], "expected pythonfmu's invalid write at exit without the protection"
