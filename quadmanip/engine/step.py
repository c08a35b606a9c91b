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
``abaInParallel`` reads and writes them; the kernels see them as (N, n) rows (the same memory).

The arena: every array of the step lives in two flat arrays, ``F`` (float64) and ``I`` (int64;
its header says the sizes, the float blocks' offsets and how many vehicles are active and
batched), and :func:`float_arrays` / :func:`int_arrays` make the named views of them. The
runner's calls therefore take a handful of arguments whatever they read (a compiled call
costs about 0.12 µs per array argument to unpack: 30 arguments cost as much as an ABA), and
:class:`~quadmanip.engine.runner.EngineData` holds the same views under the same names.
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
    WORK_ROWS,
    euler_final,
    rkmk4_begin,
    rkmk4_final,
    rkmk4_stage,
)
from .paper_step import (
    I_POS,
    NOUT,
    NP,
    NREF,
    NTRUE,
    NX,
    O_ARM,
    O_NEW,
    O_SPEED,
    X_FACTOR,
    X_NOISE,
    X_NOISE_ATT,
    X_NOISE_ON,
    paper_control,
    sense,
    stop_screen,
    truth,
)

__all__ = ["before_dynamics", "vehicle_time_s", "noise_all", "control_all", "begin_all",
           "stage_all", "final_all", "euler_final_all", "record_all", "STATE_OBSERVATION_SIZE",
           "observe_all", "observe_sensed", "FLOAT_BLOCKS", "INT_BLOCKS", "float_shapes",
           "float_arrays", "int_arrays", "stage_step", "rkmk4_end", "euler_end", "H_SIZE"]

FLOAT_BLOCKS = ("p", "x", "ref", "true", "out", "q", "v", "m0", "m1", "nle", "work",
                "ref_next", "cos_tilt_min", "max_distance_m", "max_body_rate_rad_s", "aero",
                "ground_ceiling_m", "qc_rows", "vc_rows", "tauc_rows", "ac_rows", "log_t",
                "log_q", "log_v", "log_out", "rotor_coeffs")
"""Names of the float blocks of the arena ``F``, in the order of :func:`float_shapes` and
:func:`float_arrays` (``*_rows``: the ABA columns as rows, one per batched vehicle)."""
(B_P, B_X, B_REF, B_TRUE, B_OUT, B_Q, B_V, B_M0, B_M1, B_NLE, B_WORK, B_REF_NEXT, B_COS_TILT,
 B_MAX_DISTANCE, B_MAX_RATE, B_AERO, B_GROUND, B_QC, B_VC, B_TAUC, B_AC, B_LOG_T, B_LOG_Q,
 B_LOG_V, B_LOG_OUT, B_ROTOR) = range(len(FLOAT_BLOCKS))
INT_BLOCKS = ("every", "count", "flags", "noise_slot", "noise_cursor", "k0", "idx", "cols",
              "state_offset", "root_dim")
"""Names of the int blocks of the arena ``I`` (N each), in the order of :func:`int_arrays`
(``idx``: the rows of the active vehicles; ``cols``: the batched vehicles in the order of the
ABA columns, RKMK4 first; both filled to the header's counts; ``state_offset``: where the
plant's own ``q`` and ``v`` start in a vehicle's rows, 0 on a free flyer, 3 on the pivot
bench, whose rows hold the free-flyer state with the base at O and still; ``root_dim``: the
plant's root joint's dimension in ``v``, 6 or 3)."""
I_FLAGS, I_COLS, I_OFFSET = (INT_BLOCKS.index(name) for name in ("flags", "cols",
                                                                   "state_offset"))
"""Indices of three int blocks (:func:`int_block`)."""
H_N, H_NQ, H_NV, H_SAMPLES, H_AERO, H_ACTIVE, H_BATCHED, H_RKMK4 = range(8)
"""The header of ``I``: vehicles, nq, nv, log samples, aerodynamic coefficients per vehicle,
active vehicles, batched vehicles (``cols``), of which RKMK4 (the first ones)."""
H_F = 8
"""``I[H_F + b]`` to ``I[H_F + b + 1]``: float block ``b``'s span in ``F``."""
H_SIZE = H_F + len(FLOAT_BLOCKS) + 1
"""Length of the header; the int blocks follow it."""


@kernel
def float_shapes(n, nq, nv, n_samples, n_aero):
    """The shapes of the float blocks (:data:`FLOAT_BLOCKS`) for ``n`` vehicles."""
    return ((n, NP), (n, NX), (n, NREF), (n, NTRUE), (n, NOUT), (n, nq), (n, nv),
            (n, nv, nv), (n, nv, nv), (n, 2, 6), (n, WORK_ROWS, nq), (n, 3), (n,), (n,),
            (n,), (n, n_aero), (n,), (n, nq), (n, nv), (n, nv), (n, nv), (n, n_samples),
            (n, n_samples, nq), (n, n_samples, nv), (n, n_samples, NOUT), (4,))


@kernel
def shapes_of(I):
    """:func:`float_shapes` of the arena whose header is ``I``'s."""
    return float_shapes(I[H_N], I[H_NQ], I[H_NV], I[H_SAMPLES], I[H_AERO])


@kernel
def block(F, I, b):
    """Float block ``b`` of the arena, flat (``reshape(shapes_of(I)[b])``: its array)."""
    return F[I[H_F + b]:I[H_F + b + 1]]


@kernel
def block_address(F, I, b):
    """The address of float block ``b``'s first float (what :func:`block` views, without
    making the view: a view costs about 25 ns in compiled code)."""
    return F.ctypes.data + 8 * I[H_F + b]


@kernel
def int_block(I, i, count):
    """The first ``count`` ints of int block ``i`` (:data:`INT_BLOCKS`), one view (what
    :func:`int_arrays` gives with the nine others)."""
    b = H_SIZE + i * I[H_N]
    return I[b:b + count]


@kernel
def float_arrays(F, I):
    """The float blocks of the arena (:data:`FLOAT_BLOCKS`) as views of ``F``."""
    s = float_shapes(I[H_N], I[H_NQ], I[H_NV], I[H_SAMPLES], I[H_AERO])
    o = I[H_F:H_SIZE]
    return (F[o[0]:o[1]].reshape(s[0]), F[o[1]:o[2]].reshape(s[1]),
            F[o[2]:o[3]].reshape(s[2]), F[o[3]:o[4]].reshape(s[3]),
            F[o[4]:o[5]].reshape(s[4]), F[o[5]:o[6]].reshape(s[5]),
            F[o[6]:o[7]].reshape(s[6]), F[o[7]:o[8]].reshape(s[7]),
            F[o[8]:o[9]].reshape(s[8]), F[o[9]:o[10]].reshape(s[9]),
            F[o[10]:o[11]].reshape(s[10]), F[o[11]:o[12]].reshape(s[11]),
            F[o[12]:o[13]], F[o[13]:o[14]], F[o[14]:o[15]], F[o[15]:o[16]].reshape(s[15]),
            F[o[16]:o[17]], F[o[17]:o[18]].reshape(s[17]), F[o[18]:o[19]].reshape(s[18]),
            F[o[19]:o[20]].reshape(s[19]), F[o[20]:o[21]].reshape(s[20]),
            F[o[21]:o[22]].reshape(s[21]), F[o[22]:o[23]].reshape(s[22]),
            F[o[23]:o[24]].reshape(s[23]), F[o[24]:o[25]].reshape(s[24]), F[o[25]:o[26]])


@kernel
def int_arrays(I):
    """The int blocks of the arena (:data:`INT_BLOCKS`) as views of ``I``; ``idx`` and
    ``cols`` cut to the header's counts."""
    n, b = I[H_N], H_SIZE
    return (I[b:b + n], I[b + n:b + 2 * n], I[b + 2 * n:b + 3 * n], I[b + 3 * n:b + 4 * n],
            I[b + 4 * n:b + 5 * n], I[b + 5 * n:b + 6 * n],
            I[b + 6 * n:b + 6 * n + I[H_ACTIVE]], I[b + 7 * n:b + 7 * n + I[H_BATCHED]],
            I[b + 8 * n:b + 9 * n], I[b + 9 * n:b + 10 * n])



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


@kernel(refcount=False)
def before_dynamics(F, I, noise_rows, k, dt_s):
    """Everything of the session's step ``k`` before the first ABA, in one call on the arena
    (``F``, ``I``: :func:`float_arrays`, :func:`int_arrays`): :func:`noise_all` and
    :func:`control_all` of the active vehicles, :func:`record_all` of those that record this
    step, :func:`begin_all` of the batched vehicles (``k0[n]``: the session's step at which
    vehicle ``n`` took its first, ``dt_s`` [s]: the step; ``noise_rows``: the noisy vehicles'
    blocks of noise). Returns :func:`control_all`'s count of load switches."""
    s = shapes_of(I)
    p, x = block(F, I, B_P).reshape(s[B_P]), block(F, I, B_X).reshape(s[B_X])
    ref, true = block(F, I, B_REF).reshape(s[B_REF]), block(F, I, B_TRUE).reshape(s[B_TRUE])
    out, q = block(F, I, B_OUT).reshape(s[B_OUT]), block(F, I, B_Q).reshape(s[B_Q])
    v, m0 = block(F, I, B_V).reshape(s[B_V]), block(F, I, B_M0).reshape(s[B_M0])
    m1, nle = block(F, I, B_M1).reshape(s[B_M1]), block(F, I, B_NLE).reshape(s[B_NLE])
    work, aero = block(F, I, B_WORK).reshape(s[B_WORK]), block(F, I, B_AERO).reshape(s[B_AERO])
    qcr, vcr = block(F, I, B_QC).reshape(s[B_QC]), block(F, I, B_VC).reshape(s[B_VC])
    taucr = block(F, I, B_TAUC).reshape(s[B_TAUC])
    log_t, log_q = block(F, I, B_LOG_T).reshape(s[B_LOG_T]), block(F, I, B_LOG_Q).reshape(
        s[B_LOG_Q])
    log_v, log_out = block(F, I, B_LOG_V).reshape(s[B_LOG_V]), block(F, I, B_LOG_OUT).reshape(
        s[B_LOG_OUT])
    rotor_coeffs = block(F, I, B_ROTOR)
    (every, count, _flags, noise_slot, noise_cursor, k0, idx, cols, offset, root_dim
     ) = int_arrays(I)
    noise_all(x, noise_slot, noise_cursor, noise_rows, idx)
    n_new = control_all(p, x, q, v, ref, m0, m1, nle, true, k, k0, dt_s, out, idx)
    record_all(k, k0, dt_s, idx, every, count, q, v, out, log_t, log_q, log_v, log_out)
    begin_all(x, q, v, out, work, rotor_coeffs, aero, cols, qcr, vcr, taucr, offset, root_dim)
    return n_new


@kernel(refcount=False)
def stage_step(F, I, stage, c):
    """RKMK4 stage ``stage + 1`` of the batched RKMK4 vehicles on the arena, from the ABA
    columns: :func:`stage_all` (``c`` [s]: h/2, h/2, h)."""
    s = shapes_of(I)
    cols = int_block(I, I_COLS, I[H_RKMK4])  # the batched columns, the RKMK4 ones first
    stage_all(block(F, I, B_WORK).reshape(s[B_WORK]), block(F, I, B_AC).reshape(s[B_AC]),
              stage, c, cols, block(F, I, B_QC).reshape(s[B_QC]),
              block(F, I, B_VC).reshape(s[B_VC]), block(F, I, B_TAUC).reshape(s[B_TAUC]))


@kernel(refcount=False)
def rkmk4_end(F, I, h):
    """:func:`final_all` of the batched RKMK4 vehicles on the arena (``h`` [s]: the step),
    into the state arrays; returns how many are flagged."""
    return _end(F, I, h, False)


@kernel(refcount=False)
def euler_end(F, I, h):
    """:func:`euler_final_all` of the batched semi-implicit Euler vehicles on the arena (their
    ABA columns follow the RKMK4 ones), into the state arrays; returns how many are
    flagged."""
    return _end(F, I, h, True)


@kernel
def _end(F, I, h, euler):
    s = shapes_of(I)
    n, n_rk = I[H_N], I[H_RKMK4]
    flags, offset = int_block(I, I_FLAGS, n), int_block(I, I_OFFSET, n)
    cols = int_block(I, I_COLS, I[H_BATCHED])
    work, acr = block(F, I, B_WORK).reshape(s[B_WORK]), block(F, I, B_AC).reshape(s[B_AC])
    q, v = block(F, I, B_Q).reshape(s[B_Q]), block(F, I, B_V).reshape(s[B_V])
    ref_next = block(F, I, B_REF_NEXT).reshape(s[B_REF_NEXT])
    cos_tilt_min, max_distance_m = block(F, I, B_COS_TILT), block(F, I, B_MAX_DISTANCE)
    max_body_rate_rad_s, ground_ceiling_m = block(F, I, B_MAX_RATE), block(F, I, B_GROUND)
    if euler:
        return euler_final_all(work, acr[n_rk:], h, cols[n_rk:], q, v, ref_next,
                               cos_tilt_min, max_distance_m, max_body_rate_rad_s,
                               ground_ceiling_m, flags, offset)
    return final_all(work, acr, h, cols[:n_rk], q, v, ref_next, cos_tilt_min, max_distance_m,
                     max_body_rate_rad_s, ground_ceiling_m, flags, offset)


@kernel
def begin_all(x, q, v, out, work, rotor_coeffs, aero, cols, qcr, vcr, taucr, offset, root_dim):
    """Start the RKMK4 step of the vehicles ``cols`` (held force from the output rows' rotor
    speeds and arm torques, the rotor factors of ``x``, the aerodynamic coefficients of
    ``aero``) on their plant's state (from ``offset[n]`` in the rows, root joint of dimension
    ``root_dim[n]``); write the first stage's columns (rows ``j`` of ``qcr``, ``vcr``,
    ``taucr``, from their start: the plant's sizes)."""
    nq, nv = q.shape[1], v.shape[1]
    for j in range(len(cols)):
        n = cols[j]
        o, xn, w, s = out[n], x[n], work[n], offset[n]
        rkmk4_begin(w, q[n, s:], v[n, s:], o[O_SPEED:O_SPEED + 4], xn[X_FACTOR:X_FACTOR + 4],
                    o[O_ARM:O_ARM + 3], rotor_coeffs, aero[n], root_dim[n])
        for i in range(nq - s):
            qcr[j, i] = q[n, s + i]
        for i in range(nv - s):
            vcr[j, i] = v[n, s + i]
            taucr[j, i] = w[ROW_TAU, i]


@kernel
def stage_all(work, acr, stage, c, cols, qcr, vcr, taucr):
    """RKMK4 stage ``stage + 1`` of the vehicles ``cols`` from the ABA columns (rows ``j`` of
    ``acr``); write the next stage's columns (rows of ``qcr``, ``vcr``, ``taucr``; ``c`` [s]:
    h/2, h/2, h)."""
    nq, nv = qcr.shape[1], vcr.shape[1]
    for j in range(len(cols)):
        w = work[cols[j]]
        rkmk4_stage(w, acr[j], stage, c)
        for i in range(nq):
            qcr[j, i] = w[ROW_Q_STAGE + stage - 1, i]
        for i in range(nv):
            vcr[j, i] = w[ROW_V_STAGE + stage - 1, i]
            taucr[j, i] = w[ROW_TAU + stage, i]


@kernel
def final_all(work, acr, h, cols, q_next, v_next, ref_next, cos_tilt_min, max_distance_m,
              max_body_rate_rad_s, ground_ceiling_m, flags, offset):
    """End the RKMK4 step of the vehicles ``cols`` (ABA columns: rows ``j`` of ``acr``) into
    ``q_next``, ``v_next`` from ``offset[n]`` (may be the
    state arrays themselves: the step started from its copy in ``work``) and screen the
    new states (:func:`~.paper_step.stop_screen` against the next step's reference position,
    then :func:`near_ground`); returns how many vehicles need the runner's attention
    (flag != SCREEN_OK)."""
    n_flagged = 0
    for j in range(len(cols)):
        n = cols[j]
        rkmk4_final(work[n], acr[j], h, q_next[n, offset[n]:], v_next[n, offset[n]:])
        n_flagged += flag_one(n, h, q_next, v_next, ref_next, cos_tilt_min, max_distance_m,
                              max_body_rate_rad_s, ground_ceiling_m, flags)
    return n_flagged


@kernel
def euler_final_all(work, acr, h, cols, q_next, v_next, ref_next, cos_tilt_min,
                    max_distance_m, max_body_rate_rad_s, ground_ceiling_m, flags, offset):
    """:func:`final_all` for the vehicles ``cols`` that fly the semi-implicit Euler
    integrator: their step is :func:`~quadmanip.kernels.plant_step.euler_final` of the one
    ABA column (row ``j`` of ``acr``) of the step's start (``h`` [s])."""
    n_flagged = 0
    for j in range(len(cols)):
        n = cols[j]
        euler_final(work[n], acr[j], h, q_next[n, offset[n]:], v_next[n, offset[n]:])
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
def _observation(q, v, sensed, inp, out):
    """One vehicle's observation row ``out`` (:func:`observe_all`) through
    :func:`~.paper_step.sense` with the sensor row ``sensed`` (:data:`~.paper_step.X`: its
    noise fields), ``inp`` a work row."""
    sense(q, v, sensed, inp)
    for i in range(13):
        out[i] = inp[I_POS + i]
    for i in range(3):
        out[13 + i] = q[7 + i]
        out[16 + i] = v[6 + i]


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
        _observation(q[n], v[n], perfect, inp, out[j])


@kernel
def observe_sensed(q, v, x, noise_slot, noise_cursor, noise_rows, rows, out):
    """As :func:`observe_all`, through each vehicle's sensors: one with noisy sensors
    (``noise_slot[n]`` >= 0) reads the state with the noise its step's compiled call loads
    (:func:`noise_all`: row ``noise_cursor[n]`` of its block, read here, not advanced), the
    measurement of :class:`quadmanip.sensors.NoisySensors`; the others the exact state."""
    sensed = np.zeros(NX)
    inp = np.zeros(FLIGHT_INPUTS)
    for j in range(len(rows)):
        n = rows[j]
        s = noise_slot[n]
        sensed[X_NOISE_ON] = 0.0
        if s >= 0:
            sensed[X_NOISE_ON] = x[n, X_NOISE_ON]
            sensed[X_NOISE_ATT] = x[n, X_NOISE_ATT]
            c = noise_cursor[n]
            for i in range(12):
                sensed[X_NOISE + i] = noise_rows[s, c, i]
        _observation(q[n], v[n], sensed, inp, out[j])
