"""The run folder: one run per folder, replaced all or nothing, stale staging removed, small.

Every test checks the folder as a user finds it (file names, bytes, metadata), not the code
path that wrote it.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import quadmanip
import quadmanip.outputs as outputs
from quadmanip._files import read_manifest
from quadmanip.cli import main
from quadmanip.errors import OutputError
from quadmanip.outputs import (
    MANIFEST,
    RUN_FILES,
    STAGING_PREFIX,
    remove_stale_staging,
    run_files,
    write_run_outputs,
)
from quadmanip.results import SimulationResult
from quadmanip.scenario import Scenario
from quadmanip.simulation import simulate

REPO = Path(quadmanip.__file__).resolve().parents[1]  # the package under test, for subprocesses
SHORT = Scenario(name="short", duration_s=0.2, estimate_load=False)


@pytest.fixture(scope="module")
def short_result() -> SimulationResult:
    return simulate(SHORT)


def _snapshot(folder: Path) -> dict[str, bytes]:
    """Every entry under ``folder`` (hidden ones included) with its bytes."""
    return {
        str(p.relative_to(folder)): p.read_bytes() if p.is_file() else b"<dir>"
        for p in sorted(folder.rglob("*"))
    }


def _staging(folder: Path) -> list[str]:
    return [p.name for p in folder.iterdir() if p.name.startswith(STAGING_PREFIX)]


def _dead_pid() -> int:
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    return proc.pid


def _names(folder: Path) -> list[str]:
    """The visible entries of a folder (the manifest and staging folders are hidden)."""
    return sorted(p.name for p in folder.iterdir() if not p.name.startswith("."))


def test_a_rerun_removes_the_previous_runs_files_and_lists_its_own(tmp_path, short_result):
    out = tmp_path / "out"
    write_run_outputs(short_result, out, animation=True, csv=True)
    (out / "notes.txt").write_text("mine")
    assert sorted(run_files(out)) == sorted(RUN_FILES)
    assert sorted(read_manifest(out)["run"]) == sorted(RUN_FILES)

    written = write_run_outputs(short_result, out, animation=False, csv=False)

    expected = ["metrics.json", "trajectory.npz", "fig3.png", "fig4.png"]
    assert sorted(written) == sorted(expected)
    assert _names(out) == sorted([*expected, "notes.txt"])
    assert (out / "notes.txt").read_text() == "mine"
    assert run_files(out) == expected
    assert sorted(read_manifest(out)["run"]) == sorted(expected)
    assert "run_files" not in json.loads((out / "metrics.json").read_text())  # metrics only


def test_a_runs_file_you_changed_is_yours_kept_and_never_overwritten(tmp_path, short_result):
    """An animation.html of a run that you edited is no longer the run's: a rerun that does
    not write it keeps it; one that would write it is refused and changes nothing."""
    out = tmp_path / "out"
    write_run_outputs(short_result, out, animation=True)
    (out / "animation.html").write_text("<html>my annotated copy</html>")
    write_run_outputs(short_result, out, animation=False)
    assert (out / "animation.html").read_text() == "<html>my annotated copy</html>"
    before = _snapshot(out)
    with pytest.raises(OutputError, match=r"animation.html' exists and is not a file quadmanip"):
        write_run_outputs(short_result, out, animation=True)
    assert _snapshot(out) == before


def test_an_old_file_that_cannot_be_replaced_leaves_the_old_run_untouched(tmp_path, capsys):
    """fig4.png of the previous run is a non-empty folder (root ignores permission bits):
    the run fails with one line and not one file of the previous run changes."""
    toml = tmp_path / "short.toml"
    toml.write_text('name = "short"\nduration_s = 0.2\nestimate_load = false\n')
    out = tmp_path / "out"
    argv = ["run", str(toml), "--out", str(out), "--no-progress", "--no-animation"]
    assert main(argv) == 0
    (out / "fig4.png").unlink()
    (out / "fig4.png").mkdir()
    (out / "fig4.png" / "keep.txt").write_text("inside")
    before = _snapshot(out)
    capsys.readouterr()

    code = main(argv + ["--csv"])

    err = capsys.readouterr().err.strip()
    assert code == 2 and "\n" not in err and "fig4.png" in err, err
    assert _snapshot(out) == before
    assert not _staging(out)


def test_a_failing_move_at_any_point_leaves_the_old_run_untouched(
    tmp_path, short_result, monkeypatch
):
    """``os.replace`` fails on its n-th call, for every n until the run succeeds: after each
    failure the folder is byte for byte the previous run; then the whole new run is there."""
    out = tmp_path / "out"
    write_run_outputs(short_result, out, animation=True, csv=True)
    (out / "notes.txt").write_text("mine")
    before = _snapshot(out)
    real_replace = os.replace
    for n in range(1, 40):
        calls = {"n": 0}

        def failing_replace(src, dst, n=n, calls=calls):
            calls["n"] += 1
            if calls["n"] == n:
                raise OSError(5, "Input/output error")
            return real_replace(src, dst)

        monkeypatch.setattr(os, "replace", failing_replace)
        try:  # the new run: two files (metrics, npz) replace the previous six
            write_run_outputs(short_result, out, animation=False, figures=False, csv=False)
        except OutputError as exc:
            assert "Input/output error" in str(exc)
            assert _snapshot(out) == before, f"failure at os.replace call {n}"
            continue
        finally:
            monkeypatch.setattr(os, "replace", real_replace)
        break
    else:
        pytest.fail("the run never succeeded")
    assert n > 9, "the failures must have hit every move of the swap (6 old, 2 new)"
    names = ["metrics.json", "trajectory.npz"]
    assert _names(out) == sorted([*names, "notes.txt"])


def test_stale_staging_of_a_dead_process_is_removed_live_ones_kept(tmp_path, short_result):
    out = tmp_path / "out"
    out.mkdir()
    dead = out / f"{STAGING_PREFIX}{_dead_pid()}-x1"
    dead.mkdir()
    (dead / "metrics.json").write_text("half written")
    sleeper = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        live = out / f"{STAGING_PREFIX}{sleeper.pid}-x2"
        live.mkdir()
        write_run_outputs(short_result, out, animation=False)
        assert not dead.exists() and live.is_dir()
    finally:
        sleeper.kill()
        sleeper.wait()
    assert remove_stale_staging(out) == [live]
    assert not _staging(out)


def _record(data: bytes) -> dict:
    import hashlib

    return {"sha256": hashlib.sha256(data).hexdigest(), "size": len(data)}


def test_a_swap_killed_halfway_is_rolled_back_by_the_next_run(tmp_path, short_result):
    """A process killed after moving two old files aside and one new file in: the next run
    puts the old run back before it removes the staging folder."""
    out = tmp_path / "out"
    write_run_outputs(short_result, out, animation=False, csv=True)
    before = _snapshot(out)
    old = read_manifest(out)["run"]
    stage = out / f"{STAGING_PREFIX}{_dead_pid()}-x3"
    (stage / "previous").mkdir(parents=True)
    new = {"metrics.json": _record(b'{"new": true}'), "trajectory.npz": _record(b"new npz"),
           "fig3.png": _record(b"new fig")}  # fmt: skip
    (stage / "journal.json").write_text(json.dumps({"set": "run", "new": new, "old": old}))
    for name in ("metrics.json", "trajectory.npz"):
        os.replace(out / name, stage / "previous" / name)
    (out / "metrics.json").write_bytes(b'{"new": true}')  # moved in: no longer in the stage
    (stage / "trajectory.npz").write_bytes(b"new npz")
    (stage / "fig3.png").write_bytes(b"new fig")

    assert remove_stale_staging(out) == [stage]

    assert _snapshot(out) == before


def test_a_crafted_journal_or_manifest_never_reaches_outside_out(tmp_path, short_result):
    """A journal or a manifest left in --out that names ``../V/victim.txt`` (with its true
    hash) or an absolute path: the next run deletes and moves nothing outside --out."""
    out = tmp_path / "out"
    victim_dir = tmp_path / "V"
    victim_dir.mkdir()
    victim = victim_dir / "victim.txt"
    victim.write_bytes(b"keep me")
    write_run_outputs(short_result, out, animation=False)
    rec = _record(b"keep me")
    bad = {"../V/victim.txt": rec, str(victim): rec, "../V": rec}
    stage = out / f"{STAGING_PREFIX}{_dead_pid()}-x4"
    (stage / "previous").mkdir(parents=True)
    (stage / "journal.json").write_text(json.dumps({"set": "run", "new": bad, "old": bad}))
    manifest = json.loads((out / MANIFEST).read_text())
    manifest["sets"]["run"].update(bad)
    (out / MANIFEST).write_text(json.dumps(manifest))

    with pytest.raises(OutputError, match="not a plain file name"):
        write_run_outputs(short_result, out, animation=False)  # the journal is refused
    assert victim.read_bytes() == b"keep me"
    import shutil

    shutil.rmtree(stage)  # without the journal: the manifest's path entries prove nothing
    write_run_outputs(short_result, out, animation=True)
    assert victim.read_bytes() == b"keep me" and sorted(victim_dir.iterdir()) == [victim]


def test_your_own_files_in_a_folder_that_never_held_a_run_stay(tmp_path, capsys):
    """``trajectory.csv`` and ``animation.html`` of yours in --out: a run without --csv
    keeps your CSV; one that would write either file is refused before it flies."""
    toml = tmp_path / "short.toml"
    toml.write_text('name = "short"\nduration_s = 0.2\nestimate_load = false\n')
    out = tmp_path / "out"
    out.mkdir()
    (out / "trajectory.csv").write_text("my,own\n1,2\n")
    (out / "animation.html").write_text("<html>mine</html>")
    argv = ["run", str(toml), "--out", str(out), "--no-progress"]
    for extra in (["--csv", "--no-animation"], []):
        before = _snapshot(out)
        assert main(argv + extra) == 2
        err = capsys.readouterr().err.strip()
        assert "\n" not in err and "not a file quadmanip wrote" in err, err
        assert _snapshot(out) == before
    assert main(argv + ["--no-animation"]) == 0
    assert (out / "trajectory.csv").read_text() == "my,own\n1,2\n"
    assert (out / "animation.html").read_text() == "<html>mine</html>"
    assert "trajectory.csv" not in read_manifest(out)["run"]


def test_sigkill_while_writing_leaves_staging_that_the_next_run_removes(tmp_path):
    toml = tmp_path / "short.toml"
    toml.write_text('name = "short"\nduration_s = 0.2\nestimate_load = false\n')
    out = tmp_path / "out"
    out.mkdir()
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    argv = [sys.executable, "-m", "quadmanip", "run", str(toml), "--out", str(out)]
    proc = subprocess.Popen(argv + ["--no-progress"], env=env, stdout=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 120
        while not _staging(out) and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.002)
        assert _staging(out), "the run finished before it could be killed mid-write"
        proc.send_signal(signal.SIGKILL)
    finally:
        proc.wait()
    left = _staging(out)
    assert left and str(proc.pid) in left[0]
    assert main(["run", str(toml), "--out", str(out), "--no-progress", "--no-animation"]) == 0
    assert not _staging(out)
    assert _names(out) == sorted(["metrics.json", "trajectory.npz", "fig3.png", "fig4.png"])


def test_a_run_stopped_before_its_first_sample_is_saved_and_loaded(tmp_path, short_result):
    """No sample (stopped at step 0): metrics, npz, CSV (header only) and the animation of the
    last good state are written; nothing to plot, so no figures."""
    from quadmanip.results import DivergenceDiagnostic

    res = SimulationResult.allocate(SHORT, short_result.layout, n_samples=0)
    q0, v0 = short_result.q[0], short_result.v[0]
    res.final_t_s, res.final_q, res.final_v = 0.0, q0, v0
    res.diagnostic = DivergenceDiagnostic(0.0, "StateError: non-finite command", q0, v0)
    out = tmp_path / "out"
    written = write_run_outputs(res, out, csv=True)
    assert sorted(written) == sorted(
        ["metrics.json", "trajectory.npz", "trajectory.csv", "animation.html"]
    )
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["diverged"] is True and metrics["divergence_cause"].startswith("StateError")
    back = SimulationResult.load(out)
    assert back == res and back.n_samples == 0
    lines = (out / "trajectory.csv").read_text().splitlines()
    assert len(lines) == 1 and lines[0].startswith("t_s,")


def test_saved_every_nth_sample_is_exact_and_says_so(tmp_path, short_result):
    paths = short_result.save(tmp_path, csv=True, every=10)
    back = SimulationResult.load(paths["npz"])
    assert back.n_samples == 20
    np.testing.assert_array_equal(back.t_s, short_result.t_s[::10])
    np.testing.assert_array_equal(back.q, short_result.q[::10])
    np.testing.assert_array_equal(back.torque_applied_Nm, short_result.torque_applied_Nm[::10])
    np.testing.assert_array_equal(back.final_q, short_result.final_q)
    with np.load(paths["npz"]) as data:
        meta = json.loads(str(data["metadata_json"]))
    assert meta["save_every"] == 10 and meta["recorded_samples"] == 200
    table = np.loadtxt(paths["csv"], delimiter=",", skiprows=1)
    np.testing.assert_allclose(table[:, 0], short_result.t_s[::10])


def test_the_default_paper_run_folder_is_small_with_unchanged_metrics_figures_animation(
    tmp_path, monkeypatch, capsys
):
    """`quadmanip run paper`: under 10 MB; metrics, figures and animation come from every
    recorded step (1 ms), the saved trajectory is every 10th sample, exactly."""
    import quadmanip.visualization as visualization
    from quadmanip.plotting import plot_fig3, plot_fig4, save_figure

    seen: dict = {}
    real_write, real_animation = outputs.write_run_outputs, visualization.write_animation_html

    def spy_write(result, *args, **kwargs):
        seen["result"] = result
        return real_write(result, *args, **kwargs)

    def spy_animation(path, model, t, q, **kwargs):
        seen["animation"] = (np.array(t), np.array(q))
        return real_animation(path, model, t, q, **kwargs)

    monkeypatch.setattr(outputs, "write_run_outputs", spy_write)
    monkeypatch.setattr(visualization, "write_animation_html", spy_animation)
    out = tmp_path / "paper"
    assert main(["run", "paper", "--out", str(out), "--no-progress"]) == 0
    capsys.readouterr()
    size = sum(p.stat().st_size for p in out.iterdir())
    print(f"default paper run folder: {size / 1e6:.2f} MB")
    assert size < 10e6, size
    assert _names(out) == sorted(set(RUN_FILES) - {"trajectory.csv"})

    result = seen["result"]
    assert result.n_samples == 40000  # every step recorded
    metrics = json.loads((out / "metrics.json").read_text())
    expected = json.loads(json.dumps(result.metrics()))
    assert metrics == expected
    t, q = seen["animation"]
    np.testing.assert_array_equal(t, result.t_s)
    np.testing.assert_array_equal(q, result.q)
    for name, plot in (("fig3.png", plot_fig3), ("fig4.png", plot_fig4)):
        save_figure(plot(result), tmp_path / name)
        assert (tmp_path / name).read_bytes() == (out / name).read_bytes(), name
    back = SimulationResult.load(out)
    np.testing.assert_array_equal(back.q, result.q[::10])
    np.testing.assert_array_equal(back.thrust_applied_N, result.thrust_applied_N[::10])


def test_a_staging_folder_of_an_earlier_version_is_restored_without_deleting(tmp_path,
                                                                              short_result):
    """An earlier version's staging folder (journal of names, no hashes): the files of the
    previous run it holds come back, nothing in --out is deleted on its word."""
    out = tmp_path / "out"
    out.mkdir()
    (out / "metrics.json").write_text("the user's or the new run's: not provably either")
    stage = out / f".quadmanip-run-{_dead_pid()}-old"
    (stage / "previous-run").mkdir(parents=True)
    (stage / "previous-run" / "fig3.png").write_bytes(b"old fig")
    (stage / "previous-run" / "metrics.json").write_text("old metrics")
    (stage / "journal.json").write_text(json.dumps({"new": ["metrics.json", "../x"],
                                                    "old": ["fig3.png"]}))  # fmt: skip
    remove_stale_staging(out)
    assert (out / "fig3.png").read_bytes() == b"old fig"  # put back
    assert (out / "metrics.json").read_text().startswith("the user's")  # not deleted
    assert stage.is_dir()  # what could not go back stays where it was
    assert (stage / "previous-run" / "metrics.json").read_text() == "old metrics"


def test_a_run_after_a_swap_killed_halfway_restores_then_replaces(tmp_path, short_result):
    """The check that refuses files a run did not write comes after the previous run is put
    back: a killed swap's new (unproved) file does not block the next run."""
    toml = tmp_path / "short.toml"
    toml.write_text('name = "short"\nduration_s = 0.2\nestimate_load = false\n')
    out = tmp_path / "out"
    argv = ["run", str(toml), "--out", str(out), "--no-progress", "--no-animation"]
    assert main(argv) == 0
    old = read_manifest(out)["run"]
    stage = out / f"{STAGING_PREFIX}{_dead_pid()}-x5"
    (stage / "previous").mkdir(parents=True)
    new = {"metrics.json": _record(b'{"new": true}')}
    (stage / "journal.json").write_text(json.dumps({"set": "run", "new": new, "old": old}))
    os.replace(out / "metrics.json", stage / "previous" / "metrics.json")
    (out / "metrics.json").write_bytes(b'{"new": true}')
    assert main(argv) == 0
    assert not _staging(out)
    assert json.loads((out / "metrics.json").read_text())["scenario"] == "short"
