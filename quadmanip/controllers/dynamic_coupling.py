"""The arm's reaction wrench on the base from its joint velocities and planned accelerations.

For a base held still (no velocity, no acceleration, no gravity) Pinocchio's RNEA with the arm
joint rates θ̇ and accelerations θ̈ returns, in the free-flyer rows, the wrench
``(F, τ)`` about O in the base frame that the BASE must exert for the arm to move that way: the
rate of the arm's linear and angular momentum relative to the base. The arm exerts the
opposite on the base. :class:`ArmReaction` gives it at any load estimate (RNEA is linear in
the inertial parameters, hence affine in the load mass: two frozen model copies, load 0 and
1 kg). The static part (the arm's apparent weight, ``Γarm = −(u/mT) S × e3``, README,
difference 3) is not included: the controller adds it as the paper does.

:func:`dynamic_coupling_controller` feeds both forward in the
:class:`~quadmanip.controllers.composed.ComposedController`: the force as an acceleration of
the thrust vector (``r + R F / m̂T``, the base is to stay still while the arm's centre of mass
moves), the torque in the Γ̂arm slot of eq. (20) (inside σ_M2: the same torque bounds).
"""

from __future__ import annotations

import threading

import numpy as np
import pinocchio as pin

from ..model import QuadManipModel

__all__ = ["ArmReaction"]


class _Buffers(threading.local):
    def __init__(self, models: tuple[pin.Model, pin.Model]) -> None:
        self.data = tuple(m.createData() for m in models)


class ArmReaction:
    """Reaction wrench of the arm's motion on a still base, at any load estimate.

    Args:
        model: The vehicle (copied twice, load 0 and 1 kg, gravity off; never changed).
    """

    def __init__(self, model: QuadManipModel) -> None:
        copies = []
        for load in (0.0, 1.0):
            m = model.copy()
            m.set_load_mass(load)
            m.gravity_m_s2 = 0.0
            copies.append(m.model)
        self._models = (copies[0], copies[1])
        self._buffers = _Buffers(self._models)
        self.layout = model.layout
        self._nv = model.layout.nv
        self._nb = model.layout.arm_v.start  # base rows (6 on a free flyer, 3 on a pivot)

    def _rnea(self, which: int, q, v, a) -> np.ndarray:
        return pin.rnea(self._models[which], self._buffers.data[which], q, v, a)[: self._nb]

    def reaction(
        self,
        q: np.ndarray,
        arm_rates_rad_s: np.ndarray,
        arm_accel_rad_s2: np.ndarray,
        load_mass_kg: float,
    ) -> tuple[np.ndarray, np.ndarray]:
        """``(force_body_N, torque_body_Nm)``: the wrench about O, base frame, the base must
        exert to move the arm at the given rates and accelerations while it stays still (the
        arm exerts the opposite); on a pivot plant the force is zero (not computed)."""
        v = np.zeros(self._nv)
        a = np.zeros(self._nv)
        v[self.layout.arm_v] = arm_rates_rad_s
        a[self.layout.arm_v] = arm_accel_rad_s2
        w0 = self._rnea(0, q, v, a)
        w = w0 if load_mass_kg == 0.0 else w0 + load_mass_kg * (self._rnea(1, q, v, a) - w0)
        if self._nb == 6:
            return w[:3].copy(), w[3:6].copy()
        return np.zeros(3), w[:3].copy()
