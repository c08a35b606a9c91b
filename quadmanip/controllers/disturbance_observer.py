"""A torque-bias observer on the base's angular momentum (a disturbance observer).

Model: ``J ẇ + w × J w = Γ + Γ̂arm + d`` with J the vehicle's rotational inertia about O
(arm locked, body frame, from Pinocchio's mass matrix at the build configuration), Γ the
commanded torque, Γ̂arm what the controller already feeds forward, and d everything else
(a rotor that lost thrust, a load dropped or grasped that the Γ̂arm model misses, the arm's
dynamic reaction, a push). The observer (its formulas: :mod:`quadmanip.kernels.observer`)

    ż = Γ + Γ̂arm + d̂ − w × J w,        d̂ = L (J w − z)

has ``d/dt d̂ = L (d − d̂)``: d̂ is d through a first-order low-pass of bandwidth L [rad/s],
without differentiating the rates, clipped to ``±d_max``. Why the cascade with the certified
attitude loop is stable, and where that argument stops: README, "Design notes: why the laws
hold".
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import _validate as val
from ..errors import ParameterError
from ..interfaces import Measurement

__all__ = ["ObserverState", "TorqueObserver"]


@dataclass(frozen=True)
class ObserverState:
    """``z`` (3,) [N·m·s], the observer's momentum state, base frame."""

    z_Nms: np.ndarray


class TorqueObserver:
    """Disturbance observer of a torque bias on the base (module docstring).

    Args:
        inertia_body_kg_m2: J (3, 3) [kg·m²] about O, base frame.
        bandwidth_rad_s: L [rad/s].
        limit_Nm: d_max (3,) [N·m], the clip of d̂ per body axis.
    """

    def __init__(
        self,
        inertia_body_kg_m2: np.ndarray,
        bandwidth_rad_s: float = 20.0,
        limit_Nm: tuple[float, float, float] = (0.3, 0.3, 0.12),
    ) -> None:
        o = "TorqueObserver"
        j = np.array(inertia_body_kg_m2, dtype=float)
        if j.shape != (3, 3) or not np.all(np.isfinite(j)) or np.any(np.linalg.eigvalsh(j) <= 0):
            raise ParameterError(
                f"{o}.inertia_body_kg_m2 must be a symmetric positive definite (3, 3) matrix "
                f"[kg·m²]; got {inertia_body_kg_m2!r}"
            )
        self.inertia_body_kg_m2 = j
        self.bandwidth_rad_s = val.positive(o, "bandwidth_rad_s", bandwidth_rad_s, "rad/s")
        self.limit_Nm = np.array(val.positive_vector(o, "limit_Nm", limit_Nm))

    def _rows(self):
        """J (row-major), L and d_max as the kernels of :mod:`quadmanip.kernels.observer`
        take them."""
        rows = getattr(self, "_kernel_rows", None)
        if rows is None:
            j = tuple(float(x) for x in self.inertia_body_kg_m2.ravel())
            rows = self._kernel_rows = (
                j, float(self.bandwidth_rad_s), tuple(float(x) for x in self.limit_Nm)
            )
        return rows

    def initial_state(self, measurement: Measurement) -> ObserverState:
        """d̂ = 0 at the first measurement."""
        from ..kernels.observer import observer_momentum

        j, _, _ = self._rows()
        return ObserverState(np.array(observer_momentum(j, _floats(measurement.rate_body_rad_s))))

    def estimate(self, state: ObserverState, measurement: Measurement) -> np.ndarray:
        """d̂ (3,) [N·m], base frame, clipped to ±d_max."""
        from ..kernels.observer import observer_estimate

        return np.array(observer_estimate(
            *self._rows(), _floats(state.z_Nms), _floats(measurement.rate_body_rad_s)))

    def update(
        self,
        state: ObserverState,
        measurement: Measurement,
        torque_cmd_body_Nm: np.ndarray,
        gamma_arm_hat_Nm: np.ndarray,
        dt_s: float,
    ) -> ObserverState:
        """Advance ``z`` by ``dt_s`` [s] with the commanded torque and the known feed-forward
        [N·m] of this step (explicit Euler; L dt ≪ 1; anti-windup: ``z`` is kept where
        d̂ = L (J w − z) stays within the clip)."""
        from ..kernels.observer import observer_update

        z = observer_update(
            *self._rows(), _floats(state.z_Nms), _floats(measurement.rate_body_rad_s),
            _floats(torque_cmd_body_Nm), _floats(gamma_arm_hat_Nm), float(dt_s))
        return ObserverState(np.array(z))


def _floats(x) -> tuple:
    return (float(x[0]), float(x[1]), float(x[2]))
