"""CLI and harness tier, hardening: interrupts keep results, no result is lost, output
folders and JSON are checked, `check` checks what `run` would, FMU binaries that do not load."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import zipfile

import pytest
from waiting import cpu_seconds, finish, popen, wait_for

from conftest import ROOT
from helicosim import harness
from helicosim.errors import ContractError, HelicosimError, ScenarioError
from helicosim.harness.cli.main import main

pytestmark = pytest.mark.integration

SYSTEM = ROOT / "systems" / "closed_loop.toml"


def _short(tmp_path, t_end=2.0):
    p = tmp_path / "s.csv"
    p.write_text(f"time,eps_ref,psi_ref\n0,0,0\n{t_end},0,0\n")
    return p


def _run_system(tmp_path, system):
    """`helicosim run` of a 2 s scenario through ``system`` into tmp_path/o; the exit code."""
    return main(
        [
            "run",
            str(_short(tmp_path)),
            "--system",
            str(system),
            "--window",
            "0",
            "2",
            "--out",
            str(tmp_path / "o"),
        ]
    )


def _cli(*args, **kwargs):
    return popen(
        [sys.executable, "-m", "helicosim", *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        **kwargs,
    )


# -- interrupts ------------------------------------------------------------------------------
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["sigint", "sigterm"])
def test_interrupted_run_keeps_partial_results_and_exits_130(fmus, tmp_path, sig):
    out = tmp_path / "o"
    proc = _cli("run", str(_short(tmp_path, 2000.0)), "--window", "0", "10", "--out", str(out))
    # the temporary folder appears just before the FMUs load; once they are loaded the loop
    # runs: evidence of steps taken is the CPU time the child spends after the folder appeared
    wait_for("the run's temporary folder", lambda: list(tmp_path.glob(".o.partial-*")), proc)
    cpu0 = cpu_seconds(proc.pid)
    wait_for("CPU time spent in the loop", lambda: cpu_seconds(proc.pid) > cpu0 + 2.0, proc)
    proc.send_signal(sig)
    _, err = finish(proc)
    assert proc.returncode == 130, err
    assert "Traceback" not in err and "Fatal" not in err, err
    man = json.loads((out / "manifest.json").read_text())
    assert man["status"] == "interrupted" and signal.Signals(sig).name in man["message"]
    rows = (out / "results.csv").read_text().splitlines()
    assert 2 < len(rows) < 200002 and 0 < man["recorded_until"] < 2000.0
    assert not list(tmp_path.glob(".o.*")), "the temporary folder became the result"


def test_interrupted_suite_writes_finished_entries_and_exits_130(fmus, tmp_path):
    out = tmp_path / "suite"
    proc = _cli("suite", "--jobs", "2", "--out", str(out))
    # a worker writes its next entry's run only after it returned the previous one: with 3 run
    # folders of 2 workers, at least one entry is finished in the parent
    wait_for("3 suite runs written", lambda: len(list(out.glob("*/manifest.json"))) >= 3, proc)
    proc.send_signal(signal.SIGINT)
    _, err = finish(proc)
    assert proc.returncode == 130, err
    doc = json.loads((out / "suite.json").read_text())
    assert doc["interrupted"] is True and 1 <= len(doc["entries"]) < 9
    assert "Traceback" not in err, err


# -- no lost results -------------------------------------------------------------------------
def test_second_run_into_a_complete_folder_needs_force(fmus, tmp_path, capsys):
    csv, out = _short(tmp_path), tmp_path / "o"
    args = ["run", str(csv), "--window", "0", "2", "--out", str(out)]
    assert main(args) == 0
    before = (out / "results.csv").read_bytes()
    assert main(["run", str(csv), "--window", "0", "1", "--out", str(out), "--stop-time", "1"]) == 2
    assert "holds a complete run; pass --force to replace it" in capsys.readouterr().err
    assert (out / "results.csv").read_bytes() == before, "the complete run is untouched"
    assert main(args + ["--stop-time", "1", "--window", "0", "1", "--force"]) == 0
    assert len((out / "results.csv").read_text().splitlines()) == 1 + 101
    assert not list(tmp_path.glob(".o.*")), "no temporary folder is left beside the target"


def test_failed_write_keeps_the_previous_run(fmus, tmp_path, monkeypatch):
    from helicosim.harness import api

    csv, out = _short(tmp_path), tmp_path / "o"
    harness.run(csv, out=out, window=(0, 2))
    before = (out / "results.csv").read_bytes()

    def full_disk(result, folder, *more):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(api, "write_results", full_disk)
    with pytest.raises(
        harness.SimulationError, match="No space left on device; the folder keeps what it held"
    ):
        harness.run(csv, out=out, window=(0, 2), force=True)
    assert (out / "results.csv").read_bytes() == before
    assert main(["run", str(csv), "--window", "0", "2", "--out", str(out), "--force"]) == 1


def test_unwritable_out_folder_is_an_input_error(fmus, tmp_path, capsys):
    # /proc takes no new folders, not even from root (the suite may run as root)
    assert main(["run", str(_short(tmp_path)), "--window", "0", "2", "--out", "/proc/helicosim-test/o"]) == 2
    err = capsys.readouterr().err
    assert "--out /proc/helicosim-test/o: cannot write there" in err and len(err.strip().splitlines()) == 1


# -- strict JSON -----------------------------------------------------------------------------
def test_json_files_are_strict_and_a_failed_initialization_reports_no_metric(fmus, tmp_path):
    from helicosim.harness.api import strict_json

    assert json.loads(strict_json({"a": float("nan"), "b": [float("inf"), 1.0]})) == {
        "a": None,
        "b": [None, 1.0],
    }
    out = tmp_path / "o"
    res = harness.run(
        _short(tmp_path), out=out, window=(0, 2), set_values=["plant.J_theta=0"], raise_on_failure=False
    )
    assert res.status == "failed" and res.metrics == {}
    for name in ("metrics.json", "manifest.json"):
        json.loads((out / name).read_text(), parse_constant=lambda c, n=name: pytest.fail(f"{n} holds {c}"))
    assert json.loads((out / "metrics.json").read_text()) == {}


# -- check checks what run would -------------------------------------------------------------
def _system_with_params(tmp_path, text: str):
    params = tmp_path / "bad.toml"
    params.write_text(text)
    sys_text = SYSTEM.read_text().replace('"params/', f'"{ROOT}/systems/params/')
    sys_text = sys_text.replace("[parameter_sets]\n", f'[parameter_sets]\nbad = "{params}"\n')
    p = tmp_path / "system.toml"
    p.write_text(sys_text)
    return p


@pytest.mark.parametrize(
    "text, problem",
    [
        ("[plant]\nM_h = -2.0\n", "(parameter set 'bad'): plant.M_h = -2.0 is outside its declared range"),
        ("[plant]\nno_such = 1\n", "(parameter set 'bad'): plant has no variable 'no_such'"),
        ("[plant\nM_h = 1\n", "not valid TOML"),
        ("M_h = 1.0\n", "'M_h' must be a table"),
    ],
    ids=["out-of-range", "unknown-variable", "toml-error", "not-a-table"],
)
def test_check_validates_every_parameter_set(fmus, tmp_path, capsys, text, problem):
    assert main(["check", str(_system_with_params(tmp_path, text))]) == 2
    out = capsys.readouterr().out
    assert problem in out
    if problem.startswith("(parameter set"):  # named with its file
        assert f"bad.toml {problem}" in out, out


def test_check_reports_a_missing_parameter_set_file(fmus, tmp_path, capsys):
    p = _system_with_params(tmp_path, "")
    (tmp_path / "bad.toml").unlink()
    assert main(["check", str(p)]) == 2
    assert "no such parameter set file" in capsys.readouterr().out


def _corrupt_copy(fmu, tmp_path):
    bad = tmp_path / fmu.name
    with zipfile.ZipFile(fmu) as zin, zipfile.ZipFile(bad, "w") as zout:
        for item in zin.infolist():
            data = zin.read(item.filename)
            if item.filename.startswith("binaries/linux64/"):
                data = b"\x7fELF not really a shared library"
            zout.writestr(item, data)
    return bad


def test_corrupt_binary_is_found_by_check_and_is_an_input_error_for_run(fmus, tmp_path, capsys):
    bad = _corrupt_copy(fmus["plant"], tmp_path)
    p = tmp_path / "system.toml"
    p.write_text(
        SYSTEM.read_text()
        .replace("${fmus}/Heli3Dof.fmu", str(bad))
        .replace('"params/', f'"{ROOT}/systems/params/')
    )
    assert main(["check", str(p)]) == 2
    assert (
        "plant: the binary binaries/linux64/Heli3Dof.so of Heli3Dof.fmu does not load"
        in capsys.readouterr().out
    )
    assert _run_system(tmp_path, p) == 2
    err = capsys.readouterr().err
    assert "plant: cannot load the binary of Heli3Dof.fmu for this platform" in err and "Traceback" not in err
    assert not (tmp_path / "o").exists()


# -- silent acceptances ----------------------------------------------------------------------
def test_undriven_input_is_a_warning_on_stderr_and_in_the_manifest(fmus, tmp_path, capsys):
    text = SYSTEM.read_text().replace('    "plant.psi_dot -> controller.psi_dot",\n', "")
    p = tmp_path / "system.toml"
    p.write_text(text.replace('"params/', f'"{ROOT}/systems/params/'))
    assert _run_system(tmp_path, p) == 0
    warning = "input controller.psi_dot is not driven by any connection or scenario column"
    assert warning in capsys.readouterr().err
    assert any(warning in w for w in json.loads((tmp_path / "o" / "manifest.json").read_text())["warnings"])


def test_scenario_value_outside_a_declared_input_range_is_rejected(tmp_path):
    from helicosim.build import build_fmu

    fmu = build_fmu(ROOT / "tests" / "data" / "heli_deg.py", tmp_path)
    p = tmp_path / "alone.toml"
    p.write_text(
        f'step = 0.01\n[components.plant]\nfmu = "{fmu}"\n[scenario]\nF_theta = ["plant.torque_pitch"]\n'
    )
    csv = tmp_path / "s.csv"
    csv.write_text("time,F_theta\n0,0\n1,0.2\n2,0.8\n")
    with pytest.raises(
        ScenarioError,
        match=r"row 4, column 'F_theta': value 0.8 drives plant.torque_pitch "
        r"outside its declared range \[-0.5, 0.5\]",
    ):
        harness.run(csv, system=p)


def test_same_variable_twice_and_driven_input_are_rejected_through_the_api(fmus, tmp_path):
    with pytest.raises(HelicosimError, match="given twice"):
        harness.run(_short(tmp_path), set_values=["plant.tau_m=0.1", "plant.tau_m=0.1"], window=(0, 2))
    with pytest.raises(ContractError, match="driven by the connection"):
        harness.run(_short(tmp_path), set_values=["plant.Vf=1"], window=(0, 2))
    # an optional column that the CSV leaves out leaves its input free for --set
    assert harness.run(_short(tmp_path), set_values=["plant.F_psi=0.01"], window=(0, 2)).ok
