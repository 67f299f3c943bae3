"""The robot seam: one description of an arm that the plant, the loop, the renderer and the plots
go through, and the interface the planner's model meets.

* `RobotDescription` (MuJoCo and numpy; an MJCF arm's structure is read by the twin's reader,
  whose module imports CasADi): the arm's scene, its joints and
  actuators, the tool site, the planner's collision capsules (MuJoCo capsule geoms), the actuator
  bounds and the checks a scenario makes (reach, floor, base). Two kinds: the paper's arm,
  generated from `mjnmpc.params` (``robot = "arm4dof"``, the default), and any MJCF arm within
  the derived twin's scope (``[robot] mjcf = "PATH"``, or a bundled name such as ``"arm7dof"``).
* `RobotModel` (a `typing.Protocol`): what the NMPC needs of the planner's model -- dimensions,
  the tool point and the capsules as CasADi expressions, the one-period predictors of Eq. (7)
  and the safe hold. `mjnmpc.model.ArmModel` (the paper arm's closed form) and
  `mjnmpc.model.mjcf_model.MjcfModel` (the twin derived from any MJCF arm) implement it;
  `mjnmpc.model.robot_model` picks the one a description calls for.
"""

from __future__ import annotations

import hashlib
import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from functools import cached_property
from importlib import resources
from pathlib import Path
from typing import Protocol, runtime_checkable

import numpy as np

from mjnmpc.errors import ConfigError, first_line
from mjnmpc.params import PAPER_ARM, ArmParams

__all__ = [
    "RobotDescription",
    "RobotModel",
    "bundled_robots",
    "paper_robot",
    "mjcf_robot",
    "robot_named",
    "DEFAULT_SITE",
]

DEFAULT_SITE = "ee_site"
BASE_RADIUS = 0.05  # [m] radius of the paper arm's link-1 column (the base), as drawn in its MJCF


def bundled_robots() -> dict[str, Path | None]:
    """Robot names a scenario may give as ``robot = "NAME"``: the paper's arm (closed form, no
    file) and the MJCF arms shipped in ``mjnmpc/robots/``."""
    root = resources.files("mjnmpc") / "robots"
    out: dict[str, Path | None] = {"arm4dof": None}
    for p in sorted(root.iterdir() if root.is_dir() else (), key=str):
        if str(p).endswith(".xml"):
            out[Path(str(p)).stem] = Path(str(p))
    return out


@dataclass(frozen=True, eq=False)
class RobotDescription:
    """An arm as the plant, the loop and the figures see it.

    Attributes:
        name: ``"arm4dof"`` (the paper's arm) or the MJCF file's stem.
        nq: Number of joints, equal to the number of actuators (one motor per joint).
        joint_names: MuJoCo joint names, in qpos order.
        actuator_names: The motor driving each joint, in the same order.
        site: The tool point (a MuJoCo site).
        capsule_geoms: The planner's collision capsules (MuJoCo capsule geoms); MuJoCo measures
            the distance of each to every obstacle.
        ctrl_range: (nq, 2) actuator bounds [V for the paper's motors].
        max_joint_speed: Optional (nq,) joint-speed bounds of Eq. (14) [rad/s or m/s], from the
            scenario's ``[robot]`` table; None leaves the controller's ``max_joint_speed_deg``.
        reach: Radius around ``reach_centre`` outside which the tool cannot go [m].
        reach_centre: Where the arm's first joint sits [m].
        floor_z: Height of the floor plane, if the scene has one [m].
        base_column: ``(radius, z_low, z_high)`` of a base without a collision geom that
            obstacles must clear (the paper arm's link 1), or None.
        arm: The paper arm's parameters as the planner knows them (``arm4dof`` only); the
            plant's are `plant_arm`.
        mjcf: The MJCF file (MJCF arms, or a user scene holding the paper arm).
        viscous_friction, dry_friction: Added to every joint's damping / frictionloss (MJCF arms;
            the paper arm carries them in ``arm``).
        mass_scale: Link masses and inertias multiplied by this (a plant-only mismatch).
    """

    name: str
    nq: int
    joint_names: tuple[str, ...]
    actuator_names: tuple[str, ...]
    site: str
    capsule_geoms: tuple[str, ...]
    ctrl_range: np.ndarray
    max_joint_speed: np.ndarray | None = None
    reach: float = math.inf
    reach_centre: tuple[float, float, float] = (0.0, 0.0, 0.0)
    floor_z: float | None = None
    base_column: tuple[float, float, float] | None = None
    arm: ArmParams | None = None
    mjcf: Path | None = None
    viscous_friction: tuple[float, ...] | None = None
    dry_friction: tuple[float, ...] | None = None
    mass_scale: float = 1.0
    _key: str = field(default="", repr=False)

    # -- the scene -----------------------------------------------------------------------------
    def spec(self):
        """A fresh `mujoco.MjSpec` of the robot's scene (without obstacles)."""
        from mjnmpc import mjcf as gen
        from mjnmpc._mujoco import mujoco

        if self.mjcf is None:
            return mujoco.MjSpec.from_string(gen.standalone_scene_xml(self.plant_arm))
        field_ = "plant.mjcf" if self.arm is not None else "robot.mjcf"
        if not Path(self.mjcf).is_file():
            raise ConfigError(field_, str(self.mjcf), "an existing MJCF file")
        try:
            return mujoco.MjSpec.from_file(str(self.mjcf))
        except Exception as exc:  # MuJoCo raises ValueError with a multi-line message
            raise ConfigError(
                field_, str(self.mjcf), f"an MJCF that compiles ({first_line(exc)})"
            ) from None

    def tune(self, model) -> None:
        """Apply the plant options an MJCF arm cannot carry in its file (friction, mass scale)
        to a compiled model of its scene, in place. The paper arm's are in its generated MJCF."""
        if self.arm is not None:
            return
        from mjnmpc._mujoco import mujoco

        dofs = [
            model.jnt_dofadr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, j)]
            for j in self.joint_names
        ]
        if self.viscous_friction is not None:
            model.dof_damping[dofs] += np.asarray(self.viscous_friction)
        if self.dry_friction is not None:
            model.dof_frictionloss[dofs] += np.asarray(self.dry_friction)
        if self.mass_scale != 1.0:
            bodies = sorted(
                {
                    int(model.jnt_bodyid[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, j)])
                    for j in self.joint_names
                }
            )
            arm = [b for b in range(model.nbody) if _has_ancestor(model, b, bodies)]
            model.body_mass[arm] *= self.mass_scale
            model.body_inertia[arm] *= self.mass_scale

    def planner_view(self) -> RobotDescription:
        """The description the planner models: the same arm without the plant-only mismatch."""
        return self if self.mass_scale == 1.0 else replace(self, mass_scale=1.0)

    @property
    def plant_arm(self) -> ArmParams | None:
        """The paper arm's parameters in the plant (``mass_scale`` applied)."""
        if self.arm is None or self.mass_scale == 1.0:
            return self.arm
        return self.arm.with_mass_scale(self.mass_scale)

    @property
    def key(self) -> str:
        """Identifies the planner's model (for caches): the file's content and every option."""
        h = hashlib.sha256(self._key.encode())
        speeds = (
            None
            if self.max_joint_speed is None
            else tuple(np.asarray(self.max_joint_speed).tolist())
        )
        h.update(
            repr(
                (
                    self.name,
                    self.site,
                    self.arm,
                    self.viscous_friction,
                    self.dry_friction,
                    self.mass_scale,
                    speeds,
                )
            ).encode()
        )
        return h.hexdigest()[:20]

    @property
    def ctrl_max(self) -> np.ndarray:
        return np.asarray(self.ctrl_range)[:, 1]

    @property
    def ctrl_min(self) -> np.ndarray:
        return np.asarray(self.ctrl_range)[:, 0]

    # -- geometry without the planner (numpy; MuJoCo's kinematics for MJCF arms) --------------
    @cached_property
    def _kin(self):
        from mjnmpc._mujoco import mujoco

        m = mujoco.MjModel.from_xml_path(str(self.mjcf))
        self.tune(m)
        ids = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, g) for g in self.capsule_geoms]
        qadr = [
            m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, j)]
            for j in self.joint_names
        ]
        return m, mujoco.MjData(m), np.array(ids), np.array(qadr)

    @property
    def home(self) -> np.ndarray:
        """A typical posture (the scene's ``home`` keyframe; its first keyframe, else all joints
        at their reference): where the IK starts first."""
        if self.arm is not None:
            from mjnmpc.mjcf import home_qpos

            return home_qpos()
        from mjnmpc._mujoco import mujoco

        m, _, _, qadr = self._kin
        k = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_KEY, "home")
        if k < 0 and m.nkey:
            k = 0
        return (m.key_qpos[k] if k >= 0 else m.qpos0)[qadr].copy()

    @property
    def joint_ranges(self) -> np.ndarray:
        """(nq, 2) joint position limits (+-inf where a joint is not limited) [rad or m]."""
        if self.arm is not None:
            return np.tile([-np.inf, np.inf], (self.nq, 1))
        from mjnmpc._mujoco import mujoco

        m = self._kin[0]
        ids = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, j) for j in self.joint_names]
        lim = m.jnt_limited[ids].astype(bool)
        return np.where(lim[:, None], m.jnt_range[ids], [-np.inf, np.inf])

    @property
    def capsule_radii(self) -> np.ndarray:
        """(K,) radii of the planner's capsules [m]."""
        if self.arm is not None:
            return np.full(len(self.capsule_geoms), self.arm.capsule_radius)
        m, _, ids, _ = self._kin
        return m.geom_size[ids, 0].copy()

    def capsule_points(self, q) -> np.ndarray:
        """(K, 2, 3) end points of the capsules' axes at joint positions ``q`` [m]."""
        if self.arm is not None:
            from mjnmpc.model.kinematics_np import joint_points_np

            pts = joint_points_np(self.arm, q)
            return np.stack([pts[:-1], pts[1:]], axis=1)
        from mjnmpc._mujoco import mujoco

        m, d, ids, qadr = self._kin
        d.qpos[qadr] = q
        mujoco.mj_kinematics(m, d)
        half = d.geom_xmat[ids].reshape(-1, 3, 3)[:, :, 2] * m.geom_size[ids, 1][:, None]
        # MuJoCo compiles fromto="a b" with the geom's z axis pointing from b to a
        return np.stack([d.geom_xpos[ids] + half, d.geom_xpos[ids] - half], axis=1)

    def clearance(self, q, centre, radius: float) -> float:
        """Minimum signed distance between the capsules at ``q`` and a sphere [m]."""
        from mjnmpc.model.kinematics_np import segments_clearance

        return segments_clearance(self.capsule_points(q), self.capsule_radii, centre, radius)

    # -- checks a scenario makes ------------------------------------------------------------
    def check_point(self, p, field_: str) -> None:
        """A path point the arm can reach: inside its reach, above its floor."""
        p = np.asarray(p, dtype=float)
        if p.shape != (3,) or not np.all(np.isfinite(p)):
            raise ConfigError(field_, p.tolist(), "a point [x, y, z] of finite numbers [m]")
        if np.linalg.norm(p - np.asarray(self.reach_centre)) >= self.reach:
            where = (
                "the shoulder (origin)"
                if self.arm is not None
                else f"its first joint at {list(self.reach_centre)}"
            )
            raise ConfigError(
                field_,
                p.tolist(),
                f"a point closer than the arm's reach {self.reach:.4g} m to {where}",
            )
        if self.floor_z is not None and p[2] <= self.floor_z:
            raise ConfigError(
                field_, p.tolist(), f"a point above the floor z = {self.floor_z} m (the base)"
            )

    def check_clear_of_base(self, centre, radius: float, field_: str) -> None:
        """An obstacle must clear a base without a collision geom (the paper arm's column)."""
        if self.base_column is None:
            return
        rb, lo, hi = self.base_column
        c = np.asarray(centre, dtype=float)
        zc = min(max(c[2], lo), hi)
        if np.linalg.norm(c - np.array([0.0, 0.0, zc])) - radius - rb <= 0:
            raise ConfigError(
                field_,
                [float(x) for x in c],
                "an obstacle clear of the base (link 1's column and the shoulder)",
            )


def _has_ancestor(model, body: int, roots) -> bool:
    while body > 0:
        if body in roots:
            return True
        body = int(model.body_parentid[body])
    return False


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
    from mjnmpc import mjcf as gen

    key = (
        hashlib.sha256(Path(mjcf_path).read_bytes()).hexdigest()
        if mjcf_path and Path(mjcf_path).is_file()
        else ""
    )
    vmax = np.asarray(arm.motor.V_max)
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
    from mjnmpc._mujoco import mujoco
    from mjnmpc.model.mjcf_twin import _read_tree

    path = Path(path)
    if not path.is_file():
        raise ConfigError(field_, str(path), "an existing MJCF file")
    try:
        model = mujoco.MjModel.from_xml_path(str(path))
    except Exception as exc:
        raise ConfigError(field_, str(path), f"an MJCF that compiles ({first_line(exc)})") from None
    sites = [model.site(i).name for i in range(model.nsite)]
    if site not in sites:
        raise ConfigError("robot.site", site, f"a site of {path.name}: one of {sites}")
    # the twin's structure (it refuses what is out of scope, in one line); its CasADi functions
    # are built once, for the planner (mjnmpc.model.robot_model), not for every parse
    twin = _read_tree(model, site, field_)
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
        _key=hashlib.sha256(path.read_bytes()).hexdigest(),
    )


@runtime_checkable
class RobotModel(Protocol):
    """What the NMPC needs of the planner's model (CasADi SX inside, numpy outside).

    Attributes:
        nq: Joints (= actuators); the state is x = (q, qd), 2 nq long.
        capsule_radii: (K,) radii of the planner's capsules [m].
        ctrl_range: (nq, 2) actuator bounds (Eq. 13).
        max_joint_speed: (nq,) or None: the robot's own Eq. (14) bounds.
        hinge: (nq,) bool: which joints turn (deg/s bounds apply to them).
        key: Identifies the model for caches.
        home: (nq,) where inverse kinematics starts by default.
    """

    nq: int
    capsule_radii: np.ndarray
    ctrl_range: np.ndarray
    max_joint_speed: np.ndarray | None
    hinge: np.ndarray
    key: str
    home: np.ndarray

    def tool_and_capsules(self, q):
        """The tool point (3x1 SX) and the capsule axes [(a, b), ...] (3x1 SX each) at ``q``."""

    def step_fn(self, predictor: str, dt: float, substeps: int = 1):
        """``(x, u) -> x_next`` over one period ``dt`` (Eq. 7 by RK4, or Eq. 12)."""

    def hold(self, q) -> np.ndarray:
        """Actuator commands that hold the arm against gravity at ``q`` (the safe fallback)."""

    def fk_np(self, q) -> np.ndarray:
        """Tool positions (..., 3) for joint positions (..., nq)."""

    def capsule_points(self, q) -> np.ndarray:
        """Capsule axis end points (..., K, 2, 3) for joint positions (..., nq)."""

    def clearance_np(self, q, centre, radius) -> float:
        """Minimum signed capsule-sphere distance at ``q`` [m]."""

    def inverse_kinematics(
        self, target, q0=None, *, posture=None, iterations: int = 200, tol: float = 1e-10
    ) -> np.ndarray:
        """Joint positions that put the tool at ``target`` (`ModelBase.inverse_kinematics`)."""
