"""Defining properties of the control-law kernels (:mod:`quadmanip.kernels.control`) that the
comparisons of ``test_kernels.py`` leave open: the bumpless load switch keeps the thrust
vector, the array forms apply the laws to every row, and each flag means what its docstring
says, on the boundaries too."""

from __future__ import annotations

import numpy as np

from quadmanip import quaternion as quat
from quadmanip.control.attitude import AttitudeGains, attitude_torque
from quadmanip.control.position import (
    AxisGains,
    PositionGains,
    desired_attitude_and_thrust,
    integral_for_acceleration,
    position_acceleration,
)
from quadmanip.kernels import control as kc

G = 9.81
U_MAX, U_MIN = 11.5, 0.1
GAINS = PositionGains(AxisGains(0.8, 0.35, 0.3, 2.0), AxisGains(0.9, 0.4, 0.2, 2.5),
                      AxisGains(2.1, 1.05, 1.0, 7.0))


def _thrust_vector(coeffs, integral, e, v, accel_ff, yaw, mass_kg) -> np.ndarray:
    """``u b3`` [N] the flight controller commands: position law plus feed-forward, then
    eqs. (38)-(39) with the load estimate ``mass_kg``."""
    r, _ = kc.position_law(coeffs, integral, e, v)
    demand = tuple(r[j] + accel_ff[j] for j in range(3))
    u, _, b3, clamped = kc.desired_attitude_and_thrust(demand, yaw, mass_kg, U_MAX, G, U_MIN)
    return u * np.array(b3), clamped


def test_bumpless_integral_keeps_the_thrust_vector(rng):
    """After the load estimate changes from m̂_old to m̂_new, the new integral makes the
    controller command the thrust vector ``u b3`` it commanded with the old estimate and the
    old integral (README, difference 10), with and without a feed-forward acceleration."""
    coeffs = GAINS._arrays["coeffs"]  # what the position law reads
    checked = 0
    for i in range(300):
        integral = tuple(float(x) for x in rng.normal(size=3) * 0.05)
        e = tuple(float(x) for x in rng.normal(size=3) * 0.05)
        v = tuple(float(x) for x in rng.normal(size=3) * 0.05)
        ff = (0.0, 0.0, 0.0) if i % 3 == 0 else tuple(float(x) for x in rng.normal(size=3) * 0.4)
        yaw = float(rng.uniform(-3, 3))
        m_old, m_new = (float(x) for x in rng.uniform(0.65, 0.85, 2))
        before, clamped_before = _thrust_vector(coeffs, integral, e, v, ff, yaw, m_old)
        new_integral = kc.bumpless_integral(coeffs, integral, e, v, ff, yaw, m_old, m_new,
                                            U_MAX, G, U_MIN)
        # the acceleration the law must then give, u_old b3 / m̂_new − g e3 − a_ff: the
        # switch can be bumpless only where it is within the integral channel's reach
        need = before / m_new - np.array([0.0, 0.0, G]) - np.array(ff)
        _, exact = kc.integral_for_acceleration(coeffs, tuple(need), e, v)
        after, clamped_after = _thrust_vector(coeffs, new_integral, e, v, ff, yaw, m_new)
        if clamped_before or clamped_after or not all(exact):
            continue
        checked += 1
        np.testing.assert_allclose(after, before, rtol=0, atol=1e-9 * np.linalg.norm(before))
    assert checked > 200


def test_array_forms_apply_the_law_to_every_row(rng):
    """The array forms (several states at once) satisfy the laws' properties in each row:
    the integral that the reset returns gives back the target through the position law where
    it says it is exact (and only there is the target within reach), each row's saturation
    flags are those of the law at that state, and the desired attitude turns e3 onto
    b3 = f/|f| with the thrust clamped to its range."""
    n = 200
    e, v = rng.normal(size=(n, 3)) * 0.1, rng.normal(size=(n, 3)) * 0.1
    target = rng.normal(size=(n, 3)) * np.where(np.arange(n) % 2, 0.3, 6.0)[:, None]
    integral, exact = integral_for_acceleration(GAINS, target, e, v)
    assert exact.any() and (~exact).any()
    law = position_acceleration(GAINS, integral, e, v)
    got = law.accel_m_s2
    np.testing.assert_allclose(got[exact], target[exact], rtol=0, atol=1e-9)
    assert np.all(np.abs(got[~exact] - target[~exact]) > 1e-6)
    coeffs = GAINS._arrays["coeffs"]  # what the position law reads
    flags = [kc.position_law(coeffs, tuple(integral[k]), tuple(e[k]), tuple(v[k]))[1]
             for k in range(n)]
    np.testing.assert_array_equal(law.saturated, np.array(flags))
    assert law.saturated.any() and (~law.saturated).any()

    accel = rng.normal(size=(n, 3)) * 3.0
    yaw, mass = rng.uniform(-3, 3, n), rng.uniform(0.5, 1.2, n)
    out = desired_attitude_and_thrust(accel, yaw, mass, U_MAX, G, U_MIN)
    f = accel + np.array([0.0, 0.0, G])
    b3 = f / np.linalg.norm(f, axis=1, keepdims=True)
    np.testing.assert_allclose(out.thrust_direction_world, b3, rtol=0, atol=1e-12)
    for k in range(n):
        np.testing.assert_allclose(
            quat.rotation_matrix(out.quat_desired_wxyz[k]) @ [0.0, 0.0, 1.0], b3[k], atol=1e-12)
    wanted = mass * np.linalg.norm(f, axis=1)
    np.testing.assert_allclose(out.thrust_N, np.clip(wanted, U_MIN, U_MAX), rtol=1e-14)
    np.testing.assert_array_equal(out.thrust_clamped, (wanted < U_MIN) | (wanted > U_MAX))
    assert out.thrust_clamped.any() and (~out.thrust_clamped).any()


def test_attitude_array_form_flags_say_which_level_acts(rng):
    """Eq. (20) row by row, read through its flags: no flag, the linear law
    ``−(Γ̂ + λ (w + ρ qe_v))``; the inner flag alone, ``−(Γ̂ + M1 sign(·))``; the outer flag,
    ``|Γ| = M2``; every flag value occurs."""
    gains = AttitudeGains()
    lam, rho = np.array(gains.lambda_), np.array(gains.rho)
    m1, m2 = np.array(gains.inner_limit_Nm), np.array(gains.outer_limit_Nm)
    n = 400
    q = rng.normal(size=(n, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    qd = rng.normal(size=(n, 4))
    qd /= np.linalg.norm(qd, axis=1, keepdims=True)
    w = rng.normal(size=(n, 3)) * np.where(np.arange(n) % 2, 0.05, 3.0)[:, None]
    gh = rng.normal(size=(n, 3)) * np.where(np.arange(n) % 3, 0.01, 0.5)[:, None]
    out = attitude_torque(gains, q, qd, w, gh)
    inner_arg = lam * (w + rho * out.error_quat_wxyz[:, 1:])
    tau, inner, outer = out.torque_body_Nm, out.inner_saturated, out.outer_saturated
    for flags in (inner, outer):
        assert flags.any() and (~flags).any()
    linear = ~inner & ~outer
    np.testing.assert_allclose(tau[linear], -(gh + inner_arg)[linear], rtol=1e-12, atol=1e-15)
    only_inner = inner & ~outer
    np.testing.assert_allclose(tau[only_inner], -(gh + m1 * np.sign(inner_arg))[only_inner],
                               rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(np.abs(tau)[outer], np.broadcast_to(m2, tau.shape)[outer],
                               rtol=1e-15)
    assert np.all(np.abs(inner_arg[~inner]) <= np.broadcast_to(m1, tau.shape)[~inner])
    assert np.all(out.error_quat_wxyz[:, 0] >= 0.0)


def test_saturation_flags_are_false_on_the_level():
    """Definition 3.1: σ_M is active where ``|x| > M`` (the output differs from the input);
    at ``|x| = M`` the value is x and the flag is False."""
    assert kc.saturate(1.5, 1.5) == (1.5, False)
    assert kc.saturate(-1.5, 1.5) == (-1.5, False)


def test_position_flag_says_one_of_the_three_saturations_is_active():
    """Per axis, ``saturated`` is True as soon as any one of z1, z2, z3 leaves its linear
    zone, each of them alone included."""
    coeffs = GAINS._arrays["coeffs"]  # what the position law reads
    zero = (0.0, 0.0, 0.0)
    big = (50.0, 50.0, 50.0)
    assert kc.position_law(coeffs, zero, zero, zero)[1] == (False, False, False)
    # z3 alone (the integral): z1 = v = 0, z2 = a1 e + v = 0
    assert kc.position_law(coeffs, big, zero, zero)[1] == (True, True, True)
    # z2 and z3 (a position error), z1 = 0
    assert kc.position_law(coeffs, zero, big, zero)[1] == (True, True, True)
    # z2 alone: e and ∫e such that z3 = 0 while a1 e is large
    e = (5.0, 5.0, 5.0)
    xi = tuple(-c[5] * e[j] / c[4] for j, c in enumerate(coeffs))
    r, flags = kc.position_law(coeffs, xi, e, zero)
    assert flags == (True, True, True)


def test_thrust_clamp_flag_is_false_on_the_bounds():
    """``thrust_clamped`` is True where ``m̂ |f|`` lies outside ``[u_min, u_max]``; on a bound
    the thrust is that bound and the flag is False (values exact in binary)."""
    g = 10.0
    u, _, _, clamped = kc.desired_attitude_and_thrust((0.0, 0.0, 2.0), 0.0, 1.0, 12.0, g, 0.5)
    assert (u, clamped) == (12.0, False)
    u, _, _, clamped = kc.desired_attitude_and_thrust((0.0, 0.0, -9.5), 0.0, 1.0, 12.0, g, 0.5)
    assert (u, clamped) == (0.5, False)
    u, _, _, clamped = kc.desired_attitude_and_thrust((0.0, 0.0, 2.5), 0.0, 1.0, 12.0, g, 0.5)
    assert (u, clamped) == (12.0, True)
    u, _, _, clamped = kc.desired_attitude_and_thrust((0.0, 0.0, -9.75), 0.0, 1.0, 12.0, g, 0.5)
    assert (u, clamped) == (0.5, True)
