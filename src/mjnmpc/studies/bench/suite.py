"""``mjnmpc bench``: solver speed against CasADi + IPOPT on the same NLPs, closed-loop throughput,
solver build time, memory and render throughput -- measured side by side in one process; in
every section that solves NLPs, the strongest peer too (CasADi's sqpmethod with DAQP, called
and generated to C: `mjnmpc.studies.bench.peer`).

The runner: `run_benchmark` runs the sections of `SECTIONS` asked for and returns one dict;
`format_table` prints it. The sections live by concept: `mjnmpc.studies.bench.replay` (the
solver sections: a closed loop records its NLPs, the solvers replay them side by side -- how the
comparison is made is said there), `mjnmpc.studies.bench.horizon` (Np x Nc against IPOPT and
fatrop), `mjnmpc.studies.bench.scale` (the scene's size), here the build and render times.
"""

from __future__ import annotations

import contextlib
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Iterable

from mjnmpc.studies.bench.horizon import horizon_cells, horizon_section, plot_horizon
from mjnmpc.studies.bench.peer import ALL_VARIANTS, peer_description
from mjnmpc.studies.bench.replay import closed_loop, solver_section
from mjnmpc.studies.bench.table import format_table

__all__ = ["run_benchmark", "format_table", "SECTIONS", "horizon_cells", "plot_horizon"]

PAPER = ("paper-workspace", "paper-on-path")
EXTENDED_SETS = ["controller.period=0.1", "controller.Np=20", "controller.Nc=20"]
ARM7 = ("arm7-workcell",)
# Real arms as they come (`mjnmpc.studies.arms`, #24's circle): robosuite's Panda (MJCF, 7 joints,
# torque motors) and example-robot-data's UR5 (URDF, 6 joints), both on the servo-loop drive
REAL_ARMS = ("rs_panda", "urdf_ur5")
PEER_SECTIONS = ("paper", "paper_fuzzy", "extended", "arm7", "real_arms", "horizon", "scale")
Say = Callable[[str], None]

_BUILD = """
import json, time, sys
t0 = time.perf_counter()
from mjnmpc.model import ArmModel
from mjnmpc.control.controllers.nmpc import NmpcConfig, NmpcProblem
cfg = NmpcConfig(**json.loads(sys.argv[1]))
pb = NmpcProblem(ArmModel(), cfg, 2)
print(json.dumps({"s": time.perf_counter() - t0, "compiled": pb.solver.compiled,
                  "cache_hit": pb.solver.cache_hit}))
"""


def _build_times(config: dict) -> dict:
    """Solver build in a fresh process: with an empty cache, then with it warm."""
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, MJNMPC_CACHE=cache)
        out = []
        for _ in range(2):
            p = subprocess.run(
                [sys.executable, "-c", _BUILD, json.dumps(config)],
                env=env,
                capture_output=True,
                text=True,
                check=True,
            )
            out.append(json.loads(p.stdout.strip().splitlines()[-1]))
    return {
        "cold": out[0]["s"],
        "warm": out[1]["s"],
        "compiled": out[0]["compiled"],
        "warm_cache_hit": out[1]["cache_hit"],
    }


def _render_fps(duration: float) -> dict:
    """Frames per second of `mjnmpc.viz.render.render_log` on a run of ``duration`` [s]."""
    from mjnmpc.errors import RenderError

    try:
        from mjnmpc.viz.render import choose_backend, render_log

        backend = choose_backend()
    except RenderError as exc:
        return {"fps": None, "skipped": str(exc)}
    from mjnmpc.runlog.write import write_outputs
    from mjnmpc.scenario.load import load_scenario
    from mjnmpc.sim.loop import simulate

    with tempfile.TemporaryDirectory() as tmp:
        write_outputs(simulate(load_scenario("paper-workspace", [f"duration={duration!r}"])), tmp)
        t0 = time.perf_counter()
        render_log(tmp, os.path.join(tmp, "v.mp4"), width=640, height=480, fps=30)
        wall = time.perf_counter() - t0
    n = int(round(duration * 30))
    return {
        "fps": n / wall,
        "frames": n,
        "size": [640, 480],
        "backend": backend,
        "note": "end to end: replay, rasterise, read back, H.264 encode",
    }


# -- the sections: each returns the top-level keys it adds ---------------------------------------
def _paper(quick: bool, say: Say) -> dict:
    say("paper configuration, fixed weights (Np=5, Nc=1, T=0.5 s)")
    sets = ["duration=20.0"] if quick else []
    res, recs = closed_loop(PAPER, sets)
    return {
        "paper": solver_section(res, recs, 4 if quick else 1, say),
        "closed_loop": _throughput(res[0].metrics, sets),
    }


def _throughput(first: dict, sets: list[str], runs: int = 3) -> dict:
    """The closed loop's real-time factor: the median of ``runs`` plain runs (no recording)
    after the section's first, recording one in this process, whose figure -- caches cold, as a
    single ``mjnmpc run`` has them -- is kept beside it (``realtime_factor_first_run``)."""
    from mjnmpc.scenario.load import load_scenario
    from mjnmpc.sim.loop import simulate

    ms = [simulate(load_scenario(PAPER[0], sets)).metrics for _ in range(runs)]
    m = sorted(ms, key=lambda x: x["realtime_factor"])[runs // 2]
    return {
        "scenario": PAPER[0],
        "realtime_factor": m["realtime_factor"],
        "realtime_factor_runs": [x["realtime_factor"] for x in ms],
        "realtime_factor_first_run": first["realtime_factor"],
        "sim_time_s": m["sim_time_s"],
        "wall_time_s": m["wall_time_s"],
        "share": {k: v / m["wall_time_s"] for k, v in m["wall_time_split_s"].items()},
    }


def _paper_fuzzy(quick: bool, say: Say) -> dict:
    say("paper configuration, fuzzy weights")
    res, recs = closed_loop(PAPER, ["duration=20.0"] if quick else [], controller="fuzzy")
    return {"paper_fuzzy": solver_section(res, recs, 4 if quick else 1, say)}


def _extended(quick: bool, say: Say) -> dict:
    say("extended configuration (Np=Nc=20, T=0.1 s, RK4 second-order model)")
    res, recs = closed_loop(PAPER[:1], EXTENDED_SETS + (["duration=10.0"] if quick else []))
    every = 20 if quick else 5
    return {"extended": {**solver_section(res, recs, every, say), "ipopt_every_nth_sample": every}}


def _arm7(quick: bool, say: Say) -> dict:
    say("7-DOF arm (arm7-workcell: Np=5, Nc=1, T=0.5 s, the derived MJCF twin)")
    res, recs = closed_loop(ARM7, ["duration=10.0"] if quick else [])
    return {"arm7": solver_section(res, recs, 4 if quick else 1, say)}


def _real_arms(quick: bool, say: Say) -> dict:
    """Per arm of `REAL_ARMS` a solver section, or ``{"skipped": why}`` without its file (the
    corpus is fetched from the package registry once)."""
    from mjnmpc.studies.arms import CorpusUnavailable, acceptance_run_scenario

    say(f"real arms as they come ({', '.join(REAL_ARMS)}: the #24 circle)")
    out: dict = {}
    for name in REAL_ARMS:
        try:
            sc = acceptance_run_scenario(name, duration=5.0 if quick else 20.0)
        except CorpusUnavailable as exc:
            out[name] = {"skipped": str(exc)}
            continue
        res, recs = closed_loop([sc])
        # eigen-clip fails on most of these arms' Hessians: the unconvexified peer too
        out[name] = solver_section(res, recs, 4 if quick else 1, say, ALL_VARIANTS)
    return {"real_arms": out}


def _horizon(quick: bool, say: Say) -> dict:
    say("horizon: Np x Nc, ours vs IPOPT vs fatrop on the same instances")
    return {"horizon": horizon_section(quick, say)}


def _scale(quick: bool, say: Say) -> dict:
    say("scale: N spheres behind the arm (fresh processes, cold and warm builds)")
    from mjnmpc.studies.bench.scale import scale_section

    return {"scale": scale_section(quick, say)}


def _build(quick: bool, say: Say) -> dict:
    say("solver build time (fresh processes, empty then warm cache)")
    build = _build_times({})
    build["extended"] = _build_times({"period": 0.1, "Np": 20, "Nc": 20})
    return {"build_s": build}


def _render(quick: bool, say: Say) -> dict:
    say("render throughput")
    return {"render": _render_fps(4.0 if quick else 20.0)}


_RUN: dict[str, Callable[[bool, Say], dict]] = {
    "paper": _paper,
    "paper_fuzzy": _paper_fuzzy,
    "extended": _extended,
    "arm7": _arm7,
    "real_arms": _real_arms,
    "horizon": _horizon,
    "scale": _scale,
    "build": _build,
    "render": _render,
}
SECTIONS = tuple(_RUN)


def _machine() -> dict:
    """The CPU count and model, and the Python, CasADi and MuJoCo versions."""
    import casadi

    from mjnmpc._mujoco import mujoco

    out: dict = {"cpus": os.cpu_count(), "python": sys.version.split()[0]}
    with contextlib.suppress(Exception):
        import platform

        out["cpu"] = platform.processor() or platform.machine()
    out["casadi"] = casadi.__version__  # type: ignore[attr-defined]  # casadi's stub omits it
    out["mujoco"] = mujoco.__version__
    return out


def run_benchmark(
    quick: bool = False, progress: Say | None = None, only: Iterable[str] | None = None
) -> dict:
    """Every figure of the benchmark as one dict (see module doc); ``only``: a subset of
    `SECTIONS` (``paper`` includes the closed-loop throughput, ``build`` the build times)."""
    say = progress or (lambda msg: None)
    want = set(SECTIONS if only is None else only)
    unknown = want - set(SECTIONS)
    if unknown:
        from mjnmpc.errors import ConfigError

        raise ConfigError("--only", ",".join(sorted(unknown)), f"names from {list(SECTIONS)}")
    out: dict = {"machine": _machine()}
    for name in SECTIONS:
        if name in want:
            out.update(_RUN[name](quick, say))
    if want & set(PEER_SECTIONS):  # the peer's settings, once (#27)
        out["peer"] = peer_description()
    out["memory"] = {
        "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
        "peak_child_rss_mb": resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024,
    }
    return out
