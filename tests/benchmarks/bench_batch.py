"""Benchmark of the batched closed loop: state-steps per second (prints figures, asserts nothing).

For N = 1, 16, 256, 1024 vehicles (the paper's hover with random attitudes and rates, load
known, full closed loop: position and attitude laws, Γ̂arm, arm servo, mixer, RKMK4 plant,
events and divergence checks on, logs every 10 steps) it prints the closed-loop state-steps
per second, the ratio to N single runs of ``quadmanip.simulate`` (measured at N = 1), and the
floor: four ``pin.abaInParallel`` calls per step on the same N states. ``--quick`` runs fewer
steps and stops at N = 256. Run:

    python tests/benchmarks/bench_batch.py [--quick] [--threads 1]
"""

from __future__ import annotations

import argparse
import time

import quadmanip as qm
from quadmanip.batch import simulate_batch
from quadmanip.bench import _aba_floor, _batch_scenarios

scenarios = _batch_scenarios
"""The benchmark's flights (random hovers, full closed loop, logs every 10 steps)."""
aba_floor = _aba_floor
"""State-steps per second of four ``pin.abaInParallel`` calls per step."""


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--threads", type=int, default=1)
    args = parser.parse_args()
    sizes = (1, 16, 256) if args.quick else (1, 16, 256, 1024)
    steps = 100 if args.quick else 300
    qm.simulate(scenarios(1, 10)[0])  # load the kernels first: not part of the timing
    start = time.perf_counter()
    qm.simulate(scenarios(1, steps)[0])
    single = steps / (time.perf_counter() - start)
    print(f"quadmanip.simulate, one flight: {single:,.0f} state-steps/s")
    print(f"{'N':>6} {'batch state-steps/s':>20} {'x N single runs':>16} {'aba floor':>14}")
    for n in sizes:
        scs = scenarios(n, steps)
        start = time.perf_counter()
        simulate_batch(scs, n_threads=args.threads)
        rate = n * steps / (time.perf_counter() - start)
        floor = aba_floor(n, steps, args.threads)
        print(f"{n:>6} {rate:>20,.0f} {rate / single:>16.1f} {floor:>14,.0f}")


if __name__ == "__main__":
    main()
