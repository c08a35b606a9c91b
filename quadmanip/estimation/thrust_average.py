"""Load mass from the settled thrust (README, difference 10).

With m̂T = m0 in eq. (39), the z integrator settles where ``u (R e3)·e3 = mT g``, so averaging
``u (R e3)·e3 / g`` over a quiet window gives m̂T and ``m̂l = m̂T − m0`` (clamped to >= 0).
"""

from __future__ import annotations

from dataclasses import dataclass

from .. import _validate as val
from ..errors import ParameterError
from ..interfaces import Measurement
from ..params import GRAVITY
from .base import LoadMassEstimator

__all__ = ["ThrustAverageState", "ThrustAverageEstimator"]


@dataclass(frozen=True)
class ThrustAverageState:
    """Running sum of ``u (R e3)·e3 / g`` [kg] over the window, and the estimate once made.

    Attributes:
        mass_sum_kg: Sum of the samples [kg].
        samples: Number of samples in the sum.
        load_mass_kg: m̂l [kg] from ``switch_time_s`` on, else ``None``.
    """

    mass_sum_kg: float = 0.0
    samples: int = 0
    load_mass_kg: float | None = None


class ThrustAverageEstimator(LoadMassEstimator):
    """Average of the total mass over a time window, released at ``switch_time_s``.

    Args:
        window_s: (t_start, t_end) [s] of the averaging window, a quiet hover.
        switch_time_s: Time [s] from which the estimate is available (>= t_end).
        mass_without_load_kg: m0 [kg], what the controller knows.
        gravity_m_s2: g [m/s²].
    """

    def __init__(
        self,
        window_s: tuple[float, float],
        switch_time_s: float,
        mass_without_load_kg: float,
        gravity_m_s2: float = GRAVITY,
    ) -> None:
        o = "ThrustAverageEstimator"
        start, end = val.vector(o, "window_s", window_s, 2)
        if not 0.0 <= start < end:
            raise ParameterError(
                f"{o}.window_s must satisfy 0 <= t_start < t_end; got {window_s!r}"
            )
        switch = val.finite(o, "switch_time_s", switch_time_s)
        if switch < end:
            raise ParameterError(
                f"{o}.switch_time_s must be >= the window end {end} s; got {switch_time_s!r}"
            )
        self.window_s = (start, end)
        self.switch_time_s = switch
        self.mass_without_load_kg = val.positive(o, "mass_without_load_kg", mass_without_load_kg)
        self.gravity_m_s2 = val.positive(o, "gravity_m_s2", gravity_m_s2)

    def initial_state(self) -> ThrustAverageState:
        return ThrustAverageState()

    def update(
        self, state: ThrustAverageState, t_s: float, thrust_N: float, measurement: Measurement
    ) -> ThrustAverageState:
        from ..kernels.estimation import thrust_average_update

        done = state.load_mass_kg is not None
        total, samples, done_next, value = thrust_average_update(
            float(state.mass_sum_kg), int(state.samples), done,
            float(state.load_mass_kg) if done else 0.0, float(t_s), float(thrust_N),
            tuple(float(c) for c in measurement.quat_wxyz), self.window_s[0], self.window_s[1],
            self.switch_time_s, self.mass_without_load_kg, self.gravity_m_s2,
        )
        if (total, samples, done_next) == (state.mass_sum_kg, state.samples, done):
            return state
        return ThrustAverageState(float(total), int(samples), float(value) if done_next else None)

    def estimate(self, state: ThrustAverageState) -> float | None:
        return state.load_mass_kg

    def unclipped_estimate(self, state: ThrustAverageState) -> float | None:
        """The window mean minus m0 before the clip at 0 [kg] (the same value as
        :meth:`estimate` unless the window saw less than m0)."""
        from ..kernels.estimation import window_unclipped_kg

        if state.load_mass_kg is None:
            return None
        return float(window_unclipped_kg(float(state.mass_sum_kg), float(state.samples),
                                         self.mass_without_load_kg))
