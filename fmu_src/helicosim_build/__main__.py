"""``python -m helicosim.build SCRIPT DEST [--no-shim]``: build one FMU in this fresh interpreter (see build_fmu)."""

import sys
from pathlib import Path

from .builder import _build_in_process

print(_build_in_process(Path(sys.argv[1]), Path(sys.argv[2]), shim="--no-shim" not in sys.argv[3:]))
