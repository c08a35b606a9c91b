"""The paper's closed loop before the dynamics, in one kernel call per vehicle and step.

:func:`paper_control` runs, for one vehicle: sensing of ``(q, v)`` (:func:`sense`: perfect, or
with the step's sensor noise) → the flight
controller (:func:`quadmanip.kernels.flight.flight_control`: position law, desired attitude and
thrust, Γ̂arm, eq. 20) → the controller's Pinocchio quantities from the joint-space inertia
matrix (:func:`controller_quantities`) → the arm servo
(:func:`quadmanip.kernels.arm_servo.arm_servo`) → the window load estimator
(:func:`quadmanip.kernels.estimation.thrust_average_update`) → the mixer
(:func:`quadmanip.kernels.rotors.mixer_allocate`) → the motor lag. It composes the kernels that
hold each law; it restates none of them. :func:`paper_switch` is the bumpless load switch
(README, difference 10) from the same kernels.

Every argument is a flat float row whose fields are named by the maps below (:data:`P`,
:data:`X`, :data:`OUT`, :data:`REF`); :mod:`quadmanip.engine.build` packs them. The rows are
float64 arrays on the compiled path and lists on the plain-Python path.

Its length: the row layouts and the one compiled step that reads them must change together;
every law it calls is in :mod:`quadmanip.kernels`.
"""

from __future__ import annotations

import math

import numpy as np

from ..kernels import ACTIVE, kernel
from ..kernels.arm_servo import arm_servo
from ..kernels.control import bumpless_integral, gamma_arm_free_flight
from ..kernels.estimation import (
    online_unclipped_kg,
    online_update,
    thrust_average_update,
    window_unclipped_kg,
)
from ..kernels.fault import fault_arm_yaw_target, fault_aware_wrench
from ..kernels.flight import FLIGHT_INPUTS, FLIGHT_OUTPUTS, FLIGHT_PARAMS, flight_control
from ..kernels.flight import IN as FLIGHT_IN
from ..kernels.flight import OUT as FLIGHT_OUT
from ..kernels.flight import PARAM as FLIGHT_PARAM
from ..kernels.geometric import GEOMETRIC_PARAMS, geometric_flight
from ..kernels.observer import observer_estimate, observer_update
from ..kernels.quaternion import quat_rotate, quat_times_rotation
from ..kernels.rotors import mixer_allocate, mixer_wrench, motor_lag_step

__all__ = ["P", "X", "OUT", "REF", "TRUE", "NP", "NX", "NOUT", "NREF", "NTRUE", "paper_control",
           "paper_switch", "agent_command", "agent_rotor_speeds", "sense",
           "controller_quantities", "arm_reaction", "reaction_feedforward",
           "truth", "stop_screen"]


def _layout(fields):
    out, i = {}, 0
    for name, size in fields:
        out[name] = i if size == 0 else slice(i, i + size)
        i += max(size, 1)
    return out, i


P, NP = _layout([
    ("flight", FLIGHT_PARAMS),  # kernels.flight.flight_params
    ("servo_natural_frequency_rad_s", 0), ("servo_bandwidth_rad_s", 0),
    ("servo_damping_ratio", 0), ("arm_effort_limit_Nm", 3),
    ("thrust_coefficient_N_s2", 0), ("drag_coefficient_Nm_s2", 0), ("arm_length_m", 0),
    ("speed_sq_max_rad2_s2", 0), ("attitude_first", 0),
    ("estimator_kind", 0), ("estimator_start_s", 0), ("estimator_end_s", 0),
    ("estimator_switch_s", 0), ("estimator_mass_without_load_kg", 0),
    ("online_filter_time_constant_s", 0), ("online_forgetting_time_s", 0),
    ("online_start_s", 0), ("online_release_s", 0), ("online_threshold_kg", 0),
    ("online_min_interval_s", 0), ("online_max_load_kg", 0),
    ("gravity_m_s2", 0), ("motor_time_constant_s", 0), ("dt_s", 0),
    ("observer_on", 0), ("observer_inertia_kg_m2", 9), ("observer_bandwidth_rad_s", 0),
    ("observer_limit_Nm", 3), ("coupling_on", 0),
    ("geometric_on", 0), ("geometric", GEOMETRIC_PARAMS),
    ("fault_aware", 0), ("rotor_bearing_rad", 4),
    ("action_level", 0), ("pivot", 0),
])
"""Per-vehicle settings (constant over a run): flight-law parameters, servo gains, rotor
coefficients, the load estimator (kind: 0.0 none, :data:`ESTIMATOR_WINDOW`
with its window [s], :data:`ESTIMATOR_ONLINE` with its filter, forgetting, release and clip
settings), g [m/s²], motor time constant [s] (0: none), step [s]; the torque observer (flag
1: on; J [kg·m²] row-major, L [rad/s], d_max [N·m]; :mod:`quadmanip.kernels.observer`), the
arm's reaction wrench fed forward (flag 1: on; :func:`arm_reaction`); Lee et al.'s geometric
flight law in place of eq. (20) and the position chains (flag 1: on; its gains, J and r̄:
:data:`quadmanip.kernels.geometric.GEOMETRIC_PARAMS`); the fault-aware allocation and arm
routing, told the rotor thrust factors of ``x`` (flag 1: on; the rotors' bearings [rad] about
z_b; :mod:`quadmanip.kernels.fault`; the load estimate then freezes at the first fault);
the level of an outside agent's command in ``x`` ``action`` (:data:`ACTION_NONE`: none,
the built-in controller flies alone; :func:`agent_command`); the plant (flag 1: the pivot
bench, whose base turns on a spherical joint at O: its rows hold the free-flyer state with
the base at O and still, see :mod:`quadmanip.engine.runner`)."""

ACTION_NONE, ACTION_RESIDUAL, ACTION_WRENCH, ACTION_ROTOR_SPEEDS = 0.0, 1.0, 2.0, 3.0
"""Values of the ``action_level`` setting: what the seven floats of ``x`` ``action`` are
(:func:`agent_command`): nothing; a residual added to the built-in controller's wrench
``(u [N], Γ [N·m] body)`` and arm torques [N·m]; the wrench and arm torques themselves; the
four rotor speed set points [rad/s] and the arm torques [N·m]."""

ESTIMATOR_WINDOW, ESTIMATOR_ONLINE = 1.0, 2.0
"""Values of the ``estimator_kind`` setting (0.0: no estimator)."""

X, NX = _layout([
    ("position_integral_m_s", 3), ("servo_reference_rad", 3), ("servo_reference_rate_rad_s", 3),
    ("load_mass_hat_kg", 0), ("switched", 0),
    ("estimator_sum_kg", 0), ("estimator_samples", 0), ("estimator_done", 0),
    ("estimator_value_kg", 0), ("rotor_speed_rad_s", 4),
    ("online_t_last_s", 0), ("online_thrust_filtered_N", 0), ("online_velocity_filtered_m_s", 0),
    ("online_total_mass_kg", 0), ("online_covariance", 0), ("online_released_t_s", 0),
    ("online_handovers", 0),
    ("mass_hat_kg", 0), ("arm_mass_hat_kg", 0), ("rotor_factor_on", 0), ("rotor_factor", 4),
    ("observer_z_Nms", 3),
    ("noise_on", 0), ("noise_attitude_on", 0), ("noise", 12),
    ("action", 7),
])
"""Per-vehicle controller, estimator and actuator state: ∫e [m·s], servo reference [rad] and
rate [rad/s], m̂l [kg], switched flag, window sum [kg] and count, estimate [kg], rotor speeds
[rad/s], m̂T and arm + load mass [kg] the controller assumes, rotor thrust factors (faults,
unknown to the controller but a fault-aware one; flag 0: all healthy), the torque observer's
momentum z [N·m·s]; the sensor noise of the step (flag 0: perfect sensors; attitude flag 0:
the attitude is read exactly; the row of :data:`quadmanip.sensors.NOISE_ROW`, written by the
runner each step: rotation vector [rad], rate [rad/s], position [m], velocity [m/s]), see
:func:`sense`; an outside agent's command, held until it writes another (read with the
``action_level`` setting of :data:`P`: :func:`agent_command`)."""

REF, NREF = _layout([("position_world_m", 3), ("yaw_rad", 0), ("arm_targets_rad", 3)])
"""The reference of the step: position [m] (world), yaw [rad], arm joint targets [rad]."""

OUT, NOUT = _layout([
    ("thrust_cmd_N", 0), ("torque_cmd_Nm", 3), ("arm_torque_Nm", 3),
    ("thrust_applied_N", 0), ("torque_applied_Nm", 3), ("rotor_speed_rad_s", 4),
    ("rotor_saturated", 4), ("quat_desired_wxyz", 4), ("accel_cmd_m_s2", 3),
    ("gamma_arm_hat_Nm", 3), ("first_moment_hat_kg_m", 3),
    ("attitude_inner_saturated", 3), ("attitude_outer_saturated", 3),
    ("position_saturated", 3), ("thrust_clamped", 0),
    ("arm_reference_rad", 3), ("arm_torque_saturated", 3),
    ("load_mass_estimate_kg", 0), ("load_mass_estimate_unclipped_kg", 0),
    ("new_estimate", 0), ("new_estimate_kg", 0),
    ("first_moment_true_kg_m", 3), ("com_offset_true_m", 3), ("gamma_arm_true_Nm", 3),
    ("load_mass_true_kg", 0),
])
"""One step's outputs: the recorded signals of :data:`quadmanip.series.SERIES` by name (flags
as 0.0 / 1.0; the load estimate the step's command used, and the estimator's estimate before
its clip at the start of the step, NaN before its first), and whether the estimator released
a new estimate [kg] this step (the runner then calls :func:`paper_switch`); the truth of the
step for diagnostics (:func:`truth`)."""


def _start(entry):
    return entry if isinstance(entry, int) else entry.start


# Field offsets as module constants (numba folds them into the compiled code).
P_WN, P_WB, P_ZETA = (P[n] for n in ("servo_natural_frequency_rad_s", "servo_bandwidth_rad_s",
                                      "servo_damping_ratio"))
P_EFFORT = _start(P["arm_effort_limit_Nm"])
P_B, P_K, P_D = P["thrust_coefficient_N_s2"], P["drag_coefficient_Nm_s2"], P["arm_length_m"]
P_SMAX2, P_ATT_FIRST = P["speed_sq_max_rad2_s2"], P["attitude_first"]
P_EST_KIND, P_EST_START = P["estimator_kind"], P["estimator_start_s"]
P_EST_END = P["estimator_end_s"]
P_OL = P["online_filter_time_constant_s"]  # then forgetting, start, release, threshold,
# min interval, max load: seven settings in a row
X_OL = X["online_t_last_s"]  # then the filtered thrust and velocity, m̂T, P, release time,
# handovers: seven values in a row
P_EST_SWITCH, P_EST_M0 = P["estimator_switch_s"], P["estimator_mass_without_load_kg"]
P_G, P_TAU, P_DT = P["gravity_m_s2"], P["motor_time_constant_s"], P["dt_s"]
P_OBS_ON, P_OBS_J = P["observer_on"], _start(P["observer_inertia_kg_m2"])
P_OBS_L, P_OBS_LIM = P["observer_bandwidth_rad_s"], _start(P["observer_limit_Nm"])
P_COUPLING = P["coupling_on"]
P_GEO_ON, P_GEO = P["geometric_on"], _start(P["geometric"])
P_FAULT_AWARE, P_BEARING = P["fault_aware"], _start(P["rotor_bearing_rad"])
P_ACTION_LEVEL, P_PIVOT = P["action_level"], P["pivot"]
X_INT = _start(X["position_integral_m_s"])
X_REF, X_RATE = _start(X["servo_reference_rad"]), _start(X["servo_reference_rate_rad_s"])
X_LOAD, X_SWITCHED = X["load_mass_hat_kg"], X["switched"]
X_SUM, X_COUNT, X_DONE, X_VALUE = (X[n] for n in ("estimator_sum_kg", "estimator_samples",
                                                  "estimator_done", "estimator_value_kg"))
X_SPEED = _start(X["rotor_speed_rad_s"])
X_MASS, X_ARM_MASS = X["mass_hat_kg"], X["arm_mass_hat_kg"]
X_FACTOR_ON, X_FACTOR = X["rotor_factor_on"], _start(X["rotor_factor"])
X_OBS_Z = _start(X["observer_z_Nms"])
X_NOISE_ON, X_NOISE_ATT, X_NOISE = X["noise_on"], X["noise_attitude_on"], _start(X["noise"])
X_ACTION = _start(X["action"])
O = {name: _start(entry) for name, entry in OUT.items()}
O_THRUST, O_TORQUE, O_ARM = O["thrust_cmd_N"], O["torque_cmd_Nm"], O["arm_torque_Nm"]
O_U_APP, O_TQ_APP, O_SPEED = O["thrust_applied_N"], O["torque_applied_Nm"], O["rotor_speed_rad_s"]
O_ROTOR_SAT, O_QD, O_ACCEL = O["rotor_saturated"], O["quat_desired_wxyz"], O["accel_cmd_m_s2"]
O_GAMMA, O_S = O["gamma_arm_hat_Nm"], O["first_moment_hat_kg_m"]
O_INNER, O_OUTER = O["attitude_inner_saturated"], O["attitude_outer_saturated"]
O_POS_SAT, O_CLAMPED = O["position_saturated"], O["thrust_clamped"]
O_ARM_REF, O_ARM_SAT = O["arm_reference_rad"], O["arm_torque_saturated"]
O_LOAD, O_NEW, O_NEW_KG = O["load_mass_estimate_kg"], O["new_estimate"], O["new_estimate_kg"]
O_LOAD_UNCLIPPED = O["load_mass_estimate_unclipped_kg"]
O_S_TRUE, O_COM_TRUE = O["first_moment_true_kg_m"], O["com_offset_true_m"]
O_GAMMA_TRUE, O_LOAD_TRUE = O["gamma_arm_true_Nm"], O["load_mass_true_kg"]

# Offsets in the flight kernel's rows (kernels.flight: IN, OUT, FLIGHT_PARAMS' layout).
I_POS, I_VEL, I_QUAT, I_RATE = (_start(FLIGHT_IN[n]) for n in (
    "position_world_m", "velocity_world_m_s", "quat_wxyz", "rate_body_rad_s"))
I_POS_REF, I_YAW_REF = _start(FLIGHT_IN["position_desired_world_m"]), FLIGHT_IN["yaw_desired_rad"]
I_INT, I_S = _start(FLIGHT_IN["position_integral_m_s"]), _start(FLIGHT_IN["first_moment_hat_kg_m"])
I_MASS, I_ARM_MASS, I_DT = (FLIGHT_IN[n] for n in ("mass_hat_kg", "arm_mass_hat_kg", "dt_s"))
I_ACCEL_FF, I_TORQUE_FF, I_BIAS = (_start(FLIGHT_IN[n]) for n in (
    "accel_ff_m_s2", "torque_ff_body_Nm", "torque_bias_hat_Nm"))
F_THRUST, F_TORQUE = FLIGHT_OUT["thrust_N"], _start(FLIGHT_OUT["torque_body_Nm"])
F_QD, F_ACCEL = _start(FLIGHT_OUT["quat_desired_wxyz"]), _start(FLIGHT_OUT["accel_m_s2"])
F_GAMMA = _start(FLIGHT_OUT["gamma_arm_hat_Nm"])
F_INT_NEXT = _start(FLIGHT_OUT["position_integral_next_m_s"])
F_INNER = _start(FLIGHT_OUT["attitude_inner_saturated"])
F_OUTER = _start(FLIGHT_OUT["attitude_outer_saturated"])
F_POS_SAT, F_CLAMPED = _start(FLIGHT_OUT["position_saturated"]), FLIGHT_OUT["thrust_clamped"]
FP_COEFFS, FP_THRUST_MAX, FP_THRUST_MIN, FP_G = (FLIGHT_PARAM[n] for n in (
    "position_coeffs", "thrust_max_N", "thrust_min_N", "gravity_m_s2"))

TRUE, NTRUE = _layout([("load_mass_kg", 0), ("arm_mass_kg", 0), ("total_mass_kg", 0)])
"""The plant's truth a vehicle carries (changed by load events): load, arm + load and total
mass [kg]."""


if ACTIVE == "pure":

    def _zeros(n):
        """Scratch floats of a kernel (a list: plain Python reads lists fastest)."""
        return [0.0] * n

else:

    @kernel
    def _zeros(n):
        """Scratch floats of a kernel (an array: compiled code allocates it cheaply)."""
        return np.zeros(n)


@kernel
def controller_quantities(m0, m1, load_mass_kg, quat_xyzw, gravity_m_s2, pivot, out_s, out_g,
                          out_m):
    """The controller's Pinocchio quantities at the load estimate ``load_mass_kg`` [kg], from
    the joint-space inertia matrix, which is affine in the load: ``M = M0 + m (M1 − M0)`` with
    ``m0``, ``m1`` Pinocchio's CRBA (upper triangles, free flyer, nv = 9) at loads 0 and 1 kg.

    Writes ``out_s`` the first moment S [kg·m] of arm + load about O, base frame (from the
    base block ``M[lin, ang] = −[S]×``), ``out_g`` the arm joint torques [N·m] that hold the
    arm against gravity (``−M[arm, lin] Rᵀ g``), ``out_m`` the effective arm inertia
    ``((M⁻¹)_aa)⁻¹`` [kg·m²] (row-major 3×3; the Schur complement of the base block). On the
    pivot bench (``pivot`` true: the base only turns, about O) the base block is the angular
    one alone: the pivot model's M is the free flyer's without its linear rows and columns
    (the same kinetic energy with the linear velocity held at zero).
    """
    m = load_mass_kg
    a = _zeros(81)  # M at the load, full (row-major 9×9)
    for i in range(9):
        for j in range(i, 9):
            x = m0[i, j] + m * (m1[i, j] - m0[i, j])
            a[9 * i + j] = x
            a[9 * j + i] = x
    out_s[0], out_s[1], out_s[2] = a[14], a[21], a[4]  # M[1, 5], M[2, 3], M[0, 4]
    x, y, z, w = quat_xyzw[0], quat_xyzw[1], quat_xyzw[2], quat_xyzw[3]
    g = gravity_m_s2  # Rᵀ (0, 0, −g): gravity in the base frame
    gb0, gb1 = -g * 2.0 * (x * z - w * y), -g * 2.0 * (y * z + w * x)
    gb2 = -g * (1.0 - 2.0 * (x * x + y * y))
    for i in range(3):
        r = 9 * (6 + i)
        out_g[i] = -(a[r] * gb0 + a[r + 1] * gb1 + a[r + 2] * gb2)
    # Cholesky of the base block B (rows b0..5), then M_eff = M_aa − M_ab B⁻¹ M_ba.
    b0 = 3 if pivot else 0
    low = _zeros(36)
    for i in range(6 - b0):
        for j in range(i + 1):
            s = a[9 * (b0 + i) + b0 + j]
            for k in range(j):
                s -= low[6 * i + k] * low[6 * j + k]
            low[6 * i + j] = math.sqrt(s) if i == j else s / low[6 * j + j]
    y_cols = _zeros(18)  # L⁻¹ M_ba, column by column
    for c in range(3):
        for i in range(6 - b0):
            s = a[9 * (b0 + i) + 6 + c]
            for k in range(i):
                s -= low[6 * i + k] * y_cols[6 * c + k]
            y_cols[6 * c + i] = s / low[6 * i + i]
    for r in range(3):
        for c in range(3):
            s = 0.0
            for k in range(6 - b0):
                s += y_cols[6 * r + k] * y_cols[6 * c + k]
            out_m[3 * r + c] = a[9 * (6 + r) + 6 + c] - s


@kernel
def arm_reaction(m0, m1, load_mass_kg, nle, arm_accel_rad_s2, out):
    """The wrench ``(F, τ)`` [N, N·m] about O, base frame, that a still base exerts to move the
    arm at its rates and the accelerations ``arm_accel_rad_s2`` (what
    :class:`~quadmanip.controllers.dynamic_coupling.ArmReaction` gets from Pinocchio's RNEA
    with the base still and no gravity), at the load estimate [kg]: the base rows of
    ``RNEA(q, v, a) = M(q) a + b(q, v)`` with ``v``, ``a`` zero on the base, i.e.
    ``M[base, arm] θ̈ + b_base`` at loads 0 and 1 kg (``m0``, ``m1``: CRBA, whose upper
    triangle holds ``M[base, arm]``; ``nle``: (2, 6) Pinocchio's RNEA at zero acceleration,
    the velocity terms ``b_base``, at loads 0 and 1 kg), affine in the load as ArmReaction
    takes it. Writes ``out`` (6: force, torque)."""
    a0, a1, a2 = arm_accel_rad_s2[0], arm_accel_rad_s2[1], arm_accel_rad_s2[2]
    m = load_mass_kg
    for i in range(6):
        w0 = m0[i, 6] * a0 + m0[i, 7] * a1 + m0[i, 8] * a2 + nle[0, i]
        if m == 0.0:
            out[i] = w0
        else:
            w1 = m1[i, 6] * a0 + m1[i, 7] * a1 + m1[i, 8] * a2 + nle[1, i]
            out[i] = w0 + m * (w1 - w0)


@kernel
def reaction_feedforward(m0, m1, load_mass_kg, nle, arm_accel_rad_s2, quat_wxyz, mass_hat_kg,
                         pivot):
    """The composed controller's feed-forward of the arm's reaction (:func:`arm_reaction`):
    ``(R F / m̂T, −τ)``, an acceleration [m/s²] (world) of the thrust vector and a torque [N·m]
    (base frame) in the Γ̂arm slot (3-tuples). On the pivot bench (``pivot`` true) the pivot
    holds the base in place: no force is fed forward (as
    :class:`~quadmanip.controllers.dynamic_coupling.ArmReaction` on a pivot model), and the
    torque about O is the free flyer's angular rows (the base at O and still)."""
    w = _zeros(6)
    arm_reaction(m0, m1, load_mass_kg, nle, arm_accel_rad_s2, w)
    if pivot:
        w[0], w[1], w[2] = 0.0, 0.0, 0.0
    f = quat_rotate(quat_wxyz, (w[0], w[1], w[2]))
    return (f[0] / mass_hat_kg, f[1] / mass_hat_kg, f[2] / mass_hat_kg), (-w[3], -w[4], -w[5])


@kernel
def sense(q, v, x, inp):
    """What the controller reads of the state ``(q, v)`` (free flyer), into the flight kernel's
    input row ``inp`` (:data:`quadmanip.kernels.flight.IN`): position [m], world velocity
    ``R(q) v_lin`` [m/s], attitude ``(w, x, y, z)``, body rate [rad/s]; with the noise of
    ``x`` on (:data:`X`: ``noise_on``), the measurement of
    :class:`quadmanip.sensors.NoisySensors` with the step's noise row: the attitude turned by
    its rotation vector (:func:`~quadmanip.kernels.quaternion.quat_times_rotation`, when the
    attitude is noisy), the noise added to the rate, position and velocity."""
    qx, qy, qz, qw = q[3], q[4], q[5], q[6]
    vx, vy, vz = v[0], v[1], v[2]
    inp[I_POS], inp[I_POS + 1], inp[I_POS + 2] = q[0], q[1], q[2]
    inp[I_VEL], inp[I_VEL + 1], inp[I_VEL + 2] = quat_rotate((qw, qx, qy, qz), (vx, vy, vz))
    inp[I_QUAT], inp[I_QUAT + 1], inp[I_QUAT + 2], inp[I_QUAT + 3] = qw, qx, qy, qz
    inp[I_RATE], inp[I_RATE + 1], inp[I_RATE + 2] = v[3], v[4], v[5]
    if x[X_NOISE_ON] == 0.0:
        return
    if x[X_NOISE_ATT] != 0.0:
        m = quat_times_rotation((qw, qx, qy, qz), (x[X_NOISE], x[X_NOISE + 1], x[X_NOISE + 2]))
        inp[I_QUAT], inp[I_QUAT + 1], inp[I_QUAT + 2], inp[I_QUAT + 3] = m[0], m[1], m[2], m[3]
    for i in range(3):
        inp[I_RATE + i] = inp[I_RATE + i] + x[X_NOISE + 3 + i]
        inp[I_POS + i] = inp[I_POS + i] + x[X_NOISE + 6 + i]
        inp[I_VEL + i] = inp[I_VEL + i] + x[X_NOISE + 9 + i]


@kernel
def paper_control(p, x, q, v, ref, m0, m1, nle, t_s, out):
    """One step of the paper's controller, estimator, mixer and motors for one vehicle.

    ``p``, ``x``, ``ref``, ``out``: rows of :data:`P`, :data:`X`, :data:`REF`, :data:`OUT`;
    ``(q, v)``: the true state (free flyer: ``q = (p, quat_xyzw, arm)``,
    ``v = (v_lin body, ω body, arm rates)``), read through :func:`sense` (perfect sensors,
    or the step's noise in ``x``); ``m0``, ``m1``: CRBA at loads 0 and 1 kg (see
    :func:`controller_quantities`); ``nle``: the arm's velocity terms for :func:`arm_reaction`
    (read only with the reaction feed-forward on); ``t_s``: the step's time [s]. Updates ``x``
    to the state of the next step (integral, servo filter, estimator, observer, rotor
    speeds).
    """
    # --- sensing (sense): position, world velocity, attitude (w, x, y, z), body rate; the
    # controller reads only these and the exact arm angles and rates
    inp = _zeros(FLIGHT_INPUTS)
    sense(q, v, x, inp)
    qw, qx, qy, qz = inp[I_QUAT], inp[I_QUAT + 1], inp[I_QUAT + 2], inp[I_QUAT + 3]
    wx, wy, wz = inp[I_RATE], inp[I_RATE + 1], inp[I_RATE + 2]
    inp[I_POS_REF], inp[I_POS_REF + 1], inp[I_POS_REF + 2] = ref[0], ref[1], ref[2]
    inp[I_YAW_REF] = ref[3]
    inp[I_INT], inp[I_INT + 1], inp[I_INT + 2] = x[X_INT], x[X_INT + 1], x[X_INT + 2]
    # --- the controller's quantities at its load estimate
    s_hat = _zeros(3)
    g_arm = _zeros(3)
    m_eff = _zeros(9)
    load = x[X_LOAD]
    controller_quantities(m0, m1, load, (qx, qy, qz, qw), p[P_G], p[P_PIVOT] != 0.0, s_hat,
                          g_arm, m_eff)
    inp[I_S], inp[I_S + 1], inp[I_S + 2] = s_hat[0], s_hat[1], s_hat[2]
    inp[I_MASS], inp[I_ARM_MASS], inp[I_DT] = x[X_MASS], x[X_ARM_MASS], p[P_DT]
    # --- a fault-aware controller knows the rotor thrust factors (the oracle fault flag)
    aware = p[P_FAULT_AWARE] != 0.0 and x[X_FACTOR_ON] != 0.0
    factor = (1.0, 1.0, 1.0, 1.0)
    arm_yaw_target = ref[4]
    if aware:  # the arm's yaw routed round a weakened rotor
        factor = (x[X_FACTOR], x[X_FACTOR + 1], x[X_FACTOR + 2], x[X_FACTOR + 3])
        arm_yaw_target = fault_arm_yaw_target(
            ref[4], q[7], factor,
            (p[P_BEARING], p[P_BEARING + 1], p[P_BEARING + 2], p[P_BEARING + 3]))
    # --- arm servo (its planned accelerations feed the reaction feed-forward)
    torque, sat, planned, ref_next, rate_next = arm_servo(
        (x[X_REF], x[X_REF + 1], x[X_REF + 2]), (x[X_RATE], x[X_RATE + 1], x[X_RATE + 2]),
        (arm_yaw_target, ref[5], ref[6]), (q[7], q[8], q[9]), (v[6], v[7], v[8]), m_eff, g_arm,
        (p[P_EFFORT], p[P_EFFORT + 1], p[P_EFFORT + 2]), p[P_WN], p[P_WB], p[P_ZETA], p[P_DT])
    if p[P_COUPLING] != 0.0:
        accel_ff, torque_ff = reaction_feedforward(m0, m1, load, nle, planned,
                                                   (qw, qx, qy, qz), x[X_MASS],
                                                   p[P_PIVOT] != 0.0)
        for i in range(3):
            inp[I_ACCEL_FF + i] = accel_ff[i]
            inp[I_TORQUE_FF + i] = torque_ff[i]
    # --- the torque observer's estimate d̂ (fed forward in the Γ̂arm slot)
    observer = p[P_OBS_ON] != 0.0
    if observer:
        d_hat = observer_estimate(
            p[P_OBS_J:P_OBS_J + 9], p[P_OBS_L], (p[P_OBS_LIM], p[P_OBS_LIM + 1], p[P_OBS_LIM + 2]),
            (x[X_OBS_Z], x[X_OBS_Z + 1], x[X_OBS_Z + 2]), (wx, wy, wz))
        inp[I_BIAS], inp[I_BIAS + 1], inp[I_BIAS + 2] = d_hat[0], d_hat[1], d_hat[2]
    # --- flight controller
    fo = _zeros(FLIGHT_OUTPUTS)
    if p[P_GEO_ON] != 0.0:
        geometric_flight(p[0:FLIGHT_PARAMS], p[P_GEO:P_GEO + GEOMETRIC_PARAMS], inp, fo)
    else:
        flight_control(p[0:FLIGHT_PARAMS], inp, fo)
    if observer:  # z of the next step, with what was fed forward besides d̂
        z_next = observer_update(
            p[P_OBS_J:P_OBS_J + 9], p[P_OBS_L], (p[P_OBS_LIM], p[P_OBS_LIM + 1], p[P_OBS_LIM + 2]),
            (x[X_OBS_Z], x[X_OBS_Z + 1], x[X_OBS_Z + 2]), (wx, wy, wz),
            (fo[F_TORQUE], fo[F_TORQUE + 1], fo[F_TORQUE + 2]),
            (fo[F_GAMMA] - inp[I_BIAS], fo[F_GAMMA + 1] - inp[I_BIAS + 1],
             fo[F_GAMMA + 2] - inp[I_BIAS + 2]), p[P_DT])
        x[X_OBS_Z], x[X_OBS_Z + 1], x[X_OBS_Z + 2] = z_next[0], z_next[1], z_next[2]
    # --- the wrench sent to the mixer: the flight law's, or re-allocated for the faults
    wrench = (fo[F_THRUST], fo[F_TORQUE], fo[F_TORQUE + 1], fo[F_TORQUE + 2])
    if aware:
        wrench = fault_aware_wrench(wrench, factor, p[P_B], p[P_K], p[P_D])
    # --- an outside agent's command (quadmanip.envs), on top of or in place of the laws'
    level = p[P_ACTION_LEVEL]
    if level != ACTION_NONE:
        wrench, torque, sat = agent_command(
            level, x[X_ACTION:X_ACTION + 7], wrench, torque,
            (p[P_EFFORT], p[P_EFFORT + 1], p[P_EFFORT + 2]), p[P_B], p[P_K], p[P_D],
            p[P_SMAX2])
    # --- load estimator (the window average of u (R e3)·e3 / g, or the online RLS); a new
    # estimate asks the runner for the bumpless switch
    out[O_NEW] = 0.0
    out[O_NEW_KG] = 0.0
    kind = p[P_EST_KIND]
    frozen = aware  # a fault-aware controller's estimator drops its samples from the fault on
    unclipped = math.nan  # the estimate before its clip, as the step starts (once there is one)
    if x[X_DONE] != 0.0:
        if kind == ESTIMATOR_WINDOW:
            unclipped = window_unclipped_kg(x[X_SUM], x[X_COUNT], p[P_EST_M0])
        elif kind == ESTIMATOR_ONLINE:
            unclipped = online_unclipped_kg(x[X_OL + 3], p[P_EST_M0])
    out[O_LOAD_UNCLIPPED] = unclipped
    if kind == ESTIMATOR_WINDOW and not frozen:
        total, samples, done, value = thrust_average_update(
            x[X_SUM], x[X_COUNT], x[X_DONE] != 0.0, x[X_VALUE], t_s, wrench[0],
            (qw, qx, qy, qz), p[P_EST_START], p[P_EST_END], p[P_EST_SWITCH], p[P_EST_M0],
            p[P_G])
        x[X_SUM], x[X_COUNT], x[X_VALUE] = total, samples, value
        x[X_DONE] = 1.0 if done else 0.0
        if done and (x[X_SWITCHED] == 0.0 or value != load):
            out[O_NEW], out[O_NEW_KG] = 1.0, value
    elif kind == ESTIMATOR_ONLINE and not frozen:
        (t_last, yf, vf, mass, cov, done, value, t_rel, count) = online_update(
            x[X_OL], x[X_OL + 1], x[X_OL + 2], x[X_OL + 3], x[X_OL + 4], x[X_DONE] != 0.0,
            x[X_VALUE], x[X_OL + 5], x[X_OL + 6], t_s, wrench[0], (qw, qx, qy, qz),
            inp[I_VEL + 2],
            p[P_EST_M0], p[P_G], p[P_OL], p[P_OL + 1], p[P_OL + 2], p[P_OL + 3], p[P_OL + 4],
            p[P_OL + 5], p[P_OL + 6])
        x[X_OL], x[X_OL + 1], x[X_OL + 2], x[X_OL + 3] = t_last, yf, vf, mass
        x[X_OL + 4], x[X_OL + 5], x[X_OL + 6] = cov, t_rel, count
        x[X_DONE], x[X_VALUE] = (1.0 if done else 0.0), value
        if done and (x[X_SWITCHED] == 0.0 or value != load):
            out[O_NEW], out[O_NEW_KG] = 1.0, value
    # --- mixer and motors
    b, k, d = p[P_B], p[P_K], p[P_D]
    if level == ACTION_ROTOR_SPEEDS:  # the agent's speed set points, past the mixer; the
        # wrench they produce at full health is agent_command's
        speed, rotor_sat = agent_rotor_speeds(x[X_ACTION:X_ACTION + 4], p[P_SMAX2])
        produced = wrench
    else:
        _, speed, produced, rotor_sat = mixer_allocate(wrench, b, k, d, p[P_SMAX2],
                                                       p[P_ATT_FIRST] != 0.0)
    tau_m = p[P_TAU]
    if tau_m > 0.0:
        speed = motor_lag_step(
            (x[X_SPEED], x[X_SPEED + 1], x[X_SPEED + 2], x[X_SPEED + 3]), speed, p[P_DT], tau_m)
    if tau_m > 0.0 or x[X_FACTOR_ON] != 0.0:
        f0, f1, f2, f3 = 1.0, 1.0, 1.0, 1.0
        if x[X_FACTOR_ON] != 0.0:
            f0, f1, f2, f3 = x[X_FACTOR], x[X_FACTOR + 1], x[X_FACTOR + 2], x[X_FACTOR + 3]
        produced = mixer_wrench(
            (speed[0] * speed[0] * f0, speed[1] * speed[1] * f1,
             speed[2] * speed[2] * f2, speed[3] * speed[3] * f3), b, k, d)
    # --- outputs
    out[O_THRUST] = wrench[0]
    out[O_U_APP] = produced[0]
    for i in range(3):
        out[O_TORQUE + i] = wrench[1 + i]
        out[O_ARM + i] = torque[i]
        out[O_TQ_APP + i] = produced[1 + i]
        out[O_ACCEL + i] = fo[F_ACCEL + i]
        out[O_GAMMA + i] = fo[F_GAMMA + i]
        out[O_S + i] = s_hat[i]
        out[O_INNER + i] = fo[F_INNER + i]
        out[O_OUTER + i] = fo[F_OUTER + i]
        out[O_POS_SAT + i] = fo[F_POS_SAT + i]
        out[O_ARM_REF + i] = x[X_REF + i]  # the filtered reference this step's torque used
        out[O_ARM_SAT + i] = 1.0 if sat[i] else 0.0
    for i in range(4):
        out[O_SPEED + i] = speed[i]
        out[O_ROTOR_SAT + i] = 1.0 if rotor_sat[i] else 0.0
        out[O_QD + i] = fo[F_QD + i]
    out[O_CLAMPED] = fo[F_CLAMPED]
    out[O_LOAD] = load
    # --- next state
    for i in range(3):
        x[X_INT + i] = fo[F_INT_NEXT + i]
        x[X_REF + i] = ref_next[i]
        x[X_RATE + i] = rate_next[i]
    for i in range(4):
        x[X_SPEED + i] = speed[i]


@kernel
def agent_rotor_speeds(speed_cmd_rad_s, speed_sq_max):
    """Rotor speed set points [rad/s] of an outside agent, clipped to ``[0, ω_max]``
    (``speed_sq_max`` = ω_max² [rad²/s²]): the speeds (4-tuple) and which were clipped."""
    top = math.sqrt(speed_sq_max)
    s0 = min(max(speed_cmd_rad_s[0], 0.0), top)
    s1 = min(max(speed_cmd_rad_s[1], 0.0), top)
    s2 = min(max(speed_cmd_rad_s[2], 0.0), top)
    s3 = min(max(speed_cmd_rad_s[3], 0.0), top)
    clipped = (s0 != speed_cmd_rad_s[0], s1 != speed_cmd_rad_s[1], s2 != speed_cmd_rad_s[2],
               s3 != speed_cmd_rad_s[3])
    return (s0, s1, s2, s3), clipped


@kernel
def agent_command(level, action, wrench, arm_torque_Nm, effort_limit_Nm, b, k, d, speed_sq_max):
    """The wrench ``(u [N], Γ [N·m] body)`` sent to the mixer and the arm torques [N·m]
    (clipped to ``±effort_limit_Nm``, with which were clipped) when an outside agent commands
    at ``level`` (:data:`ACTION_RESIDUAL`: ``action`` (7 floats: u, Γ, arm torques) added to
    the built-in laws' ``wrench`` and ``arm_torque_Nm``; :data:`ACTION_WRENCH`: ``action`` in
    their place; :data:`ACTION_ROTOR_SPEEDS`: ``action[0:4]`` are rotor speed set points
    [rad/s] (:func:`agent_rotor_speeds`), the wrench is the one they produce at full health
    (:func:`mixer_wrench`), ``action[4:7]`` the arm torques)."""
    if level == ACTION_RESIDUAL:
        w = (wrench[0] + action[0], wrench[1] + action[1], wrench[2] + action[2],
             wrench[3] + action[3])
        a0, a1, a2 = (arm_torque_Nm[0] + action[4], arm_torque_Nm[1] + action[5],
                      arm_torque_Nm[2] + action[6])
    elif level == ACTION_WRENCH:
        w = (action[0] + 0.0, action[1] + 0.0, action[2] + 0.0, action[3] + 0.0)
        a0, a1, a2 = action[4], action[5], action[6]
    else:
        s = agent_rotor_speeds(action[0:4], speed_sq_max)[0]
        w = mixer_wrench((s[0] * s[0], s[1] * s[1], s[2] * s[2], s[3] * s[3]), b, k, d)
        a0, a1, a2 = action[4], action[5], action[6]
    lim = effort_limit_Nm
    torque = (min(max(a0, -lim[0]), lim[0]), min(max(a1, -lim[1]), lim[1]),
              min(max(a2, -lim[2]), lim[2]))
    return w, torque, (abs(a0) > lim[0], abs(a1) > lim[1], abs(a2) > lim[2])


@kernel
def paper_switch(p, x, q, v, ref, m0, m1, nle, load_mass_kg, mass_hat_kg, arm_mass_hat_kg):
    """The bumpless load switch (README, difference 10) to the estimate ``load_mass_kg`` [kg]
    with m̂T ``mass_hat_kg`` and arm + load mass ``arm_mass_hat_kg`` [kg]: the integral ∫e of
    ``x`` (already advanced by this step's :func:`paper_control`) is reset so that, at this
    measurement, the new m̂T gives the same thrust vector ``u b3`` as the old one (target
    acceleration ``u_old b3 / m̂T_new − g e3``; with the reaction feed-forward on, less its
    acceleration for the servo's planned accelerations at the advanced filter state, at the
    old estimate, as ``ComposedController.switch_load_estimate``). ``(q, v)``: the true state
    of the step, read through :func:`sense` with the step's noise. The geometric law has no
    integral action: its ∫e is reset to zero (``GeometricController.switch_load_estimate``)."""
    meas = _zeros(FLIGHT_INPUTS)
    sense(q, v, x, meas)  # the step's measurement (its noise is still in x)
    qw, qx, qy, qz = meas[I_QUAT], meas[I_QUAT + 1], meas[I_QUAT + 2], meas[I_QUAT + 3]
    vel = (meas[I_VEL], meas[I_VEL + 1], meas[I_VEL + 2])
    err = (meas[I_POS] - ref[0], meas[I_POS + 1] - ref[1], meas[I_POS + 2] - ref[2])
    c = FP_COEFFS
    coeffs = (p[c:c + 6], p[c + 6:c + 12], p[c + 12:c + 18])
    accel_ff = (0.0, 0.0, 0.0)
    if p[P_COUPLING] != 0.0:
        zero = (0.0, 0.0, 0.0)
        planned = arm_servo(
            (x[X_REF], x[X_REF + 1], x[X_REF + 2]), (x[X_RATE], x[X_RATE + 1], x[X_RATE + 2]),
            (ref[4], ref[5], ref[6]), (q[7], q[8], q[9]), (v[6], v[7], v[8]),
            (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0), zero,
            (p[P_EFFORT], p[P_EFFORT + 1], p[P_EFFORT + 2]), p[P_WN], p[P_WB], p[P_ZETA], 0.0)[2]
        accel_ff, _ = reaction_feedforward(m0, m1, x[X_LOAD], nle, planned, (qw, qx, qy, qz),
                                           x[X_MASS], p[P_PIVOT] != 0.0)
    if p[P_GEO_ON] != 0.0:
        integral = (0.0, 0.0, 0.0)
    else:
        integral = bumpless_integral(coeffs, (x[X_INT], x[X_INT + 1], x[X_INT + 2]), err, vel,
                                     accel_ff, ref[3], x[X_MASS], mass_hat_kg,
                                     p[FP_THRUST_MAX], p[FP_G], p[FP_THRUST_MIN])
    x[X_INT], x[X_INT + 1], x[X_INT + 2] = integral[0], integral[1], integral[2]
    x[X_LOAD] = load_mass_kg
    x[X_SWITCHED] = 1.0
    x[X_MASS], x[X_ARM_MASS] = mass_hat_kg, arm_mass_hat_kg


@kernel
def truth(m0, m1, true_row, out):
    """The plant's true first moment S [kg·m] (base frame), composite CoM offset ζc = S / m_a
    [m] and Γarm [N·m] (free-flight form, at the applied thrust) for the output row ``out`` of
    this step, from the same CRBA bases as the controller's, at the TRUE load of
    ``true_row`` (:data:`TRUE`). Diagnostics only: the controllers never read them."""
    m = true_row[0]
    s0 = m0[1, 5] + m * (m1[1, 5] - m0[1, 5])
    s1 = m0[2, 3] + m * (m1[2, 3] - m0[2, 3])
    s2 = m0[0, 4] + m * (m1[0, 4] - m0[0, 4])
    out[O_S_TRUE], out[O_S_TRUE + 1], out[O_S_TRUE + 2] = s0, s1, s2
    ma = true_row[1]
    out[O_COM_TRUE], out[O_COM_TRUE + 1], out[O_COM_TRUE + 2] = s0 / ma, s1 / ma, s2 / ma
    g = gamma_arm_free_flight((s0, s1, s2), out[O_U_APP], true_row[2])
    out[O_GAMMA_TRUE], out[O_GAMMA_TRUE + 1], out[O_GAMMA_TRUE + 2] = g[0], g[1], g[2]
    out[O_LOAD_TRUE] = m


@kernel
def stop_screen(q, v, position_ref_world_m, cos_tilt_min, max_distance_m, max_body_rate_rad_s):
    """True if the state may have to stop the run: a non-finite entry, ``(R e3)·e3`` at or
    below ``cos_tilt_min`` (with a margin), a distance [m] from the reference at or above
    ``max_distance_m`` (with a margin), or a base rate |ω| [rad/s] (body frame, ``v[3:6]``)
    at or above ``max_body_rate_rad_s`` (with a margin). The runner then applies its stop
    rule exactly (:func:`quadmanip.stopping.stop_cause`)."""
    s = 0.0
    for i in range(len(q)):
        s += q[i] * 0.0
    for i in range(len(v)):
        s += v[i] * 0.0
    if s != 0.0:  # NaN or inf somewhere
        return True
    x, y, z, w = q[3], q[4], q[5], q[6]
    r22 = 1.0 - 2.0 * (x * x + y * y) / max(x * x + y * y + z * z + w * w, 1e-300)
    if r22 <= cos_tilt_min + 1e-9:
        return True
    dx = q[0] - position_ref_world_m[0]
    dy = q[1] - position_ref_world_m[1]
    dz = q[2] - position_ref_world_m[2]
    if dx * dx + dy * dy + dz * dz >= (max_distance_m * (1.0 - 1e-9)) ** 2:
        return True
    rate_sq = v[3] * v[3] + v[4] * v[4] + v[5] * v[5]
    return rate_sq >= (max_body_rate_rad_s * (1.0 - 1e-9)) ** 2
