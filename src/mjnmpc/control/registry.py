"""The one plug-in registry: a controller ``kind`` to its class and an instance of it.

``kind`` is ``fixed``, ``fuzzy``, ``predictive-fuzzy`` (entry points of this package), any other
entry point of the ``mjnmpc.controllers`` group, or ``package.module:Class`` (found on
``sys.path`` or in the working directory)."""

from __future__ import annotations

import math
import numbers
from types import ModuleType
from typing import TYPE_CHECKING, Any

from pydantic import BaseModel

from mjnmpc.errors import ConfigError, MjnmpcError

if TYPE_CHECKING:
    from mjnmpc.control.base import Controller
    from mjnmpc.control.config import NmpcConfig

__all__ = ["check_controller", "controller_class", "controller_options", "make_controller"]


def _import_from_cwd_too(module: str) -> ModuleType:
    """Import ``module``, also from the working directory: the ``mjnmpc`` console script does
    not put it on ``sys.path`` as ``python -m`` does, and a user's controller usually sits there."""
    import os
    import sys
    from importlib import import_module

    cwd = os.getcwd()
    if cwd in sys.path or "" in sys.path:
        return import_module(module)
    sys.path.insert(0, cwd)
    try:
        return import_module(module)
    finally:
        sys.path.remove(cwd)


def make_controller(kind: str, settings: dict, *, config: NmpcConfig | None = None) -> Controller:
    """A controller by kind: ``fixed``, ``fuzzy``, an entry point of ``mjnmpc.controllers``,
    or ``package.module:Class`` (found on ``sys.path`` or in the working directory).
    ``config``: the scenario's `NmpcConfig`, already built, for ``fixed`` and ``fuzzy``."""
    cls: Any
    if kind == "fixed":
        from mjnmpc.control.controllers.nmpc import NmpcController

        cls = NmpcController
    elif kind == "fuzzy":
        from mjnmpc.control.controllers.fuzzy_nmpc import FuzzyNmpcController

        cls = FuzzyNmpcController
    else:  # the scenario parser's own lookup (the same one-line errors)
        cls = controller_class(kind)
    try:
        ctrl = (
            cls(settings, config=config) if kind in ("fixed", "fuzzy") and config else cls(settings)
        )
    except (MjnmpcError, KeyboardInterrupt):
        raise
    except BaseException as exc:  # SystemExit too: a plug-in must not end the process
        raise ConfigError(
            "controller.kind",
            kind,
            f"a class constructible from the settings ({type(exc).__name__}: {exc})",
        ) from None
    return check_controller(ctrl, kind)


def check_controller(ctrl: object, label: str, field: str = "controller.kind") -> Any:
    """``ctrl`` if it has what the loop calls: ``reset()``, ``compute()`` and a ``period`` [s]
    that is a real number > 0 (the loop checks it against the plant's timestep); one
    `ConfigError` naming ``field`` and ``label`` otherwise."""
    for attr in ("reset", "compute"):
        if not callable(getattr(ctrl, attr, None)):
            raise ConfigError(field, label, f"a controller with a {attr}() method")
    period = getattr(ctrl, "period", None)
    real = isinstance(period, numbers.Real) and not isinstance(period, bool)
    if not real or not math.isfinite(float(period)) or not float(period) > 0:  # type: ignore[arg-type]
        raise ConfigError(field, label, "a controller with a finite period > 0 [s]")
    return ctrl


def controller_class(kind: str) -> Any:
    """The class of a plug-in controller ``kind`` (an entry point of ``mjnmpc.controllers`` or
    ``package.module:Class``, also found in the working directory), without building it: the
    lookup `mjnmpc.sim.loop.make_controller` does, done at parse time so that a wrong kind is a
    one-line error before the run starts."""
    from importlib.metadata import entry_points

    if ":" in kind:
        mod, _, name = kind.partition(":")
        try:
            cls = getattr(_import_from_cwd_too(mod), name)
        except (ImportError, AttributeError, ValueError) as exc:
            raise ConfigError(
                "controller.kind", kind, f"an importable module:Class ({exc})"
            ) from None
        except Exception as exc:  # the user's module itself fails to import
            raise ConfigError(
                "controller.kind",
                kind,
                f"a module that imports without error ({type(exc).__name__}: {exc})",
            ) from None
        return cls
    eps = {ep.name: ep for ep in entry_points(group="mjnmpc.controllers")}
    if kind not in eps:
        raise ConfigError(
            "controller.kind", kind, f"one of {sorted(eps)} or 'package.module:Class'"
        )
    return eps[kind].load()


def controller_options(kind: str) -> type[BaseModel] | None:
    """The options model a plug-in controller ``kind`` declares (its class's ``options``, a
    pydantic model: the scenario's ``[controller]`` table is validated by it when parsed), or
    None (the table passes through to the plug-in). Looks the class up (`controller_class`):
    a wrong ``kind`` is a one-line error."""
    options = getattr(controller_class(kind), "options", None)
    if options is None:
        return None
    if not (isinstance(options, type) and issubclass(options, BaseModel)):
        raise ConfigError(
            "controller.kind", kind, "a controller whose 'options' is a pydantic model class"
        )
    return options
