"""Check a gain set against the conditions that its stability arguments need.

* Theorem 3.2 (README, difference 6), per body axis: one common ``κ = λi ρi``;
  ``M_i1 >= 3 λi ρi``; ``δi < M_i2 − M_i1`` with δi the worst ``|Γarm_i|`` over the arm's
  joint range and the allowed load range, computed with Pinocchio (grid + local refinement).
  Free-flight form ``Γarm = −(u/mT) S × e3`` at the largest thrust the controller can
  command; the pivot form ``−g S × (Rᵀ e3)`` over all attitudes when the controller uses it.
* Position chains (README, difference 8), per world axis: ``a1 > a2 + a3``, ``a2 > a3``; on z
  the integral channel must hold the unknown-load bias, ``ς a3 > g m_l,max / m0``.
* Thrust range: ``r̄_z < g`` (u stays > 0) and the heaviest hover thrust below u_max.

Warnings (rows with ``required=False``: reported, not failures) for what the rotors and the
thrust range cannot always deliver: at hover the rotors' torque authority is below M_i2
(README, difference 7; the mixer clips and reports it, the theorem assumes Γ is applied), and
the full acceleration authority may need more than u_max (u is then clamped and reported).
These limit the region where the theorem applies; they do not contradict its hypotheses on
the gains, hence warnings.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np

from ..errors import ParameterError
from ..model import GAMMA_ARM_FORMS, QuadManipModel
from ..params import PAPER_THRUST_BOUND_N, RotorParams
from ..rotors import Mixer
from .attitude import AttitudeGains
from .position import PositionGains

__all__ = [
    "DEFAULT_LOAD_RANGE_KG",
    "CertificateRow",
    "GainCertificate",
    "certify_gains",
    "worst_gamma_arm",
]

DEFAULT_LOAD_RANGE_KG = (0.0, 0.11)
"""Load range [kg] the paper's gains are certified for (up to about 0.117 kg they pass)."""

_AXES = ("x", "y", "z")
_BODY_AXES = ("roll", "pitch", "yaw")


@dataclass(frozen=True)
class CertificateRow:
    """One checked condition.

    Attributes:
        axis: ``roll``/``pitch``/``yaw`` (body), ``x``/``y``/``z`` (world) or ``all``.
        condition: The inequality, in words and symbols.
        value: Left-hand side.
        bound: Right-hand side.
        margin: How far the condition is from failing (> 0, or >= 0 for ``>=``: holds).
        holds: Whether it holds.
        required: False for a warning row (does not fail the certificate).
    """

    axis: str
    condition: str
    value: float
    bound: float
    margin: float
    holds: bool
    required: bool = True


@dataclass(frozen=True)
class GainCertificate:
    """The rows of :func:`certify_gains`."""

    rows: tuple[CertificateRow, ...]

    @property
    def passed(self) -> bool:
        """True when every required condition holds."""
        return all(r.holds for r in self.rows if r.required)

    @property
    def failures(self) -> tuple[CertificateRow, ...]:
        """Required rows that do not hold."""
        return tuple(r for r in self.rows if r.required and not r.holds)

    @property
    def warnings(self) -> tuple[CertificateRow, ...]:
        """Warning rows that do not hold."""
        return tuple(r for r in self.rows if not r.required and not r.holds)

    def table(self) -> str:
        """A fixed-width text table in two parts: the required conditions (Theorem 3.2, the
        position chains, the thrust range: each must hold) and the advisory rows (what the
        rotors and u_max can deliver: a negative margin narrows where the theorem applies but
        does not fail the certificate). Numbers print without a sign on zero."""
        head = f"{'axis':<6} {'condition':<58} {'value':>10} {'bound':>10} {'margin':>10}  status"
        rule = "-" * len(head)
        required = [r for r in self.rows if r.required]
        advisory = [r for r in self.rows if not r.required]
        lines = [
            "Required conditions (Theorem 3.2, position chains, thrust range): each must hold",
            head,
            rule,
        ]
        lines += [_table_line(r, "holds" if r.holds else "FAILS") for r in required]
        if advisory:
            lines += [
                "",
                "Advisory (rotor and thrust authority): not conditions of the theorem; a "
                "negative margin",
                "narrows the region where it applies (the mixer clips and reports it)",
                head,
                rule,
            ]
            lines += [_table_line(r, "ok" if r.holds else "exceeded") for r in advisory]
        n_failed, n_exceeded = len(self.failures), len(self.warnings)
        if self.passed:
            verdict = f"certificate: PASSED (all {len(required)} required conditions hold"
        else:
            verdict = (
                f"certificate: FAILED ({n_failed} of {len(required)} required conditions fail"
            )
        if advisory:
            verdict += f"; {n_exceeded} of {len(advisory)} advisory rows exceeded"
        lines.append(verdict + ")")
        return "\n".join(lines)


def _number(x: float) -> str:
    """``x`` to 4 significant digits in 10 characters, never ``-0``."""
    text = f"{x:>10.4g}"
    return text.replace("-0", " 0") if float(text) == 0.0 else text


def _table_line(r: CertificateRow, status: str) -> str:
    return (
        f"{r.axis:<6} {r.condition:<58} {_number(r.value)} {_number(r.bound)} "
        f"{_number(r.margin)}  {status}"
    )


def _row(axis, condition, value, bound, strict=True, required=True, greater=True):
    value, bound = float(value), float(bound)
    margin = value - bound if greater else bound - value
    if abs(margin) <= 1e-12 * max(1.0, abs(bound)):
        margin = 0.0  # round-off of an equality such as M_i1 = 3 λi ρi
    holds = margin > 0.0 if strict else margin >= 0.0
    return CertificateRow(axis, condition, value, bound, margin, bool(holds), required)


def _angle_grid(limits: np.ndarray, points: int) -> list[np.ndarray]:
    grids = []
    for lo, hi in limits:
        if hi - lo >= 2.0 * math.pi:  # a full turn: S is 2π-periodic in the angle
            grids.append(np.linspace(-math.pi, math.pi, points, endpoint=False))
        else:
            grids.append(np.linspace(lo, hi, points))
    return grids


def worst_gamma_arm(
    model: QuadManipModel,
    load_mass_kg: float,
    thrust_N: float,
    form: str = "free_flight",
    grid_points: int = 17,
) -> np.ndarray:
    """Largest ``|Γarm_i|`` (3,) [N·m] over the arm joint range for one load mass.

    ``free_flight``: ``(u/mT) |(S × e3)_i|`` at thrust u; ``pivot``: ``g max_d |(S × d)_i|``
    over unit d (any attitude), i.e. ``g sqrt(S_j² + S_k²)``. A grid of ``grid_points`` per
    joint, then a pattern search from the best grid point of each component.
    """
    if form not in GAMMA_ARM_FORMS:
        raise ParameterError(f"form must be one of {GAMMA_ARM_FORMS}; got {form!r}")
    m = model.copy()
    m.set_load_mass(load_mass_kg)
    limits = m.arm_joint_limits_rad
    g = m.gravity_m_s2
    scale = thrust_N / m.total_mass_kg

    def objective(theta: np.ndarray) -> np.ndarray:
        sx, sy, sz = m.arm_first_moment(theta)
        if form == "free_flight":
            return np.array([scale * abs(sy), scale * abs(sx), 0.0])
        return g * np.array([math.hypot(sy, sz), math.hypot(sx, sz), math.hypot(sx, sy)])

    grids = _angle_grid(limits, grid_points)
    points = [np.array(p) for p in itertools.product(*grids)]
    values = np.array([objective(p) for p in points])
    worst = values.max(axis=0)
    lo, hi = limits[:, 0], limits[:, 1]
    for i in range(3):
        best = points[int(np.argmax(values[:, i]))].copy()
        best_val = values[:, i].max()
        step = np.array([g_[1] - g_[0] for g_ in grids])
        while step.max() > 1e-6:
            improved = False
            for j in range(3):
                for sgn in (1.0, -1.0):
                    trial = best.copy()
                    trial[j] = np.clip(trial[j] + sgn * step[j], lo[j], hi[j])
                    val_ = objective(trial)[i]
                    if val_ > best_val:
                        best, best_val, improved = trial, val_, True
            if not improved:
                step *= 0.5
        worst[i] = max(worst[i], best_val)
    return worst


def certify_gains(
    model: QuadManipModel,
    attitude_gains: AttitudeGains | None = None,
    position_gains: PositionGains | None = None,
    load_mass_range_kg: tuple[float, float] = DEFAULT_LOAD_RANGE_KG,
    thrust_max_N: float = PAPER_THRUST_BOUND_N,
    rotors: RotorParams | None = None,
    gamma_arm_form: str = "free_flight",
    grid_points: int = 17,
) -> GainCertificate:
    """Check the gains (module docstring) for loads in ``load_mass_range_kg`` [kg].

    The default range stops at 0.11 kg (the paper's load): with these gains the integral
    capacity on z holds up to 0.117 kg and ``δ < M2 − M1`` at u_max up to 0.124 kg.
    """
    att = attitude_gains or AttitudeGains()
    pos = position_gains or PositionGains()
    if gamma_arm_form not in GAMMA_ARM_FORMS:
        raise ParameterError(
            f"gamma_arm_form must be one of {GAMMA_ARM_FORMS}; got {gamma_arm_form!r}"
        )
    lo_load, hi_load = (float(x) for x in load_mass_range_kg)
    if not (0.0 <= lo_load <= hi_load and math.isfinite(hi_load)):
        raise ParameterError(
            "load_mass_range_kg must be (min, max) with 0 <= min <= max; "
            f"got {load_mass_range_kg!r}"
        )
    if not (math.isfinite(thrust_max_N) and thrust_max_N > 0.0):
        raise ParameterError(f"thrust_max_N must be finite and > 0 N; got {thrust_max_N!r}")
    rotors = rotors or (model.params.rotors if model.params else RotorParams())
    g = model.gravity_m_s2
    base = model.copy()
    base.set_load_mass(0.0)
    m0 = base.total_mass_kg
    rows: list[CertificateRow] = []

    # Theorem 3.2 ------------------------------------------------------------------------
    kappa = att.kappa
    spread = float(kappa.max() - kappa.min())
    rows.append(
        CertificateRow(
            "all",
            "common kappa: lambda_i rho_i equal on the 3 axes (spread)",
            spread,
            0.0,
            -spread,
            spread <= 1e-9 * float(kappa.max()),
        )
    )
    for i, ax in enumerate(_BODY_AXES):
        rows.append(
            _row(ax, "M_i1 >= 3 lambda_i rho_i", att.inner_limit_Nm[i], 3.0 * kappa[i], False)
        )
    rbar = pos.array("rbar")
    accel_max = math.sqrt(rbar[0] ** 2 + rbar[1] ** 2 + (g + rbar[2]) ** 2)
    u_cmd_max = min(thrust_max_N, (m0 + hi_load) * accel_max)
    forms = [("free_flight", u_cmd_max)]
    if gamma_arm_form == "pivot":
        forms.append(("pivot", u_cmd_max))
    for form, thrust in forms:
        delta = np.maximum(
            worst_gamma_arm(base, lo_load, thrust, form, grid_points),
            worst_gamma_arm(base, hi_load, thrust, form, grid_points),
        )  # Γarm is monotone in m_l for fixed angles (linear / linear-fractional)
        where = f"u={thrust:.3g} N" if form == "free_flight" else "any attitude"
        for i, ax in enumerate(_BODY_AXES):
            rows.append(
                _row(
                    ax,
                    f"delta_i < M_i2 - M_i1 ({form}, {where})",
                    delta[i],
                    att.outer_limit_Nm[i] - att.inner_limit_Nm[i],
                    greater=False,
                )
            )
    mixer = Mixer(rotors)
    authority = mixer.torque_authority_at_thrust((m0 + hi_load) * g)
    for i, ax in enumerate(_BODY_AXES):
        rows.append(
            _row(
                ax,
                "M_i2 <= rotor authority at hover (heaviest load)",
                att.outer_limit_Nm[i],
                authority[i],
                strict=False,
                required=False,
                greater=False,
            )
        )

    # Position chains ---------------------------------------------------------------------
    for ax, gains in zip(_AXES, pos.axes, strict=True):
        rows.append(_row(ax, "a1 > a2 + a3", gains.a1, gains.a2 + gains.a3))
        rows.append(_row(ax, "a2 > a3", gains.a2, gains.a3))
    zg = pos.z
    rows.append(
        _row(
            "z", "integral capacity: vs a3 > g m_l,max / m0", zg.varsigma * zg.a3, g * hi_load / m0
        )
    )

    # Thrust range ------------------------------------------------------------------------
    rows.append(_row("z", "u > 0: rbar_z < g", zg.accel_limit_m_s2, g, greater=False))
    rows.append(
        _row(
            "z",
            "hover thrust (m0 + m_l,max) g < u_max",
            (m0 + hi_load) * g,
            thrust_max_N,
            greater=False,
        )
    )
    for label, mass in (("m0", m0), ("m0 + m_l,max", m0 + hi_load)):
        rows.append(
            _row(
                "all",
                f"full authority {label} |r + g e3|max <= u_max",
                mass * accel_max,
                thrust_max_N,
                strict=False,
                required=False,
                greater=False,
            )
        )
    return GainCertificate(tuple(rows))
