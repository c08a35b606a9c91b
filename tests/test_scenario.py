"""Scenario: TOML round trip, built-in scenarios, event queries and every validation error."""

from __future__ import annotations

import dataclasses
import math
import re
import types
import typing
from pathlib import Path

import numpy as np
import pytest

try:  # Python >= 3.11
    import tomllib
except ModuleNotFoundError:  # pragma: no cover - Python 3.10
    import tomli as tomllib

from quadmanip import scenario as scenario_mod
from quadmanip.errors import ScenarioError
from quadmanip.params import ArmParams
from quadmanip.scenario import (
    BOUNDS,
    MAX_RECORDED_SAMPLES,
    RECORDED_BYTES_PER_SAMPLE,
    ArmTarget,
    Disturbance,
    InitialState,
    LoadMassChange,
    MeasurementNoise,
    PositionWaypoint,
    RotorFault,
    Scenario,
    builtin_scenarios,
    load_scenario,
)
from quadmanip.scenario_bounds import SIZE_AND_RATE_KEYS

PAPER_LIKE = """
name = "trial"
duration_s = 2.0
dt_s = 0.002
estimator_window_start_s = 0.5
estimator_window_end_s = 1.0
switch_time_s = 1.0

[initial]
position_world_m = [0.0, 0.0, 0.0]
arm_angles_deg = [0.0, 10.0, 0.0]

[[arm_targets]]
time_s = 1.5
angles_deg = [0.0, 45.0, 45.0]
"""


def _minimal(**overrides) -> dict:
    d = tomllib.loads(PAPER_LIKE)
    d.update(overrides)
    return d


def _rich_scenario() -> Scenario:
    rng = np.random.default_rng(3)
    return Scenario(
        name="rich",
        description="every kind of event",
        duration_s=5.0,
        dt_s=0.0005,
        record_every=4,
        integrator="semi_implicit_euler",
        allocation="attitude_first",
        gamma_arm_form="pivot",
        initial=InitialState(
            position_world_m=tuple(rng.normal(size=3)),
            quat_wxyz=tuple(
                np.array([0.9, 0.1, -0.3, 0.2]) / np.linalg.norm([0.9, 0.1, -0.3, 0.2])
            ),
            linear_velocity_world_m_s=tuple(rng.normal(size=3)),
            angular_velocity_body_rad_s=tuple(rng.normal(size=3)),
            arm_angles_rad=(0.1, -0.2, 0.3),
        ),
        pd_world_m=(0.1, 0.2, 1.3),
        yaw_rad=0.3,
        waypoints=(PositionWaypoint(2.0, (1.0, 0.0, 1.0), -0.5), PositionWaypoint(1.0, (0, 1, 2))),
        arm_targets=(ArmTarget(1.0, (0.1, 0.2, 0.3)), ArmTarget(0.5, (0.0, 1.0, -1.0))),
        disturbances=(Disturbance((0.5, 0.0, -0.1), 3.0, 0.1, "end_effector", (0, 0, 0.01)),),
        load_mass_changes=(LoadMassChange(4.0, 0.0),),
        rotor_faults=(RotorFault(2.5, 3, 0.5), RotorFault(4.5, 3, 0.25), RotorFault(1.0, 1, 1.0)),
        noise=MeasurementNoise(0.01, 0.02, 0.03, 0.04, 7),
        estimate_load=True,
        estimator_window_start_s=0.5,
        estimator_window_end_s=1.5,
        switch_time_s=2.0,
        load_mass_true_kg=0.2,
        load_mass_estimate_initial_kg=0.05,
        max_tilt_deg=60.0,
        max_distance_m=3.0,
    )


def test_toml_round_trip_is_exact():
    sc = _rich_scenario()
    again = Scenario.from_dict(tomllib.loads(sc.to_toml()))
    assert again == sc
    assert Scenario.from_dict(sc.to_dict()) == sc
    # events are kept sorted by time
    assert [a.time_s for a in sc.arm_targets] == [0.5, 1.0]


def test_toml_file_round_trip(tmp_path):
    sc = _rich_scenario()
    path = tmp_path / "rich.toml"
    path.write_text(sc.to_toml())
    assert load_scenario(path) == sc
    assert load_scenario(str(path)) == sc


def test_paper_scenario_matches_the_notes():
    sc = load_scenario("paper")
    assert (sc.duration_s, sc.dt_s, sc.n_steps) == (40.0, 0.001, 40000)
    assert sc.pd_world_m == (0.0, 0.0, 1.0) and sc.yaw_rad == 0.0
    assert sc.initial == InitialState()
    assert (sc.estimator_window_start_s, sc.estimator_window_end_s, sc.switch_time_s) == (
        6.0,
        10.0,
        10.0,
    )
    assert sc.load_mass_true_kg == 0.110 and sc.load_mass_estimate_initial_kg == 0.0
    deg = np.degrees
    np.testing.assert_allclose(deg(sc.arm_target_at(14.999)), [0, 0, 0])
    np.testing.assert_allclose(deg(sc.arm_target_at(15.0)), [0, 45, 45])
    np.testing.assert_allclose(deg(sc.arm_target_at(20.0)), [90, 90, 0])
    np.testing.assert_allclose(deg(sc.arm_target_at(39.0)), [270, 90, 0])
    # the push: 0.5 N along world x on the load, exactly 100 steps of 1 ms from 30 s
    steps = [k for k in range(29_990, 30_200) if sc.active_disturbances(k * sc.dt_s)]
    assert steps == list(range(30_000, 30_100))
    (push,) = sc.active_disturbances(30.05)
    assert push.frame == "load" and push.force_world_N == (0.5, 0.0, 0.0)
    ext = push.to_external_force()
    assert ext.frame == "load" and ext.force_world_N == (0.5, 0.0, 0.0)
    assert [e.time_s for e in sc.events()] == [10.0, 15.0, 20.0, 25.0, 30.0]


@pytest.mark.parametrize("name", builtin_scenarios())
def test_builtin_scenarios_load_and_round_trip(name):
    sc = load_scenario(name)
    assert sc.name == name
    assert Scenario.from_dict(tomllib.loads(sc.to_toml())) == sc


def test_fault_scenarios_keep_the_paper_timeline_and_add_their_event():
    paper = load_scenario("paper")
    assert {
        "paper_rotor_fault",
        "paper_load_drop",
        "paper_load_grasp",
        "paper_push_2N",
        "paper_gust",
        "paper_noise",
    } <= set(builtin_scenarios())
    fault = load_scenario("paper_rotor_fault")
    assert fault.arm_targets == paper.arm_targets and fault.disturbances == paper.disturbances
    np.testing.assert_array_equal(fault.rotor_thrust_factors_at(19.999), [1, 1, 1, 1])
    np.testing.assert_array_equal(fault.rotor_thrust_factors_at(20.0), [0.7, 1, 1, 1])
    drop = load_scenario("paper_load_drop")
    assert drop.load_mass_at(21.9) == 0.110 and drop.load_mass_at(22.0) == 0.0
    grasp = load_scenario("paper_load_grasp")
    assert grasp.load_mass_at(0.0) == 0.0 and grasp.load_mass_at(22.0) == 0.110
    assert not grasp.estimate_load
    push = load_scenario("paper_push_2N")
    (d,) = push.disturbances
    assert d.frame == "end_effector" and d.force_world_N == (2.0, 0.0, 0.0)
    gust = load_scenario("paper_gust")
    assert [x.frame for x in gust.active_disturbances(32.5)] == ["base_link"]
    assert gust.active_disturbances(32.5)[0].force_world_N == (0.0, 1.5, 0.0)
    noise = load_scenario("paper_noise").noise
    assert (noise.attitude_std_rad, noise.rate_std_rad_s, noise.seed) == (0.005, 0.02, 1)
    assert paper.noise == MeasurementNoise() and not paper.noise.enabled


def test_queries_of_waypoints_faults_and_series_agree():
    sc = _rich_scenario()
    ref = sc.reference_at(0.5)
    np.testing.assert_array_equal(ref.position_world_m, [0.1, 0.2, 1.3])
    assert ref.yaw_rad == 0.3
    assert tuple(sc.reference_at(1.0).position_world_m) == (0, 1, 2)
    assert sc.reference_at(2.5).yaw_rad == -0.5
    # later fault of one rotor replaces the earlier one
    np.testing.assert_array_equal(sc.rotor_thrust_factors_at(3.0), [1, 1, 0.5, 1])
    np.testing.assert_array_equal(sc.rotor_thrust_factors_at(4.6), [1, 1, 0.25, 1])
    t = np.linspace(0, 5, 101)
    pos, yaw = sc.reference_series(t)
    arm = sc.arm_target_series(t)
    for k, tk in enumerate(t):
        r = sc.reference_at(tk)
        np.testing.assert_array_equal(pos[k], r.position_world_m)
        assert yaw[k] == r.yaw_rad
        np.testing.assert_array_equal(arm[k], sc.arm_target_at(tk))


def test_degrees_are_converted_and_both_forms_refused():
    sc = Scenario.from_dict(_minimal(yaw_deg=30.0))
    assert sc.yaw_rad == pytest.approx(math.radians(30.0))
    assert sc.initial.arm_angles_rad[1] == pytest.approx(math.radians(10.0))
    assert sc.arm_targets[0].angles_rad == pytest.approx((0.0, math.pi / 4, math.pi / 4))
    sc = Scenario.from_dict(_minimal(max_tilt_rad=1.0))
    assert sc.max_tilt_deg == pytest.approx(math.degrees(1.0))
    with pytest.raises(ScenarioError, match="yaw_deg.*yaw_rad|yaw_rad.*yaw_deg"):
        Scenario.from_dict(_minimal(yaw_deg=30.0, yaw_rad=0.1))
    d = _minimal()
    d["arm_targets"][0]["angles_rad"] = [0, 0, 0]
    with pytest.raises(ScenarioError, match="angles_deg"):
        Scenario.from_dict(d)


def test_unknown_key_lists_accepted_keys_and_hints_the_unit():
    with pytest.raises(ScenarioError) as exc:
        Scenario.from_dict(_minimal(duration=3.0))
    msg = str(exc.value)
    assert "'duration'" in msg and "did you mean 'duration_s'" in msg
    assert "accepted keys" in msg and "dt_s" in msg and "max_tilt_deg" in msg
    d = _minimal()
    d["arm_targets"][0]["angle_deg"] = [0, 0, 0]
    with pytest.raises(ScenarioError, match=r"angle_deg.*accepted keys.*angles_rad"):
        Scenario.from_dict(d)
    d = _minimal()
    d["initial"]["position_m"] = [0, 0, 0]
    with pytest.raises(ScenarioError, match=r"position_m.*position_world_m"):
        Scenario.from_dict(d)


@pytest.mark.parametrize(
    ("overrides", "needle"),
    [
        ({"dt_s": 0.0}, "dt_s = 0.0"),
        ({"dt_s": -0.001}, "dt_s = -0.001"),
        ({"dt_s": 0.05}, "dt_s = 0.05"),
        ({"duration_s": 0.001}, "duration_s = 0.001"),
        ({"duration_s": 2.0005}, "duration_s = 2.0005"),
        ({"record_every": 0}, "record_every = 0"),
        ({"record_every": 1.5}, "record_every = 1.5"),
        ({"integrator": "euler"}, "'euler'"),
        ({"allocation": "qp"}, "'qp'"),
        ({"gamma_arm_form": "ned"}, "'ned'"),
        ({"estimator_window_end_s": 0.4}, "estimator_window_end_s = 0.4"),
        ({"switch_time_s": 0.9}, "switch_time_s = 0.9"),
        ({"estimator_window_end_s": 3.0, "switch_time_s": 3.0}, "estimator_window_end_s = 3.0"),
        ({"load_mass_true_kg": -0.1}, "load_mass_true_kg = -0.1"),
        ({"load_mass_estimate_initial_kg": -1.0}, "load_mass_estimate_initial_kg = -1.0"),
        ({"max_tilt_deg": 0.0}, "max_tilt_deg = 0.0"),
        ({"max_distance_m": -1.0}, "max_distance_m = -1.0"),
        ({"pd_world_m": [0.0, 1.0]}, "pd_world_m = [0.0, 1.0]"),
        ({"pd_world_m": [0.0, "a", 1.0]}, "'a'"),
        ({"yaw_rad": True}, "yaw_rad = True"),
        ({"dt_s": float("nan")}, "nan"),
        ({"duration_s": float("inf")}, "inf"),
        ({"pd_world_m": [0.0, float("nan"), 1.0]}, "nan"),
        ({"load_mass_true_kg": float("-inf")}, "-inf"),
    ],
)
def test_impossible_values_are_refused_with_the_value(overrides, needle):
    with pytest.raises(ScenarioError) as exc:
        Scenario.from_dict(_minimal(**overrides))
    assert needle in str(exc.value)


def test_switch_check_is_skipped_without_estimation():
    sc = Scenario.from_dict(_minimal(estimate_load=False, switch_time_s=0.1))
    assert not sc.estimate_load and all(e.kind != "estimator_switch" for e in sc.events())


@pytest.mark.parametrize(
    ("table", "item", "needle"),
    [
        ("arm_targets", {"time_s": 2.5, "angles_rad": [0, 0, 0]}, "time_s = 2.5"),
        ("arm_targets", {"time_s": -0.1, "angles_rad": [0, 0, 0]}, "time_s = -0.1"),
        ("waypoints", {"time_s": 9.0, "position_world_m": [0, 0, 1]}, "time_s = 9.0"),
        ("load_mass_changes", {"time_s": 3.0, "mass_kg": 0.0}, "time_s = 3.0"),
        ("load_mass_changes", {"time_s": 1.0, "mass_kg": -0.2}, "mass_kg = -0.2"),
        ("rotor_faults", {"time_s": 2.01, "rotor": 1, "thrust_factor": 0.5}, "time_s = 2.01"),
        ("rotor_faults", {"time_s": 1.0, "rotor": 5, "thrust_factor": 0.5}, "rotor = 5"),
        ("rotor_faults", {"time_s": 1.0, "rotor": 0, "thrust_factor": 0.5}, "rotor = 0"),
        ("rotor_faults", {"time_s": 1.0, "rotor": 2, "thrust_factor": -0.1},
         "thrust_factor = -0.1"),
        ("rotor_faults", {"time_s": 1.0, "rotor": 2, "thrust_factor": 1.2}, "thrust_factor = 1.2"),
        (
            "disturbances",
            {"force_world_N": [1, 0, 0], "start_s": 2.5, "duration_s": 0.1},
            "start_s = 2.5",
        ),
        (
            "disturbances",
            {"force_world_N": [1, 0, 0], "start_s": 1.95, "duration_s": 0.1},
            "duration_s = 0.1",
        ),
        (
            "disturbances",
            {"force_world_N": [1, 0, 0], "start_s": 1.0, "duration_s": 0.0},
            "duration_s = 0.0",
        ),
        (
            "disturbances",
            {"force_world_N": [1, 0, 0], "start_s": 1.0, "duration_s": 0.1, "frame": "wing"},
            "'wing'",
        ),
        (
            "disturbances",
            {"force_world_N": [1, float("nan"), 0], "start_s": 1.0, "duration_s": 0.1},
            "nan",
        ),
    ],
)
def test_bad_events_are_refused_with_the_value(table, item, needle):
    d = _minimal()
    d[table] = d.get(table, []) + [item]
    with pytest.raises(ScenarioError) as exc:
        Scenario.from_dict(d)
    assert needle in str(exc.value)
    assert table in str(exc.value)


def test_missing_event_key_names_the_required_keys():
    d = _minimal(rotor_faults=[{"time_s": 1.0, "rotor": 2}])
    with pytest.raises(ScenarioError, match=r"thrust_factor"):
        Scenario.from_dict(d)


def test_duplicate_event_times_are_refused():
    d = _minimal()
    d["arm_targets"].append({"time_s": 1.5, "angles_rad": [0, 0, 0]})
    with pytest.raises(ScenarioError, match="time_s = 1.5"):
        Scenario.from_dict(d)


def test_non_unit_quaternion_is_refused_with_its_value():
    d = _minimal()
    d["initial"]["quat_wxyz"] = [1.0, 0.1, 0.0, 0.0]
    with pytest.raises(ScenarioError) as exc:
        Scenario.from_dict(d)
    assert "[1.0, 0.1, 0.0, 0.0]" in str(exc.value) and "unit quaternion" in str(exc.value)
    with pytest.raises(ScenarioError, match="quat_wxyz"):
        InitialState(quat_wxyz=(0.0, 0.0, 0.0, 0.0))


def test_arm_targets_outside_joint_limits_are_refused():
    hi = ArmParams().joint_limits_rad[1][1]
    d = _minimal()
    d["arm_targets"][0] = {"time_s": 1.5, "angles_deg": [0.0, 160.0, 0.0]}
    with pytest.raises(ScenarioError) as exc:
        Scenario.from_dict(d)
    msg = str(exc.value)
    assert "arm_targets[0].angles_rad[1]" in msg and "160" in msg and f"{hi:g}" in msg
    d = _minimal()
    d["initial"]["arm_angles_rad"] = [0.0, 0.0, -3.0]
    d["initial"].pop("arm_angles_deg")
    with pytest.raises(ScenarioError, match=r"initial.arm_angles_rad\[2\] = -3.0"):
        Scenario.from_dict(d)
    # a narrower arm, checked on request
    sc = Scenario.from_dict(_minimal())
    with pytest.raises(ScenarioError, match=r"arm_targets\[0\].angles_rad\[1\]"):
        sc.check_arm_limits(((-1, 1), (-0.5, 0.5), (-1, 1)))
    sc.check_arm_limits(ArmParams().joint_limits_rad)


def test_load_scenario_reports_missing_files_names_and_bad_toml(tmp_path):
    with pytest.raises(ScenarioError, match=r"unknown scenario 'papper'.*'paper'"):
        load_scenario("papper")
    missing = tmp_path / "nope.toml"
    with pytest.raises(ScenarioError, match="nope.toml"):
        load_scenario(missing)
    bad = tmp_path / "bad.toml"
    bad.write_text("duration_s = = 3\n")
    with pytest.raises(ScenarioError) as exc:
        load_scenario(bad)
    assert "bad.toml" in str(exc.value) and "invalid TOML" in str(exc.value)
    assert "line 1" in str(exc.value)  # the parser's message
    wrong = tmp_path / "wrong.toml"
    wrong.write_text('base = "paper"\ndt_s = 0.5\n')
    with pytest.raises(ScenarioError, match=r"wrong.toml.*dt_s = 0.5"):
        load_scenario(wrong)
    nobase = tmp_path / "nobase.toml"
    nobase.write_text('base = "nonexistent"\n')
    with pytest.raises(ScenarioError, match=r"base = 'nonexistent'.*paper"):
        load_scenario(nobase)


def test_derived_file_overrides_tables_key_by_key(tmp_path):
    path = tmp_path / "noisy.toml"
    path.write_text('base = "paper"\n[noise]\nposition_std_m = 0.01\n[initial]\nyaw_deg = 0\n')
    with pytest.raises(ScenarioError, match="yaw_deg"):
        load_scenario(path)
    path.write_text('base = "paper"\n[noise]\nposition_std_m = 0.01\n')
    sc = load_scenario(path)
    assert sc.name == "noisy" and sc.noise == MeasurementNoise(position_std_m=0.01)
    assert sc.arm_targets == load_scenario("paper").arm_targets


# ------------------------------------------------- hostile values in every numeric key
HOSTILE = [1e300, -1e300, 1e20, math.nan, math.inf, -math.inf, "x", True, [], {}, None, 10**400]
_EVENT_TEMPLATES = {
    "waypoints": {"time_s": 1.0, "position_world_m": [0.0, 0.0, 1.0]},
    "arm_targets": {"time_s": 1.0, "angles_rad": [0.0, 0.5, 0.0]},
    "disturbances": {"force_world_N": [0.1, 0.0, 0.0], "start_s": 1.0, "duration_s": 0.1},
    "load_mass_changes": {"time_s": 1.0, "mass_kg": 0.1},
    "rotor_faults": {"time_s": 1.0, "rotor": 1, "thrust_factor": 0.9},
}
_VECTOR_DEFAULTS = {"quat_wxyz": [1.0, 0.0, 0.0, 0.0]}


def _numeric_fields(cls) -> list[tuple[str, bool]]:
    """(name, is_vector) of every int / float / tuple-of-float field of a dataclass, read from
    its type hints (so a key added later is covered without editing this test)."""
    hints = typing.get_type_hints(cls)
    out = []
    for f in dataclasses.fields(cls):
        hint = hints[f.name]
        args = typing.get_args(hint)
        if typing.get_origin(hint) in (typing.Union, types.UnionType) and type(None) in args:
            hint = next(a for a in args if a is not type(None))  # optional: None = its default
        if hint in (int, float):
            out.append((f.name, False))
        elif typing.get_origin(hint) is tuple and typing.get_args(hint)[0] in (int, float):
            out.append((f.name, True))
    return out


def _schema_keys() -> list[tuple[str, str, str, bool]]:
    """(table or "" for top level, class name, field, is_vector) over the whole schema."""
    keys = [("", "Scenario", n, vec) for n, vec in _numeric_fields(Scenario)]
    for table, cls in {**scenario_mod._TABLE_FIELDS, **scenario_mod._EVENT_FIELDS}.items():
        keys += [(table, cls.__name__, n, vec) for n, vec in _numeric_fields(cls)]
    return keys


def _with_value(table: str, key: str, value, component: int | None) -> dict:
    d = {"name": "hostile", "duration_s": 2.0, "estimate_load": False}
    if table in _EVENT_TEMPLATES:
        target = dict(_EVENT_TEMPLATES[table])
        d[table] = [target]
    elif table:
        target = d.setdefault(table, {})
    else:
        target = d
    if component is not None:
        vec = list(target.get(key, _VECTOR_DEFAULTS.get(key, [0.0, 0.0, 0.0])))
        vec[component] = value
        value = vec
    target[key] = value
    return d


def test_every_numeric_key_of_the_schema_has_one_bound():
    keys = {f"{cls}.{name}" for _, cls, name, _ in _schema_keys()}
    assert len(keys) >= 36
    scenario_keys = set(BOUNDS) - set(SIZE_AND_RATE_KEYS)
    assert keys == scenario_keys, keys ^ scenario_keys
    for name, b in BOUNDS.items():
        assert b.lo < b.hi and math.isfinite(b.lo) and math.isfinite(b.hi), name


_VECTOR_KEYS = {f"{cls}.{name}" for _, cls, name, vec in _schema_keys() if vec}
_OPTIONAL_KEYS = {"Ground.height_m"}
"""Numeric keys for which None (the key left out) means a default computed from the vehicle."""


def test_an_optional_key_left_out_or_none_takes_its_default():
    a = Scenario.from_dict(_minimal(ground={"height_m": None}))
    b = Scenario.from_dict(_minimal(ground={}))
    assert a == b and a.ground.height_m is None
    assert "height_m" not in a.to_dict()["ground"]
_HOSTILE_CASES = [
    pytest.param(
        table, cls, key, comp, value, id=f"{cls}.{key}{'' if comp is None else '[0]'}={value!r}"
    )
    for table, cls, key, vec in _schema_keys()
    for comp in ([None, 0] if vec else [None])
    for value in HOSTILE
    if not (value is None and f"{cls}.{key}" in _OPTIONAL_KEYS)
]


@pytest.mark.parametrize(("table", "cls", "key", "component", "value"), _HOSTILE_CASES)
def test_hostile_value_in_any_numeric_key_is_refused_by_name(table, cls, key, component, value):
    """Every hostile value of every numeric key ends in a ScenarioError naming the key (and,
    for a magnitude, the accepted range), never in another exception or an accepted value."""
    data = _with_value(table, key, value, component)
    with pytest.raises(ScenarioError) as exc:
        Scenario.from_dict(data)
    message = str(exc.value)
    assert key in message and "\n" not in message
    whole_vector = component is None and f"{cls}.{key}" in _VECTOR_KEYS
    if isinstance(value, float) and math.isfinite(value) and not whole_vector:
        accepted = [BOUNDS[f"{cls}.{key}"].describe(), "an integer in [", "duration_s = 2 s"]
        assert any(text in message for text in accepted), message


@pytest.mark.parametrize(
    ("key", "value"),
    [("yaw_deg", 1e300), ("yaw_deg", "x"), ("yaw_deg", [1e300]), ("max_tilt_rad", 1e300)],
)
def test_hostile_values_given_in_the_other_unit_are_refused(key, value):
    with pytest.raises(ScenarioError, match=key.split("_")[0]):
        Scenario.from_dict(_minimal(**{key: value}))


def test_values_on_the_bounds_are_accepted_and_just_outside_refused():
    """The table is what is enforced: each bound is legal, the next float beyond is not."""
    for table, cls, key, vec in _schema_keys():
        b = BOUNDS[f"{cls}.{key}"]
        if cls == "RotorFault" and key == "rotor" or key == "seed" or key == "record_every":
            continue  # integers: covered by the integer tests
        if (
            "time_s" in key
            or "start_s" in key
            or key in ("duration_s", "dt_s")
            or key.endswith("window_start_s")
        ):
            continue  # times are also bounded by duration_s (checked below)
        if key in ("quat_wxyz", "arm_angles_rad", "angles_rad"):
            continue  # unit norm / joint limits are stricter than the table
        outside = np.nextafter(b.hi, math.inf)
        with pytest.raises(ScenarioError, match=re.escape(key)):
            Scenario.from_dict(_with_value(table, key, outside, 0 if vec else None))
        sc = Scenario.from_dict(_with_value(table, key, b.hi, 0 if vec else None))
        assert isinstance(sc, Scenario)


def test_a_long_recording_is_refused_up_front_with_its_memory_estimate():
    with pytest.raises(ScenarioError, match=r"duration_s = 100000 s.*GB.*record_every >= 25"):
        Scenario(duration_s=1e5, estimate_load=False)
    sc = Scenario(duration_s=1e5, estimate_load=False, record_every=25, dt_s=0.001)
    assert sc.n_samples <= MAX_RECORDED_SAMPLES
    with pytest.raises(ScenarioError, match=r"duration_s = 1e\+300.*\(0, 100000\] s"):
        Scenario(duration_s=1e300, estimate_load=False)
    with pytest.raises(ScenarioError, match="steps"):
        Scenario(duration_s=1e4, dt_s=1e-5, record_every=10**6, estimate_load=False)


def test_the_recording_memory_estimate_matches_the_real_allocation():
    from quadmanip import QuadManipModel
    from quadmanip.results import SeriesLayout, SimulationResult

    sc = Scenario(duration_s=1.0, estimate_load=False)
    layout = SeriesLayout.from_state_layout(QuadManipModel.from_params().layout)
    result = SimulationResult.allocate(sc, layout)
    arrays = [v for v in vars(result).values() if isinstance(v, np.ndarray) and v.ndim >= 1]
    per_sample = sum(a.nbytes for a in arrays if len(a) == sc.n_samples) / sc.n_samples
    assert 0.75 * per_sample <= RECORDED_BYTES_PER_SAMPLE <= 1.25 * per_sample, per_sample


def test_extreme_but_legal_values_run_cleanly():
    """Values on the table's bounds simulate to a result (or a clean divergence diagnostic),
    never an overflow or an exception."""
    from quadmanip import simulate

    sc = Scenario(
        name="extreme",
        duration_s=0.05,
        estimate_load=False,
        initial=InitialState(
            position_world_m=(1e4, -1e4, 1e4),
            linear_velocity_world_m_s=(1e3, 0.0, 0.0),
            angular_velocity_body_rad_s=(100.0, -100.0, 100.0),
        ),
        pd_world_m=(1e4, -1e4, 1e4),
        yaw_rad=2 * math.pi,
        disturbances=(Disturbance((1e3, -1e3, 1e3), 0.0, 0.05, point_local_m=(10.0, 0, 0)),),
        noise=MeasurementNoise(1.0, 100.0, 100.0, 100.0, 2**63 - 1),
        max_distance_m=1e5,
    )
    result = simulate(sc, progress=False)
    assert result.n_samples >= 1
    assert np.all(np.isfinite(result.q[: result.n_samples]))


# ------------------------------------------------------------ base chains between files
def test_base_may_be_a_toml_file_relative_to_the_including_file(tmp_path):
    (tmp_path / "parent.toml").write_text('base = "paper"\nload_mass_true_kg = 0.1\n')
    sub = tmp_path / "sub"
    sub.mkdir()
    (sub / "child.toml").write_text('base = "../parent.toml"\n[noise]\nposition_std_m = 0.01\n')
    sc = load_scenario(sub / "child.toml")
    assert sc.name == "child" and sc.load_mass_true_kg == 0.1
    assert sc.noise.position_std_m == 0.01
    assert sc.arm_targets == load_scenario("paper").arm_targets
    assert Scenario.from_dict({"base": "parent.toml"}, base_dir=tmp_path).name == "parent"


@pytest.mark.parametrize(
    ("files", "start", "chain"),
    [
        ({"a.toml": "a.toml"}, "a.toml", "a.toml -> a.toml"),
        ({"a.toml": "b.toml", "b.toml": "a.toml"}, "a.toml", "a.toml -> b.toml -> a.toml"),
        (
            {"a.toml": "b.toml", "b.toml": "c.toml", "c.toml": "b.toml"},
            "a.toml",
            "a.toml -> b.toml -> c.toml -> b.toml",
        ),
    ],
    ids=["self", "two", "tail"],
)
def test_a_cycle_of_base_files_is_refused_with_the_chain(
    tmp_path, monkeypatch, files, start, chain
):
    for name, base in files.items():
        (tmp_path / name).write_text(f'base = "{base}"\n')
    monkeypatch.chdir(tmp_path)
    with pytest.raises(ScenarioError, match=re.escape(f"cycle of base scenarios: {chain}")):
        load_scenario(start)


def test_a_too_long_base_chain_and_a_missing_base_file_are_refused(tmp_path):
    for i in range(20):
        (tmp_path / f"s{i}.toml").write_text(f'base = "s{i + 1}.toml"\n')
    (tmp_path / "s20.toml").write_text('base = "paper"\n')
    with pytest.raises(ScenarioError, match="longer than 16"):
        load_scenario(tmp_path / "s0.toml")
    (tmp_path / "lost.toml").write_text('base = "nowhere.toml"\n')
    with pytest.raises(ScenarioError, match=r"base = 'nowhere.toml'.*no file"):
        load_scenario(tmp_path / "lost.toml")


def test_a_key_given_twice_is_named(tmp_path):
    path = tmp_path / "twice.toml"
    path.write_text(
        'base = "paper"\nduration_s = 10.0\nload_mass_true_kg = 0.1\nduration_s = 20.0\n'
    )
    with pytest.raises(ScenarioError, match=r"key 'duration_s' is given twice \(line 4"):
        load_scenario(path)
    path.write_text('base = "paper"\n[noise]\nseed = 1\n[noise]\nseed = 2\n')
    with pytest.raises(ScenarioError, match=r"invalid TOML: .*line 4.*'\[noise\]'"):
        load_scenario(path)


def test_api_misuse_of_scenario_helpers_gets_scenario_errors():
    sc = Scenario(duration_s=1.0, estimate_load=False)
    with pytest.raises(ScenarioError, match=r"unknown field\(s\) \['durations'\]"):
        sc.replace(durations=2.0)
    with pytest.raises(ScenarioError, match="joint_limits_rad"):
        sc.check_arm_limits("abc")
    with pytest.raises(ScenarioError, match="base_dir"):
        Scenario.from_dict({"base": "paper"}, base_dir=3)


@pytest.mark.parametrize(
    "key",
    [
        "name",
        "description",
        "integrator",
        "allocation",
        "gamma_arm_form",
        "estimate_load",
        "initial",
        "noise",
        "waypoints",
        "disturbances",
        "base",
    ],
)
def test_hostile_values_in_non_numeric_keys_are_refused_or_legal(key):
    for value in [*HOSTILE, 5, "", " ", [1], [{}], {"x": 1}]:
        data = {"name": "h", "duration_s": 2.0, "estimate_load": False, key: value}
        try:
            sc = Scenario.from_dict(data)
        except ScenarioError as exc:
            assert "\n" not in str(exc)
            continue
        assert isinstance(sc, Scenario) and Scenario.from_dict(sc.to_dict()) == sc


README = Path(__file__).resolve().parents[1] / "README.md"


def _readme_key_listing() -> str:
    """The toml block of the README's subsection "Every key of a scenario file"."""
    text = README.read_text(encoding="utf-8")
    section = text.split("\n### Every key of a scenario file\n", 1)[1].split("\n## ", 1)[0]
    found = re.search(r"^```toml\n(.*?)^```", section, re.M | re.S)
    assert found, "no toml block under 'Every key of a scenario file'"
    return found.group(1)


def _field_key(key: str, accepted: list[str]) -> str:
    """The field a key names (``*_deg`` for ``*_rad``, ``max_tilt_rad`` for ``max_tilt_deg``)."""
    for given, wanted in (("_deg_s", "_rad_s"), ("_deg", "_rad"), ("_rad", "_deg")):
        if key not in accepted and key.endswith(given):
            return key[: -len(given)] + wanted
    return key


def test_the_readme_lists_every_key_of_a_scenario_file(tmp_path):
    listing = _readme_key_listing()
    data = tomllib.loads(listing)
    top = [f.name for f in dataclasses.fields(Scenario)]
    assert {_field_key(k, top) for k in data} == set(top) | {"base"}
    tables = {**scenario_mod._TABLE_FIELDS, **scenario_mod._EVENT_FIELDS}
    for table, cls in tables.items():
        accepted = [f.name for f in dataclasses.fields(cls)]
        items = data[table] if table in scenario_mod._EVENT_FIELDS else [data[table]]
        assert len(items) == 1, table
        assert {_field_key(k, accepted) for k in items[0]} == set(accepted), table
    path = tmp_path / "every_key.toml"
    path.write_text(listing, encoding="utf-8")
    loaded = load_scenario(path)  # the listing is a valid scenario file
    assert all(getattr(loaded, name) for name in scenario_mod._EVENT_FIELDS)
