"""A closed loop of your components: what the engine flies for one vehicle.

::

    sensors ──► controller (+ load estimator) ──► Command (u [N], Γ [N·m], arm torques [N·m])
             ──► allocation (mixer) and motors ──► rotor speeds [rad/s]
             ──► plant: plant.step(q, v, PlantInput, dt) ──► (q, v)

:class:`ClosedLoop` names the parts and their settings, checked when it is built; it holds
no state and takes no step. :func:`quadmanip.simulate` (``loop=``) and
:func:`quadmanip.simulate_batch` (``loops=``) fly it on the engine (:mod:`quadmanip.engine`):
your controller, sensors and estimator called from Python each step, the mixer, motors,
events, recorder and stop rule compiled, and the plant step compiled when the plant is
Pinocchio's (:class:`~quadmanip.plant.Plant`), else your plant's own
(:func:`quadmanip.simulation.loop_flight`). To step a loop by hand, open a session on it
(:func:`quadmanip.simulation.open_session`).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .errors import ParameterError
from .interfaces import Controller, LoadEstimator, check_component, check_log_signals
from .rotors import ALLOCATION_METHODS, MotorLag
from .sensors import PerfectSensors

__all__ = ["ClosedLoop", "check_loop_plant"]


def check_loop_plant(plant: Any) -> Any:
    """``plant`` if its ``model`` is a :class:`~quadmanip.model.QuadManipModel` (the vehicle
    it steps) and its ``rotors`` a :class:`~quadmanip.params.RotorParams` (the mixer's
    coefficients), else an InterfaceError naming the plant and the value."""
    from .errors import InterfaceError
    from .model import QuadManipModel
    from .params import RotorParams

    who = type(plant).__qualname__
    if not isinstance(plant.model, QuadManipModel):
        raise InterfaceError(
            f"plant {who}.model must be a quadmanip.QuadManipModel (the vehicle it steps); got "
            f"{type(plant.model).__qualname__}")
    if not isinstance(plant.rotors, RotorParams):
        raise InterfaceError(
            f"plant {who}.rotors must be a quadmanip.params.RotorParams (the mixer's "
            f"coefficients); got {type(plant.rotors).__qualname__}")
    return plant


class ClosedLoop:
    """The parts of one vehicle's closed loop.

    Args:
        plant: The plant (its model holds the TRUE load); any
            :class:`~quadmanip.interfaces.PlantInterface`.
        controller: Any :class:`~quadmanip.interfaces.Controller` (its own model copy, the
            estimated load), e.g. :class:`quadmanip.control.PaperController`.
        estimator: Load estimator, or ``None`` (the estimate then stays at its initial value).
            Every new estimate is handed to the controller (``switch_load_estimate``).
        sensors: What the controller reads (default: perfect sensors on the plant's layout).
        allocation: Mixer method, one of :data:`quadmanip.rotors.ALLOCATION_METHODS`.
        motor_lag: First-order motor time constant [s] (or a :class:`MotorLag` whose time
            constant is used); ``None``: rotors follow their commands at once.

    Attributes:
        log_signals: The controller's declared series (checked:
            :func:`~quadmanip.interfaces.check_log_signals`).
        motor_time_constant_s: The motor lag [s], or ``None``.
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
        check_loop_plant(check_component(plant, "plant"))
        if estimator is not None:
            check_component(estimator, "estimator")
        if sensors is not None:
            check_component(sensors, "sensors")
        self.plant = plant
        self.controller = controller
        self.estimator = estimator
        self.sensors = sensors if sensors is not None else PerfectSensors(plant.model.layout)
        self.allocation = allocation
        tau = motor_lag.time_constant_s if isinstance(motor_lag, MotorLag) else motor_lag
        if tau is not None and (isinstance(tau, bool) or not isinstance(tau, (int, float))):
            raise ParameterError(f"motor_lag must be None or a time constant > 0 s; got {tau!r}")
        if tau is not None and not (np.isfinite(tau) and tau > 0):
            raise ParameterError(f"motor_lag must be None or a time constant > 0 s; got {tau!r}")
        self.motor_time_constant_s = tau
        self.log_signals = check_log_signals(controller)

    def __repr__(self) -> str:
        parts = [type(self.plant).__qualname__, type(self.controller).__qualname__]
        if self.estimator is not None:
            parts.append(type(self.estimator).__qualname__)
        return (f"ClosedLoop({', '.join(parts)}, sensors={type(self.sensors).__qualname__}, "
                f"allocation={self.allocation!r}, motor_lag={self.motor_time_constant_s!r})")
