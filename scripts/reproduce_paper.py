#!/usr/bin/env python
"""Regenerate every figure and video of the paper's three cases into one folder.

    python scripts/reproduce_paper.py [OUT]          # default: paper-figures/

Cases (Sections IV and V of Jasour & Farrokhi):
  paper-workspace  obstacles inside the workspace, fixed Q = 10, R = 0.8   (Figs. 3-7)
  paper-on-path    an obstacle on the path, fixed Q = 10, R = 1.3          (Figs. 8-9)
  paper-fuzzy      fuzzy-tuned Q, R (Tables IV-V)                          (Figs. 14-17)

Each case gets OUT/CASE/ with log.npz, metrics.json, the figure PNGs, video.mp4 and still.png;
OUT/summary.md tabulates the metrics. Takes about 3 minutes on a 2-core machine. Progress goes
to stderr as `mjnmpc run` reports it (one line rewritten on a terminal, a line every 10 %
elsewhere).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

CASES = (
    ("paper-workspace", "Figs. 3-7"),
    ("paper-on-path", "Figs. 8-9"),
    ("paper-fuzzy", "Figs. 14-17"),
)


def still(run_dir: Path, t: float) -> Path:
    """One frame of the run at time ``t`` [s] as ``still.png``."""
    import mediapy

    from mjnmpc.runlog.read import load_log, plant_model
    from mjnmpc.viz.render import Replay

    log = load_log(run_dir)
    with Replay(plant_model(run_dir, log), log) as rp:
        path = run_dir / "still.png"
        mediapy.write_image(path, rp.frame(t))
    return path


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("out", nargs="?", default="paper-figures", help="output folder")
    ap.add_argument("--no-video", action="store_true", help="skip the MP4s (figures only)")
    ap.add_argument("--speed", type=float, default=1.0, help="video playback speed")
    ap.add_argument(
        "--duration", type=float, help="shorten every case to this many seconds (a smoke test)"
    )
    args = ap.parse_args(argv)

    from mjnmpc.cli.progress import frames_progress, sim_progress  # the CLI's own progress lines
    from mjnmpc.errors import MjnmpcError
    from mjnmpc.runlog.write import write_outputs
    from mjnmpc.scenario.load import load_scenario
    from mjnmpc.sim.loop import simulate
    from mjnmpc.viz.plot import plot_log
    from mjnmpc.viz.render import render_log

    out = Path(args.out)
    rows = []
    try:
        for name, figs in CASES:
            t0 = time.perf_counter()
            sc = load_scenario(name, [f"duration={args.duration!r}"] if args.duration else [])
            result = simulate(sc, progress=sim_progress(sys.stderr, f"{name}: "))
            if sys.stderr.isatty():
                sys.stderr.write("\n")
            run = out / name
            write_outputs(result, run)
            figures = plot_log(run)
            made = list(figures)
            if not args.no_video:
                made.append(
                    render_log(
                        run, speed=args.speed, progress=frames_progress(sys.stderr, f"{name}: ")
                    )
                )
                made.append(still(run, 0.45 * sc.duration))
            m = result.metrics
            rows.append((name, figs, m))
            print(
                f"{name:<16} {len(made)} files in {time.perf_counter() - t0:5.1f} s: "
                f"rms {m['rms_tracking_error_m'] * 1e3:.1f} mm, collisions {m['collisions']}"
                + "".join(f"; no {k}: {why}" for k, why in figures.skipped.items())
            )
    except MjnmpcError as exc:
        sys.stderr.write(f"reproduce_paper: error: {exc}\n")
        return 2

    lines = [
        "# The paper's three cases, reproduced",
        "",
        "| case | paper | controller | rms error [mm] | max error [mm] | min clearance [mm] | "
        "collision steps | solver median [ms] |",
        "|---|---|---|---:|---:|---:|---:|---:|",
    ]
    for name, figs, m in rows:
        mc = m["min_clearance_m"]
        lines.append(
            f"| {name} | {figs} | {m['controller']} | {m['rms_tracking_error_m'] * 1e3:.1f} | "
            f"{m['max_tracking_error_m'] * 1e3:.1f} | {'-' if mc is None else f'{mc * 1e3:.1f}'} | "
            f"{m['collisions']} | {m['solve_time_ms']['median']:.2f} |"
        )
    (out / "summary.md").write_text("\n".join(lines) + "\n")
    print(f"wrote {out / 'summary.md'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
