"""Kernels of the control laws, mixer, motor lag, servo and estimator equal the existing code.

Each kernel runs on the active path (``quadmanip.kernels.ACTIVE``: compiled by numba, or plain
Python) and is compared with the module it restates, on random inputs, to 1e-12 relative;
boolean flags must be identical, and each case set hits both values of every flag.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from quadmanip import quaternion as quat
from quadmanip.control.arm_servo import ArmServo, ArmServoGains, ArmServoState
from quadmanip.control.attitude import AttitudeGains, attitude_torque_single
from quadmanip.control.position import (
    AxisGains,
    PositionGains,
    desired_attitude_and_thrust,
    position_acceleration_single,
)
from quadmanip.estimation.thrust_average import ThrustAverageEstimator
from quadmanip.interfaces import Measurement
from quadmanip.kernels import control as kc
from quadmanip.kernels import estimation as ke
from quadmanip.kernels import quaternion as kq
from quadmanip.kernels import rotors as kr
from quadmanip.kernels.arm_servo import arm_servo
from quadmanip.params import RotorParams
from quadmanip.rotors import Mixer, MotorLag, rotor_momentum_z

REL = 1e-12


def assert_rel(actual, expected, rel: float = REL) -> None:
    """``max |actual − expected| <= rel · max |expected|`` (elementwise arrays, any shape)."""
    a, e = np.asarray(actual, dtype=float), np.asarray(expected, dtype=float)
    assert a.shape == e.shape, (a.shape, e.shape)
    scale = max(float(np.max(np.abs(e))), 1e-300)
    err = float(np.max(np.abs(a - e)))
    assert err <= rel * scale, f"error {err:.3e} > {rel:g} × {scale:.3e}: {a} vs {e}"


def unit_quat(rng) -> np.ndarray:
    q = rng.normal(size=4)
    return q / np.linalg.norm(q)


def t(x) -> tuple:
    """A tuple of Python floats (the kernels' preferred argument)."""
    return tuple(float(v) for v in x)


def test_quaternion_kernels(rng):
    for _ in range(200):
        p, q, vec = unit_quat(rng), unit_quat(rng), rng.normal(size=3) * 10
        assert_rel(kq.quat_multiply(t(p), t(q)), quat.multiply(p, q))
        rot = quat.rotation_matrix(q)
        assert_rel(kq.quat_rotate(t(q), t(vec)), rot @ vec)
        assert_rel(kq.quat_error(t(q), t(p)), quat.error_quaternion(q, p))
    # arrays are accepted as well as tuples
    assert_rel(kq.quat_multiply(p, q), quat.multiply(p, q))


def test_attitude_law_kernel(rng):
    """Eq. (20) from the kernel (its only copy): the error quaternion is the quaternion
    module's qd⁻¹ ⊗ q in the hemisphere qe0 >= 0, the torque keeps its bound, and where neither
    level saturates the torque is the linear law −(Γ̂arm + λ (w + ρ qe_v))."""
    gains = AttitudeGains()
    lam, rho = np.array(gains.lambda_), np.array(gains.rho)
    flags, linear = set(), 0
    for i in range(400):
        q, qd = unit_quat(rng), unit_quat(rng)
        if i % 2:  # small errors: unsaturated inner level
            qd = quat.multiply(q, quat.from_axis_angle(rng.normal(size=3), 0.02))
        w = rng.normal(size=3) * (0.3 if i % 2 else 8.0)
        gh = rng.normal(size=3) * (0.05 if i % 3 else 0.5)
        torque, qe, inner, outer = kc.attitude_law(
            t(q), t(qd), t(w), t(gh), gains.lambda_, gains.rho, gains.inner_limit_Nm,
            gains.outer_limit_Nm,
        )
        expected_qe = quat.error_quaternion(q, qd)
        expected_qe = expected_qe if expected_qe[0] >= 0 else -expected_qe
        assert_rel(qe, expected_qe)
        flags.update(inner + outer)
        assert all(abs(torque[j]) <= gains.outer_limit_Nm[j] for j in range(3))
        if not any(inner + outer):
            linear += 1
            assert_rel(torque, -(gh + lam * (w + rho * np.array(qe[1:]))))
        # the array form applies the same kernel
        batch = attitude_torque_single(gains, q, qd, w, gh)
        assert tuple(batch.torque_body_Nm) == torque
    assert flags == {True, False} and linear > 50


@pytest.mark.parametrize("form", ["nested", "paper"])
def test_position_law_and_integral_reset_kernels(rng, form):
    """The position law keeps |r_i| <= r̄_i; the bumpless reset's integral gives back the target
    acceleration through the law wherever it says it is exact."""
    gains = PositionGains(
        AxisGains(0.8, 0.35, 0.3, 2.0), AxisGains(0.9, 0.4, 0.2, 2.5),
        AxisGains(2.1, 1.05, 1.0, 7.0), form=form,
    )
    coeffs = gains._arrays["coeffs"]
    rbar = (2.0, 2.5, 7.0)
    seen_sat, seen_exact, checked = set(), set(), 0
    for i in range(400):
        scale = 0.05 if i % 2 else 3.0
        xi, e, v = (rng.normal(size=3) * scale for _ in range(3))
        r, sat = kc.position_law(coeffs, t(xi), t(e), t(v))
        assert all(abs(r[j]) <= rbar[j] * (1 + 1e-12) for j in range(3))
        seen_sat.update(sat)
        target = rng.normal(size=3) * (0.3 if i % 2 else 5.0)
        integral, exact = kc.integral_for_acceleration(coeffs, t(target), t(e), t(v))
        seen_exact.update(exact)
        got = kc.position_law(coeffs, integral, t(e), t(v))[0]
        for j in range(3):
            if exact[j]:
                checked += 1
                assert abs(got[j] - target[j]) <= 1e-9 * max(1.0, abs(target[j]))
    assert seen_sat == {True, False} and seen_exact == {True, False} and checked > 300


def test_desired_attitude_and_thrust_kernel(rng):
    """Eqs. (38)-(39) from the kernel: R(qd) e3 = b3 = f/|f| with f = r + g e3, the ZYX yaw of
    qd is the commanded yaw, qd0 >= 0, and u = m̂ |f| clamped to [u_min, u_max]."""
    clamped_seen = set()
    cases = [(np.array([0.0, 0.0, -9.81]), 0.3, 0.7)]  # |f| = 0: b3 = e3
    for i in range(400):
        accel = rng.normal(size=3) * (1.0 if i % 2 else 12.0)
        cases.append((accel, float(rng.uniform(-3, 3)), float(rng.uniform(0.5, 1.2))))
    for accel, yaw, mass in cases:
        u, qd, b3, clamped = kc.desired_attitude_and_thrust(t(accel), yaw, mass, 11.5, 9.81, 0.1)
        f = accel + np.array([0.0, 0.0, 9.81])
        norm = np.linalg.norm(f)
        direction = f / norm if norm > 1e-12 else np.array([0.0, 0.0, 1.0])
        assert_rel(b3, direction)
        assert_rel(quat.rotation_matrix(np.array(qd)) @ np.array([0.0, 0.0, 1.0]), direction)
        assert qd[0] >= 0.0
        if norm > 1e-12 and abs(direction[2]) > 1e-3:
            yaw_of_qd = quat.euler_zyx_from_quaternion(np.array(qd))[2]
            assert abs(math.remainder(yaw_of_qd - yaw, 2 * math.pi)) < 1e-9
        assert u == min(max(mass * norm, 0.1), 11.5) and clamped == (not 0.1 <= mass * norm <= 11.5)
        clamped_seen.add(clamped)
    assert clamped_seen == {True, False}


@pytest.mark.parametrize("form", ["free_flight", "pivot"])
def test_gamma_arm_kernels(model, rng, form):
    """Γarm = −(u/mT) S × e3 (free flight) and −g S × (Rᵀ e3) (pivot), base frame, from the
    model's first moment; the model's method is the same kernel."""
    e3 = np.array([0.0, 0.0, 1.0])
    for _ in range(100):
        model.set_load_mass(float(rng.uniform(0.0, 0.2)))
        s = model.arm_first_moment(rng.uniform(-1.5, 1.5, 3))
        u, qw = float(rng.uniform(0.5, 11.5)), unit_quat(rng)
        if form == "free_flight":
            got = kc.gamma_arm_free_flight(t(s), u, model.total_mass_kg)
            expected = -(u / model.total_mass_kg) * np.cross(s, e3)
        else:
            got = kc.gamma_arm_pivot(t(s), t(qw), model.gravity_m_s2)
            expected = -model.gravity_m_s2 * np.cross(s, quat.rotation_matrix(qw).T @ e3)
        assert_rel(got, expected)
        ref = model.gamma_arm_from_first_moment(s, thrust_N=u, quat_wxyz=qw, form=form)
        assert tuple(ref) == tuple(got)


@pytest.mark.parametrize("method", ["clip", "attitude_first"])
def test_mixer_kernel(rng, method):
    rotors = RotorParams()
    mixer = Mixer(rotors, method)
    b, k, d = rotors.thrust_coefficient_N_s2, rotors.drag_coefficient_Nm_s2, rotors.arm_length_m
    smax = rotors.max_speed_rad_s**2
    seen = set()
    for i in range(400):
        wrench = np.array([rng.uniform(0.5, 12.0), *(rng.normal(size=3) * [0.3, 0.3, 0.05])])
        if i % 2:
            wrench[1:] *= 0.05  # feasible demands
        ref = mixer.allocate(wrench)
        sq, speed, applied, sat = kr.mixer_allocate(t(wrench), b, k, d, smax,
                                                    method == "attitude_first")
        assert sat == tuple(bool(x) for x in ref.saturated)
        seen.update(sat)
        assert_rel(sq, ref.speed_sq_rad2_s2)
        assert_rel(speed, ref.speed_rad_s)
        assert_rel(applied, ref.wrench)
        assert_rel(kr.mixer_wrench(sq, b, k, d), mixer.wrench(np.array(sq)))
        assert_rel(kr.mixer_unclipped(t(wrench), b, k, d), mixer.unclipped(wrench))
        s = rng.uniform(0, 700, 4)
        assert_rel([kr.rotor_momentum(t(s), rotors.rotor_inertia_kgm2)],
                   [rotor_momentum_z(s, rotors.rotor_inertia_kgm2)])
    assert seen == {True, False}


@pytest.mark.parametrize("time_constant_s", [None, 0.02])
def test_motor_lag_kernel(rng, time_constant_s):
    start = rng.uniform(200, 600, 4)
    lag = MotorLag(time_constant_s, start)
    speed = t(start)
    for _ in range(50):
        cmd = rng.uniform(200, 600, 4)
        ref = lag.step(cmd, 1e-3)
        speed = kr.motor_lag_step(speed, t(cmd), 1e-3, time_constant_s or 0.0)
        assert_rel(speed, ref)


def test_arm_servo_kernel(model, rng):
    servo = ArmServo(model, ArmServoGains(2.0, 40.0, 0.9))
    g = servo.gains
    lay = model.layout
    limit = t(servo.effort_limit_Nm)
    flags = set()
    for i in range(200):
        load = float(rng.uniform(0.0, 0.2))
        qw = unit_quat(rng)
        q = model.configuration(rng.normal(size=3), qw, rng.uniform(-1.5, 1.5, 3))
        v = rng.normal(size=lay.nv) * (0.2 if i % 2 else 3.0)
        state = ArmServoState(rng.uniform(-1.5, 1.5, 3), rng.normal(size=3), load)
        targets = rng.uniform(-1.5, 1.5, 3)
        out, nxt = servo.compute(state, q, v, targets, 1e-3)
        # the inputs the servo gives its kernel: effective inertia and gravity at the estimate
        m = servo.vehicle.effective_arm_inertia(q, load)
        grav = servo.vehicle.arm_gravity_torque(q, load)
        torque, sat, acc, ref_next, rate_next = arm_servo(
            t(state.reference_rad), t(state.reference_rate_rad_s), t(targets), t(q[lay.arm_q]),
            t(v[lay.arm_v]), t(np.triu(m).ravel()), t(grav), limit,
            g.reference_natural_frequency_rad_s, g.bandwidth_rad_s, g.damping_ratio, 1e-3,
        )
        # ... and the law written in numpy, independently of the kernel
        wn, wb, zeta, h = 2.0, 40.0, 0.9, 1e-3
        x = state.reference_rad - targets
        xd = state.reference_rate_rad_s
        accel = -wn * wn * x - 2.0 * wn * xd
        err = state.reference_rad - q[lay.arm_q]
        cmd = accel + 2 * zeta * wb * (xd - v[lay.arm_v]) + wb * wb * err
        raw = m @ cmd + grav
        assert_rel(out.torque_Nm, np.clip(raw, -servo.effort_limit_Nm, servo.effort_limit_Nm))
        assert_rel(out.reference_accel_rad_s2, accel)
        decay = np.exp(-wn * h)
        assert_rel(nxt.reference_rad, decay * ((1 + wn * h) * x + h * xd) + targets)
        assert_rel(torque, out.torque_Nm)
        assert sat == tuple(bool(x) for x in out.saturated)
        flags.update(sat)
        assert_rel(acc, out.reference_accel_rad_s2)
        assert_rel(ref_next, nxt.reference_rad)
        assert_rel(rate_next, nxt.reference_rate_rad_s)
    assert flags == {True, False}


def test_thrust_average_kernel(rng):
    est = ThrustAverageEstimator(
        window_s=(0.01, 0.03), switch_time_s=0.04, mass_without_load_kg=0.68
    )
    state = est.initial_state()
    kstate = (0.0, 0, False, 0.0)
    released = False
    for step in range(60):
        t_s = step * 1e-3
        u, qw = float(rng.uniform(7.0, 9.0)), unit_quat(rng)
        zero = np.zeros(3)
        state = est.update(state, t_s, u, Measurement(zero, zero, np.asarray(qw), zero, zero, zero))
        kstate = ke.thrust_average_update(*kstate, t_s, u, t(qw), 0.01, 0.03, 0.04,
                                          est.mass_without_load_kg, est.gravity_m_s2)
        assert_rel([kstate[0]], [state.mass_sum_kg])
        assert kstate[1] == state.samples
        assert kstate[2] == (state.load_mass_kg is not None)
        if kstate[2]:
            assert_rel([kstate[3]], [state.load_mass_kg])
            released = True
    assert released and state.samples == 20


def test_saturate_kernel():
    assert kc.saturate(2.0, 1.5) == (1.5, True)
    assert kc.saturate(-2.0, 1.5) == (-1.5, True)
    assert kc.saturate(0.25, 1.5) == (0.25, False)
    assert math.isnan(kc.saturate(float("nan"), 1.0)[0])


@pytest.mark.parametrize(
    ("form", "gamma_form", "feedforward"),
    [("nested", "free_flight", True), ("paper", "pivot", True), ("nested", "free_flight", False)],
)
def test_flight_control_kernel_equals_the_flight_controller(model, rng, form, gamma_form,
                                                            feedforward):
    """The FlightController (which runs the kernel) against the array-backend laws of
    quadmanip.control (position chains, desired attitude, Γarm, eq. 20) written in numpy."""
    from quadmanip.control.attitude import attitude_torque_single
    from quadmanip.control.flight import FlightController, FlightReference, FlightState, measure
    from quadmanip.load_dependent import gamma_arm

    ctrl = FlightController(model, AttitudeGains(outer_limit_Nm=(0.2, 0.2, 0.05)),
                            position_gains=PositionGains(form=form),
                            gamma_arm_form=gamma_form, gamma_arm_feedforward=feedforward)
    flags = {"clamped": set(), "outer": set(), "pos": set()}
    for i in range(150):
        q = model.configuration(rng.normal(size=3), unit_quat(rng), rng.uniform(-1.5, 1.5, 3))
        v = rng.normal(size=model.layout.nv) * (0.2 if i % 2 else 4.0)
        meas = measure(model, q, v)
        ref = FlightReference(meas.position_world_m + rng.normal(size=3) * 0.5,
                              float(rng.uniform(-3, 3)))
        load = float(rng.uniform(0.0, 0.2))
        state = FlightState(rng.normal(size=3) * 0.3, load)
        dt = 1e-3
        cmd, nxt = ctrl.compute_from_measurement(state, meas, ref, dt)
        error = meas.position_world_m - ref.position_world_m
        pos = position_acceleration_single(
            ctrl.position_gains, state.position_integral_m_s, error, meas.velocity_world_m_s
        )
        mass = ctrl.vehicle.total_mass_kg(load)
        ta = desired_attitude_and_thrust(pos.accel_m_s2, ref.yaw_rad, mass, ctrl.thrust_max_N,
                                         ctrl.gravity_m_s2, ctrl.thrust_min_N)
        s_hat = ctrl.vehicle.first_moment(meas.arm_angles_rad, load)
        gamma = (
            gamma_arm(s_hat, mass, ctrl.gravity_m_s2, float(ta.thrust_N), meas.quat_wxyz,
                      gamma_form)
            if feedforward
            else np.zeros(3)
        )
        att = attitude_torque_single(ctrl.attitude_gains, meas.quat_wxyz, ta.quat_desired_wxyz,
                                     meas.rate_body_rad_s, gamma)
        clamped = bool(ta.thrust_clamped)
        integral = state.position_integral_m_s + (0.0 if clamped else dt) * error
        assert_rel([cmd.thrust_N], [float(ta.thrust_N)])
        assert_rel(cmd.torque_body_Nm, att.torque_body_Nm)
        assert_rel(cmd.quat_desired_wxyz, ta.quat_desired_wxyz)
        assert_rel(cmd.accel_m_s2, pos.accel_m_s2)
        if feedforward:
            assert_rel(cmd.gamma_arm_hat_Nm, gamma)
        else:
            assert not np.any(cmd.gamma_arm_hat_Nm)
        assert_rel(nxt.position_integral_m_s, integral)
        assert_rel(cmd.com_offset_hat_m, s_hat / ctrl.vehicle.arm_mass_kg(load))
        f = cmd.flags
        assert np.array_equal(f.attitude_inner, att.inner_saturated)
        assert np.array_equal(f.attitude_outer, att.outer_saturated)
        assert np.array_equal(f.position, pos.saturated)
        assert f.thrust_clamped == clamped
        flags["clamped"].add(f.thrust_clamped)
        flags["outer"].update(bool(x) for x in f.attitude_outer)
        flags["pos"].update(bool(x) for x in f.position)
    assert all(s == {True, False} for s in flags.values()), flags




_ALLOCATION_BALANCE = """
import gc, json, sys
import quadmanip as qm
from numba.core.runtime import rtsys

sc = qm.load_scenario("paper").replace(duration_s=12.0, arm_targets=(), disturbances=())
runs = [lambda: qm.simulate(sc), lambda: qm.simulate_batch([sc] * 3),
        lambda: qm.simulate(sc.replace(integrator="semi_implicit_euler"))]
for run in runs:
    run()  # the kernels loaded (or compiled) before the count
gc.collect()
before = rtsys.get_allocation_stats()
for run in runs:
    result = run()
    del result
gc.collect()
after = rtsys.get_allocation_stats()
print(json.dumps({"alloc": after.alloc - before.alloc, "free": after.free - before.free}))
"""


@pytest.mark.parametrize("native", ["1", "0"])
def test_entry_points_without_reference_counting_leave_no_allocation_behind(native):
    """The engine's entry points compiled without numba's reference counting
    (``@kernel(refcount=False)``: the step on the arena, with and without the native library,
    both integrators, N = 1 and a batch) free every array their callees allocate: a process
    that flies them counts as many frees as allocations (numba's allocation statistics), and
    it allocated some (the laws' scratch arrays), so the count was live."""
    import json
    import os
    import subprocess
    import sys

    from quadmanip import kernels

    if kernels.ACTIVE != "fast":
        pytest.skip("the compiled kernels' reference counting: the plain-Python path has none")
    env = dict(os.environ, NUMBA_NRT_STATS="1", QUADMANIP_NATIVE=native)
    done = subprocess.run([sys.executable, "-c", _ALLOCATION_BALANCE], capture_output=True,
                          text=True, env=env, timeout=900)
    assert done.returncode == 0, done.stderr[-3000:]
    counts = json.loads(done.stdout.strip().splitlines()[-1])
    assert counts["alloc"] > 1000, counts
    assert counts["free"] == counts["alloc"], counts
