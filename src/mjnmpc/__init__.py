"""mjnmpc: fuzzy NMPC for path tracking and obstacle avoidance on a redundant 4-DOF arm.

A reproduction of Jasour & Farrokhi, "Path Tracking and Obstacle Avoidance for Redundant Robotic
Arms Using Fuzzy NMPC": MuJoCo is the plant, a CasADi model of the same arm is the planner.
"""

from mjnmpc.errors import ConfigError, MjnmpcError, RenderError, SolverError
from mjnmpc.model import ArmModel
from mjnmpc.obstacles import SphereObstacle
from mjnmpc.params import PAPER_ARM, ArmParams, MotorParams
from mjnmpc.plant import Measurement, Plant

__version__ = "0.1.0"

__all__ = ["ArmModel", "ArmParams", "ConfigError", "Measurement", "MjnmpcError", "MotorParams",
           "PAPER_ARM", "Plant", "RenderError", "SolverError", "SphereObstacle", "__version__"]
