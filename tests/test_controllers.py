"""Controller variants: the registry, the pieces (reaction wrench, torque observer, geometric
law) checked against physics, and every variant flown through the same runner."""

from __future__ import annotations

import numpy as np
import pytest

import quadmanip as qm
from quadmanip.closed_loop import ClosedLoop
from quadmanip.controllers import (
    VARIANT_NAMES,
    VARIANTS,
    ArmReaction,
    ComposedController,
    GeometricGains,
    TorqueObserver,
    composite_inertia_body,
    geometric_attitude_law,
)
from quadmanip.errors import ParameterError, ScenarioError
from quadmanip.interfaces import Measurement, Reference
from quadmanip.load_dependent import LoadDependentModel
from quadmanip.scenario import ArmTarget, load_scenario
from quadmanip.simulation import ControllerConfig, build_closed_loop

EXPECTED = {
    "paper",
    "no_feedforward",
    "no_estimation",
    "pivot_literal",
    "online_estimation",
    "dynamic_coupling",
    "geometric",
    "disturbance_observer",
    "fault_aware",
    "stiff_observer",
    "yaw_last",
}


@pytest.fixture(scope="module")
def model():
    m = qm.QuadManipModel.from_params()
    m.set_load_mass(0.11)
    return m


def _meas(quat=(1.0, 0.0, 0.0, 0.0), rate=(0.0, 0.0, 0.0), arm=(0.0, 0.0, 0.0)) -> Measurement:
    return Measurement(
        np.zeros(3), np.zeros(3), np.array(quat), np.array(rate), np.array(arm), np.zeros(3)
    )


def test_the_registry_holds_every_variant_and_each_builds_a_controller(model):
    assert set(VARIANT_NAMES) == EXPECTED
    scenario = load_scenario("paper")
    weight_N = model.total_mass_kg * model.gravity_m_s2
    at_set_point = Reference(np.array([0.0, 0.0, 1.0]))
    level = Measurement(np.array([0.0, 0.0, 1.0]), np.zeros(3), np.array([1.0, 0.0, 0.0, 0.0]),
                        np.zeros(3), np.zeros(3), np.zeros(3))
    rolled = Measurement(np.array([0.0, 0.0, 1.0]), np.zeros(3),
                         qm.quaternion.from_axis_angle(np.array([1.0, 0.0, 0.0]), 0.1),
                         np.zeros(3), np.zeros(3), np.zeros(3))
    for name, variant in VARIANTS.items():
        controller, estimator = variant.build(
            scenario, model, qm.VehicleParams(), ControllerConfig()
        )
        # The Controller methods, called: at the set point, level, at rest, told the true load,
        # it asks for the weight and no torque; rolled by +0.1 rad it torques back (−x), but
        # for pivot_literal, whose pivot-form Γ̂arm outweighs that on a free flyer (the run
        # built to diverge in tests/test_faults.py).
        state = controller.initial_state(level, 0.11)
        cmd, state = controller.compute(state, level, at_set_point, 1e-3)
        assert cmd.thrust_N == pytest.approx(weight_N, rel=1e-9), name
        assert cmd.torque_body_Nm.shape == (3,) and cmd.arm_torque_Nm.shape == (3,), name
        np.testing.assert_allclose(cmd.torque_body_Nm, 0.0, atol=1e-12, err_msg=name)
        assert len(cmd.log) == len(controller.log_signals), name
        tilted, _ = controller.compute(controller.initial_state(rolled, 0.11), rolled,
                                       at_set_point, 1e-3)
        assert (tilted.torque_body_Nm[0] < -1e-4) == (name != "pivot_literal"), (
            name, tilted.torque_body_Nm)
        # a lighter estimate never asks for more thrust
        lighter = controller.switch_load_estimate(state, 0.0, level, at_set_point)
        assert controller.compute(lighter, level, at_set_point, 1e-3)[0].thrust_N <= (
            cmd.thrust_N + 1e-9), name
        assert (estimator is None) == (name == "no_estimation"), name
        assert variant.summary and variant.certified


def test_reaction_wrench_is_the_rate_of_the_arm_momentum(model):
    """RNEA's base rows with the base still are d/dt of the momentum M_ba θ̇ the arm gives the
    system: at θ̇ = 0 exactly M_ba θ̈ (Pinocchio's mass matrix at the same load)."""
    reaction = ArmReaction(model)
    vehicle = LoadDependentModel(model)
    q = model.configuration([0, 0, 1], [1, 0, 0, 0], [0.3, 1.1, -0.4])
    accel = np.array([2.0, -1.0, 3.0])
    for load in (0.0, 0.11):
        force, torque = reaction.reaction(q, np.zeros(3), accel, load)
        m = vehicle.mass_matrix(q, load)
        expected = m[:6, model.layout.arm_v] @ accel
        np.testing.assert_allclose(np.r_[force, torque], expected, atol=1e-12)
    # no motion, no reaction (gravity is the static Γarm, added by the controller)
    force, torque = reaction.reaction(q, np.zeros(3), np.zeros(3), 0.11)
    assert np.allclose(force, 0) and np.allclose(torque, 0)
    # with rates: central difference of the momentum along the motion
    rates, h = np.array([0.5, -0.7, 0.9]), 1e-6
    lay = model.layout

    def momentum(theta):
        qq = q.copy()
        qq[lay.arm_q] = theta
        return vehicle.mass_matrix(qq, 0.11)[:6, lay.arm_v] @ rates

    theta = q[lay.arm_q]
    numeric = (momentum(theta + h * rates) - momentum(theta - h * rates)) / (2 * h)
    force, torque = reaction.reaction(q, rates, np.zeros(3), 0.11)
    # the base frame does not move: the momentum rate is the reaction
    np.testing.assert_allclose(np.r_[force, torque], numeric, atol=1e-7)


def test_torque_observer_finds_a_constant_bias_with_its_bandwidth():
    """A rigid body J ẇ = Γ + d under a PD: d̂ follows d as a first-order lag of 1/L."""
    j = np.diag([0.0043, 0.0043, 0.0045])
    obs = TorqueObserver(j, bandwidth_rad_s=20.0)
    bias = np.array([0.05, -0.08, 0.03])
    w = np.zeros(3)
    state = obs.initial_state(_meas(rate=w))
    dt, history = 1e-4, []
    for _ in range(int(0.5 / dt)):
        meas = _meas(rate=w)
        d_hat = obs.estimate(state, meas)
        torque = -0.05 * w - d_hat
        state = obs.update(state, meas, torque, np.zeros(3), dt)
        w = w + dt * np.linalg.solve(j, torque + bias - np.cross(w, j @ w))
        history.append(d_hat)
    history = np.array(history)
    t_tau = int(0.05 / dt)  # one time constant 1/L
    np.testing.assert_allclose(history[t_tau], (1 - np.exp(-1)) * bias, rtol=0.02)
    np.testing.assert_allclose(history[-1], bias, rtol=1e-3)
    # clipped to its limit (anti-windup)
    big = TorqueObserver(j, 20.0, (0.01, 0.01, 0.01))
    s = big.initial_state(_meas())
    assert np.all(np.abs(big.estimate(s, _meas(rate=(50.0, -50.0, 50.0)))) <= 0.01 + 1e-15)
    with pytest.raises(ParameterError, match="inertia_body_kg_m2"):
        TorqueObserver(-j)


def test_geometric_law_restores_a_small_rotation_and_cancels_the_arm_torque():
    gains = GeometricGains()
    law = geometric_attitude_law(gains, np.eye(3) * 0.004, np.array([0.4053, 0.4053, 0.154]))
    angle = 0.01
    q = qm.quaternion.from_axis_angle(np.array([1.0, 0.0, 0.0]), angle)
    out = law(_meas(quat=q), np.array([1.0, 0, 0, 0]), np.array([0.02, 0.0, 0.0]))
    np.testing.assert_allclose(out.torque_body_Nm[0], -gains.kR * np.sin(angle) - 0.02, rtol=1e-9)
    assert abs(out.torque_body_Nm[1]) < 1e-12 and abs(out.torque_body_Nm[2]) < 1e-12
    far = law(
        _meas(quat=qm.quaternion.from_axis_angle(np.array([0, 1.0, 0]), 2.0)),
        np.array([1.0, 0, 0, 0]),
        np.zeros(3),
    )
    assert np.all(np.abs(far.torque_body_Nm) <= [0.4053, 0.4053, 0.154])


def test_composed_controller_without_extras_is_the_paper_controller(model):
    """The composition calls the same laws: with no coupling and no observer its commands are
    the paper controller's, step by step, through an arm move and a load hand-over."""
    scenario = load_scenario("paper").replace(
        duration_s=1.0,
        arm_targets=(ArmTarget(0.0, (0.5, 1.0, 0.5)),),
        estimator_window_start_s=0.2,
        estimator_window_end_s=0.5,
        switch_time_s=0.5,
        disturbances=(),
    )
    paper_loop = build_closed_loop(scenario)
    composed = ComposedController(paper_loop.controller.flight, paper_loop.controller.arm_servo)
    loop = ClosedLoop(paper_loop.plant, composed, paper_loop.estimator)
    a = qm.simulate(scenario)
    b = qm.simulate(scenario, loop=loop)
    np.testing.assert_allclose(b.torque_cmd_Nm, a.torque_cmd_Nm, atol=1e-12)
    np.testing.assert_allclose(b.thrust_cmd_N, a.thrust_cmd_N, atol=1e-12)
    np.testing.assert_allclose(b.q, a.q, atol=1e-12)
    assert a.load_mass_estimate_kg[-1] > 0.05  # the hand-over happened


TUMBLE_ON_ARM_MOVE = {"no_feedforward", "pivot_literal"}
"""The paper's point (and README, difference 3): without Γ̂arm, or with the pivot form in
flight, the soft attitude loop cannot hold the arm's torque."""


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_each_variant_flies_a_short_arm_move(name):
    """Every variant through the same runner, plant and limits: a 3 s flight with an arm move
    from hover at the set point, knowing the load. The ablations of the Γ̂arm model tumble;
    every other variant stays near the set point within the torque bounds."""
    scenario = load_scenario("paper").replace(
        duration_s=3.0,
        record_every=10,
        controller=name,
        estimate_load=False,
        load_mass_estimate_initial_kg=0.11,
        initial=qm.scenario.InitialState(position_world_m=(0.0, 0.0, 1.0)),
        arm_targets=(ArmTarget(0.5, (0.0, 0.6, 0.3)),),
        disturbances=(),
    )
    result = qm.simulate(scenario)
    if name in TUMBLE_ON_ARM_MOVE:
        assert result.diagnostic is not None and "tilt" in result.diagnostic.cause
        return
    assert result.diagnostic is None
    assert result.metrics()["max_abs_torque_Nm"][2] <= 0.154 + 1e-9
    err = np.linalg.norm(result.position_error_m(), axis=1)
    assert err.max() < 0.5, (name, err.max())


def test_scenario_chooses_the_variant_and_refuses_an_unknown_one(tmp_path):
    path = tmp_path / "geo.toml"
    path.write_text('base = "paper"\nname = "geo"\ncontroller = "geometric"\n')
    scenario = qm.load_scenario(path)
    assert scenario.controller == "geometric"
    loop = build_closed_loop(scenario)
    assert type(loop.controller).__name__ == "GeometricController"
    assert 'controller = "geometric"' in scenario.to_toml()
    assert qm.load_scenario("paper").controller == "paper"
    path.write_text('base = "paper"\ncontroller = "best"\n')
    with pytest.raises(ScenarioError, match="'best'.*paper"):
        qm.load_scenario(path)
    path.write_text('base = "paper"\nplant = "gimbal"\n')
    with pytest.raises(ScenarioError, match="'gimbal'.*pivot"):
        qm.load_scenario(path)


def test_stiff_variant_is_marked_uncertified_and_its_gains_fail_the_theorem(model):
    from quadmanip.control.certifier import certify_gains
    from quadmanip.controllers import STIFF_ATTITUDE_GAINS, STIFF_POSITION_GAINS

    assert "uncertified" in VARIANTS["stiff_observer"].certified
    assert "uncertified" in VARIANTS["yaw_last"].certified
    assert not certify_gains(model, STIFF_ATTITUDE_GAINS, STIFF_POSITION_GAINS).passed
    assert certify_gains(model).passed  # the observer variant flies the paper's gains
    j = composite_inertia_body(model)
    assert np.all(np.linalg.eigvalsh(j) > 0)
