"""Offscreen MP4 of a finished run: replays ``log.npz`` in the plant's own MuJoCo model.

A leaf module: the simulation loop never imports it (`mjnmpc.sim` is tested for that).

The scene shows the desired path (blue), the end-effector's trail (orange), the obstacles and
their translucent 0.2 m fuzzy boundary (Section V), seen from the scene's ``workspace`` camera.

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

import mujoco
import numpy as np

from mjnmpc.errors import ConfigError, RenderError
from mjnmpc.files import atomic_write

__all__ = ["render_log", "check_options", "frame_times", "Replay", "choose_backend", "BOUNDARY"]

BOUNDARY = 0.2  # [m] the fuzzy boundary drawn around each obstacle (Section V)
MAX_TRAIL_SEGMENTS = 300  # trail decimated to this many line segments over the whole run
BACKENDS = ("egl", "osmesa")
# x264's veryfast preset on one thread: the encoder runs beside the rasteriser on these 2 cores.
ENCODER_ARGS = ("-preset", "veryfast", "-threads", "1")

_PROBE = ("import sys, mujoco, importlib; b = sys.argv[1]; "
          "ctx = importlib.import_module('mujoco.' + b).GLContext(8, 8); ctx.make_current(); "
          "r = mujoco.MjrContext(mujoco.MjModel.from_xml_string('<mujoco/>'), 150); ctx.free()")


def _probe(backend: str) -> str | None:
    """None if ``backend`` can create a context here, else the first line of its error."""
    env = dict(os.environ, MUJOCO_GL=backend, PYOPENGL_PLATFORM=backend)
    try:
        p = subprocess.run([sys.executable, "-c", _PROBE, backend], env=env, capture_output=True,
                           text=True, timeout=60)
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
        raise RenderError(f"{os.environ['MJNMPC_GL_PROBLEM']}; set MUJOCO_GL=egl or osmesa with "
                          "its library installed, or unset it")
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
    raise RenderError("no offscreen OpenGL backend works here (" + "; ".join(errors) + "); "
                      "install EGL (libegl1, Mesa) or OSMesa (libosmesa6), or set MUJOCO_GL")


def _context(backend: str, width: int, height: int):
    os.environ.setdefault("PYOPENGL_PLATFORM", backend if backend != "glfw" else "")
    import importlib

    try:
        ctx = importlib.import_module(f"mujoco.{backend}").GLContext(width, height)
        ctx.make_current()
    except Exception as exc:
        raise RenderError(f"MUJOCO_GL={backend}: could not create an OpenGL context ({exc})") from None
    return ctx


def _model_for(log_dir: Path, log: dict) -> mujoco.MjModel:
    """The plant's model saved with the run (``plant.mjb.gz``), else the paper arm with the
    log's obstacles (a log without it, or one from another MuJoCo version)."""
    mjb = log_dir / "plant.mjb.gz"
    if mjb.is_file():
        import gzip
        import tempfile

        try:
            data = gzip.decompress(mjb.read_bytes())
        except (OSError, EOFError) as exc:
            raise ConfigError("LOG_DIR", str(mjb), f"a readable plant.mjb.gz ({exc})") from None
        with tempfile.TemporaryDirectory() as tmp:
            path = Path(tmp, "plant.mjb")
            path.write_bytes(data)
            try:
                return mujoco.MjModel.from_binary_path(str(path))
            except Exception:  # another MuJoCo version's binary format: rebuild below
                import warnings

                warnings.warn(f"{mjb} is from another MuJoCo version: replaying the paper arm "
                              "with the log's spheres instead", RuntimeWarning, stacklevel=2)
    from mjnmpc.obstacles import SphereObstacle
    from mjnmpc.plant import build_model

    obs = [SphereObstacle(tuple(c), float(r), tuple(v)) for c, r, v in
           zip(log["obstacle_centres"], log["obstacle_radii"], log["obstacle_velocities"])]
    return build_model(obstacles=obs)


class Replay:
    """Draws the state of a logged run at any time ``t`` into an RGB array.

    Args:
        model: The plant's model (obstacles as mocap bodies ``obstacle_i``).
        log: The run's log (``t_fine``, ``q_fine``, ``ee_fine``, waypoints, obstacles).
        width, height: Frame size [px].
        backend: OpenGL backend (default: `choose_backend`).
    """

    def __init__(self, model: mujoco.MjModel, log: dict, width: int = 640, height: int = 480,
                 backend: str | None = None, samples: int = 0, skybox: bool = True) -> None:
        self.model = model
        # The offscreen buffer is exactly the frame (a larger one costs fill and blit time);
        # multisampling costs 2-3x on a software rasteriser (llvmpipe): off unless asked for.
        model.vis.global_.offwidth, model.vis.global_.offheight = width, height
        model.vis.quality.offsamples = samples
        self.width, self.height = width, height
        self.data = mujoco.MjData(model)
        self.log = log
        self._t = np.asarray(log["t_fine"], float)
        self._q = np.asarray(log["q_fine"], float)
        ee = np.asarray(log["ee_fine"], float)
        step = max(1, int(np.ceil(len(ee) / MAX_TRAIL_SEGMENTS)))
        self._trail_idx = np.arange(0, len(ee), step)
        self._trail = ee[self._trail_idx]
        wp = np.asarray(log.get("waypoints", np.zeros((0, 3))), float).reshape(-1, 3)
        closed = bool(np.asarray(log.get("closed", False)))
        self._path = np.vstack([wp, wp[:1]]) if closed and len(wp) else wp
        self._obs_c = np.asarray(log.get("obstacle_centres", np.zeros((0, 3))), float).reshape(-1, 3)
        self._obs_v = np.asarray(log.get("obstacle_velocities", np.zeros_like(self._obs_c)), float).reshape(-1, 3)
        self._obs_r = np.asarray(log.get("obstacle_radii", np.zeros(0)), float).ravel()
        self._mocap = [model.body(f"obstacle_{i}").mocapid[0] for i in range(len(self._obs_r))
                       if mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, f"obstacle_{i}") >= 0]

        self._ctx = _context(backend or choose_backend(), width, height)
        n_extra = len(self._path) + len(self._trail) + len(self._obs_r) + 16
        self.scene = mujoco.MjvScene(model, maxgeom=model.ngeom + n_extra + 100)
        flags = self.scene.flags
        flags[mujoco.mjtRndFlag.mjRND_SHADOW] = False  # 66-82 ms/frame with, 12 without
        flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = False  # the floor mirror doubles the scene
        flags[mujoco.mjtRndFlag.mjRND_SKYBOX] = skybox
        self._mjr = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_150)
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self._mjr)
        self.camera = mujoco.MjvCamera()
        cam = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, "workspace")
        if cam >= 0:
            self.camera.type = mujoco.mjtCamera.mjCAMERA_FIXED
            self.camera.fixedcamid = cam
        else:  # a user scene without our camera: frame the paper's workspace
            self.camera.type = mujoco.mjtCamera.mjCAMERA_FREE
            self.camera.lookat[:] = (0.45, 0.0, 0.1)
            self.camera.distance, self.camera.azimuth, self.camera.elevation = 2.2, -130.0, -20.0
        self._opt = mujoco.MjvOption()
        self._pert = mujoco.MjvPerturb()
        self._rect = mujoco.MjrRect(0, 0, width, height)
        self._rgb = np.empty((height, width, 3), dtype=np.uint8)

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
        mujoco.mjv_initGeom(g, mujoco.mjtGeom.mjGEOM_LINE, np.zeros(3), np.zeros(3), np.eye(3).ravel(),
                            np.asarray(rgba, np.float32))
        mujoco.mjv_connector(g, mujoco.mjtGeom.mjGEOM_LINE, width, np.asarray(a, float), np.asarray(b, float))
        scn.ngeom += 1

    def _add_sphere(self, c, r, rgba):
        scn = self.scene
        if scn.ngeom >= scn.maxgeom:
            return
        g = scn.geoms[scn.ngeom]
        mujoco.mjv_initGeom(g, mujoco.mjtGeom.mjGEOM_SPHERE, np.array([r, r, r]), np.asarray(c, float),
                            np.eye(3).ravel(), np.asarray(rgba, np.float32))
        scn.ngeom += 1

    def frame(self, t: float) -> np.ndarray:
        """The RGB frame (height, width, 3) at time ``t`` [s] (joint angles interpolated)."""
        m, d = self.model, self.data
        q = np.array([np.interp(t, self._t, self._q[:, j]) for j in range(self._q.shape[1])])
        d.qpos[:len(q)] = q
        centres = self._obs_c + self._obs_v * t
        for i, mid in enumerate(self._mocap):
            if mid >= 0:
                d.mocap_pos[mid] = centres[i]
        mujoco.mj_kinematics(m, d)
        mujoco.mj_camlight(m, d)  # camera and light poses (mj_kinematics leaves them at 0)
        mujoco.mjv_updateScene(m, d, self._opt, self._pert, self.camera, mujoco.mjtCatBit.mjCAT_ALL,
                               self.scene)
        for a, b in zip(self._path[:-1], self._path[1:]):
            self._add_line(a, b, (0.15, 0.35, 0.95, 1.0), 3.0)
        n = int(np.searchsorted(self._t[self._trail_idx], t, side="right"))
        for a, b in zip(self._trail[:max(n - 1, 0)], self._trail[1:n]):
            self._add_line(a, b, (1.0, 0.5, 0.0, 1.0), 2.5)
        for c, r in zip(centres, self._obs_r):
            self._add_sphere(c, r + BOUNDARY, (0.95, 0.75, 0.2, 0.13))
        mujoco.mjr_render(self._rect, self.scene, self._mjr)
        mujoco.mjr_readPixels(self._rgb, None, self._rect, self._mjr)
        return np.flipud(self._rgb)


def frame_times(sim_time: float, speed: float, fps: int) -> np.ndarray:
    """Simulated times of the video's frames: ``round(sim_time / speed * fps)`` frames, one every
    ``speed / fps`` seconds, so the video lasts sim_time / speed within one frame."""
    n = max(1, int(round(sim_time / speed * fps)))
    return np.arange(n) * (speed / fps)


def _check(field, value, ok, allowed):
    if not ok:
        raise ConfigError(field, value, allowed)


def check_options(*, speed: float = 1.0, width: int = 640, height: int = 480, fps: int = 30,
                  video: str | Path | None = None, video_field: str = "--video") -> None:
    """Validate video options before any work is done (`mjnmpc run --video` checks first)."""
    _check("--speed", speed, isinstance(speed, (int, float)) and bool(np.isfinite(speed)) and speed > 0,
           "a finite number > 0")
    for name, v in (("--width", width), ("--height", height)):
        _check(name, v, isinstance(v, int) and 16 <= v <= 4096 and v % 2 == 0,
               "an even integer in [16, 4096] (H.264 with yuv420p needs even sizes)")
    _check("--fps", fps, isinstance(fps, int) and 1 <= fps <= 240, "an integer in [1, 240]")
    if video is not None and Path(video).suffix.lower() != ".mp4":
        raise ConfigError(video_field, str(video), "a path ending in .mp4")


def render_log(log_dir: str | Path, video: str | Path | None = None, *, speed: float = 1.0,
               width: int = 640, height: int = 480, fps: int = 30, progress=None) -> Path:
    """Render ``LOG_DIR/log.npz`` to an MP4 (default ``LOG_DIR/video.mp4``), written atomically
    (an existing file is replaced only once the new one is complete).

    Args:
        speed: Playback speed (1 = real time, 2 = twice as fast).
        width, height: Frame size [px], even numbers.
        fps: Frames per second of the video.
        progress: Optional callable ``(frame_index, n_frames)``.
    """
    from mjnmpc.plot import load_log

    log_dir = Path(log_dir)
    video = Path(video) if video else log_dir / "video.mp4"
    check_options(speed=speed, width=width, height=height, fps=fps, video=video)
    log = load_log(log_dir)
    if len(log["t_fine"]) == 0:
        raise ConfigError("LOG_DIR", str(log_dir), "a run log with at least one sample")
    model = _model_for(log_dir, log)
    sim_time = float(log["t_fine"][-1] + (log["t_fine"][1] - log["t_fine"][0] if len(log["t_fine"]) > 1 else 0.0))
    times = frame_times(sim_time, speed, fps)

    import imageio_ffmpeg
    import mediapy

    mediapy.set_ffmpeg(imageio_ffmpeg.get_ffmpeg_exe())

    def write(tmp):
        with Replay(model, log, width, height) as rp, \
                mediapy.VideoWriter(tmp, shape=(height, width), fps=fps, codec="h264", qp=20,
                                    ffmpeg_args=ENCODER_ARGS) as w:
            for i, t in enumerate(times):
                w.add_image(rp.frame(float(t)))
                if progress is not None:
                    progress(i + 1, len(times))

    atomic_write(video, write, suffix=".mp4")
    return video
