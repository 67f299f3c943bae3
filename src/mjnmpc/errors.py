"""Error hierarchy: every error mjnmpc raises on purpose derives from `MjnmpcError`."""

from __future__ import annotations

import reprlib

TYPE_CHECKING = False  # (typing not imported: the command line's start-up)
if TYPE_CHECKING:
    from collections.abc import Iterable
    from typing import Any

# A value quoted in an error line: long lists and strings are elided (a 10 000-point path would
# otherwise fill the terminal) and numpy arrays are shown as lists, on one line.
_REPR = reprlib.Repr()
_REPR.maxlist = _REPR.maxtuple = _REPR.maxdict = 8
_REPR.maxstring = _REPR.maxother = 160
_REPR.maxlevel = 4


def one_line(value: object) -> str:
    """``repr(value)`` on one line: numpy arrays as lists, long containers elided, every run of
    whitespace (a newline in a string's repr is already escaped) collapsed to one space."""
    tolist = getattr(value, "tolist", None)
    if callable(tolist) and type(value).__module__ == "numpy":
        value = tolist()
    return " ".join(_REPR.repr(value).split())


class MjnmpcError(Exception):
    """Base class of all mjnmpc errors."""


class ConfigError(MjnmpcError, ValueError):
    """A user-supplied value (parameter, scenario field, CLI option) is invalid.

    The message names the field, the bad value and what is allowed, on one line.
    """

    def __init__(self, field: str, value: object, allowed: str) -> None:
        self.field = field
        self.value = value
        self.allowed = allowed
        super().__init__(
            f"{field}: got {one_line(value)}; expected {' '.join(str(allowed).split())}"
        )


class UnknownKeyError(ConfigError):
    """A key that the schema does not know (a typo): the spec of a sweep, not one of its draws,
    is wrong when a sweep's override meets it (`mjnmpc.studies.sweep` checks for it up front)."""


class OutputError(ConfigError):
    """An output location that cannot take the run's files: not a directory, read-only, full.
    The message says which files, if any, were written completely and kept."""


class SolverError(MjnmpcError, RuntimeError):
    """An optimisation problem could not be built or solved."""


class RenderError(MjnmpcError, RuntimeError):
    """Offscreen rendering is unavailable or failed."""


class RunInterrupted(MjnmpcError):
    """Ctrl-C or SIGTERM before a run's first sample was complete (during start-up, a cold
    compile): there is no log to keep, and nothing is written."""


class ControllerError(MjnmpcError, RuntimeError):
    """A controller broke the interface in a way a run cannot go on from: ``reset()`` raised,
    or ``compute()`` raised `SystemExit` (or another exception that is not an `Exception`).
    The message says what, in one line. ``compute()`` raising an `Exception`, or a bad report
    (``last_info``), is contained instead: the sample counts as a failed solve.

    Attributes:
        result: The run up to the error (`mjnmpc.sim.loop.RunResult`, its ``status``
            ``failed``), or None when it stopped before the first sample.
        run: The same as a `mjnmpc.api.Run` when `mjnmpc.api.run` raised it (else None).
    """

    def __init__(self, message: str, result: Any = None) -> None:
        super().__init__(" ".join(str(message).split()))
        self.result = result
        self.run: Any = None


class CompileNotice(UserWarning):
    """A one-line notice that a slow step is starting (a cold compile of the solver): the CLI
    shows every warning of this category at once, on one line, before the work goes quiet."""


def first_line(exc: BaseException) -> str:
    """The first line of an exception's text (MuJoCo's and CasADi's errors span several)."""
    text = str(exc).strip()
    return text.splitlines()[0] if text else type(exc).__name__


def unknown_key(field: str, key: str, valid: Iterable[str]) -> ConfigError:
    """A ConfigError for an unknown key that suggests the nearest valid one."""
    import difflib  # here: the command line imports this module before handling signals

    valid = sorted(valid)
    close = difflib.get_close_matches(key, valid, n=1)
    hint = f"; did you mean {close[0]!r}?" if close else ""
    return UnknownKeyError(field, key, f"one of {valid}{hint}")
