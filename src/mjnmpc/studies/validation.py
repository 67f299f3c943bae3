"""The pieces of `mjnmpc.studies.validate`'s report: a row (`ValidationRow`), its errors, and
the rows every model shares (kinematics and dynamics against MuJoCo, the one-period predictors,
the capsule distances)."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from mjnmpc._mujoco import mujoco
from mjnmpc.model.distance import capsule_sphere_distance
from mjnmpc.model.dynamics import DRY_FRICTION_SMOOTHING
from mjnmpc.sim.plant import build_model
from mjnmpc.world.obstacles import SphereObstacle

__all__ = ["ValidationRow", "PREDICTION_TOL"]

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


def _dynamics_rows(
    pm, model, data, site_name, qs, qds, vs, *, fk_name, mass_name, qdd_name, friction=None
):
    """FK, Jacobian, M + armature, bias and qdd of the planner's model vs MuJoCo. ``friction``:
    the planner's smooth dry friction f tanh(qd / eps), applied in MuJoCo (whose frictionloss,
    a constraint, the caller disables) so that qdd compares like with like."""
    site = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, site_name)
    armature = np.asarray(pm.armature)
    to_ctrl = getattr(getattr(pm, "twin", None), "to_mujoco_ctrl", lambda v: v)
    fk_a, fk_m, jac_a, jac_m, m_a, m_m, b_a, b_m, qdd_a, qdd_m = ([] for _ in range(10))
    for q, qd, v in zip(qs, qds, vs):
        data.qpos[:] = q
        data.qvel[:] = qd
        data.ctrl[:] = to_ctrl(v)
        if friction is not None:
            data.qfrc_applied[:] = -friction * np.tanh(qd / DRY_FRICTION_SMOOTHING)
        mujoco.mj_forward(model, data)
        fk_a.append(pm.fk(q))
        fk_m.append(data.site_xpos[site].copy())
        jp = np.zeros((3, model.nv))
        mujoco.mj_jacSite(model, data, jp, None, site)
        jac_a.append(pm.jacobian(q))
        jac_m.append(jp)
        full = np.zeros((model.nv, model.nv))
        mujoco.mj_fullM(model, data, full)
        m_a.append(pm.mass(q) + np.diag(armature))
        m_m.append(full)
        b_a.append(pm.bias(q, qd))
        b_m.append(data.qfrc_bias.copy())
        qdd_a.append(pm.qdd(q, qd, v))
        qdd_m.append(data.qacc.copy())
    return [
        _row(fk_name, fk_a, fk_m, 1e-12, relative=False, unit="m"),
        _row("Jacobian vs mj_jacSite", jac_a, jac_m, 1e-12, relative=False, unit="m/rad"),
        _row(mass_name, m_a, m_m, 1e-10, relative=True, unit="kg m^2"),
        _row("C + G vs qfrc_bias", b_a, b_m, 1e-8, relative=True, unit="N m"),
        _row(qdd_name, qdd_a, qdd_m, 1e-8, relative=True, unit="rad/s^2"),
    ]


def _draw_ranges(pm: Any) -> tuple[np.ndarray, np.ndarray]:
    """Where random joint positions are drawn: the ranges, +-pi (hinges) or +-0.2 m if free."""
    ranges = np.asarray(pm.twin.joint_ranges, dtype=float)
    lo = np.where(np.isfinite(ranges[:, 0]), ranges[:, 0], np.where(pm.hinge, -math.pi, -0.2))
    hi = np.where(np.isfinite(ranges[:, 1]), ranges[:, 1], np.where(pm.hinge, math.pi, 0.2))
    return lo, hi


def _motor_scales(pm: Any) -> tuple[np.ndarray, np.ndarray]:
    """(commands, speeds) to draw from for a motor arm: its control bounds (at most 1e3) and
    the steady speeds its motors reach, gear ctrl / damping, at most 3 rad/s (or m/s)."""
    tw = pm.twin
    ctrl = np.minimum(np.abs(pm.ctrl_range).min(axis=1), 1e3)
    damping = np.asarray(tw.damping, dtype=float)
    speed = np.where(
        damping > 0, np.abs(np.asarray(tw.gear)) * ctrl / np.maximum(damping, 1e-300), 1.0
    )
    return ctrl, np.minimum(speed, 3.0)


def _prediction_rows(am, model, data, rng, samples, period, substeps, draw):
    n_steps = round(period / model.opt.timestep)
    nq = am.nq
    rk4 = am.step_fn("rk4", period, substeps)
    eq12 = am.step_fn("eq12", period)
    to_ctrl = getattr(getattr(am, "twin", None), "to_mujoco_ctrl", lambda v: v)
    truth, pred_rk4, pred_eq12 = [], [], []
    for _ in range(samples):
        q, qd, v = draw(rng)
        mujoco.mj_resetData(model, data)
        data.qpos[:] = q
        data.qvel[:] = qd
        data.ctrl[:] = to_ctrl(v)
        mujoco.mj_step(model, data, n_steps)
        truth.append(np.concatenate([data.qpos, data.qvel]))
        x0 = np.concatenate([q, qd])
        pred_rk4.append(np.asarray(rk4(x0, v)).ravel())
        pred_eq12.append(np.asarray(eq12(x0, v)).ravel())
    states = np.array(truth)
    return [
        _row(
            f"RK4 predictor ({substeps} substeps) vs MuJoCo, T = {period} s",
            pred_rk4,
            states,
            PREDICTION_TOL,
            relative=False,
            unit="rad, rad/s",
            note="integrator difference only",
        ),
        _row(
            f"Eq. 12 predictor vs MuJoCo, theta after T = {period} s",
            np.array(pred_eq12)[:, :nq],
            states[:, :nq],
            None,
            relative=False,
            unit="rad",
            note="the paper's approximation (no inertia)",
        ),
    ]


def _distance_row(am, arm, geom_names, rng, samples, draw_q, robot=None):
    import casadi as ca

    a, b, c = ca.SX.sym("a", 3), ca.SX.sym("b", 3), ca.SX.sym("c", 3)
    r, rc = ca.SX.sym("r"), ca.SX.sym("rc")
    f = ca.Function("d", [a, b, c, rc, r], [capsule_sphere_distance(a, b, rc, c, r)])
    spheres = [
        SphereObstacle(rng.uniform(-0.9, 0.9, 3), rng.uniform(0.03, 0.2), name=f"s{i}")
        for i in range(3)
    ]
    m2 = build_model(robot if robot is not None else arm, spheres)
    d2 = mujoco.MjData(m2)
    ana, mj = [], []
    geoms = [mujoco.mj_name2id(m2, mujoco.mjtObj.mjOBJ_GEOM, g) for g in geom_names]
    obs = [mujoco.mj_name2id(m2, mujoco.mjtObj.mjOBJ_GEOM, f"obstacle_{i}") for i in range(3)]
    radii = np.asarray(am.capsule_radii, dtype=float)
    for _ in range(samples):
        q = draw_q(1)[0]
        d2.qpos[:] = q
        mujoco.mj_forward(m2, d2)
        caps = am.capsule_points(q)
        row_a, row_m = [], []
        for k, g in enumerate(geoms):
            for i, o in enumerate(obs):
                row_a.append(
                    float(f(caps[k, 0], caps[k, 1], spheres[i].centre, radii[k], spheres[i].radius))
                )
                row_m.append(mujoco.mj_geomDistance(m2, d2, g, o, 10.0, None))
        ana.append(row_a)
        mj.append(row_m)
    return _row(
        "capsule-sphere distance vs mj_geomDistance",
        ana,
        mj,
        1e-10,
        relative=False,
        unit="m",
        note=f"signed; {len(geoms) * 3} pairs per state",
    )
