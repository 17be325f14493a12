"""The rover master a scenario asks for: kept apart so that master.rover and master.planar never import each other."""
from __future__ import annotations

from .base import RoverMaster
from .parameters import RoverParameters, SolverParameters
from .planar import PlanarExudynRover
from .rover import ExudynRover


def build_rover(params: RoverParameters, solver: SolverParameters, ground_surface) -> RoverMaster:
    """The 3D rover, or the planar one for ``params.planar``."""
    if params.planar:
        return PlanarExudynRover(params, solver, ground_surface)
    return ExudynRover(params, solver, ground_surface)
