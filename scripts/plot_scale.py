"""The README's figure of `mjnmpc bench`'s scale section: solve time, build time, real-time
factor and peak memory against the number of spheres in the scene.

    mjnmpc bench --json > bench.json
    python scripts/plot_scale.py bench.json docs/bench-scale.png
"""

import json
import sys

from mjnmpc.bench_scale import plot_scale


def main(argv) -> int:
    if len(argv) != 3:
        sys.stderr.write(__doc__)
        return 2
    with open(argv[1]) as fh:
        b = json.load(fh)
    plot_scale(b.get("scale", b), argv[2])  # a whole bench JSON, or its scale section
    print(f"wrote {argv[2]}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
