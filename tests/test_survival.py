"""The survival rule (quadmanip.survival) and the stop rule's body-rate bound.

* Synthetic results fail one criterion at a time, at and just beyond each bound.
* The rate bound stops a spinning run at the same step on the compiled engine and on the
  per-component loop.
* Real flights: the paper's controller survives the paper scenario; ``yaw_last`` does not
  survive ``paper_rotor_fault`` (it spins up); ``quadmanip compare`` writes the verdict's
  columns.
"""

from __future__ import annotations

import csv
import dataclasses
import math

import numpy as np
import pytest

import quadmanip as qm
from quadmanip.cli import main
from quadmanip.errors import ParameterError
from quadmanip.results import DivergenceDiagnostic, SeriesLayout, SimulationResult
from quadmanip.scenario import Disturbance, RotorFault
from quadmanip.simulation import stop_cause
from quadmanip.survival import CRITERIA, SurvivalThresholds, survival

DT_S = 0.01
END_S = 10.0


def _hover(**changes) -> qm.Scenario:
    """A 10 s hover at the paper's set point (no waypoint, no arm move, no push)."""
    base = dict(duration_s=END_S, waypoints=(), arm_targets=(), disturbances=(),
                estimate_load=False, load_mass_estimate_initial_kg=0.110)  # fmt: skip
    base.update(changes)
    return qm.load_scenario("paper").replace(**base)


def _result(**changes) -> SimulationResult:
    """A synthetic 10 s result (100 Hz) holding the set point level and still: it survives."""
    scenario = _hover(**changes)
    layout = SeriesLayout.from_state_layout(qm.QuadManipModel.from_params().layout)
    n = round(END_S / DT_S)
    res = SimulationResult.allocate(scenario, layout, n_samples=n)
    res.t_s[:] = np.arange(n) * DT_S
    res.q[:] = 0.0
    res.q[:, layout.slice("base_position")] = scenario.pd_world_m
    res.q[:, layout.slice("base_quat_xyzw")] = (0.0, 0.0, 0.0, 1.0)
    res.v[:] = 0.0
    res.final_t_s = END_S
    return res


def _window(res) -> np.ndarray:
    return res.t_s >= END_S - 5.0 - 1e-9


def _tilt_about_x(res, mask, angle_deg) -> None:
    half = math.radians(angle_deg) / 2.0
    res.q[mask, res.layout.slice("base_quat_xyzw")] = (math.sin(half), 0.0, 0.0, math.cos(half))


def _rate(res, mask, omega) -> None:
    res.v[mask, res.layout.slice("base_angular_velocity")] = omega


def test_the_synthetic_hover_survives_and_says_what_it_recovered_to():
    verdict = survival(_result())
    assert verdict.survived and verdict.failed == "" and verdict.failures == ()
    assert verdict.detail.startswith("recovered over the last 5 s: position error ≤ 0 m")


@pytest.mark.parametrize("error_m, survives", [(0.5, True), (0.5 + 1e-6, False)])
def test_position_error_bound(error_m, survives):
    res = _result()
    res.q[_window(res), 2] += error_m
    res.q[~_window(res), 2] += 5.0  # before the window: does not count
    verdict = survival(res)
    assert verdict.survived is survives
    if not survives:
        assert verdict.failures == ("position_error",)
        assert verdict.detail.startswith("position_error 0.5 m > 0.5 m over the last 5 s")
        assert "first at t = 5 s" in verdict.detail


@pytest.mark.parametrize("tilt_deg, survives", [(15.0 - 1e-7, True), (15.0 + 1e-6, False)])
def test_tilt_bound(tilt_deg, survives):
    res = _result()
    _tilt_about_x(res, _window(res), tilt_deg)
    verdict = survival(res)
    assert verdict.survived is survives
    if not survives:
        assert verdict.failures == ("tilt",) and "tilt 15 deg > 15 deg" in verdict.detail


@pytest.mark.parametrize("n_saturated, survives", [(25, True), (26, False)])
def test_rotor_saturation_fraction(n_saturated, survives):
    res = _result()
    window = np.flatnonzero(_window(res))
    assert window.size == 500  # 5 % is 25 samples
    res.rotor_saturated[window[:n_saturated], 2] = True
    res.rotor_saturated[: window[0], :] = True  # before the window: does not count
    verdict = survival(res)
    assert verdict.survived is survives
    if not survives:
        assert verdict.failures == ("rotor_saturation",)
        assert verdict.detail.startswith("rotor_saturation 5.2 % of the samples > 5 %")


@pytest.mark.parametrize("rate_rad_s, survives", [(2.0, True), (2.0 + 1e-6, False)])
def test_body_rate_bound_counts_yaw(rate_rad_s, survives):
    res = _result()
    _rate(res, _window(res), (0.0, 0.0, rate_rad_s))
    verdict = survival(res)
    assert verdict.survived is survives
    if not survives:
        assert verdict.failures == ("body_rate",)
        assert "body_rate |ω| 2 rad/s > 2 rad/s" in verdict.detail


def test_a_growing_body_rate_is_not_steady():
    res = _result()
    t = res.t_s[_window(res)]
    _rate(res, _window(res), np.outer((t - 5.0) / 5.0 * 1.5, (1.0, 0.0, 0.0)))  # 0 → 1.5 rad/s
    verdict = survival(res)
    assert not verdict.survived and verdict.failures == ("body_rate_not_steady",)
    assert verdict.detail.startswith("body_rate not steady: |ω|")
    # within the 0.1 rad/s floor: steady
    res = _result()
    _rate(res, _window(res), np.outer((t - 5.0) / 5.0 * 0.11, (1.0, 0.0, 0.0)))
    assert survival(res).survived
    # a rate settling from 1.5 rad/s to zero is recovery, not unsteadiness
    res = _result()
    _rate(res, _window(res), np.outer((10.0 - t) / 5.0 * 1.5, (1.0, 0.0, 0.0)))
    assert survival(res).survived
    # but a declared spin that slows down by more than 5 % is not steady
    res = _result()
    _rate(res, _window(res), np.outer(20.0 - (t - 5.0), (0.0, 0.0, 1.0)))  # 20 → 15 rad/s
    verdict = survival(res, spins=True)
    assert verdict.failed == "spin_rate_not_steady" and "(-2" in verdict.detail


@pytest.mark.parametrize("last_rad_s, survives", [(21.0, True), (21.1, False)])
def test_a_declared_spin_must_be_steady_within_5_percent(last_rad_s, survives):
    res = _result()
    window = _window(res)
    _rate(res, window, (0.0, 0.0, -20.0))
    _rate(res, res.t_s >= END_S - 2.0, (0.0, 0.0, -last_rad_s))
    verdict = survival(res, spins=True)
    assert verdict.survived is survives, verdict
    if not survives:
        assert verdict.failures == ("spin_rate_not_steady",)
        assert verdict.detail.startswith("spin_rate not steady: |ω_z| 20 → 21.1 rad/s (+5.5 %)")
    # undeclared, the same spin breaks the body-rate bound
    assert survival(res, spins=False).failed == "body_rate"


def test_a_spin_that_doubles_fails_and_roll_pitch_rates_stay_bounded():
    res = _result()
    _rate(res, _window(res), (0.0, 0.0, -18.0))
    _rate(res, res.t_s >= END_S - 2.5, (0.0, 0.0, -36.8))
    verdict = survival(res, spins=True)
    assert verdict.failed == "spin_rate_not_steady"
    assert "|ω_z| 18 → 36.8 rad/s (+104 %)" in verdict.detail
    res = _result()
    _rate(res, _window(res), (2.5, 0.0, 25.0))  # steady spin, but 2.5 rad/s of roll rate
    verdict = survival(res, spins=True)
    assert verdict.failures == ("body_rate",) and "|(ω_x, ω_y)| 2.5 rad/s > 2" in verdict.detail


def test_a_variant_declares_its_spin_in_the_registry(monkeypatch):
    from quadmanip.controllers import VARIANTS

    res = _result(controller="yaw_last")
    _rate(res, _window(res), (0.0, 0.0, 25.0))
    assert survival(res).failed == "body_rate"  # no registered variant spins
    monkeypatch.setitem(VARIANTS, "yaw_last", dataclasses.replace(VARIANTS["yaw_last"],
                                                                  spins=True))  # fmt: skip
    assert survival(res).survived


def test_the_first_failed_criterion_is_named_and_all_are_listed():
    res = _result()
    res.q[_window(res), 0] += 1.64
    _tilt_about_x(res, _window(res), 20.0)
    verdict = survival(res)
    assert verdict.failed == "position_error" and verdict.failures == ("position_error", "tilt")
    assert verdict.detail.startswith("position_error 1.64 m > 0.5 m over the last 5 s")
    assert set(verdict.failures) <= set(CRITERIA)


def test_a_stopped_run_fails_with_its_stop_and_a_short_run_with_its_length():
    res = _result()
    res.diagnostic = DivergenceDiagnostic(
        20.5, "tilt 93 deg > max_tilt_deg = 90 at t = 20.5 s", res.q[0], res.v[0]
    )
    verdict = survival(res)
    assert verdict.failed == "stopped"
    assert verdict.detail == "stopped: tilt 93 deg > max_tilt_deg = 90 at t = 20.5 s"
    res = _result().truncated(300)
    res.final_t_s = 3.0
    verdict = survival(res)
    assert verdict.failed == "short_run" and "ends at 3 s" in verdict.detail


def test_thresholds_are_overridable_and_checked():
    res = _result()
    res.q[_window(res), 2] += 0.7
    assert survival(res).failed == "position_error"
    assert survival(res, SurvivalThresholds(max_position_error_m=1.0)).survived
    for bad, match in [
        (dict(window_s=0.0), "window_s = 0.0"),
        (dict(max_tilt_deg=math.nan), "max_tilt_deg = nan"),
        (dict(max_rotor_saturated_fraction=1.5), "fraction in \\[0, 1\\]"),
        (dict(steady_average_s=3.0), "at most half of window_s"),
    ]:
        with pytest.raises(ParameterError, match=match):
            SurvivalThresholds(**bad)
    with pytest.raises(ParameterError, match="SurvivalThresholds or None"):
        survival(res, thresholds=0.5)


# ----------------------------------------------------------------- the stop rule's rate bound
def test_stop_cause_bounds_the_body_rate_including_yaw():
    sc = _hover()
    res = _result()
    q, v = res.q[0].copy(), res.v[0].copy()
    ang = res.layout.slice("base_angular_velocity")
    v[ang] = (0.0, 0.0, 30.0)
    assert sc.max_body_rate_rad_s == 30.0
    assert stop_cause(sc, res.layout, 1.0, q, v, sc.pd_world_m) is None
    v[ang] = (0.0, 0.0, -30.001)
    cause = stop_cause(sc, res.layout, 1.0, q, v, sc.pd_world_m)
    assert cause.startswith("body rate |ω| 30.001 rad/s (ω_z -30.001) > max_body_rate_rad_s = 30")
    with pytest.raises(qm.ScenarioError, match="max_body_rate_rad_s"):
        _hover(max_body_rate_rad_s=0.0)


def _yaw_kick() -> qm.Scenario:
    """A 20 N force couple about z (0.4 m apart) for 0.05 s at 1 s: the vehicle spins up
    past the default 30 rad/s bound, level."""
    couple = (Disturbance((0.0, 20.0, 0.0), 1.0, 0.05, "base_link", (0.2, 0.0, 0.0)),
              Disturbance((0.0, -20.0, 0.0), 1.0, 0.05, "base_link", (-0.2, 0.0, 0.0)))  # fmt: skip
    return _hover(duration_s=2.0, disturbances=couple)


def _rotor_loss() -> qm.Scenario:
    """Rotor 1 at 30 % from 1 s with a 3 rad/s rate bound (on the batched compiled step)."""
    return _hover(duration_s=2.0, max_body_rate_rad_s=3.0,
                  rotor_faults=(RotorFault(time_s=1.0, rotor=1, thrust_factor=0.3),))  # fmt: skip


@pytest.mark.parametrize("make", [_yaw_kick, _rotor_loss])
def test_the_rate_bound_stops_both_paths_at_the_same_step(make):
    sc = make()
    fused = qm.simulate(sc)
    split = qm.simulate(sc, loop=qm.build_closed_loop(sc))
    for res in (fused, split):
        assert res.diagnostic is not None and res.diagnostic.cause.startswith("body rate |ω|")
        assert survival(res).failed == "stopped"
    assert fused.diagnostic.time_s == split.diagnostic.time_s < 1.1
    assert fused.diagnostic.cause == split.diagnostic.cause
    assert fused.n_samples == split.n_samples
    if make is _yaw_kick:  # a spin about z, not a tumble
        assert abs(fused.angular_velocity_body_rad_s()[-1, 2]) > 29.0
        assert fused.tilt_deg().max() < 1.0


# ------------------------------------------------------------------------- real flights
def test_the_paper_controller_survives_the_paper_scenario():
    res = qm.simulate("paper")
    verdict = survival(res)
    assert verdict.survived, verdict


@pytest.mark.slow
def test_yaw_last_does_not_survive_the_rotor_fault():
    """It used to count as surviving: its run ended at 40 s, spinning up. Without air (and
    without a ground, the world it was judged in), from 20 s the applied yaw torque stays
    negative and |ω_z| grows without limit until the stop
    rule's rate bound (30 rad/s) ends the run (at 35.3 s). In air (the scenario's literature
    aerodynamics) the yaw damping holds the spin at a few rad/s, but it never settles: the
    run is not stopped and still does not survive."""
    sc = qm.load_scenario("paper_rotor_fault").replace(controller="yaw_last", record_every=10)
    assert sc.duration_s == 50.0 and sc.aero.enabled
    # the world it was judged in: no air, and no ground (it sinks 1.6 m in the 25 s swing)
    still = sc.replace(aero=qm.scenario.Aerodynamics(),
                       ground=qm.scenario.Ground(enabled=False))
    res = qm.simulate(still)
    verdict = survival(res)
    assert not verdict.survived and verdict.failed == "stopped", verdict
    assert "body rate" in verdict.detail
    # on the trajectory: the spin grows through the last 10 s before the stop
    wz = res.angular_velocity_body_rad_s()[:, 2]
    t = res.t_s
    assert 30.0 < res.diagnostic.time_s < 45.0  # after the 30 s push, before the window
    at = [abs(wz[np.searchsorted(t, ts)]) for ts in (22.0, 26.0, 30.0, 34.0)]
    assert at == sorted(at) and at[0] > 1.0 and abs(wz[-1]) > 29.0  # it only speeds up
    assert np.all(wz[t >= 22.0] < 0.0)  # one way round
    # in air: not stopped, spinning at a few rad/s in its last 5 s, not a survivor
    res = qm.simulate(sc)
    verdict = survival(res)
    assert res.diagnostic is None and not verdict.survived, verdict
    wz = res.angular_velocity_body_rad_s()[:, 2]
    last = res.t_s >= res.t_s[-1] - 5.0
    assert 1.0 < np.abs(wz[last]).max() < 10.0


HOVER = """
base = "paper"
name = "{name}"
duration_s = 6.0
record_every = 10
estimate_load = false
load_mass_estimate_initial_kg = 0.110
disturbances = []
arm_targets = []
waypoints = [{waypoints}]
"""


def test_compare_csv_gives_the_criterion_that_failed(tmp_path, capsys):
    ok = tmp_path / "hover_ok.toml"
    ok.write_text(HOVER.format(name="hover_ok", waypoints=""))
    far = tmp_path / "hover_far.toml"  # a 3 m step at 5.5 s: not back within 0.5 m by 6 s
    far.write_text(HOVER.format(
        name="hover_far", waypoints="{time_s = 5.5, position_world_m = [3.0, 0.0, 1.0]}"))
    out = tmp_path / "cmp"
    assert main(["compare", str(ok), str(far), "--out", str(out), "--variants", "paper",
                 "--workers", "1", "--no-progress"]) == 0  # fmt: skip
    capsys.readouterr()
    with open(out / "compare.csv") as fh:
        rows = {r["scenario"]: r for r in csv.DictReader(fh)}
    assert list(rows["hover_ok"])[2:5] == ["survived", "survival_failed", "survival_detail"]
    assert rows["hover_ok"]["survived"] == "true" and rows["hover_ok"]["survival_failed"] == ""
    assert rows["hover_ok"]["survival_detail"].startswith("recovered over the last 5 s")
    far_row = rows["hover_far"]
    assert far_row["survived"] == "false" and far_row["survival_failed"] == "position_error"
    assert far_row["diagnostic"] == ""  # not stopped: the rule's window caught it
    assert far_row["survival_detail"].startswith("position_error ")
    assert "> 0.5 m over the last 5 s" in far_row["survival_detail"]
    assert "position_error" in (out / "compare.md").read_text()
