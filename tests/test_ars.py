"""ARS V2-t (quadmanip.learning.ars) on small native Gymnasium vector environments.

The environments are written here as ``gymnasium.vector.VectorEnv`` subclasses that step
all their sub-environments as numpy arrays: a batch of double integrators (``x'' = u``)
with a quadratic cost, whose optimal linear feedback is the discrete LQR gain, and a
counting environment whose episodes end at different steps per sub-environment, to check
which rewards a rollout sums under each autoreset mode.
"""

from __future__ import annotations

import re

import gymnasium
import numpy as np
import pytest
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, SyncVectorEnv, VectorEnv

from quadmanip.learning import (
    LinearPolicy,
    RunningStats,
    evaluate,
    rollout_returns,
    train,
)

DT = 0.05
U_MAX = 2.0
HORIZON = 100
Q_X, Q_V, R_U = 1.0, 0.1, 0.01


class DoubleIntegratorVecEnv(VectorEnv):
    """``num_envs`` double integrators of ``dim`` axes, NEXT_STEP autoreset.

    Observation ``[x, v]`` (size ``2 dim``), action ``u`` (size ``dim``, ``|u| <= 2``),
    explicit Euler ``x += dt v; v += dt u``; reward ``-(x^2 + 0.1 v^2 + 0.01 u^2)`` of the
    state before the step, summed over the axes; truncation after 100 steps, termination
    when some ``|x| > 5``. Initial ``x, v`` uniform in [-1, 1] from the sub-environment's
    own generator, seeded by ``reset(seed=int)`` (``seed + i``) or ``reset(seed=list)``.
    Every reset seed list is recorded in :attr:`reset_seeds`.
    """

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(self, num_envs: int, dim: int = 1) -> None:
        self.num_envs = num_envs
        self.dim = dim
        self.single_observation_space = spaces.Box(-np.inf, np.inf, (2 * dim,), np.float64)
        self.single_action_space = spaces.Box(-U_MAX, U_MAX, (dim,), np.float64)
        self.observation_space = spaces.Box(-np.inf, np.inf, (num_envs, 2 * dim), np.float64)
        self.action_space = spaces.Box(-U_MAX, U_MAX, (num_envs, dim), np.float64)
        self._rngs = [np.random.default_rng() for _ in range(num_envs)]
        self.x = np.zeros((num_envs, dim))
        self.v = np.zeros((num_envs, dim))
        self.t = np.zeros(num_envs, dtype=int)
        self._autoreset = np.zeros(num_envs, dtype=bool)
        self.reset_seeds: list[list[int | None]] = []

    def _draw(self, i: int) -> None:
        self.x[i] = self._rngs[i].uniform(-1.0, 1.0, self.dim)
        self.v[i] = self._rngs[i].uniform(-1.0, 1.0, self.dim)
        self.t[i] = 0

    def _obs(self) -> np.ndarray:
        return np.concatenate([self.x, self.v], axis=1)

    def reset(self, *, seed=None, options=None):
        if seed is None:
            seeds = [None] * self.num_envs
        elif isinstance(seed, int):
            seeds = [seed + i for i in range(self.num_envs)]
        else:
            seeds = list(seed)
            assert len(seeds) == self.num_envs
        self.reset_seeds.append(seeds)
        for i, s in enumerate(seeds):
            if s is not None:
                self._rngs[i] = np.random.default_rng(s)
            self._draw(i)
        self._autoreset[:] = False
        return self._obs(), {}

    def step(self, actions):
        u = np.clip(np.asarray(actions, dtype=np.float64).reshape(self.num_envs, self.dim),
                    -U_MAX, U_MAX)
        rewards = -(Q_X * self.x**2 + Q_V * self.v**2 + R_U * u**2).sum(axis=1)
        self.x = self.x + DT * self.v
        self.v = self.v + DT * u
        self.t += 1
        terminated = np.any(np.abs(self.x) > 5.0, axis=1)
        truncated = (self.t >= HORIZON) & ~terminated
        for i in np.flatnonzero(self._autoreset):  # NEXT_STEP: this step is the reset
            self._draw(i)
            rewards[i] = 0.0
            terminated[i] = truncated[i] = False
        self._autoreset = terminated | truncated
        return self._obs(), rewards, terminated, truncated, {}


class DoubleIntegratorEnv(gymnasium.Env):
    """One sub-environment of :class:`DoubleIntegratorVecEnv`, for Gymnasium's SyncVectorEnv."""

    def __init__(self, dim: int = 1) -> None:
        self.dim = dim
        self.observation_space = spaces.Box(-np.inf, np.inf, (2 * dim,), np.float64)
        self.action_space = spaces.Box(-U_MAX, U_MAX, (dim,), np.float64)
        self._rng = np.random.default_rng()

    def reset(self, *, seed=None, options=None):
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        self.x = self._rng.uniform(-1.0, 1.0, self.dim)
        self.v = self._rng.uniform(-1.0, 1.0, self.dim)
        self.t = 0
        return np.concatenate([self.x, self.v]), {}

    def step(self, action):
        u = np.clip(np.asarray(action, dtype=np.float64), -U_MAX, U_MAX)
        reward = -float((Q_X * self.x**2 + Q_V * self.v**2 + R_U * u**2).sum())
        self.x = self.x + DT * self.v
        self.v = self.v + DT * u
        self.t += 1
        terminated = bool(np.any(np.abs(self.x) > 5.0))
        truncated = self.t >= HORIZON and not terminated
        return np.concatenate([self.x, self.v]), reward, terminated, truncated, {}


class CountingVecEnv(VectorEnv):
    """Sub-environment ``i`` has episodes of ``lengths[i]`` steps, in a chosen autoreset mode.

    Observation ``[t, i, episode]``; reward ``1 + t + a`` (``a`` the clipped action, in
    [-3, 3]) during the first episode and ``1000`` in any later one, so that a sum
    including a later episode is far off. NEXT_STEP: the step after a done is the reset
    (reward ``-1e6``); SAME_STEP: the done step returns the reset observation; DISABLED:
    stepping a finished sub-environment before ``reset(options={"reset_mask": ...})``
    raises. Every action received is recorded in :attr:`actions`.
    """

    def __init__(self, lengths, mode: AutoresetMode) -> None:
        self.metadata = {"autoreset_mode": mode}
        self.mode = mode
        self.lengths = np.asarray(lengths)
        self.num_envs = len(lengths)
        self.single_observation_space = spaces.Box(-np.inf, np.inf, (3,), np.float64)
        self.single_action_space = spaces.Box(-3.0, 3.0, (1,), np.float64)
        self.t = np.zeros(self.num_envs, dtype=int)
        self.episode = np.zeros(self.num_envs, dtype=int)
        self._pending = np.zeros(self.num_envs, dtype=bool)  # done, not reset yet
        self.actions: list[np.ndarray] = []

    def _obs(self) -> np.ndarray:
        return np.stack([self.t, np.arange(self.num_envs), self.episode], axis=1).astype(float)

    def reset(self, *, seed=None, options=None):
        mask = np.ones(self.num_envs, dtype=bool)
        if options and "reset_mask" in options:
            mask = options["reset_mask"]
            self.episode[mask] += 1
        else:
            self.episode[:] = 0
        self.t[mask] = 0
        self._pending[mask] = False
        return self._obs(), {}

    def step(self, actions):
        a = np.clip(np.asarray(actions, dtype=float).reshape(self.num_envs), -3.0, 3.0)
        self.actions.append(a.copy())
        if self.mode == AutoresetMode.DISABLED and self._pending.any():
            raise RuntimeError("stepped a finished sub-environment without resetting it")
        rewards = np.where(self.episode == 0, 1.0 + self.t + a, 1000.0)
        self.t += 1
        done = self.t >= self.lengths
        if self.mode == AutoresetMode.NEXT_STEP:
            for i in np.flatnonzero(self._pending):
                self.t[i], rewards[i], done[i] = 0, -1e6, False
                self.episode[i] += 1
            self._pending = done.copy()
            obs = self._obs()
        elif self.mode == AutoresetMode.SAME_STEP:
            obs = self._obs()
            self.t[done] = 0
            self.episode[done] += 1
            obs[done] = self._obs()[done]  # the reset observation replaces the final one
        else:
            self._pending = done.copy()
            obs = self._obs()
        return obs, rewards, done, np.zeros(self.num_envs, dtype=bool), {}


def lqr_gain(dim: int = 1) -> np.ndarray:
    """Infinite-horizon discrete LQR gain ``K`` (``u = -K [x, v]``) by Riccati iteration."""
    a1 = np.array([[1.0, DT], [0.0, 1.0]])
    b1 = np.array([[0.0], [DT]])
    p = q = np.diag([Q_X, Q_V])
    r = np.array([[R_U]])
    for _ in range(20000):
        k = np.linalg.solve(r + b1.T @ p @ b1, b1.T @ p @ a1)
        p_next = q + a1.T @ p @ (a1 - b1 @ k)
        if np.max(np.abs(p_next - p)) < 1e-12:
            break
        p = p_next
    # the axes are decoupled: the gain on [x (dim), v (dim)] is block-diagonal
    return np.hstack([k[0, 0] * np.eye(dim), k[0, 1] * np.eye(dim)])


def fixed_policy(weights, n_obs: int, low: float, high: float, n_act: int) -> LinearPolicy:
    return LinearPolicy(weights, np.zeros(n_obs), np.ones(n_obs),
                        np.full(n_act, low), np.full(n_act, high))


# --------------------------------------------------------------------------- learning


def test_ars_learns_the_lqr_cost_of_the_double_integrator():
    """From zero weights to the LQR cost; with a bias column, which cancels the offset
    ``-M mean / std`` that subtracting the running mean would otherwise put on the action."""
    env = DoubleIntegratorVecEnv(16, dim=1)
    held_out = list(range(10_000, 10_032))
    zero = LinearPolicy.zeros(env.single_observation_space, env.single_action_space)
    lqr = fixed_policy(-lqr_gain(1), 2, -U_MAX, U_MAX, 1)
    zero_cost = -evaluate(zero, env, held_out).mean()
    lqr_cost = -evaluate(lqr, env, held_out).mean()

    result = train(env, iterations=40, n_directions=8, top_directions=4, step_size=0.5,
                   noise=0.3, seed=0, bias=True)
    ars_cost = -evaluate(result.policy, env, held_out).mean()

    assert zero_cost > 20 * ars_cost  # a large improvement over "no control"
    assert ars_cost < 1.05 * lqr_cost  # within 5 % of the LQR feedback's cost
    # the learned feedback in raw state units: u = -G [x, v] + offset
    policy = result.policy
    gain = -policy.weights[:, :2] / policy.std
    offset = policy.weights[:, 2] - policy.weights[:, :2] @ (policy.mean / policy.std)
    np.testing.assert_allclose(gain, lqr_gain(1), rtol=0.35)
    assert abs(offset[0]) < 0.1 * U_MAX
    assert [r.iteration for r in result.history] == list(range(40))
    assert result.history[-1].episodes == 40 * 16
    # every step taken is an observation in the statistics; early on some episodes crash
    assert result.policy.count == result.history[-1].env_steps
    assert 0.9 * 40 * 16 * HORIZON < result.history[-1].env_steps < 40 * 16 * HORIZON
    assert result.history[-1].mean_return > 5 * result.history[0].mean_return


def test_one_iteration_is_the_papers_update():
    """Two iterations recomputed by hand from the same generator (directions drawn first)."""
    n_dir, top, alpha, nu, seed = 4, 2, 0.3, 0.2, 11
    env = DoubleIntegratorVecEnv(2 * n_dir, dim=2)

    def seeds_of(iteration):
        return [100 * iteration + k for k in range(n_dir)]

    result = train(env, iterations=2, n_directions=n_dir, top_directions=top, step_size=alpha,
                   noise=nu, seed=seed, episode_seeds=seeds_of, bias=True)

    rng = np.random.default_rng(seed)
    theta = np.zeros((2, 5))
    stats = RunningStats(4)
    for iteration in range(2):
        deltas = rng.standard_normal((n_dir, 2, 5))
        w = np.concatenate([theta + nu * deltas, theta - nu * deltas])
        seeds = seeds_of(iteration)
        frozen = stats.copy()  # the stats of the iteration's start
        out = rollout_returns(env, w, seeds + seeds, frozen)
        rp, rm = out.returns[:n_dir], out.returns[n_dir:]
        order = sorted(range(n_dir), key=lambda k: -max(rp[k], rm[k]))[:top]
        sigma = np.std(np.r_[rp[order], rm[order]])
        theta = theta + alpha / (top * sigma) * sum((rp[k] - rm[k]) * deltas[k] for k in order)
        stats.push(out.observations)
    np.testing.assert_allclose(result.policy.weights, theta, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(result.policy.mean, stats.mean, rtol=1e-12)
    np.testing.assert_allclose(result.policy.std, stats.std, rtol=1e-12)
    assert result.policy.count == stats.count == result.history[-1].env_steps


def test_training_is_deterministic_in_its_seed():
    def weights(seed):
        env = DoubleIntegratorVecEnv(8, dim=2)
        return train(env, iterations=3, n_directions=4, top_directions=2, step_size=0.2,
                     noise=0.3, seed=seed).policy.weights

    first, again, other = weights(5), weights(5), weights(6)
    assert np.array_equal(first, again)
    assert not np.allclose(first, other)


def test_plus_and_minus_rollouts_share_their_episode_seed():
    env = DoubleIntegratorVecEnv(6, dim=1)
    train(env, iterations=3, n_directions=3, top_directions=2, step_size=0.1, noise=0.1, seed=0)
    assert len(env.reset_seeds) == 3
    for seeds in env.reset_seeds:
        assert seeds[:3] == seeds[3:]
        assert len(set(seeds[:3])) == 3  # distinct directions, distinct episodes
    assert env.reset_seeds[0] != env.reset_seeds[1]  # fresh seeds per iteration

    env = DoubleIntegratorVecEnv(6, dim=1)
    train(env, iterations=2, n_directions=3, top_directions=2, step_size=0.1, noise=0.1, seed=0,
          episode_seeds=lambda it: [7 * it, 7 * it + 1, 7 * it + 2])
    assert env.reset_seeds == [[0, 1, 2, 0, 1, 2], [7, 8, 9, 7, 8, 9]]


def test_callback_stops_training():
    env = DoubleIntegratorVecEnv(4, dim=1)
    seen = []

    def stop_after_two(iteration, so_far):
        seen.append((iteration, len(so_far.history)))
        return iteration == 1

    result = train(env, iterations=10, n_directions=2, top_directions=1, step_size=0.1,
                   noise=0.1, seed=0, callback=stop_after_two)
    assert seen == [(0, 1), (1, 2)]
    assert len(result.history) == 2 and result.stopped_early
    assert result.history[1].episodes == 8


def test_training_resumes_from_an_initial_policy():
    env = DoubleIntegratorVecEnv(4, dim=1)
    kwargs = dict(n_directions=2, top_directions=1, step_size=0.1, noise=0.1)
    first = train(env, iterations=2, seed=1, **kwargs)
    resumed = train(env, iterations=1, seed=2, initial_policy=first.policy, **kwargs)
    assert resumed.policy.count == first.policy.count + resumed.history[-1].env_steps
    assert not np.array_equal(resumed.policy.weights, first.policy.weights)


# --------------------------------------------------------------------------- rollouts


@pytest.mark.parametrize("mode", list(AutoresetMode))
def test_rollout_counts_only_the_first_episode(mode):
    lengths = [2, 5, 8, 11]
    env = CountingVecEnv(lengths, mode)
    # bias-only weights: sub-environment i acts the constant c_i (the last one clipped to 3)
    consts = [0.5, -1.0, 2.0, 7.0]
    w = np.zeros((4, 1, 4))
    w[:, 0, 3] = consts
    out = rollout_returns(env, w, [0, 1, 2, 3], None)

    clipped = np.clip(consts, -3, 3)
    expected = [sum(1 + t + c for t in range(n)) for n, c in zip(lengths, clipped, strict=True)]
    np.testing.assert_allclose(out.returns, expected)
    assert out.lengths.tolist() == lengths
    assert len(env.actions) == max(lengths)  # stepped until the last first episode ended
    acts = np.array(env.actions)
    for i, n in enumerate(lengths):
        assert np.all(acts[:n, i] == clipped[i])
        assert np.all(acts[n:, i] == 0.0)  # finished: the zero action
    # the observations the policies acted on: each first episode's t = 0 .. n - 1
    assert out.observations.shape == (sum(lengths), 3)
    for i, n in enumerate(lengths):
        rows = out.observations[out.observations[:, 1] == i]
        assert sorted(rows[:, 0]) == list(range(n))
        assert np.all(rows[:, 2] == 0)


def test_the_native_env_steps_as_gymnasiums_next_step_sync_vector_env():
    """The test environment itself: step for step what SyncVectorEnv makes of the single
    environment in NEXT_STEP mode, across autoresets (after truncation and termination)."""
    native = DoubleIntegratorVecEnv(3, dim=1)
    sync = SyncVectorEnv([DoubleIntegratorEnv for _ in range(3)],
                         autoreset_mode=AutoresetMode.NEXT_STEP)
    rng = np.random.default_rng(4)
    obs_n, _ = native.reset(seed=[5, 6, 7])
    obs_s, _ = sync.reset(seed=[5, 6, 7])
    np.testing.assert_array_equal(obs_n, obs_s)
    terminations = truncations = 0
    for _ in range(2 * HORIZON + 5):
        u = rng.uniform(-3.0, 3.0, (3, 1))
        u[0] = 2.0  # sub-environment 0 speeds off and terminates
        out_n, out_s = native.step(u), sync.step(u)
        for a, b in zip(out_n[:4], out_s[:4], strict=True):
            np.testing.assert_array_equal(a, b)
        terminations += int(out_n[2].sum())
        truncations += int(out_n[3].sum())
    assert terminations >= 2 and truncations >= 2  # both kinds of end, then the autoreset


@pytest.mark.parametrize("mode", list(AutoresetMode))
def test_rollout_on_gymnasiums_sync_vector_env(mode):
    """rollout_returns on Gymnasium's own SyncVectorEnv, in each autoreset mode, equals the
    episodes flown one by one by hand."""
    sync = SyncVectorEnv([DoubleIntegratorEnv for _ in range(4)], autoreset_mode=mode)
    w = np.zeros((4, 1, 3))
    w[:, 0, :] = [[-8.0, -5.0, 0.0], [0.0, 0.0, 2.0], [-1.0, 0.0, 0.0], [-3.0, -1.0, -0.5]]
    seeds = [1, 2, 3, 4]
    out = rollout_returns(sync, w, seeds, None)
    for i in range(4):
        env = DoubleIntegratorEnv()
        obs, _ = env.reset(seed=seeds[i])
        total, steps, done = 0.0, 0, False
        while not done:
            u = np.clip(w[i, :, :2] @ obs + w[i, :, 2], -U_MAX, U_MAX)
            obs, r, term, trunc, _ = env.step(u)
            total, steps, done = total + r, steps + 1, term or trunc
        assert out.lengths[i] == steps
        assert out.returns[i] == pytest.approx(total, rel=1e-12)
    assert out.lengths[1] < HORIZON  # the constant push terminates early


def test_rollout_max_steps_cuts_the_episodes():
    env = CountingVecEnv([2, 5, 8, 11], AutoresetMode.NEXT_STEP)
    out = rollout_returns(env, np.zeros((4, 1, 3)), [0, 0, 0, 0], None, max_steps=4)
    assert out.lengths.tolist() == [2, 4, 4, 4]
    np.testing.assert_allclose(out.returns, [1 + 2, 1 + 2 + 3 + 4, 10, 10])


def test_evaluate_batches_more_seeds_than_sub_environments():
    env = DoubleIntegratorVecEnv(4, dim=1)
    policy = fixed_policy(-lqr_gain(1), 2, -U_MAX, U_MAX, 1)
    seeds = list(range(20, 30))  # 10 seeds: batches of 4, 4 and 2
    returns = evaluate(policy, env, seeds)
    assert returns.shape == (10,)
    one_by_one = [evaluate(policy, DoubleIntegratorVecEnv(1), [s])[0] for s in seeds]
    np.testing.assert_allclose(returns, one_by_one, rtol=1e-12)
    assert len(set(np.round(returns, 9))) == 10  # each seed its own episode


# --------------------------------------------------------------------------- policy, stats


def test_running_stats_equal_numpy_over_chunks():
    rng = np.random.default_rng(0)
    data = rng.normal(3.0, 2.0, (1000, 5)) * np.array([1.0, 10.0, 0.1, 1e3, 1.0])
    data[:, 4] = 7.25  # a constant feature
    stats = RunningStats(5)
    for chunk in np.array_split(data, [1, 2, 50, 51, 400, 999]):
        stats.push(chunk)
    stats.push(np.zeros((0, 5)))
    assert stats.count == 1000
    np.testing.assert_allclose(stats.mean, data.mean(axis=0), rtol=1e-12)
    np.testing.assert_allclose(stats.var[:4], data.var(axis=0)[:4], rtol=1e-10)
    assert stats.var[4] < 1e-20
    np.testing.assert_allclose(stats.std[:4], data.std(axis=0)[:4], rtol=1e-10)
    assert stats.std[4] == 1.0  # constant: not scaled up
    assert np.all(RunningStats(3).std == 1.0)
    resumed = RunningStats.from_moments(stats.mean, stats.var, stats.count)
    more = rng.normal(size=(30, 5))
    resumed.push(more)
    stats.push(more)
    np.testing.assert_allclose(resumed.mean, stats.mean, rtol=1e-12)
    np.testing.assert_allclose(resumed.var, stats.var, rtol=1e-10)


def test_zero_policy_acts_zero_and_actions_are_clipped():
    obs_space = spaces.Box(-np.inf, np.inf, (3,), np.float64)
    act_space = spaces.Box(np.array([-1.0, -2.0]), np.array([1.0, 0.5]), dtype=np.float64)
    obs = np.random.default_rng(1).normal(0, 100, (50, 3))
    for bias in (False, True):
        zero = LinearPolicy.zeros(obs_space, act_space, bias=bias)
        a = zero.act(obs)
        assert a.dtype == np.float64 and a.shape == (50, 2)
        assert np.all(a == 0.0)

    w = np.array([[1.0, 0.0, 0.0, 0.0], [0.0, -1.0, 0.0, 0.25]])
    policy = LinearPolicy(w, mean=[1.0, 2.0, 0.0], std=[2.0, 4.0, 1.0], low=act_space.low,
                          high=act_space.high, bias=True)
    a = policy.act(obs)
    raw = np.stack([(obs[:, 0] - 1.0) / 2.0, -(obs[:, 1] - 2.0) / 4.0 + 0.25], axis=1)
    np.testing.assert_allclose(a, np.clip(raw, [-1.0, -2.0], [1.0, 0.5]))
    assert np.any(raw[:, 0] > 1.0) and np.all(a[:, 0] <= 1.0)
    assert np.any(raw[:, 1] < -2.0) and np.all(a[:, 1] >= -2.0)
    small = policy.act(np.array([[1.5, 2.0, 9.0]]))
    np.testing.assert_allclose(small, [[0.25, 0.25]])  # inside the bounds: unclipped


def test_save_load_round_trip(tmp_path):
    policy = LinearPolicy(np.arange(8.0).reshape(2, 4), mean=[1.0, -2.0, 3.0],
                          std=[0.5, 1.0, 2.0], low=[-1.0, -3.0], high=[1.0, 3.0], bias=True,
                          var=[0.25, 1.0, 4.0], count=17)
    path = policy.save(tmp_path / "policy")
    assert path.name == "policy.npz"
    loaded = LinearPolicy.load(path)
    for field in ("weights", "mean", "std", "var", "low", "high"):
        assert np.array_equal(getattr(loaded, field), getattr(policy, field))
    assert loaded.bias is True and loaded.count == 17
    obs = np.random.default_rng(2).normal(size=(10, 3))
    assert np.array_equal(loaded.act(obs), policy.act(obs))


# --------------------------------------------------------------------------- bad input

GOOD = dict(iterations=1, n_directions=2, top_directions=1, step_size=0.1, noise=0.1, seed=0)


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"iterations": 0}, "iterations must be an integer >= 1, got 0"),
        ({"iterations": 2.5}, "iterations must be an integer >= 1, got 2.5"),
        ({"n_directions": 0}, "n_directions must be an integer >= 1, got 0"),
        ({"top_directions": 3}, "top_directions must be between 1 and n_directions=2, got 3"),
        ({"top_directions": 0}, "top_directions must be an integer >= 1, got 0"),
        ({"noise": 0.0}, "noise must be a finite number > 0, got 0.0"),
        ({"noise": -1}, "noise must be a finite number > 0, got -1"),
        ({"step_size": float("nan")}, "step_size must be a finite number > 0, got nan"),
        ({"seed": -1}, "seed must be an integer >= 0, got -1"),
        (
            {"n_directions": 3, "top_directions": 1},
            "vec_env.num_envs must be 2 * n_directions = 6, got 4",
        ),
        ({"episode_seeds": lambda it: [1]}, "episode_seeds(0) must hold 2 seeds, got 1"),
    ],
)
def test_train_rejects_bad_input(change, message):
    with pytest.raises(ValueError, match=re_escape(message)):
        train(DoubleIntegratorVecEnv(4), **{**GOOD, **change})


def re_escape(text: str) -> str:
    return re.escape(text)


def test_non_box_spaces_are_rejected():
    env = DoubleIntegratorVecEnv(4)
    env.single_action_space = spaces.Discrete(3)
    expected = "single_action_space must be a gymnasium.spaces.Box, got Discrete"
    with pytest.raises(ValueError, match=expected):
        train(env, **GOOD)
    env = DoubleIntegratorVecEnv(4)
    env.single_observation_space = spaces.Box(-1, 1, (2, 2))
    expected = re_escape("must be a 1-D Box of size >= 1, got shape (2, 2)")
    with pytest.raises(ValueError, match=expected):
        train(env, **GOOD)


def test_rollout_and_policy_reject_bad_input():
    env = DoubleIntegratorVecEnv(4)
    expected = re_escape("policies_weights must have shape (4, 1, 2) or (4, 1, 3)")
    with pytest.raises(ValueError, match=expected):
        rollout_returns(env, np.zeros((3, 1, 2)), [0, 1, 2, 3], None)
    with pytest.raises(ValueError, match="seeds must hold 4 seeds, got 2"):
        rollout_returns(env, np.zeros((4, 1, 2)), [0, 1], None)
    with pytest.raises(ValueError, match="seeds must hold integers >= 0, got -3"):
        rollout_returns(env, np.zeros((4, 1, 2)), [0, 1, 2, -3], None)
    with pytest.raises(ValueError, match="max_steps must be an integer >= 1, got 0"):
        rollout_returns(env, np.zeros((4, 1, 2)), [0, 1, 2, 3], None, max_steps=0)
    with pytest.raises(ValueError, match="seeds must hold at least one seed"):
        evaluate(fixed_policy(np.zeros((1, 2)), 2, -1, 1, 1), env, [])
    with pytest.raises(ValueError, match=re_escape("obs must have shape (n, 2), got (2,)")):
        fixed_policy(np.zeros((1, 2)), 2, -1, 1, 1).act(np.zeros(2))
    with pytest.raises(ValueError, match="std must be finite and > 0"):
        LinearPolicy(np.zeros((1, 2)), [0, 0], [1, 0], [-1], [1])
    with pytest.raises(ValueError, match="mean must have size 2"):
        LinearPolicy(np.zeros((1, 2)), [0, 0, 0], [1, 1], [-1], [1])
    with pytest.raises(ValueError, match="autoreset_mode"):
        bad = DoubleIntegratorVecEnv(4)
        bad.metadata = {"autoreset_mode": "sometimes"}
        rollout_returns(bad, np.zeros((4, 1, 2)), [0, 1, 2, 3], None)
