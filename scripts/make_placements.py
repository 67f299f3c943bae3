"""Random obstacle placements for the #17 sweeps, written into the specs' [grid] blocks.

Every evidence case starts with every link farther than the fuzzy boundary (Section V,
params.FUZZY_BOUNDARY = 0.2 m) from every obstacle. A sweep's [random] draws cannot be
conditioned on that, so the placements are drawn here -- uniform in the README's box (within
15 cm of the path's plane, 10 cm beyond its edges), one sphere of radius 5 cm, a draw rejected
when MuJoCo's start distance of any link is <= the boundary or the scenario refuses it -- and
listed as a grid of ``obstacles.0.centre`` values. Every setting of a spec runs every listed
placement (paired), and a seed's placements are the same in every spec that uses the seed.

    python scripts/make_placements.py [SPEC ...]   # rewrites the [grid] blocks (default: all below)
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


def main(argv=None) -> int:
    names = (argv if argv is not None else sys.argv[1:]) or list(SPECS)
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
