"""The interface of load-mass estimators: explicit, frozen state passed in and returned."""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Any

import numpy as np

__all__ = ["LoadMassEstimator"]


class LoadMassEstimator(ABC):
    """Estimates the unknown load mass m_l [kg] from the flight controller's signals.

    Implementations hold only frozen parameters; their state is a small frozen dataclass
    created by :meth:`initial_state` and returned by :meth:`update`.
    """

    @abstractmethod
    def initial_state(self) -> Any:
        """State before the first sample."""

    @abstractmethod
    def update(self, state: Any, t_s: float, thrust_N: float, quat_wxyz: np.ndarray) -> Any:
        """New state after the sample at time ``t_s`` [s] of the commanded collective thrust
        u [N] and the measured attitude ``(w, x, y, z)``."""

    @abstractmethod
    def estimate(self, state: Any) -> float | None:
        """The load mass estimate m̂_l [kg] once available (``None`` before)."""
