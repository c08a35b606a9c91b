"""The geometric tracking controller on SE(3) of Lee, Leok and McClamroch (CDC 2010).

Position (their eq. 12, set-point form, ẍd = 0): ``A = −kx ex − kv ev`` [m/s²], clipped per
world axis to the position gains' r̄ (the same acceleration limits as the paper's chains);
``f = m̂T (A + g e3)``; the desired attitude has ``b3d = f/|f|`` and the desired yaw
(:func:`~quadmanip.control.position.desired_attitude_and_thrust`, README, difference 9); the
thrust is the projection ``u = f · R e3``, clamped to ``[u_min, u_max]``.

Attitude (their eq. 13 with ``Ωd = 0``, the set-point form: the desired attitude changes
slowly; its derivatives are not differentiated numerically):
``eR = ½ (Rdᵀ R − Rᵀ Rd)^∨``, ``eΩ = Ω``,
``M = −kR eR − kΩ eΩ + Ω × J Ω − Γ̂arm``, clipped per body axis to the outer levels M_i2
(the same torque bounds as eq. 20). Γ̂arm is the same arm compensation as the paper's
controller (and the same load estimate). Lee et al. prove almost-global exponential
attractiveness without saturation and with ``Γ̂arm = Γarm``; the clip and the estimate are
outside their proof: uncertified here.

No integral action (as in the original): a load-estimate error leaves a height offset, and a
new estimate changes the thrust at once (there is no integral to make it bumpless).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import _validate as val
from .. import quaternion as quat
from ..control.attitude import AttitudeOutput
from ..control.position import PositionOutput, ThrustAttitude, desired_attitude_and_thrust
from ..interfaces import Measurement, Reference
from .composed import ComposedController, ComposedState

__all__ = ["GeometricGains", "geometric_attitude_law", "GeometricController"]


@dataclass(frozen=True)
class GeometricGains:
    """Gains of Lee et al. (defaults: their bandwidths scaled to this vehicle).

    Attributes:
        kx: Position gain [1/s²] (per unit mass: ``A = −kx ex − kv ev``).
        kv: Velocity gain [1/s].
        kR: Attitude gain [N·m/rad].
        kOmega: Rate gain [N·m·s/rad].
    """

    kx: float = 4.0
    kv: float = 3.0
    kR: float = 0.43
    kOmega: float = 0.086

    def __post_init__(self) -> None:
        for name in ("kx", "kv", "kR", "kOmega"):
            object.__setattr__(
                self, name, val.positive("GeometricGains", name, getattr(self, name))
            )


def _vee(m: np.ndarray) -> np.ndarray:
    return np.array([m[2, 1], m[0, 2], m[1, 0]])


def geometric_attitude_law(
    gains: GeometricGains, inertia_body_kg_m2: np.ndarray, outer_limit_Nm: np.ndarray
):
    """Lee et al.'s attitude law (module docstring) as an attitude law of
    :class:`~quadmanip.controllers.composed.ComposedController`."""
    j = np.array(inertia_body_kg_m2, dtype=float)
    lim = np.array(outer_limit_Nm, dtype=float)

    def law(meas: Measurement, qd: np.ndarray, gamma_hat: np.ndarray) -> AttitudeOutput:
        r = quat.rotation_matrix(meas.quat_wxyz)
        rd = quat.rotation_matrix(qd)
        e_r = 0.5 * _vee(rd.T @ r - r.T @ rd)
        w = meas.rate_body_rad_s
        raw = -gains.kR * e_r - gains.kOmega * w + np.cross(w, j @ w) - gamma_hat
        torque = np.clip(raw, -lim, lim)
        qe = quat.multiply(quat.conjugate(qd), meas.quat_wxyz)
        if qe[0] < 0:
            qe = -qe
        none = np.zeros(3, dtype=bool)
        return AttitudeOutput(torque, qe, none, np.abs(raw) > lim)

    return law


class GeometricController(ComposedController):
    """Lee et al.'s position and attitude laws with the paper's limits, arm compensation,
    load estimate and arm servo (module docstring).

    Args:
        flight, arm_servo: As for :class:`ComposedController` (limits, Γarm form, servo).
        gains: Lee et al.'s gains.
        inertia_body_kg_m2: J (3, 3) about O [kg·m²] for the gyroscopic term.
        coupling, observer: As for :class:`ComposedController`.
    """

    def __init__(
        self,
        flight,
        arm_servo,
        gains: GeometricGains,
        inertia_body_kg_m2: np.ndarray,
        coupling=None,
        observer=None,
    ) -> None:
        self.geometric_gains = gains
        law = geometric_attitude_law(
            gains, inertia_body_kg_m2, flight.attitude_gains.outer_limit_array
        )
        super().__init__(flight, arm_servo, coupling, observer, law)
        self._rbar = flight.position_gains.array("rbar")

    def _outer(self, state: ComposedState, meas: Measurement, reference: Reference, accel_ff):
        fl, g = self.flight, self.geometric_gains
        error = meas.position_world_m - reference.position_world_m
        raw = -g.kx * error - g.kv * meas.velocity_world_m_s
        accel = np.clip(raw, -self._rbar, self._rbar)
        mass = fl.vehicle.total_mass_kg(state.load_mass_estimate_kg)
        ta = desired_attitude_and_thrust(
            accel + accel_ff,
            reference.yaw_rad,
            mass,
            fl.thrust_max_N,
            fl.gravity_m_s2,
            fl.thrust_min_N,
        )
        force = mass * (accel + accel_ff + np.array([0.0, 0.0, fl.gravity_m_s2]))
        projected = float(force @ quat.rotation_matrix(meas.quat_wxyz)[:, 2])
        u = min(max(projected, fl.thrust_min_N), fl.thrust_max_N)
        ta = ThrustAttitude(
            np.float64(u),
            ta.quat_desired_wxyz,
            ta.thrust_direction_world,
            np.bool_(u != projected),
        )
        return error, PositionOutput(accel, np.abs(raw) > self._rbar), ta

    def switch_load_estimate(self, state, load_mass_kg, measurement, reference):
        """The new estimate [kg] from this step on (no integral to reset)."""
        return ComposedState(
            type(state.flight)(np.zeros(3), float(load_mass_kg)),
            self.arm_servo.switch_load_estimate(state.arm_servo, load_mass_kg),
            state.observer,
        )
