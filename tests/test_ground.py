"""The ground: weight carried at rest, the analytic spring-damper drop, energy never gained,
crashes, and the screen that keeps a flight far from the ground exactly as without one."""

from __future__ import annotations

import math

import numpy as np
import pytest

import quadmanip as qm
from quadmanip import Plant, PlantInput, QuadManipModel
from quadmanip.contact import GroundContact
from quadmanip.scenario import Ground

NO_ROTORS = PlantInput(np.zeros(4))
GROUND = Ground()  # the schema's defaults: k = 3000 N/m, c = 30 N·s/m per point


@pytest.fixture(scope="module")
def model():
    return QuadManipModel.from_params()


def _level_state(model, z_m: float, vz_m_s: float = 0.0):
    lay = model.layout
    q = model.configuration((0.0, 0.0, z_m), (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    v = np.zeros(lay.nv)
    v[lay.base_linear_velocity] = (0.0, 0.0, vz_m_s)
    return q, v


def _weight_N(model) -> float:
    return model.total_mass_kg * model.gravity_m_s2


def test_the_take_off_height_puts_the_feet_on_the_ground(model):
    contact = GroundContact(model, GROUND)
    gear = model.params.landing_gear
    assert contact.height_m == pytest.approx(-(gear.height_m + gear.foot_radius_m), abs=1e-15)
    q, v = _level_state(model, 0.0)
    st = contact.state(q, v)
    feet = [i for i, p in enumerate(contact.points) if p.kind == "gear"]
    np.testing.assert_allclose(st.penetration_m[feet], 0.0, atol=1e-15)
    others = [i for i in range(len(contact.points)) if i not in feet]
    assert np.all(st.penetration_m[others] < -0.01)  # the arm and the frame stay clear


@pytest.mark.parametrize("integrator", ["rkmk4", "semi_implicit_euler"])
def test_at_rest_the_ground_carries_the_weight(model, integrator):
    """Released level on its feet with the rotors off, the vehicle settles and the four feet
    carry its whole weight (to 1e-6 N), each a quarter, at the static sink mg / (4k)."""
    plant = Plant(model, integrator=integrator, ground=GROUND)
    q, v = _level_state(model, 0.0)
    for _ in range(1500):  # 1.5 s at 1 ms
        q, v = plant.step(q, v, NO_ROTORS, 0.001)
    st = plant.contact.state(q, v)
    weight = _weight_N(model)
    assert st.total_force_world_N[2] == pytest.approx(weight, abs=1e-6)
    np.testing.assert_allclose(st.total_force_world_N[:2], 0.0, atol=1e-9)
    feet = [i for i, p in enumerate(plant.contact.points) if p.kind == "gear"]
    np.testing.assert_allclose(st.force_world_N[feet, 2], weight / 4.0, rtol=1e-6)
    sink = weight / (4.0 * GROUND.stiffness_N_per_m)
    assert q[2] == pytest.approx(-sink, abs=1e-9)
    assert qm.simulation.stop_cause(qm.Scenario(), qm.series.SeriesLayout.from_state_layout(
        model.layout), 1.5, q, v, (0.0, 0.0, 0.0), plant.contact) is None


def _analytic_drop(model, t_s, vz0_m_s):
    """Base height of the level vehicle on its four feet (one mass on one spring-damper of
    4k, 4c), from the static sink with the vertical velocity ``vz0`` [m/s]."""
    m, g = model.total_mass_kg, model.gravity_m_s2
    k, c = 4.0 * GROUND.stiffness_N_per_m, 4.0 * GROUND.damping_N_s_per_m
    w = math.sqrt(k / m)
    zeta = c / (2.0 * math.sqrt(k * m))
    wd = w * math.sqrt(1.0 - zeta**2)
    e_static = -m * g / k
    b = vz0_m_s / wd  # u(0) = 0, u'(0) = vz0
    return e_static + np.exp(-zeta * w * t_s) * b * np.sin(wd * t_s)


@pytest.mark.parametrize(("integrator", "order", "tol_m"),
                         [("rkmk4", 4, 1e-9), ("semi_implicit_euler", 1, 5e-5)])
def test_a_drop_on_the_feet_follows_the_analytic_spring_damper(model, integrator, order, tol_m):
    """From the static sink with 0.05 m/s downwards the feet stay in contact (the analytic
    normal force stays > 0) and the base height follows the damped oscillator; halving the
    step divides the error by 2^order."""
    m, g = model.total_mass_kg, model.gravity_m_s2
    e0 = -m * g / (4.0 * GROUND.stiffness_N_per_m)
    errors = []
    for dt in (0.001, 0.0005):
        plant = Plant(model, integrator=integrator, ground=GROUND)
        q, v = _level_state(model, e0, -0.05)
        n = round(0.2 / dt)
        zs = np.empty(n + 1)
        zs[0] = q[2]
        for i in range(n):
            q, v = plant.step(q, v, NO_ROTORS, dt)
            zs[i + 1] = q[2]
        t = np.arange(n + 1) * dt
        errors.append(float(np.max(np.abs(zs - _analytic_drop(model, t, -0.05)))))
    assert errors[0] <= tol_m, errors
    assert errors[0] / errors[1] == pytest.approx(2.0**order, rel=0.25), errors


def _spring_energy_J(contact, q, v) -> float:
    st = contact.state(q, v)
    delta = np.maximum(st.penetration_m, 0.0)
    return float(0.5 * contact.ground.stiffness_N_per_m * np.sum(delta**2))


def _energy_gain_J(model, integrator, dt_s):
    """The largest rise of mechanical plus spring energy above its lowest value so far [J],
    and the energy at the start, for a tilted, sliding, spinning vehicle with a free arm
    dropped from 0.15 m onto the ground (it bounces, slides and settles)."""
    plant = Plant(model, integrator=integrator, ground=Ground(crash_speed_m_s=100.0))
    lay = model.layout
    quat = (math.cos(0.1), math.sin(0.1), 0.0, 0.0)  # 11.5° about x
    q = model.configuration((0.0, 0.0, 0.15), quat, (0.3, 0.4, -0.2))
    v = np.zeros(lay.nv)
    v[lay.base_linear_velocity] = (0.8, -0.3, -0.5)
    v[lay.base_angular_velocity] = (0.5, -0.4, 1.0)
    v[lay.arm_v] = (1.0, -1.0, 0.5)
    total = plant.energy(q, v) + _spring_energy_J(plant.contact, q, v)
    start, lowest, touched, gain = total, total, 0, 0.0
    for _ in range(round(1.5 / dt_s)):
        q, v = plant.step(q, v, NO_ROTORS, dt_s)
        total = plant.energy(q, v) + _spring_energy_J(plant.contact, q, v)
        gain = max(gain, total - lowest)
        lowest = min(lowest, total)
        touched += bool(np.any(plant.contact.state(q, v).penetration_m > 0))
    assert touched * dt_s > 0.5  # it lands and stays
    assert total < 0.5 * start
    return gain, start


@pytest.mark.parametrize(("integrator", "tolerance", "shrink"),
                         [("rkmk4", 5e-6, 100.0), ("semi_implicit_euler", 1e-2, 1.8)])
def test_energy_never_grows_through_contact_beyond_the_integrators_error(
        model, integrator, tolerance, shrink):
    """The contact law only takes energy (dampers, friction; the springs give back what they
    stored): mechanical plus spring energy never rises above an earlier value but by the
    integrator's own error, which shrinks with the step (measured at 1 ms: RKMK4 3.7e-6 J of
    1.4 J, 4e4 times less at 0.5 ms; Euler 9e-3 J, half at 0.5 ms)."""
    gain_1ms, start = _energy_gain_J(model, integrator, 0.001)
    gain_half, _ = _energy_gain_J(model, integrator, 0.0005)
    assert gain_1ms <= tolerance * start, (gain_1ms, start)
    assert gain_half <= gain_1ms / shrink, (gain_1ms, gain_half)


def test_a_falling_vehicle_crashes_with_its_impact_speed():
    """All rotors lost at 1 s at 1 m: the vehicle falls 1.18 m onto its feet at about
    sqrt(2 g h) and the run ends with the cause crash and that speed."""
    sc = qm.Scenario(
        duration_s=3.0, estimate_load=False, load_mass_estimate_initial_kg=0.11,
        rotor_faults=tuple(qm.scenario.RotorFault(1.0, j, 0.0) for j in (1, 2, 3, 4)),
    )
    # (at 1 s it has not reached 1 m yet: take the height and speed from the run)
    result = qm.simulate(sc)
    assert result.diagnostic is not None
    cause = result.diagnostic.cause
    assert cause.startswith("crash: foot_") and "hit the ground at" in cause, cause
    speed = float(cause.split("hit the ground at ")[1].split(" m/s")[0])
    i1 = np.searchsorted(result.t_s, 1.0)
    z1, vz1 = result.q[i1, 2], result.v[i1, 2]  # level: world z velocity = body's
    expected = math.sqrt(vz1**2 + 2.0 * 9.81 * z1)  # free fall to the take-off height
    # the speed is the feet's at the first state in contact: one step of the dampers later
    assert speed == pytest.approx(expected, rel=0.05), (speed, expected)
    assert speed > sc.ground.crash_speed_m_s
    assert result.diagnostic.time_s < 3.0


def test_a_rotor_touching_the_ground_is_a_crash_at_any_speed(model):
    contact = GroundContact(model, GROUND)
    lay = model.layout
    # rolled 90° about x at rest: rotor 4 (at -y) points down
    s = math.sqrt(0.5)
    q = model.configuration((0.0, 0.0, contact.height_m + 0.14), (s, s, 0.0, 0.0), (0, 0, 0))
    v = np.zeros(lay.nv)
    cause = contact.crash(q, v)
    assert cause is not None and "crash" in cause and ("rotor" in cause or "frame" in cause)


def test_far_from_the_ground_a_step_is_bit_for_bit_the_step_without_a_ground(model, rng):
    """The screen keeps the contact out of steps that cannot reach the ground: the same
    arithmetic as the plant without one."""
    free, grounded = Plant(model), Plant(model, ground=GROUND)
    lay = model.layout
    for _ in range(5):
        q = model.configuration((0.1, -0.2, 1.0 + rng.random()), (1.0, 0.0, 0.0, 0.0),
                                tuple(rng.normal(size=3)))
        v = rng.normal(size=lay.nv)
        inp = PlantInput(np.full(4, 550.0) + rng.normal(size=4), rng.normal(size=3) * 0.01)
        a, b = free.step(q, v, inp, 0.001), grounded.step(q, v, inp, 0.001)
        np.testing.assert_array_equal(a[0], b[0])
        np.testing.assert_array_equal(a[1], b[1])
    assert not grounded.contact.may_touch(q, v, 0.001)


def test_the_paper_scenario_takes_off_from_the_ground_unchanged():
    """The paper's vehicle starts on its feet at the take-off height and only rises: the
    ground is on and its trajectory is the one without a ground."""
    sc = qm.Scenario(duration_s=3.0, estimate_load=False)
    with_ground = qm.simulate(sc)
    without = qm.simulate(sc.replace(ground=Ground(enabled=False)))
    np.testing.assert_array_equal(with_ground.q, without.q)
    assert with_ground.q[:, 2].min() == 0.0


@pytest.fixture(scope="module")
def takeoff_land():
    return qm.simulate("takeoff_land")


def test_take_off_fly_and_land_at_the_default_step(takeoff_land):
    """The shipped scenario: it rests on its feet, climbs to 1 m, flies its arm moves, lands
    below 1.5 m/s and settles on its feet with the ground and the rotors sharing the weight."""
    r = takeoff_land
    sc = qm.load_scenario("takeoff_land")
    assert r.diagnostic is None, r.diagnostic
    t, z = r.t_s, r.q[:, 2]
    model = QuadManipModel.from_params()
    model.set_load_mass(sc.load_mass_true_kg)
    plant = Plant(model, ground=sc.ground)
    assert z.min() >= -2e-3 and z[t < 0.5].max() < 0.5  # starts on the ground
    assert abs(z[(t > 9.0) & (t < 12.0)] - 1.0).max() < 0.06  # hovers near 1 m
    landed = np.flatnonzero((t > 24.0) & (z <= 1e-4))
    assert landed.size and 25.0 < t[landed[0]] < 30.0
    touchdown = landed[0]
    approach = -float(r.v[touchdown - 20:touchdown + 1, 2].min())
    assert 0.05 < approach < sc.ground.crash_speed_m_s, approach
    q, v = r.final_q, r.final_v
    assert abs(q[2]) < 2e-3 and float(np.linalg.norm(v[:6])) < 1e-3  # at rest on its feet
    ground_N = plant.contact.state(q, v).total_force_world_N[2]
    speeds = r.rotor_speed_rad_s[-1]
    thrust_N = plant.rotors.thrust_coefficient_N_s2 * float(np.sum(speeds**2))
    weight_N = model.total_mass_kg * model.gravity_m_s2
    assert ground_N > 0.5 and ground_N + thrust_N == pytest.approx(weight_N, abs=0.02)
