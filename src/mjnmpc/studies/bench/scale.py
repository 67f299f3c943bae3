"""``mjnmpc bench`` ``scale`` section: the cost of a scene's size (#15).

The scene: the ``free`` scenario's path (fixed R = 0.8, the paper's Np = 5, Nc = 1, T = 0.5 s)
with N spheres 3-5 m behind the arm, where they never matter (the tracking is the same in every
row to 0.1 mm).
Each N runs in fresh processes: ``cold`` with an empty compile cache, ``warm`` with the cache a
*different* scene (N = 1) left, so it measures whether a new scene reuses the compiled problem.
A process builds the scenario, the plant and the controller (``build_s``: the problem's
construction and compile included), runs the closed loop (solve times, real-time factor) and
reports its peak resident memory. Then, in the benchmark's own process, the scene's closed loop
is recorded once more and ours and the strongest peer (`mjnmpc.studies.bench.peer`) replay its
instances side by side (``peer``).
"""

from __future__ import annotations

import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from os import PathLike
from typing import Any

import numpy as np

__all__ = ["scale_section", "scene_worker", "far_spheres", "plot_scale", "SCALE_N"]

SCALE_N = (1, 2, 8, 64, 256)


def far_spheres(n: int, seed: int = 0) -> list[dict]:
    """``n`` spheres of radius 3 cm behind the arm, 3 to 5 m from the base (x in [-5, -3] m),
    a fixed draw: beyond every link's reach by more than the plant's `EXACT_BELOW`, so they
    provably never matter (the plant leaves them out; the planner keeps those within its band
    of the nearest in its slots)."""
    rng = np.random.default_rng(seed)
    lo, hi = np.array([-5.0, -1.8, -0.3]), np.array([-3.0, 1.8, 0.9])
    return [{"centre": [float(x) for x in rng.uniform(lo, hi)], "radius": 0.03} for _ in range(n)]


def _peak_rss_mb() -> float:
    """This process's peak resident memory [MB]: VmHWM of /proc/self/status (Linux). Not
    getrusage's ru_maxrss, which Linux carries over an exec from the parent (a benchmark
    process of 4 GB made every worker read 4 GB)."""
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) / 1024
    except OSError:
        pass
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def _scene(n: int, duration: float) -> Any:
    """The scale scene: the ``free`` path (R = 0.8) with ``n`` `far_spheres`, ``duration`` [s]."""
    from mjnmpc.api import load_scenario

    sc = load_scenario(
        "free", [f"duration={duration}", 'controller.kind="fixed"', "controller.R=0.8"]
    )
    raw = dict(sc.raw)
    raw["obstacles"] = far_spheres(n)
    return load_scenario(raw, [f"duration={duration}"])


def _peer_on_scene(n: int, duration: float, say: Callable[[str], None]) -> dict:
    """Ours and the strongest peer replayed side by side on the instances of the scene's closed
    loop (in this process, after the timed ones: `mjnmpc.studies.bench.replay.peer_replay`)."""
    from mjnmpc.sim.loop import simulate
    from mjnmpc.studies.bench.replay import peer_replay, recording

    with recording() as (rec, sample_done):
        simulate(_scene(n, duration), progress=sample_done)
    # called only: the scenes fill 1 to 6 slots, and a generated peer per obstacle count is
    # 2-6 min of gcc each (the paper and horizon sections have it)
    why = "scale: a generated peer per obstacle count (1-6) is 2-6 min of gcc each"
    return peer_replay([rec], 1, say, variants=("called",), why_not=why)


def scene_worker(n: int, duration: float) -> dict:
    """One scene in this process: build time, closed loop, peak RSS."""
    import warnings

    t0 = time.perf_counter()
    from mjnmpc.control.controllers.nmpc import NmpcController
    from mjnmpc.sim.loop import simulate

    sc = _scene(n, duration)
    t_import = time.perf_counter() - t0
    ctrl = NmpcController(dict(sc.controller), config=sc.nmpc_config)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        run = simulate(sc, ctrl)
    m, pb = run.metrics, ctrl.problem
    if pb is None:  # a controller that ran a loop has built its problem
        raise RuntimeError("the scale scene's controller built no problem")
    # the problem's construction, compile (cold) or cache load (warm) included: NmpcProblem's own
    return {
        "build_s": pb.build_time,
        "import_and_parse_s": t_import,
        "solve_ms": {"median": m["solve_time_ms"]["median"], "max": m["solve_time_ms"]["max"]},
        "realtime_factor": m["realtime_factor"],
        "rss_mb": _peak_rss_mb(),
        "slots": int(pb.n_obstacles),
        "slot_resolves": int(ctrl.slot_resolves),
        "slot_warnings": sum("obstacle_slots" in str(w.message) for w in caught),
        "rms_tracking_error_m": m["rms_tracking_error_m"],
        "status": m["status"],
        "compiled": bool(getattr(pb.solver, "compiled", False)),
        "cache_hit": bool(getattr(pb.solver, "cache_hit", False)),
    }


def _run(n: int, duration: float, cache: str) -> dict:
    env = dict(os.environ, MJNMPC_CACHE=cache)
    code = (
        "import json, sys; from mjnmpc.studies.bench.scale import scene_worker; "
        "print(json.dumps(scene_worker(int(sys.argv[1]), float(sys.argv[2]))))"
    )
    p = subprocess.run(
        [sys.executable, "-c", code, str(n), str(duration)],
        env=env,
        capture_output=True,
        text=True,
        check=True,
    )
    return json.loads(p.stdout.strip().splitlines()[-1])


def scale_section(quick: bool = False, say: Callable[[str], None] = lambda msg: None) -> dict:
    """``scale.N<n>``: build (cold, warm from another scene), solve median and max, closed-loop
    real-time factor, peak RSS, for N spheres (module doc)."""
    ns = (2, 64) if quick else SCALE_N
    duration = 20.0 if quick else 56.0
    out: dict = {"scenario": "free + N spheres behind the arm (R = 0.8)", "duration_s": duration}
    with tempfile.TemporaryDirectory() as shared:
        _run(1, duration, shared)  # the other scene, whose cache the warm builds reuse
        for n in ns:
            say(f"  N = {n}")
            with tempfile.TemporaryDirectory() as fresh:
                cold = _run(n, duration, fresh)
            warm = _run(n, duration, shared)
            out[f"N{n}"] = {
                "build_s": {
                    "cold": cold["build_s"],
                    "warm": warm["build_s"],
                    "warm_cache_hit": warm["cache_hit"],
                },
                "solve_ms": cold["solve_ms"],
                "realtime_factor": cold["realtime_factor"],
                "rss_mb": cold["rss_mb"],
                "slots": cold["slots"],
                "slot_resolves": cold["slot_resolves"],
                "slot_warnings": cold["slot_warnings"],
                "rms_tracking_error_m": cold["rms_tracking_error_m"],
                "status": cold["status"],
                # the strongest peer on this scene's instances, ours replayed beside it (#27)
                "peer": _peer_on_scene(n, duration, say),
            }
    lo = out["N2"]  # the acceptance's reference row
    for n in ns:
        row = out[f"N{n}"]
        row["vs_N2"] = {
            "solve_median": row["solve_ms"]["median"] / lo["solve_ms"]["median"],
            "build_cold": row["build_s"]["cold"] / lo["build_s"]["cold"],
            "realtime_factor": row["realtime_factor"] / lo["realtime_factor"],
        }
    return out


def plot_scale(scale: dict, path: str | PathLike) -> None:
    """The README's figure of the scale section: against N (log x), the solve median and max,
    the cold and warm builds, the closed loop's real-time factor and the peak RSS."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ns = sorted(int(k[1:]) for k in scale if k.startswith("N") and k[1:].isdigit())
    row = [scale[f"N{n}"] for n in ns]
    fig, axes = plt.subplots(1, 4, figsize=(13, 3.3))
    panels = (
        (
            "solve [ms]",
            (
                ("median", [r["solve_ms"]["median"] for r in row], "o-"),
                ("max", [r["solve_ms"]["max"] for r in row], "s--"),
            ),
        ),
        (
            "build [s]",
            (
                ("cold (empty cache)", [r["build_s"]["cold"] for r in row], "o-"),
                ("warm (another scene's cache)", [r["build_s"]["warm"] for r in row], "s--"),
            ),
        ),
        ("closed loop [x real time]", (("", [r["realtime_factor"] for r in row], "o-"),)),
        ("peak RSS [MB]", (("", [r["rss_mb"] for r in row], "o-"),)),
    )
    for ax, (title, lines) in zip(axes, panels):
        for label, ys, style in lines:
            ax.plot(ns, ys, style, label=label or None)
        ax.set_xscale("log", base=2)
        ax.set_xticks(ns, [str(n) for n in ns])
        ax.set_xlabel("spheres in the scene N")
        ax.set_title(title, fontsize=10)
        ax.set_ylim(bottom=0)
        ax.grid(True, alpha=0.3)
        if any(label for label, _, _ in lines):
            ax.legend(fontsize=8)
    fig.suptitle(f"{scale.get('scenario', '')}: cost against the scene's size", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
