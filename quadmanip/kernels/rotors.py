"""Rotor kernels: the "+" mixer (``clip`` and ``attitude_first``), the wrench of rotor speeds,
the rotors' momentum and the first-order motor lag (:mod:`quadmanip.rotors`).

Layout, numbering and spins are those of :mod:`quadmanip.rotors`: with thrust coefficient b
[N·s²], drag coefficient k [N·m·s²] and arm length d [m], the squared speeds s² [rad²/s²]
give ``u = b Σ s²``, ``Γ1 = d b (s2² − s4²)``, ``Γ2 = d b (s1² − s3²)``,
``Γ3 = k (s1² − s2² + s3² − s4²)`` (body frame).
"""

from __future__ import annotations

import math

from . import kernel

__all__ = [
    "mixer_wrench",
    "mixer_unclipped",
    "mixer_attitude_first",
    "mixer_allocate",
    "rotor_momentum",
    "motor_lag_step",
]


@kernel
def mixer_wrench(speed_sq_rad2_s2, b, k, d):
    """``(u [N], Γ1, Γ2, Γ3 [N·m])`` of squared rotor speeds (thrust and drag only)."""
    sq = speed_sq_rad2_s2
    s1, s2, s3, s4 = sq[0], sq[1], sq[2], sq[3]
    db = d * b
    return (
        b * s1 + b * s2 + b * s3 + b * s4,
        db * s2 - db * s4,
        db * s1 - db * s3,
        k * s1 - k * s2 + k * s3 - k * s4,
    )


@kernel
def mixer_unclipped(wrench, b, k, d):
    """Squared speeds that produce ``wrench = (u, Γ1, Γ2, Γ3)`` exactly (possibly infeasible)."""
    u, g1, g2, g3 = wrench[0], wrench[1], wrench[2], wrench[3]
    mean = u / (4.0 * b)
    roll = g1 / (2.0 * d * b)
    pitch = g2 / (2.0 * d * b)
    yaw = g3 / (4.0 * k)
    return (mean + pitch + yaw, mean + roll - yaw, mean - pitch + yaw, mean - roll - yaw)


@kernel
def _clip(x, lo, hi):
    return min(max(x, lo), hi)


@kernel
def mixer_attitude_first(wrench, b, k, d, speed_sq_max):
    """Prioritised allocation: roll/pitch, then yaw, then collective thrust (README,
    difference 7; ``Mixer._attitude_first``). Returns the squared speeds (4-tuple)."""
    u, g1, g2, g3 = wrench[0], wrench[1], wrench[2], wrench[3]
    smax = speed_sq_max
    diff13, diff24 = g2 / (d * b), g1 / (d * b)
    scale = min(1.0, smax / max(abs(diff13), abs(diff24), 1e-300))
    diff13, diff24 = diff13 * scale, diff24 * scale
    lo13, hi13 = abs(diff13) / 2.0, smax - abs(diff13) / 2.0
    lo24, hi24 = abs(diff24) / 2.0, smax - abs(diff24) / 2.0
    yaw_diff = _clip(g3 / (2.0 * k), lo13 - hi24, hi13 - lo24)
    lo_sum = max(2.0 * lo13 - yaw_diff, 2.0 * lo24 + yaw_diff)
    hi_sum = min(2.0 * hi13 - yaw_diff, 2.0 * hi24 + yaw_diff)
    total = _clip(u / (2.0 * b), lo_sum, hi_sum)
    m13, m24 = (total + yaw_diff) / 2.0, (total - yaw_diff) / 2.0
    return (m13 + diff13 / 2.0, m24 + diff24 / 2.0, m13 - diff13 / 2.0, m24 - diff24 / 2.0)


@kernel
def mixer_allocate(wrench, b, k, d, speed_sq_max, attitude_first):
    """Rotor speeds for a demanded ``(u [N], Γ1, Γ2, Γ3 [N·m])`` (``Mixer.allocate``).

    ``attitude_first``: False for the ``clip`` method, True for ``attitude_first``.
    Returns ``(speed_sq_rad2_s2, speed_rad_s, wrench, saturated)``: 4-tuples of the squared
    speeds within ``[0, s_max²]``, the speeds, the wrench these speeds really produce, and
    per rotor whether its demanded s² lay outside the range by more than 1e-12 s_max².
    """
    raw = mixer_unclipped(wrench, b, k, d)
    tol = 1e-12 * speed_sq_max
    hi = speed_sq_max + tol
    f1, f2 = raw[0] < -tol or raw[0] > hi, raw[1] < -tol or raw[1] > hi
    f3, f4 = raw[2] < -tol or raw[2] > hi, raw[3] < -tol or raw[3] > hi
    if (f1 or f2 or f3 or f4) and attitude_first:
        raw = mixer_attitude_first(wrench, b, k, d, speed_sq_max)
    sq = (
        _clip(raw[0], 0.0, speed_sq_max),
        _clip(raw[1], 0.0, speed_sq_max),
        _clip(raw[2], 0.0, speed_sq_max),
        _clip(raw[3], 0.0, speed_sq_max),
    )
    speed = (math.sqrt(sq[0]), math.sqrt(sq[1]), math.sqrt(sq[2]), math.sqrt(sq[3]))
    return sq, speed, mixer_wrench(sq, b, k, d), (f1, f2, f3, f4)


@kernel
def rotor_momentum(speed_rad_s, rotor_inertia_kgm2):
    """The rotors' angular momentum along +z_b ``h = Jr Σ SPIN_SIGN[j] s_j`` [kg·m²/s]
    (spins −1, +1, −1, +1; ``quadmanip.rotors.rotor_momentum_z``)."""
    s = speed_rad_s
    return rotor_inertia_kgm2 * (-s[0] + s[1] - s[2] + s[3])


@kernel
def motor_lag_step(speed_rad_s, commanded_rad_s, dt_s, time_constant_s):
    """First-order lag ``τ ṡ = s_cmd − s`` over ``dt_s`` [s], exact (``MotorLag.step``).

    ``time_constant_s <= 0`` means no lag (the speeds are the commands). Returns a 4-tuple
    [rad/s].
    """
    c = commanded_rad_s
    if time_constant_s <= 0.0:
        return (c[0] + 0.0, c[1] + 0.0, c[2] + 0.0, c[3] + 0.0)
    s = speed_rad_s
    alpha = math.exp(-dt_s / time_constant_s)
    return (
        c[0] + (s[0] - c[0]) * alpha,
        c[1] + (s[1] - c[1]) * alpha,
        c[2] + (s[2] - c[2]) * alpha,
        c[3] + (s[3] - c[3]) * alpha,
    )
