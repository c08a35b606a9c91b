"""The ground and the forces applied at points, one copy of each law.

* :func:`near_ground`: whether a step can reach the ground (the engine's compiled step and
  :meth:`quadmanip.contact.GroundContact.may_touch`);
* :func:`force_at_point_local`: a force given in the world frame, acting at a point given in
  a joint's frame, as a spatial force in that joint's LOCAL frame about its origin (what
  ABA's external forces are);
* :func:`external_wrench`: an :class:`~quadmanip.plant_inputs.ExternalForce` (force and
  torque in the world frame at a point) added to a joint's LOCAL wrench
  (``Plant._external_forces``);
* :func:`ground_contact`: the law of :class:`~quadmanip.scenario.Ground` (its docstring) at
  every contact point of :class:`quadmanip.contact.GroundContact`, and the ground's wrench on
  each joint in that joint's LOCAL frame.

A joint's world placement is handed over as Pinocchio's ``oMi[j].homogeneous`` (4×4: the
rotation R from the joint's frame to the world's in the first three rows and columns, the
joint origin's world position [m] in the fourth column), indexed ``h[i][k]`` so that the
plain-Python path may pass nested lists (faster to read than arrays there); a joint's LOCAL
twist as ``data.v[j].vector`` (linear [m/s], then angular [rad/s], joint frame).
"""

from __future__ import annotations

import math

from . import kernel

__all__ = ["near_ground", "force_at_point_local", "external_wrench", "ground_contact",
           "POINT_COLUMNS", "POINT_OUT_COLUMNS", "LAW_SIZE"]

POINT_COLUMNS = 5
"""Columns of :func:`ground_contact`'s ``points``: the sphere's centre in its joint's frame
(x, y, z) [m], its radius [m], the row of its joint in ``placements`` / ``twists`` (a float)."""
POINT_OUT_COLUMNS = 8
"""Columns of :func:`ground_contact`'s ``point_out``: penetration δ [m], normal speed dδ/dt
[m/s], the ground's force on the point (x, y, z) [N, world], the sphere's lowest point
(x, y, z) [m, world]."""
LAW_SIZE = 6
"""``law`` of :func:`ground_contact`: ground height [m, world z], stiffness k [N/m], damping
c [N·s/m], friction coefficient μ [-], friction velocity v_f [m/s], friction damping cap c_f
[N·s/m] (the fields of :class:`~quadmanip.scenario.Ground`)."""


@kernel
def near_ground(q, v, ground_ceiling_m, h):
    """True when a step of ``h`` [s] from ``(q, v)`` (free flyer) may reach the ground: the
    base height less the distance it travels at its speed is at most ``ground_ceiling_m``
    (the ground's height plus the vehicle's reach and a margin,
    :attr:`quadmanip.contact.GroundContact.ceiling_m`; -inf: no ground)."""
    speed = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]) ** 0.5
    return q[2] - speed * h <= ground_ceiling_m


@kernel
def force_at_point_local(placement, point_joint_m, force_world_N):
    """The spatial force, in the joint's LOCAL frame about its origin, of ``force_world_N``
    [N] (world frame) acting at ``point_joint_m`` [m] (the joint's frame), for the joint's
    world ``placement`` (module docstring): ``f = Rᵀ F`` [N] and ``τ = p × f`` [N·m], as the
    6-tuple ``(f, τ)``."""
    h0, h1, h2 = placement[0], placement[1], placement[2]
    fw0, fw1, fw2 = force_world_N[0], force_world_N[1], force_world_N[2]
    f0 = h0[0] * fw0 + h1[0] * fw1 + h2[0] * fw2
    f1 = h0[1] * fw0 + h1[1] * fw1 + h2[1] * fw2
    f2 = h0[2] * fw0 + h1[2] * fw1 + h2[2] * fw2
    p0, p1, p2 = point_joint_m[0], point_joint_m[1], point_joint_m[2]
    return (f0, f1, f2, p1 * f2 - p2 * f1, p2 * f0 - p0 * f2, p0 * f1 - p1 * f0)


@kernel
def external_wrench(placement, point_joint_m, force_world_N, torque_world_Nm, wrench_out):
    """Add to ``wrench_out`` (6: force [N], then moment [N·m] about the joint's origin, the
    joint's LOCAL frame) a force ``force_world_N`` [N] at ``point_joint_m`` [m] (the joint's
    frame, :func:`force_at_point_local`) and a pure torque ``torque_world_Nm`` [N·m] (world
    frame, ``Rᵀ τ``)."""
    w = force_at_point_local(placement, point_joint_m, force_world_N)
    h0, h1, h2 = placement[0], placement[1], placement[2]
    t0, t1, t2 = torque_world_Nm[0], torque_world_Nm[1], torque_world_Nm[2]
    wrench_out[0] += w[0]
    wrench_out[1] += w[1]
    wrench_out[2] += w[2]
    wrench_out[3] += w[3] + (h0[0] * t0 + h1[0] * t1 + h2[0] * t2)
    wrench_out[4] += w[4] + (h0[1] * t0 + h1[1] * t1 + h2[1] * t2)
    wrench_out[5] += w[5] + (h0[2] * t0 + h1[2] * t1 + h2[2] * t2)


@kernel
def ground_contact(placements, twists, points, law, full, point_out, wrench_out):
    """The ground's law (:class:`~quadmanip.scenario.Ground`) at every contact point.

    Args:
        placements: Per joint row g, its world placement (module docstring).
        twists: Per joint row g, its LOCAL twist (linear [m/s], angular [rad/s]).
        points: Per point, :data:`POINT_COLUMNS` values (a sphere on joint row g).
        law: The :data:`LAW_SIZE` parameters of the ground.
        full: True: every point's row of ``point_out``; False: the penetration of every
            point and the rest only for the points that touch (δ > 0), enough for forces
            and crashes.
        point_out: Per point, :data:`POINT_OUT_COLUMNS` values, written (the force is zero
            unless the point presses on the ground).
        wrench_out: Per joint row g, the sum of its points' forces as one wrench, force [N]
            then moment [N·m] about the joint's origin, in its LOCAL frame (ABA's external
            force), written.

    Each point is the lowest point of its sphere (centre ``c = R l + p``, radius r): depth
    ``δ = height - (c_z - r)``, normal speed ``dδ/dt = -v_z`` of that point (``v = R (v_j +
    ω_j × l) + (R ω_j) × (0, 0, -r)``); where δ > 0, ``F_n = k δ + c dδ/dt`` and, when
    ``F_n > 0``, the force ``(-γ v_x, -γ v_y, F_n)`` with the regularised friction
    ``γ = min(μ F_n / max(|v_t|, v_f), c_f)``, ``|v_t| = (v_x² + v_y²)^½``.

    Returns:
        ``(touching, pressing_rows)``: how many points have δ > 0, and the bit mask of the
        joint rows (bit g) with a point pressing on the ground (``F_n > 0``).
    """
    height, k, c = law[0], law[1], law[2]
    mu, v_f, c_f = law[3], law[4], law[5]
    for g in range(len(wrench_out)):
        row = wrench_out[g]
        for m in range(6):
            row[m] = 0.0
    touching = 0
    pressing_rows = 0
    for i in range(len(points)):
        pt = points[i]
        lx, ly, lz, r = pt[0], pt[1], pt[2], pt[3]
        g = int(pt[4])
        h = placements[g]
        h2 = h[2]
        r20, r21, r22 = h2[0], h2[1], h2[2]
        low_z = r20 * lx + r21 * ly + r22 * lz + h2[3] - r
        depth = height - low_z
        out = point_out[i]
        out[0] = depth
        if depth <= 0.0 and not full:
            continue
        h0, h1 = h[0], h[1]
        r00, r01, r02 = h0[0], h0[1], h0[2]
        r10, r11, r12 = h1[0], h1[1], h1[2]
        tw = twists[g]
        wx, wy, wz = tw[3], tw[4], tw[5]
        ux = tw[0] + (wy * lz - wz * ly)  # the centre's velocity, joint frame
        uy = tw[1] + (wz * lx - wx * lz)
        uz = tw[2] + (wx * ly - wy * lx)
        owx = r00 * wx + r01 * wy + r02 * wz  # ω in the world frame (x, y)
        owy = r10 * wx + r11 * wy + r12 * wz
        vx = r00 * ux + r01 * uy + r02 * uz - owy * r  # + ω × (0, 0, -r)
        vy = r10 * ux + r11 * uy + r12 * uz + owx * r
        vz = r20 * ux + r21 * uy + r22 * uz
        speed = -vz
        out[1] = speed
        out[5] = r00 * lx + r01 * ly + r02 * lz + h0[3]
        out[6] = r10 * lx + r11 * ly + r12 * lz + h1[3]
        out[7] = low_z
        fx, fy, fz = 0.0, 0.0, 0.0
        if depth > 0.0:
            touching += 1
            fn = k * depth + c * speed
            if fn > 0.0:
                slip = math.sqrt(vx * vx + vy * vy)
                coeff = min(mu * fn / max(slip, v_f), c_f)
                fx, fy, fz = -coeff * vx, -coeff * vy, fn
                # the lowest point in the joint's frame: l + Rᵀ (0, 0, -r)
                w = force_at_point_local(h, (lx - r * r20, ly - r * r21, lz - r * r22),
                                         (fx, fy, fz))
                row = wrench_out[g]
                for m in range(6):
                    row[m] += w[m]
                pressing_rows |= 1 << g
        out[2] = fx
        out[3] = fy
        out[4] = fz
    return touching, pressing_rows
