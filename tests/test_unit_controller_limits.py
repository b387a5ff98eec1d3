"""Unit tier: the pitch-reference limit (SPEC §2 step 5), the saturation-aware adaptation
and the differential-priority allocation of helicosim_core.autopilot, no FMI."""

from __future__ import annotations

import math

import pytest

from helicosim.core.autopilot import Autopilot, ControllerParams, Inputs, limit_nu1
from helicosim.core.laws import sgn
from helicosim.core.plant import HeliPlant, PlantParams

DEG = math.pi / 180.0
T_E = 0.01


def _closed_loop(params: ControllerParams, psi_ref: float, eps_ref: float = 0.0, t_end: float = 20.0):
    """Plant (paper set) and autopilot stepped at T_E on step references; yields (inputs, outputs)."""
    plant = HeliPlant(PlantParams())
    plant.initialize()
    ap = Autopilot(params)
    for _ in range(int(round(t_end / T_E))):
        y = plant.outputs()
        u = Inputs(
            eps_ref=eps_ref,
            psi_ref=psi_ref,
            eps_meas=y["eps_meas"],
            theta_meas=y["theta_meas"],
            psi_meas=y["psi_meas"],
            eps_dot=y["eps_dot"],
            theta_dot=y["theta_dot"],
            psi_dot=y["psi_dot"],
        )
        out = ap.step(u, T_E)
        yield u, out
        plant.Vf, plant.Vb = out.Vf, out.Vb
        plant.advance(T_E)


@pytest.mark.parametrize("mode", [1, 2], ids=["astw", "pid"])
@pytest.mark.parametrize("theta_d_max_deg", [45.0, 20.0])
def test_the_pitch_reference_limit_keeps_the_thrust_vector(mode, theta_d_max_deg):
    """A travel step of 150 deg drives theta_d* (15) into the limit. At every sample u1,
    theta_d*, nu1, nu2 satisfy (6), nu1 = u1 cos(eps) sin(theta_d*), nu2 = u1 cos(theta_d*),
    and (12)-(15) of the limited nu1, and |theta_d*| <= theta_d_max."""
    tm = theta_d_max_deg * DEG
    params = ControllerParams(mode=mode, theta_d_max=tm)
    at_limit = 0
    for u, out in _closed_loop(params, psi_ref=150.0 * DEG):
        eps, nu1, nu2, u1, th = u.eps_meas, out.nu1, out.nu2, out.u1, out.theta_star
        ce = math.cos(eps)
        assert abs(th) <= tm
        assert abs(nu1) <= abs(nu2) * ce * math.tan(tm) * (1.0 + 1e-15)  # step 5
        assert u1 == sgn(nu2) * math.sqrt(nu1 * nu1 / (ce * ce) + nu2 * nu2)  # (12), (13)
        assert math.tan(th) == pytest.approx(nu1 / (ce * nu2), rel=1e-14, abs=1e-15)  # (14)
        assert th == pytest.approx(math.atan(nu1 / (ce * nu2)), rel=0.0, abs=1e-15)  # (15)
        scale = abs(u1)
        assert u1 * ce * math.sin(th) == pytest.approx(nu1, rel=0.0, abs=1e-14 * scale)  # (6)
        assert u1 * math.cos(th) == pytest.approx(nu2, rel=0.0, abs=1e-14 * scale)  # (6)
        at_limit += abs(th) == tm
    assert at_limit >= 20, f"the limit acted in {at_limit} samples only"


def test_limit_nu1_leaves_small_demands_alone_and_keeps_the_sign():
    tan_max = math.tan(45.0 * DEG)
    assert limit_nu1(0.3, 1.0, 0.1, tan_max) == 0.3
    assert limit_nu1(3.0, 1.0, 0.0, tan_max) == 1.0 * 1.0 * tan_max
    assert limit_nu1(-3.0, -1.0, 0.0, tan_max) == -tan_max
    assert limit_nu1(0.4, 0.0, 0.0, tan_max) == 0.0, "no vertical thrust: no horizontal one"


def test_theta_d_max_beyond_a_right_angle_is_refused():
    with pytest.raises(ValueError, match="theta_d_max"):
        Autopilot(ControllerParams(theta_d_max=2.0))
