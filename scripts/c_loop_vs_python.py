"""The C SQP loop against the Python loop and IPOPT on one closed loop's own NLP instances (#15
item 5): a closed loop of SCENARIO with SETS records its NLPs, then every EVERY-th instance is
solved by our solver with the loop in C, the same solver with the Python loop, and IPOPT (tol
1e-8, max_iter 3000), in blocks of 16, from the loop's warm starts. Prints the medians [ms].

    python scripts/c_loop_vs_python.py controller.Nc=5 paper-workspace 1
"""

import json
import sys
from dataclasses import replace

import numpy as np

from mjnmpc.control.solver import NmpcProblem
from mjnmpc.studies.bench.replay import closed_loop

sets = sys.argv[1].split(",") if len(sys.argv) > 1 else ["controller.Nc=5"]
scen = sys.argv[2] if len(sys.argv) > 2 else "paper-workspace"
every = int(sys.argv[3]) if len(sys.argv) > 3 else 4
res, recs = closed_loop([scen], sets)
rec = recs[0]
print(
    "samples",
    len(rec),
    "loop",
    rec[0][1].solver.loop,
    "n",
    rec[0][1].solver.n,
    "rms mm",
    1e3 * res[0].metrics["rms_tracking_error_m"],
    "fail",
    res[0].metrics["solver_failures"],
)
pb = rec[0][1]
ip = NmpcProblem(
    pb.model, replace(pb.config, solver="ipopt", tol=1e-8, max_iter=3000), pb.n_obstacles
)
T = {"c": [], "python": [], "ipopt": []}
gap = []
items = rec[::every]
for b in range(0, len(items), 16):
    blk = items[b : b + 16]
    for mode in ("c", "python"):
        pb.solver.loop = mode
        for _, _pbx, p, u0, _sol in blk:
            r = pb.solve(p, u0)
            T[mode].append(r.solve_time)
            if mode == "c":
                cc = r.cost
    for _, _pbx, p, u0, _sol in blk:
        r = ip.solve(p, u0)
        T["ipopt"].append(r.solve_time)
pb.solver.loop = "c"
med = {k: 1e3 * np.median(v) for k, v in T.items()}
print(
    json.dumps({k: round(v, 4) for k, v in med.items()}),
    "n",
    len(T["c"]),
    "C/py speedup %.2f" % (med["python"] / med["c"]),
    "ipopt/C %.0f" % (med["ipopt"] / med["c"]),
    "ipopt/py %.0f" % (med["ipopt"] / med["python"]),
)
