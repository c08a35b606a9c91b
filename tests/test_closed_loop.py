"""A loop you build of the paper's controller objects, flown on the engine (Pinocchio ABA,
RKMK4, 1 ms): take-off with an unknown load."""

from __future__ import annotations

import numpy as np
import pytest

import quadmanip as qm
from quadmanip import Plant, QuadManipModel
from quadmanip import quaternion as quat
from quadmanip.closed_loop import ClosedLoop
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


def _takeoff_scenario() -> qm.Scenario:
    """From rest at the origin to 1 m above it, the load (0.110 kg) estimated over the quiet
    window [6, 10) s and switched at 10 s; no push, no arm move."""
    return qm.Scenario(name="takeoff", duration_s=T_END, dt_s=DT, pd_world_m=(0.0, 0.0, 1.0),
                       load_mass_true_kg=LOAD_KG, disturbances=(), arm_targets=(),
                       estimator_window_start_s=6.0, estimator_window_end_s=10.0,
                       switch_time_s=10.0)


@pytest.fixture(scope="module")
def takeoff():
    """The paper's controller objects and window estimator in a loop you build
    (ClosedLoop), flown by simulate on the engine."""
    model = QuadManipModel.from_params()
    model.set_load_mass(LOAD_KG)
    flight = FlightController(model)
    servo = ArmServo(model)
    estimator = ThrustAverageEstimator(
        (6.0, 10.0), 10.0, flight.mass_without_load_kg, model.gravity_m_s2
    )
    loop = ClosedLoop(Plant(model), PaperController(flight, servo), estimator)
    return model, loop, qm.simulate(_takeoff_scenario(), loop=loop)


def test_takeoff_converges_and_estimates_the_load(takeoff):
    model, _, result = takeoff
    assert result.diagnostic is None
    estimate = result.load_mass_estimate_kg[-1]
    assert abs(estimate - LOAD_KG) / LOAD_KG < 0.01, estimate
    pos, vel = result.position_world_m(), result.velocity_world_m_s()
    assert np.linalg.norm(pos[-1] - [0.0, 0.0, 1.0]) < 0.01
    assert np.linalg.norm(vel[-1]) < 0.01
    # Converging: the error over the last second keeps shrinking.
    err = np.abs(pos[:, 2] - 1.0)
    assert err[-1] < err[-1000] < err[-2000]
    # Quiet window of the estimator (6-10 s): the vehicle has settled (acceleration ~ 0).
    window = (result.t_s >= 6.0) & (result.t_s < 10.0)
    assert np.max(np.abs(vel[window])) < 5e-3
    mg = model.total_mass_kg * model.gravity_m_s2
    assert np.max(np.abs(result.thrust_cmd_N[window] - mg)) / mg < 2e-3


def test_bounds_hold_at_every_step(takeoff):
    _, loop, r = takeoff
    gains = loop.controller.flight.attitude_gains
    smax = loop.plant.rotors.max_speed_rad_s
    assert np.all((r.thrust_cmd_N >= 0.1) & (r.thrust_cmd_N <= 11.5))
    assert np.all(np.abs(r.torque_cmd_Nm) <= gains.outer_limit_array)
    assert np.all((r.rotor_speed_rad_s >= 0.0) & (r.rotor_speed_rad_s <= smax))
    assert not r.rotor_saturated.any() and not r.thrust_clamped.any()
    assert np.all(np.abs(r.arm_torque_Nm) <= 2.0)
    np.testing.assert_allclose(r.thrust_applied_N, r.thrust_cmd_N, rtol=1e-12)
    assert np.ptp(r.thrust_cmd_N) > 1.0  # it took off: the bounds were tested in flight


def test_switch_is_bumpless(takeoff):
    _, _, r = takeoff
    k = int(np.argmax(r.load_mass_estimate_kg > 0.0))
    jumps = np.abs(np.diff(r.thrust_cmd_N[k - 50 : k + 50]))
    assert np.max(jumps) < 1e-3
    # Times come from the step index: the estimate made at t = 10.000 s is in use from the
    # next step on (accumulating 10 000 × 0.001 s would have given 9.999999999999897 s).
    assert k == 10001 and r.t_s[k] == 10.001 and r.t_s[k - 1] == 10.0
    assert np.all(r.t_s == np.arange(r.n_samples) * DT)


def test_estimator_window_holds_exactly_the_window_samples(takeoff):
    """The estimate is the mean of u (R e3)·e3 / g over the 4000 samples of [6, 10) s, no
    more, minus the vehicle's mass without load (from the recorded commands and attitudes;
    quaternion xyzw in q[3:7])."""
    model, loop, r = takeoff
    window = (r.t_s >= 6.0 - 1e-12) & (r.t_s < 10.0 - 1e-12)
    assert window.sum() == 4000
    x, y = r.q[window, 3], r.q[window, 4]
    vertical = 1.0 - 2.0 * (x * x + y * y)  # (R e3)·e3
    mean_kg = np.mean(r.thrust_cmd_N[window] * vertical) / model.gravity_m_s2
    expected = mean_kg - loop.controller.flight.mass_without_load_kg
    assert r.load_mass_estimate_kg[-1] == pytest.approx(expected, rel=1e-12, abs=1e-15)
    wider = window | ((r.t_s >= 10.0 - 1e-12) & (r.t_s < 10.5))  # one more half second
    other = (np.mean(r.thrust_cmd_N[wider] * (1.0 - 2.0 * (r.q[wider, 3] ** 2
                                                           + r.q[wider, 4] ** 2)))
             / model.gravity_m_s2 - loop.controller.flight.mass_without_load_kg)
    assert abs(other - expected) > 1e-9  # the window's bounds matter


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
    scenario = qm.Scenario(
        name="tilted", duration_s=n_steps * DT, dt_s=DT, estimate_load=False,
        load_mass_true_kg=LOAD_KG, load_mass_estimate_initial_kg=LOAD_KG,
        pd_world_m=(0.0, 0.0, 1.0), disturbances=(), arm_targets=(),
        initial=qm.scenario.InitialState(position_world_m=(0.0, 0.0, 1.0),
                                         quat_wxyz=tuple(float(c) for c in tilted),
                                         angular_velocity_body_rad_s=(0.5, -0.2, 0.1)))
    result = qm.simulate(scenario, loop=loop)
    assert result.n_samples == n_steps and result.diagnostic is None
    return np.concatenate([result.q, result.v], axis=1)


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
