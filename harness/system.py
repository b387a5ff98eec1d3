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

import math
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

from .errors import SystemFileError

_PLACEHOLDER = re.compile(r"\$\{([^}]*)\}")

_CONN = re.compile(r"^\s*([A-Za-z_]\w*)\.([\w.\[\]]+)\s*->\s*([A-Za-z_]\w*)\.([\w.\[\]]+)\s*$")
_KNOWN_TOP = {
    "step",
    "coupling",
    "order",
    "connections",
    "optional_columns",
    "components",
    "scenario",
    "parameter_sets",
    "default_parameter_set",
    "choices",
    "metrics",
    "description",
    "start_time",
    "extends",
    "algebraic_loops",
}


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
    # an explicit linear transformation dst = factor * src + offset (SSP), instead of the
    # conversion the ports' units imply
    factor: float | None = None
    offset: float | None = None

    def __str__(self) -> str:
        return f"{self.src}.{self.src_var} -> {self.dst}.{self.dst_var}"


@dataclass
class ErrorMetric:
    """A tracking error ``e = signal - reference``: mean, std and max of ``|e|`` and std of ``e``
    over the window, settling time.

    ``reference`` is a recorded column or a constant in the signal's SI base unit (``0.0``:
    the error is the signal itself, e.g. an attitude measured against level).
    """

    name: str
    signal: str  # "component.variable" or "scenario.column"
    reference: str | float


@dataclass
class MetricSpec:
    """What :func:`helicosim.harness.metrics.compute_metrics` measures (``[metrics]``).

    ``errors`` are compared in SI base units, then reported in ``error_unit`` (a unit or
    display unit the FMUs define, e.g. ``deg``). ``signals`` get mean and std; with ``limit``
    also the time they spend at ``|signal| >= limit``. ``ranges`` get min and max.
    """

    window: tuple[float, float] | None = None
    errors: list[ErrorMetric] = field(default_factory=list)
    error_unit: str | None = None
    settle_threshold: float | None = None  # [error_unit]
    signals: list[str] = field(default_factory=list)
    limit: float | None = None  # [unit of the signals]
    ranges: list[str] = field(default_factory=list)

    def columns(self) -> list[tuple[str, str]]:
        """(role, column) of every recorded column the metrics read."""
        out = []
        for e in self.errors:
            out.append((f"metrics.errors.{e.name}", e.signal))
            if isinstance(e.reference, str):
                out.append((f"metrics.errors.{e.name}", e.reference))
        out += [("metrics.signals", c) for c in self.signals]
        out += [("metrics.ranges", c) for c in self.ranges]
        return out


_METRIC_KEYS = {"window", "errors", "error_unit", "settle_threshold", "signals", "limit", "ranges"}


def _number(path: Path, key: str, value, positive: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise SystemFileError(f"{path}: {key} = {value!r} must be a finite number")
    if positive and not value > 0:
        raise SystemFileError(f"{path}: {key} = {value!r} must be positive")
    return float(value)


def _columns(path: Path, key: str, value) -> list[str]:
    if not isinstance(value, list) or not all(isinstance(c, str) and "." in c for c in value):
        raise SystemFileError(f'{path}: {key} must be a list of "component.variable" strings')
    return list(value)


def parse_metrics(path: Path, doc) -> MetricSpec:
    """The ``[metrics]`` table; every error names the file and the key."""
    if not isinstance(doc, dict):
        raise SystemFileError(f"{path}: [metrics] must be a table")
    unknown = sorted(set(doc) - _METRIC_KEYS)
    if unknown:
        raise SystemFileError(
            f"{path}: metrics: unknown key(s) {', '.join(unknown)} (known: {', '.join(sorted(_METRIC_KEYS))})"
        )
    spec = MetricSpec()
    if "window" in doc:
        w = doc["window"]
        if not isinstance(w, list) or len(w) != 2:
            raise SystemFileError(f"{path}: metrics.window must be [T0, T1] in seconds")
        w0, w1 = (_number(path, "metrics.window", x) for x in w)
        if not w0 < w1:
            raise SystemFileError(f"{path}: metrics.window = {w!r}: T0 must be below T1")
        spec.window = (w0, w1)
    errors = doc.get("errors", {})
    if not isinstance(errors, dict):
        raise SystemFileError(f"{path}: metrics.errors must be a table name = [signal, reference]")
    for name, pair in errors.items():
        key = f"metrics.errors.{name}"
        if not isinstance(pair, list) or len(pair) != 2:
            raise SystemFileError(
                f'{path}: {key} must be [signal, reference]: "component.variable" and a column or a number'
            )
        (signal,) = _columns(path, key, pair[:1])
        ref = pair[1]
        if isinstance(ref, str):
            (reference,) = _columns(path, key, [ref])
        else:
            reference = _number(path, f"{key}[1] (a constant reference in SI base units)", ref)
        spec.errors.append(ErrorMetric(name, signal, reference))
    if "error_unit" in doc:
        if not isinstance(doc["error_unit"], str) or not doc["error_unit"]:
            raise SystemFileError(f"{path}: metrics.error_unit must be a unit name")
        spec.error_unit = doc["error_unit"]
    if "settle_threshold" in doc:
        spec.settle_threshold = _number(path, "metrics.settle_threshold", doc["settle_threshold"], True)
    spec.signals = _columns(path, "metrics.signals", doc.get("signals", []))
    if "limit" in doc:
        spec.limit = _number(path, "metrics.limit", doc["limit"], True)
    spec.ranges = _columns(path, "metrics.ranges", doc.get("ranges", []))
    return spec


def expand(path: Path, key: str, text: str, variables: dict[str, str]) -> str:
    """Replace ``${name}`` placeholders; an unknown name is an error naming file and key."""

    def sub(m: re.Match) -> str:
        if m.group(1) not in variables:
            known = ", ".join("${" + k + "}" for k in sorted(variables))
            raise SystemFileError(f"{path}: {key}: unknown placeholder ${{{m.group(1)}}} (known: {known})")
        return variables[m.group(1)]

    return _PLACEHOLDER.sub(sub, text)


def placeholders() -> dict[str, str]:
    """The ``${...}`` names a system file may use in paths."""
    from helicosim.paths import fmu_dir

    return {"fmus": str(fmu_dir())}


@dataclass(frozen=True)
class AlgebraicLoops:
    """``[algebraic_loops]``: solve loops of direct feedthrough at every step (and at
    initialization) by ``fixed-point`` or ``newton`` iteration with FMU state rollback,
    until the largest change of a connected input is below ``tolerance`` [input unit] or
    after ``max_iterations`` (then the run fails)."""

    method: str = "fixed-point"
    tolerance: float = 1e-10
    max_iterations: int = 50


def parse_algebraic_loops(path: Path, doc) -> AlgebraicLoops | None:
    if doc is None:
        return None
    if not isinstance(doc, dict):
        raise SystemFileError(f"{path}: algebraic_loops must be a table")
    unknown = sorted(set(doc) - {"method", "tolerance", "max_iterations"})
    if unknown:
        raise SystemFileError(f"{path}: algebraic_loops: unknown key(s) {', '.join(unknown)}")
    method = doc.get("method", "fixed-point")
    if method not in ("fixed-point", "newton"):
        raise SystemFileError(
            f"{path}: algebraic_loops.method = {method!r}: expected 'fixed-point' or 'newton'"
        )
    tol = doc.get("tolerance", 1e-10)
    if isinstance(tol, bool) or not isinstance(tol, (int, float)) or not (math.isfinite(tol) and tol > 0):
        raise SystemFileError(f"{path}: algebraic_loops.tolerance = {tol!r}: expected a positive number")
    its = doc.get("max_iterations", 50)
    if isinstance(its, bool) or not isinstance(its, int) or its < 1:
        raise SystemFileError(f"{path}: algebraic_loops.max_iterations = {its!r}: expected an integer >= 1")
    return AlgebraicLoops(method, float(tol), its)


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
    metrics: MetricSpec = field(default_factory=MetricSpec)
    description: str = ""
    # (column, component, variable) -> (factor, offset) applied to the column's SI value
    # instead of the unit conversion (SSP linear transformations)
    scenario_transforms: dict[tuple[str, str, str], tuple[float, float]] = field(default_factory=dict)
    # what the system file says that the harness cannot honour (the check reports each)
    unsupported: list[str] = field(default_factory=list)
    # [algebraic_loops]: how loops of direct feedthrough are solved (None: refused)
    algebraic_loops: AlgebraicLoops | None = None

    @property
    def required_columns(self) -> list[str]:
        return [c for c in self.scenario_inputs if c not in self.optional_columns]


def read_toml(path: Path, what: str) -> dict:
    """Parse a TOML file; a missing or malformed file raises :class:`SystemFileError`."""
    if not path.is_file():
        raise SystemFileError(f"{path}: no such {what}")
    try:
        return tomllib.loads(path.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise SystemFileError(f"{path}: not valid TOML: {exc}") from None
    except UnicodeDecodeError as exc:
        raise SystemFileError(f"{path}: not a text file (UTF-8 TOML expected): byte {exc.start}") from None
    except OSError as exc:
        raise SystemFileError(f"{path}: cannot read the {what}: {exc.strerror or exc}") from None


def _split_target(path: Path, key: str, text: str) -> tuple[str, str]:
    if not isinstance(text, str) or "." not in text:
        raise SystemFileError(f"{path}: {key}: {text!r} is not of the form component.variable")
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
        raise SystemFileError(f"{path}: extends must be the path of a system file")
    parent_path = (path.parent / expand(path, "extends", parent, variables)).resolve()
    if parent_path in seen or parent_path == path.resolve():
        raise SystemFileError(f"{path}: extends = {parent!r} makes a cycle")
    base = _absolute_paths(
        parent_path, _read_with_base(parent_path, variables, (*seen, path.resolve())), variables
    )
    merged = {**base, **{k: v for k, v in doc.items() if k != "components"}}
    comps = dict(base.get("components") or {})
    for name, spec in (doc.get("components") or {}).items():
        if not isinstance(spec, dict) or not isinstance(comps.get(name), dict):
            comps[name] = spec
        else:
            comps[name] = {**comps[name], **spec}
    merged["components"] = comps
    return merged


def load_system(path: str | Path) -> System:
    """Parse a system file: TOML, or SSP (``.ssp`` archive, ``.ssd`` file; see
    :mod:`helicosim.harness.ssp`); raise :class:`SystemFileError` naming file and key."""
    path = Path(path)
    if path.suffix.lower() in (".ssp", ".ssd"):
        from .ssp import load_ssp

        return load_ssp(path)
    variables = placeholders()
    doc = _read_with_base(path, variables)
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
            raise SystemFileError(f'{path}: components.{name}: needs fmu = "path/to/model.fmu"')
        extra = sorted(set(spec) - {"fmu", "start"})
        if extra:
            raise SystemFileError(f"{path}: components.{name}: unknown key(s) {', '.join(extra)}")
        start = spec.get("start", {})
        if not isinstance(start, dict):
            raise SystemFileError(f"{path}: components.{name}.start must be a table")
        if not isinstance(spec["fmu"], str):
            raise SystemFileError(f"{path}: components.{name}.fmu must be a path string")
        fmu = expand(path, f"components.{name}.fmu", spec["fmu"], variables)
        comps[name] = Component(name, (base / fmu).resolve(), dict(start))

    conns = []
    for i, text in enumerate(doc.get("connections", [])):
        m = _CONN.match(text) if isinstance(text, str) else None
        if not m:
            raise SystemFileError(
                f"{path}: connections[{i}]: {text!r} is not 'component.output -> component.input'"
            )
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
        raise SystemFileError(
            f"{path}: order = {order!r} must list every component once: " + ", ".join(comps)
        )

    psets = {
        name: (base / expand(path, f"parameter_sets.{name}", p, variables)).resolve()
        for name, p in doc.get("parameter_sets", {}).items()
    }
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

    return System(
        path=path,
        components=comps,
        connections=conns,
        scenario_inputs=scen,
        optional_columns=optional,
        step=float(step),
        coupling=coupling,
        order=order,
        start_time=float(doc.get("start_time", 0.0)),
        parameter_sets=psets,
        default_parameter_set=default_pset,
        choices=choices,
        metrics=parse_metrics(path, doc.get("metrics", {})),
        description=doc.get("description", ""),
        algebraic_loops=parse_algebraic_loops(path, doc.get("algebraic_loops")),
    )


def load_parameter_set(system: System, name: str) -> dict[tuple[str, str], object]:
    """Start values {(component, variable): value} of a named parameter set."""
    if name not in system.parameter_sets:
        known = ", ".join(sorted(system.parameter_sets)) or "none"
        raise SystemFileError(f"{system.path}: parameter set {name!r} is not defined (known: {known})")
    if system.parameter_sets[name].suffix.lower() == ".ssv":  # SSP: names are component.variable
        from .ssp import read_ssv

        values = read_ssv(system.parameter_sets[name])
        bad = [k for k in values if "." not in k]
        if bad:
            raise SystemFileError(
                f"{system.parameter_sets[name]}: parameter {bad[0]!r} is not component.variable"
            )
        return {tuple(k.split(".", 1)): v for k, v in values.items()}
    doc = read_toml(system.parameter_sets[name], f"parameter set file ({name!r} in {system.path})")
    out = {}
    for comp, values in doc.items():
        if not isinstance(values, dict):
            raise SystemFileError(
                f"{system.parameter_sets[name]}: '{comp}' must be a table [{comp}] of "
                f"variable = value (parameter set {name!r})"
            )
        for var, value in values.items():
            out[(comp, var)] = value
    return out
