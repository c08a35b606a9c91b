"""A controller written outside the package flies through the same runner, results, metrics,
plots and animation as the paper's (the Controller interface is all it needs)."""

from __future__ import annotations

import math

import numpy as np
import pytest

import quadmanip as qm
from quadmanip.closed_loop import ClosedLoop
from quadmanip.errors import InterfaceError
from quadmanip.interfaces import Command, Measurement, Reference

MASS_KG = 0.79  # body + arm + the scenario's load: this controller is told the truth
G = 9.81


class HoverPD:
    """A plain cascaded PD: position → thrust direction → attitude PD; arm joint PD.
    No integrals, no estimator, no Γarm feed-forward; state: the number of steps taken."""

    log_signals = ("accel_cmd_m_s2",)

    def initial_state(self, measurement: Measurement, load_mass_estimate_kg: float) -> int:
        return 0

    def flown_mass_kg(self, state) -> float:
        """The mass [kg] the thrust is computed for."""
        return MASS_KG

    def advanced(self, state):
        """The state after one step."""
        return state + 1

    def switch_load_estimate(self, state, load_mass_kg, measurement, reference):
        return state

    def compute(
        self, state: int, measurement: Measurement, reference: Reference, dt_s: float
    ) -> tuple[Command, int]:
        m = measurement
        e = m.position_world_m - reference.position_world_m
        accel = -4.0 * e - 3.0 * m.velocity_world_m_s
        f = self.flown_mass_kg(state) * (accel + np.array([0.0, 0.0, G]))
        rot = qm.quaternion.rotation_matrix(m.quat_wxyz)
        z_body = rot[:, 2]
        thrust = float(f @ z_body)
        b3 = f / np.linalg.norm(f)
        tilt_error_body = rot.T @ np.cross(z_body, b3)
        yaw = math.atan2(rot[1, 0], rot[0, 0])
        torque = 0.5 * tilt_error_body - 0.08 * m.rate_body_rad_s
        torque[2] = -0.05 * (yaw - reference.yaw_rad) - 0.01 * m.rate_body_rad_s[2]
        arm = 0.2 * (reference.arm_targets_rad - m.arm_angles_rad) - 0.02 * m.arm_rates_rad_s
        return Command(thrust, torque, arm, (accel,)), self.advanced(state)


@pytest.fixture(scope="module")
def flown():
    scenario = qm.Scenario(name="outside_hover", duration_s=8.0, estimate_load=False)
    model = qm.QuadManipModel.from_params()
    model.set_load_mass(scenario.load_mass_true_kg)
    loop = ClosedLoop(qm.Plant(model), HoverPD())
    return scenario, qm.simulate(scenario, loop=loop)


def test_the_outside_controller_reaches_the_set_point(flown):
    scenario, result = flown
    assert result.diagnostic is None
    final = result.position_world_m()[-1]
    assert np.linalg.norm(final - np.array(scenario.pd_world_m)) < 0.02
    # Its own log signal is recorded: its PD law at each recorded state (the loop handed it
    # the measurement of that state); what it does not declare stays NaN.
    error = result.position_world_m() - np.array(scenario.pd_world_m)
    law = -4.0 * error - 3.0 * result.velocity_world_m_s()
    np.testing.assert_allclose(result.accel_cmd_m_s2, law, atol=1e-12)
    assert np.abs(law).max() > 1.0  # it flew to the set point: the law was not idle
    assert np.all(np.isnan(result.gamma_arm_hat_Nm))
    # The commands it gave are what the recorder holds, and the rotors produced them.
    np.testing.assert_allclose(result.thrust_applied_N, result.thrust_cmd_N, rtol=1e-9)


def test_results_metrics_plots_and_animation_work_for_it(flown, tmp_path):
    from quadmanip.outputs import write_run_outputs

    _, result = flown
    metrics = result.metrics()
    assert metrics["finite"] and metrics["final_position_error_m"] < 0.02
    written = write_run_outputs(result, tmp_path / "run")
    for name in ("metrics.json", "trajectory.npz", "fig3.png", "fig4.png", "animation.html"):
        assert name in written and written[name].stat().st_size > 0
    loaded = qm.SimulationResult.load(written["trajectory.npz"])
    np.testing.assert_array_equal(loaded.q, result.q)


def test_a_batch_of_64_outside_controllers_equals_their_runs_alone():
    """64 hovers from different starts, each with its own PD loop, in one simulate_batch (one
    clock with the built-in vehicles), equal to simulate(loop=...) of each."""
    rng = np.random.default_rng(5)
    base = qm.Scenario(name="outside_hover", duration_s=0.3, estimate_load=False)
    scenarios = [
        base.replace(initial=qm.scenario.InitialState(
            position_world_m=tuple(float(x) for x in (0.0, 0.0, 1.0) + 0.1 * rng.normal(size=3))))
        for _ in range(64)
    ]

    def loop():
        model = qm.QuadManipModel.from_params()
        model.set_load_mass(base.load_mass_true_kg)
        return ClosedLoop(qm.Plant(model), HoverPD())

    batch = qm.simulate_batch(scenarios + [base], loops=[loop() for _ in scenarios] + [None])
    for scenario, result in zip(scenarios, batch, strict=False):
        alone = qm.simulate(scenario, loop=loop())
        assert np.array_equal(result.q, alone.q) and np.array_equal(result.t_s, alone.t_s)
        assert np.array_equal(result.accel_cmd_m_s2, alone.accel_cmd_m_s2)
    assert np.array_equal(batch[-1].q, qm.simulate(base).q)  # the paper's vehicle beside them
    starts = np.array([r.q[0, :3] for r in batch[:64]])
    assert np.ptp(starts[:, 0]) > 0.05  # the 64 flights differ


class _HoverWithEstimate(HoverPD):
    """HoverPD flying the mass it is told: the vehicle without load plus the estimate."""

    mass_without_load_kg = 0.68

    def initial_state(self, measurement, load_mass_estimate_kg):
        return 0, self.mass_without_load_kg + load_mass_estimate_kg

    def switch_load_estimate(self, state, load_mass_kg, measurement, reference):
        return state[0], self.mass_without_load_kg + load_mass_kg

    def flown_mass_kg(self, state) -> float:
        return state[1]

    def advanced(self, state):
        return state[0] + 1, state[1]


def _estimating_scenario():
    return qm.Scenario(name="outside_estimating", duration_s=10.5)  # estimate_load = true


def test_build_closed_loop_gives_an_outside_controller_the_scenarios_load_estimator():
    """The README's recipe: the load estimate of a scenario with estimate_load = true reaches
    a controller of one's own (the truth is 0.110 kg; the estimator runs over [6, 10) s)."""
    scenario = _estimating_scenario()
    loop = qm.simulation.build_closed_loop(scenario, controller=_HoverWithEstimate())
    result = qm.simulate(scenario, loop=loop)
    assert result.diagnostic is None
    assert result.load_mass_estimate_kg[0] == 0.0
    assert result.load_mass_estimate_kg[-1] == pytest.approx(0.110, rel=0.01)


class PythonWindow:
    """The window estimator under another type: run from Python after each compute (the
    interfaces' hand-over rule) where the engine compiles the window estimator."""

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


def test_an_estimating_loop_flies_the_compiled_window_estimator_as_its_python_twin():
    """build_closed_loop's window estimator with a controller of one's own flies on the
    engine's compiled estimator on the controller's thrust, each estimate handed to the
    controller's switch_load_estimate: the same flight, estimates and unclipped estimates to
    the bit as the estimator run from Python (ThrustAverageEstimator under another type),
    alone and as rows of a batch of 6 (different starts) beside the paper's vehicle."""
    from quadmanip.simulation import build_closed_loop

    base = _estimating_scenario().replace(duration_s=11.0)
    scenarios = [base.replace(initial=qm.scenario.InitialState(
        position_world_m=(0.0, 0.0, 0.02 * i))) for i in range(6)]
    loops = [build_closed_loop(sc, controller=_HoverWithEstimate()) for sc in scenarios]
    batch = qm.simulate_batch(scenarios + ["paper"], loops=loops + [None])
    for sc, result in zip(scenarios, batch, strict=False):
        compiled = build_closed_loop(sc, controller=_HoverWithEstimate())
        python = ClosedLoop(compiled.plant, compiled.controller,
                            PythonWindow(compiled.estimator))
        reference = qm.simulate(sc, loop=python)
        for name in ("q", "v", "thrust_cmd_N", "rotor_speed_rad_s", "load_mass_estimate_kg",
                     "load_mass_estimate_unclipped_kg"):
            assert np.array_equal(getattr(result, name), getattr(reference, name),
                                  equal_nan=True), name
        alone = qm.simulate(sc, loop=build_closed_loop(sc, controller=_HoverWithEstimate()))
        assert np.array_equal(alone.q, result.q)
        # the estimate reached the controller at the switch (10 s): 0.110 kg within 1 %
        assert result.load_mass_estimate_kg[-1] == pytest.approx(0.110, rel=0.01)
        assert np.all(result.load_mass_estimate_kg[result.t_s < 10.0 - 1e-9] == 0.0)
    assert np.array_equal(batch[-1].q, qm.simulate("paper").q)


def test_a_batch_controller_without_switch_load_estimate_cannot_fly_an_estimator():
    from quadmanip.engine.outside import build_outside_vehicles
    from quadmanip.estimation.thrust_average import ThrustAverageEstimator
    from quadmanip.interfaces import PerVehicle

    class NoSwitch:  # a batch controller that takes no load estimate
        signals, state_size = (), 0
        mass_without_load_kg = torque_limit_body_Nm = None

        def initial_state(self, measurement, load_mass_estimate_kg, state_out):
            pass

        def compute(self, state, measurement, reference, dt_s, out):
            out.thrust_N[:] = 7.7

    sc = _estimating_scenario()
    window = ThrustAverageEstimator((6.0, 10.0), 10.0, 0.68, 9.81)
    builder = qm.engine.VehicleBuilder(qm.VehicleParams())
    with pytest.raises(InterfaceError, match=r"NoSwitch flies with a load estimator but has "
                                             r"no switch_load_estimate"):
        build_outside_vehicles(builder, [sc], NoSwitch(), [qm.ControllerConfig()], ["clip"],
                               None, [window])
    assert build_outside_vehicles(builder, [sc], PerVehicle([_HoverWithEstimate()]),
                                  [qm.ControllerConfig()], ["clip"], None, [window])


def test_a_loop_without_estimator_on_an_estimating_scenario_is_not_silent():
    """ClosedLoop(plant, controller) has no estimator: on a scenario that asks for one, the
    run says the estimate will stay at its initial value, and how to get the estimator."""
    scenario = _estimating_scenario()
    model = qm.QuadManipModel.from_params()
    loop = ClosedLoop(qm.Plant(model), _HoverWithEstimate())
    with pytest.warns(UserWarning, match=r"no load estimator.*build_closed_loop\(scenario, "):
        result = qm.simulate(scenario, loop=loop)
    assert np.all(result.load_mass_estimate_kg == 0.0)


def test_the_optional_controller_attributes_are_read_once_and_checked():
    """mass_without_load_kg and torque_limit_body_Nm are optional (ControllerOptions): absent,
    the loop takes the vehicle's mass and the paper's bound; present, they are checked, and a
    bad value is refused naming it before anything flies; the motor lag starts the rotors at
    the speeds that hover the declared mass."""
    from quadmanip.engine import paper_step as ps
    from quadmanip.interfaces import ControllerOptions, controller_options

    assert controller_options(HoverPD()) == ControllerOptions(None, None)

    class Declared(HoverPD):
        mass_without_load_kg = 0.7
        torque_limit_body_Nm = (0.4, 0.4, 0.1)

    assert controller_options(Declared()) == ControllerOptions(0.7, (0.4, 0.4, 0.1))
    for name, bad, match in (("mass_without_load_kg", -1.0, "positive finite mass"),
                             ("mass_without_load_kg", "heavy", "positive finite mass"),
                             ("torque_limit_body_Nm", (0.4, 0.4), "three positive finite"),
                             ("torque_limit_body_Nm", (0.4, math.inf, 0.1),
                              "three positive finite")):
        wrong = type("Wrong", (HoverPD,), {name: bad})()
        with pytest.raises(InterfaceError, match=rf"{name} = .* {match}"):
            controller_options(wrong)
        scenario = qm.Scenario(name="wrong", duration_s=0.05, estimate_load=False)
        model = qm.QuadManipModel.from_params()
        with pytest.raises(InterfaceError, match=name):
            qm.simulate(scenario, loop=ClosedLoop(qm.Plant(model), wrong))
    # the declared mass sets the rotors' initial speeds (motor lag on)
    scenario = qm.Scenario(name="lag", duration_s=0.01, estimate_load=False)
    model = qm.QuadManipModel.from_params()
    rotors = qm.Plant(model).rotors
    for controller, mass in ((Declared(), 0.7), (HoverPD(), model.total_mass_kg
                                                 - model.load_mass_kg)):
        loop = ClosedLoop(qm.Plant(model), controller, motor_lag=0.02)
        session = qm.simulation.open_session(scenario, loop=loop)  # before its first step
        speed = session.data.x[0, ps.X_SPEED:ps.X_SPEED + 4]
        session.close()
        hover = math.sqrt(mass * model.gravity_m_s2 / (4.0 * rotors.thrust_coefficient_N_s2))
        assert np.allclose(speed, min(hover, rotors.max_speed_rad_s))
