"""Gymnasium environments of the aerial manipulator on the engine (optional extra ``learning``).

* :class:`QuadManipEnv`: one vehicle (:class:`gymnasium.Env`);
* :class:`QuadManipVectorEnv`: N vehicles on one engine session, one compiled step over all
  of them per physics step (:class:`gymnasium.vector.VectorEnv`, autoreset ``NEXT_STEP``).

Registered ids (importing :mod:`quadmanip.envs` registers them; ``gym.make`` also takes
``"quadmanip.envs:quadmanip/Hover-v0"``, which imports it first): ``quadmanip/Hover-v0``,
``quadmanip/ArmSwing-v0``, ``quadmanip/LoadDrop-v0``, ``quadmanip/Reach-v0``
(:data:`~.tasks.TASKS`)::

    import gymnasium as gym
    import quadmanip.envs  # noqa: F401  (registers the ids)

    env = gym.make("quadmanip/LoadDrop-v0", action_level="residual")
    envs = gym.make_vec("quadmanip/LoadDrop-v0", num_envs=256,
                        vectorization_mode="vector_entry_point")

The observation (:data:`~.fleet.OBSERVATION`), the action levels
(:data:`~.fleet.ACTION_LEVELS`), the rewards and episode ends (:mod:`.tasks`) are documented
where they are defined and in the README ("Learning to fly").
"""

from __future__ import annotations

from .fleet import ACTION_LEVELS, OBSERVATION
from .single import QuadManipEnv
from .tasks import TASKS, EnvError, Task
from .vector import QuadManipVectorEnv

__all__ = ["ACTION_LEVELS", "OBSERVATION", "TASKS", "EnvError", "QuadManipEnv",
           "QuadManipVectorEnv", "Task", "register_envs"]


def register_envs() -> None:
    """Register the tasks' ids with Gymnasium (once; again does nothing)."""
    import gymnasium as gym

    for task in TASKS.values():
        if task.env_id in gym.registry:
            continue
        gym.register(id=task.env_id, entry_point="quadmanip.envs:QuadManipEnv",
                     vector_entry_point="quadmanip.envs:QuadManipVectorEnv",
                     kwargs={"task": task.name})


register_envs()
