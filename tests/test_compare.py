"""Interoperability tier, `helicosim compare`: one scenario through the harness
(Gauss-Seidel and Jacobi), libcosim and fmpy's SSP master; the differences their coupling
semantics explain are labelled, anything else is flagged."""

from __future__ import annotations

import subprocess
import sys

import pytest

from helicosim.harness.exchange.ssp_export import export_ssp
from helicosim.harness.hosts import compare as cmp

pytestmark = pytest.mark.integration

PLOT = ("plant.psi", "plant.eps")


@pytest.fixture(scope="module")
def result(variant_fmus, tmp_path_factory):
    pytest.importorskip("libcosimpy")
    out = tmp_path_factory.mktemp("compare")
    return cmp.compare(
        "tracking_gust", list(cmp.SEMANTICS), stop_time=40.0, out=out, plot=PLOT, ssp_writer=export_ssp
    )


@pytest.mark.slow
def test_harness_jacobi_and_libcosim_agree_to_1e_9(result):
    lib = result["masters"]["libcosim"]
    assert lib["label"].startswith("explained: same semantics as helicosim-jacobi")
    assert max(lib["max_abs_diff_vs_helicosim_jacobi"].values()) <= 1e-9
    # while Gauss-Seidel and Jacobi differ by the one-step delay, by far more than that
    jac = result["masters"]["helicosim-jacobi"]
    assert jac["label"] == "explained: Jacobi's one-step delay"
    assert jac["max_abs_diff_vs_helicosim"]["plant.theta"] > 1e-3


@pytest.mark.slow
def test_fmpy_ssp_is_within_its_stated_semantics(result):
    e = result["masters"]["fmpy-ssp"]
    assert e["label"].startswith("explained:"), e["label"]
    assert max(e["max_abs_diff_vs_its_semantics"].values()) <= 1e-9
    assert max(e["max_abs_diff_vs_helicosim_jacobi"].values()) > 1.0, "its semantics make a different loop"


@pytest.mark.slow
def test_the_comparison_is_written(result):
    from pathlib import Path

    out = Path(result["out"])
    assert (out / "compare.png").stat().st_size > 10_000 and (out / "compare.json").is_file()


def test_a_difference_no_semantics_explain_is_flagged(variant_fmus, tmp_path, monkeypatch):
    pytest.importorskip("libcosimpy")
    real = cmp._child

    def off_by_a_little(master, spec, tmp):
        return real(master, spec, tmp) + 1e-6

    monkeypatch.setattr(cmp, "_child", off_by_a_little)
    r = cmp.compare("tracking_gust", ["helicosim", "helicosim-jacobi", "libcosim"], stop_time=2.0, out=None)
    assert r["masters"]["libcosim"]["label"].startswith("FLAGGED")


def test_fmi3_components_are_noted_not_silently_skipped(variant_fmus, tmp_path):
    proc = subprocess.run(
        [sys.executable, "-m", "helicosim", "compare", "tracking_gust", "--fmus", "fmi3", "--stop-time", "2",
         "--out", str(tmp_path)],
        capture_output=True,
        text=True,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.count("not run: it supports FMI 2.0 components only") == 2


def test_fmpy_ssp_equals_the_engine_under_fmpy_semantics(variant_fmus):
    """fmpy's SSP master against the engine run with its semantics (FMPY_SSP): the same to
    rounding; the harness's Jacobi run differs (connectors at 0, the scenario one step late)."""
    pytest.importorskip("fmpy.ssp")
    r = cmp.compare(
        "tracking_gust",
        ["helicosim", "helicosim-jacobi", "fmpy-ssp"],
        stop_time=1.0,
        out=None,
        ssp_writer=export_ssp,
    )
    e = r["masters"]["fmpy-ssp"]
    assert e["label"].startswith("explained:"), e["label"]
    assert max(e["max_abs_diff_vs_its_semantics"].values()) <= 1e-9
    assert max(e["max_abs_diff_vs_helicosim_jacobi"].values()) > 1e-6


def test_fmpy_ssp_without_an_ssp_writer_is_noted(variant_fmus):
    r = cmp.compare("tracking_gust", ["helicosim", "fmpy-ssp"], stop_time=0.1, out=None)
    assert r["masters"]["fmpy-ssp"]["note"] == "not run: no SSP writer was given to write the system as SSP"


def test_the_figure_shows_the_first_recorded_plot_signal(variant_fmus, tmp_path, monkeypatch):
    assert cmp.plotted(["plant.eps", "plant.psi"], ("no.such", "plant.psi")) == "plant.psi"
    assert cmp.plotted(["plant.eps", "plant.psi"], ()) == "plant.eps"
    labels = []
    real = cmp._figure

    def spy(path, t, columns, runs, plot=()):
        real(path, t, columns, runs, plot)
        labels.append(plot)

    monkeypatch.setattr(cmp, "_figure", spy)
    cmp.compare("tracking_gust", ["helicosim", "helicosim-jacobi"], stop_time=0.1, out=tmp_path, plot=PLOT)
    assert labels == [PLOT] and (tmp_path / "compare.png").stat().st_size > 10_000


@pytest.mark.parametrize(
    "masters,expected",
    [
        ("", "--masters: names no master (known: helicosim,"),
        ("helicosim,helicosim", "--masters: helicosim given twice"),
    ],
)
def test_masters_that_name_nothing_or_one_twice_are_refused(tmp_path, capsys, masters, expected):
    from helicosim.__main__ import main

    assert main(["compare", "tracking_gust", "--masters", masters, "--out", str(tmp_path / "c")]) == 2
    assert expected in capsys.readouterr().err
    assert not (tmp_path / "c").exists()


def test_the_folder_is_checked_before_the_runs_and_only_a_comparisons_files_are_replaced(
    variant_fmus, tmp_path, capsys
):
    from helicosim.__main__ import main

    args = ["compare", "tracking_gust", "--masters", "helicosim,helicosim-jacobi", "--stop-time", "0.1"]
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "notes.txt").write_text("mine")
    afile = tmp_path / "afile"
    afile.write_text("mine")
    (tmp_path / "link").symlink_to(mine)
    for out, expected in [
        (mine, "holds files that are not a comparison's (notes.txt)"),
        (afile, "is an existing file, not a folder"),
        (afile / "x", "is a file, not a folder"),
        (tmp_path / "link", "is a symbolic link"),
    ]:
        assert main([*args, "--out", str(out)]) == 2
        err = capsys.readouterr().err
        assert f"--out {out}: " in err and expected in err and "Traceback" not in err, err
    assert (mine / "notes.txt").read_text() == "mine" and sorted(p.name for p in mine.iterdir()) == [
        "notes.txt"
    ]
    out = tmp_path / "c"
    assert main([*args, "--out", str(out)]) == 0
    first = (out / "compare.json").read_bytes()
    assert main([*args, "--out", str(out)]) == 0  # an earlier comparison is replaced
    assert sorted(p.name for p in out.iterdir()) == ["compare.json", "compare.png"]
    assert (out / "compare.json").read_bytes() == first
