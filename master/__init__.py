"""The multibody master: an Exudyn rover (chassis + N wheels on revolute joints)."""
from .rover import DriveParameters, ExudynRover, RoverParameters, SolverParameters, WheelParameters

__all__ = ["DriveParameters", "ExudynRover", "RoverParameters", "SolverParameters", "WheelParameters"]
