"""Interoperability tier, the closed loop as one container FMU (fmpy's container): it
validates, runs with fmpy's simulate_fmu from a shipped scenario, needs no Python inside,
and matches the harness's Jacobi coupling (its semantics), not Gauss-Seidel.

fmpy's container copies every connection once in Initialization Mode, before
exitInitializationMode, and then after each step. The FMUs' outputs read there are the
initial ones (the plant's quantized encoder reading on `rig`, the controller's first
command), so the controller starts from the measurement the harness gives it; the plant's
motors start at rest whatever its inputs at initialization, so a motor lag (tau_m > 0,
`rig` and `calibrated`) starts alike in both."""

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
from helicosim.harness.exchange.container import export_fmu
from helicosim.scenarios import library

pytestmark = pytest.mark.integration

ANGLES = ["plant.eps", "plant.theta", "plant.psi"]
VOLTS = ["controller.Vf", "controller.Vb"]


def _export(tmp_path_factory, params: str) -> Path:
    return export_fmu(
        ROOT / "systems" / "closed_loop.toml",
        tmp_path_factory.mktemp("c") / "HeliClosedLoop.fmu",
        params=params,
    )


@pytest.fixture(scope="module")
def container(variant_fmus, tmp_path_factory) -> Path:
    return _export(tmp_path_factory, "paper")


@pytest.fixture(scope="module")
def rig_container(variant_fmus, tmp_path_factory) -> Path:
    return _export(tmp_path_factory, "rig")


def _harness(tmp: Path, coupling: str, controller: str, stop: float, params="paper", set_values=None):
    s = tmp / f"{coupling}.toml"
    s.write_text(f'extends = "{ROOT / "systems" / "closed_loop_fmi3.toml"}"\ncoupling = "{coupling}"\n')
    return harness.run(
        "tracking_gust",
        system=s,
        choices={"controller": controller},
        params=params,
        stop_time=stop,
        window=(0, stop),
        set_values=set_values,
    )


def _container_run(fmu: Path, stop: float, start_values: dict):
    scen = read_csv(str(library.path("tracking_gust")))
    return simulate_fmu(
        str(fmu),
        stop_time=stop,
        output_interval=0.01,
        input=scen,
        output=ANGLES + VOLTS,
        start_values=start_values,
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
    res = _container_run(container, stop, {"controller.mode": mode})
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


@pytest.mark.parametrize("controller, mode", [("astw", 1), ("pid", 2)])
def test_on_rig_the_container_matches_jacobi_where_the_motors_have_no_lag(
    rig_container, tmp_path, controller, mode
):
    """On `rig` (encoder quantization, friction, thrust ratio, pendulum offset) the container's
    controller starts from the plant's quantized reading (-0.480136 rad) as the harness's
    does: with the motor lag off the two agree to the last bit of the angles' tolerance."""
    stop = 60.0
    res = _container_run(rig_container, stop, {"controller.mode": mode, "plant.tau_m": 0.0})
    jacobi = _harness(tmp_path, "jacobi", controller, stop, "rig", ["plant.tau_m=0"]).df
    assert len(res) == len(jacobi) == 6001
    for c in ANGLES:
        assert np.max(np.abs(res[c] - jacobi[c].to_numpy())) <= 1e-9, c
    for c in VOLTS:
        assert np.max(np.abs(res[c] - jacobi[c].to_numpy())) <= 1e-8, c


def test_on_rig_with_its_motor_lag_the_container_matches_jacobi(rig_container, tmp_path):
    stop = 30.0
    res = _container_run(rig_container, stop, {})
    jacobi = _harness(tmp_path, "jacobi", "astw", stop, "rig").df
    for c in ANGLES:
        assert np.max(np.abs(res[c] - jacobi[c].to_numpy())) <= 1e-9, c
    assert np.max(np.abs(jacobi["controller.Vf"].to_numpy())) > 1.0, "the motors are driven"


def test_start_values_of_inputs_are_the_containers_as_the_systems(variant_fmus, tmp_path):
    """An input a scenario column drives starts the container's input of that column at the
    system's start value (what it holds where the scenario leaves the column out), and an
    input nothing drives is a container input started at its start value: fmpy runs the
    container as the harness runs the system."""
    system = tmp_path / "s.toml"
    system.write_text(
        f'extends = "{ROOT / "systems" / "closed_loop_fmi3.toml"}"\ncoupling = "jacobi"\n'
        "[components.plant]\n"
        f'fmu = "{variant_fmus["fmi3"]["plant"]}"\n'
        "start = { F_eps = 0.05 }\n"
    )
    fmu = export_fmu(system, tmp_path / "c.fmu", params="paper")
    starts = {v.name: v.start for v in read_model_description(str(fmu)).modelVariables}
    assert starts["F_eps"] == "0.05" and starts["F_theta"] == "0.0"
    scen = tmp_path / "refs.csv"
    scen.write_text("time,eps_ref,psi_ref\n0,-0.48,0\n10,0,0\n")  # no F_eps column: it holds 0.05
    stop = 5.0
    ours = harness.run(scen, system=system, params="paper", stop_time=stop, window=(0, stop)).df
    rows = read_csv(str(scen))
    theirs = simulate_fmu(str(fmu), stop_time=stop, output_interval=0.01, input=rows, output=ANGLES)
    assert len(theirs) == len(ours) == 501
    for c in ANGLES:
        assert np.max(np.abs(theirs[c] - ours[c].to_numpy())) <= 1e-9, c
    # F_eps driven by nothing: the container's input plant.F_eps, started at the system's 0.05
    text = (ROOT / "systems" / "closed_loop.toml").read_text().replace('F_eps = ["plant.F_eps"]\n', "")
    text = text.replace('"params/', f'"{ROOT / "systems" / "params"}/').replace("${fmus}/", "${fmus}/fmi3/")
    text = text.replace('"F_eps", ', "").replace('coupling = "gauss-seidel"', 'coupling = "jacobi"')
    text = text.replace("[components.plant]\n", "[components.plant]\nstart = { F_eps = 0.05 }\n", 1)
    undriven = tmp_path / "undriven.toml"
    undriven.write_text(text)
    fmu = export_fmu(undriven, tmp_path / "u.fmu", params="paper")
    variables = {v.name: v for v in read_model_description(str(fmu)).modelVariables}
    assert "F_eps" not in variables
    assert (variables["plant.F_eps"].causality, variables["plant.F_eps"].start) == ("input", "0.05")
    ours = harness.run(scen, system=undriven, params="paper", stop_time=stop, window=(0, stop)).df
    theirs = simulate_fmu(str(fmu), stop_time=stop, output_interval=0.01, input=rows, output=ANGLES)
    for c in ANGLES:
        assert np.max(np.abs(theirs[c] - ours[c].to_numpy())) <= 1e-9, c
