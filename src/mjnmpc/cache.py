"""The compile and fit cache: compiled solvers, sphere covers of shapes (and fitted collision
models), kept by the hash of what they were made from."""

from __future__ import annotations

import os
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

__all__ = ["cache_dir", "cpu_model", "entry_lock"]


def cache_dir() -> Path:
    """Where compiled solvers and sphere covers are kept: ``$MJNMPC_CACHE``, else
    ``$XDG_CACHE_HOME/mjnmpc``, else ``~/.cache/mjnmpc``; if that cannot be written (a read-only
    home on a cluster node), a per-user folder in the system's temp directory."""
    if os.environ.get("MJNMPC_CACHE"):
        path = Path(os.environ["MJNMPC_CACHE"])
    else:
        base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
        path = Path(base) / "mjnmpc"
    try:
        path.mkdir(parents=True, exist_ok=True)
        if os.access(path, os.W_OK):
            return path
    except OSError:
        pass
    fallback = (
        Path(tempfile.gettempdir())
        / f"mjnmpc-cache-{os.getuid() if hasattr(os, 'getuid') else 'user'}"
    )
    fallback.mkdir(parents=True, exist_ok=True)
    return fallback


def cpu_model() -> str:
    """The CPU model (the compiled code is specific to it: -march=native)."""
    import platform

    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith(("model name", "flags")):
                    return line + platform.machine()
    except OSError:
        pass
    return platform.processor() + platform.machine()


@contextmanager
def entry_lock(entry: Path) -> Iterator[None]:
    """An exclusive lock on a cache entry (``<entry>.lock`` beside it): processes that need the
    same entry at once (a sweep's workers, the test suite's) wait for one of them to make it
    instead of each making it. Where file locks are not available it does nothing (entries are
    written atomically, so concurrent makers are only wasteful)."""
    try:
        import fcntl
    except ImportError:  # not POSIX
        yield
        return
    with open(entry.with_suffix(entry.suffix + ".lock"), "a") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)
