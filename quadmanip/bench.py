"""``quadmanip bench``: speed figures measured side by side in one process, printed and saved.

Figures (keys of the JSON file):

* ``import_s``: wall time of ``import quadmanip`` in a fresh interpreter, minus that of an
  interpreter that imports nothing (median of several runs) [s];
* ``rtf_paper``: the paper scenario end to end (40 s at 1 kHz, RKMK4 on the full coupled
  plant, recorded every step) as a real-time factor (simulated / wall time), on the active
  kernel path (``kernels``: ``fast`` compiled by numba, or ``pure``), and
  ``rtf_paper_other_path`` the same run on the other path (a subprocess), side by side;
* ``step_us``: one closed-loop step [µs] along the paper trajectory, split into
  ``controller`` (sensors, controller, estimator), ``allocation`` (mixer, motors), ``plant``
  (one RKMK4 step) and ``recording`` (writing the recorder row), plus their ``total``;
* ``batch_state_steps_per_s``, ``batch_to_single_ratio``, ``aba_floor_state_steps_per_s``
  (by N = 1, 16, 256, 1024): the batched closed loop (:func:`quadmanip.batch.simulate_batch`,
  random hovers, full closed loop, logs every 10 steps) against N single runs and against
  four ``pin.abaInParallel`` calls per step on 2 threads; ``peak_memory_mb_n1024`` of a fresh
  process flying 1024 vehicles;
* ``rtf_mujoco_loop``: the same closed loop stepping MuJoCo (RK4, same step, same
  controllers) over the same stretch, and ``mujoco_to_pinocchio_wall_ratio``.

The machine may be shared: compare figures measured in the same run, not across runs.
``--quick`` shortens every measurement (for a smoke test).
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

__all__ = ["run_benchmark", "format_table", "write_json", "check_json_path"]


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


def _import_seconds(repeats: int) -> float:
    def once(code: str) -> float:
        t0 = time.perf_counter()
        subprocess.run(
            [sys.executable, "-c", code], check=True, env=os.environ.copy(),
            preexec_fn=child_lifeline,
        )  # fmt: skip
        return time.perf_counter() - t0

    bare = statistics.median(once("pass") for _ in range(repeats))
    full = statistics.median(once("import quadmanip") for _ in range(repeats))
    return max(0.0, full - bare)


def _other_path_rtf(duration_s: float, path: str) -> tuple[float | None, str]:
    """Real-time factor of the same paper run on the other kernel path (a subprocess with
    ``QUADMANIP_KERNELS=path``); ``None`` when that path cannot run (numba missing)."""
    code = lifeline_code(os.getpid()) + (
        "import time, quadmanip as qm\n"
        "from quadmanip.bench import _short_paper\n"
        f"sc = _short_paper({duration_s!r})\n"
        "t = time.perf_counter(); qm.simulate(sc); print(time.perf_counter() - t)\n"
    )
    env = dict(os.environ, QUADMANIP_KERNELS=path)
    done = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                          preexec_fn=child_lifeline)  # fmt: skip
    if done.returncode != 0:
        return None, f"{path} (not available: {done.stderr.strip().splitlines()[-1:]})"
    return duration_s / float(done.stdout.strip().splitlines()[-1]), path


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


def _step_parts_us(scenario, n_steps: int) -> dict[str, float]:
    """Per-part cost [µs] of closed-loop steps along the scenario's trajectory."""
    import numpy as np

    from .recorder import Recorder
    from .results import SeriesLayout, SimulationResult
    from .simulation import build_closed_loop, initial_configuration, reference_schedule

    loop = build_closed_loop(scenario)
    model = loop.plant.model
    q, v = initial_configuration(model, scenario)
    state = loop.initial_state(q, v, scenario.load_mass_estimate_initial_kg)
    _, refs = reference_schedule(scenario, scenario.n_steps)
    reference = refs[0]
    result = SimulationResult.allocate(
        scenario, SeriesLayout.from_state_layout(model.layout), n_samples=n_steps
    )
    recorder = Recorder(result, loop.log_signals)
    dt = scenario.dt_s
    clock = time.perf_counter
    parts = dict.fromkeys(("controller", "allocation", "plant", "recording"), 0.0)
    for k in range(n_steps):
        t0 = clock()
        meas = loop.sensors.measure(q, v)
        command, mid = loop.commands(state, meas, reference, dt)
        t1 = clock()
        act, state = loop.actuate(mid, command, dt, None)
        t2 = clock()
        q_next, v_next = loop.world_step(q, v, command, act, dt)
        t3 = clock()
        recorder.write(k * dt, q, v, command, act, state.load_mass_estimate_kg, 0.11)
        t4 = clock()
        parts["controller"] += t1 - t0
        parts["allocation"] += t2 - t1
        parts["plant"] += t3 - t2
        parts["recording"] += t4 - t3
        q, v = q_next, v_next
    out = {name: 1e6 * total / n_steps for name, total in parts.items()}
    out["total"] = sum(out.values())
    if not np.all(np.isfinite(q)):
        raise RuntimeError("the benchmark trajectory diverged")
    return out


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
        "from quadmanip.batch.loop import simulate_batch\n"
        f"simulate_batch(_batch_scenarios({n}, {steps}))\n"
        "print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          check=True, preexec_fn=child_lifeline)  # fmt: skip
    return float(done.stdout.strip().splitlines()[-1]) / 1024.0  # Linux: kB


def _batch_figures(quick: bool) -> dict[str, Any]:
    """State-steps per second of the batched closed loop for several N, the ratio to N single
    runs, the four-ABA floor at the same N (2 threads), and the peak memory at N = 1024."""
    from .batch.loop import simulate_batch
    from .simulation import simulate

    sizes = (1, 16, 256) if quick else (1, 16, 256, 1024)
    steps = 50 if quick else 300
    simulate(_batch_scenarios(1, 10)[0])  # kernels loaded before the timing
    t0 = time.perf_counter()
    simulate(_batch_scenarios(1, steps)[0])
    single = steps / (time.perf_counter() - t0)
    rates, ratios, floors = {}, {}, {}
    for n in sizes:
        scenarios = _batch_scenarios(n, steps)
        t0 = time.perf_counter()
        simulate_batch(scenarios)
        rates[str(n)] = n * steps / (time.perf_counter() - t0)
        ratios[str(n)] = rates[str(n)] / single
        floors[str(n)] = _aba_floor(n, steps, 2)
    out: dict[str, Any] = {
        "single_state_steps_per_s": single,
        "batch_state_steps_per_s": rates,
        "batch_to_single_ratio": ratios,
        "aba_floor_state_steps_per_s": floors,
    }
    out["peak_memory_mb_n1024"] = None if quick else _batch_peak_memory_mb(1024, steps)
    return out


def run_benchmark(quick: bool = False) -> dict[str, Any]:
    """Measure every figure (see the module docstring); returns them as a dict."""
    from .simulation import simulate

    figures: dict[str, Any] = {"quick": quick}
    figures["import_s"] = _import_seconds(3 if quick else 7)
    paper = _short_paper(4.0 if quick else 40.0)
    t0 = time.perf_counter()
    result = simulate(paper)
    wall = time.perf_counter() - t0
    figures["paper_sim_time_s"] = paper.duration_s
    figures["paper_wall_time_s"] = wall
    figures["rtf_paper"] = paper.duration_s / wall
    figures["paper_finite"] = bool(result.all_finite())
    figures["step_us"] = _step_parts_us(paper, 500 if quick else 5000)
    from . import kernels

    figures["kernels"] = kernels.ACTIVE
    figures["rtf_paper_other_path"], figures["other_path"] = _other_path_rtf(
        paper.duration_s, "pure" if kernels.ACTIVE == "fast" else "fast"
    )
    figures.update(_batch_figures(quick))
    try:
        from .mujoco_plant import MujocoPlant, import_mujoco

        import_mujoco()
    except Exception as exc:  # MuJoCo is optional: say so in the figures
        figures["rtf_mujoco_loop"] = None
        figures["mujoco_note"] = f"not measured: {exc}"
        return figures
    stretch = _short_paper(2.0 if quick else 12.0)
    t0 = time.perf_counter()
    simulate(stretch)
    pin_wall = time.perf_counter() - t0
    t0 = time.perf_counter()
    simulate(stretch, plant_factory=lambda model, integrator: MujocoPlant(model))
    mj_wall = time.perf_counter() - t0
    figures["rtf_pinocchio_loop_same_stretch"] = stretch.duration_s / pin_wall
    figures["rtf_mujoco_loop"] = stretch.duration_s / mj_wall
    figures["mujoco_to_pinocchio_wall_ratio"] = mj_wall / pin_wall
    return figures


def format_table(figures: dict[str, Any]) -> str:
    """The figures as an aligned text table."""
    rows = [
        ("import quadmanip [s]", figures.get("import_s")),
        (f"paper scenario, real-time factor ({figures.get('kernels')})", figures.get("rtf_paper")),
        (
            f"paper scenario, real-time factor ({figures.get('other_path')})",
            figures.get("rtf_paper_other_path"),
        ),
    ]
    for name, value in figures.get("step_us", {}).items():
        rows.append((f"closed-loop step: {name} [µs]", value))
    rows.append(("MuJoCo closed loop, real-time factor", figures.get("rtf_mujoco_loop")))
    rows.append(
        ("Pinocchio closed loop, same stretch", figures.get("rtf_pinocchio_loop_same_stretch"))
    )
    rows.append(("MuJoCo / Pinocchio wall time", figures.get("mujoco_to_pinocchio_wall_ratio")))
    for n, rate in figures.get("batch_state_steps_per_s", {}).items():
        rows.append((f"batch N = {n}: state-steps/s", rate))
        rows.append((f"batch N = {n}: x N single runs", figures["batch_to_single_ratio"][n]))
        rows.append(
            (
                f"batch N = {n}: four-ABA floor [state-steps/s]",
                figures["aba_floor_state_steps_per_s"][n],
            )
        )
    rows.append(("batch N = 1024: peak memory [MB]", figures.get("peak_memory_mb_n1024")))
    width = max(len(r[0]) for r in rows)
    lines = []
    for name, value in rows:
        text = "n/a" if value is None else f"{value:.4g}"
        lines.append(f"{name:<{width}}  {text}")
    return "\n".join(lines)


def write_json(figures: dict[str, Any], path: str | os.PathLike) -> Path:
    """Write the figures to ``path`` (JSON) atomically."""
    from ._files import atomic_write

    path = Path(path)
    with atomic_write(path, "w") as handle:
        handle.write(json.dumps(figures, indent=2) + "\n")
    return path
