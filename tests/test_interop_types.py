"""Interoperability tier, FMI 3.0 value types: a C test FMU built here with an input and an
output of every FMI 3.0 type (tests/c/alltypes_fmi3.c). Float32, Float64, Int8-UInt64,
Boolean and Enumeration (as Int64) are recorded and driven from a scenario CSV, equal to
fmpy's simulate_fmu on every port, in the C and the Python stepping loop; connections are
type-checked across them; String and Binary outputs are recorded as text (strings.csv);
Model Exchange FMUs are reported by name as not supported."""

from __future__ import annotations

import numpy as np
import pytest
from fmpy import simulate_fmu
from interop_fmus import ALLTYPES_PORTS, alltypes_fmu

from helicosim import harness
from helicosim.harness.engine import fastloop

pytestmark = pytest.mark.integration

#: one value per input type, chosen so that the outputs wrap in their type within 1 s
VALUES = {
    "Float32": 1.5,
    "Float64": 0.1,
    "Int8": -100,
    "UInt8": 250,
    "Int16": -30000,
    "UInt16": 65530,
    "Int32": 2147483600,
    "UInt32": 4294967290,
    "Int64": 2**53 - 200,
    "UInt64": 2**63,
    "Boolean": 1,
    "Enumeration": 2,
}
NP = {
    "Float32": np.float32,
    "Float64": np.float64,
    "Int8": np.int8,
    "UInt8": np.uint8,
    "Int16": np.int16,
    "UInt16": np.uint16,
    "Int32": np.int32,
    "UInt32": np.uint32,
    "Int64": np.int64,
    "UInt64": np.uint64,
    "Boolean": np.bool_,
    "Enumeration": np.int64,
}


@pytest.fixture(scope="module")
def fmu(tmp_path_factory):
    return alltypes_fmu(tmp_path_factory.mktemp("alltypes"))


@pytest.fixture(params=["c", "python"])
def loop(request, monkeypatch):
    if request.param == "python":
        monkeypatch.setattr(fastloop, "_LIB", False)
    else:
        assert fastloop.library() is not None
    return request.param


def _system(tmp_path, fmu):
    p = tmp_path / "alltypes.toml"
    scen = "\n".join(f"{u} = ['a.{u}']" for _, u, _ in ALLTYPES_PORTS)
    p.write_text(f'step = 0.01\n[components.a]\nfmu = "{fmu}"\n[scenario]\n{scen}\n')
    return p


def _csv(tmp_path):
    p = tmp_path / "types.csv"
    header = ",".join(["time"] + [u for _, u, _ in ALLTYPES_PORTS])
    row = ",".join(str(VALUES[t]) for t, _, _ in ALLTYPES_PORTS)
    p.write_text(f"{header}\n0,{row}\n2,{row}\n")
    return p


def test_every_fmi3_type_is_recorded_and_driven_like_fmpy(fmu, tmp_path, loop):
    res = harness.run(_csv(tmp_path), system=_system(tmp_path, fmu), stop_time=2.0)
    assert res.ok, res.message
    dtype = [("time", np.float64)] + [(u, NP[t]) for t, u, _ in ALLTYPES_PORTS]
    inp = np.array([(0.0, *(VALUES[t] for t, _, _ in ALLTYPES_PORTS))] * 2, dtype=dtype)
    inp["time"][1] = 2.0
    ref = simulate_fmu(str(fmu), stop_time=2.0, step_size=0.01, output_interval=0.01, input=inp)
    assert len(ref) == len(res.data) == 201
    for t, _, y in ALLTYPES_PORTS:
        mine = res.df[f"a.{y}"].to_numpy()
        theirs = ref[y].astype(np.float64)
        assert np.array_equal(mine, theirs), (t, mine[:3], theirs[:3])
    n = 150  # after 150 steps every integer output wrapped where its type is narrow
    row = res.df.iloc[n]
    assert row["a.y_int8"] == np.int8(np.int16(-100 + n).astype(np.int8))
    assert row["a.y_uint8"] == (250 + n) % 256 and row["a.y_uint16"] == (65530 + n) % 65536
    assert row["a.y_uint32"] == (4294967290 + n) % 2**32 and row["a.y_int32"] == 2147483600 + n - 2**32
    assert row["a.y_float32"] == np.float32(1.5) * np.float32(0.5) + n
    assert row["a.y_enumeration"] == 2 and row["a.y_boolean"] == 1.0  # true xor (150 is odd: false)


def test_connections_of_every_type_and_a_mismatch_named(fmu, tmp_path, loop):
    conns = ", ".join(f"'a.{y} -> b.{u}'" for _, u, y in ALLTYPES_PORTS)
    p = tmp_path / "pair.toml"
    p.write_text(
        f'step = 0.01\norder = ["b", "a"]\nconnections = [{conns}]\n'
        f'[components.a]\nfmu = "{fmu}"\n[components.b]\nfmu = "{fmu}"\n'
    )
    rep = harness.check_system(p)
    assert rep.ok, rep.text()
    res = harness.run(None, system=p, stop_time=0.5)
    assert res.ok, res.message
    last, n = res.df.iloc[-1], 50
    # b steps first (Gauss-Seidel, b then a): its inputs are a's outputs of the step before
    assert last["b.y_uint8"] == (n - 1 + n) % 256 and last["b.y_float64"] == (n - 1) * 0.5 + n
    assert last["b.y_boolean"] == 1.0  # (n - 1 odd) xor (n odd)
    assert last["b.y_uint64"] == 2 * n - 1 and last["b.y_int8"] == 2 * n - 1 and last["b.y_float32"] == 74.5
    assert last["b.y_enumeration"] == 1  # a's enumeration output: its undriven input's start
    bad = tmp_path / "bad.toml"
    bad.write_text(
        'step = 0.01\nconnections = ["a.y_int8 -> b.u_int16", "a.y_float32 -> b.u_float64", '
        '"a.y_string -> b.u_int32"]\n'
        f'[components.a]\nfmu = "{fmu}"\n[components.b]\nfmu = "{fmu}"\n'
    )
    text = harness.check_system(bad).text()
    assert "type mismatch, a.y_int8 is Int8 but b.u_int16 is Int16" in text, text
    assert "type mismatch, a.y_float32 is Float32 but b.u_float64 is Float64" in text, text
    assert "a.y_string is String but b.u_int32 is Int32" in text, text


def test_string_and_binary_outputs_are_recorded_as_text(fmu, tmp_path, loop):
    res = harness.run(_csv(tmp_path), system=_system(tmp_path, fmu), stop_time=0.5, out=tmp_path / "out")
    assert res.ok
    n = len(res.data)
    assert res.text["a.y_string"] == [f"step {k}" for k in range(n)]
    assert res.text["a.y_binary"] == [bytes([k % 256, (k + 1) % 256, (k + 2) % 256]).hex() for k in range(n)]
    lines = (tmp_path / "out" / "strings.csv").read_text().splitlines()
    assert lines[0] == "time,a.y_string,a.y_binary" and lines[2] == "0.01,step 1,010203"


def test_string_and_binary_outputs_and_model_exchange_are_reported_by_name(fmu, tmp_path):
    rep = harness.check_system(_system(tmp_path, fmu))
    assert rep.ok
    assert "outputs recorded as text only" in rep.text()
    assert "a.y_string (String)" in rep.text() and "a.y_binary (Binary)" in rep.text()
    import zipfile

    me = tmp_path / "me.fmu"
    with zipfile.ZipFile(fmu) as zin, zipfile.ZipFile(me, "w") as zout:
        for item in zin.infolist():
            data = zin.read(item.filename)
            if item.filename == "modelDescription.xml":
                data = data.replace(b"<CoSimulation", b"<ModelExchange")
            zout.writestr(item, data)
    p = tmp_path / "me.toml"
    p.write_text(f'step = 0.01\n[components.m]\nfmu = "{me}"\n')
    text = harness.check_system(p).text()
    assert "m: me.fmu has no co-simulation interface (Model Exchange only: not supported)" in text, text


@pytest.mark.parametrize(
    "var, value, ok",
    [("u_int8", 127, True), ("u_int8", 128, False), ("u_uint16", -1, False), ("u_float32", 0.25, True)],
)
def test_start_values_fit_their_fmi3_type(fmu, tmp_path, var, value, ok):
    p = tmp_path / "one.toml"
    p.write_text(f'step = 0.01\n[components.a]\nfmu = "{fmu}"\n')
    if ok:
        res = harness.run(None, system=p, stop_time=0.02, set_values=[f"a.{var}={value}"])
        assert res.ok and res.manifest["start_values"][f"a.{var}"] == value
    else:
        from helicosim.errors import ContractError

        with pytest.raises(ContractError, match=f"a.{var}"):
            harness.run(None, system=p, stop_time=0.02, set_values=[f"a.{var}={value}"])


def test_a_scenario_value_outside_its_integer_type_names_row_and_column(fmu, tmp_path):
    from helicosim.errors import ScenarioError

    csv = tmp_path / "bad.csv"
    header = ",".join(["time"] + [u for _, u, _ in ALLTYPES_PORTS])
    row = ",".join(str(VALUES[t]) for t, _, _ in ALLTYPES_PORTS)
    csv.write_text(f"{header}\n0,{row}\n1,{row.replace('250', '256', 1)}\n")
    with pytest.raises(ScenarioError, match=r"row 3, column 'u_uint8'.*does not fit an UInt8"):
        harness.run(csv, system=_system(tmp_path, fmu), stop_time=1.0)


def test_a_record_with_text_outputs_is_thinned_by_the_output_interval(fmu, tmp_path):
    """Text outputs keep the record whole (not streamed): results.csv, strings.csv and the
    columnar file still hold rows 0, n, 2n, ... and the last, and the metrics every step."""
    import pandas as pd

    kw = {"system": _system(tmp_path, fmu), "stop_time": 0.5, "window": (0, 0.5)}
    whole = harness.run(_csv(tmp_path), out=tmp_path / "whole", **kw)
    thin = harness.run(
        _csv(tmp_path), out=tmp_path / "thin", stream=True, output_interval=0.07, formats=["parquet"], **kw
    )
    rows = [*range(0, 51, 7), 50]
    full = (tmp_path / "whole" / "results.csv").read_text().splitlines()
    assert (tmp_path / "thin" / "results.csv").read_text().splitlines() == [full[0]] + [
        full[1 + r] for r in rows
    ]
    text = (tmp_path / "whole" / "strings.csv").read_text().splitlines()
    assert (tmp_path / "thin" / "strings.csv").read_text().splitlines() == [text[0]] + [
        text[1 + r] for r in rows
    ]
    got = pd.read_parquet(tmp_path / "thin" / "results.parquet").to_numpy()
    assert np.array_equal(got.view(np.uint64), whole.data[rows].view(np.uint64))
    assert thin.metrics == whole.metrics
