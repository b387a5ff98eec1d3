"""The paper study: ASTW vs PID, stabilization and figure-8 tracking with the fan gust,
on the ``rig`` and ``paper`` parameter sets; Tables IV-VI beside the paper's, Figures 5-10.

Writes ``report.md`` (with PNG figures), a self-contained ``report.html`` (figures
embedded), ``tables.csv`` and every run's results into the output folder. The verdicts
compare simulation with the paper's findings; nothing is tuned to make them hold.

This module is the one place that names the helicopter's signals for reporting; the
harness under it is generic.
"""

from __future__ import annotations

import json
import math
import shutil
import sys
import time
import tomllib
from dataclasses import fields
from pathlib import Path

import numpy as np
import pandas as pd

from helicosim.core.autopilot import ControllerParams
from helicosim.core.plant import PlantParams
from helicosim.errors import HelicosimError
from helicosim.figures import save as save_figure
from helicosim.figures import subplots
from helicosim.harness.api import strict_json
from helicosim.harness.batch import sweep_report as sr
from helicosim.harness.batch.report import Report
from helicosim.harness.batch.suite import Entry, Interrupted, run_entries
from helicosim.harness.batch.sweep import load_spec, run_sweep
from helicosim.harness.batch.sweep_checks import StaleSweepError, check_jobs
from helicosim.harness.engine.outputs import check_not_another_commands
from helicosim.harness.system.load import load_system
from helicosim.pathrule import holds_out_lock
from helicosim.paths import default_system, package_dir

PAPER_TABLES = package_dir("helicosim.scenarios") / "data" / "paper_tables.csv"
#: study label -> shipped scenario
SCENARIOS = {"stabilization": "stabilization_gust", "tracking": "tracking_gust"}
LABEL = {v: k for k, v in SCENARIOS.items()}
CONTROLLERS = ("pid", "astw")
T_GUST = 100.0
T_FIG5 = 30.0  # [s] figure 5 shows the figure-8 from here on (after the fade-in)
#: the metric that reads each cell of the paper's Tables IV-VI (``paper_tables.csv`` says why):
#: Table IV is the mean of |e|, Table V the std of the signed error e, pitch is read against 0
TABLE_IV = ["mean_abs_e_eps_deg", "mean_abs_e_theta_zero_deg", "mean_abs_e_psi_deg"]
TABLE_V = ["std_e_eps_deg", "std_e_theta_zero_deg", "std_e_psi_deg"]
TABLE_VI = ["mean_Vf", "std_Vf", "mean_Vb", "std_Vb"]
AXES = ("eps", "theta", "psi")
#: the other readings of the same quantities, reported beside the compared ones
OTHER_READINGS = [
    "mean_abs_e_theta_track_deg",
    "std_e_theta_track_deg",
    "std_abs_e_eps_deg",
    "std_abs_e_theta_zero_deg",
    "std_abs_e_psi_deg",
    "tv_Vf_per_s",
    "tv_Vb_per_s",
]
METRIC_COLS = TABLE_IV + TABLE_V + TABLE_VI + OTHER_READINGS
#: a simulated cell "agrees" with the experiment when their ratio lies within [1/2, 2]
AGREE = 2.0


def _entries(param_sets, fmus: str = "python") -> list[Entry]:
    system = default_system(fmus)
    return [
        Entry(id=f"{c}-{p}-{label}", scenario=name, system=system, controller=c, params=p)
        for p in param_sets
        for label, name in SCENARIOS.items()
        for c in CONTROLLERS
    ]


def tables(results: list[dict]) -> pd.DataFrame:
    """One row per (parameter set, controller, scenario) with the simulated metrics."""
    rows = []
    for r in results:
        rows.append(
            {
                "params": r["params"],
                "controller": r["controller"],
                "scenario": LABEL[r["scenario"]],
                **{
                    k: (r["metrics"].get(k) if r["metrics"].get(k) is not None else np.nan)
                    for k in METRIC_COLS
                },
            }
        )
    return pd.DataFrame(rows)


def verdicts(sim: pd.DataFrame, paper: pd.DataFrame, params: str) -> pd.DataFrame:
    """The paper's four findings, per scenario: do they hold in the paper and in simulation?"""
    out = []
    findings = [
        ("ASTW lower elevation error (mean abs e_eps)", "mean_abs_e_eps_deg", "astw"),
        ("ASTW lower travel error (mean abs e_psi)", "mean_abs_e_psi_deg", "astw"),
        ("PID lower pitch angle (mean abs theta, against 0)", "mean_abs_e_theta_zero_deg", "pid"),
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
            out.append(
                {
                    "scenario": scen,
                    "finding": text,
                    "paper (ASTW / PID)": f"{pp.loc['astw', col]:.4g} / {pp.loc['pid', col]:.4g}",
                    "simulation (ASTW / PID)": f"{s.loc['astw', col]:.4g} / {s.loc['pid', col]:.4g}",
                    "in paper": "holds" if holds_paper else "does not hold",
                    "in simulation": "holds" if holds_sim else "does not hold",
                }
            )
    return pd.DataFrame(out)


def within(ratio: float) -> bool:
    """Does a sim/paper ratio lie within a factor AGREE of 1?"""
    return math.isfinite(ratio) and 1.0 / AGREE <= ratio <= AGREE


def agreement(sim: pd.DataFrame, paper: pd.DataFrame, param_sets, cols, names) -> pd.DataFrame:
    """Every cell of one paper table: the experiment (the paper's rig), then per parameter set
    the simulated value and its ratio to the experiment, marked when within a factor AGREE."""
    rows = []
    for scen in SCENARIOS:
        for ctrl in ("pid", "astw"):
            pp = paper[(paper.scenario == scen) & (paper.controller == ctrl)].iloc[0]
            for c, n in zip(cols, names):
                row = {"case": f"{ctrl.upper()} + {scen}", "cell": n, "experiment": f"{float(pp[c]):.4g}"}
                for p in param_sets:
                    s = sim[(sim.params == p) & (sim.scenario == scen) & (sim.controller == ctrl)]
                    v = float(s.iloc[0][c]) if len(s) else math.nan
                    r = v / float(pp[c])
                    row[f"`{p}` sim"] = f"{v:.4g}"
                    row[f"`{p}` / exp."] = f"{r:.3g} {'✓' if within(r) else '✗'}"
                rows.append(row)
    return pd.DataFrame(rows)


def agreement_counts(sim: pd.DataFrame, paper: pd.DataFrame, param_sets) -> pd.DataFrame:
    """Per parameter set: how many cells of Tables IV-V (24) and VI (16) lie within AGREE."""
    rows = []
    for p in param_sets:
        row = {"set": p}
        for label, cols in (("Tables IV-V (errors)", TABLE_IV + TABLE_V), ("Table VI (voltages)", TABLE_VI)):
            n = ok = 0
            for scen in SCENARIOS:
                for ctrl in ("pid", "astw"):
                    s = sim[(sim.params == p) & (sim.scenario == scen) & (sim.controller == ctrl)]
                    pp = paper[(paper.scenario == scen) & (paper.controller == ctrl)].iloc[0]
                    for c in cols:
                        n += 1
                        ok += bool(len(s)) and within(float(s.iloc[0][c]) / float(pp[c]))
            row[label] = f"{ok} of {n}"
        rows.append(row)
    return pd.DataFrame(rows)


def other_readings(sim: pd.DataFrame, param_sets) -> pd.DataFrame:
    """The readings the comparison does not use, per run, beside the compared pitch reading."""
    cols = ["mean_abs_e_theta_zero_deg"] + OTHER_READINGS
    return sim[sim.params.isin(list(param_sets))][["params", "controller", "scenario", *cols]].reset_index(
        drop=True
    )


def _mark(ax) -> None:
    ax.axvline(T_GUST, color="tab:red", ls=":", lw=1.0)


def _figure5(dfs: dict, params: str, save) -> None:
    """Figure 5: the figure-8 in the (psi, eps) plane."""
    deg = np.degrees
    fig, ax = subplots(figsize=(6, 4.5))
    ref = dfs[("astw", "tracking")]
    w = ref["time"] >= T_FIG5
    ax.plot(
        deg(ref["scenario.psi_ref"][w]), deg(ref["scenario.eps_ref"][w]), "k--", lw=1.2, label="reference"
    )
    for c, col in (("astw", "tab:blue"), ("pid", "tab:orange")):
        d = dfs[(c, "tracking")]
        w = d["time"] >= T_FIG5
        ax.plot(deg(d["plant.psi"][w]), deg(d["plant.eps"][w]), color=col, lw=0.8, label=c.upper())
    ax.set_xlabel("travel psi [deg]")
    ax.set_ylabel("elevation eps [deg]")
    ax.set_title(f"Figure 5 ({params}): figure-8 tracking, t >= {T_FIG5:.0f} s")
    ax.legend()
    ax.grid(alpha=0.3)
    save(
        fig,
        f"fig5_{params}.png",
        f"Figure 5, `{params}` set: the (psi, eps) figure-8 for t >= {T_FIG5:.0f} s (after the "
        "take-off and the 20 s fade-in), reference (dashed) and achieved by ASTW and PID.",
    )


def _time_figure(d, c: str, s: str, num: int, params: str, save) -> None:
    """Figures 6, 7, 9, 10: the angles against their references and the two voltages."""
    deg = np.degrees
    t = d["time"]
    fig, axes = subplots(5, 1, figsize=(8, 10.5), sharex=True)
    axes[0].plot(t, deg(d["scenario.eps_ref"]), "k--", lw=1, label="eps_d")
    axes[0].plot(t, deg(d["plant.eps"]), lw=0.8, label="eps")
    axes[1].plot(t, deg(d["controller.theta_d"]), "k--", lw=1, label="theta_d")
    axes[1].plot(t, deg(d["plant.theta"]), lw=0.8, label="theta")
    axes[2].plot(t, deg(d["scenario.psi_ref"]), "k--", lw=1, label="psi_d")
    axes[2].plot(t, deg(d["plant.psi"]), lw=0.8, label="psi")
    axes[3].plot(t, d["controller.Vf"], lw=0.6, color="tab:green", label="V_f")
    axes[4].plot(t, d["controller.Vb"], lw=0.6, color="tab:purple", label="V_b")
    labels = ("elevation [deg]", "pitch [deg]", "travel [deg]", "front V_f [V]", "back V_b [V]")
    for ax, lab in zip(axes, labels):
        ax.set_ylabel(lab)
        ax.legend(
            loc="upper left", bbox_to_anchor=(1.005, 1.0), borderaxespad=0.0, fontsize=8
        )  # beside the trace
        ax.grid(alpha=0.3)
        _mark(ax)
    axes[-1].set_xlabel("time [s]")
    fig.suptitle(f"Figure {num} ({params}): {c.upper()}, {s}; gust from {T_GUST:.0f} s (red)")
    save(
        fig,
        f"fig{num}_{params}.png",
        f"Figure {num}, `{params}` set: {c.upper()} {s} - angles against references "
        f"and the two motor voltages (one panel each); the dotted red line marks the gust "
        f"at {T_GUST:.0f} s.",
    )


def _figure8(d, params: str, save) -> None:
    """Figure 8: the ASTW's adaptive gains during tracking."""
    fig, axes = subplots(3, 1, figsize=(8, 6), sharex=True)
    for ax, gain in zip(axes, ("alpha_psi", "alpha_eps", "alpha_theta")):
        ax.plot(d["time"], d[f"controller.{gain}"], lw=0.8)
        ax.set_ylabel(gain)
        ax.grid(alpha=0.3)
        _mark(ax)
    axes[-1].set_xlabel("time [s]")
    fig.suptitle(f"Figure 8 ({params}): ASTW gains during tracking; gust at {T_GUST:.0f} s (red)")
    save(
        fig,
        f"fig8_{params}.png",
        f"Figure 8, `{params}` set: adaptive gains alpha_psi, alpha_eps, alpha_theta (ASTW, tracking).",
    )


#: the paper's figure number of each time-series figure
FIGURE_NUMBERS = {
    ("astw", "tracking"): 6,
    ("pid", "tracking"): 7,
    ("astw", "stabilization"): 9,
    ("pid", "stabilization"): 10,
}


def figures(results: list[dict], out: Path, params: str) -> list[tuple[str, str]]:
    """Figures 5-10 for one parameter set; returns (file, caption) pairs."""
    dfs = {
        (r["controller"], LABEL[r["scenario"]]): pd.read_csv(Path(r["out"]) / "results.csv")
        for r in results
        if r["params"] == params and r.get("out")
    }
    made = []

    def save(fig, name, caption):
        save_figure(fig, out / name, dpi=100)
        made.append((name, caption))

    _figure5(dfs, params, save)
    for (c, s), num in FIGURE_NUMBERS.items():
        _time_figure(dfs[(c, s)], c, s, num, params, save)
    _figure8(dfs[("astw", "tracking")], params, save)
    return made


def hover_voltages(params: str) -> tuple[float, float]:
    """Static hover voltages (V_f, V_b) at eps = theta = 0 from the set's thrust map.

    Each motor carries half of the gravity torque: F = G / (2 L_a), with G = g (M_h L_a -
    M_w L_w) (2); linear map (1) V = F / K_F; quadratic map F = K_F2 V|V|, the back motor
    scaled by thrust_ratio_b.
    """

    doc = tomllib.loads((package_dir("helicosim.systems") / "params" / f"{params}.toml").read_text())
    known = {f.name for f in fields(PlantParams)}
    p = PlantParams(**{k: v for k, v in doc.get("plant", {}).items() if k in known})
    force = p.G / (2.0 * p.L_a)
    if p.K_F2 > 0.0:
        return math.sqrt(force / p.K_F2), math.sqrt(force / (p.K_F2 * p.thrust_ratio_b))
    return force / p.K_F, force / (p.K_F * p.thrust_ratio_b)


def calibrated_values() -> pd.DataFrame:
    """Every value the `calibrated` set changes from `rig`: kind (physical / controller
    tuning / tied), the `rig` value and the fitted one."""
    folder = package_dir("helicosim.systems") / "params"
    rig = tomllib.loads((folder / "rig.toml").read_text())
    cal = tomllib.loads((folder / "calibrated.toml").read_text())

    spec = tomllib.loads((package_dir("helicosim.scenarios") / "calibration.toml").read_text())
    tied = {k: f"tied: {t.get('factor', 1.0):g} x {t['to']}" for k, t in spec.get("tied", {}).items()}
    defaults = {"plant": PlantParams(), "controller": ControllerParams()}
    rows = []
    for comp, values in cal.items():
        for name, v in values.items():
            before = rig.get(comp, {}).get(name, getattr(defaults[comp], name, None))
            if before == v:
                continue
            kind = tied.get(f"{comp}.{name}", "physical" if comp == "plant" else "controller tuning")
            rows.append({"parameter": f"{comp}.{name}", "kind": kind, "rig": before, "calibrated": v})
    return pd.DataFrame(rows)


ROBUSTNESS = "robustness.toml"  # the shipped sweep of the study's robustness section


def robustness_sweep(out: Path, jobs: int | None) -> Path:
    """Run (or resume) the shipped robustness sweep into ``out``; a folder left by another
    version of the specification is replaced. Returns the folder."""

    spec = package_dir("helicosim.scenarios") / ROBUSTNESS
    marker = out / "sweep.json"
    if marker.is_file():
        try:
            digest = json.loads(marker.read_text()).get("digest")
        except json.JSONDecodeError:
            digest = None
        if digest != load_spec(spec).digest:
            shutil.rmtree(out)
    try:
        code = run_sweep(spec, out=out, jobs=jobs, progress=False)
    except StaleSweepError:  # its finished runs were made from other FMUs or scenarios
        shutil.rmtree(out)
        code = run_sweep(spec, out=out, jobs=jobs, progress=False)
    if code:
        raise HelicosimError(f"the robustness sweep stopped (exit {code}); rerun to resume it")
    return out


def robustness_verdicts(table: pd.DataFrame) -> list[str]:
    """One statement per variant (its pass rate over feasible plants, all windows) and one per
    pair with PID, stated as a difference only where the exact sign test supports it (p < 0.05)."""

    rates = sr.pass_rates(table)
    rates = rates[rates["window"] == "all windows"]
    out = []
    for _, r in rates.iterrows():
        out.append(
            f"`{r['controller']}` ({r['scenario']}): meets every criterion in every window on {r['passed']} of "
            f"{r['feasible runs']} feasible plants ({100 * r['pass rate']:.0f} %, 95 % CI "
            f"{100 * r['95% CI low']:.0f}-{100 * r['95% CI high']:.0f} %); "
            f"{r['infeasible (left out)']} infeasible plants left out."
        )
    ctrls = list(dict.fromkeys(table["controller"]))
    po = sr.paired_outcomes(table, ctrls)
    if po.empty:
        return out
    for _, r in po[(po["window"] == "all windows") & (po["second"] == "pid")].iterrows():
        a, na, nb, p = r["first"], r["only first"], r["only second"], r["sign test p"]
        if p < 0.05:
            verdict = f"`{a}` is more robust than PID" if na > nb else f"PID is more robust than `{a}`"
        else:
            verdict = f"no difference in robustness between `{a}` and PID can be claimed"
        out.append(
            f"`{a}` against PID, paired on {r['samples']} plants: only `{a}` passes on {na}, only PID on {nb} "
            f"(exact sign test p = {p:.2g}): {verdict}."
        )
    for a, b in ((x, y) for i, x in enumerate(ctrls) for y in ctrls[i + 1 :]):
        if sr.identical(table, a, b):
            out.append(
                f"`{a}` and `{b}` fly every plant identically: the setting that tells them apart never acts on "
                "this distribution, so the sweep says nothing about it."
            )
    return out


def retuning_finding(table: pd.DataFrame) -> str | None:
    """What the retuned gains change against Table II's, stated only where the paired sign
    test between the two supports a difference (p < 0.05)."""

    po = sr.paired_outcomes(table, ["astw", "astw-retuned"])
    if po.empty:
        return None
    r = po[po["window"] == "all windows"].iloc[0]
    if not (r["sign test p"] < 0.05 and r["only second"] > r["only first"]):
        return None
    return (
        f"The retuned gains pass on {r['only second']} plants where Table II's fail, and fail on "
        f"{r['only first']} where Table II's pass (sign test p = {r['sign test p']:.2g}). This is a finding "
        "about Table II's gains read in SI units, not a defect of the implementation: with c_alpha = 0.1 on "
        "travel and pitch and lambda_theta = 1, the band |sigma| < mu = 0.1 rad/s lets up to mu / lambda_theta "
        "= 5.7 deg of pitch error pass without adapting, so the gust transient builds up before the gains "
        "react. c_alpha = 1 and lambda_theta = 3 (1.9 deg) is a departure from the paper, named as such."
    )


def robustness_section(rep: Report, folder: Path, out: Path) -> None:
    """The robustness sweep: the verdict per controller variant, then the sweep's own sections
    (bands, protections, windows and criteria, feasibility, pass rates, paired outcomes)."""

    spec = load_spec(package_dir("helicosim.scenarios") / ROBUSTNESS)
    table = pd.read_parquet(folder / "sweep.parquet")
    rep.heading(2, "Robustness over a distribution of flyable plants")
    rep.para(
        f"{spec.description} {spec.samples} plants ({spec.sampling}, seed {spec.seed}), each flown by every "
        f"controller variant (the native FMUs). `astw` is Table II literally; `astw-robust` adds the "
        f"saturation-aware adaptation and the differential-priority allocation; `astw-retuned` uses "
        f"c_alpha(psi, theta) = 1 and lambda_theta = 3, a departure from Table II; `pid` is Table III "
        f"with its integral clamp. Specification `helicosim/scenarios/{ROBUSTNESS}`; every run in "
        f"`{folder.name}/sweep.parquet`, the full summary in `{folder.name}/summary.html`."
    )
    rep.heading(3, "Verdict per variant")
    for line in robustness_verdicts(table):
        rep.para("- " + line)
    finding = retuning_finding(table)
    if finding:
        rep.para(finding)
    sr.write_sections(rep, spec, table, out, level=3, prefix="robustness_")


def _check_arguments(jobs: int | None, param_sets, fmus: str) -> None:
    """Bad --jobs or --params are input errors, found before anything runs."""
    check_jobs(jobs)  # the robustness sweep's limit, before the tables run
    known = load_system(default_system(fmus)).parameter_sets
    unknown = [p for p in param_sets if p not in known]
    if unknown:
        raise HelicosimError(
            f"--params {' '.join(unknown)}: not a parameter set of the shipped system "
            f"(known: {', '.join(known)})"
        )
    twice = sorted({p for p in param_sets if list(param_sets).count(p) > 1})
    if twice:
        raise HelicosimError(f"--params: {' '.join(twice)} given twice")


def _run_all(entries: list[Entry], runs: Path, jobs: int | None) -> list[dict] | int:
    """The study's runs; an exit code when they were interrupted (130) or one failed (1)."""
    done: list[dict] = []

    def progress(r: dict) -> None:
        done.append(r)
        print(f"  [{len(done)}/{len(entries)}] {r['id']}: {r['status']}", file=sys.stderr)

    try:
        results = run_entries(entries, runs, jobs, progress=progress)
    except Interrupted as exc:
        runs.mkdir(parents=True, exist_ok=True)
        (runs / "suite.json").write_text(strict_json({"interrupted": True, "entries": exc.results}))
        print(
            f"helicosim: study interrupted: {len(exc.results)} of {len(entries)} runs recorded in "
            f"{runs / 'suite.json'}; no report written",
            file=sys.stderr,
        )
        return 130
    bad = [r for r in results if r["status"] != "complete"]
    if bad:
        for r in bad:
            print(f"helicosim: study run {r['id']} {r['status']}: {r['message']}", file=sys.stderr)
        return 1
    return results


def _introduction(param_sets) -> Report:
    """The report's title, what it simulates, and its parameter sets."""
    rep = Report("helicosim study: adaptive super-twisting vs PID on the 3-DOF helicopter")
    rep.para(
        "Simulated counterpart of the paper's Section 4: take-off from the lower stop, then "
        "stabilization or the figure-8, with the fan gust from 100 s. Metrics over "
        "t in [80, 200] s. Paper values are the experimental Tables IV-VI "
        "(`helicosim/scenarios/data/paper_tables.csv`)."
    )
    rep.heading(2, "The parameter sets")
    rep.para(
        "`paper` is Table I literally (linear thrust, no friction, ideal sensors, no motor lag): the "
        "model the controller is designed on. `rig` adds the rig's non-idealities from the literature "
        "(encoders, viscous friction, pendulum offset, quadratic thrust, motor mismatch and lag). "
        "`calibrated` is `rig` with the values `helicosim calibrate` fitted to the paper's tracking "
        "experiments (`helicosim/scenarios/calibration.toml`; the stabilization rows are held out as "
        "validation, so their agreement below is a test of the fit, not part of it). Its fitted "
        "values are of two kinds, kept apart: physical plant parameters, and controller tuning that "
        "the paper leaves open (the Fig. 4 filter has no value in the paper; the units of Table II's "
        "gains are ambiguous). The controller tuning applies to the `calibrated` runs only; the "
        "`paper` and `rig` runs use Table II and Table III as printed."
    )
    if "calibrated" in param_sets:
        rep.table(calibrated_values(), ".4g")
    return rep


def _voltages(rep: Report, sim: pd.DataFrame, param_sets) -> None:
    """Why the parameter sets need different voltages: static hover against the runs."""
    rep.heading(2, "Why the parameter sets need different voltages")
    hover = {p: hover_voltages(p) for p in param_sets}
    measured = {
        p: (sim[sim.params == p].mean_Vf.mean(), sim[sim.params == p].mean_Vb.mean()) for p in param_sets
    }
    rep.para(
        "Table VI's voltages depend on the thrust map, not on the controller. The `paper` set uses "
        "the paper's linear map (1), F = K_F V with K_F = 0.1188 N/V (Table I); holding the arm "
        "level then takes F = G / (2 L_a) per motor with G = g (M_h L_a - M_w L_w) = 0.6108 N.m, "
        "i.e. about 3.9 V. The rig in the paper hovers near 10.6-11.6 V (its Table VI), so Table "
        "I's K_F cannot be the rig's thrust constant at hover. The `rig` set uses the quadratic "
        "map F = K_F2 V|V| (Brentari et al.) with the back motor at 0.92 of the front, which hovers "
        "near 11 V: compare its mean voltages, not the `paper` set's, with Table VI. Static hover "
        "voltages from each set's parameters, and the mean over the study's runs; the runs' V_f "
        "and V_b part from the static values because the fan gust's pitch torque (from 100 s, "
        "inside the metric window) is balanced by a voltage difference between the motors:"
    )
    rep.table(
        pd.DataFrame(
            [
                {
                    "set": p,
                    "hover V_f [V]": hover[p][0],
                    "hover V_b [V]": hover[p][1],
                    "mean V_f in runs [V]": measured[p][0],
                    "mean V_b in runs [V]": measured[p][1],
                }
                for p in param_sets
            ]
        ),
        ".2f",
    )


def _agreement(rep: Report, sim: pd.DataFrame, paper: pd.DataFrame, param_sets) -> None:
    """Tables IV-VI against the experiment, cell by cell, and the other readings."""
    rep.heading(2, "Agreement with the experiment, cell by cell")
    rep.para(
        "Which reading each paper cell is compared with: Table IV is the mean of |e|, as its caption "
        "says; Table V is the standard deviation of the signed error e (its caption: 'standard "
        "deviation of ... error', not of its absolute value); the pitch cells are the pitch angle "
        "against 0 (`theta_zero`), because the paper defines no pitch reference and finds that 'PID "
        "induces lower pitch angle'. The pitch loop's tracking error theta - theta_d (`theta_track`) "
        f"and the std of |e| are shown below beside it. A cell agrees when sim / paper lies within "
        f"[1/{AGREE:g}, {AGREE:g}] (marked ✓)."
    )
    rep.table(agreement_counts(sim, paper, param_sets))
    names_err = [f"{a}" for a in AXES]
    rep.heading(3, "Table IV - mean of |e| [deg] (pitch: |theta| against 0)")
    rep.table(agreement(sim, paper, param_sets, TABLE_IV, names_err))
    rep.heading(3, "Table V - std of e [deg] (pitch: theta against 0)")
    rep.table(agreement(sim, paper, param_sets, TABLE_V, names_err))
    rep.heading(3, "Table VI - voltages [V]")
    rep.table(agreement(sim, paper, param_sets, TABLE_VI, ("mean Vf", "std Vf", "mean Vb", "std Vb")))
    rep.heading(3, "The other readings")
    rep.para(
        "`theta_track` is theta - theta_d, the pitch loop's own tracking error; `std_abs_e` is the std "
        "of |e|, which differs from Table V's reading wherever e changes sign; `tv_V*_per_s` is the "
        "total variation of a voltage per second [V/s], a chattering index: Table VI's std does not "
        "tell a slow swing from a fast ripple of the same size."
    )
    rep.table(other_readings(sim, param_sets), ".3g")


def _provenance(rep: Report, results: list[dict], runs: Path, param_sets, t0: float) -> None:
    """The FMUs, scenarios and versions the study ran on, and its wall time."""
    man = json.loads((Path(results[0]["out"]) / "manifest.json").read_text())
    prov = [
        {
            "item": f"{comp} FMU",
            "value": f"`{Path(info['fmu']).name}` (FMI {info.get('fmi_version', '?')}, "
            f"{info.get('generation_tool', '?')}) sha256 `{info['sha256'][:16]}...` guid `{info['guid']}`",
        }
        for comp, info in man["components"].items()
    ]
    for label, name in SCENARIOS.items():
        m = json.loads((runs / f"astw-{param_sets[0]}-{label}" / "manifest.json").read_text())
        prov.append(
            {"item": f"scenario {label}", "value": f"`{name}` sha256 `{m['scenario']['sha256'][:16]}...`"}
        )
    prov += [{"item": k, "value": str(v)} for k, v in man["versions"].items()]
    prov.append({"item": "wall time", "value": f"{time.perf_counter() - t0:.1f} s"})
    rep.heading(2, "Provenance")
    rep.table(pd.DataFrame(prov))


@holds_out_lock  # one study at a time writes into a folder; a file as --out is refused first
def run_study(
    out: Path = Path("out/study"),
    jobs: int | None = None,
    param_sets=("paper", "rig", "calibrated"),
    fmus: str = "python",
    robustness: bool = True,
) -> int:
    """The paper study on the shipped system with the FMU variant ``fmus`` (python | native |
    fmi3), and (``robustness``) the shipped robustness sweep on the native FMUs."""
    t0 = time.perf_counter()
    out = Path(out)
    runs = out / "runs"
    _check_arguments(jobs, param_sets, fmus)
    check_not_another_commands(out, None)
    entries = _entries(param_sets, fmus)
    print(
        f"study: {len(entries)} runs of 200 s (ASTW, PID x stabilization, tracking x "
        f"{', '.join(param_sets)}) ...",
        file=sys.stderr,
    )
    results = _run_all(entries, runs, jobs)
    if isinstance(results, int):
        return results
    sim = tables(results)
    sim.to_csv(out / "tables.csv", index=False)
    paper = pd.read_csv(PAPER_TABLES, comment="#")
    rep = _introduction(param_sets)
    _voltages(rep, sim, param_sets)
    _agreement(rep, sim, paper, param_sets)
    for p in param_sets:
        rep.heading(2, f"Parameter set `{p}`")
        rep.heading(3, "Does the paper's finding hold in simulation?")
        rep.table(verdicts(sim, paper, p))
        for name, caption in figures(results, out, p):
            rep.figure(out / name, caption)
    if robustness:
        print(f"study: the robustness sweep ({ROBUSTNESS}) ...", file=sys.stderr)
        robustness_section(rep, robustness_sweep(out / "robustness", jobs), out)
    _provenance(rep, results, runs, param_sets, t0)
    (out / "report.md").write_text(rep.markdown() + "\n")
    (out / "report.html").write_text(rep.html())
    print(
        f"report written to {out / 'report.md'} and {out / 'report.html'} ({time.perf_counter() - t0:.0f} s)",
        file=sys.stderr,
    )
    return 0
