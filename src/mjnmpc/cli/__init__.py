"""The ``mjnmpc`` command line (`mjnmpc.cli.app`); the simulation commands in
`mjnmpc.cli.commands`. Every user error exits 2 with one line on stderr, no traceback."""

from __future__ import annotations

from mjnmpc.cli.app import main

__all__ = ["main"]
