"""``quadmanip run`` on bad input: exit code 2, one line on stderr, the output folder as it was.

(``check-gains`` is tested in test_certifier.py; a diverging run in test_faults.py.)
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from quadmanip.cli import main
from quadmanip.outputs import RUN_FILES
from quadmanip.results import SimulationResult

SHORT_TOML = """\
name = "short"
duration_s = 0.2
estimate_load = false
"""


def _snapshot(folder: Path) -> dict[str, tuple[bytes, int]]:
    """Every entry under ``folder`` with its bytes and modification time."""
    if not folder.exists():
        return {}
    return {
        str(p.relative_to(folder)): (
            p.read_bytes() if p.is_file() else b"<dir>",
            p.stat().st_mtime_ns,
        )
        for p in sorted(folder.rglob("*"))
    }


@pytest.fixture
def out_dir(tmp_path) -> Path:
    """An existing output folder holding the files of an earlier run and a user's file."""
    out = tmp_path / "out"
    out.mkdir()
    (out / "metrics.json").write_text('{"earlier": true}\n')
    (out / "notes.txt").write_text("mine")
    return out


def _fails_cleanly(argv, capsys, out: Path, needle: str) -> str:
    before = _snapshot(out)
    parent_before = sorted(p.name for p in out.parent.iterdir())
    code = main(argv)
    captured = capsys.readouterr()
    assert code == 2, captured
    err = captured.err.strip()
    assert "\n" not in err, f"expected one line on stderr, got:\n{captured.err}"
    assert err.startswith("quadmanip run: error:") and needle in err, err
    assert "Traceback" not in captured.err
    assert _snapshot(out) == before, "the output folder changed"
    assert sorted(p.name for p in out.parent.iterdir()) == parent_before
    return err


def test_unknown_scenario_name(out_dir, capsys):
    err = _fails_cleanly(["run", "papr", "--out", str(out_dir)], capsys, out_dir, "'papr'")
    assert "'paper'" in err  # lists the built-in names


def test_unknown_key_in_a_toml_file(tmp_path, out_dir, capsys):
    toml = tmp_path / "typo.toml"
    toml.write_text('base = "paper"\nduration = 3.0\n')
    err = _fails_cleanly(["run", str(toml), "--out", str(out_dir)], capsys, out_dir, "'duration'")
    assert "duration_s" in err and "typo.toml" in err


def test_invalid_toml_syntax(tmp_path, out_dir, capsys):
    toml = tmp_path / "broken.toml"
    toml.write_text("duration_s = = 3\n")
    _fails_cleanly(["run", str(toml), "--out", str(out_dir)], capsys, out_dir, "invalid TOML")


def test_keep_open_without_meshcat(out_dir, capsys):
    _fails_cleanly(
        ["run", "paper", "--out", str(out_dir), "--keep-open"], capsys, out_dir, "--meshcat"
    )


def test_output_path_that_is_a_file(tmp_path, capsys):
    taken = tmp_path / "taken.txt"
    taken.write_text("keep")
    err = _fails_cleanly(["run", "paper", "--out", str(taken)], capsys, tmp_path, "is a file")
    assert str(taken) in err and taken.read_text() == "keep"


@pytest.mark.parametrize("where", ["under_a_file", "proc"])
def test_output_path_that_cannot_be_created(tmp_path, capsys, where):
    taken = tmp_path / "taken.txt"
    taken.write_text("keep")
    target = taken / "sub" if where == "under_a_file" else Path("/proc/quadmanip_out")
    _fails_cleanly(["run", "paper", "--out", str(target)], capsys, tmp_path, "not writable")
    assert not target.exists()


def test_load_outside_the_certified_range(tmp_path, out_dir, capsys):
    toml = tmp_path / "heavy.toml"
    toml.write_text(SHORT_TOML + "load_mass_true_kg = 0.25\n")
    err = _fails_cleanly(
        ["run", str(toml), "--out", str(out_dir), "--no-progress"], capsys, out_dir, "0.25 kg"
    )
    assert "[0, 0.11] kg" in err


def test_non_unit_initial_quaternion(tmp_path, out_dir, capsys):
    toml = tmp_path / "tilted.toml"
    toml.write_text(SHORT_TOML + "[initial]\nquat_wxyz = [0.9, 0.1, 0.0, 0.0]\n")
    _fails_cleanly(["run", str(toml), "--out", str(out_dir)], capsys, out_dir, "unit quaternion")


def test_missing_out_and_unknown_command(capsys):
    for argv in (["run", "paper"], ["fly", "paper"]):
        with pytest.raises(SystemExit) as exc:
            main(argv)
        captured = capsys.readouterr()
        assert exc.value.code == 2 and captured.err.count("\n") == 1, captured.err


def test_failure_while_writing_leaves_the_folder_as_it_was(tmp_path, out_dir, capsys, monkeypatch):
    import quadmanip.plotting

    def full_disk(*args, **kwargs):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(quadmanip.plotting, "save_figure", full_disk)
    toml = tmp_path / "short.toml"
    toml.write_text(SHORT_TOML)
    _fails_cleanly(
        ["run", str(toml), "--out", str(out_dir), "--no-progress", "--no-animation"],
        capsys,
        out_dir,
        "No space left on device",
    )
    new = tmp_path / "new_out"
    _fails_cleanly(
        ["run", str(toml), "--out", str(new), "--no-progress", "--no-animation"],
        capsys,
        new,
        "No space left on device",
    )
    assert not new.exists(), "a folder created for a failed run must be removed"


def test_a_good_run_replaces_only_its_own_files(tmp_path, out_dir, capsys):
    toml = tmp_path / "short.toml"
    toml.write_text(SHORT_TOML)
    code = main(["run", str(toml), "--out", str(out_dir), "--no-progress", "--no-animation"])
    captured = capsys.readouterr()
    assert code == 0, captured.err
    names = sorted(p.name for p in out_dir.iterdir())
    # No CSV unless --csv; no animation with --no-animation.
    assert names == sorted({*RUN_FILES, "notes.txt"} - {"animation.html", "trajectory.csv"})
    assert (out_dir / "notes.txt").read_text() == "mine"
    metrics = json.loads((out_dir / "metrics.json").read_text())
    result = SimulationResult.load(out_dir)
    assert metrics["diverged"] is False and metrics["sim_time_s"] == pytest.approx(0.2)
    # Recorded at every step (1 ms), saved every 10 ms by default.
    assert result.n_samples == 20 and np.all(np.isfinite(result.q))
    assert np.allclose(np.diff(result.t_s), 0.01)


def test_the_installed_entry_point_reports_one_line(tmp_path):
    proc = subprocess.run(
        [sys.executable, "-m", "quadmanip", "run", "no_such", "--out", str(tmp_path / "o")],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 2
    assert proc.stderr.count("\n") == 1 and "unknown scenario 'no_such'" in proc.stderr
    assert proc.stdout == "" and not (tmp_path / "o").exists()


def test_run_with_a_gains_file_uses_those_gains(tmp_path, capsys):
    """``--gains`` changes the controller: a stiffer attitude loop (not certified) is reported
    as such and commands the torque of its own gains."""
    scenario = tmp_path / "tilted.toml"
    scenario.write_text(
        SHORT_TOML.replace('"short"', '"tilted"').replace("0.2", "1.0")
        + "[initial]\nquat_wxyz = [0.9961947, 0.0871557, 0.0, 0.0]\n"
    )
    stiff = tmp_path / "stiff.toml"
    stiff.write_text(
        "[attitude]\nlambda = [0.03, 0.03, 0.05]\nrho = [6.6666667, 6.6666667, 4.0]\n"
        "inner_limit_Nm = [0.6, 0.6, 0.6]\n"
    )
    runs = {}
    for name, extra in (("default", []), ("stiff", ["--gains", str(stiff)])):
        out = tmp_path / name
        argv = ["run", str(scenario), "--out", str(out), "--no-animation", "--no-progress"]
        assert main(argv + extra) == 0
        runs[name] = SimulationResult.load(out / "trajectory.npz")
        runs[name + "_stdout"] = capsys.readouterr().out
    assert "NOT certified" in runs["stiff_stdout"]
    assert "gains from" not in runs["default_stdout"]
    # At t = 0 the vehicle is at rest, arm hanging (Γarm = 0) and qd is level, so eq. (20)
    # gives Γ1 = -λ1 ρ1 qe1: κ = 0.05 by default, 0.2 with the file's gains.
    qe1 = 0.0871557
    assert runs["default"].torque_cmd_Nm[0, 0] == pytest.approx(-0.05 * qe1, rel=1e-6)
    assert runs["stiff"].torque_cmd_Nm[0, 0] == pytest.approx(-0.2 * qe1, rel=1e-6)


def test_run_with_a_bad_gains_file(tmp_path, out_dir, capsys):
    bad = tmp_path / "bad_gains.toml"
    bad.write_text("[attitude]\nlambdaa = [0.1, 0.1, 0.1]\n")
    _fails_cleanly(
        ["run", "paper", "--out", str(out_dir), "--gains", str(bad)], capsys, out_dir, "lambdaa"
    )


def test_scenarios_lists_every_builtin_with_its_description(capsys):
    from quadmanip.scenario import builtin_scenarios, load_scenario

    assert main(["scenarios"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert [line.split()[0] for line in lines] == builtin_scenarios()
    for line, name in zip(lines, builtin_scenarios(), strict=True):
        assert line.endswith(load_scenario(name).description)
