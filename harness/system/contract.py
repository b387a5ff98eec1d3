"""Contract check: do the components of a system fit together? (before any step)

From the model descriptions alone: every named port exists, outputs feed inputs, types
match, units match or convert (through each FMU's own unit definitions, e.g. deg <-> rad),
each input is driven at most once, start values name existing variables, the metrics name
recorded columns. Real, Integer, Boolean and Enumeration variables are supported, and FMI 3.0's
Float32, Int8-UInt64 (Enumeration as Int64); String, Binary and Clock variables are listed
by name as not supported (they are neither recorded nor driven), a Model Exchange FMU as
not supported. Undriven
inputs and unused outputs are listed. All problems are collected, each naming component and
variable, and reported at once.
"""

from __future__ import annotations

import copy
import math
import os
import pickle
import sys
import zipfile
from dataclasses import dataclass, field, replace
from pathlib import Path
from xml.etree import ElementTree as ET

import fmpy
from fmpy import read_model_description
from fmpy.model_description import ModelDescription

from helicosim.errors import ContractError, SystemFileError
from helicosim.filehash import file_key, sha256_file
from helicosim.harness.fmi.types import FMI3_NAMES, FMI3_NUMERIC, FMI3_TYPES, INT_RANGES, integer_problem
from helicosim.paths import cache_dir, keep_in_cache

from .load import load_parameter_set
from .model import System
from .probe import binary_platform, binary_problems


@dataclass
class Link:
    """A resolved transfer: dst = gain * src + offset."""

    src: str
    src_var: str
    dst: str
    dst_var: str
    gain: float = 1.0
    offset: float = 0.0


@dataclass
class Plan:
    """What a run needs from the check: resolved links with their unit conversions, the
    model descriptions, and the units, types and base-unit conversions of every variable."""

    links: list[Link] = field(default_factory=list)
    scenario_links: dict[str, list[Link]] = field(default_factory=dict)  # column -> its inputs
    descriptions: dict = field(default_factory=dict)  # component -> fmpy ModelDescription
    units: dict[str, str] = field(default_factory=dict)  # "comp.var" -> unit
    to_base: dict[str, tuple[float, float]] = field(default_factory=dict)  # "comp.var" -> (factor, offset)
    types: dict[str, str] = field(default_factory=dict)  # "comp.var" -> FMI type
    error_factor: float = 1.0  # SI base unit -> metrics.error_unit
    scenario_types: dict[str, str] = field(default_factory=dict)  # column -> FMI type it drives
    loops: list[list[str]] = field(default_factory=list)  # algebraic loops: their "comp.var" members


@dataclass
class Report:
    """The problems a check found (and what it lists for information), beside the plan."""

    problems: list[str] = field(default_factory=list)
    undriven_inputs: list[str] = field(default_factory=list)
    unused_outputs: list[str] = field(default_factory=list)
    unsupported: list[str] = field(default_factory=list)  # not recorded or driven (String inputs, Clocks)
    text_outputs: list[str] = field(default_factory=list)  # String/Binary outputs: recorded as text only
    plan: Plan = field(default_factory=Plan)

    @property
    def ok(self) -> bool:
        return not self.problems

    def text(self) -> str:
        lines = []
        if self.problems:
            lines.append(f"{len(self.problems)} problem(s):")
            lines += [f"  - {p}" for p in self.problems]
        else:
            lines.append(
                f"contract OK: {len(self.plan.links)} connection(s), "
                f"{sum(len(v) for v in self.plan.scenario_links.values())} scenario input(s)"
            )
        if self.undriven_inputs:
            lines.append("inputs not driven (keep their start values): " + ", ".join(self.undriven_inputs))
        if self.unused_outputs:
            lines.append("outputs not connected (recorded only): " + ", ".join(self.unused_outputs))
        if self.text_outputs:
            lines.append(
                "outputs recorded as text only (strings.csv; not connectable, no metrics): "
                + ", ".join(f"{k} ({self.plan.types.get(k, '?')})" for k in self.text_outputs)
            )
        if self.unsupported:
            lines.append(
                "variables of a type not supported (not recorded, not driven): "
                + ", ".join(f"{k} ({self.plan.types.get(k, '?')})" for k in self.unsupported)
            )
        return "\n".join(lines)


def _unit_info(md, unit_name: str | None):
    """(exponents, factor, offset) of a unit in a model description, or None."""
    if not unit_name:
        return None
    for u in md.unitDefinitions:
        if u.name == unit_name:
            b = u.baseUnit
            if b is None:
                return ((), 1.0, 0.0)
            exps = tuple(getattr(b, k, 0) or 0 for k in ("kg", "m", "s", "A", "K", "mol", "cd", "rad"))
            return (exps, float(b.factor or 1.0), float(b.offset or 0.0))
    return None


def _error_factor(mds: dict, unit: str) -> float | None:
    """Factor from an SI base unit to ``unit``: a unit of that name (``deg``: BaseUnit rad,
    factor pi/180), or a display unit of that name of a unit that is its own base (``rad``)."""
    for md in mds.values():
        for u in md.unitDefinitions:
            b = u.baseUnit
            if u.name == unit and b is not None and (b.offset or 0.0) == 0.0 and b.factor:
                return 1.0 / float(b.factor)
            if b is not None and float(b.factor or 1.0) == 1.0 and float(b.offset or 0.0) == 0.0:
                for d in u.displayUnits:
                    if d.name == unit and d.factor:
                        return float(d.factor)
    return None


def driven_inputs(plan: Plan, columns) -> dict[tuple[str, str], str]:
    """{(component, input): what drives it}: a connection, or one of the scenario ``columns``
    present in a run (an input an absent optional column would drive keeps its start value)."""
    driven = {
        (ln.dst, ln.dst_var): f"the connection {ln.src}.{ln.src_var} -> {ln.dst}.{ln.dst_var}"
        for ln in plan.links
    }
    for col in columns:
        for ln in plan.scenario_links.get(col, []):
            driven[(ln.dst, ln.dst_var)] = f"the scenario column '{col}'"
    return driven


def driven_start_problems(plan: Plan, values, columns, source: str) -> list[str]:
    """Start values (``source`` names where they come from) of inputs a connection or a
    present scenario column drives: overwritten at every step, they would do nothing."""
    driven = driven_inputs(plan, columns)
    return [
        f"{source} {c}.{v}: the input is driven by {driven[(c, v)]}; its start value would be "
        "overwritten at every step"
        for (c, v) in values
        if (c, v) in driven
    ]


def _parameter_set_problems(rep: Report, system: System) -> None:
    """Every parameter set of the system: file, TOML, names, causality, type and range, and
    no input a connection or a column every scenario has drives."""
    for name in system.parameter_sets:
        try:
            values = load_parameter_set(system, name)
        except SystemFileError as exc:
            rep.problems.append(f"parameter set '{name}': {exc}")
            continue
        source = f"{system.parameter_sets[name]} (parameter set {name!r})"  # the file, as the user wrote it
        rep.problems += start_value_problems(rep.plan, system, values, source)
        rep.problems += driven_start_problems(rep.plan, values, system.required_columns, source + ":")


#: variable types the master records and drives
SUPPORTED_TYPES = ("Real", "Integer", "Enumeration", "Boolean", *FMI3_NUMERIC)


def record_columns(plan: Plan, scenario_columns) -> list[str]:
    """The columns of a run's record: time, every output of a type the master records
    (:data:`SUPPORTED_TYPES`; String and Binary outputs go to strings.csv), then
    ``scenario.<column>`` for each of ``scenario_columns``."""
    outputs = [
        f"{name}.{v.name}"
        for name, md in plan.descriptions.items()
        for v in md.modelVariables
        if v.causality == "output" and v.type in SUPPORTED_TYPES
    ]
    return ["time", *outputs, *(f"scenario.{c}" for c in scenario_columns)]


def _shown(md, fmi_type: str) -> str:
    """A variable type by the name its FMU's FMI version gives it (FMI 3.0: Float64, Int32)."""
    if str(md.fmiVersion).startswith("3"):
        return FMI3_NAMES.get(fmi_type, fmi_type)
    return fmi_type


def read_description(path):
    """fmpy's model description of an FMI 2.0 or 3.0 FMU; FMI 3.0 Float64, Int32 and Boolean
    variables carry the type names Real, Integer and Boolean (``fmiVersion`` tells which
    API the master calls). Read once a process per FMU content
    (:func:`~helicosim.filehash.file_key`): the runs of a sweep or suite share it; nothing
    changes it. Across
    processes the cache keeps fmpy's reading of an FMU file by its bytes' SHA-256
    (``<cache>/descriptions``, pickled, per fmpy and Python version): a command then
    neither parses the XML nor loads lxml."""
    key = file_key(path)
    if key is None:
        return _read_description(path)
    md = _DESCRIPTIONS.get(key)
    if md is None:
        md = _DESCRIPTIONS[key] = _read_description(path)
        while len(_DESCRIPTIONS) > 32:
            del _DESCRIPTIONS[next(iter(_DESCRIPTIONS))]
    return md


#: model descriptions by their FMU's :func:`~helicosim.filehash.file_key`
_DESCRIPTIONS: dict[tuple, object] = {}


def _read_description(path):
    try:
        digest = sha256_file(path) if os.path.isfile(path) else None  # the manifest's: remembered
    except OSError:
        digest = None  # fmpy's reading words the problem
    md = _kept_description(digest) if digest is not None else None
    if md is None:
        md = read_model_description(str(path))
        if digest is not None:
            _keep_description(digest, md)
    if str(md.fmiVersion).startswith("3"):
        for v in md.modelVariables:
            v.type = FMI3_TYPES.get(v.type, v.type)
    return md


#: model descriptions the cache keeps (the most recent)
_KEPT_DESCRIPTIONS = 64


def _description_path(digest: str) -> Path:
    """Where the cache keeps fmpy's model description of the FMU whose bytes have SHA-256
    ``digest``, as this fmpy and this Python pickle it."""
    name = f"{digest}-fmpy{fmpy.__version__}-py{sys.version_info[0]}{sys.version_info[1]}.pickle"
    return cache_dir() / "descriptions" / name


def _kept_description(digest: str):
    """fmpy's model description of an FMU read before (any process), or None."""
    try:
        with open(_description_path(digest), "rb") as f:
            md = pickle.load(f)  # the user's own cache, written by _keep_description
    except Exception:  # noqa: BLE001 - a missing, damaged or foreign entry: read the FMU
        return None
    return md if isinstance(md, ModelDescription) else None


def _keep_description(digest: str, md) -> None:
    """Keep ``md`` for the next process; a cache that cannot be written keeps nothing."""

    def write(f) -> bool:
        try:
            pickle.dump(md, f, protocol=pickle.HIGHEST_PROTOCOL)
        except (pickle.PicklingError, TypeError, AttributeError):  # not picklable: not kept
            return False
        return True

    try:
        path = _description_path(digest)
    except RuntimeError:  # no home folder: no cache
        return
    keep_in_cache(path, write, _KEPT_DESCRIPTIONS, "*.pickle")


def check(system: System, load_binaries: bool = False) -> Report:
    """Check the system against its FMUs' model descriptions; never raises for mismatches.

    The check of one system (its whole content, and each FMU file's path, size and
    modification time) is made once a process: the runs of a sweep or suite repeat it, and
    each caller gets its own copy (the model descriptions shared)."""
    key = _check_key(system, load_binaries)
    hit = _CHECKS.get(key) if key is not None else None
    if hit is None:
        hit = _check(system, load_binaries)
        if key is not None:
            _CHECKS[key] = hit
            while len(_CHECKS) > 16:
                del _CHECKS[next(iter(_CHECKS))]
    return _own_copy(hit)


def _own_copy(rep: Report) -> Report:
    """A copy of a kept report that its caller may change freely, the model descriptions
    shared (what ``copy.deepcopy`` with them in its memo gives, in a tenth of the time)."""
    p = rep.plan
    plan = replace(
        p,
        links=[copy.copy(ln) for ln in p.links],
        scenario_links={col: [copy.copy(ln) for ln in lns] for col, lns in p.scenario_links.items()},
        descriptions=dict(p.descriptions),
        units=dict(p.units),
        to_base=dict(p.to_base),  # values: (factor, offset) tuples
        types=dict(p.types),
        scenario_types=dict(p.scenario_types),
        loops=[list(members) for members in p.loops],
    )
    return replace(
        rep,
        problems=list(rep.problems),
        undriven_inputs=list(rep.undriven_inputs),
        unused_outputs=list(rep.unused_outputs),
        unsupported=list(rep.unsupported),
        text_outputs=list(rep.text_outputs),
        plan=plan,
    )


#: check reports by :func:`_check_key`
_CHECKS: dict[tuple, Report] = {}


def _check_key(system: System, load_binaries: bool) -> tuple | None:
    files = []
    for comp in system.components.values():
        key = file_key(comp.fmu)
        if key is None:
            return None  # reported by the check, every time
        files.append((str(comp.fmu), key))
    try:
        return (repr(system), load_binaries, tuple(files))
    except Exception:  # noqa: BLE001 - a system whose repr fails is checked every time
        return None


#: the component name the record's scenario columns take (``scenario.<column>``)
RESERVED_COMPONENT = "scenario"


def _check(system: System, load_binaries: bool) -> Report:
    """The passes of the check, in the order their problems are reported: the model
    descriptions, the plan (variables, connections, scenario inputs, the metrics' unit),
    the start values, metrics columns and parameter sets, the binaries (a probe in a child
    process, on request), the algebraic loops; then what is listed for information."""
    problems: list[str] = []
    if RESERVED_COMPONENT in system.components:
        problems.append(
            f"components.{RESERVED_COMPONENT}: the name is reserved: the record's scenario columns are "
            f"'{RESERVED_COMPONENT}.<column>' (and [metrics] reads them by that name); rename the component"
        )
    mds = _descriptions(system, problems)
    problems += [f"{system.path}: {text}" for text in system.unsupported]
    plan = Plan(descriptions=mds)
    text_outputs, unsupported = _variables(mds, plan)
    ports = _Ports(system, mds, problems)
    driven: dict[str, str] = {}
    plan.links = _connection_links(system, ports, driven)
    plan.scenario_links, plan.scenario_types = _scenario_links(system, ports, driven)
    for comp_name, comp in system.components.items():
        start = {(comp_name, var): value for var, value in comp.start.items()}
        problems += start_value_problems(plan, system, start, f"components.{comp_name}.start")
    for group, options in system.choices.items():
        for option, values in options.items():
            problems += start_value_problems(plan, system, values, f"choices.{group}.{option}")
    _metric_columns(system, ports)
    plan.error_factor = _metrics_unit(system, mds, problems)
    rep = Report(problems=problems, text_outputs=text_outputs, unsupported=unsupported, plan=plan)
    _parameter_set_problems(rep, system)
    if load_binaries:
        problems += binary_problems(system)
    plan.loops = algebraic_loops(system, mds)
    problems += _loop_problems(system, mds, plan.loops)
    rep.undriven_inputs, rep.unused_outputs = _unconnected(system, mds, driven)
    return rep


def _descriptions(system: System, problems: list[str]) -> dict:
    """{component: model description} of every FMU that can be read and co-simulates."""
    mds = {}
    for name, comp in system.components.items():
        if not comp.fmu.is_file():
            problems.append(f"{name}: FMU file not found: {comp.fmu} (run 'helicosim build'?)")
            continue
        try:
            mds[name] = read_description(comp.fmu)
        except Exception as exc:  # noqa: BLE001 - any unreadable FMU is a user-facing problem
            problems.append(f"{name}: cannot read the model description of {comp.fmu}: {exc}")
            continue
        if mds[name].coSimulation is None:
            what = " (Model Exchange only: not supported)" if mds[name].modelExchange is not None else ""
            problems.append(f"{name}: {comp.fmu.name} has no co-simulation interface{what}")
    return mds


def _variables(mds: dict, plan: Plan) -> tuple[list[str], list[str]]:
    """The plan's types, units and base-unit conversions of every variable; returns the
    text-only outputs and the variables of types not supported."""
    text_outputs, unsupported = [], []
    for c, md in mds.items():
        for v in md.modelVariables:
            key = f"{c}.{v.name}"
            plan.types[key] = v.type
            if v.type not in SUPPORTED_TYPES:
                text_output = v.causality == "output" and (
                    v.type == "String" or (v.type == "Binary" and str(md.fmiVersion).startswith("3"))
                )
                if text_output:
                    text_outputs.append(key)
                elif v.causality in ("input", "output") or v.type == "Clock":
                    unsupported.append(key)
                continue
            plan.units[key] = (v.unit or "") if v.type == "Real" else ""
            info = _unit_info(md, v.unit) if v.type == "Real" else None
            plan.to_base[key] = (info[1], info[2]) if info else (1.0, 0.0)
    return text_outputs, unsupported


class _Ports:
    """The variables of the system's components, looked up by role; a name that does not
    resolve is a problem naming the role."""

    def __init__(self, system: System, mds: dict, problems: list[str]):
        self.system, self.mds, self.problems = system, mds, problems
        self.vars = {c: {v.name: v for v in md.modelVariables} for c, md in mds.items()}

    def lookup(self, comp: str, var: str, role: str):
        if comp not in self.system.components:
            self.problems.append(
                f"{role}: no component named '{comp}' (components: " + ", ".join(self.system.components) + ")"
            )
            return None
        if comp not in self.mds:
            return None
        v = self.vars[comp].get(var)
        if v is None:
            self.problems.append(f"{role}: {comp} has no variable '{var}' (model {self.mds[comp].modelName})")
        return v

    def drive(self, driven: dict[str, str], comp: str, var: str, by: str) -> None:
        key = f"{comp}.{var}"
        if key in driven:
            self.problems.append(f"{key} is driven twice: by {driven[key]} and by {by}")
        driven[key] = by


def _conversion(
    mds: dict, src_c: str, src_v, dst_c: str, dst_v, role: str
) -> tuple[tuple[float, float] | None, str]:
    """(gain, offset) from a source variable to a destination variable by their types and
    units, or (None, the problem)."""
    if src_v.type != dst_v.type:
        return None, (
            f"{role}: type mismatch, {src_c}.{src_v.name} is {_shown(mds[src_c], src_v.type)} "
            f"but {dst_c}.{dst_v.name} is {_shown(mds[dst_c], dst_v.type)}"
        )
    if src_v.type not in SUPPORTED_TYPES:
        return (
            None,
            f"{role}: {src_c}.{src_v.name} is a {src_v.type}; {src_v.type} connections are not supported",
        )
    if (src_v.unit or "") == (dst_v.unit or ""):
        return (1.0, 0.0), ""
    units = f"{src_c}.{src_v.name} is [{src_v.unit or 'no unit'}] but {dst_c}.{dst_v.name} is [{dst_v.unit or 'no unit'}]"
    if src_v.type != "Real":
        if src_v.type == "Float32":  # the master scales Float64 (Real) values only
            return None, f"{role}: unit mismatch, {units}: Float32 connections are not converted"
        return (1.0, 0.0), ""
    a = _unit_info(mds[src_c], src_v.unit)
    b = _unit_info(mds[dst_c], dst_v.unit)
    if a is None or b is None or a[0] != b[0]:
        return None, f"{role}: unit mismatch, {units} and they do not convert"
    # base = f*value + o ; dst = (f_a*src + o_a - o_b)/f_b
    return (a[1] / b[1], (a[2] - b[2]) / b[1]), ""


def _connection_links(system: System, ports: _Ports, driven: dict[str, str]) -> list[Link]:
    """The links of the system's connections, each converted by units or transformed."""
    links = []
    for conn in system.connections:
        role = f"connection '{conn}'"
        s = ports.lookup(conn.src, conn.src_var, role)
        d = ports.lookup(conn.dst, conn.dst_var, role)
        for v, comp, var, want in (
            (s, conn.src, conn.src_var, "output"),
            (d, conn.dst, conn.dst_var, "input"),
        ):
            if v is not None and v.causality != want:
                ports.problems.append(
                    f"{role}: {comp}.{var} is not an {want} "
                    f"(causality {v.causality}); connections go output -> input"
                )
        if s is not None and d is not None:
            conv = _transfer(ports, conn, s, d, role)
            if conv:
                links.append(Link(conn.src, conn.src_var, conn.dst, conn.dst_var, *conv))
        if d is not None:
            ports.drive(driven, conn.dst, conn.dst_var, f"connection '{conn}'")
    return links


def _transfer(ports: _Ports, conn, s, d, role: str) -> tuple[float, float] | None:
    """A connection's (gain, offset): its units' conversion, or its explicit transformation."""
    conv, problem = _conversion(ports.mds, conn.src, s, conn.dst, d, role)
    if problem:
        ports.problems.append(problem)
    if conv and conn.factor is not None:  # an explicit transformation replaces it
        conv = (conn.factor, conn.offset or 0.0)
        if conv != (1.0, 0.0) and s.type != "Real":
            ports.problems.append(
                f"{role}: a linear transformation of a {s.type} connection is not supported "
                "(Float64/Real connections are transformed)"
            )
            return None
    return conv


def _scenario_links(
    system: System, ports: _Ports, driven: dict[str, str]
) -> tuple[dict[str, list[Link]], dict[str, str]]:
    """{column: its links} and {column: the FMI type it drives}."""
    links: dict[str, list[Link]] = {}
    kinds: dict[str, str] = {}
    for col, targets in system.scenario_inputs.items():
        links[col] = []
        for comp, var in targets:
            role = f"scenario column '{col}' -> {comp}.{var}"
            d = ports.lookup(comp, var, role)
            if d is None:
                continue
            problem = _scenario_input_problem(d, comp, var, role, kinds, col)
            if problem:
                ports.problems.append(problem)
                continue
            info = _unit_info(ports.mds[comp], d.unit) if d.type == "Real" else None
            f, o = (info[1], info[2]) if info else (1.0, 0.0)
            # scenario values are in base units: value_in_unit = (base - o)/f
            gain, offset = system.scenario_transforms.get((col, comp, var), (1.0 / f, -o / f))
            links[col].append(Link("scenario", col, comp, var, gain, offset))
            ports.drive(driven, comp, var, f"scenario column '{col}'")
    return links, kinds


def _scenario_input_problem(d, comp: str, var: str, role: str, kinds: dict[str, str], col: str) -> str:
    """Why a column cannot drive an input ("" if it can; the column's type is its first input's)."""
    if d.causality != "input":
        return f"{role}: {comp}.{var} is not an input (causality {d.causality})"
    if d.type not in SUPPORTED_TYPES:
        return (
            f"{role}: {comp}.{var} is a {d.type} input; scenario columns "
            "drive numeric, Boolean and Enumeration inputs"
        )
    known = kinds.setdefault(col, d.type)
    if known != d.type:
        return (
            f"{role}: the column drives a {known} input and {comp}.{var}, "
            f"a {d.type} input; one column drives inputs of one type"
        )
    return ""


def _metric_columns(system: System, ports: _Ports) -> None:
    scenario_cols = set(system.scenario_inputs)
    for role, col in system.metrics.columns():
        comp, _, var = col.partition(".")
        if comp == "scenario":
            if var not in scenario_cols:
                ports.problems.append(f"{role}: {col}: '{var}' is not a [scenario] column")
            continue
        v = ports.lookup(comp, var, role)
        if v is not None and v.type not in SUPPORTED_TYPES:
            ports.problems.append(f"{role}: {col} is a {v.type} variable; metrics need numbers")


def _metrics_unit(system: System, mds: dict, problems: list[str]) -> float:
    """The factor from SI base units to ``metrics.error_unit`` (1.0 without one)."""
    if not (system.metrics.error_unit and system.metrics.errors):
        return 1.0
    factor = _error_factor(mds, system.metrics.error_unit)
    if factor is None:
        problems.append(
            f"metrics.error_unit: no FMU of the system defines the unit or display "
            f"unit '{system.metrics.error_unit}' for the SI base unit of its errors"
        )
        return 1.0
    return factor


def _loop_problems(system: System, mds: dict, loops: list[list[str]]) -> list[str]:
    problems = []
    if system.algebraic_loops is None:
        for members in loops:
            path = " -> ".join(members + [members[0]])
            problems.append(
                f"algebraic loop of direct feedthrough: {path} (the model descriptions' dependencies); "
                "add an [algebraic_loops] table (method, tolerance, max_iterations) to solve it"
            )
        return problems
    if loops and system.coupling == "jacobi":
        problems.append(
            'algebraic_loops: loops are solved with coupling = "gauss-seidel" (the other components '
            "in the declared order, the loop's as one implicit block)"
        )
    for c in sorted({m.split(".", 1)[0] for ms in loops for m in ms}):
        cs = mds[c].coSimulation
        if cs is None or not cs.canGetAndSetFMUstate:
            problems.append(
                f"{c}: in an algebraic loop, but its FMU cannot get and set its state "
                "(canGetAndSetFMUState): the loop's steps cannot be rolled back"
            )
    return problems


def _unconnected(system: System, mds: dict, driven: dict[str, str]) -> tuple[list[str], list[str]]:
    """(inputs nothing drives, outputs no connection reads)."""
    undriven, unused = [], []
    used_outputs = {f"{c.src}.{c.src_var}" for c in system.connections}
    for c, md in mds.items():
        for v in md.modelVariables:
            key = f"{c}.{v.name}"
            if v.type not in SUPPORTED_TYPES:
                continue
            if v.causality == "input" and key not in driven:
                undriven.append(key)
            if v.causality == "output" and key not in used_outputs:
                unused.append(key)
    return undriven, unused


def start_value_problems(plan: Plan, system: System, values, role: str = "start value") -> list[str]:
    """Problems of start values {(component, variable): value}: unknown names, wrong
    causality, values that do not fit the variable's type."""
    problems = []
    for comp, var in values:
        if comp not in system.components:
            problems.append(
                f"{role}: {comp}.{var}: no component named '{comp}' (components: "
                + ", ".join(system.components)
                + ")"
            )
            continue
        md = plan.descriptions.get(comp)
        if md is None:
            continue
        v = next((x for x in md.modelVariables if x.name == var), None)
        if v is None:
            problems.append(f"{role}: {comp} has no variable '{var}' (model {md.modelName})")
        elif v.causality not in ("parameter", "input"):
            problems.append(
                f"{role}: {comp}.{var} has causality {v.causality}; "
                "only parameters and inputs take start values"
            )
        elif not fits(v.type, values[(comp, var)]):
            why = integer_problem(v.type, values[(comp, var)]) or f"is not a valid {v.type}"
            problems.append(f"{role}: {comp}.{var} = {values[(comp, var)]!r} {why}")
        else:
            problem = _range_problem(v, values[(comp, var)])
            if problem:
                problems.append(f"{role}: {comp}.{var} = {values[(comp, var)]!r} {problem}")
    return problems


def declared_range(v) -> tuple[float, float]:
    """(min, max) a variable declares; -inf/inf where it declares none."""
    lo = float(v.min) if v.min is not None else -math.inf
    hi = float(v.max) if v.max is not None else math.inf
    return lo, hi


def _range_problem(v, value) -> str | None:
    """Why a number does not fit a variable's declared range (None if it does)."""
    if v.type not in ("Real", "Integer", "Enumeration") or isinstance(value, bool):
        return None
    problem = integer_problem(v.type, value)
    if problem:
        return problem
    x = value if isinstance(value, int) else float(value)  # an int compares exactly
    if not math.isfinite(x):
        return "is not finite"
    lo, hi = declared_range(v)
    if not lo <= x <= hi:
        unit = f" {v.unit}" if getattr(v, "unit", None) else ""
        return f"is outside its declared range [{lo:g}, {hi:g}]{unit}"
    return None


def fits(fmi_type: str, value) -> bool:
    """Whether a start value can be set as a variable of this FMI type."""
    number = isinstance(value, (int, float)) and not isinstance(value, bool)
    if fmi_type in ("Real", "Float32"):
        return number
    if fmi_type in INT_RANGES:
        lo, hi = INT_RANGES[fmi_type]
        return number and float(value).is_integer() and lo <= int(value) <= hi
    if fmi_type == "Enumeration":
        return number and float(value).is_integer()
    if fmi_type == "Boolean":
        return isinstance(value, bool) or (number and value in (0, 1))
    return isinstance(value, str)


def feedthrough(path, md) -> dict[str, set[str]]:
    """{output: the inputs it depends on directly} from the model description's
    ModelStructure; an output without a ``dependencies`` attribute depends on every input
    (FMI 2.0 and 3.0)."""
    with zipfile.ZipFile(path) as z:
        root = ET.fromstring(z.read("modelDescription.xml"))
    variables = list(md.modelVariables)
    inputs = {v.name for v in variables if v.causality == "input"}
    out: dict[str, set[str]] = {}
    ms = root.find("ModelStructure")
    if ms is None:
        return out
    if str(md.fmiVersion).startswith("3"):
        by_vr = {v.valueReference: v.name for v in variables}
        entries = [
            (by_vr.get(int(u.attrib["valueReference"])), u.get("dependencies")) for u in ms.findall("Output")
        ]
        resolve = lambda d: by_vr.get(int(d))  # noqa: E731
    else:
        by_index = {i + 1: v.name for i, v in enumerate(variables)}
        entries = [
            (by_index.get(int(u.attrib["index"])), u.get("dependencies"))
            for u in ms.findall("Outputs/Unknown")
        ]
        resolve = lambda d: by_index.get(int(d))  # noqa: E731
    for name, deps in entries:
        if name is None:
            continue
        if deps is None:
            out[name] = set(inputs)
        else:
            out[name] = {n for n in map(resolve, deps.split()) if n is not None and n in inputs}
    return out


def algebraic_loops(system: System, mds: dict) -> list[list[str]]:
    """The loops of direct feedthrough through the system's connections: each the members
    (``component.variable``, inputs and outputs) of one strongly connected part of the graph
    whose edges are the connections and each FMU's output-on-input dependencies."""
    edges: dict[str, set[str]] = {}
    for c, md in mds.items():
        try:
            ft = feedthrough(system.components[c].fmu, md)
        except Exception:  # noqa: BLE001 - an unreadable FMU is reported by check() already
            continue
        for y, us in ft.items():
            for u in us:
                edges.setdefault(f"{c}.{u}", set()).add(f"{c}.{y}")
    for conn in system.connections:
        edges.setdefault(f"{conn.src}.{conn.src_var}", set()).add(f"{conn.dst}.{conn.dst_var}")
    return _cycles(edges)


def _cycles(edges: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected parts of a graph that hold a cycle, each in visiting order
    (Tarjan's algorithm, iterative)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    loops = []
    for start in sorted(edges):
        if start in index:
            continue
        work = [(start, iter(sorted(edges.get(start, ()))))]
        index[start] = low[start] = len(index)
        stack.append(start)
        on.add(start)
        while work:
            node, it = work[-1]
            nxt = next(it, None)
            if nxt is not None:
                if nxt not in index:
                    index[nxt] = low[nxt] = len(index)
                    stack.append(nxt)
                    on.add(nxt)
                    work.append((nxt, iter(sorted(edges.get(nxt, ())))))
                elif nxt in on:
                    low[node] = min(low[node], index[nxt])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[node])
            if low[node] == index[node]:
                part = []
                while True:
                    x = stack.pop()
                    on.discard(x)
                    part.append(x)
                    if x == node:
                        break
                if len(part) > 1 or node in edges.get(node, ()):
                    loops.append(sorted(part, key=lambda m: index[m]))
    return loops


def require(system: System) -> Plan:
    """:func:`check`, raise :class:`ContractError` listing every problem, return the plan."""
    rep = check(system)
    if rep.problems:
        raise ContractError(rep.problems, system.path)
    return rep.plan


__all__ = [
    "Link",
    "Plan",
    "Report",
    "binary_platform",
    "binary_problems",
    "check",
    "require",
    "ContractError",
    "SystemFileError",
]
