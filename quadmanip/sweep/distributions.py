"""The random distributions a swept parameter may be drawn from.

:data:`DISTRIBUTIONS` names them (the forms are in :mod:`quadmanip.sweep`'s docstring);
:func:`_check_distribution` validates a parameter's table once, when the spec is built;
:func:`_draw` draws one value from a checked table with the sweep's ``numpy`` generator
(``uniform_quaternion``: uniform on S³ within a band of tilt of z_b [deg]; ``uniform_ball``:
a 3-vector uniform in a ball).
"""

from __future__ import annotations

import copy
import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from .. import quaternion as quat
from .errors import SweepError
from .paths import _plain

__all__ = ["DISTRIBUTIONS"]

DISTRIBUTIONS = ("uniform", "normal", "choice", "uniform_quaternion", "uniform_ball")
"""Random distributions a parameter may be drawn from (see :mod:`quadmanip.sweep`)."""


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
        "uniform_quaternion": ("min_tilt_deg", "max_tilt_deg", "max_yaw_deg"),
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
        yaw = float(_vector_or_scalar(dist.get("max_yaw_deg", 180.0), f"{where}.max_yaw_deg"))
        if not 0.0 <= yaw <= 180.0:
            raise SweepError(f"{where}: need 0 <= max_yaw_deg <= 180; got {yaw}")
        out.update(min_tilt_deg=lo, max_tilt_deg=hi, max_yaw_deg=yaw)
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
    # yaw about z_b uniform (within ± max_yaw_deg): uniform on SO(3) when the band is
    # [0, 180] deg and max_yaw_deg 180 (the same draws as a full turn [0, 2π)).
    c_hi = math.cos(math.radians(dist["min_tilt_deg"]))
    c_lo = math.cos(math.radians(dist["max_tilt_deg"]))
    cos_tilt = rng.uniform(c_lo, c_hi)
    azimuth = rng.uniform(0.0, 2.0 * math.pi)
    yaw_max = dist.get("max_yaw_deg", 180.0)
    if yaw_max >= 180.0:
        yaw = rng.uniform(0.0, 2.0 * math.pi)
    else:
        yaw = rng.uniform(-math.radians(yaw_max), math.radians(yaw_max))
    tilt = math.acos(min(1.0, max(-1.0, cos_tilt)))
    axis = np.array([-math.sin(azimuth), math.cos(azimuth), 0.0])  # tilts e3 towards azimuth
    q_tilt = quat.from_axis_angle(axis, tilt)
    q_yaw = quat.from_axis_angle(np.array([0.0, 0.0, 1.0]), yaw)
    q = quat.multiply(q_tilt, q_yaw)
    return _plain(q / np.linalg.norm(q))
