"""The ``exact-sqp`` backend: a small dense SQP on the flat NLP (the paper solves Eq. 8 by SQP [19]).

Exact Hessian of the objective with its eigenvalues clipped to a positive floor (the exact
Hessian of Eq. 11 is indefinite away from the optimum, and CasADi's ``sqpmethod`` was seen to
lose the path there), a QP subproblem with the box bounds and the linearised constraints
(solved by DAQP through ``casadi.conic``), and a backtracking line search on the l1 merit
function f + mu * violation.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike

from mjnmpc.control.backends.base import FlatBackend, SqpResult, clip_eigenvalues
from mjnmpc.control.problem import Expr, NmpcNlp

__all__ = ["SqpSolver", "ExactSqpBackend"]


class SqpSolver:
    """min f(x; p) s.t. lbx <= x <= ubx, lbg <= g(x; p) <= ubg.

    Args:
        f: Objective expression (SX) in ``x`` and ``p``.
        g: Constraint expression (SX).
        x: Decision variables (SX column).
        p: Parameters (SX column).
        max_iter: Iteration limit.
        tol: Stop when the constraint violation is below this and the QP's predicted decrease is
            below ``tol * (1 + |f|)`` (or the step's infinity norm below ``tol``).
        hessian_floor: Eigenvalue floor of the convexified Hessian, relative to its largest
            eigenvalue.
    """

    def __init__(
        self,
        f: Expr,
        g: Expr,
        x: Expr,
        p: Expr,
        *,
        max_iter: int = 50,
        tol: float = 1e-8,
        hessian_floor: float = 1e-8,
    ) -> None:
        self.n = x.numel()
        self.m = g.numel()
        hess, grad = ca.hessian(f, x)
        jac_g = ca.jacobian(g, x)
        self._fgh = ca.Function("sqp_fgh", [x, p], [f, grad, hess, g, jac_g])
        self._fg = ca.Function("sqp_fg", [x, p], [f, g])
        self.max_iter = int(max_iter)
        self.tol = float(tol)
        self.floor = float(hessian_floor)
        sp = {"h": ca.Sparsity.dense(self.n, self.n), "a": ca.Sparsity.dense(self.m, self.n)}
        self._qp = ca.conic("sqp_qp", "daqp", sp, {"error_on_fail": False})

    def _violation(self, g: np.ndarray, lbg: np.ndarray, ubg: np.ndarray) -> float:
        return float(np.sum(np.maximum(0, g - ubg)) + np.sum(np.maximum(0, lbg - g)))

    def solve(
        self,
        x0: ArrayLike,
        p: np.ndarray,
        lbx: np.ndarray,
        ubx: np.ndarray,
        lbg: np.ndarray,
        ubg: np.ndarray,
    ) -> SqpResult:
        """Solve from ``x0`` (clipped to the bounds) with parameters ``p``."""
        x = np.clip(np.asarray(x0, dtype=float).ravel(), lbx, ubx)
        mu = 10.0
        status = "Maximum_Iterations_Exceeded"
        f = np.nan
        for it in range(1, self.max_iter + 1):
            fa, grad, hess, g, jg = (np.asarray(v) for v in self._fgh(x, p))
            f = float(fa.ravel()[0])
            if not (np.isfinite(f) and np.all(np.isfinite(grad)) and np.all(np.isfinite(hess))):
                return SqpResult(x, False, it, "non-finite function value", f)
            grad = grad.ravel()
            g = g.ravel()
            hc = clip_eigenvalues(0.5 * (hess + hess.T), self.floor)
            res = self._qp(h=hc, g=grad, a=jg, lba=lbg - g, uba=ubg - g, lbx=lbx - x, ubx=ubx - x)
            d = np.asarray(res["x"]).ravel()
            if not np.all(np.isfinite(d)):
                return SqpResult(x, False, it, "QP failed", f)
            lam_a = np.asarray(res["lam_a"]).ravel()
            if lam_a.size:
                mu = max(mu, 2.0 * float(np.abs(lam_a).max()))
            viol = self._violation(g, lbg, ubg)
            # Stop on the QP's predicted decrease, not on the step: with R = 0 the redundant
            # direction is flat, and the step along it need not vanish at the optimum.
            predicted = -(float(grad @ d) + 0.5 * float(d @ hc @ d))
            if viol <= self.tol and (
                predicted <= self.tol * (1.0 + abs(f)) or np.abs(d).max() <= self.tol
            ):
                status = "Solve_Succeeded"
                return SqpResult(x, True, it, status, f)
            merit = f + mu * viol
            slope = float(grad @ d) - mu * viol
            alpha = 1.0
            for _ in range(30):
                xt = np.clip(x + alpha * d, lbx, ubx)
                ft, gt = (np.asarray(v).ravel() for v in self._fg(xt, p))
                mt = float(ft[0]) + mu * self._violation(gt, lbg, ubg)
                if np.isfinite(mt) and mt <= merit + 1e-4 * alpha * min(slope, 0.0):
                    break
                alpha *= 0.5
            else:
                # No decrease along d: x is stationary to the solver's precision.
                if np.abs(d).max() <= 1e3 * self.tol and viol <= self.tol:
                    return SqpResult(x, True, it, "Solve_Succeeded (no further decrease)", f)
                return SqpResult(x, False, it, "line search failed", f)
            x = xt
        return SqpResult(x, False, self.max_iter, status, f)


class ExactSqpBackend(FlatBackend):
    """``exact-sqp``: `SqpSolver` on the flat SX NLP of `NmpcNlp.flat` (dynamics inlined)."""

    def _build(self, nlp: NmpcNlp) -> None:
        self._bounds = (nlp.lbx, nlp.ubx, nlp.lbg, nlp.ubg)
        self.solver = SqpSolver(
            self.nlp["f"],
            self.nlp["g"],
            self.nlp["x"],
            self.nlp["p"],
            max_iter=nlp.config.max_iter,
            tol=nlp.config.tol,
        )

    def solve(self, u0: np.ndarray, p: np.ndarray) -> SqpResult:
        return self.solver.solve(u0, p, *self._bounds)
