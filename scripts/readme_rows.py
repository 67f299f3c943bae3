"""The README's closed-loop rows (`mjnmpc.studies.regression`): run them, or compare two runs.

    python scripts/readme_rows.py rows.json                          # at the default step
    python scripts/readme_rows.py rows-1ms.json --set plant.timestep=0.001
    python scripts/readme_rows.py --compare before.json after.json

``--compare`` prints, per row, IDENTICAL or each metric that differs (with the difference), and
the solve-time medians side by side; it exits 1 if an accuracy metric moved by more than
``--tol`` (default 1e-4 m = 0.1 mm, the README's "unchanged"), a count or a time changed, or a
row is in one file only, so a structural change can be checked against the rows before it.
"""

from __future__ import annotations

import argparse
import json
import sys

from mjnmpc.studies.regression import compare_rows, run_rows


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
        before, after = (json.load(open(f))["rows"] for f in args.compare)
        moved = compare_rows(before, after, args.tol, say=print)
        print(f"{len(moved)} rows or metrics moved beyond the tolerance ({args.tol:g} m)")
        for line in moved[:10]:
            print("  " + line)
        return 1 if moved else 0
    if not args.out:
        ap.error("give the JSON to write, or --compare BEFORE AFTER")
    rows = run_rows(args.sets, say=lambda s: print(s, flush=True))
    with open(args.out, "w") as fh:
        json.dump({"set": args.sets, "rows": rows}, fh, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
