"""An online load-mass estimator that runs for the whole flight: recursive least squares with
exponential forgetting on the vertical dynamics.

Model: ``u (R e3)·e3 = mT (a_z + g)`` (u the commanded collective thrust [N], a_z the vertical
acceleration of O [m/s²], the vehicle as one body), both sides through the same first-order
low-pass of time constant τ; scalar RLS with forgetting factor ``β = 1 − dt/T_forget``. The
estimate ``m̂l = m̂T − m0``, clipped to ``[0, max_load_kg]``, is handed over from ``release_s``
on when it moved by more than ``threshold_kg`` (default 2 g), at most once every
``min_interval_s`` (default 0.1 s). The controllers' builders clip it to the certified load
range (:func:`quadmanip.controllers.online_estimator`); its error is measured before that clip
(:meth:`OnlineLoadEstimator.unclipped_estimate`, recorded as
``load_mass_estimate_unclipped_kg``). The design, and what the fit cannot tell apart from mass
(the arm's own vertical motion, thrust the rotors do not deliver, a lasting vertical force):
README, "Design notes: why the laws hold".
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from .. import _validate as val
from ..errors import ParameterError
from ..interfaces import Measurement
from .base import LoadMassEstimator

__all__ = ["OnlineEstimatorState", "OnlineLoadEstimator"]


@dataclass(frozen=True)
class OnlineEstimatorState:
    """State of :class:`OnlineLoadEstimator`.

    Attributes:
        t_last_s: Time of the last sample [s] (``-inf`` before the first).
        thrust_filtered_N: ``F[u (R e3)·e3]`` [N].
        velocity_filtered_m_s: ``F[v_z]`` [m/s].
        total_mass_kg: m̂T [kg], the RLS estimate.
        covariance: P [1/(m/s²)²], the RLS gain state.
        released_kg: The last released m̂l [kg] (``None`` before the first release).
        released_t_s: Time of the last release [s].
        handovers: Number of releases so far.
    """

    t_last_s: float = -math.inf
    thrust_filtered_N: float = 0.0
    velocity_filtered_m_s: float = 0.0
    total_mass_kg: float = 0.0
    covariance: float = 1.0
    released_kg: float | None = None
    released_t_s: float = -math.inf
    handovers: int = 0


class OnlineLoadEstimator(LoadMassEstimator):
    """Recursive least squares with forgetting on the vertical dynamics (module docstring).

    Args:
        mass_without_load_kg: m0 [kg], what the controller knows.
        gravity_m_s2: g [m/s²].
        filter_time_constant_s: τ [s] of the low-pass filter on both sides.
        forgetting_time_s: T_forget [s], the memory of the fit.
        start_s: First sample used [s].
        release_s: First time an estimate is released [s] (>= start_s).
        threshold_kg: Change of m̂l [kg] that triggers a new release.
        min_interval_s: Shortest time between two releases [s].
        max_load_kg: Upper clip of m̂l [kg].
    """

    def __init__(
        self,
        mass_without_load_kg: float,
        gravity_m_s2: float = 9.81,
        filter_time_constant_s: float = 0.05,
        forgetting_time_s: float = 0.25,
        start_s: float = 0.5,
        release_s: float = 2.0,
        threshold_kg: float = 0.002,
        min_interval_s: float = 0.1,
        max_load_kg: float = 0.5,
    ) -> None:
        o = "OnlineLoadEstimator"
        self.mass_without_load_kg = val.positive(o, "mass_without_load_kg", mass_without_load_kg)
        self.gravity_m_s2 = val.positive(o, "gravity_m_s2", gravity_m_s2, "m/s²")
        self.filter_time_constant_s = val.positive(
            o, "filter_time_constant_s", filter_time_constant_s, "s"
        )
        self.forgetting_time_s = val.positive(o, "forgetting_time_s", forgetting_time_s, "s")
        self.start_s = val.non_negative(o, "start_s", start_s, "s")
        self.release_s = val.non_negative(o, "release_s", release_s, "s")
        if self.release_s < self.start_s:
            raise ParameterError(f"{o}.release_s must be >= start_s = {start_s}; got {release_s}")
        self.threshold_kg = val.positive(o, "threshold_kg", threshold_kg, "kg")
        self.min_interval_s = val.non_negative(o, "min_interval_s", min_interval_s, "s")
        self.max_load_kg = val.positive(o, "max_load_kg", max_load_kg, "kg")

    def initial_state(self) -> OnlineEstimatorState:
        return OnlineEstimatorState(total_mass_kg=self.mass_without_load_kg)

    def update(
        self,
        state: OnlineEstimatorState,
        t_s: float,
        thrust_N: float,
        measurement: Measurement,
    ) -> OnlineEstimatorState:
        from ..kernels.estimation import online_update

        released = state.released_kg
        out = online_update(
            float(state.t_last_s), float(state.thrust_filtered_N),
            float(state.velocity_filtered_m_s), float(state.total_mass_kg),
            float(state.covariance), released is not None,
            0.0 if released is None else float(released), float(state.released_t_s),
            int(state.handovers), float(t_s), float(thrust_N),
            tuple(float(c) for c in measurement.quat_wxyz),
            float(measurement.velocity_world_m_s[2]), self.mass_without_load_kg,
            self.gravity_m_s2, self.filter_time_constant_s, self.forgetting_time_s,
            self.start_s, self.release_s, self.threshold_kg, self.min_interval_s,
            self.max_load_kg,
        )
        t_last, yf, vf, mass, p, has_release, released_kg, t_rel, count = out
        return OnlineEstimatorState(
            t_last, yf, vf, mass, p, float(released_kg) if has_release else None, t_rel,
            int(count),
        )

    def estimate(self, state: OnlineEstimatorState) -> float | None:
        return state.released_kg

    def unclipped_estimate(self, state: OnlineEstimatorState) -> float | None:
        """m̂T − m0 of the current fit [kg], neither clipped to ``[0, max_load_kg]`` nor held
        between releases (``None`` before the first release)."""
        from ..kernels.estimation import online_unclipped_kg

        if state.released_kg is None:
            return None
        return float(online_unclipped_kg(float(state.total_mass_kg), self.mass_without_load_kg))
