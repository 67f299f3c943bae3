"""Controllers: the interface, fixed-weight NMPC and fuzzy NMPC."""

from mjnmpc.control.base import Controller, Task
from mjnmpc.control.nmpc import NmpcConfig, NmpcController, NmpcProblem, NmpcSolution

__all__ = ["Controller", "NmpcConfig", "NmpcController", "NmpcProblem", "NmpcSolution", "Task"]
