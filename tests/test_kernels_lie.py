"""Lie-group kernels of the free flyer and the pivot against Pinocchio and an exact reference.

``pin.exp6_quat``, ``pin.integrate``, ``pin.Jlog6(pin.exp6(θ)) @ ξ`` and ``pin.Jlog3`` are the
references where they are accurate. For rotation angles between ~1.2e-4 and 3e-3 rad Pinocchio's
``1 − cos θ`` loses up to ~1e-8 in Jlog6/Jlog3 (and ~1e-12 in exp6), so there, and at every
angle, the kernels are compared with the same closed forms evaluated in 50-digit decimal
arithmetic (``decimal``), to 1e-14.
"""

from __future__ import annotations

from decimal import Decimal, localcontext

import numpy as np
import pinocchio as pin
import pytest

from quadmanip.kernels import lie
from quadmanip.kernels.plant_step import integrate_config

ACCURATE_PIN = [(1e-9, 1.1e-4), (3e-3, 3.0)]
"""Rotation-angle ranges [rad] where Pinocchio's exp6/Jlog6 are accurate to ~1e-13."""
ALL_ANGLES = np.concatenate([np.logspace(-9, 0.45, 60), [1.2e-4, 5e-4, 1e-3, 3e-3, 0.25, 0.2501]])


def rel_err(actual, expected) -> float:
    a, e = np.asarray(actual, dtype=float), np.asarray(expected, dtype=float)
    return float(np.max(np.abs(a - e)) / max(float(np.max(np.abs(e))), 1e-300))


# ------------------------------------------------------------- 50-digit reference
def _sin_cos(x: Decimal) -> tuple[Decimal, Decimal]:
    s, c, term, n = Decimal(0), Decimal(0), Decimal(1), 0
    while True:  # term = x^n / n!
        if n % 4 == 0:
            c += term
        elif n % 4 == 1:
            s += term
        elif n % 4 == 2:
            c -= term
        else:
            s -= term
        n += 1
        term = term * x / n
        if abs(term) < Decimal("1e-60"):
            return s, c


def _cross(a, b):
    return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]


def _dot(a, b):
    return sum(x * y for x, y in zip(a, b, strict=True))


def exact_exp6_and_dexp_inv(twist, xi):
    """exp6 (translation, quaternion xyzw) and Jlog6(exp6(twist)) @ xi, closed forms at 50
    digits: A = (θ/2)cot(θ/2) I + α ωωᵀ + ½[ω]×, α = 1/θ² − sin θ/(2θ(1 − cos θ)), B = C A."""
    with localcontext() as ctx:
        ctx.prec = 50
        tw = [Decimal(float(x)) for x in twist]
        x = [Decimal(float(v)) for v in xi]
        rho, w = tw[:3], tw[3:]
        t2 = _dot(w, w)
        t = t2.sqrt()
        st, ct = _sin_cos(t)
        sh, chh = _sin_cos(t / 2)
        a_wxv = (1 - ct) / t2
        a_w2 = (t - st) / (t * t2)
        wr = _cross(w, rho)
        wwr = _cross(w, wr)
        p = [rho[i] + a_wxv * wr[i] + a_w2 * wwr[i] for i in range(3)]
        quat = [sh / t * w[i] for i in range(3)] + [chh]
        diag = t * st / (2 * (1 - ct))
        alpha = 1 / t2 - st / (2 * t * (1 - ct))
        beta_dot = -2 / (t2 * t2) + (1 + st / t) / (t2 * 2 * (1 - ct))

        def jlog3(v):
            k = alpha * _dot(w, v)
            wv = _cross(w, v)
            return [diag * v[i] + k * w[i] + wv[i] / 2 for i in range(3)]

        y = jlog3(x[3:])
        lin = jlog3(x[:3])
        wtp, wty, pty = _dot(w, p), _dot(w, y), _dot(p, y)
        py = _cross(p, y)
        v3 = [beta_dot * wtp * w[i] - (t2 * beta_dot + 2 * alpha) * p[i] for i in range(3)]
        by = [
            v3[i] * wty + alpha * w[i] * pty + wtp * alpha * y[i] + py[i] / 2 for i in range(3)
        ]
        out = [float(lin[i] + by[i]) for i in range(3)] + [float(v) for v in y]
        return [float(v) for v in p] + [float(v) for v in quat], out


def random_twist(rng, angle_rad: float) -> np.ndarray:
    w = rng.normal(size=3)
    return np.concatenate([rng.normal(size=3), w * (angle_rad / np.linalg.norm(w))])


# ---------------------------------------------------------------------------- tests
def test_exp6_and_dexp_inv_against_pinocchio_where_it_is_accurate(rng):
    for lo, hi in ACCURATE_PIN:
        for angle in np.exp(rng.uniform(np.log(lo), np.log(hi), 150)):
            tw, xi = random_twist(rng, angle), rng.normal(size=6)
            assert rel_err(lie.exp6(tuple(tw)), pin.exp6_quat(tw)) < 1e-13
            ref = pin.Jlog6(pin.exp6(tw)) @ xi
            assert rel_err(lie.dexp_inv_se3(tuple(tw), tuple(xi)), ref) < 1e-12, angle
            ref3 = pin.Jlog3(pin.exp3(tw[3:])) @ xi[3:]
            assert rel_err(lie.dexp_inv_so3(tuple(tw[3:]), tuple(xi[3:])), ref3) < 1e-12


def test_exp6_and_dexp_inv_are_exact_at_every_angle(rng):
    checked = 0
    for angle in ALL_ANGLES:
        for _ in range(3):
            tw, xi = random_twist(rng, angle), rng.normal(size=6)
            exp_ref, dexp_ref = exact_exp6_and_dexp_inv(tw, xi)
            assert rel_err(lie.exp6(tuple(tw)), exp_ref) < 1e-14, angle
            assert rel_err(lie.dexp_inv_se3(tuple(tw), tuple(xi)), dexp_ref) < 1e-14, angle
            assert rel_err(lie.dexp_inv_so3(tuple(tw[3:]), tuple(xi[3:])), dexp_ref[3:]) < 1e-14
            if any(lo <= angle <= hi for lo, hi in ACCURATE_PIN):
                # the reference is the function Pinocchio computes, where Pinocchio is accurate
                assert rel_err(pin.Jlog6(pin.exp6(tw)) @ xi, dexp_ref) < 1e-12, angle
                assert rel_err(pin.exp6_quat(tw), exp_ref) < 1e-13, angle
                checked += 1
    assert checked > 100


def test_dexp_inv_inverts_the_right_jacobian_of_exp6(rng):
    # pin.Jexp6 has its own cancellations below ~0.1 rad: an independent check above
    for angle in np.exp(rng.uniform(np.log(0.1), np.log(3.0), 100)):
        tw, xi = random_twist(rng, angle), rng.normal(size=6)
        k = np.array(lie.dexp_inv_se3(tuple(tw), tuple(xi)))
        assert rel_err(pin.Jexp6(tw) @ k, xi) < 1e-12
        k3 = np.array(lie.dexp_inv_so3(tuple(tw[3:]), tuple(xi[3:])))
        assert rel_err(pin.Jexp3(tw[3:]) @ k3, xi[3:]) < 1e-12


@pytest.mark.parametrize("root", ["free_flyer", "pivot"])
def test_integrate_config_equals_pin_integrate(rng, root):
    from quadmanip import QuadManipModel

    model = QuadManipModel.from_params(root=root)
    lay = model.layout
    root_dim = 6 if root == "free_flyer" else 3
    flips = 0
    for i in range(300):
        quat = rng.normal(size=4)
        q = model.configuration(rng.normal(size=3) * 5 if root == "free_flyer" else (0, 0, 0),
                                quat / np.linalg.norm(quat), rng.uniform(-2, 2, 3))
        lo, hi = ACCURATE_PIN[i % 2]
        angle = np.exp(rng.uniform(np.log(lo), np.log(hi))) if i < 250 else rng.uniform(3.2, 6)
        w = rng.normal(size=3)
        theta = rng.normal(size=lay.nv)
        theta[lay.base_angular_velocity] = w * angle / np.linalg.norm(w)
        ref = pin.integrate(model.model, q, theta)
        out = np.empty(lay.nq)
        integrate_config(q, theta, root_dim, out)
        assert rel_err(out, ref) < 1e-13, angle
        assert abs(np.linalg.norm(out[lay.base_quat_xyzw]) - 1.0) < 1e-15
        quat_in, quat_out = q[lay.base_quat_xyzw], out[lay.base_quat_xyzw]
        flips += root == "free_flyer" and angle > np.pi and quat_in @ quat_out >= 0.0
    # above π the free flyer keeps the hemisphere of the input quaternion, as Pinocchio does
    assert root == "pivot" or flips == 50


def test_free_flyer_composition_and_so3_kernels(rng):
    """``config ⊕ θ`` of the free flyer (``_compose(config, exp6(θ), True)``, the root part of
    ``integrate_config``) and of the pivot equal Pinocchio's."""
    for _ in range(100):
        quat = rng.normal(size=4)
        quat /= np.linalg.norm(quat)
        config = np.concatenate([rng.normal(size=3), quat])
        tw = random_twist(rng, float(rng.uniform(3e-3, 3.0)))
        m = pin.XYZQUATToSE3(config) * pin.exp6(tw)
        got = np.array(lie._compose(tuple(config), lie.exp6(tuple(tw)), True))
        assert rel_err(got[:3], m.translation) < 1e-13
        assert rel_err(pin.Quaternion(got[3:]).matrix(), m.rotation) < 1e-13
        so3 = np.array(lie.integrate_so3(tuple(quat), tuple(tw[3:])))
        assert rel_err(pin.Quaternion(so3).matrix(), m.rotation) < 1e-13


def _exact_coefficients(angle_rad: float) -> list[float]:
    """The closed forms of exp6's ``(cos(t/2), sin(t/2)/(t/2), (1 − cos t)/t², (t − sin t)/t³)``
    and Jlog's ``(d, α, β̇/θ)`` at 50 digits, for ``t² = float(angle²)``."""
    with localcontext() as ctx:
        ctx.prec = 50
        t2 = Decimal(float(angle_rad) ** 2)
        t = t2.sqrt()
        st, ct = _sin_cos(t)
        sh, ch = _sin_cos(t / 2)
        d = t * st / (2 * (1 - ct))
        coefficients = [ch, sh / (t / 2), (1 - ct) / t2, (t - st) / (t * t2), d, (1 - d) / t2,
                        -2 / (t2 * t2) + (1 + st / t) / (t2 * 2 * (1 - ct))]
        return [float(c) for c in coefficients]


def test_series_coefficients_are_exact_to_round_off_up_to_the_switch_angle():
    """Below ``SERIES_ANGLE_RAD`` the coefficients come from truncated Taylor series; up to the
    switch angle they still equal the closed forms to a few ulp (the module's claim: exact to
    round-off at every angle), so no kept term is wrong and none is missing."""
    for angle in np.linspace(0.01, lie.SERIES_ANGLE_RAD * (1 - 1e-6), 200):
        t2 = float(angle) ** 2
        got = list(lie._exp_coefficients(t2)) + list(lie._jlog_coefficients(t2))
        for value, exact in zip(got, _exact_coefficients(angle), strict=True):
            assert abs(value - exact) <= 1e-15 * abs(exact), (angle, value, exact)


def _integrate_free_flyer(config, twist):
    """``config ⊕ twist`` of the free flyer alone, as the plant step integrates it
    (``kernels.plant_step.integrate_config``, root of dimension 6, no arm joints)."""
    from quadmanip.kernels.plant_step import integrate_config

    out = np.zeros(7)
    integrate_config(np.asarray(config, dtype=float), np.asarray(twist, dtype=float), 6, out)
    return out


def test_free_flyer_integration_keeps_the_hemisphere_above_pi(rng):
    """For a rotation angle in (π, 2π) the quaternion of ``config ⊕ twist`` stays in the
    hemisphere of the input quaternion (``q_in · q_out >= 0``), as ``pin.integrate`` does,
    while representing the same rotation ``R(q_in) exp3(ω)``."""
    for _ in range(50):
        quat = rng.normal(size=4)
        quat /= np.linalg.norm(quat)
        config = np.concatenate([rng.normal(size=3), quat])
        tw = random_twist(rng, float(rng.uniform(3.3, 6.0)))
        got = _integrate_free_flyer(config, tw)
        assert got[3:] @ quat >= 0.0
        m = pin.XYZQUATToSE3(config) * pin.exp6(tw)
        assert rel_err(pin.Quaternion(got[3:]).matrix(), m.rotation) < 1e-12


def test_integration_renormalises_a_drifted_quaternion_to_second_order(rng):
    """A quaternion off the unit sphere (``|q|² = 1 + δ``, accumulated round-off) comes out of
    ``config ⊕ twist`` with ``||q⁺|² − 1| <= δ²``: the first-order renormalisation
    ``k = (3 − |r|²)/2`` removes the drift to first order, on every component."""
    for delta in (1e-6, 1e-4, 1e-3, -1e-3):
        for _ in range(20):
            quat = rng.normal(size=4)
            quat *= np.sqrt(1.0 + delta) / np.linalg.norm(quat)
            config = np.concatenate([rng.normal(size=3), quat])
            tw = random_twist(rng, float(rng.uniform(1e-3, 3.0)))
            out = _integrate_free_flyer(config, tw)[3:]
            assert abs(out @ out - 1.0) <= delta**2 + 1e-15
            so3 = np.array(lie.integrate_so3(tuple(quat), tuple(tw[3:])))
            assert abs(so3 @ so3 - 1.0) <= delta**2 + 1e-15
