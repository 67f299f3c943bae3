"""The README's figure of `mjnmpc bench`'s horizon section: solve median vs Np per Nc, ours vs
CasADi + IPOPT vs CasADi + fatrop, log y.

    mjnmpc bench --json > bench.json
    python scripts/plot_horizon.py bench.json docs/bench-horizon.png
"""

import json
import sys

from mjnmpc.bench import plot_horizon


def main(argv) -> int:
    if len(argv) != 3:
        sys.stderr.write(__doc__)
        return 2
    with open(argv[1]) as fh:
        b = json.load(fh)
    plot_horizon(b.get("horizon", b), argv[2])  # a whole bench JSON, or its horizon section
    print(f"wrote {argv[2]}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
