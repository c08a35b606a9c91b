"""``quadmanip bench`` says where its figures were measured: the real command (``--quick``)."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def test_bench_records_the_machine_next_to_its_figures(tmp_path):
    out = tmp_path / "bench.json"
    proc = subprocess.run(
        [sys.executable, "-m", "quadmanip", "bench", "--quick", "--out", str(out)],
        env={**os.environ, "PYTHONPATH": str(REPO)},
        capture_output=True,
        text=True,
        timeout=3600,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    figures = json.loads(out.read_text())
    info = figures["machine"]
    assert info["cpu_count"] == os.cpu_count()
    assert info["cpus_usable"] == len(os.sched_getaffinity(0))
    for key in ("load_average_before", "load_average_after"):
        assert len(info[key]) == 3 and all(x >= 0.0 for x in info[key]), info
    import quadmanip.kernels

    assert info["kernels"] == figures["kernels"] == quadmanip.kernels.ACTIVE
    from quadmanip.bench import STAGES

    said = [line for line in proc.stderr.splitlines() if line.startswith("bench ")]
    assert [re.sub(r" \.\.\. \(\d+ s so far\)$", "", line) for line in said] == [
        f"bench {n}/{len(STAGES)}: {stage}" for n, stage in enumerate(STAGES, start=1)
    ], proc.stderr
    first = proc.stdout.splitlines()[0]
    load = r"\d+(\.\d+)? / \d+(\.\d+)? / \d+(\.\d+)?"
    assert re.fullmatch(
        rf"measured on {os.cpu_count()} logical CPUs \({info['cpus_usable']} usable\), load "
        rf"average \(1 / 5 / 15 min\) {load} before, {load} after; kernels "
        rf"{info['kernels']}",
        first,
    ), first
