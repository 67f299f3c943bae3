"""URDF arms as ROS description packages ship them, read into a `mujoco.MjSpec` in memory.

MuJoCo reads URDF itself, but a shipped description does not compile as given: its meshes are
``package://NAME/...`` URIs (MuJoCo takes them for paths), some are COLLADA (``.dae``, which
MuJoCo has no decoder for), and MuJoCo fuses the links at fixed joints into their parents
(``fusestatic``), so a tool link such as ``tool0`` or ``panda_hand_tcp`` disappears. Here the file
is parsed unedited and then, in the spec:

- ``package://NAME/rest`` resolves against the folders above the file (a folder named NAME, or a
  folder holding ``NAME`` or ``share/NAME``, as a ROS workspace or a Python package lays it out),
  then against the ``ROS_PACKAGE_PATH`` entries; ``file://`` and relative paths against the file's
  folder;
- COLLADA meshes are converted to vertices and faces by trimesh (with pycollada), in memory;
- ``compiler.fusestatic`` is turned off, so every link stays a body and keeps its name.

URDF ``<limit velocity>`` is not imported by MuJoCo; `urdf_joint_speeds` reads it.
"""

from __future__ import annotations

import os
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any

import numpy as np

from mjnmpc.errors import ConfigError, first_line

__all__ = ["is_urdf", "urdf_spec", "resolve_uri", "urdf_joint_speeds"]


def is_urdf(path: Path) -> bool:
    """A ``.urdf`` file, or an XML file whose root element is ``<robot>``."""
    if path.suffix.lower() == ".urdf":
        return True
    try:
        with open(path, "rb") as fh:
            head = fh.read(4096).decode("utf-8", "replace")
    except OSError:
        return False
    body = head.split("?>", 1)[-1] if head.lstrip().startswith("<?xml") else head
    while "<!--" in body and body.index("<!--") < body.find("<robot"):
        body = body.split("-->", 1)[-1]
    return body.lstrip().startswith("<robot")


def _package_folder(name: str, urdf: Path) -> Path | None:
    """The folder of ROS package ``name`` for a file at ``urdf``, or None."""
    here = urdf.resolve().parent
    for folder in (here, *here.parents):
        if folder.name == name:
            return folder
        for cand in (folder / name, folder / "share" / name):
            if cand.is_dir():
                return cand
    for entry in filter(None, os.environ.get("ROS_PACKAGE_PATH", "").split(os.pathsep)):
        e = Path(entry)
        if e.name == name and e.is_dir():
            return e
        for cand in (e / name, e / "share" / name):
            if cand.is_dir():
                return cand
    return None


def resolve_uri(uri: str, urdf: Path, field: str = "robot.mjcf") -> Path:
    """A mesh URI of a URDF as a path; `ConfigError` (one line) if its package is not found."""
    if uri.startswith("package://"):
        name, _, rest = uri[len("package://") :].partition("/")
        folder = _package_folder(name, urdf)
        if folder is None:
            raise ConfigError(
                f"{field}: mesh",
                uri,
                f"a package:// path whose package {name!r} is a folder above {urdf} "
                "or in ROS_PACKAGE_PATH",
            )
        return folder / rest
    if uri.startswith("file://"):
        return Path(uri[len("file://") :])
    p = Path(uri)
    return p if p.is_absolute() else urdf.parent / p


def _collada(path: Path, field: str) -> tuple[np.ndarray, np.ndarray]:
    """Vertices (V, 3) [m] and faces (F, 3) of a COLLADA file, its transforms and units applied."""
    try:
        import trimesh

        scene: Any = trimesh.load(str(path), force="scene")
        mesh = scene.to_mesh()  # the scene's geometry in one mesh, its transforms applied
    except Exception as exc:  # pycollada missing, or a file trimesh cannot read
        raise ConfigError(
            f"{field}: mesh", str(path), f"a COLLADA file trimesh can read ({first_line(exc)})"
        ) from None
    v = np.asarray(mesh.vertices, dtype=float)
    f = np.asarray(mesh.faces, dtype=int)
    if not len(v) or not len(f) or not np.all(np.isfinite(v)):
        raise ConfigError(f"{field}: mesh", str(path), "a COLLADA file with a finite mesh")
    return v, f


def urdf_spec(path: Path, field: str = "robot.mjcf") -> Any:
    """The URDF at ``path`` as a `mujoco.MjSpec` that compiles (see the module's notes)."""
    from mjnmpc._mujoco import mujoco

    spec = mujoco.MjSpec.from_file(str(path))
    spec.compiler.fusestatic = False
    # the URDF default discards geoms that collide with nothing when it compiles: the
    # planner's capsules (added later, `mjnmpc.robot.prepare`) are such geoms
    spec.compiler.discardvisual = False
    for mesh in spec.meshes:
        if not mesh.file:
            continue
        f = resolve_uri(mesh.file, path, field)
        if not f.is_file():
            raise ConfigError(f"{field}: mesh {mesh.name!r}", mesh.file, f"a file ({f} is not)")
        if f.suffix.lower() == ".dae":
            v, faces = _collada(f, field)
            mesh.file = ""
            mesh.uservert = v.ravel().tolist()
            mesh.userface = faces.ravel().tolist()
        else:
            mesh.file = str(f)
    return spec


def urdf_joint_speeds(path: Path) -> dict[str, float]:
    """``<limit velocity>`` of every joint that gives one [rad/s or m/s] (MuJoCo drops them)."""
    try:
        root = ET.parse(path).getroot()
    except (ET.ParseError, OSError):
        return {}
    out = {}
    for joint in root.iter("joint"):
        limit = joint.find("limit")
        if limit is None or "velocity" not in limit.attrib:
            continue
        try:
            v = float(limit.attrib["velocity"])
        except ValueError:
            continue
        if np.isfinite(v) and v > 0:
            out[joint.attrib.get("name", "")] = v
    return out
