"""The paper's evaluation metrics (SPEC §5) computed from a recorded run.

Roles come from the system file's ``[metrics]`` table, so a third-party plant with other
names or units is measured the same way: angle columns are converted to radians through
the unit definitions their FMU declares, then reported in degrees.

Over the window (default [80, 200] s, both ends included): mean and std of |e| for
elevation (eps - eps_ref), pitch (theta - theta_d) and travel (psi - psi_ref) in degrees
(Tables IV, V); mean and std of each voltage (Table VI); max |e|; the time any voltage
spends at its limit; and the range of the adaptive gains.
"""

from __future__ import annotations

import math

import numpy as np

DEFAULT_WINDOW = (80.0, 200.0)
AXES = (("eps", "eps_ref"), ("theta", "theta_ref"), ("psi", "psi_ref"))


def compute_metrics(columns: list[str], data: np.ndarray, roles: dict,
                    to_base: dict[str, tuple[float, float]] | None = None,
                    window: tuple[float, float] | None = None, step: float = 0.01) -> dict:
    """Metrics dict (JSON-ready) for a record ``data`` with ``columns``."""
    to_base = to_base or {}
    idx = {c: i for i, c in enumerate(columns)}
    win = tuple(window or roles.get("window", DEFAULT_WINDOW))
    t = data[:, 0]
    sel = (t >= win[0] - 1e-9) & (t <= win[1] + 1e-9)
    out: dict = {"window": [float(win[0]), float(win[1])], "samples": int(sel.sum())}
    if not sel.any():
        out["note"] = "no recorded sample inside the window"
        return out

    def col(name: str) -> np.ndarray:
        f, o = to_base.get(name, (1.0, 0.0))
        return data[sel, idx[name]] * f + o

    threshold = float(roles.get("settle_threshold_deg", 1.0))
    for axis, ref in AXES:
        if axis in roles and ref in roles and roles[axis] in idx and roles[ref] in idx:
            # settling over the whole run: the time after which |e| stays within the threshold
            fa, oa = to_base.get(roles[axis], (1.0, 0.0))
            fr, orr = to_base.get(roles[ref], (1.0, 0.0))
            e_all = np.degrees(np.abs(data[:, idx[roles[axis]]] * fa + oa - data[:, idx[roles[ref]]] * fr - orr))
            out_idx = np.nonzero(e_all > threshold)[0]
            settled = t[0] if len(out_idx) == 0 else (t[out_idx[-1] + 1] if out_idx[-1] + 1 < len(t) else math.inf)
            out[f"settling_time_{axis}_s"] = float(settled) if math.isfinite(settled) else None
            e = np.degrees(np.abs(col(roles[axis]) - col(roles[ref])))
            out[f"mean_abs_e_{axis}_deg"] = float(e.mean())
            out[f"std_abs_e_{axis}_deg"] = float(e.std())
            out[f"max_abs_e_{axis}_deg"] = float(e.max())
    limit = float(roles.get("voltage_limit", math.inf))
    sat_any = np.zeros(int(sel.sum()), dtype=bool)
    for name in roles.get("voltages", []):
        if name not in idx:
            continue
        v = col(name)
        short = name.split(".")[-1]
        out[f"mean_{short}"] = float(v.mean())
        out[f"std_{short}"] = float(v.std())
        at = np.abs(v) >= limit * (1 - 1e-9)
        out[f"saturation_time_{short}_s"] = float(at.sum() * step)
        sat_any |= at
    if roles.get("voltages"):
        out["saturation_time_s"] = float(sat_any.sum() * step)
    for name in roles.get("gains", []):
        if name in idx:
            g = col(name)
            short = name.split(".")[-1]
            out[f"{short}_min"] = float(g.min())
            out[f"{short}_max"] = float(g.max())
    return out
