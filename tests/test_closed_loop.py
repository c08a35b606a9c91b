"""Full coupled plant (Pinocchio ABA, RKMK4, 1 ms): take-off with an unknown load."""

from __future__ import annotations

import numpy as np
import pytest

from quadmanip import Plant, QuadManipModel
from quadmanip import quaternion as quat
from quadmanip.closed_loop import ClosedLoop, LoopReference
from quadmanip.control import (
    ArmServo,
    AttitudeGains,
    FlightController,
    FlightReference,
    PaperController,
)
from quadmanip.estimation import ThrustAverageEstimator

LOAD_KG = 0.110
DT = 1e-3
T_END = 14.0


@pytest.fixture(scope="module")
def takeoff():
    model = QuadManipModel.from_params()
    model.set_load_mass(LOAD_KG)
    flight = FlightController(model)
    servo = ArmServo(model)
    estimator = ThrustAverageEstimator(
        (6.0, 10.0), 10.0, flight.mass_without_load_kg, model.gravity_m_s2
    )
    loop = ClosedLoop(Plant(model), PaperController(flight, servo), estimator)
    q = model.configuration()
    v = np.zeros(model.layout.nv)
    state = loop.initial_state(q, v)
    reference = LoopReference(np.array([0.0, 0.0, 1.0]), 0.0, np.zeros(3))
    logs, positions, velocities = [], [], []
    for _ in range(int(round(T_END / DT))):
        q, v, state, log = loop.step(state, q, v, reference, DT)
        logs.append(log)
        positions.append(q[model.layout.base_position].copy())
        velocities.append(flight.measure(q, v).velocity_world_m_s)
    return model, loop, state, logs, np.array(positions), np.array(velocities)


def test_takeoff_converges_and_estimates_the_load(takeoff):
    model, loop, state, logs, pos, vel = takeoff
    estimate = state.controller.flight.load_mass_estimate_kg
    assert state.load_switched and state.load_mass_estimate_kg == estimate
    assert abs(estimate - LOAD_KG) / LOAD_KG < 0.01, estimate
    assert state.controller.arm_servo.load_mass_estimate_kg == estimate
    assert np.linalg.norm(pos[-1] - [0.0, 0.0, 1.0]) < 0.01
    assert np.linalg.norm(vel[-1]) < 0.01
    # Converging: the error over the last second keeps shrinking.
    err = np.abs(pos[:, 2] - 1.0)
    assert err[-1] < err[-1000] < err[-2000]
    # Quiet window of the estimator (6-10 s): the vehicle has settled (acceleration ~ 0).
    t = np.array([log.time_s for log in logs])
    window = (t >= 6.0) & (t < 10.0)
    assert np.max(np.abs(vel[window])) < 5e-3
    thrust = np.array([log.thrust_cmd_N for log in logs])
    mg = model.total_mass_kg * model.gravity_m_s2
    assert np.max(np.abs(thrust[window] - mg)) / mg < 2e-3


def test_bounds_hold_at_every_step(takeoff):
    model, loop, _, logs, _, _ = takeoff
    gains = loop.controller.flight.attitude_gains
    smax = loop.plant.rotors.max_speed_rad_s
    for log in logs:
        assert 0.1 <= log.thrust_cmd_N <= 11.5
        assert np.all(np.abs(log.torque_cmd_Nm) <= gains.outer_limit_array)
        assert np.all((log.rotor_speed_rad_s >= 0.0) & (log.rotor_speed_rad_s <= smax))
        assert not log.rotor_saturated.any() and not log.thrust_clamped
        assert np.all(np.abs(log.arm_torque_Nm) <= 2.0)
        np.testing.assert_allclose(log.thrust_applied_N, log.thrust_cmd_N, rtol=1e-12)


def test_switch_is_bumpless(takeoff):
    _, _, _, logs, _, _ = takeoff
    k = next(i for i, log in enumerate(logs) if log.load_mass_estimate_kg > 0.0)
    jumps = np.abs(np.diff([log.thrust_cmd_N for log in logs[k - 50 : k + 50]]))
    assert np.max(jumps) < 1e-3
    # Times come from the step index: the estimate made at t = 10.000 s is in use from the
    # next step on (accumulating 10 000 × 0.001 s would have given 9.999999999999897 s).
    assert k == 10001 and logs[k].time_s == 10.001 and logs[k - 1].time_s == 10.0


def test_estimator_window_holds_exactly_the_window_samples(takeoff):
    """The estimate averages the 4000 samples of [6, 10) s, no more."""
    _, loop, state, logs, _, _ = takeoff
    est = state.estimator
    assert est.samples == 4000
    t = np.array([log.time_s for log in logs])
    assert np.all(t == np.arange(len(logs)) * DT)


def test_switch_without_reset_would_jump(model):
    """At the same state, the reset keeps u; changing m̂T alone moves u by about g Δm."""
    model.set_load_mass(LOAD_KG)
    flight = FlightController(model)
    q = model.configuration(position_world_m=(0.0, 0.0, 1.0))
    v = np.zeros(model.layout.nv)
    ref = FlightReference(np.array([0.0, 0.0, 1.0]), 0.0)
    state = flight.initial_state()
    state = type(state)(np.array([0.0, 0.0, -0.55]), 0.0)
    meas = flight.measure(q, v)
    before, _ = flight.compute_from_measurement(state, meas, ref, DT)
    switched = flight.switch_load_estimate_measured(state, LOAD_KG, meas, ref)
    after, _ = flight.compute_from_measurement(switched, meas, ref, DT)
    naive, _ = flight.compute_from_measurement(
        type(state)(state.position_integral_m_s, LOAD_KG), meas, ref, DT
    )
    assert after.thrust_N == pytest.approx(before.thrust_N, abs=1e-9)
    assert abs(naive.thrust_N - before.thrust_N) > 0.9


def test_gamma_arm_hat_equals_true_with_the_true_load(model):
    """With the right estimate the controller's Γ̂arm is the plant's free-flight Γarm."""
    model.set_load_mass(LOAD_KG)
    flight = FlightController(model)
    angles = np.array([0.4, 1.2, -0.3])
    q = model.configuration(position_world_m=(0.0, 0.0, 1.0), arm_angles_rad=angles)
    cmd, _ = flight.compute_from_measurement(
        flight.initial_state(LOAD_KG),
        flight.measure(q, np.zeros(model.layout.nv)),
        FlightReference(np.array([0.0, 0.0, 1.0])),
        DT,
    )
    true = model.gamma_arm(angles, thrust_N=cmd.thrust_N)
    np.testing.assert_allclose(cmd.gamma_arm_hat_Nm, true, atol=1e-15)
    assert not np.allclose(cmd.gamma_arm_hat_Nm, 0.0)


def _fly_from_tilt(model, attitude_gains, n_steps=300):
    """The closed loop (plant, paper controller with ``attitude_gains``, fixed load estimate)
    flown ``n_steps`` from a 0.2 rad tilt with a body rate; the states (n_steps, nq + nv)."""
    flight = FlightController(model, attitude_gains)
    loop = ClosedLoop(Plant(model), PaperController(flight, ArmServo(model)))
    tilted = quat.from_axis_angle(np.array([1.0, -0.5, 0.2]), 0.2)
    q = model.configuration(position_world_m=(0.0, 0.0, 1.0), quat_wxyz=tilted)
    v = np.zeros(model.layout.nv)
    v[model.layout.base_angular_velocity] = [0.5, -0.2, 0.1]
    state = loop.initial_state(q, v, load_mass_estimate_kg=LOAD_KG)
    reference = LoopReference(np.array([0.0, 0.0, 1.0]), 0.0, np.zeros(3))
    states = []
    for _ in range(n_steps):
        q, v, state, _ = loop.step(state, q, v, reference, DT)
        states.append(np.concatenate([q, v]))
    return np.array(states)


def test_attitude_gains_object_is_used(model):
    """The attitude gains given to the flight controller steer the flight: other gains fly
    another trajectory, equal gains (another object with the same values) the same one."""
    model.set_load_mass(LOAD_KG)
    values = {"lambda_": (0.03, 0.03, 0.05), "rho": (5 / 3, 5 / 3, 1.0)}
    stiff = _fly_from_tilt(model, AttitudeGains(**values))
    again = _fly_from_tilt(model, AttitudeGains(**values))
    default = _fly_from_tilt(model, AttitudeGains())
    np.testing.assert_array_equal(stiff, again)
    quat_part = model.layout.base_quat_xyzw
    gap = np.abs(stiff[:, quat_part] - default[:, quat_part]).max()
    assert gap > 1e-3, gap
