"""Simulation commands of the CLI: compare, plot, render, bench, sweep, ik, scenarios (``run``
in `mjnmpc.cli.run`)."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from mjnmpc.cli.progress import frames_progress, video_options
from mjnmpc.errors import ConfigError

__all__ = ["register"]


MAX_WORKERS = 256  # local worker processes: each imports MuJoCo and CasADi (~300 MB); more than
#                    this is a typo, not a machine (a cluster is --scheduler)


def _cmd_compare(args) -> int:
    from mjnmpc.studies.compare import DEFAULT_SCENARIOS, compare, format_compare

    rows = compare(args.scenarios or DEFAULT_SCENARIOS, args.set or [])
    if args.json:
        print(json.dumps(rows, indent=2))
    else:
        print(format_compare(rows))
        print(
            "rms away/near: tracking error while every link is farther/closer than 0.2 m from "
            "every obstacle"
        )
    return 0


def _cmd_plot(args) -> int:
    from mjnmpc.runlog.read import load_log
    from mjnmpc.runlog.write import check_writable
    from mjnmpc.viz.plot import plot_log

    load_log(args.log_dir)  # a wrong or damaged log first, then the output location
    check_writable(Path(args.out or args.log_dir), "--out")
    getattr(args, "ready", lambda: None)()
    figs = plot_log(args.log_dir, args.out)
    for p in figs:
        print(f"wrote {p}")
    for name, why in getattr(figs, "skipped", {}).items():
        print(f"skipped {name}: {why}")
    return 0


def _cmd_render(args) -> int:
    import time

    from mjnmpc.runlog.read import load_log, plant_model
    from mjnmpc.viz.render import camera_names, check_options, parse_camera, render_log

    video = Path(args.out) if args.out else Path(args.log_dir) / "video.mp4"
    check_options(
        speed=args.speed,
        width=args.width,
        height=args.height,
        fps=args.fps,
        video=video,
        video_field="--out",
    )
    log = load_log(args.log_dir)  # a clear error for a wrong directory before anything else
    camera = (
        None
        if args.camera is None
        else parse_camera(args.camera, camera_names(plant_model(args.log_dir, log)))
    )
    if video.exists() and not args.overwrite:
        raise ConfigError("--out", str(video), "a new file, or pass --overwrite")
    from mjnmpc.runlog.write import check_writable

    check_writable(video.parent, "--out")  # before rendering: a read-only or full disk
    getattr(args, "ready", lambda: None)()
    t0 = time.perf_counter()
    render_log(
        args.log_dir,
        video,
        speed=args.speed,
        width=args.width,
        height=args.height,
        fps=args.fps,
        progress=frames_progress(sys.stderr),
        camera=camera,
    )
    print(f"wrote {video} (rendered in {time.perf_counter() - t0:.1f} s)")
    return 0


def _cmd_bench(args) -> int:
    from mjnmpc.studies.bench.suite import format_table, run_benchmark

    def say(msg):
        sys.stderr.write(f"bench: {msg}\n")
        sys.stderr.flush()

    only = None if args.only is None else [x.strip() for x in args.only.split(",") if x.strip()]
    b = run_benchmark(quick=args.quick, progress=say, only=only)
    print(json.dumps(b, indent=2) if args.json else format_table(b))
    return 0


def _cmd_sweep(args) -> int:
    from mjnmpc.studies.sweep.run import main_progress, run_sweep
    from mjnmpc.studies.sweep.spec import load_sweep

    spec = load_sweep(args.spec)
    if args.workers is not None and not 1 <= args.workers <= MAX_WORKERS:
        raise ConfigError("--workers", args.workers, f"an integer in [1, {MAX_WORKERS}]")
    out = Path(args.out or Path("runs") / "sweeps" / spec.name)
    # SIGTERM arrives as Ctrl-C (mjnmpc.cli): run_sweep stops the workers, a rerun resumes
    s = run_sweep(
        spec,
        out,
        workers=args.workers,
        scheduler=args.scheduler,
        progress=main_progress(),
        keep_logs=True if args.keep_logs else None,
    )
    counts = ", ".join(f"{v} {k}" for k, v in s["counts"].items() if v)
    print(
        f"{spec.name}: {s['runs']} runs ({s['skipped']} done before, {s['ran']} now: "
        f"{counts or 'nothing to do'}) in {s['wall_s']:.0f} s; table {s['table']}"
    )
    print(f"summary: mjnmpc sweep-summary {out}")
    return 0


def _cmd_sweep_summary(args) -> int:
    from mjnmpc.studies.sweep.summary import plot_summary, summarize

    text, stats = summarize(args.sweep_dir, args.baseline)
    print(json.dumps(stats, indent=2) if args.json else text)
    if not args.json:
        print(f"wrote {plot_summary(args.sweep_dir)}")
    return 0


def _cmd_scenarios(args) -> int:
    from mjnmpc.scenario.load import describe_scenarios

    for name, description in describe_scenarios().items():  # read, not validated: quick
        print(f"{name:<18} {description}")
    return 0


def _cmd_capsules(args) -> int:
    from mjnmpc.robot.catalog import robot_named
    from mjnmpc.studies.capsules import capsule_table, write_capsules

    robot = robot_named(args.robot, args.site)
    args.ready()
    for path in write_capsules(robot, args.out):
        print(f"wrote {path}")
    for row in capsule_table(robot):
        gap = "-" if row["gap_mm"] is None else f"{row['gap_mm']:.0f} mm"
        vr = "-" if row["volume_ratio"] is None else f"{row['volume_ratio']:.2f}"
        print(
            f"  {row['body']:<28} {len(row['capsules'])} capsule(s)  {row['source']:<9} "
            f"worst outward gap {gap:>6}  volume ratio {vr}"
        )
    return 0


def _cmd_ik(args) -> int:
    import numpy as np

    from mjnmpc.model import robot_model
    from mjnmpc.robot.ik import ik_candidates

    if args.scenario:
        from mjnmpc.scenario.load import load_scenario

        sc = load_scenario(args.scenario, list(args.set or []))
        robot, obstacles = sc.planner_robot, sc.planner_obstacles
    else:
        from mjnmpc.robot.catalog import robot_named

        if args.robot is not None and not args.robot.strip():
            raise ConfigError("--robot", args.robot, "a bundled robot name or an MJCF file")
        robot, obstacles = robot_named(args.robot or "arm4dof", args.site), ()
    if robot is None:  # pragma: no cover - a validated scenario has its planner's robot
        raise ConfigError("--scenario", args.scenario, "a scenario with a robot")
    target = np.array([args.x, args.y, args.z], dtype=float)
    robot.check_point(target, "X Y Z")
    cands = ik_candidates(robot, robot_model(robot), target, obstacles)
    if args.json:
        print(
            json.dumps(
                [
                    {
                        "q": c.q.tolist(),
                        "clearance_m": None if not np.isfinite(c.clearance) else c.clearance,
                        "floor_m": None if not np.isfinite(c.floor) else c.floor,
                        "feasible": c.feasible,
                    }
                    for c in cands
                ],
                indent=2,
            )
        )
        return 0 if cands else 1
    if not cands:
        print(f"no IK solution for {target.tolist()} within the joint ranges")
        return 1
    print(
        f"{len(cands)} IK solutions for the tool at {target.tolist()} ({robot.name}), best first:"
    )
    for c in cands:
        cl = "-" if not np.isfinite(c.clearance) else f"{c.clearance * 1e3:8.1f} mm"
        fl = "-" if not np.isfinite(c.floor) else f"{c.floor * 1e3:6.0f} mm"
        print(
            f"  clearance {cl}  above floor {fl}  {'ok  ' if c.feasible else 'HITS'}  "
            f"initial_joints = {[round(float(x), 6) for x in c.q]}"
        )
    return 0


def _register_views(sub) -> None:
    p = sub.add_parser("compare", help="fixed (R = 0.8, 1.3) vs fuzzy NMPC on the same scenarios")
    p.add_argument("scenarios", nargs="*", help="default: paper-workspace paper-on-path")
    p.add_argument("--set", action="append", metavar="KEY=VALUE", help="override for every run")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=_cmd_compare)

    p = sub.add_parser("plot", help="write the paper's figures (PNG) for a finished run")
    p.add_argument("log_dir", help="a run directory with log.npz")
    p.add_argument("--out", help="where to write (default: LOG_DIR)")
    p.set_defaults(func=_cmd_plot)

    p = sub.add_parser("render", help="render a finished run to MP4 without re-simulating")
    p.add_argument("log_dir", help="a run directory with log.npz")
    p.add_argument("--out", help="the MP4 to write (default: LOG_DIR/video.mp4)")
    p.add_argument("--overwrite", action="store_true", help="replace an existing video")
    video_options(p)
    p.set_defaults(func=_cmd_render)

    p = sub.add_parser(
        "bench", help="solver speed vs IPOPT, closed-loop throughput, build time, render fps"
    )
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--quick", action="store_true", help="shorter runs (a smoke test, < 2 min)")
    p.add_argument(
        "--only",
        metavar="SECTIONS",
        default=None,
        help="comma-separated sections: paper, paper_fuzzy, extended, arm7, real_arms, horizon, "
        "scale, build, render (default: all)",
    )
    p.set_defaults(func=_cmd_bench)


def _register_sweeps(sub) -> None:
    p = sub.add_parser("sweep", help="run a scenario sweep on a process pool or a Dask cluster")
    from mjnmpc.studies.sweep.spec import bundled_sweeps

    p.add_argument(
        "spec", help="a sweep .toml, or a bundled one: " + ", ".join(sorted(bundled_sweeps()))
    )
    p.add_argument("--workers", type=int, help="local worker processes (default: CPU count)")
    p.add_argument("--scheduler", help="a Dask scheduler address, e.g. tcp://10.0.0.5:8786")
    p.add_argument("--out", help="output directory (default runs/sweeps/NAME); rerun to resume")
    p.add_argument(
        "--keep-logs",
        action="store_true",
        help="also write each run's log.npz, metrics.json and plant.mjb.gz to "
        "OUT/runs/RUN/ (for mjnmpc plot and render)",
    )
    p.set_defaults(func=_cmd_sweep)

    p = sub.add_parser("sweep-summary", help="paired comparison of a finished sweep, and a plot")
    p.add_argument("sweep_dir", help="a sweep output directory (with results.csv)")
    p.add_argument("--baseline", help="the setting compared against the others (default: fuzzy)")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=_cmd_sweep_summary)


def _register_tools(sub) -> None:
    p = sub.add_parser(
        "ik", help="start postures for a tool position, ranked by obstacle clearance"
    )
    p.add_argument("x", type=float)
    p.add_argument("y", type=float)
    p.add_argument("z", type=float)
    p.add_argument("--scenario", help="take the robot and the obstacles from this scenario")
    p.add_argument("--set", action="append", metavar="KEY=VALUE", help="override a scenario field")
    p.add_argument(
        "--robot",
        help="a bundled robot or an MJCF or URDF file (without --scenario; default arm4dof)",
    )
    p.add_argument("--site", default="ee_site", help="the tool (a site or body) with --robot")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=_cmd_ik)

    p = sub.add_parser(
        "capsules",
        help="the planner's collision capsules of an arm: a picture over its links and a "
        "capsule file to edit and give back ([robot] capsules)",
    )
    p.add_argument("--robot", required=True, help="an MJCF or URDF file, or a bundled robot")
    p.add_argument("--site", default="ee_site", help="the tool (a site or body)")
    p.add_argument("--out", default="capsules", help="directory (default: capsules)")
    p.set_defaults(func=_cmd_capsules)

    p = sub.add_parser("scenarios", help="list the bundled scenarios")
    p.set_defaults(func=_cmd_scenarios)


def register(sub: argparse._SubParsersAction) -> None:
    """Add this module's subcommands (and ``run``, `mjnmpc.cli.run`) to the CLI's subparsers."""
    from mjnmpc.cli.run import register_run

    register_run(sub)
    _register_views(sub)
    _register_sweeps(sub)
    _register_tools(sub)
