"""Run logs: writing a run's files (`metrics.json`, `log.npz`, `plant.mjb.gz`) atomically
(`mjnmpc.runlog.write`) and reading them back, checked (`mjnmpc.runlog.read`)."""

from __future__ import annotations

from typing import TYPE_CHECKING

from mjnmpc._lazy import lazy_exports

_NAMES = {
    "write_outputs": "mjnmpc.runlog.write",
    "prepare_out_dir": "mjnmpc.runlog.write",
    "check_writable": "mjnmpc.runlog.write",
    "estimate_log_bytes": "mjnmpc.runlog.write",
    "remove_stale": "mjnmpc.runlog.write",
    "RUN_FILES": "mjnmpc.runlog.write",
    "FIGURES": "mjnmpc.runlog.write",
    "load_log": "mjnmpc.runlog.read",
    "plant_model": "mjnmpc.runlog.read",
    "MAX_LOG_ROWS": "mjnmpc.runlog.read",
    "MAX_LOG_TIME": "mjnmpc.runlog.read",
    "MAX_ARRAY_BYTES": "mjnmpc.runlog.read",
}
__all__ = [
    "FIGURES",
    "MAX_ARRAY_BYTES",
    "MAX_LOG_ROWS",
    "MAX_LOG_TIME",
    "RUN_FILES",
    "check_writable",
    "estimate_log_bytes",
    "load_log",
    "plant_model",
    "prepare_out_dir",
    "remove_stale",
    "write_outputs",
]
__getattr__, __dir__ = lazy_exports(__name__, _NAMES)

if TYPE_CHECKING:
    from mjnmpc.runlog.read import (
        MAX_ARRAY_BYTES,
        MAX_LOG_ROWS,
        MAX_LOG_TIME,
        load_log,
        plant_model,
    )
    from mjnmpc.runlog.write import (
        FIGURES,
        RUN_FILES,
        check_writable,
        estimate_log_bytes,
        prepare_out_dir,
        remove_stale,
        write_outputs,
    )
