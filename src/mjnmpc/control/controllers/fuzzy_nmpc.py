"""Fuzzy NMPC (Section V): Q_j and R_j for every prediction step j from the predicted D_o and
its rate, by the fuzzy system of Tables IV-V.

With prod + lom the weights are piecewise constant in the decision variables, so a derivative-
based SQP sees no gradient through them. Treatment: the weights are *parameters* of each solve,
evaluated on a predicted trajectory -- first the warm start's (the previous plan shifted), then
the solution's -- and the NLP is re-solved while they change, at most ``fuzzy_iterations``
times. Each solve is smooth; the outer loop is a fixed-point iteration on the weights. If it has
not settled, the last solution is applied (it is optimal for the weights it was solved with) and
the non-settling is counted in the log.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from mjnmpc.control.base import Task
from mjnmpc.control.config import NmpcConfig
from mjnmpc.control.controllers.fuzzy_options import FUZZY_UPDATES, FuzzyOptions
from mjnmpc.control.controllers.nmpc import NmpcController
from mjnmpc.control.fuzzy import paper_fuzzy_system
from mjnmpc.control.slots import pair_distances
from mjnmpc.control.solver import NmpcSolution
from mjnmpc.model.base import RobotModel
from mjnmpc.types import Measurement

__all__ = ["FUZZY_UPDATES", "FuzzyNmpcController"]


class FuzzyNmpcController(NmpcController):
    """NMPC whose weights the fuzzy system sets at each prediction step.

    Options (`FuzzyOptions`): the NMPC's, and ``boundary`` [m] (0.2), ``defuzzification``
    (lom), ``implication`` (prod), ``fuzzy_iterations`` (4), ``fuzzy_update``
    (fixed-point). ``Q`` and ``R`` of the table are ignored.
    """

    kind = "fuzzy"
    options: type[FuzzyOptions] = FuzzyOptions

    def __init__(
        self,
        settings: dict | None = None,
        *,
        model: RobotModel | None = None,
        config: NmpcConfig | None = None,
    ) -> None:
        opts = self.options.from_settings(settings or {})  # the one declaration checks them
        if config is None:
            config = NmpcConfig.from_options(opts)
        super().__init__(settings, model=model, config=config)
        self.fuzzy_iterations = int(opts.fuzzy_iterations)
        self.fuzzy_update = opts.fuzzy_update
        self.unsettled = 0
        self._configure(opts)

    def _configure(self, opts: FuzzyOptions) -> None:
        """The fuzzy system of Tables IV-V with the options' boundary and operators."""
        self.fuzzy = paper_fuzzy_system(
            boundary=opts.boundary,
            defuzzification=opts.defuzzification,
            implication=opts.implication,
        )

    def reset(self, task: Task) -> None:
        super().reset(task)
        self.unsettled = 0

    def weights_for(
        self, clearance_now: float, predicted: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Q_j, R_j from predicted minimum distances D_o(k+j), j = 1..Np [m]."""
        if not np.all(np.isfinite(predicted)):  # no obstacles: the tuner's "very far"
            n = len(predicted)
            return np.full(n, 10.0), np.zeros(n)
        d = np.concatenate([[clearance_now], predicted])
        rate = np.diff(d) / self.config.period
        out = self.fuzzy.evaluate(Do=d[1:], dDo=rate)
        return out["Q"], out["R"]

    def _solve(self, m: Measurement) -> tuple[NmpcSolution, np.ndarray, np.ndarray]:
        x0, refs, centres, radii = self._problem_data(m)
        u = self._warm_start()
        idx = self._slot_choice(x0, centres, radii)
        p = self._fill(x0, refs, centres, radii, 10.0, 0.0, idx)
        _, clear, _ = self.problem.predict(u, p)
        now = self._clearance_now(m)
        q_w, r_w = self.weights_for(now, clear)
        total_time, total_iter = 0.0, 0
        sol: NmpcSolution | None = None
        for _ in range(self.fuzzy_iterations):
            sol, p = self._solve_params(x0, refs, centres, radii, q_w, r_w, u)
            total_time += sol.solve_time
            total_iter += sol.iterations
            if not sol.found:
                break
            u = sol.u
            q_new, r_new = self.weights_for(now, sol.clearance)
            if self.fuzzy_update == "monotone":  # only towards caution within a sample
                q_new, r_new = np.minimum(q_new, q_w), np.maximum(r_new, r_w)
            if np.array_equal(q_new, q_w) and np.array_equal(r_new, r_w):
                break
            q_w, r_w = q_new, r_new
        else:
            self.unsettled += 1
        assert sol is not None  # fuzzy_iterations >= 1 (FuzzyOptions)
        # a new object: the problem's own solution keeps its single-solve time and iterations
        return replace(sol, solve_time=total_time, iterations=total_iter), q_w, r_w

    def _clearance_now(self, m: Measurement) -> float:
        """The measured D_o(k): every obstacle, not only those in the slots."""
        if not self._obs.n:
            return np.inf
        segs = self.model.capsule_points(m.q)[None]
        return float(
            pair_distances(
                segs, self.model.capsule_radii, self._obs.centres_at([m.t]), self._obs.radii
            ).min()
        )
