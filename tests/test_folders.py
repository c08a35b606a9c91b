"""Nothing lost, nothing written outside ``--out``: every command that writes (run, sweep,
compare, bench) checks everything it will need before the first flight, writes and deletes
only inside ``--out`` and only files it can prove it wrote (the folder's manifest), and
replaces its files all or nothing.

"No flight flew" is checked by making any flight fail loudly (the simulation entry point of
the command is replaced by one that raises), so a late check cannot pass unnoticed.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest

import quadmanip.compare as compare_mod
import quadmanip.sweep.flying as sweep_flying
import quadmanip.sweep.run as sweep_run
from quadmanip._files import MANIFEST, STAGING_PREFIX, read_manifest
from quadmanip.cli import main
from quadmanip.compare import run_variant, write_comparison
from quadmanip.errors import OutputError

SPEC = """\
name = "tiny"
base = "paper"
metrics = ["max_tilt_deg_after_0.1s", "final_position_error_m", "max_abs_torque_Nm"]
metrics_after_s = 0.1

[scenario]
duration_s = 0.2
record_every = 10
estimate_load = false
load_mass_estimate_initial_kg = 0.11
arm_targets = []
disturbances = []

[grid]
load_mass_true_kg = [0.05, 0.11]
"""

SHORT = """\
base = "paper"
name = "short"
duration_s = 0.2
estimate_load = false
load_mass_estimate_initial_kg = 0.11
arm_targets = []
disturbances = []
"""


def _snapshot(folder: Path) -> dict[str, bytes]:
    if not folder.exists():
        return {}
    return {
        str(p.relative_to(folder)): p.read_bytes() if p.is_file() else b"<dir>"
        for p in sorted(folder.rglob("*"))
    }


@pytest.fixture
def no_flight(monkeypatch):
    """Any flight of a sweep or a comparison fails the test."""

    def flew(*args, **kwargs):
        raise AssertionError("a flight flew before the command refused its input")

    monkeypatch.setattr(sweep_flying, "simulate", flew)
    monkeypatch.setattr(sweep_run, "fly_chunk", flew)
    monkeypatch.setattr(compare_mod, "run_variant", flew)


def _refused(argv, capsys, watched: list[Path], needle: str) -> str:
    before = {str(w): _snapshot(w) for w in watched}
    code = main(argv)
    err = capsys.readouterr().err.strip()
    assert code == 2, err
    assert "\n" not in err and "Traceback" not in err, err
    assert needle in err, err
    assert {str(w): _snapshot(w) for w in watched} == before, "a folder changed"
    return err


# ------------------------------------------------------------- sweep: checks come first
@pytest.mark.parametrize(
    "extra, needle",
    [
        ('[figure]\nx = "load_mass_true_kg"\ny = "max_tilt_deg_after_0.1"\n',
         "SweepSpec.figure.y = 'max_tilt_deg_after_0.1' is not accepted"),
        ('[figure]\nx = "load_mass_true_kg"\ny = "divergence_cause"\n', "is text"),
        ('[figure]\nx = "load_mas_true_kg"\n', "SweepSpec.figure.x"),
        ('[figure]\ngroup = "nope"\n', "SweepSpec.figure.group"),
        ('[figure]\ncolour = "red"\n', "unknown key 'colour'"),
    ],
)  # fmt: skip
def test_a_bad_figure_is_refused_before_any_flight(tmp_path, capsys, no_flight, extra, needle):
    (tmp_path / "s.toml").write_text(SPEC + extra)
    out = tmp_path / "out"
    _refused(["sweep", str(tmp_path / "s.toml"), "--out", str(out)], capsys, [tmp_path], needle)
    assert not out.exists()


@pytest.mark.parametrize("name", ["a/b", "../E/owned", "/tmp/quadmanip-owned", "..", ".hidden",
                                  "-rf", "", "x" * 300])  # fmt: skip
def test_a_sweep_name_that_is_not_a_plain_file_name_is_refused(tmp_path, capsys, no_flight,
                                                              name):  # fmt: skip
    (tmp_path / "E").mkdir()
    (tmp_path / "s.toml").write_text(f"name = {json.dumps(name)}\n" + SPEC.split("\n", 1)[1])
    out = tmp_path / "out"
    _refused(["sweep", str(tmp_path / "s.toml"), "--out", str(out)], capsys, [tmp_path],
             "SweepSpec.name")  # fmt: skip
    assert not out.exists() and not Path("/tmp/quadmanip-owned.csv").exists()


def test_a_batched_chunk_that_cannot_fit_in_memory_is_refused_first(tmp_path, capsys, no_flight):
    text = SPEC.replace("duration_s = 0.2\nrecord_every = 10",
                        "duration_s = 3000.0\nrecord_every = 1")
    (tmp_path / "s.toml").write_text("batched = true\nchunk_size = 16\n" + text)
    _refused(["sweep", str(tmp_path / "s.toml"), "--out", str(tmp_path / "out")], capsys,
             [tmp_path], "GB of memory for its recordings")  # fmt: skip


def test_same_quantity_in_two_units_is_refused(tmp_path, capsys, no_flight):
    (tmp_path / "s.toml").write_text(SPEC.replace(
        "load_mass_true_kg = [0.05, 0.11]", "yaw_rad = [0.0]\nyaw_deg = [20.0]"))  # fmt: skip
    _refused(["sweep", str(tmp_path / "s.toml"), "--out", str(tmp_path / "out")], capsys,
             [tmp_path], "'yaw_rad' and 'yaw_deg' sweep the same quantity")  # fmt: skip


@pytest.mark.parametrize("command", ["run", "sweep", "compare"])
def test_an_empty_out_is_refused(tmp_path, capsys, command, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "s.toml").write_text(SPEC)
    target = {"run": "paper", "sweep": "s.toml", "compare": "paper"}[command]
    with pytest.raises(SystemExit) as exc:
        main([command, target, "--out", ""])
    assert exc.value.code == 2
    assert "is not an output folder" in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.toml"]


def test_check_targets_on_another_scenario_is_refused_first(tmp_path, capsys):
    (tmp_path / "short.toml").write_text(SHORT)
    _refused(["run", str(tmp_path / "short.toml"), "--out", str(tmp_path / "out"),
              "--check-targets"], capsys, [tmp_path], "--check-targets")  # fmt: skip


# --------------------------------------------------- sweep: only its own files, all or nothing
def test_a_sweep_never_overwrites_a_file_of_yours(tmp_path, capsys, no_flight):
    (tmp_path / "s.toml").write_text(SPEC)
    out = tmp_path / "out"
    out.mkdir()
    for name in ("tiny.csv", "tiny.png", "tiny.partial.csv"):
        (out / name).write_text("mine")
        _refused(["sweep", str(tmp_path / "s.toml"), "--out", str(out)], capsys, [out],
                 f"{name}' exists and is not a file quadmanip wrote")  # fmt: skip
        (out / name).unlink()


def test_a_sweep_that_cannot_replace_its_png_keeps_the_old_table(tmp_path, capsys,
                                                                 monkeypatch):  # fmt: skip
    (tmp_path / "s.toml").write_text(SPEC)
    out = tmp_path / "out"
    assert main(["sweep", str(tmp_path / "s.toml"), "--out", str(out), "--no-progress"]) == 0
    (out / "notes.txt").write_text("mine")
    old = {n: (out / n).read_bytes() for n in ("tiny.csv", "tiny.png", "notes.txt")}
    (tmp_path / "s.toml").write_text(SPEC.replace("[0.05, 0.11]", "[0.06, 0.1]"))
    real = os.replace
    failed = []

    def failing(src, dst):  # the new PNG cannot be moved in (once: the undo can)
        if str(dst).endswith("tiny.png") and Path(dst).parent == out and not failed:
            failed.append(dst)
            raise OSError(28, "No space left on device")
        return real(src, dst)

    monkeypatch.setattr(os, "replace", failing)
    code = main(["sweep", str(tmp_path / "s.toml"), "--out", str(out), "--no-progress"])
    monkeypatch.setattr(os, "replace", real)
    err = capsys.readouterr().err
    assert code == 2 and "No space left on device" in err, err
    assert {n: (out / n).read_bytes() for n in old} == old  # the old table, untouched
    kept = (out / "tiny.partial.csv").read_text().splitlines()
    assert len(kept) == 3 and kept[1].startswith("0,0.06,")  # nothing flown is lost
    assert not [p for p in out.iterdir() if p.name.startswith(STAGING_PREFIX)]


def test_a_killed_commands_staging_folder_is_removed_by_the_next_sweep_and_compare(tmp_path):
    import subprocess
    import sys

    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    (tmp_path / "s.toml").write_text(SPEC)
    (tmp_path / "short.toml").write_text(SHORT)
    out = tmp_path / "out"
    out.mkdir()
    for argv in (["sweep", str(tmp_path / "s.toml")],
                 ["compare", str(tmp_path / "short.toml"), "--variants", "paper"]):  # fmt: skip
        stale = out / f"{STAGING_PREFIX}{dead.pid}-left"
        stale.mkdir()
        (stale / "tiny.csv").write_text("half")
        assert main([*argv, "--out", str(out), "--no-progress", "--workers", "1"]) == 0
        assert not stale.exists()


# ------------------------------------------------------------ compare: checks come first
def test_compare_refuses_an_uncertified_scenario_before_any_flight(tmp_path, capsys, no_flight):
    (tmp_path / "short.toml").write_text(SHORT)
    (tmp_path / "heavy.toml").write_text(SHORT.replace('"short"', '"heavy"') +
                                         "load_mass_true_kg = 0.25\n")  # fmt: skip
    argv = ["compare", str(tmp_path / "short.toml"), str(tmp_path / "heavy.toml"),
            "--variants", "paper,geometric", "--out", str(tmp_path / "out")]  # fmt: skip
    _refused(argv, capsys, [tmp_path], "0.25")


def test_compare_refuses_two_scenarios_of_one_name(tmp_path, capsys, no_flight):
    (tmp_path / "a.toml").write_text(SHORT)
    (tmp_path / "b.toml").write_text(SHORT + "load_mass_true_kg = 0.05\n")
    argv = ["compare", str(tmp_path / "a.toml"), str(tmp_path / "b.toml"), "--variants",
            "paper", "--out", str(tmp_path / "out")]  # fmt: skip
    _refused(argv, capsys, [tmp_path], "both named 'short'")


def test_compare_refuses_a_scenario_name_that_is_not_a_file_name(tmp_path, capsys, no_flight):
    (tmp_path / "a.toml").write_text(SHORT.replace('"short"', '"../../owned"'))
    argv = ["compare", str(tmp_path / "a.toml"), "--variants", "paper", "--out",
            str(tmp_path / "out")]  # fmt: skip
    _refused(argv, capsys, [tmp_path], "cannot name a file")


def test_compare_never_overwrites_a_file_of_yours(tmp_path, capsys, no_flight):
    (tmp_path / "a.toml").write_text(SHORT)
    out = tmp_path / "out"
    out.mkdir()
    for name in ("compare.md", "compare.csv", "overlay_short.png", "compare.partial.csv"):
        (out / name).write_text("mine")
        argv = ["compare", str(tmp_path / "a.toml"), "--variants", "paper", "--out", str(out)]
        _refused(argv, capsys, [out], f"{name}' exists and is not a file quadmanip wrote")
        (out / name).unlink()


@pytest.fixture(scope="module")
def short_runs(tmp_path_factory):
    path = tmp_path_factory.mktemp("scenarios") / "short.toml"
    path.write_text(SHORT)
    return [run_variant(str(path), "paper"), run_variant(str(path), "geometric")]


def test_a_comparison_is_replaced_all_or_nothing(tmp_path, short_runs, monkeypatch):
    """``os.replace`` fails on its n-th call, for every n until the write succeeds: after
    each failure the folder is byte for byte the previous comparison."""
    out = tmp_path / "out"
    write_comparison(short_runs[:1], out)
    (out / "notes.txt").write_text("mine")
    before = _snapshot(out)
    real = os.replace
    for n in range(1, 40):
        calls = {"n": 0}

        def failing(src, dst, n=n, calls=calls):
            calls["n"] += 1
            if calls["n"] == n:
                raise OSError(5, "Input/output error")
            return real(src, dst)

        monkeypatch.setattr(os, "replace", failing)
        try:
            write_comparison(short_runs, out)
        except OutputError as exc:
            assert "Input/output error" in str(exc)
            assert _snapshot(out) == before, f"failure at os.replace call {n}"
            continue
        finally:
            monkeypatch.setattr(os, "replace", real)
        break
    else:
        pytest.fail("the comparison was never written")
    assert n > 4
    assert (out / "notes.txt").read_text() == "mine"
    assert "geometric" in (out / "compare.csv").read_text()


def test_a_new_comparison_removes_only_the_previous_comparisons_files(tmp_path, short_runs):
    out = tmp_path / "out"
    write_comparison(short_runs, out)
    (out / "overlay_mine.png").write_bytes(b"my own figure")
    renamed = [type(r)({**r.row, "scenario": "other"}, r.t_s, r.position_error_m, r.tilt_deg,
                       r.load_estimate_kg, r.load_true_kg) for r in short_runs]  # fmt: skip
    write_comparison(renamed, out)
    names = sorted(p.name for p in out.iterdir())
    assert names == [MANIFEST, "compare.csv", "compare.md", "overlay_mine.png",
                     "overlay_other.png"]  # fmt: skip
    assert sorted(read_manifest(out)["compare"]) == ["compare.csv", "compare.md",
                                                     "overlay_other.png"]  # fmt: skip


# ------------------------------------------------------------------------------- bench
@pytest.mark.parametrize(
    "target, needle",
    [
        ("nosuchdir/b.json", "does not exist"),
        (".", "expected a JSON file path"),
        ("sub", "is a folder"),
    ],
)
def test_bench_checks_its_out_before_measuring(tmp_path, capsys, monkeypatch, target, needle):
    import quadmanip.bench as bench

    def measured(*args, **kwargs):
        raise AssertionError("the benchmark ran before --out was checked")

    monkeypatch.setattr(bench, "run_benchmark", measured)
    monkeypatch.chdir(tmp_path)
    (tmp_path / "sub").mkdir()
    before = _snapshot(tmp_path)
    assert main(["bench", "--quick", "--out", target]) == 2
    err = capsys.readouterr().err
    assert needle in err and len(err.strip().splitlines()) == 1, err
    assert _snapshot(tmp_path) == before


def test_bench_writes_its_file_and_nothing_else(tmp_path, capsys, monkeypatch):
    import quadmanip.bench as bench

    monkeypatch.setattr(
        bench, "run_benchmark", lambda quick, progress=None: {"quick": quick, "import_s": 0.3}
    )
    (tmp_path / "keep.txt").write_text("mine")
    assert main(["bench", "--quick", "--out", str(tmp_path / "b.json")]) == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["b.json", "keep.txt"]
    assert json.loads((tmp_path / "b.json").read_text())["import_s"] == 0.3


# ------------------------------------------------------------------ what a sweep flies
def test_a_sweep_says_when_it_flies_gains_the_certifier_rejects(tmp_path, capsys):
    (tmp_path / "s.toml").write_text(SPEC.replace(
        "load_mass_true_kg = [0.05, 0.11]", '"gains.attitude.lambda[2]" = [0.025, 0.5]'))
    assert main(["sweep", str(tmp_path / "s.toml"), "--out", str(tmp_path / "o"),
                 "--no-progress"]) == 0  # fmt: skip
    out = capsys.readouterr().out
    assert "note: 1 of 2 flights fly gains the certifier rejects" in out, out
    assert "flight 1:" in out


def test_a_certified_sweep_has_no_note(tmp_path, capsys):
    (tmp_path / "s.toml").write_text(SPEC)
    assert main(["sweep", str(tmp_path / "s.toml"), "--out", str(tmp_path / "o"),
                 "--no-progress"]) == 0  # fmt: skip
    assert "certifier rejects" not in capsys.readouterr().out


def test_gains_paper_is_the_builtin_set_even_beside_a_local_file_of_that_name(
    tmp_path, capsys, monkeypatch
):
    from quadmanip.cli import load_gains_toml

    monkeypatch.chdir(tmp_path)
    Path("paper").write_text("[attitude]\nlambda = [9.0, 9.0, 9.0]\n")  # a stray file
    gains = load_gains_toml("paper")
    assert gains.attitude.lambda_ != (9.0, 9.0, 9.0)
    assert load_gains_toml("./paper").attitude.lambda_ == (9.0, 9.0, 9.0)
    (tmp_path / "short.toml").write_text(SHORT)
    assert main(["run", "short.toml", "--out", "o", "--gains", "paper", "--no-progress",
                 "--no-animation", "--no-figures"]) == 0  # fmt: skip
    out = capsys.readouterr().out
    assert "the built-in 'paper' gains" in out and "pass ./paper to use it" in out, out


def test_an_arm_target_outside_the_joint_limits_is_refused_before_any_flight(
    tmp_path, capsys, no_flight
):
    grid = '"arm_targets[0].angles_deg" = [[0, 10, 0], [0, 300, 0]]'
    text = SPEC.replace("arm_targets = []\n", "").replace(
        "load_mass_true_kg = [0.05, 0.11]", grid
    ) + "[[scenario.arm_targets]]\ntime_s = 0.05\nangles_deg = [0.0, 0.0, 0.0]\n"
    (tmp_path / "s.toml").write_text(text)
    err = _refused(["sweep", str(tmp_path / "s.toml"), "--out", str(tmp_path / "out")], capsys,
                   [tmp_path], "flight 1")  # fmt: skip
    assert "joint limits" in err, err


@pytest.mark.parametrize(
    "manifest",
    [b"not json", b"[1, 2]", b'{"sets": 5}', b"[" * 100000 + b"]" * 100000, b"\xff\xfe"],
)
def test_a_foreign_manifest_makes_the_command_refuse_not_crash(tmp_path, capsys, no_flight,
                                                               manifest):  # fmt: skip
    (tmp_path / "s.toml").write_text(SPEC)
    out = tmp_path / "out"
    out.mkdir()
    (out / MANIFEST).write_bytes(manifest)
    (out / "tiny.csv").write_text("mine")
    _refused(["sweep", str(tmp_path / "s.toml"), "--out", str(out)], capsys, [out],
             "is not a quadmanip manifest")  # fmt: skip


def test_a_manifest_that_is_a_folder_is_refused(tmp_path, capsys):
    (tmp_path / "short.toml").write_text(SHORT)
    out = tmp_path / "out"
    (out / MANIFEST).mkdir(parents=True)
    _refused(["run", str(tmp_path / "short.toml"), "--out", str(out), "--no-progress"], capsys,
             [out], "not a regular file")  # fmt: skip


def test_a_growing_files_proof_covers_its_prefix_and_one_unproved_line(tmp_path):
    from quadmanip._files import proved

    out = tmp_path
    (out / "t.csv").write_bytes(b"flight,x\n0,1\n")
    import hashlib

    head = b"flight,x\n0,1\n"
    record = {"sha256": hashlib.sha256(head).hexdigest(), "size": len(head), "prefix": True}
    assert proved(out, "t.csv", record)
    (out / "t.csv").write_bytes(head + b"1,2\n")  # the row written before its proof
    assert proved(out, "t.csv", record)
    (out / "t.csv").write_bytes(head + b"1,2\n2,3\n")  # more than one unproved line: yours
    assert not proved(out, "t.csv", record)
    (out / "t.csv").write_bytes(b"x" + head)  # the proved bytes changed
    assert not proved(out, "t.csv", record)
    empty = {"sha256": hashlib.sha256(b"").hexdigest(), "size": 0, "prefix": True}
    (out / "t.csv").write_bytes(head)  # an empty start, then the header with the first row
    assert proved(out, "t.csv", empty)
    (out / "t.csv").write_bytes(b"my,own\n1,2\n3,4\n")
    assert not proved(out, "t.csv", empty)
