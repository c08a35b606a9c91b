"""Play a :class:`~quadmanip.scenario.Scenario` through the closed loop.

:func:`build_closed_loop` wires plant, flight controller, arm servo and estimator from a
scenario, a vehicle and a controller configuration; :func:`simulate` steps it, applies the
scenario's events (arm targets, pushes, load changes, rotor faults, sensor noise), watches for
divergence and returns a :class:`~quadmanip.results.SimulationResult`. Plotting and animation
read that result; they never run the simulation.

The plant is Pinocchio's by default; any object with the :class:`~quadmanip.plant.Plant`
interface (``model``, ``rotors``, ``step``) can be given through ``plant_factory``, e.g.
:class:`quadmanip.mujoco_plant.MujocoPlant` for a cross-check.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np

from . import quaternion as quat
from .closed_loop import ClosedLoop, LoopReference
from .control.arm_servo import ArmServo, ArmServoGains
from .control.attitude import AttitudeGains
from .control.certifier import DEFAULT_LOAD_RANGE_KG
from .control.flight import FlightController, Measurement
from .control.position import PositionGains
from .errors import ParameterError, QuadmanipError, ScenarioError
from .estimation.thrust_average import ThrustAverageEstimator
from .model import QuadManipModel
from .params import VehicleParams
from .plant import Plant
from .results import ControlLimits, DivergenceDiagnostic, SeriesLayout, SimulationResult
from .results import divergence_cause as _divergence_cause
from .scenario import Scenario, load_scenario

__all__ = [
    "CERTIFIED_LOAD_RANGE_KG",
    "ControllerConfig",
    "build_closed_loop",
    "check_certified_loads",
    "simulate",
    "initial_configuration",
]


CERTIFIED_LOAD_RANGE_KG = DEFAULT_LOAD_RANGE_KG
"""Load range [kg] the default gains are certified for (``certify_gains``' default)."""


@dataclass(frozen=True)
class ControllerConfig:
    """Gains of the flight controller and of the arm servo (defaults: the paper's set).

    Attributes:
        attitude: Gains of the attitude law, eq. (20).
        position: Gains of the position chains, eqs. (40)-(44).
        arm_servo: Reference filter and servo bandwidth of the arm.
        gamma_arm_feedforward: Feed Γ̂arm forward in eq. (20) (the paper does).
        motor_time_constant_s: First-order motor lag [s]; ``None``: none (paper).
        certified_load_range_kg: ``(min, max)`` load masses [kg] the gains are certified for
            (default: the range of :func:`~quadmanip.control.certifier.certify_gains`);
            :func:`build_closed_loop` refuses a scenario whose loads (true, changed or
            initially estimated) fall outside it. ``None``: no check (uncertified runs).
    """

    attitude: AttitudeGains = field(default_factory=AttitudeGains)
    position: PositionGains = field(default_factory=PositionGains)
    arm_servo: ArmServoGains = field(default_factory=ArmServoGains)
    gamma_arm_feedforward: bool = True
    motor_time_constant_s: float | None = None
    certified_load_range_kg: tuple[float, float] | None = CERTIFIED_LOAD_RANGE_KG

    def __post_init__(self) -> None:
        o = "ControllerConfig"
        for name, cls in (
            ("attitude", AttitudeGains),
            ("position", PositionGains),
            ("arm_servo", ArmServoGains),
        ):
            if not isinstance(getattr(self, name), cls):
                raise ParameterError(
                    f"{o}.{name} must be a {cls.__name__}; got {getattr(self, name)!r}"
                )
        if not isinstance(self.gamma_arm_feedforward, (bool, np.bool_)):
            raise ParameterError(
                f"{o}.gamma_arm_feedforward must be True or False; got "
                f"{self.gamma_arm_feedforward!r}"
            )
        tau = self.motor_time_constant_s
        if tau is not None and not (
            isinstance(tau, (int, float)) and math.isfinite(tau) and tau > 0
        ):
            raise ParameterError(f"{o}.motor_time_constant_s must be None or > 0 s; got {tau!r}")
        rng = self.certified_load_range_kg
        if rng is not None:
            try:
                lo, hi = (float(x) for x in rng)
            except (TypeError, ValueError):
                lo = hi = math.nan
            if not (math.isfinite(lo) and math.isfinite(hi) and 0.0 <= lo <= hi):
                raise ParameterError(
                    f"{o}.certified_load_range_kg must be None or (min, max) [kg] with "
                    f"0 <= min <= max; got {rng!r}"
                )
            object.__setattr__(self, "certified_load_range_kg", (lo, hi))


PlantFactory = Callable[[QuadManipModel, str], object]
"""``plant_factory(model, integrator) -> plant`` with the Plant interface."""


def _pinocchio_plant(model: QuadManipModel, integrator: str) -> Plant:
    return Plant(model, integrator=integrator)


def initial_configuration(model: QuadManipModel, scenario: Scenario):
    """``(q, v)`` of the scenario's initial state (``v``'s linear part in the base frame)."""
    ini = scenario.initial
    q = model.configuration(ini.position_world_m, ini.quat_wxyz, ini.arm_angles_rad)
    v = np.zeros(model.layout.nv)
    rot = quat.rotation_matrix(np.asarray(ini.quat_wxyz, dtype=float))
    lin = rot.T @ np.asarray(ini.linear_velocity_world_m_s, dtype=float)
    v[model.layout.base_linear_velocity] = lin[: model.layout.base_linear_velocity.stop]
    v[model.layout.base_angular_velocity] = ini.angular_velocity_body_rad_s
    return q, v


def check_certified_loads(
    scenario: Scenario, load_range_kg: tuple[float, float] | None = CERTIFIED_LOAD_RANGE_KG
) -> None:
    """Raise :class:`ScenarioError` if a load of ``scenario`` (the true load at t = 0, each
    load change, the controller's initial estimate) is outside ``load_range_kg`` [kg]."""
    if load_range_kg is None:
        return
    lo, hi = load_range_kg
    loads = [
        ("Scenario.load_mass_true_kg", scenario.load_mass_true_kg),
        ("Scenario.load_mass_estimate_initial_kg", scenario.load_mass_estimate_initial_kg),
    ]
    loads += [
        (f"Scenario.load_mass_changes[{i}].mass_kg", c.mass_kg)
        for i, c in enumerate(scenario.load_mass_changes)
    ]
    for where, mass in loads:
        if not lo <= mass <= hi:
            raise ScenarioError(
                f"{where} = {mass!r} kg is outside the load range the gains are certified "
                f"for; expected a mass in [{lo:g}, {hi:g}] kg (ControllerConfig."
                "certified_load_range_kg: certify a wider range with 'quadmanip check-gains "
                "--load-range MIN MAX', or set it to None to run uncertified)"
            )


def build_closed_loop(
    scenario: Scenario,
    params: VehicleParams | None = None,
    config: ControllerConfig | None = None,
    plant_factory: PlantFactory | None = None,
) -> ClosedLoop:
    """The closed loop of ``scenario``: the plant carries the scenario's true load; the
    controllers start from its initial estimate and never see the truth."""
    params = params or VehicleParams()
    config = config or ControllerConfig()
    if not isinstance(scenario, Scenario):
        raise ScenarioError(f"scenario must be a Scenario; got {scenario!r}")
    if not isinstance(config, ControllerConfig):
        raise ParameterError(f"config must be a ControllerConfig; got {config!r}")
    check_certified_loads(scenario, config.certified_load_range_kg)
    model = QuadManipModel.from_params(params)
    scenario.check_arm_limits(model.arm_joint_limits_rad)
    model.set_load_mass(scenario.load_mass_true_kg)
    plant = (plant_factory or _pinocchio_plant)(model, scenario.integrator)
    flight = FlightController(
        model,
        config.attitude,
        config.position,
        thrust_max_N=params.rotors.max_thrust_N,
        gamma_arm_form=scenario.gamma_arm_form,
        gamma_arm_feedforward=config.gamma_arm_feedforward,
    )
    servo = ArmServo(model, config.arm_servo)
    estimator = None
    if scenario.estimate_load:
        estimator = ThrustAverageEstimator(
            (scenario.estimator_window_start_s, scenario.estimator_window_end_s),
            scenario.switch_time_s,
            flight.mass_without_load_kg,
            model.gravity_m_s2,
        )
    return ClosedLoop(
        plant,
        flight,
        servo,
        estimator,
        allocation=scenario.allocation,
        motor_lag=config.motor_time_constant_s,
    )


def _progress_bar(total: int, desc: str):
    """A tqdm bar: the notebook widget when ipywidgets is there, plain text otherwise."""
    try:
        import ipywidgets  # noqa: F401
        from tqdm.auto import tqdm
    except ImportError:
        from tqdm import tqdm
    return tqdm(total=total, desc=desc, unit="step", unit_scale=True, leave=False)


class _NoisySensors:
    """Gaussian noise on the measured attitude (a small body rotation), rates, position and
    velocity, from one seeded generator (deterministic for a given seed)."""

    def __init__(self, scenario: Scenario) -> None:
        self.noise = scenario.noise
        self.rng = np.random.default_rng(scenario.noise.seed)

    def __call__(self, meas: Measurement) -> Measurement:
        n, rng = self.noise, self.rng
        att = rng.normal(0.0, n.attitude_std_rad, 3) if n.attitude_std_rad > 0 else None
        rate = rng.normal(0.0, n.rate_std_rad_s, 3) if n.rate_std_rad_s > 0 else 0.0
        pos = rng.normal(0.0, n.position_std_m, 3) if n.position_std_m > 0 else 0.0
        vel = rng.normal(0.0, n.velocity_std_m_s, 3) if n.velocity_std_m_s > 0 else 0.0
        q = meas.quat_wxyz
        if att is not None:
            angle = float(np.linalg.norm(att))
            dq = quat.from_axis_angle(att, angle) if angle > 0 else quat.IDENTITY_WXYZ
            q = quat.multiply(q, dq)
        return replace(
            meas,
            quat_wxyz=q,
            rate_body_rad_s=meas.rate_body_rad_s + rate,
            position_world_m=meas.position_world_m + pos,
            velocity_world_m_s=meas.velocity_world_m_s + vel,
        )


def simulate(
    scenario: Scenario | str = "paper",
    params: VehicleParams | None = None,
    config: ControllerConfig | None = None,
    *,
    plant_factory: PlantFactory | None = None,
    progress: bool = False,
    on_sample: Callable[[float, np.ndarray], None] | None = None,
    sample_period_s: float = 1.0 / 30.0,
) -> SimulationResult:
    """Run ``scenario`` (a :class:`Scenario`, a built-in name or a TOML path).

    Args:
        params: The vehicle (default: the paper's vehicle, quadmanip.params).
        config: Controller gains (default: the paper's gains).
        plant_factory: ``(model, integrator) -> plant``; default: Pinocchio's ABA plant.
        progress: Show a tqdm progress bar (library calls are quiet by default).
        on_sample: Called as ``on_sample(t_s, q)`` every ``sample_period_s`` of simulated
            time (e.g. to stream to a live Meshcat viewer).

    Returns:
        The recorded result. If the state diverges (non-finite, tilt or distance beyond the
        scenario's limits) the run stops there: the result holds the samples up to the last
        good state and a :class:`DivergenceDiagnostic` (time, cause, last good state).
    """
    if not isinstance(scenario, Scenario):
        scenario = load_scenario(scenario)
    if not (math.isfinite(sample_period_s) and sample_period_s > 0):
        raise ParameterError(f"sample_period_s must be finite and > 0 s; got {sample_period_s!r}")
    loop = build_closed_loop(scenario, params, config, plant_factory)
    plant = loop.plant
    model = plant.model
    layout = SeriesLayout.from_state_layout(model.layout)
    result = SimulationResult.allocate(
        scenario,
        layout,
        limits=ControlLimits(loop.flight.attitude_gains.outer_limit_Nm, plant.rotors.max_thrust_N),
    )
    q, v = initial_configuration(model, scenario)
    state = loop.initial_state(
        q, v, scenario.arm_target_at(0.0), scenario.load_mass_estimate_initial_kg
    )
    sensors = _NoisySensors(scenario) if scenario.noise.enabled else None
    dt, every, n_steps = scenario.dt_s, scenario.record_every, scenario.n_steps
    has_faults = bool(scenario.rotor_faults)
    load_true = scenario.load_mass_at(0.0)
    next_sample_t = 0.0
    bar = None
    if progress:
        bar = _progress_bar(n_steps, scenario.name)
    diagnostic = None
    n_recorded = 0
    t_good = 0.0  # time [s] of the state (q, v) held: the last one that passed the checks
    wall_start = time.perf_counter()
    try:
        for k in range(n_steps):
            t = k * dt
            t_good = t
            load_now = scenario.load_mass_at(t)
            if load_now != load_true:
                plant.set_load_mass(load_now)
                load_true = load_now
            ref = scenario.reference_at(t)
            reference = LoopReference(ref.position_world_m, ref.yaw_rad, scenario.arm_target_at(t))
            forces = tuple(d.to_external_force() for d in scenario.active_disturbances(t))
            factors = scenario.rotor_thrust_factors_at(t) if has_faults else None
            meas = sensors(loop.flight.measure(q, v)) if sensors is not None else None
            try:
                q_next, v_next, state_next, log = loop.step(
                    state, q, v, reference, dt, forces, factors, meas
                )
            except QuadmanipError as exc:  # e.g. a non-finite command: stop with a diagnostic
                diagnostic = DivergenceDiagnostic(t, f"{type(exc).__name__}: {exc}", q, v)
                break
            if k % every == 0:
                result.record(n_recorded, t, q, v, log, load_true)
                n_recorded += 1
            if on_sample is not None and t + 1e-12 >= next_sample_t:
                on_sample(t, q)
                next_sample_t += sample_period_s
            cause = _divergence_cause(scenario, layout, t + dt, q_next, v_next)
            if cause is not None:
                diagnostic = DivergenceDiagnostic(t + dt, cause, q, v)
                break
            q, v, state = q_next, v_next, state_next
            if bar is not None and (k % 1000 == 999 or k == n_steps - 1):
                bar.update(k + 1 - bar.n)
    finally:
        if bar is not None:
            bar.close()
    wall = time.perf_counter() - wall_start
    if diagnostic is not None:
        result = result.truncated(n_recorded)
        result.diagnostic = diagnostic
        result.final_t_s = t_good  # final_q, final_v are the last good state, at t_good
    else:
        result.final_t_s = n_steps * dt
    result.final_q = np.array(q, dtype=float)
    result.final_v = np.array(v, dtype=float)
    result.wall_time_s = wall
    return result
