"""Co-simulation core: the pose->wrench contract, slave lifecycle, shared terrain, fixed-step
orchestrator, recorders and YAML scenarios. Knows the contract, not the physics or Exudyn."""
from .contract import StepResult, WheelSpec, WheelState, Wrench
from .errors import ConfigError, CosimError, SimulationError
from .slave import ContactSlave, LifecycleError, SlaveProxy, SlaveStateNotSupported
from .terrain import HeightField, SoilParameters

__version__ = "0.1.0"
__all__ = ["StepResult", "WheelSpec", "WheelState", "Wrench", "ConfigError", "CosimError", "SimulationError",
           "ContactSlave", "LifecycleError", "SlaveProxy", "SlaveStateNotSupported", "HeightField",
           "SoilParameters"]
