"""The README's code blocks, run as written, in order, on a fresh copy of the repository with
a fresh venv: what a newcomer types after cloning.

* The copy holds the files git would clone (tracked and not ignored); step 1 of the README
  (the first ``bash`` block) creates its ``.venv`` and flies the paper's scenario there.
* Every later ``bash`` block runs in the copy with ``bash -e``; a ``toml`` block whose first
  line is ``# NAME.toml`` is the file ``NAME.toml`` of the copy; a ``python`` block starts
  with ``# NAME.py: COMMAND``, is saved as ``NAME.py`` and run with ``COMMAND``. A block of
  another form fails the test: the README must say how each block is used.
* Step 2 (the test command) is not run here: it is this suite. Its parts are checked instead.
* The sweep recipe (30 flights of 40 s, twice) runs with ``QUADMANIP_README_FLIGHTS=2``:
  ``tests/readme_shim/sitecustomize.py`` then cuts each sweep to its first two flights. The
  commands are the README's.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
README = REPO / "README.md"
SHIM = Path(__file__).resolve().parent / "readme_shim"
SWEEP_FLIGHTS = 2
"""Flights each sweep of the README keeps when the suite runs it (see the module docstring)."""
BLOCK_TIMEOUT_S = 3600.0
"""Safety net only: each block is waited for until it ends."""


def readme_blocks(text: str) -> list[tuple[str, str]]:
    """The fenced code blocks of a Markdown text: ``[(language, code), ...]`` in order."""
    fence = re.compile(r"^```(\w*)\n(.*?)^```", re.M | re.S)
    return [(m.group(1), m.group(2)) for m in fence.finditer(text)]


def readme_steps(text: str) -> tuple[str, str, list[tuple[str, str]]]:
    """README step 1, step 2 (the first block, split at its ``# 2.`` comment) and the later
    blocks."""
    blocks = readme_blocks(text)
    lang, first = blocks[0]
    assert lang == "bash" and first.startswith("# 1. "), "the README must open with its steps"
    step1, sep, step2 = first.partition("\n# 2. ")
    assert sep, "the first block holds no step 2"
    return step1 + "\n", "# 2. " + step2, blocks[1:]


STEP1, STEP2, LATER = readme_steps(README.read_text())
BLOCKS = [("bash", STEP1), ("bash", STEP2), *LATER]
"""Step 1, step 2, then every later block of the README."""


def _is_test_step(code: str) -> bool:
    return "-m pytest" in code


def _block_id(i: int) -> str:
    lang, code = BLOCKS[i]
    first = code.strip().splitlines()[0][:40]
    return f"{i}-{lang}-{re.sub(r'[^A-Za-z0-9_.]+', '_', first).strip('_')}"


def _clone_files() -> list[str]:
    listed = subprocess.run(
        ["git", "ls-files", "-z", "--cached", "--others", "--exclude-standard"],
        cwd=REPO, capture_output=True, check=True,
    ).stdout.decode()
    return [name for name in listed.split("\0") if name and (REPO / name).is_file()]


def _run(command: list[str], cwd: Path, env: dict[str, str]) -> subprocess.CompletedProcess:
    return subprocess.run(
        command, cwd=cwd, env=env, capture_output=True, text=True, timeout=BLOCK_TIMEOUT_S
    )


def _base_env() -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    # The suite's own venv must not leak in: the copy's .venv is the one the README uses.
    own_bin = str(Path(sys.executable).parent)
    env["PATH"] = os.pathsep.join(p for p in env.get("PATH", "").split(os.pathsep) if p != own_bin)
    return env


@pytest.fixture(scope="module")
def clone(tmp_path_factory) -> Path:
    """A fresh copy of the repository where README step 1 ran as written."""
    root = tmp_path_factory.mktemp("readme") / "quadmanip"
    for name in _clone_files():
        target = root / name
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(REPO / name, target)
    lang, step1 = BLOCKS[0]
    assert lang == "bash" and "python3 -m venv .venv" in step1, "step 1 creates no venv"
    done = _run(["bash", "-e", "-c", step1], root, _base_env())
    assert done.returncode == 0, (done.stdout[-3000:], done.stderr[-3000:])
    for name in ("metrics.json", "trajectory.npz", "fig3.png", "fig4.png", "animation.html"):
        assert (root / "out" / "paper" / name).stat().st_size > 0, name
    for i, (lang, code) in enumerate(BLOCKS):  # the files the README asks for
        if lang == "toml":
            header = re.fullmatch(r"# (\S+\.toml)", code.splitlines()[0])
            assert header, f"toml block {i} does not start with '# NAME.toml'"
            (root / header.group(1)).write_text(code)
    return root


def test_the_readme_has_the_blocks_this_test_runs():
    langs = [lang for lang, _ in BLOCKS]
    assert langs[0] == "bash" and _is_test_step(BLOCKS[1][1])
    assert set(langs) <= {"bash", "python", "toml"}, langs
    assert langs.count("python") >= 3 and langs.count("bash") >= 5


def test_step_2_is_the_suite_with_its_quick_subset():
    """Step 2 is this suite, so it is not run here; what it needs is there."""
    lang, code = BLOCKS[1]
    assert len(code.strip().splitlines()) == 2 and lang == "bash"  # a comment, one command
    assert '.venv/bin/pip install -e ".[dev]"' in code and ".venv/bin/python -m pytest -q" in code
    assert (REPO / ".ci" / "install_chromium.sh").is_file()
    assert '-m "not slow"' in README.read_text()
    pyproject = (REPO / "pyproject.toml").read_text()
    assert re.search(r'markers = \[\s*"slow:', pyproject), "the slow marker is not registered"


@pytest.mark.parametrize("index", range(2, len(BLOCKS)), ids=_block_id)
def test_readme_block_runs_as_written(clone, index):
    lang, code = BLOCKS[index]
    if lang == "toml":  # written by the fixture; the bash block after it runs it
        assert (clone / code.splitlines()[0][2:]).read_text() == code
        return
    env = _base_env()
    env["PYTHONPATH"] = str(SHIM)
    env["QUADMANIP_README_FLIGHTS"] = str(SWEEP_FLIGHTS)
    env["MPLBACKEND"] = "Agg"
    if lang == "bash":
        assert ".venv/bin/" in code, "a command after step 1 must use the venv's path"
        done = _run(["bash", "-e", "-c", code], clone, env)
    else:
        header = re.match(r"# (\S+\.py): (\.venv/bin/python \S+\.py)\b", code.splitlines()[0])
        assert header, f"python block {index} does not start with '# NAME.py: COMMAND'"
        name, command = header.groups()
        (clone / name).write_text(code)
        done = _run(["bash", "-e", "-c", command], clone, env)
    assert done.returncode == 0, (done.stdout[-3000:], done.stderr[-3000:])
    assert "Traceback" not in done.stderr, done.stderr[-3000:]
