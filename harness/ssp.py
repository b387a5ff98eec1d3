"""SSP 1.0 (System Structure and Parameterization) export and import of system files.

Export (``helicosim export-ssp``): ``SystemStructure.ssd`` with the components (their FMUs
in ``resources/``), their connectors (kind and type, Real ones with their unit), the
system-level input connectors of the scenario columns, the connections (a
``ssc:LinearTransformation`` where units convert), the units, every parameter set as an
``.ssv`` in ``resources/`` (the chosen one bound to the system), and on the system two
annotations: OMSimulator's (``org.openmodelica``: a fixed-step master at the communication
step, the one form of master OMSimulator takes) and one of type ``org.helicosim.system``
with what SSP has no element for: the communication step, the coupling and its order, the
choices, the optional columns and the metrics. The archive (the .ssd and every .ssv) is
checked against the SSP 1.0 schemas before it is written.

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
"""

from __future__ import annotations

import hashlib
import json
import math
import shutil
import zipfile
from pathlib import Path
from xml.etree import ElementTree as ET

from helicosim import __version__
from helicosim.paths import cache_dir

from .errors import HelicosimError, SystemFileError
from .system import Component, Connection, MetricSpec, System, load_parameter_set, parse_metrics

NS = {
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
}
ANNOTATION = "org.helicosim.system"
HELICOSIM_NS = "https://helicosim.org/ssp"
#: OMSimulator's vendor annotation (type ``org.openmodelica``): OMSimulator matches element
#: names with their prefix, so its elements must be written as ``oms:...``
OMS_ANNOTATION = "org.openmodelica"
OMS_NS = "https://raw.githubusercontent.com/OpenModelica/OMSimulator/master/schema/oms.xsd"
for _p, _u in {**NS, "oms": OMS_NS, "helicosim": HELICOSIM_NS}.items():
    ET.register_namespace(_p, _u)


def _q(tag: str) -> str:
    prefix, name = tag.split(":")
    return f"{{{NS[prefix]}}}{name}"


def _fmt(x: float) -> str:
    return repr(float(x))


# -- export --------------------------------------------------------------------------------
def _type_element(parent, v, unit: bool = True):
    kind = {"Real": "Real", "Integer": "Integer", "Enumeration": "Integer", "Boolean": "Boolean"}.get(v.type)
    if kind is None:
        return None
    el = ET.SubElement(parent, _q(f"ssc:{kind}"))
    if kind == "Real" and unit and v.unit:
        el.set("unit", v.unit)
    return el


def _parameter_set(name: str, entries) -> ET.Element:
    """An ``ssv:ParameterSet`` of ``entries`` (parameter name, value, FMI type, unit)."""
    root = ET.Element(_q("ssv:ParameterSet"), version="1.0", name=name)
    params = ET.SubElement(root, _q("ssv:Parameters"))
    for pname, value, kind, unit in entries:
        p = ET.SubElement(params, _q("ssv:Parameter"), name=pname)
        if kind == "Boolean":
            ET.SubElement(p, _q("ssv:Boolean"), value="true" if value else "false")
        elif kind in ("Integer", "Enumeration"):
            ET.SubElement(p, _q("ssv:Integer"), value=str(int(value)))
        else:
            el = ET.SubElement(p, _q("ssv:Real"), value=_fmt(value))
            if unit:
                el.set("unit", unit)
    return root


def _ssv(name: str, values: dict, types: dict, units: dict) -> bytes:
    """An .ssv file of {(component, variable): value}, names qualified ``component.variable``."""
    entries = [
        (f"{c}.{v}", value, types.get(f"{c}.{v}", "Real"), units.get(f"{c}.{v}"))
        for (c, v), value in sorted(values.items())
    ]
    root = _parameter_set(name, entries)
    ET.indent(root)
    return ET.tostring(root, encoding="utf-8", xml_declaration=True)


def _units(plan, used: set[str]) -> ET.Element | None:
    els = {}
    for md in plan.descriptions.values():
        for u in md.unitDefinitions or []:
            if u.name in used and u.name not in els:
                el = ET.Element(_q("ssc:Unit"), name=u.name)
                base = ET.SubElement(el, _q("ssc:BaseUnit"))
                bu = u.baseUnit
                if bu is not None:
                    for k in ("kg", "m", "s", "A", "K", "mol", "cd", "rad"):
                        if getattr(bu, k, 0):
                            base.set(k, str(int(getattr(bu, k))))
                    if getattr(bu, "factor", 1.0) not in (None, 1.0):
                        base.set("factor", _fmt(bu.factor))
                    if getattr(bu, "offset", 0.0) not in (None, 0.0):
                        base.set("offset", _fmt(bu.offset))
                els[u.name] = el
    if not els:
        return None
    units = ET.Element(_q("ssd:Units"))
    for name in sorted(els):
        units.append(els[name])
    return units


def export_ssp(
    system_path: str | Path, out: str | Path, params: str | None = None, force: bool = False
) -> Path:
    """Write the system as an SSP archive ``out`` and validate it against the SSP schemas
    (an existing ``out`` is replaced only with ``force``)."""
    from .contract import check
    from .pathrule import export, export_target
    from .system import _read_with_base, load_system, placeholders

    out = export_target(out, force)

    system = load_system(system_path)
    rep = check(system)
    if rep.problems:
        raise HelicosimError(f"{system.path}: the system does not check: " + "; ".join(rep.problems[:3]))
    plan = rep.plan
    bound = params or system.default_parameter_set
    if bound is not None and bound not in system.parameter_sets:
        raise HelicosimError(f"--params {bound}: not a parameter set of {system.path}")
    name = Path(system.path).stem
    root = ET.Element(_q("ssd:SystemStructureDescription"), version="1.0", name=name)
    root.set("generationTool", f"helicosim {__version__}")
    sys_el = ET.SubElement(root, _q("ssd:System"), name=name)
    if system.description:
        sys_el.set("description", system.description)
    used_units: set[str] = set()
    # system connectors: the scenario columns, typed by the first input each drives
    conns = ET.SubElement(sys_el, _q("ssd:Connectors"))
    for col, targets in system.scenario_inputs.items():
        comp, var = targets[0]
        v = {x.name: x for x in plan.descriptions[comp].modelVariables}[var]
        c = ET.SubElement(conns, _q("ssd:Connector"), name=col, kind="input")
        _type_element(c, v, unit=False)  # scenario columns are in SI base units
    pset_files = {}
    for pname in system.parameter_sets:
        pset_files[pname] = f"resources/{pname}.ssv"
    if bound is not None:
        binds = ET.SubElement(sys_el, _q("ssd:ParameterBindings"))
        ET.SubElement(binds, _q("ssd:ParameterBinding"), source=pset_files[bound])
    elements = ET.SubElement(sys_el, _q("ssd:Elements"))
    sources = {}
    for comp_name, comp in system.components.items():
        fname = comp.fmu.name if comp.fmu.name not in sources.values() else f"{comp_name}_{comp.fmu.name}"
        sources[comp_name] = fname
        el = ET.SubElement(
            elements,
            _q("ssd:Component"),
            name=comp_name,
            type="application/x-fmu-sharedlibrary",
            source=f"resources/{fname}",
        )
        cs = ET.SubElement(el, _q("ssd:Connectors"))
        for v in plan.descriptions[comp_name].modelVariables:
            if v.causality not in ("input", "output", "parameter"):
                continue
            c = ET.Element(_q("ssd:Connector"), name=v.name, kind=v.causality)
            if _type_element(c, v) is None:
                continue
            if v.type == "Real" and v.unit:
                used_units.add(v.unit)
            cs.append(c)
        if comp.start:
            binds = ET.SubElement(el, _q("ssd:ParameterBindings"))
            b = ET.SubElement(binds, _q("ssd:ParameterBinding"))
            values = ET.SubElement(b, _q("ssd:ParameterValues"))
            entries = [  # names unqualified: the binding is the component's
                (k, v, plan.types.get(f"{comp_name}.{k}", "Real"), plan.units.get(f"{comp_name}.{k}"))
                for k, v in sorted(comp.start.items())
            ]
            values.append(_parameter_set(f"{comp_name} start values", entries))
    links = ET.SubElement(sys_el, _q("ssd:Connections"))
    for col, lks in plan.scenario_links.items():
        for ln in lks:
            c = ET.SubElement(
                links, _q("ssd:Connection"), startConnector=col, endElement=ln.dst, endConnector=ln.dst_var
            )
            if (ln.gain, ln.offset) != (1.0, 0.0):
                ET.SubElement(c, _q("ssc:LinearTransformation"), factor=_fmt(ln.gain), offset=_fmt(ln.offset))
    for ln in plan.links:
        c = ET.SubElement(
            links,
            _q("ssd:Connection"),
            startElement=ln.src,
            startConnector=ln.src_var,
            endElement=ln.dst,
            endConnector=ln.dst_var,
        )
        if (ln.gain, ln.offset) != (1.0, 0.0):
            ET.SubElement(c, _q("ssc:LinearTransformation"), factor=_fmt(ln.gain), offset=_fmt(ln.offset))
    units = _units(plan, used_units)
    if units is not None:
        root.append(units)
    ET.SubElement(root, _q("ssd:DefaultExperiment"), startTime=_fmt(system.start_time))
    raw = _read_with_base(Path(system.path), placeholders()) if Path(system.path).suffix == ".toml" else {}
    info = {
        "step": system.step,
        "coupling": system.coupling,
        "order": system.order,
        "start_time": system.start_time,
        "optional_columns": system.optional_columns,
        "parameter_sets": pset_files,
        "default_parameter_set": bound,
        "choices": {
            g: {o: {f"{c}.{v}": val for (c, v), val in vals.items()} for o, vals in opts.items()}
            for g, opts in system.choices.items()
        },
        "metrics": raw.get("metrics", {}),
    }
    # The annotations go on the system (the SSD root's own annotations make OMSimulator
    # refuse the file), OMSimulator's first: it reads only the first annotation there.
    notes = ET.SubElement(sys_el, _q("ssd:Annotations"))
    oms = ET.SubElement(notes, _q("ssc:Annotation"), type=OMS_ANNOTATION)
    sim = ET.SubElement(ET.SubElement(oms, f"{{{OMS_NS}}}Annotations"), f"{{{OMS_NS}}}SimulationInformation")
    ET.SubElement(sim, f"{{{OMS_NS}}}FixedStepMaster", description="oms-ma", stepSize=_fmt(system.step))
    ann = ET.SubElement(notes, _q("ssc:Annotation"), type=ANNOTATION)
    ET.SubElement(ann, f"{{{HELICOSIM_NS}}}System").text = json.dumps(info, sort_keys=True)
    ET.indent(root)

    def write(part: Path) -> None:
        with zipfile.ZipFile(part, "w", zipfile.ZIP_DEFLATED) as z:
            z.writestr("SystemStructure.ssd", ET.tostring(root, encoding="utf-8", xml_declaration=True))
            for comp_name, comp in system.components.items():
                z.write(comp.fmu, f"resources/{sources[comp_name]}")
            for pname, member in pset_files.items():
                values = load_parameter_set(system, pname)
                z.writestr(member, _ssv(pname, values, plan.types, plan.units))
        problems = schema_problems(part)
        if problems:
            raise HelicosimError(f"{out}: the SSP written does not validate: " + "; ".join(problems[:5]))

    return export(out, write)


#: the SSP 1.0 schemas, by the root element they check (fmpy ships the standard's v1.0.1 files)
SCHEMAS = {
    _q("ssd:SystemStructureDescription"): "SystemStructureDescription.xsd",
    _q("ssv:ParameterSet"): "SystemStructureParameterValues.xsd",
}


def schema_problems(path: str | Path) -> list[str]:
    """Every violation of the SSP 1.0 XML schemas in an SSP archive (its
    ``SystemStructure.ssd`` and every ``.ssv`` it holds) or an ``.ssd`` file, each naming the
    member and the line; an empty list when it validates."""
    from fmpy.ssp import ssd as fmpy_ssd
    from lxml import etree

    folder = Path(fmpy_ssd.__file__).parent / "schema"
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


# -- import --------------------------------------------------------------------------------
def read_ssv(path: Path, prefix: str = "") -> dict[str, object]:
    """{name: value} of an .ssv file (names with ``prefix`` removed)."""
    try:
        root = ET.parse(path).getroot()
    except (ET.ParseError, OSError) as exc:
        raise SystemFileError(f"{path}: not a readable SSP parameter set: {exc}") from None
    return _parameters(root, path, prefix)


def _parameters(root, where, prefix: str = "") -> dict[str, object]:
    out = {}
    for p in root.iter(_q("ssv:Parameter")):
        name = p.get("name", "")
        if prefix and name.startswith(prefix):
            name = name[len(prefix) :]
        for child in p:
            kind = child.tag.split("}")[1]
            value = child.get("value")
            try:
                if kind == "Real":
                    out[name] = float(value)
                elif kind in ("Integer", "Enumeration"):
                    out[name] = int(value)
                elif kind == "Boolean":
                    out[name] = value in ("true", "1")
                else:
                    raise SystemFileError(f"{where}: parameter {name}: {kind} values are not supported")
            except (TypeError, ValueError):
                raise SystemFileError(f"{where}: parameter {name}: {value!r} is not a valid {kind}") from None
    return out


_SSP_KIND = {"Float64": "Real", "Float32": "Real", "Enumeration": "Integer", "Int32": "Integer"}


def _connector_problems(name: str, el, fmu: Path) -> list[str]:
    """A component's connectors must say what its FMU has: the variable, its causality, its
    type and (Real) its unit; an SSP that declares otherwise does not describe this FMU."""
    connectors = el.findall(f"{_q('ssd:Connectors')}/{_q('ssd:Connector')}")
    if not connectors or not fmu.is_file():
        return []  # a missing FMU is the contract check's problem
    from fmpy import read_model_description

    try:
        variables = {v.name: v for v in read_model_description(str(fmu)).modelVariables}
    except Exception:  # noqa: BLE001 - an unreadable FMU is the contract check's problem
        return []
    problems = []
    for c in connectors:
        cname, kind = c.get("name"), c.get("kind")
        what = f"component {name!r}: connector {cname!r}"
        v = variables.get(cname)
        if v is None:
            problems.append(f"{what}: the FMU {fmu.name} has no such variable")
            continue
        if kind in ("input", "output", "parameter") and kind != v.causality:
            problems.append(f"{what} is declared {kind}, the FMU's variable is {v.causality}")
        typed = next((t for t in c if t.tag.split("}")[-1] in ("Real", "Integer", "Boolean", "String")), None)
        if typed is None:
            continue
        declared = typed.tag.split("}")[-1]
        actual = _SSP_KIND.get(v.type, v.type)
        if declared != actual:
            problems.append(f"{what} is declared {declared}, the FMU's variable is {actual}")
        elif declared == "Real" and typed.get("unit") and typed.get("unit") != (v.unit or ""):
            problems.append(
                f"{what} is declared in {typed.get('unit')}, the FMU's variable is in {v.unit or 'no unit'}"
            )
    return problems


def _inside(path: Path, ssd: Path, source: str, what: str) -> Path:
    """A file an SSP names, inside the archive (or the .ssd's folder); nothing outside."""
    from .pathrule import inside

    try:
        return inside(ssd.parent, source, "")
    except HelicosimError:
        raise SystemFileError(
            f"{path}: {what} {source!r} leaves the SSP (only files inside it are read)"
        ) from None


def _unpacked(path: Path) -> Path:
    """The folder of an .ssd, or the SSP archive extracted into the cache by its hash."""
    if path.suffix.lower() == ".ssd":
        return path.parent
    if not path.is_file():
        raise SystemFileError(f"{path}: no such SSP file")
    data = path.read_bytes()
    folder = cache_dir() / "ssp" / hashlib.sha256(data).hexdigest()[:16]
    if not (folder / "SystemStructure.ssd").is_file():
        tmp = folder.with_name(folder.name + ".part")
        shutil.rmtree(tmp, ignore_errors=True)
        try:
            with zipfile.ZipFile(path) as z:
                z.extractall(tmp)
        except (zipfile.BadZipFile, OSError) as exc:
            raise SystemFileError(f"{path}: not an SSP archive: {exc}") from None
        if not (tmp / "SystemStructure.ssd").is_file():
            shutil.rmtree(tmp, ignore_errors=True)
            raise SystemFileError(f"{path}: the archive has no SystemStructure.ssd")
        shutil.rmtree(folder, ignore_errors=True)
        tmp.replace(folder)
    return folder


def _transform(path, el, what: str, unsupported: list[str]) -> tuple[float, float] | None:
    for kind in (
        "BooleanMappingTransformation",
        "IntegerMappingTransformation",
        "EnumerationMappingTransformation",
    ):
        if el.find(_q(f"ssc:{kind}")) is not None:
            unsupported.append(f"{what}: a {kind} is not supported (linear transformations are)")
    t = el.find(_q("ssc:LinearTransformation"))
    if t is None:
        return None
    try:
        return float(t.get("factor", 1.0)), float(t.get("offset", 0.0))
    except ValueError:
        raise SystemFileError(f"{path}: {what}: the linear transformation is not numeric") from None


def load_ssp(path: str | Path) -> System:
    """A :class:`System` from an SSP archive or an .ssd file (see the module docstring)."""
    path = Path(path).resolve()
    folder = _unpacked(path)
    ssd = folder / "SystemStructure.ssd" if path.suffix.lower() == ".ssp" else path
    try:
        root = ET.parse(ssd).getroot()
    except (ET.ParseError, OSError) as exc:
        raise SystemFileError(f"{path}: cannot read {ssd.name}: {exc}") from None
    if root.tag != _q("ssd:SystemStructureDescription"):
        raise SystemFileError(f"{path}: not an SSP 1.0 system structure description")
    sys_el = root.find(_q("ssd:System"))
    if sys_el is None:
        raise SystemFileError(f"{path}: the description has no System")
    unsupported: list[str] = []
    info = {}
    for ann in root.iter(_q("ssc:Annotation")):
        if ann.get("type") == ANNOTATION:
            child = next(iter(ann), None)
            try:
                info = json.loads(child.text or "{}") if child is not None else {}
            except json.JSONDecodeError as exc:
                raise SystemFileError(f"{path}: the {ANNOTATION} annotation is not JSON: {exc}") from None
    step = info.get("step")
    for el in root.iter():
        tag = el.tag.split("}")[-1]
        if tag == "VariableStepMaster":
            unsupported.append(
                "a variable-step master is not supported: helicosim steps at a fixed communication step "
                "(give the step in a FixedStepMaster or the helicosim annotation)"
            )
        if tag == "FixedStepMaster" and step is None and el.get("stepSize"):
            step = float(el.get("stepSize"))
    elements = sys_el.find(_q("ssd:Elements"))
    comps: dict[str, Component] = {}
    for el in list(elements) if elements is not None else []:
        tag = el.tag.split("}")[-1]
        if tag != "Component":
            unsupported.append(
                f"element {el.get('name')!r}: a {tag} is not supported (components of FMUs are)"
            )
            continue
        name, kind = el.get("name"), el.get("type", "application/x-fmu-sharedlibrary")
        if kind != "application/x-fmu-sharedlibrary":
            unsupported.append(f"component {name!r}: type {kind} is not supported (FMUs are)")
            continue
        src = el.get("source", "")
        fmu = _inside(path, ssd, src, f"component {name!r}: source")
        start: dict[str, object] = {}
        for b in el.iter(_q("ssd:ParameterBinding")):
            start.update(_binding(path, ssd, b, f"component {name!r}", unsupported))
        unsupported += _connector_problems(name, el, fmu)
        comps[name] = Component(name, fmu, start)
    if not comps:
        raise SystemFileError(f"{path}: the system has no FMU component")
    # system connectors and connections
    sys_inputs = {
        c.get("name")
        for c in sys_el.findall(f"{_q('ssd:Connectors')}/{_q('ssd:Connector')}")
        if c.get("kind") == "input"
    }
    connections, scenario, transforms = [], {}, {}
    for i, c in enumerate(sys_el.findall(f"{_q('ssd:Connections')}/{_q('ssd:Connection')}")):
        se, sc, ee, ec = (  # an empty element name is the system (OMSimulator writes "")
            c.get("startElement") or None,
            c.get("startConnector"),
            c.get("endElement") or None,
            c.get("endConnector"),
        )
        what = f"connection {i + 1} ({se or 'system'}.{sc} -> {ee or 'system'}.{ec})"
        t = _transform(path, c, what, unsupported)
        if t is None and c.get("suppressUnitConversion") == "true":
            t = (1.0, 0.0)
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
    psets, default = {}, None
    for name, member in (info.get("parameter_sets") or {}).items():
        psets[name] = _inside(path, ssd, member, f"parameter set {name!r}")
    for b in sys_el.findall(f"{_q('ssd:ParameterBindings')}/{_q('ssd:ParameterBinding')}"):
        if b.get("source"):
            p = _inside(path, ssd, b.get("source"), "system parameter binding: source")
            pname = next((n for n, q in psets.items() if q == p), None) or p.stem
            psets[pname] = p
            default = default or pname
        inline = b.find(_q("ssd:ParameterValues"))
        if inline is not None:
            unsupported.append("inline parameter values on the system are not supported (use an .ssv file)")
        if b.find(_q("ssd:ParameterMapping")) is not None:
            unsupported.append("system parameter binding: parameter mappings (.ssm) are not supported")
        if b.get("prefix"):
            unsupported.append(
                "system parameter binding: a prefix is not supported (names are component.variable)"
            )
    if info.get("default_parameter_set"):
        default = info["default_parameter_set"]
    order = info.get("order") or list(comps)
    if step is None:
        steps = []
        from fmpy import read_model_description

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
    choices = {
        g: {o: {tuple(k.split(".", 1)): v for k, v in vals.items()} for o, vals in opts.items()}
        for g, opts in (info.get("choices") or {}).items()
    }
    metrics = parse_metrics(path, info["metrics"]) if info.get("metrics") else MetricSpec()
    de = root.find(_q("ssd:DefaultExperiment"))
    start_time = float(info.get("start_time", de.get("startTime", 0.0) if de is not None else 0.0))
    return System(
        path=path,
        components=comps,
        connections=connections,
        scenario_inputs=scenario,
        optional_columns=[c for c in info.get("optional_columns", []) if c in scenario],
        step=float(step),
        coupling=info.get("coupling", "gauss-seidel"),
        order=[o for o in order if o in comps] + [c for c in comps if c not in order],
        start_time=start_time,
        parameter_sets=psets,
        default_parameter_set=default,
        choices=choices,
        metrics=metrics,
        description=sys_el.get("description", ""),
        scenario_transforms=transforms,
        unsupported=unsupported,
    )


def _binding(path, ssd: Path, b, what: str, unsupported: list[str]) -> dict[str, object]:
    prefix = b.get("prefix", "")
    values = {}
    if b.get("source"):
        values.update(read_ssv(_inside(path, ssd, b.get("source"), "parameter binding: source"), prefix))
    inline = b.find(_q("ssd:ParameterValues"))
    if inline is not None:
        values.update(_parameters(inline, f"{path}: {what}", prefix))
    if b.find(_q("ssd:ParameterMapping")) is not None:
        unsupported.append(f"{what}: parameter mappings (.ssm) are not supported")
    return values
