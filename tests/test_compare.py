"""quadmanip compare: the table (Markdown, CSV) and overlay figures from real runs; bad
input refused before anything is written."""

from __future__ import annotations

import csv

import numpy as np
import pytest

from quadmanip.cli import main
from quadmanip.compare import COLUMNS, compare, event_time_s, overlay_figure, write_comparison
from quadmanip.errors import ParameterError
from quadmanip.scenario import load_scenario

SHORT = """
base = "paper"
name = "short_{tag}"
duration_s = 4.0
record_every = 5
estimate_load = false
load_mass_estimate_initial_kg = 0.110
disturbances = []
arm_targets = []

[initial]
position_world_m = [0.0, 0.0, 1.0]

[[load_mass_changes]]
time_s = 2.5
mass_kg = 0.0
"""


@pytest.fixture
def short_file(tmp_path):
    path = tmp_path / "short_a.toml"
    path.write_text(SHORT.format(tag="a"))
    return path


def test_compare_rows_and_files(short_file, tmp_path):
    runs = compare([str(short_file)], ["paper", "stiff_observer"], workers=1)
    assert [r.row["variant"] for r in runs] == ["paper", "stiff_observer"]
    for run in runs:
        assert tuple(run.row) == COLUMNS
        assert run.row["diagnostic"] == ""  # not stopped; 4 s is too short to judge survival
        assert run.row["survived"] is False and run.row["survival_failed"] == "short_run"
        assert run.row["event_s"] == 2.5
        assert run.row["peak_position_error_m"] >= run.row["rms_position_error_m"] > 0
    paper, stiff = runs  # the paper's keeps its estimate (0.11) after the drop
    assert paper.row["load_estimate_error_kg"] == pytest.approx(0.11)
    assert abs(stiff.row["load_estimate_error_kg"]) < 0.0055  # online estimate followed
    assert paper.row["estimate_settling_time_s"] is None
    assert stiff.row["estimate_settling_time_s"] < 1.5
    written = write_comparison(runs, tmp_path / "out")
    assert set(written) == {"compare.md", "compare.csv", "overlay_short_a.png"}
    with open(written["compare.csv"]) as fh:
        rows = list(csv.DictReader(fh))
    assert tuple(rows[0]) == COLUMNS and len(rows) == 2
    assert float(rows[1]["peak_torque_yaw_Nm"]) == pytest.approx(
        stiff.row["peak_torque_yaw_Nm"], rel=1e-3
    )
    md = written["compare.md"].read_text().splitlines()
    assert md[0].startswith("| scenario | variant | survived |") and len(md) == 4
    assert written["overlay_short_a.png"].read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_the_overlays_true_load_spans_the_horizon_when_the_first_variant_stops(tmp_path):
    """Released upside down, the first variant is stopped within a few steps; the overlay's
    true load is still the scenario's over its whole 4 s (with the drop at 2.5 s), not the
    first run's few samples."""
    path = tmp_path / "short_a.toml"
    upside_down = "[initial]\nquat_wxyz = [0.0, 1.0, 0.0, 0.0]\n"
    text = SHORT.format(tag="a").replace("[initial]\n", upside_down)
    path.write_text(text)
    runs = compare([str(path)], ["paper", "stiff_observer"], workers=1)
    assert runs[0].row["diagnostic"] != "" and runs[0].t_s[-1] < 1.0  # stopped early
    ax_est = overlay_figure("short_a", runs).axes[2]
    (true,) = [ln for ln in ax_est.get_lines() if ln.get_gid() == "true_load"]
    t, m = np.asarray(true.get_xdata()), np.asarray(true.get_ydata())
    assert t[0] == 0.0 and t[-1] == 4.0, t
    assert m[t < 2.5].tolist() == [0.11] * int(np.sum(t < 2.5)) and m[-1] == 0.0
    assert "true load" in [x.get_text() for x in ax_est.get_legend().get_texts()]


def test_cli_compare_with_two_workers(short_file, tmp_path, capsys):
    other = tmp_path / "short_b.toml"
    other.write_text(SHORT.format(tag="b"))
    out = tmp_path / "cmp"
    code = main(
        [
            "compare",
            str(short_file),
            str(other),
            "--out",
            str(out),
            "--variants",
            "paper,geometric",
            "--workers",
            "2",
        ]
    )
    assert code == 0
    text = capsys.readouterr().out
    rows = [line for line in text.splitlines() if line.startswith(("| short_a", "| short_b"))]
    assert len(rows) == 4, text  # 2 scenarios x 2 variants
    assert sorted(p.name for p in out.iterdir()) == [
        ".quadmanip-manifest.json",
        "compare.csv",
        "compare.md",
        "overlay_short_a.png",
        "overlay_short_b.png",
    ]


@pytest.mark.parametrize(
    "argv, message",
    [
        (["paper", "--variants", "paper,best"], "unknown controller variant 'best'"),
        (["no_such_scenario"], "no_such_scenario"),
        (["paper", "--workers", "0"], "--workers"),
    ],
)
def test_cli_compare_bad_input_exits_2_and_writes_nothing(argv, message, tmp_path, capsys):
    out = tmp_path / "cmp"
    code = main(["compare", *argv[:1], "--out", str(out), *argv[1:]])
    err = capsys.readouterr().err
    assert code == 2 and message in err and len(err.strip().splitlines()) == 1
    assert not out.exists()


def test_api_bad_input():
    with pytest.raises(ParameterError, match="unknown controller variant"):
        compare(["paper"], ["nope"])
    with pytest.raises(ParameterError, match="workers"):
        compare(["paper"], ["paper"], workers=0)
    assert event_time_s(load_scenario("paper_rotor_fault")) == 20.0
    assert event_time_s(load_scenario("paper")) == 15.0
    assert np.isclose(event_time_s(load_scenario("paper_push_2N")), 30.0)
