"""The control layer: the controller interface (`Controller`, `Task`), the NMPC problem of
Eqs. (8)-(14) (`mjnmpc.control.config`, `mjnmpc.control.problem`), its solver backends, the
obstacle slots, the controllers (`mjnmpc.control.controllers`) and the one plug-in registry
(`mjnmpc.control.registry`). Knows the model and the robot, never the scenario."""

from __future__ import annotations

from typing import TYPE_CHECKING

from mjnmpc._lazy import lazy_exports

_NAMES = {
    "Controller": "mjnmpc.control.base",
    "Task": "mjnmpc.control.base",
    "NmpcConfig": "mjnmpc.control.config",
    "NmpcController": "mjnmpc.control.controllers.nmpc",
    "NmpcProblem": "mjnmpc.control.solver",
    "NmpcSolution": "mjnmpc.control.solver",
    "FuzzyNmpcController": "mjnmpc.control.controllers.fuzzy_nmpc",
    "PredictiveFuzzyNmpcController": "mjnmpc.control.controllers.predictive_fuzzy",
    "controller_class": "mjnmpc.control.registry",
    "make_controller": "mjnmpc.control.registry",
}
__all__ = [
    "Controller",
    "FuzzyNmpcController",
    "NmpcConfig",
    "NmpcController",
    "NmpcProblem",
    "NmpcSolution",
    "PredictiveFuzzyNmpcController",
    "Task",
    "controller_class",
    "make_controller",
]
__getattr__, __dir__ = lazy_exports(__name__, _NAMES)

if TYPE_CHECKING:
    from mjnmpc.control.base import Controller, Task
    from mjnmpc.control.config import NmpcConfig
    from mjnmpc.control.controllers.fuzzy_nmpc import FuzzyNmpcController
    from mjnmpc.control.controllers.nmpc import NmpcController
    from mjnmpc.control.controllers.predictive_fuzzy import PredictiveFuzzyNmpcController
    from mjnmpc.control.registry import controller_class, make_controller
    from mjnmpc.control.solver import NmpcProblem, NmpcSolution
