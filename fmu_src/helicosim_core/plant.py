"""Quanser 3-DOF tandem helicopter: rigid-body dynamics with the rig's non-idealities.

Standard library only, so the plant FMU runs in whatever Python a host tool embeds.

Equations (paper numbering; SPEC §1 fixes the gravity sign of (2))::

    J_eps   eps''   = -G cos(eps) + L_a cos(theta) u1 + F_eps - r_eps eps'            (2)
    J_theta theta'' =  L_h u2 + F_theta - r_theta theta' - M_h g d_theta cos(eps) sin(theta)  (3)
    J_psi   psi''   =  L_a cos(eps) sin(theta) u1 + F_psi - r_psi psi'                 (4)
    u1 = F_f + F_b,  u2 = F_f - F_b                                                    (5)
    F  = K_F V  (1), or F = K_F2 V|V| when the quadratic thrust map is on
    G  = g (M_h L_a - M_w L_w)

With Table I values G = +0.6108 N.m: the helicopter side is the heavier one, so with the
motors off the arm falls (eps'' = -0.590 rad/s^2 at eps = 0).

State x = (eps, eps', theta, theta', psi, psi', V_f_motor, V_b_motor) [rad, rad/s, V].
The two motor states follow the saturated commands through a first-order lag tau_m;
with tau_m = 0 they equal the saturated commands (no lag).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace

TWO_PI = 2.0 * math.pi
DEG = math.pi / 180.0
#: the most RK4 substeps one communication step may take (100 s at the default h_int =
#: 1 ms); a longer step is refused instead of running for hours
MAX_SUBSTEPS = 100_000


@dataclass(frozen=True)
class PlantParams:
    """Plant parameters; field names are the FMU parameter names (SPEC §3).

    Defaults are the ``paper`` set: Table I, every non-ideality off.
    """

    K_F: float = 0.1188  # [N/V] propeller force-thrust constant (1), Table I
    K_F2: float = 0.0  # [N/V2] quadratic thrust F = K_F2 V|V|; 0 = linear (1)
    thrust_ratio_b: float = 1.0  # [1] back motor thrust / front motor thrust (mismatch)
    g: float = 9.81  # [m/s2] gravity
    M_h: float = 1.426  # [kg] helicopter body mass
    M_w: float = 1.87  # [kg] counterweight mass
    L_a: float = 0.660  # [m] travel axis to helicopter body
    L_w: float = 0.470  # [m] travel axis to counterweight
    L_h: float = 0.178  # [m] pitch axis to each motor
    J_eps: float = 1.0348  # [kg.m2] inertia about the elevation axis
    J_theta: float = 0.0451  # [kg.m2] inertia about the pitch axis
    J_psi: float = 1.0348  # [kg.m2] inertia about the travel axis
    V_max: float = 24.0  # [V] motor voltage limit (symmetric)
    eps_min: float = -27.5 * DEG  # [rad] lower elevation stop
    eps_max: float = 30.0 * DEG  # [rad] upper elevation stop
    theta_min: float = -45.0 * DEG  # [rad] pitch stop
    theta_max: float = 45.0 * DEG  # [rad] pitch stop
    r_eps: float = 0.0  # [N.m.s/rad] viscous friction, elevation
    r_theta: float = 0.0  # [N.m.s/rad] viscous friction, pitch
    r_psi: float = 0.0  # [N.m.s/rad] viscous friction, travel
    d_theta: float = 0.0  # [m] pitch pendulum offset
    tau_m: float = 0.0  # [s] motor time constant; 0 = no lag
    encoder_counts_eps: int = 0  # [1] counts/rev of the elevation encoder; 0 = ideal
    encoder_counts_theta: int = 0  # [1] counts/rev of the pitch encoder; 0 = ideal
    encoder_counts_psi: int = 0  # [1] counts/rev of the travel encoder; 0 = ideal
    h_int: float = 1e-3  # [s] largest internal RK4 substep
    eps0: float = -27.5 * DEG  # [rad] initial elevation (resting on the lower stop)
    theta0: float = 0.0  # [rad] initial pitch
    psi0: float = 0.0  # [rad] initial travel

    @property
    def G(self) -> float:
        """Gravity torque coefficient G = g (M_h L_a - M_w L_w) [N.m]."""
        return self.g * (self.M_h * self.L_a - self.M_w * self.L_w)

    def check(self) -> None:
        """Raise ``ValueError`` naming the first physically meaningless parameter."""
        positive = ("g", "M_h", "L_a", "L_h", "J_eps", "J_theta", "J_psi", "V_max", "h_int")
        for name in positive:
            value = getattr(self, name)
            if not (value > 0.0 and math.isfinite(value)):
                raise ValueError(f"parameter {name} = {value!r} must be finite and > 0")
        nonneg = (
            "K_F",
            "K_F2",
            "thrust_ratio_b",
            "M_w",
            "L_w",
            "r_eps",
            "r_theta",
            "r_psi",
            "tau_m",
            "encoder_counts_eps",
            "encoder_counts_theta",
            "encoder_counts_psi",
        )
        for name in nonneg:
            value = getattr(self, name)
            if not (value >= 0.0 and math.isfinite(value)):
                raise ValueError(f"parameter {name} = {value!r} must be finite and >= 0")
        if not self.d_theta == self.d_theta:
            raise ValueError("parameter d_theta is NaN")
        if not self.eps_min < self.eps_max:
            raise ValueError("parameter eps_min must be below eps_max")
        if not self.theta_min < self.theta_max:
            raise ValueError("parameter theta_min must be below theta_max")
        if not (self.eps_min <= self.eps0 <= self.eps_max):
            raise ValueError(f"parameter eps0 = {self.eps0!r} lies outside the elevation stops")
        if not (self.theta_min <= self.theta0 <= self.theta_max):
            raise ValueError(f"parameter theta0 = {self.theta0!r} lies outside the pitch stops")

    @classmethod
    def from_mapping(cls, values: dict) -> PlantParams:
        """Build from a {name: value} mapping (e.g. a parameter-set file); unknown names raise."""
        known = {f.name: f.type for f in fields(cls)}
        unknown = sorted(set(values) - set(known))
        if unknown:
            raise KeyError(f"unknown plant parameter(s): {', '.join(unknown)}")
        return replace(cls(), **values)


def quantize(angle: float, counts: int) -> float:
    """Encoder reading of ``angle`` [rad]: nearest multiple of 2*pi/counts; counts = 0 is ideal."""
    if counts <= 0:
        return angle
    q = TWO_PI / counts
    return q * math.floor(angle / q + 0.5)


def thrust(p: PlantParams, voltage: float) -> float:
    """Propeller thrust [N] for a motor voltage [V]: (1), or the quadratic map if K_F2 > 0."""
    if p.K_F2 > 0.0:
        return p.K_F2 * voltage * abs(voltage)
    return p.K_F * voltage


def saturate(value: float, limit: float) -> float:
    return limit if value > limit else (-limit if value < -limit else value)


class HeliPlant:
    """The 3-DOF helicopter integrated by fixed-step RK4 with internal substeps.

    Inputs are held constant over each call of :meth:`advance` (zero-order hold, as an FMI
    co-simulation slave receives them).
    """

    N_STATE = 8

    def __init__(self, params: PlantParams | None = None):
        self.p = params or PlantParams()
        self.p.check()
        self.reset()

    def reset(self) -> None:
        p = self.p
        self.x = [p.eps0, 0.0, p.theta0, 0.0, p.psi0, 0.0, 0.0, 0.0]
        self.Vf = self.Vb = 0.0  # [V] voltage commands
        self.F_eps = self.F_theta = self.F_psi = 0.0  # [N.m] disturbance torques

    # -- model ---------------------------------------------------------------------
    def accelerations(self, x: list[float], Vf: float, Vb: float) -> tuple[float, float, float]:
        """(eps'', theta'', psi'') [rad/s2] of (2)-(4) for state x and motor voltages [V]."""
        p = self.p
        eps, deps, th, dth, dpsi = x[0], x[1], x[2], x[3], x[5]
        Ff = thrust(p, Vf)
        Fb = p.thrust_ratio_b * thrust(p, Vb)
        u1 = Ff + Fb  # (5)
        u2 = Ff - Fb  # (5)
        ce, st = math.cos(eps), math.sin(th)
        dd_eps = (-p.G * ce + p.L_a * math.cos(th) * u1 + self.F_eps - p.r_eps * deps) / p.J_eps  # (2)
        dd_th = (
            p.L_h * u2 + self.F_theta - p.r_theta * dth - p.M_h * p.g * p.d_theta * ce * st
        ) / p.J_theta  # (3)
        dd_psi = (p.L_a * ce * st * u1 + self.F_psi - p.r_psi * dpsi) / p.J_psi  # (4)
        return dd_eps, dd_th, dd_psi

    def derivatives(self, x: list[float]) -> list[float]:
        p = self.p
        Vf_cmd = saturate(self.Vf, p.V_max)
        Vb_cmd = saturate(self.Vb, p.V_max)
        if p.tau_m > 0.0:
            Vf, Vb = x[6], x[7]
            dVf = (Vf_cmd - Vf) / p.tau_m
            dVb = (Vb_cmd - Vb) / p.tau_m
        else:
            Vf, Vb, dVf, dVb = Vf_cmd, Vb_cmd, 0.0, 0.0
        dd_eps, dd_th, dd_psi = self.accelerations(x, Vf, Vb)
        deps, dth = x[1], x[3]
        # Hard stops: resting on a stop while pushed into it, the arm does not move.
        if x[0] <= p.eps_min and deps <= 0.0 and dd_eps < 0.0:
            deps, dd_eps = 0.0, 0.0
        elif x[0] >= p.eps_max and deps >= 0.0 and dd_eps > 0.0:
            deps, dd_eps = 0.0, 0.0
        if x[2] <= p.theta_min and dth <= 0.0 and dd_th < 0.0:
            dth, dd_th = 0.0, 0.0
        elif x[2] >= p.theta_max and dth >= 0.0 and dd_th > 0.0:
            dth, dd_th = 0.0, 0.0
        return [deps, dd_eps, dth, dd_th, x[5], dd_psi, dVf, dVb]

    def _clamp_stops(self, x: list[float]) -> None:
        """Clamp positions to the stops; the velocity into a stop is set to zero."""
        p = self.p
        if x[0] < p.eps_min:
            x[0], x[1] = p.eps_min, max(x[1], 0.0)
        elif x[0] > p.eps_max:
            x[0], x[1] = p.eps_max, min(x[1], 0.0)
        if x[2] < p.theta_min:
            x[2], x[3] = p.theta_min, max(x[3], 0.0)
        elif x[2] > p.theta_max:
            x[2], x[3] = p.theta_max, min(x[3], 0.0)

    def initialize(self) -> None:
        """Make the motor states consistent with the current commands (call before stepping)."""
        p = self.p
        self._clamp_stops(self.x)
        if p.tau_m > 0.0:
            self.x[6] = saturate(self.Vf, p.V_max)
            self.x[7] = saturate(self.Vb, p.V_max)

    def advance(self, h: float) -> None:
        """Integrate over one communication interval of length h [s] by RK4 substeps.

        The substeps are the classic RK4 of :meth:`derivatives` (stages k1..k4, then
        x + dt/6 (k1 + 2 k2 + 2 k3 + k4), then the stops clamped), written out on scalar
        locals: the same operations in the same order, so the same numbers, at a fraction
        of the cost of the list form.
        """
        if not h > 0.0:
            raise ValueError(f"step size {h!r} must be > 0")
        p = self.p
        if not h / p.h_int - 1e-9 <= MAX_SUBSTEPS:
            raise ValueError(
                f"step size {h!r} s needs more than {MAX_SUBSTEPS} RK4 substeps of at most "
                f"h_int = {p.h_int!r} s: take shorter communication steps"
            )
        n = max(1, math.ceil(h / p.h_int - 1e-9))
        dt = h / n
        hdt = 0.5 * dt
        dt6 = dt / 6.0
        f = self._derivative_function()
        eps_min, eps_max, th_min, th_max = p.eps_min, p.eps_max, p.theta_min, p.theta_max
        e, de, th, dth, ps, dps, vf, vb = self.x
        for _ in range(n):
            a0, a1, a2, a3, a4, a5, a6, a7 = f(e, de, th, dth, dps, vf, vb)
            b0, b1, b2, b3, b4, b5, b6, b7 = f(
                e + hdt * a0, de + hdt * a1, th + hdt * a2, dth + hdt * a3, dps + hdt * a5, vf + hdt * a6,
                vb + hdt * a7,
            )  # fmt: skip
            c0, c1, c2, c3, c4, c5, c6, c7 = f(
                e + hdt * b0, de + hdt * b1, th + hdt * b2, dth + hdt * b3, dps + hdt * b5, vf + hdt * b6,
                vb + hdt * b7,
            )  # fmt: skip
            d0, d1, d2, d3, d4, d5, d6, d7 = f(
                e + dt * c0, de + dt * c1, th + dt * c2, dth + dt * c3, dps + dt * c5, vf + dt * c6,
                vb + dt * c7,
            )  # fmt: skip
            e = e + dt6 * (a0 + 2.0 * b0 + 2.0 * c0 + d0)
            de = de + dt6 * (a1 + 2.0 * b1 + 2.0 * c1 + d1)
            th = th + dt6 * (a2 + 2.0 * b2 + 2.0 * c2 + d2)
            dth = dth + dt6 * (a3 + 2.0 * b3 + 2.0 * c3 + d3)
            ps = ps + dt6 * (a4 + 2.0 * b4 + 2.0 * c4 + d4)
            dps = dps + dt6 * (a5 + 2.0 * b5 + 2.0 * c5 + d5)
            vf = vf + dt6 * (a6 + 2.0 * b6 + 2.0 * c6 + d6)
            vb = vb + dt6 * (a7 + 2.0 * b7 + 2.0 * c7 + d7)
            # the stops (_clamp_stops)
            if e < eps_min:
                e, de = eps_min, max(de, 0.0)
            elif e > eps_max:
                e, de = eps_max, min(de, 0.0)
            if th < th_min:
                th, dth = th_min, max(dth, 0.0)
            elif th > th_max:
                th, dth = th_max, min(dth, 0.0)
        self.x = [e, de, th, dth, ps, dps, vf, vb]

    def _derivative_function(self):
        """:meth:`derivatives` for the inputs now held, as a function of scalars:
        ``f(eps, eps', theta, theta', psi', V_f motor, V_b motor)`` -> the 8 derivatives.
        Same operations in the same order as :meth:`derivatives` and :meth:`accelerations`."""
        p = self.p
        Vf_cmd = saturate(self.Vf, p.V_max)
        Vb_cmd = saturate(self.Vb, p.V_max)
        lag, tau = p.tau_m > 0.0, p.tau_m
        quad, k2, kf, ratio = p.K_F2 > 0.0, p.K_F2, p.K_F, p.thrust_ratio_b
        mG, L_a, L_h, J_eps, J_th, J_psi = -p.G, p.L_a, p.L_h, p.J_eps, p.J_theta, p.J_psi
        r_eps, r_th, r_psi = p.r_eps, p.r_theta, p.r_psi
        pend = p.M_h * p.g * p.d_theta
        F_eps, F_th, F_psi = self.F_eps, self.F_theta, self.F_psi
        eps_min, eps_max, th_min, th_max = p.eps_min, p.eps_max, p.theta_min, p.theta_max
        cos, sin = math.cos, math.sin

        def f(e, de, th, dth, dps, vf, vb):
            if lag:
                Vf, Vb = vf, vb
                dvf = (Vf_cmd - vf) / tau
                dvb = (Vb_cmd - vb) / tau
            else:
                Vf, Vb, dvf, dvb = Vf_cmd, Vb_cmd, 0.0, 0.0
            if quad:
                Ff = k2 * Vf * abs(Vf)
                Fb = ratio * (k2 * Vb * abs(Vb))
            else:
                Ff = kf * Vf
                Fb = ratio * (kf * Vb)
            u1 = Ff + Fb  # (5)
            u2 = Ff - Fb  # (5)
            ce, st = cos(e), sin(th)
            dd_e = (mG * ce + L_a * cos(th) * u1 + F_eps - r_eps * de) / J_eps  # (2)
            dd_th = (L_h * u2 + F_th - r_th * dth - pend * ce * st) / J_th  # (3)
            dd_psi = (L_a * ce * st * u1 + F_psi - r_psi * dps) / J_psi  # (4)
            if e <= eps_min and de <= 0.0 and dd_e < 0.0:
                de, dd_e = 0.0, 0.0
            elif e >= eps_max and de >= 0.0 and dd_e > 0.0:
                de, dd_e = 0.0, 0.0
            if th <= th_min and dth <= 0.0 and dd_th < 0.0:
                dth, dd_th = 0.0, 0.0
            elif th >= th_max and dth >= 0.0 and dd_th > 0.0:
                dth, dd_th = 0.0, 0.0
            return de, dd_e, dth, dd_th, dps, dd_psi, dvf, dvb

        return f

    # -- outputs -------------------------------------------------------------------
    def outputs(self) -> dict[str, float]:
        """Output ports of SPEC §3: true angles and rates, encoder readings."""
        p, x = self.p, self.x
        return {
            "eps": x[0],
            "theta": x[2],
            "psi": x[4],
            "eps_dot": x[1],
            "theta_dot": x[3],
            "psi_dot": x[5],
            "eps_meas": quantize(x[0], p.encoder_counts_eps),
            "theta_meas": quantize(x[2], p.encoder_counts_theta),
            "psi_meas": quantize(x[4], p.encoder_counts_psi),
        }
