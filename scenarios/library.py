"""The shipped scenarios by name, generated on demand into the cache.

The CSVs are made from :mod:`.definitions` by :mod:`.generate`; they are not shipped in the
wheel. :func:`path` writes a scenario once per content of those two modules and returns the
cached file, so ``helicosim run tracking_gust`` works from any folder.
"""

from __future__ import annotations

import hashlib
import os
import tempfile
from pathlib import Path

from helicosim.paths import cache_dir, package_dir

from . import generate


def names() -> list[str]:
    """Names of the shipped scenarios."""
    return list(generate.SCENARIOS)


def _key() -> str:
    h = hashlib.sha256()
    for module in ("definitions.py", "generate.py"):
        h.update((package_dir("helicosim.scenarios") / module).read_bytes())
    return h.hexdigest()[:16]


def path(name: str) -> Path:
    """The CSV of shipped scenario ``name`` (generated into the cache the first time)."""
    if name not in generate.SCENARIOS:
        raise KeyError(f"{name!r} is not a shipped scenario (shipped: {', '.join(names())})")
    target = cache_dir() / "scenarios" / _key() / f"{name}.csv"
    if not target.is_file():
        target.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{name}.", suffix=".tmp", dir=target.parent)
        os.close(fd)
        try:
            generate.write(name, Path(tmp))
            os.replace(tmp, target)  # atomic: parallel runs never read a half-written file
        finally:
            if os.path.exists(tmp):
                os.unlink(tmp)
    return target
