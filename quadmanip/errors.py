"""One exception root for quadmanip, with specific subclasses.

Every message says what was wrong, the value received and what is accepted.
"""

from __future__ import annotations

__all__ = [
    "QuadmanipError",
    "ParameterError",
    "ModelError",
    "StateError",
    "ScenarioError",
    "OutputError",
    "IntegrationError",
    "InterfaceError",
    "Cancelled",
]


class QuadmanipError(Exception):
    """Root of every error raised by quadmanip on purpose."""


class ParameterError(QuadmanipError, ValueError):
    """A physical parameter or gain is invalid (non-finite, non-positive, out of range)."""


class ModelError(QuadmanipError, ValueError):
    """A URDF or Pinocchio model does not have the structure quadmanip needs."""


class StateError(QuadmanipError, ValueError):
    """A state or input vector is malformed (wrong size, non-finite, non-unit quaternion)."""


class ScenarioError(QuadmanipError, ValueError):
    """A scenario (built-in or TOML file) is malformed or physically impossible."""


class OutputError(QuadmanipError, OSError):
    """An output location cannot be written."""


class IntegrationError(QuadmanipError, ValueError):
    """An integrator setting (method, time step) is not accepted, or a step's result is not
    finite (the dynamics overflowed: the message names the parts of the state that did)."""


class InterfaceError(QuadmanipError, TypeError):
    """A component of yours (controller, plant, sensors, estimator, event) lacks a method of
    its interface or returned a value of the wrong kind, shape or range: the message names
    the component, the method, the value and what is accepted. A run never turns it into a
    divergence diagnostic."""


class Cancelled(QuadmanipError):
    """A run was stopped from outside before its end: a shard of a batch flown in threads
    whose sibling failed or was interrupted (its results are not returned)."""
