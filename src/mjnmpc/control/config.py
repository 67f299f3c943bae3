"""The NMPC's settings (`NmpcConfig`, the scenario's ``[controller]`` table) and the constants
they are checked against. No CasADi here: the scenario layer reads them to validate a file."""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

from mjnmpc.errors import ConfigError, unknown_key
from mjnmpc.model.base import PREDICTORS

__all__ = ["NmpcConfig", "SOLVERS", "MAX_SLOTS", "MIN_SHARPNESS", "PREDICTORS"]


MAX_SLOTS = 64  # obstacle slots: the generated code grows with them (NmpcConfig.obstacle_slots)


# [1/m] the least Do_sharpness: an empty obstacle slot (`mjnmpc.control.slots.EMPTY_RADIUS`) then
# adds exactly zero to D_o and its derivatives; below it the soft minimum's own bias, ln(pairs)/k,
# is metres anyway
MIN_SHARPNESS = 1.0


SOLVERS = ("sqp", "exact-sqp", "ipopt")  # the backends, chosen by name (mjnmpc.control.backends)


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
        obstacle_slots: Obstacle slots k of the compiled NLP (not in the paper): the shape is
            compiled once per robot, horizon and k, and each sample fills the slots with the
            obstacles that can matter over the horizon (`mjnmpc.control.slots`: D_o within
            0.1 mm of the all-obstacle value); unused slots hold a sphere 1 km away. Default 8:
            256 spheres behind the arm need 6 (``mjnmpc bench``, scale), and 8 slots cost the
            paper's two-sphere scenes ~30 % more solve time than 2. When more
            qualify, the controller says so and recompiles with twice as many. At most 64: the
            generated code grows with k (three capsule pairs per slot and stage).
    """

    period: float = 0.5
    Np: int = 5
    Nc: int = 1
    Q: float = 10.0
    R: float = 0.8
    Dp_range: tuple[float, float] = (0.0, 2.4)
    Do_range: tuple[float, float] = (0.0, 1.2)
    max_joint_speed_deg: float = 400.0
    predictor: str = "rk4"
    substeps: int = 1
    Dp_smoothing: float = 2e-3
    Do_sharpness: float = 100.0
    min_clearance: float | None = None
    solver: str = "sqp"
    codegen: bool = True
    max_iter: int = 50
    tol: float = 1e-6
    time_budget: float | None = None
    rti: bool = False
    speed_weight: float = 0.0
    obstacle_slots: int = 8

    def __post_init__(self) -> None:
        def num(name, lo=None, strict=True, integer=False):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                raise ConfigError(f"controller.{name}", v, "a number")
            if integer and (not float(v).is_integer()):
                raise ConfigError(f"controller.{name}", v, "an integer")
            if not math.isfinite(v):
                raise ConfigError(f"controller.{name}", v, "a finite number")
            if lo is not None and (v <= lo if strict else v < lo):
                raise ConfigError(
                    f"controller.{name}", v, f"a number {'>' if strict else '>='} {lo}"
                )
            object.__setattr__(self, name, int(v) if integer else float(v))

        num("period", 0)
        num("Np", 0, integer=True)
        num("Nc", 0, integer=True)
        num("Q", 0, strict=False)
        num("R", 0, strict=False)
        num("max_joint_speed_deg", 0)
        num("substeps", 0, integer=True)
        num("Dp_smoothing", 0)
        num("Do_sharpness", MIN_SHARPNESS, strict=False)
        num("max_iter", 0, integer=True)
        num("tol", 0)
        num("speed_weight", 0, strict=False)
        num("obstacle_slots", 0, integer=True)
        if self.obstacle_slots > MAX_SLOTS:
            raise ConfigError(
                "controller.obstacle_slots",
                self.obstacle_slots,
                f"an integer from 1 to {MAX_SLOTS}",
            )
        if self.Nc > self.Np:
            raise ConfigError("controller.Nc", self.Nc, f"an integer <= Np = {self.Np}")
        for name in ("Dp_range", "Do_range"):
            v = getattr(self, name)
            try:
                lo, hi = (float(x) for x in v)
            except (TypeError, ValueError):
                raise ConfigError(f"controller.{name}", v, "[min, max] in metres") from None
            if not (math.isfinite(lo) and math.isfinite(hi) and 0 <= lo < hi):
                raise ConfigError(f"controller.{name}", v, "[min, max] with 0 <= min < max [m]")
            object.__setattr__(self, name, (lo, hi))
        if self.predictor not in PREDICTORS:
            raise ConfigError("controller.predictor", self.predictor, f"one of {list(PREDICTORS)}")
        if self.solver not in SOLVERS:
            raise ConfigError("controller.solver", self.solver, f"one of {list(SOLVERS)}")
        if not isinstance(self.codegen, bool):
            raise ConfigError("controller.codegen", self.codegen, "true or false")
        if self.min_clearance is not None:
            num("min_clearance", 0, strict=False)
        if self.time_budget is not None:
            num("time_budget", 0)
        if not isinstance(self.rti, bool):
            raise ConfigError("controller.rti", self.rti, "true or false")
        if self.rti and self.solver != "sqp":
            raise ConfigError("controller.rti", self.rti, 'false unless controller.solver = "sqp"')

    @classmethod
    def from_settings(cls, settings: dict, *, ignore=("kind",)) -> NmpcConfig:
        """Build from a ``[controller]`` table; unknown keys name the nearest valid one."""
        valid = {f.name for f in fields(cls)}
        kw = {}
        for k, v in settings.items():
            if k in ignore:
                continue
            if k not in valid:
                raise unknown_key("controller", k, valid | set(ignore))
            kw[k] = tuple(v) if isinstance(v, list) else v
        return cls(**kw)
