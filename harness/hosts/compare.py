"""``helicosim compare SCENARIO --masters ...``: one scenario through several masters.

Masters and their coupling semantics:

- ``helicosim``: the harness as the system file says (Gauss-Seidel in the declared order:
  each component steps with the latest outputs of those stepped before it);
- ``helicosim-jacobi``: the harness with Jacobi coupling: every component steps from the
  outputs at t, so each sees the other one step late;
- ``libcosim``: libcosimpy's fixed-step algorithm (Jacobi; time kept in integer
  nanoseconds), the scenario set by an override manipulator before each step;
- ``fmpy-ssp``: ``fmpy.ssp.simulate_ssp`` on the system exported as SSP: Jacobi as well, but
  its connectors start at 0 (the first step sees no component's outputs), the
  scenario reaches the components one step late, and it applies no linear transformation.

For each master and each recorded signal it prints the largest difference from the
harness, and for the Jacobi-type masters the largest difference from ``helicosim-jacobi``,
the harness run with the same semantics. A difference is labelled ``explained`` when the
master's semantics account for it: ``helicosim-jacobi`` (the one-step delay itself),
``libcosim`` within every signal's tolerance of ``helicosim-jacobi``, ``fmpy-ssp`` within
every signal's tolerance of the harness's instances run by the engine with fmpy's
semantics (:data:`~helicosim.harness.engine.semantics.FMPY_SSP`); anything
else is ``FLAGGED``. It writes ``compare.json`` and ``compare.png`` (one signal under every
master, and the differences).

Tolerances are per signal: two runs agree on a signal when at every row
``|x - x_ref| <= atol + rtol * max|x_ref|``, the largest magnitude of the reference run's
signal over the whole run. The defaults (``ATOL`` 1e-9 in the signal's unit, ``RTOL`` 1e-9)
pass masters that agree to rounding (an integer-nanosecond clock, as libcosim's, leaves
differences of a few 1e-9 on signals of several units) and flag an offset of 1e-6 on any
signal of the loop; ``rtol``/``atol`` and per-signal
``tolerances`` override them.
"""

from __future__ import annotations

import copy
import importlib.util
import json
import math
import subprocess
import sys
import tempfile
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from helicosim import figures
from helicosim.errors import HelicosimError
from helicosim.harness import composition
from helicosim.harness.api import Prepared, RunResult, prepare, run
from helicosim.harness.engine import outputs
from helicosim.harness.engine.loop import simulate
from helicosim.harness.engine.semantics import FMPY_SSP
from helicosim.harness.system.contract import Plan
from helicosim.harness.system.load import load_system
from helicosim.harness.system.model import System
from helicosim.pathrule import export, holds_out_lock

SEMANTICS = {
    "helicosim": "the system's coupling as its file says (by default Gauss-Seidel in the declared order)",
    "helicosim-jacobi": "Jacobi: every component steps from the outputs at t (one-step delay between components)",
    "libcosim": "libcosim fixed-step (Jacobi; integer-nanosecond time); scenario by override manipulator",
    "fmpy-ssp": "fmpy.ssp.simulate_ssp: Jacobi; connectors start at 0; scenario one step late; "
    "no linear transformations",
}
RTOL = 1e-9  # [1] of the reference signal's largest magnitude over the run
ATOL = 1e-9  # [signal unit]


@dataclass(frozen=True)
class Tolerance:
    """How far a signal may be from its reference: ``atol + rtol * max|reference|``."""

    rtol: float = RTOL
    atol: float = ATOL

    def limit(self, reference: np.ndarray) -> float:
        peak = float(np.nanmax(np.abs(reference))) if reference.size and np.isfinite(reference).any() else 0.0
        return self.atol + self.rtol * peak


def parse_tolerances(items: list[str] | None) -> dict[str, Tolerance]:
    """``SIGNAL=RTOL,ATOL`` items (``comp.x=1e-8,1e-9``) as {signal: Tolerance}; a bad item
    is an input error naming it."""
    out = {}
    for item in items or []:
        name, sep, values = item.partition("=")
        parts = values.split(",")
        try:
            if not sep or not name.strip() or len(parts) != 2:
                raise ValueError
            rtol, atol = float(parts[0]), float(parts[1])
            if not (math.isfinite(rtol) and math.isfinite(atol) and rtol >= 0 and atol >= 0):
                raise ValueError
        except ValueError:
            raise HelicosimError(
                f"--tolerance {item!r}: expected SIGNAL=RTOL,ATOL with two finite numbers >= 0 "
                "(e.g. comp.x=1e-8,1e-9)"
            ) from None
        out[name.strip()] = Tolerance(rtol, atol)
    return out


def agreement(data: np.ndarray, ref: np.ndarray, columns: list[str], tolerance) -> dict:
    """Per signal of ``columns``: the largest |data - ref|, its tolerance, and whether it
    is within it (a NaN where the reference has a number, or the reverse, is not).
    ``tolerance`` is a :class:`Tolerance` or a function of the column giving one."""
    tol_of = tolerance if callable(tolerance) else (lambda _c: tolerance)
    out = {}
    for j, col in enumerate(columns):
        a, b = data[:, j], ref[:, j]
        nan_mismatch = bool(np.any(np.isnan(a) != np.isnan(b)))
        diff = np.abs(a - b)
        worst = float(np.nanmax(diff)) if np.isfinite(diff).any() else 0.0
        limit = tol_of(col).limit(b)
        out[col] = {"max_abs_diff": worst, "tolerance": limit, "within": worst <= limit and not nan_mismatch}
    return out


def _child(master: str, spec: dict, tmp: Path) -> np.ndarray:
    spec_path, out = tmp / f"{master}.json", tmp / f"{master}.npy"
    spec_path.write_text(json.dumps(spec))
    proc = subprocess.run(
        [sys.executable, "-m", "helicosim.harness.hosts.others", master, str(spec_path), str(out)],
        capture_output=True,
        text=True,
        timeout=1800,
    )
    if proc.returncode != 0 or not out.is_file():
        last = (proc.stderr.strip().splitlines() or [f"exit code {proc.returncode}"])[-1]
        raise HelicosimError(f"{master}: {last}")
    return np.load(out)


#: the files a comparison writes into its folder (the only ones it replaces)
OUT_FILES = frozenset({"compare.json", "compare.png"})


def _check_out(out: Path) -> None:
    """A comparison's folder: absent, or a folder holding nothing but an earlier comparison's
    files; raises HelicosimError naming it (the folder's lock has refused a file, a symbolic
    link and a place where nothing can be written)."""
    if out.is_dir():
        foreign = outputs.foreign_files(out, OUT_FILES)
        if foreign:
            raise HelicosimError(
                f"--out {out}: holds files that are not a comparison's ({', '.join(foreign[:5])}); "
                "choose another folder"
            )


@holds_out_lock  # one comparison at a time writes into a folder
def compare(
    scenario,
    masters: list[str],
    system=None,
    choices: dict[str, str | None] | None = None,
    params: str | None = None,
    stop_time: float | None = None,
    out: Path | None = Path("out/compare"),
    rtol: float = RTOL,
    atol: float = ATOL,
    tolerances: dict[str, Tolerance] | None = None,
    plot: Sequence[str] = (),
    ssp_writer: Callable[..., Path] | None = None,
) -> dict:
    """Run ``scenario`` through ``masters`` and label their differences (module doc);
    ``rtol``/``atol`` for every signal, ``tolerances`` per signal (``{"comp.x":
    Tolerance(1e-8, 1e-9)}``) over them. ``compare.png`` shows the first signal of
    ``plot`` that is recorded (else the first recorded signal). ``ssp_writer(system,
    target, params=...)`` writes the SSP file fmpy's SSP master runs (the exchange room's
    ``export_ssp``; without it ``fmpy-ssp`` is not run)."""
    unknown = [m for m in masters if m not in SEMANTICS]
    if unknown:
        raise HelicosimError(f"--masters: unknown {', '.join(unknown)} (known: {', '.join(SEMANTICS)})")
    if not masters:
        raise HelicosimError(f"--masters: names no master (known: {', '.join(SEMANTICS)})")
    twice = sorted({m for m in masters if masters.count(m) > 1})
    if twice:
        raise HelicosimError(f"--masters: {', '.join(twice)} given twice")
    if not (math.isfinite(rtol) and math.isfinite(atol) and rtol >= 0 and atol >= 0):
        raise HelicosimError(f"--rtol {rtol:g} / --atol {atol:g}: tolerances must be finite numbers >= 0")
    if out is not None:
        _check_out(Path(out).absolute())
    ctx = _Context.make(scenario, system, choices, params, stop_time)
    unknown = sorted(set(tolerances or {}) - set(ctx.columns))
    if unknown:
        raise HelicosimError(
            f"--tolerance: no recorded signal {', '.join(unknown)} (signals: {', '.join(ctx.columns)})"
        )
    default = Tolerance(rtol, atol)
    tol_of = {c: (tolerances or {}).get(c, default) for c in ctx.columns}.__getitem__
    runs, notes = _other_masters(ctx, masters, ssp_writer)
    result: dict = {
        "scenario": str(scenario),
        "system": str(ctx.system.path),
        "steps": ctx.n,
        "masters": {},
        "columns": ctx.columns,
        "tolerances": {c: {"rtol": tol_of(c).rtol, "atol": tol_of(c).atol} for c in ctx.columns},
    }
    for m in masters:
        entry = {"semantics": SEMANTICS[m]}
        if m in runs:
            entry.update(_entry(m, runs, ctx, tol_of))
        else:
            entry["note"] = notes.get(m, "not run")
        result["masters"][m] = entry
    if out is not None:
        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)

        def write_json(tmp: Path) -> None:
            tmp.write_text(json.dumps(result, indent=2))

        export(out / "compare.json", write_json)
        shown = {k: v for k, v in runs.items() if k in masters or k == "helicosim"}
        _figure(out / "compare.png", ctx.base.data[1:, 0], ctx.columns, shown, plot)
        result["out"] = str(out)
    return result


@dataclass
class _Context:
    """What every master's run of one comparison shares: the system, its plan, the start
    values, the harness's two runs and the recorded signals compared."""

    system: System
    system_path: Path
    plan: Plan
    values: dict
    params: str | None
    base: RunResult
    jacobi: RunResult
    columns: list[str]
    prepared: Prepared

    @classmethod
    def make(cls, scenario, system, choices, params, stop_time) -> _Context:
        system_path = Path(system or composition.current().shipped_system())
        sys_ = load_system(system_path)
        jac = copy.copy(sys_)
        jac.coupling = "jacobi"
        kw = dict(choices=choices, params=params, stop_time=stop_time, raise_on_failure=True)
        window = _window(sys_, scenario, stop_time)
        base = run(scenario, system=sys_, **kw, window=window)
        jacobi = run(scenario, system=jac, **kw, window=window)
        prep = prepare(sys_, scenario, choices, params, None, stop_time, metrics=False)
        columns = [c for c in base.columns[1:] if not c.startswith("scenario.")]
        return cls(sys_, system_path, prep.plan, prep.values, params, base, jacobi, columns, prep)

    @property
    def n(self) -> int:
        return len(self.base.data) - 1

    def harness(self, record) -> np.ndarray:
        """The compared signals of a harness record after every step."""
        return record.data[1:, [record.columns.index(c) for c in self.columns]]


def _other_masters(ctx: _Context, masters: list[str], ssp_writer) -> tuple[dict, dict]:
    """{master: outputs after every step} of the masters run, and notes on those not run."""
    runs = {"helicosim": ctx.harness(ctx.base), "helicosim-jacobi": ctx.harness(ctx.jacobi)}
    notes: dict[str, str] = {}
    fmi3 = [c for c, md in ctx.plan.descriptions.items() if str(md.fmiVersion).startswith("3")]
    converting = [
        f"{ln.src}.{ln.src_var} -> {ln.dst}.{ln.dst_var}"
        for ln in ctx.plan.links
        if (ln.gain, ln.offset) != (1.0, 0.0)
    ]
    others = [m for m in masters if m not in runs]
    if not others:
        return runs, notes
    spec = _spec(ctx)
    with tempfile.TemporaryDirectory(prefix="helicosim_compare_") as tmp:
        for m in others:
            if fmi3:
                notes[m] = f"not run: it supports FMI 2.0 components only ({', '.join(fmi3)} are FMI 3.0)"
            elif m == "libcosim" and importlib.util.find_spec("libcosimpy") is None:
                notes[m] = "not run: libcosimpy is not installed (pip install libcosimpy)"
            elif m == "libcosim" and converting:
                notes[m] = f"not run: its connections convert no units ({converting[0]})"
            elif m == "libcosim":
                runs[m] = _child("libcosim", {**spec, "rows": spec["linked_rows"]}, Path(tmp))
            elif ssp_writer is None:
                notes[m] = "not run: no SSP writer was given to write the system as SSP"
            else:
                spec["ssp"] = str(ssp_writer(ctx.system_path, Path(tmp) / "system.ssp", params=ctx.params))
                runs[m] = _child("fmpy-ssp", spec, Path(tmp))
                runs["fmpy-semantics"] = fmpy_semantics(ctx)
    return runs, notes


def _spec(ctx: _Context) -> dict:
    """The child masters' specification (:mod:`.others`) of the compared run."""
    base, plan, sys_ = ctx.base, ctx.plan, ctx.system
    vr = {c: {v.name: v for v in md.modelVariables} for c, md in plan.descriptions.items()}
    scen_cols = {
        c: base.columns.index(f"scenario.{c}")
        for c in sys_.scenario_inputs
        if f"scenario.{c}" in base.columns
    }
    links = [(col, ln) for col, lks in plan.scenario_links.items() for ln in lks if col in scen_cols]
    inputs = [(ln.dst, ln.dst_var, col) for col, ln in links]
    rows = base.data[: ctx.n, [scen_cols[col] for col, _ in links]]
    linked = rows.copy()
    for i, (_, ln) in enumerate(links):  # a scenario link's factor and offset, as the harness applies them
        if (ln.gain, ln.offset) != (1.0, 0.0):
            linked[:, i] = linked[:, i] * ln.gain + ln.offset
    observed = [c.split(".", 1) for c in ctx.columns]
    return {
        "step": sys_.step,
        "steps": ctx.n,
        "slaves": {c: str(comp.fmu) for c, comp in sys_.components.items()},
        "connections": [
            [ln.src, vr[ln.src][ln.src_var].valueReference, ln.dst, vr[ln.dst][ln.dst_var].valueReference]
            for ln in plan.links
        ],
        "start": [[c, vr[c][v].valueReference, vr[c][v].type, val] for (c, v), val in ctx.values.items()],
        "inputs": [[c, vr[c][v].valueReference] for c, v, _ in inputs],
        "columns": [col for _, _, col in inputs],
        "rows": rows.tolist(),  # the scenario's (fmpy's SSP master applies no linear transformation)
        "linked_rows": linked.tolist(),  # what each input gets (libcosim's override manipulator sets them)
        "observe": [[c, vr[c][v].valueReference] for c, v in observed],
        "observe_names": ctx.columns,
        "parameters": {f"{c}.{v}": val for (c, v), val in ctx.values.items()},
    }


def fmpy_semantics(ctx: _Context) -> np.ndarray:
    """The loop ``fmpy.ssp.simulate_ssp`` runs, by the engine on the harness's own FMU
    instances (:data:`~helicosim.harness.engine.semantics.FMPY_SSP`): the outputs after
    every step, as fmpy records them."""
    prep = ctx.prepared
    rec = simulate(prep.system, prep.plan, prep.scenario, prep.n, prep.values, semantics=FMPY_SSP)
    if rec.status != "complete":
        raise HelicosimError(f"the run under fmpy's semantics did not complete: {rec.message}")
    return ctx.harness(rec)


def _entry(m: str, runs: dict, ctx: _Context, tol_of) -> dict:
    """The differences of master ``m`` from the harness and its label."""
    data = runs[m]
    columns = ctx.columns
    vs_base = np.nanmax(np.abs(data - runs["helicosim"]), axis=0)
    entry: dict = {"max_abs_diff_vs_helicosim": dict(zip(columns, map(float, vs_base), strict=True))}
    if m == "helicosim":
        entry["label"] = "reference"
        return entry
    if m == "helicosim-jacobi":
        same = ctx.system.coupling == "jacobi"
        entry["label"] = "same as helicosim" if same else "explained: Jacobi's one-step delay"
        return entry
    vs_j = agreement(data, runs["helicosim-jacobi"], columns, tol_of)
    entry["max_abs_diff_vs_helicosim_jacobi"] = {c: a["max_abs_diff"] for c, a in vs_j.items()}
    worst = max(a["max_abs_diff"] for a in vs_j.values())
    # the comparison that decides the label: against the same semantics run by the harness
    check = vs_j
    if m == "fmpy-ssp":
        check = agreement(data, runs["fmpy-semantics"], columns, tol_of)
        entry["max_abs_diff_vs_its_semantics"] = {c: a["max_abs_diff"] for c, a in check.items()}
    entry["tolerance"] = {c: a["tolerance"] for c, a in check.items()}
    beyond = [c for c, a in check.items() if not a["within"]]
    entry["beyond_tolerance"] = beyond
    entry["label"] = _label(m, worst, check, beyond)
    return entry


def _label(m: str, worst: float, check: dict, beyond: list[str]) -> str:
    if m == "libcosim" and not beyond:
        return f"explained: same semantics as helicosim-jacobi (agrees to {worst:.2g}, within every signal's tolerance)"
    if m == "fmpy-ssp" and not beyond:
        sem = max(a["max_abs_diff"] for a in check.values())
        return (
            f"explained: differs from helicosim-jacobi by up to {worst:.3g}, and equals the harness's "
            f"FMU instances run with fmpy's semantics to {sem:.2g} (within every signal's tolerance)"
        )
    what = "its semantics run by the harness" if m == "fmpy-ssp" else "helicosim-jacobi"
    shown = ", ".join(
        f"{c} ({check[c]['max_abs_diff']:.3g} > {check[c]['tolerance']:.3g})" for c in beyond[:3]
    )
    more = f" and {len(beyond) - 3} more" if len(beyond) > 3 else ""
    return f"FLAGGED: differs from {what} beyond tolerance in {shown}{more}"


def _window(sys_, scenario, stop_time):
    """The runs' metric window (the metrics are not compared): the system's for a whole
    scenario, the whole run when it is cut short."""
    return None if stop_time is None else (sys_.start_time, stop_time)


def plotted(columns: list[str], plot: Sequence[str]) -> str:
    """The signal ``compare.png`` shows: the first of ``plot`` recorded, else the first column."""
    return next((c for c in plot if c in columns), columns[0])


def _figure(path: Path, t, columns, runs, plot: Sequence[str] = ()) -> None:
    col = plotted(columns, plot)
    j = columns.index(col)
    fig, (a, b) = figures.subplots(2, 1, figsize=(8, 5.5), sharex=True)
    for i, (m, data) in enumerate(runs.items()):
        a.plot(t, data[:, j], label=m, lw=1, color=f"C{i}")
        if m != "helicosim":
            diff = np.maximum(np.abs(data[:, j] - runs["helicosim"][:, j]), 1e-18)
            b.semilogy(t, diff, label=m, lw=1, color=f"C{i}")
    a.set_ylabel(col)
    a.legend(fontsize=8)
    a.grid(alpha=0.3)
    b.set_ylabel(f"|{col} - helicosim|")
    b.set_xlabel("time [s]")
    if len(runs) > 1:  # one master alone: no difference drawn, no legend
        b.legend(fontsize=8)
    b.grid(alpha=0.3)
    figures.save(fig, path, dpi=110)


def text(result: dict) -> str:
    lines = [f"compare: {result['scenario']} on {Path(result['system']).name}, {result['steps']} steps"]
    for m, e in result["masters"].items():
        lines.append(f"  {m}: {e['semantics']}")
        if "note" in e:
            lines.append(f"    {e['note']}")
            continue
        lines.append(f"    {e['label']}")
        if m == "helicosim":
            continue
        d = e["max_abs_diff_vs_helicosim"]
        dj = e.get("max_abs_diff_vs_helicosim_jacobi")
        tol = e.get("tolerance")
        beyond = set(e.get("beyond_tolerance", []))
        for c in result["columns"]:
            extra = f"   vs helicosim-jacobi {dj[c]:.3g}" if dj else ""
            if tol:
                extra += f"   tolerance {tol[c]:.3g}" + ("  BEYOND" if c in beyond else "")
            lines.append(f"      {c:<24} max |diff| vs helicosim {d[c]:.3g}{extra}")
    return "\n".join(lines)
