"""Cross-validation of the analytic model (`mjnmpc.model`) against MuJoCo (`mjnmpc.sim.plant`).

Each row compares one quantity over random states and reports the max absolute and relative
error with a tolerance and a verdict. Rows without a tolerance are informative: the paper's Eq.
(12) approximation and the appendix as printed.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, replace
from typing import Any

import numpy as np

from mjnmpc._mujoco import mujoco
from mjnmpc.model import ArmModel
from mjnmpc.model.distance import capsule_sphere_distance
from mjnmpc.model.dynamics import DRY_FRICTION_SMOOTHING
from mjnmpc.robot import arm4dof as mjcf
from mjnmpc.robot.params import PAPER_ARM, ArmParams
from mjnmpc.sim.plant import build_model
from mjnmpc.world.obstacles import SphereObstacle

__all__ = ["ValidationRow", "cross_validate", "format_report"]

# One-step prediction tolerance for the second-order predictor [rad, rad/s]. Both sides integrate
# the same ODE with RK4 (MuJoCo at 1 ms, the predictor at T/substeps); the difference is the
# predictor's truncation error, O(h^4) over the period with h = T/substeps. Measured from
# random states up to the no-load speeds: 3.6e-7 with 4 substeps (h = 0.125 s), 2.3e-8 with 8.
# 1e-6 holds for the default 4 and still catches any modelling error: a 1 % inertia error
# shows as ~1e-4.
PREDICTION_TOL = 1e-6

# The plant's timestep (#15 item 3): the closed-loop tool path at the default step against a 10x
# finer one, over the first TIMESTEP_RUN_S of paper-on-path (collision-free: min clearance 172 mm
# at da2dc0b), tolerance 0.1 mm (the README's figures). The first 5 s cost ~1.5 s at 1 ms
# (50 000 fine steps), ~0.2 s at 10 ms. They are free motion: the error there is 1.8e-14 m
# (1 ms vs 0.1 ms) and 3.1e-13 m (10 ms vs 1 ms); over the whole 56 s run it peaks on the approach
# to the sphere (t = 35 s) at 9.5e-10 m and 3.1e-10 m: a short run's verdict is the whole run's
# for collision-free motion (``timestep_row(None)`` runs it all). A run that touches an obstacle
# is another matter: contact makes the path depend on the step at every step tried
# (paper-workspace at da2dc0b grazes a sphere for 17 ms: 1 ms vs 0.1 ms differ by 0.21 mm).
TIMESTEP_TOL = 1e-4  # [m]
TIMESTEP_RUN_S = 5.0  # [s]
TIMESTEP_SCENARIO = "paper-on-path"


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


def cross_validate(
    arm: ArmParams = PAPER_ARM,
    *,
    samples: int = 100,
    seed: int = 0,
    period: float = 0.5,
    substeps: int = 4,
    robot=None,
    timestep_run: float | None = TIMESTEP_RUN_S,
) -> list[ValidationRow]:
    """Run every comparison; returns the report rows.

    Args:
        arm: The paper arm's parameters (used when ``robot`` is None).
        timestep_run: Length of the paper-on-path closed loop of the timestep row [s] (0: no
            such row; None: the whole run). Paper arm only.
        robot: A `mjnmpc.robot.description.RobotDescription` of an MJCF arm: its derived twin is checked
            against MuJoCo with the same rows and tolerances (the paper arm's own rows -- no-load
            speed, appendix -- are specific to it).
    """
    rng = np.random.default_rng(seed)
    if robot is not None and robot.arm is None:
        return _mjcf_rows(robot, rng, samples, period, substeps)
    return _paper_rows(arm, rng, samples, period, substeps, timestep_run)


def _paper_rows(arm, rng, samples, period, substeps, timestep_run) -> list[ValidationRow]:
    """The paper arm's closed form against MuJoCo, the twin derived from its MJCF, its
    appendix as printed, and the plant's timestep."""
    am = ArmModel(arm)
    model = build_model(arm)
    # Random poses reach below the floor; the analytic model has no contacts, so neither may this.
    model.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONTACT
    data = mujoco.MjData(model)
    wmax = arm.motor.no_load_speed
    qs = rng.uniform(-math.pi, math.pi, (samples, 4))
    qds = rng.uniform(-1, 1, (samples, 4)) * wmax
    vs = rng.uniform(-1, 1, (samples, 4)) * np.asarray(arm.motor.V_max)
    rows = _dynamics_rows(
        am,
        model,
        data,
        mjcf.EE_SITE,
        qs,
        qds,
        vs,
        fk_name="FK (Eq. 1) vs ee_site",
        mass_name="M + J_m/r^2 vs mj_fullM",
        qdd_name="qdd of Eq. 7 vs qacc",
    )
    rows.append(_no_load_row(arm))
    rows.extend(
        _prediction_rows(
            am,
            model,
            data,
            rng,
            samples,
            period,
            substeps,
            _sampler(am, np.full(4, math.pi), wmax, np.asarray(arm.motor.V_max)),
        )
    )
    rows.append(
        _distance_row(
            am,
            arm,
            mjcf.COLLISION_GEOMS,
            rng,
            samples,
            lambda n: rng.uniform(-math.pi, math.pi, (n, 4)),
        )
    )
    rows.extend(_twin_rows(am, model, qs, qds, vs))
    rows.extend(_appendix_rows(am, qs, qds))
    if (timestep_run is None or timestep_run > 0) and arm == PAPER_ARM:
        rows.append(timestep_row(timestep_run))
    return rows


def timestep_row(
    duration: float | None = TIMESTEP_RUN_S,
    scenario: str = TIMESTEP_SCENARIO,
    factor: int = 10,
    timestep: float | None = None,
) -> ValidationRow:
    """The closed loop of ``scenario`` (its first ``duration`` s; None: all) at the default plant timestep
    and at one ``factor`` times finer: the max distance between the two tool paths (the fine
    logs, every 10 ms), against `TIMESTEP_TOL`. The note gives the clearance check's
    resolution at that step: the most any capsule's axis end point moves in one physics step
    at the run's speeds (the mean over each fine-log interval, the max over the run); the
    clearance between two steps can dip below the sampled one by at most half of it plus the
    capsule radius times the joint rotation in that step (also given). ``timestep``: another
    step than the scenario's default [s] (to see what a new default would give)."""
    from mjnmpc.api import load_scenario, run  # the closed loop (CasADi): only for this row

    over = {} if duration is None else {"duration": duration}
    base = load_scenario(
        scenario, over if timestep is None else {**over, "plant.timestep": timestep}
    )
    duration = float(base.duration)
    dt = float(base.timestep)
    fine = load_scenario(scenario, {"duration": duration, "plant.timestep": dt / factor})
    a, b = run(base), run(fine)
    ee_a, ee_b = np.asarray(a.log.ee_fine), np.asarray(b.log.ee_fine)
    n = min(len(ee_a), len(ee_b))
    err = np.linalg.norm(ee_a[:n] - ee_b[:n], axis=1)
    q = np.asarray(a.log.q_fine)
    robot = base.robot
    assert robot is not None  # a loaded scenario has its robot
    pts = np.array([robot.capsule_points(qq) for qq in q])  # (n, K, 2, 3)
    per_fine = max(1, round(0.01 / dt))  # physics steps per fine-log interval (sim.FINE_PERIOD)
    travel = float(np.linalg.norm(np.diff(pts, axis=0), axis=-1).max()) / per_fine
    turn = float(np.abs(np.diff(q, axis=0)).sum(axis=1).max()) / per_fine  # [rad] per step
    radius = float(np.max(robot.capsule_radii))
    scale = float(np.linalg.norm(ee_b[:n], axis=1).max())
    return ValidationRow(
        f"plant timestep {dt * 1e3:g} ms vs {dt * 1e3 / factor:g} ms: tool path",
        n,
        float(err.max()),
        float(err.max() / scale),
        TIMESTEP_TOL,
        False,
        "m",
        note=f"closed loop, first {duration:g} s of {scenario}; clearance check resolution: "
        f"links move <= {travel * 1e6:.3g} um and turn <= {turn * 1e3:.3g} mrad "
        f"(x {radius * 1e3:.3g} mm = {turn * radius * 1e6:.2g} um) per step",
    )


def _sampler(pm, q_half, speed, ctrl):
    """Random states: joints uniform in +-q_half around 0, speeds in +-speed, commands in +-ctrl."""

    def draw(rng):
        return (
            rng.uniform(-1, 1, pm.nq) * q_half,
            rng.uniform(-1, 1, pm.nq) * speed,
            rng.uniform(-1, 1, pm.nq) * ctrl,
        )

    return draw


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


def _mjcf_rows(robot, rng, samples, period, substeps) -> list[ValidationRow]:
    """The derived twin of an MJCF arm against MuJoCo: the same rows and tolerances as the
    paper arm's. Contacts and joint limits are disabled (the twin models neither: random states
    would trip both), and MuJoCo integrates with RK4 at its own timestep for the predictor row."""
    from mjnmpc.model import robot_model

    if robot.is_loop:
        return _arm_rows(robot) + _loop_rows(robot, rng, samples, period)
    pm: Any = robot_model(robot.planner_view())  # an MjcfModel: its twin is read below
    model = build_model(robot.planner_view())
    model.opt.disableflags |= (
        mujoco.mjtDisableBit.mjDSBL_CONTACT | mujoco.mjtDisableBit.mjDSBL_LIMIT
    )
    model.opt.integrator = mujoco.mjtIntegrator.mjINT_RK4
    data = mujoco.MjData(model)
    tw = pm.twin
    ranges = np.asarray(tw.joint_ranges, dtype=float)
    lo = np.where(np.isfinite(ranges[:, 0]), ranges[:, 0], np.where(pm.hinge, -math.pi, -0.2))
    hi = np.where(np.isfinite(ranges[:, 1]), ranges[:, 1], np.where(pm.hinge, math.pi, 0.2))
    ctrl = np.minimum(np.abs(pm.ctrl_range).min(axis=1), 1e3)
    damping = np.asarray(tw.damping, dtype=float)
    speed = np.where(
        damping > 0, np.abs(np.asarray(tw.gear)) * ctrl / np.maximum(damping, 1e-300), 1.0
    )
    speed = np.minimum(speed, 3.0)  # [rad/s or m/s]: the steady speeds the motors reach
    friction = np.asarray(tw.frictionloss, dtype=float)
    friction = friction if np.any(friction) else None
    if friction is not None:  # the twin's tanh stands in for MuJoCo's constraint: like with like
        model.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_FRICTIONLOSS

    def draw_q(n):
        return lo + (hi - lo) * rng.uniform(0, 1, (n, pm.nq))

    qs = draw_q(samples)
    qds = rng.uniform(-1, 1, (samples, pm.nq)) * speed
    vs = rng.uniform(-1, 1, (samples, pm.nq)) * ctrl
    rows = _dynamics_rows(
        pm,
        model,
        data,
        robot.site,
        qs,
        qds,
        vs,
        fk_name=f"FK vs {robot.site}",
        mass_name="M + armature vs mj_fullM",
        qdd_name="qdd of Eq. 7 vs qacc",
        friction=friction,
    )
    if friction is not None:
        data.qfrc_applied[:] = 0.0

    def draw(r):
        return draw_q(1)[0], rng.uniform(-1, 1, pm.nq) * speed, rng.uniform(-1, 1, pm.nq) * ctrl

    predicted = _prediction_rows(pm, model, data, rng, samples, period, substeps, draw)
    if friction is not None:  # MuJoCo steps without it: the RK4 row is informative
        predicted[0] = replace(predicted[0], tolerance=None, note="MuJoCo without frictionloss")
    rows.extend(predicted)
    rows.append(
        _distance_row(
            pm, None, robot.capsule_geoms, rng, samples, draw_q, robot=robot.planner_view()
        )
    )
    if robot.collision_geoms != robot.capsule_geoms and robot.collision_geoms:
        rows.append(_enclosure_row(pm, robot.planner_view(), rng, samples, draw_q))
    return _arm_rows(robot) + rows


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
    return ValidationRow(
        "no-load speed at V_max vs r K_T V/R_a/(B_m+K_E K_T/R_a)",
        4,
        float(np.abs(np.array(measured) - expected).max()),
        float(rel.max()),
        5e-3,
        True,
        "rad/s",
        note="speeds " + ", ".join(f"{w:.4f}" for w in measured),
    )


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


def _twin_rows(am, model, qs, qds, vs):
    """The closed form against the twin derived from the arm's own MJCF (the generated
    ``models/arm4dof.xml``): the paper's model is a special case of the derived one."""
    from mjnmpc.model.mjcf_model import MjcfModel
    from mjnmpc.model.mjcf_twin import derive_twin

    tw = MjcfModel(derive_twin(model, mjcf.EE_SITE, source="models/arm4dof.xml"))
    pairs = [
        ("FK", [am.fk(q) for q in qs], [tw.fk(q) for q in qs], False, "m"),
        (
            "capsule end points",
            [am.capsule_points(q) for q in qs],
            [tw.capsule_points(q) for q in qs],
            False,
            "m",
        ),
        ("M", [am.mass(q) for q in qs], [tw.mass(q) for q in qs], True, "kg m^2"),
        (
            "C + G",
            [am.bias(q, qd) for q, qd in zip(qs, qds)],
            [tw.bias(q, qd) for q, qd in zip(qs, qds)],
            True,
            "N m",
        ),
        (
            "qdd",
            [am.qdd(q, qd, v) for q, qd, v in zip(qs, qds, vs)],
            [tw.qdd(q, qd, v) for q, qd, v in zip(qs, qds, vs)],
            True,
            "rad/s^2",
        ),
    ]
    return [
        _row(
            f"closed form vs twin derived from MJCF: {name}",
            a,
            b,
            1e-12,
            relative=rel,
            unit=unit,
            note="RNEA/CRBA of the compiled models/arm4dof.xml" if name == "M" else "",
        )
        for name, a, b, rel, unit in pairs
    ]


def _appendix_rows(am, qs, qds):
    m_d = [am.mass(q) for q in qs]
    m_p = [np.asarray(am.appendix_mass_fn(q)) for q in qs]
    g_d = [np.asarray(am.gravity_fn(q)).ravel() for q in qs]
    g_p = [np.asarray(am.appendix_gravity_fn(q)).ravel() for q in qs]
    c_d = [np.asarray(am.coriolis_fn(q, qd)).ravel() for q, qd in zip(qs, qds)]
    c_p = [np.asarray(am.appendix_coriolis_fn(q, qd)).ravel() for q, qd in zip(qs, qds)]
    return [
        _row(
            "appendix (A.2) M as printed vs derived",
            m_p,
            m_d,
            None,
            relative=True,
            unit="kg m^2",
            note="typos in M(2,2), M(2,3), M(2,4): see README",
        ),
        _row(
            "appendix (A.1) G as printed vs derived",
            g_p,
            g_d,
            None,
            relative=True,
            unit="N m",
            note="matches: only G(1,2) is mislabelled",
        ),
        _row(
            "appendix (A.3) C as printed vs derived",
            c_p,
            c_d,
            None,
            relative=True,
            unit="N m",
            note="C(1) lacks theta_dot_1; C(2..4) garbled",
        ),
    ]


def format_report(rows: list[ValidationRow]) -> str:
    """A fixed-width table of the rows."""
    head = f"{'quantity':<58} {'n':>4} {'max abs':>10} {'max rel':>10} {'tol':>9}  verdict"
    lines = [head, "-" * len(head)]
    for r in rows:
        tol = "-" if r.tolerance is None else f"{r.tolerance:.0e}{'r' if r.relative else 'a'}"
        lines.append(
            f"{r.quantity:<58} {r.samples:>4} {r.max_abs_error:>10.2e} "
            f"{r.max_rel_error:>10.2e} {tol:>9}  {r.verdict}"
        )
        if r.note:
            lines.append(f"{'':<4}{r.note} [{r.unit}]")
    return "\n".join(lines)


# -- arms as they come: the loop drive (mjnmpc.robot.actuators) ------------------------------------
def _arm_rows(robot) -> list[ValidationRow]:
    """An informative row saying how the file was read: its drive, what was frozen and fitted."""
    setup, drive = robot.setup, robot.drive
    parts = [drive.reason if drive is not None else ""]
    if drive is not None and drive.is_loop:
        parts.append(f"loop omega = {drive.omega:.3g} rad/s, zeta = {drive.zeta:g}")
    if setup is not None and setup.summary():
        parts.append(setup.summary())
    note = "; ".join(p for p in parts if p)
    if not note:
        return []
    kind = drive.kind if drive is not None else "motor"
    return [ValidationRow(f"arm as read: {kind} drive", 1, 0.0, 0.0, None, False, "-", note=note)]


def _operating_states(robot, pm, rng, n: int):
    """States where the planner operates: joints in their set-point range, speeds up to
    0.3 rad/s (or m/s; the robot's Eq. 14 bounds if lower), set-points within 0.05 rad."""
    lo, hi = np.asarray(pm.ctrl_range, dtype=float).T
    speed = np.full(pm.nq, 0.3)
    if robot.max_joint_speed is not None:
        speed = np.minimum(speed, np.asarray(robot.max_joint_speed, dtype=float))
    qs = lo + (hi - lo) * rng.uniform(0, 1, (n, pm.nq))
    qds = rng.uniform(-1, 1, (n, pm.nq)) * speed
    rs = np.clip(qs + rng.uniform(-0.05, 0.05, (n, pm.nq)), lo, hi)
    return qs, qds, rs


def _loop_rows(robot, rng, samples: int, period: float) -> list[ValidationRow]:
    """A loop-driven arm: the twin's kinematics and dynamics against MuJoCo, the loop's
    acceleration in the plant against its law, the planner's one-period prediction against the
    plant's loop (friction off: like with like; and as the plant has it), the capsules."""
    from mjnmpc.model import robot_model
    from mjnmpc.robot.actuators import JointLoop

    view = robot.planner_view()
    pm = robot_model(view)
    model = build_model(view, timestep=robot.drive.timestep)
    off = mujoco.mjtDisableBit
    model.opt.disableflags |= off.mjDSBL_CONTACT | off.mjDSBL_LIMIT
    friction = model.dof_frictionloss.copy()
    model.dof_frictionloss[:] = 0.0
    data = mujoco.MjData(model)
    loop = JointLoop(model, robot.drive)
    qs, qds, rs = _operating_states(robot, pm, rng, samples)
    rows = _twin_state_rows(pm, model, data, robot.site, qs, qds)
    row, free = _loop_acceleration_row(pm, model, data, loop, qs, qds, rs)
    rows.append(row)
    states = (qs[free], qds[free], rs[free])
    rows.append(_loop_prediction_row(pm, model, data, loop, states, period, None))
    if np.any(friction):
        model.dof_frictionloss[:] = friction
        rows.append(_loop_prediction_row(pm, model, data, loop, states, period, friction))

    def draw_q(n):
        lo, hi = np.asarray(pm.ctrl_range, dtype=float).T
        return lo + (hi - lo) * rng.uniform(0, 1, (n, pm.nq))

    rows.append(_distance_row(pm, None, robot.capsule_geoms, rng, samples, draw_q, robot=view))
    if robot.collision_geoms and robot.collision_geoms != robot.capsule_geoms:
        rows.append(_enclosure_row(pm, view, rng, samples, draw_q))
    return rows


def _loop_acceleration_row(pm, model, data, loop, qs, qds, rs):
    """The plant's loop makes qacc its law's acceleration (one mj_step1/mj_step2); states with a
    torque at its limit (where it cannot) are left out, and counted. Returns (row, kept)."""
    acc_m, acc_a, free = [], [], []
    for q, qd, r in zip(qs, qds, rs):
        mujoco.mj_resetData(model, data)
        data.qpos[:], data.qvel[:] = q, qd
        mujoco.mj_step1(model, data)
        tau = loop.set_ctrl(data, r)
        free.append(not np.any(np.abs(tau) >= loop.limit))
        acc_a.append(pm.qdd(q, qd, r))
        mujoco.mj_step2(model, data)
        # the acceleration the integrator applied (qacc itself is the explicit one, before
        # Euler's implicit damping)
        acc_m.append((data.qvel - qd) / model.opt.timestep)
    kept = np.asarray(free, dtype=bool)
    if not kept.any():  # every state at a torque limit: compare them all (and fail)
        kept[:] = True
    n = len(qs)
    note = f"{n - int(kept.sum())} of {n} states with a torque at its limit left out"
    row = _row(
        "loop acceleration vs the plant's (qvel change / h)",
        np.array(acc_a)[kept],
        np.array(acc_m)[kept],
        1e-8,
        relative=True,
        unit="rad/s^2",
        note=note,
    )
    return row, kept


def _loop_prediction_row(pm, model, data, loop, states, period: float, friction):
    """The planner's step over ``period`` against the plant's loop over as many physics steps."""
    steps = round(period / model.opt.timestep)
    step = pm.step_fn("rk4", period)
    truth, pred = [], []
    for q, qd, r in zip(*states):
        mujoco.mj_resetData(model, data)
        data.qpos[:], data.qvel[:] = q, qd
        for _ in range(steps):
            mujoco.mj_step1(model, data)
            loop.set_ctrl(data, r)
            mujoco.mj_step2(model, data)
        truth.append(np.concatenate([data.qpos, data.qvel]))
        pred.append(np.asarray(step(np.concatenate([q, qd]), r)).ravel())
    label = "friction off" if friction is None else "frictionloss as in the plant"
    return _row(
        f"loop predictor vs the plant's loop, T = {period} s ({label})",
        pred,
        truth,
        PREDICTION_TOL if friction is None else None,
        relative=False,
        unit="rad, rad/s",
        note="the loop's exact discrete law"
        if friction is None
        else f"frictionloss up to {np.max(friction):.3g} N m: a constraint in MuJoCo, not modelled",
    )


def _twin_state_rows(pm, model, data, site_name, qs, qds) -> list[ValidationRow]:
    """FK, Jacobian, M + armature and C + G of the twin against MuJoCo."""
    site = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, site_name)
    out: dict[str, list] = {k: [] for k in ("fk", "fkm", "j", "jm", "m", "mm", "b", "bm")}
    for q, qd in zip(qs, qds):
        data.qpos[:], data.qvel[:] = q, qd
        mujoco.mj_forward(model, data)
        out["fk"].append(pm.fk(q))
        out["fkm"].append(data.site_xpos[site].copy())
        jp = np.zeros((3, model.nv))
        mujoco.mj_jacSite(model, data, jp, None, site)
        out["j"].append(pm.jacobian(q))
        out["jm"].append(jp)
        full = np.zeros((model.nv, model.nv))
        mujoco.mj_fullM(model, data, full)
        out["m"].append(pm.mass(q) + np.diag(pm.armature))
        out["mm"].append(full)
        out["b"].append(pm.bias(q, qd))
        out["bm"].append(data.qfrc_bias.copy())
    return [
        _row(f"FK vs {site_name}", out["fk"], out["fkm"], 1e-12, relative=False, unit="m"),
        _row("Jacobian vs mj_jacSite", out["j"], out["jm"], 1e-12, relative=False, unit="m/rad"),
        _row("M + armature vs mj_fullM", out["m"], out["mm"], 1e-10, relative=True, unit="kg m^2"),
        _row("C + G vs qfrc_bias", out["b"], out["bm"], 1e-8, relative=True, unit="N m"),
    ]


def _enclosure_row(pm, robot, rng, samples: int, draw_q) -> ValidationRow:
    """The capsules hold the links: each sphere's clearance from the capsules is at most its
    clearance from the links' own geoms (MuJoCo's distances), over random postures and
    spheres near the arm."""
    spheres = [
        SphereObstacle(rng.uniform(-0.8, 0.8, 3), rng.uniform(0.02, 0.1), name=f"s{i}")
        for i in range(3)
    ]
    m2 = build_model(robot, spheres)
    d2 = mujoco.MjData(m2)
    geoms = [mujoco.mj_name2id(m2, mujoco.mjtObj.mjOBJ_GEOM, g) for g in robot.collision_geoms]
    caps = [mujoco.mj_name2id(m2, mujoco.mjtObj.mjOBJ_GEOM, g) for g in robot.capsule_geoms]
    obs = [mujoco.mj_name2id(m2, mujoco.mjtObj.mjOBJ_GEOM, f"obstacle_{i}") for i in range(3)]
    excess, overshoot = [], []
    for _ in range(samples):
        d2.qpos[:] = draw_q(1)[0]
        mujoco.mj_forward(m2, d2)
        for o in obs:
            real = min(mujoco.mj_geomDistance(m2, d2, g, o, 10.0, None) for g in geoms)
            cap = min(mujoco.mj_geomDistance(m2, d2, g, o, 10.0, None) for g in caps)
            excess.append([max(cap - real, 0.0)])
            overshoot.append(real - cap)
    note = (
        f"mean margin of the capsules {np.mean(overshoot) * 1e3:.1f} mm (capsule vs link clearance)"
    )
    return _row(
        "capsule clearance <= link clearance (enclosing)",
        excess,
        np.zeros((len(excess), 1)),
        1e-9,
        relative=False,
        unit="m",
        note=note,
    )
