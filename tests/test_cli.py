"""``quadmanip run`` on bad input: exit code 2, one line on stderr, the output folder as it was.

(``check-gains`` is tested in test_certifier.py; a diverging run in test_faults.py.)
"""

from __future__ import annotations

import functools
import html
import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import quadmanip
from quadmanip.cli import main
from quadmanip.outputs import MANIFEST, RUN_FILES, run_files
from quadmanip.results import SERIES, SeriesLayout, SimulationResult

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

REPO = Path(quadmanip.__file__).resolve().parents[1]  # the package under test, for subprocesses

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
    toml = tmp_path / "earlier.toml"
    toml.write_text('name = "earlier"\nduration_s = 0.01\nestimate_load = false\n')
    argv = ["run", str(toml), "--out", str(out), "--no-progress", "--no-animation"]
    assert main([*argv, "--no-figures"]) == 0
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
    # No CSV unless --csv; no animation with --no-animation; the manifest of what it wrote.
    expected = {*RUN_FILES, "notes.txt", MANIFEST} - {"animation.html", "trajectory.csv"}
    assert names == sorted(expected)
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


# ------------------------------------------------------------------ recording and CSV options
def test_record_every_record_period_and_csv(tmp_path, capsys):
    toml = tmp_path / "short.toml"
    toml.write_text(SHORT_TOML)
    base = ["run", str(toml), "--no-progress", "--no-animation", "--no-figures"]
    loaded = {}
    for name, extra in (
        ("every", ["--record-every", "4", "--save-period", "0"]),
        ("period", ["--record-period", "0.004", "--save-period", "0", "--csv"]),
        ("saved", ["--record-every", "2", "--save-period", "0.01"]),
    ):
        assert main([*base, "--out", str(tmp_path / name), *extra]) == 0
        loaded[name] = SimulationResult.load(tmp_path / name)
    capsys.readouterr()
    assert loaded["every"].n_samples == 50 and loaded["every"].scenario.record_every == 4
    np.testing.assert_allclose(np.diff(loaded["every"].t_s), 0.004)
    np.testing.assert_array_equal(loaded["period"].q, loaded["every"].q)
    table = np.loadtxt(tmp_path / "period" / "trajectory.csv", delimiter=",", skiprows=1)
    np.testing.assert_allclose(table[:, 0], loaded["period"].t_s)
    assert not (tmp_path / "every" / "trajectory.csv").exists()
    assert loaded["saved"].n_samples == 20  # recorded every 2 ms, saved every 10 ms
    np.testing.assert_allclose(np.diff(loaded["saved"].t_s), 0.01)


@pytest.mark.parametrize(
    ("extra", "needle"),
    [
        (["--record-period", "0.0015"], "--record-period 0.0015"),
        (["--record-period", "-1"], "--record-period -1"),
        (["--record-every", "0"], "--record-every 0"),
        (["--record-every", "2", "--save-period", "0.003"], "--save-period 0.003"),
        (["--record-every", "2", "--record-period", "0.002"], "not allowed with"),
        (["--record-period", "1e300"], "--record-period 1e+300: expected a period in"),
        (["--save-period", "1e300"], "--save-period 1e+300: expected 0 or a period in"),
        (["--save-period", "nan"], "--save-period nan"),
    ],
)
def test_bad_recording_periods(tmp_path, out_dir, capsys, extra, needle):
    toml = tmp_path / "short.toml"
    toml.write_text(SHORT_TOML)
    argv = ["run", str(toml), "--out", str(out_dir), *extra]
    if "not allowed with" in needle:  # argparse's own mutual-exclusion error
        with pytest.raises(SystemExit) as exc:
            main(argv)
        assert exc.value.code == 2 and needle in capsys.readouterr().err
        return
    _fails_cleanly(argv, capsys, out_dir, needle)


# --------------------------------------------------------------------------- clean failures
def test_a_recording_too_large_for_memory_is_refused_before_simulating(
    tmp_path, out_dir, capsys, monkeypatch
):
    import quadmanip.results
    from quadmanip.model import QuadManipModel
    from quadmanip.results import estimate_recording_bytes
    from quadmanip.scenario import load_scenario

    toml = tmp_path / "long.toml"
    toml.write_text('base = "paper"\nduration_s = 1e5\n')
    err = _fails_cleanly(["run", str(toml), "--out", str(out_dir)], capsys, out_dir, "GB")
    assert "duration_s" in err and "record_every" in err.replace("-", "_")
    # The command's own check, whatever the scenario accepts: a limit below a short run.
    (tmp_path / "s.toml").write_text(SHORT_TOML)
    monkeypatch.setattr(quadmanip.results, "RECORDING_LIMIT_BYTES", 50_000)  # ~100 samples
    err = _fails_cleanly(
        ["run", str(tmp_path / "s.toml"), "--out", str(out_dir)], capsys, out_dir, "memory"
    )
    assert "duration_s = 0.2 s recorded every 1 step(s)" in err and "--record-every" in err
    assert (
        main(
            [
                "run",
                str(tmp_path / "s.toml"),
                "--out",
                str(tmp_path / "ok"),
                "--no-progress",
                "--no-animation",
                "--no-figures",
                "--record-every",
                "10",
            ]
        )
        == 0
    )
    # The estimate is what the recording really takes (exact on a short scenario).
    layout = QuadManipModel.from_params().layout
    short = load_scenario(tmp_path / "s.toml").replace(record_every=3)
    result = SimulationResult.allocate(short, SeriesLayout.from_state_layout(layout))
    arrays = [result.t_s, result.q, result.v] + [getattr(result, s.name) for s in SERIES]
    assert estimate_recording_bytes(short, layout.nq, layout.nv) == sum(a.nbytes for a in arrays)


def test_an_over_long_out_component_exits_2_with_one_line(tmp_path, capsys):
    out = tmp_path / ("a" * 300)
    before = sorted(p.name for p in tmp_path.iterdir())
    with pytest.raises(OSError):
        out.exists()  # the file system refuses the name itself
    code = main(["run", "paper", "--out", str(out / "sub")])
    err = capsys.readouterr().err.strip()
    assert code == 2 and "\n" not in err and "300 bytes" in err and "255" in err, err
    assert sorted(p.name for p in tmp_path.iterdir()) == before


@pytest.mark.parametrize(
    ("content", "needles"),
    [
        (b"[attitude]\n# caf\xe9\nlambda = [0.1, 0.1, 0.1]\n", ["not UTF-8", "0xe9"]),
        (b'[attitude]\nlambda = ["a", "b", "c"]\n', ["[attitude] lambda", "3 numbers"]),
        (b"[attitude]\nrho = [1.0, 2.0]\n", ["[attitude] rho", "3 numbers"]),
        (b"[certifier]\nload_mass_range_kg = [0.1]\n", ["load_mass_range_kg", "2 numbers"]),
        (b'[certifier]\nload_mass_range_kg = "ab"\n', ["load_mass_range_kg", "'ab'"]),
        (b'[certifier]\nthrust_max_N = "x"\n', ["thrust_max_N", "a number", "'x'"]),
        (b"[position.z]\na1 = true\n", ["[position.z] a1", "a number"]),
        (b"[position]\nform = 3\n", ["[position] form", "a string"]),
        (b"[attitude]\nrho = [1, 1, 1]\nlambda = [1, 1, 1]\nrho = [2, 2, 2]\n", ["'attitude.rho'"]),
        (b"thrust = 1\nthrust = 2\n", ["'thrust'", "defined twice"]),
    ],
)
def test_a_bad_gains_file_names_the_key_in_both_commands(
    tmp_path, out_dir, capsys, content, needles
):
    gains = tmp_path / "gains.toml"
    gains.write_bytes(content)
    for command in (["check-gains"], ["run", "paper", "--out", str(out_dir)]):
        before = _snapshot(out_dir)
        code = main([*command, "--gains", str(gains)])
        captured = capsys.readouterr()
        err = captured.err.strip()
        assert code == 2, captured
        assert "\n" not in err and "Traceback" not in err, err
        assert all(n in err for n in needles), err
        assert _snapshot(out_dir) == before


def test_a_bug_inside_the_run_is_not_reported_as_bad_input(tmp_path, monkeypatch):
    import quadmanip.simulation

    def buggy(*args, **kwargs):
        raise TypeError("unsupported operand type(s) for +: 'NoneType' and 'float'")

    monkeypatch.setattr(quadmanip.simulation, "simulate", buggy)
    with pytest.raises(TypeError, match="NoneType"):
        main(["run", "paper", "--out", str(tmp_path / "o"), "--no-progress"])


def test_a_run_that_diverges_at_its_first_step_writes_its_diagnostic(tmp_path, capsys):
    """The paper's scenario (later events) with a 0.5 m distance limit: the vehicle starts
    1 m from its set point, so the run stops after its first step. Exit 1, the diagnostic on
    stderr, the files written (figures: see the plotting tests)."""
    toml = tmp_path / "tight.toml"
    toml.write_text('base = "paper"\nname = "tight"\nmax_distance_m = 0.5\n')
    out = tmp_path / "out"
    code = main(["run", str(toml), "--out", str(out), "--no-progress", "--no-figures"])
    captured = capsys.readouterr()
    assert code == 1, captured.err
    assert "Traceback" not in captured.err
    assert "diverged at t = 0.001 s: distance 1 m from the reference > max_distance_m = 0.5" in (
        captured.err
    )
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["diverged"] is True and metrics["divergence_time_s"] == pytest.approx(0.001)
    result = SimulationResult.load(out)
    assert result.n_samples == 1 and result.diagnostic is not None
    assert sorted(run_files(out)) == sorted(p.name for p in out.iterdir() if p.name != MANIFEST)
    # The animation says the run stopped, when and why, in its caption.
    page = (out / "animation.html").read_text()
    caption = re.search(r'<div id="quadmanip-title">([^<]*)</div>', page).group(1)
    assert html.unescape(caption) == (
        "quadmanip: tight — stopped: distance 1 m from the reference > max_distance_m = 0.5 "
        "at t = 0.001 s"
    ), caption


def _wait_for_match(path: Path, pattern: str, timeout_s: float = 600.0) -> re.Match:
    """Wait until the file ``path`` holds a match of ``pattern`` (the timeout is only a
    safety net: the state is what is waited for)."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if path.exists():
            match = re.search(pattern, path.read_text(errors="replace"))
            if match:
                return match
        time.sleep(0.05)
    raise AssertionError(f"{pattern!r} never appeared in {path}")


def test_run_says_it_loads_the_kernels_before_the_progress_bar(tmp_path):
    """The first step of a process loads (or compiles) the per-step kernels: the command
    says so before the bar appears, then how long it took."""
    toml = tmp_path / "short.toml"
    toml.write_text('name = "short"\nduration_s = 0.5\nestimate_load = false\n')
    proc = subprocess.run(
        [sys.executable, "-m", "quadmanip", "run", str(toml), "--out", str(tmp_path / "o"),
         "--no-figures", "--no-animation"],
        env={**os.environ, "PYTHONPATH": str(REPO)},
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stderr
    lines = [s for s in re.split(r"[\r\n]", proc.stderr) if s.strip()]
    assert re.fullmatch(
        r"short: (loading the compiled kernels \(the first run after installing numba "
        r"compiles them: 20-40 s\)|preparing the first step \(plain-Python kernels\)) \.\.\.",
        lines[0],
    ), lines
    assert re.fullmatch(r"short: ready in \d+\.\d s; simulating", lines[1]), lines
    assert lines[2].startswith("short:   0%"), lines


def test_ctrl_c_during_a_run_prints_one_line_and_writes_nothing(tmp_path):
    out = tmp_path / "out"
    stderr = tmp_path / "stderr.txt"
    with open(stderr, "w") as err_file:
        proc = subprocess.Popen(
            [sys.executable, "-m", "quadmanip", "run", "paper", "--out", str(out)],
            env={**os.environ, "PYTHONPATH": str(REPO)},
            stdout=subprocess.PIPE,
            stderr=err_file,
            # As in a terminal: SIGINT raises KeyboardInterrupt (a background job in a
            # non-interactive shell would otherwise inherit SIGINT ignored).
            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
        )
        try:
            # The state to interrupt in: the kernels are loaded and the bar has moved (at
            # least 1000 steps flown), whatever the load of the machine.
            _wait_for_match(stderr, r"paper: ready in [0-9.]+ s; simulating")
            _wait_for_match(stderr, r"\| [1-9][0-9.]*k/40\.0k")
            proc.send_signal(signal.SIGINT)
            stdout, _ = proc.communicate(timeout=60)
        finally:
            proc.kill()
            proc.wait()
    text = stderr.read_text()
    lines = [s for s in re.split(r"[\r\n]", text) if s.strip()]
    assert proc.returncode == 130, text
    assert "Traceback" not in text and stdout == b""
    assert re.fullmatch(r"interrupted at t = \d+(\.\d+)? s; nothing written", lines[-1]), text
    assert 0 < float(lines[-1].split("= ")[1].split(" s")[0]) < 40
    assert not out.exists()


def test_scenarios_into_a_closed_pipe_prints_no_broken_pipe_error(tmp_path):
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    read_end, write_end = os.pipe()
    os.close(read_end)  # the reader is gone before the first line is written
    try:
        proc = subprocess.run(
            [sys.executable, "-m", "quadmanip", "scenarios"],
            stdout=write_end,
            stderr=subprocess.PIPE,
            env=env,
            timeout=120,
        )
    finally:
        os.close(write_end)
    assert proc.stderr == b"", proc.stderr.decode()
    assert proc.returncode == 141
    shell = subprocess.run(
        ["bash", "-c", f"{sys.executable} -m quadmanip scenarios | head -2"],
        capture_output=True,
        text=True,
        env=env,
        timeout=120,
    )
    assert shell.stderr == "" and len(shell.stdout.splitlines()) == 2, shell


def test_version(capsys):
    import quadmanip

    with pytest.raises(SystemExit) as exc:
        main(["--version"])
    assert exc.value.code == 0
    assert capsys.readouterr().out.strip() == f"quadmanip {quadmanip.__version__}"


# --------------------------------------------------------------------------- installation
def _requirement_closure(requirements: list[str]) -> set[str]:
    """Normalised names of ``requirements`` and everything they require (installed
    metadata, markers evaluated for this interpreter, no extras)."""
    from importlib import metadata

    from packaging.requirements import Requirement
    from packaging.utils import canonicalize_name

    todo, seen = list(requirements), set()
    while todo:
        req = Requirement(todo.pop())
        name = canonicalize_name(req.name)
        if name in seen or (req.marker is not None and not req.marker.evaluate({"extra": ""})):
            continue
        seen.add(name)
        try:
            todo += metadata.requires(req.name) or []
        except metadata.PackageNotFoundError:
            pass
    return seen


def _imported_modules(files) -> set[str]:
    """Top-level modules imported by ``files``, except those imported under
    ``try: ... except ImportError`` (optional) or for another Python version."""
    import ast

    found: set[str] = set()
    for path in files:
        tree = ast.parse(Path(path).read_text())
        optional = set()
        for node in ast.walk(tree):
            if isinstance(node, ast.Try) and any(
                isinstance(h.type, ast.Name) and h.type.id in ("ImportError", "ModuleNotFoundError")
                for h in node.handlers
            ):
                fallback = [stmt for h in node.handlers for stmt in h.body]
                optional |= {id(n) for stmt in node.body + fallback for n in ast.walk(stmt)}
            if isinstance(node, ast.If) and "version_info" in ast.unparse(node.test):
                optional |= {id(n) for stmt in node.orelse for n in ast.walk(stmt)}
        for node in ast.walk(tree):
            if id(node) in optional:
                continue
            if isinstance(node, ast.Import):
                found |= {a.name.split(".")[0] for a in node.names}
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                found.add(node.module.split(".")[0])
    return found - set(sys.stdlib_module_names) - {"quadmanip", "__future__"}


@functools.lru_cache(maxsize=1)
def _packages_distributions() -> dict[str, list[str]]:
    from importlib import metadata

    return metadata.packages_distributions()


def _distributions(module: str) -> set[str]:
    from packaging.utils import canonicalize_name

    overrides = {"pinocchio": {"pin"}}  # installed by cmeel outside site-packages' top level
    dists = overrides.get(module) or set(_packages_distributions().get(module, []))
    return {canonicalize_name(d) for d in dists}


def test_the_plain_install_runs_and_the_dev_extra_tests():
    """`pip install -e .` must bring every module the package imports (so that
    `quadmanip run paper` works without the test tools; MuJoCo is the optional `mujoco`
    extra), and `.[dev]` every module the tests import."""
    project = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]
    runtime = _requirement_closure(project["dependencies"])
    dev = _requirement_closure(project["dependencies"] + project["optional-dependencies"]["dev"])
    for tool in ("mujoco", "pytest", "hypothesis", "ruff", "nbclient"):
        assert tool not in runtime, f"{tool} is a test tool, not a dependency of quadmanip run"
    package_files = [p for p in (REPO / "quadmanip").rglob("*.py") if p.name != "mujoco_plant.py"]
    # the Gymnasium environments and the learners: the optional `learning` extra
    optional = [p for p in package_files if p.parent.name in ("envs", "learning")]
    for module in sorted(_imported_modules([p for p in package_files if p not in optional])):
        assert _distributions(module) & runtime, f"quadmanip imports {module}: not a dependency"
    learning = _requirement_closure(project["dependencies"]
                                    + project["optional-dependencies"]["learning"])
    for module in sorted(_imported_modules(optional)):
        assert _distributions(module) & learning, f"quadmanip.envs imports {module}: in no extra"
    assert learning <= dev, "the dev extra must bring the learning extra (its tests)"
    test_files = list((REPO / "tests").rglob("*.py"))
    local = {p.stem for p in test_files}  # helper modules of the suite (e.g. tests/chromium.py)
    benchmarks = REPO / "tests" / "benchmarks"
    suite = [p for p in test_files if benchmarks not in p.parents]
    for module in sorted(_imported_modules(suite) - local):
        assert _distributions(module) & dev, f"the tests import {module}: not in the dev extra"
    # the scripts beside the benchmarks: the dev extra, or (the mutation campaign's tool,
    # not installed by CI) a requirement of the `mutation` extra of the same name
    from packaging.requirements import Requirement
    from packaging.utils import canonicalize_name

    mutation = {canonicalize_name(Requirement(r).name)
                for r in project["optional-dependencies"]["mutation"]}
    for module in sorted(_imported_modules([p for p in test_files if p not in suite]) - local):
        assert _distributions(module) & dev or canonicalize_name(module) in mutation, (
            f"a benchmark imports {module}: in no extra")
    ci = (REPO / ".ci" / "run").read_text()
    plain, run, full = (
        ci.index(s)
        for s in ("install --quiet -e .\n", "quadmanip run paper", 'install --quiet -e ".[dev]"')
    )
    assert plain < run < full, "CI runs the paper right after the plain install, then tests"


def test_a_load_outside_the_certified_range_names_the_fix_that_works(tmp_path, capsys):
    """0.15 kg is refused with the gains-file recipe; following it, a range that passes
    check-gains is certified, one that fails it flies uncertified and says so (never
    "certified" for a range check-gains fails)."""
    heavy = tmp_path / "heavy.toml"
    heavy.write_text(SHORT_TOML.replace('"short"', '"heavy"') + "load_mass_true_kg = 0.15\n")
    code = main(["run", str(heavy), "--out", str(tmp_path / "refused"), "--no-progress"])
    err = capsys.readouterr().err
    assert code == 2 and len(err.strip().splitlines()) == 1, err
    assert "load_mass_true_kg = 0.15 kg is outside" in err and "[0, 0.11] kg" in err
    assert "[certifier] load_mass_range_kg" in err and "--gains FILE" in err, err
    assert "--load-range" not in err  # check-gains' option certifies nothing for run
    paper = (REPO / "quadmanip" / "gains" / "paper.toml").read_text()
    for hi, passes in ((0.15, False), (0.11, True)):
        gains = tmp_path / f"gains_{hi}.toml"
        gains.write_text(paper.replace("load_mass_range_kg = [0.0, 0.11]",
                                       f"load_mass_range_kg = [0.0, {hi}]"))
        assert main(["check-gains", "--gains", str(gains)]) == (0 if passes else 1)
        capsys.readouterr()
        scenario = heavy if not passes else tmp_path / "short.toml"
        scenario.parent.joinpath("short.toml").write_text(SHORT_TOML)
        out = tmp_path / f"run_{hi}"
        argv = ["run", str(scenario), "--out", str(out), "--no-progress", "--no-figures",
                "--no-animation", "--gains", str(gains)]
        assert main(argv) == 0
        said = capsys.readouterr().out.splitlines()[0]
        if passes:
            assert said == f"gains from {gains}: certified for loads 0-0.11 kg", said
        else:
            assert said.startswith(f"gains from {gains}: NOT certified for loads 0-0.15 kg"), said
            assert said.endswith("flying uncertified, any load"), said


def test_the_targets_table_names_the_gains_it_was_flown_with(tmp_path, capsys):
    argv = ["run", "paper", "--out", str(tmp_path / "o"), "--no-progress", "--no-figures",
            "--no-animation", "--gains", "paper"]
    assert main(argv) == 0
    out = capsys.readouterr().out
    assert "\nTargets of the paper scenario (gains from paper):\n" in out
    assert "default parameters" not in out


def test_a_library_run_says_its_first_steps_load_the_kernels():
    """``simulate(progress=True)`` in a fresh process (a notebook's first run): the bar says
    why it may sit at 0 % until the first 1000 steps, then shows the scenario's name; a
    second run in the same process has nothing to load."""
    code = (
        "import quadmanip as qm\n"
        "sc = qm.Scenario(name='short', duration_s=2.0, estimate_load=False)\n"
        "qm.simulate(sc, progress=True)\n"
        "qm.simulate(sc.replace(name='again'), progress=True)\n"
    )
    proc = subprocess.run(
        [sys.executable, "-c", code],
        env={**os.environ, "PYTHONPATH": str(REPO)},
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stderr
    lines = [s for s in re.split(r"[\r\n]", proc.stderr) if s.strip()]
    assert lines[0].startswith("short (first steps: loading kernels):   0%"), lines
    assert any(re.match(r"short: +\d+%", s) for s in lines), lines
    again = [s for s in lines if s.startswith("again")]
    assert again and all("loading" not in s for s in again), again


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGINT])
def test_a_stop_that_lands_in_a_finaliser_still_stops_the_run_in_one_line(
    tmp_path, capsys, monkeypatch, signum
):
    """A stop signal can land while a finaliser (or an at-fork hook) runs, where Python cannot
    raise its exception and only reports it: the run still stops within 1000 steps, with the
    one line of a stop and its exit code, no traceback, nothing written."""
    from quadmanip._lifeline import request_stop
    from quadmanip.engine import Session

    class Finalised:
        def __del__(self):  # the signal lands here: what the handler raises is swallowed
            if signum == signal.SIGINT:
                raise KeyboardInterrupt
            request_stop(signum)

    step, calls = Session.step, [0]

    def step_and_collect(self):
        calls[0] += 1
        if calls[0] == 300:
            Finalised()  # collected at once: its finaliser runs inside this step
        return step(self)

    monkeypatch.setattr(Session, "step", step_and_collect)
    out = tmp_path / "out"
    code = main(["run", "paper", "--out", str(out), "--no-progress"])
    err = capsys.readouterr().err
    assert code == 128 + signum, err
    assert "Traceback" not in err and "Exception ignored" not in err, err
    said = "interrupted" if signum == signal.SIGINT else "stopped by SIGTERM"
    assert err.strip().splitlines()[-1].startswith(said) and "nothing written" in err, err
    assert 300 < calls[0] <= 1300  # stopped within 1000 steps of the signal, not at the end
    assert not out.exists()


def test_other_unraisable_exceptions_are_still_reported():
    import sys

    from quadmanip._lifeline import stop_aware_unraisablehook

    seen = []
    hook = stop_aware_unraisablehook(seen.append)

    class Unraisable:
        def __init__(self, exc):
            self.exc_value = exc

    hook(Unraisable(ValueError("a real error in a finaliser")))
    assert len(seen) == 1 and isinstance(seen[0].exc_value, ValueError)
    assert sys.unraisablehook is not hook  # installed by the command only, while it runs
