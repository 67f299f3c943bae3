"""``mjnmpc run``: check every option, run through the API (`mjnmpc.api.run`), write the run,
then the video and the figures if asked.

Nothing is created on disk before the input is checked and the run is over: the output folder
is checked (writable, room for the log) without being made, and made when the files are
written. The scenario's banner is printed when start-up is done (the controller built, the
plant compiled), so a late error is still the only line.
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path
from typing import Any

from mjnmpc import signals
from mjnmpc.errors import ConfigError, ControllerError, RunInterrupted

__all__ = ["cmd_run", "register_run"]

CONTROLLER_KINDS = "fixed, fuzzy, an entry point of mjnmpc.controllers or package.module:Class"
EXIT_FAILED = 3  # the run failed: the solver failure rate, a MuJoCo warning, a broken controller
EXIT_INTERRUPTED = 130  # Ctrl-C or SIGTERM (128 + SIGINT, as shells report it)


def _default_out(scenario: Any) -> Path:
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


def _safe_point() -> None:
    """Act on a Ctrl-C or SIGTERM noted while the input was checked (nothing written yet)."""
    try:
        signals.check()
    except KeyboardInterrupt:
        raise RunInterrupted("interrupted during start-up: nothing was written") from None


def _scenario(args: Any) -> Any:
    from mjnmpc.api import load_scenario

    overrides = list(args.set or [])
    if args.controller is not None:
        if not args.controller.strip():
            raise ConfigError("--controller", args.controller, CONTROLLER_KINDS)
        overrides.append(f"controller.kind={json.dumps(args.controller)}")
    return load_scenario(args.scenario, overrides)


def _video(args: Any, scenario: Any, out: Path) -> Path | None:
    """The video's path, its options checked (no disk touched), or None without --video."""
    from mjnmpc.viz import render

    if args.video is None:
        if args.camera is not None:
            raise ConfigError("--camera", args.camera, "only with --video")
        return None
    render.check_options(
        speed=args.speed,
        width=args.width,
        height=args.height,
        fps=args.fps,
        video=args.video or None,
    )
    render.check_frames(scenario.duration, args.speed, args.fps)
    video = Path(args.video) if args.video else out / "video.mp4"
    if args.video and video.exists() and not args.overwrite:  # as render does
        raise ConfigError("--video", str(video), "a new file, or pass --overwrite")
    if args.camera is not None:  # the scene's cameras: compile the plant's model (ms)
        from mjnmpc.sim.plant import build_model

        model = build_model(
            scenario.robot, scenario.obstacles, timestep=scenario.timestep, shapes=scenario.shapes
        )
        render.parse_camera(args.camera, render.camera_names(model))
    return video


def _check_disk(args: Any, scenario: Any, out: Path, video: Path | None) -> None:
    """The output folder and the video's folder can take the files (nothing is created)."""
    from mjnmpc.runlog.write import check_writable, estimate_log_bytes, prepare_out_dir

    prepare_out_dir(out, args.overwrite, need_bytes=estimate_log_bytes(scenario))
    if video is not None:
        check_writable(video.parent, "--video", create=False)
        from mjnmpc.viz.render import choose_backend

        choose_backend()


class _Banner:
    """A `mjnmpc.sim.loop.Observer`: start-up is done: the held warnings, then the scenario's
    banner (stdout)."""

    def __init__(self, ready: Any) -> None:
        self.ready = ready

    def start(self, plant: Any, scenario: Any) -> None:
        self.ready()
        print(f"{scenario.name}: {scenario.description}".rstrip(": "))
        if scenario.start_clearance is not None:
            c = scenario.start_clearance
            q0 = [round(float(x), 6) for x in scenario.initial_joints]
            clear = "-" if not math.isfinite(c) else f"{c * 1e3:.1f} mm"
            print(f"  initial_joints found by IK: {q0} (clearance {clear})")
        sys.stdout.flush()

    def sample(self, k: int, hold: Any) -> None:
        pass

    def stop(self, status: str) -> None:
        pass


def _summary(m: Any, out: Path) -> None:
    st, mc = m["solve_time_ms"], m["min_clearance_m"]
    print(
        f"  status {m['status']}, {m['samples']} samples, {m['sim_time_s']:.1f} s simulated "
        f"in {m['wall_time_s']:.2f} s ({m['realtime_factor']:.0f}x real time)"
    )
    print(
        f"  tracking error  rms {m['rms_tracking_error_m'] * 1e3:.2f} mm, "
        f"max {m['max_tracking_error_m'] * 1e3:.2f} mm"
    )
    print(
        f"  clearance       min {'-' if mc is None else f'{mc * 1e3:.1f} mm'}, "
        f"collisions {m['collisions']} steps"
    )
    print(
        f"  solver          median {st['median']:.2f} ms, p95 {st['p95']:.2f} ms, "
        f"max {st['max']:.2f} ms, failures {m['solver_failures']}"
    )
    if m.get("controller_error"):
        print(f"  controller      {m['controller_error']}")
    print(f"  wrote {out / 'log.npz'} and {out / 'metrics.json'}")


def _extras(args: Any, out: Path, video: Path | None) -> list[Path]:
    """The video and the figures, if asked; the paths written."""
    from mjnmpc.cli.progress import frames_progress

    written = []
    if video is not None:
        from mjnmpc.viz.render import render_log

        render_log(
            out,
            video,
            speed=args.speed,
            width=args.width,
            height=args.height,
            fps=args.fps,
            progress=frames_progress(sys.stderr),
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
    return written


def _failed(exc: ControllerError, out: Path) -> int:
    """A controller that broke the run: the log so far written, one line, exit 3."""
    if exc.run is None:
        sys.stderr.write(f"mjnmpc: error: {exc} (nothing was written)\n")
        return EXIT_FAILED
    exc.run.write(out, overwrite=True)  # the folder was checked: new, empty or --overwrite
    n = exc.run.metrics.samples
    sys.stderr.write(f"mjnmpc: error: {exc}; wrote the log so far ({n} samples) to {out}\n")
    return EXIT_FAILED


def _prepare(args: Any) -> tuple[Any, Path, Path | None, Any]:
    """The scenario, the output folder, the video path and the live viewer, checked."""
    scenario = _scenario(args)
    _safe_point()  # parsing (MuJoCo's and CasADi's imports, IK) is done
    out = Path(args.out) if args.out is not None else _default_out(scenario)
    video = _video(args, scenario, out)
    viewer = None
    if args.viewer:
        from mjnmpc.viz.viewer import LiveViewer

        speed = 1.0 if args.viewer_speed is None else args.viewer_speed
        viewer = LiveViewer(speed=speed, field="--viewer-speed")  # a display, or one line now
    elif args.viewer_speed is not None:
        raise ConfigError("--viewer-speed", args.viewer_speed, "only with --viewer")
    _check_disk(args, scenario, out, video)
    return scenario, out, video, viewer


def cmd_run(args: Any) -> int:
    """``mjnmpc run``: the exit code (0, 3 failed, 130 interrupted; input errors raise)."""
    from mjnmpc import api
    from mjnmpc.cli.progress import sim_progress
    from mjnmpc.runlog.write import RUN_FILES, remove_stale

    try:  # nothing is written before api.run
        scenario, out, video, viewer = _prepare(args)
    except KeyboardInterrupt:
        # the handler raises where the main thread waits for a child process, and start-up
        # has such waits outside the safe points (ctypes' find_library runs ldconfig)
        raise RunInterrupted("interrupted during start-up: nothing was written") from None
    watchers = [_Banner(getattr(args, "ready", lambda: None)), *([viewer] if viewer else [])]
    try:
        run = api.run(scenario, progress=sim_progress(sys.stderr), observers=watchers)
    except ControllerError as exc:
        return _failed(exc, out)
    finally:
        if sys.stderr.isatty():
            sys.stderr.write("\n")
    run.write(out, overwrite=True)  # the folder was checked: new, empty or --overwrite
    _summary(run.metrics, out)
    written = [out / name for name in RUN_FILES] + _extras(args, out, video)
    if args.overwrite:  # an earlier run's figures or video must not sit beside this log
        for p in remove_stale(out, written):
            print(f"  removed {p} (from an earlier run)")
    if run.status == "interrupted":
        print("  interrupted: log and metrics hold the run up to the interruption")
        return EXIT_INTERRUPTED
    if run.status == "failed":
        print("  failed: the solver failure rate passed the threshold, or MuJoCo warned")
        return EXIT_FAILED
    return 0


def register_run(sub: Any) -> None:
    """Add ``run`` to the CLI's subparsers."""
    from mjnmpc.cli.progress import video_options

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
    p.add_argument(
        "--viewer", action="store_true", help="watch the run live in MuJoCo's viewer (a display)"
    )
    p.add_argument(
        "--viewer-speed",
        type=float,
        default=None,
        metavar="X",
        help="the viewer's playback speed (default 1 = real time; the run waits for it)",
    )
    video_options(p)
    p.set_defaults(func=cmd_run)
