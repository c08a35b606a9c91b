"""An independent engine: MuJoCo on the same URDF agrees with Pinocchio's ABA and the Plant."""

from __future__ import annotations

import sys

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from quadmanip import ExternalForce, ModelError, Plant, PlantInput, QuadmanipError
from quadmanip.mujoco_plant import MujocoPlant, import_mujoco

N_CASES = 100


def _random_input(rng) -> PlantInput:
    force = ExternalForce(
        tuple(rng.normal(size=3)),
        "end_effector",
        tuple(0.02 * rng.normal(size=3)),
        tuple(0.02 * rng.normal(size=3)),
    )
    return PlantInput(
        rotor_speed_rad_s=rng.uniform(250.0, 700.0, 4),
        arm_torque_Nm=0.05 * rng.normal(size=3),
        external_forces=(force,),
    )


def _worst_relative_difference(model, rng, random_state, n=N_CASES, speed=2.0) -> float:
    plant, mj = Plant(model), MujocoPlant(model)
    worst = 0.0
    for _ in range(n):
        q, v = random_state(model, rng, speed)
        inp = _random_input(rng)
        a_pin, a_mj = plant.acceleration(q, v, inp), mj.acceleration(q, v, inp)
        worst = max(worst, np.linalg.norm(a_mj - a_pin) / np.linalg.norm(a_pin))
    return worst


def test_same_masses_inertias_and_no_visual_meshes(model, rng, random_state):
    mj = MujocoPlant(model)
    m = mj.mj_model
    assert mj.total_mass_kg() == pytest.approx(model.total_mass_kg, rel=1e-14)
    # visuals discarded: one primitive collision shape per link that has one (base, three arm
    # links, load, four feet), no mesh
    assert m.nmesh == 0 and m.ngeom == 9
    primitives = {
        mujoco.mjtGeom.mjGEOM_BOX,
        mujoco.mjtGeom.mjGEOM_SPHERE,
        mujoco.mjtGeom.mjGEOM_CYLINDER,
    }
    assert {int(t) for t in m.geom_type} <= {int(t) for t in primitives}
    # inertias as given by the URDF (not from geoms): compare the kinetic energy and the CoM
    for _ in range(20):
        q, v = random_state(model, rng, 2.0)
        ke = pin.computeKineticEnergy(model.model, model.data, q, v)
        assert mj.kinetic_energy(q, v) == pytest.approx(ke, rel=1e-12)
        np.testing.assert_allclose(
            mj.center_of_mass_world(q), pin.centerOfMass(model.model, model.data, q), atol=1e-14
        )


def test_state_conversion_round_trip(model, rng, random_state):
    mj = MujocoPlant(model)
    q, v = random_state(model, rng)
    qpos, qvel = mj.to_mujoco(q, v)
    # MuJoCo: quaternion w first, linear velocity in the world frame
    np.testing.assert_allclose(qpos[3:7], model.base_quat_wxyz(q))
    np.testing.assert_allclose(
        qvel[0:3], model.base_rotation(q) @ v[model.layout.base_linear_velocity]
    )
    q2, v2 = mj.from_mujoco(qpos, qvel)
    np.testing.assert_allclose(q2, q, atol=1e-15)
    np.testing.assert_allclose(v2, v, atol=1e-15)


def test_accelerations_agree_with_aba(model, rng, random_state):
    worst = _worst_relative_difference(model, rng, random_state)
    print(f"\nMuJoCo vs Pinocchio ABA, {N_CASES} random states: worst relative {worst:.1e}")
    assert worst <= 1e-9, f"worst relative difference {worst:.3e}"


def test_accelerations_agree_on_pivot_plant(pivot_model, rng, random_state):
    worst = _worst_relative_difference(pivot_model, rng, random_state, n=30)
    assert worst <= 1e-9, f"worst relative difference {worst:.3e}"


def test_set_load_mass_agrees(model, rng, random_state):
    mj, plant = MujocoPlant(model), Plant(model)
    for mass in (0.0, 0.05, 0.3):
        mj.set_load_mass(mass)
        assert model.load_mass_kg == mass and mj.load_mass_kg == mass
        assert mj.total_mass_kg() == pytest.approx(model.total_mass_kg, rel=1e-14)
        for _ in range(10):
            q, v = random_state(model, rng)
            inp = _random_input(rng)
            a_pin, a_mj = plant.acceleration(q, v, inp), mj.acceleration(q, v, inp)
            assert np.linalg.norm(a_mj - a_pin) <= 1e-9 * np.linalg.norm(a_pin)
    # a model whose load was changed before building the MuJoCo plant
    model.set_load_mass(0.2)
    assert MujocoPlant(model).load_mass_kg == 0.2


def test_open_loop_tumble_agrees_with_plant(model):
    """2 s of tumbling with rotor inputs: Plant (RKMK4, 1 ms) vs MuJoCo (RK4, 1 ms)."""
    lay = model.layout
    q0 = model.configuration((0.0, 0.0, 1.0), (1.0, 0.0, 0.0, 0.0), (0.3, 0.8, -0.5))
    v0 = np.zeros(lay.nv)
    v0[lay.base_angular_velocity] = (1.5, -1.0, 2.0)
    v0[lay.arm_v] = (1.0, -1.0, 1.0)
    hover = np.sqrt(model.hover_rotor_speed_sq(Plant(model).rotors.thrust_coefficient_N_s2))
    inp = PlantInput(hover * np.array([1.02, 0.97, 1.0, 1.01]))

    def run(plant, dt):
        q, v = q0.copy(), v0.copy()
        for _ in range(round(2.0 / dt)):
            q, v = plant.step(q, v, inp, dt)
        return q, v

    def distance(a, b):
        return np.linalg.norm(pin.difference(model.model, a[0], b[0])) + np.linalg.norm(a[1] - b[1])

    pin_run, mj_run = run(Plant(model), 1e-3), run(MujocoPlant(model), 1e-3)
    reference = run(Plant(model), 5e-4)
    integration_error = distance(pin_run, reference) * 16.0 / 15.0  # Richardson, order 4
    engines = distance(pin_run, mj_run)
    rate = np.linalg.norm(pin_run[1][lay.base_angular_velocity])
    message = (
        f"after 2 s (base rate {rate:.1f} rad/s): |Plant - MujocoPlant| = {engines:.2e}, "
        f"Plant integration error at 1 ms ≈ {integration_error:.2e}"
    )
    print("\n" + message)
    assert engines <= integration_error, message
    assert rate > 1.0, "the case should tumble"


def test_unknown_frame_is_refused(model):
    mj = MujocoPlant(model)
    inp = PlantInput(np.zeros(4), external_forces=(ExternalForce((1.0, 0, 0), frame="gripper"),))
    with pytest.raises(ModelError, match="gripper"):
        mj.acceleration(model.configuration(), np.zeros(model.layout.nv), inp)


def test_callback_is_removed_after_use(model):
    mj = MujocoPlant(model)
    assert mujoco.get_mjcb_control() is None
    mj.step(model.configuration(), np.zeros(model.layout.nv), PlantInput(np.zeros(4)), 1e-3)
    assert mujoco.get_mjcb_control() is None


def test_missing_mujoco_says_how_to_install(monkeypatch):
    monkeypatch.setitem(sys.modules, "mujoco", None)
    with pytest.raises(QuadmanipError, match=r'pip install "quadmanip\[mujoco\]"'):
        import_mujoco()


def test_the_exported_mjcf_is_the_flying_vehicle_for_plain_mujoco(model, tmp_path):
    """Plain MuJoCo reads the URDF as a fixed-base arm (3 DoF); the plant's MJCF export is
    the flying vehicle: free root joint + 3 hinges, the current load, gravity, and a free
    fall of 0.3 s that drops the base by g t² / 2 and keeps the arm hanging still."""
    plain = mujoco.MjModel.from_xml_string(model.urdf_xml)
    assert (plain.nq, plain.nv) == (3, 3)  # what the newcomer met: no free joint
    plant = MujocoPlant(model)
    plant.set_load_mass(0.2)
    path = tmp_path / "quadmanip.xml"
    plant.write_mjcf(path)
    m = mujoco.MjModel.from_xml_path(str(path))
    assert (m.nq, m.nv) == (model.layout.nq, model.layout.nv) == (10, 9)
    assert m.joint("root").type == mujoco.mjtJoint.mjJNT_FREE
    assert float(np.sum(m.body_mass)) == pytest.approx(model.total_mass_kg)
    assert m.body("load").mass[0] == pytest.approx(0.2)
    np.testing.assert_allclose(m.opt.gravity, [0.0, 0.0, -model.gravity_m_s2])
    d = mujoco.MjData(m)
    m.opt.timestep = 1e-3
    for _ in range(300):
        mujoco.mj_step(m, d)
    t = 300 * 1e-3
    assert d.qpos[2] == pytest.approx(-0.5 * model.gravity_m_s2 * t**2, rel=1e-6)
    np.testing.assert_allclose(d.qpos[7:], 0.0, atol=1e-12)


# ------------------------------------------------------------------ the ground in MuJoCo
def _ground_pair(model):
    from quadmanip.scenario import Ground

    ground = Ground()
    return MujocoPlant(model, ground=ground), Plant(model, ground=ground)


def test_the_ground_carries_the_same_weight_in_mujoco(model):
    """Resting on the feet with the rotors off: both engines' grounds carry the whole weight
    (to 1e-6 N); MuJoCo's soft constraint sinks by another depth (0.44 mm against the
    spring-damper's mg / 4k = 0.65 mm), which is what the two contact models allow."""
    mj, pl = _ground_pair(model)
    q = model.configuration((0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    v = np.zeros(model.layout.nv)
    inp = PlantInput(np.zeros(4))
    qa, va, qb, vb = q.copy(), v.copy(), q.copy(), v.copy()
    for _ in range(1500):
        qa, va = mj.step(qa, va, inp, 0.001)
        qb, vb = pl.step(qb, vb, inp, 0.001)
    weight = model.total_mass_kg * model.gravity_m_s2
    mj.acceleration(qa, va, inp)
    np.testing.assert_allclose(mj.ground_force_world_N(), (0.0, 0.0, weight), atol=1e-6)
    np.testing.assert_allclose(pl.contact.state(qb, vb).total_force_world_N,
                               (0.0, 0.0, weight), atol=1e-6)
    assert mj.ground_height_m == pl.contact.height_m
    assert 0.0 < -qa[2] < 1e-3 and 0.0 < -qb[2] < 1e-3  # both sink below a millimetre


def test_a_slow_landing_agrees_with_mujoco(model):
    """From 2 cm with 90 % of the hover thrust the vehicle lands at 0.2 m/s: the heights
    agree to 1.5 mm through the touchdown (the two contact transients differ by about a
    millimetre) and to 0.05 mm at rest, where both grounds carry the remaining 10 %."""
    mj, pl = _ground_pair(model)
    weight = model.total_mass_kg * model.gravity_m_s2
    speed = np.sqrt(0.9 * weight / (4.0 * pl.rotors.thrust_coefficient_N_s2))
    inp = PlantInput(np.full(4, speed))
    q = model.configuration((0.0, 0.0, 0.02), (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    v = np.zeros(model.layout.nv)
    qa, va, qb, vb = q.copy(), v.copy(), q.copy(), v.copy()
    worst, fastest = 0.0, 0.0
    for _ in range(1500):
        qa, va = mj.step(qa, va, inp, 0.001)
        qb, vb = pl.step(qb, vb, inp, 0.001)
        worst = max(worst, abs(qa[2] - qb[2]))
        fastest = max(fastest, -vb[2])
    assert 0.15 < fastest < 0.25
    assert worst < 1.5e-3, worst
    assert abs(qa[2] - qb[2]) < 5e-5
    mj.acceleration(qa, va, inp)
    assert mj.ground_force_world_N()[2] == pytest.approx(0.1 * weight, abs=1e-5)
    assert pl.contact.state(qb, vb).total_force_world_N[2] == pytest.approx(0.1 * weight,
                                                                             abs=1e-5)
