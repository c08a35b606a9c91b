"""Load-mass estimators behind one small interface."""

from .base import LoadMassEstimator
from .thrust_average import ThrustAverageEstimator, ThrustAverageState

__all__ = ["LoadMassEstimator", "ThrustAverageEstimator", "ThrustAverageState"]
