"""The two kernel paths give the same numbers; the path switch and the disk cache work.

The test process runs the active path (``quadmanip.kernels.ACTIVE``); a subprocess runs the
other one (``QUADMANIP_KERNELS=pure`` or ``fast``) on the same inputs, and every output must
agree to 1e-12 relative (most are bit-identical). Without numba there is no other path: then
``QUADMANIP_KERNELS=fast`` must fail with a one-line :class:`KernelError`.

Run as a script (``python tests/test_kernels_paths.py``) this file prints the outputs of the
path selected by the environment as JSON.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
try:
    import numba  # noqa: F401

    HAS_NUMBA = True
except ImportError:
    HAS_NUMBA = False


def outputs() -> dict:
    """Every kernel on seeded random inputs, and 200 kernel RKMK4 steps: name -> floats."""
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
    from quadmanip.kernels.plant_step import FastRKMK4

    rng = np.random.default_rng(7)

    def tup(n, scale=1.0):
        return tuple(float(x) for x in rng.normal(size=n) * scale)

    def unit():
        q = rng.normal(size=4)
        return tuple(float(x) for x in q / np.linalg.norm(q))

    def flat(x):
        if isinstance(x, (tuple, list)):
            return [y for item in x for y in flat(item)]
        return [float(x)]

    att = AttitudeGains()
    coeffs = PositionGains()._arrays["coeffs"]
    b, k, d, smax = 5.87e-6, 1.57e-7, 0.141, 700.0**2
    out: dict[str, list[float]] = {"active": [1.0 if ACTIVE == "fast" else 0.0]}
    params = flight_params(att, PositionGains(), 11.5, 0.1, 9.81)

    def add(name, value):
        out.setdefault(name, []).extend(flat(value))

    for _ in range(50):
        add("quat", (kq.quat_multiply(unit(), unit()), kq.quat_rotate(unit(), tup(3)),
                     kq.quat_error(unit(), unit())))
        add("attitude", kc.attitude_law(unit(), unit(), tup(3, 3.0), tup(3, 0.3), att.lambda_,
                                        att.rho, att.inner_limit_Nm, att.outer_limit_Nm))
        add("position", kc.position_law(coeffs, tup(3), tup(3), tup(3)))
        add("integral", kc.integral_for_acceleration(coeffs, tup(3, 3.0), tup(3), tup(3)))
        add("thrust", kc.desired_attitude_and_thrust(tup(3, 5.0), float(rng.normal()), 0.79,
                                                     11.5, 9.81, 0.1))
        add("gamma", (kc.gamma_arm_free_flight(tup(3), 8.0, 0.79),
                      kc.gamma_arm_pivot(tup(3), unit(), 9.81)))
        wrench = (float(rng.uniform(1, 12)), *tup(3, 0.2))
        add("mixer", (kr.mixer_allocate(wrench, b, k, d, smax, False),
                      kr.mixer_allocate(wrench, b, k, d, smax, True)))
        add("lag", kr.motor_lag_step(tup(4, 100.0), tup(4, 100.0), 1e-3, 0.02))
        add("servo", arm_servo(tup(3), tup(3), tup(3), tup(3), tup(3), tup(9, 0.01), tup(3),
                               (0.5, 0.5, 0.5), 2.0, 40.0, 1.0, 1e-3))
        add("estimator", ke.thrust_average_update(3.0, 4, False, 0.0, 7.0, 8.0, unit(), 6.0,
                                                  10.0, 10.0, 0.68, 9.81))
        inp = list(tup(FLIGHT_INPUTS))
        inp[6:10] = unit()
        inp[23], inp[24], inp[25] = 0.79, 0.2, 1e-3
        res = [0.0] * FLIGHT_OUTPUTS if ACTIVE == "pure" else np.zeros(FLIGHT_OUTPUTS)
        flight_control(params, inp if ACTIVE == "pure" else np.array(inp), res)
        add("flight", list(res))
        twist = tup(6, float(np.exp(rng.uniform(-9, 1))))
        add("lie", (lie.exp6(twist), lie.dexp_inv_se3(twist, tup(6)),
                    lie.integrate_so3(unit(), twist[3:]), lie.dexp_inv_so3(twist[3:], tup(3))))
    model = QuadManipModel.from_params()
    plant = Plant(model)
    q = model.configuration((0.0, 0.0, 1.0), unit(), (0.3, 0.8, -0.5))
    v = rng.normal(size=model.layout.nv)
    inp = PlantInput(rng.uniform(300, 500, 4), rng.normal(size=3) * 0.1, (),
                     rng.uniform(0.7, 1.0, 4))
    stepper = FastRKMK4(plant)
    for _ in range(200):
        q, v = stepper.step(q, v, inp.rotor_speed_rad_s, inp.arm_torque_Nm, 1e-3,
                            inp.rotor_thrust_factor)
    add("plant", (q.tolist(), v.tolist()))
    from quadmanip.plant import ExternalForce
    from quadmanip.scenario import Ground

    grounded = Plant(model, ground=Ground())
    contact = grounded.contact
    q = model.configuration((0.0, 0.0, -0.003), unit(), (0.3, 0.8, -0.5))
    q[3:7] = (0.02, -0.03, 0.0, 1.0) / np.linalg.norm((0.02, -0.03, 0.0, 1.0))
    push = (ExternalForce(tup(3), "load", tup(3, 0.1), tup(3)),
            ExternalForce(tup(3), "base_link", tup(3, 0.1)))
    for _ in range(20):
        v = rng.normal(size=model.layout.nv) * 0.3
        st = contact.state(q, v)
        fext = contact.forces(q, v, grounded._external_forces(q, push))
        add("contact", (st.penetration_m.tolist(), st.normal_speed_m_s.tolist(),
                        st.force_world_N.ravel().tolist(), st.contact_world_m.ravel().tolist(),
                        [fext[j].vector.tolist() for j in range(len(fext))]))
    inp = PlantInput(np.full(4, 400.0), rng.normal(size=3) * 0.1, push)
    for _ in range(50):  # on the ground and pushed: Plant.step's Python RKMK4
        q, v = grounded.step(q, v, inp, 1e-3)
    add("ground", (q.tolist(), v.tolist()))
    return out


def _pythonpath() -> str:
    """This tree first, then the caller's PYTHONPATH."""
    return os.pathsep.join(p for p in (str(ROOT), os.environ.get("PYTHONPATH", "")) if p)


def run_path(mode: str, extra_env: dict | None = None) -> subprocess.CompletedProcess:
    env = dict(os.environ, QUADMANIP_KERNELS=mode, PYTHONPATH=_pythonpath())
    env.update(extra_env or {})
    return subprocess.run([sys.executable, __file__], env=env, capture_output=True, text=True,
                          timeout=900)


def test_the_other_path_gives_the_same_numbers():
    from quadmanip.kernels import ACTIVE

    here = outputs()
    if not HAS_NUMBA:
        res = run_path("fast")
        assert res.returncode != 0
        assert "QUADMANIP_KERNELS=fast needs numba" in res.stderr.strip().splitlines()[-1]
        return
    other = "pure" if ACTIVE == "fast" else "fast"
    res = run_path(other)
    assert res.returncode == 0, res.stderr
    there = json.loads(res.stdout.strip().splitlines()[-1])
    assert there["active"] != here["active"]  # the two processes really ran different paths
    assert set(there) == set(here)
    identical = 0
    for name, values in here.items():
        if name == "active":
            continue
        a, b = np.array(values), np.array(there[name])
        assert a.shape == b.shape, name
        scale = max(float(np.max(np.abs(a))), 1e-300)
        assert float(np.max(np.abs(a - b))) <= 1e-12 * scale, name
        identical += int(np.array_equal(a, b))
    assert identical >= 2  # most groups are bit-identical; libm may differ in the last bit


def test_bad_mode_is_refused_with_one_line():
    res = run_path("turbo")
    assert res.returncode != 0
    last = res.stderr.strip().splitlines()[-1]
    assert "QUADMANIP_KERNELS must be one of ('auto', 'fast', 'pure'); got 'turbo'" in last


def test_active_path_follows_the_environment():
    from quadmanip import kernels
    from quadmanip.kernels import control

    mode = os.environ.get("QUADMANIP_KERNELS", "auto")
    expected = "pure" if mode == "pure" or not HAS_NUMBA else "fast"
    assert kernels.ACTIVE == expected
    assert (kernels.numba_version() is None) == (expected == "pure")
    # the plain-Python function behind a kernel is the code the compiled path compiles
    plain = getattr(control.saturate, "py_func", control.saturate)
    assert plain(3.0, 1.0) == (1.0, True)
    assert (plain is control.saturate) == (expected == "pure")


def test_cache_folder_falls_back_when_the_package_folder_is_read_only(tmp_path, monkeypatch):
    from quadmanip import kernels

    package_cache = Path(kernels.__file__).resolve().parent / "__pycache__"
    real = kernels._writable
    monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)
    monkeypatch.setenv("HOME", str(tmp_path))
    monkeypatch.setattr(kernels, "_writable", lambda d: d != package_cache and real(d))
    chosen = kernels._ensure_cache_dir()
    assert chosen == str(tmp_path / ".cache" / "quadmanip" / "numba")
    assert os.environ["NUMBA_CACHE_DIR"] == chosen and Path(chosen).is_dir()
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path / "mine"))
    assert kernels._ensure_cache_dir() == str(tmp_path / "mine")  # the user's choice wins


@pytest.mark.skipif(not HAS_NUMBA, reason="the disk cache exists only on the compiled path")
def test_compiled_kernels_are_loaded_from_the_disk_cache(tmp_path):
    code = (
        "from quadmanip.kernels import control as kc\n"
        "kc.saturate(2.0, 1.0)\n"
        "s = kc.saturate.stats\n"
        "print(s.cache_hits.most_common(1), sum(s.cache_misses.values()))\n"
    )
    env = dict(os.environ, QUADMANIP_KERNELS="fast", PYTHONPATH=_pythonpath(),
               NUMBA_CACHE_DIR=str(tmp_path))
    runs = [subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                           text=True, timeout=300, check=True).stdout for _ in range(2)]
    assert runs[0].strip().endswith(" 1")  # first process: compiled (a cache miss)
    assert runs[1].strip().endswith(" 0") and "1)" in runs[1]  # second: loaded, no compile
    assert any(p.suffix == ".nbi" for p in tmp_path.rglob("*"))


if __name__ == "__main__":
    print(json.dumps(outputs()))
