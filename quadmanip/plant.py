"""The exact coupled multibody plant: Pinocchio's ABA on the free-flyer (or pivot) model.

Inputs (:class:`PlantInput`): the four rotor speeds (thrust, drag and gyroscopic torques act
on the base), the arm joint torques, and external forces given in the WORLD frame at any named
frame or point (:class:`ExternalForce`). Inputs are held constant over a step. The world
acts at every stage from the stage's state: the ground (:mod:`quadmanip.contact`, a
:class:`~quadmanip.scenario.Ground`) and the air (:mod:`quadmanip.kernels.aero`, an
:class:`~quadmanip.scenario.Aerodynamics`), both optional.

* :meth:`Plant.acceleration` / :meth:`Plant.derivative`: pure state derivative.
* :meth:`Plant.step`: one step of the chosen integrator:

  - ``rkmk4``: 4th-order Runge-Kutta-Munthe-Kaas on the Lie group. Stages live in the Lie
    algebra at ``q``; the stage velocities are mapped back with the inverse of the right
    Jacobian of ``integrate`` (``dexp⁻¹``), without which RK4 is only 2nd order in ``q`` for a
    free flyer;
  - ``semi_implicit_euler``: ``v⁺ = v + dt a(q, v)``, ``q⁺ = q ⊕ dt v⁺`` (1st order, cheap).

The plant never changes its inputs; the true load mass is changed with
``plant.model.set_load_mass`` and is independent of any controller's estimate.

Its length: the plant step is one algorithm (checks, the two integrators, the contact and
the blow-up report) over one state; its arithmetic is in :mod:`quadmanip.kernels`.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pinocchio as pin

from . import _validate as val
from .errors import IntegrationError, ModelError, ParameterError, QuadmanipError, StateError
from .kernels import ACTIVE
from .kernels.contact import external_wrench
from .model import QuadManipModel
from .params import RotorParams
from .plant_inputs import INTEGRATORS, MAX_STEP_S, ExternalForce, PlantInput
from .rotors import Mixer, gyroscopic_torque_from_momentum, rotor_momentum_z, rotor_wrench_body
from .scenario import Aerodynamics, Ground

__all__ = [
    "ExternalForce",
    "PlantInput",
    "Plant",
    "INTEGRATORS",
    "MAX_STEP_S",
    "check_time_step",
]

_F64 = np.dtype(np.float64)
_QUIET_SUM_SQ = 1e16
"""Below this sum of squares of a step's state and inputs (every |x| < 1e8) a step cannot
overflow, so :meth:`Plant.step` runs it without silencing NumPy's overflow warnings."""

_POINT_CACHE_SIZE = 64
"""Most points of external forces :meth:`Plant._point` keeps (then it starts afresh)."""
_PURE = ACTIVE == "pure"

_QUAT_NORM_SQ_TOL = 1.9e-6
"""Tolerance on ``|q_quat|² - 1`` of the fast check (about ``| |q| - 1 | <= 1e-6``)."""


def check_time_step(dt_s: Any) -> float:
    """``dt_s`` as a float in ``(0, MAX_STEP_S]`` [s], or :class:`IntegrationError` naming the
    value (strings, bools, None, arrays, NaN, inf, <= 0 and too large are refused)."""
    if dt_s.__class__ is float and 0.0 < dt_s <= MAX_STEP_S:  # the hot path
        return dt_s
    accepted = f"a number in (0, {MAX_STEP_S}] s"
    x = val.real("time step", dt_s, accepted, IntegrationError)
    if not 0.0 < x <= MAX_STEP_S:
        raise IntegrationError(f"time step must be {accepted}; got {dt_s!r}")
    return x


def check_plant_arguments(
    model: QuadManipModel, q: Any, v: Any, inp: PlantInput
) -> tuple[np.ndarray, np.ndarray]:
    """``(q, v)`` as float arrays, or :class:`StateError` unless they have ``model``'s sizes,
    are finite with a unit base quaternion, ``inp`` is a :class:`PlantInput` and its inputs
    are finite (a cheap test first; the detailed one only when it fails). Shared by every
    plant (Pinocchio, MuJoCo)."""
    if inp.__class__ is not PlantInput:
        raise StateError(f"the plant input must be a PlantInput; got {type(inp).__name__}")
    q, v = model.as_state(q, v)
    speed, arm, factor = inp.rotor_speed_rad_s, inp.arm_torque_Nm, inp.rotor_thrust_factor
    total = float(speed.dot(speed) + arm.dot(arm))
    if factor is not None:
        total += float(factor.dot(factor))
    if not math.isfinite(total):
        for name, value in (
            ("rotor_speed_rad_s", speed),
            ("arm_torque_Nm", arm),
            ("rotor_thrust_factor", factor),
        ):
            if value is not None and not np.all(np.isfinite(value)):
                raise StateError(f"PlantInput.{name} must be finite; got {value.tolist()!r}")
    return q, v


class Plant:
    """Forward dynamics of the aerial manipulator.

    Args:
        model: The plant's own :class:`QuadManipModel` (holds the true load).
        rotors: Rotor parameters (default: those of ``model.params``).
        integrator: One of :data:`INTEGRATORS`.
        rotor_gyroscopic: Include the rotor gyroscopic torque of eq. (14).
        ground: A :class:`~quadmanip.scenario.Ground` the vehicle can touch (free flyer
            only: the pivot bench's stand holds it clear of any ground); ``None`` or a
            disabled one: none.
        aero: An :class:`~quadmanip.scenario.Aerodynamics`; ``None``: no air.

    Attributes:
        contact: The :class:`~quadmanip.contact.GroundContact`, or ``None``.
    """

    def __init__(
        self,
        model: QuadManipModel,
        rotors: RotorParams | None = None,
        integrator: str = "rkmk4",
        rotor_gyroscopic: bool = True,
        *,
        ground=None,
        aero=None,
    ) -> None:
        if not isinstance(integrator, str) or integrator not in INTEGRATORS:
            raise IntegrationError(f"integrator must be one of {INTEGRATORS}; got {integrator!r}")
        if not isinstance(model, QuadManipModel):
            raise ModelError(f"Plant needs a QuadManipModel; got {type(model).__name__}")
        if rotors is not None and not isinstance(rotors, RotorParams):
            raise ParameterError(f"rotors must be a RotorParams or None; got {rotors!r}")
        if not isinstance(rotor_gyroscopic, (bool, np.bool_)):
            raise ParameterError(
                f"rotor_gyroscopic must be True or False; got {rotor_gyroscopic!r}"
            )
        if ground is not None and not isinstance(ground, Ground):
            raise ParameterError(f"ground must be a Ground or None; got {ground!r}")
        if aero is not None and not isinstance(aero, Aerodynamics):
            raise ParameterError(f"aero must be an Aerodynamics or None; got {aero!r}")
        self.model = model
        self.rotors = rotors or (model.params.rotors if model.params else RotorParams())
        self.aero = aero if aero is not None and aero.enabled else None
        from .kernels.aero import aero_coefficients

        self._aero_coeffs = np.array(aero_coefficients(self.aero, self.rotors.arm_length_m))
        self.contact = None
        if ground is not None and ground.enabled and model.root == "free_flyer":
            from .contact import GroundContact

            self.contact = GroundContact(model, ground)
        self.mixer = Mixer(self.rotors)
        self.integrator = integrator
        self.rotor_gyroscopic = rotor_gyroscopic
        self._fext = pin.StdVec_Force()
        for _ in range(model.model.njoints):
            self._fext.append(pin.Force.Zero())
        self._point_cache: dict[tuple, tuple] = {}  # Plant._point
        nj = model.model.njoints
        self._ext_wrench = [[0.0] * 6 for _ in range(nj)] if _PURE else np.zeros((nj, 6))
        self._fast_rkmk4 = None
        self._fast_euler = None
        lay = model.layout
        self._quat_slice = lay.base_quat_xyzw
        self._q_shape, self._v_shape = (lay.nq,), (lay.nv,)
        self._root_dim = lay.base_angular_velocity.stop - min(
            lay.base_linear_velocity.start, lay.base_angular_velocity.start
        )
        jid = lay.root_joint_id
        if model.model.joints[jid].idx_v != 0 or self._root_dim not in (3, 6):
            raise IntegrationError(
                "the plant needs the root joint first in v (free flyer or pivot)"
            )

    def set_load_mass(self, mass_kg: float) -> None:
        """Change the plant's TRUE load mass [kg] (controllers keep their own estimate)."""
        self.model.set_load_mass(mass_kg)

    # ---------------------------------------------------------------------------- wrench
    def _thrust_and_drag(
        self, rotor_speed_rad_s: np.ndarray, rotor_thrust_factor: np.ndarray | None
    ) -> np.ndarray:
        """(u [N], Γ1, Γ2, Γ3 [N·m]) of the rotors' thrust and drag, faults included."""
        s = np.asarray(rotor_speed_rad_s, dtype=float)
        sq = s * s if rotor_thrust_factor is None else s * s * rotor_thrust_factor
        return self.mixer.wrench(sq)

    def _rotor_momentum(self, rotor_speed_rad_s: np.ndarray) -> float:
        """Rotor momentum along z_b [kg·m²/s] for eq. (14); 0 when the term is off."""
        if not self.rotor_gyroscopic:
            return 0.0
        return rotor_momentum_z(rotor_speed_rad_s, self.rotors.rotor_inertia_kgm2)

    def rotor_wrench_body(
        self,
        v: np.ndarray,
        rotor_speed_rad_s: np.ndarray,
        rotor_thrust_factor: np.ndarray | None = None,
    ):
        """Force [N] and torque [N·m] of the rotors on the base, base frame, about O
        (:func:`quadmanip.rotors.rotor_wrench_body`); ``rotor_thrust_factor`` (4,) scales each
        rotor's thrust and drag (faults); ``None`` = 1."""
        return rotor_wrench_body(
            self.mixer,
            v[self.model.layout.base_angular_velocity],
            rotor_speed_rad_s,
            rotor_thrust_factor,
            self.rotor_gyroscopic,
        )

    def _point(self, frame: str, point_local_m: tuple[float, float, float]):
        """(joint, the point in the joint's frame [m]) of a point given in ``frame``."""
        key = (frame, point_local_m)
        hit = self._point_cache.get(key)
        if hit is None:
            fid = self.model.frame_id(frame)
            f = self.model.model.frames[fid]
            point = f.placement.act(np.asarray(point_local_m, dtype=float))
            if len(self._point_cache) >= _POINT_CACHE_SIZE:
                self._point_cache.clear()
            hit = self._point_cache[key] = (int(f.parentJoint),
                                            point.tolist() if _PURE else point)
        return hit

    def _external_forces(self, q: np.ndarray, forces: tuple[ExternalForce, ...]):
        """Per-joint forces in each joint's LOCAL frame, or ``None`` if there are none
        (:func:`quadmanip.kernels.contact.external_wrench` of each)."""
        if not forces:
            return None
        model, data = self.model.model, self.model.data
        pin.forwardKinematics(model, data, q)
        o_m_i, wrench, fext = data.oMi, self._ext_wrench, self._fext
        joints = []
        for ext in forces:
            joint, point_joint = self._point(ext.frame, ext.point_local_m)
            row = wrench[joint]
            if joint not in joints:
                joints.append(joint)
                for m in range(6):
                    row[m] = 0.0
            placement = o_m_i[joint].homogeneous
            external_wrench(placement.tolist() if _PURE else placement, point_joint,
                            ext.force_world_N, ext.torque_world_Nm, row)
        for j in range(model.njoints):
            fext[j] = pin.Force.Zero()
        for j in joints:
            row = wrench[j]
            fext[j] = pin.Force(np.array(row) if _PURE else row)
        return fext

    # -------------------------------------------------------------------------- dynamics
    def _held_force(self, inp: PlantInput) -> tuple[np.ndarray, float]:
        """The part of ``tau`` that is constant over a step (thrust, drag, arm torques) and
        the rotors' momentum along z_b [kg·m²/s] for the velocity-dependent eq. (14)."""
        lay = self.model.layout
        wrench = self._thrust_and_drag(inp.rotor_speed_rad_s, inp.rotor_thrust_factor)
        tau = np.zeros(lay.nv)
        if lay.base_force.stop > lay.base_force.start:
            tau[lay.base_force.start + 2] = wrench[0]
        tau[lay.base_torque] = wrench[1:4]
        tau[lay.arm_v] = inp.arm_torque_Nm
        return tau, self._rotor_momentum(inp.rotor_speed_rad_s)

    def _accel(self, q, v, tau_held, rotor_momentum, inp, contact=True) -> np.ndarray:
        """ABA with the held force plus the gyroscopic torque at this stage's rate (eq. 14),
        the air at this stage's velocity and the ground at this stage's state (unless
        ``contact`` is False: the step cannot reach it)."""
        if rotor_momentum != 0.0:
            lay = self.model.layout
            tau = tau_held.copy()
            tau[lay.base_torque] += gyroscopic_torque_from_momentum(
                v[lay.base_angular_velocity], rotor_momentum
            )
        else:
            tau = tau_held
        if self.aero is not None:
            from .kernels.aero import aero_weights, aero_wrench

            tau = tau.copy()
            weights = np.zeros(4)
            factor = inp.rotor_thrust_factor
            aero_weights(inp.rotor_speed_rad_s, np.ones(4) if factor is None else factor, weights)
            aero_wrench(v, self._root_dim, self._aero_coeffs, weights, tau)
        fext = self._external_forces(q, inp.external_forces)
        if contact and self.contact is not None:
            fext = self.contact.forces(q, v, fext)
        model, data = self.model.model, self.model.data
        if fext is None:
            return pin.aba(model, data, q, v, tau).copy()
        return pin.aba(model, data, q, v, tau, fext).copy()

    def acceleration(self, q: np.ndarray, v: np.ndarray, inp: PlantInput) -> np.ndarray:
        """``dv/dt`` [m/s², rad/s²] from ABA (base part: d/dt of the LOCAL twist)."""
        q, v = self.check_arguments(q, v, inp)
        tau, momentum = self._held_force(inp)
        return self._accel(q, v, tau, momentum, inp)

    def derivative(self, q: np.ndarray, v: np.ndarray, inp: PlantInput):
        """The state derivative ``(dq as a tangent vector = v, dv/dt)``."""
        q, v = self.check_arguments(q, v, inp)
        return v.copy(), self.acceleration(q, v, inp)

    def check_arguments(
        self, q: np.ndarray, v: np.ndarray, inp: PlantInput
    ) -> tuple[np.ndarray, np.ndarray]:
        """:func:`check_plant_arguments` for this plant's model."""
        return check_plant_arguments(self.model, q, v, inp)

    def step(self, q: np.ndarray, v: np.ndarray, inp: PlantInput, dt_s: float):
        """Advance the state by ``dt_s`` [s]; returns new ``(q, v)`` (inputs are unchanged).

        ``q``, ``v`` may be float arrays or array-likes (lists) of the model's sizes.
        Raises :class:`IntegrationError` for a step that is not a number in
        ``(0, MAX_STEP_S]`` or whose result is not finite (the dynamics overflowed: the
        message names the parts that blew up and the largest inputs), and
        :class:`StateError` for a malformed or non-finite state or input.
        """
        if dt_s.__class__ is not float or not 0.0 < dt_s <= MAX_STEP_S:
            dt_s = check_time_step(dt_s)
        # One cheap test of the common case: float arrays of the right shapes, every entry
        # of moderate size (|x| < 1e8: no overflow is possible in one step) and a unit base
        # quaternion. Anything else gets the detailed checks and runs with overflow silenced
        # (a non-finite result is reported below in any case).
        try:
            speed, arm, factor = inp.rotor_speed_rad_s, inp.arm_torque_Nm, inp.rotor_thrust_factor
            quat = q[self._quat_slice]
            total = float(q.dot(q) + v.dot(v) + speed.dot(speed) + arm.dot(arm))
            if factor is not None:
                total += float(factor.dot(factor))
            quiet = (
                total < _QUIET_SUM_SQ
                and inp.__class__ is PlantInput
                and not inp.external_forces
                and q.shape == self._q_shape
                and v.shape == self._v_shape
                and q.dtype is v.dtype is _F64
                and abs(float(quat.dot(quat)) - 1.0) <= _QUAT_NORM_SQ_TOL
            )
        except (AttributeError, TypeError, ValueError, IndexError, RuntimeWarning):
            quiet = False  # RuntimeWarning: an overflow of the test itself under "-W error"
        if quiet:
            q_next, v_next = self._integrate(q, v, inp, dt_s)
            try:
                if math.isfinite(float(q_next.dot(q_next) + v_next.dot(v_next))):
                    return q_next, v_next
            except RuntimeWarning:  # an overflow of the test under "-W error": check in detail
                pass
        else:
            with np.errstate(over="ignore", invalid="ignore"):
                q, v = self.check_arguments(q, v, inp)
                try:
                    q_next, v_next = self._integrate(q, v, inp, dt_s)
                except QuadmanipError:  # the library's own refusal (e.g. an unknown frame)
                    raise
                except (ValueError, OverflowError, ZeroDivisionError):
                    # the plain-Python kernels raise where compiled code gives inf or NaN
                    q_next = np.full_like(q, np.nan)
                    v_next = np.full_like(v, np.nan)
        if not (np.all(np.isfinite(q_next)) and np.all(np.isfinite(v_next))):
            raise IntegrationError(self._blow_up_message(q, v, inp, dt_s, q_next, v_next))
        return q_next, v_next

    def _integrate(self, q: np.ndarray, v: np.ndarray, inp: PlantInput, dt_s: float):
        """One step of the chosen integrator on checked arguments, in the kernel drivers the
        engine's batched step shares: RKMK4 in :class:`quadmanip.kernels.plant_step.FastRKMK4`
        (an exact ``dexp⁻¹``; Pinocchio's ABA gives the dynamics), semi-implicit Euler in
        :class:`~quadmanip.kernels.plant_step.FastSemiImplicitEuler`, with the external forces
        and the ground at each stage's state (:meth:`_stage_forces`)."""
        touch = self.contact is not None and self.contact.may_touch(q, v, dt_s)
        if self.integrator == "semi_implicit_euler":
            fast = self._fast_euler
            if fast is None or fast.rotors is not self.rotors:
                from .kernels.plant_step import FastSemiImplicitEuler

                fast = self._fast_euler = FastSemiImplicitEuler(self)
        else:
            fast = self._fast_rkmk4
            if fast is None or fast.rotors is not self.rotors:
                from .kernels.plant_step import FastRKMK4

                fast = self._fast_rkmk4 = FastRKMK4(self)
        return fast.step(q, v, inp.rotor_speed_rad_s, inp.arm_torque_Nm, dt_s,
                         inp.rotor_thrust_factor, self._stage_forces(inp, touch))

    def _stage_forces(self, inp: PlantInput, touch: bool):
        """``forces(q_s, v_s)``: ABA's external forces at a stage's state (the input's
        forces, then the ground's added when ``touch``), or None when none can act."""
        if not inp.external_forces:
            return self.contact.forces if touch else None

        def forces(q_s, v_s):
            fext = self._external_forces(q_s, inp.external_forces)
            return self.contact.forces(q_s, v_s, fext) if touch else fext

        return forces

    def _blow_up_message(self, q, v, inp: PlantInput, dt_s: float, q_next, v_next) -> str:
        """Which parts of the state became non-finite, and the largest inputs of the step."""
        after = self.model.state_parts(q_next, v_next)
        before = self.model.state_parts(q, v)
        bad = [name for name, part in after.items() if not np.all(np.isfinite(part))]
        largest = ", ".join(
            f"max|{name}| = {float(np.max(np.abs(part))):.3g}" for name, part in before.items()
        )
        forces = [np.max(np.abs(f.force_world_N)) for f in inp.external_forces]
        return (
            f"Plant.step ({self.integrator}, dt_s = {dt_s:g} s) produced a non-finite "
            f"{', '.join(bad)}: the dynamics overflowed. The step started from {largest}; "
            f"max rotor speed {float(np.max(np.abs(inp.rotor_speed_rad_s))):.3g} rad/s, "
            f"max arm torque {float(np.max(np.abs(inp.arm_torque_Nm))):.3g} N·m"
            + (f", max external force {max(forces):.3g} N" if forces else "")
            + ". Expected a state and inputs of physical size."
        )

    # ---------------------------------------------------------------------- diagnostics
    def energy(self, q: np.ndarray, v: np.ndarray) -> float:
        """Kinetic + gravitational potential energy [J] (world frame, z up)."""
        q, v = self.model.as_state(q, v)
        model, data = self.model.model, self.model.data
        kinetic = pin.computeKineticEnergy(model, data, q, v)
        potential = pin.computePotentialEnergy(model, data, q)
        return float(kinetic + potential)

    def momentum_world(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Linear [kg·m/s] and angular [kg·m²/s] momentum about the world origin, world frame."""
        q, v = self.model.as_state(q, v)
        model, data = self.model.model, self.model.data
        pin.forwardKinematics(model, data, q, v)
        total = pin.Force.Zero()
        for j in range(1, model.njoints):
            total = total + data.oMi[j].act(model.inertias[j] * data.v[j])
        return np.concatenate([total.linear, total.angular])
