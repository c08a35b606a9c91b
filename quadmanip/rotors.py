"""Rotors: the one place that owns the layout, the numbering and the spin directions.

"+" layout, z up, body frame x forward (paper eqs 15-17 corrected, README, differences 1-2)::

              +x (forward)
                rotor 3
                   |
   +y  rotor 2 ----O---- rotor 4  -y
                   |
                rotor 1

* rotor 1 at (-d, 0, 0), rotor 2 at (0, +d, 0), rotor 3 at (+d, 0, 0), rotor 4 at (0, -d, 0);
* spin direction ``SPIN_SIGN[j]`` (+1: counter-clockwise seen from above, along +z_b):
  rotors 1 and 3 turn clockwise, 2 and 4 counter-clockwise, so that the drag reaction torque on
  the body is ``-SPIN_SIGN[j] k s_j²`` about z_b and ``Γ3 = k (s1² - s2² + s3² - s4²)``
  (eq. 17 corrected: the drag torques alternate in sign, like ``(-1)^(j+1)`` in eq. 14);
* each rotor's thrust ``f_j = b s_j²`` acts along +z_b at ``r_j``; the body torque is
  ``Σ r_j × f_j e3`` plus the drag torques, which gives ``Γ1 = d b (s2² - s4²)`` and
  ``Γ2 = d b (s1² - s3²)``;
* the gyroscopic torque (eq. 14) is ``ΓG = Σ Jr (w × e3) (-1)^(j+1) s_j`` = ``-w × h`` with the
  rotors' angular momentum ``h = Σ SPIN_SIGN[j] Jr s_j e3``.

Sign of each rotor's contribution to the body wrench (+: a larger s_j² increases it, 0: no
effect; ``tests/test_rotors.py`` checks the mixer against this table)::

    rotor   u   Γ1  Γ2  Γ3
      1     +   0   +   +
      2     +   +   0   -
      3     +   0   -   +
      4     +   -   0   -

Rotor indices in arrays are 0-based (index 0 is rotor 1).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import ParameterError, StateError
from .params import RotorParams

__all__ = [
    "ROTOR_POSITIONS_UNIT",
    "SPIN_SIGN",
    "ALLOCATION_METHODS",
    "Mixer",
    "MixerOutput",
    "MotorLag",
    "rotor_wrench_body",
    "gyroscopic_torque_body",
    "gyroscopic_torque_from_momentum",
    "rotor_momentum_z",
]

ROTOR_POSITIONS_UNIT = np.array(
    [[-1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, -1.0, 0.0]]
)
"""Rotor positions in the base frame divided by the rotor arm d [-], rows = rotors 1..4."""

SPIN_SIGN = np.array([-1.0, 1.0, -1.0, 1.0])
"""Spin of rotors 1..4 about +z_b: -1 clockwise seen from above, +1 counter-clockwise."""

ALLOCATION_METHODS = ("clip", "attitude_first")
"""``clip``: per-rotor clipping (the paper's default); ``attitude_first``: for an infeasible
demand keep roll/pitch first, then yaw, and give up collective thrust last
(README, difference 7)."""


@dataclass(frozen=True)
class MixerOutput:
    """Rotor commands produced by :meth:`Mixer.allocate`.

    Attributes:
        speed_sq_rad2_s2: Squared rotor speeds s_j² [rad²/s²], rotors 1..4, within [0, s_max²].
        speed_rad_s: Rotor speeds s_j [rad/s].
        wrench: The (u [N], Γ1, Γ2, Γ3 [N·m]) these speeds really produce (body frame).
        saturated: Per rotor, True when its demanded s_j² lay outside [0, s_max²] by more
            than round-off (1e-12 s_max²).
        method: The allocation method that ran.
    """

    speed_sq_rad2_s2: np.ndarray
    speed_rad_s: np.ndarray
    wrench: np.ndarray
    saturated: np.ndarray
    method: str

    @property
    def any_saturated(self) -> bool:
        """True when at least one rotor was saturated."""
        return bool(np.any(self.saturated))


class Mixer:
    """Map (u, Γ1, Γ2, Γ3) to squared rotor speeds and back, for the "+" layout.

    Args:
        rotors: Rotor parameters (arm length, thrust and drag coefficients, max speed).
        method: One of :data:`ALLOCATION_METHODS`.
    """

    def __init__(self, rotors: RotorParams, method: str = "clip") -> None:
        if method not in ALLOCATION_METHODS:
            raise ParameterError(
                f"allocation method must be one of {ALLOCATION_METHODS}; got {method!r}"
            )
        self.rotors = rotors
        self.method = method
        b, k, d = rotors.thrust_coefficient_N_s2, rotors.drag_coefficient_Nm_s2, rotors.arm_length_m
        positions = d * ROTOR_POSITIONS_UNIT
        thrust_dir = np.array([0.0, 0.0, 1.0])
        # Column j: what a unit s_j² produces: thrust b, torque r_j × (b e3) - spin_j k e3.
        a = np.zeros((4, 4))
        for j in range(4):
            a[0, j] = b
            a[1:4, j] = np.cross(positions[j], b * thrust_dir) - SPIN_SIGN[j] * k * thrust_dir
        self.matrix = a
        """(4, 4) map from s² [rad²/s²] to (u [N], Γ [N·m])."""
        self.inverse = np.linalg.inv(a)
        self.speed_sq_max = rotors.max_speed_rad_s**2
        self._b, self._k, self._d = b, k, d
        self._first = method == "attitude_first"
        from .kernels.rotors import mixer_allocate  # numba loads with the first mixer

        self._allocate = mixer_allocate

    def wrench(self, speed_sq_rad2_s2: np.ndarray) -> np.ndarray:
        """(u [N], Γ1, Γ2, Γ3 [N·m]) of squared speeds (..., 4); thrust and drag only."""
        return np.asarray(speed_sq_rad2_s2, dtype=float) @ self.matrix.T

    def unclipped(self, wrench: np.ndarray) -> np.ndarray:
        """Squared speeds (..., 4) that produce ``wrench`` exactly, possibly infeasible."""
        return np.asarray(wrench, dtype=float) @ self.inverse.T

    def allocate(self, wrench: np.ndarray) -> MixerOutput:
        """Rotor speeds for a demanded (u [N], Γ1, Γ2, Γ3 [N·m]) in the body frame.

        Returns the squared speeds within [0, s_max²], the wrench they really produce and
        which rotors saturated (the demanded s² was outside the range).
        """
        wrench = np.asarray(wrench, dtype=float)
        if wrench.shape != (4,) or not np.all(np.isfinite(wrench)):
            raise StateError(
                f"mixer demand must be 4 finite values (u [N], Γ1, Γ2, Γ3 [N·m]); got {wrench!r}"
            )
        # The kernel (compiled when numba is there) clips or prioritises, and flags a rotor
        # whose demanded s² lies outside [0, s_max²] by more than 1e-12 s_max² (a demand
        # realised on the bounds comes back from A⁻¹ off by ~1e-16 s_max²: not saturation).
        u, g1, g2, g3 = wrench.tolist()
        sq, speed, produced, saturated = self._allocate(
            (u, g1, g2, g3), self._b, self._k, self._d, self.speed_sq_max, self._first
        )
        return MixerOutput(
            np.array(sq), np.array(speed), np.array(produced), np.array(saturated), self.method
        )

    def torque_authority_at_thrust(self, thrust_N: float) -> np.ndarray:
        """Largest |Γ1|, |Γ2|, |Γ3| [N·m] available, each alone, at collective thrust u [N]."""
        b, k, d, smax = self._b, self._k, self._d, self.speed_sq_max
        mean = thrust_N / (4.0 * b)
        room = min(mean, smax - mean)
        return np.array([2.0 * d * b * room, 2.0 * d * b * room, 4.0 * k * room])


def rotor_momentum_z(speed_rad_s: np.ndarray, rotor_inertia_kgm2: float) -> float:
    """The rotors' angular momentum along +z_b, ``h = Σ SPIN_SIGN[j] Jr s_j`` [kg·m²/s]."""
    return rotor_inertia_kgm2 * float(np.dot(SPIN_SIGN, speed_rad_s))


def gyroscopic_torque_from_momentum(
    angular_velocity_body_rad_s: np.ndarray, momentum_z_kgm2_s: float
) -> np.ndarray:
    """``-w × (h e3)`` [N·m], body frame, for the rotors' momentum ``h`` along z_b."""
    w, h = angular_velocity_body_rad_s, momentum_z_kgm2_s
    return np.array([-w[1] * h, w[0] * h, 0.0])


def gyroscopic_torque_body(
    angular_velocity_body_rad_s: np.ndarray, speed_rad_s: np.ndarray, rotor_inertia_kgm2: float
) -> np.ndarray:
    """Rotor gyroscopic torque on the body, eq. (14): ``Σ Jr (w × e3)(-1)^(j+1) s_j`` [N·m]."""
    return gyroscopic_torque_from_momentum(
        angular_velocity_body_rad_s, rotor_momentum_z(speed_rad_s, rotor_inertia_kgm2)
    )


class MotorLag:
    """First-order motor lag ``τ ṡ = s_cmd - s`` on each rotor speed, integrated exactly.

    Off in the paper scenario (``RotorParams.motor_time_constant_s = None``): then the applied
    speeds equal the commanded ones.
    """

    def __init__(self, time_constant_s: float | None, initial_speed_rad_s: np.ndarray) -> None:
        self.time_constant_s = time_constant_s
        self.speed_rad_s = np.array(initial_speed_rad_s, dtype=float)

    def step(self, commanded_speed_rad_s: np.ndarray, dt_s: float) -> np.ndarray:
        """Advance by ``dt_s`` [s] with the command held; return the speeds to apply [rad/s]."""
        cmd = np.asarray(commanded_speed_rad_s, dtype=float)
        if self.time_constant_s is None:
            self.speed_rad_s = cmd.copy()
        else:
            alpha = np.exp(-dt_s / self.time_constant_s)
            self.speed_rad_s = cmd + (self.speed_rad_s - cmd) * alpha
        return self.speed_rad_s


def rotor_wrench_body(
    mixer: Mixer,
    rate_body_rad_s: np.ndarray,
    rotor_speed_rad_s: np.ndarray,
    rotor_thrust_factor: np.ndarray | None = None,
    gyroscopic: bool = True,
) -> tuple[np.ndarray, np.ndarray]:
    """Force [N] and torque [N·m] of the rotors on the base, base frame, about O: thrust and
    drag of ``speed² · rotor_thrust_factor`` (faults; ``None`` = 1) and, when ``gyroscopic``,
    the rotors' gyroscopic torque at the body rate ``rate_body_rad_s`` (eq. 14). One formula
    for every engine (Pinocchio and MuJoCo plants)."""
    s = np.asarray(rotor_speed_rad_s, dtype=float)
    sq = s * s if rotor_thrust_factor is None else s * s * rotor_thrust_factor
    wrench = mixer.wrench(sq)
    momentum = rotor_momentum_z(s, mixer.rotors.rotor_inertia_kgm2) if gyroscopic else 0.0
    force = np.array([0.0, 0.0, wrench[0]])
    torque = wrench[1:4] + gyroscopic_torque_from_momentum(rate_body_rad_s, momentum)
    return force, torque
