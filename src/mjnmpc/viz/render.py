"""Offscreen MP4 of a finished run (`render_log`): replays ``log.npz`` in the plant's own MuJoCo
model, frame by frame (`mjnmpc.viz.replay.Replay`), and encodes it with H.264 through the
ffmpeg bundled with imageio-ffmpeg (`mjnmpc.viz.video`).

A leaf module: the simulation loop never imports it (`mjnmpc.sim.loop` is tested for that).
The scene, its markers and the camera rule are `mjnmpc.viz.replay`'s and
`mjnmpc.viz.camera`'s; the OpenGL backend is chosen by `mjnmpc.viz.gl.choose_backend`.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from mjnmpc.errors import ConfigError, OutputError
from mjnmpc.files import atomic_write
from mjnmpc.robot.params import FUZZY_BOUNDARY as BOUNDARY  # [m] Section V
from mjnmpc.runlog.read import load_log, plant_model
from mjnmpc.viz.camera import CAMERA_FORMAT, CameraSpec, camera_names, parse_camera
from mjnmpc.viz.gl import choose_backend
from mjnmpc.viz.replay import Replay
from mjnmpc.viz.scene import recolour

__all__ = [
    "render_log",
    "check_options",
    "check_frames",
    "frame_times",
    "Replay",
    "choose_backend",
    "BOUNDARY",
    "CAMERA_FORMAT",
    "parse_camera",
    "camera_names",
    "CameraSpec",
    "recolour",
]

# x264's veryfast preset on one thread: the encoder runs beside the rasteriser on these 2 cores.
ENCODER_ARGS = ("-preset", "veryfast", "-threads", "1")


MAX_FRAMES = 1_000_000  # frames of a video: 9 h at 30 fps, about 1.5 h of drawing at ~5 ms a
#                        frame; a --speed of 1e-9 asked for 1e13 frames (a hang)


def check_frames(sim_time: float, speed: float, fps: int, field: str = "--speed") -> int:
    """The number of frames of a video of ``sim_time`` [s]; `ConfigError` past MAX_FRAMES."""
    n = sim_time / speed * fps
    if not n <= MAX_FRAMES:
        raise ConfigError(
            field,
            speed,
            f"a speed giving at most {MAX_FRAMES} frames (it gives "
            f"{n:.3g} for {sim_time:g} s at {fps} fps)",
        )
    return max(1, int(round(n)))


def frame_times(sim_time: float, speed: float, fps: int) -> np.ndarray:
    """Simulated times of the video's frames: ``round(sim_time / speed * fps)`` frames, one every
    ``speed / fps`` seconds, so the video lasts sim_time / speed within one frame."""
    n = max(1, int(round(sim_time / speed * fps)))
    return np.arange(n) * (speed / fps)


def _check(field: str, value: object, ok: bool, allowed: str) -> None:
    if not ok:
        raise ConfigError(field, value, allowed)


def check_options(
    *,
    speed: float = 1.0,
    width: int = 640,
    height: int = 480,
    fps: int = 30,
    video: str | Path | None = None,
    video_field: str = "--video",
) -> None:
    """Validate video options before any work is done (`mjnmpc run --video` checks first)."""
    _check(
        "--speed",
        speed,
        isinstance(speed, (int, float)) and bool(np.isfinite(speed)) and speed > 0,
        "a finite number > 0",
    )
    for name, v in (("--width", width), ("--height", height)):
        _check(
            name,
            v,
            isinstance(v, int) and 16 <= v <= 4096 and v % 2 == 0,
            "an even integer in [16, 4096] (H.264 with yuv420p needs even sizes)",
        )
    _check("--fps", fps, isinstance(fps, int) and 1 <= fps <= 240, "an integer in [1, 240]")
    if video is not None and Path(video).suffix.lower() != ".mp4":
        raise ConfigError(video_field, str(video), "a path ending in .mp4")


def render_log(
    log_dir: str | Path,
    video: str | Path | None = None,
    *,
    speed: float = 1.0,
    width: int = 640,
    height: int = 480,
    fps: int = 30,
    progress: Callable[[int, int], object] | None = None,
    camera: CameraSpec | str | None = None,
    overlay: bool = True,
) -> Path:
    """Render ``LOG_DIR/log.npz`` to an MP4 (default ``LOG_DIR/video.mp4``), written atomically
    (an existing file is replaced only once the new one is complete). The video lasts the
    simulated time / ``speed`` (`frame_times`), its last frame held longer when a contact at the
    very end needs it (`mjnmpc.viz.replay.Replay.held_times`).

    Args:
        speed: Playback speed (1 = real time, 2 = twice as fast).
        width: Frame width [px], an even number.
        height: Frame height [px], an even number.
        fps: Frames per second of the video.
        progress: Optional callable ``(frame_index, n_frames)``.
        camera: A named camera of the scene or ``azimuth,elevation,distance[,lookat]``
            (`parse_camera`); None: the scene's ``workspace`` camera, turned to see the run's
            contacts (`mjnmpc.viz.camera.contact_camera`).
        overlay: Draw the time and the tracking error on each frame.
    """
    log_dir = Path(log_dir)
    video = Path(video) if video else log_dir / "video.mp4"
    check_options(speed=speed, width=width, height=height, fps=fps, video=video)
    log, model, camera, times = _open_run(log_dir, camera, speed, fps)

    import mediapy

    from mjnmpc.viz.video import configure_mediapy

    configure_mediapy()  # imageio-ffmpeg's binary; mediapy.read_video works after it too

    def write(tmp: str) -> None:
        with (
            Replay(model, log, width, height, camera=camera, overlay=overlay, speed=speed) as rp,
            mediapy.VideoWriter(
                tmp, shape=(height, width), fps=fps, codec="h264", qp=20, ffmpeg_args=ENCODER_ARGS
            ) as w,
        ):
            held = rp.held_times(times, fps)  # a contact at the very end: held on screen
            for i, t in enumerate(held):
                w.add_image(rp.frame(float(t)))
                if progress is not None:
                    progress(i + 1, len(held))

    _write_video(video, write)
    return video


def _open_run(
    log_dir: Path, camera: CameraSpec | str | None, speed: float, fps: int
) -> tuple[dict[str, np.ndarray], Any, CameraSpec | None, np.ndarray]:
    """The run's log, its plant model, the camera checked against the model's cameras and the
    video's frame times; every check made before the first frame is drawn."""
    log = load_log(log_dir)
    if len(log["t_fine"]) == 0:
        raise ConfigError("LOG_DIR", str(log_dir), "a run log with at least one sample")
    model = plant_model(log_dir, log)
    if not isinstance(camera, (CameraSpec, type(None))):
        camera = parse_camera(camera, camera_names(model))
    tf = log["t_fine"]
    sim_time = float(tf[-1] + (tf[1] - tf[0] if len(tf) > 1 else 0.0))
    check_frames(sim_time, speed, fps)
    return log, model, camera, frame_times(sim_time, speed, fps)


def _write_video(video: Path, write: Callable[[str], None]) -> None:
    """`atomic_write` of the video; a full or read-only disk is one `OutputError` line."""
    try:
        atomic_write(video, write, suffix=".mp4")
    except OSError as exc:  # a full or read-only disk: the temp file is gone, an old video kept
        why = exc.strerror or type(exc).__name__
        raise OutputError(
            "video", str(video), f"a location that takes the video ({why}; nothing of it was kept)"
        ) from None
    except RuntimeError:  # ffmpeg stopped: say so in one line when the disk is full
        import shutil

        if shutil.disk_usage(video.parent).free < (1 << 20):
            raise OutputError(
                "video",
                str(video),
                "a location that takes the video (the disk is full; nothing of it was kept)",
            ) from None
        raise
