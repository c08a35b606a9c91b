"""Property-based tests (hypothesis): quaternions, mixer, saturation, position and attitude laws.

Every property runs a fixed, derandomised set of examples so that CI sees the same cases at
every run. Tolerances are round-off bounds, not physics approximations: each property holds
exactly in real arithmetic.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from quadmanip import Mixer, RotorParams
from quadmanip import quaternion as quat
from quadmanip.control.attitude import AttitudeGains, attitude_torque, attitude_torque_single
from quadmanip.control.position import (
    AxisGains,
    PositionGains,
    desired_attitude_and_thrust,
    position_acceleration,
    position_acceleration_single,
)
from quadmanip.control.saturation import saturate
from quadmanip.errors import StateError
from quadmanip.rotors import ROTOR_POSITIONS_UNIT, SPIN_SIGN

GRAVITY = 9.81
ROTORS = RotorParams()


def _settings(n: int):
    return settings(
        max_examples=n,
        deadline=None,
        derandomize=True,
        database=None,  # no replay of stored examples: every run draws the same cases
        suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much],
    )


def _floats(lo: float, hi: float):
    return st.floats(lo, hi, allow_nan=False, allow_infinity=False)


# ---------------------------------------------------------------------------------------------
# Strategies


@st.composite
def unit_quaternions(draw) -> np.ndarray:
    """Unit (w, x, y, z); hypothesis also tries sparse ones such as (0, 0, 0, 1) (w = 0)."""
    q = np.array(draw(st.lists(_floats(-1.0, 1.0), min_size=4, max_size=4)))
    norm = np.linalg.norm(q)
    assume(norm > 1e-3)
    return q / norm


def quaternion_batches(max_size: int = 6):
    return st.lists(unit_quaternions(), min_size=1, max_size=max_size).map(np.array)


# ---------------------------------------------------------------------------------------------
# Quaternions


@_settings(300)
@given(unit_quaternions())
def test_double_cover(q):
    np.testing.assert_allclose(quat.rotation_matrix(q), quat.rotation_matrix(-q), atol=0.0)
    r = quat.rotation_matrix(q)
    np.testing.assert_allclose(r @ r.T, np.eye(3), atol=1e-14)
    assert np.linalg.det(r) == pytest.approx(1.0, abs=1e-14)


@_settings(300)
@given(unit_quaternions(), unit_quaternions())
def test_multiply_composes_rotations_and_keeps_the_norm(p, q):
    pq = quat.multiply(p, q)
    assert np.linalg.norm(pq) == pytest.approx(1.0, abs=1e-14)
    np.testing.assert_allclose(
        quat.rotation_matrix(pq), quat.rotation_matrix(p) @ quat.rotation_matrix(q), atol=1e-14
    )


@_settings(300)
@given(unit_quaternions())
def test_conjugate_is_the_inverse(q):
    for prod in (quat.multiply(q, quat.conjugate(q)), quat.multiply(quat.conjugate(q), q)):
        np.testing.assert_allclose(prod, quat.IDENTITY_WXYZ, atol=1e-15)
    np.testing.assert_allclose(
        quat.rotation_matrix(quat.conjugate(q)), quat.rotation_matrix(q).T, atol=0.0
    )


@_settings(300)
@given(unit_quaternions())
def test_from_rotation_matrix_inverts_rotation_matrix_up_to_sign(q):
    back = quat.from_rotation_matrix(quat.rotation_matrix(q))
    assert back[0] >= 0.0
    assert np.linalg.norm(back) == pytest.approx(1.0, abs=1e-15)
    # ±q: the sign is only fixed by w >= 0, so at w = 0 both q and -q are valid answers.
    err = min(np.max(np.abs(back - q)), np.max(np.abs(back + q)))
    assert err < 1e-14


@_settings(300)
@given(unit_quaternions(), unit_quaternions())
def test_error_quaternion_is_unit_positive_and_is_qd_inverse_q(q, qd):
    qe = quat.error_quaternion(q, qd)
    assert qe[0] >= 0.0
    assert np.linalg.norm(qe) == pytest.approx(1.0, abs=1e-14)
    np.testing.assert_allclose(
        quat.rotation_matrix(qe), quat.rotation_matrix(qd).T @ quat.rotation_matrix(q), atol=1e-14
    )
    # qd ⊗ qe = ±q, and the error of -q (same attitude) is the same qe
    qdqe = quat.multiply(qd, qe)
    assert min(np.max(np.abs(qdqe - q)), np.max(np.abs(qdqe + q))) < 1e-14
    if abs(qe[0]) > 1e-12:  # at qe0 = 0 the hemisphere is a tie: ±qe both qualify
        np.testing.assert_allclose(quat.error_quaternion(-q, qd), qe, atol=1e-15)


@_settings(300)
@given(unit_quaternions())
def test_pinocchio_order_conversions_are_inverse_and_match_pinocchio(q):
    xyzw = quat.pinocchio_xyzw_from_wxyz(q)
    np.testing.assert_array_equal(quat.wxyz_from_pinocchio_xyzw(xyzw), q)
    np.testing.assert_array_equal(
        quat.pinocchio_xyzw_from_wxyz(quat.wxyz_from_pinocchio_xyzw(xyzw)), xyzw
    )
    w, x, y, z = (float(c) for c in q)
    pq = pin.Quaternion(w, x, y, z)
    np.testing.assert_array_equal(np.asarray(pq.coeffs()).ravel(), xyzw)
    np.testing.assert_allclose(pq.matrix(), quat.rotation_matrix(q), atol=1e-15)
    # Pinocchio's coefficient-vector constructor takes (x, y, z, w): the same rotation.
    np.testing.assert_allclose(pin.Quaternion(xyzw).matrix(), quat.rotation_matrix(q), atol=1e-15)


@st.composite
def non_unit_quaternions(draw) -> np.ndarray:
    """Zero, scaled (| |q| - 1 | well above the tolerance), or with a NaN / inf component."""
    kind = draw(st.sampled_from(["zero", "scaled", "nan", "inf"]))
    if kind == "zero":
        return np.zeros(4)
    q = draw(unit_quaternions())
    if kind == "scaled":
        scale = draw(st.one_of(_floats(0.0, 1.0 - 1e-5), _floats(1.0 + 1e-5, 1e6)))
        return q * scale
    q = q.copy()
    q[draw(st.integers(0, 3))] = (
        np.nan if kind == "nan" else draw(st.sampled_from([np.inf, -np.inf]))
    )
    return q


@_settings(200)
@given(unit_quaternions(), _floats(-0.9e-6, 0.9e-6))
def test_check_unit_accepts_unit_within_tolerance(q, delta):
    q = q * (1.0 + delta)
    np.testing.assert_array_equal(quat.check_unit(q), q)


@_settings(200)
@given(non_unit_quaternions(), st.sampled_from(["quaternion", "quat_desired_wxyz"]))
def test_check_unit_rejects_with_the_value_in_the_message(q, name):
    with pytest.raises(StateError) as info:
        quat.check_unit(q, name=name)
    message = str(info.value)
    assert name in message
    for c in q:
        assert repr(float(c)) in message  # the received value is shown component by component


@_settings(100)
@given(quaternion_batches(), quaternion_batches())
def test_batch_path_equals_per_element_path(ps, qs):
    n = min(len(ps), len(qs))
    ps, qs = ps[:n], qs[:n]
    functions = {
        "multiply": (quat.multiply, (ps, qs)),
        "conjugate": (quat.conjugate, (ps,)),
        "rotation_matrix": (quat.rotation_matrix, (ps,)),
        "from_rotation_matrix": (quat.from_rotation_matrix, (quat.rotation_matrix(ps),)),
        "error_quaternion": (quat.error_quaternion, (ps, qs)),
        "positive_hemisphere": (quat.positive_hemisphere, (ps,)),
        "euler_zyx": (quat.euler_zyx_from_quaternion, (ps,)),
        "to_pinocchio": (quat.pinocchio_xyzw_from_wxyz, (ps,)),
        "from_pinocchio": (quat.wxyz_from_pinocchio_xyzw, (ps,)),
        "check_unit": (quat.check_unit, (ps,)),
    }
    for name, (f, args) in functions.items():
        batch = f(*args)
        single = np.array([f(*(a[i] for a in args)) for i in range(n)])
        np.testing.assert_array_equal(batch, single, err_msg=name)
    # a (2, n, 4) batch too
    stacked = np.stack([ps, qs])
    np.testing.assert_array_equal(
        quat.rotation_matrix(stacked),
        np.stack([quat.rotation_matrix(ps), quat.rotation_matrix(qs)]),
    )


# ---------------------------------------------------------------------------------------------
# Mixer


def _geometry_matrix(rotors: RotorParams) -> np.ndarray:
    """(u, Γ) = A s², rebuilt from r_j × (b e3) − spin_j k e3 (independent of Mixer.matrix)."""
    b, k, d = rotors.thrust_coefficient_N_s2, rotors.drag_coefficient_Nm_s2, rotors.arm_length_m
    a = np.zeros((4, 4))
    for j in range(4):
        a[0, j] = b
        a[1:, j] = np.cross(d * ROTOR_POSITIONS_UNIT[j], [0.0, 0.0, b])
        a[3, j] -= SPIN_SIGN[j] * k
    return a


A_GEOM = _geometry_matrix(ROTORS)
SMAX = ROTORS.max_speed_rad_s**2
DB = ROTORS.arm_length_m * ROTORS.thrust_coefficient_N_s2
WRENCH_SCALE = np.array([4 * ROTORS.thrust_coefficient_N_s2 * SMAX, DB * SMAX, DB * SMAX])
WRENCH_SCALE = np.append(WRENCH_SCALE, 2 * ROTORS.drag_coefficient_Nm_s2 * SMAX)
"""Full-scale u [N], Γ1, Γ2, Γ3 [N·m]: tolerances are relative to these."""
METHODS = ("clip", "attitude_first")
MIXERS = {m: Mixer(ROTORS, method=m) for m in METHODS}


def feasible_speed_sq():
    """s² in [0, s_max²] per rotor, boundaries included (hypothesis tries 0 and 1 exactly)."""
    return st.lists(_floats(0.0, 1.0), min_size=4, max_size=4).map(lambda x: np.array(x) * SMAX)


def demands():
    """Demanded (u, Γ1, Γ2, Γ3), mostly infeasible: beyond the full scale on every axis."""
    return st.tuples(
        _floats(-0.5, 2.0), _floats(-2.0, 2.0), _floats(-2.0, 2.0), _floats(-2.0, 2.0)
    ).map(lambda x: np.array(x) * WRENCH_SCALE)


def _torque_feasible(torque: np.ndarray) -> bool:
    """(Γ1, Γ2, Γ3) is feasible at some thrust: s²(u) = A⁻¹(u, Γ) moves every rotor by the same
    u / 4b, so a thrust exists iff the spread max s² − min s² of A⁻¹(0, Γ) is at most s_max²."""
    sq0 = np.linalg.solve(A_GEOM, np.concatenate([[0.0], torque]))
    return float(np.ptp(sq0)) <= SMAX


def _thrust_range(torque: np.ndarray) -> tuple[float, float]:
    """Feasible collective thrusts [N] for a feasible torque: 0 <= s²_j(0) + u / 4b <= s_max²."""
    sq0 = np.linalg.solve(A_GEOM, np.concatenate([[0.0], torque]))
    b4 = 4.0 * ROTORS.thrust_coefficient_N_s2
    return b4 * float(np.max(-sq0)), b4 * float(np.min(SMAX - sq0))


@_settings(300)
@given(feasible_speed_sq(), st.sampled_from(METHODS))
def test_mixer_round_trip_inside_the_feasible_set(sq, method):
    wrench = A_GEOM @ sq
    out = MIXERS[method].allocate(wrench)
    # A demand realised by speeds in [0, s_max²] (boundaries included) is not saturated: the
    # round-off of A⁻¹ (~1e-16 s_max²) must not raise a flag.
    assert not out.any_saturated, (sq / SMAX, out.saturated)
    np.testing.assert_allclose(out.wrench / WRENCH_SCALE, wrench / WRENCH_SCALE, atol=1e-14)
    np.testing.assert_allclose(out.speed_sq_rad2_s2 / SMAX, sq / SMAX, atol=1e-14)
    np.testing.assert_allclose(out.speed_rad_s**2 / SMAX, out.speed_sq_rad2_s2 / SMAX, atol=1e-15)
    assert out.method == method


@_settings(400)
@given(demands(), st.sampled_from(METHODS))
def test_mixer_outside_the_feasible_set_stays_in_range_and_flags_exactly(wrench, method):
    raw = np.linalg.solve(A_GEOM, wrench)
    # Demands whose rotor lies within round-off of a bound are ambiguous; the exact boundary is
    # covered by the round-trip property.
    assume(np.all(np.abs(raw) > 1e-9 * SMAX) and np.all(np.abs(raw - SMAX) > 1e-9 * SMAX))
    out = MIXERS[method].allocate(wrench)
    sq = out.speed_sq_rad2_s2
    assert np.all(sq >= 0.0) and np.all(sq <= SMAX)
    np.testing.assert_array_equal(out.saturated, (raw < 0.0) | (raw > SMAX))
    np.testing.assert_allclose(out.wrench / WRENCH_SCALE, A_GEOM @ sq / WRENCH_SCALE, atol=1e-14)
    np.testing.assert_allclose(out.speed_rad_s, np.sqrt(sq), rtol=1e-15)
    if method == "clip":
        np.testing.assert_allclose(sq / SMAX, np.clip(raw, 0.0, SMAX) / SMAX, atol=1e-14)
    if not out.any_saturated:
        np.testing.assert_allclose(out.wrench / WRENCH_SCALE, wrench / WRENCH_SCALE, atol=1e-14)


def _step_towards(value: float, target: float, step: float) -> float:
    return value + math.copysign(step, target - value)


@_settings(500)
@given(
    st.one_of(
        demands(),
        # near hover: roll/pitch mostly feasible, yaw and thrust at the edge
        st.tuples(
            _floats(0.3, 1.1), _floats(-1.2, 1.2), _floats(-1.2, 1.2), _floats(-2.5, 2.5)
        ).map(lambda x: np.array(x) * WRENCH_SCALE),
    )
)
def test_attitude_first_keeps_roll_pitch_then_yaw_then_thrust(wrench):
    out = MIXERS["attitude_first"].allocate(wrench).wrench
    tol = 1e-12 * WRENCH_SCALE
    rp_limit = DB * SMAX  # |Γ1|, |Γ2| <= d b s_max² (one pair at 0 and s_max²)
    rp = wrench[1:3]
    if np.max(np.abs(rp)) <= rp_limit:
        # 1. roll/pitch alone feasible (at some yaw and thrust): exact
        np.testing.assert_allclose(out[1:3], rp, atol=tol[1])
        if _torque_feasible(wrench[1:]):
            # 2. yaw feasible with that roll/pitch: exact
            assert out[3] == pytest.approx(wrench[3], abs=tol[3])
            # 3. thrust: the feasible thrust nearest to the demand
            lo, hi = _thrust_range(wrench[1:])
            assert out[0] == pytest.approx(np.clip(wrench[0], lo, hi), abs=tol[0])
        else:
            # yaw as close to the demand as roll/pitch allow: one step further is infeasible
            step = 1e-9 * WRENCH_SCALE[3]
            beyond = _step_towards(out[3], wrench[3], step)
            assert not _torque_feasible(np.array([*rp, beyond]))
    else:
        # roll/pitch infeasible: direction kept, magnitude as large as the rotors allow
        scale = rp_limit / np.max(np.abs(rp))
        np.testing.assert_allclose(out[1:3], scale * rp, atol=tol[1])
    # thrust given up last: with the achieved torque, any thrust nearer the demand is infeasible
    if abs(out[0] - wrench[0]) > tol[0]:
        lo, hi = _thrust_range(out[1:])
        assert out[0] == pytest.approx(np.clip(wrench[0], lo, hi), abs=tol[0])


@_settings(400)
@given(demands())
def test_attitude_first_roll_pitch_error_never_exceeds_clip(wrench):
    """In the max-norm over (Γ1, Γ2), attitude_first is never worse than per-rotor clipping.

    Measured first: this is true in the max-norm, which attitude_first minimises (its error is
    max(0, max|Γ1,2| − d b s_max²), a lower bound for any feasible allocation). It is NOT true
    in the Euclidean norm: with one axis infeasible, scaling both to keep the direction gives up
    some of the feasible axis that clipping may keep (about 14 % of random demands).
    """
    af = MIXERS["attitude_first"].allocate(wrench).wrench
    clip = MIXERS["clip"].allocate(wrench).wrench
    err_af = np.max(np.abs(af[1:3] - wrench[1:3]))
    err_clip = np.max(np.abs(clip[1:3] - wrench[1:3]))
    assert err_af <= err_clip + 1e-12 * WRENCH_SCALE[1]
    assert err_af == pytest.approx(
        max(0.0, np.max(np.abs(wrench[1:3])) - DB * SMAX), abs=1e-12 * WRENCH_SCALE[1]
    )


# ---------------------------------------------------------------------------------------------
# Saturation


def levels():
    return _floats(1e-6, 1e6)


@st.composite
def values_and_level(draw) -> tuple[float, float]:
    """x around a level M, the boundaries ±M exactly included."""
    m = draw(levels())
    x = draw(
        st.one_of(
            st.sampled_from([m, -m, 0.0]),
            _floats(-3.0, 3.0).map(lambda t: t * m),
            _floats(-1e300, 1e300),
        )
    )
    return x, m


@_settings(400)
@given(values_and_level())
def test_saturation_definition(xm):
    x, m = xm
    value, active = saturate(x, m)
    assert abs(value) <= m
    if abs(x) < m:
        assert value == x
    else:
        assert value == math.copysign(m, x)
    # The implementation's convention: active where |x| > M, i.e. where the output differs from
    # the input; at |x| = M the output equals the input and the flag is off.
    assert bool(active) == (abs(x) > m)
    assert bool(active) == (value != x)


@_settings(300)
@given(values_and_level(), _floats(-1e300, 1e300))
def test_saturation_is_monotone_and_odd(xm, y):
    x, m = xm
    lo, hi = sorted((x, y))
    assert saturate(lo, m).value <= saturate(hi, m).value
    assert saturate(-x, m).value == -saturate(x, m).value
    assert bool(saturate(-x, m).active) == bool(saturate(x, m).active)


@_settings(150)
@given(
    st.integers(1, 5).flatmap(
        lambda n: st.lists(_floats(-10.0, 10.0), min_size=3 * n, max_size=3 * n)
    ),
    st.lists(_floats(1e-3, 5.0), min_size=3, max_size=3),
)
def test_saturation_broadcasts_levels_per_component(xs, level):
    x = np.array(xs).reshape(-1, 3)
    level = np.array(level)
    out = saturate(x, level)
    assert out.value.shape == x.shape and out.active.shape == x.shape
    for i in range(x.shape[0]):
        for j in range(3):
            v, a = saturate(x[i, j], level[j])
            assert out.value[i, j] == v and out.active[i, j] == a


# ---------------------------------------------------------------------------------------------
# Position chains: nested saturations


@st.composite
def axis_gains(draw) -> AxisGains:
    """a1 > a2 + a3 and a2 > a3 with a margin of at least 1 % (distinct poles)."""
    a3 = draw(_floats(0.05, 5.0))
    a2 = a3 * (1.0 + draw(_floats(0.01, 4.0)))
    a1 = (a2 + a3) * (1.0 + draw(_floats(0.01, 4.0)))
    return AxisGains(a1, a2, a3, draw(_floats(0.05, 50.0)))


def position_gains(form: str | None = None):
    forms = st.sampled_from(["nested", "paper"]) if form is None else st.just(form)
    return st.builds(PositionGains, axis_gains(), axis_gains(), axis_gains(), forms)


def state_components():
    """Moderate values and huge ones. Above ~1e300 the products c ∫e overflow to ±inf and
    inf − inf gives NaN: such states are not finite states of the vehicle, so they are left out."""
    return st.one_of(_floats(-10.0, 10.0), _floats(-1e100, 1e100))


def state_vectors():
    return st.lists(state_components(), min_size=3, max_size=3).map(np.array)


@_settings(400)
@given(position_gains(), state_vectors(), state_vectors(), state_vectors())
def test_position_accel_is_bounded_for_both_forms(gains, integral, error, velocity):
    rbar = gains.array("rbar")
    single = position_acceleration_single(gains, integral, error, velocity)
    batch = position_acceleration(gains, integral, error, velocity)
    for out in (single, batch):
        assert np.all(np.isfinite(out.accel_m_s2))
        assert np.all(np.abs(out.accel_m_s2) <= rbar * (1.0 + 1e-14))
    np.testing.assert_allclose(single.accel_m_s2, batch.accel_m_s2, rtol=1e-15, atol=0.0)
    np.testing.assert_array_equal(single.saturated, batch.saturated)


def _jacobian_at_zero(gains: PositionGains) -> np.ndarray:
    """(3 axes, 3) central differences of r w.r.t. (∫e, e, v) at 0, inside the linear zone."""
    vs = gains.array("varsigma")
    coeff = gains.array("a1") + gains.array("c_int") + gains.array("c_err") + 1.0
    h = 1e-3 * vs / coeff  # every |z_i| stays far below ς
    jac = np.zeros((3, 3))
    for k in range(3):
        step = np.zeros((3, 3))
        step[k] = h
        plus = position_acceleration(gains, *step)
        minus = position_acceleration(gains, *(-step))
        assert not plus.saturated.any() and not minus.saturated.any()
        jac[:, k] = (plus.accel_m_s2 - minus.accel_m_s2) / (2.0 * h)
    return jac


@_settings(200)
@given(position_gains())
def test_linear_zone_poles(gains):
    jac = _jacobian_at_zero(gains)
    for i, axis in enumerate(gains.axes):
        a1, a2, a3 = axis.a1, axis.a2, axis.a3
        companion = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], jac[i]])
        if gains.form == "nested":
            expected = np.poly([-a1, -a2, -a3])
        else:  # eq. (43) with the index fixes: s³ + Σa s² + (a1 a2 + a3) s + a2 a3
            expected = np.array([1.0, a1 + a2 + a3, a1 * a2 + a3, a2 * a3])
        # the last row of the companion matrix is minus the polynomial's coefficients
        np.testing.assert_allclose(-jac[i][::-1], expected[1:], rtol=1e-7)
        np.testing.assert_allclose(np.poly(companion), expected, rtol=1e-6)
        if gains.form == "nested":
            eig = np.sort(np.linalg.eigvals(companion).real)
            np.testing.assert_allclose(eig, np.sort([-a1, -a2, -a3]), rtol=1e-4)


# ---------------------------------------------------------------------------------------------
# Desired attitude and thrust


def accelerations():
    """Commanded r [m/s²]: moderate, large, and near the horizontal-thrust plane f_z ≈ 0."""
    horiz = st.tuples(
        _floats(-20.0, 20.0),
        _floats(-20.0, 20.0),
        st.one_of(st.just(0.0), _floats(-1e-3, 1e-3), _floats(-1e-9, 1e-9)).map(
            lambda dz: dz - GRAVITY
        ),
    )
    return st.one_of(
        st.tuples(_floats(-30.0, 30.0), _floats(-30.0, 30.0), _floats(-30.0, 30.0)),
        st.tuples(_floats(-1e6, 1e6), _floats(-1e6, 1e6), _floats(-1e6, 1e6)),
        horiz,
    ).map(np.array)


def _wrap(angle: float) -> float:
    return math.atan2(math.sin(angle), math.cos(angle))


@_settings(400)
@given(accelerations(), _floats(-10.0, 10.0), _floats(0.05, 10.0))
def test_desired_attitude_points_thrust_along_f_with_yaw(r, yaw, mass):
    thrust_min, thrust_max = 0.1, 11.5
    out = desired_attitude_and_thrust(r, yaw, mass, thrust_max, GRAVITY, thrust_min)
    f = r + np.array([0.0, 0.0, GRAVITY])
    norm = float(np.linalg.norm(f))
    qd = out.quat_desired_wxyz
    rot = quat.rotation_matrix(qd)
    assert np.linalg.norm(qd) == pytest.approx(1.0, abs=1e-14)
    assert qd[0] >= 0.0
    # u: m̂ |f| clamped; the clamp only changes the magnitude, never b3
    assert thrust_min <= out.thrust_N <= thrust_max
    assert out.thrust_N == pytest.approx(np.clip(mass * norm, thrust_min, thrust_max), rel=1e-14)
    assert bool(out.thrust_clamped) == (not thrust_min <= mass * norm <= thrust_max)
    b3 = f / norm if norm >= 1e-12 else np.array([0.0, 0.0, 1.0])
    np.testing.assert_allclose(out.thrust_direction_world, b3, atol=1e-12)
    np.testing.assert_allclose(rot[:, 2], b3, atol=1e-9)
    # ZYX yaw: R e1 = (cψ cθ, sψ cθ, −sθ) with cos θ >= 0 (the documented convention), so the
    # horizontal part of R e1 points along ψd; this form needs no division by cos θ.
    heading = np.array([math.cos(yaw), math.sin(yaw)])
    assert rot[1, 0] * heading[0] - rot[0, 0] * heading[1] == pytest.approx(0.0, abs=1e-9)
    assert rot[0, 0] * heading[0] + rot[1, 0] * heading[1] >= -1e-12
    cos_pitch = math.hypot(rot[0, 0], rot[1, 0])
    if cos_pitch > 1e-6:  # away from gimbal lock the extracted yaw is ψd (mod 2π)
        yaw_qd = float(quat.euler_zyx_from_quaternion(qd)[2])
        assert _wrap(yaw_qd - yaw) == pytest.approx(0.0, abs=1e-9 / cos_pitch)
    # the batch (array) backend gives the same result as the single-state one
    batch = desired_attitude_and_thrust(
        r[None], np.array([yaw]), np.array([mass]), thrust_max, GRAVITY, thrust_min
    )
    np.testing.assert_allclose(batch.quat_desired_wxyz[0], qd, atol=1e-15)
    np.testing.assert_allclose(batch.thrust_N[0], out.thrust_N, rtol=1e-15)
    assert bool(batch.thrust_clamped[0]) == bool(out.thrust_clamped)


# ---------------------------------------------------------------------------------------------
# Attitude law (eq. 20)


def positive_triples(lo: float, hi: float):
    return st.tuples(_floats(lo, hi), _floats(lo, hi), _floats(lo, hi))


def attitude_gains():
    return st.builds(
        AttitudeGains,
        positive_triples(1e-3, 1.0),
        positive_triples(0.1, 10.0),
        positive_triples(0.01, 1.0),
        positive_triples(0.01, 1.0),
    )


def vectors3(lo: float, hi: float):
    return st.tuples(_floats(lo, hi), _floats(lo, hi), _floats(lo, hi)).map(np.array)


@_settings(300)
@given(
    attitude_gains(),
    unit_quaternions(),
    unit_quaternions(),
    st.one_of(vectors3(-20.0, 20.0), vectors3(-1e12, 1e12)),
    st.one_of(vectors3(-1.0, 1.0), vectors3(-1e6, 1e6)),
)
def test_attitude_torque_is_bounded(gains, q, qd, w, gamma_hat):
    single = attitude_torque_single(gains, q, qd, w, gamma_hat)
    batch = attitude_torque(gains, q, qd, w, gamma_hat)
    for out in (single, batch):
        assert np.all(np.abs(out.torque_body_Nm) <= gains.outer_limit_array)
        assert out.error_quat_wxyz[0] >= 0.0
    np.testing.assert_allclose(single.torque_body_Nm, batch.torque_body_Nm, rtol=1e-15, atol=0.0)


@_settings(300)
@given(attitude_gains(), unit_quaternions(), vectors3(-1.0, 1.0), st.booleans())
def test_attitude_torque_at_zero_error_is_minus_saturated_gamma_hat(gains, q, gamma_hat, flip):
    # q and -q are the same attitude: the hemisphere choice gives qe = (1, 0) for both.
    qd = -q if flip else q
    out = attitude_torque_single(gains, q, qd, np.zeros(3), gamma_hat)
    np.testing.assert_allclose(out.error_quat_wxyz, quat.IDENTITY_WXYZ, atol=1e-15)
    expected = -np.clip(gamma_hat, -gains.outer_limit_array, gains.outer_limit_array)
    np.testing.assert_allclose(out.torque_body_Nm, expected, atol=1e-14)
    inside = np.abs(gamma_hat) < gains.outer_limit_array * (1.0 - 1e-9)
    np.testing.assert_allclose(out.torque_body_Nm[inside], -gamma_hat[inside], atol=1e-14)
