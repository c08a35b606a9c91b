"""The interface of load-mass estimators: explicit, frozen state passed in and returned."""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Any

from ..interfaces import Measurement

__all__ = ["LoadMassEstimator"]


class LoadMassEstimator(ABC):
    """Estimates the unknown load mass m_l [kg] from the flight controller's signals.

    Implementations hold only frozen parameters; their state is a small frozen dataclass
    created by :meth:`initial_state` and returned by :meth:`update`. The closed loop hands
    every new estimate to the controller, as often as :meth:`estimate` changes (an estimator
    may run for the whole flight).
    """

    @abstractmethod
    def initial_state(self) -> Any:
        """State before the first sample."""

    @abstractmethod
    def update(self, state: Any, t_s: float, thrust_N: float, measurement: Measurement) -> Any:
        """New state after the sample at time ``t_s`` [s] of the commanded collective thrust
        u [N] and the measurement the controller read at that step
        (:class:`quadmanip.interfaces.Measurement`: attitude, velocity, ...)."""

    @abstractmethod
    def estimate(self, state: Any) -> float | None:
        """The load mass estimate m̂_l [kg] once available (``None`` before)."""

    def unclipped_estimate(self, state: Any) -> float | None:
        """The estimate before any clip to a range of loads [kg], what the error of the
        estimate is measured from (recorded as ``load_mass_estimate_unclipped_kg``): it may be
        negative or above the range the controller is handed. ``None`` while :meth:`estimate`
        is ``None``, or when the estimator does not clip (this default): the error is then
        measured from :meth:`estimate`."""
        return None
