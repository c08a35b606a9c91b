"""The Pinocchio model of the aerial manipulator and the quantities controllers consume.

:class:`QuadManipModel` loads the URDF with a free-flyer root (or a spherical root at O for a
gimbal-bench "pivot" plant) and gives:

* :class:`StateLayout`: every named slice of ``q``, ``v`` and ``tau`` from Pinocchio's joint
  metadata (never literal indices elsewhere);
* the arm + load first moment ``S`` about O and the CoM offset ``ζc = S / m_a`` in the base
  frame, computed by Pinocchio (not from eq. 11, which omits the elbow offset);
* ``Γarm`` in both forms (README, difference 3);
* a run-time change of the load mass (each model instance owns its own Pinocchio model, so a
  controller's copy holds its estimate while the plant's copy holds the truth).

Configuration ``q`` (free flyer): base position in the world frame [m], base orientation as
Pinocchio's ``(x, y, z, w)`` quaternion, arm angles [rad]. Velocity ``v``: base linear and
angular velocity in the LOCAL base frame [m/s, rad/s], arm joint rates [rad/s].

Its length: the model, its state layout and every Pinocchio quantity the controllers and
plots read from it (S, ζc, Γarm, inertias), so that each has one definition.
"""

from __future__ import annotations

import copy
import functools
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any
from xml.etree import ElementTree

import numpy as np
import pinocchio as pin

from . import _validate as val
from . import quaternion as quat
from . import urdf as urdf_mod
from .errors import ModelError, ParameterError, StateError
from .params import GRAVITY, VehicleParams

__all__ = ["StateLayout", "QuadManipModel", "ROOT_TYPES", "GAMMA_ARM_FORMS", "MAX_LOAD_MASS_KG"]

ROOT_TYPES = ("free_flyer", "pivot")
"""``free_flyer``: a flying vehicle; ``pivot``: the base turns on a spherical joint at O."""
GAMMA_ARM_FORMS = ("free_flight", "pivot")
"""``free_flight``: ``Γarm = -(u/mT) S × e3``; ``pivot``: ``Γarm = -g S × (Rᵀ e3)``."""

MAX_LOAD_MASS_KG = 1000.0
"""Largest load mass :meth:`QuadManipModel.set_load_mass` accepts [kg] (a bound against
overflow, far above anything a small aerial manipulator lifts)."""
_QUAT_NORM_SQ_TOL = 1.9e-6
"""Tolerance on ``|q_quat|² - 1`` of the fast state check (about ``|q| - 1`` <= 1e-6)."""

_F64 = np.dtype(np.float64)


_INERTIA_KEYS = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")


def _urdf_numbers(link: str, what: str, text: str | None, size: int) -> np.ndarray:
    """``size`` finite numbers from a URDF attribute, or :class:`ModelError` naming the link."""
    try:
        values = np.array([float(x) for x in (text or "").split()])
    except ValueError:
        values = np.array([])
    if values.shape != (size,) or not np.all(np.isfinite(values)):
        raise ModelError(
            f"link {link}: <inertial> {what} = {text!r} is not accepted; expected {size} "
            "finite number(s)"
        )
    return values


def _parse_inertial(link_el: ElementTree.Element, owner: str = "") -> pin.Inertia | None:
    """Inertia of one URDF ``<link>`` about its own frame, ``None`` if it has no
    ``<inertial>``; raises :class:`ModelError` naming the link and what is missing or wrong
    (a ``<mass value>`` >= 0 kg, an ``<inertia>`` with the six finite moments [kg·m²] forming
    a positive semi-definite matrix, an ``<origin>`` of 3 + 3 finite numbers)."""
    name = link_el.get("name")
    inertial = link_el.find("inertial")
    if inertial is None:
        return None
    name_shown = f"{name!r}{owner}"
    mass_el = inertial.find("mass")
    if mass_el is None or mass_el.get("value") is None:
        raise ModelError(
            f"link {name_shown}: <inertial> has no <mass value=...>; expected a mass >= 0 kg"
        )
    mass = float(_urdf_numbers(name_shown, "mass value", mass_el.get("value"), 1)[0])
    if mass < 0.0:
        raise ModelError(
            f"link {name_shown}: <inertial> mass {mass!r} kg is not accepted; "
            "expected a mass >= 0 kg"
        )
    el = inertial.find("inertia")
    if el is None:
        raise ModelError(
            f"link {name_shown}: <inertial> has no <inertia>; expected <inertia ixx=.. ixy=.. "
            "ixz=.. iyy=.. iyz=.. izz=..> [kg·m²]"
        )
    missing = [k for k in _INERTIA_KEYS if el.get(k) is None]
    if missing:
        raise ModelError(
            f"link {name_shown}: <inertia> lacks {missing}; expected all of {list(_INERTIA_KEYS)} "
            "[kg·m²]"
        )
    i = {
        k: float(_urdf_numbers(name_shown, f"inertia {k}", el.get(k), 1)[0]) for k in _INERTIA_KEYS
    }
    rot_inertia = np.array(
        [
            [i["ixx"], i["ixy"], i["ixz"]],
            [i["ixy"], i["iyy"], i["iyz"]],
            [i["ixz"], i["iyz"], i["izz"]],
        ]
    )
    eig = np.linalg.eigvalsh(rot_inertia)
    if eig[0] < -1e-12 * max(1.0, float(np.max(np.abs(eig)))):
        raise ModelError(
            f"link {name_shown}: <inertia> {i} has principal moments {eig.tolist()} kg·m²; "
            "expected moments >= 0 (a positive definite inertia, or zeros for a massless link)"
        )
    origin = inertial.find("origin")
    xyz = np.zeros(3)
    rot = np.eye(3)
    if origin is not None:
        xyz = _urdf_numbers(name_shown, "origin xyz", origin.get("xyz", "0 0 0"), 3)
        rpy = _urdf_numbers(name_shown, "origin rpy", origin.get("rpy", "0 0 0"), 3)
        rot = pin.rpy.rpyToMatrix(rpy)
    return pin.SE3(rot, xyz).act(pin.Inertia(mass, np.zeros(3), rot_inertia))


def _check_urdf_inertials(urdf_xml: str) -> ElementTree.Element:
    """Parse the URDF text and validate every link's ``<inertial>`` (see
    :func:`_parse_inertial`); returns the XML root. Raises :class:`ModelError`."""
    if not isinstance(urdf_xml, str):
        raise ModelError(f"the URDF must be XML text (str); got {type(urdf_xml).__name__}")
    try:
        root = ElementTree.fromstring(urdf_xml)
    except ElementTree.ParseError as exc:
        raise ModelError(f"the URDF could not be parsed as XML: {exc}") from None
    if root.tag != "robot" or not root.get("name"):
        raise ModelError(
            f"the URDF could not be parsed: expected a <robot name=...> root element; got "
            f"<{root.tag}> with attributes {dict(root.attrib)}"
        )
    carriers = {
        joint.find("child").get("link"): joint.get("name")
        for joint in root.iter("joint")
        if joint.find("child") is not None
    }
    for link in root.iter("link"):
        joint = carriers.get(link.get("name"))
        _parse_inertial(link, f" (carried by joint {joint!r})" if joint else "")
    return root


def _link_inertia_from_urdf(urdf_xml: str, link_name: str) -> pin.Inertia:
    """Inertia of one URDF link about its own frame (zero if it has no ``<inertial>``)."""
    root = ElementTree.fromstring(urdf_xml)
    link = root.find(f"link[@name='{link_name}']")
    if link is None:
        raise ModelError(f"the URDF has no link named {link_name!r}")
    inertia = _parse_inertial(link, "")
    return pin.Inertia.Zero() if inertia is None else inertia


@dataclass(frozen=True)
class StateLayout:
    """Named slices of ``q``, ``v`` and ``tau``, read from Pinocchio's joint metadata.

    Attributes:
        nq, nv: Sizes of ``q`` and ``v``.
        root: ``free_flyer`` or ``pivot``.
        base_position: ``q`` slice of the base position in the world [m] (empty for pivot).
        base_quat_xyzw: ``q`` slice of the base orientation, Pinocchio order (x, y, z, w).
        base_linear_velocity: ``v`` slice of the base velocity in the base frame [m/s].
        base_angular_velocity: ``v`` slice of the base rate ``w`` in the base frame [rad/s].
        base_force / base_torque: ``tau`` slices of the base wrench (base frame, about O).
        arm_q, arm_v: slices of the arm angles [rad] and rates [rad/s]; ``arm_v`` also
            indexes the arm joint torques in ``tau`` [N·m].
        arm_joint_ids: Pinocchio joint ids of ``arm_yaw``, ``arm_shoulder``, ``arm_elbow``.
        root_joint_id: Pinocchio id of the root joint (1).
    """

    nq: int
    nv: int
    root: str
    base_position: slice
    base_quat_xyzw: slice
    base_linear_velocity: slice
    base_angular_velocity: slice
    base_force: slice
    base_torque: slice
    arm_q: slice
    arm_v: slice
    arm_joint_ids: tuple[int, int, int]
    root_joint_id: int

    @classmethod
    def from_model(cls, model: pin.Model, root: str) -> StateLayout:
        ids = []
        for name in urdf_mod.ARM_JOINTS:
            jid = model.getJointId(name)
            if jid >= model.njoints:
                raise ModelError(
                    f"the model has no joint named {name!r}; it needs {urdf_mod.ARM_JOINTS}, "
                    f"found {[n for n in model.names[1:]]}"
                )
            joint = model.joints[jid]
            if joint.nq != 1 or joint.nv != 1 or not joint.shortname().startswith("JointModelR"):
                raise ModelError(
                    f"joint {name!r} must be a 1-DOF revolute joint; got {joint.shortname()}"
                )
            ids.append(jid)
        idx_q = [model.joints[j].idx_q for j in ids]
        idx_v = [model.joints[j].idx_v for j in ids]
        if idx_q != list(range(idx_q[0], idx_q[0] + 3)) or idx_v != list(
            range(idx_v[0], idx_v[0] + 3)
        ):
            raise ModelError(f"arm joints must be consecutive in q and v; got idx_q={idx_q}")
        root_joint = model.joints[1]
        if root == "free_flyer":
            if root_joint.nq != 7 or root_joint.nv != 6:
                raise ModelError(f"root joint must be a free flyer; got {root_joint.shortname()}")
            qi, vi = root_joint.idx_q, root_joint.idx_v
            position = slice(qi, qi + 3)
            quat_slice = slice(qi + 3, qi + 7)
            lin, ang = slice(vi, vi + 3), slice(vi + 3, vi + 6)
        else:
            if root_joint.nq != 4 or root_joint.nv != 3:
                raise ModelError(f"root joint must be spherical; got {root_joint.shortname()}")
            qi, vi = root_joint.idx_q, root_joint.idx_v
            position = slice(qi, qi)
            quat_slice = slice(qi, qi + 4)
            lin, ang = slice(vi, vi), slice(vi, vi + 3)
        return cls(
            nq=model.nq,
            nv=model.nv,
            root=root,
            base_position=position,
            base_quat_xyzw=quat_slice,
            base_linear_velocity=lin,
            base_angular_velocity=ang,
            base_force=lin,
            base_torque=ang,
            arm_q=slice(idx_q[0], idx_q[0] + 3),
            arm_v=slice(idx_v[0], idx_v[0] + 3),
            arm_joint_ids=tuple(ids),
            root_joint_id=1,
        )


class QuadManipModel:
    """Pinocchio model + data of the vehicle, with the quantities the controllers need.

    Build it with :meth:`from_params` (URDF generated in memory) or :meth:`from_urdf`.

    Attributes:
        model, data: Pinocchio model and data (this instance's own copies).
        layout: Named slices of ``q``, ``v``, ``tau``.
        params: The parameters the URDF was built from (``None`` for a foreign URDF).
        urdf_xml: The URDF text the model was built from.
    """

    def __init__(
        self, urdf_xml: str, root: str = "free_flyer", params: VehicleParams | None = None
    ):
        if root not in ROOT_TYPES:
            raise ParameterError(f"root must be one of {ROOT_TYPES}; got {root!r}")
        root_joint = (
            pin.JointModelFreeFlyer() if root == "free_flyer" else pin.JointModelSpherical()
        )
        _check_urdf_inertials(urdf_xml)  # before Pinocchio, which skips a bad <inertial>
        try:
            self.model = pin.buildModelFromXML(urdf_xml, root_joint)
        except (RuntimeError, ValueError) as exc:
            raise ModelError(f"the URDF could not be parsed by Pinocchio: {exc}") from exc
        self.urdf_xml = urdf_xml
        self.root = root
        self.params = params
        self.layout = StateLayout.from_model(self.model, root)
        self.end_effector_frame_id = self.frame_id(urdf_mod.END_EFFECTOR_FRAME)
        self.load_frame_id = self.frame_id(urdf_mod.LOAD_LINK)
        self.base_frame_id = self.frame_id(urdf_mod.BASE_LINK)
        for jid in range(1, self.model.njoints):
            inertia = self.model.inertias[jid]
            if inertia.mass <= 0.0 or np.any(np.linalg.eigvalsh(inertia.inertia) <= 0.0):
                raise ModelError(
                    f"body of joint {self.model.names[jid]!r} must have mass > 0 and a positive "
                    f"definite inertia; got mass {inertia.mass} and principal moments "
                    f"{np.linalg.eigvalsh(inertia.inertia).tolist()}"
                )
            a, b, c = np.linalg.eigvalsh(inertia.inertia)  # ascending: a + b >= c suffices
            if a + b < c * (1.0 - 1e-9):
                raise ModelError(
                    f"body of joint {self.model.names[jid]!r} has principal moments "
                    f"{[a, b, c]} kg·m² that violate the triangle inequality; a physical "
                    "inertia has I1 + I2 >= I3 for its principal moments"
                )
        self._tip_joint = self.layout.arm_joint_ids[2]
        self._arm_root = self.layout.arm_joint_ids[0]
        load_frame = self.model.frames[self.load_frame_id]
        if load_frame.parentJoint != self._tip_joint:
            raise ModelError(
                f"the {urdf_mod.LOAD_LINK!r} link must hang on joint {urdf_mod.ARM_JOINTS[2]!r}"
            )
        self._load_placement = load_frame.placement
        load_inertia = _link_inertia_from_urdf(urdf_xml, urdf_mod.LOAD_LINK)
        self._load_mass_kg = float(load_inertia.mass)
        # Radius of the sphere whose inertia the URDF gives (I = 2/5 m r²), kept on mass change.
        self._load_radius_m = (
            float(np.sqrt(load_inertia.inertia[0, 0] / (0.4 * load_inertia.mass)))
            if load_inertia.mass > 0 and load_inertia.inertia[0, 0] > 0
            else (params.load.radius_m if params else 0.015)
        )
        # The tip body without the load: Pinocchio merged the load into the elbow body.
        self._tip_inertia_without_load = self.model.inertias[self._tip_joint] - (
            self._load_placement.act(load_inertia)
        )
        self.data = self.model.createData()
        self._q_work = pin.neutral(self.model)  # base at its neutral pose, arm angles set per call
        self._update_masses()
        self.gravity_m_s2 = GRAVITY

    # ----------------------------------------------------------------------------- building
    @classmethod
    def from_params(cls, params: VehicleParams | None = None, root: str = "free_flyer"):
        """Model of the vehicle described by ``params`` (URDF generated with yourdfpy; the
        default vehicle reads the shipped ``urdf/quadmanip.urdf``, which a test keeps equal to
        the generator's output, so that yourdfpy is not imported)."""
        params = params or VehicleParams()
        if not isinstance(params, VehicleParams):
            raise ParameterError(f"params must be a VehicleParams or None; got {params!r}")
        if root not in ROOT_TYPES:
            raise ParameterError(f"root must be one of {ROOT_TYPES}; got {root!r}")
        if cls is not QuadManipModel:  # a subclass builds its own
            return cls._build(params, root)
        return _prototype(params, root).copy()

    @classmethod
    def _build(cls, params: VehicleParams, root: str):
        """The model of ``params`` on ``root``, parsed from its URDF (about 3 ms)."""
        if params == VehicleParams():
            shipped = urdf_mod.shipped_urdf_text()
            if shipped is not None:
                return cls(shipped, root=root, params=params)
        return cls(urdf_mod.urdf_string(params), root=root, params=params)

    @classmethod
    def from_urdf(cls, path: str | Path | None = None, root: str = "free_flyer"):
        """Model from a URDF file (default: the shipped ``urdf/quadmanip.urdf``)."""
        if path is not None and not isinstance(path, (str, Path)):
            raise ModelError(f"URDF path must be a str or Path; got {path!r}")
        path = Path(path) if path is not None else urdf_mod.default_urdf_path()
        if not path.is_file():
            raise ModelError(f"URDF file {str(path)!r} does not exist or is not a file")
        params = VehicleParams() if path == urdf_mod.default_urdf_path() else None
        try:
            text = path.read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError) as exc:
            raise ModelError(
                f"URDF file {str(path)!r} cannot be read as UTF-8 text: {exc}"
            ) from exc
        return cls(text, root=root, params=params)

    def copy(self) -> QuadManipModel:
        """An independent copy (own Pinocchio model and data), e.g. for a controller."""
        other = copy.copy(self)
        other.model = self.model.copy()
        other.data = other.model.createData()
        other._q_work = pin.neutral(other.model)
        return other

    def frame_id(self, name: str) -> int:
        """Pinocchio frame id of ``name``; raises :class:`ModelError` listing known frames."""
        fid = self.model.getFrameId(name) if isinstance(name, str) else self.model.nframes
        if fid >= self.model.nframes:
            raise ModelError(
                f"the model has no frame named {name!r}; known frames: "
                f"{[f.name for f in self.model.frames]}"
            )
        return fid

    # ------------------------------------------------------------------------- properties
    @property
    def gravity_m_s2(self) -> float:
        """Magnitude g of gravity [m/s²], acting along -z of the world."""
        return float(-self.model.gravity.linear[2])

    @gravity_m_s2.setter
    def gravity_m_s2(self, g: float) -> None:
        g = val.real("gravity", g, "a finite number >= 0 m/s²")
        if g < 0:
            raise ParameterError(f"gravity must be finite and >= 0 m/s²; got {g!r}")
        self.model.gravity.linear = np.array([0.0, 0.0, -float(g)])

    @property
    def load_mass_kg(self) -> float:
        """Load mass this model carries [kg]."""
        return self._load_mass_kg

    def set_load_mass(self, mass_kg: float) -> None:
        """Change the load mass [kg] of this model, in ``[0, MAX_LOAD_MASS_KG]``; the load stays
        a sphere at the tip. Raises :class:`ParameterError` for anything else (a string, a
        bool, ``None``, an array, NaN, a negative or huge mass)."""
        if mass_kg.__class__ is not float or not 0.0 <= mass_kg <= MAX_LOAD_MASS_KG:
            accepted = f"a number in [0, {MAX_LOAD_MASS_KG:g}] kg"
            mass_kg = val.real("load mass", mass_kg, accepted)
            if not 0.0 <= mass_kg <= MAX_LOAD_MASS_KG:
                raise ParameterError(f"load mass must be {accepted}; got {mass_kg!r}")
        load = pin.Inertia(mass_kg, np.zeros(3), np.eye(3) * 0.4 * mass_kg * self._load_radius_m**2)
        self.model.inertias[self._tip_joint] = self._tip_inertia_without_load + (
            self._load_placement.act(load)
        )
        self._load_mass_kg = mass_kg
        self._update_masses()

    def _update_masses(self) -> None:
        """Cache mT and m_a (read on every control step); call after changing inertias."""
        inertias = self.model.inertias
        self._total_mass_kg = float(sum(inertias[j].mass for j in range(1, self.model.njoints)))
        self._arm_mass_kg = float(sum(inertias[j].mass for j in self.layout.arm_joint_ids))

    @property
    def total_mass_kg(self) -> float:
        """mT: body + arm + load [kg]."""
        return self._total_mass_kg

    @property
    def arm_mass_kg(self) -> float:
        """m_a: arm + load [kg]."""
        return self._arm_mass_kg

    @property
    def arm_joint_limits_rad(self) -> np.ndarray:
        """(3, 2) lower and upper arm joint limits [rad] from the URDF."""
        sl = self.layout.arm_q
        return np.stack(
            [self.model.lowerPositionLimit[sl], self.model.upperPositionLimit[sl]], axis=1
        )

    # ---------------------------------------------------------------------- configurations
    def configuration(
        self,
        position_world_m=(0.0, 0.0, 0.0),
        quat_wxyz=(1.0, 0.0, 0.0, 0.0),
        arm_angles_rad=(0.0, 0.0, 0.0),
    ) -> np.ndarray:
        """Pinocchio ``q`` from a base position [m], orientation ``(w, x, y, z)``, arm angles.

        Raises :class:`StateError` for non-finite values or a non-unit quaternion.
        """
        layout = self.layout
        q = np.zeros(layout.nq)
        pos = val.array("base position", position_world_m, (3,), StateError, "[m]")
        arm = self._arm_angles(arm_angles_rad)
        quat_wxyz = val.array("base quaternion (w, x, y, z)", quat_wxyz, (4,), StateError)
        if layout.root == "free_flyer":
            q[layout.base_position] = pos
        q[layout.base_quat_xyzw] = quat.pinocchio_xyzw_from_wxyz(
            quat.check_unit(quat_wxyz, "base quaternion")
        )
        q[layout.arm_q] = arm
        return q

    def base_quat_wxyz(self, q: np.ndarray) -> np.ndarray:
        """Base orientation of ``q`` as ``(w, x, y, z)``."""
        return quat.wxyz_from_pinocchio_xyzw(q[self.layout.base_quat_xyzw])

    def base_rotation(self, q: np.ndarray) -> np.ndarray:
        """Body-to-world rotation R of the base [-]."""
        return quat.rotation_matrix(self.base_quat_wxyz(q))

    def check_state(self, q: np.ndarray, v: np.ndarray) -> None:
        """Raise :class:`StateError` unless ``q``, ``v`` are arrays (or lists) of real numbers
        with the right sizes, finite, and the base quaternion is unit."""
        self.as_state(q, v)

    def as_state(self, q: Any, v: Any) -> tuple[np.ndarray, np.ndarray]:
        """``(q, v)`` as float arrays after the checks of :meth:`check_state`.

        Cheap on the hot path: float64 arrays of the right shapes pass one finiteness test
        (``q·q + v·v``) and one quaternion-norm test, and are returned as they are (no copy);
        anything else (lists, ints, wrong shapes, NaN) gets the detailed check, which converts
        array-likes and raises :class:`StateError` naming the value and what is accepted.
        """
        layout = self.layout
        try:
            if q.shape == (layout.nq,) and v.shape == (layout.nv,) and q.dtype is v.dtype is _F64:
                quat_xyzw = q[layout.base_quat_xyzw]
                if math.isfinite(float(q.dot(q) + v.dot(v))) and (
                    abs(float(quat_xyzw.dot(quat_xyzw)) - 1.0) <= _QUAT_NORM_SQ_TOL
                ):
                    return q, v
        except (AttributeError, TypeError, ValueError, RuntimeWarning):
            pass  # RuntimeWarning: an overflow of the cheap test under "-W error"
        shapes = (f"q and v must be arrays of shapes ({layout.nq},) and ({layout.nv},) of real "
                  "numbers")
        q = val.array(f"{shapes}; q", q, (layout.nq,), StateError, check_finite=False)
        v = val.array(f"{shapes}; v", v, (layout.nv,), StateError, check_finite=False)
        for name, arr, sl in (("q", q, self._q_parts()), ("v", v, self._v_parts())):
            if not np.all(np.isfinite(arr)):
                bad = [part for part, s in sl if not np.all(np.isfinite(arr[s]))]
                raise StateError(
                    f"state must be finite; {name} = {arr.tolist()} has NaN or inf in "
                    f"{', '.join(f'{name}[{b}]' for b in bad)}"
                )
        quat.check_unit(self.base_quat_wxyz(q), "base quaternion")
        return q, v

    def _q_parts(self) -> list[tuple[str, slice]]:
        layout = self.layout
        return [
            ("base_position", layout.base_position),
            ("base_quat_xyzw", layout.base_quat_xyzw),
            ("arm_q", layout.arm_q),
        ]

    def _v_parts(self) -> list[tuple[str, slice]]:
        layout = self.layout
        return [
            ("base_linear_velocity", layout.base_linear_velocity),
            ("base_angular_velocity", layout.base_angular_velocity),
            ("arm_v", layout.arm_v),
        ]

    def state_parts(self, q: np.ndarray, v: np.ndarray) -> dict[str, np.ndarray]:
        """Named, non-empty parts of ``q`` and ``v`` (``q[base_position]``, ``v[arm_v]``...),
        for messages that say which part of a state is wrong."""
        out = {f"q[{n}]": q[s] for n, s in self._q_parts() if s.stop > s.start}
        out.update({f"v[{n}]": v[s] for n, s in self._v_parts() if s.stop > s.start})
        return out

    # ----------------------------------------------------------------- CoM quantities (eq 10)
    def arm_first_moment(self, arm_angles_rad: np.ndarray) -> np.ndarray:
        """``S = Σ m_i ϱ_i + m_l ϱ_l = m_a ζc`` [kg·m]: first moment of arm + load about O,
        in the base frame, from Pinocchio (eq. 10; the base pose does not matter)."""
        q = self._q_work
        try:
            q[self.layout.arm_q] = arm_angles_rad
        except (ValueError, TypeError):
            self._arm_angles(arm_angles_rad)  # raises naming the value
            raise
        pin.centerOfMass(self.model, self.data, q)
        j = self._arm_root
        return self.data.mass[j] * self.data.liMi[j].act(self.data.com[j])

    def arm_com_offset(self, arm_angles_rad: np.ndarray) -> np.ndarray:
        """``ζc`` [m]: CoM of arm + load relative to O, base frame (eq. 10)."""
        return self.arm_first_moment(arm_angles_rad) / self.arm_mass_kg

    def gamma_arm(
        self,
        arm_angles_rad: np.ndarray,
        thrust_N: float | None = None,
        quat_wxyz: np.ndarray | None = None,
        form: str = "free_flight",
    ) -> np.ndarray:
        """Torque of the arm on the base about O, in the base frame [N·m] (README, difference 3).

        * ``free_flight`` (default): ``Γarm = -(u / mT) S × e3``; needs ``thrust_N`` = u [N].
          Thrust acts at O while the composite CoM is offset by S / mT.
        * ``pivot``: ``Γarm = -g S × (Rᵀ e3)``; needs ``quat_wxyz``. Right only for a base
          turning on a fixed pivot at O (eq. 9 with R → Rᵀ, the first moment S and z up).
        """
        s = self.arm_first_moment(arm_angles_rad)
        return self.gamma_arm_from_first_moment(s, thrust_N, quat_wxyz, form)

    def gamma_arm_from_first_moment(
        self,
        first_moment_kg_m: np.ndarray,
        thrust_N: float | None = None,
        quat_wxyz: np.ndarray | None = None,
        form: str = "free_flight",
    ) -> np.ndarray:
        """:meth:`gamma_arm` for a known first moment ``S`` [kg·m] (base frame): the kernels
        :func:`quadmanip.kernels.control.gamma_arm_free_flight` and
        :func:`~quadmanip.kernels.control.gamma_arm_pivot` (the formulas' only copies)."""
        s = tuple(float(x) for x in first_moment_kg_m)
        if form == "free_flight":
            if thrust_N is None:
                raise ParameterError("the free-flight form of Γarm needs thrust_N (u [N])")
            if thrust_N.__class__ is not float:
                thrust_N = val.real("thrust_N", thrust_N, "a finite number [N]", StateError)
            from .kernels.control import gamma_arm_free_flight

            return np.array(gamma_arm_free_flight(s, thrust_N, float(self.total_mass_kg)))
        if form == "pivot":
            if quat_wxyz is None:
                raise ParameterError("the pivot form of Γarm needs quat_wxyz (base attitude)")
            quat_wxyz = val.array("quat_wxyz", quat_wxyz, (4,), StateError)
            from .kernels.control import gamma_arm_pivot

            return np.array(gamma_arm_pivot(s, tuple(float(x) for x in quat_wxyz),
                                            float(self.gravity_m_s2)))
        raise ParameterError(f"Γarm form must be one of {GAMMA_ARM_FORMS}; got {form!r}")

    # -------------------------------------------------------------------------- kinematics
    def frame_position_world(self, q: np.ndarray, frame: str) -> np.ndarray:
        """World position [m] of a named frame."""
        fid = self.frame_id(frame)
        pin.forwardKinematics(self.model, self.data, self._configuration_array(q))
        return pin.updateFramePlacement(self.model, self.data, fid).translation.copy()

    def frame_position_base(self, arm_angles_rad: np.ndarray, frame: str) -> np.ndarray:
        """Position [m] of a named frame in the base frame, relative to O."""
        q = pin.neutral(self.model)
        q[self.layout.arm_q] = self._arm_angles(arm_angles_rad)
        fid = self.frame_id(frame)
        pin.forwardKinematics(self.model, self.data, q)
        base = self.data.oMi[self.layout.root_joint_id]
        return base.actInv(pin.updateFramePlacement(self.model, self.data, fid)).translation.copy()

    def arm_gravity_torque(self, q: np.ndarray) -> np.ndarray:
        """Arm joint torques [N·m] that hold the arm against gravity at ``q`` (base at rest)."""
        g = pin.computeGeneralizedGravity(self.model, self.data, self._configuration_array(q))
        return g[self.layout.arm_v].copy()

    def arm_inertia(self, q: np.ndarray) -> np.ndarray:
        """(3, 3) arm block of the joint-space inertia matrix [kg·m²]."""
        m = pin.crba(self.model, self.data, self._configuration_array(q))
        sl = self.layout.arm_v
        return np.triu(m)[sl, sl] + np.triu(m)[sl, sl].T - np.diag(np.diag(m)[sl])

    def hover_rotor_speed_sq(self, thrust_coefficient_N_s2: float) -> float:
        """Squared rotor speed [rad²/s²] at which four rotors carry ``mT g``."""
        k = val.real("thrust_coefficient_N_s2", thrust_coefficient_N_s2, "a number > 0 [N·s²]")
        if k <= 0.0:
            raise ParameterError(f"thrust_coefficient_N_s2 must be > 0 N·s²; got {k!r}")
        return self.total_mass_kg * self.gravity_m_s2 / (4.0 * k)

    # ---------------------------------------------------------------- argument checks
    def _configuration_array(self, q: Any) -> np.ndarray:
        """``q`` as a finite float array of shape (nq,), or :class:`StateError`."""
        return val.array("q (configuration)", q, (self.layout.nq,), StateError)

    def _arm_angles(self, arm_angles_rad: Any) -> np.ndarray:
        """Arm angles as a finite float array of shape (3,) [rad], or :class:`StateError`."""
        return val.array("arm angles", arm_angles_rad, (3,), StateError, "[rad]")


@functools.lru_cache(maxsize=32)
def _prototype(params: VehicleParams, root: str) -> QuadManipModel:
    """The model of ``params`` on ``root`` as parsed once per process (the 32 latest
    designs): :meth:`QuadManipModel.from_params` hands out copies (:meth:`~QuadManipModel.copy`,
    about 60 µs against 3 ms for a parse), never this one, so no model it gave shares
    mutable state with another."""
    return QuadManipModel._build(params, root)
