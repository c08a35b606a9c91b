"""Fly controller variants through scenarios side by side: a table and overlay figures.

:func:`compare` runs every (scenario, variant) pair (:data:`quadmanip.controllers.VARIANTS`),
in worker processes when asked, and :func:`write_comparison` writes ``compare.md``,
``compare.csv`` (one row per variant and scenario, the columns of :data:`COLUMNS`) and one
overlay figure per scenario (``overlay_<scenario>.png``: position error and tilt of every
variant against time). ``quadmanip compare SCENARIO... --out DIR [--variants a,b]`` is the
command line.

Windows: "after the event" starts at the scenario's first dated departure from the paper's
timeline (a rotor fault, a load change, a push the paper does not have), or at 15 s when it
has none (the paper scenario, noise); peak tilt and yaw are over the whole run. The estimate
settles when it stays within 5 % of the largest true load of the run from then on, counted
from the last true load change (or from 0 s).
"""

from __future__ import annotations

import argparse
import csv
import io
import math
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ._files import atomic_write
from .errors import ParameterError
from .scenario import TIME_TOLERANCE_S, Scenario, load_scenario

__all__ = [
    "COLUMNS",
    "SETTLE_S",
    "ComparisonRun",
    "event_time_s",
    "run_variant",
    "compare",
    "write_comparison",
    "markdown_table",
    "add_compare_command",
]

SETTLE_S = 15.0
"""Start [s] of the "after the event" window of a scenario without a dated event."""

COLUMNS = (
    "scenario",
    "variant",
    "survived",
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
"""Columns of the table: position errors [m] after the event (RMS, peak), the paper's target
windows (after 15 s), tilt and |yaw − ψd| [deg], applied torques [N·m], time with a saturated
rotor [s], final estimate − final true load [kg], settling time of the estimate [s], and the
divergence diagnostic of a run that did not survive (empty otherwise)."""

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
    """

    row: dict[str, Any]
    t_s: np.ndarray
    position_error_m: np.ndarray
    tilt_deg: np.ndarray
    load_estimate_kg: np.ndarray
    load_true_kg: np.ndarray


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


def run_variant(scenario: str | Scenario, variant: str) -> ComparisonRun:
    """Simulate ``scenario`` (a built-in name, a TOML path or a :class:`Scenario`) with the
    controller variant ``variant`` and summarise it."""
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
    true = np.asarray(result.load_mass_true_kg, dtype=float)
    dt_record = sc.dt_s * sc.record_every
    diag = result.diagnostic

    def peak(x: np.ndarray) -> float | None:
        return float(np.max(x)) if x.size else None

    row = {
        "scenario": sc.name,
        "variant": variant,
        "survived": diag is None,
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
        "load_estimate_error_kg": float(est[-1] - true[-1]) if est.size else None,
        "estimate_settling_time_s": _settling_time_s(t, est, true),
        "diagnostic": "" if diag is None else f"{diag.cause}",
    }
    k = slice(None, None, _FIGURE_EVERY)
    return ComparisonRun(row, t[k].copy(), err[k].copy(), tilt[k].copy(), est[k].copy(), true[k])


def _run_pair(pair: tuple[str | Scenario, str]) -> ComparisonRun:
    return run_variant(*pair)


def _check_variants(variants: Sequence[str]) -> tuple[str, ...]:
    from .controllers import VARIANT_NAMES

    names = tuple(variants)
    if not names:
        raise ParameterError(f"no variant given; accepted: {', '.join(VARIANT_NAMES)}")
    for name in names:
        if name not in VARIANT_NAMES:
            raise ParameterError(
                f"unknown controller variant {name!r}; accepted: {', '.join(VARIANT_NAMES)}"
            )
    return names


def compare(
    scenarios: Sequence[str | Scenario],
    variants: Sequence[str] | None = None,
    workers: int = 1,
) -> list[ComparisonRun]:
    """Run every scenario with every variant (default: all of
    :data:`~quadmanip.controllers.VARIANTS`); ``workers`` > 1 runs them in that many
    processes. Scenarios are loaded (and so checked) before any run. Rows are ordered by
    scenario, then variant."""
    from .controllers import VARIANT_NAMES

    names = _check_variants(VARIANT_NAMES if variants is None else variants)
    if not (isinstance(workers, int) and workers >= 1):
        raise ParameterError(f"workers must be an integer >= 1; got {workers!r}")
    loaded = [s if isinstance(s, Scenario) else load_scenario(s) for s in scenarios]
    if not loaded:
        raise ParameterError("no scenario given; name a built-in scenario or a TOML file")
    pairs = [(s, v) for s in loaded for v in names]
    if workers == 1:
        return [_run_pair(p) for p in pairs]
    with ProcessPoolExecutor(max_workers=workers) as pool:
        return list(pool.map(_run_pair, pairs))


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


def _overlay_png(scenario: str, runs: Sequence[ComparisonRun]) -> bytes:
    import matplotlib

    matplotlib.use("Agg", force=False)
    from matplotlib.figure import Figure

    fig = Figure(figsize=(9, 7), layout="constrained")
    ax_err, ax_tilt, ax_est = fig.subplots(3, 1, sharex=True)
    for run in runs:
        label = run.row["variant"] + ("" if run.row["survived"] else " (diverged)")
        ax_err.plot(run.t_s, run.position_error_m, lw=1, label=label)
        ax_tilt.plot(run.t_s, run.tilt_deg, lw=1)
        ax_est.plot(run.t_s, run.load_estimate_kg, lw=1)
    if runs:
        ax_est.plot(runs[0].t_s, runs[0].load_true_kg, "k--", lw=1, label="true load")
        ax_est.legend(loc="best", fontsize=7)
    ax_err.set_yscale("log")
    ax_err.set_ylabel("position error [m]")
    ax_tilt.set_ylabel("tilt [deg]")
    ax_est.set_ylabel("load estimate [kg]")
    ax_est.set_xlabel("t [s]")
    ax_err.set_title(f"{scenario}: the variants overlaid")
    ax_err.legend(loc="best", fontsize=7, ncol=2)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100)
    return buf.getvalue()


def write_comparison(runs: Sequence[ComparisonRun], out_dir: str | Path) -> dict[str, Path]:
    """Write ``compare.md``, ``compare.csv`` and ``overlay_<scenario>.png`` into ``out_dir``
    (created; each file written atomically, all contents built before the first write);
    returns the paths by file name."""
    from .outputs import check_output_dir

    out = check_output_dir(out_dir)
    contents: dict[str, bytes] = {
        "compare.md": markdown_table(runs).encode(),
        "compare.csv": _csv_text(runs).encode(),
    }
    for name in dict.fromkeys(r.row["scenario"] for r in runs):
        own = [r for r in runs if r.row["scenario"] == name]
        contents[f"overlay_{name}.png"] = _overlay_png(name, own)
    out.mkdir(parents=True, exist_ok=True)
    written = {}
    for name, data in contents.items():
        with atomic_write(out / name, "wb") as fh:
            fh.write(data)
        written[name] = out / name
    return written


# ------------------------------------------------------------------------- command line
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
    p.add_argument("--out", required=True, type=Path, help="output folder")
    p.add_argument(
        "--variants",
        default=",".join(VARIANT_NAMES),
        help="comma-separated variant names (default: all)",
    )
    p.add_argument("--workers", type=int, default=2, help="worker processes (default 2)")
    p.set_defaults(run=_run_compare)


def _run_compare(args: argparse.Namespace) -> int:
    from .outputs import check_output_dir

    variants = _check_variants([v.strip() for v in args.variants.split(",") if v.strip()])
    if args.workers < 1:
        raise ParameterError(f"--workers must be >= 1; got {args.workers}")
    for s in args.scenarios:  # every scenario checked before any run or write
        load_scenario(s)
    check_output_dir(args.out)
    runs = compare(args.scenarios, variants, workers=args.workers)
    written = write_comparison(runs, args.out)
    print(markdown_table(runs), end="")
    print("\nwrote " + ", ".join(str(p) for p in written.values()))
    return 0
