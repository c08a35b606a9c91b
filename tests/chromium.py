"""Headless Chromium for the browser tests: one-shot screenshots of pages, and screenshots of
a live page at chosen moments (DevTools protocol over tornado's websocket client).

Both use a new empty profile, software WebGL (SwiftShader) and a proxy that goes nowhere, so
that nothing but ``file://`` and the loopback Meshcat server can load. Chromium must be
installed (CI runs .ci/install_chromium.sh): its absence is a failure, not a skip.
"""

from __future__ import annotations

import asyncio
import base64
import contextlib
import io
import json
import os
import re
import shutil
import signal
import subprocess
import tempfile
import time
import urllib.request
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

WIDTH, HEIGHT = 900, 650
TIMEOUT_S = 120.0

_FLAGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--use-angle=swiftshader",
    "--enable-unsafe-swiftshader",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
    "--proxy-server=127.0.0.1:9",  # loopback bypasses proxies; anything else fails to load
    f"--window-size={WIDTH},{HEIGHT}",
]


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


def _pixels(png: bytes | Path) -> np.ndarray:
    image = Image.open(io.BytesIO(png) if isinstance(png, bytes) else png).convert("RGB")
    pixels = np.asarray(image, dtype=int)
    assert pixels.shape == (HEIGHT, WIDTH, 3), pixels.shape
    return pixels


def ground_grid_pixels(img: np.ndarray) -> np.ndarray:
    """Pixels of the ground grid's lines in a Meshcat picture, by colour: neutral greys
    (Meshcat's sky is a blue gradient; the vehicle's colours are only found where it is)."""
    return (img.max(axis=-1) - img.min(axis=-1) < 45) & (img[..., 0] > 60)


def _kill_group(proc: subprocess.Popen) -> None:
    with contextlib.suppress(ProcessLookupError):
        os.killpg(proc.pid, signal.SIGKILL)  # Chromium and the helpers in its group
    with contextlib.suppress(Exception):
        proc.wait(timeout=10)


def screenshot(page: Path, fragment: str, out: Path, extra_flags: tuple[str, ...] = ()):
    """Render ``page`` (with URL ``fragment``) to ``out`` with a virtual time budget of 5 s;
    returns its RGB pixels."""
    profile = Path(tempfile.mkdtemp(prefix="chromium-", dir=out.parent))
    cmd = [
        chromium_executable(),
        *_FLAGS,
        f"--user-data-dir={profile}",
        "--virtual-time-budget=5000",
        f"--screenshot={out}",
        *extra_flags,
        page.resolve().as_uri() + fragment,
    ]
    proc = subprocess.Popen(
        cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, start_new_session=True
    )
    try:
        _, err = proc.communicate(timeout=TIMEOUT_S)
    except subprocess.TimeoutExpired:
        _kill_group(proc)
        pytest.fail(f"chromium did not finish within {TIMEOUT_S} s rendering {page.name}")
    finally:
        _kill_group(proc)
        shutil.rmtree(profile, ignore_errors=True)
    if proc.returncode != 0 or not out.exists():
        pytest.fail(f"chromium failed ({proc.returncode}) on {page.name}: {err.decode()[-2000:]}")
    return _pixels(out)


class LiveBrowser:
    """A headless Chromium driven over the DevTools protocol: open a URL, take screenshots
    while the page keeps running (a live Meshcat page never finishes loading), or step a
    page through URL fragments and take a screenshot of each once it has rendered."""

    def __init__(self, workdir: Path) -> None:
        self.workdir = workdir
        self.proc: subprocess.Popen | None = None
        self.profile: Path | None = None

    def __enter__(self) -> LiveBrowser:
        self.profile = Path(tempfile.mkdtemp(prefix="chromium-live-", dir=self.workdir))
        cmd = [
            chromium_executable(),
            *_FLAGS,
            f"--user-data-dir={self.profile}",
            "--remote-debugging-port=0",
            "about:blank",
        ]
        self.proc = subprocess.Popen(
            cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, start_new_session=True
        )
        deadline = time.monotonic() + 60.0
        assert self.proc.stderr is not None
        while True:
            line = self.proc.stderr.readline().decode("utf-8", "replace")
            match = re.search(r"DevTools listening on ws://([^/]+)/", line)
            if match:
                self.host = match.group(1)
                break
            if not line and self.proc.poll() is not None or time.monotonic() > deadline:
                self.__exit__(None, None, None)
                pytest.fail("chromium did not start its DevTools endpoint")
        return self

    def __exit__(self, *exc) -> None:
        if self.proc is not None:
            _kill_group(self.proc)
            if self.proc.stderr is not None:
                self.proc.stderr.close()
        if self.profile is not None:
            shutil.rmtree(self.profile, ignore_errors=True)

    def _page_websocket(self) -> str:
        with urllib.request.urlopen(f"http://{self.host}/json/list", timeout=10) as reply:
            targets = json.load(reply)
        pages = [t for t in targets if t.get("type") == "page"]
        assert pages, targets
        return pages[0]["webSocketDebuggerUrl"]

    def capture(self, url: str, at_s: list[float]) -> list[np.ndarray]:
        """Open ``url``, then take a screenshot ``at_s[i]`` seconds after opening it."""
        return asyncio.run(self._capture(url, sorted(at_s)))

    def capture_when(
        self, url: str, ready, then_s: float, timeout_s: float = 600.0
    ) -> list[np.ndarray]:
        """Open ``url``; take screenshots until ``ready(pixels)`` holds (the page reached the
        state to look at: a wait for a state, ``timeout_s`` only a safety net), then one more
        ``then_s`` seconds later. Returns those two screenshots."""
        return asyncio.run(self._capture_when(url, ready, then_s, timeout_s))

    async def _capture_when(self, url: str, ready, then_s: float, timeout_s: float):
        ws, call = await self._session()
        try:
            await call("Page.navigate", url=url)
            deadline = time.monotonic() + timeout_s
            while True:
                try:
                    first = await self._shot(call)
                except AssertionError:  # e.g. "Not attached to an active page" while loading
                    first = None
                if first is not None and ready(first):
                    break
                if time.monotonic() > deadline:
                    pytest.fail(f"{url} never reached the state looked for in {timeout_s} s")
                await asyncio.sleep(0.25)
            await asyncio.sleep(then_s)
            return [first, await self._shot(call)]
        finally:
            ws.close()

    def step_fragments(
        self, page: Path, fragments: list[str], probe_js: str, settle_s: float = 1.0
    ) -> list[tuple[np.ndarray, object]]:
        """Open ``page`` (``file://``) without a fragment, let it run ``settle_s`` seconds,
        then set each of ``fragments`` in turn (``location.hash``). After the load and after
        each fragment, once two more frames have been drawn: a screenshot and the value of
        the JavaScript expression ``probe_js``. Returns ``1 + len(fragments)`` pairs."""
        return asyncio.run(self._step(page.resolve().as_uri(), fragments, probe_js, settle_s))

    async def _session(self):
        from tornado.websocket import websocket_connect

        ws = await websocket_connect(self._page_websocket(), max_message_size=64 << 20)
        ids = iter(range(1, 1_000_000))

        async def call(method: str, **params):
            ident = next(ids)
            await ws.write_message(json.dumps({"id": ident, "method": method, "params": params}))
            while True:
                message = await asyncio.wait_for(ws.read_message(), timeout=TIMEOUT_S)
                assert message is not None, "chromium closed the DevTools connection"
                reply = json.loads(message)
                if reply.get("id") == ident:
                    assert "error" not in reply, reply
                    return reply["result"]

        await call(
            "Emulation.setDeviceMetricsOverride",
            width=WIDTH,
            height=HEIGHT,
            deviceScaleFactor=1,
            mobile=False,
        )
        await call("Page.enable")
        return ws, call

    @staticmethod
    async def _shot(call) -> np.ndarray:
        result = await call("Page.captureScreenshot", format="png")
        return _pixels(base64.b64decode(result["data"]))

    async def _capture(self, url: str, at_s: list[float]) -> list[np.ndarray]:
        ws, call = await self._session()
        try:
            opened = time.monotonic()
            await call("Page.navigate", url=url)
            shots = []
            for t in at_s:
                await asyncio.sleep(max(0.0, opened + t - time.monotonic()))
                shots.append(await self._shot(call))
            return shots
        finally:
            ws.close()

    async def _step(self, url: str, fragments: list[str], probe_js: str, settle_s: float):
        ws, call = await self._session()

        async def evaluate(expression: str):
            result = await call(
                "Runtime.evaluate", expression=expression, awaitPromise=True, returnByValue=True
            )
            assert "exceptionDetails" not in result, result
            return result["result"].get("value")

        two_frames = "new Promise(r => requestAnimationFrame(() => requestAnimationFrame(r)))"
        try:
            await call("Page.navigate", url=url)
            deadline = time.monotonic() + TIMEOUT_S
            while await evaluate("document.readyState") != "complete":
                assert time.monotonic() < deadline, f"{url} did not load"
                await asyncio.sleep(0.2)
            await asyncio.sleep(settle_s)
            await evaluate(two_frames)
            out = [(await self._shot(call), await evaluate(probe_js))]
            for fragment in fragments:
                await evaluate(
                    "new Promise(r => { window.addEventListener('hashchange', r, {once: true});"
                    f" window.location.hash = {json.dumps(fragment)}; }})"
                )
                await evaluate(two_frames)
                out.append((await self._shot(call), await evaluate(probe_js)))
            return out
        finally:
            ws.close()
