"""The planner's collision capsules of an arm (`mjnmpc.robot.fit`), for a user to see and edit:
``mjnmpc capsules --robot FILE --site TOOL --out DIR`` writes

- ``capsules.png``: the capsules (blue) over each link's own geometry (grey), at the home
  posture, with each fitted link's worst outward gap;
- ``capsules.xml``: the capsules as a small MJCF, one ``<body>`` per link in its own frame, that
  a user can edit and give back as ``[robot] capsules = "capsules.xml"``;
- ``capsules.json``: per link, its capsules, where they came from, the gap and volume ratio.

matplotlib (no OpenGL), so it works on a server.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from mjnmpc._mujoco import mujoco
from mjnmpc.robot.description import RobotDescription

__all__ = ["capsule_table", "write_capsules"]


def capsule_table(robot: RobotDescription) -> list[dict[str, Any]]:
    """Per link with capsules: ``body``, ``source`` (its own capsules, a fit of its collision or
    visual geoms, or the user's file), ``capsules`` [(a, b, R)] in the link's frame [m], the worst
    outward ``gap_mm`` and the ``volume_ratio`` (None where not fitted)."""
    model = robot.compiled()
    fits = {f.body: f for f in robot.setup.fits} if robot.setup is not None else {}
    rows: dict[str, dict[str, Any]] = {}
    for name in robot.capsule_geoms:
        g = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, name)
        body = model.body(int(model.geom_bodyid[g])).name
        rot = np.zeros(9)
        mujoco.mju_quat2Mat(rot, model.geom_quat[g])
        half = rot.reshape(3, 3)[:, 2] * model.geom_size[g, 1]
        a, b = model.geom_pos[g] + half, model.geom_pos[g] - half
        fit = fits.get(body)
        row = rows.setdefault(
            body,
            {
                "body": body,
                "source": "own" if fit is None else fit.source,
                "capsules": [],
                "gap_mm": None if fit is None or not np.isfinite(fit.gap) else fit.gap * 1e3,
                "volume_ratio": None
                if fit is None or not np.isfinite(fit.volume_ratio)
                else fit.volume_ratio,
            },
        )
        row["capsules"].append([a.tolist(), b.tolist(), float(model.geom_size[g, 0])])
    return list(rows.values())


def _geom_points(model: Any, data: Any, g: int) -> np.ndarray:
    """World points of a geom's surface (a mesh's vertices, a primitive's samples) to draw."""
    T = mujoco.mjtGeom
    kind, size = int(model.geom_type[g]), model.geom_size[g]
    if kind == T.mjGEOM_MESH:
        k = int(model.geom_dataid[g])
        a, n = model.mesh_vertadr[k], model.mesh_vertnum[k]
        local = model.mesh_vert[a : a + n][:: max(1, n // 400)].astype(float)
    else:
        u = np.random.default_rng(g).normal(size=(300, 3))
        u /= np.linalg.norm(u, axis=1, keepdims=True)
        if kind == T.mjGEOM_BOX:
            local = np.clip(u * 2, -1, 1) * size
        elif kind in (T.mjGEOM_CAPSULE, T.mjGEOM_CYLINDER):
            local = np.c_[u[:, :2] * size[0], np.linspace(-size[1], size[1], len(u))]
        else:
            local = u * size[0] if kind == T.mjGEOM_SPHERE else u * size
    return data.geom_xpos[g] + local @ data.geom_xmat[g].reshape(3, 3).T


def _capsule_wire(a: np.ndarray, b: np.ndarray, R: float) -> list[np.ndarray]:
    """Lines outlining a capsule: rings along the axis and four meridians."""
    u = b - a
    L = float(np.linalg.norm(u))
    u = u / L if L > 1e-12 else np.array([0.0, 0.0, 1.0])
    e1 = np.cross(u, [1.0, 0, 0] if abs(u[0]) < 0.9 else [0, 1.0, 0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(u, e1)
    ang = np.linspace(0, 2 * np.pi, 33)
    lines = [c + R * (np.outer(np.cos(ang), e1) + np.outer(np.sin(ang), e2)) for c in (a, b)]
    th = np.linspace(0, np.pi / 2, 9)
    for e in (e1, -e1, e2, -e2):
        cap_b = b + R * (np.outer(np.cos(th), e) + np.outer(np.sin(th), u))
        cap_a = a + R * (np.outer(np.cos(th), e) - np.outer(np.sin(th), u))
        lines.append(np.vstack([cap_a[::-1], cap_b]))
    return lines


def write_capsules(robot: RobotDescription, out: str | Path) -> list[Path]:
    """Write ``capsules.png``, ``capsules.xml`` and ``capsules.json`` for ``robot`` into ``out``
    (see the module's notes); returns the paths."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from mjnmpc.robot.prepare import capsule_file_text

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    model = robot.compiled()
    data = mujoco.MjData(model)
    data.qpos[:] = robot.home
    mujoco.mj_kinematics(model, data)
    fig = plt.figure(figsize=(8, 8))
    ax = fig.add_subplot(projection="3d")
    for name in robot.measured_geoms:
        g = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, name)
        p = _geom_points(model, data, g)
        ax.scatter(p[:, 0], p[:, 1], p[:, 2], s=1, c="0.45", alpha=0.5)
    for name in robot.capsule_geoms:
        g = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, name)
        axis = data.geom_xmat[g].reshape(3, 3)[:, 2] * model.geom_size[g, 1]
        a, b = data.geom_xpos[g] + axis, data.geom_xpos[g] - axis
        for line in _capsule_wire(a, b, float(model.geom_size[g, 0])):
            ax.plot(line[:, 0], line[:, 1], line[:, 2], c="tab:blue", lw=0.7)
    ids = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, n) for n in robot.capsule_geoms]
    pts = data.geom_xpos[ids]
    centre = (pts.min(axis=0) + pts.max(axis=0)) / 2
    span = max(float(np.ptp(pts, axis=0).max()) / 2 + float(model.geom_size[ids, 0].max()), 0.1)
    ax.set_xlim(centre[0] - span, centre[0] + span)
    ax.set_ylim(centre[1] - span, centre[1] + span)
    ax.set_zlim(centre[2] - span, centre[2] + span)
    ax.set_box_aspect((1, 1, 1))
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    table = capsule_table(robot)
    worst = [r for r in table if r["gap_mm"] is not None]
    title = f"{robot.name}: {len(robot.capsule_geoms)} capsules on {len(table)} links"
    if worst:
        w = max(worst, key=lambda r: r["gap_mm"])
        title += f" (worst outward gap {w['gap_mm']:.0f} mm, {w['body']})"
    ax.set_title(title, fontsize=9)
    png, xml, js = out / "capsules.png", out / "capsules.xml", out / "capsules.json"
    fig.savefig(png, dpi=110)
    plt.close(fig)
    if robot.setup is not None:
        xml.write_text(capsule_file_text(model, robot.setup, robot.name))
    js.write_text(json.dumps(table, indent=1))
    return [png, xml, js] if robot.setup is not None else [png, js]
