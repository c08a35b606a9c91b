"""Ground contact: a compliant spring-damper with regularised Coulomb friction per point.

:func:`contact_points` lists where the vehicle can touch the ground (one place): the landing
gear's feet, the rotor hubs, the corners of the frame, and the arm (its yaw servo, elbow, end
effector and load), each a sphere of some radius on a frame of the URDF.
:class:`GroundContact` evaluates, from Pinocchio's joint placements and LOCAL twists, the
force each point feels from a :class:`~quadmanip.scenario.Ground` (its law is in that class's
docstring) and hands them to ABA as external forces in the joints' LOCAL frames; the
arithmetic is the kernel :func:`quadmanip.kernels.contact.ground_contact` (the one copy of the
law, behind :meth:`GroundContact.state`, :meth:`~GroundContact.forces` and
:meth:`~GroundContact.crash`).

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

from .kernels import ACTIVE
from .kernels.contact import (
    POINT_COLUMNS,
    POINT_OUT_COLUMNS,
    ground_contact,
    near_ground,
)
from .urdf import BASE_LINK, END_EFFECTOR_FRAME, FOOT_LINKS, LOAD_LINK, ROTOR_LINKS

__all__ = ["CONTACT_KINDS", "ContactPoint", "ContactState", "GroundContact", "contact_points"]

CONTACT_KINDS = ("gear", "rotor", "frame", "arm")
"""What a contact point belongs to: the landing gear and the arm may touch the ground (at
most at ``crash_speed_m_s``); a rotor hub or the frame touching it is a crash."""
SCREEN_MARGIN_M = 0.002
"""Margin [m] of :meth:`GroundContact.may_touch` beyond the distance the base can travel in
one step at its current speed (covers accelerations up to 4000 m/s² at 1 ms)."""
_PURE = ACTIVE == "pure"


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
        joint, centre = [], []  # per point: its joint, its centre in that joint's frame [m]
        root = model.layout.root_joint_id
        reach = 0.0
        for point in self.points:
            frame = pmodel.frames[model.frame_id(point.frame)]
            local = frame.placement.act(np.asarray(point.offset_m, dtype=float))
            joint.append(int(frame.parentJoint))
            centre.append(local)
            bound, j = float(np.linalg.norm(local)), int(frame.parentJoint)
            while j != root and j > 0:  # up the arm's chain to the base
                bound += float(np.linalg.norm(pmodel.jointPlacements[j].translation))
                j = int(pmodel.parents[j])
            reach = max(reach, bound + point.radius_m)
        self.reach_m = reach
        self._kind = [p.kind for p in self.points]
        # what the kernel reads (quadmanip.kernels.contact.ground_contact): the joints' rows,
        # the points (centre [m], radius [m], joint row) and the law, set up once
        self._joints = tuple(sorted(set(joint)))
        rows = len(self._joints)
        table = [[*centre[i], p.radius_m, float(self._joints.index(joint[i]))]
                 for i, p in enumerate(self.points)]
        law = [0.0, ground.stiffness_N_per_m, ground.damping_N_s_per_m,
               ground.friction_coefficient, ground.friction_velocity_m_s,
               ground.max_friction_damping_N_s_per_m]
        n = len(self.points)
        if _PURE:  # plain Python reads and writes lists faster than arrays
            self._points = [[float(x) for x in row] for row in table]
            self._law = [float(x) for x in law]
            self._point_out = [[0.0] * POINT_OUT_COLUMNS for _ in range(n)]
            self._wrench = [[0.0] * 6 for _ in range(rows)]
        else:
            self._points = np.array(table, dtype=float).reshape(n, POINT_COLUMNS)
            self._law = np.array(law, dtype=float)
            self._point_out = np.zeros((n, POINT_OUT_COLUMNS))
            self._wrench = np.zeros((rows, 6))
            self._placements = np.zeros((rows, 4, 4))
            self._twists = np.zeros((rows, 6))
        if ground.height_m is None:  # the lowest point of the level vehicle at the origin
            self._evaluate(pin.neutral(pmodel), np.zeros(pmodel.nv), True)
            self.height_m = min(float(row[7]) for row in self._point_out)
        else:
            self.height_m = float(ground.height_m)
        self._law[0] = self.height_m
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

    def _evaluate(self, q: np.ndarray, v: np.ndarray, full: bool) -> tuple[int, int]:
        """:func:`~quadmanip.kernels.contact.ground_contact` at ``(q, v)`` into
        ``self._point_out`` and ``self._wrench`` (``full``: every point's row; otherwise the
        rows of the points that touch); returns how many points touch and the bit mask of
        the joint rows with a point pressing."""
        pmodel, data = self.model.model, self._data
        pin.forwardKinematics(pmodel, data, q, v)
        o_m_i, twist = data.oMi, data.v  # world placements, LOCAL twists of the joints
        if _PURE:
            placements = [o_m_i[j].homogeneous.tolist() for j in self._joints]
            twists = [twist[j].vector.tolist() for j in self._joints]
        else:
            placements, twists = self._placements, self._twists
            for g, j in enumerate(self._joints):
                placements[g] = o_m_i[j].homogeneous
                twists[g] = twist[j].vector
        return ground_contact(placements, twists, self._points, self._law, full,
                              self._point_out, self._wrench)

    def state(self, q: np.ndarray, v: np.ndarray) -> ContactState:
        """Every point's penetration, normal speed and ground force at ``(q, v)``."""
        self._evaluate(q, v, True)
        out = np.asarray(self._point_out, dtype=float)  # copied below: the buffer is reused
        return ContactState(out[:, 0].copy(), out[:, 1].copy(), out[:, 2:5].copy(),
                            out[:, 5:8].copy())

    def forces(self, q: np.ndarray, v: np.ndarray, base=None):
        """The ground's forces at ``(q, v)`` as ABA's external forces (LOCAL joint frames),
        added to ``base`` (a ``pin.StdVec_Force``, changed in place) if given; ``None`` when
        no point presses on the ground and ``base`` is ``None``."""
        _, pressing = self._evaluate(q, v, False)
        if pressing == 0:
            return base
        wrench = self._wrench
        if base is None:
            fext = self._fext
            for g, j in enumerate(self._joints):
                fext[j] = _force(wrench[g]) if pressing >> g & 1 else pin.Force.Zero()
            return fext
        for g, j in enumerate(self._joints):
            if pressing >> g & 1:
                base[j] = base[j] + _force(wrench[g])
        return base

    def crash(self, q: np.ndarray, v: np.ndarray) -> str | None:
        """Why ``(q, v)`` is a crash, or ``None``: a rotor hub or a frame corner touches the
        ground, or a point touches it faster than ``crash_speed_m_s``."""
        touching, _ = self._evaluate(q, v, False)
        if touching == 0:
            return None
        limit, out = self.ground.crash_speed_m_s, self._point_out
        rows = ([i for i, row in enumerate(out) if row[0] > 0.0] if _PURE
                else np.flatnonzero(out[:, 0] > 0.0))
        for i in rows:
            point, speed = self.points[i], float(out[i][1])
            if self._kind[i] in ("rotor", "frame"):
                return (f"crash: {point.name} touched the ground at {max(speed, 0.0):.3g} m/s "
                        "(a rotor or the frame must never touch it)")
            if speed > limit:
                return (f"crash: {point.name} hit the ground at {speed:.3g} m/s > "
                        f"crash_speed_m_s = {limit:g}")
        return None


def _force(wrench) -> pin.Force:
    """A ``pin.Force`` of a 6-vector (force [N], moment [N·m]; an array row or a list)."""
    return pin.Force(wrench if wrench.__class__ is np.ndarray else np.array(wrench))
