"""Render the animation pages in headless Chromium and check the pictures a user sees.

How the time is set: the page reads its URL fragment, ``page.html#t=<seconds>`` pauses the
Meshcat animation at that clip time (``viewer.animator.seek``). Each picture is one
Chromium run on ``file:///.../page.html#t=...`` with a new empty profile, software WebGL
(SwiftShader), networking disabled and a virtual time budget, so it is reproducible.

Where the vehicle is: the same page with the robot hidden (a copy of the page that hides
``/meshcat/quadmanip`` after loading) gives the bare scene; the pixels that differ are the
vehicle's.

* The real output of ``quadmanip run paper`` (run once for this module), stepped through
  ``#t=0``, ``#t=20``, ``#t=40`` in one Chromium over the DevTools protocol: the vehicle fills
  a clear share of the frame and sits in its central half at each time; the player bar
  (play/pause, time slider, simulated time) is visible on load and reads the time.
* A made-up hover clip: the vehicle's colours, the arm below the body, two clip times give
  different pictures, and the picture at clip time t is that of a static page of q(t).
"""

from __future__ import annotations

import re
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pytest
from chromium import HEIGHT, WIDTH, LiveBrowser, ground_grid_pixels, screenshot

from quadmanip import QuadManipModel, quaternion
from quadmanip.visualization import animation_html, static_scene_html

FPS = 30.0
T_LATER_S = 1.0
PAPER_TIMES_S = (0.0, 20.0, 40.0)
PLAYER_BAR_PX = 56
"""Height [px] of the bottom strip holding the player bar."""
MIN_SHARE = 0.02
"""Least share of the frame's pixels the vehicle must cover."""

_HIDE_ROBOT = (
    '<script>viewer.set_property(["meshcat", "quadmanip"], "visible", false);'
    "viewer.set_dirty();</script>\n</body>"
)


def robot_hidden_copy(page: Path, out: Path) -> Path:
    """A copy of ``page`` that hides the robot once the scene is loaded."""
    text = page.read_text(encoding="utf-8")
    assert text.count("</body>") == 1
    out.write_text(text.replace("</body>", _HIDE_ROBOT), encoding="utf-8")
    return out


def changed(a: np.ndarray, b: np.ndarray, threshold: int = 60) -> np.ndarray:
    """Pixels whose RGB values differ by more than ``threshold`` (sum of |Δ|)."""
    return np.abs(a - b).sum(axis=-1) > threshold


def vehicle_figures(mask: np.ndarray) -> dict[str, float]:
    """Share of the frame the vehicle covers, its centroid's offset from the frame centre
    (fractions of width and height) and the share of its pixels in the central half (the
    middle half of the width times the middle half of the height)."""
    rows, cols = np.nonzero(mask)
    central = mask[HEIGHT // 4 : 3 * HEIGHT // 4, WIDTH // 4 : 3 * WIDTH // 4].sum()
    return {
        "share": float(mask.sum()) / (WIDTH * HEIGHT),
        "dx": (cols.mean() - WIDTH / 2) / WIDTH if cols.size else float("nan"),
        "dy": (rows.mean() - HEIGHT / 2) / HEIGHT if rows.size else float("nan"),
        "central": float(central) / max(int(mask.sum()), 1),
    }


def shoot(jobs: dict[str, tuple[Path, str]], folder: Path) -> dict[str, np.ndarray]:
    """Screenshots of ``{key: (page, fragment)}``, two Chromium runs at a time."""
    with ThreadPoolExecutor(max_workers=2) as pool:
        futures = {
            key: pool.submit(screenshot, page, frag, folder / f"{key}.png")
            for key, (page, frag) in jobs.items()
        }
        return {key: f.result() for key, f in futures.items()}


# ------------------------------------------------------------------ the real paper output
@pytest.fixture(scope="module")
def paper_page(tmp_path_factory) -> Path:
    """``animation.html`` of ``quadmanip run paper`` (run as a user runs it)."""
    out = tmp_path_factory.mktemp("paper_run") / "paper"
    proc = subprocess.run(
        [sys.executable, "-m", "quadmanip", "run", "paper", "--out", str(out), "--no-progress"],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    page = out / "animation.html"
    assert page.is_file(), sorted(p.name for p in out.iterdir())
    return page


_PLAYER_PROBE = (
    "['quadmanip-clock', 'quadmanip-play', 'quadmanip-slider'].map(function (id) {"
    " var e = document.getElementById(id); return e === null ? null :"
    " (id === 'quadmanip-slider' ? e.value : e.textContent); })"
)


@pytest.fixture(scope="module")
def paper_views(paper_page, tmp_path_factory) -> dict[str, tuple[np.ndarray, list]]:
    """Screenshots and player texts (clock, button, slider value) of the paper page and of
    its robot-hidden copy: playing 1 s after load, then at ``#t=0``, ``#t=20``, ``#t=40``
    (one Chromium per page, the two in parallel)."""
    folder = tmp_path_factory.mktemp("paper_pictures")
    hidden = robot_hidden_copy(paper_page, folder / "hidden.html")
    fragments = [f"#t={t:g}" for t in PAPER_TIMES_S]

    def views(page: Path):
        with LiveBrowser(folder) as browser:
            return browser.step_fragments(page, fragments, _PLAYER_PROBE)

    with ThreadPoolExecutor(max_workers=2) as pool:
        shown, bare = pool.submit(views, paper_page), pool.submit(views, hidden)
        shown, bare = shown.result(), bare.result()
    out = {"playing": shown[0], "hidden_playing": bare[0]}
    for t, view, bare_view in zip(PAPER_TIMES_S, shown[1:], bare[1:], strict=True):
        out[f"t{t:g}"], out[f"hidden_t{t:g}"] = view, bare_view
    return out


@pytest.fixture(scope="module")
def paper_pictures(paper_views) -> dict[str, np.ndarray]:
    return {key: pixels for key, (pixels, _) in paper_views.items()}


@pytest.mark.parametrize("t_s", PAPER_TIMES_S)
def test_paper_animation_keeps_the_vehicle_large_and_central(paper_pictures, t_s):
    shown, hidden = paper_pictures[f"t{t_s:g}"], paper_pictures[f"hidden_t{t_s:g}"]
    mask = changed(shown, hidden)
    fig = vehicle_figures(mask)
    print(
        f"t = {t_s:g} s: vehicle share {100 * fig['share']:.2f} % of the frame, centroid "
        f"offset ({100 * fig['dx']:+.1f} %, {100 * fig['dy']:+.1f} %) of (width, height), "
        f"{100 * fig['central']:.1f} % of its pixels in the central half"
    )
    assert fig["share"] > MIN_SHARE, f"the vehicle covers only {100 * fig['share']:.2f} %"
    assert abs(fig["dx"]) < 0.125 and abs(fig["dy"]) < 0.125, fig
    assert fig["central"] > 0.9, fig
    rows, cols = np.nonzero(mask)
    assert rows.min() > 0 and cols.min() > 0 and cols.max() < WIDTH - 1, "vehicle cut off"


def grid_under_the_vehicle(shown: np.ndarray, hidden: np.ndarray) -> int:
    """Grid pixels of the bare scene ``hidden`` in the band under the vehicle: the rows from
    its lowest pixel in ``shown`` down to the player bar. (Meshcat's own grid, drawn as a band
    near the horizon in these views, has none there.)"""
    rows, _ = np.nonzero(changed(shown, hidden))
    return int(ground_grid_pixels(hidden)[rows.max() + 3 : HEIGHT - PLAYER_BAR_PX - 4].sum())


@pytest.mark.parametrize("t_s", PAPER_TIMES_S)
def test_paper_animation_draws_the_ground_under_the_vehicle(paper_pictures, t_s):
    """The ground grid is seen under the vehicle (it lies at the take-off height, under the
    feet at t = 0), not only as a band near the horizon."""
    shown, hidden = paper_pictures[f"t{t_s:g}"], paper_pictures[f"hidden_t{t_s:g}"]
    count = grid_under_the_vehicle(shown, hidden)
    print(f"t = {t_s:g} s: {count} grid pixels under the vehicle")
    assert count > 100, f"no ground grid under the vehicle at t = {t_s:g} s ({count} pixels)"


def test_paper_animation_frames_differ_with_time(paper_pictures):
    """The pictures at 0, 20 and 40 s are different instants (the arm moves at 15-25 s)."""
    for a, b in (("t0", "t20"), ("t20", "t40")):
        assert changed(paper_pictures[a], paper_pictures[b]).sum() > 1000, (a, b)


def test_paper_animation_shows_its_player_bar_on_load(paper_pictures):
    bar = paper_pictures["playing"][HEIGHT - PLAYER_BAR_PX :]
    light = (bar.min(axis=-1) > 190).mean()
    assert light > 0.5, f"no light player bar at the bottom of the page ({light:.2f} light)"
    dark_text = (bar.max(axis=-1) < 90).sum()
    assert dark_text > 200, "no button label or time written in the player bar"


def test_paper_animation_player_reads_the_time(paper_views):
    """Playing after load, the player offers pause and its clock runs; paused by ``#t=T``
    it offers play, its slider is at T and its clock reads the simulated time T."""
    clock, button, _ = paper_views["playing"][1]
    assert button == "\u275a\u275a pause", button
    running = re.fullmatch(r"t = ([0-9.]+) s", clock)
    assert running and float(running.group(1)) > 0.0, clock
    for t in PAPER_TIMES_S:
        clock, button, slider = paper_views[f"t{t:g}"][1]
        shown = min(t, 39.967)  # the last frame of the 30 fps clip is at 39.967 s
        assert clock == f"t = {shown:.2f} s" and button == "\u25b6 play", (t, clock, button)
        assert abs(float(slider) - t) < 0.04, (t, slider)


_PLAYBACK_PROBE = (
    "new Promise(function (r) { var a = viewer.animator.time, w = performance.now();"
    " setTimeout(function () { r([viewer.animator.time - a, (performance.now() - w) / 1000,"
    " viewer.animator.duration, viewer.animator.playing]); }, 3000); })"
)


def test_paper_animation_plays_at_the_recorded_pace(paper_page, tmp_path):
    """Playing, the page advances one second of the run per second of wall time (its clip
    time is the recorded time: frame k at t0 + k / fps), and the clip lasts the run's 40 s
    (to its last 30 fps frame)."""
    with LiveBrowser(tmp_path) as browser:
        ((_, (advanced, wall, duration, playing)),) = browser.step_fragments(
            paper_page, [], _PLAYBACK_PROBE
        )
    print(f"playing: {advanced:.3f} s of the run in {wall:.3f} s of wall time")
    assert playing and abs(duration - 39.9667) < 1e-3, (playing, duration)
    assert 0.85 < advanced / wall < 1.15, (advanced, wall)


_STOPPED_TOML = """
base = "paper"
name = "knocked_over"
duration_s = 4.0
estimate_load = false
arm_targets = []

[initial]
position_world_m = [0.0, 0.0, 1.0]

[[disturbances]]  # 30 N on the end effector for 0.5 s: tilted past 90 deg at 1.168 s
frame = "end_effector"
point_local_m = [0.0, 0.0, 0.0]
force_world_N = [30.0, 0.0, 0.0]
start_s = 1.0
duration_s = 0.5
"""

_NOTE_PROBE = (
    "(function () { var e = document.getElementById('quadmanip-note'); return e === null ?"
    " null : [e.textContent, getComputedStyle(e).color, e.offsetWidth, e.scrollWidth,"
    " e.clientWidth, viewer.animator.duration]; })()"
)


def test_a_stopped_runs_animation_says_when_and_why_it_stopped(tmp_path):
    """``quadmanip run`` of a run knocked over at 1.168 s: its page's player bar says, in
    dark red and in full, when and why the run stopped; the clip ends there."""
    scenario = tmp_path / "knocked_over.toml"
    scenario.write_text(_STOPPED_TOML)
    out = tmp_path / "out"
    proc = subprocess.run(
        [sys.executable, "-m", "quadmanip", "run", str(scenario), "--out", str(out),
         "--no-progress", "--no-figures"],
        capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert proc.returncode != 0 and "diverged at t = 1.168 s" in proc.stderr + proc.stdout
    with LiveBrowser(tmp_path) as browser:
        ((picture, probe),) = browser.step_fragments(out / "animation.html", [], _NOTE_PROBE)
    assert probe is not None, "no note in the player bar"
    text, colour, width, scroll, client, duration = probe
    assert text == "■ stopped at t = 1.168 s: tilt 90.08 deg > max_tilt_deg = 90", text
    assert colour == "rgb(176, 0, 0)" and width > 0 and scroll <= client + 1, probe
    assert abs(duration - 1.1667) < 1e-3  # the last 30 fps frame before the stop
    bar = picture[HEIGHT - PLAYER_BAR_PX :]
    red = (bar[..., 0] > 130) & (bar[..., 1] < 70) & (bar[..., 2] < 70)
    assert red.sum() > 300, f"no red note drawn in the player bar ({red.sum()} pixels)"


# ------------------------------------------------------------------ a made-up hover clip
def hover_series(model: QuadManipModel):
    """Hover at 1 m while the arm swings out (2 s on the frame grid)."""
    t = np.arange(int(2.0 * FPS) + 1) / FPS
    q = np.array(
        [
            model.configuration(
                (0.0, 0.0, 1.0),
                quaternion.from_axis_angle(np.array([0.0, 0.0, 1.0]), 0.1 * tk),
                (0.4 * tk, 1.3 * np.sin(0.5 * np.pi * tk), 0.6 * tk),
            )
            for tk in t
        ]
    )
    return t, q


@pytest.fixture(scope="module")
def pictures(tmp_path_factory) -> dict[str, np.ndarray]:
    folder = tmp_path_factory.mktemp("browser")
    model = QuadManipModel.from_params()
    t, q = hover_series(model)
    later = int(round(T_LATER_S * FPS))
    pages = {  # the default camera: following the vehicle
        "animation": animation_html(model, t, q, FPS, trail=False),
        "hidden": animation_html(model, t, q, FPS, trail=False, show_robot=False),
        "static_later": static_scene_html(model, q[later]),
    }
    paths = {}
    for name, html in pages.items():
        paths[name] = folder / f"{name}.html"
        paths[name].write_text(html, encoding="utf-8")
    jobs = {
        "t0": (paths["animation"], "#t=0"),
        "hidden_t0": (paths["hidden"], "#t=0"),
        "later": (paths["animation"], f"#t={T_LATER_S}"),
        "static_later": (paths["static_later"], ""),
    }
    return shoot(jobs, folder)


def vehicle_colours(img: np.ndarray, where: np.ndarray) -> dict[str, int]:
    """Pixel counts, within ``where``, of the vehicle's colours: dark body (hector mesh),
    orange arm links, blue load sphere."""
    r, g, b = img[..., 0], img[..., 1], img[..., 2]
    return {
        "body": int(np.sum(where & (img.max(axis=-1) < 50))),
        "arm": int(np.sum(where & (r > 150) & (g > 60) & (g < 170) & (b < 90))),
        "load": int(np.sum(where & (b > 120) & (b > 3.5 * r) & (g < 0.6 * b))),
    }


def test_vehicle_is_visible_at_the_centre(pictures):
    shown, hidden = pictures["t0"], pictures["hidden_t0"]
    mask = changed(shown, hidden)
    assert mask.sum() > 3000, f"only {mask.sum()} pixels differ from the scene without the robot"
    rows, cols = np.nonzero(mask)
    centre = np.array([HEIGHT / 2, WIDTH / 2])
    assert np.linalg.norm([rows.mean(), cols.mean()] - centre) < 100, "vehicle not centred"
    # Its span is about 0.45 m in a view about 1.2 m high: not a dot, not the whole view.
    assert 60 < cols.max() - cols.min() < 0.8 * WIDTH
    colours, background = vehicle_colours(shown, mask), vehicle_colours(hidden, mask)
    assert colours["body"] > 500 and colours["arm"] > 40 and colours["load"] > 20, colours
    assert background == {"body": 0, "arm": 0, "load": 0}, background
    # The arm and its load hang below the body (image rows grow downwards).
    body_rows = np.nonzero(mask & (shown.max(axis=-1) < 50))[0]
    r, g, b = shown[..., 0], shown[..., 1], shown[..., 2]
    load_rows = np.nonzero(mask & (b > 120) & (b > 3.5 * r) & (g < 0.6 * b))[0]
    assert np.median(load_rows) > np.median(body_rows) + 20, "the load is not below the body"


def test_ground_grid_under_a_hovering_vehicle(pictures):
    """Hovering 1 m up, the grid lies 1.18 m under the vehicle: seen below it, down to the
    bottom of the view, and over the whole lower half (a ground to read the height on)."""
    count = grid_under_the_vehicle(pictures["t0"], pictures["hidden_t0"])
    lower = ground_grid_pixels(pictures["hidden_t0"])[HEIGHT // 2 : HEIGHT - PLAYER_BAR_PX]
    print(f"hover: {count} grid pixels under the vehicle, {lower.sum()} in the lower half")
    assert count > 100 and lower.sum() > 2000, (count, lower.sum())


def test_two_clip_times_give_different_pictures(pictures):
    moved = changed(pictures["t0"], pictures["later"]).sum()
    assert moved > 500, f"the arm swing changed only {moved} pixels"


def test_picture_at_a_clip_time_is_the_configuration_at_that_time(pictures):
    """``#t=1.0`` shows q(1.0): the animated page matches a static page of q(1.0)."""
    later, static = pictures["later"][:-PLAYER_BAR_PX], pictures["static_later"][:-PLAYER_BAR_PX]
    first = pictures["t0"][:-PLAYER_BAR_PX]
    same = changed(later, static).sum()
    moved = changed(first, later).sum()
    assert same < 0.05 * moved, f"{same} pixels differ from q({T_LATER_S}) (moved: {moved})"
    assert changed(first, static).sum() > 0.5 * moved
