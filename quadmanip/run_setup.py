"""What a run of a :class:`~quadmanip.scenario.Scenario` starts from and follows, shared by
:mod:`quadmanip.simulation` (which re-exports every name) and :mod:`quadmanip.engine`: the
initial state, the reference schedule and the check of the loads against the certified range.
"""

from __future__ import annotations

import numpy as np

from . import quaternion as quat
from .control.certifier import DEFAULT_LOAD_RANGE_KG
from .errors import ScenarioError
from .events import first_step_at
from .interfaces import Reference
from .model import QuadManipModel
from .scenario import Scenario

__all__ = [
    "CERTIFIED_LOAD_RANGE_KG",
    "check_certified_loads",
    "initial_configuration",
    "reference_schedule",
]

CERTIFIED_LOAD_RANGE_KG = DEFAULT_LOAD_RANGE_KG
"""Load range [kg] the default gains are certified for (``certify_gains``' default)."""


def initial_configuration(model: QuadManipModel, scenario: Scenario):
    """``(q, v)`` of the scenario's initial state (``v``'s linear part in the base frame)."""
    ini = scenario.initial
    q = model.configuration(ini.position_world_m, ini.quat_wxyz, ini.arm_angles_rad)
    v = np.zeros(model.layout.nv)
    rot = quat.rotation_matrix(np.asarray(ini.quat_wxyz, dtype=float))
    lin = rot.T @ np.asarray(ini.linear_velocity_world_m_s, dtype=float)
    v[model.layout.base_linear_velocity] = lin[: model.layout.base_linear_velocity.stop]
    v[model.layout.base_angular_velocity] = ini.angular_velocity_body_rad_s
    return q, v


def check_certified_loads(
    scenario: Scenario, load_range_kg: tuple[float, float] | None = CERTIFIED_LOAD_RANGE_KG
) -> None:
    """Raise :class:`ScenarioError` if a load of ``scenario`` (the true load at t = 0, each
    load change, the controller's initial estimate) is outside ``load_range_kg`` [kg]."""
    if load_range_kg is None:
        return
    lo, hi = load_range_kg
    loads = [
        ("Scenario.load_mass_true_kg", scenario.load_mass_true_kg),
        ("Scenario.load_mass_estimate_initial_kg", scenario.load_mass_estimate_initial_kg),
    ]
    loads += [
        (f"Scenario.load_mass_changes[{i}].mass_kg", c.mass_kg)
        for i, c in enumerate(scenario.load_mass_changes)
    ]
    for where, mass in loads:
        if not lo <= mass <= hi:
            raise ScenarioError(
                f"{where} = {mass!r} kg is outside the load range the gains are certified "
                f"for; expected a mass in [{lo:g}, {hi:g}] kg. To fly it, copy "
                "quadmanip/gains/paper.toml, set [certifier] load_mass_range_kg to cover "
                f"{mass!r} kg and run with --gains FILE: if 'quadmanip check-gains --gains "
                "FILE' passes, that range is certified; if it fails, the run flies "
                "uncertified and says so (in Python: ControllerConfig("
                "certified_load_range_kg=None))"
            )


def reference_schedule(scenario: Scenario, n_steps: int) -> tuple[list[int], list[Reference]]:
    """The scenario's references as change points: ``(steps, references)`` with
    ``references[i]`` in force from step ``steps[i]`` on (``steps[0] == 0``); waypoints and
    arm targets change at the first step at or after their time."""
    dt = scenario.dt_s
    changes = {0}
    for event in (*scenario.waypoints, *scenario.arm_targets):
        k = first_step_at(event.time_s, dt, n_steps)
        if k is not None:
            changes.add(k)
    steps = sorted(changes)
    refs = []
    for k in steps:
        ref = scenario.reference_at(k * dt)
        refs.append(Reference(ref.position_world_m, ref.yaw_rad, scenario.arm_target_at(k * dt)))
    return steps, refs
