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


def _figures() -> dict:
    """Figures in the shape `bench --out` writes, each value distinct."""
    by_n = lambda base: {str(n): base + i for i, n in enumerate((1, 16, 256, 1024))}  # noqa: E731
    return {
        "machine": {"cpu_count": 2, "cpus_usable": 2, "load_average_before": [0.25, 0.5, 0.75],
                    "load_average_after": [1.25, 1.5, 1.75], "kernels": "fast"},
        "kernels": "fast", "other_path": "pure", "quick": False,
        "aba4_us": 6.25, "import_s": 0.0125, "import_simulate_s": 1.375, "startup_s": 0.625,
        "rtf_paper": 61.5, "rtf_paper_first_run": 21.5, "rtf_paper_other_path": 2.25,
        "step_us": {"total": 16.25, "aba4": 6.5, "crba2": 1.75, "rest": 8.0},
        "rtf_pinocchio_loop_same_stretch": 3.125, "rtf_mujoco_loop": 1.875,
        "batch_state_steps_per_s": by_n(10000), "batch_state_steps_per_s_2threads": by_n(20000),
        "aba_floor_state_steps_per_s_1thread": by_n(30000),
        "aba_floor_state_steps_per_s": by_n(40000), "batch_to_single_ratio": by_n(1),
        "peak_memory_mb_n1024": 290.5, "compare_wall_s": 175.5, "compare_fraction": 0.25,
        "compare_wall_2_workers_s": 95.5, "native": "on (the library)",
        "rtf_paper_python_calls": 31.5,
    }


def test_bench_from_prints_the_readme_table_of_saved_figures_without_measuring(tmp_path, capsys):
    from quadmanip.cli import main

    saved = tmp_path / "figures.json"
    saved.write_text(json.dumps(_figures()))
    assert main(["bench", "--from", str(saved), "--markdown"]) == 0
    out = capsys.readouterr().out
    lines = out.splitlines()
    assert lines[0].startswith("measured on 2 logical CPUs (2 usable), load average (1 / 5 / 15 "
                               "min) 0.25 / 0.5 / 0.75 before, 1.25 / 1.5 / 1.75 after")
    rows = {}
    for line in lines[4:]:
        assert line.startswith("| ") and line.endswith(" |"), line
        what, value = line[2:-2].split(" | ")
        rows[what] = value
    assert lines[2:4] == ["| what | measured |", "|---|---|"] and len(rows) == len(lines) - 4

    def row(start):
        [value] = [v for k, v in rows.items() if k.startswith(start)]
        return value

    assert row("four `pin.aba`") == "6.25 µs"
    assert row("`import quadmanip`") == "0.0125 s; 1.38 s"
    assert row("a cached process") == "0.625 s"
    assert row("the paper scenario") == "61.5× real time, 16.2 µs a step (2.6 yardsticks)"
    assert row("the same, the process's first run") == "21.5× real time"
    assert row("the same, pure kernels") == "2.25× real time"
    assert row("`pin.aba` four times") == "6.5 / 1.75 / 8 µs"
    assert row("Pinocchio's ABA and CRBA called from the compiled step") == "on (the library)"
    assert row("the same, `pin.aba` / `pin.crba` called from Python") == "31.5× real time"
    assert row("N vehicles on the engine, 1 ABA thread, N = 1 / 16 / 256 / 1024") == (
        "10,000 / 10,001 / 10,002 / 10,003 state-steps/s")
    assert row("the floor, 2 threads") == "40,000 / 40,001 / 40,002 / 40,003 state-steps/s"
    assert row("peak memory") == "290 MB"
    assert row("the README's comparison") == "176 / 95.5 s (25 % flown, scaled)"
    # the text table of the same file: the same figures, aligned
    assert main(["bench", "--from", str(saved)]) == 0
    text = capsys.readouterr().out
    assert "61.5" in text and "175.5" in text and "| what |" not in text


def test_bench_from_refuses_what_is_not_saved_figures(tmp_path, capsys):
    from quadmanip.cli import main

    cases = {
        "missing.json": (None, "no such file"),
        "broken.json": ("{not json", "not a JSON file of figures"),
        "other.json": (json.dumps({"a": 1}), "not figures of `quadmanip bench --out`"),
    }
    for name, (text, said) in cases.items():
        path = tmp_path / name
        if text is not None:
            path.write_text(text)
        assert main(["bench", "--from", str(path)]) == 2
        err = capsys.readouterr().err
        assert said in err and name in err and "\n" == err[-1] and err.count("\n") == 1, err
    saved = tmp_path / "figures.json"
    saved.write_text(json.dumps(_figures()))
    for extra in (["--quick"], ["--out", str(tmp_path / "new.json")]):
        assert main(["bench", "--from", str(saved), *extra]) == 2
        assert "only prints saved figures" in capsys.readouterr().err
    assert not (tmp_path / "new.json").exists()


def test_the_readme_speed_table_is_the_saved_benchmark_run():
    """The README's speed table is what `quadmanip bench --from notebooks/figures/bench.json
    --markdown` prints: the figures shown are the figures measured, not typed."""
    from quadmanip.bench import markdown_table, read_json

    readme = (REPO / "README.md").read_text()
    begin = "<!-- bench table: notebooks/figures/bench.json -->\n"
    end = "\n<!-- end of bench table -->"
    assert begin in readme and end in readme
    shown = readme.split(begin, 1)[1].split(end, 1)[0]
    figures = read_json(REPO / "notebooks" / "figures" / "bench.json")
    assert shown == markdown_table(figures)
    assert figures["quick"] is False  # a full run, not the smoke test
