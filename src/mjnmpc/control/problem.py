"""The NMPC problem of Sections III-IV (Eqs. 8-14), defined once for every solver backend.

The decision variables are the Nc moves of the actuator commands (Eq. 9: moves after Nc are
held); everything that changes between samples -- the initial state, the reference points, the
obstacle centres and radii, the weights Q_j and R_j -- is a parameter, packed by
`NmpcNlp.parameters`. `NmpcNlp` also holds the bounds (Eq. 13 on the commands, Eq. 14 on every
predicted joint speed, the optional hard clearance) and builds the flat SX NLP that the
``exact-sqp`` and ``ipopt`` backends take; the condensed backend assembles the same NLP from the
same `eq11_stage` in pieces.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import casadi as ca
import numpy as np

from mjnmpc.errors import ConfigError, unknown_key
from mjnmpc.model.base import RobotModel
from mjnmpc.model.distance import capsule_sphere_distance, soft_min
from mjnmpc.model.predictors import PREDICTORS

__all__ = [
    "NmpcConfig",
    "NmpcNlp",
    "eq11_stage",
    "speed_stage",
    "split_parameters",
    "SOLVERS",
    "MAX_SLOTS",
    "MIN_SHARPNESS",
]

MAX_SLOTS = 64  # obstacle slots: the generated code grows with them (NmpcConfig.obstacle_slots)
# [1/m] the least Do_sharpness: an empty obstacle slot (`mjnmpc.control.slots.EMPTY_RADIUS`) then
# adds exactly zero to D_o and its derivatives; below it the soft minimum's own bias, ln(pairs)/k,
# is metres anyway
MIN_SHARPNESS = 1.0
SOLVERS = ("sqp", "exact-sqp", "ipopt")  # the backends, chosen by name (mjnmpc.control.backends)


def eq11_stage(
    model: RobotModel, cfg: NmpcConfig, q, ref, centres, radii, wq, wr, in_cost: int | None = None
):
    """Eq. (11) at one prediction step, as SX: the cost and the capsule-obstacle pair distances.

    The one definition every backend uses (the flat NLP of `NmpcNlp.flat`, the condensed stages of
    `mjnmpc.control.backends.condensed`), so they solve the same NLP. D_p is smoothed at 0 (``Dp_smoothing``),
    D_o is a soft minimum over the pairs (``Do_sharpness``); ``centres``/``radii`` list the
    obstacles (none: no obstacle term). ``in_cost``: only the first ``in_cost`` obstacles enter
    D_o, the others give their distances only (the condensed backend's stages for empty slots,
    whose terms are exactly zero: `mjnmpc.control.slots`).
    """
    dp_lo, dp_hi = cfg.Dp_range
    do_lo, do_hi = cfg.Do_range
    delta = cfg.Dp_smoothing
    tool, capsules = model.tool_and_capsules(q)
    e = tool - ref
    d_p = ca.sqrt(ca.dot(e, e) + delta**2) - delta
    # Eq. (11), tracking term
    cost = wq * (ca.exp(d_p) - math.exp(dp_lo)) / (math.exp(dp_hi) - math.exp(dp_lo))
    radii_c = [float(x) for x in model.capsule_radii]
    ds = [
        capsule_sphere_distance(a, b, rc, c, r)
        for c, r in zip(centres, radii)
        for (a, b), rc in zip(capsules, radii_c)
    ]
    if ds:
        # Eq. (11), obstacle term
        d_o = soft_min(ds if in_cost is None else ds[: len(radii_c) * in_cost], cfg.Do_sharpness)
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
            is a lower bound of the true minimum, within ln(pairs)/k. At least 1 1/m
            (`MIN_SHARPNESS`: an empty obstacle slot then adds exactly 0).
        min_clearance: Optional hard constraint: every link-obstacle distance >= this [m].
        solver: ``"sqp"`` (the fast condensed SQP of `mjnmpc.control.backends.condensed`, compiled), ``"exact-sqp"`` (exact-Hessian SQP on the flat SX NLP, eigenvalue-
            clipped) or ``"ipopt"`` (CasADi + IPOPT, exact Hessian: the baseline).
        codegen: Compile the ``sqp`` solver's functions to C (cached); False runs them in
            CasADi's virtual machine.
        max_iter: Solver iteration limit.
        tol: Solver tolerance. For the SQPs: stop when the QP's predicted decrease is below
            tol (1 + |f|) -- 1e-6 is a voltage step of about a millivolt here. For IPOPT: its
            ``tol`` (IPOPT's default is 1e-8; the benchmark's baseline uses IPOPT's defaults).
        time_budget: Optional wall-time limit per solve [s]; past it the solve counts as
            failed and the fallback is applied.
        speed_weight: Weight w of an optional joint-speed penalty added to Eq. (11),
            w / Np * sum_j |theta_dot(k+j)|^2 [s^2/rad^2]. Not in the paper (0, the default,
            adds nothing). An arm with more joints than the tool's three coordinates need has
            directions in which Eq. (11) is flat -- self-motions; the penalty makes the optimum
            unique there (the slowest self-motion), which an SQP needs to converge in a few
            iterations, and it costs the tracking little: the path needs only small joint speeds.
        rti: Real-time iteration (``sqp`` only): at most ``max_iter`` SQP iterations a sample
            (``max_iter = 1`` is the classic scheme), and when that limit is reached the last
            iterate is applied if it satisfies the constraints (violation <= tol) instead of
            counting as a failure. The plan is then not converged; the next sample's iterations
            continue from it (the warm start).
        obstacle_slots: Obstacle slots k of the compiled NLP (not in the paper): the shape is
            compiled once per robot, horizon and k, and each sample fills the slots with the
            obstacles that can matter over the horizon (`mjnmpc.control.slots`: D_o within
            0.1 mm of the all-obstacle value); unused slots hold a sphere 1 km away. Default 8:
            256 spheres behind the arm need 6 (``mjnmpc bench``, scale), and 8 slots cost the
            paper's two-sphere scenes ~30 % more solve time than 2. When more
            qualify, the controller says so and recompiles with twice as many. At most 64: the
            generated code grows with k (three capsule pairs per slot and stage).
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
    speed_weight: float = 0.0
    obstacle_slots: int = 8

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
                raise ConfigError(
                    f"controller.{name}", v, f"a number {'>' if strict else '>='} {lo}"
                )
            object.__setattr__(self, name, int(v) if integer else float(v))

        num("period", 0)
        num("Np", 0, integer=True)
        num("Nc", 0, integer=True)
        num("Q", 0, strict=False)
        num("R", 0, strict=False)
        num("max_joint_speed_deg", 0)
        num("substeps", 0, integer=True)
        num("Dp_smoothing", 0)
        num("Do_sharpness", MIN_SHARPNESS, strict=False)
        num("max_iter", 0, integer=True)
        num("tol", 0)
        num("speed_weight", 0, strict=False)
        num("obstacle_slots", 0, integer=True)
        if self.obstacle_slots > MAX_SLOTS:
            raise ConfigError(
                "controller.obstacle_slots",
                self.obstacle_slots,
                f"an integer from 1 to {MAX_SLOTS}",
            )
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
    def from_settings(cls, settings: dict, *, ignore=("kind",)) -> NmpcConfig:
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


def speed_stage(cfg: NmpcConfig, qd):
    """The optional joint-speed penalty at one prediction step (``speed_weight``), or None
    when it is 0 (the paper's Eq. 11 exactly)."""
    if not cfg.speed_weight:
        return None
    return cfg.speed_weight / cfg.Np * ca.dot(qd, qd)


def split_parameters(p, sizes: dict) -> dict:
    """The pieces of a parameter vector ``p`` (numpy, SX or MX), by `NmpcNlp.sizes`, flat."""
    out, o = {}, 0
    for key, n in sizes.items():
        out[key] = p[o : o + n]
        o += n
    return out


class NmpcNlp:
    """Shape, bounds and parameter vector of the NLP for one robot, configuration and number of
    obstacle slots; `flat` builds it as one SX expression.

    Args:
        model: The planner's model (`mjnmpc.robot.description.RobotModel`).
        config: NMPC settings.
        n_obstacles: Number of sphere obstacles (their data are parameters).
    """

    def __init__(self, model: RobotModel, config: NmpcConfig, n_obstacles: int) -> None:
        self.model = model
        self.config = cfg = config
        self.n_obstacles = n_obs = int(n_obstacles)
        self.nq = nq = int(model.nq)
        self.nx = 2 * nq
        self.n = nq * cfg.Nc  # decision variables
        wmax = self.joint_speed_bounds()
        # the optional hard clearance: d_i(k+j) - floor_j >= 0, with the floor a parameter
        # (min_clearance, lowered by the controller's feasibility restoration)
        self.with_clearance = cfg.min_clearance is not None and n_obs > 0
        lbg, ubg = [], []
        for _ in range(cfg.Np):
            lbg += list(-wmax)  # Eq. (14)
            ubg += list(wmax)
            if self.with_clearance:
                n_caps = len(model.capsule_radii)
                lbg += [0.0] * (n_caps * n_obs)
                ubg += [ca.inf] * (n_caps * n_obs)
        self.lbg = np.array(lbg, dtype=float)
        self.ubg = np.array(ubg, dtype=float)
        crange = np.asarray(model.ctrl_range, dtype=float)
        self.lbx = np.tile(crange[:, 0], cfg.Nc)  # Eq. (13)
        self.ubx = np.tile(crange[:, 1], cfg.Nc)
        no = max(n_obs, 1)
        self.sizes = dict(
            x0=self.nx, ref=3 * cfg.Np, obs_c=3 * no * cfg.Np, obs_r=no, Q=cfg.Np, R=cfg.Np
        )
        if self.with_clearance:
            self.sizes["floor"] = cfg.Np  # [m] the clearance floor per prediction step
        self.n_p = sum(self.sizes.values())

    def joint_speed_bounds(self) -> np.ndarray:
        """Eq. (14) per joint: the robot's own bounds if it has them, else
        ``max_joint_speed_deg`` on every hinge (slide joints are then unbounded)."""
        own = getattr(self.model, "max_joint_speed", None)
        if own is not None:
            return np.asarray(own, dtype=float)
        w = math.radians(self.config.max_joint_speed_deg)
        hinge = np.asarray(getattr(self.model, "hinge", np.ones(self.nq, bool)), dtype=bool)
        return np.where(hinge, w, np.inf)

    def parameters(
        self, x0, refs, obstacle_centres, obstacle_radii, Q, R, floor=None
    ) -> np.ndarray:
        """Pack the parameter vector.

        Args:
            x0: (2 nq,) state (joint positions, joint velocities).
            refs: (Np, 3) reference points at k+1..k+Np [m].
            obstacle_centres: (Np, n_obs, 3) obstacle centres at k+1..k+Np [m].
            obstacle_radii: (n_obs,) radii [m].
            Q, R: scalars or (Np,) weights per prediction step.
            floor: With ``min_clearance``: the clearance floor, a scalar or (Np,) [m]
                (default ``min_clearance``); ignored without it.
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
        parts = [np.asarray(x0, dtype=float).ravel(), refs.ravel(), oc.ravel(), orad, q, r]
        if self.with_clearance:
            parts.append(
                np.broadcast_to(
                    np.asarray(self.config.min_clearance if floor is None else floor, dtype=float),
                    (Np,),
                )
            )
        return np.concatenate(parts)

    def flat(self):
        """The NLP as one SX expression (dynamics inlined), for ``exact-sqp`` and ``ipopt``:
        ``(nlp, predict)`` with ``nlp = {x, p, f, g}`` and ``predict(u, p) -> (states,
        clearances, cost)``."""
        cfg, am = self.config, self.model
        Np, Nc, n_obs, nq = cfg.Np, cfg.Nc, self.n_obstacles, self.nq
        u = ca.SX.sym("u", nq, Nc)
        x0 = ca.SX.sym("x0", self.nx)
        ref = ca.SX.sym("ref", 3, Np)
        obs_c = ca.SX.sym("obs_c", 3, max(n_obs, 1) * Np)  # obstacle centres at k+1..k+Np
        obs_r = ca.SX.sym("obs_r", max(n_obs, 1))
        w_q = ca.SX.sym("Q", Np)
        w_r = ca.SX.sym("R", Np)
        floor = ca.SX.sym("floor", Np if self.with_clearance else 0)
        step = am.step_fn(cfg.predictor, cfg.period, cfg.substeps)
        cost = 0
        g, states, clearances = [], [x0], []
        x = x0
        for j in range(Np):
            x = step(x, u[:, min(j, Nc - 1)])
            states.append(x)
            lj, ds = eq11_stage(
                am,
                cfg,
                x[:nq],
                ref[:, j],
                [obs_c[:, j * n_obs + i] for i in range(n_obs)],
                [obs_r[i] for i in range(n_obs)],
                w_q[j],
                w_r[j],
            )
            cost = cost + lj
            ls = speed_stage(cfg, x[nq:])
            if ls is not None:
                cost = cost + ls
            g.append(x[nq:])  # Eq. (14)
            if n_obs:
                clearances.append(ca.mmin(ca.vertcat(*ds)))
                if self.with_clearance:  # same order as the bounds
                    g.append(ca.vertcat(*ds) - floor[j])
        p = ca.vertcat(x0, ca.vec(ref), ca.vec(obs_c), obs_r, w_q, w_r, floor)
        nlp = {"x": ca.vec(u), "p": p, "f": cost, "g": ca.vertcat(*g)}
        predict = ca.Function(
            "predict",
            [ca.vec(u), p],
            [
                ca.horzcat(*states).T,
                ca.vertcat(*clearances) if clearances else ca.DM.zeros(0, 1),
                cost,
            ],
        )
        return nlp, predict
