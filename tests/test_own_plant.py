"""A plant of yours (the plant interface: ``step``, ``set_load_mass``, ``model``, ``rotors``)
takes the engine's plant steps: ``simulate(plant_factory=...)`` and a loop of your own
controller on your plant fly on the engine's compiled laws, mixer and motors, its timing,
events, recorder and stop rule, with only the plant step in Python.

The yardstick is a plant of yours that is Pinocchio's plant under another type: it must give
the engine's own run to the bit (the same step, called through the interface). The MuJoCo
twin then flies the same way and agrees with Pinocchio's engine run."""

from __future__ import annotations

import numpy as np
import pytest
from test_outside_controller import HoverPD

import quadmanip as qm
from quadmanip import engine
from quadmanip.closed_loop import ClosedLoop
from quadmanip.engine.runner import Session
from quadmanip.errors import InterfaceError


class Wrapped:
    """Pinocchio's plant under a type of yours: every call goes to it and is counted."""

    def __init__(self, plant) -> None:
        self.inner = plant
        self.model = plant.model
        self.rotors = plant.rotors
        self.steps = 0
        self.loads: list[float] = []

    def step(self, q, v, inp, dt_s):
        self.steps += 1
        return self.inner.step(q, v, inp, dt_s)

    def set_load_mass(self, mass_kg: float) -> None:
        self.loads.append(float(mass_kg))
        self.inner.set_load_mass(mass_kg)


def _wrapped_factory(made: list, scenario: qm.Scenario | None = None):
    """A plant factory of :class:`Wrapped` plants in ``scenario``'s world (ground, air): a
    plant of yours brings its own world."""
    world = {} if scenario is None else {"ground": scenario.ground, "aero": scenario.aero}

    def factory(model, integrator):
        plant = Wrapped(qm.Plant(model, integrator=integrator, **world))
        made.append(plant)
        return plant
    return factory


def _short(name: str, duration_s: float, **changes) -> qm.Scenario:
    """Scenario ``name`` cut to ``duration_s`` [s] (its arm moves and events inside it)."""
    sc = qm.load_scenario(name)
    keep = [a for a in sc.arm_targets if a.time_s <= duration_s]
    events = [d for d in sc.disturbances if d.start_s <= duration_s]
    return sc.replace(duration_s=duration_s, arm_targets=tuple(keep),
                      disturbances=tuple(events), **changes)


@pytest.mark.parametrize("name, duration_s", [
    ("paper", 16.0),                 # the load estimate and its switch at 10 s, an arm move
    ("paper_push_2N", 31.0),          # a push from 30 s: its force goes to the plant's step
    ("paper_load_drop", 23.0),        # the true load changes: set_load_mass on the plant
    ("paper_rotor_fault", 23.0),      # a rotor fault: the rotor factors in the plant input
])
def test_a_plant_of_yours_that_is_pinocchios_gives_the_engines_run_to_the_bit(name, duration_s):
    sc = _short(name, duration_s)  # off the ground, in the scenario's air
    made: list = []
    ours = qm.simulate(sc, plant_factory=_wrapped_factory(made, sc))
    engine = qm.simulate(sc)
    [plant] = made
    # every plant step was its own: all of them, or up to the one the stop rule ended on
    end_s = sc.duration_s if engine.diagnostic is None else engine.diagnostic.time_s
    assert plant.steps == round(end_s / sc.dt_s)
    for field in ("t_s", "q", "v", "thrust_cmd_N", "rotor_speed_rad_s", "arm_torque_Nm",
                  "load_mass_estimate_kg", "load_mass_true_kg", "gamma_arm_true_Nm"):
        assert np.array_equal(getattr(ours, field), getattr(engine, field)), field
    assert (ours.diagnostic is None) == (engine.diagnostic is None)
    if engine.diagnostic is not None:  # the load drop tumbles the paper's controller
        assert ours.diagnostic.cause == engine.diagnostic.cause
    if name == "paper_load_drop":  # the drop (at 22 s, to no load) reached the plant of yours
        assert plant.loads == [0.0] and plant.model.load_mass_kg == 0.0
    else:  # it was built carrying the true load, which stayed
        assert plant.loads == [] and plant.model.load_mass_kg == sc.load_mass_true_kg


class CountingPlant(qm.Plant):
    """Pinocchio's plant as a subclass of yours (its contact is Plant's): counts its steps."""

    steps = 0

    def step(self, q, v, inp, dt_s):
        self.steps += 1
        return super().step(q, v, inp, dt_s)


def test_a_plant_subclass_that_starts_on_the_ground_steps_once_a_step():
    """The paper's vehicle starts on the ground: a subclass of Plant (a plant of yours whose
    ground contact the engine sees) takes exactly one step per step of the run, and the run
    is the engine's own to the bit."""
    sc = _short("paper", 3.0, estimate_load=False)
    made: list = []

    def factory(model, integrator):
        made.append(CountingPlant(model, integrator=integrator, ground=sc.ground, aero=sc.aero))
        return made[-1]

    ours = qm.simulate(sc, plant_factory=factory)
    assert made[0].contact is not None and made[0].steps == sc.n_steps
    engine_run = qm.simulate(sc)
    for field in ("q", "v", "thrust_cmd_N", "rotor_speed_rad_s"):
        assert np.array_equal(getattr(ours, field), getattr(engine_run, field)), field
    assert engine_run.q[0, 2] < 0.25  # it started within the ground's reach


def test_your_controller_on_your_plant_flies_on_the_engine_as_on_pinocchios():
    """A loop of your own controller and your plant (the engine's outside-controller path):
    the same trajectory as the loop with Pinocchio's plant, alone and in a batch of 8."""
    sc = qm.Scenario(name="outside_hover", duration_s=2.0, estimate_load=False)

    def loop(own: bool):
        model = qm.QuadManipModel.from_params()
        model.set_load_mass(sc.load_mass_true_kg)
        plant = qm.Plant(model)
        return ClosedLoop(Wrapped(plant) if own else plant, HoverPD())

    ours, theirs = loop(True), loop(False)
    a = qm.simulate(sc, loop=ours)
    b = qm.simulate(sc, loop=theirs)
    assert ours.plant.steps == sc.n_steps
    assert np.array_equal(a.q, b.q) and np.array_equal(a.accel_cmd_m_s2, b.accel_cmd_m_s2)
    batch = qm.simulate_batch([sc] * 8, loops=[loop(True) for _ in range(8)])
    for r in batch:
        assert np.array_equal(r.q, a.q)


def test_the_mujoco_twin_flies_on_the_engine_and_agrees_with_pinocchio():
    pytest.importorskip("mujoco")  # the dev extra installs it: CI runs this test
    from quadmanip.mujoco_plant import MujocoPlant

    sc = _short("paper", 17.0, ground=qm.scenario.Ground(enabled=False))
    twins: list = []

    def factory(model, integrator):
        twins.append(MujocoPlant(model))
        return twins[-1]

    twin = qm.simulate(sc, plant_factory=factory)
    pin_run = qm.simulate(sc)
    assert twin.diagnostic is None and len(twins) == 1
    assert twin.q.shape == pin_run.q.shape
    # two engines, one closed loop: the trajectories agree to round-off growth over 17 s
    assert np.abs(twin.q - pin_run.q).max() < 1e-9
    assert np.abs(twin.rotor_speed_rad_s - pin_run.rotor_speed_rad_s).max() < 1e-6
    moved = np.abs(pin_run.q[:, 7:] - pin_run.q[0, 7:]).max()
    assert moved > 0.5  # the arm moved: the comparison covers a coupled flight


class _Broken(Wrapped):
    def __init__(self, plant, kind: str) -> None:
        super().__init__(plant)
        self.kind = kind

    def step(self, q, v, inp, dt_s):
        q_next, v_next = super().step(q, v, inp, dt_s)
        if self.steps < 50:
            return q_next, v_next
        if self.kind == "shape":
            return q_next[:-1], v_next
        if self.kind == "tuple":
            return q_next
        return q_next * np.nan, v_next


@pytest.mark.parametrize("kind, message", [
    ("shape", "_Broken.step: q_next"),
    ("tuple", "_Broken.step must return (q_next, v_next)"),
])
def test_a_plant_breaking_its_interface_is_named(kind, message):
    sc = _short("paper", 1.0, estimate_load=False, ground=qm.scenario.Ground(enabled=False))
    with pytest.raises(InterfaceError, match=message.replace("(", r"\(").replace(")", r"\)")):
        qm.simulate(sc, plant_factory=lambda model, integrator: _Broken(qm.Plant(model), kind))


def test_a_plant_returning_non_finite_states_stops_the_run_with_a_diagnostic():
    sc = _short("paper", 1.0, estimate_load=False, ground=qm.scenario.Ground(enabled=False))
    result = qm.simulate(sc, plant_factory=lambda model, integrator: _Broken(qm.Plant(model),
                                                                             "nan"))
    assert result.diagnostic is not None
    assert "non-finite state from _Broken.step" in result.diagnostic.cause
    # the 50th plant step (step k = 49) returned NaN: its start is the last good state
    assert result.diagnostic.time_s == pytest.approx(49 * sc.dt_s)
    assert np.all(np.isfinite(result.q)) and len(result.t_s) == 49
    assert np.all(np.isfinite(result.diagnostic.last_good_q))


def test_a_session_steps_a_plant_of_yours_by_hand_as_simulate_does():
    sc = _short("paper", 0.5, estimate_load=False, ground=qm.scenario.Ground(enabled=False))
    made: list = []
    [vehicle] = engine.build_vehicles([sc], [qm.ControllerConfig()], qm.VehicleParams())
    vehicle.own_plant = _wrapped_factory(made)(qm.QuadManipModel.from_params(), "rkmk4")
    session = Session([vehicle])
    while session.step():
        pass
    session.close()
    by_hand = vehicle.result(0.0)
    assert np.array_equal(by_hand.q, qm.simulate(sc).q) and made[0].steps == sc.n_steps
