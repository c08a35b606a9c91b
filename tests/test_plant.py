"""Plant: conservation laws, convergence orders, hover equilibrium, external forces."""

from __future__ import annotations

import math
import re
import warnings

import numpy as np
import pinocchio as pin
import pytest

from quadmanip import ExternalForce, IntegrationError, Plant, PlantInput, StateError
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


# --------------------------------------------------- the API boundary of Plant.step
def _hover_input(model) -> PlantInput:
    hover = np.sqrt(model.hover_rotor_speed_sq(Plant(model).rotors.thrust_coefficient_N_s2))
    return PlantInput(np.full(4, hover), model.arm_gravity_torque(model.configuration()))


@pytest.mark.parametrize("integrator", INTEGRATORS)
def test_step_accepts_array_likes_and_gives_the_same_state(model, integrator):
    plant = Plant(model, integrator=integrator)
    q, v, inp = _tumbling_start(model)
    q_ref, v_ref = plant.step(q, v, inp, 1e-3)
    listed = PlantInput(list(inp.rotor_speed_rad_s), tuple(inp.arm_torque_Nm))
    q1, v1 = plant.step(list(q), v.tolist(), listed, np.float64(1e-3))
    assert isinstance(q1, np.ndarray) and isinstance(v1, np.ndarray)
    assert np.array_equal(q1, q_ref) and np.array_equal(v1, v_ref)


@pytest.mark.parametrize(
    "dt", ["0.001", None, True, [1e-3], np.array([1e-3]), 0.0, -1e-3, 0.021, math.nan, math.inf]
)
def test_step_refuses_a_time_step_that_is_not_a_number_of_seconds(model, dt):
    plant = Plant(model)
    q, v = model.configuration(), np.zeros(model.layout.nv)
    with pytest.raises(IntegrationError, match=r"time step must be a number in \(0, 0.02\] s; got"):
        plant.step(q, v, NO_ROTORS, dt)


def test_step_refuses_wrong_shapes_and_types_by_name(model):
    plant = Plant(model)
    q, v = model.configuration(), np.zeros(model.layout.nv)
    cases = [
        ((q[:-1], v, NO_ROTORS), r"shapes \(10,\) and \(9,\).*shape \(9,\)"),
        ((q, np.zeros(10), NO_ROTORS), r"v must be .*shape \(10,\)"),
        ((q, np.zeros((9, 1)), NO_ROTORS), r"shape \(9, 1\)"),
        ((list("abcdefghij"), v, NO_ROTORS), "real numbers"),
        ((q, v, "rotors"), "must be a PlantInput; got str"),
        ((q, v, None), "must be a PlantInput; got NoneType"),
    ]
    for args, needle in cases:
        with pytest.raises(StateError, match=needle):
            plant.step(*args, 1e-3)


@pytest.mark.parametrize(
    ("kwargs", "needle"),
    [
        ({"rotor_speed_rad_s": "abcd"}, r"rotor_speed_rad_s .*shape \(4,\).*'abcd'"),
        ({"rotor_speed_rad_s": None}, "rotor_speed_rad_s .*None"),
        ({"rotor_speed_rad_s": [True] * 4}, "rotor_speed_rad_s .*real numbers"),
        ({"rotor_speed_rad_s": np.ones(5)}, r"rotor_speed_rad_s .*shape \(5,\)"),
        ({"rotor_speed_rad_s": np.ones(4), "arm_torque_Nm": [1.0, 2.0]}, "arm_torque_Nm"),
        ({"rotor_speed_rad_s": np.ones(4), "rotor_thrust_factor": "x"}, "rotor_thrust_factor"),
        ({"rotor_speed_rad_s": np.ones(4), "external_forces": [1]}, "external_forces"),
        (
            {"rotor_speed_rad_s": np.ones(4), "external_forces": ExternalForce((1.0, 0, 0))},
            "external_forces must be a tuple",
        ),
    ],
)
def test_plant_input_refuses_wrong_types_when_built(kwargs, needle):
    with pytest.raises(StateError, match=needle):
        PlantInput(**kwargs)


def test_external_force_refuses_wrong_types():
    with pytest.raises(StateError, match="force_world_N"):
        ExternalForce("abc")
    with pytest.raises(StateError, match="frame must be a frame name"):
        ExternalForce((1.0, 0.0, 0.0), frame=3)


# An entry above ~1e154 overflows the step's cheap size screen (a sum of squares) before the
# detailed checks take over: numpy warns about that, and the step then reports its own error.
_SCREEN_OVERFLOW = pytest.mark.filterwarnings("ignore:overflow encountered in dot:RuntimeWarning")


@_SCREEN_OVERFLOW
@pytest.mark.parametrize("integrator", INTEGRATORS)
@pytest.mark.parametrize(
    ("part", "value", "blown"),
    [
        ("base_angular_velocity", 1e200, "v[base_angular_velocity]"),
        ("base_angular_velocity", 1e150, "v[base_angular_velocity]"),
        ("arm_v", 1e200, "v[arm_v]"),
        ("rotor_speed_rad_s", 1e200, "v[base_linear_velocity]"),
    ],
)
def test_a_step_whose_result_is_not_finite_raises_naming_what_blew_up(
    model, integrator, part, value, blown
):
    """Finite but absurd inputs used to return NaN silently: the step must raise."""
    plant = Plant(model, integrator=integrator)
    q, v = model.configuration((0.0, 0.0, 1.0)), np.zeros(model.layout.nv)
    inp = _hover_input(model)
    if part == "rotor_speed_rad_s":
        inp = PlantInput(np.full(4, value), inp.arm_torque_Nm)
    else:
        v[getattr(model.layout, part)] = value
    with pytest.raises(IntegrationError, match=re.escape(blown)) as exc:
        plant.step(q, v, inp, 1e-3)
    message = str(exc.value)
    assert "non-finite" in message and f"{value:.3g}" in message and "\n" not in message
    with warnings.catch_warnings():  # the same error when warnings are errors (-W error)
        warnings.simplefilter("error")
        with pytest.raises(IntegrationError, match=re.escape(blown)):
            plant.step(q, v, inp, 1e-3)


@_SCREEN_OVERFLOW
def test_large_but_finite_states_still_step(model):
    """The cheap finiteness test may overflow (|v|² > 1e308) for a finite state: the detailed
    check must then accept it rather than refuse a legal value."""
    plant = Plant(model, integrator="semi_implicit_euler")
    q, v = model.configuration((0.0, 0.0, 1.0)), np.zeros(model.layout.nv)
    v[model.layout.base_linear_velocity] = (1e160, 0.0, 0.0)
    q1, v1 = plant.step(q, v, NO_ROTORS, 1e-3)
    assert np.all(np.isfinite(q1)) and v1[0] == pytest.approx(1e160)


def test_plant_constructor_and_diagnostics_refuse_wrong_types(model):
    from quadmanip import ModelError, ParameterError

    with pytest.raises(ModelError, match="needs a QuadManipModel; got str"):
        Plant("model")
    with pytest.raises(ParameterError, match="rotors must be a RotorParams"):
        Plant(model, rotors="fast")
    with pytest.raises(IntegrationError, match="integrator must be one of"):
        Plant(model, integrator=["rkmk4"])
    plant = Plant(model)
    q, v = model.configuration((0.0, 0.0, 1.0)), np.zeros(model.layout.nv)
    assert plant.energy(list(q), list(v)) == pytest.approx(plant.energy(q, v))
    with pytest.raises(StateError, match="shapes"):
        plant.energy(q[:4], v)
    with pytest.raises(StateError, match="PlantInput"):
        plant.acceleration(q, v, [1.0, 2.0, 3.0, 4.0])


@pytest.mark.parametrize("root", ["free_flyer", "pivot"])
def test_semi_implicit_euler_step_is_v_plus_dt_a_then_q_integrated(model, pivot_model, rng,
                                                                   random_state, root):
    """The Euler step (the kernels the engine's batched step shares) is
    ``v⁺ = v + dt a(q, v)`` with ``a`` Pinocchio's ABA of the plant's forces
    (:meth:`Plant.acceleration`: rotors, gyroscopic torque, air, external forces) and
    ``q⁺ = pin.integrate(q, dt v⁺)``, to round-off, at random states, with and without a push
    and air."""
    from quadmanip.scenario import Aerodynamics

    m = model if root == "free_flyer" else pivot_model
    air = Aerodynamics(rotor_drag_N_s2_per_m_rad=1.19e-4, yaw_drag_N_m_s_per_rad=2.75e-3,
                       body_drag_N_s2_per_m2=(0.00997, 0.00997, 0.0619))
    push = (ExternalForce((0.5, -0.2, 0.3), "end_effector"),)
    dt = 1e-3
    for aero in (None, air):
        plant = Plant(m, integrator="semi_implicit_euler", aero=aero)
        for i in range(10):
            q, v = random_state(m, rng)
            speeds = rng.uniform(300.0, 600.0, 4)
            inp = PlantInput(speeds, rng.uniform(-0.1, 0.1, 3), push if i % 2 else (),
                             rng.uniform(0.5, 1.0, 4) if i % 3 == 0 else None)
            v_want = v + dt * plant.acceleration(q, v, inp)
            q_want = pin.integrate(m.model, q, dt * v_want)
            q_got, v_got = plant.step(q, v, inp, dt)
            assert np.max(np.abs(v_got - v_want)) <= 1e-12 * max(1.0, np.max(np.abs(v_want)))
            assert np.max(np.abs(q_got - q_want)) <= 1e-13
            assert np.max(np.abs(q_got - q)) > 1e-6  # the step moved
