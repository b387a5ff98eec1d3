"""Sweep tier: sampling, the same table from every executor (one process, a local pool, a
Dask LocalCluster), resume after a kill, interrupts, failed samples, bad specifications,
and the FMU bytes a worker caches by hash."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from waiting import PATIENCE, wait_for

from helicosim.harness import sweep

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
    assert {"passed", "pass max:max_abs_e_eps_deg", "mean_abs_e_psi_deg", "gust"} <= set(t.columns)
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
        dashboard_address=None,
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
    proc = subprocess.Popen(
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
    proc = subprocess.Popen(
        [sys.executable, "-m", "helicosim", "sweep", str(spec), "--out", str(out), "--jobs", "2"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    wait_for("4 finished runs", lambda: len(list((out / "runs").glob("*.json"))) >= 4, proc)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=PATIENCE)
    assert proc.returncode == 130, err
    table = pd.read_parquet(out / "sweep.parquet")
    assert 4 <= len(table) < 128 and (table["status"] == "complete").all()
    assert "rerun the same command to resume" in err


def test_a_failing_sample_is_recorded_and_the_others_run(variant_fmus, tmp_path):
    """J_psi drawn from [-0.5, 1.5]: samples below 0 are refused by the FMU's declared
    range; they are recorded as failed with the reason, the rest complete."""
    spec = write_spec(tmp_path, samples=8, sampling="random", j_psi="{ uniform = [-0.5, 1.5] }")
    assert sweep.run_sweep(spec, out=tmp_path / "f", jobs=2, progress=False) == 0
    t = pd.read_parquet(tmp_path / "f" / "sweep.parquet")
    bad = t["plant.J_psi"] <= 0.0
    assert bad.any() and (~bad).any()
    assert (t.loc[bad, "status"] == "failed").all() and not t.loc[bad, "passed"].any()
    assert t.loc[bad, "message"].str.contains("J_psi").all()
    assert (t.loc[~bad, "status"] == "complete").all()


# -- bad input -----------------------------------------------------------------------------
@pytest.mark.parametrize(
    "edit, text",
    [
        (('samples = 16', 'samples = 0'), "samples = 0 must be a positive integer"),
        (('sampling = "lhs"', 'sampling = "sobol"'), "sampling = 'sobol'"),
        (('"plant.tau_m" = { uniform = [0.0, 0.05] }', '"plant.tau_m" = { uniform = [1.0, 0.05] }'),
         "vary.plant.tau_m: uniform = [1.0, 0.05]: lo must not exceed hi"),
        (('"plant.tau_m" = { uniform', '"plant.tau_mm" = { uniform'), "vary.plant.tau_mm: no variable 'tau_mm'"),
        (('seed = 7', 'seed = 7\nsamplez = 3'), "unknown key(s) samplez"),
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
