"""Bounded quaternion attitude law of Theorem 3.2 (paper eq. 20).

``Γi = −σ_Mi2(Γ̂arm_i + σ_Mi1(λi (wi + ρi qe_i)))`` with ``qe = qd⁻¹ ⊗ q`` taken with
``qe0 >= 0`` (README, conventions). The sign of eq. (20) is right: with an exact estimate
``Γ̂arm = Γarm`` and an unsaturated outer level, ``Γ + Γarm = −σ_Mi1(...)`` (README, difference 6).
Everything broadcasts over leading batch axes: quaternions ``(..., 4)``, vectors ``(..., 3)``.
The law is written once, on floats, in :func:`quadmanip.kernels.control.attitude_law`; the
functions here apply it to arrays.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .. import _validate as val
from ..params import PAPER_TORQUE_BOUNDS_NM

__all__ = [
    "AttitudeGains",
    "AttitudeOutput",
    "attitude_torque",
    "attitude_torque_single",
]


@dataclass(frozen=True)
class AttitudeGains:
    """Gains and saturation levels of eq. (20), per body axis (roll, pitch, yaw).

    Attributes:
        lambda_: λi [N·m·s/rad], the rate gain.
        rho: ρi [rad/s], the attitude-to-rate ratio (``λi ρi = κ`` in Theorem 3.2).
        inner_limit_Nm: M_i1 [N·m], level of the inner saturation.
        outer_limit_Nm: M_i2 [N·m], level of the outer saturation (the torque bound).
    """

    lambda_: tuple[float, float, float] = (0.015, 0.015, 0.025)
    rho: tuple[float, float, float] = (10.0 / 3.0, 10.0 / 3.0, 2.0)
    inner_limit_Nm: tuple[float, float, float] = (0.15, 0.15, 0.15)
    outer_limit_Nm: tuple[float, float, float] = PAPER_TORQUE_BOUNDS_NM
    _arrays: tuple[np.ndarray, ...] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        o = "AttitudeGains"
        for name in ("lambda_", "rho", "inner_limit_Nm", "outer_limit_Nm"):
            object.__setattr__(self, name, val.positive_vector(o, name, getattr(self, name)))
        arrays = tuple(
            np.array(getattr(self, n))
            for n in ("lambda_", "rho", "inner_limit_Nm", "outer_limit_Nm")
        )
        for a in arrays:
            a.flags.writeable = False
        object.__setattr__(self, "_arrays", arrays)

    @property
    def lambda_array(self) -> np.ndarray:
        """λ as a read-only (3,) array."""
        return self._arrays[0]

    @property
    def rho_array(self) -> np.ndarray:
        """ρ as a read-only (3,) array."""
        return self._arrays[1]

    @property
    def inner_limit_array(self) -> np.ndarray:
        """M_i1 as a read-only (3,) array [N·m]."""
        return self._arrays[2]

    @property
    def outer_limit_array(self) -> np.ndarray:
        """M_i2 as a read-only (3,) array [N·m]."""
        return self._arrays[3]

    @property
    def kappa(self) -> np.ndarray:
        """``κi = λi ρi`` [N·m]; Theorem 3.2 needs the same value on the three axes."""
        return self._arrays[0] * self._arrays[1]


@dataclass(frozen=True)
class AttitudeOutput:
    """Result of the attitude law (arrays broadcast over the batch axes).

    Attributes:
        torque_body_Nm: Γ (..., 3), body frame [N·m]; ``|Γi| <= M_i2``.
        error_quat_wxyz: ``qe = qd⁻¹ ⊗ q`` (..., 4) with ``qe0 >= 0``.
        inner_saturated: (..., 3) True where σ_Mi1 was active.
        outer_saturated: (..., 3) True where σ_Mi2 was active.
    """

    torque_body_Nm: np.ndarray
    error_quat_wxyz: np.ndarray
    inner_saturated: np.ndarray
    outer_saturated: np.ndarray


def _rows(array: np.ndarray, shape: tuple, width: int) -> np.ndarray:
    """``array`` broadcast to ``shape + (width,)``, one C-contiguous row per state."""
    return np.ascontiguousarray(np.broadcast_to(array, shape + (width,)).reshape(-1, width))


def attitude_torque(
    gains: AttitudeGains,
    quat_wxyz: np.ndarray,
    quat_desired_wxyz: np.ndarray,
    rate_body_rad_s: np.ndarray,
    gamma_arm_hat_Nm: np.ndarray,
) -> AttitudeOutput:
    """Eq. (20): ``Γ = −σ_M2(Γ̂arm + σ_M1(λ (w + ρ qe_v)))``, componentwise, broadcast.

    The law is :func:`quadmanip.kernels.control.attitude_law` (its only copy), applied state
    by state over the broadcast leading axes (:func:`~quadmanip.kernels.control.attitude_rows`).

    Args:
        gains: The gains and levels.
        quat_wxyz: Attitude q (..., 4), ``(w, x, y, z)``, body to world.
        quat_desired_wxyz: Desired attitude qd (..., 4), ``(w, x, y, z)``.
        rate_body_rad_s: Body angular velocity w (..., 3) [rad/s].
        gamma_arm_hat_Nm: Estimate of the arm torque on the base Γ̂arm (..., 3) [N·m].
    """
    q, qd = np.asarray(quat_wxyz, dtype=float), np.asarray(quat_desired_wxyz, dtype=float)
    w, gh = np.asarray(rate_body_rad_s, dtype=float), np.asarray(gamma_arm_hat_Nm, dtype=float)
    shape = np.broadcast_shapes(q.shape[:-1], qd.shape[:-1], w.shape[:-1], gh.shape[:-1])
    from ..kernels.control import attitude_rows

    rows = _rows(q, shape, 4)
    n = rows.shape[0]
    torque, qe = np.empty((n, 3)), np.empty((n, 4))
    inner, outer = np.empty((n, 3)), np.empty((n, 3))
    attitude_rows(rows, _rows(qd, shape, 4), _rows(w, shape, 3), _rows(gh, shape, 3),
                  gains.lambda_, gains.rho, gains.inner_limit_Nm, gains.outer_limit_Nm,
                  torque, qe, inner, outer)
    return AttitudeOutput(torque.reshape(shape + (3,)), qe.reshape(shape + (4,)),
                          (inner != 0.0).reshape(shape + (3,)),
                          (outer != 0.0).reshape(shape + (3,)))


def attitude_torque_single(
    gains: AttitudeGains,
    quat_wxyz: np.ndarray,
    quat_desired_wxyz: np.ndarray,
    rate_body_rad_s: np.ndarray,
    gamma_arm_hat_Nm: np.ndarray,
) -> AttitudeOutput:
    """:func:`attitude_torque` for one state (one call of the kernel)."""
    from ..kernels.control import attitude_law

    torque, qe, inner, outer = attitude_law(
        tuple(float(x) for x in quat_wxyz),
        tuple(float(x) for x in quat_desired_wxyz),
        tuple(float(x) for x in rate_body_rad_s),
        tuple(float(x) for x in gamma_arm_hat_Nm),
        gains.lambda_, gains.rho, gains.inner_limit_Nm, gains.outer_limit_Nm,
    )
    return AttitudeOutput(np.array(torque), np.array(qe), np.array(inner), np.array(outer))
