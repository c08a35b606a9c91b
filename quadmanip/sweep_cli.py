"""``quadmanip sweep FILE.toml --out DIR``: fly a sweep and write its table and figure.

Writes ``DIR/<name>.csv`` (one row per flight, :class:`quadmanip.sweep.SweepTable`) and
``DIR/<name>.png`` (:func:`quadmanip.sweep.summary_figure`), both or neither (replacing the
previous ones of the same sweep, all or nothing: :func:`quadmanip._files.commit_files`).
Everything the sweep needs (the spec, every flight, the figure's columns, the output names,
the memory of a chunk) is checked before the first flight flies.

Nothing is lost: every flight's row is appended to ``DIR/<name>.partial.csv`` as soon as it
has flown (the table so far, marked incomplete by its name). A sweep that is interrupted
(Ctrl-C, SIGTERM, SIGKILL) or fails late keeps that file; ``--resume`` then flies only the
flights it lacks and writes the same table as an uninterrupted sweep. The partial file is
removed when the whole table is written.

Flights run in this process by default, on ``--workers N`` processes (which die with this
one, whatever ends it), or on a Dask cluster (``--scheduler ADDRESS``, needs the ``cluster``
extra).
"""

from __future__ import annotations

import argparse
import contextlib
import csv
import hashlib
import io
import os
import re
from pathlib import Path
from typing import Any

from .errors import OutputError, QuadmanipError

__all__ = ["add_parser", "PartialTable"]

_SCHEDULER = re.compile(r"(tcp|tls|inproc|ucx|ws|wss)://[A-Za-z0-9_.\-\[\]:]+(:\d{1,5})?")
SCHEDULER_TIMEOUT_S = 20.0
"""How long [s] ``--scheduler`` waits for the scheduler to answer (within
``BOUNDS["scheduler_timeout_s"]``)."""


class SweepUsageError(QuadmanipError):
    """A bad command-line argument of ``quadmanip sweep`` (exit code 2)."""


def add_parser(sub) -> None:
    """Register ``sweep`` on the sub-parsers ``sub`` of the ``quadmanip`` command."""
    from ._cli_base import output_folder

    p = sub.add_parser(
        "sweep",
        help="fly a grid or random draws of scenarios; write a CSV table and a figure",
        description=(
            "Fly every flight of the sweep FILE.toml (schema: quadmanip.sweep) and write "
            "DIR/<name>.csv (one row per flight) and DIR/<name>.png. Every finished flight is "
            "kept in DIR/<name>.partial.csv until the whole table is written; --resume flies "
            "only the flights it lacks."
        ),
    )
    p.add_argument("spec", metavar="FILE.toml", type=Path, help="sweep specification")
    p.add_argument("--out", required=True, type=output_folder, metavar="DIR",
                   help="output folder")  # fmt: skip
    p.add_argument(
        "--workers", type=int, default=1, metavar="N", help="processes (default 1: in-process)"
    )
    p.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        help="a dask.distributed scheduler (e.g. tcp://host:8786) instead of local processes",
    )
    p.add_argument("--chunk-size", type=int, metavar="N",
                   help="flights flown together by a batched sweep")  # fmt: skip
    p.add_argument(
        "--resume",
        action="store_true",
        help="keep the flights of DIR/<name>.partial.csv (an interrupted run of the same "
        "sweep) and fly only the others",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(run=_run)


def _check_scheduler(address: str) -> str:
    if not _SCHEDULER.fullmatch(address):
        raise SweepUsageError(
            f"--scheduler {address[:80]!r} is not a scheduler address: expected "
            "PROTOCOL://HOST:PORT, e.g. tcp://127.0.0.1:8786"
        )
    return address


class PartialTable:
    """``<name>.partial.csv`` in the output folder: the rows of the finished flights, appended
    as they come, and proved in the folder's manifest after every row (SHA-256 of what was
    written, with the sweep's fingerprint, so that ``--resume`` takes only rows of the same
    sweep). Its header is the first row's columns; a row with other columns rewrites it."""

    def __init__(self, out: Path, name: str, key: str, fingerprint: str) -> None:
        self.out, self.name, self.key, self.fingerprint = out, name, key, fingerprint
        self.path = out / name
        self.columns: list[str] = []
        self.rows: list[dict[str, Any]] = []
        self._digest = hashlib.sha256()
        self._size = 0

    @classmethod
    def resumed(cls, out: Path, name: str, key: str, fingerprint: str) -> PartialTable:
        """The partial table of an earlier run of the same sweep (its proved rows), or an
        empty one; refuses one that belongs to another sweep."""
        from ._files import owned_files
        from .sweep.table import _parse_cell

        table = cls(out, name, key, fingerprint)
        record = owned_files(out, key).get(name)
        if record is None:
            return table
        if record.get("spec") != fingerprint:
            raise SweepUsageError(
                f"--resume: {str(table.path)!r} holds flights of another version of this "
                "sweep (its flights, scenario or gains changed); leave --resume out to fly "
                "them all again"
            )
        with open(table.path, "rb") as fh:
            data = fh.read(record["size"])
        lines = list(csv.reader(io.StringIO(data.decode("utf-8"), newline="")))
        if lines:
            header = lines[0]
            for line in lines[1:]:
                if len(line) == len(header):
                    table.rows.append({c: _parse_cell(c, v) for c, v in zip(header, line,
                                                                             strict=True)})
        table._rewrite()
        return table

    def start(self) -> None:
        """Start the file afresh (an empty table, proved in the manifest)."""
        self._rewrite()

    def add(self, row: dict[str, Any]) -> None:
        """Append one flight's row and prove it in the manifest."""
        self.rows.append(row)
        if list(row) != self.columns:
            self._rewrite()
            return
        text = self._line([row.get(c) for c in self.columns])
        with open(self.path, "ab") as fh:
            fh.write(text)
            fh.flush()
            os.fsync(fh.fileno())
        self._digest.update(text)
        self._size += len(text)
        self._prove()

    def _line(self, cells) -> bytes:
        from .sweep.table import _csv_cell

        buf = io.StringIO()
        csv.writer(buf, lineterminator="\n").writerow([_csv_cell(c) for c in cells])
        return buf.getvalue().encode("utf-8")

    def _rewrite(self) -> None:
        from ._files import atomic_write

        columns: list[str] = []
        for row in self.rows:
            columns += [c for c in row if c not in columns]
        self.columns = columns
        text = b""
        if columns:
            head = io.StringIO()
            csv.writer(head, lineterminator="\n").writerow(columns)
            text = head.getvalue().encode("utf-8")
            text += b"".join(self._line([r.get(c) for c in columns]) for r in self.rows)
        with atomic_write(self.path, "wb") as fh:
            fh.write(text)
        self._digest = hashlib.sha256(text)
        self._size = len(text)
        self._prove()

    def _prove(self) -> None:
        from ._files import update_record

        record = {"sha256": self._digest.hexdigest(), "size": self._size, "prefix": True,
                  "spec": self.fingerprint}  # fmt: skip
        update_record(self.out, self.key, self.name, record)

    def discard(self) -> None:
        """Remove the file and its record (a sweep stopped before its first flight)."""
        from ._files import update_record

        update_record(self.out, self.key, self.name, None)
        with contextlib.suppress(FileNotFoundError):
            os.unlink(self.path)

    def by_flight(self) -> dict[int, dict[str, Any]]:
        """The rows by flight index (the last one of a flight flown twice)."""
        return {int(r["flight"]): r for r in self.rows}


def _run(args: argparse.Namespace) -> int:
    from . import _cli_base
    from ._files import check_replaceable, remove_stale_staging
    from ._lifeline import check_workers
    from .outputs import check_output_dir
    from .sweep import check_chunk_memory, check_chunk_size, load_sweep, spec_fingerprint

    check_workers(args.workers, "--workers")
    if args.chunk_size is not None:
        check_chunk_size(args.chunk_size, "--chunk-size")
    if args.scheduler is not None:
        if args.workers != 1:
            raise SweepUsageError("give --workers or --scheduler, not both")
        _check_scheduler(args.scheduler)
    spec = load_sweep(args.spec)  # fails before anything flies or is written
    progress = not args.no_progress
    flights = spec.flights(progress=progress)  # every flight checked before any flies
    check_chunk_memory(flights, args.chunk_size or spec.chunk_size, spec.batched)
    out = check_output_dir(args.out)
    note = uncertified_note(flights, spec.certified_load_range_kg)
    if note:
        print(note, flush=True)
    key = f"sweep:{spec.name}"
    csv_name, png_name, partial_name = (f"{spec.name}.{e}" for e in ("csv", "png", "partial.csv"))
    remove_stale_staging(out)  # a killed command's half swap is undone before the checks
    check_replaceable(out, key, [csv_name, png_name, partial_name])
    fingerprint = spec_fingerprint(spec, flights)
    created = not out.exists()
    out.mkdir(parents=True, exist_ok=True)
    if args.resume:
        partial = PartialTable.resumed(out, partial_name, key, fingerprint)
        print(f"resuming: {len(partial.rows)} of {len(flights)} flights already flown",
              flush=True)  # fmt: skip
    else:
        partial = PartialTable(out, partial_name, key, fingerprint)
        partial.start()
    done = partial.by_flight()
    state = _cli_base._STATE
    try:
        table = _fly(spec, flights, args, progress, done, partial)
        files = _write(table, out, spec.name, key, partial_name)
    except BaseException:
        kept = len(partial.rows)
        state.kept = (
            f"{kept} of {len(flights)} flights kept in {str(partial.path)!r} "
            "(rerun with --resume to fly the others)"
        )
        if kept == 0:
            partial.discard()
            _remove_if_only_manifest(out, created)
            state.kept = "nothing written"
        raise
    survived = int(table.column("survived").sum())
    stopped = sum(1 for r in table.rows if r["divergence_cause"])
    print(f"{len(table)} flights, {survived} survived, {stopped} stopped; wrote "
          f"{', '.join(str(f) for f in files)}")  # fmt: skip
    return 0


CERTIFY_AT_MOST = 20
"""Distinct gain sets a sweep certifies before it flies (0.3 s each)."""


def uncertified_note(flights, load_range_kg) -> str:
    """A line saying how many flights fly gains the certifier (Theorem 3.2, the position
    chains, the thrust range; ``quadmanip check-gains``) rejects, with an example; empty
    when every checked set is certified. At most :data:`CERTIFY_AT_MOST` distinct sets are
    checked (the line says so when there are more)."""
    import json

    from .control.certifier import DEFAULT_LOAD_RANGE_KG, certify_gains
    from .gains_file import gains_tables
    from .model import QuadManipModel

    sets: dict[str, list] = {}
    for f in flights:
        sets.setdefault(json.dumps(gains_tables(f.config), sort_keys=True), []).append(f)
    model = QuadManipModel.from_params()
    load_range = tuple(load_range_kg or DEFAULT_LOAD_RANGE_KG)
    rejected, example = 0, ""
    for members in list(sets.values())[:CERTIFY_AT_MOST]:
        config = members[0].config
        cert = certify_gains(model, config.attitude, config.position,
                             load_mass_range_kg=load_range)  # fmt: skip
        if not cert.passed:
            rejected += len(members)
            if not example:
                row = cert.failures[0]
                example = f"flight {members[0].index}: [{row.axis}] {row.condition}"
    if not rejected:
        return ""
    checked = "" if len(sets) <= CERTIFY_AT_MOST else (
        f" (the first {CERTIFY_AT_MOST} of {len(sets)} gain sets checked)")  # fmt: skip
    return (
        f"note: {rejected} of {len(flights)} flights fly gains the certifier rejects for loads "
        f"{load_range[0]:g}-{load_range[1]:g} kg{checked}, e.g. {example} "
        "(see quadmanip check-gains)"
    )


def _remove_if_only_manifest(out: Path, created: bool) -> None:
    """Remove the folder this command created when it holds nothing but an empty manifest."""
    from ._files import MANIFEST, read_manifest

    with contextlib.suppress(OSError, QuadmanipError):
        if read_manifest(out):
            return
        if [p.name for p in out.iterdir()] == [MANIFEST]:
            os.unlink(out / MANIFEST)
        if created:
            out.rmdir()


def _fly(spec, flights, args, progress: bool, done, partial: PartialTable):
    from ._lifeline import worker_pool
    from .sweep import sweep

    options = {"chunk_size": args.chunk_size, "progress": progress, "on_row": partial.add,
               "done": done, "flights": flights}  # fmt: skip
    if args.scheduler is not None:
        try:
            from distributed import Client
        except ImportError:
            raise SweepUsageError(
                "--scheduler needs dask.distributed: pip install 'quadmanip[cluster]'"
            ) from None
        try:
            client = Client(args.scheduler, timeout=f"{SCHEDULER_TIMEOUT_S}s")
        except (OSError, TimeoutError, ValueError) as exc:
            raise SweepUsageError(
                f"--scheduler {args.scheduler!r}: no scheduler answered within "
                f"{SCHEDULER_TIMEOUT_S:g} s ({type(exc).__name__}: {str(exc)[:120]})"
            ) from None
        with client:
            return sweep(spec, executor=client.get_executor(), **options)
    if args.workers > 1:
        with worker_pool(args.workers) as pool:
            return sweep(spec, executor=pool, **options)
    return sweep(spec, **options)


def _write(table, out: Path, name: str, key: str, partial_name: str) -> list[Path]:
    """Write the CSV and the PNG into a staging folder, then swap them in (all or nothing;
    the partial table goes with the previous set)."""
    from ._files import commit_files, discard_staging, new_staging
    from .sweep import summary_figure

    csv_name, png_name = f"{name}.csv", f"{name}.png"
    try:
        stage = new_staging(out)
    except OSError as exc:
        raise OutputError(f"cannot write into {str(out)!r}: {exc.strerror or exc}") from None
    try:
        table.to_csv(stage / csv_name)
        summary_figure(table).savefig(stage / png_name, dpi=120)
        commit_files(out, stage, key, [csv_name, png_name])
    except OSError as exc:
        if isinstance(exc, OutputError):
            raise
        raise OutputError(f"cannot write the sweep into {str(out)!r}: {exc}") from None
    finally:
        discard_staging(stage)
    return [out / csv_name, out / png_name]
