"""A tuner that keeps Section V's promise (#17): R = 0 far from obstacles, a large R near them,
with "near" judged early enough for a slow arm -- and a hard clearance under it.

The paper's tuner (`mjnmpc.control.controllers.fuzzy_nmpc`, Tables IV-V) stays as published. This one
changes what it was found to get wrong on this arm (README, "Fixed vs fuzzy weights"):

1. **Input: the predicted clearance over the whole horizon.** D = min_j D_o(k+j), j = 1..Np,
   on the predicted trajectory (first the warm start's, then each solution's, as the paper's
   tuner does), and its rate dD/dt from sample to sample. One weight pair for the whole
   horizon, so the obstacle term is on for every prediction step once any of them is near.
2. **Boundary from the stopping distance.** "Near" begins at
   ``b = boundary_base + stop_gain * max(0, -dD/dt) * tau_m``, tau_m the slowest motor's time
   constant J_m / (B_m + K_E K_T / R_a) (Table III; 3.3 s for the paper's motors): an arm
   approaching at 2.5 cm/s needs 8 cm more to react.
3. **A Mamdani system with two input terms** (our engine, `mjnmpc.control.fuzzy`: AND = min,
   implication = prod, aggregation = max, centroid), on the normalised closeness
   c = (b - D) / (b - inner) in [0, 1]: Far (c = 0) -> R Zero, Near (c = 1) -> R Full; Near and
   opening (dD/dt > 0) -> R Half, on three triangles peaking at 0, near_R/2 and near_R. Q stays
   10 (Eq. 11's tracking weight). The centroid of these one-sided triangles puts R at
   near_R/6 just inside the boundary (it is exactly 0 outside it: c = 0 fires no rule but
   Far's, and is short-cut to 0) and at 5/6 near_R at c = 1 when closing.
4. **Safety layer:** the hard clearance D_o >= ``min_clearance`` (default 1 cm here; Eq. 13's
   constraint set, with the lead's feasibility restoration in `NmpcController`). The fixed
   weights it is compared with get the same layer.

``boundary_base`` was chosen on the training placements of ``sweeps/tuner-train.toml`` (seed 2;
0.1 m against 0.2 m, ``near_R`` = 0.8) and judged on ``sweeps/tuner-heldout.toml`` (seed 3); the
defaults here are the chosen values. What the judgement found (README, #17): with the 1 cm
safety layer this tuner never touches and beats fixed R = 0.8 in every held-out placement, but
fixed R = 0 under the same layer -- the constraint alone doing the avoiding -- tracks better in
the median and in most placements: Section V's promise is kept by the hard constraint, and an
obstacle weight only costs tracking where the constraint already keeps the arm clear.

Use: ``controller.kind = "predictive-fuzzy"`` (its options: `PredictiveFuzzyOptions`).
"""

from __future__ import annotations

import numpy as np

from mjnmpc.control.base import Task
from mjnmpc.control.controllers.fuzzy_nmpc import FuzzyNmpcController
from mjnmpc.control.controllers.fuzzy_options import TUNER_DEFAULTS, PredictiveFuzzyOptions
from mjnmpc.control.fuzzy import FuzzySystem, FuzzyVariable, MembershipFunction, Rule
from mjnmpc.control.solver import NmpcSolution
from mjnmpc.types import Measurement

__all__ = ["PredictiveFuzzyNmpcController", "predictive_fuzzy_system", "TUNER_DEFAULTS"]

TUNER_KEYS = ("boundary_base", "near_R", "inner", "stop_gain", "Q_far")  # the tuner's own


def predictive_fuzzy_system(near_R: float) -> FuzzySystem:
    """The rule base on the normalised closeness c in [0, 1] and the clearance rate [m/s]."""
    c = FuzzyVariable(
        "c",
        (0.0, 1.0),
        {
            "Far": MembershipFunction("tri", (0.0, 0.0, 1.0)),
            "Near": MembershipFunction("tri", (0.0, 1.0, 1.0)),
        },
    )
    rate = FuzzyVariable(
        "rate",
        (-0.1, 0.1),
        {
            "Closing": MembershipFunction("trap", (-0.1, -0.1, 0.0, 0.005)),
            "Opening": MembershipFunction("trap", (0.0, 0.005, 0.1, 0.1)),
        },
    )
    r = FuzzyVariable(
        "R",
        (0.0, near_R),
        {
            "Zero": MembershipFunction("tri", (0.0, 0.0, 0.5 * near_R)),
            "Half": MembershipFunction("tri", (0.0, 0.5 * near_R, near_R)),
            "Full": MembershipFunction("tri", (0.5 * near_R, near_R, near_R)),
        },
        default=0.0,
    )
    rules = [
        Rule({"c": "Far"}, {"R": "Zero"}),
        Rule({"c": "Near", "rate": "Closing"}, {"R": "Full"}),
        Rule({"c": "Near", "rate": "Opening"}, {"R": "Half"}),
    ]
    return FuzzySystem(
        [c, rate],
        [r],
        rules,
        and_op="min",
        implication="prod",
        aggregation="max",
        defuzzification="centroid",
        resolution=201,
    )


class PredictiveFuzzyNmpcController(FuzzyNmpcController):
    """Weights from the predicted horizon-minimum clearance, a stopping-distance boundary and a
    hard clearance (see the module docstring). Options (`PredictiveFuzzyOptions`):
    ``boundary_base`` [m], ``near_R``, ``inner`` [m], ``stop_gain``, ``Q_far``, plus the NMPC's
    (``min_clearance`` defaults to 0.01 m) and ``fuzzy_iterations``."""

    kind = "predictive-fuzzy"

    options: type[PredictiveFuzzyOptions] = PredictiveFuzzyOptions  # type: ignore[assignment]

    def _configure(self, opts: PredictiveFuzzyOptions) -> None:  # type: ignore[override]
        """The tuner's rule base and its settings (`PredictiveFuzzyOptions`, checked there)."""
        self.tuning = {k: float(getattr(opts, k)) for k in TUNER_KEYS}
        self.tuner = predictive_fuzzy_system(self.tuning["near_R"])

    def reset(self, task: Task) -> None:
        super().reset(task)
        mot = getattr(getattr(task, "arm", None), "motor", None)
        if mot is not None:  # Table III: the slowest motor's time constant [s]
            km = np.asarray(mot.K_E) * np.asarray(mot.K_T) / np.asarray(mot.R_a)
            self.tau_m = float(np.max(np.asarray(mot.J_m) / (np.asarray(mot.B_m) + km)))
        else:
            self.tau_m = 0.0
        self._d_prev: float | None = None  # the last solution's horizon-minimum clearance [m]

    def boundary(self, rate: float) -> float:
        """Where "near" begins [m]: the base plus the stopping distance at the closing rate."""
        t = self.tuning
        return t["boundary_base"] + t["stop_gain"] * max(0.0, -rate) * self.tau_m

    def _weights(self, d_min: float, rate: float) -> tuple[np.ndarray, np.ndarray]:
        n, t = self.config.Np, self.tuning
        if not np.isfinite(d_min):
            return np.full(n, t["Q_far"]), np.zeros(n)
        b = self.boundary(rate)
        c = float(np.clip((b - d_min) / (b - t["inner"]), 0.0, 1.0))
        r = float(self.tuner.evaluate(c=c, rate=rate)["R"]) if c > 0 else 0.0
        return np.full(n, t["Q_far"]), np.full(n, r)

    def weights_for(
        self, clearance_now: float, predicted: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        d_min = float(np.min(predicted)) if len(predicted) else np.inf
        prev = self._d_prev if self._d_prev is not None else d_min
        rate = (
            (d_min - prev) / self.config.period if np.isfinite(d_min) and np.isfinite(prev) else 0.0
        )
        return self._weights(d_min, rate)

    def _solve(self, m: Measurement) -> tuple[NmpcSolution, np.ndarray, np.ndarray]:
        sol, q_w, r_w = super()._solve(m)
        if sol is not None and len(sol.clearance) and np.all(np.isfinite(sol.clearance)):
            self._d_prev = float(np.min(sol.clearance))
        return sol, q_w, r_w
