"""σ_M of Definition 3.1: identity inside, sign(s) M outside, per-component levels."""

from __future__ import annotations

import numpy as np

from quadmanip.control.saturation import saturate, unit_saturation


def test_definition_and_flags(rng):
    level = np.array([0.1, 1.0, 5.0])
    x = rng.normal(scale=3.0, size=(1000, 3))
    out = saturate(x, level)
    inside = np.abs(x) < level
    np.testing.assert_array_equal(out.value[inside], x[inside])
    np.testing.assert_array_equal(
        out.value[~inside], (np.sign(x) * np.broadcast_to(level, x.shape))[~inside]
    )
    np.testing.assert_array_equal(out.active, ~inside)
    assert np.all(np.abs(out.value) <= level)


def test_nondecreasing_and_continuous():
    s = np.linspace(-3.0, 3.0, 6001)
    y = unit_saturation(s).value
    assert np.all(np.diff(y) >= 0.0)
    assert np.max(np.abs(np.diff(y))) <= 1e-3 + 1e-12  # Lipschitz 1: no jump
