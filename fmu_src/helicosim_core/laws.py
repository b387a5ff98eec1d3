"""Per-axis control laws of the autopilot: adaptive super-twisting (ASTW) and PID.

Every law speaks one interface, :class:`AxisLaw`. Per sample the autopilot calls
:meth:`AxisLaw.output` with the tracking error e = x - x_d [rad] and its rate [rad/s];
the law returns its *acceleration demand* a [rad/s2] (the part of (24) in brackets,
without the feed-forward x_d''), and then :meth:`AxisLaw.commit` advances the law's
state by one sample, holding the integrator if the autopilot asks (saturation).
A new law subclasses :class:`AxisLaw`; the autopilot needs no change.
"""

from __future__ import annotations

import math

# alpha within this relative distance of alpha_m counts as alpha_m in (21): in exact
# arithmetic alpha returns to alpha_m exactly, and the branch must not depend on how the
# importer rounds its communication steps (t_k+1 - t_k differs from h in the last bits).
ALPHA_ROUNDOFF = 1e-9


def sgn(x: float) -> float:
    """Sign with sgn(0) = 0 (SPEC §2)."""
    return 1.0 if x > 0.0 else (-1.0 if x < 0.0 else 0.0)


class AxisLaw:
    """Interface of a per-axis law. Diagnostics: ``sigma`` [rad/s], ``alpha`` [1]."""

    sigma: float = 0.0
    alpha: float = 0.0

    def reset(self) -> None:
        raise NotImplementedError

    def output(self, e: float, e_dot: float) -> float:
        """Acceleration demand [rad/s2] from the error e [rad] and its rate [rad/s]."""
        raise NotImplementedError

    def integrator_direction(self) -> float:
        """Sign of the change the pending integrator update makes to the output (0 = none)."""
        raise NotImplementedError

    def commit(self, T_e: float, hold_integrator: bool, hold_gain_increase: bool = False) -> None:
        """Advance the law's state by one sample of length T_e [s].

        hold_integrator: leave the integrator as it is (a motor saturates in its direction);
        hold_gain_increase: no adaptive gain may grow in this sample (laws without one ignore it).
        """
        raise NotImplementedError


class ASTW(AxisLaw):
    """Adaptive-gain super-twisting law (20)-(21) on the sliding variable (22), explicit Euler.

    sigma = e' + lam e                                                       (22)
    w     = -alpha |sigma|^(1/2) sgn(sigma) + z                              (20), (25)
    z    <- z - T_e (beta/2) sgn(sigma),  beta = c_beta alpha                (20), (21)
    alpha<- alpha + T_e c_alpha sgn(|sigma| - mu)  if alpha > alpha_m
            alpha + T_e alpha_m                    otherwise                 (21)

    The acceleration demand is w - lam e', the bracket of (24) without x_d''.
    The test alpha > alpha_m ignores roundoff (``ALPHA_ROUNDOFF``). With
    ``hold_gain_increase`` (the autopilot's saturation-aware adaptation, not in the paper) an
    update of (21) that would raise alpha is skipped; one that lowers it is made.

    Parameters: lam [1/s], c_alpha [1/s], c_beta [1], mu [rad/s], alpha_m [1].
    """

    def __init__(self, lam: float, c_alpha: float, c_beta: float, mu: float, alpha_m: float):
        for name, v in (
            ("lam", lam),
            ("c_alpha", c_alpha),
            ("c_beta", c_beta),
            ("mu", mu),
            ("alpha_m", alpha_m),
        ):
            if not (v > 0.0 and math.isfinite(v)):
                raise ValueError(f"ASTW parameter {name} = {v!r} must be finite and > 0")
        self.lam, self.c_alpha, self.c_beta, self.mu, self.alpha_m = lam, c_alpha, c_beta, mu, alpha_m
        self.reset()

    def reset(self) -> None:
        self.alpha = self.alpha_m  # alpha(0) = alpha_m
        self.z = 0.0
        self.sigma = 0.0

    @property
    def beta(self) -> float:
        return self.c_beta * self.alpha  # (21)

    def output(self, e: float, e_dot: float) -> float:
        self.sigma = e_dot + self.lam * e  # (22)
        s = self.sigma
        w = -self.alpha * math.sqrt(abs(s)) * sgn(s) + self.z  # (20)
        return w - self.lam * e_dot  # (24)

    def integrator_direction(self) -> float:
        return -sgn(self.sigma)

    def commit(self, T_e: float, hold_integrator: bool, hold_gain_increase: bool = False) -> None:
        s = self.sigma
        if not hold_integrator:
            self.z -= T_e * 0.5 * self.beta * sgn(s)  # (20)
        if self.alpha > self.alpha_m * (1.0 + ALPHA_ROUNDOFF):  # (21)
            d_alpha = T_e * self.c_alpha * sgn(abs(s) - self.mu)
        else:
            d_alpha = T_e * self.alpha_m
        if not (hold_gain_increase and d_alpha > 0.0):
            self.alpha += d_alpha


class PID(AxisLaw):
    """PID baseline (32) with the paper's pole-placement gains (Table III).

    With e' = x_d - x = -e the physical virtual control is
    v* = a (K_p e' + K_d e'' + K_i int e') + a x_d'',  K_p = 3 omega^2, K_d = 3 omega,
    K_i = zeta omega^3 (gains per unit of a = J/L). On the nominal double integrator
    x'' = demand the closed loop has s^3 + 3 omega s^2 + 3 omega^2 s + zeta omega^3.

    The integral term is clamped to |K_i int e'| <= a_i_max [rad/s2] (anti-windup), and the
    autopilot holds it while a motor saturates in the direction it pushes.
    ``sigma`` reports e' + lam e (22) for comparison with ASTW; ``alpha`` is 0.

    Parameters: omega [rad/s], zeta [1], a_i_max [rad/s2], lam [1/s] (diagnostic only).
    """

    def __init__(self, omega: float, zeta: float, a_i_max: float = 5.0, lam: float = 1.0):
        for name, v in (("omega", omega), ("zeta", zeta), ("a_i_max", a_i_max)):
            if not (v > 0.0 and math.isfinite(v)):
                raise ValueError(f"PID parameter {name} = {v!r} must be finite and > 0")
        self.omega, self.zeta, self.a_i_max, self.lam = omega, zeta, a_i_max, lam
        self.K_p = 3.0 * omega**2
        self.K_d = 3.0 * omega
        self.K_i = zeta * omega**3
        self.alpha = 0.0
        self.reset()

    def reset(self) -> None:
        self.integral = 0.0  # int e' dt [rad.s]
        self.sigma = 0.0
        self._e = 0.0

    def output(self, e: float, e_dot: float) -> float:
        self._e = e
        self.sigma = e_dot + self.lam * e
        return -(self.K_p * e + self.K_d * e_dot) + self.K_i * self.integral  # (32)

    def integrator_direction(self) -> float:
        return -sgn(self._e)  # int e' grows with e' = -e

    def commit(self, T_e: float, hold_integrator: bool, hold_gain_increase: bool = False) -> None:
        if hold_integrator:
            return
        limit = self.a_i_max / self.K_i
        value = self.integral - T_e * self._e
        self.integral = max(-limit, min(limit, value))
