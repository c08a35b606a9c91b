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

Modules: :mod:`.tables` (the tables), :mod:`.dated_events` (the events), :mod:`.definition`
(:class:`Scenario` and its validation), :mod:`.timeline` (queries at a time and over times),
:mod:`.toml_form` (keys to fields and back), :mod:`.bases` (reading TOML, ``base`` chains),
:mod:`.builtin` (the shipped files), :mod:`.loading` (:func:`load_scenario`).
"""

from __future__ import annotations

from ..scenario_bounds import (  # the range table and its limits, re-exported
    BOUNDS,
    MAX_ANGLE_RAD,
    MAX_DURATION_S,
    MAX_POSITION_M,
    MAX_RECORDED_SAMPLES,
    MAX_STEPS,
    RECORDED_BYTES_PER_SAMPLE,
    Bound,
)
from .bases import MAX_BASE_DEPTH as MAX_BASE_DEPTH
from .builtin import builtin_scenarios
from .dated_events import (
    _EVENT_FIELDS as _EVENT_FIELDS,  # the schema, read by tests/test_scenario.py
)
from .dated_events import (
    DISTURBANCE_FRAMES,
    TIME_TOLERANCE_S,
    ArmTarget,
    Disturbance,
    LoadMassChange,
    PositionWaypoint,
    RotorFault,
)
from .definition import CONTROLLER_VARIANTS, GAMMA_ARM_FORMS, PLANT_TYPES, Scenario
from .loading import load_scenario
from .tables import _TABLE_FIELDS as _TABLE_FIELDS  # the schema, read by the tests
from .tables import Aerodynamics, Ground, InitialState, MeasurementNoise
from .timeline import Reference, ScenarioEvent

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
