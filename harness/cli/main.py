"""The command line of the harness: one subcommand a module (:mod:`.check`, :mod:`.run`,
:mod:`.suite`, :mod:`.sweep`, :mod:`.calibrate`, :mod:`.export_ssp`, :mod:`.export_fmu`,
:mod:`.compare`, :mod:`.doctor`), each with its parser (``add_arguments``) and its run, plus
the subcommands of the application (:attr:`Composition.commands`), whose defaults, program
name and description it also takes.

Exit codes: 0 success; 1 a run or a suite criterion failed; 2 bad input (one-line error,
no traceback); 130 interrupted.
"""

from __future__ import annotations

import argparse
import logging
import sys
from types import ModuleType

from helicosim.errors import ContractError, HelicosimError, SimulationError
from helicosim.harness import composition
from helicosim.harness.composition import Composition
from helicosim.harness.system.ssp_names import in_archives

from . import calibrate, check, compare, doctor, export_fmu, export_ssp, run, suite, sweep
from .options import EXIT_BAD_INPUT, EXIT_FAILED, EXIT_INTERRUPTED, Formatter

#: the harness's own subcommands
COMMANDS: tuple[ModuleType, ...] = (
    check,
    run,
    suite,
    sweep,
    calibrate,
    export_ssp,
    export_fmu,
    compare,
    doctor,
)


def commands(app: Composition) -> dict[str, ModuleType]:
    """Every subcommand by name, the harness's and the application's, in the help's order."""
    found = {m.NAME: m for m in (*COMMANDS, *app.commands)}
    order = [n for n in app.command_order if n in found]
    return {n: found[n] for n in [*order, *(n for n in found if n not in order)]}


def _text(module: ModuleType, app: Composition) -> str:
    return module.description(app) if hasattr(module, "description") else module.DESCRIPTION


def parser(app: Composition) -> argparse.ArgumentParser:
    """The parser of every subcommand; it reads no file."""
    p = argparse.ArgumentParser(prog=app.prog, formatter_class=Formatter, description=app.description)
    if app.version:
        p.add_argument("--version", action="version", version=f"{app.prog} {app.version}")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name, module in commands(app).items():
        c = sub.add_parser(name, help=module.HELP, description=_text(module, app), formatter_class=Formatter)
        module.add_arguments(c, app)
        c.set_defaults(handler=module.run)
    return p


def main(argv: list[str] | None = None, app: Composition | None = None) -> int:
    """Parse ``argv`` and run its subcommand for ``app`` (default: the installed application)."""
    app = app if app is not None else composition.current()
    composition.use(app)
    args = parser(app).parse_args(argv)
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(message)s")
    try:
        return args.handler(args, app)
    except ContractError as exc:
        print(f"{app.prog}: error: {in_archives(str(exc))}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except SimulationError as exc:
        print(f"{app.prog}: run failed: {in_archives(str(exc))}", file=sys.stderr)
        return EXIT_FAILED
    except HelicosimError as exc:
        print(f"{app.prog}: error: {in_archives(str(exc))}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print(f"{app.prog}: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except SystemError as exc:  # a Ctrl-C inside a C extension's import (pandas' while a sweep ends)
        if not _interrupted(exc):
            raise
        print(f"{app.prog}: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED


def _interrupted(exc: BaseException) -> bool:
    """Whether a KeyboardInterrupt is among the exceptions ``exc`` was raised from."""
    seen: set[int] = set()
    at: BaseException | None = exc
    while at is not None and id(at) not in seen:
        if isinstance(at, KeyboardInterrupt):
            return True
        seen.add(id(at))
        at = at.__cause__ or at.__context__
    return False


if __name__ == "__main__":
    sys.exit(main())
