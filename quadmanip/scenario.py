"""Simulation scenarios: frozen, validated descriptions of one closed-loop run.

A :class:`Scenario` says what happens and when (references, arm moves, pushes, load and rotor
events, sensor noise), never how it is simulated step by step (that is
:mod:`quadmanip.simulation`). Built-in scenarios ship as TOML files in
``quadmanip/scenarios/`` (:func:`builtin_scenarios`, :func:`load_scenario`).

TOML schema (flat: top-level keys, two tables, arrays of tables for events). Every key names
its unit; an angle given in degrees may replace any ``*_rad`` key by the same key ending in
``_deg`` (``*_rad_s`` by ``*_deg_s``), and ``max_tilt_deg`` accepts ``max_tilt_rad``; giving
both forms of one key is an error. Unknown keys are refused with the list of accepted ones.

Top level::

    base = "paper"                     # optional: a built-in scenario (or the path of a TOML
                                       # file, relative to this one) whose keys this one
                                       # overrides (tables merge key by key, arrays replace)
    name = "paper"                     # identifier (default: the file's stem)
    description = "..."
    duration_s = 40.0                  # simulated time [s], a whole number of steps
    dt_s = 0.001                       # integration and control step [s], in (0, 0.02]
    record_every = 1                   # keep one step in N in the recorded series
    integrator = "rkmk4"               # or "semi_implicit_euler"
    allocation = "clip"                # or "attitude_first" (rotor allocation)
    gamma_arm_form = "free_flight"     # or "pivot" (controller's Γarm model)
    controller = "paper"               # a controller variant (quadmanip.controllers.VARIANTS)
    plant = "free_flyer"               # or "pivot": gimbal bench, base on a spherical joint at
                                       # O (the controllers then use the pivot form of Γarm)
    pd_world_m = [0.0, 0.0, 1.0]       # desired position before any waypoint [m], world
    yaw_rad = 0.0                      # desired yaw before any waypoint [rad]
    estimate_load = true               # estimate m̂T over the window, switch at switch_time_s
    estimator_window_start_s = 6.0     # [s]
    estimator_window_end_s = 10.0      # [s], > start
    switch_time_s = 10.0               # [s], >= window end
    load_mass_true_kg = 0.110          # the plant's load at t = 0 [kg]
    load_mass_estimate_initial_kg = 0.0  # the controller's load estimate at t = 0 [kg]
    max_tilt_deg = 90.0                # divergence: tilt of z_b from world z [deg]
    max_distance_m = 10.0              # divergence: distance from the reference [m]
    max_body_rate_rad_s = 30.0         # divergence: |ω| of the base, body frame, ω_z
                                       # included [rad/s] (30 rad/s ≈ 4.8 rev/s)

    [initial]                          # state at t = 0
    position_world_m = [0, 0, 0]       # [m]
    quat_wxyz = [1, 0, 0, 0]           # unit, scalar first
    linear_velocity_world_m_s = [0, 0, 0]
    angular_velocity_body_rad_s = [0, 0, 0]
    arm_angles_rad = [0, 0, 0]         # or arm_angles_deg

    [noise]                            # Gaussian measurement noise (zeros: none)
    attitude_std_rad = 0.0             # per axis, small rotation [rad]
    rate_std_rad_s = 0.0               # body rates [rad/s]
    position_std_m = 0.0               # [m]
    velocity_std_m_s = 0.0             # [m/s]
    seed = 0

    [ground]                           # a horizontal ground plane (on by default)
    enabled = true
    height_m = -0.18                   # world z of the plane [m]; absent: the take-off
                                       # height, under the feet of a level vehicle at O = 0
    stiffness_N_per_m = 3000.0         # per contact point: normal force k δ + c δ̇ (>= 0)
    damping_N_s_per_m = 30.0
    friction_coefficient = 0.5         # Coulomb μ; viscous below friction_velocity_m_s
    friction_velocity_m_s = 0.01
    max_friction_damping_N_s_per_m = 100.0
    crash_speed_m_s = 1.5              # a touch faster than this ends the run (crash)

    [aero]                             # aerodynamic effects (zeros: none, the paper's model)
    rotor_drag_N_s2_per_m_rad = 0.0    # H-force per rotor: -c |s| v_hub in the rotor plane
    yaw_drag_N_m_s_per_rad = 0.0       # yaw damping torque -c ω_z
    body_drag_N_s2_per_m2 = [0, 0, 0]  # quadratic drag of the body, per body axis

    [[waypoints]]                      # step changes of the position/yaw reference
    time_s = 12.0
    position_world_m = [1, 0, 1]
    yaw_rad = 0.0

    [[arm_targets]]                    # step changes of the arm joint targets
    time_s = 15.0
    angles_deg = [0, 45, 45]           # or angles_rad; joint limits of ArmParams()

    [[disturbances]]                   # a constant world-frame force during a time span
    frame = "load"                     # base_link, arm_link1..3, end_effector, load
    point_local_m = [0, 0, 0]          # point in that frame [m]
    force_world_N = [0.5, 0, 0]        # [N], world frame
    start_s = 30.0
    duration_s = 0.1

    [[load_mass_changes]]              # the load is dropped (0) or grasped (new mass)
    time_s = 22.0
    mass_kg = 0.0

    [[rotor_faults]]                   # from time_s on, rotor j gives thrust_factor of its
    time_s = 20.0                      # nominal thrust and drag (numbering: quadmanip.rotors)
    rotor = 1
    thrust_factor = 0.7

Every numeric key has an accepted range in the one table :data:`BOUNDS` (positions within
±1e4 m, times within [0, duration_s], forces within ±1e3 N, noise standard deviations
bounded, ...); a value outside it is refused with the key and the range. A run must also fit
in memory: at most :data:`MAX_RECORDED_SAMPLES` recorded samples (raise ``record_every``)
and :data:`MAX_STEPS` steps.

Event times are compared with a tolerance of :data:`TIME_TOLERANCE_S`, so ``t_k = k dt``
computed in floating point falls on the intended side of an event. Intervals are half-open:
a disturbance acts for ``start_s <= t < start_s + duration_s``.
"""

from __future__ import annotations

import copy
import json
import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import MISSING, asdict, dataclass, field, fields
from importlib import resources
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

try:  # Python >= 3.11
    import tomllib
except ModuleNotFoundError:  # pragma: no cover - Python 3.10
    import tomli as tomllib

from .errors import ScenarioError
from .params import ArmParams
from .plant_inputs import INTEGRATORS, ExternalForce
from .rotors import ALLOCATION_METHODS
from .scenario_bounds import (  # the range table and validators, re-exported
    _NORM_TOL,
    BOUNDS,
    MAX_ANGLE_RAD,
    MAX_DURATION_S,
    MAX_POSITION_M,
    MAX_RECORDED_SAMPLES,
    MAX_STEPS,
    RECORDED_BYTES_PER_SAMPLE,
    Bound,
    _boolean,
    _bounded,
    _bounded_integer,
    _bounded_vector,
    _choice,
    _fail,
    _number,
    _set,
    _text,
)
from .urdf import ARM_TIP_LINK, BASE_LINK, END_EFFECTOR_FRAME, LOAD_LINK

__all__ = [
    "TIME_TOLERANCE_S",
    "Bound",
    "BOUNDS",
    "MAX_DURATION_S",
    "MAX_STEPS",
    "MAX_RECORDED_SAMPLES",
    "RECORDED_BYTES_PER_SAMPLE",
    "MAX_POSITION_M",
    "MAX_ANGLE_RAD",
    "DISTURBANCE_FRAMES",
    "GAMMA_ARM_FORMS",
    "PLANT_TYPES",
    "CONTROLLER_VARIANTS",
    "InitialState",
    "PositionWaypoint",
    "ArmTarget",
    "Disturbance",
    "LoadMassChange",
    "RotorFault",
    "MeasurementNoise",
    "Ground",
    "Aerodynamics",
    "Reference",
    "ScenarioEvent",
    "Scenario",
    "load_scenario",
    "builtin_scenarios",
]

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
GAMMA_ARM_FORMS = ("free_flight", "pivot")
"""Controller's Γarm model (same names as :data:`quadmanip.model.GAMMA_ARM_FORMS`)."""
PLANT_TYPES = ("free_flyer", "pivot")
"""Plant roots (same names as :data:`quadmanip.model.ROOT_TYPES`)."""
CONTROLLER_VARIANTS = (
    "paper",
    "no_feedforward",
    "no_estimation",
    "pivot_literal",
    "online_estimation",
    "dynamic_coupling",
    "geometric",
    "disturbance_observer",
    "stiff_observer",
    "yaw_last",
    "fault_aware",
)
"""Controller variants a scenario may fly (the names of
:data:`quadmanip.controllers.VARIANTS`, in its order; ``tests/test_layers.py`` checks that
they agree: the scenario imports no controller code)."""
_BUILTIN_PACKAGE = "quadmanip"
_BUILTIN_FOLDER = "scenarios"


# --------------------------------------------------------------------------- dataclasses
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


class Reference(NamedTuple):
    """Position and yaw reference at one time."""

    position_world_m: np.ndarray
    """Desired position pd in the world [m], shape (3,)."""
    yaw_rad: float
    """Desired yaw ψd [rad]."""


class ScenarioEvent(NamedTuple):
    """One dated event, for plots and logs."""

    time_s: float
    kind: str
    """``waypoint``, ``arm_target``, ``disturbance``, ``estimator_switch``, ``load_mass``,
    ``rotor_fault``."""
    label: str


_EVENT_FIELDS = {
    "waypoints": PositionWaypoint,
    "arm_targets": ArmTarget,
    "disturbances": Disturbance,
    "load_mass_changes": LoadMassChange,
    "rotor_faults": RotorFault,
}
_TABLE_FIELDS = {
    "initial": InitialState,
    "noise": MeasurementNoise,
    "ground": Ground,
    "aero": Aerodynamics,
}


@dataclass(frozen=True)
class Scenario:
    """One closed-loop run: timing, options, initial state, references and events.

    The defaults are the paper's timing and estimator (§5) with no events; the complete
    paper scenario is ``load_scenario("paper")``. Field names and units are the TOML keys
    documented in :mod:`quadmanip.scenario`.
    """

    name: str = "custom"
    description: str = ""
    duration_s: float = 40.0
    dt_s: float = 0.001
    record_every: int = 1
    integrator: str = "rkmk4"
    allocation: str = "clip"
    gamma_arm_form: str = "free_flight"
    controller: str = "paper"
    plant: str = "free_flyer"
    initial: InitialState = field(default_factory=InitialState)
    pd_world_m: tuple[float, float, float] = (0.0, 0.0, 1.0)
    yaw_rad: float = 0.0
    waypoints: tuple[PositionWaypoint, ...] = ()
    arm_targets: tuple[ArmTarget, ...] = ()
    disturbances: tuple[Disturbance, ...] = ()
    load_mass_changes: tuple[LoadMassChange, ...] = ()
    rotor_faults: tuple[RotorFault, ...] = ()
    noise: MeasurementNoise = field(default_factory=MeasurementNoise)
    ground: Ground = field(default_factory=Ground)
    aero: Aerodynamics = field(default_factory=Aerodynamics)
    estimate_load: bool = True
    estimator_window_start_s: float = 6.0
    estimator_window_end_s: float = 10.0
    switch_time_s: float = 10.0
    load_mass_true_kg: float = 0.110
    load_mass_estimate_initial_kg: float = 0.0
    max_tilt_deg: float = 90.0
    max_distance_m: float = 10.0
    max_body_rate_rad_s: float = 30.0

    def __post_init__(self) -> None:
        o = "Scenario"
        _set(self, "name", _text(f"{o}.name", self.name))
        if not self.name.strip():
            raise _fail(f"{o}.name", self.name, "a non-empty string")
        _set(self, "description", _text(f"{o}.description", self.description))
        dt = _bounded(o, "dt_s", self.dt_s)
        _set(self, "dt_s", dt)
        duration = _bounded(o, "duration_s", self.duration_s)
        if duration < dt:
            raise _fail(f"{o}.duration_s", self.duration_s, f"a duration >= dt_s = {dt:g} s")
        steps = round(duration / dt)
        if abs(steps * dt - duration) > 1e-9 * max(1.0, duration):
            raise _fail(
                f"{o}.duration_s",
                self.duration_s,
                f"a whole number of steps dt_s = {dt:g} s (e.g. {steps * dt:.12g} s)",
            )
        if steps > MAX_STEPS:
            raise _fail(
                f"{o}.duration_s",
                self.duration_s,
                f"at most {MAX_STEPS:.3g} steps of dt_s = {dt:g} s (asked for {steps:.3g} steps)",
            )
        _set(self, "duration_s", duration)
        every = _bounded_integer(o, "record_every", self.record_every, steps)
        _set(self, "record_every", every)
        samples = (steps - 1) // every + 1
        if samples > MAX_RECORDED_SAMPLES:
            need = (steps - 1) // MAX_RECORDED_SAMPLES + 1
            raise ScenarioError(
                f"{o}.duration_s = {duration:g} s at dt_s = {dt:g} s with record_every = "
                f"{every} records {samples:.3g} samples (about "
                f"{samples * RECORDED_BYTES_PER_SAMPLE / 1e9:.3g} GB of memory); expected at "
                f"most {MAX_RECORDED_SAMPLES:.3g} samples: set record_every >= {need} or "
                "shorten the run"
            )
        _set(self, "integrator", _choice(f"{o}.integrator", self.integrator, INTEGRATORS))
        _set(self, "allocation", _choice(f"{o}.allocation", self.allocation, ALLOCATION_METHODS))
        _set(
            self,
            "gamma_arm_form",
            _choice(f"{o}.gamma_arm_form", self.gamma_arm_form, GAMMA_ARM_FORMS),
        )
        _set(
            self, "controller", _choice(f"{o}.controller", self.controller, CONTROLLER_VARIANTS)
        )
        _set(self, "plant", _choice(f"{o}.plant", self.plant, PLANT_TYPES))
        for name, cls in _TABLE_FIELDS.items():
            if not isinstance(getattr(self, name), cls):
                raise _fail(f"{o}.{name}", getattr(self, name), f"a {cls.__name__}")
        _set(self, "pd_world_m", _bounded_vector(o, "pd_world_m", self.pd_world_m))
        _set(self, "yaw_rad", _bounded(o, "yaw_rad", self.yaw_rad))
        for name, cls in _EVENT_FIELDS.items():
            _set(self, name, self._events(name, cls))
        _set(self, "estimate_load", _boolean(f"{o}.estimate_load", self.estimate_load))
        for name in ("estimator_window_start_s", "estimator_window_end_s", "switch_time_s"):
            _set(self, name, _bounded(o, name, getattr(self, name)))
        if self.estimate_load:
            self._check_estimator()
        for name in (
            "load_mass_true_kg",
            "load_mass_estimate_initial_kg",
            "max_tilt_deg",
            "max_distance_m",
            "max_body_rate_rad_s",
        ):
            _set(self, name, _bounded(o, name, getattr(self, name)))
        self._check_times()
        self.check_arm_limits(ArmParams().joint_limits_rad)

    # ------------------------------------------------------------------ validation parts
    def _events(self, name: str, cls: type) -> tuple:
        items = getattr(self, name)
        if isinstance(items, (str, bytes, Mapping)) or not isinstance(items, (Sequence,)):
            raise _fail(f"Scenario.{name}", items, f"a tuple of {cls.__name__}")
        for i, item in enumerate(items):
            if not isinstance(item, cls):
                raise _fail(f"Scenario.{name}[{i}]", item, f"a {cls.__name__}")
        key = (lambda e: e.start_s) if cls is Disturbance else (lambda e: e.time_s)
        ordered = tuple(sorted(items, key=key))
        if cls in (PositionWaypoint, ArmTarget, LoadMassChange):
            times = [e.time_s for e in ordered]
            for a, b in zip(times, times[1:], strict=False):
                if b - a <= TIME_TOLERANCE_S:
                    raise ScenarioError(
                        f"Scenario.{name} has two events at time_s = {b!r}; expected distinct "
                        "times (the later one would be ambiguous)"
                    )
        if cls is RotorFault:
            seen = set()
            for e in ordered:
                tag = (e.rotor, round(e.time_s / TIME_TOLERANCE_S))
                if tag in seen:
                    raise ScenarioError(
                        f"Scenario.rotor_faults has two faults of rotor {e.rotor} at "
                        f"time_s = {e.time_s!r}; expected one per rotor and time"
                    )
                seen.add(tag)
        return ordered

    def _check_estimator(self) -> None:
        start, end, switch = (
            self.estimator_window_start_s,
            self.estimator_window_end_s,
            self.switch_time_s,
        )
        if not 0.0 <= start <= self.duration_s:
            raise _fail(
                "Scenario.estimator_window_start_s",
                start,
                f"a time in [0, duration_s = {self.duration_s:g}] s",
            )
        if end <= start:
            raise _fail(
                "Scenario.estimator_window_end_s",
                end,
                f"a time > estimator_window_start_s = {start:g} s",
            )
        if end > self.duration_s + TIME_TOLERANCE_S:
            raise _fail(
                "Scenario.estimator_window_end_s",
                end,
                f"a time <= duration_s = {self.duration_s:g} s (or estimate_load = false)",
            )
        if switch < end - TIME_TOLERANCE_S or switch > self.duration_s + TIME_TOLERANCE_S:
            raise _fail(
                "Scenario.switch_time_s",
                switch,
                f"a time in [estimator_window_end_s = {end:g}, duration_s = "
                f"{self.duration_s:g}] s (the estimate must exist before it is used)",
            )

    def _check_times(self) -> None:
        limit = self.duration_s + TIME_TOLERANCE_S
        for name in ("waypoints", "arm_targets", "load_mass_changes", "rotor_faults"):
            for i, e in enumerate(getattr(self, name)):
                if e.time_s > limit:
                    raise _fail(
                        f"Scenario.{name}[{i}].time_s",
                        e.time_s,
                        f"a time in [0, duration_s = {self.duration_s:g}] s",
                    )
        for i, d in enumerate(self.disturbances):
            if d.start_s > limit:
                raise _fail(
                    f"Scenario.disturbances[{i}].start_s",
                    d.start_s,
                    f"a time in [0, duration_s = {self.duration_s:g}] s",
                )
            if d.end_s > limit:
                raise _fail(
                    f"Scenario.disturbances[{i}].duration_s",
                    d.duration_s,
                    f"a span ending by duration_s = {self.duration_s:g} s "
                    f"(start_s = {d.start_s:g} s)",
                )

    def check_arm_limits(self, joint_limits_rad: Sequence[Sequence[float]]) -> None:
        """Raise :class:`ScenarioError` if an arm angle (initial or target) is outside limits.

        Args:
            joint_limits_rad: (lower, upper) per joint [rad], e.g. ``ArmParams.joint_limits_rad``
                (checked against the defaults on construction).
        """
        try:
            lims = np.asarray(joint_limits_rad, dtype=float)
        except (TypeError, ValueError):
            lims = np.zeros(0)
        if lims.shape != (3, 2) or not np.all(np.isfinite(lims)):
            raise _fail("joint_limits_rad", joint_limits_rad, "3 (lower, upper) pairs [rad]")
        items = [("Scenario.initial.arm_angles_rad", self.initial.arm_angles_rad)]
        items += [
            (f"Scenario.arm_targets[{i}].angles_rad", a.angles_rad)
            for i, a in enumerate(self.arm_targets)
        ]
        for where, angles in items:
            for j, x in enumerate(angles):
                lo, hi = lims[j]
                if not lo <= x <= hi:
                    raise ScenarioError(
                        f"{where}[{j}] = {x!r} rad ({math.degrees(x):.6g} deg) is outside the "
                        f"joint limits; expected a value in [{lo:g}, {hi:g}] rad "
                        f"([{math.degrees(lo):.6g}, {math.degrees(hi):.6g}] deg)"
                    )

    # ---------------------------------------------------------------------- time queries
    @property
    def n_steps(self) -> int:
        """Number of integration steps ``duration_s / dt_s``."""
        return round(self.duration_s / self.dt_s)

    @property
    def n_samples(self) -> int:
        """Samples recorded without divergence: steps 0, record_every, ... < n_steps."""
        return (self.n_steps - 1) // self.record_every + 1

    def active_disturbances(self, t_s: float) -> tuple[Disturbance, ...]:
        """The disturbances acting at ``t_s`` [s]."""
        return tuple(d for d in self.disturbances if d.is_active(t_s))

    def arm_target_at(self, t_s: float) -> np.ndarray:
        """Arm joint targets [rad] (3,) at ``t_s``: the latest target, else the initial angles."""
        angles = self.initial.arm_angles_rad
        for a in self.arm_targets:
            if a.time_s <= t_s + TIME_TOLERANCE_S:
                angles = a.angles_rad
        return np.array(angles)

    def reference_at(self, t_s: float) -> Reference:
        """Position [m] and yaw [rad] reference at ``t_s``: the latest waypoint, else pd/yaw."""
        pos, yaw = self.pd_world_m, self.yaw_rad
        for w in self.waypoints:
            if w.time_s <= t_s + TIME_TOLERANCE_S:
                pos, yaw = w.position_world_m, w.yaw_rad
        return Reference(np.array(pos), float(yaw))

    def load_mass_at(self, t_s: float) -> float:
        """The plant's true load mass [kg] at ``t_s``."""
        mass = self.load_mass_true_kg
        for c in self.load_mass_changes:
            if c.time_s <= t_s + TIME_TOLERANCE_S:
                mass = c.mass_kg
        return mass

    def rotor_thrust_factors_at(self, t_s: float) -> np.ndarray:
        """Thrust factor of rotors 1..4 (4,) at ``t_s``; a later fault of a rotor replaces
        an earlier one."""
        factors = np.ones(4)
        for f in self.rotor_faults:
            if f.time_s <= t_s + TIME_TOLERANCE_S:
                factors[f.rotor - 1] = f.thrust_factor
        return factors

    def reference_series(self, t_s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Vectorised :meth:`reference_at`: positions (N, 3) [m] and yaw (N,) [rad]."""
        t = np.asarray(t_s, dtype=float)
        pos = np.tile(np.array(self.pd_world_m), (t.size, 1))
        yaw = np.full(t.size, self.yaw_rad)
        for w in self.waypoints:
            on = t >= w.time_s - TIME_TOLERANCE_S
            pos[on] = w.position_world_m
            yaw[on] = w.yaw_rad
        return pos, yaw

    def arm_target_series(self, t_s: np.ndarray) -> np.ndarray:
        """Vectorised :meth:`arm_target_at`: (N, 3) [rad]."""
        t = np.asarray(t_s, dtype=float)
        out = np.tile(np.array(self.initial.arm_angles_rad), (t.size, 1))
        for a in self.arm_targets:
            out[t >= a.time_s - TIME_TOLERANCE_S] = a.angles_rad
        return out

    def events(self) -> tuple[ScenarioEvent, ...]:
        """Every dated event, sorted by time (for plots: vertical lines with labels)."""
        ev: list[ScenarioEvent] = []
        for w in self.waypoints:
            ev.append(ScenarioEvent(w.time_s, "waypoint", f"pd = {list(w.position_world_m)} m"))
        for a in self.arm_targets:
            deg = ", ".join(f"{math.degrees(x):.0f}" for x in a.angles_rad)
            ev.append(ScenarioEvent(a.time_s, "arm_target", f"arm ({deg})°"))
        for d in self.disturbances:
            mag = float(np.linalg.norm(d.force_world_N))
            ev.append(
                ScenarioEvent(
                    d.start_s, "disturbance", f"{mag:g} N on {d.frame} for {d.duration_s:g} s"
                )
            )
        if self.estimate_load:
            ev.append(ScenarioEvent(self.switch_time_s, "estimator_switch", "m̂ switch"))
        for c in self.load_mass_changes:
            ev.append(ScenarioEvent(c.time_s, "load_mass", f"load {c.mass_kg:g} kg"))
        for f in self.rotor_faults:
            ev.append(
                ScenarioEvent(f.time_s, "rotor_fault", f"rotor {f.rotor} × {f.thrust_factor:g}")
            )
        return tuple(sorted(ev, key=lambda e: e.time_s))

    # --------------------------------------------------------------------- serialisation
    def to_dict(self) -> dict[str, Any]:
        """Plain dict (lists, floats, strings) with the TOML keys; ``from_dict`` inverts it."""
        out: dict[str, Any] = {}
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name in _TABLE_FIELDS:  # (a None is a key left to its default)
                out[f.name] = {k: v for k, v in _plain(asdict(value)).items() if v is not None}
            elif f.name in _EVENT_FIELDS:
                out[f.name] = [_plain(asdict(e)) for e in value]
            else:
                out[f.name] = _plain(value)
        return out

    @classmethod
    def from_dict(
        cls,
        data: Mapping[str, Any],
        where: str = "scenario",
        base_dir: str | Path | None = None,
    ) -> Scenario:
        """Build and validate from a dict with the TOML keys (``_deg`` forms accepted).

        A ``base`` key names a built-in scenario, or the path of a TOML scenario file
        (relative to ``base_dir``, default the current folder), whose keys this dict
        overrides. A base may have its own base; a chain that comes back to a scenario
        already in it is refused with the chain.
        """
        if base_dir is not None and not isinstance(base_dir, (str, Path)):
            raise _fail(f"{where} base_dir", base_dir, "a folder path (str or Path) or None")
        folder = Path.cwd() if base_dir is None else Path(base_dir)
        return _from_dict_chain(data, where, folder, ())

    @classmethod
    def _build_merged(cls, data: Mapping[str, Any], where: str, base: Scenario | None):
        """Validate ``data`` (no ``base`` key) over the keys of ``base`` (if any)."""
        accepted = [f.name for f in fields(cls)]
        top = _normalise_keys(data, accepted, where)
        if base is not None:
            merged = base.to_dict()
            for key, value in top.items():
                if key in _TABLE_FIELDS and isinstance(value, Mapping):
                    sub_accepted = [f.name for f in fields(_TABLE_FIELDS[key])]
                    value = {
                        **merged[key],
                        **_normalise_keys(value, sub_accepted, f"{where}.{key}"),
                    }
                merged[key] = value
            top = merged
        kwargs: dict[str, Any] = {}
        for key, value in top.items():
            if key in _TABLE_FIELDS:
                kwargs[key] = _build(_TABLE_FIELDS[key], value, f"{where}.{key}")
            elif key in _EVENT_FIELDS:
                if not isinstance(value, Sequence) or isinstance(value, (str, bytes)):
                    raise _fail(f"{where}.{key}", value, "an array of tables ([[...]] in TOML)")
                kwargs[key] = tuple(
                    _build(_EVENT_FIELDS[key], item, f"{where}.{key}[{i}]")
                    for i, item in enumerate(value)
                )
            elif isinstance(value, list):
                kwargs[key] = tuple(value)
            else:
                kwargs[key] = value
        return cls(**kwargs)

    def to_toml(self) -> str:
        """TOML text that :func:`load_scenario` (or ``from_dict(tomllib.loads(...))``) reads
        back to an equal scenario."""
        d = self.to_dict()
        lines = [f"# quadmanip scenario {self.name!r}"]
        for key, value in d.items():
            if key not in _TABLE_FIELDS and key not in _EVENT_FIELDS:
                lines.append(f"{key} = {_toml_value(value)}")
        for key in _TABLE_FIELDS:
            lines += ["", f"[{key}]"] + [f"{k} = {_toml_value(v)}" for k, v in d[key].items()]
        for key in _EVENT_FIELDS:
            for item in d[key]:
                lines += ["", f"[[{key}]]"] + [f"{k} = {_toml_value(v)}" for k, v in item.items()]
        return "\n".join(lines) + "\n"

    def replace(self, **changes: Any) -> Scenario:
        """A validated copy with some fields changed (``dataclasses.replace``)."""
        import dataclasses

        accepted = [f.name for f in fields(self)]
        unknown = [k for k in changes if k not in accepted]
        if unknown:
            raise ScenarioError(
                f"Scenario.replace: unknown field(s) {unknown}; accepted fields: {accepted}"
            )
        return dataclasses.replace(self, **changes)


# ------------------------------------------------------------------------------- helpers
def _plain(value: Any) -> Any:
    if isinstance(value, Mapping):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, (tuple, list)):
        return [_plain(v) for v in value]
    return value


def _toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, str):
        return json.dumps(value, ensure_ascii=False)
    if isinstance(value, list):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    raise ScenarioError(f"cannot write {value!r} ({type(value).__name__}) to TOML")


_UNIT_ALTERNATIVES = (
    ("_deg_s", "_rad_s", math.radians),
    ("_deg", "_rad", math.radians),
    ("_rad", "_deg", math.degrees),
)


def _convert(value: Any, func, where: str) -> Any:
    if isinstance(value, list):
        return [_convert(v, func, f"{where}[{i}]") for i, v in enumerate(value)]
    return func(_number(where, value))


def _normalise_keys(data: Mapping[str, Any], accepted: list[str], where: str) -> dict[str, Any]:
    """Map ``_deg`` keys to their ``_rad`` field (and back), refuse unknown keys."""
    out: dict[str, Any] = {}
    origin: dict[str, str] = {}
    for key, value in data.items():
        target, conv = key, None
        if key not in accepted:
            for given, wanted, func in _UNIT_ALTERNATIVES:
                if key.endswith(given) and key[: -len(given)] + wanted in accepted:
                    target, conv = key[: -len(given)] + wanted, func
                    break
            else:
                hints = [a for a in accepted if a.startswith(f"{key}_")]
                hint = f"; did you mean {hints[0]!r}? (key names carry their unit)" if hints else ""
                raise ScenarioError(
                    f"unknown key {key!r} in {where}{hint}; accepted keys: {accepted} "
                    "(and *_deg in place of *_rad)"
                )
        if target in out:
            raise ScenarioError(
                f"{where} gives both {origin[target]!r} and {key!r} (= {value!r}); "
                "expected exactly one of them"
            )
        out[target] = _convert(value, conv, f"{where}.{key}") if conv else value
        origin[target] = key
    return out


def _build(cls: type, data: Any, where: str):
    if isinstance(data, cls):
        return data
    if not isinstance(data, Mapping):
        raise _fail(where, data, f"a table with the keys of {cls.__name__}")
    kwargs = _normalise_keys(data, [f.name for f in fields(cls)], where)
    kwargs = {k: tuple(v) if isinstance(v, list) else v for k, v in kwargs.items()}
    try:
        return cls(**kwargs)
    except TypeError as exc:  # a required key is missing
        required = [
            f.name for f in fields(cls) if f.default is MISSING and f.default_factory is MISSING
        ]
        raise ScenarioError(f"{where}: {exc}; required keys: {required}") from None
    except ScenarioError as exc:
        raise ScenarioError(f"{where}: {exc}") from None


def builtin_scenarios() -> list[str]:
    """Names of the scenarios shipped in ``quadmanip/scenarios/*.toml``."""
    folder = resources.files(_BUILTIN_PACKAGE) / _BUILTIN_FOLDER
    return sorted(p.name[: -len(".toml")] for p in folder.iterdir() if p.name.endswith(".toml"))


MAX_BASE_DEPTH = 16
"""Longest accepted chain of ``base`` scenarios."""
_BUILTIN_CACHE: dict[str, Scenario] = {}
_Chain = tuple[tuple[str, str], ...]
"""The scenarios being loaded, outermost first: (identity, name shown in messages)."""


def _chain_text(chain: _Chain, last: str) -> str:
    return " -> ".join([shown for _, shown in chain] + [last])


def _builtin(name: str, chain: _Chain = ()) -> Scenario:
    if name not in _BUILTIN_CACHE:
        res = resources.files(_BUILTIN_PACKAGE) / _BUILTIN_FOLDER / f"{name}.toml"
        chain = chain + ((f"builtin:{name}", name),)
        _BUILTIN_CACHE[name] = _from_toml_text(
            res.read_text(encoding="utf-8"), name, res.name, Path(str(res)).parent, chain
        )
    return _BUILTIN_CACHE[name]


def _resolve_base(base: Any, where: str, base_dir: Path, chain: _Chain) -> Scenario:
    """The scenario a ``base`` key names: a built-in name or a TOML file (relative paths
    from ``base_dir``); refuses cycles and chains longer than :data:`MAX_BASE_DEPTH`."""
    names = builtin_scenarios()
    if not isinstance(base, str) or not base.strip():
        raise _fail(f"{where}.base", base, f"one of {names} or the path of a TOML file")
    is_name = base in names and Path(base).suffix == "" and len(Path(base).parts) == 1
    if is_name:
        ident, shown = f"builtin:{base}", base
    else:
        path = Path(base).expanduser()
        path = path if path.is_absolute() else base_dir / path
        if not path.is_file():
            raise _fail(
                f"{where}.base",
                base,
                f"one of {names} or the path of a TOML file (no file {str(path)!r})",
            )
        ident, shown = f"file:{path.resolve()}", base
    known = [i for i, _ in chain]
    if ident in known:
        raise ScenarioError(
            f"{where}.base = {base!r} makes a cycle of base scenarios: "
            f"{_chain_text(chain, shown)}; expected a chain that ends at a scenario without "
            "a base"
        )
    if len(chain) >= MAX_BASE_DEPTH:
        raise ScenarioError(
            f"{where}.base = {base!r}: the chain of base scenarios "
            f"{_chain_text(chain, shown)} is longer than {MAX_BASE_DEPTH}; expected at most "
            f"{MAX_BASE_DEPTH} levels"
        )
    if is_name:
        return _builtin(base, chain)
    return _from_file(path, chain + ((ident, shown),))


def _from_dict_chain(data: Any, where: str, base_dir: Path, chain: _Chain) -> Scenario:
    if not isinstance(data, Mapping):
        raise _fail(where, data, "a table of scenario keys")
    data = dict(data)
    base_name = data.pop("base", None)
    base = None if base_name is None else _resolve_base(base_name, where, base_dir, chain)
    return Scenario._build_merged(data, where, base)


_TOML_LINE = re.compile(r"\(at line (\d+), column \d+\)")


def _toml_error_text(text: str, exc: Exception) -> str:
    """The parser's message, plus the offending line and, for a key given twice, its name."""
    message = str(exc)
    found = _TOML_LINE.search(message)
    if found is None:
        return message
    lines = text.splitlines()
    number = int(found.group(1))
    line = lines[number - 1].strip() if 0 < number <= len(lines) else ""
    if "Cannot overwrite a value" in message and "=" in line:
        key = line.split("=", 1)[0].strip()
        return f"key {key!r} is given twice (line {number}: {line!r}); expected each key once"
    return f"{message}: {line!r}" if line else message


def _from_toml_text(
    text: str, default_name: str, where: str, base_dir: Path, chain: _Chain = ()
) -> Scenario:
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{where}: invalid TOML: {_toml_error_text(text, exc)}") from None
    data.setdefault("name", default_name)
    try:
        return _from_dict_chain(data, Path(where).name, base_dir, chain)
    except ScenarioError as exc:
        raise ScenarioError(f"{where}: {exc}") from None


def _from_file(path: Path, chain: _Chain) -> Scenario:
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ScenarioError(f"scenario file {str(path)!r} cannot be read: {exc}") from None
    return _from_toml_text(text, path.stem, str(path), path.parent, chain)


def load_scenario(path_or_name: str | Path) -> Scenario:
    """A built-in scenario by name (see :func:`builtin_scenarios`) or a TOML file by path.

    Raises :class:`ScenarioError` for an unknown name, a missing or unreadable file, invalid
    TOML (with the parser's message) or an invalid scenario (naming the key and value).
    """
    if isinstance(path_or_name, str) and path_or_name in builtin_scenarios():
        return copy.copy(_builtin(path_or_name))
    if not isinstance(path_or_name, (str, Path)):
        raise _fail("scenario", path_or_name, "a Scenario, a built-in name or a TOML path")
    path = Path(path_or_name)
    if not path.is_file():
        looks_like_name = (
            isinstance(path_or_name, str) and path.suffix == "" and len(path.parts) == 1
        )
        if looks_like_name:
            raise ScenarioError(
                f"unknown scenario {str(path_or_name)!r}; built-in scenarios: "
                f"{builtin_scenarios()}, or give the path of a TOML file"
            )
        raise ScenarioError(f"scenario file {str(path)!r} does not exist or is not a file")
    return _from_file(path, ((f"file:{path.resolve()}", str(path)),))
