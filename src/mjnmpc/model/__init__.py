"""The analytic model of the arm (CasADi; no MuJoCo import)."""

from mjnmpc.model.arm import PREDICTORS, ArmModel

__all__ = ["ArmModel", "PREDICTORS"]
