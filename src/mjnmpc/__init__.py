"""mjnmpc: fuzzy NMPC for path tracking and obstacle avoidance on redundant arms.

A reproduction of Jasour & Farrokhi, "Path Tracking and Obstacle Avoidance for Redundant Robotic
Arms Using Fuzzy NMPC": MuJoCo is the plant, a CasADi model of the same arm is the planner.

The Python API (`mjnmpc.api`, re-exported here)::

    import mjnmpc

    scenario = mjnmpc.load_scenario("paper-workspace", {"duration": 10})  # [s]
    run = mjnmpc.run(scenario)                  # or mjnmpc.run(scenario, "fuzzy"), or your own
    print(run.metrics.rms_tracking_error_m, run.metrics.collisions)       # [m], physics steps
    run.write("runs/quickstart")                # metrics.json, log.npz, plant.mjb.gz
    run.plot()                                  # the paper's figures as PNGs, next to them

``import mjnmpc`` is light: it loads neither MuJoCo, CasADi nor matplotlib and does not touch the
environment; each name below loads its module on first use (PEP 562).
"""

from __future__ import annotations

from mjnmpc.errors import (
    ConfigError,
    ControllerError,
    MjnmpcError,
    OutputError,
    RenderError,
    RunInterrupted,
    SolverError,
    UnknownKeyError,
)

TYPE_CHECKING = False  # typing.TYPE_CHECKING without importing typing (the CLI's start-up)

__version__ = "0.1.0"

# name -> the module that defines it, imported on first access
_LAZY = {
    # the Python API
    "load_scenario": "mjnmpc.api",
    "override": "mjnmpc.api",
    "run": "mjnmpc.api",
    "Run": "mjnmpc.api",
    "Metrics": "mjnmpc.api",
    "Log": "mjnmpc.api",
    "Fields": "mjnmpc.api",
    "bundled_scenarios": "mjnmpc.scenario.load",
    "bundled_robots": "mjnmpc.robot.catalog",
    "Scenario": "mjnmpc.scenario.model",
    # writing controllers
    "Controller": "mjnmpc.control.base",
    "Task": "mjnmpc.control.base",
    "Measurement": "mjnmpc.types",
    "ControlInfo": "mjnmpc.types",
    # the loop, one level down
    "simulate": "mjnmpc.sim.loop",
    "RunResult": "mjnmpc.sim.loop",
    # the arm, the robots, the plant, the planner's model
    "ArmParams": "mjnmpc.robot.params",
    "MotorParams": "mjnmpc.robot.params",
    "PAPER_ARM": "mjnmpc.robot.params",
    "RobotDescription": "mjnmpc.robot.description",
    "RobotModel": "mjnmpc.model.base",
    "mjcf_robot": "mjnmpc.robot.catalog",
    "paper_robot": "mjnmpc.robot.catalog",
    "SphereObstacle": "mjnmpc.world.obstacles",
    "Plant": "mjnmpc.sim.plant",
    "ArmModel": "mjnmpc.model",
}

__all__ = [
    "__version__",
    "ArmModel",
    "ArmParams",
    "bundled_robots",
    "bundled_scenarios",
    "ConfigError",
    "ControlInfo",
    "Controller",
    "ControllerError",
    "Fields",
    "load_scenario",
    "Log",
    "Measurement",
    "Metrics",
    "mjcf_robot",
    "MjnmpcError",
    "MotorParams",
    "OutputError",
    "override",
    "PAPER_ARM",
    "paper_robot",
    "Plant",
    "RenderError",
    "RobotDescription",
    "RobotModel",
    "run",
    "Run",
    "RunInterrupted",
    "RunResult",
    "Scenario",
    "simulate",
    "SolverError",
    "SphereObstacle",
    "Task",
    "UnknownKeyError",
]


def __getattr__(name: str):
    module = _LAZY.get(name)
    if module is None:
        import difflib

        close = difflib.get_close_matches(name, list(_LAZY), n=1)
        hint = f"; did you mean {close[0]!r}?" if close else ""
        raise AttributeError(f"module 'mjnmpc' has no attribute {name!r}{hint}")
    import importlib

    value = getattr(importlib.import_module(module), name)
    globals()[name] = value  # once loaded, a plain attribute
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))


if TYPE_CHECKING:  # what type checkers and IDEs see; nothing is imported at run time
    from mjnmpc.api import Fields, Log, Metrics, Run, load_scenario, override, run
    from mjnmpc.control.base import Controller, Task
    from mjnmpc.model import ArmModel
    from mjnmpc.model.base import RobotModel
    from mjnmpc.robot.catalog import bundled_robots, mjcf_robot, paper_robot
    from mjnmpc.robot.description import RobotDescription
    from mjnmpc.robot.params import PAPER_ARM, ArmParams, MotorParams
    from mjnmpc.scenario.load import bundled_scenarios
    from mjnmpc.scenario.model import Scenario
    from mjnmpc.sim.loop import RunResult, simulate
    from mjnmpc.sim.plant import Plant
    from mjnmpc.types import ControlInfo, Measurement
    from mjnmpc.world.obstacles import SphereObstacle
