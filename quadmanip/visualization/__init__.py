"""Meshcat visualisation of the vehicle: offline HTML animations, notebook scenes, a live viewer.

* :func:`animation_html` / :func:`write_animation_html`: a self-contained page of a flight;
* :func:`static_scene_html` / :func:`show_model_inline`: one configuration (notebooks);
* :class:`LiveViewer`: a Meshcat server for interactive use, stopped by its own pid;
* :class:`RecordingWindow`: the in-process stand-in for Meshcat's ZMQ window behind the
  pages (no server, no port).
"""

from .meshcat_viewer import (
    ROBOT_NODE,
    TRAIL_NODE,
    CameraView,
    LiveViewer,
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
    "ROBOT_NODE",
    "TRAIL_NODE",
    "CameraView",
    "LiveViewer",
    "RecordingWindow",
    "ResampledSeries",
    "animation_html",
    "build_visual_model",
    "decode_commands",
    "resample",
    "show_model_inline",
    "static_scene_html",
    "write_animation_html",
]
