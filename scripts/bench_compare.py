"""The paper configuration of `mjnmpc bench` (closed loop, then both solvers replayed side by side
on the recorded instances, IPOPT on every 2nd sample) as one JSON line, for comparing two
checkouts in one session: run it alternately with each checkout's ``src`` first on the path and
its own compile cache, e.g.

    for i in 1 2 3; do
      PYTHONPATH=/tmp/old/src MJNMPC_CACHE=/tmp/cache-old python scripts/bench_compare.py
      python scripts/bench_compare.py
    done

and compare the medians (``replay_median_ms``, ``solve_median_ms``) of the runs of each.
"""

import json

import mjnmpc
from mjnmpc.studies.bench.replay import closed_loop, solver_section
from mjnmpc.studies.bench.suite import PAPER

if __name__ == "__main__":
    res, recs = closed_loop(PAPER, [])
    s = solver_section(res, recs, 2)
    print(
        json.dumps(
            {
                "src": mjnmpc.__file__,
                "solve_median_ms": s["solve_ms"]["median"],
                "replay_median_ms": s["replay_ms"]["median"],
                "ipopt_median_ms": s["ipopt_ms"]["median"],
                "speedup": s["speedup"],
                "rms_mm": s["rms_tracking_error_mm"],
            }
        )
    )
