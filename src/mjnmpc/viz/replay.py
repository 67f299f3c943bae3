"""The state of a logged run drawn at any time, into an RGB array (`Replay`), in the plant's own
MuJoCo model.

The scene shows the arm's links (in greys), the obstacles (red) and the spheres' translucent
0.2 m fuzzy boundary (Section V), the desired path (blue) and the end-effector's trail (orange).
Marks drawn over the image (seen even where the arm stands in front of them):

* while a link is within the boundary of an obstacle (the logged clearance of the 10 ms bin
  < 0.2 m), the closest pair: a yellow line between the link's and the obstacle's nearest points
  (MuJoCo's ``mj_geomDistance`` over the plant's distance pairs), a small ring at each end;
* a contact (a bin's signed distance <= 0) is held for at least CONTACT_HOLD of video from its
  first bin (or to its end if longer): a magenta ring around its point (the middle of the
  closest pair at its deepest bin), a red border, and "contact at t" in the overlay. MuJoCo's own
  contact points (magenta discs) are drawn during the bins themselves.

Without a given camera, a run with contacts is seen from a view of its contact points
(`mjnmpc.viz.camera.contact_camera`).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from mjnmpc._mujoco import mujoco
from mjnmpc.robot.params import FUZZY_BOUNDARY as BOUNDARY  # [m] Section V
from mjnmpc.viz import scene as sc
from mjnmpc.viz.camera import CameraSpec, camera_names, contact_camera, make_camera, parse_camera
from mjnmpc.viz.gl import choose_backend, gl_context

__all__ = ["Replay", "BOUNDARY", "CONTACT_HOLD"]

PATH_TOLERANCE = 5e-4  # [m] the desired path is drawn as a polyline this close to it
PATH_RGBA = (0.15, 0.35, 0.95, 1.0)
TRAIL_RGBA = (1.0, 0.5, 0.0, 1.0)
BOUNDARY_RGBA = (0.85, 0.9, 1.0, 0.12)  # pale: the red obstacle stays red seen through it
CONTACT_POINT_RGBA = (1.0, 0.1, 1.0, 1.0)  # MuJoCo's contact points
CONTACT_RGB = (230, 25, 25)  # the frame's border while a contact is shown
PAIR_RGB = (255, 215, 0)  # the closest link-obstacle pair within the boundary
MARKER_RGB = (255, 25, 255)  # the ring around a contact's point, held
CONTACT_HOLD = 0.5  # [s] of video: the least time a contact stays on screen
FAR = 10.0  # [m] beyond any distance of the workspace (the plant's sensor cutoff)


class Replay:
    """Draws the state of a logged run at any time ``t`` into an RGB array.

    Args:
        model: The plant's model (obstacles as mocap bodies ``obstacle_i``, shapes as geoms
            ``obstacle_shape_k``, a ``GEOMDIST`` sensor per link-obstacle pair). Recoloured in
            place: links grey, obstacles red.
        log: The run's log (``t_fine``, ``q_fine``, ``ee_fine``, ``ref_fine``,
            ``clearance_fine``, obstacles).
        width: Frame width [px].
        height: Frame height [px].
        backend: OpenGL backend (default: `mjnmpc.viz.gl.choose_backend`).
        samples: Multisampling (0: off; it costs 2-3x on a software rasteriser).
        skybox: Draw the skybox.
        camera: A `CameraSpec`, or ``--camera`` text (`parse_camera`); None: the scene's
            ``workspace`` camera, turned to see the run's contacts (`contact_camera`).
        overlay: Draw the time and the tracking error on the frame.
        speed: Playback speed of the video the frames are for (a contact is held for
            CONTACT_HOLD * speed of simulated time).

    Attributes:
        contacts: The run's `mjnmpc.viz.scene.Contact` stretches.
        contacts_seen: How many of their points the camera sees (of at most
            `mjnmpc.viz.camera.MAX_TESTED` tested; 0 with a given camera).
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        log: dict[str, np.ndarray],
        width: int = 640,
        height: int = 480,
        backend: str | None = None,
        samples: int = 0,
        skybox: bool = True,
        camera: CameraSpec | str | None = None,
        overlay: bool = True,
        speed: float = 1.0,
    ) -> None:
        if not isinstance(camera, (CameraSpec, type(None))):
            camera = parse_camera(camera, camera_names(model))
        self.model, self.log = model, log
        self.width, self.height, self.overlay = width, height, overlay
        self._style(samples)
        self.data = mujoco.MjData(model)
        self._read_log(log)
        self._pairs = sc.distance_pairs(model)
        self._hold = CONTACT_HOLD * float(speed)
        self.contacts = self._find_contacts()
        self._ctx: Any = gl_context(backend or choose_backend(), width, height)
        self._make_scene(skybox)
        self.camera = make_camera(model, camera, self._centre())
        self.contacts_seen = 0
        points = [(c.deepest, c.point, c.normal) for c in self.contacts if c.point is not None]
        if camera is None and points:
            self.camera, self.contacts_seen = contact_camera(
                model,
                self.data,
                self.camera,
                self.scene,
                points,
                self._centre(),
                aspect=width / height,
                geomgroup=np.asarray(self._opt.geomgroup, np.uint8),
                pose=self.pose,
            )

    # -- set-up --------------------------------------------------------------------------------

    def _style(self, samples: int) -> None:
        m = self.model
        # The offscreen buffer is exactly the frame (a larger one costs fill and blit time);
        # multisampling costs 2-3x on a software rasteriser (llvmpipe): off unless asked for.
        m.vis.global_.offwidth, m.vis.global_.offheight = self.width, self.height
        m.vis.quality.offsamples = samples
        sc.recolour(m)
        # contact points: small magenta discs (the default is 30 % of the scene's mean size)
        m.vis.rgba.contactpoint[:] = CONTACT_POINT_RGBA
        m.vis.rgba.contactgap[:] = CONTACT_POINT_RGBA  # contacts without constraints (only
        # mj_collision runs here) are drawn in the "gap" colour
        m.vis.scale.contactwidth, m.vis.scale.contactheight = 0.08, 0.03

    def _read_log(self, log: dict[str, np.ndarray]) -> None:
        self._t = np.asarray(log["t_fine"], float)
        self._q = np.asarray(log["q_fine"], float)
        ee = np.asarray(log["ee_fine"], float)
        ref = np.asarray(log.get("ref_fine", ee), float).reshape(-1, 3)
        step = max(1, int(np.ceil(len(ee) / sc.MAX_TRAIL_SEGMENTS)))
        trail_idx = np.arange(0, len(ee), step)
        self._trail, self._trail_t = ee[trail_idx], self._t[trail_idx]
        # the desired path as the run asked for it (any path kind), in as few segments as
        # draw it to 0.5 mm (a rectangle: its corners; each segment is a geom every frame)
        self._path = sc.simplify(ref, PATH_TOLERANCE)
        self._err = (
            np.linalg.norm(ee - ref, axis=1) if len(ref) == len(ee) else np.full(len(ee), np.nan)
        )
        n = len(self._t)
        clear = np.asarray(log.get("clearance_fine", np.full(n, np.inf)), float)
        self._clear = clear if len(clear) == n else np.full(n, np.inf)
        self._obs_c = np.asarray(log.get("obstacle_centres", np.zeros((0, 3))), float)
        self._obs_c = self._obs_c.reshape(-1, 3)
        self._obs_v = np.asarray(
            log.get("obstacle_velocities", np.zeros_like(self._obs_c)), float
        ).reshape(-1, 3)
        self._obs_r = np.asarray(log.get("obstacle_radii", np.zeros(0)), float).ravel()
        self._mocap = [
            (i, int(self.model.body(f"obstacle_{i}").mocapid[0]))
            for i in range(len(self._obs_r))
            if mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, f"obstacle_{i}") >= 0
        ]

    def _find_contacts(self) -> list[sc.Contact]:
        out = []
        dt = float(self._t[1] - self._t[0]) if len(self._t) > 1 else 0.0
        for first, last in sc.contact_spans(self._t, self._clear):
            k = first + int(np.argmin(self._clear[first : last + 1]))
            self.pose(float(self._t[k]))
            pair = sc.closest_pair(self.model, self.data, self._pairs, FAR)
            point = None if pair is None else pair.points.mean(axis=0)
            normal = None if pair is None else pair.normal(self.data)
            out.append(
                sc.Contact(
                    float(self._t[first]),
                    float(self._t[last]) + dt,
                    float(self._t[k]),
                    point,
                    normal,
                )
            )
        self._contact_start = np.array([c.start for c in out])
        return out

    def _make_scene(self, skybox: bool) -> None:
        m = self.model
        n_extra = len(self._path) + len(self._trail) + len(self._obs_r) + 16
        self.scene = mujoco.MjvScene(m, maxgeom=m.ngeom + n_extra + 100)
        flags = self.scene.flags
        flags[mujoco.mjtRndFlag.mjRND_SHADOW] = False  # 66-82 ms/frame with, 12 without
        flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = False  # the floor mirror doubles the scene
        flags[mujoco.mjtRndFlag.mjRND_SKYBOX] = skybox
        # the overlay's font, by frame height (150 % reads well at 480 px)
        font = mujoco.mjtFontScale
        scale = (
            font.mjFONTSCALE_100
            if self.height < 360
            else font.mjFONTSCALE_150
            if self.height < 900
            else font.mjFONTSCALE_200
        )
        self._mjr = mujoco.MjrContext(m, scale)
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self._mjr)
        self._opt = mujoco.MjvOption()
        self._opt.flags[mujoco.mjtVisFlag.mjVIS_CONTACTPOINT] = True  # drawn only in contact
        self._pert = mujoco.MjvPerturb()
        self._rect = mujoco.MjrRect(0, 0, self.width, self.height)
        self._rgb = np.empty((self.height, self.width, 3), dtype=np.uint8)
        self._border = max(3, round(min(self.width, self.height) / 60))  # [px] the contact tint

    def _centre(self) -> np.ndarray | None:
        """The centre of the path's bounding box [m] (what a free camera looks at)."""
        return (self._path.min(0) + self._path.max(0)) / 2 if len(self._path) else None

    def close(self) -> None:
        """Free the OpenGL context (the replay draws no more frames)."""
        if self._ctx is not None:
            self._mjr.free()
            self._ctx.free()
            self._ctx = None

    def __enter__(self) -> Replay:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- one frame -----------------------------------------------------------------------------

    def _bin(self, t: float) -> int:
        """The 10 ms bin holding ``t`` [s] (the first or last one outside the log)."""
        return int(np.clip(np.searchsorted(self._t, t, side="right") - 1, 0, len(self._t) - 1))

    def _interp(self, values: np.ndarray, t: float) -> np.ndarray:
        """``values`` (per bin) at ``t`` [s], linear between bins, held outside (np.interp's
        formula, without its per-call copy of the whole column)."""
        n = len(self._t)
        if t <= self._t[0] or n == 1:
            return values[0]
        if t >= self._t[-1]:
            return values[-1]
        i = min(int(np.searchsorted(self._t, t, side="right")) - 1, n - 2)
        slope = (values[i + 1] - values[i]) / (self._t[i + 1] - self._t[i])
        return slope * (t - self._t[i]) + values[i]

    def pose(self, t: float) -> None:
        """``data`` in the run's state at ``t`` [s]: joints interpolated, obstacles moved, the
        poses of geoms, cameras and lights computed."""
        m, d = self.model, self.data
        q = self._interp(self._q, t)
        d.qpos[: len(q)] = q
        centres = self._obs_c + self._obs_v * t
        for i, mid in self._mocap:
            if mid >= 0:
                d.mocap_pos[mid] = centres[i]
        mujoco.mj_kinematics(m, d)
        mujoco.mj_camlight(m, d)  # camera and light poses (mj_kinematics leaves them at 0)

    def state_at(self, t: float) -> tuple[float, bool]:
        """The tracking error [m] at time ``t`` [s] (interpolated) and whether a link touches an
        obstacle then (the logged signed distance of that 10 ms bin <= 0)."""
        if not len(self._t):
            return float("nan"), False
        return float(self._interp(self._err, t)), bool(self._clear[self._bin(t)] <= 0)

    def shown_contact(self, t: float) -> sc.Contact | None:
        """The contact the frame at ``t`` [s] shows: the latest to start by ``t``, while ``t``
        is within CONTACT_HOLD of video of its start or before its end; else None."""
        k = int(np.searchsorted(self._contact_start, t, side="right")) - 1
        if k < 0:
            return None
        c = self.contacts[k]
        return c if t < max(c.end, c.start + self._hold) else None

    def held_times(self, times: np.ndarray, fps: int) -> np.ndarray:
        """The video's frame times [s] (``fps`` frames a second), with the last frame repeated
        (frozen) until the run's last contact has been on screen for CONTACT_HOLD of video (a
        contact near the end of the run)."""
        if not self.contacts or not len(times):
            return times
        c = self.contacts[-1]
        if times[-1] >= c.start + self._hold:
            return times
        shown = int(np.sum(times >= c.start))
        extra = int(np.ceil(CONTACT_HOLD * fps - 1e-9)) - shown
        last = max(float(times[-1]), c.start)
        return np.r_[times, np.full(max(extra, 0), last)]

    def _decorate(self, t: float) -> None:
        scn = self.scene
        for a, b in zip(self._path[:-1], self._path[1:]):
            sc.add_line(scn, a, b, PATH_RGBA, 3.0)
        n = int(np.searchsorted(self._trail_t, t, side="right"))
        for a, b in zip(self._trail[: max(n - 1, 0)], self._trail[1:n]):
            sc.add_line(scn, a, b, TRAIL_RGBA, 2.5)
        for c, r in zip(self._obs_c + self._obs_v * t, self._obs_r):
            sc.add_sphere(scn, c, r + BOUNDARY, BOUNDARY_RGBA)

    def _mark(self, img: np.ndarray, t: float, shown: sc.Contact | None) -> None:
        """The closest pair (within the boundary) and the contact shown, over the image."""
        pair = None
        if self._clear[self._bin(t)] < BOUNDARY or shown is not None:
            near = sc.closest_pair(self.model, self.data, self._pairs, BOUNDARY)
            pair = None if near is None else near.points
        points = [p for p in (pair, None if shown is None else shown.point) if p is not None]
        if not points:
            return
        eyes = self.scene.camera  # drawn in mono: the two eyes' average
        glcam = mujoco.mjv_averageCamera(eyes[0], eyes[1])
        px = sc.project(glcam, np.vstack(points), self.width, self.height)
        if px is None:  # behind the camera
            return
        h = self.height
        if pair is not None:
            sc.draw_segment(img, px[0], px[1], max(2.0, h / 200), PAIR_RGB)
            for p in px[:2]:
                sc.draw_ring(img, p, max(4.0, h / 90), max(2.0, h / 240), PAIR_RGB)
        if shown is not None and shown.point is not None:
            sc.draw_ring(img, px[-1], max(6.0, h / 24), max(2.0, h / 160), MARKER_RGB)

    def frame(self, t: float) -> np.ndarray:
        """The RGB frame (height, width, 3) at time ``t`` [s] (joint angles interpolated)."""
        m, d = self.model, self.data
        self.pose(t)
        err, contact = self.state_at(t)
        shown = self.shown_contact(t)
        if contact:  # MuJoCo's contacts, for their points (none while every link is clear)
            mujoco.mj_collision(m, d)
        else:
            d.ncon = 0
        mujoco.mjv_updateScene(
            m, d, self._opt, self._pert, self.camera, mujoco.mjtCatBit.mjCAT_ALL, self.scene
        )
        self._decorate(t)
        mujoco.mjr_render(self._rect, self.scene, self._mjr)
        if self.overlay:
            left = "t\nerror" + ("\ncontact" if shown is not None else "")
            right = f"{t:.2f} s\n" + ("-" if not np.isfinite(err) else f"{err * 1e3:.1f} mm")
            if shown is not None:
                right += f"\nat {shown.start:.2f} s"
            mujoco.mjr_overlay(
                mujoco.mjtFont.mjFONT_NORMAL,
                mujoco.mjtGridPos.mjGRID_TOPLEFT,
                self._rect,
                left,
                right,
                self._mjr,
            )
        mujoco.mjr_readPixels(self._rgb, None, self._rect, self._mjr)
        img = np.flipud(self._rgb)
        self._mark(img, t, shown)
        if shown is not None:
            b = self._border
            for edge in (img[:b], img[-b:], img[:, :b], img[:, -b:]):
                edge[:] = CONTACT_RGB
        return img
