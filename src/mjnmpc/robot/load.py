"""Reading an arm file: MJCF or URDF (`mjnmpc.robot.urdf`), checked before MuJoCo sees it and
compiled without MuJoCo writing to the terminal.

- A file that cannot be read is said to be unreadable (MuJoCo's own message is "ParseXML: empty
  file").
- NaN or infinity in any number of the file (or a file it includes) is refused in one line naming
  the element and the attribute: MuJoCo accepts ``mass="nan"`` and prints warnings later.
- MuJoCo's ``WARNING:`` lines (printed by its default handler while it parses, compiles or steps)
  are captured (`quiet_mujoco`): a compile that fails is one `ConfigError` line, one that succeeds
  says nothing.
"""

from __future__ import annotations

import contextlib
import math
import os
import xml.etree.ElementTree as ET
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from mjnmpc.errors import ConfigError, first_line

__all__ = ["quiet_mujoco", "check_finite_numbers", "parse_arm_file", "compile_quietly"]

# attributes that hold names, files or words, never numbers
_WORDS = {
    "name",
    "class",
    "childclass",
    "file",
    "mesh",
    "material",
    "texture",
    "hfield",
    "joint",
    "joint1",
    "joint2",
    "body",
    "body1",
    "body2",
    "site",
    "site1",
    "site2",
    "geom",
    "geom1",
    "geom2",
    "tendon",
    "tendon1",
    "tendon2",
    "target",
    "objname",
    "refname",
    "objtype",
    "reftype",
    "actuator",
    "type",
    "model",
    "link",
    "parent",
    "child",
    "filename",
    "meshdir",
    "texturedir",
    "assetdir",
    "plugin",
    "instance",
    "prefix",
    "slidersite",
    "cranksite",
    "refsite",
    "key",
}


@contextlib.contextmanager
def quiet_mujoco() -> Iterator[list[str]]:
    """Inside, MuJoCo's warnings are collected in the yielded list instead of printed."""
    from mjnmpc._mujoco import mujoco

    caught: list[str] = []
    previous = mujoco.get_mju_user_warning()
    mujoco.set_mju_user_warning(lambda text: caught.append(str(text).strip()))
    try:
        yield caught
    finally:
        mujoco.set_mju_user_warning(previous)


def _bad_number(value: str) -> bool:
    for token in value.replace(",", " ").split():
        try:
            x = float(token)
        except ValueError:
            continue
        if not math.isfinite(x):
            return True
    return False


def check_finite_numbers(
    path: Path, field: str = "robot.mjcf", _seen: set[Path] | None = None
) -> None:
    """Refuse NaN or infinity in any attribute of an MJCF or URDF file and the files it
    includes, in one line naming the element and the attribute (`ConfigError`)."""
    seen = set() if _seen is None else _seen
    if path.resolve() in seen:
        return
    seen.add(path.resolve())
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as exc:
        raise ConfigError(field, str(path), f"an MJCF or URDF file that compiles ({exc})") from None
    except OSError as exc:
        raise ConfigError(field, str(path), f"a readable file ({exc.strerror})") from None
    for el in root.iter():
        for attr, value in el.attrib.items():
            if attr not in _WORDS and _bad_number(value):
                name = el.attrib.get("name")
                where = f"<{el.tag} name={name!r}>" if name else f"<{el.tag}>"
                raise ConfigError(f"{field}: {where} {attr}", value, "finite numbers")
        if el.tag == "include" and "file" in el.attrib:
            inc = Path(el.attrib["file"])
            if not inc.is_absolute():
                inc = path.parent / inc
            if inc.is_file():
                check_finite_numbers(inc, field, seen)


def _check_readable(path: Path, field: str) -> None:
    if not path.is_file():
        raise ConfigError(field, str(path), "an existing MJCF or URDF file")
    if not os.access(path, os.R_OK):
        raise ConfigError(field, str(path), "a readable file (permission denied: it is unreadable)")
    try:
        with open(path, "rb") as fh:
            empty = not fh.read(1)
    except OSError as exc:
        raise ConfigError(field, str(path), f"a readable file ({exc.strerror})") from None
    if empty:
        raise ConfigError(field, str(path), "an MJCF or URDF file (this one is empty)")


def parse_arm_file(path: Path, field: str = "robot.mjcf") -> Any:
    """The file parsed into a `mujoco.MjSpec` (a URDF made compilable, `mjnmpc.robot.urdf`),
    after the checks of this module; `ConfigError` (one line) otherwise."""
    from mjnmpc._mujoco import mujoco
    from mjnmpc.robot.urdf import is_urdf, urdf_spec

    _check_readable(path, field)
    check_finite_numbers(path, field)
    with quiet_mujoco():
        try:
            if is_urdf(path):
                return urdf_spec(path, field)
            return mujoco.MjSpec.from_file(str(path))
        except ConfigError:
            raise
        except Exception as exc:  # MuJoCo raises ValueError with a multi-line message
            raise ConfigError(
                field, str(path), f"an MJCF or URDF file that compiles ({first_line(exc)})"
            ) from None


def compile_quietly(spec: Any, field: str, label: str) -> Any:
    """``spec.compile()``, MuJoCo's warnings captured, an error as one `ConfigError` line."""
    with quiet_mujoco():
        try:
            return spec.compile()
        except Exception as exc:
            raise ConfigError(field, label, f"an MJCF that compiles ({first_line(exc)})") from None
