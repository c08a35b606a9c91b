"""The fault-aware allocation and arm routing of
:class:`quadmanip.controllers.fault_tolerant.FaultAwareController` (its module docstring), on
floats: called by it and by the engine's step (:func:`quadmanip.engine.paper_step.paper_control`).

``thrust_factor`` is the fraction of nominal thrust each of rotors 1..4 delivers (the oracle
fault flag: 1 healthy, 0 lost); rotor coefficients and numbering are those of
:mod:`quadmanip.kernels.rotors`.
"""

from __future__ import annotations

import math

from . import kernel
from .rotors import mixer_unclipped, mixer_wrench

__all__ = ["fault_aware_wrench", "fault_arm_yaw_target"]


@kernel
def fault_aware_wrench(wrench, thrust_factor, b, k, d):
    """The wrench ``(u [N], Γ1, Γ2, Γ3 [N·m])`` to hand the nominal mixer so that rotors
    with the given thrust factors produce ``wrench``: the squared speeds that give it at full
    health (:func:`~quadmanip.kernels.rotors.mixer_unclipped`), each divided by its rotor's
    factor, mapped back through the nominal mixer (:func:`~quadmanip.kernels.rotors.mixer_wrench`;
    the nominal mixer then asks each rotor for exactly those). ``wrench`` unchanged when there
    is nothing to compensate: all rotors healthy, or one lost (factor <= 0). Returns a
    4-tuple."""
    f = thrust_factor
    healthy = f[0] == 1.0 and f[1] == 1.0 and f[2] == 1.0 and f[3] == 1.0
    lost = f[0] <= 0.0 or f[1] <= 0.0 or f[2] <= 0.0 or f[3] <= 0.0
    if healthy or lost:
        return wrench[0], wrench[1], wrench[2], wrench[3]
    s = mixer_unclipped(wrench, b, k, d)
    return mixer_wrench((s[0] / f[0], s[1] / f[1], s[2] / f[2], s[3] / f[3]), b, k, d)


@kernel
def fault_arm_yaw_target(target_yaw_rad, measured_yaw_rad, thrust_factor, rotor_bearing_rad):
    """The arm's yaw target [rad] moved by whole turns (−1, 0, +1, staying within ±2π) so
    that its swing from the measured yaw [rad] sweeps over as few weakened rotors (factor
    < 1; their bearings [rad] about z_b, arm yaw 0 along +x_b) as possible, the shorter swing
    among equals (cost: 10 per rotor crossed + the swing [rad]). ``target_yaw_rad`` unchanged
    when every rotor is healthy."""
    f = thrust_factor
    if not (f[0] < 1.0 or f[1] < 1.0 or f[2] < 1.0 or f[3] < 1.0):
        return target_yaw_rad
    now = measured_yaw_rad
    best, best_cost = target_yaw_rad, math.inf
    for turns in (-1.0, 0.0, 1.0):
        cand = target_yaw_rad + 2.0 * math.pi * turns
        if abs(cand) > 2.0 * math.pi:
            continue
        lo, hi = min(now, cand), max(now, cand)
        crosses = 0.0
        for j in range(4):
            if f[j] < 1.0:
                for n in (-2.0, -1.0, 0.0, 1.0, 2.0):
                    if lo < rotor_bearing_rad[j] + 2.0 * math.pi * n < hi:
                        crosses += 1.0
        cost = crosses * 10.0 + abs(cand - now)
        if cost < best_cost:
            best, best_cost = cand, cost
    return best
