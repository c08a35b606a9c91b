"""The kernel RKMK4 step (``FastRKMK4``, driven by ``rkmk4_step_fast`` below) equals
``Plant.step`` (rkmk4) to 1e-12.

Both map stage velocities with the exact dexp⁻¹ of :mod:`quadmanip.kernels.lie`. The kernel
step is compared with ``Plant.step`` itself, and, for every rate, with a ``Plant`` whose dexp⁻¹
is ``pin.Jlog6`` / ``pin.Jlog3`` (inexact in the band :mod:`quadmanip.kernels.lie` states):
within that loss of both.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from quadmanip import ExternalForce, Plant, PlantInput, QuadManipModel
from quadmanip.errors import IntegrationError, StateError
from quadmanip.kernels import lie
from quadmanip.kernels.plant_step import FastRKMK4
from quadmanip.plant import MAX_STEP_S


def rkmk4_step_fast(plant, q, v, inp, dt_s, check=True):
    """``plant.step(q, v, inp, dt_s)`` of a ``rkmk4`` plant through the kernel driver
    :class:`FastRKMK4` (steps with external forces, ground contact or another integrator go
    to ``plant.step``); ``check=False`` skips the argument checks."""
    if inp.external_forces or plant.integrator != "rkmk4" or plant.contact is not None:
        return plant.step(q, v, inp, dt_s)
    if check:
        if not (0.0 < dt_s <= MAX_STEP_S):
            raise IntegrationError(f"time step must be in (0, {MAX_STEP_S}] s; got {dt_s!r}")
        plant.check_arguments(q, v, inp)
    return FastRKMK4(plant).step(q, v, inp.rotor_speed_rad_s, inp.arm_torque_Nm, dt_s,
                                 inp.rotor_thrust_factor)


def rel_err(actual, expected) -> float:
    a, e = np.asarray(actual, dtype=float), np.asarray(expected, dtype=float)
    return float(np.max(np.abs(a - e)) / max(float(np.max(np.abs(e))), 1.0))


class SlowPlant(Plant):
    """``Plant`` whose RKMK4 steps take an independent RKMK4 written here in numpy
    (``pin.integrate``, ``pin.aba`` with the held force, the gyroscopic torque, the air, the
    external forces and the ground through ``Plant._accel`` at each stage, its own dexp⁻¹):
    the reference the kernel driver (which ``Plant.step`` runs, with or without external
    forces) is compared with."""

    def _integrate(self, q, v, inp, dt_s):
        if self.integrator != "rkmk4":
            return super()._integrate(q, v, inp, dt_s)
        tau, momentum = self._held_force(inp)
        return self._rkmk4(q, v, inp, dt_s, tau, momentum)

    def _dexp_inv(self, theta: np.ndarray, xi: np.ndarray) -> np.ndarray:
        """Solve ``J(θ) θ̇ = ξ`` with J the right Jacobian of ``integrate(q, ·)`` at θ.

        J is block diagonal: the root's block is Jexp6 (free flyer, SE(3)) or Jexp3 (pivot,
        SO(3)); the revolute joints' block is the identity. Jlog(exp(θ)) = Jexp(θ)⁻¹, from the
        closed forms of :mod:`quadmanip.kernels.lie` (exact at every angle; that module says
        why not ``pin.Jlog6``).
        """
        out = xi.copy()
        if self._root_dim == 6:
            out[:6] = lie.dexp_inv_se3(theta[:6], xi[:6])
        else:
            out[:3] = lie.dexp_inv_so3(theta[:3], xi[:3])
        return out

    def _rkmk4(self, q, v, inp, h, tau, momentum, touch=True):
        model = self.model.model

        def acc(q_s, v_s, tau_s, momentum_s, inp_s):
            return self._accel(q_s, v_s, tau_s, momentum_s, inp_s, touch)

        k1 = v
        a1 = acc(q, v, tau, momentum, inp)
        th2 = 0.5 * h * k1
        v2 = v + 0.5 * h * a1
        k2 = self._dexp_inv(th2, v2)
        a2 = acc(pin.integrate(model, q, th2), v2, tau, momentum, inp)
        th3 = 0.5 * h * k2
        v3 = v + 0.5 * h * a2
        k3 = self._dexp_inv(th3, v3)
        a3 = acc(pin.integrate(model, q, th3), v3, tau, momentum, inp)
        th4 = h * k3
        v4 = v + h * a3
        k4 = self._dexp_inv(th4, v4)
        a4 = acc(pin.integrate(model, q, th4), v4, tau, momentum, inp)
        theta = (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        q_next = pin.integrate(model, q, theta)
        v_next = v + (h / 6.0) * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
        return q_next, v_next



class PinJlogPlant(SlowPlant):
    """``SlowPlant`` with dexp⁻¹ from ``pin.Jlog6`` / ``pin.Jlog3`` (inexact in their band)."""

    def _dexp_inv(self, theta, xi):
        out = xi.copy()
        if self._root_dim == 6:
            out[:6] = pin.Jlog6(pin.exp6(theta[:6])) @ xi[:6]
        else:
            out[:3] = pin.Jlog3(pin.exp3(theta[:3])) @ xi[:3]
        return out


class ExactDexpPlant(SlowPlant):
    """``Plant`` with an exact dexp⁻¹ (the kernels', checked against a 50-digit reference)."""

    def _dexp_inv(self, theta, xi):
        out = xi.copy()
        if self._root_dim == 6:
            out[:6] = lie.dexp_inv_se3(tuple(theta[:6]), tuple(xi[:6]))
        else:
            out[:3] = lie.dexp_inv_so3(tuple(theta[:3]), tuple(xi[:3]))
        return out


class RecordingPlant(PinJlogPlant):
    """``Plant`` that records the rotation angle [rad] of every stage it maps with Jlog."""

    def _dexp_inv(self, theta, xi):
        dim = self._root_dim
        self.stage_angles_rad.append(float(np.linalg.norm(theta[dim - 3 : dim])))
        return super()._dexp_inv(theta, xi)


JLOG_BAND_RAD = (1.2e-4, 3e-3)
"""Stage rotation angles where pin.Jlog6 / pin.Jlog3 lose accuracy (up to ~1e-8)."""


def random_case(model: QuadManipModel, rng, rate_scale: float):
    lay = model.layout
    quat = rng.normal(size=4)
    position = rng.normal(size=3) if model.root == "free_flyer" else (0.0, 0.0, 0.0)
    q = model.configuration(position, quat / np.linalg.norm(quat), rng.uniform(-1.5, 1.5, 3))
    v = rng.normal(size=lay.nv)
    w = rng.normal(size=3)
    v[lay.base_angular_velocity] = w / np.linalg.norm(w) * rate_scale
    v[lay.arm_v] *= 2.0
    factor = rng.uniform(0.5, 1.0, 4) if rng.uniform() < 0.6 else None
    inp = PlantInput(rng.uniform(200.0, 700.0, 4), rng.normal(size=3) * 0.2, (), factor)
    return q, v, inp


def make_plant(cls, root: str, gyroscopic: bool, load_kg: float):
    model = QuadManipModel.from_params(root=root)
    model.set_load_mass(load_kg)
    return cls(model, rotor_gyroscopic=gyroscopic)


@pytest.mark.parametrize("root", ["free_flyer", "pivot"])
@pytest.mark.parametrize("gyroscopic", [True, False])
def test_equals_plant_step_outside_the_jlog6_band(rng, root, gyroscopic):
    plant = make_plant(RecordingPlant, root, gyroscopic, float(rng.uniform(0.0, 0.2)))
    factors = compared = 0
    for i in range(160):
        dt = 1e-3 if i % 3 else 2e-3
        # stage angles h/2 |w| .. h |w| mostly outside the band
        rate = rng.uniform(0.0, 0.02) if i % 2 else rng.uniform(3.5e-3 / dt, 30.0)
        q, v, inp = random_case(plant.model, rng, rate)
        plant.stage_angles_rad = []
        q_ref, v_ref = plant.step(q, v, inp, dt)
        if any(JLOG_BAND_RAD[0] <= a <= JLOG_BAND_RAD[1] for a in plant.stage_angles_rad):
            continue  # the next test covers these
        compared += 1
        factors += inp.rotor_thrust_factor is not None
        q_new, v_new = rkmk4_step_fast(plant, q, v, inp, dt)
        assert rel_err(q_new, q_ref) < 1e-12 and rel_err(v_new, v_ref) < 1e-12, (i, rate)
        assert q_new.shape == q.shape and v_new.shape == v.shape
    assert compared >= 100 and 0 < factors < compared


@pytest.mark.parametrize("root", ["free_flyer", "pivot"])
def test_equals_the_rkmk4_of_plant_with_exact_dexp_inv_at_every_rate(rng, root):
    plant = make_plant(ExactDexpPlant, root, True, 0.11)
    for rate in np.concatenate([np.logspace(-3, 1.5, 60), [0.24, 0.5, 1.0, 3.0, 6.0]]):
        q, v, inp = random_case(plant.model, rng, float(rate))
        q_ref, v_ref = plant.step(q, v, inp, 1e-3)
        q_new, v_new = rkmk4_step_fast(plant, q, v, inp, 1e-3)
        assert rel_err(q_new, q_ref) < 1e-12 and rel_err(v_new, v_ref) < 1e-12, rate
    # and Plant.step (pin.Jlog6) is within its error bound of both, in the band too
    plain = PinJlogPlant(plant.model)
    q, v, inp = random_case(plant.model, rng, 0.3)
    q_plain = plain.step(q, v, inp, 1e-3)[0]
    assert rel_err(q_plain, rkmk4_step_fast(plant, q, v, inp, 1e-3)[0]) < 1e-10


def test_a_trajectory_stays_with_plant_step(model, rng):
    """2000 steps of a spinning, swinging vehicle: the two integrators stay together."""
    plant = SlowPlant(model)
    q, v, inp = random_case(model, rng, 0.02)
    qa, va, qb, vb = q, v, q, v
    for _ in range(2000):
        qa, va = plant.step(qa, va, inp, 1e-3)
        qb, vb = rkmk4_step_fast(plant, qb, vb, inp, 1e-3, check=False)
    assert rel_err(qb, qa) < 1e-9 and rel_err(vb, va) < 1e-9
    assert rel_err(qb, q) > 1e-2  # it really moved


def test_steps_under_external_forces_equal_the_independent_rkmk4(model, rng):
    """``Plant.step`` under a push and a pure torque (the kernel driver, the forces evaluated
    at each stage's state) equals the numpy RKMK4 of ``SlowPlant``; the force really acts."""
    plant, slow = Plant(model), SlowPlant(model)
    for i in range(40):
        q, v, inp = random_case(model, rng, float(rng.uniform(0.0, 5.0)))
        force = ExternalForce(tuple(rng.normal(size=3) * 3.0), "end_effector" if i % 2 else
                              "load", torque_world_Nm=tuple(rng.normal(size=3) * 0.1))
        push = PlantInput(inp.rotor_speed_rad_s, inp.arm_torque_Nm, (force,),
                          inp.rotor_thrust_factor)
        q_new, v_new = plant.step(q, v, push, 1e-3)
        q_ref, v_ref = slow.step(q, v, push, 1e-3)
        assert rel_err(q_new, q_ref) < 1e-12 and rel_err(v_new, v_ref) < 1e-12, i
        assert rel_err(v_new, plant.step(q, v, inp, 1e-3)[1]) > 1e-6  # the push acts
    # semi-implicit Euler under the same push: v+ = v + h a(q, v), q+ = q (+) h v+, with the
    # acceleration of Plant.acceleration (pin.aba with the forces) and pin.integrate
    euler = Plant(model, integrator="semi_implicit_euler")
    q_new, v_new = euler.step(q, v, push, 1e-3)
    v_ref = v + 1e-3 * euler.acceleration(q, v, push)
    q_ref = pin.integrate(model.model, q, 1e-3 * v_ref)
    assert rel_err(v_new, v_ref) < 1e-12 and rel_err(q_new, q_ref) < 1e-12


def test_bad_input_is_refused_like_plant_step(model, rng):
    plant = Plant(model)
    q, v, inp = random_case(model, rng, 0.02)
    with pytest.raises(IntegrationError, match="time step"):
        rkmk4_step_fast(plant, q, v, inp, 0.5)
    bad_v = v.copy()
    bad_v[0] = np.nan
    with pytest.raises(StateError):
        rkmk4_step_fast(plant, q, bad_v, inp, 1e-3)
    with pytest.raises(StateError, match="rotor_speed"):
        rkmk4_step_fast(plant, q, v, PlantInput(np.ones(3), inp.arm_torque_Nm), 1e-3)


def test_fast_rkmk4_stepper_equals_the_plant_input_form(model, rng):
    plant = SlowPlant(model)
    stepper = FastRKMK4(plant)
    for _ in range(20):
        q, v, inp = random_case(model, rng, float(rng.uniform(0, 5)))
        q_ref, v_ref = plant.step(q, v, inp, 1e-3)
        q_new, v_new = stepper.step(q, v, inp.rotor_speed_rad_s, inp.arm_torque_Nm, 1e-3,
                                    inp.rotor_thrust_factor)
        assert np.array_equal(q_new, rkmk4_step_fast(plant, q, v, inp, 1e-3)[0])
        assert rel_err(q_new, q_ref) < 1e-10 and rel_err(v_new, v_ref) < 1e-10
    with pytest.raises(IntegrationError, match="rkmk4"):
        FastRKMK4(Plant(model, integrator="semi_implicit_euler"))


class KernelPlant(Plant):
    """``Plant`` whose steps without external forces run :func:`rkmk4_step_fast`."""

    def step(self, q, v, inp, dt_s):
        if inp.external_forces:
            return super().step(q, v, inp, dt_s)
        return rkmk4_step_fast(self, q, v, inp, dt_s)


def test_closed_loop_with_the_kernel_plant_flies_like_plant():
    """The paper's events compressed into 3 s (arm move, load estimate switched in, rotor
    fault, push on the load: external forces take the slow path): the closed loop with the
    kernel plant records the same flight as with ``Plant`` (to the dexp⁻¹ accuracy of
    ``pin.Jlog6``)."""
    from dataclasses import replace

    from quadmanip.scenario import ArmTarget, Disturbance, RotorFault, load_scenario
    from quadmanip.simulation import simulate

    scenario = replace(
        load_scenario("paper"), duration_s=3.0, estimator_window_start_s=1.0,
        estimator_window_end_s=2.0, switch_time_s=2.0,
        arm_targets=(ArmTarget(1.0, (0.3, 0.6, 0.3)),),
        rotor_faults=(RotorFault(2.2, 1, 0.85),),
        disturbances=(Disturbance((0.5, 0.0, 0.0), 2.6, 0.1, "load"),),
    )
    ref = simulate(scenario, plant_factory=lambda m, integ: SlowPlant(m, integrator=integ))
    new = simulate(scenario, plant_factory=lambda m, integ: KernelPlant(m, integrator=integ))
    assert ref.diagnostic is None and new.diagnostic is None
    for field in ("q", "v", "thrust_cmd_N", "torque_cmd_Nm"):
        a, b = getattr(ref, field), getattr(new, field)
        assert a.shape == b.shape and len(a) >= 3000
        assert rel_err(b, a) < 1e-10, field
    assert rel_err(new.q[-1], new.q[0]) > 1e-3  # it flew


def test_a_step_of_exactly_max_step_s_is_accepted_like_plant_step(model, rng):
    """The step range is ``(0, MAX_STEP_S]``, bound included: a step of exactly MAX_STEP_S
    is taken, and equals ``Plant.step``'s; just above it, and a step of 0, are refused."""
    from quadmanip.plant import MAX_STEP_S

    plant = Plant(model)
    q, v, inp = random_case(model, rng, 0.02)
    q_fast, v_fast = rkmk4_step_fast(plant, q, v, inp, MAX_STEP_S)
    q_ref, v_ref = plant.step(q, v, inp, MAX_STEP_S)
    assert rel_err(q_fast, q_ref) < 1e-12 and rel_err(v_fast, v_ref) < 1e-12
    for bad in (MAX_STEP_S * (1 + 1e-12), 0.0):
        with pytest.raises(IntegrationError, match="time step"):
            rkmk4_step_fast(plant, q, v, inp, bad)


def test_a_plant_whose_rotors_are_replaced_is_stepped_with_the_new_ones(model, rng):
    """``rkmk4_step_fast`` keeps one stepper per plant; after the plant's rotor parameters are
    replaced, the next step uses the new ones (it equals the Python path of a plant built
    with them)."""
    import dataclasses

    plant = Plant(model)
    q, v, inp = random_case(model, rng, 0.02)
    rkmk4_step_fast(plant, q, v, inp, 1e-3)
    rotors = dataclasses.replace(plant.rotors,
                                 thrust_coefficient_N_s2=1.3 * plant.rotors.thrust_coefficient_N_s2)
    plant.rotors = rotors
    q_new, v_new = rkmk4_step_fast(plant, q, v, inp, 1e-3)
    q_ref, v_ref = SlowPlant(model, rotors=rotors).step(q, v, inp, 1e-3)
    assert rel_err(q_new, q_ref) < 1e-12 and rel_err(v_new, v_ref) < 1e-12


def test_a_plant_whose_air_is_replaced_is_stepped_with_the_new_one(model, rng):
    """Likewise for the aerodynamic parameters: after ``plant.aero`` is replaced (here: the
    literature's drag, then twice that), the next step uses the new air."""
    import dataclasses

    from quadmanip.scenario import Aerodynamics, Ground

    no_ground, air = Ground(enabled=False), Aerodynamics.literature()
    thicker = dataclasses.replace(
        air, rotor_drag_N_s2_per_m_rad=2.0 * air.rotor_drag_N_s2_per_m_rad,
        yaw_drag_N_m_s_per_rad=2.0 * air.yaw_drag_N_m_s_per_rad)
    plant = Plant(model, aero=air, ground=no_ground)
    q, v, inp = random_case(model, rng, 0.02)
    v[:3] += 3.0  # a wind on the rotors
    rkmk4_step_fast(plant, q, v, inp, 1e-3)
    plant.aero = thicker
    q_new, v_new = rkmk4_step_fast(plant, q, v, inp, 1e-3)
    q_ref, v_ref = SlowPlant(model, aero=thicker, ground=no_ground).step(q, v, inp, 1e-3)
    assert rel_err(q_new, q_ref) < 1e-12 and rel_err(v_new, v_ref) < 1e-12
    q_old, v_old = SlowPlant(model, aero=air, ground=no_ground).step(q, v, inp, 1e-3)
    assert rel_err(v_old, v_ref) > 1e-9  # the two airs do differ


@pytest.mark.parametrize("integrator", ["rkmk4", "semi_implicit_euler"])
def test_array_and_list_drivers_take_the_same_step(model, monkeypatch, integrator):
    """The steppers have two drivers around the same kernels: on lists (plain-Python kernels)
    and on arrays (compiled kernels). On the plain-Python path (where both can run) they take
    the same step, with and without per-rotor thrust factors and external forces."""
    from quadmanip import kernels
    from quadmanip.kernels import plant_step

    if kernels.ACTIVE != "pure":
        pytest.skip("the list driver needs the plain-Python kernels (QUADMANIP_KERNELS=pure)")
    from quadmanip.kernels.plant_step import FastRKMK4, FastSemiImplicitEuler

    cls = FastRKMK4 if integrator == "rkmk4" else FastSemiImplicitEuler
    plant = Plant(model, integrator=integrator)
    fext = pin.StdVec_Force()
    for _ in range(model.model.njoints):
        fext.append(pin.Force.Zero())
    fext[1] = pin.Force(np.array([0.3, -0.1, 0.5]), np.array([0.01, 0.02, -0.01]))

    def push(q, v):  # a constant push on the root body (LOCAL frame)
        return fext

    results = {}
    for pure in (True, False):
        monkeypatch.setattr(plant_step, "_PURE", pure)
        stepper, draws = cls(plant), np.random.default_rng(7)
        results[pure] = []
        for i in range(10):
            q, v, inp = random_case(model, draws, float(draws.uniform(0, 5)))
            factor = None if i % 2 else inp.rotor_thrust_factor
            if i % 2 == 0 and factor is None:
                factor = draws.uniform(0.5, 1.0, 4)
            results[pure].append(stepper.step(q, v, inp.rotor_speed_rad_s, inp.arm_torque_Nm,
                                              1e-3, factor, push if i % 3 == 0 else None))
    for (q_list, v_list), (q_arr, v_arr) in zip(results[True], results[False], strict=True):
        assert rel_err(q_arr, q_list) < 1e-14 and rel_err(v_arr, v_list) < 1e-14
