"""The engine stepped by hand (:class:`quadmanip.engine.Session`): the same trajectories as
:func:`quadmanip.engine.fly` to the bit, its clock, its state between steps, vehicles that end
or stop on the way, and a session that is over.

The batch is test_batch_loop's mixed batch (loads, a push, a rotor fault, a load change, a
waypoint, tilted and diverging starts, a shorter horizon) with sensor noise and the
semi-implicit Euler integrator added, and a vehicle of a Python controller beside them
(quadmanip's own controller objects in a loop).
"""

from __future__ import annotations

import numpy as np
import pytest

import quadmanip as qm
from quadmanip import engine
from quadmanip.engine import Session, build_vehicles
from quadmanip.series import SERIES
from quadmanip.simulation import build_closed_loop, loop_vehicles


def _batch():
    from test_engine import _mixed

    return _mixed(1)


def _short(duration_s: float, **changes):
    """The paper scenario, ``duration_s`` long, load known, no push and no arm move."""
    paper = qm.load_scenario("paper")
    return paper.replace(duration_s=duration_s, estimate_load=False,
                         load_mass_estimate_initial_kg=paper.load_mass_true_kg,
                         disturbances=(), arm_targets=(), **changes)


def _vehicles(scenarios, configs, params, with_components: bool):
    builder = engine.VehicleBuilder(params)
    vehicles = builder.build(scenarios, configs)
    if with_components:  # a vehicle of a Python controller, flown beside the compiled ones
        sc = scenarios[0]
        vehicles += loop_vehicles(builder, [sc], [build_closed_loop(sc, params, configs[0])],
                                  [configs[0]])
    return vehicles


def _assert_same(a, b) -> None:
    assert a.n_samples == b.n_samples
    for name in ("t_s", "q", "v", *(spec.name for spec in SERIES)):
        x, y = getattr(a, name), getattr(b, name)
        assert np.array_equal(x, y, equal_nan=True), name
    assert np.array_equal(a.final_q, b.final_q) and np.array_equal(a.final_v, b.final_v)
    assert (a.diagnostic is None) == (b.diagnostic is None)
    if a.diagnostic is not None:
        assert a.diagnostic.cause == b.diagnostic.cause
        assert a.diagnostic.time_s == b.diagnostic.time_s


@pytest.mark.slow
@pytest.mark.parametrize("with_components", [False, True])
def test_stepping_by_hand_gives_the_trajectories_of_fly_to_the_bit(with_components):
    scenarios, configs = _batch()
    params = qm.VehicleParams()
    flown = _vehicles(scenarios, configs, params, with_components)
    engine.fly(flown)
    stepped = _vehicles(scenarios, configs, params, with_components)
    session = Session(stepped)
    dt = scenarios[0].dt_s
    steps = 0
    while True:
        assert session.k == steps and session.t_s == steps * dt
        more = session.step()
        steps += 1
        if not more:
            break
    assert session.done and session.active == []
    assert steps == max(sc.n_steps for sc in scenarios)
    session.close()
    stopped = 0
    for a, b in zip(flown, stepped, strict=True):
        _assert_same(a.result(0.0), b.result(0.0))
        stopped += a.result(0.0).diagnostic is not None
    assert stopped >= 1  # the diverging start stopped on the way, in both


def test_the_state_between_steps_is_the_state_the_next_step_records():
    sc = _short(0.4, record_every=1)
    params = qm.VehicleParams()
    vehicles = build_vehicles([sc, sc.replace(load_mass_true_kg=0.05)], [qm.ControllerConfig()] * 2,
                              params)
    session = Session(vehicles)
    seen = {}
    for _ in range(250):
        for i in (0, 1):
            seen[(session.k, i)] = session.state(i)
        assert session.step()
    # a copy: changing it changes nothing in the run
    q, v = session.state(0)
    q[:] = np.nan
    assert np.isfinite(session.state(0)[0]).all()
    while session.step():
        pass
    session.close()
    for i, veh in enumerate(vehicles):
        result = veh.result(0.0)
        for (k, j), (q, v) in seen.items():
            if j == i:
                assert np.array_equal(result.q[k], q) and np.array_equal(result.v[k], v), (k, i)
    # the two vehicles differ (another load): the state read is the vehicle's own
    assert not np.array_equal(seen[(200, 0)][0], seen[(200, 1)][0])


def test_vehicles_leave_the_session_when_their_horizon_ends():
    short, long_ = _short(0.05), _short(0.1)
    vehicles = build_vehicles([long_, short], [qm.ControllerConfig()] * 2, qm.VehicleParams())
    session = Session(vehicles)
    while session.k < short.n_steps:
        assert session.active == [0, 1]
        assert session.step()
    assert session.active == [0]  # the short one ended right after its last step
    assert session.step()
    while session.step():
        pass
    assert session.k == long_.n_steps and session.done
    assert session.step() is False  # an ended run takes no step
    assert session.k == long_.n_steps
    session.close()
    session.close()  # twice: nothing more happens
    with pytest.raises(RuntimeError, match="closed"):
        session.step()
    r_long, r_short = (veh.result(0.0) for veh in vehicles)
    assert r_short.final_t_s == pytest.approx(0.05) and r_long.final_t_s == pytest.approx(0.1)


def test_closing_early_ends_every_vehicle_at_its_current_state():
    sc = _short(0.2, record_every=1)
    [veh] = build_vehicles([sc], [qm.ControllerConfig()], qm.VehicleParams())
    session = Session([veh])
    for _ in range(37):
        session.step()
    q, v = session.state(0)
    session.close()
    assert np.array_equal(veh.final_q, q) and np.array_equal(veh.final_v, v)
    assert veh.count == 37


def test_a_session_needs_vehicles_on_one_clock():
    with pytest.raises(ValueError, match="at least one vehicle"):
        Session([])
    sc = _short(0.1)
    vehicles = build_vehicles([sc, sc.replace(dt_s=0.002)], [qm.ControllerConfig()] * 2,
                              qm.VehicleParams())
    with pytest.raises(ValueError, match="one time step"):
        Session(vehicles)


def _restart_scenarios():
    """A noisy vehicle with a load drop and an arm move (events on its own clock), and a
    plain one beside it."""
    paper = qm.load_scenario("paper_noise")
    noisy = paper.replace(
        duration_s=0.6, record_every=1, estimate_load=False, disturbances=(),
        load_mass_estimate_initial_kg=paper.load_mass_true_kg,
        arm_targets=(qm.scenario.ArmTarget(0.1, (0.0, 0.5, 0.5)),),
        load_mass_changes=(qm.scenario.LoadMassChange(0.3, 0.0),),
    )
    return noisy, _short(0.5, record_every=1)


def test_a_vehicle_restarted_mid_session_flies_as_it_would_alone():
    noisy, plain = _restart_scenarios()
    params, config = qm.VehicleParams(), qm.ControllerConfig()
    [alone] = build_vehicles([noisy], [config], params)
    engine.fly([alone])
    builder = engine.VehicleBuilder(params)
    first = builder.build([noisy, plain], [config] * 2)
    session = Session(first)
    for _ in range(137):  # the first noisy vehicle is mid-flight, its noise block half used
        assert session.step()
    late = builder.build([noisy], [config])[0]
    session.restart(0, late)  # takes row 0 at the session's step 137
    assert session.vehicles[0] is late and session.row(0) == 0
    while session.step():
        pass
    session.close()
    assert session.k == 137 + noisy.n_steps
    a, b = alone.result(0.0), late.result(0.0)
    _assert_same(a, b)
    assert np.ptp(a.load_mass_true_kg) > 0  # the load drop came, at its own time
    assert b.t_s[0] == 0.0 and b.t_s[-1] == pytest.approx(noisy.duration_s - noisy.dt_s)
    # the plain vehicle flew on undisturbed: as alone
    [plain_alone] = build_vehicles([plain], [config], params)
    engine.fly([plain_alone])
    _assert_same(plain_alone.result(0.0), first[1].result(0.0))


def test_restart_refuses_what_cannot_take_the_row():
    noisy, plain = _restart_scenarios()
    params, config = qm.VehicleParams(), qm.ControllerConfig()
    session = Session(build_vehicles([plain], [config], params))
    other = build_vehicles([plain], [config], params)[0]  # another builder's pool
    with pytest.raises(ValueError, match="session's builder"):
        session.restart(0, other)
    with pytest.raises(ValueError, match="still flying"):
        session.log_of(0)


def test_the_engine_data_are_numpy_views_of_its_arenas_with_numpys_dtypes():
    """Every block of the engine's data is a view of its arena (writes reach the compiled
    step) whose dtype is numpy's own float64 / int64 object: code that tests dtypes by
    identity (Plant.step's fast path, which a vehicle near the ground or under a push takes
    each step) sees them, where the compiled kernels' boxed views carry dtype objects of their
    own; and a vehicle on the ground steps through that fast path, never the checked one."""
    from quadmanip.engine import step as st
    from quadmanip.plant import Plant

    session = Session(build_vehicles([_short(0.01)], [qm.ControllerConfig()],
                                     qm.VehicleParams()))
    d = session.data
    for names, arena, dtype in ((st.FLOAT_BLOCKS, d.F, np.float64),
                                (st.INT_BLOCKS, d.I, np.int64)):
        for name in names:
            view = getattr(d, name)
            assert view.dtype is np.dtype(dtype), name
            assert np.shares_memory(view, arena), name
    takeoff = qm.load_scenario("takeoff_land").replace(duration_s=0.3, estimate_load=False,
                                                       waypoints=(), arm_targets=(),
                                                       disturbances=())
    steps, checked = [], []
    step, check = Plant.step, Plant.check_arguments
    try:
        Plant.step = lambda self, *args: steps.append(1) or step(self, *args)
        Plant.check_arguments = lambda self, *args: checked.append(1) or check(self, *args)
        qm.simulate(takeoff)
    finally:
        Plant.step, Plant.check_arguments = step, check
    assert len(steps) > 250  # it stood on the ground: the contact step, every step
    assert not checked


@pytest.mark.parametrize("with_loop", [False, True])
def test_open_session_steps_the_run_of_simulate_to_the_bit(with_loop):
    """quadmanip.simulation.open_session: the run simulate flies, stepped by hand (the
    built-in controller, or quadmanip's controller objects in a loop), with a push of yours:
    the same result to the bit, and the state between steps is the recorded one."""
    from quadmanip.simulation import open_session

    sc = _short(0.3).replace(record_every=1)
    push = (qm.Push((0.4, 0.0, 0.0), start_s=0.1, duration_s=0.05),)

    def loop():
        return build_closed_loop(sc) if with_loop else None

    flown = qm.simulate(sc, loop=loop(), events=push)
    session = open_session(sc, loop=loop(), events=push)
    states = []
    while True:
        states.append(session.state(0))
        if not session.step():
            break
    session.close()
    stepped = session.log_of(0)
    _assert_same(flown, stepped)
    q = np.array([s[0] for s in states[:flown.n_samples]])
    assert np.array_equal(q, flown.q)
    assert np.abs(flown.q[-1, 0] - flown.q[0, 0]) > 1e-4  # the push moved it


def test_loop_vehicles_refuses_a_loop_of_another_vehicle():
    from quadmanip.errors import ParameterError

    heavy = qm.VehicleParams().body.__class__(mass_kg=0.7)
    params = qm.VehicleParams().__class__(body=heavy)
    model = qm.QuadManipModel.from_params(params)
    from test_outside_controller import HoverPD

    loop = qm.ClosedLoop(qm.Plant(model), HoverPD())
    builder = engine.VehicleBuilder(qm.VehicleParams())
    with pytest.raises(ParameterError, match=r"loops\[0\] flies another vehicle than the "
                                             r"builder's"):
        loop_vehicles(builder, [_short(0.1)], [loop])
    [vehicle] = loop_vehicles(engine.VehicleBuilder(params), [_short(0.1)], [loop])
    session = Session([vehicle])
    session.run()
    assert session.log_of(0).n_samples == 100
    with pytest.raises(ParameterError, match="loops must be one ClosedLoop per scenario"):
        loop_vehicles(builder, [_short(0.1)], [])
