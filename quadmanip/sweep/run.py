"""Running a sweep: :func:`sweep` flies every flight of a spec and returns its table.

The flights run in this process or on any ``concurrent.futures.Executor`` (a
``ProcessPoolExecutor``, or a ``dask.distributed`` cluster through
``client.get_executor()``), in tasks of :func:`~quadmanip.sweep.flying.fly_chunk`; the rows
of flights already flown (``done``) are kept, so that an interrupted sweep resumes.
:func:`check_chunk_memory` refuses, before any flight flies, a chunk whose recordings would
not fit in memory; :func:`spec_fingerprint` identifies what decides a sweep's table.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import Executor, as_completed
from pathlib import Path
from typing import Any

from .._lifeline import raise_if_stop_requested
from ..gains_file import gains_tables
from .errors import SweepError
from .flying import fly_chunk
from .loading import load_sweep
from .paths import _plain, _plain_tree
from .spec import Flight, SweepSpec, _progress, _series_layout, check_chunk_size
from .table import SweepTable

__all__ = ["sweep", "spec_fingerprint", "check_chunk_memory"]


def spec_fingerprint(spec: SweepSpec, flights: Sequence[Flight]) -> str:
    """SHA-256 of what decides a sweep's table: every flight's values, scenario and gains,
    the metrics and their settings (``--resume`` refuses rows of another sweep)."""
    import hashlib
    import json

    described = {
        "metrics": list(spec.metric_names()),
        "settings": [
            spec.metrics_after_s, spec.settle_tilt_deg, repr(spec.settle_position_error_m)
        ],
        "batched": spec.batched,
        "flights": [
            [f.index, _plain_tree(f.values), _plain_tree(f.scenario.to_dict()),
             gains_tables(f.config), _plain(f.config.certified_load_range_kg)]
            for f in flights
        ],
    }  # fmt: skip
    text = json.dumps(described, sort_keys=True, default=repr)
    return hashlib.sha256(text.encode()).hexdigest()


def check_chunk_memory(flights: Sequence[Flight], size: int, batched: bool) -> None:
    """Refuse, before any flight flies, a chunk whose recordings would not fit in memory
    (``RECORDING_LIMIT_BYTES`` for the flights held at once: one, or a batched chunk)."""
    from ..results import RECORDING_LIMIT_BYTES, estimate_recording_bytes

    layout = _series_layout()
    held = size if batched else 1
    worst = max((estimate_recording_bytes(f.scenario, layout.nq, layout.nv) for f in flights),
                default=0)  # fmt: skip
    need = worst * held
    if need > RECORDING_LIMIT_BYTES:
        raise SweepError(
            f"a chunk of {held} flight(s) needs about {need / 1e9:.3g} GB of memory for its "
            f"recordings, above the limit of {RECORDING_LIMIT_BYTES / 1e9:.3g} GB; raise "
            "record_every in [scenario], shorten duration_s"
            + (" or lower chunk_size" if batched else "")
        )


def sweep(
    spec: SweepSpec | str | Path | None = None,
    *,
    executor: Executor | None = None,
    chunk_size: int | None = None,
    progress: bool = False,
    on_chunk: Callable[[int, int], None] | None = None,
    on_row: Callable[[dict[str, Any]], None] | None = None,
    done: Mapping[int, Mapping[str, Any]] | None = None,
    flights: Sequence[Flight] | None = None,
    **fields: Any,
) -> SweepTable:
    """Fly every flight of a sweep and return its table (one row per flight, flight order).

    Args:
        spec: A :class:`SweepSpec`, or the path of a sweep TOML file; ``None``: build one
            from ``fields`` (the fields of :class:`SweepSpec`, e.g. ``grid=...``).
        executor: Where the flights run: ``None`` in this process, else any
            ``concurrent.futures.Executor`` (``ProcessPoolExecutor(2)``, or
            ``dask.distributed.Client(...).get_executor()`` for a cluster).
        chunk_size: Flights flown together as one batch when the spec is ``batched``
            (default: the spec's); otherwise each flight is its own task, so that the
            progress and ``on_row`` follow every flight.
        progress: Show a progress bar that advances with every finished flight (library
            calls are quiet by default).
        on_chunk: Called as ``on_chunk(flights_done, flights_total)`` after each task.
        on_row: Called with each flight's row as soon as it has flown (e.g. to write it).
        done: Rows of flights already flown, by flight index (a resumed sweep): those
            flights are not flown again and their rows are used as given.
        flights: The spec's flights when they are already built (``spec.flights()``).

    Raises :class:`SweepError` for a bad specification, a bad flight or an executor that
    cannot take work (before any flies); an error inside a flight, or Ctrl-C, propagates
    (the remaining tasks are cancelled) carrying the finished flights as
    ``exc.partial_table`` (a :class:`SweepTable`; they were also handed to ``on_row``), so
    that ``sweep(..., done=exc.partial_table.by_flight())`` resumes.
    """
    if spec is None:
        spec = SweepSpec(**fields)
    elif fields:
        raise SweepError(f"give a spec or its fields, not both; got fields {sorted(fields)}")
    elif not isinstance(spec, SweepSpec):
        if not isinstance(spec, (str, Path)):
            raise SweepError(
                f"spec must be a SweepSpec or the path of a sweep TOML file; got {spec!r}"
            )
        spec = load_sweep(spec)
    size = check_chunk_size(spec.chunk_size if chunk_size is None else chunk_size)
    if executor is not None and not callable(getattr(executor, "submit", None)):
        raise SweepError(f"executor must be a concurrent.futures.Executor; got {executor!r}")
    for name, callback in (("on_chunk", on_chunk), ("on_row", on_row)):
        if callback is not None and not callable(callback):
            raise SweepError(f"{name} must be callable or None; got {callback!r}")
    prepared = spec.flights(progress=progress) if flights is None else list(flights)
    check_chunk_memory(prepared, size, spec.batched)
    done = {} if done is None else dict(done)
    for index in done:
        if not isinstance(index, int) or not 0 <= index < len(prepared):
            raise SweepError(f"done: flight {index!r} is not a flight of this sweep")
    tasks = [(f.index, f.values, f.scenario, f.config) for f in prepared if f.index not in done]
    names = spec.metric_names()
    settings = {
        "metrics_after_s": float(spec.metrics_after_s),
        "settle_tilt_deg": float(spec.settle_tilt_deg),
        "settle_position_error_m": float(spec.settle_position_error_m),
    }
    step = size if spec.batched else 1
    chunks = [tasks[i : i + step] for i in range(0, len(tasks), step)]
    rows: list[dict[str, Any]] = [dict(r) for r in done.values()]
    bar = _progress(len(prepared), spec.name, progress)
    bar.update(len(rows))

    def finished(new_rows: list[dict[str, Any]]) -> None:
        for row in new_rows:
            rows.append(row)
            if on_row is not None:
                on_row(row)
        bar.update(len(new_rows))
        if on_chunk is not None:
            on_chunk(len(rows), len(prepared))
        raise_if_stop_requested()  # a stop whose exception a finaliser swallowed

    try:
        if executor is None:
            for chunk in chunks:
                if spec.batched:
                    finished(fly_chunk(chunk, names, settings, True))
                else:
                    for flight in chunk:
                        finished(fly_chunk([flight], names, settings, False))
        else:
            futures: dict = {}
            try:
                for c in chunks:
                    futures[executor.submit(fly_chunk, c, names, settings, spec.batched)] = c
            except RuntimeError as exc:  # e.g. "cannot schedule new futures after shutdown"
                for future in futures:
                    future.cancel()
                raise SweepError(f"the executor {executor!r} cannot take work: {exc}") from None
            try:
                for future in as_completed(futures):
                    finished(future.result())
            finally:
                for future in futures:
                    future.cancel()
    except BaseException as exc:  # Ctrl-C, a failing flight: the finished rows stay reachable
        with contextlib.suppress(Exception):
            exc.partial_table = _table_of(rows, spec)
        raise
    finally:
        bar.close()
    return _table_of(rows, spec)


def _table_of(rows: list[dict[str, Any]], spec: SweepSpec | None) -> SweepTable:
    rows = sorted(rows, key=lambda r: r["flight"])
    columns: list[str] = []
    for row in rows:
        columns += [c for c in row if c not in columns]
    return SweepTable(tuple(columns), rows, spec)
