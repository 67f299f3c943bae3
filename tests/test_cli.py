"""The command line: one-line errors with exit 2, and the plot command on a real run."""

import subprocess
import sys

import pytest

from mjnmpc.cli import main


def _run(*args):
    return subprocess.run(
        [sys.executable, "-m", "mjnmpc.cli", *args], capture_output=True, text=True
    )


@pytest.mark.parametrize(
    "args,field",
    [
        (("run", "no-such-scenario"), "scenario"),
        (("run", "free", "--set", "controller.Npp=3"), "controller"),
        (("run", "free", "--set", "duration=-1"), "duration"),
        (
            ("run", "free", "--set", "obstacles=[{centre=[0.0,0.0,-0.5], radius=0.1}]"),
            "obstacles[0]",
        ),
        (("plot", "/nonexistent"), "LOG_DIR"),
        (("validate", "--samples", "0"), "--samples"),
    ],
)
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
    assert (
        main(["run", "paper-fuzzy", "--set", "duration=3.0", "--out", str(tmp_path), "--plots"])
        == 0
    )
    for name in (
        "path.png",
        "joint_positions.png",
        "joint_velocities.png",
        "voltages.png",
        "postures.png",
        "weights.png",
        "clearance_solve_time.png",
    ):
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
    p = subprocess.Popen(
        [
            sys.executable,
            "-u",
            "-m",
            "mjnmpc.cli",
            "run",
            "paper-fuzzy",
            "--set",
            "duration=600.0",
            "--out",
            str(out),
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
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


@pytest.mark.parametrize(
    "argv", [["--version"], ["scenarios", "--version"], ["run", "free", "--version"]]
)
def test_version_anywhere(argv, capsys):
    """--version is accepted before or after the subcommand, and prints the version."""
    from importlib.metadata import version

    with pytest.raises(SystemExit) as e:
        main(argv)
    assert e.value.code == 0 and capsys.readouterr().out.strip() == f"mjnmpc {version('mjnmpc')}"


@pytest.mark.parametrize(
    "argv",
    [
        ["--debug", "run", "no-such-scenario"],
        ["run", "no-such-scenario", "--debug"],
        ["run", "--debug", "no-such-scenario"],
    ],
)
def test_debug_anywhere(argv):
    """--debug before or after the subcommand shows the traceback (the error is raised)."""
    from mjnmpc.errors import ConfigError

    with pytest.raises(ConfigError, match="scenario"):
        main(argv)


def test_warnings_are_one_line(tmp_path, capsys):
    """Each scenario warning reaches stderr as one line, 'mjnmpc: warning: ...', and the run
    goes on."""
    assert (
        main(
            [
                "run",
                "free",
                "--set",
                "duration=0.5",
                "--set",
                "path.speed=5.0",
                "--out",
                str(tmp_path),
            ]
        )
        == 0
    )
    err = [ln for ln in capsys.readouterr().err.splitlines() if not ln.startswith("  ")]
    assert err == [
        "mjnmpc: warning: path: asks for a tool speed of 5 m/s, more than the motors "
        "give at the start posture (about 3.5 m/s: each joint's no-load speed times "
        "its lever arm |J_i(q0)|)",
        "mjnmpc: warning: duration: 0.5 s is longer than one traversal of the closed "
        "path (0.28 s): the path repeats (1.79 traversals)",
    ]


def test_sweep_summary_unknown_baseline(tmp_path):
    """sweep-summary --baseline with a setting the sweep does not have: exit 2, one line with
    the settings it has."""
    (tmp_path / "results.csv").write_text(
        "id,draw,setting,status,rms_tracking_error_m,rms_tracking_error_away_m,collisions,min_clearance_m\n"
        "d0000-g00-s0,0,fixed,completed,0.01,0.01,0,0.1\n"
        "d0000-g00-s1,0,fuzzy,completed,0.02,0.02,0,0.1\n"
    )
    p = _run("sweep-summary", str(tmp_path), "--baseline", "nope")
    assert p.returncode == 2 and "Traceback" not in p.stderr
    assert p.stderr.strip().splitlines() == [
        "mjnmpc: error: --baseline: got 'nope'; expected one of ['fixed', 'fuzzy']"
    ]


def test_sweep_keep_logs_flag(tmp_path, monkeypatch):
    """sweep --keep-logs has the sweep keep every run's log (without it, the spec's own
    keep_logs decides: run_sweep gets None)."""
    import mjnmpc.studies.sweep.run as sweep

    seen = []

    def fake_run_sweep(spec, out, **kw):
        seen.append(kw.get("keep_logs"))
        return {"runs": 0, "skipped": 0, "ran": 0, "counts": {}, "wall_s": 0.0, "table": "-"}

    monkeypatch.setattr(sweep, "run_sweep", fake_run_sweep)
    for extra in (["--keep-logs"], []):
        assert main(["sweep", "robustness", "--out", str(tmp_path), *extra]) == 0
    assert seen == [True, None]


def test_compile_notice_is_shown_live_as_one_line(tmp_path, capsys, monkeypatch):
    """A `CompileNotice` warned while the input is still being checked (a cold compile starts)
    reaches stderr at once, as one line, before the command goes quiet; every notice shows."""
    import warnings

    from mjnmpc.cli import run as run_command
    from mjnmpc.errors import CompileNotice

    seen = []

    def fake_run(args):
        for _ in range(2):
            warnings.warn("compiling the solver: first run only", CompileNotice, stacklevel=1)
        seen.append(capsys.readouterr().err)  # already out, before the command ends
        return 0

    monkeypatch.setattr(run_command, "cmd_run", fake_run)
    assert main(["run", "free"]) == 0
    assert seen == ["mjnmpc: compiling the solver: first run only\n" * 2]
