"""Issue #25, items 4, 5 and 9: a misbehaving plug-in controller is contained and recorded (the
log so far kept, a typed error from the API, one line and a non-zero exit from the CLI), and
wrong types through the API raise one documented family (`mjnmpc.MjnmpcError`)."""

from __future__ import annotations

import json
import textwrap

import numpy as np
import pytest

import mjnmpc
from mjnmpc.cli import main
from mjnmpc.errors import ConfigError, ControllerError, MjnmpcError, OutputError

FREE = {"duration": 2}  # 4 samples of the paper's T = 0.5 s


class _Plugin(mjnmpc.Controller):
    """Holds zero volts; ``report`` sets fields of its ``last_info``, ``fail`` breaks a method."""

    period = 0.5

    def __init__(self, settings=None, report=None, fail=None, at=2):
        super().__init__(settings)
        self.report, self.fail, self.at, self.k = report or {}, fail, at, 0

    def reset(self, task):
        self.nq = task.robot.nq
        if self.fail == "reset":
            raise ValueError("no reset today")

    def compute(self, m):
        self.k += 1
        if self.fail == "exit" and self.k > self.at:
            raise SystemExit(3)
        self.last_info = mjnmpc.ControlInfo(**{"solve_time": 1e-4, **self.report})
        return np.zeros(self.nq)


@pytest.fixture(scope="module")
def free():
    return mjnmpc.load_scenario("free", FREE)


@pytest.mark.parametrize(
    "field,value",
    [
        ("iterations", float("nan")),
        ("iterations", None),
        ("iterations", 1e30),
        ("solve_time", None),
        ("solve_time", "fast"),
        ("Q", np.ones((2, 3))),
        ("Q", "heavy"),
        ("success", np.array([True, False])),
    ],
)
def test_a_broken_report_is_contained_and_recorded(free, field, value):
    """A ``last_info`` field of the wrong type or range: the run completes, every sample with
    the broken report counts as a failed solve, the log is whole, and the metrics name the
    field in one line."""
    r = mjnmpc.run(free, _Plugin(report={field: value}))
    m = r.metrics
    assert r.status in ("completed", "failed")
    assert m.samples == len(r.log.t) == len(r.log.iterations) == len(r.log.Q) > 0
    assert m.solver_failures == m.samples and not r.log.success.any()
    assert m.controller_error.startswith(f"controller.last_info.{field}: got ")
    assert "\n" not in m.controller_error
    assert np.all(np.isfinite(r.log.solve_time)) and r.log.Q.ndim == 2


def test_a_whole_report_is_recorded_as_given(free):
    """The same plug-in with a whole report: its numbers in the log, no failure, no error."""
    r = mjnmpc.run(free, _Plugin(report={"iterations": 7, "Q": [1.0, 2.0]}))
    assert r.metrics.solver_failures == 0 and r.metrics.controller_error is None
    assert np.all(r.log.iterations == 7) and np.all(r.log.Q == [1.0, 2.0])


def test_reset_raising_is_a_controller_error_with_nothing_to_write(free):
    """``reset()`` raising: `ControllerError` naming it, in one line, and no run to write."""
    with pytest.raises(ControllerError, match=r"controller\.reset\(\): raised ValueError") as e:
        mjnmpc.run(free, _Plugin(fail="reset"))
    assert e.value.run is None and "\n" not in str(e.value)


def test_system_exit_in_compute_keeps_the_log_so_far(free, tmp_path):
    """``compute()`` raising SystemExit at the third sample: `ControllerError`, its ``run``
    holding the two samples before, status failed, which writes like any run."""
    with pytest.raises(ControllerError, match="SystemExit") as e:
        mjnmpc.run(free, _Plugin(fail="exit", at=2))
    run = e.value.run
    assert run.status == "failed" and run.metrics.samples == 2 == len(run.log.t)
    assert "SystemExit" in run.metrics.controller_error
    out = run.write(tmp_path / "o")
    assert json.loads((out / "metrics.json").read_text())["samples"] == 2


@pytest.mark.parametrize("period", [float("inf"), 1e7, 1000.0, 0.0, -1.0, "0.5", True])
def test_a_plugin_period_out_of_bounds_is_one_config_error(free, period):
    """A plug-in's own period is held to the schema's bounds (0, 10] s before anything runs:
    no overflow, no 30 GB allocation, no 1000 s run for an 8 s scenario."""
    c = _Plugin()
    c.period = period
    with pytest.raises(ConfigError, match="period"):
        mjnmpc.run(free, c)


def test_a_float32_period_is_a_period(free):
    """np.float32 and np.float64 periods are both accepted (any real number)."""
    for period in (np.float32(0.5), np.float64(0.5), 1):
        c = _Plugin()
        c.period = period
        assert mjnmpc.run(free, c).status == "completed"


def test_a_command_of_the_wrong_shape_is_an_invalid_command(free):
    """A 2x2 array for a 4-joint arm is not 4 voltages: each is counted invalid (zero held)."""

    class Square(_Plugin):
        def compute(self, m):
            return np.ones((2, 2))

    r = mjnmpc.run(free, Square())
    assert r.metrics.invalid_commands == r.metrics.samples and np.all(r.log.voltages == 0)
    assert "shape (2, 2)" in r.metrics.controller_error


PLUGIN = """
import numpy as np
import mjnmpc

class Exits(mjnmpc.Controller):
    period = 0.5
    def reset(self, task):
        self.k = 0
    def compute(self, m):
        self.k += 1
        if self.k > 2:
            raise SystemExit(0)
        return np.zeros(4)

class NotAController:
    def __init__(self, settings):
        pass
"""


@pytest.fixture()
def plugin_dir(tmp_path, monkeypatch):
    (tmp_path / "plug.py").write_text(textwrap.dedent(PLUGIN))
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.chdir(tmp_path)
    return tmp_path


def test_cli_system_exit_in_compute_writes_the_log_and_exits_3(plugin_dir, capsys):
    """``mjnmpc run`` with a plug-in whose compute() raises SystemExit(0): exit 3 (not 0), one
    error line, and the log of the samples before it written."""
    out = plugin_dir / "o"
    argv = ["run", "free", "--controller", "plug:Exits", "--set", "duration=3.0"]
    assert main([*argv, "--out", str(out)]) == 3
    err = [ln for ln in capsys.readouterr().err.splitlines() if not ln.startswith("  simulating")]
    assert len(err) == 1 and err[0].startswith("mjnmpc: error: controller.compute(): raised")
    assert json.loads((out / "metrics.json").read_text())["samples"] == 2


def test_cli_a_class_that_is_not_a_controller_is_one_line_without_a_banner(plugin_dir, capsys):
    """An importable class without reset()/compute(): exactly one line (the banner comes only
    after start-up), and no output folder."""
    out = plugin_dir / "o"
    assert main(["run", "free", "--controller", "plug:NotAController", "--out", str(out)]) == 2
    cap = capsys.readouterr()
    lines = [ln for ln in (cap.out + cap.err).splitlines() if ln.strip()]
    assert len(lines) == 1 and "controller.kind" in lines[0], lines
    assert not out.exists()


def test_sweep_records_a_system_exit_and_goes_on(plugin_dir):
    """A sweep whose plug-in raises SystemExit in compute(): that run is recorded (status
    invalid, the error in one line) and the sweep finishes with its table."""
    from mjnmpc.studies.sweep.run import run_sweep
    from mjnmpc.studies.sweep.spec import load_sweep

    class InProcess:
        def submit(self, fn, *args):
            from concurrent.futures import Future

            fut = Future()
            fut.set_result(fn(*args))
            return fut

    spec = plugin_dir / "s.toml"
    spec.write_text(
        'name = "exits"\nbase = "free"\nset = ["duration=3.0"]\n'
        '[grid]\n"controller.kind" = ["plug:Exits", "fixed"]\n'
    )
    s = run_sweep(load_sweep(spec), plugin_dir / "out", executor=InProcess())
    assert s["runs"] == 2 and (plugin_dir / "out" / "results.csv").is_file()
    recs = [json.loads(p.read_text()) for p in (plugin_dir / "out" / "runs").glob("*.json")]
    assert sorted(r["metrics"]["status"] for r in recs) == ["completed", "invalid"]
    assert any("SystemExit" in r["error"] for r in recs)


# -- wrong types through the API: one family ------------------------------------------------------
def _short_run():
    return mjnmpc.run(mjnmpc.load_scenario("free", {"duration": 1}))


def _nested(depth: int) -> dict:
    d: dict = {}
    for _ in range(depth):
        d = {"x": d}
    return d


WRONG = {
    "load_scenario(base_dir=5)": lambda: mjnmpc.load_scenario({"name": "x"}, base_dir=5),
    "override(base_dir=5)": lambda: mjnmpc.override(mjnmpc.load_scenario("free"), {}, base_dir=5),
    "deeply nested override": lambda: mjnmpc.load_scenario("free", {"path": _nested(5000)}),
    "deeply nested dict": lambda: mjnmpc.load_scenario(_nested(5000)),
    "paper_robot(5)": lambda: mjnmpc.paper_robot(5),
    "mjcf_robot(None)": lambda: mjnmpc.mjcf_robot(None),
    "robot_model(None)": lambda: __import__("mjnmpc.model").model.robot_model(None),
    "progress=5": lambda: mjnmpc.run("free", progress=5),
    "viewer='yes'": lambda: mjnmpc.run("free", viewer="yes"),
    "observers=5": lambda: mjnmpc.run("free", observers=5),
}


@pytest.mark.parametrize("case", sorted(WRONG))
def test_wrong_types_raise_one_family(case):
    """Each wrong type is an `MjnmpcError` (a `ConfigError`: field, value, what is allowed) in
    one line, never a builtin TypeError, AttributeError or RecursionError."""
    with pytest.raises(ConfigError) as e:
        WRONG[case]()
    assert "\n" not in str(e.value) and len(str(e.value)) < 400


@pytest.fixture(scope="module")
def short_run():
    return _short_run()


@pytest.mark.parametrize("out", [None, 5, "", 3.5])
def test_run_write_takes_only_a_path(short_run, out):
    """Run.write(None), Run.write(5): one ConfigError naming out_dir."""
    with pytest.raises(ConfigError, match="out_dir"):
        short_run.write(out)


def test_run_write_overwrite_must_be_a_bool(short_run, tmp_path):
    """overwrite="no" does not overwrite: a ConfigError, the earlier files untouched."""
    out = short_run.write(tmp_path / "o")
    before = (out / "metrics.json").read_bytes()
    with pytest.raises(ConfigError, match="overwrite"):
        short_run.write(out, overwrite="no")
    assert (out / "metrics.json").read_bytes() == before


def test_a_name_too_long_and_a_file_in_the_way_are_output_errors(short_run, tmp_path):
    """A 300-character folder name and plot() into a path that is a file: `OutputError` in one
    line (not OSError 36, not FileExistsError)."""
    with pytest.raises(OutputError, match="out_dir"):
        short_run.write(tmp_path / ("x" * 300))
    (tmp_path / "file").write_text("x")
    with pytest.raises(OutputError, match="out_dir"):
        short_run.plot(tmp_path / "file")
    with pytest.raises(ConfigError, match="out_dir"):
        short_run.plot(5)


def test_every_error_the_api_raises_is_an_mjnmpc_error():
    """The family: ConfigError, OutputError, ControllerError, RunInterrupted, SolverError and
    RenderError all derive from MjnmpcError, exported from mjnmpc.errors."""
    from mjnmpc import errors

    for name in (
        "ConfigError",
        "OutputError",
        "UnknownKeyError",
        "ControllerError",
        "RunInterrupted",
        "SolverError",
        "RenderError",
    ):
        assert issubclass(getattr(errors, name), MjnmpcError), name
