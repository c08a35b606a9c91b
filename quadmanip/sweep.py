"""Many flights: a grid or random draws of scenario and gain parameters, one row per flight.

:func:`sweep` takes a :class:`SweepSpec` (built in Python or read from TOML with
:func:`load_sweep`), makes every flight's :class:`~quadmanip.scenario.Scenario` and
:class:`~quadmanip.simulation.ControllerConfig` up front (so a bad value is refused before
anything flies), flies them in chunks (in this process, or on any
``concurrent.futures.Executor``: a ``ProcessPoolExecutor``, or a ``dask.distributed`` cluster
through ``client.get_executor()``) and returns a :class:`SweepTable`: the flight index, the
swept parameters, the metrics and the diagnostic (the survival rule's verdict,
:mod:`quadmanip.survival`, and the divergence time and cause of a stopped run).
The table does not depend on where or in which order the flights ran.

Parameters are named by their path in the scenario's TOML schema (:mod:`quadmanip.scenario`):
``load_mass_true_kg``, ``initial.quat_wxyz``, ``arm_targets[0].angles_deg``,
``disturbances[0].force_world_N[1]``; gains by ``gains.`` and their path in the gains file
(``gains.attitude.lambda``, ``gains.attitude.rho[2]``, ``gains.position.z.a1``). A vector
parameter gives one column per component (``initial.quat_wxyz[0]`` ...).

Random draws (one ``numpy`` generator seeded with ``seed``, so a sweep is reproducible)::

    {distribution = "uniform", low = L, high = H}          # scalar or per component
    {distribution = "normal", mean = M, std = S}
    {distribution = "choice", values = [...]}
    {distribution = "uniform_quaternion", min_tilt_deg = 0, max_tilt_deg = 180}
        # uniform on S³ (uniform attitude), optionally restricted to a band of tilt of z_b
    {distribution = "uniform_ball", radius = R}            # 3-vector uniform in a ball

TOML file (``quadmanip sweep FILE.toml --out DIR``)::

    name = "domain_of_attraction"  # a plain file name: DIR/<name>.csv, DIR/<name>.png
    base = "paper"                 # built-in scenario or a scenario file (relative path)
    metrics = ["tilt_convergence_time_s", "max_tilt_deg_after_15s"]   # default: all
    metrics_after_s = 15.0         # the settle time of SimulationResult.metrics
    settle_tilt_deg = 5.0          # convergence: tilt below this ...
    settle_position_error_m = 0.5  # ... and distance to the reference below this [m]
    certified_load_range_kg = [0.0, 0.11]  # or false: fly uncertified
    chunk_size = 8                 # flights per batch (batched = true)
    batched = false                # true: each chunk flies as one batch (quadmanip.batch)

    [scenario]                     # keys of the scenario schema, for every flight
    duration_s = 20.0
    [gains]                        # the gains file's tables, for every flight
    [gains.attitude]
    lambda = [0.015, 0.015, 0.025]

    [grid]                         # one list of values per parameter: Cartesian product
    load_mass_true_kg = [0.0, 0.05, 0.11]

    [random]                       # or random draws (not both)
    seed = 1
    [[random.draws]]               # groups of draws, each with its own distributions
    count = 400
    "initial.quat_wxyz" = {distribution = "uniform_quaternion"}

    [figure]                       # the summary figure: y against x
    x = "initial_tilt_deg"
    y = "tilt_convergence_time_s"
    # group = "arm_targets[0].angles_deg"   # optional: one series per value

Metrics: the keys of :meth:`SimulationResult.metrics` (vectors give one column per component;
the wall-clock time and real-time factor are left out by default: they change from run to
run) and the flight metrics of :data:`FLIGHT_METRICS`.
"""

from __future__ import annotations

import contextlib
import copy
import csv
import math
import re
import sys
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import Executor, as_completed
from dataclasses import dataclass, field
from itertools import product
from pathlib import Path
from typing import Any

import numpy as np

from . import quaternion as quat
from ._lifeline import raise_if_stop_requested
from .errors import QuadmanipError
from .gains_file import config_from_gains_tables, gains_tables
from .results import SimulationResult
from .scenario import Scenario, load_scenario
from .scenario_bounds import BOUNDS
from .simulation import ControllerConfig, check_certified_loads, simulate
from .survival import SURVIVAL_COLUMNS, survival, survival_row

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

__all__ = [
    "SweepError",
    "SweepSpec",
    "SweepTable",
    "Flight",
    "DISTRIBUTIONS",
    "FLIGHT_METRICS",
    "DIAGNOSTIC_COLUMNS",
    "sweep",
    "load_sweep",
    "fly_chunk",
    "convergence_time_s",
    "spec_fingerprint",
    "check_chunk_memory",
    "check_chunk_size",
    "column_label",
]

DISTRIBUTIONS = ("uniform", "normal", "choice", "uniform_quaternion", "uniform_ball")
"""Random distributions a parameter may be drawn from (see the module docstring)."""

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

_NOT_BY_DEFAULT = {
    "scenario",
    "settle_time_s",
    "wall_time_s",
    "real_time_factor",
    "diverged",
    "divergence_time_s",
    "divergence_cause",
}
_FILE_STEM = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_.+=-]{0,119}")
_PREPARE_BAR_FROM = 2000  # flights: from this many, building them shows a progress bar
_PATH_PART = re.compile(r"^([A-Za-z_][A-Za-z0-9_]*)((?:\[\d+\])*)$")


class SweepError(QuadmanipError, ValueError):
    """A sweep specification is malformed (unknown parameter, distribution, metric, ...)."""


def check_chunk_size(size: Any, what: str = "chunk_size") -> int:
    """``size`` as an int within ``BOUNDS["SweepSpec.chunk_size"]``, else a SweepError."""
    bound = BOUNDS["SweepSpec.chunk_size"]
    ok = isinstance(size, int) and not isinstance(size, bool)
    if not ok or not bound.lo <= size <= bound.hi:
        raise SweepError(
            f"{what} = {size!r} is not accepted: expected an integer number of flights per "
            f"task in [{int(bound.lo)}, {int(bound.hi)}]"
        )
    return size


def _is_numeric(value: Any) -> bool:
    if isinstance(value, (list, tuple)):
        return all(_is_numeric(v) for v in value)
    return isinstance(value, (int, float, np.integer, np.floating, bool, np.bool_))


# ------------------------------------------------------------------------------ paths
def _parse_path(path: str) -> list[str | int]:
    """``"arm_targets[0].angles_deg[1]"`` -> ``["arm_targets", 0, "angles_deg", 1]``."""
    if not isinstance(path, str) or not path:
        raise SweepError(f"a parameter name must be a non-empty string; got {path!r}")
    parts: list[str | int] = []
    for piece in path.split("."):
        match = _PATH_PART.match(piece)
        if match is None:
            raise SweepError(
                f"parameter {path!r}: {piece!r} is not a key with optional [index] parts "
                "(e.g. 'initial.quat_wxyz', 'arm_targets[0].angles_deg')"
            )
        parts.append(match.group(1))
        parts += [int(i) for i in re.findall(r"\[(\d+)\]", match.group(2))]
    return parts


def _unit_siblings(key: str) -> list[str]:
    """Other spellings of the same scenario field (``x_deg`` for ``x_rad`` and back)."""
    for a, b in (("_deg_s", "_rad_s"), ("_rad_s", "_deg_s"), ("_deg", "_rad"), ("_rad", "_deg")):
        if key.endswith(a):
            return [key[: -len(a)] + b]
    return []


def _set_path(data: Any, parts: list[str | int], value: Any, where: str) -> None:
    """Set ``data[parts...] = value`` in nested dicts / lists (lists of tables, vectors)."""
    node = data
    for depth, part in enumerate(parts[:-1]):
        nxt = parts[depth + 1]
        if isinstance(part, int):
            if not isinstance(node, list) or part >= len(node):
                size = len(node) if isinstance(node, list) else "no"
                raise SweepError(f"{where}: index [{part}] is out of range ({size} items)")
            node = node[part]
            continue
        if not isinstance(node, dict):
            raise SweepError(f"{where}: {part!r} is not inside a table")
        if part not in node:
            sibling = next((s for s in _unit_siblings(part) if s in node), None)
            if sibling is not None and isinstance(nxt, int):
                # a component in the other unit: convert the vector first
                factor = math.degrees(1.0) if part.endswith(("_deg", "_deg_s")) else None
                factor = factor or math.radians(1.0)
                node[part] = [float(x) * factor for x in node.pop(sibling)]
            else:
                node[part] = {} if isinstance(nxt, str) else []
        node = node[part]
    last = parts[-1]
    if isinstance(last, int):
        if not isinstance(node, list) or last >= len(node):
            raise SweepError(f"{where}: index [{last}] is out of range")
        node[last] = value
        return
    if not isinstance(node, dict):
        raise SweepError(f"{where}: {last!r} is not inside a table")
    for sibling in _unit_siblings(last):
        node.pop(sibling, None)
    node[last] = value


def _merge(base: dict, overrides: Mapping, where: str) -> None:
    """Tables merge key by key, everything else replaces (as a scenario's ``base``)."""
    for key, value in overrides.items():
        if isinstance(value, Mapping) and isinstance(base.get(key), dict):
            _merge(base[key], value, f"{where}.{key}")
        else:
            for sibling in _unit_siblings(key):
                base.pop(sibling, None)
            base[key] = copy.deepcopy(value)


def _plain(value: Any) -> Any:
    """numpy values and tuples as plain Python (TOML-like) values."""
    if isinstance(value, np.ndarray):
        return [_plain(v) for v in value.tolist()]
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, np.generic):
        return value.item()
    return value


# ------------------------------------------------------------------------ distributions
def _vector_or_scalar(value: Any, where: str) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise SweepError(f"{where} must be a number or a list of numbers; got {value!r}") from None
    if arr.ndim > 1 or not np.all(np.isfinite(arr)):
        raise SweepError(f"{where} must be a finite number or list of numbers; got {value!r}")
    return arr


def _check_distribution(name: str, dist: Any) -> dict[str, Any]:
    where = f"random parameter {name!r}"
    if not isinstance(dist, Mapping) or "distribution" not in dist:
        raise SweepError(
            f"{where} must be a table with a 'distribution' key, one of {DISTRIBUTIONS}; "
            f"got {dist!r}"
        )
    dist = dict(dist)
    kind = dist.pop("distribution")
    accepted = {
        "uniform": ("low", "high"),
        "normal": ("mean", "std"),
        "choice": ("values",),
        "uniform_quaternion": ("min_tilt_deg", "max_tilt_deg"),
        "uniform_ball": ("radius",),
    }
    if kind not in accepted:
        raise SweepError(f"{where}: distribution {kind!r} is not one of {DISTRIBUTIONS}")
    for key in dist:
        if key not in accepted[kind]:
            raise SweepError(
                f"{where}: unknown key {key!r} for {kind!r}; accepted: {list(accepted[kind])}"
            )
    out: dict[str, Any] = {"distribution": kind}
    if kind == "uniform":
        lo = _vector_or_scalar(dist.get("low"), f"{where}.low")
        hi = _vector_or_scalar(dist.get("high"), f"{where}.high")
        if lo.shape != hi.shape or np.any(hi < lo):
            raise SweepError(f"{where}: need low <= high of the same size; got {lo}, {hi}")
        out.update(low=lo, high=hi)
    elif kind == "normal":
        mean = _vector_or_scalar(dist.get("mean"), f"{where}.mean")
        std = _vector_or_scalar(dist.get("std"), f"{where}.std")
        if np.any(std < 0) or (std.shape and mean.shape and std.shape != mean.shape):
            raise SweepError(f"{where}: need std >= 0 of the size of mean; got {std}")
        out.update(mean=mean, std=std)
    elif kind == "choice":
        values = dist.get("values")
        if not isinstance(values, (list, tuple)) or not values:
            raise SweepError(f"{where}.values must be a non-empty list; got {values!r}")
        out["values"] = list(values)
    elif kind == "uniform_quaternion":
        lo = float(_vector_or_scalar(dist.get("min_tilt_deg", 0.0), f"{where}.min_tilt_deg"))
        hi = float(_vector_or_scalar(dist.get("max_tilt_deg", 180.0), f"{where}.max_tilt_deg"))
        if not 0.0 <= lo <= hi <= 180.0:
            raise SweepError(
                f"{where}: need 0 <= min_tilt_deg <= max_tilt_deg <= 180; got {lo}, {hi}"
            )
        out.update(min_tilt_deg=lo, max_tilt_deg=hi)
    else:
        radius = float(_vector_or_scalar(dist.get("radius"), f"{where}.radius"))
        if radius < 0:
            raise SweepError(f"{where}.radius must be >= 0; got {radius!r}")
        out["radius"] = radius
    return out


def _draw(dist: Mapping[str, Any], rng: np.random.Generator) -> Any:
    kind = dist["distribution"]
    if kind == "uniform":
        return _plain(rng.uniform(dist["low"], dist["high"]))
    if kind == "normal":
        return _plain(rng.normal(dist["mean"], dist["std"]))
    if kind == "choice":
        return copy.deepcopy(dist["values"][int(rng.integers(len(dist["values"])))])
    if kind == "uniform_ball":
        direction = rng.normal(size=3)
        direction /= np.linalg.norm(direction)
        return _plain(direction * dist["radius"] * rng.uniform() ** (1.0 / 3.0))
    # uniform_quaternion: z_b uniform on the sphere (cos tilt uniform) within the tilt band,
    # yaw about z_b uniform: uniform on SO(3) when the band is [0, 180] deg.
    c_hi = math.cos(math.radians(dist["min_tilt_deg"]))
    c_lo = math.cos(math.radians(dist["max_tilt_deg"]))
    cos_tilt = rng.uniform(c_lo, c_hi)
    azimuth = rng.uniform(0.0, 2.0 * math.pi)
    yaw = rng.uniform(0.0, 2.0 * math.pi)
    tilt = math.acos(min(1.0, max(-1.0, cos_tilt)))
    axis = np.array([-math.sin(azimuth), math.cos(azimuth), 0.0])  # tilts e3 towards azimuth
    q_tilt = quat.from_axis_angle(axis, tilt)
    q_yaw = quat.from_axis_angle(np.array([0.0, 0.0, 1.0]), yaw)
    q = quat.multiply(q_tilt, q_yaw)
    return _plain(q / np.linalg.norm(q))


# ----------------------------------------------------------------------------- the spec
@dataclass(frozen=True)
class Flight:
    """One flight of a sweep: its index, swept values, scenario and controller configuration."""

    index: int
    values: dict[str, Any]
    scenario: Scenario
    config: ControllerConfig


@dataclass(frozen=True)
class SweepSpec:
    """What to sweep (see the module docstring for the TOML form of each field).

    Attributes:
        base: The base scenario (a :class:`Scenario`, a built-in name or a TOML path).
        name: Name of the sweep (file names, figure title).
        description: Free text.
        scenario: Scenario keys (TOML schema) applied to every flight, tables merging.
        gains: Gains (gains-file tables) applied to every flight.
        grid: ``{parameter: [values...]}``, flown as the Cartesian product (first key slowest).
        random: Groups of draws ``({"count": n, parameter: distribution, ...}, ...)``.
        seed: Seed of the random draws.
        metrics: Metric names (``None``: every deterministic one).
        metrics_after_s: ``settle_time_s`` of :meth:`SimulationResult.metrics` [s].
        settle_tilt_deg: Convergence threshold on the tilt [deg].
        settle_position_error_m: Convergence threshold on the distance to the reference [m].
        certified_load_range_kg: Load range [kg] the gains must be certified for (``None``:
            fly uncertified); flights outside it are refused before any flies.
        chunk_size: Flights flown together as one batch (with ``batched``); a sweep that is
            not batched sends each flight as its own task, so that progress and ``on_row``
            follow every flight. At most ``BOUNDS["SweepSpec.chunk_size"]``.
        batched: Fly each chunk's flights together (:func:`quadmanip.batch.simulate_batch`;
            a flight's result then agrees with its single run to round-off, ~1e-10, and the
            table is bit-identical for a given chunk size wherever the chunks run).
        figure: ``{"x": column, "y": column, "group": parameter}`` of the summary figure
            (default: the first swept column and the first metric; no grouping).
    """

    base: Scenario | str | Path = "paper"
    name: str = "sweep"
    description: str = ""
    scenario: Mapping[str, Any] = field(default_factory=dict)
    gains: Mapping[str, Any] = field(default_factory=dict)
    grid: Mapping[str, Sequence[Any]] | None = None
    random: Sequence[Mapping[str, Any]] | None = None
    seed: int = 0
    metrics: Sequence[str] | None = None
    metrics_after_s: float = 15.0
    settle_tilt_deg: float = 5.0
    settle_position_error_m: float = math.inf
    certified_load_range_kg: tuple[float, float] | None = ControllerConfig().certified_load_range_kg
    chunk_size: int = 8
    batched: bool = False
    figure: Mapping[str, str] = field(default_factory=dict)

    def __post_init__(self) -> None:
        o = "SweepSpec"
        if not isinstance(self.base, Scenario):
            try:
                object.__setattr__(self, "base", load_scenario(self.base))
            except QuadmanipError as exc:
                raise SweepError(f"{o}.base: {exc}") from None
        if not isinstance(self.name, str) or not _FILE_STEM.fullmatch(self.name):
            raise SweepError(
                f"{o}.name = {self.name!r} is not accepted: it names the files <name>.csv and "
                "<name>.png inside --out, so it must be a plain file name (letters, digits, "
                "_ . + = -; no '/', no leading '.' or '-', at most 120 characters)"
            )
        if (self.grid is None) == (self.random is None):
            raise SweepError(f"{o}: give exactly one of grid and random; got both or neither")
        if self.grid is not None:
            if not isinstance(self.grid, Mapping) or not self.grid:
                raise SweepError(f"{o}.grid must be a non-empty table of lists; got {self.grid!r}")
            for key, values in self.grid.items():
                _parse_path(key)
                if not isinstance(values, (list, tuple)) or not values:
                    raise SweepError(
                        f"{o}.grid[{key!r}] must be a non-empty list of values; got {values!r}"
                    )
        else:
            groups = self.random
            if isinstance(groups, Mapping) or not isinstance(groups, Sequence) or not groups:
                raise SweepError(f"{o}.random must be a non-empty list of draw groups")
            checked = []
            for i, group in enumerate(groups):
                if not isinstance(group, Mapping):
                    raise SweepError(f"{o}.random[{i}] must be a table; got {group!r}")
                group = dict(group)
                if set(group) == {"count", "parameters"} and isinstance(
                    group["parameters"], Mapping
                ):
                    group = {"count": group["count"], **group["parameters"]}  # already checked
                count = group.pop("count", None)
                if not isinstance(count, int) or isinstance(count, bool) or count < 1:
                    raise SweepError(
                        f"{o}.random[{i}].count must be an integer >= 1; got {count!r}"
                    )
                if not group:
                    raise SweepError(f"{o}.random[{i}] draws no parameter")
                dists = {}
                for key, dist in group.items():
                    _parse_path(key)
                    dists[key] = _check_distribution(key, dist)
                checked.append({"count": count, "parameters": dists})
            object.__setattr__(self, "random", tuple(checked))
        if not isinstance(self.seed, int) or isinstance(self.seed, bool) or self.seed < 0:
            raise SweepError(f"{o}.seed must be an integer >= 0; got {self.seed!r}")
        for name in ("metrics_after_s", "settle_tilt_deg", "settle_position_error_m"):
            value = getattr(self, name)
            if not isinstance(value, (int, float)) or isinstance(value, bool) or not value > 0:
                raise SweepError(f"{o}.{name} must be a number > 0; got {value!r}")
        if not isinstance(self.batched, bool):
            raise SweepError(f"{o}.batched must be true or false; got {self.batched!r}")
        check_chunk_size(self.chunk_size, f"{o}.chunk_size")
        self._check_parameters()
        n = self.n_flights
        bound = BOUNDS["SweepSpec.flights"]
        if n > bound.hi:
            raise SweepError(
                f"{o}: {n:,} flights is not accepted: a sweep flies at most {int(bound.hi):,} "
                "(fewer grid values or a smaller count; split a larger study into sweeps)"
            )
        if self.metrics is not None:
            if isinstance(self.metrics, str) or not all(isinstance(m, str) for m in self.metrics):
                raise SweepError(f"{o}.metrics must be a list of names; got {self.metrics!r}")
            known = self.known_metrics()
            for m in self.metrics:
                if m not in known:
                    raise SweepError(f"{o}.metrics: unknown metric {m!r}; accepted: {known}")
            object.__setattr__(self, "metrics", tuple(self.metrics))
        if not isinstance(self.figure, Mapping):
            raise SweepError(f"{o}.figure must be a table (x, y, group); got {self.figure!r}")
        for key in self.figure:
            if key not in ("x", "y", "group"):
                raise SweepError(f"{o}.figure: unknown key {key!r}; accepted: x, y, group")
        self._check_figure()

    # ------------------------------------------------------------------------ checks
    def _check_parameters(self) -> None:
        """Refuse one quantity swept twice in two units (``yaw_rad`` and ``yaw_deg``): which
        one flies would depend on the order, and the table would record the other."""
        seen: dict[str, str] = {}  # quantity -> first parameter naming it
        for name in self.parameters:
            head, _, last = name.rpartition(".")
            key = re.sub(r"(\[\d+\])+$", "", last)
            unit = next((u for u in ("_deg_s", "_rad_s", "_deg", "_rad") if key.endswith(u)), "")
            if not unit:
                continue
            quantity = f"{head}.{key[: -len(unit)]}{'_s' if unit.endswith('_s') else ''}"
            first = seen.setdefault(quantity, name)
            first_key = re.sub(r"(\[\d+\])+$", "", first.rpartition(".")[2])
            if not first_key.endswith(unit):
                raise SweepError(
                    f"SweepSpec: {first!r} and {name!r} sweep the same quantity in two units; "
                    "sweep only one of them"
                )

    def _numeric_columns(self) -> tuple[set[str], set[str]]:
        """Names a figure may plot as x or y (numeric) and every name it may group by."""
        numeric = {"flight", "divergence_time_s", "survived"}
        every = set(numeric) | {"divergence_cause", "survival_failed", "survival_detail"}
        probe = SimulationResult.allocate(self.base, _series_layout(), n_samples=1)
        with np.errstate(all="ignore"):
            probe_metrics = probe.metrics(self.metrics_after_s)
        for name in self.metric_names():
            every.add(name)
            if not isinstance(probe_metrics.get(name), str):
                numeric.add(name)
        for name in self.parameters:
            every.add(name)
            samples = self._sample_values(name)
            if all(_is_numeric(v) for v in samples):
                numeric.add(name)
        return numeric, every

    def _sample_values(self, name: str) -> list[Any]:
        if self.grid is not None:
            return list(self.grid[name])
        out: list[Any] = []
        for group in self.random:
            dist = group["parameters"].get(name)
            if dist is not None and dist["distribution"] == "choice":
                out += list(dist["values"])
            elif dist is not None:
                out.append(0.0)
        return out

    def _check_figure(self) -> None:
        """The ``figure`` table names columns the table will have, numeric ones as x and y
        (checked before any flight flies)."""
        if not self.figure:
            return
        numeric, every = self._numeric_columns()
        for key in ("x", "y", "group"):
            if key not in self.figure:
                continue
            value = self.figure[key]
            base = re.sub(r"\[\d+\]$", "", value) if isinstance(value, str) else value
            allowed = every if key == "group" else numeric
            if not isinstance(value, str) or base not in allowed:
                kind = "a column" if key == "group" else "a numeric column"
                why = (
                    f" ({value!r} is text)" if isinstance(value, str) and base in every else ""
                )
                raise SweepError(
                    f"SweepSpec.figure.{key} = {value!r} is not accepted{why}: expected {kind} "
                    f"of the table: {sorted(allowed)}"
                )

    # ------------------------------------------------------------------------ metrics
    def known_metrics(self) -> list[str]:
        """Every metric name this sweep can report."""
        probe = SimulationResult.allocate(self.base, _series_layout(), n_samples=1)
        with np.errstate(all="ignore"):
            keys = list(probe.metrics(self.metrics_after_s))
        return [k for k in keys if k not in ("divergence_time_s", "divergence_cause")] + list(
            FLIGHT_METRICS
        )

    def metric_names(self) -> tuple[str, ...]:
        """The metrics of the table (the default: all deterministic ones)."""
        if self.metrics is not None:
            return tuple(self.metrics)
        return tuple(m for m in self.known_metrics() if m not in _NOT_BY_DEFAULT)

    @property
    def n_flights(self) -> int:
        """How many flights the sweep flies (counted, not built)."""
        if self.grid is not None:
            return math.prod(len(v) for v in self.grid.values())
        return sum(group["count"] for group in self.random)

    @property
    def parameters(self) -> tuple[str, ...]:
        """Swept parameter names, in column order."""
        if self.grid is not None:
            return tuple(self.grid)
        names: list[str] = []
        for group in self.random:
            names += [k for k in group["parameters"] if k not in names]
        return tuple(names)

    # ------------------------------------------------------------------------ flights
    def values(self) -> list[dict[str, Any]]:
        """The swept values of each flight, in flight order."""
        if self.grid is not None:
            keys = list(self.grid)
            return [
                {k: copy.deepcopy(v) for k, v in zip(keys, combo, strict=True)}
                for combo in product(*(self.grid[k] for k in keys))
            ]
        rng = np.random.default_rng(self.seed)
        out = []
        for group in self.random:
            for _ in range(group["count"]):
                out.append({k: _draw(d, rng) for k, d in group["parameters"].items()})
        return out

    def flights(self, progress: bool = False) -> list[Flight]:
        """Every flight's scenario and configuration, validated (raises :class:`SweepError`
        naming the flight and the value for the first bad one); ``progress``: show a bar
        while they are built (about 1 ms per flight)."""
        base_scenario = self.base.to_dict()
        _merge(base_scenario, _plain_tree(self.scenario), "scenario")
        base_gains = gains_tables(ControllerConfig())
        _merge(base_gains, _plain_tree(self.gains), "gains")
        from .params import ArmParams

        joint_limits = ArmParams().joint_limits_rad  # the vehicle every flight flies
        flights = []
        bar = _progress(self.n_flights, f"{self.name}: preparing", progress and
                        self.n_flights >= _PREPARE_BAR_FROM)  # fmt: skip
        for index, values in enumerate(self.values()):
            bar.update(1)
            sc, gains = copy.deepcopy(base_scenario), copy.deepcopy(base_gains)
            for key, value in values.items():
                parts = _parse_path(key)
                if parts[0] == "gains":
                    _set_path(gains, parts[1:], _plain(value), f"flight {index}: {key}")
                else:
                    _set_path(sc, parts, _plain(value), f"flight {index}: {key}")
            where = f"flight {index} ({_describe(values)})"
            try:
                scenario = Scenario.from_dict(sc, where="scenario")
                check_certified_loads(scenario, self.certified_load_range_kg)
                scenario.check_arm_limits(joint_limits)
            except QuadmanipError as exc:
                raise SweepError(f"{where}: {exc}") from None
            config = config_from_gains_tables(
                gains, self.certified_load_range_kg, where, SweepError
            )
            flights.append(Flight(index, values, scenario, config))
        bar.close()
        return flights


def _plain_tree(value: Any) -> Any:
    if isinstance(value, Mapping):
        return {k: _plain_tree(v) for k, v in value.items()}
    return _plain(value)


def _describe(values: Mapping[str, Any]) -> str:
    text = ", ".join(f"{k} = {v!r}" for k, v in values.items())
    return text if len(text) < 200 else text[:197] + "..."


def _series_layout():
    from .model import QuadManipModel
    from .results import SeriesLayout

    if not hasattr(_series_layout, "cache"):
        _series_layout.cache = SeriesLayout.from_state_layout(QuadManipModel.from_params().layout)
    return _series_layout.cache


# ------------------------------------------------------------------------------- flying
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

    ``batched``: fly together, with :func:`quadmanip.batch.simulate_batch`, the flights it
    models (same time step; no sensor noise, no motor lag), the others one by one with
    :func:`quadmanip.simulate`. This is the task a sweep sends to an executor (a module-level
    function, so that process pools and Dask workers can import it).
    """
    results: dict[int, SimulationResult] = {}
    if batched:
        from .batch import batch_supports, simulate_batch

        together = [f for f in flights if batch_supports(f[2], f[3]) is None]
        by_dt: dict[float, list] = {}
        for f in together:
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


# -------------------------------------------------------------------------------- table
@dataclass
class SweepTable:
    """One row per flight: ``flight``, the swept parameters, the metrics, the diagnostic.

    Attributes:
        columns: Column names, in order.
        rows: One dict per flight (flight order), keys = ``columns``.
        spec: The sweep that made it (``None`` for a table read from CSV).
    """

    columns: tuple[str, ...]
    rows: list[dict[str, Any]]
    spec: SweepSpec | None = None

    def __len__(self) -> int:
        return len(self.rows)

    def column(self, name: str) -> np.ndarray:
        """One column as an array (floats for numbers, bools, objects for text)."""
        if name not in self.columns:
            raise SweepError(f"no column {name!r}; columns: {list(self.columns)}")
        values = [r.get(name) for r in self.rows]
        if all(isinstance(v, (bool, np.bool_)) for v in values):
            return np.array(values, dtype=bool)
        try:
            return np.array([_nan_if_none(v) for v in values], dtype=float)
        except (TypeError, ValueError):
            return np.array(values, dtype=object)

    def __eq__(self, other: object) -> bool:
        """Same columns and the same values (NaN equals NaN), bit for bit."""
        if not isinstance(other, SweepTable) or self.columns != other.columns:
            return False
        if len(self.rows) != len(other.rows):
            return False
        for a, b in zip(self.rows, other.rows, strict=True):
            for c in self.columns:
                x, y = a.get(c), b.get(c)
                same_nan = isinstance(x, float) and isinstance(y, float) and x != x and y != y
                if not (same_nan or (type(x) is type(y) and x == y)):
                    return False
        return True

    def to_csv(self, path: str | Path) -> Path:
        """Write the table as CSV (floats with every digit, so that reading it back is exact;
        NaN as ``nan``, booleans as ``true``/``false``) atomically; returns the path."""
        from ._files import atomic_write

        path = Path(path)
        with atomic_write(path, "w") as fh:
            writer = csv.writer(fh, lineterminator="\n")
            writer.writerow(self.columns)
            for row in self.rows:
                writer.writerow([_csv_cell(row.get(c)) for c in self.columns])
        return path

    @classmethod
    def read_csv(cls, path: str | Path) -> SweepTable:
        """Read a table written by :meth:`to_csv`; a file that is not one (empty, unreadable,
        rows of another width, no ``flight`` column) raises :class:`SweepError` naming it."""
        if not isinstance(path, (str, Path)) or not str(path).strip():
            raise SweepError(f"path must be the path of a sweep table (CSV); got {path!r}")
        try:
            with open(path, newline="", encoding="utf-8") as fh:
                lines = list(csv.reader(fh))
        except (OSError, UnicodeDecodeError, csv.Error) as exc:
            raise SweepError(f"cannot read the sweep table {str(path)!r}: {exc}") from None
        if not lines or "flight" not in lines[0]:
            raise SweepError(
                f"{str(path)!r} is not a sweep table: expected a header row with a 'flight' "
                f"column; got {lines[0][:5] if lines else 'an empty file'!r}"
            )
        columns = tuple(lines[0])
        rows = []
        for number, line in enumerate(lines[1:], start=2):
            if len(line) != len(columns):
                raise SweepError(
                    f"{str(path)!r} line {number}: {len(line)} cells for {len(columns)} columns"
                )
            try:
                rows.append({c: _parse_cell(c, v) for c, v in zip(columns, line, strict=True)})
            except ValueError:
                raise SweepError(
                    f"{str(path)!r} line {number}: flight {line[columns.index('flight')]!r} is "
                    "not a flight number"
                ) from None
        return cls(columns, rows)

    def by_flight(self) -> dict[int, dict[str, Any]]:
        """The rows by flight index (``sweep(..., done=table.by_flight())`` resumes)."""
        return {int(r["flight"]): r for r in self.rows}

    def to_pandas(self):
        """A ``pandas.DataFrame`` of the table (needs pandas, not a dependency)."""
        try:
            import pandas as pd
        except ImportError:
            raise QuadmanipError(
                "SweepTable.to_pandas needs pandas, which quadmanip does not install: "
                "pip install pandas (or use to_csv / the columns as numpy arrays)"
            ) from None

        return pd.DataFrame(self.rows, columns=list(self.columns))


def _csv_cell(value: Any) -> str:
    if isinstance(value, (bool, np.bool_)):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)
    return "" if value is None else str(value)


def _parse_cell(column: str, text: str) -> Any:
    if column == "flight":
        return int(text)
    if text in ("true", "false"):
        return text == "true"
    if column == "divergence_cause":
        return text
    try:
        return float(text)
    except ValueError:
        return text


# -------------------------------------------------------------------------------- sweep
def _progress(total: int, desc: str, enabled: bool):
    from .simulation import tqdm_class

    return tqdm_class()(total=total, desc=desc, unit="flight", disable=not enabled, leave=False)


def spec_fingerprint(spec: SweepSpec, flights: Sequence[Flight]) -> str:
    """SHA-256 of what decides a sweep's table: every flight's values, scenario and gains,
    the metrics and their settings (``--resume`` refuses rows of another sweep)."""
    import hashlib
    import json

    described = {
        "metrics": list(spec.metric_names()),
        "settings": [
            spec.metrics_after_s, spec.settle_tilt_deg, repr(spec.settle_position_error_m)
        ],
        "batched": spec.batched,
        "flights": [
            [f.index, _plain_tree(f.values), _plain_tree(f.scenario.to_dict()),
             gains_tables(f.config), _plain(f.config.certified_load_range_kg)]
            for f in flights
        ],
    }  # fmt: skip
    text = json.dumps(described, sort_keys=True, default=repr)
    return hashlib.sha256(text.encode()).hexdigest()


def check_chunk_memory(flights: Sequence[Flight], size: int, batched: bool) -> None:
    """Refuse, before any flight flies, a chunk whose recordings would not fit in memory
    (``RECORDING_LIMIT_BYTES`` for the flights held at once: one, or a batched chunk)."""
    from .results import RECORDING_LIMIT_BYTES, estimate_recording_bytes

    layout = _series_layout()
    held = size if batched else 1
    worst = max((estimate_recording_bytes(f.scenario, layout.nq, layout.nv) for f in flights),
                default=0)  # fmt: skip
    need = worst * held
    if need > RECORDING_LIMIT_BYTES:
        raise SweepError(
            f"a chunk of {held} flight(s) needs about {need / 1e9:.3g} GB of memory for its "
            f"recordings, above the limit of {RECORDING_LIMIT_BYTES / 1e9:.3g} GB; raise "
            "record_every in [scenario], shorten duration_s"
            + (" or lower chunk_size" if batched else "")
        )


def sweep(
    spec: SweepSpec | str | Path | None = None,
    *,
    executor: Executor | None = None,
    chunk_size: int | None = None,
    progress: bool = False,
    on_chunk: Callable[[int, int], None] | None = None,
    on_row: Callable[[dict[str, Any]], None] | None = None,
    done: Mapping[int, Mapping[str, Any]] | None = None,
    flights: Sequence[Flight] | None = None,
    **fields: Any,
) -> SweepTable:
    """Fly every flight of a sweep and return its table (one row per flight, flight order).

    Args:
        spec: A :class:`SweepSpec`, or the path of a sweep TOML file; ``None``: build one
            from ``fields`` (the fields of :class:`SweepSpec`, e.g. ``grid=...``).
        executor: Where the flights run: ``None`` in this process, else any
            ``concurrent.futures.Executor`` (``ProcessPoolExecutor(2)``, or
            ``dask.distributed.Client(...).get_executor()`` for a cluster).
        chunk_size: Flights flown together as one batch when the spec is ``batched``
            (default: the spec's); otherwise each flight is its own task, so that the
            progress and ``on_row`` follow every flight.
        progress: Show a progress bar that advances with every finished flight (library
            calls are quiet by default).
        on_chunk: Called as ``on_chunk(flights_done, flights_total)`` after each task.
        on_row: Called with each flight's row as soon as it has flown (e.g. to write it).
        done: Rows of flights already flown, by flight index (a resumed sweep): those
            flights are not flown again and their rows are used as given.
        flights: The spec's flights when they are already built (``spec.flights()``).

    Raises :class:`SweepError` for a bad specification, a bad flight or an executor that
    cannot take work (before any flies); an error inside a flight, or Ctrl-C, propagates
    (the remaining tasks are cancelled) carrying the finished flights as
    ``exc.partial_table`` (a :class:`SweepTable`; they were also handed to ``on_row``), so
    that ``sweep(..., done=exc.partial_table.by_flight())`` resumes.
    """
    if spec is None:
        spec = SweepSpec(**fields)
    elif fields:
        raise SweepError(f"give a spec or its fields, not both; got fields {sorted(fields)}")
    elif not isinstance(spec, SweepSpec):
        if not isinstance(spec, (str, Path)):
            raise SweepError(
                f"spec must be a SweepSpec or the path of a sweep TOML file; got {spec!r}"
            )
        spec = load_sweep(spec)
    size = check_chunk_size(spec.chunk_size if chunk_size is None else chunk_size)
    if executor is not None and not callable(getattr(executor, "submit", None)):
        raise SweepError(f"executor must be a concurrent.futures.Executor; got {executor!r}")
    for name, callback in (("on_chunk", on_chunk), ("on_row", on_row)):
        if callback is not None and not callable(callback):
            raise SweepError(f"{name} must be callable or None; got {callback!r}")
    prepared = spec.flights(progress=progress) if flights is None else list(flights)
    check_chunk_memory(prepared, size, spec.batched)
    done = {} if done is None else dict(done)
    for index in done:
        if not isinstance(index, int) or not 0 <= index < len(prepared):
            raise SweepError(f"done: flight {index!r} is not a flight of this sweep")
    tasks = [(f.index, f.values, f.scenario, f.config) for f in prepared if f.index not in done]
    names = spec.metric_names()
    settings = {
        "metrics_after_s": float(spec.metrics_after_s),
        "settle_tilt_deg": float(spec.settle_tilt_deg),
        "settle_position_error_m": float(spec.settle_position_error_m),
    }
    step = size if spec.batched else 1
    chunks = [tasks[i : i + step] for i in range(0, len(tasks), step)]
    rows: list[dict[str, Any]] = [dict(r) for r in done.values()]
    bar = _progress(len(prepared), spec.name, progress)
    bar.update(len(rows))

    def finished(new_rows: list[dict[str, Any]]) -> None:
        for row in new_rows:
            rows.append(row)
            if on_row is not None:
                on_row(row)
        bar.update(len(new_rows))
        if on_chunk is not None:
            on_chunk(len(rows), len(prepared))
        raise_if_stop_requested()  # a stop whose exception a finaliser swallowed

    try:
        if executor is None:
            for chunk in chunks:
                if spec.batched:
                    finished(fly_chunk(chunk, names, settings, True))
                else:
                    for flight in chunk:
                        finished(fly_chunk([flight], names, settings, False))
        else:
            futures: dict = {}
            try:
                for c in chunks:
                    futures[executor.submit(fly_chunk, c, names, settings, spec.batched)] = c
            except RuntimeError as exc:  # e.g. "cannot schedule new futures after shutdown"
                for future in futures:
                    future.cancel()
                raise SweepError(f"the executor {executor!r} cannot take work: {exc}") from None
            try:
                for future in as_completed(futures):
                    finished(future.result())
            finally:
                for future in futures:
                    future.cancel()
    except BaseException as exc:  # Ctrl-C, a failing flight: the finished rows stay reachable
        with contextlib.suppress(Exception):
            exc.partial_table = _table_of(rows, spec)
        raise
    finally:
        bar.close()
    return _table_of(rows, spec)


def _table_of(rows: list[dict[str, Any]], spec: SweepSpec | None) -> SweepTable:
    rows = sorted(rows, key=lambda r: r["flight"])
    columns: list[str] = []
    for row in rows:
        columns += [c for c in row if c not in columns]
    return SweepTable(tuple(columns), rows, spec)


# ------------------------------------------------------------------------------ loading
_SPEC_KEYS = (
    "name",
    "description",
    "base",
    "metrics",
    "metrics_after_s",
    "settle_tilt_deg",
    "settle_position_error_m",
    "certified_load_range_kg",
    "chunk_size",
    "batched",
    "scenario",
    "gains",
    "grid",
    "random",
    "figure",
)


def load_sweep(path: str | Path) -> SweepSpec:
    """Read a sweep TOML file (schema in the module docstring); a relative ``base`` path is
    relative to the file. Raises :class:`SweepError` naming the file and the key."""
    if not isinstance(path, (str, Path)) or not str(path).strip():
        raise SweepError(f"the sweep file must be a path; got {path!r}")
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise SweepError(f"cannot read sweep file {str(path)!r}: {exc}") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        from ._cli_base import _duplicate_key

        detail = str(exc)
        key = _duplicate_key(text) if detail.startswith("Cannot overwrite a value") else None
        if key is not None:
            detail = f"key {key!r} is defined twice ({detail})"
        raise SweepError(f"sweep file {str(path)!r} is not valid TOML: {detail}") from None
    for key in data:
        if key not in _SPEC_KEYS:
            raise SweepError(
                f"{path.name}: unknown key {key!r}; accepted keys: {', '.join(_SPEC_KEYS)}"
            )
    kwargs: dict[str, Any] = {k: v for k, v in data.items() if k not in ("random",)}
    kwargs.setdefault("name", re.sub(r"[^A-Za-z0-9_.+=-]", "_", path.stem).lstrip(".-") or "sweep")
    base = kwargs.get("base", "paper")
    if isinstance(base, str) and (base.endswith(".toml") or "/" in base):
        kwargs["base"] = str(path.parent / base)
    if "random" in data:
        table = data["random"]
        if not isinstance(table, Mapping):
            raise SweepError(f"{path.name}: [random] must be a table with seed and draws")
        for key in table:
            if key not in ("seed", "draws"):
                raise SweepError(
                    f"{path.name}: unknown key {key!r} in [random]; accepted: seed, draws"
                )
        kwargs["random"] = table.get("draws")
        kwargs["seed"] = table.get("seed", 0)
        if kwargs["random"] is None:
            raise SweepError(f"{path.name}: [random] needs [[random.draws]] groups")
    if "certified_load_range_kg" in kwargs:
        rng = kwargs["certified_load_range_kg"]
        if rng is False:
            kwargs["certified_load_range_kg"] = None
        elif isinstance(rng, list) and len(rng) == 2:
            kwargs["certified_load_range_kg"] = tuple(rng)
        else:
            raise SweepError(
                f"{path.name}: certified_load_range_kg must be [min, max] or false; got {rng!r}"
            )
    try:
        return SweepSpec(**kwargs)
    except SweepError as exc:
        raise SweepError(f"{path.name}: {exc}") from None


# ------------------------------------------------------------------------------- figure
def _columns_of(table: SweepTable, name: str) -> list[str]:
    """``name`` itself, or its components ``name[i]``."""
    if name in table.columns:
        return [name]
    parts = [c for c in table.columns if c.startswith(f"{name}[")]
    if not parts:
        raise SweepError(f"no column {name!r} (nor its components); columns: {list(table.columns)}")
    return parts


_UNITS = (
    ("_rad_s", "rad/s"),
    ("_m_s", "m/s"),
    ("_Nm", "N·m"),
    ("_kg", "kg"),
    ("_deg", "deg"),
    ("_N", "N"),
    ("_m", "m"),
    ("_s", "s"),
)
"""Unit suffixes of column names and how a label writes them (longest first)."""

_WORDS = {
    "load_mass_true": "true load mass",
    "load_mass_estimate": "load estimate m̂l",
    "load_mass_estimate_unclipped": "unclipped load estimate",
    "load_estimate_error": "load estimate error m̂l − ml",
    "initial_tilt": "initial tilt",
    "initial_rate": "initial body rate |ω|",
    "max_abs_torque": "max |Γ|",
    "max_abs_yaw": "max |yaw|",
    "rotor_saturation_fraction": "share of the run with a rotor saturated",
    "sim_time": "simulated time",
    "wall_time": "wall time",
}
"""Words of the columns whose name alone reads badly (without their unit suffix)."""


def column_label(name: str, spec: SweepSpec | None = None) -> str:
    """A label for the column ``name`` of a sweep table, in words with its unit:
    ``max_horizontal_error_m_after_15s`` → ``max horizontal error after 15 s [m]``,
    ``tilt_convergence_time_s`` → ``time to settle below 5° tilt [s]`` (the thresholds are
    ``spec``'s, :class:`SweepSpec`), ``max_abs_torque_Nm[1]`` → ``max |Γ2| [N·m]``. A parameter
    path (``arm_targets[0].angles_deg``, ``gains.position.z.a1``) is kept whole, its unit
    written out."""
    tilt = spec.settle_tilt_deg if spec is not None else None
    dist = spec.settle_position_error_m if spec is not None else None
    if name == "tilt_convergence_time_s":
        return f"time to settle below {tilt:g}° tilt [s]" if tilt else "time to settle in tilt [s]"
    if name == "convergence_time_s":
        if tilt and dist is not None and math.isfinite(dist):
            return f"time to settle (tilt < {tilt:g}°, position error < {dist:g} m) [s]"
        return "time to settle [s]"
    if name == "flight":
        return "flight"
    base, index = name, None
    match = re.fullmatch(r"(.*)\[(\d+)\]", name)
    if match:
        base, index = match.group(1), int(match.group(2))
    after = ""
    match = re.fullmatch(r"(.*)_after_(\d+(?:\.\d+)?)s", base)
    if match:
        base, after = match.group(1), f" after {match.group(2)} s"
    if "." in base or "[" in base:  # a parameter path: kept whole, its unit spelt out
        for suffix, unit in _UNITS:
            if base.endswith(suffix):
                return f"{name} [{unit}]"
        return name
    unit = ""
    for suffix, text in _UNITS:
        if base.endswith(suffix) and base != suffix.lstrip("_"):
            base, unit = base[: -len(suffix)], f" [{text}]"
            break
    words = _WORDS.get(base, base.replace("_", " "))
    if index is not None:
        words = words.replace("|Γ|", f"|Γ{index + 1}|") if "|Γ|" in words else f"{words} [{index}]"
    return f"{words}{after}{unit}"


def _criteria(name: str, spec: SweepSpec | None) -> list[tuple[float, str]]:
    """The study's thresholds drawn on the axis of column ``name``: its settle tilt on a tilt
    axis, its ``metrics_after_s`` on a settling-time axis (value, legend text)."""
    if spec is None:
        return []
    if name.endswith("tilt_deg") or re.fullmatch(r"max_tilt_deg_after_[0-9.]+s", name):
        return [(float(spec.settle_tilt_deg), f"settled: tilt < {spec.settle_tilt_deg:g}°")]
    if name in ("tilt_convergence_time_s", "convergence_time_s"):
        t = float(spec.metrics_after_s)
        return [(t, f"{t:g} s: the metrics 'after {t:g} s' start")]
    return []


def _value_text(key: tuple) -> str:
    """A group's value as the legend writes it (numbers with :g)."""

    def one(v: Any) -> str:
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            return str(v)
        return f"{v:g}"

    return one(key[0]) if len(key) == 1 else "[" + ", ".join(one(v) for v in key) + "]"


def summary_figure(
    table: SweepTable, x: str | None = None, y: str | None = None, group: str | None = None
):
    """A matplotlib ``Figure``: ``y`` against ``x``, one series per value of ``group``
    (default: the spec's ``figure`` table, else the first swept column and the first metric).
    The axes are labelled in words with units (:func:`column_label`); a group's legend entry
    names the parameter's whole path and its value. The spec's thresholds are drawn as dashed
    lines on the axes they belong to (its settle tilt on a tilt axis, its ``metrics_after_s``
    on a settling-time axis, :func:`_criteria`). Flights that were stopped are marked ✕ above
    the data, one each (those at the same x stacked), in their group's colour; those where
    ``y`` is NaN (e.g. not converged) are drawn there as red triangles; flights that reached
    their end but did not survive (:mod:`quadmanip.survival`) are ringed in red; all counted
    in the legend. The legend sits outside the axes, so that it never covers data."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    if not isinstance(table, SweepTable):
        raise SweepError(f"table must be a SweepTable; got {table!r}"[:200])
    if not table.rows:
        raise SweepError("the table has no rows: nothing to plot")
    spec = table.spec
    fig_spec = dict(spec.figure) if spec is not None else {}
    params = [c for c in table.columns if spec is not None and _belongs(c, spec.parameters)]
    metric_cols = [
        c
        for c in table.columns
        if c not in params and c != "flight" and c not in DIAGNOSTIC_COLUMNS
    ]
    x = x or fig_spec.get("x") or (params[0] if params else "flight")
    y = y or fig_spec.get("y") or (metric_cols[0] if metric_cols else "flight")
    group = group or fig_spec.get("group")
    x_col, y_col = _columns_of(table, x)[0], _columns_of(table, y)[0]
    xs, ys = table.column(x_col), table.column(y_col)
    for axis, name, values in (("x", x, xs), ("y", y, ys)):
        if values.dtype == object:
            raise SweepError(f"summary_figure: {axis} = {name!r} is a text column; give a "
                             "numeric column")  # fmt: skip
    xs, ys = xs.astype(float), ys.astype(float)
    survived = table.column("survived")
    stopped = np.isfinite(table.column("divergence_time_s").astype(float))
    fig = Figure(figsize=(9.0, 4.8), constrained_layout=True)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    keys: list[Any] = [None] * len(table)
    if group is not None:
        cols = _columns_of(table, group)
        keys = [tuple(r[c] for c in cols) for r in table.rows]
    x_lines, y_lines = _criteria(x_col, spec), _criteria(y_col, spec)
    finite = ys[np.isfinite(ys)]
    high = max([float(finite.max()) if finite.size else 1.0, *(v for v, _ in y_lines)])
    low = float(finite.min()) if finite.size else 0.0
    step = 0.04 * max(high - min(low, 0.0), 1e-9)
    top = high + step  # the row of the stopped and undefined flights
    colours: dict[Any, str] = {}
    for key in dict.fromkeys(keys):
        sel = np.array([k == key for k in keys])
        ok = sel & ~stopped & np.isfinite(ys)
        label = (f"flown to the end ({ok.sum()})" if key is None
                 else f"{group} = {_value_text(key)}")  # fmt: skip
        marker = "o" if group is None else "o-"
        order = np.argsort(xs[ok])
        (line,) = ax.plot(xs[ok][order], ys[ok][order], marker, ms=3, lw=1, label=label)
        colours[key] = line.get_color()
    nan_sel = ~stopped & ~np.isfinite(ys)
    if nan_sel.any():
        ax.plot(xs[nan_sel], np.full(nan_sel.sum(), top), "v", color="tab:red", ms=4,
                label=f"no value of {column_label(y_col, spec)} ({nan_sel.sum()})")  # fmt: skip
    ringed = ~stopped & ~survived & np.isfinite(ys)
    if ringed.any():
        many = ringed.sum() > 1000  # thinner rings, so that thousands stay readable
        ax.plot(xs[ringed], ys[ringed], "o", mfc="none", mec="tab:red", ms=4 if many else 7,
                mew=0.4 if many else 1.0, alpha=0.6 if many else 1.0,
                label=f"not survived, not stopped ({ringed.sum()})")  # fmt: skip
    if stopped.any():
        # One ✕ per stopped flight: those at the same x are stacked one step apart.
        where = np.flatnonzero(stopped)
        level: dict[float, int] = {}
        heights = []
        for i in where:
            k = level.get(float(xs[i]), 0)
            level[float(xs[i])] = k + 1
            heights.append(top + k * step)
        edge = [colours.get(keys[i], "darkred") if group is not None else "darkred"
                for i in where]  # fmt: skip
        markers = ax.scatter(xs[where], heights, marker="x", c=edge, s=25, linewidths=1.5,
                             label=f"not survived: stopped ({stopped.sum()})")  # fmt: skip
        markers.set_gid("stopped")
    for value, text in x_lines:
        ax.axvline(value, color="tab:green", linestyle="--", linewidth=1.0, label=text)
    for value, text in y_lines:
        ax.axhline(value, color="tab:green", linestyle="-.", linewidth=1.0, label=text)
    ax.set_xlabel(column_label(x_col, spec))
    ax.set_ylabel(column_label(y_col, spec))
    ax.grid(True, alpha=0.3)
    title = spec.name if spec is not None else "sweep"
    ax.set_title(f"{title}: {len(table)} flights")
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=7, borderaxespad=0.0)
    return fig


def _belongs(column: str, names: Sequence[str]) -> bool:
    return any(column == n or column.startswith(f"{n}[") for n in names)
