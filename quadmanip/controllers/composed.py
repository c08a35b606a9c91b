"""A flight controller composed from the existing laws, with extra feed-forward terms.

:class:`ComposedController` is the paper's controller (:class:`~quadmanip.control.PaperController`:
position chain → desired attitude and thrust → attitude law, and the arm servo) with three
places where a variant plugs in, each optional:

* ``coupling`` (:class:`~quadmanip.controllers.dynamic_coupling.ArmReaction`): the arm's
  reaction wrench on the base for the servo's PLANNED joint accelerations; its force enters the
  commanded acceleration (``r + R F/m̂T``), its torque the Γ̂arm slot of the attitude law;
* ``observer`` (:class:`~quadmanip.controllers.disturbance_observer.TorqueObserver`): an
  estimate of the remaining torque bias, added to the Γ̂arm slot;
* ``attitude_law``: eq. (20) by default (:func:`~quadmanip.control.attitude.attitude_torque_single`
  with the flight controller's gains); :mod:`quadmanip.controllers.geometric` gives another.

Every law is called, none is copied: the position law and the thrust/attitude construction
(:mod:`quadmanip.control.position`), Γarm (:func:`quadmanip.load_dependent.gamma_arm`) and the
attitude law. The torque stays within the outer levels M_i2 of the flight controller's gains
whatever is fed forward (the Γ̂arm slot is inside σ_M2). Hand-over of a new load estimate is
bumpless as in the paper's controller (README, difference 10), with the feed-forward
acceleration of that step included.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from .. import quaternion as quat
from ..control.arm_servo import ArmServo, ArmServoState
from ..control.attitude import AttitudeOutput, attitude_torque_single
from ..control.flight import FlightController, FlightState, bumpless_integral_of
from ..control.paper import PaperController
from ..control.position import (
    desired_attitude_and_thrust,
    position_acceleration_single,
)
from ..interfaces import Command, Measurement, Reference
from ..load_dependent import gamma_arm

__all__ = ["AttitudeLaw", "ComposedState", "ComposedController", "paper_attitude_law"]

AttitudeLaw = Callable[[Measurement, np.ndarray, np.ndarray], AttitudeOutput]
"""``law(measurement, quat_desired_wxyz, gamma_arm_hat_Nm) -> AttitudeOutput``."""


def paper_attitude_law(flight: FlightController) -> AttitudeLaw:
    """Eq. (20) with ``flight``'s attitude gains."""
    gains = flight.attitude_gains

    def law(meas: Measurement, qd: np.ndarray, gamma_hat: np.ndarray) -> AttitudeOutput:
        return attitude_torque_single(gains, meas.quat_wxyz, qd, meas.rate_body_rad_s, gamma_hat)

    return law


@dataclass(frozen=True)
class ComposedState:
    """Flight state (position integrals, load estimate), arm servo state, observer state.

    Attributes:
        flight: Position integrals [m·s] and the load estimate [kg].
        arm_servo: Reference filter of the arm.
        observer: State of the torque observer (``None`` without one).
    """

    flight: FlightState
    arm_servo: ArmServoState
    observer: Any = None

    @property
    def load_mass_estimate_kg(self) -> float:
        """The load mass [kg] the controller assumes."""
        return self.flight.load_mass_estimate_kg


class ComposedController(PaperController):
    """The paper's controller with optional arm-reaction feed-forward, torque observer and
    attitude law (module docstring).

    Args:
        flight: Gains, limits, Γarm form and feed-forward switch (its laws are reused).
        arm_servo: The arm servo (its planned accelerations feed ``coupling``).
        coupling: Arm reaction wrench model, or ``None``.
        observer: Torque bias observer, or ``None``.
        attitude_law: The attitude law; default eq. (20) with ``flight``'s gains.
    """

    def __init__(
        self,
        flight: FlightController,
        arm_servo: ArmServo,
        coupling: Any = None,
        observer: Any = None,
        attitude_law: AttitudeLaw | None = None,
    ) -> None:
        super().__init__(flight, arm_servo)
        self.coupling = coupling
        self.observer = observer
        self.attitude_law = attitude_law or paper_attitude_law(flight)

    def initial_state(
        self, measurement: Measurement, load_mass_estimate_kg: float = 0.0
    ) -> ComposedState:
        """Zero integrals, arm reference at rest, observer at zero torque."""
        base = super().initial_state(measurement, load_mass_estimate_kg)
        obs = self.observer.initial_state(measurement) if self.observer is not None else None
        return ComposedState(base.flight, base.arm_servo, obs)

    def _feedforward(
        self,
        state: ComposedState,
        meas: Measurement,
        q: np.ndarray,
        planned_accel_rad_s2: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray]:
        """``(accel_ff_world_m_s2, torque_ff_body_Nm)``: the reaction wrench of the arm's
        planned motion (joint accelerations [rad/s²]) as an acceleration of the thrust vector
        and as the torque the arm exerts on the base."""
        if self.coupling is None:
            return np.zeros(3), np.zeros(3)
        force_body, torque_body = self.coupling.reaction(
            q, meas.arm_rates_rad_s, planned_accel_rad_s2, state.load_mass_estimate_kg
        )
        mass_hat = self.flight.vehicle.total_mass_kg(state.load_mass_estimate_kg)
        rot = quat.rotation_matrix(meas.quat_wxyz)
        return rot @ force_body / mass_hat, -torque_body

    def _outer(self, state: ComposedState, meas: Measurement, reference: Reference, accel_ff):
        fl = self.flight
        error = meas.position_world_m - reference.position_world_m
        pos = position_acceleration_single(
            fl.position_gains, state.flight.position_integral_m_s, error, meas.velocity_world_m_s
        )
        ta = desired_attitude_and_thrust(
            pos.accel_m_s2 + accel_ff,
            reference.yaw_rad,
            fl.vehicle.total_mass_kg(state.load_mass_estimate_kg),
            fl.thrust_max_N,
            fl.gravity_m_s2,
            fl.thrust_min_N,
        )
        return error, pos, ta

    def compute(
        self, state: ComposedState, measurement: Measurement, reference: Reference, dt_s: float
    ) -> tuple[Command, ComposedState]:
        """Thrust, body torque and arm torques for this step; the next state."""
        fl, meas = self.flight, measurement
        q, v = self._state_vectors(meas)
        arm, servo_state = self.arm_servo.compute(
            state.arm_servo, q, v, reference.arm_targets_rad, dt_s
        )
        accel_ff, torque_ff = self._feedforward(state, meas, q, arm.reference_accel_rad_s2)
        error, pos, ta = self._outer(state, meas, reference, accel_ff)
        thrust = float(ta.thrust_N)
        load = state.load_mass_estimate_kg
        s_hat = fl.vehicle.first_moment(meas.arm_angles_rad, load)
        if fl.gamma_arm_feedforward:
            gamma_hat = gamma_arm(
                s_hat,
                fl.vehicle.total_mass_kg(load),
                fl.gravity_m_s2,
                thrust_N=thrust,
                quat_wxyz=meas.quat_wxyz,
                form=fl.gamma_arm_form,
            )
        else:
            gamma_hat = np.zeros(3)
        gamma_hat = gamma_hat + torque_ff
        obs_state = state.observer
        if self.observer is not None:
            gamma_hat = gamma_hat + self.observer.estimate(obs_state, meas)
        att = self.attitude_law(meas, ta.quat_desired_wxyz, gamma_hat)
        if self.observer is not None:
            known = gamma_hat - self.observer.estimate(obs_state, meas)
            obs_state = self.observer.update(obs_state, meas, att.torque_body_Nm, known, dt_s)
        clamped = bool(ta.thrust_clamped)
        integral = state.flight.position_integral_m_s
        if not clamped:  # hold while u is clamped (as the flight controller does)
            integral = integral + dt_s * error
        command = Command(
            thrust,
            att.torque_body_Nm,
            arm.torque_Nm,
            (
                ta.quat_desired_wxyz,
                pos.accel_m_s2 + accel_ff,
                gamma_hat,
                s_hat,
                att.inner_saturated,
                att.outer_saturated,
                pos.saturated,
                clamped,
                arm.reference_rad,
                arm.saturated,
            ),
        )
        next_state = ComposedState(FlightState(integral, load), servo_state, obs_state)
        return command, next_state

    def switch_load_estimate(
        self,
        state: ComposedState,
        load_mass_kg: float,
        measurement: Measurement,
        reference: Reference,
    ) -> ComposedState:
        """Take the new estimate [kg]; reset the position integrals so that the thrust vector
        of this step stays the same (README, difference 10, feed-forward included)."""
        fl, meas = self.flight, measurement
        q, v = self._state_vectors(meas)
        accel_ff = np.zeros(3)
        if self.coupling is not None:  # the servo's planned acceleration at this state
            planned = self.arm_servo.compute(state.arm_servo, q, v, reference.arm_targets_rad, 0.0)[
                0
            ].reference_accel_rad_s2
            accel_ff = self._feedforward(state, meas, q, planned)[0]
        integral = np.array(bumpless_integral_of(
            fl, state.flight, meas, reference, float(load_mass_kg), accel_ff
        ))
        return ComposedState(
            replace(
                state.flight, position_integral_m_s=integral, load_mass_estimate_kg=load_mass_kg
            ),
            self.arm_servo.switch_load_estimate(state.arm_servo, load_mass_kg),
            state.observer,
        )
