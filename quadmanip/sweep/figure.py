"""The summary figure of a sweep table, and the labels of its columns.

:func:`summary_figure` draws one column against another (one series per value of a
parameter), with the spec's thresholds and the flights that were stopped, undefined or did
not survive marked; :func:`column_label` writes a column's name in words with its unit
(``max_abs_torque_Nm[1]`` → ``max |Γ2| [N·m]``).
"""

from __future__ import annotations

import math
import re
from collections.abc import Sequence
from typing import Any

import numpy as np

from .errors import SweepError
from .flying import DIAGNOSTIC_COLUMNS
from .spec import SweepSpec
from .table import SweepTable

__all__ = ["summary_figure", "column_label"]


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
