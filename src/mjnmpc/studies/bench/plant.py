"""What a physics step of the plant costs as far obstacles are added (#15 item 2).

`plant_step_cost` times `mjnmpc.sim.plant.Plant.hold` on the paper arm with N spheres behind it,
for the old plant (``cull=False``: every sphere a mocap body, 3 N ``mjSENS_GEOMDIST`` sensors)
and the new one (spheres that cannot come within `mjnmpc.sim.plant.EXACT_BELOW` of a link left out),
side by side in one process, old and new interleaved, and returns medians. Pure measurement: it
prints nothing and writes nothing.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import Any

import numpy as np

from mjnmpc.sim.plant import Plant
from mjnmpc.world.obstacles import SphereObstacle

__all__ = ["alternatives_step_cost", "far_spheres", "plant_step_cost"]

START = (-0.27829966, 0.92523900, -1.74167937, -0.21815811)  # paper-workspace's start posture
VOLTAGES = (2.0, -1.5, 3.0, 1.0)  # [V] held: the arm moves (the path is the same old vs new)


def far_spheres(n: int, seed: int = 0) -> list[SphereObstacle]:
    """``n`` spheres of radius 5 cm behind the paper arm (x in [-5, -4] m, y in [-1, 1] m, z in
    [0, 1] m): at least 2.7 m from any link in any posture, so the new plant leaves all out."""
    rng = np.random.default_rng(seed)
    lo, hi = np.array([-5.0, -1.0, 0.0]), np.array([-4.0, 1.0, 1.0])
    return [
        SphereObstacle(tuple(float(x) for x in rng.uniform(lo, hi)), 0.05, name=f"far{i}")
        for i in range(n)
    ]


def _time_hold(plant: Plant, n_steps: int) -> float:
    plant.reset(START)
    t = time.perf_counter()
    plant.hold(VOLTAGES, n_steps)
    return (time.perf_counter() - t) / n_steps * 1e6


def _step_cost_row(
    n: int, empty: Plant, n_steps: int, repeats: int, timestep: float
) -> tuple[dict[str, Any], list[float]]:
    """`plant_step_cost`'s row for ``n`` far spheres, and the times of the plant without
    obstacles (``empty``) taken in the same rotation."""
    spheres = far_spheres(n)
    old = Plant(obstacles=spheres, timestep=timestep, cull=False)
    new = Plant(obstacles=spheres, timestep=timestep)
    old.reset(START)
    new.reset(START)
    same = bool(np.array_equal(old.hold(VOLTAGES, 200)["q"], new.hold(VOLTAGES, 200)["q"]))
    runs: dict[str, list[float]] = {"old": [], "new": [], "none": []}
    for _ in range(repeats):
        for name, plant in (("old", old), ("new", new), ("none", empty)):
            runs[name].append(_time_hold(plant, n_steps))
    row: dict[str, Any] = {
        name: {
            "us_per_step": float(np.median(runs[name])),
            "runs": runs[name],
            "sensors": int(p.n_distances),
        }
        for name, p in (("old", old), ("new", new))
    }
    row.update(
        kept_spheres=len(new.kept[0]),
        far_bound_m=float(new.far_bound),
        same_path=same,
        no_obstacles_us_per_step=float(np.median(runs["none"])),
        ratio_new_to_no_obstacles=row["new"]["us_per_step"] / float(np.median(runs["none"])),
    )
    return row, runs["none"]


def plant_step_cost(
    ns: Sequence[int] = (1, 2, 8, 64, 256),
    *,
    n_steps: int = 2000,
    repeats: int = 7,
    timestep: float = 1e-3,
) -> dict:
    """µs per physics step of `Plant.hold`, old (all pairs) vs new, for N far spheres.

    Args:
        ns: The sphere counts.
        n_steps: Physics steps per timed `Plant.hold` (one `mujoco.rollout` call).
        repeats: Timed holds per plant; old and new alternate; the medians are reported.
        timestep: Physics timestep [s] (RK4).

    Returns:
        ``{"timestep_s", "n_steps", "repeats", "placement", "no_obstacles": {"us_per_step",
        "runs"}, "N<n>": {"old": {"us_per_step", "runs", "sensors"}, "new": {...},
        "kept_spheres", "far_bound_m", "same_path", "no_obstacles_us_per_step",
        "ratio_new_to_no_obstacles"}}``; times in µs per physics step (medians; ``runs`` all
        of them; the plant without obstacles is timed in the same rotation, per N).
        ``same_path``: old and new trajectories bit-identical over 200 steps.
    """
    empty = Plant(timestep=timestep)
    _time_hold(empty, n_steps)  # warm up
    base: list[float] = []
    out: dict = {
        "timestep_s": timestep,
        "n_steps": n_steps,
        "repeats": repeats,
        "placement": " ".join((far_spheres.__doc__ or "").split(":")[0].split()),
    }
    for n in ns:
        out[f"N{n}"], none = _step_cost_row(n, empty, n_steps, repeats, timestep)
        base += none
    out["no_obstacles"] = {"us_per_step": float(np.median(base)), "runs": base}
    return out


_CONTACT = dict(  # a CONTACT sensor's settings: data "found dist", reduce mindist, num 1
    intprm=[1 | 8, 1, 1]
)


def _mocap_alternative(kind: str, robot: Any, spheres: list[SphereObstacle], margin: float) -> Any:
    """``broad_phase_only`` and ``contacts_mocap``: the plant's spec (mocap spheres) without its
    distance sensors; for ``contacts_mocap`` margin contacts and a CONTACT sensor per capsule."""
    from mjnmpc._mujoco import mujoco
    from mjnmpc.sim.plant import build_spec

    spec = build_spec(robot, spheres)
    for sensor in list(spec.sensors):
        spec.delete(sensor)
    if kind == "contacts_mocap":
        for g in spec.geoms:
            if g.name.startswith("obstacle_"):
                g.margin = g.gap = margin  # detected within margin, active only at margin - gap = 0
        for c in robot.capsule_geoms:
            spec.add_sensor(
                name=f"c_{c}",
                type=mujoco.mjtSensor.mjSENS_CONTACT,
                objtype=mujoco.mjtObj.mjOBJ_GEOM,
                objname=c,
                reftype=mujoco.mjtObj.mjOBJ_UNKNOWN,
                **_CONTACT,
            )
    return spec.compile()


def _static_alternative(kind: str, robot: Any, spheres: list[SphereObstacle], margin: float) -> Any:
    """``static_geomdist`` and ``static_contacts``: the spheres as geoms of one static body, one
    sensor per capsule matched by that body (GEOMDIST, or CONTACT with margin contacts)."""
    from mjnmpc._mujoco import mujoco

    S, Obj = mujoco.mjtSensor, mujoco.mjtObj
    spec = robot.spec()
    body = spec.worldbody.add_body(name="obstacles")
    m = margin if kind == "static_contacts" else 0.0
    for i, ob in enumerate(spheres):
        body.add_geom(
            name=f"obstacle_{i}",
            type=mujoco.mjtGeom.mjGEOM_SPHERE,
            pos=list(ob.centre),
            size=[ob.radius, 0, 0],
            contype=0,
            conaffinity=1,
            margin=m,
            gap=m,
        )
    ref = dict(objtype=Obj.mjOBJ_GEOM, reftype=Obj.mjOBJ_BODY, refname="obstacles")
    for c in robot.capsule_geoms:
        if kind == "static_contacts":
            spec.add_sensor(name=f"c_{c}", type=S.mjSENS_CONTACT, objname=c, **ref, **_CONTACT)
        else:
            spec.add_sensor(name=f"d_{c}", type=S.mjSENS_GEOMDIST, objname=c, cutoff=10.0, **ref)
    return spec.compile()


def _alternative(kind: str, spheres: list[SphereObstacle], margin: float) -> Any:
    """A compiled model of one of the mechanisms `alternatives_step_cost` compares."""
    from mjnmpc.sim.plant import paper_robot

    if kind == "all_pairs":
        return Plant(obstacles=spheres, cull=False).model
    if kind == "left_out":
        return Plant(obstacles=spheres).model
    if kind in ("broad_phase_only", "contacts_mocap"):
        return _mocap_alternative(kind, paper_robot(), spheres, margin)
    return _static_alternative(kind, paper_robot(), spheres, margin)


ALTERNATIVES = (
    "all_pairs",
    "broad_phase_only",
    "contacts_mocap",
    "static_geomdist",
    "static_contacts",
    "left_out",
)


def alternatives_step_cost(
    ns: Sequence[int] = (8, 64, 256), *, n_steps: int = 2000, repeats: int = 5, margin: float = 0.5
) -> dict:
    """µs per physics step of a bare `mujoco.rollout` (RK4, 1 ms) of the mechanisms considered
    for #15 item 2, with N far spheres (`far_spheres`), interleaved, medians:

    - ``all_pairs``: the old plant (mocap spheres, 3 N GEOMDIST sensors);
    - ``broad_phase_only``: the same without sensors (what collision detection alone costs);
    - ``contacts_mocap``: mocap spheres with ``margin = gap = margin`` (contacts found within
      the margin, active only on penetration) and one CONTACT sensor per capsule
      (``reduce = mindist``, ``data = found dist``: ``intprm = [9, 1, 1]``);
    - ``static_geomdist``: the spheres as geoms of one static body, one GEOMDIST sensor per
      capsule with that body as reference (MuJoCo loops over its geoms);
    - ``static_contacts``: that body with margin contacts and one CONTACT sensor per capsule;
    - ``left_out``: the new plant (far spheres left out).

    Returns ``{"margin_m", "n_steps", "repeats", "N<n>": {kind: us_per_step}}``.
    """
    from mjnmpc._mujoco import mujoco, rollout

    out: dict = {"margin_m": margin, "n_steps": n_steps, "repeats": repeats}
    spec_ = mujoco.mjtState.mjSTATE_FULLPHYSICS
    for n in ns:
        spheres = far_spheres(n)
        runs: dict[str, list[float]] = {k: [] for k in ALTERNATIVES}
        setups = []
        for kind in ALTERNATIVES:
            m = _alternative(kind, spheres, margin)
            d = mujoco.MjData(m)
            d.qpos[:] = START
            mujoco.mj_forward(m, d)
            x0 = np.empty(mujoco.mj_stateSize(m, spec_))
            mujoco.mj_getState(m, d, x0, spec_)
            setups.append((kind, m, d, x0, np.tile(VOLTAGES, (1, n_steps, 1))))
        for _ in range(repeats):
            for kind, m, d, x0, ctrl in setups:
                t = time.perf_counter()
                rollout.rollout(
                    m, d, x0[None], ctrl, control_spec=mujoco.mjtState.mjSTATE_CTRL, nstep=n_steps
                )
                runs[kind].append((time.perf_counter() - t) / n_steps * 1e6)
        out[f"N{n}"] = {k: float(np.median(v)) for k, v in runs.items()}
    return out


if (
    __name__ == "__main__"
):  # pragma: no cover - a manual check: python -m mjnmpc.studies.bench.plant
    import json

    print(
        json.dumps(
            {"plant": plant_step_cost(), "alternatives": alternatives_step_cost()},
            indent=1,
            default=float,
        )
    )
