"""One closed-loop step: sensors, flight controller, estimator, arm servo, mixer, motors, plant.

:class:`ClosedLoop` holds only components with frozen settings; everything that evolves is in
:class:`LoopState`, passed in and returned. Each :meth:`ClosedLoop.step` returns a
:class:`StepLog` of what was commanded, what the rotors produced and which limit was active.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .control.arm_servo import ArmServo, ArmServoState
from .control.flight import FlightController, FlightReference, FlightState, Measurement
from .errors import ParameterError, StateError
from .estimation.base import LoadMassEstimator
from .plant import ExternalForce, Plant, PlantInput
from .rotors import ALLOCATION_METHODS, Mixer, MotorLag

__all__ = ["LoopReference", "LoopState", "StepLog", "ClosedLoop"]


@dataclass(frozen=True)
class LoopReference:
    """References of one step.

    Attributes:
        position_world_m: Desired position of O [m], world frame.
        yaw_rad: Desired yaw ψd [rad].
        arm_targets_rad: Arm joint targets [rad] (filtered by the servo).
    """

    position_world_m: np.ndarray
    yaw_rad: float = 0.0
    arm_targets_rad: np.ndarray = field(default_factory=lambda: np.zeros(3))


@dataclass(frozen=True)
class LoopState:
    """Everything that evolves besides ``(q, v)``.

    Attributes:
        step_index: Index k of the next step; its time is ``k · dt_s`` [s], computed from the
            index (never accumulated, so 10 000 steps of 1 ms end at exactly 10 s).
        flight: Flight controller state (integrals, load estimate).
        arm_servo: Servo state (reference filter, load estimate).
        estimator: The estimator's state (``None`` without estimator).
        rotor_speed_rad_s: Rotor speeds at the start of the step (motor lag state) [rad/s].
        load_switched: True once the estimate has been switched in.
    """

    step_index: int
    flight: FlightState
    arm_servo: ArmServoState
    estimator: Any
    rotor_speed_rad_s: np.ndarray
    load_switched: bool = False


@dataclass(frozen=True)
class StepLog:
    """Record of one step (body frame for torques and first moments; world for accelerations).

    Attributes (units in the names): commanded and applied thrust and torque (applied: what
    the rotors' thrust and drag produce, from the mixer output); rotor speeds and which rotors
    saturated; qd; commanded acceleration r; Γ̂arm and the true Γarm (free-flight form, plant's
    true load, applied thrust); Ŝ and the true S; the true CoM offset of arm + load; the load
    estimate in use; active saturations; arm torques, reference and clipped joints.
    """

    time_s: float
    thrust_cmd_N: float
    torque_cmd_Nm: np.ndarray
    thrust_applied_N: float
    torque_applied_Nm: np.ndarray
    rotor_speed_rad_s: np.ndarray
    rotor_saturated: np.ndarray
    quat_desired_wxyz: np.ndarray
    accel_cmd_m_s2: np.ndarray
    gamma_arm_hat_Nm: np.ndarray
    gamma_arm_true_Nm: np.ndarray
    first_moment_hat_kg_m: np.ndarray
    first_moment_true_kg_m: np.ndarray
    com_offset_true_m: np.ndarray
    load_mass_estimate_kg: float
    attitude_inner_saturated: np.ndarray
    attitude_outer_saturated: np.ndarray
    position_saturated: np.ndarray
    thrust_clamped: bool
    arm_torque_Nm: np.ndarray
    arm_reference_rad: np.ndarray
    arm_torque_saturated: np.ndarray


class ClosedLoop:
    """The coupled closed loop.

    Args:
        plant: The plant (its model holds the TRUE load).
        flight: Flight controller (its own model copy, estimated load).
        arm_servo: Arm servo (its own model copy, same estimate).
        estimator: Load estimator, or ``None`` (the estimate then stays at its initial value).
        allocation: Mixer method, one of :data:`quadmanip.rotors.ALLOCATION_METHODS`.
        motor_lag: First-order motor time constant [s] (or a :class:`MotorLag` whose time
            constant is used); ``None``: rotors follow their commands at once.
    """

    def __init__(
        self,
        plant: Plant,
        flight: FlightController,
        arm_servo: ArmServo,
        estimator: LoadMassEstimator | None = None,
        allocation: str = "clip",
        motor_lag: float | MotorLag | None = None,
    ) -> None:
        if allocation not in ALLOCATION_METHODS:
            raise ParameterError(
                f"allocation must be one of {ALLOCATION_METHODS}; got {allocation!r}"
            )
        self.plant = plant
        self.flight = flight
        self.arm_servo = arm_servo
        self.estimator = estimator
        self.allocation = allocation
        self.mixer = Mixer(plant.rotors, allocation)
        tau = motor_lag.time_constant_s if isinstance(motor_lag, MotorLag) else motor_lag
        if tau is not None and not (np.isfinite(tau) and tau > 0):
            raise ParameterError(f"motor_lag must be None or a time constant > 0 s; got {tau!r}")
        self._lag = MotorLag(tau, np.zeros(4)) if tau is not None else None
        self._true_model = plant.model

    def _state_vectors(self, meas: Measurement) -> tuple[np.ndarray, np.ndarray]:
        """``(q, v)`` rebuilt from the measurement (base pose, arm angles and rates)."""
        lay = self.plant.model.layout
        q = np.empty(lay.nq)
        if lay.base_position.stop > lay.base_position.start:
            q[lay.base_position] = meas.position_world_m
        w, x, y, z = meas.quat_wxyz
        q[lay.base_quat_xyzw] = (x, y, z, w)
        q[lay.arm_q] = meas.arm_angles_rad
        v = np.zeros(lay.nv)
        v[lay.arm_v] = meas.arm_rates_rad_s
        return q, v

    def initial_state(
        self,
        q: np.ndarray,
        v: np.ndarray,
        arm_targets: np.ndarray | None = None,
        load_mass_estimate_kg: float = 0.0,
    ) -> LoopState:
        """State at t = 0: zero integrals, the given load estimate [kg] (0: m̂T = m0), servo
        reference at the arm angles of ``q`` (``arm_targets`` is accepted for symmetry; the
        filter starts at rest), rotors at the speed that carries the controller's mass."""
        self.plant.model.check_state(q, v)
        b = self.plant.rotors.thrust_coefficient_N_s2
        hover = np.sqrt(
            self.flight.mass_without_load_kg * self.plant.model.gravity_m_s2 / (4.0 * b)
        )
        return LoopState(
            0,
            self.flight.initial_state(load_mass_estimate_kg),
            self.arm_servo.initial_state(q, load_mass_estimate_kg),
            self.estimator.initial_state() if self.estimator is not None else None,
            np.full(4, min(hover, self.plant.rotors.max_speed_rad_s)),
        )

    def step(
        self,
        state: LoopState,
        q: np.ndarray,
        v: np.ndarray,
        reference: LoopReference,
        dt_s: float,
        external_forces: tuple[ExternalForce, ...] = (),
        rotor_thrust_factor: np.ndarray | None = None,
        measurement: Measurement | None = None,
    ) -> tuple[np.ndarray, np.ndarray, LoopState, StepLog]:
        """Advance by ``dt_s`` [s]; returns ``(q_next, v_next, state_next, log)``.

        Args:
            external_forces: World-frame forces acting on the plant during the step.
            rotor_thrust_factor: (4,) fraction of nominal thrust each rotor delivers (faults);
                ``None``: all healthy. The controllers do not know it.
            measurement: What the controllers read (e.g. a noisy :class:`Measurement`);
                ``None``: perfect sensors, ``flight.measure(q, v)``.
        """
        if not math.isfinite(float(q @ q + v @ v)):  # cheap test; the check names the values
            self._true_model.check_state(q, v)
        pd, arm_targets = reference.position_world_m, reference.arm_targets_rad
        if not math.isfinite(float(np.dot(pd, pd) + np.dot(arm_targets, arm_targets))) or not (
            math.isfinite(reference.yaw_rad)
        ):
            raise StateError(f"LoopReference must be finite; got {reference!r}")
        flight_ref = FlightReference(reference.position_world_m, reference.yaw_rad)
        meas = self.flight.measure(q, v) if measurement is None else measurement
        cmd, flight_state = self.flight.compute_from_measurement(
            state.flight, meas, flight_ref, dt_s
        )
        q_meas, v_meas = self._state_vectors(meas)
        arm, servo_state = self.arm_servo.compute(
            state.arm_servo, q_meas, v_meas, reference.arm_targets_rad, dt_s
        )
        est_state = state.estimator
        switched = state.load_switched
        time_s = state.step_index * dt_s
        if self.estimator is not None:  # a new estimate is used from the next step on
            est_state = self.estimator.update(est_state, time_s, cmd.thrust_N, meas.quat_wxyz)
            estimate = self.estimator.estimate(est_state)
            if estimate is not None and not switched:
                flight_state = self.flight.switch_load_estimate_measured(
                    flight_state, estimate, meas, flight_ref
                )
                servo_state = self.arm_servo.switch_load_estimate(servo_state, estimate)
                switched = True
        mix = self.mixer.allocate(np.array([cmd.thrust_N, *cmd.torque_body_Nm]))
        speed = mix.speed_rad_s
        if self._lag is not None:
            self._lag.speed_rad_s = np.array(state.rotor_speed_rad_s, dtype=float)
            speed = self._lag.step(speed, dt_s).copy()
        if self._lag is None and rotor_thrust_factor is None:
            applied = mix.wrench
        else:  # what the lagging or faulty rotors really produce
            factor = 1.0 if rotor_thrust_factor is None else rotor_thrust_factor
            applied = self.mixer.wrench(speed * speed * factor)
        q_next, v_next = self.plant.step(
            q,
            v,
            PlantInput(speed, arm.torque_Nm, tuple(external_forces), rotor_thrust_factor),
            dt_s,
        )
        true_model = self._true_model
        s_true = true_model.arm_first_moment(q[true_model.layout.arm_q])
        gamma_true = true_model.gamma_arm_from_first_moment(s_true, thrust_N=float(applied[0]))
        log = StepLog(
            time_s,
            cmd.thrust_N,
            cmd.torque_body_Nm,
            float(applied[0]),
            applied[1:4],
            speed,
            mix.saturated,
            cmd.quat_desired_wxyz,
            cmd.accel_m_s2,
            cmd.gamma_arm_hat_Nm,
            gamma_true,
            cmd.first_moment_hat_kg_m,
            s_true,
            s_true / true_model.arm_mass_kg,
            state.flight.load_mass_estimate_kg,
            cmd.flags.attitude_inner,
            cmd.flags.attitude_outer,
            cmd.flags.position,
            cmd.flags.thrust_clamped,
            arm.torque_Nm,
            arm.reference_rad,
            arm.saturated,
        )
        next_state = LoopState(
            state.step_index + 1, flight_state, servo_state, est_state, speed, switched
        )
        return q_next, v_next, next_state, log
