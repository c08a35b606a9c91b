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


def test_vertical_thrust_component_whatever_the_tilt_axis():
    """``(R e3)·e3 = 1 − 2 (x² + y²)``: tilted 20 deg about y or about x + y, the vertical
    component of the thrust still carries exactly the weight."""
    for axis in ((0.0, 1.0, 0.0), (1.0, 1.0, 0.0)):
        tilt = qm.quaternion.from_axis_angle(np.array(axis), np.radians(20.0))
        est, states = _hover(lambda t: 0.79 * G / np.cos(np.radians(20.0)), attitude=tilt)
        assert est.estimate(states[-1]) == pytest.approx(0.11, abs=1e-6)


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


def _hover(u_of_t, dt=1e-3, duration=3.0, attitude=(1.0, 0.0, 0.0, 0.0), **settings):
    """The estimator on a vehicle at rest (v_z = 0) with the attitude ``attitude`` (level by
    default) under the thrust ``u_of_t(t)``; the states after each sample."""
    est = OnlineLoadEstimator(M0, G, **settings)
    state, states = est.initial_state(), []
    zero, level = np.zeros(3), np.asarray(attitude, dtype=float)
    for k in range(int(round(duration / dt))):
        t = k * dt
        state = est.update(state, t, u_of_t(t), Measurement(zero, zero, level, zero, zero, zero))
        states.append(state)
    return est, states


def test_rls_accumulates_information_and_contracts_the_error():
    """At rest (φ = g, y = mT g) each RLS step with forgetting β = 1 − dt/T adds φ² to the
    forgotten information, ``1/P⁺ = β/P + φ²``, and shrinks the mass error by ``β P⁺/P``
    (the weighted least-squares fit of the module docstring), at least by β since P falls."""
    dt, m_true = 1e-3, 0.79
    est, states = _hover(lambda t: m_true * G, dt=dt, duration=1.0)
    beta = 1.0 - dt / est.forgetting_time_s
    steps = [(a, b) for a, b in zip(states, states[1:], strict=False)
             if np.isfinite(a.t_last_s) and a.t_last_s >= est.start_s]
    assert len(steps) > 400
    for a, b in steps:
        assert 1.0 / b.covariance == pytest.approx(beta / a.covariance + G * G, rel=1e-12)
        if abs(a.total_mass_kg - m_true) > 1e-9:
            ratio = (b.total_mass_kg - m_true) / (a.total_mass_kg - m_true)
            assert ratio == pytest.approx(beta * b.covariance / a.covariance, rel=1e-6)
            assert 0.0 < ratio <= beta


def test_first_sample_is_taken_at_start_s():
    """Nothing changes before ``start_s``; the sample AT ``start_s`` is the first one (it
    starts the filters at the signals)."""
    _, states = _hover(lambda t: M0 * G, dt=0.25, duration=1.0)  # t = 0, 0.25, 0.5, 0.75
    assert [s.t_last_s for s in states[:2]] == [-np.inf, -np.inf]
    assert states[2].t_last_s == 0.5 and states[2].thrust_filtered_N == M0 * G


def test_handovers_come_every_min_interval_while_the_estimate_moves():
    """While the load estimate keeps changing by more than the threshold, an estimate is
    released on the first sample at least ``min_interval_s`` after the last one: on sampled
    times ``k dt``, exactly every ``min_interval_s / dt`` samples (round-off in ``k dt`` does
    not delay a hand-over by one sample)."""
    dt = 1e-3
    _, states = _hover(lambda t: (M0 + 0.05 + 0.1 * t) * G, dt=dt, duration=3.0)
    times = sorted({s.released_t_s for s in states if s.released_kg is not None})
    assert times[0] == pytest.approx(2.0)
    steps = np.round(np.diff(times) / dt).astype(int)
    assert len(steps) >= 9 and np.all(steps == 100), steps


def test_filters_are_first_order_low_passes_of_time_constant_tau():
    """After a thrust step the filtered thrust rises like ``1 − e^(−t/τ)``: 63 % after τ, i.e.
    τ/dt samples of the new thrust (within the discretisation error of dt = τ/10),
    monotonically, without overshoot."""
    tau, dt = 0.05, 0.005
    u0, u1 = M0 * G, 1.2 * M0 * G
    _, states = _hover(lambda t: u0 if t < 1.0 else u1, dt=dt, duration=1.0 + tau,
                       filter_time_constant_s=tau)
    rise = [(s.thrust_filtered_N - u0) / (u1 - u0) for s in states if s.t_last_s >= 1.0]
    assert len(rise) == 10  # t = 1.0, 1.005, ..., 1.045
    assert np.all(np.diff(rise) > 0) and 0.0 < rise[-1] < 1.0
    assert rise[-1] == pytest.approx(1.0 - np.exp(-1.0), abs=0.03)


def test_forgetting_everything_fits_each_sample_alone():
    """A forgetting time not longer than the step (β = 0) keeps nothing of the past: the
    estimate is the one-sample fit y/φ and the covariance stays finite."""
    m_true = 0.79
    _, states = _hover(lambda t: m_true * G, dt=0.01, duration=1.0, forgetting_time_s=0.01)
    for s in states[60:]:
        assert s.total_mass_kg == pytest.approx(m_true, rel=1e-12)
        assert np.isfinite(s.covariance)
