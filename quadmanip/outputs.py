"""Write the files of one run into a folder: one run per folder, replaced all or nothing.

:func:`write_run_outputs` renders every file of a run (metrics, trajectory, figures,
animation) into a hidden staging folder inside the destination, then swaps the sets with
:func:`quadmanip._files.commit_files`: the previous run's files (those the folder's manifest,
``.quadmanip-manifest.json``, proves a run wrote: same name, same bytes) are moved aside, the
new files are moved in, the manifest is switched, and only then is the old set deleted. If
any step fails the moves are undone, so the folder holds either the whole new run or the old
one untouched. Files that are not a run's (your notes, your own ``trajectory.csv``, a run's
file you edited, other folders) are never touched: a run that would overwrite one is refused
before it flies (:func:`check_run_folder`).

A process killed while writing leaves its staging folder behind. The next command writing
into the same folder finds staging folders whose process (the pid in the name) is gone and
removes them, first putting the previous run back if the swap was interrupted halfway
(:func:`remove_stale_staging`).
"""

from __future__ import annotations

import json
import os
import re
import tempfile
import zipfile
from pathlib import Path

import numpy as np

from ._files import (
    MANIFEST,
    STAGING_PREFIX,
    check_replaceable,
    commit_files,
    discard_staging,
    new_staging,
    remove_stale_staging,
)
from .errors import OutputError
from .results import TRAJECTORY_NPZ, SimulationResult

__all__ = [
    "RUN_FILES",
    "RUN_SET",
    "MANIFEST",
    "STAGING_PREFIX",
    "DEFAULT_SAVE_PERIOD_S",
    "check_output_dir",
    "check_run_folder",
    "run_names",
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

RUN_SET = "run"
"""Key of a run's files in the folder's manifest."""

DEFAULT_SAVE_PERIOD_S = 0.01
"""Default period [s] of the samples written to ``trajectory.npz``/``.csv`` by
``quadmanip run`` (metrics and figures use every recorded sample)."""



def check_output_dir(out_dir: str | os.PathLike) -> Path:
    """Return ``out_dir`` as a Path if it is (or can be created as) a writable folder.

    Raises :class:`OutputError` if a component of the path is too long for the file system,
    if it is a file, or if it or its nearest existing parent is not writable (tried by
    creating and removing an empty probe folder there, since permission bits do not bind
    every user, e.g. root, or file system, e.g. /proc). Nothing is left behind.
    """
    from ._files import path_argument

    path = path_argument(out_dir, "output folder")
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


def run_files(out_dir: str | os.PathLike) -> list[str] | None:
    """The names of the files of the run in ``out_dir``, as its ``trajectory.npz`` metadata
    lists them (``run_files``); ``None`` when there is no readable run there."""
    try:
        with np.load(Path(out_dir) / TRAJECTORY_NPZ, allow_pickle=False) as data:
            listed = json.loads(str(data["metadata_json"]))["run_files"]
    except (OSError, ValueError, KeyError, TypeError, EOFError, zipfile.BadZipFile):
        return None  # missing or unreadable: no run of ours
    return listed if isinstance(listed, list) else None


def run_names(
    animation: bool = True, figures: bool = True, csv: bool = False
) -> list[str]:
    """The files a run writes with these options (figures need at least one sample)."""
    names = ["metrics.json", "trajectory.npz"]
    names += ["trajectory.csv"] * bool(csv) + ["fig3.png", "fig4.png"] * bool(figures)
    return names + ["animation.html"] * bool(animation)


def check_run_folder(out_dir: str | os.PathLike, names: list[str]) -> Path:
    """:func:`check_output_dir`, and refuse (before the run) a folder where a file the run
    would write exists but is not a file of an earlier run there (your own ``animation.html``,
    a ``metrics.json`` you edited): the run never overwrites it."""
    out = check_output_dir(out_dir)
    remove_stale_staging(out)  # a killed run's half swap is undone before the check
    check_replaceable(out, RUN_SET, names)
    return out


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
    if not isinstance(result, SimulationResult):
        raise OutputError(f"result must be a SimulationResult; got {result!r}"[:200])
    out = check_output_dir(out_dir)
    figures = figures and result.n_samples > 0  # nothing to plot before the first sample
    names = run_names(animation, figures, csv)
    created = [p for p in (out, *out.parents) if not p.exists()]  # removed again on failure
    try:
        out.mkdir(parents=True, exist_ok=True)
        remove_stale_staging(out)
        check_replaceable(out, RUN_SET, names)
        stage = new_staging(out)
    except OutputError:
        _remove_empty(created)
        raise
    except OSError as exc:
        _remove_empty(created)
        raise OutputError(f"cannot create the output folder {str(out)!r}: {exc}") from exc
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
            note = None
            if result.diagnostic is not None:  # the page says the run stopped, when and why
                title += f" — stopped: {result.diagnostic.cause}"
                cause = re.sub(r" at t = \S+ s$", "", result.diagnostic.cause)  # said first
                note = f"■ stopped at t = {result.diagnostic.time_s:.6g} s: {cause}"
            write_animation_html(stage / "animation.html", model, t, q, title=title,
                                 ground_height_m=result.scenario.ground.height_m,
                                 note=note)  # fmt: skip
        missing = [n for n in names if not (stage / n).is_file()]
        if missing:
            raise OutputError(f"internal: the run did not produce {missing}")
        commit_files(out, stage, RUN_SET, names)
        done = True
        return {name: out / name for name in names}
    except OutputError:
        raise
    except OSError as exc:
        raise OutputError(f"cannot write the run's files into {str(out)!r}: {exc}") from exc
    finally:
        discard_staging(stage)
        if not done:
            _remove_empty(created)


def _remove_empty(folders: list[Path]) -> None:
    """Remove the folders this call created (deepest first), if they are still empty."""
    for folder in folders:
        try:
            folder.rmdir()
        except OSError:
            return
