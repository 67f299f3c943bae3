"""`mjnmpc validate --robot FILE`: the rows of an MJCF or URDF arm (`mjnmpc.studies.validate`),
for both drives (`mjnmpc.robot.actuators`): a motor drive's derived twin against MuJoCo with the
paper arm's rows, a loop drive's twin and loop model against the plant's loop; the capsules'
distances and their enclosure of the links."""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np

from mjnmpc._mujoco import mujoco
from mjnmpc.sim.plant import build_model
from mjnmpc.studies.validation import (
    PREDICTION_TOL,
    ValidationRow,
    _distance_row,
    _draw_ranges,
    _dynamics_rows,
    _motor_scales,
    _prediction_rows,
    _row,
)
from mjnmpc.world.obstacles import SphereObstacle

__all__ = ["mjcf_rows"]


def mjcf_rows(robot, rng, samples, period, substeps) -> list[ValidationRow]:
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
    lo, hi = _draw_ranges(pm)
    ctrl, speed = _motor_scales(pm)
    losses = np.asarray(tw.frictionloss, dtype=float)
    friction = losses if np.any(losses) else None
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
