"""The :class:`Scenario` class: its fields (timing, options, initial state, references, events,
estimator, stop bounds), their validation on construction and the names a scenario may
choose among (controller variants, plant roots, Γarm forms).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, fields
from typing import Any

import numpy as np

from ..errors import ScenarioError
from ..params import ArmParams
from ..plant_inputs import INTEGRATORS
from ..rotors import ALLOCATION_METHODS
from ..scenario_bounds import (
    MAX_RECORDED_SAMPLES,
    MAX_STEPS,
    RECORDED_BYTES_PER_SAMPLE,
    _boolean,
    _bounded,
    _bounded_integer,
    _bounded_vector,
    _choice,
    _fail,
    _set,
    _text,
)
from .dated_events import (
    _EVENT_FIELDS,
    TIME_TOLERANCE_S,
    ArmTarget,
    Disturbance,
    LoadMassChange,
    PositionWaypoint,
    RotorFault,
)
from .tables import _TABLE_FIELDS, Aerodynamics, Ground, InitialState, MeasurementNoise
from .timeline import _Timeline
from .toml_form import _TomlForm

GAMMA_ARM_FORMS = ("free_flight", "pivot")
"""Controller's Γarm model (same names as :data:`quadmanip.model.GAMMA_ARM_FORMS`)."""
PLANT_TYPES = ("free_flyer", "pivot")
"""Plant roots (same names as :data:`quadmanip.model.ROOT_TYPES`)."""
CONTROLLER_VARIANTS = (
    "paper",
    "no_feedforward",
    "no_estimation",
    "pivot_literal",
    "online_estimation",
    "dynamic_coupling",
    "geometric",
    "disturbance_observer",
    "stiff_observer",
    "yaw_last",
    "fault_aware",
)
"""Controller variants a scenario may fly (the names of
:data:`quadmanip.controllers.VARIANTS`, in its order; ``tests/test_layers.py`` checks that
they agree: the scenario imports no controller code)."""


@dataclass(frozen=True)
class Scenario(_Timeline, _TomlForm):
    """One closed-loop run: timing, options, initial state, references and events.

    The defaults are the paper's timing and estimator (§5) with no events; the complete
    paper scenario is ``load_scenario("paper")``. Field names and units are the TOML keys
    listed in the README ("Every key of a scenario file"). The time queries come from
    :class:`~quadmanip.scenario.timeline._Timeline`, the TOML form from
    :class:`~quadmanip.scenario.toml_form._TomlForm`.
    """

    name: str = "custom"
    description: str = ""
    duration_s: float = 40.0
    dt_s: float = 0.001
    record_every: int = 1
    integrator: str = "rkmk4"
    allocation: str = "clip"
    gamma_arm_form: str = "free_flight"
    controller: str = "paper"
    plant: str = "free_flyer"
    initial: InitialState = field(default_factory=InitialState)
    pd_world_m: tuple[float, float, float] = (0.0, 0.0, 1.0)
    yaw_rad: float = 0.0
    waypoints: tuple[PositionWaypoint, ...] = ()
    arm_targets: tuple[ArmTarget, ...] = ()
    disturbances: tuple[Disturbance, ...] = ()
    load_mass_changes: tuple[LoadMassChange, ...] = ()
    rotor_faults: tuple[RotorFault, ...] = ()
    noise: MeasurementNoise = field(default_factory=MeasurementNoise)
    ground: Ground = field(default_factory=Ground)
    aero: Aerodynamics = field(default_factory=Aerodynamics)
    estimate_load: bool = True
    estimator_window_start_s: float = 6.0
    estimator_window_end_s: float = 10.0
    switch_time_s: float = 10.0
    load_mass_true_kg: float = 0.110
    load_mass_estimate_initial_kg: float = 0.0
    max_tilt_deg: float = 90.0
    max_distance_m: float = 10.0
    max_body_rate_rad_s: float = 30.0

    def __post_init__(self) -> None:
        o = "Scenario"
        _set(self, "name", _text(f"{o}.name", self.name))
        if not self.name.strip():
            raise _fail(f"{o}.name", self.name, "a non-empty string")
        _set(self, "description", _text(f"{o}.description", self.description))
        dt = _bounded(o, "dt_s", self.dt_s)
        _set(self, "dt_s", dt)
        duration = _bounded(o, "duration_s", self.duration_s)
        if duration < dt:
            raise _fail(f"{o}.duration_s", self.duration_s, f"a duration >= dt_s = {dt:g} s")
        steps = round(duration / dt)
        if abs(steps * dt - duration) > 1e-9 * max(1.0, duration):
            raise _fail(
                f"{o}.duration_s",
                self.duration_s,
                f"a whole number of steps dt_s = {dt:g} s (e.g. {steps * dt:.12g} s)",
            )
        if steps > MAX_STEPS:
            raise _fail(
                f"{o}.duration_s",
                self.duration_s,
                f"at most {MAX_STEPS:.3g} steps of dt_s = {dt:g} s (asked for {steps:.3g} steps)",
            )
        _set(self, "duration_s", duration)
        every = _bounded_integer(o, "record_every", self.record_every, steps)
        _set(self, "record_every", every)
        samples = (steps - 1) // every + 1
        if samples > MAX_RECORDED_SAMPLES:
            need = (steps - 1) // MAX_RECORDED_SAMPLES + 1
            raise ScenarioError(
                f"{o}.duration_s = {duration:g} s at dt_s = {dt:g} s with record_every = "
                f"{every} records {samples:.3g} samples (about "
                f"{samples * RECORDED_BYTES_PER_SAMPLE / 1e9:.3g} GB of memory); expected at "
                f"most {MAX_RECORDED_SAMPLES:.3g} samples: set record_every >= {need} or "
                "shorten the run"
            )
        _set(self, "integrator", _choice(f"{o}.integrator", self.integrator, INTEGRATORS))
        _set(self, "allocation", _choice(f"{o}.allocation", self.allocation, ALLOCATION_METHODS))
        _set(
            self,
            "gamma_arm_form",
            _choice(f"{o}.gamma_arm_form", self.gamma_arm_form, GAMMA_ARM_FORMS),
        )
        _set(
            self, "controller", _choice(f"{o}.controller", self.controller, CONTROLLER_VARIANTS)
        )
        _set(self, "plant", _choice(f"{o}.plant", self.plant, PLANT_TYPES))
        for name, cls in _TABLE_FIELDS.items():
            if not isinstance(getattr(self, name), cls):
                raise _fail(f"{o}.{name}", getattr(self, name), f"a {cls.__name__}")
        _set(self, "pd_world_m", _bounded_vector(o, "pd_world_m", self.pd_world_m))
        _set(self, "yaw_rad", _bounded(o, "yaw_rad", self.yaw_rad))
        for name, cls in _EVENT_FIELDS.items():
            _set(self, name, self._events(name, cls))
        _set(self, "estimate_load", _boolean(f"{o}.estimate_load", self.estimate_load))
        for name in ("estimator_window_start_s", "estimator_window_end_s", "switch_time_s"):
            _set(self, name, _bounded(o, name, getattr(self, name)))
        if self.estimate_load:
            self._check_estimator()
        for name in (
            "load_mass_true_kg",
            "load_mass_estimate_initial_kg",
            "max_tilt_deg",
            "max_distance_m",
            "max_body_rate_rad_s",
        ):
            _set(self, name, _bounded(o, name, getattr(self, name)))
        self._check_times()
        self.check_arm_limits(ArmParams().joint_limits_rad)

    # ------------------------------------------------------------------ validation parts
    def _events(self, name: str, cls: type) -> tuple:
        items = getattr(self, name)
        if isinstance(items, (str, bytes, Mapping)) or not isinstance(items, (Sequence,)):
            raise _fail(f"Scenario.{name}", items, f"a tuple of {cls.__name__}")
        for i, item in enumerate(items):
            if not isinstance(item, cls):
                raise _fail(f"Scenario.{name}[{i}]", item, f"a {cls.__name__}")
        key = (lambda e: e.start_s) if cls is Disturbance else (lambda e: e.time_s)
        ordered = tuple(sorted(items, key=key))
        if cls in (PositionWaypoint, ArmTarget, LoadMassChange):
            times = [e.time_s for e in ordered]
            for a, b in zip(times, times[1:], strict=False):
                if b - a <= TIME_TOLERANCE_S:
                    raise ScenarioError(
                        f"Scenario.{name} has two events at time_s = {b!r}; expected distinct "
                        "times (the later one would be ambiguous)"
                    )
        if cls is RotorFault:
            seen = set()
            for e in ordered:
                tag = (e.rotor, round(e.time_s / TIME_TOLERANCE_S))
                if tag in seen:
                    raise ScenarioError(
                        f"Scenario.rotor_faults has two faults of rotor {e.rotor} at "
                        f"time_s = {e.time_s!r}; expected one per rotor and time"
                    )
                seen.add(tag)
        return ordered

    def _check_estimator(self) -> None:
        start, end, switch = (
            self.estimator_window_start_s,
            self.estimator_window_end_s,
            self.switch_time_s,
        )
        if not 0.0 <= start <= self.duration_s:
            raise _fail(
                "Scenario.estimator_window_start_s",
                start,
                f"a time in [0, duration_s = {self.duration_s:g}] s",
            )
        if end <= start:
            raise _fail(
                "Scenario.estimator_window_end_s",
                end,
                f"a time > estimator_window_start_s = {start:g} s",
            )
        if end > self.duration_s + TIME_TOLERANCE_S:
            raise _fail(
                "Scenario.estimator_window_end_s",
                end,
                f"a time <= duration_s = {self.duration_s:g} s (or estimate_load = false)",
            )
        if switch < end - TIME_TOLERANCE_S or switch > self.duration_s + TIME_TOLERANCE_S:
            raise _fail(
                "Scenario.switch_time_s",
                switch,
                f"a time in [estimator_window_end_s = {end:g}, duration_s = "
                f"{self.duration_s:g}] s (the estimate must exist before it is used)",
            )

    def _check_times(self) -> None:
        limit = self.duration_s + TIME_TOLERANCE_S
        for name in ("waypoints", "arm_targets", "load_mass_changes", "rotor_faults"):
            for i, e in enumerate(getattr(self, name)):
                if e.time_s > limit:
                    raise _fail(
                        f"Scenario.{name}[{i}].time_s",
                        e.time_s,
                        f"a time in [0, duration_s = {self.duration_s:g}] s",
                    )
        for i, d in enumerate(self.disturbances):
            if d.start_s > limit:
                raise _fail(
                    f"Scenario.disturbances[{i}].start_s",
                    d.start_s,
                    f"a time in [0, duration_s = {self.duration_s:g}] s",
                )
            if d.end_s > limit:
                raise _fail(
                    f"Scenario.disturbances[{i}].duration_s",
                    d.duration_s,
                    f"a span ending by duration_s = {self.duration_s:g} s "
                    f"(start_s = {d.start_s:g} s)",
                )

    def check_arm_limits(self, joint_limits_rad: Sequence[Sequence[float]]) -> None:
        """Raise :class:`ScenarioError` if an arm angle (initial or target) is outside limits.

        Args:
            joint_limits_rad: (lower, upper) per joint [rad], e.g. ``ArmParams.joint_limits_rad``
                (checked against the defaults on construction).
        """
        try:
            lims = np.asarray(joint_limits_rad, dtype=float)
        except (TypeError, ValueError):
            lims = np.zeros(0)
        if lims.shape != (3, 2) or not np.all(np.isfinite(lims)):
            raise _fail("joint_limits_rad", joint_limits_rad, "3 (lower, upper) pairs [rad]")
        items = [("Scenario.initial.arm_angles_rad", self.initial.arm_angles_rad)]
        items += [
            (f"Scenario.arm_targets[{i}].angles_rad", a.angles_rad)
            for i, a in enumerate(self.arm_targets)
        ]
        for where, angles in items:
            for j, x in enumerate(angles):
                lo, hi = lims[j]
                if not lo <= x <= hi:
                    raise ScenarioError(
                        f"{where}[{j}] = {x!r} rad ({math.degrees(x):.6g} deg) is outside the "
                        f"joint limits; expected a value in [{lo:g}, {hi:g}] rad "
                        f"([{math.degrees(lo):.6g}, {math.degrees(hi):.6g}] deg)"
                    )

    def replace(self, **changes: Any) -> Scenario:
        """A validated copy with some fields changed (``dataclasses.replace``)."""
        import dataclasses

        accepted = [f.name for f in fields(self)]
        unknown = [k for k in changes if k not in accepted]
        if unknown:
            raise ScenarioError(
                f"Scenario.replace: unknown field(s) {unknown}; accepted fields: {accepted}"
            )
        return dataclasses.replace(self, **changes)
