"""The one rule for the paths the program writes or opens on a user's behalf.

- A derived name (a suite entry's id, a sweep record, an SSP component's source, a
  container part) is resolved inside the folder the user named; a name that leaves it is
  an input error (:func:`inside`). Ids that become folder names are validated as names
  (:func:`check_name`).
- An export (an ``.ssp``, an ``.fmu``) is written to a temporary file beside its target
  and renamed onto it (:func:`export`); an existing target is replaced only with
  ``--force``; a folder, a device or any other non-regular file as target is an input error.
- A run folder is written under a lock (:class:`FolderLock`): a second writer into the
  same folder is refused, naming the process that holds it. Taking the lock refuses a
  folder that is a file or lies below one (:func:`check_folder`) and one where no file can
  be made (``/proc``, a read-only file system), each in one line naming ``--out``.
"""

from __future__ import annotations

import errno
import functools
import inspect
import os
import re
import stat
import tempfile
from collections.abc import Callable
from pathlib import Path

from .errors import HelicosimError

#: a name that becomes one path component: starts with a letter or digit, then letters,
#: digits, ``.``, ``_``, ``+``, ``-``; at most 128 characters
NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9._+-]{0,127}")


def check_name(name, what: str) -> str:
    """``name`` if it is a valid name for a file or folder of its own; raises HelicosimError."""
    if not isinstance(name, str) or not NAME.fullmatch(name):
        raise HelicosimError(
            f"{what} = {name!r}: not a valid name (a letter or digit, then letters, digits, "
            "'.', '_', '+' or '-'; at most 128 characters; no path separators)"
        )
    return name


def inside(root: str | Path, name: str | Path, what: str) -> Path:
    """``root / name`` resolved, if it stays inside ``root`` (resolved too); raises
    HelicosimError naming ``what`` when it leaves it (``..``, an absolute path, a symlink)."""
    base = Path(root).resolve()
    if str(name) == "" or "\0" in str(name):
        raise HelicosimError(f"{what} {str(name)!r}: not a path inside {base}")
    path = (base / name).resolve()
    if path == base or not path.is_relative_to(base):
        raise HelicosimError(f"{what} {str(name)!r} leaves {base}: refused (it resolves to {path})")
    return path


def export_target(out: str | Path, force: bool, what: str = "--out", example: str = "system.ssp") -> Path:
    """Check an export target before anything is built; returns it as an absolute path
    (``example``: a file name the error for a folder suggests)."""
    out = Path(out).absolute()
    try:
        st = os.stat(out)
    except FileNotFoundError:
        st = None
    except OSError as exc:
        raise HelicosimError(f"{what} {out}: cannot use it: {exc.strerror or exc}") from None
    if st is not None:
        if stat.S_ISDIR(st.st_mode):
            raise HelicosimError(f"{what} {out}: is a folder; give the file to write (e.g. {out}/{example})")
        if not stat.S_ISREG(st.st_mode):
            raise HelicosimError(f"{what} {out}: is not a regular file (a device, pipe or socket): refused")
        if not force:
            raise HelicosimError(f"{what} {out}: exists; pass --force to replace it")
    parent = out.parent
    if parent.exists() and not parent.is_dir():
        raise HelicosimError(f"{what} {out}: {parent} is not a folder")
    return out


def export(out: Path, write: Callable[[Path], object], what: str = "--out") -> Path:
    """Write ``out`` through ``write(temporary)`` (a file beside it) and rename it into place;
    the temporary file is removed on any failure; an OSError becomes an input error."""
    tmp = None
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        fd, name = tempfile.mkstemp(prefix=f".{out.name}.", suffix=".part", dir=out.parent)
        os.close(fd)
        tmp = Path(name)
        write(tmp)
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, out)
        tmp = None
    except OSError as exc:
        raise HelicosimError(f"{what} {out}: cannot write it: {exc.strerror or exc}") from None
    finally:
        if tmp is not None:
            tmp.unlink(missing_ok=True)
    return out


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def check_folder(folder: Path, what: str = "--out") -> None:
    """Raise HelicosimError, naming ``what``, when ``folder`` is an existing file, a symbolic
    link or lies below a file (a folder that does not exist yet is fine: its writer makes it)."""
    for parent in reversed(folder.parents):
        if parent.exists() and not parent.is_dir():
            raise HelicosimError(f"{what} {folder}: {parent} is a file, not a folder")
    if folder.is_symlink():  # one rule for every command: the folder itself is named
        raise HelicosimError(f"{what} {folder}: is a symbolic link; name the folder itself")
    if folder.exists() and not folder.is_dir():
        raise HelicosimError(f"{what} {folder}: is an existing file, not a folder")


def check_writable(target: Path, what: str = "--out") -> None:
    """Raise HelicosimError, naming ``what``, when no file can be made beside ``target``:
    a file is made and removed again in the nearest folder of its parents that exists (a
    file system that holds no files, such as ``/proc``, or a read-only one)."""
    parent = Path(target).absolute().parent
    while not parent.exists() and parent != parent.parent:
        parent = parent.parent
    try:
        _probe(parent)
    except OSError as exc:
        raise HelicosimError(f"{what} {target}: cannot write there: {exc.strerror or exc}") from None


def _probe(folder: Path) -> None:
    """Make a file in ``folder`` and remove it again; raises OSError where none can be made."""
    fd, name = tempfile.mkstemp(prefix=".probe.", dir=folder)
    os.close(fd)
    os.unlink(name)


class FolderLock:
    """An exclusive lock on a folder being written: the file ``.<name>.lock`` beside it,
    locked with ``flock`` and holding the writer's process id. A second writer gets an
    input error naming the holder; the lock ends with the process that holds it (a killed
    writer leaves no stale lock)."""

    def __init__(self, folder: Path, what: str = "--out"):
        self.folder = Path(folder).absolute()
        self.what = what  # the option that names the folder, in errors
        self.path = self.folder.parent / f".{self.folder.name}.lock"
        self._fd: int | None = None
        self._made: list[Path] = []  # parent folders the lock created (removed again if left empty)

    def acquire(self) -> FolderLock:
        """Lock the folder; raises HelicosimError naming it when it is not a folder that can
        be written (a file, below a file, a file system that holds no files) or another
        process holds the lock."""
        check_folder(self.folder, self.what)
        try:
            import fcntl  # noqa: PLC0415 (lazy: an optional module, POSIX only)
        except ImportError:  # no flock on this platform: the folder is written unlocked
            return self
        try:
            self._acquire(fcntl)
        except OSError as exc:  # the folder's parent cannot be made, or holds no files (/proc)
            self._remove_made()
            if exc.errno == errno.ELOOP:
                raise HelicosimError(
                    f"{self.what} {self.folder}: its lock file {self.path} is a symbolic link; "
                    "remove it (the lock is written, never through a link)"
                ) from None
            raise HelicosimError(
                f"{self.what} {self.folder}: cannot write there: {exc.strerror or exc}"
            ) from None
        if self.folder.is_dir():  # an existing folder where no file can be made (/proc itself)
            try:
                _probe(self.folder)
            except OSError as exc:
                self.release()
                raise HelicosimError(
                    f"{self.what} {self.folder}: cannot write into it: {exc.strerror or exc}"
                ) from None
        return self

    def _acquire(self, fcntl) -> FolderLock:
        missing = [p for p in [self.folder.parent, *self.folder.parent.parents] if not p.exists()]
        self._made = missing  # innermost first
        self.folder.parent.mkdir(parents=True, exist_ok=True)
        while True:
            try:
                # never through a symbolic link: the lock's file is written (its process id)
                fd = os.open(self.path, os.O_RDWR | os.O_CREAT | getattr(os, "O_NOFOLLOW", 0), 0o644)
            except FileNotFoundError:
                if self.folder.parent.is_dir():  # the file system makes no files there
                    raise
                # another lock removed the (empty) folder it had made
                self.folder.parent.mkdir(parents=True, exist_ok=True)
                continue
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError as exc:
                os.close(fd)
                self._remove_made()
                if exc.errno not in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
                    raise
                raise HelicosimError(
                    f"{self.what} {self.folder}: another process ({self._holder()}) is writing there; "
                    "wait for it or choose another folder"
                ) from None
            # the file may have been removed by the holder that released it: lock the one in place
            try:
                same = os.stat(self.path).st_ino == os.fstat(fd).st_ino
            except FileNotFoundError:
                same = False
            if same:
                break
            os.close(fd)
        os.ftruncate(fd, 0)
        os.write(fd, f"{os.getpid()}\n".encode())
        self._fd = fd
        return self

    def _holder(self) -> str:
        try:
            pid = self.path.read_text().strip()
        except OSError:
            pid = ""
        return f"pid {pid}, lock {self.path}" if pid else f"lock {self.path}"

    def release(self) -> None:
        if self._fd is None:
            return
        try:
            self.path.unlink(missing_ok=True)
        finally:
            os.close(self._fd)
            self._fd = None
            self._remove_made()

    def _remove_made(self) -> None:
        """The parent folders the lock created, if nothing was written into them."""
        for p in self._made:
            if not p.exists():  # not made: the making stopped before it
                continue
            try:
                p.rmdir()
            except OSError:
                break
        self._made = []

    def __enter__(self) -> FolderLock:
        return self.acquire()

    def __exit__(self, *exc) -> None:
        self.release()


def holds_out_lock(fn):
    """Decorate a function with an ``out`` folder argument: it runs holding that folder's
    :class:`FolderLock` (a second writer into the same folder is refused)."""
    signature = inspect.signature(fn)

    @functools.wraps(fn)
    def locked(*args, **kwargs):
        bound = signature.bind(*args, **kwargs)
        bound.apply_defaults()
        out = bound.arguments.get("out")
        if out is None:
            return fn(*args, **kwargs)
        with FolderLock(Path(out)):
            return fn(*args, **kwargs)

    return locked
