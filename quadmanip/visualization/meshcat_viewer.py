"""Meshcat pages of the vehicle with ``pinocchio.visualize.MeshcatVisualizer``.

* :func:`animation_html` / :func:`write_animation_html`: a self-contained HTML page of a
  flight (vehicle mesh, arm, load, trail of the base path), recorded in-process by
  :class:`~quadmanip.visualization.recording.RecordingWindow`: no server, no port. The camera
  follows the vehicle (see :mod:`quadmanip.visualization.camera`); a play/pause button, a time
  slider and the simulated time are on the page. ``page.html#t=2.5`` opens it paused at clip
  time 2.5 s.
* :func:`static_scene_html` / :func:`show_model_inline`: one configuration, for notebooks.

The live server is :class:`quadmanip.visualization.live.LiveViewer`.

The geometry is the URDF's visual model, built by
``pin.buildGeomFromUrdfString(..., pin.GeometryType.VISUAL, package_dirs=urdf.package_dirs())``;
the base visual is the hector quadrotor Collada mesh of example-robot-data, scaled by
:data:`quadmanip.urdf.HECTOR_MESH_SCALE`. Meshcat is imported inside the functions.

Its length: the offline pages (animation with its player bar, one-configuration scenes,
resampling to the page's frame rate) share one scene construction and one camera rule.
"""

from __future__ import annotations

import os
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from .. import quaternion as quat
from .._files import atomic_write_text
from ..errors import ModelError, OutputError, ParameterError, StateError
from ..model import QuadManipModel
from ..urdf import package_dirs
from .camera import (
    CENTRED_NODES,
    GRID_NODE,
    CameraView,
    draw_grid,
    grid_position,
    place_grid,
    set_centre,
)
from .recording import RecordingWindow

__all__ = [
    "ROBOT_NODE",
    "TRAIL_NODE",
    "ResampledSeries",
    "resample",
    "build_visual_model",
    "base_positions",
    "check_series",
    "grid_height_m",
    "animation_html",
    "write_animation_html",
    "static_scene_html",
    "show_model_inline",
]

ROBOT_NODE = "quadmanip"
"""Meshcat path of the robot; its visuals are under ``/quadmanip/visuals/<geometry>``."""
TRAIL_NODE = "trail"
"""Meshcat path of the line through the base positions."""

_TRAIL_COLOR = 0xE0156B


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


def check_series(model: QuadManipModel, t_s, q) -> tuple[np.ndarray, np.ndarray]:
    """``(t_s, q)`` as float arrays after checking shapes, finiteness, order and unit
    quaternions (:class:`~quadmanip.errors.StateError` naming the first bad value)."""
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


def grid_height_m(model: QuadManipModel, ground_height_m: float | None = None) -> float:
    """World z [m] where the ground grid is drawn: ``ground_height_m`` (a scenario's
    :attr:`~quadmanip.scenario.Ground.height_m`) when given, else the take-off height of
    ``model`` (where the feet of the level vehicle with its base at the origin touch,
    :attr:`quadmanip.contact.GroundContact.height_m`; for a model read from a URDF alone,
    without vehicle parameters, the lowest frame origin of that vehicle; 0 for the pivot
    bench)."""
    if ground_height_m is not None:
        value = float(ground_height_m)
        if not np.isfinite(value):
            raise ParameterError(f"ground_height_m must be a finite number [m]; got "
                                 f"{ground_height_m!r}")  # fmt: skip
        return value
    if model.root != "free_flyer":
        return 0.0
    if model.params is None:
        data = model.model.createData()
        pin.framesForwardKinematics(model.model, data, pin.neutral(model.model))
        return float(min(f.translation[2] for f in data.oMf))
    from ..contact import GroundContact
    from ..scenario import Ground

    return float(GroundContact(model, Ground()).height_m)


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
    t, qs = check_series(model, t_s, q)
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
        draw_grid(self.viewer)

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

    def animate(
        self, series: ResampledSeries, centres_world_m: np.ndarray | None, ground_height_m: float
    ) -> None:
        """Animate the visuals along ``series``; with ``centres_world_m`` (F, 3) [m], also
        the frames :data:`~quadmanip.visualization.camera.CENTRED_NODES` (the scene is
        drawn centred on those points, one per frame, the grid under them at
        ``ground_height_m`` [m], :func:`~quadmanip.visualization.camera.grid_position`)."""
        from meshcat.animation import Animation, AnimationClip, AnimationTrack

        tracks: dict[str, dict[str, AnimationTrack]] = {}
        frames = list(range(series.q.shape[0]))
        if centres_world_m is not None:
            shift = [[float(-c) for c in p] for p in centres_world_m]
            grid = [[float(c) for c in grid_position(p, ground_height_m)]
                    for p in centres_world_m]  # fmt: skip
            for node in CENTRED_NODES:
                values = grid if node == GRID_NODE else shift
                tracks[node] = {"position": AnimationTrack("position", "vector3", frames, values)}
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


def base_positions(model: QuadManipModel, q: np.ndarray) -> np.ndarray:
    """(N, 3) base positions (world frame) [m] of configurations ``q`` (N, nq) or (nq,)."""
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
    follow: bool = True,
    ground_height_m: float | None = None,
    note: str | None = None,
) -> str:
    """A self-contained HTML page animating the configurations ``q`` at times ``t_s``.

    Args:
        model: The vehicle (its URDF gives the geometry).
        t_s: (N,) strictly increasing times [s].
        q: (N, nq) Pinocchio configurations (base position [m], xyzw quaternion, arm [rad]).
        fps: Frame rate of the animation [1/s]; the series is resampled to it.
        trail: Draw a line through the base positions at the frame times.
        title: Page title, also shown in the page's corner.
        camera: Camera placement. With ``follow`` only its ``offset_world_m`` is used (from
            the vehicle's base); default :meth:`CameraView.following`. Without ``follow``,
            default :meth:`CameraView.framing` of the whole base path.
        show_robot: ``False`` hides the robot (a reference picture of the bare scene).
        follow: The camera follows the vehicle: every frame is drawn centred on the base
            position (see :mod:`quadmanip.visualization.camera`), so the vehicle stays at
            the centre of the view, seen from slightly above.
        ground_height_m: World z of the ground [m] (a scenario's
            :attr:`~quadmanip.scenario.Ground.height_m`); ``None``: the take-off height
            (:func:`grid_height_m`). Meshcat's grid is drawn there, under the vehicle
            (:func:`~quadmanip.visualization.camera.grid_position`).
        note: A line written in dark red in the player bar, after the clock (a stopped
            run's page says there when and why it stopped).

    The page plays once on load. A bar at its bottom has a play/pause button, a time slider
    and the simulated time ``t = ... s`` (``t_s`` of the frame shown); Meshcat's own controls
    stay under Open Controls. ``page.html#t=<seconds>`` pauses it at that clip time (clip
    time 0 is ``t_s[0]``).
    """
    series = resample(model, t_s, q, fps)
    ground = grid_height_m(model, ground_height_m)
    scene = _Scene(model, title or "quadmanip animation", title is not None, show_robot)
    scene.window.player_start_time_s = float(series.time_s[0])
    scene.window.player_note = note
    base = base_positions(model, series.q)
    scene.viz.display(series.q[0])
    if trail:
        scene.trail(base)
    if follow:
        view = CameraView((0.0, 0.0, 0.0), (camera or CameraView.following()).offset_world_m)
        set_centre(scene.viewer, base[0], ground)
    else:
        view = camera or CameraView.framing(base)
        place_grid(scene.viewer, np.asarray(view.target_world_m), ground, centred=False)
    view.apply(scene.viewer)
    scene.animate(series, base if follow else None, ground)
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
    """Write :func:`animation_html` to ``path`` atomically
    (:func:`quadmanip._files.atomic_write`); returns the path."""
    path = Path(path)
    page = animation_html(model, t_s, q, fps=fps, trail=trail, title=title, **kwargs)
    if not path.parent.is_dir():
        raise OutputError(f"cannot write {str(path)!r}: folder {str(path.parent)!r} does not exist")
    return atomic_write_text(path, page)


def static_scene_html(
    model: QuadManipModel,
    q: np.ndarray,
    title: str | None = None,
    *,
    camera: CameraView | None = None,
    follow: bool = True,
    ground_height_m: float | None = None,
) -> str:
    """A self-contained HTML page of one configuration ``q`` (no animation, no trail).

    ``camera``, ``follow`` and ``ground_height_m`` as in :func:`animation_html`: by default
    the view is centred on the vehicle's base, seen from :meth:`CameraView.following`, the
    grid at the take-off height under it.
    """
    qq = np.asarray(q, dtype=float)
    check_series(model, [0.0], qq.reshape(1, -1) if qq.ndim == 1 else qq)
    scene = _Scene(model, title or "quadmanip", title is not None, show_robot=True)
    scene.viz.display(qq)
    base = base_positions(model, qq)
    ground = grid_height_m(model, ground_height_m)
    if follow:
        view = CameraView((0.0, 0.0, 0.0), (camera or CameraView.following()).offset_world_m)
        set_centre(scene.viewer, base[0], ground)
    else:
        view = camera or CameraView.framing(base)
        place_grid(scene.viewer, np.asarray(view.target_world_m), ground, centred=False)
    view.apply(scene.viewer)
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
