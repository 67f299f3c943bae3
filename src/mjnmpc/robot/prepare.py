"""An arm file as it comes, made ready for the planner and the plant: `prepare_arm` edits the
parsed `mujoco.MjSpec` in memory (the file is never written) and says what it did (`ArmSetup`).

1. **The tool** is a site, or a body (a URDF link), with an optional offset in its frame; a body
   or an offset gets a site of its own (named as the body, or ``<site>_offset``). A name that is
   neither lists the candidates.
2. **The chain.** The planned joints are those on the path from the root to the tool; a free or
   ball joint there is refused. Every other joint (fingers, grippers, objects) is frozen: removed,
   its body welded where the ``home`` keyframe (else the first keyframe, else the joint's
   reference) puts it. Tendons on frozen joints, equalities that only hold frozen parts, and the
   actuators and sensors of what was removed are left out with it; keyframes keep the chain's
   entries.
3. **Actuators.** An arm without any gets one ``<motor>`` per joint at its effort limit (URDF
   ``<limit effort>``, MJCF ``actuatorfrcrange``), or one line asking for them.
4. **Names.** Unnamed chain joints, actuators and collision geoms get names (``<body>_joint``,
   ``<joint>_actuator``, ``<body>_geom<k>``): the plant's sensors and the logs name them.
5. **Collision capsules for the planner.** A moving link whose collision geoms are all capsules
   keeps them; any other link with geometry gets capsules fitted around its collision geoms (its
   visual ones where it has none; `mjnmpc.robot.fit`), or read from a capsule file the user
   edited (``capsules=``), added as geoms that collide with nothing (group 5). The plant keeps
   measuring the link's own geoms (`ArmSetup.collision_geoms`).
6. **Contacts.** The arm's geoms collide with obstacles and the floor, not with each other (the
   planner does not model self-collision): contype 1, conaffinity 0, as the bundled arms have it.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from mjnmpc.errors import ConfigError, unknown_key
from mjnmpc.robot.fit import Capsule, LinkFit, fit_links, link_geoms

__all__ = ["ArmSetup", "prepare_arm", "read_capsule_file", "capsule_file_text", "FIT_GROUP"]

FIT_GROUP = 5  # the geom group of fitted capsules (hidden in MuJoCo's viewers by default)


@dataclass(frozen=True)
class ArmSetup:
    """What `prepare_arm` did to an arm file.

    Attributes:
        site: The tool site (the file's, or one added at a body or an offset).
        chain: The planned joints, root first.
        frozen: (joint, value) of every joint frozen out [rad or m].
        left_out: The tendons, equalities, actuators and sensors left out with them.
        added_motors: Whether ``<motor>``s were added at the joints' effort limits.
        capsule_geoms: The planner's collision capsules (geom names).
        collision_geoms: The geoms the plant measures obstacle distances to.
        fits: The fitted capsules of each link that has them (`mjnmpc.robot.fit.LinkFit`).
        edited: Whether the spec was changed at all (else the file's own compile serves).
    """

    site: str
    chain: tuple[str, ...]
    frozen: tuple[tuple[str, float], ...] = ()
    left_out: tuple[str, ...] = ()
    added_motors: bool = False
    capsule_geoms: tuple[str, ...] = ()
    collision_geoms: tuple[str, ...] = ()
    fits: tuple[LinkFit, ...] = field(default=(), repr=False)
    edited: bool = False

    def summary(self) -> str:
        """One line: what was frozen, left out, added and fitted ('' if nothing)."""
        parts = []
        if self.frozen:
            parts.append("froze " + ", ".join(f"{j} (at {v:.4g})" for j, v in self.frozen))
        if self.left_out:
            parts.append("left out " + ", ".join(self.left_out))
        if self.added_motors:
            parts.append(f"added torque motors at the effort limits of {len(self.chain)} joints")
        fitted = [f for f in self.fits if f.source != "file"]
        if fitted:
            n = sum(len(f.capsules) for f in fitted)
            worst = max(fitted, key=lambda f: f.gap)
            parts.append(
                f"fitted {n} capsules on {len(fitted)} links (worst outward gap "
                f"{worst.gap * 1e3:.0f} mm, {worst.body})"
            )
        given = [f for f in self.fits if f.source == "file"]
        if given:
            n = sum(len(f.capsules) for f in given)
            parts.append(f"{n} capsules on {len(given)} links from the capsule file")
        return "; ".join(parts)


# -- small helpers -------------------------------------------------------------------------------
def _label(model: Any, kind: str, i: int) -> str:
    name = getattr(model, kind)(i).name
    return f"{kind} {name!r}" if name else f"{kind} #{i}"


def _chain_joints(model: Any, body: int) -> list[int]:
    """The joints from the root down to ``body``, root first."""
    out: list[int] = []
    while body > 0:
        adr, num = int(model.body_jntadr[body]), int(model.body_jntnum[body])
        out = list(range(adr, adr + num)) + out
        body = int(model.body_parentid[body])
    return out


def _home_qpos(model: Any) -> np.ndarray:
    """The ``home`` keyframe's qpos, else the first keyframe's, else qpos0."""
    from mjnmpc._mujoco import mujoco

    k = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_KEY, "home")
    if k < 0 and model.nkey:
        k = 0
    return (model.key_qpos[k] if k >= 0 else model.qpos0).copy()


def _unique(name: str, taken: set[str]) -> str:
    out, k = name, 1
    while out in taken:
        k += 1
        out = f"{name}{k}"
    taken.add(out)
    return out


# -- 1. the tool ---------------------------------------------------------------------------------
def _tool(spec: Any, model: Any, tool: str, offset, field_: str) -> tuple[str, int, bool]:
    """(site name, tool body, added?) of ``tool`` (a site or a body), with ``offset`` [m]."""
    from mjnmpc._mujoco import mujoco

    s = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, tool)
    b = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, tool)
    if s < 0 and b <= 0:
        sites = [model.site(i).name for i in range(model.nsite) if model.site(i).name]
        bodies = [model.body(i).name for i in range(1, model.nbody) if model.body(i).name]
        err = unknown_key("robot.site", tool, sites + bodies)
        raise ConfigError(
            "robot.site",
            tool,
            f"a site or body of the arm: sites {sites}, bodies {bodies}"
            + (err.allowed.split(";", 1)[1].join(["; ", ""]) if ";" in err.allowed else ""),
        )
    off = np.zeros(3) if offset is None else np.asarray(offset, dtype=float)
    if s >= 0 and not off.any():
        return tool, int(model.site_bodyid[s]), False
    names = {model.site(i).name for i in range(model.nsite)}
    if s >= 0:  # an offset in the site's own frame
        rot = np.zeros(9)
        mujoco.mju_quat2Mat(rot, model.site_quat[s])
        pos = model.site_pos[s] + rot.reshape(3, 3) @ off
        body = int(model.site_bodyid[s])
        name = _unique(f"{tool}_offset", names)
    else:
        body, pos, name = b, off, _unique(tool, names)
    spec.body(model.body(body).name).add_site(name=name, pos=[float(x) for x in pos])
    return name, body, True


# -- 2. freezing ---------------------------------------------------------------------------------
def _welded_pose(model: Any, body: int, joints: list[int], qpos: np.ndarray):
    """The body's pose in its parent with its joints (all frozen) at ``qpos``: (pos, quat)."""
    from mjnmpc._mujoco import mujoco

    pos = np.array(model.body_pos[body], dtype=float)
    quat = np.array(model.body_quat[body], dtype=float)
    for j in joints:
        flat = np.zeros(9)
        mujoco.mju_quat2Mat(flat, quat)
        rot = flat.reshape(3, 3)
        d = float(qpos[model.jnt_qposadr[j]] - model.qpos0[model.jnt_qposadr[j]])
        axis = np.asarray(model.jnt_axis[j], dtype=float)
        if model.jnt_type[j] == mujoco.mjtJoint.mjJNT_SLIDE:
            pos = pos + rot @ (axis * d)
            continue
        turn = np.zeros(4)
        mujoco.mju_axisAngle2Quat(turn, axis, d)
        anchor = np.asarray(model.jnt_pos[j], dtype=float)
        spin = np.zeros(9)
        mujoco.mju_quat2Mat(spin, turn)
        pos = pos + rot @ (anchor - spin.reshape(3, 3) @ anchor)
        out = np.zeros(4)
        mujoco.mju_mulQuat(out, quat, turn)
        quat = out
    return pos, quat


def _rider(model: Any, chain: set[int]) -> list[int]:
    """Per body, the last chain joint it rides on (-1: static)."""
    out = [-1] * model.nbody
    for b in range(1, model.nbody):
        out[b] = out[int(model.body_parentid[b])]
        for j in range(model.body_jntadr[b], model.body_jntadr[b] + model.body_jntnum[b]):
            if j in chain:
                out[b] = j
    return out


def _left_out(model: Any, frozen: set[int], rider: list[int]) -> dict[str, list[int]]:
    """Indices of the tendons, equalities, actuators and sensors that go with the frozen joints."""
    from mjnmpc._mujoco import mujoco

    W, E, T, S, Ob = mujoco.mjtWrap, mujoco.mjtEq, mujoco.mjtTrn, mujoco.mjtSensor, mujoco.mjtObj
    tendons = [
        t
        for t in range(model.ntendon)
        if any(
            model.wrap_type[w] == W.mjWRAP_JOINT and int(model.wrap_objid[w]) in frozen
            for w in range(model.tendon_adr[t], model.tendon_adr[t] + model.tendon_num[t])
        )
    ]
    eqs = []
    for e in range(model.neq):
        kind, a, b = int(model.eq_type[e]), int(model.eq_obj1id[e]), int(model.eq_obj2id[e])
        if kind == E.mjEQ_JOINT:
            drop = a in frozen or b in frozen
        elif kind == E.mjEQ_TENDON:
            drop = a in tendons or b in tendons
        elif kind in (E.mjEQ_CONNECT, E.mjEQ_WELD) and int(model.eq_objtype[e]) == Ob.mjOBJ_BODY:
            drop = rider[a] == rider[max(b, 0)]  # both ends ride on the same chain joint
        else:
            drop = False
        if drop:
            eqs.append(e)
    acts = [
        a
        for a in range(model.nu)
        if (
            model.actuator_trntype[a] == T.mjTRN_JOINT and int(model.actuator_trnid[a, 0]) in frozen
        )
        or (
            model.actuator_trntype[a] == T.mjTRN_TENDON
            and int(model.actuator_trnid[a, 0]) in tendons
        )
    ]
    gone = {Ob.mjOBJ_JOINT: frozen, Ob.mjOBJ_TENDON: set(tendons), Ob.mjOBJ_ACTUATOR: set(acts)}
    sensors = [
        s
        for s in range(model.nsensor)
        if int(model.sensor_objid[s]) in gone.get(int(model.sensor_objtype[s]), ())
        or int(model.sensor_type[s]) == S.mjSENS_ACTUATORFRC
        and int(model.sensor_objid[s]) in acts
    ]
    return {"tendon": tendons, "equality": eqs, "actuator": acts, "sensor": sensors}


def _check_chain(model: Any, chain: list[int], field_: str) -> None:
    from mjnmpc._mujoco import mujoco

    for j in chain:
        if int(model.jnt_type[j]) in (mujoco.mjtJoint.mjJNT_FREE, mujoco.mjtJoint.mjJNT_BALL):
            kind = mujoco.mjtJoint(int(model.jnt_type[j])).name.removeprefix("mjJNT_").lower()
            raise ConfigError(
                f"{field_}: {_label(model, 'joint', j)}",
                kind,
                "hinge or slide joints on the chain to the tool (a fixed-base arm)",
            )


def _freeze(spec: Any, model: Any, chain: list[int], field_: str):
    """Remove every joint off the chain (see the module's notes): (frozen, left out)."""
    from mjnmpc._mujoco import mujoco

    frozen = [j for j in range(model.njnt) if j not in set(chain)]
    if not frozen:
        return (), ()
    qpos = _home_qpos(model)
    rider = _rider(model, set(chain))
    gone = _left_out(model, set(frozen), rider)
    labels = [_label(model, kind, i) for kind, idx in gone.items() for i in idx]
    lists = {
        "tendon": spec.tendons,
        "equality": spec.equalities,
        "actuator": spec.actuators,
        "sensor": spec.sensors,
    }
    doomed = [lists[kind][i] for kind, idx in gone.items() for i in idx]
    for b in sorted({int(model.jnt_bodyid[j]) for j in frozen}):
        own = [j for j in range(model.body_jntadr[b], model.body_jntadr[b] + model.body_jntnum[b])]
        pos, quat = _welded_pose(model, b, own, qpos)
        body = spec.bodies[b]  # the spec lists the bodies in the compiled order, world first
        body.pos, body.quat = pos.tolist(), quat.tolist()
        body.alt.type = mujoco.mjtOrientation.mjORIENTATION_QUAT
    joints = [spec.joints[j] for j in frozen]
    kept_acts = [a for a in range(model.nu) if a not in set(gone["actuator"])]
    # MuJoCo checks the keyframes against the joints at every deletion: take them out, delete,
    # and put them back with the chain's entries only
    keys = [_trimmed_key(key, model, chain, kept_acts) for key in spec.keys]
    for key in list(spec.keys):
        spec.delete(key)
    for el in doomed + joints:
        spec.delete(el)
    for fields in keys:
        key = spec.add_key()
        for name, value in fields.items():
            setattr(key, name, value)
    values = tuple(
        (model.joint(j).name or f"#{j}", float(qpos[model.jnt_qposadr[j]])) for j in frozen
    )
    return values, tuple(labels)


def _trimmed_key(key: Any, model: Any, chain: list[int], kept_acts: list[int]) -> dict:
    """A keyframe's fields with the chain's entries only (the frozen joints are gone)."""
    qadr = [int(model.jnt_qposadr[j]) for j in chain]
    dadr = [int(model.jnt_dofadr[j]) for j in chain]
    out: dict[str, Any] = {"name": key.name, "time": float(key.time)}
    if len(key.qpos) == model.nq:
        out["qpos"] = [float(key.qpos[i]) for i in qadr]
    if len(key.qvel) == model.nv:
        out["qvel"] = [float(key.qvel[i]) for i in dadr]
    if len(key.ctrl) == model.nu:
        out["ctrl"] = [float(key.ctrl[a]) for a in kept_acts]
    for name in ("mpos", "mquat"):
        if len(getattr(key, name)):
            out[name] = [float(x) for x in getattr(key, name)]
    return out


# -- 3. actuators --------------------------------------------------------------------------------
def _motors(spec: Any, model: Any, chain: list[int], left: set[int], field_: str) -> bool:
    """Add a ``<motor>`` per chain joint at its effort limit where the arm has no actuator;
    True if added. Chain joints without an actuator among actuated ones are refused."""
    from mjnmpc._mujoco import mujoco

    driven = {
        int(model.actuator_trnid[a, 0])
        for a in range(model.nu)
        if a not in left and model.actuator_trntype[a] == mujoco.mjtTrn.mjTRN_JOINT
    }
    bare = [j for j in chain if j not in driven]
    if not bare:
        return False
    if len(bare) < len(chain):
        raise ConfigError(
            f"{field_}: actuators",
            [model.joint(j).name or f"#{j}" for j in bare],
            "an actuator on every joint of the chain (these joints have none)",
        )
    no_limit = [model.joint(j).name or f"#{j}" for j in chain if not model.jnt_actfrclimited[j]]
    if no_limit:
        raise ConfigError(
            f"{field_}: actuators",
            "none",
            "actuators in the file, or effort limits for the torque motors mjnmpc adds "
            f"(URDF <limit effort>, MJCF actuatorfrcrange) on joints {no_limit}",
        )
    for j in chain:
        lo, hi = (float(x) for x in model.jnt_actfrcrange[j])
        act = spec.add_actuator(name=f"{spec.joints[j].name}_motor", target=spec.joints[j].name)
        act.trntype = mujoco.mjtTrn.mjTRN_JOINT
        act.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
        act.ctrlrange = [lo, hi]
    return True


# -- 4. names ------------------------------------------------------------------------------------
def _name_all(spec: Any, model: Any, chain: list[int], arm_geoms: list[int]) -> None:
    """Names for the unnamed chain joints, actuators and arm geoms (spec order = model order)."""
    taken = {j.name for j in spec.joints if j.name}
    for j in chain:
        if not spec.joints[j].name:
            spec.joints[j].name = _unique(
                f"{model.body(int(model.jnt_bodyid[j])).name}_joint", taken
            )
    taken = {a.name for a in spec.actuators if a.name}
    for a in spec.actuators:
        if not a.name:
            a.name = _unique(f"{a.target}_actuator", taken)
    taken = {g.name for g in spec.geoms if g.name}
    for g in arm_geoms:
        if not spec.geoms[g].name:
            b = int(model.geom_bodyid[g])
            spec.geoms[g].name = _unique(f"{model.body(b).name or f'body{b}'}_geom", taken)


# -- 5. capsules ---------------------------------------------------------------------------------
def _moving_bodies(model: Any, chain: list[int]) -> list[int]:
    rider = _rider(model, set(chain))
    return [b for b in range(1, model.nbody) if rider[b] >= 0]


def _capsules(
    spec: Any, model: Any, bodies: list[int], given: dict[str, list[Capsule]] | None
) -> tuple[list[str], list[str], list[LinkFit]]:
    """(capsule geoms, measured geoms, fits): each moving body's own capsules where its
    collision geoms are all capsules, else capsules fitted (or ``given``) around its geometry."""
    from mjnmpc._mujoco import mujoco

    capsule = mujoco.mjtGeom.mjGEOM_CAPSULE
    caps, measured, to_fit = [], [], []
    # visual geoms only for an arm without any collision geom: an arm that has them leaves
    # the links without them out of collisions on purpose (arm7dof's shoulder column)
    visual = not any(link_geoms(model, b, visual=False)[0] for b in bodies)
    for b in bodies:
        geoms, source = link_geoms(model, b, visual)
        name = model.body(b).name
        if not geoms:
            continue
        measured += [spec.geoms[g].name for g in geoms]
        own = source == "collision" and all(model.geom_type[g] == capsule for g in geoms)
        if own and not (given and name in given):
            caps += [spec.geoms[g].name for g in geoms]
        else:
            to_fit.append(b)
    fits = [f for f in fit_links(model, to_fit, visual=visual) if not (given and f.body in given)]
    fits += [
        LinkFit(body=n, capsules=tuple(c), source="file", gap=math.nan, volume_ratio=math.nan)
        for n, c in (given or {}).items()
    ]
    taken = {g.name for g in spec.geoms if g.name}
    for f in fits:
        for k, c in enumerate(f.capsules):
            end_a, end_b = np.asarray(c.a, dtype=float), np.asarray(c.b, dtype=float)
            if np.linalg.norm(end_b - end_a) < 1e-6:  # a ball: MuJoCo needs an axis
                end_a, end_b = end_a - [0, 0, 5e-7], end_b + [0, 0, 5e-7]
            g = spec.body(f.body).add_geom(
                name=_unique(f"{f.body}_capsule{k}", taken),
                type=capsule,
                fromto=[*end_a.tolist(), *end_b.tolist()],
                size=[c.radius, 0, 0],
                contype=0,
                conaffinity=0,
                group=FIT_GROUP,
                mass=0,
                rgba=[0.2, 0.6, 1.0, 0.35],
            )
            caps.append(g.name)
    return caps, measured, fits


def _contacts(spec: Any, model: Any, bodies_of_robot: list[int]) -> bool:
    """The robot's geoms collide with obstacles and the floor, not with each other."""
    changed = False
    for g in range(model.ngeom):
        if int(model.geom_bodyid[g]) not in bodies_of_robot:
            continue
        if (model.geom_contype[g] or model.geom_conaffinity[g]) and (
            model.geom_contype[g],
            model.geom_conaffinity[g],
        ) != (1, 0):
            spec.geoms[g].contype, spec.geoms[g].conaffinity = 1, 0
            changed = True
    return changed


def read_capsule_file(path: Path, field_: str = "robot.capsules") -> dict[str, list[Capsule]]:
    """The capsules of a capsule file (`capsule_file_text`, edited): per body name, its
    capsules in the body's frame; one line naming what is wrong otherwise."""
    try:
        root = ET.parse(path).getroot()
    except (ET.ParseError, OSError) as exc:
        raise ConfigError(
            field_, str(path), f"a capsule file (MJCF) that can be read ({exc})"
        ) from None
    out: dict[str, list[Capsule]] = {}
    for body in root.iter("body"):
        name = body.attrib.get("name", "")
        for geom in body.findall("geom"):
            where = f"{field_}: <body name={name!r}> <geom>"
            try:
                ft = [float(x) for x in geom.attrib["fromto"].split()]
                R = float(geom.attrib["size"].split()[0])
            except (KeyError, ValueError, IndexError):
                raise ConfigError(
                    where, dict(geom.attrib), 'fromto="x y z x y z" and size="R" [m]'
                ) from None
            if len(ft) != 6 or not all(map(math.isfinite, ft + [R])) or R <= 0:
                raise ConfigError(
                    where, dict(geom.attrib), "a finite fromto (6 numbers) and radius > 0 [m]"
                )
            out.setdefault(name, []).append(Capsule(tuple(ft[:3]), tuple(ft[3:]), R))  # type: ignore[arg-type]
    if not out:
        raise ConfigError(
            field_, str(path), "a capsule file with <body name=...><geom fromto size/>"
        )
    return out


def capsule_file_text(model: Any, setup: ArmSetup, label: str) -> str:
    """The planner's capsules of a prepared arm as a capsule file a user can edit and give back
    (``[robot] capsules = "FILE"``): one ``<body>`` per link, its capsules in its own frame."""
    from mjnmpc._mujoco import mujoco

    lines = [
        f'<mujoco model="{label} capsules">',
        "  <!-- The planner's collision capsules, each in its link's frame [m]: edit them and give",
        '       this file back as [robot] capsules = "FILE". Each capsule must hold its link. -->',
        "  <worldbody>",
    ]
    by_body: dict[str, list[str]] = {}
    for name in setup.capsule_geoms:
        g = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, name)
        rot = np.zeros(9)
        mujoco.mju_quat2Mat(rot, model.geom_quat[g])
        half = rot.reshape(3, 3)[:, 2] * model.geom_size[g, 1]
        a, b = model.geom_pos[g] + half, model.geom_pos[g] - half
        ft = " ".join(f"{x:.6g}" for x in (*a, *b))
        by_body.setdefault(model.body(int(model.geom_bodyid[g])).name, []).append(
            f'      <geom type="capsule" fromto="{ft}" size="{model.geom_size[g, 0]:.6g}"/>'
        )
    for body, geoms in by_body.items():
        lines += [f'    <body name="{body}">', *geoms, "    </body>"]
    lines += ["  </worldbody>", "</mujoco>", ""]
    return "\n".join(lines)


def prepare_arm(
    spec: Any,
    model: Any,
    tool: str,
    *,
    tool_offset: Sequence[float] | None = None,
    capsules: Path | None = None,
    field_: str = "robot.mjcf",
) -> ArmSetup:
    """Edit ``spec`` (the file parsed; ``model`` is it compiled as given) into the arm the
    planner and the plant use; see the module's notes. Raises `ConfigError` (one line)."""
    site, tool_body, added_site = _tool(spec, model, tool, tool_offset, field_)
    chain = _chain_joints(model, tool_body)
    if not chain:
        raise ConfigError("robot.site", tool, "a tool on a link that a joint moves")
    _check_chain(model, chain, field_)
    bodies = _moving_bodies(model, chain)
    arm_geoms = [g for g in range(model.ngeom) if int(model.geom_bodyid[g]) in set(bodies)]
    robot_bodies = list(range(1, model.nbody))
    before = _names_snapshot(spec)
    _name_all(spec, model, chain, arm_geoms)
    given = None
    if capsules is not None:
        given = read_capsule_file(capsules)
        names = [model.body(b).name for b in bodies]
        for body in given:
            if body not in names:
                raise unknown_key("robot.capsules: body", body, names)
    frozen_set = set(range(model.njnt)) - set(chain)
    left = (
        set(_left_out(model, frozen_set, _rider(model, set(chain)))["actuator"])
        if frozen_set
        else set()
    )
    recoloured = _contacts(spec, model, robot_bodies)  # by model index: before geoms are added
    added = _motors(spec, model, chain, left, field_)
    caps, measured, fits = _capsules(spec, model, bodies, given)
    if not caps:
        raise ConfigError(
            field_, tool, "an arm with geometry on its links (the planner's collision model)"
        )
    frozen, left_out = _freeze(spec, model, chain, field_)
    edited = bool(
        added_site or frozen or added or fits or recoloured or before != _names_snapshot(spec)
    )
    return ArmSetup(
        site=site,
        chain=tuple(j.name for j in spec.joints),  # only the chain's are left
        frozen=frozen,
        left_out=left_out,
        added_motors=added,
        capsule_geoms=tuple(caps),
        collision_geoms=tuple(measured),
        fits=tuple(fits),
        edited=edited,
    )


def _names_snapshot(spec: Any) -> tuple:
    return (
        tuple(j.name for j in spec.joints),
        tuple(a.name for a in spec.actuators),
        tuple(g.name for g in spec.geoms),
    )
