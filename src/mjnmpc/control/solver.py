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
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import partial

import numpy as np
from numpy.typing import ArrayLike

from mjnmpc.control.backends import make_backend
from mjnmpc.control.backends.base import Backend
from mjnmpc.control.config import NmpcConfig
from mjnmpc.control.problem import NmpcNlp
from mjnmpc.model.base import RobotModel

__all__ = ["NmpcProblem", "NmpcSolution", "PredictionExtras", "shared_problem", "SlotWarning"]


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

    The prediction along ``u`` (``states``, ``clearance``, ``cost``) is evaluated when first
    read (`NmpcProblem.solve` passes its ``predict``; ~10 us a solve that only some callers
    read): the same arrays as evaluating it at once, since ``u`` and the parameters it is
    evaluated at (a copy of the solve's) are kept unchanged. Like the problem's buffers, not for
    another thread.

    Attributes:
        u: (Nc, nq) command moves [V for the paper's motors].
        found: Whether the solver reports success.
        solve_time: Wall time [s].
        iterations: Solver iterations.
        status: Solver status text.
        prediction: ``(states, clearance, cost)``, or a callable that returns them.
        extras: Anything else.
    """

    u: np.ndarray
    found: bool
    solve_time: float
    iterations: int
    status: str
    prediction: tuple[np.ndarray, np.ndarray, float] | Callable[[], tuple] = field(repr=False)
    extras: dict = field(default_factory=dict)

    def _predicted(self) -> tuple[np.ndarray, np.ndarray, float]:
        pred = self.prediction
        if callable(pred):
            pred = self.prediction = pred()
        return pred

    @property
    def states(self) -> np.ndarray:
        """(Np+1, 2 nq) predicted states, the first being x0."""
        return self._predicted()[0]

    @property
    def clearance(self) -> np.ndarray:
        """(Np,) predicted minimum link-obstacle distance [m] (inf without obstacles)."""
        return self._predicted()[1]

    @property
    def cost(self) -> float:
        """Objective value."""
        return self._predicted()[2]


class PredictionExtras(dict):
    """A report's ``extras`` whose prediction entries (``predicted_clearance``, ``cost``,
    ``states``) come from a lazy `NmpcSolution` when first read: the keys are there, in their
    order, from the start; reading, iterating, copying, comparing or writing it fills them
    first (a plain dict after that). Holds ``slots`` and anything passed in ``more``."""

    def __init__(self, sol: NmpcSolution, slots: object, **more: object) -> None:
        super().__init__(predicted_clearance=None, cost=None, slots=slots, states=None, **more)
        self._sol: NmpcSolution | None = sol

    def _fill(self) -> None:
        sol = self._sol
        if sol is not None:
            self._sol = None
            states, clear, cost = sol._predicted()
            dict.update(self, predicted_clearance=clear, cost=cost, states=states)

    def __reduce__(self) -> tuple:  # copies and pickles are plain dicts, filled
        self._fill()
        return dict, (dict(self),)


def _filling(name: str) -> Callable:
    base = getattr(dict, name)

    def method(self: PredictionExtras, *args: object, **kwargs: object) -> object:
        self._fill()
        return base(self, *args, **kwargs)

    method.__name__ = method.__qualname__ = name
    return method


# every dict method that reads or writes a value (and __iter__: `{**d}`, `dict(d)` and
# `f(**d)` then take the generic path through keys() and __getitem__, not the dict's storage)
for _name in (
    "__getitem__", "get", "items", "values", "__iter__", "copy", "pop", "popitem", "setdefault",
    "__setitem__", "__delitem__", "update", "clear", "__eq__", "__ne__", "__repr__", "__or__",
    "__ror__", "__ior__",
):  # fmt: skip
    setattr(PredictionExtras, _name, _filling(_name))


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
        # the prediction is evaluated when read, at a copy of p: a caller may reuse its array
        at = np.array(p, dtype=float)
        sol = NmpcSolution(u, found, elapsed, iters, status, partial(self.predict, u, at))
        for hook in self.solve_hooks:
            hook(self, p, u_init, sol)
        return sol
