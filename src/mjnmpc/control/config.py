"""The NMPC's settings: their declaration (`NmpcOptions`, the ``[controller]`` table of the
fixed-weight NMPC, which the scenario schema composes) and the solver's frozen `NmpcConfig`,
built from it. No CasADi here: the scenario layer reads them to validate a file."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, fields
from typing import Annotated, Any, Literal, TypeVar

from pydantic import Field, model_validator

from mjnmpc.fields import (
    INTEGRAL,
    Bool,
    F,
    Int,
    NonNegative,
    Positive,
    Table,
    fail,
    validate,
)
from mjnmpc.model.base import PREDICTORS

__all__ = [
    "MAX_HORIZON",
    "MAX_ITERATIONS",
    "MAX_PERIOD",
    "MAX_SLOTS",
    "MIN_SHARPNESS",
    "NmpcConfig",
    "NmpcOptions",
    "PREDICTORS",
    "SOLVERS",
]

# -- upper bounds, each with its reason: without them a typo (1e6 for 1e-6) builds a solver for
# minutes, allocates gigabytes or overflows a float, and only then fails
MAX_PERIOD = 10.0  # [s] T: the paper's is 0.5 s; one hold is period / timestep physics steps with
#                    no new command (10 000 at 1 ms), and a longer one steers nothing
MAX_HORIZON = 50  # Np: the condensed QP is (Np nu)^2 and its generated C grows with Np; the paper
#                   uses 5, the bundled scenarios at most 10 (Np = 1e6 was still building after 1 min)
MAX_SUBSTEPS = 16  # RK4 steps per period: the predictor's expression grows linearly with them;
#                    4 already agree with MuJoCo to 3.6e-7 rad (README, validate)
MAX_ITERATIONS = 10_000  # solver iterations per solve: the SQPs' default 50 rarely runs out; the
#                          benchmark's IPOPT and fatrop baselines are given 3000
MAX_RANGE = 10.0  # [m] Dp_range / Do_range maximum: Eq. (11) normalises by exp(max), which
#                   overflows a double at 709; no distance in an arm's work cell is 10 m
MAX_SMOOTHING = 1.0  # [m] Dp_smoothing: a path's own size
MAX_SHARPNESS = 1e4  # [1/m] Do_sharpness k of the soft minimum exp(-k d): 0.1 mm resolution
MAX_SLOTS = 64  # obstacle slots: the generated code grows with them (NmpcConfig.obstacle_slots)
# [1/m] the least Do_sharpness: an empty obstacle slot (`mjnmpc.control.slots.EMPTY_RADIUS`) then
# adds exactly zero to D_o and its derivatives; below it the soft minimum's own bias, ln(pairs)/k,
# is metres anyway
MIN_SHARPNESS = 1.0

SOLVERS = ("sqp", "exact-sqp", "ipopt")  # the backends, chosen by name (mjnmpc.control.backends)

OptionsT = TypeVar("OptionsT", bound="NmpcOptions")
_RANGE = f"[min, max], 0 <= min < max <= {MAX_RANGE:g} [m]"
Range = Annotated[
    list[Annotated[NonNegative, Field(le=MAX_RANGE)]],
    Field(min_length=2, max_length=2, description=_RANGE),
]


class NmpcOptions(Table):
    """The options of the fixed-weight NMPC (`NmpcConfig` has the same fields: it is built from
    this declaration, whose rules are the only ones)."""

    period: Annotated[Positive, Field(le=MAX_PERIOD)] = F(
        0.5, f"a number in (0, {MAX_PERIOD:g}] [s], a whole multiple of plant.timestep"
    )
    Np: Annotated[Int, Field(ge=1, le=MAX_HORIZON), INTEGRAL] = F(
        5, f"an integer in [1, {MAX_HORIZON}] (prediction horizon)"
    )
    Nc: Annotated[Int, Field(ge=1, le=MAX_HORIZON), INTEGRAL] = F(
        1, "an integer >= 1 and <= Np (control horizon)"
    )
    Q: NonNegative = F(10.0, "a number >= 0 (tracking weight)")
    R: NonNegative = F(0.8, "a number >= 0 (obstacle weight)")
    Dp_range: Range = F([0.0, 2.4], _RANGE)
    Do_range: Range = F([0.0, 1.2], _RANGE)
    max_joint_speed_deg: Positive = F(400.0, "a number > 0 [deg/s] (Eq. 14)")
    predictor: Literal[PREDICTORS] = F(  # type: ignore[valid-type]
        "rk4", f"one of {', '.join(repr(p) for p in PREDICTORS)}"
    )
    substeps: Annotated[Int, Field(ge=1, le=MAX_SUBSTEPS), INTEGRAL] = F(
        1, f"an integer in [1, {MAX_SUBSTEPS}] (RK4 steps per period)"
    )
    Dp_smoothing: Annotated[Positive, Field(le=MAX_SMOOTHING)] = F(
        2e-3, f"a number in (0, {MAX_SMOOTHING:g}] [m]"
    )
    Do_sharpness: Annotated[Positive, Field(ge=MIN_SHARPNESS, le=MAX_SHARPNESS)] = F(
        100.0, f"a number in [{MIN_SHARPNESS:g}, {MAX_SHARPNESS:g}] [1/m]"
    )
    min_clearance: NonNegative | None = F(None, "a number >= 0 [m]")
    solver: Literal[SOLVERS] = F(  # type: ignore[valid-type]
        "sqp", f"one of {', '.join(repr(s) for s in SOLVERS)}"
    )
    codegen: Bool = F(True, "true or false")
    max_iter: Annotated[Int, Field(ge=1, le=MAX_ITERATIONS), INTEGRAL] = F(
        50, f"an integer in [1, {MAX_ITERATIONS}]"
    )
    tol: Positive = F(1e-6, "a number > 0")
    time_budget: Annotated[Positive, Field(le=MAX_PERIOD)] | None = F(
        None, f"a number in (0, {MAX_PERIOD:g}] [s] per solve"
    )
    rti: Bool = F(False, "true or false")
    final_step: Bool = F(True, "true or false")
    speed_weight: NonNegative = F(0.0, "a number >= 0 [s^2/rad^2]")
    joint_limit_weight: NonNegative = F(1e3, "a number >= 0 (0: off) [1/rad^2 or 1/m^2]")
    joint_limit_margin: Annotated[NonNegative, Field(le=1.0)] = F(
        0.05, "a number in [0, 1] [rad or m]"
    )
    obstacle_slots: Annotated[Int, Field(ge=1, le=MAX_SLOTS), INTEGRAL] = F(
        8, f"an integer from 1 to {MAX_SLOTS} (obstacle slots of the compiled NLP)"
    )

    @model_validator(mode="after")
    def _consistent(self) -> NmpcOptions:
        if self.Nc > self.Np:
            raise fail("Nc", self.Nc, f"an integer <= Np = {self.Np}")
        for name in ("Dp_range", "Do_range"):
            lo, hi = getattr(self, name)
            if not lo < hi:
                raise fail(name, list(getattr(self, name)), "[min, max] with 0 <= min < max [m]")
        if self.rti and self.solver != "sqp":
            raise fail("rti", self.rti, 'false unless controller.solver = "sqp"')
        return self

    @classmethod
    def from_settings(cls: type[OptionsT], settings: Mapping[str, Any]) -> OptionsT:
        """A ``[controller]`` table (``kind`` aside) validated by this declaration; `ConfigError`
        (one line, ``controller.FIELD``) if not."""
        table = {k: v for k, v in dict(settings).items() if k != "kind"}
        return validate(cls, table, "controller", nested=True)


_DEFAULTS = {name: f.default for name, f in NmpcOptions.model_fields.items()}


@dataclass(frozen=True)
class NmpcConfig:
    """NMPC settings (the scenario's ``[controller]`` table).

    Attributes:
        period: Sampling period T [s] (paper: 0.5).
        Np: Prediction horizon [samples] (paper: 5).
        Nc: Control horizon [samples], 1 <= Nc <= Np (paper: 1).
        Q: Tracking weight of Eq. (11) (paper: 10).
        R: Obstacle weight of Eq. (11) (paper: 0.8, or 1.3 with an obstacle on the path).
        Dp_range: [D_p,min, D_p,max] of Eq. (11) [m] (paper: [0, 2.4]).
        Do_range: [D_o,min, D_o,max] of Eq. (11) [m] (paper: [0, 1.2]).
        max_joint_speed_deg: Eq. (14) bound [deg/s] (paper: 400).
        predictor: ``"rk4"`` (theta, theta_dot) or ``"eq12"`` (the paper's theta-only Eq. 12).
        substeps: RK4 steps per period.
        Dp_smoothing: delta of D_p = sqrt(|e|^2 + delta^2) - delta, which removes the kink of
            |e| at 0 that a Newton-type solver cannot handle [m].
        Do_sharpness: k of the soft minimum over link-obstacle pairs [1/m]; the soft minimum
            is a lower bound of the true minimum, within ln(pairs)/k. At least 1 1/m
            (`MIN_SHARPNESS`: an empty obstacle slot then adds exactly 0).
        min_clearance: Optional hard constraint: every link-obstacle distance >= this [m].
        solver: ``"sqp"`` (the fast condensed SQP of `mjnmpc.control.backends.condensed`, compiled), ``"exact-sqp"`` (exact-Hessian SQP on the flat SX NLP, eigenvalue-
            clipped) or ``"ipopt"`` (CasADi + IPOPT, exact Hessian: the baseline).
        codegen: Compile the ``sqp`` solver's functions to C (cached); False runs them in
            CasADi's virtual machine.
        max_iter: Solver iteration limit.
        tol: Solver tolerance. For the SQPs: stop when the QP's predicted decrease is below
            tol (1 + |f|) -- 1e-6 is a voltage step of about a millivolt here. For IPOPT: its
            ``tol`` (IPOPT's default is 1e-8; the benchmark's baseline uses IPOPT's defaults).
        time_budget: Optional wall-time limit per solve [s]; past it the solve counts as
            failed and the fallback is applied.
        speed_weight: Weight w of an optional joint-speed penalty added to Eq. (11),
            w / Np * sum_j |theta_dot(k+j)|^2 [s^2/rad^2]. Not in the paper (0, the default,
            adds nothing). An arm with more joints than the tool's three coordinates need has
            directions in which Eq. (11) is flat -- self-motions; the penalty makes the optimum
            unique there (the slowest self-motion), which an SQP needs to converge in a few
            iterations, and it costs the tracking little: the path needs only small joint speeds.
        rti: Real-time iteration (``sqp`` only): at most ``max_iter`` SQP iterations a sample
            (``max_iter = 1`` is the classic scheme), and when that limit is reached the last
            iterate is applied if it satisfies the constraints (violation <= tol) instead of
            counting as a failure. The plan is then not converged; the next sample's iterations
            continue from it (the warm start).
        final_step: ``sqp`` only: when the QP's predicted decrease is below the tolerance,
            take that last step too, without evaluating it: a Newton step of at most that
            decrease, so the plan ends nearer the optimum for free (the paper's solves from
            within 1.3e-6 of a tol-1e-10 solve's cost to within 1e-8, and the bundled
            closed loops 10-50x nearer their tol-1e-10 runs). False returns the last
            evaluated iterate, as the solver did before this option (the evidence sweeps pin
            it: their figures were computed so).
        joint_limit_weight: Weight w_L of the soft joint limits added to Eq. (11) for a model
            whose joint ranges its commands do not bound (`position_limits`: a motor-driven
            MJCF arm such as arm7dof; not the paper's arm, which has no ranges, nor a loop-driven
            arm, whose set-points the ranges bound): w_L / Np * sum_i (max(0, lo_i + m_i -
            q_i)^2 + max(0, q_i - hi_i + m_i)^2) at every predicted step. Not in the paper. A
            penalty, not a constraint, so a start at or past a limit stays feasible; 0 turns it
            off. At 1e3 a joint 0.05 rad into its margin costs 2.5 / Np, against at most Q = 10
            for the whole tracking term.
        joint_limit_margin: m: where inside each range the soft limit starts [rad or m]; at
            most a tenth of the range (m_i = min(m, (hi_i - lo_i) / 10)).
        obstacle_slots: Obstacle slots k of the compiled NLP (not in the paper): the shape is
            compiled once per robot, horizon and k, and each sample fills the slots with the
            obstacles that can matter over the horizon (`mjnmpc.control.slots`: D_o within
            0.1 mm of the all-obstacle value); unused slots hold a sphere 1 km away. Default 8:
            256 spheres behind the arm need 6 (``mjnmpc bench``, scale), and 8 slots cost the
            paper's two-sphere scenes ~30 % more solve time than 2. When more
            qualify, the controller says so and recompiles with twice as many. At most 64: the
            generated code grows with k (three capsule pairs per slot and stage).
    """

    period: float = _DEFAULTS["period"]
    Np: int = _DEFAULTS["Np"]
    Nc: int = _DEFAULTS["Nc"]
    Q: float = _DEFAULTS["Q"]
    R: float = _DEFAULTS["R"]
    Dp_range: tuple[float, float] = tuple(_DEFAULTS["Dp_range"])
    Do_range: tuple[float, float] = tuple(_DEFAULTS["Do_range"])
    max_joint_speed_deg: float = _DEFAULTS["max_joint_speed_deg"]
    predictor: str = _DEFAULTS["predictor"]
    substeps: int = _DEFAULTS["substeps"]
    Dp_smoothing: float = _DEFAULTS["Dp_smoothing"]
    Do_sharpness: float = _DEFAULTS["Do_sharpness"]
    min_clearance: float | None = _DEFAULTS["min_clearance"]
    solver: str = _DEFAULTS["solver"]
    codegen: bool = _DEFAULTS["codegen"]
    max_iter: int = _DEFAULTS["max_iter"]
    tol: float = _DEFAULTS["tol"]
    time_budget: float | None = _DEFAULTS["time_budget"]
    rti: bool = _DEFAULTS["rti"]
    final_step: bool = _DEFAULTS["final_step"]
    speed_weight: float = _DEFAULTS["speed_weight"]
    joint_limit_weight: float = _DEFAULTS["joint_limit_weight"]
    joint_limit_margin: float = _DEFAULTS["joint_limit_margin"]
    obstacle_slots: int = _DEFAULTS["obstacle_slots"]

    def __post_init__(self) -> None:
        # built in Python or from a scenario, the one declaration (NmpcOptions) checks it
        opts = NmpcOptions.from_settings({f.name: getattr(self, f.name) for f in fields(self)})
        for f in fields(self):
            v = getattr(opts, f.name)
            object.__setattr__(self, f.name, tuple(v) if isinstance(v, list) else v)

    @classmethod
    def from_options(cls, options: NmpcOptions) -> NmpcConfig:
        """The solver's config from validated options (of this controller or one that extends
        it: the fuzzy tuners' options are `NmpcOptions` too)."""
        return cls(**{f.name: getattr(options, f.name) for f in fields(cls)})

    @classmethod
    def from_settings(cls, settings: Mapping[str, Any]) -> NmpcConfig:
        """Build from a ``[controller]`` table (``kind`` aside); unknown keys name the nearest
        valid one."""
        return cls.from_options(NmpcOptions.from_settings(settings))
