"""Real-time factor of controller variants on the 40 s ``paper`` scenario, the controller objects
in a loop against the compiled laws, side by side in one process.

Each variant flies the scenario (1 kHz, recorded every step) as the variant's controller
objects in a loop (``qm.simulate(sc, loop=qm.build_closed_loop(sc))``: called from Python on
the engine) and on the compiled laws (``qm.simulate(sc)``), each a process's second run on
its path: a 2 s flight of the same scenario on each path first loads the kernels. The
real-time factor is simulated time over wall time. The machine may be shared: compare the
figures of one run (the load average is printed before and after).

    python tests/benchmarks/bench_variants.py [VARIANT ...]
    (default: dynamic_coupling geometric fault_aware)
"""

from __future__ import annotations

import os
import sys
import time

import quadmanip as qm
from quadmanip import kernels

DEFAULT = ("dynamic_coupling", "geometric", "fault_aware")


def _rtf(scenario, per_component: bool) -> float:
    loop = qm.build_closed_loop(scenario) if per_component else None
    start = time.perf_counter()
    result = qm.simulate(scenario, loop=loop)
    wall = time.perf_counter() - start
    assert result.diagnostic is None, result.diagnostic
    return scenario.duration_s / wall


def main(variants) -> None:
    print(f"kernels: {kernels.ACTIVE}; load average before: {os.getloadavg()}")
    print(f"{'variant':<20} {'objects RTF':>18} {'compiled RTF':>11} {'speed-up':>9}")
    for name in variants:
        sc = qm.load_scenario("paper").replace(controller=name)
        warm = sc.replace(duration_s=2.0, arm_targets=(), disturbances=(), estimate_load=False)
        _rtf(warm, True)
        _rtf(warm, False)
        loop_rtf = _rtf(sc, True)
        engine_rtf = _rtf(sc, False)
        print(f"{name:<20} {loop_rtf:>18.2f} {engine_rtf:>11.1f} {engine_rtf / loop_rtf:>8.1f}x")
    print(f"load average after: {os.getloadavg()}")


if __name__ == "__main__":
    main(sys.argv[1:] or DEFAULT)
