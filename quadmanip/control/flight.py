"""The flight controller: position law → desired attitude and thrust → attitude law (eq. 20).

The controller evaluates Γ̂arm, the first moment Ŝ and m̂T at its load ESTIMATE (never the
plant's truth), as pure functions of the arm angles and the estimate
(:class:`~quadmanip.load_dependent.LoadDependentModel`; no model is changed). The estimate
lives in :class:`FlightState`, so :meth:`FlightController.compute_from_measurement` is a pure
function of its arguments. Sensors go through one replaceable function, :func:`measure`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from .. import _validate as val
from ..errors import ParameterError
from ..interfaces import Measurement
from ..load_dependent import LoadDependentModel
from ..model import GAMMA_ARM_FORMS, QuadManipModel
from ..params import PAPER_THRUST_BOUND_N
from ..sensors import measure_state
from .attitude import AttitudeGains
from .position import (
    PositionGains,
)

__all__ = [
    "Measurement",
    "measure",
    "FlightReference",
    "FlightState",
    "SaturationFlags",
    "FlightCommand",
    "FlightController",
]


def measure(model: QuadManipModel, q: np.ndarray, v: np.ndarray) -> Measurement:
    """Perfect sensors: the state itself, the base velocity converted to the world frame with R
    (Pinocchio's ``v`` holds it in the LOCAL base frame); :func:`quadmanip.sensors.measure_state`
    for ``model``'s layout."""
    return measure_state(model.layout, q, v)


@dataclass(frozen=True)
class FlightReference:
    """Desired position of O in the world [m] and desired yaw ψd [rad] (ZYX)."""

    position_world_m: np.ndarray
    yaw_rad: float = 0.0


@dataclass(frozen=True)
class FlightState:
    """The controller's state.

    Attributes:
        position_integral_m_s: ∫e per world axis [m·s].
        load_mass_estimate_kg: The load mass the controller assumes [kg] (0: m̂T = m0).
    """

    position_integral_m_s: np.ndarray
    load_mass_estimate_kg: float = 0.0


@dataclass(frozen=True)
class SaturationFlags:
    """Which saturation was active in one step.

    Attributes:
        attitude_inner: (3,) σ_Mi1 active per body axis.
        attitude_outer: (3,) σ_Mi2 active per body axis.
        position: (3,) a saturation of the position chain active per world axis.
        thrust_clamped: ``m̂ |f|`` lay outside the thrust range.
    """

    attitude_inner: np.ndarray
    attitude_outer: np.ndarray
    position: np.ndarray
    thrust_clamped: bool


@dataclass(frozen=True)
class FlightCommand:
    """Output of one step of the flight controller.

    Attributes:
        thrust_N: Collective thrust u [N].
        torque_body_Nm: Γ (3,) [N·m], base frame.
        quat_desired_wxyz: qd (4,).
        accel_m_s2: r (3,) [m/s²], world frame.
        gamma_arm_hat_Nm: Γ̂arm (3,) [N·m] from the controller's model (zero without
            feed-forward).
        first_moment_hat_kg_m: Ŝ (3,) [kg·m], base frame, with the estimated load.
        com_offset_hat_m: ζ̂c = Ŝ / m̂a (3,) [m], base frame.
        flags: Active saturations.
    """

    thrust_N: float
    torque_body_Nm: np.ndarray
    quat_desired_wxyz: np.ndarray
    accel_m_s2: np.ndarray
    gamma_arm_hat_Nm: np.ndarray
    first_moment_hat_kg_m: np.ndarray
    com_offset_hat_m: np.ndarray
    flags: SaturationFlags


class FlightController:
    """Position and attitude control of the aerial manipulator (paper §3-4).

    Args:
        model: The vehicle model (copied, never changed; the load estimate comes with
            :class:`FlightState`, start: 0 kg).
        attitude_gains: Gains of eq. (20).
        position_gains: Gains and form of the position law.
        thrust_max_N: Largest commanded thrust u_max [N].
        thrust_min_N: Smallest commanded thrust u_min [N] (> 0).
        gamma_arm_form: ``free_flight`` (the plant flies) or ``pivot`` (gimbal bench plant);
            README, difference 3: the form must match the plant.
        gamma_arm_feedforward: Use Γ̂arm in eq. (20) (False: Γ̂arm = 0).
        measure_fn: The sensor model ``(model, q, v) -> Measurement``.
    """

    def __init__(
        self,
        model: QuadManipModel,
        attitude_gains: AttitudeGains | None = None,
        position_gains: PositionGains | None = None,
        thrust_max_N: float = PAPER_THRUST_BOUND_N,
        gamma_arm_form: str = "free_flight",
        gamma_arm_feedforward: bool = True,
        thrust_min_N: float = 0.1,
        measure_fn: Callable[[QuadManipModel, np.ndarray, np.ndarray], Measurement] = measure,
    ) -> None:
        o = "FlightController"
        if gamma_arm_form not in GAMMA_ARM_FORMS:
            raise ParameterError(
                f"{o}.gamma_arm_form must be one of {GAMMA_ARM_FORMS}; got {gamma_arm_form!r}"
            )
        self.thrust_max_N = val.positive(o, "thrust_max_N", thrust_max_N, "N")
        self.thrust_min_N = val.positive(o, "thrust_min_N", thrust_min_N, "N")
        if self.thrust_min_N >= self.thrust_max_N:
            raise ParameterError(
                f"{o}.thrust_min_N must be < thrust_max_N = {self.thrust_max_N}; got {thrust_min_N}"
            )
        self.model = model.copy()  # never changed: load 0, for layout and sensors
        self.model.set_load_mass(0.0)
        self.vehicle = LoadDependentModel(model)
        self.mass_without_load_kg = self.vehicle.mass_without_load_kg
        self.attitude_gains = attitude_gains or AttitudeGains()
        self.position_gains = position_gains or PositionGains()
        self.gamma_arm_form = gamma_arm_form
        self.gamma_arm_feedforward = bool(gamma_arm_feedforward)
        self.measure_fn = measure_fn
        self.gravity_m_s2 = self.model.gravity_m_s2
        from .. import kernels  # numba (when installed) loads with the first controller
        from ..kernels import flight as kernel_flight

        self._kernel_flight, self._kernel_pure = kernel_flight, kernels.ACTIVE == "pure"
        self._kernel_params = kernel_flight.flight_params(
            self.attitude_gains,
            self.position_gains,
            self.thrust_max_N,
            self.thrust_min_N,
            self.gravity_m_s2,
            self.gamma_arm_form,
            self.gamma_arm_feedforward,
        )

    def initial_state(self, load_mass_estimate_kg: float = 0.0) -> FlightState:
        """Zero integrals and the given load estimate [kg]."""
        m = val.non_negative("FlightState", "load_mass_estimate_kg", load_mass_estimate_kg, "kg")
        return FlightState(np.zeros(3), m)

    def measure(self, q: np.ndarray, v: np.ndarray) -> Measurement:
        """The sensor model applied to the state ``(q, v)``."""
        return self.measure_fn(self.model, q, v)

    def compute_from_measurement(
        self,
        state: FlightState,
        meas: Measurement,
        reference: FlightReference,
        dt_s: float,
    ) -> tuple[FlightCommand, FlightState]:
        """One control step from the measurement ``meas``; returns the command and the next
        state.

        One call of the kernel :func:`quadmanip.kernels.flight.flight_control` (position law,
        desired attitude and thrust, Γ̂arm, eq. 20, integral held while u is clamped), the
        same laws as :mod:`.position` and :mod:`.attitude`, compiled when numba is there."""
        load = state.load_mass_estimate_kg
        frozen = self.vehicle.at(load)
        s_hat = self.vehicle.first_moment(meas.arm_angles_rad, load)
        inp = (
            meas.position_world_m.tolist()
            + meas.velocity_world_m_s.tolist()
            + meas.quat_wxyz.tolist()
            + meas.rate_body_rad_s.tolist()
            + np.asarray(reference.position_world_m, dtype=float).tolist()
            + [float(reference.yaw_rad)]
            + state.position_integral_m_s.tolist()
            + s_hat.tolist()
            + [frozen.total_mass_kg, frozen.arm_mass_kg, float(dt_s)]
            + [0.0] * 9  # no feed-forward (kernels.flight.IN)
        )
        kf = self._kernel_flight
        if self._kernel_pure:
            out_list = [0.0] * kf.FLIGHT_OUTPUTS
            kf.flight_control(self._kernel_params, inp, out_list)
            out = np.array(out_list)
        else:
            out = np.empty(kf.FLIGHT_OUTPUTS)
            kf.flight_control(self._kernel_params, np.array(inp), out)
        flags = out[20:30] != 0.0
        command = FlightCommand(
            float(out[0]),
            out[1:4],
            out[4:8],
            out[8:11],
            out[11:14],
            s_hat,
            out[30:33],
            SaturationFlags(flags[0:3], flags[3:6], flags[6:9], bool(flags[9])),
        )
        return command, FlightState(out[14:17], load)

    def switch_load_estimate_measured(
        self,
        state: FlightState,
        load_mass_kg: float,
        meas: Measurement,
        reference: FlightReference,
    ) -> FlightState:
        """Change the load estimate bumplessly (README, difference 10), at the measurement
        ``meas`` (what the controller reads, never the true state).

        The integrals are reset so that, at this measurement, the new m̂T gives the same thrust
        vector ``u b3`` as the old one: the target acceleration is ``f u_old/(m̂T_new |f|) −
        g e3``. Without it u jumps by about ``g Δm`` (1.1 N for 0.110 kg).
        """
        load_mass_kg = val.non_negative("FlightController", "load_mass_kg", load_mass_kg, "kg")
        integral = np.array(bumpless_integral_of(
            self, state, meas, reference, load_mass_kg, (0.0, 0.0, 0.0)
        ))
        return replace(state, position_integral_m_s=integral, load_mass_estimate_kg=load_mass_kg)


def bumpless_integral_of(flight: FlightController, state: FlightState, meas: Measurement,
                         reference, load_mass_kg: float, accel_ff_m_s2) -> tuple:
    """The integral ∫e [m·s] of ``flight`` after its load estimate becomes ``load_mass_kg``
    [kg], bumpless at the measurement ``meas`` (kernel
    :func:`quadmanip.kernels.control.bumpless_integral`); ``accel_ff_m_s2``: the feed-forward
    acceleration [m/s²] the controller adds to the position law's output."""
    from ..kernels.control import bumpless_integral

    return bumpless_integral(
        tuple(tuple(float(c) for c in axis) for axis in flight.position_gains._arrays["coeffs"]),
        tuple(float(c) for c in state.position_integral_m_s),
        tuple(float(a - b) for a, b in zip(meas.position_world_m, reference.position_world_m,
                                            strict=True)),
        tuple(float(c) for c in meas.velocity_world_m_s),
        tuple(float(c) for c in accel_ff_m_s2),
        float(reference.yaw_rad),
        float(flight.vehicle.total_mass_kg(state.load_mass_estimate_kg)),
        float(flight.vehicle.total_mass_kg(load_mass_kg)),
        float(flight.thrust_max_N),
        float(flight.gravity_m_s2),
        float(flight.thrust_min_N),
    )
