"""Property-based: random and mutated scenario files either run or are rejected with exit 2 and
one line naming the problem -- never a traceback."""

import contextlib
import io
import json
import math
import os
import tempfile
from pathlib import Path

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mjnmpc.cli import main
from mjnmpc.scenario.load import bundled_scenarios

try:
    import tomllib
except ModuleNotFoundError:  # Python < 3.11
    import tomli as tomllib

BASE = tomllib.loads(Path(bundled_scenarios()["paper-workspace"]).read_text())
BASE["duration"] = 1.0  # two samples: every run that passes validation stays short
# options the bundled file leaves at their defaults, so that mutations reach them too
BASE["controller"].setdefault("rti", False)
BASE["controller"].setdefault("max_iter", 50)


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return (
            "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf") if math.isinf(v) else repr(v)
        )
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{json.dumps(k)} = {_toml_value(x)}" for k, x in v.items()) + " }"
    raise TypeError(v)


def to_toml(doc: dict) -> str:
    """A TOML document with every table inline (enough for any structure we generate)."""
    return "".join(f"{json.dumps(k)} = {_toml_value(v)}\n" for k, v in doc.items())


def _paths(node, prefix=()):
    """Every key path in a nested dict/list document."""
    items = (
        node.items()
        if isinstance(node, dict)
        else enumerate(node)
        if isinstance(node, list)
        else ()
    )
    for k, v in items:
        yield prefix + (k,)
        yield from _paths(v, prefix + (k,))


PATHS = sorted(_paths(BASE), key=str)
# Values a careless hand (or a script) writes. No huge durations or tiny periods: a valid but
# hour-long run would only test patience.
ODD = st.sampled_from(
    [
        -1,
        0,
        3,
        -0.5,
        0.0,
        0.25,
        0.5,
        2.0,
        float("nan"),
        float("inf"),
        -float("inf"),
        "x",
        "",
        "fuzzy",
        "fixed",
        "rk4",
        True,
        False,
        [],
        [0.1],
        [1, 2, 3],
        [0.7, 0.0, 0.15],
        ["a", "b", "c"],
        {},
        {"centre": [0, 0, 0]},
        {"centre": [0.7, 0.2, 0.1], "radius": 0.03},
    ]
)
KEYS = st.sampled_from(["durration", "Np", "Q", "radius", "centre", "kind", "speed", "x"])


def _mutate(doc, data, paths=PATHS, values=None, keys=None):
    """``doc`` with 1-3 of its ``paths`` set to odd ``values``, deleted, or given an odd key."""
    import copy

    values = ODD if values is None else values
    keys = KEYS if keys is None else keys
    doc = copy.deepcopy(doc)
    for _ in range(data.draw(st.integers(1, 3))):
        path = data.draw(st.sampled_from(paths))
        parent = doc
        try:
            for k in path[:-1]:
                parent = parent[k]
            action = data.draw(st.sampled_from(["set", "delete", "add"]))
            if action == "set":
                parent[path[-1]] = copy.deepcopy(data.draw(values))
            elif action == "delete":
                del parent[path[-1]]
            elif isinstance(parent, dict):
                parent[data.draw(keys)] = copy.deepcopy(data.draw(values))
        except (KeyError, IndexError, TypeError):
            pass  # an earlier mutation removed or retyped this path
    return doc


def _main(argv) -> int:
    """The CLI in-process; argparse's own errors leave by SystemExit(2) after one line."""
    try:
        return main(argv)
    except SystemExit as exc:
        return int(exc.code or 0)


def _run(text: str):
    with tempfile.TemporaryDirectory() as tmp:
        src = Path(tmp, "scenario.toml")
        src.write_text(text)
        out = Path(tmp, "out")
        err = io.StringIO()
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
            rc = _main(["run", str(src), "--out", str(out), "--set", "controller.codegen=false"])
        ran = (out / "log.npz").is_file() and (out / "metrics.json").is_file()
        return rc, err.getvalue(), ran


def _messages(stderr: str) -> list[str]:
    """stderr without progress lines and one-line warnings (a valid scenario may warn before a
    later step refuses it)."""
    return [
        ln
        for ln in stderr.splitlines()
        if ln.strip() and not ln.startswith("mjnmpc: warning: ") and not ln.startswith("  ")
    ]


def _check(rc, stderr, ran):
    if rc == 2:
        lines = _messages(stderr)
        assert len(lines) == 1 and lines[0].startswith("mjnmpc: error: "), stderr
        assert ": got " in lines[0] or "expected" in lines[0], lines[0]
    else:  # ran: completed (0) or ended on the failure-rate threshold (3), with outputs
        assert rc in (0, 3) and ran, (rc, stderr)


# CI runs a fixed set of examples (derandomize) so that a red build means a regression; a deeper
# campaign: MJNMPC_FUZZ_EXAMPLES=3000 python -m pytest tests/test_fuzz_scenarios.py
EXAMPLES = int(os.environ.get("MJNMPC_FUZZ_EXAMPLES", "0"))
DEEP = EXAMPLES > 0


@settings(
    max_examples=EXAMPLES or 80,
    deadline=None,
    derandomize=not DEEP,
    suppress_health_check=list(HealthCheck),
)
@given(st.data())
def test_mutated_scenarios_run_or_fail_cleanly(data):
    """Mutations of a valid scenario: changed values, deleted keys, unknown keys."""
    _check(*_run(to_toml(_mutate(BASE, data))))


@settings(
    max_examples=EXAMPLES or 40,
    deadline=None,
    derandomize=not DEEP,
    suppress_health_check=list(HealthCheck),
)
@given(st.one_of(st.text(max_size=200), st.binary(max_size=100).map(lambda b: b.decode("latin-1"))))
def test_random_text_is_rejected_cleanly(text):
    """Arbitrary text is not a scenario: exit 2 with one line (or, by luck, a valid one)."""
    _check(*_run(text))


@settings(
    max_examples=EXAMPLES or 40,
    deadline=None,
    derandomize=not DEEP,
    suppress_health_check=list(HealthCheck),
)
@given(st.text(min_size=0, max_size=40))
def test_random_overrides_are_rejected_cleanly(item):
    """``--set`` with arbitrary text: runs or exit 2 with one line."""
    with tempfile.TemporaryDirectory() as tmp:
        err = io.StringIO()
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
            rc = _main(
                [
                    "run",
                    "free",
                    "--out",
                    str(Path(tmp, "o")),
                    "--set",
                    "duration=0.5",
                    "--set",
                    "controller.codegen=false",
                    "--set",
                    item,
                ]
            )
        _check(rc, err.getvalue(), (Path(tmp, "o") / "log.npz").is_file())


def _path_base(name: str) -> dict:
    """A bundled scenario with a circle, spline or CSV path, short and with a given start (no
    IK: fast), its CSV file named by an absolute path."""
    import copy

    doc = tomllib.loads(Path(bundled_scenarios()[name]).read_text())
    doc["duration"] = 1.0
    doc["initial_joints"] = list(BASE["initial_joints"])
    if "csv" in doc["path"]:
        doc["path"]["csv"] = str(Path(bundled_scenarios()[name]).parent / doc["path"]["csv"])
    return copy.deepcopy(doc)


PATH_BASES = [_path_base(n) for n in ("circle", "spline", "trajectory")]
PATH_KEYS = sorted({p for b in PATH_BASES for p in _paths(b) if p[0] == "path"}, key=str)
PATH_ODD = st.sampled_from(
    [
        "yz",
        "xz",
        "ab",
        [0, 0, 0],
        [1.0, 0.0, 0.0],
        [0.7, 0.0, 0.0],
        0.15,
        -0.1,
        0.0,
        True,
        "figure-eight.csv",
        "nope.csv",
        [[0.7, 0, 0], [0.7, 0.1, 0]],
        [[0.7, 0, 0]],
    ]
)


@settings(
    max_examples=EXAMPLES or 30,
    deadline=None,
    derandomize=not DEEP,
    suppress_health_check=list(HealthCheck),
)
@given(st.data())
def test_mutated_new_paths_run_or_fail_cleanly(data):
    """Mutations of the circle, spline and CSV paths (values, deleted and added keys, another
    kind added): run or exit 2 with one line."""
    import copy

    doc = copy.deepcopy(data.draw(st.sampled_from(PATH_BASES)))
    paths = sorted(_paths(doc["path"], ("path",)), key=str)
    doc = _mutate(doc, data, paths)
    if data.draw(st.booleans()) and isinstance(doc.get("path"), dict):
        key = data.draw(st.sampled_from(["circle", "spline", "csv", "speed", "closed", "normal"]))
        doc["path"][key] = copy.deepcopy(data.draw(PATH_ODD))
    _check(*_run(to_toml(doc)))


def test_harness_runs_the_unmutated_scenario():
    """The fuzz harness itself: the unmutated base runs and writes its outputs (so a rejection
    above is the scenario's doing, not the harness's)."""
    rc, stderr, ran = _run(to_toml(BASE))
    assert rc == 0 and ran and _messages(stderr) == [] and "warning" not in stderr, stderr


# -- meshes (issue #18): NaN/inf vertices, degenerate, flat, huge, truncated and garbage files ---
def _mesh_bytes(data) -> tuple[bytes, str]:
    """A box mesh (binary STL, ASCII STL or OBJ) with random mutations."""
    import trimesh

    half = [data.draw(st.floats(0.005, 0.2)) for _ in range(3)]
    mesh = trimesh.creation.box(extents=2 * np.asarray(half))
    v, f = mesh.vertices.copy(), mesh.faces.copy()
    for _ in range(data.draw(st.integers(0, 3))):
        kind = data.draw(
            st.sampled_from(
                ["nan", "inf", "huge", "tiny", "flat", "degenerate", "duplicate", "drop"]
            )
        )
        i = data.draw(st.integers(0, len(v) - 1))
        if kind == "nan":
            v[i, data.draw(st.integers(0, 2))] = np.nan
        elif kind == "inf":
            v[i, data.draw(st.integers(0, 2))] = data.draw(st.sampled_from([np.inf, -np.inf]))
        elif kind == "huge":
            v[i] *= data.draw(st.sampled_from([1e3, 1e30, 1e300]))
        elif kind == "tiny":
            v *= 1e-9
        elif kind == "flat":
            v[:, data.draw(st.integers(0, 2))] = 0.0
        elif kind == "degenerate":
            f[data.draw(st.integers(0, len(f) - 1)), 1] = f[0, 0]
        elif kind == "duplicate":
            f = np.vstack([f, f[:1]])
        elif len(f) > 1:
            f = f[1:]
    fmt = data.draw(st.sampled_from(["stl", "ascii", "obj"]))
    with np.errstate(all="ignore"):
        m = trimesh.Trimesh(v, f, process=False)
        if fmt == "stl":
            raw = trimesh.exchange.stl.export_stl(m)
        elif fmt == "ascii":
            name = data.draw(st.binary(max_size=12)).replace(b"\n", b"")
            raw = (
                trimesh.exchange.stl.export_stl_ascii(m)
                .encode()
                .replace(b"solid", b"solid " + name, 1)
            )
        else:
            raw = trimesh.exchange.obj.export_obj(m).encode()
    damage = data.draw(st.sampled_from(["none", "none", "truncate", "append", "garbage", "empty"]))
    if damage == "truncate":
        raw = raw[: data.draw(st.integers(0, len(raw)))]
    elif damage == "append":
        raw += data.draw(st.binary(min_size=1, max_size=64))
    elif damage == "garbage":
        raw = data.draw(st.binary(max_size=400))
    elif damage == "empty":
        raw = b""
    return raw, "obj" if fmt == "obj" else "stl"


@settings(
    max_examples=EXAMPLES or 40,
    deadline=None,
    derandomize=not DEEP,
    suppress_health_check=list(HealthCheck),
)
@given(st.data())
def test_mutated_meshes_load_or_fail_cleanly(data):
    """Mutated mesh files: parse_shape gives a one-line ConfigError, or a shape MuJoCo compiles
    (its geom in a model) -- never another exception, never a hang (the cover is tested in
    test_shapes; here the loading and checks that guard it)."""
    from mjnmpc._mujoco import mujoco
    from mjnmpc.errors import ConfigError
    from mjnmpc.world.shapes import parse_shape

    raw, ext = _mesh_bytes(data)
    scale = data.draw(st.sampled_from([1.0, 0.001, 10.0, [1.0, 2.0, 0.5]]))
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp, f"m.{ext}")
        path.write_bytes(raw)
        try:
            shape = parse_shape(
                {"mesh": str(path), "pos": [0.5, -0.6, 0.4], "scale": scale}, "obstacles[0]", None
            )
        except ConfigError as exc:
            text = str(exc)
            assert "\n" not in text and text.startswith("obstacles[0]"), text
            assert "charset_normalizer" not in text
            return
    assert np.all(np.isfinite(shape.vertices))
    spec = mujoco.MjSpec()
    shape.add_to_spec(spec, "obstacle_0")
    spec.compile()


# -- sweep specs (issue #18): mutated specs are refused in one line up front, or expand -----------
SWEEP_BASE = {
    "name": "fz",
    "base": "free",
    "seed": 1,
    "draws": 2,
    "set": ["duration=0.5", "controller.codegen=false"],
    "random": {
        "controller.R": {"uniform": [0.0, 1.0]},
        "obstacles": {"choice": [[], [{"centre": [0.4, -0.6, 0.5], "radius": 0.03}]]},
    },
    "grid": {"controller.Np": [4, 5]},
    "settings": [{"label": "a", "set": ["controller.Q=10"]}, {"label": "b", "set": []}],
}
SWEEP_PATHS = sorted(_paths(SWEEP_BASE), key=str)
SWEEP_ODD = st.sampled_from(
    [
        -1,
        0,
        2,
        1e9,
        float("nan"),
        float("inf"),
        "x",
        "",
        "free",
        "nosuch",
        "duration",
        "duration=",
        "=1",
        "controller.Npp=3",
        "controller.R=nan",
        True,
        [],
        [1, 2],
        ["a", "b"],
        [[1, 2], [1, 2, 3]],
        [0.0, [1.0]],
        {"uniform": [0, 1]},
        {"uniform": ["a", "b"]},
        {"normal": [0, -1]},
        {"choice": []},
        {"choice": [{"a": 1}]},
        {"label": "a"},
        {"label": "b", "set": ["controller.R=0.1"]},
        [{"label": "a"}, {"label": "a"}],
        ["controller.R=0.5"],
        ["obstacles.0.radius=0.05"],
        ["obstacles.-1.radius=0.05"],
    ]
)
SWEEP_KEYS = st.sampled_from(
    ["drawz", "controller.Npp", "obstacles.0.radius", "path.speed", "uniform", "label", "x"]
)


@settings(
    max_examples=EXAMPLES or 40,
    deadline=None,
    derandomize=not DEEP,
    suppress_health_check=list(HealthCheck),
)
@given(st.data())
def test_mutated_sweep_specs_are_checked_cleanly(data):
    """Mutated sweep specs: load_sweep, expand and the up-front check give one ConfigError line
    or a sweep whose runs all have distinct ids and keys -- never another exception."""
    from mjnmpc.errors import ConfigError
    from mjnmpc.studies.sweep.spec import check_sweep, expand, load_sweep, run_key

    doc = _mutate(SWEEP_BASE, data, SWEEP_PATHS, SWEEP_ODD, SWEEP_KEYS)
    with tempfile.TemporaryDirectory() as tmp:
        src = Path(tmp, "s.toml")
        src.write_text(to_toml(doc))
        try:
            spec = load_sweep(src)
            runs = expand(spec)
            check_sweep(spec, runs)
        except ConfigError as exc:
            assert "\n" not in str(exc) and ": got " in str(exc), str(exc)
            return
    from mjnmpc.studies.sweep.spec import scenario_source

    data_, path_ = scenario_source(spec.base)
    keys = [run_key(data_, path_, r["overrides"]) for r in runs]
    assert len({r["id"] for r in runs}) == len(runs) and len(keys) == len(runs)
