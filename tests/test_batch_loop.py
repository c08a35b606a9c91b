"""The batched closed loop: every vehicle of a mixed batch equals the same scenario run alone
with quadmanip.simulate, to 1e-9 (loads, gains, pushes, a rotor fault, a load drop, the
estimator's switch, an arm move, a diverging vehicle)."""

from __future__ import annotations

import numpy as np
import pytest

import quadmanip as qm
from quadmanip.batch import simulate_batch
from quadmanip.results import SERIES
from quadmanip.scenario import (
    ArmTarget,
    Disturbance,
    InitialState,
    LoadMassChange,
    MeasurementNoise,
    PositionWaypoint,
    RotorFault,
)

DURATION_S = 2.0


def _mixed_batch():
    paper = qm.load_scenario("paper")
    base = paper.replace(
        duration_s=DURATION_S,
        record_every=5,
        estimator_window_start_s=0.6,
        estimator_window_end_s=1.0,
        switch_time_s=1.0,
        arm_targets=(ArmTarget(1.2, (0.0, 0.8, 0.8)),),
        disturbances=(),
    )
    hover = dict(
        initial=InitialState(position_world_m=(0.0, 0.0, 1.0), quat_wxyz=(1.0, 0.0, 0.0, 0.0)),
        estimate_load=False,
        load_mass_estimate_initial_kg=0.11,
    )
    tilted = (0.9, 0.3, -0.2, 0.2449489742783178)
    scenarios = [
        base,
        base.replace(load_mass_true_kg=0.05),
        base.replace(disturbances=(Disturbance(force_world_N=(1.0, 0.5, 0.0), start_s=1.4,
                                               duration_s=0.1, frame="end_effector"),)),
        base.replace(rotor_faults=(RotorFault(time_s=0.8, rotor=2, thrust_factor=0.6),)),
        base.replace(load_mass_changes=(LoadMassChange(time_s=1.3, mass_kg=0.0),)),
        base.replace(waypoints=(PositionWaypoint(1.5, (0.3, 0.0, 1.0), 0.2),), record_every=3),
        base.replace(**{**hover, "initial": InitialState(position_world_m=(0.0, 0.0, 1.0),
                     quat_wxyz=tilted, angular_velocity_body_rad_s=(0.5, -0.3, 0.2))}),
        base.replace(**{**hover, "initial": InitialState(
            position_world_m=(0.0, 0.0, 1.0), quat_wxyz=(0.6, 0.8, 0.0, 0.0))}),  # diverges
        base.replace(duration_s=1.5, allocation="attitude_first", load_mass_true_kg=0.08),
    ]  # fmt: skip
    stiff = qm.ControllerConfig(attitude=qm.AttitudeGains(lambda_=(0.02, 0.02, 0.025),
                                                           rho=(2.5, 2.5, 2.0)))  # fmt: skip
    configs = [qm.ControllerConfig()] * len(scenarios)
    configs[1] = stiff
    configs[6] = stiff
    return scenarios, configs


@pytest.fixture(scope="module")
def runs():
    scenarios, configs = _mixed_batch()
    batch = simulate_batch(scenarios, configs)
    alone = [qm.simulate(s, config=c) for s, c in zip(scenarios, configs, strict=True)]
    return scenarios, batch, alone


def test_every_vehicle_equals_its_single_run(runs):
    scenarios, batch, alone = runs
    worst = 0.0
    for i, (b, a) in enumerate(zip(batch, alone, strict=True)):
        assert b.n_samples == a.n_samples, i
        assert np.array_equal(b.t_s, a.t_s), i
        for name in ("q", "v") + tuple(s.name for s in SERIES):
            x, y = getattr(b, name), getattr(a, name)
            if x.dtype == bool:
                assert np.array_equal(x, y), (i, name)
            else:
                # 1e-9 relative to the series' scale (rotor speeds are ~600 rad/s)
                assert np.array_equal(np.isnan(x), np.isnan(y)), (i, name)  # NaN: none yet
                both = np.isnan(x) & np.isnan(y)
                err = float(np.max(np.where(both, 0.0, np.abs(x - y)), initial=0.0))
                err /= max(1.0, float(np.nanmax(np.abs(y), initial=0.0)))
                assert err <= 1e-9, (i, name, err)
                worst = max(worst, err)
        scale = max(1.0, float(np.max(np.abs(a.final_q))))
        assert np.max(np.abs(b.final_q - a.final_q)) <= 1e-9 * scale, i
        assert b.final_t_s == a.final_t_s, i
        assert (b.diagnostic is None) == (a.diagnostic is None), i
        if a.diagnostic is not None:
            assert b.diagnostic.time_s == a.diagnostic.time_s and b.diagnostic.cause == (
                a.diagnostic.cause
            ), i
    print(f"\nbatch vs simulate, 9 mixed flights of up to {DURATION_S} s: {worst:.1e}")


def test_the_batch_is_mixed_and_the_events_happened(runs):
    """The test can fail: the vehicles really differ (events changed their flights)."""
    scenarios, batch, alone = runs
    assert batch[7].diagnostic is not None and batch[7].n_samples < 3  # stopped at once
    stopped = {k: r.diagnostic.cause for k, r in enumerate(batch) if r.diagnostic is not None}
    assert set(stopped) == {3, 7}, stopped  # the rotor fault tumbles it (README, faults)
    assert batch[0].load_mass_estimate_kg[-1] > 0.05  # the estimate was switched in
    assert batch[4].load_mass_true_kg[-1] == 0.0 and batch[4].load_mass_true_kg[0] == 0.11
    assert batch[8].n_samples == scenarios[8].n_samples  # a shorter flight ended on its own
    ends = np.array([r.q[-1, 0] for r in batch[:7]])
    assert np.ptp(ends) > 1e-3
    assert (
        np.any(batch[3].rotor_saturated) or np.max(np.abs(batch[3].q[-1] - batch[0].q[-1])) > 1e-3
    )


def test_scenarios_the_engine_does_not_batch_fly_alone_and_bad_ones_are_refused_first():
    paper = qm.load_scenario("paper").replace(duration_s=0.2, estimate_load=False,
                                              arm_targets=(), disturbances=())
    noisy = paper.replace(noise=MeasurementNoise(attitude_std_rad=0.01))
    bench = paper.replace(plant="pivot", pd_world_m=(0.0, 0.0, 0.0))
    coupled = bench.replace(name="coupled", controller="dynamic_coupling")
    coarse = paper.replace(dt_s=0.002)
    flights = [paper, noisy, bench, coarse, coupled]
    batch = simulate_batch(flights)
    for scenario, result in zip(flights, batch, strict=True):
        alone = qm.simulate(scenario)
        assert np.array_equal(result.q, alone.q) and np.array_equal(result.t_s, alone.t_s)
    assert not np.array_equal(batch[0].q, batch[1].q[: batch[0].n_samples])  # the noise flew
    assert batch[2].q.shape[1] != batch[0].q.shape[1]  # the bench flew its own plant
    with pytest.raises(qm.ScenarioError, match="one per scenario"):
        simulate_batch([paper, paper], [qm.ControllerConfig()])
    with pytest.raises(qm.ScenarioError, match="outside the load range"):
        simulate_batch([paper, paper.replace(load_mass_true_kg=0.3)])
    with pytest.raises(qm.ScenarioError, match="non-empty sequence"):
        simulate_batch(None)
    with pytest.raises(qm.ScenarioError, match="non-empty sequence"):
        simulate_batch([])
    with pytest.raises(qm.ParameterError, match="n_threads"):
        simulate_batch([paper], n_threads=10**6)
