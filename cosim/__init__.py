"""Co-simulation core: the pose -> wrench contract (version 2), the slave proxy and lifecycle, the shared
terrain, the fixed-step orchestrator, recorders and the FMU adapter. Knows the contract, not the physics,
Exudyn or YAML: it imports nothing from master/, contact_slaves/ or cosim_app/."""
from .contract import (CONTACT_PLANE, NO_TERRAIN, TERRAIN_WINDOW, ContactPlane, Diagnostic, LayerSpec, SlaveInfo,
                       StepInput, StepResult, TerrainWindow, WheelSpec, WheelState, Wrench)
from .errors import ConfigError, CosimError, SimulationError
from .slave import ContactSlave, LifecycleError, SlaveProxy, SlaveStateNotSupported
from .terrain import HeightField, SoilParameters

__version__ = "0.1.0"
__all__ = ["CONTACT_PLANE", "NO_TERRAIN", "TERRAIN_WINDOW", "ContactPlane", "Diagnostic", "LayerSpec", "SlaveInfo",
           "StepInput", "StepResult", "TerrainWindow", "WheelSpec", "WheelState", "Wrench", "ConfigError",
           "CosimError", "SimulationError", "ContactSlave", "LifecycleError", "SlaveProxy", "SlaveStateNotSupported",
           "HeightField", "SoilParameters"]
