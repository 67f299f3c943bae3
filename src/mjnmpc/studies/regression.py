"""The README's closed-loop rows, the regression suite of record: each row is ``mjnmpc run NAME
[--set ...]`` (the closed-loop table, its R = 0 rows, and the rows of ``mjnmpc compare
paper-workspace paper-on-path``), run to full precision, and compared with a recorded set.

`run_rows` runs them, `compare_rows` diffs two sets: it fails when an accuracy metric moves by
more than the tolerance (0.1 mm, the README's "unchanged"), a count or a time changes, or a row
is in one set only. ``scripts/readme_rows.py`` is its command line; ``tests/test_readme_rows.py``
holds every row against ``tests/data/readme_rows.json``.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

__all__ = ["ROWS", "ACCURACY", "COUNTS", "row_key", "run_row", "run_rows", "compare_rows"]

ROWS: list[tuple[str, tuple[str, ...]]] = [
    ("free", ()),
    ("paper-workspace", ()),
    ("paper-workspace", ("controller.min_clearance=0.01",)),
    ("paper-on-path", ()),
    ("paper-workspace", ("controller.R=0",)),
    ("paper-on-path", ("controller.R=0",)),
    ("circle", ()),
    ("spline", ()),
    ("trajectory", ()),
    ("arm7-workcell", ()),
    ("arm7-workcell", ("controller.R=0",)),
    ("workcell", ()),
    ("paper-fuzzy", ()),
]
for _scenario in ("paper-workspace", "paper-on-path"):  # mjnmpc compare's three settings
    ROWS += [
        (_scenario, ('controller.kind="fixed"', "controller.R=0.8")),
        (_scenario, ('controller.kind="fixed"', "controller.R=1.3")),
        (_scenario, ('controller.kind="fuzzy"',)),
    ]
ACCURACY = (
    "rms_tracking_error_m",
    "max_tracking_error_m",
    "rms_tracking_error_away_m",
    "rms_tracking_error_near_m",
    "min_clearance_m",
)  # [m]
COUNTS = ("min_clearance_time_s", "collisions", "contact_time_s", "solver_failures")


def row_key(name: str, sets: Sequence[str]) -> str:
    """The row's name in the recorded set: the scenario and its overrides."""
    return " ".join([name, *sets])


def run_row(name: str, sets: Sequence[str], extra: Sequence[str] = ()) -> dict[str, Any]:
    """One row's metrics at full precision (what the README prints of them, and the solve
    times), as ``mjnmpc run NAME --set ...`` computes them."""
    from mjnmpc.api import load_scenario, run

    m = run(load_scenario(name, [*sets, *extra])).metrics
    row = {x: m[x] for x in (*ACCURACY, *COUNTS, "realtime_factor")}
    row["solve_ms"] = dict(m["solve_time_ms"])
    return row


def run_rows(
    extra: Sequence[str] = (), say: Callable[[str], None] | None = None
) -> dict[str, dict[str, Any]]:
    """Every row of `ROWS` (``extra`` overrides applied to each), keyed by `row_key`."""
    rows = {}
    for name, sets in ROWS:
        key = row_key(name, sets)
        rows[key] = r = run_row(name, sets, extra)
        if say is not None:
            clear = "-" if r["min_clearance_m"] is None else f"{r['min_clearance_m'] * 1e3:.2f}"
            say(
                f"{key:<60} rms {r['rms_tracking_error_m'] * 1e3:8.3f} mm  max "
                f"{r['max_tracking_error_m'] * 1e3:8.2f} mm  clearance {clear} mm  contacts "
                f"{r['collisions']} ({r['contact_time_s']:.2f} s)  RT {r['realtime_factor']:.0f}"
            )
    return rows


def _same(a: Any, b: Any) -> bool:
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    return bool(a == b)


def compare_rows(
    before: dict[str, dict[str, Any]],
    after: dict[str, dict[str, Any]],
    tol: float = 1e-4,
    say: Callable[[str], None] | None = None,
) -> list[str]:
    """What moved between two sets of rows: an accuracy metric by more than ``tol`` [m], a count
    or a time (contact steps, failures; when the minimum clearance occurs, to 1 ms), or a row in
    one set only. Empty when they agree. ``say`` gets one line per row."""
    moved: list[str] = []
    for key in [*before, *(k for k in after if k not in before)]:
        ra, rb = before.get(key), after.get(key)
        if ra is None or rb is None:
            moved.append(f"{key}: only in {'before' if rb is None else 'after'}")
            continue
        diffs = []
        for x in (*ACCURACY, *COUNTS):
            u, v = ra[x], rb[x]
            if _same(u, v):
                continue
            if isinstance(u, (int, float)) and isinstance(v, (int, float)):
                diffs.append(f"{x} {u:.6g} -> {v:.6g} ({v - u:+.1e})")
                limit = tol if x in ACCURACY else (1e-3 if x.endswith("_s") else 0)
                if abs(v - u) > limit:
                    moved.append(f"{key}: {x} {u:.6g} -> {v:.6g}")
            else:
                diffs.append(f"{x} {u} -> {v}")
                moved.append(f"{key}: {x} {u} -> {v}")
        if say is not None:
            # the recorded rows (tests/data/readme_rows.json) carry no times
            ta, tb = (r.get("solve_ms", {}).get("median") for r in (ra, rb))
            times = "" if ta is None or tb is None else f"solve {ta:.3f} -> {tb:.3f} ms  "
            say(f"{key:<60} {times}" + ("IDENTICAL" if not diffs else "; ".join(diffs)))
    return moved
