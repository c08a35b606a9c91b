"""Shared fixtures: a fresh model per test (load changes are local) and a seeded RNG."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest

from quadmanip import QuadManipModel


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
