"""Step-by-step use of a system from Python, on the engine of :func:`helicosim.harness.run`:
the same checks (:func:`.api.prepare`), the same instances, bindings, initialization and
record (:mod:`.master`), and each step the schedule of the master's loop (Gauss-Seidel in
the declared order, or Jacobi). Driven from the same scenario with no ``set`` in between, it
records what ``run`` records, bit for bit.

>>> from helicosim.harness.simulation import Simulation
>>> with Simulation("loop.toml", scenario="input.csv", params="rig", stop_time=10.0) as sim:
...     sim.initialize()
...     while not sim.done:
...         sim.step()
...         if sim.time >= 5.0:
...             sim.set("plant.F", 0.01)   # overrides the scenario from the next step on
...     df = sim.result().df

``set(name, value)`` overrides an input (whatever else drives it) from the next step on, or
``set(name, None)`` gives it back to its binding; ``get(name)`` reads the latest value of a
recorded column; ``state()`` and ``restore(state)`` save and restore every FMU's state (the
FMUs must support it: ``canGetAndSetFMUState``), the step counter and the record up to it.
"""

from __future__ import annotations

import time as _time
from dataclasses import dataclass
from typing import Any

import numpy as np

from helicosim.errors import HelicosimError, SimulationError
from helicosim.harness.api import RunResult, prepare
from helicosim.harness.engine import loop as master
from helicosim.harness.engine import schedule
from helicosim.harness.system.contract import fits


@dataclass(frozen=True)
class SimulationState:
    """A saved point of a :class:`Simulation`: its step and each instance's FMU state."""

    k: int
    fmu_states: dict
    overrides: dict


class Simulation:
    """A system stepped from Python (module doc). ``system`` is a system file or a loaded
    :class:`~helicosim.harness.system.System` (default: the application's shipped one);
    ``choices`` maps choice groups to options;
    ``scenario`` a CSV or shipped scenario name (optional); ``stop_time`` the end of the
    run (default: the scenario's end or the FMUs' default experiment)."""

    def __init__(
        self,
        system=None,
        scenario=None,
        choices: dict[str, str | None] | None = None,
        params: str | None = None,
        set_values=None,
        stop_time: float | None = None,
    ):
        self._master = master
        self.prep = prepare(
            system,
            scenario,
            choices,
            params,
            set_values,
            stop_time,
            metrics=False,
        )
        s = self.prep.system
        if self.prep.plan.loops:
            raise HelicosimError(
                "Simulation: systems with algebraic loops run with helicosim.run (step by step: not supported)"
            )
        self.h, self.t0, self.n = s.step, self.prep.t0, self.prep.n
        self.jacobi = s.coupling == "jacobi"
        self._run: Any = None  # the engine's run state (engine.loop._Run) once initialized
        self._order: list = []
        self._overrides: dict[tuple[str, str], object] = {}
        self.k = 0  # steps done
        self.status = "created"
        self.message = ""
        self.warnings: list[str] = []

    # -- life cycle ----------------------------------------------------------------------
    def initialize(self) -> None:
        """Instantiate, bind and initialize every component (row 0 of the record)."""
        m = self._master
        if self._run is not None:
            raise HelicosimError("Simulation.initialize: already initialized")
        prep, s = self.prep, self.prep.system
        grid = self.t0 + np.arange(self.n + 1) * self.h
        scen_cols = prep.scenario.columns if prep.scenario is not None else []
        scen = prep.scenario.sample(grid) if prep.scenario is not None else np.zeros((self.n + 1, 0))
        run = self._run = m._Run()
        try:
            m._instantiate(s, prep.plan, run)
            run.recorder = m.Recorder(grid, run.instances, scen_cols, scen)
            driven = m.bindings(prep.plan, scen_cols)
            for inst in run.instances.values():
                inst.bind_inputs(driven, run.instances, scen, scen_cols)
            m._initialize(s, run, self.t0, float(grid[-1]), prep.values)
        except BaseException:
            self._fail("initialization")
            raise
        self._order = [run.instances[name] for name in s.order]
        self.status = "running"

    def step(self, n: int = 1) -> int:
        """``n`` communication steps (fewer when the run ends); returns the steps done.
        The run ends at its stop time, when an FMU terminates it (status ``terminated``),
        or on a Discard (``incomplete``); an Error raises :class:`SimulationError`."""
        self._require("step")
        done = 0
        while done < n and self.status == "running":
            if self.k >= self.n:
                self.status = "complete"
                break
            self._one_step()
            done += 1
        if self.status == "running" and self.k >= self.n:
            self.status = "complete"
        return done

    def _one_step(self) -> None:
        run, k = self._run, self.k
        t = self.t0 + k * self.h
        wall, cpu = _time.perf_counter(), _time.thread_time()
        try:
            if schedule.step(run, self._order, k, t, self.h, self.jacobi, push=self._push):
                self.k = k + 1
            else:
                self._after_stop(k)
        except SimulationError as exc:
            self.status, self.message = "failed", str(exc)
            self._fail("step")
            raise
        finally:
            run.loop_seconds += _time.perf_counter() - wall
            run.loop_cpu_seconds += _time.thread_time() - cpu
            self.warnings = list(run.warnings)

    def _after_stop(self, k: int) -> None:
        run = self._run
        self.status, self.message = run.status, run.message
        if run.status == "terminated":
            self.k = k + 1

    def _push(self, inst, k: int, t: float) -> None:
        inst.push_inputs(k, t)
        for (comp, var), value in self._overrides.items():
            if comp == inst.name:
                inst.set_value(var, value)

    def close(self) -> None:
        """Terminate and free every instance (also after a failure); idempotent."""
        if self._run is not None:
            for inst in self._run.instances.values():
                inst.close(terminate=self.status != "failed")
            self._run.instances = {}
        if self.status in ("created", "running"):
            self.status = "closed"

    def _fail(self, where: str) -> None:
        if self._run is not None:
            for inst in self._run.instances.values():
                inst.close(terminate=False)
            self._run.instances = {}

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    # -- values --------------------------------------------------------------------------
    @property
    def time(self) -> float:
        """The time of the latest recorded row [s]."""
        self._require("time", running=False)
        return float(self._run.recorder.data[self._run.recorder.rows - 1, 0])

    @property
    def done(self) -> bool:
        return self.status not in ("created", "running") or self.k >= self.n

    @property
    def columns(self) -> list[str]:
        self._require("columns", running=False)
        return list(self._run.recorder.columns)

    def get(self, name: str) -> float:
        """The latest recorded value of column ``name`` (``component.variable`` or
        ``scenario.column``)."""
        self._require("get", running=False)
        rec = self._run.recorder
        if name not in rec.columns:
            raise HelicosimError(
                f"Simulation.get: no recorded column {name!r} (columns: {', '.join(rec.columns)})"
            )
        return float(rec.data[rec.rows - 1, rec.columns.index(name)])

    def set(self, name: str, value) -> None:
        """Override input ``component.variable`` with ``value`` from the next step on (None:
        back to its scenario column or connection)."""
        self._require("set")
        comp, _, var = name.partition(".")
        inst = self._run.instances.get(comp)
        v = inst._vars.get(var) if inst is not None else None
        if v is None or v.causality != "input":
            raise HelicosimError(f"Simulation.set: {name!r} is not an input of a component of the system")
        if value is None:
            self._overrides.pop((comp, var), None)
            return
        if not fits(v.type, value):
            raise HelicosimError(f"Simulation.set: {name} = {value!r} is not a valid {v.type}")
        self._overrides[(comp, var)] = value

    # -- FMU state -----------------------------------------------------------------------
    def state(self) -> SimulationState:
        """Every FMU's state, the step and the overrides (``restore`` goes back to it)."""
        self._require("state")
        states = {}
        for name, inst in self._run.instances.items():
            try:
                states[name] = inst.fmu.getFMUState()
            except Exception as exc:  # noqa: BLE001 - fmpy raises on an FMU that cannot
                raise SimulationError(
                    f"{name}: getFMUState failed ({exc}); the FMU may not support saving its state"
                ) from None
        return SimulationState(self.k, states, dict(self._overrides))

    def restore(self, saved: SimulationState) -> None:
        """Back to ``saved``: every FMU's state, the step, the overrides; later rows are
        dropped from the record and the outputs are read again."""
        self._require("restore", running=False)
        for name, inst in self._run.instances.items():
            inst.fmu.setFMUState(saved.fmu_states[name])
            inst.pull_outputs(self.t0 + saved.k * self.h)
        self.k = saved.k
        self._overrides = dict(saved.overrides)
        self._run.recorder.rows = saved.k + 1
        self._run.recorder.data[saved.k + 1 :, 1 : 1 + self._n_outputs()] = np.nan
        self.status, self.message = "running", ""

    def free(self, saved: SimulationState) -> None:
        """Free the FMU states of ``saved``."""
        for name, st in saved.fmu_states.items():
            inst = self._run.instances.get(name) if self._run else None
            if inst is not None:
                inst.fmu.freeFMUState(st)

    def _n_outputs(self) -> int:
        return sum(len(inst.output_names) for inst in self._run.instances.values())

    # -- results -------------------------------------------------------------------------
    def result(self):
        """The record so far as a :class:`~helicosim.harness.api.RunResult` (no metrics)."""
        self._require("result", running=False)
        rec = self._run.recorder
        return RunResult(
            columns=list(rec.columns),
            data=rec.data[: rec.rows].copy(),
            metrics={},
            manifest={"status": self.status, "steps": self.k, "message": self.message},
            status="complete" if self.status == "running" and self.k >= self.n else self.status,
            message=self.message,
            warnings=list(self.warnings),
            text={c: v[: rec.rows] for c, v in rec.text.items()},
        )

    def _require(self, what: str, running: bool = True) -> None:
        if self._run is None:
            raise HelicosimError(f"Simulation.{what}: call initialize() first")
        if running and self.status not in ("running", "complete", "terminated", "incomplete"):
            raise HelicosimError(f"Simulation.{what}: the simulation is {self.status}")
