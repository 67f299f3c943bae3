"""Offscreen MP4 of a finished run: replays ``log.npz`` in the plant's own MuJoCo model.

A leaf module: the simulation loop never imports it (`mjnmpc.sim.loop` is tested for that).

The scene shows the arm's links (in greys), the obstacles (red) and the spheres' translucent
0.2 m fuzzy boundary (Section V), the desired path (blue) and the end-effector's trail (orange),
seen from the scene's ``workspace`` camera, another named camera or a free camera
(`parse_camera`). Drawn on the frame: the time and the current tracking error (top left); while a
link touches an obstacle (MuJoCo's signed distance <= 0) a red border and MuJoCo's contact points.

OpenGL backend: ``MUJOCO_GL`` if it names ``egl``, ``osmesa`` or ``glfw``; otherwise ``egl``,
then ``osmesa``. PyOpenGL fixes its platform at first import, so the choice is made by probing
each backend in a short subprocess before this process touches OpenGL.
"""

from __future__ import annotations

import functools
import os
import subprocess
import sys
from pathlib import Path
from typing import NamedTuple

import numpy as np

from mjnmpc._mujoco import mujoco
from mjnmpc.errors import ConfigError, OutputError, RenderError
from mjnmpc.files import atomic_write
from mjnmpc.robot.params import FUZZY_BOUNDARY as BOUNDARY  # [m] Section V
from mjnmpc.runlog.read import load_log, plant_model

__all__ = [
    "render_log",
    "check_options",
    "frame_times",
    "Replay",
    "choose_backend",
    "BOUNDARY",
    "parse_camera",
    "camera_names",
    "CameraSpec",
]

MAX_TRAIL_SEGMENTS = 300  # trail decimated to this many line segments over the whole run
PATH_TOLERANCE = 5e-4  # [m] the desired path is drawn as a polyline this close to it
OBSTACLE_RGB = (0.85, 0.15, 0.15)  # every obstacle geom
BOUNDARY_RGBA = (0.85, 0.9, 1.0, 0.12)  # pale: the red obstacle stays red seen through it
CONTACT_POINT_RGBA = (1.0, 0.1, 1.0, 1.0)
CONTACT_RGB = (230, 25, 25)  # the frame's border while a link touches an obstacle
CAMERA_FORMAT = "azimuth,elevation,distance[,lookat_x,lookat_y,lookat_z]"
BACKENDS = ("egl", "osmesa")
# x264's veryfast preset on one thread: the encoder runs beside the rasteriser on these 2 cores.
ENCODER_ARGS = ("-preset", "veryfast", "-threads", "1")

_PROBE = (
    "import sys, mujoco, importlib; b = sys.argv[1]; "
    "ctx = importlib.import_module('mujoco.' + b).GLContext(8, 8); ctx.make_current(); "
    "r = mujoco.MjrContext(mujoco.MjModel.from_xml_string('<mujoco/>'), 150); ctx.free()"
)


def _probe(backend: str) -> str | None:
    """None if ``backend`` can create a context here, else the first line of its error."""
    env = dict(os.environ, MUJOCO_GL=backend, PYOPENGL_PLATFORM=backend)
    try:
        p = subprocess.run(
            [sys.executable, "-c", _PROBE, backend],
            env=env,
            capture_output=True,
            text=True,
            timeout=60,
        )
    except (OSError, subprocess.TimeoutExpired) as exc:
        return str(exc)
    if p.returncode == 0:
        return None
    lines = [ln for ln in p.stderr.strip().splitlines() if ln.strip()]
    return lines[-1] if lines else f"exit {p.returncode}"


@functools.lru_cache(maxsize=1)
def choose_backend(probe=_probe) -> str:
    """The OpenGL backend to render with; `RenderError` naming each failure if none works."""
    requested = os.environ.get("MUJOCO_GL", "").strip().lower()
    if os.environ.get("MJNMPC_GL_PROBLEM"):  # set by mjnmpc/__init__ before importing mujoco
        raise RenderError(
            f"{os.environ['MJNMPC_GL_PROBLEM']}; set MUJOCO_GL=egl or osmesa with "
            "its library installed, or unset it"
        )
    if requested in ("egl", "osmesa", "glfw"):
        order = (requested,)
    elif requested in ("", "enable", "enabled", "on", "true", "1"):
        order = BACKENDS
    else:
        raise RenderError(f"MUJOCO_GL: got {requested!r}; expected one of egl, osmesa, glfw")
    platform = os.environ.get("PYOPENGL_PLATFORM", "").strip().lower()
    if "OpenGL" in sys.modules and platform:  # this process has fixed its platform already
        order = tuple(b for b in order if b == platform) or order
    errors = []
    for backend in order:
        err = probe(backend)
        if err is None:
            return backend
        errors.append(f"{backend}: {err}")
    raise RenderError(
        "no offscreen OpenGL backend works here (" + "; ".join(errors) + "); "
        "install EGL (libegl1, Mesa) or OSMesa (libosmesa6), or set MUJOCO_GL"
    )


def _context(backend: str, width: int, height: int):
    os.environ.setdefault("PYOPENGL_PLATFORM", backend if backend != "glfw" else "")
    import importlib

    try:
        ctx = importlib.import_module(f"mujoco.{backend}").GLContext(width, height)
        ctx.make_current()
    except Exception as exc:
        raise RenderError(
            f"MUJOCO_GL={backend}: could not create an OpenGL context ({exc})"
        ) from None
    return ctx


def _simplify(points: np.ndarray, tol: float) -> np.ndarray:
    """The polyline through ``points`` (N, 3) [m] with fewest vertices within ``tol`` [m] of it
    (Ramer-Douglas-Peucker), at most MAX_TRAIL_SEGMENTS segments."""
    p = np.asarray(points, float).reshape(-1, 3)
    if len(p) > 4 * MAX_TRAIL_SEGMENTS:  # a first decimation bounds the work
        step = len(p) // (4 * MAX_TRAIL_SEGMENTS)
        p = p[np.unique(np.r_[np.arange(0, len(p), step), len(p) - 1])]
    if len(p) < 3:
        return p
    keep = np.zeros(len(p), bool)
    keep[[0, -1]] = True
    stack = [(0, len(p) - 1)]
    while stack:
        i, j = stack.pop()
        if j <= i + 1:
            continue
        a, b = p[i], p[j]
        ab = b - a
        n2 = float(ab @ ab)
        seg = p[i + 1 : j] - a
        if n2 > 0:
            seg = seg - np.outer(np.clip(seg @ ab / n2, 0, 1), ab)
        d = np.linalg.norm(seg, axis=1)
        k = int(np.argmax(d))
        if d[k] > tol:
            keep[i + 1 + k] = True
            stack += [(i, i + 1 + k), (i + 1 + k, j)]
    out = p[keep]
    step = max(1, int(np.ceil((len(out) - 1) / MAX_TRAIL_SEGMENTS)))
    return out[np.unique(np.r_[np.arange(0, len(out), step), len(out) - 1])]


class CameraSpec(NamedTuple):
    """A view of the scene: a named camera of the model, or a free camera.

    Attributes:
        name: The model's camera (None: a free camera).
        azimuth, elevation: [deg] of the free camera (elevation in [-90, 90]).
        distance: [m] from the look-at point, > 0.
        lookat: (3,) [m] the point looked at (None: the centre of the path).
    """

    name: str | None = None
    azimuth: float = 0.0
    elevation: float = 0.0
    distance: float = 1.0
    lookat: tuple | None = None


def camera_names(model: mujoco.MjModel) -> list[str]:
    """The named cameras of a model."""
    return [model.camera(i).name for i in range(model.ncam) if model.camera(i).name]


def parse_camera(text: str | None, names) -> CameraSpec | None:
    """``--camera``: one of ``names`` (the scene's cameras), or
    ``azimuth,elevation,distance[,lookat_x,lookat_y,lookat_z]`` ([deg], [deg], [m], [m]).
    None stays None (the scene's ``workspace`` camera)."""
    if text is None:
        return None
    names = list(names)
    text = str(text).strip()
    if text in names:
        return CameraSpec(name=text)
    allowed = f"one of {names} or {CAMERA_FORMAT}"
    parts = [x.strip() for x in text.split(",")]
    try:
        nums = [float(x) for x in parts]
    except ValueError:
        raise ConfigError("--camera", text, allowed) from None
    if len(nums) not in (3, 6) or not all(np.isfinite(nums)):
        raise ConfigError("--camera", text, allowed)
    az, el, dist = nums[:3]
    if not -90.0 <= el <= 90.0 or not dist > 0:
        raise ConfigError(
            "--camera",
            text,
            f"{CAMERA_FORMAT} with elevation in [-90, 90] [deg] and distance > 0 [m]",
        )
    return CameraSpec(None, az, el, dist, tuple(nums[3:]) if len(nums) == 6 else None)


def _recolour(model: mujoco.MjModel) -> None:
    """Links in greys, obstacles in red: geoms named ``obstacle*`` are obstacles; the others on
    a moving body are the arm's (each keeps its lightness, so the links stay distinct); the
    world's other geoms (the floor, a user scene's fixtures) keep their colours."""
    for g in range(model.ngeom):
        if model.geom(g).name.startswith("obstacle"):
            model.geom_rgba[g, :3] = OBSTACLE_RGB
        elif model.geom_bodyid[g] != 0:
            r, gr, b = model.geom_rgba[g, :3]
            model.geom_rgba[g, :3] = 0.35 + 0.6 * (0.299 * r + 0.587 * gr + 0.114 * b)
            model.geom_matid[g] = -1  # a material's colour would win over the geom's


class Replay:
    """Draws the state of a logged run at any time ``t`` into an RGB array.

    Args:
        model: The plant's model (obstacles as mocap bodies ``obstacle_i``, shapes as geoms
            ``obstacle_shape_k``). Recoloured in place: links grey, obstacles red.
        log: The run's log (``t_fine``, ``q_fine``, ``ee_fine``, ``ref_fine``,
            ``clearance_fine``, obstacles).
        width, height: Frame size [px].
        backend: OpenGL backend (default: `choose_backend`).
        camera: A `CameraSpec`, or ``--camera`` text (`parse_camera`); None: the scene's
            ``workspace`` camera.
        overlay: Draw the time and the tracking error on the frame.
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        log: dict,
        width: int = 640,
        height: int = 480,
        backend: str | None = None,
        samples: int = 0,
        skybox: bool = True,
        camera: CameraSpec | str | None = None,
        overlay: bool = True,
    ) -> None:
        if not isinstance(camera, (CameraSpec, type(None))):
            camera = parse_camera(camera, camera_names(model))
        self.model = model
        # The offscreen buffer is exactly the frame (a larger one costs fill and blit time);
        # multisampling costs 2-3x on a software rasteriser (llvmpipe): off unless asked for.
        model.vis.global_.offwidth, model.vis.global_.offheight = width, height
        model.vis.quality.offsamples = samples
        _recolour(model)
        # contact points: small magenta discs (the default is 30 % of the scene's mean size)
        model.vis.rgba.contactpoint[:] = CONTACT_POINT_RGBA
        model.vis.rgba.contactgap[:] = CONTACT_POINT_RGBA  # contacts without constraints (only
        # mj_collision runs here) are drawn in the "gap" colour
        model.vis.scale.contactwidth, model.vis.scale.contactheight = 0.08, 0.03
        self.width, self.height = width, height
        self.overlay = overlay
        self.data = mujoco.MjData(model)
        self.log = log
        self._t = np.asarray(log["t_fine"], float)
        self._q = np.asarray(log["q_fine"], float)
        ee = np.asarray(log["ee_fine"], float)
        ref = np.asarray(log.get("ref_fine", ee), float).reshape(-1, 3)
        step = max(1, int(np.ceil(len(ee) / MAX_TRAIL_SEGMENTS)))
        self._trail_idx = np.arange(0, len(ee), step)
        self._trail = ee[self._trail_idx]
        # the desired path as the run asked for it (any path kind), in as few segments as
        # draw it to 0.5 mm (a rectangle: its corners; each segment is a geom every frame)
        self._path = _simplify(ref, PATH_TOLERANCE)
        self._err = (
            np.linalg.norm(ee - ref, axis=1) if len(ref) == len(ee) else np.full(len(ee), np.nan)
        )
        clear = np.asarray(log.get("clearance_fine", np.full(len(self._t), np.inf)), float)
        self._clear = clear if len(clear) == len(self._t) else np.full(len(self._t), np.inf)
        self._obs_c = np.asarray(log.get("obstacle_centres", np.zeros((0, 3))), float).reshape(
            -1, 3
        )
        self._obs_v = np.asarray(
            log.get("obstacle_velocities", np.zeros_like(self._obs_c)), float
        ).reshape(-1, 3)
        self._obs_r = np.asarray(log.get("obstacle_radii", np.zeros(0)), float).ravel()
        self._mocap = [
            model.body(f"obstacle_{i}").mocapid[0]
            for i in range(len(self._obs_r))
            if mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, f"obstacle_{i}") >= 0
        ]

        self._ctx = _context(backend or choose_backend(), width, height)
        n_extra = len(self._path) + len(self._trail) + len(self._obs_r) + 16
        self.scene = mujoco.MjvScene(model, maxgeom=model.ngeom + n_extra + 100)
        flags = self.scene.flags
        flags[mujoco.mjtRndFlag.mjRND_SHADOW] = False  # 66-82 ms/frame with, 12 without
        flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = False  # the floor mirror doubles the scene
        flags[mujoco.mjtRndFlag.mjRND_SKYBOX] = skybox
        # the overlay's font, by frame height (150 % reads well at 480 px)
        scale = (
            mujoco.mjtFontScale.mjFONTSCALE_100
            if height < 360
            else mujoco.mjtFontScale.mjFONTSCALE_150
            if height < 900
            else mujoco.mjtFontScale.mjFONTSCALE_200
        )
        self._mjr = mujoco.MjrContext(model, scale)
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self._mjr)
        self.camera = self._camera(camera)
        self._opt = mujoco.MjvOption()
        self._opt.flags[mujoco.mjtVisFlag.mjVIS_CONTACTPOINT] = True  # drawn only in contact
        self._pert = mujoco.MjvPerturb()
        self._rect = mujoco.MjrRect(0, 0, width, height)
        self._rgb = np.empty((height, width, 3), dtype=np.uint8)
        self._border = max(3, round(min(width, height) / 60))  # [px] the contact tint

    def _camera(self, spec: CameraSpec | None) -> mujoco.MjvCamera:
        m, cam = self.model, mujoco.MjvCamera()
        name = spec.name if spec is not None else "workspace"
        cid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_CAMERA, name) if name else -1
        if spec is None or spec.name is not None:
            if cid < 0 and spec is not None:
                raise ConfigError(
                    "--camera", spec.name, f"one of {camera_names(m)} or {CAMERA_FORMAT}"
                )
            if cid >= 0:
                cam.type = mujoco.mjtCamera.mjCAMERA_FIXED
                cam.fixedcamid = cid
                return cam
            # a user scene without our camera: frame the paper's workspace
            spec = CameraSpec(None, -130.0, -20.0, 2.2, (0.45, 0.0, 0.1))
        cam.type = mujoco.mjtCamera.mjCAMERA_FREE
        if spec.lookat is not None:
            cam.lookat[:] = spec.lookat
        elif len(self._path):  # the centre of the path's bounding box
            cam.lookat[:] = (self._path.min(0) + self._path.max(0)) / 2
        cam.azimuth, cam.elevation, cam.distance = spec.azimuth, spec.elevation, spec.distance
        return cam

    def close(self) -> None:
        if self._ctx is not None:
            self._mjr.free()
            self._ctx.free()
            self._ctx = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def _add_line(self, a, b, rgba, width):
        scn = self.scene
        if scn.ngeom >= scn.maxgeom:
            return
        g = scn.geoms[scn.ngeom]
        mujoco.mjv_initGeom(
            g,
            mujoco.mjtGeom.mjGEOM_LINE,
            np.zeros(3),
            np.zeros(3),
            np.eye(3).ravel(),
            np.asarray(rgba, np.float32),
        )
        mujoco.mjv_connector(
            g, mujoco.mjtGeom.mjGEOM_LINE, width, np.asarray(a, float), np.asarray(b, float)
        )
        scn.ngeom += 1

    def _add_sphere(self, c, r, rgba):
        scn = self.scene
        if scn.ngeom >= scn.maxgeom:
            return
        g = scn.geoms[scn.ngeom]
        mujoco.mjv_initGeom(
            g,
            mujoco.mjtGeom.mjGEOM_SPHERE,
            np.array([r, r, r]),
            np.asarray(c, float),
            np.eye(3).ravel(),
            np.asarray(rgba, np.float32),
        )
        scn.ngeom += 1

    def state_at(self, t: float) -> tuple[float, bool]:
        """The tracking error [m] at time ``t`` [s] (interpolated) and whether a link touches an
        obstacle then (the logged signed distance of that 10 ms bin <= 0)."""
        if not len(self._t):
            return float("nan"), False
        err = float(np.interp(t, self._t, self._err))
        i = int(np.clip(np.searchsorted(self._t, t, side="right") - 1, 0, len(self._t) - 1))
        return err, bool(self._clear[i] <= 0)

    def frame(self, t: float) -> np.ndarray:
        """The RGB frame (height, width, 3) at time ``t`` [s] (joint angles interpolated)."""
        m, d = self.model, self.data
        q = np.array([np.interp(t, self._t, self._q[:, j]) for j in range(self._q.shape[1])])
        d.qpos[: len(q)] = q
        centres = self._obs_c + self._obs_v * t
        for i, mid in enumerate(self._mocap):
            if mid >= 0:
                d.mocap_pos[mid] = centres[i]
        mujoco.mj_kinematics(m, d)
        err, contact = self.state_at(t)
        if contact:  # MuJoCo's contacts, for their points (none while every link is clear)
            mujoco.mj_collision(m, d)
        else:
            d.ncon = 0
        mujoco.mj_camlight(m, d)  # camera and light poses (mj_kinematics leaves them at 0)
        mujoco.mjv_updateScene(
            m, d, self._opt, self._pert, self.camera, mujoco.mjtCatBit.mjCAT_ALL, self.scene
        )
        for a, b in zip(self._path[:-1], self._path[1:]):
            self._add_line(a, b, (0.15, 0.35, 0.95, 1.0), 3.0)
        n = int(np.searchsorted(self._t[self._trail_idx], t, side="right"))
        for a, b in zip(self._trail[: max(n - 1, 0)], self._trail[1:n]):
            self._add_line(a, b, (1.0, 0.5, 0.0, 1.0), 2.5)
        for c, r in zip(centres, self._obs_r):
            self._add_sphere(c, r + BOUNDARY, BOUNDARY_RGBA)
        mujoco.mjr_render(self._rect, self.scene, self._mjr)
        if self.overlay:
            left = "t\nerror" + ("\ncontact" if contact else "")
            right = f"{t:.2f} s\n" + ("-" if not np.isfinite(err) else f"{err * 1e3:.1f} mm")
            mujoco.mjr_overlay(
                mujoco.mjtFont.mjFONT_NORMAL,
                mujoco.mjtGridPos.mjGRID_TOPLEFT,
                self._rect,
                left,
                right + ("\nlink-obstacle" if contact else ""),
                self._mjr,
            )
        mujoco.mjr_readPixels(self._rgb, None, self._rect, self._mjr)
        img = np.flipud(self._rgb)
        if contact:
            b = self._border
            for edge in (img[:b], img[-b:], img[:, :b], img[:, -b:]):
                edge[:] = CONTACT_RGB
        return img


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


def _check(field, value, ok, allowed):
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
    progress=None,
    camera: CameraSpec | str | None = None,
    overlay: bool = True,
) -> Path:
    """Render ``LOG_DIR/log.npz`` to an MP4 (default ``LOG_DIR/video.mp4``), written atomically
    (an existing file is replaced only once the new one is complete).

    Args:
        speed: Playback speed (1 = real time, 2 = twice as fast).
        width, height: Frame size [px], even numbers.
        fps: Frames per second of the video.
        progress: Optional callable ``(frame_index, n_frames)``.
        camera: A named camera of the scene or ``azimuth,elevation,distance[,lookat]``
            (`parse_camera`); None: the scene's ``workspace`` camera.
        overlay: Draw the time and the tracking error on each frame.
    """

    log_dir = Path(log_dir)
    video = Path(video) if video else log_dir / "video.mp4"
    check_options(speed=speed, width=width, height=height, fps=fps, video=video)
    log = load_log(log_dir)
    if len(log["t_fine"]) == 0:
        raise ConfigError("LOG_DIR", str(log_dir), "a run log with at least one sample")
    model = plant_model(log_dir, log)
    camera = (
        camera
        if isinstance(camera, (CameraSpec, type(None)))
        else parse_camera(camera, camera_names(model))
    )  # before any frame is drawn
    sim_time = float(
        log["t_fine"][-1] + (log["t_fine"][1] - log["t_fine"][0] if len(log["t_fine"]) > 1 else 0.0)
    )
    check_frames(sim_time, speed, fps)
    times = frame_times(sim_time, speed, fps)

    import imageio_ffmpeg
    import mediapy

    mediapy.set_ffmpeg(imageio_ffmpeg.get_ffmpeg_exe())

    def write(tmp):
        with (
            Replay(model, log, width, height, camera=camera, overlay=overlay) as rp,
            mediapy.VideoWriter(
                tmp, shape=(height, width), fps=fps, codec="h264", qp=20, ffmpeg_args=ENCODER_ARGS
            ) as w,
        ):
            for i, t in enumerate(times):
                w.add_image(rp.frame(float(t)))
                if progress is not None:
                    progress(i + 1, len(times))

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
    return video
