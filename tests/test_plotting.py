"""Figures: axes, lines, labels, bounds and event markers of a synthetic result."""

from __future__ import annotations

import numpy as np
import pytest
from matplotlib.figure import Figure

from quadmanip import quaternion as quat
from quadmanip.errors import OutputError
from quadmanip.plotting import plot_fig3, plot_fig4, save_figure
from quadmanip.results import ControlLimits, SeriesLayout, SimulationResult
from quadmanip.scenario import (
    ArmTarget,
    Disturbance,
    LoadMassChange,
    RotorFault,
    Scenario,
)

LAYOUT = SeriesLayout(10, 9, "free_flyer", (0, 3), (3, 7), (7, 10), (0, 3), (3, 6), (6, 9))
BOUNDS = (0.4053, 0.4053, 0.154)


def _result() -> SimulationResult:
    sc = Scenario(
        name="plot_test",
        duration_s=12.0,
        dt_s=0.02,
        estimator_window_start_s=2.0,
        estimator_window_end_s=3.0,
        switch_time_s=3.5,
        arm_targets=(ArmTarget(5.0, (0.0, 0.7, 0.7)), ArmTarget(8.0, (1.5, 1.5, 0.0))),
        disturbances=(Disturbance((0.5, 0, 0), 9.0, 0.1),),
        load_mass_changes=(LoadMassChange(10.0, 0.0),),
        rotor_faults=(RotorFault(11.0, 2, 0.8),),
    )
    res = SimulationResult.allocate(sc, LAYOUT, limits=ControlLimits(BOUNDS, 11.5))
    t = np.arange(res.n_samples) * sc.dt_s
    res.t_s[:] = t
    yaw = np.radians(20.0) * np.sin(0.3 * t)
    res.q[:, 0:3] = np.stack([0.1 * np.sin(t), 0 * t, 1 - np.exp(-t)], axis=1)
    res.q[:, 3:7] = quat.pinocchio_xyzw_from_wxyz(quat.from_axis_angle([0, 0, 1], yaw))
    res.q[:, 7:10] = sc.arm_target_series(t)
    res.v[:] = 0.0
    res.arm_reference_rad[:] = sc.arm_target_series(t)
    res.torque_cmd_Nm[:] = 0.1 * np.sin(t)[:, None]
    res.torque_applied_Nm[:] = res.torque_cmd_Nm
    res.thrust_cmd_N[:] = 7.75
    res.thrust_applied_N[:] = 7.75
    res.load_mass_true_kg[:] = sc.load_mass_true_kg
    res.load_mass_estimate_kg[:] = np.where(t >= 3.5, 0.1098, 0.0)
    res.final_t_s = 12.0
    res.final_q, res.final_v = res.q[-1], res.v[-1]
    return res


def _event_lines(ax):
    return {
        (ln.get_gid(), float(ln.get_xdata()[0]))
        for ln in ax.get_lines()
        if str(ln.get_gid()).startswith("event:")
    }


EXPECTED_EVENTS = {
    ("event:estimator_switch", 3.5),
    ("event:arm_target", 5.0),
    ("event:arm_target", 8.0),
    ("event:disturbance", 9.0),
    ("event:load_mass", 10.0),
    ("event:rotor_fault", 11.0),
}


def test_fig3_axes_lines_and_events():
    res = _result()
    fig = plot_fig3(res)
    assert isinstance(fig, Figure)
    axes = fig.get_axes()
    assert [ax.get_ylabel() for ax in axes] == [
        "Euler angles [deg]",
        "body rates [rad/s]",
        "position [m]",
        "velocity (world) [m/s]",
    ]
    assert axes[-1].get_xlabel() == "time [s]"
    for ax in axes:
        assert _event_lines(ax) == EXPECTED_EVENTS
    # yaw is drawn in degrees
    (yaw_line,) = [ln for ln in axes[0].get_lines() if ln.get_label() == "yaw ψ"]
    np.testing.assert_allclose(yaw_line.get_ydata(), 20.0 * np.sin(0.3 * res.t_s), atol=1e-9)
    # positions and their reference
    labels = {ln.get_label(): ln for ln in axes[2].get_lines()}
    assert {"x", "y", "z", "x ref", "y ref", "z ref"} <= set(labels)
    np.testing.assert_array_equal(labels["z ref"].get_ydata(), np.ones(res.n_samples))
    assert labels["z ref"].get_linestyle() == "--"


def test_fig4_bounds_references_and_events():
    res = _result()
    fig = plot_fig4(res)
    axes = fig.get_axes()
    ylabels = [ax.get_ylabel() for ax in axes]
    assert ylabels == [
        "arm joint angles [deg]",
        "thrust u [N]",
        "Γ1 [N·m]",
        "Γ2 [N·m]",
        "Γ3 [N·m]",
        "load mass [kg]",
    ]
    for ax in axes:
        assert _event_lines(ax) == EXPECTED_EVENTS
    for i, ax in enumerate(axes[2:5]):
        bounds = sorted(
            float(ln.get_ydata()[0]) for ln in ax.get_lines() if ln.get_gid() == "bound"
        )
        assert bounds == pytest.approx([-BOUNDS[i], BOUNDS[i]])
    (u_bound,) = [ln for ln in axes[1].get_lines() if ln.get_gid() == "bound"]
    assert float(u_bound.get_ydata()[0]) == 11.5
    arm = {ln.get_label(): ln for ln in axes[0].get_lines()}
    np.testing.assert_allclose(arm["θ2 ref"].get_ydata()[-1], np.degrees(1.5))
    load = {ln.get_label(): ln for ln in axes[5].get_lines()}
    assert load["ml true"].get_ydata()[0] == pytest.approx(0.110)
    assert load["m̂l estimate"].get_ydata()[-1] == pytest.approx(0.1098)


def test_save_figure_writes_a_png_atomically(tmp_path):
    fig = plot_fig4(_result())
    path = save_figure(fig, tmp_path / "fig4.png")
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert [p.name for p in tmp_path.iterdir()] == ["fig4.png"]
    blocker = tmp_path / "fig4.png"
    with pytest.raises(OutputError):
        save_figure(fig, blocker / "inside.png")


def test_save_figure_failure_leaves_nothing(tmp_path, monkeypatch):
    fig = plot_fig3(_result())

    def broken(*args, **kwargs):
        raise RuntimeError("renderer crashed")

    monkeypatch.setattr(fig, "savefig", broken)
    with pytest.raises(RuntimeError, match="renderer crashed"):
        save_figure(fig, tmp_path / "fig3.png")
    assert list(tmp_path.iterdir()) == []
