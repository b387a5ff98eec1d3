"""Unit tier: the plant math of helicosim_core.plant, no FMI."""

from __future__ import annotations

import math
import random

import pytest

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


def test_motor_lag_is_first_order():
    plant = HeliPlant(PlantParams(tau_m=0.05))
    plant.Vf = 10.0
    plant.initialize()
    plant.Vf = 20.0
    plant.advance(0.05)
    assert plant.x[6] == pytest.approx(20.0 - 10.0 * math.exp(-1.0), abs=1e-6)


def test_voltage_saturates():
    plant = HeliPlant(PlantParams(eps0=0.0))
    a30 = plant.accelerations(plant.x, 24.0, 24.0)
    plant.Vf = plant.Vb = 100.0
    d = plant.derivatives(plant.x)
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
    """The textbook list form of the RK4 substeps on HeliPlant.derivatives (the reference)."""
    n = max(1, math.ceil(h / plant.p.h_int - 1e-9))
    dt = h / n
    x, f = list(plant.x), plant.derivatives
    for _ in range(n):
        k1 = f(x)
        k2 = f([xi + 0.5 * dt * ki for xi, ki in zip(x, k1)])
        k3 = f([xi + 0.5 * dt * ki for xi, ki in zip(x, k2)])
        k4 = f([xi + dt * ki for xi, ki in zip(x, k3)])
        x = [xi + dt / 6.0 * (a + 2.0 * b + 2.0 * c + d) for xi, a, b, c, d in zip(x, k1, k2, k3, k4)]
        plant._clamp_stops(x)
    return x


@pytest.mark.parametrize("params", ["paper", "rig"])
def test_scalar_rk4_is_bit_identical_to_the_list_form(params):
    """advance() writes the RK4 out on scalars; it must give the list form's doubles exactly,
    including take-off from the lower stop and pitch pushed into its stop."""
    from conftest import load_params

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
