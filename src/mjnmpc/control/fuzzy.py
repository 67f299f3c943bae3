"""A small vectorised Mamdani fuzzy inference engine, and the paper's system (Section V).

Operators are configurable (Table IV is AND = min, implication = prod, aggregation = max,
defuzzification = lom). Outputs are computed on a sampled output universe.

lom ("largest of maximum") here is the largest value of the output universe at which the
aggregated membership reaches its maximum (within ``TIE_RTOL`` of that maximum, relative: a tie
is judged against the aggregate's height, so rules firing at 1e-13 tie as rules firing at 0.5
do): where two consequents tie, the larger value wins. som and mom use the same ties. If no rule fires (all strengths 0), each output takes its ``default`` value; the
paper's input terms cover their universes, so that cannot happen there. Inputs outside their
universe are clipped to it (a penetrating arm, D_o < 0, is treated as D_o = 0).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from mjnmpc.errors import ConfigError, unknown_key

__all__ = [
    "MembershipFunction",
    "FuzzyVariable",
    "Rule",
    "FuzzySystem",
    "paper_fuzzy_system",
    "TABLE_V",
    "TABLE_V_RATES",
    "WEIGHT_LABELS",
    "AND_OPS",
    "IMPLICATIONS",
    "AGGREGATIONS",
    "DEFUZZIFIERS",
]

AND_OPS = ("min", "prod")
IMPLICATIONS = ("prod", "min")
AGGREGATIONS = ("max", "sum")
DEFUZZIFIERS = ("lom", "som", "mom", "centroid")
MF_KINDS = {"tri": 3, "trap": 4, "gauss": 2}
TIE_RTOL = 1e-12  # lom/som/mom: points within this share of the aggregate's height are maxima
EVAL_BLOCK = 256  # input points evaluated at once (`FuzzySystem.evaluate`)


@dataclass(frozen=True)
class MembershipFunction:
    """A membership function: ``tri`` (a, b, c), ``trap`` (a, b, c, d) or ``gauss`` (mean, sigma).

    ``a == b`` (or ``c == d``) makes a shoulder: membership 1 up to the edge.
    """

    kind: str
    params: tuple[float, ...]

    def __post_init__(self) -> None:
        if self.kind not in MF_KINDS:
            raise ConfigError("membership.kind", self.kind, f"one of {sorted(MF_KINDS)}")
        p = tuple(float(x) for x in self.params)
        if len(p) != MF_KINDS[self.kind] or not all(np.isfinite(p)):
            raise ConfigError(
                f"membership.{self.kind}",
                list(self.params),
                f"{MF_KINDS[self.kind]} finite numbers",
            )
        if self.kind in ("tri", "trap") and any(x > y for x, y in zip(p, p[1:])):
            raise ConfigError(f"membership.{self.kind}", list(p), "non-decreasing breakpoints")
        if self.kind == "gauss" and p[1] <= 0:
            raise ConfigError("membership.gauss", list(p), "sigma > 0")
        object.__setattr__(self, "params", p)

    def __call__(self, x: ArrayLike) -> np.ndarray:
        x = np.asarray(x, dtype=float)
        if self.kind == "gauss":
            m, s = self.params
            return np.exp(-0.5 * ((x - m) / s) ** 2)
        if self.kind == "tri":
            a, b, c = self.params
            a, b, c, d = a, b, b, c
        else:
            a, b, c, d = self.params
        with np.errstate(divide="ignore", invalid="ignore"):
            rise = np.where(b > a, (x - a) / (b - a), np.where(x >= a, 1.0, 0.0))
            fall = np.where(d > c, (d - x) / (d - c), np.where(x <= d, 1.0, 0.0))
        return np.clip(np.minimum(rise, fall), 0.0, 1.0)


@dataclass(frozen=True)
class FuzzyVariable:
    """A linguistic variable: a universe [lo, hi] and named terms."""

    name: str
    universe: tuple[float, float]
    terms: Mapping[str, MembershipFunction]
    default: float | None = None  # outputs only: the value when no rule fires

    def __post_init__(self) -> None:
        lo, hi = (float(x) for x in self.universe)
        if not (np.isfinite(lo) and np.isfinite(hi) and lo < hi):
            raise ConfigError(f"{self.name}.universe", list(self.universe), "[lo, hi] with lo < hi")
        object.__setattr__(self, "universe", (lo, hi))
        if not self.terms:
            raise ConfigError(f"{self.name}.terms", {}, "at least one term")
        grid = np.linspace(lo, hi, 2001)
        cover = np.max([mf(grid) for mf in self.terms.values()], axis=0)
        if np.any(cover <= 0):
            gap = grid[np.argmax(cover <= 0)]
            raise ConfigError(
                f"{self.name}.terms",
                sorted(self.terms),
                f"terms that cover the universe [{lo}, {hi}] (none at {gap:.4g})",
            )
        for tname, mf in self.terms.items():
            p = mf.params
            top = (
                (p[0], p[0])
                if mf.kind == "gauss"
                else ((p[1], p[1]) if mf.kind == "tri" else (p[1], p[2]))
            )
            if top[1] < lo or top[0] > hi:
                raise ConfigError(
                    f"{self.name}.{tname}",
                    list(mf.params),
                    f"a term that peaks inside the universe [{lo}, {hi}]",
                )


@dataclass(frozen=True)
class Rule:
    """IF all antecedent (variable is term) THEN every consequent (output is term)."""

    antecedent: Mapping[str, str]
    consequent: Mapping[str, str]


class FuzzySystem:
    """A Mamdani system.

    Args:
        inputs: Input variables.
        outputs: Output variables (each with a ``default`` for the no-rule-fires case).
        rules: The rule base.
        and_op: ``min`` or ``prod``.
        implication: ``prod`` (scale the consequent) or ``min`` (clip it).
        aggregation: ``max`` or ``sum`` (bounded at 1).
        defuzzification: ``lom``, ``som``, ``mom`` or ``centroid``.
        resolution: Samples of each output universe.
    """

    def __init__(
        self,
        inputs: Sequence[FuzzyVariable],
        outputs: Sequence[FuzzyVariable],
        rules: Sequence[Rule],
        *,
        and_op: str = "min",
        implication: str = "prod",
        aggregation: str = "max",
        defuzzification: str = "lom",
        resolution: int = 1001,
    ) -> None:
        for name, val, allowed in (
            ("and_op", and_op, AND_OPS),
            ("implication", implication, IMPLICATIONS),
            ("aggregation", aggregation, AGGREGATIONS),
            ("defuzzification", defuzzification, DEFUZZIFIERS),
        ):
            if val not in allowed:
                raise ConfigError(f"fuzzy.{name}", val, f"one of {list(allowed)}")
        self.inputs = {v.name: v for v in inputs}
        self.outputs = {v.name: v for v in outputs}
        if set(self.inputs) & set(self.outputs):
            raise ConfigError(
                "fuzzy.variables",
                sorted(set(self.inputs) & set(self.outputs)),
                "distinct input and output names",
            )
        if not rules:
            raise ConfigError("fuzzy.rules", [], "at least one rule")
        for i, r in enumerate(rules):
            for side, table, names in (
                ("antecedent", r.antecedent, self.inputs),
                ("consequent", r.consequent, self.outputs),
            ):
                if not table:
                    raise ConfigError(f"fuzzy.rules[{i}].{side}", {}, "at least one clause")
                for var, term in table.items():
                    if var not in names:
                        raise unknown_key(f"fuzzy.rules[{i}].{side}", var, names)
                    if term not in names[var].terms:
                        raise unknown_key(f"fuzzy.rules[{i}].{side}.{var}", term, names[var].terms)
        self._defaults: dict[str, float] = {}
        for v in self.outputs.values():
            if v.default is None:
                raise ConfigError(f"{v.name}.default", None, "a value for when no rule fires")
            self._defaults[v.name] = v.default
        self.rules = tuple(rules)
        self.and_op, self.implication = and_op, implication
        self.aggregation, self.defuzzification = aggregation, defuzzification
        self._grid = {n: np.linspace(*v.universe, int(resolution)) for n, v in self.outputs.items()}
        self._sets = {
            n: {t: mf(self._grid[n]) for t, mf in v.terms.items()} for n, v in self.outputs.items()
        }

    def strengths(self, **inputs: ArrayLike) -> np.ndarray:
        """Firing strength of every rule, shape (n_rules, *input_shape)."""
        missing = set(self.inputs) - set(inputs)
        if missing:
            raise ConfigError("fuzzy.inputs", sorted(inputs), f"values for {sorted(self.inputs)}")
        for k in inputs:
            if k not in self.inputs:
                raise unknown_key("fuzzy.inputs", k, self.inputs)
        arrays = np.broadcast_arrays(*(np.asarray(inputs[k], dtype=float) for k in self.inputs))
        x = {}
        for k, a in zip(self.inputs, arrays):
            lo, hi = self.inputs[k].universe
            x[k] = np.clip(np.nan_to_num(a, nan=lo), lo, hi)
        out = []
        for r in self.rules:
            mu = [self.inputs[v].terms[t](x[v]) for v, t in r.antecedent.items()]
            w = np.minimum.reduce(mu) if self.and_op == "min" else np.prod(mu, axis=0)
            out.append(w)
        return np.array(out)

    def evaluate(self, **inputs: ArrayLike) -> dict[str, np.ndarray]:
        """Crisp outputs for (broadcast) input arrays; each output has the inputs' shape."""
        w = self.strengths(**inputs)  # (R, *shape)
        shape = w.shape[1:]
        w = w.reshape(len(self.rules), -1)  # (R, N)
        result = {}
        for name, grid in self._grid.items():
            # in blocks of input points: each point's aggregate (a row of `resolution` values)
            # is its own, so the result is the same to the bit, while the work stays in the CPU's
            # cache (the 90 000 points of test_fuzzy's dense grid: 78 s at once, 5 s in blocks)
            parts = [
                self._crisp(name, grid, w[:, i : i + EVAL_BLOCK])
                for i in range(0, w.shape[1], EVAL_BLOCK)
            ]
            result[name] = (np.concatenate(parts) if parts else np.zeros(0)).reshape(shape)
        return result

    def _crisp(self, name: str, grid: np.ndarray, w: np.ndarray) -> np.ndarray:
        """Output ``name`` at the points whose rule strengths are the columns of ``w``."""
        agg = np.zeros((w.shape[1], grid.size))
        for i, r in enumerate(self.rules):
            if name not in r.consequent:
                continue
            mf = self._sets[name][r.consequent[name]][None, :]
            s = w[i][:, None]
            imp = s * mf if self.implication == "prod" else np.minimum(s, mf)
            agg = np.maximum(agg, imp) if self.aggregation == "max" else np.minimum(agg + imp, 1.0)
        return self._defuzzify(agg, grid, self._defaults[name])

    def _defuzzify(self, agg: np.ndarray, grid: np.ndarray, default: float) -> np.ndarray:
        top = agg.max(axis=1)
        empty = top <= 0
        if self.defuzzification == "centroid":
            with np.errstate(invalid="ignore", divide="ignore"):
                val = (agg * grid).sum(axis=1) / agg.sum(axis=1)
        else:
            # relative to the height: an absolute tolerance makes every point a maximum when the
            # strongest rule fires below it (then lom returned the top of the universe)
            at_max = agg >= top[:, None] * (1.0 - TIE_RTOL)
            idx_last = grid.size - 1 - np.argmax(at_max[:, ::-1], axis=1)
            idx_first = np.argmax(at_max, axis=1)
            if self.defuzzification == "lom":
                val = grid[idx_last]
            elif self.defuzzification == "som":
                val = grid[idx_first]
            else:
                val = (at_max * grid).sum(1) / at_max.sum(1)
        return np.where(empty, default, val)


# Table V: the rule base, rows D_o, columns dot D_o (`TABLE_V_RATES`), entries (Q, R)
TABLE_V: dict[str, tuple[tuple[str, str], ...]] = {
    "VeryFar": (("VBig", "VSmall"), ("VBig", "VSmall"), ("VBig", "VSmall")),
    "Far": (("VBig", "VSmall"), ("VBig", "VSmall"), ("Big", "Small")),
    "Medium": (("Big", "VSmall"), ("Big", "Small"), ("Medium", "Medium")),
    "Near": (("Big", "Small"), ("Medium", "Big"), ("Small", "Big")),
    "VeryNear": (("Medium", "Medium"), ("VSmall", "VBig"), ("VSmall", "VBig")),
}
TABLE_V_RATES = ("Positive", "Zero", "Negative")  # Table V's columns
WEIGHT_LABELS = ("VSmall", "Small", "Medium", "Big", "VBig")  # the terms of Q and R


def paper_fuzzy_system(
    *, boundary: float = 0.2, defuzzification: str = "lom", implication: str = "prod"
) -> FuzzySystem:
    """The fuzzy tuner of Section V: Table IV operators, Table V rules, our membership functions.

    Figs. 10-13 are lost; the membership functions honour what the text states:
    - D_o [m] on [0, 1.2] (Eq. 11's range): Very Near, Near, Medium, Far inside the boundary
      region, and the Far/Very-Far crossover exactly at ``boundary`` (0.2 m), so beyond it the
      Very-Far rules (Q = VBig, R = VSmall) are the strongest.
    - Dot D_o [m/s] on [-0.1, 0.1]: Negative (approaching), Zero, Positive, overlapping so that
      some term has membership 1 at every rate; then the strongest rule is decided by D_o alone
      and the boundary property holds exactly (a dead band of +-5 mm/s counts as Zero). Where
      two rate terms both exceed the D_o membership (|rate| between 5 and 10 mm/s), AND = min
      caps both rules at the D_o membership and lom's tie rule takes the larger Q and R.
    - Q on [5, 10] and R on [0, 5]: five triangles each, VSmall..VBig peaking at 5, 6.25, 7.5,
      8.75, 10 and 0, 1.25, 2.5, 3.75, 5. With prod + lom each output is the peak of the
      strongest rule's consequent, so beyond the boundary Q = 10 and R = 0 exactly.
    """
    b = float(boundary)
    if not (0 < b < 1.2):
        raise ConfigError("fuzzy.boundary", boundary, "a distance in (0, 1.2) m")
    q = FuzzyVariable("Q", (5.0, 10.0), _five_triangles(5.0, 10.0), default=10.0)
    r = FuzzyVariable("R", (0.0, 5.0), _five_triangles(0.0, 5.0), default=0.0)
    rules = [
        Rule({"Do": d, "dDo": rate}, {"Q": qr[0], "R": qr[1]})
        for d, row in TABLE_V.items()
        for rate, qr in zip(TABLE_V_RATES, row)
    ]
    return FuzzySystem(
        [_distance_variable(b), _rate_variable()],
        [q, r],
        rules,
        and_op="min",
        implication=implication,
        aggregation="max",
        defuzzification=defuzzification,
    )


def _distance_variable(boundary: float) -> FuzzyVariable:
    """D_o [m] on [0, 1.2]: four terms inside ``boundary``, the Far/Very-Far crossover at it."""
    s = boundary / 4  # spacing of the inner terms
    return FuzzyVariable(
        "Do",
        (0.0, 1.2),
        {
            "VeryNear": MembershipFunction("trap", (0.0, 0.0, 0.25 * s, 1.25 * s)),
            "Near": MembershipFunction("tri", (0.25 * s, 1.25 * s, 2.25 * s)),
            "Medium": MembershipFunction("tri", (1.25 * s, 2.25 * s, 3.25 * s)),
            "Far": MembershipFunction("tri", (2.25 * s, 3.25 * s, 4.75 * s)),
            # crossover with Far: (4.75 s - d)/(1.5 s) = (d - 3.25 s)/(1.5 s)  ->  d = 4 s = boundary
            "VeryFar": MembershipFunction("trap", (3.25 * s, 4.75 * s, 1.2, 1.2)),
        },
    )


def _rate_variable() -> FuzzyVariable:
    """Dot D_o [m/s] on [-0.1, 0.1]: Negative, Zero (a +-5 mm/s dead band), Positive."""
    return FuzzyVariable(
        "dDo",
        (-0.1, 0.1),
        {
            "Negative": MembershipFunction("trap", (-0.1, -0.1, -0.005, 0.0)),
            "Zero": MembershipFunction("trap", (-0.01, -0.005, 0.005, 0.01)),
            "Positive": MembershipFunction("trap", (0.0, 0.005, 0.1, 0.1)),
        },
    )


def _five_triangles(lo: float, hi: float) -> dict[str, MembershipFunction]:
    """`WEIGHT_LABELS` as five triangles peaking evenly from ``lo`` to ``hi``."""
    step = (hi - lo) / 4
    peaks = [lo + k * step for k in range(5)]
    return {
        lab: MembershipFunction("tri", (max(lo, p - step), p, min(hi, p + step)))
        for lab, p in zip(WEIGHT_LABELS, peaks)
    }
