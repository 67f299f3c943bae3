"""Reading and writing the project's MP4s with mediapy, through the ffmpeg bundled with
imageio-ffmpeg (no system ffmpeg needed).

mediapy (1.2.7, its latest release) passes ``-vsync`` to ffmpeg when it reads a video; ffmpeg
9 (what imageio-ffmpeg bundles) removed that option in favour of ``-fps_mode`` (ffmpeg 5.1 and
later), so ``mediapy.read_video`` fails with "Unable to parse video header". `configure_mediapy`
points mediapy at a small shell wrapper of the bundled ffmpeg that spells ``-vsync V`` as
``-fps_mode V`` (0, 1, 2, -1 as passthrough, cfr, vfr, auto) and passes every other argument
through; after it, ``mediapy.read_video`` and ``mediapy.show_video`` work on the project's
videos (and any other). `read_video` does both in one call.
"""

from __future__ import annotations

import functools
import hashlib
import os
import shlex
import subprocess
from pathlib import Path
from typing import Any

__all__ = ["configure_mediapy", "ffmpeg_path", "read_video"]

_WRAPPER = """#!/bin/sh
# mediapy passes -vsync, which ffmpeg 9 removed: spelled -fps_mode here (ffmpeg >= 5.1)
v=
for a; do
  shift
  if [ -n "$v" ]; then
    case "$a" in 0) a=passthrough;; 1) a=cfr;; 2) a=vfr;; -1) a=auto;; esac
    v=
  elif [ "$a" = "-vsync" ]; then
    a=-fps_mode
    v=1
  fi
  set -- "$@" "$a"
done
exec {ffmpeg} "$@"
"""


@functools.lru_cache(maxsize=1)
def ffmpeg_path() -> str:
    """The ffmpeg program mediapy is pointed at: a wrapper of imageio-ffmpeg's binary, written
    once into the cache folder (`mjnmpc.cache.cache_dir`) and checked to run; the binary itself
    on Windows or where the wrapper cannot run."""
    import imageio_ffmpeg

    real = imageio_ffmpeg.get_ffmpeg_exe()
    if os.name == "nt":  # no POSIX shell: mediapy reads videos there only with ffmpeg < 9
        return real
    import tempfile

    from mjnmpc.cache import cache_dir

    text = _WRAPPER.replace("{ffmpeg}", shlex.quote(real))
    key = hashlib.sha256(text.encode()).hexdigest()[:12]
    path = cache_dir() / "ffmpeg" / f"ffmpeg-{key}"
    if not (path.is_file() and os.access(path, os.X_OK)):
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=".ffmpeg.")
        try:  # written whole, then renamed: a concurrent reader never sees half a script
            with os.fdopen(fd, "w") as fh:
                fh.write(text)
            os.chmod(tmp, 0o755)
            os.replace(tmp, path)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise
    try:  # a cache on a noexec mount: the binary itself (mediapy writes, cannot read)
        ok = subprocess.run([str(path), "-version"], capture_output=True, timeout=60).returncode
    except (OSError, subprocess.TimeoutExpired):
        ok = 1
    return str(path) if ok == 0 else real


def configure_mediapy() -> str:
    """Point mediapy at `ffmpeg_path` (``mediapy.set_ffmpeg``), so that ``mediapy.read_video``,
    ``write_video`` and ``show_video`` work without a system ffmpeg; returns that path."""
    import mediapy

    path = ffmpeg_path()
    mediapy.set_ffmpeg(path)
    return path


def read_video(path: str | Path, **kwargs: Any) -> Any:
    """The frames of a video, ``(frames, height, width, 3)`` uint8 with ``.metadata`` (fps, frame
    count): ``mediapy.read_video`` after `configure_mediapy`."""
    import mediapy

    configure_mediapy()
    return mediapy.read_video(path, **kwargs)
