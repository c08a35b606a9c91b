"""Flying one chunk of a sweep's flights into rows.

:func:`fly_chunk` is the task a sweep sends to an executor (a module-level function, so that
process pools and Dask workers import it as ``quadmanip.sweep.flying.fly_chunk``): it flies
its flights, alone or as one batch, and makes each one's row: ``flight``, the swept values,
the metrics (those of :meth:`SimulationResult.metrics` and :data:`FLIGHT_METRICS`, vectors
one cell per component) and the :data:`DIAGNOSTIC_COLUMNS`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from .. import quaternion as quat
from ..results import SimulationResult
from ..scenario import Scenario
from ..simulation import ControllerConfig, simulate
from ..survival import SURVIVAL_COLUMNS, survival, survival_row

__all__ = ["FLIGHT_METRICS", "DIAGNOSTIC_COLUMNS", "fly_chunk", "convergence_time_s"]

FLIGHT_METRICS = (
    "initial_tilt_deg",
    "initial_rate_rad_s",
    "tilt_convergence_time_s",
    "convergence_time_s",
)
"""Metrics of a flight beyond :meth:`SimulationResult.metrics`:

* ``initial_tilt_deg``: tilt of z_b from world z at t = 0 [deg];
* ``initial_rate_rad_s``: norm of the initial body rate [rad/s];
* ``tilt_convergence_time_s``: the first recorded time from which the tilt stays below
  ``settle_tilt_deg`` to the end of the run [s]; NaN if it does not (or the run was
  stopped; a run need not survive, :mod:`quadmanip.survival`, to have converged in tilt);
* ``convergence_time_s``: the same with, in addition, the distance to the reference position
  below ``settle_position_error_m``.
"""

DIAGNOSTIC_COLUMNS = (*SURVIVAL_COLUMNS, "divergence_time_s", "divergence_cause")
"""Last columns of every row: the survival rule's verdict (:func:`quadmanip.survival.survival`:
survived, the first criterion that failed, its sentence), then the time [s] and cause of the
stop of a stopped run (NaN and empty otherwise)."""


def convergence_time_s(t_s: np.ndarray, ok: np.ndarray, completed: bool = True) -> float:
    """First time of ``t_s`` from which ``ok`` holds to the end (NaN if it does not hold at
    the last sample or the run was stopped: ``completed`` false)."""
    if not completed or ok.size == 0 or not ok[-1]:
        return math.nan
    bad = np.flatnonzero(~ok)
    return float(t_s[0]) if bad.size == 0 else float(t_s[bad[-1] + 1])


def _flight_metrics(result: SimulationResult, settings: Mapping[str, float]) -> dict[str, Any]:
    sc = result.scenario
    q0 = np.asarray(sc.initial.quat_wxyz, dtype=float)
    r22 = quat.rotation_matrix(q0)[2, 2]
    completed = result.diagnostic is None  # reached its end (not the survival rule)
    tilt_ok = result.tilt_deg() < settings["settle_tilt_deg"]
    dist_ok = (
        np.linalg.norm(result.position_error_m(), axis=1) < settings["settle_position_error_m"]
    )
    return {
        "initial_tilt_deg": math.degrees(math.acos(min(1.0, max(-1.0, r22)))),
        "initial_rate_rad_s": float(np.linalg.norm(sc.initial.angular_velocity_body_rad_s)),
        "tilt_convergence_time_s": convergence_time_s(result.t_s, tilt_ok, completed),
        "convergence_time_s": convergence_time_s(result.t_s, tilt_ok & dist_ok, completed),
    }


def _cells(name: str, value: Any) -> dict[str, Any]:
    """One cell, or one per component for a vector."""
    if isinstance(value, (list, tuple, np.ndarray)):
        flat = np.asarray(value, dtype=object).ravel().tolist() if np.ndim(value) else [value]
        if np.ndim(value) > 1:
            return {f"{name}[{i}]": v for i, v in enumerate(np.asarray(value).ravel().tolist())}
        return {f"{name}[{i}]": v for i, v in enumerate(flat)}
    return {name: value}


def _nan_if_none(value: Any) -> Any:
    return math.nan if value is None else value


def fly_chunk(
    flights: Sequence[tuple[int, dict[str, Any], Scenario, ControllerConfig]],
    metric_names: Sequence[str],
    settings: Mapping[str, float],
    batched: bool = False,
) -> list[dict[str, Any]]:
    """Fly some flights; one row (dict) per flight.

    ``batched``: fly them together, with :func:`quadmanip.batch.simulate_batch` (one batch per
    time step; the engine flies every scenario), else one by one with
    :func:`quadmanip.simulate`. This is the task a sweep sends to an executor (a module-level
    function, so that process pools and Dask workers can import it).
    """
    results: dict[int, SimulationResult] = {}
    if batched:
        from ..batch import simulate_batch

        by_dt: dict[float, list] = {}
        for f in flights:
            by_dt.setdefault(f[2].dt_s, []).append(f)
        for group in by_dt.values():
            batch = simulate_batch([f[2] for f in group], [f[3] for f in group])
            results.update({f[0]: r for f, r in zip(group, batch, strict=True)})
    rows = []
    for index, values, scenario, config in flights:
        result = results.get(index) or simulate(scenario, config=config)
        metrics = result.metrics(settings["metrics_after_s"])
        metrics.update(_flight_metrics(result, settings))
        row: dict[str, Any] = {"flight": index}
        for key, value in values.items():
            row.update(_cells(key, value))
        for name in metric_names:
            row.update(_cells(name, _nan_if_none(metrics.get(name))))
        diag = result.diagnostic
        row.update(survival_row(survival(result)))
        row["divergence_time_s"] = math.nan if diag is None else float(diag.time_s)
        row["divergence_cause"] = "" if diag is None else str(diag.cause)
        rows.append(row)
    return rows
