"""Closed-loop cross-check: the same controllers fly Pinocchio's plant and MuJoCo's.

The first 20 s of the paper scenario (take-off, load estimate and switch at 10 s, the arm
move at 15 s) with the paper gains, 1 ms steps: ``Plant`` (ABA, RKMK4) against
``MujocoPlant`` (MuJoCo's dynamics, its RK4 on the free joint). Both integrators are 4th
order at 1 ms, the controllers are smooth away from their saturation corners, so the two
trajectories must agree to round-off and integration error (~1e-10), far below the flight's
scale (1 m climb, 45° arm moves). The open-loop 2 s tumble is in test_mujoco_engine.py.
"""

from __future__ import annotations

import numpy as np
import pytest

from quadmanip.mujoco_plant import MujocoPlant
from quadmanip.scenario import load_scenario
from quadmanip.simulation import simulate

WINDOW_S = 20.0


def _geodesic_angle_rad(qa_wxyz: np.ndarray, qb_wxyz: np.ndarray) -> np.ndarray:
    """Angle [rad] of ``qa⁻¹ ⊗ qb`` for (N, 4) unit quaternions, insensitive to sign."""
    dot = np.abs(np.sum(qa_wxyz * qb_wxyz, axis=1))
    vec = (
        qa_wxyz[:, :1] * qb_wxyz[:, 1:]
        - qb_wxyz[:, :1] * qa_wxyz[:, 1:]
        - np.cross(qa_wxyz[:, 1:], qb_wxyz[:, 1:])
    )
    return 2.0 * np.arctan2(np.linalg.norm(vec, axis=1), dot)


def test_geodesic_angle_of_a_known_rotation():
    angle = 0.3
    qa = np.array([[np.cos(0.2), np.sin(0.2), 0.0, 0.0]])
    qb = np.array([[np.cos(0.2 + angle / 2), np.sin(0.2 + angle / 2), 0.0, 0.0]])
    assert _geodesic_angle_rad(qa, qb)[0] == pytest.approx(angle, abs=1e-15)
    assert _geodesic_angle_rad(qa, -qb)[0] == pytest.approx(angle, abs=1e-15)


@pytest.fixture(scope="module")
def runs():
    paper = load_scenario("paper")
    scenario = paper.replace(
        name="paper_first_20s",
        duration_s=WINDOW_S,
        arm_targets=tuple(a for a in paper.arm_targets if a.time_s <= WINDOW_S),
        disturbances=(),
    )
    pin_run = simulate(scenario)
    mj_run = simulate(scenario, plant_factory=lambda model, integrator: MujocoPlant(model))
    return pin_run, mj_run


def test_the_window_flies_something(runs):
    pin_run, _ = runs
    assert pin_run.diagnostic is None
    climb = float(pin_run.position_world_m()[:, 2].max())
    arm_move = float(np.abs(pin_run.arm_angles_rad()).max())
    assert climb > 0.9, f"the vehicle should climb to about 1 m; max z = {climb:.3f} m"
    assert arm_move > np.radians(40.0), f"the arm should move 45°; max |θ| = {arm_move:.3f} rad"
    est = float(pin_run.load_mass_estimate_kg[-1])
    assert est == pytest.approx(0.110, rel=0.01), f"load estimate {est} kg"


def test_pinocchio_and_mujoco_closed_loops_agree(runs):
    pin_run, mj_run = runs
    assert mj_run.diagnostic is None and mj_run.n_samples == pin_run.n_samples
    assert np.array_equal(pin_run.t_s, mj_run.t_s)
    pos = np.linalg.norm(pin_run.position_world_m() - mj_run.position_world_m(), axis=1)
    att = _geodesic_angle_rad(pin_run.quat_wxyz(), mj_run.quat_wxyz())
    arm = np.max(np.abs(pin_run.arm_angles_rad() - mj_run.arm_angles_rad()), axis=1)
    thrust = np.abs(pin_run.thrust_applied_N - mj_run.thrust_applied_N)
    message = (
        f"first {WINDOW_S:g} s of the paper scenario, 1 ms: worst |Δp| = {pos.max():.3e} m "
        f"(t = {pin_run.t_s[pos.argmax()]:.3f} s), worst attitude angle = {att.max():.3e} rad, "
        f"worst |Δθarm| = {arm.max():.3e} rad, worst |Δu| = {thrust.max():.3e} N"
    )
    print("\n" + message)
    # Flight scale: 1 m, 0.07 rad of tilt, 0.8 rad of arm motion; both engines are 4th order.
    assert pos.max() < 1e-8, message
    assert att.max() < 1e-8, message
    assert arm.max() < 1e-8, message
    assert thrust.max() < 1e-6, message
