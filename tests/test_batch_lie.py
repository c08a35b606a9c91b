"""Batched Lie-group operations of the free flyer against Pinocchio's per-state functions and
against an extended-precision series (where Pinocchio's Jlog6 is not accurate)."""

from __future__ import annotations

from fractions import Fraction
from math import factorial

import numpy as np
import pinocchio as pin
import pytest

from quadmanip.batch import lie

# Pinocchio's Jlog6 switches to its small-angle form badly: between about 1.2e-4 and 3e-3 rad
# its entries are off by up to ~1e-8. There the reference is the series below, not Pinocchio.
_PIN_JLOG_BAD_BAND_RAD = (1.0e-4, 4.0e-3)

# Bernoulli numbers B_n⁺ (B_1 = +1/2): z / (1 - e⁻ᶻ) = Σ B_n⁺ zⁿ / n!.
_BERNOULLI = [Fraction(1), Fraction(1, 2), Fraction(1, 6), 0, Fraction(-1, 30), 0,
              Fraction(1, 42), 0, Fraction(-1, 30), 0, Fraction(5, 66), 0,
              Fraction(-691, 2730), 0, Fraction(7, 6), 0, Fraction(-3617, 510), 0,
              Fraction(43867, 798), 0, Fraction(-174611, 330)]  # fmt: skip


def _dexp_inv_series_extended(xi: np.ndarray) -> np.ndarray:
    """``f(ad_ξ)`` with ``f(z) = z / (1 - e⁻ᶻ)`` as its Bernoulli series in long double
    (independent of the closed forms in lie.py; converges for |w| < 2π, used for |w| <= 1)."""
    xi = np.asarray(xi, dtype=np.longdouble)
    v, w = xi[:3], xi[3:]

    def skew(a):
        return np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]], dtype=np.longdouble)

    ad = np.zeros((6, 6), dtype=np.longdouble)
    ad[:3, :3], ad[:3, 3:], ad[3:, 3:] = skew(w), skew(v), skew(w)
    out = np.eye(6, dtype=np.longdouble)
    power = np.eye(6, dtype=np.longdouble)
    for n in range(1, len(_BERNOULLI)):
        power = power @ ad
        coeff = _BERNOULLI[n]
        if coeff:
            out = (
                out
                + np.longdouble(coeff.numerator)
                / np.longdouble(coeff.denominator * factorial(n))
                * power
            )
    return out


def _random_twists(rng, n, angle_lo, angle_hi, lin_scale=1.0):
    axis = rng.normal(size=(n, 3))
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    angle = np.exp(rng.uniform(np.log(angle_lo), np.log(angle_hi), n))
    return np.concatenate([lin_scale * rng.normal(size=(n, 3)), axis * angle[:, None]], axis=1)


def test_integrate_matches_pinocchio(model, rng, random_state):
    """Every row of lie.integrate is pin.integrate of that row, from tiny to large steps."""
    n = 300
    q = np.array([random_state(model, rng)[0] for _ in range(n)])
    for scale in (1e-7, 1e-4, 2e-3, 0.05, 1.0, 4.0):
        dv = scale * rng.normal(size=(n, model.layout.nv))
        got = lie.integrate(q, dv)
        want = np.array([pin.integrate(model.model, q[i], dv[i]) for i in range(n)])
        assert np.max(np.abs(got - want)) <= 1e-13 * max(1.0, scale), scale


def _exp6_translation_extended(xi: np.ndarray) -> np.ndarray:
    """``V(w) v = Σ [w×]ⁿ v / (n + 1)!`` in long double (reference for exp6's translation)."""
    xi = np.asarray(xi, dtype=np.longdouble)
    w = xi[3:]
    k = np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]], dtype=np.longdouble)
    out, power = np.eye(3, dtype=np.longdouble), np.eye(3, dtype=np.longdouble)
    for n in range(1, 40):
        power = power @ k / np.longdouble(n + 1)
        out = out + power
    return (out @ xi[:3]).astype(float)


def test_exp6_log6_match_pinocchio(rng):
    """Rotation to round-off; translation to round-off against a long-double series (and to
    2e-13 against Pinocchio, whose exp6 translation loses digits near 1e-3 rad)."""
    for lo, hi in ((1e-9, 1e-5), (1e-5, 1e-2), (1e-2, 3.1)):
        xi = _random_twists(rng, 200, lo, hi)
        rot, p = lie.exp6(xi)
        for i in range(0, 200, 7):
            m = pin.exp6(xi[i])
            assert np.max(np.abs(rot[i] - m.rotation)) <= 1e-15
            assert np.max(np.abs(p[i] - _exp6_translation_extended(xi[i]))) <= 1e-15
            assert np.max(np.abs(p[i] - m.translation)) <= 1e-12
        back = lie.log6(rot, p)
        want = np.array([pin.log6(pin.SE3(rot[i], p[i])).vector for i in range(200)])
        assert np.max(np.abs(back - xi)) <= 1e-13  # the exact answer
        assert np.max(np.abs(back - want)) <= 1e-11  # Pinocchio's log6 also loses digits


def test_log6_of_random_placements_matches_pinocchio():
    placements = [pin.SE3.Random() for _ in range(200)]
    rot = np.array([m.rotation for m in placements])
    p = np.array([m.translation for m in placements])
    want = np.array([pin.log6(m).vector for m in placements])
    assert np.max(np.abs(lie.log6(rot, p) - want)) <= 1e-12
    jl = np.array([pin.Jlog6(m) for m in placements])
    assert np.max(np.abs(lie.jlog6(rot, p) - jl)) <= 1e-11


@pytest.mark.parametrize(
    "lo, hi", [(1e-9, 1e-4), _PIN_JLOG_BAD_BAND_RAD, (4e-3, 0.09), (0.09, 0.11), (0.11, 1.0)]
)
def test_dexp_inv_against_extended_precision_series(rng, lo, hi):
    """dexp6_inv(ξ) equals the long-double Bernoulli series of ad_ξ to round-off at every
    angle (across the switch to series at 0.1 rad too)."""
    xi = _random_twists(rng, 60, lo, hi)
    got = lie.dexp6_inv(xi)
    for i in range(60):
        ref = _dexp_inv_series_extended(xi[i])
        assert np.max(np.abs(got[i] - ref.astype(float))) <= 1e-14, (i, xi[i])


@pytest.mark.parametrize("lo, hi", [(1e-9, 1e-4), (4e-3, 0.09), (0.09, 0.11), (0.11, 3.0)])
def test_dexp_inv_matches_pinocchio_outside_its_bad_band(rng, lo, hi):
    xi = _random_twists(rng, 200, lo, hi)
    got = lie.dexp6_inv(xi)
    want = np.array([pin.Jlog6(pin.exp6(x)) for x in xi])
    assert np.max(np.abs(got - want)) <= 1e-12


def test_pinocchio_jlog6_is_not_exact_in_its_band(rng):
    """Why the band is excluded above: there Pinocchio's Jlog6 is off by far more than
    round-off (its error grows with the linear part: ~1e-8 for |v| ~ 1e-3 m, ~1e-5 for
    |v| ~ 1 m), while lie.dexp6_inv stays within 1e-14 of the long-double series."""
    xi = _random_twists(rng, 200, 1.2e-4, 3e-3)
    pin_err = max(
        np.max(np.abs(pin.Jlog6(pin.exp6(x)) - _dexp_inv_series_extended(x).astype(float)))
        for x in xi
    )
    ours = lie.dexp6_inv(xi)
    our_err = max(
        np.max(np.abs(ours[i] - _dexp_inv_series_extended(x).astype(float)))
        for i, x in enumerate(xi)
    )
    print(f"\nJlog6 error in [1.2e-4, 3e-3] rad: Pinocchio {pin_err:.1e}, batch {our_err:.1e}")
    assert pin_err > 1e-10 and our_err <= 1e-14


def test_dexp_inv_apply_is_the_matrix_times_vector(rng):
    xi = _random_twists(rng, 100, 1e-6, 2.0)
    x = rng.normal(size=(100, 6))
    mat = lie.dexp6_inv(xi)
    assert np.max(np.abs(lie.dexp6_inv_apply(xi, x) - np.einsum("nij,nj->ni", mat, x))) <= 1e-14


def test_dexp_inv_inverts_the_right_jacobian_of_exp6(rng):
    """exp6(ξ + ε δ) = exp6(ξ) exp6(ε Jr(ξ) δ + O(ε²)), and dexp6_inv(ξ) Jr(ξ) = I."""
    xi = _random_twists(rng, 20, 0.05, 2.5)
    eps = 1e-6
    for x in xi:
        jr = np.zeros((6, 6))
        for j in range(6):
            d = np.zeros(6)
            d[j] = eps
            plus = pin.log6(pin.exp6(x).inverse() * pin.exp6(x + d)).vector
            minus = pin.log6(pin.exp6(x).inverse() * pin.exp6(x - d)).vector
            jr[:, j] = (plus - minus) / (2 * eps)
        assert np.max(np.abs(lie.dexp6_inv(x[None])[0] @ jr - np.eye(6))) <= 1e-8


def test_batch_shapes_broadcast(rng):
    xi = _random_twists(rng, 12, 1e-3, 1.0).reshape(3, 4, 6)
    rot, p = lie.exp6(xi)
    assert rot.shape == (3, 4, 3, 3) and p.shape == (3, 4, 3)
    assert lie.dexp6_inv(xi).shape == (3, 4, 6, 6)
    assert np.allclose(lie.log6(rot, p), xi, atol=1e-12)
