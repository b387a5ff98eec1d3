"""Harness tier, generic FMUs: a third-party FMU with Real, Integer, Boolean and String
ports, alone in a one-component system and driven from a scenario."""

from __future__ import annotations

import numpy as np
import pytest
from fmpy import simulate_fmu

from helicosim import harness
from helicosim.errors import ContractError, ScenarioError

pytestmark = pytest.mark.integration


def _system(tmp_path, fmu, tables: str = "", top: str = ""):
    p = tmp_path / "alone.toml"
    p.write_text(f'step = 0.01\n{top}[components.counter]\nfmu = "{fmu}"\n{tables}')
    return p


def test_one_component_record_equals_fmpy_simulate_fmu(counter_fmu, tmp_path):
    res = harness.run(None, system=_system(tmp_path, counter_fmu), stop_time=2.0)
    assert res.ok
    ref = simulate_fmu(str(counter_fmu), stop_time=2.0, step_size=0.01, output_interval=0.01)
    assert len(ref) == len(res.data) == 201
    for name in ("level", "count", "high"):
        mine = res.df[f"counter.{name}"].to_numpy()
        assert np.array_equal(mine, ref[name].astype(float)), name
    assert res.df["counter.count"].iloc[-1] == 200 and res.df["counter.high"].iloc[-1] == 1.0


def test_scenario_drives_integer_and_boolean_inputs_held_between_rows(counter_fmu, tmp_path):
    sys_path = _system(
        tmp_path, counter_fmu, "[scenario]\ngain = ['counter.gain']\nenable = ['counter.enable']\n"
    )
    csv = tmp_path / "typed.csv"
    csv.write_text("time,gain,enable\n0,2,true\n0.1,2,true\n0.1,3,false\n0.2,5,TRUE\n1,5,1\n")
    res = harness.run(csv, system=sys_path, window=(0.0, 1.0))
    gain = res.df["scenario.gain"].to_numpy()
    assert gain[5] == 2 and gain[15] == 3 and gain[50] == 5, "held, not interpolated"
    count = res.df["counter.count"].to_numpy()
    # 10 steps of +2, then 10 steps disabled, then 80 steps of +5
    assert count[10] == 20 and count[20] == 20 and count[100] == 20 + 80 * 5


BAD_TYPED = [
    ("integer-fraction", "time,gain\n0,1.5\n1,1\n", "row 2, column 'gain'", "is not an integer"),
    ("boolean-two", "time,enable\n0,1\n1,2\n", "row 3, column 'enable'", "is not a Boolean"),
    ("boolean-word", "time,enable\n0,yes\n1,1\n", "row 2, column 'enable'", "non-numeric value 'yes'"),
]


@pytest.mark.parametrize("text, where, what", [c[1:] for c in BAD_TYPED], ids=[c[0] for c in BAD_TYPED])
def test_bad_typed_scenario_value_names_row_and_column(counter_fmu, tmp_path, text, where, what):
    sys_path = _system(
        tmp_path,
        counter_fmu,
        "[scenario]\ngain = ['counter.gain']\nenable = ['counter.enable']\n",
        top="optional_columns = ['gain', 'enable']\n",
    )
    csv = tmp_path / "bad.csv"
    csv.write_text(text)
    with pytest.raises(ScenarioError) as exc:
        harness.run(csv, system=sys_path)
    assert where in str(exc.value) and what in str(exc.value), str(exc.value)


def test_string_outputs_are_recorded_as_text_in_strings_csv(counter_fmu, tmp_path):
    rep = harness.check_system(_system(tmp_path, counter_fmu))
    assert rep.ok
    assert (
        "outputs recorded as text only (strings.csv; not connectable, no metrics): counter.label (String)"
        in (rep.text())
    )
    res = harness.run(None, system=_system(tmp_path, counter_fmu), stop_time=0.1, out=tmp_path / "out")
    assert "counter.label" not in res.columns, "not a numeric column"
    assert len(res.text["counter.label"]) == len(res.data) == 11
    lines = (tmp_path / "out" / "strings.csv").read_text().splitlines()
    assert lines[0] == "time,counter.label" and len(lines) == 12
    assert lines[1].split(",", 1) == ["0.0", res.text["counter.label"][0]]


def test_connections_between_types_are_checked(counter_fmu, tmp_path):
    text = (
        f'step = 0.01\nconnections = ["a.count -> b.offset", "a.high -> b.enable", "a.count -> b.gain",'
        f' "a.label -> b.gain"]\n[components.a]\nfmu = "{counter_fmu}"\n'
        f'[components.b]\nfmu = "{counter_fmu}"\n'
    )
    p = tmp_path / "pair.toml"
    p.write_text(text)
    with pytest.raises(ContractError) as exc:
        harness.run(None, system=p, stop_time=0.1)
    problems = exc.value.problems
    assert any("type mismatch, a.count is Integer but b.offset is Real" in x for x in problems), problems
    assert any("a.label is String but b.gain is Integer" in x for x in problems), problems
    assert not any("a.high" in x for x in problems)
    assert not any("connection 'a.count -> b.gain': type" in x for x in problems)


def test_connected_integer_and_boolean_ports_carry_values(counter_fmu, tmp_path):
    text = (
        f'step = 0.01\norder = ["a", "b"]\nconnections = ["a.count -> b.gain", "a.high -> b.enable"]\n'
        f'[components.a]\nfmu = "{counter_fmu}"\n[components.b]\nfmu = "{counter_fmu}"\n'
    )
    p = tmp_path / "pair.toml"
    p.write_text(text)
    res = harness.run(None, system=p, stop_time=0.2)
    a, b = res.df["a.count"].to_numpy(), res.df["b.count"].to_numpy()
    # Gauss-Seidel a -> b: b adds a's new count once a is high (count > 10)
    expected = np.cumsum(np.where(a > 10, a, 0))
    assert np.array_equal(b, expected), (a[:15], b[:15])


def test_a_component_named_scenario_is_refused(counter_fmu, tmp_path):
    """The record's scenario columns are scenario.<column>: a component of that name would
    give two columns of one name (and [metrics] could not tell them apart)."""
    p = tmp_path / "named.toml"
    p.write_text(f'step = 0.01\n[components.scenario]\nfmu = "{counter_fmu}"\n')
    rep = harness.check_system(p)
    assert any("components.scenario: the name is reserved" in x for x in rep.problems), rep.problems
    with pytest.raises(ContractError, match="components.scenario: the name is reserved"):
        harness.run(None, system=p, stop_time=1.0)
