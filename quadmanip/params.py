"""Frozen, validated physical parameters of the aerial manipulator (SI units).

The defaults are the self-consistent set derived from §5 of the paper
(mT = 0.790 kg, ml = 0.110 kg, max|Γ1,2| = 0.4053 N·m, max|Γ3| = 0.154 N·m, max u = 11.5 N).
Frames: the base frame B has its origin O at the rotor plane centre, x forward, z along
the thrust. Every length is in [m], mass in [kg], inertia in [kg·m²] about the named point.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

from . import _validate as v

__all__ = [
    "BodyParams",
    "ArmParams",
    "LoadParams",
    "RotorParams",
    "LandingGearParams",
    "VehicleParams",
    "GRAVITY",
    "PAPER_TORQUE_BOUNDS_NM",
    "PAPER_THRUST_BOUND_N",
]

GRAVITY = 9.81
"""Gravity acceleration [m/s²]; the world frame is z up, gravity is ``-GRAVITY e3``."""

PAPER_TORQUE_BOUNDS_NM = (0.4053, 0.4053, 0.154)
"""The paper's bounds (§5) on |Γ1|, |Γ2|, |Γ3| [N·m], body frame: the default outer attitude
saturation levels M_i2 and the torque targets."""

PAPER_THRUST_BOUND_N = 11.5
"""The paper's bound (§5) on the collective thrust u [N]: the default largest command."""


@dataclass(frozen=True)
class BodyParams:
    """Quadrotor body (without arm, load or rotors' spin).

    Attributes:
        mass_kg: Body mass mq [kg], its centre of mass at O.
        inertia_kgm2: Principal moments about O in the base frame [kg·m²].
    """

    mass_kg: float = 0.600
    inertia_kgm2: tuple[float, float, float] = (2.5e-3, 2.5e-3, 4.5e-3)

    def __post_init__(self) -> None:
        object.__setattr__(self, "mass_kg", v.positive("BodyParams", "mass_kg", self.mass_kg, "kg"))
        object.__setattr__(
            self,
            "inertia_kgm2",
            v.principal_inertia("BodyParams", "inertia_kgm2", self.inertia_kgm2),
        )


@dataclass(frozen=True)
class ArmParams:
    """The 3-DOF anthropomorphic arm hanging under the body.

    Joint 1 (``arm_yaw``) turns about z_b at the pivot, joint 2 (``arm_shoulder``) swings the
    arm away from -z_b, joint 3 (``arm_elbow``) is relative to link 2. At zero angles the arm
    hangs straight down. Links are thin rods.

    Attributes:
        pivot_offset_m: Pivot position in the base frame [m] (the paper puts it at O).
        yaw_servo_mass_kg: Mass m1 of the yaw servo, centred at the pivot [kg].
        link2_mass_kg, link2_length_m, link2_com_m: m2, l1 and lc1 of the upper link.
        link3_mass_kg, link3_length_m, link3_com_m: m3, l2 and lc2 of the forearm.
        link_radius_m: Rod radius used for the link inertias and shapes [m].
        joint_limits_rad: (lower, upper) of each joint [rad].
        joint_effort_limit_Nm: Largest joint torque of each servo [N·m].
        joint_velocity_limit_rad_s: Largest joint rate [rad/s] (written in the URDF).
    """

    pivot_offset_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    yaw_servo_mass_kg: float = 0.030
    link2_mass_kg: float = 0.030
    link2_length_m: float = 0.07
    link2_com_m: float = 0.035
    link3_mass_kg: float = 0.020
    link3_length_m: float = 0.05
    link3_com_m: float = 0.025
    link_radius_m: float = 0.006
    joint_limits_rad: tuple[tuple[float, float], ...] = (
        (-6.2832, 6.2832),
        (-2.6180, 2.6180),
        (-2.6180, 2.6180),
    )
    joint_effort_limit_Nm: tuple[float, float, float] = (2.0, 2.0, 2.0)
    joint_velocity_limit_rad_s: tuple[float, float, float] = (10.0, 10.0, 10.0)

    def __post_init__(self) -> None:
        o = "ArmParams"
        object.__setattr__(
            self, "pivot_offset_m", v.vector(o, "pivot_offset_m", self.pivot_offset_m)
        )
        for name in (
            "yaw_servo_mass_kg",
            "link2_mass_kg",
            "link2_length_m",
            "link2_com_m",
            "link3_mass_kg",
            "link3_length_m",
            "link3_com_m",
            "link_radius_m",
        ):
            object.__setattr__(self, name, v.positive(o, name, getattr(self, name)))
        if self.link2_com_m > self.link2_length_m:
            raise v.ParameterError(
                f"{o}.link2_com_m = {self.link2_com_m} must lie on the link "
                f"(<= link2_length_m = {self.link2_length_m})"
            )
        if self.link3_com_m > self.link3_length_m:
            raise v.ParameterError(
                f"{o}.link3_com_m = {self.link3_com_m} must lie on the link "
                f"(<= link3_length_m = {self.link3_length_m})"
            )
        limits = tuple(
            tuple(v.vector(o, "joint_limits_rad", lim, 2)) for lim in self.joint_limits_rad
        )
        if len(limits) != 3 or any(lo >= hi for lo, hi in limits):
            raise v.ParameterError(
                f"{o}.joint_limits_rad must be three (lower, upper) pairs with lower < upper; "
                f"got {self.joint_limits_rad!r}"
            )
        object.__setattr__(self, "joint_limits_rad", limits)
        object.__setattr__(
            self,
            "joint_effort_limit_Nm",
            v.positive_vector(o, "joint_effort_limit_Nm", self.joint_effort_limit_Nm),
        )
        object.__setattr__(
            self,
            "joint_velocity_limit_rad_s",
            v.positive_vector(o, "joint_velocity_limit_rad_s", self.joint_velocity_limit_rad_s),
        )


@dataclass(frozen=True)
class LoadParams:
    """The load held at the tip of link 3 (a solid sphere centred at the tip).

    Attributes:
        mass_kg: Load mass ml [kg] (unknown to the controller). May be 0 (no load).
        radius_m: Sphere radius for inertia and display [m].
    """

    mass_kg: float = 0.110
    radius_m: float = 0.015

    def __post_init__(self) -> None:
        object.__setattr__(
            self, "mass_kg", v.non_negative("LoadParams", "mass_kg", self.mass_kg, "kg")
        )
        object.__setattr__(
            self, "radius_m", v.positive("LoadParams", "radius_m", self.radius_m, "m")
        )


@dataclass(frozen=True)
class RotorParams:
    """Four rotors in the "+" layout (see :mod:`quadmanip.rotors` for numbering and spins).

    Attributes:
        arm_length_m: Distance d from O to each rotor axis [m].
        thrust_coefficient_N_s2: b in f = b s² [N·s²/rad²].
        drag_coefficient_Nm_s2: k in Q = k s² [N·m·s²/rad²].
        max_speed_rad_s: Largest rotor speed s_max [rad/s].
        rotor_inertia_kgm2: Jr of each rotor about its spin axis [kg·m²] (eq. 14).
        motor_time_constant_s: First-order motor lag [s]; ``None`` = no lag (paper scenario).
    """

    arm_length_m: float = 0.141
    thrust_coefficient_N_s2: float = 5.87e-6
    drag_coefficient_Nm_s2: float = 1.57e-7
    max_speed_rad_s: float = 700.0
    rotor_inertia_kgm2: float = 2e-5
    motor_time_constant_s: float | None = None

    def __post_init__(self) -> None:
        o = "RotorParams"
        for name in (
            "arm_length_m",
            "thrust_coefficient_N_s2",
            "drag_coefficient_Nm_s2",
            "max_speed_rad_s",
        ):
            object.__setattr__(self, name, v.positive(o, name, getattr(self, name)))
        object.__setattr__(
            self,
            "rotor_inertia_kgm2",
            v.non_negative(o, "rotor_inertia_kgm2", self.rotor_inertia_kgm2),
        )
        if self.motor_time_constant_s is not None:
            object.__setattr__(
                self,
                "motor_time_constant_s",
                v.positive(o, "motor_time_constant_s", self.motor_time_constant_s, "s"),
            )

    @property
    def max_thrust_N(self) -> float:
        """Largest collective thrust 4 b s_max² [N]."""
        return 4.0 * self.thrust_coefficient_N_s2 * self.max_speed_rad_s**2

    def hover_speed_rad_s(self, mass_kg: float, gravity_m_s2: float) -> float:
        """The rotor speed [rad/s] at which four rotors carry ``mass_kg`` against
        ``gravity_m_s2`` [m/s²], ``√(m g / 4b)``, at most ``max_speed_rad_s`` (the motor lag's
        initial speeds)."""
        hover = math.sqrt(mass_kg * gravity_m_s2 / (4.0 * self.thrust_coefficient_N_s2))
        return min(hover, self.max_speed_rad_s)


@dataclass(frozen=True)
class LandingGearParams:
    """Four landing-gear legs under the rotor plane, ending in spherical feet.

    The legs are massless in the dynamics (their mass is part of ``BodyParams.mass_kg``):
    they add frames and contact points, not inertia. Foot k sits under the diagonal between
    rotors k and k+1 (numbering: :mod:`quadmanip.rotors`).

    Attributes:
        height_m: Depth of each foot's centre below O along -z_b [m]; the feet must reach
            below the hanging arm and load so that the vehicle stands on them.
        half_span_m: |x| and |y| of each foot's centre in the base frame [m].
        foot_radius_m: Radius of each spherical foot [m].
    """

    height_m: float = 0.17
    half_span_m: float = 0.10
    foot_radius_m: float = 0.01

    def __post_init__(self) -> None:
        o = "LandingGearParams"
        for name in ("height_m", "half_span_m", "foot_radius_m"):
            object.__setattr__(self, name, v.positive(o, name, getattr(self, name), "m"))

    def foot_positions_m(self) -> tuple[tuple[float, float, float], ...]:
        """Centres of feet 1..4 in the base frame [m]: (-s, +s), (+s, +s), (+s, -s),
        (-s, -s) in (x, y), at z = -height_m (between rotors 1-2, 2-3, 3-4, 4-1)."""
        s, h = self.half_span_m, -self.height_m
        return ((-s, s, h), (s, s, h), (s, -s, h), (-s, -s, h))


@dataclass(frozen=True)
class VehicleParams:
    """Everything that defines one aerial manipulator; build URDF variants from it."""

    body: BodyParams = field(default_factory=BodyParams)
    arm: ArmParams = field(default_factory=ArmParams)
    load: LoadParams = field(default_factory=LoadParams)
    rotors: RotorParams = field(default_factory=RotorParams)
    landing_gear: LandingGearParams = field(default_factory=LandingGearParams)
    name: str = "quadmanip"

    def __post_init__(self) -> None:
        for name, cls in (
            ("body", BodyParams),
            ("arm", ArmParams),
            ("load", LoadParams),
            ("rotors", RotorParams),
            ("landing_gear", LandingGearParams),
        ):
            if not isinstance(getattr(self, name), cls):
                raise v.ParameterError(
                    f"VehicleParams.{name} must be a {cls.__name__}; got {getattr(self, name)!r}"
                )
        if not isinstance(self.name, str) or not self.name.strip():
            raise v.ParameterError(
                f"VehicleParams.name must be a non-empty string; got {self.name!r}"
            )

    @property
    def mass_without_load_kg(self) -> float:
        """m0 = body + arm [kg] (what the controller knows)."""
        a = self.arm
        return self.body.mass_kg + a.yaw_servo_mass_kg + a.link2_mass_kg + a.link3_mass_kg

    @property
    def total_mass_kg(self) -> float:
        """mT = m0 + ml [kg]."""
        return self.mass_without_load_kg + self.load.mass_kg

    def with_load_mass(self, mass_kg: float) -> VehicleParams:
        """A copy with another load mass [kg]."""
        return replace(self, load=replace(self.load, mass_kg=mass_kg))
