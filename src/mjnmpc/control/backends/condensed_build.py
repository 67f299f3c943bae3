"""The condensed SQP's functions (`CondensedBuild`), built once per problem shape as CasADi
functions: the symbolic half of `mjnmpc.control.backends.condensed` (its module docstring says
why they are built this way).

* ``nmpc_eval`` (u, p) -> the cost f of Eq. (11), its gradient, the l1 violation of the
  constraints (Eq. 14, the optional clearance), their transposed Jacobian, the QP's bounds on the
  step (Eq. 13 shifted) and the Hessian outputs: for up to ``SMALL`` decision variables the
  condensed exact Hessian with its Newton step (`newton_step`), beyond that the sensitivities
  S_q,j and the stage Hessians d2 l_j / dq_j2, projected and condensed by the caller;
* ``nmpc_fg`` (u, p) -> f and the violation, the line search's cheap function;
* ``nmpc_traj`` (u, p) -> the predicted states, the minimum clearance per step and f.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import casadi as ca
import numpy as np

from mjnmpc.control.backends.chain_stage import chain_stage, has_chain
from mjnmpc.control.backends.lanes import lane_step_source
from mjnmpc.control.problem import (
    Expr,
    Horizon,
    NmpcNlp,
    cost_pairs,
    eq11_stage,
    split_parameters,
)
from mjnmpc.control.slots import stage_variants
from mjnmpc.model.predictors import Predictors

__all__ = ["CondensedBuild", "newton_step", "rk4_by_ode", "SMALL", "EXPANDED_STEP_LIMIT"]

# Up to this many decision variables the step's sensitivities are propagated as directions
# (``fwd``) and the exact Hessian is condensed in the generated C (n x n output, with its LDL
# Newton step); beyond it the step's Jacobians are formed (``ab``) and the stage Hessians are
# output for a per-stage projection. The paper's Nc = 1 (4 variables) is far below it, so its
# generated code is that of before.
SMALL = 12
# Above this many instructions the step's forward sensitivities are built from a called ODE
# derivative instead of one expansion (`CondensedBuild.rk4_fwd_called`). The paper's arm
# (8 697 with its L'DL solve, 10 951 before) stays expanded.
EXPANDED_STEP_LIMIT = 30_000

StageCall = Callable[..., Any]  # (j, q[, stage function]) -> the stage's outputs at step j


def rk4_by_ode(model: Any) -> bool:
    """True if the model's ``rk4`` step is `Predictors`' RK4 of its ``ode_fn`` (neither
    ``step_fn`` nor ``rk4_step_expr`` overridden): what `CondensedBuild.rk4_fwd_called` and
    `CondensedBuild.rk4_ab_chained` rebuild from the ODE. Not so for `LoopModel`, whose ``rk4``
    step is its loop's exact discrete law (its ``ode_fn`` the continuous loop)."""
    cls = type(model)
    return (
        hasattr(model, "ode_fn")
        and getattr(cls, "step_fn", None) is Predictors.step_fn
        and getattr(cls, "rk4_step_expr", None) is Predictors.rk4_step_expr
    )


def newton_step(n: int, m: int) -> ca.Function:
    """(H, grad, lo, hi, J^T) -> (d, min pivot, predicted decrease, bound excess) for the QP
    min g'd + d'Hd/2 s.t. lo <= [d; J d] <= hi.

    d = -H^-1 g by an LDL^T factorisation without pivoting; ``min pivot`` = min_k D_k / max_k
    |H_kk| is > 0 iff H is positive definite (the first non-positive pivot makes the minimum
    non-positive, or NaN). If H is positive definite and d satisfies every bound (excess 0),
    d *is* the QP's solution and no QP solver is needed.
    """
    h = ca.SX.sym("H", n, n)
    gr = ca.SX.sym("g", n)
    lo = ca.SX.sym("lo", n + m)
    hi = ca.SX.sym("hi", n + m)
    jt = ca.SX.sym("JT", n, m)
    L: list[list[Expr]] = [[ca.SX(0)] * n for _ in range(n)]
    D: list[Expr] = []
    for j in range(n):
        dj = h[j, j] - sum((L[j][k] ** 2 * D[k] for k in range(j)), ca.SX(0))
        D.append(dj)
        for i in range(j + 1, n):
            L[i][j] = (h[i, j] - sum((L[i][k] * L[j][k] * D[k] for k in range(j)), ca.SX(0))) / dj
    y: list[Expr] = []  # L y = -g
    for i in range(n):
        y.append(-gr[i] - sum((L[i][k] * y[k] for k in range(i)), ca.SX(0)))
    z = [yi / di for yi, di in zip(y, D)]  # D z = y
    ds: list[Expr] = [ca.SX(0)] * n  # L^T d = z
    for i in reversed(range(n)):
        ds[i] = z[i] - sum((L[k][i] * ds[k] for k in range(i + 1, n)), ca.SX(0))
    d = ca.vertcat(*ds)
    # |H_kk|: a Hessian with a negative diagonal must not pass as negative / negative > 0
    pivot = ca.mmin(ca.vertcat(*D)) / ca.fmax(ca.mmax(ca.fabs(ca.diag(h))), 1e-300)
    predicted = -(ca.dot(gr, d) + 0.5 * ca.dot(d, h @ d))
    zall = ca.vertcat(d, jt.T @ d) if m else d
    excess = ca.mmax(ca.vertcat(ca.fmax(zall - hi, 0), ca.fmax(lo - zall, 0)))
    return ca.Function("newton_step", [h, gr, lo, hi, jt], [d, pivot, predicted, excess])


class CondensedBuild:
    """The functions of the condensed NLP of one `NmpcNlp` (see the module docstring).

    Args:
        nlp: The problem: model, settings, obstacle slots, bounds (baked into the functions:
            the violation measure and the QP's shifted bounds are computed there) and the
            parameter layout (`NmpcNlp.sizes`).

    Attributes:
        stage_variants: The occupied-slot counts the stage is built for
            (`mjnmpc.control.slots.stage_variants` for more than one slot), chosen at run time
            by `occupied`.
    """

    # the stage's Hessian by the kinematic chain's structure (`chain_stage`) where the model
    # has one (`has_chain`: the paper arm and every MJCF twin); False: CasADi's Hessian of
    # eq11_stage, the same to rounding (`chain_stage`: within 1.1e-13 of its largest entry)
    chain_hessian = True

    def __init__(self, nlp: NmpcNlp) -> None:
        self.nlp = nlp
        self.model = nlp.model
        self.config = nlp.config
        self.n_obs = nlp.n_obstacles
        self.nq, self.nx, self.n = nlp.nq, nlp.nx, nlp.n
        self.with_clearance = nlp.with_clearance
        self.small = self.n <= SMALL
        self.speed_hessian = bool(nlp.config.speed_weight)
        # (exact for Do_sharpness >= MIN_SHARPNESS, which NmpcConfig enforces)
        n_obs = self.n_obs
        self.stage_variants = stage_variants(n_obs) if n_obs > 1 else (n_obs,)
        self._step_b: ca.Function | None = None  # the first step, without A_0 (``ab``)
        # the generated step with sensitivities that runs in vector lanes when compiled (the
        # expanded ``fwd`` step; set by step_functions)
        self.lane_steps: list[ca.Function] = []

    # -- one period of the predictor -----------------------------------------------------------
    def step_functions(self) -> tuple[str, ca.Function]:
        """The step with its sensitivities: ``("fwd", (x, v, Sx, Su) -> (x+, S+))`` for up to
        ``SMALL`` decision variables, else ``("ab", (x, v) -> (x+, A, B))``."""
        cfg, model = self.config, self.model
        x = ca.SX.sym("x", self.nx)
        v = ca.SX.sym("v", self.nq)
        xn = model.step_fn(cfg.predictor, cfg.period, cfg.substeps)(x, v)
        nd = self.n
        if nd <= SMALL:  # propagate the nd sensitivity directions through the step
            sx = ca.SX.sym("Sx", self.nx, nd)
            su = ca.SX.sym("Su", self.nq, nd)
            sn = ca.jtimes(xn, ca.vertcat(x, v), ca.vertcat(sx, su))
            fwd = ca.Function("nmpc_step_fwd", [x, v, sx, su], [xn, sn])
            if (
                cfg.predictor == "rk4"
                and fwd.n_instructions() > EXPANDED_STEP_LIMIT
                and rk4_by_ode(model)
            ):
                fwd = self.rk4_fwd_called(model)
            else:
                self.lane_steps = [fwd]
            return "fwd", fwd
        # the first step's A_0 multiplies S_0 = 0 (x0 is a parameter): nmpc_step_b leaves it out
        step_b = ca.Function("nmpc_step_b", [x, v], [xn, ca.jacobian(xn, v)])
        step_ab = ca.Function("nmpc_step_ab", [x, v], [xn, ca.jacobian(xn, x), ca.jacobian(xn, v)])
        if cfg.predictor == "rk4" and rk4_by_ode(model):
            # the chain rule through RK4's stages on the ODE's Jacobian, where it is shorter
            chained = self.rk4_ab_chained(model)
            if chained[1].n_instructions() < step_ab.n_instructions():
                step_b, step_ab = chained
        self._step_b = step_b
        return "ab", step_ab

    def rk4_ab_chained(self, model: Any) -> tuple[ca.Function, ca.Function]:
        """``nmpc_step_b`` and ``nmpc_step_ab`` of the RK4 step by the chain rule through its
        stages: with J(z) = d ode / d(x, v) formed once per stage, dk_i/d(x, v) = J(z_i)
        [dz_i/d(x, v); I_v] and dz_i = dx + c_i dk_(i-1): the exact Jacobians of the same step
        (the derivative of the expanded step, to rounding), from 4 Jacobians of the ODE instead
        of forward mode through the whole step in nx + nq directions -- the paper's arm's step
        8 333 instructions instead of 18 282 (1.8 instead of 2.8 us compiled, -O3 -march=native).
        Chosen by `step_functions` where it has fewer instructions (not for a 7-joint arm, whose
        ODE Jacobian is 10x the ODE)."""
        cfg, nx, nq = self.config, self.nx, self.nq
        x, v = ca.SX.sym("x", nx), ca.SX.sym("v", nq)
        xdot = model.ode_fn(x, v)
        jac = ca.Function("ode_jac", [x, v], [xdot, ca.jacobian(xdot, ca.vertcat(x, v))])
        h = cfg.period / cfg.substeps
        out = []
        for with_x in (False, True):
            eye = ca.DM.eye(nx + nq)
            cols = slice(0, nx + nq) if with_x else slice(nx, nx + nq)
            dv = eye[nx:, cols]  # d v / d(columns)
            xk: Expr = x
            dk: Expr = eye[:nx, cols]  # d x / d(columns), then SX
            for _ in range(cfg.substeps):
                k1, j1 = jac(xk, v)
                d1 = j1 @ ca.vertcat(dk, dv)
                k2, j2 = jac(xk + h / 2 * k1, v)
                d2 = j2 @ ca.vertcat(dk + h / 2 * d1, dv)
                k3, j3 = jac(xk + h / 2 * k2, v)
                d3 = j3 @ ca.vertcat(dk + h / 2 * d2, dv)
                k4, j4 = jac(xk + h * k3, v)
                d4 = j4 @ ca.vertcat(dk + h * d3, dv)
                xk = xk + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
                dk = dk + h / 6 * (d1 + 2 * d2 + 2 * d3 + d4)
            if with_x:
                out.append(ca.Function("nmpc_step_ab", [x, v], [xk, dk[:, :nx], dk[:, nx:]]))
            else:
                out.append(ca.Function("nmpc_step_b", [x, v], [xk, dk]))
        return out[0], out[1]

    def lane_sources(self) -> dict[str, str]:
        """C sources of the steps of `lane_steps` in vector lanes (`lanes.lane_step_source`),
        for `condensed_codegen.compile_library` to call where GCC compiles for AVX2; a step
        the rewrite does not apply to keeps its scalar code. Call after `functions`."""
        cfg = self.config
        step = self.model.step_fn(cfg.predictor, cfg.period, cfg.substeps)
        out = {}
        for fn in self.lane_steps:
            code = lane_step_source(step, fn)
            if code is not None:
                out[fn.name()] = code
        return out

    def rk4_fwd_called(self, model: Any) -> ca.Function:
        """The step with its forward sensitivities for large models: RK4 applied to the ODE and
        its variational equation, with the ODE's directional derivatives one called function
        (``nmpc_ode_fwd``) instead of an expansion of all four stages. The same arithmetic as
        the derivative of the expanded RK4 step (up to rounding), in a quarter of the code: a
        7-joint arm's expanded step is 102k instructions, 3 MB of C that gcc -O3 takes a minute
        over; called, the whole solver is a third of that (see EXPANDED_STEP_LIMIT).

        ``model`` has ``ode_fn`` (x, v) -> xdot, as every model that predicts by RK4 does
        (`mjnmpc.model.predictors`; not part of the `RobotModel` protocol)."""
        cfg, nx, nq, nd = self.config, self.nx, self.nq, self.n
        x, v = ca.SX.sym("x", nx), ca.SX.sym("v", nq)
        dx, dv = ca.SX.sym("dx", nx, nd), ca.SX.sym("dv", nq, nd)
        xdot = model.ode_fn(x, v)
        ode_fwd = ca.Function(
            "nmpc_ode_fwd",
            [x, v, dx, dv],
            [xdot, ca.jtimes(xdot, ca.vertcat(x, v), ca.vertcat(dx, dv))],
        )
        X, V = ca.MX.sym("x", nx), ca.MX.sym("v", nq)
        S, SU = ca.MX.sym("Sx", nx, nd), ca.MX.sym("Su", nq, nd)
        h = cfg.period / cfg.substeps
        xk, sk = X, S
        for _ in range(cfg.substeps):
            k1, d1 = ode_fwd(xk, V, sk, SU)
            k2, d2 = ode_fwd(xk + h / 2 * k1, V, sk + h / 2 * d1, SU)
            k3, d3 = ode_fwd(xk + h / 2 * k2, V, sk + h / 2 * d2, SU)
            k4, d4 = ode_fwd(xk + h * k3, V, sk + h * d3, SU)
            xk = xk + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
            sk = sk + h / 6 * (d1 + 2 * d2 + 2 * d3 + d4)
        return ca.Function("nmpc_step_fwd", [X, V, S, SU], [xk, sk])

    # -- one stage of Eq. (11) -----------------------------------------------------------------
    def stage_function(self) -> tuple[ca.Function, ca.Function]:
        """l_j(q), its gradient and exact Hessian in q, the pair distances and their Jacobian
        (structurally zero without ``min_clearance``: nothing reads it), and the cheap stage
        (cost, distances, their minimum).

        The full stage is built for each occupied-slot count of `stage_variants` and chosen
        at run time (`occupied`): the empty slots after the last occupied one give their
        distances only, and their terms of D_o and its derivatives, exactly zero, are not
        computed -- the same outputs, bit for bit in CasADi's VM (`tests/test_slots.py`), but for
        the empty slots' rows of the distance Jacobian with ``min_clearance``: zero instead of
        the gradient of a sphere 1 km away, rows whose bound is never active."""
        n_obs = self.n_obs
        q = ca.SX.sym("q", self.nq)
        ref = ca.SX.sym("ref", 3)
        oc = ca.SX.sym("oc", 3, max(n_obs, 1))
        orad = ca.SX.sym("orad", max(n_obs, 1))
        ins = [q, ref, oc, orad, ca.SX.sym("wq"), ca.SX.sym("wr")]
        full, cheap = self._stage(ins, None, "nmpc_stage")
        if len(self.stage_variants) > 1:
            sp = full.sparsity_out(4)
            fewer = [self._stage(ins, v, f"nmpc_stage_{v}", sp) for v in self.stage_variants[:-1]]
            full = ca.Function.conditional("nmpc_stage_occupied", [f for f, _ in fewer], full)
            cheap = ca.Function.conditional(
                "nmpc_stage_cost_occupied", [c for _, c in fewer], cheap
            )
        return full, cheap

    def _stage(
        self,
        ins: list[Expr],
        in_cost: int | None,
        name: str,
        jac_sparsity: ca.Sparsity | None = None,
    ) -> tuple[ca.Function, ca.Function]:
        """The full and the cheap stage of ``ins`` = (q, ref, obstacle centres, radii, wq, wr)
        with the first ``in_cost`` slots in D_o (None: all)."""
        model, cfg, n_obs, nq = self.model, self.config, self.n_obs, self.nq
        q, ref, oc, orad, wq, wr = ins
        centres, radii = [oc[:, i] for i in range(n_obs)], [orad[i] for i in range(n_obs)]
        chained = self.chain_hessian and has_chain(model)
        if chained:  # the Hessian by the chain's structure
            cost, grad, hess, ds, jac_c = chain_stage(
                model, cfg, q, ref, centres, radii, wq, wr, in_cost, self.with_clearance
            )
        else:
            cost, ds = eq11_stage(model, cfg, q, ref, centres, radii, wq, wr, in_cost)
            hess, grad = ca.hessian(cost, q)
        outs_d: list[Expr] = [ca.SX.zeros(0, 1), ca.SX.zeros(0, nq), ca.SX(ca.inf)]
        if n_obs:
            dsv: Expr = ca.vertcat(*ds)
            jac: Expr
            if not self.with_clearance:
                jac = ca.SX(dsv.numel(), nq)
            elif chained:
                jac = jac_c
            elif in_cost is None or in_cost == n_obs:
                jac = ca.jacobian(dsv, q)
            else:  # the empty slots' rows are zero: no row of the QP they bound is active
                n_in = cost_pairs(model, dsv.numel(), in_cost)
                jac = ca.vertcat(ca.jacobian(dsv[:n_in], q), ca.SX(dsv.numel() - n_in, nq))
            if jac_sparsity is not None:
                jac = ca.project(jac, jac_sparsity)
            outs_d = [dsv, jac, ca.mmin(dsv)]
        return (
            ca.Function(name, ins, [cost, grad, hess, *outs_d]),
            ca.Function(name + "_cost", ins, [cost, outs_d[0], outs_d[2]]),
        )

    def occupied(self, radii: ca.MX) -> Expr:
        """The index into `stage_variants` for the slots' radii (k, MX): the first variant with
        at least as many slots as the last occupied one's number (empty slots have radius
        `EMPTY_RADIUS` < 0, every obstacle > 0)."""
        k = radii.numel()
        occupied = radii > 0  # (k,): 1 if occupied
        last = ca.mmax(occupied * ca.DM(np.arange(1, k + 1)))
        return sum(last > v for v in self.stage_variants[:-1])

    # -- the condensed NLP ---------------------------------------------------------------------
    def functions(self) -> tuple[ca.Function, ca.Function, ca.Function]:
        """``(nmpc_eval, nmpc_fg, nmpc_traj)`` (see the module docstring)."""
        kind, step = self.step_functions()
        stage, stage_cost = self.stage_function()
        cfg = self.config
        step_plain = self.model.step_fn(cfg.predictor, cfg.period, cfg.substeps)
        U = ca.MX.sym("u", self.n)
        P = ca.MX.sym("p", self.nlp.n_p)  # the layout of NmpcNlp.parameters
        hz = Horizon(self.nlp, split_parameters(P, self.nlp.sizes))
        stage_at = self._stage_caller(hz, stage)
        ev = self._eval_function(U, P, hz, kind, step, stage_at)
        fg, traj = self._plain_functions(U, P, hz, step_plain, stage_at, stage_cost)
        return ev, fg, traj

    def _stage_caller(self, hz: Horizon, stage: ca.Function) -> StageCall:
        """``stage_at(j, q, fn=stage)``: a stage function at prediction step j, with step j's
        reference, obstacles and weights from the parameters (and the occupied-slot switch)."""
        variant = self.occupied(hz.obs_r) if len(self.stage_variants) > 1 else None

        def stage_at(j: int, q: Expr, fn: ca.Function = stage) -> Any:
            args = (q, *hz.stage_parameters(j))
            return fn(*args) if variant is None else fn(variant, *args)

        return stage_at

    def _violation(self, gg: Expr) -> Expr:
        """The l1 constraint violation of ``gg`` (the merit function's)."""
        lbg, ubg = (ca.DM(b) for b in (self.nlp.lbg, self.nlp.ubg))
        return ca.sum1(ca.fmax(gg - ubg, 0) + ca.fmax(lbg - gg, 0)) if gg.numel() else ca.MX(0)

    def _condense(
        self, U: Expr, hz: Horizon, kind: str, step: ca.Function, stage_at: StageCall
    ) -> tuple[Expr, Expr, Expr, Expr, list[Expr], list[Expr], Expr, Expr]:
        """One pass over the horizon with sensitivities: f, grad, g, dg/du, and per stage
        S_q,j = dq_j/du and d2 l_j/dq2 (large n), or their condensed sum (small n), and the
        speed penalty's exact condensed Hessian."""
        cfg, nq, nx, nd = self.config, self.nq, self.nx, self.n
        f, grad, g, jg, sqs, hqs = 0, ca.MX.zeros(nd, 1), [], [], [], []
        hess = ca.MX.zeros(nd, nd)
        hspeed = ca.MX.zeros(nd, nd)
        # carried: (x_j, S_j = dx_j/du), S_0 structurally zero (x_0 is a parameter); causality
        # keeps S_j's later columns empty
        for j, (x, S) in hz.rollout((hz.x0, ca.MX(nx, nd)), U, self._sensitivity_step(kind, step)):
            lj, gq, hq, dj, jdj, _ = stage_at(j, x[:nq])
            sq = S[:nq, :]
            f = hz.add_cost(f, lj, x)
            grad = grad + sq.T @ gq
            if self.small:
                hess = hess + sq.T @ hq @ sq
            else:
                sqs.append(ca.densify(sq))
                hqs.append(hq)
            if cfg.speed_weight:  # quadratic in theta_dot: its condensed Hessian is exact
                sqd = S[nq:, :]
                w = 2 * cfg.speed_weight / cfg.Np
                grad = grad + w * (sqd.T @ x[nq:])
                hspeed = hspeed + w * (sqd.T @ sqd)
            g += hz.rows(j, x[nq:], dj)
            jg += hz.rows(j, S[nq:, :], jdj @ sq, shift=False)
        return f, grad, ca.vertcat(*g), ca.vertcat(*jg), sqs, hqs, hess, hspeed

    def _sensitivity_step(self, kind: str, step: ca.Function) -> Any:
        """The rollout's step with sensitivities, (x, S), u_j, j, c -> (x+, S+): the ``fwd``
        step propagates S's directions, the ``ab`` step multiplies by its Jacobians (the first
        without A_0, which multiplies S_0 = 0); E_c selects the move c's columns."""
        nq, nd = self.nq, self.n

        def advance(xs: tuple[Expr, Expr], uj: Expr, j: int, c: int) -> tuple[Expr, Expr]:
            x, S = xs
            cols = list(range(nq * c, nq * c + nq))
            E = ca.DM(ca.Sparsity.triplet(nq, nd, list(range(nq)), cols), 1.0)
            if kind == "fwd":
                xn, sn = step(x, uj, S, E)
                return xn, sn
            if j == 0:
                assert self._step_b is not None  # built with the "ab" step
                x, B = self._step_b(x, uj)
                return x, B @ E
            x, A, B = step(x, uj)
            return x, A @ S + B @ E

        return advance

    def _eval_function(
        self,
        U: Expr,
        P: Expr,
        hz: Horizon,
        kind: str,
        step: ca.Function,
        stage_at: StageCall,
    ) -> ca.Function:
        """``nmpc_eval``: the condensed pass's outputs with the QP's bounds and Hessian.

        Small problems condense the exact stage Hessians here (the numpy side projects the
        n x n sum if it is not positive definite); larger ones project each nq x nq stage
        Hessian first (batched in numpy). The transposed Jacobian's column-major buffer is
        the row-major (m, n) array DAQP takes."""
        nd = self.n
        f, grad, g, jg, sqs, hqs, hess, hspeed = self._condense(U, hz, kind, step, stage_at)
        lbg, ubg = (ca.DM(b) for b in (self.nlp.lbg, self.nlp.ubg))
        lbx, ubx = (ca.DM(b) for b in (self.nlp.lbx, self.nlp.ubx))
        qp_lo = ca.vertcat(lbx - U, lbg - g)  # the QP's bounds on the step
        qp_hi = ca.vertcat(ubx - U, ubg - g)
        if self.small and self.speed_hessian:
            hess = hess + hspeed
        if self.small:
            lev = 1e-9 * ca.fabs(ca.trace(hess)) / nd + 1e-12  # Levenberg term: R = 0 is flat
            hreg = hess + lev * ca.DM.eye(nd)
            hout = [hreg, *newton_step(nd, g.numel())(hreg, grad, qp_lo, qp_hi, jg.T)]
        else:
            # dense outputs: numpy and csqp.c read them as dense arrays (the step-Jacobian
            # recursion leaves J's later columns structurally zero for the early stages)
            hout = [ca.vertcat(*sqs), ca.densify(ca.horzcat(*hqs))]
            if self.speed_hessian:
                hout.append(ca.densify(hspeed))
        jgt = jg.T if self.small else ca.densify(jg.T)
        outs = [f, grad, self._violation(g), jgt, qp_lo, qp_hi, *hout]
        return ca.Function("nmpc_eval", [U, P], outs)

    def _plain_functions(
        self,
        U: Expr,
        P: Expr,
        hz: Horizon,
        step_plain: ca.Function,
        stage_at: StageCall,
        stage_cost: ca.Function,
    ) -> tuple[ca.Function, ca.Function]:
        """``nmpc_fg`` and ``nmpc_traj``: one pass without sensitivities, for f and g (the
        line search) and the trajectory (prediction, clearance)."""
        nq = self.nq
        f, g2, xs, clear = 0, [], [hz.x0], []
        for j, x in hz.rollout(hz.x0, U, lambda x, uj, j, c: step_plain(x, uj)):
            xs.append(x)
            lj, dj, cl = stage_at(j, x[:nq], stage_cost)
            f = hz.add_cost(f, lj, x)
            g2 += hz.rows(j, x[nq:], dj)  # the rows of nmpc_eval's g, so both measure the same
            clear.append(cl)
        fg = ca.Function("nmpc_fg", [U, P], [f, self._violation(ca.vertcat(*g2))])
        traj = ca.Function("nmpc_traj", [U, P], [ca.horzcat(*xs).T, ca.vertcat(*clear), f])
        return fg, traj
