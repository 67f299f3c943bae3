"""``--set section.key=value`` overrides of a scenario dictionary (values in TOML syntax)."""

from __future__ import annotations

import sys

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

from mjnmpc.errors import ConfigError
from mjnmpc.fields import thaw

__all__ = ["apply_overrides"]


def _parse_value(text: str):
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text  # a bare word is a string


def apply_overrides(data: dict, overrides: list[str]) -> dict:
    """Apply ``section.key=value`` overrides (value in TOML syntax) to a copy of ``data`` (a
    plain, mutable one: a scenario's frozen ``raw`` too)."""
    data = thaw(data)
    for item in overrides:
        if "=" not in item:
            raise ConfigError("--set", item, "section.key=value")
        key, text = item.split("=", 1)
        parts = [p for p in key.strip().split(".") if p]
        if not parts:
            raise ConfigError("--set", item, "section.key=value")
        node = data
        for depth, p in enumerate(parts):
            last = depth == len(parts) - 1
            if isinstance(node, list):  # an array: the part is an index into it
                where = ".".join(parts[:depth]) or "the scenario"
                if not (p.isascii() and p.isdigit()) or int(p) >= len(node):
                    allowed = (
                        f"an index in [0, {len(node) - 1}] of {where}"
                        if node
                        else f"no index: {where} is an empty array (set the whole array)"
                    )
                    raise ConfigError("--set", item, allowed)
                if last:
                    node[int(p)] = _parse_value(text.strip())
                else:
                    node = node[int(p)]
                continue
            if not isinstance(node, dict):
                raise ConfigError(
                    "--set", item, f"a key below a table ({'.'.join(parts[:depth])} is a value)"
                )
            if last:
                node[p] = _parse_value(text.strip())
            else:
                node = node.setdefault(p, {})
    return data
