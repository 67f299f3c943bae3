"""Random obstacle placements for the #17 sweeps, written into the specs' [grid] blocks.

Every evidence case starts with every link farther than the fuzzy boundary (Section V,
params.FUZZY_BOUNDARY = 0.2 m) from every obstacle. A sweep's [random] draws cannot be
conditioned on that, so the placements are drawn here -- uniform in the README's box (within
15 cm of the path's plane, 10 cm beyond its edges), one sphere of radius 5 cm, a draw rejected
when MuJoCo's start distance of any link is <= the boundary or the scenario refuses it -- and
listed as a grid of ``obstacles.0.centre`` values. Every setting of a spec runs every listed
placement (paired), and a seed's placements are the same in every spec that uses the seed.

    python scripts/make_placements.py [SPEC ...]   # rewrites the [grid] blocks (default: all below)
    python scripts/make_placements.py --paper     # the rule that placed paper-workspace's spheres

``--paper`` reproduces the placement of the two spheres of ``paper-workspace`` (and
``paper-fuzzy``), by this rule, fixed before it was run (#26): 5 cm spheres on the 1 cm grid
within 10 cm of the #17 centres (which imitate the paper's Figs. 3-7: two obstacles inside the
workspace on the links' way), among the centres that

* (a) start farther than the 0.2 m boundary from every link (MuJoCo's distances),
* (b) lie at least 15 cm from the path (avoiding them is a change of posture, the arm's
  redundancy, not leaving the path),
* (c) the obstacle-free arm (the ``free`` run, which R = 0 repeats) meets: the forearm first
  and at least 2 cm deep for the first sphere; the hand first, at least 2 cm deep, at least
  5 s after the first sphere's contact and at least 12 cm from it for the second,
* (d) the bundled weights (R = 0.8, the default 10 ms step) keep clear by at least 5 mm, at the
  centre and at its six neighbours 1 cm away (not a knife edge),

the nearest to the #17 centre (ties in grid order). Then it judges what the rule did not use:
R = 0 with both, R = 1.3, the fuzzy tuner, the plant's masses x0.8..x1.2, the 1 ms step.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from mjnmpc.robot.params import FUZZY_BOUNDARY
from mjnmpc.scenario.load import load_scenario
from mjnmpc.sim.plant import Plant

BOX = ([0.55, -0.30, -0.25], [0.85, 0.30, 0.25])  # [m], as the fuzzy-vs-fixed sweep
RADIUS = 0.05  # [m]
BASE = "paper-on-path"
SWEEPS = Path(__file__).resolve().parents[1] / "src" / "mjnmpc" / "studies" / "sweeps"
# spec file -> (seed, placements): the map, the tuner's training set and its held-out set
SPECS = {"claim-map.toml": (1, 100), "tuner-train.toml": (2, 100), "tuner-heldout.toml": (3, 100)}
MARK = "# -- placements: written by scripts/make_placements.py (seed {seed}, {n} draws) --"


def placements(seed: int, n: int) -> list[list[float]]:
    rng = np.random.default_rng(seed)
    out = []
    while len(out) < n:
        c = [round(float(x), 4) for x in rng.uniform(*BOX)]
        try:
            sc = load_scenario(BASE, [f"obstacles.0.centre={c}", f"obstacles.0.radius={RADIUS}"])
        except Exception:
            continue
        plant = Plant(sc.robot, sc.obstacles, timestep=sc.timestep, shapes=sc.shapes)
        plant.reset(sc.initial_joints)
        if np.all(plant.distances() > FUZZY_BOUNDARY):
            out.append(c)
    return out


PAPER_CENTRES = ([0.39, 0.16, 0.15], [0.55, 0.17, 0.17])  # [m] #17's, the grid's anchors
PAPER_DEPTH, PAPER_MARGIN, PAPER_PATH = 0.02, 0.005, 0.15  # [m] rules (c), (d), (b)
FOREARM, HAND = 1, 2  # the paper arm's capsules: upper arm, forearm, hand


def _link_sweep() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The obstacle-free arm (``free``: R = 0 repeats it until it meets a sphere): times [s],
    capsule axes (S, K, 2, 3) [m] at the plant's 10 ms log, capsule radii [m]."""
    from mjnmpc.sim.loop import simulate

    free = simulate(load_scenario("free"))
    robot = load_scenario("paper-workspace").robot
    segs = np.stack([robot.capsule_points(q) for q in free.log["q_fine"]])
    return free.log["t_fine"], segs, robot.capsule_radii


def _screen(c0, sweep) -> tuple[np.ndarray, dict]:
    """The 1 cm grid within 10 cm of ``c0`` and, per centre, rules (a)-(c)'s numbers: start
    distance, path distance, depth [m] and first contact time [s] of each link."""
    from mjnmpc.control.slots import pair_distances

    t, segs, radii = sweep
    ax = np.round(np.arange(-0.10, 0.10 + 1e-9, 0.01), 2)
    grid = np.stack(np.meshgrid(ax, ax, ax, indexing="ij"), -1).reshape(-1, 3)
    cand = np.round(np.asarray(c0) + grid, 2)
    r = np.full(len(cand), RADIUS)
    depth = np.full((len(cand), segs.shape[1]), -np.inf)
    first = np.full((len(cand), segs.shape[1]), np.inf)
    for i in range(0, len(t), 400):
        s = segs[i : i + 400]
        d = pair_distances(s, radii, np.broadcast_to(cand, (len(s), *cand.shape)), r)
        depth = np.maximum(depth, -d.min(axis=0).T)
        hit = d < 0
        when = np.where(hit.any(axis=0), t[i : i + 400][np.argmax(hit, axis=0)], np.inf)
        first = np.minimum(first, when.T)
    start = pair_distances(segs[:1], radii, cand[None], r)[0].min(axis=0)
    path = load_scenario("paper-workspace").reference.distance_to_path(cand)
    return cand, {"start": start, "path": path, "depth": depth, "first": first}


def _run(spheres, sets=()) -> dict:
    obs = ", ".join(f"{{centre={list(map(float, c))}, radius={RADIUS}}}" for c in spheres)
    from mjnmpc.sim.loop import simulate

    return simulate(load_scenario("paper-workspace", [f"obstacles=[{obs}]", *sets])).metrics


def _starts_outside(spheres) -> bool:
    obs = ", ".join(f"{{centre={list(map(float, c))}, radius={RADIUS}}}" for c in spheres)
    sc = load_scenario("paper-workspace", [f"obstacles=[{obs}]"])
    plant = Plant(sc.robot, sc.obstacles, timestep=sc.timestep, shapes=sc.shapes)
    plant.reset(sc.initial_joints)
    return bool(np.all(plant.distances() > FUZZY_BOUNDARY))


def _clear_robustly(spheres, k) -> bool:
    """Rule (d): R = 0.8 keeps ``PAPER_MARGIN`` clear with sphere ``k`` at its centre and at
    each of its six neighbours 1 cm away."""
    for dv in np.vstack([np.zeros(3), np.eye(3) * 0.01, -np.eye(3) * 0.01]):
        moved = [np.round(np.asarray(c) + (dv if i == k else 0), 2) for i, c in enumerate(spheres)]
        m = _run(moved)
        if m["collisions"] or m["min_clearance_m"] < PAPER_MARGIN:
            return False
    return True


def _choose(k, link, placed, sweep, extra=lambda cand, s: True) -> tuple[np.ndarray, float]:
    """The nearest centre to ``PAPER_CENTRES[k]`` meeting rules (a)-(d) for ``link``, with the
    spheres ``placed`` already; its first contact time [s]."""
    cand, s = _screen(PAPER_CENTRES[k], sweep)
    met = (
        (s["start"] > FUZZY_BOUNDARY)
        & (s["path"] >= PAPER_PATH)
        & (np.argmin(s["first"], axis=1) == link)
        & (s["depth"][:, link] >= PAPER_DEPTH)
        & extra(cand, s)
    )
    near = np.linalg.norm(cand - np.asarray(PAPER_CENTRES[k]), axis=1)
    for j in np.flatnonzero(met)[np.argsort(near[met], kind="stable")]:
        spheres = [*placed, cand[j]]
        if _starts_outside(spheres) and _clear_robustly(spheres, k):
            print(
                f"sphere {k + 1}: {cand[j].tolist()} (depth {s['depth'][j, link]:.3f} m, "
                f"first contact {s['first'][j, link]:.2f} s, {int(met.sum())} met (a)-(c))"
            )
            return cand[j], float(s["first"][j, link])
    raise SystemExit(f"no centre meets the rule for sphere {k + 1}")


def paper_spheres() -> list[np.ndarray]:
    """The rule of the module docstring: paper-workspace's two sphere centres [m]."""
    sweep = _link_sweep()
    c1, t1 = _choose(0, FOREARM, [], sweep)

    def after_first(cand, s):
        return (s["first"][:, HAND] >= t1 + 5.0) & (np.linalg.norm(cand - c1, axis=1) >= 0.12)

    c2, _ = _choose(1, HAND, [c1], sweep, after_first)
    return [c1, c2]


def judge(spheres) -> None:
    """What the rule did not use, one line each."""
    for label, sets in (
        ("R=0.8 (bundled)", []),
        ("R=0", ["controller.R=0"]),
        ("R=1.3", ["controller.R=1.3"]),
        ("fuzzy", ['controller.kind="fuzzy"']),
        *((f"R=0.8, masses x{s}", [f"plant.mass_scale={s}"]) for s in (0.8, 0.9, 1.1, 1.2)),
        ("R=0.8 at 1 ms", ["plant.timestep=0.001"]),
        ("R=0 at 1 ms", ["controller.R=0", "plant.timestep=0.001"]),
    ):
        m = _run(spheres, sets)
        print(
            f"  {label:<20} rms {1e3 * m['rms_tracking_error_m']:6.2f} mm, clearance "
            f"{1e3 * m['min_clearance_m']:7.2f} mm, contact steps {m['collisions']}"
        )


def main(argv=None) -> int:
    names = (argv if argv is not None else sys.argv[1:]) or list(SPECS)
    if names == ["--paper"]:
        spheres = paper_spheres()
        judge(spheres)
        return 0
    for name in names:
        seed, n = SPECS[name]
        path = SWEEPS / name
        text = path.read_text()
        head = text.split("# -- placements:")[0].rstrip() + "\n\n"
        cs = placements(seed, n)
        block = [MARK.format(seed=seed, n=n), "[grid]", '"obstacles.0.centre" = [']
        block += [f"  [{c[0]}, {c[1]}, {c[2]}]," for c in cs] + ["]", ""]
        path.write_text(head + "\n".join(block))
        print(f"{path}: {n} placements (seed {seed})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
