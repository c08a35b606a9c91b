"""Play a :class:`~quadmanip.scenario.Scenario` through a closed loop: the runner.

:func:`build_closed_loop` wires plant, controller (the paper's by default) and estimator from
a scenario, a vehicle and a controller configuration; :func:`simulate` steps it (or a loop you
built, with any :class:`~quadmanip.interfaces.Controller`), plays the scenario's references
and events (:mod:`quadmanip.events`) by cursor, records every kept step into a preallocated
recorder, watches for divergence (:func:`stop_cause`) and returns a
:class:`~quadmanip.results.SimulationResult`. Plotting and animation read that result; they
never run the simulation.

The plant is Pinocchio's by default; any :class:`~quadmanip.interfaces.PlantInterface` can be
given through ``plant_factory``, e.g. :class:`quadmanip.mujoco_plant.MujocoPlant`.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from . import quaternion as quat
from .closed_loop import ClosedLoop
from .control.arm_servo import ArmServo, ArmServoGains
from .control.attitude import AttitudeGains
from .control.certifier import DEFAULT_LOAD_RANGE_KG
from .control.flight import FlightController
from .control.paper import PaperController
from .control.position import PositionGains
from .errors import InterfaceError, ParameterError, QuadmanipError, ScenarioError
from .estimation.thrust_average import ThrustAverageEstimator
from .events import EventTimeline, World, first_step_at, scenario_events
from .interfaces import Reference
from .model import QuadManipModel
from .params import VehicleParams
from .plant import Plant
from .recorder import Recorder, fill_truth_diagnostics
from .results import ControlLimits, DivergenceDiagnostic, SeriesLayout, SimulationResult
from .scenario import Scenario, load_scenario

__all__ = [
    "CERTIFIED_LOAD_RANGE_KG",
    "ControllerConfig",
    "build_closed_loop",
    "check_certified_loads",
    "simulate",
    "initial_configuration",
    "reference_schedule",
    "stop_cause",
    "warm_up",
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
"""``plant_factory(model, integrator) -> plant`` with the plant interface."""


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


def paper_controller(
    model: QuadManipModel, scenario: Scenario, config: ControllerConfig, params: VehicleParams
) -> PaperController:
    """The paper's flight controller and arm servo for ``scenario`` with ``config``'s gains."""
    flight = FlightController(
        model,
        config.attitude,
        config.position,
        thrust_max_N=params.rotors.max_thrust_N,
        gamma_arm_form=scenario.gamma_arm_form,
        gamma_arm_feedforward=config.gamma_arm_feedforward,
    )
    return PaperController(flight, ArmServo(model, config.arm_servo))


def build_closed_loop(
    scenario: Scenario,
    params: VehicleParams | None = None,
    config: ControllerConfig | None = None,
    plant_factory: PlantFactory | None = None,
    controller=None,
) -> ClosedLoop:
    """The closed loop of ``scenario``: the plant (``scenario.plant``: free flyer or pivot
    bench) carries the scenario's true load; the controller and estimator are the scenario's
    variant (``scenario.controller``, :data:`quadmanip.controllers.VARIANTS`; default
    ``paper``: :func:`paper_controller` and the window estimator), or a
    :class:`~quadmanip.interfaces.Controller` of yours with the window estimator. The
    controller starts from its initial estimate and never sees the truth."""
    params = params or VehicleParams()
    config = config or ControllerConfig()
    if not isinstance(scenario, Scenario):
        raise ScenarioError(f"scenario must be a Scenario; got {scenario!r}")
    if not isinstance(config, ControllerConfig):
        raise ParameterError(f"config must be a ControllerConfig; got {config!r}")
    check_certified_loads(scenario, config.certified_load_range_kg)
    model = QuadManipModel.from_params(params, root=scenario.plant)
    scenario.check_arm_limits(model.arm_joint_limits_rad)
    model.set_load_mass(scenario.load_mass_true_kg)
    plant = (plant_factory or _pinocchio_plant)(model, scenario.integrator)
    estimator, allocation = None, scenario.allocation
    if controller is None:  # the scenario's variant (default "paper": paper_controller)
        from .controllers import VARIANTS

        variant = VARIANTS[scenario.controller]
        controller, estimator = variant.build(scenario, model, params, config)
        allocation = variant.allocation or allocation
    elif scenario.estimate_load:
        m0 = getattr(controller, "mass_without_load_kg", None)
        if m0 is None:
            m0 = model.total_mass_kg - model.load_mass_kg
        estimator = ThrustAverageEstimator(
            (scenario.estimator_window_start_s, scenario.estimator_window_end_s),
            scenario.switch_time_s,
            m0,
            model.gravity_m_s2,
        )
    return ClosedLoop(
        plant,
        controller,
        estimator,
        allocation=allocation,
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


def warm_up(
    scenario: Scenario, params: VehicleParams | None = None, config: ControllerConfig | None = None
) -> None:
    """Take one step of ``scenario``'s closed loop and throw it away: the per-step kernels
    are loaded (or compiled, the first time with numba) before a run whose start matters,
    e.g. one streamed live to Meshcat."""
    loop = build_closed_loop(scenario, params, config)
    q, v = initial_configuration(loop.plant.model, scenario)
    _, refs = reference_schedule(scenario, 1)
    loop.step(loop.initial_state(q, v), q, v, refs[0], scenario.dt_s)


def reference_schedule(scenario: Scenario, n_steps: int) -> tuple[list[int], list[Reference]]:
    """The scenario's references as change points: ``(steps, references)`` with
    ``references[i]`` in force from step ``steps[i]`` on (``steps[0] == 0``); waypoints and
    arm targets change at the first step at or after their time."""
    dt = scenario.dt_s
    changes = {0}
    for event in (*scenario.waypoints, *scenario.arm_targets):
        k = first_step_at(event.time_s, dt, n_steps)
        if k is not None:
            changes.add(k)
    steps = sorted(changes)
    refs = []
    for k in steps:
        ref = scenario.reference_at(k * dt)
        refs.append(Reference(ref.position_world_m, ref.yaw_rad, scenario.arm_target_at(k * dt)))
    return steps, refs


def stop_cause(
    scenario: Scenario, layout: SeriesLayout, t_s: float, q, v, reference_position_world_m
) -> str | None:
    """Why the state ``(q, v)`` at ``t_s`` [s] counts as diverged, or ``None``: a non-finite
    value; a tilt of z_b from world z above ``scenario.max_tilt_deg``; a distance from the
    reference position above ``scenario.max_distance_m`` (free flyer only)."""
    if not (math.isfinite(float(q.sum())) and math.isfinite(float(v.sum()))):
        return f"non-finite state at t = {t_s:.6g} s"
    x, y, z, w = q[layout.slice("base_quat_xyzw")].tolist()
    # R[2, 2] = 1 - 2 (x² + y²) for a unit quaternion; normalised in case it is not.
    r22 = 1.0 - 2.0 * (x * x + y * y) / max(x * x + y * y + z * z + w * w, 1e-300)
    tilt = math.degrees(math.acos(min(1.0, max(-1.0, r22))))
    if tilt > scenario.max_tilt_deg:
        return f"tilt {tilt:.4g} deg > max_tilt_deg = {scenario.max_tilt_deg:g} at t = {t_s:.6g} s"
    pos = q[layout.slice("base_position")]
    if pos.size == 3:
        dist = math.dist(pos.tolist(), list(reference_position_world_m))
        if dist > scenario.max_distance_m:
            return (
                f"distance {dist:.4g} m from the reference > max_distance_m = "
                f"{scenario.max_distance_m:g} at t = {t_s:.6g} s"
            )
    return None


def simulate(
    scenario: Scenario | str = "paper",
    params: VehicleParams | None = None,
    config: ControllerConfig | None = None,
    *,
    loop: ClosedLoop | None = None,
    events: tuple = (),
    plant_factory: PlantFactory | None = None,
    progress: bool = False,
    on_sample: Callable[[float, np.ndarray], None] | None = None,
    sample_period_s: float = 1.0 / 30.0,
) -> SimulationResult:
    """Run ``scenario`` (a :class:`Scenario`, a built-in name or a TOML path).

    Args:
        params: The vehicle (default: the paper's vehicle, quadmanip.params).
        config: Controller gains (default: the paper's gains).
        loop: A closed loop you built (any controller, plant, estimator, sensors); the
            scenario then gives the timing, initial state, references and events, and its
            true load is set on the loop's plant. Default: :func:`build_closed_loop`.
        events: More events (objects of :mod:`quadmanip.events`, or your own with an
            ``actions`` method), played after the scenario's own.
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
    if (isinstance(sample_period_s, bool) or not isinstance(sample_period_s, (int, float))
            or not (math.isfinite(sample_period_s) and sample_period_s > 0)):  # fmt: skip
        raise ParameterError(f"sample_period_s must be finite and > 0 s; got {sample_period_s!r}")
    for name, callback in (("on_sample", on_sample), ("plant_factory", plant_factory)):
        if callback is not None and not callable(callback):
            raise ParameterError(f"{name} must be callable or None; got {callback!r}")
    if loop is None:
        loop = build_closed_loop(scenario, params, config, plant_factory)
    elif not isinstance(loop, ClosedLoop):
        raise ParameterError(f"loop must be a ClosedLoop; got {loop!r}")
    plant = loop.plant
    model = plant.model
    if model.load_mass_kg != scenario.load_mass_true_kg:
        plant.set_load_mass(scenario.load_mass_true_kg)
    layout = SeriesLayout.from_state_layout(model.layout)
    limit = getattr(loop.controller, "torque_limit_body_Nm", None)
    limits = ControlLimits(
        limit if limit is not None else ControlLimits().torque_bound_Nm,
        plant.rotors.max_thrust_N,
    )
    result = SimulationResult.allocate(scenario, layout, limits=limits)
    recorder = Recorder(result, loop.log_signals)
    dt, every, n_steps = scenario.dt_s, scenario.record_every, scenario.n_steps
    world = World(plant, loop.sensors, scenario.load_mass_true_kg)
    if isinstance(events, (str, bytes)) or not isinstance(events, (tuple, list)):
        raise ParameterError(f"events must be a tuple of events; got {events!r}")
    timeline = EventTimeline((*scenario_events(scenario), *events), dt, n_steps, model=model)
    ref_steps, refs = reference_schedule(scenario, n_steps + 1)
    q, v = initial_configuration(model, scenario)
    state = loop.initial_state(q, v, scenario.load_mass_estimate_initial_kg)
    commands, actuate, world_step = loop.commands, loop.actuate, loop.world_step
    next_sample_t = 0.0
    bar = _progress_bar(n_steps, scenario.name) if progress else None
    diagnostic = None
    t_good = 0.0  # time [s] of the state (q, v) held: the last one that passed the checks
    i_ref = 0
    reference = refs[0]
    next_ref = ref_steps[1] if len(ref_steps) > 1 else math.inf
    wall_start = time.perf_counter()
    try:
        for k in range(n_steps):
            t = k * dt
            t_good = t
            if k >= timeline.next_step:
                timeline.apply(k, world)
            if k >= next_ref:
                i_ref += 1
                reference = refs[i_ref]
                next_ref = ref_steps[i_ref + 1] if i_ref + 1 < len(ref_steps) else math.inf
            factor = world.rotor_thrust_factor
            try:
                meas = world.sensors.measure(q, v)
                command, mid = commands(state, meas, reference, dt)
                act, state_next = actuate(mid, command, dt, factor)
                q_next, v_next = world_step(
                    q, v, command, act, dt, world.external_forces, factor
                )
            except InterfaceError:  # a component of yours broke its interface: not a divergence
                raise
            except QuadmanipError as exc:  # e.g. a non-finite command: stop with a diagnostic
                diagnostic = DivergenceDiagnostic(t, f"{type(exc).__name__}: {exc}", q, v)
                break
            if k % every == 0:
                recorder.write(
                    t, q, v, command, act, state.load_mass_estimate_kg, world.load_mass_true_kg
                )
            if on_sample is not None and t + 1e-12 >= next_sample_t:
                on_sample(t, q)
                next_sample_t += sample_period_s
            ref_next = refs[i_ref + 1] if k + 1 >= next_ref else reference
            cause = stop_cause(
                scenario, layout, t + dt, q_next, v_next, ref_next.position_world_m
            )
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
        result = result.truncated(recorder.count)
        result.diagnostic = diagnostic
        result.final_t_s = t_good  # final_q, final_v are the last good state, at t_good
    else:
        result.final_t_s = n_steps * dt
    fill_truth_diagnostics(result, model)
    result.final_q = np.array(q, dtype=float)
    result.final_v = np.array(v, dtype=float)
    result.wall_time_s = wall
    return result
