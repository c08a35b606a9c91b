"""The engine's step with Pinocchio's ABA and CRBA called from compiled code.

The same step as the runner's calls of :mod:`.step` around ``pin.aba`` / ``pin.crba``
(:func:`quadmanip.engine.runner._engine_step`), in two compiled calls per step whatever N is:
:func:`native_before` (the controllers' CRBA at loads 0 and 1 kg, then
:func:`~.step.before_dynamics`) and :func:`native_dynamics` (the ABA of every batched
vehicle, the RKMK4 stages between them and the end of the step). The ABA and CRBA are
Pinocchio's, from the library of :mod:`quadmanip.engine.native` (imported only when it is
loaded: its symbols must be in the process before these kernels are compiled or loaded from
numba's cache).

``H`` is the step's (4, N) int64 handles table: row 0 the vehicles whose controllers take the
CRBA (:data:`H_CRBA`, filled to the count passed), rows 1 and 2 each vehicle's controller models
at loads 0 and 1 kg, row 3 each ABA column's plant model (in the order of ``cols``). ``slot``:
the first of the library's Pinocchio data the call uses (``n_threads`` of them from it): the
shards of a batch that fly at the same time in threads use slots of their own; the calls
release Python's lock (``nogil``) while they compute.
"""

from __future__ import annotations

try:
    from numba import types
except ImportError as exc:  # imported only on the compiled path (engine.native.enabled)
    raise ImportError("quadmanip.engine.native_step needs numba (pip install "
                      "'quadmanip[fast]')") from exc

from ..kernels import kernel
from ..kernels.contact import external_wrench
from .step import (
    B_AC,
    B_M0,
    B_M1,
    B_Q,
    B_QC,
    B_TAUC,
    B_VC,
    H_BATCHED,
    H_N,
    H_NQ,
    H_NV,
    H_RKMK4,
    I_COLS,
    before_dynamics,
    block_address,
    euler_end,
    int_block,
    rkmk4_end,
    stage_step,
)

__all__ = ["native_before", "native_dynamics", "native_steps", "RUN_DONE", "RUN_SWITCH",
           "RUN_FLAGGED", "H_CRBA", "H_MODEL0", "H_MODEL1", "H_COLUMN",
           "PARALLEL_MIN"]

H_CRBA, H_MODEL0, H_MODEL1, H_COLUMN = range(4)
"""Rows of the handles table ``H``."""
PARALLEL_MIN = 32
"""Vehicles from which the library's ABA / CRBA of one call run in threads (``n_threads``)."""

_i64, _ptr = types.int64, types.intp
_aba_columns = types.ExternalFunction(
    "qm_aba_columns",
    types.void(_i64, _ptr, _ptr, _i64, _ptr, _ptr, _ptr, _i64, _i64, _i64, _i64, _ptr, _ptr,
               _i64))
_placements = types.ExternalFunction("qm_placements", types.void(_i64, _i64, _ptr, _ptr))
_crba_rows = types.ExternalFunction(
    "qm_crba_rows",
    types.void(_i64, _ptr, _ptr, _ptr, _ptr, _i64, _ptr, _ptr, _i64, _i64, _i64, _i64))


@kernel(nogil=True, refcount=False)
def native_before(F, I, H, n_crba, noise_rows, k, dt_s, n_threads, slot):
    """The CRBA of the controllers of the vehicles ``H[H_CRBA, :n_crba]`` (models
    ``H[H_MODEL0]``, ``H[H_MODEL1]``) into the arena's ``m0`` and ``m1``, then
    :func:`~.step.before_dynamics` (``k``: the session's step, ``dt_s`` [s]); returns its
    count of load switches."""
    if n_crba:
        n, nq, nv = I[H_N], I[H_NQ], I[H_NV]
        h = H.ctypes.data
        _crba_rows(n_crba, h + 8 * n * H_CRBA, h + 8 * n * H_MODEL0, h + 8 * n * H_MODEL1,
                   block_address(F, I, B_Q), nq, block_address(F, I, B_M0),
                   block_address(F, I, B_M1), nv * nv, n_threads, PARALLEL_MIN, slot)
    return before_dynamics(F, I, noise_rows, k, dt_s)


@kernel
def _push_wrenches(F, I, H, X, XN, P, W, PF, count, slot):
    """Each of the first ``count`` batched columns under external forces (its vehicle's
    ``XN`` > 0): its joints' placements at the column's ``q`` (``P``, Pinocchio's forward
    kinematics), then the forces' wrenches on their joints' LOCAL frames (``W``,
    :func:`~quadmanip.kernels.contact.external_wrench` of each, in order, as
    :meth:`quadmanip.plant.Plant._external_forces` sums them); ``PF`` flags the columns."""
    cols = int_block(I, I_COLS, I[H_BATCHED])
    nq = I[H_NQ]
    q0 = block_address(F, I, B_QC)
    for j in range(count):
        n = cols[j]
        if XN[n] == 0:
            PF[j] = 0
            continue
        PF[j] = 1
        _placements(H[H_COLUMN, j], slot, q0 + 8 * nq * j, P[j].ctypes.data)
        w = W[j]
        w[:, :] = 0.0
        for i in range(XN[n]):
            row = X[n, i]
            joint = int(row[0])
            external_wrench(P[j, joint], row[1:4], row[4:7], row[7:10], w[joint])


@kernel
def _aba(F, I, H, count, n_threads, slot, X, XN, P, W, PF):
    """ABA of the first ``count`` batched columns (models ``H[H_COLUMN]``), those of vehicles
    under external forces with them (:func:`_push_wrenches`)."""
    n, nq, nv = I[H_N], I[H_NQ], I[H_NV]
    _push_wrenches(F, I, H, X, XN, P, W, PF, count, slot)
    _aba_columns(count, H.ctypes.data + 8 * n * H_COLUMN, block_address(F, I, B_QC), nq,
                 block_address(F, I, B_VC), block_address(F, I, B_TAUC),
                 block_address(F, I, B_AC), nv, n_threads, PARALLEL_MIN, slot,
                 PF.ctypes.data, W.ctypes.data, W.shape[1] * 6)


@kernel(nogil=True, refcount=False)
def native_dynamics(F, I, H, h, c, n_threads, slot, X, XN, P, W, PF):
    """The rest of the step (``h`` [s] the step, ``c`` half of it) after
    :func:`native_before`: the first ABA of every batched vehicle (the only one of the
    semi-implicit Euler ones, whose step then ends), the RKMK4 stages 2-4 with their ABA and
    the end of the RKMK4 step; returns how many vehicles are flagged. ``X``, ``XN``: each
    vehicle's external forces (:data:`~quadmanip.engine.native.PUSH_COLUMNS` each) and their
    count; ``P``, ``W``, ``PF``: work rows per column (placements, wrenches, flags)."""
    n_batched, n_rk = I[H_BATCHED], I[H_RKMK4]
    flagged = 0
    if n_batched:
        _aba(F, I, H, n_batched, n_threads, slot, X, XN, P, W, PF)
        if n_batched > n_rk:
            flagged = euler_end(F, I, h)
    if n_rk:
        for stage in range(1, 4):
            stage_step(F, I, stage, h if stage == 3 else c)
            _aba(F, I, H, n_rk, n_threads, slot, X, XN, P, W, PF)
        flagged += rkmk4_end(F, I, h)
    return flagged


RUN_DONE, RUN_SWITCH, RUN_FLAGGED = 0, 1, 2
"""Codes of :func:`native_steps`'s ``status[0]``: every step taken; step ``k`` (returned)
stopped before its dynamics for a load switch; step ``k - 1`` flagged ``status[1]``
vehicles."""


@kernel(nogil=True, refcount=False)
def native_steps(F, I, H, n_crba, noise_rows, k, k_stop, h, c, n_threads, slot, status, X, XN,
                 P, W, PF):
    """The session's steps ``k`` to ``k_stop - 1`` (:func:`native_before` and
    :func:`native_dynamics` each), in one call: until a step needs Python (``status``, see
    :data:`RUN_DONE`); returns the index of the next step."""
    while k < k_stop:
        if native_before(F, I, H, n_crba, noise_rows, k, h, n_threads, slot):
            status[0] = RUN_SWITCH
            return k
        flagged = native_dynamics(F, I, H, h, c, n_threads, slot, X, XN, P, W, PF)
        k += 1
        if flagged:
            status[0], status[1] = RUN_FLAGGED, flagged
            return k
    status[0] = RUN_DONE
    return k
