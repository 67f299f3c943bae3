"""`MjcfTwin`: the CasADi twin of an MJCF arm, derived from its compiled `mujoco.MjModel`.

`derive_twin` reads the kinematic tree of a model (hinge and slide joints, each driven by one
``<motor>``) and builds, in CasADi SX, what `ArmModel` has in closed form for the paper's arm:
forward kinematics of a tool site, the collision capsules, the joint-space mass matrix by the
composite-rigid-body algorithm and the bias forces by recursive Newton-Euler (Featherstone, "Rigid
Body Dynamics Algorithms", Springer 2008: RNEA Sec. 5.3, CRBA Sec. 6.2, and the tree-sparse L'DL
factorisation of Ch. 6), and the forward dynamics MuJoCo integrates:

``(M(q) + diag(armature)) qdd = gear ctrl - damping qd - bias(q, qd) - frictionloss tanh(qd / eps)``

with eps = `mjnmpc.model.dynamics.DRY_FRICTION_SMOOTHING` (MuJoCo itself treats frictionloss as a
constraint; the tanh is the smooth stand-in the planner can differentiate).

How the tree becomes data. Every degree of freedom (DOF) gets a frame whose z axis is its joint
axis and whose origin is on that axis. A constant pose (`_Pose`, numpy) takes the parent DOF's
frame, after its joint motion, to this DOF's frame before its joint motion; MuJoCo's
body_pos/body_quat, jnt_pos and the bodies welded on without a joint all fold into it, and the
frames are placed by Denavit-Hartenberg's rule (`_place_frames`) so that most of these poses are
sparse. Only the joint motion itself is symbolic: a rotation about z by ``q - offset`` (offset =
MuJoCo's qpos0, i.e. a hinge's `ref`, less the DH turn) or a translation along z by
``q - qpos0``. Each body's inertia is moved into the frame of the last DOF it rides on, so a body
with several joints (MuJoCo applies them in order) becomes a chain of DOF frames of which only the
last carries mass.

Spatial algebra is written with 3-vectors (Featherstone Ch. 2 in split form): a motion is
(angular w, linear v at the frame origin), a force is (moment n about the origin, force f), a rigid
inertia is (mass m, first moment h = m c, rotational inertia about the origin).

This module does not import MuJoCo at import time (``mjnmpc.model`` stays MuJoCo-free); it reads
the MjModel it is given and takes MuJoCo's enum values from the ``mujoco`` module already loaded.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import casadi as ca
import numpy as np

from mjnmpc.errors import ConfigError, unknown_key
from mjnmpc.model.dynamics import DRY_FRICTION_SMOOTHING

__all__ = ["MjcfTwin", "derive_twin"]


# ---------------------------------------------------------------------------------------------
# Constant rigid transforms (numpy)
# ---------------------------------------------------------------------------------------------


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


# ---------------------------------------------------------------------------------------------
# The tree, as data
# ---------------------------------------------------------------------------------------------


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
    """Everything `MjcfTwin` needs, read from an MjModel by `_read_tree`."""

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


def _actuator_kind(mj, model, a: int) -> str:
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


def _check_force_limit(field: str, limited: bool, force_range, span) -> None:
    """A force clamp is accepted only where it can never act (it is not modelled)."""
    if limited and not (force_range[0] <= min(span) and max(span) <= force_range[1]):
        raise ConfigError(
            field,
            [float(x) for x in force_range],
            f"a range covering gear * ctrlrange = {[float(x) for x in span]}"
            " (force clamping is not modelled)",
        )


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
    world0 = []  # plain frames in the world at qpos0
    for i in range(n):
        world0.append((world0[parents[i]] if parents[i] >= 0 else _IDENTITY) @ plain[i])
    first_child: dict[int, int] = {}
    for i, p in enumerate(parents):
        first_child.setdefault(p, i)
    origin = [f.pos for f in world0]  # each frame's origin on its axis
    normal_in = [None] * n  # (foot on the parent's axis, direction) of the DH normal
    after, trees, angles = [], [], [0.0] * n
    for i in range(n):
        z = world0[i].rot[:, 2]
        x_in = normal_in[i][1] if normal_in[i] is not None else None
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
        if normal_in[i] is not None:
            foot, xn = normal_in[i]
            xp, zp, op = after[p].rot[:, 0], after[p].rot[:, 2], after[p].pos
            turn = np.eye(3) if xp is xn else _rz(xp @ xn, np.cross(xp, xn) @ zp)
            tree = _Pose(turn, np.array([0.0, 0.0, (foot - op) @ zp])) @ _Pose(
                _rx(zp @ z, np.cross(zp, z) @ xn), np.array([(origin[i] - foot) @ xn, 0.0, 0.0])
            )
            if kinds[i] == "hinge" and x_out is not x_in:
                angles[i] = float(np.arctan2(np.cross(xn, x_out) @ z, xn @ x_out))
        else:
            tree = (after[p] if p >= 0 else _IDENTITY).inverse() @ after[i]
        trees.append(tree)
    fix = [after[i].inverse() @ world0[i] for i in range(n)]
    return trees, angles, fix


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
        kind = _actuator_kind(mj, model, a)
        if kind != "<motor>":
            raise ConfigError(
                f"{source}: {_name(model, 'actuator', a)}",
                kind,
                "a <motor> (only <motor> actuators are supported)",
            )
        drivers[int(model.actuator_trnid[a, 0])].append(a)
    for j, acts in enumerate(drivers):
        if len(acts) != 1:
            raise ConfigError(
                f"{source}: {_name(model, 'joint', j)} actuators",
                _names(model, "actuator", acts),
                "exactly one <motor> per joint",
            )
    ids = np.array([acts[0] for acts in drivers], dtype=int)
    gear = model.actuator_gear[ids, 0].copy()
    ctrl_range = np.where(
        model.actuator_ctrllimited[ids, None].astype(bool),
        model.actuator_ctrlrange[ids],
        [-np.inf, np.inf],
    )
    for j, a in enumerate(ids):
        span = gear[j] * ctrl_range[j]
        _check_force_limit(
            f"{source}: {_name(model, 'actuator', a)} forcerange",
            bool(model.actuator_forcelimited[a]),
            model.actuator_forcerange[a],
            span,
        )
        _check_force_limit(
            f"{source}: {_name(model, 'joint', j)} actuatorfrcrange",
            bool(model.jnt_actfrclimited[j]),
            model.jnt_actfrcrange[j],
            span,
        )
    return ids, gear, ctrl_range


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


def _read_capsules(mj, model, source: str, in_arm: list[bool], point):
    """Names, radii and (DOF, end a, end b) of the arm's collision capsules, in geom id order."""
    names, radii, frames = [], [], []
    for g in range(model.ngeom):
        b = int(model.geom_bodyid[g])
        if (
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


def _read_tree(model, site: str, source: str) -> _Tree:
    from mjnmpc._mujoco import (
        mujoco as mj,  # here, not at the top: the caller holds an MjModel, so it is loaded
    )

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
    # The inertias, moved into the placed DOF frames (parallel-axis theorem).
    mass, moment, inertia = np.zeros(nq), np.zeros((nq, 3)), np.zeros((nq, 3, 3))
    for node, m, principal, moments in bodies:
        frame = fix[node] @ principal
        c = frame.pos
        mass[node] += m
        moment[node] += m * c
        inertia[node] += frame.rot @ np.diag(moments) @ frame.rot.T + m * (
            c @ c * np.eye(3) - np.outer(c, c)
        )
    dofs = tuple(
        _Dof(
            kinds[i],
            parents[i],
            trees[i],
            float(model.qpos0[i]) - angles[i],
            float(mass[i]),
            moment[i],
            inertia[i],
        )
        for i in range(nq)
    )

    def point(b: int, x) -> tuple[int, np.ndarray]:
        """A point given in body b's frame: (DOF or -1, the point in the placed DOF frame)."""
        node, frame = attach[b]
        return node, (frame if node < 0 else fix[node] @ frame).apply(x)

    s = sites.index(site)
    capsule_geoms, capsule_radii, capsule_frames = _read_capsules(mj, model, source, in_arm, point)
    flags = int(model.opt.disableflags)
    off = mj.mjtDisableBit
    no_friction = flags & (off.mjDSBL_FRICTIONLOSS | off.mjDSBL_CONSTRAINT)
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
        damping=np.zeros(nq) if flags & off.mjDSBL_DAMPER else model.dof_damping.copy(),
        frictionloss=np.zeros(nq) if no_friction else model.dof_frictionloss.copy(),
        gravity=np.zeros(3) if flags & off.mjDSBL_GRAVITY else model.opt.gravity.copy(),
        site=site,
        site_frame=point(int(model.site_bodyid[s]), model.site_pos[s]),
        capsule_geoms=capsule_geoms,
        capsule_radii=capsule_radii,
        capsule_frames=capsule_frames,
    )


# ---------------------------------------------------------------------------------------------
# Spatial algebra (symbolic): motions (w, v), forces (n, f), inertias (m, h, I)
# ---------------------------------------------------------------------------------------------
# A transform is the pose (R, p) of an inner frame in an outer one; R None means identity and p
# None means zero, so constant parts cost nothing where they are trivial.


class _Inertia(NamedTuple):
    m: float  # [kg] (always a number: masses are constant)
    h: object  # first moment m c, 3x1 [kg m]
    rot: object  # rotational inertia about the frame origin, symmetric 3x3 [kg m^2]


def _const(x) -> ca.DM | None:
    """A numpy constant as a sparse DM (exact zeros dropped), or None if it is trivial."""
    x = np.asarray(x, dtype=float)
    if (x.ndim == 2 and np.array_equal(x, np.eye(3))) or (x.ndim == 1 and not x.any()):
        return None
    return ca.sparsify(ca.DM(x))


def _motion_in(R, p, w, v):
    """Featherstone's X m: a motion given in the outer frame, in the inner frame."""
    if p is not None:
        v = v + ca.cross(w, p)
    if R is not None:
        w, v = ca.mtimes(R.T, w), ca.mtimes(R.T, v)
    return w, v


def _force_out(R, p, n, f):
    """Featherstone's X^T f: a force given in the inner frame, in the outer frame."""
    if R is not None:
        n, f = ca.mtimes(R, n), ca.mtimes(R, f)
    if p is not None:
        n = n + ca.cross(p, f)
    return n, f


def _cross_motion(w, v, w2, v2):
    """(w, v) x (w2, v2): the derivative of a motion carried by the motion (w, v)."""
    return ca.cross(w, w2), ca.cross(w, v2) + ca.cross(v, w2)


def _cross_force(w, v, n, f):
    """(w, v) x* (n, f): the derivative of a force carried by the motion (w, v)."""
    return ca.cross(w, n) + ca.cross(v, f), ca.cross(w, f)


def _apply_inertia(inertia: _Inertia, w, v):
    """I (w, v): the momentum (n, f) of a rigid inertia moving with (w, v)."""
    return (
        ca.mtimes(inertia.rot, w) + ca.cross(inertia.h, v),
        inertia.m * v - ca.cross(inertia.h, w),
    )


def _symmetric(entries) -> ca.SX:
    """A 3x3 symmetric SX from a dict {(i, j): value} of its upper triangle (one node each)."""
    rows = [[entries[min(i, j), max(i, j)] for j in range(3)] for i in range(3)]
    return ca.vertcat(*[ca.horzcat(*r) for r in rows])


_UPPER = ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2))


def _inertia_out(inertia: _Inertia, R, p) -> _Inertia:
    """X* I X^-1: an inertia given in the inner frame, in the outer frame (Featherstone Ch. 2)."""
    m, h, rot = inertia
    if R is not None:
        h = ca.mtimes(R, h)
        rr = ca.mtimes(R, rot)
        rot = _symmetric({(i, j): ca.dot(rr[i, :].T, R[j, :].T) for i, j in _UPPER})
    if p is not None:
        # About the outer origin: R I R' + 2 (p.h) 1 - (p h' + h p') + m (|p|^2 1 - p p').
        ph, pp = ca.dot(p, h), ca.dot(p, p)
        rot = _symmetric(
            {
                (i, j): rot[i, j]
                + (2 * ph + m * pp if i == j else 0)
                - (p[i] * h[j] + h[i] * p[j])
                - m * p[i] * p[j]
                for i, j in _UPPER
            }
        )
        h = h + m * p
    return _Inertia(m, h, rot)


def _add_inertia(a: _Inertia, b: _Inertia) -> _Inertia:
    return _Inertia(a.m + b.m, a.h + b.h, a.rot + b.rot)


_EZ = ca.DM([0.0, 0.0, 1.0])
_ZERO3 = ca.DM.zeros(3, 1)


def _ltdl_solve(h: list[list], parent: tuple[int, ...], b: list) -> ca.SX:
    """Solve H x = b for SPD H by H = L' D L, L unit lower triangular (Featherstone Ch. 6).

    The factorisation runs from the leaves up and only touches ancestor pairs, so a branched
    tree has no fill-in. ``h`` is the full matrix as nested lists (overwritten).
    """
    n = len(b)
    for k in reversed(range(n)):
        i = parent[k]
        while i >= 0:
            a = h[k][i] / h[k][k]
            j = i
            while j >= 0:
                h[i][j] = h[i][j] - h[k][j] * a
                j = parent[j]
            h[k][i] = a
            i = parent[i]
    x = list(b)
    for k in reversed(range(n)):  # L' y = b
        i = parent[k]
        while i >= 0:
            x[i] = x[i] - h[k][i] * x[k]
            i = parent[i]
    x = [x[k] / h[k][k] for k in range(n)]  # D z = y
    for k in range(n):  # L x = z
        i = parent[k]
        while i >= 0:
            x[k] = x[k] - h[k][i] * x[i]
            i = parent[i]
    return ca.vertcat(*[ca.SX(e) for e in x])


# ---------------------------------------------------------------------------------------------
# The twin
# ---------------------------------------------------------------------------------------------


class MjcfTwin:
    """An MJCF arm as CasADi Functions over SX, callable with numpy. Build it with `derive_twin`.

    ``ctrl`` is in joint (qpos) order: entry i drives joint i through MuJoCo actuator
    ``actuator_ids[i]``, so a plant sets ``data.ctrl[twin.actuator_ids] = ctrl``
    (`to_mujoco_ctrl`). Actuators may be declared in any order in the MJCF.

    Attributes:
        nq: Number of joints (= nv = nu).
        joint_names, joint_types: Per joint, in qpos order; types are "hinge" or "slide".
        joint_ranges: (nq, 2) limits [rad or m]; +-inf where the joint is not limited.
        actuator_names: The actuator driving each joint (qpos order).
        actuator_ids: MuJoCo index of that actuator, (nq,) int.
        gear: Force per unit control, (nq,) [N m or N per ctrl unit].
        ctrl_range: (nq, 2) control limits; +-inf where not ctrllimited.
        armature, damping, frictionloss: dof_armature [kg m^2], dof_damping [N m s/rad],
            dof_frictionloss [N m] (damping and frictionloss zero if MuJoCo's flags disable them).
        gravity: opt.gravity [m/s^2] (zero if disabled).
        site: The tool site whose position `fk` gives.
        capsule_geoms, capsule_radii: The arm's collision capsules (geom id order), radii [m].
        source: The name used in error messages.
    """

    def __init__(self, tree: _Tree) -> None:
        if not isinstance(tree, _Tree):
            raise ConfigError("tree", type(tree).__name__, "the output of derive_twin()")
        self._tree = t = tree
        self.source = t.source
        self.nq = len(t.dofs)
        self.joint_names, self.joint_types, self.joint_ranges = (
            t.joint_names,
            t.joint_types,
            t.joint_ranges,
        )
        self.actuator_names, self.actuator_ids = t.actuator_names, t.actuator_ids
        self.gear, self.ctrl_range = t.gear, t.ctrl_range
        self.armature, self.damping, self.frictionloss = t.armature, t.damping, t.frictionloss
        self.gravity, self.site = t.gravity, t.site
        self.capsule_geoms, self.capsule_radii = t.capsule_geoms, t.capsule_radii
        self._parent = tuple(d.parent for d in t.dofs)
        self._trees = [(_const(d.tree.rot), _const(d.tree.pos)) for d in t.dofs]
        self._inertias = [_Inertia(d.mass, ca.DM(d.moment), ca.DM(d.inertia)) for d in t.dofs]

        nq = self.nq
        q, qd, ctrl = ca.SX.sym("q", nq), ca.SX.sym("qd", nq), ca.SX.sym("ctrl", nq)
        p = self.site_position(q)
        self.fk_fn = ca.Function("fk", [q], [p], ["q"], ["p"])
        self.jacobian_fn = ca.Function("site_jacobian", [q], [ca.jacobian(p, q)], ["q"], ["J"])
        ends = [e for seg in self.capsule_segments(q) for e in seg]
        self.capsules_fn = ca.Function(
            "capsules", [q], [ca.horzcat(*ends) if ends else ca.SX(3, 0)], ["q"], ["ends"]
        )
        # ca.cse, measured on the 7-joint chain of tests/test_mjcf_twin.py (CasADi 3.8.2): M
        # 1378 -> 1258 instructions, bias 1483 -> 1483, ode 2978 -> 2858; compiled with gcc -O2
        # the times do not change (gcc eliminates the same subexpressions). Kept: it never costs.
        self.mass_fn = ca.Function("M", [q], [ca.cse(self.mass_matrix(q))], ["q"], ["M"])
        self.bias_fn = ca.Function(
            "bias", [q, qd], [ca.cse(self.bias_forces(q, qd))], ["q", "qd"], ["bias"]
        )
        self.gravity_fn = ca.Function("G", [q], [ca.cse(self.gravity_forces(q))], ["q"], ["G"])
        qdd = ca.cse(self.joint_acceleration(q, qd, ctrl))
        self.qdd_fn = ca.Function("qdd", [q, qd, ctrl], [qdd], ["q", "qd", "ctrl"], ["qdd"])
        x = ca.vertcat(q, qd)
        self.ode_fn = ca.Function("ode", [x, ctrl], [ca.vertcat(qd, qdd)], ["x", "ctrl"], ["xdot"])

    # -- kinematics ------------------------------------------------------------------------------
    def _joint_motions(self, q) -> list[tuple]:
        """Per DOF, the symbolic pose (R, p) of its frame after the joint motion in the frame
        before it: a rotation about z by q - offset (hinge) or a shift along z (slide)."""
        out = []
        for i, dof in enumerate(self._tree.dofs):
            s = q[i] - dof.offset if dof.offset != 0 else q[i]
            if dof.kind == "hinge":
                c, sn = ca.cos(s), ca.sin(s)
                rz = ca.SX(3, 3)
                rz[0, 0], rz[0, 1], rz[1, 0], rz[1, 1], rz[2, 2] = c, -sn, sn, c, 1
                out.append((rz, None))
            else:
                out.append((None, ca.vertcat(0, 0, s)))
        return out

    def _world_frames(self, q) -> list[tuple]:
        """World rotation and origin of every DOF frame after its motion (parent frame, then the
        constant tree pose, then the joint motion)."""
        frames = []
        for i, (rj, pj) in enumerate(self._joint_motions(q)):
            rt, pt = self._trees[i]
            if self._parent[i] < 0:
                rw, pw = ca.DM.eye(3), ca.DM.zeros(3, 1)
            else:
                rw, pw = frames[self._parent[i]]
            if pt is not None:
                pw = pw + ca.mtimes(rw, pt)
            if rt is not None:
                rw = ca.mtimes(rw, rt)
            if pj is not None:
                pw = pw + ca.mtimes(rw, pj)
            if rj is not None:
                rw = ca.mtimes(rw, rj)
            frames.append((rw, pw))
        return frames

    @staticmethod
    def _point(frames, node: int, x) -> ca.SX:
        if node < 0:
            return ca.SX(ca.DM(x))
        rw, pw = frames[node]
        return pw + ca.mtimes(rw, ca.DM(x))

    def site_position(self, q) -> ca.SX:
        """World position of the tool site [m], 3x1, for SX joint positions ``q`` [rad or m]."""
        node, x = self._tree.site_frame
        return self._point(self._world_frames(q), node, x)

    def capsule_segments(self, q) -> list[tuple[ca.SX, ca.SX]]:
        """World end points (a, b) of each collision capsule's axis [m], 3x1 each.

        a is MJCF ``fromto``'s `from`, b its `to`; a capsule given by pos/quat/size has a at +z.
        """
        frames = self._world_frames(q)
        return [
            (self._point(frames, node, a), self._point(frames, node, b))
            for node, a, b in self._tree.capsule_frames
        ]

    # -- dynamics --------------------------------------------------------------------------------
    def _axis(self, i: int):
        """The motion subspace S_i as (w, v): unit rotation or translation along z."""
        return (_EZ, _ZERO3) if self._tree.dofs[i].kind == "hinge" else (_ZERO3, _EZ)

    def _project(self, i: int, n, f):
        """S_i' (n, f): the joint-space component of a force."""
        return n[2] if self._tree.dofs[i].kind == "hinge" else f[2]

    def _crba(self, motions) -> list[list]:
        """Composite-rigid-body algorithm (Featherstone Sec. 6.2), links only.

        Returns the mass matrix as nested lists; entries of unrelated DOFs (not ancestor and
        descendant) are 0.
        """
        n = self.nq
        comp = list(self._inertias)
        for i in reversed(range(n)):
            lam = self._parent[i]
            if lam >= 0:
                moved = _inertia_out(_inertia_out(comp[i], *motions[i]), *self._trees[i])
                comp[lam] = _add_inertia(comp[lam], moved)
        h = [[0] * n for _ in range(n)]
        for i in range(n):
            force = _apply_inertia(comp[i], *self._axis(i))
            h[i][i] = self._project(i, *force)
            j = i
            while self._parent[j] >= 0:
                force = _force_out(*self._trees[j], *_force_out(*motions[j], *force))
                j = self._parent[j]
                h[i][j] = h[j][i] = self._project(j, *force)
        return h

    def _rnea(self, motions, qd) -> ca.SX:
        """Recursive Newton-Euler (Featherstone Sec. 5.3) at qdd = 0: MuJoCo's qfrc_bias.

        Gravity enters as a base acceleration -g, so no body needs its own gravity term.
        """
        n = self.nq
        base = (_ZERO3, ca.DM(-self._tree.gravity))
        vel, acc, force = [None] * n, [None] * n, [None] * n
        for i in range(n):
            lam = self._parent[i]
            v_in, a_in = ((_ZERO3, _ZERO3), base) if lam < 0 else (vel[lam], acc[lam])
            sw, sv = self._axis(i)
            vj = (sw * qd[i], sv * qd[i])
            v = _motion_in(*motions[i], *_motion_in(*self._trees[i], *v_in))
            v = (v[0] + vj[0], v[1] + vj[1])
            a = _motion_in(*motions[i], *_motion_in(*self._trees[i], *a_in))
            c = _cross_motion(*v, *vj)
            a = (a[0] + c[0], a[1] + c[1])
            vel[i], acc[i] = v, a
            mom = _apply_inertia(self._inertias[i], *v)
            ia = _apply_inertia(self._inertias[i], *a)
            cf = _cross_force(*v, *mom)
            force[i] = (ia[0] + cf[0], ia[1] + cf[1])
        tau = [None] * n
        for i in reversed(range(n)):
            tau[i] = self._project(i, *force[i])
            lam = self._parent[i]
            if lam >= 0:
                f = _force_out(*self._trees[i], *_force_out(*motions[i], *force[i]))
                force[lam] = (force[lam][0] + f[0], force[lam][1] + f[1])
        return ca.vertcat(*[ca.SX(t) for t in tau])

    def mass_matrix(self, q) -> ca.SX:
        """M(q) by CRBA [kg m^2; kg for slides], nq x nq, links only (no armature)."""
        return ca.blockcat([[ca.SX(e) for e in row] for row in self._crba(self._joint_motions(q))])

    def bias_forces(self, q, qd) -> ca.SX:
        """C(q, qd) qd + G(q) by RNEA [N m or N] (MuJoCo's ``qfrc_bias``)."""
        return self._rnea(self._joint_motions(q), qd)

    def gravity_forces(self, q) -> ca.SX:
        """G(q) [N m or N]: RNEA at rest."""
        return self._rnea(self._joint_motions(q), ca.DM.zeros(self.nq))

    def joint_acceleration(self, q, qd, ctrl) -> ca.SX:
        """qdd [rad/s^2 or m/s^2] for controls ``ctrl`` (joint order), as MuJoCo's forward
        dynamics without constraints:
        (M + diag(armature)) qdd = gear ctrl - damping qd - bias - frictionloss tanh(qd / eps).

        The solve is the tree-sparse L'DL of `_ltdl_solve`. Measured on the 7-joint chain of
        tests/test_mjcf_twin.py (ode_fn after ca.cse, CasADi 3.8.2): ca.solve (SX: a symbolic
        QR) 3488 instructions and 0.79 us per evaluation compiled with gcc -O2; this L'DL 2858
        and 0.52-0.57 us (ca.ldl + ca.ldl_solve builds the same operations on a chain: 2858).
        Times in CasADi's virtual machine (map over 2000 points) scattered between 9 and 17 us
        for all three on this shared machine, so the instruction count decided.
        """
        motions = self._joint_motions(q)
        h = self._crba(motions)
        for i in range(self.nq):
            h[i][i] = h[i][i] + self.armature[i]
        tau = ca.DM(self.gear) * ctrl - ca.DM(self.damping) * qd - self._rnea(motions, qd)
        if np.any(self.frictionloss):
            tau = tau - ca.DM(self.frictionloss) * ca.tanh(qd / DRY_FRICTION_SMOOTHING)
        return _ltdl_solve(h, self._parent, [tau[i] for i in range(self.nq)])

    # -- numpy conveniences ----------------------------------------------------------------------
    def fk(self, q) -> np.ndarray:
        """Tool-site position [m], (3,)."""
        return np.asarray(self.fk_fn(q)).ravel()

    def jacobian(self, q) -> np.ndarray:
        """d(site position)/dq, (3, nq) [m/rad or 1]."""
        return np.asarray(self.jacobian_fn(q))

    def capsule_points(self, q) -> np.ndarray:
        """Capsule axis end points [m], (K, 2, 3): [k, 0] is `from`, [k, 1] is `to`."""
        return np.asarray(self.capsules_fn(q)).T.reshape(-1, 2, 3)

    def mass(self, q) -> np.ndarray:
        """M(q), links only (no armature), (nq, nq)."""
        return np.asarray(self.mass_fn(q).full())

    def bias(self, q, qd) -> np.ndarray:
        """C + G (MuJoCo's qfrc_bias), (nq,)."""
        return np.asarray(self.bias_fn(q, qd)).ravel()

    def gravity_torques(self, q) -> np.ndarray:
        """G(q), (nq,)."""
        return np.asarray(self.gravity_fn(q)).ravel()

    def qdd(self, q, qd, ctrl) -> np.ndarray:
        """Joint accelerations for controls ``ctrl`` in joint order, (nq,)."""
        return np.asarray(self.qdd_fn(q, qd, ctrl)).ravel()

    def to_mujoco_ctrl(self, ctrl) -> np.ndarray:
        """Controls in joint order -> MuJoCo's ``data.ctrl`` (actuator order), (nq,)."""
        out = np.empty(self.nq)
        out[self.actuator_ids] = np.asarray(ctrl, dtype=float)
        return out


def derive_twin(model, site: str = "ee_site", *, source: str = "robot.mjcf") -> MjcfTwin:
    """The CasADi twin of a compiled `mujoco.MjModel`'s arm.

    Args:
        model: A model whose arm is a tree of hinge/slide joints, each driven by one <motor>.
        site: The tool site whose position `MjcfTwin.fk` gives.
        source: What to call the model in error messages (e.g. its file name).

    Raises:
        ConfigError: One line naming the element that is out of scope (a free or ball joint,
            a tendon, an equality, a non-<motor> actuator, a joint without exactly one actuator,
            a missing site, an unnamed collision capsule, ...).
    """
    return MjcfTwin(_read_tree(model, site, source))
