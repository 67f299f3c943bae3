"""Signals around a run (`mjnmpc.sim.loop.simulate`, `mjnmpc.cli`): one line, exit 130, and a log
that is complete and consistent or absent."""

import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

pytestmark = pytest.mark.skipif(sys.platform == "win32", reason="POSIX signals")


def _start(tmp_path, *args, cache=None):
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    if cache is not None:
        env["MJNMPC_CACHE"] = str(cache)
    code = "import sys; from mjnmpc.cli import main; sys.exit(main(sys.argv[1:]))"
    return subprocess.Popen(
        [sys.executable, "-c", code, "run", *args],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=tmp_path,
    )


def _compiler_started(pid: int, timeout: float) -> bool:
    """A child process of ``pid`` that is a C compiler compiling (gcc, cc, clang; not, say,
    the ``ldconfig`` that ctypes' find_library runs at start-up, nor the cache key's
    ``cc --version``) appears within ``timeout``."""
    from pathlib import Path

    end = time.time() + timeout
    while time.time() < end:
        for d in Path("/proc").iterdir():
            if d.name.isdigit():
                try:
                    stat = (d / "stat").read_text()
                    name, rest = stat.split("(", 1)[1].rsplit(")", 1)
                    child = int(rest.split()[1]) == pid and ("cc" in name or "clang" in name)
                    if child and b"--version" not in (d / "cmdline").read_bytes():
                        return True
                except (OSError, IndexError, ValueError):
                    continue
        time.sleep(0.02)
    return False


@pytest.mark.skipif(not os.path.isdir("/proc"), reason="needs /proc to see the compiler start")
def test_sigterm_during_the_cold_compile_is_one_line_and_writes_no_log(tmp_path):
    """SIGTERM while the solver's C compiler runs (an empty cache): the compile is cut short,
    exit 130 within seconds, one line, and no output folder."""
    out = tmp_path / "out"
    p = _start(tmp_path, "paper-on-path", "--out", str(out), cache=tmp_path / "cache")
    assert _compiler_started(p.pid, 120), "no compiler started"
    t0 = time.time()
    p.send_signal(signal.SIGTERM)
    stdout, stderr = p.communicate(timeout=60)
    assert p.returncode == 130, stderr
    assert time.time() - t0 < 10  # not the whole compile
    lines = [x for x in (stdout + stderr).splitlines() if x.strip()]
    assert len(lines) == 1 and "interrupted" in lines[0] and "nothing was written" in lines[0]
    assert not out.exists()


def test_signal_while_the_scenario_loads_says_nothing_was_written(tmp_path, monkeypatch, capsys):
    """A signal raised while the scenario is read (where the handler may raise at once: the
    main thread waiting for a child process, as ctypes' find_library's ldconfig at start-up):
    exit 130, one line saying nothing was written, and no output folder."""
    from mjnmpc import api, signals
    from mjnmpc.cli import main

    def interrupted(*args, **kwargs):
        raise signals.Interrupted(signal.SIGTERM)

    monkeypatch.setattr(api, "load_scenario", interrupted)
    out = tmp_path / "out"
    assert main(["run", "paper-workspace", "--out", str(out)]) == 130
    err = [x for x in capsys.readouterr().err.splitlines() if x.strip()]
    assert len(err) == 1 and "interrupted" in err[0] and "nothing was written" in err[0], err
    assert not out.exists()


def test_sigint_mid_run_keeps_a_consistent_log(tmp_path):
    """Ctrl-C during the loop: every per-sample array covers the same samples, the fine arrays
    cover whole samples, and metrics.samples agrees."""
    import json

    out = tmp_path / "out"
    p = _start(tmp_path, "paper-workspace", "--out", str(out), "--set", "plant.timestep=0.0001")
    p.stdout.readline()
    time.sleep(4.0)  # past start-up (a warm cache), inside the loop at a 0.1 ms step
    p.send_signal(signal.SIGINT)
    p.communicate(timeout=120)
    assert p.returncode == 130
    log = np.load(out / "log.npz")
    metrics = json.loads((out / "metrics.json").read_text())
    n = len(log["t"])
    assert 0 < n < 112 and metrics["samples"] == n and metrics["status"] == "interrupted"
    for key in (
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
        "Q",
        "R",
        "capsules",
    ):
        assert len(log[key]) == n, key
    per = len(log["t_fine"]) / n
    assert per == 50 and len(log["q_fine"]) == len(log["clearance_fine"]) == len(log["t_fine"])


def test_a_mujoco_warning_fails_the_run(monkeypatch):
    """A MuJoCo warning during a hold (an unstable simulation MuJoCo reset, a full contact
    buffer) ends the run with status failed, its log consistent up to that sample."""
    from mjnmpc.scenario.load import load_scenario
    from mjnmpc.sim.loop import simulate
    from mjnmpc.sim.plant import Plant

    real = Plant.hold
    calls = []

    def hold(self, v, n):
        r = real(self, v, n)
        calls.append(1)
        if len(calls) == 5:
            r["warnings"] = 1  # as MuJoCo reports a reset of a diverging state
        return r

    monkeypatch.setattr(Plant, "hold", hold)
    run = simulate(load_scenario("free", ["duration=10"]))
    assert run.status == "failed" and run.metrics["mujoco_warnings"] == 1
    assert run.metrics["samples"] == len(run.log["t"]) == len(run.log["clearance"]) == 5


# -- mjnmpc.signals: noted, acted on at safe points ----------------------------------------------
def test_interrupted_is_not_an_exception():
    """`Interrupted` is a KeyboardInterrupt: no `except Exception` (a plug-in's, CasADi's
    wrapper's) catches it."""
    from mjnmpc.signals import Interrupted

    assert issubclass(Interrupted, KeyboardInterrupt) and not issubclass(Interrupted, Exception)
    assert str(Interrupted(signal.SIGTERM)) == "SIGTERM"


def test_a_deferred_signal_waits_for_the_safe_point_and_later_ones_are_only_noted():
    """Inside `deferred`, a signal does not raise where it lands (a swallowing except cannot
    lose it); `check` raises it once; later signals are noted, not raised; outside, the
    caller's handler is back."""
    from mjnmpc import signals

    before = signal.getsignal(signal.SIGTERM)
    with signals.deferred():
        try:
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(0.01)
        except Exception:  # what a swallowing wrapper does: nothing reaches it
            raise AssertionError("the handler raised") from None
        assert signals.pending() == signal.SIGTERM
        with pytest.raises(signals.Interrupted):
            signals.check()
        os.kill(os.getpid(), signal.SIGINT)  # a second one: noted, never raised
        time.sleep(0.01)
        signals.check()
    assert signal.getsignal(signal.SIGTERM) is before and signals.pending() is None


def test_a_signal_while_waiting_for_a_child_ends_the_wait_at_once():
    """While the main thread waits for a child process (the compiler), the signal is raised
    there at once (subprocess kills the child), not after the child ends."""
    import threading

    from mjnmpc import signals

    threading.Timer(0.3, os.kill, (os.getpid(), signal.SIGTERM)).start()
    t0 = time.time()
    with signals.deferred(), pytest.raises(signals.Interrupted):
        subprocess.run([sys.executable, "-c", "import time; time.sleep(30)"], capture_output=True)
    assert time.time() - t0 < 10


def test_a_signal_inside_compute_stops_the_run_at_the_next_sample():
    """SIGINT sent from inside a controller's compute() (as if it landed in CasADi): the
    sample completes, the run stops before the next one, status interrupted, its log
    consistent; the next run is not affected."""
    import mjnmpc

    class Signals(mjnmpc.Controller):
        period = 0.5

        def reset(self, task):
            self.k = 0

        def compute(self, m):
            self.k += 1
            if self.k == 3:
                os.kill(os.getpid(), signal.SIGINT)
                time.sleep(0.01)
            return np.zeros(4)

    sc = mjnmpc.load_scenario("free", {"duration": 5})
    r = mjnmpc.run(sc, Signals())
    assert r.status == "interrupted" and r.metrics.samples == len(r.log.t) == 3
    assert mjnmpc.run(sc, _Zero()).status == "completed"


class _Zero:
    period = 0.5

    def reset(self, task):
        pass

    def compute(self, m):
        return np.zeros(4)


def test_a_signal_during_start_up_is_run_interrupted_and_forgotten_after():
    """A signal during an API run's start-up (inside reset()): `RunInterrupted` (nothing to
    write), and the next run completes (the signal was acted on, not kept)."""
    import mjnmpc
    from mjnmpc.errors import RunInterrupted

    class Early(_Zero):
        def reset(self, task):
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(0.01)

    sc = mjnmpc.load_scenario("free", {"duration": 1})
    with pytest.raises(RunInterrupted, match="nothing was written"):
        mjnmpc.run(sc, Early())
    assert mjnmpc.run(sc, _Zero()).status == "completed"
