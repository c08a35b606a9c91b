"""The geometric tracking controller on SE(3) of Lee, Leok and McClamroch (CDC 2010).

Position (their eq. 12, set-point form, ẍd = 0): ``A = −kx ex − kv ev`` [m/s²], clipped per
world axis to the position gains' r̄ (the same acceleration limits as the paper's chains);
``f = m̂T (A + g e3)``; the desired attitude has ``b3d = f/|f|`` and the desired yaw
(:func:`~quadmanip.control.position.desired_attitude_and_thrust`, README, difference 9); the
thrust is the projection ``u = f · R e3``, clamped to ``[u_min, u_max]``.

Both laws are written once, in :mod:`quadmanip.kernels.geometric` (called here and by the
engine's step).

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


def _floats(x) -> tuple:
    return tuple(float(v) for v in x)


def geometric_attitude_law(
    gains: GeometricGains, inertia_body_kg_m2: np.ndarray, outer_limit_Nm: np.ndarray
):
    """Lee et al.'s attitude law (module docstring; its formula:
    :func:`quadmanip.kernels.geometric.geometric_attitude`) as an attitude law of
    :class:`~quadmanip.controllers.composed.ComposedController`."""
    from ..kernels.geometric import geometric_attitude

    j = _floats(np.asarray(inertia_body_kg_m2, dtype=float).ravel())
    lim = _floats(np.asarray(outer_limit_Nm, dtype=float))
    k_r, k_omega = float(gains.kR), float(gains.kOmega)

    def law(meas: Measurement, qd: np.ndarray, gamma_hat: np.ndarray) -> AttitudeOutput:
        torque, qe, outer = geometric_attitude(
            _floats(meas.quat_wxyz), _floats(qd), _floats(meas.rate_body_rad_s),
            _floats(gamma_hat), j, k_r, k_omega, lim)
        none = np.zeros(3, dtype=bool)
        return AttitudeOutput(np.array(torque), np.array(qe), none, np.array(outer))

    law.kernel_rows = (j, k_r, k_omega)  # what the engine packs (kernels.geometric)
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
        self._rbar = _floats(flight.position_gains.array("rbar"))

    def kernel_rows(self) -> tuple:
        """The ``geo`` row of :func:`quadmanip.kernels.geometric.geometric_flight`: the gains
        ``(kx, kv, kR, kΩ)``, J (row-major) and r̄ [m/s²] per world axis."""
        g = self.geometric_gains
        j = self.attitude_law.kernel_rows[0]
        return (float(g.kx), float(g.kv), float(g.kR), float(g.kOmega), *j, *self._rbar)

    def _outer(self, state: ComposedState, meas: Measurement, reference: Reference, accel_ff):
        from ..kernels.geometric import geometric_position, geometric_thrust

        fl, g = self.flight, self.geometric_gains
        error = meas.position_world_m - reference.position_world_m
        accel, saturated = geometric_position(
            float(g.kx), float(g.kv), self._rbar, _floats(error),
            _floats(meas.velocity_world_m_s))
        accel = np.array(accel)
        demand = accel + accel_ff
        mass = fl.vehicle.total_mass_kg(state.load_mass_estimate_kg)
        ta = desired_attitude_and_thrust(
            demand, reference.yaw_rad, mass, fl.thrust_max_N, fl.gravity_m_s2, fl.thrust_min_N
        )
        u, clamped = geometric_thrust(_floats(demand), float(mass), _floats(meas.quat_wxyz),
                                      float(fl.gravity_m_s2), float(fl.thrust_min_N),
                                      float(fl.thrust_max_N))
        ta = ThrustAttitude(
            np.float64(u), ta.quat_desired_wxyz, ta.thrust_direction_world, np.bool_(clamped)
        )
        return error, PositionOutput(accel, np.array(saturated)), ta

    def switch_load_estimate(self, state, load_mass_kg, measurement, reference):
        """The new estimate [kg] from this step on (no integral to reset)."""
        return ComposedState(
            type(state.flight)(np.zeros(3), float(load_mass_kg)),
            self.arm_servo.switch_load_estimate(state.arm_servo, load_mass_kg),
            state.observer,
        )
