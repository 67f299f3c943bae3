"""The Python API (`mjnmpc.api`): the same metrics as the CLI, the examples run, the reference
builds, and ``import mjnmpc`` stays light and leaves the environment alone."""

import json
import math
import os
import re
import runpy
import subprocess
import sys
from ctypes.util import find_library
from pathlib import Path

import numpy as np
import pytest

import mjnmpc
from mjnmpc import api
from mjnmpc.errors import ConfigError, RenderError

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"
TIMINGS = {"wall_time_s", "realtime_factor", "solve_time_ms", "wall_time_split_s"}
OLD_EXPORTS = {  # what `mjnmpc` exported before the API, and where each lives
    "ArmModel": "mjnmpc.model",
    "ArmParams": "mjnmpc.robot.params",
    "ConfigError": "mjnmpc.errors",
    "Measurement": "mjnmpc.sim.plant",
    "MjnmpcError": "mjnmpc.errors",
    "MotorParams": "mjnmpc.robot.params",
    "PAPER_ARM": "mjnmpc.robot.params",
    "Plant": "mjnmpc.sim.plant",
    "RenderError": "mjnmpc.errors",
    "RobotDescription": "mjnmpc.robot.description",
    "RobotModel": "mjnmpc.model.base",
    "SolverError": "mjnmpc.errors",
    "SphereObstacle": "mjnmpc.world.obstacles",
    "mjcf_robot": "mjnmpc.robot.catalog",
    "paper_robot": "mjnmpc.robot.catalog",
}


def _cli(*args, env=None, cwd=None):
    return subprocess.run(
        [sys.executable, "-m", "mjnmpc.cli", *args],
        capture_output=True,
        text=True,
        env=env,
        cwd=cwd,
    )


def _comparable(metrics: dict) -> dict:
    """The metrics without timings; NaN as None (``metrics.json`` may hold either)."""

    def norm(v):
        if isinstance(v, float) and math.isnan(v):
            return None
        if isinstance(v, dict):
            return {k: norm(x) for k, x in v.items()}
        return v

    return {k: norm(v) for k, v in metrics.items() if k not in TIMINGS}


# -- import-time behaviour --------------------------------------------------------------------
@pytest.mark.parametrize("gl", ["egl", "nonsense", "osmesa"])
def test_import_is_light_and_changes_no_environment(gl):
    """After ``import mjnmpc`` none of MuJoCo, CasADi, matplotlib or the renderer is loaded and
    ``os.environ`` is unchanged, whatever MUJOCO_GL says."""
    code = (
        "import os, sys; env = dict(os.environ); import mjnmpc; "
        "print([m for m in ('mujoco', 'casadi', 'matplotlib', 'mjnmpc.viz.render', 'mjnmpc.viz.plot',"
        " 'mjnmpc.sim.loop') if m in sys.modules], dict(os.environ) == env)"
    )
    p = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        env=dict(os.environ, MUJOCO_GL=gl),
    )
    assert p.returncode == 0, p.stderr
    assert p.stdout.strip() == "[] True"


def test_every_exported_name_resolves_and_the_old_ones_are_the_same_objects():
    """Each name of ``mjnmpc.__all__`` loads on first use; the names exported before the API
    are the very objects of their modules; submodules still import (`from mjnmpc.robot import arm4dof as mjcf`)."""
    import importlib

    for name in mjnmpc.__all__:
        assert getattr(mjnmpc, name) is not None, name
    for name, module in OLD_EXPORTS.items():
        assert name in mjnmpc.__all__
        assert getattr(mjnmpc, name) is getattr(importlib.import_module(module), name), name
    assert mjnmpc.__version__ == "0.1.0"
    from mjnmpc.robot import arm4dof as mjcf  # a submodule, not a lazy name

    assert mjcf.__name__ == "mjnmpc.robot.arm4dof"
    with pytest.raises(AttributeError, match="did you mean 'simulate'"):
        mjnmpc.simulat  # noqa: B018


def test_mujoco_is_imported_only_through_the_guard():
    """Every project module imports MuJoCo as ``from mjnmpc._mujoco import mujoco``, so the
    MUJOCO_GL guard runs before MuJoCo loads (``from mujoco import x`` only after it)."""
    bad = []
    for path in (ROOT / "src" / "mjnmpc").rglob("*.py"):
        if path.name == "_mujoco.py":
            continue
        guarded = False
        for n, line in enumerate(path.read_text().splitlines(), 1):
            if re.match(r"\s*from mjnmpc\._mujoco import", line):
                guarded = True
            elif re.match(r"\s*import mujoco\b", line) or (
                re.match(r"\s*from mujoco\b", line) and not guarded
            ):
                bad.append(f"{path.relative_to(ROOT)}:{n}: {line.strip()}")
    assert not bad, bad


@pytest.mark.parametrize("gl", ["nonsense", "osmesa"])
def test_unusable_mujoco_gl_still_runs_and_only_rendering_complains(gl, tmp_path):
    """MUJOCO_GL naming no backend, or osmesa without libOSMesa: ``mjnmpc run`` completes, and
    rendering exits 2 with one line naming MUJOCO_GL (plain ``import mujoco`` dies instead)."""
    if gl == "osmesa" and find_library("OSMesa") is not None:
        pytest.skip("libOSMesa is installed here")
    env = dict(os.environ, MUJOCO_GL=gl)
    env.pop("PYOPENGL_PLATFORM", None)
    out = tmp_path / "run"
    p = _cli("run", "free", "--set", "duration=1", "--out", str(out), env=env)
    assert p.returncode == 0, p.stderr
    assert (out / "metrics.json").is_file()
    p = _cli("render", str(out), env=env)
    lines = p.stderr.strip().splitlines()
    assert p.returncode == 2 and len(lines) == 1 and "MUJOCO_GL" in lines[0], p.stderr


# -- the API against the CLI ------------------------------------------------------------------
@pytest.mark.parametrize(
    "name,sets,controller",
    [
        ("paper-workspace", [], None),
        ("paper-fuzzy", [], None),
        ("free", [], "fuzzy"),
        ("workcell", ["controller.R=1.3"], None),
    ],
)
def test_api_metrics_equal_the_cli(name, sets, controller, tmp_path):
    """`mjnmpc.run` gives the metrics of ``mjnmpc run NAME --set duration=5 ...`` (every key but
    the timings), in memory and in the metrics.json it writes."""
    sets = ["duration=5", *sets]
    args = ["run", name, "--out", str(tmp_path / "cli")]
    for s in sets:
        args += ["--set", s]
    if controller:
        args += ["--controller", controller]
    p = _cli(*args)
    assert p.returncode == 0, p.stderr
    cli = json.loads((tmp_path / "cli" / "metrics.json").read_text())

    run = mjnmpc.run(mjnmpc.load_scenario(name, sets), controller)
    run.write(tmp_path / "api")
    written = json.loads((tmp_path / "api" / "metrics.json").read_text())
    assert run.status == "completed" and run.metrics.samples == 10
    assert set(run.metrics) == set(cli)
    assert _comparable(run.metrics.to_dict()) == _comparable(cli)
    assert _comparable(written) == _comparable(cli)
    assert sorted(p.name for p in (tmp_path / "api").iterdir()) == sorted(
        p.name for p in (tmp_path / "cli").iterdir()
    )


# -- the examples and the docstrings ----------------------------------------------------------
def test_quickstart_example_runs_and_matches_the_cli(tmp_path):
    """examples/quickstart.py runs; its paper-workspace metrics are the CLI's for duration=10;
    it writes the run and its figures; its own controller tracks ``free`` within 5 mm RMS."""
    p = subprocess.run(
        [sys.executable, str(EXAMPLES / "quickstart.py"), str(tmp_path / "out")],
        capture_output=True,
        text=True,
        cwd=tmp_path,
    )
    assert p.returncode == 0, p.stderr
    ws = tmp_path / "out" / "paper-workspace"
    assert {"metrics.json", "log.npz", "plant.mjb.gz", "path.png"} <= {f.name for f in ws.iterdir()}
    assert "LookAhead" in p.stdout
    p = _cli("run", "paper-workspace", "--set", "duration=10", "--out", str(tmp_path / "cli"))
    assert p.returncode == 0, p.stderr
    cli = json.loads((tmp_path / "cli" / "metrics.json").read_text())
    assert _comparable(json.loads((ws / "metrics.json").read_text())) == _comparable(cli)
    mine = json.loads((tmp_path / "out" / "free-lookahead" / "metrics.json").read_text())
    assert mine["controller"] == "LookAhead" and mine["status"] == "completed"
    assert mine["invalid_commands"] == 0 and mine["rms_tracking_error_m"] < 5e-3


def test_compare_weights_example_runs(tmp_path):
    """examples/compare_weights.py prints one row per setting; without the obstacle term the
    links run into the obstacles, with R = 0.8 they at most graze one (paper-workspace, #17)."""
    p = subprocess.run(
        [sys.executable, str(EXAMPLES / "compare_weights.py"), "--duration", "20"],
        capture_output=True,
        text=True,
        cwd=tmp_path,
    )
    assert p.returncode == 0, p.stderr
    rows = {ln[:16].strip(): ln[16:].split() for ln in p.stdout.splitlines()[2:]}
    assert list(rows) == list(runpy.run_path(str(EXAMPLES / "compare_weights.py"))["SETTINGS"])
    assert int(rows["fixed, R = 0"][-1]) > 10 * max(int(rows["fixed, R = 0.8"][-1]), 1)


@pytest.mark.parametrize("module", [mjnmpc, api], ids=["mjnmpc", "mjnmpc.api"])
def test_module_docstring_example_runs(module, tmp_path):
    """The ``::`` example of the module docstring runs as written (the render line only where
    an OpenGL backend exists)."""
    block = []
    for line in module.__doc__.split("::\n", 1)[1].splitlines():
        if line.strip() and not line.startswith("    "):
            break  # the end of the indented literal block
        block.append(line[4:])
    code = "\n".join(block)
    from mjnmpc.viz import render

    try:
        render.choose_backend()
    except RenderError:
        code = "\n".join(ln for ln in code.splitlines() if ".render(" not in ln)
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    assert (tmp_path / "runs" / "quickstart" / "path.png").is_file()


def test_docstring_examples():
    """The ``>>>`` examples in `mjnmpc.api` hold."""
    import doctest

    assert doctest.testmod(api, optionflags=doctest.ELLIPSIS).failed == 0


def _docs_site(tmp_path: Path) -> Path:
    """The docs site: the one `.ci/run` built (``MJNMPC_SITE_DIR``), else built here with
    warnings as errors (``mkdocs build --strict``, the README's docs command)."""
    prebuilt = os.environ.get("MJNMPC_SITE_DIR")
    if prebuilt:
        return Path(prebuilt)
    pytest.importorskip(
        "mkdocs", reason="the docs extra is not installed: pip install -e '.[docs]'"
    )
    root = Path(__file__).resolve().parents[1]
    p = subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "-q", "-d", str(tmp_path / "site")],
        capture_output=True,
        text=True,
        cwd=root,
        env={**os.environ, "NO_MKDOCS_2_WARNING": "1"},
    )
    assert p.returncode == 0, p.stderr[-3000:]
    return tmp_path / "site"


def test_api_reference_covers_every_exported_name(tmp_path):
    """The docs site's API reference (mkdocstrings) documents every class and function of
    ``mjnmpc.__all__``, each with its docstring."""
    site = _docs_site(tmp_path)
    pages = "".join(p.read_text(encoding="utf-8") for p in (site / "reference").rglob("*.html"))
    names = [n for n in mjnmpc.__all__ if n != "__version__"]
    documented = [n for n in names if callable(getattr(mjnmpc, n))]  # classes and functions
    missing = [n for n in documented if not re.search(rf'id="mjnmpc[\w.]*\.{n}"', pages)]
    assert not missing, missing
    assert "Run a scenario in closed loop" in pages  # a docstring, rendered
    undocumented = [n for n in documented if not (getattr(mjnmpc, n).__doc__ or "").strip()]
    assert not undocumented, undocumented


# -- the API's own behaviour ------------------------------------------------------------------
def test_override_returns_a_new_scenario_and_leaves_the_old_one():
    """`override` re-validates ``raw`` with the change; the original scenario is unchanged."""
    sc = mjnmpc.load_scenario("paper-workspace")
    new = mjnmpc.override(sc, {"controller.R": 0.0, "obstacles.0.radius": 0.07})
    assert new.controller["R"] == 0.0 and new.obstacles[0].radius == 0.07
    assert sc.controller["R"] == 0.8 and sc.obstacles[0].radius == 0.05
    assert new.raw is not sc.raw and new.name == sc.name


def test_mapping_and_string_overrides_agree():
    """``{"key": value}`` (Python values) and ``["key=value"]`` (TOML text) are the same change."""
    strings = [
        "duration=3",
        "controller.R=1.3",
        'controller.kind="fuzzy"',
        "path.rectangle.size=[0.3, 0.2]",
        "obstacles.1.velocity=[0.0, 0.0, 0.001]",
    ]
    mapping = {
        "duration": 3,
        "controller.R": 1.3,
        "controller.kind": "fuzzy",
        "path.rectangle.size": np.array([0.3, 0.2]),
        "obstacles.1.velocity": (0.0, np.float64(0.0), 1e-3),
    }
    a = mjnmpc.load_scenario("paper-workspace", strings)
    b = mjnmpc.load_scenario("paper-workspace", mapping)
    assert a.raw == b.raw


def test_relative_files_resolve_against_the_scenario_folder(tmp_path, monkeypatch):
    """A bundled scenario with a mesh re-parses from any working directory; a dict finds its
    mesh with ``base_dir`` and names the field without it."""
    monkeypatch.chdir(tmp_path)
    sc = mjnmpc.load_scenario("workcell")
    assert len(mjnmpc.override(sc, {"duration": 1}).shapes) == 2
    folder = mjnmpc.bundled_scenarios()["workcell"].parent
    assert len(mjnmpc.load_scenario(sc.raw, base_dir=folder).shapes) == 2
    with pytest.raises(ConfigError, match=r"obstacles\[1\]"):
        mjnmpc.load_scenario(sc.raw)
    with pytest.raises(ConfigError, match="base_dir"):
        mjnmpc.load_scenario("workcell", base_dir=folder)


@pytest.mark.parametrize(
    "overrides,field",
    [
        ({"controller.Npp": 3}, "controller"),
        ({"duration": None}, "duration"),
        ({"duration": -1.0}, "duration"),
        (["duration"], "--set"),
        ([3], "overrides"),
    ],
)
def test_bad_overrides_are_one_line_config_errors(overrides, field):
    """A bad override raises `ConfigError` naming the field, on one line."""
    with pytest.raises(ConfigError) as exc:
        mjnmpc.load_scenario("free", overrides)
    assert field in str(exc.value) and len(str(exc.value).splitlines()) == 1


@pytest.fixture(scope="module")
def short_run():
    return mjnmpc.run(mjnmpc.load_scenario("paper-workspace", {"duration": 2}))


def test_metrics_and_log_are_read_only_records(short_run):
    """Metrics and log: attribute access to every key, nested tables too, read-only arrays,
    and `to_dict` an independent plain copy."""
    m, log = short_run.metrics, short_run.log
    assert m.rms_tracking_error_m == m["rms_tracking_error_m"] and m.samples == 4
    assert m.solve_time_ms.median == short_run.result.metrics["solve_time_ms"]["median"]
    assert log.q.shape == (4, 4) and set(log) == set(short_run.result.log)
    with pytest.raises(ValueError):
        log.q[0, 0] = 1.0
    with pytest.raises(AttributeError, match="read-only"):
        m.samples = 3
    with pytest.raises(AttributeError, match="rms_tracking_error_m"):
        m.rms_error  # noqa: B018
    d = m.to_dict()
    d["solve_time_ms"]["median"] = -1.0
    assert m.solve_time_ms.median != -1.0 and isinstance(d, dict)
    arrays = log.to_dict()
    arrays["q"][0, 0] = 99.0
    assert log.q[0, 0] != 99.0
    assert "paper-workspace" in repr(short_run) and "Metrics(" in repr(m)


def test_write_plot_and_render_paths(short_run, tmp_path):
    """write refuses a non-empty folder without overwrite; plot and render need a folder or a
    path, write the log privately when not written, and reject unknown options in one line."""
    (tmp_path / "busy").mkdir()
    (tmp_path / "busy" / "keep.txt").write_text("x")
    with pytest.raises(ConfigError, match="overwrite=True"):
        short_run.write(tmp_path / "busy")
    fresh = api.Run(short_run.scenario, short_run.result)
    with pytest.raises(ConfigError, match="out_dir"):
        fresh.plot()
    with pytest.raises(ConfigError, match="video_path"):
        fresh.render()
    with pytest.raises(ConfigError, match="did you mean 'speed'"):
        fresh.render(tmp_path / "v.mp4", sped=2)
    figs = fresh.plot(tmp_path / "figs")
    assert figs and all(f.parent == tmp_path / "figs" for f in figs)
    assert fresh.out_dir is None and not (tmp_path / "figs" / "log.npz").exists()
    assert fresh.write(tmp_path / "busy", overwrite=True) == tmp_path / "busy"
    assert (tmp_path / "busy" / "keep.txt").is_file() and fresh.out_dir == tmp_path / "busy"


class _Hold:
    """A duck-typed controller (no base class): zero volts."""

    period = 0.5

    def __init__(self, settings=None):
        self.settings = settings

    def reset(self, task):
        self.nq = task.robot.nq

    def compute(self, measurement):
        return np.zeros(self.nq)


def test_controllers_by_instance_and_class():
    """An instance or a class plugs in (any object with period, reset, compute); metrics name
    it; an object without reset() is one ConfigError."""
    sc = mjnmpc.load_scenario("free", {"duration": 1})
    r = mjnmpc.run(sc, _Hold())
    assert r.metrics.controller == "_Hold" and r.metrics.invalid_commands == 0
    assert np.all(r.log.voltages == 0)
    r = mjnmpc.run(sc, _Hold)
    assert r.metrics.controller == "_Hold" and r.status == "completed"
    with pytest.raises(ConfigError, match=r"reset\(\) method"):
        mjnmpc.run(sc, object())
    with pytest.raises(ConfigError, match="controller.kind"):
        mjnmpc.run(sc, "no-such-controller")
