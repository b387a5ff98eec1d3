"""One run of a system: fixed-step Gauss-Seidel or Jacobi on FMI 2.0 and FMI 3.0
co-simulation FMUs (mixed freely), from a plan to a record.

Plan -> bindings -> loop -> Recorder (:func:`simulate`): the scenario is sampled on the grid
once, each instance (:mod:`.instances`) compiles the bindings of its inputs into port groups
(:mod:`.ports`), the components are initialized, the loop steps and the recorder
(:mod:`.recorder`) keeps every row, or streams them into a :class:`~.recorder.RecordFile`
a segment of steps at a time (the loop runs while the rows fit the recorder's buffer). The schedule of one step exists twice: in C
(``step_loop.c``, driven here in chunks by :func:`_c_step_loop` through :mod:`.fastloop`)
and in Python (:mod:`.schedule`, the oracle that checks it, and the loop where no C compiler
is at hand, where outputs are text and around an algebraic loop, :mod:`.algebraic`). The
status of each call is decoded once (:mod:`.status`).

Row k of the record holds the outputs at t_k (row 0 right after initialization) and the
scenario columns at t_k. Value references are resolved once by name; values move through
prebuilt ctypes arrays. An FMU that ends the simulation ends the run with status
``terminated``: the other components finish that step, its row is recorded (at the FMU's
last successful time when it stopped inside the step) and the run stops there, as fmpy's
``simulate_fmu`` does. Discard otherwise stops with the partial record marked incomplete;
Error or Fatal fail the run with the component, FMI function, time, status and the FMU's
last log message. Instances are terminated and freed, and unzipped folders removed, on
every path.
"""

from __future__ import annotations

import copy
import ctypes
import functools
import gc  # noqa: F401 - tests watch the collections the instances make
import math
import signal
import sys
import threading
import time
from dataclasses import dataclass, field

import numpy as np

from helicosim.errors import HelicosimError, SimulationError
from helicosim.harness.engine import fastloop, lifeline, schedule
from helicosim.harness.engine import status as st
from helicosim.harness.engine.algebraic import LoopBlock
from helicosim.harness.engine.instances import FMI2Instance, FMI3Instance, Instance
from helicosim.harness.engine.ports import FMI2, FMI3, Api, InputBinding, PortGroup, api_of, bindings
from helicosim.harness.engine.ports import _scenario_block as scenario_block
from helicosim.harness.engine.readback import read_back
from helicosim.harness.engine.recorder import Recorder, RecordFile, RunRecord
from helicosim.harness.engine.scenario import Scenario
from helicosim.harness.engine.semantics import HARNESS, Semantics
from helicosim.harness.engine.status import FMI2_LAST_SUCCESSFUL_TIME, FMI2_TERMINATED, STATUS
from helicosim.harness.system.contract import Plan
from helicosim.harness.system.model import System

__all__ = [
    "FMI2",
    "FMI2_LAST_SUCCESSFUL_TIME",
    "FMI2_TERMINATED",
    "FMI3",
    "STATUS",
    "Api",
    "FMI2Instance",
    "FMI3Instance",
    "InputBinding",
    "Instance",
    "PortGroup",
    "Recorder",
    "RunRecord",
    "api_of",
    "bindings",
    "simulate",
    "step_count",
]

#: An object with ``is_set()`` (a multiprocessing Event in suite workers): when set, runs
#: stop as if interrupted. Checked before the loop and between chunks of steps (the Python
#: loop: every 64 steps; the C loop: chunks of about 2 ms, see fastloop).
EXTERNAL_STOP = None

_discard_message = st.discard_message  # the step-by-step API's names for the schedule's parts
_end_step = schedule.end_step


def step_count(t0: float, t_stop: float, h: float) -> int:
    """Number of communication steps h [s] from t0 to t_stop; a bad span is an input error."""
    if not (math.isfinite(t_stop) and t_stop > t0):
        raise HelicosimError(f"stop time {t_stop:g} s must be finite and after the start time {t0:g} s")
    n = round((t_stop - t0) / h)
    if n < 1:  # within the grid's tolerance of the start
        raise HelicosimError(
            f"the run [{t0:g}, {t_stop:g}] s is shorter than one communication step of {h:g} s"
        )
    if abs(t0 + n * h - t_stop) > 1e-9 * max(1.0, abs(t_stop)):
        raise HelicosimError(
            f"the run [{t0:g}, {t_stop:g}] s is not a whole number of communication steps of {h:g} s"
        )
    return n


@dataclass
class _Run:
    """The mutable state of one run, shared by the steps of :func:`simulate`."""

    interrupted: str | None = None  # name of the signal that asked the run to stop
    instances: dict[str, Instance] = field(default_factory=dict)
    recorder: Recorder | None = None
    warnings: list[str] = field(default_factory=list)
    status: str = "complete"
    message: str = ""
    loop_seconds: float = 0.0
    loop_cpu_seconds: float = 0.0
    reported: dict = field(default_factory=dict)
    algebraic: dict | None = None
    inputs: _InputWindow | None = None  # a streamed run's scenario rows, a window at a time

    def stop_if_asked(self, t: float) -> bool:
        """Whether an interrupt or the external stop request ends the run before ``t``."""
        if EXTERNAL_STOP is not None and EXTERNAL_STOP.is_set():
            self.interrupted = self.interrupted or "the suite's stop request"
        if not self.interrupted:
            return False
        self.status = "interrupted"
        self.message = f"interrupted by {self.interrupted} at t = {t:.6g} s (the steps before are recorded)"
        return True


class _InputWindow:
    """The scenario rows of the steps ``start .. start + rows - 1`` for the C loop of a
    streamed run: sampled on the grid (as the inputs see them: :meth:`Semantics.lagged`) and
    compiled into the port groups' ``scen_block`` a window at a time, instead of once for
    the whole run."""

    def __init__(self, scenario: Scenario, sem: Semantics, span: tuple[float, float, int], rows: int):
        self.scenario, self.lag = scenario, sem.scenario_lag
        self.span, self.rows = span, rows
        self.start = 0
        self.groups: list[tuple] = []  # (port group, the bindings of its scenario-driven inputs)

    def sampled(self, a: int) -> np.ndarray:
        """The rows the inputs see at steps a .. a + rows - 1 (0 before the lag)."""
        t0, h, n = self.span
        b = min(a + self.rows, n + 1)
        out = np.zeros((b - a, len(self.scenario.columns)))
        first = max(a, self.lag)
        if first < b:
            out[first - a :] = self.scenario.sample(
                t0 + np.arange(first - self.lag, b - self.lag) * h, keep=False
            )
        return out

    def bind(self, instances: dict, driven: list[InputBinding]) -> None:
        """Remember each scenario-driven input group's bindings (after ``bind_inputs``)."""
        for inst in instances.values():
            mine = {b.variable: b for b in driven if b.component == inst.name and b.from_scenario}
            for g in inst.in_groups:
                if g.n_scen:
                    self.groups.append((g, [mine[name] for name in g.names[: g.n_scen]]))

    def end(self) -> int:
        return self.start + self.rows

    def move(self, k: int, prep: fastloop.Prepared) -> None:
        """The window from step k on, in the port groups and the C loop."""
        self.start = k
        rows = self.sampled(k)
        col = {c: i for i, c in enumerate(self.scenario.columns)}
        for g, driven in self.groups:
            g.scen_block = scenario_block(g, driven, rows, col)
            g._scen_rows = None  # the Python fill's lists of the block, made again when asked
        prep.point_scenario(k)

    def push(self, inst: Instance, k: int, t: float) -> None:
        """Set the inputs of step k in Python (a step the C loop left to finish)."""
        inst.push_inputs(k - self.start, t)


def _instantiate(system: System, plan: Plan, run: _Run) -> None:
    for name, comp in system.components.items():
        run.instances[name] = Instance(name, comp.fmu, plan.descriptions[name])


def _initialize(
    system: System, run: _Run, t0: float, t_stop: float, start_values: dict, block=None, inputs: bool = True
) -> None:
    """Start values, setup, initialization mode; exit it in reverse order, each component
    after its inputs are set from those initialized before it (the plant before the
    controller), so row 0 holds consistent outputs (``inputs=False``: with the inputs'
    own start values). Algebraic loops being solved are iterated in Initialization Mode
    first (``block``)."""
    for name, inst in run.instances.items():
        for (comp, var), value in start_values.items():
            if comp == name:
                inst.set_value(var, value)
        inst.enter_initialization(t0, t_stop)
        inst.initialized = True
        mine = [var for (comp, var) in start_values if comp == name]
        run.reported.update({(name, v): x for v, x in read_back(inst, mine).items()})
    if block is not None:
        block.initialize(t0)
    for name in reversed(system.order):
        inst = run.instances[name]
        if inputs:
            inst.push_inputs(0, t0)
        inst.exit_initialization(t0)
        inst.pull_outputs(t0)
    assert run.recorder is not None, "the record is made before initialization"
    run.recorder.record(0)


def _step_loop(system: System, run: _Run, t0: float, h: float, n: int, progress: bool, block=None) -> None:
    """Steps 0..n-1 in the C loop (:mod:`.fastloop`), or in Python (:mod:`.schedule`) where
    it is not available, where outputs are text (read in Python at every row) and around an
    algebraic loop (``block``, solved Gauss-Seidel in the declared order)."""
    order = [run.instances[name] for name in system.order]
    assert run.recorder is not None, "the record is made before the loop"
    lib = fastloop.library() if block is None and not run.recorder.text else None
    wall, cpu = time.perf_counter(), time.thread_time()
    bar = _progress(n, progress)
    try:
        if lib is None:
            units = block.order(order) if block is not None else order
            _python_step_loop(units, system.coupling == "jacobi" and block is None, run, t0, h, n, bar)
        else:
            _c_step_loop(lib, order, system.coupling == "jacobi", run, t0, h, n, bar)
    finally:
        run.loop_seconds = time.perf_counter() - wall
        run.loop_cpu_seconds = time.thread_time() - cpu
        if block is not None:
            run.algebraic = dict(block.stats)
        if bar is not None:
            bar.update(n - bar.n)
            bar.close()


def _python_step_loop(order: list, jacobi: bool, run: _Run, t0: float, h: float, n: int, bar=None) -> None:
    """Steps 0..n-1 by the Python schedule; records row k+1 after step k."""
    step = schedule.step
    rec = run.recorder
    assert rec is not None, "the record is made before the loop"
    limit = rec.last_step(0, n)
    for k in range(n):
        if k >= limit:  # a streamed record's buffer is full: its rows go to the sink
            limit = rec.last_step(k, n)
        t = t0 + k * h
        if ((k & 63) == 0 or run.interrupted) and run.stop_if_asked(t):
            return
        if not step(run, order, k, t, h, jacobi):
            return
        if bar is not None and (k & 63) == 0:
            bar.update(min(64, n - bar.n))


def _c_step_loop(lib, order: list, jacobi: bool, run: _Run, t0: float, h: float, n: int, bar=None) -> None:
    """What :func:`_python_step_loop` does, in chunks of C steps; between chunks: interrupts,
    the progress bar, doStep warnings; a stop inside a chunk is decoded as Python does."""
    rec = run.recorder
    assert rec is not None, "the record is made before the loop"
    prep = fastloop.Prepared(order, rec, jacobi, t0, h)
    loop = prep.loop
    k, chunk = 0, fastloop.CHUNK
    clock = time.perf_counter
    while k < n:
        if run.stop_if_asked(t0 + k * h):
            return
        end = min(n, k + chunk, rec.last_step(k, n))
        if run.inputs is not None:  # a streamed run's scenario rows: the window of step k
            if k >= run.inputs.end():
                run.inputs.move(k, prep)
            end = min(end, run.inputs.end())
        loop.row0 = rec.base  # a streamed record's buffer starts there
        began = clock()
        done = lib.loop_run(ctypes.byref(loop), k, end)
        if done:  # the next chunk aims at CHUNK_SECONDS (this one's time per step, scaled)
            chunk = fastloop.next_chunk(chunk, (clock() - began) * chunk / done)
        k += done
        rec.rows = k + 1
        if bar is not None:
            bar.update(k - bar.n)
        if (loop.stop_status or loop.stop_terminate) and not _c_stop(loop, order, jacobi, run, k, t0, h):
            return


def _c_stop(loop, order: list, jacobi: bool, run: _Run, k: int, t0: float, h: float) -> bool:
    """Decode why the C loop stopped at step k (``loop.stop_*``); True when the run goes on
    (a doStep of step k - 1 returned Warning)."""
    ci = loop.stop_comp
    inst = order[ci]
    if loop.stop_call != 1:  # a set or get call failed
        groups, names = (
            (inst.in_groups, inst.api.set) if loop.stop_call == 0 else (inst.out_groups, inst.api.get)
        )
        raise inst._error(names[groups[loop.stop_group].ctype], t0 + k * h, st.name(loop.stop_status))
    if loop.stop_status == 1 and not loop.stop_terminate:  # the step k - 1 completed
        run.warnings.append(st.warning_message(inst, t0 + (k - 1) * h))
        return True
    t = t0 + k * h
    inst.took_step(bool(loop.stop_terminate), bool(loop.stop_early), loop.stop_time)
    outcome = st.step_outcome(inst, t, loop.stop_status)
    if outcome is st.OK:
        return True
    push = run.inputs.push if run.inputs is not None else schedule._push
    return schedule.after_step(run, order, ci, k, t, h, jacobi, outcome, loop.stop_status, push)


def _catch_signals(run: _Run):
    """Let SIGINT and SIGTERM set ``run.interrupted`` instead of raising: the handler may
    run inside an FMU's embedded Python (pythonfmu shares this interpreter), where an
    exception would fail the FMU. The loop stops before its next step, terminates and frees
    the FMUs and keeps the record. Returns the function that restores the old handlers."""
    if threading.current_thread() is not threading.main_thread():
        return lambda: None
    signals = [signal.SIGINT, signal.SIGTERM]
    previous = {sig: signal.getsignal(sig) for sig in signals}

    def handler(signum, frame):
        run.interrupted = signal.Signals(signum).name
        lifeline.note(signum)

    for sig in signals:
        signal.signal(sig, handler)

    def restore():
        for sig, old in previous.items():
            signal.signal(sig, old)

    return restore


def _prepare_run(
    system: System,
    plan: Plan,
    run: _Run,
    scenario: Scenario | None,
    n: int,
    sem: Semantics = HARNESS,
    sink: RecordFile | None = None,
):
    """Instances, record and input bindings of a run of n steps; the algebraic block (or
    None). The record streams into ``sink`` unless an output is text (those runs keep it
    whole); a streamed run makes its grid a window at a time, never whole."""
    scen_cols = scenario.columns if scenario is not None else []
    _instantiate(system, plan, run)
    algebraic = bool(plan.loops and system.algebraic_loops)
    span = (system.start_time, system.step, n)
    if sink is not None and not any(inst.text_outputs for inst in run.instances.values()):
        sample = functools.partial(scenario.sample, keep=False) if scenario is not None else None
        run.recorder = Recorder(None, run.instances, scen_cols, None, sink=sink, span=span, sample=sample)
        if scenario is not None and not algebraic and fastloop.library() is not None:
            run.inputs = _InputWindow(scenario, sem, span, len(run.recorder.data))
    scen = None
    grid = _grid(system.start_time, system.step, n) if run.inputs is None or run.recorder is None else None
    if run.inputs is None:
        assert grid is not None
        scen = scenario.sample(grid) if scenario is not None else np.zeros((len(grid), 0))
    if run.recorder is None:
        run.recorder = Recorder(grid, run.instances, scen_cols, scen)
    driven = bindings(plan, scen_cols, sem.linear_transformations)
    if run.inputs is not None:
        seen = run.inputs.sampled(0)
    else:
        assert scen is not None, "the inputs see the whole sampled scenario"
        seen = sem.lagged(scen)
    del scen
    for inst in run.instances.values():
        inst.bind_inputs(driven, run.instances, seen, scen_cols)
    if run.inputs is not None:
        run.inputs.bind(run.instances, driven)
    del seen
    return LoopBlock(system, plan, run.instances) if plan.loops and system.algebraic_loops else None


def _grid(t0: float, h: float, n: int, first: int = 0) -> np.ndarray:
    """The communication points t_k = t0 + k h for k = first .. n (the same doubles for any
    ``first``)."""
    return t0 + np.arange(first, n + 1) * h


def simulate(
    system: System,
    plan: Plan,
    scenario: Scenario | None,
    n: int,
    start_values: dict[tuple[str, str], object],
    progress: bool = False,
    semantics: Semantics = HARNESS,
    sink: RecordFile | None = None,
) -> RunRecord:
    """Run the system for n steps from ``system.start_time``; never raises for FMU failures.

    A failure is returned as a record with ``status = 'failed'`` and the message; the rows
    recorded before it are kept. ``semantics`` couples the components as another master
    does (:mod:`.semantics`). With a ``sink`` the record streams into it (the returned
    record's ``sink``; unless an output is text): the caller opened it and closes it.
    """
    if semantics.coupling is not None and semantics.coupling != system.coupling:
        system = copy.copy(system)
        system.coupling = semantics.coupling
    h, t0 = system.step, system.start_time
    run = _Run()
    restore = _catch_signals(run)
    block = None
    try:
        block = _prepare_run(system, plan, run, scenario, n, semantics, sink)
        t_end = float(_grid(t0, h, n, first=n)[0])
        _initialize(system, run, t0, t_end, start_values, block, semantics.inputs_at_initialization)
        if semantics.connections_start_at_zero:
            for inst in run.instances.values():  # what the first step's connections carry
                for g in inst.out_groups:
                    g.view[:] = 0
        _step_loop(system, run, t0, h, n, progress, block)
    except SimulationError as exc:
        run.status, run.message = "failed", str(exc)
    finally:
        if block is not None:
            block.close()
        for inst in run.instances.values():
            inst.close(terminate=run.status != "failed")
        restore()
    return _record(run, plan)


def _record(run: _Run, plan: Plan) -> RunRecord:
    logs = {name: [m for _, m in inst.messages] for name, inst in run.instances.items()}
    rec = run.recorder
    columns = rec.columns if rec is not None else ["time"]
    sink = rec.sink if rec is not None else None
    if rec is not None and sink is not None:
        rec.flush()  # the rows recorded since the last segment
        data = np.empty((0, len(columns)))
    else:
        data = rec.data[: rec.rows] if rec is not None else np.empty((0, 1))
    return RunRecord(
        columns=columns,
        data=data,
        status=run.status,
        message=run.message,
        warnings=run.warnings,
        log=logs,
        loop_seconds=run.loop_seconds,
        loop_cpu_seconds=run.loop_cpu_seconds,
        units={c: plan.units.get(c, "") for c in columns[1:]},
        reported=run.reported,
        algebraic=run.algebraic,
        text={c: v[: rec.rows] for c, v in rec.text.items()} if rec is not None else {},
        sink=sink,
    )


def _progress(n: int, enabled: bool):
    if not enabled or not sys.stderr.isatty():
        return None
    try:
        from tqdm import tqdm  # noqa: PLC0415 (lazy: an optional dependency, only for a terminal)
    except ImportError:
        return None
    return tqdm(total=n, unit="step", desc="simulating", leave=False)
