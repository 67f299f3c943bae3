"""``python -m mjnmpc.cli``: the same as the ``mjnmpc`` command."""

from mjnmpc.cli.app import main

raise SystemExit(main())
