"""Rigid-body and motor dynamics: Eq. (2) derived by Lagrange with CasADi's AD, Eq. (7), and the
appendix (A.1-A.3) exactly as printed, kept apart to show its typos.

The derived model treats links 2-4 as uniform thin rods (m l^2/12 about the centre, the
appendix's assumption) with a tiny axial inertia ``arm.axial_inertia`` (MuJoCo needs one), and link
1 as contributing 2/3 m_1 l_1^2 about joint 1 (appendix M(1,1)).
"""

from __future__ import annotations

from typing import Any

import casadi as ca

from mjnmpc.model.kinematics import link_frames
from mjnmpc.robot.params import ArmParams

__all__ = [
    "mass_matrix",
    "mass_matrix_closed_form",
    "gravity_forces_closed_form",
    "bias_forces",
    "gravity_forces",
    "coriolis_forces",
    "friction_forces",
    "joint_acceleration",
    "ltdl_solve",
    "appendix_mass_matrix",
    "appendix_gravity",
    "appendix_coriolis",
]

DRY_FRICTION_SMOOTHING = 1e-3  # [rad/s] sgn(qd) of Eq. (3) is replaced by tanh(qd / this).


def _rod_terms(arm: ArmParams, q):
    """Per link 2-4: mass, centre-of-mass position, rotation, inertia in the body frame."""
    out = []
    for k, (rot, origin) in enumerate(link_frames(arm, q)):
        length = arm.lengths[k + 1]
        m = arm.masses[k + 1]
        com = origin + rot[:, 0] * (length / 2)
        it = m * length**2 / 12
        inertia = ca.diag(ca.vertcat(arm.axial_inertia, it, it))
        out.append((m, com, rot, inertia))
    return out


def mass_matrix(arm: ArmParams, q: Any) -> Any:
    """M(theta) of Eq. (2) [kg m^2], from the kinetic energy: sum m Jv'Jv + Jw' R I R' Jw."""
    qs = q
    m_total = ca.SX.zeros(4, 4) if isinstance(q, ca.SX) else ca.MX.zeros(4, 4)
    l1, m1 = arm.lengths[0], arm.masses[0]
    m_total[0, 0] = 2.0 / 3.0 * m1 * l1**2
    ez = ca.DM([0, 0, 1])
    axis = ca.vertcat(ca.sin(qs[0]), -ca.cos(qs[0]), 0)  # joints 2-4, world frame
    for k, (m, com, rot, inertia) in enumerate(_rod_terms(arm, q)):
        jv = ca.jacobian(com, qs)
        cols = [ez, axis, axis, axis]
        jw = ca.horzcat(*[cols[i] if i <= k + 1 else ca.DM.zeros(3, 1) for i in range(4)])
        i_world = ca.mtimes([rot, inertia, rot.T])
        m_total = m_total + m * ca.mtimes(jv.T, jv) + ca.mtimes([jw.T, i_world, jw])
    return m_total


def mass_matrix_closed_form(arm: ArmParams, q: Any) -> Any:
    """M(theta) in closed form: the appendix (A.2) with its typos corrected, plus the rods'
    axial inertia (I_a sin^2 of each link's elevation in M(1,1)). Equal to `mass_matrix` (tested)
    but an order of magnitude cheaper to evaluate and differentiate.
    """
    l1, a, b, c = arm.lengths
    m1, m2, m3, m4 = arm.masses
    ia = arm.axial_inertia
    t2, t3, t4 = q[1], q[2], q[3]
    c2, c23, c234 = ca.cos(t2), ca.cos(t2 + t3), ca.cos(t2 + t3 + t4)
    s2, s23, s234 = ca.sin(t2), ca.sin(t2 + t3), ca.sin(t2 + t3 + t4)
    c3, c4, c34 = ca.cos(t3), ca.cos(t4), ca.cos(t3 + t4)
    m11 = (
        2 / 3 * m1 * l1**2
        + (m2 / 3 + m3 + m4) * a**2 * c2**2
        + (m3 / 3 + m4) * b**2 * c23**2
        + m4 * c**2 / 3 * c234**2
        + (m3 + 2 * m4) * a * b * c23 * c2
        + m4 * b * c * c234 * c23
        + m4 * a * c * c234 * c2
        + ia * (s2**2 + s23**2 + s234**2)
    )
    m44 = m4 * c**2 / 3
    m34 = m44 + m4 * b * c / 2 * c4
    m33 = (m3 / 3 + m4) * b**2 + m44 + m4 * b * c * c4
    m24 = m34 + m4 * a * c / 2 * c34
    m23 = m33 + (m3 / 2 + m4) * a * b * c3 + m4 * a * c / 2 * c34
    m22 = (m2 / 3 + m3 + m4) * a**2 + (m3 + 2 * m4) * a * b * c3 + m4 * a * c * c34 + m33 + 0 * t2
    z = 0 * q[0]
    return ca.vertcat(
        ca.horzcat(m11, z, z, z),
        ca.horzcat(z, m22, m23, m24),
        ca.horzcat(z, m23, m33, m34),
        ca.horzcat(z, m24, m34, m44),
    )


def gravity_forces_closed_form(arm: ArmParams, q: Any) -> Any:
    """G(theta) of (A.1) (which is correct as printed) [N m]."""
    return appendix_gravity(arm, q)


def gravity_forces(arm: ArmParams, q: Any) -> Any:
    """G(theta) of Eq. (2) [N m]: gradient of the potential energy sum m g z_com."""
    potential = 0
    for m, com, _, _ in _rod_terms(arm, q):
        potential = potential + m * arm.gravity * com[2]
    return ca.gradient(potential, q)


def coriolis_forces(arm: ArmParams, q: Any, qd: Any, *, closed_form: bool = False) -> Any:
    """C(theta, theta_dot) of Eq. (2) [N m]: Mdot qd - 1/2 d(qd' M qd)/dq."""
    m = mass_matrix_closed_form(arm, q) if closed_form else mass_matrix(arm, q)
    mqd = ca.mtimes(m, qd)
    return ca.mtimes(ca.jacobian(mqd, q), qd) - 0.5 * ca.gradient(ca.dot(qd, mqd), q)


def bias_forces(arm: ArmParams, q: Any, qd: Any) -> Any:
    """C + G [N m] (MuJoCo's ``qfrc_bias``)."""
    return coriolis_forces(arm, q, qd) + gravity_forces(arm, q)


def friction_forces(arm: ArmParams, qd: Any) -> Any:
    """D(theta_dot) of Eq. (3) [N m], with sgn smoothed by tanh (zero by default: no values given)."""
    dv = ca.DM(arm.viscous_friction)
    dd = ca.DM(arm.dry_friction)
    return dv * qd + dd * ca.tanh(qd / DRY_FRICTION_SMOOTHING)


def ltdl_solve(h: list[list], parent: tuple[int, ...], b: list) -> ca.SX:
    """Solve H x = b for SPD H by H = L' D L, L unit lower triangular (Featherstone Ch. 6).

    The factorisation runs from the leaves up and only touches ancestor pairs, so a branched
    tree has no fill-in. ``h`` is the full matrix as nested lists (overwritten).
    """
    n = len(b)
    for k in reversed(range(n)):
        i = parent[k]
        while i >= 0:
            a = h[k][i] / h[k][k]
            j = i
            while j >= 0:
                h[i][j] = h[i][j] - h[k][j] * a
                j = parent[j]
            h[k][i] = a
            i = parent[i]
    x = list(b)
    for k in reversed(range(n)):  # L' y = b
        i = parent[k]
        while i >= 0:
            x[i] = x[i] - h[k][i] * x[k]
            i = parent[i]
    x = [x[k] / h[k][k] for k in range(n)]  # D z = y
    for k in range(n):  # L x = z
        i = parent[k]
        while i >= 0:
            x[k] = x[k] - h[k][i] * x[i]
            i = parent[i]
    return ca.vertcat(*[ca.SX(e) for e in x])


def joint_acceleration(
    arm: ArmParams, q: Any, qd: Any, v: Any, *, m: Any | None = None, bias: Any | None = None
) -> Any:
    """theta_ddot [rad/s^2] from Eq. (7) divided by r^2, for voltages ``v`` [V].

    ``(J_m/r^2 + M) qdd + (B_m + K_E K_T/R_a)/r^2 qd + C + G + D = K_T/(r R_a) V``.
    """
    mot = arm.motor
    if m is None:
        m = mass_matrix(arm, q)
    if bias is None:
        bias = bias_forces(arm, q, qd)
    lhs = m + ca.diag(ca.DM(mot.armature))
    rhs = ca.DM(mot.gain) * v - ca.DM(mot.damping) * qd - bias - friction_forces(arm, qd)
    # Table I's joints are a chain, so L'DL has no fill-in: the RK4 step's one-direction
    # derivative 4 009 -> 3 195 instructions and 180 -> 60 divisions against ca.solve's
    # symbolic QR (CasADi 3.8.2), the same solution to rounding
    n = lhs.size1()
    h = [[lhs[i, j] for j in range(n)] for i in range(n)]
    return ltdl_solve(h, tuple(range(-1, n - 1)), [rhs[i] for i in range(n)])


# ---------------------------------------------------------------------------------------------
# The appendix exactly as printed (A.1-A.3). Kept for comparison only; see README for its typos.
# ---------------------------------------------------------------------------------------------


def _trig(q):
    t2, t3, t4 = q[1], q[2], q[3]
    c = ca.cos
    s = ca.sin
    return dict(
        c2=c(t2),
        c3=c(t3),
        c4=c(t4),
        c23=c(t2 + t3),
        c234=c(t2 + t3 + t4),
        s3=s(t3),
        s4=s(t4),
        s22=s(2 * t2),
        s223=s(2 * t2 + t3),
        s2233=s(2 * t2 + 2 * t3),
        s22334=s(2 * t2 + 2 * t3 + t4),
        s2234=s(2 * t2 + t3 + t4),
        s223344=s(2 * t2 + 2 * t3 + 2 * t4),
        s23=s(t2 + t3),
        s234=s(t2 + t3 + t4),
    )


def appendix_mass_matrix(arm: ArmParams, q: Any) -> Any:
    """M(theta) of (A.2) as printed (typos included)."""
    l1, l2, l3, l4 = arm.lengths
    m1, m2, m3, m4 = arm.masses
    t = _trig(q)
    m11 = (
        2 / 3 * m1 * l1**2
        + (m2 * l2**2 / 3 + m3 * l2**2 + m4 * l2**2) * t["c2"] ** 2
        + (m3 * l3**2 / 3 + m4 * l3**2) * t["c23"] ** 2
        + m4 * l4**2 / 3 * t["c234"] ** 2
        + (m3 * l3 * l2 + 2 * m4 * l3 * l2) * t["c23"] * t["c2"]
        + m4 * l4 * l3 * t["c234"] * t["c23"]
        + m4 * l4 * l2 * t["c234"] * t["c2"]
    )
    m22 = (
        m2 * l2**2 / 3
        + m3 * l2**2
        + m3 * l3**2 / 3
        + m4 * l3**2
        + m4 * l2**2
        + m4 * l4**2 / 3
        + m4 * l4 * l2
        + m4 * l3 * l4 * t["c4"]
        + (m3 * l3 * l2 + 2 * m4 * l3 * l2) * t["c3"]
    )
    m33 = m3 * l3**2 / 3 + m4 * l3**2 + m4 * l4**2 / 3 + m4 * l3 * l4 * t["c4"]
    m44 = m4 * l4**2 / 3
    m23 = (
        m3 * l3**2 / 3
        + m4 * l3**2
        + m4 * l4 * l2 / 2
        + m4 * l4**2 / 3
        + (m3 * l3 * l2 / 2 + m4 * l3 * l3) * t["c3"]
        + m4 * l4 * l3 * t["c4"]
    )
    m24 = m4 * l4 * l2 / 2 + m4 * l4**2 / 3 + m4 * l4 * l3 / 2 * t["c4"]
    m34 = m4 * l4**2 / 3 + m4 * l3 * l4 / 2 * t["c4"]
    z = 0 * q[0]
    return ca.vertcat(
        ca.horzcat(m11, z, z, z),
        ca.horzcat(z, m22, m23, m24),
        ca.horzcat(z, m23, m33, m34),
        ca.horzcat(z, m24, m34, m44),
    )


def appendix_gravity(arm: ArmParams, q: Any) -> Any:
    """G(theta) of (A.1) as printed (its second entry is labelled G(1,2))."""
    _, l2, l3, l4 = arm.lengths
    _, m2, m3, m4 = arm.masses
    g = arm.gravity
    t = _trig(q)
    g4 = m4 * g * l4 / 2 * t["c234"]
    g3 = (m3 * g * l3 / 2 + m4 * g * l3) * t["c23"] + g4
    g2 = (
        (m2 * g * l2 / 2 + m3 * g * l2 + m4 * g * l2) * t["c2"]
        + (m3 * g * l3 / 2 + m4 * g * l3) * t["c23"]
        + g4
    )
    return ca.vertcat(0 * q[0], g2, g3, g4)


def appendix_coriolis(arm: ArmParams, q: Any, qd: Any) -> Any:
    """C(theta, theta_dot) of (A.3) as printed, read term by term.

    Where the print is not a well-formed expression (the braces of C(2,1) and C(3,1) end in a stray
    factor theta_dot_1 theta_dot_2 / theta_dot_1 theta_dot_3 that makes them quartic), the stray
    factor is read as theta_dot_1 multiplying nothing, i.e. dropped.
    """
    t = _trig(q)
    c1 = _printed_c1(arm, t, qd)
    c2, c3, c4 = _printed_c234(arm, t, qd)
    return ca.vertcat(c1, c2, c3, c4)


def _printed_c1(arm: ArmParams, t: dict, qd):
    """C(1) of (A.3) as printed (see `appendix_coriolis`)."""
    _, l2, l3, l4 = arm.lengths
    _, m2, m3, m4 = arm.masses
    d2, d3, d4 = qd[1], qd[2], qd[3]
    a2 = (
        -m2 * l2**2 / 3 * t["s22"]
        - m3 * l2**2 * t["s22"]
        - m3 * l3 * l2 * t["s223"]
        - m3 * l3**2 / 3 * t["s2233"]
        - m4 * l3**2 * t["s2233"]
        - m4 * l2**2 * t["s22"]
        - 2 * m4 * l2 * l3 * t["s223"]
        - m4 * l3 * l4 * t["s22334"]
        - m4 * l4 * l2 * t["s2234"]
        - m4 * l4**2 / 3 * t["s223344"]
    )
    a3 = (
        -m3 * l2 * l3 * t["s23"] * t["c2"]
        - m3 * l3**2 / 3 * t["s2233"]
        - m4 * l3**2 * t["s2233"]
        - 2 * m4 * l3 * l2 * t["s23"] * t["c2"]
        - m4 * l3 * l4 * t["s22334"]
        - m4 * l2 * l4 * t["s234"] * t["c2"]
        - m4 * l4**2 / 3 * t["s223344"]
    )
    a4 = (
        -m4 * l4 * l3 * t["s234"] * t["c23"]
        - m4 * l4 * l2 * t["s234"] * t["c2"]
        - m4 * l4**2 / 3 * t["s223344"]
    )
    return a2 * d2 + a3 * d3 + a4 * d4


def _printed_c234(arm: ArmParams, t: dict, qd):
    """C(2), C(3), C(4) of (A.3) as printed (see `appendix_coriolis`)."""
    _, l2, l3, l4 = arm.lengths
    _, m2, m3, m4 = arm.masses
    d1, d2, d3, d4 = qd[0], qd[1], qd[2], qd[3]
    b2 = (
        m2 * l2**2 / 6 * t["s22"]
        + m3 * l2**2 / 2 * t["s22"]
        + m3 * l3 * l2 / 2 * t["s223"]
        + m3 * l3**2 / 6 * t["s2233"]
        + m4 * l2**2 / 2 * t["s22"]
        + m4 * l2**2 / 2 * t["s22"]
        + m4 * l2 * l3 * t["s223"]
        + m4 * l3 * l4 / 2 * t["s22334"]
        + m4 * l2 * l4 / 2 * t["s2234"]
        + m4 * l4**2 / 6 * t["s223344"]
    )
    c2 = (
        b2 * d1**2
        + (-m3 * l2 * l3 / 2 * t["s3"] - m4 * l3 * l2 * t["s3"]) * d3**2
        + (-m4 * l3 * l4 / 2 * t["s4"]) * d4**2
        + (-m4 * l3 * l4 * t["s4"]) * d2 * d4
        + (-m3 * l2 * l3 * t["s3"] - 2 * m4 * l3 * l2 * t["s3"]) * d2 * d3
        + (-m4 * l3 * l4 * t["s4"]) * d3 * d4
    )
    b3 = (
        m3 * l3 * l2 / 2 * t["s23"] * t["c2"]
        + m3 * l3**2 / 6 * t["s2233"]
        + m4 * l3**2 / 2 * t["s2233"]
        + m4 * l2 * l3 * t["s23"] * t["c2"]
        + m4 * l3 * l4 / 2 * t["s22334"]
        + m4 * l4 * l2 / 2 * t["s234"] * t["c2"]
        + m4 * l4**2 / 6 * t["s223344"]
    )
    c3 = (
        b3 * d1**2
        + (m3 * l2 * l3 / 2 * t["s3"] + m4 * l3 * l2 * t["s3"]) * d2**2
        + (-m4 * l3 * l4 * t["s4"]) * d2 * d4
        + (-m4 * l3 * l4 / 2 * t["s4"]) * d4**2
        + (-m4 * l3 * l4 * t["s4"]) * d3 * d4
    )
    b4 = (
        m4 * l4 * l3 / 2 * t["s234"] * t["c23"]
        + m4 * l4 * l2 / 2 * t["s234"] * t["c2"]
        + m4 * l4**2 / 6 * t["s223344"]
    )
    c4 = (b4 + m4 * l4 * l3 / 2 * t["s4"] * d3**2 + m4 * l4 * l3 * t["s4"] * d3 * d4) * d1**2
    return c2, c3, c4
