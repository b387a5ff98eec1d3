"""The summary of a sweep (``summary.md``, ``summary.html``, figures beside them): the
feasibility of the samples (infeasible ones listed with the screen's reason), what protects
each controller, the criteria of each window labelled by kind, pass rates over the feasible
samples with 95 % Wilson intervals per controller and window, the paired comparison of the
controllers (pass/fail and a metric), percentiles, the worst sample of each with the command
that reruns it, and which varied quantity each metric and each failure follows.

:func:`write_sections` writes the body into any :class:`~helicosim.harness.report.Report`
(the study includes it); :func:`write_summary` writes the sweep's own summary files."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd

from helicosim import figures
from helicosim.harness.batch.report import Report
from helicosim.harness.batch.sweep import criterion_kind
from helicosim.harness.composition import current as application
from helicosim.harness.system.load import load_system

Z95 = 1.959963984540054  # two-sided 95 % normal quantile


def wilson(k: int, n: int, z: float = Z95) -> tuple[float, float]:
    """Wilson score interval of a proportion k / n (95 % by default)."""
    if n == 0:
        return (math.nan, math.nan)
    p = k / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return (max(0.0, centre - half), min(1.0, centre + half))


def sign_test(b: int, c: int) -> float:
    """Two-sided exact sign test (McNemar) of b against c discordant pairs: P(as or more
    unbalanced | each discordant pair equally likely either way)."""
    n = b + c
    if n == 0:
        return 1.0
    tail = sum(math.comb(n, i) for i in range(min(b, c) + 1)) / 2**n
    return min(1.0, 2.0 * tail)


def _pct(k: int, n: int) -> str:
    if n == 0:
        return "-"
    lo, hi = wilson(k, n)
    return f"{k}/{n} = {100 * k / n:.0f} % [{100 * lo:.0f}, {100 * hi:.0f}]"


def _dist_text(v) -> str:
    target = f"`{v.name}`" if v.start else f"`{v.name}` (x scenario {', '.join(v.scale)})"
    if v.dist == "uniform":
        what = f"uniform [{v.args[0]:g}, {v.args[1]:g}]"
    elif v.dist == "relative":
        what = f"base value +-{100 * v.args[0]:g} % (uniform)"
    elif v.dist == "choice":
        what = "one of " + ", ".join(map(str, v.args))
    else:
        lo, hi = v.bounds
        what = f"normal (mean {v.args[0]:g}, sd {v.args[1]:g})" + (
            f", truncated to [{lo:g}, {hi:g}]" if math.isfinite(lo) or math.isfinite(hi) else ""
        )
    return f"{target}: {what}"


def windows_of(table: pd.DataFrame) -> list[str]:
    """The windows of a sweep table, in its column order."""
    return [c.removeprefix("passed ") for c in table.columns if c.startswith("passed ")]


def feasible(table: pd.DataFrame) -> pd.DataFrame:
    """The rows of samples the screen found feasible (every row without a screen)."""
    if "feasible" not in table:
        return table
    return table[table["feasible"].astype(bool)]


def _passed(g: pd.DataFrame, col: str) -> tuple[int, int]:
    x = g[col].dropna().astype(bool)
    return int(x.sum()), len(x)


def pass_rates(table: pd.DataFrame) -> pd.DataFrame:
    """Per scenario, controller and window (and ``all windows``): the pass rate over the
    feasible samples with its 95 % Wilson interval, the runs that did not complete, and the
    infeasible samples left out."""
    rows = []
    for (scen, ctrl), g in table.groupby(["scenario", "controller"], sort=False):
        fe = feasible(g)
        for w in [*windows_of(table), None]:
            k, n = _passed(fe, "passed" if w is None else f"passed {w}")
            lo, hi = wilson(k, n)
            rows.append(
                {
                    "scenario": scen,
                    "controller": ctrl,
                    "window": "all windows" if w is None else w,
                    "feasible runs": n,
                    "passed": k,
                    "pass rate": k / n if n else math.nan,
                    "95% CI low": lo,
                    "95% CI high": hi,
                    "not complete": int((fe["status"] != "complete").sum()),
                    "infeasible (left out)": len(g) - len(fe),
                }
            )
    return pd.DataFrame(rows)


def pass_rate_matrix(table: pd.DataFrame) -> pd.DataFrame:
    """Controllers x windows: ``passed/feasible = rate [95 % CI]`` (over feasible samples)."""
    rows = []
    for (scen, ctrl), g in table.groupby(["scenario", "controller"], sort=False):
        fe = feasible(g)
        row = {"scenario": scen, "controller": ctrl}
        for w in windows_of(table):
            row[w] = _pct(*_passed(fe, f"passed {w}"))
        row["all windows"] = _pct(*_passed(fe, "passed"))
        rows.append(row)
    return pd.DataFrame(rows)


def criteria_table(spec) -> pd.DataFrame:
    """Every criterion of every window with what it is (peak, mean, saturation, settling...)."""
    rows = []
    for w in spec.windows:
        span = f"[{w.span[0]:g}, {w.span[1]:g}] s" if w.span else "the system's window"
        for bounds, op in ((w.max, "<="), (w.min, ">=")):
            for m, b in bounds.items():
                rows.append(
                    {
                        "window": w.name,
                        "span": span,
                        "kind": criterion_kind(m),
                        "criterion": f"`{m}` {op} {b:g}",
                    }
                )
    return pd.DataFrame(rows)


def criterion_failures(table: pd.DataFrame) -> pd.DataFrame:
    """Per window and criterion: on how many feasible samples each controller fails it."""
    fe = feasible(table)
    cols = [c for c in table.columns if c.startswith("pass ")]
    ctrls = list(dict.fromkeys(table["controller"]))
    rows = []
    for scen, g in fe.groupby("scenario", sort=False):
        by_ctrl = {ctrl: g[g["controller"] == ctrl] for ctrl in ctrls}
        for c in cols:
            name = c.removeprefix("pass ")
            window, crit = name.split("/", 1)
            row = {
                "scenario": scen,
                "window": window,
                "kind": criterion_kind(crit.split(":", 1)[1]),
                "criterion": crit,
            }
            for ctrl in ctrls:
                row[ctrl] = int((~by_ctrl[ctrl][c].astype(bool)).sum())
            rows.append(row)
    return pd.DataFrame(rows)


def percentiles(table: pd.DataFrame, metrics: list[str]) -> pd.DataFrame:
    """p5, median, p95 and max of each metric per window and controller (feasible samples)."""
    fe = feasible(table)
    rows = []
    for (scen, ctrl), g in fe.groupby(["scenario", "controller"], sort=False):
        for w in windows_of(table):
            for m in metrics:
                col = f"{w}/{m}"
                if col not in g:
                    continue
                x = g[col].dropna().to_numpy(float)
                if not len(x):
                    continue
                p5, p50, p95 = np.percentile(x, [5, 50, 95])
                rows.append(
                    {"scenario": scen, "controller": ctrl, "window": w, "metric": m, "p5": p5, "median": p50,
                     "p95": p95, "max": x.max()}
                )  # fmt: skip
    return pd.DataFrame(rows)


def _pairs(controllers: list[str]):
    for i, a in enumerate(controllers):
        for b in controllers[i + 1 :]:
            yield a, b


def paired_outcomes(table: pd.DataFrame, controllers: list[str]) -> pd.DataFrame:
    """For each pair of controllers and window, over the feasible samples both flew: on how
    many both pass, only the first, only the second, neither; and the exact sign test of the
    discordant pairs."""
    fe = feasible(table)
    rows = []
    for scen, g in fe.groupby("scenario", sort=False):
        for w in [*windows_of(table), None]:
            col = "passed" if w is None else f"passed {w}"
            wide = g.pivot(index="sample", columns="controller", values=col)
            for a, b in _pairs(controllers):
                if a not in wide or b not in wide:
                    continue
                both = wide[[a, b]].dropna().astype(bool)
                pa, pb = both[a], both[b]
                only_a, only_b = int((pa & ~pb).sum()), int((~pa & pb).sum())
                rows.append(
                    {"scenario": scen, "window": "all windows" if w is None else w, "first": a, "second": b,
                     "samples": len(both), "both pass": int((pa & pb).sum()), "only first": only_a,
                     "only second": only_b, "neither": int((~pa & ~pb).sum()),
                     "sign test p": sign_test(only_a, only_b)}
                )  # fmt: skip
    return pd.DataFrame(rows)


def paired(
    table: pd.DataFrame, metric: str, controllers: list[str], window: str | None = None
) -> pd.DataFrame:
    """For each pair of controllers (and window): on how many feasible samples the first has
    the lower ``metric``, with the median difference and ratio."""
    fe = feasible(table)
    rows = []
    for w in [window] if window else windows_of(table):
        col = f"{w}/{metric}"
        if col not in table:
            continue
        for scen, g in fe.groupby("scenario", sort=False):
            wide = g.pivot(index="sample", columns="controller", values=col)
            for a, b in _pairs(controllers):
                if a not in wide or b not in wide:
                    continue
                both = wide[[a, b]].dropna()
                n = len(both)
                k = int((both[a] < both[b]).sum())
                lo, hi = wilson(k, n)
                rows.append(
                    {"scenario": scen, "window": w, "comparison": f"{a} < {b}", "samples": n, "first lower": k,
                     "share": k / n if n else math.nan, "95% CI low": lo, "95% CI high": hi,
                     "median difference": float((both[a] - both[b]).median()) if n else math.nan,
                     "median ratio": float((both[a] / both[b]).median()) if n else math.nan}
                )  # fmt: skip
    return pd.DataFrame(rows)


def infeasible_samples(table: pd.DataFrame, varied: list[str]) -> pd.DataFrame:
    """Every infeasible (sample, scenario) with the screen's reason, its quantities, the
    varied values and (for information only, never counted) how each controller fared."""
    if "feasible" not in table:
        return pd.DataFrame()
    bad = table[~table["feasible"].astype(bool)]
    rows = []
    for (k, scen), g in bad.groupby(["sample", "scenario"], sort=True):
        first = g.iloc[0]
        row = {"sample": int(k), "scenario": scen, "reason": first["screen_reason"]}
        row.update({c: first[c] for c in table.columns if c.startswith("screen.")})
        row.update({v: first[v] for v in varied})
        for _, r in g.iterrows():
            if r["status"] == "not run":
                row[f"{r['controller']} (not counted)"] = "not run"
                continue
            met = [w for w in windows_of(table) if _criteria_met(r, w)]
            row[f"{r['controller']} (not counted)"] = (
                r["status"]
                if r["status"] != "complete"
                else "meets " + (", ".join(met) if met else "no window")
            )
        rows.append(row)
    return pd.DataFrame(rows)


def screen_quantities(table: pd.DataFrame) -> pd.DataFrame:
    """Min, median and max over the samples of every number the screen returned."""
    cols = [c for c in table.columns if c.startswith("screen.")]
    if not cols:
        return pd.DataFrame()
    per_sample = table.drop_duplicates(["sample", "scenario"])
    rows = []
    for c in cols:
        x = per_sample[c].dropna().to_numpy(float)
        if len(x):
            rows.append(
                {
                    "quantity": c.removeprefix("screen."),
                    "min": x.min(),
                    "median": float(np.median(x)),
                    "max": x.max(),
                }
            )
    return pd.DataFrame(rows)


def _criteria_met(row, window: str) -> bool:
    cols = [c for c in row.index if c.startswith(f"pass {window}/")]
    return row["status"] == "complete" and all(bool(row[c]) for c in cols)


def protections(spec) -> list[str]:
    """A line per controller: the protections the specification states for it, and the
    start values its choice in the system sets."""
    try:
        choices = load_system(spec.system).choices.get(application().choice_group or "", {})
    except Exception:  # noqa: BLE001 - the report still says what the specification states
        choices = {}
    lines = []
    for ctrl in spec.controllers:
        sets = choices.get(ctrl, {})
        what = ", ".join(f"`{c}.{v} = {x}`" for (c, v), x in sorted(sets.items()))
        text = spec.protections.get(str(ctrl), "none stated")
        name = "default" if ctrl is None else ctrl  # the table's name of the system's default
        lines.append(f"**{name}**: {text}" + (f" (choice sets {what})" if what else ""))
    return lines


def sensitivity_ranking(table: pd.DataFrame, varied: list[str], metrics: list[str]) -> pd.DataFrame:
    """Spearman rank correlation of every metric (``<window>/<metric>`` columns) with every
    varied quantity over the feasible samples, per controller, ranked by |correlation|."""
    fe = feasible(table)
    rows = []
    for (scen, ctrl), g in fe.groupby(["scenario", "controller"], sort=False):
        for m in metrics:
            if m not in g or g[m].nunique() < 2:
                continue
            row = {"scenario": scen, "controller": ctrl, "metric": m}
            rho = {}
            for v in varied:
                x = pd.to_numeric(g[v], errors="coerce")
                rho[v] = float(x.rank().corr(g[m].rank())) if x.nunique() > 1 else math.nan
            ranked = sorted((k for k in rho if not math.isnan(rho[k])), key=lambda k: -abs(rho[k]))
            row["most sensitive to"] = ", ".join(f"{k} ({rho[k]:+.2f})" for k in ranked[:3])
            row.update(rho)
            rows.append(row)
    return pd.DataFrame(rows)


def _wide(values: pd.Series) -> bool:
    """Whether positive values span more than two decades (a log axis shows them better)."""
    x = values.dropna()
    x = x[x > 0]
    return len(x) > 1 and x.max() / x.min() > 100


def _strongest(ranking: pd.DataFrame, varied: list[str], metric: str) -> str | None:
    """The varied quantity whose rank correlation with ``metric`` is the strongest in any
    scenario and controller of :func:`sensitivity_ranking` (the first of equals; None: none)."""
    best, top = -1.0, None
    rows = ranking[ranking["metric"] == metric] if not ranking.empty else ranking
    for _, r in rows.iterrows():
        for v in varied:
            rho = r.get(v)
            if rho is not None and not math.isnan(rho) and abs(rho) > best:
                best, top = abs(rho), v
    return top


def _figures(
    spec, table: pd.DataFrame, out: Path, prefix: str = "", ranking: pd.DataFrame | None = None
) -> list[tuple[Path, str]]:
    """The distribution of the compared metric per controller and window, and that metric
    in the last window against the varied quantity it follows most (``ranking``: the
    sweep's :func:`sensitivity_ranking`, computed here when not given)."""
    figs: list[tuple[Path, str]] = []
    metric = spec.compare or spec.worst
    wins = [w for w in windows_of(table) if f"{w}/{metric}" in table]
    if metric is None or not wins:
        return figs
    if ranking is None:
        ranking = sensitivity_ranking(table, [v.name for v in spec.varied], _ranked_metrics(spec, table))
    fe = feasible(table)
    ctrls = list(dict.fromkeys(table["controller"]))
    fig, axes = figures.subplots(1, len(wins), figsize=(4.2 * len(wins) + 1, 3.8), squeeze=False)
    for ax, w in zip(axes[0], wins):
        col = f"{w}/{metric}"
        data = [fe[fe.controller == c][col].dropna().to_numpy(float) for c in ctrls]
        ax.boxplot(data, tick_labels=ctrls, showmeans=True)
        log = _wide(fe[col])
        if log:
            ax.set_yscale("log")
        ax.set_title(f"{w}" + (" (log scale)" if log else ""), fontsize=9)
        ax.tick_params(axis="x", labelsize=7, rotation=20)
        ax.grid(alpha=0.3)
        ax.set_ylabel(metric)  # each panel its own scale (a window's own, linear or log)
    path = out / f"{prefix}sweep_distribution.png"
    figures.save(fig, path, dpi=110)
    figs.append(
        (
            path,
            f"`{metric}` per controller and window over the feasible samples (box: quartiles; triangle: mean).",
        )
    )
    col = f"{wins[-1]}/{metric}"
    top = _strongest(ranking, [v.name for v in spec.varied], col)
    if top is not None:
        fig, ax = figures.subplots(figsize=(7, 3.6))
        for c, marker in zip(ctrls, "os^vD"):
            g = fe[fe.controller == c]
            ok = g["passed"].astype(bool).to_numpy()
            x, y = pd.to_numeric(g[top]).to_numpy(), g[col].to_numpy(float)
            ax.scatter(x[ok], y[ok], marker=marker, label=f"{c} pass", alpha=0.8)
            ax.scatter(x[~ok], y[~ok], marker=marker, facecolors="none", edgecolors="red", label=f"{c} fail")
        ax.set_xlabel(top)
        if _wide(fe[col]):
            ax.set_yscale("log")
        ax.set_ylabel(col)
        ax.legend(
            fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0
        )  # beside: no point hidden
        ax.grid(alpha=0.3)
        ax.set_title(f"{col} against the quantity it follows most ({top})", fontsize=9)
        path = out / f"{prefix}sweep_sensitivity.png"
        figures.save(fig, path, dpi=110)
        figs.append(
            (path, f"`{col}` against `{top}` (feasible samples); red rings: the run fails a criterion.")
        )
    return figs


def findings(
    spec, table: pd.DataFrame, rates: pd.DataFrame | None = None, po: pd.DataFrame | None = None
) -> list[str]:
    """Plain statements of what the numbers say (for the report's text); ``rates`` and ``po``:
    the table's :func:`pass_rates` and :func:`paired_outcomes` of its controllers, where the
    caller has them (computed here otherwise)."""
    out = []
    n_samples = table[["sample", "scenario"]].drop_duplicates()
    if "feasible" in table:
        bad = table[~table["feasible"].astype(bool)][["sample", "scenario"]].drop_duplicates()
        out.append(
            f"{len(n_samples) - len(bad)} of {len(n_samples)} sampled plants pass the feasibility screen"
            + (
                f"; the {len(bad)} infeasible ones are listed below with the reason and are left out of every "
                "pass rate."
                if len(bad)
                else "; no sample is left out of the pass rates."
            )
        )
    for _, r in (pass_rates(table) if rates is None else rates).iterrows():
        if r["feasible runs"] == 0:
            continue
        out.append(
            f"{r['controller']} on {r['scenario']}, {r['window']}: meets every criterion on {r['passed']} of "
            f"{r['feasible runs']} feasible plants ({100 * r['pass rate']:.0f} %, 95 % CI "
            f"{100 * r['95% CI low']:.0f}-{100 * r['95% CI high']:.0f} %)."
        )
    ctrls = list(dict.fromkeys(table["controller"]))
    if po is None:
        po = paired_outcomes(table, ctrls)
    for _, r in po[po["window"] == "all windows"].iterrows() if not po.empty else []:
        out.append(
            f"Paired on {r['samples']} feasible plants ({r['window']}): only {r['first']} passes on "
            f"{r['only first']}, only {r['second']} on {r['only second']} (exact sign test p = {r['sign test p']:.2g})."
        )
    for a, b in _pairs(ctrls):
        if identical(table, a, b):
            out.append(
                f"{a} and {b} give the same value of every metric in every window on every plant they both flew."
            )
    return out


def identical(table: pd.DataFrame, a: str, b: str) -> bool:
    """Whether controllers ``a`` and ``b`` have the same value of every window metric on
    every sample both ran (NaN equal to NaN)."""
    cols = [c for c in table.columns if "/" in c and not c.startswith("pass")]
    ga = table[table["controller"] == a].set_index(["sample", "scenario"])[cols]
    gb = table[table["controller"] == b].set_index(["sample", "scenario"])[cols]
    common = ga.index.intersection(gb.index)
    if not len(common) or not cols:
        return False
    return bool(ga.loc[common].equals(gb.loc[common]))


def write_sections(
    rep: Report, spec, table: pd.DataFrame, out: Path, level: int = 2, prefix: str = ""
) -> None:
    """The body of a sweep's summary into ``rep`` (headings from ``level``; figures written
    into ``out`` with ``prefix``): the study includes it as its robustness section."""
    _setup_sections(rep, spec, level)
    if table.empty:
        rep.para("No run has finished yet.")
        return
    _outcome_sections(rep, spec, table, level)
    _worst_section(rep, spec, table, level)
    ranking = sensitivity_ranking(table, [v.name for v in spec.varied], _ranked_metrics(spec, table))
    _sensitivity_section(rep, ranking, level)
    for path, caption in _figures(spec, table, out, prefix, ranking):
        rep.figure(path, caption)


def _setup_sections(rep: Report, spec, h: int) -> None:
    """What the sweep varies, its controllers, windows, criteria and screen."""
    rep.heading(h, "Varied quantities")
    for v in spec.varied:
        rep.para("- " + _dist_text(v))
    rep.heading(h, "Controllers and their protections")
    for line in protections(spec):
        rep.para("- " + line)
    rep.heading(h, "Windows and criteria")
    rep.para(
        "Each criterion is labelled with what it measures; a run that does not complete fails every window."
    )
    crit = criteria_table(spec)
    if not crit.empty:
        rep.table(crit)
    if spec.screen is not None:
        rep.heading(h, "Feasibility screen")
        rep.para(
            f"Every sample is screened by `{spec.screen.target}`"
            + (
                f" with {', '.join(f'{k} = {v!r}' for k, v in spec.screen.options.items())}"
                if spec.screen.options
                else ""
            )
            + "; an infeasible sample is reported here and counted in no pass rate"
            + (" (it still runs, for information)." if spec.screen.run_infeasible else " (it is not run).")
        )


def _outcome_sections(rep: Report, spec, table: pd.DataFrame, h: int) -> None:
    """Findings, pass rates, the screen's quantities, infeasible samples, paired comparisons,
    failures per criterion and percentiles."""
    varied = [v.name for v in spec.varied]
    ctrls = list(dict.fromkeys(table["controller"]))
    rates, po = pass_rates(table), paired_outcomes(table, ctrls)
    rep.heading(h, "Findings")
    for line in findings(spec, table, rates, po):
        rep.para("- " + line)
    rep.heading(h, "Pass rate per controller and window (feasible plants, 95 % Wilson interval)")
    rep.table(pass_rate_matrix(table))
    rep.table(rates, ".3f")
    quantities = screen_quantities(table)
    if not quantities.empty:
        rep.heading(h, "Quantities the screen computed, over the samples")
        rep.table(quantities, ".4g")
    inf = infeasible_samples(table, varied)
    if not inf.empty:
        rep.heading(h, f"Infeasible samples ({len(inf)})")
        rep.table(inf, ".4g")
    if len(ctrls) > 1:
        rep.heading(h, "Paired comparison (same plants)")
        rep.para(
            "Pass/fail of each pair of controllers on the same feasible plants; the sign test asks whether the "
            "discordant plants (one passes, the other not) lean to one side more than chance would."
        )
        rep.table(po, ".3g")
        if spec.compare:
            rep.para(f"`{spec.compare}`: on how many feasible plants the first of each pair is lower.")
            rep.table(paired(table, spec.compare, ctrls), ".3g")
    rep.heading(h, "Failures per criterion (feasible plants)")
    rep.table(criterion_failures(table), ".0f")
    if spec.metrics:
        rep.heading(h, "Percentiles of the main metrics (feasible plants)")
        rep.table(percentiles(table, spec.metrics), ".4g")


def _worst_section(rep: Report, spec, table: pd.DataFrame, h: int) -> None:
    """The worst feasible sample per controller and window, with the command that reruns it."""
    varied = [v.name for v in spec.varied]
    if spec.worst:
        rows = []
        for w in windows_of(table):
            col = f"{w}/{spec.worst}"
            if col not in table:
                continue
            for (scen, ctrl), g in feasible(table).groupby(["scenario", "controller"], sort=False):
                g = g.dropna(subset=[col])
                if g.empty:
                    continue
                r = g.loc[g[col].idxmax()]
                rows.append(
                    {"scenario": scen, "window": w, "controller": ctrl, "sample": int(r["sample"]), spec.worst: float(r[col]),
                     "passed": bool(r[f"passed {w}"]), **{v: r[v] for v in varied}}
                )  # fmt: skip
        if rows:
            rep.heading(h, f"Worst feasible sample per controller and window (largest {spec.worst})")
            rep.table(pd.DataFrame(rows), ".4g")
            for k in sorted({r["sample"] for r in rows}):
                rep.para(
                    f"Rerun sample {k} alone: `helicosim sweep {spec.path} --only {k} --out out/sweep-sample-{k}`"
                )


def _ranked_metrics(spec, table: pd.DataFrame) -> list[str]:
    """The ``<window>/<metric>`` columns the sensitivity ranking covers: the compared and the
    worst-case metric in every window."""
    main = list(dict.fromkeys(m for m in (spec.compare, spec.worst) if m))
    return [f"{w}/{m}" for w in windows_of(table) for m in main]


def _sensitivity_section(rep: Report, ranking: pd.DataFrame, h: int) -> None:
    if not ranking.empty:
        rep.heading(h, "Sensitivity ranking (Spearman rank correlation, feasible plants)")
        rep.para(
            "Rank correlation of each metric with each varied quantity over the feasible samples; "
            "`most sensitive to` lists the three strongest, with their sign."
        )
        rep.table(ranking, ".2f")


def _controllers_text(spec) -> str:
    return ", ".join("the system's default (`default`)" if c is None else str(c) for c in spec.controllers)


def _params_text(spec) -> str:
    return "the system's default" if spec.params is None else f"`{spec.params}`"


def _recorded(table: pd.DataFrame) -> int:
    """The rows of runs that ran (an infeasible sample not run has a row too)."""
    return int((table["status"] != "not run").sum()) if "status" in table else len(table)


def write_summary(spec, table: pd.DataFrame, out: Path, seconds: float) -> None:
    rep = Report(f"Sweep: {spec.path.name}")
    rep.para(spec.description or "")
    rep.para(
        f"{spec.samples} samples ({spec.sampling}, seed {spec.seed}) of {len(spec.varied)} quantities; scenarios "
        f"{', '.join(f'`{s}`' for s in spec.scenarios)}; controllers {_controllers_text(spec)} "
        f"on the same samples; base parameter set {_params_text(spec)}; system `{spec.system.name}`. "
        f"{_recorded(table)} runs recorded; this invocation took {seconds:.1f} s."
    )
    write_sections(rep, spec, table, out)
    (out / "summary.md").write_text(rep.markdown())
    (out / "summary.html").write_text(rep.html())
