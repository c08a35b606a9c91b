"""The single environment: one vehicle, one episode at a time (:class:`QuadManipEnv`)."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from .fleet import Fleet
from .tasks import TASKS, EnvError, Task, base_scenario

__all__ = ["QuadManipEnv", "check_action", "make_fleet"]


def make_fleet(task, n: int, *, action_level: str, control_period_s: float, duration_s: float,
               scenario, randomize, params, config, record: bool, n_threads: int = 1) -> Fleet:
    """The :class:`~.fleet.Fleet` of an environment's arguments (checked: bad values raise
    :class:`~.tasks.EnvError` naming them)."""
    from ..params import VehicleParams
    from ..simulation import ControllerConfig

    if isinstance(task, str) and task in TASKS:
        task = TASKS[task]
    elif not isinstance(task, Task):
        raise EnvError(f"task must be one of {sorted(TASKS)} or a Task; got {task!r}")
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise EnvError(f"num_envs must be a whole number >= 1; got {n!r}")
    base = base_scenario(scenario)
    if base.plant != "free_flyer":
        raise EnvError(f"scenario {base.name!r}: the environments fly the free-flying "
                       f"vehicle; got plant {base.plant!r}")
    draws = task.check_draws(randomize)
    return Fleet(task, int(n), action_level=action_level, control_period_s=control_period_s,
                 duration_s=duration_s, base=base, draws=draws,
                 params=VehicleParams() if params is None else params,
                 config=ControllerConfig() if config is None else config, record=record,
                 n_threads=n_threads)


def check_action(action: Any, shape: tuple[int, ...]) -> np.ndarray:
    """``action`` as a float64 array of ``shape`` with finite entries, else
    :class:`~.tasks.EnvError` naming it (entries beyond ``[-1, 1]`` are clipped later)."""
    try:
        arr = np.asarray(action, dtype=np.float64)
    except (TypeError, ValueError):
        raise EnvError(f"the action must be an array of shape {shape} of numbers in [-1, 1]; "
                       f"got {action!r}") from None
    if arr.shape != shape:
        raise EnvError(f"the action must have shape {shape}; got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise EnvError(f"the action must be finite (entries in [-1, 1]); got {arr.tolist()}")
    return arr


class QuadManipEnv(gym.Env):
    """One aerial manipulator on the engine (Gymnasium's :class:`gymnasium.Env`).

    Args:
        task: A name of :data:`~quadmanip.envs.tasks.TASKS` (``Hover``, ``ArmSwing``,
            ``LoadDrop``, ``Reach``) or a :class:`~quadmanip.envs.tasks.Task`.
        action_level: ``residual`` (default), ``wrench`` or ``rotor_speeds``
            (:data:`~quadmanip.envs.fleet.ACTION_LEVELS`).
        control_period_s: Time an action is held [s] (default 0.01: ten physics steps of
            the scenario's 1 ms).
        duration_s: An episode's length [s] (default 10; its end is ``truncated``).
        scenario: The base scenario (built-in name, TOML path or Scenario; default
            ``"paper"``): its world, faults, gusts and noise fly in every episode.
        randomize: Draws to add, replace (scenario path → distribution table, the sweep's
            form) or remove (path → None) in the task's own (:class:`~.tasks.Task`).
        params, config: Vehicle parameters and the built-in controller's gains (defaults: the
            paper's).
        render_mode: ``None`` or ``"rgb_array"``
            (:class:`~quadmanip.visualization.snapshot.SnapshotRenderer`).

    The observation is :data:`~quadmanip.envs.fleet.OBSERVATION` (float64); the action seven
    floats in ``[-1, 1]`` (clipped to it). ``terminated``: the scenario's stop rule stopped
    the vehicle (``info["stop_cause"]`` says why); ``truncated``: the episode reached
    ``duration_s``. After an episode ends, :meth:`episode_result` is its recorded
    :class:`~quadmanip.results.SimulationResult` (every control period) and
    :meth:`write_episode_html` writes it as the Meshcat animation page.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 30}

    def __init__(self, task="Hover", *, action_level: str = "residual",
                 control_period_s: float = 0.01, duration_s: float = 10.0, scenario="paper",
                 randomize=None, params=None, config=None, render_mode: str | None = None):
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise EnvError(f"render_mode must be None or one of "
                           f"{self.metadata['render_modes']}; got {render_mode!r}")
        self.fleet = make_fleet(task, 1, action_level=action_level,
                                control_period_s=control_period_s, duration_s=duration_s,
                                scenario=scenario, randomize=randomize, params=params,
                                config=config, record=True)
        self.task = self.fleet.task
        self.render_mode = render_mode
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (self.fleet.obs_size,),
                                                np.float64)
        self.action_space = gym.spaces.Box(-1.0, 1.0, (7,), np.float32)
        self._done = True
        self._result = None
        self._obs = None

    @property
    def scenario(self):
        """The current episode's :class:`~quadmanip.scenario.Scenario` (as drawn)."""
        return self.fleet.scenarios[0]

    @property
    def target_world_m(self) -> np.ndarray | None:
        """The end effector's target [m] (world) of a ``Reach`` episode, else None."""
        return self.fleet.targets[0].copy() if self.task.reach else None

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if options:
            raise EnvError(f"reset takes no options; got {options!r}")
        obs = self.fleet.reset([self.np_random])[0]
        self._done = False
        self._obs = obs
        return obs.copy(), self._info()

    def step(self, action):
        if self._done:
            raise EnvError("the episode has ended (or none was started): call reset() first")
        action = check_action(action, (7,))
        obs, reward, terminated, truncated = self.fleet.step(action[None, :])
        self._obs = obs[0]
        info = self._info()
        if terminated[0] or truncated[0]:
            self._done = True
            self._result = self.fleet.episode_result(0)
            if terminated[0]:
                info["stop_cause"] = self._result.diagnostic.cause
        return obs[0].copy(), float(reward[0]), bool(terminated[0]), bool(truncated[0]), info

    def _info(self) -> dict[str, Any]:
        return {"time_s": float(self.fleet.periods[0] * self.fleet.steps_per_period
                                * self.scenario.dt_s),
                "load_mass_true_kg": float(self.fleet.session.data.true[0, 0])}

    def episode_result(self):
        """The :class:`~quadmanip.results.SimulationResult` of the last episode that ended."""
        if self._result is None:
            raise EnvError("no episode has ended yet: step one to its end first")
        return self._result

    def write_episode_html(self, path, **kwargs):
        """Write the last ended episode as the Meshcat animation page (``animation.html``,
        :func:`quadmanip.visualization.meshcat_viewer.write_animation_html`); returns its
        path."""
        from ..visualization.meshcat_viewer import write_animation_html

        result = self.episode_result()
        return write_animation_html(path, self.fleet.model, result.t_s, result.q,
                                    title=kwargs.pop("title", self.task.env_id), **kwargs)

    def render(self):
        if self.render_mode is None:
            gym.logger.warn("render() was called with render_mode None: nothing to draw "
                            "(make the environment with render_mode='rgb_array')")
            return None
        if self._obs is None:
            raise EnvError("call reset() before render()")
        return self.fleet.render_frame(0, t_s=self._info()["time_s"])

    def close(self):
        self.fleet.close()
