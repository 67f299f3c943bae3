"""Offscreen MP4: decodes, lasts simulated time / speed, has the requested size and fps, moves.

Rendering tests skip (with the backend errors as the reason) only where no GL backend exists.
"""

import subprocess
import sys

import numpy as np
import pytest

from mjnmpc.cli import main
from mjnmpc.errors import ConfigError, RenderError
from mjnmpc.robot.params import PLANT_TIMESTEP
from mjnmpc.runlog.read import load_log, plant_model
from mjnmpc.runlog.write import write_outputs
from mjnmpc.scenario.load import load_scenario
from mjnmpc.sim.loop import simulate
from mjnmpc.viz import camera, render, replay, scene
from mjnmpc.viz import video as video_io


def _backend_or_skip():
    try:
        return render.choose_backend()
    except RenderError as exc:
        pytest.skip(f"no offscreen OpenGL backend: {exc}")


def _decode(path):
    import imageio_ffmpeg

    gen = imageio_ffmpeg.read_frames(str(path))
    meta = next(gen)
    w, h = meta["size"]
    frames = [np.frombuffer(f, np.uint8).reshape(h, w, 3) for f in gen]
    return meta, frames


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("run")
    write_outputs(simulate(load_scenario("paper-workspace", ["duration=3.0"])), out)
    return out


@pytest.mark.parametrize("speed,size,fps", [(1.0, (640, 480), 30), (2.5, (320, 240), 24)])
def test_video_size_fps_duration_and_motion(run_dir, speed, size, fps):
    """Duration = simulated time / speed within one frame; size and fps as asked; frames change."""
    _backend_or_skip()
    video = render.render_log(
        run_dir, run_dir / f"v{speed}.mp4", speed=speed, width=size[0], height=size[1], fps=fps
    )
    meta, frames = _decode(video)
    assert tuple(meta["size"]) == size
    assert meta["fps"] == pytest.approx(fps)
    assert abs(len(frames) / fps - 3.0 / speed) <= 1.0 / fps
    assert abs(meta["duration"] - 3.0 / speed) <= 1.0 / fps + 1e-9
    first, last = frames[0].astype(int), frames[-1].astype(int)
    assert np.abs(first - last).mean() > 0.5  # the arm and its trail moved
    assert frames[0].std() > 5  # not a blank frame


def test_frame_times_count():
    """round(T / speed * fps) frames spaced speed / fps apart."""
    t = render.frame_times(56.0, 2.0, 30)
    assert len(t) == 840 and t[1] - t[0] == pytest.approx(2.0 / 30)


def test_backend_errors_are_clear(monkeypatch):
    """Neither backend working gives one RenderError naming both; a bad MUJOCO_GL is named."""
    render.choose_backend.cache_clear()
    monkeypatch.delenv("MUJOCO_GL", raising=False)
    monkeypatch.delenv("PYOPENGL_PLATFORM", raising=False)
    with pytest.raises(RenderError, match="egl: no EGL.*osmesa: no OSMesa"):
        render.choose_backend(probe=lambda b: f"no {b.upper() if b == 'egl' else 'OSMesa'}")
    assert render.choose_backend(probe=lambda b: None if b == "osmesa" else "broken") == "osmesa"
    monkeypatch.setenv("MUJOCO_GL", "vulkan")
    with pytest.raises(RenderError, match="MUJOCO_GL"):
        render.choose_backend(probe=lambda b: None)
    render.choose_backend.cache_clear()


def test_render_cli_keeps_existing_video(run_dir, capsys):
    """render refuses to replace a video without --overwrite; an interrupted render leaves the old
    file and no temp file behind; a finished one says how long the rendering took (not to be read
    as the video's length)."""
    _backend_or_skip()
    video = run_dir / "keep.mp4"
    video.write_bytes(b"old")
    assert main(["render", str(run_dir), "--out", str(video)]) == 2
    assert video.read_bytes() == b"old"

    def stop(i, n):
        if i == 5:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        render.render_log(run_dir, video, progress=stop)
    assert video.read_bytes() == b"old"
    assert not [p for p in run_dir.iterdir() if p.name.startswith(".keep")]
    assert (
        main(
            [
                "render",
                str(run_dir),
                "--out",
                str(video),
                "--overwrite",
                "--width",
                "160",
                "--height",
                "120",
            ]
        )
        == 0
    )
    meta, _ = _decode(video)
    assert tuple(meta["size"]) == (160, 120)
    assert f"wrote {video} (rendered in " in capsys.readouterr().out


@pytest.mark.parametrize(
    "args,field",
    [
        (("--width", "641"), "--width"),
        (("--fps", "0"), "--fps"),
        (("--speed", "nan"), "--speed"),
        (("--out", "x.avi"), "--out"),
    ],
)
def test_render_cli_bad_options(run_dir, args, field):
    p = subprocess.run(
        [sys.executable, "-m", "mjnmpc.cli", "render", str(run_dir), *args],
        capture_output=True,
        text=True,
    )
    assert p.returncode == 2 and "Traceback" not in p.stderr
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and field in lines[0]


def test_simulation_never_imports_the_renderer():
    """The loop (scenario -> simulate -> write) loads neither mjnmpc.viz.render nor mediapy nor
    matplotlib."""
    code = (
        "import sys, tempfile; from mjnmpc.scenario.load import load_scenario; "
        "from mjnmpc.sim.loop import simulate; from mjnmpc.runlog.write import write_outputs; "
        "write_outputs(simulate(load_scenario('free', ['duration=1.0'])), tempfile.mkdtemp()); "
        "bad = [m for m in ('mjnmpc.viz.render', 'mjnmpc.viz.plot', 'mediapy', 'matplotlib') if m in sys.modules]; "
        "assert not bad, bad"
    )
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert p.returncode == 0, p.stderr


def test_reproduce_script_writes_every_case(tmp_path):
    """scripts/reproduce_paper.py writes figures, a video and a still for each case, and a summary."""
    _backend_or_skip()
    from pathlib import Path

    script = Path(__file__).resolve().parents[1] / "scripts" / "reproduce_paper.py"
    p = subprocess.run(
        # 1.5 s: the fuzzy tuner's weights change at t = 1 s (paper-workspace's spheres start
        # >= 22 cm from the arm, the fuzzy boundary is 20 cm)
        [sys.executable, str(script), str(tmp_path), "--duration", "1.5"],
        capture_output=True,
        text=True,
    )
    assert p.returncode == 0, p.stderr
    for case in ("paper-workspace", "paper-on-path", "paper-fuzzy"):
        names = {f.name for f in (tmp_path / case).iterdir()}
        assert {
            "path.png",
            "tracking_error.png",
            "joint_positions.png",
            "video.mp4",
            "still.png",
        } <= names
        assert ("weights.png" in names) == (case == "paper-fuzzy")  # only the fuzzy Q, R vary
        # progress off a terminal: lines, not carriage returns
        assert f"{case}: simulating 1.5 / 1.5 s (100 %)" in p.stderr
        assert f"{case}: rendering frame 45 / 45 (100 %)" in p.stderr
    assert "\r" not in p.stderr
    assert "no weights.png: the weights are constant" in p.stdout
    assert (tmp_path / "summary.md").read_text().count("| paper-") == 3


def test_replay_uses_the_saved_plant(run_dir, recwarn):
    """The replay loads the run's own compiled plant (plant.mjb.gz), not a rebuilt default."""
    import mujoco

    m = plant_model(run_dir, load_log(run_dir))
    assert not [w for w in recwarn if issubclass(w.category, RuntimeWarning)]
    names = {m.geom(i).name for i in range(m.ngeom)}
    assert {"obstacle_0", "obstacle_1", "hand_collision"} <= names
    assert m.nsensor == 6 and m.opt.timestep == pytest.approx(PLANT_TIMESTEP)  # the run's own
    assert isinstance(m, mujoco.MjModel)


def test_missing_gl_library_is_one_line(run_dir):
    """MUJOCO_GL naming a backend whose library is missing: simulation still works, rendering
    exits 2 with one line (plain `import mujoco` would die with a traceback)."""
    import os
    from ctypes.util import find_library

    if find_library("OSMesa") is not None:
        pytest.skip("libOSMesa is installed here")
    env = dict(os.environ, MUJOCO_GL="osmesa")
    env.pop("PYOPENGL_PLATFORM", None)
    p = subprocess.run(
        [
            sys.executable,
            "-m",
            "mjnmpc.cli",
            "render",
            str(run_dir),
            "--out",
            str(run_dir / "osmesa.mp4"),
        ],
        capture_output=True,
        text=True,
        env=env,
    )
    lines = p.stderr.strip().splitlines()
    assert p.returncode == 2 and len(lines) == 1 and "MUJOCO_GL=osmesa" in lines[0], p.stderr
    p = subprocess.run(
        [sys.executable, "-m", "mjnmpc.cli", "validate", "--samples", "2"],
        capture_output=True,
        text=True,
        env=env,
    )
    assert p.returncode == 0, p.stderr


# -- colours, overlay, contacts, cameras, progress -------------------------------------------------


def test_links_grey_obstacles_red(run_dir):
    """The replay recolours: the arm's geoms grey (r = g = b), every obstacle geom red, the
    floor unchanged."""
    m = plant_model(run_dir, load_log(run_dir))
    floor = m.geom("floor").rgba.copy()
    render.recolour(m)
    for i in range(m.ngeom):
        g = m.geom(i)
        if g.name.startswith("obstacle"):
            np.testing.assert_allclose(g.rgba[:3], scene.OBSTACLE_RGB, atol=1e-6)
        elif m.geom_bodyid[i] != 0:
            assert np.ptp(g.rgba[:3]) < 1e-6 and m.geom_matid[i] == -1, g.name
    np.testing.assert_array_equal(m.geom("floor").rgba, floor)


def _frames(run_dir, t, **kw):
    """The 320 x 240 frame at time t [s] of the run (``patch``: a change to the log first)."""
    log = load_log(run_dir)
    log = kw.pop("patch", lambda x: x)(log)
    with render.Replay(plant_model(run_dir, log), log, 320, 240, **kw) as rp:
        return rp.frame(t).copy()


def test_contact_frames_are_tinted(run_dir):
    """While the log says a link touches an obstacle (clearance <= 0) the frame gets a red
    border; the same instant without contact has none (seen from the same camera)."""
    _backend_or_skip()

    def touching(log):
        c = log["clearance_fine"].copy()
        c[(log["t_fine"] >= 1.0) & (log["t_fine"] < 2.0)] = -1e-3
        return dict(log, clearance_fine=c)

    ws = "workspace"
    clear, touch = (
        _frames(run_dir, 1.5, camera=ws),
        _frames(run_dir, 1.5, patch=touching, camera=ws),
    )
    b = 3
    red = np.array(replay.CONTACT_RGB)
    for img, tinted in ((touch, True), (clear, False)):
        border = np.concatenate(
            [
                img[:b].reshape(-1, 3),
                img[-b:].reshape(-1, 3),
                img[:, :b].reshape(-1, 3),
                img[:, -b:].reshape(-1, 3),
            ]
        )
        assert np.all(border == red) == tinted
    # 0.5 s is outside the touching window: the same frame as without the change
    np.testing.assert_array_equal(
        _frames(run_dir, 0.5, patch=touching, camera=ws), _frames(run_dir, 0.5, camera=ws)
    )


def test_overlay_text_top_left(run_dir):
    """The time and error text changes the top-left corner of the frame and nothing else."""
    _backend_or_skip()
    with_text, without = _frames(run_dir, 1.0), _frames(run_dir, 1.0, overlay=False)
    diff = np.abs(with_text.astype(int) - without.astype(int)).sum(axis=2) > 0
    rows, cols = np.nonzero(diff)
    assert diff.sum() > 200  # the text is there
    assert rows.max() < 240 // 2 and cols.max() < 320 // 2  # in the top-left quarter
    assert not np.array_equal(_frames(run_dir, 2.0)[:40, :100], with_text[:40, :100])  # t moved


def test_camera_named_and_free(run_dir):
    """render --camera takes the scene's named camera or azimuth,elevation,distance[,lookat];
    the free views differ from the named one and from each other."""
    _backend_or_skip()
    videos = {}
    for cam in ("workspace", "90,-30,1.5", "0,-89,2,0.4,0,0"):
        v = run_dir / f"cam{len(videos)}.mp4"
        assert (
            main(
                [
                    "render",
                    str(run_dir),
                    "--out",
                    str(v),
                    "--camera",
                    cam,
                    "--width",
                    "160",
                    "--height",
                    "120",
                    "--speed",
                    "3",
                ]
            )
            == 0
        )
        videos[cam] = _decode(v)[1][0].astype(int)
    default = _frames(run_dir, 0.0)
    named = _frames(run_dir, 0.0, camera="workspace")
    np.testing.assert_array_equal(default, named)  # the default is the workspace camera
    frames = list(videos.values())
    for i in range(3):
        for j in range(i + 1, 3):
            assert np.abs(frames[i] - frames[j]).mean() > 3


@pytest.mark.parametrize("cmd", ["render", "run"])
def test_bad_camera_is_one_line_before_any_work(run_dir, tmp_path, cmd):
    """A bad --camera exits 2 with one line naming the scene's cameras; run checks it before
    simulating (no log is written)."""
    args = (
        [str(run_dir), "--out", str(tmp_path / "v.mp4")]
        if cmd == "render"
        else ["free", "--set", "duration=1.0", "--out", str(tmp_path / "run"), "--video"]
    )
    p = subprocess.run(
        [sys.executable, "-m", "mjnmpc.cli", cmd, *args, "--camera", "x"],
        capture_output=True,
        text=True,
    )
    lines = p.stderr.strip().splitlines()
    assert p.returncode == 2 and len(lines) == 1, p.stderr
    assert (
        "--camera: got 'x'; expected one of ['workspace'] or azimuth,elevation,distance" in lines[0]
    )
    assert not any(tmp_path.rglob("log.npz")) and not any(tmp_path.rglob("*.mp4"))


@pytest.mark.parametrize("text", ["1,2", "30,-100,1", "30,-20,0", "a,b,c", "1,2,3,4"])
def test_parse_camera_rejects(text):
    """Three or six finite numbers, elevation in [-90, 90] deg, distance > 0."""
    with pytest.raises(ConfigError, match="--camera"):
        render.parse_camera(text, ["workspace"])


def test_parse_camera_accepts():
    assert render.parse_camera(None, []) is None
    assert render.parse_camera("top", ["top"]).name == "top"
    c = render.parse_camera(" 45, -30, 1.5, 0.4, 0, 0.1", [])
    assert (c.name, c.azimuth, c.elevation, c.distance, c.lookat) == (
        None,
        45,
        -30,
        1.5,
        (0.4, 0.0, 0.1),
    )


class _Stream:
    def __init__(self, tty):
        self.tty, self.text = tty, ""

    def isatty(self):
        return self.tty

    def write(self, s):
        self.text += s

    def flush(self):
        pass


def test_progress_off_a_terminal_is_lines_every_ten_percent():
    """Off a terminal: one line per 10 % (simulating ... (21 %)); on a terminal: one line
    rewritten in place, as before."""
    from mjnmpc.cli.progress import frames_progress, sim_progress

    s = _Stream(False)
    show = sim_progress(s)
    for k in range(1, 113):
        show(k * 0.5 - 1e-9, 56.0)  # the plant's clock: sums of timesteps
    lines = s.text.splitlines()
    assert len(lines) == 10 and "\r" not in s.text
    assert lines[1] == "  simulating 11.5 / 56.0 s (20 %)" and lines[-1].endswith("(100 %)")
    s = _Stream(False)
    show = frames_progress(s)
    for i in range(1, 841):
        show(i, 840)
    lines = s.text.splitlines()
    assert len(lines) == 10 and lines[1] == "  rendering frame 168 / 840 (20 %)"
    t = _Stream(True)
    show = sim_progress(t)
    for k in range(1, 113):
        show(k * 0.5, 56.0)
    assert t.text.startswith("\r  simulating") and "\n" not in t.text


# -- the contact: held, marked, seen; the closest pair --------------------------------------------


@pytest.fixture(scope="module")
def contact_run(tmp_path_factory):
    """paper-workspace without the speed penalty (R = 0), 15.5 s: the arm touches an obstacle
    once, near the end (a contact of a few 10 ms bins)."""
    out = tmp_path_factory.mktemp("contact")
    sc = load_scenario("paper-workspace", ["duration=15.5", "controller.R=0"])
    write_outputs(simulate(sc), out)
    return out


def _count(frames, rgb, tol=60):
    """Pixels per frame within ``tol`` of ``rgb`` (each channel)."""
    f = np.asarray(frames).astype(int)
    return (np.abs(f - np.asarray(rgb)).max(axis=-1) <= tol).sum(axis=(-2, -1))


def test_contact_held_marked_and_seen_in_the_video(contact_run):
    """The run's one contact (a few 10 ms bins, shorter than a frame at speed 2, 0.34 s before
    the end): the MP4 read back with mediapy shows the magenta ring and the red border for at
    least 0.5 s of video from the contact's first frame (the last frame held), the yellow closest
    pair before it (within the 0.2 m boundary) and not far from the obstacles, and the camera
    chosen sees the contact point (nothing in front of it: `camera.sees`)."""
    _backend_or_skip()
    log = load_log(contact_run)
    clear, tf = log["clearance_fine"], log["t_fine"]
    touching = tf[clear <= 0]
    assert len(touching) and np.ptp(touching) < 0.2  # one short contact
    speed, fps = 2.0, 30
    video = render.render_log(contact_run, speed=speed, width=320, height=240, fps=fps)
    frames = np.asarray(video_io.read_video(video))
    times = render.frame_times(float(tf[-1] + tf[1] - tf[0]), speed, fps)
    assert len(frames) >= len(times)  # the contact is near the end: the last frame is held
    times = np.r_[times, np.full(len(frames) - len(times), times[-1])]
    ring = _count(frames, replay.MARKER_RGB)
    border = (np.abs(frames[:, :3].astype(int) - replay.CONTACT_RGB).max(-1) < 60).mean((1, 2))
    shown = (ring > 20) & (border > 0.9)
    first = int(np.searchsorted(times, touching[0]))
    assert shown[first : first + fps // 2].all()  # 0.5 s of video, from the contact on
    assert np.flatnonzero(shown).min() >= first - 1 and shown.sum() >= fps // 2
    before = (times < touching[0]) & (np.interp(times, tf, clear) < replay.BOUNDARY)
    assert before.any() and (_count(frames[before], replay.PAIR_RGB) > 5).all()
    far = np.interp(times, tf, clear) > replay.BOUNDARY + 0.02
    assert far.any() and (_count(frames[far], replay.PAIR_RGB, tol=30) == 0).all()
    model = plant_model(contact_run, log)
    with render.Replay(model, log, 320, 240, speed=speed) as rp:
        (c,) = rp.contacts
        assert c.start == pytest.approx(touching[0]) and rp.contacts_seen == 1
        rp.pose(c.deepest)
        assert camera.sees(model, rp.data, rp.camera, rp.scene, c.point, c.normal, aspect=4 / 3)


def test_contact_camera_turns_only_when_the_default_is_blocked(contact_run):
    """Without --camera the view is the workspace camera unless that one does not see the
    contact; a given --camera is kept whatever the contacts."""
    _backend_or_skip()
    log = load_log(contact_run)
    model = plant_model(contact_run, log)
    with render.Replay(model, log, 160, 120, camera="workspace") as fixed:
        (c,) = fixed.contacts
        fixed.pose(c.deepest)
        default_sees = camera.sees(
            model, fixed.data, fixed.camera, fixed.scene, c.point, c.normal, aspect=4 / 3
        )
        assert fixed.camera.type == 2 and fixed.contacts_seen == 0  # kept: mjCAMERA_FIXED
    with render.Replay(plant_model(contact_run, log), log, 160, 120) as auto:
        assert (auto.camera.type == 2) == default_sees
        assert auto.contacts_seen == 1


def test_mediapy_reads_the_projects_mp4(run_dir):
    """A fresh Python with only `mjnmpc.viz.configure_mediapy` reads a rendered MP4 with
    ``mediapy.read_video``: the frame count, size and fps of the video."""
    _backend_or_skip()
    video = render.render_log(run_dir, run_dir / "mp.mp4", width=160, height=120, fps=24)
    code = (
        "import sys, mediapy, mjnmpc.viz as viz; viz.configure_mediapy(); "
        "v = mediapy.read_video(sys.argv[1]); "
        "print(v.shape, v.metadata.num_images, v.metadata.fps)"
    )
    p = subprocess.run([sys.executable, "-c", code, str(video)], capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    assert p.stdout.split() == ["(72,", "120,", "160,", "3)", "72", "24.0"]
