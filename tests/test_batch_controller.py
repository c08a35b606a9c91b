"""Python controllers on the engine's compiled plant step, N vehicles at once: the
BatchController protocol, the PerVehicle adapter of single-vehicle controllers, and their
equality with the same flights by other paths and with their runs alone
(quadmanip.engine.outside)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from test_outside_controller import MASS_KG, HoverPD

import quadmanip as qm
from quadmanip.closed_loop import ClosedLoop
from quadmanip.errors import InterfaceError
from quadmanip.interfaces import PerVehicle, Signal
from quadmanip.scenario.dated_events import Disturbance, LoadMassChange, RotorFault
from quadmanip.series import LOOP_SERIES, SERIES
from quadmanip.simulation import loop_flight

G = 9.81
ALL_SERIES = ("t_s", "q", "v", *(s.name for s in SERIES))


def _loop(scenario, controller=None):
    model = qm.QuadManipModel.from_params()
    model.set_load_mass(scenario.load_mass_true_kg)
    return ClosedLoop(qm.Plant(model), controller or HoverPD())


def _start(rng, spread_m=0.1):
    offset = spread_m * rng.normal(size=3)
    return qm.scenario.InitialState(
        position_world_m=tuple(float(x) for x in np.array([0.0, 0.0, 1.0]) + offset))


def _assert_results_equal(a, b, rtol):
    """Every recorded series of ``a`` equals ``b``'s to ``rtol`` relative to the series' own
    scale (components that stay near zero are compared at that scale), with the same NaN /
    False entries."""
    assert a.n_samples == b.n_samples and a.diagnostic == b.diagnostic
    for name in ALL_SERIES:
        x, y = np.asarray(a.signal(name), float), np.asarray(b.signal(name), float)
        assert np.array_equal(np.isnan(x), np.isnan(y)), name
        if np.isnan(y).all():
            continue
        scale = max(float(np.nanmax(np.abs(y))), 1e-300)
        np.testing.assert_allclose(x, y, rtol=rtol, atol=rtol * scale, err_msg=name)


class VectorPD:
    """HoverPD's law over arrays (one call for N vehicles), with a state (the steps taken)
    and signals of its own besides the commanded acceleration."""

    signals = (
        Signal("accel_cmd_m_s2", (3,), "m/s²", "commanded acceleration, world frame"),
        Signal("tilt_error_body_rad", (3,), "rad", "tilt error z_b × b3, base frame"),
        Signal("steps_taken", (), "", "steps taken before this one"),
    )
    state_size = 1
    mass_without_load_kg = None
    torque_limit_body_Nm = None

    def initial_state(self, measurement, load_mass_estimate_kg, state_out):
        state_out[:] = 0.0

    def compute(self, state, m, ref, dt_s, out):
        e = m.position_world_m - ref.position_world_m
        accel = -4.0 * e - 3.0 * m.velocity_world_m_s
        f = MASS_KG * (accel + np.array([0.0, 0.0, G]))
        rot = qm.quaternion.rotation_matrix(m.quat_wxyz)
        z_body = rot[:, :, 2]
        b3 = f / np.linalg.norm(f, axis=1)[:, None]
        tilt = np.einsum("nji,nj->ni", rot, np.cross(z_body, b3))
        yaw = np.arctan2(rot[:, 1, 0], rot[:, 0, 0])
        out.thrust_N[:] = np.einsum("ni,ni->n", f, z_body)
        out.torque_body_Nm[:] = 0.5 * tilt - 0.08 * m.rate_body_rad_s
        out.torque_body_Nm[:, 2] = -0.05 * (yaw - ref.yaw_rad) - 0.01 * m.rate_body_rad_s[:, 2]
        out.arm_torque_Nm[:] = (0.2 * (ref.arm_targets_rad - m.arm_angles_rad)
                                - 0.02 * m.arm_rates_rad_s)
        out.signals["accel_cmd_m_s2"][:] = accel
        out.signals["tilt_error_body_rad"][:] = tilt
        out.signals["steps_taken"][:] = state[:, 0]
        state[:, 0] += 1.0


def _eventful(base, rng, i):
    """Vehicle ``i`` of a batch: its own start and load; a push on every fourth, a rotor
    fault on vehicle 5."""
    changes = dict(initial=_start(rng), load_mass_true_kg=(0.08, 0.11, 0.14)[i % 3])
    if i % 4 == 1:
        changes["disturbances"] = (Disturbance(force_world_N=(0.6, -0.3, 0.0), start_s=0.1,
                                               duration_s=0.05),)
    if i == 5:
        changes["rotor_faults"] = (RotorFault(time_s=0.2, rotor=2, thrust_factor=0.9),)
    return base.replace(**changes)


class _PythonStepped(qm.Plant):
    """Pinocchio's plant under another type: a plant of yours, its Plant.step called from
    Python each step where the engine's compiled plant step flies a Plant."""


def _eventful_hover(rng):
    return qm.Scenario(
        name="outside_eventful", duration_s=2.0, estimate_load=False, record_every=3,
        initial=_start(rng, 0.3), yaw_rad=0.3,
        disturbances=(Disturbance(force_world_N=(0.8, 0.4, -0.2), start_s=0.5,
                                  duration_s=0.1),),
        rotor_faults=(RotorFault(time_s=1.0, rotor=1, thrust_factor=0.85),),
        load_mass_changes=(LoadMassChange(time_s=1.5, mass_kg=0.15),),
    )


def test_hover_pd_on_the_compiled_plant_equals_its_flight_on_plant_step():
    """simulate(loop=...) of HoverPD on Pinocchio's plant flies the engine's compiled plant
    step; the same loop on the same plant under another type takes each step through
    Plant.step from Python (the push, the rotor fault and the load change handed to it as a
    PlantInput and set_load_mass): every recorded series agrees to 1e-9 of the series'
    scale (the compiled step and Plant.step may order their sums differently)."""
    scenario = _eventful_hover(np.random.default_rng(11))
    loop = _loop(scenario)
    assert loop_flight(loop, scenario)[2] is None  # the compiled plant step
    on_engine = qm.simulate(scenario, loop=loop)
    model = qm.QuadManipModel.from_params()
    python = ClosedLoop(_PythonStepped(model), HoverPD())
    assert loop_flight(python, scenario)[2] is python.plant  # its own step
    _assert_results_equal(on_engine, qm.simulate(scenario, loop=python), 1e-9)
    assert np.ptp(on_engine.torque_cmd_Nm[:, 0]) > 1e-3  # it flew: the attitude law worked
    assert np.all(np.isnan(on_engine.quat_desired_wxyz))  # the built-in laws' series: none
    assert not on_engine.arm_torque_saturated.any()
    assert np.ptp(on_engine.load_mass_true_kg) > 0  # the load changed on the engine's plant


def test_every_loop_flies_on_the_engine_as_loop_flight_says(tmp_path):
    """No loop is left out: a plant subclass, a plant without rotor gyroscopic terms and a
    model read from a URDF file take their plant steps from Python; a loop of other vehicle
    parameters flies that vehicle (compiled); quadmanip's own controller objects fly as any
    controller. A controller that declares a series the loop records itself is refused when
    the loop is built."""
    scenario = qm.Scenario(name="outside_turning", duration_s=0.3, estimate_load=False,
                           pd_world_m=(0.3, -0.2, 1.0), yaw_rad=0.3)  # it tilts and yaws
    model = qm.QuadManipModel.from_params()
    reference = qm.simulate(scenario, loop=ClosedLoop(qm.Plant(model), HoverPD()))

    class Declares(HoverPD):
        log_signals = ("rotor_speed_rad_s",)  # a series the loop records itself

    with pytest.raises(InterfaceError, match=r"Declares.log_signals names 'rotor_speed_rad_s'"
                                             r", a series the loop records itself"):
        ClosedLoop(qm.Plant(model), Declares())
    # without the rotors' gyroscopic torque: its own step, another flight (the rotors spin
    # at different speeds while the vehicle turns)
    plain = ClosedLoop(qm.Plant(model, rotor_gyroscopic=False), HoverPD())
    assert loop_flight(plain, scenario)[2] is plain.plant
    without = qm.simulate(scenario, loop=plain)
    assert without.diagnostic is None and 0.0 < np.abs(without.q - reference.q).max() < 1e-3
    # a model from a URDF file (no VehicleParams): its own step, the same vehicle's flight
    urdf = qm.QuadManipModel.from_urdf(qm.write_urdf(tmp_path / "v.urdf", qm.VehicleParams()))
    assert urdf.params is None
    read = ClosedLoop(qm.Plant(urdf), HoverPD())
    assert loop_flight(read, scenario)[2] is read.plant
    _assert_results_equal(qm.simulate(scenario, loop=read), reference, 1e-9)
    # another vehicle (a heavier body): that vehicle flies, compiled, as its Plant.step
    from dataclasses import replace

    heavy_params = replace(qm.VehicleParams(), body=replace(qm.VehicleParams().body,
                                                            mass_kg=0.62))
    heavy = qm.QuadManipModel.from_params(heavy_params)
    compiled = ClosedLoop(qm.Plant(heavy), HoverPD())
    flown_params, _, own = loop_flight(compiled, scenario)
    assert flown_params == heavy_params and own is None
    heavier = qm.simulate(scenario, loop=compiled)
    _assert_results_equal(
        heavier, qm.simulate(scenario, loop=ClosedLoop(_PythonStepped(heavy), HoverPD())), 1e-9)
    assert heavier.q[-1, 2] < reference.q[-1, 2] - 1e-4  # HoverPD's 0.79 kg: it sinks
    # quadmanip's own controller objects in a loop, Python-called, as the compiled laws (to
    # round-off: the objects and the compiled step order a few sums differently)
    builtin = qm.simulation.build_closed_loop(scenario)
    objects = qm.simulate(scenario, loop=builtin)
    _assert_results_equal(objects, qm.simulate(scenario), 1e-12)
    assert np.isfinite(objects.quat_desired_wxyz).all()  # the objects' own series


def test_64_hover_pd_vehicles_each_equal_their_run_alone():
    """64 HoverPD loops in one simulate_batch (one PerVehicle group on the engine), from
    different starts, with three loads (≥ 8 of each), a push on some and a rotor fault on
    one: each equals its own N = 1 engine run to 1e-12. (The engine steps these vehicles'
    ABA with pin.aba one by one, so they are in fact equal to the bit; pin.abaInParallel's
    round-off differs from pin.aba by about 1e-12.)"""
    rng = np.random.default_rng(3)
    base = qm.Scenario(name="outside_batch", duration_s=0.4, estimate_load=False,
                       record_every=2)
    scenarios = [_eventful(base, rng, i) for i in range(64)]
    batch = qm.simulate_batch(scenarios, loops=[_loop(sc) for sc in scenarios])
    assert all(r.diagnostic is None for r in batch)
    for i in (0, 1, 2, 5, 17, 63):
        alone = qm.simulate(scenarios[i], loop=_loop(scenarios[i]))
        _assert_results_equal(batch[i], alone, 1e-12)
    assert np.array_equal(batch[5].q, qm.simulate(scenarios[5], loop=_loop(scenarios[5])).q)
    finals = np.array([r.final_q[:3] for r in batch])
    assert np.ptp(finals[:, 0]) > 0.05  # the 64 flights differ


@pytest.fixture(scope="module")
def native_batch():
    """64 vehicles of VectorPD and of PerVehicle(HoverPD ×64): the same law, the same
    scenarios (recorded every 5 steps)."""
    rng = np.random.default_rng(8)
    base = qm.Scenario(name="native_batch", duration_s=4.0, estimate_load=False,
                       record_every=5)
    scenarios = [_eventful(base, rng, i) for i in range(64)]
    native = qm.simulate_batch(scenarios, controller=VectorPD())
    wrapped = qm.simulate_batch(scenarios, controller=PerVehicle([HoverPD() for _ in range(64)]))
    return scenarios, native, wrapped


def test_a_native_batch_controller_equals_the_per_vehicle_law(native_batch):
    scenarios, native, wrapped = native_batch
    for a, b in zip(native, wrapped, strict=True):
        _assert_results_equal(a, b, 1e-12)
    assert all(r.diagnostic is None for r in native)
    assert len({r.load_mass_true_kg[0] for r in native}) == 3  # three loads, ≥ 8 of each


def test_declared_signals_are_recorded_with_their_shapes_at_the_recorded_steps(native_batch,
                                                                              tmp_path):
    scenarios, native, _ = native_batch
    r = native[7]
    dt = scenarios[7].dt_s
    assert r.signal("steps_taken").shape == (r.n_samples,)
    assert r.signal("tilt_error_body_rad").shape == (r.n_samples, 3)
    # recorded every 5 steps: the value of the step recorded (the state before it)
    np.testing.assert_array_equal(r.signal("steps_taken"), np.round(r.t_s / dt))
    assert np.array_equal(np.diff(r.signal("steps_taken")), np.full(r.n_samples - 1, 5.0))
    # a series of SERIES by its name: the law at each recorded state
    law = -4.0 * (r.position_world_m() - np.array(scenarios[7].pd_world_m)) \
        - 3.0 * r.velocity_world_m_s()
    np.testing.assert_allclose(r.accel_cmd_m_s2, law, atol=1e-12)
    assert r.signal_declaration("tilt_error_body_rad").unit == "rad"
    with pytest.raises(qm.errors.StateError, match="no signal 'nope'.*steps_taken"):
        r.signal("nope")
    loaded = qm.SimulationResult.load(r.save(tmp_path)["npz"])
    assert loaded == r and loaded.signal_declaration("steps_taken") == VectorPD.signals[2]


def test_the_batch_hovers_and_its_thrust_is_what_its_rotors_give(native_batch):
    """Physics: the PD computes its thrust for 0.79 kg (the vehicle with 0.11 kg), so it
    hovers where ``u = 0.79 (g − 4 e_z)`` carries the true mass: ``e_z = g/4 (1 − m/0.79)``
    above the set point (0 for 0.11 kg, 9.3 cm for 0.08 kg, −9.3 cm for 0.14 kg), within
    1 cm after 3 s and 2 mm at 4 s (the arm's slow mode settles last); and the recorded
    thrust equals b Σ ω² of the recorded rotor speeds (the vehicles with healthy rotors: a
    PD without integral does not hold the set point with a weakened rotor)."""
    scenarios, native, _ = native_batch
    b = qm.VehicleParams().rotors.thrust_coefficient_N_s2
    for i, (sc, r) in enumerate(zip(scenarios, native, strict=True)):
        if sc.rotor_faults:
            continue
        late = r.t_s >= 3.0
        offset_m = G / 4.0 * (1.0 - (MASS_KG - 0.11 + sc.load_mass_true_kg) / MASS_KG)
        expected = np.array(sc.pd_world_m) + np.array([0.0, 0.0, offset_m])
        error = np.linalg.norm(r.position_world_m()[late] - expected, axis=1)
        assert error.max() < 1e-2 and error[-1] < 2e-3, (i, error.max(), error[-1])
        np.testing.assert_allclose(r.thrust_applied_N,
                                   b * np.sum(r.rotor_speed_rad_s**2, axis=1), rtol=1e-12)


def test_the_built_in_estimator_and_load_switch_stay_off_for_a_batch_controller():
    """A scenario that asks for the window estimate (estimate_load = true, switched at
    10 s): flown by a batch controller, the engine's built-in estimator never runs, so no
    switch reaches the row, and the recorded estimate stays the initial one; the command is
    the controller's (its thrust is the law's at the recorded states)."""
    scenario = qm.Scenario(name="estimating", duration_s=10.5, record_every=50,
                           load_mass_estimate_initial_kg=0.02)
    [r] = qm.simulate_batch([scenario], controller=VectorPD())
    assert r.diagnostic is None
    assert np.all(r.load_mass_estimate_kg == 0.02)
    assert np.all(np.isnan(r.load_mass_estimate_unclipped_kg))
    e = r.position_world_m() - np.array(scenario.pd_world_m)
    f = MASS_KG * (-4.0 * e - 3.0 * r.velocity_world_m_s() + np.array([0.0, 0.0, G]))
    z_body = qm.quaternion.rotation_matrix(r.quat_wxyz())[:, :, 2]
    np.testing.assert_allclose(r.thrust_cmd_N, np.sum(f * z_body, axis=1), rtol=1e-12)


# ------------------------------------------------------------------ refused declarations
class _Declaring(VectorPD):
    def __init__(self, signals):
        self.signals = signals


@pytest.mark.parametrize(("signals", "match"), [
    ((Signal("thrust_cmd_N", ()),), r"'thrust_cmd_N' is not accepted.*records itself"),
    ((Signal("q", (3,)),), r"'q' is not accepted: expected a Python identifier other than"),
    ((Signal("my signal", ()),), r"'my signal' is not accepted"),
    ((Signal("gain", (0,)),), r"'gain' has shape \(0,\); accepted: a tuple of sizes >= 1"),
    ((Signal("gain", (3.0,)),), r"'gain' has shape \(3.0,\); accepted"),
    ((Signal("gain", 3),), r"'gain' has shape 3; accepted"),
    ((Signal("accel_cmd_m_s2", (2,)),), r"'accel_cmd_m_s2' is the recorded series.*\(3,\)"),
    ((Signal("gain"), Signal("gain")), r"names 'gain' twice"),
    (("gain",), r"holds 'gain'; accepted: quadmanip.interfaces.Signal"),
])
def test_a_bad_declaration_is_refused_naming_it(signals, match):
    scenario = qm.Scenario(name="refused", duration_s=0.01, estimate_load=False)
    with pytest.raises(InterfaceError, match=match):
        qm.simulate_batch([scenario], controller=_Declaring(signals))


class _WrongShape(VectorPD):
    def compute(self, state, m, ref, dt_s, out):
        super().compute(state, m, ref, dt_s, out)
        out.torque_body_Nm = np.zeros(3)


class _NonFinite(VectorPD):
    def compute(self, state, m, ref, dt_s, out):
        super().compute(state, m, ref, dt_s, out)
        if state[0, 0] > 3:
            out.thrust_N[1] = math.nan


class _BadSignal(VectorPD):
    def compute(self, state, m, ref, dt_s, out):
        super().compute(state, m, ref, dt_s, out)
        out.signals["tilt_error_body_rad"] = np.zeros((len(state), 2))


@pytest.mark.parametrize(("controller", "match"), [
    (_WrongShape(), r"BatchCommand.torque_body_Nm must be a float array of shape \(2, 3\); "
                    r"got ndarray of shape \(3,\)"),
    (_NonFinite(), r"BatchCommand.thrust_N must be finite.*rows \[1\]"),
    (_BadSignal(), r"signals\['tilt_error_body_rad'\] must be an array of shape \(2, 3\)"),
    (PerVehicle([HoverPD(), type("NaNPD", (HoverPD,), {
        "compute": lambda self, s, m, r, dt: (qm.interfaces.Command(
            math.nan, np.zeros(3), np.zeros(3), (np.zeros(3),)), s)})()]),
     r"NaNPD.compute: Command.thrust_N \[N\] must be a finite number; got nan"),
])
def test_a_bad_output_is_refused_naming_it(controller, match):
    scenario = qm.Scenario(name="refused", duration_s=0.02, estimate_load=False)
    with pytest.raises(InterfaceError, match=match):
        qm.simulate_batch([scenario, scenario], controller=controller)


def test_per_vehicle_needs_alike_controllers_and_the_loop_records_its_own_series():
    class Other(HoverPD):
        log_signals = ()

    with pytest.raises(InterfaceError, match="must agree on log_signals"):
        PerVehicle([HoverPD(), Other()])
    adapter = PerVehicle([HoverPD()])
    [signal] = adapter.signals
    assert (signal.name, signal.shape, signal.unit) == ("accel_cmd_m_s2", (3,), "m/s²")
    assert "accel_cmd_m_s2" not in LOOP_SERIES and "thrust_cmd_N" in LOOP_SERIES
    scenario = qm.Scenario(name="both", duration_s=0.01, estimate_load=False)
    with pytest.raises(qm.errors.ParameterError, match="a controller or loops, not both"):
        qm.simulate_batch([scenario], loops=[_loop(scenario)], controller=VectorPD())
