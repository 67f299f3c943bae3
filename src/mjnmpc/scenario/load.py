"""Scenario files: the bundled ones, reading a TOML file, and `load_scenario` (read, override,
parse)."""

from __future__ import annotations

import difflib
import sys
from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

from mjnmpc.errors import ConfigError
from mjnmpc.scenario.overrides import apply_overrides

if TYPE_CHECKING:  # parsing loads the schema and the robot: only when a scenario is parsed
    from mjnmpc.scenario.model import Scenario

__all__ = [
    "MAX_FILE_BYTES",
    "bundled_scenarios",
    "describe_scenarios",
    "read_scenario_file",
    "load_scenario",
]


MAX_FILE_BYTES = 16 << 20  # [bytes] a scenario file: 10 000 waypoints take ~0.5 MB; a larger
#                            file is no scenario, and would be parsed whole into memory


def bundled_scenarios() -> dict[str, Path]:
    """Names and paths of the scenarios shipped with the package."""
    root = resources.files("mjnmpc.scenario") / "bundled"
    return {Path(str(p)).stem: Path(str(p)) for p in root.iterdir() if str(p).endswith(".toml")}


def read_scenario_file(source: str | Path) -> tuple[dict, Path]:
    """The dictionary of a scenario file (a bundled name or a path) and its path; `ConfigError`
    (one line) when it is missing, too large, unreadable or not TOML."""
    bundled = bundled_scenarios()
    if isinstance(source, str) and source in bundled:
        path = bundled[source]
    else:
        path = Path(source)
        if not path.is_file():
            close = difflib.get_close_matches(str(source), sorted(bundled), n=1)
            hint = f"; did you mean {close[0]!r}?" if close else ""
            raise ConfigError(
                "scenario",
                str(source),
                f"a bundled name ({', '.join(sorted(bundled))}) or an existing .toml file{hint}",
            )
    try:
        if path.stat().st_size > MAX_FILE_BYTES:
            raise ConfigError(
                "scenario", str(path), f"a TOML file of at most {MAX_FILE_BYTES >> 20} MB"
            )
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError("scenario", str(path), f"a readable UTF-8 TOML file ({exc})") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError("scenario", str(path), f"valid TOML ({exc})") from None
    return data, path


def load_scenario(source: str | Path, overrides: list[str] | None = None) -> Scenario:
    """Read, override and validate a scenario (a bundled name or a path). Mesh paths are
    relative to the scenario file's folder."""
    from mjnmpc.scenario.parse import parse_scenario

    data, path = read_scenario_file(source)
    if overrides:
        data = apply_overrides(data, overrides)
    return parse_scenario(data, default_name=path.stem, base_dir=path.parent)


def describe_scenarios() -> dict[str, str]:
    """The bundled scenarios' names and descriptions, read from the files without validating
    them (``mjnmpc scenarios``): a file that does not read gives its one-line reason instead."""
    out = {}
    for name, path in sorted(bundled_scenarios().items()):
        try:
            data, _ = read_scenario_file(path)
            text = data.get("description", "")
        except ConfigError as exc:
            text = f"({exc})"
        out[name] = " ".join(str(text).split())
    return out
