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

The tree itself is read by `mjnmpc.robot.tree` (plain data: DOF frames placed by
Denavit-Hartenberg's rule, inertias moved into them); only the joint motions are symbolic here.

Spatial algebra is written with 3-vectors (Featherstone Ch. 2 in split form): a motion is
(angular w, linear v at the frame origin), a force is (moment n about the origin, force f), a rigid
inertia is (mass m, first moment h = m c, rotational inertia about the origin).

This module does not import MuJoCo at import time (``mjnmpc.model`` stays MuJoCo-free); it reads
the MjModel it is given and takes MuJoCo's enum values from the ``mujoco`` module already loaded.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, NamedTuple

import casadi as ca
import numpy as np

from mjnmpc.errors import ConfigError
from mjnmpc.model.base import Chain
from mjnmpc.model.dynamics import DRY_FRICTION_SMOOTHING, ltdl_solve
from mjnmpc.robot.tree import _Tree, read_tree

__all__ = ["MjcfTwin", "derive_twin"]


# ---------------------------------------------------------------------------------------------
# Spatial algebra (symbolic): motions (w, v), forces (n, f), inertias (m, h, I)
# ---------------------------------------------------------------------------------------------
# A transform is the pose (R, p) of an inner frame in an outer one; R None means identity and p
# None means zero, so constant parts cost nothing where they are trivial.


class _Inertia(NamedTuple):
    m: float  # [kg] (always a number: masses are constant)
    h: Any  # first moment m c, 3x1 [kg m]
    rot: Any  # rotational inertia about the frame origin, symmetric 3x3 [kg m^2]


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
        out: list[tuple[Any, Any]] = []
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
        frames: list[tuple[Any, Any]] = []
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

    def site_position(self, q: Any) -> ca.SX:
        """World position of the tool site [m], 3x1, for SX joint positions ``q`` [rad or m]."""
        return self.chain(q).site[1]

    def capsule_segments(self, q: Any) -> list[tuple[ca.SX, ca.SX]]:
        """World end points (a, b) of each collision capsule's axis [m], 3x1 each.

        a is MJCF ``fromto``'s `from`, b its `to`; a capsule given by pos/quat/size has a at +z.
        """
        return [(a, b) for _, a, b in self.chain(q).capsules]

    def chain(self, q: Any) -> Chain:
        """The kinematic structure at SX joint positions ``q``: per DOF its parent, kind, world
        axis and a point on it, and the tool site's and capsules' world points with the DOF
        they are fixed to (what `mjnmpc.control.backends.chain_stage` differentiates by the
        chain's structure). `site_position` and `capsule_segments` read their points from it."""
        frames = self._world_frames(q)
        node, x = self._tree.site_frame
        return Chain(
            kinds=tuple(d.kind for d in self._tree.dofs),
            parent=self._parent,
            axes=[rw[:, 2] for rw, _ in frames],  # the joint's z, unchanged by its own motion
            origins=[pw for _, pw in frames],
            site=(node, self._point(frames, node, x)),
            capsules=[
                (node, self._point(frames, node, a), self._point(frames, node, b))
                for node, a, b in self._tree.capsule_frames
            ],
        )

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
        vel: list[Any] = [None] * n
        acc: list[Any] = [None] * n
        force: list[Any] = [None] * n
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
        tau: list[Any] = [None] * n
        for i in reversed(range(n)):
            tau[i] = self._project(i, *force[i])
            lam = self._parent[i]
            if lam >= 0:
                f = _force_out(*self._trees[i], *_force_out(*motions[i], *force[i]))
                force[lam] = (force[lam][0] + f[0], force[lam][1] + f[1])
        return ca.vertcat(*[ca.SX(t) for t in tau])

    def mass_matrix(self, q: Any) -> ca.SX:
        """M(q) by CRBA [kg m^2; kg for slides], nq x nq, links only (no armature)."""
        return ca.blockcat([[ca.SX(e) for e in row] for row in self._crba(self._joint_motions(q))])

    def bias_forces(self, q: Any, qd: Any) -> ca.SX:
        """C(q, qd) qd + G(q) by RNEA [N m or N] (MuJoCo's ``qfrc_bias``)."""
        return self._rnea(self._joint_motions(q), qd)

    def gravity_forces(self, q: Any) -> ca.SX:
        """G(q) [N m or N]: RNEA at rest."""
        return self._rnea(self._joint_motions(q), ca.DM.zeros(self.nq))

    def joint_acceleration(self, q: Any, qd: Any, ctrl: Any) -> ca.SX:
        """qdd [rad/s^2 or m/s^2] for controls ``ctrl`` (joint order), as MuJoCo's forward
        dynamics without constraints:
        (M + diag(armature)) qdd = gear ctrl - damping qd - bias - frictionloss tanh(qd / eps).

        The solve is the tree-sparse L'DL of `mjnmpc.model.dynamics.ltdl_solve`. Measured on
        the 7-joint chain of tests/test_mjcf_twin.py (ode_fn after ca.cse, CasADi 3.8.2):
        ca.solve (SX: a symbolic QR) 3488 instructions and 0.79 us per evaluation compiled with
        gcc -O2; this L'DL 2858 and 0.52-0.57 us (ca.ldl + ca.ldl_solve builds the same
        operations on a chain: 2858).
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
        return ltdl_solve(h, self._parent, [tau[i] for i in range(self.nq)])

    # -- numpy conveniences ----------------------------------------------------------------------
    def fk(self, q: Any) -> np.ndarray:
        """Tool-site position [m], (3,)."""
        return np.asarray(self.fk_fn(q)).ravel()

    def jacobian(self, q: Any) -> np.ndarray:
        """d(site position)/dq, (3, nq) [m/rad or 1]."""
        return np.asarray(self.jacobian_fn(q))

    def capsule_points(self, q: Any) -> np.ndarray:
        """Capsule axis end points [m], (K, 2, 3): [k, 0] is `from`, [k, 1] is `to`."""
        return np.asarray(self.capsules_fn(q)).T.reshape(-1, 2, 3)

    def mass(self, q: Any) -> np.ndarray:
        """M(q), links only (no armature), (nq, nq)."""
        return np.asarray(self.mass_fn(q).full())

    def bias(self, q: Any, qd: Any) -> np.ndarray:
        """C + G (MuJoCo's qfrc_bias), (nq,)."""
        return np.asarray(self.bias_fn(q, qd)).ravel()

    def gravity_torques(self, q: Any) -> np.ndarray:
        """G(q), (nq,)."""
        return np.asarray(self.gravity_fn(q)).ravel()

    def qdd(self, q: Any, qd: Any, ctrl: Any) -> np.ndarray:
        """Joint accelerations for controls ``ctrl`` in joint order, (nq,)."""
        return np.asarray(self.qdd_fn(q, qd, ctrl)).ravel()

    def to_mujoco_ctrl(self, ctrl: Any) -> np.ndarray:
        """Controls in joint order -> MuJoCo's ``data.ctrl`` (actuator order), (nq,)."""
        out = np.empty(self.nq)
        out[self.actuator_ids] = np.asarray(ctrl, dtype=float)
        return out


def derive_twin(
    model: Any,
    site: str = "ee_site",
    *,
    source: str = "robot.mjcf",
    capsules: Sequence[str] | None = None,
) -> MjcfTwin:
    """The CasADi twin of a compiled `mujoco.MjModel`'s arm.

    Args:
        model: A model whose arm is a tree of hinge/slide joints, each driven by one <motor>.
        site: The tool site whose position `MjcfTwin.fk` gives.
        source: What to call the model in error messages (e.g. its file name).
        capsules: The planner's capsule geoms (default: the arm's named collision capsules).

    Raises:
        ConfigError: One line naming the element that is out of scope (a free or ball joint,
            a tendon, an equality, a non-<motor> actuator, a joint without exactly one actuator,
            a missing site, an unnamed collision capsule, ...).
    """
    return MjcfTwin(read_tree(model, site, source, capsules))
