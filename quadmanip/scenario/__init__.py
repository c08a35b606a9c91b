"""Simulation scenarios: frozen, validated descriptions of one closed-loop run.

A :class:`Scenario` says what happens and when (references, arm moves, pushes, load and rotor
events, sensor noise, ground and air), never how it is simulated step by step (that is
:mod:`quadmanip.simulation`). A scenario file is flat TOML: top-level keys, four tables and
arrays of tables for the events; every key names its unit, every numeric key has its range
in :data:`BOUNDS`, and a run fits in memory (at most :data:`MAX_RECORDED_SAMPLES` recorded
samples and :data:`MAX_STEPS` steps). Every key, with its unit and default, is listed in
the README, section "Your own scenarios and gains", subsection "Every key of a scenario
file". Built-in scenarios ship as TOML files in ``quadmanip/scenarios/``
(:func:`builtin_scenarios`, :func:`load_scenario`).

Modules: :mod:`.tables` (the tables), :mod:`.dated_events` (the events), :mod:`.definition`
(:class:`Scenario` and its validation), :mod:`.timeline` (queries at a time and over times),
:mod:`.toml_form` (keys to fields and back), :mod:`.bases` (reading TOML, ``base`` chains),
:mod:`.builtin` (the shipped files), :mod:`.loading` (:func:`load_scenario`).
"""

from __future__ import annotations

from ..scenario_bounds import (  # the range table and its limits, re-exported
    BOUNDS,
    MAX_ANGLE_RAD,
    MAX_DURATION_S,
    MAX_POSITION_M,
    MAX_RECORDED_SAMPLES,
    MAX_STEPS,
    RECORDED_BYTES_PER_SAMPLE,
    Bound,
)
from .bases import MAX_BASE_DEPTH as MAX_BASE_DEPTH
from .builtin import builtin_scenarios
from .dated_events import (
    _EVENT_FIELDS as _EVENT_FIELDS,  # the schema, read by tests/test_scenario.py
)
from .dated_events import (
    DISTURBANCE_FRAMES,
    TIME_TOLERANCE_S,
    ArmTarget,
    Disturbance,
    LoadMassChange,
    PositionWaypoint,
    RotorFault,
)
from .definition import CONTROLLER_VARIANTS, GAMMA_ARM_FORMS, PLANT_TYPES, Scenario
from .loading import load_scenario
from .tables import _TABLE_FIELDS as _TABLE_FIELDS  # the schema, read by the tests
from .tables import Aerodynamics, Ground, InitialState, MeasurementNoise
from .timeline import Reference, ScenarioEvent

__all__ = [
    "TIME_TOLERANCE_S",
    "Bound",
    "BOUNDS",
    "MAX_DURATION_S",
    "MAX_STEPS",
    "MAX_RECORDED_SAMPLES",
    "RECORDED_BYTES_PER_SAMPLE",
    "MAX_POSITION_M",
    "MAX_ANGLE_RAD",
    "DISTURBANCE_FRAMES",
    "GAMMA_ARM_FORMS",
    "PLANT_TYPES",
    "CONTROLLER_VARIANTS",
    "InitialState",
    "PositionWaypoint",
    "ArmTarget",
    "Disturbance",
    "LoadMassChange",
    "RotorFault",
    "MeasurementNoise",
    "Ground",
    "Aerodynamics",
    "Reference",
    "ScenarioEvent",
    "Scenario",
    "load_scenario",
    "builtin_scenarios",
]
