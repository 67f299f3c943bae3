"""Cross-validation of the analytic model (`mjnmpc.model`) against MuJoCo (`mjnmpc.plant`).

Each row compares one quantity over random states and reports the max absolute and relative
error with a tolerance and a verdict. Rows without a tolerance are informative: the paper's Eq.
(12) approximation and the appendix as printed.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import mujoco
import numpy as np

from mjnmpc import mjcf
from mjnmpc.model import ArmModel
from mjnmpc.model.distance import capsule_sphere_distance
from mjnmpc.obstacles import SphereObstacle
from mjnmpc.params import PAPER_ARM, ArmParams
from mjnmpc.plant import build_model

__all__ = ["ValidationRow", "cross_validate", "format_report"]

# One-step prediction tolerance for the second-order predictor [rad, rad/s]. Both sides integrate
# the same ODE with RK4 (MuJoCo at 1 ms, the predictor at T/substeps); the difference is the
# predictor's truncation error, O(h^4) over the period with h = T/substeps. Measured from
# random states up to the no-load speeds: 3.6e-7 with 4 substeps (h = 0.125 s), 2.3e-8 with 8.
# 1e-6 holds for the default 4 and still catches any modelling error: a 1 % inertia error
# shows as ~1e-4.
PREDICTION_TOL = 1e-6


@dataclass(frozen=True)
class ValidationRow:
    """One line of the report. ``tolerance`` None means informative (always passes)."""

    quantity: str
    samples: int
    max_abs_error: float
    max_rel_error: float
    tolerance: float | None
    relative: bool
    unit: str
    note: str = ""

    @property
    def passed(self) -> bool:
        if self.tolerance is None:
            return True
        err = self.max_rel_error if self.relative else self.max_abs_error
        return bool(err <= self.tolerance)

    @property
    def verdict(self) -> str:
        return "info" if self.tolerance is None else ("ok" if self.passed else "FAIL")

    def to_dict(self) -> dict:
        d = asdict(self)
        d["verdict"] = self.verdict
        return d


def _errors(a: np.ndarray, b: np.ndarray) -> tuple[float, float]:
    """Max abs error and max relative error (per sample, inf-norm over the sample's scale)."""
    a = np.asarray(a, dtype=float).reshape(len(a), -1)
    b = np.asarray(b, dtype=float).reshape(len(b), -1)
    diff = np.abs(a - b).max(axis=1)
    scale = np.maximum(np.abs(b).max(axis=1), 1e-300)
    return float(diff.max()), float((diff / scale).max())


def _row(name, a, b, tol, *, relative, unit, note=""):
    ab, rel = _errors(a, b)
    return ValidationRow(name, len(a), ab, rel, tol, relative, unit, note)


def cross_validate(arm: ArmParams = PAPER_ARM, *, samples: int = 100, seed: int = 0,
                   period: float = 0.5, substeps: int = 4) -> list[ValidationRow]:
    """Run every comparison; returns the report rows."""
    rng = np.random.default_rng(seed)
    am = ArmModel(arm)
    model = build_model(arm)
    # Random poses reach below the floor; the analytic model has no contacts, so neither may this.
    model.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONTACT
    data = mujoco.MjData(model)
    site = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, mjcf.EE_SITE)
    vmax = np.asarray(arm.motor.V_max)
    wmax = arm.motor.no_load_speed
    qs = rng.uniform(-math.pi, math.pi, (samples, 4))
    qds = rng.uniform(-1, 1, (samples, 4)) * wmax
    vs = rng.uniform(-1, 1, (samples, 4)) * vmax
    armature = np.asarray(arm.motor.armature)

    fk_a, fk_m, jac_a, jac_m, m_a, m_m, b_a, b_m, qdd_a, qdd_m = ([] for _ in range(10))
    for q, qd, v in zip(qs, qds, vs):
        data.qpos[:] = q
        data.qvel[:] = qd
        data.ctrl[:] = v
        mujoco.mj_forward(model, data)
        fk_a.append(am.fk(q))
        fk_m.append(data.site_xpos[site].copy())
        jp = np.zeros((3, model.nv))
        mujoco.mj_jacSite(model, data, jp, None, site)
        jac_a.append(am.jacobian(q))
        jac_m.append(jp)
        full = np.zeros((model.nv, model.nv))
        mujoco.mj_fullM(model, data, full)
        m_a.append(am.mass(q) + np.diag(armature))
        m_m.append(full)
        b_a.append(am.bias(q, qd))
        b_m.append(data.qfrc_bias.copy())
        qdd_a.append(am.qdd(q, qd, v))
        qdd_m.append(data.qacc.copy())
    rows = [
        _row("FK (Eq. 1) vs ee_site", fk_a, fk_m, 1e-12, relative=False, unit="m"),
        _row("Jacobian vs mj_jacSite", jac_a, jac_m, 1e-12, relative=False, unit="m/rad"),
        _row("M + J_m/r^2 vs mj_fullM", m_a, m_m, 1e-10, relative=True, unit="kg m^2"),
        _row("C + G vs qfrc_bias", b_a, b_m, 1e-8, relative=True, unit="N m"),
        _row("qdd of Eq. 7 vs qacc", qdd_a, qdd_m, 1e-8, relative=True, unit="rad/s^2"),
    ]
    rows.append(_no_load_row(arm))
    rows.extend(_prediction_rows(am, model, data, rng, samples, period, substeps))
    rows.append(_distance_row(am, model, arm, rng, samples))
    rows.extend(_appendix_rows(am, qs, qds))
    return rows


def _no_load_row(arm: ArmParams) -> ValidationRow:
    """Each joint alone at +V_max, gravity off, after 12 motor time constants."""
    model = build_model(arm)
    model.opt.gravity[:] = 0
    model.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONTACT
    model.opt.timestep = 2e-3
    data = mujoco.MjData(model)
    expected = arm.motor.no_load_speed
    measured = []
    for j in range(4):
        mujoco.mj_resetData(model, data)
        data.qpos[:] = [0.0, 0.0, 0.0, 0.0]
        data.ctrl[:] = 0
        data.ctrl[j] = arm.motor.V_max[j]
        mujoco.mj_step(model, data, 20000)  # 40 s; time constant ~3.3 s
        measured.append(data.qvel[j])
    rel = np.abs(np.array(measured) - expected) / expected
    return ValidationRow("no-load speed at V_max vs r K_T V/R_a/(B_m+K_E K_T/R_a)", 4,
                         float(np.abs(np.array(measured) - expected).max()), float(rel.max()),
                         5e-3, True, "rad/s",
                         note="speeds " + ", ".join(f"{w:.4f}" for w in measured))


def _prediction_rows(am, model, data, rng, samples, period, substeps):
    n_steps = round(period / model.opt.timestep)
    wmax = am.arm.motor.no_load_speed
    vmax = np.asarray(am.arm.motor.V_max)
    rk4 = am.step_fn("rk4", period, substeps)
    eq12 = am.step_fn("eq12", period)
    truth, pred_rk4, pred_eq12 = [], [], []
    for _ in range(samples):
        q = rng.uniform(-math.pi, math.pi, 4)
        qd = rng.uniform(-1, 1, 4) * wmax
        v = rng.uniform(-1, 1, 4) * vmax
        mujoco.mj_resetData(model, data)
        data.qpos[:] = q
        data.qvel[:] = qd
        data.ctrl[:] = v
        mujoco.mj_step(model, data, n_steps)
        truth.append(np.concatenate([data.qpos, data.qvel]))
        x0 = np.concatenate([q, qd])
        pred_rk4.append(np.asarray(rk4(x0, v)).ravel())
        pred_eq12.append(np.asarray(eq12(x0, v)).ravel())
    truth = np.array(truth)
    return [
        _row(f"RK4 predictor ({substeps} substeps) vs MuJoCo, T = {period} s", pred_rk4, truth,
             PREDICTION_TOL, relative=False, unit="rad, rad/s",
             note="integrator difference only"),
        _row(f"Eq. 12 predictor vs MuJoCo, theta after T = {period} s",
             np.array(pred_eq12)[:, :4], truth[:, :4], None, relative=False, unit="rad",
             note="the paper's approximation (no inertia)"),
    ]


def _distance_row(am, model, arm, rng, samples):
    import casadi as ca

    a, b, c = ca.SX.sym("a", 3), ca.SX.sym("b", 3), ca.SX.sym("c", 3)
    r = ca.SX.sym("r")
    f = ca.Function("d", [a, b, c, r], [capsule_sphere_distance(a, b, arm.capsule_radius, c, r)])
    spheres = [SphereObstacle(rng.uniform(-0.9, 0.9, 3), rng.uniform(0.03, 0.2), name=f"s{i}")
               for i in range(3)]
    m2 = build_model(arm, spheres)
    d2 = mujoco.MjData(m2)
    ana, mj = [], []
    geoms = [mujoco.mj_name2id(m2, mujoco.mjtObj.mjOBJ_GEOM, g) for g in mjcf.COLLISION_GEOMS]
    obs = [mujoco.mj_name2id(m2, mujoco.mjtObj.mjOBJ_GEOM, f"obstacle_{i}") for i in range(3)]
    for _ in range(samples):
        q = rng.uniform(-math.pi, math.pi, 4)
        d2.qpos[:] = q
        mujoco.mj_forward(m2, d2)
        pts = am.points(q)
        row_a, row_m = [], []
        for k, g in enumerate(geoms):
            for i, o in enumerate(obs):
                row_a.append(float(f(pts[k], pts[k + 1], spheres[i].centre, spheres[i].radius)))
                row_m.append(mujoco.mj_geomDistance(m2, d2, g, o, 10.0, None))
        ana.append(row_a)
        mj.append(row_m)
    return _row("capsule-sphere distance vs mj_geomDistance", ana, mj, 1e-10, relative=False,
                unit="m", note="signed; 9 pairs per state")


def _appendix_rows(am, qs, qds):
    m_d = [am.mass(q) for q in qs]
    m_p = [np.asarray(am.appendix_mass_fn(q)) for q in qs]
    g_d = [np.asarray(am.gravity_fn(q)).ravel() for q in qs]
    g_p = [np.asarray(am.appendix_gravity_fn(q)).ravel() for q in qs]
    c_d = [np.asarray(am.coriolis_fn(q, qd)).ravel() for q, qd in zip(qs, qds)]
    c_p = [np.asarray(am.appendix_coriolis_fn(q, qd)).ravel() for q, qd in zip(qs, qds)]
    return [
        _row("appendix (A.2) M as printed vs derived", m_p, m_d, None, relative=True,
             unit="kg m^2", note="typos in M(2,2), M(2,3), M(2,4): see README"),
        _row("appendix (A.1) G as printed vs derived", g_p, g_d, None, relative=True,
             unit="N m", note="matches: only G(1,2) is mislabelled"),
        _row("appendix (A.3) C as printed vs derived", c_p, c_d, None, relative=True,
             unit="N m", note="C(1) lacks theta_dot_1; C(2..4) garbled"),
    ]


def format_report(rows: list[ValidationRow]) -> str:
    """A fixed-width table of the rows."""
    head = f"{'quantity':<58} {'n':>4} {'max abs':>10} {'max rel':>10} {'tol':>9}  verdict"
    lines = [head, "-" * len(head)]
    for r in rows:
        tol = "-" if r.tolerance is None else f"{r.tolerance:.0e}{'r' if r.relative else 'a'}"
        lines.append(f"{r.quantity:<58} {r.samples:>4} {r.max_abs_error:>10.2e} "
                     f"{r.max_rel_error:>10.2e} {tol:>9}  {r.verdict}")
        if r.note:
            lines.append(f"{'':<4}{r.note} [{r.unit}]")
    return "\n".join(lines)
