"""Refactorings and faster paths reproduce the stored reference trajectories to 1e-12.

The references (``tests/reference/<scenario>.npz``) were written by
``tests/reference/make_reference.py`` from the built-in scenarios; they change only with a
deliberate change of behaviour, in a commit that says why. They cover the first 40 s of each
scenario (``make_reference.SPAN_S``), and the runs compared with them are cut there.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import quadmanip as qm

REFERENCE = Path(__file__).resolve().parent / "reference"
TOLERANCE = 1e-12
"""Largest accepted difference, relative to max(1, |reference|)."""


def _load(name: str) -> dict[str, np.ndarray]:
    path = REFERENCE / f"{name}.npz"
    if not path.is_file():
        pytest.fail(f"missing reference {path}: run tests/reference/make_reference.py")
    with np.load(path) as data:
        return {k: data[k] for k in data.files}


@pytest.mark.parametrize("name", qm.builtin_scenarios())
def test_trajectory_matches_the_reference(name):
    import importlib.util

    spec = importlib.util.spec_from_file_location("make_reference", REFERENCE / "make_reference.py")
    maker = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(maker)
    expected = _load(name)
    got = maker.reference_run(name)
    assert set(got) == set(expected)
    assert got["t_s"].shape == expected["t_s"].shape, "the run stopped at another time"
    np.testing.assert_array_equal(
        np.isnan(got["divergence_time_s"]), np.isnan(expected["divergence_time_s"])
    )
    for key, ref in expected.items():
        value = got[key]
        both_nan = np.isnan(value) & np.isnan(ref)
        diff = np.where(both_nan, 0.0, np.abs(value - ref) / np.maximum(1.0, np.abs(ref)))
        worst = float(np.max(diff, initial=0.0))
        assert worst <= TOLERANCE, f"{name}: {key} differs from the reference by {worst:.3g}"
