"""An arm's kinematic tree read from a compiled `mujoco.MjModel`, as plain data (numpy): the
joints with their frames placed by Denavit-Hartenberg's rule, the inertias moved into them, the
actuators, the tool site and the collision capsules. What the planner's twin
(`mjnmpc.model.mjcf_twin`) turns into CasADi functions, and what the robot's description
(`mjnmpc.robot.catalog.mjcf_robot`) checks an arm file against. No CasADi here.

How the tree becomes data. Every degree of freedom (DOF) gets a frame whose z axis is its joint
axis and whose origin is on that axis. A constant pose (`_Pose`) takes the parent DOF's frame,
after its joint motion, to this DOF's frame before its joint motion; MuJoCo's body_pos/body_quat,
jnt_pos and the bodies welded on without a joint all fold into it, and the frames are placed by
Denavit-Hartenberg's rule (`_place_frames`) so that most of these poses are sparse. Only the
joint motion itself is symbolic (in the twin): a rotation about z by ``q - offset`` (offset =
MuJoCo's qpos0, i.e. a hinge's `ref`, less the DH turn) or a translation along z by
``q - qpos0``. Each body's inertia is moved into the frame of the last DOF it rides on, so a body
with several joints (MuJoCo applies them in order) becomes a chain of DOF frames of which only the
last carries mass.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

from mjnmpc.errors import ConfigError, unknown_key

__all__ = ["read_tree", "actuator_kind"]


class _Pose(NamedTuple):
    """A frame inside another: its axes (columns of ``rot``) and origin ``pos`` in the outer one."""

    rot: np.ndarray
    pos: np.ndarray

    def __matmul__(self, inner: _Pose) -> _Pose:
        return _Pose(self.rot @ inner.rot, self.pos + self.rot @ inner.pos)

    def apply(self, x) -> np.ndarray:
        """A point given in this frame, in the outer frame."""
        return self.pos + self.rot @ np.asarray(x, dtype=float)

    def inverse(self) -> _Pose:
        return _Pose(self.rot.T, -self.rot.T @ self.pos)


_IDENTITY = _Pose(np.eye(3), np.zeros(3))


def _quat_to_mat(quat) -> np.ndarray:
    """Rotation matrix of MuJoCo's unit quaternion (w, x, y, z)."""
    w, x, y, z = (float(c) for c in quat)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def _pose(quat, pos) -> _Pose:
    return _Pose(_quat_to_mat(quat), np.asarray(pos, dtype=float).copy())


def _z_to_axis(axis) -> np.ndarray:
    """A rotation whose third column is the unit vector ``axis`` (exact for coordinate axes)."""
    z = np.asarray(axis, dtype=float)
    helper = np.zeros(3)
    helper[np.argmin(np.abs(z))] = 1.0
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    return np.column_stack([x, np.cross(z, x), z])


@dataclass(frozen=True)
class _Dof:
    """One joint: its frame, and the rigid inertia that moves with it (in its own frame)."""

    kind: str  # "hinge" (rotation about z) or "slide" (translation along z)
    parent: int  # index of the parent DOF, -1 for the world
    tree: _Pose  # parent DOF's frame after its motion (or world) -> this frame before
    offset: float  # the joint motion is q - offset: MuJoCo's qpos0 (a hinge's `ref`),
    # less the turn the frame placement moved into the hinge
    mass: float  # [kg]
    moment: np.ndarray  # h = m c [kg m], c the centre of mass in this frame
    inertia: np.ndarray  # rotational inertia about this frame's origin [kg m^2], (3, 3)


@dataclass(frozen=True)
class _Tree:
    """Everything `MjcfTwin` needs, read from an MjModel by `read_tree`."""

    source: str
    dofs: tuple[_Dof, ...]
    joint_names: tuple[str, ...]
    joint_types: tuple[str, ...]
    joint_ranges: np.ndarray
    actuator_names: tuple[str, ...]
    actuator_ids: np.ndarray
    gear: np.ndarray
    ctrl_range: np.ndarray
    armature: np.ndarray
    damping: np.ndarray
    frictionloss: np.ndarray
    gravity: np.ndarray
    site: str
    site_frame: tuple[int, np.ndarray]  # (DOF or -1, position in that DOF's frame)
    capsule_geoms: tuple[str, ...]
    capsule_radii: np.ndarray
    capsule_frames: tuple[tuple[int, np.ndarray, np.ndarray], ...]  # (DOF, end a, end b)


def _name(model, kind: str, index: int) -> str:
    """``kind 'name'``, or ``kind #index`` for an unnamed element."""
    name = getattr(model, kind)(index).name
    return f"{kind} {name!r}" if name else f"{kind} #{index}"


def _names(model, kind: str, indices) -> list[str]:
    """The names of some elements, ``#index`` for unnamed ones."""
    return [getattr(model, kind)(i).name or f"#{i}" for i in indices]


def actuator_kind(mj: Any, model: Any, a: int) -> str:
    """The MJCF element an actuator most likely came from (for the error message)."""
    dyn, gain, bias = (
        int(model.actuator_dyntype[a]),
        int(model.actuator_gaintype[a]),
        int(model.actuator_biastype[a]),
    )
    g, b = model.actuator_gainprm[a], model.actuator_biasprm[a]
    if gain == mj.mjtGain.mjGAIN_DCMOTOR:
        return "<dcmotor>"
    if gain == mj.mjtGain.mjGAIN_MUSCLE:
        return "<muscle>"
    if dyn == mj.mjtDyn.mjDYN_NONE and gain == mj.mjtGain.mjGAIN_FIXED:
        if bias == mj.mjtBias.mjBIAS_NONE and g[0] == 1:
            return "<motor>"
        if bias == mj.mjtBias.mjBIAS_AFFINE and b[0] == 0 and b[1] == -g[0]:
            return "<position>"
        if bias == mj.mjtBias.mjBIAS_AFFINE and b[0] == 0 and b[1] == 0 and b[2] == -g[0]:
            return "<velocity>"
    if dyn == mj.mjtDyn.mjDYN_INTEGRATOR and bias == mj.mjtBias.mjBIAS_AFFINE:
        return "<intvelocity>"
    if dyn == mj.mjtDyn.mjDYN_NONE and gain == mj.mjtGain.mjGAIN_AFFINE and g[2] < 0:
        return "<damper>"
    return "<general>"


def _rx(c: float, s: float) -> np.ndarray:
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def _rz(c: float, s: float) -> np.ndarray:
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _frame(origin, x, z) -> _Pose:
    return _Pose(np.column_stack([x, np.cross(z, x), z]), np.asarray(origin, dtype=float))


def _common_normal(o1, z1, o2, z2):
    """Feet (f1, f2) and unit direction x (line 1 to line 2) of the common normal of two joint
    axes, or None when the feet lie far beyond the anchors (nearly parallel axes), where moving
    the frames there would cost accuracy. Parallel axes: the normal through o1; coincident
    axes: x None."""
    w = o2 - o1
    n = np.cross(z1, z2)
    s2 = float(n @ n)
    if s2 > 1e-28:
        t1, t2 = np.cross(w, z2) @ n / s2, np.cross(w, z1) @ n / s2
        if max(abs(t1), abs(t2)) > 2 * np.linalg.norm(w) + 1e-12:
            return None
        return o1 + t1 * z1, o2 + t2 * z2, n / np.sqrt(s2)
    r = w - (w @ z1) * z1
    length = np.linalg.norm(r)
    return o1, o1 + r, (r / length if length > 1e-12 else None)


def _plain_world(parents: list[int], plain: list[_Pose]) -> tuple[list[_Pose], dict[int, int]]:
    """The plain DOF frames in the world at qpos0, and each DOF's first child."""
    world0: list[_Pose] = []
    for i in range(len(parents)):
        world0.append((world0[parents[i]] if parents[i] >= 0 else _IDENTITY) @ plain[i])
    first_child: dict[int, int] = {}
    for i, p in enumerate(parents):
        first_child.setdefault(p, i)
    return world0, first_child


def _place_frames(parents: list[int], kinds: list[str], plain: list[_Pose]):
    """Slide each DOF frame along and turn it about its axis so most tree poses become sparse.

    This is the Denavit-Hartenberg placement (J. J. Craig, "Introduction to Robotics", 3rd ed.,
    2005, Sec. 3.4, in its original distal form): a DOF's frame sits where the common normal from
    its parent's axis meets its own, and a hinge's frame after its motion has x along the normal
    to its first child's axis, so that child's frame is Tz(d) Tx(a) Rx(alpha) away: one sparse
    rotation and two offsets instead of a dense pose. The turn theta of the DH table becomes the
    hinge's angle offset (free: MuJoCo's qpos0 is subtracted anyway); after a slide, which cannot
    turn, it stays as a constant Rz(theta). Other children and the roots keep a general pose.
    Joint motions about or along z commute with these moves, so the model is unchanged; on the
    7-joint chain of the tests this took ode_fn from 3957 to 2858 instructions.

    Args:
        parents: Parent DOF of each DOF (-1: the world).
        kinds: "hinge" or "slide" per DOF.
        plain: Pose of each DOF's plain frame (origin on the axis, z along it) in its parent's.

    Returns:
        (trees, angles, fix): the new parent -> DOF poses; per hinge, the turn from its frame
        before the motion to its frame after it at qpos0 [rad] (0 for slides); per DOF, the plain
        frame in the new one (to move what rides on the DOF).
    """
    n = len(parents)
    world0, first_child = _plain_world(parents, plain)
    origin = [f.pos for f in world0]  # each frame's origin on its axis
    # (foot on the parent's axis, direction) of the DH normal
    normal_in: list[tuple[np.ndarray, np.ndarray] | None] = [None] * n
    after: list[_Pose] = []
    trees: list[_Pose] = []
    angles = [0.0] * n
    for i in range(n):
        z = world0[i].rot[:, 2]
        given = normal_in[i]
        x_in = given[1] if given is not None else None
        x_out = None
        c = first_child.get(i)
        if c is not None:
            found = _common_normal(origin[i], z, world0[c].pos, world0[c].rot[:, 2])
            if found is not None:
                foot, origin[c], x_out = found
                if x_out is None:  # coincident axes: any x normal to both will do
                    x_out = x_in if x_in is not None else world0[i].rot[:, 0]
                normal_in[c] = (foot, x_out)
        if x_in is not None and (kinds[i] == "slide" or x_out is None):
            x_out = x_in
        elif x_out is None:
            x_out = world0[i].rot[:, 0]
        after.append(_frame(origin[i], x_out, z))
        p = parents[i]
        normal = normal_in[i]
        if normal is not None:
            tree, turned = _dh_pose(after[p], normal, origin[i], z, x_out)
            if kinds[i] == "hinge" and x_out is not x_in:
                angles[i] = turned
        else:
            tree = (after[p] if p >= 0 else _IDENTITY).inverse() @ after[i]
        trees.append(tree)
    fix = [after[i].inverse() @ world0[i] for i in range(n)]
    return trees, angles, fix


def _dh_pose(parent: _Pose, normal, origin, z, x_out) -> tuple[_Pose, float]:
    """The DH pose Tz(d) Rz(theta') Tx(a) Rx(alpha) of a frame at ``origin`` with axis ``z``
    from its placed parent frame, along the common ``normal`` (foot on the parent's axis,
    direction); and the hinge's turn from the normal to ``x_out`` [rad]."""
    foot, xn = normal
    xp, zp, op = parent.rot[:, 0], parent.rot[:, 2], parent.pos
    turn = np.eye(3) if xp is xn else _rz(xp @ xn, np.cross(xp, xn) @ zp)
    tree = _Pose(turn, np.array([0.0, 0.0, (foot - op) @ zp])) @ _Pose(
        _rx(zp @ z, np.cross(zp, z) @ xn), np.array([(origin - foot) @ xn, 0.0, 0.0])
    )
    return tree, float(np.arctan2(np.cross(xn, x_out) @ z, xn @ x_out))


def _check_scope(mj, model, source: str, kinds: dict[int, str]) -> None:
    """Refuse, in one line naming the element, what the twin does not model."""
    if model.ntendon > 0:
        raise ConfigError(
            f"{source}: tendons",
            _names(model, "tendon", range(model.ntendon)),
            "none (only joints driven by <motor> are supported)",
        )
    if model.neq > 0:
        raise ConfigError(
            f"{source}: equality constraints",
            _names(model, "equality", range(model.neq)),
            "none (the twin models an open kinematic tree)",
        )
    if model.njnt == 0:
        raise ConfigError(f"{source}: joints", 0, "at least one hinge or slide joint")
    for j in range(model.njnt):
        jtype = int(model.jnt_type[j])
        if jtype not in kinds:
            raise ConfigError(
                f"{source}: {_name(model, 'joint', j)}",
                mj.mjtJoint(jtype).name.removeprefix("mjJNT_").lower(),
                "hinge or slide joints only (a fixed-base arm)",
            )
        if model.jnt_stiffness[j] != 0:
            raise ConfigError(
                f"{source}: {_name(model, 'joint', j)} stiffness",
                float(model.jnt_stiffness[j]),
                "0 (joint springs are not modelled)",
            )
    for opt in ("density", "viscosity"):
        if getattr(model.opt, opt) != 0:
            raise ConfigError(
                f"{source}: option {opt}",
                float(getattr(model.opt, opt)),
                "0 (fluid forces are not modelled)",
            )


def _read_actuators(mj, model, source: str):
    """Per joint (qpos order): the index of its one <motor>, its gear and its ctrl range."""
    drivers: list[list[int]] = [[] for _ in range(model.njnt)]
    for a in range(model.nu):
        if int(model.actuator_trntype[a]) != mj.mjtTrn.mjTRN_JOINT:
            trn = mj.mjtTrn(int(model.actuator_trntype[a])).name.removeprefix("mjTRN_").lower()
            raise ConfigError(
                f"{source}: {_name(model, 'actuator', a)} transmission",
                trn,
                "a joint (<motor joint=...>)",
            )
        _check_law(mj, model, source, a)
        drivers[int(model.actuator_trnid[a, 0])].append(a)
    for j, acts in enumerate(drivers):
        if len(acts) != 1:
            raise ConfigError(
                f"{source}: {_name(model, 'joint', j)} actuators",
                _names(model, "actuator", acts),
                "exactly one actuator per joint",
            )
    ids = np.array([acts[0] for acts in drivers], dtype=int)
    gear = model.actuator_gear[ids, 0] * np.where(
        model.actuator_gaintype[ids] == mj.mjtGain.mjGAIN_FIXED, model.actuator_gainprm[ids, 0], 1.0
    )
    ctrl_range = np.where(
        model.actuator_ctrllimited[ids, None].astype(bool),
        model.actuator_ctrlrange[ids],
        [-np.inf, np.inf],
    )
    return ids, gear, ctrl_range


def _check_law(mj: Any, model: Any, source: str, a: int) -> None:
    """An actuator whose force is affine in ctrl, q and qd, without activation dynamics (motors,
    position, velocity and general servos); others (muscles, filters, integrators) refused."""
    G, B = mj.mjtGain, mj.mjtBias
    gain = int(model.actuator_gaintype[a])
    if (
        int(model.actuator_dyntype[a]) != mj.mjtDyn.mjDYN_NONE
        or gain not in (G.mjGAIN_FIXED, G.mjGAIN_AFFINE)
        or (gain == G.mjGAIN_AFFINE and np.any(model.actuator_gainprm[a, 1:3] != 0))
        or model.actuator_gainprm[a, 0] == 0
        or int(model.actuator_biastype[a]) not in (B.mjBIAS_NONE, B.mjBIAS_AFFINE)
    ):
        raise ConfigError(
            f"{source}: {_name(model, 'actuator', a)}",
            actuator_kind(mj, model, a),
            "a <motor>, <position>, <velocity> or <general> actuator: a constant gain, an "
            "affine bias, no activation dynamics",
        )


def _read_bodies(model, source: str, kinds: list[str]):
    """Walk the bodies (MuJoCo numbers parents first), giving every joint a plain DOF frame.

    Returns (parents, plain, attach, in_arm, bodies): per DOF its parent DOF and the pose of its
    plain frame (at its anchor, z along the axis) in the parent's; per body, (DOF it rides on or
    -1, its frame in that DOF's frame or the world) and whether it is part of the arm; per arm
    body with mass, (DOF, mass, inertial frame in the DOF's frame, principal moments).
    """
    attach: list[tuple[int, _Pose]] = [(-1, _IDENTITY)]
    in_arm = [False]
    parents: list[int] = []
    plain: list[_Pose] = []
    bodies = []
    for b in range(1, model.nbody):
        p = int(model.body_parentid[b])
        node, frame = attach[p]
        frame = frame @ _pose(model.body_quat[b], model.body_pos[b])
        in_arm.append(in_arm[p] or model.body_jntnum[b] > 0)
        for j in range(model.body_jntadr[b], model.body_jntadr[b] + model.body_jntnum[b]):
            # MuJoCo applies a body's joints in order, each about its anchor jnt_pos (hinge) or
            # along its axis (slide), both given in the body frame as moved by the joints before.
            anchor = model.jnt_pos[j] if kinds[j] == "hinge" else np.zeros(3)
            pre = _Pose(_z_to_axis(model.jnt_axis[j]), anchor.copy())
            parents.append(node)
            plain.append(frame @ pre)
            node = len(parents) - 1
            frame = pre.inverse()  # the body frame seen from the joint frame (after its motion)
        attach.append((node, frame))
        if in_arm[b] and model.body_gravcomp[b] != 0:
            raise ConfigError(
                f"{source}: {_name(model, 'body', b)} gravcomp",
                float(model.body_gravcomp[b]),
                "0 (gravity compensation is not modelled)",
            )
        if in_arm[b] and model.body_mass[b] > 0:
            bodies.append(
                (
                    node,
                    float(model.body_mass[b]),
                    frame @ _pose(model.body_iquat[b], model.body_ipos[b]),
                    model.body_inertia[b].copy(),
                )
            )
    return parents, plain, attach, in_arm, bodies


def _read_capsules(mj, model, source: str, in_arm: list[bool], point, only=None):
    """Names, radii and (DOF, end a, end b) of the arm's collision capsules, in geom id order
    (``only``: these capsule geoms, whatever their contype)."""
    names, radii, frames = [], [], []
    chosen = None
    if only is not None:
        chosen = {mj.mj_name2id(model, mj.mjtObj.mjOBJ_GEOM, n) for n in only}
    for g in range(model.ngeom):
        b = int(model.geom_bodyid[g])
        if chosen is not None:
            if g not in chosen or int(model.geom_type[g]) != mj.mjtGeom.mjGEOM_CAPSULE:
                continue
        elif (
            not in_arm[b]
            or int(model.geom_type[g]) != mj.mjtGeom.mjGEOM_CAPSULE
            or model.geom_contype[g] == 0
            and model.geom_conaffinity[g] == 0
        ):
            continue
        if not model.geom(g).name:
            raise ConfigError(
                f"{source}: geom #{g} (a collision capsule on {_name(model, 'body', b)}) name",
                "",
                "a name (the plant's distance sensors need one)",
            )
        geom = _pose(model.geom_quat[g], model.geom_pos[g])
        half = float(model.geom_size[g, 1])
        # MuJoCo's compiler aligns a fromto geom's z axis with from - to, so `from` is at +z.
        node, a = point(b, geom.apply([0, 0, half]))
        _, b_end = point(b, geom.apply([0, 0, -half]))
        frames.append((node, a, b_end))
        names.append(model.geom(g).name)
        radii.append(float(model.geom_size[g, 0]))
    return tuple(names), np.array(radii), tuple(frames)


def _passive(mj: Any, model: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(damping, frictionloss, gravity) as MuJoCo applies them (zero where its flags say)."""
    flags = int(model.opt.disableflags)
    off = mj.mjtDisableBit
    nv = model.nv
    no_friction = flags & (off.mjDSBL_FRICTIONLOSS | off.mjDSBL_CONSTRAINT)
    return (
        np.zeros(nv) if flags & off.mjDSBL_DAMPER else model.dof_damping.copy(),
        np.zeros(nv) if no_friction else model.dof_frictionloss.copy(),
        np.zeros(3) if flags & off.mjDSBL_GRAVITY else model.opt.gravity.copy(),
    )


def _dof_inertias(nq: int, bodies, fix: list[_Pose]):
    """The bodies' inertias, moved into the placed DOF frames (parallel-axis theorem):
    (mass (nq,), first moment (nq, 3), rotational inertia (nq, 3, 3))."""
    mass, moment, inertia = np.zeros(nq), np.zeros((nq, 3)), np.zeros((nq, 3, 3))
    for node, m, principal, moments in bodies:
        frame = fix[node] @ principal
        c = frame.pos
        mass[node] += m
        moment[node] += m * c
        inertia[node] += frame.rot @ np.diag(moments) @ frame.rot.T + m * (
            c @ c * np.eye(3) - np.outer(c, c)
        )
    return mass, moment, inertia


def read_tree(model: Any, site: str, source: str, capsules: Sequence[str] | None = None) -> _Tree:
    """The arm of ``model`` (a compiled `mujoco.MjModel`) as data, up to the tool ``site``;
    refuses what is out of scope in one line naming the element (`ConfigError`).
    ``capsules``: the planner's capsule geoms (default: the arm's named collision capsules)."""
    from mjnmpc._mujoco import mujoco as mj  # not at the top: the caller holds an MjModel

    kind_of = {int(mj.mjtJoint.mjJNT_HINGE): "hinge", int(mj.mjtJoint.mjJNT_SLIDE): "slide"}
    _check_scope(mj, model, source, kind_of)
    actuator_ids, gear, ctrl_range = _read_actuators(mj, model, source)
    sites = [model.site(i).name for i in range(model.nsite)]
    if site not in sites:
        raise unknown_key(f"{source}: site", site, sites)

    nq = model.njnt  # hinge and slide joints only, so nq = nv = njnt
    kinds = [kind_of[int(model.jnt_type[j])] for j in range(nq)]
    parents, plain, attach, in_arm, bodies = _read_bodies(model, source, kinds)
    trees, angles, fix = _place_frames(parents, kinds, plain)
    mass, moment, inertia = _dof_inertias(nq, bodies, fix)
    offsets = [float(model.qpos0[i]) - angles[i] for i in range(nq)]
    dofs = tuple(
        _Dof(kinds[i], parents[i], trees[i], offsets[i], float(mass[i]), moment[i], inertia[i])
        for i in range(nq)
    )

    def point(b: int, x) -> tuple[int, np.ndarray]:
        """A point given in body b's frame: (DOF or -1, the point in the placed DOF frame)."""
        node, frame = attach[b]
        return node, (frame if node < 0 else fix[node] @ frame).apply(x)

    s = sites.index(site)
    capsule_geoms, capsule_radii, capsule_frames = _read_capsules(
        mj, model, source, in_arm, point, capsules
    )
    damping, frictionloss, gravity = _passive(mj, model)
    return _Tree(
        source=source,
        dofs=dofs,
        joint_names=tuple(model.joint(j).name for j in range(nq)),
        joint_types=tuple(kinds),
        joint_ranges=np.where(
            model.jnt_limited[:, None].astype(bool), model.jnt_range, [-np.inf, np.inf]
        ),
        actuator_names=tuple(model.actuator(a).name for a in actuator_ids),
        actuator_ids=actuator_ids,
        gear=gear,
        ctrl_range=ctrl_range,
        armature=model.dof_armature.copy(),
        damping=damping,
        frictionloss=frictionloss,
        gravity=gravity,
        site=site,
        site_frame=point(int(model.site_bodyid[s]), model.site_pos[s]),
        capsule_geoms=capsule_geoms,
        capsule_radii=capsule_radii,
        capsule_frames=capsule_frames,
    )
