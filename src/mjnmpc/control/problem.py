"""The NMPC problem of Sections III-IV (Eqs. 8-14), defined once for every solver backend.

The decision variables are the Nc moves of the actuator commands (Eq. 9: moves after Nc are
held); everything that changes between samples -- the initial state, the reference points, the
obstacle centres and radii, the weights Q_j and R_j -- is a parameter, packed by
`NmpcNlp.parameters`. `NmpcNlp` also holds the bounds (Eq. 13 on the commands, Eq. 14 on every
predicted joint speed, the optional hard clearance) and builds the flat SX NLP that the
``exact-sqp`` and ``ipopt`` backends take; the condensed backend assembles the same NLP from the
same `eq11_stage` in pieces.

The pass over the horizon is written once, in `Horizon`: the moves held after Nc (Eq. 9), the
predictor applied step after step (Eq. 8), the stage costs summed in one order (Eq. 11) and the
rows of g in the order of the bounds (Eq. 14, the clearance). Every backend runs it: the flat NLP
(`NmpcNlp.flat`), the condensed SQP's plain and sensitivity passes
(`mjnmpc.control.backends.condensed_build`), fatrop's stages and warm start (its multiple
shooting closes the gaps as constraints instead of rolling out, but its stages are these).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator, Sequence
from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike

from mjnmpc.control.config import NmpcConfig
from mjnmpc.model.base import RobotModel
from mjnmpc.model.distance import capsule_sphere_distance, soft_min

__all__ = [
    "NmpcNlp",
    "Horizon",
    "eq11_stage",
    "eq11_cost",
    "pair_distances",
    "cost_pairs",
    "tracking_term",
    "obstacle_term",
    "limit_stage",
    "speed_stage",
    "split_parameters",
    "Expr",
]

Expr = Any  # a CasADi SX or MX expression (CasADi's stubs do not follow its operators)
# One period of a backend's predictor on what it carries along the horizon (the state, or the
# state with its sensitivities): (carried, u_j, j, c) -> carried at j + 1, with u_j the move c.
Step = Callable[[Any, Expr, int, int], Any]


def eq11_stage(
    model: RobotModel,
    cfg: NmpcConfig,
    q: Expr,
    ref: Expr,
    centres: Sequence[Expr],
    radii: Sequence[Expr],
    wq: Expr,
    wr: Expr,
    in_cost: int | None = None,
) -> tuple[Expr, list[Expr]]:
    """Eq. (11) at one prediction step, as SX: the cost and the capsule-obstacle pair distances.

    The one definition every backend uses (the flat NLP of `NmpcNlp.flat`, the condensed stages of
    `mjnmpc.control.backends.condensed`), so they solve the same NLP. D_p is smoothed at 0 (``Dp_smoothing``),
    D_o is a soft minimum over the pairs (``Do_sharpness``); ``centres``/``radii`` list the
    obstacles (none: no obstacle term). ``in_cost``: only the first ``in_cost`` obstacles enter
    D_o, the others give their distances only (the condensed backend's stages for empty slots,
    whose terms are exactly zero: `mjnmpc.control.slots`).
    """
    tool, capsules = model.tool_and_capsules(q)

    def distance(capsule: tuple[Expr, Expr], rc: float, c: Expr, r: Expr) -> Expr:
        return capsule_sphere_distance(*capsule, rc, c, r)

    ds = pair_distances(model, capsules, centres, radii, distance)
    return eq11_cost(model, cfg, q, tool - ref, ds, wq, wr, in_cost), ds


def pair_distances(
    model: RobotModel,
    capsules: Sequence[Any],
    centres: Sequence[Expr],
    radii: Sequence[Expr],
    distance: Callable[..., Expr],
) -> list[Expr]:
    """The capsule-obstacle pairs' ``distance(capsule, r_capsule, centre, r_sphere)`` in Eq.
    (11)'s order, obstacles outer, capsules inner (``capsules``: one entry per capsule, as
    ``distance`` takes it); `eq11_stage` and `mjnmpc.control.backends.chain_stage` (which
    records each pair's geometry through ``distance``) list them so."""
    radii_c = [float(x) for x in model.capsule_radii]
    return [
        distance(cap, rc, c, r)
        for c, r in zip(centres, radii)
        for cap, rc in zip(capsules, radii_c)
    ]


def cost_pairs(model: RobotModel, n_pairs: int, in_cost: int | None) -> int:
    """How many of the ``n_pairs`` distances enter D_o: those of the first ``in_cost``
    obstacles (None: all)."""
    return n_pairs if in_cost is None else len(model.capsule_radii) * in_cost


def eq11_cost(
    model: RobotModel,
    cfg: NmpcConfig,
    q: Expr,
    e: Expr,
    ds: list[Expr],
    wq: Expr,
    wr: Expr,
    in_cost: int | None = None,
) -> Expr:
    """Eq. (11)'s stage cost from the tool's error ``e`` and the pair distances ``ds``: the
    tracking term, the obstacle term of their soft minimum, and the optional soft joint limits
    at ``q``. `mjnmpc.control.backends.chain_stage` differentiates these same terms by hand
    (a term added here needs its derivatives there: ``tests/test_chain_stage.py`` compares
    them with CasADi's)."""
    cost = tracking_term(cfg, e, wq)
    if ds:
        d_o = soft_min(ds[: cost_pairs(model, len(ds), in_cost)], cfg.Do_sharpness)
        cost = cost + obstacle_term(cfg, d_o, wr)
    limits = limit_stage(model, cfg, q)
    if limits is not None:
        cost = cost + limits
    return cost


def tracking_term(cfg: NmpcConfig, e: Expr, wq: Expr) -> Expr:
    """Eq. (11)'s tracking term of the tool's error ``e`` = tool - reference (3-vector): Q
    times exp(D_p) scaled to [0, 1] over ``Dp_range``, D_p = |e| smoothed at 0."""
    dp_lo, dp_hi = cfg.Dp_range
    delta = cfg.Dp_smoothing
    d_p = ca.sqrt(ca.dot(e, e) + delta**2) - delta
    return wq * (ca.exp(d_p) - math.exp(dp_lo)) / (math.exp(dp_hi) - math.exp(dp_lo))


def obstacle_term(cfg: NmpcConfig, d_o: Expr, wr: Expr) -> Expr:
    """Eq. (11)'s obstacle term of D_o (the soft minimum of the pair distances): R times
    exp(-D_o) scaled to [0, 1] over ``Do_range``."""
    do_lo, do_hi = cfg.Do_range
    return wr * (ca.exp(-d_o) - math.exp(-do_hi)) / (math.exp(-do_lo) - math.exp(-do_hi))


def limit_stage(model: RobotModel, cfg: NmpcConfig, q: Expr) -> Expr | None:
    """The soft joint limits at one prediction step (``joint_limit_weight``, not in the
    paper), or None where the model's commands keep its joints in range or it has no ranges
    (``position_limits`` None) or the weight is 0: w_L / Np times the squared depth of each
    limited joint inside its margin (`NmpcConfig.joint_limit_margin`)."""
    lim = getattr(model, "position_limits", None)
    if lim is None or not cfg.joint_limit_weight:
        return None
    lim = np.asarray(lim, dtype=float)
    terms = []
    for i, (lo, hi) in enumerate(lim):
        m = min(cfg.joint_limit_margin, (hi - lo) / 10)  # one-sided: the margin itself
        if np.isfinite(lo):
            terms.append(ca.fmax(0, lo + m - q[i]) ** 2)
        if np.isfinite(hi):
            terms.append(ca.fmax(0, q[i] - (hi - m)) ** 2)
    if not terms:
        return None
    return cfg.joint_limit_weight / cfg.Np * sum(terms[1:], terms[0])


def speed_stage(cfg: NmpcConfig, qd: Expr) -> Expr | None:
    """The optional joint-speed penalty at one prediction step (``speed_weight``), or None
    when it is 0 (the paper's Eq. 11 exactly)."""
    if not cfg.speed_weight:
        return None
    return cfg.speed_weight / cfg.Np * ca.dot(qd, qd)


def split_parameters(p: Any, sizes: dict[str, int]) -> dict[str, Any]:
    """The pieces of a parameter vector ``p`` (numpy, SX or MX), by `NmpcNlp.sizes`, flat."""
    out, o = {}, 0
    for key, n in sizes.items():
        out[key] = p[o : o + n]
        o += n
    return out


class Horizon:
    """One solve's parameters laid out per prediction step, and the pass over the horizon that
    every backend runs (the module docstring).

    Args:
        nlp: The problem (settings, model, obstacle slots, the bounds' order).
        part: The pieces of a parameter vector laid out as `NmpcNlp.parameters`
            (`split_parameters`; SX or MX).
    """

    def __init__(self, nlp: NmpcNlp, part: dict[str, Expr]) -> None:
        self.config = cfg = nlp.config
        self.model = nlp.model
        self.nq, self.n_obstacles = nlp.nq, nlp.n_obstacles
        self.with_clearance = nlp.with_clearance
        self.slots = no = max(nlp.n_obstacles, 1)  # the parameter columns per step
        self.x0: Expr = part["x0"]
        self.ref: Expr = ca.reshape(part["ref"], 3, cfg.Np)  # reference points at k+1..k+Np
        self.obs_c: Expr = ca.reshape(part["obs_c"], 3, no * cfg.Np)  # obstacle centres
        self.obs_r: Expr = part["obs_r"]
        self.w_q: Expr = part["Q"]
        self.w_r: Expr = part["R"]
        self.floor: Expr | None = part.get("floor")  # the clearance floor (min_clearance)

    def rollout(self, carried: Any, U: Expr, step: Step) -> Iterator[tuple[int, Any]]:
        """Eqs. (8)-(9): ``(j, carried at j + 1)`` for j = 0 .. Np-1 from ``carried`` at 0,
        one ``step`` a period with the move u_c, c = min(j, Nc - 1), of the moves ``U``
        (nq Nc,): the moves after Nc are held."""
        nq, Nc = self.nq, self.config.Nc
        for j in range(self.config.Np):
            c = min(j, Nc - 1)
            carried = step(carried, U[nq * c : nq * c + nq], j, c)
            yield j, carried

    def stage_parameters(self, j: int) -> tuple[Expr, Expr, Expr, Expr, Expr]:
        """Step j's reference, obstacle centres (3, slots), radii and weights Q_j, R_j."""
        no = self.slots
        centres = self.obs_c[:, j * no : (j + 1) * no]
        return self.ref[:, j], centres, self.obs_r, self.w_q[j], self.w_r[j]

    def stage(self, j: int, q: Expr) -> tuple[Expr, list[Expr]]:
        """`eq11_stage` at step j, inlined: l_j(q) and the pair distances."""
        ref, centres, radii, wq, wr = self.stage_parameters(j)
        n = self.n_obstacles
        return eq11_stage(
            self.model,
            self.config,
            q,
            ref,
            [centres[:, i] for i in range(n)],
            [radii[i] for i in range(n)],
            wq,
            wr,
        )

    def add_cost(self, f: Expr, lj: Expr, x: Expr) -> Expr:
        """Eq. (11)'s sum: ``f`` + l_j + the optional speed penalty at the state x_j, in the
        order every backend adds them."""
        f = f + lj
        ls = speed_stage(self.config, x[self.nq :])
        return f if ls is None else f + ls

    def rows(self, j: int, speeds: Expr, distances: Expr, shift: bool = True) -> list[Expr]:
        """Step j's rows of g in the order of `NmpcNlp`'s bounds: Eq. (14)'s joint speeds,
        then with ``min_clearance`` the pair distances less the floor (``shift`` False: as
        given, for their Jacobian rows)."""
        if not self.with_clearance:
            return [speeds]
        return [speeds, self.clearance_row(j, distances) if shift else distances]

    def clearance_row(self, j: int, distances: Expr) -> Expr:
        """The hard clearance's rows at step j: the pair distances less the floor."""
        assert self.floor is not None  # NmpcNlp.sizes has it with the clearance
        return distances - self.floor[j]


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
        for _ in range(cfg.Np):  # the order of Horizon.rows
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
        ends = np.cumsum(list(self.sizes.values()))
        self._slices = {k: slice(e - n, e) for (k, n), e in zip(self.sizes.items(), ends)}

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
        self,
        x0: ArrayLike,
        refs: ArrayLike,
        obstacle_centres: ArrayLike | None,
        obstacle_radii: ArrayLike | None,
        Q: ArrayLike,
        R: ArrayLike,
        floor: ArrayLike | None = None,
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
        Np, n, at = self.config.Np, self.n_obstacles, self._slices
        out = np.empty(self.n_p)  # written in place: the sample's hot path
        out[at["x0"]] = np.asarray(x0, dtype=float).ravel()
        out[at["ref"]] = np.asarray(refs, dtype=float).reshape(Np, 3).ravel()
        if n:
            out[at["obs_c"]] = np.asarray(obstacle_centres, dtype=float).reshape(Np * n, 3).ravel()
            out[at["obs_r"]] = np.asarray(obstacle_radii, dtype=float).reshape(n)
        else:  # no obstacle: one far slot (the stage has no obstacle term)
            out[at["obs_c"]] = 1e3
            out[at["obs_r"]] = 1.0
        out[at["Q"]] = _per_step(Q, Np)
        out[at["R"]] = _per_step(R, Np)
        if self.with_clearance:
            floor = self.config.min_clearance if floor is None else floor
            out[at["floor"]] = _per_step(floor, Np)
        return out

    def flat(self) -> tuple[dict[str, Expr], ca.Function]:
        """The NLP as one SX expression (dynamics inlined), for ``exact-sqp`` and ``ipopt``:
        ``(nlp, predict)`` with ``nlp = {x, p, f, g}`` and ``predict(u, p) -> (states,
        clearances, cost)``."""
        nq, n_obs = self.nq, self.n_obstacles
        u = ca.SX.sym("u", nq * self.config.Nc)
        p = ca.SX.sym("p", self.n_p)
        hz = Horizon(self, split_parameters(p, self.sizes))
        step = self.model.step_fn(self.config.predictor, self.config.period, self.config.substeps)
        cost = 0
        g, states, clearances = [], [hz.x0], []
        for j, x in hz.rollout(hz.x0, u, lambda x, uj, j, c: step(x, uj)):
            states.append(x)
            lj, ds = hz.stage(j, x[:nq])
            cost = hz.add_cost(cost, lj, x)
            g += hz.rows(j, x[nq:], ca.vertcat(*ds))
            if n_obs:
                clearances.append(ca.mmin(ca.vertcat(*ds)))
        nlp = {"x": u, "p": p, "f": cost, "g": ca.vertcat(*g)}
        predict = ca.Function(
            "predict",
            [u, p],
            [
                ca.horzcat(*states).T,
                ca.vertcat(*clearances) if clearances else ca.DM.zeros(0, 1),
                cost,
            ],
        )
        return nlp, predict


def _per_step(x: ArrayLike | None, Np: int) -> np.ndarray:
    """``x`` (a scalar or (Np,)) as (Np,) floats: an (Np,) float64 array as it is (the
    controllers' weights, every sample: np.broadcast_to costs ~2 us a call)."""
    if type(x) is np.ndarray and x.dtype == np.float64 and x.shape == (Np,):
        return x
    return np.broadcast_to(np.asarray(x, dtype=float), (Np,))
