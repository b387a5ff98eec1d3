"""Harness tier, SSP: export validates against the SSP schemas and reads back in fmpy; TOML
-> SSP -> run gives the TOML's results bit for bit (also with a degree-unit plant and its
conversions); a hand-written SSP in another tool's style runs like the equivalent TOML;
what the harness cannot honour is reported."""

from __future__ import annotations

import html
import json
import math
import os
import re
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy.ssp.ssd import read_ssd
from test_harness import SWAP
from waiting import finish, popen

from conftest import ROOT
from helicosim import harness
from helicosim.errors import SystemFileError
from helicosim.harness.exchange.ssp_export import export_ssp
from helicosim.harness.system.load import load_system

pytestmark = pytest.mark.integration

SYSTEM = ROOT / "systems" / "closed_loop.toml"


def _csv(tmp: Path, t_end=20.0, gust=True) -> Path:
    p = tmp / "s.csv"
    if gust:
        p.write_text(f"time,eps_ref,psi_ref,F_psi\n0,0,0,0\n10,0.05,0.1,0\n{t_end},0.05,0.1,0.02\n")
    else:
        p.write_text(f"time,eps_ref,psi_ref\n0,0,0\n10,0.05,0.1\n{t_end},0.05,0.1\n")
    return p


def test_export_validates_and_fmpy_reads_back_the_connections_and_units(fmus, tmp_path):
    ssp = export_ssp(SYSTEM, tmp_path / "loop.ssp")
    ssd = read_ssd(str(ssp), validate=True)
    rep = harness.check_system(SYSTEM)
    got = {(c.startElement, c.startConnector, c.endElement, c.endConnector) for c in ssd.system.connections}
    want = {(ln.src, ln.src_var, ln.dst, ln.dst_var) for ln in rep.plan.links}
    want |= {(None, col, ln.dst, ln.dst_var) for col, lks in rep.plan.scenario_links.items() for ln in lks}
    assert got == want
    units = {u.name for u in ssd.units}
    assert {"rad", "rad/s", "V", "N.m"} <= units
    names = zipfile.ZipFile(ssp).namelist()
    assert {
        "resources/Heli3Dof.fmu",
        "resources/Heli3DofController.fmu",
        "resources/paper.ssv",
        "resources/rig.ssv",
    } <= set(names)
    plant = next(e for e in ssd.system.elements if e.name == "plant")
    kinds = {c.name: c.kind for c in plant.connectors}
    assert kinds["Vf"] == "input" and kinds["eps"] == "output" and kinds["K_F"] == "parameter"


@pytest.mark.parametrize("controller, params", [("astw", "rig"), ("pid", "paper")])
def test_toml_to_ssp_to_run_gives_the_same_results_bit_for_bit(fmus, tmp_path, controller, params):
    ssp = export_ssp(SYSTEM, tmp_path / "loop.ssp", params=params)
    csv = _csv(tmp_path)
    a = harness.run(
        csv,
        system=SYSTEM,
        choices={"controller": controller},
        params=params,
        window=(10, 20),
        out=tmp_path / "toml",
    )
    b = harness.run(
        csv, system=ssp, choices={"controller": controller}, window=(10, 20), out=tmp_path / "ssp"
    )
    assert a.ok and b.ok
    assert (tmp_path / "toml" / "results.csv").read_bytes() == (tmp_path / "ssp" / "results.csv").read_bytes()
    assert a.metrics == b.metrics


def _swap_system(tmp: Path, fmus, heli_deg_fmu) -> Path:
    """The degree-unit plant in the loop (the harness tier's swap system)."""
    p = tmp / "swap.toml"
    p.write_text(SWAP.replace("@FMUS@", str(fmus["controller"].parent)).replace("@PLANT@", str(heli_deg_fmu)))
    return p


def test_a_degree_unit_plant_round_trips_with_its_conversions(fmus, heli_deg_fmu, tmp_path):
    toml = _swap_system(tmp_path, fmus, heli_deg_fmu)
    ssp = export_ssp(toml, tmp_path / "swap.ssp")
    text = zipfile.ZipFile(ssp).read("SystemStructure.ssd").decode()
    assert text.count("LinearTransformation") == 3, "deg -> rad on the three angle connections"
    assert f'factor="{math.pi / 180!r}"' in text
    csv = _csv(tmp_path, gust=False)
    a = harness.run(csv, system=toml, window=(10, 20))
    b = harness.run(csv, system=ssp, window=(10, 20))
    assert np.array_equal(a.data, b.data) and a.columns == b.columns


HAND = """<?xml version="1.0" encoding="UTF-8"?>
<ssd:SystemStructureDescription xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon"
    xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription"
    xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues"
    xmlns:oms="https://raw.githubusercontent.com/OpenModelica/OMSimulator/master/schema/oms.xsd"
    name="handmade" version="1.0">
  <ssd:System name="root">
    <ssd:Connectors>
      <ssd:Connector name="eps_ref" kind="input"><ssc:Real/></ssd:Connector>
      <ssd:Connector name="psi_ref" kind="input"><ssc:Real/></ssd:Connector>
      <ssd:Connector name="travel" kind="output"><ssc:Real unit="deg"/></ssd:Connector>
    </ssd:Connectors>
    <ssd:ParameterBindings>
      <ssd:ParameterBinding source="resources/pid.ssv"/>
    </ssd:ParameterBindings>
    <ssd:Elements>
      <ssd:Component name="controller" source="resources/Heli3DofController.fmu">
        <ssd:Connectors>
          <ssd:Connector name="eps_meas" kind="input"><ssc:Real unit="rad"/></ssd:Connector>
          <ssd:Connector name="Vf" kind="output"><ssc:Real unit="V"/></ssd:Connector>
        </ssd:Connectors>
      </ssd:Component>
      <ssd:Component name="plant" source="resources/HeliDeg.fmu">
        <ssd:Connectors>
          <ssd:Connector name="elev_deg" kind="output"><ssc:Real unit="deg"/></ssd:Connector>
        </ssd:Connectors>
        <ssd:ParameterBindings>
          <ssd:ParameterBinding>
            <ssd:ParameterValues>
              <ssv:ParameterSet version="1.0" name="initial">
                <ssv:Parameters>
                  <ssv:Parameter name="start_elev_deg"><ssv:Real value="-27.5" unit="deg"/></ssv:Parameter>
                </ssv:Parameters>
              </ssv:ParameterSet>
            </ssd:ParameterValues>
          </ssd:ParameterBinding>
        </ssd:ParameterBindings>
      </ssd:Component>
    </ssd:Elements>
    <ssd:Connections>
      <ssd:Connection startConnector="eps_ref" endElement="controller" endConnector="eps_ref"/>
      <ssd:Connection startConnector="psi_ref" endElement="controller" endConnector="psi_ref"/>
      <ssd:Connection startElement="plant" startConnector="elev_deg" endElement="controller" endConnector="eps_meas">
        <ssc:LinearTransformation factor="0.017453292519943295" offset="0"/>
      </ssd:Connection>
      <ssd:Connection startElement="plant" startConnector="pitch_deg" endElement="controller" endConnector="theta_meas">
        <ssc:LinearTransformation factor="0.017453292519943295"/>
      </ssd:Connection>
      <ssd:Connection startElement="plant" startConnector="travel_deg" endElement="controller" endConnector="psi_meas"/>
      <ssd:Connection startElement="controller" startConnector="Vf" endElement="plant" endConnector="u_front"/>
      <ssd:Connection startElement="controller" startConnector="Vb" endElement="plant" endConnector="u_back"/>
      <ssd:Connection startElement="plant" startConnector="travel_deg" endConnector="travel"/>
    </ssd:Connections>
  </ssd:System>
  <ssd:DefaultExperiment startTime="0" stopTime="20"/>
  <ssd:Annotations>
    <ssc:Annotation type="org.openmodelica">
      <oms:Annotations><oms:SimulationInformation><oms:@MASTER@ description="ma" stepSize="0.01"/></oms:SimulationInformation></oms:Annotations>
    </ssc:Annotation>
  </ssd:Annotations>
</ssd:SystemStructureDescription>
"""

PID_SSV = """<?xml version="1.0" encoding="UTF-8"?>
<ssv:ParameterSet xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues" version="1.0" name="pid">
  <ssv:Parameters>
    <ssv:Parameter name="controller.mode"><ssv:Integer value="2"/></ssv:Parameter>
    <ssv:Parameter name="controller.omega_psi"><ssv:Real value="0.7" unit="rad/s"/></ssv:Parameter>
  </ssv:Parameters>
</ssv:ParameterSet>
"""


def _hand_ssp(tmp: Path, fmus, heli_deg_fmu, master="FixedStepMaster") -> Path:
    p = tmp / f"hand_{master}.ssp"
    with zipfile.ZipFile(p, "w") as z:
        z.writestr("SystemStructure.ssd", HAND.replace("@MASTER@", master))
        z.write(fmus["controller"], "resources/Heli3DofController.fmu")
        z.write(heli_deg_fmu, "resources/HeliDeg.fmu")
        z.writestr("resources/pid.ssv", PID_SSV)
    return p


def test_a_hand_written_ssp_in_another_tools_style_runs_like_the_equivalent_toml(
    fmus, heli_deg_fmu, tmp_path
):
    """Explicit linear transformations, one connection converted by its units (travel_deg),
    an inline binding on a component, an .ssv bound to the system, an OMSimulator-style
    fixed-step master, a connection to a system output; no helicosim annotation."""
    ssp = _hand_ssp(tmp_path, fmus, heli_deg_fmu)
    read_ssd(str(ssp), validate=True)
    toml = _swap_system(tmp_path, fmus, heli_deg_fmu)
    rep = harness.check_system(ssp)
    assert rep.ok, rep.text()
    csv = tmp_path / "s.csv"
    csv.write_text("time,eps_ref,psi_ref\n0,0,0\n10,0.05,0.1\n20,0.05,0.1\n")
    a = harness.run(
        csv,
        system=toml,
        set_values={("controller", "mode"): 2, ("controller", "omega_psi"): 0.7},
        window=(10, 20),
    )
    b = harness.run(csv, system=ssp, window=(10, 20))
    assert a.ok and b.ok and a.columns == b.columns
    assert np.array_equal(a.data, b.data)
    assert b.manifest["step"] == 0.01 and b.manifest["start_values"]["controller.mode"] == 2


def test_what_the_harness_cannot_honour_is_reported_not_ignored(fmus, heli_deg_fmu, tmp_path):
    ssp = _hand_ssp(tmp_path, fmus, heli_deg_fmu, master="VariableStepMaster")
    rep = harness.check_system(ssp)
    assert not rep.ok and any("variable-step master is not supported" in p for p in rep.problems)
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "helicosim",
            "run",
            str(_csv(tmp_path)),
            "--system",
            str(ssp),
            "--window",
            "10",
            "20",
        ],
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 2 and "variable-step master" in proc.stderr and "Traceback" not in proc.stderr


def test_export_ssp_command_line(fmus, tmp_path):
    out = tmp_path / "n.ssp"
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "helicosim",
            "export-ssp",
            "--fmus",
            "native",
            "--params",
            "rig",
            "--out",
            str(out),
        ],
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 0, proc.stderr
    ssd = zipfile.ZipFile(out).read("SystemStructure.ssd").decode()
    assert 'source="resources/rig.ssv"' in ssd
    bad = subprocess.run(
        [sys.executable, "-m", "helicosim", "export-ssp", "--params", "nope", "--out", str(out), "--force"],
        capture_output=True,
        text=True,
    )
    assert bad.returncode == 2 and "not a parameter set" in bad.stderr
    assert zipfile.ZipFile(out).read("SystemStructure.ssd").decode() == ssd, "the archive is untouched"


def test_a_choice_key_that_is_not_component_variable_is_named(fmus, tmp_path):
    ssp = export_ssp(SYSTEM, tmp_path / "loop.ssp")
    bad = tmp_path / "bad.ssp"
    with zipfile.ZipFile(ssp) as src, zipfile.ZipFile(bad, "w") as dst:
        for item in src.infolist():
            data = src.read(item)
            if item.filename == "SystemStructure.ssd":
                text = data.decode()
                assert '"astw": {"controller.mode": 1}' in text
                data = text.replace('"astw": {"controller.mode": 1}', '"astw": {"mode": 1}').encode()
            dst.writestr(item, data)
    with pytest.raises(
        SystemFileError, match=r"choices\.controller\.astw: 'mode' is not component\.variable"
    ):
        load_system(bad)


def test_processes_that_open_one_new_ssp_at_once_all_read_it(fmus, tmp_path):
    """Each extraction into the cache goes through a folder of its own, then one rename."""
    ssp = export_ssp(SYSTEM, tmp_path / "loop.ssp")
    code = "import sys; from helicosim.harness.system.load import load_system; load_system(sys.argv[1])"
    env = {**os.environ, "HELICOSIM_CACHE_DIR": str(tmp_path / "cache")}
    procs = [
        popen([sys.executable, "-c", code, str(ssp)], env=env, stderr=subprocess.PIPE, text=True)
        for _ in range(6)
    ]
    errors = [finish(p)[1] for p in procs]
    assert [p.returncode for p in procs] == [0] * 6, errors
    folders = sorted(p.name for p in (tmp_path / "cache" / "ssp").iterdir())
    assert len(folders) == 1 and not folders[0].startswith("."), folders  # no half-extracted leftovers


def _edited_ssp(source: Path, target: Path, drop: str = "", replace: tuple[str, bytes] | None = None) -> Path:
    with zipfile.ZipFile(source) as src, zipfile.ZipFile(target, "w") as dst:
        for item in src.infolist():
            if item.filename == drop:
                continue
            data = replace[1] if replace and item.filename == replace[0] else src.read(item)
            dst.writestr(item, data)
    return target


def test_what_is_wrong_inside_an_ssp_is_named_inside_it(variant_fmus, tmp_path, capsys):
    from helicosim.app import main

    ssp = tmp_path / "sys.ssp"
    assert main(["export-ssp", "--fmus", "native", "--out", str(ssp)]) == 0
    no_fmu = _edited_ssp(ssp, tmp_path / "no_fmu.ssp", drop="resources/Heli3Dof.fmu")
    assert main(["check", str(no_fmu)]) == 2
    assert f"{no_fmu}: component 'plant': source 'resources/Heli3Dof.fmu' is not a file in the SSP" in (
        capsys.readouterr().err
    )
    bad_ssv = _edited_ssp(ssp, tmp_path / "bad_ssv.ssp", replace=("resources/rig.ssv", b"<not xml"))
    assert (
        main(["run", "tracking_gust", "--system", str(bad_ssv), "--params", "rig", "--stop-time", "1"]) == 2
    )
    err = capsys.readouterr().err
    assert f"{bad_ssv}: resources/rig.ssv: not a readable SSP parameter set" in err, err
    assert ".cache" not in err and "Traceback" not in err, err
    corrupt = _edited_ssp(ssp, tmp_path / "corrupt.ssp", replace=("resources/Heli3Dof.fmu", b"not a zip"))
    assert (
        main(["run", "tracking_gust", "--system", str(corrupt), "--stop-time", "1", "--window", "0", "1"])
        == 2
    )
    err = capsys.readouterr().err
    assert f"contract problem(s) in {corrupt}:" in err, err
    assert f"cannot read the model description of {corrupt}: resources/Heli3Dof.fmu" in err, err
    assert ".cache" not in err, err


def _ssd_edited(ssp: Path, target: Path, edit) -> Path:
    with zipfile.ZipFile(ssp) as src:
        text = src.read("SystemStructure.ssd").decode()
    return _edited_ssp(ssp, target, replace=("SystemStructure.ssd", edit(text).encode()))


def _annotation_edited(key: str, value):
    """An edit of the SSD that sets (or, with ``value`` None, removes) ``key`` of the
    helicosim annotation's JSON."""

    def edit(text: str) -> str:
        start = text.index("<helicosim:System")
        begin = text.index(">", start) + 1
        end = text.index("</helicosim:System>", begin)
        info = json.loads(html.unescape(text[begin:end]))
        info[key] = value
        return text[:begin] + html.escape(json.dumps(info), quote=False) + text[end:]

    return edit


@pytest.mark.parametrize(
    "edit, expected",
    [
        (_annotation_edited("coupling", "Jacobi"), "coupling = 'Jacobi': expected 'gauss-seidel' or 'jacobi'"),
        (_annotation_edited("step", True), "step = True: expected a number, got a boolean"),
        (_annotation_edited("step", "0.01"), "step = '0.01': expected a number, got a string"),
        (_annotation_edited("start_time", "abc"), "start_time = 'abc': expected a number, got a string"),
        (_annotation_edited("order", 5), "order = 5: expected an array, got an integer"),
        (_annotation_edited("optional_columns", "F_eps"), "optional_columns = 'F_eps': expected an array"),
        (_annotation_edited("parameter_sets", ["rig"]), "parameter_sets = ['rig']: expected a table, got an array"),
        (_annotation_edited("choices", {"controller": {"pid": 2}}), "choices.controller.pid = 2: expected a table"),
        (_annotation_edited("stepx", 0.01), "unknown key(s) stepx"),
        (_annotation_edited("default_parameter_set", "rigg"), "default_parameter_set = 'rigg': not one of its"),
        (lambda t: t.replace('name="plant"', "", 1), "element 2 of the system (Component) has no name"),
        (lambda t: t.replace('name="controller"', 'name="plant"', 1), "two elements of the system are named 'plant'"),
        (
            lambda t: t.replace("<ssd:System ", '<ssd:DefaultExperiment startTime="abc"/><ssd:System ', 1),
            "DefaultExperiment startTime = 'abc': expected a finite number of seconds",
        ),
    ],
    ids=["coupling", "step-bool", "step-str", "start-str", "order", "optional", "psets", "choices", "unknown",
         "default", "noname", "duplicate", "default-experiment"],
)  # fmt: skip
def test_an_ssp_description_of_the_wrong_shape_is_refused_naming_the_key(
    variant_fmus, tmp_path, capsys, edit, expected
):
    from helicosim.app import main

    ssp = tmp_path / "sys.ssp"
    assert main(["export-ssp", "--fmus", "native", "--out", str(ssp)]) == 0
    bad = _ssd_edited(ssp, tmp_path / "bad.ssp", edit)
    assert main(["check", str(bad)]) == 2
    err = capsys.readouterr().err
    assert f"{bad}: " in err and expected in err and "Traceback" not in err, err


def test_a_fixed_step_master_step_that_is_not_a_number_is_refused(variant_fmus, tmp_path, capsys):
    from helicosim.app import main

    ssp = tmp_path / "sys.ssp"
    assert main(["export-ssp", "--fmus", "native", "--out", str(ssp)]) == 0

    def edit(text: str) -> str:
        text = re.sub(r'stepSize="[^"]*"', 'stepSize="abc"', text)
        return _annotation_edited("step", None)(text)  # null: the master's step counts

    bad = _ssd_edited(ssp, tmp_path / "bad.ssp", edit)
    assert main(["check", str(bad)]) == 2
    assert "FixedStepMaster stepSize = 'abc': expected a finite number of seconds" in capsys.readouterr().err


@pytest.mark.parametrize(
    "old, new, expected",
    [
        ('<ssv:Integer value="4096"', '<ssv:Integer value="4_096"', "'4_096' is not a valid Integer (a whole number)"),
        ('<ssv:Real value="', '<ssv:Real value="NaN" x="', "'NaN' is not a valid Real (a finite decimal number)"),
        ("</ssv:Parameters>", '<ssv:Parameter name="plant.r_eps"><ssv:Real value="1"/></ssv:Parameter></ssv:Parameters>',
         "parameter plant.r_eps: given twice"),
        ("ssv:ParameterSet", "ssv:ParameterSetX", "not an SSP parameter set (its root is ParameterSetX"),
    ],
    ids=["underscore", "nan", "twice", "root"],
)  # fmt: skip
def test_a_parameter_value_the_ssv_schema_refuses_is_refused_naming_the_member(
    variant_fmus, tmp_path, capsys, old, new, expected
):
    from helicosim.app import main

    ssp = tmp_path / "sys.ssp"
    assert main(["export-ssp", "--fmus", "native", "--params", "rig", "--out", str(ssp)]) == 0
    with zipfile.ZipFile(ssp) as z:
        text = z.read("resources/rig.ssv").decode()
    assert old in text, text[:600]
    edited = text.replace(old, new, -1 if "ParameterSet" in old else 1)  # the root: its start and end tags
    bad = _edited_ssp(ssp, tmp_path / "bad.ssp", replace=("resources/rig.ssv", edited.encode()))
    assert main(["check", str(bad)]) == 2
    out = capsys.readouterr().out
    assert f"{bad}: resources/rig.ssv: " in out and expected in out, out


def test_an_ssp_exported_again_keeps_its_metrics(variant_fmus, tmp_path):
    from helicosim.app import main

    first, again = tmp_path / "a.ssp", tmp_path / "b.ssp"
    assert main(["export-ssp", "--fmus", "native", "--out", str(first)]) == 0
    assert main(["export-ssp", str(first), "--out", str(again)]) == 0
    assert load_system(again).metrics == load_system(first).metrics
    runs = [harness.run("tracking_gust", system=s, stop_time=5.0, window=(0.0, 5.0)) for s in (first, again)]
    assert len(runs[0].metrics) > 10 and runs[1].metrics == runs[0].metrics


def test_an_ssp_that_would_unpack_to_far_more_than_its_size_is_refused_before_unpacking(
    variant_fmus, tmp_path, monkeypatch, capsys
):
    from helicosim.app import main

    monkeypatch.setenv("HELICOSIM_CACHE_DIR", str(tmp_path / "cache"))
    ssp = tmp_path / "sys.ssp"
    assert main(["export-ssp", "--fmus", "native", "--out", str(ssp)]) == 0
    with zipfile.ZipFile(ssp, "a", compression=zipfile.ZIP_DEFLATED) as z:
        z.writestr("resources/zeros.bin", bytes(128 << 20))  # 128 MiB of zeros: about 130 KB packed
    assert ssp.stat().st_size < (4 << 20)
    assert main(["check", str(ssp)]) == 2
    err = capsys.readouterr().err
    assert f"{ssp}: its {ssp.stat().st_size} bytes unpack to" in err and "unpack it yourself" in err, err
    assert not list((tmp_path / "cache" / "ssp").glob("*/resources/zeros.bin"))


def test_fmu_files_of_one_name_get_members_of_their_own_and_one_file_one_member(variant_fmus, tmp_path):
    """Components b and c on two files named Heli3Dof.fmu, a component a on a file named
    c_Heli3Dof.fmu (the name the second would take), d on the same file as b: three members,
    each component's source its own file's."""
    import shutil

    (tmp_path / "x").mkdir()
    (tmp_path / "y").mkdir()
    shutil.copyfile(variant_fmus["native"]["plant"], tmp_path / "x" / "Heli3Dof.fmu")
    shutil.copyfile(variant_fmus["fmi3"]["plant"], tmp_path / "y" / "Heli3Dof.fmu")
    shutil.copyfile(variant_fmus["native"]["plant"], tmp_path / "c_Heli3Dof.fmu")
    system = tmp_path / "s.toml"
    system.write_text(
        "step = 0.01\n"
        '[components.a]\nfmu = "c_Heli3Dof.fmu"\n[components.b]\nfmu = "x/Heli3Dof.fmu"\n'
        '[components.c]\nfmu = "y/Heli3Dof.fmu"\n[components.d]\nfmu = "x/Heli3Dof.fmu"\n'
        '[scenario]\nVf = ["a.Vf"]\n'
    )
    ssp = export_ssp(system, tmp_path / "s.ssp")
    with zipfile.ZipFile(ssp) as z:
        members = [n for n in z.namelist() if n.endswith(".fmu")]
        assert len(members) == len(set(members)) == 3, members
        for name, source in (("a", tmp_path / "c_Heli3Dof.fmu"), ("b", tmp_path / "x" / "Heli3Dof.fmu"),
                             ("c", tmp_path / "y" / "Heli3Dof.fmu"), ("d", tmp_path / "x" / "Heli3Dof.fmu")):  # fmt: skip
            comp = load_system(ssp).components[name]
            assert Path(comp.fmu).read_bytes() == source.read_bytes(), name
