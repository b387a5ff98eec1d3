"""Sweep tier: sampling, the same table from every executor (one process, a local pool, a
Dask LocalCluster), resume after a kill, interrupts, failed samples, bad specifications,
the FMU bytes a worker caches by hash; metric windows against direct runs, the feasibility
screen (on hand-computed plants, and infeasible samples never counted), the Wilson interval
and the sign test against known values, and the shipped robustness specification."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from waiting import finish, popen, wait_for

from helicosim.harness.batch import sweep

pytestmark = pytest.mark.integration

SPEC = """
description = "test sweep"
fmus = "native"
scenarios = ["tracking_gust"]
controllers = ["astw", "pid"]
params = "paper"
samples = {samples}
sampling = "{sampling}"
seed = 7
stop_time = 40.0
window = [20.0, 40.0]

[vary]
"plant.J_psi" = {j_psi}
"plant.tau_m" = {{ uniform = [0.0, 0.05] }}
"plant.encoder_counts_eps" = {{ choice = [0, 4096] }}
"plant.r_psi" = {{ normal = [0.01, 0.02], min = 0.0 }}
gust = {{ scale = ["F_theta", "F_psi"], uniform = [0.5, 2.0] }}

[criteria]
max = {{ max_abs_e_eps_deg = 5.0, mean_abs_e_psi_deg = 5.0 }}

[report]
compare = "mean_abs_e_psi_deg"
"""


def write_spec(
    tmp_path: Path, samples=16, sampling="lhs", j_psi="{ relative = 0.2 }", name="spec.toml"
) -> Path:
    p = tmp_path / name
    p.write_text(SPEC.format(samples=samples, sampling=sampling, j_psi=j_psi))
    return p


def cli(*args, **kw) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "helicosim", "sweep", *map(str, args)], capture_output=True, text=True, **kw
    )


# -- sampling ---------------------------------------------------------------------------
def test_random_samples_depend_only_on_the_seed_and_their_number(tmp_path):
    small = sweep.quantiles(sweep.load_spec(write_spec(tmp_path, 4, "random", name="a.toml")))
    large = sweep.quantiles(sweep.load_spec(write_spec(tmp_path, 16, "random", name="b.toml")))
    assert np.array_equal(small, large[:4])


def test_latin_hypercube_puts_one_sample_in_each_stratum_of_each_quantity(tmp_path):
    q = sweep.quantiles(sweep.load_spec(write_spec(tmp_path, 16)))
    assert q.shape == (16, 5) and ((q >= 0) & (q < 1)).all()
    for j in range(q.shape[1]):
        assert sorted(np.floor(q[:, j] * 16).astype(int)) == list(range(16))


def test_distributions_map_quantiles_as_declared(tmp_path):
    spec = sweep.load_spec(write_spec(tmp_path))
    by = {v.name: v for v in spec.varied}
    assert by["plant.J_psi"].value(0.0, 1.0348) == pytest.approx(0.8 * 1.0348)
    assert by["plant.J_psi"].value(0.5, 1.0348) == pytest.approx(1.0348)
    assert by["plant.tau_m"].value(0.5, None) == pytest.approx(0.025)
    assert [by["plant.encoder_counts_eps"].value(u, None) for u in (0.1, 0.9)] == [0, 4096]
    r = [by["plant.r_psi"].value(u, None) for u in np.linspace(0, 0.999, 50)]
    assert min(r) >= 0.0 and r == sorted(r), "truncated at 0, monotone in the quantile"


# -- executors ------------------------------------------------------------------------
@pytest.mark.slow
def test_one_process_a_local_pool_and_a_dask_local_cluster_give_the_same_table(variant_fmus, tmp_path):
    pytest.importorskip("dask.distributed")
    spec = write_spec(tmp_path)
    tables = {}
    for label, kw in {
        "jobs1": {"jobs": 1},
        "jobs2": {"jobs": 2},
        "dask": {"jobs": 2, "scheduler": "local"},
    }.items():
        assert sweep.run_sweep(spec, out=tmp_path / label, progress=False, **kw) == 0
        tables[label] = pd.read_parquet(tmp_path / label / "sweep.parquet")
    t = tables["jobs1"]
    assert len(t) == 32 and (t["status"] == "complete").all()
    assert t.equals(tables["jobs2"]) and t.equals(tables["dask"])
    # paired: both controllers of a sample ran the same plant
    assert (t.groupby("sample")["plant.J_psi"].nunique() == 1).all()
    assert {"passed", "pass window/max:max_abs_e_eps_deg", "window/mean_abs_e_psi_deg", "gust"} <= set(
        t.columns
    )
    text = (tmp_path / "jobs1" / "summary.md").read_text()
    assert "Pass rate per controller" in text and "--only" in text and "Sensitivity ranking" in text
    assert (tmp_path / "jobs1" / "summary.html").read_text().count("data:image/png;base64") == 2


@pytest.mark.slow
def test_an_existing_dask_cluster_gets_the_fmus_as_bytes_and_gives_the_same_table(variant_fmus, tmp_path):
    """--scheduler tcp://...: the workers' cache is a folder of their own (no shared files):
    the FMUs and the scenario arrive there as bytes, stored under their SHA-256."""
    pytest.importorskip("dask.distributed")
    from dask.distributed import LocalCluster

    spec = write_spec(tmp_path, samples=4)
    own = tmp_path / "worker-cache"
    with LocalCluster(
        n_workers=2,
        threads_per_worker=1,
        processes=True,
        dashboard_address=":0",
        env={"HELICOSIM_CACHE_DIR": str(own)},
    ) as cluster:
        assert (
            sweep.run_sweep(
                spec, out=tmp_path / "remote", scheduler=cluster.scheduler_address, progress=False
            )
            == 0
        )
    assert sweep.run_sweep(spec, out=tmp_path / "local", jobs=1, progress=False) == 0
    remote = pd.read_parquet(tmp_path / "remote" / "sweep.parquet")
    assert remote.equals(pd.read_parquet(tmp_path / "local" / "sweep.parquet"))
    cached = {p.name for p in (own / "sweep").glob("*/*")}
    assert {"Heli3Dof.fmu", "Heli3DofController.fmu", "tracking_gust.csv"} <= cached


def test_only_reruns_one_sample_with_the_same_values(variant_fmus, tmp_path):
    spec = write_spec(tmp_path)
    assert sweep.run_sweep(spec, out=tmp_path / "all", jobs=2, progress=False) == 0
    assert sweep.run_sweep(spec, out=tmp_path / "one", jobs=1, only=[5], progress=False) == 0
    full = pd.read_parquet(tmp_path / "all" / "sweep.parquet")
    one = pd.read_parquet(tmp_path / "one" / "sweep.parquet")
    assert one.equals(full[full["sample"] == 5].reset_index(drop=True))


# -- long work -------------------------------------------------------------------------
@pytest.mark.slow
def test_a_killed_sweep_resumes_without_rerunning_finished_samples(variant_fmus, tmp_path):
    spec = write_spec(tmp_path)
    out = tmp_path / "resumed"
    proc = popen(
        [sys.executable, "-m", "helicosim", "sweep", str(spec), "--out", str(out), "--jobs", "1"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    runs = out / "runs"
    wait_for("6 finished runs", lambda: len(list(runs.glob("*.json"))) >= 6, proc)
    proc.kill()  # SIGKILL: no chance to clean up
    proc.wait()
    kept = {p: p.stat().st_mtime_ns for p in runs.glob("*.json")}
    assert 6 <= len(kept) < 32, "killed part-way"
    again = cli(spec, "--out", out, "--jobs", "2")
    assert again.returncode == 0, again.stderr
    assert f"{len(kept)} already done, {32 - len(kept)} to run" in again.stderr
    assert all(p.stat().st_mtime_ns == m for p, m in kept.items()), "finished runs are not rerun"
    assert sweep.run_sweep(spec, out=tmp_path / "straight", jobs=2, progress=False) == 0
    assert pd.read_parquet(out / "sweep.parquet").equals(
        pd.read_parquet(tmp_path / "straight" / "sweep.parquet")
    )


def test_ctrl_c_stops_at_once_and_keeps_the_finished_runs(variant_fmus, tmp_path):
    spec = write_spec(tmp_path, samples=64)
    out = tmp_path / "stopped"
    proc = popen(
        [sys.executable, "-m", "helicosim", "sweep", str(spec), "--out", str(out), "--jobs", "2"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    wait_for("4 finished runs", lambda: len(list((out / "runs").glob("*.json"))) >= 4, proc)
    proc.send_signal(signal.SIGINT)
    _, err = finish(proc)
    assert proc.returncode == 130, err
    table = pd.read_parquet(out / "sweep.parquet")
    assert 4 <= len(table) < 128 and (table["status"] == "complete").all()
    assert "rerun the same command to resume" in err


def test_a_failing_sample_is_recorded_and_the_others_run(variant_fmus, tmp_path):
    """Tc_psi and Ts_psi drawn apart, each inside its declared range: the plant refuses a
    static friction below the Coulomb friction (Ts_psi >= Tc_psi) in those samples; they are
    recorded as failed with the reason, the rest complete."""
    spec = write_spec(tmp_path, samples=8, sampling="random")
    friction = '"plant.Tc_psi" = { uniform = [0.0, 0.1] }\n"plant.Ts_psi" = { uniform = [0.0, 0.1] }\n'
    spec.write_text(spec.read_text().replace("[vary]\n", "[vary]\n" + friction))
    assert sweep.run_sweep(spec, out=tmp_path / "f", jobs=2, progress=False) == 0
    t = pd.read_parquet(tmp_path / "f" / "sweep.parquet")
    bad = t["plant.Ts_psi"] < t["plant.Tc_psi"]
    assert bad.any() and (~bad).any()
    assert (t.loc[bad, "status"] == "failed").all() and not t.loc[bad, "passed"].any()
    assert t.loc[bad, "message"].str.contains("Ts_psi").all()
    assert (t.loc[~bad, "status"] == "complete").all()


# -- bad input -----------------------------------------------------------------------------
@pytest.mark.parametrize(
    "edit, text",
    [
        (('samples = 16', 'samples = 0'), "samples = 0: expected an integer >= 1"),
        (('sampling = "lhs"', 'sampling = "sobol"'), "sampling = 'sobol'"),
        (('"plant.tau_m" = { uniform = [0.0, 0.05] }', '"plant.tau_m" = { uniform = [1.0, 0.05] }'),
         "vary.plant.tau_m: uniform = [1.0, 0.05]: lo must not exceed hi"),
        (('"plant.tau_m" = { uniform', '"plant.tau_mm" = { uniform'), "vary.plant.tau_mm: no variable 'tau_mm'"),
        (('seed = 7', 'seed = 7\nsamplez = 3'), "unknown key(s) samplez (known: controllers, criteria, "),
        (('seed = 7', 'seed = 7.5'), "seed = 7.5: expected an integer, got a number"),
        (('"plant.tau_m" = { uniform = [0.0, 0.05] }', '"plant.tau_m" = { uniform = [0.0] }'),
         'vary."plant.tau_m".uniform = [0.0]: expected an array of length 2, got 1 ([lo, hi])'),
        (('"plant.tau_m" = { uniform = [0.0, 0.05] }', '"plant.tau_m" = { uniform = [0.0, 0.05], scale = 3 }'),
         'vary."plant.tau_m".scale = 3: expected a string or an array, got an integer (scenario columns)'),
    ],
)  # fmt: skip
def test_a_bad_specification_is_refused_naming_file_and_key(tmp_path, edit, text):
    p = write_spec(tmp_path)
    p.write_text(p.read_text().replace(*edit))
    proc = cli(p, "--out", tmp_path / "o")
    assert proc.returncode == 2 and text in proc.stderr and str(p) in proc.stderr, proc.stderr
    assert "Traceback" not in proc.stderr


def test_another_specification_into_the_same_folder_is_refused(variant_fmus, tmp_path):
    a = write_spec(tmp_path, samples=2, sampling="random", name="a.toml")
    assert sweep.run_sweep(a, out=tmp_path / "o", jobs=1, progress=False) == 0
    b = write_spec(tmp_path, samples=3, sampling="random", name="b.toml")
    proc = cli(b, "--out", tmp_path / "o")
    assert proc.returncode == 2 and "holds a sweep of another specification" in proc.stderr


def test_a_sample_named_twice_in_only_resumes_as_named_once(variant_fmus, tmp_path):
    a = write_spec(tmp_path, samples=2, sampling="random", name="a.toml")
    assert sweep.run_sweep(a, out=tmp_path / "o", jobs=1, progress=False, only=[0, 1]) == 0
    assert sweep.run_sweep(a, out=tmp_path / "o", jobs=1, progress=False, only=[1, 0, 1]) == 0


def test_the_same_specification_with_other_samples_is_refused_naming_the_samples(variant_fmus, tmp_path):
    a = write_spec(tmp_path, samples=2, sampling="random", name="a.toml")
    assert sweep.run_sweep(a, out=tmp_path / "o", jobs=1, progress=False, only=[0]) == 0
    proc = cli(a, "--out", tmp_path / "o")
    assert proc.returncode == 2, proc.stderr
    assert "holds this specification's sweep of --only 0, not of every sample (no --only)" in proc.stderr


# -- FMU bytes on workers ------------------------------------------------------------------
def test_workers_cache_the_fmus_by_hash_and_check_it_before_use(variant_fmus, tmp_path, monkeypatch):
    monkeypatch.setenv("HELICOSIM_CACHE_DIR", str(tmp_path / "cache"))
    bundle = sweep.make_bundle(sweep.load_spec(write_spec(tmp_path)))
    key = str(bundle.system.components["plant"].fmu)
    path = sweep.materialize(bundle, key)
    assert path.read_bytes() == variant_fmus["native"]["plant"].read_bytes()
    path.write_bytes(b"damaged")
    assert sweep.materialize(bundle, key).read_bytes() == variant_fmus["native"]["plant"].read_bytes()
    bundle.blobs[key] = b"not the FMU"
    path.unlink()
    with pytest.raises(sweep.HelicosimError, match="do not match their SHA-256"):
        sweep.materialize(bundle, key)
    assert not os.listdir(path.parent)


# -- windows, the feasibility screen, the statistics ----------------------------------------
WINDOWED = """
description = "windowed test sweep"
fmus = "native"
scenarios = ["tracking_gust"]
controllers = ["astw", "pid"]
params = "paper"
samples = {samples}
sampling = "random"
seed = 11
stop_time = 30.0

[vary]
"plant.M_h" = {{ uniform = [{m_lo}, 1.45] }}
"plant.J_psi" = {{ relative = 0.1 }}

[feasibility]
screen = "helicosim.scenarios.feasibility:screen"
run_infeasible = {run_infeasible}

[windows.early]
span = [10.0, 20.0]
max = {{ max_abs_e_eps_deg = 5.0, settling_in_window_eps_s = 5.0 }}

[windows.late]
span = [20.0, 30.0]
max = {{ mean_abs_e_psi_deg = 2.0, saturation_time_s = 1.0 }}

[report]
compare = "mean_abs_e_psi_deg"
protections = {{ pid = "integral clamp" }}
"""


def write_windowed(tmp_path: Path, samples=4, m_lo=1.40, run_infeasible="true", name="w.toml") -> Path:
    p = tmp_path / name
    p.write_text(WINDOWED.format(samples=samples, m_lo=m_lo, run_infeasible=run_infeasible))
    return p


def test_each_window_gives_the_metrics_of_a_direct_run_over_that_window(variant_fmus, tmp_path):
    from helicosim.harness.api import resolve_scenario, run

    spec_path = write_windowed(tmp_path, samples=1)
    assert sweep.run_sweep(spec_path, out=tmp_path / "o", jobs=1, progress=False) == 0
    t = pd.read_parquet(tmp_path / "o" / "sweep.parquet")
    spec = sweep.load_spec(spec_path)
    jobs, _, _ = sweep.jobs_of(spec)
    for job in jobs:
        row = t[t["controller"] == job.controller].iloc[0]
        for w in spec.windows:
            direct = run(
                resolve_scenario("tracking_gust"),
                system=spec.system,
                set_values=dict(job.start),
                stop_time=30.0,
                window=w.span,
                scenario_scale=dict(job.scale),
            )
            numbers = {k: v for k, v in direct.metrics.items() if isinstance(v, float)}
            assert numbers and all(row[f"{w.name}/{k}"] == v for k, v in numbers.items()), (job.controller, w)
            # settling within the window: from its start, |e_eps| stays within 2 deg to its end
            d = direct.df
            inside = d[(d["time"] >= w.span[0] - 1e-9) & (d["time"] <= w.span[1] + 1e-9)]
            e = (np.degrees(inside["plant.eps"] - inside["scenario.eps_ref"])).abs().to_numpy()
            out = np.nonzero(e > 2.0)[0]
            expect = 0.0 if not len(out) else inside["time"].iloc[out[-1] + 1] - w.span[0]
            assert row[f"{w.name}/settling_in_window_eps_s"] == pytest.approx(expect, abs=1e-9)


def test_an_infeasible_sample_is_reported_with_its_reason_and_never_counted_as_a_failure(
    variant_fmus, tmp_path
):
    """M_h from [1.25, 1.45] kg: below 1.3317 kg G = g (M_h L_a - M_w L_w) < 0 and the screen
    calls the sample infeasible; it runs (for information) but counts in no pass rate."""
    from helicosim.harness.batch import sweep_report as sr

    spec_path = write_windowed(tmp_path, samples=6, m_lo=1.25)
    assert sweep.run_sweep(spec_path, out=tmp_path / "o", jobs=2, progress=False) == 0
    t = pd.read_parquet(tmp_path / "o" / "sweep.parquet")
    bad = t["plant.M_h"] < 1.87 * 0.47 / 0.66
    assert bad.any() and (~bad).any()
    assert (~t.loc[bad, "feasible"]).all() and t.loc[~bad, "feasible"].all()
    assert t.loc[bad, "screen_reason"].str.contains("downward thrust").all()
    assert (t.loc[bad, "outcome"] == "infeasible").all() and (t.loc[bad, "status"] == "complete").all()
    assert t.loc[bad, ["passed", "passed early", "passed late"]].isna().all().all()
    rates = sr.pass_rates(t)
    n_feasible = int((~bad).sum() / 2)
    assert (rates["feasible runs"] == n_feasible).all()
    assert (rates["infeasible (left out)"] == int(bad.sum() / 2)).all()
    for _, r in rates.iterrows():
        g = t[(t["controller"] == r["controller"]) & ~bad]
        col = "passed" if r["window"] == "all windows" else f"passed {r['window']}"
        assert r["passed"] == int(g[col].sum())
    fails = sr.criterion_failures(t)
    assert (fails[["astw", "pid"]] <= n_feasible).all().all()
    listed = sr.infeasible_samples(t, ["plant.M_h", "plant.J_psi"])
    assert sorted(listed["sample"]) == sorted(set(t.loc[bad, "sample"]))
    text = (tmp_path / "o" / "summary.md").read_text()
    assert f"Infeasible samples ({len(listed)})" in text and "downward thrust" in text
    assert "**pid**: integral clamp" in text and "| early | [10, 20] s | settling |" in text
    # not run at all: the same verdicts, rows with status "not run", and no run records
    skip = write_windowed(tmp_path, samples=6, m_lo=1.25, run_infeasible="false", name="skip.toml")
    assert sweep.run_sweep(skip, out=tmp_path / "s", jobs=2, progress=False) == 0
    s = pd.read_parquet(tmp_path / "s" / "sweep.parquet")
    assert s["feasible"].equals(t["feasible"]) and (s.loc[bad, "status"] == "not run").all()
    assert len(list((tmp_path / "s" / "runs").glob("*.json"))) == int((~bad).sum())
    assert s.loc[~bad, "passed"].equals(t.loc[~bad, "passed"])


def test_pass_rates_leave_infeasible_rows_out_whatever_their_runs_did():
    """A table built from records: an infeasible sample whose runs failed is no failure."""
    from types import SimpleNamespace

    from helicosim.harness.batch import sweep_report as sr

    w = sweep.Window("w", (0.0, 1.0), {"max_abs_e_x_deg": 1.0})
    spec = SimpleNamespace(scenarios=["s"], controllers=["a", "b"], varied=[], windows=[w])
    records = [
        {"sample": k, "scenario": "s", "controller": c, "status": st, "message": "",
         "metrics": {"w": {"max_abs_e_x_deg": x}}}
        for k, (st, x) in enumerate([("complete", 0.5), ("complete", 2.0), ("failed", 9.0)])
        for c in ("a", "b")
    ]  # fmt: skip
    screens = {(k, "s"): {"feasible": k != 2, "reason": "" if k != 2 else "too heavy"} for k in range(3)}
    t = sweep.build_table(spec, records, [{}, {}, {}], screens)
    assert list(t["outcome"]) == ["pass", "pass", "fail", "fail", "infeasible", "infeasible"]
    r = sr.pass_rates(t)
    assert list(r["feasible runs"]) == [2, 2, 2, 2] and list(r["passed"]) == [1, 1, 1, 1]
    assert list(r["not complete"]) == [0] * 4 and list(r["infeasible (left out)"]) == [1] * 4
    assert sr.criterion_failures(t)["a"].tolist() == [1]
    po = sr.paired_outcomes(t, ["a", "b"])
    assert (
        po[["samples", "both pass", "only first", "only second", "neither"]].values.tolist()
        == [[2, 1, 0, 0, 1]] * 2
    )
    assert sr.identical(t, "a", "b")


PLANT = {
    "K_F": 0.1188, "K_F2": 0.0, "thrust_ratio_b": 1.0, "g": 9.81, "M_h": 1.426, "M_w": 1.87, "L_a": 0.66,
    "L_w": 0.47, "L_h": 0.178, "J_eps": 1.0348, "J_psi": 1.0348, "r_eps": 0.0, "r_psi": 0.0, "d_theta": 0.0,
    "V_max": 24.0, "theta_min": -np.pi / 4, "theta_max": np.pi / 4,
}  # fmt: skip


def hover_with_gust(F_psi: float, F_theta: float) -> dict:
    """eps_d = psi_d = 0, constant gust torques, 11 rows over 10 s."""
    t = np.linspace(0.0, 10.0, 11)
    return {"time": t, "eps_ref": 0 * t, "F_psi": F_psi + 0 * t, "F_theta": F_theta + 0 * t}


def _start(theta_d_max_deg=30.0, **plant):
    start = {f"plant.{k}": v for k, v in {**PLANT, **plant}.items()}
    start["controller.theta_d_max"] = np.radians(theta_d_max_deg)
    return start


def test_the_screen_on_hand_computed_plants():
    from helicosim.scenarios import feasibility as fz

    # Table I, hovering at eps = 0 against the fan's nominal gust (F_psi 0.08, F_theta 0.01 N.m):
    # G = 9.81 (1.426 0.66 - 1.87 0.47) = 0.6107706 N.m; (4)/(2): tan(theta) = -0.08 / G;
    # u1 = sqrt(0.08^2 + G^2) / 0.66 = 0.9333145 N; u2 = -0.01 / 0.178 = -0.0561798 N;
    # V_f = (u1 + u2) / 2 / K_F = 3.691645 V, V_b = (u1 - u2) / 2 / K_F = 4.164538 V;
    # V_hover = G / (2 L_a K_F) = 3.894823 V
    r = fz.screen(_start(), hover_with_gust(0.08, 0.01))
    assert r["feasible"] and r["reason"] == ""
    assert r["G_Nm"] == pytest.approx(0.6107706, abs=1e-7)
    assert r["V_hover"] == pytest.approx(3.894823, abs=1e-6)
    assert r["theta_static_max_deg"] == pytest.approx(np.degrees(np.arctan(0.08 / 0.6107706)), abs=1e-9)
    assert r["theta_static_max_deg"] == pytest.approx(7.4622, abs=1e-4)
    assert r["V_static_max"] == pytest.approx(4.164538, abs=1e-6)
    assert r["theta_limit_deg"] == pytest.approx(30.0)
    d = fz.static_demand({**PLANT}, hover_with_gust(0.08, 0.01))
    assert d["Vf"][0] == pytest.approx(3.691645, abs=1e-6) and d["u1"][0] == pytest.approx(
        0.9333145, abs=1e-7
    )
    # M_h = 1.30 kg: G = 9.81 (0.858 - 0.8789) = -0.2050 N.m, the sign flipped: no hover with lift
    r = fz.screen(_start(M_h=1.30), hover_with_gust(0.08, 0.01))
    assert not r["feasible"] and "downward thrust" in r["reason"]
    assert r["G_Nm"] == pytest.approx(-0.205029, abs=1e-6)
    # a gust of 0.5 N.m on travel: atan(0.5 / 0.6108) = 39.31 deg, beyond theta_d_max = 30 deg,
    # inside the 45 deg stops once theta_d_max follows them
    r = fz.screen(_start(), hover_with_gust(0.5, 0.01))
    assert not r["feasible"] and "static pitch 39.3 deg" in r["reason"] and "30.0 deg limit" in r["reason"]
    assert fz.screen(_start(theta_d_max_deg=45.0), hover_with_gust(0.5, 0.01))["feasible"]
    assert not fz.screen(_start(theta_d_max_deg=60.0), hover_with_gust(0.9, 0.01))[
        "feasible"
    ]  # 55.8 > 45 stops
    # K_F = 0.015 N/V: V_b = (u1 - u2) / 2 / K_F = 0.4947472 / 0.015 = 32.98 V > 24 V
    r = fz.screen(_start(K_F=0.015), hover_with_gust(0.08, 0.01))
    assert not r["feasible"] and "static voltage 33.0 V" in r["reason"]
    with pytest.raises(fz.ScreenError, match="plant.K_F"):
        fz.screen({k: v for k, v in _start().items() if k != "plant.K_F"}, hover_with_gust(0.08, 0.01))


def test_the_wilson_interval_and_the_sign_test_against_known_values():
    from helicosim.harness.batch.sweep_report import sign_test, wilson

    lo, hi = wilson(8, 10)  # statsmodels proportion_confint(8, 10, method="wilson")
    assert (lo, hi) == (pytest.approx(0.4901625, abs=1e-6), pytest.approx(0.9433178, abs=1e-6))
    assert wilson(0, 10) == (0.0, pytest.approx(0.2775328, abs=1e-6))
    assert wilson(10, 10) == (pytest.approx(0.7224672, abs=1e-6), pytest.approx(1.0))
    assert all(np.isnan(wilson(0, 0)))
    assert sign_test(0, 6) == pytest.approx(2 / 64) and sign_test(3, 3) == 1.0 and sign_test(0, 0) == 1.0
    assert sign_test(1, 9) == pytest.approx(2 * 11 / 1024)


def test_criteria_are_labelled_by_what_they_measure():
    kinds = {
        m: sweep.criterion_kind(m)
        for m in ("max_abs_e_psi_deg", "mean_abs_e_eps_deg", "saturation_time_s", "settling_time_eps_s",
                  "settling_in_window_psi_s", "std_e_psi_deg", "alpha_psi_max", "mean_Vf")
    }  # fmt: skip
    assert kinds == {
        "max_abs_e_psi_deg": "peak", "mean_abs_e_eps_deg": "mean", "saturation_time_s": "saturation",
        "settling_time_eps_s": "settling", "settling_in_window_psi_s": "settling", "std_e_psi_deg": "spread (std)",
        "alpha_psi_max": "range", "mean_Vf": "mean",
    }  # fmt: skip


@pytest.mark.parametrize(
    "edit, text",
    [
        (("seed = 11", "seed = 11\nwindow = [0.0, 1.0]"), "give [windows.NAME] tables or window"),
        (('span = [20.0, 30.0]', 'span = [30.0, 20.0]'), "windows.late.span: [30.0, 20.0]: T0 must be below T1"),
        (('span = [20.0, 30.0]', 'spam = [20.0, 30.0]'), "windows.late: unknown key(s) spam"),
        (('span = [20.0, 30.0]', 'span = [20.0, 50.0]'), "windows.late: span [20, 50] s lies outside the run [0, 30] s"),
        (('feasibility:screen"', 'feasibility:screem"'), "feasibility.screen: no function 'screem'"),
        (('helicosim.scenarios.feasibility', 'helicosim.nowhere'), "feasibility.screen: cannot import"),
        (("run_infeasible = true", "run_infeasible = 1"), "feasibility.run_infeasible = 1: expected a boolean, got an integer"),
        (('pid = "integral clamp"', 'pidd = "x"'), "report.protections: pidd is not one of the controllers"),
    ],
)  # fmt: skip
def test_a_bad_window_or_screen_is_refused_naming_file_and_key(tmp_path, edit, text):
    p = write_windowed(tmp_path)
    assert edit[0] in p.read_text()
    p.write_text(p.read_text().replace(*edit))
    proc = cli(p, "--out", tmp_path / "o")
    assert proc.returncode == 2 and text in proc.stderr and str(p) in proc.stderr, proc.stderr
    assert "Traceback" not in proc.stderr


def test_the_shipped_sweep_keeps_g_positive_and_screens_every_sample():
    """The shipped bands realize G = g (M_h L_a - M_w L_w) within +-20 % of Table I's 0.6108 N.m."""
    from helicosim.paths import package_dir

    spec = sweep.load_spec(package_dir("helicosim.scenarios") / "robustness.toml")
    assert spec.controllers == ["astw", "astw-robust", "astw-retuned", "pid"]
    assert [(w.name, w.span) for w in spec.windows] == [("pre-gust", (20.0, 100.0)), ("gust", (100.0, 200.0))]
    assert set(spec.protections) == set(spec.controllers)
    _, values, screens = sweep.jobs_of(spec)
    G = np.array([screens[(k, "tracking_gust")]["screen.G_Nm"] for k in range(spec.samples)])
    assert len(G) == 64 and G.min() >= 0.8 * 0.61077 - 1e-3 and G.max() <= 1.2 * 0.61077 + 1e-3
    assert {s["feasible"] for s in screens.values()} <= {True, False}
