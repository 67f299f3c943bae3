"""The robot seam: one description of an arm that the plant, the loop, the renderer and the plots
go through (`RobotDescription`), and its scene read once (`RobotScene`).

A description holds the arm's scene, its joints and actuators, the tool site, the planner's
collision capsules (MuJoCo capsule geoms), the actuator bounds and the checks a scenario makes
(reach, floor, base). Two kinds: the paper's arm, generated from `mjnmpc.robot.params`
(``robot = "arm4dof"``, the default), and any MJCF arm within the derived twin's scope (``[robot]
mjcf = "PATH"``, or a bundled name such as ``"arm7dof"``); `mjnmpc.robot.catalog` makes them.
What the planner needs of its model is `mjnmpc.model.base.RobotModel`.
"""

from __future__ import annotations

import copy
import hashlib
import math
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from mjnmpc.errors import ConfigError
from mjnmpc.robot.params import PAPER_ARM, ArmParams

__all__ = ["RobotDescription", "RobotScene", "ArmOptions", "DEFAULT_SITE", "BASE_RADIUS"]

DEFAULT_SITE = "ee_site"
BASE_RADIUS = 0.05  # [m] radius of the paper arm's link-1 column (the base), as drawn in its MJCF


@dataclass(frozen=True)
class ArmOptions:
    """How an arm file is made ready (`mjnmpc.robot.prepare.prepare_arm`).

    Attributes:
        tool: The tool: a site, or a body (a URDF link).
        tool_offset: Optional offset of the tool point in that frame [m].
        capsules: Optional capsule file (edited from ``mjnmpc capsules``) for the planner.
    """

    tool: str = DEFAULT_SITE
    tool_offset: tuple[float, float, float] | None = None
    capsules: Path | None = None


class RobotScene:
    """A robot's scene read once: its file (MJCF or URDF; or generated XML) parsed into a
    `mujoco.MjSpec` on first use, made ready (``arm``: `mjnmpc.robot.prepare.prepare_arm`) and
    compiled; every caller gets a copy (`spec`, `model`), so the plant's scene, the planner's
    twin, the geometry and the checks never read or compile the file again. The file is parsed
    once and compiled once as given (to read it) and, if it had to be changed, once more.

    Args:
        path: The MJCF or URDF file, or None for generated XML.
        xml: A callable returning the scene's XML (the paper arm's, from its parameters).
        field: The scenario field named in errors (``robot.mjcf`` or ``plant.mjcf``).
        arm: Make the file ready as an arm with these options (None: use it as it is).
    """

    def __init__(
        self,
        path: Path | None = None,
        xml: Callable[[], str] | None = None,
        field: str = "robot.mjcf",
        arm: ArmOptions | None = None,
    ) -> None:
        if (path is None) == (xml is None):
            raise ValueError("RobotScene: give a path or an xml callable")
        self.path, self._xml, self.field, self.arm = path, xml, field, arm
        self._spec: Any = None
        self._model: Any = None
        self.setup: Any = None  # the `ArmSetup` of a prepared arm

    @property
    def label(self) -> str:
        """The file's path, or ``<generated>``."""
        return str(self.path) if self.path is not None else "<generated>"

    def spec(self) -> Any:
        """A fresh copy of the parsed (and prepared) `mujoco.MjSpec` (`MjSpec.copy` drops what
        does not resolve, such as an actuator of a joint the file does not have, so only a spec
        that compiled is copied)."""
        self._load()
        return self._spec.copy()

    def model(self) -> Any:
        """A copy of the compiled `mujoco.MjModel` of the scene (compiled on the first call)."""
        self._load()
        return copy.copy(self._model)

    def _load(self) -> None:
        if self._model is not None:
            return
        from mjnmpc.robot.load import compile_quietly, parse_arm_file

        if self._xml is not None:
            from mjnmpc._mujoco import mujoco

            self._spec = mujoco.MjSpec.from_string(self._xml())
        else:
            assert self.path is not None
            self._spec = parse_arm_file(Path(self.path), self.field)
        model = compile_quietly(self._spec, self.field, self.label)
        if self.arm is not None:
            from mjnmpc.robot.prepare import prepare_arm

            a = self.arm
            self.setup = prepare_arm(
                self._spec,
                model,
                a.tool,
                tool_offset=a.tool_offset,
                capsules=a.capsules,
                field_=self.field,
            )
            if self.setup.edited:
                model = compile_quietly(self._spec, self.field, self.label)
        self._model = model


def compile_spec(spec: Any, field: str, label: str) -> Any:
    """``spec.compile()``, a compile error as one `ConfigError` line naming ``field`` (MuJoCo's
    warnings captured)."""
    from mjnmpc.robot.load import compile_quietly

    return compile_quietly(spec, field, label)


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
        scene: The scene, read once (`RobotScene`); shared by the views of the same file.
        collision_geoms: The geoms the plant measures obstacle distances to (default: the
            capsules): an arm's own geoms where its capsules were fitted around them.
        drive: What drives the arm and holds it between samples (`mjnmpc.robot.actuators`:
            ``motor`` plans the actuators' controls, ``loop`` the set-points of the plant's
            joint-impedance loop); None for the paper's arm.
        setup: What was done to the file to make it ready (`mjnmpc.robot.prepare.ArmSetup`).
        home_qpos: The home posture, inside the joint ranges (MJCF arms).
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
    scene: RobotScene | None = field(default=None, repr=False)
    collision_geoms: tuple[str, ...] = ()
    drive: Any = field(default=None, repr=False)
    setup: Any = field(default=None, repr=False)
    home_qpos: np.ndarray | None = field(default=None, repr=False)
    _key: str = field(default="", repr=False)

    @property
    def measured_geoms(self) -> tuple[str, ...]:
        """The geoms whose distances to the obstacles the plant measures."""
        return self.collision_geoms or self.capsule_geoms

    @property
    def is_loop(self) -> bool:
        """Whether the plant holds the arm with its joint-impedance loop (commands are
        set-points [rad or m])."""
        return self.drive is not None and self.drive.is_loop

    # -- the scene -----------------------------------------------------------------------------
    def spec(self) -> Any:
        """A fresh `mujoco.MjSpec` of the robot's scene (without obstacles), from the scene read
        once."""
        return self._scene().spec()

    def compiled(self) -> Any:
        """The robot's scene compiled (once per description) with its plant options applied
        (`tune`): a private copy, which the caller may change."""
        model = self._compiled_model
        return copy.copy(model)

    @cached_property
    def _compiled_model(self) -> Any:
        model = self._scene().model()
        self.tune(model)
        return model

    def _scene(self) -> RobotScene:
        if self.scene is not None:
            return self.scene
        # a description built by hand, without a scene: the paper arm's generated one
        from mjnmpc.robot import arm4dof as gen

        arm = self.plant_arm if self.plant_arm is not None else PAPER_ARM
        scene = RobotScene(xml=lambda: gen.standalone_scene_xml(arm), field="plant.mjcf")
        object.__setattr__(self, "scene", scene)
        return scene

    def check_scene(self, model: Any = None) -> None:
        """The scene (default: this robot's own, compiled) holds the arm's named joints,
        actuators, collision geoms and tool site, and no other joint or actuator; else one
        `ConfigError` line."""
        from mjnmpc._mujoco import mujoco

        m = self._compiled_model if model is None else model
        obj = mujoco.mjtObj
        kinds = (
            (obj.mjOBJ_JOINT, self.joint_names),
            (obj.mjOBJ_ACTUATOR, self.actuator_names),
            (obj.mjOBJ_GEOM, self.capsule_geoms + self.collision_geoms),
            (obj.mjOBJ_SITE, (self.site,)),
        )
        for kind, names in kinds:
            for name in names:
                if mujoco.mj_name2id(m, kind, name) < 0:
                    raise ConfigError("plant.mjcf", name, "a scene with the arm's named elements")
        if m.nq != self.nq or m.nv != self.nq or m.nu != self.nq:
            raise ConfigError(
                "plant.mjcf",
                str(self.mjcf),
                f"a scene whose only joints and actuators are the arm's {self.nq}",
            )

    def tune(self, model: Any) -> None:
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
        if self.mass_scale == 1.0:
            return self
        if self.arm is not None and self.mjcf is None:  # its generated XML carries the masses
            return replace(self, mass_scale=1.0, scene=None)
        return replace(self, mass_scale=1.0)  # an MJCF arm: tune() scales, the file is shared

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

        m = self._compiled_model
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
            from mjnmpc.robot.arm4dof import home_qpos

            return home_qpos()
        from mjnmpc._mujoco import mujoco

        if self.home_qpos is not None:
            return np.asarray(self.home_qpos, dtype=float).copy()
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

    def capsule_points(self, q: ArrayLike) -> np.ndarray:
        """(K, 2, 3) end points of the capsules' axes at joint positions ``q`` [m]."""
        if self.arm is not None:
            from mjnmpc.robot.geometry import joint_points_np

            pts = joint_points_np(self.arm, q)
            return np.stack([pts[:-1], pts[1:]], axis=1)
        from mjnmpc._mujoco import mujoco

        m, d, ids, qadr = self._kin
        d.qpos[qadr] = q
        mujoco.mj_kinematics(m, d)
        half = d.geom_xmat[ids].reshape(-1, 3, 3)[:, :, 2] * m.geom_size[ids, 1][:, None]
        # MuJoCo compiles fromto="a b" with the geom's z axis pointing from b to a
        return np.stack([d.geom_xpos[ids] + half, d.geom_xpos[ids] - half], axis=1)

    def clearance(self, q: ArrayLike, centre: ArrayLike, radius: float) -> float:
        """Minimum signed distance between the capsules at ``q`` and a sphere [m]."""
        from mjnmpc.robot.geometry import segments_clearance

        return segments_clearance(self.capsule_points(q), self.capsule_radii, centre, radius)

    # -- checks a scenario makes ------------------------------------------------------------
    def check_point(self, p: ArrayLike, field_: str) -> None:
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

    def check_clear_of_base(self, centre: ArrayLike, radius: float, field_: str) -> None:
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
