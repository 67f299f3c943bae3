"""Closed-loop behaviour: the paper scenarios avoid collisions, R = 0 does not, commands obey
Eqs. (13)-(14), user controllers plug in, and solver failures fall back and are counted."""

import json
import subprocess
import sys

import numpy as np
import pytest

from mjnmpc.control.base import Controller
from mjnmpc.robot.params import PAPER_ARM
from mjnmpc.runlog.write import write_outputs
from mjnmpc.scenario.load import load_scenario
from mjnmpc.sim.loop import simulate


@pytest.fixture(scope="module")
def runs():
    out = {
        name: simulate(load_scenario(name)) for name in ("free", "paper-workspace", "paper-on-path")
    }
    # the same paper-workspace with the 1 cm hard clearance under Eq. (11)
    out["paper-workspace+1cm"] = simulate(
        load_scenario("paper-workspace", ["controller.min_clearance=0.01"])
    )
    return out


@pytest.mark.parametrize("name", ["free", "paper-on-path", "paper-workspace+1cm"])
def test_paper_scenarios_complete_without_collision(runs, name):
    """The bundled scenarios complete with 0 collisions and 0 solver failures (paper-workspace
    with the 1 cm hard clearance: without it, R = 0.8 grazes its first sphere, below)."""
    m = runs[name].metrics
    assert m["status"] == "completed"
    assert m["collisions"] == 0 and m["solver_failures"] == 0
    assert m["mujoco_warnings"] == 0


def test_paper_workspace_at_r08_only_grazes(runs):
    """paper-workspace's placement (#17) is met by the links: the paper's R = 0.8 alone grazes
    the first sphere (README: < 0.1 mm deep, for a few hundredths of a second), far less than
    the R = 0 run that jams on it."""
    m = runs["paper-workspace"].metrics
    assert m["status"] == "completed" and m["solver_failures"] == 0
    assert m["min_clearance_m"] > -1e-4 and m["contact_time_s"] < 0.1


def test_free_tracks_within_5mm(runs):
    """Without obstacles the paper settings track a 0.4 x 0.3 m rectangle at 2.5 cm/s to <= 5 mm RMS."""
    sc = load_scenario("free")
    assert min(np.ptp(sc.reference.waypoints, axis=0)[1:]) >= 0.3
    assert sc.reference.length / sc.reference.period >= 0.02
    assert runs["free"].metrics["rms_tracking_error_m"] <= 5e-3


def test_positive_clearance(runs):
    """With obstacles the minimum clearance over every physics step stays positive (at least
    the hard clearance's 1 cm where it is set, to the plant's step resolution)."""
    assert runs["paper-on-path"].metrics["min_clearance_m"] > 0
    assert runs["paper-workspace+1cm"].metrics["min_clearance_m"] > 0.01 - 1e-3


@pytest.mark.parametrize("name", ["paper-workspace", "paper-on-path"])
def test_obstacles_matter(name):
    """The same scenario with R = 0 hits its obstacles (so the obstacle term does the avoiding)."""
    m = simulate(load_scenario(name, ["controller.R=0"])).metrics
    assert m["collisions"] > 0 or m["min_clearance_m"] < 5e-3


def test_arm7_workcell_avoids_with_its_redundancy():
    """The bundled 7-DOF arm (derived MJCF twin) tracks arm7-workcell within 10 mm RMS with no
    contact; with R = 0 its links hit the spheres, which lie on their obstacle-free sweep and
    never within 10 cm of the tool's path: the posture, not the path, avoids them."""
    sc = load_scenario("arm7-workcell")
    assert sc.robot.nq == 7 and sc.robot.name == "arm7dof"
    ref = sc.reference.position_at(np.linspace(0, sc.reference.period, 2000))
    for ob in sc.obstacles:  # the obstacles are off the tool's path
        assert np.linalg.norm(ref - ob.centre, axis=1).min() - ob.radius > 0.1
        assert sc.robot.clearance(sc.initial_joints, ob.centre, ob.radius) > 0.2  # starts clear
    r = simulate(sc)
    m = r.metrics
    assert m["status"] == "completed" and m["solver_failures"] == 0 and m["mujoco_warnings"] == 0
    assert m["collisions"] == 0 and m["min_clearance_m"] > 0
    assert m["rms_tracking_error_m"] <= 10e-3
    lo, hi = sc.robot.ctrl_min, sc.robot.ctrl_max
    assert np.all(r.log["voltages"] >= lo - 1e-12) and np.all(r.log["voltages"] <= hi + 1e-12)
    m0 = simulate(load_scenario("arm7-workcell", ["controller.R=0"])).metrics
    assert m0["collisions"] > 0


def test_every_command_obeys_constraints(runs):
    """Every applied voltage is within +-24 V (Eq. 13) and every joint speed within 400 deg/s (Eq. 14)."""
    for r in runs.values():
        assert np.all(np.abs(r.log["voltages"]) <= 24.0 + 1e-12)
        assert np.all(np.abs(r.log["qd"]) <= PAPER_ARM.max_joint_speed)
        assert r.metrics["invalid_commands"] == 0


def test_links_avoid_not_only_the_tip(runs):
    """In paper-workspace the obstacles are met by the links: the end-effector stays on the path
    while the arm's posture changes (redundancy)."""
    ws = runs["paper-workspace"].log
    free = runs["free"].log
    # same path, different posture: the elbow moves by centimetres while the tip error is small
    from mjnmpc.robot.geometry import joint_points_np

    elbow_ws = joint_points_np(PAPER_ARM, ws["q"])[:, 1]
    elbow_free = joint_points_np(PAPER_ARM, free["q"])[:, 1]
    assert np.max(np.linalg.norm(elbow_ws - elbow_free, axis=1)) > 0.03
    assert runs["paper-workspace"].metrics["rms_tracking_error_away_m"] < 0.01


class HoldStill(Controller):
    """A trivial user controller: gravity compensation only."""

    period = 0.25

    def reset(self, task):
        self.arm = task.arm
        self.calls = 0

    def compute(self, m):
        from mjnmpc.model import ArmModel

        self.calls += 1
        g = np.asarray(ArmModel(self.arm).gravity_fn(m.q)).ravel()
        return g / self.arm.motor.gain


def test_user_controller_plugs_in():
    """A user's Controller subclass runs in the loop at its own period."""
    sc = load_scenario("free", ["duration=2.0"])
    ctrl = HoldStill()
    r = simulate(sc, ctrl)
    assert ctrl.calls == 8 and len(r.log["t"]) == 8
    # it reports no solve time: its compute() is timed like the built-ins' solves
    assert np.all(r.log["solve_time"] > 0) and r.metrics["solve_time_ms"]["median"] > 0
    assert np.allclose(np.diff(r.log["t"]), 0.25)
    # held by gravity compensation, the arm barely moves
    assert np.abs(r.log["q"] - r.log["q"][0]).max() < 1e-3


def test_user_controller_from_cli(tmp_path):
    """--controller module:Class loads a user's controller without editing mjnmpc."""
    mod = tmp_path / "myctrl.py"
    mod.write_text(
        "import numpy as np\n"
        "class Zero:\n"
        "    period = 0.5\n"
        "    def __init__(self, settings):\n        self.settings = settings\n"
        "    def reset(self, task):\n        pass\n"
        "    def compute(self, m):\n        return np.zeros(4)\n"
    )
    out = tmp_path / "out"
    import os
    import shutil

    env = {**os.environ, "PYTHONPATH": str(tmp_path)}
    p = subprocess.run(
        [
            sys.executable,
            "-m",
            "mjnmpc.cli",
            "run",
            "free",
            "--controller",
            "myctrl:Zero",
            "--set",
            "duration=1.0",
            "--out",
            str(out),
        ],
        capture_output=True,
        text=True,
        env=env,
    )
    assert p.returncode == 0, p.stderr
    m = json.loads((out / "metrics.json").read_text())
    assert m["controller"] == "myctrl:Zero" and m["samples"] == 2
    # the console script finds a module in the working directory without PYTHONPATH
    exe = shutil.which("mjnmpc", path=os.path.dirname(sys.executable))
    assert exe is not None
    env.pop("PYTHONPATH")
    p = subprocess.run(
        [
            exe,
            "run",
            "free",
            "--controller",
            "myctrl:Zero",
            "--set",
            "duration=1.0",
            "--out",
            str(tmp_path / "out2"),
        ],
        capture_output=True,
        text=True,
        env=env,
        cwd=tmp_path,
    )
    assert p.returncode == 0, p.stderr


def test_forced_solver_failure_falls_back_and_counts():
    """With an iteration limit of 1 every solve fails; the fallback holds and the run completes."""
    sc = load_scenario("free", ["duration=5.0", "controller.max_iter=1"])
    r = simulate(sc)
    assert r.metrics["status"] in ("completed", "failed")
    assert r.metrics["solver_failures"] > 0
    assert r.log["fallback"].sum() == r.metrics["solver_failures"]
    assert np.all(np.isfinite(r.log["voltages"])) and np.all(np.abs(r.log["voltages"]) <= 24)


def test_time_budget_overrun_falls_back_and_counts():
    """A solve that exceeds controller.time_budget counts as failed and the fallback is applied;
    past the failure-rate threshold the run ends with status 'failed', log intact."""
    sc = load_scenario("free", ["duration=8.0", "controller.time_budget=1e-9"])
    r = simulate(sc)
    assert r.metrics["status"] == "failed" and r.metrics["solver_failures"] == r.metrics["samples"]
    assert r.log["fallback"].all() and len(r.log["t"]) == r.metrics["samples"] >= 10
    assert np.all(np.isfinite(r.log["voltages"]))


def test_controller_returning_nan_is_contained():
    """A controller whose command is NaN gets a zero-voltage hold, counted as invalid."""
    from mjnmpc.control.base import Controller

    class NaNs(Controller):
        period = 0.5

        def reset(self, task):
            pass

        def compute(self, m):
            return np.full(4, np.nan)

    r = simulate(load_scenario("free", ["duration=2.0"]), controller=NaNs())
    assert r.metrics["status"] == "completed" and r.metrics["invalid_commands"] == 4
    assert np.all(r.log["voltages"] == 0)


def test_metrics_and_log_files(tmp_path, runs):
    """metrics.json holds the documented keys and log.npz the figure time series."""
    write_outputs(runs["free"], tmp_path)
    text = (tmp_path / "metrics.json").read_text()
    m = json.loads(text, parse_constant=lambda c: pytest.fail(f"metrics.json holds {c}"))
    assert m["rms_tracking_error_near_m"] is None  # never near an obstacle: null, not NaN
    for k in (
        "scenario",
        "controller",
        "rms_tracking_error_m",
        "max_tracking_error_m",
        "min_clearance_m",
        "collisions",
        "solve_time_ms",
        "solver_failures",
        "sim_time_s",
        "wall_time_s",
    ):
        assert k in m
    assert set(m["solve_time_ms"]) == {"median", "p95", "max"}
    with np.load(tmp_path / "log.npz") as log:
        for k in ("t", "q", "qd", "voltages", "ee", "ref", "clearance", "solve_time", "Q", "R"):
            assert k in log.files
        assert log["q"].shape == (len(log["t"]), 4)


def test_runs_are_deterministic():
    """Two runs of the same scenario give identical logs."""
    sc = load_scenario("paper-workspace", ["duration=5.0"])
    a, b = simulate(sc).log, simulate(sc).log
    for k in a:
        if k != "solve_time":
            np.testing.assert_array_equal(a[k], b[k], err_msg=k)


def test_an_observer_sees_every_sample_and_changes_no_number(runs):
    """An `Observer` is told once when start-up is done (the plant at the initial posture),
    after every sample with that sample's physics states (they join up into the whole run),
    and when the loop stops; the run's numbers are those of a run without it."""
    from mjnmpc.sim.loop import Observer

    class Watch(Observer):
        def __init__(self):
            self.calls, self.t = [], []

        def start(self, plant, scenario):
            self.calls.append(("start", plant.time, scenario.name))

        def sample(self, k, hold):
            self.calls.append(("sample", k))
            self.t.append(np.asarray(hold["t"]).copy())

        def stop(self, status):
            self.calls.append(("stop", status))

    w = Watch()
    r = simulate(load_scenario("free"), observers=[w])
    n = r.metrics["samples"]
    assert w.calls[0] == ("start", 0.0, "free") and w.calls[-1] == ("stop", "completed")
    assert [c[1] for c in w.calls[1:-1]] == list(range(n))
    t = np.concatenate(w.t)
    assert np.allclose(np.diff(t), load_scenario("free").timestep) and abs(t[0]) < 1e-12
    timing = {"wall_time_s", "realtime_factor", "wall_time_split_s", "solve_time_ms"}
    plain = runs["free"].metrics
    assert json.dumps({k: v for k, v in r.metrics.items() if k not in timing}) == json.dumps(
        {k: v for k, v in plain.items() if k not in timing}
    )
