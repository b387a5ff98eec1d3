"""Output folders that never lose a result.

A run writes into a temporary folder beside its target and moves it into place at the
end; a target that holds a complete run is replaced only when asked to (``--force``).
Every problem with the target is found before the run starts and named in one line.
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from .errors import HelicosimError, SimulationError

PARTIAL = ".partial-"  # temporary folders: .<name>.partial-XXXX beside the target


@dataclass(frozen=True)
class Target:
    final: Path
    temporary: Path


def _holds_complete_run(folder: Path) -> bool:
    try:
        return json.loads((folder / "manifest.json").read_text()).get("status") == "complete"
    except (OSError, ValueError, AttributeError):
        return False


def prepare(out: Path, force: bool = False) -> Target:
    """Check ``out`` and create the temporary folder beside it; raises HelicosimError."""
    out = Path(out).absolute()
    for parent in reversed(out.parents):
        if parent.exists() and not parent.is_dir():
            raise HelicosimError(f"--out {out}: {parent} is a file, not a folder")
    if out.exists() and not out.is_dir():
        raise HelicosimError(f"--out {out}: is an existing file, not a folder")
    if out.is_dir():
        if _holds_complete_run(out):
            if not force:
                raise HelicosimError(f"--out {out}: holds a complete run; pass --force to replace it")
        elif any(out.iterdir()) and not (out / "manifest.json").is_file():
            raise HelicosimError(
                f"--out {out}: exists and is not a helicosim run folder (no manifest.json); "
                "choose another folder"
            )
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}{PARTIAL}", dir=out.parent))
    except OSError as exc:
        raise HelicosimError(f"--out {out}: cannot write there: {exc.strerror or exc}") from None
    return Target(out, tmp)


def commit(target: Target, write: Callable[[Path], None]) -> None:
    """Write into the temporary folder, then move it into place (replacing the old run).

    A failure while writing (a full disk) keeps whatever the target held and raises
    :class:`SimulationError` naming the folder.
    """
    try:
        write(target.temporary)
    except OSError as exc:
        shutil.rmtree(target.temporary, ignore_errors=True)
        raise SimulationError(
            f"could not write the results into {target.final}: "
            f"{exc.strerror or exc}; the folder keeps what it held"
        ) from None
    final = target.final
    old = None
    if final.exists():
        old = Path(tempfile.mkdtemp(prefix=f".{final.name}.old-", dir=final.parent))
        os.rmdir(old)
        os.replace(final, old)
    os.replace(target.temporary, final)
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)


def discard(target: Target | None) -> None:
    if target is not None:
        shutil.rmtree(target.temporary, ignore_errors=True)
