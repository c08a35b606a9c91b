"""Cost of one plant step [µs]: Plant (rkmk4, semi_implicit_euler) and MujocoPlant (RK4).

Run: ``python tests/benchmarks/bench_plant.py [--steps N]``. Prints figures only (no assertions).
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from quadmanip import Plant, PlantInput, QuadManipModel
from quadmanip.mujoco_plant import MujocoPlant


def time_steps(plant, q, v, inp: PlantInput, dt_s: float, steps: int, repeats: int = 5) -> float:
    """Median over ``repeats`` of the mean wall time of one ``plant.step`` [µs]."""
    samples = []
    for _ in range(repeats):
        qi, vi = q.copy(), v.copy()
        start = time.perf_counter()
        for _ in range(steps):
            qi, vi = plant.step(qi, vi, inp, dt_s)
        samples.append((time.perf_counter() - start) / steps * 1e6)
    return float(np.median(samples))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=2000, help="steps per timing sample")
    args = parser.parse_args()

    model = QuadManipModel.from_params()
    lay = model.layout
    q = model.configuration((0.0, 0.0, 1.0), (1.0, 0.0, 0.0, 0.0), (0.3, 0.8, -0.5))
    v = np.zeros(lay.nv)
    v[lay.base_angular_velocity] = (0.3, -0.2, 0.1)
    v[lay.arm_v] = (0.5, -0.5, 0.5)
    hover = np.sqrt(model.hover_rotor_speed_sq(Plant(model).rotors.thrust_coefficient_N_s2))
    inp = PlantInput(hover * np.array([1.01, 0.99, 1.0, 1.0]), model.arm_gravity_torque(q))
    dt_s = 1e-3

    plants = {
        "Plant rkmk4": Plant(model, integrator="rkmk4"),
        "Plant semi_implicit_euler": Plant(model, integrator="semi_implicit_euler"),
        "MujocoPlant RK4": MujocoPlant(model),
    }
    results = {name: time_steps(p, q, v, inp, dt_s, args.steps) for name, p in plants.items()}
    raw = _raw_mj_step_us(plants["MujocoPlant RK4"], q, v, dt_s, args.steps)
    base = results["Plant rkmk4"]
    print(f"µs per step (dt = 1 ms, {args.steps} steps, median of 5):")
    print(f"{'plant':<28}{'µs/step':>10}{'× rkmk4':>10}{'real-time ×':>14}")
    for name, us in results.items():
        print(f"{name:<28}{us:>10.1f}{us / base:>10.2f}{dt_s / (us * 1e-6):>14.0f}")

    print(f"(bare mujoco.mj_step RK4, no inputs, no conversions: {raw:.1f} µs/step)")


def _raw_mj_step_us(plant: MujocoPlant, q, v, dt_s: float, steps: int) -> float:
    """Mean cost of ``mujoco.mj_step`` alone on the same model [µs]: the floor of MujocoPlant."""
    import mujoco

    m, d = plant.mj_model, plant.mj_data
    d.qpos[:], d.qvel[:] = plant.to_mujoco(q, v)
    d.qfrc_applied[:] = 0.0
    m.opt.timestep = dt_s
    start = time.perf_counter()
    for _ in range(steps):
        mujoco.mj_step(m, d)
    return (time.perf_counter() - start) / steps * 1e6


if __name__ == "__main__":
    main()
