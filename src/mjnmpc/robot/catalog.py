"""Where robot descriptions come from: the paper's arm (`paper_robot`), any MJCF arm
(`mjcf_robot`), the bundled ones by name (`bundled_robots`, `robot_named`), and the files of
``models/`` (`model_files`, `write_models`)."""

from __future__ import annotations

import hashlib
from collections.abc import Sequence
from importlib import resources
from os import PathLike
from pathlib import Path

import numpy as np

from mjnmpc.errors import ConfigError
from mjnmpc.robot import arm4dof as gen
from mjnmpc.robot.description import (
    BASE_RADIUS,
    DEFAULT_SITE,
    ArmOptions,
    RobotDescription,
    RobotScene,
)
from mjnmpc.robot.params import PAPER_ARM, PLANT_TIMESTEP, ArmParams

__all__ = [
    "bundled_robots",
    "paper_robot",
    "mjcf_robot",
    "robot_named",
    "model_files",
    "write_models",
]


def bundled_robots() -> dict[str, Path | None]:
    """Robot names a scenario may give as ``robot = "NAME"``: the paper's arm (closed form, no
    file) and the MJCF arms shipped in ``mjnmpc/robot/bundled/``."""
    root = resources.files("mjnmpc.robot") / "bundled"
    out: dict[str, Path | None] = {"arm4dof": None}
    for p in sorted(root.iterdir() if root.is_dir() else (), key=str):
        if str(p).endswith(".xml"):
            out[Path(str(p)).stem] = Path(str(p))
    return out


def _floor(model) -> float | None:
    """The height of an upward plane geom of the world body (the floor), if there is one."""
    from mjnmpc._mujoco import mujoco

    zs = [
        float(model.geom_pos[g][2])
        for g in range(model.ngeom)
        if model.geom_bodyid[g] == 0
        and model.geom_type[g] == mujoco.mjtGeom.mjGEOM_PLANE
        and np.allclose(model.geom_quat[g], [1, 0, 0, 0])
    ]
    return max(zs) if zs else None


def _reach(model, twin) -> tuple[tuple[float, float, float], float]:
    """The first joint's anchor and an upper bound of the tool's distance from it: the lengths
    of the rigid links between consecutive joint anchors along the chain to the tool site (at
    the reference posture: hinges keep them), plus every slide joint's travel."""
    from mjnmpc._mujoco import mujoco

    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    j0 = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, twin.joint_names[0])
    x, y, z = (float(c) for c in data.xanchor[j0])
    s = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, twin.site)
    chain: list[int] = []  # the joints from the tool back to the base
    b = int(model.site_bodyid[s])
    while b > 0:
        chain += reversed(range(model.body_jntadr[b], model.body_jntadr[b] + model.body_jntnum[b]))
        b = int(model.body_parentid[b])
    point, total = data.site_xpos[s], 0.0
    for j in chain:
        total += float(np.linalg.norm(point - data.xanchor[j]))
        point = data.xanchor[j]
        if model.jnt_type[j] == mujoco.mjtJoint.mjJNT_SLIDE:
            lo, hi = model.jnt_range[j] if model.jnt_limited[j] else (-1.0, 1.0)
            total += float(max(abs(lo), abs(hi)))
        if j == j0:
            break
    return (x, y, z), total


def robot_named(
    name: str, site: str = DEFAULT_SITE, *, field_: str = "--robot"
) -> RobotDescription:
    """A bundled robot by name (`bundled_robots`), or an MJCF file by path."""
    if not isinstance(name, str) or not name:
        raise ConfigError(field_, name, "a bundled robot's name or the path of an arm file")
    bundled = bundled_robots()
    if name in bundled:
        path = bundled[name]
        return paper_robot() if path is None else mjcf_robot(path, site)
    return mjcf_robot(name, site, field_=field_)


def paper_robot(
    arm: ArmParams = PAPER_ARM, mjcf_path: str | Path | None = None, *, mass_scale: float = 1.0
) -> RobotDescription:
    """The paper's 4-DOF arm (closed form), optionally in a user scene that contains it;
    ``mass_scale`` multiplies the plant's link masses only."""
    if not isinstance(arm, ArmParams):  # a wrong type is one line, not an AttributeError
        raise ConfigError("arm", type(arm).__name__, "an ArmParams (mjnmpc.PAPER_ARM or a variant)")
    key = (
        hashlib.sha256(Path(mjcf_path).read_bytes()).hexdigest()
        if mjcf_path and Path(mjcf_path).is_file()
        else ""
    )
    vmax = np.asarray(arm.motor.V_max)
    if mjcf_path:
        scene = RobotScene(path=Path(mjcf_path), field="plant.mjcf")
    else:
        plant_arm = arm if mass_scale == 1.0 else arm.with_mass_scale(float(mass_scale))
        scene = RobotScene(xml=lambda: gen.standalone_scene_xml(plant_arm), field="plant.mjcf")
    return RobotDescription(
        name="arm4dof",
        nq=4,
        joint_names=gen.JOINT_NAMES,
        actuator_names=gen.ACTUATOR_NAMES,
        site=gen.EE_SITE,
        capsule_geoms=gen.COLLISION_GEOMS,
        ctrl_range=np.stack([-vmax, vmax], axis=1),
        reach=arm.reach,
        floor_z=-arm.lengths[0],
        base_column=(BASE_RADIUS, -arm.lengths[0], 0.0),
        arm=arm,
        mjcf=Path(mjcf_path) if mjcf_path else None,
        mass_scale=float(mass_scale),
        scene=scene,
        _key=key,
    )


def _vector(name: str, v, n: int, lo: float = 0.0):
    """A per-joint list of ``n`` finite numbers >= lo (> 0 for speeds), or None."""
    if v is None:
        return None
    try:
        a = np.asarray(v, dtype=float)
    except (TypeError, ValueError):
        a = np.zeros(0)
    speed = name == "robot.max_joint_speed"
    if (
        a.shape != (n,)
        or not np.all(np.isfinite(a))
        or np.any(a < lo)
        or (speed and np.any(a <= 0))
    ):
        raise ConfigError(
            name,
            v,
            f"a list of {n} numbers > 0 [rad/s or m/s]"
            if speed
            else f"a list of {n} numbers >= {lo}",
        )
    return tuple(float(x) for x in a)


def _home(model, ranges: np.ndarray) -> np.ndarray:
    """The ``home`` keyframe (else the first, else qpos0), moved inside the joint ranges where
    it lies outside them (to the nearer end, `SETPOINT_MARGIN` inside)."""
    from mjnmpc._mujoco import mujoco
    from mjnmpc.robot.actuators import SETPOINT_MARGIN

    k = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_KEY, "home")
    if k < 0 and model.nkey:
        k = 0
    q = (model.key_qpos[k] if k >= 0 else model.qpos0).copy()
    lo, hi = ranges[:, 0], ranges[:, 1]
    finite = np.isfinite(lo) & np.isfinite(hi)
    mid = np.where(finite, (np.where(finite, lo, 0) + np.where(finite, hi, 0)) / 2, q)
    inner_lo = np.where(finite, np.minimum(lo + SETPOINT_MARGIN, mid), lo + SETPOINT_MARGIN)
    inner_hi = np.where(finite, np.maximum(hi - SETPOINT_MARGIN, mid), hi - SETPOINT_MARGIN)
    return np.where(q < lo, inner_lo, np.where(q > hi, inner_hi, q))


def _joint_speeds(path: Path, joints, given, n: int):
    """Eq. (14) bounds: the scenario's, else a URDF's ``<limit velocity>`` where every joint
    has one, else None."""
    ws = _vector("robot.max_joint_speed", given, n)
    if ws is not None:
        return np.asarray(ws)
    from mjnmpc.robot.urdf import is_urdf, urdf_joint_speeds

    if is_urdf(path):
        speeds = urdf_joint_speeds(path)
        if all(j in speeds for j in joints):
            return np.array([speeds[j] for j in joints])
    return None


def mjcf_robot(
    path: str | Path,
    site: str = DEFAULT_SITE,
    *,
    field_: str = "robot.mjcf",
    max_joint_speed: Sequence[float] | None = None,
    viscous_friction: Sequence[float] | None = None,
    dry_friction: Sequence[float] | None = None,
    mass_scale: float = 1.0,
    tool_offset: Sequence[float] | None = None,
    capsules: str | Path | None = None,
    timestep: float = PLANT_TIMESTEP,
) -> RobotDescription:
    """Any MJCF or URDF arm as it comes (`mjnmpc.robot.prepare`): its tool ``site`` (a site or
    a body / link, ``tool_offset`` [m] in its frame), the joints from the root to it planned and
    the others frozen, its actuators read (`mjnmpc.robot.actuators`: what holds it between
    samples, for a plant stepping at ``timestep`` [s]), collision capsules fitted where it has
    none (or read from ``capsules``); what is out of scope is refused in one line."""
    path = _arm_path(path, field_)
    from mjnmpc.robot.actuators import choose_drive, read_law
    from mjnmpc.robot.tree import read_tree

    opts = _arm_options(site, tool_offset, capsules)
    scene = RobotScene(path=path, field=field_, arm=opts)
    model = scene.model()  # the file's one parse (and its compiles), shared by every later user
    setup = scene.setup
    # the twin's structure (it refuses what is out of scope, in one line); its CasADi functions
    # are built once, for the planner (mjnmpc.model.robot_model), not for every parse
    twin = read_tree(model, setup.site, field_, capsules=setup.capsule_geoms)
    n = len(twin.joint_names)
    home = _home(model, np.asarray(twin.joint_ranges, float))
    drive = choose_drive(model, read_law(model, list(range(n))), home, float(timestep))
    centre, reach = _reach(model, twin)
    return RobotDescription(
        name=_arm_name(path),
        nq=n,
        joint_names=tuple(twin.joint_names),
        actuator_names=tuple(twin.actuator_names),
        site=setup.site,
        capsule_geoms=tuple(twin.capsule_geoms),
        collision_geoms=tuple(setup.collision_geoms),
        ctrl_range=np.asarray(
            drive.setpoint_range if drive.is_loop else twin.ctrl_range, dtype=float
        ),
        max_joint_speed=_joint_speeds(path, twin.joint_names, max_joint_speed, n),
        reach=reach,
        reach_centre=centre,
        floor_z=_floor(model),
        mjcf=path.resolve(),
        viscous_friction=_vector("plant.viscous_friction", viscous_friction, n),
        dry_friction=_vector("plant.dry_friction", dry_friction, n),
        mass_scale=float(mass_scale),
        scene=scene,
        drive=drive,
        setup=setup,
        home_qpos=home,
        _key=_file_key(path, opts, timestep),
    )


def _arm_path(path: object, field_: str) -> Path:
    if not isinstance(path, (str, PathLike)) or not str(path):  # one line, not a TypeError
        raise ConfigError(field_, path, "the path of an MJCF or URDF file")
    out = Path(path)
    if not out.is_file():
        raise ConfigError(field_, str(out), "an existing MJCF or URDF file")
    return out


def _arm_name(path: Path) -> str:
    """The file's stem, or its folder's name for a generic stem (robosuite's ``robot.xml``)."""
    generic = {"robot", "model", "arm", "scene", "main"}
    return path.parent.name if path.stem.lower() in generic and path.parent.name else path.stem


def _arm_options(site: str, tool_offset, capsules) -> ArmOptions:
    if not isinstance(site, str) or not site:
        raise ConfigError("robot.site", site, "the name of a site or body of the arm")
    offset = None if tool_offset is None else _point("robot.tool_offset", tool_offset)
    caps = None if capsules is None else Path(capsules)
    if caps is not None and not caps.is_file():
        raise ConfigError("robot.capsules", str(caps), "an existing capsule file")
    return ArmOptions(tool=site, tool_offset=offset, capsules=caps)


def _point(name: str, v) -> tuple[float, float, float]:
    try:
        a = np.asarray(v, dtype=float)
    except (TypeError, ValueError):
        a = np.zeros(0)
    if a.shape != (3,) or not np.all(np.isfinite(a)):
        raise ConfigError(name, v, "a point [x, y, z] of finite numbers [m]")
    return (float(a[0]), float(a[1]), float(a[2]))


def _file_key(path: Path, opts: ArmOptions, timestep: float) -> str:
    h = hashlib.sha256(path.read_bytes())
    h.update(repr((opts.tool, opts.tool_offset, float(timestep))).encode())
    if opts.capsules is not None:
        h.update(opts.capsules.read_bytes())
    return h.hexdigest()


def model_files(arm: ArmParams = PAPER_ARM) -> dict[str, str]:
    """Every file of ``models/`` and its text: the paper arm generated from `mjnmpc.robot.params`, and
    a copy of each bundled MJCF robot (``mjnmpc/robot/bundled/*.xml``, their one source)."""
    from mjnmpc.robot.catalog import bundled_robots

    files = {"arm4dof.xml": gen.robot_xml(arm), "scene.xml": gen.scene_xml(arm)}
    for name, path in bundled_robots().items():
        if path is not None:
            files[f"{name}.xml"] = Path(path).read_text()
    return files


def write_models(directory: str | Path, arm: ArmParams = PAPER_ARM) -> list[Path]:
    """Write `model_files` into ``directory``; return the paths."""
    d = Path(directory)
    d.mkdir(parents=True, exist_ok=True)
    out = []
    for name, text in model_files(arm).items():
        p = d / name
        tmp = p.with_suffix(".xml.tmp")
        tmp.write_text(text)
        tmp.replace(p)
        out.append(p)
    return out
