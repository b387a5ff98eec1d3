"""CLI tier: argv cases of `helicosim` with their exit codes and messages."""

from __future__ import annotations

import subprocess
import sys

import pytest

from harness.cli import main

from conftest import ROOT

SYSTEM = str(ROOT / "systems" / "closed_loop.toml")


@pytest.fixture
def csv(tmp_path):
    p = tmp_path / "s.csv"
    p.write_text("time,eps_ref,psi_ref\n0,0,0\n2,0,0\n")
    return p


CASES = [
    # (argv builder, exit code, text expected on stdout+stderr)
    (lambda c, t: ["check", SYSTEM], 0, "contract OK"),
    (lambda c, t: ["run", str(c), "--out", str(t / "o"), "--window", "0", "2"], 0, "results in"),
    (lambda c, t: ["run", str(c), "--controller", "pid", "--params", "rig", "--out", str(t / "o")], 0, "results in"),
    (lambda c, t: ["run", str(c), "--controller", "lqr"], 2, "controller 'lqr' is not a [choices.controller] option"),
    (lambda c, t: ["run", str(c), "--params", "moon"], 2, "parameter set 'moon' is not defined"),
    (lambda c, t: ["run", str(c), "--set", "plant.nothing=1"], 2, "plant has no variable 'nothing'"),
    (lambda c, t: ["run", str(c), "--set", "garbage"], 2, "expected component.variable=value"),
    (lambda c, t: ["run", str(c), "--set", "plant.eps=1"], 2, "plant.eps has causality output"),
    (lambda c, t: ["run", str(t / "missing.csv")], 2, "no such scenario file"),
    (lambda c, t: ["run", str(c), "--system", str(t / "none.toml")], 2, "no such system file"),
    (lambda c, t: ["check", str(t / "none.toml")], 2, "no such system file"),
    (lambda c, t: ["run", str(c), "--set", "plant.J_theta=-1", "--out", str(t / "o")], 1, "fmi2ExitInitializationMode"),
    (lambda c, t: ["run", str(c), "--set", "plant.Vf=abc"], 2, "plant.Vf = 'abc' is not a valid Real"),
    (lambda c, t: ["run", str(c), "--set", "plant.encoder_counts_eps=1.5"], 2, "is not a valid Integer"),
    (lambda c, t: ["run", str(c), "--stop-time", "-1"], 2, "stop time -1 s must be finite and after"),
    (lambda c, t: ["run", str(c), "--stop-time", "1.005"], 2, "not a whole number of communication steps"),
    (lambda c, t: ["run", str(c), "--stop-time", "3"], 2, "the table ends at 2 s, before the run end 3 s"),
    (lambda c, t: ["run", str(c), "--window", "2", "1"], 2, "metric window [2, 1] s: T0 must be below T1"),
]


@pytest.mark.parametrize("argv, code, text", CASES, ids=[f"case{i}" for i in range(len(CASES))])
def test_cli(fmus, csv, tmp_path, capsys, argv, code, text):
    assert main(argv(csv, tmp_path)) == code
    cap = capsys.readouterr()
    assert text in cap.out + cap.err
    if code != 0:
        assert "Traceback" not in cap.err and len(cap.err.strip().splitlines()) <= 3


@pytest.mark.parametrize("sub", ["build", "check", "run", "suite", "study"])
def test_help(sub):
    proc = subprocess.run([sys.executable, "-m", "harness", sub, "--help"], capture_output=True, text=True)
    assert proc.returncode == 0 and "usage: helicosim" in proc.stdout


def test_bad_input_exits_nonzero_without_traceback(fmus, tmp_path):
    bad = tmp_path / "bad.csv"
    bad.write_text("time,eps_ref,psi_ref\n0,0,0\n1,x,0\n")
    proc = subprocess.run([sys.executable, "-m", "harness", "run", str(bad)], capture_output=True, text=True)
    assert proc.returncode == 2
    assert proc.stderr.strip() == f"helicosim: error: {bad}, row 3, column 'eps_ref': non-numeric value 'x'"
