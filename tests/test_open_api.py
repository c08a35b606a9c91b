"""The open API checks what it is handed, when it is handed it: user controllers, plants,
sensors, estimators and events, their return values, the events of ``quadmanip.events``, the
batch and sweep entry points. Each refusal is a QuadmanipError naming the argument or the
component, the value and what is accepted; none is a raw AttributeError / TypeError /
IndexError and none is reported as a divergence of the vehicle.
"""

from __future__ import annotations

import math
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest

import quadmanip as qm
from quadmanip.closed_loop import ClosedLoop
from quadmanip.errors import InterfaceError, QuadmanipError
from quadmanip.events import LoadChange, Push, RotorFault, SensorNoise
from quadmanip.interfaces import Command
from quadmanip.sweep import SweepError, SweepSpec, SweepTable, sweep

SHORT = qm.Scenario(name="api", duration_s=0.05, estimate_load=False, arm_targets=(),
                    disturbances=(), load_mass_estimate_initial_kg=0.11)  # fmt: skip


class Hover:
    """A valid controller (hover thrust, no torques); subclasses break one thing."""

    log_signals = ()

    def initial_state(self, measurement, load_mass_estimate_kg):
        return None

    def switch_load_estimate(self, state, mass_kg, measurement, reference):
        return state

    def compute(self, state, m, reference, dt_s):
        return Command(7.7, np.zeros(3), np.zeros(3)), state


def _loop(controller=None, **kwargs):
    model = qm.QuadManipModel.from_params()
    return ClosedLoop(qm.Plant(model), controller or Hover(), **kwargs)


def test_a_valid_outside_controller_flies():
    result = qm.simulate(SHORT, loop=_loop())
    assert result.diagnostic is None and result.n_samples > 0


# ------------------------------------------------------------------ components' methods
class NoCompute:
    log_signals = ()

    def initial_state(self, m, e):
        return None

    def switch_load_estimate(self, s, k, m, r):
        return s


class NoMeasure:
    pass


class NoEstimate:
    def initial_state(self):
        return None

    def update(self, state, t_s, thrust_N, m):
        return state


@pytest.mark.parametrize(
    "build, needle",
    [
        (lambda: _loop(NoCompute()), "NoCompute does not implement"),
        (lambda: _loop(sensors=NoMeasure()), "missing measure"),
        (lambda: _loop(estimator=NoEstimate()), "missing estimate"),
        (lambda: ClosedLoop(object(), Hover()), "missing step, set_load_mass"),
        (lambda: _loop(type("L", (Hover,), {"log_signals": ("nope",)})()), "names 'nope'"),
        (lambda: _loop(type("L", (Hover,), {"log_signals": "thrust_cmd_N"})()), "sequence"),
    ],
)
def test_a_component_missing_its_interface_is_refused_at_construction(build, needle):
    with pytest.raises(InterfaceError, match=needle):
        build()


# ---------------------------------------------------------------- components' returns
def _command(thrust=7.7, torque=(0.0, 0.0, 0.0), arm=(0.0, 0.0, 0.0), log=()):
    return Command(thrust, np.asarray(torque, dtype=float) if torque is not None else None,
                   np.asarray(arm, dtype=float) if arm is not None else None, log)  # fmt: skip


@pytest.mark.parametrize(
    "returned, needle",
    [
        (lambda: (_command(torque=(0.0, 0.0)),), "must return"),
        (lambda: (_command(torque=(0.0, 0.0)), None),
         r"torque_body_Nm must be an array of shape \(3,\)"),
        (lambda: (_command(arm=(0.0, 0.0, 0.0, 0.0)), None), r"arm_torque_Nm must be an array"),
        (lambda: (_command(thrust=math.nan), None), "thrust_N"),
        (lambda: (_command(thrust="7"), None), "thrust_N"),
        (lambda: (_command(torque=(math.nan, 0, 0)), None), "torque_body_Nm must be finite"),
        (lambda: (_command(log=(1.0,)), None), "Command.log has 1 values"),
        (lambda: ((7.7, [0, 0, 0], [0, 0, 0]), None), "its command is"),
        (lambda: None, "must return"),
    ],
)  # fmt: skip
def test_a_wrong_command_is_named_not_reported_as_a_divergence(returned, needle):
    class Broken(Hover):
        def compute(self, state, m, reference, dt_s):
            return returned()

    with pytest.raises(InterfaceError, match=needle) as exc:
        qm.simulate(SHORT, loop=_loop(Broken()))
    assert "Broken.compute" in str(exc.value)


class Estimator:
    def __init__(self, value):
        self.value = value

    def initial_state(self):
        return None

    def update(self, state, t_s, thrust_N, m):
        return state

    def estimate(self, state):
        return self.value


@pytest.mark.parametrize("value", [math.nan, -5.0, math.inf, 1e6, "0.1", True])
def test_an_estimator_returning_an_impossible_load_is_named(value):
    with pytest.raises(InterfaceError, match=r"Estimator.estimate returned .*load mass in"):
        qm.simulate(SHORT, loop=_loop(estimator=Estimator(value)))


def test_an_estimator_returning_a_plausible_load_flies():
    result = qm.simulate(SHORT, loop=_loop(estimator=Estimator(0.1)))
    assert result.diagnostic is None


class Sensors:
    def __init__(self, wrong):
        self.wrong = wrong
        self.inner = qm.sensors.PerfectSensors(qm.QuadManipModel.from_params().layout)

    def measure(self, q, v):
        m = self.inner.measure(q, v)
        if self.wrong == "type":
            return {"position_world_m": m.position_world_m}
        from dataclasses import replace

        return replace(m, quat_wxyz=np.zeros(3))


@pytest.mark.parametrize("wrong, needle", [("type", "must return a Measurement"),
                                           ("shape", r"quat_wxyz must be an array of shape")])
def test_sensors_returning_the_wrong_thing_are_named(wrong, needle):  # fmt: skip
    with pytest.raises(InterfaceError, match=needle):
        qm.simulate(SHORT, loop=_loop(sensors=Sensors(wrong)))


# ------------------------------------------------------------------------------ events
@pytest.mark.parametrize(
    "build, needle",
    [
        (lambda: Push((0.5, math.nan, 0.0), 0.0, 0.1), r"Push.force_world_N\[1\]"),
        (lambda: Push((0.5, 0.0), 0.0, 0.1), "Push.force_world_N"),
        (lambda: Push((0.5, 0.0, 0.0), 0.0, -0.04), "Push.duration_s = -0.04"),
        (lambda: Push((0.5, 0.0, 0.0), 0.0, 0.0), "Push.duration_s = 0.0"),
        (lambda: Push((0.5, 0.0, 0.0), -1.0, 0.1), "Push.start_s"),
        (lambda: Push((5e3, 0.0, 0.0), 0.0, 0.1), r"\[-1000, 1000\] N"),
        (lambda: Push((0.5, 0.0, 0.0), 0.0, 0.1, frame=""), "Push.frame"),
        (lambda: Push((0.5, 0.0, 0.0), 0.0, 0.1, point_local_m="x"), "Push.point_local_m"),
        (lambda: RotorFault(0, 0.7, 1.0), r"RotorFault.rotor .* = 0 .* \[1, 4\]"),
        (lambda: RotorFault(5, 0.7, 1.0), r"RotorFault.rotor .* = 5"),
        (lambda: RotorFault(True, 0.7, 1.0), "RotorFault.rotor"),
        (lambda: RotorFault(1.0, 0.7, 1.0), "RotorFault.rotor"),
        (lambda: RotorFault(1, -1.0, 1.0), "RotorFault.thrust_factor = -1.0"),
        (lambda: RotorFault(1, 3.0, 1.0), "RotorFault.thrust_factor = 3.0"),
        (lambda: RotorFault(1, 0.7, math.nan), "RotorFault.start_s"),
        (lambda: LoadChange(-0.1, 1.0), "LoadChange.mass_kg = -0.1"),
        (lambda: LoadChange(0.1, math.inf), "LoadChange.start_s"),
        (lambda: SensorNoise("loud"), "SensorNoise.noise"),
    ],
)
def test_bad_events_are_refused_when_they_are_made(build, needle):
    with pytest.raises(QuadmanipError, match=needle):
        build()


def test_a_push_on_an_unknown_frame_is_refused_before_the_run():
    push = Push((0.5, 0.0, 0.0), 0.02, 0.01, frame="no_such_frame")
    with pytest.raises(QuadmanipError, match="'no_such_frame' is not a frame of the model"):
        qm.simulate(SHORT, events=(push,))


def test_a_short_push_ends_and_rotor_one_is_rotor_one():
    """The accepted events act as documented: the push stops after its duration; fault of
    rotor 1 (not 4) lowers rotor 1's thrust."""
    sc = qm.Scenario(name="ev", duration_s=0.2, estimate_load=False, arm_targets=(),
                     disturbances=(), load_mass_estimate_initial_kg=0.11)  # fmt: skip
    plain = qm.simulate(sc)
    pushed = qm.simulate(sc, events=(Push((0.0, 0.0, 5.0), 0.05, 0.01, frame="base_link"),))
    dv = np.diff(pushed.v[:, 2] - plain.v[:, 2])
    # the push's 5 N act from 0.05 s to 0.06 s; afterwards only the controller's reaction
    assert abs(dv[62:]).max() < abs(dv[50:60]).min() / 10
    faulted = qm.simulate(sc, events=(RotorFault(1, 0.5, 0.0),))
    assert faulted.thrust_applied_N[5] < plain.thrust_applied_N[5]


class Junk:
    def __init__(self, out):
        self.out = out

    def actions(self, dt_s, n_steps):
        return self.out


@pytest.mark.parametrize(
    "event, needle",
    [
        (object(), "missing actions"),
        (Junk(None), "must return a list of"),
        (Junk([(1,)]), r"returned \(1,\)"),
        (Junk([(-1, lambda w: None)]), "step index >= 0"),
        (Junk([(1.5, lambda w: None)]), "step index >= 0"),
        (Junk([(1, "act")]), "action"),
    ],
)
def test_a_user_event_that_breaks_its_interface_is_named(event, needle):
    with pytest.raises(InterfaceError, match=needle):
        qm.simulate(SHORT, events=(event,))


class HalfRotorTwo:
    """An event of one's own: rotor 2 at half thrust from step 100, through the World API."""

    def actions(self, dt_s, n_steps):
        return [(100, lambda world: world.set_rotor_factor(2, 0.5))]


def test_events_of_your_own_fly_on_the_engine_as_the_scenarios_own():
    """simulate(events=...) plays them on the engine's timeline (the built-in laws flown
    compiled): a push and a fault given as events give the run of the scenario that lists
    them, to the bit; an event class of one's own acts through the World API."""
    from quadmanip.scenario.dated_events import Disturbance

    sc = qm.load_scenario("paper").replace(duration_s=2.0, estimate_load=False,
                                           arm_targets=(), disturbances=())
    push = dict(force_world_N=(1.5, 0.0, 0.5), start_s=1.2, duration_s=0.1, frame="base_link")
    listed = qm.simulate(sc.replace(disturbances=(Disturbance(**push),)))
    given = qm.simulate(sc, events=(Push(push["force_world_N"], push["start_s"],
                                         push["duration_s"], frame="base_link"),))
    assert np.array_equal(listed.q, given.q) and np.array_equal(listed.v, given.v)
    assert np.abs(listed.q - qm.simulate(sc).q).max() > 1e-4  # the push moved it
    ours = qm.simulate(sc, events=(HalfRotorTwo(),))
    fault = qm.simulate(sc, events=(RotorFault(2, 0.5, 100 * sc.dt_s),))
    assert np.array_equal(ours.q, fault.q)
    assert ours.thrust_applied_N[101] < ours.thrust_cmd_N[101] - 0.5  # rotor 2 lost half


class LoudSensors:
    def measure(self, q, v):
        raise AssertionError("never read: the engine refuses it before")


def test_an_event_that_sets_sensors_of_your_own_is_refused_with_what_to_do():
    class SetSensors:
        def actions(self, dt_s, n_steps):
            def act(world):
                world.sensors = LoudSensors()
            return [(3, act)]

    with pytest.raises(InterfaceError, match=r"LoudSensors at t = 0.003 s: the engine's "
                                             r"vehicles read perfect sensors.*sensors=\.\.\."):
        qm.simulate(SHORT, events=(SetSensors(),))


def test_a_loop_and_a_plant_factory_together_are_refused():
    loop = qm.build_closed_loop(SHORT)
    with pytest.raises(QuadmanipError, match="a loop .with its plant. or a plant_factory"):
        qm.simulate(SHORT, loop=loop, plant_factory=lambda model, integrator: loop.plant)


def test_events_must_be_a_tuple():
    with pytest.raises(QuadmanipError, match="events must be a tuple"):
        qm.simulate(SHORT, events=Push((0.0, 0.0, 1.0), 0.0, 0.01))


# --------------------------------------------------------------------- batch and sweep
@pytest.mark.parametrize("scenarios", [None, 3, "paper", SHORT])
def test_simulate_batch_refuses_what_is_not_a_list_of_scenarios(scenarios):
    from quadmanip.batch import simulate_batch

    with pytest.raises(QuadmanipError, match="scenarios must be a non-empty sequence"):
        simulate_batch(scenarios)


@pytest.mark.parametrize("threads", [0, 10**6, 1.5, True])
def test_simulate_batch_bounds_its_threads(threads):
    from quadmanip.batch import simulate_batch

    with pytest.raises(QuadmanipError, match=r"n_threads = .* \[1, 256\]"):
        simulate_batch([SHORT], n_threads=threads)


@pytest.mark.parametrize("text", ["", "\n", "a,b\n1,2\n", "flight,x\n1\n", "flight,x\nz,1\n"])
def test_read_csv_of_a_foreign_file_is_named(tmp_path, text):
    path = tmp_path / "t.csv"
    path.write_text(text)
    with pytest.raises(SweepError, match="t.csv"):
        SweepTable.read_csv(path)


def _tiny_spec(**extra):
    return SweepSpec(
        scenario={"duration_s": 0.02, "estimate_load": False, "arm_targets": [],
                  "disturbances": [], "load_mass_estimate_initial_kg": 0.11},
        grid={"yaw_rad": [0.0, 0.01]}, metrics=["max_abs_yaw_deg"], metrics_after_s=0.01,
        **extra,
    )  # fmt: skip


def test_a_shut_down_executor_is_named():
    pool = ThreadPoolExecutor(1)
    pool.shutdown()
    with pytest.raises(SweepError, match="cannot take work"):
        sweep(_tiny_spec(), executor=pool)


@pytest.mark.parametrize("value, needle", [(5, "gains.attitude.lambda = 5"),
                                           ([0.1, 0.1], "expected 3 numbers"),
                                           (["a", 1, 2], "expected 3 numbers")])
def test_sweep_gains_of_the_wrong_shape_say_so(value, needle):  # fmt: skip
    with pytest.raises(SweepError, match=needle):
        _tiny_spec(gains={"attitude": {"lambda": value}}).flights()


def test_a_duplicated_key_in_a_sweep_file_is_named(tmp_path):
    from quadmanip.sweep import load_sweep

    path = tmp_path / "dup.toml"
    path.write_text('name = "a"\n[grid]\nyaw_rad = [0.0]\nyaw_rad = [0.1]\n')
    with pytest.raises(SweepError, match="key 'grid.yaw_rad' is defined twice"):
        load_sweep(path)


@pytest.mark.parametrize("chunk", [0, -1, 10**9, 2.0, True])
def test_sweep_chunk_size_is_bounded(chunk):
    with pytest.raises(SweepError, match="chunk_size = .* is not accepted"):
        sweep(_tiny_spec(), chunk_size=chunk)


@pytest.mark.parametrize("callback", ["on_row", "on_chunk"])
def test_sweep_callbacks_must_be_callable(callback):
    with pytest.raises(SweepError, match=f"{callback} must be callable"):
        sweep(_tiny_spec(), **{callback: 3})


def test_a_float32_time_step_says_it_is_one():
    with pytest.raises(QuadmanipError, match=r"is a float32 \(0.0010000000474974513"):
        qm.Scenario(dt_s=np.float32(0.001))


def test_plant_step_with_a_force_on_an_unknown_frame_names_the_frame():
    from quadmanip.errors import ModelError
    from quadmanip.plant import ExternalForce, PlantInput

    model = qm.QuadManipModel.from_params()
    q, v = model.configuration((0.0, 0.0, 1.0)), np.zeros(model.layout.nv)
    inp = PlantInput(np.full(4, 300.0), np.zeros(3), (ExternalForce((1.0, 0.0, 0.0), "nope"),))
    with pytest.raises(ModelError, match="no frame named 'nope'; known frames"):
        qm.Plant(model).step(q, v, inp, 0.001)


def test_a_long_preparation_shows_progress(capsys):
    spec = SweepSpec(
        scenario={"duration_s": 0.02, "estimate_load": False, "arm_targets": [],
                  "disturbances": [], "load_mass_estimate_initial_kg": 0.11},
        random=[{"count": 2500, "yaw_rad": {"distribution": "uniform", "low": 0.0,
                                             "high": 0.1}}],
        metrics=["max_abs_yaw_deg"], metrics_after_s=0.01,
    )  # fmt: skip
    flights = spec.flights(progress=True)
    assert len(flights) == 2500
    err = capsys.readouterr().err
    import re

    assert "sweep: preparing" in err and re.search(r" [1-9]\d*/2500 ", err), err[-300:]


@pytest.mark.parametrize(
    "call, needle",
    [
        (lambda: sweep(123), "spec must be a SweepSpec"),
        (lambda: __import__("quadmanip.sweep").sweep.load_sweep(None), "must be a path"),
        (lambda: SweepTable.read_csv(None), "path must be the path"),
        (lambda: __import__("quadmanip.sweep").sweep.summary_figure(None), "SweepTable"),
        (lambda: __import__("quadmanip.sweep").sweep.summary_figure(
            SweepTable(("flight", "survived", "c"), [{"flight": 0, "survived": True, "c": "a"}]),
            x="flight", y="c"), "text column"),
        (lambda: __import__("quadmanip.compare").compare.compare(["paper"], variants="paper"),
         "variants must be a list"),
        (lambda: __import__("quadmanip.compare").compare.write_comparison(None, "x"),
         "runs must be a non-empty list of ComparisonRun"),
        (lambda: __import__("quadmanip.compare").compare.write_comparison([1], "x"),
         "runs must be a non-empty list of ComparisonRun"),
        (lambda: __import__("quadmanip.outputs").outputs.write_run_outputs(None, "x"),
         "result must be a SimulationResult"),
        (lambda: __import__("quadmanip.outputs").outputs.check_output_dir(None),
         "output folder must be a path"),
        (lambda: __import__("quadmanip.visualization").visualization.LiveViewer(None),
         "model must be a QuadManipModel"),
    ],
)  # fmt: skip
def test_public_entry_points_name_what_they_were_handed(call, needle, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(QuadmanipError, match=needle):
        call()
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(
    "kwargs, needle",
    [
        ({"on_sample": 5}, "on_sample must be callable"),
        ({"plant_factory": 5}, "plant_factory must be callable"),
        ({"sample_period_s": "x"}, "sample_period_s must be finite"),
    ],
)
def test_simulate_checks_its_callbacks(kwargs, needle):
    with pytest.raises(QuadmanipError, match=needle):
        qm.simulate(SHORT, **kwargs)


def test_closed_loop_motor_lag_must_be_a_number():
    with pytest.raises(QuadmanipError, match="motor_lag must be None or a time constant"):
        _loop(motor_lag="x")


@pytest.mark.parametrize("timeout", [1e300, 0.0, -1.0, math.nan, "10", True])
def test_live_viewer_timeout_is_bounded(timeout):
    from quadmanip.visualization import LiveViewer

    with pytest.raises(QuadmanipError, match=r"timeout_s = .* is not accepted: .*\(0, 600\] s"):
        LiveViewer(qm.QuadManipModel.from_params(), timeout_s=timeout)


class WrappedPlant:
    """A plant of yours around the real one; ``wrong`` breaks what step returns."""

    def __init__(self, wrong):
        self.inner = qm.Plant(qm.QuadManipModel.from_params())
        self.model, self.rotors, self.wrong = self.inner.model, self.inner.rotors, wrong

    def set_load_mass(self, mass_kg):
        self.inner.set_load_mass(mass_kg)

    def step(self, q, v, inp, dt_s):
        q_next, v_next = self.inner.step(q, v, inp, dt_s)
        if self.wrong == "one":
            return q_next
        if self.wrong == "short":
            return q_next[:3], v_next
        return q_next, v_next


@pytest.mark.parametrize("wrong, needle", [("one", "must return \\(q_next, v_next\\)"),
                                           ("short", "q_next must be an array of shape")])
def test_a_plant_returning_the_wrong_thing_is_named(wrong, needle):  # fmt: skip
    loop = ClosedLoop(WrappedPlant(wrong), Hover())
    with pytest.raises(InterfaceError, match=needle):
        qm.simulate(SHORT, loop=loop)


def test_a_plant_of_yours_flies():
    assert qm.simulate(SHORT, loop=ClosedLoop(WrappedPlant(""), Hover())).diagnostic is None


def test_import_loads_names_on_first_use():
    """``import quadmanip`` loads neither numpy nor Pinocchio; each name of ``__all__`` and
    each submodule (``quadmanip.quaternion``) resolves on first use; a wrong name raises
    AttributeError naming it."""
    import subprocess
    import sys

    code = (
        "import sys, quadmanip as qm\n"
        "assert 'numpy' not in sys.modules and 'pinocchio' not in sys.modules, 'eager'\n"
        "for name in qm.__all__: getattr(qm, name)\n"
        "assert qm.quaternion.from_axis_angle and qm.scenario.Ground\n"
        "try:\n    qm.no_such_name\nexcept AttributeError as exc:\n"
        "    assert 'no_such_name' in str(exc)\nelse:\n    raise SystemExit('no error')\n"
        "print('ok')\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert done.returncode == 0 and done.stdout.strip() == "ok", done.stderr
