"""SimulationResult: derived quantities, metrics against hand computation, save/load, atomicity."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from quadmanip import quaternion as quat
from quadmanip.errors import OutputError, StateError
from quadmanip.results import (
    SERIES,
    ControlLimits,
    DivergenceDiagnostic,
    SeriesLayout,
    SimulationResult,
    divergence_cause,
)
from quadmanip.scenario import ArmTarget, Disturbance, Scenario

LAYOUT = SeriesLayout(
    nq=10,
    nv=9,
    root="free_flyer",
    base_position=(0, 3),
    base_quat_xyzw=(3, 7),
    arm_q=(7, 10),
    base_linear_velocity=(0, 3),
    base_angular_velocity=(3, 6),
    arm_v=(6, 9),
)
OMEGA = 0.4  # circle rate [rad/s]


def _scenario() -> Scenario:
    return Scenario(
        name="synthetic",
        duration_s=30.0,
        dt_s=0.01,
        arm_targets=(ArmTarget(15.0, (0.0, 0.5, 0.5)),),
        disturbances=(Disturbance((0.5, 0.0, 0.0), 20.0, 0.1),),
    )


def _radius(t):
    return np.where(t < 15.0, 0.5, 0.2)


def _circle_result() -> SimulationResult:
    """A hand-made run: a circle of radius 0.5 m then 0.2 m about pd = (0, 0, 1), a vertical
    oscillation of 3 cm after 15 s, yaw ψ = 0.2 sin(0.5 t), roll α = 0.1 sin t."""
    sc = _scenario()
    res = SimulationResult.allocate(sc, LAYOUT, limits=ControlLimits((0.4, 0.4, 0.15), 11.5))
    n = res.n_samples
    t = np.arange(n) * sc.dt_s
    r = _radius(t)
    dz = np.where(t >= 15.0, 0.03 * np.sin(2 * np.pi * t / 5.0), 0.0)
    pos = np.stack([r * np.cos(OMEGA * t), r * np.sin(OMEGA * t), 1.0 + dz], axis=1)
    dzdt = np.where(t >= 15.0, 0.03 * 2 * np.pi / 5.0 * np.cos(2 * np.pi * t / 5.0), 0.0)
    vel_world = np.stack(
        [-r * OMEGA * np.sin(OMEGA * t), r * OMEGA * np.cos(OMEGA * t), dzdt], axis=1
    )
    yaw = 0.2 * np.sin(0.5 * t)
    roll = 0.1 * np.sin(t)
    q_wxyz = quat.multiply(
        quat.from_axis_angle(np.array([0.0, 0.0, 1.0]), yaw),
        quat.from_axis_angle(np.array([1.0, 0.0, 0.0]), roll),
    )
    rot = quat.rotation_matrix(q_wxyz)
    res.t_s[:] = t
    res.q[:, 0:3] = pos
    res.q[:, 3:7] = quat.pinocchio_xyzw_from_wxyz(q_wxyz)
    res.q[:, 7:10] = np.stack([0 * t, 0.5 * (t >= 15), 0.5 * (t >= 15)], axis=1)
    res.v[:, 0:3] = np.einsum("nji,nj->ni", rot, vel_world)  # LOCAL: Rᵀ ṗ
    res.v[:, 3:6] = np.stack([np.cos(t) * 0.1, 0 * t, 0 * t], axis=1)
    res.v[:, 6:9] = 0.0
    res.torque_applied_Nm[:] = np.stack(
        [0.1 * np.sin(t), 0.2 * np.cos(t), 0.05 * np.sin(3 * t)], axis=1
    )
    res.torque_applied_Nm[1234] = [-0.33, 0.01, 0.0]  # one spike on axis 1
    res.torque_cmd_Nm[:] = res.torque_applied_Nm
    res.thrust_applied_N[:] = 7.75 + 1.25 * np.exp(-t)
    res.thrust_cmd_N[:] = res.thrust_applied_N
    res.rotor_saturated[100:130, 0] = True
    res.rotor_saturated[120:140, 2] = True  # overlaps 10 samples: 40 samples in all
    res.load_mass_true_kg[:] = 0.11
    res.load_mass_estimate_kg[:] = np.where(t >= 10.0, 0.1099, 0.0)
    res.arm_reference_rad[:] = res.q[:, 7:10]
    for s in SERIES:
        arr = getattr(res, s.name)
        if arr.dtype.kind == "f" and np.isnan(arr).all():
            arr[:] = 0.01 * np.arange(arr.size).reshape(arr.shape) % 1.0
    res.final_t_s = 30.0
    res.final_q = res.q[-1].copy()
    res.final_q[0:3] = [0.3, 0.4, 1.0]
    res.final_v = res.v[-1].copy()
    res.wall_time_s = 3.0
    return res


def test_layout_from_the_pinocchio_model_matches():
    from quadmanip import QuadManipModel

    lay = SeriesLayout.from_state_layout(QuadManipModel.from_params().layout)
    assert lay == LAYOUT
    assert lay.q_columns()[3:7] == ["qw", "qx", "qy", "qz"]


def test_derived_quantities_against_the_analytic_trajectory():
    res = _circle_result()
    t = res.t_s
    np.testing.assert_allclose(np.linalg.norm(res.position_error_m()[:, :2], axis=1), _radius(t))
    # v is LOCAL: rotating it back must give the analytic world velocity ...
    r = _radius(t)
    expected = np.stack([-r * OMEGA * np.sin(OMEGA * t), r * OMEGA * np.cos(OMEGA * t)], axis=1)
    np.testing.assert_allclose(res.velocity_world_m_s()[:, :2], expected, atol=1e-12)
    # ... and agree with the time derivative of the position (away from the radius jump)
    dp = np.gradient(res.position_world_m(), t, axis=0)
    ok = (np.abs(t - 15.0) > 0.05) & (t > 0.0) & (t < t[-1])
    np.testing.assert_allclose(dp[ok], res.velocity_world_m_s()[ok], atol=2e-4)
    # while the raw LOCAL vector differs from the world one when the body is yawed
    assert np.max(np.abs(res.v[:, 0:3] - res.velocity_world_m_s())) > 1e-2
    np.testing.assert_allclose(res.tilt_deg(), np.degrees(np.abs(0.1 * np.sin(t))), atol=1e-9)
    eul = res.euler_deg()
    np.testing.assert_allclose(eul[:, 0], np.degrees(0.1 * np.sin(t)), atol=1e-9)
    np.testing.assert_allclose(eul[:, 2], np.degrees(0.2 * np.sin(0.5 * t)), atol=1e-9)
    np.testing.assert_allclose(np.linalg.norm(res.quat_wxyz(), axis=1), 1.0)
    np.testing.assert_array_equal(res.arm_angles_rad(), res.q[:, 7:10])
    np.testing.assert_array_equal(res.arm_target_rad()[t >= 15.0], [[0.0, 0.5, 0.5]] * 1500)


def test_metrics_match_hand_computation():
    res = _circle_result()
    m = res.metrics()
    expected_keys = {
        "scenario",
        "settle_time_s",
        "load_mass_true_kg",
        "load_mass_estimate_kg",
        "load_mass_estimate_unclipped_kg",
        "load_estimate_error_kg",
        "max_horizontal_error_m_after_15s",
        "max_vertical_error_m_after_15s",
        "final_position_error_m",
        "max_tilt_deg_after_15s",
        "max_abs_yaw_deg",
        "max_abs_torque_Nm",
        "max_thrust_N",
        "rotor_saturation_fraction",
        "sim_time_s",
        "wall_time_s",
        "real_time_factor",
        "finite",
        "diverged",
    }
    assert set(m) == expected_keys
    assert m["max_horizontal_error_m_after_15s"] == pytest.approx(0.2, abs=1e-12)
    assert m["max_vertical_error_m_after_15s"] == pytest.approx(0.03, abs=1e-9)
    assert m["final_position_error_m"] == pytest.approx(0.5, abs=1e-12)
    assert m["max_tilt_deg_after_15s"] == pytest.approx(math.degrees(0.1), rel=1e-4)
    assert m["max_abs_yaw_deg"] == pytest.approx(math.degrees(0.2), rel=1e-4)
    assert m["max_abs_torque_Nm"] == pytest.approx([0.33, 0.2, 0.05], rel=1e-4)
    assert m["max_thrust_N"] == pytest.approx(9.0)
    assert m["rotor_saturation_fraction"] == pytest.approx(40 / 3000)
    assert m["load_mass_true_kg"] == 0.11 and m["load_mass_estimate_kg"] == 0.1099
    assert m["sim_time_s"] == 30.0 and m["real_time_factor"] == pytest.approx(10.0)
    assert m["finite"] is True and m["diverged"] is False
    # the settle time generalises: from 0 s the 0.5 m radius counts
    m0 = res.metrics(settle_time_s=0.0)
    assert m0["max_horizontal_error_m_after_0s"] == pytest.approx(0.5)
    late = res.metrics(settle_time_s=29.5)
    assert late["max_vertical_error_m_after_29.5s"] == pytest.approx(0.03 * math.sin(0.2 * math.pi))
    assert res.metrics(settle_time_s=35.0)["max_tilt_deg_after_35s"] is None


def test_metrics_flag_non_finite_values_and_divergence(tmp_path):
    res = _circle_result()
    res.gamma_arm_hat_Nm[5, 1] = np.nan
    res.diagnostic = DivergenceDiagnostic(12.5, "tilt 95 deg > 90", res.q[10], res.v[10])
    m = res.metrics(settle_time_s=40.0)
    assert m["finite"] is False and m["diverged"] is True
    assert m["divergence_time_s"] == 12.5 and "tilt" in m["divergence_cause"]
    assert m["max_horizontal_error_m_after_40s"] is None
    path = res.write_metrics_json(tmp_path / "metrics.json", settle_time_s=40.0)
    back = json.loads(path.read_text())
    assert back["max_tilt_deg_after_40s"] is None and back["finite"] is False
    assert list(tmp_path.iterdir()) == [path]


def test_npz_round_trip_is_exact_and_equality_can_fail(tmp_path):
    res = _circle_result()
    res.diagnostic = DivergenceDiagnostic(29.0, "non-finite state", res.q[5], res.v[5])
    res.thrust_cmd_N[7] = np.nan
    res.seed = 3
    res.versions = {"quadmanip": "x", "pinocchio": "y", "numpy": "z", "python": "w"}
    written = res.save(tmp_path / "run", csv=True)
    assert sorted(p.name for p in (tmp_path / "run").iterdir()) == [
        "trajectory.csv",
        "trajectory.npz",
    ]
    back = SimulationResult.load(tmp_path / "run")
    assert back == res
    plain = tmp_path / "plain"
    plain.write_bytes(b"")
    assert written["npz"].stat().st_mode == plain.stat().st_mode  # not mkstemp's 0600
    assert SimulationResult.load(written["npz"]) == res
    assert back.rotor_saturated.dtype == bool and back.scenario == res.scenario
    back.q[100, 2] = np.nextafter(back.q[100, 2], 2.0)
    assert back != res


def test_csv_has_named_columns_and_the_same_numbers(tmp_path):
    res = _circle_result()
    written = res.save(tmp_path / "run.npz", csv=True)
    assert written["csv"] == tmp_path / "run.csv"
    header = written["csv"].read_text().splitlines()[0].split(",")
    assert header[:8] == ["t_s", "x_m", "y_m", "z_m", "qw", "qx", "qy", "qz"]
    assert "torque_cmd_x_Nm" in header and "rotor_saturated_4" in header
    assert len(header) == len(set(header))
    table = np.loadtxt(written["csv"], delimiter=",", skiprows=1)
    assert table.shape == (res.n_samples, len(header))
    col = {name: table[:, i] for i, name in enumerate(header)}
    np.testing.assert_allclose(col["t_s"], res.t_s, rtol=1e-9)
    np.testing.assert_allclose(col["qw"], res.quat_wxyz()[:, 0], rtol=1e-9)
    np.testing.assert_allclose(col["vy_body_m_s"], res.v[:, 1], rtol=1e-9, atol=1e-15)
    np.testing.assert_array_equal(col["rotor_saturated_1"], res.rotor_saturated[:, 0])


def test_failed_save_leaves_no_file_and_keeps_the_previous_one(tmp_path, monkeypatch):
    res = _circle_result()
    out = tmp_path / "run"
    res.save(out, csv=False)
    before = (out / "trajectory.npz").read_bytes()

    def broken_savez(fh, **arrays):
        fh.write(b"partial")
        raise OSError("disk full")

    monkeypatch.setattr(np, "savez_compressed", broken_savez)
    with pytest.raises(OutputError, match="disk full"):
        res.save(out)
    assert [p.name for p in out.iterdir()] == ["trajectory.npz"]
    assert (out / "trajectory.npz").read_bytes() == before
    monkeypatch.undo()

    def broken_savetxt(fh, *args, **kwargs):
        fh.write("t_s,x_m\n1,")
        raise RuntimeError("formatting failed")

    monkeypatch.setattr(np, "savetxt", broken_savetxt)
    fresh = tmp_path / "fresh"
    with pytest.raises(RuntimeError, match="formatting failed"):
        res.save(fresh, csv=True)
    assert [p.name for p in fresh.iterdir()] == ["trajectory.npz"]  # the CSV never appeared


def test_unwritable_location_raises_output_error(tmp_path):
    res = _circle_result()
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    with pytest.raises(OutputError, match="file"):
        res.save(blocker / "run")
    with pytest.raises(OutputError):
        res.write_metrics_json(blocker / "metrics.json")
    assert blocker.read_text() == "not a folder"
    with pytest.raises(OutputError, match="no saved result"):
        SimulationResult.load(tmp_path / "missing")


def test_shapes_are_checked_and_truncation_keeps_the_prefix():
    res = _circle_result()
    with pytest.raises(StateError, match=r"torque_cmd_Nm must have shape \(3000, 3\)"):
        SimulationResult(
            **{
                **{f: getattr(res, f) for f in res.__dataclass_fields__},
                "torque_cmd_Nm": np.zeros((3000, 2)),
            }
        )
    short = res.truncated(100)
    assert short.n_samples == 100
    np.testing.assert_array_equal(short.q, res.q[:100])
    assert short.final_t_s == res.final_t_s


def test_divergence_cause():
    sc = _scenario()
    q = np.zeros(10)
    q[3:7] = quat.pinocchio_xyzw_from_wxyz(quat.IDENTITY_WXYZ)
    q[2] = 1.0
    v = np.zeros(9)
    assert divergence_cause(sc, LAYOUT, 1.0, q, v) is None
    tilted = q.copy()
    tilted[3:7] = quat.pinocchio_xyzw_from_wxyz(quat.from_axis_angle([1, 0, 0], np.radians(91)))
    assert "tilt 91" in divergence_cause(sc, LAYOUT, 1.0, tilted, v)
    far = q.copy()
    far[0] = 10.5
    assert "distance 10.5" in divergence_cause(sc, LAYOUT, 1.0, far, v)
    bad = v.copy()
    bad[4] = np.inf
    assert "non-finite" in divergence_cause(sc, LAYOUT, 2.0, q, bad)


def test_zero_samples_save_load_and_metrics(tmp_path):
    """A run stopped before its first sample: the CSV has its header only, the npz loads
    back equal, the metrics say so (None where undefined)."""
    res = _circle_result().truncated(0)
    res.final_t_s, res.final_q, res.final_v = (
        0.0,
        np.r_[0, 0, 0, 0, 0, 0, 1.0, 0, 0, 0],
        np.zeros(9),
    )
    res.diagnostic = DivergenceDiagnostic(
        0.0, "StateError: non-finite command", res.final_q, res.final_v
    )
    written = res.save(tmp_path / "run", csv=True)
    assert written["csv"].read_text().splitlines() == [",".join(res.csv_columns())]
    back = SimulationResult.load(tmp_path / "run")
    assert back == res and back.n_samples == 0
    metrics = back.metrics()
    assert metrics["diverged"] is True and metrics["max_thrust_N"] is None
    assert metrics["final_position_error_m"] == pytest.approx(1.0)  # pd = (0, 0, 1)


def _npz_with(path, **arrays):
    with open(path, "wb") as fh:
        np.savez(fh, **arrays)
    return path


@pytest.mark.parametrize(
    ("make", "needle"),
    [
        (lambda p: p.write_bytes(b"just some bytes"), "not a readable result file"),
        (lambda p: np.save(open(p, "wb"), np.zeros(3)), "not an npz archive"),
        (lambda p: p.write_bytes(b"PK\x03\x04 broken zip"), "not a readable result file"),
        (lambda p: _npz_with(p, q=np.zeros(3)), "no valid metadata_json"),
        (lambda p: _npz_with(p, metadata_json=np.array("[1, 2]")), "metadata is not a table"),
        (
            lambda p: _npz_with(
                p,
                metadata_json=np.array(
                    json.dumps({"format": "quadmanip.SimulationResult", "format_version": 1})
                ),
            ),
            "incomplete result",
        ),
    ],
)
def test_loading_a_file_that_is_not_a_result_names_it(tmp_path, make, needle):
    path = tmp_path / "thing.npz"
    make(path)
    with pytest.raises(OutputError, match=needle) as exc:
        SimulationResult.load(path)
    assert "thing.npz" in str(exc.value)


def test_a_result_with_a_missing_array_or_bad_scenario_is_refused(tmp_path):
    res = _circle_result()
    written = res.save(tmp_path / "run", csv=False)
    with np.load(written["npz"]) as data:
        arrays = {k: data[k] for k in data.files}
    partial = dict(arrays)
    del partial["torque_cmd_Nm"]
    with pytest.raises(OutputError, match="incomplete result: 'torque_cmd_Nm' is missing"):
        SimulationResult.load(_npz_with(tmp_path / "partial.npz", **partial))
    meta = json.loads(str(arrays["metadata_json"]))
    meta["scenario"]["dt_s"] = "fast"
    broken = {**arrays, "metadata_json": np.array(json.dumps(meta))}
    with pytest.raises(OutputError, match="malformed result"):
        SimulationResult.load(_npz_with(tmp_path / "broken.npz", **broken))


def test_save_writes_no_csv_unless_asked(tmp_path):
    """As ``quadmanip run`` (``--csv``): the text table of every sample only on request."""
    res = _circle_result()
    written = res.save(tmp_path / "run")
    assert sorted(written) == ["npz"]
    assert sorted(p.name for p in (tmp_path / "run").iterdir()) == ["trajectory.npz"]


def test_the_recording_limit_is_one_limit_and_the_readme_states_it():
    """The memory limit of ``quadmanip run`` is that of the most samples a scenario may
    record, and the README gives both figures."""
    from pathlib import Path

    from quadmanip.results import RECORDING_LIMIT_BYTES
    from quadmanip.scenario_bounds import MAX_RECORDED_SAMPLES, RECORDED_BYTES_PER_SAMPLE

    assert RECORDING_LIMIT_BYTES == MAX_RECORDED_SAMPLES * RECORDED_BYTES_PER_SAMPLE
    readme = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    stated = f"above {MAX_RECORDED_SAMPLES:.0e} samples (about {RECORDING_LIMIT_BYTES / 1e9:.1f} GB"
    assert stated.replace("e+06", "e6") in readme.replace("\n", " ")
