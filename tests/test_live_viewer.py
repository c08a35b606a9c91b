"""The live Meshcat viewer as a user meets it: ``quadmanip run ... --meshcat --keep-open``.

* The live URL, screenshotted in headless Chromium while the run streams, shows the vehicle
  near the centre of the frame (it flies far from the world origin, where Meshcat's camera
  looks by default) and the simulated time written at the top of the view, advancing.
* After the run the URL keeps answering HTTP until the command gets SIGINT (Ctrl-C); it then
  exits 0, and the server process (pid printed on screen) is gone.
* The stream is paced: never faster than ``--speed`` times real time (exact sleeps checked
  with a fake clock; the wall/simulated ratio of real runs is printed).
"""

from __future__ import annotations

import base64
import contextlib
import os
import re
import signal
import subprocess
import sys
import threading
import time
import urllib.error
import urllib.request
from pathlib import Path

import numpy as np
import pytest
from chromium import HEIGHT, WIDTH, LiveBrowser, ground_grid_pixels

from quadmanip import QuadManipModel, simulate
from quadmanip.cli import main
from quadmanip.errors import ParameterError
from quadmanip.scenario import load_scenario
from quadmanip.visualization import CENTRED_NODES, LiveViewer, RealTimePacer
from quadmanip.visualization.camera import GRID_NODE, grid_position
from quadmanip.visualization.live import CLOCK_NODE, check_speed
from quadmanip.visualization.meshcat_viewer import grid_height_m

TRAIL_PATH = "/meshcat/trail"
"""Meshcat path of the trail (``meshcat_viewer.TRAIL_NODE`` under the centred scene)."""

# The vehicle starts 2.1 m from the origin and flies further away while the page is watched.
_LIVE_TOML = """
name = "live_view"
duration_s = 30.0
estimate_load = false
pd_world_m = [2.0, -1.0, 1.5]

[initial]
position_world_m = [1.5, -1.5, 1.0]
"""
SECOND_SHOT_S = 5.0
"""The live page is screenshotted once it shows the clock, then this many seconds later (it
shows the first state before the run streams: the clock has moved on by then)."""
HUD_ROWS = HEIGHT // 7
"""Rows at the top of the view that hold the clock text (and Meshcat's Open Controls)."""


def shows_the_clock(img: np.ndarray) -> bool:
    """Black text at the top centre of the view: the page has the quadmanip scene. (The
    band stops short of Meshcat's black "Open Controls" bar at the top right, 245 px wide.)"""
    hud = img[:HUD_ROWS, WIDTH // 4 : WIDTH - 250]
    return int((hud.max(axis=-1) < 60).sum()) > 150


class _Lines:
    """The lines a subprocess writes on stdout, read as they come."""

    def __init__(self, stream) -> None:
        self.lines: list[str] = []
        self.other: _Lines | None = None
        self._cond = threading.Condition()
        self._thread = threading.Thread(target=self._read, args=(stream,), daemon=True)
        self._thread.start()

    def _read(self, stream) -> None:
        for line in stream:
            with self._cond:
                self.lines.append(line.rstrip("\n"))
                self._cond.notify_all()
        with self._cond:
            self.lines.append("<EOF>")
            self._cond.notify_all()

    def wait_for(self, pattern: str, timeout_s: float) -> re.Match:
        deadline = time.monotonic() + timeout_s
        with self._cond:
            while True:
                for line in self.lines:
                    match = re.search(pattern, line)
                    if match:
                        return match
                left = deadline - time.monotonic()
                if left <= 0 or (self.lines and self.lines[-1] == "<EOF>"):
                    other = self.other.text()[-3000:] if self.other is not None else ""
                    pytest.fail(f"no line matching {pattern!r} in {self.lines[-30:]}; {other}")
                self._cond.wait(left)

    def text(self) -> str:
        with self._cond:
            return "\n".join(self.lines)


def _http_status(url: str) -> int | None:
    """HTTP status of ``url`` (no proxy), or ``None`` when nothing answers."""
    opener = urllib.request.build_opener(urllib.request.ProxyHandler({}))
    try:
        with opener.open(url, timeout=5) as reply:
            return reply.status
    except urllib.error.HTTPError as exc:
        return exc.code
    except (urllib.error.URLError, ConnectionError, TimeoutError):
        return None


def _http_status_within(url: str, want: int | None, seconds: float = 120.0) -> int | None:
    """``_http_status(url)`` once it is ``want``, asked again until ``seconds`` have passed (a
    loaded machine can keep the server from answering within one request's timeout); the last
    status otherwise."""
    deadline = time.monotonic() + seconds
    status = _http_status(url)
    while status != want and time.monotonic() < deadline:
        time.sleep(0.5)
        status = _http_status(url)
    return status


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    with contextlib.suppress(OSError):
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
        return state != "Z"
    return True


def shows_the_scene(img: np.ndarray) -> bool:
    """The page has received the quadmanip scene: the clock and some of the vehicle (the
    browser gets the meshes after the camera and the clock)."""
    return shows_the_clock(img) and int(vehicle_mask(img).sum()) > 0.002 * WIDTH * HEIGHT


def vehicle_mask(img: np.ndarray) -> np.ndarray:
    """The vehicle's pixels in a live picture, by colour: its dark body and frame, and its
    light grey rotors (the sky behind is blue, the grid mid grey); the clock rows excluded."""
    r, g, b = img[..., 0], img[..., 1], img[..., 2]
    dark = img.max(axis=-1) < 50
    # light grey, not the page's pure white (a margin the canvas has not yet filled)
    neutral_light = ((img.min(axis=-1) > 150) & (img.min(axis=-1) < 250) & (abs(r - g) < 15)
                     & (abs(g - b) < 15))
    mask = dark | neutral_light
    mask[:HUD_ROWS] = False
    return mask


@pytest.fixture(scope="module")
def live_run(tmp_path_factory):
    """``quadmanip run live.toml --meshcat --keep-open --speed 1`` as a subprocess, with the
    live page screenshotted while it streams; yields what was seen, stops it at the end."""
    folder = tmp_path_factory.mktemp("live")
    scenario = folder / "live.toml"
    scenario.write_text(_LIVE_TOML)
    cmd = [
        sys.executable,
        "-m",
        "quadmanip",
        "run",
        str(scenario),
        "--out",
        str(folder / "out"),
        "--meshcat",
        "--keep-open",
        "--speed",
        "1",
        "--no-progress",
        "--no-animation",
    ]
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    proc = subprocess.Popen(
        cmd,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
        start_new_session=True,  # SIGINT below goes to the command alone, as Ctrl-C would
        # as in a terminal: SIGINT raises KeyboardInterrupt (a suite started in the background,
        # e.g. `nohup ... &`, passes SIGINT on ignored, and Python keeps an ignored SIGINT)
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    out, err = _Lines(proc.stdout), _Lines(proc.stderr)
    out.other = err  # failures show stderr too
    try:
        url = out.wait_for(r"^Meshcat: (http://127\.0\.0\.1:\d+/static/)", 60.0).group(1)
        with LiveBrowser(folder) as browser:
            shots = browser.capture_when(url, shows_the_scene, SECOND_SHOT_S)
        yield {"proc": proc, "out": out, "err": err, "url": url, "shots": shots}
    finally:
        if proc.poll() is None:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
        for stream in (proc.stdout, proc.stderr):
            with contextlib.suppress(Exception):
                stream.close()


def test_live_page_shows_the_vehicle_at_the_centre_mid_run(live_run):
    for k, shot in enumerate(live_run["shots"]):
        mask = vehicle_mask(shot)
        rows, cols = np.nonzero(mask)
        share = mask.sum() / (WIDTH * HEIGHT)
        assert share > 0.01, f"picture {k}: the vehicle covers only {100 * share:.2f} %"
        dx, dy = (cols.mean() - WIDTH / 2) / WIDTH, (rows.mean() - HEIGHT / 2) / HEIGHT
        central = mask[HEIGHT // 4 : 3 * HEIGHT // 4, WIDTH // 4 : 3 * WIDTH // 4].sum()
        print(
            f"live picture {k}: vehicle share {100 * share:.2f} %, centroid offset "
            f"({100 * dx:+.1f} %, {100 * dy:+.1f} %), {100 * central / mask.sum():.1f} % central"
        )
        assert abs(dx) < 0.125 and abs(dy) < 0.125, (dx, dy)
        assert central > 0.9 * mask.sum()


def grid_under(img: np.ndarray, mask: np.ndarray) -> int:
    """Grid pixels in the rows under the vehicle's ``mask`` (from its 99th percentile row,
    so that a stray pixel does not count as the vehicle, down to the bottom)."""
    rows, _ = np.nonzero(mask)
    return int(ground_grid_pixels(img)[int(np.percentile(rows, 99)) + 3 :].sum())


def test_live_page_draws_the_ground_under_the_vehicle(live_run):
    """The grid lies on the ground under the vehicle (1.2 m and more below it here, 2 m from
    the world origin), seen in the rows below it, not as a band near the horizon."""
    for k, shot in enumerate(live_run["shots"]):
        count = grid_under(shot, vehicle_mask(shot))
        print(f"live picture {k}: {count} grid pixels under the vehicle")
        assert count > 100, f"picture {k}: no ground grid under the vehicle ({count} pixels)"


def test_live_page_writes_the_simulated_time(live_run):
    """Black text at the top centre of the view (the clock), changing as the run goes on."""
    assert all(shows_the_clock(s) for s in live_run["shots"]), "no clock text at the top"
    first, second = (s[:HUD_ROWS, WIDTH // 4 : 3 * WIDTH // 4] for s in live_run["shots"])
    assert (np.abs(first - second).sum(axis=-1) > 150).sum() > 30, "the clock did not change"


def test_keep_open_serves_until_sigint_then_stops_the_server(live_run):
    proc, out, url = live_run["proc"], live_run["out"], live_run["url"]
    served = out.wait_for(r"still running at (\S+) \(pid (\d+)\); press Ctrl-C to stop it", 600.0)
    assert served.group(1) == url
    pid = int(served.group(2))
    pace = out.wait_for(r"wall/sim = ([0-9.]+)\)", 60.0)
    print(f"live run: wall/sim = {pace.group(1)} at --speed 1")
    assert float(pace.group(1)) >= 0.98, "the stream ran faster than real time"
    for _ in range(3):  # the command is done and waits: the page still answers
        assert proc.poll() is None, "the command returned instead of keeping the server open"
        assert _http_status_within(url, 200) == 200
        assert _alive(pid)
        time.sleep(0.5)
    proc.send_signal(signal.SIGINT)
    assert proc.wait(timeout=300) == 0, live_run["err"].text()[-2000:]
    out.wait_for(r"^Meshcat server stopped\.$", 60.0)
    assert "Traceback" not in live_run["err"].text()
    assert not _alive(pid), f"the Meshcat server (pid {pid}) outlived the command"
    assert _http_status_within(url, None) is None, "the Meshcat port still answers"


# ------------------------------------------------------------------ pacing and the clock
class _FakeClock:
    def __init__(self) -> None:
        self.now = 100.0
        self.sleeps: list[float] = []

    def __call__(self) -> float:
        return self.now

    def sleep(self, seconds: float) -> None:
        self.sleeps.append(seconds)
        self.now += seconds


@pytest.mark.parametrize("speed", [1.0, 2.5])
def test_pacer_waits_until_each_sample_is_due(speed):
    clock = _FakeClock()
    pacer = RealTimePacer(speed, clock=clock, sleep=clock.sleep)
    pacer.wait(5.0)  # the first sample fixes the origin: no wait
    assert clock.sleeps == []
    clock.now += 0.01  # the simulation took 10 ms for the next 0.1 s
    pacer.wait(5.1)
    assert clock.sleeps == [pytest.approx(0.1 / speed - 0.01)]
    clock.now += 1.0  # late (the simulation was slow): no wait
    pacer.wait(5.2)
    assert len(clock.sleeps) == 1
    pacer.wait(6.0 + 1.0 * speed)  # due at origin + (t - 5) / speed
    assert clock.now == pytest.approx(100.0 + (1.0 + 1.0 * speed) / speed)
    assert pacer.wall_per_sim == pytest.approx(1.0 / speed)


@pytest.mark.parametrize("bad", [0.0, -1.0, float("nan"), float("inf"), "fast", None, True])
def test_bad_speeds_are_refused(bad):
    with pytest.raises(ParameterError, match=r"speed .* is not accepted: the playback speed"):
        check_speed(bad)


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--meshcat", "--speed", "0"], "--speed 0 is not accepted: the playback speed"),
        (["--meshcat", "--speed", "nan"], "--speed nan is not accepted: the playback speed"),
        (["--speed", "2"], "--speed needs --meshcat"),
        (["--keep-open"], "--keep-open needs --meshcat"),
    ],
)
def test_cli_refuses_bad_viewer_options_in_one_line(tmp_path, capsys, argv, message):
    code = main(["run", "paper", "--out", str(tmp_path / "out"), "--no-progress", *argv])
    err = capsys.readouterr().err
    assert code == 2 and message in err and len(err.strip().splitlines()) == 1, err
    assert not (tmp_path / "out").exists()


def _server_commands(viewer: LiveViewer) -> list[dict]:
    """The commands the Meshcat server holds (its scene, as it sends it to a new browser)."""
    import umsgpack

    page = viewer.visualizer.viewer.static_html()
    blobs = re.findall(r"data:application/octet-binary;base64,([A-Za-z0-9+/=]+)", page)
    return [umsgpack.unpackb(base64.b64decode(b)) for b in blobs]


def test_live_viewer_paces_centres_and_writes_the_time(tmp_path):
    """A short run streamed through ``on_sample`` at 4x: the server ends with the scene
    centred on the final base position and the clock reading the final time; the stream
    took at least a quarter of the simulated time."""
    path = tmp_path / "short.toml"
    path.write_text('name = "short"\nduration_s = 1.0\nestimate_load = false\n')
    scenario = load_scenario(path)
    with LiveViewer(QuadManipModel.from_params(), speed=4.0) as viewer:
        result = simulate(scenario, on_sample=viewer.on_sample)
        viewer.on_sample(result.final_t_s, result.final_q)  # as the command does
        assert viewer.flush(), "the last frame was not sent"
        commands = _server_commands(viewer)
        ratio = viewer.pacer.wall_per_sim
    print(f"in-process stream at 4x: wall/sim = {ratio:.3f} (0.25 when the pace is kept)")
    assert ratio >= 0.25 * 0.98
    for node in CENTRED_NODES:
        (tf,) = [c for c in commands if c["type"] == "set_transform" and c["path"] == node]
        shift = np.array(tf["matrix"]).reshape(4, 4).T[:3, 3]
        expected = -result.final_q[:3]
        if node == GRID_NODE:  # on the ground (the take-off height) under the vehicle
            expected = grid_position(result.final_q[:3], grid_height_m(viewer.model))
        np.testing.assert_allclose(shift, expected, atol=1e-12)
    (clock,) = [c for c in commands if c["type"] == "set_object" and c["path"] == CLOCK_NODE]
    (texture,) = clock["object"]["textures"]
    assert texture["type"] == "_text" and texture["text"] == f"t = {result.final_t_s:.1f} s"
    # The trail: the base path shown so far, from the start, through recorded positions.
    (trail,) = [c for c in commands if c["type"] == "set_object" and c["path"] == TRAIL_PATH]
    position = trail["object"]["geometries"][0]["data"]["attributes"]["position"]
    points = np.frombuffer(position["array"].data, dtype=np.float32).reshape(-1, 3)
    assert len(points) >= 2  # how many: the frames the viewer showed (it may drop some)
    np.testing.assert_allclose(points[0], result.q[0, :3], atol=1e-6)
    # Recorded states are the step starts (t < duration); the command adds the final state.
    recorded = np.vstack([result.q[:, :3], result.final_q[None, :3]])
    gaps = np.min(np.linalg.norm(points[:, None, :] - recorded[None, :, :], axis=2), axis=1)
    assert gaps.max() < 1e-6, gaps.max()


def test_the_live_page_shows_the_first_state_before_any_sample(tmp_path):
    """``start(q0, t_s=0.0)`` (what ``quadmanip run --meshcat`` does before it prints the URL)
    sets the scene before the page is offered: the server holds the scene centred on q0, the
    vehicle not hidden, the clock at 0.0 s and the grid on the ground under the vehicle (here
    2.1 m from the world origin, 1 m up); a browser opening the page, while no sample is ever
    sent, shows the vehicle large at the centre, the clock, and the ground under it."""
    model = QuadManipModel.from_params()
    p0 = np.array([1.5, -1.5, 1.0])
    q0 = model.configuration(p0, (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    viewer = LiveViewer(model, ground_height_m=-0.3)
    try:
        viewer.start(q0, t_s=0.0)
        commands = _server_commands(viewer)
        with LiveBrowser(tmp_path) as browser:
            shots = browser.capture_when(viewer.url, shows_the_scene, 0.5, timeout_s=60.0)
    finally:
        viewer.close()
    transforms = {c["path"]: np.array(c["matrix"]).reshape(4, 4).T[:3, 3]
                  for c in commands if c["type"] == "set_transform"}  # fmt: skip
    np.testing.assert_allclose(transforms["/meshcat"], -p0, atol=1e-12)
    np.testing.assert_allclose(transforms[GRID_NODE], [0.0, 0.0, -1.3], atol=1e-12)
    (grid,) = [c for c in commands if c["type"] == "set_object" and c["path"] == GRID_NODE]
    assert grid["object"]["object"]["type"] == "LineSegments"
    shown = [c["value"] for c in commands if c["type"] == "set_property"
             and c["path"] == "/meshcat/quadmanip" and c["property"] == "visible"]  # fmt: skip
    assert False not in shown, shown  # the vehicle is not hidden until a sample comes
    (clock,) = [c for c in commands if c["type"] == "set_object" and c["path"] == CLOCK_NODE]
    assert clock["object"]["textures"][0]["text"] == "t = 0.0 s"
    for k, shot in enumerate(shots):
        mask = vehicle_mask(shot)
        rows, cols = np.nonzero(mask)
        dx, dy = (cols.mean() - WIDTH / 2) / WIDTH, (rows.mean() - HEIGHT / 2) / HEIGHT
        assert mask.sum() > 0.01 * WIDTH * HEIGHT and abs(dx) < 0.125 and abs(dy) < 0.125
        assert grid_under(shot, mask) > 100, f"picture {k}: no ground under the vehicle"


def test_a_viewer_that_stops_answering_drops_frames_and_never_ends_the_run(tmp_path):
    """The Meshcat server is frozen (SIGSTOP) before a run streams to it: every frame times
    out, yet the run completes with all its samples, and the report says how many frames
    were not shown. Once the server answers again (SIGCONT), the same viewer shows the final
    state and its clock: a timed-out request did not lock the connection."""
    path = tmp_path / "short.toml"
    path.write_text('name = "short"\nduration_s = 1.0\nestimate_load = false\n')
    scenario = load_scenario(path)
    with LiveViewer(QuadManipModel.from_params(), timeout_s=0.5, speed=None) as viewer:
        os.kill(viewer.pid, signal.SIGSTOP)
        try:
            result = simulate(scenario, on_sample=viewer.on_sample, sample_period_s=0.05)
            viewer.on_sample(result.final_t_s, result.final_q)
            viewer.flush(timeout_s=120.0)  # whatever the sender still holds has timed out
        finally:
            os.kill(viewer.pid, signal.SIGCONT)
        report = viewer.pace_report()
        assert result.diagnostic is None and result.final_t_s == pytest.approx(1.0)
        assert result.n_samples == scenario.n_samples
        assert viewer.frames_submitted == 21  # t = 0, 0.05, ..., 0.95, and the final state
        assert viewer.frames_shown == 0
        assert viewer.frames_dropped + viewer.frames_failed == 21
        assert viewer.frames_failed >= 1 and viewer.last_error.startswith("Again"), report
        assert "21 of 21 frames not shown" in report and "the run itself is complete" in report
        viewer.display(result.final_q, t_s=result.final_t_s)  # answers again: no exception
        commands = _server_commands(viewer)
    (clock,) = [c for c in commands if c["type"] == "set_object" and c["path"] == CLOCK_NODE]
    assert clock["object"]["textures"][0]["text"] == f"t = {result.final_t_s:.1f} s"


@pytest.mark.parametrize("path", ["engine", "loop"])
def test_the_real_time_factor_leaves_out_the_viewers_pacing(tmp_path, path):
    """Time spent in ``on_sample`` (a live viewer's pacing sleeps) is not the simulation's:
    a callback that sleeps 0.4 s per sample leaves wall_time_s and real_time_factor those of
    the simulation alone (on the engine, and on a closed loop of one's own)."""
    from quadmanip.simulation import build_closed_loop

    slept = [0.0]

    def pacing(t_s, q):
        start = time.perf_counter()
        time.sleep(0.4)
        slept[0] += time.perf_counter() - start

    path_toml = tmp_path / "short.toml"
    path_toml.write_text('name = "short"\nduration_s = 0.5\nestimate_load = false\n')
    scenario = load_scenario(path_toml)
    loop = build_closed_loop(scenario) if path == "loop" else None
    start = time.perf_counter()
    result = simulate(scenario, loop=loop, on_sample=pacing, sample_period_s=0.1)
    outside = time.perf_counter() - start
    assert slept[0] >= 5 * 0.4  # 5 samples
    assert 0.0 < result.wall_time_s <= outside - slept[0]
    assert result.metrics()["real_time_factor"] == pytest.approx(0.5 / result.wall_time_s)
