"""The ``horizon`` section of ``mjnmpc bench`` (#15): Np x Nc cells of paper-workspace, ours
against CasADi + IPOPT and CasADi + fatrop on the same recorded instances, and its figure.

Each cell runs a closed loop of `HORIZON_BASE` at (Np, Nc) and records its NLPs; then ours,
IPOPT and fatrop (both at tol 1e-8, max_iter 3000) solve the same instances from the same warm
starts, in interleaved blocks (ours, IPOPT, fatrop, then the strongest peer's two variants on
IPOPT's NLP, `mjnmpc.studies.bench.peer`, on each block). Where a baseline is slow only a subset
is replayed: the middle sample first, then evenly spaced ones, as many as the slowest solver's
time on the first fits in a budget (``replayed``); IPOPT is capped at ``ipopt_cap_s`` a solve
(``ipopt_capped`` counts the solves that hit it).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from os import PathLike
from types import SimpleNamespace
from typing import Any

import numpy as np

from mjnmpc.studies.bench.peer import ALL_VARIANTS, VARIANTS, PeerTally
from mjnmpc.studies.bench.replay import REPLAY_BLOCK, Say, by_sample, closed_loop
from mjnmpc.studies.bench.timing import stats

__all__ = ["HORIZON_NP", "HORIZON_BASE", "horizon_cells", "horizon_section", "plot_horizon"]

HORIZON_NP = (5, 10, 20, 40)  # the horizon section's prediction horizons (#15)
HORIZON_BASE = "paper-workspace"  # the paper's other settings: T = 0.5 s, Q = 10, R = 0.8
BASELINES = ("ipopt", "fatrop")


def horizon_cells() -> list[tuple[int, int]]:
    """(Np, Nc) for Np in HORIZON_NP and Nc in {1, 5, Np}, duplicates (Nc = 5 = Np) once."""
    return [(n_p, n_c) for n_p in HORIZON_NP for n_c in sorted({1, 5, n_p})]


class _Baseline:
    """A baseline backend on the recorded problem's own NLP shape (``pb.shape``), solved like
    `NmpcProblem.solve` does (the warm start clipped to the bounds, the backend's solve timed,
    the cost from the shared predictor) without its controller-side extras."""

    def __init__(self, pb: Any, backend: Any) -> None:
        self.pb, self.backend = pb, backend
        self.lo, self.hi = pb.shape.lbx, pb.shape.ubx

    def solve(self, p: np.ndarray, u0: Any) -> SimpleNamespace:
        u0 = np.clip(np.asarray(u0, dtype=float).ravel(), self.lo, self.hi)
        t0 = time.perf_counter()
        r = self.backend.solve(u0, p)
        dt = time.perf_counter() - t0
        cost = float(self.pb.predict(r.x.reshape(self.pb.config.Nc, -1), p)[2])
        return SimpleNamespace(found=r.success, cost=cost, solve_time=dt, status=r.status)


def _baselines(pb: Any, config: Any, cap_s: float) -> tuple[_Baseline, _Baseline, dict, Any]:
    """IPOPT (`IpoptBackend`: CasADi's defaults but ``max_iter`` and ``tol``, here with a wall-time
    cap per solve, ``ipopt.max_wall_time``: at Np = Nc = 40 one solve takes 1.5-6 min; a capped
    solve counts with the cap as its time, a lower bound, so the speedup is one too) and fatrop,
    built for ``config`` on the recorded problem's shape; and that `NmpcNlp`."""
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
    return ipopt, fatrop, {"ipopt": t1 - t0, "fatrop": time.perf_counter() - t1}, nlp


@dataclass
class _CellReplay:
    """The solvers of one cell and what their replays gave: per-sample times [ms] and, per
    baseline, our relative cost gaps to it (where both found a solution); the peer's variants
    after the baselines on every block (``peers``)."""

    solvers: dict[str, Any]  # name -> object with solve(p, u0); "ours": None (the loop's own)
    peers: PeerTally
    times: dict[str, list[float]] = field(default_factory=dict)
    gaps: dict[str, list[float]] = field(default_factory=dict)
    capped: int = 0

    def __post_init__(self) -> None:
        self.times = {name: [] for name in self.solvers}
        self.gaps = {name: [] for name in self.solvers if name != "ours"}

    def block(self, block: Sequence[list]) -> None:
        """Every solver on the samples of ``block`` in turn (ours first)."""
        sols: dict[str, list] = {}
        for name, solver in self.solvers.items():
            sols[name] = []
            for solves in block:
                t, cs = 0.0, []
                for pbi, p, u0, _ in solves:
                    r = (pbi if solver is None else solver).solve(p, u0)
                    t += r.solve_time
                    cs.append((r.found, r.cost))
                    self.capped += name == "ipopt" and "WallTime" in r.status
                self.times[name].append(1e3 * t)
                sols[name].append(cs)
        for name in self.gaps:
            for mine, theirs in zip(sols["ours"], sols[name]):
                for (fo, co), (ft, ct) in zip(mine, theirs):
                    if fo and ft:
                        self.gaps[name].append((co - ct) / max(abs(ct), 1e-12))
        self.peers.block(block, sols["ours"])

    def probe_s(self) -> float:
        """The slowest baseline's (or peer's) time on the first sample [s]."""
        firsts = [self.times[b][0] for b in BASELINES]
        firsts += [t[0] for t in self.peers.times.values() if t]
        return 1e-3 * max(firsts)


def _subset(n_samples: int, probe_s: float, budget_s: float) -> list[int]:
    """The samples replayed after the middle one: evenly spaced, as many as fit in
    ``budget_s`` at ``probe_s`` a sample (the slower baseline's time on the middle one)."""
    mid = n_samples // 2
    n_rep = int(min(n_samples, max(1, budget_s // max(probe_s, 1e-9))))
    spread = np.unique(np.linspace(0, n_samples - 1, n_rep).round().astype(int))
    return [int(i) for i in spread if i != mid][: n_rep - 1]


def _same_optimum(gaps: list[float]) -> dict:
    g = np.asarray(gaps)
    return {
        "instances": int(g.size),
        "share_within_1e-5": float(np.mean(np.abs(g) <= 1e-5)) if g.size else float("nan"),
        "median_rel_cost_gap": float(np.median(g)) if g.size else float("nan"),
    }


def _horizon_cell(
    n_p: int, n_c: int, quick: bool, duration: float | None = None, say: Say = lambda m: None
) -> dict:
    """One horizon cell (module doc): ``duration`` [s] of closed loop (default: 10 s quick,
    56 s up to Np = 10, 20 s beyond: IPOPT's flat NLP takes seconds a solve there)."""
    from dataclasses import replace

    if duration is None:
        duration = 10.0 if quick else (56.0 if n_p <= 10 else 20.0)
    res, recs = closed_loop(
        [HORIZON_BASE], [f"controller.Np={n_p}", f"controller.Nc={n_c}", f"duration={duration!r}"]
    )
    samples = by_sample(recs)
    pb = samples[0][0][0]
    base = replace(pb.config, tol=1e-8, max_iter=3000)  # the baselines' own default tolerance
    cap = 10.0 if quick else 20.0  # [s] IPOPT's wall time a solve
    budget = 2.0 if quick else 8.0  # [s] per baseline and cell
    ipopt, fatrop, build_s, nlp = _baselines(pb, base, cap)
    # the peer on IPOPT's NLP; where the moves are more than one (its eigen-clip fails on a
    # third of Np = Nc = 5's instances) also unconvexified, up to Np = 10
    variants = ALL_VARIANTS if 1 < n_c and n_p <= 10 else VARIANTS
    peers = PeerTally(lambda _: (ipopt.backend.nlp, nlp), say, variants)
    cell = _CellReplay({"ours": None, "ipopt": ipopt, "fatrop": fatrop}, peers)
    mid = len(samples) // 2
    cell.block([samples[mid]])  # the first block: one sample, which sizes the subset
    rest = _subset(len(samples), cell.probe_s(), budget)
    for b in range(0, len(rest), REPLAY_BLOCK):
        cell.block([samples[i] for i in rest[b : b + REPLAY_BLOCK]])
    out: dict[str, Any] = {"Np": n_p, "Nc": n_c, "n": int(getattr(pb.solver, "n", 0))}
    out.update(_cell_summary(cell, pb, res[0], len(samples), duration))
    out.update(ipopt_cap_s=cap, ipopt_capped=int(cell.capped))
    out.update(speedup_is_lower_bound=bool(cell.capped), build_s=build_s)
    out["rms_tracking_error_mm"] = 1e3 * res[0].metrics["rms_tracking_error_m"]
    out["failures"] = int(res[0].metrics["solver_failures"])
    for name in BASELINES:
        out[f"same_optimum_{name}"] = _same_optimum(cell.gaps[name])
    out["peer"] = cell.peers.summary(cell.times["ours"])
    return out


def _cell_summary(cell: _CellReplay, pb: Any, run: Any, n_samples: int, duration: float) -> dict:
    """The cell's times: ours, the baselines', the closed loop's, and the ratios."""
    med = {k: float(np.median(v)) for k, v in cell.times.items()}
    return {
        "loop": getattr(pb.solver, "loop", None),
        "samples": n_samples,
        "replayed": len(cell.times["ours"]),
        "closed_loop_s": duration,
        "solve_ms": stats(cell.times["ours"]),
        "ipopt_ms": stats(cell.times["ipopt"]),
        "fatrop_ms": stats(cell.times["fatrop"]),
        "closed_loop_solve_ms": stats(np.asarray(run.log["solve_time"]) * 1e3),
        "speedup": med["ipopt"] / med["ours"],
        "speedup_vs_fatrop": med["fatrop"] / med["ours"],
    }


def horizon_section(
    quick: bool,
    say: Say = lambda msg: None,
    cells: Sequence[tuple[int, int]] | None = None,
    duration: float | None = None,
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
        cell = _horizon_cell(n_p, n_c, quick, duration, say)
        cell["wall_s"] = time.perf_counter() - t0
        out[f"Np={n_p},Nc={n_c}"] = cell
    return out


def _annotate_capped(ax: Any, horizon: dict, keys: list[str], nps: list[int], ys: list) -> None:
    """A capped IPOPT median is a lower bound: say so at its point."""
    for key, a, y in zip(keys, nps, ys):
        if horizon[key].get("speedup_is_lower_bound"):
            ax.annotate(
                "capped: ≥", (a, y), textcoords="offset points", xytext=(-38, 4), fontsize=7
            )


def _plot_peer(ax: Any, horizon: dict, keys: list[str], nps: list[int]) -> None:
    """The strongest peer's variants (#27) where the cells have them (a variant not built in a
    cell leaves a gap)."""
    for variant, name, style in (
        ("called", "sqpmethod + DAQP, called", "d-."),
        ("generated", "sqpmethod + DAQP, generated C", "v-"),
    ):
        pts = [
            (a, horizon[k]["peer"][variant]["ms"]["median"])
            for a, k in zip(nps, keys)
            if "ms" in horizon[k].get("peer", {}).get(variant, {})
        ]
        if pts:
            ax.plot(*zip(*pts), style, label=name, markersize=5)


def plot_horizon(horizon: dict, path: str | PathLike) -> None:
    """Solve median vs Np, one panel per Nc (1, 5, Np), ours, the two baselines and the
    strongest peer's variants, log y: the figure of the horizon section."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(11, 3.6), sharey=True)
    panels: tuple[tuple[str, Callable[[int], int]], ...] = (
        ("Nc = 1", lambda a: 1),
        ("Nc = 5", lambda a: min(5, a)),
        ("Nc = Np", lambda a: a),
    )
    for ax, (label, pick) in zip(axes, panels):
        nps = [a for a in HORIZON_NP if f"Np={a},Nc={pick(a)}" in horizon]
        keys = [f"Np={a},Nc={pick(a)}" for a in nps]
        for key, name, style in (
            ("solve_ms", "ours (condensed SQP)", "o-"),
            ("ipopt_ms", "CasADi + IPOPT", "s--"),
            ("fatrop_ms", "CasADi + fatrop", "^:"),
        ):
            ys = [horizon[k][key]["median"] for k in keys]
            ax.plot(nps, ys, style, label=name)
            if key == "ipopt_ms":
                _annotate_capped(ax, horizon, keys, nps, ys)
        _plot_peer(ax, horizon, keys, nps)
        ax.set_yscale("log")
        ax.set_xscale("log", base=2)
        ax.set_xticks(list(HORIZON_NP), [str(a) for a in HORIZON_NP])
        ax.set_xlabel("prediction horizon Np")
        ax.set_title(label)
        ax.grid(True, which="both", alpha=0.3)
    axes[0].set_ylabel("solve time, median [ms]")
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=len(labels), fontsize=8)  # off the data
    fig.suptitle(
        "paper-workspace, T = 0.5 s: the same NLP instances replayed side by side", fontsize=10
    )
    fig.tight_layout(rect=(0, 0.07, 1, 1))
    fig.savefig(path, dpi=120)
    plt.close(fig)
