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
