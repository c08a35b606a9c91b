"""Flying on with a rotor that lost thrust: a fault-aware allocation, and what a complete
loss of one rotor asks of this vehicle.

:class:`FaultAwareController` wraps a controller of the whole vehicle (here the
``stiff_observer`` laws) and re-allocates its wrench demand knowing which rotor lost how much
thrust from when (the formulas: :mod:`quadmanip.kernels.fault`, called here and by the
engine's step). The knowledge is an **oracle fault flag**: the builder reads the scenario's
``[[rotor_faults]]`` (rotor, time, thrust factor); nothing is detected. For a partial loss
(thrust factor f > 0) it asks the weakened rotor for ``1/f`` times the squared speed that the
wanted wrench needs from it, so that the rotors really produce the wrench the flight law asks
for, yaw included (per-rotor clipping afterwards, flagged as saturation by the mixer as
usual). The arm's yaw moves are routed round the weakened rotor (by whole turns of the arm's
yaw joint: the same poses, another way there), since the arm's weight over that rotor asks it
for thrust it no longer has. After the fault the load estimator's samples are dropped (the
estimate freezes): the commanded thrust no longer equals the thrust produced, which the
estimator would read as mass.

A rotor thrust factor of 0 cannot be compensated. :func:`relaxed_hover_equilibrium` computes
the relaxed hover of Mueller & D'Andrea ("Stability and control of a quadrocopter despite the
complete loss of one, two, or three propellers", ICRA 2014) for this vehicle: the constant body
rate ω̄ at which the three remaining rotors, the rotors' angular momentum, the yaw drag of
:mod:`quadmanip.kernels.aero` and the arm's centre-of-mass offset balance (Euler's equation
ω̄ × (I ω̄ + h e3) = Γ), with the averaged thrust along ω̄ carrying the weight. It says how
far z_b cones about the vertical and how large the roll–pitch rate is; with rotor 1 lost the
answer is outside the survival rule's bounds for every rotor-3 thrust and arm pose this
vehicle has (README; ``tests/test_rotor_loss.py``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from ..interfaces import Command
from ..rotors import ROTOR_POSITIONS_UNIT, Mixer

__all__ = [
    "FaultAwareController",
    "FaultAwareState",
    "FrozenAfterFault",
    "RelaxedHover",
    "relaxed_hover_equilibrium",
]


@dataclass(frozen=True)
class FaultAwareState:
    """The wrapped controller's state and the controller's clock [s]."""

    inner: Any
    t_s: float

    @property
    def load_mass_estimate_kg(self) -> float:
        """The load mass [kg] the wrapped controller assumes."""
        return self.inner.load_mass_estimate_kg


def _factor_schedule(faults) -> list[tuple[float, int, float]]:
    return sorted((float(f.time_s), int(f.rotor) - 1, float(f.thrust_factor)) for f in faults)


class FaultAwareController:
    """``inner`` with its wrench re-allocated for the known rotor faults (module docstring).

    Args:
        inner: A controller (:class:`quadmanip.interfaces.Controller`) whose command's thrust
            and torque are the wrench wanted from the rotors.
        mixer: The vehicle's mixer (its matrix maps squared speeds to the wrench).
        faults: The rotor faults (``time_s``, ``rotor`` 1..4, ``thrust_factor``) the controller
            is told of (the oracle fault flag).
    """

    def __init__(self, inner: Any, mixer: Mixer, faults=()) -> None:
        self.inner = inner
        self.mixer = mixer
        self.schedule = _factor_schedule(faults)
        self.rotor_bearing_rad = tuple(
            math.atan2(float(p[1]), float(p[0])) for p in ROTOR_POSITIONS_UNIT
        )
        """Bearing [rad] of rotors 1..4 about z_b from +x_b (arm yaw 0)."""
        self.log_signals = tuple(inner.log_signals)
        for name in ("mass_without_load_kg", "torque_limit_body_Nm"):
            if hasattr(inner, name):
                setattr(self, name, getattr(inner, name))

    def thrust_factor(self, t_s: float) -> np.ndarray:
        """The thrust factor of rotors 1..4 the controller knows of at ``t_s`` [s]."""
        factor = np.ones(4)
        for time_s, j, f in self.schedule:
            if t_s >= time_s - 1e-9:
                factor[j] = f
        return factor

    def arm_reference(self, reference, measurement, factor: np.ndarray):
        """``reference`` with the arm yaw target moved by whole turns so that the arm's
        swing from its measured yaw does not sweep over a weakened rotor (its weight would ask
        that rotor for the thrust it no longer has; the rule:
        :func:`quadmanip.kernels.fault.fault_arm_yaw_target`). Arm yaw 0 points along +x_b."""
        from ..kernels.fault import fault_arm_yaw_target

        if not np.any(factor < 1.0):
            return reference
        target = np.array(reference.arm_targets_rad, dtype=float)
        target[0] = fault_arm_yaw_target(
            float(target[0]), float(measurement.arm_angles_rad[0]),
            tuple(float(f) for f in factor), self.rotor_bearing_rad)
        return replace(reference, arm_targets_rad=target)

    def initial_state(self, measurement, load_mass_estimate_kg: float = 0.0) -> FaultAwareState:
        """The wrapped controller's initial state, clock at 0."""
        return FaultAwareState(self.inner.initial_state(measurement, load_mass_estimate_kg), 0.0)

    def compute(self, state: FaultAwareState, measurement, reference, dt_s: float):
        """The wrapped controller's command with the wrench re-allocated."""
        factor = self.thrust_factor(state.t_s)
        reference = self.arm_reference(reference, measurement, factor)
        command, inner = self.inner.compute(state.inner, measurement, reference, dt_s)
        nxt = FaultAwareState(inner, state.t_s + dt_s)
        if np.all(factor == 1.0) or np.any(factor <= 0.0):
            return command, nxt  # nothing to compensate (a lost rotor: see the module)
        from ..kernels.fault import fault_aware_wrench

        r = self.mixer.rotors
        sent = fault_aware_wrench(
            (float(command.thrust_N), *(float(x) for x in command.torque_body_Nm)),
            tuple(float(f) for f in factor), r.thrust_coefficient_N_s2,
            r.drag_coefficient_Nm_s2, r.arm_length_m)
        return Command(sent[0], np.array(sent[1:]), command.arm_torque_Nm, command.log), nxt

    def switch_load_estimate(self, state: FaultAwareState, load_mass_kg, measurement, reference):
        """The wrapped controller's hand-over."""
        inner = self.inner.switch_load_estimate(state.inner, load_mass_kg, measurement, reference)
        return FaultAwareState(inner, state.t_s)


class FrozenAfterFault:
    """A load estimator whose samples from ``time_s`` [s] on are dropped (its estimate stays)."""

    def __init__(self, estimator: Any, time_s: float) -> None:
        self.estimator = estimator
        self.time_s = float(time_s)

    def initial_state(self):
        """The wrapped estimator's."""
        return self.estimator.initial_state()

    def update(self, state, t_s: float, thrust_N: float, measurement):
        """The wrapped estimator's update before ``time_s``; the same state after."""
        if t_s >= self.time_s - 1e-9:
            return state
        return self.estimator.update(state, t_s, thrust_N, measurement)

    def estimate(self, state):
        """The wrapped estimator's."""
        return self.estimator.estimate(state)

    def unclipped_estimate(self, state):
        """The wrapped estimator's estimate before its clip [kg] (``None`` when it does not
        say; :meth:`quadmanip.estimation.base.LoadMassEstimator.unclipped_estimate`)."""
        read = getattr(self.estimator, "unclipped_estimate", None)
        return None if read is None else read(state)


@dataclass(frozen=True)
class RelaxedHover:
    """A relaxed-hover equilibrium (:func:`relaxed_hover_equilibrium`).

    Attributes:
        rotor_thrust_N: Thrust of rotors 1..4 [N] (the lost rotor 0).
        rate_body_rad_s: The constant body rate ω̄ (3,) [rad/s].
        roll_pitch_rate_rad_s: |(ω̄_x, ω̄_y)| [rad/s] (the survival rule bounds it by 2).
        cone_deg: Angle between z_b and ω̄ [deg]: z_b cones about the vertical by it (the
            survival rule bounds the tilt by 15°).
        yaw_damping_N_m_s_per_rad: The yaw damping at these rotor speeds [N·m·s/rad].
        rotor_fraction: Each rotor's thrust over its largest [-].
    """

    rotor_thrust_N: np.ndarray
    rate_body_rad_s: np.ndarray
    roll_pitch_rate_rad_s: float
    cone_deg: float
    yaw_damping_N_m_s_per_rad: float
    rotor_fraction: np.ndarray


def relaxed_hover_equilibrium(
    rotors,
    inertia_com_kgm2: np.ndarray,
    mass_kg: float,
    com_x_m: float,
    gravity_m_s2: float,
    opposite_thrust_N: float,
    yaw_drag_N_m_s_per_rad: float,
    rotor_drag_N_s2_per_m_rad: float,
) -> RelaxedHover:
    """The symmetric relaxed hover with rotor 1 lost (Mueller & D'Andrea 2014, §IV): rotors
    2 and 4 at one thrust F, rotor 3 (opposite the lost one) at ``opposite_thrust_N`` [N],
    a constant body rate ω̄ = (p, 0, r).

    Euler's equation ω̄ × (I ω̄ + h e3) = Γ about the centre of mass, with I =
    ``inertia_com_kgm2`` (its diagonal is used: the products of inertia of the arm poses
    considered are < 2 % of it), the centre of mass at ``com_x_m`` [m] on the body x axis (the
    arm's pose sets it; +x is towards rotor 3), the rotors' momentum h = Jr Σ spin_j s_j:

    * yaw: κ (f3 − 2F) − D r = 0, κ = k/b, D = c_yaw + c_H d² Σ s_j (the yaw damping of
      :mod:`quadmanip.kernels.aero`): the spin rate r;
    * pitch: p ((I_x − I_z) r − h) = Γ_y = −(d − x_c) f3 + 2 x_c F: the roll–pitch rate;
    * roll: q = 0 (f2 = f4);
    * weight: 2F + f3 = m g (z_b vertical: a lower bound on F; on the cone of half-angle
      β = atan(|p|/|r|) that z_b sweeps about the vertical, F is larger by 1/cos β).
    """
    b, k, d = rotors.thrust_coefficient_N_s2, rotors.drag_coefficient_Nm_s2, rotors.arm_length_m
    jr, f_max = rotors.rotor_inertia_kgm2, b * rotors.max_speed_rad_s**2
    ix, _, iz = np.diag(np.asarray(inertia_com_kgm2, dtype=float))
    f3, weight = float(opposite_thrust_N), mass_kg * gravity_m_s2
    side = 0.5 * (weight - f3)  # the weight with z_b vertical: a lower bound (cone: 1/cos)
    s_side, s3 = math.sqrt(max(side, 0.0) / b), math.sqrt(f3 / b)
    h = jr * (2.0 * s_side - s3)  # rotors 2, 4 counter-clockwise, 3 clockwise
    damping = yaw_drag_N_m_s_per_rad + rotor_drag_N_s2_per_m_rad * d * d * (2.0 * s_side + s3)
    r = (k / b) * (f3 - 2.0 * side) / damping
    torque_y = -(d - com_x_m) * f3 + 2.0 * com_x_m * side
    p = torque_y / ((ix - iz) * r - h)
    f = np.array([0.0, side, f3, side])
    w = np.array([p, 0.0, r])
    cone = math.degrees(math.atan2(abs(p), abs(r)))
    return RelaxedHover(f, w, abs(p), cone, damping, f / f_max)
