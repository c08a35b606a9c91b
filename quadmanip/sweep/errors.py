"""The error of a malformed sweep, :class:`SweepError` (a
:class:`~quadmanip.errors.QuadmanipError` and a ``ValueError``), shared by the modules of
:mod:`quadmanip.sweep`."""

from __future__ import annotations

from ..errors import QuadmanipError

__all__ = ["SweepError"]


class SweepError(QuadmanipError, ValueError):
    """A sweep specification is malformed (unknown parameter, distribution, metric, ...)."""
