"""Analytic definitions of the paper's scenarios (SPEC §5).

Each scenario is a function of time returning the reference inputs (with their first and
second derivatives) and the disturbance torques. ``generate.py`` samples them into the
CSV files the harness runs.

- take-off (all scenarios): eps_d rises from -27.5 deg to 0 over [0, 10] s along the
  quintic smoothstep s(u) = 10u^3 - 15u^4 + 6u^5, u = t/10; psi_d = 0;
- ``stabilization``: then eps_d = psi_d = 0;
- ``tracking``: for t >= 10 s, eps_d = w 10 deg sin(2 pi (t-10)/40), psi_d = w 40 deg
  sin(2 pi (t-10)/20), w = s((t-10)/20): a figure-8 in the (psi, eps) plane faded in;
- ``gust``: from 100 s, F_theta = 0.01 N.m r(t), F_psi = 0.08 N.m r(t), r = s((t-100)/0.5);
- ``turbulent``: the gust plus band-limited noise (sum of sines with seeded phases).
"""

from __future__ import annotations

import math
import random

DEG = math.pi / 180.0
EPS_START = -27.5 * DEG
T_TAKEOFF = 10.0
T_FADE = 20.0
T_GUST = 100.0
T_GUST_RISE = 0.5
TURBULENCE_SEED = 20120917


def smoothstep(u: float) -> tuple[float, float, float]:
    """s(u) = 10u^3 - 15u^4 + 6u^5 clamped to [0, 1], with s'(u) and s''(u)."""
    if u <= 0.0:
        return 0.0, 0.0, 0.0
    if u >= 1.0:
        return 1.0, 0.0, 0.0
    s = u**3 * (10.0 - 15.0 * u + 6.0 * u * u)
    ds = 30.0 * u * u * (1.0 - u) ** 2
    dds = 60.0 * u * (1.0 - u) * (1.0 - 2.0 * u)
    return s, ds, dds


def takeoff(t: float) -> tuple[float, float, float]:
    """eps_d and derivatives for the take-off from the lower stop [rad, rad/s, rad/s2]."""
    s, ds, dds = smoothstep(t / T_TAKEOFF)
    a = -EPS_START
    return EPS_START + a * s, a * ds / T_TAKEOFF, a * dds / T_TAKEOFF**2


def _faded_sine(t: float, amplitude: float, period: float) -> tuple[float, float, float]:
    """w(t) A sin(2 pi (t - 10)/P) and its two derivatives, w = s((t - 10)/20)."""
    if t <= T_TAKEOFF:
        return 0.0, 0.0, 0.0
    w, dw, ddw = smoothstep((t - T_TAKEOFF) / T_FADE)
    dw, ddw = dw / T_FADE, ddw / T_FADE**2
    om = 2.0 * math.pi / period
    ph = om * (t - T_TAKEOFF)
    f, df, ddf = amplitude * math.sin(ph), amplitude * om * math.cos(ph), -amplitude * om * om * math.sin(ph)
    return w * f, dw * f + w * df, ddw * f + 2.0 * dw * df + w * ddf


def gust(t: float) -> tuple[float, float]:
    """(F_theta, F_psi) [N.m] of the fan gust."""
    r = smoothstep((t - T_GUST) / T_GUST_RISE)[0]
    return 0.01 * r, 0.08 * r


class Turbulence:
    """Band-limited noise (0.05-2 Hz, 24 sines) with phases from a documented seed."""

    def __init__(self, seed: int = TURBULENCE_SEED, n: int = 24):
        rng = random.Random(seed)
        self.components = [
            (0.05 + 1.95 * rng.random(), 2.0 * math.pi * rng.random(), 2.0 * math.pi * rng.random())
            for _ in range(n)
        ]
        self.scale = 1.0 / math.sqrt(n / 2.0)

    def __call__(self, t: float) -> tuple[float, float]:
        a = sum(math.sin(2 * math.pi * f * t + p1) for f, p1, _ in self.components) * self.scale
        b = sum(math.sin(2 * math.pi * f * t + p2) for f, _, p2 in self.components) * self.scale
        return a, b


def scenario(name: str, with_gust: bool = True):
    """Return ``f(t) -> dict`` of scenario inputs for 'stabilization', 'tracking' or 'turbulent'."""
    if name not in ("stabilization", "tracking", "turbulent"):
        raise ValueError(f"unknown scenario {name!r}")
    turb = Turbulence() if name == "turbulent" else None
    figure8 = name in ("tracking", "turbulent")

    def f(t: float) -> dict:
        e, de, dde = takeoff(t)
        p, dp, ddp = 0.0, 0.0, 0.0
        if figure8:
            e8 = _faded_sine(t, 10.0 * DEG, 40.0)
            p, dp, ddp = _faded_sine(t, 40.0 * DEG, 20.0)
            e, de, dde = e + e8[0], de + e8[1], dde + e8[2]
        F_theta, F_psi = gust(t) if (with_gust or turb) else (0.0, 0.0)
        if turb is not None and t >= T_GUST:
            a, b = turb(t)
            F_theta += 0.003 * a * smoothstep((t - T_GUST) / T_GUST_RISE)[0]
            F_psi += 0.02 * b * smoothstep((t - T_GUST) / T_GUST_RISE)[0]
        return {
            "eps_ref": e,
            "eps_ref_dot": de,
            "eps_ref_ddot": dde,
            "psi_ref": p,
            "psi_ref_dot": dp,
            "psi_ref_ddot": ddp,
            "F_eps": 0.0,
            "F_theta": F_theta,
            "F_psi": F_psi,
        }

    return f
