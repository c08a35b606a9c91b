"""Augmented Random Search (ARS V2-t) for linear policies on a Gymnasium vector environment.

The method is Algorithm 2 (V2-t: normalised states, top-``b`` directions) of

    H. Mania, A. Guy, B. Recht, "Simple random search provides a competitive approach to
    reinforcement learning", Advances in Neural Information Processing Systems 31
    (NeurIPS 2018).

Each iteration draws ``N`` Gaussian directions ``delta_k`` of the weight matrix, flies the
policies ``theta + nu delta_k`` and ``theta - nu delta_k`` (one episode each, the ``+`` and
``-`` rollout of one direction from the same reset seed) as one batch of ``2 N``
sub-environments, keeps the ``b`` directions with the largest ``max(r+, r-)``, and steps

    theta += alpha / (b sigma_R) * sum_k (r+_k - r-_k) delta_k,

``sigma_R`` the standard deviation of the ``2 b`` returns kept. The policy acts on the
observation normalised by the running mean and standard deviation of every state visited
during training; the rollouts of one iteration use the statistics frozen at its start, and
the states they visit update the statistics after it.

The learner is generic: it needs only numpy, and of Gymnasium only the vector environment
interface (``num_envs``, ``single_observation_space`` and ``single_action_space`` as 1-D
``Box`` spaces, ``reset(seed=list)``, ``step`` and ``metadata["autoreset_mode"]``).
"""

from __future__ import annotations

import dataclasses
import math
import numbers
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

__all__ = [
    "IterationRecord",
    "LinearPolicy",
    "RolloutResult",
    "RunningStats",
    "TrainResult",
    "evaluate",
    "rollout_returns",
    "train",
]

#: A standard deviation below this is taken as a constant feature: it is normalised by 1.
STD_FLOOR = 1e-8

_SEED_HIGH = 2**31 - 1  # episode seeds drawn in [0, 2**31 - 1)


# --------------------------------------------------------------------------- validation


def _int_at_least(name: str, value: Any, low: int) -> int:
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise ValueError(f"{name} must be an integer >= {low}, got {value!r}")
    if value < low:
        raise ValueError(f"{name} must be an integer >= {low}, got {value}")
    return int(value)


def _positive_float(name: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ValueError(f"{name} must be a finite number > 0, got {value!r}")
    value = float(value)
    if not (math.isfinite(value) and value > 0.0):
        raise ValueError(f"{name} must be a finite number > 0, got {value}")
    return value


def _gymnasium() -> tuple[Any, Any]:
    """``(gymnasium.spaces.Box, gymnasium.vector.AutoresetMode)``, imported on first use."""
    try:
        from gymnasium.spaces import Box
        from gymnasium.vector import AutoresetMode
    except ImportError as exc:
        raise ImportError(
            "quadmanip.learning needs gymnasium: pip install 'quadmanip[learning]'"
        ) from exc
    return Box, AutoresetMode


def _box_1d(name: str, space: Any) -> tuple[int, np.ndarray, np.ndarray]:
    """(size, low, high) of a 1-D ``gymnasium.spaces.Box``; ValueError for anything else."""
    Box, _ = _gymnasium()
    if not isinstance(space, Box):
        raise ValueError(
            f"{name} must be a gymnasium.spaces.Box, got {type(space).__name__}: {space!r}"
        )
    if len(space.shape) != 1 or space.shape[0] < 1:
        raise ValueError(f"{name} must be a 1-D Box of size >= 1, got shape {space.shape}")
    low = np.asarray(space.low, dtype=np.float64).reshape(-1)
    high = np.asarray(space.high, dtype=np.float64).reshape(-1)
    return int(space.shape[0]), low, high


def _env_spaces(vec_env: Any) -> tuple[int, int, int, np.ndarray, np.ndarray]:
    """(num_envs, n_obs, n_act, action low, action high) of a vector environment."""
    num_envs = getattr(vec_env, "num_envs", None)
    if isinstance(num_envs, bool) or not isinstance(num_envs, numbers.Integral) or num_envs < 1:
        raise ValueError(
            f"vec_env must be a gymnasium vector environment with num_envs >= 1, "
            f"got num_envs={num_envs!r}"
        )
    n_obs, _, _ = _box_1d(
        "vec_env.single_observation_space", getattr(vec_env, "single_observation_space", None)
    )
    n_act, low, high = _box_1d(
        "vec_env.single_action_space", getattr(vec_env, "single_action_space", None)
    )
    return int(num_envs), n_obs, n_act, low, high


def _autoreset_mode(vec_env: Any) -> Any:
    _, AutoresetMode = _gymnasium()

    mode = getattr(vec_env, "metadata", {}).get("autoreset_mode", AutoresetMode.NEXT_STEP)
    try:
        return AutoresetMode(mode)
    except ValueError:
        raise ValueError(
            f"vec_env.metadata['autoreset_mode'] must be a gymnasium.vector.AutoresetMode "
            f"({', '.join(m.name for m in AutoresetMode)}), got {mode!r}"
        ) from None


def _seed_list(name: str, seeds: Any, count: int | None = None) -> list[int]:
    seeds = list(np.asarray(seeds).reshape(-1)) if not isinstance(seeds, Sequence) else list(seeds)
    out = []
    for s in seeds:
        if isinstance(s, (bool, np.bool_)) or not isinstance(s, numbers.Integral) or s < 0:
            raise ValueError(f"{name} must hold integers >= 0, got {s!r}")
        out.append(int(s))
    if count is not None and len(out) != count:
        raise ValueError(f"{name} must hold {count} seeds, got {len(out)}")
    return out


# --------------------------------------------------------------------------- statistics


class RunningStats:
    """Running mean and variance of observations (Welford, merged batch by batch).

    Parameters
    ----------
    n_obs:
        Size of one observation vector.

    The variance is the population variance (``ddof=0``) of every observation pushed so
    far. :attr:`std` is its square root, with every entry below :data:`STD_FLOOR` (a
    constant feature, or fewer than two observations) replaced by 1 so that normalising
    leaves it unscaled instead of blowing it up.
    """

    def __init__(self, n_obs: int) -> None:
        self.n_obs = _int_at_least("n_obs", n_obs, 1)
        self.count = 0
        self.mean = np.zeros(self.n_obs)
        self._m2 = np.zeros(self.n_obs)  # sum of squared deviations from the mean

    @classmethod
    def from_moments(cls, mean: Any, var: Any, count: int) -> RunningStats:
        """Statistics resumed from a mean, a population variance and an observation count.

        Parameters
        ----------
        mean:
            Mean of the observations, shape ``(n_obs,)``.
        var:
            Population variance of the observations, shape ``(n_obs,)``, entries >= 0.
        count:
            Number of observations the moments were computed from (>= 0; 0 means none:
            the statistics start empty).
        """
        mean = np.asarray(mean, dtype=np.float64).reshape(-1)
        var = np.asarray(var, dtype=np.float64).reshape(-1)
        if mean.shape != var.shape:
            raise ValueError(
                f"mean and var must have the same size, got {mean.size} and {var.size}"
            )
        if not (np.all(np.isfinite(mean)) and np.all(np.isfinite(var)) and np.all(var >= 0)):
            raise ValueError("mean must be finite and var finite and >= 0")
        stats = cls(mean.size)
        stats.count = _int_at_least("count", count, 0)
        if stats.count:
            stats.mean = mean.copy()
            stats._m2 = var * stats.count
        return stats

    def push(self, observations: Any) -> None:
        """Add a batch of observations.

        Parameters
        ----------
        observations:
            Array of shape ``(k, n_obs)`` (or ``(n_obs,)`` for one observation); ``k = 0``
            changes nothing. Entries must be finite.
        """
        x = np.asarray(observations, dtype=np.float64)
        if x.ndim == 1:
            x = x[None, :]
        if x.ndim != 2 or x.shape[1] != self.n_obs:
            raise ValueError(
                f"observations must have shape (k, {self.n_obs}), got {np.shape(observations)}"
            )
        k = x.shape[0]
        if k == 0:
            return
        if not np.all(np.isfinite(x)):
            raise ValueError("observations must be finite, got NaN or inf")
        batch_mean = x.mean(axis=0)
        batch_m2 = ((x - batch_mean) ** 2).sum(axis=0)
        total = self.count + k
        delta = batch_mean - self.mean
        self.mean = self.mean + delta * (k / total)
        self._m2 = self._m2 + batch_m2 + delta**2 * (self.count * k / total)
        self.count = total

    @property
    def var(self) -> np.ndarray:
        """Population variance of the observations pushed (zeros while there are none)."""
        if self.count == 0:
            return np.zeros(self.n_obs)
        return np.maximum(self._m2 / self.count, 0.0)

    @property
    def std(self) -> np.ndarray:
        """Standard deviation used to normalise: ``sqrt(var)``, 1 where below :data:`STD_FLOOR`."""
        std = np.sqrt(self.var)
        return np.where(std < STD_FLOOR, 1.0, std)

    def copy(self) -> RunningStats:
        """An independent copy of the statistics."""
        other = RunningStats(self.n_obs)
        other.count, other.mean, other._m2 = self.count, self.mean.copy(), self._m2.copy()
        return other


# --------------------------------------------------------------------------- policy


def _act_batch(
    weights: np.ndarray,
    obs: np.ndarray,
    mean: np.ndarray,
    std: np.ndarray,
    low: np.ndarray,
    high: np.ndarray,
) -> np.ndarray:
    """Clipped actions of per-row weights ``(n, n_act, n_cols)`` on observations ``(n, n_obs)``."""
    z = (obs - mean) / std
    if weights.shape[-1] == obs.shape[-1] + 1:  # bias column: the constant 1 is not normalised
        z = np.concatenate([z, np.ones((z.shape[0], 1))], axis=1)
    actions = np.einsum("nij,nj->ni", weights, z)
    return np.clip(actions, low, high)


@dataclasses.dataclass
class LinearPolicy:
    """Linear policy ``a = clip(M z, low, high)`` on the normalised observation.

    ``z = (obs - mean) / std``, extended by a constant 1 when ``bias`` is true (then ``M``
    has one more column, the bias, applied to the 1 unnormalised). Zero weights give the
    zero action (clipped into the bounds, so exactly zero when the bounds hold zero).

    Parameters
    ----------
    weights:
        The matrix ``M``, shape ``(n_act, n_obs + bias)``.
    mean:
        Observation mean subtracted before the weights, shape ``(n_obs,)``.
    std:
        Observation standard deviation divided by, shape ``(n_obs,)``, entries > 0.
    low, high:
        Action bounds the actions are clipped to, shape ``(n_act,)`` (may be infinite).
    bias:
        Whether the observation is extended by a constant 1 (a bias column in ``weights``).
        Without it, nonzero weights act ``-M mean / std`` at ``obs = 0``, an offset the
        weights cannot cancel independently of the gain; with it, they can (a residual
        policy that must be zero at the nominal state wants ``bias=True``).
    var:
        Population variance of the observations the statistics came from, shape
        ``(n_obs,)``; kept to resume training exactly. ``None``: ``std**2``.
    count:
        Number of observations the statistics came from (0: none, ``mean`` 0 and ``std`` 1
        by convention).
    """

    weights: np.ndarray
    mean: np.ndarray
    std: np.ndarray
    low: np.ndarray
    high: np.ndarray
    bias: bool = False
    var: np.ndarray | None = None
    count: int = 0

    def __post_init__(self) -> None:
        self.weights = np.array(self.weights, dtype=np.float64)
        if self.weights.ndim != 2:
            raise ValueError(
                f"weights must be a 2-D array (n_act, n_obs + bias), got shape {self.weights.shape}"
            )
        self.bias = bool(self.bias)
        n_act, n_cols = self.weights.shape
        n_obs = n_cols - int(self.bias)
        if n_obs < 1:
            raise ValueError(f"weights has {n_cols} columns: too few for bias={self.bias}")
        self.mean = np.array(self.mean, dtype=np.float64).reshape(-1)
        self.std = np.array(self.std, dtype=np.float64).reshape(-1)
        self.low = np.array(self.low, dtype=np.float64).reshape(-1)
        self.high = np.array(self.high, dtype=np.float64).reshape(-1)
        self.var = (
            (self.std**2).copy()
            if self.var is None
            else np.array(self.var, dtype=np.float64).reshape(-1)
        )
        self.count = _int_at_least("count", self.count, 0)
        for name, arr, size in (
            ("mean", self.mean, n_obs),
            ("std", self.std, n_obs),
            ("var", self.var, n_obs),
            ("low", self.low, n_act),
            ("high", self.high, n_act),
        ):
            if arr.size != size:
                raise ValueError(
                    f"{name} must have size {size} for weights {self.weights.shape} "
                    f"and bias={self.bias}, got {arr.size}"
                )
        if not np.all(np.isfinite(self.weights)):
            raise ValueError("weights must be finite")
        if not (np.all(np.isfinite(self.std)) and np.all(self.std > 0)):
            raise ValueError(f"std must be finite and > 0, got {self.std}")
        if not np.all(np.isfinite(self.mean)):
            raise ValueError(f"mean must be finite, got {self.mean}")
        if (
            np.any(np.isnan(self.low))
            or np.any(np.isnan(self.high))
            or np.any(self.low > self.high)
        ):
            raise ValueError(
                f"action bounds must satisfy low <= high, got low={self.low}, high={self.high}"
            )

    @property
    def n_obs(self) -> int:
        """Size of the observation."""
        return self.mean.size

    @property
    def n_act(self) -> int:
        """Size of the action."""
        return self.weights.shape[0]

    @classmethod
    def zeros(
        cls, observation_space: Any, action_space: Any, *, bias: bool = False
    ) -> LinearPolicy:
        """The zero policy (zero weights, identity normalisation) for two 1-D Box spaces.

        Parameters
        ----------
        observation_space:
            ``gymnasium.spaces.Box`` of one observation (1-D).
        action_space:
            ``gymnasium.spaces.Box`` of one action (1-D); its bounds clip the actions.
        bias:
            Whether the policy has a bias column.
        """
        n_obs, _, _ = _box_1d("observation_space", observation_space)
        n_act, low, high = _box_1d("action_space", action_space)
        return cls(
            np.zeros((n_act, n_obs + int(bias))),
            np.zeros(n_obs),
            np.ones(n_obs),
            low,
            high,
            bias=bias,
        )

    def with_stats(self, weights: np.ndarray, stats: RunningStats) -> LinearPolicy:
        """A copy with other weights and the normalisation of ``stats``.

        Parameters
        ----------
        weights:
            The new weight matrix, same shape as :attr:`weights`.
        stats:
            The running statistics whose mean, std, variance and count to take.
        """
        mean, std, var = stats.mean.copy(), stats.std, stats.var  # 0, 1, 0 before any
        return LinearPolicy(
            np.array(weights),
            mean,
            std,
            self.low.copy(),
            self.high.copy(),
            bias=self.bias,
            var=var,
            count=stats.count,
        )

    def running_stats(self) -> RunningStats:
        """The policy's normalisation as :class:`RunningStats` to continue from."""
        return RunningStats.from_moments(self.mean, self.var, self.count)

    def act(self, obs: Any) -> np.ndarray:
        """Actions of a batch of observations.

        Parameters
        ----------
        obs:
            Observations, shape ``(n, n_obs)``.

        Returns
        -------
        numpy.ndarray
            Float64 actions of shape ``(n, n_act)``, clipped to ``[low, high]``.
        """
        x = np.asarray(obs, dtype=np.float64)
        if x.ndim != 2 or x.shape[1] != self.n_obs:
            raise ValueError(f"obs must have shape (n, {self.n_obs}), got {np.shape(obs)}")
        w = np.broadcast_to(self.weights, (x.shape[0], *self.weights.shape))
        return _act_batch(w, x, self.mean, self.std, self.low, self.high)

    def save(self, path: str | Path) -> Path:
        """Write the policy to a ``.npz`` file.

        Parameters
        ----------
        path:
            Destination; numpy appends ``.npz`` when the name lacks it.

        Returns
        -------
        pathlib.Path
            The path written.
        """
        path = Path(path)
        if path.suffix != ".npz":
            path = path.with_name(path.name + ".npz")
        np.savez(
            path,
            weights=self.weights,
            mean=self.mean,
            std=self.std,
            var=self.var,
            low=self.low,
            high=self.high,
            bias=np.array(self.bias),
            count=np.array(self.count, dtype=np.int64),
        )
        return path

    @classmethod
    def load(cls, path: str | Path) -> LinearPolicy:
        """Read a policy written by :meth:`save`.

        Parameters
        ----------
        path:
            The ``.npz`` file.
        """
        with np.load(Path(path), allow_pickle=False) as data:
            missing = {"weights", "mean", "std", "low", "high", "bias"} - set(data.files)
            if missing:
                raise ValueError(f"{path} is not a saved LinearPolicy: missing {sorted(missing)}")
            return cls(
                data["weights"],
                data["mean"],
                data["std"],
                data["low"],
                data["high"],
                bias=bool(data["bias"]),
                var=data["var"] if "var" in data.files else None,
                count=int(data["count"]) if "count" in data.files else 0,
            )


# --------------------------------------------------------------------------- rollouts


@dataclasses.dataclass
class RolloutResult:
    """What :func:`rollout_returns` measured.

    Attributes
    ----------
    returns:
        Sum of the rewards of each sub-environment's first episode, shape ``(num_envs,)``.
    lengths:
        Number of steps of each first episode, shape ``(num_envs,)``.
    observations:
        Every observation a policy acted on during the first episodes, shape
        ``(sum(lengths), n_obs)`` (what updates the running statistics).
    """

    returns: np.ndarray
    lengths: np.ndarray
    observations: np.ndarray


def _rollout(
    vec_env: Any,
    weights: np.ndarray,
    seeds: list[int],
    mean: np.ndarray,
    std: np.ndarray,
    max_steps: int | None,
    active: np.ndarray,
) -> RolloutResult:
    _, AutoresetMode = _gymnasium()
    num_envs, n_obs, n_act, low, high = _env_spaces(vec_env)
    mode = _autoreset_mode(vec_env)
    idle_action = np.clip(np.zeros(n_act), low, high)  # the zero action, inside the bounds
    returns = np.zeros(num_envs)
    lengths = np.zeros(num_envs, dtype=np.int64)
    visited: list[np.ndarray] = []

    obs, _ = vec_env.reset(seed=seeds)
    steps = 0
    while active.any() and (max_steps is None or steps < max_steps):
        obs = np.asarray(obs, dtype=np.float64)
        if obs.shape != (num_envs, n_obs):
            raise ValueError(
                f"vec_env returned observations of shape {obs.shape}, "
                f"expected ({num_envs}, {n_obs})"
            )
        actions = np.broadcast_to(idle_action, (num_envs, n_act)).copy()
        actions[active] = _act_batch(weights[active], obs[active], mean, std, low, high)
        visited.append(obs[active].copy())
        obs, rewards, terminated, truncated, _ = vec_env.step(actions)
        rewards = np.asarray(rewards, dtype=np.float64).reshape(num_envs)
        done = np.asarray(terminated, dtype=bool).reshape(num_envs) | np.asarray(
            truncated, dtype=bool
        ).reshape(num_envs)
        # Only sub-environments still in their first episode count; for NEXT_STEP the step
        # after a done is the reset (reward 0), for SAME_STEP the reset happened inside the
        # done step: both are after the first episode, so neither is counted.
        returns[active] += rewards[active]
        lengths[active] += 1
        active = active & ~done
        steps += 1
        if mode == AutoresetMode.DISABLED and done.any() and active.any():
            # Nothing resets a finished sub-environment in this mode: reset it so that it can
            # keep being stepped (with the zero action, ignored) while the others finish.
            vec_env.reset(options={"reset_mask": done.copy()})
    observations = np.concatenate(visited, axis=0) if visited else np.zeros((0, n_obs))
    return RolloutResult(returns, lengths, observations)


def _weights_batch(policies_weights: Any, num_envs: int, n_obs: int, n_act: int) -> np.ndarray:
    w = np.asarray(policies_weights, dtype=np.float64)
    if (
        w.ndim != 3
        or w.shape[0] != num_envs
        or w.shape[1] != n_act
        or w.shape[2] not in (n_obs, n_obs + 1)
    ):
        raise ValueError(
            f"policies_weights must have shape ({num_envs}, {n_act}, {n_obs}) or "
            f"({num_envs}, {n_act}, {n_obs + 1}) (with a bias column), "
            f"got {np.shape(policies_weights)}"
        )
    if not np.all(np.isfinite(w)):
        raise ValueError("policies_weights must be finite")
    return w


def rollout_returns(
    vec_env: Any,
    policies_weights: Any,
    seeds: Any,
    stats: RunningStats | None,
    max_steps: int | None = None,
) -> RolloutResult:
    """Fly one episode per sub-environment, all as one batch, and sum its rewards.

    Sub-environment ``i`` is reset with seed ``seeds[i]`` and driven by the linear policy of
    weights ``policies_weights[i]`` on the observation normalised by ``stats``. The vector
    environment is stepped until every sub-environment has ended its first episode
    (terminated or truncated); a finished sub-environment is then fed the zero action and
    what it returns is ignored. The autoreset mode of ``vec_env.metadata["autoreset_mode"]``
    (``gymnasium.vector.AutoresetMode``; NEXT_STEP when absent) is honoured: with NEXT_STEP
    and SAME_STEP the environment resets finished sub-environments itself, with DISABLED
    they are reset here through ``reset(options={"reset_mask": ...})``.

    Parameters
    ----------
    vec_env:
        Gymnasium vector environment with 1-D Box observation and action spaces.
    policies_weights:
        Weights of each sub-environment's policy, shape ``(num_envs, n_act, n_obs)``, or
        ``(num_envs, n_act, n_obs + 1)`` with a bias column (the constant 1 appended to
        the normalised observation).
    seeds:
        Reset seed of each sub-environment, ``num_envs`` integers >= 0.
    stats:
        Running statistics whose mean and std normalise the observations (read, not
        updated); ``None``: no normalisation.
    max_steps:
        Largest number of vector steps; an episode still running then is cut there
        (its return and length so far). ``None``: no limit (the environment must end
        every episode).

    Returns
    -------
    RolloutResult
        Per-sub-environment returns and episode lengths, and the observations visited.
    """
    num_envs, n_obs, n_act, _, _ = _env_spaces(vec_env)
    w = _weights_batch(policies_weights, num_envs, n_obs, n_act)
    seed_list = _seed_list("seeds", seeds, num_envs)
    if max_steps is not None:
        max_steps = _int_at_least("max_steps", max_steps, 1)
    if stats is None:
        mean, std = np.zeros(n_obs), np.ones(n_obs)
    else:
        if stats.n_obs != n_obs:
            raise ValueError(f"stats has n_obs={stats.n_obs}, the observation space has {n_obs}")
        mean, std = stats.mean.copy(), stats.std
    return _rollout(vec_env, w, seed_list, mean, std, max_steps, np.ones(num_envs, dtype=bool))


# --------------------------------------------------------------------------- training


@dataclasses.dataclass(frozen=True)
class IterationRecord:
    """Summary of one training iteration.

    Attributes
    ----------
    iteration:
        Index of the iteration, from 0.
    mean_return:
        Mean of the ``2 N`` returns of the perturbed policies.
    max_return:
        Largest of them.
    wall_time_s:
        Seconds since training started, at the end of this iteration.
    episodes:
        Episodes flown since training started (``2 N`` per iteration).
    env_steps:
        Sub-environment steps of those episodes since training started.
    """

    iteration: int
    mean_return: float
    max_return: float
    wall_time_s: float
    episodes: int
    env_steps: int


@dataclasses.dataclass
class TrainResult:
    """What :func:`train` returns (and passes to its callback so far).

    Attributes
    ----------
    policy:
        The current policy: weights ``theta`` and the running observation statistics,
        the states of the last iteration included (what a next iteration would use).
    history:
        One :class:`IterationRecord` per iteration done.
    stopped_early:
        Whether the callback stopped training before ``iterations``.
    """

    policy: LinearPolicy
    history: list[IterationRecord]
    stopped_early: bool = False


def train(
    vec_env: Any,
    *,
    iterations: int,
    n_directions: int,
    top_directions: int,
    step_size: float,
    noise: float,
    seed: int,
    episode_seeds: Callable[[int], Sequence[int]] | None = None,
    callback: Callable[[int, TrainResult], bool | None] | None = None,
    initial_policy: LinearPolicy | None = None,
    bias: bool | None = None,
    max_steps: int | None = None,
) -> TrainResult:
    """Train a linear policy with ARS V2-t (Mania, Guy, Recht, NeurIPS 2018, Algorithm 2).

    Parameters
    ----------
    vec_env:
        Gymnasium vector environment with 1-D Box observation and action spaces and
        ``num_envs == 2 * n_directions``: sub-environment ``k`` flies ``theta + noise
        delta_k``, sub-environment ``n_directions + k`` flies ``theta - noise delta_k``.
    iterations:
        Number of iterations (>= 1).
    n_directions:
        ``N``, random directions per iteration (>= 1).
    top_directions:
        ``b``, directions kept for the update, those of largest ``max(r+, r-)``
        (``1 <= b <= N``).
    step_size:
        ``alpha``, the step size (> 0).
    noise:
        ``nu``, the standard deviation of the exploration perturbation (> 0).
    seed:
        Seed of the numpy Generator that draws the directions and the episode seeds
        (integer >= 0): the same seed gives the same training.
    episode_seeds:
        ``episode_seeds(iteration)`` -> the ``N`` reset seeds of that iteration (the ``+``
        and ``-`` rollout of direction ``k`` both use the ``k``-th). ``None``: ``N`` fresh
        seeds per iteration drawn from the Generator.
    callback:
        ``callback(iteration, result_so_far)`` after each iteration; returning True stops
        training.
    initial_policy:
        Policy to start from (its weights, and its observation statistics when they came
        from observations). ``None``: zero weights, no statistics yet.
    bias:
        Whether the policy has a bias column (see :class:`LinearPolicy`: without one, the
        running mean puts an offset on the action the weights cannot cancel). ``None``:
        that of ``initial_policy``, else False.
    max_steps:
        Cap on the vector steps of each rollout batch (see :func:`rollout_returns`);
        ``None``: none.

    Returns
    -------
    TrainResult
        The trained policy and the per-iteration history.
    """
    iterations = _int_at_least("iterations", iterations, 1)
    n_directions = _int_at_least("n_directions", n_directions, 1)
    top_directions = _int_at_least("top_directions", top_directions, 1)
    if top_directions > n_directions:
        raise ValueError(
            f"top_directions must be between 1 and n_directions={n_directions}, "
            f"got {top_directions}"
        )
    step_size = _positive_float("step_size", step_size)
    noise = _positive_float("noise", noise)
    seed = _int_at_least("seed", seed, 0)
    if max_steps is not None:
        max_steps = _int_at_least("max_steps", max_steps, 1)
    num_envs, n_obs, n_act, low, high = _env_spaces(vec_env)
    if num_envs != 2 * n_directions:
        raise ValueError(
            f"vec_env.num_envs must be 2 * n_directions = {2 * n_directions}, got {num_envs}"
        )
    for name, fn in (("episode_seeds", episode_seeds), ("callback", callback)):
        if fn is not None and not callable(fn):
            raise ValueError(f"{name} must be callable or None, got {fn!r}")

    if initial_policy is None:
        policy = LinearPolicy(
            np.zeros((n_act, n_obs + int(bool(bias)))),
            np.zeros(n_obs),
            np.ones(n_obs),
            low,
            high,
            bias=bool(bias),
        )
    else:
        if not isinstance(initial_policy, LinearPolicy):
            raise ValueError(
                f"initial_policy must be a LinearPolicy or None, got {initial_policy!r}"
            )
        if bias is not None and bool(bias) != initial_policy.bias:
            raise ValueError(f"bias={bias} contradicts initial_policy.bias={initial_policy.bias}")
        if (initial_policy.n_obs, initial_policy.n_act) != (n_obs, n_act):
            raise ValueError(
                f"initial_policy is for n_obs={initial_policy.n_obs}, "
                f"n_act={initial_policy.n_act}; "
                f"vec_env has n_obs={n_obs}, n_act={n_act}"
            )
        policy = LinearPolicy(
            initial_policy.weights,
            initial_policy.mean,
            initial_policy.std,
            low,
            high,
            bias=initial_policy.bias,
            var=initial_policy.var,
            count=initial_policy.count,
        )
    stats = policy.running_stats()
    theta = policy.weights.copy()
    rng = np.random.default_rng(seed)
    history: list[IterationRecord] = []
    episodes = env_steps = 0
    start = time.perf_counter()
    result = TrainResult(policy.with_stats(theta, stats), history)

    for iteration in range(iterations):
        deltas = rng.standard_normal((n_directions, *theta.shape))
        if episode_seeds is None:
            seeds = [int(s) for s in rng.integers(0, _SEED_HIGH, size=n_directions)]
        else:
            seeds = _seed_list(
                f"episode_seeds({iteration})", episode_seeds(iteration), n_directions
            )
        weights = np.concatenate([theta + noise * deltas, theta - noise * deltas])
        mean, std = stats.mean.copy(), stats.std  # frozen for this iteration
        rollout = _rollout(
            vec_env, weights, seeds + seeds, mean, std, max_steps, np.ones(num_envs, dtype=bool)
        )
        returns = rollout.returns
        if not np.all(np.isfinite(returns)):
            raise ValueError(
                f"iteration {iteration}: the environment gave non-finite returns {returns}"
            )
        r_plus, r_minus = returns[:n_directions], returns[n_directions:]
        top = np.argsort(-np.maximum(r_plus, r_minus), kind="stable")[:top_directions]
        sigma_r = float(np.std(np.concatenate([r_plus[top], r_minus[top]])))
        if not sigma_r > 0.0:
            sigma_r = 1.0  # all kept returns equal: r+ - r- is zero, so is the step
        step = np.tensordot(r_plus[top] - r_minus[top], deltas[top], axes=1)
        theta = theta + step_size / (top_directions * sigma_r) * step
        stats.push(rollout.observations)

        episodes += num_envs
        env_steps += int(rollout.lengths.sum())
        history.append(
            IterationRecord(
                iteration=iteration,
                mean_return=float(returns.mean()),
                max_return=float(returns.max()),
                wall_time_s=time.perf_counter() - start,
                episodes=episodes,
                env_steps=env_steps,
            )
        )
        result = TrainResult(policy.with_stats(theta, stats), history)
        if callback is not None and callback(iteration, result) is True:
            result.stopped_early = iteration + 1 < iterations
            break
    return result


def evaluate(
    policy: LinearPolicy, vec_env: Any, seeds: Any, max_steps: int | None = None
) -> np.ndarray:
    """Returns of a policy, one episode per seed.

    The episodes are flown ``num_envs`` at a time, in as many batches as ``len(seeds)``
    needs; in a last, partial batch the spare sub-environments are reset (with the batch's
    first seed) but ignored from the start.

    Parameters
    ----------
    policy:
        The policy to fly (its own normalisation; nothing is updated).
    vec_env:
        Gymnasium vector environment with the policy's observation and action sizes.
    seeds:
        Reset seeds, one episode each (integers >= 0, at least one).
    max_steps:
        Cap on the vector steps of each batch (see :func:`rollout_returns`); ``None``: none.

    Returns
    -------
    numpy.ndarray
        The return of each seed's episode, in the order of ``seeds``.
    """
    if not isinstance(policy, LinearPolicy):
        raise ValueError(f"policy must be a LinearPolicy, got {policy!r}")
    num_envs, n_obs, n_act, _, _ = _env_spaces(vec_env)
    if (policy.n_obs, policy.n_act) != (n_obs, n_act):
        raise ValueError(
            f"policy is for n_obs={policy.n_obs}, n_act={policy.n_act}; "
            f"vec_env has n_obs={n_obs}, n_act={n_act}"
        )
    seed_list = _seed_list("seeds", seeds)
    if not seed_list:
        raise ValueError("seeds must hold at least one seed, got none")
    if max_steps is not None:
        max_steps = _int_at_least("max_steps", max_steps, 1)
    weights = np.broadcast_to(policy.weights, (num_envs, *policy.weights.shape))
    out = []
    for first in range(0, len(seed_list), num_envs):
        batch = seed_list[first : first + num_envs]
        active = np.zeros(num_envs, dtype=bool)
        active[: len(batch)] = True
        padded = batch + [batch[0]] * (num_envs - len(batch))
        rollout = _rollout(vec_env, weights, padded, policy.mean, policy.std, max_steps, active)
        out.append(rollout.returns[: len(batch)])
    return np.concatenate(out)
