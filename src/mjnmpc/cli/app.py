"""The ``mjnmpc`` command line. Every user error exits 2 with one line on stderr, no traceback.

Exit codes: 0 done; 1 a check found a problem (``validate``, ``ik``, ``models --check``); 2 bad
input (one line); 3 the run failed (the solver failure rate, a MuJoCo warning, a controller
that broke the run: the log so far is written); 130 Ctrl-C or SIGTERM (one line; a run keeps
the log so far, or says that nothing was written).

Signals (`mjnmpc.signals`): handled from the first line of `main`; ``run`` and ``compare``
act on them at safe points (between samples), the other commands where they land.
"""

from __future__ import annotations

import argparse
import json
import sys
import warnings
from pathlib import Path
from typing import NoReturn

from mjnmpc import signals
from mjnmpc.errors import CompileNotice, MjnmpcError, RunInterrupted

__all__ = ["DESCRIPTION", "build_parser", "main"]

DESCRIPTION = (
    "Fuzzy NMPC for path tracking and obstacle avoidance on redundant arms: run the paper's "
    "scenarios or your own in MuJoCo, compare controllers, sweep, plot and render. Every user "
    "error exits 2 with one line on stderr."
)
DEFERRED = ("run", "compare")  # commands with safe points: a signal is acted on between samples


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:  # one line, exit 2 (argparse prints usage too)
        sys.stderr.write(f"mjnmpc: error: {message} (see '{self.prog} --help')\n")
        raise SystemExit(2)


def _cmd_validate(args) -> int:
    from mjnmpc.studies.validate import cross_validate, format_report

    if not 1 <= args.samples <= 100_000:  # each sample is several MuJoCo and CasADi
        # evaluations per row: 100 000 take minutes, 1e9 would never end
        raise _usage("--samples", args.samples, "an integer in [1, 100000]")
    if not 0 <= args.seed < 2**63:  # numpy's generators take seeds >= 0
        raise _usage("--seed", args.seed, "an integer >= 0")
    if args.robot is not None and not args.robot.strip():
        raise _usage("--robot", args.robot, "a bundled robot name or an MJCF file")
    robot = None
    if args.robot:
        from mjnmpc.robot.catalog import robot_named

        robot = robot_named(args.robot, args.site)
        robot = None if robot.arm is not None else robot  # the paper arm: its own report
    rows = cross_validate(samples=args.samples, seed=args.seed, robot=robot)
    ok = all(r.passed for r in rows)
    if args.json:
        print(json.dumps({"passed": ok, "rows": [r.to_dict() for r in rows]}, indent=2))
    else:
        print(format_report(rows))
        print(f"\n{'all rows with a tolerance hold' if ok else 'SOME ROWS FAIL'}")
    return 0 if ok else 1


def _cmd_models(args) -> int:
    from mjnmpc.robot import catalog

    out = Path(args.out)
    if args.check:
        files = catalog.model_files()
        stale = [
            name
            for name, text in files.items()
            if not (out / name).is_file() or (out / name).read_text() != text
        ]
        if stale:
            print(f"out of date in {out}: {', '.join(stale)} (run 'mjnmpc models')")
            return 1
        print(f"{out}/{', '.join(files)} match mjnmpc.robot.params and mjnmpc/robots")
        return 0
    for p in catalog.write_models(out):
        print(f"wrote {p}")
    return 0


def _cmd_schema(args) -> int:
    from mjnmpc.scenario.schema import scenario_json_schema
    from mjnmpc.studies.sweep.spec import sweep_json_schema

    print(json.dumps(sweep_json_schema() if args.sweep else scenario_json_schema(), indent=2))
    return 0


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("mjnmpc")
    except PackageNotFoundError:  # pragma: no cover - a source tree without metadata
        return "unknown"


def _usage(field, value, allowed):
    from mjnmpc.errors import ConfigError

    return ConfigError(field, value, allowed)


def _global_options(parser, top: bool) -> None:
    """``--debug`` and ``--version``, accepted before and after the subcommand (a subcommand's
    parser leaves ``debug`` alone unless given, so ``mjnmpc --debug run X`` keeps it)."""
    parser.add_argument(
        "--debug",
        action="store_true",
        default=False if top else argparse.SUPPRESS,
        help="show tracebacks on errors",
    )
    parser.add_argument(
        "--version",
        action="version",
        version=f"mjnmpc {_version()}",
        help="print the version and exit",
    )


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="mjnmpc", description=DESCRIPTION)
    _global_options(parser, top=True)
    sub = parser.add_subparsers(dest="command", parser_class=_Parser)

    p = sub.add_parser("validate", help="cross-validate the planner's model against MuJoCo")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--samples", type=int, default=100, help="random states per row (default 100)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument(
        "--robot",
        metavar="MJCF",
        help="an MJCF arm (a path or a bundled robot name): "
        "cross-validate its derived twin instead of the paper arm's closed form",
    )
    p.add_argument("--site", default="ee_site", help="the tool site with --robot (default ee_site)")
    p.set_defaults(func=_cmd_validate)

    p = sub.add_parser(
        "models",
        help="write models/: arm4dof.xml and scene.xml from the "
        "parameters, and the bundled robots' MJCF",
    )
    p.add_argument("--out", default="models", help="directory (default: models)")
    p.add_argument("--check", action="store_true", help="only check that the files are current")
    p.set_defaults(func=_cmd_models)

    p = sub.add_parser(
        "schema",
        help="print the JSON Schema of a scenario file (or a sweep "
        "spec): editor completion and checks for TOML files",
    )
    p.add_argument("--sweep", action="store_true", help="the sweep spec's schema instead")
    p.set_defaults(func=_cmd_schema)

    from mjnmpc.cli import commands  # the simulation commands, registered in their own module

    commands.register(sub)
    for p in {id(p): p for p in sub.choices.values()}.values():
        _global_options(p, top=False)
    return parser


def _warning_line(message, category) -> str:
    """A warning as one line (Python's default format takes two)."""
    from mjnmpc.scenario.warnings import ScenarioWarning

    text = " ".join(str(message).split())
    if issubclass(category, CompileNotice):  # a notice, not a warning: why it goes quiet
        return f"mjnmpc: {text}\n"
    what = "" if issubclass(category, ScenarioWarning) else f"{category.__name__}: "
    return f"mjnmpc: warning: {what}{text}\n"


class _HeldWarnings:
    """Warnings are held back until the command starts its work (``args.ready()``), then shown
    as they come: bad input must leave exactly one line, the error, so a warning issued while
    the input was still being checked (a path too fast, then a bad ``--out``) is dropped with
    the error instead of preceding it. A command that succeeds shows what is still held."""

    def __init__(self, stream=None) -> None:
        self.held: list[str] = []
        self.live = False
        self.stream = stream

    def show(self, message, category, filename, lineno, file=None, line=None) -> None:
        text = _warning_line(message, category)
        if self.live or issubclass(category, CompileNotice):  # a notice says why it goes quiet
            stream = file or self.stream or sys.stderr
            stream.write(text)
            stream.flush()
        else:
            self.held.append(text)

    def release(self) -> None:
        self.live = True
        for text in self.held:
            (self.stream or sys.stderr).write(text)
        self.held.clear()


def _command(args: argparse.Namespace) -> int:
    """Run the parsed command with held warnings (`_HeldWarnings`); a signal noted after its
    last safe point still ends it as interrupted (its files are complete)."""
    held = _HeldWarnings()
    args.ready = held.release  # a command calls it once its input is checked
    if args.command not in DEFERRED:
        signals.immediate()  # no safe points: a signal acts where it lands
    with warnings.catch_warnings():
        warnings.showwarning = held.show
        warnings.simplefilter("always", CompileNotice)  # one per compile, not per line
        rc = int(args.func(args) or 0)
        held.release()
    signals.check()
    return rc


def _main(argv: list[str] | None) -> int:
    started, args = False, None
    try:
        args = build_parser().parse_args(argv)
        signals.check()
        if not getattr(args, "command", None):
            build_parser().print_help()
            return 2
        started = True
        return _command(args)
    except RunInterrupted as exc:  # Ctrl-C or SIGTERM before a run's first sample
        sys.stderr.write(f"mjnmpc: {exc}\n")
        return 130
    except MjnmpcError as exc:
        if getattr(args, "debug", False):
            raise
        # one line whatever the message holds (a solver's or MuJoCo's text spans several)
        sys.stderr.write(f"mjnmpc: error: {' '.join(str(exc).split())}\n")
        return 2
    except KeyboardInterrupt:  # `mjnmpc.signals.Interrupted`: Ctrl-C or SIGTERM
        sys.stderr.write(f"mjnmpc: interrupted{'' if started else ': nothing was written'}\n")
        return 130
    except BrokenPipeError:  # the reader of our output left (mjnmpc schema | head)
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0


def main(argv: list[str] | None = None) -> int:
    """The ``mjnmpc`` command: ``argv`` without the program's name (default ``sys.argv[1:]``).

    Ctrl-C and SIGTERM are handled from the first line (`mjnmpc.signals`, deferred): the first
    one ends the command (one line, exit 130, what is complete is kept), later ones are only
    noted, so a second Ctrl-C cannot break the writing of what the first one kept.

    Returns:
        The exit code (see the module's notes).
    """
    import signal

    restore = signals.install()
    try:
        return _main(argv)
    finally:
        # an in-process caller (argv given: a test, a program) gets its handlers back; the
        # command-line process ignores them from here: Python's finalization resets handlers it
        # set, so a late Ctrl-C would kill it by the signal (exit -2, not 130), without a word
        restore(None if argv is not None else signal.SIG_IGN)


if __name__ == "__main__":
    raise SystemExit(main())
