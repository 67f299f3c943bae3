"""Leaves that read finished runs: the paper's figures (`mjnmpc.viz.plot`, with the views of
`mjnmpc.viz.views` and the obstacles of `mjnmpc.viz.solids`) and MP4 videos (`mjnmpc.viz.render`,
drawn by `mjnmpc.viz.replay` with the marks of `mjnmpc.viz.scene`, the camera rule of
`mjnmpc.viz.camera` and the OpenGL backend of `mjnmpc.viz.gl`); `mjnmpc.viz.video` lets mediapy
read them. Nothing below imports them."""

from __future__ import annotations

from typing import TYPE_CHECKING

from mjnmpc._lazy import lazy_exports

_NAMES = {
    "plot_log": "mjnmpc.viz.plot",
    "Figures": "mjnmpc.viz.plot",
    "path_figure": "mjnmpc.viz.plot",
    "postures_figure": "mjnmpc.viz.plot",
    "tracking_error_figure": "mjnmpc.viz.plot",
    "time_series_figure": "mjnmpc.viz.plot",
    "joint_labels": "mjnmpc.viz.plot",
    "weights_skip_reason": "mjnmpc.viz.plot",
    "BOUNDARY": "mjnmpc.viz.plot",
    "choose_views": "mjnmpc.viz.views",
    "path_points": "mjnmpc.viz.views",
    "View": "mjnmpc.viz.views",
    "obstacle_solids": "mjnmpc.viz.solids",
    "Solid": "mjnmpc.viz.solids",
    "render_log": "mjnmpc.viz.render",
    "check_options": "mjnmpc.viz.render",
    "frame_times": "mjnmpc.viz.render",
    "Replay": "mjnmpc.viz.replay",
    "CONTACT_HOLD": "mjnmpc.viz.replay",
    "choose_backend": "mjnmpc.viz.gl",
    "parse_camera": "mjnmpc.viz.camera",
    "camera_names": "mjnmpc.viz.camera",
    "contact_camera": "mjnmpc.viz.camera",
    "CameraSpec": "mjnmpc.viz.camera",
    "configure_mediapy": "mjnmpc.viz.video",
    "read_video": "mjnmpc.viz.video",
}
__all__ = [
    "BOUNDARY",
    "CONTACT_HOLD",
    "CameraSpec",
    "Figures",
    "Replay",
    "Solid",
    "View",
    "camera_names",
    "check_options",
    "choose_backend",
    "choose_views",
    "configure_mediapy",
    "contact_camera",
    "frame_times",
    "joint_labels",
    "obstacle_solids",
    "parse_camera",
    "path_figure",
    "path_points",
    "plot_log",
    "postures_figure",
    "read_video",
    "render_log",
    "time_series_figure",
    "tracking_error_figure",
    "weights_skip_reason",
]
__getattr__, __dir__ = lazy_exports(__name__, _NAMES)

if TYPE_CHECKING:
    from mjnmpc.viz.camera import CameraSpec, camera_names, contact_camera, parse_camera
    from mjnmpc.viz.gl import choose_backend
    from mjnmpc.viz.plot import (
        BOUNDARY,
        Figures,
        joint_labels,
        path_figure,
        plot_log,
        postures_figure,
        time_series_figure,
        tracking_error_figure,
        weights_skip_reason,
    )
    from mjnmpc.viz.render import check_options, frame_times, render_log
    from mjnmpc.viz.replay import CONTACT_HOLD, Replay
    from mjnmpc.viz.solids import Solid, obstacle_solids
    from mjnmpc.viz.video import configure_mediapy, read_video
    from mjnmpc.viz.views import View, choose_views, path_points
