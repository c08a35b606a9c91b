"""The offscreen image of the vehicle (quadmanip.visualization.snapshot).

Geometry is checked against Pinocchio: the end-effector marker, found by its own colour, is
where the renderer's projection puts the end effector's world position computed by forward
kinematics on a Data of our own; an arm angle moves it by the projected amount and leaves
the rotor discs (found by their colour) in place.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from quadmanip.model import QuadManipModel
from quadmanip.visualization import snapshot as snap
from quadmanip.visualization.snapshot import SnapshotRenderer, render_rgb

MARKER_TOL_PX = 1.5
"""Agg draws a marker's centre at a whole pixel: within 1 px of the projected point."""


@pytest.fixture(scope="module")
def model() -> QuadManipModel:
    return QuadManipModel.from_params()


@pytest.fixture(scope="module")
def renderer(model) -> SnapshotRenderer:
    return SnapshotRenderer(model)


def _mask(img: np.ndarray, rgb) -> np.ndarray:
    return np.all(img == np.array(rgb, dtype=np.uint8), axis=2)


def _centroid(img: np.ndarray, rgb) -> np.ndarray:
    mask = _mask(img, rgb)
    assert mask.any(), f"no pixel of colour {rgb}"
    return np.argwhere(mask).mean(axis=0)


def _random_q(model, rng) -> np.ndarray:
    """A configuration with the base tilted by up to about 40°, anywhere in a 6 m box."""
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    angle = rng.uniform(0.0, 0.7)
    quat_wxyz = np.r_[np.cos(angle / 2), np.sin(angle / 2) * axis]
    lo, hi = model.arm_joint_limits_rad.T
    arm = rng.uniform(np.maximum(lo, -1.4), np.minimum(hi, 1.4))
    return model.configuration(rng.uniform(-3.0, 3.0, 3), quat_wxyz, arm)


def _ee_world(model, q) -> np.ndarray:
    data = model.model.createData()
    pin.framesForwardKinematics(model.model, data, q)
    return data.oMf[model.model.getFrameId("end_effector")].translation.copy()


@pytest.mark.parametrize("view", snap.VIEWS)
def test_end_effector_marker_is_at_the_pinocchio_end_effector(model, view):
    r = SnapshotRenderer(model, view=view)
    rng = np.random.default_rng(7)
    separations = []
    for _ in range(12):
        q = _random_q(model, rng)
        img = r.render(q)
        ee = r.project(_ee_world(model, q))
        base = r.project(q[:3])
        mask = _mask(img, snap.END_EFFECTOR_RGB)
        assert mask.sum() >= 30, "the end-effector marker is not fully drawn"
        got = np.argwhere(mask).mean(axis=0)
        assert np.linalg.norm(got - ee) <= MARKER_TOL_PX, (q, got, ee)
        separations.append(np.linalg.norm(ee - base))
    # the check discriminates: the end effector is drawn well away from the base
    assert np.median(separations) > 15.0, separations


def test_the_camera_follows_the_base_at_the_documented_extent(model, renderer):
    rng = np.random.default_rng(3)
    h, w = renderer.height_px, renderer.width_px
    for _ in range(3):
        q = _random_q(model, rng)
        renderer.render(q)
        row, col = renderer.project(q[:3])
        assert abs(row - (h - 1) / 2) < 0.5 and abs(col - (w - 1) / 2) < 0.5  # the centre
        # a horizontal segment of 2 x extent across the line of sight spans about the
        # image's shorter side
        az = np.deg2rad(snap.CAMERA_AZIMUTH_DEG)
        across = snap.VIEW_HALF_EXTENT_M * np.array([-np.sin(az), np.cos(az), 0.0])
        ends = renderer.project(np.array([q[:3] - across, q[:3] + across]))
        span = np.linalg.norm(ends[1] - ends[0])
        assert 0.9 * min(h, w) < span < 1.1 * min(h, w), span


def test_an_arm_angle_moves_the_marker_by_its_projection_and_not_the_rotor_discs(model, renderer):
    tilt = 0.2
    quat_wxyz = (np.cos(tilt / 2), np.sin(tilt / 2), 0.0, 0.0)
    q0 = model.configuration((0.4, -0.2, 1.0), quat_wxyz, (0.0, 0.0, 0.0))
    q1 = q0.copy()
    q1[model.layout.arm_q.start + 1] += 1.0  # the shoulder only
    img0, img1 = renderer.render(q0), renderer.render(q1)
    p0 = renderer.project(_ee_world(model, q0))
    p1 = renderer.project(_ee_world(model, q1))
    c0, c1 = _centroid(img0, snap.END_EFFECTOR_RGB), _centroid(img1, snap.END_EFFECTOR_RGB)
    assert np.linalg.norm(p1 - p0) > 12.0  # the move is large against the tolerance
    assert np.linalg.norm((c1 - c0) - (p1 - p0)) <= 2 * MARKER_TOL_PX, (c1 - c0, p1 - p0)
    d0, d1 = _mask(img0, snap.ROTOR_DISC_RGB), _mask(img1, snap.ROTOR_DISC_RGB)
    assert d0.sum() > 200
    assert np.array_equal(d0, d1)  # the discs, drawn over the arm, do not move


def test_rotor_discs_sit_on_the_pinocchio_rotor_hubs(model, renderer):
    """Each disc (the disc-coloured pixels nearest to one projected hub) is centred on the
    projection of that rotor's hub frame, computed with Pinocchio."""
    rng = np.random.default_rng(11)
    for _ in range(4):
        q = _random_q(model, rng)
        tilt = 0.25
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        q[model.layout.base_quat_xyzw] = np.r_[np.sin(tilt / 2) * axis, np.cos(tilt / 2)]
        img = renderer.render(q)
        data = model.model.createData()
        pin.framesForwardKinematics(model.model, data, q)
        hubs = [data.oMf[model.model.getFrameId(f"rotor_{k}")].translation for k in range(1, 5)]
        hubs_px = renderer.project(np.array(hubs))
        pixels = np.argwhere(_mask(img, snap.ROTOR_DISC_RGB))
        owner = np.argmin(np.linalg.norm(pixels[:, None, :] - hubs_px[None], axis=2), axis=1)
        for k, hub in enumerate(hubs_px):
            mine = pixels[owner == k]
            assert len(mine) > 50, (q, k, len(mine))
            assert np.linalg.norm(mine.mean(axis=0) - hub) <= 3.0, (q, k, mine.mean(0), hub)
        # and nothing of a disc is drawn far from the hubs (a disc is ~13 px in radius)
        assert np.max(np.min(np.linalg.norm(pixels[:, None] - hubs_px[None], axis=2), 1)) < 20


def test_reference_and_target_markers_are_at_their_projections(model, renderer):
    q = model.configuration((1.0, 2.0, 1.5), (1.0, 0.0, 0.0, 0.0), (0.0, 0.5, 0.5))
    reference, target = np.array([1.3, 2.1, 1.2]), np.array([0.7, 1.7, 1.9])
    img = renderer.render(q, reference_world_m=reference, target_world_m=target)
    for rgb, point in ((snap._REFERENCE_RGB, reference), (snap._TARGET_RGB, target)):
        assert np.linalg.norm(_centroid(img, rgb) - renderer.project(point)) <= 2.0
    plain = renderer.render(q)
    assert not _mask(plain, snap._REFERENCE_RGB).any() and not _mask(plain, snap._TARGET_RGB).any()


def test_the_ground_grid_is_drawn_at_the_ground_height_only_when_in_view(model):
    r = SnapshotRenderer(model, ground_height_m=0.0)
    near = r.render(model.configuration((0.1, 0.1, 0.4)))
    grid = _mask(near, snap._GRID_RGB)
    assert grid.sum() > 500
    # a grid line point (x = 0 m, on the ground) is drawn in the grid's colour nearby
    row, col = r.project(np.array([0.0, 0.4, 0.0]))
    pixels = np.argwhere(grid)
    assert np.min(np.linalg.norm(pixels - (row, col), axis=1)) <= 1.5
    far = r.render(model.configuration((0.1, 0.1, 5.0)))
    assert not _mask(far, snap._GRID_RGB).any()


def test_the_time_is_written_in_the_top_left_corner(model, renderer):
    q = model.configuration((0.0, 0.0, 1.0))
    without, with_time = renderer.render(q), renderer.render(q, t_s=12.5)
    changed = np.argwhere(np.any(without != with_time, axis=2))
    assert changed.size
    h, w = renderer.height_px, renderer.width_px
    assert changed[:, 0].max() < 0.15 * h and changed[:, 1].max() < 0.4 * w


def test_size_dtype_determinism_and_no_artist_leak(model):
    r = SnapshotRenderer(model, width_px=333, height_px=201)
    rng = np.random.default_rng(5)
    q = _random_q(model, rng)
    a = r.render(q, reference_world_m=q[:3] + 0.1, t_s=0.5)
    assert a.dtype == np.uint8 and a.shape == (201, 333, 3)
    other = r.render(_random_q(model, rng))
    assert not np.array_equal(a, other)
    b = r.render(q, reference_world_m=q[:3] + 0.1, t_s=0.5)
    assert np.array_equal(a, b)
    counts = (len(r.axes.get_children()), len(r.figure.get_children()))
    for k in range(50):
        r.render(_random_q(model, rng), target_world_m=(0.0, 0.0, 0.0) if k % 2 else None,
                 t_s=k * 0.02)  # fmt: skip
    assert (len(r.axes.get_children()), len(r.figure.get_children())) == counts
    assert np.array_equal(render_rgb(model, q, width_px=333, height_px=201,
                                     reference_world_m=q[:3] + 0.1, t_s=0.5), a)  # fmt: skip


def test_bad_input_raises_value_error_naming_value_and_accepted(model, renderer):
    q = model.configuration()
    with pytest.raises(ValueError, match=r"shape \(10,\).*got .*shape \(11,\)"):
        renderer.render(np.r_[q, 0.0])
    bad = q.copy()
    bad[8] = np.nan
    with pytest.raises(ValueError, match=r"must be finite.*nan"):
        renderer.render(bad)
    bad = q.copy()
    bad[3:7] = (0.0, 0.0, 0.0, 2.0)
    with pytest.raises(ValueError, match=r"unit quaternion.*norm"):
        renderer.render(bad)
    for width in (0, -5, 2.5, True):
        with pytest.raises(
            ValueError, match=rf"width_px must be an integer in \[1, 8192\] px; got {width!r}"
        ):
            SnapshotRenderer(model, width_px=width)
    with pytest.raises(ValueError, match=r"height_px .* got 0"):
        SnapshotRenderer(model, height_px=0)
    with pytest.raises(ValueError, match=r"view must be one of .*'perspective'.*got 'fisheye'"):
        SnapshotRenderer(model, view="fisheye")
    with pytest.raises(ValueError, match=r"ground_height_m .* got nan"):
        SnapshotRenderer(model, ground_height_m=float("nan"))
    with pytest.raises(ValueError, match=r"reference_world_m must be an array of shape \(3,\)"):
        renderer.render(q, reference_world_m=(1.0, 2.0))
    with pytest.raises(ValueError, match=r"target_world_m must be finite"):
        renderer.render(q, target_world_m=(1.0, np.inf, 0.0))
    with pytest.raises(ValueError, match=r"t_s must be a finite time"):
        renderer.render(q, t_s=float("nan"))


def test_the_rotor_layout_fallback_draws_the_same_base(model):
    """Without ``rotor_k`` frames the hubs come from the base-frame layout placed with the
    base pose: the same picture as from the frames."""
    q = _random_q(model, np.random.default_rng(2))
    from_frames = SnapshotRenderer(model)
    fallback = SnapshotRenderer(model)
    fallback._rotor_frame_ids = None
    assert np.array_equal(from_frames.render(q), fallback.render(q))
