"""Meshcat scenes of the vehicle with ``pinocchio.visualize.MeshcatVisualizer``.

* :func:`animation_html` / :func:`write_animation_html`: a self-contained HTML page of a
  flight (Meshcat animation controls, vehicle mesh, arm, load, trail of the base path),
  recorded in-process by :class:`~quadmanip.visualization.recording.RecordingWindow`: no
  server, no port. ``page.html#t=2.5`` opens it paused at clip time 2.5 s.
* :func:`static_scene_html` / :func:`show_model_inline`: one configuration, for notebooks.
* :class:`LiveViewer`: a real Meshcat server for interactive use, stopped by its own pid.

The geometry is the URDF's visual model, built by
``pin.buildGeomFromUrdfString(..., pin.GeometryType.VISUAL, package_dirs=urdf.package_dirs())``;
the base visual is the hector quadrotor Collada mesh of example-robot-data, scaled by
:data:`quadmanip.urdf.HECTOR_MESH_SCALE`. Meshcat is imported inside the functions.
"""

from __future__ import annotations

import contextlib
import io
import os
import subprocess
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from .. import quaternion as quat
from ..errors import ModelError, OutputError, ParameterError, StateError
from ..model import QuadManipModel
from ..urdf import package_dirs
from .recording import RecordingWindow

__all__ = [
    "ROBOT_NODE",
    "TRAIL_NODE",
    "CameraView",
    "ResampledSeries",
    "resample",
    "build_visual_model",
    "animation_html",
    "write_animation_html",
    "static_scene_html",
    "show_model_inline",
    "LiveViewer",
]

ROBOT_NODE = "quadmanip"
"""Meshcat path of the robot; its visuals are under ``/quadmanip/visuals/<geometry>``."""
TRAIL_NODE = "trail"
"""Meshcat path of the line through the base positions."""

_TRAIL_COLOR = 0xE0156B
_VEHICLE_HALF_SPAN_M = 0.3
"""Half the extent [m] kept around the base path when framing the camera (mesh + arm)."""
_VERTICAL_FOV_RAD = np.deg2rad(75.0)
"""Meshcat's default camera: a perspective camera with a 75° vertical field of view."""


# --------------------------------------------------------------------------- inputs
@dataclass(frozen=True)
class ResampledSeries:
    """A configuration series on a regular grid of animation frames.

    Attributes:
        clip_time_s: (F,) clip times ``k / fps`` [s] (0 = first sample).
        time_s: (F,) the corresponding times of the input series [s].
        q: (F, nq) configurations (base position linear, orientation slerp, arm linear).
        fps: Frame rate [1/s].
    """

    clip_time_s: np.ndarray
    time_s: np.ndarray
    q: np.ndarray
    fps: float


def _check_series(model: QuadManipModel, t_s, q) -> tuple[np.ndarray, np.ndarray]:
    t = np.asarray(t_s, dtype=float)
    qs = np.asarray(q, dtype=float)
    nq = model.layout.nq
    if t.ndim != 1 or t.size < 1:
        raise StateError(f"t_s must be a 1-D array with at least one time [s]; got shape {t.shape}")
    if qs.shape != (t.size, nq):
        raise StateError(f"q must have shape (N, nq) = ({t.size}, {nq}); got {qs.shape}")
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(qs))):
        raise StateError("t_s and q must be finite; got NaN or infinite values")
    if t.size > 1 and np.any(np.diff(t) <= 0.0):
        bad = int(np.argmax(np.diff(t) <= 0.0))
        raise StateError(
            f"t_s must be strictly increasing; got t_s[{bad}] = {t[bad]} >= "
            f"t_s[{bad + 1}] = {t[bad + 1]}"
        )
    norms = np.linalg.norm(qs[:, model.layout.base_quat_xyzw], axis=1)
    if np.any(np.abs(norms - 1.0) > 1e-6):
        bad = int(np.argmax(np.abs(norms - 1.0)))
        raise StateError(
            f"base quaternions in q must be unit; got norm {norms[bad]:.9g} at sample {bad}"
        )
    return t, qs


def _check_fps(fps: float) -> float:
    try:
        value = float(fps)
    except (TypeError, ValueError):
        raise ParameterError(f"fps must be a finite number > 0 [1/s]; got {fps!r}") from None
    if not np.isfinite(value) or value <= 0.0:
        raise ParameterError(f"fps must be a finite number > 0 [1/s]; got {fps!r}")
    return value


def _slerp_rotation(r0: np.ndarray, r1: np.ndarray, alpha: float) -> np.ndarray:
    return r0 @ pin.exp3(alpha * pin.log3(r0.T @ r1))


def resample(model: QuadManipModel, t_s, q, fps: float = 30.0) -> ResampledSeries:
    """Resample a configuration series to ``fps`` frames per second.

    Frame ``k`` is at ``t_s[0] + k / fps`` for every such time up to ``t_s[-1]``; base
    positions and arm angles are interpolated linearly, orientations along the geodesic.
    A sample that falls on a frame time is reproduced exactly.
    """
    fps = _check_fps(fps)
    t, qs = _check_series(model, t_s, q)
    lay = model.layout
    count = int(np.floor((t[-1] - t[0]) * fps + 1e-9)) + 1
    clip = np.arange(count) / fps
    times = t[0] + clip
    idx = np.clip(np.searchsorted(t, times, side="right") - 1, 0, max(t.size - 2, 0))
    out = np.empty((count, lay.nq))
    for k, (i, tk) in enumerate(zip(idx, times, strict=True)):
        if t.size == 1 or np.isclose(tk, t[i], rtol=0.0, atol=1e-12):
            out[k] = qs[i]
            continue
        alpha = min(max((tk - t[i]) / (t[i + 1] - t[i]), 0.0), 1.0)
        row = (1.0 - alpha) * qs[i] + alpha * qs[i + 1]
        r0 = quat.rotation_matrix(quat.wxyz_from_pinocchio_xyzw(qs[i, lay.base_quat_xyzw]))
        r1 = quat.rotation_matrix(quat.wxyz_from_pinocchio_xyzw(qs[i + 1, lay.base_quat_xyzw]))
        row[lay.base_quat_xyzw] = quat.pinocchio_xyzw_from_wxyz(
            quat.from_rotation_matrix(_slerp_rotation(r0, r1, alpha))
        )
        out[k] = row
    return ResampledSeries(clip_time_s=clip, time_s=times, q=out, fps=fps)


# ------------------------------------------------------------------------- geometry
def build_visual_model(model: QuadManipModel) -> pin.GeometryModel:
    """The URDF's visual geometry (hector mesh for the base, primitives for the arm)."""
    try:
        return pin.buildGeomFromUrdfString(
            model.model, model.urdf_xml, pin.GeometryType.VISUAL, package_dirs=package_dirs()
        )
    except (RuntimeError, ValueError) as exc:
        raise ModelError(
            f"the visual geometry of the URDF could not be loaded (mesh folders searched: "
            f"{package_dirs()}): {exc}"
        ) from exc


def _threejs_xyzw(rotation: np.ndarray) -> list[float]:
    """three.js quaternion order (x, y, z, w) of a rotation matrix."""
    w, x, y, z = quat.from_rotation_matrix(rotation)
    return [float(x), float(y), float(z), float(w)]


@dataclass(frozen=True)
class CameraView:
    """Where the Meshcat camera looks from.

    Attributes:
        target_world_m: Point the camera orbits and looks at (world frame) [m].
        offset_world_m: Camera position relative to the target (world frame, z up) [m].
    """

    target_world_m: tuple[float, float, float]
    offset_world_m: tuple[float, float, float]

    @classmethod
    def framing(cls, base_positions_world_m: np.ndarray) -> CameraView:
        """A view of the whole base path (plus the vehicle's span) from the front-right,
        slightly above; the target is the centre of the path's bounding box."""
        p = np.asarray(base_positions_world_m, dtype=float).reshape(-1, 3)
        lo, hi = p.min(axis=0), p.max(axis=0)
        centre = 0.5 * (lo + hi)
        half = 0.5 * float(np.max(hi - lo)) + _VEHICLE_HALF_SPAN_M
        distance = max(0.75, 1.15 * half / np.tan(0.5 * _VERTICAL_FOV_RAD))
        direction = np.array([0.75, 0.55, 0.37])
        offset = distance * direction / np.linalg.norm(direction)
        return cls(tuple(float(x) for x in centre), tuple(float(x) for x in offset))

    def apply(self, viewer: Any) -> None:
        """Place the camera of a ``meshcat.Visualizer``.

        Meshcat 0.3.2 orbits the world origin and has no command to move the orbit target:
        a page recorded by :class:`RecordingWindow` sets it from
        ``window.camera_target_world_m``; a live viewer keeps the origin as target.
        """
        position = np.add(self.target_world_m, self.offset_world_m)
        if isinstance(viewer.window, RecordingWindow):
            viewer.window.camera_target_world_m = self.target_world_m
        else:
            position = np.asarray(self.offset_world_m, dtype=float)
        x, y, z = (float(c) for c in position)
        # The camera's parent frame is three.js' y-up world: (x, y, z) -> (x, z, -y).
        viewer["/Cameras/default/rotated/<object>"].set_property("position", [x, z, -y])


class _Scene:
    """A MeshcatVisualizer on a recording window, with the robot loaded."""

    def __init__(self, model: QuadManipModel, title: str, caption: bool, show_robot: bool):
        import meshcat
        from pinocchio.visualize import MeshcatVisualizer

        self.model = model
        self.window = RecordingWindow(title=title, caption=caption)
        self.viewer = meshcat.Visualizer(window=self.window)
        self.visual_model = build_visual_model(model)
        self.viz = MeshcatVisualizer(model.model, None, self.visual_model)
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            self.viz.initViewer(viewer=self.viewer, open=False)
            self.viz.loadViewerModel(rootNodeName=ROBOT_NODE)
        missing = [
            g.name
            for g in self.visual_model.geometryObjects
            if self._node(g).object is None  # pinocchio only warns when a shape fails
        ]
        if missing:
            raise ModelError(
                f"Meshcat could not load the visual geometry {missing}: "
                f"{[str(w.message) for w in caught]}"
            )
        if not show_robot:
            self.viewer[ROBOT_NODE].set_property("visible", False)

    def node_name(self, geometry: pin.GeometryObject) -> str:
        return self.viz.getViewerNodeName(geometry, pin.GeometryType.VISUAL)

    def _node(self, geometry: pin.GeometryObject):
        return self.window.tree.find(self.viewer[self.node_name(geometry)].path.entries)

    def placements(self, q: np.ndarray) -> list[tuple[str, np.ndarray, np.ndarray, np.ndarray]]:
        """(node, position [m], rotation, scale) of each visual at configuration ``q``."""
        pin.forwardKinematics(self.viz.model, self.viz.data, q)
        pin.updateGeometryPlacements(
            self.viz.model, self.viz.data, self.visual_model, self.viz.visual_data
        )
        out = []
        for gid, g in enumerate(self.visual_model.geometryObjects):
            m = self.viz.visual_data.oMg[gid]
            out.append((self.node_name(g), m.translation.copy(), m.rotation.copy(), g.meshScale))
        return out

    def trail(self, base_positions_world_m: np.ndarray) -> None:
        import meshcat.geometry as mg

        points = np.ascontiguousarray(np.asarray(base_positions_world_m, dtype=np.float32).T)
        self.viewer[TRAIL_NODE].set_object(
            mg.Line(mg.PointsGeometry(points), mg.LineBasicMaterial(color=_TRAIL_COLOR))
        )

    def animate(self, series: ResampledSeries) -> None:
        from meshcat.animation import Animation, AnimationClip, AnimationTrack

        tracks: dict[str, dict[str, AnimationTrack]] = {}
        frames = list(range(series.q.shape[0]))
        for qk in series.q:
            for name, pos, rot, scale in self.placements(qk):
                t = tracks.setdefault(
                    name,
                    {
                        "position": AnimationTrack("position", "vector3", frames, []),
                        "quaternion": AnimationTrack("quaternion", "quaternion", frames, []),
                        "scale": AnimationTrack("scale", "vector3", frames, []),
                    },
                )
                t["position"].values.append([float(x) for x in pos])
                t["quaternion"].values.append(_threejs_xyzw(rot))
                t["scale"].values.append([float(x) for x in scale])
        anim = Animation(default_framerate=series.fps)
        for name, t in tracks.items():
            anim.clips[self.viewer[name].path] = AnimationClip(
                tracks=t, fps=series.fps, name="default"
            )
        self.viewer.set_animation(anim, play=True, repetitions=1)


def _base_positions(model: QuadManipModel, q: np.ndarray) -> np.ndarray:
    q = np.atleast_2d(q)
    sl = model.layout.base_position
    if sl.stop == sl.start:  # pivot root: O stays at the world origin
        return np.zeros((q.shape[0], 3))
    return q[:, sl].copy()


# ------------------------------------------------------------------------- pages
def animation_html(
    model: QuadManipModel,
    t_s: np.ndarray,
    q: np.ndarray,
    fps: float = 30.0,
    trail: bool = True,
    title: str | None = None,
    *,
    camera: CameraView | None = None,
    show_robot: bool = True,
) -> str:
    """A self-contained HTML page animating the configurations ``q`` at times ``t_s``.

    Args:
        model: The vehicle (its URDF gives the geometry).
        t_s: (N,) strictly increasing times [s].
        q: (N, nq) Pinocchio configurations (base position [m], xyzw quaternion, arm [rad]).
        fps: Frame rate of the animation [1/s]; the series is resampled to it.
        trail: Draw a line through the base positions at the frame times.
        title: Page title, also shown in the page's corner.
        camera: Camera placement; default :meth:`CameraView.framing` of the base path.
        show_robot: ``False`` hides the robot (a reference picture of the bare scene).

    The page has Meshcat's animation controls (Open Controls → Animations) and plays once on
    load; ``page.html#t=<seconds>`` pauses it at that clip time (clip time 0 is ``t_s[0]``).
    """
    series = resample(model, t_s, q, fps)
    scene = _Scene(model, title or "quadmanip animation", title is not None, show_robot)
    base = _base_positions(model, series.q)
    scene.viz.display(series.q[0])
    if trail:
        scene.trail(base)
    (camera or CameraView.framing(base)).apply(scene.viewer)
    scene.animate(series)
    return scene.viewer.static_html()


def write_animation_html(
    path: str | os.PathLike,
    model: QuadManipModel,
    t_s: np.ndarray,
    q: np.ndarray,
    fps: float = 30.0,
    trail: bool = True,
    title: str | None = None,
    **kwargs: Any,
) -> Path:
    """Write :func:`animation_html` to ``path`` atomically (temporary name in the same
    folder, then ``os.replace``); returns the path."""
    path = Path(path)
    page = animation_html(model, t_s, q, fps=fps, trail=trail, title=title, **kwargs)
    if not path.parent.is_dir():
        raise OutputError(f"cannot write {str(path)!r}: folder {str(path.parent)!r} does not exist")
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    try:
        tmp.write_text(page, encoding="utf-8")
        os.replace(tmp, path)
    except OSError as exc:
        tmp.unlink(missing_ok=True)
        raise OutputError(f"cannot write {str(path)!r}: {exc}") from exc
    return path


def static_scene_html(
    model: QuadManipModel,
    q: np.ndarray,
    title: str | None = None,
    *,
    camera: CameraView | None = None,
) -> str:
    """A self-contained HTML page of one configuration ``q`` (no animation, no trail)."""
    qq = np.asarray(q, dtype=float)
    _check_series(model, [0.0], qq.reshape(1, -1) if qq.ndim == 1 else qq)
    scene = _Scene(model, title or "quadmanip", title is not None, show_robot=True)
    scene.viz.display(qq)
    (camera or CameraView.framing(_base_positions(model, qq))).apply(scene.viewer)
    return scene.viewer.static_html()


def show_model_inline(model: QuadManipModel, q: np.ndarray, height_px: int = 400) -> Any:
    """An ``IPython.display.HTML`` showing configuration ``q`` in an iframe (``srcdoc``):
    no server, nothing left running, works in notebooks executed headless."""
    from IPython.display import HTML

    if int(height_px) <= 0:
        raise ParameterError(f"height_px must be a positive integer; got {height_px!r}")
    page = static_scene_html(model, q)
    srcdoc = page.replace("&", "&amp;").replace('"', "&quot;")
    return HTML(
        f'<div style="height: {int(height_px)}px; width: 100%; resize: both; overflow: hidden">'
        f'<iframe srcdoc="{srcdoc}" style="width: 100%; height: 100%; border: none"></iframe>'
        "</div>"
    )


# ------------------------------------------------------------------------- live server
class LiveViewer:
    """A live Meshcat server (``python -m meshcat.servers.zmqserver``) showing the vehicle.

    Use it as a context manager; the server is stopped by its own pid on exit (terminate,
    wait, kill if needed) unless ``keep_open=True``; it is always stopped when an exception
    escapes the ``with`` block or the start fails::

        with LiveViewer(model) as viewer:
            print(viewer.url)
            viewer.display(q)

    Args:
        model: The vehicle.
        keep_open: Leave the server running after a normal exit (stop it with :meth:`close`
            and ``force=True``, or it ends with this Python process).
        timeout_s: Reply timeout of the server for each command [s].
    """

    def __init__(self, model: QuadManipModel, keep_open: bool = False, timeout_s: float = 10.0):
        if not np.isfinite(timeout_s) or timeout_s <= 0:
            raise ParameterError(f"timeout_s must be finite and > 0 [s]; got {timeout_s!r}")
        self.model = model
        self.keep_open = bool(keep_open)
        self.timeout_s = float(timeout_s)
        self._viz = None
        self._proc: subprocess.Popen | None = None
        self._url: str | None = None

    # ------------------------------------------------------------------ lifecycle
    def start(self) -> LiveViewer:
        """Start the server and load the robot (no browser is opened)."""
        if self._viz is not None:
            return self
        import zmq
        from pinocchio.visualize import MeshcatVisualizer

        visual_model = build_visual_model(self.model)
        viz = MeshcatVisualizer(self.model.model, None, visual_model)
        try:
            with contextlib.redirect_stdout(io.StringIO()):
                viz.initViewer(open=False)
        except Exception:
            proc = getattr(
                getattr(getattr(viz, "viewer", None), "window", None), "server_proc", None
            )
            _stop_process(proc)
            raise
        window = viz.viewer.window
        self._proc = window.server_proc
        self._url = window.web_url
        self._viz = viz
        try:
            window.zmq_socket.setsockopt(zmq.RCVTIMEO, int(1000 * self.timeout_s))
            window.zmq_socket.setsockopt(zmq.SNDTIMEO, int(1000 * self.timeout_s))
            window.zmq_socket.setsockopt(zmq.LINGER, 0)
            viz.loadViewerModel(rootNodeName=ROBOT_NODE)
            q0 = pin.neutral(self.model.model)
            viz.display(q0)
            CameraView.framing(_base_positions(self.model, q0)).apply(viz.viewer)
        except Exception:
            self.close(force=True)
            raise
        return self

    def __enter__(self) -> LiveViewer:
        return self.start()

    def __exit__(self, exc_type, exc, tb) -> None:
        self.close(force=exc_type is not None)

    def close(self, force: bool = True) -> None:
        """Stop the server (unless ``keep_open`` and not ``force``) and drop the client."""
        if self.keep_open and not force:
            return
        viz, self._viz = self._viz, None
        if viz is not None:
            with contextlib.suppress(Exception):
                viz.viewer.window.zmq_socket.close(linger=0)
        _stop_process(self._proc)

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

    def display(self, q: np.ndarray) -> None:
        """Show configuration ``q`` (nq,) in the live scene."""
        qq = np.asarray(q, dtype=float)
        if qq.shape != (self.model.layout.nq,):
            raise StateError(f"q must have shape ({self.model.layout.nq},); got {qq.shape}")
        _check_series(self.model, [0.0], qq.reshape(1, -1))
        self.visualizer.display(qq)


def _stop_process(proc: subprocess.Popen | None, grace_s: float = 3.0) -> None:
    """Terminate ``proc`` (by its pid), wait, kill if it does not end; close its pipes."""
    if proc is None:
        return
    if proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(timeout=grace_s)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=grace_s)
    for stream in (proc.stdout, proc.stderr, proc.stdin):
        if stream is not None:
            with contextlib.suppress(Exception):
                stream.close()
