"""The solver sections of ``mjnmpc bench`` (paper, paper_fuzzy, extended, arm7): a closed loop
records every NLP it solves, then the solvers replay exactly those instances side by side.

How the comparison is made: the closed loop runs with the project's solver and every NLP it
solves is recorded (parameters and warm start). Then the solvers solve exactly those instances
from the same warm starts, side by side in blocks of samples: ours (the loop's own problem
object), then IPOPT (CasADi defaults, exact Hessian, the flat SX NLP with the dynamics inlined),
then the strongest peer on IPOPT's NLP (`mjnmpc.studies.bench.peer`: CasADi's sqpmethod with
DAQP, called and generated to C; ``peer``). The speedup is the ratio of IPOPT's median to ours
(``peer.<variant>.speedup`` the peer's). The closed-loop solve times are reported too
(``solve_ms``: the acceptance figures), and their ratio to IPOPT's replayed times
(``speedup_vs_closed_loop_times``), which is lower: inside the loop MuJoCo's steps evict the
solver's code and data from the caches between samples. Per-sample times for the fuzzy
controller are the sum over its inner solves, for both.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from mjnmpc.studies.bench.peer import VARIANTS, PeerTally
from mjnmpc.studies.bench.timing import stats

__all__ = ["closed_loop", "recording", "solver_section", "peer_replay", "stats", "REPLAY_BLOCK"]

Say = Callable[[str], None]


def _quiet(msg: str) -> None:
    """No progress messages."""


REPLAY_BLOCK = 16  # samples per block: ours solves a block, then IPOPT, then the peer


@contextlib.contextmanager
def recording() -> Iterator[tuple[list, Any]]:
    """Record every NmpcProblem.solve through its hook: (sample index, problem, p, u_init,
    solution). The sample index counts the loop's samples (`sample_done` after each)."""
    from mjnmpc.control.solver import NmpcProblem

    rec: list = []
    sample = {"k": 0}

    def hook(problem: Any, p: np.ndarray, u_init: Any, sol: Any) -> None:
        rec.append((sample["k"], problem, np.array(p), np.array(u_init), sol))

    def sample_done(t: float, duration: float) -> None:
        sample["k"] += 1

    NmpcProblem.solve_hooks.append(hook)
    try:
        yield rec, sample_done
    finally:
        NmpcProblem.solve_hooks.remove(hook)


def closed_loop(
    names: Sequence[Any], sets: Sequence[str] = (), controller: str | None = None
) -> tuple[list, list]:
    """The closed loops of the scenarios ``names`` (bundled names or files, with the overrides
    ``sets``; ``controller`` sets ``controller.kind``; or parsed `Scenario` objects, run as
    they are): their results and, per scenario, the recorded solves."""
    from mjnmpc.scenario.load import load_scenario
    from mjnmpc.sim.loop import simulate

    results, records = [], []
    for name in names:
        over = list(sets) + ([f'controller.kind="{controller}"'] if controller else [])
        scenario = load_scenario(name, over) if isinstance(name, (str, Path)) else name
        with recording() as (rec, sample_done):
            results.append(simulate(scenario, progress=sample_done))
        records.append(rec)
    return results, records


def by_sample(records: Sequence[list], every: int = 1) -> list[list]:
    """The recorded solves grouped by sample, every ``every``-th sample of each record:
    ``[[(problem, p, u_init, solution), ...], ...]``."""
    samples = []
    for rec in records:
        groups: dict[int, list] = {}
        for item in rec:
            groups.setdefault(item[0], []).append(item[1:])
        samples += [groups[k] for k in sorted(groups)[::every]]
    return samples


def _ipopt_for(ipopt: dict, pb: Any) -> Any:
    """IPOPT's problem for the recorded problem ``pb`` (built at its first instance, kept in
    ``ipopt``): CasADi's defaults, tol 1e-8, max_iter 3000, on the flat SX NLP."""
    from dataclasses import replace

    from mjnmpc.control.solver import NmpcProblem

    key = (pb.config, pb.n_obstacles)
    if key not in ipopt:
        cfg = replace(pb.config, solver="ipopt", tol=1e-8, max_iter=3000)
        ipopt[key] = NmpcProblem(pb.model, cfg, pb.n_obstacles)
    return ipopt[key]


def _replay(
    records: Sequence[list],
    every: int = 1,
    say: Say = _quiet,
    variants: Sequence[str] = VARIANTS,
) -> tuple[dict, PeerTally]:
    """The solvers on the recorded NLP instances, side by side: blocks of samples, each solved
    first by our solver (the problem object of the loop, same warm start), then by IPOPT
    (CasADi defaults, exact Hessian, the flat SX NLP), then by the peer's variants on IPOPT's
    NLP (`mjnmpc.studies.bench.peer`), so all meet the same instances under the same
    conditions. Per-sample times [ms] are sums over a sample's solves."""
    ipopt: dict = {}
    peers = PeerTally(
        lambda pb: (_ipopt_for(ipopt, pb).nlp, _ipopt_for(ipopt, pb).shape), say, variants
    )
    out: dict[str, list[float]] = {
        k: [] for k in ("ours", "ipopt", "ours_nlp", "ipopt_nlp", "gaps", "du", "loop_du")
    }
    samples = by_sample(records, every)
    for b in range(0, len(samples), REPLAY_BLOCK):
        block = samples[b : b + REPLAY_BLOCK]
        mine = [[pb.solve(p, u0) for pb, p, u0, _ in solves] for solves in block]
        for solves, sols in zip(block, mine):
            t_o = t_i = 0.0
            for (pb, p, u0, loop_sol), sol in zip(solves, sols):
                ref = _ipopt_for(ipopt, pb).solve(p, u0)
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
        peers.block(block, [[(s.found, s.cost) for s in sols] for sols in mine])
    return out, peers


def peer_replay(records: Sequence[list], every: int = 1, say: Say = _quiet, **tally: Any) -> dict:
    """Ours and the peer only (no IPOPT) on the recorded instances, side by side in blocks:
    ``{"replay_ms": ours, "called": ..., "generated": ...}`` (`PeerTally.summary`); the peer's
    NLP is the one IPOPT would solve (`NmpcNlp.flat` of the recorded problem's shape: the
    baselines' tolerances do not enter it)."""
    peers = PeerTally(lambda pb: (pb.shape.flat()[0], pb.shape), say, **tally)
    ours: list[float] = []
    samples = by_sample(records, every)
    for b in range(0, len(samples), REPLAY_BLOCK):
        block = samples[b : b + REPLAY_BLOCK]
        mine = [[pb.solve(p, u0) for pb, p, u0, _ in solves] for solves in block]
        ours += [1e3 * sum(s.solve_time for s in sols) for sols in mine]
        peers.block(block, [[(s.found, s.cost) for s in sols] for sols in mine])
    return {"replay_ms": stats(ours), **peers.summary(ours)}


def _same_optimum(gaps: list[float], du: list[float]) -> dict:
    """Our optimum against IPOPT's: the share of instances within 1e-5 (relative cost)."""
    nan = float("nan")
    return {
        "instances": len(gaps),
        "share_within_1e-5": float(np.mean(np.abs(gaps) <= 1e-5)) if gaps else nan,
        "median_rel_cost_gap": float(np.median(gaps)) if gaps else nan,
        "max_rel_cost_gap": float(np.max(gaps)) if gaps else nan,
        "max_du_V": float(np.max(du)) if du else nan,
    }


def solver_section(
    results: Sequence[Any],
    records: Sequence[list],
    ipopt_every: int,
    say: Say = _quiet,
    peer_variants: Sequence[str] = VARIANTS,
) -> dict:
    """One solver section: the closed loops' own solve times and outcome, and the replay of
    every ``ipopt_every``-th sample side by side (module doc); the peer's ``peer_variants``."""
    ours = np.concatenate([r.log["solve_time"] for r in results]) * 1e3
    iters = np.concatenate([r.log["iterations"] for r in results])
    rp, peers = _replay(records, ipopt_every, say, peer_variants)
    return {
        "solve_ms": stats(ours),
        "iterations": {"median": float(np.median(iters)), "max": int(iters.max())},
        # the same instances replayed side by side: our solver, then IPOPT
        "replay_ms": stats(rp["ours"]),
        "ipopt_ms": stats(rp["ipopt"]),
        "speedup": float(np.median(rp["ipopt"]) / np.median(rp["ours"])),
        # conservative: our closed-loop times (caches cold after MuJoCo's steps) against
        # IPOPT's replayed ones
        "speedup_vs_closed_loop_times": float(np.median(rp["ipopt"]) / np.median(ours)),
        "replay_reproduces_loop_max_du_V": float(np.max(rp["loop_du"])),
        "same_optimum": _same_optimum(rp["gaps"], rp["du"]),
        # every NLP solve on its own (the fuzzy controller makes several per sample)
        "per_nlp_solve": {
            "ours_ms": stats(rp["ours_nlp"]),
            "ipopt_ms": stats(rp["ipopt_nlp"]),
            "speedup": float(np.median(rp["ipopt_nlp"]) / np.median(rp["ours_nlp"])),
        },
        "failures": int(sum(r.metrics["solver_failures"] for r in results)),
        "collisions": int(sum(r.metrics["collisions"] for r in results)),
        "rms_tracking_error_mm": [1e3 * r.metrics["rms_tracking_error_m"] for r in results],
        # the strongest peer, sqpmethod + DAQP called and generated, on IPOPT's NLP (#27)
        "peer": peers.summary(rp["ours"]),
    }
