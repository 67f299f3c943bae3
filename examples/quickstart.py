"""Quickstart: the Python API on one page.

1. ``paper-workspace`` (the paper's rectangle past two spheres), shortened to 10 s, with the
   scenario's own controller (fixed-weight NMPC): print the metrics, write ``metrics.json``,
   ``log.npz``, ``plant.mjb.gz`` and the paper's figures into ``OUT/paper-workspace/``.
2. A controller written here, `LookAhead`, on the obstacle-free scenario ``free``: its metrics,
   and its run written into ``OUT/free-lookahead/``.

Usage::

    python examples/quickstart.py [OUT]      # default OUT: a new temporary folder
"""

from __future__ import annotations

import argparse
import json
import tempfile
from pathlib import Path

import numpy as np

import mjnmpc


class LookAhead(mjnmpc.Controller):
    """Inverse kinematics on the path one and two periods ahead, then the voltages that give the
    acceleration to get there (computed torque through the planner's model of the arm).

    It knows nothing of obstacles: a baseline for ``free``, not for ``paper-workspace``.
    """

    period = 0.5  # [s] sampling period T: a whole multiple of plant.timestep (10 ms by default)

    def reset(self, task: mjnmpc.Task) -> None:
        self.reference = task.reference  # the path and its timing
        self.model = task.planner_model()  # numpy: fk, jacobian, qdd, inverse_kinematics
        self.lo, self.hi = task.robot.ctrl_min, task.robot.ctrl_max  # [V]

    def compute(self, m: mjnmpc.Measurement) -> np.ndarray:
        T = self.period
        q1 = self.model.inverse_kinematics(self.reference.position_at(m.t + T), m.q)
        q2 = self.model.inverse_kinematics(self.reference.position_at(m.t + 2 * T), q1)
        qd1 = (q2 - q1) / T  # the joint speeds to have at the next sample [rad/s]
        # reach qd1 in one period, and correct the position error on the way [rad/s^2]
        qdd = (qd1 - m.qd) / T + (q1 - m.q - (m.qd + qd1) * T / 2) / T**2
        # the motors make the model's acceleration affine in the voltages: qdd = a0 + B v
        a0 = self.model.qdd(m.q, m.qd, np.zeros_like(m.q))
        B = np.column_stack([self.model.qdd(m.q, m.qd, e) - a0 for e in np.eye(len(m.q))])
        return np.clip(np.linalg.solve(B, qdd - a0), self.lo, self.hi)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description="The mjnmpc Python API in one page.")
    parser.add_argument("out", nargs="?", help="output folder (default: a new temporary folder)")
    args = parser.parse_args(argv)
    out = Path(args.out) if args.out else Path(tempfile.mkdtemp(prefix="mjnmpc-quickstart-"))

    # 1. A bundled scenario, shortened, with its own controller.
    scenario = mjnmpc.load_scenario("paper-workspace", {"duration": 10})  # [s]
    run = mjnmpc.run(scenario)
    print(f"{scenario.name}, {run.metrics.controller} NMPC, {scenario.duration:g} s: {run.status}")
    print(json.dumps(run.metrics.to_dict(), indent=2))
    print(f"  log: {len(run.log.t)} samples, joints {run.log.q.shape}, tool {run.log.ee.shape}")
    print(f"  wrote {run.write(out / scenario.name, overwrite=True)}")
    for path in run.plot():
        print(f"  wrote {path}")

    # 2. Your own controller: any object with period, reset(task) and compute(measurement).
    mine = mjnmpc.run("free", LookAhead())
    m = mine.metrics
    print(
        f"free, {m.controller}: {mine.status}, rms {m.rms_tracking_error_m * 1e3:.2f} mm, "
        f"max {m.max_tracking_error_m * 1e3:.2f} mm, invalid commands {m.invalid_commands}"
    )
    print(f"  wrote {mine.write(out / 'free-lookahead', overwrite=True)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
