"""Small validators shared by the frozen parameter dataclasses (raise, never assert)."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from .errors import ParameterError


def finite(owner: str, name: str, value: float) -> float:
    """Return ``value`` as float, or raise if it is not a finite number."""
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ParameterError(f"{owner}.{name} must be a finite number; got {value!r}") from None
    if not math.isfinite(x):
        raise ParameterError(f"{owner}.{name} must be a finite number; got {value!r}")
    return x


def positive(owner: str, name: str, value: float, unit: str = "") -> float:
    """Return ``value`` as float, or raise if it is not finite and > 0."""
    x = finite(owner, name, value)
    if x <= 0.0:
        raise ParameterError(f"{owner}.{name} must be > 0 {unit}; got {value!r}".rstrip())
    return x


def non_negative(owner: str, name: str, value: float, unit: str = "") -> float:
    """Return ``value`` as float, or raise if it is not finite and >= 0."""
    x = finite(owner, name, value)
    if x < 0.0:
        raise ParameterError(f"{owner}.{name} must be >= 0 {unit}; got {value!r}".rstrip())
    return x


def vector(owner: str, name: str, value: Sequence[float], size: int = 3) -> tuple[float, ...]:
    """Return ``value`` as a tuple of ``size`` finite floats, or raise."""
    arr = np.asarray(value, dtype=float) if np.ndim(value) else None
    if arr is None or arr.shape != (size,):
        raise ParameterError(f"{owner}.{name} must have {size} components; got {value!r}")
    if not np.all(np.isfinite(arr)):
        raise ParameterError(f"{owner}.{name} must be finite; got {value!r}")
    return tuple(float(x) for x in arr)


def positive_vector(owner: str, name: str, value: Sequence[float], size: int = 3):
    """Return ``value`` as a tuple of ``size`` floats that are all > 0, or raise."""
    out = vector(owner, name, value, size)
    if min(out) <= 0.0:
        raise ParameterError(f"{owner}.{name} must have all components > 0; got {value!r}")
    return out


def principal_inertia(owner: str, name: str, value: Sequence[float]) -> tuple[float, ...]:
    """Principal moments [kg·m²]: all > 0 and obeying the triangle inequality."""
    i = positive_vector(owner, name, value)
    a, b, c = i
    if a + b < c or b + c < a or a + c < b:
        raise ParameterError(
            f"{owner}.{name} = {value!r} is not a physical inertia: principal moments must obey "
            "the triangle inequality Ixx + Iyy >= Izz (and its permutations)"
        )
    return i
