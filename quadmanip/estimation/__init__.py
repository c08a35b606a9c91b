"""Load-mass estimators behind one small interface."""

from .base import LoadMassEstimator
from .online import OnlineEstimatorState, OnlineLoadEstimator
from .thrust_average import ThrustAverageEstimator, ThrustAverageState

__all__ = [
    "LoadMassEstimator",
    "OnlineEstimatorState",
    "OnlineLoadEstimator",
    "ThrustAverageEstimator",
    "ThrustAverageState",
]
