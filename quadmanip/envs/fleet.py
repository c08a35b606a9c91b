"""N episodes of one task on one engine session: what both environments step.

:class:`Fleet` holds a :class:`~quadmanip.engine.Session` of N built vehicles (N = 1 for the
single environment) and, per control period: writes the agents' actions into the engine's
rows (the ``action`` of :data:`quadmanip.engine.paper_step.X`, read by
:func:`~quadmanip.engine.paper_step.agent_command` inside the compiled step), takes the
period's physics steps over all vehicles at once, and reads the observations, rewards and
episode ends. An episode that ends is replaced in its row (:meth:`restart`,
:meth:`~quadmanip.engine.Session.restart`) while the others fly on: each row keeps its own
clock.

The observation (float64, :data:`OBSERVATION`): the exact state, as an agent reads it
(:func:`~quadmanip.engine.step.observe_all`; the sensor noise of a noisy scenario acts on the
built-in controller only), relative to the reference in force at the next step.
"""

from __future__ import annotations

import math

import numpy as np

from ..engine import Session, VehicleBuilder
from ..engine import paper_step as ps
from ..engine.step import STATE_OBSERVATION_SIZE, observe_all
from ..model import QuadManipModel
from ..urdf import END_EFFECTOR_FRAME
from .tasks import BASE_SIGMA_M, EnvError, Task

__all__ = ["ACTION_LEVELS", "OBSERVATION", "Fleet"]

ACTION_LEVELS = {
    "residual": ps.ACTION_RESIDUAL,
    "wrench": ps.ACTION_WRENCH,
    "rotor_speeds": ps.ACTION_ROTOR_SPEEDS,
}
"""What an action in ``[-1, 1]⁷`` commands (its map to physical units: :meth:`Fleet.scale`):

* ``residual``: added to the built-in controller's command: collective thrust u ± 10 % of the
  rotors' full thrust [N] (1.15 N on the paper's vehicle), body torque Γ ± 5 % of the
  attitude law's bound [N·m] (0.020, 0.020, 0.0077 N·m), arm torques ± 1 % of the servos'
  effort limits [N·m] (0.02 N·m: the servos hold the light arm with a few hundredths of a
  N·m, and a larger constant torque bends it by tenths of a radian);
* ``wrench``: in its place: u ∈ [0, full thrust] [N], Γ within ± the attitude law's bound
  [N·m] (the mixer allocates them), arm torques within ± the effort limits [N·m];
* ``rotor_speeds``: the four rotor speed set points ∈ [0, ω_max] [rad/s] (past the mixer;
  the motor lag, if any, follows), arm torques within ± the effort limits [N·m].
"""

OBSERVATION = (
    ("position_error_world_m", 3), ("velocity_world_m_s", 3), ("quat_wxyz", 4),
    ("rate_body_rad_s", 3), ("arm_angle_error_rad", 3), ("arm_rates_rad_s", 3),
    ("load_mass_estimate_kg", 1),
)
"""The observation's fields in order (name with unit and frame, size): position less the
reference position (world) [m], velocity (world) [m/s], attitude quaternion (w ≥ 0), body rate
[rad/s], arm angles less the reference's arm targets [rad], arm rates [rad/s], the built-in
controller's load estimate [kg]; the ``Reach`` task adds ``end_effector_error_world_m`` (3):
the end effector's position less the target [m] (world)."""

OBSERVATION_SIZE = sum(size for _, size in OBSERVATION)

RECORDED_PERIODS = 100_000
"""Most samples a recorded episode keeps (1000 s at the default 10 ms period; about 80 MB)."""


class Fleet:
    """N episodes of ``task``; see the module docstring.

    Args:
        task: The :class:`~quadmanip.envs.tasks.Task`.
        n: Number of vehicles (rows).
        action_level: A key of :data:`ACTION_LEVELS`.
        control_period_s: Time [s] an action is held; a whole number of the scenario's steps.
        duration_s: An episode's length [s] (its truncation); a whole number of periods.
        base: The base :class:`~quadmanip.scenario.Scenario`.
        draws: The checked draws (:meth:`Task.check_draws`).
        params, config: The vehicle and the built-in controller's gains.
        record: Whether the engine records each row every control period (the single
            environment's episode, :meth:`episode_result`; every few periods for an episode
            of more than :data:`RECORDED_PERIODS`); off, a row records one sample.
        n_threads: Threads of ``pin.abaInParallel``.
    """

    def __init__(self, task: Task, n: int, *, action_level: str, control_period_s: float,
                 duration_s: float, base, draws, params, config, record: bool,
                 n_threads: int = 1) -> None:
        if action_level not in ACTION_LEVELS:
            raise EnvError(f"action_level must be one of {sorted(ACTION_LEVELS)}; got "
                           f"{action_level!r}")
        self.task, self.n = task, int(n)
        self.level = ACTION_LEVELS[action_level]
        dt = base.dt_s
        period = _whole(control_period_s, dt, "control_period_s", f"the scenario's step {dt} s")
        episode = _whole(duration_s, period * dt, "duration_s",
                         f"the control period {period * dt:g} s")
        self.steps_per_period = period
        self.periods_per_episode = episode
        self.duration_s = episode * period * dt
        self.base, self.draws = base, draws
        # every control period, at most RECORDED_PERIODS samples an episode (else every few)
        every = period * max(1, math.ceil(episode / RECORDED_PERIODS))
        self.record_every = every if record else episode * period
        self.params, self.config = params, config
        self.n_threads = int(n_threads)
        self.builder = VehicleBuilder(params)
        self.model = QuadManipModel.from_params(params)  # kinematics of the observations
        omega_max = params.rotors.max_speed_rad_s
        thrust_max = params.rotors.max_thrust_N
        effort = np.asarray(params.arm.joint_effort_limit_Nm, dtype=float)
        gamma = np.asarray(config.attitude.outer_limit_Nm, dtype=float)
        if self.level == ps.ACTION_RESIDUAL:
            self.offset = np.zeros(7)
            self.gain = np.concatenate([[0.1 * thrust_max], 0.05 * gamma, 0.01 * effort])
        elif self.level == ps.ACTION_WRENCH:
            self.offset = np.concatenate([[0.5 * thrust_max], np.zeros(6)])
            self.gain = np.concatenate([[0.5 * thrust_max], gamma, effort])
        else:
            self.offset = np.concatenate([np.full(4, 0.5 * omega_max), np.zeros(3)])
            self.gain = np.concatenate([np.full(4, 0.5 * omega_max), effort])
        self.obs_size = OBSERVATION_SIZE + (3 if task.reach else 0)
        self.session: Session | None = None
        self.scenarios: list = [None] * self.n
        self.targets = np.zeros((self.n, 3))  # end-effector targets [m] (world; Reach)
        self.periods = np.zeros(self.n, dtype=np.int64)  # periods flown in each episode
        self._rows = np.arange(self.n, dtype=np.int64)
        self._state = np.zeros((self.n, STATE_OBSERVATION_SIZE))
        self._renderer = None

    # ------------------------------------------------------------------ episodes
    def scale(self, actions: np.ndarray) -> np.ndarray:
        """Actions in ``[-1, 1]⁷`` (clipped to it) → physical commands (:data:`ACTION_LEVELS`)."""
        return self.offset + self.gain * np.clip(actions, -1.0, 1.0)

    def build(self, scenarios) -> list:
        """Engine vehicles of ``scenarios`` that read this fleet's actions (its builder, its
        gains, its action level)."""
        try:
            vehicles = self.builder.build(scenarios, [self.config] * len(scenarios))
        except ValueError as exc:
            raise EnvError(f"the episode's scenario cannot fly: {exc}") from None
        for veh in vehicles:
            veh.p[ps.P_ACTION_LEVEL] = self.level
        return vehicles

    def _vehicle(self, rng: np.random.Generator, row: int):
        scenario, angles = self.task.episode(self.base, self.draws, rng, self.duration_s,
                                             self.record_every)
        [veh] = self.build([scenario])
        self.scenarios[row] = scenario
        if angles is not None:  # the end effector at the set point, level, at those angles
            q = self.model.configuration(scenario.pd_world_m, (1.0, 0.0, 0.0, 0.0), angles)
            self.targets[row] = self.model.frame_position_world(q, END_EFFECTOR_FRAME)
        self.periods[row] = 0
        return veh

    def reset(self, rngs) -> np.ndarray:
        """New episodes in every row, one generator per row; returns the observations."""
        if self.session is not None:
            self.session.close()
        vehicles = [self._vehicle(rng, row) for row, rng in enumerate(rngs)]
        self.session = Session(vehicles, n_threads=self.n_threads)
        return self.observe()

    def restart(self, rows, rngs) -> None:
        """New episodes in ``rows`` (one generator each), from the session's next step."""
        session = self.session
        for row, rng in zip(rows, rngs, strict=True):
            session.restart(int(row), self._vehicle(rng, int(row)))

    def close(self) -> None:
        if self.session is not None:
            self.session.close()
            self.session = None
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    # ------------------------------------------------------------------ stepping
    def step(self, actions: np.ndarray, restart_rows=(), rngs=()):
        """Hold ``actions`` ((N, 7) in ``[-1, 1]``) over one control period of the rows that
        still fly, then start new episodes in ``restart_rows`` (rows whose episode ended
        before this period, one generator each in ``rngs``: :meth:`restart`); returns
        ``(observation, reward, terminated, truncated)`` of every row (a restarted row: its
        new episode's first observation, reward 0). ``terminated``: the row's vehicle was
        stopped by its scenario's stop rule in this period; ``truncated``: its episode
        reached its duration."""
        session = self.session
        d = session.data
        active_before = set(session.active)
        live = np.array(sorted(active_before), dtype=np.int64)
        if len(live):
            d.x[live, ps.X_ACTION:ps.X_ACTION + 7] = self.scale(np.asarray(actions)[live])
        for _ in range(self.steps_per_period):
            if not session.step():
                break
        self.periods[live] += 1
        ended = active_before - set(session.active)
        terminated = np.zeros(self.n, dtype=bool)
        truncated = np.zeros(self.n, dtype=bool)
        for row in ended:
            if session.vehicles[row].diagnostic is not None:
                terminated[row] = True
            else:
                truncated[row] = True
        if len(restart_rows):
            self.restart(restart_rows, rngs)
        obs = self.observe(terminated)
        reward = np.zeros(self.n)
        reward[live] = self.reward(obs)[live]
        return obs, reward, terminated, truncated

    # ------------------------------------------------------------------ observations
    def observe(self, stopped=None) -> np.ndarray:
        """The observation of every row (:data:`OBSERVATION`); a row in ``stopped`` reads its
        vehicle's last good state (the stop rule's)."""
        session = self.session
        d = session.data
        q, v = d.q, d.v
        if stopped is not None and stopped.any():
            q, v = q.copy(), v.copy()
            for row in np.flatnonzero(stopped):
                veh = session.vehicles[row]
                q[row], v[row] = veh.final_q, veh.final_v
        state = self._state
        observe_all(q, v, self._rows, state)
        obs = np.empty((self.n, self.obs_size))
        obs[:, 0:3] = state[:, 0:3] - d.ref_next
        obs[:, 3:13] = state[:, 3:13]
        obs[:, 6:10] *= np.where(state[:, 6:7] < 0.0, -1.0, 1.0)  # w >= 0
        obs[:, 13:16] = state[:, 13:16] - d.ref[:, 4:7]
        obs[:, 16:19] = state[:, 16:19]
        obs[:, 19] = d.x[:, ps.X_LOAD]
        if self.task.reach:
            ee = np.array([self.model.frame_position_world(q[row], END_EFFECTOR_FRAME)
                           for row in range(self.n)])
            obs[:, 20:23] = ee - self.targets
        return obs

    def reward(self, obs: np.ndarray) -> np.ndarray:
        """The task's reward of each row (:meth:`Task.reward` of the position error; for
        ``Reach``, the mean of the base's and the end effector's)."""
        if self.task.reach:
            return 0.5 * (self.task.reward(obs[:, 0:3], BASE_SIGMA_M)
                          + self.task.reward(obs[:, 20:23]))
        return self.task.reward(obs[:, 0:3])

    def render_frame(self, row: int = 0, t_s: float | None = None) -> np.ndarray:
        """An image of row ``row``'s vehicle (``rgb_array``: its last good state once the
        stop rule stopped it), with its reference and, for ``Reach``, its target
        (:class:`~quadmanip.visualization.snapshot.SnapshotRenderer`)."""
        if self._renderer is None:
            from ..visualization.snapshot import SnapshotRenderer

            self._renderer = SnapshotRenderer(self.model)
        d = self.session.data
        veh = self.session.vehicles[row]
        q = veh.final_q if veh.diagnostic is not None else d.q[row]
        target = self.targets[row] if self.task.reach else None
        return self._renderer.render(q, reference_world_m=d.ref_next[row],
                                     target_world_m=target, t_s=t_s)

    def episode_result(self, row: int = 0):
        """The :class:`~quadmanip.results.SimulationResult` of row ``row``'s episode once it
        ended (:meth:`~quadmanip.engine.Session.log_of`)."""
        return self.session.log_of(row)


def _whole(value, unit: float, what: str, accepted: str) -> int:
    """``value / unit`` as a whole number ≥ 1, else :class:`EnvError`."""
    try:
        if isinstance(value, bool):
            raise TypeError
        ratio = float(value) / unit
    except (TypeError, ValueError):
        raise EnvError(f"{what} must be a number [s]; got {value!r}") from None
    count = round(ratio) if math.isfinite(ratio) else 0
    if count < 1 or abs(ratio - count) > 1e-9 * max(1.0, abs(ratio)):
        raise EnvError(f"{what} must be a positive whole multiple of {accepted}; got "
                       f"{value!r}")
    return count
