"""An in-process stand-in for Meshcat's ZMQ window: records the scene, writes static HTML.

``meshcat.Visualizer(window=RecordingWindow())`` accepts every drawing command without a
server, a process or a port. The window keeps the scene tree the way the Meshcat server
does (``set_object`` replaces a node's object and its properties, ``set_transform`` replaces
its transform, ``delete`` removes a subtree) and :meth:`RecordingWindow.get_scene` gives a
self-contained HTML page: the Meshcat JavaScript inlined and each command as an inline
base64 msgpack blob decoded synchronously, in tree order, with the animation last.

The page also reads its URL fragment: ``page.html#t=1.25`` pauses the animation at clip
time 1.25 s (clip time 0 is the first sample), which makes a given instant reproducible
(links, screenshots). A page with an animation can carry a player bar
(:attr:`RecordingWindow.player_start_time_s`): a play/pause button, a time slider and the
simulated time of the frame shown, visible on load.
"""

from __future__ import annotations

import base64
import html
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

__all__ = ["RecordingWindow", "SceneNode", "decode_commands", "meshcat_javascript"]


@dataclass
class SceneNode:
    """One node of the recorded scene tree (msgpack-packed commands)."""

    object: bytes | None = None
    properties: dict[str, bytes] = field(default_factory=dict)
    transform: bytes | None = None
    children: dict[str, SceneNode] = field(default_factory=dict)

    def find(self, entries: tuple[str, ...] | list[str]) -> SceneNode:
        node = self
        for name in entries:
            node = node.children.setdefault(name, SceneNode())
        return node

    def walk(self):
        yield self
        for child in self.children.values():
            yield from child.walk()


def _split(path: str) -> list[str]:
    return [p for p in path.split("/") if p]


def meshcat_javascript() -> str:
    """The Meshcat viewer's bundled JavaScript (``meshcat/viewer/dist/main.min.js``)."""
    import meshcat

    path = Path(meshcat.__file__).resolve().parent / "viewer" / "dist" / "main.min.js"
    return path.read_text(encoding="utf-8")


_PAGE = """<!DOCTYPE html>
<html>
<head>
<meta charset="utf-8">
<title>{title}</title>
<style>
body {{ margin: 0; }}
#meshcat-pane {{ width: 100vw; height: 100vh; overflow: hidden; }}
#quadmanip-title {{
  position: absolute; left: 10px; top: 8px; z-index: 10; pointer-events: none;
  font: 15px sans-serif; color: #ffffff; text-shadow: 0 0 3px #000000;
}}
#quadmanip-player {{
  position: absolute; left: 10px; right: 10px; bottom: 10px; z-index: 10;
  display: flex; align-items: center; gap: 12px; padding: 6px 10px;
  background: rgba(255, 255, 255, 0.85); border-radius: 6px; font: 15px sans-serif;
}}
#quadmanip-play {{ font: 15px sans-serif; min-width: 6em; }}
#quadmanip-slider {{ flex: 1; }}
#quadmanip-clock {{ font: bold 16px monospace; min-width: 9em; text-align: right; }}
#quadmanip-note {{ font: bold 14px sans-serif; color: #b00000; max-width: 50%; }}
</style>
</head>
<body>
<div id="meshcat-pane"></div>
{caption}
{player}
<script>
{meshcat_js}
</script>
<script>
var viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
function quadmanipCommand(b64) {{
  var s = atob(b64);
  var bytes = new Uint8Array(s.length);
  for (var i = 0; i < s.length; i++) {{ bytes[i] = s.charCodeAt(i); }}
  viewer.handle_command_bytearray(bytes);
}}
{commands}
</script>
<script>
// Orbit target of the camera; "#t=<seconds>" pauses the animation at that clip time
// (0 = first sample).
(function () {{
  function applyFragment() {{
    var m = /(?:^#|&)t=([-+0-9.eE]+)/.exec(window.location.hash);
    if (!m) {{ return; }}
    var t = parseFloat(m[1]);
    if (!isFinite(t)) {{ return; }}
    viewer.animator.pause();
    viewer.animator.seek(t);
    viewer.animator.display_progress(Math.max(0, Math.min(viewer.animator.duration, t)));
  }}
  var target = {camera_target};
  if (target !== null) {{
    viewer.controls.target.set(target[0], target[1], target[2]);
    viewer.controls.update();
    viewer.set_dirty();
  }}
  applyFragment();
  window.addEventListener("hashchange", applyFragment);
}})();
</script>
{player_js}</body>
</html>
"""

_PLAYER = """<div id="quadmanip-player">
<button id="quadmanip-play" type="button">pause</button>
<input id="quadmanip-slider" type="range" min="0" max="0" step="any" value="0"
  aria-label="animation time">
<span id="quadmanip-clock">t = {start:.2f} s</span>
{note}</div>"""
_NOTE = '<span id="quadmanip-note" title="{text}">{text}</span>\n'
"""The player bar's note (a stopped run: when and why), dark red after the clock."""

_PLAYER_JS = """<script>
// Player bar: play/pause, time slider (clip time) and the simulated time of the frame shown.
(function () {{
  var animator = viewer.animator;
  var button = document.getElementById("quadmanip-play");
  var slider = document.getElementById("quadmanip-slider");
  var clock = document.getElementById("quadmanip-clock");
  var startTime = {start};
  var dragging = false;
  slider.max = String(animator.duration);
  function show() {{
    var t = Math.max(0, Math.min(animator.duration, animator.time));
    if (!dragging) {{ slider.value = String(t); }}
    clock.textContent = "t = " + (startTime + t).toFixed(2) + " s";
    button.textContent = animator.playing ? "\u275a\u275a pause" : "\u25b6 play";
    window.requestAnimationFrame(show);
  }}
  button.addEventListener("click", function () {{
    if (animator.playing) {{
      animator.pause();
    }} else {{
      if (animator.time >= animator.duration) {{ animator.reset(); }}
      animator.play();
    }}
  }});
  slider.addEventListener("input", function () {{
    dragging = true;
    var t = parseFloat(slider.value);
    animator.pause();
    animator.seek(t);
    animator.display_progress(t);
  }});
  slider.addEventListener("change", function () {{ dragging = false; }});
  show();
}})();
</script>
"""

_COMMAND_JS = 'quadmanipCommand("{}");\n'
_COMMAND_PREFIX = 'quadmanipCommand("'


class RecordingWindow:
    """Stands in for ``meshcat.visualizer.ViewerWindow``: records commands, never connects.

    Attributes:
        server_proc: Always ``None`` (there is no server).
        web_url: Always ``None``.
        title: ``<title>`` of the page (and a caption in its corner when ``caption``).
        caption: Whether the page shows ``title`` over the scene.
        camera_target_world_m: Point the camera looks at and orbits (world frame) [m];
            ``None`` keeps Meshcat's default (the origin). Meshcat 0.3.2 has no command for
            it, so the page sets its orbit controls once the commands have run.
        player_start_time_s: ``None``: no player bar. Otherwise the page shows a player bar
            (play/pause, time slider, clock) and its clock reads this time [s] plus the
            animation's clip time.
        player_note: A line the player bar shows after its clock, in dark red (the stop of
            a stopped run: when and why), or ``None``.
    """

    server_proc = None
    web_url = None
    zmq_url = None

    def __init__(self, title: str = "quadmanip", caption: bool = False) -> None:
        self.title = title
        self.caption = caption
        self.tree = SceneNode()
        self.animation: bytes | None = None
        self.camera_target_world_m: tuple[float, float, float] | None = None
        self.player_start_time_s: float | None = None
        self.player_note: str | None = None

    # The subset of ViewerWindow's interface that meshcat.Visualizer uses.
    def send(self, command: Any) -> None:
        import umsgpack

        data = command.lower()
        packed = umsgpack.packb(data)
        kind = data["type"]
        path = _split(data.get("path", ""))
        if kind == "set_object":
            node = self.tree.find(path)
            node.object = packed
            node.properties = {}
        elif kind == "set_transform":
            self.tree.find(path).transform = packed
        elif kind == "set_property":
            self.tree.find(path).properties[str(data["property"])] = packed
        elif kind == "set_animation":
            self.animation = packed
        elif kind == "delete":
            if path:
                parent = self.tree.find(path[:-1])
                parent.children.pop(path[-1], None)
            else:
                self.tree = SceneNode()
                self.animation = None
        else:
            raise ValueError(f"unsupported Meshcat command type {kind!r}")

    def open(self) -> RecordingWindow:
        return self

    def wait(self) -> str:
        return "ok"

    def close(self) -> None:
        """Nothing to release."""

    def commands(self) -> list[bytes]:
        """The packed commands that rebuild the scene: tree order, animation last."""
        out: list[bytes] = []
        for node in self.tree.walk():
            if node.object is not None:
                out.append(node.object)
            out.extend(node.properties.values())
            if node.transform is not None:
                out.append(node.transform)
        if self.animation is not None:
            out.append(self.animation)
        return out

    def get_scene(self) -> str:
        """A self-contained HTML page of the recorded scene (no network access needed)."""
        commands = "".join(
            _COMMAND_JS.format(base64.b64encode(c).decode("ascii")) for c in self.commands()
        )
        caption = (
            f'<div id="quadmanip-title">{html.escape(self.title)}</div>' if self.caption else ""
        )
        target = "null"
        if self.camera_target_world_m is not None:
            x, y, z = (float(c) for c in self.camera_target_world_m)
            target = json.dumps([x, z, -y])  # three.js is y-up: (x, y, z) -> (x, z, -y)
        player = player_js = ""
        if self.player_start_time_s is not None:
            start = float(self.player_start_time_s)
            note = "" if not self.player_note else _NOTE.format(text=html.escape(self.player_note))
            player = _PLAYER.format(start=start, note=note)
            player_js = _PLAYER_JS.format(start=json.dumps(start))
        return _PAGE.format(
            player=player,
            player_js=player_js,
            camera_target=target,
            title=html.escape(self.title),
            caption=caption,
            meshcat_js=meshcat_javascript(),
            commands=commands,
        )


def decode_commands(page: str) -> list[dict[str, Any]]:
    """The Meshcat commands embedded in a page written by :meth:`RecordingWindow.get_scene`,
    in the order the page runs them (for inspection and tests)."""
    import umsgpack

    out = []
    start = 0
    while True:
        i = page.find(_COMMAND_PREFIX, start)
        if i < 0:
            return out
        j = page.index('"', i + len(_COMMAND_PREFIX))
        out.append(umsgpack.unpackb(base64.b64decode(page[i + len(_COMMAND_PREFIX) : j])))
        start = j
