"""Load scenarios whose truth is not a bound of the certified load range, and the error of
the estimate measured from the estimator's value before its clip.

The shipped scenarios of 0.110 kg fly the upper bound of the certified range [0, 0.11] kg,
where an estimate clipped to the range cannot be told from a right one. The scenarios
``paper_load_050``, ``paper_load_090``, ``paper_load_drop_090_050`` and
``paper_load_grasp_050_090`` carry loads on neither bound; here the window estimate is
checked against them, the online estimate (unclipped) is checked to follow a drop and a grasp
between them, and an estimate held on its clip is checked to be reported with its true error.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import quadmanip as qm
from quadmanip.compare import run_variant
from quadmanip.control.certifier import certify_gains
from quadmanip.scenario import Disturbance

NEW = ("paper_load_050", "paper_load_090", "paper_load_drop_090_050", "paper_load_grasp_050_090")
WINDOW_TOLERANCE_KG = 1.5e-3
"""Window estimate against the true load: measured +0.52 g at 0.05 kg and +0.96 g at 0.09 kg
(in air, the paper's window [6, 10) s)."""


def _loads(sc):
    return [sc.load_mass_true_kg, *(c.mass_kg for c in sc.load_mass_changes)]


def test_the_new_scenarios_fly_loads_inside_the_certified_range_and_on_neither_bound():
    lo, hi = qm.ControllerConfig().certified_load_range_kg
    assert certify_gains(qm.QuadManipModel.from_params(), load_mass_range_kg=(lo, hi)).passed
    for name in NEW:
        sc = qm.load_scenario(name)
        assert sc.duration_s >= 30.0 + 20.0  # 20 s after the paper timeline's last event
        assert sc.aero == qm.load_scenario("paper_rotor_fault").aero
        for m in _loads(sc):
            assert lo < m < hi, (name, m)
            assert min(abs(m - lo), abs(m - hi)) >= 0.02, (name, m)  # 20 g from either bound
    assert {round(m, 3) for name in NEW for m in _loads(qm.load_scenario(name))} == {0.05, 0.09}


@pytest.mark.parametrize("name", ["paper_load_050", "paper_load_090"])
def test_the_window_estimate_converges_to_a_load_that_is_not_a_bound(name):
    sc = qm.load_scenario(name).replace(duration_s=10.5, arm_targets=(), disturbances=(),
                                        record_every=10)
    result = qm.simulate(sc)
    true = sc.load_mass_true_kg
    used = result.load_mass_estimate_kg
    unclipped = result.load_mass_estimate_unclipped_kg
    after = result.t_s > sc.switch_time_s + 0.01
    # before its release the window estimator has no estimate to report
    assert np.all(np.isnan(unclipped[result.t_s < sc.switch_time_s]))
    # the window estimate is not clipped here: the value used is the value estimated
    assert np.array_equal(used[after], unclipped[after])
    err = result.metrics()["load_estimate_error_kg"]
    assert err == pytest.approx(float(unclipped[-1]) - true, abs=1e-15)
    assert abs(err) <= WINDOW_TOLERANCE_KG, err
    assert abs(err) > 1e-5  # a measured error, not a value pinned to the truth


@pytest.mark.parametrize(
    ("name", "after_kg"),
    [("paper_load_drop_090_050", 0.05), ("paper_load_grasp_050_090", 0.09)],
)
def test_the_online_unclipped_estimate_follows_a_drop_and_a_grasp_between_the_loads(
    name, after_kg
):
    """disturbance_observer (online estimate) rides out both changes at 22 s; its unclipped
    estimate is within 4.5 g (5 % of 0.09 kg) of the new load within 1 s and stays within
    it until the next arm move (25 s), within 2 g over its last second. Measured: within
    4.5 g after 0.54 s (grasp) and 0.55 s (drop), within 2 g after 0.86 s and 0.80 s."""
    sc = qm.load_scenario(name).replace(controller="disturbance_observer", duration_s=25.0,
                                        disturbances=(), record_every=10)  # fmt: skip
    result = qm.simulate(sc)
    assert result.diagnostic is None
    t, unclipped = result.t_s, result.load_mass_estimate_unclipped_kg
    before = (t >= 20.5) & (t < 22.0)  # the old load, held (the arm settled after 20 s)
    old = sc.load_mass_true_kg
    assert np.max(np.abs(unclipped[before] - old)) <= 4.5e-3
    settled = (t >= 24.0) & (t < 25.0)
    assert np.max(np.abs(unclipped[settled] - after_kg)) <= 2e-3
    late = np.flatnonzero((np.abs(unclipped - after_kg) > 4.5e-3) & (t >= 22.0))
    settle_s = float(t[late[-1] + 1]) - 22.0 if late.size else 0.0
    assert settle_s <= 1.0, settle_s
    assert settle_s > 0.1  # it moved: a 40 g change is not followed in one step


def _held_on_the_clip(clip_kg):
    """paper_load_090 in hover with the online estimator, and a downward force of 0.3 N on
    the base from 11 s: the estimator reads the force as mass (+30.6 g)."""
    push = Disturbance((0.0, 0.0, -0.3), 11.0, 3.0, "base_link", (0.0, 0.0, 0.0))
    sc = qm.load_scenario("paper_load_090").replace(
        controller="online_estimation", duration_s=14.0, arm_targets=(), disturbances=(push,),
        record_every=10)  # fmt: skip
    config = qm.ControllerConfig(certified_load_range_kg=(0.0, clip_kg))
    return sc, qm.simulate(sc, config=config)


def test_an_estimate_held_on_its_clip_at_the_truth_is_reported_with_its_true_error():
    # the clip at the true load: the estimate the controller uses is the truth...
    sc, result = _held_on_the_clip(0.09)
    true = sc.load_mass_true_kg
    assert result.diagnostic is None
    assert result.load_mass_estimate_kg[-1] == true
    # ...and an error taken from it would be 0; the estimate before the clip is 30 g off
    expected = 0.3 / 9.81
    m = result.metrics()
    assert m["load_mass_estimate_kg"] - true == 0.0
    assert m["load_estimate_error_kg"] == pytest.approx(expected, abs=2e-3)
    assert m["load_mass_estimate_unclipped_kg"] == pytest.approx(true + expected, abs=2e-3)
    measured = result.load_estimate_measured_kg()
    assert measured[-1] == result.load_mass_estimate_unclipped_kg[-1]
    # before the force, the fit is the truth (the clip did not bind)
    hover = (result.t_s > 5.0) & (result.t_s < 11.0)
    assert np.max(np.abs(measured[hover] - true)) < 5e-4


def test_the_comparison_reports_the_error_before_the_clip_not_the_clip():
    # the default certified range [0, 0.11] kg: the estimate used sits on 0.11 kg, 20 g above
    # the truth; the comparison reports the estimator's 30.6 g
    push = Disturbance((0.0, 0.0, -0.3), 11.0, 3.0, "base_link", (0.0, 0.0, 0.0))
    sc = qm.load_scenario("paper_load_090").replace(
        duration_s=14.0, arm_targets=(), disturbances=(push,), record_every=10)  # fmt: skip
    run = run_variant(sc, "online_estimation")
    assert run.load_estimate_kg[-1] == 0.11
    assert run.row["load_estimate_error_kg"] == pytest.approx(0.3 / 9.81, abs=2e-3)
    assert run.row["estimate_settling_time_s"] is None  # 30 g off at the end: never settled


def test_an_estimator_that_does_not_say_leaves_the_unclipped_series_nan():
    class Fixed:
        def initial_state(self):
            return None

        def update(self, state, t_s, thrust_N, measurement):
            return None

        def estimate(self, state):
            return 0.1

    sc = qm.load_scenario("paper").replace(duration_s=0.2, estimate_load=False, arm_targets=(),
                                           disturbances=())
    loop = qm.build_closed_loop(sc)
    loop.estimator = Fixed()
    result = qm.simulate(sc, loop=loop)
    assert np.all(np.isnan(result.load_mass_estimate_unclipped_kg))
    assert result.all_finite()
    # the error is then measured from the estimate used
    assert result.metrics()["load_estimate_error_kg"] == pytest.approx(0.1 - 0.110)
    assert result.metrics()["load_mass_estimate_unclipped_kg"] is None
    assert math.isfinite(result.load_estimate_measured_kg()[-1])
