"""The schedule exists once in C (``step_loop.c``) and once in Python (engine/schedule.py,
its oracle): both run over the same prepared structures (the same instances, port groups
and record, from the same FMU states) and must record the same bits."""

from __future__ import annotations

import ast
import re
from pathlib import Path

import numpy as np
import pytest

from helicosim.harness import api
from helicosim.harness.engine import fastloop, loop, schedule
from helicosim.paths import default_system

pytestmark = pytest.mark.integration

ROOT = Path(__file__).resolve().parents[1]
ENGINE = ROOT / "harness" / "engine"


def _oracle_pair(variant: str, jacobi: bool, seconds: float = 3.0):
    """(C record, Python record, states) of one prepared run stepped by both loops."""
    prep = api.prepare(
        default_system(variant), "tracking_gust", params="rig", stop_time=seconds, metrics=False
    )
    s = prep.system
    grid = prep.t0 + np.arange(prep.n + 1) * s.step
    run = loop._Run()
    try:
        loop._prepare_run(s, prep.plan, run, prep.scenario, prep.n)
        loop._initialize(s, run, prep.t0, float(grid[-1]), prep.values)
        order = [run.instances[name] for name in s.order]
        states = [inst.fmu.getFMUState() for inst in order]
        lib = fastloop.library()
        assert lib is not None, "the C stepping loop compiles here"
        loop._c_step_loop(lib, order, jacobi, run, prep.t0, s.step, prep.n)
        c = run.recorder.data.copy()
        assert run.status == "complete" and run.recorder.rows == prep.n + 1
        for inst, state in zip(order, states, strict=True):
            inst.fmu.setFMUState(state)
            inst.pull_outputs(prep.t0)  # the output arrays of the restored state, as after initialization
            inst.fmu.freeFMUState(state)
        run.recorder.data[1:, 1:] = np.nan
        run.recorder.data[1:, -len(prep.scenario.columns) :] = c[1:, -len(prep.scenario.columns) :]
        loop._python_step_loop(order, jacobi, run, prep.t0, s.step, prep.n)
        return c, run.recorder.data.copy(), run
    finally:
        for inst in run.instances.values():
            inst.close()


@pytest.mark.parametrize("variant", ["python", "native", "fmi3"])
@pytest.mark.parametrize("jacobi", [False, True], ids=["gauss-seidel", "jacobi"])
def test_the_c_loop_and_its_python_oracle_record_the_same_bits(variant_fmus, variant, jacobi):
    c, py, run = _oracle_pair(variant, jacobi)
    assert run.status == "complete", run.message
    assert not np.isnan(c).any()
    assert c.shape == py.shape and c.tobytes() == py.tobytes()


def test_the_oracle_pair_can_tell_a_difference(variant_fmus, monkeypatch):
    """The comparison above fails when the Python loop differs by one step's coupling."""
    real = schedule.step
    monkeypatch.setattr(
        schedule, "step", lambda run, order, k, t, h, jacobi, **kw: real(run, order, k, t, h, True)
    )
    c, py, _run = _oracle_pair("native", False, seconds=1.0)
    assert c.tobytes() != py.tobytes()


STEP_CALLS = {"do_step", "doStep", "fmi2DoStep", "fmi3DoStep"}
#: the functions that step FMUs: the Python schedule (a step, the end of a step), the
#: algebraic block's evaluation, and the bench's measuring floor (FMI calls alone, documented)
STEPPERS = {
    "harness/engine/schedule.py:step",
    "harness/engine/schedule.py:end_step",
    "harness/engine/algebraic.py:_evaluate",
    "bench/bench_loop.py:floor_loop",
}


def _steppers(path: Path) -> set[str]:
    """The functions of ``path`` that call a doStep."""
    out = set()
    for fn in ast.walk(ast.parse(path.read_text())):
        if not isinstance(fn, ast.FunctionDef | ast.AsyncFunctionDef):
            continue
        for node in ast.walk(fn):
            if isinstance(node, ast.Call):
                f = node.func
                name = f.attr if isinstance(f, ast.Attribute) else getattr(f, "id", "")
                if name in STEP_CALLS:
                    out.add(f"{path.relative_to(ROOT)}:{fn.name}")
    return out


def test_the_schedule_exists_once_in_python():
    """Outside engine/schedule.py (and the algebraic block it steps as one unit) no harness
    module steps an FMU; the bench's floor is the one documented exception. The step-by-step
    API (harness/simulation.py) steps through :func:`schedule.step` as well."""
    found = set()
    for path in sorted([*(ROOT / "harness").rglob("*.py"), *(ROOT / "bench").glob("*.py")]):
        found |= _steppers(path)
    assert found == STEPPERS


def test_the_schedule_exists_once_in_c():
    """The harness's C sources that call a doStep: the C loop, and the doctor's host, which
    makes one doStep of one FMU (a probe, not a schedule)."""
    calling = sorted(
        str(p.relative_to(ROOT))
        for p in (ROOT / "harness").rglob("*.c")
        if re.search(r"DoStep|do_step", p.read_text())
    )
    assert calling == ["harness/engine/step_loop.c", "harness/hosts/doctor_host.c"]
    probe = (ROOT / "harness" / "hosts" / "doctor_host.c").read_text()
    assert "for (" not in probe and probe.count("while (") == probe.count("while (0)"), "it steps once"
