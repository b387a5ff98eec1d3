"""``helicosim export-fmu``: a system as one FMI 3.0 co-simulation FMU, built with fmpy's
container FMU (``fmpy.container_fmu``: a prebuilt container binary for Linux, Windows and
macOS that runs FMI 2.0 and 3.0 components inside, connected as ``resources/container.json``
says).

The container's variables: ``time``; one input per scenario column (it drives the
component inputs the system's ``[scenario]`` table names, and starts at their start value;
no unit conversion, so they must be identity links); each component input that nothing
drives and the system gives a start value, as ``component.variable`` started there; every
output of every component, as ``component.variable``; and
every parameter of every component as ``component.variable``, started at the values of the
chosen parameter set (``--params``) and choices (``--choice GROUP=OPTION``). The
components' connections are the system's (identity links only: the container converts no
units). The FMI 3.0 builds are used where the system names other builds of the same FMUs
and the application says where their FMI 3.0 twins are
(:attr:`~helicosim.harness.composition.Composition.fmi3_twin`), so that a block of
native FMUs needs no Python.

Coupling semantics of fmpy's container (0.3.x), measured by the tests against the harness:
at each doStep it copies every connection's source output to its destination input, then
steps every component over [t, t + h] with those inputs: Jacobi coupling, the components'
mutual signals delayed by one communication step. Its fixed internal step is the
system's step, so a master may call it with any multiple of that step.

This module writes its own configuration for fmpy 0.3.32's container, and works around
three things of that version: value reference 0 must be the time variable (the binary
maps container value reference i to ``variables[i - 1]``), FMI 2.0 connection types must
be given as FMI 3.0 type names, and the archive it writes contains a stray
``Container.zip``, which is removed.
"""

from __future__ import annotations

import tempfile
import zipfile
from collections.abc import Mapping
from pathlib import Path

import attrs
from fmpy import read_model_description
from fmpy.container_fmu.cli import create_container_fmu
from fmpy.container_fmu.config import Component, Configuration, Connection
from fmpy.model_description import CoSimulation, DefaultExperiment, ModelDescription, ModelVariable, Unknown
from fmpy.validation import validate_fmu

from helicosim import __version__
from helicosim.errors import HelicosimError
from helicosim.harness import composition
from helicosim.harness.api import start_values
from helicosim.harness.fmi.types import FMI3_NAMES
from helicosim.harness.system.contract import check
from helicosim.harness.system.load import load_system
from helicosim.harness.system.model import System
from helicosim.pathrule import check_name, export, export_target

#: the FMI types a container variable may have (FMI 2.0 names and their FMI 3.0 ones)
_TYPES = ("Real", "Float64", "Integer", "Int32", "Boolean")


def _fmi3_twin(fmu: Path) -> Path:
    """The FMI 3.0 build of ``fmu`` the application knows of, or the FMU itself."""
    twin = composition.current().fmi3_twin
    found = twin(fmu) if twin is not None else None
    return found if found is not None else fmu


def _as_fmi3(v: ModelVariable) -> ModelVariable:
    return attrs.evolve(v, type=FMI3_NAMES.get(v.type, v.type))


def _checked_plan(system: System):
    """The system's plan; a system that does not check or converts units is refused."""
    rep = check(system)
    if rep.problems:
        raise HelicosimError(f"{system.path}: the system does not check: " + "; ".join(rep.problems[:3]))
    plan = rep.plan
    for ln in plan.links + [ln for lks in plan.scenario_links.values() for ln in lks]:
        if (ln.gain, ln.offset) != (1.0, 0.0):
            raise HelicosimError(
                f"{ln.src}.{ln.src_var} -> {ln.dst}.{ln.dst_var} converts units (x{ln.gain:g} + {ln.offset:g}); "
                "the container FMU copies values unconverted"
            )
    return plan


def _components(system: System, prefer_native: bool) -> tuple[dict, dict]:
    """The container's components and their model descriptions, by component name."""
    comps, mds = {}, {}
    for name, comp in system.components.items():
        path = _fmi3_twin(comp.fmu) if prefer_native else comp.fmu
        md = read_model_description(str(path))
        if md.coSimulation is None:
            raise HelicosimError(f"{name}: {path.name} has no co-simulation interface")
        mds[name] = md
        comps[name] = Component(name=name, filename=path, modelDescription=md)
    stems = [Path(c.filename).stem for c in comps.values()]  # fmpy's folders in resources/
    for stem in stems:
        check_name(stem, "container part (an FMU's file name)")
    if len(set(stems)) != len(stems):
        raise HelicosimError(f"{system.path}: two components' FMUs have one file name: {', '.join(stems)}")
    return comps, mds


def _start_text(value, cv: ModelVariable) -> str:
    """A start value as the container's configuration writes it."""
    if cv.type == "Boolean":
        return "true" if str(value).lower() in ("true", "1", "1.0") else "false"
    return str(value)


def _inputs(
    system: System, plan, comps: dict, by_name: dict, values: dict, variables: list, mappings: dict
) -> None:
    """One input per scenario column, mapped to the component inputs it drives and started
    at their start value (what they hold in a run whose scenario leaves the column out);
    then each component input that nothing drives and the system gives a start value, as
    ``component.variable`` started there (else the component would start it at its own)."""
    driven = {(c, var) for targets in system.scenario_inputs.values() for c, var in targets}
    driven |= {(ln.dst, ln.dst_var) for ln in plan.links}
    for col, targets in system.scenario_inputs.items():
        starts = {
            _start_text(values.get((c, var), by_name[c][var].start or 0.0), by_name[c][var])
            for c, var in targets
        }
        if len(starts) > 1:
            raise HelicosimError(
                f"{system.path}: scenario column {col} drives inputs with different start values "
                f"({', '.join(sorted(starts))}): the container has one input for them"
            )
        v = ModelVariable(
            name=col,
            type="Float64",
            causality="input",
            variability="continuous",
            start=starts.pop() if starts else "0.0",
            description=f"scenario column {col} (SI base units)",
        )
        variables.append(v)
        mappings[v] = [(comps[c], by_name[c][var]) for c, var in targets]
    for name in comps:
        for cv in by_name[name].values():
            key = (name, cv.name)
            if cv.causality != "input" or cv.type not in _TYPES or key in driven or key not in values:
                continue
            v = ModelVariable(
                name=f"{name}.{cv.name}",
                type=_as_fmi3(cv).type,
                causality="input",
                variability=cv.variability or "continuous",
                start=_start_text(values[key], cv),
                description=cv.description,
                unit=cv.unit,
            )
            variables.append(v)
            mappings[v] = [(comps[name], cv)]


def _outputs(comps: dict, mds: dict, variables: list, mappings: dict) -> list:
    """Every component output as ``component.variable``."""
    outputs = []
    for name, md in mds.items():
        for cv in md.modelVariables:
            if cv.causality != "output" or cv.type not in _TYPES:
                continue
            v = ModelVariable(
                name=f"{name}.{cv.name}",
                type=_as_fmi3(cv).type,
                causality="output",
                variability=cv.variability if cv.type == "Boolean" or "Int" in str(cv.type) else "continuous",
                description=cv.description,
                unit=cv.unit,
            )
            variables.append(v)
            outputs.append(v)
            mappings[v] = [(comps[name], cv)]
    return outputs


def _parameters(comps: dict, mds: dict, values: dict, variables: list, mappings: dict) -> None:
    """Every component parameter as ``component.variable``, started at ``values``."""
    for name, md in mds.items():
        for cv in md.modelVariables:
            if cv.causality != "parameter" or cv.type not in _TYPES:
                continue
            start = _start_text(values.get((name, cv.name), cv.start), cv)
            v = ModelVariable(
                name=f"{name}.{cv.name}",
                type=_as_fmi3(cv).type,
                causality="parameter",
                variability="fixed",
                start=str(start),
                description=cv.description,
                unit=cv.unit,
            )
            variables.append(v)
            mappings[v] = [(comps[name], cv)]


def _model_description(system: System, mds: dict, variables: list, outputs: list) -> ModelDescription:
    """The container's model description, with the components' unit definitions it uses."""
    md = ModelDescription(
        fmiVersion="3.0",
        modelName=Path(system.path).stem,
        instantiationToken="{" + f"helicosim-container-{Path(system.path).stem}" + "}",
        description=system.description or f"{Path(system.path).name} as one FMU",
        generationTool=f"helicosim {__version__} (fmpy container FMU)",
        variableNamingConvention="structured",
        coSimulation=CoSimulation(
            modelIdentifier="container_fmu",
            fixedInternalStepSize=system.step,
            canHandleVariableCommunicationStepSize=True,
        ),
        defaultExperiment=DefaultExperiment(startTime=str(system.start_time), stepSize=str(system.step)),
        modelVariables=variables,
    )
    used = {v.unit for v in variables if v.unit}
    units: dict = {}
    for cmd in mds.values():
        for u in cmd.unitDefinitions or []:
            if u.name in used:
                units.setdefault(u.name, u)
    md.unitDefinitions = [units[n] for n in sorted(units)]
    for v in variables:  # a unit no component defines is dropped rather than left undefined
        if v.unit and v.unit not in units:
            v.unit = None
    md.outputs = [Unknown(variable=v) for v in outputs]
    md.initialUnknowns = [Unknown(variable=v) for v in outputs]
    return md


def _write(config: Configuration, out: Path) -> Path:
    """Build the container with fmpy, drop its stray Container.zip, validate, export."""
    with tempfile.TemporaryDirectory(prefix="helicosim_container_") as tmp:
        build = Path(tmp) / "build"
        build.mkdir()
        raw = Path(tmp) / "raw.fmu"
        create_container_fmu(config, build, raw)

        def write(part: Path) -> None:
            with zipfile.ZipFile(raw) as zin, zipfile.ZipFile(part, "w", zipfile.ZIP_DEFLATED) as zout:
                for item in zin.infolist():
                    if item.filename != "Container.zip":  # fmpy zips its own output folder into itself
                        zout.writestr(item, zin.read(item.filename))
            problems = validate_fmu(str(part))
            if problems:
                raise HelicosimError(
                    f"{out}: the container FMU does not validate: " + "; ".join(map(str, problems[:3]))
                )

        return export(out, write)


def export_fmu(
    system_path,
    out,
    params: str | None = None,
    choices: Mapping[str, str | None] | None = None,
    prefer_native: bool = True,
    force: bool = False,
) -> Path:
    """Write the system as one container FMU ``out`` and validate it with fmpy (an
    existing ``out`` is replaced only with ``force``); its parameters start at the values of
    the parameter set ``params`` and the ``choices`` (``{group: option}``)."""
    out = export_target(out, force, example="system.fmu")
    system = load_system(system_path)
    plan = _checked_plan(system)
    values = start_values(system, choices, params)
    comps, mds = _components(system, prefer_native)
    by_name = {name: {v.name: v for v in md.modelVariables} for name, md in mds.items()}
    variables = [
        ModelVariable(name="time", type="Float64", causality="independent", variability="continuous")
    ]
    mappings: dict = {}
    _inputs(system, plan, comps, by_name, values, variables, mappings)
    outputs = _outputs(comps, mds, variables, mappings)
    _parameters(comps, mds, values, variables, mappings)
    connections = [
        Connection(
            startElement=comps[ln.src],
            startConnectors=[_as_fmi3(by_name[ln.src][ln.src_var])],
            endElement=comps[ln.dst],
            endConnectors=[_as_fmi3(by_name[ln.dst][ln.dst_var])],
        )
        for ln in plan.links
    ]
    config = Configuration(
        parallelDoStep=False,
        modelDescription=_model_description(system, mds, variables, outputs),
        components=list(comps.values()),
        connections=connections,
        variableMappings=mappings,
    )
    return _write(config, out)
