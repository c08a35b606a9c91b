"""The tables of a scenario (``[initial]``, ``[noise]``, ``[ground]``, ``[aero]``): the state at
t = 0, the sensor noise, the ground plane and the air, one frozen, validated dataclass each.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ..errors import ScenarioError
from ..scenario_bounds import _NORM_TOL, _boolean, _bounded, _bounded_integer, _bounded_vector, _set


@dataclass(frozen=True)
class InitialState:
    """State at t = 0.

    Attributes:
        position_world_m: Base origin O in the world [m].
        quat_wxyz: Base orientation, unit quaternion (w, x, y, z), body to world.
        linear_velocity_world_m_s: Velocity of O in the world frame [m/s].
        angular_velocity_body_rad_s: Base rate w in the base frame [rad/s].
        arm_angles_rad: Arm joint angles (yaw, shoulder, elbow) [rad]; zeros: hanging down.
    """

    position_world_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    quat_wxyz: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0)
    linear_velocity_world_m_s: tuple[float, float, float] = (0.0, 0.0, 0.0)
    angular_velocity_body_rad_s: tuple[float, float, float] = (0.0, 0.0, 0.0)
    arm_angles_rad: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        o = "InitialState"
        for name in (
            "position_world_m",
            "linear_velocity_world_m_s",
            "angular_velocity_body_rad_s",
            "arm_angles_rad",
        ):
            _set(self, name, _bounded_vector(o, name, getattr(self, name)))
        quat = _bounded_vector(o, "quat_wxyz", self.quat_wxyz, 4)
        norm = math.sqrt(sum(x * x for x in quat))
        if abs(norm - 1.0) > _NORM_TOL:
            raise ScenarioError(
                f"{o}.quat_wxyz = {list(quat)!r} is not a unit quaternion (norm {norm:.9g}); "
                f"expected (w, x, y, z) with | |q| - 1 | <= {_NORM_TOL:g}"
            )
        _set(self, "quat_wxyz", quat)



@dataclass(frozen=True)
class MeasurementNoise:
    """Zero-mean Gaussian noise on what the controller measures (zeros: perfect sensors).

    Attributes:
        attitude_std_rad: Standard deviation of a small rotation per body axis [rad].
        rate_std_rad_s: Standard deviation of each body rate [rad/s].
        position_std_m: Standard deviation of each position component [m].
        velocity_std_m_s: Standard deviation of each velocity component [m/s].
        seed: Seed of the noise generator (``numpy.random.default_rng(seed)``).
    """

    attitude_std_rad: float = 0.0
    rate_std_rad_s: float = 0.0
    position_std_m: float = 0.0
    velocity_std_m_s: float = 0.0
    seed: int = 0

    def __post_init__(self) -> None:
        o = "MeasurementNoise"
        for name in ("attitude_std_rad", "rate_std_rad_s", "position_std_m", "velocity_std_m_s"):
            _set(self, name, _bounded(o, name, getattr(self, name)))
        _set(self, "seed", _bounded_integer(o, "seed", self.seed))

    @property
    def enabled(self) -> bool:
        """True when at least one standard deviation is > 0."""
        return any(
            (self.attitude_std_rad, self.rate_std_rad_s, self.position_std_m, self.velocity_std_m_s)
        )


@dataclass(frozen=True)
class Ground:
    """A horizontal ground plane and its compliant contact (:mod:`quadmanip.contact`).

    Each contact point of the vehicle (the landing gear's feet, the rotor hubs, the frame's
    corners, the arm's joints, end effector and load) that sinks by δ > 0 below the plane
    feels a normal force ``max(0, k δ + c dδ/dt)`` and a friction force opposing its slip
    velocity ``v_t``: ``-min(μ F_n / max(|v_t|, v_f), c_f) v_t`` (Coulomb above the
    friction velocity ``v_f``, viscous below it, its slope capped at ``c_f`` so that the
    contact stays stable at the default 1 ms step).

    Attributes:
        enabled: False: no ground at all (free flight forever, the paper's model).
        height_m: World z of the plane [m]; ``None``: the take-off height, where the feet of
            a level vehicle whose base is at the world origin touch it.
        stiffness_N_per_m: k, per contact point [N/m].
        damping_N_s_per_m: c, per contact point [N·s/m].
        friction_coefficient: μ [-].
        friction_velocity_m_s: v_f [m/s].
        max_friction_damping_N_s_per_m: c_f [N·s/m].
        crash_speed_m_s: A point touching the ground faster than this (along the normal)
            ends the run with the cause ``crash`` [m/s]; a rotor hub or the frame touching
            it ends the run at any speed.
    """

    enabled: bool = True
    height_m: float | None = None
    stiffness_N_per_m: float = 3000.0
    damping_N_s_per_m: float = 30.0
    friction_coefficient: float = 0.5
    friction_velocity_m_s: float = 0.01
    max_friction_damping_N_s_per_m: float = 100.0
    crash_speed_m_s: float = 1.5

    def __post_init__(self) -> None:
        o = "Ground"
        _set(self, "enabled", _boolean(f"{o}.enabled", self.enabled))
        if self.height_m is not None:
            _set(self, "height_m", _bounded(o, "height_m", self.height_m))
        for name in ("stiffness_N_per_m", "damping_N_s_per_m", "friction_coefficient",
                     "friction_velocity_m_s", "max_friction_damping_N_s_per_m",
                     "crash_speed_m_s"):
            _set(self, name, _bounded(o, name, getattr(self, name)))


@dataclass(frozen=True)
class Aerodynamics:
    """Aerodynamic forces on the vehicle in still air (zeros: none, the paper's model).

    Evaluated at every integration stage from the base velocity and the rotor speeds
    (:func:`quadmanip.kernels.aero.aero_wrench`). :meth:`literature` gives values for a
    vehicle of this size.

    Attributes:
        rotor_drag_N_s2_per_m_rad: c_H of the rotor drag (H-force and blade flapping): rotor
            j, at its hub r_j, feels ``-c_H f_j |s_j| (v + ω × r_j)`` projected on the rotor
            plane (f_j its thrust factor), which also damps yaw [N/((m/s)·(rad/s))].
        yaw_drag_N_m_s_per_rad: Rotational drag about z_b, ``-c ω_z`` [N·m·s/rad].
        body_drag_N_s2_per_m2: Quadratic drag of the body along x_b, y_b, z_b,
            ``-c_i |v_i| v_i`` at O [N·s²/m²].
    """

    rotor_drag_N_s2_per_m_rad: float = 0.0
    yaw_drag_N_m_s_per_rad: float = 0.0
    body_drag_N_s2_per_m2: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        o = "Aerodynamics"
        for name in ("rotor_drag_N_s2_per_m_rad", "yaw_drag_N_m_s_per_rad"):
            _set(self, name, _bounded(o, name, getattr(self, name)))
        _set(self, "body_drag_N_s2_per_m2",
             _bounded_vector(o, "body_drag_N_s2_per_m2", self.body_drag_N_s2_per_m2))

    @property
    def enabled(self) -> bool:
        """True when any coefficient is > 0."""
        return bool(self.rotor_drag_N_s2_per_m_rad or self.yaw_drag_N_m_s_per_rad
                    or any(self.body_drag_N_s2_per_m2))

    @classmethod
    def literature(cls) -> Aerodynamics:
        """Values for a quadrotor of this size (0.8 kg, 0.141 m rotor arm, 0.31 m frame).

        * rotor drag 1.19e-4 N/((m/s)·(rad/s)): the AscTec Hummingbird's (0.5 kg, 0.17 m
          arm) identified by Folk, Paulos and Kumar, "RotorPy: A Python-based Multirotor
          Simulator with Aerodynamics" (ICRA 2024 workshop, arXiv 2306.04485). At this
          vehicle's hover speed (574 rad/s) the four rotors drag 0.27 N per m/s, 0.35 s⁻¹
          per unit mass, within the 0.3-0.5 s⁻¹ that Faessler, Franchi and Scaramuzza
          measured ("Differential flatness of quadrotor dynamics subject to rotor drag",
          RA-L 2018); about z_b it alone damps yaw by 5.4e-3 N·m·s/rad;
        * yaw drag 2.75e-3 N·m·s/rad: the rotational drag coefficient γ of Mueller and
          D'Andrea, "Stability and control of a quadrocopter despite the complete loss of
          one, two, or three propellers" (ICRA 2014), for a 0.5 kg quadrocopter;
        * body drag ½ ρ C_d A with ρ = 1.225 kg/m³, C_d = 1.05 (a flat-faced box, Hoerner,
          "Fluid-Dynamic Drag", 1965) and the frame's areas: 0.31 × 0.05 m side on,
          0.31 × 0.31 m from above: (0.0100, 0.0100, 0.0618) N·s²/m².
        """
        half_rho_cd = 0.5 * 1.225 * 1.05
        side, top = 0.3102 * 0.05, 0.3102 * 0.3102
        return cls(1.19e-4, 2.75e-3, (half_rho_cd * side, half_rho_cd * side,
                                      half_rho_cd * top))


_TABLE_FIELDS = {
    "initial": InitialState,
    "noise": MeasurementNoise,
    "ground": Ground,
    "aero": Aerodynamics,
}
"""Scenario field (the TOML table) -> its dataclass."""
