"""The fast NMPC solver: condensed single shooting, SQP with exact stage Hessians, compiled code.

The NLP is the one of `mjnmpc.control.problem` (Eqs. 8-14) -- same cost (`eq11_stage`), same
constraints, same parameter vector -- but its derivatives are assembled from small pieces instead
of one flat expansion:

* **One period of the predictor** (RK4 of Eq. 7, or Eq. 12) with its forward sensitivities,
  a called function: for up to ``SMALL`` decision variables the directions d x_j / d u are
  propagated (``fwd``), beyond that the step's Jacobians A_j, B_j are formed and the condensed
  sensitivity S_{j+1} = A_j S_j + B_j E_j is accumulated (``ab``).
* **One stage of Eq. (11)**: cost l_j(q_j), its gradient and its exact Hessian in q_j, condensed
  to H = sum_j S_q,j^T (d2 l_j / dq_j2) S_q,j. Only the dynamics' second derivatives are left
  out. (A generalized Gauss-Newton Hessian was tried and is not enough: the smoothed |e| is
  norm-like, not least squares, and the solves stalled with R = 0.) H is used if positive
  definite, else its eigenvalues are clipped (per nq x nq stage block for large problems).
* If H is positive definite and its Newton step satisfies every bound, that step is the QP's
  solution; otherwise DAQP (dense, nq Nc variables, called directly: CasADi's ``conic`` wrapper
  costs 130 us a call here, DAQP itself 7 us) solves the QP, its active set carried to the next
  iteration (DAQP's flags: 1 active at the upper bound, 3 at the lower one). An l1-merit
  backtracking line search; after a rejected full step the next one is tested on the cheap
  cost-and-violation function first (half the full steps are rejected at Np = Nc = 5).
* **Only the occupied obstacle slots cost work.** The stage is compiled for 2 and for all k
  slots (`mjnmpc.control.slots.stage_variants`) and chosen at run time by the last occupied
  slot (empty slots have a negative radius): the empty slots' terms of D_o and its derivatives
  are exactly zero, and left out (the same outputs to the bit in CasADi's VM, but for the empty
  slots' never-active rows of the distance Jacobian: `tests/test_slots.py`). The first step's
  A_0 (it multiplies S_0 = 0) and, without ``min_clearance``, the distances' Jacobian (which
  nothing reads) are not formed. On paper-workspace's own Np = Nc = 5 instances (2 spheres in 8
  slots) these four take a solve from 0.47 to 0.33 ms, side by side in one process.

Everything but the QP and the loop is generated as C, compiled once with the system's C
compiler and cached by the hash of its source (``$MJNMPC_CACHE``, else
``$XDG_CACHE_HOME/mjnmpc``, else ``~/.cache/mjnmpc``). Without a compiler the same functions
run in CasADi's virtual machine (correct, slower) and `CondensedSqp.compiled` says so.

For up to ``C_LOOP_MAXN`` = 64 decision variables (the paper's Nc = 1 is 4, a 7-joint arm's
Nc = 5 is 35, the paper arm's Nc = 16 is 64) the loop itself runs in C too (`csqp.c`, compiled
into the same library, ``CondensedSqp.loop == "c"``): the same iteration, with a dense
Goldfarb-Idnani dual active-set QP solver and a Jacobi eigenvalue projection in place of DAQP
and numpy; beyond ``SMALL`` it also projects and condenses the stage Hessians (the Python
loop's numpy step). One foreign call per solve; measured on the paper's fuzzy instances it
halves the time per solve (0.13 against 0.24 ms), the interpreter between iterations having been
half of it; on paper-workspace's closed-loop instances at Np = Nc = 5 (20 variables) 0.58
against 1.36 ms (before the slot variants). The Python loop stays as the reference
(``c_loop=False``) and for larger problems, whose QPs profit from DAQP's warm-started active set.
"""

from __future__ import annotations

import hashlib
import math
import os
import shutil
import subprocess
import tempfile
import time
import warnings
from pathlib import Path

import casadi as ca
import numpy as np

from mjnmpc.cache import cache_dir, cpu_model
from mjnmpc.control.backends.base import SqpResult, clip_eigenvalues
from mjnmpc.control.problem import NmpcNlp, eq11_stage, speed_stage, split_parameters
from mjnmpc.control.slots import stage_variants

__all__ = ["CondensedSqp", "CFLAGS", "SMALL", "C_LOOP_MAXN"]

# -O3 -march=native against -O1, measured side by side on one closed loop's own instances
# (cold builds; the sources with the 8 obstacle slots and the stage variants, csqp.c included):
# the paper's shape (Np = 5, Nc = 1, 818 kB of C) 0.065 against 0.075 ms a solve for 8.1 against
# 5.7 s of compile; Np = Nc = 5 (1.09 MB, 1.21 MB with min_clearance) 0.33 against 0.39 ms
# for 9.4 against 6.4 s. Larger sources (more slots, the 7-joint arm: 1.8 and 2.5 MB for the
# bundled workcells) take -O1,
# whose compile time grows more slowly. The cache key includes the CPU model, so a cache is
# never shared across CPUs.
CFLAGS = ("-O3", "-march=native", "-shared", "-fPIC")
CFLAGS_LARGE = ("-O1", "-shared", "-fPIC")
LARGE_SOURCE = 1_300_000  # [bytes]
DAQP_NONCONVEX = -5  # DAQP's exit flag for a Hessian that is not positive definite
# Up to this many decision variables the step's sensitivities are propagated as directions
# (``fwd``) and the exact Hessian is condensed in the generated C (n x n output, with its LDL
# Newton step); beyond it the step's Jacobians are formed (``ab``) and the stage Hessians are
# output for a per-stage projection. The paper's Nc = 1 (4 variables) is far below it, so its
# generated code is that of before.
SMALL = 12
# Up to this many decision variables the whole SQP loop runs in C (csqp.c): Nc nq <= 64 covers
# the 7-joint arm at Nc = 5 (35) and the paper arm at Nc = Np = 16. csqp.c's work arrays are on
# the stack, sized at compile time (-DMJNMPC_MAXN, `_c_maxn`): SMALL up to SMALL variables (the
# paper's shape: the same build as before, to the bit), else the problem's own n -- at most
# 139 kB of stack at n = 64 (gcc -fstack-usage). Larger problems keep the Python loop with DAQP.
C_LOOP_MAXN = 64
# Above this many instructions the step's forward sensitivities are built from a called ODE
# derivative instead of one expansion (`_rk4_fwd_called`). The paper's arm (10 951) stays
# expanded, so its generated code and results are those of before.
EXPANDED_STEP_LIMIT = 30_000


def _newton_step(n: int, m: int) -> ca.Function:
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
    L = [[ca.SX(0)] * n for _ in range(n)]
    D = []
    for j in range(n):
        dj = h[j, j] - sum((L[j][k] ** 2 * D[k] for k in range(j)), ca.SX(0))
        D.append(dj)
        for i in range(j + 1, n):
            L[i][j] = (h[i, j] - sum((L[i][k] * L[j][k] * D[k] for k in range(j)), ca.SX(0))) / dj
    y = []  # L y = -g
    for i in range(n):
        y.append(-gr[i] - sum((L[i][k] * y[k] for k in range(i)), ca.SX(0)))
    z = [yi / di for yi, di in zip(y, D)]  # D z = y
    d = [ca.SX(0)] * n  # L^T d = z
    for i in reversed(range(n)):
        d[i] = z[i] - sum((L[k][i] * d[k] for k in range(i + 1, n)), ca.SX(0))
    d = ca.vertcat(*d)
    # |H_kk|: a Hessian with a negative diagonal must not pass as negative / negative > 0
    pivot = ca.mmin(ca.vertcat(*D)) / ca.fmax(ca.mmax(ca.fabs(ca.diag(h))), 1e-300)
    predicted = -(ca.dot(gr, d) + 0.5 * ca.dot(d, h @ d))
    zall = ca.vertcat(d, jt.T @ d) if m else d
    excess = ca.mmax(ca.vertcat(ca.fmax(zall - hi, 0), ca.fmax(lo - zall, 0)))
    return ca.Function("newton_step", [h, gr, lo, hi, jt], [d, pivot, predicted, excess])


CSQP_SOURCE = Path(__file__).with_name("csqp.c")
RTI_STATUS = "RTI_ITERATION_LIMIT"  # a feasible iterate at the limit, accepted (rti = True)
# csqp.c's return codes
C_STATUS = {
    0: "Solve_Succeeded",
    1: "Solve_Succeeded (no further decrease)",
    2: "Maximum_Iterations_Exceeded",
    3: "non-finite function value",
    4: "QP failed (dual active set)",
    5: "line search failed",
    6: "bad problem size",
    7: "out of memory",
}


def _load_c_sqp(lib: Path):
    """``mjnmpc_sqp`` of a compiled library, as a ctypes function."""
    import ctypes

    dll = ctypes.CDLL(str(lib))
    fn = dll.mjnmpc_sqp
    ptr = ctypes.c_void_p
    i = ctypes.c_int
    fn.argtypes = [i, i, i, i, i, ptr, ptr, ptr, ptr, ctypes.c_double, i, ptr]
    fn.restype = ctypes.c_int
    fn._dll = dll  # keep the library loaded
    return fn


def _c_maxn(n: int) -> int:
    """csqp.c's work-array size for n decision variables (see C_LOOP_MAXN)."""
    return SMALL if n <= SMALL else n


def _compiler() -> str | None:
    return (
        os.environ.get("CC") or shutil.which("gcc") or shutil.which("cc") or shutil.which("clang")
    )


class CondensedSqp:
    """SQP on the condensed NLP of Eqs. (8)-(14) (the ``sqp`` backend).

    Args:
        nlp: The problem (`mjnmpc.control.problem.NmpcNlp`): model, settings, obstacle slots
            and the bounds, which are baked into the generated code (the violation measure and
            the QP's shifted bounds are computed there).
        compile: Generate and compile C (cached); False runs the CasADi VM.
        rti: Real-time iteration: at the iteration limit, a feasible iterate (violation
            <= tol) counts as a success (status ``RTI_ITERATION_LIMIT``).
        c_loop: For up to ``C_LOOP_MAXN`` decision variables, run the whole SQP loop in C
            (`csqp.c`, compiled into the same library); False keeps the loop in Python (the
            reference implementation; the tests compare the two).
        max_iter, tol: Iteration limit; stop when the constraint violation is below ``tol``
            and the QP's predicted decrease is below ``tol * (1 + |f|)``.
    """

    def __init__(
        self,
        nlp: NmpcNlp,
        *,
        compile: bool = True,
        max_iter: int = 50,
        tol: float = 1e-6,
        c_loop: bool = True,
        rti: bool = False,
    ) -> None:
        self.config = nlp.config
        self._bounds_x = (nlp.lbx, nlp.ubx)
        self._bounds_g = (nlp.lbg, nlp.ubg)
        self.n_obs = nlp.n_obstacles
        self.n_p, self.with_clearance, self._sizes = nlp.n_p, nlp.with_clearance, nlp.sizes
        self.nq, self.nx = nlp.nq, nlp.nx
        self.max_iter = int(max_iter)
        self.tol = float(tol)
        self.rti = bool(rti)
        self.n = nlp.n
        self.small = self.n <= SMALL
        self._speed_hessian = bool(nlp.config.speed_weight)
        t0 = time.perf_counter()
        self._eval, self._fg, self._traj = self._build(nlp.model)
        self.compiled = False
        self.cache_hit = False
        self.library: Path | None = None
        self._c_sqp = None
        if compile:
            self._compile()
        self.loop = "c" if (self._c_sqp is not None and c_loop) else "python"
        self.build_time = time.perf_counter() - t0
        self.m = int(self._eval.size1_out(4)) - self.n
        self._eye = np.eye(self.n)
        self._bind()

    # -- symbolic pieces -----------------------------------------------------------------------
    def _step_functions(self, model):
        cfg = self.config
        x = ca.SX.sym("x", self.nx)
        v = ca.SX.sym("v", self.nq)
        xn = model.step_fn(cfg.predictor, cfg.period, cfg.substeps)(x, v)
        nd = self.n
        if nd <= SMALL:  # propagate the nd sensitivity directions through the step
            sx = ca.SX.sym("Sx", self.nx, nd)
            su = ca.SX.sym("Su", self.nq, nd)
            sn = ca.jtimes(xn, ca.vertcat(x, v), ca.vertcat(sx, su))
            fwd = ca.Function("nmpc_step_fwd", [x, v, sx, su], [xn, sn])
            if cfg.predictor == "rk4" and fwd.n_instructions() > EXPANDED_STEP_LIMIT:
                fwd = self._rk4_fwd_called(model)
            return "fwd", fwd
        # the first step's A_0 multiplies S_0 = 0 (x0 is a parameter): nmpc_step_b leaves it out
        self._step_b = ca.Function("nmpc_step_b", [x, v], [xn, ca.jacobian(xn, v)])
        return "ab", ca.Function(
            "nmpc_step_ab", [x, v], [xn, ca.jacobian(xn, x), ca.jacobian(xn, v)]
        )

    def _rk4_fwd_called(self, model) -> ca.Function:
        """The step with its forward sensitivities for large models: RK4 applied to the ODE and
        its variational equation, with the ODE's directional derivatives one called function
        (``nmpc_ode_fwd``) instead of an expansion of all four stages. The same arithmetic as
        the derivative of the expanded RK4 step (up to rounding), in a quarter of the code: a
        7-joint arm's expanded step is 102k instructions, 3 MB of C that gcc -O3 takes a minute
        over; called, the whole solver is a third of that (see EXPANDED_STEP_LIMIT)."""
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

    def _stage_function(self, model):
        """l_j(q), its gradient and exact Hessian in q, the pair distances and their Jacobian
        (structurally zero without ``min_clearance``: nothing reads it), and the cheap stage
        (cost, distances, their minimum).

        The full stage is compiled for each occupied-slot count of `stage_variants` and chosen
        at run time (`_occupied`): the empty slots after the last occupied one give their
        distances only, and their terms of D_o and its derivatives, exactly zero, are not
        computed -- the same outputs, bit for bit in CasADi's VM (`tests/test_slots.py`), but for
        the empty slots' rows of the distance Jacobian with ``min_clearance``: zero instead of
        the gradient of a sphere 1 km away, rows whose bound is never active."""
        cfg, n_obs = self.config, self.n_obs
        nq = self.nq
        q = ca.SX.sym("q", nq)
        ref = ca.SX.sym("ref", 3)
        oc = ca.SX.sym("oc", 3, max(n_obs, 1))
        orad = ca.SX.sym("orad", max(n_obs, 1))
        wq = ca.SX.sym("wq")
        wr = ca.SX.sym("wr")
        ins = [q, ref, oc, orad, wq, wr]
        centres, radii = [oc[:, i] for i in range(n_obs)], [orad[i] for i in range(n_obs)]

        def stage(in_cost, name, jac_sparsity=None):
            cost, ds = eq11_stage(model, cfg, q, ref, centres, radii, wq, wr, in_cost)
            outs_d = [ca.SX.zeros(0, 1), ca.SX.zeros(0, nq), ca.SX(ca.inf)]
            if n_obs:
                ds = ca.vertcat(*ds)
                if not self.with_clearance:
                    jac = ca.SX(ds.numel(), nq)
                elif in_cost is None or in_cost == n_obs:
                    jac = ca.jacobian(ds, q)
                else:  # the empty slots' rows are zero: no row of the QP they bound is active
                    n_in = len(model.capsule_radii) * in_cost
                    jac = ca.vertcat(ca.jacobian(ds[:n_in], q), ca.SX(ds.numel() - n_in, nq))
                if jac_sparsity is not None:
                    jac = ca.project(jac, jac_sparsity)
                outs_d = [ds, jac, ca.mmin(ds)]
            hess, grad = ca.hessian(cost, q)
            return (
                ca.Function(name, ins, [cost, grad, hess, *outs_d]),
                ca.Function(name + "_cost", ins, [cost, outs_d[0], outs_d[2]]),
            )

        full, cheap = stage(None, "nmpc_stage")
        # (exact for Do_sharpness >= MIN_SHARPNESS, which NmpcConfig enforces)
        self.stage_variants = stage_variants(n_obs) if n_obs > 1 else (n_obs,)
        if len(self.stage_variants) > 1:
            sp = full.sparsity_out(4)
            fewer = [stage(v, f"nmpc_stage_{v}", sp) for v in self.stage_variants[:-1]]
            full = ca.Function.conditional("nmpc_stage_occupied", [f for f, _ in fewer], full)
            cheap = ca.Function.conditional(
                "nmpc_stage_cost_occupied", [c for _, c in fewer], cheap
            )
        return full, cheap

    def _occupied(self, radii) -> ca.MX:
        """The index into `stage_variants` for the slots' radii (k, MX): the first variant with
        at least as many slots as the last occupied one's number (empty slots have radius
        `EMPTY_RADIUS` < 0, every obstacle > 0)."""
        k = radii.numel()
        occupied = radii > 0  # (k,): 1 if occupied
        last = ca.mmax(occupied * ca.DM(np.arange(1, k + 1)))
        return sum(last > v for v in self.stage_variants[:-1])

    def _build(self, model):
        cfg, n_obs = self.config, self.n_obs
        Np, Nc, nd = cfg.Np, cfg.Nc, self.n
        kind, step = self._step_functions(model)
        stage, stage_cost = self._stage_function(model)
        step_plain = model.step_fn(cfg.predictor, cfg.period, cfg.substeps)
        no = max(n_obs, 1)
        nq, nx = self.nq, self.nx
        n_p = self.n_p  # the layout of NmpcNlp.parameters
        U = ca.MX.sym("u", nd)
        P = ca.MX.sym("p", n_p)
        part = split_parameters(P, self._sizes)
        x0 = part["x0"]
        ref = ca.reshape(part["ref"], 3, Np)
        obs_c = ca.reshape(part["obs_c"], 3, no * Np)
        obs_r, w_q, w_r = part["obs_r"], part["Q"], part["R"]
        floor = part.get("floor")  # the clearance floor (with min_clearance)

        variant = self._occupied(obs_r) if len(self.stage_variants) > 1 else None

        def stage_at(j, q, fn=stage):
            args = (q, ref[:, j], obs_c[:, j * no : (j + 1) * no], obs_r, w_q[j], w_r[j])
            return fn(*args) if variant is None else fn(variant, *args)

        # with sensitivities: f, grad, g, dg/du, and per stage S_q,j = dq_j/du and d2 l_j/dq2
        x, S = x0, ca.MX(nx, nd)  # structurally zero: causality keeps S_j's later columns empty
        f, grad, g, jg, sqs, hqs = 0, ca.MX.zeros(nd, 1), [], [], [], []
        hess = ca.MX.zeros(nd, nd)
        hspeed = ca.MX.zeros(nd, nd)
        with_clear = self.with_clearance
        for j in range(Np):
            c = min(j, Nc - 1)
            uj = U[nq * c : nq * c + nq]
            E = ca.DM(
                ca.Sparsity.triplet(nq, nd, list(range(nq)), list(range(nq * c, nq * c + nq))), 1.0
            )
            if kind == "fwd":
                x, S = step(x, uj, S, E)
            elif j == 0:
                x, B = self._step_b(x, uj)
                S = B @ E
            else:
                x, A, B = step(x, uj)
                S = A @ S + B @ E
            lj, gq, hq, dj, jdj, _ = stage_at(j, x[:nq])
            sq = S[:nq, :]
            f = f + lj
            grad = grad + sq.T @ gq
            if self.small:
                hess = hess + sq.T @ hq @ sq
            else:
                sqs.append(ca.densify(sq))
                hqs.append(hq)
            ls = speed_stage(cfg, x[nq:])
            if ls is not None:  # quadratic in theta_dot: its condensed Hessian is exact
                sqd = S[nq:, :]
                w = 2 * cfg.speed_weight / Np
                f = f + ls
                grad = grad + w * (sqd.T @ x[nq:])
                hspeed = hspeed + w * (sqd.T @ sqd)
            g.append(x[nq:])  # Eq. (14)
            jg.append(S[nq:, :])
            if with_clear:
                g.append(dj - floor[j])
                jg.append(jdj @ sq)
        g, jg = ca.vertcat(*g), ca.vertcat(*jg)
        lbg, ubg = (ca.DM(b) for b in self._bounds_g)

        def violation(gg):  # l1 constraint violation, for the merit function
            return ca.sum1(ca.fmax(gg - ubg, 0) + ca.fmax(lbg - gg, 0)) if gg.numel() else ca.MX(0)

        # Small problems condense the exact stage Hessians here (the numpy side projects the
        # n x n sum if it is not positive definite); larger ones project each nq x nq stage
        # Hessian first (batched in numpy). The transposed Jacobian's column-major buffer is
        # the row-major (m, n) array DAQP takes.
        lbx, ubx = (ca.DM(b) for b in self._bounds_x)
        qp_lo = ca.vertcat(lbx - U, lbg - g)  # the QP's bounds on the step
        qp_hi = ca.vertcat(ubx - U, ubg - g)
        if self.small and self._speed_hessian:
            hess = hess + hspeed
        if self.small:
            lev = 1e-9 * ca.fabs(ca.trace(hess)) / nd + 1e-12  # Levenberg term: R = 0 is flat
            hreg = hess + lev * ca.DM.eye(nd)
            hout = [hreg, *_newton_step(nd, g.numel())(hreg, grad, qp_lo, qp_hi, jg.T)]
        else:
            # dense outputs: numpy and csqp.c read them as dense arrays (the step-Jacobian
            # recursion leaves J's later columns structurally zero for the early stages)
            hout = [ca.vertcat(*sqs), ca.densify(ca.horzcat(*hqs))]
            if self._speed_hessian:
                hout.append(ca.densify(hspeed))
        jgt = jg.T if self.small else ca.densify(jg.T)
        ev = ca.Function("nmpc_eval", [U, P], [f, grad, violation(g), jgt, qp_lo, qp_hi, *hout])

        # without: f, g (line search) and the trajectory (prediction, clearance)
        x, f, g2, xs, clear = x0, 0, [], [x0], []
        for j in range(Np):
            c = min(j, Nc - 1)
            x = step_plain(x, U[nq * c : nq * c + nq])
            xs.append(x)
            lj, dj, cl = stage_at(j, x[:nq], stage_cost)
            f = f + lj
            ls = speed_stage(cfg, x[nq:])
            if ls is not None:
                f = f + ls
            g2.append(x[nq:])
            if with_clear:  # the rows of nmpc_eval's g, so both measure the same violation
                g2.append(dj - floor[j])
            clear.append(cl)
        fg = ca.Function("nmpc_fg", [U, P], [f, violation(ca.vertcat(*g2))])
        traj = ca.Function("nmpc_traj", [U, P], [ca.horzcat(*xs).T, ca.vertcat(*clear), f])
        return ev, fg, traj

    # -- code generation -----------------------------------------------------------------------
    def _compile(self) -> None:
        cc = _compiler()
        if cc is None:
            warnings.warn(
                "no C compiler found: the NMPC runs in CasADi's virtual machine (slow)",
                RuntimeWarning,
                stacklevel=3,
            )
            return
        with tempfile.TemporaryDirectory() as tmp:
            cg = ca.CodeGenerator("nmpc_solver.c", {"with_header": False})
            for fn in (self._eval, self._fg, self._traj):
                cg.add(fn)
            cg.generate(tmp + os.sep)
            sources = [Path(tmp, "nmpc_solver.c")]
            if self.n <= C_LOOP_MAXN and CSQP_SOURCE.is_file() and self._dense_outputs():
                sources.append(CSQP_SOURCE)  # the loop in C too
            src = b"".join(f.read_bytes() for f in sources)
            flags = (
                *(CFLAGS if len(src) <= LARGE_SOURCE else CFLAGS_LARGE),
                f"-DMJNMPC_MAXN={_c_maxn(self.n)}",
            )
            key = hashlib.sha256(
                src + " ".join(flags).encode() + ca.__version__.encode() + cpu_model().encode()
            ).hexdigest()[:20]
            lib = cache_dir() / f"nmpc_{key}.so"
            if lib.is_file():
                self.cache_hit = True
            else:
                out = Path(tmp, "lib.so")
                p = subprocess.run(
                    [cc, *flags, "-o", str(out), *map(str, sources), "-lm"],
                    capture_output=True,
                    text=True,
                )
                if p.returncode != 0:
                    first = (p.stderr.strip().splitlines() or ["?"])[0]
                    warnings.warn(
                        f"compiling the NMPC failed ({first}); running in CasADi's VM",
                        RuntimeWarning,
                        stacklevel=3,
                    )
                    return
                # another process may be compiling the same key: rename is atomic
                fd, part = tempfile.mkstemp(dir=lib.parent, suffix=".so.part")
                os.close(fd)
                shutil.copyfile(out, part)
                os.chmod(part, 0o755)
                os.replace(part, lib)
        self._eval = ca.external("nmpc_eval", str(lib))
        self._fg = ca.external("nmpc_fg", str(lib))
        self._traj = ca.external("nmpc_traj", str(lib))
        self.compiled = True
        self.library = lib
        if len(sources) > 1:
            self._c_sqp = _load_c_sqp(lib)

    def _dense_outputs(self) -> bool:
        """The C loop reads nmpc_eval's outputs as dense arrays."""
        return all(
            f.nnz_out(i) == f.numel_out(i) for f in (self._eval, self._fg) for i in range(f.n_out())
        )

    # -- evaluation ----------------------------------------------------------------------------
    def _bind(self) -> None:
        """Zero-copy calls: CasADi function buffers read and write these numpy arrays. ``eval``
        has two output sets, so a trial point's outputs do not overwrite the current ones."""
        self._calls = {}
        for name, fn, copies in (
            ("eval", self._eval, 2),
            ("fg", self._fg, 1),
            ("traj", self._traj, 1),
        ):
            sets = []
            for _ in range(copies):
                buf, trigger = fn.buffer()
                ins = [np.zeros(fn.numel_in(i)) for i in range(fn.n_in())]
                outs = [np.zeros(fn.numel_out(i)) for i in range(fn.n_out())]
                for i, a in enumerate(ins):
                    buf.set_arg(i, memoryview(a))
                for i, a in enumerate(outs):
                    buf.set_res(i, memoryview(a))
                sets.append((buf, trigger, ins, outs))
            self._calls[name] = sets
        if self._c_sqp is not None:  # persistent, contiguous arguments of mjnmpc_sqp
            c = {
                "u": np.zeros(self.n),
                "p": np.zeros(self._eval.numel_in(1)),
                "info": np.zeros(4),
                "lo": np.ascontiguousarray(self._bounds_x[0]),
                "hi": np.ascontiguousarray(self._bounds_x[1]),
            }
            c.update({f"{k}_ptr": c[k].ctypes.data for k in ("u", "p", "info", "lo", "hi")})
            self._c_args = c

    def _call(self, name, u, p=None, which: int = 0):
        _, trigger, ins, outs = self._calls[name][which]
        ins[0][:] = u
        if p is not None:
            ins[1][:] = p
        trigger()
        return outs

    def _set_parameters(self, p) -> None:
        for sets in self._calls.values():
            for _, _, ins, _ in sets:
                ins[1][:] = p

    def _fg_merit(self, u, mu: float) -> float:
        """The l1 merit f + mu viol at ``u`` from the cheap fg (the line search's function)."""
        f, viol = self._call("fg", u)
        return float(f[0]) + mu * float(viol[0])

    def trajectory(self, u, p) -> tuple[np.ndarray, np.ndarray, float]:
        """Predicted states (Np+1, 2 nq), minimum clearance per step (Np,) and cost."""
        xs, cl, f = self._call("traj", np.asarray(u, float).ravel(), p)
        return xs.reshape(self.nx, -1).T.copy(), cl.copy(), float(f[0])

    def _hessian(self, outs) -> np.ndarray:
        """The QP's Hessian: the exact stage Hessians d2 l_j / dq_j2, convexified.

        Small n: H = sum_j S_q,j^T (d2 l_j/dq2) S_q,j + a tiny Levenberg term, from C, with
        its Newton step (`_newton_step`); the caller projects H (eigenvalues clipped) only if
        it is not positive definite.
        Large n: each nq x nq stage Hessian is projected onto the PSD cone, then condensed, plus
        the Levenberg term (R = 0 leaves the redundant direction flat)."""
        n = self.n
        if self.small:
            return outs[6].reshape(n, n)  # symmetric: layout-free
        Np, nq = self.config.Np, self.nq
        s = outs[6].reshape(n, nq * Np).T.reshape(Np, nq, n)  # CasADi is column-major
        hq = outs[7].reshape(nq * Np, nq).reshape(Np, nq, nq)  # symmetric blocks
        lam, vec = np.linalg.eigh(hq)
        hc = (vec * np.maximum(lam, 0.0)[:, None, :]) @ vec.transpose(0, 2, 1)
        h = s.reshape(nq * Np, n).T @ (hc @ s).reshape(nq * Np, n)
        if self._speed_hessian:
            h = h + outs[8].reshape(n, n)
        return h + (1e-9 * max(float(np.trace(h)) / n, 1e-12) + 1e-12) * self._eye

    @staticmethod
    def _project(h) -> np.ndarray:
        return clip_eigenvalues(h, 1e-9)

    def solve(self, x0, p) -> SqpResult:
        """min f(u; p) s.t. lbx <= u <= ubx, lbg <= g(u; p) <= ubg, from ``x0``.

        Each iteration: one evaluation with derivatives, one QP, a full step tried with the
        next evaluation (kept if the l1 merit decreases enough), else backtracking on the
        cheap cost-and-violation function. After a rejected full step the next one is tested
        on the cheap function first, and evaluated with derivatives only if it is kept: the
        two compute the same f and violation (equal to the bit in CasADi's VM, tested;
        compiled, up to how gcc fuses multiply-adds in each), so the iterates are those of
        always evaluating, with fewer wasted derivative evaluations where full steps are often
        rejected (half of them at Np = Nc = 5, a tenth at the paper's Nc = 1).
        The bounds are the problem's (compiled in).
        """
        if self.loop == "c":
            return self._solve_c(x0, p)
        import daqp

        n, m, tol = self.n, self.m, self.tol
        lo, hi = self._bounds_x
        u = np.clip(np.asarray(x0, dtype=float).ravel(), lo, hi)
        self._set_parameters(np.asarray(p, dtype=float).ravel())
        mu = 10.0
        rejected = False  # the last full step was rejected by the line search
        sense = np.zeros(n + m, dtype=np.int32)
        cur = 0
        outs = self._call("eval", u, None, cur)
        f = float(outs[0][0])
        for it in range(1, self.max_iter + 1):
            if not math.isfinite(f):
                return SqpResult(u, False, it, "non-finite function value", f)
            grad, viol = outs[1], float(outs[2][0])
            h = self._hessian(outs)
            a = outs[3].reshape(m, n)
            if self.small and outs[8][0] > 1e-12 and outs[10][0] <= 1e-12:
                # H positive definite and its Newton step within every bound: the QP's solution
                d, fval = outs[7], -float(outs[9][0])
                sense[:] = 0
            else:
                # DAQP does not always notice a slightly indefinite H: the LDL pivots (from C) do
                if self.small and not outs[8][0] > 1e-12:
                    h = self._project(h)
                d, fval, flag, info = daqp.solve(h, grad, a, outs[5], outs[4], sense)
                if flag == DAQP_NONCONVEX:
                    h = self._project(h)
                    d, fval, flag, info = daqp.solve(h, grad, a, outs[5], outs[4], sense)
                if (flag < 1 or not math.isfinite(fval)) and sense.any():
                    # a stale warm-start active set can be degenerate: solve cold
                    sense[:] = 0
                    d, fval, flag, info = daqp.solve(h, grad, a, outs[5], outs[4], sense)
                if flag < 1 or not math.isfinite(fval):
                    return SqpResult(u, False, it, f"QP failed (DAQP exit flag {flag})", f)
                lam = info["lam"]
                # warm-start the next QP's active set: DAQP's flags are ACTIVE = 1 and
                # LOWER = 2, so a constraint at its lower bound (lam < 0) is 3
                sense = np.where(lam > 0, 1, np.where(lam < 0, 3, 0)).astype(np.int32)
                if m:
                    mu = max(mu, 2.0 * float(np.abs(lam[n:]).max()))
            # Stop on the QP's predicted decrease -(g'd + d'Hd/2), not on the step: with R = 0
            # the redundant direction is flat, and the step along it need not vanish.
            if viol <= tol and -fval <= tol * (1.0 + abs(f)):
                return SqpResult(u, True, it, "Solve_Succeeded", f)
            merit = f + mu * viol
            slope = min(float(grad @ d) - mu * viol, 0.0)
            ut = np.minimum(np.maximum(u + d, lo), hi)
            if rejected:  # the last full step was: test this one on the cheap fg first
                mt = self._fg_merit(ut, mu)
            else:
                trial = self._call("eval", ut, None, 1 - cur)
                mt = float(trial[0][0]) + mu * float(trial[2][0])
            if math.isfinite(mt) and mt <= merit + 1e-4 * slope:
                if rejected:
                    trial = self._call("eval", ut, None, 1 - cur)
                u, f, outs, cur, rejected = ut, float(trial[0][0]), trial, 1 - cur, False
                continue
            rejected = True
            alpha = 0.5
            for _ in range(30):
                ut = np.minimum(np.maximum(u + alpha * d, lo), hi)
                mt = self._fg_merit(ut, mu)
                if math.isfinite(mt) and mt <= merit + 1e-4 * alpha * slope:
                    break
                alpha *= 0.5
            else:
                if float(np.abs(d).max()) <= 1e3 * tol and viol <= tol:
                    return SqpResult(u, True, it, "Solve_Succeeded (no further decrease)", f)
                return SqpResult(u, False, it, "line search failed", f)
            u = ut
            outs = self._call("eval", u, None, cur)
            f = float(outs[0][0])
        if self.rti and float(outs[2][0]) <= tol:
            return SqpResult(u, True, self.max_iter, RTI_STATUS, f)
        return SqpResult(u, False, self.max_iter, "Maximum_Iterations_Exceeded", f)

    def _solve_c(self, x0, p) -> SqpResult:
        """The same loop in C (`csqp.c`): one foreign call per solve."""
        c = self._c_args
        c["u"][:] = np.asarray(x0, dtype=float).ravel()
        c["p"][:] = np.asarray(p, dtype=float).ravel()
        # the eval outputs' layout: small (nq = 0) or per stage (nq joints, Np stages)
        nq, ns = (0, 0) if self.small else (self.nq, self.config.Np)
        code = self._c_sqp(
            self.n,
            self.m,
            nq,
            ns,
            int(self._speed_hessian and not self.small),
            c["p_ptr"],
            c["u_ptr"],
            c["lo_ptr"],
            c["hi_ptr"],
            self.tol,
            self.max_iter,
            c["info_ptr"],
        )
        f, iters = float(c["info"][0]), int(c["info"][1])
        if code == 2 and self.rti and c["info"][3] <= self.tol:
            return SqpResult(c["u"].copy(), True, iters, RTI_STATUS, f)
        status = C_STATUS.get(code, f"C SQP status {code}")
        return SqpResult(c["u"].copy(), code in (0, 1), iters, status, f)
