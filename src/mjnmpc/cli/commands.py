"""Simulation commands of the CLI: run, compare, plot, render, scenarios."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

from mjnmpc.errors import ConfigError

__all__ = ["register"]


PROGRESS_STEP = 10  # [%] off a terminal (a log file, a pipe, CI): one line per this much
MAX_WORKERS = 256  # local worker processes: each imports MuJoCo and CasADi (~300 MB); more than
#                    this is a typo, not a machine (a cluster is --scheduler)


def _is_tty(stream) -> bool:
    return bool(getattr(stream, "isatty", lambda: False)())


def _progress(stream, prefix: str = ""):
    """``simulate``'s progress callback ``(t, duration)``: on a terminal one line rewritten in
    place; elsewhere a line every PROGRESS_STEP %, ``simulating 12.0 / 56.0 s (21 %)``."""
    last = {"pct": -1, "step": 0}
    tty = _is_tty(stream)

    def show(t, duration):
        # rounded first: the plant's clock sums its timesteps (3.0 s reads 2.9999999)
        pct = min(100, int(round(100 * t / duration, 3))) if duration > 0 else 100
        if tty:
            if pct != last["pct"]:
                stream.write(f"\r  {prefix}simulating {t:6.1f} / {duration:.1f} s  [{pct:3d} %]")
                stream.flush()
        elif pct // PROGRESS_STEP > last["step"]:
            last["step"] = pct // PROGRESS_STEP
            stream.write(f"  {prefix}simulating {t:.1f} / {duration:.1f} s ({pct} %)\n")
            stream.flush()
        last["pct"] = pct

    return show


def _frames_progress(stream, prefix: str = ""):
    """``render_log``'s progress callback ``(i, n)``: on a terminal one line rewritten every 30
    frames; elsewhere a line every PROGRESS_STEP %, ``rendering frame 168 / 840 (20 %)``."""
    last = {"step": 0}
    tty = _is_tty(stream)

    def show(i, n):
        if tty:
            if i % 30 == 0 or i == n:
                stream.write(f"\r  {prefix}rendering frame {i} / {n}" + ("\n" if i == n else ""))
                stream.flush()
            return
        pct = int(100 * i / n) if n else 100
        if pct // PROGRESS_STEP > last["step"]:
            last["step"] = pct // PROGRESS_STEP
            stream.write(f"  {prefix}rendering frame {i} / {n} ({pct} %)\n")
            stream.flush()

    return show


CONTROLLER_KINDS = "fixed, fuzzy, an entry point of mjnmpc.controllers or package.module:Class"


def _default_out(scenario) -> Path:
    """``runs/NAME-KIND``, which must stay inside ``runs/`` (the schema keeps separators out of a
    name; a plug-in kind's own characters are replaced here)."""
    kind = "".join(c if c.isalnum() or c in "-_." else "_" for c in scenario.controller["kind"])
    out = Path("runs") / f"{scenario.name}-{kind}"
    if Path("runs").resolve() not in out.resolve().parents:
        raise ConfigError(
            "name",
            scenario.name,
            "a name that keeps the default output inside runs/ (or pass --out)",
        )
    return out


def _cmd_run(args) -> int:
    from mjnmpc.runlog.write import estimate_log_bytes, prepare_out_dir, remove_stale, write_outputs
    from mjnmpc.scenario.load import load_scenario
    from mjnmpc.sim.loop import simulate

    overrides = list(args.set or [])
    if args.controller is not None:
        if not args.controller.strip():
            raise ConfigError("--controller", args.controller, CONTROLLER_KINDS)
        overrides.append(f"controller.kind={json.dumps(args.controller)}")
    scenario = load_scenario(args.scenario, overrides)
    out = Path(args.out) if args.out is not None else _default_out(scenario)
    # before simulating: the directory takes files (a probe file) and has room for the log
    prepare_out_dir(out, args.overwrite, need_bytes=estimate_log_bytes(scenario))
    video = None
    if args.video is not None:  # fail before simulating, not after
        from mjnmpc.runlog.write import check_writable
        from mjnmpc.viz.render import camera_names, check_options, choose_backend, parse_camera

        check_options(
            speed=args.speed,
            width=args.width,
            height=args.height,
            fps=args.fps,
            video=args.video or None,
        )
        from mjnmpc.viz.render import check_frames

        check_frames(scenario.duration, args.speed, args.fps)
        video = Path(args.video) if args.video else out / "video.mp4"
        if args.video and video.exists() and not args.overwrite:  # as render does
            raise ConfigError("--video", str(video), "a new file, or pass --overwrite")
        check_writable(video.parent, "--video")
        if args.camera is not None:  # the scene's cameras: compile the plant's model (ms)
            from mjnmpc.sim.plant import build_model

            parse_camera(
                args.camera,
                camera_names(
                    build_model(
                        scenario.robot,
                        scenario.obstacles,
                        timestep=scenario.timestep,
                        shapes=scenario.shapes,
                    )
                ),
            )
        choose_backend()
    elif args.camera is not None:
        raise ConfigError("--camera", args.camera, "only with --video")
    getattr(args, "ready", lambda: None)()  # input checked: the scenario's warnings, then the run
    print(f"{scenario.name}: {scenario.description}".rstrip(": "))
    if scenario.start_clearance is not None:
        c = scenario.start_clearance
        print(
            f"  initial_joints found by IK: {[round(float(x), 6) for x in scenario.initial_joints]}"
            f" (clearance {'-' if not np.isfinite(c) else f'{c * 1e3:.1f} mm'})"
        )
    result = simulate(scenario, progress=_progress(sys.stderr))
    if sys.stderr.isatty():
        sys.stderr.write("\n")
    log_path, metrics_path = write_outputs(result, out)
    written = [log_path, metrics_path, out / "plant.mjb.gz"]
    m = result.metrics
    st = m["solve_time_ms"]
    print(
        f"  status {m['status']}, {m['samples']} samples, {m['sim_time_s']:.1f} s simulated "
        f"in {m['wall_time_s']:.2f} s ({m['realtime_factor']:.0f}x real time)"
    )
    print(
        f"  tracking error  rms {m['rms_tracking_error_m'] * 1e3:.2f} mm, "
        f"max {m['max_tracking_error_m'] * 1e3:.2f} mm"
    )
    mc = m["min_clearance_m"]
    print(
        f"  clearance       min {'-' if mc is None else f'{mc * 1e3:.1f} mm'}, "
        f"collisions {m['collisions']} steps"
    )
    print(
        f"  solver          median {st['median']:.2f} ms, p95 {st['p95']:.2f} ms, "
        f"max {st['max']:.2f} ms, failures {m['solver_failures']}"
    )
    print(f"  wrote {log_path} and {metrics_path}")
    if video is not None:
        from mjnmpc.viz.render import render_log

        render_log(
            out,
            video,
            speed=args.speed,
            width=args.width,
            height=args.height,
            fps=args.fps,
            progress=_frames_progress(sys.stderr),
            camera=args.camera,
        )
        written.append(video)
        print(f"  wrote {video}")
    if args.plots:
        from mjnmpc.viz.plot import plot_log

        figs = plot_log(out)
        written.extend(figs)
        for p in figs:
            print(f"  wrote {p}")
        for name, why in getattr(figs, "skipped", {}).items():
            print(f"  skipped {name}: {why}")
    if args.overwrite:  # an earlier run's figures or video must not sit beside this log
        for p in remove_stale(out, written):
            print(f"  removed {p} (from an earlier run)")
    if result.status == "interrupted":
        print("  interrupted: log and metrics hold the run up to the interruption")
        return 130
    if result.status == "failed":
        print("  failed: the solver failure rate passed the threshold")
        return 3
    return 0


COMPARE_SETTINGS = (
    ("fixed R=0.8", ['controller.kind="fixed"', "controller.R=0.8"]),
    ("fixed R=1.3", ['controller.kind="fixed"', "controller.R=1.3"]),
    ("fuzzy", ['controller.kind="fuzzy"']),
)


def compare(scenarios, extra=()) -> list[dict]:
    """Run fixed (Q = 10, R = 0.8 and 1.3) and fuzzy NMPC on each scenario; one row per run."""
    from mjnmpc.scenario.load import load_scenario
    from mjnmpc.sim.loop import simulate

    rows = []
    for name in scenarios:
        for label, sets in COMPARE_SETTINGS:
            m = simulate(load_scenario(name, sets + list(extra))).metrics
            rows.append({"scenario": name, "setting": label, **m})
    return rows


def format_compare(rows) -> str:
    head = (
        f"{'scenario':<16} {'setting':<12} {'rms mm':>8} {'max mm':>8} {'rms away':>9} "
        f"{'rms near':>9} {'min clear mm':>12} {'at t s':>7} {'collisions':>10} {'failures':>8}"
    )
    out = [head, "-" * len(head)]
    for r in rows:
        mc, mt = r["min_clearance_m"], r.get("min_clearance_time_s")
        out.append(
            f"{r['scenario']:<16} {r['setting']:<12} {r['rms_tracking_error_m'] * 1e3:>8.1f} "
            f"{r['max_tracking_error_m'] * 1e3:>8.1f} {r['rms_tracking_error_away_m'] * 1e3:>9.1f} "
            f"{r['rms_tracking_error_near_m'] * 1e3:>9.1f} "
            f"{(mc if mc is not None else float('nan')) * 1e3:>12.1f} "
            f"{(mt if mt is not None else float('nan')):>7.1f} {r['collisions']:>10d} "
            f"{r['solver_failures']:>8d}"
        )
    return "\n".join(out)


def _cmd_compare(args) -> int:
    rows = compare(args.scenarios or ["paper-workspace", "paper-on-path"], args.set or [])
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
        progress=_frames_progress(sys.stderr),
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


def _video_options(p) -> None:
    p.add_argument(
        "--speed", type=float, default=1.0, help="video playback speed (default 1 = real time)"
    )
    p.add_argument("--width", type=int, default=640, help="frame width [px] (default 640)")
    p.add_argument("--height", type=int, default=480, help="frame height [px] (default 480)")
    p.add_argument("--fps", type=int, default=30, help="frames per second (default 30)")
    p.add_argument(
        "--camera",
        metavar="NAME|AZ,EL,DIST[,X,Y,Z]",
        help="a named camera of the scene, or a free camera: azimuth, elevation [deg], "
        "distance [m] and optionally the point looked at [m] (default: the path's "
        "centre); default the scene's 'workspace' camera",
    )


def _cmd_scenarios(args) -> int:
    from mjnmpc.scenario.load import describe_scenarios

    for name, description in describe_scenarios().items():  # read, not validated: quick
        print(f"{name:<18} {description}")
    return 0


def _cmd_ik(args) -> int:
    from mjnmpc.model import robot_model
    from mjnmpc.robot.ik import ik_candidates

    if args.scenario:
        from mjnmpc.scenario.load import load_scenario

        sc = load_scenario(args.scenario, list(args.set or []))
        robot, obstacles = sc.planner_robot, sc.planner_obstacles
    else:
        from mjnmpc.robot.catalog import robot_named

        robot, obstacles = robot_named(args.robot or "arm4dof"), ()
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


def register(sub) -> None:
    """Add this module's subcommands to the CLI's subparsers."""
    p = sub.add_parser("run", help="run a scenario in closed loop")
    p.add_argument(
        "scenario", help="a bundled scenario name (see 'mjnmpc scenarios') or a .toml path"
    )
    p.add_argument("--controller", help="fixed, fuzzy, an entry point, or package.module:Class")
    p.add_argument(
        "--set",
        action="append",
        metavar="KEY=VALUE",
        help="override a scenario field, e.g. controller.R=0 (repeatable)",
    )
    p.add_argument("--out", help="output directory (default runs/SCENARIO-CONTROLLER)")
    p.add_argument("--overwrite", action="store_true", help="replace a non-empty output directory")
    p.add_argument(
        "--video",
        nargs="?",
        const="",
        default=None,
        metavar="FILE",
        help="also render an MP4 (default OUT/video.mp4)",
    )
    p.add_argument("--plots", action="store_true", help="also write the paper's figures as PNGs")
    _video_options(p)
    p.set_defaults(func=_cmd_run)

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
    _video_options(p)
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
        help="comma-separated sections: paper, paper_fuzzy, extended, arm7, horizon, "
        "scale, build, render (default: all)",
    )
    p.set_defaults(func=_cmd_bench)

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

    p = sub.add_parser(
        "ik", help="start postures for a tool position, ranked by obstacle clearance"
    )
    p.add_argument("x", type=float)
    p.add_argument("y", type=float)
    p.add_argument("z", type=float)
    p.add_argument("--scenario", help="take the robot and the obstacles from this scenario")
    p.add_argument("--set", action="append", metavar="KEY=VALUE", help="override a scenario field")
    p.add_argument(
        "--robot", help="a bundled robot or an MJCF file (without --scenario; default arm4dof)"
    )
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=_cmd_ik)

    p = sub.add_parser("scenarios", help="list the bundled scenarios")
    p.set_defaults(func=_cmd_scenarios)
