"""An offscreen RGB image of the vehicle, for Gymnasium's ``render_mode="rgb_array"``.

:class:`SnapshotRenderer` draws one configuration into a NumPy ``uint8`` array of shape
``(height_px, width_px, 3)`` with matplotlib's Agg canvas (no display, no pyplot state: one
:class:`matplotlib.figure.Figure` per renderer, its artists updated in place at every frame)
and Pinocchio's forward kinematics on a private ``pin.Data`` of the model. :func:`render_rgb`
draws one image in one call.

What is drawn (world frame, z up):

* the base: four rotor arms from the base origin O to the rotor hubs (frames ``rotor_1..4``
  of the URDF; for a URDF without them, the "+" layout at the parameters' arm length), dark
  grey, and a rotor disc of radius :data:`ROTOR_DISC_RADIUS_FRACTION` of the arm length
  around each hub, in the rotor plane, in pure blue :data:`ROTOR_DISC_RGB`, drawn over the
  rotor arms and the arm's links (the camera is above the rotor plane);
* the arm: a polyline through O, the joints ``arm_yaw``, ``arm_shoulder``, ``arm_elbow`` and
  the ``end_effector`` frame, orange;
* the end effector (where the load hangs) as a disc marker in pure red :data:`END_EFFECTOR_RGB`,
  a colour used by nothing else, drawn last (always visible);
* the reference position (hollow green circle) and a target point (magenta cross), if given;
* the ground as a grid of :data:`GRID_SPACING_M` squares at the ground height, its lines at
  fixed world positions (they move past as the vehicle drifts), drawn when the ground lies
  inside the view box;
* the time ``t = ... s`` in the top-left corner, if given.

The camera follows the vehicle: the view box is the cube of half side
:data:`VIEW_HALF_EXTENT_M` centred on the base position, seen from azimuth
:data:`CAMERA_AZIMUTH_DEG` and elevation :data:`CAMERA_ELEVATION_DEG` (front right, slightly
above, like the Meshcat pages' following camera): the base is drawn at the image centre and
the image's shorter side spans about ``2 * VIEW_HALF_EXTENT_M`` at the base, so the vehicle
is always in the picture.
:meth:`SnapshotRenderer.project` gives the pixel where a world point is drawn.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pinocchio as pin
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from mpl_toolkits.mplot3d import art3d, proj3d

from .. import _validate as val
from .. import quaternion as quat
from .. import urdf as urdf_mod
from ..errors import ModelError, ParameterError, StateError
from ..model import QuadManipModel
from ..params import RotorParams
from .meshcat_viewer import base_positions, grid_height_m

__all__ = [
    "VIEWS",
    "VIEW_HALF_EXTENT_M",
    "CAMERA_AZIMUTH_DEG",
    "CAMERA_ELEVATION_DEG",
    "GRID_SPACING_M",
    "END_EFFECTOR_RGB",
    "ROTOR_DISC_RGB",
    "ROTOR_DISC_RADIUS_FRACTION",
    "SnapshotRenderer",
    "render_rgb",
]

VIEWS = ("perspective", "orthographic")
"""``perspective``: a perspective projection (focal length 1, a 90° field of view);
``orthographic``: a parallel projection (sizes do not shrink with distance)."""
VIEW_HALF_EXTENT_M = 0.75
"""Half side [m] of the view box, a cube centred on the base position."""
CAMERA_AZIMUTH_DEG = 36.0
"""Camera azimuth [deg] about the world z axis, from +x towards +y (front right)."""
CAMERA_ELEVATION_DEG = 22.0
"""Camera elevation [deg] above the horizontal plane."""
GRID_SPACING_M = 0.25
"""Side [m] of the ground grid's squares."""
END_EFFECTOR_RGB = (255, 0, 0)
"""Colour of the end-effector marker (pure red, used by nothing else in the picture)."""
ROTOR_DISC_RGB = (0, 0, 255)
"""Colour of the rotor discs (pure blue, used by nothing else in the picture)."""
ROTOR_DISC_RADIUS_FRACTION = 0.4
"""Radius of a drawn rotor disc as a fraction of the rotor arm length [-]."""

_BACKGROUND_RGB = (255, 255, 255)
_GRID_RGB = (200, 200, 200)
_ROTOR_ARM_RGB = (64, 64, 64)
_LINK_RGB = (242, 128, 26)
_REFERENCE_RGB = (0, 160, 0)
_TARGET_RGB = (200, 0, 200)
_DPI = 100.0
_FOCAL_LENGTH = 2.0
_ZOOM = 1.68
"""Box zoom: the image's shorter side spans about 2 x VIEW_HALF_EXTENT_M at the base."""
_DISC_SEGMENTS = 24
_MAX_SIZE_PX = 8192


def _rgb(c: tuple[int, int, int]) -> tuple[float, float, float]:
    return (c[0] / 255.0, c[1] / 255.0, c[2] / 255.0)


def _size_px(name: str, value: Any) -> int:
    """A pixel count in [1, 8192], or :class:`ParameterError` naming ``name`` and the value."""
    accepted = f"an integer in [1, {_MAX_SIZE_PX}] px"
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        raise ParameterError(f"{name} must be {accepted}; got {value!r} ({type(value).__name__})")
    if not 1 <= int(value) <= _MAX_SIZE_PX:
        raise ParameterError(f"{name} must be {accepted}; got {value!r}")
    return int(value)


class SnapshotRenderer:
    """Renders configurations of one vehicle into RGB arrays, reusing one figure.

    Args:
        model: The vehicle (its Pinocchio model gives the geometry; it is not modified, the
            kinematics run on a private ``pin.Data``).
        width_px, height_px: Size of the images [px], integers in [1, 8192].
        view: One of :data:`VIEWS` (``"perspective"`` by default).
        ground_height_m: World z of the ground [m]; ``None``: the take-off height of the
            model (:func:`~quadmanip.visualization.meshcat_viewer.grid_height_m`).

    Raises :class:`~quadmanip.errors.ParameterError` (a ``ValueError``) for a bad size, view
    or ground height, naming the value and what is accepted.
    """

    def __init__(
        self,
        model: QuadManipModel,
        *,
        width_px: int = 480,
        height_px: int = 360,
        view: str = "perspective",
        ground_height_m: float | None = None,
    ):
        if not isinstance(model, QuadManipModel):
            raise ParameterError(f"model must be a QuadManipModel; got {type(model).__name__}")
        self.width_px = _size_px("width_px", width_px)
        self.height_px = _size_px("height_px", height_px)
        if not isinstance(view, str) or view not in VIEWS:
            raise ParameterError(f"view must be one of {VIEWS}; got {view!r}")
        self.view = view
        self.ground_height_m = grid_height_m(model, ground_height_m)
        self.model = model
        self._data = model.model.createData()
        self._rotor_hubs_base_m, self._rotor_frame_ids = self._rotor_hubs(model)
        arm_length = float(np.mean(np.linalg.norm(self._rotor_hubs_base_m, axis=1)))
        self._disc_radius_m = ROTOR_DISC_RADIUS_FRACTION * arm_length
        angles = np.linspace(0.0, 2.0 * np.pi, _DISC_SEGMENTS, endpoint=False)
        self._disc_circle_base_m = self._disc_radius_m * np.stack(
            [np.cos(angles), np.sin(angles), np.zeros_like(angles)], axis=1
        )
        self._arm_joint_ids = model.layout.arm_joint_ids
        self._ee_frame_id = model.end_effector_frame_id
        self._centre_world_m = np.zeros(3)
        self._build_figure()

    # ------------------------------------------------------------------------ geometry
    @staticmethod
    def _rotor_hubs(model: QuadManipModel) -> tuple[np.ndarray, list[int] | None]:
        """Rotor hub positions in the base frame [m] (4, 3), and their frame ids if the URDF
        has the ``rotor_k`` frames (else ``None``: the "+" layout at the arm length)."""
        try:
            ids = [model.frame_id(name) for name in urdf_mod.ROTOR_LINKS]
        except ModelError:
            ids = None
        if ids is not None:
            data = model.model.createData()
            pin.framesForwardKinematics(model.model, data, pin.neutral(model.model))
            base = data.oMf[model.base_frame_id]
            hubs = np.array([base.actInv(data.oMf[i]).translation for i in ids])
            return hubs, ids
        d = (model.params.rotors if model.params else RotorParams()).arm_length_m
        return np.array([[-d, 0.0, 0.0], [0.0, d, 0.0], [d, 0.0, 0.0], [0.0, -d, 0.0]]), None

    # ------------------------------------------------------------------------ the figure
    def _build_figure(self) -> None:
        self.figure = Figure(
            figsize=(self.width_px / _DPI, self.height_px / _DPI),
            dpi=_DPI,
            facecolor=_rgb(_BACKGROUND_RGB),
        )
        self.canvas = FigureCanvasAgg(self.figure)
        ax = self.figure.add_axes(
            (0.0, 0.0, 1.0, 1.0),
            projection="3d",
            proj_type="persp" if self.view == "perspective" else "ortho",
            computed_zorder=False,
        )
        ax.set_facecolor(_rgb(_BACKGROUND_RGB))
        ax.set_axis_off()
        ax.view_init(elev=CAMERA_ELEVATION_DEG, azim=CAMERA_AZIMUTH_DEG)
        if self.view == "perspective":
            ax.set_proj_type("persp", focal_length=_FOCAL_LENGTH)
        ax.set_box_aspect((1.0, 1.0, 1.0), zoom=_ZOOM)
        self.axes = ax
        self._set_limits(self._centre_world_m)
        # mplot3d draws the box centre a few pixels off the axes' centre: shift the axes so
        # that the base (the box centre) is at the image centre.
        self.canvas.draw()
        row, col = self.project(self._centre_world_m)
        d_row, d_col = row - (self.height_px - 1) / 2, col - (self.width_px - 1) / 2
        ax.set_position((-d_col / self.width_px, d_row / self.height_px, 1.0, 1.0))
        self._grid = art3d.Line3DCollection(
            [], colors=[_rgb(_GRID_RGB)], linewidths=1.0, antialiaseds=False, zorder=1
        )
        ax.add_collection3d(self._grid, autolim=False)
        self._discs = art3d.Poly3DCollection(
            [np.zeros((_DISC_SEGMENTS, 3))] * 4,
            facecolors=[_rgb(ROTOR_DISC_RGB)],
            edgecolors=[_rgb(ROTOR_DISC_RGB)],
            linewidths=0.5,
            zorder=4,
        )
        ax.add_collection3d(self._discs, autolim=False)
        self._rotor_arms = art3d.Line3DCollection(
            [np.zeros((2, 3))] * 4, colors=[_rgb(_ROTOR_ARM_RGB)], linewidths=2.5, zorder=2
        )
        ax.add_collection3d(self._rotor_arms, autolim=False)
        zero = [0.0]
        (self._links,) = ax.plot(
            [0.0] * 5, [0.0] * 5, [0.0] * 5, color=_rgb(_LINK_RGB), linewidth=3.0,
            solid_capstyle="round", zorder=3,
        )  # fmt: skip
        (self._reference,) = ax.plot(
            zero, zero, zero, linestyle="none", marker="o", markersize=9, markerfacecolor="none",
            markeredgecolor=_rgb(_REFERENCE_RGB), markeredgewidth=2.0, zorder=5,
        )  # fmt: skip
        (self._target,) = ax.plot(
            zero, zero, zero, linestyle="none", marker="X", markersize=9,
            color=_rgb(_TARGET_RGB), zorder=6,
        )  # fmt: skip
        (self._end_effector,) = ax.plot(
            zero, zero, zero, linestyle="none", marker="o", markersize=7,
            markerfacecolor=_rgb(END_EFFECTOR_RGB), markeredgecolor=_rgb(END_EFFECTOR_RGB),
            markeredgewidth=0.0, zorder=7,
        )  # fmt: skip
        self._time = self.figure.text(
            0.02, 0.97, "", ha="left", va="top", fontsize=10, color="black", zorder=8
        )

    def _set_limits(self, centre_world_m: np.ndarray) -> None:
        e = VIEW_HALF_EXTENT_M
        cx, cy, cz = (float(c) for c in centre_world_m)
        self.axes.set_xlim3d(cx - e, cx + e)
        self.axes.set_ylim3d(cy - e, cy + e)
        self.axes.set_zlim3d(cz - e, cz + e)
        self._centre_world_m = np.array([cx, cy, cz])

    def _grid_segments(self, centre_world_m: np.ndarray) -> list[np.ndarray]:
        """Grid lines at multiples of :data:`GRID_SPACING_M` inside the view square, at the
        ground height; none if the ground is outside the view box."""
        e = VIEW_HALF_EXTENT_M
        z = self.ground_height_m
        cx, cy, cz = centre_world_m
        if not cz - e <= z <= cz + e:
            return []
        segments = []
        for axis, c in ((0, cx), (1, cy)):
            lo, hi = c - e, c + e
            first = math.ceil(lo / GRID_SPACING_M)
            last = math.floor(hi / GRID_SPACING_M)
            other = cy if axis == 0 else cx
            for k in range(first, last + 1):
                s = k * GRID_SPACING_M
                if axis == 0:  # a line of constant x
                    segments.append(np.array([[s, other - e, z], [s, other + e, z]]))
                else:  # a line of constant y
                    segments.append(np.array([[other - e, s, z], [other + e, s, z]]))
        return segments

    # ------------------------------------------------------------------------ inputs
    def _configuration(self, q: Any) -> np.ndarray:
        nq = self.model.layout.nq
        q = val.array(
            f"q (configuration, nq = {nq}: "
            f"{'base position [m], ' if self.model.root == 'free_flyer' else ''}"
            "base quaternion xyzw, 3 arm angles [rad])",
            q,
            (nq,),
            StateError,
        )
        quat.check_unit(self.model.base_quat_wxyz(q), "base quaternion of q")
        return q

    @staticmethod
    def _point(name: str, value: Any) -> np.ndarray | None:
        if value is None:
            return None
        return val.array(name, value, (3,), ParameterError, "[m] (world frame)")

    # ------------------------------------------------------------------------ drawing
    def render(
        self,
        q: Any,
        *,
        reference_world_m: Any = None,
        target_world_m: Any = None,
        t_s: float | None = None,
    ) -> np.ndarray:
        """The image of configuration ``q``: a new ``uint8`` array (height_px, width_px, 3).

        Args:
            q: (nq,) Pinocchio configuration: base position in the world frame [m], base
                orientation as the ``(x, y, z, w)`` unit quaternion (base to world), the 3 arm
                angles [rad] (a pivot model has no position: its base is at the origin).
            reference_world_m: (3,) reference position in the world frame [m], or ``None``.
            target_world_m: (3,) target point in the world frame [m], or ``None``.
            t_s: Time [s] written in the corner, or ``None`` (no text).

        Raises :class:`~quadmanip.errors.StateError` for a bad ``q`` (wrong length, NaN or
        inf, non-unit quaternion) and :class:`~quadmanip.errors.ParameterError` for a bad
        point or time; both are ``ValueError`` and name the value and what is accepted.
        """
        q = self._configuration(q)
        reference = self._point("reference_world_m", reference_world_m)
        target = self._point("target_world_m", target_world_m)
        if t_s is not None:
            t_s = val.real("t_s", t_s, "a finite time [s] or None")
        model, data = self.model.model, self._data
        pin.framesForwardKinematics(model, data, q)
        base = data.oMi[self.model.layout.root_joint_id]
        centre = base_positions(self.model, q)[0]
        self._set_limits(centre)
        rot, origin = base.rotation, base.translation
        if self._rotor_frame_ids is not None:
            hubs = np.array([data.oMf[i].translation for i in self._rotor_frame_ids])
        else:
            hubs = origin + self._rotor_hubs_base_m @ rot.T
        circle = self._disc_circle_base_m @ rot.T
        self._discs.set_verts([hub + circle for hub in hubs])
        self._rotor_arms.set_segments([np.array([origin, hub]) for hub in hubs])
        ee = data.oMf[self._ee_frame_id].translation
        chain = np.array([origin, *(data.oMi[j].translation for j in self._arm_joint_ids), ee])
        self._links.set_data_3d(chain[:, 0], chain[:, 1], chain[:, 2])
        self._end_effector.set_data_3d([ee[0]], [ee[1]], [ee[2]])
        for artist, point in ((self._reference, reference), (self._target, target)):
            artist.set_visible(point is not None)
            if point is not None:
                artist.set_data_3d([point[0]], [point[1]], [point[2]])
        self._grid.set_segments(self._grid_segments(centre))
        self._time.set_text("" if t_s is None else f"t = {t_s:.2f} s")
        self.canvas.draw()
        rgba = np.asarray(self.canvas.buffer_rgba())
        image = np.array(rgba[..., :3], dtype=np.uint8)
        if image.shape != (self.height_px, self.width_px, 3):  # a rounding of the figure size
            out = np.full((self.height_px, self.width_px, 3), _BACKGROUND_RGB, dtype=np.uint8)
            h, w = min(image.shape[0], self.height_px), min(image.shape[1], self.width_px)
            out[:h, :w] = image[:h, :w]
            image = out
        return image

    def project(self, points_world_m: Any) -> np.ndarray:
        """Pixel ``(row, col)`` where world points are drawn, in the view of the last
        :meth:`render` (before any, the view centred on the world origin).

        ``points_world_m`` is (3,) or (N, 3), world frame [m]; returns (2,) or (N, 2) floats:
        row 0 is the top of the image, col 0 its left, and the centre of pixel ``(i, j)`` is
        at ``(i, j)`` (Agg draws a marker's centre at a whole pixel, within 1 px of the
        projected point). Uses matplotlib's own transforms (``proj3d.proj_transform`` with the
        axes' ``get_proj()``, then ``transData``).
        """
        pts = np.asarray(points_world_m, dtype=float)
        single = pts.ndim == 1
        pts = np.atleast_2d(pts)
        if pts.ndim != 2 or pts.shape[1] != 3 or not np.all(np.isfinite(pts)):
            raise ParameterError(
                f"points_world_m must be finite, of shape (3,) or (N, 3) [m]; got shape "
                f"{np.shape(points_world_m)}"
            )
        x, y, _ = proj3d.proj_transform(pts[:, 0], pts[:, 1], pts[:, 2], self.axes.get_proj())
        display = self.axes.transData.transform(np.column_stack([x, y]))
        # Agg's pixel (row i, col j) covers display x in [j, j+1], y in [H-i-1, H-i].
        height = self.figure.bbox.height
        rc = np.column_stack([height - display[:, 1] - 0.5, display[:, 0] - 0.5])
        return rc[0] if single else rc

    def close(self) -> None:
        """Drop the figure's artists (the renderer is not usable afterwards)."""
        self.figure.clear()


def render_rgb(model: QuadManipModel, q: Any, **kw: Any) -> np.ndarray:
    """One image of configuration ``q`` (see :meth:`SnapshotRenderer.render`).

    Keywords ``width_px``, ``height_px``, ``view`` and ``ground_height_m`` go to
    :class:`SnapshotRenderer`; ``reference_world_m``, ``target_world_m`` and ``t_s`` to
    :meth:`SnapshotRenderer.render`. Builds a renderer per call: for a sequence, keep one
    :class:`SnapshotRenderer`.
    """
    render_keys = ("reference_world_m", "target_world_m", "t_s")
    render_kw = {k: kw.pop(k) for k in render_keys if k in kw}
    return SnapshotRenderer(model, **kw).render(q, **render_kw)
