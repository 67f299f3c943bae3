"""A JSON-able snapshot of every field of a parsed `Scenario`, exact to the last bit of every
float (JSON keeps Python's shortest repr, which round-trips), for the schema-equivalence test.

``python tests/scenario_snapshot.py`` rewrites ``tests/data/scenario_baseline.json`` from the
parser in the working tree: it was run once, on the hand-written parser before the schema
replaced it (commit 013a484), and the test compares the schema's parser against that file.
"""

from __future__ import annotations

import copy
import dataclasses
import hashlib
import json
import sys
from pathlib import Path

import numpy as np

BASELINE = Path(__file__).parent / "data" / "scenario_baseline.json"
# the six scenarios bundled before issue 16's paths, and two variants the parser treats
# differently: IK instead of initial_joints, and segment times instead of a speed
NAMES = ("arm7-workcell", "free", "paper-fuzzy", "paper-on-path", "paper-workspace", "workcell")


def _plain(v):
    if isinstance(v, np.ndarray):
        return _plain(v.tolist())
    if isinstance(v, (np.floating, np.integer, np.bool_)):
        return v.item()
    if dataclasses.is_dataclass(v) and not isinstance(v, type):
        return {f.name: _plain(getattr(v, f.name)) for f in dataclasses.fields(v)}
    if isinstance(v, dict):
        return {str(k): _plain(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_plain(x) for x in v]
    if isinstance(v, Path):
        return v.name  # the folder differs between checkouts
    return v


def _digest(a) -> str:
    return hashlib.sha256(np.ascontiguousarray(a).tobytes()).hexdigest()[:16]


def snapshot(sc) -> dict:
    """Every field of a Scenario as plain JSON values."""
    ref = sc.reference
    ts = np.linspace(-1.0, 1.2 * ref.period, 37)
    r = sc.robot
    return {
        "name": sc.name,
        "description": sc.description,
        "duration": sc.duration,
        "initial_joints": _plain(sc.initial_joints),
        "start_clearance": sc.start_clearance,
        "reference": {
            "waypoints": _plain(ref.waypoints),
            "closed": ref.closed,
            "speed": ref.speed,
            "period": ref.period,
            "length": ref.length,
            "segment_times": _plain(ref.segment_times),
            "position_at": _plain(ref.position_at(ts)),
        },
        "obstacles": _plain(sc.obstacles),
        "shapes": [
            {
                "name": s.name,
                "kind": s.kind,
                "vertices": _digest(s.vertices),
                "faces": _digest(s.faces),
                "half_sizes": _plain(s.half_sizes),
                "pos": _plain(s.pos),
                "quat": _plain(s.quat),
                "source": Path(s.source).name if s.source else None,
                "watertight": s.watertight,
                "max_spheres": s.max_spheres,
                "key": s.key,
            }
            for s in sc.shapes
        ],
        "controller": _plain(sc.controller),
        "plant_arm": _plain(sc.plant_arm),
        "planner_arm": _plain(sc.planner_arm),
        "timestep": sc.timestep,
        "mjcf": sc.mjcf,
        "raw": _plain(sc.raw),
        "period": sc.period,
        "robot": {
            "name": r.name,
            "nq": r.nq,
            "joint_names": list(r.joint_names),
            "actuator_names": list(r.actuator_names),
            "site": r.site,
            "capsule_geoms": list(r.capsule_geoms),
            "ctrl_range": _plain(r.ctrl_range),
            "max_joint_speed": _plain(r.max_joint_speed),
            "reach": r.reach,
            "reach_centre": _plain(r.reach_centre),
            "floor_z": r.floor_z,
            "base_column": _plain(r.base_column),
            "arm": _plain(r.arm),
            "mjcf": _plain(r.mjcf),
            "viscous_friction": _plain(r.viscous_friction),
            "dry_friction": _plain(r.dry_friction),
            "mass_scale": r.mass_scale,
            "key": r.key,
        },
        "planner_obstacles": _plain(sc.planner_obstacles),
        "planner_robot_key": sc.planner_robot.key,
        "planner_robot_mass_scale": sc.planner_robot.mass_scale,
    }


def cases() -> dict[str, tuple[dict, Path]]:
    """The inputs: each bundled file's dictionary (frozen in the baseline, so that later edits
    of the files do not move it) and variants."""
    from mjnmpc.scenario.load import read_scenario_file

    out = {}
    for n in NAMES:
        data, path = read_scenario_file(n)
        out[n] = data
    ik = copy.deepcopy(out["paper-workspace"])
    del ik["initial_joints"]
    out["paper-workspace/ik"] = ik
    seg = copy.deepcopy(out["free"])
    seg["path"] = {
        "waypoints": [[0.7, -0.2, -0.15], [0.7, 0.2, -0.15], [0.7, 0.2, 0.15]],
        "segment_times": [10.0, 8],
        "closed": False,
    }
    seg["plant"] = {
        "viscous_friction": [0.1, 0.1, 0.2, 0.2],
        "dry_friction": [0, 0, 0.1, 0.1],
        "mass_scale": 1.1,
        "timestep": 0.0005,
    }
    seg["controller"] = {
        "kind": "fuzzy",
        "Np": 6,
        "Nc": 2,
        "boundary": 0.25,
        "Dp_range": [0, 2],
        "fuzzy_iterations": 3,
    }
    out["free/segments"] = seg
    return out


def parse_case(data: dict):
    from mjnmpc.scenario.load import bundled_scenarios
    from mjnmpc.scenario.parse import parse_scenario

    folder = Path(bundled_scenarios()["free"]).parent
    return parse_scenario(copy.deepcopy(data), default_name="x", base_dir=folder)


def main() -> None:
    doc = {}
    for key, data in cases().items():
        doc[key] = {"input": data, "parsed": snapshot(parse_case(data))}
    BASELINE.parent.mkdir(exist_ok=True)
    BASELINE.write_text(json.dumps(doc, indent=1, sort_keys=True) + "\n")
    print(f"wrote {BASELINE}: {', '.join(doc)}", file=sys.stderr)


if __name__ == "__main__":
    main()
