"""An independent plant on MuJoCo, built from the same URDF text, for cross-checks.

:class:`MujocoPlant` has the public interface of :class:`quadmanip.plant.Plant`
(``acceleration`` and ``step`` on Pinocchio-layout ``q``, ``v``) but its dynamics and its
integrator are MuJoCo's. The URDF is read with a ``<mujoco><compiler .../></mujoco>``
extension: visuals discarded (``package://`` ``.dae`` meshes are not loadable by MuJoCo; the
collision shapes are primitives), inertias taken as given (``inertiafromgeom="false"``, no
bounds or balancing) and static bodies kept (``fusestatic="false"``), so the massless
``end_effector`` and the ``load`` stay bodies welded to ``arm_link3`` (MuJoCo sums them into
the composite inertia exactly as Pinocchio merges them into the elbow body).

A free joint (or a ball joint for the ``pivot`` root) is added to ``base_link``; contacts and
joint limits are disabled by option flags (the collision geoms are kept: MuJoCo would discard
non-colliding geoms as visuals); no damping, armature or friction; gravity ``-g e3`` with
``model.gravity_m_s2``; integrator RK4; the time step is set at each call.

Inputs are recomputed at every RK4 stage from the stage state (the rotor force turns with the
body, the gyroscopic torque follows ``w``, external forces follow their points): a MuJoCo
control callback, installed only for the duration of one ``mj_forward`` / ``mj_step``, writes
``qfrc_applied`` from :class:`~quadmanip.plant.PlantInput`. The rotor wrench comes from
:func:`quadmanip.rotors.rotor_wrench_body` (one formula for both engines).

State conversions (the only place they happen, :meth:`MujocoPlant.to_mujoco` and
:meth:`MujocoPlant.from_mujoco`): MuJoCo's free joint stores ``qpos = (position world,
quaternion w x y z)`` and ``qvel = (linear velocity WORLD, angular velocity LOCAL)``;
Pinocchio stores the quaternion ``x y z w`` and the linear velocity in the LOCAL frame.

Its length: the twin is one unit (the MJCF built from the same URDF, the state conversions,
the rotor wrench and the RK4 step) so that each convention it converts lives in one place.
"""

from __future__ import annotations

import math
from typing import Any
from xml.etree import ElementTree

import numpy as np

from . import quaternion as quat
from . import urdf as urdf_mod
from .errors import IntegrationError, ModelError, ParameterError, QuadmanipError
from .model import QuadManipModel
from .params import RotorParams
from .plant import ExternalForce, PlantInput, check_plant_arguments, check_time_step
from .rotors import Mixer, rotor_wrench_body

__all__ = ["MujocoPlant", "import_mujoco", "mujoco_urdf_xml"]

_COMPILER_ATTRIBUTES = {
    "discardvisual": "true",
    "fusestatic": "false",
    "inertiafromgeom": "false",
    "balanceinertia": "false",
    "boundmass": "0",
    "boundinertia": "0",
    "angle": "radian",
}


def import_mujoco():
    """Import and return the ``mujoco`` module, or raise a :class:`QuadmanipError` saying how
    to install it."""
    try:
        import mujoco
    except ImportError as exc:
        raise QuadmanipError(
            'MujocoPlant needs the MuJoCo Python bindings: pip install "quadmanip[mujoco]"'
        ) from exc
    return mujoco


def mujoco_urdf_xml(urdf_xml: str) -> str:
    """The URDF text with a ``<mujoco><compiler/></mujoco>`` element that makes MuJoCo discard
    visuals, keep static bodies and use the URDF inertias as given."""
    try:
        root = ElementTree.fromstring(urdf_xml)
    except ElementTree.ParseError as exc:
        raise ModelError(f"the URDF is not well-formed XML: {exc}") from exc
    for old in root.findall("mujoco"):
        root.remove(old)
    ext = ElementTree.Element("mujoco")
    ElementTree.SubElement(ext, "compiler", _COMPILER_ATTRIBUTES)
    root.insert(0, ext)
    return ElementTree.tostring(root, encoding="unicode")


class MujocoPlant:
    """Forward dynamics of the aerial manipulator computed and integrated by MuJoCo.

    Args:
        model: The :class:`QuadManipModel` whose ``urdf_xml`` MuJoCo loads (its layout
            defines ``q`` and ``v``; its load mass is copied into MuJoCo).
        rotors: Rotor parameters (default: those of ``model.params``).
        rotor_gyroscopic: Include the rotor gyroscopic torque of eq. (14).
        ground: A :class:`~quadmanip.scenario.Ground` (free flyer): a plane at its height
            (the same height as :class:`quadmanip.contact.GroundContact`'s) in contact with
            every collision geom of the URDF (the feet's spheres, the frame's box, the arm's
            rods and spheres), in MuJoCo's own contact model: a soft constraint (``solref``
            = (time constant, damping ratio) of the four-foot stance of the Pinocchio model's
            spring-damper, ``solimp`` MuJoCo's default) with an elliptic friction cone of
            the ground's Coulomb coefficient. It is not the compliant spring-damper of
            :mod:`quadmanip.contact`: both carry the same weight at rest, but they sink by
            other depths and a touchdown's transient differs (``tests/test_ground.py``).

    Attributes:
        mj_model, mj_data: The compiled MuJoCo model and its data.
    """

    integrator = "mujoco_rk4"

    def __init__(
        self,
        model: QuadManipModel,
        rotors: RotorParams | None = None,
        rotor_gyroscopic: bool = True,
        ground=None,
    ) -> None:
        mujoco = import_mujoco()
        self._mj = mujoco
        self.model = model
        self.rotors = rotors or (model.params.rotors if model.params else RotorParams())
        self.mixer = Mixer(self.rotors)
        self.rotor_gyroscopic = rotor_gyroscopic

        try:
            spec = mujoco.MjSpec.from_string(mujoco_urdf_xml(model.urdf_xml))
        except ValueError as exc:
            raise ModelError(f"MuJoCo could not parse the URDF: {exc}") from exc
        base = spec.body(urdf_mod.BASE_LINK)
        if base is None:
            raise ModelError(f"MuJoCo found no body {urdf_mod.BASE_LINK!r} in the URDF")
        if model.root == "free_flyer":
            base.add_freejoint(name="root")
        else:
            base.add_joint(type=mujoco.mjtJoint.mjJNT_BALL, name="pivot")
        for joint in spec.joints:
            joint.limited = mujoco.mjtLimited.mjLIMITED_FALSE
            joint.damping = np.zeros_like(joint.damping)
            joint.armature = 0.0
            joint.frictionloss = 0.0
            joint.stiffness = np.zeros_like(joint.stiffness)
        spec.option.integrator = mujoco.mjtIntegrator.mjINT_RK4
        spec.option.disableflags |= mujoco.mjtDisableBit.mjDSBL_LIMIT
        self.ground_height_m = None
        if ground is not None and ground.enabled and model.root == "free_flyer":
            self._add_ground(spec, model, ground)
        else:
            spec.option.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONTACT
        spec.option.gravity = [0.0, 0.0, -model.gravity_m_s2]
        self.mj_model = spec.compile()
        self._spec = spec
        self.mj_data = mujoco.MjData(self.mj_model)

        m = self.mj_model
        self._base_body = m.body(urdf_mod.BASE_LINK).id
        root_joint = int(m.body_jntadr[self._base_body])
        self._root_qadr = int(m.jnt_qposadr[root_joint])
        self._root_vadr = int(m.jnt_dofadr[root_joint])
        arm_j = [m.joint(name).id for name in urdf_mod.ARM_JOINTS]
        self._arm_qadr = np.array([m.jnt_qposadr[j] for j in arm_j])
        self._arm_vadr = np.array([m.jnt_dofadr[j] for j in arm_j])
        self._load_body = m.body(urdf_mod.LOAD_LINK).id
        mass = float(m.body_mass[self._load_body])
        # Sphere radius of the URDF load (I = 2/5 m r²), kept on mass change like the model.
        self._load_radius_m = (
            float(np.sqrt(m.body_inertia[self._load_body][0] / (0.4 * mass)))
            if mass > 0.0
            else float(model._load_radius_m)
        )
        self._frames: dict[str, int] = {}
        self._input: PlantInput | None = None
        self._qfrc = np.zeros(m.nv)
        self._v_stage = np.zeros(model.layout.nv)
        w0 = self._root_vadr + (3 if model.root == "free_flyer" else 0)
        self._w_adr = slice(w0, w0 + 3)
        self._set_mujoco_load(model.load_mass_kg)

    def _add_ground(self, spec, model, ground) -> None:
        """The plane and the contact settings of ``ground`` (class docstring)."""
        from .contact import GroundContact

        mujoco = self._mj
        height = GroundContact(model, ground).height_m
        mass = model.total_mass_kg
        stiffness = 4.0 * ground.stiffness_N_per_m  # the four feet of a stance
        damping = 4.0 * ground.damping_N_s_per_m
        omega = math.sqrt(stiffness / mass)
        zeta = damping / (2.0 * math.sqrt(stiffness * mass))
        solref = [1.0 / (zeta * omega), min(1.0, zeta)]
        for geom in spec.geoms:  # the vehicle's geoms touch the plane, never each other
            geom.contype, geom.conaffinity = 1, 0
            geom.condim = 3
            geom.friction = [ground.friction_coefficient, 0.0, 0.0]
            geom.solref = solref
        spec.worldbody.add_geom(
            name="ground", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[0.0, 0.0, 1.0],
            pos=[0.0, 0.0, height], contype=0, conaffinity=1, condim=3,
            friction=[ground.friction_coefficient, 0.0, 0.0], solref=solref,
        )
        spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
        self.ground_height_m = height

    def ground_force_world_N(self) -> np.ndarray:
        """The total force of the ground on the vehicle at the last state [N], world frame
        (MuJoCo's contact forces, summed)."""
        mujoco, m, d = self._mj, self.mj_model, self.mj_data
        total, local = np.zeros(3), np.zeros(6)
        for i in range(d.ncon):
            mujoco.mj_contactForce(m, d, i, local)
            frame = np.asarray(d.contact[i].frame).reshape(3, 3)  # rows: normal, tangents
            total += frame.T @ local[:3]
        return total

    # ------------------------------------------------------------------------ conversions
    def to_mujoco(self, q: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """MuJoCo ``(qpos, qvel)`` of a Pinocchio-layout state ``(q, v)``."""
        layout = self.model.layout
        m = self.mj_model
        qpos, qvel = np.zeros(m.nq), np.zeros(m.nv)
        quat_wxyz = quat.wxyz_from_pinocchio_xyzw(q[layout.base_quat_xyzw])
        w_local = v[layout.base_angular_velocity]
        qa, va = self._root_qadr, self._root_vadr
        if layout.root == "free_flyer":
            qpos[qa : qa + 3] = q[layout.base_position]
            qpos[qa + 3 : qa + 7] = quat_wxyz
            qvel[va : va + 3] = quat.rotation_matrix(quat_wxyz) @ v[layout.base_linear_velocity]
            qvel[va + 3 : va + 6] = w_local
        else:
            qpos[qa : qa + 4] = quat_wxyz
            qvel[va : va + 3] = w_local
        qpos[self._arm_qadr] = q[layout.arm_q]
        qvel[self._arm_vadr] = v[layout.arm_v]
        return qpos, qvel

    def from_mujoco(self, qpos: np.ndarray, qvel: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Pinocchio-layout ``(q, v)`` of a MuJoCo state ``(qpos, qvel)``."""
        layout = self.model.layout
        q, v = np.zeros(layout.nq), np.zeros(layout.nv)
        qa, va = self._root_qadr, self._root_vadr
        if layout.root == "free_flyer":
            quat_wxyz = np.asarray(qpos[qa + 3 : qa + 7], dtype=float)
            q[layout.base_position] = qpos[qa : qa + 3]
            rot = quat.rotation_matrix(quat_wxyz)
            v[layout.base_linear_velocity] = rot.T @ qvel[va : va + 3]
            v[layout.base_angular_velocity] = qvel[va + 3 : va + 6]
        else:
            quat_wxyz = np.asarray(qpos[qa : qa + 4], dtype=float)
            v[layout.base_angular_velocity] = qvel[va : va + 3]
        q[layout.base_quat_xyzw] = quat.pinocchio_xyzw_from_wxyz(quat_wxyz)
        q[layout.arm_q] = qpos[self._arm_qadr]
        v[layout.arm_v] = qvel[self._arm_vadr]
        return q, v

    def _acceleration_from_mujoco(self, v: np.ndarray) -> np.ndarray:
        """Pinocchio ``dv/dt`` from MuJoCo's ``qacc`` (``v`` is the Pinocchio velocity)."""
        layout = self.model.layout
        d = self.mj_data
        a = np.zeros(layout.nv)
        va = self._root_vadr
        if layout.root == "free_flyer":
            rot = d.xmat[self._base_body].reshape(3, 3)
            w = v[layout.base_angular_velocity]
            v_lin = v[layout.base_linear_velocity]
            # d/dt (Rᵀ ṗ) = Rᵀ p̈ - w × (Rᵀ ṗ)
            a[layout.base_linear_velocity] = rot.T @ d.qacc[va : va + 3] - np.cross(w, v_lin)
            a[layout.base_angular_velocity] = d.qacc[va + 3 : va + 6]
        else:
            a[layout.base_angular_velocity] = d.qacc[va : va + 3]
        a[layout.arm_v] = d.qacc[self._arm_vadr]
        return a

    # ----------------------------------------------------------------------------- inputs
    def _frame(self, name: str) -> int:
        """MuJoCo body id of a URDF link frame or joint frame."""
        if name not in self._frames:
            m = self.mj_model
            body = self._mj.mj_name2id(m, self._mj.mjtObj.mjOBJ_BODY, name)
            if body < 0:
                joint = self._mj.mj_name2id(m, self._mj.mjtObj.mjOBJ_JOINT, name)
                if joint < 0:
                    bodies = [m.body(i).name for i in range(m.nbody)]
                    raise ModelError(
                        f"MujocoPlant has no frame named {name!r}; known bodies: {bodies}"
                    )
                body = int(m.jnt_bodyid[joint])  # a URDF joint frame is its child link frame
            self._frames[name] = int(body)
        return self._frames[name]

    def _apply_inputs(self, m: Any, d: Any) -> None:
        """Control callback: write ``qfrc_applied`` from the held input at the current stage.

        An exception must not escape into MuJoCo (3.x aborts the process): it is kept and
        raised again by :meth:`_run` once MuJoCo has returned.
        """
        try:
            self._apply_inputs_unguarded(m, d)
        except BaseException as exc:  # noqa: BLE001 - re-raised by _run
            self._callback_error = exc
            d.qfrc_applied[:] = 0.0

    def _apply_inputs_unguarded(self, m: Any, d: Any) -> None:
        inp = self._input
        if inp is None or m is None:
            return
        mj = self._mj
        qfrc = self._qfrc
        qfrc[:] = 0.0
        # The rotor wrench reads only the base rate w (LOCAL in both engines) from ``v``.
        v = self._v_stage
        v[self.model.layout.base_angular_velocity] = d.qvel[self._w_adr]
        force_b, torque_b = rotor_wrench_body(
            self.mixer,
            v[self.model.layout.base_angular_velocity],
            inp.rotor_speed_rad_s,
            inp.rotor_thrust_factor,
            self.rotor_gyroscopic,
        )
        b = self._base_body
        rot = d.xmat[b].reshape(3, 3)
        mj.mj_applyFT(m, d, rot @ force_b, rot @ torque_b, d.xpos[b].copy(), b, qfrc)
        for ext in inp.external_forces:
            self._apply_external(m, d, ext, qfrc)
        qfrc[self._arm_vadr] += np.asarray(inp.arm_torque_Nm, dtype=float)
        d.qfrc_applied[:] = qfrc

    def _apply_external(self, m: Any, d: Any, ext: ExternalForce, qfrc: np.ndarray) -> None:
        body = self._frame(ext.frame)
        rot = d.xmat[body].reshape(3, 3)
        point = d.xpos[body] + rot @ np.asarray(ext.point_local_m)
        self._mj.mj_applyFT(
            m,
            d,
            np.asarray(ext.force_world_N, dtype=float),
            np.asarray(ext.torque_world_Nm, dtype=float),
            point,
            body,
            qfrc,
        )

    def _run(self, function, inp: PlantInput) -> None:
        """Call ``function(m, d)`` with the input callback installed, then remove it."""
        mj = self._mj
        for ext in inp.external_forces:  # unknown frames fail here, outside MuJoCo
            self._frame(ext.frame)
        self.mj_model.opt.gravity[:] = (0.0, 0.0, -self.model.gravity_m_s2)
        self._input = inp
        self._callback_error = None
        previous = mj.get_mjcb_control()
        mj.set_mjcb_control(self._apply_inputs)
        try:
            function(self.mj_model, self.mj_data)
        finally:
            mj.set_mjcb_control(previous)
            self._input = None
        if self._callback_error is not None:
            error, self._callback_error = self._callback_error, None
            raise error

    def _set_state(self, q: np.ndarray, v: np.ndarray) -> None:
        self.model.check_state(q, v)
        qpos, qvel = self.to_mujoco(np.asarray(q, dtype=float), np.asarray(v, dtype=float))
        d = self.mj_data
        d.qpos[:] = qpos
        d.qvel[:] = qvel
        d.time = 0.0

    # --------------------------------------------------------------------------- dynamics
    def acceleration(self, q: np.ndarray, v: np.ndarray, inp: PlantInput) -> np.ndarray:
        """``dv/dt`` in Pinocchio's layout [m/s², rad/s²] computed by MuJoCo."""
        self._set_state(q, v)
        self._run(self._mj.mj_forward, inp)
        return self._acceleration_from_mujoco(np.asarray(v, dtype=float))

    def step(self, q: np.ndarray, v: np.ndarray, inp: PlantInput, dt_s: float):
        """Advance by ``dt_s`` [s] with MuJoCo's RK4; returns new Pinocchio-layout ``(q, v)``."""
        dt_s = check_time_step(dt_s)
        q, v = check_plant_arguments(self.model, q, v, inp)
        self._set_state(q, v)
        self.mj_model.opt.timestep = float(dt_s)
        self._run(self._mj.mj_step, inp)
        q_next, v_next = self.from_mujoco(self.mj_data.qpos, self.mj_data.qvel)
        if not math.isfinite(float(q_next.dot(q_next) + v_next.dot(v_next))):
            raise IntegrationError(
                f"the MuJoCo step gave a non-finite state (q = {q_next.tolist()}, "
                f"v = {v_next.tolist()}) from q = {q.tolist()}, v = {v.tolist()}"
            )
        return q_next, v_next

    # ------------------------------------------------------------------------------ load
    @property
    def load_mass_kg(self) -> float:
        """Load mass of the MuJoCo model [kg]."""
        return float(self.mj_model.body_mass[self._load_body])

    def set_load_mass(self, mass_kg: float) -> None:
        """Change the load mass [kg] in MuJoCo and in ``self.model`` (a sphere at the tip,
        radius kept, as :meth:`QuadManipModel.set_load_mass`)."""
        mass_kg = float(mass_kg)
        if not np.isfinite(mass_kg) or mass_kg < 0.0:
            raise ParameterError(f"load mass must be finite and >= 0 kg; got {mass_kg!r}")
        self._set_mujoco_load(mass_kg)
        self.model.set_load_mass(mass_kg)

    def _set_mujoco_load(self, mass_kg: float) -> None:
        m = self.mj_model
        m.body_mass[self._load_body] = mass_kg
        m.body_inertia[self._load_body] = 0.4 * mass_kg * self._load_radius_m**2
        self._mj.mj_setConst(m, self.mj_data)

    # ----------------------------------------------------------------------------- export
    def mjcf_xml(self) -> str:
        """This plant as MJCF (MuJoCo's XML), for a MuJoCo project of your own:
        ``mujoco.MjModel.from_xml_string(plant.mjcf_xml())`` is the vehicle as flown here.
        Unlike the URDF loaded by plain MuJoCo (which welds ``base_link`` to the world: a
        fixed-base 3-DoF arm), it has the root joint (a free joint named ``root``, or the
        ball joint ``pivot``), the arm's three hinges, the current load mass [kg] and its
        inertia, gravity ``-g e3`` [m/s²] and RK4; contacts and joint limits are disabled
        (option flags), as in this plant. The rotor thrust and torques are not in it: they
        are inputs (``qfrc_applied``, see :func:`quadmanip.rotors.rotor_wrench_body`)."""
        m = self.mj_model
        body = self._spec.body(urdf_mod.LOAD_LINK)
        body.mass = float(m.body_mass[self._load_body])
        # A sphere: the diagonal inertia [kg·m²] about its centre (the URDF's full form).
        body.fullinertia = np.concatenate([m.body_inertia[self._load_body], np.zeros(3)])
        return self._spec.to_xml()

    def write_mjcf(self, path) -> None:
        """Write :meth:`mjcf_xml` to ``path`` (atomically)."""
        from ._files import atomic_write_text

        atomic_write_text(path, self.mjcf_xml())

    # ----------------------------------------------------------------------- diagnostics
    def total_mass_kg(self) -> float:
        """Total mass of the MuJoCo model [kg]."""
        return float(np.sum(self.mj_model.body_mass))

    def kinetic_energy(self, q: np.ndarray, v: np.ndarray) -> float:
        """Kinetic energy [J] computed by MuJoCo (``½ qvelᵀ M qvel``)."""
        self._set_state(q, v)
        mj, m, d = self._mj, self.mj_model, self.mj_data
        mj.mj_forward(m, d)
        m_qvel = np.zeros(m.nv)
        mj.mj_mulM(m, d, m_qvel, d.qvel)
        return float(0.5 * d.qvel @ m_qvel)

    def center_of_mass_world(self, q: np.ndarray) -> np.ndarray:
        """World position of the centre of mass [m] computed by MuJoCo."""
        self._set_state(q, np.zeros(self.model.layout.nv))
        self._mj.mj_forward(self.mj_model, self.mj_data)
        return self.mj_data.subtree_com[0].copy()
