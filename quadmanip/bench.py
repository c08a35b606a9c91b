"""``quadmanip bench``: speed figures measured side by side in one process, printed and saved.

Figures (keys of the JSON file):

* ``import_s``: wall time of ``import quadmanip`` in a fresh interpreter, minus that of an
  interpreter that imports nothing (median of several runs) [s]; the package's names load
  on first use, so this is the package alone; ``import_simulate_s``: the same for
  ``from quadmanip import simulate`` (numpy, Pinocchio and the loop's modules);
* ``rtf_paper``: the paper scenario end to end (40 s at 1 kHz, RKMK4 on the full coupled
  plant, recorded every step) as a real-time factor (simulated / wall time), a process's
  second run (``rtf_paper_first_run``: its first, which also loads the kernels), on the active
  kernel path (``kernels``: ``fast`` compiled by numba, or ``pure``), and
  ``rtf_paper_other_path`` the same run on the other path (a subprocess), side by side;
  ``native`` whether the compiled step calls Pinocchio's ABA and CRBA without Python
  (:func:`quadmanip.engine.native.status`) and ``rtf_paper_python_calls`` the same run, the
  process's second, with ``pin.aba`` / ``pin.crba`` called from Python instead
  (``QUADMANIP_NATIVE=0``, a subprocess; the same numbers, ``tests/test_native.py``);
* ``step_us``: one closed-loop step [µs] of that run (``total``), beside what Pinocchio alone
  costs in it: ``aba4`` (the plant's four ``pin.aba``) and ``crba2`` (the controller's two
  ``pin.crba``), and ``rest`` (the compiled laws, stages and recording, with the loop);
* ``aba4_us``: four ``pin.aba`` calls on the vehicle at hover [µs], the machine's yardstick (figures
  of two machines compare as multiples of it);
* ``startup_s``: a process with loaded (cached) kernels from its start to the end of its first
  simulated step, minus the start of an interpreter that does nothing [s];
* ``compare_wall_s``: the wall time [s] of the controller comparison of the README (every
  variant on every built-in scenario, 40 s each) in one process, measured on
  ``compare_fraction`` of the scenarios and scaled up (``compare_measured_wall_s`` is what was
  measured); ``compare_wall_2_workers_s`` the same with two worker processes (the default of
  ``quadmanip compare``);
* ``batch_state_steps_per_s`` (1 ABA thread), ``batch_state_steps_per_s_2threads``,
  ``batch_to_single_ratio``, ``aba_floor_state_steps_per_s`` (2 threads) and
  ``aba_floor_state_steps_per_s_1thread`` (by N = 1, 16, 256, 1024): the engine flying N
  vehicles (:func:`quadmanip.simulate_batch`, random hovers, full closed loop, logs every 10
  steps) against the N = 1 run and against four ``pin.abaInParallel`` calls per step;
  ``peak_memory_mb_n1024`` of a fresh process flying 1024 vehicles;
* ``env_steps_per_s_n1024``: the vector environment (:mod:`quadmanip.envs`,
  ``quadmanip/Hover-v0``, zero residual, 10 ms control period: ten physics steps an
  environment step) at N = 1024 with 2 ABA threads (``env_steps_per_s`` at ``env_n``; 64
  with ``--quick``; ``env_steps_per_s_1thread`` with one), and ``engine_env_steps_per_s``
  (``_1thread``) the engine alone on the same episodes at the same period
  (``env_overhead_ratio``: the environment's cost over the engine's); None without the
  optional extra ``learning``;
* ``rtf_mujoco_loop``: the engine stepping MuJoCo as a plant of yours (RK4, same step, same
  compiled controllers, its step called from Python) over a stretch of the paper's scenario,
  ``rtf_pinocchio_loop_same_stretch`` the same with Pinocchio's plant as that plant (the
  same path), and ``mujoco_to_pinocchio_wall_ratio``.

* ``machine``: where the figures were measured: ``cpu_count`` (logical CPUs),
  ``cpus_usable`` (those this process may run on), ``load_average_before`` and
  ``load_average_after`` (1, 5 and 15 min, from ``os.getloadavg``, at the start and the end of
  the measurements), ``kernels`` (the active kernel path) and ``numba``, ``python``,
  ``platform``.

The machine may be shared: compare figures measured in the same run, not across runs.
``--quick`` shortens every measurement (for a smoke test).

Its length: each measured figure has its measuring function here, beside the table that
prints them, so that what a figure means is stated where it is measured.
"""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

from ._lifeline import child_lifeline, lifeline_code

__all__ = [
    "run_benchmark", "format_table", "markdown_table", "read_json", "write_json",
    "check_json_path", "machine", "machine_line",
]


def check_json_path(path: str | os.PathLike) -> Path:
    """``path`` if the figures can be written there (a file name in an existing, writable
    folder; not a folder itself), else an :class:`~quadmanip.errors.OutputError` naming it:
    checked before the benchmark runs."""
    from ._files import check_plain_name
    from .errors import OutputError

    path = Path(path)
    if str(path).strip() in ("", "."):
        raise OutputError(f"--out {str(path)!r}: expected a JSON file path, e.g. bench.json")
    if path.is_dir():
        raise OutputError(f"--out {str(path)!r} is a folder; expected a JSON file path")
    check_plain_name(path.name, "--out file name")
    parent = path.parent
    if not parent.is_dir():
        raise OutputError(
            f"--out {str(path)!r}: the folder {str(parent)!r} does not exist; create it first"
        )
    if not os.access(parent, os.W_OK | os.X_OK):
        raise OutputError(f"--out {str(path)!r}: the folder {str(parent)!r} is not writable")
    import tempfile

    try:
        fd, probe = tempfile.mkstemp(dir=parent, prefix=".quadmanip-probe-")
    except OSError as exc:
        raise OutputError(f"--out {str(path)!r}: cannot write in {str(parent)!r}: {exc}") from None
    os.close(fd)
    os.unlink(probe)  # the probe this call made, and only it
    return path


def _import_seconds(repeats: int, code: str = "import quadmanip") -> float:
    def once(code: str) -> float:
        t0 = time.perf_counter()
        subprocess.run(
            [sys.executable, "-c", code], check=True, env=os.environ.copy(),
            preexec_fn=child_lifeline,
        )  # fmt: skip
        return time.perf_counter() - t0

    bare = statistics.median(once("pass") for _ in range(repeats))
    full = statistics.median(once(code) for _ in range(repeats))
    return max(0.0, full - bare)


def _subprocess_rtf(duration_s: float, env: dict, warm: bool) -> tuple[float | None, str]:
    """Real-time factor of the paper run of ``duration_s`` [s] in a subprocess with the
    environment variables ``env`` added: its first run, or its second (``warm``); (None, the
    last line of its stderr) when it fails."""
    code = lifeline_code(os.getpid()) + (
        "import time, quadmanip as qm\n"
        "from quadmanip.bench import _short_paper\n"
        f"sc = _short_paper({duration_s!r})\n"
        + ("qm.simulate(sc)\n" if warm else "")
        + "t = time.perf_counter(); qm.simulate(sc); print(time.perf_counter() - t)\n"
    )
    done = subprocess.run([sys.executable, "-c", code], env=dict(os.environ, **env),
                          capture_output=True, text=True, preexec_fn=child_lifeline)
    if done.returncode != 0:
        return None, str(done.stderr.strip().splitlines()[-1:])
    return duration_s / float(done.stdout.strip().splitlines()[-1]), ""


def _python_calls_rtf(duration_s: float) -> float | None:
    """Real-time factor of the paper run, a process's second, with Pinocchio called from
    Python (a subprocess with ``QUADMANIP_NATIVE=0``); None when it fails."""
    return _subprocess_rtf(duration_s, {"QUADMANIP_NATIVE": "0"}, warm=True)[0]


def _other_path_rtf(duration_s: float, path: str) -> tuple[float | None, str]:
    """Real-time factor of the same paper run on the other kernel path (a subprocess with
    ``QUADMANIP_KERNELS=path``); ``None`` when that path cannot run (numba missing)."""
    rtf, error = _subprocess_rtf(duration_s, {"QUADMANIP_KERNELS": path}, warm=False)
    return (rtf, path) if rtf is not None else (None, f"{path} (not available: {error})")


def _short_paper(duration_s: float):
    from .scenario import load_scenario

    paper = load_scenario("paper")
    if duration_s >= paper.duration_s:
        return paper
    return paper.replace(
        duration_s=duration_s,
        arm_targets=tuple(a for a in paper.arm_targets if a.time_s < duration_s),
        disturbances=tuple(d for d in paper.disturbances if d.start_s < duration_s),
        estimate_load=paper.switch_time_s < duration_s,
    )


def _aba4_us(repeats: int = 20000) -> float:
    """Four ``pin.aba`` calls on the vehicle at hover [µs] (median of 5 batches)."""
    import numpy as np
    import pinocchio as pin

    from .model import QuadManipModel

    model = QuadManipModel.from_params()
    q = model.configuration((0.0, 0.0, 1.0))
    v, tau = np.zeros(model.layout.nv), np.zeros(model.layout.nv)
    m, d = model.model, model.model.createData()
    times = []
    for _ in range(5):
        t0 = time.perf_counter()
        for _ in range(repeats // 5):
            pin.aba(m, d, q, v, tau)
            pin.aba(m, d, q, v, tau)
            pin.aba(m, d, q, v, tau)
            pin.aba(m, d, q, v, tau)
        times.append((time.perf_counter() - t0) / (repeats // 5) * 1e6)
    return statistics.median(times)


def _crba2_us(repeats: int = 20000) -> float:
    """Two ``pin.crba`` calls (the controller's inertia at loads 0 and 1 kg) [µs]."""
    import pinocchio as pin

    from .model import QuadManipModel

    model = QuadManipModel.from_params()
    q = model.configuration((0.0, 0.0, 1.0), arm_angles_rad=(0.3, 0.8, 0.6))
    m, d = model.model, model.model.createData()
    times = []
    for _ in range(5):
        t0 = time.perf_counter()
        for _ in range(repeats // 5):
            pin.crba(m, d, q)
            pin.crba(m, d, q)
        times.append((time.perf_counter() - t0) / (repeats // 5) * 1e6)
    return statistics.median(times)


def _startup_seconds(repeats: int) -> float:
    """A cached process from start to the end of its first step, minus a bare interpreter."""
    def once(code: str) -> float:
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-c", code], check=True, env=os.environ.copy())
        return time.perf_counter() - t0

    code = (
        "import quadmanip as qm\n"
        "qm.simulate(qm.load_scenario('paper').replace(duration_s=0.001, estimate_load=False,"
        " arm_targets=(), disturbances=()))\n"
    )
    once(code)  # the kernels are in the cache after this
    bare = statistics.median(once("pass") for _ in range(repeats))
    full = statistics.median(once(code) for _ in range(repeats))
    return max(0.0, full - bare)


def _compare_wall(quick: bool) -> dict[str, Any]:
    """Wall time of the README's comparison (every variant on every built-in scenario),
    measured on a fraction of the scenarios and scaled up: in one process (``workers=1``) and
    with the command's default of two worker processes."""
    from .compare import compare
    from .scenario import builtin_scenarios

    names = builtin_scenarios()
    measured = names[:1] if quick else names[:2]
    scenarios = [_short_paper(2.0)] if quick else measured
    fraction = len(measured) / len(names)
    scale = 20.0 if quick else 1.0  # quick: 2 s flights for the 40 s ones
    figures: dict[str, Any] = {"compare_fraction": fraction,
                               "compare_scenarios_measured": list(measured)}
    for workers, key in ((1, "compare_wall_s"), (2, "compare_wall_2_workers_s")):
        t0 = time.perf_counter()
        compare(scenarios, workers=workers)
        wall = time.perf_counter() - t0
        if workers == 1:
            figures["compare_measured_wall_s"] = wall
        figures[key] = wall * scale / fraction
    return figures


def _step_parts_us(total_us: float) -> dict[str, float]:
    """A step of the paper run [µs], beside Pinocchio's share of it (see the module doc)."""
    aba4, crba2 = _aba4_us(), _crba2_us()
    return {"total": total_us, "aba4": aba4, "crba2": crba2, "rest": total_us - aba4 - crba2}


def _batch_scenarios(n: int, steps: int, seed: int = 0) -> list:
    """``n`` hovers of ``steps`` ms with random attitudes (within ~40° of level) and rates:
    the full closed loop with the load known, logs every 10 steps."""
    import numpy as np

    from .scenario import InitialState, load_scenario

    rng = np.random.default_rng(seed)
    base = load_scenario("paper").replace(
        duration_s=steps * 1e-3,
        record_every=10,
        arm_targets=(),
        disturbances=(),
        estimate_load=False,
        load_mass_estimate_initial_kg=0.11,
        max_tilt_deg=180.0,
    )
    out = []
    for _ in range(n):
        q = rng.normal(size=4)
        q[0] = abs(q[0]) + 2.0
        q /= np.linalg.norm(q)
        initial = InitialState(
            position_world_m=(0.0, 0.0, 1.0),
            quat_wxyz=tuple(float(x) for x in q),
            angular_velocity_body_rad_s=tuple(float(x) for x in 0.3 * rng.normal(size=3)),
        )
        out.append(base.replace(initial=initial))
    return out


def _aba_floor(n: int, steps: int, threads: int) -> float:
    """State-steps per second of four ``pin.abaInParallel`` calls per step on ``n`` states."""
    import numpy as np
    import pinocchio as pin

    from .model import QuadManipModel

    model = QuadManipModel.from_params()
    pool = pin.ModelPool(model.model, threads)
    q = np.tile(model.configuration((0.0, 0.0, 1.0)), (n, 1)).T.copy()
    v = np.zeros((model.layout.nv, n))
    tau = np.zeros((model.layout.nv, n))
    start = time.perf_counter()
    for _ in range(steps * 4):
        pin.abaInParallel(threads, pool, q, v, tau)
    return n * steps / (time.perf_counter() - start)


def _batch_peak_memory_mb(n: int, steps: int) -> float:
    """Peak resident memory [MB] of a fresh process flying ``n`` vehicles as one batch."""
    code = lifeline_code(os.getpid()) + (
        "import resource\n"
        "from quadmanip.bench import _batch_scenarios\n"
        "from quadmanip.batch import simulate_batch\n"
        f"simulate_batch(_batch_scenarios({n}, {steps}))\n"
        "print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          check=True, preexec_fn=child_lifeline)  # fmt: skip
    return float(done.stdout.strip().splitlines()[-1]) / 1024.0  # Linux: kB


def _batch_figures(quick: bool) -> dict[str, Any]:
    """State-steps per second of the engine for several N (1 and 2 ABA threads), the ratio to
    the N = 1 run, the four-ABA floor at the same N (1 and 2 threads), and the peak memory at
    N = 1024."""
    from .simulation import simulate, simulate_batch

    sizes = (1, 16, 256) if quick else (1, 16, 256, 1024)
    steps = 50 if quick else 300
    simulate(_batch_scenarios(1, 10)[0])  # kernels loaded before the timing
    t0 = time.perf_counter()
    simulate(_batch_scenarios(1, steps)[0])
    single = steps / (time.perf_counter() - t0)
    rates, rates2, ratios, floors, floors1 = {}, {}, {}, {}, {}
    for n in sizes:
        scenarios = _batch_scenarios(n, steps)
        t0 = time.perf_counter()
        simulate_batch(scenarios)
        rates[str(n)] = n * steps / (time.perf_counter() - t0)
        t0 = time.perf_counter()
        simulate_batch(scenarios, n_threads=2)
        rates2[str(n)] = n * steps / (time.perf_counter() - t0)
        ratios[str(n)] = rates[str(n)] / single
        floors[str(n)] = _aba_floor(n, steps, 2)
        floors1[str(n)] = _aba_floor(n, steps, 1)
    out: dict[str, Any] = {
        "single_state_steps_per_s": single,
        "batch_state_steps_per_s": rates,
        "batch_state_steps_per_s_2threads": rates2,
        "batch_to_single_ratio": ratios,
        "aba_floor_state_steps_per_s": floors,
        "aba_floor_state_steps_per_s_1thread": floors1,
    }
    out["peak_memory_mb_n1024"] = None if quick else _batch_peak_memory_mb(1024, steps)
    return out


def _env_figures(quick: bool) -> dict[str, Any]:
    """Vector-environment steps per second (``quadmanip/Hover-v0``, zero residual, 10 ms
    control period) at N = 1024 (64 when quick) with 2 and 1 ABA threads, and the engine
    alone on the same episodes (a session of the same vehicles, stepped ten physics steps per
    environment step)."""
    try:
        from .envs import QuadManipVectorEnv
    except ImportError as exc:  # Gymnasium is the optional extra `learning`
        return {"env_steps_per_s_n1024": None, "env_note": f"not measured: {exc}"}
    import numpy as np

    from .engine import Session

    n, periods = (64, 5) if quick else (1024, 20)
    out: dict[str, Any] = {"env_n": n}
    for threads, suffix in ((2, ""), (1, "_1thread")):
        envs = QuadManipVectorEnv(n, "Hover", n_threads=threads)
        envs.reset(seed=0)
        actions = np.zeros((n, 7))
        envs.step(actions)  # kernels loaded before the timing
        t0 = time.perf_counter()
        for _ in range(periods):
            envs.step(actions)
        env_rate = n * periods / (time.perf_counter() - t0)
        fleet = envs.fleet
        session = Session(fleet.build(fleet.scenarios), n_threads=threads)
        for _ in range(fleet.steps_per_period):
            session.step()
        t0 = time.perf_counter()
        for _ in range(periods * fleet.steps_per_period):
            session.step()
        engine_rate = n * periods / (time.perf_counter() - t0)
        session.close()
        envs.close()
        out[f"env_steps_per_s{suffix}"] = env_rate
        out[f"engine_env_steps_per_s{suffix}"] = engine_rate
        out[f"env_overhead_ratio{suffix}"] = engine_rate / env_rate
    out["env_steps_per_s_n1024"] = None if quick else out["env_steps_per_s"]
    return out


def _load_average() -> list[float] | None:
    try:
        return [round(x, 2) for x in os.getloadavg()]
    except OSError:  # not available on this platform
        return None


def machine() -> dict[str, Any]:
    """The machine the figures are measured on (``machine`` in the module docstring), with
    the load average now as ``load_average_before``."""
    import platform

    from . import kernels

    try:
        usable = len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        usable = os.cpu_count()
    return {
        "cpu_count": os.cpu_count(),
        "cpus_usable": usable,
        "load_average_before": _load_average(),
        "kernels": kernels.ACTIVE,
        "numba": kernels.numba_version(),
        "python": platform.python_version(),
        "platform": platform.platform(),
    }


STAGES = (
    "import time",
    "paper scenario",
    "closed-loop step parts and start-up",
    "the other kernel path",
    "batched closed loop",
    "vector environment",
    "a comparison's wall time",
    "MuJoCo closed loop",
)
"""What :func:`run_benchmark` measures, in order (each announced on ``progress``)."""


def run_benchmark(quick: bool = False, progress=None) -> dict[str, Any]:
    """Measure every figure (see the module docstring); returns them as a dict. With
    ``progress`` (a text stream, e.g. ``sys.stderr``), each stage of :data:`STAGES` is
    announced there as it starts (``bench 2/8: paper scenario ...``)."""
    figures: dict[str, Any] = {"quick": quick, "machine": machine()}
    try:
        _measure(figures, quick, _Announcer(progress))
    finally:
        figures["machine"]["load_average_after"] = _load_average()
    return figures


class _Announcer:
    def __init__(self, stream) -> None:
        self.stream = stream
        self.start = time.perf_counter()

    def __call__(self, stage: str) -> None:
        if self.stream is None:
            return
        number = STAGES.index(stage) + 1
        elapsed = time.perf_counter() - self.start
        print(
            f"bench {number}/{len(STAGES)}: {stage} ... ({elapsed:.0f} s so far)",
            file=self.stream,
            flush=True,
        )


def _measure(figures: dict[str, Any], quick: bool, announce: _Announcer) -> None:
    from .simulation import simulate

    announce("import time")
    figures["import_s"] = _import_seconds(3 if quick else 7)
    figures["import_simulate_s"] = _import_seconds(3 if quick else 7,
                                                   "from quadmanip import simulate")
    paper = _short_paper(4.0 if quick else 40.0)
    announce("paper scenario")
    t0 = time.perf_counter()
    simulate(paper)  # the process's first run: it also loads the kernels it meets
    figures["rtf_paper_first_run"] = paper.duration_s / (time.perf_counter() - t0)
    t0 = time.perf_counter()
    result = simulate(paper)
    wall = time.perf_counter() - t0
    figures["paper_sim_time_s"] = paper.duration_s
    figures["paper_wall_time_s"] = wall
    figures["rtf_paper"] = paper.duration_s / wall
    figures["paper_finite"] = bool(result.all_finite())
    announce("closed-loop step parts and start-up")
    figures["step_us"] = _step_parts_us(1e6 * wall / paper.n_steps)
    figures["aba4_us"] = figures["step_us"]["aba4"]
    figures["startup_s"] = _startup_seconds(3 if quick else 5)
    from . import kernels

    figures["kernels"] = kernels.ACTIVE
    from .engine import native

    figures["native"] = native.status()
    if native.enabled():  # the same run, side by side: pin.aba / pin.crba from Python
        figures["rtf_paper_python_calls"] = _python_calls_rtf(paper.duration_s)
    announce("the other kernel path")
    figures["rtf_paper_other_path"], figures["other_path"] = _other_path_rtf(
        paper.duration_s, "pure" if kernels.ACTIVE == "fast" else "fast"
    )
    announce("batched closed loop")
    figures.update(_batch_figures(quick))
    announce("vector environment")
    figures.update(_env_figures(quick))
    announce("a comparison's wall time")
    figures.update(_compare_wall(quick))
    announce("MuJoCo closed loop")
    try:
        from .mujoco_plant import MujocoPlant, import_mujoco

        import_mujoco()
    except Exception as exc:  # MuJoCo is optional: say so in the figures
        figures["rtf_mujoco_loop"] = None
        figures["mujoco_note"] = f"not measured: {exc}"
        return
    from .plant import Plant

    stretch = _short_paper(2.0 if quick else 12.0)
    t0 = time.perf_counter()  # both plants in the same world: no ground, no air
    simulate(stretch, plant_factory=lambda model, integrator: Plant(model, integrator=integrator))
    pin_wall = time.perf_counter() - t0
    t0 = time.perf_counter()
    simulate(stretch, plant_factory=lambda model, integrator: MujocoPlant(model))
    mj_wall = time.perf_counter() - t0
    figures["rtf_pinocchio_loop_same_stretch"] = stretch.duration_s / pin_wall
    figures["rtf_mujoco_loop"] = stretch.duration_s / mj_wall
    figures["mujoco_to_pinocchio_wall_ratio"] = mj_wall / pin_wall


def format_table(figures: dict[str, Any]) -> str:
    """The figures as an aligned text table."""
    rows = [
        ("import quadmanip [s]", figures.get("import_s")),
        ("from quadmanip import simulate [s]", figures.get("import_simulate_s")),
        ("cached start to the first step [s]", figures.get("startup_s")),
        ("four pin.aba on the vehicle (yardstick) [µs]", figures.get("aba4_us")),
        (f"paper scenario, real-time factor ({figures.get('kernels')})", figures.get("rtf_paper")),
        ("paper scenario, real-time factor, a process's first run",
         figures.get("rtf_paper_first_run")),
        (
            f"paper scenario, real-time factor ({figures.get('other_path')})",
            figures.get("rtf_paper_other_path"),
        ),
        ("paper scenario, real-time factor, Pinocchio called from Python",
         figures.get("rtf_paper_python_calls")),
    ]
    for name, value in figures.get("step_us", {}).items():
        rows.append((f"closed-loop step: {name} [µs]", value))
    rows.append(("MuJoCo closed loop, real-time factor", figures.get("rtf_mujoco_loop")))
    rows.append(
        ("Pinocchio closed loop, same stretch", figures.get("rtf_pinocchio_loop_same_stretch"))
    )
    rows.append(("MuJoCo / Pinocchio wall time", figures.get("mujoco_to_pinocchio_wall_ratio")))
    for n, rate in figures.get("batch_state_steps_per_s", {}).items():
        rows.append((f"batch N = {n}: state-steps/s (1 thread)", rate))
        rows.append(
            (f"batch N = {n}: state-steps/s (2 threads)",
             figures["batch_state_steps_per_s_2threads"][n])
        )
        rows.append((f"batch N = {n}: x N single runs", figures["batch_to_single_ratio"][n]))
        rows.append(
            (
                f"batch N = {n}: four-ABA floor, 2 threads [state-steps/s]",
                figures["aba_floor_state_steps_per_s"][n],
            )
        )
        rows.append(
            (
                f"batch N = {n}: four-ABA floor, 1 thread [state-steps/s]",
                figures["aba_floor_state_steps_per_s_1thread"][n],
            )
        )
    rows.append(("batch N = 1024: peak memory [MB]", figures.get("peak_memory_mb_n1024")))
    n_env = figures.get("env_n")
    for key, what in (("env_steps_per_s", "2 ABA threads"), ("env_steps_per_s_1thread",
                                                            "1 ABA thread")):
        rows.append((f"vector env N = {n_env}, {what} [env steps/s]", figures.get(key)))
        rows.append((f"engine alone, same episodes, {what} [env steps/s]",
                     figures.get("engine_" + key)))
    rows.append(("README comparison, all variants x scenarios [s]", figures.get("compare_wall_s")))
    rows.append(("  the same, 2 worker processes [s]", figures.get("compare_wall_2_workers_s")))
    width = max(len(r[0]) for r in rows)
    lines = [machine_line(figures.get("machine", {}))]
    for name, value in rows:
        text = "n/a" if value is None else f"{value:.4g}"
        lines.append(f"{name:<{width}}  {text}")
    return "\n".join(lines)


def _sig(value: float | None, digits: int = 3) -> str:
    """``value`` to ``digits`` significant figures, thousands grouped (``n/a`` when absent)."""
    if value is None:
        return "n/a"
    if abs(value) >= 10 ** digits:
        return f"{value:,.0f}"
    return f"{float(f'{value:.{digits}g}'):,g}"


def markdown_table(figures: dict[str, Any]) -> str:
    """The README's speed table of ``figures`` (a :func:`run_benchmark` result or its JSON):
    where it was measured, then one row per figure, in Markdown."""
    f, m = figures, figures.get("machine", {})
    kernels, other = f.get("kernels"), f.get("other_path")
    step = f.get("step_us", {})
    aba4 = f.get("aba4_us")

    def yardsticks(us):
        return "" if us is None or not aba4 else f" ({us / aba4:.2g} yardsticks)"

    def by_n(key):
        values = f.get(key, {})
        return " / ".join(_sig(values[n]) for n in values), " / ".join(str(n) for n in values)

    rows = [
        ("four `pin.aba` on the vehicle, the machine's yardstick (`aba4_us`)",
         f"{_sig(aba4)} µs"),
        ("`import quadmanip` (`import_s`); `from quadmanip import simulate`",
         f"{_sig(f.get('import_s'))} s; {_sig(f.get('import_simulate_s'))} s"),
        ("a cached process from its start to the end of its first step (`startup_s`)",
         f"{_sig(f.get('startup_s'))} s"),
        (f"the paper scenario end to end (40 s, 1 kHz, RKMK4, recorded every step), {kernels} "
         "kernels, a process's second run (`rtf_paper`)",
         f"{_sig(f.get('rtf_paper'))}× real time, {_sig(step.get('total'))} µs a step"
         f"{yardsticks(step.get('total'))}"),
        ("the same, the process's first run, which loads the kernels (`rtf_paper_first_run`)",
         f"{_sig(f.get('rtf_paper_first_run'))}× real time"),
        (f"the same, {other} kernels (`rtf_paper_other_path`)",
         f"{_sig(f.get('rtf_paper_other_path'))}× real time"),
        ("Pinocchio's ABA and CRBA called from the compiled step (`native`)",
         str(f.get("native"))),
        ("the same, `pin.aba` / `pin.crba` called from Python (`QUADMANIP_NATIVE=0`, "
         "`rtf_paper_python_calls`)", f"{_sig(f.get('rtf_paper_python_calls'))}× real time"),
        ("`pin.aba` four times and `pin.crba` twice called from Python, and the step's rest "
         "beside them (`step_us`)",
         f"{_sig(step.get('aba4'))} / {_sig(step.get('crba2'))} / {_sig(step.get('rest'))} µs"),
        ("the plant step called from Python (a plant of yours): Pinocchio's, and MuJoCo's, "
         "same stretch",
         f"{_sig(f.get('rtf_pinocchio_loop_same_stretch'))}× and "
         f"{_sig(f.get('rtf_mujoco_loop'))}× real time"),
    ]
    for key, label in (
        ("batch_state_steps_per_s", "N vehicles on the engine, 1 ABA thread"),
        ("batch_state_steps_per_s_2threads", "the same, 2 threads (of ABA; with the native "
                                             "library, from N = 128 two shards)"),
        ("aba_floor_state_steps_per_s_1thread", "four `pin.abaInParallel` a step alone (the "
                                                "floor), 1 thread"),
        ("aba_floor_state_steps_per_s", "the floor, 2 threads"),
    ):
        values, ns = by_n(key)
        if values:
            rows.append((f"{label}, N = {ns}", f"{values} state-steps/s"))
    rows.append(("peak memory, N = 1024 (logs every 10 steps) (`peak_memory_mb_n1024`)",
                 f"{_sig(f.get('peak_memory_mb_n1024'))} MB"))
    if f.get("env_steps_per_s") is not None:
        rows.append((f"the vector environment (`quadmanip/Hover-v0`, 10 ms control period), "
                     f"N = {f.get('env_n')}, 2 / 1 ABA threads (`env_steps_per_s_n1024`); the "
                     f"engine alone on the same episodes",
                     f"{_sig(f.get('env_steps_per_s'))} / "
                     f"{_sig(f.get('env_steps_per_s_1thread'))} and "
                     f"{_sig(f.get('engine_env_steps_per_s'))} / "
                     f"{_sig(f.get('engine_env_steps_per_s_1thread'))} environment steps/s"))
    fraction = f.get("compare_fraction")
    scaled = "" if fraction in (None, 1, 1.0) else f" ({_sig(100 * fraction, 2)} % flown, scaled)"
    rows.append(("the README's comparison, every variant × every built-in scenario, 1 / 2 "
                 "worker processes (`compare_wall_s`, `compare_wall_2_workers_s`)",
                 f"{_sig(f.get('compare_wall_s'))} / "
                 f"{_sig(f.get('compare_wall_2_workers_s'))} s{scaled}"))
    lines = [machine_line(m) + ":", "", "| what | measured |", "|---|---|"]
    lines += [f"| {what} | {value} |" for what, value in rows]
    return "\n".join(lines)


def machine_line(info: dict[str, Any]) -> str:
    """One line: where the figures were measured (cores, load before and after, kernels)."""

    def load(key: str) -> str:
        value = info.get(key)
        return "n/a" if value is None else " / ".join(f"{x:g}" for x in value)

    return (
        f"measured on {info.get('cpu_count')} logical CPUs ({info.get('cpus_usable')} usable), "
        f"load average (1 / 5 / 15 min) {load('load_average_before')} before, "
        f"{load('load_average_after')} after; kernels {info.get('kernels')}"
    )


def read_json(path: str | os.PathLike) -> dict[str, Any]:
    """The figures saved by :func:`write_json` at ``path``; :class:`OutputError` (naming the
    file) if it cannot be read or holds no benchmark figures."""
    from .errors import OutputError

    path = Path(path)
    try:
        figures = json.loads(path.read_text())
    except FileNotFoundError:
        raise OutputError(f"--from {str(path)!r}: no such file") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise OutputError(f"--from {str(path)!r}: not a JSON file of figures ({exc})") from None
    if not isinstance(figures, dict) or "machine" not in figures or "rtf_paper" not in figures:
        raise OutputError(
            f"--from {str(path)!r}: not figures of `quadmanip bench --out` (no 'machine' and "
            "'rtf_paper' keys)"
        )
    return figures


def write_json(figures: dict[str, Any], path: str | os.PathLike) -> Path:
    """Write the figures to ``path`` (JSON) atomically."""
    from ._files import atomic_write

    path = Path(path)
    with atomic_write(path, "w") as handle:
        handle.write(json.dumps(figures, indent=2) + "\n")
    return path
