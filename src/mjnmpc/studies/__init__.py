"""Studies over many runs: sweeps (`mjnmpc.studies.sweep`: spec, run, summary), the benchmark
(`mjnmpc.studies.bench`) and the cross-validation report (`mjnmpc.studies.validate`)."""

from __future__ import annotations

from typing import TYPE_CHECKING

from mjnmpc._lazy import lazy_exports

_NAMES = {
    "SweepFile": "mjnmpc.studies.sweep.spec",
    "SweepSpec": "mjnmpc.studies.sweep.spec",
    "load_sweep": "mjnmpc.studies.sweep.spec",
    "expand": "mjnmpc.studies.sweep.spec",
    "check_sweep": "mjnmpc.studies.sweep.spec",
    "validate_sweep": "mjnmpc.studies.sweep.spec",
    "sweep_json_schema": "mjnmpc.studies.sweep.spec",
    "run_sweep": "mjnmpc.studies.sweep.run",
    "TIMING_COLUMNS": "mjnmpc.studies.sweep.run",
    "summarize": "mjnmpc.studies.sweep.summary",
    "ValidationRow": "mjnmpc.studies.validate",
    "cross_validate": "mjnmpc.studies.validate",
    "format_report": "mjnmpc.studies.validate",
}
__all__ = [
    "SweepFile",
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
    "sweep_json_schema",
    "validate_sweep",
]
__getattr__, __dir__ = lazy_exports(__name__, _NAMES)

if TYPE_CHECKING:
    from mjnmpc.studies.sweep.run import TIMING_COLUMNS, run_sweep
    from mjnmpc.studies.sweep.spec import (
        SweepFile,
        SweepSpec,
        check_sweep,
        expand,
        load_sweep,
        sweep_json_schema,
        validate_sweep,
    )
    from mjnmpc.studies.sweep.summary import summarize
    from mjnmpc.studies.validate import ValidationRow, cross_validate, format_report
