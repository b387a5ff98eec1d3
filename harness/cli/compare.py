"""``compare``: one scenario through several masters, with the differences their semantics explain."""

from __future__ import annotations

import sys
from pathlib import Path

from helicosim.harness.composition import Composition

from .options import (
    EXIT_FAILED,
    EXIT_OK,
    choice_options,
    choices_of,
    decimal,
    fmus_option,
    system_argument,
    system_of,
)

#: the masters compared when --masters is not given
DEFAULT_MASTERS = "helicosim,helicosim-jacobi,libcosim,fmpy-ssp"

NAME = "compare"
HELP = "one scenario through several masters, with the differences their semantics explain"
DESCRIPTION = (
    "Run SCENARIO through each master of --masters (helicosim: the system's coupling;\n"
    "helicosim-jacobi; libcosim: libcosimpy; fmpy-ssp: fmpy's SSP master on the exported\n"
    "SSP), print per signal the largest difference from the harness, label differences\n"
    "their coupling semantics explain and flag the others; compare.json and compare.png\n"
    "in --out."
)


def add_arguments(p, app: Composition) -> None:
    p.add_argument("csv", metavar="SCENARIO", help="scenario CSV or shipped scenario name")
    p.add_argument(
        "--masters",
        default=None,
        help=f"comma-separated masters (default: {DEFAULT_MASTERS}; those the system does not suit are "
        "skipped with the reason, where a master named here that does not run fails the command)",
    )
    system_argument(p, app)
    fmus_option(p, app)
    choice_options(p, app)
    p.add_argument("--params", default=None, help="parameter set")
    p.add_argument(
        "--stop-time", type=decimal, default=None, help="end of the runs [s] (default: the scenario's)"
    )
    p.add_argument("--out", default="out/compare", help="output folder")
    p.add_argument(
        "--rtol", type=decimal, default=1e-9, help="relative tolerance, of each signal's peak |value|"
    )
    p.add_argument("--atol", type=decimal, default=1e-9, help="absolute tolerance [signal unit]")
    p.add_argument(
        "--tolerance",
        action="append",
        default=[],
        metavar="SIGNAL=RTOL,ATOL",
        help="one signal's tolerances (repeatable), e.g. plant.y=1e-8,1e-9",
    )


def run(args, app: Composition) -> int:
    from helicosim.harness.exchange.ssp_export import export_ssp  # noqa: PLC0415 (lazy: start-up)
    from helicosim.harness.hosts.compare import compare, parse_tolerances, text  # noqa: PLC0415 (lazy: start-up)

    asked = [
        m.strip() for m in (DEFAULT_MASTERS if args.masters is None else args.masters).split(",") if m.strip()
    ]
    result = compare(
        args.csv,
        asked,
        system=system_of(args, app),
        choices=choices_of(args, app),
        params=args.params,
        stop_time=args.stop_time,
        out=Path(args.out),
        rtol=args.rtol,
        atol=args.atol,
        tolerances=parse_tolerances(args.tolerance),
        plot=app.plot_columns,
        ssp_writer=export_ssp,
    )
    print(text(result))
    print(f"results in {result['out']} (compare.json, compare.png)")
    flagged = [m for m, e in result["masters"].items() if str(e.get("label", "")).startswith("FLAGGED")]
    missing = [m for m, e in result["masters"].items() if str(e.get("note", "")).startswith("not run")]
    if args.masters is not None and missing:  # named by the user: a comparison asked for did not happen
        print(f"{app.prog}: compare: not run: {', '.join(missing)} (see above)", file=sys.stderr)
        return EXIT_FAILED
    return EXIT_FAILED if flagged else EXIT_OK
