"""Write the files of one run into a folder: one run per folder, replaced all or nothing.

:func:`write_run_outputs` renders every file of a run (metrics, trajectory, figures,
animation) into a hidden staging folder ``.quadmanip-run-<pid>-<random>`` inside the
destination, then swaps the sets: the previous run's files (every name in :data:`RUN_FILES`
and every name its ``trajectory.npz`` metadata lists under ``run_files``) are moved into the
staging folder, the new files are moved in, and only then is the old set deleted. If any
move fails the moves are undone, so the folder holds either the whole new run or the old
one untouched; files that are not a run's (your notes, other folders) are never touched.

A process killed while writing leaves its staging folder behind. The next
:func:`write_run_outputs` into the same folder finds staging folders whose process (the pid
in the name) is gone and removes them, first putting the previous run back if the swap was
interrupted halfway (:func:`remove_stale_staging`).
"""

from __future__ import annotations

import json
import os
import re
import shutil
import tempfile
import zipfile
from collections.abc import Iterable
from pathlib import Path

import numpy as np

from .errors import OutputError
from .results import TRAJECTORY_NPZ, SimulationResult

__all__ = [
    "RUN_FILES",
    "STAGING_PREFIX",
    "DEFAULT_SAVE_PERIOD_S",
    "check_output_dir",
    "remove_stale_staging",
    "run_files",
    "write_run_outputs",
]

RUN_FILES = (
    "metrics.json",
    "trajectory.npz",
    "trajectory.csv",
    "fig3.png",
    "fig4.png",
    "animation.html",
)
"""Every file a run can write (a run writes a subset; the others are removed)."""

STAGING_PREFIX = ".quadmanip-run-"
"""Name prefix of a staging folder: ``.quadmanip-run-<pid>-<random>``."""

DEFAULT_SAVE_PERIOD_S = 0.01
"""Default period [s] of the samples written to ``trajectory.npz``/``.csv`` by
``quadmanip run`` (metrics and figures use every recorded sample)."""

_JOURNAL = "journal.json"  # inside the staging folder: the names being swapped
_OLD = "previous-run"  # inside the staging folder: the previous run's files during the swap
_COMMITTED = "committed"  # inside the staging folder: the new set is complete in place
_STAGING_RE = re.compile(re.escape(STAGING_PREFIX) + r"(\d+)-")
_PLAIN_NAME = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_.-]{0,200}")


def check_output_dir(out_dir: str | os.PathLike) -> Path:
    """Return ``out_dir`` as a Path if it is (or can be created as) a writable folder.

    Raises :class:`OutputError` if a component of the path is too long for the file system,
    if it is a file, or if it or its nearest existing parent is not writable (tried by
    creating and removing an empty probe folder there, since permission bits do not bind
    every user, e.g. root, or file system, e.g. /proc). Nothing is left behind.
    """
    path = Path(out_dir)
    _check_name_lengths(path)
    try:
        exists = path.exists()
    except OSError as exc:  # e.g. ENAMETOOLONG for the whole path
        raise OutputError(f"output path {str(path)!r} cannot be used: {exc.strerror}") from exc
    if exists and not path.is_dir():
        raise OutputError(
            f"output path {str(path)!r} is a file; expected a folder (new or existing)"
        )
    probe = path
    while not probe.exists():
        probe = probe.parent
    if not probe.is_dir() or not os.access(probe, os.W_OK | os.X_OK):
        raise OutputError(f"output folder {str(path)!r} is not writable (checked {str(probe)!r})")
    try:
        os.rmdir(tempfile.mkdtemp(prefix=".quadmanip-probe-", dir=probe))
    except OSError as exc:
        raise OutputError(
            f"output folder {str(path)!r} is not writable (cannot create a folder in "
            f"{str(probe)!r}: {exc.strerror or exc})"
        ) from exc
    return path


def _check_name_lengths(path: Path) -> None:
    """Refuse a path component longer than the file system allows (``NAME_MAX``)."""
    name_max = 255
    for anchor in (*path.parents, Path(".")):
        try:
            name_max = os.pathconf(anchor, "PC_NAME_MAX")
            break
        except (OSError, ValueError):  # missing, or itself too long: try its parent
            continue
    for part in path.parts:
        if len(os.fsencode(part)) > name_max:
            raise OutputError(
                f"output path component {part[:40]!r}... is {len(os.fsencode(part))} bytes "
                f"long; the file system accepts at most {name_max} per folder name"
            )


def _pid_alive(pid: int) -> bool:
    if pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # exists, owned by someone else
        return True
    return True


def remove_stale_staging(out_dir: str | os.PathLike) -> list[Path]:
    """Remove staging folders in ``out_dir`` left by processes that no longer run.

    A staging folder caught halfway through the swap (its journal written, not marked
    committed) is rolled back first: the new files it had moved in are removed and the
    previous run's files are moved back. Folders of live processes are left alone.
    Returns the folders removed.
    """
    out = Path(out_dir)
    removed: list[Path] = []
    try:
        entries = list(out.iterdir())
    except OSError:
        return removed
    for stage in entries:
        match = _STAGING_RE.match(stage.name)
        if not match or not stage.is_dir() or stage.is_symlink():
            continue
        if int(match.group(1)) == os.getpid() or _pid_alive(int(match.group(1))):
            continue
        if (stage / _JOURNAL).exists() and not (stage / _COMMITTED).exists():
            try:
                journal = json.loads((stage / _JOURNAL).read_text())
                _roll_back(out, stage, journal["new"], journal["old"])
            except (OSError, ValueError, KeyError, TypeError) as exc:
                raise OutputError(
                    f"cannot restore the run interrupted in {str(stage)!r}: {exc}; the "
                    f"previous run's files are in {str(stage / _OLD)!r}"
                ) from exc
        shutil.rmtree(stage, ignore_errors=True)
        removed.append(stage)
    return removed


def run_files(out_dir: str | os.PathLike) -> list[str] | None:
    """The names of the files of the run in ``out_dir``, as its ``trajectory.npz`` metadata
    lists them (``run_files``); ``None`` when there is no readable run there."""
    try:
        with np.load(Path(out_dir) / TRAJECTORY_NPZ, allow_pickle=False) as data:
            listed = json.loads(str(data["metadata_json"]))["run_files"]
    except (OSError, ValueError, KeyError, TypeError, EOFError, zipfile.BadZipFile):
        return None  # missing or unreadable: no run of ours
    return listed if isinstance(listed, list) else None


def _previous_run_files(out: Path) -> list[str]:
    """Names of the files of the run now in ``out``: :data:`RUN_FILES` and what its
    metadata lists under ``run_files`` (plain names only)."""
    names = list(RUN_FILES)
    listed = run_files(out) or []
    if isinstance(listed, list):
        for name in listed:
            if isinstance(name, str) and _PLAIN_NAME.fullmatch(name) and name not in names:
                names.append(name)
    return [n for n in names if os.path.lexists(out / n)]


def _roll_back(out: Path, stage: Path, new: Iterable[str], old: Iterable[str]) -> None:
    """Undo a partial swap: remove the new files already moved in, move the old ones back."""
    for name in new:
        if not os.path.lexists(stage / name) and os.path.lexists(out / name):
            os.unlink(out / name)
    for name in old:
        if os.path.lexists(stage / _OLD / name):
            os.replace(stage / _OLD / name, out / name)


def _swap_in(out: Path, stage: Path, new: list[str]) -> None:
    """Replace the previous run in ``out`` by the files ``new`` of ``stage``, all or nothing."""
    old = _previous_run_files(out)
    for name in old:
        target = out / name
        if target.is_dir() and not target.is_symlink():
            raise OutputError(
                f"cannot replace {str(target)!r}: it is a folder, not a file of an earlier run; "
                "move it away or choose another --out"
            )
    (stage / _OLD).mkdir()
    (stage / _JOURNAL).write_text(json.dumps({"new": new, "old": old}))
    try:
        for name in old:
            os.replace(out / name, stage / _OLD / name)
        for name in new:
            os.replace(stage / name, out / name)
        (stage / _COMMITTED).touch()
    except BaseException as exc:
        try:
            _roll_back(out, stage, new, old)
        except OSError as undo:
            raise OutputError(
                f"cannot write the run's files into {str(out)!r} ({exc}) nor put the previous "
                f"run back ({undo}); its files are in {str(stage / _OLD)!r}"
            ) from exc
        raise


def write_run_outputs(
    result: SimulationResult,
    out_dir: str | os.PathLike,
    animation: bool = True,
    figures: bool = True,
    model=None,
    csv: bool = False,
    save_every: int = 1,
) -> dict[str, Path]:
    """Write the files of one run into ``out_dir`` (replacing the previous run there, all or
    nothing) and return their paths by name.

    Files: ``metrics.json`` (:meth:`SimulationResult.metrics` of every recorded sample),
    ``trajectory.npz`` (recorded samples ``0, save_every, ...``, see
    :meth:`SimulationResult.save`; its metadata lists the run's files under ``run_files``,
    :func:`run_files`), ``trajectory.csv`` (with
    ``csv``), ``fig3.png`` and ``fig4.png`` (with ``figures``, when there is at least one
    sample), ``animation.html`` (with ``animation``; the last good state when there is no
    sample). ``model`` (a :class:`~quadmanip.model.QuadManipModel`) is used for the
    animation; by default the paper's vehicle (quadmanip.params).
    """
    out = check_output_dir(out_dir)
    created = [p for p in (out, *out.parents) if not p.exists()]  # removed again on failure
    try:
        out.mkdir(parents=True, exist_ok=True)
        remove_stale_staging(out)
        stage = Path(tempfile.mkdtemp(prefix=f"{STAGING_PREFIX}{os.getpid()}-", dir=out))
    except OSError as exc:
        _remove_empty(created)
        raise OutputError(f"cannot create the output folder {str(out)!r}: {exc}") from exc
    figures = figures and result.n_samples > 0  # nothing to plot before the first sample
    names = ["metrics.json", "trajectory.npz"]
    names += ["trajectory.csv"] * bool(csv) + ["fig3.png", "fig4.png"] * bool(figures)
    names += ["animation.html"] * bool(animation)
    done = False
    try:
        result.write_metrics_json(stage / "metrics.json")
        result.save(stage, csv=csv, every=save_every, run_files=names)
        if figures:
            from .plotting import plot_fig3, plot_fig4, save_figure

            save_figure(plot_fig3(result), stage / "fig3.png")
            save_figure(plot_fig4(result), stage / "fig4.png")
        if animation:
            from .model import QuadManipModel
            from .visualization import write_animation_html

            model = model or QuadManipModel.from_params()
            if result.n_samples:
                t, q = result.t_s, result.q
            else:  # stopped before the first sample: show the last good state
                t, q = np.array([result.final_t_s]), result.final_q[None, :]
            title = f"quadmanip: {result.scenario.name}"
            if result.diagnostic is not None:  # the page says the run stopped, when and why
                title += f" — stopped: {result.diagnostic.cause}"
            write_animation_html(stage / "animation.html", model, t, q, title=title)
        missing = [n for n in names if not (stage / n).is_file()]
        if missing:
            raise OutputError(f"internal: the run did not produce {missing}")
        _swap_in(out, stage, names)
        done = True
        return {name: out / name for name in names}
    except OutputError:
        raise
    except OSError as exc:
        raise OutputError(f"cannot write the run's files into {str(out)!r}: {exc}") from exc
    finally:
        if done or not (stage / _OLD).exists() or not any((stage / _OLD).iterdir()):
            shutil.rmtree(stage, ignore_errors=True)
        if not done:
            _remove_empty(created)


def _remove_empty(folders: list[Path]) -> None:
    """Remove the folders this call created (deepest first), if they are still empty."""
    for folder in folders:
        try:
            folder.rmdir()
        except OSError:
            return
