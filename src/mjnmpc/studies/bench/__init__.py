"""``mjnmpc bench``: the solver, the plant and the scene's size, measured side by side."""

from __future__ import annotations

from typing import TYPE_CHECKING

from mjnmpc._lazy import lazy_exports

_NAMES = {
    "run_benchmark": "mjnmpc.studies.bench.suite",
    "format_table": "mjnmpc.studies.bench.table",
    "SECTIONS": "mjnmpc.studies.bench.suite",
    "scale_section": "mjnmpc.studies.bench.scale",
}
__all__ = ["SECTIONS", "format_table", "run_benchmark", "scale_section"]
__getattr__, __dir__ = lazy_exports(__name__, _NAMES)

if TYPE_CHECKING:
    from mjnmpc.studies.bench.scale import scale_section
    from mjnmpc.studies.bench.suite import SECTIONS, run_benchmark
    from mjnmpc.studies.bench.table import format_table
