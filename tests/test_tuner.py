"""The predictive tuner (#17, mjnmpc.control.controllers.predictive_fuzzy): properties of its weights and
boundary, its registration as a plug-in kind, and a short closed loop."""

import numpy as np
import pytest

from mjnmpc.control.controllers.predictive_fuzzy import (
    TUNER_DEFAULTS,
    PredictiveFuzzyNmpcController,
    predictive_fuzzy_system,
)
from mjnmpc.errors import ConfigError
from mjnmpc.robot.params import PAPER_ARM

KIND = "mjnmpc.control.controllers.predictive_fuzzy:PredictiveFuzzyNmpcController"


class _Task:  # what reset() reads of a task: the planner arm's motors
    arm = PAPER_ARM


def _tuner(**kw):
    c = PredictiveFuzzyNmpcController({"period": 0.5, "Np": 5, "Nc": 1, **kw})
    c.tau_m = 0.0
    mot = PAPER_ARM.motor  # Table III, as reset() computes it
    km = np.asarray(mot.K_E) * np.asarray(mot.K_T) / np.asarray(mot.R_a)
    c.tau_m = float(np.max(np.asarray(mot.J_m) / (np.asarray(mot.B_m) + km)))
    return c


def test_the_paper_motors_time_constant_sets_the_stopping_distance():
    c = _tuner()
    assert c.tau_m == pytest.approx(3.324, abs=1e-3)
    base = TUNER_DEFAULTS["boundary_base"]
    assert c.boundary(0.0) == base and c.boundary(+0.02) == base  # opening: no margin
    assert c.boundary(-0.025) == pytest.approx(base + 0.025 * c.tau_m)  # 2.5 cm/s: +8.3 cm


def test_far_is_exactly_r_zero_and_q_ten_on_every_step():
    c = _tuner()
    for d, rate in (
        (1.0, 0.0),
        (0.5, -0.02),
        (TUNER_DEFAULTS["boundary_base"], 0.0),
        (np.inf, 0.0),
    ):
        q, r = c._weights(d, rate)
        assert q.shape == r.shape == (5,) and np.all(q == 10.0) and np.all(r == 0.0), (d, rate)


def test_r_grows_as_the_predicted_clearance_closes_and_stays_below_near_r():
    c = _tuner(near_R=1.3)
    ds = np.linspace(0.0, 0.16, 81)  # the boundary at -1 cm/s: 0.1 + 0.033 m
    r = np.array([c._weights(d, -0.01)[1][0] for d in ds])
    assert np.all(np.diff(r) <= 1e-12) and r[0] > 0 and r[-1] == 0.0  # monotone in closeness
    assert np.all(r <= 1.3) and np.all(r >= 0)
    # opening at the same clearance asks for less than closing
    assert c._weights(0.03, +0.02)[1][0] < c._weights(0.03, -0.02)[1][0]


def test_weights_come_from_the_predicted_horizon_minimum():
    c = _tuner()
    c._d_prev = None
    far = np.full(5, 0.6)
    near_late = far.copy()
    near_late[-1] = 0.03  # only the last prediction step is near: every step gets the weight
    assert np.all(c.weights_for(0.6, far)[1] == 0.0)
    r = c.weights_for(0.6, near_late)[1]
    assert np.all(r == r[0]) and r[0] > 0


def test_the_safety_layer_is_on_by_default_and_settings_are_checked():
    assert _tuner().config.min_clearance == TUNER_DEFAULTS["min_clearance"]
    assert _tuner(min_clearance=0.02).config.min_clearance == 0.02
    with pytest.raises(ConfigError):
        _tuner(near_R=-1.0)
    with pytest.raises(ConfigError):
        _tuner(boundary_base=0.01)  # not beyond inner


def test_the_rule_base_covers_its_universes():
    fs = predictive_fuzzy_system(0.8)
    out = fs.evaluate(c=np.linspace(0, 1, 11), rate=np.zeros(11))["R"]
    assert np.all(np.isfinite(out)) and np.all((out >= 0) & (out <= 0.8))


def test_a_short_closed_loop_runs_as_a_plug_in_kind():
    from mjnmpc.scenario.load import load_scenario
    from mjnmpc.sim.loop import simulate

    sc = load_scenario("paper-on-path", [f'controller.kind="{KIND}"', "duration=6.0"])
    r = simulate(sc)
    assert r.metrics["status"] == "completed" and r.metrics["solver_failures"] == 0
    assert r.metrics["collisions"] == 0


def test_the_short_kind_name_is_the_same_controller():
    """``controller.kind = "predictive-fuzzy"`` (the package's entry point) runs the same class
    as the module:Class form, to the same log; a kind that is neither says which exist."""
    from mjnmpc.control.registry import controller_class
    from mjnmpc.scenario.load import load_scenario
    from mjnmpc.sim.loop import simulate

    assert controller_class("predictive-fuzzy") is PredictiveFuzzyNmpcController
    runs = [
        simulate(load_scenario("paper-on-path", [f'controller.kind="{k}"', "duration=3.0"]))
        for k in ("predictive-fuzzy", KIND)
    ]
    assert np.array_equal(runs[0].log["q"], runs[1].log["q"])
    with pytest.raises(ConfigError, match="predictive-fuzzy"):
        controller_class("predictive-fuzz")


@pytest.mark.parametrize(
    "sets, message",
    [
        (
            ["controller.boundary_base=0.01"],
            "controller.boundary_base: got 0.01; expected a distance > inner = 0.02 m",
        ),
        (["controller.near_R=0"], "controller.near_R: got 0; expected a number > 0"),
        (["controller.boundary=0.3"], "controller: got 'boundary'; expected one of"),
        (['controller.fuzzy_update="fixed-point"'], "controller.fuzzy_update: got 'fixed-point'"),
    ],
)
def test_the_tuner_declares_its_options_and_the_schema_checks_them(sets, message):
    """The predictive tuner's [controller] table is validated by its declared options, under
    the short kind and the module:Class form alike: one line with the field path, before any
    run; a key of another controller (the paper tuner's boundary) is refused."""
    from mjnmpc.scenario.load import load_scenario

    for kind in ("predictive-fuzzy", KIND):
        with pytest.raises(ConfigError) as e:
            load_scenario("paper-on-path", [f'controller.kind="{kind}"', *sets])
        assert str(e.value).startswith(message) and "\n" not in str(e.value)


def test_the_tuner_options_give_the_scenario_its_solver_config():
    """The tuner's scenario has the solver config of its options (the 1 cm clearance)."""
    from mjnmpc.scenario.load import load_scenario

    sc = load_scenario("paper-on-path", ['controller.kind="predictive-fuzzy"'])
    assert sc.nmpc_config.min_clearance == TUNER_DEFAULTS["min_clearance"] == 0.01
