"""The Gymnasium environments (quadmanip.envs): Gymnasium's own checker on every registered
task, row n of the vector environment against the single environment (same seed, same
actions, across autoresets), an episode against simulate() of the same scenario (the engine,
and the per-component loop replaying the agent's commands), what each action level commands
(read back from the recorded thrust, torques and rotor speeds), seeding, and bad input."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import quadmanip as qm
from quadmanip.closed_loop import ClosedLoop
from quadmanip.envs import TASKS, EnvError, QuadManipEnv, QuadManipVectorEnv
from quadmanip.interfaces import Command

SHORT = {"duration_s": 0.3}  # 30 control periods of 10 ms


@pytest.mark.parametrize("task", sorted(TASKS))
@pytest.mark.filterwarnings("ignore:.*Box observation space (minimum|maximum) value is")
def test_gymnasium_check_env_passes_on_every_task(task):
    # (the observation's velocities and rates have no bound: its Box is unbounded, which
    # the checker advises against)
    env = gym.make(TASKS[task].env_id, render_mode="rgb_array", **SHORT).unwrapped
    assert isinstance(env, QuadManipEnv) and env.task.name == task
    check_env(env)
    obs, _ = env.reset(seed=3)
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
    assert frame.std() > 0  # something was drawn
    env.close()


def test_the_ids_make_the_native_vector_environment():
    envs = gym.make_vec("quadmanip/Hover-v0", num_envs=3, vectorization_mode="vector_entry_point",
                        **SHORT)
    assert isinstance(envs.unwrapped, QuadManipVectorEnv)
    assert envs.metadata["autoreset_mode"] == gym.vector.AutoresetMode.NEXT_STEP
    assert envs.single_action_space.shape == (7,)
    obs, _ = envs.reset(seed=0)
    assert obs.shape == (3, envs.single_observation_space.shape[0])
    envs.close()


def _actions(rng, n, scale):
    return np.clip(scale * rng.standard_normal((n, 7)), -1.0, 1.0)


def _fly_vector_and_singles(task, n, steps, *, action_level="residual", scale=0.3,
                            randomize=None, duration_s=0.2):
    """The vector env's rows and n single envs (seeds 7 + i) under the same actions; a
    single env is reset when its episode ended, as NEXT_STEP does."""
    kw = dict(action_level=action_level, duration_s=duration_s, randomize=randomize)
    vec = QuadManipVectorEnv(n, task, **kw)
    singles = [QuadManipEnv(task, **kw) for _ in range(n)]
    rng = np.random.default_rng(11)
    obs_v, _ = vec.reset(seed=7)
    obs_s = np.array([env.reset(seed=7 + i)[0] for i, env in enumerate(singles)])
    np.testing.assert_array_equal(obs_v, obs_s)
    pending = np.zeros(n, dtype=bool)
    rows = []
    for _ in range(steps):
        act = _actions(rng, n, scale)
        ov, rv, tv, uv, _ = vec.step(act)
        os_, rs, ts, us = [], [], [], []
        for i, env in enumerate(singles):
            if pending[i]:  # NEXT_STEP: this step resets it
                o, _ = env.reset()
                r, t, u = 0.0, False, False
            else:
                o, r, t, u, _ = env.step(act[i])
            os_.append(o)
            rs.append(r)
            ts.append(t)
            us.append(u)
        pending = np.array(ts) | np.array(us)
        rows.append((ov, rv, tv, uv, np.array(os_), np.array(rs), np.array(ts), np.array(us)))
    vec.close()
    return rows


@pytest.mark.slow
def test_vector_row_n_equals_the_single_environment_across_autoresets_and_stops():
    # Random wrenches make the stop rule end some episodes early; 0.3 s episodes end by
    # truncation otherwise: both autoreset paths are crossed.
    rows = _fly_vector_and_singles("ArmSwing", 4, 70, action_level="wrench", scale=0.3,
                                   duration_s=0.3)
    ends_t = ends_u = 0
    for ov, rv, tv, uv, os_, rs, ts, us in rows:
        np.testing.assert_allclose(ov, os_, rtol=0, atol=1e-12)
        np.testing.assert_allclose(rv, rs, rtol=0, atol=1e-12)
        np.testing.assert_array_equal(tv, ts)
        np.testing.assert_array_equal(uv, us)
        ends_t += int(tv.sum())
        ends_u += int(uv.sum())
    assert ends_u >= 1 and ends_t >= 1  # rows reached their duration, rows were stopped


@pytest.mark.slow
def test_vector_rows_of_one_load_share_parallel_aba_and_equal_the_single_environment():
    # One true load for all rows: ten vehicles in one group, stepped by pin.abaInParallel.
    # pin.abaInParallel and pin.aba differ in round-off: equal to 1e-12 of each field's
    # largest magnitude over the run
    rows = _fly_vector_and_singles("Hover", 10, 25, randomize={"load_mass_true_kg": None})
    vec = np.array([r[0] for r in rows])
    single = np.array([r[4] for r in rows])
    scale = np.maximum(np.abs(single).max(axis=(0, 1)), 1.0)
    np.testing.assert_array_less(np.abs(vec - single).max(axis=(0, 1)), 1e-12 * scale)
    np.testing.assert_allclose([r[1] for r in rows], [r[5] for r in rows], rtol=0, atol=1e-12)


def _episode(env, actions_of_step):
    env.reset(seed=5)
    k = 0
    while True:
        _, _, term, trunc, _ = env.step(actions_of_step(k))
        k += 1
        if term or trunc:
            return env.episode_result(), k


def test_a_zero_residual_episode_is_simulate_of_its_scenario_to_the_bit():
    env = QuadManipEnv("ArmSwing", duration_s=2.0)
    result, periods = _episode(env, lambda k: np.zeros(7))
    assert periods == 200 and result.diagnostic is None
    sim = qm.simulate(env.scenario)
    assert sim.n_samples == result.n_samples == 200
    for name in ("t_s", "q", "v", "thrust_cmd_N", "rotor_speed_rad_s", "arm_torque_Nm"):
        np.testing.assert_array_equal(getattr(result, name), getattr(sim, name), err_msg=name)
    assert np.ptp(result.q[:, 7:10], axis=0).max() > 0.4  # the arm moved (θ2, θ3 towards 45°)


class _Replay:
    """An outside controller that sends, at each step, the wrench and arm torques an agent
    held over that step's control period (a Controller for simulate's per-component loop)."""

    log_signals = ()

    def __init__(self, commands, steps_per_period):
        self.commands, self.every = commands, steps_per_period

    def initial_state(self, measurement, load_mass_estimate_kg):
        return 0

    def switch_load_estimate(self, state, load_mass_kg, measurement, reference):
        return state

    def compute(self, state, measurement, reference, dt_s):
        c = self.commands[min(state // self.every, len(self.commands) - 1)]
        return Command(float(c[0]), c[1:4].copy(), c[4:7].copy(), ()), state + 1


@pytest.mark.slow
def test_a_wrench_episode_is_simulate_with_a_controller_that_replays_its_commands():
    env = QuadManipEnv("Hover", action_level="wrench", duration_s=1.0)
    weight = 0.79 * 9.81
    fleet = env.fleet
    obs = [None]

    def action(k):  # an agent's PD on height, attitude and arm, from the observation
        o = obs[0]
        u = weight - 3.0 * o[2] - 2.0 * o[5]
        torque = -0.3 * 2.0 * o[7:10] - 0.05 * o[10:13]
        arm = -0.02 * o[13:16] - 0.001 * o[16:19]
        phys = np.concatenate([[u], torque, arm])
        return (phys - fleet.offset) / fleet.gain

    acts = []
    obs[0], _ = env.reset(seed=5)
    while True:
        acts.append(action(len(acts)))
        obs[0], _, term, trunc, _ = env.step(acts[-1])
        if term or trunc:
            break
    result = env.episode_result()
    assert result.diagnostic is None and len(acts) == 100
    commands = [env.fleet.scale(a) for a in acts]
    sc = env.scenario
    model = qm.QuadManipModel.from_params()
    model.set_load_mass(sc.load_mass_true_kg)
    loop = ClosedLoop(qm.Plant(model, ground=sc.ground, aero=sc.aero),
                      _Replay(commands, env.fleet.steps_per_period))
    sim = qm.simulate(sc, loop=loop)
    assert (sim.diagnostic is None) == (result.diagnostic is None)
    n = min(sim.n_samples, result.n_samples)
    assert n >= 50
    span = np.ptp(sim.q[:n], axis=0).max()
    np.testing.assert_allclose(result.q[:n], sim.q[:n], rtol=0, atol=1e-9 * max(span, 1.0))
    np.testing.assert_allclose(result.rotor_speed_rad_s[:n], sim.rotor_speed_rad_s[:n],
                               rtol=1e-9)


def _first_step(level, action, **kw):
    env = QuadManipEnv("Hover", action_level=level, duration_s=0.01, **kw)
    env.reset(seed=9)
    env.step(action)
    return env, env.episode_result()


def test_each_action_level_commands_what_it_says():
    zero, base = _first_step("residual", np.zeros(7))
    fleet = zero.fleet
    a = np.array([0.5, -0.4, 0.3, 0.2, 0.1, -0.2, 0.3])
    _, res = _first_step("residual", a)
    phys = fleet.scale(a)
    # residual: the built-in command plus the residual, at the same first state
    np.testing.assert_allclose(res.thrust_cmd_N[0], base.thrust_cmd_N[0] + phys[0], rtol=1e-14)
    np.testing.assert_allclose(res.torque_cmd_Nm[0], base.torque_cmd_Nm[0] + phys[1:4],
                               rtol=1e-13, atol=1e-15)
    np.testing.assert_allclose(res.arm_torque_Nm[0], base.arm_torque_Nm[0] + phys[4:7],
                               rtol=1e-13, atol=1e-15)
    # wrench: the command itself (u, Γ within the rotors' reach: the mixer delivers it)
    w = np.array([0.3, 0.1, -0.1, 0.05, -0.5, 0.5, 0.2])
    wenv, res = _first_step("wrench", w)
    phys = wenv.fleet.scale(w)
    np.testing.assert_allclose(res.thrust_cmd_N[0], phys[0], rtol=1e-14)
    np.testing.assert_allclose(res.thrust_applied_N[0], phys[0], rtol=1e-9)
    np.testing.assert_allclose(res.torque_applied_Nm[0], phys[1:4], rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(res.arm_torque_Nm[0], phys[4:7], rtol=1e-14)
    # rotor speeds: the set points, and the thrust 4·b·ω² ... per rotor
    s = np.array([0.2, -0.1, 0.4, 1.3, 0.0, 0.0, 0.0])  # 1.3 is clipped to 1: ω_max
    senv, res = _first_step("rotor_speeds", s)
    omega = senv.fleet.scale(s)[0:4]
    np.testing.assert_allclose(res.rotor_speed_rad_s[0], omega, rtol=1e-14)
    assert omega[3] == 700.0
    b = 5.87e-6
    np.testing.assert_allclose(res.thrust_applied_N[0], b * np.sum(omega**2), rtol=1e-12)


def test_seeds_reproduce_episodes_and_differ_between_seeds():
    env = QuadManipEnv("LoadDrop", duration_s=5.0)
    o1, _ = env.reset(seed=4)
    sc1 = env.scenario
    o2, _ = env.reset(seed=4)
    assert env.scenario == sc1
    np.testing.assert_array_equal(o1, o2)
    env.reset(seed=5)
    assert env.scenario.load_mass_true_kg != sc1.load_mass_true_kg
    drop = sc1.load_mass_changes[0]
    assert 2.0 <= drop.time_s <= 4.0 and drop.mass_kg == 0.0
    assert sc1.load_mass_true_kg in (0.06, 0.07, 0.08, 0.09, 0.1, 0.11)
    assert sc1.load_mass_estimate_initial_kg == sc1.load_mass_true_kg


def test_the_stop_rule_ends_an_episode_as_terminated_with_its_cause():
    env = QuadManipEnv("Hover", action_level="wrench", duration_s=3.0)
    env.reset(seed=1)
    a = np.zeros(7)
    a[0] = -1.0  # no thrust: it falls
    periods = 0
    while periods < 300:
        obs, r, term, trunc, info = env.step(a)
        periods += 1
        if term or trunc:
            break
    assert term and not trunc
    result = env.episode_result()
    assert info["stop_cause"] == result.diagnostic.cause
    assert np.all(np.isfinite(obs))
    # the observation is the last good state, the one the diagnostic keeps
    np.testing.assert_array_equal(env.fleet.session.vehicles[0].final_q,
                                  result.diagnostic.last_good_q)
    np.testing.assert_allclose(obs[0:3], result.diagnostic.last_good_q[0:3]
                               - np.array(env.scenario.pd_world_m), atol=1e-15)
    assert obs[2] < -0.3 and obs[5] < -2.0  # it fell: below the set point, falling fast
    # the same flight through simulate() stops with the same cause at the same time
    fleet = env.fleet
    commands = [fleet.scale(a)] * periods
    model = qm.QuadManipModel.from_params()
    model.set_load_mass(env.scenario.load_mass_true_kg)
    loop = ClosedLoop(qm.Plant(model, ground=env.scenario.ground, aero=env.scenario.aero),
                      _Replay(commands, fleet.steps_per_period))
    sim = qm.simulate(env.scenario, loop=loop)
    assert sim.diagnostic.cause == result.diagnostic.cause
    assert sim.diagnostic.time_s == result.diagnostic.time_s
    with pytest.raises(EnvError, match="call reset"):
        env.step(a)


def test_reach_targets_are_reachable_and_rewarded_at_the_end_effector():
    env = QuadManipEnv("Reach", duration_s=0.05)
    obs, _ = env.reset(seed=2)
    target = env.target_world_m
    model = env.fleet.model
    q = model.configuration(env.scenario.initial.position_world_m,
                            env.scenario.initial.quat_wxyz, env.scenario.initial.arm_angles_rad)
    ee = model.frame_position_world(q, "end_effector")
    np.testing.assert_allclose(obs[20:23], ee - target, atol=1e-12)
    # within the arm's reach of the set point
    assert np.linalg.norm(target - np.array(env.scenario.pd_world_m)) < 0.5


def test_episode_html_is_the_animation_page(tmp_path):
    env = QuadManipEnv("Hover", duration_s=0.2)
    _episode(env, lambda k: np.zeros(7))
    path = env.write_episode_html(tmp_path / "animation.html")
    text = path.read_text()
    assert "meshcat" in text.lower() and len(text) > 10_000


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"task": "Hoover"}, "task must be one of"),
    ({"task": None}, "task must be one of"),
    ({"duration_s": float("nan")}, "duration_s must be a positive whole multiple"),
    ({"control_period_s": -0.01}, "control_period_s must be a positive whole multiple"),
    ({"control_period_s": True}, "control_period_s must be a number"),
    ({"randomize": ["load_mass_true_kg"]}, "randomize must be a mapping"),
    ({"scenario": 5}, "scenario must be a built-in name"),
    ({"action_level": "torques"}, "action_level must be one of"),
    ({"control_period_s": 0.0105}, "control_period_s must be a positive whole multiple"),
    ({"duration_s": 0.105}, "duration_s must be a positive whole multiple"),
    ({"randomize": {"load_mass_true_kg": {"distribution": "gamma"}}}, "randomize"),
    ({"randomize": {"load_mass_true_kg": {"distribution": "uniform", "low": 0.5,
                                          "high": 0.6}}}, "certified"),
    ({"scenario": "no_such_scenario"}, "scenario"),
    ({"render_mode": "human"}, "render_mode must be None or one of"),
])
def test_bad_arguments_are_refused_naming_the_value(kwargs, match):
    with pytest.raises(EnvError, match=match):
        env = QuadManipEnv(**kwargs)
        env.reset(seed=0)


def test_bad_actions_are_refused_naming_the_value():
    env = QuadManipEnv("Hover", duration_s=0.05)
    with pytest.raises(EnvError, match="call reset"):
        env.step(np.zeros(7))
    env.reset(seed=0)
    with pytest.raises(EnvError, match="shape"):
        env.step(np.zeros(6))
    with pytest.raises(EnvError, match="finite"):
        env.step(np.array([0, 0, np.nan, 0, 0, 0, 0]))
    for bad in (0, -3, 2.5, True):
        with pytest.raises(EnvError, match="num_envs must be a whole number >= 1"):
            QuadManipVectorEnv(bad, "Hover")
    vec = QuadManipVectorEnv(2, "Hover", duration_s=0.05)
    with pytest.raises(EnvError, match="one seed per sub-environment"):
        vec.reset(seed=[1, 2, 3])
    for bad in ("ab", [1, -2], [1.5, 2], -1, [True, 2]):
        with pytest.raises(EnvError, match="seed"):
            vec.reset(seed=bad)
    vec.reset(seed=0)
    with pytest.raises(EnvError, match=r"shape \(2, 7\)"):
        vec.step(np.zeros((3, 7)))


def test_the_readme_states_the_saved_learning_study():
    """The README's learning lines are the saved study's (``python -m quadmanip.envs.study
    --out notebooks/figures``), and what they claim holds in it."""
    import json
    import re
    from pathlib import Path

    from quadmanip.envs.study import HELD_OUT_SEEDS, markdown_summary

    root = Path(__file__).resolve().parents[1]
    figures = json.loads((root / "notebooks/figures/learning.json").read_text())
    readme = (root / "README.md").read_text()
    block = re.search(r"<!-- learning: notebooks/figures/learning.json -->\n(.*?)\n"
                      r"<!-- /learning -->", readme, re.S)
    assert block is not None
    assert block.group(1).strip() == markdown_summary(figures).strip()
    rows = figures["comparison"]
    assert rows["paper + learned residual"]["mean_reward"] > rows["paper"]["mean_reward"]
    assert figures["wall_s"] < 600  # the ten minutes of training
    assert figures["held_out_seeds"] == [HELD_OUT_SEEDS[0], HELD_OUT_SEEDS[-1]]
    assert (root / "notebooks/figures/learning.png").stat().st_size > 10_000


def test_faults_and_gusts_of_a_scenario_file_fly_at_drawn_times():
    fault = {"rotor_faults[0].time_s": {"distribution": "uniform", "low": 0.3, "high": 0.5}}
    env = QuadManipEnv("Hover", scenario="paper_rotor_fault", randomize=fault, duration_s=1.0)
    result, _ = _episode(env, lambda k: np.zeros(7))
    (rotor_fault,) = env.scenario.rotor_faults
    assert 0.3 <= rotor_fault.time_s <= 0.5
    before = result.t_s < rotor_fault.time_s - 0.01
    after = result.t_s > rotor_fault.time_s + 0.01
    # the rotors produce the commanded thrust until the fault, less after it (factor 0.7)
    np.testing.assert_allclose(result.thrust_applied_N[before], result.thrust_cmd_N[before],
                               rtol=1e-9)
    assert np.all(result.thrust_applied_N[after] < result.thrust_cmd_N[after] - 0.1)
    gust = {"disturbances[1].start_s": {"distribution": "uniform", "low": 0.2, "high": 0.3}}
    genv = QuadManipEnv("Hover", scenario="paper_gust", randomize=gust, duration_s=1.0)
    calm = QuadManipEnv("Hover", scenario="paper_gust", duration_s=1.0)  # its gusts at 30+ s
    g, _ = _episode(genv, lambda k: np.zeros(7))
    c, _ = _episode(calm, lambda k: np.zeros(7))
    (d,) = genv.scenario.disturbances  # the push at 30 s is past the episode: dropped
    assert 0.2 <= d.start_s <= 0.3 and d.force_world_N == (0.0, 1.5, 0.0)
    assert calm.scenario.disturbances == ()
    np.testing.assert_array_equal(g.q[g.t_s < 0.2], c.q[c.t_s < 0.2])  # the same episode
    n = min(g.n_samples, c.n_samples)  # (the gust may make the stop rule end it early)
    push = g.q[:n, 1] - c.q[:n, 1]  # y [m]: the 1.5 N gust along world y pushes it along y
    assert push[-1] > 0.05


_ACTION_LEVEL_RUNS = """
import sys
import numpy as np
from quadmanip import kernels
from quadmanip.envs import QuadManipEnv
assert kernels.ACTIVE == sys.argv[2], kernels.ACTIVE
out = {}
for level in ("residual", "wrench", "rotor_speeds"):
    env = QuadManipEnv("ArmSwing", action_level=level, duration_s=1.2)
    env.reset(seed=3)
    k = 0
    while True:
        a = 0.2 * np.sin(0.3 * k + np.arange(7))
        if level == "wrench":
            a[0] += 2.0 * 0.79 * 9.81 / (4 * 5.87e-6 * 700.0**2) - 1.0  # about hover thrust
        if level == "rotor_speeds":
            a[0:4] = 0.5 * a[0:4] + 2.0 * 574.0 / 700.0 - 1.0  # about hover speed
        a[4:7] *= 0.01
        _, _, term, trunc, _ = env.step(a)
        k += 1
        if term or trunc:
            break
    r = env.episode_result()
    out[level + "/q"], out[level + "/v"] = r.q, r.v
    out[level + "/speed"] = r.rotor_speed_rad_s
np.savez(sys.argv[1], **out)
"""


@pytest.mark.slow
def test_each_action_level_flies_the_same_on_both_kernel_paths(tmp_path):
    """An agent's command goes through the same kernels compiled and in plain Python: the
    three levels' episodes agree to 1e-10 (relative to max(1, |value|))."""
    import os
    import subprocess
    import sys

    paths = {}
    for path in ("fast", "pure"):
        out = tmp_path / f"{path}.npz"
        env = {**os.environ, "QUADMANIP_KERNELS": path}
        done = subprocess.run([sys.executable, "-c", _ACTION_LEVEL_RUNS, str(out), path],
                              env=env, capture_output=True, text=True, timeout=1800)
        assert done.returncode == 0, done.stderr[-3000:]
        paths[path] = dict(np.load(out))
    fast, pure = paths["fast"], paths["pure"]
    assert set(fast) == set(pure) and len(fast) == 9
    for key in fast:
        assert fast[key].shape == pure[key].shape and fast[key].shape[0] >= 50, key
        scale = np.maximum(1.0, np.abs(fast[key]))
        assert np.all(np.abs(fast[key] - pure[key]) <= 1e-10 * scale), key
    assert np.ptp(fast["rotor_speeds/speed"]) > 10.0  # the agent's speeds did change
