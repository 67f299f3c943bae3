"""The fuzzy engine and the paper's tuner (Section V, Tables IV-V)."""

import numpy as np
import pytest

from mjnmpc.control.fuzzy import (
    FuzzySystem,
    FuzzyVariable,
    MembershipFunction,
    Rule,
    paper_fuzzy_system,
)
from mjnmpc.errors import ConfigError

TABLE_V = {
    "VeryFar": (("VBig", "VSmall"), ("VBig", "VSmall"), ("VBig", "VSmall")),
    "Far": (("VBig", "VSmall"), ("VBig", "VSmall"), ("Big", "Small")),
    "Medium": (("Big", "VSmall"), ("Big", "Small"), ("Medium", "Medium")),
    "Near": (("Big", "Small"), ("Medium", "Big"), ("Small", "Big")),
    "VeryNear": (("Medium", "Medium"), ("VSmall", "VBig"), ("VSmall", "VBig")),
}


def _peak(mf, lo, hi):
    x = np.linspace(lo, hi, 100001)
    y = mf(x)
    return x[np.flatnonzero(y == y.max())].mean()


def test_every_rule_fires_its_consequent_at_the_peaks():
    """At the peak of each (D_o, dot D_o) term pair, the outputs are that rule's consequents."""
    fs = paper_fuzzy_system()
    do, dd = fs.inputs["Do"], fs.inputs["dDo"]
    for d_term, row in TABLE_V.items():
        d = _peak(do.terms[d_term], *do.universe)
        for rate_term, (q_lab, r_lab) in zip(("Positive", "Zero", "Negative"), row):
            rate = _peak(dd.terms[rate_term], *dd.universe)
            out = fs.evaluate(Do=d, dDo=rate)
            q_peak = _peak(fs.outputs["Q"].terms[q_lab], *fs.outputs["Q"].universe)
            r_peak = _peak(fs.outputs["R"].terms[r_lab], *fs.outputs["R"].universe)
            assert float(out["Q"]) == pytest.approx(q_peak, abs=1e-2), (d_term, rate_term)
            assert float(out["R"]) == pytest.approx(r_peak, abs=1e-2), (d_term, rate_term)


def test_boundary_property_on_a_dense_grid():
    """Beyond 0.2 m: Q = 10 and R = 0 exactly; inside and approaching (faster than 1 cm/s, where
    only the Negative term fires): 5 <= Q < 10, 0 < R <= 5."""
    fs = paper_fuzzy_system()
    d, rate = np.meshgrid(np.linspace(0.2001, 1.2, 300), np.linspace(-0.1, 0.1, 201))
    out = fs.evaluate(Do=d, dDo=rate)
    assert np.all(out["Q"] == 10.0) and np.all(out["R"] == 0.0)
    d, rate = np.meshgrid(np.linspace(0.0, 0.1999, 300), np.linspace(-0.1, -0.01, 101))
    out = fs.evaluate(Do=d, dDo=rate)
    assert np.all((out["Q"] >= 5) & (out["Q"] < 10))
    assert np.all((out["R"] > 0) & (out["R"] <= 5))


def test_vector_inputs_keep_their_shape():
    """Outputs have the broadcast shape of the inputs."""
    fs = paper_fuzzy_system()
    out = fs.evaluate(Do=np.zeros((3, 4)), dDo=0.0)
    assert out["Q"].shape == (3, 4) and out["R"].shape == (3, 4)
    assert np.ndim(fs.evaluate(Do=0.1, dDo=0.0)["Q"]) == 0


def test_lom_takes_the_larger_value_on_ties():
    """At the Far/Very-Far crossover two consequents tie; lom takes the larger value."""
    fs = paper_fuzzy_system()
    out = fs.evaluate(Do=0.2, dDo=-0.05)
    assert float(out["Q"]) == 10.0 and float(out["R"]) == pytest.approx(1.25)


def _weak_system(defuzzification="lom"):
    """Two Gaussian input terms whose tails are all that fires mid-universe (below 1e-38 for x in [4, 6])."""
    x = FuzzyVariable(
        "x",
        (0.0, 10.0),
        {
            "lo": MembershipFunction("gauss", (0.0, 0.3)),
            "hi": MembershipFunction("gauss", (10.0, 0.3)),
        },
    )
    y = FuzzyVariable(
        "y",
        (0.0, 10.0),
        {
            "small": MembershipFunction("tri", (0.0, 1.0, 2.0)),
            "big": MembershipFunction("tri", (8.0, 9.0, 10.0)),
            "any": MembershipFunction("trap", (0, 0, 10, 10)),
        },
        default=5.0,
    )  # "any" only covers the universe (no rule uses it)
    rules = [Rule({"x": "lo"}, {"y": "small"}), Rule({"x": "hi"}, {"y": "big"})]
    return FuzzySystem([x], [y], rules, defuzzification=defuzzification)


@pytest.mark.parametrize("defuzz", ["lom", "som", "mom"])
def test_maxima_ties_are_relative_to_the_aggregates_height(defuzz):
    """However weakly the strongest rule fires (1e-39 to 1e-58 here), the maximum-based
    defuzzifiers return its consequent's peak -- not the universe's top (lom) or bottom (som),
    as an absolute 1e-12 tolerance did once every point was within 1e-12 of a tiny maximum."""
    fs = _weak_system(defuzz)
    xs = np.concatenate([np.linspace(4.0, 4.9, 12), np.linspace(5.1, 6.0, 12)])
    w = fs.strengths(x=xs)
    assert w.max(axis=0).max() < 1e-12 and w.max(axis=0).min() > 0  # weakly firing, not silent
    y = fs.evaluate(x=xs)["y"]
    expected = np.where(xs < 5.0, 1.0, 9.0)  # the stronger rule's peak
    np.testing.assert_allclose(y, expected, atol=0.011)  # the output grid's spacing is 0.01
    # and the answer is the one of the same rules firing strongly (x near the terms' peaks)
    strong = fs.evaluate(x=np.array([0.5, 9.5]))["y"]
    np.testing.assert_allclose(strong, [1.0, 9.0], atol=0.011)


def test_centroid_is_configurable_and_smoother():
    """Centroid defuzzification gives values strictly between the peaks near a crossover."""
    fs = paper_fuzzy_system(defuzzification="centroid", implication="min")
    r = fs.evaluate(Do=np.linspace(0.0, 0.2, 50), dDo=-0.05)["R"]
    assert len(np.unique(np.round(r, 6))) > 10


def _simple(**kw):
    x = FuzzyVariable(
        "x",
        (0, 1),
        {"lo": MembershipFunction("tri", (0, 0, 1)), "hi": MembershipFunction("tri", (0, 1, 1))},
    )
    y = FuzzyVariable(
        "y",
        (0, 1),
        {"lo": MembershipFunction("tri", (0, 0, 1)), "hi": MembershipFunction("tri", (0, 1, 1))},
        default=0.0,
    )
    rules = kw.pop("rules", [Rule({"x": "lo"}, {"y": "hi"})])
    return FuzzySystem([x], [y], rules, **kw)


def test_rule_with_unknown_term_is_rejected():
    """A rule naming an unknown term is a clear error naming it."""
    with pytest.raises(ConfigError, match=r"got 'middle'"):
        _simple(rules=[Rule({"x": "middle"}, {"y": "hi"})])


def test_rule_with_unknown_variable_is_rejected():
    """A rule naming an unknown variable is a clear error."""
    with pytest.raises(ConfigError, match=r"got 'z'"):
        _simple(rules=[Rule({"z": "lo"}, {"y": "hi"})])


def test_bad_universes_are_rejected():
    """Inverted universes, terms outside the universe and uncovered gaps are errors."""
    with pytest.raises(ConfigError, match="lo < hi"):
        FuzzyVariable("x", (1, 0), {"a": MembershipFunction("tri", (0, 0.5, 1))})
    with pytest.raises(ConfigError, match="cover the universe"):
        FuzzyVariable(
            "x",
            (0, 1),
            {
                "a": MembershipFunction("tri", (0, 0.2, 0.4)),
                "b": MembershipFunction("tri", (0.6, 0.8, 1.0)),
            },
        )
    with pytest.raises(ConfigError, match="peaks inside"):
        FuzzyVariable(
            "x",
            (0, 1),
            {
                "a": MembershipFunction("trap", (0, 0, 1, 1)),
                "b": MembershipFunction("tri", (0.9, 1.5, 2.0)),
            },
        )
    with pytest.raises(ConfigError, match="fuzzy.defuzzification"):
        _simple(defuzzification="median")


def test_overlapping_input_and_output_names_are_rejected():
    """An input and an output may not share a name."""
    x = FuzzyVariable("x", (0, 1), {"a": MembershipFunction("trap", (0, 0, 1, 1))}, default=0.0)
    with pytest.raises(ConfigError, match="distinct"):
        FuzzySystem([x], [x], [Rule({"x": "a"}, {"x": "a"})])


def test_fuzzy_nmpc_logs_weights_it_used():
    """The fuzzy controller logs per-step Q and R within the output ranges, R = 0 when far."""
    from mjnmpc.scenario.load import load_scenario
    from mjnmpc.sim.loop import simulate

    r = simulate(load_scenario("paper-fuzzy", ["duration=20.0"]))
    q, rr = r.log["Q"], r.log["R"]
    assert q.shape == (40, 5) and rr.shape == (40, 5)
    assert np.all((q >= 5) & (q <= 10)) and np.all((rr >= 0) & (rr <= 5))
    assert r.metrics["solver_failures"] == 0
    far = r.log["clearance"] > 0.3
    assert np.all(rr[far, 0] == 0.0)


@pytest.mark.parametrize("update", ["fixed-point", "monotone"])
def test_fuzzy_weight_iteration_settles_or_is_counted(update):
    """The weights are re-evaluated on each solution until they repeat. The monotone update
    (weights move only towards caution within a sample) settles in every sample, by
    construction: lom's outputs are finitely many; the plain fixed point may cycle and is then
    counted as unsettled."""
    from mjnmpc.control.registry import make_controller
    from mjnmpc.scenario.load import load_scenario
    from mjnmpc.sim.loop import simulate

    sc = load_scenario(
        "paper-on-path",
        ['controller.kind="fuzzy"', "duration=25.0", f'controller.fuzzy_update="{update}"'],
    )
    from mjnmpc.studies.bench.replay import recording

    c = make_controller("fuzzy", {k: v for k, v in sc.controller.items() if k != "kind"})
    with recording() as (rec, sample_done):
        r = simulate(sc, controller=c, progress=sample_done)
    assert r.metrics["solver_failures"] == 0
    passes = {}
    for k, pb, p, _, _ in rec:  # the weights each pass was solved with: p ends in Q, R
        n = pb.config.Np
        passes.setdefault(k, []).append((p[-2 * n : -n], p[-n:]))
    assert max(len(v) for v in passes.values()) <= 4
    if update == "monotone":
        assert c.unsettled == 0
        for seq in passes.values():  # within a sample: Q never rises, R never falls
            for (q0, r0), (q1, r1) in zip(seq, seq[1:]):
                assert np.all(q1 <= q0) and np.all(r1 >= r0)
        assert any(len(v) > 1 for v in passes.values())  # the weights did change somewhere
    else:  # only a sample that used every pass can be unsettled
        assert c.unsettled <= sum(len(v) == 4 for v in passes.values())


def test_fuzzy_update_is_validated():
    from mjnmpc.control.controllers.fuzzy_nmpc import FuzzyNmpcController
    from mjnmpc.errors import ConfigError

    with pytest.raises(ConfigError, match=r"controller\.fuzzy_update"):
        FuzzyNmpcController({"fuzzy_update": "sometimes"})
