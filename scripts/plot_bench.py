"""The README's figures of `mjnmpc bench`: the horizon section (solve median vs Np per Nc, ours
vs CasADi + IPOPT vs CasADi + fatrop, log y) and the scale section (solve, build, real-time
factor and memory against the number of spheres), from one bench JSON.

    mjnmpc bench --json > bench.json
    python scripts/plot_bench.py bench.json docs      # docs/bench-horizon.png, docs/bench-scale.png
"""

import json
import sys
from pathlib import Path

from mjnmpc.studies.bench.horizon import plot_horizon
from mjnmpc.studies.bench.scale import plot_scale


def main(argv) -> int:
    if len(argv) != 3:
        sys.stderr.write(__doc__)
        return 2
    with open(argv[1]) as fh:
        b = json.load(fh)
    out = Path(argv[2])
    for key, plot in (("horizon", plot_horizon), ("scale", plot_scale)):
        if key in b:
            plot(b[key], out / f"bench-{key}.png")
            print(f"wrote {out / f'bench-{key}.png'}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
