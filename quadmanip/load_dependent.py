"""What a controller needs to know of the vehicle, as pure functions of ``(q, m̂_l)``.

A controller never knows the true load: it evaluates the first moment S, the arm's gravity
torques and inertia at its ESTIMATE m̂_l. All three are affine in the load mass (the load is a
sphere of fixed radius at the tip, so its spatial inertia is proportional to its mass):
``X(q, m) = X(q, 0) + m (X(q, 1 kg) − X(q, 0))``. :class:`LoadDependentModel` holds two frozen
copies of the vehicle model (load 0 and 1 kg), never changed after construction, and gives
every quantity for any estimate without mutating a model: the plant's model alone holds the
true load. Pinocchio's work buffers (``pin.Data``) are per thread, so the functions are
reentrant; the affine form evaluates for many vehicles (many estimates) at once.
"""

from __future__ import annotations

import threading

import numpy as np
import pinocchio as pin

from . import quaternion as quat
from .errors import ParameterError
from .model import GAMMA_ARM_FORMS, QuadManipModel

__all__ = ["LoadDependentModel", "gamma_arm"]

_E3 = np.array([0.0, 0.0, 1.0])


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.array(
        [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
    )


def gamma_arm(
    first_moment_kg_m: np.ndarray,
    total_mass_kg: float,
    gravity_m_s2: float,
    thrust_N: float | None = None,
    quat_wxyz: np.ndarray | None = None,
    form: str = "free_flight",
) -> np.ndarray:
    """Torque of arm + load on the base about O, base frame [N·m] (README, difference 3),
    from the first moment S [kg·m] and the total mass mT [kg] assumed.

    * ``free_flight``: ``Γarm = -(u / mT) S × e3``; needs ``thrust_N`` = u [N];
    * ``pivot``: ``Γarm = -g S × (Rᵀ e3)``; needs ``quat_wxyz``; right only for a base turning
      on a fixed pivot at O.
    """
    s = first_moment_kg_m
    if form == "free_flight":
        if thrust_N is None:
            raise ParameterError("the free-flight form of Γarm needs thrust_N (u [N])")
        return -(float(thrust_N) / total_mass_kg) * _cross(s, _E3)
    if form == "pivot":
        if quat_wxyz is None:
            raise ParameterError("the pivot form of Γarm needs quat_wxyz (base attitude)")
        down_body = quat.rotation_matrix(quat_wxyz).T @ _E3
        return -gravity_m_s2 * _cross(s, down_body)
    raise ParameterError(f"Γarm form must be one of {GAMMA_ARM_FORMS}; got {form!r}")

_LOWER = np.tril_indices(3, -1)


class _Buffers(threading.local):
    def __init__(self, models: tuple[pin.Model, pin.Model]) -> None:
        self.data = tuple(m.createData() for m in models)


class LoadDependentModel:
    """Load-dependent quantities of ``model``'s vehicle at any load estimate.

    Args:
        model: The vehicle (its own load is ignored; it is copied, never changed).

    Attributes:
        mass_without_load_kg: m0 [kg], body and arm.
        arm_mass_without_load_kg: Arm mass without load [kg].
        gravity_m_s2: g [m/s²].
        layout: The state layout.
    """

    def __init__(self, model: QuadManipModel) -> None:
        empty, unit = model.copy(), model.copy()
        empty.set_load_mass(0.0)
        unit.set_load_mass(1.0)
        self._models = (empty.model, unit.model)
        self._buffers = _Buffers(self._models)
        self.layout = model.layout
        self.mass_without_load_kg = empty.total_mass_kg
        self.arm_mass_without_load_kg = empty.arm_mass_kg
        self.gravity_m_s2 = empty.gravity_m_s2
        self._arm_root = model.layout.arm_joint_ids[0]
        self._q_neutral = pin.neutral(empty.model)
        self.urdf_xml = model.urdf_xml
        self.params = model.params

    def total_mass_kg(self, load_mass_kg: float) -> float:
        """m̂T = m0 + m̂_l [kg]."""
        return self.mass_without_load_kg + load_mass_kg

    def arm_mass_kg(self, load_mass_kg: float) -> float:
        """Arm + load mass [kg]."""
        return self.arm_mass_without_load_kg + load_mass_kg

    def _first_moment(self, which: int, q: np.ndarray) -> np.ndarray:
        model, data = self._models[which], self._buffers.data[which]
        pin.centerOfMass(model, data, q)
        j = self._arm_root
        return data.mass[j] * data.liMi[j].act(data.com[j])

    def first_moment(self, arm_angles_rad: np.ndarray, load_mass_kg: float) -> np.ndarray:
        """``S = m_a ζc`` [kg·m] of arm + load (mass ``load_mass_kg``) about O, base frame
        (eq. 10; the base pose does not matter)."""
        q = self._q_neutral.copy()
        q[self.layout.arm_q] = arm_angles_rad
        s0 = self._first_moment(0, q)
        if load_mass_kg == 0.0:
            return s0
        return s0 + load_mass_kg * (self._first_moment(1, q) - s0)

    def arm_gravity_torque(self, q: np.ndarray, load_mass_kg: float) -> np.ndarray:
        """Arm joint torques [N·m] that hold the arm against gravity at ``q`` (base at rest)."""
        sl = self.layout.arm_v
        g0 = pin.computeGeneralizedGravity(self._models[0], self._buffers.data[0], q)[sl]
        if load_mass_kg == 0.0:
            return g0.copy()
        g1 = pin.computeGeneralizedGravity(self._models[1], self._buffers.data[1], q)[sl]
        return g0 + load_mass_kg * (g1 - g0)

    def mass_matrix(self, q: np.ndarray, load_mass_kg: float) -> np.ndarray:
        """Joint-space inertia matrix M(q) (nv, nv) [SI] with the given load."""
        m0 = pin.crba(self._models[0], self._buffers.data[0], q)
        m0 = np.triu(m0) + np.triu(m0, 1).T
        if load_mass_kg == 0.0:
            return m0
        m1 = pin.crba(self._models[1], self._buffers.data[1], q)
        m1 = np.triu(m1) + np.triu(m1, 1).T
        return m0 + load_mass_kg * (m1 - m0)

    def effective_arm_inertia(self, q: np.ndarray, load_mass_kg: float) -> np.ndarray:
        """``M_eff = ((M⁻¹)_aa)⁻¹`` (3, 3) [kg·m²]: the inertia the arm joints feel on the
        free-flying base (Schur complement of the base block)."""
        m = self.mass_matrix(q, load_mass_kg)
        a = self.layout.arm_v
        b = slice(0, a.start)
        m_aa, m_ab, m_bb = m[a, a], m[a, b], m[b, b]
        return m_aa - m_ab @ np.linalg.solve(m_bb, m_ab.T)
