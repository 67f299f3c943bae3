"""Studies over many runs: sweeps (`mjnmpc.studies.sweep`), the benchmark
(`mjnmpc.studies.bench`) and the cross-validation report (`mjnmpc.studies.validate`)."""

from __future__ import annotations

from typing import TYPE_CHECKING

from mjnmpc._lazy import lazy_exports

_NAMES = {
    "SweepSpec": "mjnmpc.studies.sweep",
    "load_sweep": "mjnmpc.studies.sweep",
    "expand": "mjnmpc.studies.sweep",
    "check_sweep": "mjnmpc.studies.sweep",
    "run_sweep": "mjnmpc.studies.sweep",
    "summarize": "mjnmpc.studies.sweep",
    "TIMING_COLUMNS": "mjnmpc.studies.sweep",
    "ValidationRow": "mjnmpc.studies.validate",
    "cross_validate": "mjnmpc.studies.validate",
    "format_report": "mjnmpc.studies.validate",
}
__all__ = [
    "SweepSpec",
    "TIMING_COLUMNS",
    "ValidationRow",
    "check_sweep",
    "cross_validate",
    "expand",
    "format_report",
    "load_sweep",
    "run_sweep",
    "summarize",
]
__getattr__, __dir__ = lazy_exports(__name__, _NAMES)

if TYPE_CHECKING:
    from mjnmpc.studies.sweep import (
        TIMING_COLUMNS,
        SweepSpec,
        check_sweep,
        expand,
        load_sweep,
        run_sweep,
        summarize,
    )
    from mjnmpc.studies.validate import ValidationRow, cross_validate, format_report
