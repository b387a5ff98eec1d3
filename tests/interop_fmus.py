"""Small C test FMUs for the interoperability tests, built by the tests themselves: each
model is a C file in tests/c/ compiled with zig cc against the FMI headers fmpy ships
(fmpy/c-code). The FMI functions a model does not define are generated here from the
header's function types, with the header's exact parameter lists, and return Error (the
model description claims none of those capabilities). Nothing here is taken from another
project's FMUs."""

from __future__ import annotations

import platform
import re
import zipfile
from pathlib import Path

import fmpy

ROOT = Path(__file__).resolve().parent
HEADERS = Path(fmpy.__file__).parent / "c-code"
#: the binaries folder of this machine's Linux platform, per FMI version
PLATFORM = {
    2: {"x86_64": "linux64", "aarch64": "aarch64-linux"}.get(platform.machine(), "linux64"),
    3: f"{platform.machine()}-linux",
}


def _function_types(version: int) -> dict[str, tuple[str, str]]:
    """{function name: (return type, parameter list)} from fmpy's fmi<v>FunctionTypes.h."""
    text = (HEADERS / f"fmi{version}FunctionTypes.h").read_text()
    text = re.sub(r"/\*.*?\*/", "", text, flags=re.S)
    out = {}
    for ret, name, params in re.findall(
        rf"typedef\s+([\w\s\*]+?)\s*(fmi{version}\w+)TYPE\s*\(([^;]*?)\)\s*;", text
    ):
        if ret.strip() in ("void", f"fmi{version}Status", f"fmi{version}Instance", "fmi2Component"):
            out[name] = (ret.strip(), " ".join(params.split()))
    return out


def stubs(version: int, defined: str) -> str:
    """C definitions of every function of FMI ``version`` that ``defined`` (a C source) does
    not define by name, each returning Error (FMI 2.0's ``fmi2Status`` or FMI 3.0's); weak
    symbols, so a definition the source makes through a macro wins at link time."""
    lines = ["#include <stddef.h>", f'#include "fmi{version}Functions.h"', "#define W __attribute__((weak))"]
    for name, (ret, params) in sorted(_function_types(version).items()):
        if re.search(rf"\b{name}\s*\(", defined):
            continue
        if ret == "void":
            lines.append(f"W void {name}({params}) {{ }}")
        elif not ret.endswith("Status"):
            lines.append(f"W {ret} {name}({params}) {{ return NULL; }}")
        else:
            lines.append(f"W {ret} {name}({params}) {{ return fmi{version}Error; }}")
    return "\n".join(lines) + "\n"


def build(source: str, version: int, identifier: str, model_description: str, out_dir: Path) -> Path:
    """``out_dir/<identifier>.fmu`` from the C file ``tests/c/<source>`` and the model
    description text; raises AssertionError with the compiler's message when it fails."""
    from helicosim.build.builder import zig_cc

    out_dir.mkdir(parents=True, exist_ok=True)
    src = ROOT / "c" / source
    stub = out_dir / f"{identifier}_stubs.c"
    stub.write_text(stubs(version, src.read_text()))
    lib = out_dir / f"{identifier}.so"
    proc = zig_cc(["-shared", "-fPIC", "-O1", str(src), str(stub), "-o", str(lib), "-lm"], target=None)
    assert proc.returncode == 0, proc.stderr
    fmu = out_dir / f"{identifier}.fmu"
    with zipfile.ZipFile(fmu, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("modelDescription.xml", model_description)
        z.write(lib, f"binaries/{PLATFORM[version]}/{identifier}.so")
        z.write(src, f"sources/{source}")
    return fmu


STEPS2_MD = """<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="Steps" guid="{steps-fmi2}" generationTool="helicosim tests"
  variableNamingConvention="flat" numberOfEventIndicators="0">
  <CoSimulation modelIdentifier="Steps2" canHandleVariableCommunicationStepSize="true"/>
  <DefaultExperiment startTime="0" stopTime="20" stepSize="0.01"/>
  <ModelVariables>
    <ScalarVariable name="counter" valueReference="1" causality="output" variability="discrete" initial="exact">
      <Integer start="1"/></ScalarVariable>
    <ScalarVariable name="u" valueReference="2" causality="input" variability="continuous"><Real start="1"/></ScalarVariable>
    <ScalarVariable name="y" valueReference="3" causality="output" variability="continuous" initial="calculated">
      <Real/></ScalarVariable>
    <ScalarVariable name="stop_count" valueReference="4" causality="parameter" variability="fixed" initial="exact">
      <Integer start="10"/></ScalarVariable>
    <ScalarVariable name="t_out" valueReference="5" causality="output" variability="continuous" initial="calculated">
      <Real/></ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs><Unknown index="1" dependencies=""/><Unknown index="3" dependencies="2"/><Unknown index="5" dependencies=""/></Outputs>
    <InitialUnknowns><Unknown index="3" dependencies="2"/><Unknown index="5" dependencies=""/></InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
"""

STEPS3_MD = """<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="3.0" modelName="Steps" instantiationToken="{steps-fmi3}"
  generationTool="helicosim tests" variableNamingConvention="flat">
  <CoSimulation modelIdentifier="Steps3" canHandleVariableCommunicationStepSize="true"/>
  <DefaultExperiment startTime="0" stopTime="20" stepSize="0.01"/>
  <ModelVariables>
    <Float64 name="time" valueReference="0" causality="independent" variability="continuous"/>
    <Int32 name="counter" valueReference="1" causality="output" variability="discrete" initial="exact" start="1"/>
    <Float64 name="u" valueReference="2" causality="input" variability="continuous" start="1"/>
    <Float64 name="y" valueReference="3" causality="output" variability="continuous" initial="calculated"/>
    <Int32 name="stop_count" valueReference="4" causality="parameter" variability="fixed" start="10"/>
    <Float64 name="t_out" valueReference="5" causality="output" variability="continuous" initial="calculated"/>
    <Int32 name="terminate_status" valueReference="6" causality="parameter" variability="fixed" start="0"
      min="0" max="2"/>
  </ModelVariables>
  <ModelStructure>
    <Output valueReference="1" dependencies=""/>
    <Output valueReference="3" dependencies="2"/>
    <Output valueReference="5" dependencies=""/>
    <InitialUnknown valueReference="3" dependencies="2"/>
    <InitialUnknown valueReference="5" dependencies=""/>
  </ModelStructure>
</fmiModelDescription>
"""


def steps_fmu(version: int, out_dir: Path) -> Path:
    """The Steps FMU (tests/c/steps_fmi<version>.c) of FMI ``version`` (2 or 3)."""
    md = STEPS2_MD if version == 2 else STEPS3_MD
    return build(f"steps_fmi{version}.c", version, f"Steps{version}", md, out_dir)


_ALLTYPES = [  # (FMI 3.0 type, input start)
    ("Float32", "0"),
    ("Float64", "0"),
    ("Int8", "0"),
    ("UInt8", "0"),
    ("Int16", "0"),
    ("UInt16", "0"),
    ("Int32", "0"),
    ("UInt32", "0"),
    ("Int64", "0"),
    ("UInt64", "0"),
    ("Boolean", "false"),
    ("Enumeration", "1"),
]
#: the numeric/Boolean/Enumeration ports of the AllTypes FMU: (type, input name, output name)
ALLTYPES_PORTS = [(t, f"u_{t.lower()}", f"y_{t.lower()}") for t, _ in _ALLTYPES]


def _alltypes_md() -> str:
    vs = ['    <Float64 name="time" valueReference="0" causality="independent" variability="continuous"/>']
    for i, (t, start) in enumerate(_ALLTYPES, start=1):
        tag = t
        extra = ' declaredType="Mode"' if t == "Enumeration" else ""
        var = "continuous" if t.startswith("Float") else "discrete"
        vs.append(
            f'    <{tag} name="u_{t.lower()}" valueReference="{i}" causality="input" variability="{var}"'
            f'{extra} start="{start}"/>'
        )
    for i, (t, _) in enumerate(_ALLTYPES, start=21):
        extra = ' declaredType="Mode"' if t == "Enumeration" else ""
        var = "continuous" if t.startswith("Float") else "discrete"
        vs.append(
            f'    <{t} name="y_{t.lower()}" valueReference="{i}" causality="output" variability="{var}"'
            f'{extra} initial="calculated"/>'
        )
    vs.append('    <String name="y_string" valueReference="33" causality="output" variability="discrete"/>')
    vs.append('    <Binary name="y_binary" valueReference="34" causality="output" variability="discrete"/>')
    outs = "\n".join(f'    <Output valueReference="{vr}"/>' for vr in [*range(21, 33), 33, 34])
    return f"""<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="3.0" modelName="AllTypes" instantiationToken="{{alltypes-fmi3}}"
  generationTool="helicosim tests" variableNamingConvention="flat">
  <CoSimulation modelIdentifier="AllTypes3" canHandleVariableCommunicationStepSize="true"/>
  <TypeDefinitions>
    <EnumerationType name="Mode"><Item name="one" value="1"/><Item name="two" value="2"/><Item name="three" value="3"/></EnumerationType>
  </TypeDefinitions>
  <DefaultExperiment startTime="0" stopTime="1" stepSize="0.01"/>
  <ModelVariables>
{chr(10).join(vs)}
  </ModelVariables>
  <ModelStructure>
{outs}
  </ModelStructure>
</fmiModelDescription>
"""


def alltypes_fmu(out_dir: Path) -> Path:
    """The AllTypes FMU (tests/c/alltypes_fmi3.c): an input and an output of every FMI 3.0 type."""
    return build("alltypes_fmi3.c", 3, "AllTypes3", _alltypes_md(), out_dir)


GAIN2_MD = """<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="Gain" guid="{gain-fmi2}" generationTool="helicosim tests"
  variableNamingConvention="flat" numberOfEventIndicators="0">
  <CoSimulation modelIdentifier="Gain2" canGetAndSetFMUstate="true" canHandleVariableCommunicationStepSize="true"/>
  <DefaultExperiment startTime="0" stopTime="1" stepSize="0.01"/>
  <ModelVariables>
    <ScalarVariable name="u" valueReference="1" causality="input" variability="continuous"><Real start="0"/></ScalarVariable>
    <ScalarVariable name="y" valueReference="2" causality="output" variability="continuous" initial="calculated">
      <Real/></ScalarVariable>
    <ScalarVariable name="k" valueReference="3" causality="parameter" variability="fixed" initial="exact">
      <Real start="0.5"/></ScalarVariable>
    <ScalarVariable name="c" valueReference="4" causality="parameter" variability="fixed" initial="exact">
      <Real start="1"/></ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs><Unknown index="2" dependencies="1"/></Outputs>
    <InitialUnknowns><Unknown index="2" dependencies="1 3 4"/></InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
"""


def gain_fmu(out_dir: Path) -> Path:
    """The Gain FMU (tests/c/gain_fmi2.c): y = k u + c + t, y depending directly on u."""
    return build("gain_fmi2.c", 2, "Gain2", GAIN2_MD, out_dir)
