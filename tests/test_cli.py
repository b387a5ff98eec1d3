"""CLI tier: argv cases of `helicosim` with their exit codes and messages."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

import helicosim
from conftest import ROOT
from helicosim.app import main

pytestmark = pytest.mark.integration

SYSTEM = str(ROOT / "systems" / "closed_loop.toml")


@pytest.fixture
def csv(tmp_path):
    p = tmp_path / "s.csv"
    p.write_text("time,eps_ref,psi_ref\n0,0,0\n2,0,0\n")
    (tmp_path / "huge.csv").write_text("time,eps_ref,psi_ref\n0,0,0\n1e300,0,0\n")
    return p


W = ["--window", "0", "2"]

CASES = [
    # (id, argv builder, exit code, text expected on stdout+stderr)
    ("check-default-system", lambda c, t: ["check", SYSTEM], 0, "contract OK"),
    ("run-prints-summary", lambda c, t: ["run", str(c), "--out", str(t / "o"), *W], 0, "results in"),
    (
        "run-pid-rig",
        lambda c, t: ["run", str(c), "--controller", "pid", "--params", "rig", "--out", str(t / "o"), *W],
        0,
        "mean_abs_e_eps_deg",
    ),
    (
        "window-outside-run",
        lambda c, t: ["run", str(c), "--out", str(t / "o")],
        2,
        "metric window [80, 200] s lies outside the run [0, 2] s: pass --window",
    ),
    (
        "unknown-controller",
        lambda c, t: ["run", str(c), "--controller", "lqr"],
        2,
        "controller 'lqr' is not a [choices.controller] option",
    ),
    (
        "choice-by-group",
        lambda c, t: ["run", str(c), "--choice", "controller=lqr"],
        2,
        "controller 'lqr' is not a [choices.controller] option",
    ),
    (
        "choice-contradicts-controller",
        lambda c, t: ["run", str(c), "--controller", "pid", "--choice", "controller=astw"],
        2,
        "--controller pid contradicts --choice controller=astw: give one of them",
    ),
    (
        "choice-not-group-option",
        lambda c, t: ["run", str(c), "--choice", "controller"],
        2,
        "--choice 'controller': expected GROUP=OPTION",
    ),
    (
        "choice-unknown-group",
        lambda c, t: ["run", str(c), "--choice", "law=pid"],
        2,
        "law 'pid' is not a [choices.law] option (known: none)",
    ),
    (
        "unknown-parameter-set",
        lambda c, t: ["run", str(c), "--params", "moon"],
        2,
        "parameter set 'moon' is not defined",
    ),
    (
        "unknown-variable",
        lambda c, t: ["run", str(c), "--set", "plant.nothing=1"],
        2,
        "plant has no variable 'nothing'",
    ),
    (
        "set-without-equals",
        lambda c, t: ["run", str(c), "--set", "garbage"],
        2,
        "expected component.variable=value",
    ),
    (
        "set-an-output",
        lambda c, t: ["run", str(c), "--set", "plant.eps=1"],
        2,
        "plant.eps has causality output",
    ),
    ("missing-scenario", lambda c, t: ["run", str(t / "missing.csv")], 2, "no such scenario file"),
    (
        "unknown-scenario-name",
        lambda c, t: ["run", "moonshot"],
        2,
        "not a shipped scenario (shipped: stabilization",
    ),
    ("scenario-is-a-directory", lambda c, t: ["run", str(t)], 2, "is a directory"),
    (
        "missing-system",
        lambda c, t: ["run", str(c), "--system", str(t / "none.toml")],
        2,
        "no such system file",
    ),
    ("check-missing-system", lambda c, t: ["check", str(t / "none.toml")], 2, "no such system file"),
    ("check-a-folder", lambda c, t: ["check", str(t)], 2, "is a folder, not a system file"),
    ("doctor-a-folder", lambda c, t: ["doctor", str(t)], 2, "is a folder, not an FMU file"),
    (
        "check-system-and-fmus",
        lambda c, t: ["check", SYSTEM, "--fmus", "native"],
        2,
        "give SYSTEM or --fmus, not both",
    ),
    (
        "run-system-and-fmus",
        lambda c, t: ["run", str(c), "--system", SYSTEM, "--fmus", "native"],
        2,
        "give --system or --fmus, not both",
    ),
    (
        "parameter-below-declared-min",
        lambda c, t: ["run", str(c), "--set", "plant.J_theta=-1"],
        2,
        "plant.J_theta = -1 is outside its declared range [0, inf] kg.m2",
    ),
    (
        "parameter-at-exclusive-bound-fails-init",
        lambda c, t: ["run", str(c), "--set", "plant.J_theta=0", "--out", str(t / "o"), *W],
        1,
        "fmi2ExitInitializationMode",
    ),
    ("mass-negative", lambda c, t: ["run", str(c), "--set", "plant.M_h=-1"], 2, "plant.M_h = -1 is outside"),
    (
        "motor-lag-nan",
        lambda c, t: ["run", str(c), "--set", "plant.tau_m=nan"],
        2,
        "plant.tau_m = nan is not finite",
    ),
    (
        "mode-out-of-range",
        lambda c, t: ["run", str(c), "--set", "controller.mode=3"],
        2,
        "controller.mode = 3 is outside its declared range [1, 2]",
    ),
    (
        "substep-too-large",
        lambda c, t: ["run", str(c), "--set", "plant.h_int=5"],
        2,
        "plant.h_int = 5 is outside its declared range [1e-06, 1] s",
    ),
    (
        "set-twice",
        lambda c, t: ["run", str(c), "--set", "plant.tau_m=0.1", "--set", "plant.tau_m=0.2"],
        2,
        "--set plant.tau_m is given twice",
    ),
    (
        "set-connected-input",
        lambda c, t: ["run", str(c), "--set", "controller.eps_meas=0.1"],
        2,
        "--set controller.eps_meas: the input is driven by the connection plant.eps_meas -> controller.eps_meas",
    ),
    (
        "set-scenario-driven-input",
        lambda c, t: ["run", str(c), "--set", "controller.psi_ref=0.1"],
        2,
        "--set controller.psi_ref: the input is driven by the scenario column 'psi_ref'",
    ),
    (
        "out-is-a-file",
        lambda c, t: ["run", str(c), *W, "--out", str(c)],
        2,
        "is an existing file, not a folder",
    ),
    (
        "out-under-a-file",
        lambda c, t: ["run", str(c), *W, "--out", str(c / "sub")],
        2,
        "is a file, not a folder",
    ),
    (
        "out-not-a-run-folder",
        lambda c, t: ["run", str(c), *W, "--out", str(t)],
        2,
        "exists and is not a helicosim run folder",
    ),
    ("huge-time-span", lambda c, t: ["run", str(t / "huge.csv")], 2, "needs 1e+302 steps of 0.01 s"),
    (
        "study-unknown-parameter-set",
        lambda c, t: ["study", "--params", "moon", "--out", str(t / "s")],
        2,
        "--params moon: not a parameter set of the shipped system",
    ),
    (
        "study-parameter-set-twice",
        lambda c, t: ["study", "--params", "paper", "rig", "paper", "--out", str(t / "s")],
        2,
        "--params: paper given twice",
    ),
    (
        "study-jobs-zero",
        lambda c, t: ["study", "--jobs", "0", "--out", str(t / "s")],
        2,
        "--jobs 0: needs at least 1",
    ),
    (
        "real-start-not-a-number",
        lambda c, t: ["run", str(c), "--set", "plant.Vf=abc"],
        2,
        "plant.Vf = 'abc' is not a valid Real",
    ),
    (
        "integer-start-fractional",
        lambda c, t: ["run", str(c), "--set", "plant.encoder_counts_eps=1.5"],
        2,
        "is not a valid Integer",
    ),
    (
        "negative-stop-time",
        lambda c, t: ["run", str(c), "--stop-time", "-1"],
        2,
        "stop time -1 s must be finite and after",
    ),
    (
        "stop-time-off-grid",
        lambda c, t: ["run", str(c), "--stop-time", "1.005"],
        2,
        "not a whole number of communication steps",
    ),
    (
        "stop-time-after-table",
        lambda c, t: ["run", str(c), "--stop-time", "3"],
        2,
        "the table ends at 2 s, before the run end 3 s",
    ),
    (
        "window-ends-after-run",
        lambda c, t: ["run", str(c), "--window", "1", "3", "--out", str(t / "o")],
        2,
        "metric window [1, 3] s ends after the run [0, 2] s: pass --window T0 T1 inside it",
    ),
    (
        "window-ends-just-after-run",
        lambda c, t: ["run", str(c), "--window", "1", "2.0000001", "--out", str(t / "o")],
        2,
        "metric window [1, 2.0000001] s ends after the run [0, 2] s",
    ),
    (
        "system-window-cut-by-the-run",
        lambda c, t: [
            "run",
            "tracking_gust",
            "--fmus",
            "native",
            "--stop-time",
            "100",
            "--out",
            str(t / "o"),
        ],
        0,
        "metrics over [80, 100] s (2001 samples; the window [80, 200] s ends after the record)",
    ),
    (
        "stop-time-within-the-grid-tolerance-of-the-start",
        lambda c, t: ["run", str(c), "--stop-time", "1e-9", "--window", "0", "1e-9"],
        2,
        "the run [0, 1e-09] s is shorter than one communication step of 0.01 s",
    ),
    (
        "stop-time-infinite",
        lambda c, t: ["run", str(c), "--stop-time", "inf"],
        2,
        "stop time inf s must be finite and after the start time 0 s",
    ),
    (
        "check-a-device",
        lambda c, t: ["check", "/dev/null"],
        2,
        "/dev/null: is not a regular file (a system file is expected)",
    ),
    (
        "reversed-window",
        lambda c, t: ["run", str(c), "--window", "2", "1"],
        2,
        "metric window [2, 1] s: T0 must be below T1",
    ),
    (
        "suite-jobs-zero",
        lambda c, t: ["suite", "--jobs", "0", "--out", str(t / "s")],
        2,
        "--jobs 0: needs at least 1",
    ),
]


@pytest.mark.parametrize("argv, code, text", [c[1:] for c in CASES], ids=[c[0] for c in CASES])
def test_cli(fmus, csv, tmp_path, capsys, argv, code, text):
    assert main(argv(csv, tmp_path)) == code
    cap = capsys.readouterr()
    assert text in cap.out + cap.err
    if code != 0:
        assert "Traceback" not in cap.err and len(cap.err.strip().splitlines()) <= 3


@pytest.mark.parametrize("sub", ["build", "check", "run", "suite", "study", "scenarios"])
def test_help(sub):
    proc = subprocess.run([sys.executable, "-m", "helicosim", sub, "--help"], capture_output=True, text=True)
    assert proc.returncode == 0 and "usage: helicosim" in proc.stdout


def test_bad_input_exits_nonzero_without_traceback(fmus, tmp_path):
    bad = tmp_path / "bad.csv"
    bad.write_text("time,eps_ref,psi_ref\n0,0,0\n1,x,0\n")
    proc = subprocess.run(
        [sys.executable, "-m", "helicosim", "run", str(bad)], capture_output=True, text=True
    )
    assert proc.returncode == 2
    assert proc.stderr.strip() == f"helicosim: error: {bad}, row 3, column 'eps_ref': non-numeric value 'x'"


def test_controller_and_choice_give_the_same_run_and_manifest(fmus, csv, tmp_path):
    import json

    assert main(["run", str(csv), "--controller", "pid", "--out", str(tmp_path / "a"), *W]) == 0
    assert main(["run", str(csv), "--choice", "controller=pid", "--out", str(tmp_path / "b"), *W]) == 0
    assert main(["run", str(csv), "--out", str(tmp_path / "c"), *W]) == 0
    a, b = ((tmp_path / x / "results.csv").read_bytes() for x in "ab")
    assert a == b
    manifests = [json.loads((tmp_path / x / "manifest.json").read_text()) for x in "abc"]
    assert [m["controller"] for m in manifests] == ["pid", "pid", None]


def test_console_script_and_module_enter_through_the_application():
    import tomllib

    scripts = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["scripts"]
    assert scripts == {"helicosim": "helicosim.__main__:main"}
    proc = subprocess.run([sys.executable, "-m", "helicosim", "--help"], capture_output=True, text=True)
    assert proc.returncode == 0
    assert all(f"    {c}" in proc.stdout for c in ("build", "study", "scenarios", "run", "sweep"))


def test_the_quick_version_line_is_the_one_argparse_prints(capsys):
    from helicosim.__main__ import main as entry
    from helicosim.app import main as app_main

    assert entry(["--version"]) == 0
    quick = capsys.readouterr().out
    with pytest.raises(SystemExit) as stop:
        app_main(["--version"])
    assert stop.value.code == 0
    assert quick == capsys.readouterr().out == f"helicosim {helicosim.__version__}\n"
    proc = subprocess.run([sys.executable, "-m", "helicosim", "--version"], capture_output=True, text=True)
    assert (proc.returncode, proc.stdout, proc.stderr) == (0, quick, "")


_BLAS_PROBE = """
import os, sys
from helicosim import __main__ as entry
from helicosim import app
seen = {}
def probe(argv=None):
    seen["threads"] = os.environ.get("OPENBLAS_NUM_THREADS")
    seen["kernel"] = os.environ.get("OPENBLAS_CORETYPE", "-")
    seen["numpy_loaded"] = "numpy" in sys.modules
    return 0
app.main = probe
assert entry.main(["check"]) == 0
print(seen["threads"], seen["numpy_loaded"], seen["kernel"])
"""


@pytest.mark.parametrize(("given", "expected"), [(None, "1"), ("3", "3")])
def test_a_command_runs_openblas_on_one_thread_unless_the_environment_says(given, expected):
    """The command's OpenBLAS thread count is set before NumPy loads (it takes effect then);
    a value in the environment is kept."""
    env = {k: v for k, v in os.environ.items() if k != "OPENBLAS_NUM_THREADS"}
    if given is not None:
        env["OPENBLAS_NUM_THREADS"] = given
    proc = subprocess.run([sys.executable, "-c", _BLAS_PROBE], capture_output=True, text=True, env=env)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.split()[:2] == [expected, "False"]


@pytest.mark.parametrize("given", [None, "Haswell"])
def test_a_command_asks_for_openblas_skylakex_kernels_where_the_cpu_runs_them(given):
    """Set before NumPy loads, on a CPU with the AVX-512 subsets (none elsewhere); a value in
    the environment is kept."""
    from helicosim import __main__ as entry

    env = {k: v for k, v in os.environ.items() if k != "OPENBLAS_CORETYPE"}
    if given is not None:
        env["OPENBLAS_CORETYPE"] = given
    proc = subprocess.run([sys.executable, "-c", _BLAS_PROBE], capture_output=True, text=True, env=env)
    assert proc.returncode == 0, proc.stderr
    expected = given or entry.blas_kernel(entry.cpu_flags()) or "-"
    assert proc.stdout.split()[1:] == ["False", expected]


def test_the_openblas_kernel_follows_the_cpus_flags(tmp_path):
    from helicosim import __main__ as entry

    skx = "fpu sse2 avx2 avx512f avx512dq avx512cd avx512bw avx512vl avx512vnni"
    zen3 = "fpu sse2 avx2 fma bmi2"
    for flags, expected in ((skx, "SkylakeX"), (zen3, None), ("avx512f avx512cd", None)):
        info = tmp_path / "cpuinfo"
        info.write_text(f"processor\t: 0\nvendor_id\t: x\nflags\t\t: {flags}\nbugs\t\t: y\n")
        assert entry.blas_kernel(entry.cpu_flags(str(info))) == expected
    assert entry.cpu_flags(str(tmp_path / "none")) == frozenset()
    arm = tmp_path / "arm"
    arm.write_text("processor\t: 0\nFeatures\t: fp asimd sve\n")
    assert entry.blas_kernel(entry.cpu_flags(str(arm))) is None


def test_ctrl_c_while_the_program_starts_up_is_one_line_and_exit_130(monkeypatch, capsys):
    from helicosim import __main__ as entry
    from helicosim import app

    def interrupted(argv=None):
        raise KeyboardInterrupt

    monkeypatch.setattr(app, "main", interrupted)
    assert entry.main(["run", "tracking_gust"]) == 130
    err = capsys.readouterr().err
    assert err == "helicosim: interrupted\n"


def test_a_ctrl_c_inside_an_extensions_import_is_one_line_and_exit_130(monkeypatch, capsys):
    """A KeyboardInterrupt raised inside a C extension's module init comes back as a
    SystemError chained to it (seen with pandas' import as an interrupted sweep ends)."""
    from helicosim.harness.cli import run as run_cmd

    def interrupted_import(args, app):
        try:
            raise KeyboardInterrupt
        except KeyboardInterrupt as exc:
            raise SystemError(
                "<built-in function exec_dynamic> returned a result with an exception set"
            ) from exc

    monkeypatch.setattr(run_cmd, "run", interrupted_import)
    assert main(["run", "tracking_gust"]) == 130
    assert capsys.readouterr().err.strip().endswith("interrupted")

    def other(args, app):
        raise SystemError("something else")

    monkeypatch.setattr(run_cmd, "run", other)
    with pytest.raises(SystemError, match="something else"):
        main(["run", "tracking_gust"])


def test_the_test_header_names_the_packages_that_differ_from_the_pins(tmp_path):
    from importlib.metadata import version

    from conftest import environment_differences

    pins = tmp_path / "constraints.txt"
    pins.write_text(f"# a comment\nnumpy=={version('numpy')}\npytest==0.0.1\nno-such-package-here==1.0\n")
    assert environment_differences(pins) == [
        f"pytest {version('pytest')} (pinned 0.0.1)",
        "no-such-package-here missing (pinned 1.0)",
    ]


def test_a_parameter_set_that_sets_a_driven_input_is_refused(variant_fmus, tmp_path, capsys):
    from helicosim.paths import default_system

    shipped = Path(default_system("native"))
    params = shipped.parent / "params" / "paper.toml"
    (tmp_path / "bad.toml").write_text("[plant]\nVf = 1.0\n\n[controller]\neps_ref = 1.0\n")
    system = tmp_path / "sys.toml"
    system.write_text(f'extends = "{shipped}"\n\n[parameter_sets]\npaper = "{params}"\nbad = "bad.toml"\n')
    args = ["run", "tracking_gust", "--system", str(system), "--stop-time", "1", "--window", "0", "1"]
    assert main([*args, "--params", "bad", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert (
        f"{tmp_path / 'bad.toml'} (parameter set 'bad'): plant.Vf: the input is driven by the connection "
        "controller.Vf -> plant.Vf; its start value would be overwritten at every step"
    ) in err
    assert "controller.eps_ref: the input is driven by the scenario column 'eps_ref'" in err
    assert not (tmp_path / "o").exists()
    assert main(["check", str(system)]) == 2  # the system's check names it, as any bad set
    assert "(parameter set 'bad'): plant.Vf: the input is driven by the connection" in capsys.readouterr().out


def test_a_system_toml_with_a_byte_order_mark_is_read_as_without(tmp_path, capsys):
    text = Path(SYSTEM).read_text(encoding="utf-8")
    bom = tmp_path / "closed_loop.toml"
    bom.write_bytes(
        b"\xef\xbb\xbf" + text.replace("${fmus}", str(Path(SYSTEM).parent.parent / "build" / "fmus")).encode()
    )
    for params in (Path(SYSTEM).parent / "params").glob("*.toml"):
        (tmp_path / "params").mkdir(exist_ok=True)
        (tmp_path / "params" / params.name).write_bytes(params.read_bytes())
    from helicosim.harness.system.load import load_system

    assert load_system(bom).components.keys() == load_system(Path(SYSTEM)).components.keys()


def test_a_table_that_ends_off_the_grid_is_named_with_its_last_row(tmp_path, capsys):
    csv = tmp_path / "offgrid.csv"
    csv.write_text("time,eps_ref,psi_ref\n0,0,0\n1,0,0\n2.005,0,0\n")
    assert main(["run", str(csv), "--window", "0", "1", "--out", str(tmp_path / "o")]) == 2
    assert (
        f"{csv}, row 4: the table ends at 2.005 s, where the run ends: the run [0, 2.005] s is not a whole "
        "number of communication steps of 0.01 s; end the table on the grid or pass --stop-time"
    ) in capsys.readouterr().err


def test_an_empty_parameter_set_name_is_refused(tmp_path, capsys):
    assert main(["run", "tracking_gust", "--params", "", "--stop-time", "1", "--window", "0", "1"]) == 2
    assert "parameter set '' is not defined (known: calibrated, paper, rig)" in capsys.readouterr().err


def test_metrics_json_names_the_span_measured_where_the_run_ends_inside_the_window(tmp_path):
    import json

    out = tmp_path / "o"
    assert main(["run", "tracking_gust", "--fmus", "native", "--stop-time", "100", "--out", str(out)]) == 0
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["window"] == [80.0, 100.0] and metrics["window_requested"] == [80.0, 200.0]
    assert metrics["samples"] == 2001
    assert (
        main(["run", "tracking_gust", "--fmus", "native", "--stop-time", "200", "--out", str(out), "--force"])
        == 0
    )
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["window"] == [80.0, 200.0] and "window_requested" not in metrics
