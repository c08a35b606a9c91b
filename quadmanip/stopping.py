"""The one stop rule of the runner (:func:`stop_cause`), shared by :mod:`quadmanip.engine`,
:mod:`quadmanip.results` (:func:`~quadmanip.results.divergence_cause`) and
:mod:`quadmanip.simulation` (which re-exports it).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from .scenario import Scenario
    from .series import SeriesLayout

__all__ = ["stop_cause"]


def stop_cause(
    scenario: Scenario, layout: SeriesLayout, t_s: float, q, v, reference_position_world_m,
    contact=None,
) -> str | None:
    """Why the state ``(q, v)`` at ``t_s`` [s] counts as diverged, or ``None``: a non-finite
    value; a crash on the ground (``contact``, the plant's
    :class:`~quadmanip.contact.GroundContact`, if any: a rotor or the frame touching it, or
    a point hitting it faster than ``scenario.ground.crash_speed_m_s``); a tilt of z_b from
    world z above ``scenario.max_tilt_deg``; a distance from the reference position above
    ``scenario.max_distance_m`` (free flyer only); a base rate |ω| (body frame, ω_z
    included) above ``scenario.max_body_rate_rad_s``. The engine's compiled screen
    (:func:`quadmanip.engine.paper_step.stop_screen`) flags the same states but the crash."""
    if not (math.isfinite(float(q.sum())) and math.isfinite(float(v.sum()))):
        return f"non-finite state at t = {t_s:.6g} s"
    if contact is not None and contact.may_touch(q, v, 0.0):
        crash = contact.crash(q, v)
        if crash is not None:
            return f"{crash} at t = {t_s:.6g} s"
    x, y, z, w = q[layout.slice("base_quat_xyzw")].tolist()
    # R[2, 2] = 1 - 2 (x² + y²) for a unit quaternion; normalised in case it is not.
    r22 = 1.0 - 2.0 * (x * x + y * y) / max(x * x + y * y + z * z + w * w, 1e-300)
    tilt = math.degrees(math.acos(min(1.0, max(-1.0, r22))))
    if tilt > scenario.max_tilt_deg:
        return f"tilt {tilt:.4g} deg > max_tilt_deg = {scenario.max_tilt_deg:g} at t = {t_s:.6g} s"
    pos = q[layout.slice("base_position")]
    if pos.size == 3:
        dist = math.dist(pos.tolist(), list(reference_position_world_m))
        if dist > scenario.max_distance_m:
            return (
                f"distance {dist:.4g} m from the reference > max_distance_m = "
                f"{scenario.max_distance_m:g} at t = {t_s:.6g} s"
            )
    wx, wy, wz = v[layout.slice("base_angular_velocity")].tolist()
    rate = math.sqrt(wx * wx + wy * wy + wz * wz)
    if rate > scenario.max_body_rate_rad_s:
        return (
            f"body rate |ω| {rate:.6g} rad/s (ω_z {wz:.6g}) > max_body_rate_rad_s = "
            f"{scenario.max_body_rate_rad_s:g} at t = {t_s:.6g} s"
        )
    return None
