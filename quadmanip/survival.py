"""The survival rule: the one place that says whether a run survived, and why not.

A run survives when it reaches its end without being stopped (the stop rule,
:func:`quadmanip.stopping.stop_cause`: a non-finite state, a tilt, a distance or a body rate
beyond the scenario's bounds) **and** it has recovered over its last
:attr:`SurvivalThresholds.window_s` (5 s): over the samples of that window

1. ``position_error``: the distance of the base origin from the reference position in force
   stays ≤ 0.5 m (free flyer only: the pivot bench has no position);
2. ``tilt``: the tilt of z_b from world z stays ≤ 15°;
3. ``rotor_saturation``: a rotor is saturated (``rotor_saturated``: a rotor's speed demand
   outside [0, s_max²]) in at most 5 % of the samples;
4. ``body_rate``: the base rate |ω| (body frame) stays ≤ 2 rad/s;
5. ``body_rate_not_steady``: |ω| averaged over the window's last second exceeds its average
   over the window's first second by at most 5 % of the latter, or by at most 0.1 rad/s (the
   floor for rates near zero): the rate does not grow (a rate that settles towards zero is
   steady).

A variant that spins on purpose declares it (``spins=True`` on its entry of
:data:`quadmanip.controllers.VARIANTS`); for it, criterion 4 bounds the roll–pitch rate
|(ω_x, ω_y)| instead of |ω|, and criterion 5 becomes ``spin_rate_not_steady``: its spin rate
|ω_z| must be steady both ways (neither grow nor fall by more than 5 %, or 0.1 rad/s).
Every bound is inclusive (a value equal to the bound passes). A run whose end comes before
the window is complete fails with ``short_run``; a stopped run fails with ``stopped``
whatever its length.

:func:`survival` returns a :class:`SurvivalVerdict`: ``survived``, the code of the first
criterion that failed (in the order above, after ``stopped`` and ``short_run``) and a sentence
with the measured value and the bound. ``quadmanip compare``, ``quadmanip sweep`` (and so the
studies) and the fault table all use it; :data:`SURVIVAL_COLUMNS` are their columns.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from .errors import ParameterError

__all__ = [
    "CRITERIA",
    "SURVIVAL_COLUMNS",
    "SurvivalThresholds",
    "SurvivalVerdict",
    "survival",
    "survival_row",
    "variant_spins",
]

CRITERIA = (
    "stopped",
    "short_run",
    "position_error",
    "tilt",
    "rotor_saturation",
    "body_rate",
    "body_rate_not_steady",
    "spin_rate_not_steady",
)
"""The codes of :attr:`SurvivalVerdict.failed`, in the order they are checked."""

SURVIVAL_COLUMNS = ("survived", "survival_failed", "survival_detail")
"""Table columns of a verdict (:func:`survival_row`): survived (true/false), the code of the
first criterion that failed (empty if it survived), the verdict's sentence."""

_TIME_TOLERANCE_S = 1e-9


@dataclass(frozen=True)
class SurvivalThresholds:
    """The bounds of the survival rule (defaults: the project's rule; override any of them).

    Attributes:
        window_s: Length [s] of the recovery window at the end of the run.
        max_position_error_m: Largest distance [m] of the base origin from the reference
            position in force, world frame, over the window.
        max_tilt_deg: Largest tilt [deg] of z_b from world z over the window.
        max_rotor_saturated_fraction: Largest fraction (0 to 1) of the window's samples in
            which any rotor is saturated.
        max_body_rate_rad_s: Largest base rate |ω| [rad/s] (body frame) over the window; for
            a variant that spins on purpose, the roll–pitch rate |(ω_x, ω_y)|.
        steady_average_s: Length [s] of the two averages (the window's first and last
            stretch) compared to call a rate steady; at most half the window.
        max_rate_change_fraction: A rate is steady when the last average exceeds the first
            (for a spin rate: differs from it) by at most this fraction of the first...
        rate_change_floor_rad_s: ...or by at most this many rad/s (rates near zero).
    """

    window_s: float = 5.0
    max_position_error_m: float = 0.5
    max_tilt_deg: float = 15.0
    max_rotor_saturated_fraction: float = 0.05
    max_body_rate_rad_s: float = 2.0
    steady_average_s: float = 1.0
    max_rate_change_fraction: float = 0.05
    rate_change_floor_rad_s: float = 0.1

    def __post_init__(self) -> None:
        for name, value in vars(self).items():
            if (isinstance(value, bool) or not isinstance(value, (int, float))
                    or not math.isfinite(value) or value < 0.0):  # fmt: skip
                raise ParameterError(
                    f"SurvivalThresholds.{name} = {value!r} is not accepted; expected a finite "
                    "number >= 0"
                )
            object.__setattr__(self, name, float(value))
        for name in ("window_s", "steady_average_s"):
            if getattr(self, name) <= 0.0:
                raise ParameterError(
                    f"SurvivalThresholds.{name} = {getattr(self, name)!r} is not accepted; "
                    "expected a duration > 0 s"
                )
        if self.max_rotor_saturated_fraction > 1.0:
            raise ParameterError(
                "SurvivalThresholds.max_rotor_saturated_fraction = "
                f"{self.max_rotor_saturated_fraction!r} is not accepted; expected a fraction "
                "in [0, 1]"
            )
        if self.steady_average_s > self.window_s / 2.0:
            raise ParameterError(
                f"SurvivalThresholds.steady_average_s = {self.steady_average_s!r} is not "
                f"accepted; expected at most half of window_s = {self.window_s:g} s"
            )


@dataclass(frozen=True)
class SurvivalVerdict:
    """Whether a run survived (:func:`survival`).

    Attributes:
        survived: The run reached its end without a stop and recovered over the window.
        failed: Code of the first criterion that failed (one of :data:`CRITERIA`), ``""``
            if it survived.
        detail: One sentence: the measured value against its bound (or what it recovered to).
        failures: Codes of every criterion that failed, in the order checked.
    """

    survived: bool
    failed: str
    detail: str
    failures: tuple[str, ...] = ()


def variant_spins(name: str) -> bool:
    """Whether the variant ``name`` of :data:`quadmanip.controllers.VARIANTS` declares that it
    spins on purpose (``False`` for a name that is not registered)."""
    from .controllers import VARIANTS

    variant = VARIANTS.get(name)
    return bool(variant is not None and variant.spins)


def survival(result, thresholds: SurvivalThresholds | None = None,
             spins: bool | None = None) -> SurvivalVerdict:  # fmt: skip
    """The verdict of the survival rule (this module's docstring) on ``result`` (a
    :class:`~quadmanip.results.SimulationResult`).

    Args:
        thresholds: The bounds (default: :class:`SurvivalThresholds`'s).
        spins: Whether the run spins on purpose; default: what the scenario's variant
            declares (:func:`variant_spins`).
    """
    th = SurvivalThresholds() if thresholds is None else thresholds
    if not isinstance(th, SurvivalThresholds):
        raise ParameterError(f"thresholds must be a SurvivalThresholds or None; got {th!r}")
    if spins is None:
        spins = variant_spins(result.scenario.controller)
    w = f"over the last {th.window_s:g} s"
    if result.diagnostic is not None:
        return SurvivalVerdict(False, "stopped", f"stopped: {result.diagnostic.cause}",
                               ("stopped",))  # fmt: skip
    end_s = float(result.final_t_s)
    t = np.asarray(result.t_s, dtype=float)
    inside = t >= end_s - th.window_s - _TIME_TOLERANCE_S
    if not end_s >= th.window_s - _TIME_TOLERANCE_S or np.count_nonzero(inside) < 2:
        return SurvivalVerdict(
            False, "short_run",
            f"short_run: the run ends at {end_s:g} s with {np.count_nonzero(inside)} recorded "
            f"sample(s) in its last {th.window_s:g} s; the recovery window needs "
            f"{th.window_s:g} s and at least 2 samples", ("short_run",))  # fmt: skip
    tw = t[inside]
    failures: list[tuple[str, str]] = []
    summary: list[str] = []

    def bounded(code: str, values: np.ndarray, bound: float, unit: str, what: str,
                name: str = "") -> None:  # fmt: skip
        """Criterion ``code``: every sample of ``values`` [unit] of the window within
        ``bound``; ``what`` names them in the summary, ``name`` after the code."""
        peak = float(np.max(values))
        summary.append(f"{what} ≤ {peak:.3g} {unit}")
        if not peak <= bound:
            first = tw[np.argmax(~(values <= bound))]
            failures.append((code, f"{code}{' ' + name if name else ''} {peak:.3g} {unit} > "
                             f"{bound:g} {unit} {w} (first at t = {first:.4g} s)"))  # fmt: skip

    if result.layout.base_position[1] - result.layout.base_position[0] == 3:
        err = np.linalg.norm(result.position_error_m()[inside], axis=1)
        bounded("position_error", err, th.max_position_error_m, "m", "position error")
    bounded("tilt", result.tilt_deg()[inside], th.max_tilt_deg, "deg", "tilt")
    saturated = np.any(np.asarray(result.rotor_saturated, dtype=bool)[inside], axis=1)
    fraction = float(np.mean(saturated))
    summary.append(f"rotors saturated {100 * fraction:.3g} % of the time")
    if not fraction <= th.max_rotor_saturated_fraction:
        failures.append(("rotor_saturation", (
            f"rotor_saturation {100 * fraction:.3g} % of the samples > "
            f"{100 * th.max_rotor_saturated_fraction:g} % {w}")))  # fmt: skip
    omega = np.asarray(result.angular_velocity_body_rad_s(), dtype=float)[inside]
    if spins:
        rate, rate_name = np.linalg.norm(omega[:, :2], axis=1), "|(ω_x, ω_y)|"
    else:
        rate, rate_name = np.linalg.norm(omega, axis=1), "|ω|"
    bounded("body_rate", rate, th.max_body_rate_rad_s, "rad/s", rate_name, rate_name)
    steady, steady_name = (np.abs(omega[:, 2]), "|ω_z|") if spins else (rate, rate_name)
    code = "spin_rate_not_steady" if spins else "body_rate_not_steady"
    early = steady[tw <= tw[0] + th.steady_average_s + _TIME_TOLERANCE_S]
    late = steady[tw >= tw[-1] - th.steady_average_s - _TIME_TOLERANCE_S]
    start, stop = float(np.mean(early)), float(np.mean(late))
    allowed = max(th.max_rate_change_fraction * start, th.rate_change_floor_rad_s)
    if spins:
        summary.append(f"spin rate |ω_z| {start:.3g} → {stop:.3g} rad/s")
    change_rad_s = abs(stop - start) if spins else stop - start  # |ω| may settle down
    if not change_rad_s <= allowed:
        change = f" ({100 * (stop - start) / start:+.3g} %)" if start > 0 else ""
        failures.append((code, (
            f"{code.replace('_not_steady', '')} not steady: {steady_name} {start:.3g} → "
            f"{stop:.3g} rad/s{change} {w} (averages over its first and last "
            f"{th.steady_average_s:g} s); steady is {'within' if spins else 'growing by at most'} "
            f"{100 * th.max_rate_change_fraction:g} % or {th.rate_change_floor_rad_s:g} rad/s"
        )))  # fmt: skip
    if failures:
        return SurvivalVerdict(False, failures[0][0], failures[0][1],
                               tuple(code for code, _ in failures))  # fmt: skip
    return SurvivalVerdict(True, "", f"recovered {w}: " + ", ".join(summary))


def survival_row(verdict: SurvivalVerdict) -> dict[str, Any]:
    """The :data:`SURVIVAL_COLUMNS` of a table row for ``verdict``."""
    return {
        "survived": verdict.survived,
        "survival_failed": verdict.failed,
        "survival_detail": verdict.detail,
    }
