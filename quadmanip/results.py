"""The result of one closed-loop simulation: recorded series, diagnostics, save and load.

Sample ``k`` of every series is the state at ``t_s[k]`` and the command computed from it
(the series are decimated by ``Scenario.record_every``); ``final_q``, ``final_v`` are the
state at ``final_t_s`` after the last step. ``q`` and ``v`` are stored in Pinocchio's layout
(free flyer: ``q`` holds the base quaternion as ``x, y, z, w``, ``v`` the base twist in the
LOCAL base frame); the slices are read from :class:`SeriesLayout`, never hard-coded.

Files (:meth:`SimulationResult.save`): ``trajectory.npz`` (every array, exact, plus JSON
metadata: scenario, layout, limits, versions, diagnostic) and ``trajectory.csv`` (one column
per scalar component with a unit-bearing name, for other tools). Every file is written to a
temporary name in the target folder and then renamed, so no half-written file is left.

Its length: :class:`SimulationResult` is one class: its series, metrics, truncation and
files (both formats) must agree on one layout.
"""

from __future__ import annotations

import json
import math
import platform
import zipfile
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np

from . import quaternion as quat
from ._files import atomic_write
from .errors import OutputError, StateError
from .interfaces import Signal
from .params import PAPER_THRUST_BOUND_N, PAPER_TORQUE_BOUNDS_NM
from .scenario import TIME_TOLERANCE_S, Scenario
from .scenario_bounds import MAX_RECORDED_SAMPLES, RECORDED_BYTES_PER_SAMPLE
from .series import (  # declared there, re-exported
    _ARRAY_NAMES,
    _SERIES_BY_NAME,
    _STATE_AND_COMMAND_NAMES,
    SERIES,
    SeriesLayout,
    SeriesSpec,
)

__all__ = [
    "SERIES",
    "SeriesSpec",
    "SeriesLayout",
    "ControlLimits",
    "DivergenceDiagnostic",
    "SimulationResult",
    "collect_versions",
    "divergence_cause",
    "atomic_write",
    "TRAJECTORY_NPZ",
    "TRAJECTORY_CSV",
    "RECORDING_LIMIT_BYTES",
    "estimate_recording_bytes",
]

TRAJECTORY_NPZ = "trajectory.npz"
TRAJECTORY_CSV = "trajectory.csv"
_FORMAT = "quadmanip.SimulationResult"
_FORMAT_VERSION = 1


@dataclass(frozen=True)
class ControlLimits:
    """Bounds the plots and metrics compare against.

    Attributes:
        torque_bound_Nm: Outer attitude saturation levels M_i2 per axis [N·m].
        thrust_max_N: Largest collective thrust 4 b s_max² [N].
    """

    torque_bound_Nm: tuple[float, float, float] = PAPER_TORQUE_BOUNDS_NM
    thrust_max_N: float = PAPER_THRUST_BOUND_N

    def __post_init__(self) -> None:
        bound = np.asarray(self.torque_bound_Nm, dtype=float)
        if bound.shape != (3,) or not np.all(np.isfinite(bound)) or np.any(bound <= 0):
            raise StateError(
                f"ControlLimits.torque_bound_Nm must be 3 finite values > 0; got "
                f"{self.torque_bound_Nm!r}"
            )
        thrust = float(self.thrust_max_N)
        if not math.isfinite(thrust) or thrust <= 0:
            raise StateError(f"ControlLimits.thrust_max_N must be > 0; got {self.thrust_max_N!r}")
        object.__setattr__(self, "torque_bound_Nm", tuple(float(x) for x in bound))
        object.__setattr__(self, "thrust_max_N", thrust)


@dataclass(frozen=True, eq=False)
class DivergenceDiagnostic:
    """Why and when a run was stopped.

    Attributes:
        time_s: Time of the first bad state [s].
        cause: Human-readable cause (non-finite state, tilt, distance).
        last_good_q, last_good_v: The last state that passed the checks.
    """

    time_s: float
    cause: str
    last_good_q: np.ndarray
    last_good_v: np.ndarray

    def __post_init__(self) -> None:
        object.__setattr__(self, "time_s", float(self.time_s))
        object.__setattr__(self, "last_good_q", np.array(self.last_good_q, dtype=float))
        object.__setattr__(self, "last_good_v", np.array(self.last_good_v, dtype=float))

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, DivergenceDiagnostic):
            return NotImplemented
        return (
            _same_float(self.time_s, other.time_s)
            and self.cause == other.cause
            and _same_array(self.last_good_q, other.last_good_q)
            and _same_array(self.last_good_v, other.last_good_v)
        )

    __hash__ = None  # type: ignore[assignment]


def _same_float(a: float | None, b: float | None) -> bool:
    if a is None or b is None:
        return a is b
    return a == b or (math.isnan(a) and math.isnan(b))


def _same_array(a: np.ndarray, b: np.ndarray) -> bool:
    return (
        a.shape == b.shape
        and a.dtype == b.dtype
        and bool(np.array_equal(a, b, equal_nan=a.dtype.kind == "f"))
    )


def collect_versions() -> dict[str, str]:
    """Versions of quadmanip, Pinocchio, NumPy and Python (for the result metadata)."""
    from ._version import __version__

    try:
        import pinocchio

        pin_version = str(pinocchio.__version__)
    except ImportError:  # pragma: no cover - Pinocchio is a dependency
        pin_version = "missing"
    return {
        "quadmanip": __version__,
        "pinocchio": pin_version,
        "numpy": np.__version__,
        "python": platform.python_version(),
    }


def divergence_cause(
    scenario: Scenario, layout: SeriesLayout, t_s: float, q: np.ndarray, v: np.ndarray
) -> str | None:
    """Why the state ``(q, v)`` at ``t_s`` counts as diverged, or ``None`` if it does not.

    Causes: a non-finite value in ``q`` or ``v``; a tilt of z_b from world z above
    ``scenario.max_tilt_deg``; a distance from the reference position above
    ``scenario.max_distance_m`` (free flyer only); a base rate |ω| above
    ``scenario.max_body_rate_rad_s``.
    """
    from .stopping import stop_cause  # the runner's criterion

    reference = scenario.reference_at(t_s).position_world_m
    return stop_cause(
        scenario, layout, t_s, np.asarray(q, dtype=float), np.asarray(v, dtype=float), reference
    )


def _json_safe(value: Any) -> Any:
    """NaN and inf become ``None`` (JSON has no such numbers)."""
    if isinstance(value, dict):
        return {k: _json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_safe(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


@dataclass(eq=False)
class SimulationResult:
    """Recorded series of one run (leading axis N), the final state and diagnostics.

    Build it with :meth:`allocate` and fill sample ``k`` in place (``result.q[k] = q``), or
    pass every array. Each entry of :data:`SERIES` is an attribute of the same name.

    Attributes:
        scenario: The scenario that was run.
        layout: Where the parts of ``q`` and ``v`` lie.
        t_s: Sample times [s], (N,).
        q: Configurations (N, nq), Pinocchio layout.
        v: Velocities (N, nv), base twist in the LOCAL base frame.
        final_t_s, final_q, final_v: State after the last step.
        limits: Torque bounds M_i2 and the thrust bound.
        wall_time_s: Wall-clock time of the run [s], without the time spent in
            ``simulate``'s ``on_sample`` callback (a live viewer's pacing sleeps): the
            ``real_time_factor`` of a run streamed to Meshcat is the simulation's own.
        diagnostic: ``None``, or why the run was stopped early.
        versions: Software versions (:func:`collect_versions`).
        seed: Seed of the measurement noise (``None`` when there is none).
        signals: The recorded signals of a batch controller outside :data:`SERIES`, by name:
            (N, *shape) arrays (read them with :meth:`signal`; their declarations, with units
            and meanings, in ``signal_declarations``).
        signal_declarations: The :class:`~quadmanip.interfaces.Signal` of each entry of
            ``signals`` (name, shape, unit, description).
    """

    scenario: Scenario
    layout: SeriesLayout
    t_s: np.ndarray
    q: np.ndarray
    v: np.ndarray
    thrust_cmd_N: np.ndarray
    torque_cmd_Nm: np.ndarray
    thrust_applied_N: np.ndarray
    torque_applied_Nm: np.ndarray
    rotor_speed_rad_s: np.ndarray
    rotor_saturated: np.ndarray
    quat_desired_wxyz: np.ndarray
    accel_cmd_m_s2: np.ndarray
    gamma_arm_hat_Nm: np.ndarray
    gamma_arm_true_Nm: np.ndarray
    first_moment_hat_kg_m: np.ndarray
    first_moment_true_kg_m: np.ndarray
    com_offset_true_m: np.ndarray
    load_mass_estimate_kg: np.ndarray
    load_mass_estimate_unclipped_kg: np.ndarray
    load_mass_true_kg: np.ndarray
    attitude_inner_saturated: np.ndarray
    attitude_outer_saturated: np.ndarray
    position_saturated: np.ndarray
    thrust_clamped: np.ndarray
    arm_torque_Nm: np.ndarray
    arm_reference_rad: np.ndarray
    arm_torque_saturated: np.ndarray
    final_t_s: float
    final_q: np.ndarray
    final_v: np.ndarray
    limits: ControlLimits = field(default_factory=ControlLimits)
    wall_time_s: float = 0.0
    diagnostic: DivergenceDiagnostic | None = None
    versions: dict[str, str] = field(default_factory=dict)
    seed: int | None = None
    signals: dict[str, np.ndarray] = field(default_factory=dict)
    signal_declarations: dict[str, Signal] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not isinstance(self.scenario, Scenario):
            raise StateError(f"SimulationResult.scenario must be a Scenario; got {self.scenario!r}")
        if not isinstance(self.layout, SeriesLayout):
            raise StateError(f"SimulationResult.layout must be a SeriesLayout; got {self.layout!r}")
        self.t_s = np.asarray(self.t_s, dtype=float)
        if self.t_s.ndim != 1:
            raise StateError(f"SimulationResult.t_s must be 1-D; got shape {self.t_s.shape}")
        n = self.t_s.shape[0]
        expected = {"t_s": (), "q": (self.layout.nq,), "v": (self.layout.nv,)}
        expected.update({s.name: s.shape for s in SERIES})
        for name, trailing in expected.items():
            dtype = _SERIES_BY_NAME[name].dtype if name in _SERIES_BY_NAME else float
            arr = np.asarray(getattr(self, name), dtype=dtype)
            if arr.shape != (n, *trailing):
                raise StateError(
                    f"SimulationResult.{name} must have shape {(n, *trailing)} (N = len(t_s)); "
                    f"got {arr.shape}"
                )
            setattr(self, name, arr)
        self.final_q = np.asarray(self.final_q, dtype=float)
        self.final_v = np.asarray(self.final_v, dtype=float)
        if self.final_q.shape != (self.layout.nq,) or self.final_v.shape != (self.layout.nv,):
            raise StateError(
                f"final_q, final_v must have shapes ({self.layout.nq},), ({self.layout.nv},); "
                f"got {self.final_q.shape}, {self.final_v.shape}"
            )
        self.final_t_s = float(self.final_t_s)
        self.wall_time_s = float(self.wall_time_s)
        self.versions = dict(self.versions)
        self.signals = {name: np.asarray(arr, dtype=float) for name, arr in self.signals.items()}
        self.signal_declarations = dict(self.signal_declarations)
        if set(self.signals) != set(self.signal_declarations):
            raise StateError(
                f"SimulationResult.signals {sorted(self.signals)} and signal_declarations "
                f"{sorted(self.signal_declarations)} must name the same signals")
        for name, arr in self.signals.items():
            shape = (n, *self.signal_declarations[name].shape)
            if arr.shape != shape:
                raise StateError(f"SimulationResult.signals[{name!r}] must have shape {shape} "
                                 f"(N = len(t_s)); got {arr.shape}")

    # ------------------------------------------------------------------------- building
    @classmethod
    def allocate(
        cls,
        scenario: Scenario,
        layout: SeriesLayout,
        n_samples: int | None = None,
        limits: ControlLimits | None = None,
    ) -> SimulationResult:
        """A result with ``n_samples`` (default ``scenario.n_samples``) rows to fill in place:
        floats NaN, flags False, ``versions`` filled, ``seed`` from the scenario's noise."""
        n = scenario.n_samples if n_samples is None else int(n_samples)
        arrays: dict[str, np.ndarray] = {
            "t_s": np.full(n, np.nan),
            "q": np.full((n, layout.nq), np.nan),
            "v": np.full((n, layout.nv), np.nan),
        }
        for s in SERIES:
            if s.dtype is bool:
                arrays[s.name] = np.zeros((n, *s.shape), dtype=bool)
            else:
                arrays[s.name] = np.full((n, *s.shape), np.nan)
        return cls(
            scenario=scenario,
            layout=layout,
            **arrays,
            final_t_s=math.nan,
            final_q=np.full(layout.nq, np.nan),
            final_v=np.full(layout.nv, np.nan),
            limits=limits or ControlLimits(),
            versions=collect_versions(),
            seed=scenario.noise.seed if scenario.noise.enabled else None,
        )

    def truncated(self, n_samples: int) -> SimulationResult:
        """A copy holding only the first ``n_samples`` samples (after an early stop)."""
        kwargs = {f.name: getattr(self, f.name) for f in fields(self)}
        for name in _ARRAY_NAMES:
            kwargs[name] = getattr(self, name)[:n_samples].copy()
        kwargs["signals"] = {k: a[:n_samples].copy() for k, a in self.signals.items()}
        return SimulationResult(**kwargs)

    def signal(self, name: str) -> np.ndarray:
        """The recorded signal ``name``: ``t_s``, ``q``, ``v``, a series of :data:`SERIES`
        or a batch controller's own signal (``signals``; its unit:
        :meth:`signal_declaration`)."""
        if name in _ARRAY_NAMES:
            return getattr(self, name)
        if name in self.signals:
            return self.signals[name]
        raise StateError(f"this result records no signal {name!r}; accepted: "
                         f"{', '.join((*_ARRAY_NAMES, *self.signals))}")

    def signal_declaration(self, name: str) -> Signal:
        """The declaration (name, shape, unit, description) of a batch controller's own
        signal ``name``."""
        if name not in self.signal_declarations:
            raise StateError(f"no controller signal {name!r} in this result; accepted: "
                             f"{', '.join(self.signal_declarations) or 'none'}")
        return self.signal_declarations[name]

    @property
    def n_samples(self) -> int:
        """Number of recorded samples N."""
        return int(self.t_s.shape[0])

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, SimulationResult):
            return NotImplemented
        if (
            self.scenario != other.scenario
            or self.layout != other.layout
            or self.limits != other.limits
            or self.diagnostic != other.diagnostic
            or self.versions != other.versions
            or self.seed != other.seed
            or not _same_float(self.final_t_s, other.final_t_s)
            or not _same_float(self.wall_time_s, other.wall_time_s)
            or self.signal_declarations != other.signal_declarations
        ):
            return False
        if not all(_same_array(a, other.signals[k]) for k, a in self.signals.items()):
            return False
        names = _ARRAY_NAMES + ("final_q", "final_v")
        return all(_same_array(getattr(self, n), getattr(other, n)) for n in names)

    __hash__ = None  # type: ignore[assignment]

    # ----------------------------------------------------------------- derived quantities
    def position_world_m(self) -> np.ndarray:
        """Base origin O in the world (N, 3) [m] (zeros for a pivot plant)."""
        part = self.q[:, self.layout.slice("base_position")]
        return part if part.shape[1] == 3 else np.zeros((self.n_samples, 3))

    def quat_wxyz(self) -> np.ndarray:
        """Base orientation (N, 4), scalar first."""
        return quat.wxyz_from_pinocchio_xyzw(self.q[:, self.layout.slice("base_quat_xyzw")])

    def rotation_matrices(self) -> np.ndarray:
        """Body-to-world rotations (N, 3, 3)."""
        return quat.rotation_matrix(self.quat_wxyz())

    def euler_deg(self, unwrap: bool = False) -> np.ndarray:
        """Roll, pitch, yaw (ZYX) (N, 3) [deg], for plots only; ``unwrap`` removes 360° jumps."""
        eul = quat.euler_zyx_from_quaternion(self.quat_wxyz())
        if unwrap and len(eul):
            eul = np.unwrap(eul, axis=0)
        return np.degrees(eul)

    def velocity_world_m_s(self) -> np.ndarray:
        """Velocity of O in the world frame (N, 3) [m/s]: ``R v_local``."""
        lin = self.v[:, self.layout.slice("base_linear_velocity")]
        if lin.shape[1] != 3:
            return np.zeros((self.n_samples, 3))
        return np.einsum("nij,nj->ni", self.rotation_matrices(), lin)

    def angular_velocity_body_rad_s(self) -> np.ndarray:
        """Base rate w in the base frame (N, 3) [rad/s]."""
        return self.v[:, self.layout.slice("base_angular_velocity")]

    def arm_angles_rad(self) -> np.ndarray:
        """Arm joint angles (N, 3) [rad]."""
        return self.q[:, self.layout.slice("arm_q")]

    def arm_rates_rad_s(self) -> np.ndarray:
        """Arm joint rates (N, 3) [rad/s]."""
        return self.v[:, self.layout.slice("arm_v")]

    def tilt_deg(self) -> np.ndarray:
        """Angle between z_b and world z (N,) [deg]."""
        r22 = self.rotation_matrices()[:, 2, 2]
        return np.degrees(np.arccos(np.clip(r22, -1.0, 1.0)))

    def reference_position_world_m(self) -> np.ndarray:
        """Position reference pd at each sample (N, 3) [m]."""
        return self.scenario.reference_series(self.t_s)[0]

    def reference_yaw_rad(self) -> np.ndarray:
        """Yaw reference ψd at each sample (N,) [rad]."""
        return self.scenario.reference_series(self.t_s)[1]

    def position_error_m(self) -> np.ndarray:
        """Position minus reference, world frame (N, 3) [m]."""
        return self.position_world_m() - self.reference_position_world_m()

    def yaw_error_deg(self) -> np.ndarray:
        """Yaw minus yaw reference, wrapped to [-180, 180) (N,) [deg]."""
        err = np.radians(self.euler_deg()[:, 2]) - self.reference_yaw_rad()
        return np.degrees((err + np.pi) % (2.0 * np.pi) - np.pi)

    def arm_target_rad(self) -> np.ndarray:
        """Arm joint targets of the scenario (steps) at each sample (N, 3) [rad]."""
        return self.scenario.arm_target_series(self.t_s)

    def all_finite(self) -> bool:
        """True when no recorded float series and no final value holds NaN or inf.

        The state, commands and rotor series are always recorded; a controller's own
        diagnostic series that is NaN throughout is one the controller does not declare
        (:attr:`quadmanip.interfaces.Controller.log_signals`) and is not tested; the
        estimator's unclipped estimate is tested from its first estimate on."""
        arrays = [getattr(self, n) for n in _STATE_AND_COMMAND_NAMES + ("final_q", "final_v")]
        for name in _ARRAY_NAMES:
            if name not in _STATE_AND_COMMAND_NAMES:
                a = getattr(self, name)
                if name == "load_mass_estimate_unclipped_kg":  # NaN until the first estimate
                    a = a[int(np.argmax(np.isfinite(a))):] if np.any(np.isfinite(a)) else a[:0]
                if a.dtype.kind == "f" and not (a.size and np.all(np.isnan(a))):
                    arrays.append(a)
        return all(bool(np.all(np.isfinite(a))) for a in arrays if a.dtype.kind == "f") and (
            math.isfinite(self.final_t_s)
        )

    def load_estimate_measured_kg(self) -> np.ndarray:
        """The load estimate the error of the estimate is measured from (N,) [kg]: the
        estimator's estimate before its clip (``load_mass_estimate_unclipped_kg``) where it
        has one, else the estimate the controller uses (``load_mass_estimate_kg``: before the
        first estimate, without an estimator, or for one that does not clip). A clipped
        estimate held on its bound is thus not reported as the truth."""
        unclipped = np.asarray(self.load_mass_estimate_unclipped_kg, dtype=float)
        used = np.asarray(self.load_mass_estimate_kg, dtype=float)
        return np.where(np.isfinite(unclipped), unclipped, used)

    # --------------------------------------------------------------------------- metrics
    def metrics(self, settle_time_s: float = 15.0) -> dict[str, Any]:
        """Summary figures in SI units (see the keys below); ``None`` where undefined.

        ``*_after_{settle}s`` keys use the samples with ``t_s >= settle_time_s``
        (``None`` if there are none). ``max_abs_yaw_deg`` is the largest |ψ - ψd| over the
        run; ``max_abs_torque_Nm`` and ``max_thrust_N`` use the applied values;
        ``final_position_error_m`` uses the final state. ``load_mass_estimate_kg`` is the
        final estimate the controller uses; ``load_mass_estimate_unclipped_kg`` the
        estimator's final estimate before its clip (``None`` when it has none) and
        ``load_estimate_error_kg`` the final error of the estimate, measured from
        :meth:`load_estimate_measured_kg` (the unclipped value where it exists).
        """
        tag = f"after_{settle_time_s:g}s"
        after = self.t_s >= settle_time_s - TIME_TOLERANCE_S
        err = self.position_error_m()
        horiz = np.linalg.norm(err[:, :2], axis=1)
        vert = np.abs(err[:, 2])
        tilt = self.tilt_deg()

        def peak(x: np.ndarray) -> float | None:
            return float(np.max(x)) if x.size else None

        if self.final_q.size and np.all(np.isfinite(self.final_q)):
            pos = self.final_q[self.layout.slice("base_position")]
            ref = self.scenario.reference_at(self.final_t_s).position_world_m
            final_error = float(np.linalg.norm(pos - ref)) if pos.size == 3 else 0.0
        else:
            final_error = None
        sim_time = self.final_t_s if math.isfinite(self.final_t_s) else None
        rtf = sim_time / self.wall_time_s if sim_time is not None and self.wall_time_s > 0 else None
        out: dict[str, Any] = {
            "scenario": self.scenario.name,
            "settle_time_s": float(settle_time_s),
            "load_mass_true_kg": float(self.load_mass_true_kg[-1]) if self.n_samples else None,
            "load_mass_estimate_kg": (
                float(self.load_mass_estimate_kg[-1]) if self.n_samples else None
            ),
            "load_mass_estimate_unclipped_kg": (
                float(self.load_mass_estimate_unclipped_kg[-1])
                if self.n_samples and math.isfinite(self.load_mass_estimate_unclipped_kg[-1])
                else None
            ),
            "load_estimate_error_kg": (
                float(self.load_estimate_measured_kg()[-1] - self.load_mass_true_kg[-1])
                if self.n_samples else None
            ),
            f"max_horizontal_error_m_{tag}": peak(horiz[after]),
            f"max_vertical_error_m_{tag}": peak(vert[after]),
            "final_position_error_m": final_error,
            f"max_tilt_deg_{tag}": peak(tilt[after]),
            "max_abs_yaw_deg": peak(np.abs(self.yaw_error_deg())),
            "max_abs_torque_Nm": (
                np.max(np.abs(self.torque_applied_Nm), axis=0).tolist() if self.n_samples else None
            ),
            "max_thrust_N": peak(self.thrust_applied_N),
            "rotor_saturation_fraction": (
                float(np.mean(np.any(self.rotor_saturated, axis=1))) if self.n_samples else None
            ),
            "sim_time_s": sim_time,
            "wall_time_s": self.wall_time_s,
            "real_time_factor": rtf,
            "finite": self.all_finite(),
            "diverged": self.diagnostic is not None,
        }
        if self.diagnostic is not None:
            out["divergence_time_s"] = self.diagnostic.time_s
            out["divergence_cause"] = self.diagnostic.cause
        return out

    def write_metrics_json(self, path: str | Path, settle_time_s: float = 15.0) -> Path:
        """Write :meth:`metrics` as JSON (atomic; NaN/inf as ``null``); returns the path."""
        path = Path(path)
        text = json.dumps(_json_safe(self.metrics(settle_time_s)), indent=2, allow_nan=False)
        with atomic_write(path, "w") as fh:
            fh.write(text + "\n")
        return path

    # ------------------------------------------------------------------------ save / load
    def _metadata(self, save_every: int = 1, run_files: Sequence[str] = ()) -> dict[str, Any]:
        diag = None
        if self.diagnostic is not None:
            diag = {"time_s": self.diagnostic.time_s, "cause": self.diagnostic.cause}
        return {
            "format": _FORMAT,
            "format_version": _FORMAT_VERSION,
            "scenario": self.scenario.to_dict(),
            "layout": asdict(self.layout),
            "limits": asdict(self.limits),
            "final_t_s": self.final_t_s,
            "wall_time_s": self.wall_time_s,
            "versions": self.versions,
            "seed": self.seed,
            "diagnostic": diag,
            # The file keeps recorded samples 0, save_every, 2 save_every, ... of the run
            # (the run itself recorded every scenario.record_every steps).
            "save_every": int(save_every),
            "recorded_samples": self.n_samples,
            "run_files": list(run_files),
            "signals": [asdict(d) for d in self.signal_declarations.values()],
        }

    def csv_columns(self) -> list[str]:
        """Column names of ``trajectory.csv`` (quaternion written as qw, qx, qy, qz)."""
        cols = ["t_s"] + self.layout.q_columns() + self.layout.v_columns()
        for s in SERIES:
            cols += s.csv_columns()
        return cols

    def _csv_table(self, every: int = 1) -> np.ndarray:
        rows = slice(None, None, every)
        n = len(self.t_s[rows])
        blocks = [self.t_s[rows, None], self.q[rows][:, self.layout.q_csv_order()], self.v[rows]]
        for s in SERIES:
            arr = getattr(self, s.name)[rows].astype(float)
            blocks.append(arr.reshape(n, math.prod(s.shape)))  # explicit width: N may be 0
        return np.concatenate(blocks, axis=1)

    def save(
        self,
        dir_or_path: str | Path,
        csv: bool = False,
        every: int = 1,
        run_files: Sequence[str] = (),
    ) -> dict[str, Path]:
        """Write ``trajectory.npz`` (and, with ``csv=True``, ``trajectory.csv``) atomically.

        Args:
            dir_or_path: A folder (created if missing) or a ``.npz`` path (the CSV goes
                beside it with the same stem).
            csv: Also write the CSV table (every kept sample as text: about 27 MB for the
                paper's 40 s recorded every step; off by default, as in ``quadmanip run``).
            every: Keep recorded samples ``0, every, 2 every, ...`` in the files (the final
                state and the diagnostic are always kept); the metadata says so
                (``save_every``, ``recorded_samples``). 1 keeps every sample: the file then
                loads back to an equal result.
            run_files: Names of the files of the run this trajectory belongs to, stored in
                the metadata (see :func:`quadmanip.outputs.write_run_outputs`).

        Returns:
            ``{"npz": path, "csv": path}`` of the files written.
        """
        if isinstance(every, bool) or not isinstance(every, (int, np.integer)) or every < 1:
            raise OutputError(f"every must be a whole number >= 1; got {every!r}")
        every = int(every)
        target = Path(dir_or_path)
        if target.suffix == ".npz":
            npz_path, csv_path = target, target.with_suffix(".csv")
        else:
            npz_path, csv_path = target / TRAJECTORY_NPZ, target / TRAJECTORY_CSV
        try:
            npz_path.parent.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise OutputError(f"cannot create the folder {str(npz_path.parent)!r}: {exc}") from exc
        arrays = {name: getattr(self, name)[::every] for name in _ARRAY_NAMES}
        arrays["final_q"] = self.final_q
        arrays["final_v"] = self.final_v
        for name, arr in self.signals.items():
            arrays[f"signal.{name}"] = arr[::every]
        if self.diagnostic is not None:
            arrays["diagnostic_last_good_q"] = self.diagnostic.last_good_q
            arrays["diagnostic_last_good_v"] = self.diagnostic.last_good_v
        arrays["metadata_json"] = np.array(json.dumps(self._metadata(every, run_files)))
        with atomic_write(npz_path, "wb") as fh:
            np.savez_compressed(fh, **arrays)
        written = {"npz": npz_path}
        if csv:
            table = self._csv_table(every)
            header = ",".join(self.csv_columns())
            with atomic_write(csv_path, "w") as fh:
                np.savetxt(fh, table, delimiter=",", header=header, comments="", fmt="%.10g")
            written["csv"] = csv_path
        return written

    @classmethod
    def load(cls, path: str | Path) -> SimulationResult:
        """Read a result written by :meth:`save` (a folder or the ``.npz`` path).

        Raises :class:`OutputError` naming the file when it is missing, not an npz archive,
        or not a quadmanip result (no or malformed metadata, missing arrays).
        """
        path = Path(path)
        if path.is_dir():
            path = path / TRAJECTORY_NPZ
        if not path.is_file():
            raise OutputError(f"no saved result at {str(path)!r}")
        try:
            data = np.load(path, allow_pickle=False)
            if not isinstance(data, np.lib.npyio.NpzFile):
                raise ValueError("a single array, not an npz archive")
            with data:
                arrays = {k: data[k] for k in data.files}
        except (OSError, ValueError, EOFError, zipfile.BadZipFile) as exc:
            raise OutputError(f"{str(path)!r} is not a readable result file: {exc}") from exc
        try:
            meta = json.loads(str(arrays.pop("metadata_json")))
        except (KeyError, json.JSONDecodeError) as exc:
            raise OutputError(
                f"{str(path)!r} is not a quadmanip result: no valid metadata_json ({exc})"
            ) from exc
        if not isinstance(meta, dict):
            raise OutputError(f"{str(path)!r} is not a quadmanip result: metadata is not a table")
        if meta.get("format") != _FORMAT or meta.get("format_version") != _FORMAT_VERSION:
            raise OutputError(
                f"{str(path)!r} has format {meta.get('format')!r} version "
                f"{meta.get('format_version')!r}; expected {_FORMAT!r} version {_FORMAT_VERSION}"
            )
        try:
            return cls._from_arrays(meta, arrays)
        except KeyError as exc:
            raise OutputError(f"{str(path)!r} is an incomplete result: {exc} is missing") from exc
        except (TypeError, ValueError) as exc:  # quadmanip.errors subclass ValueError
            raise OutputError(f"{str(path)!r} is a malformed result: {exc}") from exc

    @classmethod
    def _from_arrays(cls, meta: dict[str, Any], arrays: dict[str, np.ndarray]) -> SimulationResult:
        diag = None
        if meta["diagnostic"] is not None:
            diag = DivergenceDiagnostic(
                time_s=meta["diagnostic"]["time_s"],
                cause=meta["diagnostic"]["cause"],
                last_good_q=arrays.pop("diagnostic_last_good_q"),
                last_good_v=arrays.pop("diagnostic_last_good_v"),
            )
        layout = meta["layout"]
        if "load_mass_estimate_unclipped_kg" not in arrays and "t_s" in arrays:
            # written before the unclipped estimate was recorded: none to report
            arrays["load_mass_estimate_unclipped_kg"] = np.full(len(arrays["t_s"]), np.nan)
        return cls(
            scenario=Scenario.from_dict(meta["scenario"]),
            layout=SeriesLayout(
                **{k: tuple(v) if isinstance(v, list) else v for k, v in layout.items()}
            ),
            **{name: arrays[name] for name in _ARRAY_NAMES},
            final_t_s=meta["final_t_s"],
            final_q=arrays["final_q"],
            final_v=arrays["final_v"],
            limits=ControlLimits(
                torque_bound_Nm=tuple(meta["limits"]["torque_bound_Nm"]),
                thrust_max_N=meta["limits"]["thrust_max_N"],
            ),
            wall_time_s=meta["wall_time_s"],
            diagnostic=diag,
            versions=meta["versions"],
            seed=meta["seed"],
            signals={d["name"]: arrays[f"signal.{d['name']}"] for d in meta.get("signals", [])},
            signal_declarations={
                d["name"]: Signal(d["name"], tuple(d["shape"]), d["unit"], d["description"])
                for d in meta.get("signals", [])},
        )


RECORDING_LIMIT_BYTES = MAX_RECORDED_SAMPLES * RECORDED_BYTES_PER_SAMPLE
"""Largest in-memory recording [bytes] ``quadmanip run`` accepts: the memory of the
:data:`~quadmanip.scenario_bounds.MAX_RECORDED_SAMPLES` (4e6) samples a scenario may record,
about 2.1 GB. Above it, record fewer samples (``record_every``) or simulate a shorter
``duration_s``."""


def estimate_recording_bytes(scenario: Scenario, nq: int, nv: int) -> int:
    """Memory [bytes] the recorded series of ``scenario`` take: ``scenario.n_samples`` rows
    of ``t_s``, ``q`` (nq), ``v`` (nv) and every :data:`SERIES` entry (8 bytes per float,
    1 per flag). The CSV and figures need about as much again while they are written."""
    per_sample = 8 * (1 + int(nq) + int(nv))
    for s in SERIES:
        per_sample += np.dtype(s.dtype).itemsize * math.prod(s.shape)
    return int(scenario.n_samples) * per_sample
