"""BatchPlant: each vehicle of a batch equals Plant.step of the same state and inputs; the
batch is 4th order; bad batches are refused naming the vehicle."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from quadmanip import (
    ExternalForce,
    IntegrationError,
    ModelError,
    Plant,
    PlantInput,
    QuadManipModel,
    StateError,
)
from quadmanip.batch import BatchInput, BatchPlant

LOADS_KG = (0.0, 0.05, 0.11, 0.2)


def _mixed_batch(model, rng, unit_quaternion, n=16):
    """Random tumbling states near hover thrust, four different loads, two vehicles pushed
    (one by two forces with points and torques), two rotor faults."""
    lay = model.layout
    q = np.array(
        [
            model.configuration(rng.uniform(-1, 1, 3), unit_quaternion(rng), rng.uniform(-2, 2, 3))
            for _ in range(n)
        ]
    )
    v = np.zeros((n, lay.nv))
    v[:, lay.base_linear_velocity] = 0.5 * rng.normal(size=(n, 3))
    v[:, lay.base_angular_velocity] = 2.0 * rng.normal(size=(n, 3))
    v[:, lay.arm_v] = 2.0 * rng.normal(size=(n, 3))
    hover = np.sqrt(model.hover_rotor_speed_sq(Plant(model).rotors.thrust_coefficient_N_s2))
    speeds = hover * rng.uniform(0.9, 1.1, (n, 4))
    torques = 0.01 * rng.normal(size=(n, 3))
    factors = np.ones((n, 4))
    factors[3 % n, 0] = 0.7
    factors[n - 1, 2] = 0.0
    forces = [() for _ in range(n)]
    forces[1 % n] = (ExternalForce((0.5, 0.0, 0.0), "load"),)
    forces[6 % n] = (
        ExternalForce((0.1, -0.3, 0.2), "end_effector", (0.01, 0.0, 0.02), (0.01, 0.02, -0.03)),
        ExternalForce((0.0, 1.5, 0.0), "base_link", (0.05, 0.0, 0.0)),
    )
    loads = np.array([LOADS_KG[i % 4] for i in range(n)])
    return q, v, BatchInput(speeds, torques, factors, forces), loads


def _single(loads, i, model_cache={}):  # noqa: B006 - a cache of one model per load
    mass = float(loads[i])
    if mass not in model_cache:
        m = QuadManipModel.from_params()
        m.set_load_mass(mass)
        model_cache[mass] = Plant(m)
    return model_cache[mass]


def _single_input(inp, i):
    return PlantInput(
        inp.rotor_speed_rad_s[i],
        inp.arm_torque_Nm[i],
        tuple(inp.external_forces[i]) if inp.external_forces is not None else (),
        inp.rotor_thrust_factor[i] if inp.rotor_thrust_factor is not None else None,
    )


@pytest.mark.parametrize("n_threads", [1, 2])
def test_every_vehicle_equals_plant_step(model, rng, unit_quaternion, n_threads):
    q, v, inp, loads = _mixed_batch(model, rng, unit_quaternion)
    batch = BatchPlant(model, n_threads=n_threads)
    dt = 1e-3
    q1, v1 = batch.step(q, v, inp, dt, loads)
    worst = 0.0
    for i in range(q.shape[0]):
        qs, vs = _single(loads, i).step(q[i], v[i], _single_input(inp, i), dt)
        worst = max(worst, np.max(np.abs(q1[i] - qs)), np.max(np.abs(v1[i] - vs)))
    print(f"\nbatch vs Plant.step, one step of 16 mixed vehicles: {worst:.1e}")
    assert worst <= 1e-12


def test_trajectories_equal_plant_steps(model, rng, unit_quaternion):
    """200 steps with the inputs held: each row follows its own Plant trajectory."""
    q, v, inp, loads = _mixed_batch(model, rng, unit_quaternion, n=8)
    batch = BatchPlant(model)
    qb, vb = q.copy(), v.copy()
    singles = [(q[i].copy(), v[i].copy()) for i in range(8)]
    for _ in range(200):
        qb, vb = batch.step(qb, vb, inp, 1e-3, loads)
        singles = [
            _single(loads, i).step(qs, vs, _single_input(inp, i), 1e-3)
            for i, (qs, vs) in enumerate(singles)
        ]
    worst = max(
        max(np.max(np.abs(qb[i] - qs)), np.max(np.abs(vb[i] - vs)))
        for i, (qs, vs) in enumerate(singles)
    )
    print(f"\nbatch vs Plant over 200 steps: {worst:.1e}")
    assert worst <= 1e-10


def test_acceleration_equals_plant(model, rng, unit_quaternion):
    q, v, inp, loads = _mixed_batch(model, rng, unit_quaternion)
    acc = BatchPlant(model).acceleration(q, v, inp, loads)
    for i in range(q.shape[0]):
        want = _single(loads, i).acceleration(q[i], v[i], _single_input(inp, i))
        assert np.max(np.abs(acc[i] - want)) <= 1e-9 * max(1.0, np.max(np.abs(want)))


def test_one_load_and_one_vehicle(model, rng, unit_quaternion):
    """The paths without grouping (one load for all) and with N = 1 give the same rows."""
    q, v, inp, loads = _mixed_batch(model, rng, unit_quaternion)
    batch = BatchPlant(model)
    q_all, v_all = batch.step(q, v, inp, 1e-3, 0.11)
    q_mixed, v_mixed = batch.step(q, v, inp, 1e-3, np.full(q.shape[0], 0.11))
    assert np.array_equal(q_all, q_mixed) and np.array_equal(v_all, v_mixed)
    one = BatchInput(
        inp.rotor_speed_rad_s[6:7],
        inp.arm_torque_Nm[6:7],
        inp.rotor_thrust_factor[6:7],
        inp.external_forces[6:7],
    )
    q1, v1 = batch.step(q[6:7], v[6:7], one, 1e-3, 0.11)
    assert np.max(np.abs(q1[0] - q_all[6])) <= 1e-15 and np.max(np.abs(v1[0] - v_all[6])) <= 1e-13
    # and the load matters (the test can fail)
    q2, _ = batch.step(q[6:7], v[6:7], one, 1e-3, 0.0)
    assert np.max(np.abs(q2 - q1)) > 1e-9


def test_rkmk4_order_on_the_batch(model, rng):
    """Error ratio per halving of dt ≈ 16 (2⁴) for every vehicle of a mixed batch: the
    tumbling start of tests/test_plant.py with, per vehicle, its own load (four masses), rotor
    speeds, arm torques balancing that load, a rotor fault, a push with a torque."""
    lay = model.layout
    n = 8
    q0 = np.array(
        [
            model.configuration(
                (0.0, 0.0, 1.0),
                (1.0, 0.0, 0.0, 0.0),
                (0.3, 0.8, -0.5),
            )
            for _ in range(n)
        ]
    )
    v0 = np.zeros((n, lay.nv))
    v0[:, lay.base_linear_velocity] = (0.2, -0.1, 0.3)
    v0[:, lay.base_angular_velocity] = (1.5, -1.0, 2.0)
    v0[:, lay.arm_v] = (1.0, -2.0, 3.0)
    hover = np.sqrt(model.hover_rotor_speed_sq(Plant(model).rotors.thrust_coefficient_N_s2))
    speeds = hover * np.array([1.02, 0.97, 1.0, 1.01]) * rng.uniform(0.998, 1.002, (n, 4))
    loads = np.array([(0.05, 0.11, 0.15, 0.2)[i % 4] for i in range(n)])
    torques = np.array([_single(loads, i).model.arm_gravity_torque(q0[i]) for i in range(n)])
    torques += 0.002
    factors = np.ones((n, 4))
    factors[2, 1] = 0.95
    forces = [() for _ in range(n)]
    forces[5] = (ExternalForce((0.3, 0.1, -0.2), "load", (0.0, 0.01, 0.0), (0.0, 0.0, 0.01)),)
    inp = BatchInput(speeds, torques, factors, forces)
    batch = BatchPlant(model)

    def run(dt, duration=0.3):
        q, v = q0.copy(), v0.copy()
        for _ in range(round(duration / dt)):
            q, v = batch.step(q, v, inp, dt, loads)
        return q, v

    q_ref, v_ref = run(2.5e-4)
    errors = []
    for dt in (4e-3, 2e-3, 1e-3):
        q, v = run(dt)
        errors.append(
            [
                np.linalg.norm(pin.difference(model.model, q_ref[i], q[i]))
                + np.linalg.norm(v[i] - v_ref[i])
                for i in range(n)
            ]
        )
    errors = np.array(errors)
    ratios = errors[:-1] / errors[1:]
    print(f"\nbatch RKMK4 error ratios per halving (rows 4->2, 2->1 ms):\n{np.round(ratios, 1)}")
    assert np.all((ratios >= 12.0) & (ratios <= 20.0)), ratios


def test_bad_batches_are_refused(model, rng, unit_quaternion):
    q, v, inp, loads = _mixed_batch(model, rng, unit_quaternion, n=4)
    batch = BatchPlant(model)
    bad_q = q.copy()
    bad_q[2, 0] = np.nan
    with pytest.raises(StateError, match="q of vehicle 2 is not finite"):
        batch.step(bad_q, v, inp, 1e-3, loads)
    bad_q = q.copy()
    bad_q[1, 3:7] *= 1.1
    with pytest.raises(StateError, match="base quaternion of vehicle 1 is not unit"):
        batch.step(bad_q, v, inp, 1e-3, loads)
    with pytest.raises(StateError, match=r"v must have shape \(N, 9\)"):
        batch.step(q, v[:, :8], inp, 1e-3, loads)
    with pytest.raises(StateError, match=r"rotor_speed_rad_s must have shape \(N, 4\)"):
        batch.step(q, v, BatchInput(inp.rotor_speed_rad_s[:3]), 1e-3, loads)
    with pytest.raises(StateError, match="load_mass_kg of vehicle 3"):
        batch.step(q, v, inp, 1e-3, [0.1, 0.1, 0.1, -1.0])
    with pytest.raises(StateError, match="external_forces must hold one tuple per vehicle"):
        batch.step(q, v, BatchInput(inp.rotor_speed_rad_s, external_forces=[()]), 1e-3, 0.1)
    with pytest.raises(StateError, match="inputs must be a BatchInput"):
        batch.step(q, v, inp.rotor_speed_rad_s, 1e-3, loads)
    for dt in (0.0, -1e-3, 0.5, float("nan"), "0.001"):
        with pytest.raises(IntegrationError, match="time step must be in"):
            batch.step(q, v, inp, dt, loads)
    with pytest.raises(ModelError, match="free-flyer root"):
        BatchPlant(QuadManipModel.from_params(root="pivot"))
    with pytest.raises(IntegrationError, match="n_threads"):
        BatchPlant(model, n_threads=0)
