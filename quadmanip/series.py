"""The recorded signals of a run, declared once.

:data:`SERIES` lists every recorded series besides ``t_s``, ``q`` and ``v`` (name with its
unit, components, dtype, meaning and frame); :class:`SeriesLayout` says where the parts of
``q`` and ``v`` lie. The engine's log (:mod:`quadmanip.engine`), the result
(:class:`quadmanip.results.SimulationResult`), its files and the controllers' declared
``log_signals`` all read these declarations.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Any

from .errors import StateError

__all__ = ["SeriesSpec", "SERIES", "LOOP_SERIES", "SeriesLayout", "series_unit"]


@dataclass(frozen=True)
class SeriesSpec:
    """One recorded series besides ``t_s``, ``q``, ``v``.

    Attributes:
        name: Attribute name (unit suffix included), e.g. ``torque_cmd_Nm``.
        components: Names of the trailing components (``()`` for a scalar per sample).
        dtype: ``float`` or ``bool``.
        doc: Meaning, frame and unit.
    """

    name: str
    components: tuple[str, ...]
    dtype: type
    doc: str

    @property
    def shape(self) -> tuple[int, ...]:
        """Trailing shape of the array (after the sample axis)."""
        return (len(self.components),) if self.components else ()

    def csv_columns(self) -> list[str]:
        """CSV column names, e.g. ``torque_cmd_x_Nm`` or ``rotor_saturated_1``."""
        stem, unit = self.name, ""
        for suffix in ("_Nm", "_N", "_rad_s", "_rad", "_kg_m", "_kg", "_m_s2", "_m", "_wxyz"):
            if self.name.endswith(suffix):
                stem, unit = self.name[: -len(suffix)], suffix
                break
        if unit == "_wxyz":
            unit = ""
        if not self.components:
            return [self.name]
        return [f"{stem}_{c}{unit}" for c in self.components]


_XYZ = ("x", "y", "z")
_J123 = ("1", "2", "3")
_R1234 = ("1", "2", "3", "4")
SERIES: tuple[SeriesSpec, ...] = (
    SeriesSpec("thrust_cmd_N", (), float, "collective thrust u commanded [N]"),
    SeriesSpec("torque_cmd_Nm", _XYZ, float, "torque Γ commanded, base frame [N·m]"),
    SeriesSpec("thrust_applied_N", (), float, "collective thrust the rotors produce [N]"),
    SeriesSpec("torque_applied_Nm", _XYZ, float, "torque the rotors produce, base frame [N·m]"),
    SeriesSpec("rotor_speed_rad_s", _R1234, float, "rotor speeds s_1..s_4 [rad/s]"),
    SeriesSpec("rotor_saturated", _R1234, bool, "rotor demand outside [0, s_max²]"),
    SeriesSpec("quat_desired_wxyz", ("w", "x", "y", "z"), float, "desired attitude qd"),
    SeriesSpec("accel_cmd_m_s2", _XYZ, float, "commanded acceleration r, world [m/s²]"),
    SeriesSpec("gamma_arm_hat_Nm", _XYZ, float, "controller's Γarm, base frame [N·m]"),
    SeriesSpec("gamma_arm_true_Nm", _XYZ, float, "Γarm of the true plant, base frame [N·m]"),
    SeriesSpec("first_moment_hat_kg_m", _XYZ, float, "controller's S about O, base [kg·m]"),
    SeriesSpec("first_moment_true_kg_m", _XYZ, float, "true S about O, base frame [kg·m]"),
    SeriesSpec("com_offset_true_m", _XYZ, float, "true composite CoM offset from O, base [m]"),
    SeriesSpec("load_mass_estimate_kg", (), float, "controller's load estimate m̂l [kg]"),
    SeriesSpec("load_mass_estimate_unclipped_kg", (), float,
               "estimator's load estimate before its clip to a load range [kg] (NaN before "
               "its first estimate, without an estimator, or for one that does not clip)"),
    SeriesSpec("load_mass_true_kg", (), float, "plant's load ml [kg]"),
    SeriesSpec("attitude_inner_saturated", _XYZ, bool, "inner attitude saturation active"),
    SeriesSpec("attitude_outer_saturated", _XYZ, bool, "outer attitude saturation (M_i2) active"),
    SeriesSpec("position_saturated", _XYZ, bool, "position-loop saturation active"),
    SeriesSpec("thrust_clamped", (), bool, "thrust u clamped to its range"),
    SeriesSpec("arm_torque_Nm", _J123, float, "arm joint torques [N·m]"),
    SeriesSpec("arm_reference_rad", _J123, float, "filtered arm joint references [rad]"),
    SeriesSpec("arm_torque_saturated", _J123, bool, "arm joint torque at its effort limit"),
)
"""Every recorded series besides ``t_s``, ``q``, ``v`` (one attribute each, leading axis N)."""
_SERIES_BY_NAME = {s.name: s for s in SERIES}
_ARRAY_NAMES = ("t_s", "q", "v") + tuple(s.name for s in SERIES)
_STATE_AND_COMMAND_NAMES = (
    "t_s",
    "q",
    "v",
    "thrust_cmd_N",
    "torque_cmd_Nm",
    "arm_torque_Nm",
    "thrust_applied_N",
    "torque_applied_Nm",
    "rotor_speed_rad_s",
    "load_mass_estimate_kg",
    "load_mass_true_kg",
)
"""The series every run records whatever its controller (the others are the controller's)."""
LOOP_SERIES = (
    "thrust_cmd_N", "torque_cmd_Nm", "arm_torque_Nm", "thrust_applied_N", "torque_applied_Nm",
    "rotor_speed_rad_s", "rotor_saturated", "load_mass_estimate_kg",
    "load_mass_estimate_unclipped_kg", "load_mass_true_kg", "gamma_arm_true_Nm",
    "first_moment_true_kg_m", "com_offset_true_m",
)
"""The series the loop itself records for any controller (its command, the rotors, the load
estimate and the truth); the others are the built-in controller's, which a controller of
yours may declare (:attr:`quadmanip.interfaces.Controller.log_signals`,
:attr:`quadmanip.interfaces.BatchController.signals`), else they stay NaN / False."""


def series_unit(spec: SeriesSpec) -> str:
    """The unit of a series, as its description states it (the last ``[...]``; ``""`` for a
    flag, a quaternion or a count)."""
    doc = spec.doc
    start = doc.rfind("[")
    end = doc.find("]", start + 1)
    return doc[start + 1:end] if start >= 0 and end > start else ""


@dataclass(frozen=True)
class SeriesLayout:
    """Where the parts of ``q`` and ``v`` lie, as (start, stop) index pairs.

    Build it from the model with ``SeriesLayout.from_state_layout(model.layout)``.
    """

    nq: int
    nv: int
    root: str
    base_position: tuple[int, int]
    base_quat_xyzw: tuple[int, int]
    arm_q: tuple[int, int]
    base_linear_velocity: tuple[int, int]
    base_angular_velocity: tuple[int, int]
    arm_v: tuple[int, int]

    def __post_init__(self) -> None:
        for f in fields(self)[3:]:
            value = tuple(int(x) for x in getattr(self, f.name))
            size = self.nq if f.name in ("base_position", "base_quat_xyzw", "arm_q") else self.nv
            if len(value) != 2 or not 0 <= value[0] <= value[1] <= size:
                raise StateError(
                    f"SeriesLayout.{f.name} = {value!r} must be (start, stop) within 0..{size}"
                )
            object.__setattr__(self, f.name, value)
        if self.base_quat_xyzw[1] - self.base_quat_xyzw[0] != 4:
            raise StateError(f"SeriesLayout.base_quat_xyzw = {self.base_quat_xyzw} must span 4")

    @classmethod
    def from_state_layout(cls, layout: Any) -> SeriesLayout:
        """From a :class:`quadmanip.model.StateLayout` (its slices become index pairs)."""

        def pair(s: slice) -> tuple[int, int]:
            return (int(s.start), int(s.stop))

        return cls(
            nq=int(layout.nq),
            nv=int(layout.nv),
            root=str(layout.root),
            base_position=pair(layout.base_position),
            base_quat_xyzw=pair(layout.base_quat_xyzw),
            arm_q=pair(layout.arm_q),
            base_linear_velocity=pair(layout.base_linear_velocity),
            base_angular_velocity=pair(layout.base_angular_velocity),
            arm_v=pair(layout.arm_v),
        )

    def slice(self, name: str) -> slice:
        """The slice of part ``name`` (a field name such as ``base_quat_xyzw``)."""
        start, stop = getattr(self, name)
        return slice(start, stop)

    def q_csv_order(self) -> list[int]:
        """Indices of ``q`` in CSV order: position, quaternion as (w, x, y, z), arm, rest."""
        quat_idx = list(range(*self.base_quat_xyzw))
        order = list(range(*self.base_position)) + quat_idx[3:] + quat_idx[:3]
        order += list(range(*self.arm_q))
        return order + [i for i in range(self.nq) if i not in order]

    def q_columns(self) -> list[str]:
        """CSV names of the ``q`` components, in :meth:`q_csv_order`."""
        names = [f"q_{i}" for i in range(self.nq)]
        for i, n in zip(range(*self.base_position), ("x_m", "y_m", "z_m"), strict=False):
            names[i] = n
        for i, n in zip(range(*self.base_quat_xyzw), ("qx", "qy", "qz", "qw"), strict=True):
            names[i] = n
        for k, i in enumerate(range(*self.arm_q)):
            names[i] = f"theta{k + 1}_rad"
        return [names[i] for i in self.q_csv_order()]

    def v_columns(self) -> list[str]:
        """CSV names of the ``v`` components, in storage order (base twist in base frame)."""
        names = [f"v_{i}" for i in range(self.nv)]
        for i, n in zip(range(*self.base_linear_velocity), _XYZ, strict=False):
            names[i] = f"v{n}_body_m_s"
        for i, n in zip(range(*self.base_angular_velocity), _XYZ, strict=False):
            names[i] = f"w{n}_body_rad_s"
        for k, i in enumerate(range(*self.arm_v)):
            names[i] = f"theta{k + 1}_dot_rad_s"
        return names
