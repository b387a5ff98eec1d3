"""Command line: ``helicosim build | check | run | suite | study`` (also ``python -m harness``).

Exit codes: 0 success; 1 a run or a suite criterion failed; 2 bad input (one-line error,
no traceback).
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
from pathlib import Path

from .errors import ContractError, HelicosimError, SimulationError

EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT = 0, 1, 2


def _parser() -> argparse.ArgumentParser:
    from .api import DEFAULT_SYSTEM
    p = argparse.ArgumentParser(prog="helicosim", description=(
        "FMI 2.0 co-simulation of the Quanser 3-DOF helicopter with its ASTW/PID autopilot."))
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")

    b = sub.add_parser("build", help="build the plant and controller FMUs with pythonfmu",
                       description="Build Heli3Dof.fmu and Heli3DofController.fmu.")
    b.add_argument("--dest", default=None, help="output folder (default build/fmus)")

    c = sub.add_parser("check", help="check a system file against its FMUs",
                       description="Check ports, directions, types and units of a system, "
                                   "listing every problem at once.")
    c.add_argument("system", help="system TOML file")

    r = sub.add_parser("run", help="run a scenario CSV through a system",
                       description="Run one scenario CSV; write results.csv, metrics.json and "
                                   "manifest.json into --out.")
    r.add_argument("csv", help="scenario CSV (first column 'time' [s])")
    r.add_argument("--system", default=str(DEFAULT_SYSTEM), help="system TOML file (default: %(default)s)")
    r.add_argument("--controller", default=None, help="controller choice of the system file (astw | pid)")
    r.add_argument("--params", default=None, help="parameter set of the system file (paper | rig)")
    r.add_argument("--set", dest="set_values", action="append", default=[], metavar="COMP.VAR=VALUE",
                   help="start value override (repeatable)")
    r.add_argument("--out", default="out/run", help="output folder (default: %(default)s)")
    r.add_argument("--stop-time", type=float, default=None, help="end of the run [s] (default: last CSV time)")
    r.add_argument("--window", type=float, nargs=2, default=None, metavar=("T0", "T1"),
                   help="metric window [s] (default: the system's, 80 200)")

    s = sub.add_parser("suite", help="run a scenario suite manifest against its criteria",
                       description="Run every entry of a suite manifest, print one table, exit 1 "
                                   "if any criterion fails.")
    s.add_argument("manifest", nargs="?", default=None, help="suite TOML (default scenarios/suite.toml)")
    s.add_argument("--jobs", type=int, default=None, help="parallel processes (default: CPU count)")
    s.add_argument("--out", default="out/suite", help="output folder (default: %(default)s)")

    st = sub.add_parser("study", help="the paper study: Tables IV-VI and Figures 5-10 in a report",
                        description="Run ASTW and PID on stabilization and tracking (with the gust) "
                                    "for the paper and rig parameter sets, and write a report.")
    st.add_argument("--out", default="out/study", help="output folder (default: %(default)s)")
    st.add_argument("--jobs", type=int, default=None, help="parallel processes (default: CPU count)")
    st.add_argument("--params", nargs="+", default=["rig", "paper"], help="parameter sets (default: rig paper)")
    return p


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(message)s")
    try:
        return _dispatch(args)
    except ContractError as exc:
        print(f"helicosim: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except SimulationError as exc:
        print(f"helicosim: run failed: {exc}", file=sys.stderr)
        return EXIT_FAILED
    except HelicosimError as exc:
        print(f"helicosim: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("helicosim: interrupted", file=sys.stderr)
        return 130


def _dispatch(args) -> int:
    if args.command == "build":
        from .build import DEFAULT_DEST, build_all
        for path in build_all(Path(args.dest) if args.dest else DEFAULT_DEST):
            print(path)
        return EXIT_OK
    if args.command == "check":
        from .contract import check
        from .system import load_system
        rep = check(load_system(args.system))
        print(rep.text())
        return EXIT_OK if rep.ok else EXIT_BAD_INPUT
    if args.command == "run":
        from .api import run
        result = run(args.csv, system=args.system, controller=args.controller, params=args.params,
                     set_values=args.set_values, out=args.out, stop_time=args.stop_time,
                     window=tuple(args.window) if args.window else None, progress=True,
                     raise_on_failure=False)
        for w in result.warnings[:5]:
            print(f"warning: {w}", file=sys.stderr)
        if result.status != "complete":
            print(f"helicosim: run {result.status}: {result.message} "
                  f"(partial results in {result.out})", file=sys.stderr)
            return EXIT_FAILED
        print(json.dumps(result.metrics, indent=2, sort_keys=True))
        print(f"results in {result.out}")
        return EXIT_OK
    if args.command == "suite":
        from .suite import run_suite
        return run_suite(args.manifest, jobs=args.jobs, out=Path(args.out))
    if args.command == "study":
        from .study import run_study
        return run_study(out=Path(args.out), jobs=args.jobs, param_sets=args.params)
    raise AssertionError(args.command)


if __name__ == "__main__":
    sys.exit(main())
