"""Arm servo: exact reference filter, inertia-scaled PD, gravity compensation, clipping."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from quadmanip.control.arm_servo import ArmServo, ArmServoGains


def test_reference_filter_is_the_critically_damped_step_response(model):
    servo = ArmServo(model, ArmServoGains(reference_natural_frequency_rad_s=2.0))
    q = model.configuration()
    v = np.zeros(model.layout.nv)
    state = servo.initial_state(q)
    target = np.array([1.0, -0.5, 0.25])
    dt = 0.01
    for k in range(1, 301):
        _, state = servo.compute(state, q, v, target, dt)
        t = k * dt
        expected = target * (1.0 - (1.0 + 2.0 * t) * np.exp(-2.0 * t))
        np.testing.assert_allclose(state.reference_rad, expected, atol=1e-12)
        np.testing.assert_allclose(
            state.reference_rate_rad_s, target * 4.0 * t * np.exp(-2 * t), atol=1e-12
        )


def test_torque_on_the_reference_gives_the_reference_acceleration_on_a_free_base(model, rng):
    """On the reference (e = ė = 0), at rest, the torque minus gravity compensation is
    M_eff θ̈_ref: applied to the FREE-FLYING vehicle (no gravity, no rotor wrench) it gives the
    joints exactly θ̈_ref (ABA), while the base recoils."""
    servo = ArmServo(model)
    m = servo.model
    for _ in range(20):
        angles = rng.uniform(-1.5, 1.5, 3)
        q = model.configuration(arm_angles_rad=angles)
        v = np.zeros(model.layout.nv)
        state = servo.initial_state(q)
        target = angles + rng.normal(scale=0.05, size=3)
        out, _ = servo.compute(state, q, v, target, 1e-3)
        gravity = pin.computeGeneralizedGravity(m.model, m.data, q)[model.layout.arm_v]
        tau = np.zeros(model.layout.nv)
        tau[model.layout.arm_v] = out.torque_Nm - gravity
        no_gravity = m.model.copy()
        no_gravity.gravity.linear[:] = 0.0
        a = pin.aba(no_gravity, no_gravity.createData(), q, v, tau)
        np.testing.assert_allclose(a[model.layout.arm_v], out.reference_accel_rad_s2, atol=1e-9)
        assert np.linalg.norm(a[model.layout.base_angular_velocity]) > 0.0  # the base recoils


def _joint_error_response(model, servo, joint, arm_angles, duration_s=0.25, dt=1e-3):
    """Free-flying vehicle (``model`` without gravity) and no thrust, arm at rest on its
    reference except a
    0.01 rad error on ``joint``: the error of that joint over time (plant: RKMK4, ABA)."""
    from quadmanip import Plant, PlantInput

    plant = Plant(model)
    q = model.configuration((0.0, 0.0, 1.0), arm_angles_rad=arm_angles)
    v = np.zeros(model.layout.nv)
    state = servo.initial_state(q, load_mass_estimate_kg=model.load_mass_kg)  # load known
    ref = np.array(arm_angles, dtype=float)
    q[model.layout.arm_q.start + joint] -= 0.01
    errors = []
    for _ in range(int(round(duration_s / dt))):
        errors.append(ref[joint] - q[model.layout.arm_q][joint])
        out, state = servo.compute(state, q, v, ref, dt)
        q, v = plant.step(q, v, PlantInput(np.zeros(4), out.torque_Nm), dt)
    return np.arange(len(errors)) * dt, np.array(errors)


def test_every_joint_has_the_designed_bandwidth_on_the_flying_vehicle(model):
    """The measured error response of each joint on the free-flying vehicle is the designed
    critically damped one, e(t) = e0 (1 + ωb t) exp(-ωb t) with ωb = 40 rad/s: the fitted ωb
    is within 2 % on every joint, in two arm poses (with the fixed-base block M_aa instead, the
    shoulder of the hanging arm already lands at 42.4 rad/s)."""
    wb = ArmServoGains().bandwidth_rad_s
    for pose in ((0.0, 0.0, 0.0), (0.3, 1.2, 0.6)):
        for joint in range(3):
            weightless = model.copy()
            weightless.gravity_m_s2 = 0.0
            servo = ArmServo(weightless)
            t, e = _joint_error_response(weightless, servo, joint, pose)
            e0 = e[0]

            grid = np.linspace(5.0, 300.0, 29501)  # 0.01 rad/s resolution
            shapes = (1.0 + grid[:, None] * t) * np.exp(-grid[:, None] * t)
            fitted = grid[np.argmin(np.sum((e - e0 * shapes) ** 2, axis=1))]
            print(f"pose {pose} joint {joint + 1}: fitted bandwidth {fitted:.2f} rad/s")
            assert abs(fitted - wb) < 0.02 * wb, (pose, joint, fitted)


def test_gravity_compensation_follows_the_load_estimate(model):
    servo = ArmServo(model)
    q = model.configuration(arm_angles_rad=(0.0, np.pi / 2, 0.0))
    v = np.zeros(model.layout.nv)
    state = servo.initial_state(q)
    out0, _ = servo.compute(state, q, v, q[model.layout.arm_q], 1e-3)
    out1, _ = servo.compute(
        servo.switch_load_estimate(state, 0.11), q, v, q[model.layout.arm_q], 1e-3
    )
    # The load at 0.12 m from the shoulder, horizontal arm: Δτ_shoulder = m g l.
    lever = np.linalg.norm(model.frame_position_base(q[model.layout.arm_q], "end_effector"))
    assert abs(abs(out1.torque_Nm[1] - out0.torque_Nm[1]) - 0.11 * 9.81 * lever) < 1e-9


def test_torque_is_clipped_and_reported(model):
    servo = ArmServo(model)
    q = model.configuration()
    v = np.zeros(model.layout.nv)
    state = servo.initial_state(q)
    state = type(state)(np.array([0.0, 2.5, 0.0]), np.zeros(3), 0.11)  # huge error, loaded
    out, _ = servo.compute(state, q, v, np.array([0.0, 2.5, 0.0]), 1e-3)
    assert out.saturated[1] and abs(out.torque_Nm[1]) == 2.0
