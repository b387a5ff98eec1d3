"""The names SSP reading and writing share: the SSP 1.0 namespaces, the helicosim and
OMSimulator annotations, qualified tags and the number format."""

from __future__ import annotations

import os
from pathlib import Path
from xml.etree import ElementTree as ET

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


def q(tag: str) -> str:
    prefix, name = tag.split(":")
    return f"{{{NS[prefix]}}}{name}"


def fmt(x: float) -> str:
    return repr(float(x))


#: the folders this process unpacked SSP archives into -> the archive of each
UNPACKED: dict[str, Path] = {}


def in_archives(text: str) -> str:
    """``text`` (an error) with every path inside an unpacked archive of :data:`UNPACKED`
    written as the archive and the member (``system.ssp: resources/rig.ssv``)."""
    for folder, archive in UNPACKED.items():
        text = text.replace(folder + os.sep, f"{archive}: ")
    return text
