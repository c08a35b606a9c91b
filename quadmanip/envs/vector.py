"""The native vector environment: N vehicles on one engine session (:class:`QuadManipVectorEnv`).

One :meth:`~QuadManipVectorEnv.step` is one control period of all N vehicles at once: the
engine's compiled step over N (:class:`~quadmanip.engine.Session`), not N environments in a
loop. Autoreset is Gymnasium's ``NEXT_STEP`` mode: the step after a sub-environment's episode
ended ignores its action and returns its next episode's first observation (reward 0, neither
terminated nor truncated); meanwhile the other vehicles fly on, each on its own clock. Row
``n`` flies exactly the episodes of a :class:`~quadmanip.envs.single.QuadManipEnv` reset with
seed ``seed + n`` and given the same actions (``tests/test_envs.py``).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from .single import check_action, make_fleet
from .tasks import EnvError

__all__ = ["QuadManipVectorEnv"]


class QuadManipVectorEnv(VectorEnv):
    """``num_envs`` aerial manipulators of one task; the other arguments are those of
    :class:`~quadmanip.envs.single.QuadManipEnv`, plus ``n_threads`` (threads of
    ``pin.abaInParallel``) and ``record`` (record each vehicle every control period: off by
    default, the logs of many long episodes are large).

    ``reset(seed=s)`` seeds sub-environment ``i`` with ``s + i`` (a list gives one seed each);
    each then draws its next episodes from its own generator. ``infos`` holds
    ``stop_cause`` (with the mask ``_stop_cause``) for the sub-environments the stop rule
    ended this step.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 30,
                "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(self, num_envs: int = 1, task="Hover", *, action_level: str = "residual",
                 control_period_s: float = 0.01, duration_s: float = 10.0, scenario="paper",
                 randomize=None, params=None, config=None, render_mode: str | None = None,
                 n_threads: int = 1, record: bool = False):
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise EnvError(f"render_mode must be None or one of "
                           f"{self.metadata['render_modes']}; got {render_mode!r}")
        self.fleet = make_fleet(task, num_envs, action_level=action_level,
                                control_period_s=control_period_s, duration_s=duration_s,
                                scenario=scenario, randomize=randomize, params=params,
                                config=config, record=record, n_threads=n_threads)
        self.num_envs = self.fleet.n
        self.render_mode = render_mode
        self.single_observation_space = gym.spaces.Box(-np.inf, np.inf, (self.fleet.obs_size,),
                                                       np.float64)
        self.single_action_space = gym.spaces.Box(-1.0, 1.0, (7,), np.float32)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self._rngs: list[np.random.Generator] | None = None
        self._autoreset = np.zeros(self.num_envs, dtype=bool)

    def reset(self, *, seed: int | list[int | None] | None = None,
              options: dict[str, Any] | None = None):
        if options:
            raise EnvError(f"reset takes no options; got {options!r}")
        if seed is None or isinstance(seed, (int, np.integer)) and not isinstance(seed, bool):
            seeds = [None if seed is None else int(seed) + i for i in range(self.num_envs)]
        elif isinstance(seed, (list, tuple, np.ndarray)):
            seeds = list(seed)
            if len(seeds) != self.num_envs:
                raise EnvError(f"reset(seed=...) takes one seed per sub-environment "
                               f"({self.num_envs}); got {len(seeds)}")
        else:
            raise EnvError(f"reset(seed=...) takes a whole number >= 0, one per "
                           f"sub-environment in a list, or None; got {seed!r}")
        for s in seeds:
            if s is not None and (isinstance(s, bool) or not isinstance(s, (int, np.integer))
                                  or s < 0):
                raise EnvError(f"reset(seed=...): a seed must be a whole number >= 0 or None; "
                               f"got {s!r}")
        if seed is not None:
            self._np_random, self._np_random_seed = seeding.np_random(seeds[0])
        self._rngs = [seeding.np_random(s)[0] for s in seeds]
        obs = self.fleet.reset(self._rngs)
        self._autoreset[:] = False
        return obs, {}

    def step(self, actions):
        if self._rngs is None:
            raise EnvError("call reset() before step()")
        actions = check_action(actions, (self.num_envs, 7))
        fleet = self.fleet
        # NEXT_STEP: the rows whose episode ended at the last step start their next one
        # after this period's physics (reward 0, neither terminated nor truncated)
        reset_rows = np.flatnonzero(self._autoreset)
        obs, reward, terminated, truncated = fleet.step(
            actions, reset_rows, [self._rngs[row] for row in reset_rows])
        infos: dict[str, Any] = {}
        if terminated.any():
            causes = np.full(self.num_envs, None, dtype=object)
            for row in np.flatnonzero(terminated):
                causes[row] = fleet.session.vehicles[row].diagnostic.cause
            infos["stop_cause"], infos["_stop_cause"] = causes, terminated.copy()
        self._autoreset = terminated | truncated
        return obs, reward, terminated, truncated, infos

    def render(self):
        """The first sub-environment's image (``render_mode="rgb_array"``)."""
        if self.render_mode is None:
            gym.logger.warn("render() was called with render_mode None: nothing to draw")
            return None
        if self._rngs is None:
            raise EnvError("call reset() before render()")
        return self.fleet.render_frame(0)

    def close_extras(self, **kwargs):
        self.fleet.close()
