"""The saturation function σ_M of Definition 3.1 (paper eq. 19), vectorised.

``σ_M(s) = s`` if ``|s| < M``, ``sign(s) M`` otherwise. Levels broadcast against the input,
one level per component: ``saturate(x (..., 3), level (3,))``.

Every control law is written once, component by component, over a small backend of
elementary operations: :data:`SCALAR_OPS` (Python floats: the cheap single-state path) or
:data:`ARRAY_OPS` (numpy arrays: the batched path). Both run the same law code.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

__all__ = ["Saturated", "saturate", "unit_saturation", "SCALAR_OPS", "ARRAY_OPS"]


class Saturated(NamedTuple):
    """Result of :func:`saturate`.

    Attributes:
        value: ``σ_M(x)``, same shape as the broadcast of ``x`` and ``level``.
        active: True where ``|x| > M`` (the output differs from the input).
    """

    value: np.ndarray
    active: np.ndarray


def saturate(x: np.ndarray, level: np.ndarray | float) -> Saturated:
    """``σ_M(x)`` of Definition 3.1 per component, with ``M = level`` (> 0, broadcast)."""
    x = np.asarray(x, dtype=float)
    level = np.asarray(level, dtype=float)
    value = np.minimum(np.maximum(x, -level), level)
    return Saturated(value, np.abs(x) > level)


def unit_saturation(x: np.ndarray) -> Saturated:
    """``σ_1(x)``: the unit saturation used by the position laws (README, difference 8)."""
    return saturate(x, 1.0)


class _ScalarOps:
    """Elementary operations on Python floats: the single-state path of the control laws."""

    sqrt = staticmethod(math.sqrt)
    atan2 = staticmethod(math.atan2)
    sin = staticmethod(math.sin)
    cos = staticmethod(math.cos)

    @staticmethod
    def sat(x: float, level: float) -> tuple[float, bool]:
        """``(σ_M(x), active)``."""
        if x > level:
            return level, True
        if x < -level:
            return -level, True
        return x, False

    @staticmethod
    def select(cond: bool, a: float, b: float) -> float:
        return a if cond else b

    @staticmethod
    def lt(a: float, b: float) -> bool:
        return a < b

    @staticmethod
    def clamp(x: float, lo: float, hi: float) -> tuple[float, bool]:
        if x > hi:
            return hi, True
        if x < lo:
            return lo, True
        return x, False


class _ArrayOps:
    """The same operations on numpy arrays (broadcast): the batched path."""

    sqrt = staticmethod(np.sqrt)
    atan2 = staticmethod(np.arctan2)
    sin = staticmethod(np.sin)
    cos = staticmethod(np.cos)

    @staticmethod
    def sat(x: np.ndarray, level: float) -> tuple[np.ndarray, np.ndarray]:
        return np.minimum(np.maximum(x, -level), level), np.abs(x) > level

    @staticmethod
    def select(cond: np.ndarray, a, b) -> np.ndarray:
        return np.where(cond, a, b)

    @staticmethod
    def lt(a, b) -> np.ndarray:
        return np.less(a, b)

    @staticmethod
    def clamp(x: np.ndarray, lo: float, hi: float) -> tuple[np.ndarray, np.ndarray]:
        return np.minimum(np.maximum(x, lo), hi), (x < lo) | (x > hi)


SCALAR_OPS = _ScalarOps()
"""Backend of the control laws for one state (Python floats, no numpy call overhead)."""
ARRAY_OPS = _ArrayOps()
"""Backend of the control laws for a batch (numpy arrays, any leading shape)."""
