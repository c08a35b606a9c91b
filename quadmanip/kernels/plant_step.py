"""RKMK4 plant step with kernels for everything but Pinocchio's ABA (``Plant.step``, ``rkmk4``).

``pin.aba`` has to be called from Python between the stages, so one RKMK4 step is a Python
driver, :func:`rkmk4_step_fast`, that calls ABA four times and the kernels below for all the
rest (held force, stage configurations on the Lie group, ``dexp⁻¹`` of the stage velocities,
gyroscopic torque at each stage's rate, the final combination):

* :func:`held_force`: the part of ``tau`` constant over a step (thrust, drag, arm torques);
* :func:`stage_torque`: ``tau`` of a stage, with the rotors' gyroscopic torque (eq. 14);
* :func:`rkmk4_stage`: ``θ = c k``, ``v_s = v + c a``, ``q_s = q ⊕ θ``, ``k_s = dexp⁻¹(θ) v_s``
  and ``tau_s``;
* :func:`rkmk4_final`: ``q⁺ = q ⊕ h/6 (k1 + 2 k2 + 2 k3 + k4)``, ``v⁺ = v + h/6 (a1 + ...)``;
* :func:`integrate_config`: ``q ⊕ θ`` of the whole configuration (root + revolute joints).

The root joint comes first in ``q`` and ``v`` (``Plant`` checks it): ``root_dim`` is 6 for a
free flyer (``q = (p, quat_xyzw, arm)``, ``v = (v_lin, w, arm rates)``, body frame) and 3 for
the pivot (``q = (quat_xyzw, arm)``, ``v = (w, arm rates)``). The Lie-group parts are exact
(:mod:`quadmanip.kernels.lie`); ``Plant.step`` uses ``pin.Jlog6``, which loses up to ~1e-8 in
``dexp⁻¹`` for stage rotation angles between ~1.2e-4 and 3e-3 rad, so the two steps agree to
about 1e-11 there and to round-off elsewhere.

External forces and the ``semi_implicit_euler`` integrator stay on the slow path:
:func:`rkmk4_step_fast` hands such steps to ``Plant.step`` (same answer, no speed-up).
"""

from __future__ import annotations

import weakref

import numpy as np
import pinocchio as pin

from . import ACTIVE, kernel
from .lie import _compose, _dexp_inv_se3_given, dexp_inv_so3, exp6, integrate_so3
from .rotors import mixer_wrench

__all__ = [
    "held_force",
    "stage_torque",
    "rkmk4_begin",
    "integrate_config",
    "rkmk4_stage",
    "rkmk4_final",
    "rkmk4_step_fast",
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
def stage_torque(v, tau_held, momentum_z_kgm2_s, root_dim, tau_out):
    """``tau_out = tau_held + ΓG(w)`` with the gyroscopic torque ``−w × (h e3)`` of the rotors'
    momentum ``h`` [kg·m²/s] at the rate ``w`` [rad/s] of ``v`` (eq. 14; none when h = 0)."""
    for i in range(len(tau_out)):
        tau_out[i] = tau_held[i]
    if momentum_z_kgm2_s != 0.0:
        ang0 = 3 if root_dim == 6 else 0
        h = momentum_z_kgm2_s
        tau_out[ang0] = tau_held[ang0] + -v[ang0 + 1] * h
        tau_out[ang0 + 1] = tau_held[ang0 + 1] + v[ang0] * h
        tau_out[ang0 + 2] = tau_held[ang0 + 2] + 0.0


@kernel
def rkmk4_begin(v, speed_rad_s, thrust_factor, arm_torque_Nm, rotor_coeffs, root_dim, tau_held,
                tau_out):
    """:func:`held_force` into ``tau_held``, then the first stage's ``tau_out``
    (:func:`stage_torque` at ``v``); returns the rotors' momentum [kg·m²/s]."""
    h = held_force(speed_rad_s, thrust_factor, arm_torque_Nm, rotor_coeffs, root_dim, tau_held)
    stage_torque(v, tau_held, h, root_dim, tau_out)
    return h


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


@kernel
def rkmk4_stage(q, v, k_prev, a_prev, c, tau_held, momentum_z_kgm2_s, root_dim,
                q_out, v_out, k_out, tau_out, a_store):
    """One RKMK4 stage from the previous stage's ``(k, a)`` and the coefficient ``c`` [s]
    (``h/2`` or ``h``): ``θ = c k_prev``, ``v_out = v + c a_prev``, ``q_out = q ⊕ θ``,
    ``k_out = dexp⁻¹(θ) v_out`` (identity on the revolute joints) and ``tau_out`` (the held
    force plus the gyroscopic torque at ``v_out``); ``a_prev`` is copied to ``a_store`` (ABA's
    output buffer is overwritten by the next call)."""
    nv = len(v)
    for i in range(nv):
        a_store[i] = a_prev[i]
        v_out[i] = v[i] + c * a_prev[i]
    if root_dim == 6:
        th = (c * k_prev[0], c * k_prev[1], c * k_prev[2], c * k_prev[3], c * k_prev[4],
              c * k_prev[5])
        e = exp6(th)
        r = _compose(q, e, True)
        for i in range(7):
            q_out[i] = r[i]
        kk = _dexp_inv_se3_given(th, v_out, e[0], e[1], e[2])
        for i in range(6):
            k_out[i] = kk[i]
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
    stage_torque(v_out, tau_held, momentum_z_kgm2_s, root_dim, tau_out)


@kernel
def rkmk4_final(q, v, k2, k3, k4, a1, a2, a3, a4, h, root_dim, q_out, v_out, theta_out):
    """``theta_out = h/6 (k1 + 2 k2 + 2 k3 + k4)`` with ``k1 = v``, ``q_out = q ⊕ theta_out``,
    ``v_out = v + h/6 (a1 + 2 a2 + 2 a3 + a4)`` (``h`` [s])."""
    w = h / 6.0
    for i in range(len(v)):
        theta_out[i] = w * (v[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
        v_out[i] = v[i] + w * (a1[i] + 2.0 * a2[i] + 2.0 * a3[i] + a4[i])
    integrate_config(q, theta_out, root_dim, q_out)


_PURE = ACTIVE == "pure"


class _Context:
    """Per-plant constants and work buffers of :func:`rkmk4_step_fast`."""

    def __init__(self, plant) -> None:
        model = plant.model
        self.model, self.data = model.model, model.data
        self.root_dim = int(plant._root_dim)
        self.nq, self.nv = model.layout.nq, model.layout.nv
        rotors = plant.rotors
        self.rotors = rotors
        coeffs = (
            float(rotors.thrust_coefficient_N_s2),
            float(rotors.drag_coefficient_Nm_s2),
            float(rotors.arm_length_m),
            float(rotors.rotor_inertia_kgm2),
        )
        self.coeffs = {True: coeffs, False: (*coeffs[:3], 0.0)}  # gyroscopic on / off
        nq, nv = self.nq, self.nv
        if _PURE:  # plain Python reads and writes lists faster than arrays
            self.coeffs = {key: list(c) for key, c in self.coeffs.items()}

            def vec(n: int):
                return [0.0] * n

            self.ones = [1.0, 1.0, 1.0, 1.0]
        else:
            self.coeffs = {key: np.array(c) for key, c in self.coeffs.items()}
            vec = np.zeros
            self.ones = np.ones(4)
        self.tau_held = vec(nv)
        self.tau = [vec(nv) for _ in range(4)]
        self.q_stage = [vec(nq) for _ in range(3)]
        self.v_stage = [vec(nv) for _ in range(3)]
        self.k = [vec(nv) for _ in range(3)]
        self.a = [vec(nv) for _ in range(3)]
        self.theta = vec(nv)


_CONTEXTS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def _context(plant) -> _Context:
    ctx = _CONTEXTS.get(plant)
    if ctx is None or ctx.rotors is not plant.rotors:
        ctx = _CONTEXTS[plant] = _Context(plant)
    return ctx


def rkmk4_step_fast(plant, q: np.ndarray, v: np.ndarray, inp, dt_s: float, check: bool = True):
    """``plant.step(q, v, inp, dt_s)`` for a ``rkmk4`` plant, with kernels around ``pin.aba``.

    Same inputs and outputs as :meth:`quadmanip.plant.Plant.step`: rotor speeds, arm torques,
    rotor thrust factors and the gyroscopic torque are handled here; steps with external
    forces, and plants with another integrator, are handed to ``plant.step``.
    ``check=False`` skips the argument checks of ``Plant.step`` (hot loops that validated
    their inputs once; the arrays must then be float64). Returns new arrays
    ``(q_next, v_next)``.
    """
    if inp.external_forces or plant.integrator != "rkmk4":
        return plant.step(q, v, inp, dt_s)
    if check:
        from ..errors import IntegrationError
        from ..plant import MAX_STEP_S

        if not (0.0 < dt_s <= MAX_STEP_S):
            raise IntegrationError(f"time step must be in (0, {MAX_STEP_S}] s; got {dt_s!r}")
        plant.check_arguments(q, v, inp)
    ctx = _context(plant)
    model, data, rd = ctx.model, ctx.data, ctx.root_dim
    h = float(dt_s)
    c = 0.5 * h
    factor = inp.rotor_thrust_factor
    coeffs = ctx.coeffs[bool(plant.rotor_gyroscopic)]
    tau_held, tau, qs, vs, ks, acc = ctx.tau_held, ctx.tau, ctx.q_stage, ctx.v_stage, ctx.k, ctx.a
    aba = pin.aba
    if _PURE:
        arr = np.array
        qi, vi = q.tolist(), v.tolist()
        mom = rkmk4_begin(vi, inp.rotor_speed_rad_s.tolist(),
                          ctx.ones if factor is None else factor.tolist(),
                          inp.arm_torque_Nm.tolist(), coeffs, rd, tau_held, tau[0])
        a = aba(model, data, q, v, arr(tau[0])).tolist()
        rkmk4_stage(qi, vi, vi, a, c, tau_held, mom, rd, qs[0], vs[0], ks[0], tau[1], acc[0])
        a = aba(model, data, arr(qs[0]), arr(vs[0]), arr(tau[1])).tolist()
        rkmk4_stage(qi, vi, ks[0], a, c, tau_held, mom, rd, qs[1], vs[1], ks[1], tau[2], acc[1])
        a = aba(model, data, arr(qs[1]), arr(vs[1]), arr(tau[2])).tolist()
        rkmk4_stage(qi, vi, ks[1], a, h, tau_held, mom, rd, qs[2], vs[2], ks[2], tau[3], acc[2])
        a = aba(model, data, arr(qs[2]), arr(vs[2]), arr(tau[3])).tolist()
        q_next, v_next = [0.0] * ctx.nq, [0.0] * ctx.nv
        rkmk4_final(qi, vi, ks[0], ks[1], ks[2], acc[0], acc[1], acc[2], a, h, rd, q_next, v_next,
                    ctx.theta)
        return arr(q_next), arr(v_next)
    mom = rkmk4_begin(v, inp.rotor_speed_rad_s, ctx.ones if factor is None else factor,
                      inp.arm_torque_Nm, coeffs, rd, tau_held, tau[0])
    a = aba(model, data, q, v, tau[0])
    rkmk4_stage(q, v, v, a, c, tau_held, mom, rd, qs[0], vs[0], ks[0], tau[1], acc[0])
    a = aba(model, data, qs[0], vs[0], tau[1])
    rkmk4_stage(q, v, ks[0], a, c, tau_held, mom, rd, qs[1], vs[1], ks[1], tau[2], acc[1])
    a = aba(model, data, qs[1], vs[1], tau[2])
    rkmk4_stage(q, v, ks[1], a, h, tau_held, mom, rd, qs[2], vs[2], ks[2], tau[3], acc[2])
    a = aba(model, data, qs[2], vs[2], tau[3])
    q_next, v_next = np.empty(ctx.nq), np.empty(ctx.nv)
    rkmk4_final(q, v, ks[0], ks[1], ks[2], acc[0], acc[1], acc[2], a, h, rd, q_next, v_next,
                ctx.theta)
    return q_next, v_next
