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
    "PlantInterface",
    "Sensors",
    "LoadEstimator",
    "Event",
    "check_component",
    "check_log_signals",
    "check_command",
    "check_measurement",
    "check_estimate",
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
    :attr:`Command.log` fills; the recorder leaves the others at NaN / False.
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


def check_log_signals(controller: Any) -> tuple[str, ...]:
    """The controller's ``log_signals`` as a tuple of names of recorded series, else an
    InterfaceError naming the bad entry and the accepted names."""
    from .errors import InterfaceError
    from .series import SERIES

    signals = getattr(controller, "log_signals", ())
    known = [s.name for s in SERIES]
    if isinstance(signals, (str, bytes)) or not isinstance(signals, Sequence):
        raise InterfaceError(
            f"{_who(controller)}.log_signals must be a sequence of series names; got "
            f"{signals!r}"
        )
    for name in signals:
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
