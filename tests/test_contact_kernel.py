"""The ground-contact kernel (:func:`quadmanip.kernels.contact.ground_contact`) and the
external-force kernel against independent computations: the points' positions from
Pinocchio's frame placements, their velocities from a finite difference along the motion,
the law of :class:`~quadmanip.scenario.Ground` in numpy, and the wrench of each joint equal,
about the world origin, to the sum of ``(f, p × f)`` of its points."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from quadmanip import Plant, QuadManipModel
from quadmanip.contact import GroundContact
from quadmanip.plant import ExternalForce
from quadmanip.scenario import Ground

GROUND = Ground()
EPS = 1e-6
"""Step [s] of the central finite difference of the points' positions along the motion."""


@pytest.fixture(scope="module")
def model():
    return QuadManipModel.from_params()


@pytest.fixture(scope="module")
def contact(model):
    return GroundContact(model, GROUND)


def _random_state(model, contact, rng, spread_m=0.03):
    """A tilted vehicle near the ground (its feet about ``spread_m`` around the plane), the
    arm at random angles, moving at random."""
    quat = rng.normal(size=4) * 0.15
    quat[0] = 1.0
    quat /= np.linalg.norm(quat)
    z = rng.uniform(-spread_m, spread_m)  # the take-off height puts the feet on the ground
    q = model.configuration((rng.uniform(-1, 1), rng.uniform(-1, 1), z), quat,
                            tuple(rng.uniform(-1.5, 1.5, 3)))
    v = rng.normal(size=model.layout.nv) * np.array([0.3] * 3 + [1.0] * 3 + [1.0] * 3)
    return q, v


def _material_points(model, contact, q):
    """Per contact point: its joint, and the body-fixed point that is the sphere's lowest
    point at ``q``, in that joint's frame [m] (from frame placements, not the kernel)."""
    pm = model.model
    data = pm.createData()
    pin.framesForwardKinematics(pm, data, q)
    out = []
    for p in contact.points:
        fid = model.frame_id(p.frame)
        o_m_f = data.oMf[fid]
        joint = int(pm.frames[fid].parentJoint)
        low_world = o_m_f.act(np.array(p.offset_m)) - np.array((0.0, 0.0, p.radius_m))
        out.append((joint, data.oMi[joint].actInv(low_world)))
    return out


def _world_points(model, points, q):
    pm = model.model
    data = pm.createData()
    pin.forwardKinematics(pm, data, q)
    return np.array([data.oMi[j].act(local) for j, local in points])


def _independent(model, contact, q, v):
    """Penetration, normal speed, force [world] and contact point of every point, and the
    wrench about the world origin each joint should feel."""
    pm = model.model
    points = _material_points(model, contact, q)
    pos = _world_points(model, points, q)
    vel = (_world_points(model, points, pin.integrate(pm, q, EPS * v))
           - _world_points(model, points, pin.integrate(pm, q, -EPS * v))) / (2.0 * EPS)
    g = contact.ground
    depth = contact.height_m - pos[:, 2]
    speed = -vel[:, 2]
    force = np.zeros_like(pos)
    for i in range(len(pos)):
        fn = g.stiffness_N_per_m * depth[i] + g.damping_N_s_per_m * speed[i]
        if depth[i] > 0.0 and fn > 0.0:
            slip = np.hypot(vel[i, 0], vel[i, 1])
            gamma = min(g.friction_coefficient * fn / max(slip, g.friction_velocity_m_s),
                        g.max_friction_damping_N_s_per_m)
            force[i] = (-gamma * vel[i, 0], -gamma * vel[i, 1], fn)
    wrench = {}
    for i, (j, _) in enumerate(points):
        w = wrench.setdefault(j, np.zeros(6))
        w[:3] += force[i]
        w[3:] += np.cross(pos[i], force[i])
    return depth, speed, force, pos, vel, wrench


def _world_wrench(model, q, fext, j):
    pm = model.model
    data = pm.createData()
    pin.forwardKinematics(pm, data, q)
    return data.oMi[j].act(fext[j]).vector


def test_the_kernel_matches_an_independent_computation_on_random_states(model, contact):
    rng = np.random.default_rng(11)
    pressing = 0
    for _ in range(60):
        q, v = _random_state(model, contact, rng)
        depth, speed, force, pos, _, wrench = _independent(model, contact, q, v)
        st = contact.state(q, v)
        np.testing.assert_allclose(st.penetration_m, depth, rtol=0, atol=1e-14)
        np.testing.assert_allclose(st.contact_world_m, pos, rtol=0, atol=1e-14)
        np.testing.assert_allclose(st.normal_speed_m_s, speed, rtol=0, atol=1e-7)
        np.testing.assert_allclose(st.force_world_N, force, rtol=1e-6, atol=1e-5)
        fext = contact.forces(q, v)
        if not np.any(force[:, 2] > 0.0):
            assert fext is None
            continue
        pressing += int(np.sum(force[:, 2] > 0.0))
        for j, w in wrench.items():  # each joint's wrench, about the world origin
            np.testing.assert_allclose(_world_wrench(model, q, fext, j), w, rtol=1e-6,
                                       atol=1e-5)
        # and in the joint's LOCAL frame: Σ r × f of its points (r from the joint's origin)
        data = model.model.createData()
        pin.forwardKinematics(model.model, data, q)
        for j in wrench:
            rot, origin = data.oMi[j].rotation, data.oMi[j].translation
            mine = [i for i, (jj, _) in enumerate(_material_points(model, contact, q))
                    if jj == j]
            f_local = st.force_world_N[mine] @ rot  # rows: Rᵀ f
            r_local = (st.contact_world_m[mine] - origin) @ rot
            expected = np.concatenate([f_local.sum(axis=0),
                                       np.cross(r_local, f_local).sum(axis=0)])
            np.testing.assert_allclose(fext[j].vector, expected, rtol=1e-12, atol=1e-12)
    assert pressing >= 60  # the states did press on the ground


def test_a_point_above_the_ground_feels_nothing(model, contact):
    rng = np.random.default_rng(3)
    q, v = _random_state(model, contact, rng)
    q[2] = 1.0  # a metre up
    v[2] = -3.0  # falling fast: still nothing before it touches
    st = contact.state(q, v)
    assert np.all(st.penetration_m < 0.0)
    assert not np.any(st.force_world_N)
    assert contact.forces(q, v) is None
    base = pin.StdVec_Force()
    for j in range(model.model.njoints):
        base.append(pin.Force(np.full(6, float(j))))
    assert contact.forces(q, v, base) is base
    assert [base[j].vector.tolist() for j in range(len(base))] == [[float(j)] * 6
                                                                    for j in range(len(base))]
    assert contact.crash(q, v) is None


def test_a_point_in_the_ground_moving_out_fast_feels_nothing(model, contact):
    """δ > 0 but ``k δ + c dδ/dt <= 0``: the ground does not pull."""
    q = model.configuration((0.0, 0.0, -0.001), (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    v = np.zeros(model.layout.nv)
    v[2] = 0.2  # up at 0.2 m/s: 3000 * 0.001 - 30 * 0.2 < 0
    st = contact.state(q, v)
    feet = [i for i, p in enumerate(contact.points) if p.kind == "gear"]
    assert np.all(st.penetration_m[feet] > 0.0)
    assert not np.any(st.force_world_N)
    assert contact.forces(q, v) is None


def test_friction_opposes_the_slip_and_is_bounded(model, contact):
    rng = np.random.default_rng(5)
    g = contact.ground
    seen = 0
    for _ in range(40):
        q, v = _random_state(model, contact, rng, spread_m=0.01)
        st = contact.state(q, v)
        _, _, _, _, vel, _ = _independent(model, contact, q, v)
        for i in np.flatnonzero(st.force_world_N[:, 2] > 0.0):
            ft, vt, fn = st.force_world_N[i, :2], vel[i, :2], st.force_world_N[i, 2]
            if np.hypot(*vt) < 1e-6:
                continue
            seen += 1
            assert float(ft @ vt) < 0.0  # against the slip
            assert abs(ft[0] * vt[1] - ft[1] * vt[0]) <= 1e-6 * np.hypot(*ft)  # along it
            assert np.hypot(*ft) <= g.friction_coefficient * fn * (1 + 1e-12)
            assert np.hypot(*ft) <= g.max_friction_damping_N_s_per_m * np.hypot(*vt) * 1.001
    assert seen >= 20


def test_forces_add_to_a_base_and_crash_agrees_with_the_state(model, contact):
    rng = np.random.default_rng(9)
    for _ in range(20):
        q, v = _random_state(model, contact, rng, spread_m=0.005)
        own = contact.forces(q, v)
        if own is None:
            continue
        own = [own[j].vector.copy() for j in range(model.model.njoints)]
        base = pin.StdVec_Force()
        extra = rng.normal(size=(model.model.njoints, 6))
        for row in extra:
            base.append(pin.Force(row))
        out = contact.forces(q, v, base)
        assert out is base
        for j in range(model.model.njoints):
            np.testing.assert_allclose(out[j].vector, extra[j] + own[j], rtol=1e-15,
                                       atol=1e-15)
        st = contact.state(q, v)
        cause = contact.crash(q, v)
        touching = np.flatnonzero(st.penetration_m > 0.0)
        names = [contact.points[i].name for i in touching]
        if cause is not None:
            assert any(name in cause for name in names)
        else:
            assert all(contact.points[i].kind in ("gear", "arm") for i in touching)
            assert np.all(st.normal_speed_m_s[touching] <= contact.ground.crash_speed_m_s)


def test_external_forces_are_each_joints_wrench_about_the_world_origin(model):
    """Several forces (two on one joint, one with a pure torque) as ABA's LOCAL forces:
    about the world origin, each joint's is Σ (F, p × F + τ) of its forces, ``p`` the
    point's world position from the frame placements."""
    plant = Plant(model)
    pm = model.model
    rng = np.random.default_rng(4)
    for _ in range(10):
        q = model.configuration(tuple(rng.normal(size=3)), _unit(rng),
                                tuple(rng.normal(size=3)))
        forces = (
            ExternalForce(tuple(rng.normal(size=3)), "load", tuple(rng.normal(size=3) * 0.1)),
            ExternalForce(tuple(rng.normal(size=3)), "end_effector", (0.0, 0.0, 0.0),
                          tuple(rng.normal(size=3))),
            ExternalForce(tuple(rng.normal(size=3)), "base_link",
                          tuple(rng.normal(size=3) * 0.2), tuple(rng.normal(size=3))),
        )
        fext = plant._external_forces(q, forces)
        data = pm.createData()
        pin.framesForwardKinematics(pm, data, q)
        expected = {}
        for ext in forces:
            fid = model.frame_id(ext.frame)
            j = int(pm.frames[fid].parentJoint)
            p = data.oMf[fid].act(np.array(ext.point_local_m))
            f, tau = np.array(ext.force_world_N), np.array(ext.torque_world_Nm)
            w = expected.setdefault(j, np.zeros(6))
            w += np.concatenate([f, np.cross(p, f) + tau])
        for j in range(pm.njoints):
            got = data.oMi[j].act(fext[j]).vector
            np.testing.assert_allclose(got, expected.get(j, np.zeros(6)), rtol=1e-12,
                                       atol=1e-12)
    assert plant._external_forces(q, ()) is None


def _unit(rng):
    x = rng.normal(size=4)
    return tuple(float(c) for c in x / np.linalg.norm(x))
