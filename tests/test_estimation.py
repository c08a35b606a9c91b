"""Thrust-average load estimator (README, difference 10)."""

from __future__ import annotations

import numpy as np
import pytest

from quadmanip import quaternion as quat
from quadmanip.errors import ParameterError
from quadmanip.estimation import ThrustAverageEstimator
from quadmanip.interfaces import Measurement


def _attitude(quat_wxyz) -> Measurement:
    """A measurement at rest at the origin with the given attitude."""
    zero = np.zeros(3)
    return Measurement(zero, zero, np.asarray(quat_wxyz, dtype=float), zero, zero, zero)


def test_estimate_from_tilted_settled_thrust(rng):
    m0, ml, g = 0.68, 0.11, 9.81
    est = ThrustAverageEstimator((6.0, 10.0), 10.0, m0, g)
    state = est.initial_state()
    tilt = quat.from_axis_angle(np.array([1.0, 1.0, 0.0]), 0.2)
    dt = 1e-3
    for k in range(int(12.0 / dt)):
        t = k * dt
        # u (R e3)·e3 = mT g plus a zero-mean oscillation; before the window: nonsense.
        u = (m0 + ml) * g / np.cos(0.2) * (1 + 0.01 * np.sin(2 * np.pi * t)) if t > 5 else 3.0
        state = est.update(state, t, u, _attitude(tilt))
        if t < 10.0:
            assert est.estimate(state) is None
    assert est.estimate(state) == pytest.approx(ml, rel=1e-4)


def test_estimate_is_clamped_at_zero():
    est = ThrustAverageEstimator((0.0, 1.0), 1.0, 0.68, 9.81)
    state = est.initial_state()
    for k in range(1100):
        state = est.update(state, k * 1e-3, 0.5 * 0.68 * 9.81, _attitude(quat.IDENTITY_WXYZ))
    assert est.estimate(state) == 0.0


def test_validation():
    with pytest.raises(ParameterError, match="window"):
        ThrustAverageEstimator((5.0, 4.0), 10.0, 0.68)
    with pytest.raises(ParameterError, match="switch_time_s"):
        ThrustAverageEstimator((6.0, 10.0), 9.0, 0.68)
