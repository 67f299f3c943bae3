"""The NLP of Eqs. (8)-(14) with its solver backend, for one problem shape (`NmpcProblem`),
built once per thread and shape (`shared_problem`), and what one solve returns (`NmpcSolution`).

The problem (`mjnmpc.control.problem`) is built once per shape (robot, horizons, predictor,
number of obstacle slots); everything that changes between samples is a parameter. The backends
(`mjnmpc.control.backends`) solve it; this module chooses one by name.
"""

from __future__ import annotations

import threading
import time
from collections import OrderedDict
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike

from mjnmpc.control.backends import make_backend
from mjnmpc.control.backends.base import Backend
from mjnmpc.control.config import NmpcConfig
from mjnmpc.control.problem import NmpcNlp
from mjnmpc.model.base import RobotModel

__all__ = ["NmpcProblem", "NmpcSolution", "shared_problem", "SlotWarning"]


_PROBLEMS: OrderedDict = OrderedDict()  # (thread, model, config, slots) -> NmpcProblem


_PROBLEMS_MAX = 8


def shared_problem(model: RobotModel, config: NmpcConfig, slots: int) -> NmpcProblem:
    """The `NmpcProblem` for this shape, built once per thread and kept for the next run (a
    sweep's runs, a compare's rows): building costs ~0.3 s even from the compile cache (CasADi
    writes the C source to find the cached library). Solves keep no state between calls, so a
    reused problem gives the results of a new one; the solver's buffers are not thread-safe,
    hence one per thread. At most `_PROBLEMS_MAX` are kept (least recently used first out)."""
    key = (threading.get_ident(), model.key, config, int(slots))
    pb = _PROBLEMS.get(key)
    if pb is None:
        pb = NmpcProblem(model, config, slots)
        _PROBLEMS[key] = pb
        while len(_PROBLEMS) > _PROBLEMS_MAX:
            _PROBLEMS.popitem(last=False)
    else:
        _PROBLEMS.move_to_end(key)
    return pb


class SlotWarning(UserWarning):
    """More obstacles can matter than the NLP has slots: it is recompiled with more."""


@dataclass
class NmpcSolution:
    """Result of one solve (after pink/qpsolvers' ``Solution``).

    Attributes:
        u: (Nc, nq) command moves [V for the paper's motors].
        found: Whether the solver reports success.
        solve_time: Wall time [s].
        iterations: Solver iterations.
        status: Solver status text.
        cost: Objective value.
        states: (Np+1, 2 nq) predicted states, the first being x0.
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
    """The NLP of Eqs. (8)-(14) for one problem shape (`NmpcNlp`) with its solver backend.

    Args:
        model: The planner's model (`mjnmpc.robot.description.RobotModel`).
        config: NMPC settings.
        n_obstacles: Number of sphere obstacles (their data are parameters).
        solver: Override ``config.solver`` (a name of `mjnmpc.control.backends.BACKENDS`).

    ``solve_hooks`` (class level) are called as ``hook(problem, p, u_init, solution)`` after
    every solve: the benchmark records the instances it replays through one.
    """

    solve_hooks: list = []

    def __init__(
        self, model: RobotModel, config: NmpcConfig, n_obstacles: int, solver: str | None = None
    ) -> None:
        self.model = model
        self.config = config
        self.n_obstacles = int(n_obstacles)
        self.solver_name = solver or config.solver
        t0 = time.perf_counter()
        self.shape = NmpcNlp(model, config, self.n_obstacles)
        self.solver: Backend = make_backend(self.solver_name, self.shape)
        self.nlp = getattr(self.solver, "nlp", None)  # the flat backends' SX NLP
        self.build_time = time.perf_counter() - t0
        s = self.shape
        self._lbx, self._ubx, self._lbg, self._ubg = s.lbx, s.ubx, s.lbg, s.ubg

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
        """Pack the parameter vector (see `NmpcNlp.parameters`)."""
        return self.shape.parameters(x0, refs, obstacle_centres, obstacle_radii, Q, R, floor)

    def predict(self, u: ArrayLike, p: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
        """Predicted states (Np+1, 2 nq), clearances (Np,) and cost for moves ``u`` (Nc, nq)."""
        states, clear, cost = self.solver.trajectory(u, p)
        if not self.n_obstacles:
            clear = np.full(self.config.Np, np.inf)
        return states, clear, cost

    def solve(self, p: np.ndarray, u_init: ArrayLike) -> NmpcSolution:
        """Solve from the initial guess ``u_init`` (Nc, nq) with parameters ``p``."""
        u0 = np.asarray(u_init, dtype=float).ravel().clip(self._lbx, self._ubx)  # np.clip's ufunc
        shape = (self.config.Nc, self.shape.nq)
        t0 = time.perf_counter()
        try:
            r = self.solver.solve(u0, p)
            u, found, status, iters = r.x, r.success, r.status, r.iterations
        except RuntimeError as exc:  # CasADi raises on NaN in evaluation etc.
            u, found, status, iters = u0, False, f"error: {str(exc).splitlines()[0]}", 0
        elapsed = time.perf_counter() - t0
        u = u.reshape(shape)
        if not np.isfinite(u).all():
            found, status = False, "non-finite solution"
            u = u0.reshape(shape)
        if self.config.time_budget is not None and elapsed > self.config.time_budget:
            found, status = False, f"time budget exceeded ({elapsed * 1e3:.1f} ms)"
        states, clear, cost = self.predict(u, p)
        sol = NmpcSolution(
            u=u,
            found=found,
            solve_time=elapsed,
            iterations=iters,
            status=status,
            cost=cost,
            states=states,
            clearance=clear,
        )
        for hook in self.solve_hooks:
            hook(self, p, u_init, sol)
        return sol
