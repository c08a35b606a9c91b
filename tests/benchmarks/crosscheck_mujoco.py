"""Closed-loop cross-check: the paper scenario flown on Pinocchio's plant and on MuJoCo's.

The same controllers (same gains, same 1 ms step) drive ``Plant`` (ABA, RKMK4) and
``MujocoPlant`` (MuJoCo's dynamics, RK4). Prints the worst differences over the run —
position [m], attitude (geodesic angle between the base quaternions) [rad], arm angles [rad]
— their time, and the wall-time ratio MuJoCo / Pinocchio measured side by side.

Run: ``python tests/benchmarks/crosscheck_mujoco.py [--duration 40]``.
"""

from __future__ import annotations

import argparse

import numpy as np

from quadmanip.mujoco_plant import MujocoPlant
from quadmanip.results import SimulationResult
from quadmanip.scenario import Scenario, load_scenario
from quadmanip.simulation import simulate


def truncated_paper(duration_s: float) -> Scenario:
    """The paper scenario cut at ``duration_s`` [s] (events after it removed)."""
    sc = load_scenario("paper")
    if duration_s >= sc.duration_s:
        return sc
    return sc.replace(
        name=f"paper_first_{duration_s:g}s",
        duration_s=duration_s,
        arm_targets=tuple(a for a in sc.arm_targets if a.time_s <= duration_s),
        disturbances=tuple(d for d in sc.disturbances if d.end_s <= duration_s),
    )


def geodesic_angle_rad(qa_wxyz: np.ndarray, qb_wxyz: np.ndarray) -> np.ndarray:
    """Angle [rad] of the rotation between two (N, 4) unit quaternion series (sign-free)."""
    dot = np.abs(np.sum(qa_wxyz * qb_wxyz, axis=1))
    cross = np.linalg.norm(
        qa_wxyz[:, :1] * qb_wxyz[:, 1:]
        - qb_wxyz[:, :1] * qa_wxyz[:, 1:]
        - np.cross(qa_wxyz[:, 1:], qb_wxyz[:, 1:]),
        axis=1,
    )
    return 2.0 * np.arctan2(cross, dot)


def differences(a: SimulationResult, b: SimulationResult) -> dict[str, tuple[float, float]]:
    """Worst difference and its time [s] for position [m], attitude [rad], arm [rad]."""
    if a.n_samples != b.n_samples or not np.array_equal(a.t_s, b.t_s):
        raise ValueError("the two runs do not have the same sample times")
    series = {
        "position_m": np.linalg.norm(a.position_world_m() - b.position_world_m(), axis=1),
        "attitude_rad": geodesic_angle_rad(a.quat_wxyz(), b.quat_wxyz()),
        "arm_rad": np.max(np.abs(a.arm_angles_rad() - b.arm_angles_rad()), axis=1),
    }
    return {k: (float(x.max()), float(a.t_s[int(x.argmax())])) for k, x in series.items()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=40.0, help="simulated time [s]")
    args = parser.parse_args()
    scenario = truncated_paper(args.duration)
    pin_run = simulate(scenario)
    mj_run = simulate(scenario, plant_factory=lambda model, integrator: MujocoPlant(model))
    for run, name in ((pin_run, "Pinocchio"), (mj_run, "MuJoCo")):
        status = "diverged: " + run.diagnostic.cause if run.diagnostic else "completed"
        print(f"{name:>9}: {run.final_t_s:g} s simulated in {run.wall_time_s:.1f} s ({status})")
    diff = differences(pin_run, mj_run)
    print(f"\nscenario {scenario.name!r}, {scenario.duration_s:g} s, dt = {scenario.dt_s:g} s")
    print("| quantity | worst difference | at t [s] | flight scale |")
    print("|---|---|---|---|")
    extent = float(np.max(np.linalg.norm(pin_run.position_world_m(), axis=1)))
    tilt = float(np.radians(np.max(pin_run.tilt_deg())))
    arm = float(np.max(np.abs(pin_run.arm_angles_rad())))
    scale = {"position_m": extent, "attitude_rad": tilt, "arm_rad": arm}
    for key, (worst, when) in diff.items():
        print(f"| {key} | {worst:.3e} | {when:.3f} | {scale[key]:.3g} |")
    print(f"\nwall-time ratio MuJoCo / Pinocchio: {mj_run.wall_time_s / pin_run.wall_time_s:.2f}")


if __name__ == "__main__":
    main()
