"""The engine (quadmanip.engine) against independent computations.

* The controller's Pinocchio quantities read from the joint-space inertia matrix (affine in
  the load) equal Pinocchio's own centre-of-mass, gravity and inverse-inertia algorithms.
* The fused engine flies the built-in scenarios as their split flight does (:func:`_split`:
  the variant's controller and estimator objects called from Python, the plant's
  ``Plant.step`` called from Python, the noise drawn by a Python
  :class:`~quadmanip.sensors.NoisySensors`), to round-off: to 1e-9 until 0.5 s before a
  tumble (which amplifies round-off), with the same stop.
* Sensor noise on the engine reads the same draws as a Python
  :class:`~quadmanip.sensors.NoisySensors` (the same generator, in blocks), to 1e-12.
* Every vehicle of a mixed batch equals its own run alone: exactly where ABA runs per vehicle,
  to 1e-12 where it runs as ``pin.abaInParallel``.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

import quadmanip as qm
from quadmanip import engine
from quadmanip.engine import paper_step as ps
from quadmanip.engine.runner import PARALLEL_MIN_GROUP
from quadmanip.load_dependent import LoadDependentModel
from quadmanip.model import QuadManipModel
from quadmanip.scenario import ArmTarget, Disturbance, MeasurementNoise, RotorFault
from quadmanip.series import SERIES


def _random_state(rng, model):
    q = pin.neutral(model.model)
    q[0:3] = rng.normal(size=3)
    quat = rng.normal(size=4)
    q[3:7] = quat / np.linalg.norm(quat)
    q[7:10] = rng.uniform(-2.0, 2.0, 3)
    return q


def test_controller_quantities_equal_pinocchio_algorithms():
    """S (centerOfMass), the arm's gravity torque (computeGeneralizedGravity) and
    M_eff = ((M⁻¹)_aa)⁻¹ (computeMinverse) at 50 random states and loads, from two CRBAs."""
    model = QuadManipModel.from_params()
    vehicle = LoadDependentModel(model)
    empty, unit = vehicle._affine
    rng = np.random.default_rng(3)
    worst = np.zeros(3)
    for _ in range(50):
        q = _random_state(rng, model)
        load = float(rng.uniform(0.0, 0.5))
        m0 = pin.crba(empty.model, empty.data, q).copy()
        m1 = pin.crba(unit.model, unit.data, q).copy()
        s, g, m = np.zeros(3), np.zeros(3), np.zeros(9)
        ps.controller_quantities(m0, m1, load, q[3:7], model.gravity_m_s2, False, s, g, m)
        worst = np.maximum(worst, [
            np.max(np.abs(s - vehicle.first_moment(q[7:10], load))),
            np.max(np.abs(g - vehicle.arm_gravity_torque(q, load))),
            np.max(np.abs(m.reshape(3, 3) - vehicle.effective_arm_inertia(q, load))),
        ])
    assert worst[0] < 1e-15 and worst[1] < 1e-14 and worst[2] < 1e-14, worst
    # The test can fail: the load really changes the quantities.
    change = vehicle.first_moment(q[7:10], 0.5) - vehicle.first_moment(q[7:10], 0.0)
    assert np.linalg.norm(change) > 1e-3


def test_controller_quantities_of_the_pivot_bench_equal_its_own_model():
    """On the pivot bench the engine reads the free flyer's CRBA with the base at O; S, the
    arm's gravity torque and M_eff (the Schur complement of the angular block alone) equal the
    pivot model's own centerOfMass, computeGeneralizedGravity and computeMinverse at 50
    random attitudes, arm angles and loads."""
    free_model = QuadManipModel.from_params()
    free = LoadDependentModel(free_model)
    bench_model = QuadManipModel.from_params(root="pivot")
    bench = LoadDependentModel(bench_model)
    empty, unit = free._affine
    rng = np.random.default_rng(8)
    worst, apart = np.zeros(3), 0.0
    for _ in range(50):
        q = _random_state(rng, free_model)
        q[0:3] = 0.0  # the bench's base is at O
        q_bench = q[3:10].copy()  # (quaternion x, y, z, w, arm)
        load = float(rng.uniform(0.0, 0.5))
        m0 = pin.crba(empty.model, empty.data, q).copy()
        m1 = pin.crba(unit.model, unit.data, q).copy()
        s, g, m = np.zeros(3), np.zeros(3), np.zeros(9)
        ps.controller_quantities(m0, m1, load, q[3:7], 9.81, True, s, g, m)
        worst = np.maximum(worst, [
            np.max(np.abs(s - bench.first_moment(q[7:10], load))),
            np.max(np.abs(g - bench.arm_gravity_torque(q_bench, load))),
            np.max(np.abs(m.reshape(3, 3) - bench.effective_arm_inertia(q_bench, load))),
        ])
        # the free flyer's M_eff is another matrix: the test can fail
        ps.controller_quantities(m0, m1, load, q[3:7], 9.81, False, s, g, m)
        apart = max(apart, np.max(np.abs(m.reshape(3, 3)
                                         - bench.effective_arm_inertia(q_bench, load))))
    assert worst[0] < 1e-15 and worst[1] < 1e-13 and worst[2] < 1e-13, worst
    assert apart > 1e-4, apart


def test_the_engine_flies_every_variant_on_the_pivot_bench():
    """Every variant flies on the pivot bench compiled: those that feed the
    arm's reaction wrench forward (their controller has an ArmReaction) read it from the free
    flyer's rows (the test below compares them with the pivot model's own RNEA)."""
    from quadmanip.controllers import VARIANTS
    from quadmanip.controllers.fault_tolerant import FaultAwareController

    sc = qm.load_scenario("paper").replace(plant="pivot", pd_world_m=(0.0, 0.0, 0.0))
    model = QuadManipModel.from_params(root="pivot")
    with_reaction = []
    for name, variant in VARIANTS.items():
        controller, _ = variant.build(sc, model, qm.VehicleParams(), qm.ControllerConfig())
        if isinstance(controller, FaultAwareController):
            controller = controller.inner
        if getattr(controller, "coupling", None) is not None:
            with_reaction.append(name)
    assert sorted(with_reaction) == sorted(PIVOT_REACTION_VARIANTS)


PIVOT_REACTION_VARIANTS = ("dynamic_coupling", "stiff_observer", "yaw_last", "fault_aware")
"""The variants with the arm's reaction feed-forward (eq. 20's coupling term)."""


@pytest.mark.parametrize(
    "variant", ["paper", "geometric", "disturbance_observer", *PIVOT_REACTION_VARIANTS])
def test_engine_flies_the_pivot_bench_as_its_split_flight(variant):
    """The pivot bench (spherical root at O) on the engine, its arm moved, a push on the load
    and a rotor at 80 %: every recorded series equals the split flight's (the pivot
    model's own Plant.step, the controller objects' quantities) to 1e-9, and the base never
    moves."""
    sc = qm.load_scenario("paper").replace(
        plant="pivot", pd_world_m=(0.0, 0.0, 0.0), controller=variant, duration_s=4.0,
        estimate_load=False, record_every=2,
        arm_targets=(ArmTarget(0.5, (0.8, 0.9, 0.6)), ArmTarget(2.0, (-1.0, 1.3, 0.0))),
        disturbances=(Disturbance(frame="load", force_world_N=(0.3, 0.0, 0.0), start_s=1.0,
                                  duration_s=0.2),))
    sc = sc.replace(rotor_faults=(RotorFault(time_s=3.0, rotor=1, thrust_factor=0.8),))
    fused = qm.simulate(sc)
    split = _split(sc)
    assert fused.diagnostic is None and split.diagnostic is None
    assert fused.q.shape[1] == 7  # the bench's own layout (quaternion, arm)
    worst = _series_diff(fused, split, np.inf)
    assert max(worst.values()) <= 1e-9, worst
    tilt = fused.tilt_deg()
    assert tilt.max() > 0.1  # the arm moves and the push are felt
    free = qm.simulate(sc.replace(plant="free_flyer"))
    assert np.max(np.abs(free.q[:, 3:10] - fused.q)) > 1e-4  # another plant


def test_arm_reaction_from_the_inertia_matrix_equals_pinocchio_rnea():
    """The arm's reaction wrench the engine reads as ``M[base, arm] θ̈ + b_base`` (two CRBAs
    and Pinocchio's RNEA at zero acceleration) equals ArmReaction's RNEA with the planned
    accelerations, at 50 random states, rates, accelerations and loads, to 1e-12."""
    from quadmanip.controllers.dynamic_coupling import ArmReaction

    model = QuadManipModel.from_params()
    vehicle = LoadDependentModel(model)
    empty, unit = vehicle._affine
    reaction = ArmReaction(model)
    (r0, r1), (e0, e1) = reaction._models, reaction._buffers.data
    rng = np.random.default_rng(5)
    worst, largest = 0.0, 0.0
    for i in range(50):
        q = _random_state(rng, model)
        rates, accel = rng.uniform(-3.0, 3.0, 3), rng.uniform(-20.0, 20.0, 3)
        load = 0.0 if i == 0 else float(rng.uniform(0.0, 0.5))
        m0 = pin.crba(empty.model, empty.data, q).copy()
        m1 = pin.crba(unit.model, unit.data, q).copy()
        v = np.zeros(model.layout.nv)
        v[6:9] = rates
        zero = np.zeros(model.layout.nv)
        nle = np.array([pin.rnea(r0, e0, q, v, zero)[0:6], pin.rnea(r1, e1, q, v, zero)[0:6]])
        got = np.zeros(6)
        ps.arm_reaction(m0, m1, load, nle, tuple(accel), got)
        force, torque = reaction.reaction(q, rates, accel, load)
        want = np.r_[force, torque]
        worst = max(worst, float(np.max(np.abs(got - want))) / max(1.0, np.max(np.abs(want))))
        largest = max(largest, float(np.max(np.abs(nle))))
    assert worst < 1e-12, worst
    assert largest > 1e-3  # the velocity terms are there: M[base, arm] θ̈ alone is not RNEA


class _PythonStepped(qm.Plant):
    """Pinocchio's plant under another type: its ``Plant.step`` called from Python each step
    (a plant of yours to the engine), where the compiled plant step flies a ``Plant``."""


class _NoiseFromTheFirstStep:
    """A Python :class:`~quadmanip.sensors.NoisySensors` of ``noise`` from the first step on
    (the exact initial state for the controller's initial state), as the scenario's noise
    that the engine draws from t = 0."""

    def __init__(self, layout, noise) -> None:
        self.layout, self.noise, self.noisy = layout, noise, None

    def measure(self, q, v):
        from quadmanip.sensors import NoisySensors, measure_state

        if self.noisy is None:
            self.noisy = NoisySensors(self.layout, self.noise)
            return measure_state(self.layout, q, v)
        return self.noisy.measure(q, v)


def _split(sc, config=None, params=None):
    """``sc``'s split flight: its variant's controller and estimator objects
    (``build_closed_loop``) called from Python, its plant's ``Plant.step`` called from Python
    (in the same world: integrator, ground, air) and its sensor noise drawn by a Python
    NoisySensors; on the engine's clock, mixer, motors and stop rule."""
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # a variant without estimator: said
        loop = qm.build_closed_loop(sc, params, config)
    p = loop.plant
    plant = _PythonStepped(p.model, p.rotors, p.integrator, p.rotor_gyroscopic,
                           ground=None if p.contact is None else p.contact.ground, aero=p.aero)
    sensors, flown = None, sc
    if sc.noise.enabled:
        sensors = _NoiseFromTheFirstStep(p.model.layout, sc.noise)
        flown = sc.replace(noise=MeasurementNoise())
    split = qm.ClosedLoop(plant, loop.controller, loop.estimator, sensors=sensors,
                          allocation=loop.allocation, motor_lag=loop.motor_time_constant_s)
    assert qm.simulation.loop_flight(split, flown)[2] is plant  # Plant.step from Python
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        result = qm.simulate(flown, config=config, loop=split)
    result.scenario = sc
    return result


def _series_diff(a, b, upto_s):
    mask = a.t_s <= upto_s
    worst = {}
    for name in ("q", "v") + tuple(s.name for s in SERIES):
        x, y = getattr(a, name), getattr(b, name)
        assert x.shape == y.shape, name
        if x.dtype == bool:
            worst[name] = float(np.count_nonzero(x[mask] != y[mask]))
            continue
        scale = max(1.0, float(np.max(np.abs(y), initial=0.0)))
        both = np.isnan(x) & np.isnan(y)
        worst[name] = float(np.max(np.where(both, 0.0, np.abs(x - y))[mask], initial=0.0)) / scale
    return worst


@pytest.mark.parametrize("name", qm.builtin_scenarios())
def test_engine_flies_the_scenario_as_its_split_flight(name):
    sc = qm.load_scenario(name).replace(record_every=5)
    fused = qm.simulate(sc)
    split = _split(sc)
    assert fused.n_samples == split.n_samples
    assert np.array_equal(fused.t_s, split.t_s)
    assert (fused.diagnostic is None) == (split.diagnostic is None)
    upto = np.inf
    if split.diagnostic is not None:
        assert fused.diagnostic.time_s == split.diagnostic.time_s
        assert fused.diagnostic.cause == split.diagnostic.cause
        upto = split.diagnostic.time_s - 0.5
    worst = _series_diff(fused, split, upto)
    bad = {k: v for k, v in worst.items() if v > 1e-9}
    assert not bad, bad
    # The comparison can fail: the run moved and its command changed over time.
    assert np.ptp(split.q[:, 0]) > 1e-3 and np.ptp(split.thrust_cmd_N) > 0.1


def _mixed(n_copies: int):
    """test_batch_loop's mixed batch, with sensor noise (at its own load) and the
    semi-implicit Euler integrator (at the common load: its own plant) added."""
    from test_batch_loop import _mixed_batch

    scenarios, configs = _mixed_batch()
    base = scenarios[0]
    scenarios = scenarios + [
        base.replace(load_mass_true_kg=0.09,
                     noise=MeasurementNoise(0.005, 0.02, 0.01, 0.02, seed=3)),
        base.replace(integrator="semi_implicit_euler"),
    ]
    configs = configs + [qm.ControllerConfig()] * 2
    return scenarios * n_copies, configs * n_copies


@pytest.mark.parametrize("n_copies", [1, 2])
def test_every_vehicle_of_a_batch_equals_its_run_alone(n_copies):
    scenarios, configs = _mixed(n_copies)
    params = qm.VehicleParams()
    batch = engine.run(scenarios, configs, params)
    plants = [(s.load_mass_true_kg, s.integrator) for s in scenarios]
    largest_group = max(plants.count(x) for x in set(plants))
    assert (largest_group >= PARALLEL_MIN_GROUP) == (n_copies == 2)  # both ABA forms tried
    tolerance = 0.0 if n_copies == 1 else 1e-12
    for i, (sc, cfg) in enumerate(zip(scenarios, configs, strict=True)):
        [alone] = engine.run([sc], [cfg], params)
        assert batch[i].n_samples == alone.n_samples, i
        worst = _series_diff(batch[i], alone, np.inf)
        assert max(worst.values()) <= tolerance, (i, worst)
        assert (batch[i].diagnostic is None) == (alone.diagnostic is None)
        if alone.diagnostic is not None:
            assert batch[i].diagnostic.cause == alone.diagnostic.cause
        assert np.array_equal(batch[i].final_q, alone.final_q) or tolerance > 0
        if n_copies == 1 and (sc.noise.enabled or sc.integrator != "rkmk4"):
            # the rows the engine flew only since it flies noise and Euler: as the loop does
            split = _split(sc, cfg)
            worst = _series_diff(batch[i], split, np.inf)
            assert max(worst.values()) <= 1e-12, (i, worst)


@pytest.mark.parametrize(
    "variant", ["no_feedforward", "no_estimation", "pivot_literal", "online_estimation"]
)
def test_engine_flies_the_setting_variants_as_its_split_flight(variant):
    sc = qm.load_scenario("paper").replace(
        controller=variant, duration_s=12.0, record_every=5,
        arm_targets=(ArmTarget(10.5, (0.3, 0.9, 0.6)),), disturbances=())
    fused = qm.simulate(sc)
    if variant == "no_estimation":  # a loop without estimator on estimate_load = true is said
        with pytest.warns(UserWarning, match="no load estimator"):
            qm.simulate(sc.replace(duration_s=10.0, arm_targets=()),
                        loop=qm.build_closed_loop(sc))
    split = _split(sc)
    worst = _series_diff(fused, split, np.inf)
    assert max(worst.values()) <= 1e-9, worst
    paper = qm.simulate(sc.replace(controller="paper"))
    n = min(paper.n_samples, fused.n_samples)
    assert np.max(np.abs(paper.q[:n] - fused.q[:n])) > 1e-6  # the variant flies differently


def test_engine_flies_motor_lag_and_prioritised_allocation_as_its_split_flight():
    sc = qm.load_scenario("paper").replace(
        duration_s=12.0, record_every=5, allocation="attitude_first",
        arm_targets=(ArmTarget(10.5, (0.3, 0.9, 0.6)),), disturbances=())
    config = qm.ControllerConfig(motor_time_constant_s=0.03)
    fused = qm.simulate(sc, config=config)
    split = _split(sc, config)
    worst = _series_diff(fused, split, np.inf)
    assert max(worst.values()) <= 1e-9, worst
    instant = qm.simulate(sc)
    n = min(instant.n_samples, fused.n_samples)
    lag = np.max(np.abs(instant.rotor_speed_rad_s[:n] - fused.rotor_speed_rad_s[:n]))
    assert lag > 1.0  # [rad/s]: the lag really acts


COMPOSED_VARIANTS = ("disturbance_observer", "stiff_observer", "yaw_last")
"""The compositions of the paper's controller (torque observer, arm reaction, online estimate)
the engine compiles."""


@pytest.mark.parametrize("scenario", ["paper", "paper_rotor_fault", "paper_load_drop"])
@pytest.mark.parametrize("variant", COMPOSED_VARIANTS)
def test_engine_flies_the_composed_variants_as_its_split_flight(variant, scenario):
    """The first 31 s (the arm moves, the rotor fault at 20 s, the drop at 22 s, the push at
    30 s) against the ComposedController's split flight, to 1e-9 relative (until
    0.5 s before a tumble)."""
    sc = qm.load_scenario(scenario).replace(controller=variant, duration_s=31.0,
                                            record_every=5)
    fused = qm.simulate(sc)
    split = _split(sc)
    assert fused.n_samples == split.n_samples
    assert (fused.diagnostic is None) == (split.diagnostic is None)
    upto = np.inf
    if split.diagnostic is not None:
        assert fused.diagnostic.time_s == split.diagnostic.time_s
        upto = split.diagnostic.time_s - 0.5
    worst = _series_diff(fused, split, upto)
    assert max(worst.values()) <= 1e-9, worst
    # The comparison can fail: the variant flies differently from the paper's controller.
    paper = qm.simulate(sc.replace(controller="paper"))
    n = min(paper.n_samples, fused.n_samples)
    assert np.max(np.abs(paper.torque_cmd_Nm[:n] - fused.torque_cmd_Nm[:n])) > 1e-4


def test_every_vehicle_of_a_batch_of_composed_variants_equals_its_run_alone():
    """A batch mixing the composed variants with the paper's controller and the online
    estimate (push, rotor fault, load drop, a tilted start): each row equals its run alone."""
    scenarios, configs = _mixed(1)
    variants = COMPOSED_VARIANTS + ("paper", "online_estimation")
    scenarios = [sc.replace(controller=variants[i % len(variants)])
                 for i, sc in enumerate(scenarios)]
    assert {sc.controller for sc in scenarios} >= set(COMPOSED_VARIANTS)
    params = qm.VehicleParams()
    batch = engine.run(scenarios, configs, params)
    for i, (sc, cfg) in enumerate(zip(scenarios, configs, strict=True)):
        [alone] = engine.run([sc], [cfg], params)
        assert batch[i].n_samples == alone.n_samples, i
        worst = _series_diff(batch[i], alone, np.inf)
        assert max(worst.values()) == 0.0, (i, sc.controller, worst)
        assert np.array_equal(batch[i].final_q, alone.final_q)


def _short(name: str, **changes):
    """``name`` cut to 8 s with its whole timeline inside: the estimator's window [2, 4) s,
    the switch at 4 s, an arm move at 5 s, a 0.5 N push on the load at 6.5 s."""
    return qm.load_scenario(name).replace(
        duration_s=8.0, record_every=5, estimator_window_start_s=2.0,
        estimator_window_end_s=4.0, switch_time_s=4.0,
        arm_targets=(ArmTarget(5.0, (0.3, 0.9, 0.6)),),
        disturbances=(Disturbance(force_world_N=(0.5, 0.0, 0.0), start_s=6.5, duration_s=0.1,
                                  frame="load"),), **changes)


def test_noise_rows_in_blocks_are_the_draws_of_one_measurement_at_a_time():
    """NoisySensors.noise_rows(k) (the engine's blocks) are the numbers of k measurements in a
    row, each drawing rng.normal(0, std, 3) per noisy signal (attitude, rate, position,
    velocity), bit for bit, for any split of the steps into blocks."""
    from quadmanip.sensors import NoisySensors

    layout = QuadManipModel.from_params().layout
    for stds in [(0.005, 0.02, 0.0, 0.0), (0.01, 0.05, 0.01, 0.02), (0.0, 0.02, 0.0, 0.3)]:
        noise = MeasurementNoise(*stds, seed=11)
        rng = np.random.default_rng(11)
        one_by_one = np.array([
            np.concatenate([rng.normal(0.0, s, 3) if s > 0 else np.zeros(3) for s in stds])
            for _ in range(700)])
        sensors = NoisySensors(layout, noise)
        blocks = np.concatenate([sensors.noise_rows(k) for k in (1, 256, 187, 256)])
        assert np.array_equal(blocks, one_by_one), stds
        assert np.all(blocks[:, [3 * i for i, s in enumerate(stds) if s > 0]] != 0.0)


@pytest.mark.parametrize("variant", ["paper", "disturbance_observer", "online_estimation"])
def test_engine_flies_sensor_noise_as_its_split_flight(variant):
    """paper_noise (attitude and rate noise) with position and velocity noise too, 8 s (the
    window estimate, the switch, an arm move, a push): the engine equals the split flight
    with a Python NoisySensors to 1e-12, and the noise acts."""
    noise = MeasurementNoise(0.005, 0.02, 0.01, 0.02, seed=1)
    sc = _short("paper_noise", controller=variant, noise=noise)
    fused = qm.simulate(sc)
    split = _split(sc)
    assert fused.diagnostic is None and split.diagnostic is None
    worst = _series_diff(fused, split, np.inf)
    assert max(worst.values()) <= 1e-12, worst
    quiet = qm.simulate(sc.replace(noise=MeasurementNoise()))
    assert np.max(np.abs(quiet.torque_cmd_Nm - fused.torque_cmd_Nm)) > 1e-3  # the noise acts


def test_two_seeds_give_two_runs_and_one_seed_one_run_on_the_engine():
    sc = _short("paper_noise")
    first, again = qm.simulate(sc), qm.simulate(sc)
    other = qm.simulate(sc.replace(noise=MeasurementNoise(0.005, 0.02, seed=2)))
    assert np.array_equal(first.q, again.q) and np.array_equal(first.v, again.v)
    assert np.max(np.abs(first.q - other.q)) > 1e-5
    assert np.max(np.abs(first.torque_cmd_Nm - other.torque_cmd_Nm)) > 1e-3


def test_engine_flies_the_semi_implicit_euler_integrator_as_its_split_flight():
    """paper with the semi-implicit Euler integrator, 8 s (the window estimate, the switch, an
    arm move, a push): the engine (one ABA a step) equals the split flight's
    ``Plant.step`` to 1e-12, and the integrator is not RKMK4."""
    sc = _short("paper", integrator="semi_implicit_euler")
    fused = qm.simulate(sc)
    split = _split(sc)
    assert fused.diagnostic is None and split.diagnostic is None
    worst = _series_diff(fused, split, np.inf)
    assert max(worst.values()) <= 1e-12, worst
    rkmk4 = qm.simulate(sc.replace(integrator="rkmk4"))
    assert np.max(np.abs(rkmk4.q - fused.q)) > 1e-7  # [m, rad]: another scheme


LATER_VARIANTS = ("dynamic_coupling", "geometric", "fault_aware")
"""The variants brought onto the engine after the composed ones (their own attitude,
position or allocation laws, or the reaction wrench alone with the window estimate)."""
LATER_SPAN_S = 31.0
"""How long each scenario is flown [s]: past its last event (the arm moves at 15, 20 and
25 s, the rotor fault at 20 s, the drop at 22 s, the pushes at 30 s)."""


@pytest.mark.parametrize(
    "scenario", ["paper", "paper_rotor_fault", "paper_push_2N", "paper_load_drop"])
@pytest.mark.parametrize("variant", LATER_VARIANTS)
def test_engine_flies_the_later_variants_as_its_split_flight(variant, scenario):
    """Against the variant's split flight (its Python controller objects,
    ``build_closed_loop``, and ``Plant.step``), to 1e-12 relative on q, v and every recorded
    signal until the plant's load changes, a push starts or 0.5 s before a tumble, to 1e-9 to
    the end of the run, with the same stop (time and cause). (The engine flies the paper's
    controller the same way: equal to the last bit until the arm moves; the drop's step
    leaves a 1e-13 difference and the stiff gains' saturations after a push a 1e-11 one,
    which the flight after them grows.) After the tight span the rotor speeds are compared
    through the wrench they produce (the applied thrust and torque): a rotor the push brings
    near standstill turns at the square root of a tiny s², which makes a 1e-11 difference of
    s² a 1e-6 rad/s one of its speed."""
    sc = qm.load_scenario(scenario).replace(controller=variant, record_every=5,
                                            duration_s=LATER_SPAN_S)
    fused = qm.simulate(sc)
    split = _split(sc)
    assert fused.n_samples == split.n_samples
    assert np.array_equal(fused.t_s, split.t_s)
    assert (fused.diagnostic is None) == (split.diagnostic is None)
    tight = min([c.time_s for c in sc.load_mass_changes]
                + [d.start_s for d in sc.disturbances], default=np.inf)
    if split.diagnostic is not None:
        assert fused.diagnostic.time_s == split.diagnostic.time_s
        assert fused.diagnostic.cause == split.diagnostic.cause
        tight = min(tight, split.diagnostic.time_s - 0.5)
    worst = _series_diff(fused, split, tight)
    assert max(worst.values()) <= 1e-12, {k: v for k, v in worst.items() if v > 1e-12}
    worst = _series_diff(fused, split, np.inf)
    worst.pop("rotor_speed_rad_s")
    assert max(worst.values()) <= 1e-9, worst
    scale = np.maximum(1.0, np.abs(split.final_q))
    assert np.max(np.abs(fused.final_q - split.final_q) / scale) <= 1e-9
    # The comparison can fail: the variant flies differently from the paper's controller.
    paper = qm.simulate(sc.replace(controller="paper"))
    n = min(paper.n_samples, fused.n_samples)
    assert np.max(np.abs(paper.torque_cmd_Nm[:n] - fused.torque_cmd_Nm[:n])) > 1e-4
    if variant == "fault_aware" and sc.rotor_faults:  # and its fault awareness acts
        plain = qm.simulate(sc.replace(controller="stiff_observer"))
        n = min(plain.n_samples, fused.n_samples)
        after = fused.t_s[:n] >= sc.rotor_faults[0].time_s
        assert np.max(np.abs(plain.thrust_cmd_N[:n][after] - fused.thrust_cmd_N[:n][after])) > 1e-3
        assert np.max(np.abs(plain.q[:n][~after] - fused.q[:n][~after])) == 0.0


def test_every_vehicle_of_a_batch_of_the_later_variants_equals_its_run_alone():
    """A batch flying the later variants beside the composed ones and the paper's controller
    (push, rotor fault under fault_aware, load drop under geometric, waypoints, a tilted
    start, a diverging one, sensor noise under fault_aware, Euler under geometric): each row
    equals its run alone, to the last bit."""
    scenarios, configs = _mixed(1)
    controllers = ["geometric", "dynamic_coupling", "fault_aware", "fault_aware", "geometric",
                   "dynamic_coupling", "paper", "stiff_observer", "geometric",
                   "fault_aware", "geometric"]  # the last two: sensor noise, Euler
    scenarios = [sc.replace(controller=c) for sc, c in zip(scenarios, controllers, strict=True)]
    assert scenarios[3].rotor_faults and scenarios[4].load_mass_changes
    params = qm.VehicleParams()
    batch = engine.run(scenarios, configs, params)
    for i, (sc, cfg) in enumerate(zip(scenarios, configs, strict=True)):
        [alone] = engine.run([sc], [cfg], params)
        assert batch[i].n_samples == alone.n_samples, i
        worst = _series_diff(batch[i], alone, np.inf)
        assert max(worst.values()) == 0.0, (i, sc.controller, worst)
        assert np.array_equal(batch[i].final_q, alone.final_q)
        assert (batch[i].diagnostic is None) == (alone.diagnostic is None)
