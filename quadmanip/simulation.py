"""Play a :class:`~quadmanip.scenario.Scenario`: ``simulate`` (one vehicle) and
``simulate_batch`` (many), both on the engine's runner (:mod:`quadmanip.engine`), the one
runner: one clock, one timing rule for references and events, one recorder, one stop rule
(:func:`stop_cause`).

:func:`simulate` flies the scenario's built-in controller on the engine's compiled step
(every variant, sensor noise, both integrators and the pivot bench included), with your
events (``events``) and your plant (``plant_factory``) if given. A loop you build
(``loop``, a :class:`~quadmanip.closed_loop.ClosedLoop`: any controller, quadmanip's own
objects among them, sensors, estimator and plant) flies on the same engine, its controller
called from Python each step (:func:`loop_flight` says how its plant steps).
:func:`open_session` opens that run for stepping by hand. Each returns a
:class:`~quadmanip.results.SimulationResult`; plotting and animation read it and never run
the simulation.

Its length: the entry points and their checked configuration, which share the building of
the engine's vehicles from scenarios and loops.
"""

from __future__ import annotations

import math
import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from .closed_loop import ClosedLoop
from .control.arm_servo import ArmServoGains
from .control.attitude import AttitudeGains
from .control.position import PositionGains
from .errors import ParameterError, ScenarioError
from .estimation.thrust_average import ThrustAverageEstimator
from .interfaces import check_component, controller_options
from .model import QuadManipModel
from .params import VehicleParams
from .plant import Plant
from .results import SimulationResult
from .run_setup import (  # declared there, re-exported
    CERTIFIED_LOAD_RANGE_KG,
    check_certified_loads,
    initial_configuration,
    reference_schedule,
)
from .scenario import Scenario, load_scenario
from .sensors import PerfectSensors
from .stopping import stop_cause  # declared there, re-exported

__all__ = [
    "CERTIFIED_LOAD_RANGE_KG",
    "ControllerConfig",
    "build_closed_loop",
    "loop_flight",
    "loop_vehicles",
    "open_session",
    "check_certified_loads",
    "simulate",
    "simulate_batch",
    "initial_configuration",
    "reference_schedule",
    "stop_cause",
    "warm_up",
]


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


def _pinocchio_plant(model: QuadManipModel, integrator: str, scenario: Scenario | None = None):
    """Pinocchio's plant, in the world of ``scenario`` (its ground and air)."""
    if scenario is None:
        return Plant(model, integrator=integrator)
    return Plant(model, integrator=integrator, ground=scenario.ground, aero=scenario.aero)




def _true_plant(scenario: Scenario, params: VehicleParams,
                plant_factory: PlantFactory | None = None):
    """``(model, plant)``: the vehicle of ``params`` on the scenario's root joint
    (``scenario.plant``) carrying its true load, and the plant that steps it:
    ``plant_factory(model, scenario.integrator)`` (a plant of yours, which brings its own
    world; checked against :class:`~quadmanip.interfaces.PlantInterface`), or Pinocchio's in
    the scenario's world (ground, air) by default."""
    model = QuadManipModel.from_params(params, root=scenario.plant)
    scenario.check_arm_limits(model.arm_joint_limits_rad)
    model.set_load_mass(scenario.load_mass_true_kg)
    if plant_factory is None:
        return model, _pinocchio_plant(model, scenario.integrator, scenario)
    return model, check_component(plant_factory(model, scenario.integrator), "plant")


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
    ``paper``: the paper's controller and the window estimator), or a
    :class:`~quadmanip.interfaces.Controller` of yours with the window estimator. The
    controller starts from its initial estimate and never sees the truth."""
    params = params or VehicleParams()
    config = config or ControllerConfig()
    if not isinstance(scenario, Scenario):
        raise ScenarioError(f"scenario must be a Scenario; got {scenario!r}")
    if not isinstance(config, ControllerConfig):
        raise ParameterError(f"config must be a ControllerConfig; got {config!r}")
    check_certified_loads(scenario, config.certified_load_range_kg)
    model, plant = _true_plant(scenario, params, plant_factory)
    estimator, allocation = None, scenario.allocation
    if controller is None:  # the scenario's variant (default "paper")
        from .controllers import VARIANTS

        variant = VARIANTS[scenario.controller]
        controller, estimator = variant.build(scenario, model, params, config)
        allocation = variant.allocation or allocation
    elif scenario.estimate_load:
        m0 = controller_options(controller).mass_without_load_kg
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


def loop_flight(loop: ClosedLoop, scenario: Scenario) -> tuple[VehicleParams, Scenario, object]:
    """How the engine flies ``loop`` (a loop you built) in ``scenario``:
    ``(params, scenario, own_plant)``.

    * ``params``: the vehicle of the loop's plant (its model's
      :class:`~quadmanip.params.VehicleParams` with the plant's rotors; a model read from a
      URDF file has none, and then the default vehicle's parameters with the plant's rotors
      carry its mixer, while its own plant steps it);
    * ``scenario``: ``scenario`` on the root joint of the loop's plant (free flyer or pivot
      bench: the loop's plant is the vehicle);
    * ``own_plant``: ``None`` when the engine's compiled plant step is the loop's plant
      (:class:`~quadmanip.plant.Plant` itself, with rotor gyroscopic terms, of a model with
      parameters: flown in its world, integrator, ground and air); else the loop's plant,
      which takes each plant step from Python (:attr:`~quadmanip.engine.build.Vehicle.own_plant`:
      a plant of yours, e.g. :class:`~quadmanip.mujoco_plant.MujocoPlant`, a subclass of
      :class:`~quadmanip.plant.Plant`, or one without gyroscopic terms).
    """
    from dataclasses import replace

    from .closed_loop import check_loop_plant

    plant = check_loop_plant(loop.plant)
    model = plant.model
    params = model.params
    compiled = (type(plant) is Plant and plant.rotor_gyroscopic is True
                and isinstance(params, VehicleParams))
    if not isinstance(params, VehicleParams):
        params = VehicleParams()
    if plant.rotors != params.rotors:
        params = replace(params, rotors=plant.rotors)
    if model.root != scenario.plant:
        scenario = scenario.replace(plant=model.root)
    return params, scenario, None if compiled else plant


def _window_or_none(loop: ClosedLoop) -> bool:
    """Whether the loop's load estimator is none or the window estimator at its model's g
    (what the engine's compiled estimator flies for a Python controller)."""
    est = loop.estimator
    return est is None or (type(est) is ThrustAverageEstimator
                           and est.gravity_m_s2 == loop.plant.model.gravity_m_s2)


def _plant_world(plant) -> dict | None:
    """The world of a loop's Pinocchio plant, as scenario fields (integrator, ground, air);
    ``None`` for a plant of yours (it brings its own)."""
    from .scenario.tables import Aerodynamics, Ground

    if not isinstance(plant, Plant):
        return None
    return {"integrator": plant.integrator,
            "ground": Ground(enabled=False) if plant.contact is None else plant.contact.ground,
            "aero": plant.aero if plant.aero is not None else Aerodynamics()}


def _outside_config(config: ControllerConfig, motor_lag_s: float | None) -> ControllerConfig:
    """The configuration of a vehicle of your own controller on the engine: no certified
    load range (the built-in gains are not flown), the motor lag of its loop."""
    from dataclasses import replace

    return replace(config, certified_load_range_kg=None, motor_time_constant_s=motor_lag_s)


def _per_vehicle_groups(indices, loops):
    """The loops ``indices`` of ``loops`` in groups whose controllers one
    :class:`~quadmanip.interfaces.PerVehicle` can hold (the same declared signals, hover
    mass and torque bound): ``{key: [index, ...]}``."""
    groups: dict = {}
    for i in indices:
        key = (loops[i].log_signals, controller_options(loops[i].controller))
        groups.setdefault(key, []).append(i)
    return groups


def tqdm_class():
    """tqdm's bar class: the notebook widget when ipywidgets is there, plain text otherwise
    (``tqdm.auto`` without ipywidgets would warn in a notebook)."""
    try:
        import ipywidgets  # noqa: F401
        from tqdm.auto import tqdm
    except ImportError:
        from tqdm import tqdm
    return tqdm


def _progress_bar(total: int, desc: str):
    """A tqdm bar (:func:`tqdm_class`)."""
    return tqdm_class()(total=total, desc=desc, unit="step", unit_scale=True, leave=False)


def warm_up(
    scenario: Scenario, params: VehicleParams | None = None, config: ControllerConfig | None = None
) -> None:
    """Take one step of ``scenario``'s closed loop and throw it away: the per-step kernels
    are loaded (or compiled, the first time with numba) before a run whose start matters,
    e.g. one streamed live to Meshcat."""
    from . import engine

    [vehicle] = engine.build_vehicles(
        [scenario], [config or ControllerConfig()], params or VehicleParams()
    )
    vehicle.n_steps = 1  # one step of the engine that will fly the run
    engine.fly([vehicle])
    _STEPPED[0] = True


_STEPPED = [False]
"""Whether this process has stepped a closed loop (its kernels are loaded)."""


class _FirstStepsBar:
    """The progress bar of a run: until its first update (1000 steps) the first run of a
    process says that its first steps load (or compile) the kernels."""

    def __init__(self, name: str, total: int) -> None:
        note = "" if _STEPPED[0] else " (first steps: loading kernels)"
        self._bar = _progress_bar(total, name + note)
        self._name, self._noted = name, bool(note)

    @property
    def n(self) -> int:
        return self._bar.n

    def update(self, steps: int) -> None:
        if self._noted:
            self._bar.set_description(self._name, refresh=False)
            self._noted = False
        self._bar.update(steps)

    def close(self) -> None:
        self._bar.close()


class _TimedCallback:
    """``on_sample`` that adds up the wall time [s] spent in it (``seconds``)."""

    def __init__(self, on_sample: Callable[[float, np.ndarray], None]) -> None:
        self._on_sample = on_sample
        self.seconds = 0.0

    def __call__(self, t_s: float, q: np.ndarray) -> None:
        start = time.perf_counter()
        try:
            self._on_sample(t_s, q)
        finally:
            self.seconds += time.perf_counter() - start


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
            scenario then gives the timing, initial state, references, events and the true
            load (set on a plant that steps from Python; Pinocchio's plant is flown by the
            engine's plant models of that load). The loop's plant is the vehicle (its
            parameters and root joint, not ``params``: :func:`loop_flight`). Default: the scenario's
            built-in controller on the engine's compiled laws.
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
    if on_sample is not None and not callable(on_sample):
        raise ParameterError(f"on_sample must be callable or None; got {on_sample!r}")
    from . import engine

    vehicle = _one_vehicle(scenario, params, config, loop, events, plant_factory)
    bar = _FirstStepsBar(scenario.name, scenario.n_steps) if progress else None
    timed = None if on_sample is None else _TimedCallback(on_sample)
    try:
        wall = engine.fly([vehicle], progress_bar=bar, on_sample=timed,
                          sample_period_s=sample_period_s)
    finally:
        if bar is not None:
            bar.close()
    _STEPPED[0] = True
    if timed is not None:  # a viewer's pacing is not the simulation's time
        wall = max(wall - timed.seconds, 0.0)
    return vehicle.result(wall)


def open_session(
    scenario: Scenario | str = "paper",
    params: VehicleParams | None = None,
    config: ControllerConfig | None = None,
    *,
    loop: ClosedLoop | None = None,
    events: tuple = (),
    plant_factory: PlantFactory | None = None,
):
    """The run :func:`simulate` would fly, opened for stepping by hand: a
    :class:`quadmanip.engine.Session` of one vehicle (index 0), the same engine and the same
    trajectory to the bit. Arguments as :func:`simulate`.

    ``session.step()`` takes one step (False once the run is over), ``session.state(0)`` is
    the current ``(q, v)`` (position world frame [m], quaternion xyzw, arm angles [rad];
    base velocities in the base frame [m/s, rad/s], arm rates [rad/s]) and ``session.t_s``
    the next step's time [s]; ``session.close()`` ends the run, and then
    ``session.log_of(0)`` is its :class:`~quadmanip.results.SimulationResult`.
    """
    from . import engine

    if not isinstance(scenario, Scenario):
        scenario = load_scenario(scenario)
    vehicle = _one_vehicle(scenario, params, config, loop, events, plant_factory)
    return engine.Session([vehicle])


def _one_vehicle(scenario, params, config, loop, events, plant_factory):
    """The engine's vehicle of one run (:func:`simulate`, :func:`open_session`), its
    arguments checked."""
    from . import engine

    if plant_factory is not None and not callable(plant_factory):
        raise ParameterError(f"plant_factory must be callable or None; got {plant_factory!r}")
    if isinstance(events, (str, bytes)) or not isinstance(events, (tuple, list)):
        raise ParameterError(f"events must be a tuple of events; got {events!r}")
    if loop is not None and not isinstance(loop, ClosedLoop):
        raise ParameterError(f"loop must be a ClosedLoop; got {loop!r}")
    if loop is not None and plant_factory is not None:
        raise ParameterError("simulate takes a loop (with its plant) or a plant_factory, not "
                             "both; got both: put your plant in the loop")
    params = params or VehicleParams()
    if not isinstance(params, VehicleParams):
        raise ParameterError(f"params must be a VehicleParams; got {params!r}")
    config = config or ControllerConfig()
    if not isinstance(config, ControllerConfig):
        raise ParameterError(f"config must be a ControllerConfig; got {config!r}")
    events = tuple(events)
    events = tuple(check_component(e, "event") for e in events)
    if loop is None:
        [vehicle] = engine.build_vehicles([scenario], [config], params)
        vehicle.events = events
        if plant_factory is not None:  # a plant of yours takes the engine's plant steps
            vehicle.own_plant = _true_plant(scenario, params, plant_factory)[1]
    else:
        if scenario.estimate_load and loop.estimator is None:
            warnings.warn(
                f"scenario {scenario.name!r} has estimate_load = true, but the loop given has "
                "no load estimator: the controller keeps load_mass_estimate_initial_kg = "
                f"{scenario.load_mass_estimate_initial_kg:g} kg for the whole run. Build the "
                "loop with quadmanip.simulation.build_closed_loop(scenario, controller=...) "
                "(the scenario's plant and estimator), or set estimate_load = false",
                UserWarning,
                stacklevel=4,  # the caller of simulate / open_session
            )
        # your loop on the engine: the vehicle of its plant, as in simulate_batch
        loop_params, flown, _ = loop_flight(loop, scenario)
        [vehicle] = _loop_vehicles(engine.VehicleBuilder(loop_params), [0], [flown], [config],
                                   [loop], events).values()
        vehicle.events = events
    return vehicle


def simulate_batch(
    scenarios,
    config: ControllerConfig | list[ControllerConfig] | None = None,
    params: VehicleParams | None = None,
    *,
    loops=None,
    controller=None,
    n_threads: int = 1,
    progress: bool = False,
) -> list[SimulationResult]:
    """Fly every scenario of ``scenarios``; one result per scenario, equal to what
    :func:`simulate` returns for it alone (the same engine: N vehicles stepped together).

    Args:
        scenarios: A non-empty sequence of :class:`Scenario` (built-in names or TOML paths too).
        config: One controller configuration for all, or one per scenario (default: the
            paper's gains).
        params: The vehicle (default: the paper's vehicle).
        loops: ``None``, or one entry per scenario: a :class:`ClosedLoop` of your own
            components for that scenario (as ``simulate(scenario, loop=...)``), or ``None``
            for the scenario's own controller. Each loop flies the vehicle of its plant
            (:func:`loop_flight`), its controller grouped with alike ones in a
            :class:`~quadmanip.interfaces.PerVehicle` (one compute call per group and step).
        controller: A :class:`~quadmanip.interfaces.BatchController` that flies every
            scenario (row ``i``: ``scenarios[i]``; one time step for all; no ``loops``), on
            the engine's compiled plant step with perfect sensors and no load estimator,
            the scenario's allocation and the configuration's motor lag.
        n_threads: Threads (1 to 64): of ABA in one session or, with the native library
            (:mod:`quadmanip.engine.native`) and at least
            :data:`~quadmanip.engine.shards.SHARD_MIN` built-in vehicles a thread, of shards
            of the batch, each a session of its own (:mod:`quadmanip.engine.shards`); the
            results are the same either way.
        progress: Show a progress bar over the time steps.

    The scenarios fly together, one run per time step ``dt_s`` and vehicle design, in the
    engine's batched step (every controller variant, sensor noise, both integrators and both
    plants; the loops beside them). Every scenario is checked (e.g. a load outside the
    certified range) before any flies.
    """
    from . import engine

    if isinstance(scenarios, (str, bytes, Scenario)) or not hasattr(scenarios, "__iter__"):
        raise ScenarioError(
            f"scenarios must be a non-empty sequence of Scenario; got {scenarios!r}"
        )
    scenarios = [s if isinstance(s, Scenario) else load_scenario(s) for s in scenarios]
    if not scenarios:
        raise ScenarioError("scenarios must be a non-empty sequence of Scenario; got []")
    n = len(scenarios)
    if config is None or isinstance(config, ControllerConfig):
        configs = [config or ControllerConfig()] * n
    else:
        configs = list(config)
        if len(configs) != n or not all(isinstance(c, ControllerConfig) for c in configs):
            raise ScenarioError(
                f"config must be a ControllerConfig or one per scenario ({n}); got {config!r}"
            )
    loops = [None] * n if loops is None else list(loops)
    if len(loops) != n or not all(lp is None or isinstance(lp, ClosedLoop) for lp in loops):
        raise ParameterError(
            f"loops must be None or one ClosedLoop (or None) per scenario ({n}); got {loops!r}"
        )
    if controller is not None:
        from .interfaces import check_batch_controller

        check_batch_controller(controller)
        if any(lp is not None for lp in loops):
            raise ParameterError("simulate_batch takes a controller or loops, not both; got "
                                 "both")
        if len({sc.dt_s for sc in scenarios}) != 1:
            raise ParameterError(
                f"a controller of all the scenarios flies them on one clock: they need one "
                f"dt_s; got {sorted({sc.dt_s for sc in scenarios})}")
    from .scenario_bounds import BOUNDS

    threads = BOUNDS["simulate_batch.n_threads"]
    if (not isinstance(n_threads, int) or isinstance(n_threads, bool)
            or not threads.lo <= n_threads <= threads.hi):  # fmt: skip
        raise ParameterError(
            f"n_threads = {n_threads!r} is not accepted: expected an integer number of "
            f"threads in [{int(threads.lo)}, {int(threads.hi)}]"
        )
    params = params or VehicleParams()
    if not isinstance(params, VehicleParams):
        raise ParameterError(f"params must be a VehicleParams; got {params!r}")
    for sc, cfg, lp in zip(scenarios, configs, loops, strict=True):  # checked before any flies
        if lp is None and controller is None:  # the built-in gains fly it
            check_certified_loads(sc, cfg.certified_load_range_kg)
            sc.check_arm_limits(params.arm.joint_limits_rad)  # the URDF's limits (urdf.py)
    from .engine.shards import fly_shards, shard_count

    designs = [params] * n  # the vehicle each flies: a loop's is its plant's (loop_flight)
    for i, lp in enumerate(loops):
        if lp is not None:
            designs[i], scenarios[i], _ = loop_flight(lp, scenarios[i])
    groups: dict[tuple, list[int]] = {}  # one run of the engine per time step and design
    for i, sc in enumerate(scenarios):
        groups.setdefault((sc.dt_s, designs[i]), []).append(i)
    results: list[SimulationResult | None] = [None] * n
    steps = sum(max(scenarios[i].n_steps for i in g) for g in groups.values())
    bar = _progress_bar(steps, f"{n} flights") if progress else None
    try:
        done = 0
        for (_, design), members in groups.items():
            if bar is not None:
                bar.n = done
            built_in = controller is None and all(loops[i] is None for i in members)
            n_shards = shard_count(len(members), n_threads) if built_in else 1
            if n_shards > 1:  # threads of their own (engine.shards)
                def build(shard, design=design):
                    return engine.VehicleBuilder(design).build(
                        [scenarios[i] for i in shard], [configs[i] for i in shard])

                ordered, wall = fly_shards(members, n_shards, build, progress_bar=bar)
            else:
                ordered = _vehicles(members, scenarios, configs, loops, controller, design)
                wall = engine.fly(ordered, n_threads=n_threads, progress_bar=bar)
            done += max(scenarios[i].n_steps for i in members)
            for i, vehicle in zip(members, ordered, strict=True):
                results[i] = vehicle.result(wall / len(members))
    finally:
        if bar is not None:
            bar.close()
    return results


def _vehicles(members, scenarios, configs, loops, controller, params) -> list:
    """The vehicles of ``members`` (indices of ``scenarios``, all of one vehicle design
    ``params`` and one time step), in their order, for one run of the engine: those of a
    batch ``controller`` or of loops of yours (:func:`_loop_vehicles`) and the built-in ones
    it compiles."""
    from . import engine

    builder = engine.VehicleBuilder(params)
    if controller is not None:
        return _batch_controller_vehicles(builder, members, scenarios, configs, controller)
    by_index = _loop_vehicles(builder, [i for i in members if loops[i] is not None],
                              scenarios, configs, loops)
    flown = [i for i in members if loops[i] is None]
    vehicles = builder.build([scenarios[i] for i in flown], [configs[i] for i in flown])
    by_index.update(zip(flown, vehicles, strict=True))
    return [by_index[i] for i in members]


def _batch_controller_vehicles(builder, members, scenarios, configs, controller) -> list:
    """The engine's vehicles of ``members`` (indices of ``scenarios``) flown by a batch
    ``controller``, in their order."""
    from .engine.outside import build_outside_vehicles

    return build_outside_vehicles(
        builder, [scenarios[i] for i in members], controller,
        [_outside_config(configs[i], configs[i].motor_time_constant_s) for i in members],
        [scenarios[i].allocation for i in members])


def loop_vehicles(builder, scenarios, loops, configs=None) -> list:
    """The engine's vehicles of your ``loops`` (one :class:`ClosedLoop` per scenario of
    ``scenarios``; ``configs``: one :class:`ControllerConfig` per scenario, whose motor lag
    is not read, or ``None``), built by ``builder`` (a
    :class:`quadmanip.engine.VehicleBuilder` of the loops' vehicle, :func:`loop_flight`), to
    fly in a :class:`quadmanip.engine.Session` of your own beside its built-in vehicles."""
    scenarios = [s if isinstance(s, Scenario) else load_scenario(s) for s in scenarios]
    loops = list(loops)
    if len(loops) != len(scenarios) or not all(isinstance(lp, ClosedLoop) for lp in loops):
        raise ParameterError(f"loops must be one ClosedLoop per scenario ({len(scenarios)}); "
                             f"got {loops!r}")
    configs = [ControllerConfig()] * len(scenarios) if configs is None else list(configs)
    flown = []
    for i, (sc, lp) in enumerate(zip(scenarios, loops, strict=True)):
        design, sc, _ = loop_flight(lp, sc)
        if design != builder.params:
            raise ParameterError(f"loops[{i}] flies another vehicle than the builder's "
                                 f"(its plant's VehicleParams); build it with "
                                 f"VehicleBuilder(loop_flight(loop, scenario)[0])")
        flown.append(sc)
    by_index = _loop_vehicles(builder, range(len(flown)), flown, configs, loops)
    return [by_index[i] for i in range(len(flown))]


def _compiled_estimator(loop: ClosedLoop, events) -> bool:
    """Whether the engine's compiled window estimator runs ``loop``'s load estimator: it is
    the window estimator at its model's g (or none), and the controller reads the engine's
    sensing (perfect, or the scenario's noise), which that estimator samples; with sensors of
    yours, or events of yours that may set some, the estimator runs from Python on the
    controller's own measurement (:attr:`~quadmanip.engine.build.Vehicle.own_estimator`)."""
    return _window_or_none(loop) and type(loop.sensors) is PerfectSensors and not events


def _loop_vehicles(builder, indices, scenarios, configs, loops, events=()) -> dict:
    """The engine's vehicles of the loops ``indices`` (of ``loops``, flying ``scenarios``:
    each already on its loop's root joint, :func:`loop_flight`), built by ``builder`` (the
    design of their plants), one :class:`~quadmanip.interfaces.PerVehicle` per group of
    alike controllers; ``events``: events of yours that they fly with;
    ``{index: vehicle}``."""
    from .engine.outside import build_outside_vehicles
    from .interfaces import PerVehicle

    out = {}
    for group in _per_vehicle_groups(indices, loops).values():
        compiled = [_compiled_estimator(loops[i], events) for i in group]
        vehicles = build_outside_vehicles(
            builder, [scenarios[i] for i in group],
            PerVehicle([loops[i].controller for i in group]),
            [_outside_config(configs[i], loops[i].motor_time_constant_s) for i in group],
            [loops[i].allocation for i in group],
            [_plant_world(loops[i].plant) for i in group],
            [lp.estimator if c else None for lp, c in
             zip((loops[i] for i in group), compiled, strict=True)],
            [loop_flight(loops[i], scenarios[i])[2] for i in group])
        for i, vehicle, c in zip(group, vehicles, compiled, strict=True):
            if type(loops[i].sensors) is not PerfectSensors:  # read from Python each step
                vehicle.own_sensors = loops[i].sensors
            if not c and loops[i].estimator is not None:  # run from Python
                vehicle.own_estimator = loops[i].estimator
        out.update(zip(group, vehicles, strict=True))
    return out
