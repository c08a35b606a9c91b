"""The accepted range of every numeric scenario key, in one table, and the validators.

:data:`BOUNDS` maps ``"Class.field"`` to a :class:`Bound`; the dataclasses of
:mod:`quadmanip.scenario` validate each field through the functions below, which raise a
:class:`~quadmanip.errors.ScenarioError` naming the key, the value and what is accepted.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any, NamedTuple

import numpy as np

from .errors import ScenarioError
from .plant_inputs import MAX_STEP_S

__all__ = [
    "Bound",
    "BOUNDS",
    "MAX_DURATION_S",
    "MAX_STEPS",
    "MAX_RECORDED_SAMPLES",
    "RECORDED_BYTES_PER_SAMPLE",
    "MAX_POSITION_M",
    "MAX_ANGLE_RAD",
    "SIZE_AND_RATE_KEYS",
]

_NORM_TOL = 1e-6


class Bound(NamedTuple):
    """Accepted closed range ``[lo, hi]`` (``(lo, hi]`` when ``lo_open``) of one numeric
    scenario key; for a vector key it applies to every component."""

    lo: float
    hi: float
    unit: str = ""
    lo_open: bool = False

    def describe(self) -> str:
        """``(0, 0.02] s``-style text, with the degrees for a ``rad`` unit."""
        left = "(" if self.lo_open else "["
        text = f"{left}{self.lo:g}, {self.hi:g}] {self.unit}".rstrip()
        if self.unit.startswith("rad") and math.isfinite(self.hi):
            deg = self.unit.replace("rad", "deg", 1)
            text += f" ({left}{math.degrees(self.lo):g}, {math.degrees(self.hi):g}] {deg})"
        return text


MAX_DURATION_S = 1e5
"""Longest accepted ``duration_s`` [s] (about 28 h of flight); every time key is bounded by it."""
MAX_STEPS = 100_000_000
"""Most integration steps ``duration_s / dt_s`` a scenario may ask for (1e5 s at 1 ms)."""
MAX_RECORDED_SAMPLES = 4_000_000
"""Most recorded samples ``n_samples`` (about 2 GB of memory): raise ``record_every`` for
longer runs."""
RECORDED_BYTES_PER_SAMPLE = 520
"""Memory one recorded sample takes in :class:`quadmanip.results.SimulationResult` [bytes]
(an estimate for the refusal message; a test pins it to the real allocation)."""
MAX_POSITION_M = 1e4
"""Largest accepted |component| of a position (initial, set point, waypoint) [m]."""
MAX_ANGLE_RAD = 2.0 * math.pi
"""Largest accepted |angle| of a yaw or an arm angle [rad] (one turn either way)."""
_TIME = Bound(0.0, MAX_DURATION_S, "s")

BOUNDS: dict[str, Bound] = {
    # top level
    "Scenario.duration_s": Bound(0.0, MAX_DURATION_S, "s", lo_open=True),
    "Scenario.dt_s": Bound(0.0, MAX_STEP_S, "s", lo_open=True),
    "Scenario.record_every": Bound(1, MAX_STEPS),
    "Scenario.pd_world_m": Bound(-MAX_POSITION_M, MAX_POSITION_M, "m"),
    "Scenario.yaw_rad": Bound(-MAX_ANGLE_RAD, MAX_ANGLE_RAD, "rad"),
    "Scenario.estimator_window_start_s": _TIME,
    "Scenario.estimator_window_end_s": _TIME,
    "Scenario.switch_time_s": _TIME,
    "Scenario.load_mass_true_kg": Bound(0.0, 100.0, "kg"),
    "Scenario.load_mass_estimate_initial_kg": Bound(0.0, 100.0, "kg"),
    "Scenario.max_tilt_deg": Bound(0.0, 180.0, "deg", lo_open=True),
    "Scenario.max_distance_m": Bound(0.0, 1e5, "m", lo_open=True),
    "Scenario.max_body_rate_rad_s": Bound(0.0, 1e4, "rad/s", lo_open=True),
    # [initial]
    "InitialState.position_world_m": Bound(-MAX_POSITION_M, MAX_POSITION_M, "m"),
    "InitialState.quat_wxyz": Bound(-1.0 - _NORM_TOL, 1.0 + _NORM_TOL),
    "InitialState.linear_velocity_world_m_s": Bound(-1e3, 1e3, "m/s"),
    "InitialState.angular_velocity_body_rad_s": Bound(-100.0, 100.0, "rad/s"),
    "InitialState.arm_angles_rad": Bound(-MAX_ANGLE_RAD, MAX_ANGLE_RAD, "rad"),
    # [noise]
    "MeasurementNoise.attitude_std_rad": Bound(0.0, 1.0, "rad"),
    "MeasurementNoise.rate_std_rad_s": Bound(0.0, 100.0, "rad/s"),
    "MeasurementNoise.position_std_m": Bound(0.0, 100.0, "m"),
    "MeasurementNoise.velocity_std_m_s": Bound(0.0, 100.0, "m/s"),
    "MeasurementNoise.seed": Bound(0, 2**63 - 1),
    # [ground]
    "Ground.height_m": Bound(-MAX_POSITION_M, MAX_POSITION_M, "m"),
    "Ground.stiffness_N_per_m": Bound(0.0, 1e6, "N/m", lo_open=True),
    "Ground.damping_N_s_per_m": Bound(0.0, 1e4, "N·s/m"),
    "Ground.friction_coefficient": Bound(0.0, 10.0),
    "Ground.friction_velocity_m_s": Bound(0.0, 10.0, "m/s", lo_open=True),
    "Ground.max_friction_damping_N_s_per_m": Bound(0.0, 1e4, "N·s/m"),
    "Ground.crash_speed_m_s": Bound(0.0, 100.0, "m/s", lo_open=True),
    # [aero]
    "Aerodynamics.rotor_drag_N_s2_per_m_rad": Bound(0.0, 1.0, "N·s²/(m·rad)"),
    "Aerodynamics.yaw_drag_N_m_s_per_rad": Bound(0.0, 10.0, "N·m·s/rad"),
    "Aerodynamics.body_drag_N_s2_per_m2": Bound(0.0, 100.0, "N·s²/m²"),
    # [[waypoints]]
    "PositionWaypoint.time_s": _TIME,
    "PositionWaypoint.position_world_m": Bound(-MAX_POSITION_M, MAX_POSITION_M, "m"),
    "PositionWaypoint.yaw_rad": Bound(-MAX_ANGLE_RAD, MAX_ANGLE_RAD, "rad"),
    # [[arm_targets]]
    "ArmTarget.time_s": _TIME,
    "ArmTarget.angles_rad": Bound(-MAX_ANGLE_RAD, MAX_ANGLE_RAD, "rad"),
    # [[disturbances]]
    "Disturbance.force_world_N": Bound(-1e3, 1e3, "N"),
    "Disturbance.start_s": _TIME,
    "Disturbance.duration_s": Bound(0.0, MAX_DURATION_S, "s", lo_open=True),
    "Disturbance.point_local_m": Bound(-10.0, 10.0, "m"),
    # [[load_mass_changes]]
    "LoadMassChange.time_s": _TIME,
    "LoadMassChange.mass_kg": Bound(0.0, 100.0, "kg"),
    # [[rotor_faults]]
    "RotorFault.time_s": _TIME,
    "RotorFault.rotor": Bound(1, 4),
    "RotorFault.thrust_factor": Bound(0.0, 1.0),
    # sizes and rates of the commands and entry points (not scenario keys)
    "LiveViewer.speed": Bound(1e-2, 1e3, "x real time"),
    "LiveViewer.timeout_s": Bound(0.0, 600.0, "s", lo_open=True),
    "SweepSpec.flights": Bound(1, 100_000, "flights"),
    "SweepSpec.chunk_size": Bound(1, 10_000, "flights"),
    "workers": Bound(1, 256, "processes"),
    "simulate_batch.n_threads": Bound(1, 256, "threads"),
    "scheduler_timeout_s": Bound(0.0, 600.0, "s", lo_open=True),
}
"""The one table of accepted ranges of every numeric scenario key, and of every size and rate
a command or an entry point accepts (playback speed, flights of a sweep, chunk size, worker
processes, batch threads, the scheduler's timeout), ``"Class.field"`` ->
:class:`Bound`. Event times must also lie in ``[0, duration_s]`` and the estimator's times
obey their order; arm angles must also lie within the joint limits; loads must also lie in
the range the gains are certified for (checked by :func:`quadmanip.simulate`)."""


SIZE_AND_RATE_KEYS = (
    "LiveViewer.speed",
    "LiveViewer.timeout_s",
    "SweepSpec.flights",
    "SweepSpec.chunk_size",
    "workers",
    "simulate_batch.n_threads",
    "scheduler_timeout_s",
)
"""The keys of :data:`BOUNDS` that bound a command or an entry point rather than a scenario
key: ``--speed`` / ``LiveViewer(speed=)``, the flights of a sweep, its chunk size, worker
processes of sweep and compare, the threads of ``simulate_batch``, the scheduler's timeout."""


# ------------------------------------------------------------------------------ validators
def _fail(where: str, value: Any, accepted: str) -> ScenarioError:
    return ScenarioError(f"{where} = {value!r} is not accepted; expected {accepted}")


def _number(where: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise _fail(where, value, "a finite number")
    if isinstance(value, np.floating) and value.dtype.itemsize < 8:
        raise ScenarioError(
            f"{where} = {value!r} is a {value.dtype} ({float(value)!r} as a double, not "
            f"{str(value)}); give a Python float or a float64"
        )
    try:
        x = float(value)
    except OverflowError:  # an int beyond the float range
        x = math.inf
    if not math.isfinite(x):
        raise _fail(where, value, "a finite number (no NaN or inf)")
    return x


def _ranged(
    where: str,
    value: Any,
    lo: float | None = None,
    hi: float | None = None,
    lo_open: bool = False,
    unit: str = "",
    bound: Bound | None = None,
) -> float:
    x = _number(where, value)
    bad_lo = lo is not None and (x <= lo if lo_open else x < lo)
    bad_hi = hi is not None and x > hi
    if bad_lo or bad_hi:
        if bound is not None:
            shown = value
            if bound.unit.startswith("rad"):  # the value in degrees too
                shown = f"{value!r} ({math.degrees(x):.6g} {bound.unit.replace('rad', 'deg', 1)})"
                limits = ""
                if "angles" in where:  # an arm angle: its joint's limit is the narrower one
                    limits = "; " + _joint_limits_text(where)
                raise ScenarioError(
                    f"{where} = {shown} is not accepted; expected a number in "
                    f"{bound.describe()}{limits}"
                )
            raise _fail(where, shown, f"a number in {bound.describe()}")
        left = "(" if lo_open else "["
        lo_s = "-inf" if lo is None else f"{lo:g}"
        hi_s = "inf)" if hi is None else f"{hi:g}]"
        raise _fail(where, value, f"a number in {left}{lo_s}, {hi_s} {unit}".rstrip())
    return x


def _joint_limits_text(where: str) -> str:
    """The default arm's joint limits in degrees (for the joint ``[j]`` of ``where``)."""
    from .params import ArmParams

    limits = ArmParams().joint_limits_rad
    names = ("arm_yaw", "arm_shoulder", "arm_elbow")
    index = where.rsplit("[", 1)[-1].rstrip("]")
    joints = [int(index)] if index.isdigit() and int(index) < 3 else range(3)
    parts = [
        f"{names[j]} [{math.degrees(limits[j][0]):.6g}, {math.degrees(limits[j][1]):.6g}] deg"
        for j in joints
    ]
    return "the joint limits of the default arm: " + ", ".join(parts)


def _bounded(owner: str, name: str, value: Any) -> float:
    """A number within ``BOUNDS[owner.name]``."""
    b = BOUNDS[f"{owner}.{name}"]
    return _ranged(f"{owner}.{name}", value, b.lo, b.hi, b.lo_open, b.unit, b)


def _bounded_vector(owner: str, name: str, value: Any, size: int = 3) -> tuple[float, ...]:
    """A vector of ``size`` numbers, each within ``BOUNDS[owner.name]``."""
    where = f"{owner}.{name}"
    b = BOUNDS[where]
    out = _vector(where, value, size)
    for i, x in enumerate(out):
        _ranged(f"{where}[{i}]", x, b.lo, b.hi, b.lo_open, b.unit, b)
    return out


def _bounded_integer(owner: str, name: str, value: Any, hi: int | None = None) -> int:
    """An integer within ``BOUNDS[owner.name]`` (and <= ``hi`` when given)."""
    b = BOUNDS[f"{owner}.{name}"]
    top = int(b.hi) if hi is None else min(int(b.hi), hi)
    return _integer(f"{owner}.{name}", value, int(b.lo), top)


def _vector(where: str, value: Any, size: int = 3) -> tuple[float, ...]:
    if isinstance(value, (str, bytes, Mapping)) or not isinstance(value, (Sequence, np.ndarray)):
        raise _fail(where, value, f"a list of {size} finite numbers")
    if len(value) != size:
        raise _fail(where, list(value), f"a list of {size} finite numbers (got {len(value)})")
    for i, x in enumerate(value):
        _number(f"{where}[{i}]", x)
    return tuple(float(x) for x in value)


def _integer(where: str, value: Any, lo: int | None = None, hi: int | None = None) -> int:
    ok = isinstance(value, (int, np.integer)) and not isinstance(value, bool)
    if not ok or (lo is not None and value < lo) or (hi is not None and value > hi):
        lo_s = "-inf" if lo is None else str(lo)
        hi_s = "inf" if hi is None else str(hi)
        raise _fail(where, value, f"an integer in [{lo_s}, {hi_s}]")
    return int(value)


def _choice(where: str, value: Any, options: Sequence[str]) -> str:
    if not isinstance(value, str) or value not in options:
        raise _fail(where, value, f"one of {list(options)}")
    return value


def _boolean(where: str, value: Any) -> bool:
    if not isinstance(value, (bool, np.bool_)):
        raise _fail(where, value, "true or false")
    return bool(value)


def _text(where: str, value: Any) -> str:
    if not isinstance(value, str):
        raise _fail(where, value, "a string")
    return value


def _set(obj: Any, name: str, value: Any) -> None:
    object.__setattr__(obj, name, value)
