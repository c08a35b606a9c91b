"""Sensors: between the true state ``(q, v)`` and the :class:`Measurement` controllers read.

* :class:`PerfectSensors`: the state itself, the base velocity converted to the WORLD frame
  (Pinocchio's ``v`` holds it in the LOCAL base frame).
* :class:`NoisySensors`: zero-mean Gaussian noise on the attitude (a small body rotation),
  the body rates, the position and the velocity, from one seeded generator (deterministic for
  a given seed; a new instance starts the sequence again). Its draws come in rows of
  :data:`NOISE_ROW` (:meth:`NoisySensors.noise_rows`), one per measurement: the engine reads
  the same rows in blocks (``quadmanip.engine``), so both give the same measurements.

Both implement :class:`quadmanip.interfaces.Sensors`.
"""

from __future__ import annotations

import numpy as np

from .interfaces import Measurement
from .kernels.quaternion import quat_times_rotation

__all__ = ["NOISE_ROW", "NOISE_ROW_SIZE", "measure_state", "PerfectSensors", "NoisySensors"]

NOISE_ROW = {
    "attitude_rad": slice(0, 3),
    "rate_body_rad_s": slice(3, 6),
    "position_world_m": slice(6, 9),
    "velocity_world_m_s": slice(9, 12),
}
"""The noise of one measurement, by field: the rotation vector [rad] (body frame) that turns
the true attitude into the measured one, and what is added to the body rates [rad/s] (body
frame), the position [m] and the velocity [m/s] (world frame); zeros for a signal without
noise."""
NOISE_ROW_SIZE = 12


def measure_state(layout, q: np.ndarray, v: np.ndarray) -> Measurement:
    """The exact measurement of ``(q, v)`` for a model with state layout ``layout``."""
    x, y, z, w = q[layout.base_quat_xyzw]
    vx, vy, vz = v[layout.base_linear_velocity] if layout.root == "free_flyer" else (0.0, 0.0, 0.0)
    from .kernels.quaternion import quat_rotate  # R(q) v with R of eq. (3)

    vel = np.array(quat_rotate((float(w), float(x), float(y), float(z)),
                               (float(vx), float(vy), float(vz))))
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

    Each measurement draws, in this order, three values per signal whose standard deviation
    is > 0: attitude, rates, position, velocity (``rng.normal(0, std)``); a block of k rows
    (:meth:`noise_rows`) is the same numbers as k measurements in a row.

    Args:
        layout: The plant model's state layout.
        noise: The standard deviations and the seed
            (:class:`quadmanip.scenario.MeasurementNoise`).
    """

    def __init__(self, layout, noise) -> None:
        self.layout = layout
        self.noise = noise
        self.rng = np.random.default_rng(noise.seed)
        n = noise
        stds = (n.attitude_std_rad, n.rate_std_rad_s, n.position_std_m, n.velocity_std_m_s)
        self._columns = [i for i, std in enumerate(stds) if std > 0]
        self._scales = np.repeat([stds[i] for i in self._columns], 3)
        self.attitude_noise = n.attitude_std_rad > 0
        """Whether the attitude is rotated (False: the true attitude, exactly)."""

    def noise_rows(self, n_rows: int) -> np.ndarray:
        """The noise of the next ``n_rows`` measurements, (n_rows, :data:`NOISE_ROW_SIZE`)
        rows of :data:`NOISE_ROW` (the generator advances by as many measurements)."""
        drawn = self.rng.normal(0.0, self._scales, size=(n_rows, self._scales.size))
        rows = np.zeros((n_rows, NOISE_ROW_SIZE))
        for j, i in enumerate(self._columns):
            rows[:, 3 * i:3 * i + 3] = drawn[:, 3 * j:3 * j + 3]
        return rows

    def measure(self, q: np.ndarray, v: np.ndarray) -> Measurement:
        meas = measure_state(self.layout, q, v)
        row = self.noise_rows(1)[0]
        qm = meas.quat_wxyz
        if self.attitude_noise:
            qm = np.array(quat_times_rotation(qm, row[0:3]))
        return Measurement(
            meas.position_world_m + row[6:9],
            meas.velocity_world_m_s + row[9:12],
            qm,
            meas.rate_body_rad_s + row[3:6],
            meas.arm_angles_rad,
            meas.arm_rates_rad_s,
        )
