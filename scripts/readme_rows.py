"""The README's closed-loop rows, the regression suite of record: run them, or compare two runs.

    python scripts/readme_rows.py rows.json                          # at the default step
    python scripts/readme_rows.py rows-1ms.json --set plant.timestep=0.001
    python scripts/readme_rows.py --compare before.json after.json

Each row is ``mjnmpc run NAME [--set ...]`` (the closed-loop table, its R = 0 rows, and the rows
of ``mjnmpc compare paper-workspace paper-on-path``); the JSON keeps every metric the README
prints, at full precision. ``--compare`` prints, per row, IDENTICAL or each metric that differs
(with the difference), and the solve-time medians side by side; it exits 1 if an accuracy
metric moved by more than ``--tol`` (default 1e-4 m = 0.1 mm, the README's "unchanged"), a
count or a time changed, or a row is in one file only, so a structural change can be checked
against the rows before it.
"""

from __future__ import annotations

import argparse
import json
import math
import sys

ROWS = [
    ("free", []),
    ("paper-workspace", []),
    ("paper-workspace", ["controller.min_clearance=0.01"]),
    ("paper-on-path", []),
    ("paper-workspace", ["controller.R=0"]),
    ("paper-on-path", ["controller.R=0"]),
    ("circle", []),
    ("spline", []),
    ("trajectory", []),
    ("arm7-workcell", []),
    ("arm7-workcell", ["controller.R=0"]),
    ("workcell", []),
    ("paper-fuzzy", []),
]
for _scenario in ("paper-workspace", "paper-on-path"):  # mjnmpc compare's three settings
    ROWS += [
        (_scenario, ['controller.kind="fixed"', "controller.R=0.8"]),
        (_scenario, ['controller.kind="fixed"', "controller.R=1.3"]),
        (_scenario, ['controller.kind="fuzzy"']),
    ]
ACCURACY = (
    "rms_tracking_error_m",
    "max_tracking_error_m",
    "rms_tracking_error_away_m",
    "rms_tracking_error_near_m",
    "min_clearance_m",
)  # [m]
OTHER = ("min_clearance_time_s", "collisions", "contact_time_s", "solver_failures")


def run(out: str, extra: list[str]) -> None:
    from mjnmpc.api import load_scenario
    from mjnmpc.sim.loop import simulate

    rows = {}
    for name, sets in ROWS:
        m = simulate(load_scenario(name, sets + extra)).metrics
        key = " ".join([name, *sets])
        rows[key] = {x: m[x] for x in (*ACCURACY, *OTHER, "realtime_factor")}
        rows[key]["solve_ms"] = m["solve_time_ms"]
        r = rows[key]
        clear = "-" if r["min_clearance_m"] is None else f"{r['min_clearance_m'] * 1e3:.2f}"
        print(
            f"{key:<60} rms {r['rms_tracking_error_m'] * 1e3:8.3f} mm  max "
            f"{r['max_tracking_error_m'] * 1e3:8.2f} mm  clearance {clear} mm  contacts "
            f"{r['collisions']} ({r['contact_time_s']:.2f} s)  RT {r['realtime_factor']:.0f}",
            flush=True,
        )
    with open(out, "w") as fh:
        json.dump({"set": extra, "rows": rows}, fh, indent=1)


def _same(a, b) -> bool:
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    return a == b


def compare(before: str, after: str, tol: float) -> int:
    """Print the differences; 1 if an accuracy metric moved by more than ``tol``, a count or
    a time changed (contact steps, failures, when the minimum clearance occurs: to 1 ms), or
    a row is in only one of the files."""
    a, b = (json.load(open(f))["rows"] for f in (before, after))
    worst, moved = 0.0, []
    for key in [*a, *(k for k in b if k not in a)]:
        ra, rb = a.get(key), b.get(key)
        if ra is None or rb is None:
            print(f"{key:<60} only in {before if rb is None else after}")
            moved.append(key)
            continue
        diffs = []
        for x in (*ACCURACY, *OTHER):
            u, v = ra[x], rb[x]
            if _same(u, v):
                continue
            if isinstance(u, (int, float)) and isinstance(v, (int, float)):
                diffs.append(f"{x} {u:.6g} -> {v:.6g} ({v - u:+.1e})")
                if x in ACCURACY:
                    worst = max(worst, abs(v - u))
                elif abs(v - u) > (1e-3 if x.endswith("_s") else 0):
                    moved.append(f"{key}: {x}")
            else:
                diffs.append(f"{x} {u} -> {v}")
                moved.append(f"{key}: {x}")
        times = f"solve {ra['solve_ms']['median']:.3f} -> {rb['solve_ms']['median']:.3f} ms"
        print(f"{key:<60} {times}  " + ("IDENTICAL" if not diffs else "; ".join(diffs)))
    print(f"largest change of an accuracy metric: {worst:.2e} m (tolerance {tol:g} m)")
    if moved:
        print(f"counts, times or rows that changed: {len(moved)} ({moved[0]}, ...)")
    return 0 if worst <= tol and not moved else 1


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out", nargs="?", help="the JSON to write")
    ap.add_argument(
        "--set",
        dest="sets",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="an override for every row (repeatable)",
    )
    ap.add_argument("--compare", nargs=2, metavar=("BEFORE", "AFTER"))
    ap.add_argument("--tol", type=float, default=1e-4, help="[m] (default 1e-4)")
    args = ap.parse_args()
    if args.compare:
        return compare(*args.compare, args.tol)
    if not args.out:
        ap.error("give the JSON to write, or --compare BEFORE AFTER")
    run(args.out, args.sets)
    return 0


if __name__ == "__main__":
    sys.exit(main())
