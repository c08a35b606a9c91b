"""The live Meshcat viewer: a real Meshcat server showing the vehicle while it flies.

* :class:`LiveViewer` starts ``python -m meshcat.servers.zmqserver`` (its own process, stopped
  by its own pid), loads the robot, and shows configurations as they come. The camera follows
  the vehicle (the scene is drawn centred on its base, see
  :mod:`quadmanip.visualization.camera`), the ground grid lies at the ground's height under
  it, and the simulated time is written in the view's top centre (a text texture on a plane
  attached to the camera). ``start(q0, t_s=0.0)`` shows the first state (the scene centred on
  it, the vehicle and the clock) before the URL is handed out, so a browser opening the page
  never sees Meshcat's default view.
* :meth:`LiveViewer.on_sample` is the ``on_sample(t_s, q)`` callback of
  :func:`quadmanip.simulate`: it paces the stream with a :class:`RealTimePacer` (real time by
  default, ``speed`` times faster) and hands the sample to a sender thread. The simulation
  never waits for the server: when the viewer falls behind (a busy machine, a server that
  takes longer than ``timeout_s`` to answer, a server that died) the samples it could not
  show are dropped and counted (:attr:`LiveViewer.frames_dropped`,
  :attr:`LiveViewer.frames_failed`, :meth:`LiveViewer.pace_report`); no viewer error ever
  ends a simulation.
* :meth:`LiveViewer.serve_until_interrupted` keeps the server answering after a run until the
  user presses Ctrl-C, then stops it.

``quadmanip run SCENARIO --out DIR --meshcat [--speed S] [--keep-open]`` uses all three.

Its length: the viewer and the process management of its server (start, drain, stop by pid,
pacing, frame dropping) must agree on one life cycle.
"""

from __future__ import annotations

import collections
import contextlib
import io
import math
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from typing import IO, Any

import numpy as np
import pinocchio as pin

from ..errors import ParameterError, StateError
from ..model import QuadManipModel
from .camera import CameraView, draw_grid, place_grid, set_centre
from .meshcat_viewer import (
    _TRAIL_COLOR,
    ROBOT_NODE,
    TRAIL_NODE,
    base_positions,
    build_visual_model,
    check_series,
    grid_height_m,
)

__all__ = ["CLOCK_NODE", "LiveViewer", "RealTimePacer", "check_speed"]

CLOCK_NODE = "/Cameras/default/rotated/<object>/quadmanip_clock"
"""Meshcat path of the simulated-time text, a child of the camera (it stays in view)."""

_CLOCK_DISTANCE_M = 0.5
"""Distance [m] of the clock's plane in front of the camera (closer than the vehicle)."""
_CLOCK_SIZE_M = 0.3
"""Side [m] of the clock's square plane (its 256 px canvas holds one line of text)."""
_CLOCK_HEIGHT_M = 0.30
"""Height [m] of the clock's text above the view's centre line, at ``_CLOCK_DISTANCE_M``
(the top of the view is 0.5 m · tan 37.5° = 0.38 m up)."""
_CLOCK_FONT_PX = 36
TRAIL_PERIOD_S = 0.5
"""Simulated time [s] between two updates of the live trail (the base path so far)."""
TRAIL_MAX_POINTS = 5000
"""Most points the live trail keeps (the oldest are dropped beyond)."""


def check_speed(speed: Any, what: str = "speed") -> float:
    """``speed`` as a float if it is a number within ``BOUNDS["LiveViewer.speed"]`` (times
    real time), else a :class:`~quadmanip.errors.ParameterError` naming ``what`` and the
    value (in a short form) and the accepted range."""
    from ..scenario_bounds import BOUNDS

    bound = BOUNDS["LiveViewer.speed"]
    try:
        value = float(speed)
    except (TypeError, ValueError, OverflowError):
        value = math.nan
    if isinstance(speed, bool) or not math.isfinite(value) or not bound.lo <= value <= bound.hi:
        shown = f"{value:.6g}" if math.isfinite(value) else repr(speed)[:40]
        raise ParameterError(
            f"{what} {shown} is not accepted: the playback speed must be a number in "
            f"{bound.describe()} (1: real time)"
        )
    return value


def check_host(host: Any) -> str:
    """``host`` if it can name an interface to listen on, else a ParameterError."""
    if not isinstance(host, str) or not host or any(c.isspace() for c in host) or len(host) > 255:
        raise ParameterError(
            f"host must be an interface address to listen on (e.g. '127.0.0.1', "
            f"'0.0.0.0' for every interface); got {host!r}"
        )
    return host


class RealTimePacer:
    """Holds back a stream of samples so that they are shown at ``speed`` times real time.

    The first sample passed to :meth:`wait` fixes the origin (its simulated time and the wall
    clock then); each later sample at simulated time ``t_s`` waits until the wall clock has
    advanced ``(t_s - t_first) / speed`` seconds. A sample that is already late (the
    simulation is slower than requested) does not wait.

    Args:
        speed: Playback speed, times real time (1.0: real time).
        clock: Wall clock [s] (``time.monotonic``).
        sleep: Sleep function [s] (``time.sleep``).
    """

    def __init__(
        self,
        speed: float = 1.0,
        clock: Callable[[], float] = time.monotonic,
        sleep: Callable[[float], None] = time.sleep,
    ) -> None:
        self.speed = check_speed(speed)
        self._clock = clock
        self._sleep = sleep
        self._origin: tuple[float, float] | None = None  # (sim time [s], wall time [s])
        self._last: tuple[float, float] | None = None

    def wait(self, t_s: float) -> None:
        """Sleep until the sample at simulated time ``t_s`` [s] is due."""
        now = self._clock()
        if self._origin is None:
            self._origin = (float(t_s), now)
        else:
            due = self._origin[1] + (float(t_s) - self._origin[0]) / self.speed
            if due > now:
                self._sleep(due - now)
                now = self._clock()
        self._last = (float(t_s), now)

    @property
    def wall_per_sim(self) -> float:
        """Wall time elapsed over simulated time elapsed since the first sample (1/speed when
        the pace is kept; ``nan`` before two samples)."""
        if self._origin is None or self._last is None or self._last[0] <= self._origin[0]:
            return math.nan
        return (self._last[1] - self._origin[1]) / (self._last[0] - self._origin[0])


class LiveViewer:
    """A live Meshcat server (``python -m meshcat.servers.zmqserver``) showing the vehicle.

    Use it as a context manager; the server is stopped by its own pid on exit (terminate,
    wait, kill if needed) unless ``keep_open=True``; it is always stopped when an exception
    escapes the ``with`` block or the start fails::

        with LiveViewer(model) as viewer:
            print(viewer.url)
            viewer.display(q, t_s=0.0)

    Args:
        model: The vehicle.
        keep_open: Leave the server running after a normal exit of the ``with`` block (stop
            it with :meth:`close` and ``force=True`` or :meth:`serve_until_interrupted`;
            otherwise it ends with this Python process).
        timeout_s: Reply timeout of the server for each command [s].
        speed: Playback speed of :meth:`on_sample`, times real time; ``None``: as fast as the
            samples come.
        follow: The camera follows the vehicle (scene centred on the base).
        show_time: Write the simulated time passed to :meth:`display` in the view.
        trail: Draw the base path shown so far (world frame, moving with the centred scene),
            updated every :data:`TRAIL_PERIOD_S` of simulated time.
        camera: Camera offset from the vehicle (``offset_world_m``) when following; default
            :meth:`CameraView.following`.
        host: Interface the server's web page listens on: this machine only by default;
            ``"0.0.0.0"`` to show the scene to other machines.
        ground_height_m: World z of the ground [m] (a scenario's
            :attr:`~quadmanip.scenario.Ground.height_m`), where the grid is drawn under the
            vehicle; ``None``: the take-off height
            (:func:`~quadmanip.visualization.meshcat_viewer.grid_height_m`).

    The server (``quadmanip.visualization._server``) ends with this process whatever ends it
    (Ctrl-C, SIGTERM, SIGKILL): it asks the kernel for a signal at its parent's death and
    watches its parent.
    """

    def __init__(
        self,
        model: QuadManipModel,
        keep_open: bool = False,
        timeout_s: float = 10.0,
        *,
        speed: float | None = 1.0,
        follow: bool = True,
        show_time: bool = True,
        camera: CameraView | None = None,
        trail: bool = True,
        host: str = "127.0.0.1",
        ground_height_m: float | None = None,
    ):
        self.host = check_host(host)
        if not isinstance(model, QuadManipModel):
            raise ParameterError(f"model must be a QuadManipModel; got {model!r}"[:200])
        self.ground_height_m = grid_height_m(model, ground_height_m)
        """World z of the ground [m], where the grid is drawn."""
        from ..scenario_bounds import BOUNDS

        bound = BOUNDS["LiveViewer.timeout_s"]
        if (isinstance(timeout_s, bool) or not isinstance(timeout_s, (int, float))
                or not np.isfinite(timeout_s) or not bound.lo < timeout_s <= bound.hi):  # fmt: skip
            raise ParameterError(
                f"timeout_s = {timeout_s!r} is not accepted: expected a reply timeout in "
                f"{bound.describe()}"
            )
        self.model = model
        self.keep_open = bool(keep_open)
        self.timeout_s = float(timeout_s)
        self.pacer = None if speed is None else RealTimePacer(speed)
        self.follow = bool(follow)
        self.show_time = bool(show_time)
        self.camera = camera or CameraView.following()
        self.trail = bool(trail)
        self._robot_hidden = False
        self._trail_world_m: list[np.ndarray] = []  # base positions shown [m], world frame
        self._trail_sent_t: float | None = None
        self._viz = None
        self._proc: subprocess.Popen | None = None
        self._url: str | None = None
        self._drains: list[threading.Thread] = []
        self.server_log: collections.deque[str] = collections.deque(maxlen=50)
        """The last lines the server wrote (stdout and stderr), for diagnostics."""
        self._clock_text: str | None = None
        # The sender thread of on_sample: the newest sample waiting, the thread, its state.
        self._cond = threading.Condition()
        self._send_lock = threading.Lock()  # one user of the zmq socket at a time
        self._pending: tuple[np.ndarray, float] | None = None
        self._busy = False
        self._stopping = False
        self._sender: threading.Thread | None = None
        self.frames_submitted = 0
        """Samples handed to :meth:`on_sample`."""
        self.frames_shown = 0
        """Samples of :meth:`on_sample` the server acknowledged."""
        self.frames_dropped = 0
        """Samples of :meth:`on_sample` replaced by a newer one before they could be sent
        (the viewer was behind)."""
        self.frames_failed = 0
        """Samples of :meth:`on_sample` whose sending failed (e.g. no answer within
        ``timeout_s``); :attr:`last_error` says why."""
        self.last_error: str | None = None
        """The last error of the sender thread (``"Again: Resource temporarily unavailable"``
        for a server that did not answer in time), or ``None``."""

    # ------------------------------------------------------------------ lifecycle
    def start(self, q0: np.ndarray | None = None, t_s: float | None = None) -> LiveViewer:
        """Start the server and load the robot (no browser is opened).

        With ``q0`` (nq,), the first state: the scene is set on it (centred, the grid under
        it, the vehicle shown and, with ``t_s`` [s], the clock) before this returns, so the
        page shows it from the moment it is opened. Without, the vehicle appears with the
        first sample of :meth:`on_sample` (when following)."""
        if self._viz is not None:
            return self
        first = None if q0 is None else self._checked(q0)
        self._stopping = False
        import zmq
        from pinocchio.visualize import MeshcatVisualizer

        visual_model = build_visual_model(self.model)
        viz = MeshcatVisualizer(self.model.model, None, visual_model)
        proc, zmq_url, web_url = _start_server(self.host, self.timeout_s)
        try:
            import meshcat

            with contextlib.redirect_stdout(io.StringIO()):
                viz.initViewer(viewer=meshcat.Visualizer(zmq_url=zmq_url), open=False)
        except BaseException:
            _stop_process(proc)
            raise
        window = viz.viewer.window
        self._proc = proc
        self._url = web_url
        self._viz = viz
        try:
            self._drain_server_output()
            window.zmq_socket.setsockopt(zmq.RCVTIMEO, int(1000 * self.timeout_s))
            window.zmq_socket.setsockopt(zmq.SNDTIMEO, int(1000 * self.timeout_s))
            window.zmq_socket.setsockopt(zmq.LINGER, 0)
            # A request without its reply (a timeout) must not lock the socket: the next
            # frame may be sent, and a late reply to a dropped frame is discarded.
            window.zmq_socket.setsockopt(zmq.REQ_RELAXED, 1)
            window.zmq_socket.setsockopt(zmq.REQ_CORRELATE, 1)
            viz.loadViewerModel(rootNodeName=ROBOT_NODE)
            draw_grid(viz.viewer)
            shown = pin.neutral(self.model.model) if first is None else first
            if self.follow:
                CameraView((0.0, 0.0, 0.0), self.camera.offset_world_m).apply(viz.viewer)
            else:
                view = CameraView.framing(base_positions(self.model, shown))
                view.apply(viz.viewer)
                place_grid(viz.viewer, np.asarray(view.target_world_m), self.ground_height_m,
                           centred=False)  # fmt: skip
            if self.show_time:
                _place_clock(viz.viewer)
            self.display(shown, t_s=None if first is None else t_s)
            if self.follow and first is None:
                # The robot appears with the first sample, once the scene is centred on it: a
                # frame moves the robot and then the scene (two messages), which would show it
                # off-centre by its whole distance from the origin in between.
                viz.viewer[ROBOT_NODE].set_property("visible", False)
                self._robot_hidden = True
        except Exception:
            self.close(force=True)
            raise
        return self

    def _drain_server_output(self) -> None:
        """Read the server's stdout and stderr as it writes them (a pipe that nobody reads
        fills up and blocks the server); the last lines are kept in :attr:`server_log`."""
        proc = self._proc
        if proc is None:
            return
        for stream in (proc.stdout, proc.stderr):
            if stream is None:
                continue
            thread = threading.Thread(
                target=_drain, args=(stream, self.server_log), daemon=True, name="meshcat-log"
            )
            thread.start()
            self._drains.append(thread)

    def __enter__(self) -> LiveViewer:
        return self.start()

    def __exit__(self, exc_type, _exc, _tb) -> None:
        self.close(force=exc_type is not None)

    def close(self, force: bool = True) -> None:
        """Stop the server (unless ``keep_open`` and not ``force``) and drop the client."""
        if self.keep_open and not force:
            return
        self._stop_sender()
        viz, self._viz = self._viz, None
        if viz is not None:
            with contextlib.suppress(Exception):
                viz.viewer.window.zmq_socket.close(linger=0)
        _stop_process(self._proc, self._drains)
        self._drains = []

    def serve_until_interrupted(self, stream: IO[str] | None = None) -> int:
        """Keep the server answering until Ctrl-C (SIGINT; also SIGTERM, SIGHUP), then stop
        it by its pid. Says so on ``stream`` (default ``sys.stdout``). Returns 0, or the
        server's exit code if it ended on its own."""
        out = stream if stream is not None else sys.stdout
        if not self.running:
            raise StateError("the Meshcat server is not running; nothing to keep open")
        print(
            f"Meshcat server still running at {self.url} (pid {self.pid}); "
            "press Ctrl-C to stop it.",
            file=out,
            flush=True,
        )
        code = 0
        with _signals_as_keyboard_interrupt((signal.SIGTERM, signal.SIGHUP)):
            try:
                assert self._proc is not None
                code = self._proc.wait()
            except KeyboardInterrupt:
                code = 0
            finally:
                self.close(force=True)
        print("Meshcat server stopped.", file=out, flush=True)
        return code

    # ------------------------------------------------------------------ use
    @property
    def url(self) -> str:
        """Browser address of the scene (``http://127.0.0.1:<port>/static/``)."""
        if self._url is None:
            raise StateError("the LiveViewer has not been started; use `with LiveViewer(m):`")
        return self._url

    @property
    def pid(self) -> int | None:
        """Process id of the Meshcat server (``None`` before start)."""
        return None if self._proc is None else self._proc.pid

    @property
    def running(self) -> bool:
        """Whether the server process is alive."""
        return self._proc is not None and self._proc.poll() is None

    @property
    def visualizer(self):
        """The underlying ``pinocchio.visualize.MeshcatVisualizer``."""
        if self._viz is None:
            raise StateError("the LiveViewer is not running")
        return self._viz

    def display(self, q: np.ndarray, t_s: float | None = None) -> None:
        """Show configuration ``q`` (nq,) in the live scene; with ``t_s`` [s], write that
        simulated time in the view."""
        qq = self._checked(q)
        with self._send_lock:
            self._show(qq, t_s)

    def _checked(self, q: np.ndarray) -> np.ndarray:
        qq = np.array(q, dtype=float)
        if qq.shape != (self.model.layout.nq,):
            raise StateError(f"q must have shape ({self.model.layout.nq},); got {qq.shape}")
        check_series(self.model, [0.0], qq.reshape(1, -1))
        return qq

    def _show(self, qq: np.ndarray, t_s: float | None) -> None:
        """Send configuration ``qq`` (checked) and time ``t_s`` [s] to the server."""
        viz = self.visualizer
        viz.display(qq)
        base = base_positions(self.model, qq)[0]
        if self.follow:
            set_centre(viz.viewer, base, self.ground_height_m)
            if self._robot_hidden and t_s is not None:  # the first sample: now show it
                viz.viewer[ROBOT_NODE].set_property("visible", True)
                self._robot_hidden = False
        if self.trail and t_s is not None:
            if self._trail_sent_t is not None and t_s < self._trail_sent_t:  # a new run
                self._trail_world_m, self._trail_sent_t = [], None
            self._trail_world_m.append(base)
            del self._trail_world_m[:-TRAIL_MAX_POINTS]
            due = self._trail_sent_t is None or t_s - self._trail_sent_t >= TRAIL_PERIOD_S
            if due and len(self._trail_world_m) >= 2:
                _write_trail(viz.viewer, np.array(self._trail_world_m))
                self._trail_sent_t = float(t_s)
        if self.show_time and t_s is not None:
            t = float(t_s)
            if not math.isfinite(t):
                raise StateError(f"t_s must be a finite time [s]; got {t_s!r}")
            text = f"t = {t:.1f} s"
            if text != self._clock_text:
                _write_clock(viz.viewer, text)
                self._clock_text = text

    def pace_report(self) -> str:
        """One line: the playback speed asked for and the one kept (wall time over simulated
        time since the first sample; slower when the simulation cannot keep up), and the
        samples the viewer could not show, if any."""
        if self.pacer is None:
            line = "Meshcat: played as fast as the simulation ran (no pacing)"
        else:
            ratio = self.pacer.wall_per_sim
            kept = "n/a" if not math.isfinite(ratio) or ratio <= 0 else f"{1.0 / ratio:.3g}x"
            line = (
                f"Meshcat: playback at {self.pacer.speed:g}x real time asked, {kept} kept "
                f"(wall/sim = {ratio:.3f})"
            )
        with self._cond:
            missed = self.frames_dropped + self.frames_failed
            total = self.frames_submitted
            error = self.last_error
        if missed:
            why = f"; last error: {error}" if error else ""
            line += (
                f"; the viewer fell behind: {missed} of {total} frames not shown "
                f"({self.frames_dropped} dropped, {self.frames_failed} failed{why}); "
                "the run itself is complete"
            )
        return line

    def on_sample(self, t_s: float, q: np.ndarray) -> None:
        """The ``on_sample(t_s, q)`` callback of :func:`quadmanip.simulate`: wait until the
        sample is due (:attr:`pacer`), then hand it to the sender thread and return at once.
        A sample still waiting when the next one comes is dropped (only the newest is
        sent); a sample the server does not acknowledge within ``timeout_s`` counts as
        failed. Nothing raised by the viewer reaches the simulation."""
        if self.pacer is not None:
            self.pacer.wait(t_s)
        try:
            qq = self._checked(q)
            t = float(t_s)
        except Exception as exc:  # e.g. a non-finite state of a diverging run: not shown
            with self._cond:
                self.frames_submitted += 1
                self.frames_failed += 1
                self.last_error = f"{type(exc).__name__}: {exc}"
            return
        with self._cond:
            self.frames_submitted += 1
            if self._pending is not None:
                self.frames_dropped += 1
            self._pending = (qq, t)
            if self._sender is None and not self._stopping:
                self._sender = threading.Thread(
                    target=self._send_loop, daemon=True, name="meshcat-sender"
                )
                self._sender.start()
            self._cond.notify_all()

    def flush(self, timeout_s: float | None = None) -> bool:
        """Wait until the sender thread has sent the last sample of :meth:`on_sample` (at
        most ``timeout_s`` [s], default twice the reply timeout). Returns whether it did."""
        limit = 2.0 * self.timeout_s if timeout_s is None else float(timeout_s)
        deadline = time.monotonic() + limit
        with self._cond:
            while self._pending is not None or self._busy:
                left = deadline - time.monotonic()
                if left <= 0 or self._sender is None:
                    return False
                self._cond.wait(left)
        return True

    def _send_loop(self) -> None:
        while True:
            with self._cond:
                while self._pending is None and not self._stopping:
                    self._cond.wait()
                if self._stopping:
                    return
                assert self._pending is not None
                (qq, t), self._pending = self._pending, None
                self._busy = True
            shown, error = False, None
            try:
                with self._send_lock:
                    self._show(qq, t)
                shown = True
            except Exception as exc:  # the server is slow, gone, or refused the frame
                error = f"{type(exc).__name__}: {exc}"
            with self._cond:
                self._busy = False
                if shown:
                    self.frames_shown += 1
                else:
                    self.frames_failed += 1
                    self.last_error = error
                self._cond.notify_all()

    def _stop_sender(self) -> None:
        """Stop the sender thread (a frame still waiting is dropped); it ends within the
        reply timeout when it is sending."""
        with self._cond:
            self._stopping = True
            if self._pending is not None:
                self._pending = None
                self.frames_dropped += 1
            self._cond.notify_all()
            sender, self._sender = self._sender, None
        if sender is not None:
            sender.join(timeout=self.timeout_s + 5.0)


# ---------------------------------------------------------------------------- clock text
def _place_clock(viewer: Any) -> None:
    """Put the clock's frame in front of the camera, at the top centre of the view."""
    m = np.eye(4)
    m[:3, 3] = [0.0, _CLOCK_HEIGHT_M, -_CLOCK_DISTANCE_M]  # camera frame: looks along -z
    viewer[CLOCK_NODE].set_transform(m)


def _write_trail(viewer: Any, points_world_m: np.ndarray) -> None:
    """Draw the line through ``points_world_m`` (K, 3) [m] (under the centred scene)."""
    import meshcat.geometry as mg

    points = np.ascontiguousarray(points_world_m.astype(np.float32).T)
    viewer[TRAIL_NODE].set_object(
        mg.Line(mg.PointsGeometry(points), mg.LineBasicMaterial(color=_TRAIL_COLOR))
    )


def _write_clock(viewer: Any, text: str) -> None:
    """Draw ``text`` on the clock's plane."""
    from .hud import text_object

    viewer[CLOCK_NODE].set_object(text_object(text, _CLOCK_SIZE_M, _CLOCK_FONT_PX))


# ---------------------------------------------------------------------------- processes
def _drain(stream: IO[bytes], log: collections.deque[str]) -> None:
    with contextlib.suppress(Exception):
        for line in iter(stream.readline, b""):
            log.append(line.decode("utf-8", "replace").rstrip())


@contextlib.contextmanager
def _signals_as_keyboard_interrupt(signals: tuple[int, ...]):
    """Within the block, these signals raise KeyboardInterrupt like Ctrl-C (main thread
    only; elsewhere the handlers are left alone)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def interrupt(signum, frame):
        raise KeyboardInterrupt

    previous = {s: signal.signal(s, interrupt) for s in signals}
    try:
        yield
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)


def _start_server(host: str, timeout_s: float) -> tuple[subprocess.Popen, str, str]:
    """Start the Meshcat server that dies with this process; ``(process, zmq_url, web_url)``.
    Its output is read until it has printed both addresses (at most ``timeout_s`` seconds,
    with a 30 s floor for a cold start)."""
    import os
    import queue

    args = [sys.executable, "-u", "-m", "quadmanip.visualization._server", str(os.getpid()), host]
    proc = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    lines: queue.Queue = queue.Queue()

    def read() -> None:
        assert proc.stdout is not None
        for raw in iter(proc.stdout.readline, b""):
            line = raw.decode("utf-8", "replace").strip()
            lines.put(line)
            if line.startswith("web_url="):
                return
        lines.put(None)

    threading.Thread(target=read, daemon=True, name="meshcat-start").start()
    urls: dict[str, str] = {}
    deadline = time.monotonic() + max(30.0, timeout_s)
    try:
        while "web_url" not in urls:
            line = lines.get(timeout=max(0.0, deadline - time.monotonic()))
            if line is None:
                err = proc.stderr.read().decode("utf-8", "replace") if proc.stderr else ""
                raise StateError(
                    f"the Meshcat server exited before it started: {err.strip()[-300:]}"
                )
            key, _, value = line.partition("=")
            if key in ("zmq_url", "web_url"):
                urls[key] = value
    except queue.Empty:
        _stop_process(proc)
        raise StateError(
            f"the Meshcat server did not start within {max(30.0, timeout_s):g} s"
        ) from None
    except BaseException:
        _stop_process(proc)
        raise
    return proc, urls["zmq_url"], urls["web_url"]


def _stop_process(
    proc: subprocess.Popen | None, drains: list[threading.Thread] | None = None, grace_s=3.0
) -> None:
    """Terminate ``proc`` (by its pid), wait, kill if it does not end; close its pipes."""
    if proc is None:
        return
    if proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(timeout=grace_s)
        except subprocess.TimeoutExpired:
            proc.kill()  # SIGKILL cannot be caught: the wait ends (no timeout to raise)
            proc.wait()
    for thread in drains or ():
        thread.join(timeout=1.0)
    for stream in (proc.stdout, proc.stderr, proc.stdin):
        if stream is not None:
            with contextlib.suppress(Exception):
                stream.close()
