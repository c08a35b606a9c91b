"""N vehicles stepped at once: the exact coupled plant of :class:`quadmanip.plant.Plant`
over a batch.

States are ``(N, nq)`` and ``(N, nv)`` arrays (row i is vehicle i, Pinocchio's layout: base
position [m] and ``(x, y, z, w)`` quaternion, arm angles [rad]; base twist in the LOCAL base
frame [m/s, rad/s], arm rates [rad/s]). One step is the same RKMK4 scheme as ``Plant.step``
with the same held inputs (rotor thrust, drag and arm torques constant over the step; the
rotor gyroscopic torque and the external forces re-evaluated at each stage):

* the dynamics go through ``pin.abaInParallel`` on a ``pin.ModelPool``; a pool holds one
  model, so the vehicles are grouped by their true load mass (the only model parameter that
  differs between vehicles) and each group goes through the pool of its mass;
* an external force (world frame, at a point of a frame) is folded into the joint torques as
  ``J(q)ᵀ (f, τ)``, with ``J`` the Jacobian of the point (linear part in the world frame) and
  of its body (angular part), only for the vehicles that have one;
* the Lie-group part (``integrate``, ``dexp⁻¹``) is :mod:`quadmanip.batch.lie`.

Each row gives what ``Plant(model with that load).step`` gives for that vehicle, to round-off
(``tests/test_batch_plant.py``). Free-flyer root only.
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from ..errors import IntegrationError, ModelError, StateError
from ..model import QuadManipModel
from ..params import RotorParams
from ..plant import MAX_STEP_S, ExternalForce
from ..rotors import SPIN_SIGN, Mixer
from . import lie

__all__ = ["BatchInput", "BatchPlant", "rows_times_matrix_t"]

_UNIT_TOL = 1.9e-6  # the same tolerance on |quat| as Plant.check_arguments


def rows_times_matrix_t(rows: np.ndarray, matrix: np.ndarray) -> np.ndarray:
    """``rows @ matrix.T`` computed row by row in the same way whatever the number of rows
    (a BLAS product of one row sums in another order than of many, which would make a
    vehicle's last bits depend on how many others fly with it)."""
    return np.einsum("ij,kj->ik", rows, matrix)


@dataclass(frozen=True)
class BatchInput:
    """What acts on each vehicle during one step (held constant), rows = vehicles.

    Attributes:
        rotor_speed_rad_s: (N, 4) rotor speeds s_1..s_4 [rad/s] (numbering: :mod:`rotors`).
        arm_torque_Nm: (N, 3) arm joint torques [N·m]; ``None``: zeros.
        rotor_thrust_factor: (N, 4) fraction of nominal thrust and drag per rotor [-];
            ``None``: all 1 (healthy).
        external_forces: ``None`` or a sequence of N tuples of
            :class:`~quadmanip.plant.ExternalForce` (world frame), one tuple per vehicle.
    """

    rotor_speed_rad_s: np.ndarray
    arm_torque_Nm: np.ndarray | None = None
    rotor_thrust_factor: np.ndarray | None = None
    external_forces: Sequence[tuple[ExternalForce, ...]] | None = None


class BatchPlant:
    """Forward dynamics and the RKMK4 step of N aerial manipulators at once.

    Args:
        model: The vehicle (its Pinocchio model is copied; the load mass is per vehicle).
        rotors: Rotor parameters (default: those of ``model.params``).
        rotor_gyroscopic: Include the rotor gyroscopic torque of eq. (14).
        n_threads: Threads of ``pin.abaInParallel`` (default 1: a sweep runs one process per
            core; more threads never change the result).
        max_pools: How many per-load-mass model pools to keep (least recently used go).
    """

    def __init__(
        self,
        model: QuadManipModel,
        rotors: RotorParams | None = None,
        rotor_gyroscopic: bool = True,
        n_threads: int = 1,
        max_pools: int = 64,
    ) -> None:
        if not isinstance(model, QuadManipModel):
            raise ModelError(f"model must be a QuadManipModel; got {model!r}")
        if model.layout.root != "free_flyer":
            raise ModelError(f"BatchPlant needs a free-flyer root; got {model.layout.root!r}")
        if not (isinstance(n_threads, int) and n_threads >= 1):
            raise IntegrationError(f"n_threads must be an integer >= 1; got {n_threads!r}")
        self.model = model.copy()
        self.rotors = rotors or (model.params.rotors if model.params else RotorParams())
        self.mixer = Mixer(self.rotors)
        self.rotor_gyroscopic = bool(rotor_gyroscopic)
        self.n_threads = n_threads
        self.max_pools = int(max_pools)
        self._pools: OrderedDict[float, tuple[pin.ModelPool, QuadManipModel]] = OrderedDict()
        self._frames: dict[str, tuple[int, pin.SE3]] = {}
        lay = self.model.layout
        if (lay.base_position, lay.base_quat_xyzw) != (slice(0, 3), slice(3, 7)) or (
            lay.base_linear_velocity,
            lay.base_angular_velocity,
        ) != (slice(0, 3), slice(3, 6)):
            raise ModelError("BatchPlant needs the free-flyer root first in q and v")
        self.nq, self.nv = lay.nq, lay.nv

    # ------------------------------------------------------------------------- pools
    def _pool(self, mass_kg: float) -> tuple[pin.ModelPool, QuadManipModel]:
        """The model pool (and model) of vehicles carrying ``mass_kg`` [kg]."""
        entry = self._pools.get(mass_kg)
        if entry is None:
            vehicle = self.model.copy()
            vehicle.set_load_mass(mass_kg)
            entry = (pin.ModelPool(vehicle.model, self.n_threads), vehicle)
            self._pools[mass_kg] = entry
            while len(self._pools) > self.max_pools:
                self._pools.popitem(last=False)
        else:
            self._pools.move_to_end(mass_kg)
        return entry

    def _frame(self, name: str) -> tuple[int, pin.SE3]:
        if name not in self._frames:
            frame = self.model.model.frames[self.model.frame_id(name)]
            self._frames[name] = (frame.parentJoint, frame.placement)
        return self._frames[name]

    # ----------------------------------------------------------------------- checking
    def check_arguments(
        self, q: np.ndarray, v: np.ndarray, inp: BatchInput, load_mass_kg: np.ndarray
    ) -> tuple[np.ndarray, ...]:
        """Arrays ``(q, v, speed, arm, factor, load)`` as floats; raise :class:`StateError`
        naming the first bad vehicle unless every row is finite, right-sized, with a unit
        base quaternion and a load mass >= 0 [kg]."""
        if not isinstance(inp, BatchInput):
            raise StateError(f"inputs must be a BatchInput; got {inp!r}")
        try:
            q = np.asarray(q, dtype=float)
            v = np.asarray(v, dtype=float)
            speed = np.asarray(inp.rotor_speed_rad_s, dtype=float)
            n = q.shape[0] if q.ndim == 2 else -1
            arm = (
                np.zeros((max(n, 0), 3))
                if inp.arm_torque_Nm is None
                else np.asarray(inp.arm_torque_Nm, dtype=float)
            )
            factor = (
                None
                if inp.rotor_thrust_factor is None
                else np.asarray(inp.rotor_thrust_factor, dtype=float)
            )
            load = np.broadcast_to(np.asarray(load_mass_kg, dtype=float), (max(n, 0),))
        except (TypeError, ValueError) as exc:
            raise StateError(f"batch state and inputs must be numeric arrays: {exc}") from None
        shapes = {
            "q": (q, (n, self.nq)),
            "v": (v, (n, self.nv)),
            "rotor_speed_rad_s": (speed, (n, 4)),
            "arm_torque_Nm": (arm, (n, 3)),
        }
        if factor is not None:
            shapes["rotor_thrust_factor"] = (factor, (n, 4))
        for name, (arr, shape) in shapes.items():
            if n < 1 or arr.shape != shape:
                raise StateError(
                    f"{name} must have shape (N, {shape[1]}) with N >= 1 vehicles as q; "
                    f"got {arr.shape}"
                )
            bad = ~np.all(np.isfinite(arr), axis=1)
            if bad.any():
                i = int(np.flatnonzero(bad)[0])
                raise StateError(f"{name} of vehicle {i} is not finite: {arr[i].tolist()}")
        norm = np.einsum("ij,ij->i", q[:, 3:7], q[:, 3:7])
        bad = np.abs(norm - 1.0) > _UNIT_TOL
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise StateError(
                f"base quaternion of vehicle {i} is not unit (|q|² = {norm[i]!r}); "
                f"expected | |q|² - 1 | <= {_UNIT_TOL:g}"
            )
        bad = ~(np.isfinite(load) & (load >= 0.0))
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise StateError(
                f"load_mass_kg of vehicle {i} must be finite and >= 0 kg; got {load[i]!r}"
            )
        forces = inp.external_forces
        if forces is not None:
            if len(forces) != n:
                raise StateError(
                    f"external_forces must hold one tuple per vehicle ({n}); got {len(forces)}"
                )
            for i, item in enumerate(forces):
                if not all(isinstance(f, ExternalForce) for f in item):
                    raise StateError(
                        f"external_forces[{i}] must be a tuple of ExternalForce; got {item!r}"
                    )
        return q, v, speed, arm, factor, load

    # ------------------------------------------------------------------------ dynamics
    def _held(self, speed, arm, factor):
        """Held joint torques (N, nv) (thrust, drag, arm) and rotor momenta h (N,) [kg·m²/s]."""
        sq = speed * speed if factor is None else speed * speed * factor
        wrench = rows_times_matrix_t(sq, self.mixer.matrix)
        tau = np.zeros((speed.shape[0], self.nv))
        tau[:, 2] = wrench[:, 0]
        tau[:, 3:6] = wrench[:, 1:4]
        tau[:, self.model.layout.arm_v] = arm
        if self.rotor_gyroscopic:
            momentum = self.rotors.rotor_inertia_kgm2 * (speed @ SPIN_SIGN)
        else:
            momentum = None
        return tau, momentum

    def _external_torque(self, vehicle: QuadManipModel, q: np.ndarray, forces) -> np.ndarray:
        """``Σ J(q)ᵀ (f_local, τ_local)`` (nv,) of one vehicle's world-frame forces."""
        model, data = vehicle.model, vehicle.data
        pin.computeJointJacobians(model, data, q)
        out = np.zeros(self.nv)
        for ext in forces:
            joint, placement = self._frame(ext.frame)
            rot_t = data.oMi[joint].rotation.T
            point = placement.act(np.asarray(ext.point_local_m))
            f_local = rot_t @ np.asarray(ext.force_world_N)
            t_local = np.cross(point, f_local) + rot_t @ np.asarray(ext.torque_world_Nm)
            jac = pin.getJointJacobian(model, data, joint, pin.ReferenceFrame.LOCAL)
            out += jac.T @ np.concatenate([f_local, t_local])
        return out

    def _accel(self, q, v, tau_held, momentum, groups, forces) -> np.ndarray:
        """ABA of every vehicle: held torques + gyroscopic torque at this stage's rates +
        external forces at this stage's configuration."""
        tau = tau_held.copy()
        if momentum is not None:
            tau[:, 3] -= v[:, 4] * momentum
            tau[:, 4] += v[:, 3] * momentum
        for i, vehicle, items in forces:
            tau[i] += self._external_torque(vehicle, q[i], items)
        acc = np.empty_like(v)
        for pool, index in groups:
            if index is None:
                a = pin.abaInParallel(self.n_threads, pool, q.T, v.T, tau.T)
                acc[:] = a.T if a.ndim == 2 else a[None, :]
            else:
                a = pin.abaInParallel(self.n_threads, pool, q[index].T, v[index].T, tau[index].T)
                acc[index] = a.T if a.ndim == 2 else a[None, :]
        return acc

    def _groups(self, load: np.ndarray):
        masses, inverse = np.unique(load, return_inverse=True)
        if masses.size == 1:
            pool, vehicle = self._pool(float(masses[0]))
            return [(pool, None)], [vehicle]
        groups, vehicles = [], []
        for g, mass in enumerate(masses):
            pool, vehicle = self._pool(float(mass))
            groups.append((pool, np.flatnonzero(inverse == g)))
            vehicles.append(vehicle)
        return groups, [vehicles[g] for g in inverse]

    def acceleration(
        self, q: np.ndarray, v: np.ndarray, inp: BatchInput, load_mass_kg: np.ndarray
    ) -> np.ndarray:
        """``dv/dt`` (N, nv) [m/s², rad/s²] of each vehicle (base part: of the LOCAL twist)."""
        q, v, speed, arm, factor, load = self.check_arguments(q, v, inp, load_mass_kg)
        tau, momentum = self._held(speed, arm, factor)
        groups, forces = self._prepare(load, inp)
        return self._accel(q, v, tau, momentum, groups, forces)

    def _prepare(self, load, inp):
        groups, vehicles = self._groups(load)
        if len(vehicles) == 1:
            vehicles = vehicles * load.shape[0]
        forces = []
        if inp.external_forces is not None:
            forces = [(i, vehicles[i], f) for i, f in enumerate(inp.external_forces) if f]
        return groups, forces

    def step(
        self,
        q: np.ndarray,
        v: np.ndarray,
        inp: BatchInput,
        dt_s: float,
        load_mass_kg: np.ndarray | float,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Advance every vehicle by ``dt_s`` [s] (RKMK4); returns new ``(q, v)`` arrays.

        ``load_mass_kg`` is each vehicle's TRUE load mass [kg] ((N,) or one value for all).
        Raises :class:`IntegrationError` for a step outside ``(0, MAX_STEP_S]`` and
        :class:`StateError` naming the first malformed or non-finite vehicle.
        """
        if not (isinstance(dt_s, (int, float)) and 0.0 < dt_s <= MAX_STEP_S):
            raise IntegrationError(f"time step must be in (0, {MAX_STEP_S}] s; got {dt_s!r}")
        q, v, speed, arm, factor, load = self.check_arguments(q, v, inp, load_mass_kg)
        tau, momentum = self._held(speed, arm, factor)
        groups, forces = self._prepare(load, inp)
        return self._rkmk4(q, v, float(dt_s), tau, momentum, groups, forces)

    @staticmethod
    def _dexp_inv(theta: np.ndarray, xi: np.ndarray) -> np.ndarray:
        out = xi.copy()
        out[:, :6] = lie.dexp6_inv_apply(theta[:, :6], xi[:, :6])
        return out

    def _rkmk4(self, q, v, h, tau, momentum, groups, forces):
        acc = self._accel
        k1 = v
        a1 = acc(q, v, tau, momentum, groups, forces)
        th2 = 0.5 * h * k1
        v2 = v + 0.5 * h * a1
        k2 = self._dexp_inv(th2, v2)
        a2 = acc(lie.integrate(q, th2), v2, tau, momentum, groups, forces)
        th3 = 0.5 * h * k2
        v3 = v + 0.5 * h * a2
        k3 = self._dexp_inv(th3, v3)
        a3 = acc(lie.integrate(q, th3), v3, tau, momentum, groups, forces)
        th4 = h * k3
        v4 = v + h * a3
        k4 = self._dexp_inv(th4, v4)
        a4 = acc(lie.integrate(q, th4), v4, tau, momentum, groups, forces)
        theta = (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        q_next = lie.integrate(q, theta)
        v_next = v + (h / 6.0) * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
        return q_next, v_next
