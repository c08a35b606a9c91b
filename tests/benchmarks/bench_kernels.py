"""Cost of each per-step kernel [µs per call], plain Python and numba-compiled side by side.

Run: ``python tests/benchmarks/bench_kernels.py [--number N] [--no-startup]``. The path is
chosen once per process (``QUADMANIP_KERNELS``), so the script runs itself twice, with
``QUADMANIP_KERNELS=pure`` and ``=fast``, and prints one table: each kernel, the kernel RKMK4
plant step (``FastRKMK4.step``) and today's ``Plant.step``. Then the start-up cost: a
process that compiles every kernel into an empty cache, and a second one that loads them from
that cache. Figures only, no assertions: CPU time of the process (``time.process_time``), min
over 7 samples, so that other jobs on a shared machine inflate the figures less.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
import timeit
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def _cases():
    """(name, callable) pairs: one realistic call of each kernel, arguments built once."""
    import numpy as np
    import pinocchio as pin

    from quadmanip import Plant, PlantInput, QuadManipModel
    from quadmanip.control.attitude import AttitudeGains
    from quadmanip.control.position import PositionGains
    from quadmanip.kernels import ACTIVE, lie
    from quadmanip.kernels import control as kc
    from quadmanip.kernels import estimation as ke
    from quadmanip.kernels import quaternion as kq
    from quadmanip.kernels import rotors as kr
    from quadmanip.kernels.arm_servo import arm_servo
    from quadmanip.kernels.flight import (
        FLIGHT_INPUTS,
        FLIGHT_OUTPUTS,
        flight_control,
        flight_params,
    )
    from quadmanip.kernels.plant_step import FastRKMK4, integrate_config

    q4 = (0.99, 0.05, -0.08, 0.1)
    n = sum(x * x for x in q4) ** 0.5
    q4 = tuple(x / n for x in q4)
    qd4 = (1.0, 0.0, 0.0, 0.0)
    v3, w3 = (0.1, -0.2, 0.05), (0.3, -0.2, 0.1)
    att = AttitudeGains()
    coeffs = PositionGains()._arrays["coeffs"]
    b, k, d, smax = 5.87e-6, 1.57e-7, 0.141, 700.0**2
    wrench = (8.5, 0.05, -0.04, 0.01)
    inertia = (0.01, 0.001, 0.0, 0.0, 0.008, 0.0005, 0.0, 0.0, 0.002)
    twist = (1e-3, -2e-3, 5e-4, 1e-4, -2e-4, 5e-5)
    xi = (1.0, -2.0, 0.5, 0.1, -0.2, 0.05)

    model = QuadManipModel.from_params()
    lay = model.layout
    plant = Plant(model)
    q = model.configuration((0.0, 0.0, 1.0), q4, (0.3, 0.8, -0.5))
    v = np.zeros(lay.nv)
    v[lay.base_angular_velocity] = w3
    v[lay.arm_v] = (0.5, -0.5, 0.5)
    hover = np.sqrt(model.hover_rotor_speed_sq(b))
    inp = PlantInput(hover * np.array([1.01, 0.99, 1.0, 1.0]), model.arm_gravity_torque(q))
    theta = 1e-3 * v
    tau_zero = np.zeros(lay.nv)
    fparams = flight_params(att, PositionGains(), 11.5, 0.1, 9.81)
    finp = [0.1, -0.2, 1.0, 0.05, 0.0, -0.1, *q4, *w3, 0.0, 0.0, 1.0, 0.3, 0.01, 0.02, 0.0,
            0.01, -0.02, -0.05, 0.79, 0.2, 1e-3, *[0.0] * 9]  # no feed-forward (the paper's)
    assert len(finp) == FLIGHT_INPUTS
    fout = [0.0] * FLIGHT_OUTPUTS
    if ACTIVE != "pure":
        finp, fout = np.array(finp), np.array(fout)
    q_out = np.empty(lay.nq)

    stepper = FastRKMK4(plant)
    loop_step = _closed_loop_sketch(model, plant, q, v, fparams, stepper, _measure_into,
                                    flight_control, ke.thrust_average_update, arm_servo,
                                    kr.mixer_allocate, ACTIVE)
    return [
        ("quat_multiply", lambda: kq.quat_multiply(q4, qd4)),
        ("quat_rotate", lambda: kq.quat_rotate(q4, v3)),
        ("attitude_law", lambda: kc.attitude_law(
            q4, qd4, w3, v3, att.lambda_, att.rho, att.inner_limit_Nm, att.outer_limit_Nm)),
        ("position_law", lambda: kc.position_law(coeffs, v3, v3, w3)),
        ("integral_for_acceleration", lambda: kc.integral_for_acceleration(coeffs, v3, v3, w3)),
        ("desired_attitude_and_thrust", lambda: kc.desired_attitude_and_thrust(
            v3, 0.3, 0.79, 11.5, 9.81, 0.1)),
        ("gamma_arm_free_flight", lambda: kc.gamma_arm_free_flight(v3, 8.0, 0.79)),
        ("gamma_arm_pivot", lambda: kc.gamma_arm_pivot(v3, q4, 9.81)),
        ("mixer_allocate clip", lambda: kr.mixer_allocate(wrench, b, k, d, smax, False)),
        ("mixer_attitude_first", lambda: kr.mixer_attitude_first(wrench, b, k, d, smax)),
        ("mixer_wrench", lambda: kr.mixer_wrench((1e5, 1.1e5, 1e5, 0.9e5), b, k, d)),
        ("motor_lag_step", lambda: kr.motor_lag_step(wrench, wrench, 1e-3, 0.02)),
        ("arm_servo", lambda: arm_servo(
            v3, w3, v3, w3, v3, inertia, v3, (1.0, 1.0, 1.0), 2.0, 40.0, 1.0, 1e-3)),
        ("thrust_average_update", lambda: ke.thrust_average_update(
            5.0, 10, False, 0.0, 7.0, 8.5, q4, 6.0, 10.0, 10.0, 0.68, 9.81)),
        ("flight_control (whole law)", lambda: flight_control(fparams, finp, fout)),
        ("exp6", lambda: lie.exp6(twist)),
        ("dexp_inv_se3 (Jlog6·ξ)", lambda: lie.dexp_inv_se3(twist, xi)),
        ("integrate_config (array)", lambda: integrate_config(q, theta, 6, q_out)),
        ("4 × pin.aba (reference)", lambda: [
            pin.aba(model.model, model.data, q, v, tau_zero) for _ in range(4)]),
        ("FastRKMK4.step", lambda: stepper.step(q, v, inp.rotor_speed_rad_s, inp.arm_torque_Nm,
                                                1e-3, inp.rotor_thrust_factor)),
        ("Plant.step (today)", lambda: plant.step(q, v, inp, 1e-3)),
        ("closed-loop step (sketch)", loop_step),
    ]


def _measure_into(q, v, root_dim, inp):
    """Perfect sensors of a free flyer written into the flight law's inputs: position [m] and
    velocity [m/s] of O in the world (``R(q) v_lin``), attitude ``(w, x, y, z)`` from
    Pinocchio's ``(x, y, z, w)``, body rate [rad/s]."""
    from quadmanip.kernels.quaternion import quat_rotate

    x, y, z, w = q[3], q[4], q[5], q[6]
    inp[0], inp[1], inp[2] = q[0], q[1], q[2]
    inp[3], inp[4], inp[5] = quat_rotate((w, x, y, z), (v[0], v[1], v[2]))
    inp[6], inp[7], inp[8], inp[9] = w, x, y, z
    inp[10], inp[11], inp[12] = v[3], v[4], v[5]


def _closed_loop_sketch(model, plant, q, v, fparams, stepper, measure_into, flight_control,
                        thrust_average_update, arm_servo, mixer_allocate, active):
    """One closed-loop step composed of kernels (sensors, flight law, estimator, arm servo with
    Pinocchio's CRBA and gravity, mixer, plant): an estimate of what the kernels allow, not the
    package's ClosedLoop (no log, no events)."""
    import numpy as np
    import pinocchio as pin

    from quadmanip.kernels.flight import FLIGHT_INPUTS, FLIGHT_OUTPUTS

    ctrl_model = model.copy()
    lay = model.layout
    rotors = plant.rotors
    b, k, d = rotors.thrust_coefficient_N_s2, rotors.drag_coefficient_Nm_s2, rotors.arm_length_m
    smax = rotors.max_speed_rad_s**2
    pure = active == "pure"
    finp = [0.0] * FLIGHT_INPUTS if pure else np.zeros(FLIGHT_INPUTS)
    fout = [0.0] * FLIGHT_OUTPUTS if pure else np.zeros(FLIGHT_OUTPUTS)
    finp[13:16] = [0.0, 0.0, 1.0] if pure else np.array([0.0, 0.0, 1.0])
    finp[23], finp[24], finp[25] = ctrl_model.total_mass_kg, ctrl_model.arm_mass_kg, 1e-3
    limit = tuple(float(x) for x in ctrl_model.model.effortLimit[lay.arm_v])
    servo_state = [(0.3, 0.8, -0.5), (0.0, 0.0, 0.0)]
    est = [0.0, 0, False, 0.0]
    cm, cd = ctrl_model.model, ctrl_model.data
    arm_q, arm_v = lay.arm_q, lay.arm_v

    def step():
        measure_into(q.tolist() if pure else q, v.tolist() if pure else v, 6, finp)
        s_hat = ctrl_model.arm_first_moment(q[arm_q])
        finp[20:23] = s_hat.tolist() if pure else s_hat
        flight_control(fparams, finp, fout)
        est[:] = thrust_average_update(*est, 7.0, fout[0], finp[6:10], 6.0, 10.0, 10.0,
                                       0.68, 9.81)
        mass = pin.crba(cm, cd, q)[arm_v, arm_v]
        grav = pin.computeGeneralizedGravity(cm, cd, q)[arm_v]
        torque, _, _, ref_next, rate_next = arm_servo(
            servo_state[0], servo_state[1], (0.3, 0.8, -0.5), tuple(q[arm_q].tolist()),
            tuple(v[arm_v].tolist()), tuple(mass.ravel().tolist()), tuple(grav.tolist()), limit,
            2.0, 40.0, 1.0, 1e-3)
        servo_state[0], servo_state[1] = ref_next, rate_next
        _, speed, _, _ = mixer_allocate(tuple(fout[0:4]), b, k, d, smax, False)
        return stepper.step(q, v, np.array(speed), np.array(torque), 1e-3)

    return step


def _measure(number: int) -> dict:
    from quadmanip.kernels import ACTIVE

    out = {"active": ACTIVE, "us": {}}
    for name, call in _cases():
        call()  # compile / load from the cache
        reps = number // 10 if name.startswith(("rkmk4", "Plant", "4 ×", "closed")) else number
        best = min(timeit.repeat(call, number=reps, repeat=7, timer=time.process_time))
        out["us"][name] = best / reps * 1e6
    return out


def _startup() -> dict:
    """Import + first call of every kernel, in a fresh process."""
    start = time.perf_counter()
    import quadmanip.kernels  # noqa: F401

    t_import = time.perf_counter() - start
    for name, call in _cases():
        if name.startswith(("4 ×", "Plant", "closed")):
            continue
        call()
    return {"import_s": t_import, "first_calls_s": time.perf_counter() - start - t_import}


def _child(mode: str, args: list[str], env_extra: dict | None = None) -> dict:
    env = dict(os.environ, QUADMANIP_KERNELS=mode, PYTHONPATH=str(ROOT))
    env.update(env_extra or {})
    res = subprocess.run(
        [sys.executable, __file__, *args], env=env, capture_output=True, text=True, check=True
    )
    return json.loads(res.stdout.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--number", type=int, default=20000, help="calls per timing sample")
    parser.add_argument("--no-startup", action="store_true", help="skip the start-up timing")
    parser.add_argument("--child", choices=["measure", "startup"], help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child == "measure":
        print(json.dumps(_measure(args.number)))
        return
    if args.child == "startup":
        print(json.dumps(_startup()))
        return

    pure = _child("pure", ["--child", "measure", "--number", str(args.number)])
    try:
        fast = _child("fast", ["--child", "measure", "--number", str(args.number)])
    except subprocess.CalledProcessError as exc:
        fast = None
        print(f"(no compiled path: {exc.stderr.strip().splitlines()[-1]})")
    print("µs per call (process CPU time, min of 7 samples):")
    print(f"{'kernel':<30}{'pure':>10}{'compiled':>10}{'speed-up':>10}")
    for name, us in pure["us"].items():
        f = fast["us"][name] if fast else float("nan")
        print(f"{name:<30}{us:>10.2f}{f:>10.2f}{us / f:>10.1f}")
    plant_today = pure["us"]["Plant.step (today)"]
    for label, res in (("pure", pure), ("compiled", fast)):
        if res:
            us = res["us"]["FastRKMK4.step"]
            print(f"plant step {label}: {us:.1f} µs = {plant_today / us:.1f}× Plant.step "
                  f"({plant_today:.1f} µs); {1e3 / us:.0f}× real time at 1 ms")
    if args.no_startup or fast is None:
        return
    with tempfile.TemporaryDirectory() as cache:
        env = {"NUMBA_CACHE_DIR": cache}
        first = _child("fast", ["--child", "startup"], env)
        second = _child("fast", ["--child", "startup"], env)
    pure_start = _child("pure", ["--child", "startup"])
    print("start-up (import quadmanip.kernels, then the first call of every kernel):")
    for label, r in (("pure", pure_start), ("compiled, empty cache", first),
                     ("compiled, cached", second)):
        print(f"  {label:<24} import {r['import_s']:.2f} s + first calls "
              f"{r['first_calls_s']:.2f} s")


if __name__ == "__main__":
    main()
