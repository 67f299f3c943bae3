"""The analytic CasADi model agrees with MuJoCo (the acceptance rows of `mjnmpc validate`)."""

import numpy as np
import pytest

from mjnmpc import ArmModel
from mjnmpc.studies.validate import PREDICTION_TOL, cross_validate


@pytest.fixture(scope="module")
def rows():
    return {
        r.quantity.split(" ")[0] + r.quantity.split(" ")[1]: r
        for r in cross_validate(samples=100, seed=3)
    }


def _get(rows, prefix):
    return next(r for k, r in rows.items() if k.startswith(prefix))


@pytest.mark.parametrize(
    "prefix,tol", [("FK", 1e-12), ("Jacobian", 1e-12), ("M", 1e-10), ("C", 1e-8), ("qdd", 1e-8)]
)
def test_analytic_equals_mujoco(rows, prefix, tol):
    """FK, Jacobian, M, C+G and Eq. (7)'s qdd equal MuJoCo to tight tolerances."""
    r = _get(rows, prefix)
    err = r.max_rel_error if r.relative else r.max_abs_error
    assert err <= tol, r


def test_no_load_speed_within_half_percent(rows):
    """Each joint at 24 V settles at r K_T V/R_a/(B_m + K_E K_T/R_a) within 0.5 %."""
    r = _get(rows, "no-load")
    assert r.max_rel_error <= 5e-3


def test_rk4_predictor_matches_mujoco(rows):
    """The second-order predictor matches a MuJoCo rollout over T = 0.5 s."""
    r = _get(rows, "RK4")
    assert r.max_abs_error <= PREDICTION_TOL


def test_eq12_is_reported_not_judged(rows):
    """The paper's Eq. (12) row is informative and shows a real (large) approximation error."""
    r = _get(rows, "Eq.")
    assert r.tolerance is None and r.max_abs_error > 1e-3


def test_capsule_distance_matches_mujoco(rows):
    """Analytic capsule-sphere distance equals mj_geomDistance."""
    assert _get(rows, "capsule-sphere").max_abs_error <= 1e-10


def test_appendix_typos_are_visible(rows):
    """The appendix M as printed differs from the derived M; its G agrees."""
    assert _get(rows, "appendix(A.2)").max_abs_error > 1e-3
    assert _get(rows, "appendix(A.1)").max_abs_error < 1e-12


def test_appendix_typos_are_exactly_the_listed_ones():
    """Correcting the README's listed typos makes the printed M equal the derived one."""
    am = ArmModel()
    arm = am.arm
    _, l2, l3, l4 = arm.lengths
    _, _, m3, m4 = arm.masses
    rng = np.random.default_rng(0)
    for q in rng.uniform(-3, 3, (20, 4)):
        mp = np.asarray(am.appendix_mass_fn(q))
        c3, c34 = np.cos(q[2]), np.cos(q[2] + q[3])
        # M(2,2): the constant m4 l4 l2 should be m4 l4 l2 c34
        mp[1, 1] += -m4 * l4 * l2 + m4 * l4 * l2 * c34
        # M(2,3): (m4 l3 l3) c3 should be (m4 l2 l3) c3, and 1/2 m4 l4 l2 lacks c34
        mp[1, 2] += (
            -m4 * l3 * l3 * c3 + m4 * l2 * l3 * c3 - m4 * l4 * l2 / 2 + m4 * l4 * l2 / 2 * c34
        )
        mp[2, 1] = mp[1, 2]
        # M(2,4): 1/2 m4 l4 l2 lacks c34
        mp[1, 3] += -m4 * l4 * l2 / 2 + m4 * l4 * l2 / 2 * c34
        mp[3, 1] = mp[1, 3]
        md = am.mass(q)
        # the derived model also carries the rods' tiny axial inertia, which the appendix omits
        np.testing.assert_allclose(mp, md, atol=5 * arm.axial_inertia)


def test_numpy_and_symbolic_agree():
    """The numpy wrappers return the CasADi Functions' values with the right shapes."""
    am = ArmModel()
    q = np.array([0.1, 0.4, -0.3, 0.2])
    assert am.fk(q).shape == (3,)
    assert am.points(q).shape == (4, 3)
    np.testing.assert_allclose(am.points(q)[-1], am.fk(q))
    assert am.jacobian(q).shape == (3, 4)


def test_jacobian_matches_finite_differences():
    """The end-effector Jacobian equals central finite differences of Eq. (1)."""
    am = ArmModel()
    q = np.array([0.7, -0.2, 0.9, -0.4])
    h = 1e-6
    fd = np.column_stack([(am.fk(q + h * e) - am.fk(q - h * e)) / (2 * h) for e in np.eye(4)])
    np.testing.assert_allclose(am.jacobian(q), fd, atol=1e-8)


def test_inverse_kinematics_reaches_target():
    """IK finds joint angles whose FK is the target."""
    am = ArmModel()
    target = np.array([0.6, 0.2, 0.1])
    q = am.inverse_kinematics(target)
    np.testing.assert_allclose(am.fk(q), target, atol=1e-8)


def test_closed_form_equals_lagrangian_derivation():
    """The closed-form M and C + G equal the rigid-body Lagrangian derivation."""
    am = ArmModel()
    rng = np.random.default_rng(5)
    for q, qd in zip(rng.uniform(-3, 3, (30, 4)), rng.uniform(-3, 3, (30, 4))):
        np.testing.assert_allclose(am.mass(q), np.asarray(am.lagrangian_mass_fn(q)), atol=1e-14)
        np.testing.assert_allclose(
            am.bias(q, qd), np.asarray(am.lagrangian_bias_fn(q, qd)).ravel(), atol=1e-13
        )
