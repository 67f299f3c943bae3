"""How near our solves end to the optimum, against a tol-1e-10 solve of our own and the bench's
strongest peer (CasADi's sqpmethod + DAQP, `mjnmpc.studies.bench.peer`), on a closed loop's
recorded NLP instances.

    python scripts/same_optimum.py                                   # the bench's paper section
    python scripts/same_optimum.py paper-workspace --set controller.Nc=5
    python scripts/same_optimum.py --set controller.final_step=false  # the solver's stop before

Each instance (the loop's parameters and warm start) is solved by the loop's own solver, by the
same problem at tol 1e-10 (200 iterations) and by the peer's ``--variant`` (``generated``: its
whole solver compiled, minutes of gcc on a cache miss; ``called``: its loop in CasADi's VM).
Prints the relative cost gaps (every cost under our predictor) and the share of instances where
the peer's cost is within 1e-6 (relative) of ours: the bench's "same optimum".
"""

from __future__ import annotations

import argparse

import numpy as np

from mjnmpc.control.backends.condensed import CondensedSqp
from mjnmpc.studies.bench.peer import SAME_OPTIMUM, PeerTally
from mjnmpc.studies.bench.replay import REPLAY_BLOCK, by_sample, closed_loop


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenarios", nargs="*", default=["paper-workspace", "paper-on-path"])
    ap.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--variant", choices=("generated", "called"), default="generated")
    args = ap.parse_args()
    _, records = closed_loop(args.scenarios, args.sets)
    # the peer as the bench runs it: blocks of samples, as many obstacles as occupy a slot
    tally = PeerTally(lambda pb: (pb.shape.flat()[0], pb.shape), print, variants=(args.variant,))
    fine: dict[int, CondensedSqp] = {}
    to_best = []
    samples = by_sample(records)
    for b in range(0, len(samples), REPLAY_BLOCK):
        block = samples[b : b + REPLAY_BLOCK]
        mine = [[pb.solve(p, u0) for pb, p, u0, _ in solves] for solves in block]
        tally.block(block, [[(s.found, s.cost) for s in sols] for sols in mine])
        for solves, sols in zip(block, mine):
            for (pb, p, u0, _), sol in zip(solves, sols):
                key = id(pb.solver)
                if key not in fine:
                    fine[key] = CondensedSqp(pb.solver.build.nlp, tol=1e-10, max_iter=200)
                ref = fine[key].solve(np.asarray(u0, dtype=float).ravel(), p)
                best = float(pb.predict(ref.x.reshape(pb.config.Nc, -1), p)[2])
                to_best.append((sol.cost - best) / abs(best))
    gap = np.asarray(tally.gaps[args.variant])  # the peer's cost against ours, relative
    q = np.quantile(to_best, [0.5, 0.99, 1.0])
    print(
        f"{len(to_best)} instances ({', '.join(args.scenarios)}; "
        f"{' '.join(args.sets) or 'defaults'})"
    )
    print(f"ours against our tol-1e-10 solve: median {q[0]:.2e}, p99 {q[1]:.2e}, max {q[2]:.2e}")
    print(
        f"the {args.variant} peer at our optimum (within {SAME_OPTIMUM:g}): "
        f"{np.mean(np.abs(gap) <= SAME_OPTIMUM):.1%}; lower than ours: "
        f"{np.mean(gap < -SAME_OPTIMUM):.1%}; higher: {np.mean(gap > SAME_OPTIMUM):.1%} "
        f"(raised: {np.mean(tally.errors[args.variant]):.1%})"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
