"""Meshcat pages recorded in-process, their animation and trail, and the live viewer's cleanup."""

from __future__ import annotations

import contextlib
import os
import signal
import socket
from pathlib import Path
from urllib.parse import urlparse

import numpy as np
import pinocchio as pin
import pytest

from quadmanip import QuadManipModel, quaternion
from quadmanip.contact import GroundContact
from quadmanip.errors import OutputError, ParameterError, StateError
from quadmanip.scenario import Ground
from quadmanip.urdf import HECTOR_MESH_SCALE
from quadmanip.visualization import (
    CENTRED_NODES,
    FOLLOW_OFFSET_WORLD_M,
    ROBOT_NODE,
    TRAIL_NODE,
    CameraView,
    LiveViewer,
    animation_html,
    decode_commands,
    resample,
    show_model_inline,
    static_scene_html,
    write_animation_html,
)
from quadmanip.visualization.camera import GRID_NODE, GRID_SPACING_M
from quadmanip.visualization.recording import meshcat_javascript

FPS = 30.0


@pytest.fixture(scope="module")
def model() -> QuadManipModel:
    return QuadManipModel.from_params()


def hover_series(model: QuadManipModel, duration_s: float = 2.0, fps: float = FPS):
    """Hover at 1 m with a slow yaw drift while the arm swings (samples on the frame grid)."""
    t = np.arange(int(round(duration_s * fps)) + 1) / fps
    q = np.array(
        [
            model.configuration(
                (0.02 * tk, -0.01 * tk, 1.0),
                quaternion.from_axis_angle(np.array([0.0, 0.0, 1.0]), 0.2 * tk),
                (0.5 * tk, 1.2 * np.sin(0.5 * np.pi * tk), 0.5 + 0.3 * tk),
            )
            for tk in t
        ]
    )
    return t, q


def _commands_of(page: str, kind: str, path: str | None = None) -> list[dict]:
    return [
        c
        for c in decode_commands(page)
        if c["type"] == kind and (path is None or c.get("path") == path)
    ]


def _node(name: str) -> str:
    return f"/meshcat/{ROBOT_NODE}/visuals/{name}"


def _float32_array(packed: dict) -> np.ndarray:
    ext = packed["array"]
    return np.frombuffer(ext.data, dtype=np.float32)


@pytest.fixture(scope="module")
def page(model):
    t, q = hover_series(model)
    return animation_html(model, t, q, fps=FPS, title="hover <test>")


def test_page_is_self_contained(page):
    js = meshcat_javascript()
    assert js in page, "the Meshcat JavaScript must be inlined verbatim"
    rest = page.replace(js, "")
    for needle in ("http://", "https://", "ws://", "wss://", "fetch(", "<link", ".connect("):
        assert needle not in rest, f"{needle!r} found outside the inlined Meshcat JavaScript"
    assert "<script src" not in page.lower()
    assert "hover &lt;test&gt;" in page  # the title is escaped


def test_animation_has_one_keyframe_per_frame_and_follows_kinematics(model, page):
    t, q = hover_series(model)
    frames = int(np.floor((t[-1] - t[0]) * FPS + 1e-9)) + 1
    (anim,) = _commands_of(page, "set_animation")
    assert decode_commands(page)[-1]["type"] == "set_animation", "the animation must load last"
    clips = {a["path"]: a["clip"] for a in anim["animations"]}
    visual = pin.buildGeomFromUrdfString(
        model.model, model.urdf_xml, pin.GeometryType.VISUAL, package_dirs=_package_dirs()
    )
    assert set(clips) == {_node(g.name) for g in visual.geometryObjects} | set(CENTRED_NODES)
    for clip in clips.values():
        assert clip["fps"] == FPS
        for track in clip["tracks"]:
            assert [k["time"] for k in track["keys"]] == list(range(frames))
    # The base node follows q's base position; the load node sits where Pinocchio puts the load.
    base = {tr["name"]: tr["keys"] for tr in clips[_node("base_link_0")]["tracks"]}
    load = {tr["name"]: tr["keys"] for tr in clips[_node("load_0")]["tracks"]}
    for k in (0, frames // 3, frames - 1):
        np.testing.assert_allclose(base[".position"][k]["value"], q[k, :3], atol=1e-12)
        w, x, y, z = model.base_quat_wxyz(q[k])
        qa = np.array(base[".quaternion"][k]["value"])
        assert min(np.linalg.norm(qa - [x, y, z, w]), np.linalg.norm(qa + [x, y, z, w])) < 1e-9
        np.testing.assert_allclose(
            load[".position"][k]["value"], model.frame_position_world(q[k], "load"), atol=1e-12
        )
        np.testing.assert_allclose(base[".scale"][k]["value"], [HECTOR_MESH_SCALE] * 3)


def _package_dirs():
    from quadmanip.urdf import package_dirs

    return package_dirs()


def test_base_visual_is_the_scaled_hector_collada_mesh(page):
    (obj,) = _commands_of(page, "set_object", _node("base_link_0"))
    mesh = obj["object"]["object"]
    assert mesh["type"] == "_meshfile_object" and mesh["format"] == "dae"
    assert "COLLADA" in mesh["data"] and len(mesh["data"]) > 10_000
    (tf,) = _commands_of(page, "set_transform", _node("base_link_0"))
    m = np.array(tf["matrix"]).reshape(4, 4).T  # column-major
    np.testing.assert_allclose(np.linalg.svd(m[:3, :3])[1], [HECTOR_MESH_SCALE] * 3, atol=1e-12)


def test_trail_vertices_equal_base_positions(model, page):
    t, q = hover_series(model)
    (obj,) = _commands_of(page, "set_object", f"/meshcat/{TRAIL_NODE}")
    assert obj["object"]["object"]["type"] == "Line"
    vertices = _float32_array(obj["object"]["geometries"][0]["data"]["attributes"]["position"])
    np.testing.assert_allclose(vertices.reshape(-1, 3), q[:, :3], atol=1e-6)


def test_trail_and_frames_of_an_irregular_series_are_interpolated(model):
    rng = np.random.default_rng(7)
    t = np.concatenate([[0.013], np.sort(rng.uniform(0.05, 1.5, 40))])
    pos = np.column_stack([np.sin(t), t**2, 1.0 + 0.1 * t])
    q = np.array([model.configuration(p) for p in pos])
    page = animation_html(model, t, q, fps=20.0)
    frames_t = t[0] + np.arange(int(np.floor((t[-1] - t[0]) * 20.0)) + 1) / 20.0
    (obj,) = _commands_of(page, "set_object", f"/meshcat/{TRAIL_NODE}")
    vertices = _float32_array(obj["object"]["geometries"][0]["data"]["attributes"]["position"])
    expected = np.column_stack([np.interp(frames_t, t, pos[:, i]) for i in range(3)])
    np.testing.assert_allclose(vertices.reshape(-1, 3), expected, atol=1e-6)


def test_resampled_orientation_follows_the_geodesic(model):
    """A rotation at a constant rate about a fixed axis, sampled coarsely, is reproduced
    exactly at the frame times (slerp is exact there; a component-wise lerp is not)."""
    rng = np.random.default_rng(3)
    for _ in range(5):
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        rate = rng.uniform(0.5, 2.5)
        t = np.linspace(0.0, 2.0, 5)
        q = np.array(
            [
                model.configuration((0, 0, 1), quaternion.from_axis_angle(axis, rate * tk))
                for tk in t
            ]
        )
        series = resample(model, t, q, fps=25.0)
        for tk, qk in zip(series.time_s, series.q, strict=True):
            exact = quaternion.from_axis_angle(axis, rate * tk)
            got = model.base_quat_wxyz(qk)
            assert min(np.linalg.norm(got - exact), np.linalg.norm(got + exact)) < 1e-9


def _camera_target_and_position(page: str) -> tuple[np.ndarray, np.ndarray]:
    """Orbit target and camera position of a page, in three.js y-up coordinates [m]."""
    (cam,) = _commands_of(page, "set_property", "/Cameras/default/rotated/<object>")
    marker = "var target = ["
    target = np.array(page[page.index(marker) + len(marker) :].split("]")[0].split(","), float)
    return target, np.array(cam["value"], float)


def test_camera_follows_the_vehicle(model):
    """By default every frame is drawn centred on the base: the frames holding the scene
    (robot, trail, grid, axes) are shifted by -p(t), one key per frame, and the camera looks
    at the origin from the follow offset (front right, slightly above)."""
    t, q = hover_series(model)
    page = animation_html(model, t, q)
    target, position = _camera_target_and_position(page)
    np.testing.assert_allclose(target, [0.0, 0.0, 0.0], atol=1e-12)
    x, y, z = FOLLOW_OFFSET_WORLD_M
    np.testing.assert_allclose(position, [x, z, -y], atol=1e-12)  # three.js y-up coordinates
    elevation_deg = np.degrees(np.arcsin(z / np.linalg.norm(FOLLOW_OFFSET_WORLD_M)))
    assert 10.0 < elevation_deg < 40.0, "seen from slightly above"
    (anim,) = _commands_of(page, "set_animation")
    clips = {a["path"]: a["clip"] for a in anim["animations"]}
    for node in CENTRED_NODES:
        if node == GRID_NODE:  # test_the_grid_lies_on_the_ground_under_the_vehicle
            continue
        (track,) = clips[node]["tracks"]
        assert track["name"] == ".position"
        shift = np.array([k["value"] for k in track["keys"]])
        np.testing.assert_allclose(shift, -q[:, :3], atol=1e-12)
        (tf,) = _commands_of(page, "set_transform", node)  # the frame before the clip loads
        np.testing.assert_allclose(np.array(tf["matrix"]).reshape(4, 4).T[:3, 3], -q[0, :3])


def _grid_lines_world_m(page: str, frame: int | None) -> np.ndarray:
    """The end points (K, 2, 3) [m] of the page's grid pieces in the world frame at animation
    frame ``frame`` (``None``: the page's transform before the clip), un-centring them
    with the frame's /meshcat shift (the centred scene's -p)."""
    (obj,) = _commands_of(page, "set_object", GRID_NODE)
    geometry = obj["object"]["geometries"][0]["data"]["attributes"]["position"]
    points = np.frombuffer(geometry["array"].data, dtype=np.float32).reshape(-1, 3)
    if frame is None:
        (tf,) = _commands_of(page, "set_transform", GRID_NODE)
        grid = np.array(tf["matrix"]).reshape(4, 4).T[:3, 3]
        scene = _commands_of(page, "set_transform", "/meshcat")
        shift = np.array(scene[0]["matrix"]).reshape(4, 4).T[:3, 3] if scene else np.zeros(3)
    else:
        (anim,) = _commands_of(page, "set_animation")
        clips = {a["path"]: a["clip"] for a in anim["animations"]}
        grid = np.array(clips[GRID_NODE]["tracks"][0]["keys"][frame]["value"])
        shift = np.array(clips["/meshcat"]["tracks"][0]["keys"][frame]["value"])
    return (points + grid - shift).reshape(-1, 2, 3)


@pytest.mark.parametrize("follow", [True, False])
def test_the_grid_lies_on_the_ground_under_the_vehicle(model, follow):
    """The page's grid (``GRID_NODE``), in the world frame: its pieces lie in the plane of the
    ground (the take-off height by default, a scenario's height when given), they cover the
    ground under the vehicle at every frame, and their lines are at fixed world positions
    (multiples of the 0.5 m spacing) however far the vehicle flies (here 3 m from the
    origin, outside the grid Meshcat draws around it)."""
    t, q = hover_series(model)
    q[:, 0] += 3.0  # fly far from the world origin
    takeoff = GroundContact(model, Ground()).height_m
    for ground, expected in ((None, takeoff), (-0.5, -0.5)):
        page = animation_html(model, t, q, follow=follow, ground_height_m=ground)
        frames = [0, len(t) - 1] if follow else [None]
        for frame in frames:
            lines = _grid_lines_world_m(page, frame)
            np.testing.assert_allclose(lines[..., 2], expected, atol=1e-6)
            ends = lines[..., :2] / GRID_SPACING_M  # one coordinate of each line is fixed
            fixed = np.where(lines[:, 0, 0] == lines[:, 1, 0], ends[:, 0, 0], ends[:, 0, 1])
            np.testing.assert_allclose(fixed, np.round(fixed), atol=1e-5)
            pieces = np.linalg.norm(lines[:, 1] - lines[:, 0], axis=1)
            np.testing.assert_allclose(pieces, GRID_SPACING_M, atol=1e-6)  # cut in pieces
            k = 0 if frame is None else frame
            lo, hi = lines[..., :2].min(axis=(0, 1)), lines[..., :2].max(axis=(0, 1))
            assert np.all(lo + 5.0 < q[k, :2]) and np.all(q[k, :2] < hi - 5.0), (lo, hi)


def test_camera_framing_the_whole_path_without_follow(model):
    t, q = hover_series(model)
    page = animation_html(model, t, q, follow=False)
    start, end = q[:, :3].min(axis=0), q[:, :3].max(axis=0)
    target, position = _camera_target_and_position(page)
    x, y, z = (0.5 * (start + end)).tolist()
    np.testing.assert_allclose(target, [x, z, -y], atol=1e-12)  # three.js y-up coordinates
    assert 0.5 < np.linalg.norm(position - target) < 3.0
    moved = [c for c in decode_commands(page) if c.get("path") in CENTRED_NODES]
    assert [(c["type"], c["path"]) for c in moved] == [("set_object", GRID_NODE),
                                                       ("set_transform", GRID_NODE)]


def test_player_bar_reads_the_simulated_time(model):
    t, q = hover_series(model)
    page = animation_html(model, t + 12.5, q)
    for element in ('id="quadmanip-play"', 'id="quadmanip-slider"', 'id="quadmanip-clock"'):
        assert element in page
    assert "t = 12.50 s" in page and "var startTime = 12.5;" in page
    assert 'id="quadmanip-player"' not in static_scene_html(model, q[0])


def test_camera_view_is_validated():
    for bad in ((0.0, 0.0), (0.0, float("nan"), 1.0)):
        with pytest.raises(ParameterError, match="offset_world_m"):
            CameraView((0.0, 0.0, 0.0), bad)
    with pytest.raises(ParameterError, match="must not be zero"):
        CameraView((0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    with pytest.raises(ParameterError, match="distance_m"):
        CameraView.following(-1.0)


def test_write_animation_html_is_atomic(model, tmp_path):
    t, q = hover_series(model, duration_s=0.5)
    out = write_animation_html(tmp_path / "flight.html", model, t, q)
    assert out == tmp_path / "flight.html"
    assert out.read_text(encoding="utf-8").startswith("<!DOCTYPE html>")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["flight.html"]
    with pytest.raises(OutputError, match="does not exist"):
        write_animation_html(tmp_path / "missing" / "flight.html", model, t, q)


def test_bad_series_and_fps_are_refused(model):
    t, q = hover_series(model, duration_s=0.3)
    with pytest.raises(StateError, match="strictly increasing"):
        animation_html(model, t[::-1], q)
    with pytest.raises(StateError, match="shape"):
        animation_html(model, t, q[:, :5])
    bad = q.copy()
    bad[2, 3:7] *= 1.1
    with pytest.raises(StateError, match="unit"):
        animation_html(model, t, bad)
    for fps in (0.0, -1.0, float("nan"), "x"):
        with pytest.raises(ParameterError, match="fps"):
            animation_html(model, t, q, fps=fps)


def _children_pids() -> set[int]:
    """Pids of this process's direct children (psutil if installed, else /proc)."""
    try:
        import psutil
    except ImportError:
        pids = set()
        for stat in Path("/proc").glob("[0-9]*/stat"):
            try:
                fields = stat.read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(fields[1]) == os.getpid():
                pids.add(int(stat.parent.name))
        return pids
    return {p.pid for p in psutil.Process().children()}


def _alive(pid: int) -> bool:
    try:
        import psutil
    except ImportError:
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            return False
        return True
    try:
        return psutil.Process(pid).status() != psutil.STATUS_ZOMBIE
    except psutil.NoSuchProcess:
        return False


def _port_open(url: str) -> bool:
    parsed = urlparse(url)
    with socket.socket() as s:
        s.settimeout(1.0)
        return s.connect_ex((parsed.hostname, parsed.port)) == 0


def test_show_model_inline_starts_nothing(model):
    before = _children_pids()
    q = model.configuration((0, 0, 1), (1, 0, 0, 0), (0.3, 0.6, 0.2))
    shown = show_model_inline(model, q)
    assert "<iframe srcdoc=" in shown.data and "&quot;" in shown.data
    assert static_scene_html(model, q).count("quadmanipCommand(") > 5
    assert _children_pids() == before


def test_live_viewer_stops_its_server(model):
    qs = [model.configuration((0, 0, 1), (1, 0, 0, 0), (a, a, -a)) for a in (0.0, 0.4, 0.8)]
    with LiveViewer(model) as viewer:
        pid, url = viewer.pid, viewer.url
        assert _alive(pid) and viewer.running and _port_open(url)
        for q in qs:
            viewer.display(q)
        with pytest.raises(StateError):
            viewer.display(qs[0][:5])
    assert not _alive(pid), "the Meshcat server outlived the LiveViewer"
    assert not _port_open(url), "the Meshcat port is still open"
    with pytest.raises(StateError, match="not running"):
        viewer.display(qs[0])


def test_live_viewer_is_stopped_by_an_escaping_exception_even_if_kept_open(model):
    with pytest.raises(RuntimeError, match="boom"):
        with LiveViewer(model, keep_open=True) as viewer:
            pid = viewer.pid
            viewer.display(model.configuration((0, 0, 1)))
            raise RuntimeError("boom")
    assert not _alive(pid)
    # keep_open leaves it running after a normal exit, until closed by force.
    with LiveViewer(model, keep_open=True) as kept:
        pid = kept.pid
    assert _alive(pid)
    kept.close(force=True)
    assert not _alive(pid)


_SHORT_TOML = 'name = "short"\nduration_s = 0.3\nestimate_load = false\n'


def test_cli_run_with_meshcat_stops_its_server(tmp_path, capsys):
    """``quadmanip run ... --meshcat`` streams to a live server and stops it when the command
    ends (``--keep-open`` is tested as a user runs it, in test_live_viewer.py)."""
    from quadmanip.cli import main

    scenario = tmp_path / "short.toml"
    scenario.write_text(_SHORT_TOML)
    before = _children_pids()
    argv = ["run", str(scenario), "--out", str(tmp_path / "out"), "--meshcat", "--no-progress"]
    code = main([*argv, "--speed", "4"])
    out = capsys.readouterr().out
    assert code == 0
    assert "Meshcat: http://127.0.0.1:" in out and "playback at 4x real time asked" in out
    assert (tmp_path / "out" / "animation.html").is_file()
    new = _children_pids() - before
    try:
        assert not [p for p in new if _alive(p)], f"server processes left behind: {new}"
    finally:
        for pid in new:
            with contextlib.suppress(ProcessLookupError):
                os.kill(pid, signal.SIGKILL)
            with contextlib.suppress(ChildProcessError):
                os.waitpid(pid, 0)


def test_a_model_read_from_a_urdf_alone_has_its_grid_at_its_feet(tmp_path):
    """A model from ``QuadManipModel.from_urdf`` carries no vehicle parameters (no contact
    points): its page still draws, the grid at its lowest frame origin (the feet)."""
    import quadmanip as qm

    model = qm.QuadManipModel.from_urdf(qm.write_urdf(tmp_path / "v.urdf", qm.VehicleParams()))
    assert model.params is None
    page = static_scene_html(model, pin.neutral(model.model))
    lines = _grid_lines_world_m(page, None)
    data = model.model.createData()
    pin.framesForwardKinematics(model.model, data, pin.neutral(model.model))
    lowest = min(f.translation[2] for f in data.oMf)
    np.testing.assert_allclose(lines[..., 2], lowest, atol=1e-6)
    assert -0.25 < lowest < -0.1  # near the take-off height of the parametrised vehicle
