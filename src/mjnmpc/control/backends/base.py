"""What every NMPC backend shares: the result type and the Hessian convexification.

A backend is built from an `mjnmpc.control.problem.NmpcNlp` and has ``solve(u0, p) ->
SqpResult``, ``trajectory(u, p) -> (states, clearances, cost)``, ``compiled``, ``cache_hit`` and
``build_time``. `mjnmpc.control.backends.make_backend` picks one by name.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import TYPE_CHECKING, Protocol

import numpy as np
from numpy.typing import ArrayLike

if TYPE_CHECKING:  # the backends import the problem; this module needs it for types only
    from mjnmpc.control.problem import NmpcNlp

__all__ = ["SqpResult", "Backend", "clip_eigenvalues", "FlatBackend"]


def clip_eigenvalues(h: np.ndarray, floor: float) -> np.ndarray:
    """The symmetric ``h`` with its eigenvalues raised to at least ``floor`` times the largest
    magnitude: a positive definite Hessian for the QP where the exact one is indefinite."""
    lam, vec = np.linalg.eigh(h)
    top = max(float(np.abs(lam).max()), 1e-12)
    return (vec * np.maximum(lam, floor * top)) @ vec.T


@dataclass
class SqpResult:
    """Outcome of a backend's ``solve``."""

    x: np.ndarray
    success: bool
    iterations: int
    status: str
    f: float


class Backend(Protocol):
    """What `mjnmpc.control.solver.NmpcProblem` needs of a backend (the module docstring)."""

    compiled: bool
    cache_hit: bool
    build_time: float

    def solve(self, u0: np.ndarray, p: np.ndarray) -> SqpResult:
        """Solve from the moves ``u0`` (Nc nq,) with the parameter vector ``p``."""
        ...

    def trajectory(self, u: ArrayLike, p: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
        """Predicted states (Np+1, 2 nq), clearance per step (Np,) and cost for moves ``u``."""
        ...


class FlatBackend:
    """A backend on the flat SX NLP of `NmpcNlp.flat` (dynamics inlined): subclasses set
    ``self.solver`` in `_build` and implement ``solve``."""

    compiled = False
    cache_hit = False

    def __init__(self, nlp: NmpcNlp) -> None:
        t0 = time.perf_counter()
        self.nlp, self._predict = nlp.flat()
        self.config = nlp.config
        self._build(nlp)
        self.build_time = time.perf_counter() - t0

    def _build(self, nlp: NmpcNlp) -> None:
        raise NotImplementedError

    def trajectory(self, u: ArrayLike, p: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
        """Predicted states (Np+1, 2 nq), clearance per step and cost for moves ``u``."""
        states, clear, cost = self._predict(np.asarray(u, dtype=float).ravel(), p)
        return np.asarray(states), np.asarray(clear).ravel(), float(cost)
