"""C helpers of the harness compiled on first use with the ``ziglang`` package's ``zig cc``
into the cache (``helicosim.paths.cache_dir()/c/<hash>/``), once per source version and
machine: the stepping loop (a shared library) and the doctor's C host (an executable)."""

from __future__ import annotations

import hashlib
import os
import platform
import tempfile
from pathlib import Path


def cached_build(source: Path, name: str, shared: bool, libs: tuple[str, ...] = ()) -> Path:
    """The compiled ``source`` (``name`` in its cache folder); raises OSError naming the
    compiler's complaint when it cannot be built."""
    from helicosim.build.builder import zig_cc
    from helicosim.paths import cache_dir

    digest = hashlib.sha256(source.read_bytes() + platform.machine().encode() + name.encode()).hexdigest()[
        :16
    ]
    target = cache_dir() / "c" / digest / name
    if target.is_file():
        return target
    target.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=target.parent, prefix=".build_") as tmp:
        out = Path(tmp) / name
        args = (["-shared", "-fPIC"] if shared else []) + ["-O2", "-g0", str(source), "-o", str(out), *libs]
        proc = zig_cc(args, target=None)
        if proc.returncode != 0:
            raise OSError((proc.stderr or proc.stdout).strip()[-500:])
        os.replace(out, target)  # atomic: parallel processes may build at once
    return target
