"""SSP 1.0 (System Structure and Parameterization) export of a system.

Export (``helicosim export-ssp``): ``SystemStructure.ssd`` with the components (their FMUs
in ``resources/``), their connectors (kind and type, Real ones with their unit), the
system-level input connectors of the scenario columns, the connections (a
``ssc:LinearTransformation`` where units convert), the units, every parameter set as an
``.ssv`` in ``resources/`` (the chosen one bound to the system), on each component its start
values with, for its inputs connected from a component the harness initializes before it,
the source's initial output on the chosen set (the controller's measurement inputs: the
plant's initial encoder readings), and on the system two
annotations: OMSimulator's (``org.openmodelica``: a fixed-step master at the communication
step, the one form of master OMSimulator takes) and one of type ``org.helicosim.system``
with what SSP has no element for: the communication step, the coupling and its order, the
choices, the optional columns and the metrics. The archive (the .ssd and every .ssv) is
checked against the SSP 1.0 schemas before it is written.

Reading SSP is :mod:`helicosim.harness.system.ssp_read`.
"""

from __future__ import annotations

import json
import zipfile
from pathlib import Path
from xml.etree import ElementTree as ET

from helicosim import __version__
from helicosim.errors import HelicosimError
from helicosim.harness.simulation import Simulation
from helicosim.harness.system.contract import check
from helicosim.harness.system.load import load_parameter_set, load_system
from helicosim.harness.system.model import System
from helicosim.harness.system.ssp_names import ANNOTATION, HELICOSIM_NS, OMS_ANNOTATION, OMS_NS
from helicosim.harness.system.ssp_names import fmt as _fmt
from helicosim.harness.system.ssp_names import q as _q
from helicosim.harness.system.ssp_read import annotation_of, schema_problems
from helicosim.harness.system.toml import _read_with_base, placeholders
from helicosim.pathrule import export, export_target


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


def _initial_inputs(system: System, plan, params: str | None) -> dict[str, dict[str, float]]:
    """{component: {input: value}}: the inputs the harness gives a component when it
    leaves Initialization Mode, from the components that leave it before (the harness
    initializes in reverse order: the plant before the controller), for the parameter set
    ``params``: the sources' initial outputs, converted as the connection converts them.

    Written as start values of those inputs, they give a master that does not propagate
    outputs in Initialization Mode the harness's initial state, e.g. the controller's
    measurement inputs the plant's quantized encoder reading on `rig`."""

    rank = {name: i for i, name in enumerate(reversed(system.order))}
    links = [ln for ln in plan.links if rank[ln.src] < rank[ln.dst]]
    if not links:
        return {}
    out: dict[str, dict[str, float]] = {}
    try:
        with Simulation(system, params=params, stop_time=system.start_time + system.step) as sim:
            sim.initialize()
            for ln in links:
                value = sim.get(f"{ln.src}.{ln.src_var}") * ln.gain + ln.offset
                out.setdefault(ln.dst, {})[ln.dst_var] = value
    except HelicosimError as exc:
        raise HelicosimError(
            f"{system.path}: the initial outputs for the inputs' start values could not be computed: {exc}"
        ) from None
    return out


def _system_connectors(sys_el, system: System, plan) -> None:
    """The system connectors: the scenario columns, typed by the first input each drives."""
    conns = ET.SubElement(sys_el, _q("ssd:Connectors"))
    for col, targets in system.scenario_inputs.items():
        comp, var = targets[0]
        v = {x.name: x for x in plan.descriptions[comp].modelVariables}[var]
        c = ET.SubElement(conns, _q("ssd:Connector"), name=col, kind="input")
        _type_element(c, v, unit=False)  # scenario columns are in SI base units


def _component(
    elements, system: System, plan, comp_name: str, fname: str, start: dict, used_units: set
) -> None:
    """One component: its FMU in resources/, its connectors, its start values."""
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
    if start:
        binds = ET.SubElement(el, _q("ssd:ParameterBindings"))
        b = ET.SubElement(binds, _q("ssd:ParameterBinding"))
        values = ET.SubElement(b, _q("ssd:ParameterValues"))
        entries = [  # names unqualified: the binding is the component's
            (k, v, plan.types.get(f"{comp_name}.{k}", "Real"), plan.units.get(f"{comp_name}.{k}"))
            for k, v in sorted(start.items())
        ]
        values.append(_parameter_set(f"{comp_name} start values", entries))


def _elements(sys_el, system: System, plan, bound: str | None, used_units: set) -> dict[str, str]:
    """The components; returns each one's FMU file name in resources/."""
    initial = _initial_inputs(system, plan, bound)
    elements = ET.SubElement(sys_el, _q("ssd:Elements"))
    sources: dict[str, str] = {}
    by_file: dict[Path, str] = {}  # one member per FMU file, however many components it makes
    for comp_name, comp in system.components.items():
        fname = by_file.get(Path(comp.fmu).resolve())
        if fname is None:
            fname, k = comp.fmu.name, 1
            while fname in by_file.values():  # another file of the same name: the component's own name
                fname = f"{comp_name}_{comp.fmu.name}" if k == 1 else f"{comp_name}_{k}_{comp.fmu.name}"
                k += 1
            by_file[Path(comp.fmu).resolve()] = fname
        sources[comp_name] = fname
        start = {**comp.start, **initial.get(comp_name, {})}
        _component(elements, system, plan, comp_name, fname, start, used_units)
    return sources


def _connections(sys_el, plan) -> None:
    """The scenario columns' connections, then the components'; a linear transformation
    where units convert."""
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


def _annotations(sys_el, system: System, pset_files: dict, bound: str | None) -> None:
    """OMSimulator's master annotation, then the harness's: what SSP has no element for."""
    source = Path(system.path)
    if source.suffix.lower() == ".toml":
        raw = _read_with_base(source, placeholders())
    elif source.suffix.lower() in (".ssp", ".ssd"):  # an SSP exported again: its annotation's tables
        raw = annotation_of(source)
    else:
        raw = {}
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


def _structure(system: System, plan, bound: str | None) -> tuple[ET.Element, dict[str, str], dict[str, str]]:
    """The SystemStructureDescription; the FMUs' and parameter sets' names in resources/."""
    name = Path(system.path).stem
    root = ET.Element(_q("ssd:SystemStructureDescription"), version="1.0", name=name)
    root.set("generationTool", f"helicosim {__version__}")
    sys_el = ET.SubElement(root, _q("ssd:System"), name=name)
    if system.description:
        sys_el.set("description", system.description)
    used_units: set[str] = set()
    _system_connectors(sys_el, system, plan)
    pset_files = {pname: f"resources/{pname}.ssv" for pname in system.parameter_sets}
    if bound is not None:
        binds = ET.SubElement(sys_el, _q("ssd:ParameterBindings"))
        ET.SubElement(binds, _q("ssd:ParameterBinding"), source=pset_files[bound])
    sources = _elements(sys_el, system, plan, bound, used_units)
    _connections(sys_el, plan)
    units = _units(plan, used_units)
    if units is not None:
        root.append(units)
    ET.SubElement(root, _q("ssd:DefaultExperiment"), startTime=_fmt(system.start_time))
    _annotations(sys_el, system, pset_files, bound)
    ET.indent(root)
    return root, sources, pset_files


def export_ssp(
    system_path: str | Path, out: str | Path, params: str | None = None, force: bool = False
) -> Path:
    """Write the system as an SSP archive ``out`` and validate it against the SSP schemas
    (an existing ``out`` is replaced only with ``force``)."""
    out = export_target(out, force)
    system = load_system(system_path)
    rep = check(system)
    if rep.problems:
        raise HelicosimError(f"{system.path}: the system does not check: " + "; ".join(rep.problems[:3]))
    plan = rep.plan
    bound = params if params is not None else system.default_parameter_set
    if bound is not None and bound not in system.parameter_sets:
        raise HelicosimError(f"--params {bound}: not a parameter set of {system.path}")
    root, sources, pset_files = _structure(system, plan, bound)

    def write(part: Path) -> None:
        with zipfile.ZipFile(part, "w", zipfile.ZIP_DEFLATED) as z:
            z.writestr("SystemStructure.ssd", ET.tostring(root, encoding="utf-8", xml_declaration=True))
            for member in dict.fromkeys(sources.values()):  # each file once
                comp = next(c for n, c in system.components.items() if sources[n] == member)
                z.write(comp.fmu, f"resources/{member}")
            for pname, member in pset_files.items():
                values = load_parameter_set(system, pname)
                z.writestr(member, _ssv(pname, values, plan.types, plan.units))
        problems = schema_problems(part)
        if problems:
            raise HelicosimError(f"{out}: the SSP written does not validate: " + "; ".join(problems[:5]))

    return export(out, write)
