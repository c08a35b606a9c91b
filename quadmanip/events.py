"""Events and disturbances as objects the runner plays: one mechanism for all of them.

An event says what happens to the world and when; :meth:`actions` turns it into
``(step index, action)`` pairs for a run of step ``dt_s``, and the runner
(:func:`quadmanip.simulate`) applies each action to the :class:`World` just before that
step, by cursor (the events are sorted once, never re-evaluated per step).

* :class:`Push`: a constant world-frame force at a point of a frame for a time span (a push on
  the end effector, a gust on the base);
* :class:`RotorFault`: from a time on, a rotor delivers a fraction of its thrust and drag;
* :class:`LoadChange`: the plant's true load becomes a new mass (dropped or grasped);
* :class:`SensorNoise`: from a time on, the controllers read noisy measurements.

A new kind of disturbance is a new class with an ``actions`` method; the runner does not
change. Step ``k`` is at ``t = k · dt_s``; an event at ``time_s`` acts from the first step with
``t >= time_s - TIME_TOLERANCE_S`` (intervals are half-open, as in :mod:`quadmanip.scenario`).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass

import numpy as np

from .errors import InterfaceError, ParameterError
from .plant_inputs import ExternalForce
from .scenario import TIME_TOLERANCE_S, MeasurementNoise, Scenario
from .scenario_bounds import BOUNDS, _integer, _ranged, _vector
from .sensors import NoisySensors

__all__ = [
    "World",
    "first_step_at",
    "Push",
    "RotorFault",
    "LoadChange",
    "SensorNoise",
    "EventTimeline",
    "scenario_events",
]

Action = Callable[["World"], None]


def _checked(owner: str, name: str, value, bound_key: str) -> float:
    """A number within ``BOUNDS[bound_key]``, named ``owner.name`` in the error."""
    b = BOUNDS[bound_key]
    return _ranged(f"{owner}.{name}", value, b.lo, b.hi, b.lo_open, b.unit, b)


def _checked_vector(owner: str, name: str, value, bound_key: str) -> tuple[float, ...]:
    b = BOUNDS[bound_key]
    out = _vector(f"{owner}.{name}", value, 3)
    for i, x in enumerate(out):
        _ranged(f"{owner}.{name}[{i}]", x, b.lo, b.hi, b.lo_open, b.unit, b)
    return out


class World:
    """What events act on during one run: the plant, the applied forces, the rotors' health
    and the sensors. Owned by the runner, created fresh for each run.

    Attributes:
        plant: The plant (its model holds the true load).
        sensors: What the controllers read through.
        rotor_thrust_factor: (4,) fraction of nominal thrust per rotor, or ``None`` (healthy).
        load_mass_true_kg: The plant's true load [kg].
    """

    def __init__(self, plant, sensors, load_mass_true_kg: float) -> None:
        self.plant = plant
        self.sensors = sensors
        self.rotor_thrust_factor: np.ndarray | None = None
        self.load_mass_true_kg = float(load_mass_true_kg)
        self._forces: dict[int, ExternalForce] = {}
        self.external_forces: tuple[ExternalForce, ...] = ()

    def add_force(self, key: int, force: ExternalForce) -> None:
        """Start applying ``force`` (identified by ``key``). The forces act in the order they
        started (the plant sums those on one joint in that order): the same run gives the
        same numbers to the last bit, whatever the keys are (e.g. ``id`` of an event)."""
        self._forces[key] = force
        self.external_forces = tuple(self._forces.values())

    def remove_force(self, key: int) -> None:
        """Stop applying the force ``key``."""
        self._forces.pop(key, None)
        self.external_forces = tuple(self._forces.values())

    def set_rotor_factor(self, rotor: int, thrust_factor: float) -> None:
        """Rotor ``rotor`` (1..4) delivers ``thrust_factor`` of its nominal thrust."""
        factors = np.ones(4) if self.rotor_thrust_factor is None else self.rotor_thrust_factor
        factors = factors.copy()
        factors[rotor - 1] = thrust_factor
        self.rotor_thrust_factor = factors

    def set_load_mass(self, mass_kg: float) -> None:
        """The plant's true load becomes ``mass_kg`` [kg]."""
        if mass_kg != self.load_mass_true_kg:
            self.plant.set_load_mass(mass_kg)
            self.load_mass_true_kg = float(mass_kg)


def first_step_at(time_s: float, dt_s: float, n_steps: int) -> int | None:
    """Index of the first step ``k`` with ``k · dt_s >= time_s - TIME_TOLERANCE_S``, or
    ``None`` when no step of the run (``k < n_steps``) reaches it."""
    threshold = time_s - TIME_TOLERANCE_S
    if threshold > n_steps * dt_s:
        return None
    k = max(0, math.ceil(threshold / dt_s))
    while k > 0 and (k - 1) * dt_s >= threshold:
        k -= 1
    while k * dt_s < threshold:
        k += 1
    return k if k < n_steps else None


@dataclass(frozen=True)
class Push:
    """A constant force in the world frame at a point of a frame, for a time span.

    Attributes:
        force_world_N: Force [N], world frame.
        start_s: Start time [s].
        duration_s: How long it acts [s] (``start_s <= t < start_s + duration_s``).
        frame: Frame the point is attached to (URDF name, e.g. ``end_effector``, ``base_link``).
        point_local_m: Point of application in that frame [m].
    """

    force_world_N: tuple[float, float, float]
    start_s: float
    duration_s: float
    frame: str = "load"
    point_local_m: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        o = "Push"
        set_ = object.__setattr__
        set_(self, "force_world_N",
             _checked_vector(o, "force_world_N", self.force_world_N, "Disturbance.force_world_N"))
        set_(self, "start_s", _checked(o, "start_s", self.start_s, "Disturbance.start_s"))
        set_(self, "duration_s",
             _checked(o, "duration_s", self.duration_s, "Disturbance.duration_s"))
        if not isinstance(self.frame, str) or not self.frame:
            raise ParameterError(
                f"Push.frame = {self.frame!r} is not accepted; expected the name of a frame "
                "of the model (e.g. 'load', 'end_effector', 'base_link')"
            )
        set_(self, "point_local_m",
             _checked_vector(o, "point_local_m", self.point_local_m, "Disturbance.point_local_m"))
        # fmt: skip

    def check(self, model) -> None:
        """Refuse, before the run, a frame the model does not have."""
        frames = [f.name for f in model.model.frames]
        if self.frame not in frames:
            raise ParameterError(
                f"Push.frame = {self.frame!r} is not a frame of the model; accepted: "
                f"{', '.join(sorted(set(frames)))}"
            )

    def actions(self, dt_s: float, n_steps: int) -> list[tuple[int, Action]]:
        force = ExternalForce(self.force_world_N, self.frame, self.point_local_m)
        key = id(self)
        start = first_step_at(self.start_s, dt_s, n_steps)
        if start is None:
            return []
        out: list[tuple[int, Action]] = [(start, lambda world: world.add_force(key, force))]
        end = first_step_at(self.start_s + self.duration_s, dt_s, n_steps)
        if end is not None:
            out.append((end, lambda world: world.remove_force(key)))
        return out


@dataclass(frozen=True)
class RotorFault:
    """From ``start_s`` on, rotor ``rotor`` (1..4) delivers ``thrust_factor`` of its thrust
    and drag (a later fault of the same rotor replaces an earlier one)."""

    rotor: int
    thrust_factor: float
    start_s: float

    def __post_init__(self) -> None:
        b = BOUNDS["RotorFault.rotor"]
        object.__setattr__(
            self, "rotor", _integer("RotorFault.rotor (1..4, numbered as in quadmanip.rotors)",
                                    self.rotor, int(b.lo), int(b.hi))
        )  # fmt: skip
        object.__setattr__(self, "thrust_factor", _checked(
            "RotorFault", "thrust_factor", self.thrust_factor, "RotorFault.thrust_factor"))
        object.__setattr__(self, "start_s", _checked(
            "RotorFault", "start_s", self.start_s, "RotorFault.time_s"))  # fmt: skip

    def actions(self, dt_s: float, n_steps: int) -> list[tuple[int, Action]]:
        k = first_step_at(self.start_s, dt_s, n_steps)
        if k is None:
            return []
        return [(k, lambda world: world.set_rotor_factor(self.rotor, self.thrust_factor))]


@dataclass(frozen=True)
class LoadChange:
    """At ``start_s`` the plant's load becomes ``mass_kg`` [kg] (0: dropped)."""

    mass_kg: float
    start_s: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "mass_kg", _checked(
            "LoadChange", "mass_kg", self.mass_kg, "LoadMassChange.mass_kg"))
        object.__setattr__(self, "start_s", _checked(
            "LoadChange", "start_s", self.start_s, "LoadMassChange.time_s"))  # fmt: skip

    def actions(self, dt_s: float, n_steps: int) -> list[tuple[int, Action]]:
        k = first_step_at(self.start_s, dt_s, n_steps)
        if k is None:
            return []
        return [(k, lambda world: world.set_load_mass(self.mass_kg))]


@dataclass(frozen=True)
class SensorNoise:
    """From ``start_s`` on, the controllers read through :class:`NoisySensors`."""

    noise: MeasurementNoise
    start_s: float = 0.0

    def __post_init__(self) -> None:
        if not isinstance(self.noise, MeasurementNoise):
            raise ParameterError(
                f"SensorNoise.noise must be a quadmanip.scenario.MeasurementNoise; got "
                f"{self.noise!r}"
            )
        object.__setattr__(self, "start_s", _checked(
            "SensorNoise", "start_s", self.start_s, "Disturbance.start_s"))  # fmt: skip

    def actions(self, dt_s: float, n_steps: int) -> list[tuple[int, Action]]:
        k = first_step_at(self.start_s, dt_s, n_steps)
        if k is None:
            return []

        def apply(world: World) -> None:
            world.sensors = NoisySensors(world.plant.model.layout, self.noise)

        return [(k, apply)]


class EventTimeline:
    """The actions of a set of events for one run, sorted by step (stable: events listed
    first act first), played by cursor with :meth:`apply`."""

    def __init__(self, events: Iterable, dt_s: float, n_steps: int, model=None) -> None:
        from .interfaces import check_component

        pairs: list[tuple[int, int, Action]] = []
        for order, event in enumerate(events):
            check_component(event, "event")
            if model is not None and callable(getattr(event, "check", None)):
                event.check(model)
            out = event.actions(dt_s, n_steps)
            try:
                items = list(out)
            except TypeError:
                items = None
            if items is None:
                raise InterfaceError(
                    f"{type(event).__qualname__}.actions must return a list of (step, action) "
                    f"pairs; got {out!r}"
                )
            for item in items:
                ok = isinstance(item, tuple) and len(item) == 2
                k, action = item if ok else (None, None)
                if not (ok and isinstance(k, (int, np.integer)) and not isinstance(k, bool)
                        and 0 <= k and callable(action)):  # fmt: skip
                    raise InterfaceError(
                        f"{type(event).__qualname__}.actions returned {item!r}; expected "
                        "(step index >= 0, action(world)) pairs"
                    )
                pairs.append((int(k), order, action))
        pairs.sort(key=lambda p: (p[0], p[1]))
        self._steps = [p[0] for p in pairs]
        self._actions = [p[2] for p in pairs]
        self._cursor = 0
        self.next_step = self._steps[0] if self._steps else n_steps

    def apply(self, k: int, world: World) -> None:
        """Apply every action due at step ``k`` (call for increasing ``k``)."""
        steps, actions = self._steps, self._actions
        i = self._cursor
        while i < len(steps) and steps[i] <= k:
            actions[i](world)
            i += 1
        self._cursor = i
        self.next_step = steps[i] if i < len(steps) else math.inf


def scenario_events(scenario: Scenario) -> Sequence:
    """The events of a scenario as objects: sensor noise, pushes, rotor faults, load changes."""
    events: list = []
    if scenario.noise.enabled:
        events.append(SensorNoise(scenario.noise, 0.0))
    events += [
        Push(d.force_world_N, d.start_s, d.duration_s, d.frame, d.point_local_m)
        for d in scenario.disturbances
    ]
    events += [RotorFault(f.rotor, f.thrust_factor, f.time_s) for f in scenario.rotor_faults]
    events += [LoadChange(c.mass_kg, c.time_s) for c in scenario.load_mass_changes]
    return events
