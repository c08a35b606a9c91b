"""Nothing lost: a sweep (or a study) that is killed keeps every finished flight in
``<name>.partial.csv``, and ``--resume`` flies only the missing ones and writes the same table
as an uninterrupted sweep; a stopped comparison keeps its finished rows; progress advances
with every flight (sweep and compare).

Waits are on states (a number of rows in the partial file, a line), never on durations.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

import quadmanip
import quadmanip.sweep.run as sweep_run
from quadmanip.cli import main
from quadmanip.sweep import SweepSpec, sweep

REPO = Path(quadmanip.__file__).resolve().parents[1]
ENV = {**os.environ, "PYTHONPATH": str(REPO), "PYTHONUNBUFFERED": "1"}
SAFETY_S = 180.0

SPEC = """\
name = "six"
base = "paper"
metrics = ["max_abs_yaw_deg", "final_position_error_m", "max_abs_torque_Nm"]
metrics_after_s = 0.1
[scenario]
duration_s = 1.0
record_every = 10
estimate_load = false
load_mass_estimate_initial_kg = 0.11
arm_targets = []
disturbances = []
[grid]
yaw_rad = [0.0, 0.02, 0.04, 0.06, 0.08, 0.1]
"""


def _data_lines(path: Path) -> int:
    try:
        text = path.read_text()
    except OSError:
        return 0
    return max(0, text.count("\n") - 1)


def _wait_rows(proc: subprocess.Popen, path: Path, rows: int) -> None:
    deadline = time.monotonic() + SAFETY_S
    while _data_lines(path) < rows:
        assert proc.poll() is None, "the sweep ended before it could be killed"
        assert time.monotonic() < deadline, f"{rows} rows never appeared in {path}"
        time.sleep(0.02)


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory) -> bytes:
    folder = tmp_path_factory.mktemp("full")
    (folder / "six.toml").write_text(SPEC)
    assert main(["sweep", str(folder / "six.toml"), "--out", str(folder / "out"),
                 "--no-progress"]) == 0  # fmt: skip
    return (folder / "out" / "six.csv").read_bytes()


@pytest.mark.parametrize("workers", ["1", "2"])
def test_a_killed_sweep_resumes_to_the_uninterrupted_table(tmp_path, uninterrupted, monkeypatch,
                                                           capsys, workers):  # fmt: skip
    (tmp_path / "six.toml").write_text(SPEC)
    out = tmp_path / "out"
    proc = subprocess.Popen(
        [sys.executable, "-m", "quadmanip", "sweep", "six.toml", "--out", str(out),
         "--no-progress", "--workers", workers],
        cwd=tmp_path, env=ENV, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )  # fmt: skip
    try:
        _wait_rows(proc, out / "six.partial.csv", 2)
        proc.send_signal(signal.SIGKILL)
    finally:
        proc.wait()
    kept = _data_lines(out / "six.partial.csv")
    assert 2 <= kept < 6 and not (out / "six.csv").exists()

    flown = []
    real = sweep_run.fly_chunk

    def counting(chunk, *args, **kwargs):
        flown.extend(f[0] for f in chunk)
        return real(chunk, *args, **kwargs)

    monkeypatch.setattr(sweep_run, "fly_chunk", counting)
    assert main(["sweep", str(tmp_path / "six.toml"), "--out", str(out), "--no-progress",
                 "--resume"]) == 0  # fmt: skip
    # the rows proved in the manifest are kept (a row written in the instant before SIGKILL,
    # before its proof, is flown again)
    import re

    proved = int(re.search(r"resuming: (\d+) of 6 flights already flown",
                           capsys.readouterr().out).group(1))  # fmt: skip
    assert 1 <= proved <= kept
    assert len(flown) == 6 - proved  # only the missing flights flew
    assert (out / "six.csv").read_bytes() == uninterrupted
    assert not (out / "six.partial.csv").exists()


def test_sigterm_keeps_the_finished_flights_and_says_where(tmp_path, uninterrupted):
    (tmp_path / "six.toml").write_text(SPEC)
    out = tmp_path / "out"
    proc = subprocess.Popen(
        [sys.executable, "-m", "quadmanip", "sweep", "six.toml", "--out", str(out),
         "--no-progress"],
        cwd=tmp_path, env=ENV, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        _wait_rows(proc, out / "six.partial.csv", 1)
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=SAFETY_S)
    finally:
        proc.kill()
        proc.wait()
    assert proc.returncode == 128 + signal.SIGTERM, err
    kept = _data_lines(out / "six.partial.csv")
    assert f"stopped by SIGTERM; {kept} of 6 flights kept in" in err and "--resume" in err, err
    assert "Traceback" not in err
    assert main(["sweep", str(tmp_path / "six.toml"), "--out", str(out), "--no-progress",
                 "--resume"]) == 0  # fmt: skip
    assert (out / "six.csv").read_bytes() == uninterrupted


def test_a_flight_that_fails_late_keeps_the_earlier_ones(tmp_path, monkeypatch, capsys):
    (tmp_path / "six.toml").write_text(SPEC)
    out = tmp_path / "out"
    real = sweep_run.fly_chunk

    def failing_fifth(chunk, *args, **kwargs):
        if chunk[0][0] == 4:
            raise RuntimeError("a bug in flight 4")
        return real(chunk, *args, **kwargs)

    monkeypatch.setattr(sweep_run, "fly_chunk", failing_fifth)
    with pytest.raises(RuntimeError, match="a bug in flight 4"):  # a bug keeps its traceback
        main(["sweep", str(tmp_path / "six.toml"), "--out", str(out), "--no-progress"])
    assert _data_lines(out / "six.partial.csv") == 4


def test_resume_refuses_rows_of_a_changed_sweep(tmp_path, capsys):
    (tmp_path / "six.toml").write_text(SPEC)
    out = tmp_path / "out"
    (out).mkdir()
    from quadmanip.sweep_cli import PartialTable

    partial = PartialTable(out, "six.partial.csv", "sweep:six", "another-fingerprint")
    partial.start()
    partial.add({"flight": 0, "yaw_rad": 0.0})
    before = (out / "six.partial.csv").read_bytes()
    code = main(["sweep", str(tmp_path / "six.toml"), "--out", str(out), "--resume"])
    err = capsys.readouterr().err
    assert code == 2 and "holds flights of another version of this sweep" in err, err
    assert (out / "six.partial.csv").read_bytes() == before


def test_a_partial_table_you_edited_is_not_trusted(tmp_path, capsys):
    """A partial file whose bytes no longer match its record is yours: --resume refuses to
    overwrite it (and never reads rows it cannot prove)."""
    (tmp_path / "six.toml").write_text(SPEC)
    out = tmp_path / "out"
    proc = subprocess.Popen(
        [sys.executable, "-m", "quadmanip", "sweep", "six.toml", "--out", str(out),
         "--no-progress"], cwd=tmp_path, env=ENV, stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )  # fmt: skip
    try:
        _wait_rows(proc, out / "six.partial.csv", 1)
        proc.send_signal(signal.SIGKILL)
    finally:
        proc.wait()
    path = out / "six.partial.csv"
    path.write_bytes(b"flight,yaw_rad\n0,999\n" + path.read_bytes())
    code = main(["sweep", str(tmp_path / "six.toml"), "--out", str(out), "--resume"])
    assert code == 2 and "is not a file quadmanip wrote" in capsys.readouterr().err
    assert path.read_bytes().startswith(b"flight,yaw_rad\n0,999\n")


# ----------------------------------------------------------------------------- progress
def test_sweep_progress_follows_every_flight_on_an_executor():
    from concurrent.futures import ThreadPoolExecutor

    spec = SweepSpec(
        base="paper",
        scenario={"duration_s": 0.05, "estimate_load": False, "arm_targets": [],
                  "disturbances": [], "load_mass_estimate_initial_kg": 0.11},
        grid={"yaw_rad": [0.0, 0.01, 0.02, 0.03, 0.04]},
        metrics=["max_abs_yaw_deg"],
        metrics_after_s=0.01,
        chunk_size=5,
    )  # fmt: skip
    calls, rows = [], []
    with ThreadPoolExecutor(2) as pool:
        table = sweep(spec, executor=pool, on_chunk=lambda d, n: calls.append((d, n)),
                      on_row=rows.append)  # fmt: skip
    assert [d for d, _ in sorted(calls)] == [1, 2, 3, 4, 5]  # one step per flight
    assert sorted(r["flight"] for r in rows) == [0, 1, 2, 3, 4]
    assert len(table) == 5


def test_compare_shows_progress_per_flight(tmp_path):
    (tmp_path / "s.toml").write_text(
        'base = "paper"\nname = "s"\nduration_s = 0.2\nestimate_load = false\n'
        "load_mass_estimate_initial_kg = 0.11\narm_targets = []\ndisturbances = []\n"
    )
    done = subprocess.run(
        [sys.executable, "-m", "quadmanip", "compare", "s.toml", "--variants",
         "paper,geometric", "--workers", "1", "--out", "out"],
        cwd=tmp_path, env=ENV, capture_output=True, text=True, timeout=SAFETY_S,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert "1/2" in done.stderr and "2/2" in done.stderr, done.stderr
    assert not (tmp_path / "out" / "compare.partial.csv").exists()


def test_a_stopped_comparison_keeps_its_finished_rows(tmp_path):
    (tmp_path / "s.toml").write_text(
        'base = "paper"\nname = "s"\nduration_s = 3.0\nestimate_load = false\n'
        "load_mass_estimate_initial_kg = 0.11\narm_targets = []\ndisturbances = []\n"
    )
    out = tmp_path / "out"
    proc = subprocess.Popen(
        [sys.executable, "-m", "quadmanip", "compare", "s.toml", "--variants",
         "paper,geometric,no_estimation,no_feedforward", "--workers", "1", "--out", str(out),
         "--no-progress"],
        cwd=tmp_path, env=ENV, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        _wait_rows(proc, out / "compare.partial.csv", 1)
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=SAFETY_S)
    finally:
        proc.kill()
        proc.wait()
    kept = _data_lines(out / "compare.partial.csv")
    assert proc.returncode == 128 + signal.SIGTERM, err
    assert 1 <= kept < 4 and f"{kept} of 4 flights kept" in err, err
    assert (out / "compare.partial.csv").read_text().splitlines()[1].startswith("s,paper,")


COMPARE_SCENARIO = (
    'base = "paper"\nname = "s"\nduration_s = 2.0\nestimate_load = false\n'
    "load_mass_estimate_initial_kg = 0.11\narm_targets = []\ndisturbances = []\n"
)
VARIANTS = "paper,geometric,no_estimation"


def test_a_killed_comparison_resumes_to_the_uninterrupted_files(tmp_path, monkeypatch, capsys):
    import quadmanip.compare as compare_mod

    (tmp_path / "s.toml").write_text(COMPARE_SCENARIO)
    full = tmp_path / "full"
    assert main(["compare", str(tmp_path / "s.toml"), "--variants", VARIANTS, "--workers", "1",
                 "--out", str(full), "--no-progress"]) == 0  # fmt: skip
    out = tmp_path / "out"
    proc = subprocess.Popen(
        [sys.executable, "-m", "quadmanip", "compare", "s.toml", "--variants", VARIANTS,
         "--workers", "1", "--out", str(out), "--no-progress"],
        cwd=tmp_path, env=ENV, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )  # fmt: skip
    try:
        _wait_rows(proc, out / "compare.partial.csv", 1)
        proc.send_signal(signal.SIGKILL)
    finally:
        proc.wait()
    kept = len(list(out.glob("compare.partial.*.npz")))
    assert 1 <= kept < 3

    flown = []
    real = compare_mod.run_variant
    monkeypatch.setattr(compare_mod, "run_variant",
                        lambda sc, v: flown.append(v) or real(sc, v))  # fmt: skip
    capsys.readouterr()
    assert main(["compare", str(tmp_path / "s.toml"), "--variants", VARIANTS, "--workers", "1",
                 "--out", str(out), "--no-progress", "--resume"]) == 0  # fmt: skip
    import re

    proved = int(re.search(r"resuming: (\d+) of 3 flights already flown",
                           capsys.readouterr().out).group(1))  # fmt: skip
    assert 1 <= proved <= kept  # a flight saved in the instant before SIGKILL, unproved, flies
    assert len(flown) == 3 - proved
    for name in ("compare.csv", "compare.md", "overlay_s.png"):
        assert (out / name).read_bytes() == (full / name).read_bytes(), name
    assert not list(out.glob("compare.partial*"))


def test_a_library_sweep_interrupted_keeps_its_rows_and_resumes(monkeypatch):
    spec = SweepSpec(
        base="paper",
        scenario={"duration_s": 0.05, "estimate_load": False, "arm_targets": [],
                  "disturbances": [], "load_mass_estimate_initial_kg": 0.11},
        grid={"yaw_rad": [0.0, 0.01, 0.02, 0.03]},
        metrics=["max_abs_yaw_deg"],
        metrics_after_s=0.01,
    )  # fmt: skip
    full = sweep(spec)
    real = sweep_run.fly_chunk

    def ctrl_c_at_third(chunk, *args, **kwargs):
        if chunk[0][0] == 2:
            raise KeyboardInterrupt
        return real(chunk, *args, **kwargs)

    monkeypatch.setattr(sweep_run, "fly_chunk", ctrl_c_at_third)
    with pytest.raises(KeyboardInterrupt) as exc:
        sweep(spec)
    kept = exc.value.partial_table
    assert [r["flight"] for r in kept.rows] == [0, 1]
    monkeypatch.setattr(sweep_run, "fly_chunk", real)
    assert sweep(spec, done=kept.by_flight()) == full


def test_a_library_comparison_interrupted_keeps_its_runs(monkeypatch, tmp_path):
    import quadmanip.compare as compare_mod

    (tmp_path / "s.toml").write_text(COMPARE_SCENARIO.replace("2.0", "0.1"))
    real = compare_mod.run_variant

    def ctrl_c_at_second(scenario, variant):
        if variant == "geometric":
            raise KeyboardInterrupt
        return real(scenario, variant)

    monkeypatch.setattr(compare_mod, "run_variant", ctrl_c_at_second)
    with pytest.raises(KeyboardInterrupt) as exc:
        compare_mod.compare([str(tmp_path / "s.toml")], ["paper", "geometric"])
    assert list(exc.value.partial_runs) == [0]
    assert exc.value.partial_runs[0].row["variant"] == "paper"


def test_a_stop_signal_swallowed_by_a_finaliser_still_stops_the_sweep(monkeypatch):
    """A signal handler may run inside a finaliser, where Python only prints the exception:
    the stop is remembered and raised at the next finished flight."""
    from quadmanip import _lifeline

    spec = SweepSpec(
        base="paper",
        scenario={"duration_s": 0.02, "estimate_load": False, "arm_targets": [],
                  "disturbances": [], "load_mass_estimate_initial_kg": 0.11},
        grid={"yaw_rad": [0.0, 0.01, 0.02]}, metrics=["max_abs_yaw_deg"], metrics_after_s=0.01,
    )  # fmt: skip
    real = sweep_run.fly_chunk

    def swallowed_stop_after_first(chunk, *args, **kwargs):
        rows = real(chunk, *args, **kwargs)
        if chunk[0][0] == 0:
            try:
                _lifeline.request_stop(signal.SIGTERM)
            except _lifeline.Terminated:
                pass  # what a finaliser does with it
        return rows

    monkeypatch.setattr(sweep_run, "fly_chunk", swallowed_stop_after_first)
    try:
        with pytest.raises(_lifeline.Terminated) as exc:
            sweep(spec)
    finally:
        _lifeline.clear_stop()
    assert [r["flight"] for r in exc.value.partial_table.rows] == [0]  # kept, then stopped
