"""Cost of the argument checks of ``Plant.step`` [µs]: the step vs the bare integrator.

Run: ``python tests/benchmarks/bench_plant_checks.py [--rounds N]``. Prints figures only.
Both are timed interleaved in CPU time of this thread (``time.thread_time``, best of N rounds
of 500 steps), so other processes on a shared machine barely change the figures.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import pinocchio as pin

from quadmanip import Plant, PlantInput, QuadManipModel


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=40, help="rounds of 500 steps")
    args = parser.parse_args()
    model = QuadManipModel.from_params()
    lay = model.layout
    q = model.configuration((0.0, 0.0, 1.0), (1.0, 0.0, 0.0, 0.0), (0.3, 0.8, -0.5))
    v = np.zeros(lay.nv)
    v[lay.base_angular_velocity] = (0.3, -0.2, 0.1)
    v[lay.arm_v] = (0.5, -0.5, 0.5)
    dt = 1e-3
    print(f"µs per step (dt = 1 ms, CPU time, best of {args.rounds} rounds of 500 steps):")
    print(f"{'integrator':<22}{'Plant.step':>12}{'bare':>10}{'checks':>10}")
    for integrator in ("rkmk4", "semi_implicit_euler"):
        plant = Plant(model, integrator=integrator)
        hover = np.sqrt(model.hover_rotor_speed_sq(plant.rotors.thrust_coefficient_N_s2))
        speed = hover * np.array([1.01, 0.99, 1.0, 1.0])
        arm = model.arm_gravity_torque(q)
        held = PlantInput(speed, arm)

        def full(plant=plant, speed=speed, arm=arm):
            return plant.step(q, v, PlantInput(speed, arm), dt)

        def bare(plant=plant, integrator=integrator, held=held):
            tau, momentum = plant._held_force(held)
            if integrator == "rkmk4":
                return plant._rkmk4(q, v, held, dt, tau, momentum)
            v_next = v + dt * plant._accel(q, v, tau, momentum, held)
            return pin.integrate(model.model, q, dt * v_next), v_next

        best = {"full": np.inf, "bare": np.inf}
        for _ in range(args.rounds):
            for name, func in (("full", full), ("bare", bare)):
                start = time.thread_time()
                for _ in range(500):
                    func()
                best[name] = min(best[name], (time.thread_time() - start) / 500 * 1e6)
        print(
            f"{integrator:<22}{best['full']:>12.1f}{best['bare']:>10.1f}"
            f"{best['full'] - best['bare']:>10.1f}"
        )


if __name__ == "__main__":
    main()
