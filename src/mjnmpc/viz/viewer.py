"""Watch a run live: MuJoCo's passive viewer (`mujoco.viewer.launch_passive`) on the plant's
scene, fed by the loop's per-sample hook (`mjnmpc.sim.loop.Observer`), so the loop imports no
viewer code.

The viewer shows its own copy of the scene (every obstacle, as replays show them), set to each
physics state of a hold at up to `FPS` frames a second and paced to ``speed`` times real time:
the loop waits for the viewer, so the run takes ``duration / speed`` of wall time at least
(slower controllers are shown as fast as they go). Closing the window lets the run go on at
full speed. Needs a display (X11 or Wayland) and GLFW: without one, `RenderError` in one line
before the run starts (`check_display`).
"""

from __future__ import annotations

import math
import numbers
import os
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Mapping
from typing import Any

import numpy as np

from mjnmpc._mujoco import mujoco
from mjnmpc.errors import ConfigError, RenderError
from mjnmpc.scenario.model import Scenario
from mjnmpc.sim.loop import Observer
from mjnmpc.sim.plant import Plant

__all__ = ["FPS", "MAX_SPEED", "LiveViewer", "check_display"]

FPS = 60.0  # [1/s] frames shown per second of wall time, at most
MAX_SPEED = 1000.0  # playback speeds above this show one frame per sample anyway
PROBE_TIMEOUT = 20.0  # [s] for the display probe (a software-GL X server is slow to start)

# A GLFW window that can be created and shown: what launch_passive needs. Its thread would
# otherwise fail out of sight and leave launch_passive waiting for good.
_PROBE = (
    "import sys, glfw\n"
    "if not glfw.init(): sys.exit(1)\n"
    "glfw.window_hint(glfw.VISIBLE, glfw.FALSE)\n"
    "w = glfw.create_window(64, 64, 'probe', None, None)\n"
    "sys.exit(0 if w else 2)\n"
)


def check_display() -> None:
    """`RenderError` in one line unless a window can be opened here (a display and GLFW)."""
    if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        raise RenderError(
            "--viewer: no display (DISPLAY and WAYLAND_DISPLAY are unset): run it on a "
            "desktop, over 'ssh -X', or under 'xvfb-run'; or leave out --viewer"
        )
    try:
        p = subprocess.run(
            [sys.executable, "-c", _PROBE], capture_output=True, text=True, timeout=PROBE_TIMEOUT
        )
    except (OSError, subprocess.TimeoutExpired) as exc:
        raise RenderError(f"--viewer: the display did not answer ({exc})") from None
    if p.returncode != 0:
        why = (p.stderr.strip().splitlines() or [f"exit {p.returncode}"])[-1]
        raise RenderError(f"--viewer: cannot open a window on the display ({why})")


def _speed(speed: Any, field: str) -> float:
    real = isinstance(speed, numbers.Real) and not isinstance(speed, (bool, np.bool_))
    if not real or not math.isfinite(float(speed)) or not 0 < float(speed) <= MAX_SPEED:
        raise ConfigError(field, speed, f"a playback speed in (0, {MAX_SPEED:g}]")
    return float(speed)


class LiveViewer(Observer):
    """A `mjnmpc.sim.loop.Observer` that shows the run in MuJoCo's passive viewer.

    Args:
        speed: Playback speed (1 = real time, 2 = twice as fast) (0, `MAX_SPEED`].
        check: Check for a display now (`check_display`), before the run starts.
        field: The argument named in an error (``--viewer-speed`` from the command line).
    """

    def __init__(
        self, speed: float = 1.0, *, check: bool = True, field: str = "viewer_speed"
    ) -> None:
        self.speed = _speed(speed, field)
        if check:
            check_display()
        self.handle: Any = None
        self._thread: threading.Thread | None = None
        self._wall0 = 0.0
        self._next = 0.0  # [s] the sim time of the next frame

    def start(self, plant: Plant, scenario: Scenario) -> None:
        """Open the window on a copy of the plant's scene at its initial state."""
        with tempfile.TemporaryDirectory() as tmp:  # every obstacle, as the replay's model
            path = os.path.join(tmp, "plant.mjb")
            with open(path, "wb") as fh:
                fh.write(plant.to_mjb())
            self.model = mujoco.MjModel.from_binary_path(path)
        self.data = mujoco.MjData(self.model)
        self._obstacles = [
            (int(self.model.body_mocapid[b]), ob)
            for i, ob in enumerate(scenario.obstacles)
            if (b := mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, f"obstacle_{i}")) >= 0
        ]
        self._show(plant.data.qpos, 0.0)
        from mujoco import viewer  # after mjnmpc._mujoco's guard

        before = set(threading.enumerate())
        self.handle = viewer.launch_passive(
            self.model, self.data, show_left_ui=False, show_right_ui=False
        )
        started = [t for t in threading.enumerate() if t not in before]
        self._thread = started[0] if started else None
        self._wall0 = time.perf_counter()
        self._next = 0.0

    def _show(self, q: np.ndarray, t: float) -> None:
        self.data.qpos[:] = q
        self.data.time = t
        for mocap, ob in self._obstacles:
            self.data.mocap_pos[mocap] = ob.centre_at(t)
        mujoco.mj_forward(self.model, self.data)

    def sample(self, k: int, hold: Mapping[str, np.ndarray]) -> None:
        """Show the hold's states at real time times `speed` (late frames are skipped)."""
        if self.handle is None or not self.handle.is_running():
            return
        ts, qs = hold["t"], hold["q"]
        step = self.speed / FPS  # [s] of sim time between frames
        for i in np.flatnonzero(ts >= self._next):
            t = float(ts[i])
            if t < self._next:
                continue
            wait = self._wall0 + t / self.speed - time.perf_counter()
            if wait < -1.0 / FPS and i + 1 < len(ts):
                continue  # behind: skip to a later state
            if wait > 0:
                time.sleep(wait)
            with self.handle.lock():
                self._show(qs[i], t)
            self.handle.sync()
            self._next = t + step
            if not self.handle.is_running():
                return

    def stop(self, status: str) -> None:
        """Close the window and wait for its thread (MuJoCo's viewer crashes at exit if its
        render thread is still running)."""
        if self.handle is not None:
            self.handle.close()
            self.handle = None
        if self._thread is not None:
            self._thread.join(timeout=10.0)
            self._thread = None
