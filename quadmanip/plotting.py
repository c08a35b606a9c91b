"""Figures of a :class:`~quadmanip.results.SimulationResult` (they never run a simulation).

* :func:`plot_fig3`: the paper's Fig. 3: Euler angles [deg], body rates [rad/s], positions
  [m] with their reference, velocities [m/s] in the world frame;
* :func:`plot_fig4`: the paper's Fig. 4: arm joint angles [deg] with their references, the
  torques Γ1..Γ3 [N·m] with the bounds ±M_i2, the thrust u [N] with its bound, and the load
  estimate against the truth [kg], with the estimate forming over the estimation window
  (:func:`running_load_estimate`).

Both mark the scenario's events (:meth:`quadmanip.scenario.Scenario.events`) with vertical
lines whose ``gid`` is ``"event:<kind>"``, and a stopped run's divergence with a red line
(``gid = "divergence"``) and its cause in the title. Every legend sits outside its axes, on
the right, so no legend covers data. A run that stopped at its first step (one sample, or
none) still plots: what was recorded is drawn with markers, and events after the stop are
left out. Figures are built on :class:`matplotlib.figure.Figure` with the Agg canvas, so no
display and no pyplot state are needed; pass ``fig=plt.figure()`` to draw into an
interactive figure instead.

Its length: Fig. 3 and Fig. 4 share their event marks, legends and the stopped-run rules;
the estimate forming over the window is rebuilt from the recorded signals here.
"""

from __future__ import annotations

import math
import textwrap
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from ._files import atomic_write
from .params import GRAVITY, VehicleParams
from .results import SimulationResult
from .scenario import TIME_TOLERANCE_S, ScenarioEvent

__all__ = [
    "plot_fig3",
    "plot_fig4",
    "save_figure",
    "mark_events",
    "running_load_estimate",
    "RunningLoadEstimate",
    "EVENT_COLORS",
    "DIVERGENCE_COLOR",
    "PLOT_LIMIT",
    "plot_load_sensitivity",
]

EVENT_COLORS = {
    "waypoint": "tab:gray",
    "arm_target": "tab:purple",
    "disturbance": "tab:red",
    "estimator_switch": "tab:green",
    "load_mass": "tab:brown",
    "rotor_fault": "black",
}
"""Colour of the vertical line of each event kind."""
SAMPLE_ESTIMATE_COLOR = "#b35806"
"""Colour of the per-sample load estimate in Fig. 4's window zoom: a dark orange, clear on
white (contrast 4.9:1) and apart from the running mean's green."""
DIVERGENCE_COLOR = "red"
"""Colour of the solid vertical line at the time a stopped run diverged."""
PLOT_LIMIT = 1e200
"""Values of larger magnitude are not drawn (the renderer overflows near 1e308); a note in the
axes says how many were left out."""
_XYZ_COLORS = ("tab:blue", "tab:orange", "tab:green")
_M0_MISMATCH_KG = 1e-4
"""Above this gap [kg] between the recorded estimate and the default vehicle's, m0 is
recovered from the estimate (the run flew another vehicle)."""


def _figure(fig: Figure | None, size: tuple[float, float]) -> Figure:
    if fig is None:
        fig = Figure(figsize=size, layout="constrained")
        FigureCanvasAgg(fig)
    return fig


EVENT_TAG_FONTSIZE_PT = 8.0
"""Font size [pt] of the event numbers above the top axes (and of every legend)."""
_TAG_MIN_GAP = 0.04
"""Least horizontal gap (fraction of the axes' width) between two event numbers in one row;
closer numbers go one row up."""


def mark_events(ax: Axes, events: tuple[ScenarioEvent, ...], labels: bool = False) -> None:
    """Draw one vertical dotted line per event (``gid = "event:<kind>"``), optionally labelled.

    With ``labels``, events at the same time form one group (their texts joined by " + "); the
    groups are numbered in time order: the number is written upright above the axes at the
    group's time (``gid = "event-tag"``, one row up when two would touch), and the group's
    first line carries the legend entry ``"N · t s: text"``. Call it after the x limits are
    set (they decide which numbers share a row).
    """
    for ev in events:
        color = EVENT_COLORS.get(ev.kind, "tab:gray")
        line = ax.axvline(ev.time_s, color=color, linestyle=":", linewidth=0.9, alpha=0.8)
        line.set_gid(f"event:{ev.kind}")
    if not labels:
        return
    groups: list[list[ScenarioEvent]] = []
    for ev in sorted(events, key=lambda e: e.time_s):
        if groups and abs(ev.time_s - groups[-1][0].time_s) <= TIME_TOLERANCE_S:
            groups[-1].append(ev)
        else:
            groups.append([ev])
    lines = [ln for ln in ax.get_lines() if str(ln.get_gid()).startswith("event:")]
    lo, hi = ax.get_xlim()
    span = (hi - lo) or 1.0
    row_ends: list[float] = []  # per row: the x (axes fraction) of its last number
    for number, group in enumerate(groups, start=1):
        t = group[0].time_s
        text = " + ".join(ev.label for ev in group)
        first = next(ln for ln in lines if ln.get_xdata()[0] == t)
        first.set_label(f"{number} · {t:g} s: {text}")
        frac = (t - lo) / span
        row = next((r for r, end in enumerate(row_ends) if frac - end >= _TAG_MIN_GAP), None)
        if row is None:
            row = len(row_ends)
            row_ends.append(frac)
        row_ends[row] = frac
        tag = ax.annotate(
            str(number),
            xy=(t, 1.0),
            xycoords=ax.get_xaxis_transform(),
            xytext=(0.0, 2.0 + 1.3 * EVENT_TAG_FONTSIZE_PT * row),
            textcoords="offset points",
            fontsize=EVENT_TAG_FONTSIZE_PT,
            color=EVENT_COLORS.get(group[0].kind, "tab:gray"),
            ha="center",
            va="bottom",
            annotation_clip=False,
        )
        tag.set_gid("event-tag")


def _command_and_applied(
    ax: Axes,
    t: np.ndarray,
    command: np.ndarray,
    applied: np.ndarray,
    unit: str,
    color: str,
    name: str,
    kw: dict,
) -> None:
    """Plot a command and what the actuators applied: one line ``"<name>command = applied"``
    when the two coincide on the plot (differ by at most 0.5 % of the command's range), else
    both lines, each with its own entry."""
    both = np.isfinite(command) & np.isfinite(applied)
    gap = float(np.max(np.abs(command[both] - applied[both]))) if both.any() else 0.0
    finite = command[np.isfinite(command)]
    extent = float(np.ptp(finite)) if finite.size else 0.0
    same = np.array_equal(np.isfinite(command), np.isfinite(applied)) and gap <= 0.005 * max(
        extent, 1e-12
    )
    if same:
        _plot(
            ax,
            t,
            command,
            color=color,
            linewidth=1.0,
            label=f"{name}command = applied (max |Δ| {gap:.2g} {unit})",
            **kw,
        )
        return
    _plot(ax, t, command, color=color, linewidth=1.0, label=f"{name}command", **kw)
    _plot(ax, t, applied, color="k", linewidth=0.6, alpha=0.7, label=f"{name}applied", **kw)


# ------------------------------------------------------------------------ load estimate
@dataclass(frozen=True)
class RunningLoadEstimate:
    """The thrust-average load estimate as it forms over the estimation window.

    Attributes:
        t_s: Times [s] of the recorded samples inside ``[t_start, t_end)`` (shape (K,)).
        sample_load_mass_kg: Per sample, ``u (R e3)·e3 / g − m0`` [kg] (K,).
        running_load_mass_kg: Running mean of the samples so far, ``mean − m0`` [kg] (K,);
            its last value is the estimate released at ``switch_time_s`` (before the clamp
            at 0 kg) when every step was recorded.
        mass_without_load_kg: m0 [kg] used.
        mass_source: Where m0 came from: ``"given"``, ``"default vehicle"`` or
            ``"recovered from the switched estimate"``.
    """

    t_s: np.ndarray
    sample_load_mass_kg: np.ndarray
    running_load_mass_kg: np.ndarray
    mass_without_load_kg: float
    mass_source: str


def _switched_estimate_kg(result: SimulationResult) -> float | None:
    """The recorded estimate after ``switch_time_s``, or ``None`` if no sample follows it."""
    after = result.t_s > result.scenario.switch_time_s + TIME_TOLERANCE_S
    if not np.any(after):
        return None
    value = float(result.load_mass_estimate_kg[after][-1])
    return value if math.isfinite(value) else None


def running_load_estimate(
    result: SimulationResult, mass_without_load_kg: float | None = None
) -> RunningLoadEstimate:
    """Rebuild the estimate of :class:`~quadmanip.estimation.ThrustAverageEstimator` forming.

    The estimator averages ``u (R e3)·e3 / g`` over the samples with ``t_start <= t < t_end``
    and releases ``m̂l = mean − m0`` (clamped at 0 kg) at ``switch_time_s``. This replays it
    on the recorded series: ``thrust_cmd_N`` (u [N]), the base attitude (``(R e3)·e3 =
    1 − 2 (x² + y²)`` of the recorded quaternion), g = :data:`quadmanip.params.GRAVITY` and the
    scenario's window, through the estimator's own update
    (:func:`quadmanip.kernels.estimation.thrust_average_update`: its window test and its sum,
    never its release).

    ``m0`` [kg]: ``mass_without_load_kg`` if given; otherwise the default vehicle's
    (:attr:`quadmanip.params.VehicleParams.mass_without_load_kg`, the vehicle of
    :func:`quadmanip.simulate` without ``params``), unless the recorded switched estimate is
    above 0 kg (not clamped) and differs from ``window mean − m0`` by more than 0.1 g: then
    the run flew another vehicle, and ``m0 = window mean − m̂l`` is recovered from the
    estimate. ``mass_source`` says which.

    The replay is exact for a run recorded at every step with perfect sensors; with
    ``record_every > 1`` it averages the recorded samples only, and with sensor noise the
    estimator saw the measured attitude, not the recorded true one.
    """
    from .kernels.estimation import thrust_average_update

    sc = result.scenario
    start, end = sc.estimator_window_start_s, sc.estimator_window_end_s
    t = result.t_s
    near = np.flatnonzero((t >= start - 1e-6) & (t < end + 1e-6)) if sc.estimate_load else []
    quats = result.quat_wxyz()
    inside, total_kg, running_total_kg = [], [], []
    mass_sum, count = 0.0, 0
    with np.errstate(over="ignore", invalid="ignore"):  # a diverging run may hold 1e308
        for i in near:  # the estimator's own update (its window test), never its release
            alone, counted, _, _ = thrust_average_update(
                0.0, 0, False, 0.0, float(t[i]), float(result.thrust_cmd_N[i]), quats[i],
                start, end, math.inf, 0.0, GRAVITY)
            if counted:  # a sample of the window: u (R e3)·e3 / g [kg], added to the sum as
                mass_sum += alone  # the estimator adds it
                count += 1
                inside.append(i)
                total_kg.append(alone)
                running_total_kg.append(mass_sum / count)
    inside = np.asarray(inside, dtype=np.int64)
    total_kg, running_total_kg = np.asarray(total_kg), np.asarray(running_total_kg)
    if mass_without_load_kg is not None:
        m0, source = float(mass_without_load_kg), "given"
    else:
        m0, source = VehicleParams().mass_without_load_kg, "default vehicle"
        switched = _switched_estimate_kg(result) if total_kg.size else None
        if switched is not None and switched > 0.0:
            recovered = float(running_total_kg[-1]) - switched
            if math.isfinite(recovered) and abs(recovered - m0) > _M0_MISMATCH_KG:
                m0, source = recovered, "recovered from the switched estimate"
    with np.errstate(invalid="ignore"):
        return RunningLoadEstimate(
            t_s=t[inside].copy(),
            sample_load_mass_kg=total_kg - m0,
            running_load_mass_kg=running_total_kg - m0,
            mass_without_load_kg=m0,
            mass_source=source,
        )


# ------------------------------------------------------------------------------ helpers
def _run_end_s(result: SimulationResult) -> float:
    """Last time [s] the run reached: its end, or the divergence time of a stopped run."""
    ends = [0.0]
    if result.n_samples and math.isfinite(float(result.t_s[-1])):
        ends.append(float(result.t_s[-1]))
    if math.isfinite(result.final_t_s):
        ends.append(result.final_t_s)
    if result.diagnostic is not None and math.isfinite(result.diagnostic.time_s):
        ends.append(result.diagnostic.time_s)
    return max(ends)


def _time_range_s(result: SimulationResult) -> tuple[float, float]:
    """Time axis [s]: 0 to :func:`_run_end_s` (at least one step wide).

    A stopped run gets a margin of 3 % on the right so its divergence line stays visible, and
    a run of at most one sample one on the left too, so its lone dot is not on the spine.
    """
    end = max(_run_end_s(result), result.scenario.dt_s)
    start = 0.0
    if result.diagnostic is not None:
        end *= 1.03
    if result.n_samples <= 1:
        start = -0.03 * end
    return start, end


def _line_style(result: SimulationResult) -> dict:
    """A lone sample is drawn as a dot (a line through one point is invisible)."""
    return {"marker": "o", "markersize": 3} if result.n_samples == 1 else {}


def _three(ax: Axes, t: np.ndarray, y: np.ndarray, names: tuple[str, ...], **kw) -> None:
    for i, name in enumerate(names):
        _plot(ax, t, y[:, i], color=_XYZ_COLORS[i], label=name, linewidth=1.0, **kw)


def _plot(ax: Axes, t: np.ndarray, y: np.ndarray, **kw) -> Line2D:
    """``ax.plot(t, y)`` leaving out values beyond ±:data:`PLOT_LIMIT` (counted on the line)."""
    y = np.asarray(y, dtype=float)
    with np.errstate(invalid="ignore"):
        out = np.abs(y) > PLOT_LIMIT
    (line,) = ax.plot(t, np.where(out, np.nan, y), **kw)
    line._quadmanip_hidden = int(np.count_nonzero(out))  # type: ignore[attr-defined]
    return line


def _legend_outside(ax: Axes) -> None:
    """The legend to the right of ``ax``, outside it (constrained layout makes room).

    Its title counts the values :func:`_plot` left out, if any (the run's files keep them).
    """
    hidden = sum(getattr(line, "_quadmanip_hidden", 0) for line in ax.get_lines())
    legend = ax.legend(
        loc="upper left",
        bbox_to_anchor=(1.01, 1.0),
        borderaxespad=0.0,
        fontsize=EVENT_TAG_FONTSIZE_PT,
        ncol=1,
        frameon=True,
        title=f"{hidden} value{'s' * (hidden != 1)} beyond\n±{PLOT_LIMIT:.0e} not drawn"
        if hidden
        else None,
        title_fontsize=EVENT_TAG_FONTSIZE_PT,
    )
    legend.get_title().set_color(DIVERGENCE_COLOR)


def _finish(axes: list[Axes], result: SimulationResult) -> None:
    t_start, t_end = _time_range_s(result)
    events = tuple(e for e in result.scenario.events() if e.time_s <= t_end + TIME_TOLERANCE_S)
    diag = result.diagnostic
    for i, ax in enumerate(axes):
        ax.set_xlim(t_start, t_end)
        mark_events(ax, events, labels=(i == 0))
        if diag is not None and math.isfinite(diag.time_s):
            line = ax.axvline(diag.time_s, color=DIVERGENCE_COLOR, linewidth=1.4)
            line.set_gid("divergence")
            line.set_label(f"diverged at {diag.time_s:.6g} s")
        if result.n_samples == 0:
            ax.text(
                0.5,
                0.3,
                "no sample recorded",
                transform=ax.transAxes,
                ha="center",
                va="center",
                color=DIVERGENCE_COLOR,
            )
        ax.set_xlim(t_start, t_end)
        ax.grid(True, linewidth=0.3)
        _legend_outside(ax)


def _title(fig: Figure, result: SimulationResult, what: str) -> None:
    title = f"{result.scenario.name}: {what}"
    diag = result.diagnostic
    if diag is not None:
        cause = textwrap.shorten(diag.cause, width=200, placeholder=" …")
        title += "\n" + textwrap.fill(f"stopped at t = {diag.time_s:.6g} s: {cause}", width=110)
    fig.suptitle(title, fontsize=11 if diag is None else 9)


# ------------------------------------------------------------------------------ figures
def plot_fig3(result: SimulationResult, fig: Figure | None = None) -> Figure:
    """The paper's Fig. 3: attitude, rates, position and velocity over time.

    Axes (top to bottom): roll, pitch, yaw [deg] (ZYX, yaw unwrapped); body rates w [rad/s];
    position [m] with the reference dashed; world-frame velocity [m/s]. Legends are outside
    the axes, on the right.
    """
    fig = _figure(fig, (9.0, 9.0))
    axes = list(fig.subplots(4, 1, sharex=True, squeeze=True))
    t = result.t_s
    kw = _line_style(result)
    _three(axes[0], t, result.euler_deg(unwrap=True), ("roll φ", "pitch θ", "yaw ψ"), **kw)
    axes[0].set_ylabel("Euler angles [deg]")
    _three(axes[1], t, result.angular_velocity_body_rad_s(), ("ω1", "ω2", "ω3"), **kw)
    axes[1].set_ylabel("body rates [rad/s]")
    _three(axes[2], t, result.position_world_m(), ("x", "y", "z"), **kw)
    _three(
        axes[2],
        t,
        result.reference_position_world_m(),
        ("x ref", "y ref", "z ref"),
        linestyle="--",
        alpha=0.7,
        **kw,
    )
    axes[2].set_ylabel("position [m]")
    _three(axes[3], t, result.velocity_world_m_s(), ("vx", "vy", "vz"), **kw)
    axes[3].set_ylabel("velocity (world) [m/s]")
    axes[3].set_xlabel("time [s]")
    _finish(axes, result)
    _title(fig, result, "attitude, rates, position, velocity (cf. Fig. 3)")
    return fig


def _window_zoom_range_s(result: SimulationResult) -> tuple[float, float]:
    """Time range [s] of the zoom: the window to the switch, with a margin of 10 %."""
    sc = result.scenario
    start, switch = sc.estimator_window_start_s, sc.switch_time_s
    margin = 0.1 * (switch - start)
    return max(0.0, start - margin), min(sc.duration_s, switch + margin)


def _plot_load(ax: Axes, result: SimulationResult, kw: dict) -> None:
    """Load axes: the estimate forming over the window, the switched estimate, the truth."""
    t = result.t_s
    sc = result.scenario
    if sc.estimate_load:
        start, end = sc.estimator_window_start_s, sc.estimator_window_end_s
        span = ax.axvspan(start, end, color="tab:green", alpha=0.1, linewidth=0)
        span.set_label(f"window [{start:g}, {end:g}) s")
        run = running_load_estimate(result)
        if run.t_s.size:
            line = _plot(
                ax,
                run.t_s,
                run.running_load_mass_kg,
                color="tab:green",
                linewidth=1.8,
                label="running window mean",
                **kw,
            )
            line.set_gid("running_estimate")
    _plot(
        ax,
        t,
        result.load_mass_estimate_kg,
        color="tab:blue",
        linewidth=1.0,
        label="m̂l estimate",
        **kw,
    )
    _plot(
        ax,
        t,
        result.load_mass_true_kg,
        color="k",
        linestyle="--",
        linewidth=1.0,
        label="ml true",
        **kw,
    )
    ax.set_ylabel("load mass [kg]")


def _plot_window_zoom(ax: Axes, result: SimulationResult, kw: dict) -> None:
    """The estimation window magnified: per-sample mass, its running mean, estimate, truth."""
    sc = result.scenario
    ax.set_ylabel("load mass [kg]")
    ax.set_xlabel("time [s]")
    if not sc.estimate_load:
        ax.set_title("no load estimation in this scenario", fontsize=9)
        ax.set_xlim(*_time_range_s(result))
        return
    lo, hi = _window_zoom_range_s(result)
    ax.set_title(
        f"estimation window, magnified: m̂l = mean of u (R e3)·e3 / g − m0 over "
        f"[{sc.estimator_window_start_s:g}, {sc.estimator_window_end_s:g}) s, "
        f"released at {sc.switch_time_s:g} s",
        fontsize=9,
    )
    ax.axvspan(
        sc.estimator_window_start_s,
        sc.estimator_window_end_s,
        color="tab:green",
        alpha=0.1,
        linewidth=0,
    )
    run = running_load_estimate(result)
    shown: list[np.ndarray] = []
    if run.t_s.size:
        sample = _plot(
            ax,
            run.t_s,
            run.sample_load_mass_kg,
            color=SAMPLE_ESTIMATE_COLOR,
            linewidth=1.6,
            label="u (R e3)·e3 / g − m0 per sample",
            **kw,
        )
        sample.set_gid("sample_estimate")
        _plot(
            ax,
            run.t_s,
            run.running_load_mass_kg,
            color="tab:green",
            linewidth=1.8,
            label=f"running mean (m0 = {run.mass_without_load_kg:.6g} kg, {run.mass_source})",
            **kw,
        )
        shown += [run.sample_load_mass_kg, run.running_load_mass_kg]
    t = result.t_s
    near = (t >= lo - TIME_TOLERANCE_S) & (t <= hi + TIME_TOLERANCE_S)
    _plot(
        ax,
        t[near],
        result.load_mass_estimate_kg[near],
        color="tab:blue",
        linewidth=1.0,
        label="m̂l estimate",
        **kw,
    )
    _plot(
        ax,
        t[near],
        result.load_mass_true_kg[near],
        color="k",
        linestyle="--",
        linewidth=1.0,
        label="ml true",
        **kw,
    )
    shown.append(result.load_mass_true_kg[near])
    switched = _switched_estimate_kg(result)
    if switched is not None:
        shown.append(np.array([switched]))
    values = np.concatenate(shown) if shown else np.empty(0)
    values = values[np.isfinite(values) & (np.abs(values) <= PLOT_LIMIT)]
    if values.size:
        v_lo, v_hi = float(values.min()), float(values.max())
        pad = 0.1 * (v_hi - v_lo) if v_hi > v_lo else max(1e-6, 0.01 * abs(v_hi))
        ax.set_ylim(v_lo - pad, v_hi + pad)
    if not run.t_s.size:
        t_end = _run_end_s(result)
        reached = t_end >= sc.estimator_window_start_s - TIME_TOLERANCE_S
        ax.text(
            0.5,
            0.5,
            "no sample recorded in the estimation window"
            if reached
            else f"the run stopped at t = {t_end:.6g} s, before the estimation window",
            transform=ax.transAxes,
            ha="center",
            va="center",
            color=DIVERGENCE_COLOR,
        )
    reached = _run_end_s(result) + TIME_TOLERANCE_S
    events = tuple(e for e in sc.events() if lo <= e.time_s <= min(hi, reached))
    mark_events(ax, events)
    diag = result.diagnostic
    if diag is not None and lo <= diag.time_s <= hi:
        line = ax.axvline(diag.time_s, color=DIVERGENCE_COLOR, linewidth=1.4)
        line.set_gid("divergence")
        line.set_label(f"diverged at {diag.time_s:.6g} s")
    ax.set_xlim(lo, hi)
    ax.grid(True, linewidth=0.3)
    _legend_outside(ax)


def plot_fig4(result: SimulationResult, fig: Figure | None = None) -> Figure:
    """The paper's Fig. 4: arm joints, torques with bounds, thrust with bound, load estimate.

    Axes (row by row): joint angles [deg] with references dashed; thrust u [N] with its bound;
    Γ1, Γ2, Γ3 [N·m] commanded (solid) and applied (thin) with ±M_i2 dashed; load mass [kg]:
    the estimate m̂l, the truth, the estimation window shaded and the running window mean;
    last, across the figure, the estimation window magnified: the per-sample
    ``u (R e3)·e3 / g − m0`` and its running mean (:func:`running_load_estimate`), the
    estimate and the truth. Legends are outside the axes, on the right.
    """
    fig = _figure(fig, (13.0, 10.5))
    axd = fig.subplot_mosaic(
        [["arm", "u"], ["g1", "g2"], ["g3", "m"], ["zoom", "zoom"]],
        height_ratios=[1.0, 1.0, 1.0, 0.9],
    )
    ax_arm, ax_u, ax_g1, ax_g2, ax_g3, ax_m = (axd[k] for k in ("arm", "u", "g1", "g2", "g3", "m"))
    main = [ax_arm, ax_u, ax_g1, ax_g2, ax_g3, ax_m]
    for ax in main[1:]:
        ax.sharex(ax_arm)
    for ax in main[:4]:
        ax.tick_params(labelbottom=False)
    t = result.t_s
    kw = _line_style(result)
    _three(ax_arm, t, np.degrees(result.arm_angles_rad()), ("θ1", "θ2", "θ3"), **kw)
    _three(
        ax_arm,
        t,
        np.degrees(result.arm_reference_rad),
        ("θ1 ref", "θ2 ref", "θ3 ref"),
        linestyle="--",
        alpha=0.7,
        **kw,
    )
    ax_arm.set_ylabel("arm joint angles [deg]")
    _command_and_applied(
        ax_u, t, result.thrust_cmd_N, result.thrust_applied_N, "N", "tab:blue", "u ", kw
    )
    bound = ax_u.axhline(result.limits.thrust_max_N, color="k", linestyle="--", linewidth=0.8)
    bound.set_gid("bound")
    bound.set_label(f"bound {result.limits.thrust_max_N:.4g} N")
    ax_u.set_ylabel("thrust u [N]")
    for i, ax in enumerate((ax_g1, ax_g2, ax_g3)):
        m2 = result.limits.torque_bound_Nm[i]
        _command_and_applied(
            ax,
            t,
            result.torque_cmd_Nm[:, i],
            result.torque_applied_Nm[:, i],
            "N·m",
            _XYZ_COLORS[i],
            "",
            kw,
        )
        for sign in (1.0, -1.0):
            line = ax.axhline(sign * m2, color="k", linestyle="--", linewidth=0.8)
            line.set_gid("bound")
            if sign > 0:
                line.set_label(f"±M{i + 1}2 = ±{m2:.4g} N·m")
        ax.set_ylabel(f"Γ{i + 1} [N·m]")
    _plot_load(ax_m, result, kw)
    for ax in (ax_g3, ax_m):
        ax.set_xlabel("time [s]")
    _finish(main, result)
    _plot_window_zoom(axd["zoom"], result, kw)
    _title(fig, result, "arm, torques, thrust, load estimate (cf. Fig. 4)")
    return fig


def plot_load_sensitivity(
    table: str | Path | list[dict], fig: Figure | None = None, target_m: float = 0.32
) -> Figure:
    """The paper's headline figure against the true load, from the rows of the shipped study
    ``quadmanip/studies/load_sensitivity.toml`` (its CSV path, or its rows as dicts).

    Top: max horizontal error after 15 s [m] against the true load [kg], with the paper's
    target (``target_m`` [m]) and the paper's load (0.110 kg). Bottom: the load estimate's
    error m̂l − ml [g] at each load, with the ±1 % of the load the paper's target allows.
    """
    import csv

    if not isinstance(table, list):
        with open(table, newline="", encoding="utf-8") as fh:
            table = list(csv.DictReader(fh))
    rows = sorted(table, key=lambda r: float(r["load_mass_true_kg"]))
    load = np.array([float(r["load_mass_true_kg"]) for r in rows])
    error = np.array([float(r["max_horizontal_error_m_after_15s"]) for r in rows])
    estimate = np.array([float(r["load_mass_estimate_kg"]) for r in rows])
    fig = _figure(fig, (7.5, 5.5))
    ax_e, ax_m = fig.subplots(2, 1, sharex=True, height_ratios=(3, 2))
    ax_e.plot(load, error, "o-", color="tab:blue", label="as flown (load estimated)")
    target = ax_e.axhline(target_m, color="tab:red", linestyle="--", linewidth=1.0)
    target.set_gid("target")
    target.set_label(f"target ≤ {target_m:g} m")
    paper = ax_e.axvline(0.110, color="k", linestyle=":", linewidth=1.0)
    paper.set_gid("paper_load")
    paper.set_label("the paper's load, 0.110 kg")
    ax_e.set_ylabel("max horizontal error\nafter 15 s [m]")
    ax_e.set_ylim(bottom=0.0)
    grams = 1000.0 * (estimate - load)
    ax_m.fill_between(
        load,
        -10.0 * load,
        10.0 * load,
        color="tab:green",
        alpha=0.12,
        linewidth=0,
        label="±1 % of the load (target)",
    )
    ax_m.plot(load, grams, "s-", color="tab:purple", label="m̂l − ml")
    ax_m.axhline(0.0, color="k", linewidth=0.6)
    ax_m.axvline(0.110, color="k", linestyle=":", linewidth=1.0)
    ax_m.set_ylabel("load estimate\nerror [g]")
    ax_m.set_xlabel("true load mass [kg]")
    for ax in (ax_e, ax_m):
        ax.grid(True, linewidth=0.3)
        _legend_outside(ax)
    fig.suptitle("paper scenario over the true load (study load_sensitivity.toml)", fontsize=10)
    return fig


def save_figure(fig: Figure, path: str | Path, dpi: int = 120) -> Path:
    """Save ``fig`` atomically; the format follows the suffix (``.png``, ``.pdf``, ``.svg``)."""
    path = Path(path)
    fmt = path.suffix.lstrip(".").lower() or "png"
    with atomic_write(path, "wb") as fh:
        fig.savefig(fh, format=fmt, dpi=dpi)
    return path
