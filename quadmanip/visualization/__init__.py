"""Meshcat visualisation of the vehicle: offline HTML animations, notebook scenes, a live viewer.

* :func:`animation_html` / :func:`write_animation_html`: a self-contained page of a flight,
  the camera following the vehicle, with a player bar (play/pause, time slider, time);
* :func:`static_scene_html` / :func:`show_model_inline`: one configuration (notebooks);
* :class:`LiveViewer`: a Meshcat server showing a run as it flies (camera following the
  vehicle, real-time pacing, simulated time in the view), stopped by its own pid;
* :class:`CameraView`: where the camera looks from (:mod:`.camera` explains the following);
* :class:`RecordingWindow`: the in-process stand-in for Meshcat's ZMQ window behind the
  pages (no server, no port).
"""

import warnings as _warnings

with _warnings.catch_warnings():
    # meshcat 0.3.2 imports pyzmq's deprecated ``zmq.eventloop.ioloop`` (for its server, which
    # runs in a process of its own): a warning about meshcat's code, not the user's.
    _warnings.filterwarnings(
        "ignore", message="zmq.eventloop.ioloop is deprecated", category=DeprecationWarning
    )
    import meshcat as _meshcat  # noqa: F401

from .camera import CENTRED_NODES, FOLLOW_OFFSET_WORLD_M, CameraView, centring_matrix
from .live import LiveViewer, RealTimePacer
from .meshcat_viewer import (
    ROBOT_NODE,
    TRAIL_NODE,
    ResampledSeries,
    animation_html,
    build_visual_model,
    resample,
    show_model_inline,
    static_scene_html,
    write_animation_html,
)
from .recording import RecordingWindow, decode_commands

__all__ = [
    "CENTRED_NODES",
    "FOLLOW_OFFSET_WORLD_M",
    "ROBOT_NODE",
    "TRAIL_NODE",
    "CameraView",
    "LiveViewer",
    "RealTimePacer",
    "RecordingWindow",
    "ResampledSeries",
    "animation_html",
    "build_visual_model",
    "centring_matrix",
    "decode_commands",
    "resample",
    "show_model_inline",
    "static_scene_html",
    "write_animation_html",
]
