"""Wall time per vehicle of a 20 s HoverPD flight (``tests/test_outside_controller.py``): the
engine's compiled plant step at N = 1 (``simulate(loop=...)``), the same loop with its plant
stepped from Python (``Plant.step``, a plant of yours) and at N = 64
(``simulate_batch(loops=[...])``, one ``PerVehicle`` group), and the vectorised PD of
``tests/test_batch_controller.py`` (``simulate_batch(controller=VectorPD())``) at N = 1 and
N = 64.

Run: ``python tests/benchmarks/bench_outside_controller.py [--repeat N] [--duration S]``
(it imports the two controllers from ``tests``). Each case flies once
first (the process loads the kernels), then ``N`` times (default 3); the table gives the best
``SimulationResult.wall_time_s`` per vehicle (a batch's wall time over its N vehicles).
Figures only, no assertions.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

import quadmanip as qm
from quadmanip.closed_loop import ClosedLoop

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # the tests' controllers
from test_batch_controller import VectorPD  # noqa: E402
from test_outside_controller import HoverPD  # noqa: E402


class _PythonStepped(qm.Plant):
    """Pinocchio's plant under another type: stepped from Python (Plant.step)."""


def _loop(scenario, plant_type=qm.Plant):
    model = qm.QuadManipModel.from_params()
    model.set_load_mass(scenario.load_mass_true_kg)
    return ClosedLoop(plant_type(model), HoverPD())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--duration", type=float, default=20.0)
    args = parser.parse_args()
    base = qm.Scenario(name="bench_outside", duration_s=args.duration, estimate_load=False)
    rng = np.random.default_rng(1)
    scenarios = [base.replace(initial=qm.scenario.InitialState(position_world_m=tuple(
        float(x) for x in np.array([0.0, 0.0, 1.0]) + 0.1 * rng.normal(size=3))))
        for _ in range(64)]
    cases = {
        "engine, HoverPD on Plant.step, N = 1":
            lambda s: qm.simulate(s[0], loop=_loop(s[0], _PythonStepped)).wall_time_s,
        "engine, PerVehicle(HoverPD), N = 1":
            lambda s: qm.simulate(s[0], loop=_loop(s[0])).wall_time_s,
        "engine, PerVehicle(HoverPD), N = 64":
            lambda s: qm.simulate_batch(s, loops=[_loop(x) for x in s])[0].wall_time_s,
        "engine, VectorPD, N = 1":
            lambda s: qm.simulate_batch(s[:1], controller=VectorPD())[0].wall_time_s,
        "engine, VectorPD, N = 64":
            lambda s: qm.simulate_batch(s, controller=VectorPD())[0].wall_time_s,
    }
    short = [sc.replace(duration_s=0.1) for sc in scenarios]
    print(f"HoverPD, {args.duration:g} s flights: best wall time per vehicle of {args.repeat}")
    for name, run in cases.items():
        run(short)  # the kernels loaded
        best = min(run(scenarios) for _ in range(args.repeat))
        print(f"  {name:40s} {best:8.3f} s")


if __name__ == "__main__":
    main()
