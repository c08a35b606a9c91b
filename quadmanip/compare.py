"""Fly controller variants through scenarios side by side: a table and overlay figures.

:func:`compare` runs every (scenario, variant) pair (:data:`quadmanip.controllers.VARIANTS`),
in worker processes when asked, and :func:`write_comparison` writes ``compare.md``,
``compare.csv`` (one row per variant and scenario, the columns of :data:`COLUMNS`) and one
overlay figure per scenario (``overlay_<scenario>.png``: position error and tilt of every
variant against time), all or nothing, replacing the previous comparison in that folder
(:func:`quadmanip._files.commit_files`). ``quadmanip compare SCENARIO... --out DIR
[--variants a,b]`` is the command line: every pair is checked before the first flies, the
progress bar advances per flight, workers die with the command whatever ends it, and each
finished flight's row is kept in ``DIR/compare.partial.csv`` until the comparison is written
(a stopped comparison keeps it).

Survival is the project's one rule (:func:`quadmanip.survival.survival`): the columns
``survived``, ``survival_failed`` (the first criterion that failed) and ``survival_detail``
(its measured value and bound) are its verdict, and the overlay's labels name the criterion.

Windows: "after the event" starts at the scenario's first dated departure from the paper's
timeline (a rotor fault, a load change, a push the paper does not have), or at 15 s when it
has none (the paper scenario, noise); peak tilt and yaw are over the whole run. The estimate's
error and settling are measured from the estimator's estimate BEFORE its clip to the certified
load range where it has one (:meth:`quadmanip.results.SimulationResult.load_estimate_measured_kg`;
the online estimator's m̂T − m0, the window's mean minus m0), else from the estimate the
controller uses: an estimate held on its clip is reported with its true error, not as right.
The estimate settles when it stays within 5 % of the largest true load of the run from then
on, counted from the last true load change (or from 0 s).

Its length: one command, from its variants to its table and overlay figure, whose rows and
figure read the same runs.
"""

from __future__ import annotations

import argparse
import contextlib
import csv
import io
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ._files import atomic_write
from ._lifeline import raise_if_stop_requested
from .errors import ParameterError, QuadmanipError
from .scenario import TIME_TOLERANCE_S, Scenario, load_scenario
from .survival import SURVIVAL_COLUMNS, SurvivalThresholds, survival, survival_row

__all__ = [
    "COLUMNS",
    "SETTLE_S",
    "ComparisonRun",
    "event_time_s",
    "run_variant",
    "compare",
    "write_comparison",
    "overlay_figure",
    "load_schedule",
    "markdown_table",
    "add_compare_command",
]

SETTLE_S = 15.0
"""Start [s] of the "after the event" window of a scenario without a dated event."""

COLUMNS = (
    "scenario",
    "variant",
    *SURVIVAL_COLUMNS,
    "event_s",
    "rms_position_error_m",
    "peak_position_error_m",
    "peak_horizontal_error_after_15s_m",
    "peak_tilt_deg",
    "peak_tilt_after_15s_deg",
    "peak_abs_yaw_deg",
    "peak_torque_roll_Nm",
    "peak_torque_pitch_Nm",
    "peak_torque_yaw_Nm",
    "saturation_time_s",
    "load_estimate_error_kg",
    "estimate_settling_time_s",
    "diagnostic",
)
"""Columns of the table: the survival verdict (:data:`quadmanip.survival.SURVIVAL_COLUMNS`),
the start of the "after the event" window [s], position errors [m] after the event (RMS,
peak), the paper's target windows (after 15 s), tilt and |yaw − ψd| [deg], applied torques
[N·m], time with a saturated rotor [s], final estimate − final true load [kg] and settling
time of the estimate [s] (both from the estimate before its clip where there is one), and the
divergence diagnostic of a run that was stopped (empty otherwise)."""

_FIGURE_EVERY = 10  # overlay curves keep one sample in 10


@dataclass(frozen=True)
class ComparisonRun:
    """One (scenario, variant) run: its table row and the curves of the overlay figure.

    Attributes:
        row: Values by :data:`COLUMNS` name.
        t_s: Sample times [s] of the curves.
        position_error_m: |position − reference| [m].
        tilt_deg: Tilt of z_b from world z [deg].
        load_estimate_kg: The controller's load estimate [kg].
        load_true_kg: The true load [kg].
        schedule_t_s: Times [s] of the scenario's true load schedule over its whole horizon
            (0, each load change, the scenario's end), whether the run got there or not.
        schedule_load_kg: The true load [kg] from each of those times on.
    """

    row: dict[str, Any]
    t_s: np.ndarray
    position_error_m: np.ndarray
    tilt_deg: np.ndarray
    load_estimate_kg: np.ndarray
    load_true_kg: np.ndarray
    schedule_t_s: np.ndarray | None = None
    schedule_load_kg: np.ndarray | None = None


def load_schedule(scenario: Scenario) -> tuple[np.ndarray, np.ndarray]:
    """The true load of ``scenario`` over its horizon, as steps: times [s] (0, each load
    change, ``duration_s``) and the load [kg] from each time on."""
    times = sorted({0.0, *(c.time_s for c in scenario.load_mass_changes
                           if c.time_s < scenario.duration_s)})  # fmt: skip
    masses = [scenario.load_mass_at(t) for t in times]
    return np.array([*times, scenario.duration_s]), np.array([*masses, masses[-1]])


def event_time_s(scenario: Scenario, paper: Scenario | None = None) -> float:
    """First time [s] at which ``scenario`` departs from the paper's timeline (a rotor fault,
    a load change, a push the paper does not have), else :data:`SETTLE_S`."""
    paper = paper or load_scenario("paper")
    times = [f.time_s for f in scenario.rotor_faults]
    times += [c.time_s for c in scenario.load_mass_changes]
    times += [d.start_s for d in scenario.disturbances if d not in paper.disturbances]
    return min(times) if times else SETTLE_S


def _settling_time_s(t: np.ndarray, estimate: np.ndarray, true: np.ndarray) -> float | None:
    """Time [s] from the last true load change (or 0) until the estimate stays within 5 % of
    the largest true load; ``None`` if it never settles (or there is no load)."""
    scale = float(np.max(true)) if true.size else 0.0
    if scale <= 0.0:
        return None
    changes = np.flatnonzero(np.diff(true) != 0.0)
    start = float(t[changes[-1] + 1]) if changes.size else 0.0
    bad = np.flatnonzero(~(np.abs(estimate - true) <= 0.05 * scale) & (t >= start))
    if bad.size == 0:
        return 0.0
    if bad[-1] == t.size - 1:
        return None
    return float(t[bad[-1] + 1]) - start


def run_variant(scenario: str | Scenario, variant: str,
                thresholds: SurvivalThresholds | None = None) -> ComparisonRun:  # fmt: skip
    """Simulate ``scenario`` (a built-in name, a TOML path or a :class:`Scenario`) with the
    controller variant ``variant`` and summarise it; ``thresholds``: the survival rule's
    bounds (default: :class:`~quadmanip.survival.SurvivalThresholds`'s)."""
    from .simulation import simulate

    sc = scenario if isinstance(scenario, Scenario) else load_scenario(scenario)
    sc = sc.replace(controller=variant)
    result = simulate(sc)
    t = result.t_s
    t_event = event_time_s(sc)
    after = t >= t_event - TIME_TOLERANCE_S
    after15 = t >= SETTLE_S - TIME_TOLERANCE_S
    err = np.linalg.norm(result.position_error_m(), axis=1)
    horiz = np.linalg.norm(result.position_error_m()[:, :2], axis=1)
    tilt = result.tilt_deg()
    torque = np.abs(result.torque_applied_Nm)
    est = np.asarray(result.load_mass_estimate_kg, dtype=float)
    measured = result.load_estimate_measured_kg()  # before the clip where there is one
    true = np.asarray(result.load_mass_true_kg, dtype=float)
    dt_record = sc.dt_s * sc.record_every
    diag = result.diagnostic

    def peak(x: np.ndarray) -> float | None:
        return float(np.max(x)) if x.size else None

    row = {
        "scenario": sc.name,
        "variant": variant,
        **survival_row(survival(result, thresholds)),
        "event_s": t_event,
        "rms_position_error_m": float(np.sqrt(np.mean(err[after] ** 2))) if after.any() else None,
        "peak_position_error_m": peak(err[after]),
        "peak_horizontal_error_after_15s_m": peak(horiz[after15]),
        "peak_tilt_deg": peak(tilt),
        "peak_tilt_after_15s_deg": peak(tilt[after15]),
        "peak_abs_yaw_deg": peak(np.abs(result.yaw_error_deg())),
        "peak_torque_roll_Nm": peak(torque[:, 0]),
        "peak_torque_pitch_Nm": peak(torque[:, 1]),
        "peak_torque_yaw_Nm": peak(torque[:, 2]),
        "saturation_time_s": float(np.count_nonzero(np.any(result.rotor_saturated, axis=1)))
        * dt_record,
        "load_estimate_error_kg": float(measured[-1] - true[-1]) if measured.size else None,
        "estimate_settling_time_s": _settling_time_s(t, measured, true),
        "diagnostic": "" if diag is None else f"{diag.cause}",
    }
    k = slice(None, None, _FIGURE_EVERY)
    return ComparisonRun(row, t[k].copy(), err[k].copy(), tilt[k].copy(), est[k].copy(), true[k],
                         *load_schedule(sc))  # fmt: skip


def _run_pair(pair: tuple[str | Scenario, str]) -> ComparisonRun:
    return run_variant(*pair)


def _check_variants(variants: Sequence[str]) -> tuple[str, ...]:
    from .controllers import VARIANT_NAMES

    if isinstance(variants, (str, bytes)) or not hasattr(variants, "__iter__"):
        raise ParameterError(
            f"variants must be a list of variant names (e.g. ['paper', 'geometric']); got "
            f"{variants!r}"
        )
    names = tuple(variants)
    if not names:
        raise ParameterError(f"no variant given; accepted: {', '.join(VARIANT_NAMES)}")
    for name in names:
        if name not in VARIANT_NAMES:
            raise ParameterError(
                f"unknown controller variant {name!r}; accepted: {', '.join(VARIANT_NAMES)}"
            )
    return names


def check_pairs(pairs: Sequence[tuple[Scenario, str]]) -> None:
    """Build (without flying) the closed loop of every (scenario, variant) pair, so that an
    uncertified load, an arm target outside the joint limits or a bad variant is refused
    before the first pair flies."""
    from .simulation import build_closed_loop

    for scenario, variant in pairs:
        try:
            build_closed_loop(scenario.replace(controller=variant))
        except QuadmanipError as exc:
            raise ParameterError(f"scenario {scenario.name!r} with variant {variant!r}: {exc}"
                                 ) from None  # fmt: skip


def _load_all(scenarios: Sequence[str | Scenario]) -> list[Scenario]:
    from ._files import check_plain_name

    if isinstance(scenarios, (str, Scenario)) or not isinstance(scenarios, Sequence):
        raise ParameterError(
            f"scenarios must be a list of built-in names, TOML paths or Scenarios; got "
            f"{scenarios!r}"
        )
    loaded = [s if isinstance(s, Scenario) else load_scenario(s) for s in scenarios]
    if not loaded:
        raise ParameterError("no scenario given; name a built-in scenario or a TOML file")
    seen: dict[str, int] = {}
    for i, sc in enumerate(loaded):
        if sc.name in seen:
            raise ParameterError(
                f"scenarios {seen[sc.name] + 1} and {i + 1} are both named {sc.name!r}: their "
                "rows and overlay would merge; give each scenario its own name"
            )
        seen[sc.name] = i
        try:
            check_plain_name(f"overlay_{sc.name}.png", "overlay file")
        except QuadmanipError as exc:
            raise ParameterError(f"scenario name {sc.name!r} cannot name a file: {exc}") from None
    return loaded


def compare(
    scenarios: Sequence[str | Scenario],
    variants: Sequence[str] | None = None,
    workers: int = 1,
    *,
    progress: bool = False,
    on_run: Callable[[int, ComparisonRun], None] | None = None,
    done: dict[int, ComparisonRun] | None = None,
) -> list[ComparisonRun]:
    """Run every scenario with every variant (default: all of
    :data:`~quadmanip.controllers.VARIANTS`); ``workers`` > 1 runs them in that many
    processes (which die with this one). Every pair is checked (scenario loaded, closed loop
    built) before any flies; scenarios must have distinct names. ``progress``: a bar that
    advances with every finished flight; ``on_run(index, run)`` is called with each run as
    soon as it has flown (``index``: its place in the result); ``done``: runs already flown,
    by index (a resumed comparison), not flown again. An error or Ctrl-C propagates carrying
    the finished runs as ``exc.partial_runs`` (by index: pass it back as ``done``). Rows are
    ordered by scenario, then variant."""
    from ._lifeline import check_workers, worker_pool
    from .controllers import VARIANT_NAMES

    names = _check_variants(VARIANT_NAMES if variants is None else variants)
    check_workers(workers)
    if on_run is not None and not callable(on_run):
        raise ParameterError(f"on_run must be callable or None; got {on_run!r}")
    loaded = _load_all(scenarios)
    pairs = [(s, v) for s in loaded for v in names]
    check_pairs(pairs)
    from .simulation import tqdm_class

    # every finished flight is shown (mininterval 0: a flight takes longer than a redraw)
    bar = tqdm_class()(total=len(pairs), desc="compare", unit="flight", disable=not progress,
                       leave=False, mininterval=0.0)  # fmt: skip
    runs: dict[int, ComparisonRun] = dict(done or {})
    bar.update(len(runs))
    todo = [(i, p) for i, p in enumerate(pairs) if i not in runs]

    def finished(i: int, run: ComparisonRun) -> None:
        runs[i] = run
        bar.update(1)
        bar.set_postfix_str(f"{run.row['scenario']} / {run.row['variant']}")
        if on_run is not None:
            on_run(i, run)
        raise_if_stop_requested()  # a stop whose exception a finaliser swallowed

    try:
        if workers == 1:
            for i, p in todo:
                finished(i, _run_pair(p))
        else:
            from concurrent.futures import as_completed

            with worker_pool(workers) as pool:
                futures = {pool.submit(_run_pair, p): i for i, p in todo}
                for future in as_completed(futures):
                    finished(futures[future], future.result())
    except BaseException as exc:  # Ctrl-C, a failing run: the finished runs stay reachable
        with contextlib.suppress(Exception):
            exc.partial_runs = dict(runs)
        raise
    finally:
        bar.close()
    return [runs[i] for i in range(len(pairs))]


def _cell(value: Any, markdown: bool) -> str:
    if value is None:
        return "—" if markdown else ""
    if isinstance(value, bool):
        return ("yes" if value else "**no**") if markdown else str(value).lower()
    if isinstance(value, float):
        if not math.isfinite(value):
            return "—" if markdown else ""
        return f"{value:.4g}"
    return str(value).replace("|", "\\|") if markdown else str(value)


def markdown_table(runs: Sequence[ComparisonRun], columns: Sequence[str] = COLUMNS) -> str:
    """The rows as a Markdown table."""
    lines = ["| " + " | ".join(columns) + " |", "|" + "---|" * len(columns)]
    for run in runs:
        lines.append("| " + " | ".join(_cell(run.row[c], True) for c in columns) + " |")
    return "\n".join(lines) + "\n"


def _csv_text(runs: Sequence[ComparisonRun]) -> str:
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(COLUMNS)
    for run in runs:
        writer.writerow([_cell(run.row[c], False) for c in COLUMNS])
    return buf.getvalue()


def overlay_figure(scenario: str, runs: Sequence[ComparisonRun]):
    """The overlay figure of ``overlay_<scenario>.png``: position error, tilt and load
    estimate of each variant's run over time, and the scenario's true load over its whole
    horizon (:attr:`ComparisonRun.schedule_t_s`)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(9, 7), layout="constrained")
    FigureCanvasAgg(fig)
    ax_err, ax_tilt, ax_est = fig.subplots(3, 1, sharex=True)
    for run in runs:
        failed = run.row.get("survival_failed", "")  # a kept row of an older comparison
        label = run.row["variant"] + ("" if run.row["survived"] else f" (not survived: {failed})")
        ax_err.plot(run.t_s, run.position_error_m, lw=1, label=label)
        ax_tilt.plot(run.t_s, run.tilt_deg, lw=1)
        ax_est.plot(run.t_s, run.load_estimate_kg, lw=1)
    if runs:
        # The true load is the scenario's, over its whole horizon (a variant that stopped
        # early does not end it); a run kept by an older comparison has its samples only.
        with_schedule = [r for r in runs if r.schedule_t_s is not None]
        if with_schedule:
            first = with_schedule[0]
            line = ax_est.plot(first.schedule_t_s, first.schedule_load_kg, "k--", lw=1,
                               drawstyle="steps-post", label="true load")[0]  # fmt: skip
        else:
            longest = max(runs, key=lambda r: float(r.t_s[-1]) if r.t_s.size else -math.inf)
            line = ax_est.plot(longest.t_s, longest.load_true_kg, "k--", lw=1,
                               label="true load")[0]  # fmt: skip
        line.set_gid("true_load")
        ax_est.legend(loc="best", fontsize=7)
    positive = any(np.any(np.asarray(r.position_error_m) > 0) for r in runs)
    if positive:  # no positive error at all (e.g. runs stopped at their first sample): linear
        ax_err.set_yscale("log")
    ax_err.set_ylabel("position error [m]")
    ax_tilt.set_ylabel("tilt [deg]")
    ax_est.set_ylabel("load estimate [kg]")
    ax_est.set_xlabel("t [s]")
    ax_err.set_title(f"{scenario}: the variants overlaid")
    ax_err.legend(loc="best", fontsize=7, ncol=2)
    return fig


def _overlay_png(scenario: str, runs: Sequence[ComparisonRun]) -> bytes:
    buf = io.BytesIO()
    overlay_figure(scenario, runs).savefig(buf, format="png", dpi=100)
    return buf.getvalue()


COMPARE_SET = "compare"
"""Key of a comparison's files in the folder's manifest."""


def comparison_names(scenario_names: Sequence[str]) -> list[str]:
    """The files a comparison of these scenarios writes."""
    return ["compare.md", "compare.csv", *(f"overlay_{n}.png" for n in scenario_names)]


def write_comparison(runs: Sequence[ComparisonRun], out_dir: str | Path) -> dict[str, Path]:
    """Write ``compare.md``, ``compare.csv`` and ``overlay_<scenario>.png`` into ``out_dir``
    (created), all or nothing: they replace the previous comparison there (its files the
    folder's manifest proves; your own files stay, and one that a name would overwrite is
    refused). Returns the paths by file name."""
    from ._files import (
        check_replaceable,
        commit_files,
        discard_staging,
        new_staging,
        remove_stale_staging,
    )
    from .outputs import check_output_dir

    if isinstance(runs, (str, bytes)) or not isinstance(runs, Sequence) or not runs or not all(
        isinstance(r, ComparisonRun) for r in runs
    ):
        raise ParameterError(
            f"runs must be a non-empty list of ComparisonRun (from compare()); got {runs!r}"[:200]
        )
    out = check_output_dir(out_dir)
    scenarios = list(dict.fromkeys(r.row["scenario"] for r in runs))
    names = comparison_names(scenarios)
    remove_stale_staging(out)
    if out.exists():
        check_replaceable(out, COMPARE_SET, names)
    contents: dict[str, bytes] = {
        "compare.md": markdown_table(runs).encode(),
        "compare.csv": _csv_text(runs).encode(),
    }
    for name in scenarios:
        own = [r for r in runs if r.row["scenario"] == name]
        contents[f"overlay_{name}.png"] = _overlay_png(name, own)
    out.mkdir(parents=True, exist_ok=True)
    stage = new_staging(out)
    try:
        for name, data in contents.items():
            with atomic_write(stage / name, "wb") as fh:
                fh.write(data)
        commit_files(out, stage, COMPARE_SET, names)
    finally:
        discard_staging(stage)
    return {name: out / name for name in names}


# ------------------------------------------------------------------------- command line
def _output_folder(text: str) -> Path:
    from ._cli_base import output_folder

    return output_folder(text)


def add_compare_command(sub) -> None:
    """Register ``quadmanip compare`` on the CLI's sub-parsers."""
    from .controllers import VARIANT_NAMES

    p = sub.add_parser(
        "compare",
        help="fly controller variants through scenarios; table and overlay figures",
        description=(
            "Run each SCENARIO (built-in name or TOML file) with each controller variant and "
            "write compare.md, compare.csv and overlay_<scenario>.png into --out. Variants: "
            + ", ".join(VARIANT_NAMES)
        ),
    )
    p.add_argument("scenarios", nargs="+", metavar="SCENARIO")
    p.add_argument("--out", required=True, type=_output_folder, help="output folder")
    p.add_argument(
        "--variants",
        default=",".join(VARIANT_NAMES),
        help="comma-separated variant names (default: all)",
    )
    p.add_argument("--workers", type=int, default=2, help="worker processes (default 2)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument(
        "--resume",
        action="store_true",
        help="keep the flights an interrupted comparison of the same scenarios and variants "
        "kept in --out, and fly only the others",
    )
    p.set_defaults(run=_run_compare)


def _pair_fingerprint(scenario: Scenario, variant: str) -> str:
    import hashlib
    import json

    text = json.dumps([scenario.to_dict(), variant], sort_keys=True, default=repr)
    return hashlib.sha256(text.encode()).hexdigest()


def _partial_run_name(index: int) -> str:
    return f"compare.partial.{index:04d}.npz"


def _save_run(run: ComparisonRun, path: Path) -> None:
    import json

    arrays = {
        "t_s": run.t_s, "position_error_m": run.position_error_m, "tilt_deg": run.tilt_deg,
        "load_estimate_kg": run.load_estimate_kg, "load_true_kg": run.load_true_kg,
        "row_json": np.array(json.dumps(run.row)),
    }  # fmt: skip
    if run.schedule_t_s is not None:
        arrays["schedule_t_s"], arrays["schedule_load_kg"] = run.schedule_t_s, run.schedule_load_kg
    with atomic_write(path, "wb") as fh:
        np.savez(fh, **arrays)


def _load_run(path: Path) -> ComparisonRun:
    import json

    with np.load(path, allow_pickle=False) as data:
        schedule = ((data["schedule_t_s"], data["schedule_load_kg"])
                    if "schedule_t_s" in data.files else (None, None))  # fmt: skip
        return ComparisonRun(
            json.loads(str(data["row_json"])), data["t_s"], data["position_error_m"],
            data["tilt_deg"], data["load_estimate_kg"], data["load_true_kg"], *schedule,
        )  # fmt: skip


def _run_compare(args: argparse.Namespace) -> int:
    from . import _cli_base
    from ._files import (
        check_replaceable,
        file_record,
        owned_files,
        remove_stale_staging,
        update_record,
    )
    from ._lifeline import check_workers
    from .outputs import check_output_dir
    from .sweep_cli import PartialTable

    variants = _check_variants([v.strip() for v in args.variants.split(",") if v.strip()])
    check_workers(args.workers, "--workers")
    loaded = _load_all(args.scenarios)  # every scenario checked before any run or write
    pairs = [(s, v) for s in loaded for v in variants]
    check_pairs(pairs)
    out = check_output_dir(args.out)
    partial_name = "compare.partial.csv"
    run_names = [_partial_run_name(i) for i in range(len(pairs))]
    remove_stale_staging(out)  # a killed command's half swap is undone before the checks
    check_replaceable(out, COMPARE_SET, [*comparison_names([s.name for s in loaded]),
                                         partial_name, *run_names])  # fmt: skip
    created = not out.exists()
    out.mkdir(parents=True, exist_ok=True)
    fingerprints = [_pair_fingerprint(s, v) for s, v in pairs]
    done: dict[int, ComparisonRun] = {}
    if args.resume:
        owned = owned_files(out, COMPARE_SET)
        for i, name in enumerate(run_names):
            record = owned.get(name)
            if record is not None and record.get("spec") == fingerprints[i]:
                done[i] = _load_run(out / name)
        print(f"resuming: {len(done)} of {len(pairs)} flights already flown", flush=True)
    partial = PartialTable(out, partial_name, COMPARE_SET, "")
    partial.rows = [dict(done[i].row) for i in sorted(done)]
    partial.start()

    def keep(index: int, run: ComparisonRun) -> None:
        name = run_names[index]
        _save_run(run, out / name)
        update_record(out, COMPARE_SET, name, {**file_record(out / name),
                                               "spec": fingerprints[index]})  # fmt: skip
        partial.add(dict(run.row))

    try:
        runs = compare(loaded, variants, workers=args.workers, progress=not args.no_progress,
                       on_run=keep, done=done)  # fmt: skip
        written = write_comparison(runs, out)
    except BaseException:
        kept = len(partial.rows)
        _cli_base._STATE.kept = (
            f"{kept} of {len(pairs)} flights kept in {str(partial.path)!r} (rerun with "
            "--resume to fly the others)"
        )
        if kept == 0:
            from .sweep_cli import _remove_if_only_manifest

            partial.discard()
            _remove_if_only_manifest(out, created)
            _cli_base._STATE.kept = "nothing written"
        raise
    print(markdown_table(runs), end="")
    print("\nwrote " + ", ".join(str(p) for p in written.values()))
    return 0
