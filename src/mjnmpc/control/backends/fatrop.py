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

import casadi as ca
import numpy as np

from mjnmpc.control.backends.base import SqpResult
from mjnmpc.control.problem import NmpcNlp, eq11_stage, speed_stage, split_parameters

__all__ = ["FatropBackend", "available"]


def available() -> bool:
    """Whether this CasADi has the fatrop plugin."""
    try:
        return bool(ca.has_nlpsol("fatrop"))
    except Exception:  # pragma: no cover - very old CasADi
        return False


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
        model = nlp.model
        Np, Nc, nq, nx = cfg.Np, cfg.Nc, nlp.nq, nlp.nx
        n_obs = nlp.n_obstacles
        no = max(n_obs, 1)
        step = model.step_fn(cfg.predictor, cfg.period, cfg.substeps)
        P = ca.SX.sym("p", nlp.n_p)
        part = split_parameters(P, nlp.sizes)
        x0p = part["x0"]
        ref = ca.reshape(part["ref"], 3, Np)
        obs_c = ca.reshape(part["obs_c"], 3, no * Np)
        obs_r, w_q, w_r = part["obs_r"], part["Q"], part["R"]
        floor = part.get("floor")
        ncl = len(model.capsule_radii) * n_obs if nlp.with_clearance else 0  # clearance rows

        ctrl_lo = np.asarray(nlp.lbx[:nq], float)
        ctrl_hi = np.asarray(nlp.ubx[:nq], float)
        ns = nx + nq  # stage state s_k = (x_k, v_k), v_k = u_{k-1}: the last move
        S = [ca.SX.sym(f"s_{k}", ns) for k in range(Np + 1)]
        Uk = [ca.SX.sym(f"u_{k}", nq) for k in range(Np)]
        w, lbw, ubw, g, lbg, ubg, eq = [], [], [], [], [], [], []
        nx_l, nu_l, ng_l = [], [], []
        cost = 0
        self._u_index, self._x0_index, off = [], 0, 0
        for k in range(Np + 1):
            xk, vk = S[k][:nx], S[k][nx:]
            w.append(S[k])
            if k == 0:  # x_0 = the measured state, v_0 = 0: bounds set at each solve
                lbw += [0.0] * ns
                ubw += [0.0] * ns
            else:  # Eq. (14) on the joint speeds of x_k
                blk = (k - 1) * (nq + ncl)
                lbw += [-np.inf] * nq + list(nlp.lbg[blk : blk + nq]) + [-np.inf] * nq
                ubw += [np.inf] * nq + list(nlp.ubg[blk : blk + nq]) + [np.inf] * nq
            off += ns
            nx_l.append(ns)
            if k < Np:
                w.append(Uk[k])
                lbw += list(ctrl_lo)  # Eq. (13)
                ubw += list(ctrl_hi)
                if k < Nc:
                    self._u_index.append(off)
                off += nq
            nu_l.append(nq if k < Np else 0)
            if k < Np:  # gap closing: s_{k+1} = (F(x_k, u_k), u_k)
                g.append(S[k + 1] - ca.vertcat(step(xk, Uk[k]), Uk[k]))
                lbg += [0.0] * ns
                ubg += [0.0] * ns
                eq += [True] * ns
            n_path = 0
            if Nc <= k < Np:  # Eq. (9): moves after Nc held, u_k = v_k (stage-local)
                g.append(Uk[k] - vk)
                lbg += [0.0] * nq
                ubg += [0.0] * nq
                eq += [True] * nq
                n_path += nq
            if k > 0:
                j = k - 1  # prediction step j + 1 of Eq. (11)
                lj, ds = eq11_stage(
                    model,
                    cfg,
                    xk[:nq],
                    ref[:, j],
                    [obs_c[:, j * no + i] for i in range(n_obs)],
                    [obs_r[i] for i in range(n_obs)],
                    w_q[j],
                    w_r[j],
                )
                cost = cost + lj
                ls = speed_stage(cfg, xk[nq:])
                if ls is not None:
                    cost = cost + ls
                if ncl:
                    d = ca.vertcat(*ds)
                    base = j * (nq + ncl) + nq
                    g.append(d - floor[j] if floor is not None else d)
                    lbg += list(nlp.lbg[base : base + ncl])
                    ubg += list(nlp.ubg[base : base + ncl])
                    eq += [False] * ncl
                    n_path += ncl
            ng_l.append(n_path)
        self._nw = off
        self._bounds = dict(
            lbx=np.array(lbw), ubx=np.array(ubw), lbg=np.array(lbg), ubg=np.array(ubg)
        )
        prob = {"x": ca.vertcat(*w), "p": P, "f": cost, "g": ca.vertcat(*g)}
        opts = {
            "structure_detection": "manual",
            "N": Np,
            "nx": nx_l,
            "nu": nu_l,
            "ng": ng_l,
            "equality": eq,
            "expand": True,
            "print_time": False,
            "fatrop": {"print_level": 0},
        }
        if tol is not None:
            opts["fatrop"]["tol"] = float(tol)
        if max_iter is not None:
            opts["fatrop"]["max_iter"] = int(max_iter)
        self.solver = ca.nlpsol("nmpc_fatrop", "fatrop", prob, opts)
        # the warm start: the moves' rollout -> all of w
        U = ca.SX.sym("u", nq * Nc)
        x, v, parts = x0p, ca.DM.zeros(nq), []
        for k in range(Np + 1):
            parts.append(ca.vertcat(x, v))
            if k < Np:
                uk = U[nq * min(k, Nc - 1) : nq * min(k, Nc - 1) + nq]
                parts.append(uk)
                x, v = step(x, uk), uk
        self._rollout = ca.Function("rollout", [U, P], [ca.vertcat(*parts)])
        self._flat, self._predict = nlp.flat()
        self.build_time = time.perf_counter() - t0

    def solve(self, u0, p) -> SqpResult:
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

    def trajectory(self, u, p):
        """Predicted states (Np+1, 2 nq), clearance per step and cost for moves ``u``."""
        states, clear, cost = self._predict(np.asarray(u, dtype=float).ravel(), p)
        return np.asarray(states), np.asarray(clear).ravel(), float(cost)
