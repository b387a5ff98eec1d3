"""Calibration tier: specification errors, a synthetic fit that recovers a known parameter
(from metrics and from traces), the same parameter file from the same seed, resume from the
run cache, differential evolution, the shipped specification against the paper's table, and the
shipped `calibrated` set against the counts it must reach."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tomllib
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from helicosim.__main__ import blas_kernel, cpu_flags
from helicosim.errors import HelicosimError, SystemFileError
from helicosim.harness.api import run
from helicosim.harness.batch import calibrate
from helicosim.paths import default_system, package_dir
from helicosim.scenarios import study

pytestmark = pytest.mark.integration

M_H_TRUE = 1.5  # [kg] the plant that makes the synthetic measurements
STOP, WINDOW = 6.0, (3.0, 6.0)  # [s] short runs: take-off and the first seconds of hover

SPEC = """
fmus = "native"
params = "rig"
seed = 3
method = "{method}"
max_evaluations = {n}
popsize = 4
window = [3.0, 6.0]
stop_time = 6.0

[physical]
"plant.M_h" = {{ start = 1.426, bounds = [1.3, 1.7] }}

[runs.pid]
scenario = "stabilization"
controller = "pid"
row = {{ controller = "pid" }}

[runs.astw]
scenario = "stabilization"
controller = "astw"
role = "hold_out"
row = {{ controller = "astw" }}

[targets]
table = "measured.csv"
groups = {{ voltages = ["mean_Vf", "mean_Vb"] }}
[targets.cells]
mean_Vf = "mean_Vf"
mean_Vb = "mean_Vb"
"""


def _measure(controller: str, **kw):
    return run(
        "stabilization",
        system=default_system("native"),
        choices={"controller": controller},
        params="rig",
        set_values={("plant", "M_h"): M_H_TRUE},
        stop_time=STOP,
        window=WINDOW,
        **kw,
    )


@pytest.fixture(scope="module")
def measured(tmp_path_factory) -> Path:
    """A metrics table made by the native pair at M_h = 1.5 kg."""
    d = tmp_path_factory.mktemp("measured")
    lines = ["# synthetic measurements", "controller,mean_Vf,mean_Vb"]
    for c in ("pid", "astw"):
        m = _measure(c).metrics
        lines.append(f"{c},{m['mean_Vf']!r},{m['mean_Vb']!r}")
    (d / "measured.csv").write_text("\n".join(lines) + "\n")
    return d / "measured.csv"


def write_spec(folder: Path, measured: Path, method="least_squares", n=12, text=None) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "measured.csv").write_bytes(measured.read_bytes())
    p = folder / "spec.toml"
    p.write_text(text if text is not None else SPEC.format(method=method, n=n))
    return p


def _fitted(out: Path) -> float:
    return tomllib.loads((out / "calibrated.toml").read_text())["plant"]["M_h"]


def test_least_squares_recovers_a_known_mass_and_reports_it(tmp_path, measured):
    spec = write_spec(tmp_path, measured)
    out = tmp_path / "out"
    assert calibrate.run_calibration(spec, out=out, jobs=2, progress=False) == 0
    assert _fitted(out) == pytest.approx(M_H_TRUE, rel=2e-3)
    state = json.loads((out / "calibration.json").read_text())
    assert state["cost_after"] < 1e-4 < state["cost_before"]
    assert 1 <= state["evaluations"] <= 12
    text = (out / "calibrated.toml").read_text()
    line = next(x for x in text.splitlines() if x.startswith("M_h"))
    assert "fitted physical: bounds [1.3, 1.7], start 1.426; inside the bounds" in line
    assert "base set rig" in next(x for x in text.splitlines() if x.startswith("K_F2"))
    # the written system names the set: a run with it gives the fitted plant's voltages
    r = run(
        "stabilization",
        system=out / "system.toml",
        choices={"controller": "pid"},
        params="calibrated",
        stop_time=STOP,
        window=WINDOW,
    )
    assert r.metrics["mean_Vf"] == pytest.approx(_measure("pid").metrics["mean_Vf"], rel=1e-3)
    md = (out / "report.md").read_text()
    assert "## Held-out cells (validation, not fitted)" in md and "## Fitted cells" in md
    assert "| group voltages, held out | 2 |" in md
    html = (out / "report.html").read_text()
    assert "data:image/png;base64," in html and "convergence.png" not in html.split("<body>")[1]
    cells = (out / "cells.csv").read_text().splitlines()
    assert len(cells) == 1 + 4 and cells[0].startswith("role,run,column,metric,target,before,ratio before")


def test_same_seed_same_parameter_file_and_resume_from_the_cache(tmp_path, measured):
    spec = write_spec(tmp_path, measured, n=6)
    a, b = tmp_path / "a", tmp_path / "b"
    assert calibrate.run_calibration(spec, out=a, jobs=1, progress=False) == 0
    first = json.loads((a / "calibration.json").read_text())
    assert first["simulated"] > 0
    assert calibrate.run_calibration(spec, out=b, jobs=2, progress=False) == 0
    assert (a / "calibrated.toml").read_bytes() == (b / "calibrated.toml").read_bytes()
    # rerun into the same folder: every run comes from the cache, the result is the same
    assert calibrate.run_calibration(spec, out=a, jobs=2, progress=False) == 0
    again = json.loads((a / "calibration.json").read_text())
    assert again["simulated"] == 0
    assert again["cached"] == first["simulated"] + first["cached"]
    assert again["evaluations"] == first["evaluations"]
    assert (a / "calibrated.toml").read_bytes() == (b / "calibrated.toml").read_bytes()
    # a damaged cache entry is simulated again, not trusted
    entry = next(iter(sorted((a / "cache").glob("*.json"))))
    entry.write_text("{not json")
    assert calibrate.run_calibration(spec, out=a, jobs=1, progress=False) == 0
    assert json.loads((a / "calibration.json").read_text())["simulated"] == 1


def test_differential_evolution_is_reproducible_and_improves(tmp_path, measured):
    spec = write_spec(tmp_path, measured, method="differential_evolution", n=12)
    a, b = tmp_path / "a", tmp_path / "b"
    assert calibrate.run_calibration(spec, out=a, jobs=2, progress=False) == 0
    assert calibrate.run_calibration(spec, out=b, jobs=1, progress=False) == 0
    assert (a / "calibrated.toml").read_bytes() == (b / "calibrated.toml").read_bytes()
    state = json.loads((a / "calibration.json").read_text())
    assert state["evaluations"] <= 12 and state["cost_after"] < state["cost_before"]
    assert abs(_fitted(a) - M_H_TRUE) < abs(1.426 - M_H_TRUE)


#: a calibration of plant.M_h on the PID stabilization run's traces in trace.csv
_TRACE_SPEC = """
fmus = "native"
params = "rig"
max_evaluations = {evals}
stop_time = 6.0
window = [{t0}, 6.0]
[physical]
"plant.M_h" = {{ start = 1.426, bounds = [1.3, 1.7] }}
[runs.pid]
scenario = "stabilization"
controller = "pid"
traces = "trace.csv"
signals = {signals}
"""


def test_traces_least_squares_on_trajectories(tmp_path):
    """Measured traces (time + signals) of one run: the fit recovers the mass from them."""
    res = _measure("pid")
    t = res.data[:, 0]
    cols = {c: i for i, c in enumerate(res.columns)}
    keep = (t >= 1.0) & (np.round(t / 0.05, 6) % 1 == 0)
    lines = ["time,elevation,pitch"] + [
        f"{float(ti)!r},{float(e)!r},{float(p)!r}"
        for ti, e, p in zip(
            t[keep], res.data[keep, cols["plant.eps"]], res.data[keep, cols["plant.theta"]], strict=True
        )
    ]
    (tmp_path / "trace.csv").write_text("\n".join(lines) + "\n")
    spec = tmp_path / "spec.toml"
    spec.write_text(
        _TRACE_SPEC.format(
            evals=15,
            t0=1.0,
            signals='{ elevation = "plant.eps", pitch = "plant.theta" }\nscale = { pitch = 0.01 }',
        )
    )
    out = tmp_path / "out"
    assert calibrate.run_calibration(spec, out=out, jobs=2, progress=False) == 0
    assert _fitted(out) == pytest.approx(M_H_TRUE, rel=2e-3)
    md = (out / "report.md").read_text()
    assert "| pid | elevation | plant.eps |" in md and "rms before" in md


BAD = [
    ("seed = -1\n", "seed"),
    ('method = "nelder_mead"\n', "method"),
    ('residual = "squared"\n', "residual"),
    ("max_evaluations = 0\n", "max_evaluations"),
    ("surprise = 1\n", "unknown key(s) surprise"),
]


@pytest.mark.parametrize(("line", "key"), BAD)
def test_spec_errors_name_file_and_key(tmp_path, measured, line, key):
    text = SPEC.format(method="least_squares", n=5)
    text = "\n".join(x for x in text.splitlines() if not x.startswith(line.split("=")[0].strip() + " "))
    spec = write_spec(tmp_path, measured, text=line + text)
    with pytest.raises(SystemFileError) as exc:
        calibrate.load_spec(spec)
    assert str(spec) in str(exc.value) and key in str(exc.value)


@pytest.mark.parametrize(
    ("old", "new", "key"),
    [
        ("start = 1.426, bounds = [1.3, 1.7]", "start = 1.9, bounds = [1.3, 1.7]", "physical.plant.M_h"),
        ("start = 1.426, bounds = [1.3, 1.7]", "start = 1.4, bounds = [1.7, 1.3]", "physical.plant.M_h"),
        (
            "start = 1.426, bounds = [1.3, 1.7]",
            "start = 1.4",
            'physical."plant.M_h": missing key bounds ([lo, hi])',
        ),
        ('role = "hold_out"', 'role = "maybe"', "runs.astw.role"),
        ('row = { controller = "astw" }', "", "runs.astw: give row"),
        ('mean_Vb = "mean_Vb"', "mean_Vb = 3", "targets.cells.mean_Vb"),
        ('voltages = ["mean_Vf", "mean_Vb"]', 'voltages = ["std_Vf"]', "targets.groups.voltages"),
        ("[physical]", '[tuning]\n"x" = { start = 1, bounds = [0, 2] }\n[physical]', "tuning.x"),
    ],
)
def test_spec_value_errors_name_file_and_key(tmp_path, measured, old, new, key):
    text = SPEC.format(method="least_squares", n=5)
    assert old in text
    spec = write_spec(tmp_path, measured, text=text.replace(old, new))
    with pytest.raises(SystemFileError) as exc:
        calibrate.load_spec(spec)
    assert str(spec) in str(exc.value) and key in str(exc.value)


def test_target_and_system_errors_name_file_row_and_variable(tmp_path, measured):
    text = SPEC.format(method="least_squares", n=5)
    spec = write_spec(tmp_path, measured, text=text.replace('"plant.M_h"', '"plant.M_hh"'))
    with pytest.raises(SystemFileError, match=r"physical\.plant\.M_hh: no variable 'M_hh'"):
        calibrate.fit(calibrate.load_spec(spec), tmp_path / "o1", 1, None, False)
    spec = write_spec(tmp_path, measured, text=text)
    (tmp_path / "measured.csv").write_text("controller,mean_Vf,mean_Vb\npid,11.0,x\nastw,11.0,12.0\n")
    with pytest.raises(
        SystemFileError, match=r"measured\.csv, line 2, column 'mean_Vb': 'x' is not a number"
    ):
        calibrate.fit(calibrate.load_spec(spec), tmp_path / "o2", 1, None, False)
    (tmp_path / "measured.csv").write_text("controller,mean_Vf,mean_Vb\npid,11.0,12.0\n")
    with pytest.raises(SystemFileError, match=r"0 rows with controller = astw \(runs\.astw\.row"):
        calibrate.fit(calibrate.load_spec(spec), tmp_path / "o3", 1, None, False)
    (tmp_path / "measured.csv").write_text("controller,mean_Vf,mean_Vb\npid,11.0,-1\nastw,11.0,12.0\n")
    with pytest.raises(SystemFileError, match=r"line 2, column 'mean_Vb'.*positive"):
        calibrate.fit(calibrate.load_spec(spec), tmp_path / "o4", 1, None, False)


def test_cli_bad_spec_is_one_line_exit_2(tmp_path, measured):
    spec = write_spec(tmp_path, measured, text=SPEC.format(method="simplex", n=5))
    p = subprocess.run(
        [sys.executable, "-m", "helicosim", "calibrate", str(spec), "--out", str(tmp_path / "o")],
        capture_output=True,
        text=True,
    )
    assert p.returncode == 2 and "Traceback" not in p.stderr
    assert f"{spec}: method = 'simplex': expected 'least_squares' or 'differential_evolution'" in p.stderr


M_H = '"plant.M_h" = { start = 1.426, bounds = [1.3, 1.7] }'
TIE = '[tied]\n"plant.Ts_eps" = {{ to = "plant.M_h", factor = {f} }}\n\n[runs.pid]'


@pytest.mark.parametrize(
    ("old", "new", "expected"),
    [
        (
            M_H,
            '"plant.eps" = { start = 0.12, bounds = [0.1, 0.14] }',
            "physical.plant.eps: plant.eps is an output",
        ),
        (
            M_H,
            '"plant.Vf" = { start = 1.0, bounds = [0.0, 2.0] }',
            "physical.plant.Vf: plant.Vf is driven by the connection controller.Vf",
        ),
        (
            M_H,
            '"plant.F_psi" = { start = 0.0, bounds = [-0.1, 0.1] }',
            "physical.plant.F_psi: plant.F_psi is driven by the scenario column 'F_psi'",
        ),
        (
            M_H,
            '"plant.M_hh" = { start = 1.426, bounds = [1.3, 1.7] }',
            "no variable 'M_hh' in component 'plant'",
        ),
        (
            M_H,
            '"nope.K_F" = { start = 0.12, bounds = [0.1, 0.14] }',
            "physical.nope.K_F: no component 'nope' (components: controller, plant)",
        ),
        (
            M_H,
            '"plant.K_F" = { start = 0.12, bounds = [-1.0, 0.14] }',
            "physical.plant.K_F: bounds [-1, 0.14] reach outside the declared range [0, inf] N/V of plant.K_F",
        ),
        (
            "[runs.pid]",
            TIE.format(f=10.0),
            "tied.plant.Ts_eps: 10 x plant.M_h (bounds [1.3, 1.7]) takes values from 13 to 17, "
            "outside the declared range [0, 5] N.m of plant.Ts_eps",
        ),
        (
            "[runs.pid]",
            TIE.format(f=1.0).replace("plant.Ts_eps", "plant.theta"),
            "tied.plant.theta: plant.theta is an output",
        ),
    ],
    ids=[
        "output",
        "connected-input",
        "scenario-input",
        "unknown",
        "unknown-component",
        "bounds-outside-range",
        "tied-outside-range",
        "tied-output",
    ],
)
def test_parameters_that_cannot_be_fitted_are_refused_before_any_run(
    tmp_path, measured, capsys, old, new, expected
):
    from helicosim.harness.cli.main import main

    text = SPEC.format(method="least_squares", n=5)
    assert old in text
    spec = write_spec(tmp_path, measured, text=text.replace(old, new))
    out = tmp_path / "o"
    assert main(["calibrate", str(spec), "--out", str(out), "--jobs", "1"]) == 2
    err = capsys.readouterr().err
    assert f"{spec}: " in err and expected in err and "Traceback" not in err, err
    assert not out.exists(), "no run started, no folder made"


def test_a_trace_signal_that_is_not_a_recorded_column_is_refused_before_any_run(tmp_path, capsys):
    from helicosim.harness.cli.main import main

    (tmp_path / "trace.csv").write_text("time,eps,ref\n3.0,0.0,0.0\n4.0,0.1,0.0\n5.0,0.2,0.1\n")
    spec = tmp_path / "spec.toml"
    spec.write_text(
        _TRACE_SPEC.format(evals=3, t0=3.0, signals='{ ref = "scenario.eps_ref", eps = "plant.nope" }')
    )
    out = tmp_path / "o"
    assert main(["calibrate", str(spec), "--out", str(out), "--jobs", "1"]) == 2
    err = capsys.readouterr().err
    assert f"{spec}: runs.pid.signals.eps: 'plant.nope' is not a column of the run's record" in err, err
    assert "plant.eps" in err and "scenario.eps_ref" in err, "the recorded columns are listed"
    assert not out.exists(), "no run started, no folder made"


def test_missing_scipy_is_a_clear_error(tmp_path, measured, monkeypatch):
    monkeypatch.setitem(sys.modules, "scipy", None)
    spec = write_spec(tmp_path, measured, n=3)
    with pytest.raises(HelicosimError, match=r"needs scipy: pip install 'helicosim\[calibrate\]'"):
        calibrate.run_calibration(spec, out=tmp_path / "o", jobs=1, progress=False)


def test_shipped_spec_reads_every_cell_of_the_paper_tables():
    spec = calibrate.load_spec(package_dir("helicosim.scenarios") / "calibration.toml")
    cells = calibrate._metric_cells(spec)
    assert len(cells) == 40  # Tables IV-VI: 4 runs x (6 error + 4 voltage) cells
    assert {c.role for c in cells if c.run.endswith("tracking")} == {"fit"}
    assert {c.role for c in cells if c.run.endswith("stabilization")} == {"hold_out"}
    assert spec.groups["Tables IV-V (errors)"] and len(spec.groups["Table VI (voltages)"]) == 4
    assert all(c.metric == c.column for c in cells)  # the table names the metric of each cell


@pytest.mark.slow
def test_dask_local_cluster_gives_the_same_parameter_file(tmp_path, measured):
    pytest.importorskip("dask.distributed")
    spec = write_spec(tmp_path, measured, n=3)
    a, b = tmp_path / "a", tmp_path / "b"
    assert calibrate.run_calibration(spec, out=a, jobs=2, progress=False) == 0
    assert calibrate.run_calibration(spec, out=b, jobs=2, scheduler="local", progress=False) == 0
    assert (a / "calibrated.toml").read_bytes() == (b / "calibrated.toml").read_bytes()
    assert json.loads((b / "calibration.json").read_text())["simulated"] > 0


def test_tied_values_follow_the_fitted_ones_into_the_parameter_file(tmp_path, measured):
    text = SPEC.format(method="least_squares", n=5).replace(
        "[runs.pid]", '[tied]\n"plant.Ts_eps" = { to = "plant.M_h", factor = 0.1 }\n\n[runs.pid]'
    )
    spec = calibrate.load_spec(write_spec(tmp_path, measured, text=text))
    assert spec.tied == {"plant.Ts_eps": ("plant.M_h", 0.1)}
    assert calibrate.tied_values(spec, [1.5]) == {("plant", "M_h"): 1.5, ("plant", "Ts_eps"): 0.1 * 1.5}
    res = calibrate.FitResult(
        x0=np.array([1.426]),
        x=np.array([1.7]),
        history=[(1, 1.0)],
        counters=calibrate.Counters(1, 2, 0),
        before={},
        after={},
        cells=[],
        cost_before=1.0,
        cost_after=0.5,
        stopped="converged",
    )
    text = calibrate.parameter_file(spec, {("plant", "K_F2"): 3.79e-3}, res)
    lines = {x.split("=")[0].strip(): x for x in text.splitlines() if "=" in x and not x.startswith("#")}
    assert lines["M_h"].startswith("M_h = 1.7 ") and "on its upper bound" in lines["M_h"]
    assert (
        lines["Ts_eps"].startswith(f"Ts_eps = {0.1 * 1.7!r} ") and "tied: 0.1 x plant.M_h" in lines["Ts_eps"]
    )
    assert "base set rig" in lines["K_F2"]
    tied = SPEC.format(method="least_squares", n=5).replace(
        "[runs.pid]", '[tied]\n"plant.Ts_eps" = { to = "plant.M_h", factor = 0.1 }\n\n[runs.pid]'
    )
    for old, new, key in (
        ('to = "plant.M_h"', 'to = "plant.J_eps"', r"tied\.plant\.Ts_eps\.to: 'plant\.J_eps' must name"),
        ('"plant.Ts_eps" = {', '"plant.M_h" = {', r"tied\.plant\.M_h: is fitted"),
    ):
        with pytest.raises(SystemFileError, match=key):
            calibrate.load_spec(write_spec(tmp_path, measured, text=tied.replace(old, new)))


@pytest.mark.slow
@pytest.mark.skipif(
    blas_kernel(cpu_flags()) is None,
    reason="the shipped set was fitted with OpenBLAS's SkylakeX kernels, which this CPU cannot "
    "run (no AVX-512): its own kernels round differently and the fit may end elsewhere",
)
def test_shipped_calibration_reproduces_the_shipped_parameter_set(tmp_path):
    """`helicosim calibrate` of the shipped spec from its seed gives
    systems/params/calibrated.toml byte for byte (about 200 evaluations of two 200 s runs on
    the native FMUs; OpenBLAS's kernels as the command sets them, see helicosim.__main__);
    regenerate that file after a change of the models' numbers with `helicosim calibrate --out
    DIR` and copy DIR/calibrated.toml."""
    spec = package_dir("helicosim.scenarios") / "calibration.toml"
    env = {k: v for k, v in os.environ.items() if k not in ("OPENBLAS_CORETYPE", "OPENBLAS_NUM_THREADS")}
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "helicosim",
            "calibrate",
            str(spec),
            "--out",
            str(tmp_path / "out"),
            "--jobs",
            "2",
        ],
        capture_output=True,
        text=True,
        env=env,
        timeout=1800,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    shipped = package_dir("helicosim.systems") / "params" / "calibrated.toml"
    assert (tmp_path / "out" / "calibrated.toml").read_bytes() == shipped.read_bytes()


def test_the_shipped_calibrated_set_meets_the_papers_tables_and_no_value_sits_on_a_bound():
    """The shipped `calibrated` set on the native FMUs (the four runs of the shipped spec, two
    of them held out): at least 20 of the 24 error cells of Tables IV-V and all 16 voltage
    cells of Table VI within x2 of the experiment, and every fitted value of the shipped spec
    strictly inside its bounds (more than 0.1 % of the range from each, the report's test)."""
    rows = []
    for label, scenario in study.SCENARIOS.items():
        for controller in study.CONTROLLERS:
            system = default_system("native")
            r = run(scenario, system=system, choices={"controller": controller}, params="calibrated")
            rows.append({"params": "calibrated", "controller": controller, "scenario": label, **r.metrics})
    paper = pd.read_csv(study.PAPER_TABLES, comment="#")
    counts = study.agreement_counts(pd.DataFrame(rows), paper, ["calibrated"]).iloc[0]
    errors_ok = int(counts["Tables IV-V (errors)"].split(" of ")[0])
    assert errors_ok >= 20, counts.to_dict()
    assert counts["Table VI (voltages)"] == "16 of 16", counts.to_dict()

    spec = tomllib.loads((package_dir("helicosim.scenarios") / "calibration.toml").read_text())
    fitted = tomllib.loads((package_dir("helicosim.systems") / "params" / "calibrated.toml").read_text())
    for group in ("physical", "tuning"):
        for key, entry in spec[group].items():
            comp, name = key.split(".")
            lo, hi = entry["bounds"]
            value = fitted[comp][name]
            margin = 1e-3 * (hi - lo)
            assert lo + margin < value < hi - margin, f"{key} = {value} sits on a bound of [{lo}, {hi}]"
