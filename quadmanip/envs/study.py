"""The learning study of the README: a linear residual on the paper's controller, trained by
Augmented Random Search (:mod:`quadmanip.learning`) on ``quadmanip/LoadDrop-v0``, compared
with the paper's controller and every hand-written variant on the same held-out episodes.

Each iteration flies its ``2 × n_directions`` perturbed policies as one batch of the vector
environment (:class:`~quadmanip.envs.QuadManipVectorEnv`). The comparison flies each
controller on the held-out seeds :data:`HELD_OUT_SEEDS` (the same drawn episodes for every
controller: the draws do not depend on it) and reports, per controller, the mean return per
control period over the episode's full length (∈ [0, 1], the task's reward; an episode the
stop rule ends early earns nothing after), the RMS distance [m] of the base from its set point
over the episodes, and how many episodes the stop rule ended.

``python -m quadmanip.envs.study --out DIR`` runs it with the README's budget and writes
``DIR/learning.json`` (figures), ``DIR/learning.png`` (the learning curve and the
comparison) and ``DIR/residual_policy.npz`` (the policy, :meth:`LinearPolicy.load`).
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .tasks import EnvError
from .vector import QuadManipVectorEnv

__all__ = ["HELD_OUT_SEEDS", "BUDGET", "StudyResult", "train_residual", "fly_policy",
           "compare_controllers", "learning_figure", "markdown_summary", "main"]

HELD_OUT_SEEDS = tuple(range(10_000, 10_032))
"""Seeds of the held-out episodes (ARS draws its training seeds below 2³¹ from its own
generator; none of these comes up in the README's run)."""

BUDGET = {"task": "LoadDrop", "duration_s": 6.0, "iterations": 120, "n_directions": 8,
          "top_directions": 4, "step_size": 0.02, "noise": 0.02, "seed": 0}
"""The README's training budget: 120 iterations of 16 episodes of 6 s (1920 episodes)."""


@dataclass
class StudyResult:
    """A training run: the :class:`~quadmanip.learning.TrainResult`, its wall time [s],
    budget (:data:`BUDGET`'s keys) and the control periods of one of its episodes."""

    train: Any
    wall_s: float
    budget: dict
    periods_per_episode: int


def _venv(task: str, n: int, duration_s: float, controller: str = "paper"):
    from ..scenario import load_scenario

    base = load_scenario("paper").replace(controller=controller)
    return QuadManipVectorEnv(n, task, duration_s=duration_s, scenario=base)


def train_residual(budget: dict | None = None, callback=None) -> StudyResult:
    """Train the linear residual (bias column on) with ``budget`` (default :data:`BUDGET`;
    missing keys from it); ``callback(iteration, result)`` as in
    :func:`quadmanip.learning.train`."""
    from ..learning import train

    b = dict(BUDGET, **(budget or {}))
    unknown = set(b) - set(BUDGET)
    if unknown:
        raise EnvError(f"unknown budget keys {sorted(unknown)}; accepted: {sorted(BUDGET)}")
    venv = _venv(b["task"], 2 * b["n_directions"], b["duration_s"])
    start = time.perf_counter()
    try:
        result = train(venv, iterations=b["iterations"], n_directions=b["n_directions"],
                       top_directions=b["top_directions"], step_size=b["step_size"],
                       noise=b["noise"], seed=b["seed"], bias=True, callback=callback)
    finally:
        venv.close()
    return StudyResult(result, time.perf_counter() - start, b, venv.fleet.periods_per_episode)


def fly_policy(policy, task: str, seeds, duration_s: float, controller: str = "paper"):
    """Fly ``policy`` (a :class:`~quadmanip.learning.LinearPolicy`, or None: no residual) on
    the episodes of ``seeds`` as one batch, each to its first end; returns per episode its
    return, its mean reward per control period of the episode's full length (an episode the
    stop rule ended early has no reward for the rest), the RMS distance [m] of the base from
    its reference while it flew, and whether the stop rule ended it."""
    seeds = list(seeds)
    venv = _venv(task, len(seeds), duration_s, controller)
    full = venv.fleet.periods_per_episode
    try:
        obs, _ = venv.reset(seed=seeds)
        n = len(seeds)
        done = np.zeros(n, dtype=bool)
        returns, periods = np.zeros(n), np.zeros(n)
        sq_error, stopped = np.zeros(n), np.zeros(n, dtype=bool)
        zero = np.zeros((n, 7))
        while not done.all():
            act = zero if policy is None else policy.act(obs)
            obs, reward, term, trunc, _ = venv.step(np.where(done[:, None], 0.0, act))
            live = ~done
            returns[live] += reward[live]
            periods[live] += 1
            sq_error[live] += np.einsum("ij,ij->i", obs[live, 0:3], obs[live, 0:3])
            stopped |= live & term
            done |= term | trunc
    finally:
        venv.close()
    return {"returns": returns, "mean_reward": returns / full,
            "rms_error_m": np.sqrt(sq_error / periods), "stopped": stopped}


def _summary(flown) -> dict[str, float]:
    return {"mean_reward": float(flown["mean_reward"].mean()),
            "rms_error_m": float(np.sqrt(np.mean(flown["rms_error_m"] ** 2))),
            "stopped": int(flown["stopped"].sum())}


def compare_controllers(policy, task: str = "LoadDrop", seeds=HELD_OUT_SEEDS,
                        duration_s: float = 6.0, variants=None) -> dict[str, dict[str, float]]:
    """The learned residual (key ``"paper + learned residual"``) and each controller variant
    (default: every one of :data:`quadmanip.controllers.VARIANTS`) without residual, on the
    same held-out episodes: :func:`fly_policy`'s figures averaged (RMS over episodes for the
    error)."""
    from ..controllers import VARIANTS

    out = {"paper + learned residual": _summary(fly_policy(policy, task, seeds, duration_s))}
    for name in VARIANTS if variants is None else variants:
        out[name] = _summary(fly_policy(None, task, seeds, duration_s, controller=name))
    return out


def learning_figure(study: StudyResult, comparison: dict, path=None):
    """The learning curve (mean return per control period of each iteration's perturbed
    policies) beside the comparison's mean reward and RMS error per controller; written to
    ``path`` (PNG, atomically) if given; returns the Figure."""
    from matplotlib.figure import Figure

    from .._files import atomic_write

    history = study.train.history
    periods = study.periods_per_episode
    fig = Figure(figsize=(11, 4), constrained_layout=True)
    ax1, ax2 = fig.subplots(1, 2, width_ratios=[1.2, 1])
    episodes = [r.episodes for r in history]
    ax1.plot(episodes, [r.mean_return / periods for r in history], label="mean of the 2N")
    ax1.plot(episodes, [r.max_return / periods for r in history], alpha=0.6, label="best of the 2N")
    ax1.axhline(comparison["paper"]["mean_reward"], color="k", ls="--",
                label="paper (held-out seeds)")
    ax1.set_xlabel("training episodes")
    ax1.set_ylabel("mean reward per control period")
    ax1.set_title(f"ARS on {study.budget['task']}: {len(history)} iterations, "
                  f"{study.wall_s:.0f} s")
    ax1.legend(loc="lower right")
    names = sorted(comparison, key=lambda k: comparison[k]["mean_reward"])
    values = [comparison[k]["mean_reward"] for k in names]
    colours = ["tab:red" if k.startswith("paper +") else "tab:gray" for k in names]
    ax2.barh(names, values, color=colours)
    for i, k in enumerate(names):
        ax2.text(values[i], i, f" {comparison[k]['rms_error_m']:.3f} m", va="center", fontsize=8)
    ax2.set_xlabel("mean reward per control period (label: RMS error)")
    ax2.set_xlim(0, 1.15 * max(values))
    ax2.set_title(f"{len(HELD_OUT_SEEDS)} held-out episodes")
    if path is not None:
        with atomic_write(Path(path), "wb") as handle:
            fig.savefig(handle, format="png", dpi=110)
    return fig


def markdown_summary(figures: dict) -> str:
    """The README's lines for the study's figures (``learning.json``): the budget and wall
    time, then one table row per controller, best first."""
    b = figures["budget"]
    rows = figures["comparison"]
    learned, paper = rows["paper + learned residual"], rows["paper"]
    hand = {k: v for k, v in rows.items() if not k.startswith("paper +")}
    best = max(hand, key=lambda k: hand[k]["mean_reward"])
    lines = [
        f"Budget: {b['iterations']} iterations × {2 * b['n_directions']} episodes of "
        f"{b['duration_s']:g} s ({figures['episodes']} episodes, {figures['env_steps']} "
        f"environment steps), top {b['top_directions']}, step {b['step_size']:g}, noise "
        f"{b['noise']:g}, seed {b['seed']}: {figures['wall_s'] / 60:.1f} min of training on "
        f"this 2-core machine. On the {len(HELD_OUT_SEEDS)} held-out episodes (seeds "
        f"{figures['held_out_seeds'][0]}-{figures['held_out_seeds'][1]}) the learned residual "
        f"raises the paper controller's mean reward from {paper['mean_reward']:.3f} to "
        f"{learned['mean_reward']:.3f} "
        f"({100 * (learned['mean_reward'] / paper['mean_reward'] - 1):+.0f} %) and changes its "
        f"RMS distance to the set point from {paper['rms_error_m']:.3f} m to "
        f"{learned['rms_error_m']:.3f} m; the best hand-written controller, `{best}`, reaches "
        f"{hand[best]['mean_reward']:.3f} ({hand[best]['rms_error_m']:.3f} m).",
        "",
        "| controller | mean reward per control period | RMS distance to the set point [m] "
        "| episodes stopped |",
        "|---|---|---|---|",
    ]
    for name in sorted(rows, key=lambda k: -rows[k]["mean_reward"]):
        r = rows[name]
        lines.append(f"| `{name}` | {r['mean_reward']:.3f} | {r['rms_error_m']:.3f} | "
                     f"{r['stopped']} |")
    lines += ["", "![ARS learning curve and the held-out comparison]"
                  "(notebooks/figures/learning.png)"]
    return "\n".join(lines)


def main(argv=None) -> int:
    """``python -m quadmanip.envs.study --out DIR [--iterations N]``."""
    from .._files import atomic_write

    parser = argparse.ArgumentParser(prog="python -m quadmanip.envs.study",
                                     description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", required=True, help="folder to write into (must exist)")
    parser.add_argument("--iterations", type=int, default=BUDGET["iterations"])
    args = parser.parse_args(argv)
    out = Path(args.out)
    if not out.is_dir():
        parser.error(f"--out {args.out!r}: no such folder")
    study = train_residual({"iterations": args.iterations})
    comparison = compare_controllers(study.train.policy, study.budget["task"],
                                     duration_s=study.budget["duration_s"])
    figures = {"budget": study.budget, "wall_s": study.wall_s,
               "episodes": study.train.history[-1].episodes,
               "env_steps": study.train.history[-1].env_steps,
               "held_out_seeds": [HELD_OUT_SEEDS[0], HELD_OUT_SEEDS[-1]],
               "comparison": comparison,
               "history": [{"iteration": r.iteration, "episodes": r.episodes,
                            "mean_return": r.mean_return, "max_return": r.max_return,
                            "wall_time_s": r.wall_time_s} for r in study.train.history]}
    study.train.policy.save(out / "residual_policy.npz")
    learning_figure(study, comparison, out / "learning.png")
    with atomic_write(out / "learning.json", "w") as handle:
        handle.write(json.dumps(figures, indent=2) + "\n")
    print(json.dumps(figures, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
