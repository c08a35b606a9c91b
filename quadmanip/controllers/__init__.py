"""Controller variants on the :class:`~quadmanip.interfaces.Controller` interface, flown
through the same scenarios, plant and actuator limits (``quadmanip compare``).

* :mod:`.composed`: the paper's controller with pluggable feed-forward, observer and
  attitude law (the existing laws, called, never copied);
* :mod:`.dynamic_coupling`: the arm's reaction wrench from Pinocchio's RNEA;
* :mod:`.disturbance_observer`: a torque-bias observer;
* :mod:`.geometric`: Lee, Leok and McClamroch's SE(3) controller;
* :mod:`.variants`: the registry :data:`VARIANTS` (name → builder of ``(controller,
  estimator)``).
"""

from .composed import ComposedController, ComposedState, paper_attitude_law
from .disturbance_observer import ObserverState, TorqueObserver
from .dynamic_coupling import ArmReaction
from .geometric import GeometricController, GeometricGains, geometric_attitude_law
from .variants import (
    STIFF_ATTITUDE_GAINS,
    STIFF_POSITION_GAINS,
    VARIANTS,
    Variant,
    composite_inertia_body,
    online_estimator,
    window_estimator,
)

VARIANT_NAMES = tuple(VARIANTS)
"""Names of the registered variants."""

__all__ = [
    "ComposedController",
    "ComposedState",
    "paper_attitude_law",
    "ObserverState",
    "TorqueObserver",
    "ArmReaction",
    "GeometricController",
    "GeometricGains",
    "geometric_attitude_law",
    "STIFF_ATTITUDE_GAINS",
    "STIFF_POSITION_GAINS",
    "VARIANTS",
    "VARIANT_NAMES",
    "Variant",
    "composite_inertia_body",
    "online_estimator",
    "window_estimator",
]
