"""Scenario tier: every entry of scenarios/suite.toml against its criteria (one id each),
and the suite's own verdict on a deliberately broken controller."""

from __future__ import annotations

import pytest

from helicosim.harness.suite import Entry, default_manifest, evaluate, load_manifest, run_entries, run_entry

ENTRIES = load_manifest(default_manifest()).entries


@pytest.mark.slow
@pytest.mark.parametrize("entry", ENTRIES, ids=[e.id for e in ENTRIES])
def test_suite_entry(fmus, entry):
    result = run_entry(entry, out=None)
    assert result["failures"] == [], "\n".join(result["failures"])


def test_broken_controller_fails_the_suite(fmus, tmp_path):
    """The gravity compensation with the paper's sign (+G cos eps): the suite must say so."""
    broken = [
        Entry(**{**e.__dict__, "set": {"controller.g": -9.81}, "stop_time": 60.0, "window": (40.0, 60.0)})
        for e in ENTRIES
        if e.id in ("astw-paper-stabilization", "pid-paper-stabilization")
    ]
    results = run_entries(broken, out=tmp_path, jobs=2)
    for r in results:
        assert r["failures"], f"{r['id']} passed with a broken controller"
        assert any("max_abs_e_eps_deg" in f for f in r["failures"])
    from helicosim.harness.cli import main

    manifest = tmp_path / "broken.toml"
    manifest.write_text(f'''[[entry]]
id = "broken-astw"
scenario = "{ENTRIES[0].scenario}"
system = "{ENTRIES[0].system}"
controller = "astw"
params = "paper"
stop_time = 60.0
window = [40.0, 60.0]
set = {{ "controller.g" = -9.81 }}
max = {{ max_abs_e_eps_deg = 5.0 }}
''')
    assert main(["suite", str(manifest), "--jobs", "1", "--out", str(tmp_path / "cli")]) == 1


def test_evaluate_names_metric_and_excess():
    e = Entry(id="x", scenario="x", system=None, max={"a": 1.0}, min={"b": 2.0})
    assert evaluate(e, {"a": 1.5, "b": 1.0}) == ["a = 1.5 > 1 (by 0.5)", "b = 1 < 2 (by 1)"]
    assert evaluate(e, {"a": 0.5, "b": 3.0}) == []
