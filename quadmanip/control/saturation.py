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
    from ..kernels.control import saturate_rows

    x, level = np.broadcast_arrays(np.asarray(x, dtype=float), np.asarray(level, dtype=float))
    value, active = np.empty(x.size), np.empty(x.size)
    saturate_rows(np.ascontiguousarray(x.reshape(-1)), np.ascontiguousarray(level.reshape(-1)),
                  value, active)
    return Saturated(value.reshape(x.shape), (active != 0.0).reshape(x.shape))


def unit_saturation(x: np.ndarray) -> Saturated:
    """``σ_1(x)``: the unit saturation used by the position laws (README, difference 8)."""
    return saturate(x, 1.0)
