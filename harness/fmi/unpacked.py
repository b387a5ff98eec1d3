"""Unpacked FMUs kept for the next run of the same process (a sweep's or suite's worker).

An instance takes its FMU's folder with :func:`take` and hands it back with :func:`give_back`
at close. A folder is kept for reuse only when the instance's binary cannot reach this
interpreter (see :mod:`helicosim.harness.fmi.libinfo`) and the dynamic loader has unloaded it:
the next run then loads the library afresh from the same files, as it would from a new
folder, so its globals start as they did. Any other folder is removed, as before. At most
a few folders are kept per FMU file (its content's :func:`~helicosim.filehash.file_key`); all are removed at exit.

Only what a run uses is unpacked: the model description, ``resources/`` and everything else
the FMI standard lets an FMU read at run time, and of ``binaries/`` the folder of this
machine (FMI 2.0's ``linux64``, FMI 3.0's ``x86_64-linux``). ``sources/``,
``documentation/`` and the other platforms' binaries stay in the archive.
"""

from __future__ import annotations

import atexit
import ctypes
import shutil
import sys
import tempfile
from pathlib import Path

import fmpy
from fmpy import extract

from helicosim.errors import HelicosimError
from helicosim.filehash import file_key

_RTLD_NOW, _RTLD_NOLOAD = 0x2, 0x4  # glibc <dlfcn.h>
_KEEP = 4  # folders kept per FMU file: a system may hold the same FMU more than once
_FREE: dict[str, list[str]] = {}
_TAKEN: dict[str, str | None] = {}  # folder -> key_of its FMU (None: never reused)
#: the archive's folders a run never reads
_LEFT_IN_ARCHIVE = ("sources/", "documentation/")
#: this machine's folders of ``binaries/`` (FMI 2.0's and FMI 3.0's names)
_OWN_BINARIES = tuple(f"binaries/{name}/" for name in (fmpy.platform, fmpy.platform_tuple))


def needed(name: str) -> bool:
    """Whether the archive member ``name`` is unpacked for a run (see the module's text)."""
    if name.startswith(_LEFT_IN_ARCHIVE):
        return False
    return not name.startswith("binaries/") or name.startswith(_OWN_BINARIES)


def key_of(fmu_path: Path) -> str | None:
    """The FMU file's :func:`~helicosim.filehash.file_key` (its content's SHA-256); None when
    it cannot be read."""
    return file_key(fmu_path)


def take(fmu_path: Path) -> str:
    """A folder holding the FMU's unpacked files, not used by any live instance."""
    key = key_of(fmu_path)
    free = _FREE.get(key, []) if key is not None else []
    while free:
        folder = free.pop()
        if Path(folder).is_dir():
            _TAKEN[folder] = key
            return folder
    folder = tempfile.mkdtemp()
    try:
        extract(str(fmu_path), unzipdir=folder, include=needed)
    except Exception as exc:  # noqa: BLE001 - a damaged archive (BadZipFile), fmpy's refusal of a member's path
        shutil.rmtree(folder, ignore_errors=True)
        raise HelicosimError(f"{fmu_path}: cannot unpack the FMU: {exc}") from None
    _TAKEN[folder] = key
    return folder


def still_loaded(library: str) -> bool:
    """Whether the dynamic loader still holds ``library`` (glibc; True where it cannot tell)."""
    if not sys.platform.startswith("linux"):
        return True
    try:
        libdl = ctypes.CDLL(None)
        libdl.dlopen.argtypes = [ctypes.c_char_p, ctypes.c_int]
        libdl.dlopen.restype = ctypes.c_void_p
        libdl.dlclose.argtypes = [ctypes.c_void_p]
        handle = libdl.dlopen(library.encode(), _RTLD_NOW | _RTLD_NOLOAD)
    except (AttributeError, OSError):
        return True
    if handle:
        libdl.dlclose(handle)  # drop the reference the probe took
        return True
    return False


def give_back(folder: str, library: str | None, reusable: bool) -> None:
    """Return ``folder`` after its instance is freed and its ``library`` closed: kept when
    ``reusable`` and the library is unloaded, else removed."""
    key = _TAKEN.pop(folder, None)
    free = _FREE.setdefault(key, []) if key is not None else None
    if reusable and free is not None and library and len(free) < _KEEP and not still_loaded(library):
        free.append(folder)
        return
    shutil.rmtree(folder, ignore_errors=True)


@atexit.register
def remove_free() -> None:
    """Remove every folder kept for reuse (also at exit)."""
    for folders in _FREE.values():
        for folder in folders:
            shutil.rmtree(folder, ignore_errors=True)
    _FREE.clear()
