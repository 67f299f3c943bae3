"""``mjnmpc bench``: solver speed against CasADi + IPOPT on the same NLPs, closed-loop throughput,
solver build time, memory and render throughput -- measured side by side in one process.

How the comparison is made: the closed loop runs with the project's solver and every NLP it
solves is recorded (parameters and warm start). Then both solvers solve exactly those instances
from the same warm starts, side by side in blocks of samples: ours (the loop's own problem
object), then IPOPT (CasADi defaults, exact Hessian, the flat SX NLP with the dynamics inlined).
The speedup is the ratio of those two medians. The closed-loop solve times are reported too
(``solve_ms``: the acceptance figures), and their ratio to IPOPT's replayed times
(``speedup_vs_closed_loop_times``), which is lower: inside the loop MuJoCo's steps evict the
solver's code and data from the caches between samples. Per-sample times for the fuzzy
controller are the sum over its inner solves, for both.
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

import numpy as np

__all__ = ["run_benchmark", "format_table", "SECTIONS"]

PAPER = ("paper-workspace", "paper-on-path")
EXTENDED_SETS = ["controller.period=0.1", "controller.Np=20", "controller.Nc=20"]
ARM7 = ("arm7-workcell",)


def _stats(ms) -> dict:
    ms = np.asarray(ms, dtype=float)
    return {
        "median": float(np.median(ms)),
        "p95": float(np.percentile(ms, 95)),
        "max": float(ms.max()),
        "n": int(ms.size),
    }


@contextlib.contextmanager
def _recording():
    """Record every NmpcProblem.solve through its hook: (sample index, problem, p, u_init,
    solution). The sample index counts the loop's samples (`sample_done` after each)."""
    from mjnmpc.control.solver import NmpcProblem

    rec, sample = [], {"k": 0}

    def hook(problem, p, u_init, sol):
        rec.append((sample["k"], problem, np.array(p), np.array(u_init), sol))

    def sample_done(t, duration):
        sample["k"] += 1

    NmpcProblem.solve_hooks.append(hook)
    try:
        yield rec, sample_done
    finally:
        NmpcProblem.solve_hooks.remove(hook)


def _closed_loop(names, sets=(), controller=None):
    from mjnmpc.scenario.load import load_scenario
    from mjnmpc.sim.loop import simulate

    results, records = [], []
    for name in names:
        over = list(sets) + ([f'controller.kind="{controller}"'] if controller else [])
        with _recording() as (rec, sample_done):
            results.append(simulate(load_scenario(name, over), progress=sample_done))
        records.append(rec)
    return results, records


REPLAY_BLOCK = 16  # samples per block: ours solves a block, then IPOPT the same block


def _replay(records, every: int = 1) -> dict:
    """Both solvers on the recorded NLP instances, side by side: blocks of samples, each solved
    first by our solver (the problem object of the loop, same warm start) and then by IPOPT
    (CasADi defaults, exact Hessian, the flat SX NLP), so both meet the same instances under the
    same conditions. Per-sample times [ms] are sums over a sample's solves."""
    from dataclasses import replace

    from mjnmpc.control.solver import NmpcProblem

    ipopt: dict = {}
    out = {
        "ours": [],
        "ipopt": [],
        "ours_nlp": [],
        "ipopt_nlp": [],
        "gaps": [],
        "du": [],
        "loop_du": [],
    }
    samples = []
    for rec in records:
        by_sample: dict[int, list] = {}
        for item in rec:
            by_sample.setdefault(item[0], []).append(item[1:])
        samples += [by_sample[k] for k in sorted(by_sample)[::every]]
    for b in range(0, len(samples), REPLAY_BLOCK):
        block = samples[b : b + REPLAY_BLOCK]
        mine = []
        for solves in block:
            mine.append([pb.solve(p, u0) for pb, p, u0, _ in solves])
        for solves, sols in zip(block, mine):
            t_o = t_i = 0.0
            for (pb, p, u0, loop_sol), sol in zip(solves, sols):
                key = (pb.config, pb.n_obstacles)
                if key not in ipopt:
                    # IPOPT's own defaults: tol 1e-8, max_iter 3000
                    ipopt[key] = NmpcProblem(
                        pb.model,
                        replace(pb.config, solver="ipopt", tol=1e-8, max_iter=3000),
                        pb.n_obstacles,
                    )
                ref = ipopt[key].solve(p, u0)
                t_o += sol.solve_time
                t_i += ref.solve_time
                out["ours_nlp"].append(1e3 * sol.solve_time)
                out["ipopt_nlp"].append(1e3 * ref.solve_time)
                out["loop_du"].append(float(np.abs(sol.u - loop_sol.u).max()))
                if ref.found and sol.found:
                    out["gaps"].append((sol.cost - ref.cost) / max(abs(ref.cost), 1e-12))
                    out["du"].append(float(np.abs(sol.u - ref.u).max()))
            out["ours"].append(1e3 * t_o)
            out["ipopt"].append(1e3 * t_i)
    return out


def _solver_section(results, records, ipopt_every: int):
    ours = np.concatenate([r.log["solve_time"] for r in results]) * 1e3
    iters = np.concatenate([r.log["iterations"] for r in results])
    rp = _replay(records, ipopt_every)
    gaps = rp["gaps"]
    out = {
        "solve_ms": _stats(ours),
        "iterations": {"median": float(np.median(iters)), "max": int(iters.max())},
        # the same instances replayed side by side: our solver, then IPOPT
        "replay_ms": _stats(rp["ours"]),
        "ipopt_ms": _stats(rp["ipopt"]),
        "speedup": float(np.median(rp["ipopt"]) / np.median(rp["ours"])),
        # conservative: our closed-loop times (caches cold after MuJoCo's steps) against
        # IPOPT's replayed ones
        "speedup_vs_closed_loop_times": float(np.median(rp["ipopt"]) / np.median(ours)),
        "replay_reproduces_loop_max_du_V": float(np.max(rp["loop_du"])),
        "same_optimum": {
            "instances": len(gaps),
            "share_within_1e-5": float(np.mean(np.abs(gaps) <= 1e-5)) if gaps else float("nan"),
            "median_rel_cost_gap": float(np.median(gaps)) if gaps else float("nan"),
            "max_rel_cost_gap": float(np.max(gaps)) if gaps else float("nan"),
            "max_du_V": float(np.max(rp["du"])) if rp["du"] else float("nan"),
        },
        # every NLP solve on its own (the fuzzy controller makes several per sample)
        "per_nlp_solve": {
            "ours_ms": _stats(rp["ours_nlp"]),
            "ipopt_ms": _stats(rp["ipopt_nlp"]),
            "speedup": float(np.median(rp["ipopt_nlp"]) / np.median(rp["ours_nlp"])),
        },
        "failures": int(sum(r.metrics["solver_failures"] for r in results)),
        "collisions": int(sum(r.metrics["collisions"] for r in results)),
        "rms_tracking_error_mm": [1e3 * r.metrics["rms_tracking_error_m"] for r in results],
    }
    return out


HORIZON_NP = (5, 10, 20, 40)  # the horizon section's prediction horizons (#15)
HORIZON_BASE = "paper-workspace"  # the paper's other settings: T = 0.5 s, Q = 10, R = 0.8


def horizon_cells() -> list[tuple[int, int]]:
    """(Np, Nc) for Np in HORIZON_NP and Nc in {1, 5, Np}, duplicates (Nc = 5 = Np) once."""
    return [(n_p, n_c) for n_p in HORIZON_NP for n_c in sorted({1, 5, n_p})]


class _Baseline:
    """A baseline backend on the recorded problem's own NLP shape (``pb.shape``), solved like
    `NmpcProblem.solve` does (the warm start clipped to the bounds, the backend's solve timed,
    the cost from the shared predictor) without its controller-side extras."""

    def __init__(self, pb, backend) -> None:
        self.pb, self.backend = pb, backend
        self.lo, self.hi = pb.shape.lbx, pb.shape.ubx

    def solve(self, p, u0):
        from types import SimpleNamespace

        u0 = np.clip(np.asarray(u0, dtype=float).ravel(), self.lo, self.hi)
        t0 = time.perf_counter()
        r = self.backend.solve(u0, p)
        dt = time.perf_counter() - t0
        cost = float(self.pb.predict(r.x.reshape(self.pb.config.Nc, -1), p)[2])
        return SimpleNamespace(found=r.success, cost=cost, solve_time=dt, status=r.status)


def _baselines(pb, config, cap_s: float):
    """IPOPT (`IpoptBackend`: CasADi's defaults but ``max_iter`` and ``tol``, here with a wall-time
    cap per solve, ``ipopt.max_wall_time``: at Np = Nc = 40 one solve takes 1.5-6 min; a capped
    solve counts with the cap as its time, a lower bound, so the speedup is one too) and fatrop,
    built for ``config`` on the recorded problem's shape."""
    import casadi as ca

    from mjnmpc.control.backends import make_backend
    from mjnmpc.control.backends.ipopt import IpoptBackend
    from mjnmpc.control.problem import NmpcNlp

    class Capped(IpoptBackend):
        def _build(self, nlp) -> None:  # IpoptBackend._build's options, plus the cap
            self._bounds = dict(lbx=nlp.lbx, ubx=nlp.ubx, lbg=nlp.lbg, ubg=nlp.ubg)
            opts = {
                "ipopt.print_level": 0,
                "print_time": False,
                "ipopt.sb": "yes",
                "ipopt.max_iter": nlp.config.max_iter,
                "ipopt.tol": nlp.config.tol,
                "ipopt.max_wall_time": float(cap_s),
            }
            self.solver = ca.nlpsol("nmpc_ipopt", "ipopt", self.nlp, opts)

    nlp = NmpcNlp(pb.model, config, pb.shape.n_obstacles)
    t0 = time.perf_counter()
    ipopt = _Baseline(pb, Capped(nlp))
    t1 = time.perf_counter()
    fatrop = _Baseline(pb, make_backend("fatrop", nlp))
    return ipopt, fatrop, {"ipopt": t1 - t0, "fatrop": time.perf_counter() - t1}


def _horizon_cell(n_p: int, n_c: int, quick: bool, duration: float | None = None) -> dict:
    """One horizon cell: a closed loop of HORIZON_BASE at (Np, Nc) records its NLPs; then ours,
    IPOPT and fatrop (both at tol 1e-8, max_iter 3000) solve the same instances from the same
    warm starts, in interleaved blocks (ours, IPOPT, fatrop on each block). Where a baseline is
    slow only a subset is replayed: the middle sample first, then evenly spaced ones, as many
    as the slower baseline's time on the first fits in a budget (``replayed``); IPOPT is capped
    at ``ipopt_cap_s`` a solve (``ipopt_capped`` counts the solves that hit it)."""
    from dataclasses import replace

    # a short closed loop at the long horizons (IPOPT's flat NLP takes seconds a solve there)
    if duration is None:
        duration = 10.0 if quick else (56.0 if n_p <= 10 else 20.0)
    res, recs = _closed_loop(
        [HORIZON_BASE], [f"controller.Np={n_p}", f"controller.Nc={n_c}", f"duration={duration!r}"]
    )
    rec = recs[0]
    by_sample: dict[int, list] = {}
    for item in rec:
        by_sample.setdefault(item[0], []).append(item[1:])
    samples = [by_sample[k] for k in sorted(by_sample)]
    pb = samples[0][0][0]
    base = replace(pb.config, tol=1e-8, max_iter=3000)  # the baselines' own default tolerance
    cap = 10.0 if quick else 20.0  # [s] IPOPT's wall time a solve
    budget = 2.0 if quick else 8.0  # [s] per baseline and cell
    ipopt, fatrop, build_s = _baselines(pb, base, cap)
    times = {"ours": [], "ipopt": [], "fatrop": []}
    gaps = {"ipopt": [], "fatrop": []}
    capped = [0]

    def replay(block):
        sols = {}
        for name, solver in (("ours", None), ("ipopt", ipopt), ("fatrop", fatrop)):
            sols[name] = []
            for solves in block:
                t, cs = 0.0, []
                for pbi, p, u0, _ in solves:
                    r = (pbi if solver is None else solver).solve(p, u0)
                    t += r.solve_time
                    cs.append((r.found, r.cost))
                    capped[0] += name == "ipopt" and "WallTime" in r.status
                times[name].append(1e3 * t)
                sols[name].append(cs)
        for name in ("ipopt", "fatrop"):
            for mine, theirs in zip(sols["ours"], sols[name]):
                for (fo, co), (ft, ct) in zip(mine, theirs):
                    if fo and ft:
                        gaps[name].append((co - ct) / max(abs(ct), 1e-12))

    mid = len(samples) // 2
    replay([samples[mid]])  # the first block: one sample, which sizes the subset
    probe = 1e-3 * max(times["ipopt"][0], times["fatrop"][0])
    n_rep = int(min(len(samples), max(1, budget // max(probe, 1e-9))))
    rest = [
        i
        for i in np.unique(np.linspace(0, len(samples) - 1, n_rep).round().astype(int))
        if i != mid
    ][: n_rep - 1]
    for b in range(0, len(rest), REPLAY_BLOCK):
        replay([samples[i] for i in rest[b : b + REPLAY_BLOCK]])
    med = {k: float(np.median(v)) for k, v in times.items()}
    loop_ms = np.asarray(res[0].log["solve_time"]) * 1e3
    out = {
        "Np": n_p,
        "Nc": n_c,
        "n": int(getattr(pb.solver, "n", 0)),
        "loop": getattr(pb.solver, "loop", None),
        "samples": len(samples),
        "replayed": len(times["ours"]),
        "closed_loop_s": duration,
        "solve_ms": _stats(times["ours"]),
        "ipopt_ms": _stats(times["ipopt"]),
        "fatrop_ms": _stats(times["fatrop"]),
        "closed_loop_solve_ms": _stats(loop_ms),
        "speedup": med["ipopt"] / med["ours"],
        "speedup_vs_fatrop": med["fatrop"] / med["ours"],
        "ipopt_cap_s": cap,
        "ipopt_capped": int(capped[0]),
        "speedup_is_lower_bound": bool(capped[0]),
        "build_s": build_s,
        "rms_tracking_error_mm": 1e3 * res[0].metrics["rms_tracking_error_m"],
        "failures": int(res[0].metrics["solver_failures"]),
    }
    for name in ("ipopt", "fatrop"):
        g = np.asarray(gaps[name])
        out[f"same_optimum_{name}"] = {
            "instances": int(g.size),
            "share_within_1e-5": float(np.mean(np.abs(g) <= 1e-5)) if g.size else float("nan"),
            "median_rel_cost_gap": float(np.median(g)) if g.size else float("nan"),
        }
    return out


def _horizon_section(
    quick: bool, say=lambda msg: None, cells=None, duration: float | None = None
) -> dict:
    """``horizon["Np=<a>,Nc=<b>"]`` for every cell of `horizon_cells` (or ``cells``; see
    `_horizon_cell`)."""
    out = {}
    if cells is None:  # --quick: Np = 5 only (Nc = 1: the small layout, Nc = 5: the stage one);
        # Np <= 10 took 135 s of a 6.5 min --quick under load, Np = 40's IPOPT build ~1 min
        cells = [c for c in horizon_cells() if not quick or c[0] <= 5]
    for n_p, n_c in cells:
        say(f"horizon Np={n_p}, Nc={n_c}")
        t0 = time.perf_counter()
        cell = _horizon_cell(n_p, n_c, quick, duration)
        cell["wall_s"] = time.perf_counter() - t0
        out[f"Np={n_p},Nc={n_c}"] = cell
    return out


def plot_horizon(horizon: dict, path) -> None:
    """Solve median vs Np, one panel per Nc (1, 5, Np), three solvers, log y: the README's
    figure of the horizon section."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(11, 3.6), sharey=True)
    for ax, (label, pick) in zip(
        axes, (("Nc = 1", lambda a: 1), ("Nc = 5", lambda a: min(5, a)), ("Nc = Np", lambda a: a))
    ):
        nps = [a for a in HORIZON_NP if f"Np={a},Nc={pick(a)}" in horizon]
        for key, name, style in (
            ("solve_ms", "ours (condensed SQP)", "o-"),
            ("ipopt_ms", "CasADi + IPOPT", "s--"),
            ("fatrop_ms", "CasADi + fatrop", "^:"),
        ):
            ys = [horizon[f"Np={a},Nc={pick(a)}"][key]["median"] for a in nps]
            ax.plot(nps, ys, style, label=name)
            if key == "ipopt_ms":  # a capped IPOPT median is a lower bound
                for a, y in zip(nps, ys):
                    if horizon[f"Np={a},Nc={pick(a)}"].get("speedup_is_lower_bound"):
                        ax.annotate(
                            "capped: ≥",
                            (a, y),
                            textcoords="offset points",
                            xytext=(-38, 4),
                            fontsize=7,
                        )
        ax.set_yscale("log")
        ax.set_xscale("log", base=2)
        ax.set_xticks(list(HORIZON_NP), [str(a) for a in HORIZON_NP])
        ax.set_xlabel("prediction horizon Np")
        ax.set_title(label)
        ax.grid(True, which="both", alpha=0.3)
    axes[0].set_ylabel("solve time, median [ms]")
    axes[0].legend(fontsize=8)
    fig.suptitle(
        "paper-workspace, T = 0.5 s: the same NLP instances replayed side by side", fontsize=10
    )
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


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


SECTIONS = ("paper", "paper_fuzzy", "extended", "arm7", "horizon", "scale", "build", "render")


def run_benchmark(quick: bool = False, progress=None, only=None) -> dict:
    """Every figure of the benchmark as one dict (see module doc); ``only``: a subset of
    `SECTIONS` (``paper`` includes the closed-loop throughput, ``build`` the build times)."""
    say = progress or (lambda msg: None)
    want = set(SECTIONS if only is None else only)
    unknown = want - set(SECTIONS)
    if unknown:
        from mjnmpc.errors import ConfigError

        raise ConfigError("--only", ",".join(sorted(unknown)), f"names from {list(SECTIONS)}")
    out: dict = {"machine": {"cpus": os.cpu_count(), "python": sys.version.split()[0]}}
    with contextlib.suppress(Exception):
        import platform

        out["machine"]["cpu"] = platform.processor() or platform.machine()
    import casadi

    from mjnmpc._mujoco import mujoco

    out["machine"]["casadi"], out["machine"]["mujoco"] = casadi.__version__, mujoco.__version__
    sets_short = ["duration=20.0"] if quick else []

    if "paper" in want:
        say("paper configuration, fixed weights (Np=5, Nc=1, T=0.5 s)")
        res, recs = _closed_loop(PAPER, sets_short)
        out["paper"] = _solver_section(res, recs, 4 if quick else 1)
        out["closed_loop"] = {
            "scenario": PAPER[0],
            "realtime_factor": res[0].metrics["realtime_factor"],
            "sim_time_s": res[0].metrics["sim_time_s"],
            "wall_time_s": res[0].metrics["wall_time_s"],
            "share": {
                k: v / res[0].metrics["wall_time_s"]
                for k, v in res[0].metrics["wall_time_split_s"].items()
            },
        }

    if "paper_fuzzy" in want:
        say("paper configuration, fuzzy weights")
        res, recs = _closed_loop(PAPER, sets_short, controller="fuzzy")
        out["paper_fuzzy"] = _solver_section(res, recs, 4 if quick else 1)

    if "extended" in want:
        say("extended configuration (Np=Nc=20, T=0.1 s, RK4 second-order model)")
        res, recs = _closed_loop(PAPER[:1], EXTENDED_SETS + (["duration=10.0"] if quick else []))
        out["extended"] = _solver_section(res, recs, 20 if quick else 5)
        out["extended"]["ipopt_every_nth_sample"] = 20 if quick else 5

    if "arm7" in want:
        say("7-DOF arm (arm7-workcell: Np=5, Nc=1, T=0.5 s, the derived MJCF twin)")
        res, recs = _closed_loop(ARM7, ["duration=10.0"] if quick else [])
        out["arm7"] = _solver_section(res, recs, 4 if quick else 1)

    if "horizon" in want:
        say("horizon: Np x Nc, ours vs IPOPT vs fatrop on the same instances")
        out["horizon"] = _horizon_section(quick, say)

    if "scale" in want:
        say("scale: N spheres behind the arm (fresh processes, cold and warm builds)")
        from mjnmpc.studies.bench.scale import scale_section

        out["scale"] = scale_section(quick, say)

    if "build" in want:
        say("solver build time (fresh processes, empty then warm cache)")
        out["build_s"] = _build_times({})
        out["build_s"]["extended"] = _build_times({"period": 0.1, "Np": 20, "Nc": 20})

    if "render" in want:
        say("render throughput")
        out["render"] = _render_fps(4.0 if quick else 20.0)
    out["memory"] = {
        "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
        "peak_child_rss_mb": resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024,
    }
    return out


def format_table(b: dict) -> str:
    rows = [f"machine: {b['machine']}", ""]
    solver_keys = [k for k in ("paper", "paper_fuzzy", "extended", "arm7") if k in b]
    if solver_keys:
        rows += [
            f"{'[ms a sample]':<14} {'in the closed loop':^33} | {'replayed side by side, same instances':^63}".rstrip(),
            f"{'configuration':<14} {'ours median':>11} {'p95':>7} {'max':>7} {'iters':>5} |"
            f" {'ours median':>11} {'IPOPT median':>12} {'p95':>8} {'max':>8} {'speedup':>8} {'same opt':>9}",
        ]
    for key in solver_keys:
        s = b[key]
        o, i, r = s["solve_ms"], s["ipopt_ms"], s["replay_ms"]
        rows.append(
            f"{key:<14} {o['median']:>11.3f} {o['p95']:>7.2f} {o['max']:>7.2f} "
            f"{s['iterations']['median']:>5.0f} | {r['median']:>11.3f} {i['median']:>12.2f} "
            f"{i['p95']:>8.2f} {i['max']:>8.2f} {s['speedup']:>7.0f}x "
            f"{100 * s['same_optimum']['share_within_1e-5']:>8.1f}%"
        )
    if "paper_fuzzy" in b:
        pf = b["paper_fuzzy"]["per_nlp_solve"]
        rows.append(
            f"{'  fuzzy, per NLP solve':<22} ours median {pf['ours_ms']['median']:.3f} ms, IPOPT "
            f"{pf['ipopt_ms']['median']:.2f} ms: {pf['speedup']:.0f}x ({pf['ours_ms']['n']} solves)"
        )
    if solver_keys:
        rows.append(
            "  IPOPT's replayed median over our closed-loop median (caches cold after MuJoCo): "
            + ", ".join(f"{k} {b[k]['speedup_vs_closed_loop_times']:.0f}x" for k in solver_keys)
        )
    rows.append("")
    if "closed_loop" in b:
        cl = b["closed_loop"]
        share = ", ".join(f"{k} {100 * v:.0f} %" for k, v in cl["share"].items())
        rows.append(
            f"closed loop {cl['scenario']}: {cl['realtime_factor']:.0f}x real time "
            f"({cl['sim_time_s']:.0f} s in {cl['wall_time_s']:.2f} s; {share})"
        )
    if "build_s" in b:
        bs = b["build_s"]
        rows.append(
            f"solver build: cold {bs['cold']:.2f} s, warm {bs['warm']:.2f} s (paper); "
            f"cold {bs['extended']['cold']:.2f} s, warm {bs['extended']['warm']:.2f} s (extended)"
        )
    if "render" in b:
        r = b["render"]
        rows.append(
            "render: "
            + (
                f"{r['fps']:.0f} frames/s at 640x480 ({r['backend']}, {r['note']})"
                if r.get("fps")
                else f"skipped ({r.get('skipped')})"
            )
        )
    rows.append(
        f"memory: peak RSS {b['memory']['peak_rss_mb']:.0f} MB (children "
        f"{b['memory']['peak_child_rss_mb']:.0f} MB)"
    )
    if solver_keys:
        rows.append(
            "same opt: share of the replayed instances where our optimum's cost is within 1e-5 "
            "(relative) of IPOPT's; the rest are other local optima of a non-convex NLP"
        )
    if "horizon" in b:
        rows += [
            "",
            f"{'horizon [ms]':<16} {'n':>4} {'loop':>6} {'ours':>9} {'IPOPT':>9} {'fatrop':>9}"
            f" {'vs IPOPT':>9} {'vs fatrop':>9} {'replayed':>9}",
        ]
        for key, c in b["horizon"].items():
            rows.append(
                f"{key:<16} {c['n']:>4} {c['loop']:>6} {c['solve_ms']['median']:>9.3f} "
                f"{c['ipopt_ms']['median']:>9.1f} {c['fatrop_ms']['median']:>9.1f} "
                f"{c['speedup']:>8.0f}x {c['speedup_vs_fatrop']:>8.0f}x "
                f"{c['replayed']:>4}/{c['samples']}"
            )
    if "scale" in b:
        sc = b["scale"]
        rows += [
            "",
            f"scale: {sc['scenario']}, {sc['duration_s']:.0f} s",
            f"{'N':>5} {'slots':>5} {'build cold':>10} {'warm':>6} {'solve med':>9} {'max':>6} "
            f"{'real time':>9} {'RSS MB':>7} | vs N=2: {'solve':>5} {'build':>5} {'RT':>5}",
        ]
        for key, c in sc.items():
            if not key.startswith("N"):
                continue
            v = c["vs_N2"]
            rows.append(
                f"{key[1:]:>5} {c['slots']:>5} {c['build_s']['cold']:>9.2f}s "
                f"{c['build_s']['warm']:>5.2f}s {c['solve_ms']['median']:>8.3f}ms "
                f"{c['solve_ms']['max']:>5.2f} {c['realtime_factor']:>8.0f}x "
                f"{c['rss_mb']:>7.0f} |        {v['solve_median']:>5.2f} "
                f"{v['build_cold']:>5.2f} {v['realtime_factor']:>5.2f}"
            )
    return "\n".join(rows)
