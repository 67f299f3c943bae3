"""The MuJoCo plant: the robot's scene (`mjnmpc.robot.description.RobotDescription`) plus the scenario's
obstacles, stepped at its own timestep, with link-obstacle signed distances from MuJoCo at every
physics step.

Far obstacles cost nothing per step (#15). Before compiling, `Plant` bounds each collision
capsule by a ball that holds it in *every* configuration (`capsule_bounds`: the chain of joint
anchors from the capsule back to its first joint; hinge and ball joints keep those distances, a
slide adds its travel), and leaves out of the stepped model every static obstacle (a sphere
that does not move, a box, a mesh) whose distance to every capsule's ball exceeds
`EXACT_BELOW` (1.5 m; the fuzzy boundary is < 1.2 m by the schema). What stays is the scene
as before: one ``mjSENS_GEOMDIST`` sensor per (capsule, obstacle) pair, MuJoCo's distances.
So the clearance of `Plant.hold` is the old all-pairs value, bit for bit, at every step where
it is below `EXACT_BELOW`; above, it is min(exact value over the kept pairs, lower bound over
the left-out ones), never more than the truth and never below `EXACT_BELOW`. With nothing left
out (every bundled scenario) the model is the old one, so runs are identical.

Measured alternatives (`mjnmpc.studies.bench.plant.alternatives_step_cost`: bare rollouts, RK4 at 1 ms,
paper arm, N spheres 4-5 m behind it, 2000 steps, median of 5 interleaved; µs per physics step
on a 2-core machine shared with other jobs (load ~3 per core), so read the ratios)::

    variant                                             N = 1    N = 8   N = 64   N = 256
    all pairs (old: mocap spheres, 3 N GEOMDIST)           58       64      239       937
    the same without sensors (collision alone)             57       66      182       719
    margin = gap = 0.5 m contacts + 3 CONTACT sensors
      (reduce mindist, data "found dist"), mocap          53       69      294      2824
    spheres as geoms of one static body, 3 GEOMDIST
      sensors with the body as reference                  54       64      105       269
    that body with margin contacts + 3 CONTACT sensors     53       56       85       208
    far spheres left out (this module)                     49       56       57        54

MuJoCo's own broad phase does not make far obstacles free here: RK4 runs collision detection
in all four stages, every mocap body is a body in the sweep-and-prune (with a margin the
clustered spheres' boxes overlap and the candidate pairs grow as N^2), every geom is posed by
kinematics, and ``mjSTATE_FULLPHYSICS`` (what `mujoco.rollout` returns) carries 7 numbers per
mocap body per step. Contacts inside the margin also run the narrow phase in all four stages
(GEOMDIST sensors run once, at the step's first stage), and a CONTACT sensor cannot exclude
the floor without grouping the obstacles in one body (which moving, mocap, spheres cannot
join). Leaving out what provably cannot come near is the only variant whose cost is flat in N.
(MuJoCo sources, checked against 4.0.1's behaviour: ``mj_RungeKutta`` calls
``mj_forwardSkip(m, d, mjSTAGE_NONE, 1)`` per stage -- collision yes, sensors no --
engine_forward.c; the GEOMDIST sensor calls ``mj_geomDistance`` for every geom pair of its
objects with ``cutoff`` as the margin, no bounding test, engine_sensor.c; CONTACT sensor
``intprm = [dataspec bits, reduce, num]``, xml_native_reader.cc; a contact is active only below
``margin - gap``, XML reference, geom/@gap.)

No CasADi here; controllers never see `mujoco.MjData`, only `Measurement`.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from mjnmpc._mujoco import mujoco, rollout
from mjnmpc.errors import ConfigError
from mjnmpc.robot.catalog import paper_robot
from mjnmpc.robot.description import RobotDescription, compile_spec
from mjnmpc.robot.params import PAPER_ARM, PLANT_TIMESTEP, ArmParams
from mjnmpc.types import Measurement
from mjnmpc.world.obstacles import SphereObstacle

__all__ = [
    "EXACT_BELOW",
    "Plant",
    "Measurement",
    "build_model",
    "build_spec",
    "capsule_bounds",
    "obstacle_bounds",
    "reachable_obstacles",
]

DISTANCE_CUTOFF = 10.0  # [m] beyond any distance in the workspace; MuJoCo caps at this.
EXACT_BELOW = 1.5  # [m] clearances below this are MuJoCo's all-pairs value (fuzzy boundary < 1.2 m)


def _robot(robot, mjcf_path=None) -> RobotDescription:
    """A `RobotDescription` from what callers pass: a description, or the paper arm's
    `ArmParams` (optionally in a user scene ``mjcf_path`` that contains it)."""
    if isinstance(robot, RobotDescription):
        return robot
    if robot is None or isinstance(robot, ArmParams):
        return paper_robot(robot or PAPER_ARM, mjcf_path)
    raise ConfigError("robot", type(robot).__name__, "a RobotDescription or ArmParams")


def build_model(
    robot: RobotDescription | ArmParams = PAPER_ARM,
    obstacles: Sequence[SphereObstacle] = (),
    *,
    timestep: float = PLANT_TIMESTEP,
    mjcf_path: str | Path | None = None,
    extra_geoms: Callable[[Any], None] | None = None,
    shapes: Sequence[Any] = (),
) -> mujoco.MjModel:
    """Compile the scene (see `build_spec`), with the robot's plant options applied."""
    desc = _robot(robot, mjcf_path)
    model = _compile(
        build_spec(desc, obstacles, timestep=timestep, extra_geoms=extra_geoms, shapes=shapes),
        desc,
    )
    desc.tune(model)
    return model


def build_spec(
    robot: RobotDescription | ArmParams = PAPER_ARM,
    obstacles: Sequence[SphereObstacle] = (),
    *,
    timestep: float = PLANT_TIMESTEP,
    mjcf_path: str | Path | None = None,
    extra_geoms: Callable[[Any], None] | None = None,
    shapes: Sequence[Any] = (),
    keep: tuple[Sequence[int], Sequence[int]] | None = None,
) -> mujoco.MjSpec:
    """The robot's scene with ``obstacles`` as mocap spheres and one distance sensor per
    (collision capsule, obstacle) pair.

    Args:
        robot: The arm (`mjnmpc.robot.description.RobotDescription`; `ArmParams` for the paper's arm).
        obstacles: Spheres to add.
        timestep: Physics timestep [s].
        mjcf_path: With `ArmParams`: a user scene to load instead of the generated one; it must
            contain the arm's named bodies, joints, actuators and collision geoms.
        extra_geoms: Optional callable ``(spec) -> None`` that adds more obstacle geoms.
        shapes: `mjnmpc.world.shapes.ShapeObstacle`s (boxes, meshes) added as static geoms.
        keep: Optional ``(sphere indices, shape indices)`` to add (the others are left out;
            names keep their index: ``obstacle_<i>``, ``obstacle_shape_<k>``). Default: all.
    """
    desc = _robot(robot, mjcf_path)
    spec = desc.spec()
    spec.option.timestep = timestep
    keep_s = range(len(obstacles)) if keep is None else keep[0]
    keep_k = range(len(shapes)) if keep is None else keep[1]
    for i in keep_s:
        ob = obstacles[i]
        body = spec.worldbody.add_body(name=f"obstacle_{i}", pos=list(ob.centre), mocap=True)
        body.add_geom(
            name=f"obstacle_{i}",
            type=mujoco.mjtGeom.mjGEOM_SPHERE,
            size=[ob.radius, 0, 0],
            rgba=[0.85, 0.15, 0.15, 1.0],
            contype=0,
            conaffinity=1,
        )
    for k in keep_k:
        shapes[k].add_to_spec(spec, f"obstacle_shape_{k}")
    if extra_geoms is not None:
        extra_geoms(spec)
    obstacle_geoms = [g.name for g in spec.geoms if g.name.startswith("obstacle_")]
    for gname in desc.measured_geoms:
        for oname in obstacle_geoms:
            spec.add_sensor(
                name=f"dist_{gname}_{oname}",
                type=mujoco.mjtSensor.mjSENS_GEOMDIST,
                objtype=mujoco.mjtObj.mjOBJ_GEOM,
                objname=gname,
                reftype=mujoco.mjtObj.mjOBJ_GEOM,
                refname=oname,
                cutoff=DISTANCE_CUTOFF,
            )
    return spec


def capsule_bounds(model: mujoco.MjModel, geoms: Sequence[int]) -> tuple[np.ndarray, np.ndarray]:
    """Balls that hold each geom in every configuration of ``model``: ``(centres (K, 3),
    radii (K,))`` [m], radius inf where no bound is known (a free joint, an unlimited slide).

    A point rigidly attached below a hinge (or ball) joint keeps its distance to the joint's
    anchor, and the anchor of the next joint out is such a point of the previous one; so from
    the chain's first joint anchor (fixed in the world) a capsule's points are at most the sum
    of the anchor-to-anchor distances plus the distance from the last anchor to the capsule's
    end points, plus its radius (the triangle inequality). A slide joint adds twice its travel
    (it moves the points and the anchor after it). Capsules use their segment; other geoms
    MuJoCo's bounding radius ``geom_rbound``. Evaluated at ``qpos0`` (any posture gives the
    same distances)."""
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    centres, radii = np.zeros((len(geoms), 3)), np.zeros(len(geoms))
    J = mujoco.mjtJoint
    for n, g in enumerate(geoms):
        p, axis = data.geom_xpos[g], data.geom_xmat[g].reshape(3, 3)[:, 2]
        if model.geom_type[g] == mujoco.mjtGeom.mjGEOM_CAPSULE:
            h, extra = float(model.geom_size[g][1]), float(model.geom_size[g][0])
            ends = [p + h * axis, p - h * axis]
        else:
            ends, extra = [p.copy()], float(model.geom_rbound[g])
        chain: list[int] = []  # the joints from the geom back to the root
        b = int(model.geom_bodyid[g])
        while b > 0:
            chain += reversed(
                range(model.body_jntadr[b], model.body_jntadr[b] + model.body_jntnum[b])
            )
            b = int(model.body_parentid[b])
        if not chain:  # a static geom: its own segment
            centres[n], radii[n] = (
                (ends[0] + ends[-1]) / 2,
                np.linalg.norm(ends[0] - ends[-1]) / 2 + extra,
            )
            continue
        total, point = max(float(np.linalg.norm(e - data.xanchor[chain[0]])) for e in ends), None
        for j in chain:
            if point is not None:
                total += float(np.linalg.norm(point - data.xanchor[j]))
            point = data.xanchor[j]
            if model.jnt_type[j] == J.mjJNT_FREE:
                total = np.inf
            elif model.jnt_type[j] == J.mjJNT_SLIDE:
                lo, hi = model.jnt_range[j] if model.jnt_limited[j] else (-np.inf, np.inf)
                total += 2 * float(max(abs(lo), abs(hi)))
        centres[n], radii[n] = point, total + extra
    return centres, radii


def obstacle_bounds(
    obstacles: Sequence[SphereObstacle], shapes: Sequence[Any] = ()
) -> tuple[np.ndarray, np.ndarray]:
    """Balls holding each static obstacle: ``(centres (N + S, 3), radii)`` [m], spheres first;
    a moving sphere gets radius inf (it may go anywhere). A shape's ball is centred on the
    middle of its vertices' box (MuJoCo collides with their convex hull, which it holds)."""
    centres, radii = [], []
    for ob in obstacles:
        centres.append(ob.centre)
        radii.append(np.inf if ob.moving else ob.radius)
    for sh in shapes:
        v = np.asarray(sh.vertices, dtype=float).reshape(-1, 3)
        c = (v.min(axis=0) + v.max(axis=0)) / 2
        centres.append(c)
        radii.append(float(np.linalg.norm(v - c, axis=1).max()))
    return np.asarray(centres, dtype=float).reshape(-1, 3), np.asarray(radii, dtype=float)


def reachable_obstacles(
    robot: RobotDescription, obstacles: Any, shapes: Any, threshold: float
) -> tuple[tuple[int, ...], tuple[int, ...], float]:
    """Which obstacles can come within ``threshold`` of a capsule: ``(kept spheres, kept shapes,
    bound)``, bound the least distance any left-out obstacle can reach (inf if none; else
    > threshold)."""
    if not len(obstacles) and not len(shapes):
        return (), (), np.inf
    m = robot.compiled()  # the robot's scene, compiled once
    ids = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, g) for g in robot.measured_geoms]
    if min(ids, default=0) < 0:  # the constructor reports it
        return tuple(range(len(obstacles))), tuple(range(len(shapes))), np.inf
    cc, cr = capsule_bounds(m, ids)
    oc, orad = obstacle_bounds(obstacles, shapes)
    with np.errstate(invalid="ignore"):
        gap = np.linalg.norm(oc[:, None, :] - cc[None, :, :], axis=2) - orad[:, None] - cr[None, :]
    low = np.where(np.isnan(gap), -np.inf, gap).min(axis=1)  # inf - inf: keep
    far = low > threshold
    n = len(obstacles)
    keep_s = tuple(int(i) for i in np.flatnonzero(~far[:n]))
    keep_k = tuple(int(k) for k in np.flatnonzero(~far[n:]))
    return keep_s, keep_k, float(low[far].min()) if far.any() else np.inf


def _ignore_warning(text: str) -> None:
    """MuJoCo's warning callback during a hold: its counters keep the count (`Plant.hold`)."""


def _compile(spec: mujoco.MjSpec, robot: RobotDescription) -> mujoco.MjModel:
    field_ = "plant.mjcf" if robot.arm is not None else "robot.mjcf"
    return compile_spec(spec, field_, str(robot.mjcf or "<generated>"))


class Plant:
    """The simulated arm. Holds each command for a number of physics steps (zero-order hold).

    Args:
        robot: The arm (`RobotDescription`; `ArmParams` for the paper's arm). The plant's own:
            it may differ from the planner's (mass mismatch).
        obstacles: Sphere obstacles in the scene.
        timestep: Physics timestep [s].
        mjcf_path: Optional user scene (see `build_model`).
        shapes: Static box and mesh obstacles (`mjnmpc.world.shapes`).
        cull: Leave out of the stepped model the static obstacles that cannot come within
            `EXACT_BELOW` of any capsule (see the module's notes); False: every obstacle, every
            pair (the reference the tests and `mjnmpc.studies.bench.plant` compare with).

    Attributes:
        kept: ``(sphere indices, shape indices)`` in the stepped model.
        far_bound: The least distance any left-out obstacle can reach [m] (inf: none left out).
    """

    def __init__(
        self,
        robot: RobotDescription | ArmParams = PAPER_ARM,
        obstacles: Sequence[SphereObstacle] = (),
        *,
        timestep: float = PLANT_TIMESTEP,
        mjcf_path: str | Path | None = None,
        extra_geoms: Callable[[Any], None] | None = None,
        shapes: Sequence[Any] = (),
        cull: bool = True,
    ) -> None:
        if not (np.isfinite(timestep) and timestep > 0):
            raise ConfigError("plant.timestep", timestep, "a finite number > 0 [s]")
        self.robot = desc = _robot(robot, mjcf_path)
        self.arm = desc.plant_arm  # the paper arm's plant parameters (None for MJCF arms)
        self.obstacles = tuple(obstacles)
        self.shapes = tuple(shapes)
        self._timestep, self._extra_geoms = timestep, extra_geoms
        if cull:
            keep_s, keep_k, self.far_bound = reachable_obstacles(
                desc, self.obstacles, self.shapes, EXACT_BELOW
            )
        else:
            keep_s, keep_k = tuple(range(len(self.obstacles))), tuple(range(len(self.shapes)))
            self.far_bound = np.inf
        self.kept = (keep_s, keep_k)
        self._full_model = None
        self.spec = build_spec(
            desc,
            self.obstacles,
            timestep=timestep,
            extra_geoms=extra_geoms,
            shapes=self.shapes,
            keep=self.kept,
        )
        self.model = m = _compile(self.spec, desc)
        desc.tune(m)
        self.data = mujoco.MjData(m)
        desc.check_scene(m)  # the arm's named elements, and only its joints and actuators
        self._index(keep_s)
        self.reset()

    def _index(self, keep_s) -> None:
        """The compiled model's indices the plant needs: the tool site, the actuator order,
        the kept obstacles' mocap bodies, the joint ranges; and the rollout's state specs."""
        m, robot = self.model, self.robot
        ids = {
            name: mujoco.mj_name2id(m, kind, name)
            for kind, names in (
                (mujoco.mjtObj.mjOBJ_ACTUATOR, robot.actuator_names),
                (mujoco.mjtObj.mjOBJ_SITE, (robot.site,)),
            )
            for name in names
        }
        self.ee_site = ids[robot.site]
        # ctrl in joint order -> MuJoCo's actuator order (an MJCF may declare motors in any order)
        order = np.array([ids[a] for a in robot.actuator_names])
        self._ctrl_order = None if np.array_equal(order, np.arange(m.nu)) else order
        self._kept_obstacles = [self.obstacles[i] for i in keep_s]
        self._obstacle_mocap = [
            int(m.body_mocapid[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, f"obstacle_{i}")])
            for i in keep_s
        ]
        self.n_distances = m.nsensordata  # the kept pairs
        self._mocap_moving = any(ob.moving for ob in self._kept_obstacles)
        self._spec = (
            (mujoco.mjtState.mjSTATE_CTRL | mujoco.mjtState.mjSTATE_MOCAP_POS)
            if self._mocap_moving
            else mujoco.mjtState.mjSTATE_CTRL
        )
        self._state_spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
        self._nstate = mujoco.mj_stateSize(m, self._state_spec)
        self._ncontrol = mujoco.mj_stateSize(m, self._spec)
        # one rollout object per plant, called without the wrapper's per-call checks, tiling and
        # allocation (`_hold_rollout` passes arrays of the exact shapes): the same C rollout
        self._roller = rollout.Rollout(nthread=0)
        # the kept spheres' centres and velocities, for their mocap positions at a time t
        self._mocap_c = np.array([ob.centre for ob in self._kept_obstacles], dtype=float)
        self._mocap_v = np.array([ob.velocity for ob in self._kept_obstacles], dtype=float)
        self._warning_counts = self.data.warning.number  # a live view of MuJoCo's counters
        self._mocap_pos = self.data.mocap_pos  # a live view (each attribute access makes one)
        rows = self._obstacle_mocap  # their rows of mocap_pos: a slice when they are in order
        in_order = rows == list(range(rows[0], rows[0] + len(rows))) if rows else False
        self._mocap_rows: slice | np.ndarray = (
            slice(rows[0], rows[0] + len(rows)) if in_order else np.array(rows, dtype=int)
        )
        # the joints' ranges in qpos order (hinge and slide joints only: nq = njnt)
        limited = m.jnt_limited.astype(bool)[:, None]
        self._ranges = np.where(limited, m.jnt_range, [-np.inf, np.inf])
        self._lo, self._hi = self._ranges[:, 0], self._ranges[:, 1]
        self._unlimited = not limited.any()  # only q = +-inf reaches a range of (-inf, inf)
        self._loop = None
        if robot.is_loop:
            from mjnmpc.robot.actuators import JointLoop

            self._loop = JointLoop(m, robot.drive)

    def _to_ctrl(self, u) -> np.ndarray:
        """Commands in joint order as MuJoCo's ``ctrl`` (actuator order)."""
        u = np.asarray(u, dtype=float)
        if self._ctrl_order is None:
            return u
        out = np.empty(self.model.nu)
        out[self._ctrl_order] = u
        return out

    def to_mjb(self) -> bytes:
        """The compiled model in MuJoCo's binary format, saved with each run so `mjnmpc render`
        replays exactly this plant (MJCF round trips lose digits of the rods' tiny axial inertia).
        With obstacles left out (`kept`): the same scene with every obstacle, as replays and
        plots draw them (the left-out ones cannot touch the arm, so the replay is the same)."""
        model = self.model
        if len(self.kept[0]) < len(self.obstacles) or len(self.kept[1]) < len(self.shapes):
            if self._full_model is None:
                self._full_model = _compile(
                    build_spec(
                        self.robot,
                        self.obstacles,
                        timestep=self._timestep,
                        extra_geoms=self._extra_geoms,
                        shapes=self.shapes,
                    ),
                    self.robot,
                )
                self.robot.tune(self._full_model)
            model = self._full_model
        buf = np.zeros(mujoco.mj_sizeModel(model), dtype=np.uint8)
        mujoco.mj_saveModel(model, None, buf)
        return buf.tobytes()

    @property
    def timestep(self) -> float:
        return float(self.model.opt.timestep)

    def reset(self, q0: ArrayLike | None = None, qd0: ArrayLike | None = None) -> None:
        """Reset to joint angles ``q0`` [rad] (default: the home keyframe) at rest, t = 0."""
        m, d = self.model, self.data
        self._warnings_seen = 0  # mj_resetData clears MuJoCo's warning counters
        if m.nkey:
            mujoco.mj_resetDataKeyframe(m, d, 0)
        else:
            mujoco.mj_resetData(m, d)
        if q0 is not None:
            d.qpos[:] = q0
        if qd0 is not None:
            d.qvel[:] = qd0
        d.ctrl[:] = 0
        self._set_mocap(0.0)
        mujoco.mj_forward(m, d)

    def _set_mocap(self, t: float) -> None:
        """The kept spheres' mocap bodies at time ``t`` [s]: `SphereObstacle.centre_at`'s
        centre + t velocity, for all of them in one expression."""
        if self._obstacle_mocap:
            self._mocap_pos[self._mocap_rows] = self._mocap_c + t * self._mocap_v

    @property
    def time(self) -> float:
        return float(self.data.time)

    def measure(self, t: float | None = None) -> Measurement:
        """Current state as a controller sees it, at MuJoCo's time or at ``t`` [s] (the loop's
        sample clock)."""
        d = self.data
        return Measurement(
            t=float(d.time) if t is None else t,
            q=d.qpos.copy(),
            qd=d.qvel.copy(),
            ee=d.site_xpos[self.ee_site].copy(),
        )

    def distances(self) -> np.ndarray:
        """Signed capsule-obstacle distances at the current state [m] (< 0: penetration), of
        the kept pairs (`n_distances`; every left-out obstacle is farther than `far_bound`)."""
        mujoco.mj_forward(self.model, self.data)
        return self.data.sensordata.copy()

    def hold(self, voltages: ArrayLike, n_steps: int) -> dict:
        """Apply ``voltages`` (the commands: volts for the paper's motors, the actuators' own
        controls for a ``motor`` drive, the joint set-points [rad or m] of a ``loop`` drive)
        for ``n_steps`` physics steps (zero-order hold).

        Returns per-step arrays for the states *before* each step (so consecutive calls cover
        every physics state once): ``t`` [s], ``q`` [rad], ``qd`` [rad/s] and the minimum
        signed distance ``clearance`` [m] (inf without obstacles): MuJoCo's, over every
        (measured geom, obstacle) pair, wherever it is below `EXACT_BELOW`; above, a lower bound
        of it that is itself >= `EXACT_BELOW` (see the module's notes); ``joint_limit``: whether
        a joint is at or past its range (bool per step).
        """
        m, d = self.model, self.data
        # MuJoCo's warnings (an unstable simulation) are counted (`warnings`), not printed
        # (`mjnmpc.robot.load.quiet_mujoco`, without its per-call generator and list)
        previous = mujoco.get_mju_user_warning()
        mujoco.set_mju_user_warning(_ignore_warning)
        try:
            if self.robot.is_loop:
                t, q, qd, sensors = self._hold_loop(np.asarray(voltages, dtype=float), n_steps)
            else:
                # the rollout clears MuJoCo's warning counters when it starts: what they hold
                # after it is new (counting from before would make a warning's next hold -1,
                # and a hold in pieces would sum a real warning away)
                self._warnings_seen = 0
                t, q, qd, sensors = self._hold_rollout(self._to_ctrl(voltages), n_steps)
            self._set_mocap(float(d.time))
            mujoco.mj_forward(m, d)
        finally:
            mujoco.set_mju_user_warning(previous)
        # (np.minimum.reduce is what ndarray.min calls)
        clearance = (
            np.minimum.reduce(sensors, axis=1) if self.n_distances else np.full(n_steps, np.inf)
        )
        if self.far_bound < np.inf:
            np.minimum(clearance, self.far_bound, out=clearance)
        return {
            "t": t,
            "q": q,
            "qd": qd,
            "clearance": clearance,
            "joint_limit": self._at_limits(q),
            "warnings": self._new_warnings(),
        }

    def _at_limits(self, q: np.ndarray) -> np.ndarray:
        """Per step (row of ``q``): whether a joint is at or past its range. Without limited
        joints, finite angles are never: all False at once (the comparisons cost ~3 us)."""
        if self._unlimited and np.isfinite(q).all():
            return np.zeros(len(q), dtype=bool)
        return np.logical_or.reduce((q <= self._lo) | (q >= self._hi), axis=1)

    def _mocap_at(self, ts: np.ndarray) -> np.ndarray:
        """(len(ts), 3 nmocap) mocap positions of the kept moving spheres at times ``ts``."""
        mocap = np.tile(self.data.mocap_pos, (len(ts), 1, 1))  # other mocap bodies stay put
        # the same centre + t velocity as `_set_mocap`, at every time
        mocap[:, self._mocap_rows] = self._mocap_c + ts[:, None, None] * self._mocap_v
        return mocap.reshape(len(ts), -1)

    def _hold_rollout(self, v: np.ndarray, n_steps: int):
        """The held controls through `mujoco.rollout`: (t, q, qd, sensors) before each step.
        Row 0 of the states is the state before the hold, rows 1..n the rollout's (it writes
        them in place): the rows before each step are the first n, the state after it the last."""
        m, d = self.model, self.data
        nu = m.nu
        if v.shape != (nu,):
            raise ValueError(f"Plant.hold: {nu} controls expected, got shape {v.shape}")
        states = np.empty((n_steps + 1, self._nstate))
        mujoco.mj_getState(m, d, states[0], self._state_spec)
        control = np.empty((1, n_steps, self._ncontrol))
        control[0, :, :nu] = v  # zero-order hold
        if self._mocap_moving:
            ts = float(d.time) + np.arange(n_steps) * m.opt.timestep
            control[0, :, nu:] = self._mocap_at(ts)
        sensors = np.empty((1, n_steps, m.nsensordata))
        self._roller.rollout(
            [m],
            [d],
            states[None, 0],
            control,
            control_spec=int(self._spec),
            skip_checks=True,
            nstep=n_steps,
            state=states[None, 1:],
            sensordata=sensors,
        )
        mujoco.mj_setState(m, d, states[-1], self._state_spec)
        d.ctrl[:] = v
        # state layout of mjSTATE_FULLPHYSICS: time, qpos, qvel, act, ...
        nq, nv = m.nq, m.nv
        before = states[:-1]
        return before[:, 0], before[:, 1 : 1 + nq], before[:, 1 + nq : 1 + nq + nv], sensors[0]

    def _hold_loop(self, r: np.ndarray, n_steps: int):
        """The joint-impedance loop of a ``loop`` drive (`mjnmpc.robot.actuators`) at every
        physics step, towards the set-points ``r``: (t, q, qd, sensors) before each step.
        mj_step1 computes M, the bias and the distances of the state; the loop's torque is
        sent through the actuators' own laws; mj_step2 integrates."""
        m, d = self.model, self.data
        loop = self._loop
        assert loop is not None  # a loop drive's plant has one (_index)
        h = float(m.opt.timestep)
        ts = float(d.time) + np.arange(n_steps) * h
        mocap = self._mocap_at(ts) if self._mocap_moving else None
        t, q = np.empty(n_steps), np.empty((n_steps, m.nq))
        qd, sensors = np.empty((n_steps, m.nv)), np.empty((n_steps, m.nsensordata))
        for i in range(n_steps):
            if mocap is not None:
                d.mocap_pos[:] = mocap[i].reshape(-1, 3)
            t[i], q[i], qd[i] = d.time, d.qpos, d.qvel
            mujoco.mj_step1(m, d)
            sensors[i] = d.sensordata
            loop.set_ctrl(d, r)
            mujoco.mj_step2(m, d)
        return t, q, qd, sensors

    def _new_warnings(self) -> int:
        """MuJoCo warnings (instability resets, full contact buffers, ...) since the last call.
        Read from one view of the counters: indexing ``data.warning`` builds an object per
        entry (~8 us a call), iterating it more (~80 us)."""
        total = sum(self._warning_counts.tolist())
        new, self._warnings_seen = total - self._warnings_seen, total
        return new
