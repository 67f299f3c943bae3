"""The bundled evidence cases side by side (#17): the paper's tuner, the predictive tuner and
fixed weights, with and without the 1 cm hard clearance, on paper-workspace and paper-on-path.

    python scripts/evidence_bundled.py [--out docs/evidence-bundled.json]

At the 1 ms plant step of the #17 evidence (the sweeps pin it too): runs that touch an obstacle
depend on the step (README, "The physics timestep").

Prints a Markdown table (errors in mm; "away" / "near": every link farther / closer than the
0.2 m boundary, params.FUZZY_BOUNDARY; min clearance over the run and when it occurs).
"""

from __future__ import annotations

import argparse
import json
import sys

from mjnmpc.scenario.load import load_scenario
from mjnmpc.sim.loop import simulate

TUNER = (
    'controller.kind="mjnmpc.control.controllers.predictive_fuzzy:PredictiveFuzzyNmpcController"'
)
SETTINGS = (
    ("fixed R=0.8", ['controller.kind="fixed"', "controller.R=0.8"]),
    ("fixed R=1.3", ['controller.kind="fixed"', "controller.R=1.3"]),
    ("paper fuzzy (Table V)", ['controller.kind="fuzzy"']),
    (
        "fixed R=0 +1cm",
        ['controller.kind="fixed"', "controller.R=0.0", "controller.min_clearance=0.01"],
    ),
    (
        "fixed R=0.4 +1cm",
        ['controller.kind="fixed"', "controller.R=0.4", "controller.min_clearance=0.01"],
    ),
    (
        "fixed R=0.8 +1cm",
        ['controller.kind="fixed"', "controller.R=0.8", "controller.min_clearance=0.01"],
    ),
    ("predictive tuner (+1cm)", [TUNER]),
)
SCENARIOS = ("paper-workspace", "paper-on-path")
STEP = ["plant.timestep=0.001"]  # the step #17's evidence (and its sweeps) were run at


def mm(x):
    return "–" if x is None else f"{x * 1e3:.1f}"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=None, help="also write the rows as JSON here")
    args = ap.parse_args(argv)
    rows = []
    for name in SCENARIOS:
        for label, sets in SETTINGS:
            m = simulate(load_scenario(name, sets + STEP)).metrics
            rows.append(
                {
                    "scenario": name,
                    "setting": label,
                    **{
                        k: m.get(k)
                        for k in (
                            "rms_tracking_error_m",
                            "max_tracking_error_m",
                            "rms_tracking_error_away_m",
                            "rms_tracking_error_near_m",
                            "min_clearance_m",
                            "min_clearance_time_s",
                            "collisions",
                            "solver_failures",
                            "status",
                        )
                    },
                }
            )
            print(f"{name} {label}: done", file=sys.stderr, flush=True)
    print(
        "| scenario | setting | RMS | max | RMS away | RMS near | min clearance | at t | contact steps | solver failures |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        t = r["min_clearance_time_s"]
        print(
            f"| {r['scenario']} | {r['setting']} | {mm(r['rms_tracking_error_m'])} | "
            f"{mm(r['max_tracking_error_m'])} | {mm(r['rms_tracking_error_away_m'])} | "
            f"{mm(r['rms_tracking_error_near_m'])} | {mm(r['min_clearance_m'])} | "
            f"{'–' if t is None else f'{t:.1f} s'} | {r['collisions']:,} | {r['solver_failures']} |".replace(
                ",", " "
            )
        )
    if args.out:
        with open(args.out, "w") as fh:
            json.dump(rows, fh, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
