"""Unit tier: the plant math of helicosim_core.plant, no FMI."""

from __future__ import annotations

import math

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
