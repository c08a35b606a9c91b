"""Bad input is refused with a specific quadmanip error naming the value and what is accepted.

Complements test_model.py (URDF structure from XML text, frozen parameters),
test_scenario.py (scenario values from dicts) and test_results.py (atomic saves): here the
same failures arrive through files, the plants' step, the closed loop, the runner and the
output folder.
"""

from __future__ import annotations

import inspect
import math
import re
from pathlib import Path

import numpy as np
import pytest

from quadmanip import (
    ArmParams,
    AttitudeGains,
    BodyParams,
    IntegrationError,
    LoadParams,
    ModelError,
    OutputError,
    ParameterError,
    Plant,
    PlantInput,
    QuadmanipError,
    QuadManipModel,
    RotorParams,
    ScenarioError,
    StateError,
    VehicleParams,
    simulate_batch,
)
from quadmanip.control.certifier import certify_gains
from quadmanip.control.position import AxisGains, PositionGains
from quadmanip.mujoco_plant import MujocoPlant
from quadmanip.outputs import check_output_dir, write_run_outputs
from quadmanip.plant import MAX_STEP_S
from quadmanip.results import SimulationResult
from quadmanip.scenario import LoadMassChange, Scenario, load_scenario
from quadmanip.simulation import (
    CERTIFIED_LOAD_RANGE_KG,
    ControllerConfig,
    build_closed_loop,
    simulate,
)
from quadmanip.urdf import urdf_string

_LINK2_INERTIAL = (
    '<mass value="0.03"/>\n      <inertia ixx="1.252e-05" ixy="0.0" ixz="0.0" '
    'iyy="1.252e-05" iyz="0.0" izz="5.4e-07"/>'
)


def _short(**changes) -> Scenario:
    base = {"name": "short", "duration_s": 0.2, "estimate_load": False}
    return Scenario(**{**base, **changes})


# ------------------------------------------------------------------------- URDF files
@pytest.fixture(scope="module")
def urdf_xml() -> str:
    xml = urdf_string(VehicleParams())
    assert _LINK2_INERTIAL in xml
    return xml


def test_urdf_files_that_are_not_urdf(tmp_path, urdf_xml):
    half = tmp_path / "half.urdf"
    half.write_text(urdf_xml[: len(urdf_xml) // 2])
    with pytest.raises(ModelError, match="could not be parsed"):
        QuadManipModel.from_urdf(half)
    empty = tmp_path / "empty.urdf"
    empty.write_text("")
    with pytest.raises(ModelError, match="could not be parsed"):
        QuadManipModel.from_urdf(empty)
    binary = tmp_path / "binary.urdf"
    binary.write_bytes(b"\xff\xfe\x00\x01")
    with pytest.raises(ModelError, match=r"binary.urdf.*cannot be read as UTF-8"):
        QuadManipModel.from_urdf(binary)
    with pytest.raises(ModelError, match="is not a file"):
        QuadManipModel.from_urdf(tmp_path)


@pytest.mark.parametrize(
    ("edit", "needle"),
    [
        (('name="arm_elbow"', 'name="forearm"'), "arm_elbow"),
        (('"end_effector"', '"gripper"'), "end_effector"),
        (
            ('<joint name="arm_yaw" type="revolute">', '<joint name="arm_yaw" type="continuous">'),
            "arm_yaw.*revolute.*RUBZ",
        ),
        (
            ('<joint name="arm_yaw" type="revolute">', '<joint name="arm_yaw" type="fixed">'),
            "no joint named 'arm_yaw'",
        ),
        (
            ('<joint name="arm_elbow" type="revolute">', '<joint name="arm_elbow" type="planar">'),
            "arm_elbow.*revolute.*Planar",
        ),
    ],
    ids=["no_elbow", "no_end_effector", "continuous_yaw", "fixed_yaw", "planar_elbow"],
)
def test_urdf_file_with_the_wrong_structure(tmp_path, urdf_xml, edit, needle):
    assert edit[0] in urdf_xml
    path = tmp_path / "variant.urdf"
    path.write_text(urdf_xml.replace(*edit))
    with pytest.raises(ModelError, match=needle):
        QuadManipModel.from_urdf(path)


@pytest.mark.parametrize(
    ("inertial", "needle"),
    [
        (_LINK2_INERTIAL.replace('"0.03"', '"0.0"'), r"mass 0.0"),
        (_LINK2_INERTIAL.replace('"0.03"', '"-0.03"'), r"mass -0.03"),
        (_LINK2_INERTIAL.replace('ixx="1.252e-05"', 'ixx="-1.252e-05"'), r"-1.252e-05"),
        (_LINK2_INERTIAL.replace('ixy="0.0"', 'ixy="5e-05"'), "positive definite"),
        (
            _LINK2_INERTIAL.replace('ixx="1.252e-05"', 'ixx="1e-07"')
            .replace('iyy="1.252e-05"', 'iyy="1e-07"')
            .replace('izz="5.4e-07"', 'izz="1e-04"'),
            "triangle inequality",
        ),
    ],
    ids=["zero_mass", "negative_mass", "negative_moment", "not_positive_definite", "triangle"],
)
def test_urdf_with_a_non_physical_inertia(urdf_xml, inertial, needle):
    with pytest.raises(ModelError, match=needle) as exc:
        QuadManipModel(urdf_xml.replace(_LINK2_INERTIAL, inertial))
    assert "arm_shoulder" in str(exc.value)  # the joint that carries arm_link2


# ------------------------------------------------------------------------- parameters
@pytest.mark.parametrize(
    ("build", "needle"),
    [
        (lambda: BodyParams(mass_kg=math.inf), "mass_kg.*inf"),
        (lambda: BodyParams(inertia_kgm2=(2.5e-3, math.nan, 4.5e-3)), "inertia_kgm2.*nan"),
        (lambda: BodyParams(inertia_kgm2=(2.5e-3, 2.5e-3)), "3 components"),
        (lambda: ArmParams(link_radius_m=0.0), "link_radius_m.*> 0"),
        (lambda: ArmParams(joint_limits_rad=((1.0, -1.0), (0, 1), (0, 1))), "lower < upper"),
        (lambda: LoadParams(radius_m=-0.01), "radius_m"),
        (lambda: RotorParams(arm_length_m=-0.141), "arm_length_m"),
        (lambda: RotorParams(motor_time_constant_s=0.0), "motor_time_constant_s"),
        (lambda: VehicleParams(body=None), r"VehicleParams.body must be a BodyParams; got None"),
        (lambda: VehicleParams(rotors=BodyParams()), "VehicleParams.rotors must be a RotorParams"),
        (lambda: VehicleParams(name=""), "VehicleParams.name"),
    ],
)
def test_parameters_refuse_non_physical_or_malformed_values(build, needle):
    with pytest.raises(ParameterError, match=needle):
        build()


@pytest.mark.parametrize(
    ("build", "needle"),
    [
        (lambda: AttitudeGains(lambda_=(math.nan, 0.015, 0.025)), r"lambda_.*nan"),
        (lambda: AttitudeGains(rho=(math.inf, 1.0, 1.0)), r"rho.*inf"),
        (lambda: AttitudeGains(outer_limit_Nm=(0.4, 0.4, -0.1)), r"outer_limit_Nm"),
        (lambda: AxisGains(math.nan, 0.35, 0.3, 2.0), r"a1.*nan"),
        (lambda: AxisGains(0.8, 0.35, 0.3, math.inf), r"accel_limit_m_s2.*inf"),
        (lambda: PositionGains(x=(0.8, 0.35, 0.3, 2.0)), r"PositionGains.x must be an AxisGains"),
        (lambda: ControllerConfig(attitude="fast"), r"attitude must be a AttitudeGains"),
        (lambda: ControllerConfig(gamma_arm_feedforward=1), r"gamma_arm_feedforward"),
        (lambda: ControllerConfig(motor_time_constant_s=math.nan), r"motor_time_constant_s"),
        (lambda: ControllerConfig(certified_load_range_kg=(0.2, 0.1)), r"0 <= min <= max"),
        (lambda: ControllerConfig(certified_load_range_kg=(0.0, math.inf)), r"inf"),
    ],
)
def test_gains_refuse_nan_inf_and_wrong_types(build, needle):
    with pytest.raises(ParameterError, match=needle):
        build()


# -------------------------------------------------------------------- states and steps
@pytest.fixture(scope="module")
def plants():
    model = QuadManipModel.from_params()
    return model, (Plant(model), Plant(model, integrator="semi_implicit_euler"), MujocoPlant(model))


def _bad_states(model):
    lay = model.layout
    q, v = model.configuration((0.0, 0.0, 1.0)), np.zeros(lay.nv)
    nan_q = q.copy()
    nan_q[lay.base_position] = (0.0, math.nan, 1.0)
    inf_v = v.copy()
    inf_v[lay.arm_v] = (0.0, math.inf, 0.0)
    long_quat = q.copy()
    long_quat[lay.base_quat_xyzw] *= 1.01
    zero_quat = q.copy()
    zero_quat[lay.base_quat_xyzw] = 0.0
    return {
        "nan_position": (nan_q, v, "finite"),
        "inf_arm_rate": (q, inf_v, "finite"),
        "non_unit_quaternion": (long_quat, v, "unit quaternion.*1.01"),
        "zero_quaternion": (zero_quat, v, "unit quaternion.*norm 0"),
        "short_q": (q[:-1], v, r"shapes \(10,\) and \(9,\)"),
    }


@pytest.mark.parametrize(
    "case", ["nan_position", "inf_arm_rate", "non_unit_quaternion", "zero_quaternion", "short_q"]
)
def test_plant_step_refuses_a_bad_state(plants, case):
    model, engines = plants
    q, v, needle = _bad_states(model)[case]
    inp = PlantInput(np.full(4, 500.0))
    for plant in engines:
        with pytest.raises(StateError, match=needle):
            plant.step(q, v, inp, 1e-3)


@pytest.mark.parametrize(
    ("make_input", "needle"),
    [
        (lambda: PlantInput(np.array([500.0, math.nan, 500.0, 500.0])), "rotor_speed_rad_s.*nan"),
        (lambda: PlantInput(np.full(3, 500.0)), r"rotor_speed_rad_s must be .*shape \(4,\)"),
        (
            lambda: PlantInput(np.full(4, 500.0), np.array([0.0, math.inf, 0.0])),
            "arm_torque_Nm.*inf",
        ),
        (
            lambda: PlantInput(
                np.full(4, 500.0), rotor_thrust_factor=np.array([1.0, math.nan, 1, 1])
            ),
            "rotor_thrust_factor.*nan",
        ),
    ],
    ids=["nan_speed", "three_speeds", "inf_arm_torque", "nan_fault_factor"],
)
def test_plant_step_refuses_a_bad_input(plants, make_input, needle):
    model, engines = plants
    q, v = model.configuration((0.0, 0.0, 1.0)), np.zeros(model.layout.nv)
    for plant in engines:
        with pytest.raises(StateError, match=needle):
            plant.step(q, v, make_input(), 1e-3)


@pytest.mark.parametrize("dt", [0.0, -1e-3, MAX_STEP_S * 1.01, 0.1, math.nan, math.inf])
def test_plant_step_refuses_a_bad_time_step(plants, dt):
    model, engines = plants
    q, v = model.configuration((0.0, 0.0, 1.0)), np.zeros(model.layout.nv)
    for plant in engines:
        with pytest.raises(IntegrationError, match=rf"\(0, {MAX_STEP_S}\] s; got {dt!r}"):
            plant.step(q, v, PlantInput(np.full(4, 500.0)), dt)


def test_plant_step_accepts_the_largest_step_and_good_states(plants):
    model, engines = plants
    q, v = model.configuration((0.0, 0.0, 1.0)), np.zeros(model.layout.nv)
    for plant in engines:
        q1, v1 = plant.step(q, v, PlantInput(np.full(4, 500.0)), MAX_STEP_S)
        assert np.all(np.isfinite(q1)) and np.all(np.isfinite(v1))


class _Stepping:
    """A plant of yours by its interface (step, set_load_mass, model, rotors), its model and
    rotors given."""

    def __init__(self, model, rotors) -> None:
        self.model, self.rotors = model, rotors

    def step(self, q, v, plant_input, dt_s):
        return q, v

    def set_load_mass(self, mass_kg):
        pass


def test_a_loop_refuses_bad_parts_naming_them():
    """A loop's parts are checked where it is built or flown, before any step: the value
    and what is accepted named, nothing flown."""
    from quadmanip import ClosedLoop
    from quadmanip.errors import InterfaceError

    loop = build_closed_loop(_short())
    with pytest.raises(ParameterError, match=r"allocation must be one of .*got 'fast'"):
        ClosedLoop(loop.plant, loop.controller, allocation="fast")
    with pytest.raises(ParameterError, match=r"motor_lag must be None or a time constant > 0 s; "
                                             r"got -0.01"):
        ClosedLoop(loop.plant, loop.controller, motor_lag=-0.01)
    model = loop.plant.model
    with pytest.raises(InterfaceError, match=r"_Stepping.model must be a "
                                             r"quadmanip.QuadManipModel .* got str"):
        ClosedLoop(_Stepping("a model", loop.plant.rotors), loop.controller)
    with pytest.raises(InterfaceError, match=r"_Stepping.rotors must be a "
                                             r"quadmanip.params.RotorParams .* got dict"):
        ClosedLoop(_Stepping(model, {"b": 1e-5}), loop.controller)
    changed = ClosedLoop(_Stepping(model, loop.plant.rotors), loop.controller)
    changed.plant.rotors = None  # changed after the loop was built: refused before flying
    with pytest.raises(InterfaceError, match=r"_Stepping.rotors must be .* got NoneType"):
        simulate_batch([_short()], loops=[changed])


# ----------------------------------------------------------------- scenarios and runner
@pytest.mark.parametrize(
    ("text", "needle"),
    [
        ("dt_s = nan\n", "dt_s = nan"),
        ("dt_s = 0.0\n", "dt_s = 0.0"),
        ("dt_s = 0.05\n", r"dt_s = 0.05.*\(0, 0.02\]"),
        ("pd_world_m = [0.0, inf, 1.0]\n", r"pd_world_m\[1\] = inf"),
        ("load_mass_true_kg = -inf\n", "load_mass_true_kg = -inf"),
        ("[initial]\nquat_wxyz = [1.0, 0.0, 0.0, 0.1]\n", r"\[1.0, 0.0, 0.0, 0.1\].*unit"),
        ("[initial]\nquat_wxyz = [0.0, 0.0, 0.0, 0.0]\n", r"unit quaternion \(norm 0\)"),
        ("[initial]\nangular_velocity_body_rad_s = [0.0, nan, 0.0]\n", "nan"),
        ("[noise]\nrate_std_rad_s = inf\n", "rate_std_rad_s = inf"),
        ("[[arm_targets]]\ntime_s = 1.0\nangles_deg = [0.0, 200.0, 0.0]\n", r"200.*\[-150"),
        ("[[load_mass_changes]]\ntime_s = 1.0\nmass_kg = nan\n", "mass_kg = nan"),
    ],
)
def test_bad_values_in_a_toml_file(tmp_path, text, needle):
    path = tmp_path / "bad.toml"
    path.write_text('base = "paper"\n' + text)
    with pytest.raises(ScenarioError, match=needle) as exc:
        load_scenario(path)
    assert "bad.toml" in str(exc.value)
    with pytest.raises(ScenarioError):
        simulate(path)


def test_simulate_refuses_what_is_not_a_scenario():
    with pytest.raises(ScenarioError, match="scenario = 3 is not accepted; expected a Scenario"):
        simulate(3)
    with pytest.raises(ScenarioError, match="built-in scenarios"):
        simulate("no_such_scenario")
    with pytest.raises(ParameterError, match="sample_period_s"):
        simulate(_short(), sample_period_s=-1.0)
    with pytest.raises(ParameterError, match="config must be a ControllerConfig"):
        build_closed_loop(_short(), config={"attitude": None})


def test_arm_targets_outside_the_vehicles_joint_limits():
    # within the default limits (the scenario accepts it) but not within this arm's
    narrow = VehicleParams(arm=ArmParams(joint_limits_rad=((-1.0, 1.0), (-1.0, 1.0), (-1, 1))))
    paper = load_scenario("paper")
    with pytest.raises(ScenarioError, match=r"arm_targets\[1\].angles_rad\[0\].*\[-1, 1\] rad"):
        build_closed_loop(paper, narrow)
    with pytest.raises(ScenarioError, match="outside the joint limits"):
        simulate(paper, narrow)
    # a batch is checked whole before any vehicle flies (the second one is refused)
    still = paper.replace(name="still", arm_targets=(), duration_s=2.0, estimate_load=False,
                          disturbances=())
    with pytest.raises(ScenarioError, match=r"arm_targets\[1\].angles_rad\[0\].*\[-1, 1\] rad"):
        simulate_batch([still, paper], params=narrow)
    assert simulate_batch([still], params=narrow)[0].all_finite()


# ---------------------------------------------------------------- certified load range
def test_certified_range_is_the_certifiers_default():
    default = inspect.signature(certify_gains).parameters["load_mass_range_kg"].default
    assert CERTIFIED_LOAD_RANGE_KG == tuple(default)
    assert ControllerConfig().certified_load_range_kg == CERTIFIED_LOAD_RANGE_KG
    cert = certify_gains(QuadManipModel.from_params(), load_mass_range_kg=(0.0, 0.2))
    assert not cert.passed, "a heavier load than the range must break a condition"


@pytest.mark.parametrize(
    ("changes", "where", "value"),
    [
        ({"load_mass_true_kg": 0.2}, "Scenario.load_mass_true_kg", "0.2"),
        ({"load_mass_estimate_initial_kg": 0.15}, "load_mass_estimate_initial_kg", "0.15"),
        (
            {"load_mass_changes": (LoadMassChange(0.1, 0.3),)},
            r"load_mass_changes\[0\].mass_kg",
            "0.3",
        ),
    ],
)
def test_loads_outside_the_certified_range_are_refused(changes, where, value):
    sc = _short(**changes)
    with pytest.raises(ScenarioError, match=rf"{where} = {value} kg.*\[0, 0.11\] kg") as exc:
        simulate(sc)
    assert "certified_load_range_kg" in str(exc.value)
    # a wider certified range (or none) lets it run
    wider = ControllerConfig(certified_load_range_kg=(0.0, 0.3))
    assert simulate(sc, config=wider).n_samples == sc.n_samples
    build_closed_loop(sc, config=ControllerConfig(certified_load_range_kg=None))


def test_paper_and_fault_scenarios_are_within_the_certified_range():
    for name in ("paper", "paper_load_drop", "paper_load_grasp"):
        build_closed_loop(load_scenario(name))


# ------------------------------------------------------------------------ output paths
@pytest.fixture(scope="module")
def tiny_result() -> SimulationResult:
    return simulate(_short(duration_s=0.05))


def _snapshot(folder: Path) -> dict[str, bytes]:
    return {
        str(p.relative_to(folder)): p.read_bytes() if p.is_file() else b"<dir>"
        for p in sorted(folder.rglob("*"))
    }


@pytest.mark.parametrize("kind", ["file", "under_a_file", "proc", "sys"])
def test_output_paths_that_cannot_be_written(tmp_path, tiny_result, kind):
    a_file = tmp_path / "taken"
    a_file.write_text("keep me")
    target = {
        "file": a_file,
        "under_a_file": a_file / "sub",
        "proc": Path("/proc/quadmanip_out"),
        "sys": Path("/sys/quadmanip_out"),
    }[kind]
    before = _snapshot(tmp_path)
    with pytest.raises(OutputError, match=re.escape(repr(str(target)))):
        check_output_dir(target)
    with pytest.raises(OutputError):
        write_run_outputs(tiny_result, target, animation=False, figures=False)
    assert _snapshot(tmp_path) == before
    assert kind == "file" or not target.exists()
    with pytest.raises(OutputError):
        tiny_result.save(target)
    assert _snapshot(tmp_path) == before


def test_a_failed_write_leaves_no_folder_behind(tmp_path, tiny_result, monkeypatch):
    target = tmp_path / "new" / "deeper"

    def broken(*args, **kwargs):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(SimulationResult, "save", broken)
    with pytest.raises(OutputError, match="No space left"):
        write_run_outputs(tiny_result, target, animation=False, figures=False)
    assert list(tmp_path.iterdir()) == [], "the folders created for the run must be removed"


def test_every_error_is_a_quadmanip_error():
    for cls in (
        ModelError,
        OutputError,
        ParameterError,
        ScenarioError,
        StateError,
        IntegrationError,
    ):
        assert issubclass(cls, QuadmanipError)
