"""The dated events of a scenario, its arrays of tables (``[[waypoints]]``, ``[[arm_targets]]``,
``[[disturbances]]``, ``[[load_mass_changes]]``, ``[[rotor_faults]]``): one frozen, validated
dataclass each, and the tolerance [s] with which their times are compared.
"""

from __future__ import annotations

from dataclasses import dataclass

from ..plant_inputs import ExternalForce
from ..scenario_bounds import _bounded, _bounded_integer, _bounded_vector, _choice, _set
from ..urdf import ARM_TIP_LINK, BASE_LINK, END_EFFECTOR_FRAME, LOAD_LINK

TIME_TOLERANCE_S = 1e-9
"""Tolerance [s] when comparing a sample time with an event time."""
DISTURBANCE_FRAMES = (
    BASE_LINK,
    "arm_link1",
    "arm_link2",
    ARM_TIP_LINK,
    END_EFFECTOR_FRAME,
    LOAD_LINK,
)
"""Frames a disturbance may be attached to (URDF names)."""


@dataclass(frozen=True)
class PositionWaypoint:
    """From ``time_s`` on, the position reference is ``position_world_m`` and yaw ``yaw_rad``.

    Attributes:
        time_s: Time of the step [s].
        position_world_m: Desired position pd in the world [m].
        yaw_rad: Desired yaw ψd [rad].
    """

    time_s: float
    position_world_m: tuple[float, float, float]
    yaw_rad: float = 0.0

    def __post_init__(self) -> None:
        o = "PositionWaypoint"
        _set(self, "time_s", _bounded(o, "time_s", self.time_s))
        _set(
            self, "position_world_m", _bounded_vector(o, "position_world_m", self.position_world_m)
        )
        _set(self, "yaw_rad", _bounded(o, "yaw_rad", self.yaw_rad))


@dataclass(frozen=True)
class ArmTarget:
    """From ``time_s`` on, the arm joint targets are ``angles_rad`` (a step; filtered later).

    Attributes:
        time_s: Time of the step [s].
        angles_rad: Targets of (yaw, shoulder, elbow) [rad].
    """

    time_s: float
    angles_rad: tuple[float, float, float]

    def __post_init__(self) -> None:
        _set(self, "time_s", _bounded("ArmTarget", "time_s", self.time_s))
        _set(self, "angles_rad", _bounded_vector("ArmTarget", "angles_rad", self.angles_rad))


@dataclass(frozen=True)
class Disturbance:
    """A constant force, given in the world frame, applied at a point of a frame.

    Attributes:
        force_world_N: Force in the world frame [N].
        start_s: Start time [s].
        duration_s: How long it acts [s] (``start_s <= t < start_s + duration_s``).
        frame: URDF frame the point is attached to (one of :data:`DISTURBANCE_FRAMES`).
        point_local_m: Point of application in that frame [m].
    """

    force_world_N: tuple[float, float, float]
    start_s: float
    duration_s: float
    frame: str = LOAD_LINK
    point_local_m: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        o = "Disturbance"
        _set(self, "force_world_N", _bounded_vector(o, "force_world_N", self.force_world_N))
        _set(self, "start_s", _bounded(o, "start_s", self.start_s))
        _set(self, "duration_s", _bounded(o, "duration_s", self.duration_s))
        _set(self, "frame", _choice(f"{o}.frame", self.frame, DISTURBANCE_FRAMES))
        _set(self, "point_local_m", _bounded_vector(o, "point_local_m", self.point_local_m))

    @property
    def end_s(self) -> float:
        """Time the force stops [s]."""
        return self.start_s + self.duration_s

    def is_active(self, t_s: float) -> bool:
        """True when ``start_s <= t_s < end_s`` (with :data:`TIME_TOLERANCE_S`)."""
        return self.start_s - TIME_TOLERANCE_S <= t_s < self.end_s - TIME_TOLERANCE_S

    def to_external_force(self):
        """The same force as a :class:`quadmanip.plant.ExternalForce` for ``Plant.step``."""
        return ExternalForce(
            force_world_N=self.force_world_N, frame=self.frame, point_local_m=self.point_local_m
        )


@dataclass(frozen=True)
class LoadMassChange:
    """At ``time_s`` the plant's load becomes ``mass_kg`` (0: dropped; > 0: grasped).

    Attributes:
        time_s: Time of the change [s].
        mass_kg: New load mass [kg], >= 0.
    """

    time_s: float
    mass_kg: float

    def __post_init__(self) -> None:
        _set(self, "time_s", _bounded("LoadMassChange", "time_s", self.time_s))
        _set(self, "mass_kg", _bounded("LoadMassChange", "mass_kg", self.mass_kg))


@dataclass(frozen=True)
class RotorFault:
    """From ``time_s`` on, rotor ``rotor`` gives ``thrust_factor`` of its nominal thrust.

    Attributes:
        time_s: Time the fault appears [s].
        rotor: Rotor number 1..4 (numbering of :mod:`quadmanip.rotors`).
        thrust_factor: Remaining fraction of thrust (and drag) in [0, 1]; 0.7 = 30 % loss,
            0 = the rotor is lost.
    """

    time_s: float
    rotor: int
    thrust_factor: float

    def __post_init__(self) -> None:
        _set(self, "time_s", _bounded("RotorFault", "time_s", self.time_s))
        _set(self, "rotor", _bounded_integer("RotorFault", "rotor", self.rotor))
        _set(self, "thrust_factor", _bounded("RotorFault", "thrust_factor", self.thrust_factor))



_EVENT_FIELDS = {
    "waypoints": PositionWaypoint,
    "arm_targets": ArmTarget,
    "disturbances": Disturbance,
    "load_mass_changes": LoadMassChange,
    "rotor_faults": RotorFault,
}
"""Scenario field (the TOML array of tables) -> the dataclass of its items."""
