"""Shared fixtures: a fresh model per test (load changes are local) and a seeded RNG; the
``slow`` marker.

``pytest -m "not slow"`` is the quick subset (README, step 2): it leaves out the modules and
tests listed in :data:`SLOW`, which fly whole 40 s scenarios, sweeps and comparisons, start
subprocesses that fly, execute the notebooks and the README, or drive headless Chromium.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest

from quadmanip import QuadManipModel

SLOW = {
    "test_bench.py": "quadmanip bench --quick (every figure, shortened)",
    "test_browser.py": "headless Chromium on the paper's animation",
    "test_compare.py": "controller comparisons over several scenarios",
    "test_crosscheck_mujoco.py": "20 s of the paper scenario on Pinocchio and MuJoCo",
    "test_determinism.py": "noisy flights in two processes",
    "test_engine.py": "every built-in scenario on the engine and on the per-component loop",
    "test_fast_path.py": "every fault scenario on both kernel paths",
    "test_ground.py": "drops, rests and the take-off-and-land scenario on the ground",
    "test_kernels_paths.py": "fresh processes that compile or load the kernels",
    "test_live_viewer.py": "a live Meshcat run watched in headless Chromium",
    "test_load_scenarios.py": "50 s flights with loads between the bounds",
    "test_notebooks.py": "the three notebooks executed",
    "test_readme.py": "the README's code blocks run as written (a fresh venv)",
    "test_reference_trajectories.py": "whole scenarios against stored trajectories",
    "test_studies.py": "the shipped studies flown",
    "test_sweep.py": "sweeps on processes and a Dask cluster",
}
"""Test modules (file name: why) marked ``slow``."""


def pytest_collection_modifyitems(config, items):
    for item in items:
        if item.path.name in SLOW:
            item.add_marker(pytest.mark.slow)


def _unit_quaternion(rng: np.random.Generator) -> np.ndarray:
    q = rng.normal(size=4)
    return q / np.linalg.norm(q)


@pytest.fixture
def rng() -> np.random.Generator:
    """A seeded generator: every test draws the same random cases at every run."""
    return np.random.default_rng(20140901)


@pytest.fixture
def model() -> QuadManipModel:
    """The default vehicle (default parameters), free-flyer root, own Pinocchio model."""
    return QuadManipModel.from_params()


@pytest.fixture
def pivot_model() -> QuadManipModel:
    """The default vehicle on a spherical joint at O (gimbal bench)."""
    return QuadManipModel.from_params(root="pivot")


@pytest.fixture
def unit_quaternion() -> Callable[[np.random.Generator], np.ndarray]:
    """Draw a uniformly distributed unit quaternion (w, x, y, z)."""
    return _unit_quaternion


@pytest.fixture
def random_state() -> Callable[..., tuple[np.ndarray, np.ndarray]]:
    """Draw ``(q, v)`` for a model: random pose, arm angles and velocities."""

    def draw(
        model: QuadManipModel, rng: np.random.Generator, speed: float = 1.0
    ) -> tuple[np.ndarray, np.ndarray]:
        lay = model.layout
        position = rng.uniform(-1.0, 1.0, 3) if lay.root == "free_flyer" else np.zeros(3)
        q = model.configuration(position, _unit_quaternion(rng), rng.uniform(-2.0, 2.0, 3))
        v = speed * rng.normal(size=lay.nv)
        return q, v

    return draw
