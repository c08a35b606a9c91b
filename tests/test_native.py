"""Pinocchio's ABA and CRBA called from the compiled step (quadmanip.engine.native).

The library rebuilds each model joint by joint and calls Pinocchio's own algorithms; what it
returns must be ``pin.aba`` / ``pin.crba`` to the last bit, and a run on it must be the same
run, bit for bit, as the engine's step calling Pinocchio from Python (the path it replaces):
the paper scenario, and a mixed batch in two threads with every feature of the engine (loads,
variants, the pivot bench, semi-implicit Euler, sensor noise, a push, a rotor fault, a load
drop, a diverging vehicle).
"""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pinocchio as pin
import pytest

import quadmanip as qm
from quadmanip import kernels
from quadmanip.engine import native
from quadmanip.results import SERIES
from quadmanip.scenario import (
    ArmTarget,
    Disturbance,
    LoadMassChange,
    MeasurementNoise,
    RotorFault,
)

ON_FAST_PATH = kernels.ACTIVE == "fast" and os.environ.get(native.ENV_VAR, "auto") != "0"


def test_the_library_is_used_on_the_compiled_path():
    """CI builds the library (a C++ compiler and the Pinocchio headers of the build wheels):
    on the compiled path it must load, not fall back silently."""
    if not ON_FAST_PATH:
        assert not native.enabled()
        assert native.status().startswith("off")
        return
    assert native.enabled(), native.status()
    assert native.status().startswith("on"), native.status()


def _models():
    params = qm.VehicleParams()
    out = []
    for root in ("free_flyer", "pivot"):
        model = qm.QuadManipModel.from_params(params, root=root)
        for load in (0.0, 0.11, 1.0):
            model.set_load_mass(load)
            out.append((f"{root}-{load}", model.model.copy()))
    model = qm.QuadManipModel.from_params(params)
    bent = model.model.copy()
    bent.gravity.linear = np.array([0.3, -0.2, -9.7])
    bent.armature = np.linspace(0.0, 0.01, bent.nv)
    out.append(("gravity-armature", bent))
    return out


needs_library = pytest.mark.skipif(not ON_FAST_PATH, reason="the compiled path is off")


@needs_library
@pytest.mark.parametrize("name, model", _models(), ids=[name for name, _ in _models()])
def test_aba_and_crba_are_pinocchios_to_the_last_bit(name, model):
    handle = native.model_handle(model)
    assert handle is not None, name
    lib = native._STATE["lib"]
    data = model.createData()
    rng = np.random.default_rng(7)
    n = 64
    q = np.array([pin.randomConfiguration(model, -2 * np.ones(model.nq), 2 * np.ones(model.nq))
                  for _ in range(n)])
    v, tau = rng.normal(size=(n, model.nv)) * 3, rng.normal(size=(n, model.nv)) * 5
    a = np.zeros((n, model.nv))
    m = np.zeros((n, model.nv, model.nv))
    handles = np.full(n, handle, dtype=np.int64)
    rows = np.arange(n, dtype=np.int64)
    for threads in (1, 2):
        native.reserve_threads(threads)
        lib.qm_aba_columns(n, handles.ctypes.data, q.ctypes.data, model.nq, v.ctypes.data,
                           tau.ctypes.data, a.ctypes.data, model.nv, threads, 8, 0, None,
                           None, 0)
        m1 = np.zeros_like(m)
        lib.qm_crba_rows(n, rows.ctypes.data, handles.ctypes.data, handles.ctypes.data,
                         q.ctypes.data, model.nq, m.ctypes.data, m1.ctypes.data, model.nv ** 2,
                         threads, 8, 0)
        for i in range(n):
            assert np.array_equal(a[i], pin.aba(model, data, q[i], v[i], tau[i])), (name, i)
            ref = pin.crba(model, data, q[i])
            assert np.array_equal(m[i], ref) and np.array_equal(m1[i], ref), (name, i)
    assert np.ptp(a) > 1.0  # the states differ: the comparison compares something


@needs_library
def test_a_model_the_library_cannot_rebuild_is_left_to_pinocchio():
    model = pin.Model()
    joint = model.addJoint(0, pin.JointModelPlanar(), pin.SE3.Identity(), "planar")
    model.appendBodyToJoint(joint, pin.Inertia.Random(), pin.SE3.Identity())
    assert native.model_handle(model) is None
    # a model it rebuilds, changed afterwards, gets a handle of its own
    model = qm.QuadManipModel.from_params().model.copy()
    first = native.model_handle(model)
    model.inertias[2] = pin.Inertia(0.05, np.array([0.0, 0.0, 0.01]), np.eye(3) * 1e-5)
    second = native.model_handle(model)
    assert first is not None and second is not None and first != second


def _assert_same_runs(left, right):
    assert len(left) == len(right)
    for i, (x, y) in enumerate(zip(left, right, strict=True)):
        assert x.n_samples == y.n_samples, i
        for name in ("t_s", "q", "v", *(spec.name for spec in SERIES)):
            assert np.array_equal(getattr(x, name), getattr(y, name), equal_nan=True), (i, name)
        assert np.array_equal(x.final_q, y.final_q) and x.final_t_s == y.final_t_s, i
        assert (x.diagnostic is None) == (y.diagnostic is None), i


def _python_path(monkeypatch):
    """The engine's step calling pin.aba / pin.crba from Python (the path the library
    replaces), in this process, with ``pin.aba`` per vehicle: ``pin.abaInParallel``, which
    that path uses for groups of 8 vehicles or more, computes in Pinocchio's WORLD convention
    and differs from ``pin.aba`` (LOCAL, as the library) in the last bits."""
    from quadmanip.engine import runner

    monkeypatch.setattr(native, "enabled", lambda: False)
    monkeypatch.setattr(runner, "PARALLEL_MIN_GROUP", 10**9)


@needs_library
def test_the_paper_run_is_the_same_run_bit_for_bit(monkeypatch):
    paper = qm.load_scenario("paper")
    compiled = qm.simulate(paper)
    _python_path(monkeypatch)
    python = qm.simulate(paper)
    _assert_same_runs([compiled], [python])
    assert compiled.diagnostic is None and compiled.n_samples > 1000


def _mixed(n: int):
    paper = qm.load_scenario("paper")
    base = paper.replace(duration_s=1.5, record_every=5, estimator_window_start_s=0.4,
                         estimator_window_end_s=0.8, switch_time_s=0.8,
                         arm_targets=(ArmTarget(0.9, (0.0, 0.8, 0.8)),), disturbances=())
    kinds = [
        base,
        base.replace(load_mass_true_kg=0.05),
        base.replace(controller="dynamic_coupling"),
        base.replace(controller="geometric"),
        base.replace(integrator="semi_implicit_euler"),
        base.replace(plant="pivot", pd_world_m=(0.0, 0.0, 0.0)),
        base.replace(noise=MeasurementNoise(0.005, 0.02, 0.01, 0.02, seed=5)),
        base.replace(disturbances=(Disturbance(force_world_N=(1.0, 0.5, 0.0), start_s=1.0,
                                               duration_s=0.1, frame="end_effector"),)),
        base.replace(rotor_faults=(RotorFault(time_s=0.6, rotor=2, thrust_factor=0.6),)),
        base.replace(load_mass_changes=(LoadMassChange(time_s=1.1, mass_kg=0.0),)),
        base.replace(initial=base.initial.__class__(position_world_m=(0.0, 0.0, 1.0),
                                                    quat_wxyz=(0.6, 0.8, 0.0, 0.0))),
        # pushes on the compiled step: Euler, the pivot bench, the load, with a point off the
        # frame's origin, and more forces at once than it takes (PUSH_MAX: the plant's step)
        base.replace(integrator="semi_implicit_euler", disturbances=(Disturbance(
            force_world_N=(0.0, 1.0, 0.5), start_s=0.9, duration_s=0.2, frame="base_link",
            point_local_m=(0.1, 0.0, 0.02)),)),
        base.replace(plant="pivot", pd_world_m=(0.0, 0.0, 0.0), disturbances=(Disturbance(
            force_world_N=(0.8, 0.0, 0.0), start_s=0.9, duration_s=0.1, frame="load"),)),
        base.replace(disturbances=tuple(
            Disturbance(force_world_N=(0.2 * i, -0.1, 0.0), start_s=0.9 + 0.02 * i,
                        duration_s=0.2, frame=("load", "base_link")[i % 2])
            for i in range(native.PUSH_MAX + 1))),
    ]
    return [kinds[i % len(kinds)].replace(load_mass_true_kg=0.02 + 0.1 * (i % 7) / 7)
            if i >= len(kinds) else kinds[i] for i in range(n)]


@needs_library
@pytest.mark.parametrize("n_threads", [1, 2])
def test_a_mixed_batch_is_the_same_run_bit_for_bit(monkeypatch, n_threads):
    scenarios = _mixed(48)  # >= the library's PARALLEL_MIN: two threads really run
    compiled = qm.simulate_batch(scenarios, n_threads=n_threads)
    _python_path(monkeypatch)
    python = qm.simulate_batch(scenarios, n_threads=n_threads)
    _assert_same_runs(compiled, python)
    stopped = [r for r in compiled if r.diagnostic is not None]
    assert stopped and len(stopped) < len(compiled)  # the diverging one stopped, not all


@needs_library
def test_every_vehicle_of_a_batch_is_its_run_alone_bit_for_bit():
    """On the library, row n of a batch is its N = 1 run to the last bit (the same ABA, in
    the same convention, whatever the batch)."""
    scenarios = _mixed(24)
    batch = qm.simulate_batch(scenarios)
    _assert_same_runs(batch, [qm.simulate(s) for s in scenarios])


SHORT = ("import quadmanip as qm; s = qm.load_scenario('paper').replace(duration_s=0.05, "
         "arm_targets=(), disturbances=(), estimate_load=False); ")


def _run_code(code: str, **env) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          env={**os.environ, **env}, timeout=300)


def test_a_bad_switch_value_is_refused_naming_it():
    out = _run_code(SHORT + "qm.simulate(s)", QUADMANIP_NATIVE="maybe")
    assert out.returncode != 0
    assert "QUADMANIP_NATIVE must be 0, 1 or auto; got 'maybe'" in out.stderr


def test_native_off_says_so_and_flies():
    out = _run_code(SHORT + "from quadmanip.engine import native; r = qm.simulate(s); "
                    "print(native.status(), r.n_samples)", QUADMANIP_NATIVE="0")
    assert out.returncode == 0, out.stderr
    assert out.stdout.split()[:2] == ["off", "(QUADMANIP_NATIVE=0)"], out.stdout


def test_requiring_the_library_where_it_cannot_load_is_an_error():
    out = _run_code("from quadmanip.engine import native; print(native.enabled())",
                    QUADMANIP_NATIVE="1", QUADMANIP_KERNELS="pure")
    assert out.returncode != 0
    assert "QUADMANIP_NATIVE=1 but the compiled ABA / CRBA cannot be used" in out.stderr
    assert "plain Python" in out.stderr


@needs_library
def test_a_batch_in_shards_is_the_same_run_bit_for_bit(monkeypatch):
    """Two threads, each a session of its own (quadmanip.engine.shards), against one session
    of all the vehicles and against the step calling Pinocchio from Python."""
    from quadmanip.engine import shards

    scenarios = _mixed(2 * shards.SHARD_MIN)
    assert shards.shard_count(len(scenarios), 2) == 2
    sharded = qm.simulate_batch(scenarios, n_threads=2)
    one_session = qm.simulate_batch(scenarios, n_threads=1)
    _assert_same_runs(sharded, one_session)
    _python_path(monkeypatch)
    assert shards.shard_count(len(scenarios), 2) == 1
    _assert_same_runs(sharded, qm.simulate_batch(scenarios, n_threads=2))


@needs_library
def test_a_failing_shard_cancels_the_others_and_leaves_no_thread(monkeypatch):
    import threading
    import time

    from quadmanip.engine import shards
    from quadmanip.errors import Cancelled

    class Failing(shards.Session):
        def run(self, progress_bar=None):
            if self._run.slot == 1:
                time.sleep(0.2)
                raise RuntimeError("shard 1 broke")
            return super().run(progress_bar)

    seen = []

    class Watched(Failing):
        def run(self, progress_bar=None):
            try:
                return super().run(progress_bar)
            except Cancelled as exc:
                seen.append(exc)
                raise

    monkeypatch.setattr(shards, "Session", Watched)
    long = qm.load_scenario("paper").replace(duration_s=60.0, record_every=100)
    t0 = time.perf_counter()
    with pytest.raises(RuntimeError, match="shard 1 broke"):
        qm.simulate_batch([long] * (2 * shards.SHARD_MIN), n_threads=2)
    took = time.perf_counter() - t0
    print(f"\nshard 1 failed; the call returned after {took:.1f} s")
    assert len(seen) == 1, seen  # shard 0 was cancelled, not flown to its end
    assert took < 20.0, took  # 64 vehicles x 60 s: about 40 s on one thread
    assert not [t for t in threading.enumerate() if t.name.startswith("quadmanip-shard")]


@needs_library
def test_a_push_flies_in_the_compiled_step_not_in_the_plants():
    """During a push the vehicle stays in the compiled step (no Plant.step), and its flight
    is the Plant.step one to the last bit (tests above); more forces at once than the step
    takes go to Plant.step."""
    from quadmanip.engine import VehicleBuilder
    from quadmanip.engine.runner import Session

    base = _mixed(1)[0]
    push = base.replace(disturbances=(Disturbance(force_world_N=(1.0, 0.5, 0.0), start_s=0.5,
                                                  duration_s=0.2, frame="end_effector"),))
    many = base.replace(disturbances=tuple(
        Disturbance(force_world_N=(0.1, 0.0, 0.0), start_s=0.5, duration_s=0.2)
        for _ in range(native.PUSH_MAX + 1)))
    for scenario, compiled in ((push, True), (many, False)):
        vehicles = VehicleBuilder(qm.VehicleParams()).build([scenario], [qm.ControllerConfig()])
        session = Session(vehicles)
        seen = []
        while session.step():
            if 0.5 < session.t_s < 0.7:
                seen.append((int(session._run.XN[0]), 0 in session._run.forced))
        expected = (1, False) if compiled else (0, True)  # (forces in X, in Plant.step)
        assert seen and all(x == expected for x in seen), (compiled, seen[:3])
