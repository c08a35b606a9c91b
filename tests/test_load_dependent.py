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


def test_quantities_equal_those_of_a_model_carrying_the_load(model, rng, random_state):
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
            vehicle.arm_gravity_torque(q, m), ref.arm_gravity_torque(q), atol=1e-15
        )
        minv = pin.computeMinverse(ref.model, ref.data, q)
        minv = np.triu(minv) + np.triu(minv, 1).T
        m_eff = np.linalg.inv(minv[model.layout.arm_v, model.layout.arm_v])
        np.testing.assert_allclose(vehicle.effective_arm_inertia(q, m), m_eff, rtol=1e-12)
        assert vehicle.total_mass_kg(m) == ref.total_mass_kg


def test_every_quantity_is_affine_in_the_load_mass(model, rng, random_state):
    """The exact per-estimate values and the affine form X(0) + m (X(1) − X(0)) agree: the
    load's spatial inertia is proportional to its mass (a sphere of fixed radius)."""
    vehicle = LoadDependentModel(model)
    for _ in range(10):
        q, _ = random_state(model, rng)
        m = float(rng.uniform(0.0, 0.3))
        arm = q[model.layout.arm_q]
        np.testing.assert_allclose(
            vehicle.first_moment_affine(arm, m), vehicle.first_moment(arm, m), atol=1e-15
        )
        np.testing.assert_allclose(
            vehicle.arm_gravity_torque_affine(q, m), vehicle.arm_gravity_torque(q, m), atol=1e-14
        )
        exact = vehicle.effective_arm_inertia(q, m)
        np.testing.assert_allclose(
            vehicle.effective_arm_inertia_affine(q, m), exact, atol=1e-10 * np.abs(exact).max()
        )
        np.testing.assert_allclose(
            vehicle.mass_matrix_affine(q, m), vehicle.mass_matrix(q, m), atol=1e-15
        )
    # Vectorised over estimates: one row per load.
    loads = np.array([0.0, 0.05, 0.11, 0.2])
    rows = vehicle.first_moment_affine(arm, loads)
    assert rows.shape == (4, 3)
    for row, m in zip(rows, loads, strict=True):
        np.testing.assert_allclose(row, vehicle.first_moment(arm, m), atol=1e-15)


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
