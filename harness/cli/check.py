"""``check``: a system file against its FMUs, without running anything."""

from __future__ import annotations

from helicosim.harness.composition import Composition

from .options import EXIT_BAD_INPUT, EXIT_OK, fmus_option, system_argument, system_of

NAME = "check"
HELP = "check a system file against its FMUs"
DESCRIPTION = (
    "Check, from the FMUs' model descriptions and without running anything: every FMU\n"
    "file exists and has a co-simulation interface; every connection, scenario column,\n"
    "start value, choice and metric names an existing variable of the right causality;\n"
    "connected ports have the same type and units that match or convert (deg <-> rad\n"
    "from the FMUs' unit definitions); no input is driven twice. Every problem is\n"
    "listed at once; undriven inputs, unconnected outputs and String variables\n"
    "(not supported) are listed too."
)


def add_arguments(p, app: Composition) -> None:
    system_argument(p, app, positional=True)
    fmus_option(p, app)


def run(args, app: Composition) -> int:
    from helicosim.harness.system.contract import check  # noqa: PLC0415 (lazy: start-up)
    from helicosim.harness.system.load import load_system  # noqa: PLC0415 (lazy: start-up)
    from helicosim.harness.system.ssp_names import in_archives  # noqa: PLC0415 (lazy: start-up)

    rep = check(load_system(system_of(args, app)), load_binaries=True)
    print(in_archives(rep.text()))  # an SSP's members named in it, not in the cache's copy
    return EXIT_OK if rep.ok else EXIT_BAD_INPUT
