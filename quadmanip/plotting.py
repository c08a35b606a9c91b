"""Figures of a :class:`~quadmanip.results.SimulationResult` (they never run a simulation).

* :func:`plot_fig3`: the paper's Fig. 3: Euler angles [deg], body rates [rad/s], positions
  [m] with their reference, velocities [m/s] in the world frame;
* :func:`plot_fig4`: the paper's Fig. 4: arm joint angles [deg] with their references, the
  torques Γ1..Γ3 [N·m] with the bounds ±M_i2, the thrust u [N] with its bound, and the load
  estimate against the truth [kg].

Both mark the scenario's events (:meth:`quadmanip.scenario.Scenario.events`) with vertical
lines whose ``gid`` is ``"event:<kind>"``. Figures are built on :class:`matplotlib.figure.Figure`
with the Agg canvas, so no display and no pyplot state are needed; pass ``fig=plt.figure()``
to draw into an interactive figure instead.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from .results import SimulationResult, atomic_write
from .scenario import ScenarioEvent

__all__ = ["plot_fig3", "plot_fig4", "save_figure", "mark_events", "EVENT_COLORS"]

EVENT_COLORS = {
    "waypoint": "tab:gray",
    "arm_target": "tab:purple",
    "disturbance": "tab:red",
    "estimator_switch": "tab:green",
    "load_mass": "tab:brown",
    "rotor_fault": "black",
}
"""Colour of the vertical line of each event kind."""
_XYZ_COLORS = ("tab:blue", "tab:orange", "tab:green")


def _figure(fig: Figure | None, size: tuple[float, float]) -> Figure:
    if fig is None:
        fig = Figure(figsize=size, layout="constrained")
        FigureCanvasAgg(fig)
    return fig


def mark_events(ax: Axes, events: tuple[ScenarioEvent, ...], labels: bool = False) -> None:
    """Draw one vertical dotted line per event (``gid = "event:<kind>"``), optionally labelled."""
    for ev in events:
        color = EVENT_COLORS.get(ev.kind, "tab:gray")
        line = ax.axvline(ev.time_s, color=color, linestyle=":", linewidth=0.9, alpha=0.8)
        line.set_gid(f"event:{ev.kind}")
        if labels:
            ax.text(
                ev.time_s,
                1.01,
                ev.label,
                transform=ax.get_xaxis_transform(),
                rotation=60,
                fontsize=6,
                color=color,
                ha="left",
                va="bottom",
            )


def _three(ax: Axes, t: np.ndarray, y: np.ndarray, names: tuple[str, ...], **kw) -> None:
    for i, name in enumerate(names):
        ax.plot(t, y[:, i], color=_XYZ_COLORS[i], label=name, linewidth=1.0, **kw)


def _finish(axes: list[Axes], result: SimulationResult, legend_loc: dict | None = None) -> None:
    t_end = result.final_t_s if np.isfinite(result.final_t_s) else result.scenario.duration_s
    events = result.scenario.events()
    legend_loc = legend_loc or {}
    for i, ax in enumerate(axes):
        mark_events(ax, events, labels=(i == 0))
        ax.set_xlim(0.0, max(t_end, 1e-9))
        ax.grid(True, linewidth=0.3)
        ax.legend(loc=legend_loc.get(i, "upper right"), fontsize=7, ncol=3)


def plot_fig3(result: SimulationResult, fig: Figure | None = None) -> Figure:
    """The paper's Fig. 3: attitude, rates, position and velocity over time.

    Axes (top to bottom): roll, pitch, yaw [deg] (ZYX, yaw unwrapped); body rates w [rad/s];
    position [m] with the reference dashed; world-frame velocity [m/s].
    """
    fig = _figure(fig, (8.0, 9.0))
    axes = list(fig.subplots(4, 1, sharex=True, squeeze=True))
    t = result.t_s
    _three(axes[0], t, result.euler_deg(unwrap=True), ("roll φ", "pitch θ", "yaw ψ"))
    axes[0].set_ylabel("Euler angles [deg]")
    _three(axes[1], t, result.angular_velocity_body_rad_s(), ("ω1", "ω2", "ω3"))
    axes[1].set_ylabel("body rates [rad/s]")
    _three(axes[2], t, result.position_world_m(), ("x", "y", "z"))
    _three(
        axes[2],
        t,
        result.reference_position_world_m(),
        ("x ref", "y ref", "z ref"),
        linestyle="--",
        alpha=0.7,
    )
    axes[2].set_ylabel("position [m]")
    _three(axes[3], t, result.velocity_world_m_s(), ("vx", "vy", "vz"))
    axes[3].set_ylabel("velocity (world) [m/s]")
    axes[3].set_xlabel("time [s]")
    _finish(axes, result)
    fig.suptitle(f"{result.scenario.name}: attitude, rates, position, velocity (cf. Fig. 3)")
    return fig


def plot_fig4(result: SimulationResult, fig: Figure | None = None) -> Figure:
    """The paper's Fig. 4: arm joints, torques with bounds, thrust with bound, load estimate.

    Axes (row by row): joint angles [deg] with references dashed; thrust u [N] with its bound;
    Γ1, Γ2, Γ3 [N·m] commanded (solid) and applied (thin) with ±M_i2 dashed; load mass
    estimate and truth [kg].
    """
    fig = _figure(fig, (11.0, 8.0))
    grid = fig.subplots(3, 2, sharex=True)
    ax_arm, ax_u, ax_g1, ax_g2, ax_g3, ax_m = grid.ravel()
    t = result.t_s
    _three(ax_arm, t, np.degrees(result.arm_angles_rad()), ("θ1", "θ2", "θ3"))
    _three(
        ax_arm,
        t,
        np.degrees(result.arm_reference_rad),
        ("θ1 ref", "θ2 ref", "θ3 ref"),
        linestyle="--",
        alpha=0.7,
    )
    ax_arm.set_ylabel("arm joint angles [deg]")
    ax_u.plot(t, result.thrust_cmd_N, color="tab:blue", linewidth=1.0, label="u command")
    ax_u.plot(t, result.thrust_applied_N, color="tab:cyan", linewidth=0.6, label="u applied")
    bound = ax_u.axhline(result.limits.thrust_max_N, color="k", linestyle="--", linewidth=0.8)
    bound.set_gid("bound")
    bound.set_label(f"bound {result.limits.thrust_max_N:.4g} N")
    ax_u.set_ylabel("thrust u [N]")
    for i, ax in enumerate((ax_g1, ax_g2, ax_g3)):
        m2 = result.limits.torque_bound_Nm[i]
        ax.plot(t, result.torque_cmd_Nm[:, i], color=_XYZ_COLORS[i], linewidth=1.0, label="command")
        ax.plot(
            t, result.torque_applied_Nm[:, i], color="k", linewidth=0.5, alpha=0.6, label="applied"
        )
        for sign in (1.0, -1.0):
            line = ax.axhline(sign * m2, color="k", linestyle="--", linewidth=0.8)
            line.set_gid("bound")
            if sign > 0:
                line.set_label(f"±M{i + 1}2 = ±{m2:.4g}")
        ax.set_ylabel(f"Γ{i + 1} [N·m]")
    ax_m.plot(t, result.load_mass_estimate_kg, color="tab:blue", linewidth=1.0, label="m̂l estimate")
    ax_m.plot(
        t, result.load_mass_true_kg, color="k", linestyle="--", linewidth=1.0, label="ml true"
    )
    ax_m.set_ylabel("load mass [kg]")
    for ax in (ax_g3, ax_m):
        ax.set_xlabel("time [s]")
    _finish([ax_arm, ax_u, ax_g1, ax_g2, ax_g3, ax_m], result, {5: "center right"})
    fig.suptitle(f"{result.scenario.name}: arm, torques, thrust, load estimate (cf. Fig. 4)")
    return fig


def save_figure(fig: Figure, path: str | Path, dpi: int = 120) -> Path:
    """Save ``fig`` atomically; the format follows the suffix (``.png``, ``.pdf``, ``.svg``)."""
    path = Path(path)
    fmt = path.suffix.lstrip(".").lower() or "png"
    with atomic_write(path, "wb") as fh:
        fig.savefig(fh, format=fmt, dpi=dpi)
    return path
