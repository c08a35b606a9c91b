"""The interfaces of the closed loop: each arrow of the data flow is one small Protocol.

::

    URDF → model → plant ⇄ (sensors → controller → allocation → motors) → recorder → results
                      ↑ events (pushes, gusts, rotor faults, load changes, noise)

* :class:`Controller`: initial state, then a :class:`Command` (collective thrust, body torque,
  arm joint torques) from a :class:`Measurement` and a :class:`Reference`; told when the load
  estimate changes. First implementation: :class:`quadmanip.control.PaperController`.
* :class:`PlantInterface`: steps ``(q, v)`` with rotor speeds, arm torques and applied
  wrenches (:class:`quadmanip.plant.PlantInput`); implementations: :class:`quadmanip.Plant`
  (free flyer or pivot bench), :class:`quadmanip.mujoco_plant.MujocoPlant`.
* :class:`Sensors`: between the true state and what the controller reads
  (:class:`quadmanip.sensors.PerfectSensors`, :class:`quadmanip.sensors.NoisySensors`).
* :class:`LoadEstimator`: may run for the whole flight; the loop hands every NEW estimate to
  the controller (bumplessly), as often as it changes.
* :class:`Event`: a push, a gust, a rotor fault, a load change or sensor noise; the runner
  plays each event's actions at their step (:mod:`quadmanip.events`).
* :class:`BatchController`: a controller of N vehicles at once, over arrays with a leading
  vehicle axis (:class:`BatchMeasurement`, :class:`BatchReference` in, :class:`BatchCommand`
  out, written in place), with its own recorded :class:`Signal` s; the engine flies it on its
  compiled plant step (:mod:`quadmanip.engine.outside`). :class:`PerVehicle` adapts N
  :class:`Controller` s to it.

Every evolving quantity is passed in and returned (frozen states); components hold only
frozen settings and never mutate another component's model.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

import numpy as np

__all__ = [
    "Measurement",
    "Reference",
    "Command",
    "Controller",
    "ControllerOptions",
    "controller_options",
    "PlantInterface",
    "Sensors",
    "LoadEstimator",
    "Event",
    "check_component",
    "check_log_signals",
    "check_command",
    "check_measurement",
    "check_plant_step",
    "check_estimate",
    "estimator_sample",
    "Signal",
    "BatchMeasurement",
    "BatchReference",
    "BatchCommand",
    "BatchController",
    "PerVehicle",
    "check_batch_controller",
    "check_batch_command",
    "check_batch_finite",
    "check_batch_estimating",
    "MEASUREMENT_COLUMNS",
]


@dataclass(frozen=True)
class Measurement:
    """What the controllers read from the vehicle.

    Attributes:
        position_world_m: Base position O in the world [m].
        velocity_world_m_s: Velocity of O in the WORLD frame [m/s].
        quat_wxyz: Base attitude (w, x, y, z), body to world.
        rate_body_rad_s: Body angular velocity w [rad/s], base frame.
        arm_angles_rad: Arm joint angles [rad].
        arm_rates_rad_s: Arm joint rates [rad/s].
    """

    position_world_m: np.ndarray
    velocity_world_m_s: np.ndarray
    quat_wxyz: np.ndarray
    rate_body_rad_s: np.ndarray
    arm_angles_rad: np.ndarray
    arm_rates_rad_s: np.ndarray


@dataclass(frozen=True)
class Reference:
    """References of one step: a flat output with its derivatives, and the arm's targets.

    Attributes:
        position_world_m: Desired position of O [m], world frame.
        yaw_rad: Desired yaw ψd [rad] (ZYX).
        arm_targets_rad: Arm joint targets [rad] (a servo may filter them).
        velocity_world_m_s: Desired velocity of O [m/s], world frame (zero for a set point).
        accel_world_m_s2: Desired acceleration of O [m/s²], world frame (zero for a set point).
        yaw_rate_rad_s: Desired yaw rate dψd/dt [rad/s] (zero for a set point).

    The scenarios' waypoints are set points (their derivatives are zero); a tracking
    controller reads the derivatives of references that have them.
    """

    position_world_m: np.ndarray
    yaw_rad: float = 0.0
    arm_targets_rad: np.ndarray = field(default_factory=lambda: np.zeros(3))
    velocity_world_m_s: np.ndarray = field(default_factory=lambda: np.zeros(3))
    accel_world_m_s2: np.ndarray = field(default_factory=lambda: np.zeros(3))
    yaw_rate_rad_s: float = 0.0


@dataclass(frozen=True)
class Command:
    """What a controller asks of the actuators in one step.

    Attributes:
        thrust_N: Collective thrust u [N] along z_b.
        torque_body_Nm: Torque Γ (3,) [N·m] on the base, base frame, about O.
        arm_torque_Nm: Arm joint torques (3,) [N·m] (``arm_yaw, arm_shoulder, arm_elbow``).
        log: Values of the controller's :attr:`Controller.log_signals`, in that order (names
            of :data:`quadmanip.results.SERIES`; empty when it declares none).
    """

    thrust_N: float
    torque_body_Nm: np.ndarray
    arm_torque_Nm: np.ndarray
    log: tuple[Any, ...] = ()


@runtime_checkable
class Controller(Protocol):
    """A controller of the whole vehicle (flight and arm).

    ``log_signals`` names the recorded series (of :data:`quadmanip.results.SERIES`) that
    :attr:`Command.log` fills; the others stay NaN / False. The series the loop records
    itself (:data:`quadmanip.series.LOOP_SERIES`: the command, the rotors, the load estimate,
    the truth) are not the controller's to fill (:func:`check_log_signals` refuses them).

    Two attributes are optional, with the defaults of :class:`ControllerOptions`:
    ``mass_without_load_kg`` and ``torque_limit_body_Nm``. The loops read them once, through
    :func:`controller_options` (which checks them), never per step.
    """

    log_signals: Sequence[str]

    def initial_state(self, measurement: Measurement, load_mass_estimate_kg: float) -> Any:
        """State at t = 0, assuming a load of ``load_mass_estimate_kg`` [kg]."""
        ...

    def compute(
        self, state: Any, measurement: Measurement, reference: Reference, dt_s: float
    ) -> tuple[Command, Any]:
        """The command for this step and the state for the next one (``dt_s`` [s] later)."""
        ...

    def switch_load_estimate(
        self, state: Any, load_mass_kg: float, measurement: Measurement, reference: Reference
    ) -> Any:
        """The state with a new load estimate [kg] (bumpless: the command stays continuous)."""
        ...


@dataclass(frozen=True)
class ControllerOptions:
    """The optional attributes of a :class:`Controller` (:func:`controller_options`).

    Attributes:
        mass_without_load_kg: The mass [kg] the controller flies without load: the rotors
            start at the speeds that hover it (motor lag), and the scenario's load estimator
            subtracts it. ``None``: the vehicle's own mass without load.
        torque_limit_body_Nm: The bound (3,) [N·m] of its body torque, base frame (the plots'
            limit lines), or ``None``: the paper's outer attitude bound.
    """

    mass_without_load_kg: float | None = None
    torque_limit_body_Nm: tuple[float, float, float] | None = None


def controller_options(controller: Any) -> ControllerOptions:
    """The optional attributes of ``controller`` (absent: ``None``), checked: a positive
    finite mass [kg], three positive finite torques [N·m]; else an
    :class:`~quadmanip.errors.InterfaceError` naming the value and what is accepted."""
    from .errors import InterfaceError

    mass = getattr(controller, "mass_without_load_kg", None)
    limit = getattr(controller, "torque_limit_body_Nm", None)
    if mass is not None:
        number = isinstance(mass, (int, float, np.integer, np.floating)) and not isinstance(
            mass, bool)
        mass = float(mass) if number else math.nan
        if not (math.isfinite(mass) and mass > 0.0):
            raise InterfaceError(
                f"{_who(controller)}.mass_without_load_kg = "
                f"{controller.mass_without_load_kg!r} is not accepted: expected "
                f"a positive finite mass [kg], or None (the vehicle's own)")
    if limit is not None:
        try:
            bound = () if isinstance(limit, (str, bytes)) else tuple(float(x) for x in limit)
        except (TypeError, ValueError):
            bound = ()
        if len(bound) != 3 or not all(math.isfinite(x) and x > 0.0 for x in bound):
            raise InterfaceError(
                f"{_who(controller)}.torque_limit_body_Nm = {limit!r} is not accepted: "
                f"expected three positive finite torques [N·m], or None (the paper's bound)")
        limit = bound
    return ControllerOptions(mass, limit)


@runtime_checkable
class PlantInterface(Protocol):
    """A simulated vehicle: its own model holds the TRUE load."""

    model: Any
    rotors: Any

    def step(self, q: np.ndarray, v: np.ndarray, inp: Any, dt_s: float):
        """``(q_next, v_next)`` after ``dt_s`` [s] with inputs ``inp`` held constant."""
        ...

    def set_load_mass(self, mass_kg: float) -> None:
        """Change the true load mass [kg]."""
        ...


@runtime_checkable
class Sensors(Protocol):
    """From the true state to what the controller reads."""

    def measure(self, q: np.ndarray, v: np.ndarray) -> Measurement:
        """The measurement of the state ``(q, v)`` (Pinocchio layout)."""
        ...


@runtime_checkable
class LoadEstimator(Protocol):
    """Estimates the unknown load mass m_l [kg]; its state is passed in and returned."""

    def initial_state(self) -> Any:
        """State before the first sample."""
        ...

    def update(self, state: Any, t_s: float, thrust_N: float, measurement: Measurement) -> Any:
        """New state after the sample at ``t_s`` [s] of the commanded collective thrust u [N]
        and the measurement the controller read at that step."""
        ...

    def estimate(self, state: Any) -> float | None:
        """The current estimate m̂_l [kg], or ``None`` while there is none."""
        ...


@runtime_checkable
class Event(Protocol):
    """Something that happens to the world at given times (see :mod:`quadmanip.events`)."""

    def actions(self, dt_s: float, n_steps: int) -> Sequence[tuple[int, Any]]:
        """``(step index, action)`` pairs; ``action(world)`` is called before that step."""
        ...


# ------------------------------------------------------------------------ checks at the edge
_REQUIRED = {
    "controller": ("initial_state", "compute", "switch_load_estimate"),
    "plant": ("step", "set_load_mass"),
    "sensors": ("measure",),
    "estimator": ("initial_state", "update", "estimate"),
    "event": ("actions",),
}
_PLANT_ATTRIBUTES = ("model", "rotors")


def _who(obj: Any) -> str:
    return f"{type(obj).__module__}.{type(obj).__qualname__}"


def is_builtin(obj: Any) -> bool:
    """Whether ``obj`` is one of quadmanip's own components (their outputs are trusted)."""
    return type(obj).__module__.startswith("quadmanip.")


def check_component(obj: Any, kind: str) -> Any:
    """``obj`` if it has every method of its interface (``kind``: controller, plant, sensors,
    estimator or event), else an :class:`~quadmanip.errors.InterfaceError` naming it, the
    missing method and the interface."""
    from .errors import InterfaceError

    missing = [m for m in _REQUIRED[kind] if not callable(getattr(obj, m, None))]
    if kind == "plant":
        missing += [f"{a} (attribute)" for a in _PLANT_ATTRIBUTES if not hasattr(obj, a)]
    if missing:
        raise InterfaceError(
            f"{kind} {_who(obj)} does not implement quadmanip.interfaces."
            f"{'PlantInterface' if kind == 'plant' else kind.capitalize()}: missing "
            f"{', '.join(missing)} (needs {', '.join(_REQUIRED[kind])})"
        )
    return obj


def check_plant_step(out: Any, plant: Any, nq: int, nv: int) -> tuple[np.ndarray, np.ndarray]:
    """What a plant of yours returned from ``step``, checked: ``(q_next, v_next)`` arrays of
    ``nq`` and ``nv`` floats (the model's state sizes), else an
    :class:`~quadmanip.errors.InterfaceError` naming the plant and the value; non-finite
    values pass (the stop rule reports them as a divergence)."""
    from ._validate import array
    from .errors import InterfaceError

    who = f"{type(plant).__qualname__}.step"
    if not (isinstance(out, tuple) and len(out) == 2):
        raise InterfaceError(f"{who} must return (q_next, v_next); got {out!r}"[:300])
    q_next = array(f"{who}: q_next", out[0], (nq,), InterfaceError, check_finite=False)
    v_next = array(f"{who}: v_next", out[1], (nv,), InterfaceError, check_finite=False)
    return q_next, v_next


def check_log_signals(controller: Any) -> tuple[str, ...]:
    """The controller's ``log_signals`` as a tuple of names of recorded series (not those the
    loop records itself, :data:`quadmanip.series.LOOP_SERIES`), else an InterfaceError naming
    the bad entry and the accepted names."""
    from .errors import InterfaceError
    from .series import LOOP_SERIES, SERIES

    signals = getattr(controller, "log_signals", ())
    known = [s.name for s in SERIES if s.name not in LOOP_SERIES]
    if isinstance(signals, (str, bytes)) or not isinstance(signals, Sequence):
        raise InterfaceError(
            f"{_who(controller)}.log_signals must be a sequence of series names; got "
            f"{signals!r}"
        )
    for name in signals:
        if name in LOOP_SERIES:
            raise InterfaceError(
                f"{_who(controller)}.log_signals names {name!r}, a series the loop records "
                f"itself (its command, the rotors, the load estimate and the truth); accepted: "
                f"{', '.join(known)}")
        if name not in known:
            raise InterfaceError(
                f"{_who(controller)}.log_signals names {name!r}, not a recorded series; "
                f"accepted: {', '.join(known)}"
            )
    if len(set(signals)) != len(signals):
        raise InterfaceError(f"{_who(controller)}.log_signals names a series twice: {signals!r}")
    return tuple(signals)


def check_command(command: Any, controller: Any, n_log: int) -> Command:
    """The command a controller of yours returned, checked: a :class:`Command` with a finite
    thrust [N], a (3,) body torque [N·m], a (3,) arm torque [N·m] and one log value per
    declared signal; else an InterfaceError naming the controller, the field and the value."""
    from ._validate import array, real
    from .errors import InterfaceError

    where = f"{_who(controller)}.compute"
    if not isinstance(command, Command):
        raise InterfaceError(
            f"{where} must return (Command, state); its command is {command!r} "
            f"({type(command).__name__})"
        )
    real(f"{where}: Command.thrust_N [N]", command.thrust_N, error=InterfaceError)
    array(f"{where}: Command.torque_body_Nm", command.torque_body_Nm, (3,), InterfaceError,
          "[N·m]")  # fmt: skip
    array(f"{where}: Command.arm_torque_Nm", command.arm_torque_Nm, (3,), InterfaceError,
          "[N·m]")  # fmt: skip
    if len(command.log) != n_log:
        raise InterfaceError(
            f"{where}: Command.log has {len(command.log)} values; log_signals declares {n_log}"
        )
    return command


def check_measurement(measurement: Any, sensors: Any, n_arm: int = 3) -> Measurement:
    """What sensors of yours returned, checked: a :class:`Measurement` of finite arrays of
    the right shapes; else an InterfaceError naming the sensors, the field and the value."""
    from ._validate import array
    from .errors import InterfaceError

    where = f"{_who(sensors)}.measure"
    if not isinstance(measurement, Measurement):
        raise InterfaceError(
            f"{where} must return a Measurement; got {measurement!r} "
            f"({type(measurement).__name__})"
        )
    for name, shape in (("position_world_m", (3,)), ("velocity_world_m_s", (3,)),
                        ("quat_wxyz", (4,)), ("rate_body_rad_s", (3,)),
                        ("arm_angles_rad", (n_arm,)), ("arm_rates_rad_s", (n_arm,))):  # fmt: skip
        array(f"{where}: Measurement.{name}", getattr(measurement, name), shape, InterfaceError)
    return measurement


def estimator_sample(estimator: Any, state: Any, t_s: float, thrust_N: float,
                     measurement: Measurement, switched: bool, estimate_kg: float):
    """One sample of a load estimator and the rule of its hand-over to the controller:
    ``(state, new)``, its state after the sample at ``t_s`` [s] of the commanded collective
    thrust ``thrust_N`` [N], and the estimate [kg] to hand over now (checked,
    :func:`check_estimate`), or ``None``: none yet, or the one the controller has
    (``estimate_kg`` once ``switched``). The engine's Python controllers
    (:class:`quadmanip.engine.outside.ControllerGroup`) follow it; the compiled window
    estimator is its compiled form (tested equal, ``tests/test_outside_controller.py``)."""
    state = estimator.update(state, t_s, thrust_N, measurement)
    estimate = estimator.estimate(state)
    if estimate is None or (switched and estimate == estimate_kg):
        return state, None
    return state, float(check_estimate(estimate, estimator))


ESTIMATE_RANGE_KG = (0.0, 100.0)
"""Accepted load estimates [kg] (the range of ``Scenario.load_mass_estimate_initial_kg``)."""


def check_estimate(value: Any, estimator: Any) -> float:
    """A load estimate [kg] an estimator handed over: a finite number in
    :data:`ESTIMATE_RANGE_KG`; else an InterfaceError naming the estimator and the value."""
    from ._validate import is_real
    from .errors import InterfaceError

    lo, hi = ESTIMATE_RANGE_KG
    x = float(value) if is_real(value) else math.nan
    if not (math.isfinite(x) and lo <= x <= hi):
        raise InterfaceError(
            f"{_who(estimator)}.estimate returned {value!r}; expected None (no estimate yet) "
            f"or a load mass in [{lo:g}, {hi:g}] kg"
        )
    return x


# ------------------------------------------------------------------ controllers of N vehicles
@dataclass(frozen=True)
class Signal:
    """One recorded signal of a :class:`BatchController` (one value of ``shape`` per vehicle
    and recorded step).

    Attributes:
        name: A Python identifier, e.g. ``tilt_error_rad``. A name of
            :data:`quadmanip.series.SERIES` is that series (it must then have its shape;
            the series the loop records itself, :data:`quadmanip.series.LOOP_SERIES`, are
            refused); any other name is read from the result with
            :meth:`quadmanip.results.SimulationResult.signal`.
        shape: Trailing shape of one value (``()``: a scalar per vehicle and sample).
        unit: Its unit, e.g. ``"rad"``, ``"N·m"`` (``""``: none).
        description: Meaning and frame.
    """

    name: str
    shape: tuple[int, ...] = ()
    unit: str = ""
    description: str = ""


MEASUREMENT_COLUMNS = (
    ("position_world_m", 0, 3), ("velocity_world_m_s", 3, 6), ("quat_wxyz", 6, 10),
    ("rate_body_rad_s", 10, 13), ("arm_angles_rad", 13, 16), ("arm_rates_rad_s", 16, 19),
)
"""Where the fields of :class:`BatchMeasurement` lie in a row of
:func:`quadmanip.engine.step.observe_all` (19 floats a vehicle): ``(field, start, stop)``."""


@dataclass(frozen=True)
class BatchMeasurement:
    """What a :class:`BatchController` reads, one row per vehicle (the fields of
    :class:`Measurement` with a leading vehicle axis N).

    Attributes:
        position_world_m: (N, 3) base position O [m], world frame.
        velocity_world_m_s: (N, 3) velocity of O [m/s], world frame.
        quat_wxyz: (N, 4) base attitude (w, x, y, z), body to world.
        rate_body_rad_s: (N, 3) body angular velocity [rad/s], base frame.
        arm_angles_rad: (N, 3) arm joint angles [rad].
        arm_rates_rad_s: (N, 3) arm joint rates [rad/s].
    """

    position_world_m: np.ndarray
    velocity_world_m_s: np.ndarray
    quat_wxyz: np.ndarray
    rate_body_rad_s: np.ndarray
    arm_angles_rad: np.ndarray
    arm_rates_rad_s: np.ndarray

    @classmethod
    def of_rows(cls, rows: np.ndarray) -> BatchMeasurement:
        """Views of ``rows`` ((N, 19): :data:`MEASUREMENT_COLUMNS`), no copies."""
        return cls(*(rows[:, a:b] for _, a, b in MEASUREMENT_COLUMNS))

    def row(self, j: int) -> Measurement:
        """Vehicle ``j``'s :class:`Measurement` (views of the rows, no copies)."""
        return Measurement(self.position_world_m[j], self.velocity_world_m_s[j],
                           self.quat_wxyz[j], self.rate_body_rad_s[j], self.arm_angles_rad[j],
                           self.arm_rates_rad_s[j])


@dataclass(frozen=True)
class BatchReference:
    """The references of one step, one row per vehicle (the fields of :class:`Reference`).

    Attributes:
        position_world_m: (N, 3) desired position of O [m], world frame.
        yaw_rad: (N,) desired yaw ψd [rad] (ZYX).
        arm_targets_rad: (N, 3) arm joint targets [rad].
        velocity_world_m_s: (N, 3) desired velocity of O [m/s], world frame.
        accel_world_m_s2: (N, 3) desired acceleration of O [m/s²], world frame.
        yaw_rate_rad_s: (N,) desired yaw rate [rad/s].
    """

    position_world_m: np.ndarray
    yaw_rad: np.ndarray
    arm_targets_rad: np.ndarray
    velocity_world_m_s: np.ndarray
    accel_world_m_s2: np.ndarray
    yaw_rate_rad_s: np.ndarray

    @classmethod
    def zeros(cls, n: int) -> BatchReference:
        """References of ``n`` vehicles, all zero (rows to fill in place)."""
        return cls(np.zeros((n, 3)), np.zeros(n), np.zeros((n, 3)), np.zeros((n, 3)),
                   np.zeros((n, 3)), np.zeros(n))

    def row(self, j: int) -> Reference:
        """Vehicle ``j``'s :class:`Reference` (array fields: views of the rows)."""
        return Reference(self.position_world_m[j], float(self.yaw_rad[j]),
                         self.arm_targets_rad[j], self.velocity_world_m_s[j],
                         self.accel_world_m_s2[j], float(self.yaw_rate_rad_s[j]))


@dataclass
class BatchCommand:
    """What a :class:`BatchController` asks of the actuators in one step, one row per
    vehicle; preallocated by the loop and written in place by
    :meth:`BatchController.compute`.

    Attributes:
        thrust_N: (N,) collective thrust u [N] along z_b.
        torque_body_Nm: (N, 3) torque Γ on the base [N·m], base frame, about O.
        arm_torque_Nm: (N, 3) arm joint torques [N·m].
        signals: One (N, *shape) array per declared :class:`Signal`, by name (the value of
            this step, recorded at the recorded steps).
    """

    thrust_N: np.ndarray
    torque_body_Nm: np.ndarray
    arm_torque_Nm: np.ndarray
    signals: dict[str, np.ndarray]

    @classmethod
    def allocate(cls, n: int, signals: Sequence[Signal] = ()) -> BatchCommand:
        """Rows of ``n`` vehicles (commands zero, signals NaN)."""
        return cls(np.zeros(n), np.zeros((n, 3)), np.zeros((n, 3)),
                   {s.name: np.full((n, *s.shape), np.nan) for s in signals})


@runtime_checkable
class BatchController(Protocol):
    """A controller of N vehicles at once: every argument has a leading vehicle axis N, and
    the outputs are written into preallocated arrays (the engine flies it on its compiled
    plant step: :mod:`quadmanip.engine.outside`).

    Attributes:
        signals: Its recorded signals (:class:`Signal`), filled by :meth:`compute` in
            ``out.signals``.
        state_size: Floats of state per vehicle (its state is an (N, state_size) array the
            loop holds and passes in; 0: none, or held by the controller itself).
        mass_without_load_kg: The mass [kg] the rotors start hovering for (the motor lag's
            initial speeds), or ``None``: the vehicle's mass without load.
        torque_limit_body_Nm: The body torque bound (3,) [N·m] the plots show, or ``None``:
            the paper's outer attitude bound.
    """

    signals: tuple[Signal, ...]
    state_size: int
    mass_without_load_kg: float | None
    torque_limit_body_Nm: tuple[float, float, float] | None

    def initial_state(
        self, measurement: BatchMeasurement, load_mass_estimate_kg: np.ndarray,
        state_out: np.ndarray,
    ) -> None:
        """Write the state at t = 0 into ``state_out`` (N, state_size), assuming the loads
        ``load_mass_estimate_kg`` (N,) [kg]."""
        ...

    def compute(
        self, state: np.ndarray, measurement: BatchMeasurement, reference: BatchReference,
        dt_s: float, out: BatchCommand,
    ) -> None:
        """Write this step's commands (and signals) into ``out`` and advance ``state``
        (N, state_size) in place to the next step's (``dt_s`` [s] later)."""
        ...

    # A controller flown with a load estimator also has (checked when the run is built,
    # :func:`check_batch_estimating`):
    #
    # def switch_load_estimate(self, state, positions, load_mass_estimate_kg, measurement,
    #                          reference) -> None:
    #     """Take the new load estimates [kg] (one per entry of ``positions``, the rows of
    #     the batch that have one) from the next step on, updating ``state`` in place;
    #     ``measurement`` and ``reference`` are this step's (the estimator ran after this
    #     step's ``compute``)."""


_BATCH_ATTRIBUTES = ("signals", "state_size", "mass_without_load_kg", "torque_limit_body_Nm")


def check_batch_controller(controller: Any) -> tuple[Signal, ...]:
    """The controller's signals, checked with the rest of its :class:`BatchController`
    interface (its methods and attributes; each signal a :class:`Signal` with an identifier
    for a name, not a series the loop records, a tuple of positive sizes, the shape of the
    series it names if it names one, a string unit; no name twice); else an InterfaceError
    naming the controller, the value and what is accepted."""
    from .errors import InterfaceError
    from .series import _SERIES_BY_NAME, LOOP_SERIES

    who = _who(controller)
    missing = [m for m in ("initial_state", "compute")
               if not callable(getattr(controller, m, None))]
    missing += [f"{a} (attribute)" for a in _BATCH_ATTRIBUTES if not hasattr(controller, a)]
    if missing:
        raise InterfaceError(
            f"batch controller {who} does not implement quadmanip.interfaces.BatchController: "
            f"missing {', '.join(missing)} (needs initial_state, compute, "
            f"{', '.join(_BATCH_ATTRIBUTES)})")
    size = controller.state_size
    if isinstance(size, bool) or not isinstance(size, (int, np.integer)) or size < 0:
        raise InterfaceError(f"{who}.state_size must be an integer >= 0 (floats of state per "
                             f"vehicle); got {size!r}")
    controller_options(controller)  # its hover mass and torque bound
    signals = controller.signals
    if isinstance(signals, (str, bytes)) or not isinstance(signals, Sequence):
        raise InterfaceError(f"{who}.signals must be a tuple of quadmanip.interfaces.Signal; "
                             f"got {signals!r}")
    seen: set[str] = set()
    for s in signals:
        if not isinstance(s, Signal):
            raise InterfaceError(f"{who}.signals holds {s!r}; accepted: "
                                 f"quadmanip.interfaces.Signal(name, shape, unit, description)")
        if not isinstance(s.name, str) or not s.name.isidentifier() or s.name in (
                "t_s", "q", "v") or s.name in LOOP_SERIES:
            raise InterfaceError(
                f"{who}.signals: signal name {s.name!r} is not accepted: expected a Python "
                f"identifier other than t_s, q, v and the series the loop records itself "
                f"({', '.join(LOOP_SERIES)})")
        if s.name in seen:
            raise InterfaceError(f"{who}.signals names {s.name!r} twice")
        seen.add(s.name)
        shape = s.shape
        if not (isinstance(shape, tuple) and all(
                isinstance(d, (int, np.integer)) and not isinstance(d, bool) and d >= 1
                for d in shape)):
            raise InterfaceError(f"{who}.signals: signal {s.name!r} has shape {shape!r}; "
                                 f"accepted: a tuple of sizes >= 1 (() for a scalar)")
        spec = _SERIES_BY_NAME.get(s.name)
        if spec is not None and tuple(shape) != spec.shape:
            raise InterfaceError(f"{who}.signals: signal {s.name!r} is the recorded series of "
                                 f"that name, of shape {spec.shape}; got shape {shape}")
        if not isinstance(s.unit, str) or not isinstance(s.description, str):
            raise InterfaceError(f"{who}.signals: signal {s.name!r} needs a string unit and "
                                 f"description; got {s.unit!r}, {s.description!r}")
    return tuple(signals)


_COMMAND_FIELDS = (("thrust_N", "[N]"), ("torque_body_Nm", "[N·m]"), ("arm_torque_Nm", "[N·m]"))


def check_batch_estimating(controller: Any) -> None:
    """That ``controller`` (a :class:`BatchController` flown with a load estimator) takes
    load estimates: a callable ``switch_load_estimate(state, positions,
    load_mass_estimate_kg, measurement, reference)``; else an InterfaceError naming it."""
    from .errors import InterfaceError

    if not callable(getattr(controller, "switch_load_estimate", None)):
        raise InterfaceError(
            f"batch controller {_who(controller)} flies with a load estimator but has no "
            "switch_load_estimate(state, positions, load_mass_estimate_kg, measurement, "
            "reference) to take its estimates (quadmanip.interfaces.BatchController)")


def check_batch_command(out: BatchCommand, controller: Any, n: int,
                        signals: Sequence[Signal]) -> None:
    """What ``controller.compute`` wrote into ``out`` for ``n`` vehicles, checked: float
    arrays of the shapes (N,), (N, 3), (N, 3) and an array of (N, *shape) per signal; else an
    InterfaceError naming the controller, the field, the value and what is accepted (the
    command's finiteness: :func:`check_batch_finite`)."""
    from .errors import InterfaceError

    shapes = ((n,), (n, 3), (n, 3))
    for (name, _), shape in zip(_COMMAND_FIELDS, shapes, strict=True):
        value = getattr(out, name)
        if not (value.__class__ is np.ndarray and value.shape == shape
                and value.dtype.kind == "f"):
            raise InterfaceError(
                f"{_who(controller)}.compute: BatchCommand.{name} must be a float array of "
                f"shape {shape}; got {type(value).__name__} of shape "
                f"{getattr(value, 'shape', None)}")
    held = out.signals
    if held.__class__ is dict and len(held) == len(signals):
        for s in signals:
            value = held.get(s.name)
            if value.__class__ is not np.ndarray or value.shape != (n, *s.shape):
                break
        else:
            return  # the usual case, checked in a few attribute reads
    where = f"{_who(controller)}.compute"
    if not isinstance(held, dict) or set(held) != {s.name for s in signals}:
        raise InterfaceError(f"{where}: BatchCommand.signals must hold the declared signals "
                             f"{[s.name for s in signals]}; got "
                             f"{list(held) if isinstance(held, dict) else held!r}")
    for s in signals:
        value = out.signals[s.name]
        if not (isinstance(value, np.ndarray) and value.shape == (n, *s.shape)):
            raise InterfaceError(
                f"{where}: BatchCommand.signals[{s.name!r}] must be an array of shape "
                f"{(n, *s.shape)}; got {type(value).__name__} of shape "
                f"{getattr(value, 'shape', None)}")


def check_batch_finite(out: BatchCommand, controller: Any, rows: np.ndarray) -> None:
    """The command of the vehicles ``rows`` (of ``out``) is finite; else an InterfaceError
    naming the controller, the field, the rows and their values."""
    from .errors import InterfaceError

    for name, unit in _COMMAND_FIELDS:
        value = getattr(out, name)[rows]
        finite = np.isfinite(value.reshape(len(value), -1)).all(axis=1)
        if not finite.all():
            bad = np.asarray(rows)[~finite]
            raise InterfaceError(
                f"{_who(controller)}.compute: BatchCommand.{name} must be finite {unit}; "
                f"vehicle rows {bad.tolist()[:8]} hold {value[~finite][:3].tolist()}")


class PerVehicle:
    """N single-vehicle :class:`Controller` s (one per vehicle, unchanged) as one
    :class:`BatchController`: it holds their Python states, hands each its
    :class:`Measurement` and :class:`Reference` (views of the rows) and writes each
    :class:`Command` into the rows. Its signals are the controllers' ``log_signals`` (names of
    :data:`quadmanip.series.SERIES`, with their shapes and units).

    The controllers must agree on ``log_signals`` and on the optional attributes the loop
    reads (``mass_without_load_kg``, ``torque_limit_body_Nm``); commands of your own
    controllers are checked (:func:`check_command`). A load estimator's new estimate reaches
    a controller through its ``switch_load_estimate``, after the step's ``compute``, with
    that step's measurement and reference (:meth:`switch_load_estimate`).

    Each controller's :class:`Measurement` and :class:`Reference` arrays are views of the
    batch's rows, which the loop overwrites every step (the same objects, step after step):
    a controller that keeps a value for a later step keeps a copy.
    """

    state_size = 0

    def __init__(self, controllers: Sequence[Any]) -> None:
        from .errors import InterfaceError
        from .series import _SERIES_BY_NAME, series_unit

        controllers = list(controllers)
        if not controllers:
            raise InterfaceError("PerVehicle needs at least one controller; got none")
        for c in controllers:
            check_component(c, "controller")
        names = check_log_signals(controllers[0])
        options = controller_options(controllers[0])
        self.mass_without_load_kg = options.mass_without_load_kg
        self.torque_limit_body_Nm = options.torque_limit_body_Nm
        for c in controllers[1:]:
            if check_log_signals(c) != names or controller_options(c) != options:
                raise InterfaceError(
                    f"the controllers of one PerVehicle must agree on log_signals, "
                    f"mass_without_load_kg and torque_limit_body_Nm; {_who(c)} differs from "
                    f"{_who(controllers[0])} (group them in separate PerVehicle)")
        self.controllers = controllers
        self.log_signals = names
        self.signals = tuple(
            Signal(name, _SERIES_BY_NAME[name].shape, series_unit(_SERIES_BY_NAME[name]),
                   _SERIES_BY_NAME[name].doc) for name in names)
        self.states: list[Any] = [None] * len(controllers)
        self._checked = [not is_builtin(c) for c in controllers]
        self._rows: tuple | None = None  # (batch measurement, reference, their rows)

    def initial_state(self, measurement: BatchMeasurement, load_mass_estimate_kg: np.ndarray,
                      state_out: np.ndarray) -> None:
        """Each controller's initial state (held here; ``state_out`` has no columns)."""
        for j, c in enumerate(self.controllers):
            self.states[j] = c.initial_state(measurement.row(j),
                                             float(load_mass_estimate_kg[j]))

    def switch_load_estimate(self, state: np.ndarray, positions, load_mass_estimate_kg,
                             measurement: BatchMeasurement,
                             reference: BatchReference) -> None:
        """Hand the estimates ``load_mass_estimate_kg`` [kg] to the controllers at
        ``positions`` (rows of the batch): each one's ``switch_load_estimate`` with its row's
        measurement and reference of this step."""
        for j, mass_kg in zip(positions, load_mass_estimate_kg, strict=True):
            j = int(j)
            self.states[j] = self.controllers[j].switch_load_estimate(
                self.states[j], float(mass_kg), measurement.row(j), reference.row(j))

    def compute(self, state: np.ndarray, measurement: BatchMeasurement,
                reference: BatchReference, dt_s: float, out: BatchCommand) -> None:
        """Each controller's command into its row of ``out``; its state advanced."""
        from .errors import InterfaceError

        states, n_log = self.states, len(self.log_signals)
        logs = [out.signals[name] for name in self.log_signals]
        thrust, torque, arm = out.thrust_N, out.torque_body_Nm, out.arm_torque_Nm
        rows = self._rows
        if rows is None or rows[0] is not measurement or rows[1] is not reference:
            rows = self._rows = (measurement, reference,
                                 [measurement.row(j) for j in range(len(states))],
                                 [reference.row(j) for j in range(len(states))])
        meas_rows, ref_rows = rows[2], rows[3]
        yaw, yaw_rate = reference.yaw_rad, reference.yaw_rate_rad_s
        for j, c in enumerate(self.controllers):
            ref = ref_rows[j]
            if ref.yaw_rad != yaw[j] or ref.yaw_rate_rad_s != yaw_rate[j]:  # floats: anew
                ref = ref_rows[j] = reference.row(j)
            result = c.compute(states[j], meas_rows[j], ref, dt_s)
            if self._checked[j]:
                if not (isinstance(result, tuple) and len(result) == 2):
                    raise InterfaceError(f"{type(c).__qualname__}.compute must return "
                                         f"(Command, state); got {result!r}")
                command = result[0]
                t, a = getattr(command, "torque_body_Nm", None), getattr(command,
                                                                         "arm_torque_Nm", None)
                if not (command.__class__ is Command and t.__class__ is np.ndarray
                        and t.shape == (3,) and a.__class__ is np.ndarray and a.shape == (3,)
                        and t.dtype.kind in "fi" and a.dtype.kind in "fi"
                        and len(command.log) == n_log
                        and command.thrust_N.__class__ in (float, np.float64)
                        and math.isfinite(command.thrust_N + t[0] + t[1] + t[2] + a[0] + a[1]
                                          + a[2])):
                    check_command(command, c, n_log)  # the full check and its message
            command, states[j] = result
            thrust[j] = command.thrust_N
            torque[j] = command.torque_body_Nm
            arm[j] = command.arm_torque_Nm
            for log, value in zip(logs, command.log, strict=True):
                log[j] = value
