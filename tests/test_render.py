"""Offscreen MP4: decodes, lasts simulated time / speed, has the requested size and fps, moves.

Rendering tests skip (with the backend errors as the reason) only where no GL backend exists.
"""

import subprocess
import sys

import numpy as np
import pytest

from mjnmpc import render
from mjnmpc.cli import main
from mjnmpc.errors import RenderError
from mjnmpc.scenario import load_scenario
from mjnmpc.sim import simulate, write_outputs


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
    video = render.render_log(run_dir, run_dir / f"v{speed}.mp4", speed=speed, width=size[0],
                              height=size[1], fps=fps)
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


def test_render_cli_keeps_existing_video(run_dir):
    """render refuses to replace a video without --overwrite; an interrupted render leaves the old
    file and no temp file behind."""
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
    assert main(["render", str(run_dir), "--out", str(video), "--overwrite", "--width", "160",
                 "--height", "120"]) == 0
    meta, _ = _decode(video)
    assert tuple(meta["size"]) == (160, 120)


@pytest.mark.parametrize("args,field", [
    (("--width", "641"), "--width"), (("--fps", "0"), "--fps"), (("--speed", "nan"), "--speed"),
    (("--out", "x.avi"), "--out"),
])
def test_render_cli_bad_options(run_dir, args, field):
    p = subprocess.run([sys.executable, "-m", "mjnmpc.cli", "render", str(run_dir), *args],
                       capture_output=True, text=True)
    assert p.returncode == 2 and "Traceback" not in p.stderr
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and field in lines[0]


def test_simulation_never_imports_the_renderer():
    """The loop (scenario -> simulate -> write) loads neither mjnmpc.render nor mediapy nor
    matplotlib."""
    code = ("import sys, tempfile; from mjnmpc.scenario import load_scenario; "
            "from mjnmpc.sim import simulate, write_outputs; "
            "write_outputs(simulate(load_scenario('free', ['duration=1.0'])), tempfile.mkdtemp()); "
            "bad = [m for m in ('mjnmpc.render', 'mjnmpc.plot', 'mediapy', 'matplotlib') if m in sys.modules]; "
            "assert not bad, bad")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert p.returncode == 0, p.stderr


def test_reproduce_script_writes_every_case(tmp_path):
    """scripts/reproduce_paper.py writes figures, a video and a still for each case, and a summary."""
    _backend_or_skip()
    from pathlib import Path

    script = Path(__file__).resolve().parents[1] / "scripts" / "reproduce_paper.py"
    p = subprocess.run([sys.executable, str(script), str(tmp_path), "--duration", "1.0"],
                       capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    for case in ("paper-workspace", "paper-on-path", "paper-fuzzy"):
        names = {f.name for f in (tmp_path / case).iterdir()}
        assert {"path.png", "joint_positions.png", "weights.png", "video.mp4", "still.png"} <= names
    assert (tmp_path / "summary.md").read_text().count("| paper-") == 3


def test_replay_uses_the_saved_plant(run_dir, recwarn):
    """The replay loads the run's own compiled plant (plant.mjb.gz), not a rebuilt default."""
    import mujoco

    from mjnmpc.plot import load_log

    m = render._model_for(run_dir, load_log(run_dir))
    assert not [w for w in recwarn if issubclass(w.category, RuntimeWarning)]
    names = {m.geom(i).name for i in range(m.ngeom)}
    assert {"obstacle_0", "obstacle_1", "hand_collision"} <= names
    assert m.nsensor == 6 and m.opt.timestep == pytest.approx(1e-3)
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
    p = subprocess.run([sys.executable, "-m", "mjnmpc.cli", "render", str(run_dir), "--out",
                        str(run_dir / "osmesa.mp4")], capture_output=True, text=True, env=env)
    lines = p.stderr.strip().splitlines()
    assert p.returncode == 2 and len(lines) == 1 and "MUJOCO_GL=osmesa" in lines[0], p.stderr
    p = subprocess.run([sys.executable, "-m", "mjnmpc.cli", "validate", "--samples", "2"],
                       capture_output=True, text=True, env=env)
    assert p.returncode == 0, p.stderr
