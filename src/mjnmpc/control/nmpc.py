"""NMPC for path tracking and obstacle avoidance (Sections III-IV, Eqs. 8-14).

The problem is built once per shape (horizons, predictor, number of obstacles); everything
that changes between samples -- initial state, reference points, obstacle centres, the weights
Q_j and R_j -- is a parameter. Condensed single shooting: the decision variables are the Nc
voltage moves; moves after Nc are held (Eq. 9).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, fields, replace

import casadi as ca
import numpy as np

from mjnmpc.control.base import Controller, Task
from mjnmpc.control.sqp import SqpSolver
from mjnmpc.errors import ConfigError, SolverError, unknown_key
from mjnmpc.model import PREDICTORS, ArmModel
from mjnmpc.model.distance import capsule_sphere_distance, soft_min
from mjnmpc.types import ControlInfo, Measurement

__all__ = ["NmpcConfig", "NmpcProblem", "NmpcSolution", "NmpcController", "SOLVERS",
           "eq11_stage"]

SOLVERS = ("sqp", "exact-sqp", "ipopt")


def eq11_stage(model: ArmModel, cfg: "NmpcConfig", q, ref, centres, radii, wq, wr):
    """Eq. (11) at one prediction step, as SX: the cost and the link-obstacle pair distances.

    The one definition both formulations use (the flat NLP here, the condensed stages of
    `mjnmpc.control.condensed`), so they are the same NLP. D_p is smoothed at 0 (``Dp_smoothing``),
    D_o is a soft minimum over the pairs (``Do_sharpness``); ``centres``/``radii`` list the
    obstacles (none: no obstacle term).
    """
    dp_lo, dp_hi = cfg.Dp_range
    do_lo, do_hi = cfg.Do_range
    delta = cfg.Dp_smoothing
    pts = model.points_fn(q)
    e = pts[:, 3] - ref
    d_p = ca.sqrt(ca.dot(e, e) + delta**2) - delta
    # Eq. (11), tracking term
    cost = wq * (ca.exp(d_p) - math.exp(dp_lo)) / (math.exp(dp_hi) - math.exp(dp_lo))
    ds = [capsule_sphere_distance(pts[:, k], pts[:, k + 1], model.arm.capsule_radius, c, r)
          for c, r in zip(centres, radii) for k in range(3)]
    if ds:
        # Eq. (11), obstacle term
        d_o = soft_min(ds, cfg.Do_sharpness)
        cost = cost + wr * (ca.exp(-d_o) - math.exp(-do_hi)) / (math.exp(-do_lo) - math.exp(-do_hi))
    return cost, ds


@dataclass(frozen=True)
class NmpcConfig:
    """NMPC settings (the scenario's ``[controller]`` table).

    Attributes:
        period: Sampling period T [s] (paper: 0.5).
        Np: Prediction horizon [samples] (paper: 5).
        Nc: Control horizon [samples], 1 <= Nc <= Np (paper: 1).
        Q: Tracking weight of Eq. (11) (paper: 10).
        R: Obstacle weight of Eq. (11) (paper: 0.8, or 1.3 with an obstacle on the path).
        Dp_range: [D_p,min, D_p,max] of Eq. (11) [m] (paper: [0, 2.4]).
        Do_range: [D_o,min, D_o,max] of Eq. (11) [m] (paper: [0, 1.2]).
        max_joint_speed_deg: Eq. (14) bound [deg/s] (paper: 400).
        predictor: ``"rk4"`` (theta, theta_dot) or ``"eq12"`` (the paper's theta-only Eq. 12).
        substeps: RK4 steps per period.
        Dp_smoothing: delta of D_p = sqrt(|e|^2 + delta^2) - delta, which removes the kink of
            |e| at 0 that a Newton-type solver cannot handle [m].
        Do_sharpness: k of the soft minimum over link-obstacle pairs [1/m]; the soft minimum
            is a lower bound of the true minimum, within ln(pairs)/k.
        min_clearance: Optional hard constraint: every link-obstacle distance >= this [m].
        solver: ``"sqp"`` (the fast condensed SQP of `mjnmpc.control.condensed`, compiled), ``"exact-sqp"`` (exact-Hessian SQP on the flat SX NLP, eigenvalue-
            clipped) or ``"ipopt"`` (CasADi + IPOPT, exact Hessian: the baseline).
        codegen: Compile the ``sqp`` solver's functions to C (cached); False runs them in
            CasADi's virtual machine.
        max_iter: Solver iteration limit.
        tol: Solver tolerance. For the SQPs: stop when the QP's predicted decrease is below
            tol (1 + |f|) -- 1e-6 is a voltage step of about a millivolt here. For IPOPT: its
            ``tol`` (IPOPT's default is 1e-8; the benchmark's baseline uses IPOPT's defaults).
        time_budget: Optional wall-time limit per solve [s]; past it the solve counts as
            failed and the fallback is applied.
        rti: Real-time iteration (``sqp`` only): at most ``max_iter`` SQP iterations a sample
            (``max_iter = 1`` is the classic scheme), and when that limit is reached the last
            iterate is applied if it satisfies the constraints (violation <= tol) instead of
            counting as a failure. The plan is then not converged; the next sample's iterations
            continue from it (the warm start).
    """

    period: float = 0.5
    Np: int = 5
    Nc: int = 1
    Q: float = 10.0
    R: float = 0.8
    Dp_range: tuple[float, float] = (0.0, 2.4)
    Do_range: tuple[float, float] = (0.0, 1.2)
    max_joint_speed_deg: float = 400.0
    predictor: str = "rk4"
    substeps: int = 1
    Dp_smoothing: float = 2e-3
    Do_sharpness: float = 100.0
    min_clearance: float | None = None
    solver: str = "sqp"
    codegen: bool = True
    max_iter: int = 50
    tol: float = 1e-6
    time_budget: float | None = None
    rti: bool = False

    def __post_init__(self) -> None:
        def num(name, lo=None, strict=True, integer=False):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                raise ConfigError(f"controller.{name}", v, "a number")
            if integer and (not float(v).is_integer()):
                raise ConfigError(f"controller.{name}", v, "an integer")
            if not math.isfinite(v):
                raise ConfigError(f"controller.{name}", v, "a finite number")
            if lo is not None and (v <= lo if strict else v < lo):
                raise ConfigError(f"controller.{name}", v, f"a number {'>' if strict else '>='} {lo}")
            object.__setattr__(self, name, int(v) if integer else float(v))

        num("period", 0)
        num("Np", 0, integer=True)
        num("Nc", 0, integer=True)
        num("Q", 0, strict=False)
        num("R", 0, strict=False)
        num("max_joint_speed_deg", 0)
        num("substeps", 0, integer=True)
        num("Dp_smoothing", 0)
        num("Do_sharpness", 0)
        num("max_iter", 0, integer=True)
        num("tol", 0)
        if self.Nc > self.Np:
            raise ConfigError("controller.Nc", self.Nc, f"an integer <= Np = {self.Np}")
        for name in ("Dp_range", "Do_range"):
            v = getattr(self, name)
            try:
                lo, hi = (float(x) for x in v)
            except (TypeError, ValueError):
                raise ConfigError(f"controller.{name}", v, "[min, max] in metres") from None
            if not (math.isfinite(lo) and math.isfinite(hi) and 0 <= lo < hi):
                raise ConfigError(f"controller.{name}", v, "[min, max] with 0 <= min < max [m]")
            object.__setattr__(self, name, (lo, hi))
        if self.predictor not in PREDICTORS:
            raise ConfigError("controller.predictor", self.predictor, f"one of {list(PREDICTORS)}")
        if self.solver not in SOLVERS:
            raise ConfigError("controller.solver", self.solver, f"one of {list(SOLVERS)}")
        if not isinstance(self.codegen, bool):
            raise ConfigError("controller.codegen", self.codegen, "true or false")
        if self.min_clearance is not None:
            num("min_clearance", 0, strict=False)
        if self.time_budget is not None:
            num("time_budget", 0)
        if not isinstance(self.rti, bool):
            raise ConfigError("controller.rti", self.rti, "true or false")
        if self.rti and self.solver != "sqp":
            raise ConfigError("controller.rti", self.rti, 'false unless controller.solver = "sqp"')

    @classmethod
    def from_settings(cls, settings: dict, *, ignore=("kind",)) -> "NmpcConfig":
        """Build from a ``[controller]`` table; unknown keys name the nearest valid one."""
        valid = {f.name for f in fields(cls)}
        kw = {}
        for k, v in settings.items():
            if k in ignore:
                continue
            if k not in valid:
                raise unknown_key("controller", k, valid | set(ignore))
            kw[k] = tuple(v) if isinstance(v, list) else v
        return cls(**kw)


@dataclass
class NmpcSolution:
    """Result of one solve (after pink/qpsolvers' ``Solution``).

    Attributes:
        u: (Nc, 4) voltage moves [V].
        found: Whether the solver reports success.
        solve_time: Wall time [s].
        iterations: Solver iterations.
        status: Solver status text.
        cost: Objective value.
        states: (Np+1, 8) predicted states, the first being x0.
        clearance: (Np,) predicted minimum link-obstacle distance [m] (inf without obstacles).
        extras: Anything else.
    """

    u: np.ndarray
    found: bool
    solve_time: float
    iterations: int
    status: str
    cost: float
    states: np.ndarray
    clearance: np.ndarray
    extras: dict = field(default_factory=dict)


class NmpcProblem:
    """The NLP of Eqs. (8)-(14) for one problem shape, with its solver.

    Args:
        model: The planner's analytic model.
        config: NMPC settings.
        n_obstacles: Number of sphere obstacles (their data are parameters).
        solver: Override ``config.solver``.
    """

    def __init__(self, model: ArmModel, config: NmpcConfig, n_obstacles: int,
                 solver: str | None = None) -> None:
        self.model = model
        self.config = config
        self.n_obstacles = int(n_obstacles)
        self.solver_name = solver or config.solver
        if self.solver_name not in SOLVERS:
            raise ConfigError("controller.solver", self.solver_name, f"one of {list(SOLVERS)}")
        t0 = time.perf_counter()
        self._build()
        self.build_time = time.perf_counter() - t0

    # -- the NLP ----------------------------------------------------------------------------
    def _build(self) -> None:
        cfg, arm = self.config, self.model.arm
        Np, Nc, n_obs = cfg.Np, cfg.Nc, self.n_obstacles
        wmax = math.radians(cfg.max_joint_speed_deg)
        lbg, ubg = [], []
        for _ in range(Np):
            lbg += [-wmax] * 4  # Eq. (14)
            ubg += [wmax] * 4
            if cfg.min_clearance is not None and n_obs:
                lbg += [cfg.min_clearance] * (3 * n_obs)
                ubg += [ca.inf] * (3 * n_obs)
        self._lbg = np.array(lbg, dtype=float)
        self._ubg = np.array(ubg, dtype=float)
        vmax = np.asarray(arm.motor.V_max)
        self._lbx = np.tile(-vmax, Nc)
        self._ubx = np.tile(vmax, Nc)
        self._p_sizes = dict(x0=8, ref=3 * Np, obs_c=3 * max(n_obs, 1) * Np, obs_r=max(n_obs, 1),
                             Q=Np, R=Np)
        if self.solver_name == "sqp":
            from mjnmpc.control.condensed import CondensedSqp

            self.solver = CondensedSqp(self.model, cfg, n_obs, self._lbx, self._ubx, self._lbg,
                                       self._ubg, compile=cfg.codegen,
                                       max_iter=cfg.max_iter, tol=cfg.tol, rti=cfg.rti)
            self.nlp = None
        else:
            self._build_flat()

    def _build_flat(self) -> None:
        """The NLP as one SX expression (dynamics inlined): IPOPT's and exact-sqp's input."""
        cfg, am = self.config, self.model
        Np, Nc, n_obs = cfg.Np, cfg.Nc, self.n_obstacles
        u = ca.SX.sym("u", 4, Nc)
        x0 = ca.SX.sym("x0", 8)
        ref = ca.SX.sym("ref", 3, Np)
        obs_c = ca.SX.sym("obs_c", 3, max(n_obs, 1) * Np)  # obstacle centres at k+1..k+Np
        obs_r = ca.SX.sym("obs_r", max(n_obs, 1))
        w_q = ca.SX.sym("Q", Np)
        w_r = ca.SX.sym("R", Np)
        step = am.step_fn(cfg.predictor, cfg.period, cfg.substeps)
        cost = 0
        g, states, clearances = [], [x0], []
        x = x0
        for j in range(Np):
            x = step(x, u[:, min(j, Nc - 1)])
            states.append(x)
            lj, ds = eq11_stage(am, cfg, x[:4], ref[:, j],
                                [obs_c[:, j * n_obs + i] for i in range(n_obs)],
                                [obs_r[i] for i in range(n_obs)], w_q[j], w_r[j])
            cost = cost + lj
            g.append(x[4:])  # Eq. (14)
            if n_obs:
                clearances.append(ca.mmin(ca.vertcat(*ds)))
                if cfg.min_clearance is not None:  # same order as the bounds of _build
                    g.append(ca.vertcat(*ds))
        p = ca.vertcat(x0, ca.vec(ref), ca.vec(obs_c), obs_r, w_q, w_r)
        nlp = {"x": ca.vec(u), "p": p, "f": cost, "g": ca.vertcat(*g)}
        self._predict = ca.Function(
            "predict", [ca.vec(u), p],
            [ca.horzcat(*states).T, ca.vertcat(*clearances) if clearances else ca.DM.zeros(0, 1),
             cost])
        self.nlp = nlp
        if self.solver_name == "ipopt":
            # The baseline: CasADi + IPOPT with default options and the exact Hessian.
            opts = {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes",
                    "ipopt.max_iter": cfg.max_iter, "ipopt.tol": cfg.tol}
            self.solver = ca.nlpsol("nmpc_ipopt", "ipopt", nlp, opts)
        else:
            self.solver = SqpSolver(cost, nlp["g"], nlp["x"], p, max_iter=cfg.max_iter,
                                    tol=cfg.tol)

    # -- solving ----------------------------------------------------------------------------
    def parameters(self, x0, refs, obstacle_centres, obstacle_radii, Q, R) -> np.ndarray:
        """Pack the parameter vector.

        Args:
            x0: (8,) state (theta [rad], theta_dot [rad/s]).
            refs: (Np, 3) reference points at k+1..k+Np [m].
            obstacle_centres: (Np, n_obs, 3) obstacle centres at k+1..k+Np [m].
            obstacle_radii: (n_obs,) radii [m].
            Q, R: scalars or (Np,) weights per prediction step.
        """
        Np, n = self.config.Np, self.n_obstacles
        refs = np.asarray(refs, dtype=float).reshape(Np, 3)
        if n:
            oc = np.asarray(obstacle_centres, dtype=float).reshape(Np * n, 3)
            orad = np.asarray(obstacle_radii, dtype=float).reshape(n)
        else:
            oc = np.full((Np, 3), 1e3)
            orad = np.ones(1)
        q = np.broadcast_to(np.asarray(Q, dtype=float), (Np,))
        r = np.broadcast_to(np.asarray(R, dtype=float), (Np,))
        return np.concatenate([np.asarray(x0, dtype=float).ravel(), refs.ravel(), oc.ravel(),
                               orad, q, r])

    def predict(self, u, p) -> tuple[np.ndarray, np.ndarray, float]:
        """Predicted states (Np+1, 8), clearances (Np,) and cost for moves ``u`` (Nc, 4)."""
        if self.nlp is None:
            states, clear, cost = self.solver.trajectory(u, p)
            if not self.n_obstacles:
                clear = np.full(self.config.Np, np.inf)
            return states, clear, cost
        states, clear, cost = self._predict(np.asarray(u, dtype=float).ravel(), p)
        clear = np.asarray(clear).ravel()
        if not self.n_obstacles:
            clear = np.full(self.config.Np, np.inf)
        return np.asarray(states), clear, float(cost)

    def solve(self, p: np.ndarray, u_init) -> NmpcSolution:
        """Solve from the initial guess ``u_init`` (Nc, 4) [V] with parameters ``p``."""
        u0 = np.clip(np.asarray(u_init, dtype=float).ravel(), self._lbx, self._ubx)
        t0 = time.perf_counter()
        try:
            if self.solver_name == "ipopt":
                res = self.solver(x0=u0, p=p, lbx=self._lbx, ubx=self._ubx, lbg=self._lbg,
                                  ubg=self._ubg)
                stats = self.solver.stats()
                u = np.asarray(res["x"]).ravel()
                found = bool(stats.get("success", False))
                status = str(stats.get("return_status", ""))
                iters = int(stats.get("iter_count", 0))
            else:
                r = self.solver.solve(u0, p, self._lbx, self._ubx, self._lbg, self._ubg)
                u, found, status, iters = r.x, r.success, r.status, r.iterations
        except RuntimeError as exc:  # CasADi raises on NaN in evaluation etc.
            u, found, status, iters = u0, False, f"error: {str(exc).splitlines()[0]}", 0
        elapsed = time.perf_counter() - t0
        u = u.reshape(self.config.Nc, 4)
        if not np.all(np.isfinite(u)):
            found, status = False, "non-finite solution"
            u = u0.reshape(self.config.Nc, 4)
        if self.config.time_budget is not None and elapsed > self.config.time_budget:
            found, status = False, f"time budget exceeded ({elapsed * 1e3:.1f} ms)"
        states, clear, cost = self.predict(u, p)
        return NmpcSolution(u=u, found=found, solve_time=elapsed, iterations=iters,
                            status=status, cost=cost, states=states, clearance=clear)


class NmpcController(Controller):
    """Fixed-weight NMPC (Section IV) driving the plant with motor voltages.

    Fallback when a solve fails: the previous plan shifted by one sample if it has a move left,
    else a safe hold -- gravity compensation, V = G(theta)/(K_T/(r R_a)), which lets the
    back-EMF damping bring the arm to rest.
    """

    kind = "fixed"

    def __init__(self, settings: dict | None = None, *, model: ArmModel | None = None) -> None:
        super().__init__(settings)
        self.config = NmpcConfig.from_settings(self.settings)
        self.period = self.config.period
        self._model = model
        self.problem: NmpcProblem | None = None
        self.failures = 0

    def reset(self, task: Task) -> None:
        self.task = task
        if self._model is None or self._model.arm != task.arm:
            self._model = ArmModel(task.arm)
        key = (self.config, len(task.obstacles))
        if self.problem is None or getattr(self, "_key", None) != key:
            self.problem = NmpcProblem(self._model, self.config, len(task.obstacles))
            self._key = key
        self._u_prev = np.zeros((self.config.Nc, 4))
        self._plan_age = 0
        self.failures = 0
        self.last_info = ControlInfo()

    def _problem_data(self, m: Measurement):
        cfg = self.config
        ts = m.t + cfg.period * np.arange(1, cfg.Np + 1)
        refs = self.task.reference.position_at(ts)
        obs = self.task.obstacles
        centres = np.stack([ob.centre_at(ts) for ob in obs], axis=1) if obs else None
        radii = np.array([ob.radius for ob in obs]) if obs else None
        x0 = np.concatenate([m.q, m.qd])
        return x0, refs, centres, radii

    def _warm_start(self) -> np.ndarray:
        u = self._u_prev
        return np.vstack([u[1:], u[-1:]]) if len(u) > 1 else u.copy()

    def _solve(self, m: Measurement) -> tuple[NmpcSolution, np.ndarray, np.ndarray]:
        x0, refs, centres, radii = self._problem_data(m)
        q_w, r_w = np.full(self.config.Np, self.config.Q), np.full(self.config.Np, self.config.R)
        p = self.problem.parameters(x0, refs, centres, radii, q_w, r_w)
        return self.problem.solve(p, self._warm_start()), q_w, r_w

    def compute(self, m: Measurement) -> np.ndarray:
        sol, q_w, r_w = self._solve(m)
        if sol.found:
            v = sol.u[0]
            self._u_prev = sol.u
            self._plan_age = 0
            fallback = False
        else:
            self.failures += 1
            fallback = True
            if self._plan_age + 1 < len(self._u_prev):
                self._plan_age += 1
                v = self._u_prev[self._plan_age]
            else:
                v = self.safe_hold(m)
        vmax = np.asarray(self.task.arm.motor.V_max)
        v = np.clip(np.asarray(v, dtype=float), -vmax, vmax)
        self.last_info = ControlInfo(solve_time=sol.solve_time, iterations=sol.iterations,
                                     status=sol.status, success=sol.found, fallback=fallback,
                                     Q=q_w, R=r_w,
                                     extras={"predicted_clearance": sol.clearance,
                                             "cost": sol.cost})
        return v

    def safe_hold(self, m: Measurement) -> np.ndarray:
        """Gravity-compensating voltages [V] for the measured posture."""
        g = np.asarray(self._model.gravity_fn(m.q)).ravel()
        return g / self._model.arm.motor.gain
