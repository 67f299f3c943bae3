"""What the commands show while they work (progress lines) and the options they share."""

from __future__ import annotations

import argparse
from collections.abc import Callable
from typing import TextIO

__all__ = ["PROGRESS_STEP", "frames_progress", "sim_progress", "video_options"]

PROGRESS_STEP = 10  # [%] off a terminal (a log file, a pipe, CI): one line per this much


def _is_tty(stream: TextIO) -> bool:
    return bool(getattr(stream, "isatty", lambda: False)())


def sim_progress(stream: TextIO, prefix: str = "") -> Callable[[float, float], None]:
    """``simulate``'s progress callback ``(t, duration)``: on a terminal one line rewritten in
    place; elsewhere a line every PROGRESS_STEP %, ``simulating 12.0 / 56.0 s (21 %)``."""
    last = {"pct": -1, "step": 0}
    tty = _is_tty(stream)

    def show(t: float, duration: float) -> None:
        # rounded first: the plant's clock sums its timesteps (3.0 s reads 2.9999999)
        pct = min(100, int(round(100 * t / duration, 3))) if duration > 0 else 100
        if tty:
            if pct != last["pct"]:
                stream.write(f"\r  {prefix}simulating {t:6.1f} / {duration:.1f} s  [{pct:3d} %]")
                stream.flush()
        elif pct // PROGRESS_STEP > last["step"]:
            last["step"] = pct // PROGRESS_STEP
            stream.write(f"  {prefix}simulating {t:.1f} / {duration:.1f} s ({pct} %)\n")
            stream.flush()
        last["pct"] = pct

    return show


def frames_progress(stream: TextIO, prefix: str = "") -> Callable[[int, int], None]:
    """``render_log``'s progress callback ``(i, n)``: on a terminal one line rewritten every 30
    frames; elsewhere a line every PROGRESS_STEP %, ``rendering frame 168 / 840 (20 %)``."""
    last = {"step": 0}
    tty = _is_tty(stream)

    def show(i: int, n: int) -> None:
        if tty:
            if i % 30 == 0 or i == n:
                stream.write(f"\r  {prefix}rendering frame {i} / {n}" + ("\n" if i == n else ""))
                stream.flush()
            return
        pct = int(100 * i / n) if n else 100
        if pct // PROGRESS_STEP > last["step"]:
            last["step"] = pct // PROGRESS_STEP
            stream.write(f"  {prefix}rendering frame {i} / {n} ({pct} %)\n")
            stream.flush()

    return show


def video_options(p: argparse.ArgumentParser) -> None:
    """The video options of ``run`` and ``render``."""
    p.add_argument(
        "--speed", type=float, default=1.0, help="video playback speed (default 1 = real time)"
    )
    p.add_argument("--width", type=int, default=640, help="frame width [px] (default 640)")
    p.add_argument("--height", type=int, default=480, help="frame height [px] (default 480)")
    p.add_argument("--fps", type=int, default=30, help="frames per second (default 30)")
    p.add_argument(
        "--camera",
        metavar="NAME|AZ,EL,DIST[,X,Y,Z]",
        help="a named camera of the scene, or a free camera: azimuth, elevation [deg], "
        "distance [m] and optionally the point looked at [m] (default: the path's "
        "centre); default the scene's 'workspace' camera",
    )
