"""``quadmanip sweep FILE.toml --out DIR``: fly a sweep and write its table and figure.

Writes ``DIR/<name>.csv`` (one row per flight, :class:`quadmanip.sweep.SweepTable`) and
``DIR/<name>.png`` (:func:`quadmanip.sweep.summary_figure`), both or neither. Flights run in
this process by default, on ``--workers N`` processes, or on a Dask cluster
(``--scheduler ADDRESS``, needs the ``cluster`` extra).
"""

from __future__ import annotations

import argparse
import os
import tempfile
from pathlib import Path

from .errors import OutputError, QuadmanipError

__all__ = ["add_parser"]


class SweepUsageError(QuadmanipError):
    """A bad command-line argument of ``quadmanip sweep`` (exit code 2)."""


def add_parser(sub) -> None:
    """Register ``sweep`` on the sub-parsers ``sub`` of the ``quadmanip`` command."""
    p = sub.add_parser(
        "sweep",
        help="fly a grid or random draws of scenarios; write a CSV table and a figure",
        description=(
            "Fly every flight of the sweep FILE.toml (schema: quadmanip.sweep) and write "
            "DIR/<name>.csv (one row per flight) and DIR/<name>.png. Nothing is written "
            "unless every flight has flown."
        ),
    )
    p.add_argument("spec", metavar="FILE.toml", type=Path, help="sweep specification")
    p.add_argument("--out", required=True, type=Path, metavar="DIR", help="output folder")
    p.add_argument(
        "--workers", type=int, default=1, metavar="N", help="processes (default 1: in-process)"
    )
    p.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        help="a dask.distributed scheduler (e.g. tcp://host:8786) instead of local processes",
    )
    p.add_argument("--chunk-size", type=int, metavar="N", help="flights per task")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(run=_run)


def _run(args: argparse.Namespace) -> int:
    from .outputs import check_output_dir
    from .sweep import load_sweep, sweep

    if args.workers < 1:
        raise SweepUsageError(f"--workers must be >= 1; got {args.workers}")
    if args.chunk_size is not None and args.chunk_size < 1:
        raise SweepUsageError(f"--chunk-size must be >= 1; got {args.chunk_size}")
    if args.scheduler is not None and args.workers != 1:
        raise SweepUsageError("give --workers or --scheduler, not both")
    spec = load_sweep(args.spec)  # fails before anything flies or is written
    out = check_output_dir(args.out)
    progress = not args.no_progress
    if args.scheduler is not None:
        try:
            from distributed import Client
        except ImportError:
            raise SweepUsageError(
                "--scheduler needs dask.distributed: pip install 'quadmanip[cluster]'"
            ) from None
        with Client(args.scheduler) as client:
            table = sweep(spec, executor=client.get_executor(), chunk_size=args.chunk_size,
                          progress=progress)  # fmt: skip
    elif args.workers > 1:
        from concurrent.futures import ProcessPoolExecutor

        with ProcessPoolExecutor(args.workers) as pool:
            table = sweep(spec, executor=pool, chunk_size=args.chunk_size, progress=progress)
    else:
        table = sweep(spec, chunk_size=args.chunk_size, progress=progress)
    files = _write(table, out, spec.name)
    survived = int(table.column("survived").sum())
    print(f"{len(table)} flights, {survived} survived; wrote {', '.join(str(f) for f in files)}")
    return 0


def _write(table, out: Path, name: str) -> list[Path]:
    """Write the CSV and the PNG into a staging folder, then move both into ``out``."""
    from .sweep import summary_figure

    out.mkdir(parents=True, exist_ok=True)
    csv_path, png_path = out / f"{name}.csv", out / f"{name}.png"
    try:
        stage = Path(tempfile.mkdtemp(prefix=".quadmanip-sweep-", dir=out))
    except OSError as exc:
        raise OutputError(f"cannot write into {str(out)!r}: {exc.strerror or exc}") from None
    try:
        table.to_csv(stage / csv_path.name)
        summary_figure(table).savefig(stage / png_path.name, dpi=120)
        os.replace(stage / csv_path.name, csv_path)
        os.replace(stage / png_path.name, png_path)
    except OSError as exc:
        raise OutputError(f"cannot write the sweep into {str(out)!r}: {exc}") from None
    finally:
        for leftover in stage.iterdir():
            leftover.unlink()
        stage.rmdir()
    return [csv_path, png_path]
