"""The one door to MuJoCo: every project module imports it as ``from mjnmpc._mujoco import mujoco``.

``import mujoco`` itself fails with a traceback when ``MUJOCO_GL`` names a backend whose library
is missing (``osmesa`` without libOSMesa) or is not a backend at all. So, right before MuJoCo is
first imported, and only then, this module checks ``MUJOCO_GL``; if it cannot work, it sets
``MUJOCO_GL=disable`` (simulation needs no OpenGL) and records the problem in
``MJNMPC_GL_PROBLEM``, which `mjnmpc.viz.render` reports in one line when asked to render.
``import mjnmpc`` alone changes nothing in the environment.
"""

from __future__ import annotations

import os
import sys

__all__ = ["mujoco", "rollout", "guard_gl_env"]

_VALID_GL = {
    "",
    "disable",
    "disabled",
    "off",
    "false",
    "0",
    "enable",
    "enabled",
    "on",
    "true",
    "1",
    "glfw",
    "glx",
    "egl",
    "osmesa",
}
_GL_LIBS = {"osmesa": "OSMesa", "egl": "EGL"}


def guard_gl_env() -> None:
    """Make ``import mujoco`` survive an unusable ``MUJOCO_GL`` (a no-op once MuJoCo is loaded)."""
    if "mujoco" in sys.modules:  # too late to matter, and not ours to change
        return
    gl = os.environ.get("MUJOCO_GL", "").strip().lower()
    if gl not in _VALID_GL:
        os.environ["MJNMPC_GL_PROBLEM"] = f"MUJOCO_GL={gl} is not a backend (egl, osmesa, glfw)"
        os.environ["MUJOCO_GL"] = "disable"
    elif gl in _GL_LIBS:
        from ctypes.util import find_library

        if find_library(_GL_LIBS[gl]) is None:
            lib = _GL_LIBS[gl]
            os.environ["MJNMPC_GL_PROBLEM"] = f"MUJOCO_GL={gl}, but lib{lib} is not installed"
            os.environ["MUJOCO_GL"] = "disable"


guard_gl_env()

import mujoco  # noqa: E402  (after the guard, on purpose)
from mujoco import rollout  # noqa: E402
