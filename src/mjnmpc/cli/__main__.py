"""``python -m mjnmpc.cli``: the same as the ``mjnmpc`` command."""

from mjnmpc.cli import main

raise SystemExit(main())
