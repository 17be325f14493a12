"""The multibody master: an Exudyn rover (chassis + N wheels on revolute joints)."""
from .rover import (DriveParameters, ExudynMaster, ExudynRover, RoverParameters, SolverParameters, WheelParameters,
                    build_rover)

__all__ = ["DriveParameters", "ExudynMaster", "ExudynRover", "RoverParameters", "SolverParameters", "WheelParameters",
           "build_rover"]
