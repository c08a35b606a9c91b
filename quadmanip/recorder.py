"""The recorder: preallocated series of one run, filled in place, one row per kept step.

The recorded signals are declared once, in :data:`quadmanip.results.SERIES`; the recorder
holds one array per signal (allocated by :meth:`SimulationResult.allocate`) and the loop
writes each kept step straight into them. What a controller does not declare
(:attr:`~quadmanip.interfaces.Controller.log_signals`) stays NaN / False.

Diagnostics of the truth (the plant's true first moment S, CoM offset ζc and Γarm) are not
computed in the loop: :func:`fill_truth_diagnostics` derives them from the recorded states,
true loads and applied thrust after the run.
"""

from __future__ import annotations

import numpy as np

from .results import SimulationResult

__all__ = ["Recorder", "fill_truth_diagnostics"]


class Recorder:
    """Writes kept steps into the arrays of ``result`` (see :meth:`write`).

    Args:
        result: A result from :meth:`SimulationResult.allocate` (rows to fill).
        log_signals: The controller's declared signals, in the order of ``Command.log``.
    """

    def __init__(self, result: SimulationResult, log_signals: tuple[str, ...]) -> None:
        self.result = result
        self.count = 0
        r = result
        self._t, self._q, self._v = r.t_s, r.q, r.v
        self._thrust_cmd, self._torque_cmd, self._arm_torque = (
            r.thrust_cmd_N,
            r.torque_cmd_Nm,
            r.arm_torque_Nm,
        )
        self._thrust_app, self._torque_app = r.thrust_applied_N, r.torque_applied_Nm
        self._speed, self._saturated = r.rotor_speed_rad_s, r.rotor_saturated
        self._estimate, self._true = r.load_mass_estimate_kg, r.load_mass_true_kg
        self._unclipped = r.load_mass_estimate_unclipped_kg
        self._log_arrays = tuple(getattr(r, name) for name in log_signals)

    def write(self, t_s, q, v, command, actuation, load_estimate_kg, load_true_kg,
              load_estimate_unclipped_kg=float("nan")) -> None:
        """Fill the next row: time [s], state, command, actuation, load estimate, truth and
        the estimator's estimate before its clip [kg] (NaN: none)."""
        n = self.count
        self._t[n] = t_s
        self._q[n] = q
        self._v[n] = v
        self._thrust_cmd[n] = command.thrust_N
        self._torque_cmd[n] = command.torque_body_Nm
        self._arm_torque[n] = command.arm_torque_Nm
        self._thrust_app[n] = actuation.thrust_applied_N
        self._torque_app[n] = actuation.torque_applied_Nm
        self._speed[n] = actuation.rotor_speed_rad_s
        self._saturated[n] = actuation.rotor_saturated
        self._estimate[n] = load_estimate_kg
        self._true[n] = load_true_kg
        self._unclipped[n] = load_estimate_unclipped_kg
        for array, value in zip(self._log_arrays, command.log, strict=True):
            array[n] = value
        self.count = n + 1


def fill_truth_diagnostics(result: SimulationResult, model) -> None:
    """Fill ``first_moment_true_kg_m``, ``com_offset_true_m`` and ``gamma_arm_true_Nm`` of
    every sample from its state, true load and applied thrust (free-flight form), using a
    copy of ``model`` (the plant's model is not touched)."""
    if result.n_samples == 0:
        return
    work = model.copy()
    arm_q = model.layout.arm_q
    loads = result.load_mass_true_kg
    for load in np.unique(loads):
        work.set_load_mass(float(load))
        for k in np.nonzero(loads == load)[0]:
            s = work.arm_first_moment(result.q[k, arm_q])
            result.first_moment_true_kg_m[k] = s
            result.com_offset_true_m[k] = s / work.arm_mass_kg
            result.gamma_arm_true_Nm[k] = work.gamma_arm_from_first_moment(
                s, thrust_N=float(result.thrust_applied_N[k])
            )
