"""Load-dependent quantities as pure functions of (q, m̂): exact per estimate, affine in m̂,
equal to a model that carries that load, reentrant across threads, no model changed."""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pinocchio as pin

from quadmanip.load_dependent import LoadDependentModel


def _loaded(model, mass_kg):
    other = model.copy()
    other.set_load_mass(mass_kg)
    return other


def _gravity_torque_rnea(model, q):
    """Arm torques that hold the arm at ``q`` with the base at rest: RNEA with zero velocity and
    acceleration (Pinocchio's inverse dynamics, not its gravity-only routine)."""
    nv = model.layout.nv
    data = model.model.createData()
    return pin.rnea(model.model, data, q, np.zeros(nv), np.zeros(nv))[model.layout.arm_v]


def _arm_acceleration_per_torque(model, q, tau_arm):
    """Arm joint accelerations caused by the arm torques ``tau_arm`` alone (base free, at rest,
    base unactuated): forward dynamics (ABA) with and without the torques, differenced so that
    gravity drops out."""
    nv = model.layout.nv
    data = model.model.createData()
    tau = np.zeros(nv)
    tau[model.layout.arm_v] = tau_arm
    v = np.zeros(nv)
    a = pin.aba(model.model, data, q, v, tau) - pin.aba(model.model, data, q, v, np.zeros(nv))
    return a[model.layout.arm_v]


def _crba(model, q):
    m = pin.crba(model.model, model.model.createData(), q)
    return np.triu(m) + np.triu(m, 1).T


def test_quantities_equal_those_of_a_model_carrying_the_load(model, rng, random_state):
    """Each quantity at the estimate m equals the physics of a model whose load IS m: the
    gravity torque is what RNEA needs to hold the arm at rest, and M_eff maps the joint
    accelerations that ABA gives for arm torques on the free base back to those torques."""
    vehicle = LoadDependentModel(model)
    for _ in range(10):
        q, _ = random_state(model, rng)
        m = float(rng.uniform(0.0, 0.3))
        ref = _loaded(model, m)
        arm = q[model.layout.arm_q]
        np.testing.assert_allclose(
            vehicle.first_moment(arm, m), ref.arm_first_moment(arm), atol=1e-15
        )
        np.testing.assert_allclose(
            vehicle.arm_gravity_torque(q, m), _gravity_torque_rnea(ref, q), atol=1e-12
        )
        m_eff = vehicle.effective_arm_inertia(q, m)
        for _ in range(3):
            tau = rng.normal(size=3) * 0.1
            accel = _arm_acceleration_per_torque(ref, q, tau)
            np.testing.assert_allclose(m_eff @ accel, tau, atol=1e-10 * np.abs(tau).max())
        # the free base takes part of the push: the arm feels less than its CRBA block
        assert np.all(np.linalg.eigvalsh(m_eff) > 0)
        m_block = _crba(ref, q)[model.layout.arm_v, model.layout.arm_v]
        assert np.all(np.linalg.eigvalsh(m_block - m_eff) > -1e-12)
        assert vehicle.total_mass_kg(m) == ref.total_mass_kg


def test_every_quantity_is_affine_in_the_load_mass(model, rng, random_state):
    """With the load actually set in the model, Pinocchio's first moment, RNEA gravity torque
    and CRBA mass matrix are affine in its mass (the load's spatial inertia is proportional to
    it): X(m) = X(0) + m (X(1) − X(0)) at several masses and configurations; the two frozen
    models the engine combines that way (``_affine``, loads 0 and 1 kg) are those X(0), X(1),
    and the per-estimate values equal the loaded model's."""
    vehicle = LoadDependentModel(model)
    empty, unit = _loaded(model, 0.0), _loaded(model, 1.0)
    frozen0, frozen1 = vehicle._affine
    for _ in range(6):
        q, _ = random_state(model, rng)
        arm = q[model.layout.arm_q]
        x0 = (empty.arm_first_moment(arm), _gravity_torque_rnea(empty, q), _crba(empty, q))
        x1 = (unit.arm_first_moment(arm), _gravity_torque_rnea(unit, q), _crba(unit, q))
        np.testing.assert_allclose(
            pin.crba(frozen1.model, frozen1.data, q) - pin.crba(frozen0.model, frozen0.data, q),
            pin.crba(unit.model, unit.data, q) - pin.crba(empty.model, empty.data, q),
            atol=1e-14,
        )
        for m in (0.0, 0.05, 0.11, 0.2, 0.3):
            ref = _loaded(model, m)
            exact = (ref.arm_first_moment(arm), _gravity_torque_rnea(ref, q), _crba(ref, q))
            for a, b, e in zip(x0, x1, exact, strict=True):
                np.testing.assert_allclose(a + m * (b - a), e, atol=1e-12 * max(np.abs(e).max(), 1))
            np.testing.assert_allclose(vehicle.mass_matrix(q, m), exact[2], atol=1e-14)
            np.testing.assert_allclose(vehicle.first_moment(arm, m), exact[0], atol=1e-15)


def test_no_model_is_changed_and_threads_agree(model, rng, random_state):
    inertias = [model.model.inertias[j].copy() for j in range(model.model.njoints)]
    vehicle = LoadDependentModel(model)
    states = [random_state(model, rng)[0] for _ in range(40)]
    loads = rng.uniform(0.0, 0.2, 40)

    def work(i):
        q, m = states[i], float(loads[i])
        return vehicle.effective_arm_inertia(q, m), vehicle.first_moment(q[model.layout.arm_q], m)

    serial = [work(i) for i in range(40)]
    with ThreadPoolExecutor(max_workers=4) as pool:
        parallel = list(pool.map(work, range(40)))
    for (a, b), (c, d) in zip(serial, parallel, strict=True):
        np.testing.assert_array_equal(a, c)
        np.testing.assert_array_equal(b, d)
    for j, inertia in enumerate(inertias):
        assert model.model.inertias[j] == inertia
