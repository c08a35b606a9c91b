"""Determinism: one scenario and seed give bit-identical results, in one process and across
processes (``python -m quadmanip run``), and a result records the software versions."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pinocchio
import pytest

import quadmanip
from quadmanip.results import SimulationResult
from quadmanip.scenario import load_scenario
from quadmanip.simulation import simulate

NOISY_TOML = """\
name = "noisy_short"
duration_s = 2.0
estimate_load = false
load_mass_estimate_initial_kg = 0.05
pd_world_m = [0.2, -0.1, 1.0]

[noise]
attitude_std_rad = 0.01
rate_std_rad_s = 0.05
position_std_m = 0.01
velocity_std_m_s = 0.02
seed = {seed}

[[arm_targets]]
time_s = 0.5
angles_deg = [30.0, 60.0, 20.0]
"""


def _write(tmp_path: Path, seed: int = 7) -> Path:
    path = tmp_path / f"noisy_{seed}.toml"
    path.write_text(NOISY_TOML.format(seed=seed))
    return path


def _same_run(a: SimulationResult, b: SimulationResult) -> bool:
    """Equal in every array and field except the wall time (bit for bit)."""
    b.wall_time_s = a.wall_time_s
    return a == b


@pytest.fixture(scope="module")
def noisy(tmp_path_factory):
    path = _write(tmp_path_factory.mktemp("scenario"))
    return path, simulate(path)


def test_same_seed_twice_in_one_process_is_bit_identical(noisy):
    path, first = noisy
    second = simulate(load_scenario(path))
    assert first.seed == 7 and first.scenario.noise.enabled
    assert np.array_equal(first.q, second.q) and np.array_equal(
        first.torque_cmd_Nm, second.torque_cmd_Nm
    )
    assert _same_run(first, second)


def test_another_seed_changes_the_run(noisy, tmp_path):
    _, first = noisy
    other = simulate(_write(tmp_path, seed=8))
    assert other.seed == 8
    assert not np.array_equal(first.q, other.q)
    assert not _same_run(first, other)


def test_two_processes_give_bit_identical_files(noisy, tmp_path):
    path, in_process = noisy
    env = {**os.environ, "MPLBACKEND": "Agg"}
    outs = []
    for i in range(2):
        out = tmp_path / f"run{i}"
        proc = subprocess.run(
            [
                sys.executable,
                "-m",
                "quadmanip",
                "run",
                str(path),
                "--out",
                str(out),
                "--no-animation",
                "--no-progress",
                "--csv",
                "--save-period",
                "0",
            ],
            capture_output=True,
            text=True,
            env=env,
            timeout=120,
        )
        assert proc.returncode == 0, proc.stderr
        outs.append(out)
    with np.load(outs[0] / "trajectory.npz") as a, np.load(outs[1] / "trajectory.npz") as b:
        assert sorted(a.files) == sorted(b.files)
        for name in a.files:
            if name != "metadata_json":  # holds the wall time
                assert np.array_equal(a[name], b[name], equal_nan=a[name].dtype.kind == "f"), name
    first, second = (SimulationResult.load(o) for o in outs)
    assert _same_run(first, second)
    assert _same_run(in_process, first), "the CLI run differs from the in-process run"
    csv = [(o / "trajectory.csv").read_bytes() for o in outs]
    assert csv[0] == csv[1]


def test_versions_are_recorded_and_survive_save_and_load(noisy, tmp_path):
    _, result = noisy
    assert result.versions["quadmanip"] == quadmanip.__version__
    assert result.versions["pinocchio"] == pinocchio.__version__
    assert result.versions["numpy"] == np.__version__
    assert result.versions["python"] == ".".join(map(str, sys.version_info[:3]))
    result.save(tmp_path)
    loaded = SimulationResult.load(tmp_path)
    assert loaded.versions == result.versions
    assert loaded == result
