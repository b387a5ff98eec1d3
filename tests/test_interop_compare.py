"""Interoperability tier, `compare` tolerances: per signal, |x - x_ref| <= atol + rtol *
max|x_ref| (defaults 1e-9 and 1e-9, overridable per signal): masters that agree to
rounding pass, an injected 1e-6 offset is flagged on every signal."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from helicosim.errors import HelicosimError
from helicosim.harness.hosts import compare as cmp

pytestmark = pytest.mark.integration

COLS = ["plant.eps", "controller.Vf", "controller.alpha", "plant.zero"]


def _reference(n=2000):
    t = np.linspace(0.0, 20.0, n)
    return np.column_stack([0.5 * np.sin(t), 24.0 * np.cos(3 * t), 100.0 + t, np.zeros(n)])


def test_rounding_differences_pass_and_a_1e_6_offset_is_flagged_on_every_signal():
    ref = _reference()
    rng = np.random.default_rng(1)
    # last-bit noise, and the 1.7e-9 V libcosim leaves on a voltage of several volts
    rounding = ref * (1 + rng.uniform(-4e-16, 4e-16, ref.shape))
    rounding[:, 1] += rng.uniform(-1.7e-9, 1.7e-9, len(ref))
    ok = cmp.agreement(rounding, ref, COLS, cmp.Tolerance())
    assert all(a["within"] for a in ok.values()), ok
    off = cmp.agreement(ref + 1e-6, ref, COLS, cmp.Tolerance())
    assert not any(a["within"] for a in off.values()), off
    # the limits: atol + rtol * peak
    assert ok["controller.Vf"]["tolerance"] == pytest.approx(1e-9 + 1e-9 * 24.0)
    assert ok["plant.zero"]["tolerance"] == pytest.approx(1e-9)


def test_per_signal_tolerances_override_the_defaults():
    ref = _reference()
    data = ref.copy()
    data[:, 2] += 1e-6
    tol = {"controller.alpha": cmp.Tolerance(1e-8, 0.0)}.get
    res = cmp.agreement(data, ref, COLS, lambda c: tol(c) or cmp.Tolerance())
    assert res["controller.alpha"]["within"] and res["controller.alpha"]["tolerance"] == pytest.approx(1.2e-6)
    assert not cmp.agreement(data, ref, COLS, cmp.Tolerance())["controller.alpha"]["within"]


def test_a_nan_where_the_reference_has_a_number_is_not_within():
    ref = _reference(10)
    data = ref.copy()
    data[3, 0] = np.nan
    res = cmp.agreement(data, ref, COLS, cmp.Tolerance())
    assert not res["plant.eps"]["within"] and res["controller.Vf"]["within"]


def test_tolerance_items_parse_and_bad_ones_name_the_item():
    assert cmp.parse_tolerances(["plant.Vf=1e-8,2e-9"]) == {"plant.Vf": cmp.Tolerance(1e-8, 2e-9)}
    for bad in ["plant.Vf", "plant.Vf=1e-8", "plant.Vf=a,b", "=1,1", "plant.Vf=-1,0", "plant.Vf=nan,0"]:
        with pytest.raises(HelicosimError, match="--tolerance"):
            cmp.parse_tolerances([bad])


def test_compare_flags_an_injected_offset_on_every_signal_and_passes_libcosim(variant_fmus, monkeypatch):
    pytest.importorskip("libcosimpy")
    masters = ["helicosim", "helicosim-jacobi", "libcosim"]
    clean = cmp.compare("tracking_gust", masters, stop_time=2.0, out=None)
    lib = clean["masters"]["libcosim"]
    assert lib["label"].startswith("explained: same semantics") and lib["beyond_tolerance"] == []
    assert clean["tolerances"]["plant.eps"] == {"rtol": 1e-9, "atol": 1e-9}
    real = cmp._child
    monkeypatch.setattr(cmp, "_child", lambda master, spec, tmp: real(master, spec, tmp) + 1e-6)
    r = cmp.compare("tracking_gust", masters, stop_time=2.0, out=None)
    e = r["masters"]["libcosim"]
    assert e["label"].startswith("FLAGGED: differs from helicosim-jacobi beyond tolerance in")
    assert e["beyond_tolerance"] == r["columns"], "every signal is flagged"
    # a tolerance wider than the offset on every signal passes it
    wide = cmp.compare("tracking_gust", masters, stop_time=2.0, out=None, rtol=0.0, atol=2e-6)
    assert wide["masters"]["libcosim"]["beyond_tolerance"] == []


def test_compare_cli_rejects_a_tolerance_for_an_unknown_signal(variant_fmus, tmp_path):
    proc = subprocess.run(
        [sys.executable, "-m", "helicosim", "compare", "tracking_gust", "--masters", "helicosim",
         "--stop-time", "1", "--tolerance", "plant.nothing=1e-9,1e-9", "--out", str(tmp_path)],
        capture_output=True,
        text=True,
    )  # fmt: skip
    assert proc.returncode == 2, proc.stderr
    assert "--tolerance: no recorded signal plant.nothing" in proc.stderr


@pytest.mark.slow
def test_the_readme_compare_example_exits_0(variant_fmus, tmp_path):
    pytest.importorskip("libcosimpy")
    proc = subprocess.run(
        [sys.executable, "-m", "helicosim", "compare", "tracking_gust",
         "--masters", "helicosim,helicosim-jacobi,libcosim,fmpy-ssp", "--out", str(tmp_path)],
        capture_output=True,
        text=True,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-2000:]
    assert "FLAGGED" not in proc.stdout


def test_a_master_named_in_masters_that_cannot_run_fails_the_command(variant_fmus, tmp_path):
    """On FMI 3.0 FMUs libcosim and fmpy's SSP master do not run: named in --masters, that
    fails the command (exit 1, saying which); from the default list they are skipped with
    the reason."""

    def compare(*masters: str) -> subprocess.CompletedProcess:
        return subprocess.run(
            [sys.executable, "-m", "helicosim", "compare", "tracking_gust", "--fmus", "fmi3", *masters,
             "--stop-time", "1", "--out", str(tmp_path / "o")],
            capture_output=True,
            text=True,
        )  # fmt: skip

    named = compare("--masters", "helicosim,libcosim,fmpy-ssp")
    assert named.returncode == 1, named.stderr
    assert "compare: not run: libcosim, fmpy-ssp (see above)" in named.stderr
    assert "not run: it supports FMI 2.0 components only" in named.stdout
    default = compare()
    assert default.returncode == 0, default.stderr
    assert "not run: it supports FMI 2.0 components only" in default.stdout


def test_libcosim_gets_the_scenario_through_the_systems_linear_transformations(variant_fmus, tmp_path):
    """An SSP's scenario connection with a factor and an offset: the harness applies them,
    and so do the values libcosim's manipulator sets (it was flagged for the raw rows), while
    fmpy's SSP master, which applies none, is still explained by its semantics."""
    pytest.importorskip("libcosimpy")
    import zipfile

    from helicosim.harness.exchange.ssp_export import export_ssp
    from helicosim.paths import default_system

    ssp = export_ssp(default_system(), tmp_path / "loop.ssp")
    scaled = tmp_path / "scaled.ssp"
    plain = '<ssd:Connection startConnector="eps_ref" endElement="controller" endConnector="eps_ref" />'
    with zipfile.ZipFile(ssp) as src, zipfile.ZipFile(scaled, "w") as dst:
        for item in src.infolist():
            data = src.read(item)
            if item.filename == "SystemStructure.ssd":
                text = data.decode()
                assert plain in text
                with_lt = plain.replace(
                    " />", '><ssc:LinearTransformation factor="0.5" offset="0.1" /></ssd:Connection>'
                )
                data = text.replace(plain, with_lt).encode()
            dst.writestr(item, data)
    r = cmp.compare("tracking_gust", ["helicosim", "helicosim-jacobi", "libcosim", "fmpy-ssp"], system=scaled,
                    stop_time=2.0, out=None, ssp_writer=export_ssp)  # fmt: skip
    assert r["masters"]["libcosim"]["label"].startswith("explained: same semantics"), r["masters"]["libcosim"]
    assert r["masters"]["fmpy-ssp"]["label"].startswith("explained:"), r["masters"]["fmpy-ssp"]
