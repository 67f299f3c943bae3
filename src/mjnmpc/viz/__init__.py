"""Leaves that read finished runs: the paper's figures (`mjnmpc.viz.plot`) and MP4 videos
(`mjnmpc.viz.render`). Nothing below imports them."""

from __future__ import annotations

from typing import TYPE_CHECKING

from mjnmpc._lazy import lazy_exports

_NAMES = {
    "plot_log": "mjnmpc.viz.plot",
    "choose_views": "mjnmpc.viz.plot",
    "path_points": "mjnmpc.viz.plot",
    "obstacle_solids": "mjnmpc.viz.plot",
    "View": "mjnmpc.viz.plot",
    "Solid": "mjnmpc.viz.plot",
    "Figures": "mjnmpc.viz.plot",
    "path_figure": "mjnmpc.viz.plot",
    "postures_figure": "mjnmpc.viz.plot",
    "tracking_error_figure": "mjnmpc.viz.plot",
    "weights_skip_reason": "mjnmpc.viz.plot",
    "BOUNDARY": "mjnmpc.viz.plot",
    "render_log": "mjnmpc.viz.render",
    "check_options": "mjnmpc.viz.render",
    "frame_times": "mjnmpc.viz.render",
    "Replay": "mjnmpc.viz.render",
    "choose_backend": "mjnmpc.viz.render",
    "parse_camera": "mjnmpc.viz.render",
    "camera_names": "mjnmpc.viz.render",
    "CameraSpec": "mjnmpc.viz.render",
}
__all__ = [
    "BOUNDARY",
    "CameraSpec",
    "Figures",
    "Replay",
    "Solid",
    "View",
    "camera_names",
    "check_options",
    "choose_backend",
    "choose_views",
    "frame_times",
    "obstacle_solids",
    "parse_camera",
    "path_figure",
    "path_points",
    "plot_log",
    "postures_figure",
    "render_log",
    "tracking_error_figure",
    "weights_skip_reason",
]
__getattr__, __dir__ = lazy_exports(__name__, _NAMES)

if TYPE_CHECKING:
    from mjnmpc.viz.plot import (
        BOUNDARY,
        Figures,
        Solid,
        View,
        choose_views,
        obstacle_solids,
        path_figure,
        path_points,
        plot_log,
        postures_figure,
        tracking_error_figure,
        weights_skip_reason,
    )
    from mjnmpc.viz.render import (
        CameraSpec,
        Replay,
        camera_names,
        check_options,
        choose_backend,
        frame_times,
        parse_camera,
        render_log,
    )
