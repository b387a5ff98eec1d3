"""Where helicosim finds its package data and keeps what it builds or generates.

- package data (system files, parameter sets, facades, suite manifest, paper tables) is
  located through the installed packages (:func:`package_dir`), never from a repository root;
- the cache (generated scenario CSVs, the compiled C helpers, parsed scenario tables, FMUs
  built outside a source checkout) is ``$HELICOSIM_CACHE_DIR``, else
  ``$XDG_CACHE_HOME/helicosim``, else ``~/.cache/helicosim``;
- the FMU folder is ``$HELICOSIM_FMU_DIR``, else ``build/fmus`` of a source checkout,
  else ``<cache>/fmus/<version>``.
"""

from __future__ import annotations

import contextlib
import importlib
import os
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import IO

from . import __version__
from .errors import HelicosimError


def package_dir(package: str) -> Path:
    """The folder of an installed helicosim package, e.g. ``package_dir("helicosim.systems")``."""
    module = importlib.import_module(package)
    return Path(next(iter(module.__path__))).resolve()


def source_checkout() -> Path | None:
    """The repository root when helicosim runs from a source checkout (editable install)."""
    root = package_dir("helicosim.harness").parent
    if (root / "pyproject.toml").is_file() and (root / "plant_fmu").is_dir() and (root / "fmu_src").is_dir():
        return root
    return None


def cache_dir() -> Path:
    if os.environ.get("HELICOSIM_CACHE_DIR"):
        return Path(os.environ["HELICOSIM_CACHE_DIR"]).expanduser()
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base).expanduser() / "helicosim"


def keep_in_cache(path: Path, write: Callable[[IO[bytes]], bool], keep: int, pattern: str) -> bool:
    """Write a cache entry through ``write(file)`` (True: written) into a temporary file beside
    ``path``, then move it there (whole or not at all); the entries matching ``pattern``
    beyond the ``keep`` most recent removed. False (and nothing left behind) when the cache
    cannot be written."""
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=path.parent, prefix=".tmp_", delete=False) as tmp:
            try:
                if not write(tmp):
                    raise OSError("not kept")
                tmp.close()
                os.replace(tmp.name, path)
            except BaseException:
                Path(tmp.name).unlink(missing_ok=True)
                raise
        prune_oldest(path.parent, keep, pattern)
    except (OSError, RuntimeError):
        return False
    return True


def prune_oldest(folder: Path, keep: int, pattern: str) -> None:
    """Remove the files of ``folder`` matching ``pattern`` beyond the ``keep`` most recently
    modified (a cache's entries; one another process removes meanwhile is skipped)."""
    entries = []
    for p in folder.glob(pattern):
        with contextlib.suppress(OSError):
            entries.append((p.stat().st_mtime_ns, p))
    entries.sort(key=lambda e: e[0], reverse=True)
    for _mtime, p in entries[keep:]:
        with contextlib.suppress(OSError):
            p.unlink()


def fmu_dir() -> Path:
    """The folder that ``helicosim build`` writes to and ``${fmus}`` in a system file names."""
    if os.environ.get("HELICOSIM_FMU_DIR"):
        return Path(os.environ["HELICOSIM_FMU_DIR"]).expanduser().resolve()
    root = source_checkout()
    if root is not None:
        return root / "build" / "fmus"
    return cache_dir() / "fmus" / __version__


#: the shipped closed loop on each FMU variant: pythonfmu (FMI 2.0), native C FMI 2.0 and 3.0
SYSTEM_VARIANTS = {
    "python": "closed_loop.toml",
    "native": "closed_loop_native.toml",
    "fmi3": "closed_loop_fmi3.toml",
}


def default_system(fmus: str = "python") -> Path:
    """The shipped system file of an FMU variant (``python``, ``native`` or ``fmi3``)."""
    if fmus not in SYSTEM_VARIANTS:
        raise HelicosimError(f"--fmus {fmus!r}: expected one of {', '.join(SYSTEM_VARIANTS)}")
    return package_dir("helicosim.systems") / SYSTEM_VARIANTS[fmus]
