"""SSP 1.0 (System Structure and Parameterization) import into a system model.

Import (``--system loop.ssp`` or ``.ssd``, of this project or another tool): components,
connections, linear transformations (used instead of the units' conversion), connections
without a transformation converted by the ports' units (unless ``suppressUnitConversion``),
system input connectors as scenario columns, ``.ssv`` parameter bindings (inline or as
files; on the system: a parameter set; on a component: its start values), and the
helicosim annotation when present (otherwise Gauss-Seidel in the listed order, the step
from a fixed-step master annotation or the FMUs' default experiments). What the harness
cannot honour - a variable-step master, sub-systems, signal dictionaries, parameter
mappings, mapping transformations, non-FMU components - is listed, and the contract
check reports it as a problem.

The file is read in two passes: :func:`read_structure` reads the XML into fmpy's SSD object
model (:mod:`fmpy.ssp.ssd`: ``SystemStructureDescription``, ``System``, ``Component``,
``Connector``, ``Connection``, ``ParameterBinding``, ``ParameterSet``...), with what fmpy's
own ``read_ssd`` leaves out (connector types and units, the transformations of connections,
masters, the default experiment, annotations; ``.ssd`` files beside their FMUs; no schema
validation, which :func:`schema_problems` reports); :func:`load_ssp` maps that model onto
the system model.
"""

from __future__ import annotations

import hashlib
import json
import math
import shutil
import tempfile
import zipfile
from pathlib import Path
from typing import Annotated, Any, Literal
from xml.etree import ElementTree as ET

import msgspec
from fmpy import read_model_description
from fmpy.ssp import ssd as fssd
from lxml import etree

from helicosim.errors import HelicosimError, SystemFileError
from helicosim.harness.fmi.numbers import is_decimal, is_whole
from helicosim.harness.fmi.types import SSP_KINDS
from helicosim.pathrule import inside
from helicosim.paths import cache_dir

from .model import Component, Connection, MetricSpec, System, parse_metrics
from .ssp_names import ANNOTATION, UNPACKED
from .ssp_names import q as _q
from .typed import convert

#: the SSP 1.0 schemas, by the root element they check (fmpy ships the standard's v1.0.1 files)
SCHEMAS = {
    _q("ssd:SystemStructureDescription"): "SystemStructureDescription.xsd",
    _q("ssv:ParameterSet"): "SystemStructureParameterValues.xsd",
}


def schema_problems(path: str | Path) -> list[str]:
    """Every violation of the SSP 1.0 XML schemas in an SSP archive (its
    ``SystemStructure.ssd`` and every ``.ssv`` it holds) or an ``.ssd`` file, each naming the
    member and the line; an empty list when it validates."""
    folder = Path(fssd.__file__).parent / "schema"
    path = Path(path)
    members: list[tuple[str, bytes]] = []
    if path.suffix.lower() in (".ssd", ".ssv"):
        members.append((path.name, path.read_bytes()))
    else:
        with zipfile.ZipFile(path) as z:
            names = z.namelist()
            if "SystemStructure.ssd" not in names:
                return [f"{path}: the archive has no SystemStructure.ssd"]
            members += [(n, z.read(n)) for n in names if n == "SystemStructure.ssd" or n.endswith(".ssv")]
    problems = []
    for name, data in members:
        try:
            doc = etree.fromstring(data)
        except etree.XMLSyntaxError as exc:
            problems.append(f"{name}: not well-formed XML: {exc}")
            continue
        xsd = SCHEMAS.get(doc.tag)
        if xsd is None:
            problems.append(f"{name}: root element {doc.tag} is not an SSP 1.0 document")
            continue
        schema = etree.XMLSchema(etree.parse(str(folder / xsd)))
        if not schema.validate(doc):
            problems += [f"{name}, line {e.line}: {e.message}" for e in schema.error_log]
    return problems


# -- reading into fmpy's SSD object model ------------------------------------------------------
def read_ssv(path: Path, prefix: str = "") -> dict[str, object]:
    """{name: value} of an .ssv file (names with ``prefix`` removed)."""
    try:
        root = ET.parse(path).getroot()
    except (ET.ParseError, OSError) as exc:
        raise SystemFileError(f"{path}: not a readable SSP parameter set: {exc}") from None
    if root.tag != _q("ssv:ParameterSet"):
        raise SystemFileError(
            f"{path}: not an SSP parameter set (its root is {_tag(root)}, not ParameterSet)"
        )
    return parameter_values(_parameter_set(root), path, prefix)


def _tag(el) -> str:
    return el.tag.split("}")[-1]


def _parameter_set(root) -> fssd.ParameterSet:
    """The parameters under ``root`` (an ssv:ParameterSet or ssd:ParameterValues), one
    :class:`fssd.Parameter` per typed value."""
    pset = fssd.ParameterSet(name=root.get("name"))
    for p in root.iter(_q("ssv:Parameter")):
        for child in p:
            pset.parameters.append(
                fssd.Parameter(name=p.get("name", ""), type=_tag(child), value=child.get("value"))
            )
    return pset


def parameter_values(pset: fssd.ParameterSet, where, prefix: str = "") -> dict[str, object]:
    """{name: value} of a parameter set (names with ``prefix`` removed)."""
    out: dict[str, object] = {}
    for p in pset.parameters:
        name, kind, value = p.name, p.type, p.value
        if prefix and name.startswith(prefix):
            name = name[len(prefix) :]
        if name in out:
            raise SystemFileError(f"{where}: parameter {name}: given twice")
        text = str(value).strip() if value is not None else ""
        if kind == "Real" and is_decimal(text) and math.isfinite(float(text)):
            out[name] = float(text)
        elif kind in ("Integer", "Enumeration") and is_whole(text):
            out[name] = int(text)
        elif kind == "Boolean" and text in ("true", "false", "1", "0"):
            out[name] = text in ("true", "1")
        elif kind not in ("Real", "Integer", "Enumeration", "Boolean"):
            raise SystemFileError(f"{where}: parameter {name}: {kind} values are not supported")
        else:
            written = {"Real": "a finite decimal number", "Boolean": "true, false, 1 or 0"}.get(
                kind, "a whole number"
            )
            raise SystemFileError(f"{where}: parameter {name}: {value!r} is not a valid {kind} ({written})")
    return out


def _connectors(el) -> list[fssd.Connector]:
    """The connectors of an element, each with its declared ``type`` and ``unit`` (or None)."""
    out = []
    for c in el.findall(f"{_q('ssd:Connectors')}/{_q('ssd:Connector')}"):
        connector = fssd.Connector(name=c.get("name"), kind=c.get("kind"))
        typed = next((t for t in c if _tag(t) in ("Real", "Integer", "Boolean", "String")), None)
        connector.type = _tag(typed) if typed is not None else None
        connector.unit = typed.get("unit") if typed is not None else None
        out.append(connector)
    return out


def _bindings(el) -> list[fssd.ParameterBinding]:
    out = []
    for b in el.iter(_q("ssd:ParameterBinding")):
        binding = fssd.ParameterBinding(source=b.get("source"), prefix=b.get("prefix"))
        inline = b.find(_q("ssd:ParameterValues"))
        if inline is not None:
            binding.parameterValues.append(_parameter_set(inline))
        if b.find(_q("ssd:ParameterMapping")) is not None:
            binding.parameterMapping.append(fssd.ParameterMapping())
        out.append(binding)
    return out


def _element(el):
    """A Component (its connectors and parameter bindings), or for another element an
    ``fssd.Element`` whose ``tag`` says what it is."""
    if _tag(el) != "Component":
        other = fssd.Element(name=el.get("name"))
        other.tag = _tag(el)
        return other
    comp = fssd.Component(
        name=el.get("name"),
        source=el.get("source", ""),
        type=el.get("type", "application/x-fmu-sharedlibrary"),
    )
    comp.connectors = _connectors(el)
    comp.parameterBindings = _bindings(el)
    return comp


_MAPPINGS = (
    "BooleanMappingTransformation",
    "IntegerMappingTransformation",
    "EnumerationMappingTransformation",
)


def _connection(c) -> fssd.Connection:
    """A connection (an empty element name is the system: OMSimulator writes ""), with its
    linear transformation (factor and offset as written), the mapping transformations it
    names and its ``suppressUnitConversion``."""
    conn = fssd.Connection(
        startElement=c.get("startElement") or None,
        startConnector=c.get("startConnector"),
        endElement=c.get("endElement") or None,
        endConnector=c.get("endConnector"),
    )
    t = c.find(_q("ssc:LinearTransformation"))
    conn.linearTransformation = (
        fssd.LinearTransformation(t.get("factor", 1.0), t.get("offset", 0.0)) if t is not None else None
    )
    conn.mappings = [kind for kind in _MAPPINGS if c.find(_q(f"ssc:{kind}")) is not None]
    conn.suppressUnitConversion = c.get("suppressUnitConversion") == "true"
    return conn


class AnnotationTable(msgspec.Struct, forbid_unknown_fields=True):
    """The helicosim annotation's JSON: what SSP has no element for (as ``export-ssp`` writes
    it; the keys of a TOML system file of the same names)."""

    step: Annotated[float, msgspec.Meta(gt=0, description="the communication step [s]")] | None = None
    coupling: Literal["gauss-seidel", "jacobi"] = "gauss-seidel"
    order: Annotated[list[str] | None, msgspec.Meta(description="the components' names")] = None
    start_time: Annotated[float, msgspec.Meta(description="[s]")] | None = None
    optional_columns: Annotated[list[str], msgspec.Meta(description="system input connectors")] = []
    parameter_sets: Annotated[dict[str, str], msgspec.Meta(description="name = an .ssv member")] = {}
    default_parameter_set: str | None = None
    choices: Annotated[
        dict[str, dict[str, dict[str, Any]]],
        msgspec.Meta(description='{GROUP: {OPTION: {"component.variable": value}}}'),
    ] = {}
    metrics: Annotated[dict[str, Any], msgspec.Meta(description="the [metrics] table of a system file")] = {}


def _annotation(path: Path, root) -> dict:
    """The helicosim annotation's JSON, its shape checked ({} without one)."""
    info: dict = {}
    for ann in root.iter(_q("ssc:Annotation")):
        if ann.get("type") == ANNOTATION:
            child = next(iter(ann), None)
            try:
                info = json.loads(child.text or "{}") if child is not None else {}
            except json.JSONDecodeError as exc:
                raise SystemFileError(f"{path}: the {ANNOTATION} annotation is not JSON: {exc}") from None
            if not isinstance(info, dict):
                raise SystemFileError(f"{path}: the {ANNOTATION} annotation must be a JSON object")
            convert(info, AnnotationTable, path, f"annotation {ANNOTATION}")
    return info


def _start_key(path: Path, where: str, key: str) -> tuple[str, str]:
    """(component, variable) of an annotation's ``component.variable`` key."""
    comp, dot, var = key.partition(".")
    if not dot:
        raise SystemFileError(
            f"{path}: the {ANNOTATION} annotation: {where}: {key!r} is not component.variable"
        )
    return comp, var


def _masters(root) -> fssd.SimulationInformation:
    """The masters anywhere in the description: the first fixed-step master with a step size,
    and every variable-step master (``variableStepMaster`` is their list)."""
    fixed, variable = None, []
    for el in root.iter():
        if _tag(el) == "VariableStepMaster":
            variable.append(fssd.VariableStepMaster())
        if _tag(el) == "FixedStepMaster" and fixed is None and el.get("stepSize"):
            fixed = fssd.FixedStepMaster(stepSize=el.get("stepSize"))
    return fssd.SimulationInformation(fixedStepMaster=fixed, variableStepMaster=variable)


def read_structure(path: Path, ssd: Path) -> fssd.SystemStructureDescription:
    """The SSD file ``ssd`` (of the SSP ``path``) as fmpy's object model; its helicosim
    annotation's JSON is ``annotations[0]`` (or {})."""
    try:
        root = ET.parse(ssd).getroot()
    except (ET.ParseError, OSError) as exc:
        raise SystemFileError(f"{path}: cannot read {ssd.name}: {exc}") from None
    if root.tag != _q("ssd:SystemStructureDescription"):
        raise SystemFileError(f"{path}: not an SSP 1.0 system structure description")
    sys_el = root.find(_q("ssd:System"))
    if sys_el is None:
        raise SystemFileError(f"{path}: the description has no System")
    elements = sys_el.find(_q("ssd:Elements"))
    names: set[str] = set()
    for i, el in enumerate(list(elements) if elements is not None else []):
        name = el.get("name")
        if not name:
            raise SystemFileError(f"{path}: element {i + 1} of the system ({_tag(el)}) has no name")
        if name in names:
            raise SystemFileError(f"{path}: two elements of the system are named {name!r}")
        names.add(name)
    system = fssd.System(
        name=sys_el.get("name"),
        description=sys_el.get("description", ""),
        elements=[_element(el) for el in (list(elements) if elements is not None else [])],
        connections=[
            _connection(c) for c in sys_el.findall(f"{_q('ssd:Connections')}/{_q('ssd:Connection')}")
        ],
        simulationInformation=_masters(root),
    )
    system.connectors = _connectors(sys_el)
    system.parameterBindings = [
        b for b in (sys_el.find(_q("ssd:ParameterBindings")),) if b is not None for b in _bindings(b)
    ]
    de_el = root.find(_q("ssd:DefaultExperiment"))
    de = None
    if de_el is not None:
        de = fssd.DefaultExperiment()
        de.startTime = _seconds(path, "DefaultExperiment startTime", de_el.get("startTime", "0"))
    return fssd.SystemStructureDescription(
        name=root.get("name"), system=system, defaultExperiment=de, annotations=[_annotation(path, root)]
    )


def _seconds(path: Path, where: str, text: str) -> float:
    """An attribute's time [s], a finite decimal number (xs:double)."""
    written = str(text).strip()
    if not (is_decimal(written) and math.isfinite(float(written))):
        raise SystemFileError(f"{path}: {where} = {text!r}: expected a finite number of seconds")
    return float(written)


# -- the object model onto the system model ----------------------------------------------------


def _connector_problems(comp: fssd.Component, fmu: Path) -> list[str]:
    """A component's connectors must say what its FMU has: the variable, its causality, its
    type and (Real) its unit; an SSP that declares otherwise does not describe this FMU."""
    if not comp.connectors or not fmu.is_file():
        return []  # a missing FMU is the contract check's problem
    try:
        variables = {v.name: v for v in read_model_description(str(fmu)).modelVariables}
    except Exception:  # noqa: BLE001 - an unreadable FMU is the contract check's problem
        return []
    problems = []
    for c in comp.connectors:
        what = f"component {comp.name!r}: connector {c.name!r}"
        v = variables.get(c.name)
        if v is None:
            problems.append(f"{what}: the FMU {fmu.name} has no such variable")
            continue
        if c.kind in ("input", "output", "parameter") and c.kind != v.causality:
            problems.append(f"{what} is declared {c.kind}, the FMU's variable is {v.causality}")
        if c.type is None:
            continue
        actual = SSP_KINDS.get(v.type, v.type)
        if c.type != actual:
            problems.append(f"{what} is declared {c.type}, the FMU's variable is {actual}")
        elif c.type == "Real" and c.unit and c.unit != (v.unit or ""):
            problems.append(f"{what} is declared in {c.unit}, the FMU's variable is in {v.unit or 'no unit'}")
    return problems


def _inside(path: Path, ssd: Path, source: str, what: str) -> Path:
    """A file an SSP names, inside the archive (or the .ssd's folder); nothing outside."""
    try:
        return inside(ssd.parent, source, "")
    except HelicosimError:
        raise SystemFileError(
            f"{path}: {what} {source!r} leaves the SSP (only files inside it are read)"
        ) from None


#: the most an SSP archive may unpack to [bytes] (its FMUs and parameter sets; a larger one is
#: given as its unpacked .ssd), and, above :data:`MAX_RATIO_FROM`, to this many times its size
MAX_UNPACKED_BYTES = 1 << 30
MAX_RATIO, MAX_RATIO_FROM = 100, 100 << 20


def _check_unpacked_size(path: Path, total: int, size: int, where: Path) -> None:
    """Refuse an archive whose members would fill the disk, exceed :data:`MAX_UNPACKED_BYTES`
    or, beyond :data:`MAX_RATIO_FROM`, unpack to :data:`MAX_RATIO` times its own size (a
    zip bomb: FMUs and parameter sets compress a few times), before anything is written."""
    if total > MAX_UNPACKED_BYTES or (total > MAX_RATIO_FROM and total > MAX_RATIO * size):
        raise SystemFileError(
            f"{path}: its {size} bytes unpack to {total} (at most {MAX_UNPACKED_BYTES} bytes, and "
            f"{MAX_RATIO} times the archive above {MAX_RATIO_FROM}): unpack it yourself and give its "
            "SystemStructure.ssd"
        )
    free = shutil.disk_usage(where).free
    if total > free:
        raise SystemFileError(f"{path}: unpacks to {total} bytes, {free} are free in {where}")


def _unpacked(path: Path) -> Path:
    """The folder of an .ssd, or the SSP archive extracted into the cache by its hash."""
    if path.suffix.lower() == ".ssd":
        return path.parent
    if not path.is_file():
        raise SystemFileError(
            f"{path}: is a folder, not an SSP file" if path.is_dir() else f"{path}: no such SSP file"
        )
    data = path.read_bytes()
    folder = cache_dir() / "ssp" / hashlib.sha256(data).hexdigest()[:16]
    if not (folder / "SystemStructure.ssd").is_file():
        try:  # a folder of this process's own: another process may extract the same archive at once
            folder.parent.mkdir(parents=True, exist_ok=True)
            tmp = Path(tempfile.mkdtemp(prefix=f".{folder.name}.", dir=folder.parent))
        except OSError as exc:
            raise SystemFileError(
                f"{path}: cannot extract it into {folder.parent}: {exc.strerror or exc}"
            ) from None
        try:
            try:
                with zipfile.ZipFile(path) as z:
                    _check_unpacked_size(
                        path, sum(i.file_size for i in z.infolist()), len(data), folder.parent
                    )
                    z.extractall(tmp)
            except (zipfile.BadZipFile, OSError) as exc:
                raise SystemFileError(f"{path}: not an SSP archive: {exc}") from None
            if not (tmp / "SystemStructure.ssd").is_file():
                raise SystemFileError(f"{path}: the archive has no SystemStructure.ssd")
            try:
                tmp.replace(folder)
            except OSError:  # another process put the same content there first
                if not (folder / "SystemStructure.ssd").is_file():
                    shutil.rmtree(folder, ignore_errors=True)
                    tmp.replace(folder)
        finally:
            shutil.rmtree(tmp, ignore_errors=True)
    UNPACKED[str(folder)] = path  # errors name the archive, not this copy
    return folder


def _transform(
    path: Path, conn: fssd.Connection, what: str, unsupported: list[str]
) -> tuple[float, float] | None:
    """A connection's (factor, offset): its linear transformation, (1, 0) when it suppresses
    the unit conversion, None for the units' conversion."""
    for kind in conn.mappings:
        unsupported.append(f"{what}: a {kind} is not supported (linear transformations are)")
    t = conn.linearTransformation
    if t is None:
        return (1.0, 0.0) if conn.suppressUnitConversion else None
    try:
        return float(t.factor), float(t.offset)
    except ValueError:
        raise SystemFileError(f"{path}: {what}: the linear transformation is not numeric") from None


def annotation_of(path: str | Path) -> dict:
    """The helicosim annotation's JSON of an SSP archive or an .ssd file (its shape checked;
    {} without one): what an export of the system carries on, the metrics' table as written."""
    path = Path(path).resolve()
    ssd = _unpacked(path) / "SystemStructure.ssd" if path.suffix.lower() == ".ssp" else path
    return read_structure(path, ssd).annotations[0]


def load_ssp(path: str | Path) -> System:
    """A :class:`System` from an SSP archive or an .ssd file (see the module docstring)."""
    path = Path(path).resolve()
    folder = _unpacked(path)
    ssd = folder / "SystemStructure.ssd" if path.suffix.lower() == ".ssp" else path
    doc = read_structure(path, ssd)
    info, sys_obj = doc.annotations[0], doc.system
    unsupported = [
        "a variable-step master is not supported: helicosim steps at a fixed communication step "
        "(give the step in a FixedStepMaster or the helicosim annotation)"
        for _ in sys_obj.simulationInformation.variableStepMaster
    ]
    comps = _components(path, ssd, sys_obj, unsupported)
    connections, scenario, transforms = _connections(path, sys_obj, unsupported)
    psets, default = _parameter_sets(path, ssd, sys_obj, info, unsupported)
    if info.get("default_parameter_set"):
        default = info["default_parameter_set"]
        if default not in psets:
            raise SystemFileError(
                f"{path}: annotation {ANNOTATION}.default_parameter_set = {default!r}: not one of its "
                f"parameter sets (known: {', '.join(sorted(psets)) or 'none'})"
            )
    order = info.get("order") or list(comps)
    choices = {
        g: {
            o: {_start_key(path, f"choices.{g}.{o}", k): v for k, v in vals.items()}
            for o, vals in opts.items()
        }
        for g, opts in (info.get("choices") or {}).items()
    }
    de = doc.defaultExperiment
    return System(
        path=path,
        components=comps,
        connections=connections,
        scenario_inputs=scenario,
        optional_columns=[c for c in info.get("optional_columns", []) if c in scenario],
        step=_step(path, info, sys_obj, comps),
        coupling=info.get("coupling", "gauss-seidel"),
        order=[o for o in order if o in comps] + [c for c in comps if c not in order],
        start_time=float(info.get("start_time", de.startTime if de is not None else 0.0)),
        parameter_sets=psets,
        default_parameter_set=default,
        choices=choices,
        metrics=parse_metrics(path, info["metrics"]) if info.get("metrics") else MetricSpec(),
        description=sys_obj.description,
        scenario_transforms=transforms,
        unsupported=unsupported,
    )


def _components(path: Path, ssd: Path, sys_obj: fssd.System, unsupported: list[str]) -> dict[str, Component]:
    """The FMU components, each with its start values from its parameter bindings."""
    comps: dict[str, Component] = {}
    for el in sys_obj.elements:
        if not isinstance(el, fssd.Component):
            unsupported.append(f"element {el.name!r}: a {el.tag} is not supported (components of FMUs are)")
            continue
        if el.type != "application/x-fmu-sharedlibrary":
            unsupported.append(f"component {el.name!r}: type {el.type} is not supported (FMUs are)")
            continue
        fmu = _inside(path, ssd, el.source, f"component {el.name!r}: source")
        if not fmu.is_file():
            raise SystemFileError(
                f"{path}: component {el.name!r}: source {el.source!r} is not a file in the SSP"
            )
        start: dict[str, object] = {}
        for b in el.parameterBindings:
            start.update(_binding(path, ssd, b, f"component {el.name!r}", unsupported))
        unsupported += _connector_problems(el, fmu)
        comps[el.name] = Component(el.name, fmu, start)
    if not comps:
        raise SystemFileError(f"{path}: the system has no FMU component")
    return comps


def _connections(path: Path, sys_obj: fssd.System, unsupported: list[str]):
    """(connections between components, {system input: its (component, variable)s},
    {(input, component, variable): (factor, offset)})."""
    sys_inputs = {c.name for c in sys_obj.connectors if c.kind == "input"}
    connections: list[Connection] = []
    scenario: dict[str, list[tuple[str, str]]] = {}
    transforms: dict[tuple[str, str, str], tuple[float, float]] = {}
    for i, c in enumerate(sys_obj.connections):
        se, sc, ee, ec = c.startElement, c.startConnector, c.endElement, c.endConnector
        what = f"connection {i + 1} ({se or 'system'}.{sc} -> {ee or 'system'}.{ec})"
        t = _transform(path, c, what, unsupported)
        if se is None and ee is not None:
            if sc not in sys_inputs:
                unsupported.append(f"{what}: the system connector {sc!r} is not an input")
                continue
            scenario.setdefault(sc, []).append((ee, ec))
            if t is not None:
                transforms[(sc, ee, ec)] = t
        elif se is not None and ee is not None:
            factor, offset = t if t is not None else (None, None)
            connections.append(Connection(se, sc, ee, ec, factor, offset))
        # a connection to a system output: the source is recorded anyway
    return connections, scenario, transforms


def _parameter_sets(path: Path, ssd: Path, sys_obj: fssd.System, info: dict, unsupported: list[str]):
    """({name: .ssv file}, the default set): the annotation's sets and the system's bindings."""
    psets, default = {}, None
    for name, member in (info.get("parameter_sets") or {}).items():
        psets[name] = _inside(path, ssd, member, f"parameter set {name!r}")
    for b in sys_obj.parameterBindings:
        if b.source:
            p = _inside(path, ssd, b.source, "system parameter binding: source")
            pname = next((n for n, q in psets.items() if q == p), None) or p.stem
            psets[pname] = p
            default = default or pname
        if b.parameterValues:
            unsupported.append("inline parameter values on the system are not supported (use an .ssv file)")
        if b.parameterMapping:
            unsupported.append("system parameter binding: parameter mappings (.ssm) are not supported")
        if b.prefix:
            unsupported.append(
                "system parameter binding: a prefix is not supported (names are component.variable)"
            )
    return psets, default


def _step(path: Path, info: dict, sys_obj: fssd.System, comps: dict[str, Component]) -> float:
    """The annotation's step, else the fixed-step master's, else the FMUs' smallest default
    experiment step (0.01 s without one)."""
    step = info.get("step")
    master = sys_obj.simulationInformation.fixedStepMaster
    if step is None and master is not None:
        step = _seconds(path, "FixedStepMaster stepSize", master.stepSize)
    if step is None:
        steps = []
        for c in comps.values():
            try:
                de = read_model_description(str(c.fmu), validate=False).defaultExperiment
                if de is not None and de.stepSize:
                    steps.append(float(de.stepSize))
            except Exception:  # noqa: BLE001 - reported by the contract check
                pass
        step = min(steps) if steps else 0.01
    if not (isinstance(step, (int, float)) and step > 0 and math.isfinite(step)):
        raise SystemFileError(f"{path}: step {step!r} must be a positive number of seconds")
    return float(step)


def _binding(
    path: Path, ssd: Path, b: fssd.ParameterBinding, what: str, unsupported: list[str]
) -> dict[str, object]:
    prefix = b.prefix or ""
    values = {}
    if b.source:
        values.update(read_ssv(_inside(path, ssd, b.source, "parameter binding: source"), prefix))
    for pset in b.parameterValues:
        values.update(parameter_values(pset, f"{path}: {what}", prefix))
    if b.parameterMapping:
        unsupported.append(f"{what}: parameter mappings (.ssm) are not supported")
    return values
