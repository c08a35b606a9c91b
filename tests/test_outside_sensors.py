"""A controller of your own reads through any sensors on the engine: the scenario's noise
(compiled, the draws of NoisySensors), sensors of yours or a NoisySensors the loop holds
(read from Python each step, the controller's initial state included). Each flight equals,
to the bit, the same flight by another path of the engine (Python draws against compiled
draws, a bias in the sensors against the same bias in the controller, your estimator against
the compiled one or its offline replay, a plant stepped from Python against the compiled
plant), alone and as a row of a mixed batch."""

from __future__ import annotations

import numpy as np
import pytest
from test_outside_controller import HoverPD, PythonWindow

import quadmanip as qm
from quadmanip.closed_loop import ClosedLoop
from quadmanip.errors import InterfaceError
from quadmanip.interfaces import Measurement, estimator_sample
from quadmanip.scenario import MeasurementNoise
from quadmanip.sensors import NoisySensors, measure_state

NOISE = MeasurementNoise(attitude_std_rad=0.004, rate_std_rad_s=0.02, position_std_m=0.003,
                         velocity_std_m_s=0.01, seed=7)


class Biased:
    """Sensors of one's own: the exact state with a position bias [m]; counts its reads."""

    def __init__(self, layout, bias_m=(0.05, -0.02, 0.01)) -> None:
        self.layout, self.bias_m, self.reads = layout, np.asarray(bias_m), 0

    def measure(self, q, v):
        self.reads += 1
        m = measure_state(self.layout, q, v)
        return Measurement(m.position_world_m + self.bias_m, m.velocity_world_m_s, m.quat_wxyz,
                           m.rate_body_rad_s, m.arm_angles_rad, m.arm_rates_rad_s)


def _scenario(noise=False, duration_s=1.5):
    sc = qm.Scenario(name="outside_sensors", duration_s=duration_s, estimate_load=False)
    return sc.replace(noise=NOISE) if noise else sc


def _loop(kind: str):
    model = qm.QuadManipModel.from_params()
    model.set_load_mass(_scenario().load_mass_true_kg)
    sensors = {"perfect": None, "biased": Biased(model.layout),
               "noisy_object": NoisySensors(model.layout, NOISE)}[kind]
    return ClosedLoop(qm.Plant(model), HoverPD(), sensors=sensors)


CASES = [("perfect", True), ("biased", False), ("noisy_object", False), ("biased", True)]


class BiasedPD(HoverPD):
    """HoverPD that adds Biased's position bias [m] to what it reads (the compiled exact
    measurement): the biased sensors' flight, the bias added by the controller."""

    def compute(self, state, measurement, reference, dt_s):
        m = measurement
        biased = Measurement(m.position_world_m + np.array((0.05, -0.02, 0.01)),
                             m.velocity_world_m_s, m.quat_wxyz, m.rate_body_rad_s,
                             m.arm_angles_rad, m.arm_rates_rad_s)
        return super().compute(state, biased, reference, dt_s)


class NoiseFromTheFirstStep:
    """Sensors of one's own read from Python: the exact initial state, then a NoisySensors
    of NOISE (its draws, from its seed) from the first step on, as the scenario's noise that
    starts at t = 0."""

    def __init__(self, layout) -> None:
        self.layout, self.noisy = layout, None

    def measure(self, q, v):
        if self.noisy is None:  # the controller's initial state
            self.noisy = NoisySensors(self.layout, NOISE)
            return measure_state(self.layout, q, v)
        return self.noisy.measure(q, v)


def _reference(kind, noise, duration_s=1.5):
    """The flight of the case ``(kind, noise)`` by another path of the engine, or ``None``
    (a NoisySensors the loop holds: :func:`_replayed_accel`): the scenario's noise (drawn by
    the compiled step) against a NoisySensors of the same seed drawn in Python each step
    (the scenario's noise from t = 0 replaces the loop's sensors, and HoverPD's initial
    state does not read them); biased sensors against the bias added by the controller to
    the compiled exact measurement."""
    model = qm.QuadManipModel.from_params()
    model.set_load_mass(_scenario().load_mass_true_kg)
    if kind == "noisy_object":
        return None
    if noise:
        loop = ClosedLoop(qm.Plant(model), HoverPD(), sensors=NoiseFromTheFirstStep(model.layout))
    else:
        loop = ClosedLoop(qm.Plant(model), BiasedPD())
    return qm.simulate(_scenario(False, duration_s), loop=loop)


def _replayed_accel(result):
    """HoverPD's acceleration command [m/s²] at each recorded state, replayed offline through
    a fresh NoisySensors of NOISE (one draw for the initial state, then one a step)."""
    sc = result.scenario
    layout = qm.QuadManipModel.from_params().layout
    sensors = NoisySensors(layout, NOISE)
    sensors.measure(result.q[0], result.v[0])  # the controller's initial state
    target = np.array(sc.pd_world_m)
    out = []
    for q, v in zip(result.q, result.v, strict=True):
        m = sensors.measure(q, v)
        out.append(-4.0 * (m.position_world_m - target) - 3.0 * m.velocity_world_m_s)
    return np.array(out)


@pytest.mark.parametrize("kind, noise", CASES)
def test_a_loop_of_your_sensors_flies_as_the_same_flight_by_another_path(kind, noise):
    sc = _scenario(noise)
    loop = _loop(kind)
    ours = qm.simulate(sc, loop=loop)
    reference = _reference(kind, noise)
    if reference is None:  # the Python draws of the loop's NoisySensors, replayed
        assert np.array_equal(ours.accel_cmd_m_s2, _replayed_accel(ours))
    else:
        for name in ("q", "v", "thrust_cmd_N", "torque_cmd_Nm", "accel_cmd_m_s2"):
            assert np.array_equal(getattr(ours, name), getattr(reference, name)), name
    if kind == "biased":
        # read from Python for the initial state and every step, until the noise (from
        # t = 0) replaced them: then the compiled noise reads
        assert loop.sensors.reads == (1 if noise else sc.n_steps + 1)
        if not noise:  # the bias moved the hover: 5 cm off in x, what the controller saw
            assert ours.q[-1, 0] == pytest.approx(-0.05, abs=0.01)
    if noise or kind == "noisy_object":  # the noise acted
        quiet = qm.simulate(_scenario(False), loop=_loop("perfect"))
        assert np.abs(ours.q - quiet.q).max() > 1e-5


def test_a_mixed_batch_of_sensors_equals_each_flight_alone():
    scenarios = [_scenario(noise, 1.0) for _, noise in CASES]
    batch = qm.simulate_batch(scenarios + [_scenario(True, 1.0)],
                              loops=[_loop(kind) for kind, _ in CASES] + [None])
    for (kind, noise), sc, result in zip(CASES, scenarios, batch, strict=False):
        alone = qm.simulate(sc, loop=_loop(kind))
        assert np.array_equal(result.q, alone.q), (kind, noise)
        reference = _reference(kind, noise, 1.0)
        if reference is not None:
            assert np.array_equal(result.q, reference.q), (kind, noise)
    builtin = qm.simulate(_scenario(True, 1.0))  # the paper's controller, compiled noise
    assert np.array_equal(batch[-1].q, builtin.q)
    quiet = qm.simulate(_scenario(False, 1.0), loop=_loop("perfect"))
    assert np.abs(batch[0].q - quiet.q).max() > 1e-5  # the noise acted


class _Broken(Biased):
    def measure(self, q, v):
        m = super().measure(q, v)
        if self.reads < 20:
            return m
        return Measurement(m.position_world_m[:2], m.velocity_world_m_s, m.quat_wxyz,
                           m.rate_body_rad_s, m.arm_angles_rad, m.arm_rates_rad_s)


def test_sensors_of_yours_returning_a_bad_measurement_are_named():
    model = qm.QuadManipModel.from_params()
    loop = ClosedLoop(qm.Plant(model), HoverPD(), sensors=_Broken(model.layout))
    with pytest.raises(InterfaceError, match=r"_Broken.measure: Measurement.position_world_m"):
        qm.simulate(_scenario(), loop=loop)


class PythonStepped(qm.Plant):
    """Pinocchio's plant under another type: a plant of yours, stepped from Python
    (Plant.step) where the engine's compiled plant step flies a Plant."""


def test_your_controller_on_the_pivot_bench_flies_the_compiled_plant_as_plant_step():
    """The pivot bench (the base turns about O) under a controller of one's own, on the
    engine (its rows hold the free-flyer state with the base at O): the compiled plant step's
    run equals that of Plant.step called from Python each step, to the bit; the base
    still."""
    sc = qm.Scenario(name="pivot_pd", duration_s=1.0, estimate_load=False, plant="pivot",
                     pd_world_m=(0.0, 0.0, 0.0))
    sc = sc.replace(arm_targets=(qm.scenario.ArmTarget(0.2, (0.6, 0.9, 0.3)),))

    def loop(plant_type=qm.Plant):
        model = qm.QuadManipModel.from_params(root="pivot")
        model.set_load_mass(sc.load_mass_true_kg)
        return ClosedLoop(plant_type(model), HoverPD())

    first = loop()
    assert qm.simulation.loop_flight(first, sc)[2] is None  # the compiled plant step
    ours = qm.simulate(sc, loop=first)
    python_stepped = loop(PythonStepped)
    assert qm.simulation.loop_flight(python_stepped, sc)[2] is python_stepped.plant
    reference = qm.simulate(sc, loop=python_stepped)
    assert ours.q.shape[1] == 7  # the bench's own layout: quaternion, arm
    for name in ("q", "v", "thrust_cmd_N", "arm_torque_Nm"):
        assert np.array_equal(getattr(ours, name), getattr(reference, name)), name
    assert np.abs(ours.q[:, 4:] - ours.q[0, 4:]).max() > 0.1  # the arm moved


def _estimating_loop(kind: str, sc):
    from test_outside_controller import _HoverWithEstimate

    from quadmanip.estimation.online import OnlineLoadEstimator
    from quadmanip.simulation import build_closed_loop

    loop = build_closed_loop(sc, controller=_HoverWithEstimate())
    estimator = (PythonWindow(loop.estimator) if kind == "yours"
                 else OnlineLoadEstimator(_HoverWithEstimate.mass_without_load_kg, 9.81))
    return ClosedLoop(loop.plant, loop.controller, estimator)


@pytest.mark.parametrize("kind", ["yours", "online"])
def _replayed_estimates(result, estimator, initial_kg):
    """The estimates [kg] (handed, and before the clip) that ``estimator`` gives, replayed
    offline over a flight recorded at every step: step k's sample of its commanded thrust and
    exact measurement, by the hand-over rule (:func:`quadmanip.interfaces.estimator_sample`);
    step k records the estimate its command was computed with, the one handed at k - 1."""
    layout = qm.QuadManipModel.from_params().layout
    state, switched, estimate = estimator.initial_state(), False, initial_kg
    used, unclipped = [], []
    for k in range(result.n_samples):
        used.append(estimate)
        u = estimator.unclipped_estimate(state) if hasattr(estimator, "unclipped_estimate") \
            else None
        unclipped.append(np.nan if u is None else u)
        meas = measure_state(layout, result.q[k], result.v[k])
        state, new = estimator_sample(estimator, state, float(result.t_s[k]),
                                      float(result.thrust_cmd_N[k]), meas, switched, estimate)
        if new is not None:
            estimate, switched = new, True
    return np.array(used), np.array(unclipped)


@pytest.mark.parametrize("kind", ["yours", "online"])
def test_an_estimator_of_yours_runs_from_python_as_its_compiled_twin_and_its_replay(kind):
    """A load estimator of one's own (and the online one, not compiled for a controller of
    one's own) runs from Python after each compute on the engine: the window estimator under
    another type flies as the compiled window estimator, and both estimators' recorded
    estimates (handed and unclipped) are their offline replay over the recorded flight, to
    the bit, alone and as rows of a batch."""
    sc = qm.Scenario(name="estimating", duration_s=11.0)  # window [6, 10) s, switch at 10 s
    loop = _estimating_loop(kind, sc)
    assert loop.estimator is not None
    batch = qm.simulate_batch([sc, sc.replace(initial=qm.scenario.InitialState(
        position_world_m=(0.0, 0.0, 0.05)))], loops=[loop, _estimating_loop(kind, sc)])
    alone = qm.simulate(sc, loop=_estimating_loop(kind, sc))
    for name in ("q", "thrust_cmd_N", "load_mass_estimate_kg",
                 "load_mass_estimate_unclipped_kg"):
        assert np.array_equal(getattr(batch[0], name), getattr(alone, name),
                              equal_nan=True), name
    if kind == "yours":  # the compiled window estimator flies the same flight
        from test_outside_controller import _HoverWithEstimate

        from quadmanip.simulation import build_closed_loop

        compiled = qm.simulate(sc, loop=build_closed_loop(sc, controller=_HoverWithEstimate()))
        for name in ("q", "thrust_cmd_N", "load_mass_estimate_kg"):
            assert np.array_equal(getattr(alone, name), getattr(compiled, name)), name
    used, unclipped = _replayed_estimates(alone, _estimating_loop(kind, sc).estimator,
                                          sc.load_mass_estimate_initial_kg)
    assert np.array_equal(alone.load_mass_estimate_kg, used)
    assert np.array_equal(alone.load_mass_estimate_unclipped_kg, unclipped, equal_nan=True)
    estimate = batch[0].load_mass_estimate_kg
    assert estimate[0] == 0.0 and abs(estimate[-1] - 0.110) < 0.02  # it reached the truth
    if kind == "yours":  # the window's: handed at 10 s, its unclipped value recorded since
        t = batch[0].t_s
        assert np.all(estimate[t < 10.0 - 1e-9] == 0.0)
        assert np.isfinite(batch[0].load_mass_estimate_unclipped_kg[t > 10.0 + 1e-9]).all()
    assert not np.array_equal(batch[1].q, batch[0].q)
