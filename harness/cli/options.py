"""What the subcommands share: exit codes, the help formatter, and the options that name a
system (``--system`` / ``--fmus``) and its choices (``--choice GROUP=OPTION``, and
``--<group> OPTION`` for the group the application selects by name)."""

from __future__ import annotations

import argparse

from helicosim.errors import HelicosimError
from helicosim.harness.composition import Composition
from helicosim.harness.fmi.numbers import how_to_write, parse_decimal

EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT, EXIT_INTERRUPTED = 0, 1, 2, 130


class Formatter(argparse.ArgumentDefaultsHelpFormatter, argparse.RawDescriptionHelpFormatter):
    """Shows each option's default (those without one say what happens) and keeps line breaks."""

    def _get_help_string(self, action):
        if action.default in (None, []) or action.nargs == 0 or "default:" in (action.help or ""):
            return action.help
        return super()._get_help_string(action)


def decimal(text: str) -> float:
    """An option's number in plain decimal notation (``float`` would also read ``1_000``)."""
    try:
        return parse_decimal(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a decimal number ({how_to_write(text)})") from None


def count(text: str) -> int:
    """An option's whole number in plain digits (``int`` would also read ``1_000`` and `` 12 ``)."""
    if not (
        text.isascii() and text.lstrip("+-").isdigit() and text.lstrip("+-") == text.lstrip("+-").strip()
    ):
        raise argparse.ArgumentTypeError(f"{text!r} is not a whole number (write 1000, not 1_000)")
    return int(text)


def fmus_option(parser, app: Composition, text: str = "use the shipped system with these FMUs", default=None):
    """``--fmus VARIANT``: the shipped system on one of the application's FMU variants."""
    if not app.variants:
        return
    parser.add_argument(
        "--fmus",
        choices=tuple(app.variants),
        default=default,
        help=f"{text}: {_either([f'{k} ({v})' for k, v in app.variants.items()])}"
        + (f" (default: {default})" if default else ""),
    )


def _either(items: list[str]) -> str:
    return items[0] if len(items) == 1 else ", ".join(items[:-1]) + " or " + items[-1]


def system_argument(parser, app: Composition, positional: bool = False) -> None:
    """The system file (``--system`` or a positional SYSTEM), default the shipped one."""
    text = f"system file: TOML, .ssp or .ssd (default: {app.system_help})"
    if positional:
        parser.add_argument("system", nargs="?", default=None, help=text)
        parser.set_defaults(system_named_as="SYSTEM")  # the name errors give it
    else:
        parser.add_argument("--system", default=None, help=text)


def choice_options(parser, app: Composition, default: str = "") -> None:
    """``--choice GROUP=OPTION`` (repeatable), and ``--<group>`` for the application's group;
    ``default`` says what applies without one."""
    if app.choice_group is not None:
        group = app.choice_group
        parser.add_argument(
            f"--{group}",
            dest="named_choice",
            metavar=group.upper(),
            default=None,
            help=f"{group} choice of the system file's [choices.{group}]"
            + (f" (default: {default})" if default else ""),
        )
    parser.add_argument(
        "--choice",
        dest="choice",
        action="append",
        default=[],
        metavar="GROUP=OPTION",
        help="an option of the system file's [choices.GROUP] (repeatable)",
    )


def system_of(args, app: Composition) -> str:
    """--system, or the shipped system of the --fmus variant (not both)."""
    fmus = getattr(args, "fmus", None)
    if args.system is not None and fmus is not None:
        given = getattr(args, "system_named_as", "--system")
        raise HelicosimError(f"give {given} or --fmus, not both: --fmus picks a shipped system file")
    return args.system if args.system is not None else str(app.shipped_system(fmus or app.default_variant))


def choices_of(args, app: Composition) -> dict[str, str | None]:
    """``{group: option}`` of --choice and --<group>; the application's group is always a key
    (``None``: not chosen), as the manifests and tables name it."""
    out: dict[str, str | None] = {}
    for text in args.choice:
        group, sep, option = text.partition("=")
        if not sep or not group.strip() or not option.strip():
            raise HelicosimError(f"--choice {text!r}: expected GROUP=OPTION")
        if group.strip() in out:
            raise HelicosimError(f"--choice {group.strip()} is given twice")
        out[group.strip()] = option.strip()
    if app.choice_group is not None:
        named = getattr(args, "named_choice", None)
        given = out.get(app.choice_group)
        if named is not None and given is not None and named != given:
            raise HelicosimError(
                f"--{app.choice_group} {named} contradicts --choice {app.choice_group}={given}: give one of them"
            )
        out[app.choice_group] = named if named is not None else given
    return out


def executor_options(p) -> None:
    """--jobs and --scheduler: where the runs of a sweep or a calibration execute."""
    p.add_argument(
        "--jobs",
        type=count,
        default=None,
        help="local processes or LocalCluster workers (default: CPU count)",
    )
    p.add_argument("--scheduler", default=None, help="'local' or the address of a Dask scheduler")
