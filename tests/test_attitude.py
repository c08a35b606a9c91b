"""Eq. (20) and Theorem 3.2 on a rigid-body attitude plant with a frozen arm."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from quadmanip import quaternion as quat
from quadmanip.control.attitude import (
    AttitudeGains,
    attitude_torque,
    attitude_torque_single,
)
from quadmanip.control.certifier import certify_gains, worst_gamma_arm
from quadmanip.errors import ParameterError

GAINS = AttitudeGains()
N_RANDOM, N_FLIPPED = 500, 60
DT, T_MAX = 0.005, 30.0


def _random_quats(rng, n):
    q = rng.normal(size=(n, 4))
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def test_gains_validation():
    with pytest.raises(ParameterError, match="rho"):
        AttitudeGains(rho=(1.0, -1.0, 1.0))
    with pytest.raises(ParameterError, match="3 components"):
        AttitudeGains(lambda_=(1.0, 1.0))


def test_law_matches_eq20_and_backends_agree(rng):
    n = 300
    q, qd = _random_quats(rng, n), _random_quats(rng, n)
    w = rng.normal(scale=3.0, size=(n, 3))
    gh = rng.normal(scale=0.2, size=(n, 3))
    out = attitude_torque(GAINS, q, qd, w, gh)
    qe = quat.error_quaternion(q, qd)
    np.testing.assert_allclose(out.error_quat_wxyz, qe, atol=1e-15)
    lam, rho = GAINS.lambda_array, GAINS.rho_array
    m1, m2 = GAINS.inner_limit_array, GAINS.outer_limit_array
    expected = -np.clip(gh + np.clip(lam * (w + rho * qe[:, 1:]), -m1, m1), -m2, m2)
    np.testing.assert_allclose(out.torque_body_Nm, expected, atol=1e-15)
    assert np.all(np.abs(out.torque_body_Nm) <= m2)
    for i in range(0, n, 37):
        single = attitude_torque_single(GAINS, q[i], qd[i], w[i], gh[i])
        np.testing.assert_allclose(single.torque_body_Nm, out.torque_body_Nm[i], atol=1e-15)
        np.testing.assert_array_equal(single.inner_saturated, out.inner_saturated[i])
        np.testing.assert_array_equal(single.outer_saturated, out.outer_saturated[i])


def test_law_cancels_gamma_arm_in_the_linear_zone():
    q = quat.from_axis_angle(np.array([1.0, 0.0, 0.0]), 0.01)
    gh = np.array([0.1, -0.05, 0.0])
    out = attitude_torque(GAINS, q, quat.IDENTITY_WXYZ, np.zeros(3), gh)
    # Γ + Γarm = −λ ρ qe_v: the arm torque is cancelled (sign of eq. 20).
    np.testing.assert_allclose(
        out.torque_body_Nm + gh, -GAINS.kappa * out.error_quat_wxyz[1:], atol=1e-15
    )


def _frozen_arm_cases(model, rng, n):
    """Composite inertia about the CoM (Pinocchio, arm frozen) and the free-flight Γarm."""
    lo, hi = 0.0, 0.11
    limits = model.arm_joint_limits_rad
    inertia = np.empty((n, 3, 3))
    gamma = np.empty((n, 3))
    for k in range(n):
        m = model.copy()
        m.set_load_mass(rng.uniform(lo, hi))
        angles = rng.uniform(limits[:, 0], limits[:, 1])
        q = m.configuration(arm_angles_rad=angles)
        pin.crba(m.model, m.data, q)
        inertia[k] = m.data.Ycrb[1].inertia  # rotational inertia about the composite CoM
        thrust = rng.uniform(m.total_mass_kg * m.gravity_m_s2, 11.5)
        gamma[k] = m.gamma_arm(angles, thrust_N=thrust)
    return inertia, gamma


def test_domain_of_attraction_and_lyapunov(model, rng):
    cert = certify_gains(model, GAINS)
    assert cert.passed
    delta = np.maximum(worst_gamma_arm(model, 0.0, 11.5), worst_gamma_arm(model, 0.11, 11.5))
    n = N_RANDOM + N_FLIPPED
    q = _random_quats(rng, n)
    # Within 1° of upside down: a rotation by 180° − (< 1°) about a horizontal axis.
    phi = rng.uniform(0, 2 * np.pi, N_FLIPPED)
    axis = np.stack([np.cos(phi), np.sin(phi), np.zeros(N_FLIPPED)], axis=1)
    q[N_RANDOM:] = quat.from_axis_angle(axis, np.pi - np.radians(rng.uniform(0, 1, N_FLIPPED)))
    w = rng.normal(size=(n, 3))
    w *= (rng.uniform(0, 5.0, n) / np.linalg.norm(w, axis=1))[:, None]
    inertia, gamma = _frozen_arm_cases(model, rng, n)
    assert np.all(np.abs(gamma) <= delta + 1e-12)
    inv_inertia = np.linalg.inv(inertia)
    identity = np.broadcast_to(quat.IDENTITY_WXYZ, (n, 4))
    kappa = float(GAINS.kappa[0])

    def torque(qq, ww):
        return attitude_torque(GAINS, qq, identity, ww, gamma)

    def rhs(qq, ww):
        out = torque(qq, ww)
        jw = np.einsum("nij,nj->ni", inertia, ww)
        gyro = np.stack(
            [
                ww[:, 1] * jw[:, 2] - ww[:, 2] * jw[:, 1],
                ww[:, 2] * jw[:, 0] - ww[:, 0] * jw[:, 2],
                ww[:, 0] * jw[:, 1] - ww[:, 1] * jw[:, 0],
            ],
            axis=1,
        )
        dw = np.einsum("nij,nj->ni", inv_inertia, -gyro + out.torque_body_Nm + gamma)
        dq = 0.5 * quat.multiply(qq, np.concatenate([np.zeros((n, 1)), ww], axis=1))
        return dq, dw, out

    def lyapunov(qq, ww):
        return 0.5 * np.einsum("ni,nij,nj->n", ww, inertia, ww) + 2 * kappa * (1 - np.abs(qq[:, 0]))

    v_prev = lyapunov(q, w)
    v_scale = v_prev.copy()
    converged_at = np.full(n, np.nan)
    worst_increase = worst_crossing = 0.0
    q_prev0 = q[:, 0].copy()
    t = 0.0
    while t < T_MAX:
        k1q, k1w, out = rhs(q, w)
        assert not np.any(out.outer_saturated), "σ_M2 left its linear zone"
        assert np.all(np.abs(out.torque_body_Nm) <= GAINS.outer_limit_array)
        k2q, k2w, _ = rhs(q + 0.5 * DT * k1q, w + 0.5 * DT * k1w)
        k3q, k3w, _ = rhs(q + 0.5 * DT * k2q, w + 0.5 * DT * k2w)
        k4q, k4w, _ = rhs(q + DT * k3q, w + DT * k3w)
        q = q + DT / 6 * (k1q + 2 * k2q + 2 * k3q + k4q)
        q /= np.linalg.norm(q, axis=1, keepdims=True)
        w = w + DT / 6 * (k1w + 2 * k2w + 2 * k3w + k4w)
        t += DT
        v_now = lyapunov(q, w)
        increase = (v_now - v_prev) / v_scale
        # The law switches sign where qe0 changes sign (hemisphere choice): RK4 is only
        # first order across that discontinuity, so those steps get their own tolerance.
        crossing = np.sign(q[:, 0]) != np.sign(q_prev0)
        q_prev0 = q[:, 0].copy()
        worst_increase = max(worst_increase, float(np.max(increase[~crossing], initial=0.0)))
        worst_crossing = max(worst_crossing, float(np.max(increase[crossing], initial=0.0)))
        v_prev = v_now
        qe_v = np.linalg.norm(quat.positive_hemisphere(q)[:, 1:], axis=1)
        done = (qe_v < 1e-3) & (np.linalg.norm(w, axis=1) < 1e-3)
        converged_at[done & np.isnan(converged_at)] = t
        converged_at[~done] = np.nan  # must stay converged
        if np.all(done):
            break
    assert np.all(np.isfinite(converged_at)), f"{np.sum(np.isnan(converged_at))} did not converge"
    # V never increases beyond the integration tolerance (relative to its initial value).
    assert worst_increase < 1e-9, worst_increase
    assert worst_crossing < 1e-3, worst_crossing
    print(
        f"DOA: {n} cases converged; worst time {np.max(converged_at):.2f} s "
        f"(flipped: {np.max(converged_at[N_RANDOM:]):.2f} s); worst relative V increase "
        f"{worst_increase:.2e} (hemisphere-crossing steps: {worst_crossing:.2e})"
    )
