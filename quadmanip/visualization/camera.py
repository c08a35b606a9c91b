"""Where the Meshcat camera looks from, and how it follows the vehicle.

Meshcat 0.3.2's camera is a three.js perspective camera (75° vertical field of view) driven
by orbit controls whose target stays at the world origin: the browser re-aims the camera at
the origin on every render, and there is no command to move the target. Moving the frame
``/Cameras/default`` therefore only translates the camera while it keeps looking at the
origin; it does not keep a flying vehicle in view.

What keeps the vehicle at the centre is the reverse move: the scene is drawn **centred on the
vehicle**. The frames that hold the world's content, :data:`CENTRED_NODES` (``/meshcat``,
under which the robot, its trail and anything drawn with the visualizer live, Meshcat's
``/Axes``, and its ``/Grid``, placed as said below), are translated by ``-p``, where ``p`` is
the base position (world frame) [m]. Relative positions are unchanged, so the picture is
exactly what a camera translating with the vehicle sees: the ground grid and the trail move
past, the vehicle stays where the orbit target is, and the camera keeps its offset (seen from
slightly above, front right, :data:`FOLLOW_OFFSET_WORLD_M`). Dragging the view orbits about
the vehicle.

The ground grid is the exception. Meshcat's own ``/Grid`` is a 20 m square around the world
origin whose lines run its whole width, so the camera, a few decimetres above it, is inside
the span of most of them; a renderer that drops a line with an end behind the camera (the
headless Chromium of the tests does) draws only the few lines entirely in front of it: a band
near the horizon, never under the vehicle. :func:`draw_grid` replaces it by the same grid cut
into :data:`GRID_SPACING_M` pieces (each piece is drawn or not on its own). It is drawn **at
the ground's height** (:attr:`quadmanip.scenario.Ground.height_m`, the take-off
height by default), **under the vehicle**: its centre is the grid point nearest below the
base (:func:`grid_position`), so its lines stay at fixed world positions (multiples of
:data:`GRID_SPACING_M`) and move past as the vehicle drifts, and the height above them reads
the vehicle's height above the ground.

The live viewer sets those transforms at every sample; an animation page carries them as
animation tracks, one key per frame.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ..errors import ParameterError
from .recording import RecordingWindow

__all__ = [
    "CENTRED_NODES",
    "FOLLOW_DISTANCE_M",
    "FOLLOW_OFFSET_WORLD_M",
    "CameraView",
    "centring_matrix",
    "set_centre",
    "GRID_NODE",
    "GRID_SPACING_M",
    "grid_position",
    "place_grid",
    "draw_grid",
]

GRID_NODE = "/Grid"
"""Meshcat's ground grid (a 20 m square of 0.5 m squares in its plane z = 0)."""
GRID_SPACING_M = 0.5
"""Side [m] of the squares of Meshcat's grid (``THREE.GridHelper(20, 40)``)."""
CENTRED_NODES = ("/meshcat", GRID_NODE, "/Axes")
"""Meshcat frames moved to draw the scene centred on the point ``p``: ``/meshcat`` and
``/Axes`` translated by ``-p``, the grid to :func:`grid_position`."""

_VEHICLE_HALF_SPAN_M = 0.3
"""Half the extent [m] kept around the base path when framing the camera (mesh + arm)."""
_VERTICAL_FOV_RAD = np.deg2rad(75.0)
"""Meshcat's default camera: a perspective camera with a 75° vertical field of view."""
_VIEW_DIRECTION = np.array([0.75, 0.55, 0.37]) / np.linalg.norm([0.75, 0.55, 0.37])
"""From the target towards the camera: front right, 21.7° above the horizontal."""

FOLLOW_DISTANCE_M = 0.6
"""Distance [m] from the vehicle's base to a following camera. The view is then about 0.9 m
high at the vehicle; the vehicle (0.45 m across the rotors) spans about 30 % of the width of
a 900 x 650 px window and covers about 2.5 % of its pixels."""
FOLLOW_OFFSET_WORLD_M = tuple(float(c) for c in FOLLOW_DISTANCE_M * _VIEW_DIRECTION)
"""Camera position relative to the vehicle's base (world frame, z up) [m] when following."""


@dataclass(frozen=True)
class CameraView:
    """Where the Meshcat camera looks from.

    Attributes:
        target_world_m: Point the camera orbits and looks at (world frame) [m].
        offset_world_m: Camera position relative to the target (world frame, z up) [m].
    """

    target_world_m: tuple[float, float, float]
    offset_world_m: tuple[float, float, float]

    def __post_init__(self) -> None:
        for name in ("target_world_m", "offset_world_m"):
            value = np.asarray(getattr(self, name), dtype=float)
            if value.shape != (3,) or not np.all(np.isfinite(value)):
                raise ParameterError(f"{name} must be 3 finite numbers [m]; got {value!r}")
        if np.linalg.norm(self.offset_world_m) <= 0.0:
            raise ParameterError("offset_world_m must not be zero: the camera needs a distance")

    @classmethod
    def framing(cls, base_positions_world_m: np.ndarray) -> CameraView:
        """A view of the whole base path (plus the vehicle's span) from the front-right,
        slightly above; the target is the centre of the path's bounding box."""
        p = np.asarray(base_positions_world_m, dtype=float).reshape(-1, 3)
        lo, hi = p.min(axis=0), p.max(axis=0)
        centre = 0.5 * (lo + hi)
        half = 0.5 * float(np.max(hi - lo)) + _VEHICLE_HALF_SPAN_M
        distance = max(0.75, 1.15 * half / np.tan(0.5 * _VERTICAL_FOV_RAD))
        offset = distance * _VIEW_DIRECTION
        return cls(tuple(float(x) for x in centre), tuple(float(x) for x in offset))

    @classmethod
    def following(cls, distance_m: float = FOLLOW_DISTANCE_M) -> CameraView:
        """The view of a camera following the vehicle: ``distance_m`` [m] from the base,
        front right, slightly above; its target is the vehicle (the origin of the centred
        scene, see the module docstring)."""
        d = float(distance_m)
        if not np.isfinite(d) or d <= 0.0:
            raise ParameterError(f"distance_m must be a finite number > 0 [m]; got {distance_m!r}")
        return cls((0.0, 0.0, 0.0), tuple(float(c) for c in d * _VIEW_DIRECTION))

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


def centring_matrix(centre_world_m: np.ndarray) -> np.ndarray:
    """The 4x4 homogeneous transform (a translation by ``-centre_world_m`` [m]) that the
    frames :data:`CENTRED_NODES` get to draw the scene centred on ``centre_world_m``."""
    m = np.eye(4)
    m[:3, 3] = -np.asarray(centre_world_m, dtype=float).reshape(3)
    return m


GRID_HALF_SIZE_M = 10.0
"""Half the side [m] of the ground grid (Meshcat's: 20 m)."""
GRID_COLOR = 0x8C8C8C
"""Colour of the ground grid's lines (a mid grey, as Meshcat's)."""


def grid_segments_m() -> np.ndarray:
    """(3, 2 K) float32 end points [m] of the ground grid's pieces, in its plane z = 0: the
    lines x, y = k · :data:`GRID_SPACING_M` for |k| ≤ 20, each cut into pieces one square
    long."""
    n = int(round(GRID_HALF_SIZE_M / GRID_SPACING_M))
    ticks = GRID_SPACING_M * np.arange(-n, n + 1)
    starts, ends = ticks[:-1], ticks[1:]
    lines, pieces = np.repeat(ticks, starts.size), np.tile(starts, ticks.size)
    stops = np.tile(ends, ticks.size)
    zero = np.zeros_like(lines)
    along_x = np.stack([np.stack([pieces, lines, zero]), np.stack([stops, lines, zero])], axis=2)
    along_y = np.stack([np.stack([lines, pieces, zero]), np.stack([lines, stops, zero])], axis=2)
    points = np.concatenate([along_x, along_y], axis=1).reshape(3, -1)  # start, end, ...
    return np.ascontiguousarray(points.astype(np.float32))


def draw_grid(viewer: Any) -> None:
    """Replace Meshcat's grid object in ``viewer`` (a ``meshcat.Visualizer``) by
    :func:`grid_segments_m` (same size, spacing and plane; see the module docstring)."""
    import meshcat.geometry as mg

    viewer[GRID_NODE].set_object(
        mg.LineSegments(mg.PointsGeometry(grid_segments_m()),
                        mg.LineBasicMaterial(color=GRID_COLOR))  # fmt: skip
    )


def grid_position(
    under_world_m: np.ndarray, ground_height_m: float | None, centred: bool = True
) -> np.ndarray:
    """Where Meshcat's grid is drawn [m] (its node's translation): centred on the grid point
    nearest to ``under_world_m`` horizontally (multiples of :data:`GRID_SPACING_M`, so its
    lines keep their world positions), at world height ``ground_height_m`` (``None``: no
    ground, world z = 0). With ``centred`` (the scene drawn centred on ``under_world_m``) the
    position is relative to that point, as the scene's other frames are."""
    p = np.asarray(under_world_m, dtype=float).reshape(3)
    z = 0.0 if ground_height_m is None else float(ground_height_m)
    grid = np.array([*(GRID_SPACING_M * np.round(p[:2] / GRID_SPACING_M)), z])
    return grid - p if centred else grid


def place_grid(
    viewer: Any, under_world_m: np.ndarray, ground_height_m: float | None, centred: bool
) -> None:
    """Move the grid of the ``meshcat.Visualizer`` ``viewer`` to :func:`grid_position`."""
    m = np.eye(4)
    m[:3, 3] = grid_position(under_world_m, ground_height_m, centred)
    viewer[GRID_NODE].set_transform(m)


def set_centre(
    viewer: Any, centre_world_m: np.ndarray, ground_height_m: float | None = None
) -> None:
    """Draw the scene of the ``meshcat.Visualizer`` ``viewer`` centred on ``centre_world_m``
    (world frame) [m]: the camera's orbit target is then that point; the grid lies under it
    at ``ground_height_m`` [m] (:func:`grid_position`)."""
    m = centring_matrix(centre_world_m)
    for node in CENTRED_NODES:
        if node == GRID_NODE:
            place_grid(viewer, centre_world_m, ground_height_m, centred=True)
        else:
            viewer[node].set_transform(m)
