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


def test_torque_is_inverse_dynamics_on_the_reference(model, rng):
    """On the reference (e = ė = 0) the torque is M_arm θ̈_ref + gravity (RNEA check)."""
    servo = ArmServo(model)
    for _ in range(20):
        angles = rng.uniform(-1.5, 1.5, 3)
        q = model.configuration(arm_angles_rad=angles)
        rate = rng.normal(scale=0.3, size=3)
        v = np.zeros(model.layout.nv)
        v[model.layout.arm_v] = rate
        state = servo.initial_state(q)
        state = type(state)(angles.copy(), rate.copy(), 0.0)
        target = angles + rng.normal(scale=0.05, size=3)
        out, _ = servo.compute(state, q, v, target, 1e-3)
        m = servo.model
        a = np.zeros(model.layout.nv)
        a[model.layout.arm_v] = out.reference_accel_rad_s2
        # Base held (a_base = 0), no velocity terms: τ = M a + g.
        tau = pin.rnea(m.model, m.data, q, np.zeros(model.layout.nv), a)[model.layout.arm_v]
        np.testing.assert_allclose(out.torque_Nm, tau, atol=1e-12)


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
