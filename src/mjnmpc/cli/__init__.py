"""The ``mjnmpc`` command line (`mjnmpc.cli.app`); ``run`` in `mjnmpc.cli.run`, the other
simulation commands in `mjnmpc.cli.commands`. Every user error exits 2 with one line on stderr,
no traceback."""

from __future__ import annotations

__all__ = ["main"]


def main(argv: list[str] | None = None) -> int:
    """The ``mjnmpc`` command (`mjnmpc.cli.app.main`): ``argv`` without the program's name
    (default ``sys.argv[1:]``); returns the exit code.

    Ctrl-C and SIGTERM are handled before the command line's modules are imported, so a signal
    in the first moments after launch is acted on like any other (one line, exit 130).
    """
    import signal

    import mjnmpc.signals as signals  # (from mjnmpc import ... would try the lazy names first)

    restore = signals.install()
    try:
        from mjnmpc.cli.app import main as app_main

        return app_main(argv)  # ours are in place: its own install() is a no-op
    finally:
        restore(None if argv is not None else signal.SIG_IGN)
