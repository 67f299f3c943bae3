"""The controllers: fixed-weight NMPC (Section IV), the paper's fuzzy NMPC (Section V) and the
predictive fuzzy tuner."""

from __future__ import annotations

from typing import TYPE_CHECKING

from mjnmpc._lazy import lazy_exports

_NAMES = {
    "NmpcController": "mjnmpc.control.controllers.nmpc",
    "FuzzyNmpcController": "mjnmpc.control.controllers.fuzzy_nmpc",
    "PredictiveFuzzyNmpcController": "mjnmpc.control.controllers.predictive_fuzzy",
    "predictive_fuzzy_system": "mjnmpc.control.controllers.predictive_fuzzy",
    "TUNER_DEFAULTS": "mjnmpc.control.controllers.predictive_fuzzy",
}
__all__ = [
    "FuzzyNmpcController",
    "NmpcController",
    "PredictiveFuzzyNmpcController",
    "TUNER_DEFAULTS",
    "predictive_fuzzy_system",
]
__getattr__, __dir__ = lazy_exports(__name__, _NAMES)

if TYPE_CHECKING:
    from mjnmpc.control.controllers.fuzzy_nmpc import FuzzyNmpcController
    from mjnmpc.control.controllers.nmpc import NmpcController
    from mjnmpc.control.controllers.predictive_fuzzy import (
        TUNER_DEFAULTS,
        PredictiveFuzzyNmpcController,
        predictive_fuzzy_system,
    )
