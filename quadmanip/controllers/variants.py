"""The controller variants, each a builder ``(scenario, model, params, config) ->
(controller, estimator)`` registered by name in :data:`VARIANTS`.

Every variant flies the same plant with the same actuator limits (rotor speeds, the thrust
range, the outer torque levels M_i2 of the paper's gains) and the same arm servo; they differ
only in the flight law, the feed-forward and the load estimator. ``certified`` says whether
its attitude and position gains pass ``quadmanip check-gains`` (Theorem 3.2 and the position
chains) and whether the theorem's argument covers the law (see each module's docstring).
A variant may fly with its own rotor allocation (:attr:`Variant.allocation`: the same rotors
and limits, another priority when they saturate); the others use the scenario's. Variants with
the online estimator run it for the whole flight whatever the scenario's ``estimate_load``
(which switches the paper's window estimator).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from ..control.arm_servo import ArmServo
from ..control.attitude import AttitudeGains
from ..control.flight import FlightController
from ..control.paper import PaperController
from ..control.position import AxisGains, PositionGains
from ..estimation.online import OnlineLoadEstimator
from ..estimation.thrust_average import ThrustAverageEstimator
from ..load_dependent import LoadDependentModel
from ..model import QuadManipModel
from .composed import ComposedController
from .disturbance_observer import TorqueObserver
from .dynamic_coupling import ArmReaction
from .fault_tolerant import FaultAwareController, FrozenAfterFault
from .geometric import GeometricController, GeometricGains

__all__ = [
    "Builder",
    "Variant",
    "VARIANTS",
    "STIFF_ATTITUDE_GAINS",
    "STIFF_POSITION_GAINS",
    "YAW_LAST_ATTITUDE_GAINS",
    "window_estimator",
    "online_estimator",
    "composite_inertia_body",
]

Builder = Callable[[Any, QuadManipModel, Any, Any], tuple[Any, Any]]
"""``builder(scenario, model, params, config) -> (controller, estimator or None)``."""

STIFF_ATTITUDE_GAINS = AttitudeGains(
    lambda_=(0.10, 0.10, 0.06),
    rho=(20.0, 20.0, 12.0),
    inner_limit_Nm=(0.30, 0.30, 0.15),
    outer_limit_Nm=(0.4053, 0.4053, 0.154),
)
"""Eq. (20) with κ = λρ = 2.0 N·m on roll and pitch and 0.72 N·m on yaw, about 40× and 14×
the paper's 0.05 N·m (Theorem 3.2 needs one common κ ≤ 0.051 with the paper's bounds):
uncertified. The same outer levels M_i2 (the torque bounds)."""

STIFF_POSITION_GAINS = PositionGains(
    AxisGains(2.0, 0.9, 0.6, 2.0),
    AxisGains(2.0, 0.9, 0.6, 2.0),
    AxisGains(3.0, 1.5, 1.0, 7.0),
)
"""Nested chains with ``a1 > a2 + a3``, ``a2 > a3`` (certified form) and the paper's r̄."""


YAW_LAST_ATTITUDE_GAINS = replace(
    STIFF_ATTITUDE_GAINS, inner_limit_Nm=(0.30, 0.30, 0.009), outer_limit_Nm=(0.4053, 0.4053, 0.01)
)
""":data:`STIFF_ATTITUDE_GAINS` with the yaw torque capped at 0.01 N·m (of the 0.154 N·m
allowed): the rotors' speed differences then go to roll, pitch and thrust, and the heading is
given up when they cannot deliver all four (a rotor that lost thrust). Uncertified."""


@dataclass(frozen=True)
class Variant:
    """A registered variant.

    Attributes:
        name: Registry key (``controller = "NAME"`` in a scenario file).
        summary: One line: what differs from the paper's controller.
        certified: What ``check-gains`` says of its gains and whether the theorem covers it.
        build: The builder.
        allocation: The rotor allocation the variant flies with (a mixer of
            :data:`quadmanip.rotors.ALLOCATION_METHODS`, the same rotor limits), or ``None``:
            the scenario's ``allocation``.
        spins: The variant spins about the body z axis on purpose (e.g. a relaxed-hover
            spin after a rotor loss): :func:`quadmanip.survival.survival` then asks its spin
            rate |ω_z| to be steady instead of small (none of the registered variants does).
    """

    name: str
    summary: str
    certified: str
    build: Builder
    allocation: str | None = None
    spins: bool = False


def window_estimator(scenario, mass_without_load_kg: float, gravity_m_s2: float):
    """The paper's window estimator of ``scenario`` (``None`` if it estimates no load)."""
    if not scenario.estimate_load:
        return None
    return ThrustAverageEstimator(
        (scenario.estimator_window_start_s, scenario.estimator_window_end_s),
        scenario.switch_time_s,
        mass_without_load_kg,
        gravity_m_s2,
    )


def online_estimator(mass_without_load_kg: float, gravity_m_s2: float, config) -> Any:
    """The online RLS estimator, for the whole flight (whatever the scenario's
    ``estimate_load``, which configures the paper's window estimator). Its estimate is
    clipped to the load range the gains are certified for (``config.certified_load_range_kg``;
    0.5 kg when ``None``): a thrust the rotors do not deliver (a rotor fault, saturation) looks
    like mass to it, and the clip keeps that from feeding back into more thrust."""
    rng = config.certified_load_range_kg
    return OnlineLoadEstimator(
        mass_without_load_kg, gravity_m_s2, max_load_kg=0.5 if rng is None else max(rng[1], 1e-3)
    )


def composite_inertia_body(model: QuadManipModel, arm_angles_rad=(0.0, 0.0, 0.0)) -> np.ndarray:
    """Rotational inertia (3, 3) [kg·m²] of the vehicle about O, arm locked at
    ``arm_angles_rad`` and without load, base frame (the angular block of Pinocchio's mass
    matrix)."""
    vehicle = LoadDependentModel(model)
    q = model.configuration(np.zeros(3), (1.0, 0.0, 0.0, 0.0), arm_angles_rad)
    m = vehicle.mass_matrix(q, 0.0)
    ang = model.layout.base_angular_velocity
    return m[ang, ang]


def _gamma_form(scenario) -> str:
    return (
        "pivot" if getattr(scenario, "plant", "free_flyer") == "pivot" else scenario.gamma_arm_form
    )


def _flight(model, scenario, config, params, **overrides) -> FlightController:
    kwargs = dict(
        attitude_gains=config.attitude,
        position_gains=config.position,
        thrust_max_N=params.rotors.max_thrust_N,
        gamma_arm_form=_gamma_form(scenario),
        gamma_arm_feedforward=config.gamma_arm_feedforward,
    )
    kwargs.update(overrides)
    return FlightController(model, **kwargs)


def _servo(model, config) -> ArmServo:
    return ArmServo(model, config.arm_servo)


def _m0(model: QuadManipModel) -> float:
    return model.total_mass_kg - model.load_mass_kg


def _paper(scenario, model, params, config):
    controller = PaperController(_flight(model, scenario, config, params), _servo(model, config))
    return controller, window_estimator(scenario, _m0(model), model.gravity_m_s2)


def _no_feedforward(scenario, model, params, config):
    flight = _flight(model, scenario, config, params, gamma_arm_feedforward=False)
    controller = PaperController(flight, _servo(model, config))
    return controller, window_estimator(scenario, _m0(model), model.gravity_m_s2)


def _no_estimation(scenario, model, params, config):
    controller = PaperController(_flight(model, scenario, config, params), _servo(model, config))
    return controller, None


def _pivot_literal(scenario, model, params, config):
    flight = _flight(model, scenario, config, params, gamma_arm_form="pivot")
    controller = PaperController(flight, _servo(model, config))
    return controller, window_estimator(scenario, _m0(model), model.gravity_m_s2)


def _online_estimation(scenario, model, params, config):
    controller = PaperController(_flight(model, scenario, config, params), _servo(model, config))
    return controller, online_estimator(_m0(model), model.gravity_m_s2, config)


def _dynamic_coupling(scenario, model, params, config):
    controller = ComposedController(
        _flight(model, scenario, config, params), _servo(model, config), ArmReaction(model)
    )
    return controller, window_estimator(scenario, _m0(model), model.gravity_m_s2)


def _geometric(scenario, model, params, config):
    controller = GeometricController(
        _flight(model, scenario, config, params),
        _servo(model, config),
        GeometricGains(),
        composite_inertia_body(model),
    )
    return controller, window_estimator(scenario, _m0(model), model.gravity_m_s2)


def _observer(model) -> TorqueObserver:
    return TorqueObserver(composite_inertia_body(model))


def _disturbance_observer(scenario, model, params, config):
    controller = ComposedController(
        _flight(model, scenario, config, params),
        _servo(model, config),
        observer=_observer(model),
    )
    return controller, online_estimator(_m0(model), model.gravity_m_s2, config)


def _stiff_observer(scenario, model, params, config, attitude=STIFF_ATTITUDE_GAINS, yaw_max=0.12):
    flight = _flight(
        model,
        scenario,
        replace(config, attitude=attitude, position=STIFF_POSITION_GAINS),
        params,
    )
    observer = TorqueObserver(composite_inertia_body(model), 20.0, (0.3, 0.3, yaw_max))
    controller = ComposedController(flight, _servo(model, config), ArmReaction(model), observer)
    return controller, online_estimator(_m0(model), model.gravity_m_s2, config)


def _yaw_last(scenario, model, params, config):
    return _stiff_observer(scenario, model, params, config, YAW_LAST_ATTITUDE_GAINS, 0.001)


def _fault_aware(scenario, model, params, config):
    """``stiff_observer`` told which rotor lost how much thrust when (an oracle fault flag:
    the scenario's ``[[rotor_faults]]``; nothing is detected): the weakened rotor is asked for
    ``1/thrust_factor`` times its share, so the flight law's wrench, yaw included, is produced
    (:mod:`quadmanip.controllers.fault_tolerant`); the load estimate freezes at the first fault.
    A lost rotor (factor 0) is not compensated: with this vehicle's thrust margin no relaxed
    hover (Mueller & D'Andrea, ICRA 2014) stays inside the survival bounds
    (:func:`~quadmanip.controllers.fault_tolerant.relaxed_hover_equilibrium`)."""
    from ..rotors import Mixer

    controller, estimator = _stiff_observer(scenario, model, params, config)
    faults = tuple(scenario.rotor_faults)
    if faults and estimator is not None:
        estimator = FrozenAfterFault(estimator, min(f.time_s for f in faults))
    return FaultAwareController(controller, Mixer(params.rotors), faults), estimator


_CERTIFIED = "yes: the paper's gains (check-gains passes)"
VARIANTS: dict[str, Variant] = {
    v.name: v
    for v in (
        Variant(
            "paper",
            "the paper's controller: static Γ̂arm (free flight), window estimate",
            _CERTIFIED,
            _paper,
        ),
        Variant(
            "no_feedforward",
            "the paper's without the Γ̂arm feed-forward (Γ̂arm = 0)",
            "gains yes; the theorem assumes Γ̂arm",
            _no_feedforward,
        ),
        Variant(
            "no_estimation",
            "the paper's without load estimation (m̂l stays initial)",
            _CERTIFIED,
            _no_estimation,
        ),
        Variant(
            "pivot_literal",
            "eq. (9) literally: the pivot form of Γ̂arm on the flying plant",
            "gains yes, for the pivot form; wrong model in flight",
            _pivot_literal,
        ),
        Variant(
            "online_estimation",
            "the paper's with the online RLS load estimator",
            _CERTIFIED + "; the estimate changes in flight",
            _online_estimation,
        ),
        Variant(
            "dynamic_coupling",
            "the paper's + the arm's reaction wrench (RNEA, planned accelerations) fed forward",
            _CERTIFIED + "; feed-forward inside σ_M2",
            _dynamic_coupling,
        ),
        Variant(
            "geometric",
            "Lee-Leok-McClamroch SE(3) law, same limits, Γ̂arm and estimate",
            "no (their proof: no saturation, exact Γarm)",
            _geometric,
        ),
        Variant(
            "disturbance_observer",
            "the paper's + a torque-bias observer in the Γ̂arm slot + online estimate",
            _CERTIFIED + "; cascade with the observer (docstring)",
            _disturbance_observer,
        ),
        Variant(
            "stiff_observer",
            "stiffer eq. (20) and chains + reaction wrench + torque observer + online "
            "estimate; attitude-first allocation",
            "no: κ = 2.0 > 0.051 (uncertified)",
            _stiff_observer,
            "attitude_first",
        ),
        Variant(
            "yaw_last",
            "stiff_observer with the yaw torque capped at 0.01 N·m: the heading is given up "
            "for thrust and roll/pitch when the rotors cannot deliver all four",
            "no: κ = 2.0 > 0.051 (uncertified)",
            _yaw_last,
            "attitude_first",
        ),
        Variant(
            "fault_aware",
            "stiff_observer told of the rotor faults (oracle flag): the weakened rotor's "
            "share is divided by its thrust factor, arm swings routed round it, yaw held; "
            "estimate frozen",
            "no: κ = 2.0 > 0.051 (uncertified)",
            _fault_aware,
            "attitude_first",
        ),
    )
}
"""The registered variants by name (in the order of the comparison tables)."""
