"""Metrics tier: what each metric compares, checked against the record it is computed from.

The pitch error exists in two readings (SPEC §5): ``theta_zero`` (the pitch angle against
0, the reading the study compares with the paper's Tables IV-V) and ``theta_track``
(theta - theta_d). These tests fail if either silently changes its reference.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from helicosim import harness
from helicosim.errors import SystemFileError
from helicosim.harness.engine.metrics import compute_metrics
from helicosim.harness.system.load import load_system
from helicosim.harness.system.model import ErrorMetric, MetricSpec, parse_metrics
from helicosim.paths import default_system, package_dir

pytestmark = pytest.mark.integration

DEG = 180.0 / math.pi


def test_shipped_system_names_both_pitch_readings():
    errors = {e.name: e for e in load_system(default_system("native")).metrics.errors}
    assert errors["theta_zero"].signal == "plant.theta" and errors["theta_zero"].reference == 0.0
    assert errors["theta_track"].signal == "plant.theta"
    assert errors["theta_track"].reference == "controller.theta_d"
    assert "theta" not in errors, "a bare 'theta' error would hide which reference it uses"


def test_paper_tables_are_read_against_the_stated_metrics():
    paper = pd.read_csv(package_dir("helicosim.scenarios") / "data" / "paper_tables.csv", comment="#")
    from helicosim.scenarios import study

    assert "mean_abs_e_theta_zero_deg" in study.TABLE_IV and "std_e_theta_zero_deg" in study.TABLE_V
    assert set(study.TABLE_IV + study.TABLE_V + study.TABLE_VI) <= set(paper.columns)


@pytest.fixture(scope="module")
def short_run(variant_fmus, tmp_path_factory):
    """A 40 s tracking run with the gust shortened to the window [10, 40] s (native pair)."""
    out = tmp_path_factory.mktemp("m") / "run"
    res = harness.run(
        "tracking_gust",
        system=default_system("native"),
        choices={"controller": "astw"},
        params="rig",
        stop_time=40.0,
        window=(10.0, 40.0),
        out=out,
    )
    assert res.ok, res.message
    return res, pd.read_csv(out / "results.csv")


def test_pitch_metrics_are_recomputed_from_the_record(short_run):
    res, df = short_run
    w = (df.time >= 10.0 - 1e-9) & (df.time <= 40.0 + 1e-9)
    theta = df["plant.theta"][w].to_numpy() * DEG
    track = (df["plant.theta"][w] - df["controller.theta_d"][w]).to_numpy() * DEG
    m = res.metrics
    assert m["mean_abs_e_theta_zero_deg"] == pytest.approx(np.abs(theta).mean(), rel=1e-12)
    assert m["std_e_theta_zero_deg"] == pytest.approx(theta.std(), rel=1e-12)
    assert m["std_abs_e_theta_zero_deg"] == pytest.approx(np.abs(theta).std(), rel=1e-12)
    assert m["mean_abs_e_theta_track_deg"] == pytest.approx(np.abs(track).mean(), rel=1e-12)
    assert m["max_abs_e_theta_track_deg"] == pytest.approx(np.abs(track).max(), rel=1e-12)
    # the two readings are different numbers on this run: neither can stand in for the other
    assert abs(m["mean_abs_e_theta_zero_deg"] - m["mean_abs_e_theta_track_deg"]) > 0.1


def test_chattering_index_is_total_variation_per_second(short_run):
    res, df = short_run
    w = (df.time >= 10.0 - 1e-9) & (df.time <= 40.0 + 1e-9)
    v = df["controller.Vf"][w].to_numpy()
    t = df.time[w].to_numpy()
    assert res.metrics["tv_Vf_per_s"] == pytest.approx(np.abs(np.diff(v)).sum() / (t[-1] - t[0]), rel=1e-12)


def test_std_of_e_and_of_abs_e_differ_for_a_sign_changing_error():
    t = np.linspace(0.0, 10.0, 1001)
    y = np.sin(2 * np.pi * t)  # |e| has a smaller spread than e
    spec = MetricSpec(errors=[ErrorMetric("y", "a.y", 0.0)], signals=["a.y"])
    m = compute_metrics(["time", "a.y"], np.column_stack([t, y]), spec, step=0.01)
    assert m["std_e_y"] == pytest.approx(y.std())
    assert m["std_abs_e_y"] == pytest.approx(np.abs(y).std())
    assert m["std_abs_e_y"] < 0.5 * m["std_e_y"]
    # a sine of amplitude 1 and 10 periods in 10 s: total variation 4 per period
    assert m["tv_y_per_s"] == pytest.approx(4.0, rel=1e-3)


def test_constant_reference_is_in_si_base_units():
    t = np.linspace(0.0, 1.0, 11)
    y = np.full_like(t, 0.5)
    spec = MetricSpec(errors=[ErrorMetric("y", "a.y", 0.25)], error_unit="deg")
    m = compute_metrics(["time", "a.y"], np.column_stack([t, y]), spec, error_factor=DEG)
    assert m["mean_abs_e_y_deg"] == pytest.approx(0.25 * DEG)
    assert m["std_e_y_deg"] == pytest.approx(0.0, abs=1e-12)


@pytest.mark.parametrize(
    ("pair", "what"),
    [
        (["plant.theta", float("inf")], "finite number"),
        (["plant.theta", True], "finite number"),
        (["plant.theta", "theta_d"], "component.variable"),
        (["plant.theta"], "[signal, reference]"),
        ([0.0, "plant.theta"], "component.variable"),
    ],
)
def test_bad_error_reference_names_the_key(pair, what):
    with pytest.raises(SystemFileError) as exc:
        parse_metrics(Path("sys.toml"), {"errors": {"pitch": pair}})
    assert "sys.toml" in str(exc.value) and "metrics.errors.pitch" in str(exc.value)
    assert what in str(exc.value)


def _whole_array_metrics(t, y, r, f, o, factor, sel, limit, threshold):
    """The figures as whole-array NumPy computes them (the reference of the chunked measure)."""
    signed = ((y * f + o) - (r * f + o)) * factor
    e_all = np.abs(signed)
    outside = np.nonzero(~(e_all <= threshold))[0]
    settled = float(t[outside[-1] + 1]) if len(outside) and outside[-1] + 1 < len(t) else None
    err, v = e_all[sel], y[sel]
    return {
        "settling_time_y_s": settled if len(outside) else float(t[0]),
        "mean_abs_e_y": float(err.mean()),
        "std_abs_e_y": float(err.std()),
        "std_e_y": float(signed[sel].std()),
        "max_abs_e_y": float(err.max()),
        "mean_y": float(v.mean()),
        "std_y": float(v.std()),
        "tv_y_per_s": float(np.abs(np.diff(v)).sum() / (t[sel][-1] - t[sel][0])),
        "saturation_time_y_s": float((np.abs(v) >= limit * (1 - 1e-9)).sum() * 0.01),
        "y_min": float(v.min()),
        "y_max": float(v.max()),
    }


@pytest.mark.parametrize("chunk", [128, 1000, 4099])
def test_a_long_record_is_measured_chunk_by_chunk_with_the_whole_arrays_bits(monkeypatch, chunk):
    """Metrics read a record a chunk of rows at a time (memory constant in run length); NumPy's
    pairwise summation is followed across the chunks, so every figure has the same bits as
    the whole-array computation (compared as the doubles' bytes, not approximately)."""
    from helicosim.harness.engine import metrics

    rng = np.random.default_rng(11)
    n = 23_457
    t = np.arange(n) * 0.01
    y = rng.standard_normal(n) * 10.0 ** rng.integers(-6, 4, n)
    r = rng.standard_normal(n) * 1e-3
    spec = MetricSpec(
        window=(3.0, 200.0),
        errors=[ErrorMetric("y", "a.y", "a.r")],
        settle_threshold=0.5,
        signals=["a.y"],
        limit=2.0,
        ranges=["a.y"],
    )
    to_base = {"a.y": (0.3, 0.1), "a.r": (0.3, 0.1)}
    data = np.column_stack([t, y, r])
    monkeypatch.setattr(metrics, "CHUNK_ROWS", chunk)
    got = compute_metrics(["time", "a.y", "a.r"], data, spec, to_base, error_factor=DEG)
    sel = (t >= 3.0 - 1e-9) & (t <= 200.0 + 1e-9)
    want = _whole_array_metrics(t, y, r, 0.3, 0.1, DEG, sel, 2.0, 0.5)
    assert got["samples"] == int(sel.sum())
    for key, value in want.items():
        assert np.float64(got[key]).tobytes() == np.float64(value).tobytes(), key
    monkeypatch.setattr(metrics, "CHUNK_ROWS", 1 << 30)  # one chunk: the same dict
    assert compute_metrics(["time", "a.y", "a.r"], data, spec, to_base, error_factor=DEG) == got
