"""The paper's controller on the :class:`~quadmanip.interfaces.Controller` interface.

:class:`PaperController` composes the flight controller (position chains, desired attitude,
attitude law eq. 20 with the Γ̂arm feed-forward) and the arm servo. Both read only the
:class:`~quadmanip.interfaces.Measurement` (never the true state) and the load estimate
carried by :class:`PaperControllerState`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..interfaces import Command, Measurement, Reference
from .arm_servo import ArmServo, ArmServoState
from .flight import FlightController, FlightReference, FlightState

__all__ = ["PAPER_LOG_SIGNALS", "PaperControllerState", "PaperController"]

PAPER_LOG_SIGNALS = (
    "quat_desired_wxyz",
    "accel_cmd_m_s2",
    "gamma_arm_hat_Nm",
    "first_moment_hat_kg_m",
    "attitude_inner_saturated",
    "attitude_outer_saturated",
    "position_saturated",
    "thrust_clamped",
    "arm_reference_rad",
    "arm_torque_saturated",
)
"""The recorded series the paper's controller fills (see :data:`quadmanip.results.SERIES`)."""


@dataclass(frozen=True)
class PaperControllerState:
    """Flight controller state (integrals, load estimate) and arm servo state."""

    flight: FlightState
    arm_servo: ArmServoState

    @property
    def load_mass_estimate_kg(self) -> float:
        """The load mass [kg] the controller assumes."""
        return self.flight.load_mass_estimate_kg


class PaperController:
    """Flight controller + arm servo of the paper (§3-4), one :class:`Command` per step.

    Args:
        flight: The flight controller (position and attitude laws, Γ̂arm feed-forward).
        arm_servo: The arm joint servo.
    """

    log_signals = PAPER_LOG_SIGNALS
    observer = None
    """The torque observer of a composition (``ComposedController``); none here."""
    coupling = None
    """The arm's reaction feed-forward of a composition (``ArmReaction``); none here."""

    def __init__(self, flight: FlightController, arm_servo: ArmServo) -> None:
        self.flight = flight
        self.arm_servo = arm_servo
        self.model = flight.model
        lay = self.model.layout
        self._nq, self._nv = lay.nq, lay.nv
        self._pos, self._quat, self._arm_q, self._arm_v = (
            lay.base_position,
            lay.base_quat_xyzw,
            lay.arm_q,
            lay.arm_v,
        )

    @property
    def mass_without_load_kg(self) -> float:
        """m0 [kg]: body and arm, what the controller knows without a load."""
        return self.flight.mass_without_load_kg

    @property
    def torque_limit_body_Nm(self) -> tuple[float, float, float]:
        """Outer attitude saturation levels M_i2 per body axis [N·m] (for plots, metrics)."""
        return self.flight.attitude_gains.outer_limit_Nm

    def _state_vectors(self, meas: Measurement) -> tuple[np.ndarray, np.ndarray]:
        """``(q, v)`` in Pinocchio's layout rebuilt from the measurement (only the parts the
        servo's Pinocchio calls read: base pose, arm angles and rates)."""
        q = np.empty(self._nq)
        if self._pos.stop > self._pos.start:
            q[self._pos] = meas.position_world_m
        w, x, y, z = meas.quat_wxyz
        q[self._quat] = (x, y, z, w)
        q[self._arm_q] = meas.arm_angles_rad
        v = np.zeros(self._nv)
        v[self._arm_v] = meas.arm_rates_rad_s
        return q, v

    def initial_state(
        self, measurement: Measurement, load_mass_estimate_kg: float = 0.0
    ) -> PaperControllerState:
        """Zero integrals, servo reference at rest at the measured arm angles."""
        q, _ = self._state_vectors(measurement)
        return PaperControllerState(
            self.flight.initial_state(load_mass_estimate_kg),
            self.arm_servo.initial_state(q, load_mass_estimate_kg),
        )

    def compute(
        self,
        state: PaperControllerState,
        measurement: Measurement,
        reference: Reference,
        dt_s: float,
    ) -> tuple[Command, PaperControllerState]:
        """Thrust, body torque and arm torques for this step; the next state."""
        cmd, flight_state = self.flight.compute_from_measurement(
            state.flight,
            measurement,
            FlightReference(reference.position_world_m, reference.yaw_rad),
            dt_s,
        )
        q, v = self._state_vectors(measurement)
        arm, servo_state = self.arm_servo.compute(
            state.arm_servo, q, v, reference.arm_targets_rad, dt_s
        )
        flags = cmd.flags
        command = Command(
            cmd.thrust_N,
            cmd.torque_body_Nm,
            arm.torque_Nm,
            (
                cmd.quat_desired_wxyz,
                cmd.accel_m_s2,
                cmd.gamma_arm_hat_Nm,
                cmd.first_moment_hat_kg_m,
                flags.attitude_inner,
                flags.attitude_outer,
                flags.position,
                flags.thrust_clamped,
                arm.reference_rad,
                arm.saturated,
            ),
        )
        return command, PaperControllerState(flight_state, servo_state)

    def switch_load_estimate(
        self,
        state: PaperControllerState,
        load_mass_kg: float,
        measurement: Measurement,
        reference: Reference,
    ) -> PaperControllerState:
        """Both parts take the new estimate; the flight controller resets its integrals so
        that the thrust vector stays continuous (README, difference 10)."""
        flight_ref = FlightReference(reference.position_world_m, reference.yaw_rad)
        return PaperControllerState(
            self.flight.switch_load_estimate_measured(
                state.flight, load_mass_kg, measurement, flight_ref
            ),
            self.arm_servo.switch_load_estimate(state.arm_servo, load_mass_kg),
        )
