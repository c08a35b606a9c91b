"""Generate the aerial manipulator's URDF from :class:`~quadmanip.params.VehicleParams`.

:func:`build_urdf` is the only writer of the URDF: the file shipped in ``urdf/`` is produced
by it (``python -m quadmanip.urdf``), and a test fails if the two drift apart. Users make
variants by passing other parameters::

    from dataclasses import replace
    from quadmanip import VehicleParams, write_urdf
    params = VehicleParams()
    longer = replace(params, arm=replace(params.arm, link2_length_m=0.10, link2_com_m=0.05))
    write_urdf("long_arm.urdf", longer)

Names (used by :mod:`quadmanip.model`): root link ``base_link``; revolute joints
``arm_yaw`` (about z at the pivot), ``arm_shoulder`` and ``arm_elbow`` (axis -y of their
parent, so a positive angle swings the arm towards +x_b at zero yaw); fixed joints to the
massless ``end_effector`` frame at the tip of link 3 and to the ``load`` link centred there;
fixed joints to the massless ``foot_1..4`` links (the landing gear's feet: a leg from the rotor
plane down to a spherical foot, :class:`~quadmanip.params.LandingGearParams`) and
``rotor_1..4`` links (the rotor hubs, :mod:`quadmanip.rotors`). Massless links add frames,
not inertia: the dynamics are those of the body, arm and load.
"""

from __future__ import annotations

import os
import xml.dom.minidom
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from .params import VehicleParams

if TYPE_CHECKING:  # yourdfpy (and trimesh, scipy) load only when a URDF is generated
    import yourdfpy

__all__ = [
    "BASE_LINK",
    "ARM_JOINTS",
    "END_EFFECTOR_FRAME",
    "LOAD_LINK",
    "ARM_TIP_LINK",
    "FOOT_LINKS",
    "ROTOR_LINKS",
    "HECTOR_MESH_URI",
    "HECTOR_MESH_SCALE",
    "build_urdf",
    "urdf_string",
    "write_urdf",
    "default_urdf_path",
    "package_dirs",
]

BASE_LINK = "base_link"
ARM_JOINTS = ("arm_yaw", "arm_shoulder", "arm_elbow")
ARM_TIP_LINK = "arm_link3"
END_EFFECTOR_FRAME = "end_effector"
LOAD_LINK = "load"
FOOT_LINKS = ("foot_1", "foot_2", "foot_3", "foot_4")
"""The landing gear's feet (frames at the centre of each spherical foot)."""
ROTOR_LINKS = ("rotor_1", "rotor_2", "rotor_3", "rotor_4")
"""The rotor hubs (frames at each rotor's centre in the rotor plane)."""
HECTOR_MESH_URI = (
    "package://example-robot-data/robots/hector_description/meshes/quadrotor/quadrotor_base.dae"
)
HECTOR_MESH_SCALE = 0.5
"""The hector mesh has its rotor hubs about 0.28 m from the centre; scaled to d = 0.141 m."""

_REPO_URDF = Path(__file__).resolve().parent.parent / "urdf" / "quadmanip.urdf"


def _origin(xyz=(0.0, 0.0, 0.0)) -> np.ndarray:
    t = np.eye(4)
    t[:3, 3] = xyz
    return t


def _rod_inertia(mass: float, length: float, radius: float) -> np.ndarray:
    """Solid cylinder along z about its centre [kg·m²]."""
    transverse = mass * (3.0 * radius**2 + length**2) / 12.0
    return np.diag([transverse, transverse, 0.5 * mass * radius**2])


def _sphere_inertia(mass: float, radius: float) -> np.ndarray:
    return np.eye(3) * 0.4 * mass * radius**2


def _material(name: str, rgba) -> yourdfpy.Material:
    import yourdfpy

    return yourdfpy.Material(name=name, color=yourdfpy.Color(rgba=np.array(rgba, dtype=float)))


def build_urdf(params: VehicleParams | None = None) -> yourdfpy.URDF:
    """The URDF of the vehicle described by ``params`` (defaults: the paper's set).

    The base link's inertial is the body alone (mass at O, principal axes along the base
    frame); each arm link is a thin rod; the load is a sphere of ``params.load.mass_kg``.
    """
    import yourdfpy

    p = params or VehicleParams()
    arm, body, rotors = p.arm, p.body, p.rotors
    r = arm.link_radius_m
    grey, orange, blue = (
        _material("grey", (0.55, 0.55, 0.6, 1.0)),
        _material("orange", (0.95, 0.5, 0.1, 1.0)),
        _material("blue", (0.15, 0.35, 0.85, 1.0)),
    )
    base_collision = yourdfpy.Geometry(
        box=yourdfpy.Box(
            size=np.array([2.2 * rotors.arm_length_m, 2.2 * rotors.arm_length_m, 0.05])
        )
    )
    base = yourdfpy.Link(
        name=BASE_LINK,
        inertial=yourdfpy.Inertial(
            origin=_origin(), mass=body.mass_kg, inertia=np.diag(body.inertia_kgm2)
        ),
        visuals=[
            yourdfpy.Visual(
                name="hector_body",
                origin=_origin(),
                geometry=yourdfpy.Geometry(
                    mesh=yourdfpy.Mesh(filename=HECTOR_MESH_URI, scale=HECTOR_MESH_SCALE)
                ),
            )
        ],
        collisions=[yourdfpy.Collision(name="base_box", origin=_origin(), geometry=base_collision)],
    )

    def rod_link(name, mass, length, com, material):
        shape = yourdfpy.Geometry(cylinder=yourdfpy.Cylinder(radius=r, length=length))
        mid = _origin((0.0, 0.0, -0.5 * length))
        return yourdfpy.Link(
            name=name,
            inertial=yourdfpy.Inertial(
                origin=_origin((0.0, 0.0, -com)), mass=mass, inertia=_rod_inertia(mass, length, r)
            ),
            visuals=[
                yourdfpy.Visual(name=f"{name}_rod", origin=mid, geometry=shape, material=material)
            ],
            collisions=[yourdfpy.Collision(name=f"{name}_rod", origin=mid, geometry=shape)],
        )

    servo_radius = 0.015
    servo_shape = yourdfpy.Geometry(sphere=yourdfpy.Sphere(radius=servo_radius))
    link1 = yourdfpy.Link(
        name="arm_link1",
        inertial=yourdfpy.Inertial(
            origin=_origin(),
            mass=arm.yaw_servo_mass_kg,
            inertia=_sphere_inertia(arm.yaw_servo_mass_kg, servo_radius),
        ),
        visuals=[
            yourdfpy.Visual(name="yaw_servo", origin=_origin(), geometry=servo_shape, material=grey)
        ],
        collisions=[yourdfpy.Collision(name="yaw_servo", origin=_origin(), geometry=servo_shape)],
    )
    link2 = rod_link("arm_link2", arm.link2_mass_kg, arm.link2_length_m, arm.link2_com_m, orange)
    link3 = rod_link(ARM_TIP_LINK, arm.link3_mass_kg, arm.link3_length_m, arm.link3_com_m, orange)
    end_effector = yourdfpy.Link(name=END_EFFECTOR_FRAME)
    load_shape = yourdfpy.Geometry(sphere=yourdfpy.Sphere(radius=p.load.radius_m))
    load = yourdfpy.Link(
        name=LOAD_LINK,
        inertial=yourdfpy.Inertial(
            origin=_origin(),
            mass=p.load.mass_kg,
            inertia=_sphere_inertia(p.load.mass_kg, p.load.radius_m),
        ),
        visuals=[
            yourdfpy.Visual(
                name="load_sphere", origin=_origin(), geometry=load_shape, material=blue
            )
        ],
        collisions=[yourdfpy.Collision(name="load_sphere", origin=_origin(), geometry=load_shape)],
    )

    gear = p.landing_gear
    feet, rotor_hubs, fixed = [], [], []
    black = _material("black", (0.15, 0.15, 0.15, 1.0))
    foot_shape = yourdfpy.Geometry(sphere=yourdfpy.Sphere(radius=gear.foot_radius_m))
    leg_shape = yourdfpy.Geometry(
        cylinder=yourdfpy.Cylinder(radius=0.004, length=gear.height_m)
    )
    leg_origin = _origin((0.0, 0.0, 0.5 * gear.height_m))  # from the foot up to z_b = 0
    for name, xyz in zip(FOOT_LINKS, gear.foot_positions_m(), strict=True):
        feet.append(yourdfpy.Link(
            name=name,
            visuals=[
                yourdfpy.Visual(name=f"{name}_leg", origin=leg_origin, geometry=leg_shape,
                                material=black),
                yourdfpy.Visual(name=f"{name}_foot", origin=_origin(), geometry=foot_shape,
                                material=black),
            ],
            collisions=[yourdfpy.Collision(name=f"{name}_foot", origin=_origin(),
                                           geometry=foot_shape)],
        ))
        fixed.append(yourdfpy.Joint(name=f"{name}_joint", type="fixed", parent=BASE_LINK,
                                    child=name, origin=_origin(xyz)))
    from .rotors import ROTOR_POSITIONS_UNIT

    for name, unit in zip(ROTOR_LINKS, ROTOR_POSITIONS_UNIT, strict=True):
        rotor_hubs.append(yourdfpy.Link(name=name))
        fixed.append(yourdfpy.Joint(name=f"{name}_joint", type="fixed", parent=BASE_LINK,
                                    child=name, origin=_origin(rotors.arm_length_m * unit)))

    def revolute(name, parent, child, xyz, axis, i):
        lower, upper = arm.joint_limits_rad[i]
        return yourdfpy.Joint(
            name=name,
            type="revolute",
            parent=parent,
            child=child,
            origin=_origin(xyz),
            axis=np.array(axis, dtype=float),
            limit=yourdfpy.Limit(
                effort=arm.joint_effort_limit_Nm[i],
                velocity=arm.joint_velocity_limit_rad_s[i],
                lower=lower,
                upper=upper,
            ),
        )

    joints = [
        revolute(ARM_JOINTS[0], BASE_LINK, "arm_link1", arm.pivot_offset_m, (0, 0, 1), 0),
        revolute(ARM_JOINTS[1], "arm_link1", "arm_link2", (0, 0, 0), (0, -1, 0), 1),
        revolute(
            ARM_JOINTS[2], "arm_link2", ARM_TIP_LINK, (0, 0, -arm.link2_length_m), (0, -1, 0), 2
        ),
        yourdfpy.Joint(
            name="end_effector_joint",
            type="fixed",
            parent=ARM_TIP_LINK,
            child=END_EFFECTOR_FRAME,
            origin=_origin((0, 0, -arm.link3_length_m)),
        ),
        yourdfpy.Joint(
            name="load_joint",
            type="fixed",
            parent=END_EFFECTOR_FRAME,
            child=LOAD_LINK,
            origin=_origin(),
        ),
        *fixed,
    ]
    robot = yourdfpy.Robot(
        name=p.name,
        links=[base, link1, link2, link3, end_effector, load, *feet, *rotor_hubs],
        joints=joints,
        materials=[grey, orange, blue, black],
    )
    return yourdfpy.URDF(
        robot=robot,
        build_scene_graph=False,
        load_meshes=False,
        filename_handler=yourdfpy.filename_handler_null,
    )


def urdf_string(params: VehicleParams | None = None) -> str:
    """The URDF XML text for ``params``."""
    text = build_urdf(params).write_xml_string()
    text = text.decode() if isinstance(text, bytes) else text
    pretty = xml.dom.minidom.parseString(text).toprettyxml(indent="  ")
    return "\n".join(line for line in pretty.splitlines() if line.strip()) + "\n"


def write_urdf(path: str | os.PathLike, params: VehicleParams | None = None) -> Path:
    """Write the URDF for ``params`` to ``path`` atomically
    (:func:`quadmanip._files.atomic_write`)."""
    from ._files import atomic_write_text

    return atomic_write_text(path, urdf_string(params))


def shipped_urdf_text() -> str | None:
    """The text of the shipped ``urdf/quadmanip.urdf`` (the default vehicle), or ``None``
    when the package is installed without it."""
    try:
        return _REPO_URDF.read_text(encoding="utf-8")
    except OSError:
        return None


def default_urdf_path() -> Path:
    """The shipped URDF (``urdf/quadmanip.urdf``) or, for a non-editable install, a copy
    generated once into the user's cache directory."""
    if _REPO_URDF.exists():
        return _REPO_URDF
    cache = Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "quadmanip"
    cache.mkdir(parents=True, exist_ok=True)
    target = cache / "quadmanip.urdf"
    if not target.exists() or target.read_text() != urdf_string():
        write_urdf(target)
    return target


def package_dirs() -> list[str]:
    """Folders where ``package://example-robot-data/...`` mesh URIs resolve."""
    dirs = []
    try:
        import cmeel

        dirs.append(str(Path(cmeel.__file__).resolve().parent.parent / "cmeel.prefix" / "share"))
    except ImportError:
        pass
    import sysconfig

    dirs.append(str(Path(sysconfig.get_paths()["purelib"]) / "cmeel.prefix" / "share"))
    return [d for d in dict.fromkeys(dirs) if Path(d).is_dir()]


if __name__ == "__main__":
    print(write_urdf(_REPO_URDF))
