"""What a scenario asks for at a time: the reference, arm targets, load mass, rotor thrust
factors and pushes at one time ``t_s`` [s] (``*_at``), the same over an array of times
(``*_series``, vectorised), and the dated list of its events (for plots and logs).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from .dated_events import TIME_TOLERANCE_S, Disturbance


class Reference(NamedTuple):
    """Position and yaw reference at one time."""

    position_world_m: np.ndarray
    """Desired position pd in the world [m], shape (3,)."""
    yaw_rad: float
    """Desired yaw ψd [rad]."""


class ScenarioEvent(NamedTuple):
    """One dated event, for plots and logs."""

    time_s: float
    kind: str
    """``waypoint``, ``arm_target``, ``disturbance``, ``estimator_switch``, ``load_mass``,
    ``rotor_fault``."""
    label: str


class _Timeline:
    """The time queries of :class:`~quadmanip.scenario.Scenario` (a base class of it: it reads
    the scenario's fields and holds no data)."""

    __slots__ = ()

    @property
    def n_steps(self) -> int:
        """Number of integration steps ``duration_s / dt_s``."""
        return round(self.duration_s / self.dt_s)

    @property
    def n_samples(self) -> int:
        """Samples recorded without divergence: steps 0, record_every, ... < n_steps."""
        return (self.n_steps - 1) // self.record_every + 1

    def active_disturbances(self, t_s: float) -> tuple[Disturbance, ...]:
        """The disturbances acting at ``t_s`` [s]."""
        return tuple(d for d in self.disturbances if d.is_active(t_s))

    def arm_target_at(self, t_s: float) -> np.ndarray:
        """Arm joint targets [rad] (3,) at ``t_s``: the latest target, else the initial angles."""
        angles = self.initial.arm_angles_rad
        for a in self.arm_targets:
            if a.time_s <= t_s + TIME_TOLERANCE_S:
                angles = a.angles_rad
        return np.array(angles)

    def reference_at(self, t_s: float) -> Reference:
        """Position [m] and yaw [rad] reference at ``t_s``: the latest waypoint, else pd/yaw."""
        pos, yaw = self.pd_world_m, self.yaw_rad
        for w in self.waypoints:
            if w.time_s <= t_s + TIME_TOLERANCE_S:
                pos, yaw = w.position_world_m, w.yaw_rad
        return Reference(np.array(pos), float(yaw))

    def load_mass_at(self, t_s: float) -> float:
        """The plant's true load mass [kg] at ``t_s``."""
        mass = self.load_mass_true_kg
        for c in self.load_mass_changes:
            if c.time_s <= t_s + TIME_TOLERANCE_S:
                mass = c.mass_kg
        return mass

    def rotor_thrust_factors_at(self, t_s: float) -> np.ndarray:
        """Thrust factor of rotors 1..4 (4,) at ``t_s``; a later fault of a rotor replaces
        an earlier one."""
        factors = np.ones(4)
        for f in self.rotor_faults:
            if f.time_s <= t_s + TIME_TOLERANCE_S:
                factors[f.rotor - 1] = f.thrust_factor
        return factors

    def reference_series(self, t_s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Vectorised :meth:`reference_at`: positions (N, 3) [m] and yaw (N,) [rad]."""
        t = np.asarray(t_s, dtype=float)
        pos = np.tile(np.array(self.pd_world_m), (t.size, 1))
        yaw = np.full(t.size, self.yaw_rad)
        for w in self.waypoints:
            on = t >= w.time_s - TIME_TOLERANCE_S
            pos[on] = w.position_world_m
            yaw[on] = w.yaw_rad
        return pos, yaw

    def arm_target_series(self, t_s: np.ndarray) -> np.ndarray:
        """Vectorised :meth:`arm_target_at`: (N, 3) [rad]."""
        t = np.asarray(t_s, dtype=float)
        out = np.tile(np.array(self.initial.arm_angles_rad), (t.size, 1))
        for a in self.arm_targets:
            out[t >= a.time_s - TIME_TOLERANCE_S] = a.angles_rad
        return out

    def events(self) -> tuple[ScenarioEvent, ...]:
        """Every dated event, sorted by time (for plots: vertical lines with labels)."""
        ev: list[ScenarioEvent] = []
        for w in self.waypoints:
            ev.append(ScenarioEvent(w.time_s, "waypoint", f"pd = {list(w.position_world_m)} m"))
        for a in self.arm_targets:
            deg = ", ".join(f"{math.degrees(x):.0f}" for x in a.angles_rad)
            ev.append(ScenarioEvent(a.time_s, "arm_target", f"arm ({deg})°"))
        for d in self.disturbances:
            mag = float(np.linalg.norm(d.force_world_N))
            ev.append(
                ScenarioEvent(
                    d.start_s, "disturbance", f"{mag:g} N on {d.frame} for {d.duration_s:g} s"
                )
            )
        if self.estimate_load:
            ev.append(ScenarioEvent(self.switch_time_s, "estimator_switch", "m̂ switch"))
        for c in self.load_mass_changes:
            ev.append(ScenarioEvent(c.time_s, "load_mass", f"load {c.mass_kg:g} kg"))
        for f in self.rotor_faults:
            ev.append(
                ScenarioEvent(f.time_s, "rotor_fault", f"rotor {f.rotor} × {f.thrust_factor:g}")
            )
        return tuple(sorted(ev, key=lambda e: e.time_s))
