"""The closed loop, in three replaceable parts: controller → allocation and motors → world.

::

    measurement ──► controller (+ load estimator) ──► Command (u, Γ, arm torques)
                     ──► allocation (mixer) and motors ──► Actuation (rotor speeds, applied wrench)
                     ──► world step: plant.step(q, v, PlantInput, dt) ──► (q, v)

:class:`ClosedLoop` holds only components with frozen settings; everything that evolves is in
:class:`LoopState`, passed in and returned. :meth:`ClosedLoop.commands`,
:meth:`ClosedLoop.actuate` and :meth:`ClosedLoop.world_step` are the three parts;
:meth:`ClosedLoop.step` chains them for one step and also returns a :class:`StepLog`
(the runner, :func:`quadmanip.simulate`, records into a preallocated recorder instead).

Time is ``t = k · dt_s`` with ``k`` the step index held by the state.

Its length: the per-component loop is one object with its three parts and their checks of
what a user's component returns; splitting it would split one contract.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from . import _validate as val
from .errors import InterfaceError, ParameterError, StateError
from .interfaces import (
    Command,
    Controller,
    LoadEstimator,
    Measurement,
    Reference,
    check_command,
    check_component,
    check_log_signals,
    check_measurement,
    check_plant_step,
    controller_options,
    estimator_sample,
    is_builtin,
)
from .plant import ExternalForce, PlantInput, check_time_step
from .rotors import ALLOCATION_METHODS, Mixer, MotorLag
from .sensors import PerfectSensors

__all__ = ["LoopReference", "LoopState", "Actuation", "StepLog", "ClosedLoop"]

LoopReference = Reference
"""References of one step (alias of :class:`quadmanip.interfaces.Reference`)."""


@dataclass(frozen=True)
class LoopState:
    """Everything that evolves besides ``(q, v)``.

    Attributes:
        step_index: Index k of the next step; its time is ``k · dt_s`` [s], computed from the
            index (never accumulated, so 10 000 steps of 1 ms end at exactly 10 s).
        controller: The controller's state.
        estimator: The estimator's state (``None`` without estimator).
        rotor_speed_rad_s: Rotor speeds at the start of the step (motor lag state) [rad/s].
        load_mass_estimate_kg: The load estimate the controller uses [kg].
        load_switched: True once the estimator has handed an estimate to the controller.
    """

    step_index: int
    controller: Any
    estimator: Any
    rotor_speed_rad_s: np.ndarray
    load_mass_estimate_kg: float = 0.0
    load_switched: bool = False


@dataclass(frozen=True)
class Actuation:
    """What the rotors do during one step.

    Attributes:
        rotor_speed_rad_s: (4,) speeds the rotors turn at over the step [rad/s].
        rotor_saturated: (4,) rotors whose demand was outside their range.
        thrust_applied_N: Collective thrust the rotors produce (faults, lag included) [N].
        torque_applied_Nm: (3,) torque the rotors' thrust and drag produce, base frame [N·m].
    """

    rotor_speed_rad_s: np.ndarray
    rotor_saturated: np.ndarray
    thrust_applied_N: float
    torque_applied_Nm: np.ndarray


class StepLog:
    """Record of one step: one attribute per recorded signal of
    :data:`quadmanip.results.SERIES` (plus ``time_s``), NaN / False where the controller
    declares none."""

    __slots__ = ("_values",)

    def __init__(self, values: dict[str, Any]) -> None:
        object.__setattr__(self, "_values", values)

    def __getattr__(self, name: str) -> Any:
        try:
            return self._values[name]
        except KeyError:
            raise AttributeError(name) from None

    def __setattr__(self, name: str, value: Any) -> None:
        raise AttributeError("StepLog is read-only")

    def as_dict(self) -> dict[str, Any]:
        """The values by signal name."""
        return dict(self._values)


class ClosedLoop:
    """The coupled closed loop.

    Args:
        plant: The plant (its model holds the TRUE load); any
            :class:`~quadmanip.interfaces.PlantInterface`.
        controller: Any :class:`~quadmanip.interfaces.Controller` (its own model copy, the
            estimated load), e.g. :class:`quadmanip.control.PaperController`.
        estimator: Load estimator, or ``None`` (the estimate then stays at its initial value).
            Every new estimate is handed to the controller, as often as it changes.
        sensors: What the controller reads (default: perfect sensors on the plant's layout).
        allocation: Mixer method, one of :data:`quadmanip.rotors.ALLOCATION_METHODS`.
        motor_lag: First-order motor time constant [s] (or a :class:`MotorLag` whose time
            constant is used); ``None``: rotors follow their commands at once.
    """

    def __init__(
        self,
        plant: Any,
        controller: Controller,
        estimator: LoadEstimator | None = None,
        *,
        sensors: Any = None,
        allocation: str = "clip",
        motor_lag: float | MotorLag | None = None,
    ) -> None:
        if allocation not in ALLOCATION_METHODS:
            raise ParameterError(
                f"allocation must be one of {ALLOCATION_METHODS}; got {allocation!r}"
            )
        check_component(controller, "controller")
        check_component(plant, "plant")
        if estimator is not None:
            check_component(estimator, "estimator")
        if sensors is not None:
            check_component(sensors, "sensors")
        self.plant = plant
        self.controller = controller
        self.estimator = estimator
        # optional (quadmanip.estimation.base.LoadMassEstimator): resolved once, not per step
        self._unclipped_estimate = getattr(estimator, "unclipped_estimate", None)
        self.sensors = sensors if sensors is not None else PerfectSensors(plant.model.layout)
        self.allocation = allocation
        self.mixer = Mixer(plant.rotors, allocation)
        tau = motor_lag.time_constant_s if isinstance(motor_lag, MotorLag) else motor_lag
        if tau is not None and (isinstance(tau, bool) or not isinstance(tau, (int, float))):
            raise ParameterError(f"motor_lag must be None or a time constant > 0 s; got {tau!r}")
        if tau is not None and not (np.isfinite(tau) and tau > 0):
            raise ParameterError(f"motor_lag must be None or a time constant > 0 s; got {tau!r}")
        self.motor_time_constant_s = tau
        self._true_model = plant.model
        self.log_signals = check_log_signals(controller)
        # outputs of your own components are checked every step; quadmanip's are trusted
        self._check_command = not is_builtin(controller)
        self._check_measurement = sensors is not None and not is_builtin(sensors)
        self._check_plant = not is_builtin(plant)

    # ------------------------------------------------------------------------------ state
    def initial_state(
        self,
        q: np.ndarray,
        v: np.ndarray,
        load_mass_estimate_kg: float = 0.0,
        measurement: Measurement | None = None,
    ) -> LoopState:
        """State at t = 0: the controller's initial state for the given load estimate [kg]
        (0: m̂T = m0), rotors at the speed that carries the controller's mass (or the
        vehicle's without load when the controller does not say)."""
        self._true_model.check_state(q, v)
        meas = self.sensors.measure(q, v) if measurement is None else measurement
        rotors = self.plant.rotors
        mass = controller_options(self.controller).mass_without_load_kg  # once a run
        if mass is None:
            mass = self._true_model.total_mass_kg - self._true_model.load_mass_kg
        hover = rotors.hover_speed_rad_s(mass, self._true_model.gravity_m_s2)
        estimator_state = self.estimator.initial_state() if self.estimator is not None else None
        return LoopState(
            0,
            self.controller.initial_state(meas, load_mass_estimate_kg),
            estimator_state,
            np.full(4, hover),
            float(load_mass_estimate_kg),
        )

    def unclipped_load_estimate(self, state: LoopState) -> float:
        """The estimator's estimate before its clip [kg] in ``state`` (the one the step's
        command was computed with: :meth:`commands` updates the estimator after the
        controller); NaN without an estimator, before its first estimate, or when it does not
        say (:meth:`quadmanip.estimation.base.LoadMassEstimator.unclipped_estimate`)."""
        read = self._unclipped_estimate
        value = None if read is None or state.estimator is None else read(state.estimator)
        return math.nan if value is None else float(value)

    # --------------------------------------------------------------------------- the parts
    def commands(
        self, state: LoopState, meas: Measurement, reference: Reference, dt_s: float
    ) -> tuple[Command, LoopState]:
        """Part 1: the controller's command from the measurement; the estimator's update.
        A new estimate is handed to the controller (bumplessly) for the next step."""
        if self._check_measurement:
            check_measurement(meas, self.sensors, len(self._true_model.layout.arm_joint_ids))
        out = self.controller.compute(state.controller, meas, reference, dt_s)
        if self._check_command:
            if not (isinstance(out, tuple) and len(out) == 2):
                raise InterfaceError(
                    f"{type(self.controller).__qualname__}.compute must return "
                    f"(Command, state); got {out!r}"
                )
            check_command(out[0], self.controller, len(self.log_signals))
        command, ctrl_state = out
        est_state = state.estimator
        estimate_kg, switched = state.load_mass_estimate_kg, state.load_switched
        if self.estimator is not None:
            est_state, estimate = estimator_sample(
                self.estimator, est_state, state.step_index * dt_s, command.thrust_N, meas,
                switched, estimate_kg)
            if estimate is not None:
                ctrl_state = self.controller.switch_load_estimate(
                    ctrl_state, estimate, meas, reference
                )
                estimate_kg, switched = estimate, True
        return command, LoopState(
            state.step_index, ctrl_state, est_state, state.rotor_speed_rad_s, estimate_kg, switched
        )

    def actuate(
        self,
        state: LoopState,
        command: Command,
        dt_s: float,
        rotor_thrust_factor: np.ndarray | None = None,
    ) -> tuple[Actuation, LoopState]:
        """Part 2: allocation (mixer) and motors; what the rotors really produce (lag and
        faults included; the controller does not know the faults)."""
        mix = self.mixer.allocate(np.array([command.thrust_N, *command.torque_body_Nm]))
        speed = mix.speed_rad_s
        tau = self.motor_time_constant_s
        if tau is not None:
            lag = MotorLag(tau, np.array(state.rotor_speed_rad_s, dtype=float))
            speed = lag.step(speed, dt_s).copy()
        if tau is None and rotor_thrust_factor is None:
            applied = mix.wrench
        else:
            factor = 1.0 if rotor_thrust_factor is None else rotor_thrust_factor
            applied = self.mixer.wrench(speed * speed * factor)
        act = Actuation(speed, mix.saturated, float(applied[0]), applied[1:4])
        next_state = LoopState(
            state.step_index + 1,
            state.controller,
            state.estimator,
            speed,
            state.load_mass_estimate_kg,
            state.load_switched,
        )
        return act, next_state

    def world_step(
        self,
        q: np.ndarray,
        v: np.ndarray,
        command: Command,
        actuation: Actuation,
        dt_s: float,
        external_forces: tuple[ExternalForce, ...] = (),
        rotor_thrust_factor: np.ndarray | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Part 3: the plant advances ``dt_s`` [s] under the rotors, arm torques and forces."""
        if self._check_plant:
            return self._checked_plant_step(q, v, command, actuation, dt_s, external_forces,
                                            rotor_thrust_factor)  # fmt: skip
        return self.plant.step(
            q,
            v,
            PlantInput(
                actuation.rotor_speed_rad_s,
                command.arm_torque_Nm,
                external_forces,
                rotor_thrust_factor,
            ),
            dt_s,
        )

    def _checked_plant_step(self, q, v, command, actuation, dt_s, forces, factor):
        """A plant of yours steps; what it returns is checked
        (:func:`~quadmanip.interfaces.check_plant_step`)."""
        out = self.plant.step(
            q, v, PlantInput(actuation.rotor_speed_rad_s, command.arm_torque_Nm, forces, factor),
            dt_s,
        )  # fmt: skip
        layout = self._true_model.layout
        return check_plant_step(out, self.plant, layout.nq, layout.nv)

    # --------------------------------------------------------------------------- one step
    def check_step_arguments(
        self,
        state: LoopState,
        q: Any,
        v: Any,
        reference: Reference,
        dt_s: Any,
        external_forces: Any = (),
        rotor_thrust_factor: Any = None,
        measurement: Any = None,
    ) -> tuple[np.ndarray, np.ndarray, float, tuple[ExternalForce, ...], np.ndarray | None]:
        """The arguments of :meth:`step` checked and converted at the API boundary:
        ``(q, v, dt_s, external_forces, rotor_thrust_factor)``; raises :class:`StateError` /
        :class:`IntegrationError` naming a value the loop cannot take."""
        if not isinstance(state, LoopState):
            raise StateError(f"state must be a LoopState (from initial_state); got {state!r}")
        dt_s = check_time_step(dt_s)
        q, v = self._true_model.as_state(q, v)
        if not isinstance(reference, Reference):
            raise StateError(f"reference must be a LoopReference; got {reference!r}")
        try:
            val.array(
                "LoopReference.position_world_m", reference.position_world_m, (3,), StateError
            )
            val.array("LoopReference.arm_targets_rad", reference.arm_targets_rad, (3,), StateError)
            val.real("LoopReference.yaw_rad", reference.yaw_rad, "a finite angle [rad]", StateError)
        except StateError as exc:
            raise StateError(f"LoopReference must be finite: {exc}; got {reference!r}") from None
        if measurement is not None and not isinstance(measurement, Measurement):
            raise StateError(f"measurement must be a Measurement or None; got {measurement!r}")
        if rotor_thrust_factor is not None:
            rotor_thrust_factor = val.array(
                "rotor_thrust_factor", rotor_thrust_factor, (4,), StateError
            )
            if np.any(rotor_thrust_factor < 0.0) or np.any(rotor_thrust_factor > 1.0):
                raise StateError(
                    f"rotor_thrust_factor must lie in [0, 1] per rotor; got "
                    f"{rotor_thrust_factor.tolist()}"
                )
        if isinstance(external_forces, ExternalForce):
            external_forces = (external_forces,)
        forces = tuple(external_forces)
        for i, force in enumerate(forces):
            if not isinstance(force, ExternalForce):
                raise StateError(f"external_forces[{i}] must be an ExternalForce; got {force!r}")
        return q, v, dt_s, forces, rotor_thrust_factor

    def step(
        self,
        state: LoopState,
        q: np.ndarray,
        v: np.ndarray,
        reference: Reference,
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
            measurement: What the controllers read; ``None``: the loop's sensors.
        """
        q, v, dt_s, external_forces, rotor_thrust_factor = self.check_step_arguments(
            state, q, v, reference, dt_s, external_forces, rotor_thrust_factor, measurement
        )
        meas = self.sensors.measure(q, v) if measurement is None else measurement
        command, after_control = self.commands(state, meas, reference, dt_s)
        act, next_state = self.actuate(after_control, command, dt_s, rotor_thrust_factor)
        q_next, v_next = self.world_step(
            q, v, command, act, dt_s, external_forces, rotor_thrust_factor
        )
        values = self.log_values(state, command, act, dt_s)
        true_model = self._true_model
        s_true = true_model.arm_first_moment(q[true_model.layout.arm_q])
        values["first_moment_true_kg_m"] = s_true
        values["com_offset_true_m"] = s_true / true_model.arm_mass_kg
        values["gamma_arm_true_Nm"] = true_model.gamma_arm_from_first_moment(
            s_true, thrust_N=act.thrust_applied_N
        )
        values["load_mass_true_kg"] = true_model.load_mass_kg
        return q_next, v_next, next_state, StepLog(values)

    def log_values(
        self, state: LoopState, command: Command, act: Actuation, dt_s: float
    ) -> dict[str, Any]:
        """The recorded signals of one step (the controller's own ones by name)."""
        from .series import SERIES

        values: dict[str, Any] = {
            s.name: (np.zeros(s.shape, dtype=bool) if s.dtype is bool else np.full(s.shape, np.nan))
            for s in SERIES
        }
        values.update(
            time_s=state.step_index * dt_s,
            thrust_cmd_N=command.thrust_N,
            torque_cmd_Nm=command.torque_body_Nm,
            arm_torque_Nm=command.arm_torque_Nm,
            thrust_applied_N=act.thrust_applied_N,
            torque_applied_Nm=act.torque_applied_Nm,
            rotor_speed_rad_s=act.rotor_speed_rad_s,
            rotor_saturated=act.rotor_saturated,
            load_mass_estimate_kg=state.load_mass_estimate_kg,
            load_mass_estimate_unclipped_kg=self.unclipped_load_estimate(state),
        )
        values.update(zip(self.log_signals, command.log, strict=True))
        return values
