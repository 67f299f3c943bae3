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
from mjnmpc.control.problem import split_parameters
from mjnmpc.scenario.load import load_scenario
from mjnmpc.sim.loop import simulate
from mjnmpc.studies.bench.peer import SAME_OPTIMUM, PeerTally
from mjnmpc.studies.bench.replay import recording


def _occupied(pb, p) -> int:
    if not pb.shape.n_obstacles:
        return 0
    return int((split_parameters(np.asarray(p, dtype=float), pb.shape.sizes)["obs_r"] > 0).sum())


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenarios", nargs="*", default=["paper-workspace", "paper-on-path"])
    ap.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--variant", choices=("generated", "called"), default="generated")
    args = ap.parse_args()
    records = []
    for name in args.scenarios:
        with recording() as (rec, done):
            simulate(load_scenario(name, args.sets), progress=done)
        records += rec
    tally = PeerTally(lambda pb: (pb.shape.flat()[0], pb.shape), print, variants=(args.variant,))
    fine: dict[int, CondensedSqp] = {}
    ours, best, peer, errors = [], [], [], []
    for _, pb, p, u0, _ in records:
        key = id(pb.solver)
        if key not in fine:
            fine[key] = CondensedSqp(pb.solver.build.nlp, tol=1e-10, max_iter=200)
        mine = pb.solve(p, u0)
        ref = fine[key].solve(np.asarray(u0, dtype=float).ravel(), p)
        tally.k[id(pb)] = max(tally.k.get(id(pb), 0), _occupied(pb, p))
        peers, p_peer = tally._peers(pb, p, tally.k[id(pb)])
        r = peers[args.variant].solve(u0, p_peer)
        cost = [float(pb.predict(x.reshape(pb.config.Nc, -1), p)[2]) for x in (mine.u, ref.x, r.x)]
        ours.append(cost[0])
        best.append(cost[1])
        peer.append(cost[2])
        errors.append(r.error)
    ours_a, best_a, peer_a = (np.asarray(a) for a in (ours, best, peer))
    to_best = (ours_a - best_a) / np.abs(best_a)
    gap = (peer_a - ours_a) / np.abs(ours_a)
    q = np.quantile(to_best, [0.5, 0.99, 1.0])
    print(
        f"{len(ours)} instances ({', '.join(args.scenarios)}; {' '.join(args.sets) or 'defaults'})"
    )
    print(f"ours against our tol-1e-10 solve: median {q[0]:.2e}, p99 {q[1]:.2e}, max {q[2]:.2e}")
    print(
        f"the {args.variant} peer at our optimum (within {SAME_OPTIMUM:g}): "
        f"{np.mean(np.abs(gap) <= SAME_OPTIMUM):.1%}; lower than ours: "
        f"{np.mean(gap < -SAME_OPTIMUM):.1%}; higher: {np.mean(gap > SAME_OPTIMUM):.1%} "
        f"(raised: {np.mean(errors):.1%})"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
