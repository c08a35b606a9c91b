"""Small validators shared by the frozen parameter dataclasses and the API boundary (raise,
never assert).

A "real number" here is an ``int``/``float``/NumPy real scalar (or a 0-d real array), never a
``bool`` or a string: ``True`` is not a mass and ``"0.1"`` is not a number.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Sequence
from typing import Any

import numpy as np

from .errors import ParameterError, QuadmanipError

__all__ = [
    "is_real",
    "real",
    "finite",
    "positive",
    "non_negative",
    "vector",
    "positive_vector",
    "principal_inertia",
    "array",
]


def is_real(value: Any) -> bool:
    """True for an int, float or NumPy real scalar / 0-d real array; False for bool, str..."""
    if isinstance(value, (bool, np.bool_)):
        return False
    if isinstance(value, numbers.Real):
        return True
    return isinstance(value, np.ndarray) and value.ndim == 0 and value.dtype.kind in "iuf"


def real(
    what: str,
    value: Any,
    accepted: str = "a finite number",
    error: type[QuadmanipError] = ParameterError,
) -> float:
    """``value`` as a finite float, or raise ``error`` naming ``what``, the value, its type
    and ``accepted`` (strings, bools, None, sequences and NaN/inf are refused)."""
    if not is_real(value):
        raise error(f"{what} must be {accepted}; got {value!r} ({type(value).__name__})")
    try:
        x = float(value)
    except OverflowError:  # an int beyond the float range
        x = math.inf
    if not math.isfinite(x):
        raise error(f"{what} must be {accepted}; got {value!r}")
    return x


def finite(owner: str, name: str, value: float) -> float:
    """Return ``value`` as float, or raise if it is not a finite real number (bools and
    strings are refused)."""
    if not is_real(value):
        raise ParameterError(
            f"{owner}.{name} must be a finite number; got {value!r} ({type(value).__name__})"
        )
    try:
        x = float(value)
    except OverflowError:  # an int beyond the float range
        x = math.inf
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


def _ndim(value: Any) -> int:
    """``np.ndim`` that answers -1 for a ragged nesting instead of raising."""
    try:
        return int(np.ndim(value))
    except (ValueError, TypeError):
        return -1


def vector(owner: str, name: str, value: Sequence[float], size: int = 3) -> tuple[float, ...]:
    """Return ``value`` as a tuple of ``size`` finite floats, or raise (strings, bools,
    nested lists and wrong lengths are refused)."""
    arr = None
    if not isinstance(value, (str, bytes, dict)) and _ndim(value) == 1:
        items = list(value)
        if all(is_real(x) for x in items):
            try:
                arr = np.array([float(x) for x in items])
            except OverflowError:  # an int beyond the float range
                arr = np.full(len(items), math.inf)
    if arr is None or arr.shape != (size,):
        raise ParameterError(
            f"{owner}.{name} must have {size} components (finite numbers); got {value!r}"
        )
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


_F64 = np.dtype(np.float64)


def array(
    what: str,
    value: Any,
    shape: tuple[int, ...],
    error: type[QuadmanipError] = ParameterError,
    unit: str = "",
    check_finite: bool = True,
) -> np.ndarray:
    """``value`` as a float64 array of ``shape``: an ndarray or a (nested) list/tuple of real
    numbers; strings, bools, None, ragged nestings and wrong shapes raise ``error`` naming
    ``what``, the value and the accepted shape. A float64 ndarray of the right shape is
    returned as is (the hot path: no copy); ``check_finite`` also refuses NaN/inf."""
    if value.__class__ is np.ndarray and value.dtype is _F64 and value.shape == shape:
        arr = value
    else:
        arr = None
        if not isinstance(value, (str, bytes, dict)) and value is not None:
            try:
                arr = np.asarray(value)
            except (ValueError, TypeError):
                arr = None
        if arr is None or arr.dtype.kind not in "iuf" or arr.shape != shape:
            kind = type(value).__name__
            got_shape = f", shape {arr.shape}" if arr is not None and arr.ndim else ""
            raise error(
                f"{what} must be an array of shape {shape} of real numbers{unit and ' ' + unit}"
                f"; got {_short_repr(value)} ({kind}{got_shape})"
            )
        arr = arr.astype(float)
    if check_finite and not np.all(np.isfinite(arr)):
        raise error(f"{what} must be finite{unit and ' ' + unit}; got {_short_repr(arr)}")
    return arr


def _short_repr(value: Any, limit: int = 120) -> str:
    text = repr(value.tolist() if isinstance(value, np.ndarray) else value)
    return text if len(text) <= limit else text[: limit - 3] + "..."
