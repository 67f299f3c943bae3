"""The fault suite of issue #18 (``pytest -m faults``): read-only and full output locations,
SIGINT and SIGTERM at start-up, mid-run and mid-write, a double SIGINT, SIGKILL of a sweep's
parent and of one of its workers. After each fault the files left are complete and consistent
(array lengths agree, metrics match the log) or absent, and a rerun of a sweep finishes with
results identical to an uninterrupted one (timing columns aside).

Real filesystems where the machine allows it (a tmpfs mounted read-only, a tmpfs of a few MB:
root on Linux); otherwise a simulated EROFS / ENOSPC, said in the test's skip reason."""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from mjnmpc.cli import main

pytestmark = pytest.mark.faults

FAST = ["--set", "controller.codegen=false"]
CLI = [sys.executable, "-u", "-m", "mjnmpc.cli"]


def _cli(argv) -> int:
    try:
        return main(list(argv))
    except SystemExit as exc:
        return int(exc.code or 0)


def _errors(capsys) -> list[str]:
    cap = capsys.readouterr()
    assert "Traceback" not in cap.err
    return [ln for ln in (cap.out + cap.err).splitlines() if ln.startswith("mjnmpc: error")]


# -- what a run leaves -----------------------------------------------------------------------------
def assert_consistent_or_absent(out: Path) -> str:
    """The files in ``out`` are those of one whole run, or of none: each loads completely, the
    per-sample arrays share one length, the fine arrays another that covers the same samples,
    and metrics.json agrees with the log. Returns the status (or 'absent')."""
    names = {p.name for p in out.iterdir()} if out.is_dir() else set()
    assert not [n for n in names if n.endswith(".tmp") or n.startswith(".")], names
    if "metrics.json" not in names:  # written last: without it, the run left nothing usable
        assert "log.npz" not in names or _log_consistent(out / "log.npz") is not None
        return "absent"
    m = json.loads((out / "metrics.json").read_text())
    assert {"log.npz", "metrics.json"} <= names
    n = _log_consistent(out / "log.npz")
    assert m["samples"] == n, (m["samples"], n)
    return m["status"]


def _log_consistent(path: Path) -> int:
    with np.load(path) as log:
        n = len(log["t"])
        for k in (
            "q",
            "qd",
            "voltages",
            "ee",
            "ref",
            "clearance",
            "solve_time",
            "iterations",
            "success",
            "fallback",
        ):
            assert len(log[k]) == n, (k, len(log[k]), n)
        nf = len(log["t_fine"])
        for k in ("q_fine", "ee_fine", "ref_fine", "clearance_fine"):
            assert len(log[k]) == nf, (k, len(log[k]), nf)
        if n:  # the fine log covers exactly the whole samples
            period = float(log["period"])
            assert nf == round(n * period / 0.01), (nf, n, period)
    return n


# -- read-only and full output locations -----------------------------------------------------------
def _mount(tmp_path: Path, name: str, options: str) -> Path:
    """A tmpfs at tmp_path/name mounted with ``options``, or skip (not root, no mount)."""
    d = tmp_path / name
    d.mkdir()
    if os.geteuid() != 0:
        pytest.skip("mounting a tmpfs needs root: the simulated-error tests cover this case")
    p = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", options, "tmpfs", str(d)], capture_output=True, text=True
    )
    if p.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here ({p.stderr.strip()})")
    return d


@pytest.fixture()
def mounts(tmp_path):
    made = []

    def mount(name, options):
        d = _mount(tmp_path, name, options)
        made.append(d)
        return d

    yield mount
    for d in made:
        subprocess.run(["umount", "-l", str(d)], capture_output=True)


def test_read_only_output_fails_before_running(mounts, capsys):
    """run --out, run --video and render --out on a read-only filesystem: one line each, before
    anything is simulated or rendered (no banner)."""
    ro = mounts("ro", "ro,size=1m")
    for argv in (["run", "free", "--set", "duration=0.5", *FAST, "--out", str(ro / "o")],):
        assert _cli(argv) == 2
        cap = capsys.readouterr()
        lines = [ln for ln in (cap.out + cap.err).splitlines() if ln.strip()]
        assert len(lines) == 1 and lines[0].startswith("mjnmpc: error: --out"), lines
        assert "Read-only file system" in lines[0]


def test_read_only_video_and_render(mounts, tmp_path, capsys):
    """--video into a read-only location fails before the run; render --out there too."""
    ro = mounts("ro", "ro,size=1m")
    out = tmp_path / "run"
    assert (
        _cli(
            [
                "run",
                "free",
                "--set",
                "duration=0.5",
                *FAST,
                "--out",
                str(out),
                "--video",
                str(ro / "v.mp4"),
            ]
        )
        == 2
    )
    lines = _errors(capsys)
    assert len(lines) == 1 and lines[0].startswith("mjnmpc: error: --video")
    assert not out.exists() or not (out / "log.npz").exists()  # nothing ran
    assert _cli(["run", "free", "--set", "duration=0.5", *FAST, "--out", str(out)]) == 0
    capsys.readouterr()
    assert _cli(["render", str(out), "--out", str(ro / "v.mp4")]) == 2
    lines = _errors(capsys)
    assert len(lines) == 1 and lines[0].startswith("mjnmpc: error: --out")


def test_full_disk_fails_before_running(mounts, capsys):
    """A disk without room for the run's log (a 1 MB tmpfs): one line, before simulating."""
    full = mounts("full", "size=1m")
    assert _cli(["run", "free", "--set", "duration=0.5", *FAST, "--out", str(full / "o")]) == 2
    cap = capsys.readouterr()
    lines = [ln for ln in (cap.out + cap.err).splitlines() if ln.strip()]
    assert len(lines) == 1 and "MB free" in lines[0], lines


def test_disk_filling_up_while_writing_keeps_complete_files(mounts, capsys, monkeypatch):
    """A disk that fills up during the write (the space check passed, then another process took
    the room): one line naming what was kept, each kept file complete, no temp file."""
    import mjnmpc.runlog.write as output

    disk = mounts("small", "size=4m")
    monkeypatch.setattr(output, "HEADROOM", 0)  # let the run start on the small disk
    real = output.atomic_write

    def fill_then_write(path, write, **kw):  # the disk is full by the time the log is written
        if Path(path).name == "log.npz":
            with open(disk / "filler", "wb") as fh:
                try:
                    while True:
                        fh.write(b"\0" * 65536)
                except OSError:
                    pass
        return real(path, write, **kw)

    monkeypatch.setattr(output, "atomic_write", fill_then_write)
    out = disk / "o"
    assert _cli(["run", "free", "--set", "duration=2.0", *FAST, "--out", str(out)]) == 2
    lines = _errors(capsys)
    assert len(lines) == 1 and "No space left on device" in lines[0], lines
    assert "kept: nothing" in lines[0]
    assert assert_consistent_or_absent(out) == "absent"


def test_full_disk_while_rendering_is_one_line(mounts, tmp_path, capsys, monkeypatch):
    """render --out on a disk that fills up while the video is encoded: one line, no partial
    video left."""
    out = tmp_path / "run"
    assert _cli(["run", "free", "--set", "duration=1.0", *FAST, "--out", str(out)]) == 0
    disk = mounts("v", "size=64k")
    capsys.readouterr()
    rc = _cli(
        ["render", str(out), "--out", str(disk / "v.mp4"), "--width", "320", "--height", "240"]
    )
    if rc == 0:
        pytest.skip("the video fitted in 64 kB")
    lines = _errors(capsys)
    assert rc == 2 and len(lines) == 1, lines
    assert not (disk / "v.mp4").exists() and not list(disk.glob(".*"))


# -- signals -------------------------------------------------------------------------------------
def _start(args, out):
    return subprocess.Popen(
        [*CLI, *args, "--out", str(out)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )


def _finish(p, timeout=120):
    out, err = p.communicate(timeout=timeout)
    return p.returncode, out, err


START_UP = (0.05, 0.08, 0.12, 0.16, 0.2, 0.25, 0.3, 0.4, 0.5, 0.7, 0.9, 1.2, 1.6, 2.2, 3.0)  # [s]
LANES = 4  # processes at a time: the sweep fits in the fault suite's time


def _handles_sigterm(pid: int) -> bool:
    """Whether process ``pid`` has a handler for SIGTERM (``SigCgt`` in /proc): mjnmpc's, from
    the first line of ``mjnmpc.cli.main`` (Python itself catches only SIGINT)."""
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("SigCgt:"):
                return bool(int(line.split()[1], 16) >> (signal.SIGTERM - 1) & 1)
    except OSError:
        pass
    return False


@pytest.fixture(scope="module")
def warm_cache(tmp_path_factory):
    """The solver of paper-workspace compiled into the cache, so start-up is the warm one."""
    out = tmp_path_factory.mktemp("warm") / "o"
    p = subprocess.run([*CLI, "run", "paper-workspace", "--set", "duration=0.5", "--out", str(out)])
    assert p.returncode == 0


def _signal_at(sig: int, t: float, out: Path) -> tuple:
    """``mjnmpc run paper-workspace`` sent ``sig`` ``t`` seconds after launch, or as soon after
    as its handlers exist. Returns the signal, the moment it was sent [s], the exit code, stderr
    and the output folder."""
    t0 = time.perf_counter()
    # the longest run allowed (an hour: 6-7 s of wall time at ~540x real time), so that a signal
    # 3 s after launch still finds it running on a quiet machine
    p = _start(["run", "paper-workspace", "--set", "duration=3600.0"], out)
    time.sleep(max(0.0, t - (time.perf_counter() - t0)))
    while not _handles_sigterm(p.pid) and p.poll() is None:
        time.sleep(0.001)  # Python's own start-up, before mjnmpc's first line: no handler yet
    sent = time.perf_counter() - t0
    p.send_signal(sig)
    rc, _, err = _finish(p)
    return sig, sent, rc, err, out


@pytest.mark.skipif(not Path("/proc").is_dir(), reason="needs /proc to see the handlers")
def test_signals_over_start_up_end_in_130(tmp_path, warm_cache):
    """SIGINT and SIGTERM at 15 moments from 0.05 s to 3 s after launch (the imports, MuJoCo's
    and CasADi's among them, parsing, IK, the solver from the cache, the plant, the first
    samples): each ends 130 without a traceback, with one line and no files, or with the log
    so far. A moment that comes before the interpreter has run mjnmpc's first line (Python's
    own start-up, which no program can guard: slow on a loaded machine) is taken as soon as
    mjnmpc's handlers exist."""
    from concurrent.futures import ThreadPoolExecutor

    jobs = [(sig, t) for t in START_UP for sig in (signal.SIGINT, signal.SIGTERM)]
    with ThreadPoolExecutor(LANES) as pool:
        futures = [
            pool.submit(_signal_at, s, t, tmp_path / f"o{i}") for i, (s, t) in enumerate(jobs)
        ]
        results = [f.result() for f in futures]
    states = []
    for sig, t, rc, err, out in results:
        what = (signal.Signals(sig).name, round(t, 3), rc, err[-600:])
        assert rc == 130 and "Traceback" not in err, what
        states.append(assert_consistent_or_absent(out))
        lines = [x for x in err.strip().splitlines() if not x.startswith("mjnmpc: warning:")]
        if states[-1] == "absent":  # start-up: one line, which says nothing was written
            assert len(lines) == 1 and "nothing was written" in lines[0], what
        else:
            assert states[-1] == "interrupted", what
    assert "absent" in states  # the sweep covered start-up


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_signal_mid_run_leaves_a_consistent_log(tmp_path, sig):
    """SIGINT or SIGTERM in the loop: exit 130, a log whose arrays all cover the same whole
    samples and metrics that match it, status interrupted."""
    out = tmp_path / "o"
    p = _start(["run", "paper-workspace", "--set", "duration=600.0", *FAST], out)
    assert p.stdout.readline().startswith("paper-workspace")  # the banner: the loop starts
    time.sleep(1.5)
    p.send_signal(sig)
    rc, _, err = _finish(p)
    assert rc == 130, err
    assert assert_consistent_or_absent(out) == "interrupted"


def _double_sigint(gap: float, out: Path) -> tuple:
    p = _start(["run", "paper-workspace", "--set", "duration=600.0", *FAST], out)
    assert p.stdout.readline().startswith("paper-workspace")
    time.sleep(1.0)
    p.send_signal(signal.SIGINT)
    time.sleep(gap)
    p.send_signal(signal.SIGINT)
    rc, _, err = _finish(p)
    return gap, rc, err, out


def test_double_sigint_still_writes_the_files(tmp_path):
    """A second Ctrl-C 0 to 40 ms after the first (while the loop ends, the log is packed, the
    files are written): every time the files are complete and consistent. Several gaps, so
    that one of them lands in each phase (the runs side by side)."""
    from concurrent.futures import ThreadPoolExecutor

    gaps = (0.0, 0.005, 0.01, 0.02, 0.04)
    with ThreadPoolExecutor(len(gaps)) as pool:
        runs = list(pool.map(_double_sigint, gaps, [tmp_path / f"o{i}" for i in range(5)]))
    for gap, rc, err, out in runs:
        assert rc == 130 and "Traceback" not in err, (gap, err)
        assert assert_consistent_or_absent(out) == "interrupted", gap


def test_overwrite_on_a_filling_disk_keeps_the_earlier_run_whole(mounts, capsys, monkeypatch):
    """--overwrite onto an earlier run while the disk fills (a small tmpfs): one line saying the
    earlier run is kept whole, and the folder holds exactly that run (its metrics match its
    log), nothing of the new one beside it."""
    import mjnmpc.runlog.write as output

    disk = mounts("small", "size=4m")
    monkeypatch.setattr(output, "HEADROOM", 0)  # let the runs start on the small disk
    out = disk / "o"
    assert _cli(["run", "free", "--set", "duration=2.0", *FAST, "--out", str(out)]) == 0
    earlier = json.loads((out / "metrics.json").read_text())["samples"]
    real = output.atomic_write

    def fill_then_write(path, write, **kw):
        if Path(path).name == "plant.mjb.gz":  # the new log is written aside: then the disk is full
            with open(disk / "filler", "wb") as fh:
                try:
                    while True:
                        fh.write(b"\0" * 65536)
                except OSError:
                    pass
        return real(path, write, **kw)

    monkeypatch.setattr(output, "atomic_write", fill_then_write)
    capsys.readouterr()
    argv = ["run", "free", "--set", "duration=3.0", *FAST, "--out", str(out), "--overwrite"]
    assert _cli(argv) == 2
    lines = _errors(capsys)
    assert len(lines) == 1 and "No space left on device" in lines[0], lines
    assert "earlier run in the folder is kept whole" in lines[0]
    assert assert_consistent_or_absent(out) == "completed"
    assert json.loads((out / "metrics.json").read_text())["samples"] == earlier


def test_sigint_mid_write_completes_the_files(tmp_path, capsys, monkeypatch):
    """Ctrl-C while log.npz is being written (sent from inside the write): the write, and the
    files after it, complete first; then the command ends as interrupted (130)."""
    import mjnmpc.runlog.write as output

    real = output.np.savez

    def savez_interrupted(fh, **arrays):
        os.kill(os.getpid(), signal.SIGINT)  # arrives in the middle of the write
        time.sleep(0.05)
        real(fh, **arrays)

    monkeypatch.setattr(output.np, "savez", savez_interrupted)
    out = tmp_path / "o"
    assert _cli(["run", "free", "--set", "duration=1.0", *FAST, "--out", str(out)]) == 130
    assert assert_consistent_or_absent(out) == "completed"


# -- sweeps: SIGKILL of the parent and of one worker ----------------------------------------------
SPEC = """
name = "faults"
base = "free"
set = ["duration=40.0", "controller.codegen=false"]
[grid]
"controller.R" = [0.0, 0.2, 0.4, 0.6, 0.8, 1.0]
"""
TIMING = {"wall_time_s", "realtime_factor", "solve_median_ms", "solve_p95_ms", "solve_max_ms"}


def _table(out: Path) -> list[dict]:
    with open(out / "results.csv", newline="") as fh:
        return [{k: v for k, v in r.items() if k not in TIMING} for r in csv.DictReader(fh)]


class _InProcess:
    def submit(self, fn, *args):
        from concurrent.futures import Future

        fut = Future()
        fut.set_result(fn(*args))
        return fut


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The uninterrupted sweep, in this process: the table the faulted ones must reproduce."""
    from mjnmpc.studies.sweep.run import run_sweep
    from mjnmpc.studies.sweep.spec import load_sweep

    d = tmp_path_factory.mktemp("ref")
    (d / "faults.toml").write_text(SPEC)
    run_sweep(load_sweep(d / "faults.toml"), d / "out", executor=_InProcess())
    return d / "faults.toml", _table(d / "out")


def _children(pid: int) -> list[int]:
    """Processes whose parent is ``pid`` (from /proc)."""
    kids = []
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                fields = (d / "stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(fields[1]) == pid:
                kids.append(int(d.name))
    return kids


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def _wait(cond, timeout: float) -> bool:
    end = time.time() + timeout
    while time.time() < end:
        if cond():
            return True
        time.sleep(0.05)
    return cond()


@pytest.mark.skipif(not Path("/proc").is_dir(), reason="needs /proc to find the workers")
@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGTERM])
def test_killing_the_sweep_parent_kills_its_workers_and_resumes(reference, tmp_path, sig):
    """SIGKILL or SIGTERM the sweep's main process mid-sweep: its workers and the resource
    tracker are gone within seconds (they used to run on for ten minutes); a rerun finishes
    with the table of an uninterrupted sweep."""
    from mjnmpc.studies.sweep.run import run_sweep
    from mjnmpc.studies.sweep.spec import load_sweep

    spec_path, table = reference
    out = tmp_path / "out"
    p = subprocess.Popen(
        [*CLI, "sweep", str(spec_path), "--out", str(out), "--workers", "2"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    assert _wait(lambda: len(list((out / "runs").glob("*.json"))) >= 1, 180)
    kids = _children(p.pid)
    assert kids
    p.send_signal(sig)
    _, err = p.communicate(timeout=60)
    if sig == signal.SIGTERM:  # as Ctrl-C: one line, exit 130
        assert p.returncode == 130 and err.strip().splitlines()[-1] == "mjnmpc: interrupted", err
    assert _wait(lambda: not any(_alive(k) for k in kids), 15), [k for k in kids if _alive(k)]
    assert not list((out / "runs").glob("*.tmp"))
    run_sweep(load_sweep(spec_path), out, executor=_InProcess())
    assert _table(out) == table


@pytest.mark.skipif(not Path("/proc").is_dir(), reason="needs /proc to find the workers")
def test_sigkill_of_one_worker_is_retried(reference, tmp_path):
    """SIGKILL one worker mid-sweep: the broken pool is rebuilt and the lost runs retried; the
    sweep ends with no crashed run and the uninterrupted table (it used to mark every pending
    run crashed, and a rerun said nothing to do)."""
    spec_path, table = reference
    out = tmp_path / "out"
    p = subprocess.Popen(
        [*CLI, "sweep", str(spec_path), "--out", str(out), "--workers", "2"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    assert _wait(lambda: len(list((out / "runs").glob("*.json"))) >= 1, 180)
    workers = [
        k
        for k in _children(p.pid)
        if "spawn_main" in Path(f"/proc/{k}/cmdline").read_bytes().decode(errors="replace")
        and "resource_tracker"
        not in Path(f"/proc/{k}/cmdline").read_bytes().decode(errors="replace")
    ]
    assert workers
    os.kill(workers[0], signal.SIGKILL)
    _, err = p.communicate(timeout=300)
    assert p.returncode == 0, err
    assert "a worker died" in err
    rows = _table(out)
    assert all(r["status"] == "completed" for r in rows), [r["status"] for r in rows]
    assert rows == table


def test_rerun_after_a_crashed_record_retries_it(reference, tmp_path):
    """A result recorded as crashed (a worker lost on another machine) is run again on resume,
    to the uninterrupted result."""
    from mjnmpc.studies.sweep.run import run_sweep
    from mjnmpc.studies.sweep.spec import load_sweep

    spec_path, table = reference
    out = tmp_path / "out"
    run_sweep(load_sweep(spec_path), out, executor=_InProcess())
    f = out / "runs" / "d0000-g02-s0.json"
    rec = json.loads(f.read_text())
    rec["metrics"], rec["error"] = {"status": "crashed"}, "BrokenProcessPool: ..."
    f.write_text(json.dumps(rec))
    s = run_sweep(load_sweep(spec_path), out, executor=_InProcess())
    assert s["ran"] == 1 and _table(out) == table


def test_plot_to_a_read_only_location(mounts, tmp_path, capsys):
    """plot --out on a read-only filesystem: one line, before any figure is drawn."""
    ro = mounts("ro", "ro,size=1m")
    out = tmp_path / "run"
    assert _cli(["run", "free", "--set", "duration=0.5", *FAST, "--out", str(out)]) == 0
    capsys.readouterr()
    assert _cli(["plot", str(out), "--out", str(ro / "figs")]) == 2
    lines = _errors(capsys)
    assert len(lines) == 1 and lines[0].startswith("mjnmpc: error: --out"), lines
