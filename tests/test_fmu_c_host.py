"""FMU tier, C hosts: the FMUs load into a process with no Python in it (a minimal C host
built with zig cc), with no LD_PRELOAD, and reproduce their reference CSVs for 10 s."""

from __future__ import annotations

import os
import subprocess
import sysconfig
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description
from fmpy.util import read_csv

from conftest import ROOT
from helicosim.paths import package_dir

HOST_SOURCE = ROOT / "tests" / "c" / "fmi2_host.c"
SECONDS, H = 10.0, 0.01


@pytest.fixture(scope="session")
def c_host(tmp_path_factory) -> Path:
    from helicosim.build.builder import zig_cc

    exe = tmp_path_factory.mktemp("host") / "fmi2_host"
    proc = zig_cc(["-O1", str(HOST_SOURCE), "-o", str(exe), "-ldl"])
    assert proc.returncode == 0, proc.stderr
    assert b"libpython" not in exe.read_bytes(), "the host must not link Python"
    return exe


def run_c_host(
    c_host: Path, fmu: Path, tmp_path: Path, inputs, outputs, rows: np.ndarray, env_extra: dict | None = None
) -> subprocess.CompletedProcess:
    unzip = tmp_path / fmu.stem
    zipfile.ZipFile(fmu).extractall(unzip)
    md = read_model_description(str(fmu))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    n = len(rows)
    lines = [
        str(unzip / "binaries" / "linux64" / f"{md.coSimulation.modelIdentifier}.so"),
        md.guid,
        (unzip / "resources").as_uri(),
        repr(H),
        str(n),
        f"in {len(inputs)} " + " ".join(str(vr[i]) for i in inputs),
        f"out {len(outputs)} " + " ".join(str(vr[o]) for o in outputs),
    ]
    lines += [" ".join(repr(float(x)) for x in row) for row in rows]
    spec = tmp_path / f"{fmu.stem}.spec"
    spec.write_text("\n".join(lines) + "\n")
    env = {k: v for k, v in os.environ.items() if k not in ("LD_PRELOAD", "PYTHONPATH", "PYTHONHOME")}
    env.update(env_extra or {})
    return subprocess.run([str(c_host), str(spec)], capture_output=True, text=True, env=env, timeout=300)


@pytest.mark.parametrize(
    "which, folder", [("plant", "helicosim.plant_fmu"), ("controller", "helicosim.controller_fmu")]
)
def test_c_host_runs_the_pythonfmu_fmu_against_its_reference(fmus, c_host, tmp_path, which, folder):
    fmu = fmus[which]
    stem = fmu.stem
    inp = read_csv(str(package_dir(folder) / f"{stem}_in.csv"))
    ref = read_csv(str(package_dir(folder) / f"{stem}_ref.csv"))
    n = int(round(SECONDS / H))
    inputs = [c for c in inp.dtype.names if c != "time"]
    outputs = [c for c in ref.dtype.names if c != "time"]
    rows = np.column_stack([inp[c] for c in inputs])[:n]
    # a library search path to the Python's lib folder, as a system Python's already is
    proc = run_c_host(
        c_host,
        fmu,
        tmp_path,
        inputs,
        outputs,
        rows,
        {"LD_LIBRARY_PATH": sysconfig.get_config_var("LIBDIR") or ""},
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    got = np.array([[float(x) for x in line.split(",")] for line in proc.stdout.split()])
    want = np.column_stack([ref[c] for c in outputs])[: n + 1]
    assert got.shape == want.shape
    worst = float(np.max(np.abs(got - want)))
    assert worst < 1e-8, f"largest deviation from {stem}_ref.csv: {worst:.3g}"
