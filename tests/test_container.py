"""Interoperability tier, the closed loop as one container FMU (fmpy's container): it
validates, runs with fmpy's simulate_fmu from a shipped scenario, needs no Python inside,
and matches the harness's Jacobi coupling (its semantics), not Gauss-Seidel."""

from __future__ import annotations

import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu
from fmpy.util import read_csv
from fmpy.validation import validate_fmu

from conftest import ROOT
from helicosim import harness
from helicosim.harness.container import export_fmu
from helicosim.scenarios import library

ANGLES = ["plant.eps", "plant.theta", "plant.psi"]
VOLTS = ["controller.Vf", "controller.Vb"]


@pytest.fixture(scope="module")
def container(variant_fmus, tmp_path_factory) -> Path:
    return export_fmu(
        ROOT / "systems" / "closed_loop.toml",
        tmp_path_factory.mktemp("c") / "HeliClosedLoop.fmu",
        params="paper",
    )


def _harness(tmp: Path, coupling: str, controller: str, stop: float):
    s = tmp / f"{coupling}.toml"
    s.write_text(f'extends = "{ROOT / "systems" / "closed_loop_fmi3.toml"}"\ncoupling = "{coupling}"\n')
    return harness.run(
        "tracking_gust", system=s, controller=controller, params="paper", stop_time=stop, window=(0, stop)
    )


def test_the_container_validates_and_holds_the_native_fmi3_fmus(container):
    assert validate_fmu(str(container)) == []
    md = read_model_description(str(container))
    assert md.fmiVersion == "3.0" and float(md.coSimulation.fixedInternalStepSize) == 0.01
    names = zipfile.ZipFile(container).namelist()
    assert "Container.zip" not in names
    assert "resources/Heli3Dof/binaries/x86_64-linux/Heli3Dof.so" in names
    assert not any(n.endswith("_pythonfmu.so") for n in names), "no Python inside"
    kinds = {v.name: v.causality for v in md.modelVariables}
    assert kinds["time"] == "independent" and kinds["eps_ref"] == "input" and kinds["F_psi"] == "input"
    assert kinds["plant.eps"] == kinds["controller.alpha_psi"] == "output"
    assert kinds["controller.mode"] == kinds["plant.K_F"] == "parameter"


@pytest.mark.parametrize("controller, mode", [("astw", 1), ("pid", 2)])
def test_fmpy_runs_it_from_a_shipped_scenario_as_the_harness_runs_jacobi(
    container, tmp_path, controller, mode
):
    stop = 60.0
    scen = read_csv(str(library.path("tracking_gust")))
    res = simulate_fmu(
        str(container),
        stop_time=stop,
        output_interval=0.01,
        input=scen,
        output=ANGLES + VOLTS,
        start_values={"controller.mode": mode},
    )
    jacobi = _harness(tmp_path, "jacobi", controller, stop).df
    gauss = _harness(tmp_path, "gauss-seidel", controller, stop).df
    assert len(res) == len(jacobi) == 6001
    for c in ANGLES:
        assert np.max(np.abs(res[c] - jacobi[c].to_numpy())) <= 1e-9, c
    for c in VOLTS:  # the controller's sqrt(|sigma|) amplifies last-bit input differences
        assert np.max(np.abs(res[c] - jacobi[c].to_numpy())) <= 1e-8, c
    # and it is not the Gauss-Seidel loop: the one-step delay shows, far above the above
    off_j = max(np.max(np.abs(res[c] - jacobi[c].to_numpy())) for c in ANGLES)
    off_gs = max(np.max(np.abs(res[c] - gauss[c].to_numpy())) for c in ANGLES)
    assert off_gs > 1e-6 and off_gs > 1000 * off_j
