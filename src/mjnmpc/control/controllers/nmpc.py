"""The fixed-weight NMPC controller of Section IV (`NmpcController`): Eqs. (8)-(14) solved
each sample on the planner's model, the obstacles that can matter in the slots, with a safe
fallback when a solve fails."""

from __future__ import annotations

import warnings
from dataclasses import replace

import numpy as np
from numpy.typing import ArrayLike

from mjnmpc.control.base import Controller, Task
from mjnmpc.control.config import MAX_SLOTS, NmpcConfig, NmpcOptions
from mjnmpc.control.controllers.reference_rows import ReferenceRows
from mjnmpc.control.slots import (
    DUMMY_CENTRE,
    EMPTY_RADIUS,
    ObstacleArrays,
    band_for,
    pair_distances,
    select,
)
from mjnmpc.control.solver import (
    NmpcProblem,
    NmpcSolution,
    PredictionExtras,
    SlotWarning,
    shared_problem,
)
from mjnmpc.model.base import RobotModel
from mjnmpc.types import ControlInfo, Measurement

__all__ = ["NmpcController"]

SLOT_ROUNDS = 3  # re-solves a sample when the solution brings an omitted obstacle into the band


class NmpcController(Controller):
    """Fixed-weight NMPC (Section IV) driving the plant with motor voltages.

    Fallback when a solve fails: the previous plan shifted by one sample if it has a move left,
    else a safe hold -- gravity compensation (the model's ``hold``; for the paper's motors
    V = G(theta)/(K_T/(r R_a))), which lets the back-EMF damping bring the arm to rest.
    """

    kind = "fixed"
    options: type[NmpcOptions] = NmpcOptions  # the declared [controller] options

    def __init__(
        self,
        settings: dict | None = None,
        *,
        model: RobotModel | None = None,
        config: NmpcConfig | None = None,
    ) -> None:
        super().__init__(settings)
        # a scenario has built its NmpcConfig from the validated options already: use it
        self.config = config if config is not None else NmpcConfig.from_settings(self.settings)
        self.period = self.config.period
        self._model = model  # the one given, else the task's (at reset)
        self._problem: NmpcProblem | None = None
        self.failures = 0

    @property
    def model(self) -> RobotModel:
        """The planner's model: the one given, else the last task's (`reset`)."""
        if self._model is None:
            raise RuntimeError(f"{type(self).__name__}: reset(task) first (no planner model yet)")
        return self._model

    @property
    def problem(self) -> NmpcProblem:
        """The NLP with its solver for the present obstacle slots (built by `reset`)."""
        if self._problem is None:
            raise RuntimeError(f"{type(self).__name__}: reset(task) first (no problem yet)")
        return self._problem

    def reset(self, task: Task) -> None:
        self.task = task
        model = task.planner_model()
        if self._model is None or self._model.key != model.key:
            self._model = model
        self._obs = ObstacleArrays(task.obstacles)
        self._all_slots = np.arange(self._obs.n)
        self._all_slots.flags.writeable = False  # shared by every sample's `last_slots`
        self._filled: tuple | None = None  # `_slots_filled`'s last slots
        n_caps = len(self.model.capsule_radii)
        self._band = band_for(self.config.Do_sharpness, n_caps * self._obs.n)
        # every run starts with the configured slots, so its result does not depend on history
        self._use_slots(self.config.obstacle_slots if self._obs.n else 0)
        self._u_prev = np.zeros((self.config.Nc, self.model.nq))
        # per sample: the prediction steps' times after the sample's (k+1..k+Np) [s] and the
        # commands' range, computed once
        self._ahead = self.config.period * np.arange(1, self.config.Np + 1)
        self._refs = ReferenceRows(task.reference, self.config.period, self._ahead)
        cfg = self.config
        self._fixed_weights = (np.full(cfg.Np, cfg.Q), np.full(cfg.Np, cfg.R))  # Q_j, R_j (fixed)
        lim = np.asarray(self.model.ctrl_range)
        self._v_lo, self._v_hi = lim[:, 0], lim[:, 1]
        self._plan: NmpcSolution | None = None  # the last solution found (its states)
        self._plan_age = 0
        self.failures = 0
        self.slot_resolves = 0
        self.restorations = 0  # solves with the clearance floor lowered (_solve_params)
        self._t = 0.0
        # the obstacles (task indices) in the slots of the last solve
        self.last_slots: np.ndarray | None = None
        self.last_info = ControlInfo()

    def _use_slots(self, k: int) -> None:
        """The problem with ``k`` obstacle slots (built once per shape: `shared_problem`)."""
        self._problem = shared_problem(self.model, self.config, k)

    def _problem_data(
        self, m: Measurement
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray | None, np.ndarray | None]:
        """x0, the references (Np, 3) and *all* obstacles' centres (Np, n, 3) and radii (n,)
        at k+1..k+Np (None without obstacles)."""
        refs = self._refs.at(m.t)  # read only
        obs = self._obs
        # (still obstacles: the same view for any times of that number)
        ts = m.t + self._ahead if obs.moving else self._ahead
        centres = obs.centres_at(ts) if obs.n else None
        radii = obs.radii if obs.n else None
        x0 = np.concatenate([m.q, m.qd])
        return x0, refs, centres, radii

    def _guess_states(self, x0: np.ndarray) -> np.ndarray:
        """Predicted states (Np+1, 2 nq) to choose the slots on: the last plan shifted by one
        sample, or the present state held."""
        if self._plan is None:
            return np.tile(x0, (self.config.Np + 1, 1))
        s = self._plan.states
        return np.vstack([x0[None], s[2:], s[-1:]])

    def _needed(self, states: np.ndarray, centres: np.ndarray, radii: np.ndarray) -> np.ndarray:
        """The obstacles that can matter on ``states`` (`mjnmpc.control.slots.select`)."""
        model = self.model
        segs = model.capsule_points(states[1:, : model.nq])
        return select(pair_distances(segs, model.capsule_radii, centres, radii), self._band)

    def _fill(
        self,
        x0: np.ndarray,
        refs: np.ndarray,
        centres: np.ndarray | None,
        radii: np.ndarray | None,
        Q: ArrayLike,
        R: ArrayLike,
        idx: np.ndarray | None,
        floor: ArrayLike | None = None,
    ) -> np.ndarray:
        """The parameter vector with obstacles ``idx`` in the slots (unused: 1 km away) and
        the clearance ``floor`` (default ``min_clearance``)."""
        pb = self.problem
        if centres is None or radii is None or idx is None:  # no obstacles (`_slot_choice`)
            return pb.parameters(x0, refs, None, None, Q, R)
        c, r = self._slots_filled(centres, radii, idx, pb.n_obstacles)
        return pb.parameters(x0, refs, c, r, Q, R, floor)

    def _slots_filled(
        self, centres: np.ndarray, radii: np.ndarray, idx: np.ndarray, k: int
    ) -> tuple[np.ndarray, np.ndarray]:
        """The ``k`` slots' centres (Np, k, 3) and radii (k,): obstacles ``idx``, the rest
        unused. Kept while the same still obstacles' view and the same index array come back
        (every sample when all fit the slots); read only: `NmpcNlp.parameters` copies them."""
        last = self._filled
        if last is not None and last[0] is centres and last[1] is idx and last[2] == k:
            return last[3], last[4]
        c = np.full((self.config.Np, k, 3), DUMMY_CENTRE)
        r = np.full(k, EMPTY_RADIUS)
        c[:, : len(idx)] = centres[:, idx]
        r[: len(idx)] = radii[idx]
        # moving obstacles' centres are new arrays each sample: nothing to keep
        self._filled = None if self._obs.moving else (centres, idx, k, c, r)
        return c, r

    def _slot_choice(
        self, x0: np.ndarray, centres: np.ndarray | None, radii: np.ndarray | None
    ) -> np.ndarray | None:
        """Obstacles for the slots, growing the slots if more can matter (None: no obstacles)."""
        if centres is None or radii is None:
            return None
        n = self._obs.n
        if n <= self.problem.n_obstacles:  # all fit, in scene order (one array: `_slots_filled`)
            return self._all_slots
        if self.last_slots is not None:
            # the set checked on the last plan: the solution is checked again (_solve_params),
            # so one distance evaluation a sample suffices where the set holds
            return self.last_slots
        need = self._needed(self._guess_states(x0), centres, radii)
        self._ensure_slots(len(need))
        return need

    def _ensure_slots(self, n_needed: int) -> None:
        k = self.problem.n_obstacles
        if n_needed <= k:
            return
        new = min(max(2 * k, 1 << (n_needed - 1).bit_length()), MAX_SLOTS)
        if n_needed > new:
            raise RuntimeError(
                f"controller.obstacle_slots: {n_needed} obstacles can matter, "
                f"more than the maximum {MAX_SLOTS} slots"
            )
        warnings.warn(
            f"controller.obstacle_slots: {n_needed} obstacles can matter at "
            f"t = {self._t:.2f} s, more than {k} slots: recompiling with {new}",
            SlotWarning,
            stacklevel=2,
        )
        self._use_slots(new)

    def _solve_params(
        self,
        x0: np.ndarray,
        refs: np.ndarray,
        centres: np.ndarray | None,
        radii: np.ndarray | None,
        Q: ArrayLike,
        R: ArrayLike,
        u_init: np.ndarray,
    ) -> tuple[NmpcSolution, np.ndarray]:
        """Solve with the slots filled, and again while the solution brings an omitted
        obstacle into the band (the bound of `mjnmpc.control.slots`). Returns (solution, p);
        the solution's time and iterations are the sum over its solves.

        Feasibility restoration of the hard clearance (``min_clearance``): when the solve
        fails, the NLP is solved again with the floor of each prediction step lowered to the
        clearance the warm start predicts there, if that is smaller -- the warm start is then
        feasible for the clearance rows, and the solution never plans closer to an obstacle
        than it: a start inside the margin, or a disturbance that pushes the arm into it,
        moves the arm out instead of failing the run."""
        idx = self._slot_choice(x0, centres, radii)
        floor = None
        p = self._fill(x0, refs, centres, radii, Q, R, idx)
        sol = self.problem.solve(p, u_init)
        min_clear = self.config.min_clearance  # not None with the clearance rows
        if not sol.found and self.problem.shape.with_clearance and min_clear is not None:
            _, warm, _ = self.problem.predict(u_init, p)
            floor = np.minimum(min_clear, warm)
            if np.any(floor < min_clear):
                p = self._fill(x0, refs, centres, radii, Q, R, idx, floor)
                again = self.problem.solve(p, u_init)
                self.restorations += 1
                sol = replace(
                    again,
                    solve_time=sol.solve_time + again.solve_time,
                    iterations=sol.iterations + again.iterations,
                    extras={**again.extras, "restored": True},
                )
        self.last_slots = idx
        if idx is None or centres is None or radii is None:  # no obstacles
            return sol, p
        if self._obs.n <= self.problem.n_obstacles:
            return sol, p
        total, iters = sol.solve_time, sol.iterations
        for _ in range(SLOT_ROUNDS):
            need = self._needed(sol.states, centres, radii)
            if np.isin(need, idx).all():
                break
            self.slot_resolves += 1
            self._ensure_slots(len(need))
            k = self.problem.n_obstacles
            keep = idx[~np.isin(idx, need)][: k - len(need)]  # the rest stay while slots allow
            idx = np.concatenate([need, keep])
            p = self._fill(x0, refs, centres, radii, Q, R, idx, floor)
            sol = self.problem.solve(p, sol.u if sol.found else u_init)
            self.last_slots = idx
            total, iters = total + sol.solve_time, iters + sol.iterations
        return replace(sol, solve_time=total, iterations=iters), p

    def _warm_start(self) -> np.ndarray:
        u = self._u_prev
        return np.vstack([u[1:], u[-1:]]) if len(u) > 1 else u.copy()

    def _solve(self, m: Measurement) -> tuple[NmpcSolution, np.ndarray, np.ndarray]:
        x0, refs, centres, radii = self._problem_data(m)
        q_w, r_w = (
            self._fixed_weights[0].copy(),
            self._fixed_weights[1].copy(),
        )  # the report keeps them
        sol, _ = self._solve_params(x0, refs, centres, radii, q_w, r_w, self._warm_start())
        return sol, q_w, r_w

    def compute(self, m: Measurement) -> np.ndarray:
        self._t = m.t
        sol, q_w, r_w = self._solve(m)
        if sol.found:
            v = sol.u[0]
            self._u_prev = sol.u
            self._plan = sol
            self._plan_age = 0
            fallback = False
        else:
            self.failures += 1
            fallback = True
            self._plan = None
            if self._plan_age + 1 < len(self._u_prev):
                self._plan_age += 1
                v = self._u_prev[self._plan_age]
            else:
                v = self.safe_hold(m)
        v = np.asarray(v, dtype=float).clip(self._v_lo, self._v_hi)  # np.clip's ufunc
        self.last_info = ControlInfo(
            solve_time=sol.solve_time,
            iterations=sol.iterations,
            status=sol.status,
            success=sol.found,
            fallback=fallback,
            Q=q_w,
            R=r_w,
            extras=PredictionExtras(sol, self.last_slots),  # the prediction read if asked for
        )
        return v

    def safe_hold(self, m: Measurement) -> np.ndarray:
        """Gravity-compensating commands for the measured posture."""
        return self.model.hold(m.q)
