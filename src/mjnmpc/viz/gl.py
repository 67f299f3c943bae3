"""The OpenGL backend of the offscreen renderer, chosen before this process touches OpenGL.

``MUJOCO_GL`` if it names ``egl``, ``osmesa`` or ``glfw``; otherwise ``egl``, then ``osmesa``.
PyOpenGL fixes its platform at first import, so each backend is probed in a short subprocess.
"""

from __future__ import annotations

import functools
import os
import subprocess
import sys
from collections.abc import Callable
from typing import Any

from mjnmpc.errors import RenderError

__all__ = ["BACKENDS", "choose_backend", "gl_context"]

BACKENDS = ("egl", "osmesa")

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
def choose_backend(probe: Callable[[str], str | None] = _probe) -> str:
    """The OpenGL backend to render with; `RenderError` naming each failure if none works.

    Args:
        probe: ``backend -> None`` if it works here, else its error (default: a subprocess
            that creates a context).
    """
    requested = os.environ.get("MUJOCO_GL", "").strip().lower()
    if os.environ.get("MJNMPC_GL_PROBLEM"):  # set by mjnmpc/__init__ before importing mujoco
        raise RenderError(
            f"{os.environ['MJNMPC_GL_PROBLEM']}; set MUJOCO_GL=egl or osmesa with "
            "its library installed, or unset it"
        )
    order: tuple[str, ...]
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


def gl_context(backend: str, width: int, height: int) -> Any:
    """A current OpenGL context of ``backend`` for a ``width`` x ``height`` [px] buffer (MuJoCo's
    ``GLContext``); `RenderError` if it cannot be made."""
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
