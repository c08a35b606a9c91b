"""The environments' tasks: what an episode is, how it is drawn, what is rewarded.

A :class:`Task` turns a numpy generator into an episode's
:class:`~quadmanip.scenario.Scenario`: a base scenario (a built-in name, a TOML path or a
:class:`~quadmanip.scenario.Scenario`; its faults, gusts, noise and ground fly as they are)
shortened to the episode and set to the task's shape, then the task's random draws, written in
the sweep's form (a dotted scenario path to a distribution table, the distributions of
:data:`quadmanip.sweep.distributions.DISTRIBUTIONS`, README "Studies"), then the draws a user
adds or removes (``randomize=``). The load is known to the built-in controller (its initial
estimate is the true load) and the estimator is off: an episode is short, and its task starts
in flight. The loads drawn stay within the range the paper's gains are certified for
(0-0.11 kg: ``quadmanip check-gains``); gains certified for more take more. They are drawn
on a 10 g grid: the vehicles of a vector environment that carry one load share one
``pin.abaInParallel`` call (a continuous draw, e.g. ``uniform``, flies too, each vehicle
then with its own ABA calls).

Every task starts near the set point ``(0, 0, 1)`` m (world), ends its episode at the scenario's
stop rule (:func:`quadmanip.stopping.stop_cause`: tilt, distance to the reference, body rate,
crash, non-finite state: ``terminated``) or at its duration (``truncated``), and rewards, per
control period, ``exp(-½ (‖e‖ / σ)²)`` ∈ (0, 1] of a position error ``e`` [m] (:meth:`reward`).
An episode shorter than its base scenario drops the events that would come after its end (a
force still on at the end ends with it).
"""

from __future__ import annotations

import copy
import math
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..scenario import Scenario, load_scenario
from ..sweep.distributions import _check_distribution, _draw
from ..sweep.errors import SweepError
from ..sweep.paths import _parse_path, _plain, _set_path

__all__ = ["Task", "TASKS", "EnvError", "BASE_SIGMA_M"]


BASE_SIGMA_M = 0.5
"""The reward's length scale [m] of the base's position error (every task's;
:meth:`Task.reward`)."""


class EnvError(ValueError):
    """A value given to an environment is not one it accepts (the message names it)."""


_LOAD_GRID_KG = [round(0.01 * i, 2) for i in range(12)]  # 0, 0.01, ..., 0.11 kg

_COMMON_DRAWS: dict[str, dict[str, Any]] = {
    "load_mass_true_kg": {"distribution": "choice", "values": _LOAD_GRID_KG},
    "initial.position_world_m[0]": {"distribution": "uniform", "low": -0.1, "high": 0.1},
    "initial.position_world_m[1]": {"distribution": "uniform", "low": -0.1, "high": 0.1},
    "initial.position_world_m[2]": {"distribution": "uniform", "low": 0.9, "high": 1.1},
    "initial.quat_wxyz": {"distribution": "uniform_quaternion", "min_tilt_deg": 0.0,
                          "max_tilt_deg": 10.0, "max_yaw_deg": 10.0},
    "initial.angular_velocity_body_rad_s": {"distribution": "uniform_ball", "radius": 0.2},
}


@dataclass(frozen=True)
class Task:
    """One environment's task.

    Attributes:
        name: Its name (the registered id is ``quadmanip/<Name>-v0``).
        description: One line.
        shape: Scenario keys (the TOML schema, README "Every key of a scenario file") set on
            the base scenario before the draws: arm targets, load changes, limits.
        draws: Dotted scenario path → distribution table (the sweep's form), drawn in this
            order from the episode's generator.
        reach: True if the task rewards the end effector's distance to a target point [m]
            (world), drawn per episode from arm angles uniform within ``reach_angles_rad``
            at the set point, level: always reachable.
        sigma_m: The reward's length scale σ [m].
    """

    name: str
    description: str
    shape: Mapping[str, Any] = field(default_factory=dict)
    draws: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)
    reach: bool = False
    sigma_m: float = BASE_SIGMA_M
    reach_angles_rad: tuple[tuple[float, float], ...] = ((-math.pi, math.pi), (0.3, 1.6),
                                                          (-1.2, 1.2))

    @property
    def env_id(self) -> str:
        """The registered Gymnasium id."""
        return f"quadmanip/{self.name}-v0"

    def check_draws(self, randomize: Mapping[str, Any] | None) -> dict[str, dict[str, Any]]:
        """The task's draws with ``randomize`` merged in (a path mapped to ``None`` removes
        a draw), each table checked; raises :class:`EnvError` on a bad one."""
        draws = {k: dict(v) for k, v in self.draws.items()}
        if randomize is not None:
            if not isinstance(randomize, Mapping):
                raise EnvError(f"randomize must be a mapping of scenario path -> distribution "
                               f"table (or None to remove a draw); got {randomize!r}")
            for path, dist in randomize.items():
                if dist is None:
                    draws.pop(path, None)
                else:
                    draws[path] = dist
        checked = {}
        for path, dist in draws.items():
            try:
                _parse_path(path)
                checked[path] = _check_distribution(path, dist)
            except SweepError as exc:
                raise EnvError(f"randomize: {exc}") from None
        return checked

    def episode(self, base: Scenario, draws: Mapping[str, Mapping[str, Any]],
                rng: np.random.Generator, duration_s: float, record_every: int):
        """The episode's scenario and its end-effector target [m] (world; None unless
        :attr:`reach`), drawn from ``rng``."""
        data = base.to_dict()
        data.update(copy.deepcopy(dict(self.shape)))
        data.update(duration_s=float(duration_s), record_every=int(record_every),
                    estimate_load=False, pd_world_m=[0.0, 0.0, 1.0], waypoints=[])
        data["initial"] = dict(data["initial"], position_world_m=[0.0, 0.0, 1.0],
                               quat_wxyz=[1.0, 0.0, 0.0, 0.0],
                               linear_velocity_world_m_s=[0.0, 0.0, 0.0],
                               angular_velocity_body_rad_s=[0.0, 0.0, 0.0])
        data["noise"] = dict(data["noise"], seed=int(rng.integers(2**31)))
        for path, dist in draws.items():
            try:
                _set_path(data, _parse_path(path), _plain(_draw(dist, rng)), "randomize")
            except SweepError as exc:
                raise EnvError(f"randomize: {exc}") from None
        data["load_mass_estimate_initial_kg"] = data["load_mass_true_kg"]
        _drop_events_after(data, float(duration_s))
        target = None
        if self.reach:
            target = [float(rng.uniform(lo, hi)) for lo, hi in self.reach_angles_rad]
        try:
            scenario = Scenario.from_dict(data, where=f"the {self.name} episode")
        except ValueError as exc:
            raise EnvError(f"the {self.name} episode's scenario is not valid: {exc}") from None
        return scenario, target

    def reward(self, error_m: np.ndarray, sigma_m: float | None = None) -> np.ndarray:
        """``exp(-½ (‖e‖ / σ)²)`` per row of ``error_m`` (N, 3) [m]: 1 on target, e^-½ at σ
        (default :attr:`sigma_m`)."""
        sigma = self.sigma_m if sigma_m is None else sigma_m
        dist_sq = np.einsum("ij,ij->i", error_m, error_m)
        return np.exp(-0.5 * dist_sq / (sigma * sigma))


_PAPER_ARM_TARGETS = [
    {"time_s": 1.0, "angles_deg": [0.0, 45.0, 45.0]},
    {"time_s": 4.0, "angles_deg": [90.0, 90.0, 0.0]},
    {"time_s": 7.0, "angles_deg": [270.0, 90.0, 0.0]},
]
_LIMITS = {"max_tilt_deg": 60.0, "max_distance_m": 1.0, "arm_targets": [],
           "load_mass_changes": []}
"""Every task's shape: its stop limits; the arm's moves and the load's changes are the task's
own (the base scenario's pushes, gusts and rotor faults fly, those before the episode's end)."""

TASKS: dict[str, Task] = {
    task.name: task
    for task in (
        Task("Hover", "Hold the set point (0, 0, 1) m with the arm hanging, from a perturbed "
             "start", shape=dict(_LIMITS), draws=dict(_COMMON_DRAWS)),
        Task("ArmSwing", "Hold the set point while the arm makes the paper's three moves "
             "(at 1, 4 and 7 s: θ2 = θ3 = 45°; θ1 = θ2 = 90°; θ1 = 270°)",
             shape=dict(_LIMITS, arm_targets=_PAPER_ARM_TARGETS), draws=dict(_COMMON_DRAWS)),
        Task("LoadDrop", "Hold the set point when the load is released at a random time "
             "(2-4 s); the built-in controller keeps its estimate of the load",
             shape=dict(_LIMITS, load_mass_changes=[{"time_s": 3.0, "mass_kg": 0.0}]),
             draws=dict(_COMMON_DRAWS, **{
                 "load_mass_true_kg": {"distribution": "choice",
                                       "values": _LOAD_GRID_KG[6:]},
                 "load_mass_changes[0].time_s": {"distribution": "uniform", "low": 2.0,
                                                 "high": 4.0}})),
        Task("Reach", "Bring the end effector to a target point (drawn reachable), while "
             "the base holds the set point", shape=dict(_LIMITS), draws=dict(_COMMON_DRAWS),
             reach=True, sigma_m=0.1),
    )
}
"""The registered tasks by name."""


_EVENT_TIMES = {"arm_targets": "time_s", "load_mass_changes": "time_s", "waypoints": "time_s",
                "rotor_faults": "time_s", "disturbances": "start_s"}


def _drop_events_after(data: dict, duration_s: float) -> None:
    """Drop the scenario's events at or after ``duration_s`` [s] (an episode shorter than its
    base scenario ends before them); a force that would last past the end ends with it."""
    for key, time_key in _EVENT_TIMES.items():
        entries = data.get(key)
        if entries:
            data[key] = [e for e in entries if float(e.get(time_key, 0.0)) < duration_s]
    for force in data.get("disturbances") or ():
        force["duration_s"] = min(float(force["duration_s"]), duration_s - float(force["start_s"]))


def base_scenario(scenario) -> Scenario:
    """A base scenario from a built-in name, a TOML path or a :class:`Scenario`
    (:func:`~quadmanip.scenario.load_scenario`)."""
    if isinstance(scenario, Scenario):
        return scenario
    if isinstance(scenario, (str, os.PathLike)):
        try:
            return load_scenario(scenario)
        except (ValueError, OSError) as exc:
            raise EnvError(f"scenario {scenario!r}: {exc}") from None
    raise EnvError(f"scenario must be a built-in name, a TOML path or a Scenario; got "
                   f"{scenario!r}")
