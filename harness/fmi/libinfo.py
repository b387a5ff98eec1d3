"""What a loaded FMU binary can do to this interpreter, read from its ELF dynamic section.

The harness collects garbage when it frees an FMU instance only where that FMU may hold
Python objects of this interpreter (pythonfmu embeds it): a collection after the library is
unloaded would run code that is gone. A binary may run Python when it uses the Python C API
(undefined ``Py*`` symbols), links libpython, or loads other libraries at run time
(``dlopen``: pythonfmu's C front loads its wrapper that way); a binary that is not ELF
(macOS, Windows) counts as one that may.
"""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path

from helicosim.harness.fmi.elf import NotElf, dynamic_info

_LOADERS = {"dlopen", "dlmopen"}


def may_run_python(library: Path) -> bool:
    """Whether the shared library ``library`` can call into this process's Python."""
    try:
        st = Path(library).stat()
    except OSError:
        return True
    return _may_run_python(str(library), st.st_size, st.st_mtime_ns, st.st_ctime_ns)


@lru_cache(maxsize=64)
def _may_run_python(path: str, size: int, mtime_ns: int, ctime_ns: int) -> bool:
    try:
        info = dynamic_info(Path(path).read_bytes())
    except (OSError, NotElf):
        return True
    if any(name.startswith("libpython") for name in info.needed):
        return True
    return any(sym.startswith(("Py", "_Py")) or sym in _LOADERS for sym, _weak in info.undefined)
