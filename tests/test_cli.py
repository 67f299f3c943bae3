"""The command line: one-line errors with exit 2, and the plot command on a real run."""

import json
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


@pytest.mark.parametrize(
    "argv,field",
    [
        (["validate", "--seed", "-1"], "--seed"),
        (["validate", "--robot", ""], "--robot"),
        (["ik", "0.3", "0", "0.3", "--robot", ""], "--robot"),
        (["run", "free", "--viewer-speed", "2"], "--viewer-speed"),
    ],
)
def test_small_bad_inputs_are_one_line(argv, field, capsys):
    """validate --seed -1 (a numpy traceback before), --robot "" (silently the paper arm
    before), --viewer-speed without --viewer: one line naming the option, exit 2."""
    assert main(argv) == 2
    cap = capsys.readouterr()
    lines = [ln for ln in (cap.out + cap.err).splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith(f"mjnmpc: error: {field}: got")


def test_help_is_plain_text():
    """mjnmpc --help shows no reST markup (``mjnmpc``) and lists run's --viewer options."""
    p = _run("--help")
    assert p.returncode == 0 and "``" not in p.stdout and "`" not in p.stdout
    p = _run("run", "--help")
    assert "--viewer" in p.stdout and "--viewer-speed" in p.stdout


def test_run_and_compare_go_through_the_api(tmp_path, monkeypatch, capsys):
    """One front door: mjnmpc run calls mjnmpc.api.run, mjnmpc compare calls
    mjnmpc.studies.compare.compare (which runs through mjnmpc.api.run)."""
    import mjnmpc.api
    import mjnmpc.studies.compare as cmp

    calls = []
    real = mjnmpc.api.run

    def counted(*args, **kw):
        calls.append(args[0].name)
        return real(*args, **kw)

    monkeypatch.setattr(mjnmpc.api, "run", counted)
    monkeypatch.setattr(cmp, "run", counted)
    assert main(["run", "free", "--set", "duration=0.5", "--out", str(tmp_path / "o")]) == 0
    assert calls == ["free"]
    capsys.readouterr()
    assert main(["compare", "free", "--set", "duration=0.5", "--json"]) == 0
    out = capsys.readouterr().out
    rows = json.loads(out[out.index("[") :])
    assert calls == ["free"] * 4 and [r["setting"] for r in rows] == [
        "fixed R=0.8",
        "fixed R=1.3",
        "fuzzy",
    ]


def test_viewer_without_a_display_is_one_line(tmp_path):
    """--viewer where there is no display: one line, exit 2, before anything runs (no folder)."""
    import os

    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    out = tmp_path / "o"
    p = subprocess.run(
        [sys.executable, "-m", "mjnmpc.cli", "run", "free", "--viewer", "--out", str(out)],
        capture_output=True,
        text=True,
        env=env,
    )
    lines = [ln for ln in (p.stdout + p.stderr).splitlines() if ln.strip()]
    assert p.returncode == 2 and len(lines) == 1 and "--viewer: no display" in lines[0], lines
    assert not out.exists()


@pytest.mark.skipif(
    __import__("shutil").which("xvfb-run") is None,
    reason="no Xvfb here (apt-get install xvfb): the live viewer needs a display",
)
def test_viewer_under_xvfb(tmp_path):
    """mjnmpc run --viewer on a virtual display: the window opens on the running simulation,
    the run is paced to --viewer-speed (2 s at 4x real time: about 0.5 s of loop; the last
    frame shows a state a few steps before the end) and
    completes, and its numbers are those of a run without the viewer."""
    out = tmp_path / "o"
    argv = ["run", "free", "--set", "duration=2.0", "--out", str(out)]
    p = subprocess.run(
        [
            "xvfb-run",
            "-a",
            sys.executable,
            "-m",
            "mjnmpc.cli",
            *argv,
            "--viewer",
            "--viewer-speed",
            "4",
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert p.returncode == 0, p.stderr
    m = json.loads((out / "metrics.json").read_text())
    assert m["status"] == "completed" and m["wall_time_s"] >= 0.8 * 2.0 / 4
    assert main([*argv[:-1], str(tmp_path / "plain")]) == 0
    plain = json.loads((tmp_path / "plain" / "metrics.json").read_text())
    assert m["rms_tracking_error_m"] == plain["rms_tracking_error_m"]
