"""Nothing left running: every command that starts a process (sweep and compare workers, the
Meshcat server of ``run --meshcat``, bench's measuring interpreters) leaves no process and no
listening port behind, whether it is stopped by SIGTERM or killed by SIGKILL; servers listen
on 127.0.0.1; every size and rate is bounded (``quadmanip.scenario_bounds.BOUNDS``).

Every wait here waits for a state (a line, a file, a process), with a generous timeout only
as a safety net.
"""

from __future__ import annotations

import contextlib
import os
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import psutil
import pytest

import quadmanip
from quadmanip.cli import main
from quadmanip.scenario_bounds import BOUNDS

REPO = Path(quadmanip.__file__).resolve().parents[1]
ENV = {**os.environ, "PYTHONPATH": str(REPO), "PYTHONUNBUFFERED": "1"}
SAFETY_S = 120.0

# A sweep long enough that it is still flying when it is stopped (it is stopped as soon as
# its workers are seen, so it never runs to its end).
LONG_SWEEP = """\
name = "long"
base = "paper"
metrics = ["max_abs_yaw_deg"]
metrics_after_s = 0.1
[scenario]
duration_s = 4.0
estimate_load = false
load_mass_estimate_initial_kg = 0.11
arm_targets = []
disturbances = []
[grid]
yaw_rad = [0.0, 0.01, 0.02, 0.03, 0.04, 0.05, 0.06, 0.07, 0.08, 0.09, 0.1, 0.11]
"""

LONG_SCENARIO = """\
base = "paper"
name = "long"
duration_s = 25.0
estimate_load = false
load_mass_estimate_initial_kg = 0.11
disturbances = []
"""


class Lines:
    """The lines a process writes on a stream, collected by a thread; wait for one."""

    def __init__(self, stream) -> None:
        self.lines: list[str] = []
        self._cond = threading.Condition()
        threading.Thread(target=self._read, args=(stream,), daemon=True).start()

    def _read(self, stream) -> None:
        for line in iter(stream.readline, ""):
            with self._cond:
                self.lines.append(line.rstrip("\n"))
                self._cond.notify_all()
        with self._cond:
            self.lines.append("<EOF>")
            self._cond.notify_all()

    def wait_for(self, pattern: str, timeout_s: float = SAFETY_S) -> re.Match:
        deadline = time.monotonic() + timeout_s
        with self._cond:
            while True:
                for line in self.lines:
                    match = re.search(pattern, line)
                    if match:
                        return match
                if "<EOF>" in self.lines:
                    raise AssertionError(f"{pattern!r} never came: {self.lines[-20:]}")
                left = deadline - time.monotonic()
                if left <= 0:
                    raise AssertionError(f"{pattern!r} did not come in {timeout_s} s")
                self._cond.wait(left)


def _start(argv: list[str], cwd: Path) -> tuple[subprocess.Popen, Lines, Lines]:
    proc = subprocess.Popen(
        [sys.executable, "-m", "quadmanip", *argv],
        cwd=cwd,
        env=ENV,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        # as in a terminal: SIGINT raises KeyboardInterrupt (a background job would otherwise
        # inherit SIGINT ignored)
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    return proc, Lines(proc.stdout), Lines(proc.stderr)


def _wait_children(proc: subprocess.Popen, count: int, match: str = "") -> list[psutil.Process]:
    """The command's child processes once ``count`` of them (whose command line contains
    ``match``) run."""
    parent = psutil.Process(proc.pid)
    deadline = time.monotonic() + SAFETY_S
    while time.monotonic() < deadline:
        assert proc.poll() is None, "the command ended before it could be stopped"
        kids = []
        for child in parent.children(recursive=True):
            with contextlib.suppress(psutil.Error):
                if match in " ".join(child.cmdline()) and "resource_tracker" not in " ".join(
                    child.cmdline()
                ):
                    kids.append(child)
        if len(kids) >= count:
            return kids
        time.sleep(0.05)
    raise AssertionError(f"{count} child processes never appeared")


def _listening_ports(procs: list[psutil.Process]) -> list[tuple[str, int]]:
    ports = []
    for p in procs:
        with contextlib.suppress(psutil.Error):
            ports += [
                (c.laddr.ip, c.laddr.port) for c in p.net_connections() if c.status == "LISTEN"
            ]
    return ports


def _port_listens(port: int, since: float) -> bool:
    """Whether a process that already ran at ``since`` (ours, or one it started) listens on
    ``port`` (a process of another user of this machine started later may take the port)."""
    for c in psutil.net_connections(kind="inet"):
        if c.status == "LISTEN" and c.laddr and c.laddr.port == port:
            try:
                if c.pid is None or psutil.Process(c.pid).create_time() <= since:
                    return True
            except psutil.NoSuchProcess:
                continue
    return False


def _assert_all_gone(procs: list[psutil.Process], ports: list[int] = ()) -> None:
    since = time.time()
    gone, alive = psutil.wait_procs(procs, timeout=SAFETY_S)
    assert not alive, f"left running: {[p.pid for p in alive]}"
    for port in ports:
        assert not _port_listens(port, since), f"port {port} still listens"


def _stop(proc: subprocess.Popen, sig: int) -> int:
    proc.send_signal(sig)
    return proc.wait(timeout=SAFETY_S)


def _cleanup(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        proc.kill()
        proc.wait()


# ----------------------------------------------------------------------- sweep --workers
@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGTERM, signal.SIGINT])
def test_sweep_workers_die_with_the_command(tmp_path, sig):
    (tmp_path / "long.toml").write_text(LONG_SWEEP)
    out = tmp_path / "out"
    proc, stdout, stderr = _start(
        ["sweep", "long.toml", "--out", str(out), "--workers", "2", "--no-progress"], tmp_path
    )
    try:
        workers = _wait_children(proc, 2)
        code = _stop(proc, sig)
    finally:
        _cleanup(proc)
    _assert_all_gone(workers)
    if sig == signal.SIGINT:
        assert code == 130, (stdout.lines, stderr.lines)
        err = stderr.wait_for(r"^interrupted; ").string
        assert "flights kept" in err or "nothing written" in err, err
        assert "Traceback" not in "\n".join(stderr.lines), stderr.lines
    if sig == signal.SIGTERM:  # stopped like Ctrl-C: one line, the right code, no traceback
        assert code == 128 + signal.SIGTERM, (stdout.lines, stderr.lines)
        err = stderr.wait_for(r"stopped by SIGTERM").string
        assert "Traceback" not in "\n".join(stderr.lines), stderr.lines
        assert "flights kept" in err or "nothing written" in err, err


# --------------------------------------------------------------------- compare --workers
@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGTERM, signal.SIGINT])
def test_compare_workers_die_with_the_command(tmp_path, sig):
    (tmp_path / "long.toml").write_text(LONG_SCENARIO)
    out = tmp_path / "out"
    argv = ["compare", "long.toml", "--variants", "paper,geometric,no_estimation",
            "--out", str(out), "--workers", "2", "--no-progress"]  # fmt: skip
    proc, stdout, stderr = _start(argv, tmp_path)
    try:
        workers = _wait_children(proc, 2)
        code = _stop(proc, sig)
    finally:
        _cleanup(proc)
    _assert_all_gone(workers)
    if sig != signal.SIGKILL:
        expected = 130 if sig == signal.SIGINT else 128 + signal.SIGTERM
        assert code == expected, (stdout.lines, stderr.lines)
        stderr.wait_for(r"^interrupted; " if sig == signal.SIGINT else r"stopped by SIGTERM")
        assert "Traceback" not in "\n".join(stderr.lines), stderr.lines


# --------------------------------------------------------------------- run --meshcat
@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGTERM])
def test_meshcat_server_dies_with_the_run_and_listens_on_localhost(tmp_path, sig):
    (tmp_path / "long.toml").write_text(LONG_SCENARIO)
    argv = ["run", "long.toml", "--out", str(tmp_path / "out"), "--meshcat", "--no-progress",
            "--no-animation", "--no-figures"]  # fmt: skip
    proc, stdout, stderr = _start(argv, tmp_path)
    try:
        url = stdout.wait_for(r"^Meshcat: (http://\S+)")
        port = int(re.search(r":(\d+)/", url.group(1)).group(1))
        server = _wait_children(proc, 1, "quadmanip.visualization._server")
        listening = _listening_ports(server)
        assert (("127.0.0.1", port) in listening), listening
        assert all(ip == "127.0.0.1" for ip, _ in listening), listening  # not 0.0.0.0
        code = _stop(proc, sig)
    finally:
        _cleanup(proc)
    _assert_all_gone(server, [p for _, p in listening])
    if sig == signal.SIGTERM:
        assert code == 128 + signal.SIGTERM, (stdout.lines, stderr.lines)
        assert "Traceback" not in "\n".join(stderr.lines), stderr.lines
        assert not (tmp_path / "out").exists()  # stopped mid-run: nothing written


def test_live_viewer_in_a_script_listens_on_localhost_and_stops(model):
    from quadmanip.visualization import LiveViewer

    with LiveViewer(model) as viewer:
        server = psutil.Process(viewer.pid)
        listening = _listening_ports([server])
        assert listening and all(ip == "127.0.0.1" for ip, _ in listening), listening
    _assert_all_gone([server], [p for _, p in listening])


# ------------------------------------------------------------------------------ bench
@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGTERM])
def test_bench_measuring_interpreters_die_with_the_command(tmp_path, sig):
    proc, stdout, stderr = _start(["bench", "--quick"], tmp_path)
    try:
        # the interpreter that flies the paper run on the other kernel path (seconds long)
        kids = _wait_children(proc, 1, "_short_paper")
        code = _stop(proc, sig)
    finally:
        _cleanup(proc)
    _assert_all_gone(kids)
    if sig == signal.SIGTERM:
        assert code == 128 + signal.SIGTERM, (stdout.lines, stderr.lines)


# --------------------------------------------------------------------- sizes and rates
@pytest.mark.parametrize("speed", ["1e-9", "1e-12", "0", "-1", "nan", "inf", "1e300", "1e4"])
def test_out_of_range_speeds_are_refused_before_anything_runs(tmp_path, capsys, speed):
    out = tmp_path / "out"
    code = main(["run", "paper", "--out", str(out), "--meshcat", "--speed", speed])
    err = capsys.readouterr().err.strip()
    bound = BOUNDS["LiveViewer.speed"]
    assert code == 2 and "\n" not in err, err
    assert "--speed" in err and f"{bound.lo:g}" in err and f"{bound.hi:g}" in err, err
    assert len(err) < 300, err  # the value is shown short, never 300 digits
    assert not out.exists()


@pytest.mark.parametrize("speed", ["0", "2"])
def test_speed_without_meshcat_is_refused_whatever_its_value(tmp_path, capsys, speed):
    assert main(["run", "paper", "--out", str(tmp_path / "o"), "--speed", speed]) == 2
    assert "--speed needs --meshcat" in capsys.readouterr().err


def test_live_viewer_speed_bounds_in_the_api(model):
    from quadmanip.errors import ParameterError
    from quadmanip.visualization import LiveViewer
    from quadmanip.visualization.live import RealTimePacer

    for bad in (1e-9, 0.0, -2.0, float("nan"), True, "fast", 1e6):
        with pytest.raises(ParameterError, match=r"speed .* is not accepted"):
            RealTimePacer(bad)
        with pytest.raises(ParameterError, match=r"speed .* is not accepted"):
            LiveViewer(model, speed=bad)
    with pytest.raises(ParameterError, match="host must be"):
        LiveViewer(model, host="")


@pytest.mark.parametrize(
    "grid, needle",
    [
        ("yaw_rad = [" + ", ".join(["0.0"] * 1000) + "]\n"
         "load_mass_true_kg = [" + ", ".join(["0.1"] * 1000) + "]", "1,000,000 flights"),
    ],
)  # fmt: skip
def test_a_huge_grid_is_refused_at_once(tmp_path, capsys, grid, needle):
    spec = tmp_path / "huge.toml"
    spec.write_text(LONG_SWEEP.split("[grid]")[0] + "[grid]\n" + grid + "\n")
    t0 = time.monotonic()
    assert main(["sweep", str(spec), "--out", str(tmp_path / "o"), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert needle in err and "100,000" in err, err
    assert time.monotonic() - t0 < 60  # counted, not built
    assert not (tmp_path / "o").exists()


def test_a_huge_random_count_is_refused(tmp_path, capsys):
    spec = tmp_path / "huge.toml"
    spec.write_text(
        LONG_SWEEP.split("[grid]")[0]
        + "[random]\nseed = 1\n[[random.draws]]\ncount = 1000000000\n"
        + 'yaw_rad = {distribution = "uniform", low = 0.0, high = 0.1}\n'
    )
    assert main(["sweep", str(spec), "--out", str(tmp_path / "o"), "--no-progress"]) == 2
    assert "1,000,000,000 flights" in capsys.readouterr().err


@pytest.mark.parametrize(
    "argv, needle",
    [
        (["--workers", "0"], "--workers 0 is not accepted"),
        (["--workers", "100000"], "--workers 100000 is not accepted"),
        (["--chunk-size", "0"], "--chunk-size = 0 is not accepted"),
        (["--chunk-size", "10000000"], "--chunk-size = 10000000 is not accepted"),
        (["--scheduler", "not an address"], "is not a scheduler address"),
        (["--scheduler", "tcp://127.0.0.1:1", "--workers", "2"], "not both"),
    ],
)
def test_sweep_sizes_and_addresses_are_checked_first(tmp_path, capsys, argv, needle):
    (tmp_path / "s.toml").write_text(LONG_SWEEP)
    out = tmp_path / "o"
    assert main(["sweep", str(tmp_path / "s.toml"), "--out", str(out), *argv]) == 2
    err = capsys.readouterr().err
    assert needle in err and len(err.strip().splitlines()) == 1, err
    assert not out.exists()


def test_an_unreachable_scheduler_is_one_line(tmp_path, capsys):
    (tmp_path / "s.toml").write_text(LONG_SWEEP)
    out = tmp_path / "o"
    code = main(["sweep", str(tmp_path / "s.toml"), "--out", str(out), "--scheduler",
                 "tcp://127.0.0.1:9", "--no-progress"])  # fmt: skip
    err = capsys.readouterr().err
    assert code == 2 and "no scheduler answered" in err and "Traceback" not in err, err
    assert len(err.strip().splitlines()) == 1, err
    assert not out.exists()


@pytest.mark.parametrize("workers", [0, -1, 10**6, 1.5, True])
def test_compare_workers_are_bounded(workers):
    from quadmanip.compare import compare
    from quadmanip.errors import ParameterError

    with pytest.raises(ParameterError, match="workers .* is not accepted"):
        compare(["paper"], ["paper"], workers=workers)


def test_meshcat_host_needs_meshcat_and_is_checked_first(tmp_path, capsys):
    out = tmp_path / "o"
    assert main(["run", "paper", "--out", str(out), "--meshcat-host", "0.0.0.0"]) == 2
    assert "--meshcat-host needs --meshcat" in capsys.readouterr().err
    assert main(["run", "paper", "--out", str(out), "--meshcat", "--meshcat-host", " "]) == 2
    assert "host must be an interface address" in capsys.readouterr().err
    assert not out.exists()
