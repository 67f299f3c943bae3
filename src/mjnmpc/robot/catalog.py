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
from mjnmpc.robot.description import BASE_RADIUS, DEFAULT_SITE, RobotDescription, RobotScene
from mjnmpc.robot.params import PAPER_ARM, ArmParams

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
    centre = tuple(float(x) for x in data.xanchor[j0])
    s = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, twin.site)
    chain, b = [], int(model.site_bodyid[s])  # the joints from the tool back to the base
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
    return centre, total


def robot_named(
    name: str, site: str = DEFAULT_SITE, *, field_: str = "--robot"
) -> RobotDescription:
    """A bundled robot by name (`bundled_robots`), or an MJCF file by path."""
    bundled = bundled_robots()
    if name in bundled:
        return paper_robot() if bundled[name] is None else mjcf_robot(bundled[name], site)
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


def mjcf_robot(
    path: str | Path,
    site: str = DEFAULT_SITE,
    *,
    field_: str = "robot.mjcf",
    max_joint_speed: Sequence[float] | None = None,
    viscous_friction: Sequence[float] | None = None,
    dry_friction: Sequence[float] | None = None,
    mass_scale: float = 1.0,
) -> RobotDescription:
    """Any MJCF arm within the derived twin's scope (`mjnmpc.model.mjcf_twin`): its structure is
    read from the compiled model, out-of-scope elements are refused in one line."""
    if not isinstance(path, (str, PathLike)) or not str(path):  # one line, not a TypeError
        raise ConfigError(field_, path, "the path of an MJCF file")
    from mjnmpc.robot.tree import read_tree

    path = Path(path)
    if not path.is_file():
        raise ConfigError(field_, str(path), "an existing MJCF file")
    scene = RobotScene(path=path, field=field_)
    model = scene.model()  # the file's one parse and compile (shared by every later user)
    sites = [model.site(i).name for i in range(model.nsite)]
    if site not in sites:
        raise ConfigError("robot.site", site, f"a site of {path.name}: one of {sites}")
    # the twin's structure (it refuses what is out of scope, in one line); its CasADi functions
    # are built once, for the planner (mjnmpc.model.robot_model), not for every parse
    twin = read_tree(model, site, field_)
    if not twin.capsule_geoms:
        raise ConfigError(
            field_,
            str(path),
            "an arm with at least one named capsule collision "
            "geom (contype or conaffinity nonzero): the planner's collision model",
        )
    n = len(twin.joint_names)

    def vec(name, v, lo=0.0):
        if v is None:
            return None
        try:
            a = np.asarray(v, dtype=float)
        except (TypeError, ValueError):
            a = np.zeros(0)
        if (
            a.shape != (n,)
            or not np.all(np.isfinite(a))
            or np.any(a < lo)
            or (name == "robot.max_joint_speed" and np.any(a <= 0))
        ):
            raise ConfigError(
                name,
                v,
                f"a list of {n} numbers >= {lo}"
                if name != "robot.max_joint_speed"
                else f"a list of {n} numbers > 0 [rad/s or m/s]",
            )
        return tuple(float(x) for x in a)

    ws = vec("robot.max_joint_speed", max_joint_speed)
    centre, reach = _reach(model, twin)
    return RobotDescription(
        name=path.stem,
        nq=n,
        joint_names=tuple(twin.joint_names),
        actuator_names=tuple(twin.actuator_names),
        site=site,
        capsule_geoms=tuple(twin.capsule_geoms),
        ctrl_range=np.asarray(twin.ctrl_range, float),
        max_joint_speed=None if ws is None else np.asarray(ws),
        reach=reach,
        reach_centre=centre,
        floor_z=_floor(model),
        mjcf=path.resolve(),
        viscous_friction=vec("plant.viscous_friction", viscous_friction),
        dry_friction=vec("plant.dry_friction", dry_friction),
        mass_scale=float(mass_scale),
        scene=scene,
        _key=hashlib.sha256(path.read_bytes()).hexdigest(),
    )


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
