"""Unit tier: the plant math of helicosim_core.plant, no FMI."""

from __future__ import annotations

import math
import random

import pytest

from conftest import load_params
from helicosim.core.plant import HeliPlant, PlantParams, quantize, thrust

DEG = math.pi / 180.0


def test_gravity_coefficient_and_sign():
    p = PlantParams()
    assert p.G == pytest.approx(0.6108, abs=1e-4)
    plant = HeliPlant(p)
    dd_eps, _, _ = plant.accelerations([0, 0, 0, 0, 0, 0], 0.0, 0.0)
    assert dd_eps == pytest.approx(-0.590, abs=1e-3)  # the arm falls with the motors off


def test_rig_thrust_map_hovers_near_11_volts():
    p = PlantParams(K_F2=3.79e-3, thrust_ratio_b=1.0)
    V = math.sqrt(p.G / p.L_a / 2 / p.K_F2)
    assert 10.5 < V < 11.5
    assert thrust(p, -V) == -thrust(p, V)


def test_motor_lag_is_first_order_and_exact():
    plant = HeliPlant(PlantParams(tau_m=0.05))
    plant.Vf = 10.0
    plant.initialize()
    plant.Vf = 20.0
    plant.advance(0.05)
    assert plant.x[6] == pytest.approx(20.0 - 10.0 * math.exp(-1.0), abs=1e-12)
    assert plant.motor_voltage(10.0, 20.0, 0.05) == 20.0 + (10.0 - 20.0) * math.exp(-0.05 / 0.05)
    assert plant.motor_voltage(10.0, 30.0, 0.0) == 24.0 + (10.0 - 24.0) * 1.0  # the saturated command
    assert HeliPlant(PlantParams()).motor_voltage(3.0, 20.0, 0.001) == 20.0  # tau_m = 0: no lag


def _hover_inputs(t: float) -> tuple[float, float]:
    """Voltages [V] about the rig's hover (back motor 0.92 x front), with a square wave."""
    sq = 0.4 if int(t / 0.37) % 2 else -0.4
    return 11.03 + 0.3 * math.sin(1.3 * t) + sq, 11.5 - 0.3 * math.sin(1.3 * t) + 0.2 * math.cos(0.7 * t) + sq


def _run_hover(extra: dict, seconds: float) -> list[list[float]]:
    plant = HeliPlant(PlantParams.from_mapping({**load_params("rig"), "eps0": 0.0, **extra}))
    plant.Vf, plant.Vb = _hover_inputs(0.0)
    plant.initialize()
    rows = []
    for k in range(int(round(seconds / 0.01))):
        plant.Vf, plant.Vb = _hover_inputs(k * 0.01)
        plant.advance(0.01)
        rows.append(list(plant.x))
    return rows


def _largest_difference(a, b) -> float:
    return max(abs(x - y) for ra, rb in zip(a, b, strict=True) for x, y in zip(ra[:6], rb[:6]))


@pytest.mark.parametrize("tau_m", [7e-5, 1e-6])
def test_motor_lags_far_below_h_int_stay_finite_and_converge_to_no_lag(tau_m):
    """tau_m << h_int (RK4 on the lag would diverge: NaN at 0.1 s for 7e-5 s). The exact lag
    stays finite. The stages sample the thrust at t0, t0 + dt/2, t0 + dt, so a command jump
    weighs the old voltage 1/6 of the first substep: an O(h_int) difference from the
    no-lag plant (about a lag of h_int/6) on top of the physical one of tau_m. With tau_m =
    1e-6 s that is all of it: it shrinks with h_int 10 x per decade."""
    diffs = {}
    for h_int in (1e-3, 1e-4):
        lagged = _run_hover({"tau_m": tau_m, "h_int": h_int}, 2.0)
        assert all(math.isfinite(v) for row in lagged for v in row)
        diffs[h_int] = _largest_difference(lagged, _run_hover({"tau_m": 0.0, "h_int": h_int}, 2.0))
    assert diffs[1e-3] < 5e-5  # rad or rad/s, over 2 s (measured 3.3e-5 for both values)
    if tau_m < 1e-5:
        assert diffs[1e-4] < 0.15 * diffs[1e-3]  # measured 0.100
    else:  # 70 us is a real lag: the difference tends to its physical effect (1.4e-5)
        assert 1e-5 < diffs[1e-4] < 2e-5


def test_rig_motor_lag_matches_a_tight_reference():
    """tau_m = 0.05 s (the rig's), quadratic thrust and mismatch: 5 s against scipy's DOP853
    (rtol 1e-11) on the 8-state ODE with the lag as an equation: within 1e-9 (measured 1.3e-12)."""
    from scipy.integrate import solve_ivp

    rows = _run_hover({}, 5.0)
    p = PlantParams.from_mapping({**load_params("rig"), "eps0": 0.0})
    x = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, *_hover_inputs(0.0)]
    worst = 0.0
    for k, row in enumerate(rows):
        Vf, Vb = _hover_inputs(k * 0.01)

        def f(_t, y, Vf=Vf, Vb=Vb):
            e, de, th, dth, _ps, dps, vf, vb = y
            Ff, Fb = p.K_F2 * vf * abs(vf), p.thrust_ratio_b * (p.K_F2 * vb * abs(vb))
            u1, u2 = Ff + Fb, Ff - Fb
            return [
                de,
                (-p.G * math.cos(e) + p.L_a * math.cos(th) * u1 - p.r_eps * de) / p.J_eps,
                dth,
                (p.L_h * u2 - p.r_theta * dth - p.M_h * p.g * p.d_theta * math.cos(e) * math.sin(th))
                / p.J_theta,
                dps,
                (p.L_a * math.cos(e) * math.sin(th) * u1 - p.r_psi * dps) / p.J_psi,
                (Vf - vf) / p.tau_m,
                (Vb - vb) / p.tau_m,
            ]

        x = list(
            solve_ivp(f, (k * 0.01, (k + 1) * 0.01), x, method="DOP853", rtol=1e-11, atol=1e-12).y[:, -1]
        )
        worst = max(worst, max(abs(a - b) for a, b in zip(row, x)))
    assert max(abs(r[2]) for r in rows) > 0.1 and max(abs(r[4]) for r in rows) > 0.1, (
        "the inputs move the arm"
    )
    assert worst < 1e-9, f"largest state deviation {worst:.3g}"


def test_voltage_saturates():
    plant = HeliPlant(PlantParams(eps0=0.0))
    a30 = plant.accelerations(plant.x, 24.0, 24.0)
    plant.Vf = plant.Vb = 100.0
    v = plant.motor_voltage(0.0, plant.Vf, 0.0)
    assert v == 24.0
    d = plant.derivatives(plant.x, v, plant.motor_voltage(0.0, plant.Vb, 0.0))
    assert d[1] == pytest.approx(a30[0])


@pytest.mark.parametrize("angle", [0.0, 0.1234, -1.0, 3.5, -27.5 * DEG])
def test_quantize(angle):
    q = 2 * math.pi / 4096
    m = quantize(angle, 4096)
    assert abs(m - angle) <= q / 2 + 1e-15
    assert m / q == pytest.approx(round(m / q), abs=1e-9)
    assert quantize(angle, 0) == angle


def test_bad_parameters_are_named():
    with pytest.raises(ValueError, match="J_theta"):
        HeliPlant(PlantParams(J_theta=0.0))
    with pytest.raises(ValueError, match="eps0"):
        HeliPlant(PlantParams(eps0=1.0))
    with pytest.raises(KeyError, match="nonsense"):
        PlantParams.from_mapping({"nonsense": 1})


def test_substeps_land_exactly_on_the_interval():
    a = HeliPlant(PlantParams(eps0=0.0))
    b = HeliPlant(PlantParams(eps0=0.0, h_int=0.01 / 7))
    for p in (a, b):
        p.Vf, p.Vb = 5.0, 4.0
        p.advance(0.01)
    assert a.x[0] == pytest.approx(b.x[0], abs=1e-12)


def _list_rk4(plant: HeliPlant, h: float) -> list[float]:
    """The textbook list form of the RK4 substeps on HeliPlant.derivatives, the motor
    voltages of each stage from HeliPlant.motor_voltage (the reference)."""
    n = max(1, math.ceil(h / plant.p.h_int - 1e-9))
    dt = h / n
    x, f, volt = list(plant.x), plant.derivatives, plant.motor_voltage
    for _ in range(n):
        vf, vb = x[6], x[7]
        lag = plant.p.tau_m > 0.0
        # at s = 0 the motor states themselves; without lag the saturated commands
        v0 = (vf, vb) if lag else (volt(vf, plant.Vf, 0.0), volt(vb, plant.Vb, 0.0))
        vh = (volt(vf, plant.Vf, 0.5 * dt), volt(vb, plant.Vb, 0.5 * dt))
        ve = (volt(vf, plant.Vf, dt), volt(vb, plant.Vb, dt))
        m = x[:6]
        k1 = f(m, *v0)
        k2 = f([xi + 0.5 * dt * ki for xi, ki in zip(m, k1)], *vh)
        k3 = f([xi + 0.5 * dt * ki for xi, ki in zip(m, k2)], *vh)
        k4 = f([xi + dt * ki for xi, ki in zip(m, k3)], *ve)
        m = [xi + dt / 6.0 * (a + 2.0 * b + 2.0 * c + d) for xi, a, b, c, d in zip(m, k1, k2, k3, k4)]
        plant._clamp_stops(m)
        plant.stick(m, (x[1], x[3], x[5]), *ve)
        x = m + (list(ve) if lag else [vf, vb])
    return x


@pytest.mark.parametrize("params", ["paper", "rig"])
def test_scalar_rk4_is_bit_identical_to_the_list_form(params):
    """advance() writes the RK4 out on scalars; it must give the list form's doubles exactly,
    including take-off from the lower stop and pitch pushed into its stop."""
    plant = HeliPlant(PlantParams.from_mapping(load_params(params)))
    plant.initialize()
    rng = random.Random(7)
    at_stop = set()
    for k in range(400):
        base = 1.0 if k < 20 else 12.0  # rest on the lower stop, then take off
        plant.Vf = base + 12.0 * math.sin(0.05 * k) * (k >= 20) + rng.uniform(-1, 1)
        plant.Vb = base - 12.0 * math.sin(0.05 * k) * (k >= 20) + rng.uniform(-1, 1)
        if 150 < k < 200:  # full differential: pitch into its stop
            plant.Vf, plant.Vb = 0.0, 24.0
        plant.F_theta, plant.F_psi, plant.F_eps = rng.uniform(-0.02, 0.02), rng.uniform(-0.1, 0.1), 0.0
        expected = _list_rk4(plant, 0.01)
        plant.advance(0.01)
        assert plant.x == expected, f"step {k}"
        at_stop |= {"eps_min"} if plant.x[0] == plant.p.eps_min else set()
        at_stop |= {"theta"} if plant.x[2] in (plant.p.theta_min, plant.p.theta_max) else set()
    assert at_stop == {"eps_min", "theta"}, f"the run must rest on the stops: {at_stop}"
