"""The ground screen: whether a step can reach the ground (one copy, used by the engine's
compiled step and by :meth:`quadmanip.contact.GroundContact.may_touch`)."""

from __future__ import annotations

from . import kernel

__all__ = ["near_ground"]


@kernel
def near_ground(q, v, ground_ceiling_m, h):
    """True when a step of ``h`` [s] from ``(q, v)`` (free flyer) may reach the ground: the
    base height less the distance it travels at its speed is at most ``ground_ceiling_m``
    (the ground's height plus the vehicle's reach and a margin,
    :attr:`quadmanip.contact.GroundContact.ceiling_m`; -inf: no ground)."""
    speed = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]) ** 0.5
    return q[2] - speed * h <= ground_ceiling_m
