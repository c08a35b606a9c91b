"""What the plant is told: its integrator, its time step and, each step, a :class:`PlantInput`.

Value types and constants shared by :mod:`quadmanip.plant` (which re-exports them), the
other plants (:mod:`quadmanip.mujoco_plant`), the plant's kernels and the scenario's
checks, with no import of the plant itself.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from . import _validate as val
from .errors import StateError

__all__ = ["ExternalForce", "PlantInput", "INTEGRATORS", "MAX_STEP_S"]

INTEGRATORS = ("rkmk4", "semi_implicit_euler")
MAX_STEP_S = 0.02
"""Largest accepted integration step [s]: the arm's yaw joint is light and fast."""
_F64 = np.dtype(np.float64)


@dataclass(frozen=True)
class ExternalForce:
    """A force (and optional torque) given in the world frame, applied at a point.

    Attributes:
        force_world_N: Force in the world frame [N].
        frame: Name of the frame the point is attached to (e.g. ``end_effector``, ``base_link``).
        point_local_m: Point of application in that frame's coordinates [m].
        torque_world_Nm: Pure torque in the world frame [N·m].
    """

    force_world_N: tuple[float, float, float]
    frame: str = "end_effector"
    point_local_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    torque_world_Nm: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        for name in ("force_world_N", "point_local_m", "torque_world_Nm"):
            value = val.array(f"ExternalForce.{name}", getattr(self, name), (3,), StateError)
            object.__setattr__(self, name, tuple(float(x) for x in value))
        if not isinstance(self.frame, str):
            raise StateError(f"ExternalForce.frame must be a frame name (str); got {self.frame!r}")


@dataclass(frozen=True)
class PlantInput:
    """What acts on the plant during one step (held constant).

    Attributes:
        rotor_speed_rad_s: Speeds s_1..s_4 of the rotors [rad/s] (numbering: :mod:`rotors`).
        arm_torque_Nm: Torques of the arm joints ``arm_yaw, arm_shoulder, arm_elbow`` [N·m].
        external_forces: Forces in the world frame at named frames.
        rotor_thrust_factor: Per rotor, the fraction of its nominal thrust and drag it
            delivers (1 = healthy; 0.7 = a rotor that lost 30 % of its thrust) [-].
    """

    rotor_speed_rad_s: np.ndarray
    arm_torque_Nm: np.ndarray = field(default_factory=lambda: np.zeros(3))
    external_forces: tuple[ExternalForce, ...] = ()
    rotor_thrust_factor: np.ndarray | None = None

    def __post_init__(self) -> None:
        """Array-likes of the right shape become float arrays; anything else raises
        :class:`StateError` (finiteness is checked by :meth:`Plant.step`, cheaply)."""
        speed, arm, factor = self.rotor_speed_rad_s, self.arm_torque_Nm, self.rotor_thrust_factor
        forces = self.external_forces
        if (
            speed.__class__ is np.ndarray
            and speed.dtype is _F64
            and speed.shape == (4,)
            and arm.__class__ is np.ndarray
            and arm.dtype is _F64
            and arm.shape == (3,)
            and (factor is None or (factor.__class__ is np.ndarray and factor.shape == (4,)))
            and forces.__class__ is tuple
            and (not forces or all(f.__class__ is ExternalForce for f in forces))
        ):
            if factor is None or factor.dtype is _F64:
                return
        object.__setattr__(
            self,
            "rotor_speed_rad_s",
            val.array("PlantInput.rotor_speed_rad_s", speed, (4,), StateError, "[rad/s]", False),
        )
        object.__setattr__(
            self,
            "arm_torque_Nm",
            val.array("PlantInput.arm_torque_Nm", arm, (3,), StateError, "[N·m]", False),
        )
        if factor is not None:
            object.__setattr__(
                self,
                "rotor_thrust_factor",
                val.array("PlantInput.rotor_thrust_factor", factor, (4,), StateError, "", False),
            )
        if (
            isinstance(forces, (str, bytes, dict, ExternalForce))
            or not hasattr(forces, "__iter__")
            or not all(isinstance(f, ExternalForce) for f in forces)
        ):
            raise StateError(
                f"PlantInput.external_forces must be a tuple of ExternalForce; got {forces!r}"
            )
        object.__setattr__(self, "external_forces", tuple(forces))
