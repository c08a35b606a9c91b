"""The studies shipped in quadmanip/studies/ load, plan the flights the README describes, and
fly: two flights of each, shortened, through the sweep machinery (batched as shipped)."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

import quadmanip
from quadmanip.sweep import fly_chunk, load_sweep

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
