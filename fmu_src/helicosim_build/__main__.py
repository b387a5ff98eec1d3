"""In a fresh interpreter (see build_fmu):

``python -m helicosim.build SCRIPT DEST [--no-shim]``: build one pythonfmu FMU;
``python -m helicosim.build --native DEST``: build the native FMUs (DEST/native, DEST/fmi3).
"""

import sys
from pathlib import Path

if sys.argv[1] == "--native":
    from .native import build_native

    for path in build_native(Path(sys.argv[2])):
        print(path)
else:
    from .builder import _build_in_process

    print(_build_in_process(Path(sys.argv[1]), Path(sys.argv[2]), shim="--no-shim" not in sys.argv[3:]))
