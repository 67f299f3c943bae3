"""The video's camera: the scene's named cameras, a free camera from ``--camera`` text, and the
rule that turns the view towards a contact the default camera cannot see (`contact_camera`).

The rule: with no ``--camera`` given and a run with contacts, the contact points (the middle
of the closest link-obstacle pair at each contact's deepest instant) are tested from the default
camera. A contact is seen when its point lies inside the image (IMAGE_MARGIN in from the
edges), a ray from the camera to it meets no geom of the scene (arm, obstacles, floor) more than
SEEN_WITHIN before it (`mujoco.mj_ray`), and the line of sight makes at least MIN_SIDE_ANGLE
with the contact's normal (the line through the pair), so that link and obstacle stand side by
side in the image rather than one in front of the other. If the default camera sees every
contact it stays. Otherwise the camera orbits the vertical axis through the path's centre (the
centre of its bounding box), looking at the point of that axis at the height of the default
camera's line of sight there, from the default camera's position to start with, in AZIMUTH_STEP
steps either way; the first azimuth that sees the most contacts (the nearest to the default on
ties) wins. A run with more than MAX_TESTED contacts is judged on MAX_TESTED of them, evenly
spaced through the run.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
from typing import NamedTuple

import numpy as np

from mjnmpc._mujoco import mujoco
from mjnmpc.errors import ConfigError

__all__ = [
    "CAMERA_FORMAT",
    "CameraSpec",
    "camera_names",
    "parse_camera",
    "sees",
    "contact_camera",
]

CAMERA_FORMAT = "azimuth,elevation,distance[,lookat_x,lookat_y,lookat_z]"
AZIMUTH_STEP = 5.0  # [deg] between the orbit's candidate views
IMAGE_MARGIN = 0.1  # a seen point lies this share of the half image inside its edges
SEEN_WITHIN = 0.01  # [m] a seen point: no geom meets the ray farther than this before it
MIN_SIDE_ANGLE = 60.0  # [deg] between the line of sight and a seen contact's normal
MAX_TESTED = 20  # contacts the rule tests at most (evenly spaced through the run): bounded work
# a user scene without a camera named "workspace": a view of the paper's workspace
FALLBACK = (-130.0, -20.0, 2.2, (0.45, 0.0, 0.1))  # [deg], [deg], [m], [m]


class CameraSpec(NamedTuple):
    """A view of the scene: a named camera of the model, or a free camera.

    Attributes:
        name: The model's camera (None: a free camera).
        azimuth: [deg] of the free camera.
        elevation: [deg] of the free camera, in [-90, 90].
        distance: [m] from the look-at point, > 0.
        lookat: (3,) [m] the point looked at (None: the centre of the path).
    """

    name: str | None = None
    azimuth: float = 0.0
    elevation: float = 0.0
    distance: float = 1.0
    lookat: tuple[float, ...] | None = None


def camera_names(model: mujoco.MjModel) -> list[str]:
    """The named cameras of a model."""
    return [model.camera(i).name for i in range(model.ncam) if model.camera(i).name]


def parse_camera(text: str | None, names: Iterable[str]) -> CameraSpec | None:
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


def make_camera(
    model: mujoco.MjModel, spec: CameraSpec | None, centre: np.ndarray | None
) -> mujoco.MjvCamera:
    """The `mujoco.MjvCamera` of ``spec`` (None: the scene's ``workspace`` camera, else
    `FALLBACK`); a free camera without a look-at point looks at ``centre`` [m]."""
    cam = mujoco.MjvCamera()
    name = spec.name if spec is not None else "workspace"
    cid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, name) if name else -1
    if spec is None or spec.name is not None:
        if cid < 0 and spec is not None:
            raise ConfigError(
                "--camera", spec.name, f"one of {camera_names(model)} or {CAMERA_FORMAT}"
            )
        if cid >= 0:
            cam.type = mujoco.mjtCamera.mjCAMERA_FIXED
            cam.fixedcamid = cid
            return cam
        spec = CameraSpec(None, *FALLBACK)
    cam.type = mujoco.mjtCamera.mjCAMERA_FREE
    if spec.lookat is not None:
        cam.lookat[:] = spec.lookat
    elif centre is not None:
        cam.lookat[:] = centre
    cam.azimuth, cam.elevation, cam.distance = spec.azimuth, spec.elevation, spec.distance
    return cam


def _gl_camera(
    model: mujoco.MjModel, data: mujoco.MjData, cam: mujoco.MjvCamera, scene: mujoco.MjvScene
):
    """The mono view of ``cam``: the average of the scene's two eyes (as `mujoco.mjr_render`
    draws it; each eye is offset by half the interpupillary distance)."""
    mujoco.mjv_updateCamera(model, data, cam, scene)
    return mujoco.mjv_averageCamera(scene.camera[0], scene.camera[1])


def sees(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    cam: mujoco.MjvCamera,
    scene: mujoco.MjvScene,
    point: np.ndarray,
    normal: np.ndarray | None = None,
    *,
    aspect: float,
    geomgroup: np.ndarray | None = None,
) -> bool:
    """Whether ``cam`` sees ``point`` [m] in the state of ``data`` (poses computed): inside the
    image of width/height ``aspect`` (IMAGE_MARGIN in from its edges), no geom meets the ray
    from the camera more than SEEN_WITHIN before the point (`mujoco.mj_ray`; ``geomgroup``: the
    groups drawn), and, given a contact's ``normal``, the ray at least MIN_SIDE_ANGLE from it."""
    gl = _gl_camera(model, data, cam, scene)
    pos, fwd, up = (np.asarray(v, float) for v in (gl.pos, gl.forward, gl.up))
    rel = np.asarray(point, float) - pos
    depth = float(rel @ fwd)
    if depth <= gl.frustum_near:
        return False
    half_h = (gl.frustum_top - gl.frustum_bottom) / 2 / gl.frustum_near
    y = float(rel @ up) / depth
    x = float(rel @ np.cross(fwd, up)) / depth
    inside = 1.0 - IMAGE_MARGIN
    if abs(x) > inside * half_h * aspect or abs(y) > inside * half_h:
        return False
    dist = float(np.linalg.norm(rel))
    if normal is not None:
        n = np.asarray(normal, float)
        cos = abs(float(rel @ n)) / (dist * max(float(np.linalg.norm(n)), 1e-12))
        if cos > np.cos(np.radians(MIN_SIDE_ANGLE)):
            return False
    geomid = np.zeros(1, np.int32)
    group = None if geomgroup is None else np.asarray(geomgroup, np.uint8)
    hit = mujoco.mj_ray(model, data, pos, rel / dist, group, 1, -1, geomid)
    return hit < 0 or hit >= dist - SEEN_WITHIN


def _orbit(model, data, cam, scene, centre) -> tuple[np.ndarray, float, float, float]:
    """(look-at [m], azimuth [deg], elevation [deg], distance [m]) of the free camera at
    ``cam``'s position looking at the point above or below ``centre`` [m] at the height of
    ``cam``'s line of sight there (so the orbit keeps its vertical framing); the distance scaled
    to the free camera's field of view."""
    gl = _gl_camera(model, data, cam, scene)
    pos, fwd = np.asarray(gl.pos, float), np.asarray(gl.forward, float)
    centre = np.asarray(centre, float)
    along = float((centre - pos) @ fwd)
    lookat = np.r_[centre[:2], (pos + along * fwd)[2]]
    rel = lookat - pos
    dist = max(float(np.linalg.norm(rel)), 0.1)
    az = float(np.degrees(np.arctan2(rel[1], rel[0])))
    el = float(np.degrees(np.arcsin(np.clip(rel[2] / dist, -1.0, 1.0))))
    if cam.type == mujoco.mjtCamera.mjCAMERA_FIXED:
        fovy = float(model.cam_fovy[cam.fixedcamid])
        dist *= np.tan(np.radians(fovy) / 2) / np.tan(np.radians(model.vis.global_.fovy) / 2)
    return lookat, az, el, dist


def contact_camera(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    default: mujoco.MjvCamera,
    scene: mujoco.MjvScene,
    contacts: Sequence[tuple[float, np.ndarray, np.ndarray | None]],
    centre: np.ndarray | None,
    *,
    aspect: float,
    geomgroup: np.ndarray | None = None,
    pose: Callable[[float], None],
) -> tuple[mujoco.MjvCamera, int]:
    """The camera of the rule in the module's docstring, and how many of the contacts tested
    (at most MAX_TESTED) it sees.

    Args:
        default: The camera used without contacts.
        contacts: ``(t, point, normal)`` per contact: its time [s], its point [m] and the
            direction of its normal (None: not known).
        centre: [m] the orbit's look-at point (None: the contacts' mean point).
        aspect: Width / height of the image, as for `sees`.
        geomgroup: The geom groups drawn, as for `sees`.
        pose: Callable ``(t)`` that puts ``data`` in the run's state at ``t`` [s] (joints,
            obstacles) with its poses (kinematics, cameras).
    """

    def count(cam) -> int:
        n = 0
        for t, point, normal in contacts:
            pose(t)
            n += sees(model, data, cam, scene, point, normal, aspect=aspect, geomgroup=geomgroup)
        return n

    if len(contacts) > MAX_TESTED:
        contacts = [contacts[int(i)] for i in np.linspace(0, len(contacts) - 1, MAX_TESTED)]
    best, seen = default, count(default)
    if seen == len(contacts):
        return best, seen
    if centre is None:
        centre = np.mean([p for _, p, _ in contacts], axis=0)
    lookat, az0, el, dist = _orbit(model, data, default, scene, centre)
    steps = int(round(180.0 / AZIMUTH_STEP))
    for k in range(1, steps + 1):
        for sign in (1, -1) if k < steps else (1,):
            cam = mujoco.MjvCamera()
            cam.type = mujoco.mjtCamera.mjCAMERA_FREE
            cam.lookat[:] = lookat
            cam.azimuth, cam.elevation, cam.distance = az0 + sign * k * AZIMUTH_STEP, el, dist
            n = count(cam)
            if n > seen:
                best, seen = cam, n
                if seen == len(contacts):
                    return best, seen
    return best, seen
