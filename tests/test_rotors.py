"""Mixer, allocation, authority, spin signs and their effect on the simulated vehicle."""

from __future__ import annotations

import re

import numpy as np
import pytest

from quadmanip import Mixer, Plant, PlantInput, RotorParams, StateError, rotors
from quadmanip import quaternion as quat
from quadmanip.rotors import SPIN_SIGN, gyroscopic_torque_body

N_CASES = 200
ROTORS = RotorParams()


def _sign_table_from_docstring() -> np.ndarray:
    """The (4 rotors, 4 wrench components) sign table written in quadmanip.rotors' docstring."""
    rows = re.findall(
        r"^\s+([1-4])\s+([+\-0])\s+([+\-0])\s+([+\-0])\s+([+\-0])\s*$", rotors.__doc__, re.M
    )
    assert [int(r[0]) for r in rows] == [1, 2, 3, 4], "sign table missing from the docstring"
    value = {"+": 1.0, "-": -1.0, "0": 0.0}
    return np.array([[value[c] for c in r[1:]] for r in rows])


def _hover_wrench(model) -> float:
    return model.total_mass_kg * model.gravity_m_s2


def test_each_rotor_contribution_has_the_documented_sign():
    mixer = Mixer(ROTORS)
    table = _sign_table_from_docstring()
    for j in range(4):
        sq = np.zeros(4)
        sq[j] = 1e5
        np.testing.assert_array_equal(np.sign(np.round(mixer.wrench(sq), 15)), table[j])


def test_mixer_is_r_cross_f_plus_drag():
    """Column j = (b, r_j × b e3 - SPIN_SIGN_j k e3): rebuilt from the geometry."""
    mixer = Mixer(ROTORS)
    b, k, d = ROTORS.thrust_coefficient_N_s2, ROTORS.drag_coefficient_Nm_s2, ROTORS.arm_length_m
    positions = {0: (-d, 0, 0), 1: (0, d, 0), 2: (d, 0, 0), 3: (0, -d, 0)}  # README, difference 2
    for j, r in positions.items():
        torque = np.cross(r, [0.0, 0.0, b]) - SPIN_SIGN[j] * k * np.array([0.0, 0.0, 1.0])
        np.testing.assert_allclose(mixer.matrix[:, j], np.concatenate([[b], torque]), rtol=1e-15)
    # eq. (17) corrected: Γ3 = k (s1² - s2² + s3² - s4²)
    np.testing.assert_allclose(mixer.matrix[3], k * np.array([1.0, -1.0, 1.0, -1.0]), rtol=1e-15)


@pytest.mark.parametrize("method", ["clip", "attitude_first"])
def test_round_trip_wrench_speed_wrench(method, rng):
    mixer = Mixer(ROTORS, method=method)
    for _ in range(N_CASES):
        sq = rng.uniform(0.05, 0.95, 4) * mixer.speed_sq_max
        wrench = mixer.wrench(sq)
        out = mixer.allocate(wrench)
        assert not out.any_saturated
        np.testing.assert_allclose(out.speed_sq_rad2_s2, sq, rtol=1e-10)
        np.testing.assert_allclose(out.wrench, wrench, rtol=1e-10, atol=1e-13)
        np.testing.assert_allclose(out.speed_rad_s**2, sq, rtol=1e-10)
        assert out.method == method


def test_clipping_reports_the_saturated_rotor(model):
    mixer = Mixer(ROTORS, method="clip")
    u = _hover_wrench(model)
    # a large negative pitch torque needs rotor 3 (front) above its maximum
    out = mixer.allocate(np.array([u, 0.0, -0.4, 0.0]))
    np.testing.assert_array_equal(out.saturated, [False, False, True, False])
    assert out.speed_sq_rad2_s2[2] == pytest.approx(mixer.speed_sq_max)
    # a larger one also needs rotor 1 (rear) below zero
    out = mixer.allocate(np.array([u, 0.0, -0.6, 0.0]))
    np.testing.assert_array_equal(out.saturated, [True, False, True, False])
    assert out.speed_sq_rad2_s2[0] == 0.0
    # a roll torque: rotor 2 (left, +y) runs high
    out = mixer.allocate(np.array([u, 0.4, 0.0, 0.0]))
    np.testing.assert_array_equal(out.saturated, [False, True, False, False])
    out = mixer.allocate(np.array([u, 0.1, 0.0, 0.0]))
    assert not out.any_saturated
    out = mixer.allocate(np.array([1.2 * ROTORS.max_thrust_N, 0.0, 0.0, 0.0]))
    np.testing.assert_array_equal(out.saturated, [True] * 4)
    assert out.wrench[0] == pytest.approx(ROTORS.max_thrust_N)


def test_attitude_first_keeps_roll_when_clipping_collapses_it(model):
    """Arm horizontal along +y_b (rotor 2 near 87 %), then a push needing more roll + yaw."""
    u = _hover_wrench(model)
    hold = -model.gamma_arm(np.array([np.pi / 2, np.pi / 2, 0.0]), thrust_N=u)
    assert hold[0] == pytest.approx(0.158, abs=2e-3)
    base = Mixer(ROTORS).unclipped(np.array([u, *hold]))
    assert base[1] / ROTORS.max_speed_rad_s**2 == pytest.approx(0.87, abs=0.01)
    demand = np.array([u, hold[0] + 0.15, 0.0, -0.08])
    clip = Mixer(ROTORS, "clip").allocate(demand)
    first = Mixer(ROTORS, "attitude_first").allocate(demand)
    assert clip.any_saturated and first.any_saturated
    print(
        f"roll demanded {demand[1]:.3f}, clip gives {clip.wrench[1]:.3f}, "
        f"attitude_first gives {first.wrench[1]:.3f} N·m"
    )
    assert clip.wrench[1] < 0.6 * demand[1], "plain clipping should collapse the roll torque"
    np.testing.assert_allclose(first.wrench[1:3], demand[1:3], atol=1e-12)
    # yaw comes next, collective thrust is given up last
    assert abs(first.wrench[3]) <= abs(demand[3]) + 1e-12 and np.sign(first.wrench[3]) == -1.0
    assert first.wrench[0] < u
    assert np.all(first.speed_sq_rad2_s2 >= 0.0)
    assert np.all(first.speed_sq_rad2_s2 <= Mixer(ROTORS).speed_sq_max)


def test_attitude_first_priorities_on_random_demands(rng):
    mixer = Mixer(ROTORS, "attitude_first")
    b, d, smax = ROTORS.thrust_coefficient_N_s2, ROTORS.arm_length_m, mixer.speed_sq_max
    for _ in range(N_CASES):
        demand = np.array(
            [
                rng.uniform(0, 14),
                rng.uniform(-0.5, 0.5),
                rng.uniform(-0.5, 0.5),
                rng.uniform(-0.2, 0.2),
            ]
        )
        out = mixer.allocate(demand)
        sq = out.speed_sq_rad2_s2
        assert np.all(sq >= 0.0) and np.all(sq <= smax * (1 + 1e-12))
        np.testing.assert_allclose(mixer.wrench(sq), out.wrench, rtol=1e-12, atol=1e-15)
        if not out.any_saturated:
            np.testing.assert_allclose(out.wrench, demand, rtol=1e-10, atol=1e-13)
        if max(abs(demand[1]), abs(demand[2])) <= d * b * smax:  # roll/pitch alone feasible
            np.testing.assert_allclose(out.wrench[1:3], demand[1:3], atol=1e-12)
            # yaw next: if yaw is short of demand, thrust cannot help (every rotor at a bound)
            if abs(out.wrench[3] - demand[3]) > 1e-9:
                at_bound = (sq < smax * 1e-9) | (sq > smax * (1 - 1e-9))
                assert at_bound.sum() >= 2


def test_torque_authority_at_hover(model):
    mixer = Mixer(ROTORS)
    u = _hover_wrench(model)
    authority = mixer.torque_authority_at_thrust(u)
    np.testing.assert_allclose(authority, [0.264, 0.264, 0.100], atol=1.5e-3)  # item 7
    for axis in range(3):
        wrench = np.array([u, 0.0, 0.0, 0.0])
        wrench[1 + axis] = authority[axis]
        assert not mixer.allocate(wrench * [1, 0.999, 0.999, 0.999]).any_saturated
        assert mixer.allocate(wrench * [1, 1.01, 1.01, 1.01]).any_saturated


def test_allocate_rejects_bad_demand():
    with pytest.raises(StateError, match="4 finite"):
        Mixer(ROTORS).allocate(np.array([1.0, 0.0, np.nan, 0.0]))


def test_gyroscopic_torque_is_minus_w_cross_h(rng):
    e3 = np.array([0.0, 0.0, 1.0])
    jr = ROTORS.rotor_inertia_kgm2
    for _ in range(N_CASES):
        w = rng.normal(size=3)
        s = rng.uniform(0.0, 700.0, 4)
        h = sum(SPIN_SIGN[j] * jr * s[j] * e3 for j in range(4))  # +1: CCW, momentum along +z_b
        np.testing.assert_allclose(
            gyroscopic_torque_body(w, s, jr), -np.cross(w, h), rtol=1e-12, atol=1e-18
        )


def test_drag_reaction_follows_spin_sign():
    """A rotor spinning along +z_b (SPIN_SIGN +1) pushes the body about -z_b."""
    mixer = Mixer(ROTORS)
    for j in range(4):
        assert np.sign(mixer.matrix[3, j]) == -SPIN_SIGN[j]


def test_plant_uses_the_gyroscopic_term(model, rng):
    with_g, without = Plant(model), Plant(model, rotor_gyroscopic=False)
    for _ in range(10):
        v = rng.normal(size=model.layout.nv)
        s = rng.uniform(200.0, 700.0, 4)
        _, t1 = with_g.rotor_wrench_body(v, s)
        _, t0 = without.rotor_wrench_body(v, s)
        w = v[model.layout.base_angular_velocity]
        np.testing.assert_allclose(t1 - t0, gyroscopic_torque_body(w, s, ROTORS.rotor_inertia_kgm2))


@pytest.mark.parametrize("axis", [0, 1, 2], ids=["roll", "pitch", "yaw"])
def test_positive_torque_command_turns_vehicle_positively(model, axis):
    """README, difference 2: a positive Γ_i command turns the vehicle positively about that axis."""
    plant = Plant(model)
    lay = model.layout
    u = _hover_wrench(model)
    wrench = np.array([u, 0.0, 0.0, 0.0])
    wrench[1 + axis] = 0.01
    out = Mixer(ROTORS).allocate(wrench)
    assert not out.any_saturated
    q = model.configuration((0.0, 0.0, 1.0))
    v = np.zeros(lay.nv)
    inp = PlantInput(out.speed_rad_s)
    for _ in range(200):
        q, v = plant.step(q, v, inp, 1e-3)
    w = v[lay.base_angular_velocity]
    rotvec = 2.0 * quat.positive_hemisphere(model.base_quat_wxyz(q))[1:]
    assert w[axis] > 0.0 and rotvec[axis] > 0.0
    others = [i for i in range(3) if i != axis]
    assert np.max(np.abs(w[others])) < 0.05 * w[axis]


@pytest.mark.parametrize("method", ["clip", "attitude_first"])
def test_a_demand_realised_on_the_bounds_is_not_saturation(method, rng):
    """Wrenches of squared speeds ON the range ends (0 or s_max², some rotors each) come back
    from the allocation's inverse off by round-off only: no rotor is reported saturated and
    the same speeds are returned; just beyond a bound (1e-9 s_max²) the rotor is."""
    mixer = Mixer(ROTORS, method=method)
    smax = mixer.speed_sq_max
    for _ in range(50):
        sq = rng.uniform(0.1, 0.9, 4) * smax
        ends = rng.permutation(4)[: rng.integers(1, 5)]
        sq[ends] = rng.choice([0.0, smax], ends.size)
        out = mixer.allocate(mixer.wrench(sq))
        assert not out.any_saturated, (sq / smax, out.saturated)
        np.testing.assert_allclose(out.speed_sq_rad2_s2, sq, rtol=0, atol=1e-12 * smax)
    beyond = mixer.allocate(mixer.wrench(np.full(4, smax * (1 + 1e-9))))
    np.testing.assert_array_equal(beyond.saturated, [True] * 4)


def test_attitude_first_scales_an_infeasible_roll_pitch_demand_along_its_direction():
    """A roll/pitch demand beyond the rotors' differential authority ``d b s_max²`` is scaled
    down as a whole: the realised (Γ1, Γ2) keeps the demanded direction, and the larger of
    the two rotor-pair differences spans the whole range [0, s_max²]."""
    mixer = Mixer(ROTORS, "attitude_first")
    b, d, smax = ROTORS.thrust_coefficient_N_s2, ROTORS.arm_length_m, mixer.speed_sq_max
    authority = d * b * smax
    for g1, g2 in ((3.0, 1.5), (-1.0, 2.5), (4.0, -4.0), (0.5, -6.0)):
        demand = np.array([4.0, g1 * authority, g2 * authority, 0.0])
        out = mixer.allocate(demand)
        realised = out.wrench[1:3]
        cross = realised[0] * demand[2] - realised[1] * demand[1]
        assert abs(cross) <= 1e-9 * np.linalg.norm(realised) * np.linalg.norm(demand[1:3])
        assert realised @ demand[1:3] > 0.0
        assert max(abs(realised[0]), abs(realised[1])) == pytest.approx(authority, rel=1e-12)


def test_attitude_first_gives_up_only_the_thrust_it_must():
    """Collective thrust is given up last, and only as far as needed: a high thrust with a
    roll torque that pushes a rotor above s_max² keeps roll, pitch and yaw and comes down
    just until the highest rotor is AT s_max²; a low one with a torque that needs a rotor
    below 0 goes up just until the lowest is at 0."""
    mixer = Mixer(ROTORS, "attitude_first")
    smax = mixer.speed_sq_max
    for u, sign in ((0.95 * ROTORS.max_thrust_N, 1.0), (0.03 * ROTORS.max_thrust_N, -1.0)):
        demand = np.array([u, 0.05, -0.02, 0.01])
        out = mixer.allocate(demand)
        assert out.any_saturated
        np.testing.assert_allclose(out.wrench[1:], demand[1:], rtol=1e-10, atol=1e-13)
        sq = out.speed_sq_rad2_s2
        if sign > 0:
            assert out.wrench[0] < u and sq.max() == pytest.approx(smax, rel=1e-12)
        else:
            assert out.wrench[0] > u and sq.min() == pytest.approx(0.0, abs=1e-9 * smax)


def test_a_tiny_positive_demand_is_not_saturation():
    """A rotor asked for a squared speed inside the range but below the flag's tolerance
    (1e-13 s_max² >= 0) is not reported saturated."""
    mixer = Mixer(ROTORS, "clip")
    sq = np.array([1e-13, 0.5, 0.5, 0.5]) * mixer.speed_sq_max
    out = mixer.allocate(mixer.wrench(sq))
    assert not out.any_saturated
