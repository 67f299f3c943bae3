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

from mjnmpc.control.config import NmpcConfig
from mjnmpc.control.controllers.nmpc import NmpcController
from mjnmpc.control.fuzzy import DEFUZZIFIERS, IMPLICATIONS, paper_fuzzy_system
from mjnmpc.control.slots import pair_distances
from mjnmpc.control.solver import NmpcSolution
from mjnmpc.errors import ConfigError, unknown_key
from mjnmpc.types import Measurement

__all__ = ["FuzzyNmpcController"]

FUZZY_KEYS = {"boundary", "defuzzification", "implication", "fuzzy_iterations", "fuzzy_update"}
FUZZY_UPDATES = ("fixed-point", "monotone")


class FuzzyNmpcController(NmpcController):
    """NMPC whose weights the fuzzy system sets at each prediction step.

    Extra settings: ``boundary`` [m] (0.2), ``defuzzification`` (lom), ``implication`` (prod),
    ``fuzzy_iterations`` (4). ``Q`` and ``R`` of the table are ignored.
    """

    kind = "fuzzy"

    @staticmethod
    def check_settings(settings: dict, *, nmpc_config: bool = True) -> None:
        """Validate a ``[controller]`` table for the fuzzy controller (its NMPC part too,
        unless ``nmpc_config`` is False: a scenario has built that already)."""
        nmpc = {k: v for k, v in settings.items() if k not in FUZZY_KEYS}
        try:
            if nmpc_config:
                NmpcConfig.from_settings(nmpc)
        except ConfigError as exc:
            if exc.field == "controller" and exc.value not in FUZZY_KEYS:
                from dataclasses import fields

                raise unknown_key(
                    "controller",
                    exc.value,
                    {f.name for f in fields(NmpcConfig)} | FUZZY_KEYS | {"kind"},
                ) from None
            raise
        if settings.get("defuzzification", "lom") not in DEFUZZIFIERS:
            raise ConfigError(
                "controller.defuzzification",
                settings.get("defuzzification"),
                f"one of {list(DEFUZZIFIERS)}",
            )
        if settings.get("implication", "prod") not in IMPLICATIONS:
            raise ConfigError(
                "controller.implication",
                settings.get("implication"),
                f"one of {list(IMPLICATIONS)}",
            )
        if settings.get("fuzzy_update", "fixed-point") not in FUZZY_UPDATES:
            raise ConfigError(
                "controller.fuzzy_update",
                settings.get("fuzzy_update"),
                f"one of {list(FUZZY_UPDATES)}",
            )
        it = settings.get("fuzzy_iterations", 4)
        if isinstance(it, bool) or not isinstance(it, int) or it < 1:
            raise ConfigError("controller.fuzzy_iterations", it, "an integer >= 1")
        b = settings.get("boundary", 0.2)
        if isinstance(b, bool) or not isinstance(b, (int, float)) or not 0 < b < 1.2:
            raise ConfigError("controller.boundary", b, "a distance in (0, 1.2) m")

    def __init__(self, settings: dict | None = None, **kw) -> None:
        settings = dict(settings or {})
        self.check_settings(settings, nmpc_config=kw.get("config") is None)
        fuzzy = {k: settings.pop(k) for k in list(settings) if k in FUZZY_KEYS}
        super().__init__(settings, **kw)
        self.fuzzy = paper_fuzzy_system(
            boundary=fuzzy.get("boundary", 0.2),
            defuzzification=fuzzy.get("defuzzification", "lom"),
            implication=fuzzy.get("implication", "prod"),
        )
        self.fuzzy_iterations = int(fuzzy.get("fuzzy_iterations", 4))
        self.fuzzy_update = fuzzy.get("fuzzy_update", "fixed-point")
        self.unsettled = 0

    def reset(self, task) -> None:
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
        total_time, total_iter, sol = 0.0, 0, None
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
        # a new object: the problem's own solution keeps its single-solve time and iterations
        return replace(sol, solve_time=total_time, iterations=total_iter), q_w, r_w

    def _clearance_now(self, m: Measurement) -> float:
        """The measured D_o(k): every obstacle, not only those in the slots."""
        if not self._obs.n:
            return np.inf
        segs = self._model.capsule_points(m.q)[None]
        return float(
            pair_distances(
                segs, self._model.capsule_radii, self._obs.centres_at([m.t]), self._obs.radii
            ).min()
        )
