"""The summary of a sweep (``summary.md``, ``summary.html``, figures beside them): pass
rates with confidence intervals, percentiles of the main metrics, the paired comparison of
the controllers, the worst sample of each with the command that reruns it, and which
varied quantity each metric and each failure follows."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd

from .report import Report

Z95 = 1.959963984540054  # two-sided 95 % normal quantile


def wilson(k: int, n: int, z: float = Z95) -> tuple[float, float]:
    """Wilson score interval of a proportion k / n (95 % by default)."""
    if n == 0:
        return (math.nan, math.nan)
    p = k / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return (max(0.0, centre - half), min(1.0, centre + half))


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


def pass_rates(table: pd.DataFrame) -> pd.DataFrame:
    rows = []
    for (scen, ctrl), g in table.groupby(["scenario", "controller"], sort=False):
        n, k = len(g), int(g["passed"].sum())
        lo, hi = wilson(k, n)
        rows.append(
            {
                "scenario": scen,
                "controller": ctrl,
                "runs": n,
                "passed": k,
                "pass rate": k / n,
                "95% CI low": lo,
                "95% CI high": hi,
                "not complete": int((g["status"] != "complete").sum()),
            }
        )
    return pd.DataFrame(rows)


def criterion_failures(table: pd.DataFrame) -> pd.DataFrame:
    cols = [c for c in table.columns if c.startswith("pass ")]
    rows = []
    for (scen, ctrl), g in table.groupby(["scenario", "controller"], sort=False):
        row = {"scenario": scen, "controller": ctrl}
        row.update({c.removeprefix("pass "): int((~g[c].astype(bool)).sum()) for c in cols})
        rows.append(row)
    return pd.DataFrame(rows)


def percentiles(table: pd.DataFrame, metrics: list[str]) -> pd.DataFrame:
    rows = []
    for (scen, ctrl), g in table.groupby(["scenario", "controller"], sort=False):
        for m in metrics:
            if m not in g:
                continue
            x = g[m].dropna().to_numpy(float)
            if not len(x):
                continue
            p5, p50, p95 = np.percentile(x, [5, 50, 95])
            rows.append(
                {
                    "scenario": scen,
                    "controller": ctrl,
                    "metric": m,
                    "p5": p5,
                    "median": p50,
                    "p95": p95,
                    "max": x.max(),
                }
            )
    return pd.DataFrame(rows)


def paired(table: pd.DataFrame, metric: str, controllers: list[str]) -> pd.DataFrame:
    """For each pair of controllers: on how many samples the first has the lower metric."""
    rows = []
    for scen, g in table.groupby("scenario", sort=False):
        wide = g.pivot(index="sample", columns="controller", values=metric)
        for i, a in enumerate(controllers):
            for b in controllers[i + 1 :]:
                if a not in wide or b not in wide:
                    continue
                both = wide[[a, b]].dropna()
                n = len(both)
                k = int((both[a] < both[b]).sum())
                lo, hi = wilson(k, n)
                rows.append(
                    {
                        "scenario": scen,
                        "comparison": f"{a} < {b}",
                        "samples": n,
                        f"{a} lower": k,
                        "share": k / n if n else math.nan,
                        "95% CI low": lo,
                        "95% CI high": hi,
                        f"median {a} - {b}": float((both[a] - both[b]).median()) if n else math.nan,
                        f"median {a} / {b}": float((both[a] / both[b]).median()) if n else math.nan,
                    }
                )
    return pd.DataFrame(rows)


def sensitivity(table: pd.DataFrame, varied: list[str], metric: str) -> pd.DataFrame:
    """Spearman rank correlation of each varied quantity with ``metric``, and the failure
    rate in the lower and upper half of its sampled values, per controller."""
    rows = []
    for (scen, ctrl), g in table.groupby(["scenario", "controller"], sort=False):
        for v in varied:
            x = pd.to_numeric(g[v], errors="coerce")
            row = {"scenario": scen, "controller": ctrl, "varied": v}
            if metric in g and x.nunique() > 1:
                row[f"rank corr. with {metric}"] = float(x.rank().corr(g[metric].rank()))
            median = x.median()
            low, high = g[x <= median], g[x > median]
            row["fail rate, lower half"] = float(1 - low["passed"].mean()) if len(low) else math.nan
            row["fail rate, upper half"] = float(1 - high["passed"].mean()) if len(high) else math.nan
            rows.append(row)
    return pd.DataFrame(rows)


def sensitivity_ranking(table: pd.DataFrame, varied: list[str], metrics: list[str]) -> pd.DataFrame:
    """Spearman rank correlation of every metric with every varied quantity, per controller,
    with the quantities ranked by |correlation| (``most sensitive to``)."""
    rows = []
    for (scen, ctrl), g in table.groupby(["scenario", "controller"], sort=False):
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


def _figures(spec, table: pd.DataFrame, out: Path, sens: pd.DataFrame) -> list[tuple[Path, str]]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figs = []
    metric = spec.compare or spec.worst
    if metric is None or metric not in table:
        return figs
    ctrls = list(dict.fromkeys(table["controller"]))
    fig, ax = plt.subplots(figsize=(7, 3.6))
    data = [table[table.controller == c][metric].dropna().to_numpy(float) for c in ctrls]
    ax.boxplot(data, tick_labels=ctrls, showmeans=True)
    log = _wide(table[metric])
    if log:
        ax.set_yscale("log")
    ax.set_ylabel(metric + (" (log scale)" if log else ""))
    ax.set_title(f"{metric} over {spec.samples} samples")
    ax.grid(alpha=0.3)
    path = out / "sweep_distribution.png"
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    figs.append((path, f"Distribution of {metric} per controller (box: quartiles; triangle: mean)."))
    col = f"rank corr. with {metric}"
    if col in sens and sens[col].notna().any():
        top = sens.assign(strength=sens[col].abs()).sort_values("strength", ascending=False).iloc[0]["varied"]
        fig, ax = plt.subplots(figsize=(7, 3.6))
        for c, marker in zip(ctrls, "os^vD"):
            g = table[table.controller == c]
            ok = g["passed"].astype(bool)
            ax.scatter(pd.to_numeric(g[top])[ok], g[metric][ok], marker=marker, label=f"{c} pass", alpha=0.8)
            ax.scatter(
                pd.to_numeric(g[top])[~ok], g[metric][~ok], marker=marker, facecolors="none", edgecolors="red",
                label=f"{c} fail",
            )  # fmt: skip
        ax.set_xlabel(top)
        if log:
            ax.set_yscale("log")
        ax.set_ylabel(metric + (" (log scale)" if log else ""))
        ax.legend(fontsize=8)
        ax.grid(alpha=0.3)
        ax.set_title(f"{metric} against the quantity it follows most ({top})")
        path = out / "sweep_sensitivity.png"
        fig.tight_layout()
        fig.savefig(path, dpi=110)
        plt.close(fig)
        figs.append((path, f"{metric} against `{top}`; red rings: the sample fails a criterion."))
    return figs


def findings(spec, table: pd.DataFrame) -> list[str]:
    """Plain statements of what the numbers say (for the report's text)."""
    out = []
    rates = pass_rates(table)
    for _, r in rates.iterrows():
        out.append(
            f"{r['controller']} on {r['scenario']}: {r['passed']} of {r['runs']} samples meet every criterion "
            f"({100 * r['pass rate']:.0f} %, 95 % CI {100 * r['95% CI low']:.0f}-{100 * r['95% CI high']:.0f} %)."
        )
    ctrls = list(dict.fromkeys(table["controller"]))
    if spec.compare and len(ctrls) > 1 and spec.compare in table:
        for _, r in paired(table, spec.compare, ctrls).iterrows():
            a, b = r["comparison"].split(" < ")
            out.append(
                f"{spec.compare}: {a} is lower than {b} on {r[f'{a} lower']} of {r['samples']} paired samples "
                f"({100 * r['share']:.0f} %, 95 % CI {100 * r['95% CI low']:.0f}-{100 * r['95% CI high']:.0f} %); "
                f"median ratio {a}/{b} = {r[f'median {a} / {b}']:.3g}."
            )
    fails = criterion_failures(table)
    for _, r in fails.iterrows():
        worst = {k: v for k, v in r.items() if k not in ("scenario", "controller") and v}
        if worst:
            out.append(
                f"{r['controller']} fails "
                + ", ".join(f"{k} on {v} sample(s)" for k, v in sorted(worst.items(), key=lambda kv: -kv[1]))
                + "."
            )
    return out


def write_summary(spec, table: pd.DataFrame, out: Path, seconds: float) -> None:
    rep = Report(f"Sweep: {spec.path.name}")
    varied = [v.name for v in spec.varied]
    rep.para(spec.description or "")
    rep.para(
        f"{spec.samples} samples ({spec.sampling}, seed {spec.seed}) of {len(varied)} quantities; scenarios "
        f"{', '.join(f'`{s}`' for s in spec.scenarios)}; controllers {', '.join(map(str, spec.controllers))} "
        f"on the same samples; base parameter set `{spec.params}`; system `{spec.system.name}`. "
        f"{len(table)} runs recorded; this invocation took {seconds:.1f} s."
    )
    rep.heading(2, "Varied quantities")
    for v in spec.varied:
        rep.para("- " + _dist_text(v))
    crit = [f"`{k}` <= {b:g}" for k, b in spec.max.items()] + [f"`{k}` >= {b:g}" for k, b in spec.min.items()]
    rep.para("Criteria: " + (", ".join(crit) if crit else "none") + "; a run that does not complete fails.")
    if table.empty:
        rep.para("No run has finished yet.")
    else:
        rep.heading(2, "Findings")
        for line in findings(spec, table):
            rep.para("- " + line)
        rep.heading(2, "Pass rate per controller")
        rep.table(pass_rates(table), ".3f")
        rep.heading(2, "Failures per criterion (samples)")
        rep.table(criterion_failures(table), ".0f")
        if spec.metrics:
            rep.heading(2, "Percentiles of the main metrics")
            rep.table(percentiles(table, spec.metrics), ".4g")
        ctrls = list(dict.fromkeys(table["controller"]))
        if spec.compare and len(ctrls) > 1 and spec.compare in table:
            rep.heading(2, f"Paired comparison on {spec.compare}")
            rep.table(paired(table, spec.compare, ctrls), ".3g")
        if spec.worst and spec.worst in table:
            rep.heading(2, f"Worst sample per controller (largest {spec.worst})")
            rows = []
            for (scen, ctrl), g in table.groupby(["scenario", "controller"], sort=False):
                g = g.dropna(subset=[spec.worst])
                if g.empty:
                    continue
                w = g.loc[g[spec.worst].idxmax()]
                rows.append(
                    {
                        "scenario": scen,
                        "controller": ctrl,
                        "sample": int(w["sample"]),
                        spec.worst: float(w[spec.worst]),
                        "passed": bool(w["passed"]),
                        **{v: w[v] for v in varied},
                    }
                )
            rep.table(pd.DataFrame(rows), ".4g")
            for r in rows:
                rep.para(
                    f"Rerun {r['controller']}'s worst sample alone: "
                    f"`helicosim sweep {spec.path} --only {r['sample']} --out out/sweep-sample-{r['sample']}`"
                )
        metric = spec.compare or spec.worst
        ranking = sensitivity_ranking(table, varied, spec.metrics or ([metric] if metric else []))
        if not ranking.empty:
            rep.heading(2, "Sensitivity ranking (Spearman rank correlation)")
            rep.para(
                "Rank correlation of each metric with each varied quantity over the samples; "
                "`most sensitive to` lists the three strongest, with their sign."
            )
            rep.table(ranking, ".2f")
        sens = sensitivity(table, varied, metric) if metric else pd.DataFrame()
        if not sens.empty:
            rep.heading(2, "Where each controller fails")
            rep.para(
                f"Spearman rank correlation of each varied quantity with `{metric}`, and the share of samples "
                "failing a criterion in the lower and the upper half of its sampled values."
            )
            rep.table(sens, ".3f")
        for path, caption in _figures(spec, table, out, sens):
            rep.figure(path, caption)
    (out / "summary.md").write_text(rep.markdown())
    (out / "summary.html").write_text(rep.html())
