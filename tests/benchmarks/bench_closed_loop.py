"""Microseconds per closed-loop step of the paper's controller objects in a loop you build
(``ClosedLoop``, flown on the engine: the controller called from Python, mixer and RKMK4 plant
compiled), and its parts called alone.

Run: ``python tests/benchmarks/bench_closed_loop.py``. Prints medians of repeated timings.
"""

from __future__ import annotations

import statistics
import time

import numpy as np

import quadmanip as qm
from quadmanip import Plant, PlantInput, QuadManipModel
from quadmanip.closed_loop import ClosedLoop
from quadmanip.control import ArmServo, FlightController, FlightReference, PaperController
from quadmanip.estimation import ThrustAverageEstimator

DT = 1e-3


def _per_call_us(fn, calls: int = 2000, repeats: int = 5) -> float:
    fn()
    samples = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(calls):
            fn()
        samples.append((time.perf_counter() - t0) / calls * 1e6)
    return statistics.median(samples)


def main() -> None:
    model = QuadManipModel.from_params()
    model.set_load_mass(0.110)
    plant = Plant(model)
    flight = FlightController(model)
    servo = ArmServo(model)
    estimator = ThrustAverageEstimator((6.0, 10.0), 10.0, flight.mass_without_load_kg, 9.81)
    loop = ClosedLoop(plant, PaperController(flight, servo), estimator)
    q = model.configuration(arm_angles_rad=(0.3, 0.8, 0.4))
    v = np.zeros(model.layout.nv)
    ref = qm.interfaces.Reference(np.array([0.0, 0.0, 1.0]), 0.0, np.array([0.3, 0.8, 0.4]))

    # Whole steps along a real trajectory (a hover with the arm held out), 2000 steps a run.
    scenario = qm.Scenario(name="bench_loop", duration_s=2.0, estimate_load=False,
                           load_mass_estimate_initial_kg=0.110,  # known: an arm held out
                           disturbances=(), arm_targets=(),
                           initial=qm.scenario.InitialState(position_world_m=(0.0, 0.0, 1.0),
                                                            arm_angles_rad=(0.3, 0.8, 0.4)))
    qm.simulate(scenario.replace(duration_s=0.01), loop=loop)  # the kernels loaded
    samples = []
    for _ in range(5):
        result = qm.simulate(scenario, loop=loop)
        assert result.diagnostic is None, result.diagnostic
        samples.append(result.wall_time_s / scenario.n_steps * 1e6)
    step_us = statistics.median(samples)

    fstate = flight.initial_state(0.11)
    fref = FlightReference(np.array([0.0, 0.0, 1.0]), 0.0)
    sstate = servo.initial_state(q)
    cmd, _ = flight.compute_from_measurement(fstate, flight.measure(q, v), fref, DT)
    mixer = qm.Mixer(plant.rotors)
    mix = mixer.allocate(np.array([cmd.thrust_N, *cmd.torque_body_Nm]))
    inp = PlantInput(mix.speed_rad_s, np.zeros(3))
    parts = {
        "flight controller": lambda: flight.compute_from_measurement(
            fstate, flight.measure(q, v), fref, DT),
        "arm servo": lambda: servo.compute(sstate, q, v, ref.arm_targets_rad, DT),
        "mixer": lambda: mixer.allocate(np.array([cmd.thrust_N, *cmd.torque_body_Nm])),
        "plant step (rkmk4)": lambda: plant.step(q, v, inp, DT),
    }
    print(
        f"closed-loop step (plant rkmk4 included): {step_us:7.1f} us "
        f"({1e3 / step_us:.1f}x real time at 1 kHz)"
    )
    for name, fn in parts.items():
        print(f"  {name:<37}: {_per_call_us(fn):7.1f} us")


if __name__ == "__main__":
    main()
