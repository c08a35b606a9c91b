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


def _run(est, times, thrust_N, quat_wxyz=quat.IDENTITY_WXYZ):
    state, estimates = est.initial_state(), []
    for t in times:
        state = est.update(state, t, thrust_N, _attitude(quat_wxyz))
        estimates.append(est.estimate(state))
    return estimates


def test_released_at_the_switch_time_and_not_between_window_and_switch():
    """The window [1, 2) s is averaged; nothing is released after it until the switch at 3 s,
    and the estimate is released on the sample AT the switch time."""
    m0, ml, g = 0.68, 0.11, 9.81
    est = ThrustAverageEstimator((1.0, 2.0), 3.0, m0, g)
    times = [k * 0.25 for k in range(17)]  # exact in binary: 0, 0.25, ..., 4
    estimates = _run(est, times, (m0 + ml) * g)
    for t, estimate in zip(times, estimates, strict=True):
        if t < 3.0:
            assert estimate is None, t
        else:
            assert estimate == pytest.approx(ml, rel=1e-12), t


def test_an_empty_window_releases_nothing():
    """Samples that all miss the window (coarser than it) leave no estimate to release."""
    est = ThrustAverageEstimator((1.1, 1.2), 2.0, 0.68, 9.81)
    assert _run(est, [k * 0.5 for k in range(9)], 0.79 * 9.81) == [None] * 9

