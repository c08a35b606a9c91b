"""Bounded position laws on three triple integrators and the desired attitude and thrust.

Per axis the state is ``p = (∫e, e, v)`` with ``e = position − pd`` [m·s, m, m/s] in the
world frame, and the output is the commanded acceleration ``r`` [m/s²] with ``|r| <= r̄``.
With ``ς = r̄ / (a1 + a2 + a3)`` and the unit saturation σ:

* ``nested`` (default; README, difference 8, Teel / Marchand-Hably):
  ``z1 = v``, ``z2 = a1 e + v``, ``z3 = a1 a2 ∫e + (a1 + a2) e + v``,
  ``r = −ς [a1 σ(z1/ς) + a2 σ(z2/ς) + a3 σ(z3/ς)]``; linear poles −a1, −a2, −a3; globally
  stable for ``a1 > a2 + a3``, ``a2 > a3``;
* ``paper``: eq. (43) with the index fixes of item 8 (1/ς2, 1/ς3; level-1 saturations):
  ``z1 = v``, ``z2 = a1 e + v``, ``z3 = a2 ∫e + e + v``, same combination; locally
  exponentially stable.

The integral needs no clamp (it is a state of the chain). The stability argument and the
anti-windup reasoning: README, "Design notes: why the laws hold".

All functions broadcast over leading batch axes ``(..., 3)`` (columns x, y, z). The laws are
written once, on floats, in :mod:`quadmanip.kernels.control`; the functions here apply them to
arrays, state by state.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .. import _validate as val
from ..errors import ParameterError

__all__ = [
    "POSITION_FORMS",
    "AxisGains",
    "PositionGains",
    "PositionOutput",
    "position_acceleration",
    "position_acceleration_single",
    "integral_for_acceleration",
    "ThrustAttitude",
    "desired_attitude_and_thrust",
]

POSITION_FORMS = ("nested", "paper")
"""``nested``: the form with a global proof (default); ``paper``: eq. (43) with index fixes."""


@dataclass(frozen=True)
class AxisGains:
    """Gains of one position chain.

    Attributes:
        a1, a2, a3: Positive gains [1/s] (``nested``: the linear poles are −a1, −a2, −a3).
        accel_limit_m_s2: r̄ [m/s²], the bound on ``|r|``.
    """

    a1: float
    a2: float
    a3: float
    accel_limit_m_s2: float

    def __post_init__(self) -> None:
        for name in ("a1", "a2", "a3", "accel_limit_m_s2"):
            object.__setattr__(self, name, val.positive("AxisGains", name, getattr(self, name)))

    @property
    def varsigma(self) -> float:
        """``ς = r̄ / (a1 + a2 + a3)`` [m/s²] (eq. 44)."""
        return self.accel_limit_m_s2 / (self.a1 + self.a2 + self.a3)


@dataclass(frozen=True)
class PositionGains:
    """The three chains (world x, y, z) and the form of the law.

    Attributes:
        x, y, z: Gains of each axis (defaults: the paper's set).
        form: One of :data:`POSITION_FORMS`.
    """

    x: AxisGains = AxisGains(0.8, 0.35, 0.3, 2.0)
    y: AxisGains = AxisGains(0.8, 0.35, 0.3, 2.0)
    z: AxisGains = AxisGains(2.1, 1.05, 1.0, 7.0)
    form: str = "nested"
    _arrays: dict = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        for name in ("x", "y", "z"):
            if not isinstance(getattr(self, name), AxisGains):
                raise ParameterError(
                    f"PositionGains.{name} must be an AxisGains; got {getattr(self, name)!r}"
                )
        if self.form not in POSITION_FORMS:
            raise ParameterError(
                f"PositionGains.form must be one of {POSITION_FORMS}; got {self.form!r}"
            )
        axes = (self.x, self.y, self.z)
        a1 = np.array([g.a1 for g in axes])
        a2 = np.array([g.a2 for g in axes])
        a3 = np.array([g.a3 for g in axes])
        arrays = {
            "a1": a1,
            "a2": a2,
            "a3": a3,
            "rbar": np.array([g.accel_limit_m_s2 for g in axes]),
            "varsigma": np.array([g.varsigma for g in axes]),
            "c_int": a1 * a2 if self.form == "nested" else a2.copy(),
            "c_err": a1 + a2 if self.form == "nested" else np.ones(3),
        }
        for a in arrays.values():
            a.flags.writeable = False
        arrays["coeffs"] = tuple(
            tuple(float(arrays[k][i]) for k in ("a1", "a2", "a3", "varsigma", "c_int", "c_err"))
            for i in range(3)
        )
        object.__setattr__(self, "_arrays", arrays)

    @property
    def axes(self) -> tuple[AxisGains, AxisGains, AxisGains]:
        """(x, y, z) gains."""
        return (self.x, self.y, self.z)

    def array(self, name: str) -> np.ndarray:
        """Per-axis (3,) read-only array: ``a1``, ``a2``, ``a3``, ``rbar`` (r̄), ``varsigma``
        (ς), ``c_int`` / ``c_err`` (coefficients of ∫e and e in z3)."""
        return self._arrays[name]


@dataclass(frozen=True)
class PositionOutput:
    """Result of the position law.

    Attributes:
        accel_m_s2: r (..., 3) [m/s²], world frame, ``|r_i| <= r̄_i``.
        saturated: (..., 3) True where at least one of the three saturations of the axis is
            active.
    """

    accel_m_s2: np.ndarray
    saturated: np.ndarray


def _rows(array: np.ndarray, shape: tuple, width: int) -> np.ndarray:
    """``array`` broadcast to ``shape + (width,)``, one C-contiguous row per state."""
    return np.ascontiguousarray(np.broadcast_to(array, shape + (width,)).reshape(-1, width))


def _scalars(array: np.ndarray, shape: tuple) -> np.ndarray:
    return np.ascontiguousarray(np.broadcast_to(array, shape).reshape(-1))


def _leading(*arrays: np.ndarray) -> tuple:
    return np.broadcast_shapes(*(np.shape(a)[:-1] for a in arrays))


def position_acceleration(
    gains: PositionGains,
    integral_m_s: np.ndarray,
    error_m: np.ndarray,
    velocity_m_s: np.ndarray,
) -> PositionOutput:
    """Commanded acceleration r (..., 3) [m/s²] of the chosen form (module docstring): the
    kernel :func:`quadmanip.kernels.control.position_law` (the law's only copy) applied state
    by state over the broadcast leading axes."""
    from ..kernels.control import position_rows

    xi, e, v = (np.asarray(a, dtype=float) for a in (integral_m_s, error_m, velocity_m_s))
    shape = _leading(xi, e, v)
    rows = _rows(e, shape, 3)
    accel, saturated = np.empty(rows.shape), np.empty(rows.shape)
    position_rows(gains._arrays["coeffs"], _rows(xi, shape, 3), rows, _rows(v, shape, 3), accel,
                  saturated)
    return PositionOutput(accel.reshape(shape + (3,)), (saturated != 0.0).reshape(shape + (3,)))


def position_acceleration_single(
    gains: PositionGains,
    integral_m_s: np.ndarray,
    error_m: np.ndarray,
    velocity_m_s: np.ndarray,
) -> PositionOutput:
    """:func:`position_acceleration` for one state (one call of the kernel)."""
    from ..kernels.control import position_law

    r, active = position_law(
        gains._arrays["coeffs"],
        tuple(float(x) for x in integral_m_s),
        tuple(float(x) for x in error_m),
        tuple(float(x) for x in velocity_m_s),
    )
    return PositionOutput(np.array(r), np.array(active))


def integral_for_acceleration(
    gains: PositionGains,
    accel_target_m_s2: np.ndarray,
    error_m: np.ndarray,
    velocity_m_s: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """The integral state ∫e [m·s] (..., 3) for which the law returns ``accel_target_m_s2``.

    Used for bumpless transfer. Returns ``(integral, exact)``: where the target is out of the
    integral channel's reach, the integral puts z3 at the edge of its linear zone and
    ``exact`` is False (:func:`quadmanip.kernels.control.integral_for_acceleration`, applied
    state by state).
    """
    from ..kernels.control import integral_rows

    r, e, v = (np.asarray(a, dtype=float) for a in (accel_target_m_s2, error_m, velocity_m_s))
    shape = _leading(r, e, v)
    rows = _rows(e, shape, 3)
    integral, exact = np.empty(rows.shape), np.empty(rows.shape)
    integral_rows(gains._arrays["coeffs"], _rows(r, shape, 3), rows, _rows(v, shape, 3),
                  integral, exact)
    return integral.reshape(shape + (3,)), (exact != 0.0).reshape(shape + (3,))


@dataclass(frozen=True)
class ThrustAttitude:
    """Result of :func:`desired_attitude_and_thrust`.

    Attributes:
        thrust_N: u (...) [N], within ``[thrust_min_N, thrust_max_N]``.
        quat_desired_wxyz: qd (..., 4) with ``R(qd) e3 = b3`` and ZYX yaw ψd.
        thrust_direction_world: b3 (..., 3), unit.
        thrust_clamped: (...) True where ``m̂ |f|`` lay outside the thrust range.
    """

    thrust_N: np.ndarray
    quat_desired_wxyz: np.ndarray
    thrust_direction_world: np.ndarray
    thrust_clamped: np.ndarray


def desired_attitude_and_thrust(
    accel_m_s2: np.ndarray,
    yaw_desired_rad: np.ndarray | float,
    mass_hat_kg: np.ndarray | float,
    thrust_max_N: float,
    gravity_m_s2: float,
    thrust_min_N: float = 0.1,
) -> ThrustAttitude:
    """Eqs. (38)-(39) rebuilt from the thrust direction (README, difference 9), any yaw.

    ``f = r + g e3``, ``u = m̂ |f|`` clamped to ``[thrust_min_N, thrust_max_N]``,
    ``b3 = f / |f|``. qd is ``Rz(ψd) Ry(θ) Rx(φ)`` (the ZYX convention of eq. 35) with
    ``R(qd) e3 = b3``: writing ``b' = Rz(−ψd) b3 = (cφ sθ, −sφ, cφ cθ)`` gives θ and φ, with
    ``cos θ >= 0`` so that the ZYX yaw of qd is exactly ψd. (Projecting the heading itself
    orthogonally to b3 would not keep the ZYX yaw at ψd once b3 tilts off the heading plane;
    this is the projection of the heading-plane normal, which gives b2.)
    Degenerate case ``b' = ±e2`` (thrust horizontal, across the heading): ``θ = 0`` and
    ``R(qd) e1`` is the heading. ``|f| = 0`` gives ``b3 = e3``. Broadcasts over batch axes;
    a single state (``accel (3,)``, scalar yaw and mass) is one call of the kernel
    :func:`quadmanip.kernels.control.desired_attitude_and_thrust` (the law's only copy).
    """
    from ..kernels.control import desired_attitude_and_thrust as kernel
    from ..kernels.control import thrust_attitude_rows

    r = np.asarray(accel_m_s2, dtype=float)
    if r.shape == (3,) and np.ndim(yaw_desired_rad) == 0 and np.ndim(mass_hat_kg) == 0:
        u, qd, b3, clamped = kernel(tuple(float(x) for x in r), float(yaw_desired_rad),
                                    float(mass_hat_kg), float(thrust_max_N),
                                    float(gravity_m_s2), float(thrust_min_N))
        return ThrustAttitude(np.float64(u), np.array(qd), np.array(b3), np.bool_(clamped))
    psi = np.asarray(yaw_desired_rad, dtype=float)
    mass = np.asarray(mass_hat_kg, dtype=float)
    shape = np.broadcast_shapes(r.shape[:-1], psi.shape, mass.shape)
    accel = _rows(r, shape, 3)
    n = accel.shape[0]
    thrust, qd, b3, clamped = np.empty(n), np.empty((n, 4)), np.empty((n, 3)), np.empty(n)
    thrust_attitude_rows(accel, _scalars(psi, shape), _scalars(mass, shape), float(thrust_max_N),
                         float(gravity_m_s2), float(thrust_min_N), thrust, qd, b3, clamped)
    return ThrustAttitude(thrust.reshape(shape), qd.reshape(shape + (4,)),
                          b3.reshape(shape + (3,)), (clamped != 0.0).reshape(shape))
