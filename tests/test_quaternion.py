"""Quaternion conventions: scalar first, R maps body to world, q̇ = ½ q ⊗ (0, w)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from quadmanip import StateError
from quadmanip import quaternion as quat

N_CASES = 50


def test_rotation_matrix_matches_pinocchio(rng, unit_quaternion):
    for _ in range(N_CASES):
        w, x, y, z = unit_quaternion(rng)
        expected = pin.Quaternion(w, x, y, z).matrix()
        np.testing.assert_allclose(quat.rotation_matrix((w, x, y, z)), expected, atol=1e-14)


def test_rotation_matrix_is_eq3_and_broadcasts(rng, unit_quaternion):
    batch = np.array([unit_quaternion(rng) for _ in range(N_CASES)])
    mats = quat.rotation_matrix(batch)
    for q, r in zip(batch, mats, strict=True):
        qv = pin.skew(q[1:])
        np.testing.assert_allclose(r, np.eye(3) + 2 * q[0] * qv + 2 * qv @ qv, atol=1e-14)
        np.testing.assert_allclose(r @ r.T, np.eye(3), atol=1e-14)
        assert np.linalg.det(r) == pytest.approx(1.0, abs=1e-13)


def test_multiply_matches_matrix_composition(rng, unit_quaternion):
    for _ in range(N_CASES):
        p, q = unit_quaternion(rng), unit_quaternion(rng)
        np.testing.assert_allclose(
            quat.rotation_matrix(quat.multiply(p, q)),
            quat.rotation_matrix(p) @ quat.rotation_matrix(q),
            atol=1e-14,
        )
        np.testing.assert_allclose(
            quat.multiply(q, quat.conjugate(q)), quat.IDENTITY_WXYZ, atol=1e-15
        )


def test_axis_angle_rotates_positively():
    q = quat.from_axis_angle(np.array([0.0, 0.0, 1.0]), np.pi / 2)
    np.testing.assert_allclose(
        quat.rotation_matrix(q) @ [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], atol=1e-15
    )


def test_pinocchio_order_round_trip(rng, unit_quaternion):
    q = unit_quaternion(rng)
    xyzw = quat.pinocchio_xyzw_from_wxyz(q)
    np.testing.assert_allclose(xyzw, [q[1], q[2], q[3], q[0]])
    np.testing.assert_allclose(quat.wxyz_from_pinocchio_xyzw(xyzw), q)
    # Pinocchio reads the converted storage as the same rotation.
    np.testing.assert_allclose(
        pin.Quaternion(xyzw).matrix(), quat.rotation_matrix(q), atol=1e-14
    )  # pin.Quaternion(ndarray) takes (x, y, z, w)


def test_from_rotation_matrix_round_trip(rng, unit_quaternion):
    for _ in range(N_CASES):
        q = quat.positive_hemisphere(unit_quaternion(rng))
        np.testing.assert_allclose(
            quat.from_rotation_matrix(quat.rotation_matrix(q)), q, atol=1e-12
        )


def test_error_quaternion_sign_and_meaning(rng, unit_quaternion):
    for _ in range(N_CASES):
        q, qd = unit_quaternion(rng), unit_quaternion(rng)
        qe = quat.error_quaternion(q, qd)
        assert qe[0] >= 0.0
        # qe = qd⁻¹ ⊗ q: R(qe) = R(qd)ᵀ R(q) (attitude of the body seen from the desired frame)
        np.testing.assert_allclose(
            quat.rotation_matrix(qe),
            quat.rotation_matrix(qd).T @ quat.rotation_matrix(q),
            atol=1e-13,
        )
        # -q is the same attitude: the error is the same, not the unwinding one (-1, 0).
        np.testing.assert_allclose(quat.error_quaternion(-q, qd), qe, atol=1e-15)
    qd = unit_quaternion(rng)
    np.testing.assert_allclose(quat.error_quaternion(-qd, qd), quat.IDENTITY_WXYZ, atol=1e-15)


def test_kinematics_match_pinocchio_integrate(model, rng, unit_quaternion):
    """q̇ = ½ q ⊗ (0, w) with w in the body frame is Pinocchio's free-flyer rotation."""
    lay = model.layout
    h = 1e-6
    for _ in range(10):
        q0 = unit_quaternion(rng)
        q = model.configuration(rng.normal(size=3), q0, rng.normal(size=3))
        w = rng.normal(size=3)
        v = np.zeros(lay.nv)
        v[lay.base_angular_velocity] = w
        plus = model.base_quat_wxyz(pin.integrate(model.model, q, h * v))
        minus = model.base_quat_wxyz(pin.integrate(model.model, q, -h * v))
        rate = (plus - minus) / (2 * h)
        expected = 0.5 * quat.multiply(q0, np.concatenate([[0.0], w]))
        np.testing.assert_allclose(rate, expected, atol=1e-8)
        # The world-frame rate would be ½ (0, w) ⊗ q: clearly different for a tilted body.
        wrong = 0.5 * quat.multiply(np.concatenate([[0.0], w]), q0)
        assert np.linalg.norm(rate - wrong) > 1e-3


def test_euler_angles_of_a_known_rotation():
    roll, pitch, yaw = 0.3, -0.2, 1.1
    r = pin.rpy.rpyToMatrix(roll, pitch, yaw)  # Rz(yaw) Ry(pitch) Rx(roll)
    q = quat.from_rotation_matrix(r)
    np.testing.assert_allclose(quat.euler_zyx_from_quaternion(q), [roll, pitch, yaw], atol=1e-12)


@pytest.mark.parametrize(
    "bad", [(0.0, 0.0, 0.0, 0.0), (1.0, 0.1, 0.0, 0.0), (2.0, 0.0, 0.0, 0.0), (np.nan, 0, 0, 1)]
)
def test_check_unit_rejects(bad):
    with pytest.raises(StateError, match="quaternion"):
        quat.check_unit(bad)


def test_check_unit_rejects_wrong_size():
    with pytest.raises(StateError, match="4 components"):
        quat.check_unit((1.0, 0.0, 0.0))
