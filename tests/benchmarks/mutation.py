"""Mutation testing of the control laws and the plant's step kernels (cosmic-ray).

Each target kernel file is mutated one small change at a time (``+`` ↔ ``-``, ``*`` ↔ ``/``, a
removed unary minus, a flipped or loosened comparison, ``not`` added, ``True`` ↔ ``False``,
``and`` ↔ ``or``, a loop run zero times) and a targeted test subset is run against each mutant
on the plain-Python kernel path (``QUADMANIP_KERNELS=pure``: no numba compile per mutant; the
compiled path runs the same source). A mutant is *killed* when the subset fails (or times
out), *survives* when it passes. The score is killed / total, per file and overall; survivors
are listed as ``file:line:column  operator  `original`  | source line`` (the operator's name
says the replacement, e.g. ``ReplaceBinaryOperator_Add_Sub``: that ``+`` became ``-``).

Install the tool (an optional extra, not part of ``dev``)::

    pip install -e ".[mutation]"

Run (from the repository root; one worker, mutants run one after the other)::

    python tests/benchmarks/mutation.py                       # every target file
    python tests/benchmarks/mutation.py --files control lie   # some of them
    python tests/benchmarks/mutation.py --report-only         # print the score of the last run
    python tests/benchmarks/mutation.py --rerun-survivors     # after new tests: survivors only

The sources are never mutated in place: the project (``quadmanip/``, ``tests/``,
``pyproject.toml``) is copied to ``--workdir`` (default ``$TMPDIR/quadmanip-mutation``) and
cosmic-ray mutates that copy; the tests of the copy import the copy (``PYTHONPATH``). One
session file per target (``<workdir>/<name>.sqlite``) keeps the results,
so an interrupted run resumes where it stopped (``--fresh`` starts over).

Duration here (2 shared cores, busy with other test runs; one worker): each mutant's tests
run in a child forked from a server that has already imported pytest, numpy and Pinocchio
(``--serve``/``--client``, started and stopped by this script), so a mutant costs about 1.5-3 s
when a test fails early and its whole subset (3-15 s) when it survives. Measured for the
operator set below: control 199 mutants in 4.5 min, estimation 78 in 2.7 min, lie 330 in
8.4 min, rotors 134 in 4.8 min, plant_step 175 in 8.1 min: the whole campaign about 30 min.
``--rerun-survivors`` (106 survivors of the first run) took 7 min.
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import sqlite3
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
DEFAULT_WORKDIR = Path(tempfile.gettempdir()) / "quadmanip-mutation"

PYTEST = ["-x", "-q", "-p", "no:cacheprovider", "-m", "not slow"]

K = "tests/test_kernels.py::"
TARGETS: dict[str, tuple[str, list[str]]] = {
    # name: (file, tests run against each of its mutants: those that exercise it, fastest and
    # most discriminating first, since -x stops at the first failure)
    "control": ("quadmanip/kernels/control.py",
                ["tests/test_saturation.py", "tests/test_kernels_control.py",
                 K + "test_saturate_kernel", K + "test_attitude_law_kernel",
                 K + "test_position_law_and_integral_reset_kernels",
                 K + "test_desired_attitude_and_thrust_kernel", K + "test_gamma_arm_kernels"]),
    "estimation": ("quadmanip/kernels/estimation.py",
                   ["tests/test_estimation.py", K + "test_thrust_average_kernel",
                    "tests/test_online_estimator.py",
                    "--deselect=tests/test_online_estimator.py::test_closed_loop_follows_a_load"
                    "_change_mid_flight"]),
    "lie": ("quadmanip/kernels/lie.py",
            ["tests/test_kernels_lie.py", "tests/test_plant.py"]),
    "rotors": ("quadmanip/kernels/rotors.py",
               ["tests/test_rotors.py", K + "test_mixer_kernel", K + "test_motor_lag_kernel"]),
    "plant_step": ("quadmanip/kernels/plant_step.py",
                   ["tests/test_plant.py", "tests/test_kernels_plant.py",
                    "tests/test_kernels_lie.py::test_integrate_config_equals_pin_integrate"]),
}

OPERATORS = re.compile(
    r"core/("
    r"ReplaceBinaryOperator_(Add_Sub|Sub_Add|Mul_Div|Div_Mul)"
    r"|ReplaceUnaryOperator_Delete_USub"
    r"|ReplaceComparisonOperator_(Gt_GtE|Lt_LtE|GtE_Gt|LtE_Lt|Gt_Lt|Lt_Gt|Eq_NotEq|NotEq_Eq"
    r"|Is_IsNot|IsNot_Is)"
    r"|AddNot|ReplaceTrueWithFalse|ReplaceFalseWithTrue|ReplaceAndWithOr|ReplaceOrWithAnd"
    r"|ZeroIterationForLoop"
    r")$"
)
"""Operators run (cosmic-ray's ``core/*`` names); the others (bitwise, shifts, ``//``, ``%``,
``**`` on floats, every literal ±1) are skipped: on float kernels they either raise at once
or multiply the campaign's length for little information."""

TIMEOUT_S = 120.0
"""cosmic-ray's limit per mutant [s]; the fork server stops a test run after ``TIMEOUT_S - 20``."""

PRELOAD = ("numpy", "scipy", "pinocchio", "example_robot_data", "yourdfpy", "pytest",
           "hypothesis", "matplotlib", "matplotlib.pyplot", "tqdm", "decimal")
"""Imported once by the fork server (never ``quadmanip``: each run imports the mutated copy)."""


def _serve(sock_path: str, workdir: str) -> None:
    """Fork server: each request (pytest arguments) runs ``pytest.main`` in a fresh child
    forked from a process that has already imported the heavy dependencies (:data:`PRELOAD`),
    so a mutant costs its tests, not an interpreter start. The child imports ``quadmanip``
    (mutated) anew; the reply is its exit code."""
    import importlib
    import json
    import signal
    import socket

    sys.dont_write_bytecode = True
    for name in PRELOAD:
        try:
            importlib.import_module(name)
        except ImportError:
            pass
    assert not any(m == "quadmanip" or m.startswith("quadmanip.") for m in sys.modules)
    server = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    server.bind(sock_path)
    server.listen(1)
    while True:
        conn, _ = server.accept()
        with conn:
            request = json.loads(conn.makefile("r").readline())
            if request == "stop":
                return
            pid = os.fork()
            if pid == 0:  # child
                os.setsid()
                os.chdir(workdir)
                sys.path.insert(0, workdir)
                out = os.open(os.devnull, os.O_WRONLY)
                os.dup2(out, 1)
                os.dup2(out, 2)
                import pytest

                code = 1
                try:
                    code = int(pytest.main(request))
                finally:
                    os._exit(code)
            deadline = time.monotonic() + TIMEOUT_S - 20.0
            while True:
                done, status = os.waitpid(pid, os.WNOHANG)
                if done:
                    code = os.waitstatus_to_exitcode(status)
                    break
                if time.monotonic() > deadline:
                    os.killpg(pid, signal.SIGKILL)
                    os.waitpid(pid, 0)
                    code = 124
                    break
                time.sleep(0.02)
            conn.sendall(f"{code}\n".encode())


def _client(sock_path: str, args: list[str]) -> int:
    import json
    import socket

    client = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    client.connect(sock_path)
    client.sendall((json.dumps(args) + "\n").encode())
    reply = client.makefile("r").readline().strip()
    return int(reply) if reply else 1


def _start_server(workdir: Path, env: dict) -> tuple[subprocess.Popen, str]:
    sock = str(workdir / "forkserver.sock")
    if os.path.exists(sock):
        os.unlink(sock)
    proc = subprocess.Popen([sys.executable, __file__, "--serve", sock, str(workdir)],
                            cwd=workdir, env=env)
    for _ in range(600):
        if os.path.exists(sock):
            return proc, sock
        if proc.poll() is not None:
            break
        time.sleep(0.1)
    sys.exit("the fork server did not start")


def _stop_server(proc: subprocess.Popen, sock: str) -> None:
    try:
        _client(sock, "stop")  # type: ignore[arg-type]
    except OSError:
        pass
    try:
        proc.wait(timeout=10)
    except subprocess.TimeoutExpired:
        proc.kill()


def _cosmic_ray() -> list[str]:
    exe = Path(sys.executable).with_name("cosmic-ray")
    if not exe.exists():
        sys.exit("cosmic-ray not found: pip install -e \".[mutation]\"")
    return [str(exe)]


def _copy_project(workdir: Path) -> None:
    workdir.mkdir(parents=True, exist_ok=True)
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc", ".pytest_cache", "*.nbi", "*.nbc")
    for name in ("quadmanip", "tests"):
        dest = workdir / name
        if dest.exists():
            shutil.rmtree(dest)
        shutil.copytree(ROOT / name, dest, ignore=ignore)
    shutil.copy2(ROOT / "pyproject.toml", workdir / "pyproject.toml")


def _check_tests(workdir: Path, tests: list[str]) -> None:
    """Refuse a test file or test name that does not exist (pytest would report it as an
    error, and every mutant would then look killed)."""
    names = [t for t in tests if not t.startswith("-")]
    done = subprocess.run([sys.executable, "-m", "pytest", "--collect-only", "-q",
                           "-p", "no:cacheprovider", *names], cwd=workdir,
                          capture_output=True, text=True)
    if done.returncode != 0:
        raise SystemExit(f"mutation.py: a test of TARGETS does not exist or does not collect:\n"
                         f"{done.stdout[-2000:]}{done.stderr[-2000:]}")


def _config(workdir: Path, name: str, sock: str) -> Path:
    source, tests = TARGETS[name]
    _check_tests(workdir, tests)
    client = workdir / "tests" / "benchmarks" / Path(__file__).name  # the copy's: stable
    command = " ".join([sys.executable, str(client), "--client", sock, "--", *PYTEST[:-1],
                        "'not slow'", *tests])
    path = workdir / f"{name}.toml"
    path.write_text(
        "[cosmic-ray]\n"
        f'module-path = "{source}"\n'
        f"timeout = {TIMEOUT_S}\n"
        "excluded-modules = []\n"
        f'test-command = "{command}"\n'
        "[cosmic-ray.distributor]\n"
        'name = "local"\n'
    )
    return path


def _env(workdir: Path) -> dict:
    env = dict(os.environ)
    env["QUADMANIP_KERNELS"] = "pure"
    env["PYTHONDONTWRITEBYTECODE"] = "1"
    env.setdefault("OPENBLAS_NUM_THREADS", "1")
    env["PYTHONPATH"] = str(workdir) + os.pathsep + env.get("PYTHONPATH", "")
    env.setdefault("MPLBACKEND", "Agg")
    return env


def _skip_other_operators(session: Path) -> None:
    from cosmic_ray.work_db import use_db
    from cosmic_ray.work_item import WorkerOutcome, WorkResult

    with use_db(str(session)) as db:
        for item in list(db.pending_work_items):
            if not all(OPERATORS.match(m.operator_name) for m in item.mutations):
                db.set_result(item.job_id, WorkResult(output="operator not in the campaign",
                                                      worker_outcome=WorkerOutcome.SKIPPED))


def _forget_survivors(session: Path) -> int:
    con = sqlite3.connect(session)
    with con:
        n = con.execute("DELETE FROM work_results WHERE upper(test_outcome) = 'SURVIVED'").rowcount
    con.close()
    return n


def run(name: str, workdir: Path, fresh: bool, rerun_survivors: bool) -> None:
    session = workdir / f"{name}.sqlite"
    env = _env(workdir)
    check = subprocess.run([sys.executable, "-c", "import quadmanip; print(quadmanip.__file__)"],
                           cwd=workdir, env=env, capture_output=True, text=True, check=True)
    if not check.stdout.strip().startswith(str(workdir)):
        sys.exit(f"the copy in {workdir} does not import its own quadmanip: {check.stdout}")
    if fresh and session.exists():
        session.unlink()
    if rerun_survivors:
        if not session.exists():
            sys.exit(f"{session}: no previous run to take the survivors from")
        print(f"{name}: {_forget_survivors(session)} survivors to run again", flush=True)
    print(f"{name}: baseline (the unmutated copy must pass its subset)", flush=True)
    server, sock = _start_server(workdir, env)
    try:
        config = _config(workdir, name, sock)
        if not session.exists():
            subprocess.run(_cosmic_ray() + ["init", str(config), str(session)], cwd=workdir,
                           env=env, check=True)
            _skip_other_operators(session)
        subprocess.run(_cosmic_ray() + ["baseline", str(config)], cwd=workdir, env=env,
                       check=True)
        start = time.monotonic()
        subprocess.run(_cosmic_ray() + ["exec", str(config), str(session)], cwd=workdir,
                       env=env, check=True)
        print(f"{name}: exec took {time.monotonic() - start:.0f} s", flush=True)
    finally:
        _stop_server(server, sock)


def _describe(workdir: Path, item) -> str:
    mutation = item.mutations[0]
    (line, col), (end_line, end_col) = mutation.start_pos, mutation.end_pos
    text = (ROOT / mutation.module_path).read_text().splitlines()
    original = text[line - 1][col:end_col] if line == end_line else text[line - 1][col:] + "…"
    operator = mutation.operator_name.removeprefix("core/")
    return f"{mutation.module_path}:{line}:{col + 1}  {operator}  `{original.strip()}`" \
           f"  | {text[line - 1].strip()}"


def report(names: list[str], workdir: Path) -> int:
    from cosmic_ray.work_db import use_db
    from cosmic_ray.work_item import TestOutcome, WorkerOutcome

    all_killed = all_total = 0
    survivors = []
    print("\nfile                               killed / total   (pending, incompetent)")
    for name in names:
        session = workdir / f"{name}.sqlite"
        if not session.exists():
            print(f"{TARGETS[name][0]:35s} not run")
            continue
        killed = total = incompetent = 0
        with use_db(str(session)) as db:
            pending = sum(1 for _ in db.pending_work_items)
            for item, result in db.completed_work_items:
                if result.worker_outcome == WorkerOutcome.SKIPPED:
                    continue
                total += 1
                if result.test_outcome == TestOutcome.SURVIVED:
                    survivors.append(_describe(workdir, item))
                elif result.test_outcome == TestOutcome.INCOMPETENT:
                    incompetent += 1
                else:
                    killed += 1
        all_killed += killed
        all_total += total
        score = f"{killed:4d} / {total:4d}"
        print(f"{TARGETS[name][0]:35s} {score}      ({pending}, {incompetent})")
    if all_total:
        percent = 100 * all_killed / all_total
        print(f"{'all':35s} {all_killed:4d} / {all_total:4d}   = {percent:.1f} %")
    print(f"\nsurvivors ({len(survivors)}):")
    for line in sorted(survivors, key=lambda s: (s.split(":")[0], int(s.split(":")[1].split()[0]))):
        print("  " + line)
    return len(survivors)


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] == ["--serve"]:
        _serve(argv[1], argv[2])
        return 0
    if argv[:1] == ["--client"]:
        return _client(argv[1], argv[3:])
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--files", nargs="+", choices=list(TARGETS), default=list(TARGETS),
                        help="target kernels (default: all)")
    parser.add_argument("--workdir", type=Path, default=DEFAULT_WORKDIR,
                        help=f"where the project is copied and mutated ({DEFAULT_WORKDIR})")
    parser.add_argument("--fresh", action="store_true", help="discard previous sessions")
    parser.add_argument("--rerun-survivors", action="store_true",
                        help="run only the survivors of the previous sessions again")
    parser.add_argument("--report-only", action="store_true", help="print the last score")
    args = parser.parse_args(argv)
    workdir = args.workdir.resolve()
    if not args.report_only:
        _copy_project(workdir)
        for name in args.files:
            run(name, workdir, args.fresh, args.rerun_survivors)
    report(args.files, workdir)
    return 0


if __name__ == "__main__":
    sys.exit(main())
