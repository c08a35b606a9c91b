"""The paper scenario's targets with the default parameters, checked against metrics.

A prototype on the same plant reached each of them (README, the paper's scenario);
:func:`check_targets` compares a run's
:meth:`~quadmanip.results.SimulationResult.metrics` with them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from .params import PAPER_THRUST_BOUND_N, PAPER_TORQUE_BOUNDS_NM

__all__ = ["Target", "PAPER_TARGETS", "TargetCheck", "check_targets", "targets_table"]


@dataclass(frozen=True)
class Target:
    """One requirement on a metric: ``metric <= bound`` (or ``>=``), per component."""

    metric: str
    bound: float | tuple[float, ...]
    description: str
    relation: str = "<="  # "<=" or "==" (a boolean metric that must hold)


PAPER_TARGETS: tuple[Target, ...] = (
    Target("load_estimate_relative_error", 0.01, "load estimate within 1 % of 0.110 kg"),
    Target("max_horizontal_error_m_after_15s", 0.32, "horizontal error after 15 s [m]"),
    Target("max_vertical_error_m_after_15s", 0.01, "vertical error after 15 s [m]"),
    Target("max_tilt_deg_after_15s", 5.0, "tilt after 15 s [deg]"),
    Target("max_abs_yaw_deg", 10.0, "|yaw| over the whole run [deg]"),
    Target("final_position_error_m", 0.01, "position error at the end [m]"),
    Target("max_abs_torque_Nm", PAPER_TORQUE_BOUNDS_NM, "|Γ| at every step [N·m]"),
    Target("max_thrust_N", PAPER_THRUST_BOUND_N, "u at every step [N]"),
    Target("finite", 1.0, "no NaN or inf", relation="=="),
)


@dataclass(frozen=True)
class TargetCheck:
    """A target, the measured value and whether it was met."""

    target: Target
    value: Any
    met: bool


def _derived(metrics: dict[str, Any]) -> dict[str, Any]:
    out = dict(metrics)
    true, est = metrics.get("load_mass_true_kg"), metrics.get("load_mass_estimate_kg")
    if true and est is not None:
        out["load_estimate_relative_error"] = abs(est - true) / true
    return out


def check_targets(
    metrics: dict[str, Any], targets: tuple[Target, ...] = PAPER_TARGETS
) -> list[TargetCheck]:
    """Compare ``metrics`` (from ``SimulationResult.metrics()``) with ``targets``."""
    values = _derived(metrics)
    checks = []
    for target in targets:
        value = values.get(target.metric)
        if value is None:
            met = False
        elif target.relation == "==":
            met = bool(value) == bool(target.bound)
        else:
            vals = value if isinstance(value, (list, tuple)) else [value]
            bounds = target.bound if isinstance(target.bound, tuple) else [target.bound] * len(vals)
            met = all(
                v is not None and math.isfinite(v) and v <= b + 1e-12
                for v, b in zip(vals, bounds, strict=True)
            )
        checks.append(TargetCheck(target, value, met))
    return checks


def _fmt(value: Any) -> str:
    if isinstance(value, (list, tuple)):
        return "(" + ", ".join(_fmt(v) for v in value) + ")"
    if isinstance(value, bool) or value is None:
        return str(value)
    return f"{value:.4g}"


def targets_table(checks: list[TargetCheck]) -> str:
    """A plain-text table: target, bound, measured value, met."""
    rows = [("target", "bound", "measured", "met")]
    for c in checks:
        bound = "true" if c.target.relation == "==" else f"<= {_fmt(c.target.bound)}"
        rows.append((c.target.description, bound, _fmt(c.value), "yes" if c.met else "NO"))
    widths = [max(len(r[i]) for r in rows) for i in range(4)]
    lines = ["  ".join(cell.ljust(w) for cell, w in zip(r, widths, strict=True)) for r in rows]
    lines.insert(1, "  ".join("-" * w for w in widths))
    return "\n".join(lines)
