"""The studies shipped in quadmanip/studies/ load, plan the flights the README describes, and
fly: two flights of each, shortened, through the sweep machinery (batched as shipped)."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

import quadmanip
from quadmanip.sweep import SweepTable, fly_chunk, load_sweep, summary_figure

STUDIES = Path(quadmanip.__file__).resolve().parent / "studies"


@pytest.mark.parametrize(
    ("name", "flights"),
    [("domain_of_attraction", 500), ("load_arm_envelope", 30), ("load_sensitivity", 12)],
)
def test_a_shipped_study_plans_its_flights_and_flies(name, flights):
    spec = load_sweep(STUDIES / f"{name}.toml")
    planned = spec.flights()
    assert len(planned) == flights
    short = []
    for f in planned[:2]:
        sc = f.scenario
        keep = min(sc.duration_s, 0.5)
        sc = sc.replace(
            duration_s=keep,
            arm_targets=tuple(a for a in sc.arm_targets if a.time_s < keep),
            disturbances=tuple(d for d in sc.disturbances if d.start_s + d.duration_s <= keep),
            estimate_load=False,
        )
        short.append((f.index, f.values, sc, f.config))
    settings = {
        "metrics_after_s": 0.0,
        "settle_tilt_deg": spec.settle_tilt_deg,
        "settle_position_error_m": spec.settle_position_error_m,
    }
    rows = fly_chunk(short, spec.metric_names(), settings, batched=spec.batched)
    assert len(rows) == 2
    for row in rows:
        assert row["survived"] in (True, False)
        assert any(isinstance(v, float) and math.isfinite(v) for v in row.values())


def test_the_load_sensitivity_figure_data_is_what_the_shipped_study_flies():
    """The README's load-sensitivity figure is drawn from notebooks/figures/ CSV: two of its
    rows (0.05 kg and the paper's 0.110 kg, the headline 0.291 m) flown again, unshortened,
    from the shipped study."""
    import csv

    spec = load_sweep(STUDIES / "load_sensitivity.toml")
    planned = spec.flights()
    path = Path(__file__).resolve().parents[1] / "notebooks" / "figures" / "load_sensitivity.csv"
    with open(path, newline="") as fh:
        stored = {int(r["flight"]): r for r in csv.DictReader(fh)}
    assert len(stored) == len(planned) == 12
    settings = {
        "metrics_after_s": spec.metrics_after_s,
        "settle_tilt_deg": spec.settle_tilt_deg,
        "settle_position_error_m": spec.settle_position_error_m,
    }
    picked = [f for f in planned if f.values["load_mass_true_kg"] in (0.05, 0.11)]
    rows = fly_chunk(
        [(f.index, f.values, f.scenario, f.config) for f in picked],
        spec.metric_names(),
        settings,
        batched=spec.batched,
    )
    for row in rows:
        old = stored[row["flight"]]
        for name in ("max_horizontal_error_m_after_15s", "load_mass_estimate_kg"):
            assert row[name] == pytest.approx(float(old[name]), rel=1e-6), (row["flight"], name)
    paper = next(r for r in rows if r["load_mass_true_kg"] == 0.11)
    assert round(paper["max_horizontal_error_m_after_15s"], 3) == 0.291  # the README's figure


FIGURES = Path(__file__).resolve().parents[1] / "notebooks" / "figures"


def _study_table(name: str) -> SweepTable:
    """The README's table of the shipped study ``name`` (notebooks/figures/<name>.csv, what
    ``quadmanip sweep quadmanip/studies/<name>.toml`` wrote) with its spec."""
    back = SweepTable.read_csv(FIGURES / f"{name}.csv")
    return SweepTable(back.columns, back.rows, load_sweep(STUDIES / f"{name}.toml"))


def test_the_domain_of_attraction_figure_draws_its_criteria():
    """Its axes in words and units, a dashed line at the 5° settle tilt (x: initial tilt) and
    one at 15 s (y: the time to settle), and a legend that counts the flights by outcome."""
    table = _study_table("domain_of_attraction")
    (ax,) = summary_figure(table).axes
    assert ax.get_xlabel() == "initial tilt [deg]"
    assert ax.get_ylabel() == "time to settle below 5° tilt [s]"
    vertical = [ln for ln in ax.get_lines() if list(ln.get_xdata()) == [5.0, 5.0]]
    horizontal = [ln for ln in ax.get_lines() if list(ln.get_ydata()) == [15.0, 15.0]]
    assert len(vertical) == 1 and len(horizontal) == 1
    texts = [t.get_text() for t in ax.get_legend().get_texts()]
    assert texts == [
        "flown to the end (142)",
        "not survived, not stopped (131)",
        "not survived: stopped (358)",
        "settled: tilt < 5°",
        "15 s: the metrics 'after 15 s' start",
    ], texts
    assert ax.get_ylim()[1] > 15.0  # the 15 s line and the stopped flights above it shown


def test_the_load_arm_envelope_figure_draws_each_stopped_flight():
    """The four flights stopped at 0.2 kg are four ✕ (not one), each in its pose's colour; the
    legend names the pose by its parameter path; the axes are in words with units."""
    table = _study_table("load_arm_envelope")
    (ax,) = summary_figure(table).axes
    assert ax.get_xlabel() == "true load mass [kg]"
    assert ax.get_ylabel() == "max horizontal error after 15 s [m]"
    (marks,) = [c for c in ax.collections if c.get_gid() == "stopped"]
    points = marks.get_offsets()
    assert len(points) == 4 and len({tuple(p) for p in points.tolist()}) == 4
    assert set(points[:, 0].tolist()) == {0.2}
    assert len({tuple(c) for c in marks.get_edgecolors().round(3).tolist()}) == 4
    texts = [t.get_text() for t in ax.get_legend().get_texts()]
    assert "arm_targets[0].angles_deg = [0, 45, 45]" in texts, texts
