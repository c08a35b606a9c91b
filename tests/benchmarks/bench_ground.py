"""What the ground and the air cost: a hover at 1 m (nothing touches) with the ground on and
off, with and without aerodynamics, with the compiled laws and with the controller objects in
a loop (called from Python on the engine); and a vehicle resting on the ground (every step
evaluates the contact).

Run: ``python tests/benchmarks/bench_ground.py``. Prints µs per step (best of 3, runs
alternated so that the machine's load hits them alike) and the ratios.
"""

from __future__ import annotations

import time

import quadmanip as qm
from quadmanip.scenario import Aerodynamics, Ground, InitialState


def _hover(ground: bool, aero: bool, duration_s: float = 5.0) -> qm.Scenario:
    return qm.Scenario(
        name="hover", duration_s=duration_s, estimate_load=False,
        load_mass_estimate_initial_kg=0.11, initial=InitialState(position_world_m=(0, 0, 1.0)),
        ground=Ground(enabled=ground),
        aero=Aerodynamics.literature() if aero else Aerodynamics(),
    )


def _us_per_step(scenario, component: bool) -> float:
    loop = qm.build_closed_loop(scenario) if component else None
    t0 = time.perf_counter()
    qm.simulate(scenario, loop=loop)
    return (time.perf_counter() - t0) / scenario.n_steps * 1e6


def main(rounds: int = 5) -> None:
    qm.simulate(_hover(True, True, 0.01))  # load the kernels
    cases = {"neither": (False, False), "ground": (True, False), "air": (False, True),
             "both": (True, True)}
    for component in (False, True):
        path = "controller objects in a loop" if component else "compiled laws"
        best = dict.fromkeys(cases, float("inf"))
        for _ in range(rounds):  # alternated: the machine's load hits every case alike
            for name, (ground, air) in cases.items():
                best[name] = min(best[name], _us_per_step(_hover(ground, air), component))
        base = best["neither"]
        print(f"{path}: hover at 1 m, nothing touches: {base:.1f} µs/step without ground or air; "
              + "; ".join(f"{k} on {best[k]:.1f} ({best[k] / base - 1:+.1%})"
                          for k in ("ground", "air", "both")))
    rest = qm.Scenario(name="rest", duration_s=2.0, estimate_load=False,
                       pd_world_m=(0.0, 0.0, -0.02))
    resting = min(_us_per_step(rest, False) for _ in range(3))
    print(f"engine: resting on the ground (the contact at every stage): {resting:.0f} µs/step, "
          f"{1e3 / resting:.2f}x real time")


if __name__ == "__main__":
    main()
