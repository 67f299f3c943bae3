"""What drives an MJCF arm and what holds it between samples (`Drive`), chosen from the arm by a
documented rule (`choose_drive`). MuJoCo and numpy; no CasADi.

Two drives:

- ``"motor"``: the planner plans the actuators' own controls and the plant holds each for the
  period (zero-order hold), as for the paper's arm. Only ``<motor>``-type actuators whose force
  clamps never act, and only an arm that neither falls nor drifts between samples: its free
  dynamics, linearised with the gravity-holding command held at the home posture and at
  `GROWTH_POSTURES` random ones, grow by at most `HOLD_GROWTH` over `DEFAULT_PERIOD`, and every
  joint's damping brings it to a steady speed within `MAX_SETTLE` (the paper's DC motors with
  their back-EMF damping do: ``arm7dof`` grows by at most 0.10 and settles in 3.3 s).
- ``"loop"``: everything else -- torque ``<motor>``s of arms that would fall (robosuite's,
  a URDF's added motors), and ``<position>`` / ``<velocity>`` / ``<general>`` servos. The plant
  runs a joint-impedance loop at every physics step, as real torque interfaces do (robosuite's
  joint controllers at 500 Hz, libfranka's at 1 kHz), with the model compensated:

      tau = (M(q) + h D_imp) a + qfrc_bias(q, qd) + D qd,   a = omega^2 (r - q) - 2 zeta omega qd,

  clamped to the actuators' torque limits and sent through each actuator's own gain and bias
  law (a servo's ctrl is the one that makes it produce tau). ``D_imp`` is the damping MuJoCo's
  integrator treats implicitly (Euler: the joints'; implicitfast and implicit: also the
  actuators' velocity gains), so the joint acceleration is exactly ``a``. The planner plans the
  set-points ``r`` through the loop's own discrete law (`mjnmpc.model.loop_model`), exact at the
  plant's step: no stiffness, no NaN, whatever the arm's inertias and damping.

The loop's rule: zeta = 1 (critically damped: from rest a joint never overshoots its
set-points, so set-points inside the joint ranges keep the joints inside them), omega the
smaller of `LOOP_OMEGA` and the gain at which a 0.1 rad error needs at most half the torque left
over after gravity at home.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

__all__ = [
    "Drive",
    "ActuatorLaw",
    "choose_drive",
    "HOLD_GROWTH",
    "DEFAULT_PERIOD",
    "LOOP_OMEGA",
    "LOOP_ZETA",
    "SETPOINT_MARGIN",
]

HOLD_GROWTH = 0.25  # the most sigma T may be for the "motor" drive (e^0.25 = 1.3x a period;
#                    arm7dof's largest over random postures: 0.10)
GROWTH_POSTURES = 8  # random postures (seeded) besides home where the growth is checked
MAX_SETTLE = 5.0  # [s] the longest velocity time constant M_ii / D_i of a "motor" drive (the
#                  paper's motors on arm7dof: 3.3 s); an undamped joint drifts under a held torque
DEFAULT_PERIOD = 0.5  # [s] the paper's T, at which the "motor" rule is checked
LOOP_OMEGA = 20.0  # [rad/s] the loop's natural frequency (robosuite's kp = 50 s^-2 is 7 rad/s;
#                   20 rad/s settles within T = 0.1 s, omega T = 2)
LOOP_ZETA = 1.0  # critically damped
SETPOINT_MARGIN = 0.05  # [rad or m] set-points stay this far inside the joint ranges
LOOP_PERIOD = 0.1  # [s] the NMPC's period over a loop: 10 Hz re-planning, omega T = 1-2
LOOP_HORIZON = 5  # samples: a 0.5 s look-ahead at LOOP_PERIOD (the moves are all free, Nc = Np)
LOOP_SPEED_WEIGHT = 0.1  # [s^2/rad^2] makes the plan unique along a redundant arm's self-motions


@dataclass(frozen=True, eq=False)
class ActuatorLaw:
    """Per joint, the MuJoCo actuator that drives it: force on the joint =
    gear (gain . (1, q, qd) ctrl + bias . (1, q, qd)), clamped to ``force_range`` (actuator
    force) and the joint's ``actfrc_range``.

    Attributes:
        ids: MuJoCo index of each joint's actuator (joint order), (nq,) int.
        kinds: ``<motor>``, ``<position>``, ... per joint (what the element most likely was).
        gear: (nq,). gain, bias: (nq, 3) affine coefficients (gainprm[:3], biasprm[:3]).
        ctrl_range: (nq, 2), +-inf where not limited.
        force_range: (nq, 2) actuator force limits, +-inf where not limited.
        actfrc_range: (nq, 2) joint actuator-force limits, +-inf where not limited.
    """

    ids: np.ndarray
    kinds: tuple[str, ...]
    gear: np.ndarray
    gain: np.ndarray
    bias: np.ndarray
    ctrl_range: np.ndarray
    force_range: np.ndarray
    actfrc_range: np.ndarray

    @property
    def torque_limit(self) -> np.ndarray:
        """(nq,) the most torque each joint's actuator can give [N m or N] (inf: unlimited)."""
        g = np.abs(self.gear)
        lim = np.abs(self.force_range).min(axis=1) * g
        motor = (self.bias == 0).all(axis=1) & (self.gain[:, 1:] == 0).all(axis=1)
        ctrl = np.abs(self.ctrl_range).min(axis=1) * np.abs(self.gain[:, 0]) * g
        lim = np.where(motor, np.minimum(lim, ctrl), lim)
        return np.minimum(lim, np.abs(self.actfrc_range).min(axis=1))

    def ctrl_for(self, tau: np.ndarray, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """The controls that make the actuators give joint torques ``tau`` at (q, qd)."""
        s = np.stack([np.ones_like(q), q, qd], axis=1)
        force = tau / self.gear
        gain = (self.gain * s).sum(axis=1)
        return (force - (self.bias * s).sum(axis=1)) / gain


@dataclass(frozen=True, eq=False)
class Drive:
    """What drives an MJCF arm and holds it between samples (see the module's notes).

    Attributes:
        kind: ``"motor"`` (the planner plans the actuators' controls) or ``"loop"`` (the plant's
            joint-impedance loop; the planner plans its set-points).
        law: The actuators (`ActuatorLaw`).
        omega: The loop's natural frequency [rad/s] (``loop``).
        zeta: Its damping ratio.
        timestep: The physics step the loop runs at and the planner's model assumes [s].
        implicit_damping: (nq,) damping MuJoCo's integrator treats implicitly [N m s/rad].
        damping: (nq,) the joints' damping [N m s/rad] (compensated by the loop).
        setpoint_range: (nq, 2) the set-points' bounds [rad or m] (``loop``).
        growth: sigma T of the free arm at the home posture over `DEFAULT_PERIOD` (the rule).
        reason: One line: why this drive.
    """

    kind: str
    law: ActuatorLaw
    omega: float = LOOP_OMEGA
    zeta: float = LOOP_ZETA
    timestep: float = 0.01
    implicit_damping: np.ndarray = field(default_factory=lambda: np.zeros(0))
    damping: np.ndarray = field(default_factory=lambda: np.zeros(0))
    setpoint_range: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    growth: float = 0.0
    fastest: float = 0.0
    reason: str = ""

    @property
    def is_loop(self) -> bool:
        return self.kind == "loop"

    def controller_defaults(self, period: float | None = None) -> dict:
        """The NMPC settings this drive chooses where a scenario does not set them (the rule
        of the module's notes): for the loop, T = `LOOP_PERIOD` (a whole number of physics
        steps), a horizon Np = Nc long enough for the loop to settle, 3 / omega, and at least
        `LOOP_HORIZON` samples, and `LOOP_SPEED_WEIGHT`; for the motor drive, RK4 substeps
        that keep T |lambda_max| / substeps within RK4's stability (2.5) -- one for the
        paper-like arms."""
        if not self.is_loop:
            T = DEFAULT_PERIOD if period is None else float(period)
            n = max(1, math.ceil(T * self.fastest / 2.5))
            return {} if n == 1 else {"substeps": n}
        T = max(1, round(LOOP_PERIOD / self.timestep)) * self.timestep
        if period is not None:
            T = float(period)
        n = max(LOOP_HORIZON, math.ceil(3.0 / (self.omega * T)))
        return {"period": T, "Np": n, "Nc": n, "speed_weight": LOOP_SPEED_WEIGHT}


def _kind(mj: Any, model: Any, a: int) -> str:
    from mjnmpc.robot.tree import actuator_kind

    return actuator_kind(mj, model, a)


def read_law(model: Any, joints: list[int]) -> ActuatorLaw:
    """The actuator of each of ``joints`` (exactly one each, joint transmission: the tree's
    reader checks that)."""
    from mjnmpc._mujoco import mujoco

    by_joint = {
        int(model.actuator_trnid[a, 0]): a
        for a in range(model.nu)
        if model.actuator_trntype[a] == mujoco.mjtTrn.mjTRN_JOINT
    }
    ids = np.array([by_joint[j] for j in joints], dtype=int)

    def rng(limited, r):
        return np.where(np.asarray(limited, bool)[:, None], r, [-np.inf, np.inf])

    gain = model.actuator_gainprm[ids, :3].copy()
    gain[model.actuator_gaintype[ids] == mujoco.mjtGain.mjGAIN_FIXED, 1:] = 0.0
    bias = model.actuator_biasprm[ids, :3].copy()
    bias[model.actuator_biastype[ids] == mujoco.mjtBias.mjBIAS_NONE] = 0.0
    return ActuatorLaw(
        ids=ids,
        kinds=tuple(_kind(mujoco, model, int(a)) for a in ids),
        gear=model.actuator_gear[ids, 0].copy(),
        gain=gain,
        bias=bias,
        ctrl_range=rng(model.actuator_ctrllimited[ids], model.actuator_ctrlrange[ids]),
        force_range=rng(model.actuator_forcelimited[ids], model.actuator_forcerange[ids]),
        actfrc_range=rng(model.jnt_actfrclimited[joints], model.jnt_actfrcrange[joints]),
    )


def _linearised(model: Any, home: np.ndarray, law: ActuatorLaw) -> tuple[np.ndarray, np.ndarray]:
    """(A, M): the free arm's state matrix d(q, qd)/dt at ``home`` at rest with the
    gravity-holding command held (contacts, limits and friction off: constraints), and M."""
    from mjnmpc._mujoco import mujoco

    m = copy_model(model)
    off = mujoco.mjtDisableBit
    m.opt.disableflags |= off.mjDSBL_CONTACT | off.mjDSBL_LIMIT | off.mjDSBL_FRICTIONLOSS
    d = mujoco.MjData(m)
    n = m.nv
    d.qpos[:] = home
    mujoco.mj_forward(m, d)
    hold = d.qfrc_bias.copy()
    d.ctrl[law.ids] = law.ctrl_for(hold, d.qpos.copy(), np.zeros(n))
    full = np.zeros((n, n))
    mujoco.mj_fullM(m, d, full)
    jac = np.zeros((n, 2 * n))
    eps = 1e-6
    for k in range(2 * n):
        acc = []
        for sign in (1, -1):
            d.qpos[:] = home
            d.qvel[:] = 0
            (d.qpos if k < n else d.qvel)[k % n] += sign * eps
            mujoco.mj_forward(m, d)
            acc.append(d.qacc.copy())
        jac[:, k] = (acc[0] - acc[1]) / (2 * eps)
    A = np.block([[np.zeros((n, n)), np.eye(n)], [jac]])
    return A, full


def _postures(model: Any, n: int) -> list[np.ndarray]:
    """``n`` postures drawn (seeded) inside the joint ranges (+-pi or +-1 m where unlimited)."""
    from mjnmpc._mujoco import mujoco

    rng = np.random.default_rng(0)
    slide = model.jnt_type == mujoco.mjtJoint.mjJNT_SLIDE
    free = np.where(slide, 1.0, math.pi)
    lim = model.jnt_limited.astype(bool)
    lo = np.where(lim, model.jnt_range[:, 0], -free)
    hi = np.where(lim, model.jnt_range[:, 1], free)
    return [lo + (hi - lo) * rng.uniform(0, 1, model.nq) for _ in range(n)]


def copy_model(model: Any) -> Any:
    import copy

    return copy.copy(model)


def _implicit_damping(model: Any, law: ActuatorLaw) -> np.ndarray:
    """The joint damping MuJoCo's integrator treats implicitly, as the loop's mj_step1/mj_step2
    pair integrates (RK4 falls back to Euler there) [N m s/rad]."""
    from mjnmpc._mujoco import mujoco

    integ = mujoco.mjtIntegrator
    flags = int(model.opt.disableflags)
    if flags & mujoco.mjtDisableBit.mjDSBL_DAMPER:
        damping = np.zeros(model.nv)
    else:
        damping = model.dof_damping.copy()
    if int(model.opt.integrator) in (integ.mjINT_IMPLICIT, integ.mjINT_IMPLICITFAST):
        return damping - law.gear**2 * law.bias[:, 2]
    if flags & mujoco.mjtDisableBit.mjDSBL_EULERDAMP:
        return np.zeros(model.nv)
    return damping


def _setpoint_range(model: Any, home: np.ndarray) -> np.ndarray:
    from mjnmpc._mujoco import mujoco

    slide = model.jnt_type == mujoco.mjtJoint.mjJNT_SLIDE
    lim = model.jnt_limited.astype(bool)
    span = np.where(slide, 1.0, 2 * math.pi)
    lo = np.where(lim, model.jnt_range[:, 0] + SETPOINT_MARGIN, home - span)
    hi = np.where(lim, model.jnt_range[:, 1] - SETPOINT_MARGIN, home + span)
    mid = (model.jnt_range[:, 0] + model.jnt_range[:, 1]) / 2
    narrow = lo > hi  # a range narrower than twice the margin: its middle
    return np.stack([np.where(narrow, mid, lo), np.where(narrow, mid, hi)], axis=1)


def choose_drive(model: Any, law: ActuatorLaw, home: np.ndarray, timestep: float) -> Drive:
    """The drive of a prepared arm (its joints are the chain's; see the module's rule)."""
    A, M = _linearised(model, home, law)
    eig = np.linalg.eigvals(A)
    fastest = float(np.abs(eig).max())
    growth = float(max(eig.real.max(), 0.0) * DEFAULT_PERIOD)
    for q in _postures(model, GROWTH_POSTURES):
        growth = max(
            growth,
            float(np.linalg.eigvals(_linearised(model, q, law)[0]).real.max()) * DEFAULT_PERIOD,
        )
    tau = law.torque_limit
    span = np.abs(law.gear * law.gain[:, 0])[:, None] * law.ctrl_range
    clamp_free = np.all(
        np.abs(law.force_range * np.abs(law.gear)[:, None]) >= np.abs(span)
    ) and np.all(np.abs(law.actfrc_range) >= np.abs(span))
    motors = all(k == "<motor>" for k in law.kinds)
    damping = model.dof_damping
    slowest = float(np.max(np.diag(M) / np.maximum(damping, 1e-300)))  # [s] M_ii / D_i
    if motors and clamp_free and growth <= HOLD_GROWTH and slowest <= MAX_SETTLE:
        return Drive(
            kind="motor",
            law=law,
            timestep=timestep,
            growth=growth,
            fastest=fastest,
            reason=f"<motor>s on an arm that holds between samples (sigma T = {growth:.2g})",
        )
    from mjnmpc._mujoco import mujoco

    d = mujoco.MjData(model)
    d.qpos[:] = home
    mujoco.mj_forward(model, d)
    headroom = tau - np.abs(d.qfrc_bias)
    w_sat = np.sqrt(np.clip(0.5 * headroom / (np.diag(M) * 0.1), 0.0, None))
    omega = float(np.clip(np.min(w_sat, initial=LOOP_OMEGA), 2.0, LOOP_OMEGA))
    why = (
        "servos driven as the torque source of a joint-impedance loop"
        if not motors
        else f"torque motors on an arm that falls between samples (sigma T = {growth:.2g})"
    )
    return Drive(
        kind="loop",
        law=law,
        omega=omega,
        zeta=LOOP_ZETA,
        timestep=timestep,
        implicit_damping=_implicit_damping(model, law),
        damping=model.dof_damping.copy(),
        setpoint_range=_setpoint_range(model, home),
        growth=growth,
        fastest=fastest,
        reason=why,
    )


class JointLoop:
    """The plant's joint-impedance loop of a ``loop`` drive (see the module's notes), for one
    compiled model: call `set_ctrl` between ``mj_step1`` and ``mj_step2``.

    Args:
        model: The compiled model (its timestep is the loop's step).
        drive: The arm's `Drive`.
    """

    def __init__(self, model: Any, drive: Drive) -> None:
        law = drive.law
        self.model, self.law = model, law
        self.w2, self.c = drive.omega**2, 2 * drive.zeta * drive.omega
        self.limit = law.torque_limit
        self.implicit = float(model.opt.timestep) * drive.implicit_damping
        self.ids = law.ids
        self.lo, self.hi = law.ctrl_range[:, 0], law.ctrl_range[:, 1]
        # the actuator laws, inverted: ctrl = (tau / gear - b0 - b1 q - b2 qd) / g0
        self._inv_gear = 1.0 / law.gear
        self._inv_gain = 1.0 / law.gain[:, 0]
        self._b0, self._b1, self._b2 = (law.bias[:, k].copy() for k in range(3))
        self._biased = bool(np.any(law.bias))
        self._ma = np.empty(model.nv)

    def acceleration(self, data: Any, r: np.ndarray) -> np.ndarray:
        """The loop's joint acceleration at the data's state [rad/s^2 or m/s^2]."""
        return self.w2 * (r - data.qpos) - self.c * data.qvel

    def set_ctrl(self, data: Any, r: np.ndarray) -> np.ndarray:
        """Set ``data.ctrl`` to the loop's command towards set-points ``r`` (M, the bias and the
        passive forces of the present state: after ``mj_step1``); returns the joint torques."""
        from mjnmpc._mujoco import mujoco

        q, qd = data.qpos, data.qvel
        a = self.w2 * (r - q) - self.c * qd
        mujoco.mj_mulM(self.model, data, self._ma, a)
        tau = self._ma + self.implicit * a + data.qfrc_bias - data.qfrc_passive
        np.minimum(np.maximum(tau, -self.limit, out=tau), self.limit, out=tau)
        force = tau * self._inv_gear
        if self._biased:
            force -= self._b0 + self._b1 * q + self._b2 * qd
        ctrl = force * self._inv_gain
        data.ctrl[self.ids] = np.minimum(np.maximum(ctrl, self.lo), self.hi)
        return tau
