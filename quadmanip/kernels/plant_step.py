"""RKMK4 plant step with kernels for everything but Pinocchio's ABA (``Plant.step``, ``rkmk4``).

``pin.aba`` has to be called from Python between the stages, so one RKMK4 step is a Python
driver, :meth:`FastRKMK4.step`, that calls ABA four times and the kernels below for all the
rest (held force, stage configurations on the Lie group, ``dexp⁻¹`` of the stage velocities,
gyroscopic torque at each stage's rate, the final combination):

* :func:`held_force`: the part of ``tau`` constant over a step (thrust, drag, arm torques);
* :func:`stage_torque`: ``tau`` of a stage, with the rotors' gyroscopic torque (eq. 14);
* :func:`integrate_config`: ``q ⊕ θ`` of the whole configuration (root + revolute joints);
* :func:`rkmk4_begin`, :func:`rkmk4_stage`, :func:`rkmk4_final`: a step in three kernels
  (held force and first torque; ``θ = c k``, ``v_s = v + c a``, ``q_s = q ⊕ θ``,
  ``k_s = dexp⁻¹(θ) v_s`` and ``tau_s`` of stages 2-4; ``q⁺ = q ⊕ h/6 (k1 + 2 k2 + 2 k3 + k4)``,
  ``v⁺ = v + h/6 (acc1 + ...)``) sharing one work array of :data:`WORK_ROWS` rows, so that each
  compiled call takes few arguments.

The root joint comes first in ``q`` and ``v`` (``Plant`` checks it): ``root_dim`` is 6 for a
free flyer (``q = (p, quat_xyzw, arm)``, ``v = (v_lin, w, arm rates)``, body frame) and 3 for
the pivot (``q = (quat_xyzw, arm)``, ``v = (w, arm rates)``). The Lie-group parts are those
of :mod:`quadmanip.kernels.lie`, which ``Plant.step`` uses too: the two steps agree to
round-off.

External forces stay on the slow path: ``Plant.step`` takes its Python path for such steps
(same answer, no speed-up); the ground's forces reach :class:`FastRKMK4` through its ``forces``
argument, evaluated at each stage. The ``semi_implicit_euler`` step is :func:`rkmk4_begin`,
one ABA and :func:`euler_final` (:class:`FastSemiImplicitEuler`, which ``Plant.step`` runs
for that integrator, external forces and ground included, and the engine's batched step).
:class:`FastRKMK4` takes explicit arrays (no ``PlantInput``, no checks), for a closed loop
that validates its inputs once.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from . import ACTIVE, kernel
from .aero import aero_weights, aero_wrench
from .lie import _compose, _dexp_inv_se3_given, dexp_inv_so3, exp6, integrate_so3
from .rotors import mixer_wrench

__all__ = [
    "held_force",
    "stage_torque",
    "rkmk4_begin",
    "integrate_config",
    "rkmk4_stage",
    "rkmk4_final",
    "euler_final",
    "FastRKMK4",
    "FastSemiImplicitEuler",
    "WORK_ROWS",
]


@kernel
def held_force(speed_rad_s, thrust_factor, arm_torque_Nm, rotor_coeffs, root_dim, tau_out):
    """Write into ``tau_out`` (size nv) the generalized force held over a step and return the
    rotors' momentum along z_b [kg·m²/s] (eq. 14).

    ``tau_out``: rotor thrust (free flyer only) and drag torques of ``speed² · thrust_factor``
    on the base (body frame), the arm joint torques [N·m] after the root, zeros elsewhere.
    ``rotor_coeffs = (b, k, d, Jr)``: thrust coefficient [N·s²], drag coefficient [N·m·s²],
    arm length [m], rotor inertia [kg·m²] (0 to leave the gyroscopic torque out).
    """
    s, f = speed_rad_s, thrust_factor
    b, k, d, jr = rotor_coeffs[0], rotor_coeffs[1], rotor_coeffs[2], rotor_coeffs[3]
    sq = (s[0] * s[0] * f[0], s[1] * s[1] * f[1], s[2] * s[2] * f[2], s[3] * s[3] * f[3])
    u, g1, g2, g3 = mixer_wrench(sq, b, k, d)
    for i in range(len(tau_out)):
        tau_out[i] = 0.0
    ang0 = 3 if root_dim == 6 else 0
    if root_dim == 6:
        tau_out[2] = u
    tau_out[ang0] = g1
    tau_out[ang0 + 1] = g2
    tau_out[ang0 + 2] = g3
    for i in range(len(arm_torque_Nm)):
        tau_out[root_dim + i] = arm_torque_Nm[i]
    return jr * (-s[0] + s[1] - s[2] + s[3])


@kernel
def stage_torque(v, tau_held, momentum_z_kgm2_s, aero, weights, root_dim, tau_out):
    """``tau_out = tau_held + ΓG(w) + aero(v)``: the gyroscopic torque ``−w × (h e3)`` of the
    rotors' momentum ``h`` [kg·m²/s] at the rate ``w`` [rad/s] of ``v`` (eq. 14; none when
    h = 0) and the aerodynamic wrench (:func:`~quadmanip.kernels.aero.aero_wrench` with the
    coefficients ``aero`` and rotor weights ``weights``; none when they are zeros)."""
    n = len(tau_out)
    tau_out[:n] = tau_held[:n]
    if momentum_z_kgm2_s != 0.0:
        ang0 = 3 if root_dim == 6 else 0
        h = momentum_z_kgm2_s
        tau_out[ang0] = tau_held[ang0] + -v[ang0 + 1] * h
        tau_out[ang0 + 1] = tau_held[ang0 + 1] + v[ang0] * h
        tau_out[ang0 + 2] = tau_held[ang0 + 2] + 0.0
    aero_wrench(v, root_dim, aero, weights, tau_out)


@kernel
def integrate_config(q, theta, root_dim, q_out):
    """``q_out = q ⊕ theta`` (``pin.integrate``): Lie-group root, vector-space revolute joints."""
    if root_dim == 6:
        r = _compose(q, exp6(theta), True)
        for i in range(7):
            q_out[i] = r[i]
        nq_root = 7
    else:
        r4 = integrate_so3(q, theta)
        for i in range(4):
            q_out[i] = r4[i]
        nq_root = 4
    for i in range(len(theta) - root_dim):
        q_out[nq_root + i] = q[nq_root + i] + theta[root_dim + i]


# Rows of the work array ``W`` (shape (WORK_ROWS, nq), nq = nv + 1 for both roots) shared by
# rkmk4_begin / rkmk4_stage / rkmk4_final: one array argument instead of a dozen.
ROW_Q, ROW_V, ROW_TAU_HELD = 0, 1, 2
ROW_TAU = 3  # 3..6: tau of stages 1..4
ROW_Q_STAGE = 7  # 7..9: q of stages 2..4
ROW_V_STAGE = 10  # 10..12: v of stages 2..4
ROW_K = 13  # 13..15: k of stages 2..4 (k1 = v)
ROW_A = 16  # 16..18: ABA output of stages 1..3
ROW_THETA = 19
ROW_SCALARS = 20  # (rotor momentum [kg·m²/s], root_dim, nv)
ROW_AERO = 21  # the AERO_SIZE aerodynamic coefficients (kernels.aero)
ROW_AERO_W = 22  # the rotors' aerodynamic weights f_j |s_j| [rad/s]
WORK_ROWS = 23


@kernel
def rkmk4_begin(work, q, v, speed_rad_s, thrust_factor, arm_torque_Nm, rotor_coeffs, aero,
                root_dim):
    """Start a step: copy ``q``, ``v`` and the aerodynamic coefficients ``aero``
    (:data:`~quadmanip.kernels.aero.AERO_SIZE`) into ``work``, write the held force
    (:func:`held_force`) and the first stage's torque (:func:`stage_torque` at ``v``)."""
    nv = len(v)
    wq, wv, wa = work[ROW_Q], work[ROW_V], work[ROW_AERO]
    for i in range(nv + 1):
        wq[i] = q[i]
    for i in range(nv):
        wv[i] = v[i]
    for i in range(len(aero)):
        wa[i] = aero[i]
    aero_weights(speed_rad_s, thrust_factor, work[ROW_AERO_W])
    h = held_force(speed_rad_s, thrust_factor, arm_torque_Nm, rotor_coeffs, root_dim,
                   work[ROW_TAU_HELD])
    stage_torque(v, work[ROW_TAU_HELD], h, work[ROW_AERO], work[ROW_AERO_W], root_dim,
                 work[ROW_TAU])
    sc = work[ROW_SCALARS]
    sc[0] = h
    sc[1] = root_dim
    sc[2] = nv


@kernel
def rkmk4_stage(work, a_prev, stage, c):
    """RKMK4 stage ``stage + 1`` (``stage`` = 1, 2, 3) from the previous stage's ABA output
    ``a_prev`` and the coefficient ``c`` [s] (``h/2``, ``h/2``, ``h``): ``θ = c k_prev``,
    ``v_s = v + c a_prev``, ``q_s = q ⊕ θ``, ``k_s = dexp⁻¹(θ) v_s`` (identity on the revolute
    joints) and the stage's ``tau`` (held force plus the gyroscopic torque at ``v_s``), all in
    ``work``; ``a_prev`` is kept there (ABA's output buffer is overwritten by the next call)."""
    sc = work[ROW_SCALARS]
    momentum, root_dim, nv = sc[0], int(sc[1]), int(sc[2])
    q, v = work[ROW_Q], work[ROW_V]
    k_prev = v if stage == 1 else work[ROW_K + stage - 2]
    a_store = work[ROW_A + stage - 1]
    q_out, v_out = work[ROW_Q_STAGE + stage - 1], work[ROW_V_STAGE + stage - 1]
    k_out = work[ROW_K + stage - 1]
    a_store[:nv] = a_prev[:nv]
    for i in range(nv):
        v_out[i] = v[i] + c * a_prev[i]
    if root_dim == 6:
        th = (c * k_prev[0], c * k_prev[1], c * k_prev[2], c * k_prev[3], c * k_prev[4],
              c * k_prev[5])
        e = exp6(th)
        (q_out[0], q_out[1], q_out[2], q_out[3], q_out[4], q_out[5],
         q_out[6]) = _compose(q, e, True)
        (k_out[0], k_out[1], k_out[2], k_out[3], k_out[4],
         k_out[5]) = _dexp_inv_se3_given(th, v_out, e[0], e[1], e[2])
        nq_root = 7
    else:
        th3 = (c * k_prev[0], c * k_prev[1], c * k_prev[2])
        r4 = integrate_so3(q, th3)
        for i in range(4):
            q_out[i] = r4[i]
        k3 = dexp_inv_so3(th3, v_out)
        for i in range(3):
            k_out[i] = k3[i]
        nq_root = 4
    for i in range(nv - root_dim):
        q_out[nq_root + i] = q[nq_root + i] + c * k_prev[root_dim + i]
        k_out[root_dim + i] = v_out[root_dim + i]
    stage_torque(v_out, work[ROW_TAU_HELD], momentum, work[ROW_AERO], work[ROW_AERO_W],
                 root_dim, work[ROW_TAU + stage])


@kernel
def rkmk4_final(work, acc4, h, q_out, v_out):
    """End a step: ``θ = h/6 (k1 + 2 k2 + 2 k3 + k4)`` (k1 = v), ``q_out = q ⊕ θ``,
    ``v_out = v + h/6 (acc1 + 2 acc2 + 2 acc3 + acc4)`` (``h`` [s]; the stages' joint
    accelerations, ``acc4`` the last ABA output)."""
    sc = work[ROW_SCALARS]
    root_dim, nv = int(sc[1]), int(sc[2])
    v, theta = work[ROW_V], work[ROW_THETA]
    k2, k3, k4 = work[ROW_K], work[ROW_K + 1], work[ROW_K + 2]
    acc1, acc2, acc3 = work[ROW_A], work[ROW_A + 1], work[ROW_A + 2]
    w = h / 6.0
    for i in range(nv):
        theta[i] = w * (v[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
        v_out[i] = v[i] + w * (acc1[i] + 2.0 * acc2[i] + 2.0 * acc3[i] + acc4[i])
    integrate_config(work[ROW_Q], theta[:nv], root_dim, q_out)


@kernel
def euler_final(work, a, h, q_out, v_out):
    """A semi-implicit Euler step (``Plant``'s ``semi_implicit_euler``) from a step started by
    :func:`rkmk4_begin` and its one ABA output ``a`` (at the step's start, with the first
    stage's torque): ``v_out = v + h a``, ``q_out = q ⊕ h v_out`` (``h`` [s])."""
    sc = work[ROW_SCALARS]
    root_dim, nv = int(sc[1]), int(sc[2])
    v, theta = work[ROW_V], work[ROW_THETA]
    for i in range(nv):
        v_out[i] = v[i] + h * a[i]
        theta[i] = h * v_out[i]
    integrate_config(work[ROW_Q], theta[:nv], root_dim, q_out)


_PURE = ACTIVE == "pure"


class FastRKMK4:
    """RKMK4 steps of one ``Plant`` (``rkmk4``) with kernels around ``pin.aba``: the plant's
    own model and data (its true load), rotor parameters, ``rotor_gyroscopic`` setting and
    aerodynamic coefficients. Holds the work array; not reentrant (one per thread).

    Raises :class:`quadmanip.errors.IntegrationError` for a plant with another integrator.
    """

    INTEGRATOR = "rkmk4"

    def __init__(self, plant) -> None:
        from ..errors import IntegrationError
        from .aero import aero_coefficients

        if plant.integrator != self.INTEGRATOR:
            raise IntegrationError(
                f"{type(self).__name__} needs a plant with integrator {self.INTEGRATOR!r}; "
                f"got {plant.integrator!r}"
            )
        model = plant.model
        self.plant = plant
        self.model, self.data = model.model, model.data
        self.root_dim = int(plant._root_dim)
        self.nq, self.nv = model.layout.nq, model.layout.nv
        if self.nq != self.nv + 1:
            raise IntegrationError(f"expected nq = nv + 1; got nq={self.nq}, nv={self.nv}")
        rotors = plant.rotors
        self.rotors = rotors
        self.aero = plant.aero
        coeffs = (
            float(rotors.thrust_coefficient_N_s2),
            float(rotors.drag_coefficient_Nm_s2),
            float(rotors.arm_length_m),
            float(rotors.rotor_inertia_kgm2),
        )
        gyro_off = (*coeffs[:3], 0.0)
        aero = aero_coefficients(plant.aero, rotors.arm_length_m)
        nq = self.nq
        if _PURE:  # plain Python reads and writes lists faster than arrays
            self._coeffs = {True: list(coeffs), False: list(gyro_off)}
            self._aero = aero
            self._work = [[0.0] * nq for _ in range(WORK_ROWS)]
            self._ones = [1.0, 1.0, 1.0, 1.0]
        else:
            self._coeffs = {True: np.array(coeffs), False: np.array(gyro_off)}
            self._aero = np.array(aero)
            self._work = np.zeros((WORK_ROWS, nq))
            self._ones = np.ones(4)
            w, nv = self._work, self.nv  # views handed to pin.aba
            self._q_stage = [w[ROW_Q_STAGE + i] for i in range(3)]
            self._v_stage = [w[ROW_V_STAGE + i, :nv] for i in range(3)]
            self._tau = [w[ROW_TAU + i, :nv] for i in range(4)]

    def step(self, q: np.ndarray, v: np.ndarray, rotor_speed_rad_s: np.ndarray,
             arm_torque_Nm: np.ndarray, dt_s: float, rotor_thrust_factor: np.ndarray | None = None,
             forces=None):
        """One RKMK4 step of ``dt_s`` [s] from ``(q, v)`` with the rotor speeds [rad/s], arm
        joint torques [N·m] and per-rotor thrust factors [-] held (float64 arrays, unchecked:
        validate at the boundary). ``forces(q_s, v_s)``, if given, returns the external
        forces of each stage's state (``pin.StdVec_Force`` in the joints' LOCAL frames) or
        ``None`` when none act. Returns new arrays ``(q_next, v_next)``."""
        model, data, work = self.model, self.data, self._work
        h = float(dt_s)
        c = 0.5 * h
        coeffs = self._coeffs[bool(self.plant.rotor_gyroscopic)]
        aba = pin.aba
        if _PURE:
            arr, nv = np.array, self.nv
            rkmk4_begin(work, q.tolist(), v.tolist(), rotor_speed_rad_s.tolist(),
                        self._ones if rotor_thrust_factor is None else rotor_thrust_factor.tolist(),
                        arm_torque_Nm.tolist(), coeffs, self._aero, self.root_dim)
            a = _aba(aba, model, data, q, v, arr(work[ROW_TAU][:nv]), forces).tolist()
            for stage in (1, 2, 3):
                rkmk4_stage(work, a, stage, h if stage == 3 else c)
                a = _aba(aba, model, data, arr(work[ROW_Q_STAGE + stage - 1]),
                         arr(work[ROW_V_STAGE + stage - 1][:nv]),
                         arr(work[ROW_TAU + stage][:nv]), forces).tolist()
            q_next, v_next = [0.0] * self.nq, [0.0] * nv
            rkmk4_final(work, a, h, q_next, v_next)
            return arr(q_next), arr(v_next)
        qs, vs, tau = self._q_stage, self._v_stage, self._tau
        rkmk4_begin(work, q, v, rotor_speed_rad_s,
                    self._ones if rotor_thrust_factor is None else rotor_thrust_factor,
                    arm_torque_Nm, coeffs, self._aero, self.root_dim)
        if forces is None:
            a = aba(model, data, q, v, tau[0])
            rkmk4_stage(work, a, 1, c)
            a = aba(model, data, qs[0], vs[0], tau[1])
            rkmk4_stage(work, a, 2, c)
            a = aba(model, data, qs[1], vs[1], tau[2])
            rkmk4_stage(work, a, 3, h)
            a = aba(model, data, qs[2], vs[2], tau[3])
        else:
            a = _aba(aba, model, data, q, v, tau[0], forces)
            rkmk4_stage(work, a, 1, c)
            a = _aba(aba, model, data, qs[0], vs[0], tau[1], forces)
            rkmk4_stage(work, a, 2, c)
            a = _aba(aba, model, data, qs[1], vs[1], tau[2], forces)
            rkmk4_stage(work, a, 3, h)
            a = _aba(aba, model, data, qs[2], vs[2], tau[3], forces)
        q_next, v_next = np.empty(self.nq), np.empty(self.nv)
        rkmk4_final(work, a, h, q_next, v_next)
        return q_next, v_next


class FastSemiImplicitEuler(FastRKMK4):
    """Semi-implicit Euler steps of one ``Plant`` (``semi_implicit_euler``): the held force
    and the torque at the step's start (:func:`rkmk4_begin`), one ``pin.aba``, then
    :func:`euler_final`; what ``Plant.step`` runs for that integrator and the engine's batched
    step shares. Raises :class:`quadmanip.errors.IntegrationError` for another integrator."""

    INTEGRATOR = "semi_implicit_euler"

    def step(self, q: np.ndarray, v: np.ndarray, rotor_speed_rad_s: np.ndarray,
             arm_torque_Nm: np.ndarray, dt_s: float, rotor_thrust_factor: np.ndarray | None = None,
             forces=None):
        """One step of ``dt_s`` [s]; arguments as :meth:`FastRKMK4.step` (``forces(q, v)``:
        the external forces at the step's start, or ``None``). Returns new arrays
        ``(q_next, v_next)``."""
        model, data, work = self.model, self.data, self._work
        h = float(dt_s)
        coeffs = self._coeffs[bool(self.plant.rotor_gyroscopic)]
        factor = self._ones if rotor_thrust_factor is None else rotor_thrust_factor
        if _PURE:
            arr, nv = np.array, self.nv
            rkmk4_begin(work, q.tolist(), v.tolist(), rotor_speed_rad_s.tolist(),
                        factor if rotor_thrust_factor is None else factor.tolist(),
                        arm_torque_Nm.tolist(), coeffs, self._aero, self.root_dim)
            a = _aba(pin.aba, model, data, q, v, arr(work[ROW_TAU][:nv]), forces).tolist()
            q_next, v_next = [0.0] * self.nq, [0.0] * nv
            euler_final(work, a, h, q_next, v_next)
            return arr(q_next), arr(v_next)
        rkmk4_begin(work, q, v, rotor_speed_rad_s, factor, arm_torque_Nm, coeffs, self._aero,
                    self.root_dim)
        a = _aba(pin.aba, model, data, q, v, self._tau[0], forces)
        q_next, v_next = np.empty(self.nq), np.empty(self.nv)
        euler_final(work, a, h, q_next, v_next)
        return q_next, v_next


def _aba(aba, model, data, q, v, tau, forces):
    """``pin.aba`` of one stage, with the external forces ``forces(q, v)`` when they act."""
    fext = None if forces is None else forces(q, v)
    if fext is None:
        return aba(model, data, q, v, tau)
    return aba(model, data, q, v, tau, fext)
