"""Gimbal bench mode: the pivot plant (spherical root joint at O) chosen from a scenario file,
where eq. (9)'s pivot form is the exact static arm torque; the paper's controller holds the
attitude on it through the arm moves."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

import quadmanip as qm
from quadmanip.load_dependent import LoadDependentModel, gamma_arm
from quadmanip.simulation import build_closed_loop

BENCH_TOML = """
base = "paper"
name = "gimbal_bench"
plant = "pivot"
pd_world_m = [0.0, 0.0, 0.0]
duration_s = 9.0
record_every = 5
estimate_load = false
load_mass_estimate_initial_kg = 0.110
disturbances = []

[[arm_targets]]
time_s = 1.0
angles_deg = [0.0, 45.0, 45.0]

[[arm_targets]]
time_s = 4.0
angles_deg = [90.0, 90.0, 0.0]
"""


@pytest.fixture(scope="module")
def bench(tmp_path_factory):
    path = tmp_path_factory.mktemp("bench") / "gimbal_bench.toml"
    path.write_text(BENCH_TOML)
    return qm.load_scenario(path)


def test_pivot_form_is_the_exact_static_torque_on_the_pivot_plant():
    """On the spherical root, the gravity torque the base must supply to stay still is
    −Γarm of the pivot form, at any attitude and arm angles."""
    model = qm.QuadManipModel.from_params(root="pivot")
    model.set_load_mass(0.11)
    vehicle = LoadDependentModel(model)
    rng = np.random.default_rng(3)
    for _ in range(5):
        quat = qm.quaternion.from_axis_angle(rng.normal(size=3), rng.uniform(0, 0.8))
        arm = rng.uniform([-3, 0.2, -1.0], [3, 2.0, 1.0])
        q = model.configuration((0.0, 0.0, 0.0), quat, arm)
        needed = pin.computeGeneralizedGravity(model.model, model.data, q)[:3]
        s = vehicle.first_moment(arm, 0.11)
        expected = -gamma_arm(s, model.total_mass_kg, 9.81, quat_wxyz=quat, form="pivot")
        np.testing.assert_allclose(needed, expected, atol=1e-10)


def test_scenario_file_selects_the_pivot_plant_and_the_matching_form(bench):
    assert bench.plant == "pivot"
    loop = build_closed_loop(bench)
    assert loop.plant.model.layout.root == "pivot"
    assert loop.controller.flight.gamma_arm_form == "pivot"


def test_paper_controller_holds_attitude_on_the_bench_through_the_arm_moves(bench):
    result = qm.simulate(bench)
    assert result.diagnostic is None
    t, tilt = result.t_s, result.tilt_deg()
    assert tilt.max() < 5.0  # the arm moves are felt, but the attitude is held
    assert tilt[t >= 1.2].max() > 0.2  # ... and they are felt (the test can fail)
    assert tilt[-1] < 1.0 and abs(result.yaw_error_deg()[-1]) < 2.0
    # the arm reached its last target
    arm = result.q[-1, result.layout.slice("arm_q")]
    np.testing.assert_allclose(arm, np.radians([90.0, 90.0, 0.0]), atol=0.05)
