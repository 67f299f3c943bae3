"""The ``fatrop`` backend: CasADi + fatrop on the multiple-shooting form of the same NLP (a second
baseline, structure-exploiting).

The NLP is `mjnmpc.control.problem`'s -- the same stage cost (`eq11_stage`, `speed_stage`), the
same predictor (``model.step_fn``), the same bounds (`NmpcNlp` lbx/ubx/lbg/ubg) and the same
parameter vector (`NmpcNlp.parameters`, split by `NmpcNlp.sizes`) -- but the predicted states are
decision variables and the dynamics equality constraints, ordered stage by stage as fatrop's
structure detection wants them (CasADi's ``structure_detection = "auto"``, with the
``equality`` flags marking the gap-closing and initial-state constraints):

    w = [s_0, u_0, s_1, u_1, ..., s_{Nc-1}, u_{Nc-1}, s_Nc, ..., s_Np]

s_0 = x_0 (the measured state, fixed by an equality to the parameter); s_j = (x_j, v_j) for
j >= 1, where v_j carries the last move: x_{j+1} = F(x_j, u_j), v_{j+1} = u_j while j < Nc,
and x_{j+1} = F(x_j, v_j), v_{j+1} = v_j after -- the move blocking of Eq. (9) (moves after Nc
held) without a constraint that couples two stages' controls. Eq. (13) bounds the u_j, Eq. (14)
the joint speeds in s_j, the optional hard clearance is a path inequality of stage j.

The warm start is the other backends' (the Nc moves): the states are initialised by a rollout
of those moves. fatrop's own options are its defaults but ``tol`` and ``max_iter`` (as for
IPOPT, the benchmark passes 1e-8 and 3000).
"""

from __future__ import annotations

import time
from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike

from mjnmpc.control.backends.base import SqpResult
from mjnmpc.control.problem import (
    Expr,
    Horizon,
    NmpcNlp,
    split_parameters,
)

__all__ = ["FatropBackend", "MultipleShooting", "available"]


def available() -> bool:
    """Whether this CasADi has the fatrop plugin."""
    try:
        return bool(ca.has_nlpsol("fatrop"))
    except Exception:  # pragma: no cover - very old CasADi
        return False


class MultipleShooting:
    """The multiple-shooting NLP of the module docstring for ``nlp``, built stage by stage in
    the order fatrop's structure wants: per stage k the state s_k and move u_k (``w``, with
    their bounds), then the gap-closing and move-blocking equalities and stage k's path
    constraints (``g``), with the sizes per stage (``nx``, ``nu``, ``ng``) and the
    ``equality`` flags.

    Args:
        nlp: The problem (bounds, parameter layout, model).
        step: One period of the predictor, ``(x, u) -> x_next`` (``model.step_fn``).
        P: The parameter vector (SX), laid out as `NmpcNlp.parameters`.
    """

    def __init__(self, nlp: NmpcNlp, step: ca.Function, P: Expr) -> None:
        cfg = nlp.config
        self.nlp, self.step = nlp, step
        self.Np, self.Nc, self.nq, self.nx = cfg.Np, cfg.Nc, nlp.nq, nlp.nx
        n_obs = nlp.n_obstacles
        self.horizon = Horizon(nlp, split_parameters(P, nlp.sizes))
        # clearance rows per stage
        self.ncl = len(nlp.model.capsule_radii) * n_obs if nlp.with_clearance else 0
        self.ns = ns = (
            self.nx + self.nq
        )  # stage state s_k = (x_k, v_k), v_k = u_{k-1}: the last move
        self.S = [ca.SX.sym(f"s_{k}", ns) for k in range(self.Np + 1)]
        self.U = [ca.SX.sym(f"u_{k}", self.nq) for k in range(self.Np)]
        self.w: list[Expr] = []
        self.lbw: list[float] = []
        self.ubw: list[float] = []
        self.g: list[Expr] = []
        self.lbg: list[float] = []
        self.ubg: list[float] = []
        self.eq: list[bool] = []
        self.nx_l: list[int] = []
        self.nu_l: list[int] = []
        self.ng_l: list[int] = []
        self.cost: Expr = 0
        self.u_index: list[int] = []  # where each of the Nc moves starts in w
        self.nw = 0  # the length of w
        for k in range(self.Np + 1):
            self._variables(k)
            self.ng_l.append(self._dynamics(k) + self._stage(k))

    def _variables(self, k: int) -> None:
        """s_k (x_0 fixed at each solve; Eq. 14 on the joint speeds after) and u_k (Eq. 13)."""
        nq, ns, nlp = self.nq, self.ns, self.nlp
        self.w.append(self.S[k])
        if k == 0:  # x_0 = the measured state, v_0 = 0: bounds set at each solve
            self.lbw += [0.0] * ns
            self.ubw += [0.0] * ns
        else:  # Eq. (14) on the joint speeds of x_k
            blk = (k - 1) * (nq + self.ncl)
            self.lbw += [-np.inf] * nq + list(nlp.lbg[blk : blk + nq]) + [-np.inf] * nq
            self.ubw += [np.inf] * nq + list(nlp.ubg[blk : blk + nq]) + [np.inf] * nq
        self.nw += ns
        self.nx_l.append(ns)
        if k < self.Np:
            self.w.append(self.U[k])
            self.lbw += list(np.asarray(nlp.lbx[:nq], float))  # Eq. (13)
            self.ubw += list(np.asarray(nlp.ubx[:nq], float))
            if k < self.Nc:
                self.u_index.append(self.nw)
            self.nw += nq
        self.nu_l.append(nq if k < self.Np else 0)

    def _dynamics(self, k: int) -> int:
        """Stage k's equalities: the gap closing s_{k+1} = (F(x_k, u_k), u_k), and for
        k >= Nc the move blocking of Eq. (9) (moves after Nc held, u_k = v_k, stage-local).
        Returns the number of the stage's path constraints among them."""
        nq, nx, ns = self.nq, self.nx, self.ns
        xk, vk = self.S[k][:nx], self.S[k][nx:]
        if k < self.Np:  # gap closing: s_{k+1} = (F(x_k, u_k), u_k)
            self.g.append(self.S[k + 1] - ca.vertcat(self.step(xk, self.U[k]), self.U[k]))
            self.lbg += [0.0] * ns
            self.ubg += [0.0] * ns
            self.eq += [True] * ns
        if self.Nc <= k < self.Np:  # Eq. (9): moves after Nc held, u_k = v_k (stage-local)
            self.g.append(self.U[k] - vk)
            self.lbg += [0.0] * nq
            self.ubg += [0.0] * nq
            self.eq += [True] * nq
            return nq
        return 0

    def _stage(self, k: int) -> int:
        """Prediction step j = k - 1 of Eq. (11) on s_k (k >= 1): its cost, and the hard
        clearance rows as path inequalities. Returns the number of those rows."""
        if k == 0:
            return 0
        nlp, nq, ncl, hz = self.nlp, self.nq, self.ncl, self.horizon
        xk = self.S[k][: self.nx]
        j = k - 1  # prediction step j + 1 of Eq. (11)
        lj, ds = hz.stage(j, xk[:nq])
        self.cost = hz.add_cost(self.cost, lj, xk)
        if not ncl:
            return 0
        base = j * (nq + ncl) + nq
        self.g.append(hz.clearance_row(j, ca.vertcat(*ds)))
        self.lbg += list(nlp.lbg[base : base + ncl])
        self.ubg += list(nlp.ubg[base : base + ncl])
        self.eq += [False] * ncl
        return ncl

    def problem(self, P: Expr) -> dict[str, Expr]:
        """The NLP for ``nlpsol``: ``{x, p, f, g}``."""
        return {"x": ca.vertcat(*self.w), "p": P, "f": self.cost, "g": ca.vertcat(*self.g)}

    def options(self, tol: float | None, max_iter: int | None) -> dict[str, Any]:
        """``nlpsol``'s options: the manual structure, fatrop's defaults but ``tol`` and
        ``max_iter``."""
        fatrop: dict[str, Any] = {"print_level": 0}
        if tol is not None:
            fatrop["tol"] = float(tol)
        if max_iter is not None:
            fatrop["max_iter"] = int(max_iter)
        return {
            "structure_detection": "manual",
            "N": self.Np,
            "nx": self.nx_l,
            "nu": self.nu_l,
            "ng": self.ng_l,
            "equality": self.eq,
            "expand": True,
            "print_time": False,
            "fatrop": fatrop,
        }


class FatropBackend:
    """CasADi's ``nlpsol("fatrop")`` on the multiple-shooting NLP (see module doc)."""

    compiled = False
    cache_hit = False

    def __init__(
        self, nlp: NmpcNlp, *, tol: float | None = None, max_iter: int | None = None
    ) -> None:
        t0 = time.perf_counter()
        self.config = cfg = nlp.config
        self.shape = nlp
        step = nlp.model.step_fn(cfg.predictor, cfg.period, cfg.substeps)
        P = ca.SX.sym("p", nlp.n_p)
        ms = MultipleShooting(nlp, step, P)
        self._u_index = ms.u_index
        self._bounds = dict(
            lbx=np.array(ms.lbw), ubx=np.array(ms.ubw), lbg=np.array(ms.lbg), ubg=np.array(ms.ubg)
        )
        opts = ms.options(tol, max_iter)
        self.solver = ca.nlpsol("nmpc_fatrop", "fatrop", ms.problem(P), opts)
        self._rollout = self._warm_start(step, ms.horizon, P)
        _, self._predict = nlp.flat()
        self.build_time = time.perf_counter() - t0

    def _warm_start(self, step: ca.Function, hz: Horizon, P: Expr) -> ca.Function:
        """``rollout(u, p) -> w``: the moves' rollout, all of w, from the other backends'
        warm start (the Nc moves)."""
        U = ca.SX.sym("u", self.shape.nq * self.config.Nc)
        parts: list[Expr] = [ca.vertcat(hz.x0, ca.DM.zeros(self.shape.nq))]  # (x_0, v_0 = 0)
        # carried: (x_j, u_{j-1}); s_j = (x_j, v_j) with v_j = u_{j-1}, the last move
        for _, (x, uj) in hz.rollout((hz.x0, None), U, lambda xu, uj, j, c: (step(xu[0], uj), uj)):
            parts += [uj, ca.vertcat(x, uj)]  # u_j, then s_{j+1}
        return ca.Function("rollout", [U, P], [ca.vertcat(*parts)])

    def solve(self, u0: ArrayLike, p: np.ndarray) -> SqpResult:
        """Solve from the moves ``u0`` (Nc nq,) with parameters ``p``; x_0 is fixed to the
        state in ``p``."""
        w0 = np.asarray(self._rollout(np.asarray(u0, float).ravel(), p)).ravel()
        b = self._bounds
        nx = self.shape.nx
        b["lbx"][:nx] = b["ubx"][:nx] = np.asarray(p, float)[:nx]  # x_0: the measured state
        res = self.solver(x0=w0, p=p, **b)
        stats = self.solver.stats()
        wopt = np.asarray(res["x"]).ravel()
        u = np.concatenate([wopt[i : i + self.shape.nq] for i in self._u_index])
        return SqpResult(
            u,
            bool(stats.get("success", False)),
            int(stats.get("iter_count", 0)),
            str(stats.get("return_status", "")),
            float(res["f"]),
        )

    def trajectory(self, u: ArrayLike, p: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
        """Predicted states (Np+1, 2 nq), clearance per step and cost for moves ``u``."""
        states, clear, cost = self._predict(np.asarray(u, dtype=float).ravel(), p)
        return np.asarray(states), np.asarray(clear).ravel(), float(cost)
