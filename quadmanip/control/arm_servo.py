"""Arm joint servo: critically damped reference filter + inertia-scaled PD + gravity compensation.

``τ = M_eff(q) (θ̈_ref + 2 ζ ωb ė + ωb² e) + g_arm(q)``, ``e = θ_ref − θ``, clipped to the
joint effort limits. ``M_eff = ((M⁻¹)_aa)⁻¹`` is the arm's effective joint-space inertia on
the FREE-FLYING base (the base recoils when a joint accelerates), from Pinocchio's
``computeMinverse``: with it every joint's error dynamics have the same bandwidth ωb on the
flying vehicle. (The fixed-base block ``M_aa`` would place the designed 40 rad/s poles between
about 23 and 133 rad/s.) Fixed gains would make the very light yaw joint numerically stiff.

The servo evaluates inertia and gravity at the SAME load estimate as the flight controller
(carried by :class:`ArmServoState`, switched with it), as pure functions of ``(q, m̂_l)``
(:class:`~quadmanip.load_dependent.LoadDependentModel`): the arm does not know the true load,
and no model is changed.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
import pinocchio as pin

from .. import _validate as val
from ..load_dependent import LoadDependentModel
from ..model import QuadManipModel

__all__ = ["ArmServoGains", "ArmServoState", "ArmServoOutput", "ArmServo", "effective_arm_inertia"]

_LOWER = np.tril_indices(3, -1)


def effective_arm_inertia(model: QuadManipModel, q: np.ndarray) -> np.ndarray:
    """``M_eff = ((M⁻¹)_aa)⁻¹`` (3, 3) [kg·m²]: the inertia the arm joints feel on the
    free-flying base at ``q`` (torque per joint acceleration when the base is free), with the
    load of ``model``. On a pivot root the base can only turn, and the same formula holds."""
    lay = model.layout
    minv = pin.computeMinverse(model.model, model.data, q)[lay.arm_v, lay.arm_v]
    minv[_LOWER] = minv.T[_LOWER]  # Pinocchio fills the upper triangle
    return np.linalg.inv(minv)


@dataclass(frozen=True)
class ArmServoGains:
    """Servo gains.

    Attributes:
        reference_natural_frequency_rad_s: ωn [rad/s] of the critically damped reference filter.
        bandwidth_rad_s: ωb [rad/s] of the tracking error dynamics.
        damping_ratio: ζ [-] of the tracking error dynamics.
    """

    reference_natural_frequency_rad_s: float = 2.0
    bandwidth_rad_s: float = 40.0
    damping_ratio: float = 1.0

    def __post_init__(self) -> None:
        for name in ("reference_natural_frequency_rad_s", "bandwidth_rad_s", "damping_ratio"):
            object.__setattr__(self, name, val.positive("ArmServoGains", name, getattr(self, name)))


@dataclass(frozen=True)
class ArmServoState:
    """Reference filter state and the load estimate.

    Attributes:
        reference_rad: Filtered joint angles θ_ref [rad].
        reference_rate_rad_s: Their rates [rad/s].
        load_mass_estimate_kg: Load assumed by the gravity compensation [kg].
    """

    reference_rad: np.ndarray
    reference_rate_rad_s: np.ndarray
    load_mass_estimate_kg: float = 0.0


@dataclass(frozen=True)
class ArmServoOutput:
    """Joint torques and the reference used.

    Attributes:
        torque_Nm: (3,) joint torques after clipping [N·m].
        reference_rad, reference_rate_rad_s, reference_accel_rad_s2: θ_ref and derivatives.
        saturated: (3,) True where the torque was clipped to the effort limit.
    """

    torque_Nm: np.ndarray
    reference_rad: np.ndarray
    reference_rate_rad_s: np.ndarray
    reference_accel_rad_s2: np.ndarray
    saturated: np.ndarray


class ArmServo:
    """The arm servo (see module docstring); :meth:`compute` is pure in its outputs.

    Args:
        model: Vehicle model (copied; the load estimate comes with the state).
        gains: Servo gains.
    """

    def __init__(self, model: QuadManipModel, gains: ArmServoGains | None = None) -> None:
        self.model = model.copy()  # never changed: load 0, for layout and limits
        self.model.set_load_mass(0.0)
        self.vehicle = LoadDependentModel(model)
        from ..kernels.arm_servo import arm_servo  # numba loads with the first servo

        self._kernel = arm_servo
        self.gains = gains or ArmServoGains()
        self.effort_limit_Nm = np.array(self.model.model.effortLimit[self.model.layout.arm_v])

    def initial_state(self, q: np.ndarray, load_mass_estimate_kg: float = 0.0) -> ArmServoState:
        """Reference at rest at the current arm angles of ``q``."""
        m = val.non_negative("ArmServoState", "load_mass_estimate_kg", load_mass_estimate_kg, "kg")
        return ArmServoState(np.array(q[self.model.layout.arm_q], dtype=float), np.zeros(3), m)

    def switch_load_estimate(self, state: ArmServoState, load_mass_kg: float) -> ArmServoState:
        """The same state with another load estimate [kg]."""
        m = val.non_negative("ArmServo", "load_mass_kg", load_mass_kg, "kg")
        return replace(state, load_mass_estimate_kg=m)

    def compute(
        self,
        state: ArmServoState,
        q: np.ndarray,
        v: np.ndarray,
        targets_rad: np.ndarray,
        dt_s: float,
    ) -> tuple[ArmServoOutput, ArmServoState]:
        """Torques for the current filtered reference; advance the filter by ``dt_s`` [s]
        towards ``targets_rad`` (exact discretisation of the critically damped filter)."""
        lay = self.model.layout
        load = state.load_mass_estimate_kg
        mass = self.vehicle.effective_arm_inertia(q, load)
        gravity = self.vehicle.arm_gravity_torque(q, load)
        g = self.gains
        torque, saturated, accel, ref_next, rate_next = self._kernel(
            state.reference_rad,
            state.reference_rate_rad_s,
            np.asarray(targets_rad, dtype=float),
            q[lay.arm_q],
            v[lay.arm_v],
            mass.ravel(),
            gravity,
            self.effort_limit_Nm,
            g.reference_natural_frequency_rad_s,
            g.bandwidth_rad_s,
            g.damping_ratio,
            float(dt_s),
        )
        out = ArmServoOutput(
            np.array(torque),
            state.reference_rad,
            state.reference_rate_rad_s,
            np.array(accel),
            np.array(saturated),
        )
        return out, ArmServoState(np.array(ref_next), np.array(rate_next), load)
