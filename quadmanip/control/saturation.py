"""The saturation function σ_M of Definition 3.1 (paper eq. 19), over arrays.

``σ_M(s) = s`` if ``|s| < M``, ``sign(s) M`` otherwise. Levels broadcast against the input,
one level per component: ``saturate(x (..., 3), level (3,))``.

The law itself is written once, on floats, in :func:`quadmanip.kernels.control.saturate`;
:func:`saturate` applies that kernel element by element (like every array form of
:mod:`quadmanip.control`: a loop over the kernel, never a second copy of the formula).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

__all__ = ["Saturated", "saturate", "unit_saturation"]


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
    from ..kernels.control import saturate as kernel

    x, level = np.broadcast_arrays(np.asarray(x, dtype=float), np.asarray(level, dtype=float))
    value, active = np.empty(x.shape), np.empty(x.shape, dtype=bool)
    for i, (xi, mi) in enumerate(zip(x.ravel().tolist(), level.ravel().tolist(), strict=True)):
        value.flat[i], active.flat[i] = kernel(xi, mi)
    return Saturated(value, active)


def unit_saturation(x: np.ndarray) -> Saturated:
    """``σ_1(x)``: the unit saturation used by the position laws (README, difference 8)."""
    return saturate(x, 1.0)
