"""Cross-validation of the analytic model (`mjnmpc.model`) against MuJoCo (`mjnmpc.sim.plant`).

Each row compares one quantity over random states and reports the max absolute and relative
error with a tolerance and a verdict. Rows without a tolerance are informative: the paper's Eq.
(12) approximation and the appendix as printed. The rows are made in `mjnmpc.studies.validation`
(those every model shares) and `mjnmpc.studies.validate_arm` (an MJCF or URDF arm's).
"""

from __future__ import annotations

import math

import numpy as np

from mjnmpc._mujoco import mujoco
from mjnmpc.model import ArmModel
from mjnmpc.robot import arm4dof as mjcf
from mjnmpc.robot.description import RobotDescription
from mjnmpc.robot.params import PAPER_ARM, ArmParams
from mjnmpc.sim.plant import build_model
from mjnmpc.studies.validate_arm import mjcf_rows
from mjnmpc.studies.validation import (
    PREDICTION_TOL,
    ValidationRow,
    _distance_row,
    _dynamics_rows,
    _prediction_rows,
    _row,
)

__all__ = ["PREDICTION_TOL", "ValidationRow", "cross_validate", "format_report", "timestep_row"]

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


def cross_validate(
    arm: ArmParams = PAPER_ARM,
    *,
    samples: int = 100,
    seed: int = 0,
    period: float = 0.5,
    substeps: int = 4,
    robot: RobotDescription | None = None,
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
        return mjcf_rows(robot, rng, samples, period, substeps)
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
