"""Sensors: between the true state ``(q, v)`` and the :class:`Measurement` controllers read.

* :class:`PerfectSensors`: the state itself, the base velocity converted to the WORLD frame
  (Pinocchio's ``v`` holds it in the LOCAL base frame).
* :class:`NoisySensors`: zero-mean Gaussian noise on the attitude (a small body rotation),
  the body rates, the position and the velocity, from one seeded generator (deterministic for
  a given seed; a new instance starts the sequence again).

Both implement :class:`quadmanip.interfaces.Sensors`.
"""

from __future__ import annotations

import numpy as np

from . import quaternion as quat
from .interfaces import Measurement

__all__ = ["measure_state", "PerfectSensors", "NoisySensors"]


def measure_state(layout, q: np.ndarray, v: np.ndarray) -> Measurement:
    """The exact measurement of ``(q, v)`` for a model with state layout ``layout``."""
    x, y, z, w = q[layout.base_quat_xyzw]
    vx, vy, vz = v[layout.base_linear_velocity] if layout.root == "free_flyer" else (0.0, 0.0, 0.0)
    # R(q) v with R of eq. (3), written out (cheaper than building R for one vector).
    vel = np.array(
        [
            (1 - 2 * (y * y + z * z)) * vx + 2 * (x * y - w * z) * vy + 2 * (x * z + w * y) * vz,
            2 * (x * y + w * z) * vx + (1 - 2 * (x * x + z * z)) * vy + 2 * (y * z - w * x) * vz,
            2 * (x * z - w * y) * vx + 2 * (y * z + w * x) * vy + (1 - 2 * (x * x + y * y)) * vz,
        ]
    )
    position = q[layout.base_position].copy() if layout.root == "free_flyer" else np.zeros(3)
    return Measurement(
        position,
        vel,
        np.array([w, x, y, z]),
        v[layout.base_angular_velocity].copy(),
        q[layout.arm_q].copy(),
        v[layout.arm_v].copy(),
    )


class PerfectSensors:
    """The true state, exactly (see :func:`measure_state`).

    Args:
        layout: The plant model's :class:`~quadmanip.model.StateLayout`.
    """

    def __init__(self, layout) -> None:
        self.layout = layout

    def measure(self, q: np.ndarray, v: np.ndarray) -> Measurement:
        return measure_state(self.layout, q, v)


class NoisySensors:
    """Gaussian noise on the attitude, rates, position and velocity; arm angles exact.

    Args:
        layout: The plant model's state layout.
        noise: The standard deviations and the seed
            (:class:`quadmanip.scenario.MeasurementNoise`).
    """

    def __init__(self, layout, noise) -> None:
        self.layout = layout
        self.noise = noise
        self.rng = np.random.default_rng(noise.seed)

    def measure(self, q: np.ndarray, v: np.ndarray) -> Measurement:
        meas = measure_state(self.layout, q, v)
        n, rng = self.noise, self.rng
        att = rng.normal(0.0, n.attitude_std_rad, 3) if n.attitude_std_rad > 0 else None
        rate = rng.normal(0.0, n.rate_std_rad_s, 3) if n.rate_std_rad_s > 0 else 0.0
        pos = rng.normal(0.0, n.position_std_m, 3) if n.position_std_m > 0 else 0.0
        vel = rng.normal(0.0, n.velocity_std_m_s, 3) if n.velocity_std_m_s > 0 else 0.0
        qm = meas.quat_wxyz
        if att is not None:
            angle = float(np.linalg.norm(att))
            dq = quat.from_axis_angle(att, angle) if angle > 0 else quat.IDENTITY_WXYZ
            qm = quat.multiply(qm, dq)
        return Measurement(
            meas.position_world_m + pos,
            meas.velocity_world_m_s + vel,
            qm,
            meas.rate_body_rad_s + rate,
            meas.arm_angles_rad,
            meas.arm_rates_rad_s,
        )
