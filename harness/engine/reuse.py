"""FMU instances kept for the next run of the same process (a sweep's or suite's worker).

A run's instance that ended well is reset (``fmi2Reset`` / ``fmi3Reset``: back to the state
right after instantiation) instead of freed, and the next run of the same FMU file under the
same instance name takes it: no unpacking, no loading of the library, no instantiation. Only
instances whose binary cannot reach this interpreter are kept (see
:mod:`helicosim.harness.fmi.libinfo`); an FMU whose reset fails is freed, and the next run
instantiates it afresh. :data:`ENABLED` switches reuse off (``HELICOSIM_REUSE=0``).
"""

from __future__ import annotations

import atexit
import os
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from helicosim.harness.fmi import unpacked

ENABLED = os.environ.get("HELICOSIM_REUSE", "1") != "0"


@dataclass
class Kept:
    fmu: Any  # fmpy FMU2Slave / FMU3Slave with its component
    callbacks: Any  # FMI 2.0 callback structure (kept alive with the instance)
    unzipdir: str
    library: str
    free: Callable[[], None]  # () -> None: frees the instance, unloads the library, returns the folder


_KEPT: dict[tuple, Kept] = {}


def take(key: tuple) -> Kept | None:
    return _KEPT.pop(key, None) if ENABLED else None


def keep(key: tuple, kept: Kept) -> bool:
    """Keep ``kept`` for the next run; False (the caller frees it) when reuse is off or
    an instance of that key is kept already."""
    if not ENABLED or key in _KEPT:
        return False
    _KEPT[key] = kept
    return True


@atexit.register
def free_all() -> None:
    """Free every kept instance (also at exit), then remove the unpacked folders they gave
    back (at exit this may run after :mod:`~helicosim.harness.fmi.unpacked`'s own clean-up)."""
    while _KEPT:
        _key, kept = _KEPT.popitem()
        try:
            kept.free()
        except Exception:  # noqa: BLE001, S110 - cleanup at exit must go on
            pass
    unpacked.remove_free()
