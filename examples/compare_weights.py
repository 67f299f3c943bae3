"""Fixed obstacle weights vs fuzzy weights on one scenario, one row each (like ``mjnmpc compare``).

Each row is the same scenario with one change (`mjnmpc.override`), run with `mjnmpc.run`.

Usage::

    python examples/compare_weights.py [SCENARIO] [--duration S]   # default paper-workspace
"""

from __future__ import annotations

import argparse

import mjnmpc

SETTINGS = {  # label -> the scenario fields it changes
    "fixed, R = 0": {"controller.kind": "fixed", "controller.R": 0.0},
    "fixed, R = 0.8": {"controller.kind": "fixed", "controller.R": 0.8},
    "fixed, R = 1.3": {"controller.kind": "fixed", "controller.R": 1.3},
    "fuzzy Q and R": {"controller.kind": "fuzzy"},
}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description="Fixed vs fuzzy NMPC weights on one scenario.")
    parser.add_argument(
        "scenario",
        nargs="?",
        default="paper-workspace",
        help="a bundled name or a .toml file (default paper-workspace)",
    )
    parser.add_argument("--duration", type=float, help="shorten the run [s]")
    args = parser.parse_args(argv)
    base = mjnmpc.load_scenario(
        args.scenario, {"duration": args.duration} if args.duration else None
    )

    print(f"{base.name}, {base.duration:g} s")
    print(f"{'setting':<16} {'rms mm':>8} {'max mm':>8} {'min clear mm':>12} {'collisions':>10}")
    for label, change in SETTINGS.items():
        m = mjnmpc.run(mjnmpc.override(base, change)).metrics
        clear = "-" if m.min_clearance_m is None else f"{m.min_clearance_m * 1e3:.1f}"
        print(
            f"{label:<16} {m.rms_tracking_error_m * 1e3:>8.1f} "
            f"{m.max_tracking_error_m * 1e3:>8.1f} {clear:>12} {m.collisions:>10d}"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
