"""The fast NMPC solver: condensed single shooting, generalized Gauss-Newton SQP, compiled code.

The NLP is the one of `mjnmpc.control.nmpc` (Eqs. 8-14) -- same cost, same constraints, same
parameter vector -- but its derivatives are assembled from small pieces instead of one flat
expansion:

* **One period of the predictor** (RK4 of Eq. 7, or Eq. 12) with its forward sensitivities,
  a called function: for Nc = 1 the four directions d x_j / d u are propagated (``fwd``), for
  longer control horizons the step's Jacobians A_j, B_j are formed and the condensed
  sensitivity S_{j+1} = A_j S_j + B_j E_j is accumulated (``ab``).
* **One stage of Eq. (11)**: cost l_j(q_j), its gradient and a *generalized Gauss-Newton*
  Hessian J_e^T (d^2 phi_p / de^2) J_e + J_d^T (d^2 phi_o / dd^2) J_d, where e is the tip's
  error and d the link-obstacle distances. phi_p = exp(D_p) with D_p = sqrt(|e|^2+delta^2) - delta
  and phi_o = exp(-softmin(d)) are convex in e and d (exp of a convex norm; a k-norm of
  exp(-d_i)), so the Hessian is positive semi-definite by construction: no eigenvalue
  clipping, no indefinite QPs. It leaves out the curvature of the kinematics and dynamics,
  which the line search and the iteration absorb.
* Condensing, the QP (DAQP, dense: 4 Nc variables, called directly: CasADi's ``conic``
  wrapper costs 130 us a call here, DAQP itself 7 us), its active set carried to the next
  iteration, and an l1-merit backtracking line search.

Everything but the QP and the loop is generated as C, compiled once with the system's C
compiler and cached by the hash of its source (``$MJNMPC_CACHE``, else
``$XDG_CACHE_HOME/mjnmpc``, else ``~/.cache/mjnmpc``). Without a compiler the same functions
run in CasADi's virtual machine (correct, slower) and `CondensedSqp.compiled` says so.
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

from mjnmpc.control.sqp import SqpResult
from mjnmpc.model.distance import capsule_sphere_distance, soft_min

__all__ = ["CondensedSqp", "cache_dir", "CFLAGS"]

CFLAGS = ("-O1", "-shared", "-fPIC")  # -O2 compiles 40 % slower here for no measurable gain


def cache_dir() -> Path:
    """Where compiled solvers are kept."""
    if os.environ.get("MJNMPC_CACHE"):
        return Path(os.environ["MJNMPC_CACHE"])
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "mjnmpc"


def _compiler() -> str | None:
    return os.environ.get("CC") or shutil.which("gcc") or shutil.which("cc") or shutil.which("clang")


class CondensedSqp:
    """SQP on the condensed NLP of Eqs. (8)-(14); same interface as `SqpSolver.solve`.

    Args:
        model: The planner's `ArmModel`.
        config: The `NmpcConfig`.
        n_obstacles: Number of sphere obstacles.
        compile: Generate and compile C (cached); False runs the CasADi VM.
        max_iter, tol: Iteration limit; stop when the constraint violation is below ``tol``
            and the QP's predicted decrease is below ``tol * (1 + |f|)`` (or the step's
            infinity norm below ``tol`` [V]).
    """

    def __init__(self, model, config, n_obstacles: int, *, compile: bool = True,
                 max_iter: int = 50, tol: float = 1e-8) -> None:
        self.config = config
        self.n_obs = int(n_obstacles)
        self.max_iter = int(max_iter)
        self.tol = float(tol)
        self.n = 4 * config.Nc
        t0 = time.perf_counter()
        self._eval, self._fg, self._traj = self._build(model)
        self.compiled = False
        self.cache_hit = False
        self.library: Path | None = None
        if compile:
            self._compile()
        self.build_time = time.perf_counter() - t0
        self.m = int(self._eval.size1_out(3))
        self._bind()

    # -- symbolic pieces -----------------------------------------------------------------------
    def _step_functions(self, model):
        cfg = self.config
        x = ca.SX.sym("x", 8)
        v = ca.SX.sym("v", 4)
        xn = model.step_fn(cfg.predictor, cfg.period, cfg.substeps)(x, v)
        nd = self.n
        if nd <= 12:  # propagate the nd sensitivity directions through the step
            sx = ca.SX.sym("Sx", 8, nd)
            su = ca.SX.sym("Su", 4, nd)
            sn = ca.jtimes(xn, ca.vertcat(x, v), ca.vertcat(sx, su))
            return "fwd", ca.Function("nmpc_step_fwd", [x, v, sx, su], [xn, sn])
        return "ab", ca.Function("nmpc_step_ab", [x, v], [xn, ca.jacobian(xn, x), ca.jacobian(xn, v)])

    def _stage_function(self, model):
        """l_j(q), its gradient and exact Hessian in q, the pair distances and their Jacobian."""
        cfg, arm, n_obs = self.config, model.arm, self.n_obs
        q = ca.SX.sym("q", 4)
        ref = ca.SX.sym("ref", 3)
        oc = ca.SX.sym("oc", 3, max(n_obs, 1))
        orad = ca.SX.sym("orad", max(n_obs, 1))
        wq = ca.SX.sym("wq")
        wr = ca.SX.sym("wr")
        dp_lo, dp_hi = cfg.Dp_range
        do_lo, do_hi = cfg.Do_range
        delta = cfg.Dp_smoothing
        pts = model.points_fn(q)
        e = pts[:, 3] - ref
        # Eq. (11), tracking term (D_p smoothed at 0)
        cost = wq * (ca.exp(ca.sqrt(ca.dot(e, e) + delta**2) - delta) - math.exp(dp_lo)) / (
            math.exp(dp_hi) - math.exp(dp_lo))
        outs_d = [ca.SX.zeros(0, 1), ca.SX.zeros(0, 4), ca.SX(ca.inf)]
        if n_obs:
            ds = ca.vertcat(*[capsule_sphere_distance(pts[:, k], pts[:, k + 1], arm.capsule_radius,
                                                      oc[:, i], orad[i])
                              for i in range(n_obs) for k in range(3)])
            # Eq. (11), obstacle term (D_o as a soft minimum over the link-obstacle pairs)
            cost = cost + wr * (ca.exp(-soft_min(ds, cfg.Do_sharpness)) - math.exp(-do_hi)) / (
                math.exp(-do_lo) - math.exp(-do_hi))
            outs_d = [ds, ca.jacobian(ds, q), ca.mmin(ds)]
        hess, grad = ca.hessian(cost, q)
        full = ca.Function("nmpc_stage", [q, ref, oc, orad, wq, wr], [cost, grad, hess, *outs_d])
        cheap = ca.Function("nmpc_stage_cost", [q, ref, oc, orad, wq, wr],
                            [cost, outs_d[0], outs_d[2]])
        return full, cheap

    def _build(self, model):
        cfg, n_obs = self.config, self.n_obs
        Np, Nc, nd = cfg.Np, cfg.Nc, self.n
        kind, step = self._step_functions(model)
        stage, stage_cost = self._stage_function(model)
        step_plain = model.step_fn(cfg.predictor, cfg.period, cfg.substeps)
        no = max(n_obs, 1)
        n_p = 8 + 3 * Np + 3 * no * Np + no + 2 * Np
        U = ca.MX.sym("u", nd)
        P = ca.MX.sym("p", n_p)
        x0 = P[:8]
        ref = ca.reshape(P[8:8 + 3 * Np], 3, Np)
        o = 8 + 3 * Np
        obs_c = ca.reshape(P[o:o + 3 * no * Np], 3, no * Np)
        o += 3 * no * Np
        obs_r = P[o:o + no]
        o += no
        w_q, w_r = P[o:o + Np], P[o + Np:o + 2 * Np]

        def stage_at(j, q, fn=stage):
            return fn(q, ref[:, j], obs_c[:, j * no:(j + 1) * no], obs_r, w_q[j], w_r[j])

        # with sensitivities: f, grad, g, dg/du, and per stage S_q,j = dq_j/du and d2 l_j/dq2
        x, S = x0, ca.MX(8, nd)  # structurally zero: causality keeps S_j's later columns empty
        f, grad, g, jg, sqs, hqs = 0, ca.MX.zeros(nd, 1), [], [], [], []
        with_clear = cfg.min_clearance is not None and n_obs > 0
        for j in range(Np):
            c = min(j, Nc - 1)
            uj = U[4 * c:4 * c + 4]
            E = ca.DM(ca.Sparsity.triplet(4, nd, list(range(4)), list(range(4 * c, 4 * c + 4))), 1.0)
            if kind == "fwd":
                x, S = step(x, uj, S, E)
            else:
                x, A, B = step(x, uj)
                S = A @ S + B @ E
            lj, gq, hq, dj, jdj, _ = stage_at(j, x[:4])
            sq = S[:4, :]
            f = f + lj
            grad = grad + sq.T @ gq
            sqs.append(ca.densify(sq))
            hqs.append(hq)
            g.append(x[4:])  # Eq. (14)
            jg.append(S[4:, :])
            if with_clear:
                g.append(dj)
                jg.append(jdj @ sq)
        g, jg = ca.vertcat(*g), ca.vertcat(*jg)
        ev = ca.Function("nmpc_eval", [U, P], [f, grad, g, jg, ca.vertcat(*sqs), ca.horzcat(*hqs)])

        # without: f, g (line search) and the trajectory (prediction, clearance)
        x, f, g2, xs, clear = x0, 0, [], [x0], []
        for j in range(Np):
            c = min(j, Nc - 1)
            x = step_plain(x, U[4 * c:4 * c + 4])
            xs.append(x)
            lj, dj, cl = stage_at(j, x[:4], stage_cost)
            f = f + lj
            g2.append(x[4:])
            if with_clear:
                g2.append(dj)
            clear.append(cl)
        fg = ca.Function("nmpc_fg", [U, P], [f, ca.vertcat(*g2)])
        traj = ca.Function("nmpc_traj", [U, P], [ca.horzcat(*xs).T, ca.vertcat(*clear), f])
        return ev, fg, traj

    # -- code generation -----------------------------------------------------------------------
    def _compile(self) -> None:
        cc = _compiler()
        if cc is None:
            warnings.warn("no C compiler found: the NMPC runs in CasADi's virtual machine (slow)",
                          RuntimeWarning, stacklevel=3)
            return
        with tempfile.TemporaryDirectory() as tmp:
            cg = ca.CodeGenerator("nmpc_solver.c", {"with_header": False})
            for fn in (self._eval, self._fg, self._traj):
                cg.add(fn)
            cg.generate(tmp + os.sep)
            src = Path(tmp, "nmpc_solver.c").read_bytes()
            key = hashlib.sha256(src + " ".join(CFLAGS).encode() + ca.__version__.encode()).hexdigest()[:20]
            lib = cache_dir() / f"nmpc_{key}.so"
            if lib.is_file():
                self.cache_hit = True
            else:
                lib.parent.mkdir(parents=True, exist_ok=True)
                out = Path(tmp, "lib.so")
                p = subprocess.run([cc, *CFLAGS, "-o", str(out), str(Path(tmp, "nmpc_solver.c")), "-lm"],
                                   capture_output=True, text=True)
                if p.returncode != 0:
                    first = (p.stderr.strip().splitlines() or ["?"])[0]
                    warnings.warn(f"compiling the NMPC failed ({first}); running in CasADi's VM",
                                  RuntimeWarning, stacklevel=3)
                    return
                # another process may be compiling the same key: rename is atomic
                fd, part = tempfile.mkstemp(dir=lib.parent, suffix=".so.part")
                os.close(fd)
                shutil.copyfile(out, part)
                os.replace(part, lib)
        self._eval = ca.external("nmpc_eval", str(lib))
        self._fg = ca.external("nmpc_fg", str(lib))
        self._traj = ca.external("nmpc_traj", str(lib))
        self.compiled = True
        self.library = lib

    # -- evaluation ----------------------------------------------------------------------------
    def _bind(self) -> None:
        """Zero-copy calls: CasADi's function buffers read and write these numpy arrays."""
        self._calls = {}
        for name, fn in (("eval", self._eval), ("fg", self._fg), ("traj", self._traj)):
            buf, trigger = fn.buffer()
            ins = [np.zeros(fn.numel_in(i)) for i in range(fn.n_in())]
            outs = [np.zeros(fn.numel_out(i)) for i in range(fn.n_out())]
            for i, a in enumerate(ins):
                buf.set_arg(i, memoryview(a))
            for i, a in enumerate(outs):
                buf.set_res(i, memoryview(a))
            self._calls[name] = (buf, trigger, ins, outs)

    def _call(self, name, u, p):
        buf, trigger, ins, outs = self._calls[name]
        ins[0][:] = u
        ins[1][:] = p
        trigger()
        return outs

    def trajectory(self, u, p) -> tuple[np.ndarray, np.ndarray, float]:
        """Predicted states (Np+1, 8), minimum clearance per step (Np,) and cost."""
        xs, cl, f = self._call("traj", np.asarray(u, float).ravel(), p)
        return xs.reshape(8, -1).T.copy(), cl.copy(), float(f[0])

    def _hessian(self, sq, hq) -> np.ndarray:
        """sum_j S_q,j^T [d2 l_j/dq2]_+ S_q,j: each stage Hessian projected onto the PSD cone
        (eigenvalues clipped at 0), then condensed."""
        Np, n = self.config.Np, self.n
        s = sq.reshape(n, 4 * Np).T.reshape(Np, 4, n)
        h = hq.reshape(4 * Np, 4).reshape(Np, 4, 4)  # symmetric blocks: layout-free
        lam, vec = np.linalg.eigh(h)
        hc = (vec * np.maximum(lam, 0.0)[:, None, :]) @ vec.transpose(0, 2, 1)
        return s.reshape(4 * Np, n).T @ (hc @ s).reshape(4 * Np, n)

    @staticmethod
    def _violation(g, lbg, ubg) -> float:
        return float(np.sum(np.maximum(0, g - ubg)) + np.sum(np.maximum(0, lbg - g)))

    def solve(self, x0, p, lbx, ubx, lbg, ubg) -> SqpResult:
        """min f(u; p) s.t. lbx <= u <= ubx, lbg <= g(u; p) <= ubg, from ``x0``."""
        import daqp

        n, m = self.n, self.m
        u = np.clip(np.asarray(x0, dtype=float).ravel(), lbx, ubx)
        p = np.asarray(p, dtype=float).ravel()
        mu = 10.0
        f = np.nan
        sense = np.zeros(n + m, dtype=np.int32)
        for it in range(1, self.max_iter + 1):
            fo, grad, g, jg, sq, hq = self._call("eval", u, p)
            f = float(fo[0])
            if not (math.isfinite(f) and np.all(np.isfinite(grad)) and np.all(np.isfinite(hq))):
                return SqpResult(u, False, it, "non-finite function value", f)
            a = jg.reshape(n, m).T  # CasADi is column-major
            hess = self._hessian(sq, hq)
            hreg = hess + (1e-9 * max(float(np.trace(hess)) / n, 1e-12) + 1e-12) * np.eye(n)
            bu = np.concatenate([ubx - u, ubg - g])
            bl = np.concatenate([lbx - u, lbg - g])
            d, _, flag, info = daqp.solve(hreg, grad, np.ascontiguousarray(a), bu, bl, sense)
            if flag < 1 or not np.all(np.isfinite(d)):
                return SqpResult(u, False, it, f"QP failed (DAQP exit flag {flag})", f)
            lam = info["lam"]
            sense = (lam != 0).astype(np.int32)  # warm-start the next QP's active set
            if m:
                mu = max(mu, 2.0 * float(np.abs(lam[n:]).max()))
            viol = self._violation(g, lbg, ubg)
            # Stop on the QP's predicted decrease, not on the step: with R = 0 the redundant
            # direction is flat, and the step along it need not vanish at the optimum.
            predicted = -(float(grad @ d) + 0.5 * float(d @ hess @ d))
            if viol <= self.tol and (predicted <= self.tol * (1.0 + abs(f))
                                     or np.abs(d).max() <= self.tol):
                return SqpResult(u, True, it, "Solve_Succeeded", f)
            merit = f + mu * viol
            slope = float(grad @ d) - mu * viol
            alpha = 1.0
            for _ in range(30):
                ut = np.clip(u + alpha * d, lbx, ubx)
                ft, gt = self._call("fg", ut, p)
                mt = float(ft[0]) + mu * self._violation(gt, lbg, ubg)
                if math.isfinite(mt) and mt <= merit + 1e-4 * alpha * min(slope, 0.0):
                    break
                alpha *= 0.5
            else:
                if np.abs(d).max() <= 1e3 * self.tol and viol <= self.tol:
                    return SqpResult(u, True, it, "Solve_Succeeded (no further decrease)", f)
                return SqpResult(u, False, it, "line search failed", f)
            u = ut
        return SqpResult(u, False, self.max_iter, "Maximum_Iterations_Exceeded", f)
