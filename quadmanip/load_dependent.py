"""What a controller needs to know of the vehicle, as pure functions of ``(q, m̂_l)``.

A controller never knows the true load: it evaluates the first moment S, the arm's gravity
torques and inertia at its ESTIMATE m̂_l. :class:`LoadDependentModel` gives every quantity for
any estimate without changing a model that anyone else uses: the plant's model alone holds the
true load.

* The single-vehicle path evaluates each quantity with one Pinocchio call on a frozen copy of
  the vehicle carrying exactly that load (built once per estimate value, kept in a small
  cache, never changed afterwards).
* All three quantities are affine in the load mass (the load is a sphere of fixed radius at
  the tip, so its spatial inertia is proportional to its mass):
  ``X(q, m) = X(q, 0) + m (X(q, 1 kg) − X(q, 0))``; the two frozen models at 0 and 1 kg
  (``LoadDependentModel._affine``) give that form to the engine's batched step.

Pinocchio's work buffers (``pin.Data``) are per thread, so the functions are reentrant.
"""

from __future__ import annotations

import threading

import numpy as np
import pinocchio as pin

from .errors import ParameterError
from .model import GAMMA_ARM_FORMS, QuadManipModel

__all__ = ["LoadDependentModel", "gamma_arm"]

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

    The formulas are the kernels :func:`quadmanip.kernels.control.gamma_arm_free_flight` and
    :func:`~quadmanip.kernels.control.gamma_arm_pivot`.
    """
    from .kernels.control import gamma_arm_free_flight, gamma_arm_pivot

    s = tuple(float(x) for x in first_moment_kg_m)
    if form == "free_flight":
        if thrust_N is None:
            raise ParameterError("the free-flight form of Γarm needs thrust_N (u [N])")
        return np.array(gamma_arm_free_flight(s, float(thrust_N), float(total_mass_kg)))
    if form == "pivot":
        if quat_wxyz is None:
            raise ParameterError("the pivot form of Γarm needs quat_wxyz (base attitude)")
        return np.array(gamma_arm_pivot(s, tuple(float(x) for x in quat_wxyz),
                                        float(gravity_m_s2)))
    raise ParameterError(f"Γarm form must be one of {GAMMA_ARM_FORMS}; got {form!r}")



_LOWER = np.tril_indices(3, -1)


_CACHE_SIZE = 8
"""Frozen models kept per LoadDependentModel (one per load estimate value)."""


class _ModelAtLoad:
    """A frozen copy of the vehicle at one load, with per-thread Pinocchio data."""

    def __init__(self, model: QuadManipModel, load_mass_kg: float) -> None:
        copy = model.copy()
        copy.set_load_mass(load_mass_kg)
        self.model = copy.model
        self.total_mass_kg = copy.total_mass_kg
        self.arm_mass_kg = copy.arm_mass_kg
        self._local = threading.local()

    @property
    def data(self) -> pin.Data:
        data = getattr(self._local, "data", None)
        if data is None:
            data = self._local.data = self.model.createData()
        return data


class LoadDependentModel:
    """Load-dependent quantities of ``model``'s vehicle at any load estimate.

    Args:
        model: The vehicle (copied; its own load is ignored and it is never changed).

    Attributes:
        mass_without_load_kg: m0 [kg], body and arm.
        gravity_m_s2: g [m/s²].
        layout: The state layout.
    """

    def __init__(self, model: QuadManipModel) -> None:
        self._source = model.copy()
        self._lock = threading.Lock()
        self._cache: dict[float, _ModelAtLoad] = {}
        empty, unit = self.at(0.0), _ModelAtLoad(self._source, 1.0)
        self._affine = (empty, unit)
        self.layout = model.layout
        self.mass_without_load_kg = empty.total_mass_kg
        self.gravity_m_s2 = model.gravity_m_s2
        self._arm_root = model.layout.arm_joint_ids[0]
        self._q_neutral = pin.neutral(empty.model)
        self._arm_q = model.layout.arm_q
        self._arm_v = model.layout.arm_v

    def at(self, load_mass_kg: float) -> _ModelAtLoad:
        """The frozen vehicle model carrying ``load_mass_kg`` [kg] (cached)."""
        frozen = self._cache.get(load_mass_kg)
        if frozen is None:
            with self._lock:
                frozen = self._cache.get(load_mass_kg)
                if frozen is None:
                    frozen = _ModelAtLoad(self._source, float(load_mass_kg))
                    if len(self._cache) >= _CACHE_SIZE:
                        self._cache.pop(next(iter(self._cache)))
                    self._cache[load_mass_kg] = frozen
        return frozen

    def total_mass_kg(self, load_mass_kg: float) -> float:
        """m̂T = m0 + m̂_l [kg]."""
        return self.at(load_mass_kg).total_mass_kg

    def arm_mass_kg(self, load_mass_kg: float) -> float:
        """Arm + load mass [kg]."""
        return self.at(load_mass_kg).arm_mass_kg

    # ------------------------------------------------------- one vehicle: exact, one call each
    def _first_moment(self, frozen: _ModelAtLoad, arm_angles_rad: np.ndarray) -> np.ndarray:
        q = self._q_neutral.copy()
        q[self._arm_q] = arm_angles_rad
        data = frozen.data
        pin.centerOfMass(frozen.model, data, q)
        j = self._arm_root
        return data.mass[j] * data.liMi[j].act(data.com[j])

    def first_moment(self, arm_angles_rad: np.ndarray, load_mass_kg: float) -> np.ndarray:
        """``S = m_a ζc`` [kg·m] of arm + load (mass ``load_mass_kg``) about O, base frame
        (eq. 10; the base pose does not matter)."""
        return self._first_moment(self.at(load_mass_kg), arm_angles_rad)

    def arm_gravity_torque(self, q: np.ndarray, load_mass_kg: float) -> np.ndarray:
        """Arm joint torques [N·m] that hold the arm against gravity at ``q`` (base at rest)."""
        frozen = self.at(load_mass_kg)
        return pin.computeGeneralizedGravity(frozen.model, frozen.data, q)[self._arm_v]

    def effective_arm_inertia(self, q: np.ndarray, load_mass_kg: float) -> np.ndarray:
        """``M_eff = ((M⁻¹)_aa)⁻¹`` (3, 3) [kg·m²]: the inertia the arm joints feel on the
        free-flying base at ``q`` (torque per joint acceleration when the base is free)."""
        frozen = self.at(load_mass_kg)
        minv = pin.computeMinverse(frozen.model, frozen.data, q)[self._arm_v, self._arm_v]
        minv[_LOWER] = minv.T[_LOWER]  # Pinocchio fills the upper triangle
        return np.linalg.inv(minv)

    def mass_matrix(self, q: np.ndarray, load_mass_kg: float) -> np.ndarray:
        """Joint-space inertia matrix M(q) (nv, nv) [SI] with the given load (CRBA)."""
        frozen = self.at(load_mass_kg)
        m = pin.crba(frozen.model, frozen.data, q)
        return np.triu(m) + np.triu(m, 1).T
