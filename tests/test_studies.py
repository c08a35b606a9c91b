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
