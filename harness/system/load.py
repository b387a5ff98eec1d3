"""Reading a system file whatever its format: TOML (:mod:`.toml`) or SSP (:mod:`.ssp_read`,
``.ssp`` archive or ``.ssd`` file), chosen by suffix, and its named parameter sets."""

from __future__ import annotations

from pathlib import Path

from helicosim.errors import SystemFileError

from .model import System
from .toml import load_toml, read_toml


def load_system(path: str | Path) -> System:
    """Parse a system file: TOML, or SSP (``.ssp`` archive, ``.ssd`` file); raise
    :class:`SystemFileError` naming file and key."""
    path = Path(path)
    if path.suffix.lower() in (".ssp", ".ssd"):
        from .ssp_read import load_ssp  # noqa: PLC0415 (lazy: start-up, fmpy's SSD model for SSP alone)

        return load_ssp(path)
    return load_toml(path)


def load_parameter_set(system: System, name: str) -> dict[tuple[str, str], object]:
    """Start values {(component, variable): value} of a named parameter set."""
    if name not in system.parameter_sets:
        known = ", ".join(sorted(system.parameter_sets)) or "none"
        raise SystemFileError(f"{system.path}: parameter set {name!r} is not defined (known: {known})")
    if system.parameter_sets[name].suffix.lower() == ".ssv":  # SSP: names are component.variable
        from .ssp_read import read_ssv  # noqa: PLC0415 (lazy: start-up, as load_ssp)

        values = read_ssv(system.parameter_sets[name])
        bad = [k for k in values if "." not in k]
        if bad:
            raise SystemFileError(
                f"{system.parameter_sets[name]}: parameter {bad[0]!r} is not component.variable"
            )
        return {(k.partition(".")[0], k.partition(".")[2]): v for k, v in values.items()}
    doc = read_toml(system.parameter_sets[name], f"parameter set file ({name!r} in {system.path})")
    out: dict[tuple[str, str], object] = {}
    for comp, values in doc.items():
        if not isinstance(values, dict):
            raise SystemFileError(
                f"{system.parameter_sets[name]}: '{comp}' must be a table [{comp}] of "
                f"variable = value (parameter set {name!r})"
            )
        for var, value in values.items():
            out[(comp, var)] = value
    return out
