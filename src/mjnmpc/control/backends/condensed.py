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

Everything but the QP and the loop is built as CasADi functions
(`mjnmpc.control.backends.condensed_build`), generated as C, compiled once with the system's C
compiler and cached by the hash of its source (`mjnmpc.control.backends.condensed_codegen`;
``$MJNMPC_CACHE``, else ``$XDG_CACHE_HOME/mjnmpc``, else ``~/.cache/mjnmpc``). Without a
compiler the same functions run in CasADi's virtual machine (correct, slower) and
`CondensedSqp.compiled` says so. This module holds the solver: the loop, its QP and its line
search.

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

import ctypes
import math
import time
from pathlib import Path
from typing import Any, NamedTuple

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike

from mjnmpc.control.backends.base import SqpResult, clip_eigenvalues
from mjnmpc.control.backends.condensed_build import SMALL, CondensedBuild
from mjnmpc.control.backends.condensed_codegen import (
    C_LOOP_MAXN,
    C_STATUS,
    CFLAGS,
    CSqp,
    SqpArgs,
    compile_library,
    lanes_enabled,
)
from mjnmpc.control.problem import NmpcNlp

__all__ = ["CondensedSqp", "CFLAGS", "SMALL", "C_LOOP_MAXN"]

DAQP_NONCONVEX = -5  # DAQP's exit flag for a Hessian that is not positive definite
RTI_STATUS = "RTI_ITERATION_LIMIT"  # a feasible iterate at the limit, accepted (rti = True)
# one zero-copy call of a CasADi function: (buffer, trigger, input arrays, output arrays)
Call = tuple[Any, Any, list[np.ndarray], list[np.ndarray]]


# the shortest trial step of the backtracking: halving's 30th, 2^-30 (csqp.c: the same)
MIN_STEP_LENGTH = 0.5**30


def pd_relative(h: np.ndarray) -> bool:
    """True if the symmetric ``h`` is positive definite by the small layout's test
    (`newton_step`): every LDL pivot above 1e-12 of the largest |H_kk|, the pivots as
    Cholesky's squares (csqp.c's qp_solve with pivot_rel 1e-12, the same order of operations;
    NaN fails)."""
    n = h.shape[0]
    top = float(np.abs(np.diag(h)).max()) if n else 0.0
    low = np.zeros_like(h)
    for j in range(n):
        d = h[j, j] - float(low[j, :j] @ low[j, :j])
        if not d > 1e-12 * top:
            return False
        low[j, j] = d = math.sqrt(d)
        low[j + 1 :, j] = (h[j + 1 :, j] - low[j + 1 :, :j] @ low[j, :j]) / d
    return True


def next_step_length(a_prev: float, m_prev: float, merit: float, slope: float) -> float:
    """The next trial step length of the stage layout's backtracking: the minimiser of the
    quadratic through the merit at 0 (``merit``, slope ``slope`` < 0) and at the rejected
    ``a_prev`` (``m_prev``), kept within [0.1, 0.5] a_prev (Nocedal & Wright, Numerical
    Optimization, 2nd ed., Sec. 3.5, with their safeguards); half of a_prev where the
    quadratic has no minimum or the merit is not finite. csqp.c's ``next_step_length`` is the
    same arithmetic."""
    if not math.isfinite(m_prev):
        return 0.5 * a_prev
    den = 2.0 * (m_prev - merit - slope * a_prev)
    if not den > 0.0:
        return 0.5 * a_prev
    return min(max(-slope * a_prev * a_prev / den, 0.1 * a_prev), 0.5 * a_prev)


class QpStep(NamedTuple):
    """One QP of the loop: the step ``d``, the QP's objective there ``fval`` = g'd + d'Hd/2
    (minus the predicted decrease), the next QP's warm-start active set ``sense``, the l1
    merit's penalty ``mu``, and ``error`` (a status) if the QP failed."""

    d: np.ndarray
    fval: float
    sense: np.ndarray
    mu: float
    error: str | None = None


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
        lanes: Compiled, run the steps' sensitivities four directions at a time in vector
            lanes where GCC compiles for AVX2 (sources up to ``LARGE_SOURCE``, the -O3
            -march=native ones; `mjnmpc.control.backends.lanes`); False keeps CasADi's scalar
            code (the reference the tests compare the lanes with). ``lanes_active`` says
            whether the compiled library runs them.
        max_iter, tol: Iteration limit; stop when the constraint violation is below ``tol``
            and the QP's predicted decrease is below ``tol * (1 + |f|)``.
        final_step: At that stop, take the last QP step without evaluating it (a Newton step
            of at most that decrease: measured, it brings the paper's solves from within
            1.3e-6 to within 1e-8 of a tol-1e-10 solve's cost); ``SqpResult.f`` is then the
            QP's prediction. False returns the last evaluated iterate (the solver before it).

    Attributes:
        build: The functions' builder (`CondensedBuild`: its stage variants, the stage).
        loop: ``"c"`` or ``"python"``: where `solve` runs the iteration.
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
        lanes: bool = True,
        final_step: bool = True,
    ) -> None:
        self.config = nlp.config
        self._bounds_x = (nlp.lbx, nlp.ubx)
        self.nq, self.nx = nlp.nq, nlp.nx
        self.max_iter = int(max_iter)
        self.tol = float(tol)
        self.rti = bool(rti)
        self.final_step = bool(final_step)
        self.lanes = bool(lanes)
        self.n = nlp.n
        self.small = self.n <= SMALL
        self._speed_hessian = bool(nlp.config.speed_weight)
        t0 = time.perf_counter()
        self.build = CondensedBuild(nlp)
        self._eval, self._fg, self._traj = self.build.functions()
        self.compiled = False
        self.lanes_active = False  # the compiled steps run in vector lanes
        self.cache_hit = False
        self.library: Path | None = None
        self._c_sqp: CSqp | None = None
        if compile:
            self._compile()
        self.loop = "c" if (self._c_sqp is not None and c_loop) else "python"
        self.build_time = time.perf_counter() - t0
        self.m = int(self._eval.size1_out(4)) - self.n
        self._eye = np.eye(self.n)
        self._calls: dict[str, list[Call]] = {}
        self._c_args: dict[str, Any] = {}
        self._bind()

    # -- code generation -----------------------------------------------------------------------
    def _compile(self) -> None:
        """The functions as compiled C (`compile_library`), with the C loop if it fits."""
        lib = compile_library(
            (self._eval, self._fg, self._traj),
            self.n,
            c_loop=self.n <= C_LOOP_MAXN and self._dense_outputs(),
            lanes=self.build.lane_sources() if self.lanes else None,
        )
        if lib is None:
            return
        self.cache_hit = lib.cache_hit
        self._eval = ca.external("nmpc_eval", str(lib.path))
        self._fg = ca.external("nmpc_fg", str(lib.path))
        self._traj = ca.external("nmpc_traj", str(lib.path))
        self.compiled = True
        self.library = lib.path
        self.lanes_active = lanes_enabled(lib.path)
        if lib.c_loop:
            self._c_sqp = CSqp(lib.path)

    def _dense_outputs(self) -> bool:
        """The C loop reads nmpc_eval's outputs as dense arrays."""
        return all(
            f.nnz_out(i) == f.numel_out(i) for f in (self._eval, self._fg) for i in range(f.n_out())
        )

    # -- evaluation ----------------------------------------------------------------------------
    def _bind(self) -> None:
        """Zero-copy calls: CasADi function buffers read and write these numpy arrays. ``eval``
        has two output sets, so a trial point's outputs do not overwrite the current ones."""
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
                # (casadi's stubs add a size argument that SWIG takes from the buffer itself)
                for i, a in enumerate(ins):
                    buf.set_arg(i, a.data)  # type: ignore[call-arg]
                for i, a in enumerate(outs):
                    buf.set_res(i, a.data)  # type: ignore[call-arg]
                sets.append((buf, trigger, ins, outs))
            self._calls[name] = sets
        if self._c_sqp is not None:  # persistent, contiguous arguments of mjnmpc_sqp
            c: dict[str, Any] = {
                "u": np.zeros(self.n),
                "p": np.zeros(self._eval.numel_in(1)),
                "info": np.zeros(4),
                "lo": np.ascontiguousarray(self._bounds_x[0]),
                "hi": np.ascontiguousarray(self._bounds_x[1]),
            }
            c.update({f"{k}_ptr": c[k].ctypes.data for k in ("u", "p", "info", "lo", "hi")})
            # the eval outputs' layout: small (nq = 0) or per stage (nq joints, Np stages)
            nq, ns = (0, 0) if self.small else (self.nq, self.config.Np)
            speed = int(self._speed_hessian and not self.small)
            # mjnmpc_sqp's arguments (SqpArgs; tol, max_iter and final_step set at each solve)
            c["args"] = args = SqpArgs(n=self.n, m=self.m, nq=nq, ns=ns, speed=speed)
            args.p, args.u, args.lbx, args.ubx = c["p_ptr"], c["u_ptr"], c["lo_ptr"], c["hi_ptr"]
            args.info = c["info_ptr"]
            c["args_ptr"] = ctypes.addressof(args)
            self._c_args = c

    def _call(
        self, name: str, u: np.ndarray, p: np.ndarray | None = None, which: int = 0
    ) -> list[np.ndarray]:
        """The outputs of function ``name`` (output set ``which``) at ``u`` (and ``p``, else
        the parameters set last): arrays overwritten by the next call of the same set."""
        _, trigger, ins, outs = self._calls[name][which]
        ins[0][:] = u
        if p is not None:
            ins[1][:] = p
        trigger()
        return outs

    def _set_parameters(self, p: np.ndarray) -> None:
        for sets in self._calls.values():
            for _, _, ins, _ in sets:
                ins[1][:] = p

    def _fg_merit(self, u: np.ndarray, mu: float) -> float:
        """The l1 merit f + mu viol at ``u`` from the cheap fg (the line search's function)."""
        f, viol = self._call("fg", u)
        return float(f[0]) + mu * float(viol[0])

    def trajectory(self, u: ArrayLike, p: ArrayLike) -> tuple[np.ndarray, np.ndarray, float]:
        """Predicted states (Np+1, 2 nq), minimum clearance per step (Np,) and cost."""
        xs, cl, f = self._call("traj", np.asarray(u, float).ravel(), np.asarray(p, float))
        return xs.reshape(self.nx, -1).T.copy(), cl.copy(), float(f[0])

    def _hessian(self, outs: list[np.ndarray]) -> np.ndarray:
        """The QP's Hessian: the exact stage Hessians d2 l_j / dq_j2, convexified.

        Small n: H = sum_j S_q,j^T (d2 l_j/dq2) S_q,j + a tiny Levenberg term, from C, with
        its Newton step (`newton_step`); the caller projects H (eigenvalues clipped) only if
        it is not positive definite.
        Large n: the exact stage Hessians condensed plus the Levenberg term (R = 0 leaves the
        redundant direction flat), if that is positive definite (`pd_relative`); else each
        nq x nq stage Hessian is projected onto the PSD cone first (factored: W_j' W_j, see
        csqp.c's condense_stages)."""
        n = self.n
        if self.small:
            return outs[6].reshape(n, n)  # symmetric: layout-free
        Np, nq = self.config.Np, self.nq
        s = outs[6].reshape(n, nq * Np).T.reshape(Np, nq, n)  # CasADi is column-major
        hq = outs[7].reshape(nq * Np, nq).reshape(Np, nq, nq)  # symmetric blocks

        def finish(h: np.ndarray) -> np.ndarray:  # csqp.c's finish_condensed
            if self._speed_hessian:
                h = h + outs[8].reshape(n, n)
            return h + (1e-9 * max(float(np.trace(h)) / n, 1e-12) + 1e-12) * self._eye

        # first the exact blocks' sum, kept if positive definite (csqp.c: condense_stages_plain)
        h = finish((s.transpose(0, 2, 1) @ hq @ s).sum(axis=0))
        if pd_relative(h):
            return h
        lam, vec = np.linalg.eigh(hq)
        # S_j' V diag(lam+) V' S_j = W_j' W_j with W_j = diag(sqrt(lam+)) V' S_j (as csqp.c)
        w = (np.sqrt(np.maximum(lam, 0.0))[:, :, None] * (vec.transpose(0, 2, 1) @ s)).reshape(
            nq * Np, n
        )
        return finish(w.T @ w)

    @staticmethod
    def _project(h: np.ndarray) -> np.ndarray:
        return clip_eigenvalues(h, 1e-9)

    # -- the loop ------------------------------------------------------------------------------
    def solve(self, x0: ArrayLike, p: ArrayLike) -> SqpResult:
        """min f(u; p) s.t. lbx <= u <= ubx, lbg <= g(u; p) <= ubg, from ``x0``.

        Each iteration: one evaluation with derivatives, one QP (`_qp_step`), a full step tried
        with the next evaluation (kept if the l1 merit decreases enough), else backtracking on
        the cheap cost-and-violation function (`_backtrack`). After a rejected full step the
        next one is tested on the cheap function first, and evaluated with derivatives only if
        it is kept (`_full_step`): the two compute the same f and violation (equal to the bit in
        CasADi's VM, tested; compiled, up to how gcc fuses multiply-adds in each), so the
        iterates are those of always evaluating, with fewer wasted derivative evaluations where
        full steps are often rejected (half of them at Np = Nc = 5, a tenth at the paper's
        Nc = 1). The bounds are the problem's (compiled in). csqp.c runs the same iteration.
        """
        if self.loop == "c":
            return self._solve_c(x0, p)
        tol = self.tol
        u = np.clip(np.asarray(x0, dtype=float).ravel(), *self._bounds_x)
        self._set_parameters(np.asarray(p, dtype=float).ravel())
        mu = 10.0
        rejected = False  # the last full step was rejected by the line search
        sense = np.zeros(self.n + self.m, dtype=np.int32)
        cur = 0
        outs = self._call("eval", u, None, cur)
        f = float(outs[0][0])
        for it in range(1, self.max_iter + 1):
            if not math.isfinite(f):
                return SqpResult(u, False, it, "non-finite function value", f)
            viol = float(outs[2][0])
            qp = self._qp_step(outs, sense, mu)
            if qp.error is not None:
                return SqpResult(u, False, it, qp.error, f)
            d, sense, mu = qp.d, qp.sense, qp.mu
            # Stop on the QP's predicted decrease -(g'd + d'Hd/2), not on the step: with R = 0
            # the redundant direction is flat, and the step along it need not vanish.
            # With final_step that last step is taken unevaluated (a Newton step of at most
            # that decrease: it ends nearer the optimum); f is then the QP's prediction.
            if viol <= tol and -qp.fval <= tol * (1.0 + abs(f)):
                if self.final_step:
                    u = np.minimum(np.maximum(u + d, self._bounds_x[0]), self._bounds_x[1])
                    f += float(qp.fval)
                return SqpResult(u, True, it, "Solve_Succeeded", f)
            merit = f + mu * viol
            slope = min(float(outs[1] @ d) - mu * viol, 0.0)
            ut, trial, m_full = self._full_step(u, d, mu, merit + 1e-4 * slope, rejected, 1 - cur)
            if trial is not None:
                u, f, outs, cur, rejected = ut, float(trial[0][0]), trial, 1 - cur, False
                continue
            rejected = True
            back = self._backtrack(u, d, mu, merit, slope, m_full)
            if back is None:
                if float(np.abs(d).max()) <= 1e3 * tol and viol <= tol:
                    return SqpResult(u, True, it, "Solve_Succeeded (no further decrease)", f)
                return SqpResult(u, False, it, "line search failed", f)
            u = back
            outs = self._call("eval", u, None, cur)
            f = float(outs[0][0])
        if self.rti and float(outs[2][0]) <= tol:
            return SqpResult(u, True, self.max_iter, RTI_STATUS, f)
        return SqpResult(u, False, self.max_iter, "Maximum_Iterations_Exceeded", f)

    def _qp_step(self, outs: list[np.ndarray], sense: np.ndarray, mu: float) -> QpStep:
        """The QP min g'd + d'Hd/2 s.t. the bounds on the step, at the point whose nmpc_eval
        outputs are ``outs``: the Newton step if H is positive definite and it satisfies every
        bound (small n), else DAQP warm-started with the active set ``sense`` (DAQP's flags: 1
        active at the upper bound, 3 at the lower one), H projected where it is indefinite; a
        stale active set is dropped for a cold solve. ``mu`` grows with the multipliers."""
        n, m = self.n, self.m
        grad = outs[1]
        h = self._hessian(outs)
        a = outs[3].reshape(m, n)
        if self.small and outs[8][0] > 1e-12 and outs[10][0] <= 1e-12:
            # H positive definite and its Newton step within every bound: the QP's solution
            sense[:] = 0
            return QpStep(outs[7], -float(outs[9][0]), sense, mu)
        import daqp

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
            return QpStep(d, fval, sense, mu, f"QP failed (DAQP exit flag {flag})")
        lam = info["lam"]
        # warm-start the next QP's active set: DAQP's flags are ACTIVE = 1 and
        # LOWER = 2, so a constraint at its lower bound (lam < 0) is 3
        sense = np.where(lam > 0, 1, np.where(lam < 0, 3, 0)).astype(np.int32)
        if m:
            mu = max(mu, 2.0 * float(np.abs(lam[n:]).max()))
        return QpStep(d, fval, sense, mu)

    def _full_step(
        self, u: np.ndarray, d: np.ndarray, mu: float, bound: float, rejected: bool, which: int
    ) -> tuple[np.ndarray, list[np.ndarray] | None, float]:
        """The full step u + d (clipped to the bounds), its nmpc_eval outputs (output set
        ``which``) if its l1 merit is at most ``bound`` (Armijo's), else None, and that merit.
        After a ``rejected`` full step it is tested on the cheap fg first and evaluated only if
        kept."""
        lo, hi = self._bounds_x
        ut = np.minimum(np.maximum(u + d, lo), hi)
        if rejected:  # the last full step was: test this one on the cheap fg first
            mt = self._fg_merit(ut, mu)
        else:
            trial = self._call("eval", ut, None, which)
            mt = float(trial[0][0]) + mu * float(trial[2][0])
        if not (math.isfinite(mt) and mt <= bound):
            return ut, None, mt
        if rejected:
            trial = self._call("eval", ut, None, which)
        return ut, trial, mt

    def _backtrack(
        self, u: np.ndarray, d: np.ndarray, mu: float, merit: float, slope: float, m_full: float
    ) -> np.ndarray | None:
        """Backtracking on the cheap fg after the full step (merit ``m_full``) was rejected:
        the first u + alpha d (clipped, 30 trials at most) whose l1 merit decreases enough
        (Armijo's condition on ``slope``), or None. Each alpha is `next_step_length` of the
        last trial in the stage layout, half the last one in the small layout; none below
        `MIN_STEP_LENGTH` (a step that small passes Armijo's test on rounding alone)."""
        lo, hi = self._bounds_x
        a_prev, m_prev = 1.0, m_full
        for _ in range(30):
            alpha = 0.5 * a_prev if self.small else next_step_length(a_prev, m_prev, merit, slope)
            if not alpha >= MIN_STEP_LENGTH:  # (halving's 30th trial is that floor)
                return None
            ut = np.minimum(np.maximum(u + alpha * d, lo), hi)
            mt = self._fg_merit(ut, mu)
            if math.isfinite(mt) and mt <= merit + 1e-4 * alpha * slope:
                return ut
            a_prev, m_prev = alpha, mt
        return None

    def _solve_c(self, x0: ArrayLike, p: ArrayLike) -> SqpResult:
        """The same loop in C (`csqp.c`): one foreign call per solve."""
        c, c_sqp = self._c_args, self._c_sqp
        assert c_sqp is not None  # loop == "c" only with the C loop compiled in
        c["u"][:] = np.asarray(x0, dtype=float).ravel()
        c["p"][:] = np.asarray(p, dtype=float).ravel()
        args = c["args"]
        args.tol, args.max_iter, args.final_step = self.tol, self.max_iter, self.final_step
        code = c_sqp.packed(c["args_ptr"])
        f, iters = float(c["info"][0]), int(c["info"][1])
        if code == 2 and self.rti and c["info"][3] <= self.tol:
            return SqpResult(c["u"].copy(), True, iters, RTI_STATUS, f)
        status = C_STATUS.get(code, f"C SQP status {code}")
        return SqpResult(c["u"].copy(), code in (0, 1), iters, status, f)
