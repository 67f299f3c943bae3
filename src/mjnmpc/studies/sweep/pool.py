"""Where a sweep's runs execute: a pool of local processes that die with the sweep, or a
Dask cluster; and the lock that keeps a second sweep out of the same directory."""

from __future__ import annotations

import os
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import IO, Any

from mjnmpc.errors import ConfigError

__all__ = ["SweepLock", "kill_workers", "make_executor", "worker_init"]


def worker_init(parent: int) -> None:
    """A worker dies with the sweep's process: on Linux the kernel kills it (PR_SET_PDEATHSIG)
    when the parent dies, even by SIGKILL; everywhere a watchdog thread exits once the parent
    is gone (the worker is re-parented). Otherwise killed sweeps leave workers, and their
    resource tracker, running for good."""
    import signal

    if sys.platform.startswith("linux"):
        try:
            import ctypes

            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(1, int(signal.SIGKILL), 0, 0, 0)  # PR_SET_PDEATHSIG = 1
        except (OSError, AttributeError):  # pragma: no cover - no libc prctl
            pass
    if os.getppid() != parent:  # the parent died before the death signal was armed
        os._exit(1)

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(1.0)
        os._exit(1)

    threading.Thread(target=watch, daemon=True, name="mjnmpc-parent-watch").start()


def make_executor(workers: int, scheduler: str | None) -> tuple[Any, Callable[[], None]]:
    """A ``concurrent.futures``-style executor and the function that closes it: a client of
    the Dask scheduler at ``scheduler``, else a pool of ``workers`` local processes."""
    if scheduler:
        try:
            from dask.distributed import Client
        except ImportError:
            raise ConfigError(
                "--scheduler",
                scheduler,
                "a Dask scheduler, with dask[distributed] installed (pip install 'mjnmpc[sweep]')",
            ) from None
        try:
            client = Client(scheduler, timeout="10s")
        except Exception as exc:
            raise ConfigError(
                "--scheduler", scheduler, f"a reachable Dask scheduler ({str(exc).splitlines()[0]})"
            ) from None
        return client.get_executor(), client.close
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor

    ex = ProcessPoolExecutor(
        max_workers=workers,
        mp_context=mp.get_context("spawn"),
        initializer=worker_init,
        initargs=(os.getpid(),),
    )
    return ex, lambda: ex.shutdown(wait=True, cancel_futures=True)


def kill_workers(executor: Any) -> None:
    """Stop a local pool's workers now (an interrupted sweep must not wait for their runs)."""
    for proc in list((getattr(executor, "_processes", None) or {}).values()):
        try:
            proc.kill()
        except (OSError, AttributeError):
            pass
    try:
        executor.shutdown(wait=False, cancel_futures=True)
    except Exception:  # pragma: no cover - a broken pool
        pass


class SweepLock:
    """An exclusive lock on ``OUT/.sweep.lock`` (flock: released by the kernel when the process
    dies, so a killed sweep never leaves a stale lock). A second sweep on the same directory
    would do every run twice: it is refused in one line instead."""

    def __init__(self, out: Path) -> None:
        self.path = out / ".sweep.lock"
        self.fh: IO[str] | None = None

    def __enter__(self) -> SweepLock:
        try:
            import fcntl
        except ImportError:  # pragma: no cover - not POSIX: no lock
            return self
        fh = self.fh = open(self.path, "a+")
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            fh.seek(0)
            who = fh.read().strip() or "?"
            fh.close()
            self.fh = None
            raise ConfigError(
                "--out",
                str(self.path.parent),
                f"a directory no other sweep is running in (pid {who} holds {self.path.name})",
            ) from None
        fh.seek(0)
        fh.truncate()
        fh.write(str(os.getpid()))
        fh.flush()
        return self

    def __exit__(self, *exc: object) -> None:
        if self.fh is not None:
            self.fh.close()  # closing the file releases the lock
