"""Where a paper solve's time goes: the closed loop's own NLP instances (paper-workspace), each
solved by the compiled C loop, against the compiled evaluations that loop calls, each timed alone
(best of 7): ``eval`` (f, its gradient, the condensed exact Hessian and its Newton step), which
the loop calls once at the start and once at each full step's trial point (the trial's eval is
the next iteration's), and ``fg`` (f and the violation), which it calls only when backtracking.
Timed alone, a call includes a ctypes call's overhead (a few us) that the C loop's calls do not
pay, so the share is an upper bound.

Run: ``MUJOCO_GL=egl python scripts/solve_phases.py``.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np

from mjnmpc.scenario.load import load_scenario
from mjnmpc.sim.loop import simulate
from mjnmpc.studies.bench.replay import recording


def best_of(f: Callable[[], object], reps: int = 7) -> float:
    """The least wall time of ``reps`` calls of ``f`` [s]."""
    best = np.inf
    for _ in range(reps):
        t = time.perf_counter()
        f()
        best = min(best, time.perf_counter() - t)
    return best


def main() -> None:
    with recording() as (rec, done):
        simulate(load_scenario("paper-workspace"), progress=done)
    solver = rec[0][1].solver
    assert solver.loop == "c", "the paper's shape runs its loop in C"
    ev, fg = solver._calls["eval"][0][1], solver._calls["fg"][0][1]
    rows = []
    for _, _, p, u0, _ in rec:
        u = np.asarray(u0, float).ravel()
        r = solver.solve(u, p)
        t_solve = best_of(lambda u=u, p=p: solver.solve(u, p))
        solver._call("eval", u, p)  # the parameters set for the lone calls
        rows.append((t_solve, best_of(ev), best_of(fg), r.iterations))
    t, t_ev, t_fg, iters = (np.array(c, float) for c in zip(*rows))
    # one eval per iteration: the first at the start, the others at the full steps' trial
    # points (fg only where a step is cut back, which adds to the rest)
    share_ev = iters * t_ev / t
    print(
        f"{len(rec)} instances; medians: C solve {1e6 * np.median(t):.1f} us, "
        f"{np.median(iters):.0f} iterations, eval {1e6 * np.median(t_ev):.1f} us alone, "
        f"fg {1e6 * np.median(t_fg):.1f} us alone"
    )
    print(
        f"share of the solve (an upper bound): the evals {100 * np.median(share_ev):.0f} %, "
        f"the rest {100 * np.median(1 - share_ev):.0f} %"
    )


if __name__ == "__main__":
    main()
