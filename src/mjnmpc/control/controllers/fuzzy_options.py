"""The declared options of the two fuzzy tuners (no CasADi: the scenario schema composes them):
the paper's (`FuzzyOptions`, Section V, Tables IV-V) and the predictive tuner's
(`PredictiveFuzzyOptions`). Both extend the fixed-weight NMPC's `NmpcOptions`, whose solver
settings they share."""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import Field, model_validator

from mjnmpc.control.config import NmpcOptions
from mjnmpc.control.fuzzy import DEFUZZIFIERS, IMPLICATIONS
from mjnmpc.fields import INTEGRAL, F, Int, NonNegative, Number, Positive, fail

__all__ = [
    "FUZZY_UPDATES",
    "MAX_FUZZY_ITERATIONS",
    "TUNER_DEFAULTS",
    "FuzzyOptions",
    "PredictiveFuzzyOptions",
]

FUZZY_UPDATES = ("fixed-point", "monotone")
MAX_FUZZY_ITERATIONS = 20  # fuzzy passes per sample (the default 4 converges; each is a solve)
MAX_BOUNDARY = 1.2  # [m] the paper's D_o universe (Table V): a boundary beyond it is never reached

FuzzyIterations = Annotated[Int, Field(ge=1, le=MAX_FUZZY_ITERATIONS), INTEGRAL]


class FuzzyOptions(NmpcOptions):
    """The options of the paper's fuzzy NMPC: the NMPC's, ``Q`` and ``R`` ignored (the fuzzy
    system sets them at each prediction step), and the fuzzy system's."""

    boundary: Annotated[Number, Field(gt=0, lt=MAX_BOUNDARY)] = F(
        0.2, f"a distance in (0, {MAX_BOUNDARY:g}) m"
    )
    defuzzification: Literal[DEFUZZIFIERS] = F(  # type: ignore[valid-type]
        "lom", f"one of {', '.join(repr(d) for d in DEFUZZIFIERS)}"
    )
    implication: Literal[IMPLICATIONS] = F(  # type: ignore[valid-type]
        "prod", f"one of {', '.join(repr(i) for i in IMPLICATIONS)}"
    )
    fuzzy_iterations: FuzzyIterations = F(4, f"an integer in [1, {MAX_FUZZY_ITERATIONS}]")
    fuzzy_update: Literal[FUZZY_UPDATES] = F(  # type: ignore[valid-type]
        "fixed-point", f"one of {', '.join(repr(u) for u in FUZZY_UPDATES)}"
    )
    # Finer than the NMPC's 1e-6: the weights come from a discontinuous map (Table IV's rules,
    # largest-of-maximum) of each solution, so solutions that agree to 1e-6 can pick other
    # weights. Measured on paper-fuzzy (2026-12-25): at 1e-6 the scalar C build gave 4.99 mm
    # RMS, the lane build and CasADi's VM with DAQP 34.01 and 34.02 mm; at 1e-7, 1e-8 and
    # 1e-9 all three give 5.00 mm (paper-on-path with the fuzzy tuner: 2635 contact steps in
    # both C builds at 1e-7, 2624 and 2641 at 1e-6).
    tol: Positive = F(1e-7, "a number > 0")


class PredictiveFuzzyOptions(NmpcOptions):
    """The options of the predictive tuner (`mjnmpc.control.controllers.predictive_fuzzy`): the
    NMPC's (``min_clearance`` defaults to 1 cm: its safety layer) and the tuner's. The defaults
    are the values chosen on ``sweeps/tuner-train.toml`` (seed 2)."""

    boundary_base: NonNegative = F(
        0.10, "a distance >= 0 and > inner [m] (where 'near' begins at rest)"
    )
    near_R: Positive = F(0.8, "a number > 0 (the obstacle weight R when near and closing)")
    inner: NonNegative = F(0.02, "a distance >= 0 [m] (full closeness c = 1 at and below it)")
    stop_gain: NonNegative = F(1.0, "a number >= 0 (stopping distance x this widens 'near')")
    Q_far: NonNegative = F(10.0, "a number >= 0 (the tracking weight Q, everywhere)")
    min_clearance: NonNegative | None = F(0.01, "a number >= 0 [m] (the hard clearance)")
    fuzzy_iterations: FuzzyIterations = F(4, f"an integer in [1, {MAX_FUZZY_ITERATIONS}]")
    fuzzy_update: Literal["monotone"] = F(
        "monotone", "'monotone' (within a sample the tuner moves only towards caution)"
    )

    @model_validator(mode="after")
    def _inside_boundary(self) -> PredictiveFuzzyOptions:
        if not self.boundary_base > self.inner:
            raise fail("boundary_base", self.boundary_base, f"a distance > inner = {self.inner} m")
        return self


# The tuner's chosen values (training seed 2), from its declaration.
TUNER_DEFAULTS = {
    k: PredictiveFuzzyOptions.model_fields[k].default
    for k in (
        "boundary_base",
        "near_R",
        "inner",
        "stop_gain",
        "Q_far",
        "min_clearance",
        "fuzzy_iterations",
    )
}
