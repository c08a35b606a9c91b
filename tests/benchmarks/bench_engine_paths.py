"""Real-time factor of ``paper_noise`` and of ``paper`` with the semi-implicit Euler integrator,
the controller objects in a loop (``build_closed_loop``: called from Python on the engine)
and the compiled laws side by side, in one process.

Run: ``python tests/benchmarks/bench_engine_paths.py [--repeat N]``. Each case first flies
once on both paths (the process loads the kernels), then ``N`` more times (default 2) on each,
alternating; the table gives the best and the worst of those later runs as simulated time over
wall time (``SimulationResult.wall_time_s``), and the largest difference of the two paths'
trajectories (``q``, relative to max(1, |q|)). Figures only, no assertions.
"""

from __future__ import annotations

import argparse

import numpy as np

import quadmanip as qm


def _cases():
    return {
        "paper_noise": qm.load_scenario("paper_noise"),
        "paper, semi_implicit_euler": qm.load_scenario("paper").replace(
            integrator="semi_implicit_euler"),
        "paper (RKMK4, for scale)": qm.load_scenario("paper"),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=2, help="timed runs per path and case")
    args = parser.parse_args()
    print(f"quadmanip kernels: {qm.kernels.ACTIVE}")
    print(f"{'scenario':30s} {'controller objects':>22s} {'compiled':>18s}  max |Δq| (rel.)")
    for name, sc in _cases().items():
        runs = {"loop": [], "engine": []}
        last = {}
        for i in range(args.repeat + 1):
            for path in ("loop", "engine"):
                loop = qm.build_closed_loop(sc) if path == "loop" else None
                result = qm.simulate(sc, loop=loop)
                last[path] = result
                if i > 0:  # the first run of each path loads the kernels
                    runs[path].append(sc.duration_s / result.wall_time_s)
        a, b = last["loop"].q, last["engine"].q
        diff = float(np.max(np.abs(a - b) / np.maximum(1.0, np.abs(a))))
        cell = {p: f"{min(r):5.1f}–{max(r):5.1f}× real time" for p, r in runs.items()}
        print(f"{name:30s} {cell['loop']:>22s} {cell['engine']:>18s}  {diff:.2g}", flush=True)


if __name__ == "__main__":
    main()
