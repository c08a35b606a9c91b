"""Does every "survives" hold on trajectories run 20 s longer?

Runs each (scenario, variant) that survived by :func:`quadmanip.survival.survival` again with
its ``duration_s`` extended by ``--extra-s`` (default 20 s) and judges it again on the longer
run. The pairs come from a ``compare.csv`` (``--compare FILE``, its rows with
``survived = true``) and/or from the built-in fault scenarios flown by the paper's
controller (default). Prints one line per pair and the count of those that no longer survive.

Run: ``python tests/benchmarks/survives_longer.py [--compare DIR/compare.csv] [--workers 2]``.
"""

from __future__ import annotations

import argparse
import csv
from concurrent.futures import ProcessPoolExecutor

from quadmanip.scenario import load_scenario
from quadmanip.simulation import simulate
from quadmanip.survival import survival

FAULT_TABLE = ("paper", "paper_rotor_fault", "paper_rotor_loss", "paper_load_drop",
               "paper_load_grasp", "paper_push_2N", "paper_gust", "paper_noise")


def _judge(args):
    name, variant, extra_s = args
    sc = load_scenario(name)
    sc = sc.replace(controller=variant, duration_s=sc.duration_s + extra_s, record_every=10)
    verdict = survival(simulate(sc))
    return name, variant, sc.duration_s, verdict


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--compare", help="a compare.csv whose survivors are judged again")
    parser.add_argument("--extra-s", type=float, default=20.0)
    parser.add_argument("--workers", type=int, default=1)
    args = parser.parse_args()
    pairs = []
    if args.compare:
        with open(args.compare, newline="", encoding="utf-8") as f:
            pairs += [(r["scenario"], r["variant"]) for r in csv.DictReader(f)
                      if r["survived"].lower() == "true"]
    else:
        for name in FAULT_TABLE:
            sc = load_scenario(name)
            if survival(simulate(sc.replace(record_every=10))).survived:
                pairs.append((name, sc.controller))
    jobs = [(n, v, args.extra_s) for n, v in pairs]
    if args.workers > 1:
        with ProcessPoolExecutor(args.workers) as pool:
            out = list(pool.map(_judge, jobs))
    else:
        out = [_judge(j) for j in jobs]
    lost = 0
    for name, variant, duration, verdict in out:
        lost += not verdict.survived
        print(f"{name} / {variant} to {duration:g} s: "
              f"{'survives' if verdict.survived else 'NO LONGER SURVIVES: ' + verdict.detail}")
    print(f"{len(out)} survivors judged again {args.extra_s:g} s longer: {lost} no longer survive")


if __name__ == "__main__":
    main()
