"""The error of a malformed sweep: :class:`SweepError`, raised by every module of
:mod:`quadmanip.sweep` (a :class:`~quadmanip.errors.QuadmanipError` and a ``ValueError``)."""

from __future__ import annotations

from ..errors import QuadmanipError

__all__ = ["SweepError"]


class SweepError(QuadmanipError, ValueError):
    """A sweep specification is malformed (unknown parameter, distribution, metric, ...)."""
