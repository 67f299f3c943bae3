"""What every planner model (`mjnmpc.robot.description.RobotModel`) shares: the one-period predictors of
Eq. (7) (`Predictors`) and numpy views of its CasADi functions (`ModelBase`).

A model provides ``nq``, ``ode_fn(x, u) -> xdot`` (x = (q, qd)), ``eq12_step_expr(q, u, dt)`` and
the functions ``fk_fn``, ``jacobian_fn``, ``mass_fn``, ``bias_fn``, ``qdd_fn``; these mixins turn
them into the ``(x, u) -> x_next`` Functions the NMPC rolls out and numpy conveniences.
"""

from __future__ import annotations

from functools import cached_property
from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike

from mjnmpc.errors import ConfigError
from mjnmpc.model.base import PREDICTORS

__all__ = ["PREDICTORS", "Predictors", "ModelBase"]


class Predictors:
    """``step_fn`` and ``predict`` from a model's ``ode_fn`` and ``eq12_step_expr``."""

    nq: int
    ode_fn: Any  # (x, u) -> xdot, a casadi.Function

    def eq12_step_expr(self, q: Any, v: Any, dt: float) -> Any:
        """q(k+1) of the paper's Eq. (12) (each model its own)."""
        raise NotImplementedError

    def rk4_step_expr(self, x: Any, v: Any, dt: float, substeps: int) -> Any:
        """Second-order predictor: ``substeps`` RK4 steps of the Eq. (7) ODE over ``dt`` [s]."""
        h = dt / substeps
        for _ in range(substeps):
            k1 = self.ode_fn(x, v)
            k2 = self.ode_fn(x + h / 2 * k1, v)
            k3 = self.ode_fn(x + h / 2 * k2, v)
            k4 = self.ode_fn(x + h * k3, v)
            x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        return x

    @cached_property
    def _step_cache(self) -> dict:
        return {}

    def step_fn(self, predictor: str, dt: float, substeps: int = 1) -> ca.Function:
        """A Function ``(x, v) -> x_next`` over one period ``dt`` [s]; x = (q, q_dot).

        For ``eq12`` the returned velocity is the difference quotient (q(k+1) - q(k))/T.
        """
        if predictor not in PREDICTORS:
            raise ConfigError("predictor", predictor, f"one of {list(PREDICTORS)}")
        key = (predictor, float(dt), int(substeps))
        if key not in self._step_cache:
            n = self.nq
            x = ca.SX.sym("x", 2 * n)
            v = ca.SX.sym("v", n)
            if predictor == "rk4":
                xn = self.rk4_step_expr(x, v, dt, substeps)
            else:
                qn = self.eq12_step_expr(x[:n], v, dt)
                xn = ca.vertcat(qn, (qn - x[:n]) / dt)
            self._step_cache[key] = ca.Function(
                f"step_{predictor}", [x, v], [xn], ["x", "v"], ["x_next"]
            )
        return self._step_cache[key]

    def predict(
        self, x0: Any, voltages: Any, dt: float, predictor: str = "rk4", substeps: int = 4
    ) -> np.ndarray:
        """Roll the predictor over a (N, nq) command sequence; returns (N+1, 2 nq) states."""
        f = self.step_fn(predictor, dt, substeps)
        xs = [np.asarray(x0, dtype=float).ravel()]
        for v in np.atleast_2d(voltages):
            xs.append(np.asarray(f(xs[-1], v)).ravel())
        return np.array(xs)


class ModelBase(Predictors):
    """`Predictors` plus numpy calls of the model's CasADi functions (one state each)."""

    fk_fn: Any
    jacobian_fn: Any
    mass_fn: Any
    bias_fn: Any
    qdd_fn: Any
    home: np.ndarray

    def fk(self, q: Any) -> np.ndarray:
        """Tool position [m], (3,)."""
        return np.asarray(self.fk_fn(q)).ravel()

    def jacobian(self, q: Any) -> np.ndarray:
        """d(tool position)/dq, (3, nq)."""
        return np.asarray(self.jacobian_fn(q))

    def mass(self, q: Any) -> np.ndarray:
        """M(q) of the links (no rotor inertia), (nq, nq)."""
        return np.asarray(self.mass_fn(q))

    def bias(self, q: Any, qd: Any) -> np.ndarray:
        """C(q, qd) + G(q), MuJoCo's ``qfrc_bias`` (nq,)."""
        return np.asarray(self.bias_fn(q, qd)).ravel()

    def qdd(self, q: Any, qd: Any, v: Any) -> np.ndarray:
        """Joint accelerations of Eq. (7) for commands ``v``, (nq,)."""
        return np.asarray(self.qdd_fn(q, qd, v)).ravel()

    def inverse_kinematics(
        self,
        target: Any,
        q0: Any | None = None,
        *,
        posture: ArrayLike | None = None,
        iterations: int = 200,
        tol: float = 1e-10,
        bounds: np.ndarray | None = None,
    ) -> np.ndarray:
        """Joint positions that put the tool at ``target`` [m].

        Damped least squares from ``q0`` (default: the model's ``home``); the redundant
        directions are pulled towards ``posture`` (default ``q0``), so the answer is the solution
        nearest that posture. ``bounds`` ((nq, 2), +-inf where free): every iterate is kept
        inside them (a projected DLS). `ConfigError` if it does not converge to 1e-6 m.
        """
        target = np.asarray(target, dtype=float)
        q = np.array(q0 if q0 is not None else self.home, dtype=float)
        rest = np.array(posture if posture is not None else q, dtype=float)
        eye = np.eye(len(q))
        lo = hi = None
        if bounds is not None:
            lo, hi = np.asarray(bounds, dtype=float).T
            q = np.clip(q, lo, hi)
        for _ in range(iterations):
            e = target - self.fk(q)
            if np.linalg.norm(e) < tol:
                break
            j = self.jacobian(q)
            jp = j.T @ np.linalg.inv(j @ j.T + 1e-9 * np.eye(3))
            null = eye - jp @ j
            q = q + jp @ e + 0.1 * null @ (rest - q)
            if lo is not None:
                q = np.clip(q, lo, hi)
        if not np.linalg.norm(target - self.fk(q)) <= 1e-6:  # NaN is no solution
            raise ConfigError("target", target.tolist(), "a point within the arm's reach")
        return q
