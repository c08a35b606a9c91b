"""One step over N vehicles: compiled calls around Pinocchio's ABA.

Each kernel loops over the vehicles it is given (``idx``: rows of the data arrays; ``cols``:
the vehicles whose plant step is batched, in the order of the ABA columns) and calls the
per-vehicle kernels that hold the laws (:mod:`.paper_step`) and the RKMK4 stages
(:mod:`quadmanip.kernels.plant_step`); the loop of the runner calls, per step and whatever N:

1. :func:`before_dynamics`: :func:`noise_all` (the step's sensor noise of the vehicles with
   noisy sensors), :func:`control_all` (controller, estimator, mixer, motors and the step's
   truth), :func:`record_all` (the log rows of the vehicles that record this
   step) and :func:`begin_all` (the held force and the first stage's columns for ABA);
3. ABA on the columns (``pin.abaInParallel`` per true-load group, ``pin.aba`` for a group of
   one): the vehicles of the semi-implicit Euler integrator end their step after the first
   (:func:`euler_final_all`: the new state and the stop screen), those of RKMK4 take it four
   times, with :func:`stage_all` between them;
4. :func:`final_all`: the new state of the RKMK4 vehicles and the stop screen;

Column buffers are (n, N) arrays in Fortran order (one column per vehicle), as
``abaInParallel`` reads and writes them.
"""

from __future__ import annotations

import numpy as np

from ..kernels import kernel
from ..kernels.contact import near_ground
from ..kernels.flight import FLIGHT_INPUTS
from ..kernels.plant_step import (
    ROW_Q_STAGE,
    ROW_TAU,
    ROW_V_STAGE,
    euler_final,
    rkmk4_begin,
    rkmk4_final,
    rkmk4_stage,
)
from .paper_step import (
    I_POS,
    NX,
    O_ARM,
    O_NEW,
    O_SPEED,
    X_FACTOR,
    X_NOISE,
    paper_control,
    sense,
    stop_screen,
    truth,
)

__all__ = ["before_dynamics", "vehicle_time_s", "noise_all", "control_all", "begin_all",
           "stage_all", "final_all", "euler_final_all", "record_all", "STATE_OBSERVATION_SIZE",
           "observe_all"]

SCREEN_OK, SCREEN_CHECK, SCREEN_NON_FINITE, SCREEN_GROUND = 0, 1, 2, 3
"""Codes of :func:`final_all`'s flags: go on; apply the stop rule; the step overflowed; the
next step may reach the ground (its plant step then evaluates the contact)."""


@kernel
def control_all(p, x, q, v, ref, m0, m1, nle, true, k, k0, dt_s, out, idx):
    """:func:`~.paper_step.paper_control` and :func:`~.paper_step.truth` of the vehicles
    ``idx`` at the session's step ``k`` (vehicle ``n``'s own step ``k - k0[n]``, time
    ``(k - k0[n]) · dt_s`` [s]: :func:`vehicle_time_s`); returns how many of them ask for a
    load switch this step."""
    n_new = 0
    for j in range(len(idx)):
        n = idx[j]
        t_s = vehicle_time_s(k, k0[n], dt_s)
        paper_control(p[n], x[n], q[n], v[n], ref[n], m0[n], m1[n], nle[n], t_s, out[n])
        truth(m0[n], m1[n], true[n], out[n])
        if out[n, O_NEW] != 0.0:
            n_new += 1
    return n_new


@kernel
def noise_all(x, noise_slot, noise_cursor, noise_rows, idx):
    """Copy the step's sensor noise of the vehicles ``idx`` with noisy sensors (``noise_slot``
    >= 0) into their rows ``x`` (:data:`~.paper_step.X` ``noise``): row ``noise_cursor[n]``
    of their block ``noise_rows[noise_slot[n]]`` (rows of
    :data:`quadmanip.sensors.NOISE_ROW`, drawn by the runner), then advance the cursor."""
    for j in range(len(idx)):
        n = idx[j]
        s = noise_slot[n]
        if s < 0:
            continue
        c = noise_cursor[n]
        for i in range(12):
            x[n, X_NOISE + i] = noise_rows[s, c, i]
        noise_cursor[n] = c + 1


@kernel
def vehicle_time_s(k, k0, dt_s):
    """The time [s] of a vehicle's own step at the session's step ``k``: its step ``k − k0``
    (``k0``: the session's step at which the vehicle took its first) times ``dt_s`` [s]. Every
    vehicle of a session keeps its own clock this way; it equals ``k · dt_s`` for a vehicle
    that started with the session (``k0 = 0``)."""
    return (k - k0) * dt_s


@kernel
def before_dynamics(p, x, q, v, ref, m0, m1, nle, true, k, k0, dt_s, out, idx, every, count,
                    log_t, log_q, log_v, log_out, work, rotor_coeffs, aero, cols, qc, vc, tauc,
                    noise_slot, noise_cursor, noise_rows):
    """Everything of the session's step ``k`` before the first ABA, in one call:
    :func:`noise_all` and :func:`control_all` of the vehicles ``idx``, :func:`record_all` of
    those that record this step, :func:`begin_all` of the batched vehicles ``cols``
    (``k0[n]``: the session's step at which vehicle ``n`` took its first, ``dt_s`` [s]: the
    step). Returns :func:`control_all`'s count of load switches."""
    noise_all(x, noise_slot, noise_cursor, noise_rows, idx)
    n_new = control_all(p, x, q, v, ref, m0, m1, nle, true, k, k0, dt_s, out, idx)
    record_all(k, k0, dt_s, idx, every, count, q, v, out, log_t, log_q, log_v, log_out)
    begin_all(x, q, v, out, work, rotor_coeffs, aero, cols, qc, vc, tauc)
    return n_new


@kernel
def begin_all(x, q, v, out, work, rotor_coeffs, aero, cols, qc, vc, tauc):
    """Start the RKMK4 step of the vehicles ``cols`` (held force from the output rows' rotor
    speeds and arm torques, the rotor factors of ``x``, the aerodynamic coefficients of
    ``aero``); write the first stage's columns."""
    nq, nv = q.shape[1], v.shape[1]
    for j in range(len(cols)):
        n = cols[j]
        o, xn, w = out[n], x[n], work[n]
        rkmk4_begin(w, q[n], v[n], o[O_SPEED:O_SPEED + 4], xn[X_FACTOR:X_FACTOR + 4],
                    o[O_ARM:O_ARM + 3], rotor_coeffs, aero[n], 6)
        for i in range(nq):
            qc[i, j] = q[n, i]
        for i in range(nv):
            vc[i, j] = v[n, i]
            tauc[i, j] = w[ROW_TAU, i]


@kernel
def stage_all(work, ac, stage, c, cols, qc, vc, tauc):
    """RKMK4 stage ``stage + 1`` of the vehicles ``cols`` from the ABA columns ``ac``; write
    the next stage's columns (``c`` [s]: h/2, h/2, h)."""
    nq, nv = qc.shape[0], vc.shape[0]
    for j in range(len(cols)):
        w = work[cols[j]]
        rkmk4_stage(w, ac[:, j], stage, c)
        for i in range(nq):
            qc[i, j] = w[ROW_Q_STAGE + stage - 1, i]
        for i in range(nv):
            vc[i, j] = w[ROW_V_STAGE + stage - 1, i]
            tauc[i, j] = w[ROW_TAU + stage, i]


@kernel
def final_all(work, ac, h, cols, q_next, v_next, ref_next, cos_tilt_min, max_distance_m,
              max_body_rate_rad_s, ground_ceiling_m, flags):
    """End the RKMK4 step of the vehicles ``cols`` into ``q_next``, ``v_next`` (may be the
    state arrays themselves: the step started from its copy in ``work``) and screen the
    new states (:func:`~.paper_step.stop_screen` against the next step's reference position,
    then :func:`near_ground`); returns how many vehicles need the runner's attention
    (flag != SCREEN_OK)."""
    n_flagged = 0
    for j in range(len(cols)):
        n = cols[j]
        rkmk4_final(work[n], ac[:, j], h, q_next[n], v_next[n])
        n_flagged += flag_one(n, h, q_next, v_next, ref_next, cos_tilt_min, max_distance_m,
                              max_body_rate_rad_s, ground_ceiling_m, flags)
    return n_flagged


@kernel
def euler_final_all(work, ac, h, cols, q_next, v_next, ref_next, cos_tilt_min, max_distance_m,
                    max_body_rate_rad_s, ground_ceiling_m, flags):
    """:func:`final_all` for the vehicles ``cols`` that fly the semi-implicit Euler
    integrator: their step is :func:`~quadmanip.kernels.plant_step.euler_final` of the one
    ABA column ``ac[:, j]`` of the step's start (``h`` [s])."""
    n_flagged = 0
    for j in range(len(cols)):
        n = cols[j]
        euler_final(work[n], ac[:, j], h, q_next[n], v_next[n])
        n_flagged += flag_one(n, h, q_next, v_next, ref_next, cos_tilt_min, max_distance_m,
                              max_body_rate_rad_s, ground_ceiling_m, flags)
    return n_flagged


@kernel
def flag_one(n, h, q_next, v_next, ref_next, cos_tilt_min, max_distance_m,
             max_body_rate_rad_s, ground_ceiling_m, flags):
    """Screen vehicle ``n``'s new state into ``flags[n]`` (:func:`screen_one`, then
    :func:`near_ground` for the next step of ``h`` [s]); 1 if flagged, else 0."""
    flags[n] = screen_one(q_next[n], v_next[n], ref_next[n], cos_tilt_min[n],
                          max_distance_m[n], max_body_rate_rad_s[n])
    if flags[n] == SCREEN_OK and near_ground(q_next[n], v_next[n], ground_ceiling_m[n], h):
        flags[n] = SCREEN_GROUND
    return 0 if flags[n] == SCREEN_OK else 1


@kernel
def screen_one(q, v, ref_position, cos_tilt_min, max_distance_m, max_body_rate_rad_s):
    """The flag of one new state (``SCREEN_*``)."""
    s = 0.0
    for i in range(len(q)):
        s += q[i] * 0.0
    for i in range(len(v)):
        s += v[i] * 0.0
    if s != 0.0:
        return SCREEN_NON_FINITE
    if stop_screen(q, v, ref_position, cos_tilt_min, max_distance_m, max_body_rate_rad_s):
        return SCREEN_CHECK
    return SCREEN_OK


@kernel
def record_all(k, k0, dt_s, idx, every, count, q, v, out, log_t, log_q, log_v, log_out):
    """Copy the session's step ``k`` (vehicle ``n``'s own step ``k − k0[n]`` at its time
    [s], :func:`vehicle_time_s`; the state it starts from, its outputs) of the vehicles
    ``idx`` that record it (their own step a multiple of their ``every``) into row
    ``count[n]`` of their logs."""
    for j in range(len(idx)):
        n = idx[j]
        c = count[n]
        if (k - k0[n]) % every[n] != 0 or c >= log_t.shape[1]:  # (the logs hold every
            continue  # recorded step)
        log_t[n, c] = vehicle_time_s(k, k0[n], dt_s)
        for i in range(q.shape[1]):
            log_q[n, c, i] = q[n, i]
        for i in range(v.shape[1]):
            log_v[n, c, i] = v[n, i]
        for i in range(out.shape[1]):
            log_out[n, c, i] = out[n, i]
        count[n] = c + 1


STATE_OBSERVATION_SIZE = 19
"""Floats per vehicle of :func:`observe_all`."""


@kernel
def observe_all(q, v, rows, out):
    """The exact state of the vehicles ``rows`` as an agent reads it, into ``out[j]``
    (:data:`STATE_OBSERVATION_SIZE` floats per vehicle): position [m] (world), velocity [m/s]
    (world, ``R(q) v_lin``), attitude quaternion ``(w, x, y, z)``, body rate [rad/s], arm
    angles [rad], arm rates [rad/s]: :func:`~.paper_step.sense` with perfect sensors, then
    the arm's coordinates."""
    perfect = np.zeros(NX)
    inp = np.zeros(FLIGHT_INPUTS)
    for j in range(len(rows)):
        n = rows[j]
        sense(q[n], v[n], perfect, inp)
        for i in range(13):
            out[j, i] = inp[I_POS + i]
        for i in range(3):
            out[j, 13 + i] = q[n, 7 + i]
            out[j, 16 + i] = v[n, 6 + i]
