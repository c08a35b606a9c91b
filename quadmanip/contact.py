"""Ground contact: a compliant spring-damper with regularised Coulomb friction per point.

:func:`contact_points` lists where the vehicle can touch the ground (one place): the landing
gear's feet, the rotor hubs, the corners of the frame, and the arm (its yaw servo, elbow, end
effector and load), each a sphere of some radius on a frame of the URDF.
:class:`GroundContact` evaluates, from Pinocchio's frame placements and velocities, the force
each point feels from a :class:`~quadmanip.scenario.Ground` (its law is in that class's
docstring) and hands them to ABA as external forces in the joints' LOCAL frames.

Two things make it cheap where nothing touches: :meth:`GroundContact.may_touch` bounds the
lowest point of the vehicle by the base height minus :attr:`GroundContact.reach_m` (the
farthest any point can be from O, whatever the attitude and arm angles), so a step that
cannot reach the ground does not evaluate it; and a stage where no point sinks hands ABA no
forces at all, so such steps are bit for bit those of the plant without a ground.

:meth:`GroundContact.crash` is the stop rule's part: a rotor hub or a frame corner touching
the ground, or any point touching it faster than ``crash_speed_m_s``, is a crash.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from .kernels.contact import near_ground
from .urdf import BASE_LINK, END_EFFECTOR_FRAME, FOOT_LINKS, LOAD_LINK, ROTOR_LINKS

__all__ = ["CONTACT_KINDS", "ContactPoint", "ContactState", "GroundContact", "contact_points"]

CONTACT_KINDS = ("gear", "rotor", "frame", "arm")
"""What a contact point belongs to: the landing gear and the arm may touch the ground (at
most at ``crash_speed_m_s``); a rotor hub or the frame touching it is a crash."""
SCREEN_MARGIN_M = 0.002
"""Margin [m] of :meth:`GroundContact.may_touch` beyond the distance the base can travel in
one step at its current speed (covers accelerations up to 4000 m/s² at 1 ms)."""


@dataclass(frozen=True)
class ContactPoint:
    """A sphere that can touch the ground.

    Attributes:
        name: Its name in messages (``foot_1``, ``rotor_2``, ``frame_corner_3``, ``load``).
        frame: The URDF frame it is attached to.
        offset_m: Its centre in that frame [m].
        radius_m: Its radius [m] (0: a point).
        kind: One of :data:`CONTACT_KINDS`.
    """

    name: str
    frame: str
    offset_m: tuple[float, float, float]
    radius_m: float
    kind: str


def contact_points(params) -> tuple[ContactPoint, ...]:
    """The contact points of the vehicle of ``params`` (a
    :class:`~quadmanip.params.VehicleParams`)."""
    gear, arm, rotors = params.landing_gear, params.arm, params.rotors
    points = [ContactPoint(name, name, (0.0, 0.0, 0.0), gear.foot_radius_m, "gear")
              for name in FOOT_LINKS]
    points += [ContactPoint(name, name, (0.0, 0.0, 0.0), 0.0, "rotor") for name in ROTOR_LINKS]
    half = 1.1 * rotors.arm_length_m  # the frame's collision box (urdf.build_urdf)
    corners = [(sx * half, sy * half, sz * 0.025)
               for sz in (-1.0, 1.0) for sx, sy in ((1, 1), (-1, 1), (-1, -1), (1, -1))]
    points += [ContactPoint(f"frame_corner_{i + 1}", BASE_LINK, c, 0.0, "frame")
               for i, c in enumerate(corners)]
    r = arm.link_radius_m
    points += [
        ContactPoint("arm_yaw_servo", "arm_link1", (0.0, 0.0, 0.0), 0.015, "arm"),
        ContactPoint("arm_elbow", "arm_link3", (0.0, 0.0, 0.0), r, "arm"),
        ContactPoint("end_effector", END_EFFECTOR_FRAME, (0.0, 0.0, 0.0), r, "arm"),
        ContactPoint("load", LOAD_LINK, (0.0, 0.0, 0.0), params.load.radius_m, "arm"),
    ]
    return tuple(points)


@dataclass
class ContactState:
    """What the ground does at one state, per contact point (arrays in the order of
    :attr:`GroundContact.points`).

    Attributes:
        penetration_m: Depth δ of each sphere's lowest point below the ground [m] (< 0:
            above it).
        normal_speed_m_s: Its speed towards the ground, ``dδ/dt`` [m/s].
        force_world_N: The force of the ground on it, world frame [N], shape (n, 3).
        contact_world_m: The point where it acts (the sphere's lowest point), world [m].
    """

    penetration_m: np.ndarray
    normal_speed_m_s: np.ndarray
    force_world_N: np.ndarray
    contact_world_m: np.ndarray

    @property
    def total_force_world_N(self) -> np.ndarray:
        """Sum of the ground's forces [N], world frame."""
        return self.force_world_N.sum(axis=0)


class GroundContact:
    """The contact of one vehicle model with one ground.

    Args:
        model: The plant's :class:`~quadmanip.model.QuadManipModel` (free flyer).
        ground: A :class:`~quadmanip.scenario.Ground` (enabled).

    Attributes:
        points: The :func:`contact_points`.
        height_m: World z of the ground [m] (the take-off height when the ground leaves it
            unset: the lowest point of the level vehicle with its base at the origin and
            the arm at zero angles).
        reach_m: Largest distance from O any contact point's surface can have, whatever the
            arm angles [m] (a bound by the triangle inequality along each point's chain).
    """

    def __init__(self, model, ground) -> None:
        self.model = model
        self.ground = ground
        pmodel = model.model
        self._data = pmodel.createData()
        self.points = contact_points(model.params)
        self._joint, self._local = [], []
        root = model.layout.root_joint_id
        reach = 0.0
        for point in self.points:
            frame = pmodel.frames[model.frame_id(point.frame)]
            local = frame.placement.act(np.asarray(point.offset_m, dtype=float))
            self._joint.append(int(frame.parentJoint))
            self._local.append(local)
            bound, j = float(np.linalg.norm(local)), int(frame.parentJoint)
            while j != root and j > 0:  # up the arm's chain to the base
                bound += float(np.linalg.norm(pmodel.jointPlacements[j].translation))
                j = int(pmodel.parents[j])
            reach = max(reach, bound + point.radius_m)
        self.reach_m = reach
        self._radius = np.array([p.radius_m for p in self.points])
        self._groups = []  # (joint, point indices, their centres in the joint's frame (3, n))
        for j in sorted(set(self._joint)):
            idx = np.array([i for i, jj in enumerate(self._joint) if jj == j])
            self._groups.append((j, idx, np.array([self._local[i] for i in idx]).T.copy()))
        self._kind = [p.kind for p in self.points]
        if ground.height_m is None:
            q0 = pin.neutral(pmodel)
            pin.forwardKinematics(pmodel, self._data, q0)
            self.height_m = min(
                float(self._data.oMi[j].act(loc)[2]) - r
                for j, loc, r in zip(self._joint, self._local, self._radius, strict=True)
            )
        else:
            self.height_m = float(ground.height_m)
        self.ceiling_m = self.height_m + self.reach_m + SCREEN_MARGIN_M
        """Base height [m] above which (less one step's travel) nothing can touch."""
        self._fext = pin.StdVec_Force()
        for _ in range(pmodel.njoints):
            self._fext.append(pin.Force.Zero())

    def may_touch(self, q: np.ndarray, v: np.ndarray, dt_s: float) -> bool:
        """False when no point can reach the ground during a step of ``dt_s`` [s] from
        ``(q, v)`` (free flyer: base height minus :attr:`reach_m`, less the distance the base
        travels at its speed, stays above the ground by :data:`SCREEN_MARGIN_M`)."""
        return bool(near_ground(q, v, self.ceiling_m, dt_s))

    def state(self, q: np.ndarray, v: np.ndarray) -> ContactState:
        """Every point's penetration, normal speed and ground force at ``(q, v)``."""
        pmodel, data, g = self.model.model, self._data, self.ground
        pin.forwardKinematics(pmodel, data, q, v)
        n = len(self.points)
        centre, vel = np.empty((3, n)), np.empty((3, n))
        for j, idx, local in self._groups:  # the points of one joint at once
            o_m_i = data.oMi[j]
            rot = o_m_i.rotation
            twist = data.v[j]  # LOCAL spatial velocity of the joint
            wx, wy, wz = twist.angular
            skew = np.array(((0.0, -wz, wy), (wz, 0.0, -wx), (-wy, wx, 0.0)))
            centre[:, idx] = rot @ local + o_m_i.translation[:, None]
            vel_local = twist.linear[:, None] + skew @ local
            omega = rot @ twist.angular
            # the velocity of the sphere's lowest point: + ω × (0, 0, -r)
            r = self._radius[idx]
            vel[:, idx] = rot @ vel_local + np.array((-omega[1] * r, omega[0] * r, 0.0 * r))
        low = centre.copy()
        low[2] -= self._radius
        depth = self.height_m - low[2]
        speed = -vel[2]
        force = np.zeros((n, 3))
        touching = np.flatnonzero(depth > 0.0)
        if touching.size:
            fn = g.stiffness_N_per_m * depth[touching] + g.damping_N_s_per_m * speed[touching]
            pressing = fn > 0.0
            i, fn = touching[pressing], fn[pressing]
            slip = np.hypot(vel[0, i], vel[1, i])
            coeff = np.minimum(g.friction_coefficient * fn
                               / np.maximum(slip, g.friction_velocity_m_s),
                               g.max_friction_damping_N_s_per_m)
            force[i, 0] = -coeff * vel[0, i]
            force[i, 1] = -coeff * vel[1, i]
            force[i, 2] = fn
        return ContactState(depth, speed, force, low.T.copy())

    def forces(self, q: np.ndarray, v: np.ndarray, base=None):
        """The ground's forces at ``(q, v)`` as ABA's external forces (LOCAL joint frames),
        added to ``base`` (a ``pin.StdVec_Force``, changed in place) if given; ``None`` when
        no point presses on the ground and ``base`` is ``None``."""
        st = self.state(q, v)
        f = st.force_world_N
        pressing = np.flatnonzero(f[:, 2] > 0.0)
        if pressing.size == 0:
            return base
        fext = base
        if fext is None:
            fext = self._fext
            for j in range(len(fext)):
                fext[j] = pin.Force.Zero()
        torque = np.cross(st.contact_world_m[pressing], f[pressing])  # about the world origin
        data = self._data
        for j in {self._joint[i] for i in pressing}:
            mine = [k for k, i in enumerate(pressing) if self._joint[i] == j]
            wrench_world = pin.Force(f[pressing[mine]].sum(axis=0), torque[mine].sum(axis=0))
            fext[j] = fext[j] + data.oMi[j].actInv(wrench_world)
        return fext

    def crash(self, q: np.ndarray, v: np.ndarray) -> str | None:
        """Why ``(q, v)`` is a crash, or ``None``: a rotor hub or a frame corner touches the
        ground, or a point touches it faster than ``crash_speed_m_s``."""
        st = self.state(q, v)
        limit = self.ground.crash_speed_m_s
        for i in np.flatnonzero(st.penetration_m > 0.0):
            point, speed = self.points[i], float(st.normal_speed_m_s[i])
            if self._kind[i] in ("rotor", "frame"):
                return (f"crash: {point.name} touched the ground at {max(speed, 0.0):.3g} m/s "
                        "(a rotor or the frame must never touch it)")
            if speed > limit:
                return (f"crash: {point.name} hit the ground at {speed:.3g} m/s > "
                        f"crash_speed_m_s = {limit:g}")
        return None
