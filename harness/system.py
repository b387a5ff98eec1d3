"""System descriptions: which FMUs form the loop and how their ports connect (TOML).

Example (``systems/closed_loop.toml``)::

    step = 0.01                       # [s] communication step
    coupling = "gauss-seidel"         # or "jacobi"
    order = ["controller", "plant"]   # Gauss-Seidel order
    connections = ["plant.eps_meas -> controller.eps_meas", ...]
    optional_columns = ["eps_ref_dot", ...]   # scenario columns that may be absent

    [components.plant]
    fmu = "../build/fmus/Heli3Dof.fmu"      # relative to this file
    start = { h_int = 0.001 }

    [scenario]                         # scenario column -> inputs it drives
    eps_ref = ["controller.eps_ref"]

    [parameter_sets]                   # name -> file of {component: {variable: value}}
    paper = "params/paper.toml"

    [choices.controller]               # --controller NAME -> start values
    astw = { "controller.mode" = 1 }

    [metrics]                          # roles of the SPEC §5 metrics -> recorded columns
    eps = "plant.eps"

Every error names the file and the key.
"""

from __future__ import annotations

import math
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

from .errors import SystemFileError

_CONN = re.compile(r"^\s*([A-Za-z_]\w*)\.([\w.\[\]]+)\s*->\s*([A-Za-z_]\w*)\.([\w.\[\]]+)\s*$")
_KNOWN_TOP = {"step", "coupling", "order", "connections", "optional_columns", "components",
              "scenario", "parameter_sets", "default_parameter_set", "choices", "metrics",
              "description", "start_time"}


@dataclass
class Component:
    name: str
    fmu: Path
    start: dict[str, object] = field(default_factory=dict)


@dataclass
class Connection:
    src: str
    src_var: str
    dst: str
    dst_var: str

    def __str__(self) -> str:
        return f"{self.src}.{self.src_var} -> {self.dst}.{self.dst_var}"


@dataclass
class System:
    path: Path
    components: dict[str, Component]
    connections: list[Connection]
    scenario_inputs: dict[str, list[tuple[str, str]]]
    optional_columns: list[str]
    step: float = 0.01
    coupling: str = "gauss-seidel"
    order: list[str] = field(default_factory=list)
    start_time: float = 0.0
    parameter_sets: dict[str, Path] = field(default_factory=dict)
    default_parameter_set: str | None = None
    choices: dict[str, dict[str, dict[str, object]]] = field(default_factory=dict)
    metrics: dict[str, object] = field(default_factory=dict)
    description: str = ""

    @property
    def required_columns(self) -> list[str]:
        return [c for c in self.scenario_inputs if c not in self.optional_columns]


def read_toml(path: Path, what: str) -> dict:
    """Parse a TOML file; a missing or malformed file raises :class:`SystemFileError`."""
    if not path.is_file():
        raise SystemFileError(f"{path}: no such {what}")
    try:
        return tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise SystemFileError(f"{path}: not valid TOML: {exc}") from None


def _split_target(path: Path, key: str, text: str) -> tuple[str, str]:
    if not isinstance(text, str) or "." not in text:
        raise SystemFileError(f"{path}: {key}: {text!r} is not of the form component.variable")
    comp, var = text.split(".", 1)
    return comp, var


def load_system(path: str | Path) -> System:
    """Parse a system TOML file; raise :class:`SystemFileError` naming file and key."""
    path = Path(path)
    doc = read_toml(path, "system file")
    base = path.parent
    unknown = sorted(set(doc) - _KNOWN_TOP)
    if unknown:
        raise SystemFileError(f"{path}: unknown key(s) {', '.join(unknown)}")

    comps = {}
    raw_comps = doc.get("components")
    if not isinstance(raw_comps, dict) or not raw_comps:
        raise SystemFileError(f"{path}: [components] must name at least one component")
    for name, spec in raw_comps.items():
        if not isinstance(spec, dict) or "fmu" not in spec:
            raise SystemFileError(f"{path}: components.{name}: needs fmu = \"path/to/model.fmu\"")
        extra = sorted(set(spec) - {"fmu", "start"})
        if extra:
            raise SystemFileError(f"{path}: components.{name}: unknown key(s) {', '.join(extra)}")
        start = spec.get("start", {})
        if not isinstance(start, dict):
            raise SystemFileError(f"{path}: components.{name}.start must be a table")
        comps[name] = Component(name, (base / spec["fmu"]).resolve(), dict(start))

    conns = []
    for i, text in enumerate(doc.get("connections", [])):
        m = _CONN.match(text) if isinstance(text, str) else None
        if not m:
            raise SystemFileError(f"{path}: connections[{i}]: {text!r} is not "
                                  "'component.output -> component.input'")
        conns.append(Connection(*m.groups()))

    scen = {}
    for col, targets in doc.get("scenario", {}).items():
        if isinstance(targets, str):
            targets = [targets]
        if not isinstance(targets, list) or not targets:
            raise SystemFileError(f"{path}: scenario.{col}: expected a list of component.input")
        scen[col] = [_split_target(path, f"scenario.{col}", t) for t in targets]

    optional = list(doc.get("optional_columns", []))
    for col in optional:
        if col not in scen:
            raise SystemFileError(f"{path}: optional_columns: {col!r} is not a [scenario] column")

    step = doc.get("step", 0.01)
    if not isinstance(step, (int, float)) or not (step > 0 and math.isfinite(step)):
        raise SystemFileError(f"{path}: step = {step!r} must be a positive number of seconds")
    coupling = doc.get("coupling", "gauss-seidel")
    if coupling not in ("gauss-seidel", "jacobi"):
        raise SystemFileError(f"{path}: coupling = {coupling!r}: expected 'gauss-seidel' or 'jacobi'")
    order = list(doc.get("order", list(comps)))
    if sorted(order) != sorted(comps):
        raise SystemFileError(f"{path}: order = {order!r} must list every component once: "
                              + ", ".join(comps))

    psets = {name: (base / p).resolve() for name, p in doc.get("parameter_sets", {}).items()}
    default_pset = doc.get("default_parameter_set")
    if default_pset is not None and default_pset not in psets:
        raise SystemFileError(f"{path}: default_parameter_set = {default_pset!r} is not in [parameter_sets]")

    choices = {}
    for group, options in doc.get("choices", {}).items():
        choices[group] = {}
        for option, values in options.items():
            parsed = {}
            for target, value in values.items():
                parsed[_split_target(path, f"choices.{group}.{option}", target)] = value
            choices[group][option] = parsed

    return System(path=path, components=comps, connections=conns, scenario_inputs=scen,
                  optional_columns=optional, step=float(step), coupling=coupling, order=order,
                  start_time=float(doc.get("start_time", 0.0)),
                  parameter_sets=psets, default_parameter_set=default_pset, choices=choices,
                  metrics=dict(doc.get("metrics", {})), description=doc.get("description", ""))


def load_parameter_set(system: System, name: str) -> dict[tuple[str, str], object]:
    """Start values {(component, variable): value} of a named parameter set."""
    if name not in system.parameter_sets:
        known = ", ".join(sorted(system.parameter_sets)) or "none"
        raise SystemFileError(f"{system.path}: parameter set {name!r} is not defined (known: {known})")
    doc = read_toml(system.parameter_sets[name], f"parameter set file ({name!r} in {system.path})")
    out = {}
    for comp, values in doc.items():
        if not isinstance(values, dict):
            continue
        for var, value in values.items():
            out[(comp, var)] = value
    return out
