"""The simulation layer: the MuJoCo plant (`mjnmpc.sim.plant`) and the closed loop
(`mjnmpc.sim.loop`), which owns time. Imports neither the renderer nor the plotter."""

from __future__ import annotations

from typing import TYPE_CHECKING

from mjnmpc._lazy import lazy_exports

_NAMES = {
    "RunResult": "mjnmpc.sim.loop",
    "simulate": "mjnmpc.sim.loop",
    "EXACT_BELOW": "mjnmpc.sim.plant",
    "Plant": "mjnmpc.sim.plant",
    "build_model": "mjnmpc.sim.plant",
    "build_spec": "mjnmpc.sim.plant",
    "capsule_bounds": "mjnmpc.sim.plant",
    "obstacle_bounds": "mjnmpc.sim.plant",
}
__all__ = [
    "EXACT_BELOW",
    "Plant",
    "RunResult",
    "build_model",
    "build_spec",
    "capsule_bounds",
    "obstacle_bounds",
    "simulate",
]
__getattr__, __dir__ = lazy_exports(__name__, _NAMES)

if TYPE_CHECKING:
    from mjnmpc.sim.loop import RunResult, simulate
    from mjnmpc.sim.plant import (
        EXACT_BELOW,
        Plant,
        build_model,
        build_spec,
        capsule_bounds,
        obstacle_bounds,
    )
