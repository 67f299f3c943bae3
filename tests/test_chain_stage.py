"""The stage's Hessian by the chain's structure (`mjnmpc.control.backends.chain_stage`) equals
CasADi's Hessian of `eq11_stage`: on trees with slides, branches and offsets, with and without
obstacles, with empty slots, with the soft joint limits and the clearance's Jacobian."""

from __future__ import annotations

import casadi as ca
import mujoco
import numpy as np
import pytest

from mjnmpc.control.backends.chain_stage import chain_stage, has_chain
from mjnmpc.control.backends.condensed_build import CondensedBuild
from mjnmpc.control.config import NmpcConfig
from mjnmpc.control.problem import NmpcNlp, eq11_stage
from mjnmpc.model.arm4dof import ArmModel
from mjnmpc.model.mjcf_model import MjcfModel
from mjnmpc.model.mjcf_twin import derive_twin
from test_mjcf_twin import MIXED_XML, chain_xml, random_tree_xml

# relative to the largest entry: CasADi's Hessian and the structured one add the same terms in
# other orders (measured: 1.1e-13 at worst over 300 draws on robosuite's Panda)
REL = 1e-11


def _model(xml: str, site: str) -> MjcfModel:
    m = mujoco.MjModel.from_xml_string(xml)
    return MjcfModel(derive_twin(m, site))


def _pair(model, cfg, n_obs: int, in_cost=None):
    q = ca.SX.sym("q", model.nq)
    ref, wq, wr = ca.SX.sym("ref", 3), ca.SX.sym("wq"), ca.SX.sym("wr")
    oc, orad = ca.SX.sym("oc", 3, max(n_obs, 1)), ca.SX.sym("orad", max(n_obs, 1))
    ins = [q, ref, oc, orad, wq, wr]
    cen, rad = [oc[:, i] for i in range(n_obs)], [orad[i] for i in range(n_obs)]
    cost, ds = eq11_stage(model, cfg, q, ref, cen, rad, wq, wr, in_cost)
    hess, grad = ca.hessian(cost, q)
    dv = ca.vertcat(*ds) if ds else ca.SX(0, 1)
    n_in = len(ds) if in_cost is None else len(model.capsule_radii) * in_cost
    jac = ca.vertcat(ca.jacobian(dv[:n_in], q), ca.SX(dv.numel() - n_in, model.nq))
    ref_fn = ca.Function("reference", ins, [cost, grad, hess, dv, jac])
    c2, g2, h2, ds2, j2 = chain_stage(model, cfg, q, ref, cen, rad, wq, wr, in_cost, True)
    j2 = ca.SX(0, model.nq) if j2 is None else j2
    chain_fn = ca.Function("chained", ins, [c2, g2, h2, ca.vertcat(*ds2) if ds2 else dv, j2])
    return ref_fn, chain_fn


def _compare(model, cfg, n_obs, in_cost=None, draws=40, seed=0):
    ref_fn, chain_fn = _pair(model, cfg, n_obs, in_cost)
    rng = np.random.default_rng(seed)
    worst = np.zeros(5)
    for _ in range(draws):
        q = rng.uniform(-2, 2, model.nq)
        tool = np.asarray(model.fk_fn(q)).ravel()
        args = [
            q,
            tool + rng.normal(0, 0.1, 3),
            tool[:, None] + rng.normal(0, 0.25, (3, max(n_obs, 1))),  # near the arm
            rng.uniform(0.02, 0.15, max(n_obs, 1)),
            rng.uniform(0, 1),
            rng.uniform(0, 1),
        ]
        a = [np.asarray(x) for x in ref_fn(*args)]
        b = [np.asarray(x) for x in chain_fn(*args)]
        for k, (x, y) in enumerate(zip(a, b)):
            if x.size:
                worst[k] = max(worst[k], np.max(np.abs(x - y)) / max(np.max(np.abs(x)), 1e-300))
    return worst


# a capsule fixed to the world (a jointless base: its points depend on no joint), a slide last
# (MuJoCo refuses zero-length capsules, so chain_stage's guard for them is not reachable here)
BASE_XML = """<mujoco><compiler angle="radian"/><worldbody>
  <body name="base"><geom name="base_collision" type="capsule" size="0.05"
      fromto="0 0 0 0 0 0.2"/>
    <body name="l1" pos="0 0 0.2"><joint name="j1" axis="0 0 1"/>
      <geom name="l1_collision" type="capsule" size="0.04" fromto="0 0 0 0.3 0 0.1"/>
      <body name="l2" pos="0.3 0 0.1"><joint name="j2" axis="0 1 0"/>
        <geom name="l2_collision" type="capsule" size="0.03" fromto="0 0 0 0.25 0 0"/>
        <body name="l3" pos="0.25 0 0"><joint name="j3" type="slide" axis="1 0 0"/>
          <geom name="l3_collision" type="capsule" size="0.03 0.02" pos="0.1 0 0"/>
          <site name="ee_site" pos="0.12 0 0"/></body></body></body></body>
</worldbody><actuator><motor joint="j1"/><motor joint="j2"/><motor joint="j3"/></actuator>
</mujoco>"""

ARMS = {
    "base": (BASE_XML, "ee_site"),
    "mixed": (MIXED_XML, "tool_site"),  # slide, branch, two joints in a body, refs
    "chain7": (chain_xml(7), "ee_site"),
    **{f"tree{s}": (random_tree_xml(s), "ee_site") for s in (1, 4, 6)},
}


@pytest.mark.parametrize("arm", sorted(ARMS))
@pytest.mark.parametrize("n_obs", [0, 1, 3])
def test_structured_hessian_equals_casadis(arm, n_obs):
    model = _model(*ARMS[arm])
    assert has_chain(model)
    worst = _compare(model, NmpcConfig(), n_obs)
    assert worst[0] == 0 and worst[3] == 0, worst  # the cost and distances: the same arithmetic
    assert worst[1] <= REL and worst[2] <= REL and worst[4] <= REL, worst


def test_empty_slots_and_joint_limits():
    """Slots after ``in_cost`` give distances only (zero Jacobian rows); the soft joint limits'
    Hessian is added (the mixed tree has ranges)."""
    model = _model(*ARMS["mixed"])
    assert model.position_limits is not None
    cfg = NmpcConfig(joint_limit_weight=50.0)
    worst = _compare(model, cfg, 3, in_cost=2, seed=3)
    assert worst[0] == 0 and worst[3] == 0, worst
    assert max(worst[1], worst[2], worst[4]) <= REL, worst


def test_a_missing_second_order_term_is_caught(monkeypatch):
    """The comparison can fail: without the chain's second derivatives (g . d2p/dq2) the
    Hessian is far from CasADi's."""
    from mjnmpc.control.backends import chain_stage as cs

    monkeypatch.setattr(cs._Tree, "second_order", lambda self, loads: ca.SX(self.nq, self.nq))
    worst = _compare(_model(*ARMS["chain7"]), NmpcConfig(), 1, draws=5)
    assert worst[1] <= REL and worst[2] > 1e-3, worst


def test_the_paper_arms_chain_equals_casadis():
    """The paper arm's closed-form kinematics (Table I) as a chain: the same Hessian."""
    model = ArmModel()
    assert has_chain(model)
    for n_obs in (1, 2, 8):
        worst = _compare(model, NmpcConfig(), n_obs, seed=n_obs)
        assert worst[0] == 0 and worst[3] == 0, worst
        assert max(worst[1], worst[2], worst[4]) <= REL, worst


@pytest.mark.parametrize("Nc", [1, 2])  # the small layout (7 variables) and the stage layout
def test_the_build_takes_it_where_the_model_has_a_chain(monkeypatch, Nc):
    """`CondensedBuild` takes the structured stage where the model has a chain (fewer
    instructions), and CasADi's Hessian where it has none."""
    model = _model(*ARMS["chain7"])
    cfg = NmpcConfig(Np=5, Nc=Nc)
    counts = {}
    for flag in (True, False):
        monkeypatch.setattr(CondensedBuild, "chain_hessian", flag)
        full, _ = CondensedBuild(NmpcNlp(model, cfg, 1)).stage_function()
        counts[flag] = full.n_instructions()
    assert counts[True] < 0.6 * counts[False], counts
    monkeypatch.setattr(CondensedBuild, "chain_hessian", True)
    plain = ArmModel()
    plain.chain = None  # a model without one
    assert not has_chain(plain)
    full, _ = CondensedBuild(NmpcNlp(plain, cfg, 1)).stage_function()
    monkeypatch.setattr(CondensedBuild, "chain_hessian", False)
    assert (
        full.n_instructions()
        == CondensedBuild(NmpcNlp(ArmModel(), cfg, 1)).stage_function()[0].n_instructions()
    )


def test_the_built_stage_equals_casadis_with_its_slot_variants(monkeypatch):
    """The stage `CondensedBuild` compiles (with the occupied-slot variants and the clearance's
    Jacobian, projected to the full variant's sparsity) gives CasADi's values."""
    model = _model(*ARMS["mixed"])
    cfg = NmpcConfig(Np=5, Nc=2, min_clearance=0.01)
    fns = {}
    for flag in (True, False):
        monkeypatch.setattr(CondensedBuild, "chain_hessian", flag)
        build = CondensedBuild(NmpcNlp(model, cfg, 4))
        assert len(build.stage_variants) == 2  # (2, 4): a conditional over two variants
        fns[flag] = build.stage_function()[0]
    rng = np.random.default_rng(5)
    for variant in (0, 1):
        for _ in range(10):
            q = rng.uniform(-2, 2, model.nq)
            tool = np.asarray(model.fk_fn(q)).ravel()
            args = [variant, q, tool + rng.normal(0, 0.1, 3)]
            args += [tool[:, None] + rng.normal(0, 0.25, (3, 4)), rng.uniform(0.02, 0.15, 4)]
            args += [0.7, 0.4]
            a, b = (fns[f](*args) for f in (True, False))
            for x, y in zip(a, b):
                x, y = np.asarray(x), np.asarray(y)
                scale = max(float(np.max(np.abs(y))), 1e-300) if y.size else 1.0
                assert x.shape == y.shape and np.max(np.abs(x - y), initial=0) <= REL * scale


def test_a_chain_method_that_is_not_a_chain_is_refused():
    """A model whose ``chain`` is some other method gets a clear error, not a wrong Hessian."""
    model = ArmModel()
    model.chain = lambda q: ("not", "a", "chain")
    q = ca.SX.sym("q", 4)
    with pytest.raises(TypeError, match="expected mjnmpc.model.base.Chain"):
        chain_stage(model, NmpcConfig(), q, ca.SX.sym("r", 3), [], [], 1.0, 1.0)
