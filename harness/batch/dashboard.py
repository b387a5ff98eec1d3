"""The suite's HTML dashboard: ``index.html`` (one row per entry, its verdict and failures)
and one page per entry (``<entry>.html``: every criterion with its numbers, the metric table
against the baseline's metrics and bounds, and each baseline signal over its baseline and
tube, below it the difference from the baseline with the tube's half-widths and where it
left the tube). Every page is one self-contained file (figures embedded as PNG)."""

from __future__ import annotations

import base64
import html
import io
from pathlib import Path

import numpy as np

from helicosim import figures
from helicosim.harness.batch import baseline as baselines_
from helicosim.harness.batch import criteria, tubes

_STYLE = """
body { font-family: system-ui, sans-serif; max-width: 72em; margin: 2em auto; padding: 0 1em;
       color: #222; line-height: 1.45; }
h1 { border-bottom: 2px solid #446; padding-bottom: .2em; }
h2 { margin-top: 2em; border-bottom: 1px solid #ccd; }
table { border-collapse: collapse; margin: .5em 0 1.5em; font-size: .9em; }
th { background: #446; color: #fff; padding: .35em .7em; text-align: left; }
td { padding: .3em .7em; border-bottom: 1px solid #dde; vertical-align: top; }
td.num { text-align: right; font-variant-numeric: tabular-nums; }
.PASS { color: #185c18; font-weight: bold; } .FAIL { color: #a00; font-weight: bold; }
.WARN { color: #a60; font-weight: bold; } .SKIP { color: #666; }
figure { margin: 1em 0 2em; } figure img { max-width: 100%; border: 1px solid #ddd; }
figcaption { font-style: italic; color: #555; }
code { background: #f0f0f4; padding: 0 .25em; border-radius: 3px; }
"""


def _page(title: str, body: str) -> str:
    return (
        f'<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8"><title>{html.escape(title)}</title>'
        f"<style>{_STYLE}</style></head>\n<body>\n{body}\n</body></html>\n"
    )


def _e(x) -> str:
    return html.escape(str(x))


def _verdict(r: dict) -> str:
    if r["failures"]:
        return "FAIL"
    return "WARN" if r.get("warnings") else "PASS"


def _table(head: list[str], rows: list[list[str]], numeric: frozenset[int] | set[int] = frozenset()) -> str:
    th = "".join(f"<th>{_e(h)}</th>" for h in head)
    body = "".join(
        "<tr>"
        + "".join(f'<td class="num">{c}</td>' if i in numeric else f"<td>{c}</td>" for i, c in enumerate(row))
        + "</tr>"
        for row in rows
    )
    return f"<table><tr>{th}</tr>{body}</table>"


def write_dashboard(results: list[dict], entries: list, manifest, folder: Path) -> Path:
    """Write ``index.html`` and one page per entry into ``folder``; returns the index."""
    folder.mkdir(parents=True, exist_ok=True)
    by_id = {e.id: e for e in entries}
    rows = []
    for r in results:
        v = _verdict(r)
        notes = "<br>".join(_e(f) for f in r["failures"][:3])
        if len(r["failures"]) > 3:
            notes += f"<br>… {len(r['failures']) - 3} more"
        rows.append(
            [
                f'<a href="{_e(r["id"])}.html">{_e(r["id"])}</a>',
                f'<span class="{v}">{v}</span>',
                _e(r["scenario"]),
                _e(r["controller"]),
                _e(r["params"]),
                notes,
            ]
        )
        (folder / f"{r['id']}.html").write_text(_entry_page(r, by_id.get(r["id"]), manifest))
    failed = sum(bool(r["failures"]) for r in results)
    body = (
        f"<h1>Suite {_e(manifest.path.name)}</h1>"
        f"<p>{len(results)} entries, {failed} failed. Baselines: <code>{_e(manifest.baselines)}</code>.</p>"
        + _table(["entry", "result", "scenario", "controller", "params", "failures"], rows)
    )
    index = folder / "index.html"
    index.write_text(_page(f"Suite {manifest.path.name}", body))
    return index


def _entry_page(r: dict, entry, manifest) -> str:
    v = _verdict(r)
    parts = [
        f'<h1>{_e(r["id"])}: <span class="{v}">{v}</span></h1>',
        f'<p><a href="index.html">all entries</a> · scenario <code>{_e(r["scenario"])}</code>, controller '
        f"<code>{_e(r['controller'])}</code>, parameters <code>{_e(r['params'])}</code>, run {_e(r['status'])}"
        + (f": {_e(r['message'])}" if r.get("message") else "")
        + "</p>",
    ]
    if r.get("accepted"):
        parts.append("<p>This run was accepted as the entry's baseline.</p>")
    base = None
    if entry is not None and entry.baselines is not None:
        try:
            base = baselines_.read_baseline(entry.baselines, entry.id)
        except baselines_.BaselineError as exc:
            parts.append(f'<p class="FAIL">{_e(exc)}</p>')
    if base is not None:
        prod = base.manifest.get("produced_by", {})
        fmus = ", ".join(
            f"{_e(n)} <code>{_e(c.get('fmu'))}</code> sha256 <code>{_e(str(c.get('sha256'))[:12])}</code>"
            for n, c in prod.get("components", {}).items()
        )
        parts.append(
            f"<p>Baseline accepted {_e(base.manifest.get('accepted'))} by helicosim "
            f"{_e(prod.get('harness_version'))}: {fmus}.</p>"
        )
    crit_rows = []
    for c in [*r.get("bounds", []), *r.get("checks", [])]:
        cv = "PASS" if c["ok"] else "FAIL" if c["severity"] == "fail" else "WARN"
        crit_rows.append(
            [_e(c["name"]), _e(c["severity"]), f'<span class="{cv}">{cv}</span>', _e(c["message"])]
        )
    listed = {f"{c['name']}: {c['message']}" for c in r.get("checks", [])}
    listed |= {b["message"] for b in r.get("bounds", [])}
    for f in r["failures"]:
        if f not in listed:
            crit_rows.append(["(entry)", "fail", '<span class="FAIL">FAIL</span>', _e(f)])
    parts.append("<h2>Criteria</h2>" + _table(["criterion", "severity", "result", "numbers"], crit_rows))
    bounds = {}
    if entry is not None:
        bounds = {
            **{k: f"<= {v:g}" for k, v in entry.max.items()},
            **{k: f">= {v:g}" for k, v in entry.min.items()},
        }
    base_metrics = base.manifest.get("metrics", {}) if base is not None else {}
    m_rows = []
    for k, val in r.get("metrics", {}).items():
        if not isinstance(val, (int, float)) or isinstance(val, bool):
            continue
        bv = base_metrics.get(k)
        m_rows.append(
            [
                _e(k),
                f"{val:.6g}",
                f"{bv:.6g}" if isinstance(bv, (int, float)) else "-",
                f"{val - bv:.3g}" if isinstance(bv, (int, float)) else "-",
                _e(bounds.get(k, "")),
            ]
        )
    if m_rows:
        parts.append(
            "<h2>Metrics</h2>"
            + _table(["metric", "run", "baseline", "run - baseline", "bound"], m_rows, {1, 2, 3})
        )
    if base is not None and r.get("out"):
        parts.append("<h2>Signals</h2>")
        parts += _figures(r, entry, base)
    return _page(f"{r['id']}: {v}", "\n".join(parts))


def _figures(r: dict, entry, base) -> list[str]:
    import pandas as pd  # noqa: PLC0415 (lazy: pandas, only for the figures)

    csv = Path(r["out"]) / "results.csv"
    if not csv.is_file():
        return [f"<p>no record at <code>{_e(csv)}</code></p>"]
    run = pd.read_csv(csv)
    t_run = run["time"].to_numpy()
    units = None
    tube_of: dict[str, criteria.Criterion] = {}
    for leaf in criteria.leaves(entry.checks):
        if leaf.kind == "tube" and leaf.signal not in tube_of:
            tube_of[leaf.signal] = leaf
    if any(c.unit for c in tube_of.values()):
        units = criteria.UnitTable(entry.system)
    out = []
    for name in base.columns[1:]:
        if name not in run.columns:
            out.append(f"<p>{_e(name)}: not in the run's record</p>")
            continue
        c = tube_of.get(name)
        factor, offset = units.convert(name, c.unit) if (units is not None and c is not None) else (1.0, 0.0)
        unit = (c.unit if c is not None and c.unit else base.manifest.get("units", {}).get(name, "")) or ""
        t = base.time
        ref = factor * base.signal(name) + offset
        y = factor * tubes.on_grid(t, t_run, run[name].to_numpy()) + offset
        fig, (ax1, ax2) = figures.subplots(2, 1, figsize=(9, 5), sharex=True, height_ratios=[2, 1])
        ax1.plot(t, ref, color="0.55", lw=2.2, label="baseline")
        ax1.plot(t, y, color="tab:blue", lw=0.9, label="run")
        caption = f"{name} [{unit}]: the run over its baseline"
        err = y - ref
        ax2.plot(t, err, color="tab:blue", lw=0.9, label="run - baseline")
        if c is not None:
            sel = np.ones(len(t), dtype=bool) if c.window is None else (t >= c.window[0]) & (t <= c.window[1])
            p = c.params
            res = tubes.tube_check(t[sel], ref[sel], t[sel], y[sel], p["abs"], p["rel"], p["dt"])
            ax1.fill_between(t[sel], res.lower, res.upper, color="tab:green", alpha=0.25, label="tube")
            ax2.fill_between(
                t[sel],
                res.lower - ref[sel],
                res.upper - ref[sel],
                color="tab:green",
                alpha=0.25,
                label="tube",
            )
            if not res.ok:
                bad = res.distance > 0
                ax1.plot(t[sel][bad], y[sel][bad], "x", color="tab:red", ms=3, label="outside")
                ax2.plot(t[sel][bad], err[sel][bad], "x", color="tab:red", ms=3)
                for ax in (ax1, ax2):
                    ax.axvline(res.first_exit, color="tab:red", lw=0.8, ls="--")
                caption += (
                    f", its tube ({c.name}); it left the tube at t = {res.first_exit:g} s, largest "
                    f"distance {res.worst_distance:.4g} {unit} at t = {res.worst_time:g} s"
                )
            else:
                caption += f", inside its tube ({c.name})"
        ax1.set_ylabel(f"{name} [{unit}]")
        ax2.set_ylabel(f"difference [{unit}]")
        ax2.set_xlabel("time [s]")
        ax1.legend(loc="best", fontsize=8)
        for ax in (ax1, ax2):
            ax.grid(alpha=0.3)
        buf = io.BytesIO()
        figures.save(fig, buf, dpi=90)
        data = base64.b64encode(buf.getvalue()).decode("ascii")
        out.append(
            f'<figure><img alt="{_e(caption)}" src="data:image/png;base64,{data}">'
            f"<figcaption>{_e(caption)}</figcaption></figure>"
        )
    return out
