"""Eq. (11)'s stage with its exact gradient and Hessian in q by the kinematic chain's structure,
for the condensed SQP (`mjnmpc.control.backends.condensed_build`), where the model has a chain
(`mjnmpc.model.base.Chain`: the paper arm's and every MJCF twin's).

`eq11_stage` depends on the joint positions q through the tool site and the capsules' end points
(and the soft joint limits, which are separable in q). With p(q) those points and g = dl/dp the
cost's gradient at them, its Hessian is

    d2l/dq2 = sum over the scalar pieces r of J_r' (d2l/dr2) J_r  +  sum_k g_k . d2p_k/dq2,

the first term in the pieces' own (small) spaces, the second the chain's second derivatives.
For a hinge i that is an ancestor of (or is) joint j, and a point p carried by j's subtree,
d2p/dq_i dq_j = z_i x dp/dq_j, with dp/dq_j = z_j x (p - o_j) (hinge) or z_j (slide), and 0 if i
is a slide or the joints are on different branches. Summed over the points,

    sum_k g_k . d2p_k/dq_i dq_j = z_i . M_j,   M_j = sum_(k in subtree j) (dp_k/dq_j) x g_k,

and with F_j = sum g_k and T_j = sum p_k g_k' accumulated once from the leaves,
M_j = T_j z_j - o_j (z_j . F_j) - z_j (tr T_j - o_j . F_j) for a hinge, z_j x F_j for a slide:
a few hundred flops for every joint pair together.

The pieces (Eq. 11 in `mjnmpc.control.problem`: `tracking_term`, `obstacle_term`, `soft_min`):

* the tracking term of e = tool - ref, whose 3x3 Hessian CasADi forms;
* each capsule-sphere distance d = |c - x| - r_c - r_s, x = a + t (b - a) the axis' nearest point
  (`segment_projection`): with n = (c - x)/|c - x| and J_x the Jacobian of the material point at
  x, dd/dq = -n' J_x and, by the envelope theorem on the minimum over t, its first-order Hessian
  (J_x' J_x - (n' J_x)' (n' J_x)) / |c - x| less, where 0 < t < 1, v v' |c - x| / |b - a|^2 with
  v = (b - a)' J_x / |c - x| - n' d(b - a)/dq; its second-order part is the chain's term above
  with g = -n at x;
* D_o = soft_min(d) with weights w (`soft_min_weights`) and Hessian k (w w' - diag w), so the
  obstacle term O(D_o) has (O'' + k O') gs gs' - k O' sum w_i grad d_i grad d_i'
  + O' sum w_i d2 d_i, gs = sum w_i grad d_i.

The same values as CasADi's Hessian of `eq11_stage` to rounding (``tests/test_chain_stage.py``
holds them within 1e-11 of the largest entry on trees with hinges, slides, branches and
world-fixed capsules; measured at worst 1.1e-13 on robosuite's Panda), in fewer instructions:
robosuite's Panda (7 joints, 11 capsules, one obstacle) 22 717 -> 6 632 instructions, the
UR5 of ROS's description (6 joints, 7 capsules) 11 016 -> 3 409, the paper's arm with two
obstacles 3 946 -> 1 727 (eight slots: 14 314 -> 5 555).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import casadi as ca

from mjnmpc.control.config import NmpcConfig
from mjnmpc.control.problem import (
    Expr,
    cost_pairs,
    eq11_cost,
    limit_stage,
    obstacle_term,
    pair_distances,
    tracking_term,
)
from mjnmpc.model.base import Chain
from mjnmpc.model.distance import segment_projection, soft_min, soft_min_weights

__all__ = ["chain_stage", "has_chain"]


def has_chain(model: Any) -> bool:
    """True if ``model`` exposes its kinematic structure (``chain(q)``, `MjcfTwin.chain`)."""
    return callable(getattr(model, "chain", None))


class _Tree:
    """The chain's ancestry and its point Jacobians (world frame, SX)."""

    def __init__(self, chain: Any, nq: int) -> None:
        if any(p >= j for j, p in enumerate(chain.parent)):  # second_order sums leaves first
            raise ValueError(f"chain.parent {chain.parent}: every DOF's parent must come first")
        self.c, self.nq = chain, nq
        self.ancestors: list[list[int]] = []
        for j in range(nq):
            up, k = [], j
            while k >= 0:
                up.append(k)
                k = chain.parent[k]
            self.ancestors.append(up[::-1])

    def of(self, node: int) -> list[int]:
        return self.ancestors[node] if node >= 0 else []

    def point_jacobian(self, x: Expr, node: int) -> Expr:
        """d x / dq (3 x nq) of the point ``x`` fixed to DOF ``node``."""
        c, jac = self.c, ca.SX(3, self.nq)
        for j in self.of(node):
            hinge = c.kinds[j] == "hinge"
            jac[:, j] = ca.cross(c.axes[j], x - c.origins[j]) if hinge else c.axes[j]
        return jac

    def vector_jacobian(self, v: Expr, node: int) -> Expr:
        """d v / dq (3 x nq) of the free vector ``v`` fixed to DOF ``node`` (slides leave it)."""
        c, jac = self.c, ca.SX(3, self.nq)
        for j in self.of(node):
            if c.kinds[j] == "hinge":
                jac[:, j] = ca.cross(c.axes[j], v)
        return jac

    def second_order(self, loads: list[tuple[int, Expr, Expr]]) -> Expr:
        """sum_k g_k . d2 p_k / dq2 (nq x nq) for the loads (DOF, point p_k, gradient g_k)."""
        c, nq = self.c, self.nq
        F: list[Any] = [None] * nq
        T: list[Any] = [None] * nq
        for node, p, g in loads:
            if node < 0:
                continue
            F[node] = g if F[node] is None else F[node] + g
            T[node] = p @ g.T if T[node] is None else T[node] + p @ g.T
        for j in reversed(range(nq)):  # parents come first (DOF order): leaves to base
            pj = c.parent[j]
            if pj >= 0 and F[j] is not None:
                F[pj] = F[j] if F[pj] is None else F[pj] + F[j]
                T[pj] = T[j] if T[pj] is None else T[pj] + T[j]
        out = ca.SX(nq, nq)
        for j in range(nq):
            if F[j] is None:
                continue
            z, o = c.axes[j], c.origins[j]
            if c.kinds[j] == "hinge":
                m = T[j] @ z - o * ca.dot(z, F[j]) - z * (ca.trace(T[j]) - ca.dot(o, F[j]))
            else:
                m = ca.cross(z, F[j])
            for i in self.of(j):
                if c.kinds[i] == "hinge":
                    out[i, j] = out[j, i] = ca.dot(c.axes[i], m)
        return out


def chain_stage(
    model: Any,
    cfg: NmpcConfig,
    q: Expr,
    ref: Expr,
    centres: Sequence[Expr],
    radii: Sequence[Expr],
    wq: Expr,
    wr: Expr,
    in_cost: int | None = None,
    with_jacobian: bool = False,
) -> tuple[Expr, Expr, Expr, list[Expr], Expr | None]:
    """`eq11_stage` at SX ``q`` (same arguments) with its gradient and Hessian in q by the
    chain's structure (module docstring): ``(cost, grad, hess, distances, jacobian)``, the
    distances' Jacobian (n_pairs x nq) with ``with_jacobian`` (rows of the slots after
    ``in_cost`` zero, as `CondensedBuild` has them), else None. ``model`` has ``chain``
    (`has_chain`)."""
    nq = int(q.numel())
    chain = model.chain(q)
    if not isinstance(chain, Chain):  # has_chain only saw a method of that name
        raise TypeError(
            f"{type(model).__name__}.chain(q) gave {type(chain).__name__}: "
            "expected mjnmpc.model.base.Chain"
        )
    tree = _Tree(chain, nq)
    site_node, tool = chain.site
    ds, pieces = _distances(tree, model, centres, radii)
    cost = eq11_cost(model, cfg, q, tool - ref, ds, wq, wr, in_cost)
    ge, he = _term_derivatives(tracking_term, cfg, tool - ref, wq)  # in the tool's error
    jt = tree.point_jacobian(tool, site_node)
    grad = jt.T @ ge
    hess = jt.T @ he @ jt
    loads: list[tuple[int, Expr, Expr]] = [(site_node, tool, ge)]
    n_in = cost_pairs(model, len(ds), in_cost)
    if ds:  # the obstacle term's, through D_o (eq11_cost's soft minimum)
        d_o = soft_min(ds[:n_in], cfg.Do_sharpness)
        g_obs, h_obs = _obstacle(cfg, d_o, wr, ds[:n_in], pieces[:n_in], loads)
        grad, hess = grad + g_obs, hess + h_obs
    hess = hess + tree.second_order(loads)
    limits = limit_stage(model, cfg, q)
    if limits is not None:  # separable in q: CasADi's own (a diagonal)
        hl, gl = ca.hessian(limits, q)
        grad, hess = grad + gl, hess + hl
    jac = None
    if with_jacobian:
        rows = [gd.T for gd, *_ in pieces[:n_in]] + [ca.SX(1, nq)] * (len(ds) - n_in)
        jac = ca.vertcat(*rows) if rows else ca.SX(0, nq)
    # one triangle: the upper one's arithmetic is left out of the generated code; cse merges
    # the soft minimum the cost (eq11_cost) and its derivatives each build
    outs = [cost, grad, ca.tril2symm(ca.tril(hess)), ca.vertcat(*ds) if ds else ca.SX(0, 1)]
    cost, grad, hess, dv, *rest = ca.cse(outs + ([jac] if jac is not None else []))
    return cost, grad, hess, [dv[i] for i in range(len(ds))], rest[0] if rest else None


def _term_derivatives(term: Any, cfg: NmpcConfig, at: Expr, weight: Expr) -> tuple[Expr, Expr]:
    """The gradient and Hessian of Eq. (11)'s ``term(cfg, x, weight)`` in x at ``at`` (CasADi's,
    in x's own small space: 3 for the tracking term, 1 for the obstacle term)."""
    x, w = ca.SX.sym("x", at.numel()), ca.SX.sym("w")
    hess, grad = ca.hessian(term(cfg, x, w), x)
    g, h = ca.Function("term", [x, w], [grad, hess])(at, weight)
    return g, h


def _distances(
    tree: _Tree, model: Any, centres: Sequence[Expr], radii: Sequence[Expr]
) -> tuple[list[Expr], list[tuple]]:
    """The pair distances as `eq11_stage` lists them (`pair_distances`), with
    `capsule_sphere_distance`'s arithmetic, and per distance (grad d (nq x 1), its first-order
    Hessian, the capsule's DOF, the nearest point x, the unit normal n)."""
    pieces = []

    def distance(capsule: tuple[int, Expr, Expr], rc: float, c: Expr, r: Expr) -> Expr:
        node, a, b = capsule
        s, _, x = segment_projection(c, a, b)
        rv = c - x
        dist = ca.norm_2(rv)
        n = rv / dist
        jx = tree.point_jacobian(x, node)
        nj = n.T @ jx
        ab = b - a
        v = (ab.T @ jx) / dist - n.T @ tree.vector_jacobian(ab, node)
        inner = ca.logic_and(s > 0, s < 1)  # the envelope's term where t is not clamped
        # (not a product with the indicator: a zero-length axis has s = 0/0, t = 0, and its
        # clamped Hessian must not become 0 * inf)
        envelope = ca.if_else(inner, (v.T @ v) * (dist / ca.dot(ab, ab)), 0)
        h1 = (jx.T @ jx - nj.T @ nj) / dist - envelope
        pieces.append((-nj.T, h1, node, x, n))
        return dist - rc - r

    return pair_distances(model, tree.c.capsules, centres, radii, distance), pieces


def _obstacle(
    cfg: NmpcConfig,
    d_o: Expr,
    wr: Expr,
    ds: list[Expr],
    pieces: list[tuple],
    loads: list[tuple[int, Expr, Expr]],
) -> tuple[Expr, Expr]:
    """The obstacle term's gradient and first-order Hessian in q through D_o = soft_min(ds);
    appends its loads (the gradient at each nearest point) for the chain's second order."""
    nq = pieces[0][0].numel()
    ks = cfg.Do_sharpness
    g_o, h_o = _term_derivatives(obstacle_term, cfg, d_o, wr)
    w = soft_min_weights(ds, ks)
    gs: Expr = ca.SX.zeros(nq, 1)
    spread: Expr = ca.SX.zeros(nq, nq)  # sum w_i grad d_i grad d_i'
    curv: Expr = ca.SX.zeros(nq, nq)  # sum w_i d2 d_i (first order)
    for i, (gd, h1, node, x, n) in enumerate(pieces):
        gs = gs + w[i] * gd
        spread = spread + w[i] * (gd @ gd.T)
        curv = curv + w[i] * h1
        loads.append((node, x, -(g_o * w[i]) * n))
    hess = (h_o + ks * g_o) * (gs @ gs.T) - (ks * g_o) * spread + g_o * curv
    return g_o * gs, hess
