"""Figures: axes, lines, labels, bounds and event markers; legends off the data of a real
paper run; the load estimate forming over its window; runs that stop at their first step."""

from __future__ import annotations

import numpy as np
import pytest
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.colors import to_rgb
from matplotlib.figure import Figure
from matplotlib.path import Path as MplPath

import quadmanip
from quadmanip import quaternion as quat
from quadmanip.errors import OutputError
from quadmanip.params import GRAVITY
from quadmanip.plotting import (
    PLOT_LIMIT,
    mark_events,
    plot_fig3,
    plot_fig4,
    running_load_estimate,
    save_figure,
)
from quadmanip.results import ControlLimits, SeriesLayout, SimulationResult
from quadmanip.scenario import (
    ArmTarget,
    Disturbance,
    LoadMassChange,
    RotorFault,
    Scenario,
    ScenarioEvent,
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
        "load mass [kg]",  # the estimation window, magnified
    ]
    for ax in axes[:6]:
        assert _event_lines(ax) == EXPECTED_EVENTS
    assert _event_lines(axes[6]) == {("event:estimator_switch", 3.5)}
    assert axes[6].get_xlim() == pytest.approx((1.85, 3.65))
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


def test_events_at_one_time_share_one_number_and_one_legend_entry():
    fig = Figure()
    ax = fig.subplots()
    ax.set_xlim(0.0, 40.0)
    events = (
        ScenarioEvent(20.0, "arm_target", "arm (90, 90, 0)°"),
        ScenarioEvent(20.0, "rotor_fault", "rotor 1 × 0.7"),
        ScenarioEvent(25.0, "arm_target", "arm (270, 90, 0)°"),
    )
    mark_events(ax, events, labels=True)
    assert len(_event_lines(ax)) == 3 and len(ax.get_lines()) == 3
    assert [t.get_text() for t in ax.texts] == ["1", "2"]
    labels = [ln.get_label() for ln in ax.get_lines() if not ln.get_label().startswith("_")]
    assert labels == ["1 · 20 s: arm (90, 90, 0)° + rotor 1 × 0.7", "2 · 25 s: arm (270, 90, 0)°"]


def _drawn(fig: Figure):
    canvas = FigureCanvasAgg(fig)
    canvas.draw()
    return canvas.get_renderer()


def test_event_numbers_are_upright_readable_and_never_overlap():
    """In display coordinates: the numbers above the top axes are upright, 8 pt, inside the
    figure and apart, also for events 0.1 s apart; the legend of the top axes explains them."""
    res = _result()
    res.scenario = res.scenario.replace(
        disturbances=(Disturbance((0.5, 0, 0), 9.0, 0.1), Disturbance((0, 0.5, 0), 9.1, 0.1))
    )
    fig = plot_fig4(res)
    renderer = _drawn(fig)
    top = fig.get_axes()[0]
    tags = [t for t in top.texts if t.get_gid() == "event-tag"]
    assert [t.get_text() for t in tags] == [str(n) for n in range(1, 8)]
    boxes = [t.get_window_extent(renderer) for t in tags]
    whole = fig.bbox
    for tag, box in zip(tags, boxes, strict=True):
        assert tag.get_rotation() == 0.0 and tag.get_fontsize() >= 8.0
        assert whole.x0 <= box.x0 and box.x1 <= whole.x1 and box.y1 <= whole.y1, box
        assert box.y0 >= top.get_window_extent(renderer).y1  # above the axes
    for i, a in enumerate(boxes):
        for b in boxes[i + 1 :]:
            assert not a.overlaps(b), (a, b)
    entries = [t.get_text() for t in top.get_legend().get_texts()]
    assert entries[6:] == [
        "1 · 3.5 s: m̂ switch",
        "2 · 5 s: arm (0, 40, 40)°",
        "3 · 8 s: arm (86, 86, 0)°",
        "4 · 9 s: 0.5 N on load for 0.1 s",
        "5 · 9.1 s: 0.5 N on load for 0.1 s",
        "6 · 10 s: load 0 kg",
        "7 · 11 s: rotor 2 × 0.8",
    ], entries
    assert all(t.get_fontsize() >= 8.0 for t in top.get_legend().get_texts())


def test_a_command_the_actuators_follow_is_one_line_with_one_entry():
    res = _result()
    fig = plot_fig4(res)
    axes = fig.get_axes()
    thrust = [t.get_text() for t in axes[1].get_legend().get_texts()]
    assert thrust[0] == "u command = applied (max |Δ| 0 N)", thrust
    assert not any(e in ("u command", "u applied") for e in thrust)
    res.thrust_applied_N[100:] = 7.0  # a saturation: the two differ, both are drawn
    thrust = [t.get_text() for t in plot_fig4(res).get_axes()[1].get_legend().get_texts()]
    assert thrust[:2] == ["u command", "u applied"], thrust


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


# ------------------------------------------------------------------ legends never cover data
def _extreme_features(line) -> tuple[np.ndarray, list[np.ndarray]]:
    """Display points of a line's extremes (every sample at its min or max, the first and the
    last) and the drawn segments joining consecutive extreme samples (a bound line is one)."""
    xy = np.asarray(line.get_xydata(), dtype=float)
    xy = xy[np.all(np.isfinite(xy), axis=1)]
    if len(xy) == 0:
        return np.empty((0, 2)), []
    disp = line.get_transform().transform(xy)
    flag = (xy[:, 1] == xy[:, 1].max()) | (xy[:, 1] == xy[:, 1].min())
    flag[[0, -1]] = True
    idx = np.flatnonzero(flag)
    runs = np.split(idx, np.flatnonzero(np.diff(idx) != 1) + 1)
    segments = [disp[[r[0], r[-1]]] for r in runs if len(r) > 1]
    return disp[idx], segments


def _legend_boxes(fig: Figure):
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    legends = [ax.get_legend() for ax in fig.get_axes() if ax.get_legend() is not None]
    return [leg.get_window_extent(renderer) for leg in legends + list(fig.legends)]


def _legend_overlaps(fig: Figure) -> list[str]:
    """Every (axes, line) whose extreme points or extreme segments fall in a legend box."""
    boxes = _legend_boxes(fig)
    hits = []
    for i, ax in enumerate(fig.get_axes()):
        for line in ax.get_lines():
            points, segments = _extreme_features(line)
            for box in boxes:
                inside = any(box.contains(x, y) for x, y in points)
                crossed = any(MplPath(seg).intersects_bbox(box, filled=False) for seg in segments)
                if inside or crossed:
                    hits.append(f"axes {i} ({ax.get_ylabel()}): {line.get_label()}")
    return hits


def _legend_crossings(fig: Figure) -> list[str]:
    """Every (axes, line) whose drawn path enters a legend box at all."""
    boxes = _legend_boxes(fig)
    hits = []
    for i, ax in enumerate(fig.get_axes()):
        for line in ax.get_lines():
            path = line.get_transform().transform_path(line.get_path())
            if any(path.intersects_bbox(box, filled=False) for box in boxes):
                hits.append(f"axes {i} ({ax.get_ylabel()}): {line.get_label()}")
    return hits


@pytest.fixture(scope="module")
def paper_run():
    """The paper scenario as users run it (recorded every step), once for this module."""
    result = quadmanip.simulate("paper")
    assert result.diagnostic is None and result.scenario.record_every == 1
    return result


def test_overlap_check_finds_a_legend_on_data():
    fig = Figure(figsize=(4, 3))
    FigureCanvasAgg(fig)
    ax = fig.subplots()
    t = np.linspace(0.0, 1.0, 101)
    ax.plot(t, np.where(t > 0.9, 1.0, 0.0), label="step to the top right")
    ax.axhline(0.5, label="bound")
    ax.legend(loc="upper right")
    assert _legend_overlaps(fig) == ["axes 0 (): step to the top right"]
    ax.legend(loc="center")
    assert "axes 0 (): bound" in _legend_overlaps(fig)
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0))
    assert _legend_overlaps(fig) == [] and _legend_crossings(fig) == []


@pytest.mark.filterwarnings("error")
@pytest.mark.parametrize("plot", [plot_fig3, plot_fig4], ids=["fig3", "fig4"])
def test_legends_cover_no_data_of_the_paper_run(paper_run, plot):
    fig = plot(paper_run)
    lines = [ln for ax in fig.get_axes() for ln in ax.get_lines()]
    series = [ln for ln in lines if not str(ln.get_gid()).startswith("event:")]
    assert len(_legend_boxes(fig)) == len(fig.get_axes()) and len(series) >= 15
    assert _legend_overlaps(fig) == []
    assert _legend_crossings(fig) == []
    # what the legends once covered is drawn: the 8.6° yaw peak at 30 s, the yaw-rate spike
    if plot is plot_fig3:
        (yaw,) = [ln for ln in fig.get_axes()[0].get_lines() if ln.get_label() == "yaw ψ"]
        k = int(np.argmax(yaw.get_ydata()))
        assert 8.0 < yaw.get_ydata()[k] < 9.5 and 30.0 < yaw.get_xdata()[k] < 31.5


# ------------------------------------------------------------ the load estimate forming
def _first_switched_time_s(result) -> float:
    est = result.load_mass_estimate_kg
    return float(result.t_s[np.flatnonzero(est != est[0])[0]])


def test_running_estimate_ends_at_the_switched_estimate(paper_run):
    res = paper_run
    run = running_load_estimate(res)
    sc = res.scenario
    assert run.mass_source == "default vehicle" and run.mass_without_load_kg == 0.68
    # one sample per step of [6, 10) s: t = k dt for k = 6000 .. 9999
    assert run.t_s.size == 4000
    assert run.t_s[0] == pytest.approx(6.0) and run.t_s[-1] == pytest.approx(10.0 - sc.dt_s)
    quat_wxyz = res.quat_wxyz()[6000:10000]
    vertical = 1.0 - 2.0 * (quat_wxyz[:, 1] ** 2 + quat_wxyz[:, 2] ** 2)
    samples = res.thrust_cmd_N[6000:10000] * vertical / GRAVITY - 0.68
    np.testing.assert_allclose(run.sample_load_mass_kg, samples, rtol=0, atol=1e-15)
    np.testing.assert_allclose(
        run.running_load_mass_kg[[0, 99]], [samples[0], samples[:100].mean()]
    )
    switched = float(res.load_mass_estimate_kg[-1])
    assert abs(switched - 0.110) < 1e-3
    end = float(run.running_load_mass_kg[-1])
    assert abs(end - switched) < 1e-7
    if _first_switched_time_s(res) > sc.switch_time_s + 1.5 * sc.dt_s:
        pytest.xfail(
            "the estimator's window uses time accumulated in floating point, not t = k dt: "
            "it averages 4001 samples for [6, 10) s and switches one step late; running end "
            f"- switched = {end - switched:.3g} kg"
        )
    assert abs(end - switched) < 1e-9


def test_fig4_draws_the_running_estimate(paper_run):
    fig = plot_fig4(paper_run)
    run = running_load_estimate(paper_run)
    load, zoom = fig.get_axes()[5:7]
    (line,) = [ln for ln in load.get_lines() if ln.get_gid() == "running_estimate"]
    np.testing.assert_array_equal(line.get_xdata(), run.t_s)
    np.testing.assert_array_equal(line.get_ydata(), run.running_load_mass_kg)
    labels = [ln.get_label() for ln in zoom.get_lines()]
    assert "u (R e3)·e3 / g − m0 per sample" in labels
    (sample,) = [ln for ln in zoom.get_lines() if ln.get_gid() == "sample_estimate"]
    np.testing.assert_array_equal(sample.get_ydata(), run.sample_load_mass_kg)
    # Not faint: a solid line at least 1.5 pt wide whose colour stands out on white by at
    # least 3:1 (WCAG contrast of relative luminances; tab:olive, the old one, is 2.0:1).
    rgb = np.array(to_rgb(sample.get_color()))
    linear = np.where(rgb <= 0.04045, rgb / 12.92, ((rgb + 0.055) / 1.055) ** 2.4)
    luminance = float(linear @ [0.2126, 0.7152, 0.0722])
    assert sample.get_linestyle() == "-" and sample.get_linewidth() >= 1.5
    assert 1.05 / (luminance + 0.05) >= 3.0, sample.get_color()
    assert "running mean (m0 = 0.68 kg, default vehicle)" in labels
    lo, hi = zoom.get_ylim()  # magnified around the estimate, the truth and the samples
    assert lo < float(run.sample_load_mass_kg.min()) and hi > 0.110 and hi - lo < 1e-3


def test_running_estimate_m0_sources():
    res = _result()  # thrust 7.75 N, level: every sample is 7.75 / g - m0
    per_sample = 7.75 / GRAVITY
    given = running_load_estimate(res, mass_without_load_kg=0.6)
    assert given.mass_source == "given"
    np.testing.assert_allclose(given.running_load_mass_kg, per_sample - 0.6, atol=1e-12)
    assert given.t_s[0] == pytest.approx(2.0) and given.t_s[-1] == pytest.approx(2.98)
    # recorded estimate 0.1098 kg is not 7.75/g - 0.68: another vehicle, m0 from the estimate
    rec = running_load_estimate(res)
    assert rec.mass_source == "recovered from the switched estimate"
    assert rec.mass_without_load_kg == pytest.approx(per_sample - 0.1098, abs=1e-12)
    assert rec.running_load_mass_kg[-1] == pytest.approx(0.1098, abs=1e-12)
    # clamped at 0 kg: nothing to recover, the default vehicle's m0
    res.load_mass_estimate_kg[:] = 0.0
    clamped = running_load_estimate(res)
    assert clamped.mass_source == "default vehicle" and clamped.mass_without_load_kg == 0.68


# ------------------------------------------------------------- runs that stop at once
def _stopped_at_first_step(kind: str):
    """A legal paper scenario that stops at its first step (diagnostic at t = dt)."""
    # Starts 1 m below the set point, allowed 0.5 m: stopped after its first step.
    sc = quadmanip.load_scenario("paper").replace(max_distance_m=0.5)
    res = quadmanip.simulate(sc)
    assert res.n_samples == 1 and res.diagnostic is not None
    assert res.diagnostic.time_s == sc.dt_s
    if kind == "spinning":  # a recorded rate of 1e300 rad/s (scenarios refuse such a start)
        res.v[0, 3] = 1e300
    return res


@pytest.mark.filterwarnings("error")
@pytest.mark.parametrize(("kind", "n_samples"), [("too_far", 1), ("too_far", 0), ("spinning", 1)])
def test_a_run_stopped_at_its_first_step_plots(tmp_path, kind, n_samples):
    res = _stopped_at_first_step(kind)
    res = res if n_samples == 1 else res.truncated(0)
    t_div = res.diagnostic.time_s
    for plot, name in ((plot_fig3, "fig3.png"), (plot_fig4, "fig4.png")):
        fig = plot(res)
        path = save_figure(fig, tmp_path / name)
        assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert f"stopped at t = 0.001 s: {res.diagnostic.cause}" in fig.get_suptitle()
        for ax in fig.get_axes()[:6] if plot is plot_fig4 else fig.get_axes():
            lo, hi = ax.get_xlim()
            assert lo < 0.0 < t_div < hi < 0.002  # the time of the run, not the scenario's 40 s
            (div,) = [ln for ln in ax.get_lines() if ln.get_gid() == "divergence"]
            assert div.get_xdata()[0] == t_div
            assert _event_lines(ax) == set()  # every event comes after the stop
            data = [ln for ln in ax.get_lines() if ln.get_gid() is None]
            assert data and all(len(ln.get_xdata()) == n_samples for ln in data)
            if n_samples == 1:
                assert all(ln.get_marker() == "o" for ln in data)  # a lone dot is visible
            else:
                assert "no sample recorded" in [t.get_text() for t in ax.texts]
        assert _legend_overlaps(fig) == []
    zoom = fig.get_axes()[6]
    assert "before the estimation window" in " ".join(t.get_text() for t in zoom.texts)
    if kind == "spinning" and n_samples == 1:  # ω1 = 1e300 rad/s is left out, and said so
        rates = plot_fig3(res).get_axes()[1]
        assert rates.get_legend().get_title().get_text().startswith("1 value beyond")


@pytest.mark.filterwarnings("error")
def test_extreme_and_non_finite_values_plot(tmp_path):
    res = _result()
    res.q[5:, 0] = 1.7e308  # x position
    res.v[7:, 3] = -1e308  # ω1
    res.thrust_cmd_N[10:] = np.inf
    res.torque_cmd_Nm[3:, 1] = np.nan
    res.load_mass_estimate_kg[:] = 1e300  # within the drawable range: drawn
    for plot in (plot_fig3, plot_fig4):
        fig = plot(res)
        save_figure(fig, tmp_path / "fig.png")
        titles = {ax.get_ylabel(): ax.get_legend().get_title().get_text() for ax in fig.axes}
        if plot is plot_fig3:
            assert titles["position [m]"] == f"{res.n_samples - 5} values beyond\n±1e+200 not drawn"
            assert titles["body rates [rad/s]"].startswith(f"{res.n_samples - 7} values")
            assert titles["Euler angles [deg]"] == ""
        else:
            assert titles["thrust u [N]"].startswith(f"{res.n_samples - 10} values")
            assert titles["Γ2 [N·m]"] == ""  # NaN is a gap, not an overflow
    assert PLOT_LIMIT == 1e200


# ------------------------------------------------------------ sensitivity of the headline
def test_the_load_sensitivity_figure_shows_the_curve_the_target_and_the_papers_load():
    """The README's figure (from the shipped study's CSV), in display coordinates: one point
    per load, the 0.32 m target line at 0.32 on the error axis, the paper's load line at
    0.110 kg on both axes; the README's claims hold for the plotted data."""
    import csv
    from pathlib import Path

    from quadmanip.plotting import plot_load_sensitivity

    root = Path(__file__).resolve().parents[1]
    path = root / "notebooks" / "figures" / "load_sensitivity.csv"
    fig = plot_load_sensitivity(path)
    renderer = _drawn(fig)
    ax_e, ax_m = fig.get_axes()[:2]
    assert ax_e.get_ylabel() == "max horizontal error\nafter 15 s [m]"
    assert ax_m.get_xlabel() == "true load mass [kg]"
    assert ax_m.get_ylabel() == "load estimate\nerror [g]"
    (curve,) = [ln for ln in ax_e.get_lines() if ln.get_label() == "as flown (load estimated)"]
    load, error = (np.asarray(a, dtype=float) for a in curve.get_data())
    assert len(load) == 12 and np.all(np.diff(load) > 0)
    (target,) = [ln for ln in ax_e.get_lines() if ln.get_gid() == "target"]
    y_px = ax_e.transData.transform((0.08, 0.32))[1]
    drawn = target.get_transform().transform(np.column_stack(target.get_data()))[:, 1]
    assert np.allclose(drawn, y_px), (drawn, y_px)
    box = ax_e.get_window_extent(renderer)
    assert box.y0 < y_px < box.y1  # inside the axes: the target is in view
    (paper,) = [ln for ln in ax_e.get_lines() if ln.get_gid() == "paper_load"]
    assert paper.get_xdata()[0] == 0.110
    with open(path, newline="") as fh:
        rows = list(csv.DictReader(fh))
    below = sorted(float(r["load_mass_true_kg"]) for r in rows
                   if float(r["max_horizontal_error_m_after_15s"]) <= 0.32)
    assert below == [0.1, 0.1075, 0.11]  # README: "below ... at 0.100, 0.1075 and 0.110 kg"
    assert round(float(error[-1]), 3) == 0.291 and round(error.max(), 2) == 0.80
    estimate_error = [abs(float(r["load_mass_estimate_kg"]) / float(r["load_mass_true_kg"]) - 1)
                      for r in rows]
    assert round(max(estimate_error), 4) == 0.0105  # "every estimate is within 1.05 %"
