"""Issue #18, bad input, output paths, damaged logs and sweep specs: every example of the issue
exits 2 with exactly one line on stdout and stderr combined, naming the field, before anything
runs -- or runs correctly. In-process (``mjnmpc.cli.main``), each case a parse, not a run."""

from __future__ import annotations

import gzip
import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from mjnmpc.cli import main

FAST = ["--set", "duration=0.5", "--set", "controller.codegen=false"]


def _run_argv(scenario: str, out, sets) -> list[str]:
    """``mjnmpc run SCENARIO --out OUT`` with FAST and one ``--set`` per item of ``sets``."""
    return ["run", scenario, "--out", str(out), *FAST, *(a for s in sets for a in ("--set", s))]


def _cli(argv) -> int:
    try:
        return main(list(argv))
    except SystemExit as exc:  # argparse's own errors
        return int(exc.code or 0)


def one_line_error(capsys, argv, field: str) -> str:
    """Run the CLI: exit 2 and exactly one line on stdout + stderr, 'mjnmpc: error: FIELD...'."""
    rc = _cli(argv)
    cap = capsys.readouterr()
    lines = [ln for ln in (cap.out + cap.err).splitlines() if ln.strip()]
    assert rc == 2, (rc, cap.out, cap.err)
    assert len(lines) == 1, lines
    assert lines[0].startswith(f"mjnmpc: error: {field}"), lines[0]
    assert "Traceback" not in cap.err
    return lines[0]


# -- bad scenario values: the examples, each a one-line error naming its field --------------
@pytest.mark.parametrize(
    "sets,field",
    [
        (['path.segment_times=["a", 1.0]'], "path.segment_times"),
        (["controller.Dp_range=[0, 1000]"], "controller.Dp_range"),  # was an OverflowError
        (["controller.Do_range=[0, 1000]"], "controller.Do_range"),
        (["controller.period=1e5"], "controller.period"),  # was a MemoryError
        (["controller.Np=1000000"], "controller.Np"),  # was still building after a minute
        (["controller.substeps=1000000"], "controller.substeps"),
        (["controller.max_iter=1e9"], "controller.max_iter"),
        (['name="a\\u0000b"'], "name"),  # a NUL in the name
        (['name="../../x"'], "name"),  # the default --out would escape runs/
        (['name="/tmp/abs"'], "name"),
        (["initial_joints=[1e10, 0, 0, 0]"], "initial_joints"),  # MuJoCo reset it, "completed"
        (["plant.mass_scale=1e300"], "plant.mass_scale"),
        (["plant.viscous_friction=[1e300, 0, 0, 0]"], "plant.viscous_friction"),
        (["plant.timestep=1.0"], "plant.timestep"),
        (["path.speed=1000"], "path.speed"),
        (["duration=1e9"], "duration"),
        (["path.rectangle.size=[1e30, 1e30]"], "path.rectangle.size"),  # numpy overflow warnings
        (
            ["obstacles=[{centre=[0.7, 0.0, -2.0], radius=0.05}]"],
            "obstacles[0].centre",
        ),  # under the floor
        (
            ["obstacles=[{centre=[0.0, 0.0, -0.3], radius=0.05}]"],
            "obstacles[0].centre",
        ),  # in the base
        (
            [
                "duration=3.0",
                "obstacles=[{centre=[0.7, 0.0, -0.5], radius=0.05, velocity=[-0.5, 0, 0]}]",
            ],
            "obstacles[0].velocity",
        ),  # drives through the base column
        (
            ["obstacles=[{centre=[0.7, 0.0, 0.1], radius=0.05, velocity=[100, 0, 0]}]"],
            "obstacles[0].velocity",
        ),
        (["obstacles=[{box=[10, 10, 10]}]"], "obstacles[0].box"),  # not "mesh in millimetres"
        (["obstacles=[{box=[2, 2, 2], scale=2.0}]"], "obstacles[0].box"),
        (["path.waypoints=[[0.7, 0.0], [0.7, 0.1]]", "path.rectangle={}"], "path"),  # 2-D points
        (["plant.dry_friction=1.0"], "plant.dry_friction"),  # was plant.viscous_friction: got None
        (["path.segment_times=[]"], "path.segment_times"),  # was reported as path.speed
        (['controller.kind="nosuch"'], "controller.kind"),  # came after the banner
        (['controller.kind="nosuch.module:Cls"'], "controller.kind"),
        (["obstacles.-1.radius=0.1"], "obstacles"),  # on a scenario without obstacles
        (["obstacles.x.radius=0.1"], "obstacles"),
        (['plant.mjcf="no-such-scene.xml"'], "plant.mjcf"),
    ],
)
def test_bad_scenario_values_are_one_line(capsys, tmp_path, sets, field):
    """Each bad value of the issue: exit 2, one line naming the field, no run (no outputs)."""
    argv = _run_argv("free", tmp_path / "o", sets)
    one_line_error(capsys, argv, field)
    assert not (tmp_path / "o").exists() or not any((tmp_path / "o").iterdir())


@pytest.mark.parametrize(
    "sets,field",
    [
        (["obstacles.-1.radius=0.1"], "--set"),  # was an AttributeError
        (["obstacles.x.radius=0.1"], "--set"),
        (["obstacles.5.radius=0.1"], "--set"),
        (["obstacles.0.radius.x=1"], "--set"),
        (["path.segment_times=[1e-6, 1e-6, 1e-6, 1e-6]", "path.speed=0.03"], "path.speed"),
    ],
)
def test_overrides_into_arrays_are_one_line(capsys, tmp_path, sets, field):
    """--set with a negative, non-numeric or out-of-range array index: one line naming --set."""
    argv = _run_argv("paper-workspace", tmp_path / "o", sets)
    one_line_error(capsys, argv, field)


@pytest.mark.parametrize(
    "sets,field",
    [
        (["plant.dry_friction=1.0"], "plant.dry_friction"),
        (["plant.dry_friction=[1, 2]"], "plant.dry_friction"),  # was reported as arm.*
        (["plant.viscous_friction=[1, 2]"], "plant.viscous_friction"),
        (["plant.viscous_friction=[-1, 0, 0, 0, 0, 0, 0]"], "plant.viscous_friction"),
    ],
)
def test_friction_errors_name_the_plant_field(capsys, tmp_path, sets, field):
    """Friction errors of an MJCF arm name plant.*, the field the user wrote."""
    argv = _run_argv("arm7-workcell", tmp_path / "o", sets)
    one_line_error(capsys, argv, field)


def test_segment_times_imply_a_bounded_speed(capsys, tmp_path):
    """Segment times that ask for more than the path speed bound are refused like path.speed."""
    path = "path={waypoints=[[0.7, -0.1, 0.0], [0.7, 0.1, 0.0]], segment_times=[1e-4]}"
    line = one_line_error(
        capsys,
        ["run", "free", "--out", str(tmp_path / "o"), *FAST, "--set", path],
        "path.segment_times",
    )
    assert "at most 10 m/s" in line


def test_empty_controller_option_is_refused(capsys, tmp_path):
    """--controller '' was silently ignored: now one line naming --controller."""
    line = one_line_error(
        capsys,
        ["run", "free", "--out", str(tmp_path / "o"), *FAST, "--controller", ""],
        "--controller",
    )
    assert "fixed, fuzzy" in line


def test_warnings_do_not_precede_an_error(capsys, tmp_path):
    """A scenario that warns (a path too fast for the motors) and then fails on --out leaves
    one line, the error: warnings are held until the input is checked."""
    (tmp_path / "file").write_text("x")
    one_line_error(
        capsys,
        ["run", "free", *FAST, "--set", "path.speed=5.0", "--out", str(tmp_path / "file" / "o")],
        "--out",
    )


def test_period_longer_than_duration_warns_in_one_line(tmp_path, capsys):
    """A period longer than the run is probably a smoke test: it runs, with one warning line."""
    assert (
        _cli(
            [
                "run",
                "free",
                "--out",
                str(tmp_path / "o"),
                "--set",
                "duration=0.2",
                "--set",
                "controller.codegen=false",
            ]
        )
        == 0
    )
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.startswith("mjnmpc: warning")]
    assert err == [
        "mjnmpc: warning: controller.period: 0.5 s is longer than duration 0.2 s: "
        "the run computes a single command"
    ]


def test_schema_gives_every_size_like_field_an_upper_bound():
    """Every integer and list of the scenario schema that sizes work has a maximum."""
    from mjnmpc.scenario.schema import scenario_json_schema

    s = scenario_json_schema()
    ctrl = s["$defs"]["FixedController"]["properties"]
    for key in ("Np", "Nc", "substeps", "max_iter", "period"):
        assert "maximum" in ctrl[key], key
    assert "maximum" in s["properties"]["duration"]
    assert "maxItems" in s["properties"]["obstacles"]
    assert s["$defs"]["PathTable"]["properties"]["waypoints"]["maxItems"] == 10_000


# -- plant.mjcf scenes whose joints differ from the arm's -------------------------------------------
@pytest.mark.parametrize(
    "extra",
    [
        '<body name="x" pos="1 1 0"><joint name="xb" type="ball"/><geom type="sphere" size="0.02" contype="0" conaffinity="0"/></body>',
        '<body name="x" pos="1 1 0"><freejoint name="xf"/><geom type="sphere" size="0.02" contype="0" conaffinity="0"/></body>',
        '<body name="x" pos="1 1 0"><joint name="xh" type="hinge"/><geom type="sphere" size="0.02" contype="0" conaffinity="0"/></body>',
    ],
    ids=["ball", "free", "fifth-hinge"],
)
def test_plant_scene_with_other_joints_is_one_line(capsys, tmp_path, extra):
    """A plant.mjcf scene with a ball joint, a free body or a fifth hinge ("could not broadcast
    (4,) into (7,)"): one line naming plant.mjcf; the scene resolves against the scenario file."""
    models = Path(__file__).resolve().parents[1] / "models"
    shutil.copy(models / "arm4dof.xml", tmp_path / "arm4dof.xml")
    scene = (models / "scene.xml").read_text().replace("</worldbody>", extra + "</worldbody>")
    (tmp_path / "scene.xml").write_text(scene)
    (tmp_path / "s.toml").write_text(
        "duration = 0.5\ninitial_joints = [-0.278, 0.925, -1.742, -0.218]\n[path]\n"
        'rectangle = { centre = [0.7, 0.0, 0.0], size = [0.4, 0.3], plane = "yz" }\n'
        'closed = true\n[plant]\nmjcf = "scene.xml"\n'
    )
    one_line_error(
        capsys, ["run", str(tmp_path / "s.toml"), "--out", str(tmp_path / "o")], "plant.mjcf"
    )


def test_plant_scene_resolves_against_the_scenario_file(tmp_path, monkeypatch):
    """plant.mjcf is relative to the scenario file, as meshes are (it used to resolve against
    the working directory)."""
    from mjnmpc.scenario.load import load_scenario

    models = Path(__file__).resolve().parents[1] / "models"
    (tmp_path / "case").mkdir()
    for name in ("arm4dof.xml", "scene.xml"):
        shutil.copy(models / name, tmp_path / "case" / name)
    (tmp_path / "case" / "s.toml").write_text(
        "duration = 0.5\ninitial_joints = [-0.278, 0.925, -1.742, -0.218]\n[path]\n"
        'rectangle = { centre = [0.7, 0.0, 0.0], size = [0.4, 0.3], plane = "yz" }\n'
        'closed = true\n[plant]\nmjcf = "scene.xml"\n'
    )
    (tmp_path / "elsewhere").mkdir()
    monkeypatch.chdir(tmp_path / "elsewhere")
    sc = load_scenario("../case/s.toml")
    assert Path(sc.robot.mjcf).resolve() == (tmp_path / "case" / "scene.xml").resolve()


# -- meshes -------------------------------------------------------------------------------------------
def _mesh_files(d: Path) -> dict:
    import trimesh

    box = trimesh.creation.box(extents=[0.05] * 3)
    text = trimesh.exchange.stl.export_stl_ascii(box)
    files = {"nonascii": text.replace("solid", "solid caf\xe9", 1).encode("latin-1")}
    for name, bad in (("nan", np.nan), ("inf", np.inf)):
        v = box.vertices.copy()
        v[0, 0] = bad
        files[name] = trimesh.exchange.stl.export_stl(trimesh.Trimesh(v, box.faces, process=False))
    files["garbage"] = bytes(range(256)) * 10
    files["empty"] = b""
    files["text"] = b"solid x\nthis is no mesh\nendsolid\n"
    out = {}
    for name, data in files.items():
        (d / f"{name}.stl").write_bytes(data)
        out[name] = d / f"{name}.stl"
    return out


@pytest.mark.parametrize("name", ["nan", "inf", "garbage", "empty", "text"])
def test_bad_mesh_files_are_one_line(capsys, tmp_path, name):
    """NaN or inf vertices (trimesh used to drop their faces first), garbage, empty and text
    files: one line naming the mesh, never "No module named 'charset_normalizer'"."""
    path = _mesh_files(tmp_path)[name]
    line = one_line_error(
        capsys,
        [
            "run",
            "free",
            "--out",
            str(tmp_path / "o"),
            *FAST,
            "--set",
            f'obstacles=[{{mesh="{path}", pos=[0.5, -0.6, 0.4]}}]',
        ],
        "obstacles[0].mesh",
    )
    assert "charset_normalizer" not in line and "module" not in line.lower()


def test_ascii_stl_with_a_non_ascii_name_loads(tmp_path):
    """A valid ASCII STL whose solid name has a non-ASCII byte is read (was refused with
    "No module named 'charset_normalizer'")."""
    from mjnmpc.world.shapes import parse_shape

    path = _mesh_files(tmp_path)["nonascii"]
    shape = parse_shape({"mesh": str(path), "pos": [0.5, -0.6, 0.4]}, "obstacles[0]", None)
    assert len(shape.faces) == 12 and np.allclose(np.ptp(shape.vertices, axis=0), 0.05)


@pytest.mark.parametrize(
    "subdivisions,faces", [(4, 5120), pytest.param(6, 81920, marks=pytest.mark.faults)]
)  # 82k: the STL (~5 s)
def test_mesh_cover_memory_does_not_grow_with_triangles(subdivisions, faces):
    """A fine mesh (the issue's 82k-triangle STL needed a 2.7 GiB allocation) is covered with
    bounded memory: its triangles are grouped, the cover still holds every hull vertex."""
    import tracemalloc

    import trimesh

    from mjnmpc.world.shapes import sphere_cover

    sphere = trimesh.creation.icosphere(subdivisions=subdivisions, radius=0.05)
    assert len(sphere.faces) == faces
    tracemalloc.start()
    cov = sphere_cover(sphere.vertices, sphere.faces, 8)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert peak < 200 << 20, peak  # bytes: the 82k mesh peaks near 100 MB (was 2.7 GiB)
    d = np.linalg.norm(sphere.vertices[:, None, :] - cov.centres[None], axis=2)
    assert np.all(np.min(d - cov.radii[None], axis=1) <= 1e-12)  # every vertex is covered


def test_mesh_file_size_has_a_bound(tmp_path, monkeypatch, capsys):
    """A mesh file past MAX_MESH_BYTES is refused before trimesh reads it."""
    import mjnmpc.world.shapes as shapes

    path = _mesh_files(tmp_path)["nonascii"]
    monkeypatch.setattr(shapes, "MAX_MESH_BYTES", 100)
    line = one_line_error(
        capsys,
        [
            "run",
            "free",
            "--out",
            str(tmp_path / "o"),
            *FAST,
            "--set",
            f'obstacles=[{{mesh="{path}", pos=[0.5, -0.6, 0.4]}}]',
        ],
        "obstacles[0].mesh",
    )
    assert "at most 0 MB" in line or "MB" in line


# -- output paths ----------------------------------------------------------------------------------
def test_out_below_a_regular_file_is_refused_before_running(capsys, tmp_path):
    """--out below a regular file: one line before the simulation (it used to run, then fail)."""
    (tmp_path / "f").write_text("keep")
    one_line_error(capsys, ["run", "free", *FAST, "--out", str(tmp_path / "f" / "o")], "--out")
    assert (tmp_path / "f").read_text() == "keep"


def test_out_without_room_is_refused_before_running(capsys, tmp_path, monkeypatch):
    """An output location without room for the estimated log: one line before simulating."""
    import shutil as sh

    import mjnmpc.runlog.write as output

    monkeypatch.setattr(
        output.shutil, "disk_usage", lambda p: sh._ntuple_diskusage(100 << 20, 100 << 20, 1000)
    )
    line = one_line_error(capsys, ["run", "free", *FAST, "--out", str(tmp_path / "o")], "--out")
    assert "MB free" in line


def test_enospc_while_writing_keeps_complete_files(capsys, tmp_path, monkeypatch):
    """A full disk while writing (simulated ENOSPC on metrics.json): one line naming the files
    kept; those are complete (log.npz loads), no temp file is left."""
    import errno

    import mjnmpc.runlog.write as output

    real = output.atomic_write

    def full(path, write, **kw):
        if Path(path).name == "metrics.json":
            raise OSError(errno.ENOSPC, "No space left on device")
        return real(path, write, **kw)

    monkeypatch.setattr(output, "atomic_write", full)
    out = tmp_path / "o"
    assert _cli(["run", "free", *FAST, "--out", str(out)]) == 2
    cap = capsys.readouterr()
    errors = [ln for ln in (cap.out + cap.err).splitlines() if ln.startswith("mjnmpc: error")]
    assert len(errors) == 1 and "Traceback" not in cap.err  # the run's banner precedes it
    line = errors[0]
    assert (
        line.startswith("mjnmpc: error: --out")
        and "No space left on device" in line
        and "kept: log.npz, plant.mjb.gz" in line
    )
    with np.load(out / "log.npz") as log:
        assert len(log["t"]) == 1
    assert sorted(p.name for p in out.iterdir()) == ["log.npz", "plant.mjb.gz"]


def test_the_space_message_tells_the_sizes_apart(capsys, tmp_path, monkeypatch):
    """Free space just below the need: the two sizes differ in the message (it used to read
    "about 13 MB free (it has 13 MB)")."""
    import re
    import shutil as sh

    import mjnmpc.runlog.write as output
    from mjnmpc.api import load_scenario

    need = int(output.estimate_log_bytes(load_scenario("free", ["duration=0.5"])) * 1.5)
    need += output.HEADROOM
    free = need - 40_000  # 0.04 MB short
    monkeypatch.setattr(
        output.shutil, "disk_usage", lambda p: sh._ntuple_diskusage(100 << 30, 0, free)
    )
    line = one_line_error(capsys, ["run", "free", *FAST, "--out", str(tmp_path / "o")], "--out")
    sizes = re.findall(r"([0-9.]+) MB", line)
    assert len(sizes) == 2 and sizes[0] != sizes[1], line


def test_overwrite_that_fails_keeps_the_earlier_run_whole(capsys, tmp_path, monkeypatch):
    """--overwrite onto an earlier run, the disk full while the new files are written
    (simulated ENOSPC on plant.mjb.gz): the earlier run stays whole (its metrics match its
    log), the new log is not left beside it, no hidden folder is left; one line says so."""
    import errno

    import mjnmpc.runlog.write as output

    out = tmp_path / "o"
    assert _cli(["run", "free", "--set", "controller.codegen=false", "--out", str(out)]) == 0
    earlier = {p.name: p.read_bytes() for p in out.iterdir()}
    real = output.atomic_write

    def full(path, write, **kw):
        if Path(path).name == "plant.mjb.gz":
            raise OSError(errno.ENOSPC, "No space left on device")
        return real(path, write, **kw)

    monkeypatch.setattr(output, "atomic_write", full)
    capsys.readouterr()
    assert _cli(["run", "free", *FAST, "--out", str(out), "--overwrite"]) == 2
    errors = [ln for ln in capsys.readouterr().err.splitlines() if ln.startswith("mjnmpc: error")]
    assert len(errors) == 1 and "kept whole" in errors[0], errors
    assert {p.name: p.read_bytes() for p in out.iterdir()} == earlier


def test_overwrite_replaces_the_earlier_run(capsys, tmp_path):
    """--overwrite onto an earlier run of another length: the folder then holds the new run
    only (metrics, log and plant of the same run), no hidden folder left."""
    out = tmp_path / "o"
    assert _cli(["run", "free", "--set", "controller.codegen=false", "--out", str(out)]) == 0
    assert _cli(["run", "free", *FAST, "--out", str(out), "--overwrite"]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["log.npz", "metrics.json", "plant.mjb.gz"]
    m = json.loads((out / "metrics.json").read_text())
    with np.load(out / "log.npz") as log:
        assert m["samples"] == len(log["t"]) == 1


def test_bad_input_creates_no_folder(capsys, tmp_path):
    """--out a/b/c with a bad --video: one line, and a, b, c are not created; nor is --out for
    a scenario whose controller cannot be built."""
    out = tmp_path / "a" / "b" / "c"
    one_line_error(capsys, ["run", "free", *FAST, "--out", str(out), "--video", "x.txt"], "--video")
    assert not (tmp_path / "a").exists()
    argv = ["run", "free", *FAST, "--out", str(out), "--controller", "json:JSONDecoder"]
    one_line_error(capsys, argv, "controller.kind")
    assert not (tmp_path / "a").exists()


def test_unnamed_motors_are_named_for_validate_ik_and_run(capsys, tmp_path):
    """An arm whose <motor>s have no names is read the same way by validate, ik and run (#24:
    unnamed elements work; they used to pass validate and ik, then fail the run after its
    output folder was made): each is named after its joint, and the run completes."""
    import re
    from importlib import resources

    xml = (resources.files("mjnmpc.robot") / "bundled" / "arm7dof.xml").read_text()
    (tmp_path / "arm.xml").write_text(re.sub(r'<motor name="[^"]*"', "<motor", xml))
    toml = (resources.files("mjnmpc.scenario") / "bundled" / "arm7-workcell.toml").read_text()
    (tmp_path / "s.toml").write_text(
        toml.replace('robot = "arm7dof"', 'robot = { mjcf = "arm.xml" }')
    )
    out = tmp_path / "o"
    assert main(["validate", "--robot", str(tmp_path / "arm.xml"), "--samples", "3"]) == 0
    assert main(["run", str(tmp_path / "s.toml"), *FAST, "--out", str(out)]) == 0
    assert (out / "metrics.json").is_file()
    capsys.readouterr()


def test_run_video_refuses_an_existing_file(capsys, tmp_path):
    """run --video FILE over an existing file needs --overwrite (as render), before running."""
    video = tmp_path / "v.mp4"
    video.write_bytes(b"old")
    one_line_error(
        capsys,
        ["run", "free", *FAST, "--out", str(tmp_path / "o"), "--video", str(video)],
        "--video",
    )
    assert video.read_bytes() == b"old"


def test_overwrite_removes_an_earlier_runs_figures(tmp_path, capsys):
    """--overwrite replaces the run: an earlier run's figures and video do not stay beside the
    new log; files mjnmpc does not write are kept."""
    out = tmp_path / "o"
    out.mkdir()
    for name in ("path.png", "weights.png", "video.mp4", "notes.txt"):
        (out / name).write_text("old")
    assert _cli(["run", "free", *FAST, "--out", str(out), "--overwrite"]) == 0
    assert sorted(p.name for p in out.iterdir()) == [
        "log.npz",
        "metrics.json",
        "notes.txt",
        "plant.mjb.gz",
    ]


# -- damaged logs ------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    """One real run (free, 1 s, two samples): the source of the damaged logs below."""
    out = tmp_path_factory.mktemp("run") / "r"
    assert (
        _cli(
            [
                "run",
                "free",
                "--set",
                "duration=1.0",
                "--set",
                "controller.codegen=false",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    return out


DAMAGE = {
    "missing t_fine": lambda L: L.pop("t_fine"),
    "1-D q_fine": lambda L: L.__setitem__("q_fine", L["q_fine"].ravel()),
    "short q_fine": lambda L: L.__setitem__("q_fine", L["q_fine"][:3]),
    "NaN t_fine": lambda L: L.__setitem__("t_fine", L["t_fine"] * np.nan),
    "NaN q_fine": lambda L: L["q_fine"].__setitem__((0, 0), np.nan),
    "string t_fine": lambda L: L.__setitem__("t_fine", np.array(["a"] * len(L["t_fine"]))),
    "huge t_fine": lambda L: L.__setitem__("t_fine", L["t_fine"] * 1e12),
    "decreasing t_fine": lambda L: L.__setitem__("t_fine", L["t_fine"][::-1].copy()),
    "object array": lambda L: L.__setitem__("q", np.array([None] * 2, dtype=object)),
    "2-D t": lambda L: L.__setitem__("t", L["t"][:, None]),
    "q rows differ": lambda L: L.__setitem__("q", L["q"][:1]),
}


def _damaged(src: Path, dst: Path, damage) -> Path:
    shutil.copytree(src, dst)
    with np.load(src / "log.npz") as f:
        log = {k: f[k] for k in f.files}
    damage(log)
    np.savez(dst / "log.npz", **log)
    return dst


@pytest.mark.parametrize("cmd", ["plot", "render"])
@pytest.mark.parametrize("what", sorted(DAMAGE))
def test_damaged_logs_are_one_line(capsys, tmp_path, run_dir, cmd, what):
    """plot and render on a log with a missing, 1-D, short, NaN, string, huge or otherwise
    inconsistent array: one line naming LOG_DIR, no traceback, no hang."""
    d = _damaged(run_dir, tmp_path / "d", DAMAGE[what])
    one_line_error(
        capsys,
        [cmd, str(d), "--out", str(tmp_path / ("v.mp4" if cmd == "render" else "figs"))],
        "LOG_DIR",
    )


def test_truncated_and_garbage_npz_are_one_line(capsys, tmp_path, run_dir):
    """A truncated log.npz and one that is not a zip: one line each."""
    for i, data in enumerate([(run_dir / "log.npz").read_bytes()[:500], b"not a zip"]):
        d = tmp_path / f"d{i}"
        shutil.copytree(run_dir, d)
        (d / "log.npz").write_bytes(data)
        one_line_error(capsys, ["plot", str(d), "--out", str(tmp_path / "f")], "LOG_DIR")


@pytest.mark.parametrize("what", ["garbage", "damaged body"])
def test_corrupt_plant_is_an_error_not_a_version_fallback(capsys, tmp_path, run_dir, what):
    """A corrupt plant.mjb.gz is one line naming it (it used to fall back to the paper arm with
    a warning blaming another MuJoCo version); MuJoCo's own complaint is not printed."""
    d = tmp_path / "d"
    shutil.copytree(run_dir, d)
    if what == "garbage":
        data = b"garbage" * 100
    else:
        b = bytearray(gzip.decompress((run_dir / "plant.mjb.gz").read_bytes()))
        b[200:4000] = b"\xff" * 3800
        data = bytes(b)
    (d / "plant.mjb.gz").write_bytes(gzip.compress(data))
    line = one_line_error(capsys, ["plot", str(d), "--out", str(tmp_path / "f")], "LOG_DIR")
    assert "plant.mjb.gz" in line and "version" not in line


def test_undamaged_log_still_plots(tmp_path, run_dir):
    """The checks pass a real log: plot writes its figures."""
    assert _cli(["plot", str(run_dir), "--out", str(tmp_path / "f")]) == 0
    assert (tmp_path / "f" / "path.png").stat().st_size > 1000


# -- sweep specs --------------------------------------------------------------------------------------
SPECS = {
    "missing base": ('base = "nosuch"\n', "base"),
    "bad base": ('base = "BAD.toml"\n', "base"),
    "override without =": ('base = "free"\nset = ["duration"]\n', "set[0]"),
    "setting override without =": (
        'base = "free"\n[[settings]]\nlabel = "a"\nset = ["controller.R"]\n',
        "settings[0].set[0]",
    ),
    "misspelled grid key": (
        'base = "free"\n[grid]\n"controller.Npp" = [4, 5]\n',
        'grid."controller.Npp"',
    ),
    "misspelled random key": (
        'base = "free"\ndraws = 2\n[random]\n"controler.R" = { uniform = [0, 1] }\n',
        'random."controler.R"',
    ),
    "uniform nan": (
        'base = "free"\ndraws = 2\n[random]\n"controller.R" = { uniform = [nan, 1] }\n',
        'random."controller.R"',
    ),
    "uniform strings": (
        'base = "free"\ndraws = 2\n[random]\n"controller.R" = { uniform = ["a", "b"] }\n',
        'random."controller.R"',
    ),
    "uniform ragged": (
        'base = "free"\ndraws = 2\n[random]\n"obstacles.0.centre" = '
        "{ uniform = [[0.5, 0.1], [0.6, [0.2], 0.3]] }\n",
        'random."obstacles.0.centre"',
    ),
    "set of numbers": ('base = "free"\nset = [1, 2]\n', "set[0]"),
    "set invalid for every run": ('base = "free"\nset = ["duration=-1"]\n', "set"),
    "setting invalid for every run": (
        'base = "free"\n[[settings]]\nlabel = "a"\nset = ["controller.Np=0"]\n',
        "settings[0].set",
    ),
    "too many runs": (
        'base = "free"\ndraws = 100000\n[random]\n"controller.R" = { uniform = [0, 1] }\n'
        '[grid]\n"controller.Np" = [4, 5]\n',
        "sweep",
    ),
}


@pytest.mark.parametrize("what", sorted(SPECS))
def test_sweep_specs_that_cannot_work_are_one_line(capsys, tmp_path, what):
    """Specs that used to exit 0 with every run invalid, or a traceback: exit 2, one line, before
    any run (no runs/ written)."""
    text, field = SPECS[what]
    (tmp_path / "BAD.toml").write_text("duration = -1\n")
    (tmp_path / "s.toml").write_text(text)
    one_line_error(
        capsys,
        ["sweep", str(tmp_path / "s.toml"), "--out", str(tmp_path / "o"), "--workers", "1"],
        field,
    )
    assert not list((tmp_path / "o").glob("runs/*.json"))


def _results(d: Path, text: str) -> Path:
    d.mkdir()
    (d / "results.csv").write_text(text)
    return d


def test_sweep_summary_of_a_foreign_csv_is_one_line(capsys, tmp_path):
    """A results.csv that mjnmpc did not write (other columns, a draw that is no integer)."""
    d = _results(tmp_path / "a", "x,y\n1,2\n")
    one_line_error(capsys, ["sweep-summary", str(d)], "SWEEP_DIR")
    cols = "id,draw,setting,status,rms_tracking_error_m,rms_tracking_error_away_m,collisions,min_clearance_m\n"
    d = _results(tmp_path / "b", cols + "a,zero,s,completed,1,1,0,1\n")
    one_line_error(capsys, ["sweep-summary", str(d)], "SWEEP_DIR")


def test_sweep_summary_of_an_all_invalid_sweep(capsys, tmp_path):
    """An all-invalid sweep summarises (no valid draw) and plots without a traceback (the log
    scale of the plot had no positive value)."""
    cols = "id,draw,setting,status,rms_tracking_error_m,rms_tracking_error_away_m,collisions,min_clearance_m,error\n"
    d = _results(
        tmp_path / "a",
        cols + "d0000-g00-s0,0,fuzzy,invalid,,,,,bad\nd0000-g00-s1,0,fixed,invalid,,,,,bad\n",
    )
    assert _cli(["sweep-summary", str(d)]) == 0
    out = capsys.readouterr().out
    assert out.startswith("2 runs: 1 draws x 1 grid points x 2 settings; 0 of 1 draw x grid")
    assert (d / "summary.png").stat().st_size > 1000


def test_sweep_summary_unknown_baseline_is_one_line(capsys, tmp_path):
    """sweep-summary --baseline nosuch: one line with the settings there are."""
    cols = "id,draw,setting,status,rms_tracking_error_m,rms_tracking_error_away_m,collisions,min_clearance_m\n"
    d = _results(tmp_path / "a", cols + "d0000-g00-s0,0,fixed,completed,0.01,0.01,0,0.1\n")
    line = one_line_error(capsys, ["sweep-summary", str(d), "--baseline", "nosuch"], "--baseline")
    assert "['fixed']" in line


def test_sweep_on_a_locked_directory_is_refused(capsys, tmp_path):
    """A second sweep on a directory a running sweep holds: one line, nothing done twice."""
    from mjnmpc.studies.sweep.pool import SweepLock

    (tmp_path / "s.toml").write_text('base = "free"\nset = ["duration=0.5"]\n')
    out = tmp_path / "o"
    (out / "runs").mkdir(parents=True)
    with SweepLock(out):
        line = one_line_error(
            capsys, ["sweep", str(tmp_path / "s.toml"), "--out", str(out)], "--out"
        )
    assert "no other sweep" in line and not list((out / "runs").glob("*.json"))


def test_sweep_reruns_crashed_runs_and_edited_specs(tmp_path):
    """Resume keys each run by its resolved scenario: a crashed run is retried, a run whose
    overrides changed (another ``set``) is rerun, an unchanged one is kept."""
    from mjnmpc.studies.sweep.run import run_sweep
    from mjnmpc.studies.sweep.spec import load_sweep

    class InProcess:
        def submit(self, fn, *args):
            from concurrent.futures import Future

            fut = Future()
            fut.set_result(fn(*args))
            return fut

    spec_text = (
        'name = "k"\nbase = "free"\nset = ["duration=0.5", "controller.codegen=false"]\n'
        '[grid]\n"controller.R" = [0.0, 0.5]\n'
    )
    (tmp_path / "s.toml").write_text(spec_text)
    out = tmp_path / "o"
    s = run_sweep(load_sweep(tmp_path / "s.toml"), out, executor=InProcess())
    assert s["ran"] == 2
    rec = json.loads((out / "runs" / "d0000-g00-s0.json").read_text())
    rec["metrics"] = {"status": "crashed"}  # as a BrokenProcessPool left it
    (out / "runs" / "d0000-g00-s0.json").write_text(json.dumps(rec))
    s = run_sweep(load_sweep(tmp_path / "s.toml"), out, executor=InProcess())
    assert s["ran"] == 1 and s["skipped"] == 1 and s["counts"]["completed"] == 1
    (tmp_path / "s.toml").write_text(
        spec_text.replace('"controller.R" = [0.0, 0.5]', '"controller.R" = [0.0, 0.8]')
    )
    s = run_sweep(load_sweep(tmp_path / "s.toml"), out, executor=InProcess())
    assert s["ran"] == 1 and s["skipped"] == 1  # only the changed grid point
    import csv

    with open(out / "results.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert [r["param:controller.R"] for r in rows] == ["0.0", "0.8"]


# -- size-like options and files ------------------------------------------------------------------
@pytest.mark.parametrize(
    "argv,field",
    [
        (["validate", "--samples", "1000000000"], "--samples"),
        (["sweep", "robustness", "--workers", "100000"], "--workers"),
        (["run", "free", *FAST, "--video", "--speed", "1e-9"], "--speed"),  # 1e13 frames: a hang
    ],
)
def test_size_like_options_have_bounds(capsys, tmp_path, argv, field):
    """Options that size the work have upper bounds: one line, before anything runs."""
    one_line_error(
        capsys, [*argv, "--out", str(tmp_path / "o")] if argv[0] != "validate" else argv, field
    )


def test_render_speed_bound(capsys, tmp_path, run_dir):
    """render --speed 1e-9 asked for 1e13 frames: one line before the first frame."""
    one_line_error(
        capsys,
        ["render", str(run_dir), "--out", str(tmp_path / "v.mp4"), "--speed", "1e-9"],
        "--speed",
    )


def test_oversized_scenario_and_csv_files(capsys, tmp_path, monkeypatch):
    """A scenario file or a CSV trajectory past its size bound: one line naming it."""
    import mjnmpc.scenario.load as scenario
    import mjnmpc.world.trajectory as reference

    monkeypatch.setattr(scenario, "MAX_FILE_BYTES", 10)
    one_line_error(capsys, ["run", "free", *FAST, "--out", str(tmp_path / "o")], "scenario")
    monkeypatch.undo()
    monkeypatch.setattr(reference, "MAX_CSV_ROWS", 5)
    one_line_error(capsys, ["run", "trajectory", *FAST, "--out", str(tmp_path / "o")], "path.csv")
