"""Write the files of one run into a folder, all or nothing.

:func:`write_run_outputs` renders every file (metrics, trajectories, figures, animation) into
a temporary folder beside the destination, then moves them into place. If anything fails, the
destination keeps what it had and the temporary folder is removed.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from pathlib import Path

import numpy as np

from .errors import OutputError
from .results import SimulationResult

__all__ = ["RUN_FILES", "check_output_dir", "write_run_outputs"]

RUN_FILES = (
    "metrics.json",
    "trajectory.npz",
    "trajectory.csv",
    "fig3.png",
    "fig4.png",
    "animation.html",
)


def check_output_dir(out_dir: str | os.PathLike) -> Path:
    """Return ``out_dir`` as a Path if it is (or can be created as) a writable folder.

    Raises :class:`OutputError` if it is a file, or if it or its nearest existing parent is not
    writable (tried by creating and removing an empty probe folder there, since permission bits
    do not bind every user, e.g. root, or file system, e.g. /proc). Nothing is left behind.
    """
    path = Path(out_dir)
    if path.exists() and not path.is_dir():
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


def write_run_outputs(
    result: SimulationResult,
    out_dir: str | os.PathLike,
    animation: bool = True,
    figures: bool = True,
    model=None,
) -> dict[str, Path]:
    """Write ``metrics.json``, ``trajectory.npz``/``.csv``, ``fig3.png``, ``fig4.png`` and
    ``animation.html`` (the last three optional) into ``out_dir``; returns their paths.

    ``model`` (a :class:`~quadmanip.model.QuadManipModel`) is used for the animation; by default
    the paper's vehicle (quadmanip.params).
    """
    out = check_output_dir(out_dir)
    created = [p for p in (out, *out.parents) if not p.exists()]  # removed again on failure
    try:
        out.mkdir(parents=True, exist_ok=True)
        stage = Path(tempfile.mkdtemp(prefix=".quadmanip-run-", dir=out))
    except OSError as exc:
        _remove_empty(created)
        raise OutputError(f"cannot create the output folder {str(out)!r}: {exc}") from exc
    done = False
    try:
        result.write_metrics_json(stage / "metrics.json")
        result.save(stage)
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
            write_animation_html(
                stage / "animation.html", model, t, q, title=f"quadmanip: {result.scenario.name}"
            )
        written = {}
        for name in RUN_FILES:
            src = stage / name
            if src.exists():
                os.replace(src, out / name)
                written[name] = out / name
        done = True
        return written
    except OSError as exc:
        raise OutputError(f"cannot write the run's files into {str(out)!r}: {exc}") from exc
    finally:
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
