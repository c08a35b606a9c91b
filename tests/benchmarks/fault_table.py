"""Fault and stress table: the paper scenario and each built-in fault scenario, in full.

Each scenario runs its whole duration (40 s; the fault scenarios 50 s, the gust 53 s) on the
Pinocchio plant with the paper gains; the runner stops a run at divergence (tilt above
``max_tilt_deg``, distance above ``max_distance_m``, body rate above ``max_body_rate_rad_s``,
non-finite state). Prints a Markdown table: survived by the survival rule
(:mod:`quadmanip.survival`: no stop, and recovered over the last 5 s) or the criterion that
failed, peak position error after the scenario's own event [m], max tilt [deg] and max
|yaw - yaw_d| [deg] over the run, final load estimate [kg] (the estimator's value before its
clip where it has one, ``load_mass_estimate_unclipped_kg``: an estimate held on the clip is not
shown as the truth), fraction of steps with a saturated rotor; then the verdicts of the runs
that did not survive.

Run: ``python tests/benchmarks/fault_table.py [--workers 2]``.
"""

from __future__ import annotations

import argparse
import math
import time
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from quadmanip.scenario import TIME_TOLERANCE_S, Scenario, load_scenario
from quadmanip.simulation import simulate
from quadmanip.survival import survival

SCENARIOS = (
    "paper",
    "paper_rotor_fault",
    "paper_rotor_loss",
    "paper_load_drop",
    "paper_load_grasp",
    "paper_push_2N",
    "paper_gust",
    "paper_noise",
)
SETTLE_S = 15.0
"""Start of the error window when a scenario adds no dated event (paper, noise) [s]."""


def event_time_s(scenario: Scenario, paper: Scenario) -> float:
    """First time [s] at which ``scenario`` departs from the paper timeline (its fault), or
    :data:`SETTLE_S` when it adds no dated event."""
    times = [f.time_s for f in scenario.rotor_faults]
    times += [c.time_s for c in scenario.load_mass_changes]
    times += [d.start_s for d in scenario.disturbances if d not in paper.disturbances]
    return min(times) if times else SETTLE_S


def run_row(name: str) -> dict:
    """Simulate built-in scenario ``name`` and summarise it."""
    scenario, paper = load_scenario(name), load_scenario("paper")
    result = simulate(scenario)
    t_event = event_time_s(scenario, paper)
    after = result.t_s >= t_event - TIME_TOLERANCE_S
    err = np.linalg.norm(result.position_error_m(), axis=1)[after]
    metrics = result.metrics()
    diag = result.diagnostic
    verdict = survival(result)
    return {
        "scenario": name,
        "event_s": t_event,
        "survived": verdict.survived,
        "failed": verdict.failed,
        "detail": verdict.detail,
        "peak_error_m": float(err.max()) if err.size else math.nan,
        "max_tilt_deg": float(result.tilt_deg().max()),
        "max_abs_yaw_deg": float(metrics["max_abs_yaw_deg"]),
        "load_estimate_kg": float(
            metrics["load_mass_estimate_kg"]
            if metrics["load_mass_estimate_unclipped_kg"] is None
            else metrics["load_mass_estimate_unclipped_kg"]
        ),
        "saturation": float(metrics["rotor_saturation_fraction"]),
        "diverged_at_s": None if diag is None else diag.time_s,
        "wall_s": result.wall_time_s,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--workers", type=int, default=2, help="processes (default 2)")
    args = parser.parse_args()
    start = time.perf_counter()
    with ProcessPoolExecutor(max_workers=args.workers) as pool:
        rows = list(pool.map(run_row, SCENARIOS))
    wall = time.perf_counter() - start
    print(
        "| scenario | survived | peak position error after the event [m] | max tilt [deg] "
        "| max abs yaw [deg] | load estimate [kg] | rotor saturation fraction |"
    )
    print("|---|---|---|---|---|---|---|")
    for r in rows:
        survived = "yes" if r["survived"] else f"**no**, {r['failed']}"
        if r["diverged_at_s"] is not None:
            survived += f" at {r['diverged_at_s']:.3f} s"
        print(
            f"| {r['scenario']} | {survived} | {r['peak_error_m']:.3f} (from {r['event_s']:g} s) "
            f"| {r['max_tilt_deg']:.1f} | {r['max_abs_yaw_deg']:.1f} "
            f"| {r['load_estimate_kg']:.4f} | {r['saturation']:.3f} |"
        )
    print()
    for r in rows:
        if not r["survived"]:
            print(f"- {r['scenario']}: {r['detail']}")
    print(f"\n{len(rows)} runs in {wall:.0f} s wall with {args.workers} worker(s)")


if __name__ == "__main__":
    main()
