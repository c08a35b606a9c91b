"""The notebooks: committed with their outputs (``notebooks/store_outputs.py``: executed in
full, each Meshcat page stored as a still), and each runs headless from top to bottom.

Each notebook is executed with nbclient in a kernel that runs this interpreter (a kernelspec
written into a temporary folder), with ``MPLBACKEND=Agg`` and ``QUADMANIP_NOTEBOOK_FAST=1``,
its working folder being ``notebooks/`` as for a reader. A run fails on any cell error, if the
kernel runs another interpreter, if the kernel leaves a child process behind (e.g. a Meshcat
server) or outlives its shutdown, or if anything in the repository was created or changed.
"""

from __future__ import annotations

import json
import os
import signal
import sys
from pathlib import Path

import nbformat
import pytest
from jupyter_client.kernelspec import KernelSpecManager
from jupyter_client.manager import KernelManager
from nbclient import NotebookClient

ROOT = Path(__file__).resolve().parent.parent
NOTEBOOK_DIR = ROOT / "notebooks"
NOTEBOOKS = sorted(NOTEBOOK_DIR.glob("*.ipynb"))
EXPECTED = ("00_model_tour.ipynb", "01_paper_scenario.ipynb", "02_beyond_the_paper.ipynb",
            "03_learning.ipynb")
KERNEL_NAME = "quadmanip-test"
CELL_TIMEOUT_S = 180
PROBE = "import os, sys\nprint(repr(sys.executable))\nprint(repr(os.getcwd()))"
# Caches that tools may refresh while the notebooks run; they are not the notebooks' writes.
IGNORED_DIRS = {".git", "__pycache__", ".pytest_cache", ".ruff_cache", ".hypothesis", ".mypy_cache"}


def _snapshot(root: Path) -> dict[str, tuple[int, int]]:
    """``relative path -> (mtime_ns, size)`` of every file under ``root`` outside caches."""
    files = {}
    for folder, dirs, names in os.walk(root):
        dirs[:] = [d for d in dirs if d not in IGNORED_DIRS and not d.endswith(".egg-info")]
        for name in names:
            path = Path(folder, name)
            try:
                st = path.lstat()
            except FileNotFoundError:
                continue
            files[str(path.relative_to(root))] = (st.st_mtime_ns, st.st_size)
    return files


def _stat(pid: int) -> tuple[str, int] | None:
    """``(state, parent pid)`` of a live process from ``/proc/<pid>/stat``, else ``None``."""
    try:
        text = Path(f"/proc/{pid}/stat").read_text()
    except (FileNotFoundError, ProcessLookupError):
        return None
    fields = text[text.rindex(")") + 2 :].split()  # the command name may hold spaces
    return fields[0], int(fields[1])


def _descendants(pid: int) -> set[int]:
    """Pids of every live (non-zombie) descendant of ``pid``, from ``/proc``."""
    parents = {}
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit() and (st := _stat(int(entry.name))) is not None and st[0] != "Z":
            parents[int(entry.name)] = st[1]
    found, frontier = set(), {pid}
    while frontier:
        frontier = {child for child, parent in parents.items() if parent in frontier} - found
        found |= frontier
    return found


def _describe(pids: set[int]) -> list[str]:
    out = []
    for pid in sorted(pids):
        try:
            cmd = Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode().strip()
        except (FileNotFoundError, ProcessLookupError):
            cmd = "(gone)"
        out.append(f"{pid}: {cmd}")
    return out


def _alive(pid: int) -> bool:
    st = _stat(pid)
    return st is not None and st[0] != "Z"


def _stream_text(cell) -> str:
    return "".join(o.get("text", "") for o in cell.outputs if o.output_type == "stream")


@pytest.fixture(scope="module")
def kernel_spec_manager(tmp_path_factory) -> KernelSpecManager:
    """A kernelspec that starts ipykernel with ``sys.executable``, in a temporary folder."""
    base = tmp_path_factory.mktemp("kernels")
    spec_dir = base / KERNEL_NAME
    spec_dir.mkdir()
    spec = {
        "argv": [sys.executable, "-m", "ipykernel_launcher", "-f", "{connection_file}"],
        "display_name": "quadmanip test kernel",
        "language": "python",
        "env": {"MPLBACKEND": "Agg", "QUADMANIP_NOTEBOOK_FAST": "1"},
    }
    (spec_dir / "kernel.json").write_text(json.dumps(spec))
    return KernelSpecManager(kernel_dirs=[str(base)])


def test_the_expected_notebooks_are_tested():
    assert tuple(p.name for p in NOTEBOOKS) == EXPECTED


def _store_outputs():
    """``notebooks/store_outputs.py`` as a module (it writes the stored notebooks)."""
    import importlib.util

    path = NOTEBOOK_DIR / "store_outputs.py"
    spec = importlib.util.spec_from_file_location("store_outputs", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _check_quiet(name: str, nb) -> None:
    """No error, nothing on stderr (a warning, a progress bar), no progress bar's remnant."""
    for index, cell in enumerate(nb.cells):
        if cell.cell_type != "code":
            continue
        kinds = [(o.output_type, o.get("name")) for o in cell.outputs]
        assert ("error", None) not in kinds, f"{name} cell {index}: an error"
        assert ("stream", "stderr") not in kinds, f"{name} cell {index}: {_stream_text(cell)!r}"
        assert "%|" not in _stream_text(cell), f"{name} cell {index}: a progress bar is left"


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.name)
def test_notebook_is_committed_with_its_outputs(path):
    """A reader on the web sees what a run shows: every code cell ran once, in order, in the
    full mode; no error, warning or progress bar; the figures as PNG; a Meshcat page (over
    1 MB) is stored as a still with a note; the file stays under 1 MB."""
    store = _store_outputs()
    nb = nbformat.read(path, as_version=4)
    nbformat.validate(nb)
    codes = [c for c in nb.cells if c.cell_type == "code"]
    assert [c.execution_count for c in codes] == list(range(1, len(codes) + 1)), path.name
    assert all(c.outputs for c in codes if "display(" in c.source or "print(" in c.source)
    for cell in codes:
        for output in cell.outputs:
            assert len(json.dumps(output)) < store.MAX_OUTPUT_BYTES, path.name
            assert "execution" not in cell.metadata
    _check_quiet(path.name, nb)
    assert "widgets" not in nb.metadata, f"{path.name} stores widget state"
    assert path.stat().st_size < 1_000_000, f"{path.name}: {path.stat().st_size} bytes"
    _check_content(path.name, nb, fast=False)


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.name)
def test_notebook_runs_headless_and_leaves_nothing_behind(path, kernel_spec_manager, tmp_path):
    nb = nbformat.read(path, as_version=4)
    nb.cells.insert(0, nbformat.v4.new_code_cell(PROBE))
    assert Path("/proc/self/stat").is_file(), "this test reads processes from /proc (Linux)"
    children_before = _descendants(os.getpid())
    repo_before = _snapshot(ROOT)

    km = KernelManager(kernel_name=KERNEL_NAME, kernel_spec_manager=kernel_spec_manager)
    client = NotebookClient(
        nb,
        km=km,
        timeout=CELL_TIMEOUT_S,
        startup_timeout=60,
        resources={"metadata": {"path": str(NOTEBOOK_DIR)}},
    )
    kernel_pid = None
    strays: set[int] = set()
    try:
        client.execute()  # raises CellExecutionError on the first failing cell
        kernel_pid = km.provisioner.pid
        strays = _descendants(kernel_pid)
        left_running = _describe(strays)
    finally:
        if km.has_kernel:
            km.shutdown_kernel(now=False)
        if client.kc is not None:
            client.kc.stop_channels()
        for pid in strays:  # the notebook's own leftovers, by pid, so a failure leaks nothing
            if _alive(pid):
                os.kill(pid, signal.SIGKILL)
    assert left_running == [], f"{path.name} left processes behind: {left_running}"

    probe = _stream_text(nb.cells[0]).splitlines()
    assert probe[0] == repr(sys.executable), "the kernel runs another interpreter"
    assert probe[1] == repr(str(NOTEBOOK_DIR))

    assert not _alive(kernel_pid), "the kernel outlived its shutdown"
    leftover = _descendants(os.getpid()) - children_before
    assert not leftover, f"processes left behind: {_describe(leftover)}"

    repo_after = _snapshot(ROOT)
    created = sorted(set(repo_after) - set(repo_before))
    changed = sorted(k for k in repo_before if k in repo_after and repo_after[k] != repo_before[k])
    assert created == [] and changed == [], (
        f"{path.name} wrote into the repository: created {created}, changed {changed}"
    )

    for index, cell in enumerate(nb.cells):
        if cell.cell_type == "code":
            errors = [o for o in cell.outputs if o.output_type == "error"]
            assert errors == [], f"{path.name} cell {index}: {errors}"
    _check_quiet(path.name, nb)
    _check_content(path.name, nb)


def _check_content(name: str, nb, fast: bool = True) -> None:
    """What each notebook must show: its figures, its Meshcat pages (run) or the notes that
    stand for them (stored) and its checks; ``fast``: run with QUADMANIP_NOTEBOOK_FAST."""
    outputs = [o for c in nb.cells if c.cell_type == "code" for o in c.outputs]
    if fast:  # run: the pages themselves
        pages = [o for o in outputs if "<iframe srcdoc=" in o.get("data", {}).get("text/html", "")]
    else:  # stored: each page's still (a PNG) and its note
        mark = "not stored in the notebook: run the cell to see it; above: a still"
        pages = [o for o in outputs if mark in o.get("data", {}).get("text/plain", "")
                 and "image/png" in o["data"]]  # fmt: skip
    images = [o for o in outputs if "image/png" in o.get("data", {}) and o not in pages]
    text = "".join(_stream_text(c) for c in nb.cells if c.cell_type == "code")
    if name == "00_model_tour.ipynb":
        assert len(images) == 1 and len(pages) == 1
        assert "temporary folder removed: True" in text
        assert "written file equals urdf_string(variant): True" in text
        assert "default passes: True; variant passes: False" in text
    elif name == "01_paper_scenario.ipynb":
        assert len(images) == 4 and len(pages) == 2
        assert f"fast mode: {fast}" in text
        assert "all targets met: True" in text
        assert "diverged: False" in text
    elif name == "02_beyond_the_paper.ipynb":
        assert len(images) == 1
        assert f"fast mode: {fast}" in text
        assert "stiff_observer survived: True" in text
        assert "observer cuts the peak error after the drop: True" in text
    elif name == "03_learning.ipynb":
        assert len(images) == 2
        assert f"fast mode: {fast}" in text
        assert "check_env passed: True" in text
        assert "zero residual equals paper: True" in text
        if not fast:  # the README's training run
            assert "learned beats paper: True" in text
            assert "120 iterations, 1920 episodes" in text
