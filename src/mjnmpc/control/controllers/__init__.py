"""The controllers: fixed-weight NMPC (Section IV), the paper's fuzzy NMPC (Section V) and the
predictive fuzzy tuner."""

from __future__ import annotations

from typing import TYPE_CHECKING

from mjnmpc._lazy import lazy_exports

_NAMES = {
    "NmpcConfig": "mjnmpc.control.controllers.nmpc",
    "NmpcProblem": "mjnmpc.control.controllers.nmpc",
    "NmpcSolution": "mjnmpc.control.controllers.nmpc",
    "NmpcController": "mjnmpc.control.controllers.nmpc",
    "SOLVERS": "mjnmpc.control.controllers.nmpc",
    "eq11_stage": "mjnmpc.control.controllers.nmpc",
    "SlotWarning": "mjnmpc.control.controllers.nmpc",
    "FuzzyNmpcController": "mjnmpc.control.controllers.fuzzy_nmpc",
    "PredictiveFuzzyNmpcController": "mjnmpc.control.controllers.predictive_fuzzy",
    "predictive_fuzzy_system": "mjnmpc.control.controllers.predictive_fuzzy",
    "TUNER_DEFAULTS": "mjnmpc.control.controllers.predictive_fuzzy",
}
__all__ = [
    "FuzzyNmpcController",
    "NmpcConfig",
    "NmpcController",
    "NmpcProblem",
    "NmpcSolution",
    "PredictiveFuzzyNmpcController",
    "SOLVERS",
    "SlotWarning",
    "TUNER_DEFAULTS",
    "eq11_stage",
    "predictive_fuzzy_system",
]
__getattr__, __dir__ = lazy_exports(__name__, _NAMES)

if TYPE_CHECKING:
    from mjnmpc.control.controllers.fuzzy_nmpc import FuzzyNmpcController
    from mjnmpc.control.controllers.nmpc import (
        SOLVERS,
        NmpcConfig,
        NmpcController,
        NmpcProblem,
        NmpcSolution,
        SlotWarning,
        eq11_stage,
    )
    from mjnmpc.control.controllers.predictive_fuzzy import (
        TUNER_DEFAULTS,
        PredictiveFuzzyNmpcController,
        predictive_fuzzy_system,
    )
