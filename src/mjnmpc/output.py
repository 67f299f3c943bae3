"""Run outputs: ``log.npz``, ``metrics.json`` and ``plant.mjb.gz``, written atomically, and the checks
that an output location can take them before anything runs."""

from __future__ import annotations

import gzip
import json
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from mjnmpc.files import atomic_write

if TYPE_CHECKING:  # sim imports this module: the type only, no cycle at run time
    from mjnmpc.sim import RunResult

__all__ = ["write_outputs"]


def _json_safe(value):
    """``value`` with every non-finite float replaced by None (JSON's null)."""
    if isinstance(value, dict):
        return {k: _json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_safe(v) for v in value]
    if isinstance(value, float) and not np.isfinite(value):
        return None
    return value


def write_outputs(result: RunResult, out_dir: str | Path) -> tuple[Path, Path]:
    """Write ``log.npz``, ``metrics.json`` and ``plant.mjb.gz`` (the compiled plant, for replays) atomically (temp file + rename)."""
    out = Path(out_dir)

    def npz(tmp):
        with open(tmp, "wb") as fh:
            np.savez(fh, **result.log)

    def js(tmp):  # strictly valid JSON: an undefined figure (NaN) is null
        with open(tmp, "w") as fh:
            json.dump(_json_safe(result.metrics), fh, indent=2, allow_nan=False)
            fh.write("\n")

    if result.plant_mjb is not None:
        atomic_write(out / "plant.mjb.gz",
                     lambda tmp: Path(tmp).write_bytes(gzip.compress(result.plant_mjb, 6, mtime=0)))
    atomic_write(out / "log.npz", npz)
    atomic_write(out / "metrics.json", js)
    return out / "log.npz", out / "metrics.json"
