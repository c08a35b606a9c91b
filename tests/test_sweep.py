"""Sweeps: one row per flight equal to that flight run alone; the same table in-process, on a
process pool and on a real dask.distributed LocalCluster; the CLI writes CSV + figure."""

from __future__ import annotations

import math
import os
from concurrent.futures import ProcessPoolExecutor

import numpy as np
import psutil
import pytest

from quadmanip import quaternion as quat
from quadmanip.cli import main
from quadmanip.scenario import Scenario
from quadmanip.simulation import ControllerConfig, simulate
from quadmanip.sweep import (
    SweepError,
    SweepSpec,
    SweepTable,
    column_label,
    convergence_time_s,
    load_sweep,
    summary_figure,
    sweep,
)

SHORT = {
    "duration_s": 0.3,
    "record_every": 10,
    "estimate_load": False,
    "load_mass_estimate_initial_kg": 0.11,
    "arm_targets": [],
    "disturbances": [],
    "pd_world_m": [0.0, 0.0, 0.0],
}

SPEC_TOML = """\
name = "tiny"
base = "paper"
metrics = ["max_tilt_deg_after_0.1s", "final_position_error_m", "tilt_convergence_time_s",
           "initial_tilt_deg", "max_abs_torque_Nm"]
metrics_after_s = 0.1
settle_tilt_deg = 5.0

[scenario]
duration_s = 0.3
record_every = 10
estimate_load = false
load_mass_estimate_initial_kg = 0.11
arm_targets = []
disturbances = []
pd_world_m = [0.0, 0.0, 0.0]

[grid]
load_mass_true_kg = [0.05, 0.11]
"initial.angular_velocity_body_rad_s" = [[0.0, 0.0, 0.0], [0.5, -0.3, 0.0]]

[figure]
x = "load_mass_true_kg"
y = "max_tilt_deg_after_0.1s"
"""


def _grid_spec(**extra) -> SweepSpec:
    fields = dict(
        base="paper",
        scenario=SHORT,
        grid={
            "load_mass_true_kg": [0.05, 0.11],
            "initial.angular_velocity_body_rad_s": [[0.0, 0.0, 0.0], [0.5, -0.3, 0.0]],
            "gains.attitude.lambda[2]": [0.025, 0.03],
        },
        metrics_after_s=0.1,
    )
    fields.update(extra)
    return SweepSpec(**fields)


@pytest.fixture(scope="module")
def local_table() -> SweepTable:
    return sweep(_grid_spec())


def test_rows_are_the_flights_run_alone(local_table):
    assert len(local_table) == 8
    assert local_table.column("flight").tolist() == list(range(8))
    row = local_table.rows[5]  # load 0.11, rates (0, 0, 0), lambda_3 0.03 (first key slowest)
    assert row["load_mass_true_kg"] == 0.11 and row["gains.attitude.lambda[2]"] == 0.03
    assert row["initial.angular_velocity_body_rad_s[0]"] == 0.0
    scenario = Scenario.from_dict({**SHORT, "base": "paper", "load_mass_true_kg": 0.11})
    config = ControllerConfig()
    config = ControllerConfig(
        attitude=type(config.attitude)(lambda_=(0.015, 0.015, 0.03)), position=config.position
    )
    alone = simulate(scenario, config=config).metrics(0.1)
    for key in ("max_tilt_deg_after_0.1s", "final_position_error_m", "max_thrust_N"):
        assert row[key] == alone[key], key
    assert row["max_abs_torque_Nm[2]"] == alone["max_abs_torque_Nm"][2]
    # reached its end (not stopped), too short (0.3 s) for the survival rule's 5 s window
    assert row["survived"] is False and row["survival_failed"] == "short_run"
    assert math.isnan(row["divergence_time_s"])
    # the swept values matter (the test can fail): rates make the vehicle tilt
    tilts = local_table.column("max_tilt_deg_after_0.1s")
    assert tilts[2] > tilts[0] + 0.1
    assert "wall_time_s" not in local_table.columns  # not deterministic: not in the table


def test_process_pool_gives_the_same_table(local_table):
    with ProcessPoolExecutor(2) as pool:
        table = sweep(_grid_spec(), executor=pool, chunk_size=3)
    assert table == local_table


def test_batched_chunks_agree_with_single_runs_and_are_reproducible(local_table):
    """batched = true: each chunk flies as one batch; rows agree with the single runs to
    round-off, and the same chunk size gives the same table in-process and on a pool."""
    spec = _grid_spec(batched=True, chunk_size=4)
    here = sweep(spec)
    with ProcessPoolExecutor(2) as pool:
        assert sweep(spec, executor=pool) == here
    assert here.columns == local_table.columns
    for a, b in zip(here.rows, local_table.rows, strict=True):
        for c in here.columns:
            x, y = a[c], b[c]
            if isinstance(y, float) and math.isfinite(y):
                assert abs(x - y) <= 1e-9 * max(1.0, abs(y)), (c, x, y)
            else:
                assert x == y or (x != x and y != y), (c, x, y)


def test_dask_local_cluster_gives_the_same_table(local_table):
    distributed = pytest.importorskip("distributed", reason="the 'cluster' extra is needed")
    me = psutil.Process(os.getpid())
    before = {p.pid for p in me.children(recursive=True)}
    cluster = distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
    )
    try:
        with distributed.Client(cluster) as client:
            workers = client.scheduler_info()["workers"]
            assert len(workers) == 2
            table = sweep(_grid_spec(), executor=client.get_executor(), chunk_size=2)
    finally:
        cluster.close()
    assert table == local_table
    # The workers (and their nannies) are gone; Python's multiprocessing resource tracker
    # stays with this process until it exits (it is not a worker).
    new = [p for p in me.children(recursive=True) if p.pid not in before]
    workers = [p for p in new if "resource_tracker" not in " ".join(_cmdline(p))]
    gone, alive = psutil.wait_procs(workers, timeout=10)
    assert not alive, [_cmdline(p) for p in alive]


def _cmdline(p: psutil.Process) -> list[str]:
    try:
        return p.cmdline()
    except psutil.Error:
        return []


def test_random_draws_are_reproducible_and_in_their_band():
    spec = SweepSpec(
        base="paper",
        scenario=SHORT,
        random=[
            {"count": 200, "initial.quat_wxyz": {"distribution": "uniform_quaternion"}},
            {
                "count": 100,
                "initial.quat_wxyz": {
                    "distribution": "uniform_quaternion",
                    "min_tilt_deg": 150.0,
                },
                "initial.angular_velocity_body_rad_s": {
                    "distribution": "uniform_ball",
                    "radius": 1.0,
                },
            },
        ],
        seed=3,
    )
    values = spec.values()
    assert values == SweepSpec(**{**_fields(spec), "seed": 3}).values()
    assert values != SweepSpec(**{**_fields(spec), "seed": 4}).values()
    q = np.array([v["initial.quat_wxyz"] for v in values])
    tilt = np.degrees(np.arccos(np.clip(quat.rotation_matrix(q)[:, 2, 2], -1, 1)))
    assert np.all(tilt[200:] >= 150.0 - 1e-9)
    # uniform on S³: cos(tilt) is uniform on [-1, 1] (mean 0, variance 1/3)
    c = np.cos(np.radians(tilt[:200]))
    assert abs(c.mean()) < 0.15 and abs(c.var() - 1.0 / 3.0) < 0.06
    rates = np.array([v["initial.angular_velocity_body_rad_s"] for v in values[200:]])
    assert np.all(np.linalg.norm(rates, axis=1) <= 1.0)
    flights = spec.flights()
    assert len(flights) == 300 and flights[250].scenario.initial.quat_wxyz == tuple(q[250])


def _fields(spec: SweepSpec) -> dict:
    return {
        "base": spec.base,
        "scenario": spec.scenario,
        "random": spec.random,
    }


def test_a_diverging_flight_is_diagnosed_in_its_row():
    table = sweep(
        base="paper",
        scenario=SHORT,
        grid={"initial.quat_wxyz": [[1.0, 0.0, 0.0, 0.0], [0.5, 0.8660254037844386, 0.0, 0.0]]},
        metrics=["initial_tilt_deg", "tilt_convergence_time_s"],
        metrics_after_s=0.1,
    )
    ok, bad = table.rows
    assert ok["survival_failed"] == "short_run" and ok["tilt_convergence_time_s"] == 0.0
    assert math.isnan(ok["divergence_time_s"])
    assert bad["survived"] is False and abs(bad["initial_tilt_deg"] - 120.0) < 1e-9
    assert bad["survival_failed"] == "stopped" and "tilt" in bad["survival_detail"]
    assert "tilt" in bad["divergence_cause"] and bad["divergence_time_s"] <= 0.01
    assert math.isnan(bad["tilt_convergence_time_s"])


@pytest.fixture(scope="module")
def figure_table() -> SweepTable:
    """A real sweep grouped by a gain: two of its flights per true load start tilted 120°
    and are stopped at once (four stopped flights, two at each x)."""
    return sweep(
        base="paper",
        scenario=SHORT,
        grid={
            "load_mass_true_kg": [0.05, 0.11],
            "gains.position.z.a1": [2.1, 2.4],
            "initial.quat_wxyz": [[1.0, 0.0, 0.0, 0.0], [0.5, 0.8660254037844386, 0.0, 0.0]],
        },
        metrics=["max_horizontal_error_m_after_0.1s", "tilt_convergence_time_s",
                 "max_abs_torque_Nm"],
        metrics_after_s=0.1,
        figure={"x": "load_mass_true_kg", "y": "max_horizontal_error_m_after_0.1s",
                "group": "gains.position.z.a1"},
    )


def test_summary_figure_labels_in_words_with_units(figure_table):
    """Axis labels are words with units, never the raw column names; the legend names the
    grouping parameter by its whole path and its value."""
    (ax,) = summary_figure(figure_table).axes
    assert ax.get_xlabel() == "true load mass [kg]"
    assert ax.get_ylabel() == "max horizontal error after 0.1 s [m]"
    texts = [t.get_text() for t in ax.get_legend().get_texts()]
    assert "gains.position.z.a1 = 2.1" in texts and "gains.position.z.a1 = 2.4" in texts, texts
    (ax,) = summary_figure(figure_table, y="max_abs_torque_Nm", x="initial.quat_wxyz[0]").axes
    assert ax.get_ylabel() == "max |Γ1| [N·m]" and ax.get_xlabel() == "initial.quat_wxyz[0]"


@pytest.mark.parametrize(
    ("column", "label"),
    [
        ("max_horizontal_error_m_after_15s", "max horizontal error after 15 s [m]"),
        ("max_tilt_deg_after_15s", "max tilt after 15 s [deg]"),
        ("tilt_convergence_time_s", "time to settle below 5° tilt [s]"),
        ("initial_rate_rad_s", "initial body rate |ω| [rad/s]"),
        ("max_thrust_N", "max thrust [N]"),
        ("max_abs_torque_Nm[2]", "max |Γ3| [N·m]"),
        ("rotor_saturation_fraction", "share of the run with a rotor saturated"),
        ("arm_targets[0].angles_deg[1]", "arm_targets[0].angles_deg[1] [deg]"),
        ("gains.position.z.a1", "gains.position.z.a1"),
    ],
)
def test_column_labels(column, label):
    assert column_label(column, _grid_spec()) == label


def test_summary_figure_draws_every_stopped_flight(figure_table):
    """The four stopped flights (two at each true load) are four ✕, none on another, each in
    its group's colour, counted in the legend."""
    stopped = [r for r in figure_table.rows if math.isfinite(r["divergence_time_s"])]
    assert len(stopped) == 4
    (ax,) = summary_figure(figure_table).axes
    (marks,) = [c for c in ax.collections if c.get_gid() == "stopped"]
    points = marks.get_offsets()
    assert len(points) == 4 and len({tuple(p) for p in points.tolist()}) == 4, points
    assert sorted(points[:, 0].tolist()) == [0.05, 0.05, 0.11, 0.11]
    colours = {tuple(c) for c in marks.get_edgecolors().round(3).tolist()}
    assert len(colours) == 2  # one per value of the gain
    assert "not survived: stopped (4)" in [t.get_text() for t in ax.get_legend().get_texts()]


def test_convergence_time():
    t = np.arange(6) * 0.5
    assert convergence_time_s(t, np.array([0, 0, 1, 0, 1, 1], bool)) == 2.0
    assert convergence_time_s(t, np.ones(6, bool)) == 0.0
    assert math.isnan(convergence_time_s(t, np.array([1, 1, 1, 1, 1, 0], bool)))
    assert math.isnan(convergence_time_s(t, np.ones(6, bool), completed=False))


def test_cli_writes_table_and_figure(tmp_path, capsys):
    spec = tmp_path / "tiny.toml"
    spec.write_text(SPEC_TOML)
    out = tmp_path / "out"
    assert main(["sweep", str(spec), "--out", str(out), "--no-progress"]) == 0
    assert "4 flights, 0 survived, 0 stopped" in capsys.readouterr().out  # 0.3 s: short_run
    names = [".quadmanip-manifest.json", "tiny.csv", "tiny.png"]  # no partial table left
    assert sorted(p.name for p in out.iterdir()) == names
    back = SweepTable.read_csv(out / "tiny.csv")
    direct = sweep(load_sweep(spec))
    assert back.columns == direct.columns
    assert back == SweepTable(direct.columns, direct.rows)  # the CSV holds every digit
    assert (out / "tiny.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.parametrize(
    "change, message",
    [
        ('"initial.nope" = [1]', "unknown key 'nope'"),
        ("load_mass_true_kg = [-1.0]", "flight 0 (load_mass_true_kg = -1.0)"),
        ("load_mass_true_kg = [0.5]", "outside the load range the gains are certified"),
        ('"gains.attitude.lambda" = [[0.0, 0.1, 0.1]]', "flight 0"),
        ('"gains.position.w.a1" = [1.0]', "unknown key 'w' in [gains.position]"),
        ("load_mass_true_kg = []", "non-empty list"),
    ],
)
def test_cli_bad_specs_exit_2_and_write_nothing(tmp_path, capsys, change, message):
    text = SPEC_TOML.split("[grid]")[0] + "[grid]\n" + change + "\n"
    spec = tmp_path / "bad.toml"
    spec.write_text(text)
    out = tmp_path / "out"
    assert main(["sweep", str(spec), "--out", str(out), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1, err
    assert not out.exists()


def test_bad_spec_values_name_the_key():
    with pytest.raises(SweepError, match="exactly one of grid and random"):
        SweepSpec(scenario=SHORT)
    with pytest.raises(SweepError, match="unknown metric 'nope'"):
        _grid_spec(metrics=["nope"])
    with pytest.raises(SweepError, match="distribution 'gauss' is not one of"):
        SweepSpec(random=[{"count": 2, "yaw_rad": {"distribution": "gauss"}}])
    with pytest.raises(SweepError, match=r"random\[0\].count must be an integer >= 1"):
        SweepSpec(random=[{"count": 0, "yaw_rad": {"distribution": "uniform"}}])
    with pytest.raises(SweepError, match="executor must be a concurrent.futures.Executor"):
        sweep(_grid_spec(), executor=object())
