"""Many scenarios flown at once: the closed loop of :func:`quadmanip.simulate` over a batch.

:func:`simulate_batch` flies N scenarios (each with its own initial state, load, gains, arm
targets, waypoints, pushes, load changes and rotor faults) in one loop over time and returns
one :class:`~quadmanip.results.SimulationResult` per scenario, equal to what
``quadmanip.simulate`` returns for that scenario alone (to round-off; tested to 1e-9).

What is shared and what is per vehicle:

* the plant is one :class:`~quadmanip.batch.BatchPlant` (RKMK4, ``abaInParallel``);
* the control laws are those of :mod:`quadmanip.control`, called once per group of vehicles
  that share their gains (they broadcast over the batch axis): the position law, the desired
  attitude and thrust, the attitude law (eq. 20);
* what needs a vehicle's own Pinocchio model stays per vehicle and calls the same code as the
  single run: the estimated first moment and Γ̂arm (:class:`FlightController`'s model), the
  arm servo (:class:`ArmServo`), the load estimator and its bumpless switch, the mixer's
  saturated allocations, and the divergence test (:func:`quadmanip.results.divergence_cause`);
* events are looked up per vehicle only when one of its event times is near.

A vehicle that diverges is stopped and diagnosed on its own (its result is truncated as in
``simulate``); the others fly on. Logs keep one step in ``record_every`` of each scenario.
Not modelled here (refused with :class:`~quadmanip.errors.ScenarioError`): sensor noise, motor
lag, the semi-implicit Euler integrator, a pivot root, different time steps in one batch.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence

import numpy as np

from ..closed_loop import StepLog
from ..control.attitude import attitude_torque
from ..control.flight import FlightReference, FlightState
from ..control.position import desired_attitude_and_thrust, position_acceleration
from ..errors import ParameterError, ScenarioError
from ..estimation.thrust_average import ThrustAverageEstimator
from ..interfaces import Measurement
from ..load_dependent import gamma_arm
from ..model import QuadManipModel
from ..params import VehicleParams
from ..results import ControlLimits, DivergenceDiagnostic, SeriesLayout, SimulationResult
from ..results import divergence_cause as _divergence_cause
from ..rotors import Mixer
from ..scenario import Scenario
from ..simulation import (
    ControllerConfig,
    check_certified_loads,
    initial_configuration,
    paper_controller,
)
from .plant import BatchInput, BatchPlant, rows_times_matrix_t

__all__ = ["simulate_batch", "batch_supports"]

_EVENT_LOOKAHEAD_S = 1e-6  # re-query a vehicle's events from this long before an event time


def batch_supports(scenario: Scenario, config: ControllerConfig | None = None) -> str | None:
    """``None`` if :func:`simulate_batch` flies this scenario, else why not (one line)."""
    config = config or ControllerConfig()
    if scenario.noise.enabled:
        return "sensor noise is not modelled by the batched loop"
    if config.motor_time_constant_s is not None:
        return "motor lag is not modelled by the batched loop"
    if scenario.integrator != "rkmk4":
        return f"the batched loop integrates with rkmk4 only; got {scenario.integrator!r}"
    if getattr(scenario, "controller", "paper") != "paper":
        return f"the batched loop flies the paper's controller only; got {scenario.controller!r}"
    if getattr(scenario, "plant", "free_flyer") != "free_flyer":
        return f"the batched loop flies the free flyer only; got plant {scenario.plant!r}"
    return None


def _event_times(sc: Scenario) -> np.ndarray:
    """Times [s] at which a scenario's references, forces, load or rotors may change."""
    times = [w.time_s for w in sc.waypoints] + [a.time_s for a in sc.arm_targets]
    times += [d.start_s for d in sc.disturbances] + [d.end_s for d in sc.disturbances]
    times += [c.time_s for c in sc.load_mass_changes] + [f.time_s for f in sc.rotor_faults]
    return np.array(sorted(set(times)) + [math.inf])


class _Vehicle:
    """Everything one vehicle owns: its scenario, controllers, states, result, event cursor."""

    def __init__(self, index, scenario, config, model, layout, params, true_models):
        self.index = index
        self.scenario = scenario
        self.config = config
        try:
            self.config_key = hash(config)
        except TypeError:  # pragma: no cover - configurations are frozen dataclasses
            self.config_key = id(config)
        check_certified_loads(scenario, config.certified_load_range_kg)
        scenario.check_arm_limits(model.arm_joint_limits_rad)
        controller = paper_controller(model, scenario, config, params)  # as simulate builds it
        self.flight, self.servo = controller.flight, controller.arm_servo
        self.estimator = None
        if scenario.estimate_load:
            self.estimator = ThrustAverageEstimator(
                (scenario.estimator_window_start_s, scenario.estimator_window_end_s),
                scenario.switch_time_s,
                self.flight.mass_without_load_kg,
                model.gravity_m_s2,
            )
        self.true_models = true_models
        self.result = SimulationResult.allocate(
            scenario,
            layout,
            limits=ControlLimits(config.attitude.outer_limit_Nm, params.rotors.max_thrust_N),
        )
        self.q, self.v = initial_configuration(model, scenario)
        self.load_est = scenario.load_mass_estimate_initial_kg
        self.flight_state = self.flight.initial_state(self.load_est)
        self.servo_state = self.servo.initial_state(self.q, self.load_est)
        self.est_state = self.estimator.initial_state() if self.estimator is not None else None
        self.switched = False
        self.n_recorded = 0
        self.diagnostic = None
        self.t_good = 0.0
        self.times = _event_times(scenario)
        self.cursor = 0
        self.query(0.0)

    def query(self, t: float) -> None:
        sc = self.scenario
        ref = sc.reference_at(t)
        self.pd, self.yaw = ref.position_world_m, ref.yaw_rad
        self.arm_target = sc.arm_target_at(t)
        self.forces = tuple(d.to_external_force() for d in sc.active_disturbances(t))
        self.factors = sc.rotor_thrust_factors_at(t) if sc.rotor_faults else None
        self.load_now = sc.load_mass_at(t)

    def maybe_query(self, t: float) -> None:
        """Look the events up again when ``t`` is near one of this vehicle's event times."""
        if t >= self.times[self.cursor] - _EVENT_LOOKAHEAD_S:
            self.query(t)
            while t > self.times[self.cursor] + _EVENT_LOOKAHEAD_S:
                self.cursor += 1

    def true_model(self, mass_kg: float) -> QuadManipModel:
        model = self.true_models.get(mass_kg)
        if model is None:
            model = self.true_models[None].copy()
            model.set_load_mass(mass_kg)
            self.true_models[mass_kg] = model
        return model


def _measure_world_velocity(quat_xyzw: np.ndarray, lin_body: np.ndarray) -> np.ndarray:
    """R(q) v for each row, written as :func:`quadmanip.control.flight.measure` writes it."""
    x, y, z, w = (quat_xyzw[:, i] for i in range(4))
    vx, vy, vz = (lin_body[:, i] for i in range(3))
    return np.stack(
        [
            (1 - 2 * (y * y + z * z)) * vx + 2 * (x * y - w * z) * vy + 2 * (x * z + w * y) * vz,
            2 * (x * y + w * z) * vx + (1 - 2 * (x * x + z * z)) * vy + 2 * (y * z - w * x) * vz,
            2 * (x * z - w * y) * vx + 2 * (y * z + w * x) * vy + (1 - 2 * (x * x + y * y)) * vz,
        ],
        axis=1,
    )


def simulate_batch(
    scenarios: Sequence[Scenario],
    config: ControllerConfig | Sequence[ControllerConfig] | None = None,
    params: VehicleParams | None = None,
    *,
    n_threads: int = 1,
    progress: bool = False,
) -> list[SimulationResult]:
    """Fly every scenario at once; one result per scenario, as ``simulate`` gives it.

    Args:
        scenarios: The scenarios (same ``dt_s``; durations may differ).
        config: One controller configuration for all, or one per scenario (default: the
            paper's gains).
        params: The vehicle (default: the paper's vehicle).
        n_threads: Threads of ``pin.abaInParallel``.
        progress: Show a progress bar over the time steps.

    Raises :class:`ScenarioError` for a scenario this loop does not model
    (:func:`batch_supports`) or for mixed time steps, and what ``simulate`` raises for a bad
    scenario (e.g. a load outside the certified range) before anything flies.
    """
    if isinstance(scenarios, (str, bytes, Scenario)) or not hasattr(scenarios, "__iter__"):
        raise ScenarioError(
            f"scenarios must be a non-empty sequence of Scenario; got {scenarios!r}"
        )
    from ..scenario_bounds import BOUNDS

    threads = BOUNDS["simulate_batch.n_threads"]
    if (not isinstance(n_threads, int) or isinstance(n_threads, bool)
            or not threads.lo <= n_threads <= threads.hi):  # fmt: skip
        raise ParameterError(
            f"n_threads = {n_threads!r} is not accepted: expected an integer number of "
            f"threads in [{int(threads.lo)}, {int(threads.hi)}]"
        )
    scenarios = list(scenarios)
    if not scenarios or not all(isinstance(s, Scenario) for s in scenarios):
        raise ScenarioError(
            f"scenarios must be a non-empty sequence of Scenario; got {scenarios!r}"
        )
    n = len(scenarios)
    if config is None or isinstance(config, ControllerConfig):
        configs = [config or ControllerConfig()] * n
    else:
        configs = list(config)
        if len(configs) != n or not all(isinstance(c, ControllerConfig) for c in configs):
            raise ScenarioError(
                f"config must be a ControllerConfig or one per scenario ({n}); got {config!r}"
            )
    for i, (sc, cfg) in enumerate(zip(scenarios, configs, strict=True)):
        why = batch_supports(sc, cfg)
        if why is not None:
            raise ScenarioError(f"scenario {i} ({sc.name!r}): {why}; use quadmanip.simulate")
    dts = {s.dt_s for s in scenarios}
    if len(dts) != 1:
        raise ScenarioError(f"every scenario of a batch needs the same dt_s; got {sorted(dts)}")
    dt = dts.pop()
    params = params or VehicleParams()
    model = QuadManipModel.from_params(params)
    layout = SeriesLayout.from_state_layout(model.layout)
    lay = model.layout
    true_models: dict = {None: model}
    vehicles = [
        _Vehicle(i, sc, cfg, model, layout, params, true_models)
        for i, (sc, cfg) in enumerate(zip(scenarios, configs, strict=True))
    ]
    plant = BatchPlant(model, params.rotors, n_threads=n_threads)
    mixers = {m: Mixer(params.rotors, m) for m in {s.allocation for s in scenarios}}
    g = model.gravity_m_s2
    n_steps = np.array([s.n_steps for s in scenarios])
    every = np.array([s.record_every for s in scenarios])
    b = params.rotors.thrust_coefficient_N_s2
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=int(n_steps.max()), desc=f"{n} flights", unit="step", leave=False)
    active = list(range(n))
    wall_start = time.perf_counter()
    try:
        for k in range(int(n_steps.max())):
            active = [i for i in active if k < n_steps[i]]
            if not active:
                break
            t = k * dt
            vs = [vehicles[i] for i in active]
            for veh in vs:
                veh.t_good = t
                veh.maybe_query(t)
            q = np.array([veh.q for veh in vs])
            v = np.array([veh.v for veh in vs])
            _step(vs, q, v, t, k, dt, every, plant, mixers, lay, layout, g, b)
            active = [veh.index for veh in vs if veh.diagnostic is None]
            if bar is not None and (k % 1000 == 999):
                bar.update(k + 1 - bar.n)
    finally:
        if bar is not None:
            bar.close()
    wall = time.perf_counter() - wall_start
    results = []
    for veh in vehicles:
        result = veh.result
        if veh.diagnostic is not None:
            result = result.truncated(veh.n_recorded)
            result.diagnostic = veh.diagnostic
            result.final_t_s = veh.t_good
        else:
            result.final_t_s = veh.scenario.n_steps * dt
        result.final_q = np.array(veh.q, dtype=float)
        result.final_v = np.array(veh.v, dtype=float)
        result.wall_time_s = wall / n  # the batch's wall time, shared out
        results.append(result)
    return results


def _step(vs, q, v, t, k, dt, every, plant, mixers, lay, layout, g, b) -> None:
    """One closed-loop step of the vehicles ``vs`` (states ``q``, ``v``), as ClosedLoop.step."""
    m = len(vs)
    quat_xyzw = q[:, lay.base_quat_xyzw]
    quat_wxyz = np.concatenate([quat_xyzw[:, 3:4], quat_xyzw[:, :3]], axis=1)
    position = q[:, lay.base_position]
    velocity = _measure_world_velocity(quat_xyzw, v[:, lay.base_linear_velocity])
    rate = v[:, lay.base_angular_velocity]
    arm_angles = q[:, lay.arm_q]
    pd = np.array([veh.pd for veh in vs])
    yaw = np.array([veh.yaw for veh in vs])
    error = position - pd
    integral = np.array([veh.flight_state.position_integral_m_s for veh in vs])
    load_hat = [veh.flight_state.load_mass_estimate_kg for veh in vs]
    mass_hat = np.array(
        [veh.flight.vehicle.total_mass_kg(mh) for veh, mh in zip(vs, load_hat, strict=True)]
    )
    thrust = np.empty(m)
    torque = np.empty((m, 3))
    qd = np.empty((m, 4))
    accel = np.empty((m, 3))
    gamma_hat = np.zeros((m, 3))
    s_hat = np.empty((m, 3))
    clamped = np.empty(m, dtype=bool)
    flags_in = np.empty((m, 3), dtype=bool)
    flags_out = np.empty((m, 3), dtype=bool)
    flags_pos = np.empty((m, 3), dtype=bool)
    groups: dict = {}
    for j, veh in enumerate(vs):
        groups.setdefault(veh.config_key, []).append(j)
    for rows in groups.values():
        rows = np.array(rows)
        fc = vs[rows[0]].flight
        pos = position_acceleration(fc.position_gains, integral[rows], error[rows], velocity[rows])
        ta = desired_attitude_and_thrust(
            pos.accel_m_s2, yaw[rows], mass_hat[rows], fc.thrust_max_N, fc.gravity_m_s2,
            fc.thrust_min_N,
        )  # fmt: skip
        thrust[rows] = ta.thrust_N
        qd[rows] = ta.quat_desired_wxyz
        accel[rows] = pos.accel_m_s2
        clamped[rows] = ta.thrust_clamped
        flags_pos[rows] = pos.saturated
        for j in rows:
            fl = vs[j].flight
            s_hat[j] = fl.vehicle.first_moment(arm_angles[j], load_hat[j])
            if fl.gamma_arm_feedforward:
                gamma_hat[j] = gamma_arm(
                    s_hat[j], float(mass_hat[j]), fl.gravity_m_s2, float(thrust[j]),
                    quat_wxyz[j], fl.gamma_arm_form,
                )  # fmt: skip
        att = attitude_torque(fc.attitude_gains, quat_wxyz[rows], qd[rows], rate[rows],
                              gamma_hat[rows])  # fmt: skip
        torque[rows] = att.torque_body_Nm
        flags_in[rows] = att.inner_saturated
        flags_out[rows] = att.outer_saturated
    integral_next = np.where(clamped[:, None], integral, integral + dt * error)
    arm_torque = np.empty((m, 3))
    arm_ref = np.empty((m, 3))
    arm_sat = np.empty((m, 3), dtype=bool)
    load_est_used = np.empty(m)
    for j, veh in enumerate(vs):
        load_est_used[j] = veh.flight_state.load_mass_estimate_kg
        flight_state = FlightState(integral_next[j], veh.flight_state.load_mass_estimate_kg)
        # The servo computes with the estimate of this step; a new one is used from the next.
        arm, servo_state = veh.servo.compute(veh.servo_state, q[j], v[j], veh.arm_target, dt)
        if veh.estimator is not None:
            meas = Measurement(
                position[j], velocity[j], quat_wxyz[j], rate[j], arm_angles[j], v[j, lay.arm_v]
            )
            veh.est_state = veh.estimator.update(veh.est_state, k * dt, float(thrust[j]), meas)
            estimate = veh.estimator.estimate(veh.est_state)
            if estimate is not None and (not veh.switched or estimate != load_hat[j]):
                flight_state = veh.flight.switch_load_estimate_measured(
                    flight_state, estimate, meas, FlightReference(veh.pd, veh.yaw)
                )
                servo_state = veh.servo.switch_load_estimate(servo_state, estimate)
                veh.switched = True
        veh.servo_state = servo_state
        veh.flight_state = flight_state
        arm_torque[j] = arm.torque_Nm
        arm_ref[j] = arm.reference_rad
        arm_sat[j] = arm.saturated
    # Rotors: the mixer of each vehicle's allocation; a saturated demand goes through
    # Mixer.allocate itself (the same code as the single run).
    demand = np.concatenate([thrust[:, None], torque], axis=1)
    sq = np.empty((m, 4))
    rotor_sat = np.zeros((m, 4), dtype=bool)
    for method, mixer in mixers.items():
        rows = [j for j, veh in enumerate(vs) if veh.scenario.allocation == method]
        if not rows:
            continue
        raw = rows_times_matrix_t(demand[rows], mixer.inverse)  # Mixer.unclipped, per row
        tol = 1e-12 * mixer.speed_sq_max
        sat = (raw < -tol) | (raw > mixer.speed_sq_max + tol)
        sq[rows] = np.clip(raw, 0.0, mixer.speed_sq_max)
        for r, j in enumerate(rows):
            if sat[r].any() and np.all(np.isfinite(demand[j])):
                out = mixer.allocate(demand[j])
                sq[j] = out.speed_sq_rad2_s2
                rotor_sat[j] = out.saturated
    speed = np.sqrt(sq)
    factors = np.array([veh.factors if veh.factors is not None else np.ones(4) for veh in vs])
    has_fault = np.array([veh.factors is not None for veh in vs])
    mixer0 = next(iter(mixers.values()))
    applied = rows_times_matrix_t(  # Mixer.wrench, per row
        np.where(has_fault[:, None], speed * speed * factors, sq), mixer0.matrix
    )
    # Vehicles whose commands are not finite stop here, diagnosed (simulate stops them too).
    finite = np.all(np.isfinite(speed), axis=1) & np.all(np.isfinite(arm_torque), axis=1)
    for j in np.flatnonzero(~finite):
        veh = vs[j]
        veh.diagnostic = DivergenceDiagnostic(
            t, f"StateError: non-finite command at t = {t:.6g} s", q[j], v[j]
        )
    rows = np.flatnonzero(finite)
    if rows.size == 0:
        return
    forces = [vs[j].forces for j in rows]
    inp = BatchInput(
        speed[rows],
        arm_torque[rows],
        factors[rows] if has_fault[rows].any() else None,
        forces if any(forces) else None,
    )
    loads = np.array([vs[j].load_now for j in rows])
    q_next, v_next = plant.step(q[rows], v[rows], inp, dt, loads)
    for j in rows:
        veh = vs[j]
        if k % every[veh.index] == 0:
            true_model = veh.true_model(veh.load_now)
            s_true = true_model.arm_first_moment(q[j, lay.arm_q])
            gamma_true = true_model.gamma_arm_from_first_moment(
                s_true, thrust_N=float(applied[j, 0])
            )
            log = StepLog({
                "time_s": k * dt, "thrust_cmd_N": float(thrust[j]), "torque_cmd_Nm": torque[j],
                "thrust_applied_N": float(applied[j, 0]), "torque_applied_Nm": applied[j, 1:4],
                "rotor_speed_rad_s": speed[j], "rotor_saturated": rotor_sat[j],
                "quat_desired_wxyz": qd[j], "accel_cmd_m_s2": accel[j],
                "gamma_arm_hat_Nm": gamma_hat[j], "gamma_arm_true_Nm": gamma_true,
                "first_moment_hat_kg_m": s_hat[j], "first_moment_true_kg_m": s_true,
                "com_offset_true_m": s_true / true_model.arm_mass_kg,
                "load_mass_estimate_kg": load_est_used[j],
                "attitude_inner_saturated": flags_in[j],
                "attitude_outer_saturated": flags_out[j], "position_saturated": flags_pos[j],
                "thrust_clamped": bool(clamped[j]), "arm_torque_Nm": arm_torque[j],
                "arm_reference_rad": arm_ref[j], "arm_torque_saturated": arm_sat[j],
            })  # fmt: skip
            veh.result.record(veh.n_recorded, t, q[j], v[j], log, veh.load_now)
            veh.n_recorded += 1
    # Divergence: a cheap vectorised screen, then the runner's own test for the candidates.
    qn, vn = q_next, v_next
    bad_finite = ~(np.all(np.isfinite(qn), axis=1) & np.all(np.isfinite(vn), axis=1))
    x, y = qn[:, lay.base_quat_xyzw.start], qn[:, lay.base_quat_xyzw.start + 1]
    r22 = 1.0 - 2.0 * (x * x + y * y)
    max_tilt = np.array([vs[j].scenario.max_tilt_deg for j in rows])
    tilt_candidate = r22 < np.cos(np.radians(np.minimum(max_tilt, 180.0))) + 1e-9
    pd_rows = np.array([vs[j].pd for j in rows])
    dist = np.sqrt(np.sum((qn[:, lay.base_position] - pd_rows) ** 2, axis=1))
    max_dist = np.array([vs[j].scenario.max_distance_m for j in rows])
    event_soon = np.array([vs[j].times[vs[j].cursor] <= t + 2 * dt for j in rows])
    candidates = bad_finite | tilt_candidate | (dist > 0.5 * max_dist) | event_soon
    t_next = t + dt
    for r, j in enumerate(rows):
        veh = vs[j]
        if candidates[r]:
            cause = _divergence_cause(veh.scenario, layout, t_next, qn[r], vn[r])
            if cause is not None:
                veh.diagnostic = DivergenceDiagnostic(t_next, cause, q[j], v[j])
                continue
        veh.q, veh.v = qn[r], vn[r]
