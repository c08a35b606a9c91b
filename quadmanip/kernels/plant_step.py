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
    "integrate_config",
    "rkmk4_stage",
    "rkmk4_final",
    "rkmk4_step_fast",
]


@kernel
def held_force(speed_rad_s, thrust_factor, arm_torque_Nm, b, k, d, root_dim, tau_out):
    """Write into ``tau_out`` (size nv) the generalized force held over a step: rotor thrust
    (free flyer only) and drag torques of ``speed² · thrust_factor`` on the base (body frame),
    the arm joint torques [N·m] after the root, zeros elsewhere."""
    s, f = speed_rad_s, thrust_factor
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
                q_out, v_out, k_out, tau_out):
    """One RKMK4 stage from the previous stage's ``(k, a)`` and the coefficient ``c`` [s]
    (``h/2`` or ``h``): ``θ = c k_prev``, ``v_out = v + c a_prev``, ``q_out = q ⊕ θ``,
    ``k_out = dexp⁻¹(θ) v_out`` (identity on the revolute joints) and ``tau_out`` (the held
    force plus the gyroscopic torque at ``v_out``)."""
    nv = len(v)
    for i in range(nv):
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
def rkmk4_final(q, v, k1, k2, k3, k4, a1, a2, a3, a4, h, root_dim, q_out, v_out, theta_out):
    """``theta_out = h/6 (k1 + 2 k2 + 2 k3 + k4)``, ``q_out = q ⊕ theta_out``,
    ``v_out = v + h/6 (a1 + 2 a2 + 2 a3 + a4)`` (``h`` [s])."""
    w = h / 6.0
    for i in range(len(v)):
        theta_out[i] = w * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
        v_out[i] = v[i] + w * (a1[i] + 2.0 * a2[i] + 2.0 * a3[i] + a4[i])
    integrate_config(q, theta_out, root_dim, q_out)


_PURE = ACTIVE == "pure"


class _Context:
    """Per-plant constants and work buffers of :func:`rkmk4_step_fast`."""

    def __init__(self, plant) -> None:
        model = plant.model
        self.model, self.data = model.model, model.data
        self.root_dim = int(plant._root_dim)
        self.nv = model.layout.nv
        rotors = plant.rotors
        self.jr = float(rotors.rotor_inertia_kgm2)
        nq, nv = model.layout.nq, model.layout.nv
        if _PURE:  # Python lists are read and written faster than arrays by plain Python
            def vec(n: int):
                return [0.0] * n
        else:
            vec = np.empty
        self.tau_held = vec(nv)
        self.tau = [vec(nv) for _ in range(4)]
        self.q_stage = [vec(nq) for _ in range(3)]
        self.v_stage = [vec(nv) for _ in range(3)]
        self.k = [vec(nv) for _ in range(3)]
        self.theta = vec(nv)
        self.ones = (1.0, 1.0, 1.0, 1.0)
        self.b_k_d = (
            float(rotors.thrust_coefficient_N_s2),
            float(rotors.drag_coefficient_Nm_s2),
            float(rotors.arm_length_m),
        )


_CONTEXTS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def _context(plant) -> _Context:
    ctx = _CONTEXTS.get(plant)
    if ctx is None:
        ctx = _CONTEXTS[plant] = _Context(plant)
    return ctx


def rkmk4_step_fast(plant, q: np.ndarray, v: np.ndarray, inp, dt_s: float, check: bool = True):
    """``plant.step(q, v, inp, dt_s)`` for a ``rkmk4`` plant, with kernels around ``pin.aba``.

    Same inputs and outputs as :meth:`quadmanip.plant.Plant.step`: rotor speeds, arm torques,
    rotor thrust factors and the gyroscopic torque are handled here; steps with external
    forces, and plants with another integrator, are handed to ``plant.step``.
    ``check=False`` skips the argument checks of ``Plant.step`` (hot loops that validated
    their inputs once). Returns new arrays ``(q_next, v_next)``.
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
    b, kd, d = ctx.b_k_d
    h = float(dt_s)
    speed = inp.rotor_speed_rad_s
    factor = ctx.ones if inp.rotor_thrust_factor is None else inp.rotor_thrust_factor
    momentum = ctx.jr * float(-speed[0] + speed[1] - speed[2] + speed[3]) if (
        plant.rotor_gyroscopic
    ) else 0.0
    tau_held, tau, qs, vs, ks = ctx.tau_held, ctx.tau, ctx.q_stage, ctx.v_stage, ctx.k
    aba = pin.aba
    if _PURE:
        qi, vi = q.tolist(), v.tolist()
        held_force(speed.tolist(), factor if factor is ctx.ones else factor.tolist(),
                   inp.arm_torque_Nm.tolist(), b, kd, d, rd, tau_held)
        stage_torque(vi, tau_held, momentum, rd, tau[0])
        a1 = aba(model, data, q, v, np.array(tau[0])).tolist()
        rkmk4_stage(qi, vi, vi, a1, 0.5 * h, tau_held, momentum, rd, qs[0], vs[0], ks[0], tau[1])
        a2 = aba(model, data, np.array(qs[0]), np.array(vs[0]), np.array(tau[1])).tolist()
        rkmk4_stage(qi, vi, ks[0], a2, 0.5 * h, tau_held, momentum, rd, qs[1], vs[1], ks[1],
                    tau[2])
        a3 = aba(model, data, np.array(qs[1]), np.array(vs[1]), np.array(tau[2])).tolist()
        rkmk4_stage(qi, vi, ks[1], a3, h, tau_held, momentum, rd, qs[2], vs[2], ks[2], tau[3])
        a4 = aba(model, data, np.array(qs[2]), np.array(vs[2]), np.array(tau[3])).tolist()
        q_next, v_next = [0.0] * len(qi), [0.0] * len(vi)
        rkmk4_final(qi, vi, vi, ks[0], ks[1], ks[2], a1, a2, a3, a4, h, rd, q_next, v_next,
                    ctx.theta)
        return np.array(q_next), np.array(v_next)
    arm = inp.arm_torque_Nm
    held_force(speed, factor, arm, b, kd, d, rd, tau_held)
    stage_torque(v, tau_held, momentum, rd, tau[0])
    a1 = aba(model, data, q, v, tau[0]).copy()
    rkmk4_stage(q, v, v, a1, 0.5 * h, tau_held, momentum, rd, qs[0], vs[0], ks[0], tau[1])
    a2 = aba(model, data, qs[0], vs[0], tau[1]).copy()
    rkmk4_stage(q, v, ks[0], a2, 0.5 * h, tau_held, momentum, rd, qs[1], vs[1], ks[1], tau[2])
    a3 = aba(model, data, qs[1], vs[1], tau[2]).copy()
    rkmk4_stage(q, v, ks[1], a3, h, tau_held, momentum, rd, qs[2], vs[2], ks[2], tau[3])
    a4 = aba(model, data, qs[2], vs[2], tau[3])
    q_next, v_next = np.empty(len(q)), np.empty(len(v))
    rkmk4_final(q, v, v, ks[0], ks[1], ks[2], a1, a2, a3, a4, h, rd, q_next, v_next, ctx.theta)
    return q_next, v_next
