"""Plant: conservation laws, convergence orders, hover equilibrium, external forces."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from quadmanip import ExternalForce, IntegrationError, Plant, PlantInput
from quadmanip.plant import INTEGRATORS

NO_ROTORS = PlantInput(np.zeros(4))


def _tumbling_start(model):
    """A tumbling free flyer with a moving arm, and rotor inputs + arm torques held on."""
    lay = model.layout
    q0 = model.configuration((0.0, 0.0, 1.0), (1.0, 0.0, 0.0, 0.0), (0.3, 0.8, -0.5))
    v0 = np.zeros(lay.nv)
    v0[lay.base_linear_velocity] = (0.2, -0.1, 0.3)
    v0[lay.base_angular_velocity] = (1.5, -1.0, 2.0)
    v0[lay.arm_v] = (1.0, -2.0, 3.0)
    hover = np.sqrt(model.hover_rotor_speed_sq(Plant(model).rotors.thrust_coefficient_N_s2))
    speeds = hover * np.array([1.02, 0.97, 1.0, 1.01])
    torque = model.arm_gravity_torque(q0) + np.array([0.002, -0.003, 0.002])
    return q0, v0, PlantInput(speeds, torque)


def _run(plant, q, v, inp, dt, duration):
    for _ in range(round(duration / dt)):
        q, v = plant.step(q, v, inp, dt)
    return q, v


def _drifts(plant, q, v, dt, duration):
    """Largest relative drift of energy, linear and angular momentum over the run."""
    e0 = plant.energy(q, v)
    m0 = plant.momentum_world(q, v)
    worst = np.zeros(3)
    for i in range(round(duration / dt)):
        q, v = plant.step(q, v, NO_ROTORS, dt)
        if i % 50 == 49:
            m = plant.momentum_world(q, v)
            worst = np.maximum(
                worst,
                [
                    abs(plant.energy(q, v) - e0) / abs(e0),
                    np.linalg.norm(m[:3] - m0[:3]) / np.linalg.norm(m0[:3]),
                    np.linalg.norm(m[3:] - m0[3:]) / np.linalg.norm(m0[3:]),
                ],
            )
    return worst


def test_conservation_in_zero_gravity(model, rng):
    """No gravity, no input, arm swinging: energy and momenta are constants of the motion."""
    model.gravity_m_s2 = 0.0
    lay = model.layout
    q = model.configuration(rng.normal(size=3), (1.0, 0.0, 0.0, 0.0), rng.uniform(-1, 1, 3))
    v = np.zeros(lay.nv)
    v[lay.base_linear_velocity] = 0.3 * rng.normal(size=3)
    v[lay.base_angular_velocity] = 0.5 * rng.normal(size=3)
    v[lay.arm_v] = 3.0 * rng.normal(size=3)
    rk = _drifts(Plant(model, integrator="rkmk4"), q, v, 1e-3, 5.0)
    se = _drifts(Plant(model, integrator="semi_implicit_euler"), q, v, 1e-3, 5.0)
    print(
        f"\nrelative drift over 5 s at 1 ms (energy, linear, angular momentum):\n"
        f"  rkmk4               {rk[0]:.2e} {rk[1]:.2e} {rk[2]:.2e}\n"
        f"  semi_implicit_euler {se[0]:.2e} {se[1]:.2e} {se[2]:.2e}"
    )
    assert np.all(rk <= 1e-8), f"rkmk4 drifts {rk}"
    assert se[0] > 100 * rk[0], f"semi-implicit Euler energy drift {se[0]:.2e} vs {rk[0]:.2e}"


@pytest.mark.parametrize(
    "integrator, steps, reference_dt, bounds",
    [
        ("rkmk4", (4e-3, 2e-3, 1e-3), 2.5e-4, (12.0, 20.0)),
        ("semi_implicit_euler", (4e-3, 2e-3, 1e-3), 2.5e-4, (1.7, 2.5)),
    ],
)
def test_convergence_order(model, integrator, steps, reference_dt, bounds):
    """Error ratio per halving of dt: 2^4 for RKMK4, 2^1 for semi-implicit Euler."""
    q0, v0, inp = _tumbling_start(model)
    duration = 0.5
    q_ref, v_ref = _run(Plant(model, integrator="rkmk4"), q0, v0, inp, reference_dt, duration)
    plant = Plant(model, integrator=integrator)
    errors = []
    for dt in steps:
        q, v = _run(plant, q0, v0, inp, dt, duration)
        errors.append(
            np.linalg.norm(pin.difference(model.model, q_ref, q)) + np.linalg.norm(v - v_ref)
        )
    ratios = [errors[i] / errors[i + 1] for i in range(len(errors) - 1)]
    print(f"\n{integrator}: errors {[f'{e:.2e}' for e in errors]}, ratios {np.round(ratios, 2)}")
    assert all(bounds[0] <= r <= bounds[1] for r in ratios), f"{integrator} ratios {ratios}"


@pytest.mark.parametrize("integrator", INTEGRATORS)
def test_hover_is_an_equilibrium(model, integrator):
    lay = model.layout
    plant = Plant(model, integrator=integrator)
    speed = np.sqrt(model.hover_rotor_speed_sq(plant.rotors.thrust_coefficient_N_s2))
    inp = PlantInput(np.full(4, speed))
    q0 = model.configuration((0.3, -0.2, 1.0))
    q, v = _run(plant, q0.copy(), np.zeros(lay.nv), inp, 1e-3, 1.0)
    position_drift = np.linalg.norm(q[lay.base_position] - q0[lay.base_position])
    attitude_drift = np.linalg.norm(pin.difference(model.model, q0, q)[lay.base_angular_velocity])
    print(
        f"\nhover {integrator}: position drift {position_drift:.1e} m, "
        f"attitude drift {attitude_drift:.1e} rad"
    )
    assert position_drift <= 1e-9 and attitude_drift <= 1e-9
    # the test can fail: 1 % less thrust makes it sink by about g/100 · t²/2 ≈ 5 cm
    q, _ = _run(
        plant, q0.copy(), np.zeros(lay.nv), PlantInput(np.full(4, speed * 0.995)), 1e-3, 1.0
    )
    assert q[lay.base_position][2] < q0[lay.base_position][2] - 0.04


def test_external_force_matches_jacobian_transpose(model, rng, unit_quaternion):
    """a(f) - a(0) = M⁻¹ Jᵀ (f, r × f + τ) with J the frame Jacobian (LOCAL_WORLD_ALIGNED)."""
    plant = Plant(model)
    fid = model.end_effector_frame_id
    for point in ((0.0, 0.0, 0.0), (0.01, -0.02, 0.015)):
        for _ in range(20):
            q = model.configuration(rng.normal(size=3), unit_quaternion(rng), rng.uniform(-2, 2, 3))
            v = rng.normal(size=model.layout.nv)
            speeds = rng.uniform(300.0, 600.0, 4)
            force, torque = rng.normal(size=3), 0.05 * rng.normal(size=3)
            ext = ExternalForce(tuple(force), "end_effector", point, tuple(torque))
            a0 = plant.acceleration(q, v, PlantInput(speeds))
            a1 = plant.acceleration(q, v, PlantInput(speeds, external_forces=(ext,)))
            jac = pin.computeFrameJacobian(
                model.model, model.data, q, fid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
            )
            rot = model.data.oMf[fid].rotation
            lever = rot @ np.asarray(point)
            mass = pin.crba(model.model, model.data, q)
            mass = np.triu(mass) + np.triu(mass, 1).T
            wrench = np.concatenate([force, np.cross(lever, force) + torque])
            expected = np.linalg.solve(mass, jac.T @ wrench)
            np.testing.assert_allclose(
                a1 - a0, expected, rtol=1e-9, atol=1e-9 * np.abs(expected).max()
            )


def test_step_rejects_bad_time_step(model):
    plant = Plant(model)
    q, v = model.configuration(), np.zeros(model.layout.nv)
    for dt in (0.0, -1e-3, 0.5, float("nan")):
        with pytest.raises(IntegrationError, match="time step"):
            plant.step(q, v, NO_ROTORS, dt)
    with pytest.raises(IntegrationError, match="rkmk4"):
        Plant(model, integrator="euler")
