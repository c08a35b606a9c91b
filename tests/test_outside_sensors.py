"""A controller of your own reads through any sensors on the engine: the scenario's noise
(compiled, the draws of NoisySensors), sensors of yours or a NoisySensors the loop holds
(read from Python each step, the controller's initial state included). Each flight is the
per-component loop's to the bit, alone and as a row of a mixed batch."""

from __future__ import annotations

import numpy as np
import pytest
from test_outside_controller import HoverPD

import quadmanip as qm
from quadmanip import engine
from quadmanip.closed_loop import ClosedLoop
from quadmanip.engine.components import ComponentVehicle
from quadmanip.errors import InterfaceError
from quadmanip.interfaces import Measurement
from quadmanip.scenario import MeasurementNoise
from quadmanip.sensors import NoisySensors, measure_state
from quadmanip.simulation import engine_takes_loop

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


def _reference(sc, kind):
    parts = ComponentVehicle(sc, _loop(kind))
    engine.fly([parts])
    return parts.result(0.0)


@pytest.mark.parametrize("kind, noise", CASES)
def test_a_loop_of_your_sensors_flies_on_the_engine_as_its_loop_of_components(kind, noise):
    sc = _scenario(noise)
    loop = _loop(kind)
    assert engine_takes_loop(loop, sc, qm.VehicleParams())
    ours = qm.simulate(sc, loop=loop)
    reference = _reference(sc, kind)
    for name in ("q", "v", "thrust_cmd_N", "torque_cmd_Nm", "accel_cmd_m_s2"):
        assert np.array_equal(getattr(ours, name), getattr(reference, name)), name
    if kind == "biased":
        # read from Python for the initial state and every step, until the noise (from
        # t = 0) replaced them: then the compiled noise reads, as on the loop of components
        assert loop.sensors.reads == (1 if noise else sc.n_steps + 1)
        if not noise:  # the bias moved the hover: 5 cm off in x, what the controller saw
            assert ours.q[-1, 0] == pytest.approx(-0.05, abs=0.01)


def test_a_mixed_batch_of_sensors_equals_each_flight_alone():
    scenarios = [_scenario(noise, 1.0) for _, noise in CASES]
    batch = qm.simulate_batch(scenarios + [_scenario(True, 1.0)],
                              loops=[_loop(kind) for kind, _ in CASES] + [None])
    for (kind, noise), sc, result in zip(CASES, scenarios, batch, strict=False):
        alone = _reference(sc, kind)
        assert np.array_equal(result.q, alone.q), (kind, noise)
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


def test_your_controller_on_the_pivot_bench_flies_on_the_engine_as_its_loop_of_components():
    """The pivot bench (the base turns about O) under a controller of one's own, on the
    engine (its rows hold the free-flyer state with the base at O): the per-component loop's
    run to the bit, the base still."""
    sc = qm.Scenario(name="pivot_pd", duration_s=1.0, estimate_load=False, plant="pivot",
                     pd_world_m=(0.0, 0.0, 0.0))
    sc = sc.replace(arm_targets=(qm.scenario.ArmTarget(0.2, (0.6, 0.9, 0.3)),))

    def loop():
        model = qm.QuadManipModel.from_params(root="pivot")
        model.set_load_mass(sc.load_mass_true_kg)
        return ClosedLoop(qm.Plant(model), HoverPD())

    first = loop()
    assert engine_takes_loop(first, sc, qm.VehicleParams())
    ours = qm.simulate(sc, loop=first)
    parts = ComponentVehicle(sc, loop())
    engine.fly([parts])
    reference = parts.result(0.0)
    assert ours.q.shape[1] == 7  # the bench's own layout: quaternion, arm
    for name in ("q", "v", "thrust_cmd_N", "arm_torque_Nm"):
        assert np.array_equal(getattr(ours, name), getattr(reference, name)), name
    assert np.abs(ours.q[:, 4:] - ours.q[0, 4:]).max() > 0.1  # the arm moved


class WindowOfYours:
    """A load estimator of one's own: the window estimator's law under another type, with its
    unclipped estimate (run from Python on the engine)."""

    def __init__(self, window) -> None:
        self.window = window

    def initial_state(self):
        return self.window.initial_state()

    def update(self, state, t_s, thrust_N, measurement):
        return self.window.update(state, t_s, thrust_N, measurement)

    def estimate(self, state):
        return self.window.estimate(state)

    def unclipped_estimate(self, state):
        return self.window.unclipped_estimate(state)


def _estimating_loop(kind: str, sc):
    from test_outside_controller import _HoverWithEstimate

    from quadmanip.estimation.online import OnlineLoadEstimator
    from quadmanip.simulation import build_closed_loop

    loop = build_closed_loop(sc, controller=_HoverWithEstimate())
    estimator = (WindowOfYours(loop.estimator) if kind == "yours"
                 else OnlineLoadEstimator(_HoverWithEstimate.mass_without_load_kg, 9.81))
    return ClosedLoop(loop.plant, loop.controller, estimator)


@pytest.mark.parametrize("kind", ["yours", "online"])
def test_an_estimator_of_yours_runs_on_the_engine_as_on_its_loop_of_components(kind):
    """A load estimator of one's own (and the online one, not compiled for a controller of
    one's own) runs from Python after each compute on the engine: the per-component loop's
    flight, estimates and unclipped estimates to the bit, alone and as rows of a batch."""
    sc = qm.Scenario(name="estimating", duration_s=11.0)  # window [6, 10) s, switch at 10 s
    loop = _estimating_loop(kind, sc)
    assert engine_takes_loop(loop, sc, qm.VehicleParams())
    batch = qm.simulate_batch([sc, sc.replace(initial=qm.scenario.InitialState(
        position_world_m=(0.0, 0.0, 0.05)))], loops=[loop, _estimating_loop(kind, sc)])
    parts = ComponentVehicle(sc, _estimating_loop(kind, sc))
    engine.fly([parts])
    reference = parts.result(0.0)
    for name in ("q", "thrust_cmd_N", "load_mass_estimate_kg",
                 "load_mass_estimate_unclipped_kg"):
        assert np.array_equal(getattr(batch[0], name), getattr(reference, name),
                              equal_nan=True), name
    estimate = batch[0].load_mass_estimate_kg
    assert estimate[0] == 0.0 and abs(estimate[-1] - 0.110) < 0.02  # it reached the truth
    if kind == "yours":  # the window's: handed at 10 s, its unclipped value recorded since
        t = batch[0].t_s
        assert np.all(estimate[t < 10.0 - 1e-9] == 0.0)
        assert np.isfinite(batch[0].load_mass_estimate_unclipped_kg[t > 10.0 + 1e-9]).all()
    assert not np.array_equal(batch[1].q, batch[0].q)
