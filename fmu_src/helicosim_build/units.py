"""SI units used on helicosim ports, as FMI 2.0 unit definitions.

Each unit maps to its SI base-unit exponents (kg, m, s, A, K, mol, cd, rad) and, for
angles, the ``deg`` display unit. The builder writes these into ``<UnitDefinitions>``;
the contract check reads whatever unit definitions an FMU declares (ours or a third
party's), so this table is only the vocabulary of the FMUs built here.
"""

from __future__ import annotations

import math

BASE = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")

# unit -> (exponents by BASE name, factor to base, {display unit: factor from unit})
_RAD_TO_DEG = 180.0 / math.pi
UNITS: dict[str, tuple[dict[str, int], float, dict[str, float]]] = {
    "1": ({}, 1.0, {}),
    "s": ({"s": 1}, 1.0, {}),
    "1/s": ({"s": -1}, 1.0, {}),
    "Hz": ({"s": -1}, 1.0, {}),
    "m": ({"m": 1}, 1.0, {"mm": 1000.0}),
    "kg": ({"kg": 1}, 1.0, {}),
    "kg.m2": ({"kg": 1, "m": 2}, 1.0, {}),
    "m/s2": ({"m": 1, "s": -2}, 1.0, {}),
    "N": ({"kg": 1, "m": 1, "s": -2}, 1.0, {}),
    "N.m": ({"kg": 1, "m": 2, "s": -2}, 1.0, {}),
    "N.m.s/rad": ({"kg": 1, "m": 2, "s": -1, "rad": -1}, 1.0, {}),
    "V": ({"kg": 1, "m": 2, "s": -3, "A": -1}, 1.0, {}),
    "N/V": ({"m": -1, "s": 1, "A": 1}, 1.0, {}),
    "N/V2": ({"kg": -1, "m": -3, "s": 4, "A": 2}, 1.0, {}),
    "rad": ({"rad": 1}, 1.0, {"deg": _RAD_TO_DEG}),
    "rad/s": ({"rad": 1, "s": -1}, 1.0, {"deg/s": _RAD_TO_DEG}),
    "rad/s2": ({"rad": 1, "s": -2}, 1.0, {"deg/s2": _RAD_TO_DEG}),
    "rad.s": ({"rad": 1, "s": 1}, 1.0, {}),
    "deg": ({"rad": 1}, math.pi / 180.0, {}),
    "deg/s": ({"rad": 1, "s": -1}, math.pi / 180.0, {}),
}
