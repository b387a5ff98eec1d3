"""Numbers as a user writes them: plain decimal notation only.

Python's ``float`` also reads ``1_000`` (as 1000), `` 12 `` and ``١٢`` (other scripts'
digits); a scenario cell or a ``--set`` value that is not written as a decimal number is
refused instead of being read as something the user may not have meant.
"""

from __future__ import annotations

import re

_DECIMAL = re.compile(
    r"[+-]?(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][+-]?[0-9]+)?|[+-]?(?:inf|infinity|nan)", re.IGNORECASE
)


def parse_decimal(text: str) -> float:
    """``text`` as a float if it is a decimal number (``-1.5e3``, ``inf``); ValueError if not."""
    if not _DECIMAL.fullmatch(text):
        raise ValueError(f"{text!r} is not a decimal number")
    return float(text)


def is_decimal(text: str) -> bool:
    return _DECIMAL.fullmatch(text) is not None


_WHOLE = re.compile(r"[+-]?[0-9]+")


def is_whole(text: str) -> bool:
    """Whether ``text`` is a whole number in the digits 0-9 (``int`` also reads ``1_000``)."""
    return _WHOLE.fullmatch(text) is not None


def how_to_write(text: str) -> str:
    """What to write instead of ``text``, a value that is not a decimal number, for an error message."""
    if any(c.isdigit() and not c.isascii() for c in text):
        return "write numbers in the digits 0-9"
    return "write 1000, not 1_000"
