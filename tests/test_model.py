"""QuadManipModel: layout, load mass, first moment S, Γarm forms, and input validation."""

from __future__ import annotations

import dataclasses

import numpy as np
import pinocchio as pin
import pytest

from quadmanip import (
    ArmParams,
    BodyParams,
    LoadParams,
    ModelError,
    ParameterError,
    QuadManipModel,
    RotorParams,
    StateError,
    VehicleParams,
    urdf_string,
)
from quadmanip import quaternion as quat
from quadmanip.model import MAX_LOAD_MASS_KG
from quadmanip.urdf import ARM_JOINTS, END_EFFECTOR_FRAME

N_CASES = 30


# --------------------------------------------------------------------------------- layout
@pytest.mark.parametrize("root", ["free_flyer", "pivot"])
def test_layout_matches_pinocchio_metadata(root):
    model = QuadManipModel.from_params(root=root)
    lay, pm = model.layout, model.model
    assert (lay.nq, lay.nv) == (pm.nq, pm.nv)
    for k, name in enumerate(ARM_JOINTS):
        joint = pm.joints[pm.getJointId(name)]
        assert lay.arm_joint_ids[k] == pm.getJointId(name)
        assert joint.idx_q == lay.arm_q.start + k and joint.idx_v == lay.arm_v.start + k
    root_joint = pm.joints[lay.root_joint_id]
    if root == "free_flyer":
        assert (pm.nq, pm.nv) == (10, 9)
        assert lay.base_position == slice(root_joint.idx_q, root_joint.idx_q + 3)
        assert lay.base_quat_xyzw == slice(root_joint.idx_q + 3, root_joint.idx_q + 7)
        assert lay.base_linear_velocity == slice(root_joint.idx_v, root_joint.idx_v + 3)
        assert lay.base_angular_velocity == slice(root_joint.idx_v + 3, root_joint.idx_v + 6)
    else:
        assert (pm.nq, pm.nv) == (7, 6)
        assert lay.base_quat_xyzw == slice(root_joint.idx_q, root_joint.idx_q + 4)
        assert lay.base_angular_velocity == slice(root_joint.idx_v, root_joint.idx_v + 3)


def test_layout_slices_mean_what_they_say(model, rng, unit_quaternion):
    """Position slice moves the base, quaternion slice turns it, arm slice moves the arm."""
    position, q_wxyz, angles = rng.normal(size=3), unit_quaternion(rng), rng.normal(size=3)
    q = model.configuration(position, q_wxyz, angles)
    pin.forwardKinematics(model.model, model.data, q)
    base = model.data.oMi[model.layout.root_joint_id]
    np.testing.assert_allclose(base.translation, position, atol=1e-15)
    np.testing.assert_allclose(base.rotation, quat.rotation_matrix(q_wxyz), atol=1e-14)
    np.testing.assert_allclose(model.base_quat_wxyz(q), q_wxyz, atol=1e-15)
    world = model.frame_position_world(q, END_EFFECTOR_FRAME)
    local = model.frame_position_base(angles, END_EFFECTOR_FRAME)
    np.testing.assert_allclose(world, position + quat.rotation_matrix(q_wxyz) @ local, atol=1e-14)


# ---------------------------------------------------------------------------- load mass
def test_set_load_mass_is_linear_in_mass_and_first_moment(model, rng):
    m0 = VehicleParams().mass_without_load_kg
    for _ in range(10):
        angles = rng.uniform(-np.pi, np.pi, 3)
        tip = model.frame_position_base(angles, END_EFFECTOR_FRAME)
        model.set_load_mass(0.0)
        s0 = model.arm_first_moment(angles)
        for ml in (0.05, 0.11, 0.3):
            model.set_load_mass(ml)
            assert model.load_mass_kg == ml
            assert model.total_mass_kg == pytest.approx(m0 + ml, rel=1e-14)
            assert model.arm_mass_kg == pytest.approx(m0 - 0.6 + ml, rel=1e-14)
            np.testing.assert_allclose(model.arm_first_moment(angles), s0 + ml * tip, atol=1e-15)


def test_load_inertia_follows_mass(model):
    """The load stays a sphere of the same radius: inertia about its centre ∝ mass."""
    tip = model.layout.arm_joint_ids[2]
    model.set_load_mass(0.0)
    bare = model.model.inertias[tip].copy()
    model.set_load_mass(0.2)
    loaded = model.model.inertias[tip]
    placement = model.model.frames[model.load_frame_id].placement
    sphere = pin.Inertia(
        0.2, np.zeros(3), np.eye(3) * 0.4 * 0.2 * VehicleParams().load.radius_m ** 2
    )
    expected = bare + placement.act(sphere)
    np.testing.assert_allclose(loaded.matrix(), expected.matrix(), atol=1e-15)


def test_copy_keeps_its_own_load(model):
    angles = np.array([0.3, 1.0, 0.5])
    original_s = model.arm_first_moment(angles)
    other = model.copy()
    other.set_load_mass(0.0)
    assert model.load_mass_kg == pytest.approx(0.11)
    assert model.total_mass_kg == pytest.approx(0.79, rel=1e-14)
    np.testing.assert_allclose(model.arm_first_moment(angles), original_s, atol=1e-16)
    assert other.total_mass_kg == pytest.approx(0.68, rel=1e-14)
    model.set_load_mass(0.5)
    assert other.load_mass_kg == 0.0 and other.total_mass_kg == pytest.approx(0.68, rel=1e-14)


@pytest.mark.parametrize("bad", [-0.01, float("nan"), float("inf")])
def test_bad_load_mass(model, bad):
    with pytest.raises(ParameterError, match="load mass"):
        model.set_load_mass(bad)


# ---------------------------------------------------------------- Γarm (README, difference 3)
def _rigid_arm_base_acceleration(model: QuadManipModel, q: np.ndarray, tau_base: np.ndarray):
    """Base acceleration with the arm held rigid (joint accelerations 0), base at rest:
    the base block of ``M a = tau - h`` with the arm rows of ``a`` set to zero."""
    lay = model.layout
    mass = pin.crba(model.model, model.data, q)
    mass = np.triu(mass) + np.triu(mass, 1).T
    h = pin.nonLinearEffects(model.model, model.data, q, np.zeros(lay.nv))
    base = slice(0, lay.arm_v.start)
    return np.linalg.solve(mass[base, base], tau_base - h[base])


def test_free_flight_form_cancels_on_free_flyer(model, rng, unit_quaternion):
    lay = model.layout
    worst = 0.0
    for _ in range(N_CASES):
        model.set_load_mass(rng.uniform(0.0, 0.3))
        angles = rng.uniform(-np.pi, np.pi, 3)
        thrust = rng.uniform(2.0, 11.5)
        q = model.configuration(rng.normal(size=3), unit_quaternion(rng), angles)
        tau = np.zeros(lay.arm_v.start)
        tau[lay.base_force] = (0.0, 0.0, thrust)
        tau[lay.base_torque] = -model.gamma_arm(angles, thrust_N=thrust)
        acc = _rigid_arm_base_acceleration(model, q, tau)
        worst = max(worst, np.max(np.abs(acc[lay.base_angular_velocity])))
        # without the compensation the base does turn (the test can fail)
        tau[lay.base_torque] = 0.0
        acc0 = _rigid_arm_base_acceleration(model, q, tau)
        s = model.arm_first_moment(angles)
        if np.hypot(s[0], s[1]) > 1e-3:
            assert np.max(np.abs(acc0[lay.base_angular_velocity])) > 0.1
    assert worst <= 1e-9, f"largest base angular acceleration {worst:.3e} rad/s²"


def test_pivot_form_cancels_on_pivot_plant(pivot_model, rng, unit_quaternion):
    model, lay = pivot_model, pivot_model.layout
    worst = 0.0
    for _ in range(N_CASES):
        model.set_load_mass(rng.uniform(0.0, 0.3))
        angles = rng.uniform(-np.pi, np.pi, 3)
        q_wxyz = unit_quaternion(rng)
        q = model.configuration(quat_wxyz=q_wxyz, arm_angles_rad=angles)
        tau = -model.gamma_arm(angles, quat_wxyz=q_wxyz, form="pivot")
        acc = _rigid_arm_base_acceleration(model, q, tau)
        worst = max(worst, np.max(np.abs(acc[lay.base_angular_velocity])))
    assert worst <= 1e-9, f"largest base angular acceleration {worst:.3e} rad/s²"


def test_pivot_form_does_not_cancel_in_free_flight(model):
    """Evidence for the README's difference 3: eq. (9)'s gravity form is wrong for a flying base."""
    lay = model.layout
    angles = np.array([np.pi / 2, np.pi / 2, 0.0])  # arm horizontal along +y_b
    thrust = model.total_mass_kg * model.gravity_m_s2
    level = model.configuration(quat_wxyz=quat.IDENTITY_WXYZ, arm_angles_rad=angles)
    tau = np.zeros(lay.arm_v.start)
    tau[lay.base_force] = (0.0, 0.0, thrust)
    # level at hover the two forms agree
    np.testing.assert_allclose(
        model.gamma_arm(angles, thrust_N=thrust),
        model.gamma_arm(angles, quat_wxyz=quat.IDENTITY_WXYZ, form="pivot"),
        atol=1e-15,
    )
    tau[lay.base_torque] = -model.gamma_arm(angles, quat_wxyz=quat.IDENTITY_WXYZ, form="pivot")
    acc = _rigid_arm_base_acceleration(model, level, tau)
    assert np.max(np.abs(acc[lay.base_angular_velocity])) <= 1e-9
    errors = []
    for tilt in (0.1, 0.3, 0.5):
        q_wxyz = quat.from_axis_angle(np.array([1.0, 0.0, 0.0]), tilt)  # roll: arm tips down
        q = model.configuration(quat_wxyz=q_wxyz, arm_angles_rad=angles)
        tau[lay.base_torque] = -model.gamma_arm(angles, quat_wxyz=q_wxyz, form="pivot")
        acc = _rigid_arm_base_acceleration(model, q, tau)
        errors.append(np.linalg.norm(acc[lay.base_angular_velocity]))
    print("pivot form on the free flyer, |dw/dt| [rad/s²] at tilt 0.1/0.3/0.5 rad:", errors)
    assert min(errors) > 0.1, f"pivot form should leave a clear angular acceleration: {errors}"
    assert errors[0] < errors[1] < errors[2]


def test_gamma_arm_rejects_missing_arguments(model):
    with pytest.raises(ParameterError, match="thrust_N"):
        model.gamma_arm(np.zeros(3))
    with pytest.raises(ParameterError, match="quat_wxyz"):
        model.gamma_arm(np.zeros(3), form="pivot")
    with pytest.raises(ParameterError, match="free_flight"):
        model.gamma_arm(np.zeros(3), thrust_N=1.0, form="nope")


# ------------------------------------------------------------------------- bad URDFs
def _default_xml() -> str:
    return urdf_string(VehicleParams())


def test_urdf_without_arm_joints():
    xml = _default_xml()
    for name in ARM_JOINTS:
        xml = xml.replace(f'name="{name}"', f'name="x_{name}"')
    with pytest.raises(ModelError, match="arm_yaw"):
        QuadManipModel(xml)


def test_urdf_missing_elbow_joint():
    xml = _default_xml().replace('name="arm_elbow"', 'name="elbow"')
    with pytest.raises(ModelError, match="arm_elbow"):
        QuadManipModel(xml)


def test_urdf_without_end_effector_frame():
    xml = _default_xml().replace('"end_effector"', '"tool"')
    with pytest.raises(ModelError, match="end_effector"):
        QuadManipModel(xml)


def test_urdf_with_prismatic_arm_joint():
    xml = _default_xml().replace(
        '<joint name="arm_shoulder" type="revolute">',
        '<joint name="arm_shoulder" type="prismatic">',
    )
    assert "prismatic" in xml
    with pytest.raises(ModelError, match="arm_shoulder.*revolute"):
        QuadManipModel(xml)


def test_malformed_urdf():
    xml = _default_xml()
    with pytest.raises(ModelError, match="URDF"):
        QuadManipModel(xml[: len(xml) // 2])


def test_missing_urdf_file(tmp_path):
    with pytest.raises(ModelError, match="does not exist"):
        QuadManipModel.from_urdf(tmp_path / "none.urdf")


def test_bad_root():
    with pytest.raises(ParameterError, match="free_flyer"):
        QuadManipModel.from_params(root="hinge")


# ------------------------------------------------------------------------- bad states
@pytest.mark.parametrize(
    "bad", [(0.0, 0.0, 0.0, 0.0), (1.0, 0.2, 0.0, 0.0), (0.5, 0.5, 0.5, 0.0)], ids=str
)
def test_non_unit_quaternion_rejected(model, bad):
    with pytest.raises(StateError, match="unit quaternion"):
        model.configuration(quat_wxyz=bad)
    q = model.configuration()
    q[model.layout.base_quat_xyzw] = quat.pinocchio_xyzw_from_wxyz(np.array(bad))
    with pytest.raises(StateError, match="unit quaternion"):
        model.check_state(q, np.zeros(model.layout.nv))


def test_bad_state_shapes_and_values(model):
    q, v = model.configuration(), np.zeros(model.layout.nv)
    with pytest.raises(StateError, match="shapes"):
        model.check_state(q[:-1], v)
    v[0] = np.nan
    with pytest.raises(StateError, match="finite"):
        model.check_state(q, v)
    with pytest.raises(StateError, match="arm angles"):
        model.configuration(arm_angles_rad=(0.0, 1.0))


# ------------------------------------------------------------------ frozen parameters
@pytest.mark.parametrize(
    "build, field",
    [
        (lambda: BodyParams(mass_kg=0.0), "mass_kg"),
        (lambda: BodyParams(mass_kg=-0.6), "mass_kg"),
        (lambda: BodyParams(inertia_kgm2=(1e-3, 1e-3, 5e-3)), "triangle"),
        (lambda: BodyParams(inertia_kgm2=(0.0, 1e-3, 1e-3)), "inertia_kgm2"),
        (lambda: BodyParams(inertia_kgm2=(-1e-3, 1e-3, 1e-3)), "inertia_kgm2"),
        (lambda: ArmParams(link2_mass_kg=0.0), "link2_mass_kg"),
        (lambda: ArmParams(link3_mass_kg=-0.02), "link3_mass_kg"),
        (lambda: ArmParams(yaw_servo_mass_kg=0.0), "yaw_servo_mass_kg"),
        (lambda: ArmParams(link2_com_m=0.08), "link2_com_m"),
        (lambda: LoadParams(mass_kg=-0.1), "mass_kg"),
        (lambda: RotorParams(thrust_coefficient_N_s2=0.0), "thrust_coefficient"),
        (lambda: RotorParams(max_speed_rad_s=float("nan")), "max_speed"),
        (lambda: VehicleParams().with_load_mass(-1.0), "mass_kg"),
    ],
)
def test_parameters_reject_non_physical_values(build, field):
    with pytest.raises(ParameterError, match=field):
        build()


def test_parameters_are_frozen_and_accept_zero_load():
    params = VehicleParams()
    with pytest.raises(dataclasses.FrozenInstanceError):
        params.body.mass_kg = 1.0  # type: ignore[misc]
    assert LoadParams(mass_kg=0.0).mass_kg == 0.0
    assert params.total_mass_kg == pytest.approx(0.79)


# --------------------------------------------------------- wrong-typed API arguments
@pytest.mark.parametrize(
    "bad",
    [
        "abc",
        "0.1",
        None,
        True,
        [0.1],
        (0.1,),
        np.array([0.1, 0.2]),
        {},
        1e300,
        10**400,
        -1,
        MAX_LOAD_MASS_KG * 1.01,
    ],
    ids=repr,
)
def test_set_load_mass_refuses_what_is_not_a_mass(model, bad):
    before = (model.load_mass_kg, model.total_mass_kg)
    with pytest.raises(ParameterError, match=r"load mass must be a number in \[0, 1000\] kg; got"):
        model.set_load_mass(bad)
    assert (model.load_mass_kg, model.total_mass_kg) == before  # nothing half-changed


@pytest.mark.parametrize("good", [0, 2, 0.25, np.float32(0.25), np.float64(0.25), np.array(0.25)])
def test_set_load_mass_accepts_real_numbers_of_any_numeric_type(model, good):
    model.set_load_mass(good)
    assert model.load_mass_kg == pytest.approx(float(good)) and type(model.load_mass_kg) is float


def test_as_state_converts_array_likes_and_refuses_the_rest(model):
    q, v = model.configuration((0.0, 0.0, 1.0)), np.zeros(model.layout.nv)
    q2, v2 = model.as_state(list(q), tuple(v.astype(int)))
    assert q2.dtype == v2.dtype == np.float64 and np.array_equal(q2, q) and np.array_equal(v2, v)
    assert model.as_state(q, v)[0] is q  # the hot path does not copy
    for bad_q, bad_v, needle in [
        (["a"] * model.layout.nq, v, "q and v must be arrays of shapes"),
        (q, None, r"v must be .*got None"),
        (q, [True] * model.layout.nv, "real numbers"),
        (q, np.zeros((model.layout.nv, 1)), r"shape \(9, 1\)"),
        (q, "0" * model.layout.nv, "str"),
        (q, np.r_[v[:-1], np.inf], r"finite.*v\[arm_v\]"),
    ]:
        with pytest.raises(StateError, match=needle):
            model.check_state(bad_q, bad_v)


# -------------------------------------------------------------- URDF <inertial> elements
_LOAD_INERTIAL = (
    '<mass value="0.11"/>\n      <inertia ixx="9.9e-06" ixy="0.0" ixz="0.0" iyy="9.9e-06" '
    'iyz="0.0" izz="9.9e-06"/>'
)


@pytest.mark.parametrize(
    ("edit", "needle"),
    [
        (('<mass value="0.11"/>', ""), r"'load'.*has no <mass value=\.\.\.>"),
        (('<mass value="0.11"/>', "<mass/>"), r"'load'.*has no <mass value"),
        (('<mass value="0.11"/>', '<mass value="abc"/>'), r"'load'.*mass value = 'abc'"),
        (('<mass value="0.11"/>', '<mass value="nan"/>'), r"'load'.*mass value = 'nan'"),
        (('<mass value="0.11"/>', '<mass value="-0.11"/>'), r"'load'.*mass -0.11 kg.*>= 0 kg"),
        ((_LOAD_INERTIAL.split("\n")[1].strip(), ""), r"'load'.*has no <inertia>"),
        (('iyz="0.0" izz="9.9e-06"', 'iyz="0.0"'), r"'load'.*lacks \['izz'\]"),
        (('ixx="9.9e-06" ixy', 'ixx="-9.9e-06" ixy'), r"'load'.*principal moments.*-9.9e-06"),
    ],
    ids=[
        "no_mass",
        "mass_without_value",
        "mass_abc",
        "mass_nan",
        "negative_mass",
        "no_inertia",
        "no_izz",
        "negative_moment",
    ],
)
def test_urdf_load_inertial_that_is_missing_or_wrong(edit, needle, capfd):
    xml = urdf_string(VehicleParams())
    start = xml.index('<link name="load">')
    assert _LOAD_INERTIAL in xml[start:] and edit[0] in xml[start:]
    bad = xml[:start] + xml[start:].replace(edit[0], edit[1], 1)
    with pytest.raises(ModelError, match=needle) as exc:
        QuadManipModel(bad)
    assert "load_joint" in str(exc.value) and "\n" not in str(exc.value)
    assert capfd.readouterr().err == ""  # refused before Pinocchio's parser prints anything


def test_urdf_inertial_origin_must_be_three_numbers():
    xml = urdf_string(VehicleParams())
    start = xml.index('<link name="load">')
    bad = xml[:start] + xml[start:].replace('xyz="0.0 0.0 0.0"', 'xyz="0 0"', 1)
    with pytest.raises(ModelError, match=r"'load'.*origin xyz = '0 0'.*3 finite"):
        QuadManipModel(bad)
    with pytest.raises(ModelError, match="XML text"):
        QuadManipModel(b"<robot/>")


def test_model_methods_refuse_wrong_types_with_state_or_parameter_errors(model):
    q = model.configuration((0.0, 0.0, 1.0))
    cases = [
        (lambda: model.configuration("abc"), StateError, "base position"),
        (lambda: model.configuration((0, 0, 1), "abcd"), StateError, "base quaternion"),
        (lambda: model.arm_first_moment("abc"), StateError, "arm angles"),
        (lambda: model.arm_first_moment([1.0, 2.0]), StateError, r"arm angles.*shape \(2,\)"),
        (lambda: model.gamma_arm([0, 0, 0], thrust_N="x"), StateError, "thrust_N"),
        (lambda: model.frame_position_world(q, 5), ModelError, "no frame named 5"),
        (lambda: model.arm_gravity_torque(q[:3]), StateError, r"shape \(10,\)"),
        (lambda: model.arm_inertia(None), StateError, "q"),
        (lambda: model.hover_rotor_speed_sq("a"), ParameterError, "thrust_coefficient"),
        (lambda: model.hover_rotor_speed_sq(0.0), ParameterError, "> 0"),
        (lambda: setattr(model, "gravity_m_s2", "x"), ParameterError, "gravity"),
        (lambda: QuadManipModel.from_urdf(123), ModelError, "str or Path"),
    ]
    for call, error, needle in cases:
        with pytest.raises(error, match=needle):
            call()
    assert np.allclose(model.frame_position_world(list(q), "base_link"), (0.0, 0.0, 1.0))


def test_model_construction_refuses_what_is_not_a_urdf_or_parameters(model, capfd):
    with pytest.raises(ParameterError, match="params must be a VehicleParams"):
        QuadManipModel.from_params("x")
    with pytest.raises(ModelError, match=r"could not be parsed.*<robot name=\.\.\.>"):
        QuadManipModel("<robot/>")
    with pytest.raises(ModelError, match="could not be parsed as XML"):
        QuadManipModel("<robot name='r'>")
    assert capfd.readouterr().err == ""  # refused before Pinocchio's parser prints
    with pytest.raises(StateError, match="quat_wxyz"):
        model.gamma_arm([0.0, 0.0, 0.0], quat_wxyz="abcd", form="pivot")


def test_from_params_hands_out_independent_copies_of_one_parse():
    """from_params parses a design once per process and hands out copies: each is the
    parsed model (the same inertias, masses, limits and dynamics), and changing one (its
    load, its Pinocchio inertias) changes no other, nor the next from_params."""
    import pinocchio as pin

    params = VehicleParams()
    fresh = QuadManipModel._build(params, "free_flyer")
    a, b = QuadManipModel.from_params(params), QuadManipModel.from_params(params)
    assert a.model is not b.model and a.data is not b.data
    rng = np.random.default_rng(2)
    q = pin.randomConfiguration(fresh.model, -np.ones(fresh.model.nq), np.ones(fresh.model.nq))
    v, tau = rng.normal(size=fresh.model.nv), rng.normal(size=fresh.model.nv)
    expected = pin.aba(fresh.model, fresh.data, q, v, tau).copy()
    assert np.array_equal(pin.aba(a.model, a.data, q, v, tau), expected)
    a.set_load_mass(0.5)
    a.model.inertias[1] = pin.Inertia.Random()
    assert b.load_mass_kg == fresh.load_mass_kg and b.total_mass_kg == fresh.total_mass_kg
    assert np.array_equal(pin.aba(b.model, b.data, q, v, tau), expected)
    c = QuadManipModel.from_params(params)
    assert c.load_mass_kg == fresh.load_mass_kg
    assert np.array_equal(pin.aba(c.model, c.data, q, v, tau), expected)
    assert not np.array_equal(pin.aba(a.model, a.data, q, v, tau), expected)
    pivot = QuadManipModel.from_params(params, root="pivot")
    assert pivot.root == "pivot" and pivot.model.nq == 7
