"""Simulation commands of the CLI (run, scenarios, ...); filled in as they land."""

from __future__ import annotations


def register(sub) -> None:
    """Add this module's subcommands to the CLI's subparsers."""
