"""Packaging tier: the wheel alone, installed into a fresh virtual environment, works from an
empty folder (build, check, run a shipped scenario by name, suite, study, the shipped sweep)."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import venv
import zipfile

import pytest

from conftest import ROOT

pytestmark = pytest.mark.integration


def _run(args, **kwargs):
    proc = subprocess.run(args, capture_output=True, text=True, timeout=900, **kwargs)
    assert proc.returncode == 0, (
        f"{args}: exit {proc.returncode}\n{proc.stdout[-2000:]}\n{proc.stderr[-3000:]}"
    )
    return proc


#: what a source checkout holds that is not source (and a build must not see or write)
_NOT_SOURCE = shutil.ignore_patterns(".venv", "build", "out", ".git", "__pycache__", "*.egg-info", ".*_cache")


@pytest.fixture(scope="module")
def wheel(tmp_path_factory):
    """The wheel built from a copy of the sources: setuptools writes its build folder into
    the tree it builds, and two builds of one tree at once (two test workers) collide."""
    src = tmp_path_factory.mktemp("src") / "helicosim"
    shutil.copytree(ROOT, src, ignore=_NOT_SOURCE)
    dist = tmp_path_factory.mktemp("dist")
    _run([sys.executable, "-m", "pip", "wheel", "--quiet", "--no-deps", "-w", str(dist), str(src)])
    (path,) = dist.glob("helicosim-*.whl")
    return path


@pytest.mark.slow
def test_wheel_holds_one_namespace_and_its_data_but_no_generated_csvs(wheel):
    names = zipfile.ZipFile(wheel).namelist()
    tops = {n.split("/")[0] for n in names}
    assert tops == {"helicosim", next(t for t in tops if t.endswith(".dist-info"))}, tops
    for needed in (
        "helicosim/systems/closed_loop.toml",
        "helicosim/systems/params/rig.toml",
        "helicosim/scenarios/suite.toml",
        "helicosim/scenarios/data/paper_tables.csv",
        "helicosim/plant_fmu/heli3dof.py",
        "helicosim/controller_fmu/heli3dof_controller.py",
        "helicosim/plant_fmu/Heli3Dof_ref.csv",
        "helicosim/core/plant.py",
        "helicosim/py.typed",
    ):
        assert needed in names, needed
    assert not [n for n in names if n.startswith("helicosim/scenarios/") and n.endswith("_gust.csv")]
    assert any(n.endswith("LICENSE") for n in names)
    assert wheel.stat().st_size < 2_000_000, f"wheel is {wheel.stat().st_size} bytes"


@pytest.mark.slow
def test_wheel_in_a_fresh_venv_builds_checks_runs_suite_and_study(wheel, tmp_path):
    env_dir = tmp_path / "venv"
    venv.EnvBuilder(with_pip=True).create(env_dir)
    py = env_dir / "bin" / "python"
    # the versions the suite runs with (pip's cache holds them already): the wheel is on test here
    constraints = str(ROOT / "constraints.txt")
    _run(
        [
            str(py),
            "-m",
            "pip",
            "install",
            "--quiet",
            "--disable-pip-version-check",
            "-c",
            constraints,
            str(wheel),
        ]
    )
    work = tmp_path / "empty"
    work.mkdir()
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    env["HELICOSIM_CACHE_DIR"] = str(tmp_path / "cache")
    env.pop("HELICOSIM_FMU_DIR", None)
    cli = str(env_dir / "bin" / "helicosim")

    def helicosim(*args):
        return _run([cli, *args], cwd=work, env=env)

    built = helicosim("build").stdout.split()
    assert built and all(p.startswith(str(tmp_path / "cache" / "fmus")) for p in built), built
    assert "contract OK" in helicosim("check").stdout
    out = helicosim("run", "tracking_gust", "--stop-time", "20", "--window", "10", "20", "--out", "o").stdout
    assert "mean_abs_e_psi_deg" in out and (work / "o" / "results.csv").is_file()
    assert "tracking_gust" in helicosim("scenarios").stdout
    (work / "short.toml").write_text(
        '[[entry]]\nid = "pid-short"\nscenario = "stabilization_gust"\ncontroller = "pid"\n'
        "stop_time = 20.0\nwindow = [10.0, 20.0]\nmax = { max_abs_e_eps_deg = 20.0 }\n"
    )
    assert "PASS" in helicosim("suite", "short.toml", "--jobs", "1").stdout
    helicosim("study", "--params", "paper", "--jobs", "2", "--no-robustness")
    assert (work / "out" / "study" / "report.html").is_file()
    # the shipped robustness sweep (its spec and feasibility screen from the wheel), two samples
    helicosim("sweep", "--only", "0", "1", "--jobs", "2", "--out", "sw")
    assert "8 runs recorded" in (work / "sw" / "summary.md").read_text()
    no_harness = subprocess.run(
        [str(py), "-c", "import harness"], cwd=work, env=env, capture_output=True, text=True
    )
    assert no_harness.returncode != 0 and "No module named 'harness'" in no_harness.stderr
    version = _run(
        [str(py), "-c", "import helicosim; print(helicosim.__version__)"], cwd=work, env=env
    ).stdout
    assert (
        version.strip()
        == _run([sys.executable, "-c", "import helicosim; print(helicosim.__version__)"]).stdout.strip()
    )
