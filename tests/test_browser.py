"""Render the animation page in headless Chromium and check the pictures.

How the time is set: the page reads its URL fragment, ``page.html#t=<seconds>`` pauses the
Meshcat animation at that clip time (``viewer.animator.seek``). Each picture is one
Chromium run on ``file:///.../page.html#t=...`` with a new empty profile, software WebGL
(SwiftShader), networking disabled and a virtual time budget, so it is reproducible.

Checks: the vehicle is in the picture (its dark body, orange arm and blue load appear near
the centre, compared with the same page with the robot hidden); two clip times give
different pictures; the picture at clip time t equals that of a static page of q(t).
Chromium must be installed (CI runs .ci/install_chromium.sh): its absence is a failure.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import signal
import subprocess
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from quadmanip import QuadManipModel, quaternion
from quadmanip.visualization import CameraView, animation_html, static_scene_html

WIDTH, HEIGHT = 900, 650
FPS = 30.0
T_LATER_S = 1.0
TIMEOUT_S = 120.0


def chromium_executable() -> str:
    """The Chromium to use: ``$QUADMANIP_CHROMIUM``, else ``chromium`` on the PATH."""
    path = os.environ.get("QUADMANIP_CHROMIUM") or shutil.which("chromium") or "/usr/bin/chromium"
    if not (Path(path).is_file() and os.access(path, os.X_OK)):
        pytest.fail(
            f"headless Chromium is required for this test and {path!r} is not an executable: "
            "run .ci/install_chromium.sh (installs Debian's `chromium` with apt-get), "
            "or set QUADMANIP_CHROMIUM to a Chromium executable"
        )
    return path


def screenshot(page: Path, fragment: str, out: Path) -> np.ndarray:
    """Render ``page`` (with URL ``fragment``) to ``out``; returns its RGB pixels."""
    profile = out.with_suffix(".profile")
    profile.mkdir()
    cmd = [
        chromium_executable(),
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--use-angle=swiftshader",
        "--enable-unsafe-swiftshader",
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
        "--no-first-run",
        "--proxy-server=127.0.0.1:9",  # nothing but file:// can load
        f"--user-data-dir={profile}",
        f"--window-size={WIDTH},{HEIGHT}",
        "--virtual-time-budget=5000",
        f"--screenshot={out}",
        page.resolve().as_uri() + fragment,
    ]
    proc = subprocess.Popen(
        cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, start_new_session=True
    )
    try:
        _, err = proc.communicate(timeout=TIMEOUT_S)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.communicate()
        pytest.fail(f"chromium did not finish within {TIMEOUT_S} s rendering {page.name}")
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)  # helpers left in its process group
        shutil.rmtree(profile, ignore_errors=True)
    if proc.returncode != 0 or not out.exists():
        pytest.fail(f"chromium failed ({proc.returncode}) on {page.name}: {err.decode()[-2000:]}")
    pixels = np.asarray(Image.open(out).convert("RGB"), dtype=int)
    assert pixels.shape == (HEIGHT, WIDTH, 3)
    return pixels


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
    camera = CameraView.framing(q[:, model.layout.base_position])
    later = int(round(T_LATER_S * FPS))
    pages = {
        "animation": animation_html(model, t, q, FPS, trail=False, camera=camera),
        "hidden": animation_html(model, t, q, FPS, trail=False, camera=camera, show_robot=False),
        "static_later": static_scene_html(model, q[later], camera=camera),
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
    with ThreadPoolExecutor(max_workers=2) as pool:
        futures = {
            key: pool.submit(screenshot, page, frag, folder / f"{key}.png")
            for key, (page, frag) in jobs.items()
        }
        return {key: f.result() for key, f in futures.items()}


def changed(a: np.ndarray, b: np.ndarray, threshold: int = 60) -> np.ndarray:
    """Pixels whose RGB values differ by more than ``threshold`` (sum of |Δ|)."""
    return np.abs(a - b).sum(axis=-1) > threshold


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
    # Its span is about 0.4 m in a view about 1.1 m high: not a dot and not the whole view.
    assert 60 < cols.max() - cols.min() < 0.8 * WIDTH
    colours, background = vehicle_colours(shown, mask), vehicle_colours(hidden, mask)
    assert colours["body"] > 500 and colours["arm"] > 40 and colours["load"] > 20, colours
    assert background == {"body": 0, "arm": 0, "load": 0}, background
    # The arm and its load hang below the body (image rows grow downwards).
    body_rows = np.nonzero(mask & (shown.max(axis=-1) < 50))[0]
    r, g, b = shown[..., 0], shown[..., 1], shown[..., 2]
    load_rows = np.nonzero(mask & (b > 120) & (b > 3.5 * r) & (g < 0.6 * b))[0]
    assert np.median(load_rows) > np.median(body_rows) + 20, "the load is not below the body"


def test_two_clip_times_give_different_pictures(pictures):
    moved = changed(pictures["t0"], pictures["later"]).sum()
    assert moved > 500, f"the arm swing changed only {moved} pixels"


def test_picture_at_a_clip_time_is_the_configuration_at_that_time(pictures):
    """``#t=1.0`` shows q(1.0): the animated page matches a static page of q(1.0)."""
    same = changed(pictures["later"], pictures["static_later"]).sum()
    moved = changed(pictures["t0"], pictures["later"]).sum()
    assert same < 0.05 * moved, f"{same} pixels differ from q({T_LATER_S}) (moved: {moved})"
    assert changed(pictures["t0"], pictures["static_later"]).sum() > 0.5 * moved
