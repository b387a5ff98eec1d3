"""The TOML system reader: typed tables, and every error naming the file and the key path."""

from __future__ import annotations

from pathlib import Path

import pytest

from helicosim.errors import SystemFileError
from helicosim.harness.system.toml import load_toml

pytestmark = pytest.mark.unit

BASE = """
[components.a]
fmu = "a.fmu"
[components.b]
fmu = "b.fmu"
start = { k = 2.0 }
"""


def _load(tmp_path: Path, text: str, base: str = BASE):
    p = tmp_path / "system.toml"
    p.write_text(text + base)
    return load_toml(p)


def test_a_good_file_reads_into_the_system_model(tmp_path):
    text = (
        'step = 1\ncoupling = "jacobi"\nconnections = ["a.y -> b.u"]\n[choices.g]\nfast = { "b.mode" = 1 }\n'
    )
    text += '[scenario]\nr = ["b.r"]\n'
    s = _load(tmp_path, text)
    assert s.step == 1.0 and isinstance(s.step, float) and s.coupling == "jacobi"
    assert s.components["a"].fmu == (tmp_path / "a.fmu").resolve()
    assert s.components["b"].start == {"k": 2.0}
    assert [str(c) for c in s.connections] == ["a.y -> b.u"]
    assert s.scenario_inputs == {"r": [("b", "r")]} and s.order == ["a", "b"]
    assert s.choices == {"g": {"fast": {("b", "mode"): 1}}}
    assert s.algebraic_loops is None and s.metrics.window is None


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("stepz = 1\n", "unknown key(s) stepz (known: algebraic_loops, choices, components, "),
        ("step = 0\n", "step = 0: expected a positive number (the communication step [s])"),
        ("step = inf\n", "step = inf: must be a positive number of seconds"),
        ("step = true\n", "step = True: expected a number, got a boolean (the communication step [s])"),
        ('coupling = "gs"\n', "coupling = 'gs': expected 'gauss-seidel' or 'jacobi'"),
        ('order = ["a"]\n', "order = ['a']: must list every component once: a, b"),
        ('connections = ["a.y => b.u"]\n', "connections[0] = 'a.y => b.u': not 'component.output -> "),
        ("connections = [3]\n", "connections[0] = 3: expected a string, got an integer ('component.output"),
        ("[components.c]\nfmu = 3\n", 'components.c.fmu = 3: expected a string, got an integer (fmu = "'),
        ("[components.c]\nfmux = 3\n", "components.c: unknown key(s) fmux (known: fmu, start)"),
        ("[components.c]\nstart = {}\n", 'components.c: missing key fmu (fmu = "path/to/model.fmu"'),
        ("[components.c]\nfmu = 'c.fmu'\nstart = 1\n", "components.c.start = 1: expected a table, got an"),
        ("[components.c]\nfmu = '${nope}/c.fmu'\n", "components.c.fmu: unknown placeholder ${nope}"),
        ("[scenario]\nq = []\n", "scenario.q = []: expected a list of component.input"),
        ('[scenario]\nq = ["nodot"]\n', "scenario.q[0] = 'nodot': not of the form component.variable"),
        ('optional_columns = ["zz"]\n', "optional_columns[0] = 'zz': not a [scenario] column"),
        ('default_parameter_set = "x"\n', "default_parameter_set = 'x': not in [parameter_sets]"),
        (
            '[choices.g]\nfast = { "nodot" = 1 }\n',
            "choices.g.fast.nodot = 'nodot': not of the form component",
        ),
        ("[choices.g]\nfast = 1\n", "choices.g.fast = 1: expected a table, got an integer ([choices.GROUP]"),
        ("[metrics]\nwindow = [2.0, 1.0]\n", "metrics.window = [2.0, 1.0]: T0 must be below T1"),
        ("[metrics]\nwindow = [1.0]\n", "metrics.window = [1.0]: expected an array of length 2, got 1"),
        ("[metrics]\nwindows = [1.0]\n", "metrics: unknown key(s) windows (known: error_unit, errors, "),
        ("[metrics]\nsignals = ['x']\n", "metrics.signals[0] = 'x': must be a \"component.variable\""),
        ("[metrics]\nlimit = -1\n", "metrics.limit = -1: expected a positive number ([unit of the signals])"),
        ("[algebraic_loops]\nmax_iterations = 1.5\n", "algebraic_loops.max_iterations = 1.5: expected an"),
        ("[algebraic_loops]\ntolerance = inf\n", "algebraic_loops.tolerance = inf: must be a finite number"),
    ],
)
def test_every_error_names_the_file_and_the_key_path(tmp_path, text, message):
    with pytest.raises(SystemFileError) as exc:
        _load(tmp_path, text)
    assert str(exc.value).startswith(f"{tmp_path / 'system.toml'}: "), str(exc.value)
    assert message in str(exc.value), str(exc.value)


def test_a_key_that_toml_must_quote_is_quoted_in_the_path(tmp_path):
    with pytest.raises(SystemFileError, match=r'components\."a b"\.fmu = 1: expected a string'):
        _load(tmp_path, '[components."a b"]\nfmu = 1\n')


def test_the_entry_msgspec_calls_dots_is_named(tmp_path):
    """msgspec names a table's entry ``[...]``: the error names the entry that failed."""
    with pytest.raises(SystemFileError) as exc:
        _load(tmp_path, '[components.c]\nfmu = "c.fmu"\n[components.d]\nfmu = false\n')
    assert "components.d.fmu = False: expected a string, got a boolean" in str(exc.value)


def test_missing_components_and_every_unknown_key_are_listed(tmp_path):
    with pytest.raises(SystemFileError, match=r"system.toml: missing key components \(at least one"):
        _load(tmp_path, "step = 0.1\n", base="")
    with pytest.raises(SystemFileError, match=r"unknown key\(s\) ab, cd \(known:"):
        _load(tmp_path, "ab = 1\ncd = 2\n")


def test_extends_overrides_the_base_and_names_the_child_file(tmp_path):
    base = tmp_path / "base.toml"
    base.write_text(BASE)
    child = tmp_path / "child.toml"
    child.write_text('extends = "base.toml"\nstep = 0.5\n[components.b]\nfmu = "other.fmu"\n')
    s = load_toml(child)
    assert s.step == 0.5 and s.components["b"].fmu == (tmp_path / "other.fmu").resolve()
    assert s.components["b"].start == {"k": 2.0}
    child.write_text('extends = "base.toml"\n[components.b]\nfmu = 7\n')
    with pytest.raises(SystemFileError, match=r"child.toml: components.b.fmu = 7: expected a string"):
        load_toml(child)
    child.write_text('extends = "child.toml"\n')
    with pytest.raises(SystemFileError, match=r"child.toml: extends = 'child.toml': makes a cycle"):
        load_toml(child)
    child.write_text("extends = 3\ncomponents = 1\n")
    with pytest.raises(SystemFileError, match=r"extends = 3: must be the path of a system file"):
        load_toml(child)


def test_a_toml_text_read_again_is_its_own_copy_and_a_changed_file_is_read_anew(tmp_path, monkeypatch):
    from helicosim.harness.system import toml as toml_mod

    parses = []
    real = toml_mod.tomllib.loads
    monkeypatch.setattr(toml_mod.tomllib, "loads", lambda text: parses.append(text) or real(text))
    path = tmp_path / "p.toml"
    path.write_text("[plant]\nM_h = 1.42\n")
    first = toml_mod.read_toml(path, "parameter set file")
    first["plant"]["M_h"] = 9.0
    again = toml_mod.read_toml(path, "parameter set file")
    assert again == {"plant": {"M_h": 1.42}} and len(parses) == 1
    path.write_text("[plant]\nM_h = 1.43\n")
    assert toml_mod.read_toml(path, "parameter set file") == {"plant": {"M_h": 1.43}} and len(parses) == 2
    path.write_text("[plant\n")
    with pytest.raises(SystemFileError, match="not valid TOML"):
        toml_mod.read_toml(path, "parameter set file")
