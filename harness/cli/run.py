"""``run``: one scenario through a system; results.csv, metrics.json and manifest.json."""

from __future__ import annotations

import sys

from helicosim.harness.composition import Composition

from .options import (
    EXIT_FAILED,
    EXIT_INTERRUPTED,
    EXIT_OK,
    choice_options,
    choices_of,
    decimal,
    fmus_option,
    system_argument,
    system_of,
)

NAME = "run"
HELP = "run a scenario through a system"


def description(app: Composition) -> str:
    names = (
        f"SCENARIO is a CSV file or a shipped scenario's name (see '{app.prog} scenarios').\n"
        if app.scenario_names is not None
        else "SCENARIO is a CSV file.\n"
    )
    return (
        "Run one scenario; write results.csv, metrics.json and manifest.json into --out.\n\n"
        + names
        + "A CSV has a 'time' column [s] and the system's [scenario] columns in SI base\n"
        "units (required unless the system's optional_columns lists them: those are 0 when\n"
        f"absent; '{app.prog} check' lists both).\n"
        "Values are interpolated linearly; a repeated time row is a jump. The run ends\n"
        "at --stop-time or the CSV's last row; metrics cover the system's [metrics]\n"
        "window (the whole run when it has none) unless --window says."
    )


def add_arguments(p, app: Composition) -> None:
    p.add_argument("csv", metavar="SCENARIO", help="scenario CSV or shipped scenario name")
    system_argument(p, app)
    fmus_option(p, app)
    choice_options(p, app, "the FMUs' start values")
    p.add_argument(
        "--params",
        default=None,
        help="parameter set of the system file's [parameter_sets] (default: its default_parameter_set)",
    )
    p.add_argument(
        "--set",
        dest="set_values",
        action="append",
        default=[],
        metavar="COMP.VAR=VALUE",
        help="start value override (repeatable)",
    )
    p.add_argument("--out", default="out/run", help="output folder")
    p.add_argument("--force", action="store_true", help="replace a complete run in --out")
    p.add_argument(
        "--stop-time", type=decimal, default=None, help="end of the run [s] (default: last CSV time)"
    )
    p.add_argument(
        "--output-interval",
        type=decimal,
        default=None,
        metavar="DT",
        help="write results.csv every DT seconds (a whole multiple of the system's step) and at the "
        "end; the metrics still use every step (default: every step)",
    )
    p.add_argument(
        "--format",
        dest="formats",
        action="append",
        choices=["csv", "parquet", "arrow"],
        default=[],
        help="also write the record as results.parquet (Parquet) or results.arrow (Arrow IPC "
        "file, pandas.read_feather) beside results.csv: the same rows and doubles, each "
        "column's unit in its metadata (repeatable; csv: results.csv alone, the default)",
    )
    p.add_argument(
        "--window",
        type=decimal,
        nargs=2,
        default=None,
        metavar=("T0", "T1"),
        help="metric window [s] (default: the system's [metrics] window)",
    )


def run(args, app: Composition) -> int:
    from helicosim.errors import InterruptedAfterRun  # noqa: PLC0415 (lazy: start-up)
    from helicosim.harness.api import run as run_scenario  # noqa: PLC0415 (lazy: start-up)
    from helicosim.harness.engine import lifeline  # noqa: PLC0415 (lazy: as above)

    try:
        result = run_scenario(
            args.csv,
            system=system_of(args, app),
            choices=choices_of(args, app),
            params=args.params,
            set_values=args.set_values,
            out=args.out,
            stop_time=args.stop_time,
            window=tuple(args.window) if args.window else None,
            progress=True,
            raise_on_failure=False,
            force=args.force,
            stream=True,
            output_interval=args.output_interval,
            formats=args.formats,
        )
    except InterruptedAfterRun as exc:
        done = exc.result
        print(
            f"{app.prog}: interrupted ({lifeline.signal_name()}) after the run ({done.status}), while its "
            f"record was written: it was finished first; results in {done.out}",
            file=sys.stderr,
        )
        return EXIT_INTERRUPTED  # as a run stopped in its loop
    for w in result.warnings[:5]:
        print(f"warning: {w}", file=sys.stderr)
    if result.status == "interrupted":
        print(f"{app.prog}: run {result.message} (partial results in {result.out})", file=sys.stderr)
        return EXIT_INTERRUPTED
    if result.status not in ("complete", "terminated"):
        print(
            f"{app.prog}: run {result.status}: {result.message} (partial results in {result.out})",
            file=sys.stderr,
        )
        return EXIT_FAILED
    if result.status == "terminated":
        print(f"run terminated: {result.message}")
    print(
        f"run {result.status}: {result.rows - 1} steps to t = {result.manifest['recorded_until']:g} s "
        f"in {result.manifest['wall_time_s']:.2f} s"
    )
    print(summary(result.metrics))
    files = ["results.csv", *result.manifest.get("record_files", [])]
    print(f"results in {result.out}: {', '.join(files)}, metrics.json (all metrics), manifest.json")
    return EXIT_OK


def summary(metrics: dict, limit: int = 12) -> str:
    """A short table of the run's main metrics: the errors' means and maxima, then the rest."""
    keys = [k for k in metrics if k.startswith(("mean_abs_e_", "max_abs_e_"))]
    keys += [
        k
        for k in metrics
        if k.startswith(("mean_", "std_", "saturation_time_s"))
        and k not in keys
        and not k.startswith("std_abs_e_")
    ]
    keys = keys[:limit]
    if not keys:
        return "  (no metrics: " + str(metrics.get("note", "the system's [metrics] table is empty")) + ")"
    width = max(len(k) for k in keys)
    w0, w1 = metrics["window"]
    line = f"  metrics over [{w0:g}, {w1:g}] s ({metrics['samples']} samples)"
    if "window_requested" in metrics:  # the system's window, cut by a shorter run
        r0, r1 = metrics["window_requested"]
        line = f"  metrics over [{w0:g}, {w1:g}] s ({metrics['samples']} samples; the window [{r0:g}, {r1:g}] s ends after the record)"
    lines = [line]
    for k in keys:
        v = metrics[k]
        lines.append(
            f"  {k:<{width}}  {v:>12.6g}" if isinstance(v, (int, float)) else f"  {k:<{width}}  {'-':>12}"
        )
    return "\n".join(lines)
