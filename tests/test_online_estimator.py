"""The online load estimator: tracks a load change within 5 % in under 2 s, releases few
estimates, and, in the closed loop, follows a load dropped and grasped mid-flight."""

from __future__ import annotations

import numpy as np
import pytest

import quadmanip as qm
from quadmanip.errors import ParameterError
from quadmanip.estimation import OnlineLoadEstimator
from quadmanip.interfaces import Measurement
from quadmanip.scenario import InitialState, LoadMassChange, load_scenario

M0, G = 0.68, 9.81


def _fly_vertical(masses_kg, dt=1e-3, duration=8.0, t_change=4.0, tilt_rad=0.0):
    """1-D vertical flight under a PD thrust law with the true total mass stepping at
    ``t_change``; returns times, the released estimates and the final state."""
    est = OnlineLoadEstimator(M0, G)
    state = est.initial_state()
    z = vz = 0.0
    c = np.cos(tilt_rad)
    quat = np.array([np.cos(tilt_rad / 2), np.sin(tilt_rad / 2), 0.0, 0.0])
    times, released = [], []
    for k in range(int(duration / dt)):
        t = k * dt
        m = masses_kg[0] if t < t_change else masses_kg[1]
        # thrust of a controller that knows only m0, plus a PD on height (and a wiggle)
        u = (M0 * (G - 4.0 * (z - 1.0) - 3.0 * vz) + 0.3 * np.sin(3.0 * t)) / c
        meas = Measurement(
            np.array([0, 0, z]), np.array([0, 0, vz]), quat, np.zeros(3), np.zeros(3), np.zeros(3)
        )
        state = est.update(state, t, u, meas)
        az = u * c / m - G
        vz += dt * az
        z += dt * vz
        times.append(t)
        released.append(est.estimate(state))
    return np.array(times), released, state


def _settle_time(times, values, truth, tol, t_from):
    vals = np.array([np.nan if v is None else v for v in values])
    bad = np.flatnonzero((np.abs(vals - truth) > tol) | np.isnan(vals))
    bad = bad[times[bad] >= t_from]
    return (times[bad[-1] + 1] if bad.size else t_from) - t_from


@pytest.mark.parametrize("masses", [(0.79, 0.68), (0.68, 0.79)], ids=["drop", "grasp"])
def test_tracks_a_load_change_within_5_percent_in_under_2_s(masses):
    times, released, state = _fly_vertical(masses)
    change = abs(masses[1] - masses[0])
    t_settle = _settle_time(times, released, masses[1] - M0, 0.05 * change, 4.0)
    assert t_settle < 2.0, t_settle
    assert abs(released[-1] - (masses[1] - M0)) < 0.05 * change
    # before the change it had the first load
    assert abs(released[int(3.9 / 1e-3)] - (masses[0] - M0)) < 0.05 * change
    # a sensible number of hand-overs: far fewer than steps, each a change > threshold
    assert 2 <= state.handovers <= 40


def test_uses_the_vertical_thrust_component():
    """Tilted 20 deg, u (R e3)·e3 is what carries the weight: the estimate is still right."""
    times, released, _ = _fly_vertical((0.79, 0.79), tilt_rad=np.radians(20.0))
    assert abs(released[-1] - 0.11) < 0.002


def test_nothing_released_before_release_time_and_bad_settings_refused():
    times, released, _ = _fly_vertical((0.79, 0.79), duration=2.5)
    assert all(r is None for t, r in zip(times, released, strict=True) if t < 2.0)
    assert released[-1] is not None
    with pytest.raises(ParameterError, match="forgetting_time_s"):
        OnlineLoadEstimator(M0, forgetting_time_s=0.0)
    with pytest.raises(ParameterError, match="release_s"):
        OnlineLoadEstimator(M0, start_s=3.0, release_s=1.0)


@pytest.mark.parametrize("final_kg", [0.0, 0.11], ids=["drop", "grasp"])
def test_closed_loop_follows_a_load_change_mid_flight(final_kg):
    """The paper's controller with the online estimator (variant ``online_estimation``),
    hovering with the arm hanging; the load changes at 4 s; the estimate the controller uses
    is within 5 % of the change in under 2 s, and the flight stays within 0.3 m of the set
    point (the paper's z loop is slow)."""
    initial = 0.11 - final_kg
    scenario = load_scenario("paper").replace(
        name="online_change",
        controller="online_estimation",
        estimate_load=False,  # the window estimator's switch; the online one always runs
        duration_s=7.0,
        record_every=5,
        load_mass_true_kg=initial,
        initial=InitialState(position_world_m=(0.0, 0.0, 1.0)),
        arm_targets=(),
        disturbances=(),
        load_mass_changes=(LoadMassChange(4.0, final_kg),),
    )
    result = qm.simulate(scenario)
    assert result.diagnostic is None
    t = result.t_s
    t_settle = _settle_time(t, list(result.load_mass_estimate_kg), final_kg, 0.0055, 4.0)
    assert t_settle < 2.0, t_settle
    assert np.linalg.norm(result.position_error_m()[t >= 4.0], axis=1).max() < 0.3
