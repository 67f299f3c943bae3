"""Ctrl-C (SIGINT) and SIGTERM, handled without raising at random points.

A Python signal handler that raises can do so anywhere: inside CasADi's SWIG wrapper (which
swallows the exception, so the signal is lost), inside ``import mujoco`` (which turns it into
``ImportError: initialization failed``), inside an ``except Exception`` of a plug-in. So the
handler here only notes the signal; the code acts on it at safe points (`check`), and the
first signal is acted on once while later ones are only noted (a second Ctrl-C cannot break the
writing of what the first one kept).

Two modes:

* deferred (`deferred`, and the command line from its first line): a signal is noted and
  raised as `Interrupted` at the next `check`; or at once while the main thread waits for a
  child process (a compiler), where raising is safe (`subprocess` kills the child).
* immediate (the default outside `deferred`, once `install` has run): the first signal raises
  `Interrupted` where it lands, as Python's own Ctrl-C does, for code without safe points.

Signals are handled in the main thread only; elsewhere `deferred` does nothing and `check`
still sees a signal the main thread's handler noted.
"""

from __future__ import annotations

import os
import signal
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from types import FrameType
from typing import Any

__all__ = ["Interrupted", "check", "deferred", "immediate", "install", "pending"]

SIGNALS = (signal.SIGINT, signal.SIGTERM)
_WAITING = ("subprocess", "selectors")  # modules whose frames wait for a child process


class Interrupted(KeyboardInterrupt):
    """Ctrl-C or SIGTERM, raised at a safe point. A `KeyboardInterrupt` (not an `Exception`):
    ``except Exception`` in a plug-in or a library does not swallow it, and code that handles
    Ctrl-C handles SIGTERM alike.

    Attributes:
        signum: The signal's number.
    """

    def __init__(self, signum: int) -> None:
        super().__init__(signum)
        self.signum = signum

    def __str__(self) -> str:
        return signal.Signals(self.signum).name


class _State:
    def __init__(self) -> None:
        self.previous: dict[int, Any] | None = None  # the handlers ours replaced
        self.deferred = False
        self.signum: int | None = None  # the first signal, until acted on
        self.acted = False  # the first signal was raised: later ones are only noted

    def clear(self) -> None:
        self.signum, self.acted = None, False


_state = _State()


def _main_thread() -> bool:
    import threading  # here: the command line installs the handlers before anything else

    return threading.current_thread() is threading.main_thread()


def _waiting(frame: FrameType | None) -> bool:
    name = frame.f_globals.get("__name__", "") if frame is not None else ""
    return name in _WAITING


def _handler(signum: int, frame: FrameType | None) -> None:
    """Note the signal; raise only where that is safe (see the module's notes)."""
    if _state.acted:
        return
    if _state.signum is None:
        _state.signum = signum
    if not _state.deferred or _waiting(frame):
        _state.acted = True
        raise Interrupted(signum)


def install(deferred: bool = True) -> Callable[..., None]:
    """Handle SIGINT and SIGTERM here from now on (the command line calls it first thing).

    Args:
        deferred: Start in the deferred mode (see the module's notes).

    Returns:
        A function that puts the previous handlers back (or ``final`` instead, if given) and
        forgets any noted signal; a no-op if the handlers were already installed (the
        outermost caller restores them) or this is not the main thread.
    """
    if _state.previous is not None:
        return _keep
    previous: dict[int, Any] = {}
    for sig in SIGNALS:
        try:
            previous[sig] = signal.signal(sig, _handler)
        except (ValueError, OSError):  # not the main thread, or an embedding that owns them
            break
    if len(previous) < len(SIGNALS):
        for number, old in previous.items():
            signal.signal(number, old)
        return _keep
    _state.clear()
    _state.deferred = deferred
    _state.previous = previous

    def restore(final: Any = None) -> None:
        for sig, old in previous.items():
            signal.signal(sig, old if final is None else final)
        _state.previous = None
        _state.clear()
        _state.deferred = False

    return restore


def _keep(final: Any = None) -> None:
    """What `install` returns when it installed nothing."""


def pending() -> int | None:
    """The signal noted and not yet acted on, or None."""
    return None if _state.acted else _state.signum


def check() -> None:
    """A safe point: raise `Interrupted` if a signal was noted and not yet acted on."""
    if _state.signum is not None and not _state.acted:
        _state.acted = True
        raise Interrupted(_state.signum)


def immediate() -> None:
    """Leave the deferred mode for good (a command without safe points): a signal already
    noted is raised now, the next one where it lands."""
    _state.deferred = False
    check()


@contextmanager
def deferred() -> Iterator[None]:
    """Signals are noted, not raised, inside the block: the code calls `check` at its safe
    points. Installs the handlers for the block if they are not (a program using the API) and
    then, on leaving, delivers a signal that no `check` acted on to the handlers it had; inside
    the command line's immediate mode the same signal is raised on leaving."""
    if not _main_thread():
        yield
        return
    own = _state.previous is None
    restore = install(deferred=True) if own else None
    outer = _state.deferred
    _state.deferred = True
    try:
        yield
    finally:
        _state.deferred = outer
        if restore is not None:
            left = pending()
            restore()
            if left is not None:
                os.kill(os.getpid(), left)  # now, to the caller's own handler
        elif not outer:
            check()
