"""SHA-256 of files, hashed once while a file keeps its size and times (sweeps and suites hash
the same FMUs and scenarios for every run; every command hashes its FMUs and scenario for the
manifest), and the key that names a file's content so for such caches (:func:`file_key`).

A digest is remembered in the process and, across processes, in the cache
(``<cache>/digests``, one small file per device and inode: size, modification time, status
change time and digest), as git's index remembers a file's stat. It is used only while the
file has the same size and both times; the status change time cannot be set back (a rewrite
with its old modification time restored still changes it). A file modified less than
:data:`_RACY_NS` before it was hashed is not remembered (its next change could fall in the
same tick of the file system's clock), nor when its status changed that recently (a rewrite in
place with the old modification time restored, within one tick, could leave both times as
they were).
"""

from __future__ import annotations

import hashlib
import os
import stat
import time
from pathlib import Path

from helicosim.paths import cache_dir, keep_in_cache

#: (device, inode) -> (size, modification time, status change time, SHA-256)
_DIGESTS: dict[tuple[int, int], tuple[int, int, int, str]] = {}
#: a file modified less than this before it was hashed [ns] is hashed again at its next use: a
#: rewrite within the file system's timestamp granularity could keep its size and times
_RACY_NS = 2_000_000_000
#: digests kept across processes (False: in the process only)
PERSISTENT = True
#: the cache's digest entries kept (the most recent; one small file each)
KEPT_DIGESTS = 2048


def file_key(path: str | Path) -> str | None:
    """The SHA-256 of a regular file's content, the key of the caches of what is read from
    it (model descriptions, checks, unpacked folders, kept instances): the same for every path
    to it and every copy of it, other once its content changes; None when it cannot be read
    or is not a regular file. Hashed once while the file keeps its size and times (one
    ``stat`` call then), and at every call while it changed less than :data:`_RACY_NS` ago:
    a key of its size and times alone would let a rewrite in place within one tick of the
    file system's clock, its modification time restored, pass for the file before."""
    try:
        st = os.stat(path)
        return sha256_file(path) if stat.S_ISREG(st.st_mode) else None
    except (OSError, ValueError):
        return None


def _stamp(st: os.stat_result) -> tuple[int, int, int]:
    return (st.st_size, st.st_mtime_ns, st.st_ctime_ns)


def sha256_file(path: str | Path) -> str:
    known = known_sha256(path)
    if known is not None:
        return known
    started = time.time_ns()
    st = os.stat(path)
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    digest = h.hexdigest()
    _remember(path, st, digest, started)
    return digest


def known_sha256(path: str | Path) -> str | None:
    """The digest hashed before (in this process or, through the cache, another), while the
    file keeps the size and times it had then; None when it was not hashed (or cannot be
    read)."""
    try:
        st = os.stat(path)
    except (OSError, ValueError):
        return None
    hit = _DIGESTS.get((st.st_dev, st.st_ino))
    if hit is not None and hit[:3] == _stamp(st):
        return hit[3]
    digest = _disk_digest(st)
    if digest is not None:
        _DIGESTS[(st.st_dev, st.st_ino)] = (*_stamp(st), digest)
    return digest


def sha256_bytes(path: str | Path) -> tuple[bytes, str]:
    """The file's bytes and their SHA-256 (remembered as :func:`sha256_file` remembers it)."""
    started = time.time_ns()
    st = os.stat(path)
    raw = Path(path).read_bytes()
    digest = hashlib.sha256(raw).hexdigest()
    if len(raw) == st.st_size:
        _remember(path, st, digest, started)
    return raw, digest


def _remember(path: str | Path, st: os.stat_result, digest: str, started: int) -> None:
    """Keep ``digest`` for the file as ``st`` saw it, unless it was rewritten while it was
    read or changed too shortly before (see :data:`_RACY_NS`)."""
    after = os.stat(path)
    if _stamp(after) != _stamp(st) or max(st.st_mtime_ns, st.st_ctime_ns) >= started - _RACY_NS:
        return  # either time set by a change just before could recur at the next change
    _DIGESTS[(st.st_dev, st.st_ino)] = (*_stamp(st), digest)
    _keep_on_disk(st, digest)


def _disk_path(st: os.stat_result) -> Path:
    return cache_dir() / "digests" / f"{st.st_dev:x}-{st.st_ino:x}"


def _disk_digest(st: os.stat_result) -> str | None:
    """The digest the cache holds for this device and inode at this size and these times."""
    if not PERSISTENT:
        return None
    try:
        fields = _disk_path(st).read_text(encoding="ascii").split()
    except (OSError, RuntimeError, UnicodeDecodeError):  # RuntimeError: no home folder
        return None
    if len(fields) != 4 or fields[:3] != [str(x) for x in _stamp(st)] or len(fields[3]) != 64:
        return None
    return fields[3] if all(c in "0123456789abcdef" for c in fields[3]) else None


def _keep_on_disk(st: os.stat_result, digest: str) -> None:
    """Write the cache's entry; a cache that cannot be written keeps nothing."""
    if not PERSISTENT:
        return
    line = (" ".join(map(str, (*_stamp(st), digest))) + "\n").encode("ascii")
    try:
        path = _disk_path(st)
    except RuntimeError:  # no home folder: no cache
        return
    keep_in_cache(path, lambda f: f.write(line) == len(line), KEPT_DIGESTS, "[!.]*")
