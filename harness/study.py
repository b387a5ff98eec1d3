"""The paper study: ASTW vs PID, stabilization and figure-8 tracking with the fan gust,
on the ``rig`` and ``paper`` parameter sets; Tables IV-VI beside the paper's, Figures 5-10.

Writes ``report.md`` (with PNG figures), ``tables.csv`` and every run's results into the
output folder. The verdicts compare simulation with the paper's findings; nothing is tuned
to make them hold.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd

from .suite import Entry, run_entries

ROOT = Path(__file__).resolve().parent.parent
PAPER_TABLES = Path(__file__).resolve().parent / "data" / "paper_tables.csv"
SYSTEM = ROOT / "systems" / "closed_loop.toml"
SCENARIOS = {"stabilization": ROOT / "scenarios" / "stabilization_gust.csv",
             "tracking": ROOT / "scenarios" / "tracking_gust.csv"}
T_GUST = 100.0
METRIC_COLS = ["mean_abs_e_eps_deg", "mean_abs_e_theta_deg", "mean_abs_e_psi_deg",
               "std_abs_e_eps_deg", "std_abs_e_theta_deg", "std_abs_e_psi_deg",
               "mean_Vf", "std_Vf", "mean_Vb", "std_Vb"]


def _entries(param_sets) -> list[Entry]:
    return [Entry(id=f"{c}-{p}-{s}", csv=csv, system=SYSTEM, controller=c, params=p)
            for p in param_sets for s, csv in SCENARIOS.items() for c in ("pid", "astw")]


def tables(results: list[dict]) -> pd.DataFrame:
    """One row per (parameter set, controller, scenario) with the simulated metrics."""
    rows = []
    for r in results:
        c, p, s = r["id"].split("-")
        rows.append({"params": p, "controller": c, "scenario": s,
                     **{k: r["metrics"].get(k, np.nan) for k in METRIC_COLS}})
    return pd.DataFrame(rows)


def verdicts(sim: pd.DataFrame, paper: pd.DataFrame, params: str) -> pd.DataFrame:
    """The paper's four findings, per scenario: do they hold in the paper and in simulation?"""
    out = []
    findings = [
        ("ASTW lower elevation error (mean abs e_eps)", "mean_abs_e_eps_deg", "astw"),
        ("ASTW lower travel error (mean abs e_psi)", "mean_abs_e_psi_deg", "astw"),
        ("PID lower pitch error (mean abs e_theta)", "mean_abs_e_theta_deg", "pid"),
        ("ASTW lower voltage spread (std V_f)", "std_Vf", "astw"),
        ("ASTW lower voltage spread (std V_b)", "std_Vb", "astw"),
    ]
    for scen in SCENARIOS:
        s = sim[(sim.params == params) & (sim.scenario == scen)].set_index("controller")
        pp = paper[paper.scenario == scen].set_index("controller")
        for text, col, winner in findings:
            other = "pid" if winner == "astw" else "astw"
            holds_paper = pp.loc[winner, col] < pp.loc[other, col]
            holds_sim = s.loc[winner, col] < s.loc[other, col]
            out.append({"scenario": scen, "finding": text,
                        "paper (ASTW / PID)": f"{pp.loc['astw', col]:.4g} / {pp.loc['pid', col]:.4g}",
                        "simulation (ASTW / PID)": f"{s.loc['astw', col]:.4g} / {s.loc['pid', col]:.4g}",
                        "in paper": "holds" if holds_paper else "does not hold",
                        "in simulation": "holds" if holds_sim else "does not hold"})
    return pd.DataFrame(out)


def _md_table(df: pd.DataFrame, floatfmt=".4f") -> str:
    cols = list(df.columns)
    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    for _, row in df.iterrows():
        cells = [format(v, floatfmt) if isinstance(v, float) else str(v) for v in row]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _side_by_side(sim: pd.DataFrame, paper: pd.DataFrame, params: str, cols, names) -> pd.DataFrame:
    rows = []
    for scen in SCENARIOS:
        for ctrl in ("pid", "astw"):
            s = sim[(sim.params == params) & (sim.scenario == scen) & (sim.controller == ctrl)].iloc[0]
            pp = paper[(paper.scenario == scen) & (paper.controller == ctrl)].iloc[0]
            row = {"case": f"{ctrl.upper()} + {scen}"}
            for c, n in zip(cols, names):
                row[f"{n} sim"] = float(s[c])
                row[f"{n} paper"] = float(pp[c])
            rows.append(row)
    return pd.DataFrame(rows)


def figures(results: list[dict], out: Path, params: str) -> list[tuple[str, str]]:
    """Figures 5-10 for one parameter set; returns (file, caption) pairs."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    dfs = {r["id"]: pd.read_csv(Path(r["out"]) / "results.csv") for r in results
           if r["id"].split("-")[1] == params and r.get("out")}
    made = []
    deg = np.degrees

    def mark(ax):
        ax.axvline(T_GUST, color="tab:red", ls=":", lw=1.0)

    def save(fig, name, caption):
        fig.tight_layout()
        fig.savefig(out / name, dpi=100)
        plt.close(fig)
        made.append((name, caption))

    # Figure 5: the figure-8 in the (psi, eps) plane
    fig, ax = plt.subplots(figsize=(6, 4.5))
    any_df = dfs[f"astw-{params}-tracking"]
    w = any_df["time"] >= 30
    ax.plot(deg(any_df["scenario.psi_ref"][w]), deg(any_df["scenario.eps_ref"][w]), "k--", lw=1.2, label="reference")
    for c, col in (("astw", "tab:blue"), ("pid", "tab:orange")):
        d = dfs[f"{c}-{params}-tracking"]
        w = d["time"] >= 30
        ax.plot(deg(d["plant.psi"][w]), deg(d["plant.eps"][w]), color=col, lw=0.8, label=c.upper())
    ax.set_xlabel("travel psi [deg]")
    ax.set_ylabel("elevation eps [deg]")
    ax.set_title(f"Figure 5 ({params}): figure-8 tracking, t >= 30 s")
    ax.legend()
    ax.grid(alpha=0.3)
    save(fig, f"fig5_{params}.png",
         f"Figure 5, `{params}` set: the (psi, eps) figure-8, reference (dashed) and achieved by ASTW and PID.")

    numbers = {("astw", "tracking"): 6, ("pid", "tracking"): 7, ("astw", "stabilization"): 9, ("pid", "stabilization"): 10}
    for (c, s), num in numbers.items():
        d = dfs[f"{c}-{params}-{s}"]
        t = d["time"]
        fig, axes = plt.subplots(4, 1, figsize=(8, 9), sharex=True)
        axes[0].plot(t, deg(d["scenario.eps_ref"]), "k--", lw=1, label="eps_d")
        axes[0].plot(t, deg(d["plant.eps"]), lw=0.8, label="eps")
        axes[1].plot(t, deg(d["controller.theta_d"]), "k--", lw=1, label="theta_d")
        axes[1].plot(t, deg(d["plant.theta"]), lw=0.8, label="theta")
        axes[2].plot(t, deg(d["scenario.psi_ref"]), "k--", lw=1, label="psi_d")
        axes[2].plot(t, deg(d["plant.psi"]), lw=0.8, label="psi")
        axes[3].plot(t, d["controller.Vf"], lw=0.6, label="V_f")
        axes[3].plot(t, d["controller.Vb"], lw=0.6, label="V_b")
        for ax, lab in zip(axes, ("elevation [deg]", "pitch [deg]", "travel [deg]", "voltage [V]")):
            ax.set_ylabel(lab)
            ax.legend(loc="upper right", fontsize=8)
            ax.grid(alpha=0.3)
            mark(ax)
        axes[-1].set_xlabel("time [s]")
        fig.suptitle(f"Figure {num} ({params}): {c.upper()}, {s}; gust from {T_GUST:.0f} s (red)")
        save(fig, f"fig{num}_{params}.png",
             f"Figure {num}, `{params}` set: {c.upper()} {s} - angles against references "
             f"and motor voltages; the dotted red line marks the gust at {T_GUST:.0f} s.")

    d = dfs[f"astw-{params}-tracking"]
    fig, axes = plt.subplots(3, 1, figsize=(8, 6), sharex=True)
    for ax, gain in zip(axes, ("alpha_psi", "alpha_eps", "alpha_theta")):
        ax.plot(d["time"], d[f"controller.{gain}"], lw=0.8)
        ax.set_ylabel(gain)
        ax.grid(alpha=0.3)
        mark(ax)
    axes[-1].set_xlabel("time [s]")
    fig.suptitle(f"Figure 8 ({params}): ASTW gains during tracking; gust at {T_GUST:.0f} s (red)")
    save(fig, f"fig8_{params}.png",
         f"Figure 8, `{params}` set: adaptive gains alpha_psi, alpha_eps, alpha_theta (ASTW, tracking).")
    return made


def run_study(out: Path = Path("out/study"), jobs: int | None = None,
              param_sets=("rig", "paper")) -> int:
    t0 = time.perf_counter()
    out = Path(out)
    runs = out / "runs"
    entries = _entries(param_sets)
    print(f"study: {len(entries)} runs of 200 s (ASTW, PID x stabilization, tracking x "
          f"{', '.join(param_sets)}) ...", file=sys.stderr)
    done = []
    results = run_entries(entries, runs, jobs, progress=lambda r: (done.append(r), print(
        f"  [{len(done)}/{len(entries)}] {r['id']}: {r['status']}", file=sys.stderr)))
    bad = [r for r in results if r["status"] != "complete"]
    if bad:
        for r in bad:
            print(f"helicosim: study run {r['id']} {r['status']}: {r['message']}", file=sys.stderr)
        return 1
    sim = tables(results)
    sim.to_csv(out / "tables.csv", index=False)
    paper = pd.read_csv(PAPER_TABLES, comment="#")
    lines = ["# helicosim study: adaptive super-twisting vs PID on the 3-DOF helicopter", "",
             "Simulated counterpart of the paper's Section 4: take-off from the lower stop, then "
             "stabilization or the figure-8, with the fan gust from 100 s. Metrics over "
             "t in [80, 200] s. Paper values are the experimental Tables IV-VI "
             "(`harness/data/paper_tables.csv`).", ""]
    for p in param_sets:
        lines += [f"## Parameter set `{p}`", ""]
        lines += ["### Table IV - mean of abs(e) [deg]", "",
                  _md_table(_side_by_side(sim, paper, p, METRIC_COLS[0:3], ("eps", "theta", "psi"))), ""]
        lines += ["### Table V - std of abs(e) [deg]", "",
                  _md_table(_side_by_side(sim, paper, p, METRIC_COLS[3:6], ("eps", "theta", "psi"))), ""]
        lines += ["### Table VI - voltages [V]", "",
                  _md_table(_side_by_side(sim, paper, p, METRIC_COLS[6:10], ("mean Vf", "std Vf", "mean Vb", "std Vb")), ".2f"), ""]
        lines += ["### Does the paper's finding hold in simulation?", "",
                  _md_table(verdicts(sim, paper, p)), ""]
        for name, caption in figures(results, out, p):
            lines += [f"![{caption}]({name})", "", f"*{caption}*", ""]
    man = json.loads((Path(results[0]["out"]) / "manifest.json").read_text())
    lines += ["## Provenance", "",
              "| item | value |", "|---|---|"]
    for comp, info in man["components"].items():
        lines.append(f"| {comp} FMU | `{Path(info['fmu']).name}` sha256 `{info['sha256'][:16]}...` guid `{info['guid']}` |")
    for name, csv in SCENARIOS.items():
        m = json.loads((runs / f"astw-{param_sets[0]}-{name}" / "manifest.json").read_text())
        lines.append(f"| scenario {name} | `{csv.name}` sha256 `{m['scenario']['sha256'][:16]}...` |")
    for k, v in man["versions"].items():
        lines.append(f"| {k} | {v} |")
    lines.append(f"| wall time | {time.perf_counter() - t0:.1f} s |")
    (out / "report.md").write_text("\n".join(lines) + "\n")
    print(f"report written to {out / 'report.md'} ({time.perf_counter() - t0:.0f} s)", file=sys.stderr)
    return 0
