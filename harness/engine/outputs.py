"""Output folders that never lose a result.

A run writes into a temporary folder beside its target and moves it into place at the
end; a target that holds a complete run is replaced only when asked to (``--force``).
Every problem with the target is found before the run starts and named in one line.
The target is locked while it is written (a second writer is refused, naming the holder);
only a run's own files are ever deleted: a folder that holds anything else is refused,
with or without ``--force``. Temporary folders a killed run left beside the target are
removed by the next run into it. A streamed run writes its record into the temporary
folder as it goes; :func:`check_space` refuses it first when the record may not fit.
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from helicosim.errors import HelicosimError, SimulationError
from helicosim.harness.engine.recorder import RECORD_FORMATS
from helicosim.pathrule import FolderLock

PARTIAL = ".partial-"  # temporary folders: .<name>.partial-XXXX beside the target
OLD = ".old-"  # a replaced run while its successor moves in: .<name>.old-XXXX
#: the files a run writes (:func:`helicosim.harness.api.write_results`): the only ones deleted
RUN_FILES = frozenset({"results.csv", "strings.csv", "metrics.json", "manifest.json"})
#: the columnar record files a run writes on request (``recorder.RECORD_FORMATS``): a run's
#: own, and so deleted with it, only where its manifest lists them (``record_files``)
COLUMNAR_FILES = frozenset(RECORD_FORMATS.values())
#: what a streamed run keeps in its temporary folder while it runs (removed before the move)
SCRATCH_FILES = frozenset({"record.spool"})


def own_files(folder: Path) -> frozenset[str]:
    """The files of a run folder that its run wrote: :data:`RUN_FILES` and the columnar
    files its manifest lists (a results.parquet put there by anyone else is not the run's)."""
    try:
        listed = json.loads((folder / "manifest.json").read_text()).get("record_files")
    except (OSError, ValueError, AttributeError):
        listed = None
    if not isinstance(listed, list):
        return RUN_FILES
    return RUN_FILES | (COLUMNAR_FILES & {x for x in listed if isinstance(x, str)})


@dataclass(frozen=True)
class Target:
    final: Path
    temporary: Path
    lock: FolderLock | None = None


#: the file at the top of each command's folder that says whose results it holds
MARKERS = {
    "manifest.json": "a run's",
    "sweep.json": "a sweep's",
    "suite.json": "a suite's",
    "calibration.json": "a calibration's",
    "compare.json": "a comparison's",
}


def check_not_another_commands(out: Path, own: str | None) -> None:
    """Raise HelicosimError when ``out`` holds another command's results (its marker of
    :data:`MARKERS` other than ``own``): a suite or a study would mix its files into them."""
    for name, whose in MARKERS.items():
        if name != own and (out / name).is_file():
            raise HelicosimError(f"--out {out}: holds {whose} results ({name}); choose another folder")


def foreign_files(folder: Path, own: frozenset[str] | None = None) -> list[str]:
    """What a folder holds besides the files ``own`` names (default: a run's own files,
    :func:`own_files`) and besides files at all (a folder or a link to one is foreign)."""
    own = own_files(folder) if own is None else own
    return sorted(p.name for p in folder.iterdir() if p.name not in own or not p.is_file())


def _remove_stale(out: Path) -> None:
    """Temporary folders of earlier runs into ``out`` (killed before they finished): the
    caller holds the lock, so no live run owns them."""
    prefixes = (f".{out.name}{PARTIAL}", f".{out.name}{OLD}")
    try:  # one listing of the parent, names compared as text (a glob matches a pattern per entry)
        with os.scandir(out.parent) as entries:
            stale = [Path(e.path) for e in entries if e.name.startswith(prefixes)]
    except OSError:
        return
    for p in stale:
        if (
            p.is_dir()
            and not p.is_symlink()
            and all(x.name in RUN_FILES | COLUMNAR_FILES | SCRATCH_FILES for x in p.iterdir())
        ):
            shutil.rmtree(p, ignore_errors=True)


def _holds_complete_run(folder: Path) -> bool:
    try:
        return json.loads((folder / "manifest.json").read_text()).get("status") == "complete"
    except (OSError, ValueError, AttributeError):
        return False


def prepare(out: Path, force: bool = False) -> Target:
    """Check ``out`` and create the temporary folder beside it; raises HelicosimError."""
    out = Path(out).absolute()
    lock = FolderLock(out).acquire()  # refuses a file, a symbolic link, below a file, /proc
    try:
        if out.is_dir():
            if _holds_complete_run(out):
                if not force:
                    raise HelicosimError(f"--out {out}: holds a complete run; pass --force to replace it")
            elif any(out.iterdir()) and not (out / "manifest.json").is_file():
                raise HelicosimError(
                    f"--out {out}: exists and is not a helicosim run folder (no manifest.json); "
                    "choose another folder"
                )
            if _mount_point(out):
                raise HelicosimError(
                    f"--out {out}: is a mount point: a run is written beside it and moved into place, "
                    f"which cannot replace a mount point; choose a folder inside it (e.g. {out / 'run'})"
                )
            foreign = foreign_files(out)
            if foreign:
                raise HelicosimError(
                    f"--out {out}: holds files that are not a run's ({', '.join(foreign[:5])}); "
                    "replacing the run would delete them: move them or choose another folder"
                )
        _remove_stale(out)
        try:
            tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}{PARTIAL}", dir=out.parent))
            os.chmod(tmp, 0o777 & ~_umask())  # as a folder made by mkdir, not mkdtemp's 0700
        except OSError as exc:
            raise HelicosimError(f"--out {out}: cannot write there: {exc.strerror or exc}") from None
    except BaseException:
        lock.release()
        raise
    return Target(out, tmp, lock)


def _mount_point(folder: Path) -> bool:
    """Whether ``folder`` is the root of a mounted file system (or a bind mount, where the
    kernel's mount table says so)."""
    try:
        if os.path.ismount(folder) or folder.stat().st_dev != folder.parent.stat().st_dev:
            return True
        mounts = Path("/proc/self/mountinfo").read_text()
    except OSError:
        return False
    # the fifth field of each line is the mount point, with spaces and the like octal-escaped
    escaped = (
        str(folder.resolve())
        .replace("\\", "\\134")
        .replace(" ", "\\040")
        .replace("\t", "\\011")
        .replace("\n", "\\012")
    )
    return any(line.split(" ")[4] == escaped for line in mounts.splitlines() if line.count(" ") >= 4)


def check_space(
    target: Target,
    needed: int,
    what: str = "the run's record",
    files: str = "results.csv and the spool of the metrics' columns",
) -> None:
    """Refuse a streamed run whose record may need more than the free space of the target's
    file system (``needed``: an upper bound, in bytes; ``what`` says whose), before it
    starts; raises HelicosimError naming the folder, the bytes needed and the bytes free
    (the caller discards the target)."""
    try:
        free = shutil.disk_usage(target.temporary).free
    except OSError as exc:
        raise HelicosimError(
            f"--out {target.final}: cannot see its free space: {exc.strerror or exc}"
        ) from None
    if needed > free:
        raise HelicosimError(
            f"--out {target.final}: {what} needs up to {_bytes(needed)} there "
            f"({files}), {_bytes(free)} are free: "
            "free space, choose another folder or shorten the run"
        )


def _bytes(n: int) -> str:
    """``n`` bytes, exactly and in GiB (an absurd count in powers of ten)."""
    if n >= 10**18:
        return f"{n:.4g} bytes"
    return f"{n} bytes ({n / 2**30:.3g} GiB)"


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def commit(target: Target, write: Callable[[Path], None]) -> None:
    """Write into the temporary folder, then move it into place (replacing the old run).

    A failure while writing (a full disk) keeps whatever the target held and raises
    :class:`SimulationError` naming the folder.
    """
    try:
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
        try:
            if final.exists():
                old = Path(tempfile.mkdtemp(prefix=f".{final.name}{OLD}", dir=final.parent))
                os.rmdir(old)
                os.replace(final, old)
            os.replace(target.temporary, final)
        except OSError as exc:  # prepare refused what it could foresee; the record stays whole
            if old is not None and old.exists() and not final.exists():
                os.replace(old, final)
            raise SimulationError(
                f"could not move the results into {final}: {exc.strerror or exc}; "
                f"they are in {target.temporary}"
            ) from None
        if old is not None:
            for name in own_files(old):  # a run's own files only (prepare refused anything else)
                (old / name).unlink(missing_ok=True)
            try:
                old.rmdir()
            except OSError:  # something appeared meanwhile: it stays where it is
                pass
    finally:
        if target.lock is not None:
            target.lock.release()


def discard(target: Target | None) -> None:
    if target is not None:
        shutil.rmtree(target.temporary, ignore_errors=True)
        if target.lock is not None:
            target.lock.release()
