"""The air: yaw damping gives a spinning vehicle an equilibrium rate (and without it there is
none), body drag gives the analytic terminal velocity, the air only ever takes energy, and the
compiled engine flies it as the per-component loop does."""

from __future__ import annotations

import math

import numpy as np
import pytest

import quadmanip as qm
from quadmanip import Plant, PlantInput, QuadManipModel
from quadmanip.scenario import Aerodynamics, Ground

AIR = Aerodynamics.literature()
NO_GROUND = Ground(enabled=False)


def _model(gravity_m_s2: float) -> QuadManipModel:
    model = QuadManipModel.from_params()
    model.gravity_m_s2 = gravity_m_s2
    return model


def _yaw_rates(plant, speeds_rad_s, duration_s, dt_s=0.001):
    model = plant.model
    q = model.configuration((0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    v = np.zeros(model.layout.nv)
    inp = PlantInput(np.asarray(speeds_rad_s, dtype=float))
    rates = []
    for _ in range(round(duration_s / dt_s)):
        q, v = plant.step(q, v, inp, dt_s)
        rates.append(v[model.layout.base_angular_velocity][2])
    return np.array(rates)


def test_yaw_damping_gives_a_spinning_vehicle_its_equilibrium_rate():
    """Rotors 1, 3 at 400 rad/s and 2, 4 at 300 rad/s (zero gravity, arm joints free): the
    drag torques leave Γ3 = 2k(400² - 300²) about z_b, balanced at the rate where the yaw
    drag and the rotors' drag at their hubs take it all: ω = Γ3 / (c_yaw + c_H d² Σ|s_j|)."""
    plant = Plant(_model(0.0), aero=AIR, ground=NO_GROUND)
    rotors = plant.rotors
    k, d = rotors.drag_coefficient_Nm_s2, rotors.arm_length_m
    speeds = (400.0, 300.0, 400.0, 300.0)
    gamma3 = k * (speeds[0] ** 2 - speeds[1] ** 2 + speeds[2] ** 2 - speeds[3] ** 2)
    damping = AIR.yaw_drag_N_m_s_per_rad + AIR.rotor_drag_N_s2_per_m_rad * d**2 * sum(speeds)
    rates = _yaw_rates(plant, speeds, 12.0)
    assert rates[-1] == pytest.approx(gamma3 / damping, rel=1e-6)
    assert abs(rates[-1] - rates[-1000]) < 1e-6  # steady over the last second


def test_without_air_a_spinning_vehicle_has_no_equilibrium_rate():
    """Same rotors without aerodynamics: the yaw rate grows at a constant rate for ever."""
    plant = Plant(_model(0.0), ground=NO_GROUND)
    rates = _yaw_rates(plant, (400.0, 300.0, 400.0, 300.0), 6.0)
    first, second = rates[2999] - rates[0], rates[5999] - rates[2999]
    assert second == pytest.approx(first, rel=1e-3) and first > 0.5
    damped = _yaw_rates(Plant(_model(0.0), aero=AIR, ground=NO_GROUND),
                        (400.0, 300.0, 400.0, 300.0), 6.0)
    assert rates[-1] > 2.0 * damped[-1]


@pytest.mark.parametrize("integrator", ["rkmk4", "semi_implicit_euler"])
def test_a_falling_vehicle_reaches_the_analytic_terminal_velocity(integrator):
    """Rotors off, level, arm hanging: only body drag along z acts against gravity (through
    O, on the line of the centre of mass: no torque), so v_z = -v_t tanh(g t / v_t) with
    v_t = sqrt(m g / c_z)."""
    model = _model(9.81)
    plant = Plant(model, integrator=integrator, aero=AIR, ground=NO_GROUND)
    m, g, cz = model.total_mass_kg, 9.81, AIR.body_drag_N_s2_per_m2[2]
    v_t = math.sqrt(m * g / cz)
    q = model.configuration((0.0, 0.0, 100.0), (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    v = np.zeros(model.layout.nv)
    inp = PlantInput(np.zeros(4))
    dt, worst = 0.001, 0.0
    for i in range(1, 3001):
        q, v = plant.step(q, v, inp, dt)
        expected = -v_t * math.tanh(g * i * dt / v_t)
        worst = max(worst, abs(v[2] - expected))
    assert worst <= (1e-9 if integrator == "rkmk4" else 2e-2), worst
    assert abs(v[2]) > 0.9 * v_t


def test_the_air_only_takes_energy():
    """Zero gravity, rotors off (no thrust, no rotor drag), a tumbling, translating vehicle
    with a swinging arm: body and yaw drag act, and the kinetic energy only decreases."""
    model = _model(0.0)
    plant = Plant(model, aero=AIR, ground=NO_GROUND)
    lay = model.layout
    q = model.configuration((0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0), (0.3, 0.8, -0.5))
    v = np.zeros(lay.nv)
    v[lay.base_linear_velocity] = (3.0, -2.0, 1.0)
    v[lay.base_angular_velocity] = (1.5, -1.0, 4.0)
    v[lay.arm_v] = (1.0, -2.0, 3.0)
    inp = PlantInput(np.zeros(4))
    energy = [plant.energy(q, v)]
    for _ in range(2000):
        q, v = plant.step(q, v, inp, 0.001)
        energy.append(plant.energy(q, v))
    steps = np.diff(energy)
    assert np.all(steps <= 1e-12), steps.max()
    assert energy[-1] < 0.9 * energy[0]


def test_literature_values_are_those_the_fault_scenarios_fly():
    for name in ("paper_rotor_fault", "paper_rotor_loss", "paper_load_drop", "paper_gust"):
        air = qm.load_scenario(name).aero
        assert air.rotor_drag_N_s2_per_m_rad == AIR.rotor_drag_N_s2_per_m_rad
        assert air.yaw_drag_N_m_s_per_rad == AIR.yaw_drag_N_m_s_per_rad
        np.testing.assert_allclose(air.body_drag_N_s2_per_m2, AIR.body_drag_N_s2_per_m2,
                                   rtol=2e-3)
    assert not qm.load_scenario("paper").aero.enabled  # the paper's model has no air
