"""Position chains (both forms), bumpless integral inversion, and the desired attitude."""

from __future__ import annotations

import numpy as np
import pytest

from quadmanip import quaternion as quat
from quadmanip.control.position import (
    AxisGains,
    PositionGains,
    desired_attitude_and_thrust,
    integral_for_acceleration,
    position_acceleration,
    position_acceleration_single,
)
from quadmanip.errors import ParameterError

G = 9.81


@pytest.mark.parametrize("form", ["nested", "paper"])
def test_chains_converge_with_bounded_r(rng, form):
    gains = PositionGains(form=form)
    n, dt = 300, 0.01
    e = rng.uniform(-5.0, 5.0, size=(n, 3))
    v = rng.uniform(-3.0, 3.0, size=(n, 3))
    xi = np.zeros((n, 3)) if form == "paper" else rng.uniform(-2.0, 2.0, size=(n, 3))
    rbar = gains.array("rbar")
    converged = np.zeros((n, 3), dtype=bool)
    for _ in range(int(120.0 / dt)):
        r = position_acceleration(gains, xi, e, v).accel_m_s2
        assert np.all(np.abs(r) <= rbar + 1e-12)
        # Exact zero-order-hold step of ∫e, e, v with r held.
        xi = xi + dt * e + dt**2 / 2 * v + dt**3 / 6 * r
        e = e + dt * v + dt**2 / 2 * r
        v = v + dt * r
        converged = (np.abs(e) < 1e-3) & (np.abs(v) < 1e-3)
        if converged.all():
            break
    assert converged.all(), f"{(~converged).sum()} chains did not converge ({form})"


def test_nested_linear_poles():
    gains = PositionGains()
    a1, a2, a3 = gains.array("a1"), gains.array("a2"), gains.array("a3")
    h = 1e-7  # linear zone: finite differences of r give the characteristic polynomial
    zero = np.zeros(3)
    d_xi = position_acceleration(gains, zero + h, zero, zero).accel_m_s2 / h
    d_e = position_acceleration(gains, zero, zero + h, zero).accel_m_s2 / h
    d_v = position_acceleration(gains, zero, zero, zero + h).accel_m_s2 / h
    np.testing.assert_allclose(-d_xi, a1 * a2 * a3, rtol=1e-6)
    np.testing.assert_allclose(-d_e, a1 * a2 + a1 * a3 + a2 * a3, rtol=1e-6)
    np.testing.assert_allclose(-d_v, a1 + a2 + a3, rtol=1e-6)


def test_single_state_backend_agrees(rng):
    for form in ("nested", "paper"):
        gains = PositionGains(form=form)
        x = rng.normal(scale=2.0, size=(100, 3, 3))
        batch = position_acceleration(gains, x[:, 0], x[:, 1], x[:, 2])
        for k in range(0, 100, 7):
            one = position_acceleration_single(gains, x[k, 0], x[k, 1], x[k, 2])
            np.testing.assert_allclose(one.accel_m_s2, batch.accel_m_s2[k], atol=1e-15)
            np.testing.assert_array_equal(one.saturated, batch.saturated[k])


def test_integral_inversion(rng):
    for form in ("nested", "paper"):
        gains = PositionGains(form=form)
        e = rng.normal(scale=0.05, size=(200, 3))
        v = rng.normal(scale=0.05, size=(200, 3))
        target = rng.uniform(-0.3, 0.3, size=(200, 3))  # within ς a3 on every axis
        xi, exact = integral_for_acceleration(gains, target, e, v)
        r = position_acceleration(gains, xi, e, v).accel_m_s2
        np.testing.assert_allclose(r[exact], target[exact], atol=1e-12)
        assert exact.mean() > 0.9


def test_gain_validation():
    with pytest.raises(ParameterError, match="a2"):
        AxisGains(1.0, -1.0, 1.0, 1.0)
    with pytest.raises(ParameterError, match="form"):
        PositionGains(form="teel")


def test_desired_attitude(rng):
    n = 2000
    r = rng.normal(scale=4.0, size=(n, 3))
    # Near-horizontal thrust: r_z close to -g.
    r[: n // 4, 2] = -G + rng.normal(scale=1e-3, size=n // 4)
    yaw = rng.uniform(-np.pi, np.pi, n)
    mass = rng.uniform(0.5, 1.0, n)
    out = desired_attitude_and_thrust(r, yaw, mass, 11.5, G)
    f = r + np.array([0.0, 0.0, G])
    b3 = f / np.linalg.norm(f, axis=1, keepdims=True)
    rot = quat.rotation_matrix(out.quat_desired_wxyz)
    np.testing.assert_allclose(rot[:, :, 2], b3, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(out.quat_desired_wxyz, axis=1), 1.0, atol=1e-12)
    yaw_out = quat.euler_zyx_from_quaternion(out.quat_desired_wxyz)[:, 2]
    np.testing.assert_allclose(np.angle(np.exp(1j * (yaw_out - yaw))), 0.0, atol=1e-9)
    raw = mass * np.linalg.norm(f, axis=1)
    np.testing.assert_allclose(out.thrust_N, np.clip(raw, 0.1, 11.5))
    np.testing.assert_array_equal(out.thrust_clamped, (raw < 0.1) | (raw > 11.5))
    for k in range(0, n, 97):  # the single-state path runs the same law
        one = desired_attitude_and_thrust(r[k], yaw[k], mass[k], 11.5, G)
        np.testing.assert_allclose(one.quat_desired_wxyz, out.quat_desired_wxyz[k], atol=1e-14)
        assert float(one.thrust_N) == pytest.approx(out.thrust_N[k])


def test_desired_attitude_degenerate_cases():
    # Thrust exactly horizontal, across the heading (ψ = 0, b3 = ±y): R(qd) e1 is the heading.
    for sign in (1.0, -1.0):
        out = desired_attitude_and_thrust(np.array([0.0, sign * 5.0, -G]), 0.0, 0.7, 11.5, G)
        rot = quat.rotation_matrix(out.quat_desired_wxyz)
        np.testing.assert_allclose(rot[:, 2], [0.0, sign, 0.0], atol=1e-12)
        np.testing.assert_allclose(rot[:, 0], [1.0, 0.0, 0.0], atol=1e-12)
    # Zero thrust demand: b3 = e3 and u at its floor.
    out = desired_attitude_and_thrust(np.array([0.0, 0.0, -G]), 0.3, 0.7, 11.5, G)
    np.testing.assert_allclose(quat.rotation_matrix(out.quat_desired_wxyz)[:, 2], [0, 0, 1])
    assert out.thrust_N == 0.1 and bool(out.thrust_clamped)
