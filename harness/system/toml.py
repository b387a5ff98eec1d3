"""System descriptions: which FMUs form the loop and how their ports connect (TOML).

Example (the shipped ``helicosim/systems/closed_loop.toml`` is a complete one)::

    step = 0.01                       # [s] communication step
    coupling = "gauss-seidel"         # or "jacobi"
    order = ["controller", "plant"]   # Gauss-Seidel order
    connections = ["plant.y -> controller.y_meas", "controller.u -> plant.u"]
    optional_columns = ["y_ref_dot"]  # scenario columns that may be absent

    [components.plant]
    fmu = "${fmus}/Plant.fmu"         # relative to this file; ${fmus}: helicosim's FMU folder
    start = { h_int = 0.001 }

    [scenario]                        # scenario column -> inputs it drives
    y_ref = ["controller.y_ref"]
    y_ref_dot = ["controller.y_ref_dot"]

    [parameter_sets]                  # name -> file of {component: {variable: value}}
    nominal = "params/nominal.toml"

    [choices.controller]              # --controller NAME -> start values
    fast = { "controller.mode" = 1 }

    [metrics]                         # what to measure over the window (see MetricSpec)
    window = [10.0, 20.0]
    error_unit = "deg"
    errors = { y = ["plant.y", "scenario.y_ref"] }

Every error names the file and the key.
"""

from __future__ import annotations

import copy
import math
import re
import tomllib
from pathlib import Path
from typing import Annotated, Any, Literal

import msgspec

from helicosim.errors import SystemFileError
from helicosim.paths import fmu_dir

from .model import (
    AlgebraicLoopsTable,
    Component,
    Connection,
    MetricsTable,
    System,
    algebraic_loops_of,
    metric_spec,
)
from .typed import convert, fail, key_text

_PLACEHOLDER = re.compile(r"\$\{([^}]*)\}")

_CONN = re.compile(r"^\s*([A-Za-z_]\w*)\.([\w.\[\]]+)\s*->\s*([A-Za-z_]\w*)\.([\w.\[\]]+)\s*$")


class ComponentTable(msgspec.Struct, forbid_unknown_fields=True):
    """``[components.NAME]``."""

    fmu: Annotated[str, msgspec.Meta(description='fmu = "path/to/model.fmu", relative to the system file')]
    start: Annotated[dict[str, Any], msgspec.Meta(description="variable = start value")] = {}


class SystemTable(msgspec.Struct, forbid_unknown_fields=True):
    """A TOML system file as written (``extends`` resolved); see the module docstring."""

    components: Annotated[
        dict[str, ComponentTable],
        msgspec.Meta(min_length=1, description='at least one component: [components.NAME] with fmu = "..."'),
    ]
    step: Annotated[float, msgspec.Meta(gt=0, description="the communication step [s]")] = 0.01
    coupling: Literal["gauss-seidel", "jacobi"] = "gauss-seidel"
    order: Annotated[list[str] | None, msgspec.Meta(description="the components' names")] = None
    connections: Annotated[
        list[str], msgspec.Meta(description="'component.output -> component.input' strings")
    ] = []
    optional_columns: Annotated[list[str], msgspec.Meta(description="[scenario] columns")] = []
    scenario: Annotated[
        dict[str, str | list[str]], msgspec.Meta(description="column = a list of component.input")
    ] = {}
    parameter_sets: Annotated[dict[str, str], msgspec.Meta(description="name = the path of a file")] = {}
    default_parameter_set: str | None = None
    choices: Annotated[
        dict[str, dict[str, dict[str, Any]]],
        msgspec.Meta(description='[choices.GROUP] with OPTION = { "component.variable" = value }'),
    ] = {}
    metrics: MetricsTable = msgspec.field(default_factory=MetricsTable)
    description: str = ""
    start_time: Annotated[float, msgspec.Meta(description="[s]")] = 0.0
    algebraic_loops: AlgebraicLoopsTable | None = None


def expand(path: Path, key: str, text: str, variables: dict[str, str]) -> str:
    """Replace ``${name}`` placeholders; an unknown name is an error naming file and key."""

    def sub(m: re.Match) -> str:
        if m.group(1) not in variables:
            known = ", ".join("${" + k + "}" for k in sorted(variables))
            raise SystemFileError(f"{path}: {key}: unknown placeholder ${{{m.group(1)}}} (known: {known})")
        return variables[m.group(1)]

    return _PLACEHOLDER.sub(sub, text)


#: TOML documents by their text (at most 16: the files of a sweep's or suite's runs)
_PARSED: dict[str, dict] = {}


def placeholders() -> dict[str, str]:
    """The ``${...}`` names a system file may use in paths."""
    return {"fmus": str(fmu_dir())}


def read_toml(path: Path, what: str) -> dict:
    """Parse a TOML file; a missing or malformed file raises :class:`SystemFileError`.
    A text parsed before in this process (a sweep's parameter set, once per run) is not
    parsed again: the caller gets its own copy of the document."""
    if not path.is_file():
        if path.is_dir():
            raise SystemFileError(f"{path}: is a folder, not a {what}")
        if path.exists():  # a device, a pipe
            raise SystemFileError(f"{path}: is not a regular file (a {what} is expected)")
        raise SystemFileError(f"{path}: no such {what}")
    try:
        text = path.read_text(encoding="utf-8").removeprefix("\ufeff")  # a byte-order mark, as in CSVs
        doc = _PARSED.get(text)
        if doc is None:
            doc = _PARSED[text] = tomllib.loads(text)
            while len(_PARSED) > 16:
                del _PARSED[next(iter(_PARSED))]
        return copy.deepcopy(doc)
    except tomllib.TOMLDecodeError as exc:
        raise SystemFileError(f"{path}: not valid TOML: {exc}") from None
    except UnicodeDecodeError as exc:
        raise SystemFileError(f"{path}: not a text file (UTF-8 TOML expected): byte {exc.start}") from None
    except OSError as exc:
        raise SystemFileError(f"{path}: cannot read the {what}: {exc.strerror or exc}") from None


def _split_target(path: Path, key: str, text: str) -> tuple[str, str]:
    if "." not in text:
        raise fail(path, key, text, "not of the form component.variable")
    comp, var = text.split(".", 1)
    return comp, var


def _absolute_paths(path: Path, doc: dict, variables: dict[str, str]) -> dict:
    """``doc`` with its FMU and parameter-set paths made absolute (relative to ``path``)."""
    doc = dict(doc)
    comps = doc.get("components")
    if isinstance(comps, dict):
        doc["components"] = {
            name: (
                {
                    **spec,
                    "fmu": str(path.parent / expand(path, f"components.{name}.fmu", spec["fmu"], variables)),
                }
                if isinstance(spec, dict) and isinstance(spec.get("fmu"), str)
                else spec
            )
            for name, spec in comps.items()
        }
    psets = doc.get("parameter_sets")
    if isinstance(psets, dict):
        doc["parameter_sets"] = {
            name: str(path.parent / expand(path, f"parameter_sets.{name}", p, variables))
            if isinstance(p, str)
            else p
            for name, p in psets.items()
        }
    return doc


def _read_with_base(path: Path, variables: dict[str, str], seen: tuple[Path, ...] = ()) -> dict:
    """The system file's table; with ``extends = "other.toml"``, that file's table with this
    one's keys over it (a component's ``fmu`` and ``start`` replace the base's; every other
    key replaces the base's key whole)."""
    doc = read_toml(path, "system file")
    if "extends" not in doc:
        return doc
    parent = doc.pop("extends")
    if not isinstance(parent, str):
        raise fail(path, "extends", parent, "must be the path of a system file")
    parent_path = (path.parent / expand(path, "extends", parent, variables)).resolve()
    if parent_path in seen or parent_path == path.resolve():
        raise fail(path, "extends", parent, "makes a cycle")
    base = _absolute_paths(
        parent_path, _read_with_base(parent_path, variables, (*seen, path.resolve())), variables
    )
    merged = {**base, **{k: v for k, v in doc.items() if k != "components"}}
    comps = base.get("components")
    comps = dict(comps) if isinstance(comps, dict) else {}
    mine = doc.get("components", {})
    if not isinstance(mine, dict):
        comps = mine  # not a table: the conversion says so
    else:
        for name, spec in mine.items():
            same = isinstance(spec, dict) and isinstance(comps.get(name), dict)
            comps[name] = {**comps[name], **spec} if same else spec
    merged["components"] = comps
    return merged


def load_toml(path: str | Path) -> System:
    """Parse a TOML system file; raise :class:`SystemFileError` naming file and key."""
    path = Path(path)
    variables = placeholders()
    table = convert(_read_with_base(path, variables), SystemTable, path)
    comps = _components(path, table, variables)
    scen = _scenario(path, table)
    for i, col in enumerate(table.optional_columns):
        if col not in scen:
            raise fail(path, f"optional_columns[{i}]", col, "not a [scenario] column")
    if not math.isfinite(table.step):
        raise fail(path, "step", table.step, "must be a positive number of seconds")
    if not math.isfinite(table.start_time):
        raise fail(path, "start_time", table.start_time, "must be a finite number of seconds")
    order = list(table.order if table.order is not None else comps)
    if sorted(order) != sorted(comps):
        raise fail(path, "order", order, "must list every component once: " + ", ".join(comps))
    psets = {
        name: (path.parent / expand(path, key_text(["parameter_sets", name]), p, variables)).resolve()
        for name, p in table.parameter_sets.items()
    }
    default_pset = table.default_parameter_set
    if default_pset is not None and default_pset not in psets:
        raise fail(path, "default_parameter_set", default_pset, "not in [parameter_sets]")
    return System(
        path=path,
        components=comps,
        connections=_connections(path, table),
        scenario_inputs=scen,
        optional_columns=list(table.optional_columns),
        step=float(table.step),
        coupling=table.coupling,
        order=order,
        start_time=float(table.start_time),
        parameter_sets=psets,
        default_parameter_set=default_pset,
        choices=_choices(path, table),
        metrics=metric_spec(path, table.metrics),
        description=table.description,
        algebraic_loops=algebraic_loops_of(path, table.algebraic_loops),
    )


def _components(path: Path, table: SystemTable, variables: dict[str, str]) -> dict[str, Component]:
    comps = {}
    for name, spec in table.components.items():
        fmu = expand(path, key_text(["components", name, "fmu"]), spec.fmu, variables)
        comps[name] = Component(name, (path.parent / fmu).resolve(), dict(spec.start))
    return comps


def _connections(path: Path, table: SystemTable) -> list[Connection]:
    conns = []
    for i, text in enumerate(table.connections):
        m = _CONN.match(text)
        if not m:
            raise fail(path, f"connections[{i}]", text, "not 'component.output -> component.input'")
        src, src_var, dst, dst_var = m.groups()
        conns.append(Connection(src, src_var, dst, dst_var))
    return conns


def _scenario(path: Path, table: SystemTable) -> dict[str, list[tuple[str, str]]]:
    scen = {}
    for col, targets in table.scenario.items():
        key = key_text(["scenario", col])
        listed = [targets] if isinstance(targets, str) else targets
        if not listed:
            raise fail(path, key, targets, "expected a list of component.input")
        scen[col] = [_split_target(path, f"{key}[{i}]", t) for i, t in enumerate(listed)]
    return scen


def _choices(path: Path, table: SystemTable) -> dict[str, dict[str, dict[tuple[str, str], object]]]:
    choices: dict[str, dict[str, dict[tuple[str, str], object]]] = {}
    for group, options in table.choices.items():
        choices[group] = {}
        for option, values in options.items():
            choices[group][option] = {
                _split_target(path, key_text(["choices", group, option, t]), t): v for t, v in values.items()
            }
    return choices
