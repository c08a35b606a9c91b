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

import numpy as np
import pinocchio as pin

import quadmanip as qm
from quadmanip.batch.loop import simulate_batch
from quadmanip.scenario import InitialState


def scenarios(n: int, steps: int, seed: int = 0) -> list[qm.Scenario]:
    rng = np.random.default_rng(seed)
    base = qm.load_scenario("paper").replace(
        duration_s=steps * 1e-3,
        record_every=10,
        arm_targets=(),
        disturbances=(),
        estimate_load=False,
        load_mass_estimate_initial_kg=0.11,
        pd_world_m=(0.0, 0.0, 1.0),
        max_tilt_deg=180.0,
    )
    out = []
    for _ in range(n):
        q = rng.normal(size=4)
        q[0] = abs(q[0]) + 2.0  # within ~40° of level: every vehicle keeps flying
        q /= np.linalg.norm(q)
        rate = tuple(0.3 * rng.normal(size=3))
        out.append(
            base.replace(
                initial=InitialState(
                    position_world_m=(0.0, 0.0, 1.0),
                    quat_wxyz=tuple(q),
                    angular_velocity_body_rad_s=rate,
                )
            )
        )
    return out


def aba_floor(n: int, steps: int, threads: int) -> float:
    """State-steps per second of four abaInParallel calls per step on n states."""
    model = qm.QuadManipModel.from_params()
    pool = pin.ModelPool(model.model, threads)
    q = np.tile(model.configuration((0.0, 0.0, 1.0)), (n, 1)).T.copy()
    v = np.zeros((model.layout.nv, n))
    tau = np.zeros((model.layout.nv, n))
    start = time.perf_counter()
    for _ in range(steps * 4):
        pin.abaInParallel(threads, pool, q, v, tau)
    return n * steps / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--threads", type=int, default=1)
    args = parser.parse_args()
    sizes = (1, 16, 256) if args.quick else (1, 16, 256, 1024)
    steps = 100 if args.quick else 300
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
