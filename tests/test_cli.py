"""The command line: one-line errors with exit 2, and the plot command on a real run."""

import subprocess
import sys

import pytest

from mjnmpc.cli import main


def _run(*args):
    return subprocess.run([sys.executable, "-m", "mjnmpc.cli", *args], capture_output=True,
                          text=True)


@pytest.mark.parametrize("args,field", [
    (("run", "no-such-scenario"), "scenario"),
    (("run", "free", "--set", "controller.Npp=3"), "controller"),
    (("run", "free", "--set", "duration=-1"), "duration"),
    (("run", "free", "--set", "obstacles=[{centre=[0.0,0.0,-0.5], radius=0.1}]"), "obstacles[0]"),
    (("plot", "/nonexistent"), "LOG_DIR"),
    (("validate", "--samples", "0"), "--samples"),
])
def test_bad_input_is_one_line_exit_2(args, field):
    """Bad input exits 2 with one line on stderr naming the field, and no traceback."""
    p = _run(*args)
    assert p.returncode == 2
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and field in lines[0] and "Traceback" not in p.stderr


def test_refuses_to_overwrite(tmp_path):
    """A run into a non-empty output directory refuses without --overwrite, keeping its files."""
    (tmp_path / "keep.txt").write_text("x")
    assert main(["run", "free", "--set", "duration=1.0", "--out", str(tmp_path)]) == 2
    assert (tmp_path / "keep.txt").read_text() == "x"


def test_run_with_plots(tmp_path):
    """run --plots writes the figure PNGs next to the log."""
    assert main(["run", "paper-fuzzy", "--set", "duration=3.0", "--out", str(tmp_path), "--plots"]) == 0
    for name in ("path.png", "joint_positions.png", "joint_velocities.png", "voltages.png",
                 "postures.png", "weights.png", "clearance_solve_time.png"):
        assert (tmp_path / name).stat().st_size > 1000


def test_models_check_passes():
    """The committed MJCF is current."""
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    assert main(["models", "--check", "--out", str(root / "models")]) == 0


def test_sigint_saves_partial_log(tmp_path):
    """Ctrl-C during a run writes the log and metrics so far, marked interrupted, and exits 130."""
    import json
    import signal
    import time

    import numpy as np

    out = tmp_path / "run"
    p = subprocess.Popen([sys.executable, "-u", "-m", "mjnmpc.cli", "run", "paper-fuzzy", "--set", "duration=600.0", "--out",
                          str(out)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    # interrupt inside the loop: the header line is printed just before simulating starts
    assert p.stdout.readline().startswith("paper-fuzzy")
    time.sleep(2.0)
    p.send_signal(signal.SIGINT)
    _, err = p.communicate(timeout=60)
    assert p.returncode == 130, err
    m = json.loads((out / "metrics.json").read_text())
    assert m["status"] == "interrupted"
    with np.load(out / "log.npz") as log:
        assert 0 < len(log["t"]) < 1200 and log["q"].shape == (len(log["t"]), 4)
