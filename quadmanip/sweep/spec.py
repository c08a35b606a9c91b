"""What a sweep flies: :class:`SweepSpec`, and each of its flights (:class:`Flight`).

A spec is checked whole when it is built (parameters, distributions, metrics, the figure's
columns, the number of flights); :meth:`SweepSpec.flights` then builds and validates every
flight's :class:`~quadmanip.scenario.Scenario` and
:class:`~quadmanip.simulation.ControllerConfig`, so that a bad value is refused before
anything flies. :func:`check_chunk_size` bounds the flights per task.
"""

from __future__ import annotations

import copy
import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from itertools import product
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import QuadmanipError
from ..gains_file import config_from_gains_tables, gains_tables
from ..results import SimulationResult
from ..scenario import Scenario, load_scenario
from ..scenario_bounds import BOUNDS
from ..simulation import ControllerConfig, check_certified_loads
from .distributions import _check_distribution, _draw
from .errors import SweepError
from .flying import FLIGHT_METRICS
from .paths import _merge, _parse_path, _plain, _plain_tree, _set_path

__all__ = ["SweepSpec", "Flight", "check_chunk_size"]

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


@dataclass(frozen=True)
class Flight:
    """One flight of a sweep: its index, swept values, scenario and controller configuration."""

    index: int
    values: dict[str, Any]
    scenario: Scenario
    config: ControllerConfig


@dataclass(frozen=True)
class SweepSpec:
    """What to sweep (see :mod:`quadmanip.sweep` for the TOML form of each field).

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
        from ..params import ArmParams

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


def _describe(values: Mapping[str, Any]) -> str:
    text = ", ".join(f"{k} = {v!r}" for k, v in values.items())
    return text if len(text) < 200 else text[:197] + "..."


def _series_layout():
    from ..model import QuadManipModel
    from ..results import SeriesLayout

    if not hasattr(_series_layout, "cache"):
        _series_layout.cache = SeriesLayout.from_state_layout(QuadManipModel.from_params().layout)
    return _series_layout.cache


def _progress(total: int, desc: str, enabled: bool):
    from ..simulation import tqdm_class

    return tqdm_class()(total=total, desc=desc, unit="flight", disable=not enabled, leave=False)
