"""The pose -> wrench contract between the multibody master and every contact slave.

Frames and sign conventions (checked in tests/test_contract.py):

* World frame W: right-handed, z up (gravity along -z), x the nominal driving direction, y to the left.
* Wheel body frame B: origin at the wheel centre, y_B along the axle (spin axis), x_B and z_B in the
  wheel plane; B rotates with the wheel. A forward-rolling wheel on flat ground spins with a positive
  angular velocity about y_B (omega_y > 0 moves the centre towards +x).
* Orientation form: the rotation matrix ``rotation`` (3x3) maps B coordinates to W coordinates; its
  columns are the body axes written in W. Flattened row-major when it crosses a process boundary.
* Velocities: ``velocity_m_per_s`` is the wheel centre velocity, ``angular_velocity_rad_per_s`` the
  wheel's angular velocity, both in W.
* Wrench: force ``force_N`` and torque ``torque_Nm`` about the wheel centre, in W, acting ON the wheel
  (the soil pushing the wheel up gives force_N[2] > 0; soil resisting a forward spin gives
  torque_Nm[1] < 0).

Everything that crosses the interface is plain floats / float arrays, so an in-process slave, an FMU
and a slave in another process (HIL) can all sit behind it.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

WHEEL_STATE_SIZE = 18  # position 3 + rotation 9 + velocity 3 + angular velocity 3
WRENCH_SIZE = 6  # force 3 + torque 3


@dataclass(frozen=True)
class WheelSpec:
    """Set-up data a slave receives once: the wheel geometry and what it carries."""

    wheel_id: str
    radius_m: float
    width_m: float
    mass_kg: float
    grouser_count: int = 0
    grouser_height_m: float = 0.0
    # Nominal share of the rover's mass resting on this wheel (incl. the wheel); impulse-based slaves
    # use it as the effective mass of the contact.
    supported_mass_kg: float = 0.0
    gravity_m_per_s2: float = 9.81


@dataclass
class WheelState:
    """Wheel pose and twist at one communication point, world frame."""

    wheel_id: str
    time_s: float
    position_m: np.ndarray
    rotation: np.ndarray
    velocity_m_per_s: np.ndarray
    angular_velocity_rad_per_s: np.ndarray

    @property
    def axle(self) -> np.ndarray:
        """Spin axis (body y) in world coordinates."""
        return self.rotation[:, 1]

    def to_array(self) -> np.ndarray:
        return np.concatenate((self.position_m, self.rotation.reshape(9), self.velocity_m_per_s,
                               self.angular_velocity_rad_per_s)).astype(float)

    @classmethod
    def from_array(cls, wheel_id: str, time_s: float, values) -> "WheelState":
        v = np.asarray(values, dtype=float)
        if v.shape != (WHEEL_STATE_SIZE,):
            raise ValueError(f"wheel state of {wheel_id!r} needs {WHEEL_STATE_SIZE} floats, got shape {v.shape}")
        return cls(wheel_id, float(time_s), v[0:3].copy(), v[3:12].reshape(3, 3).copy(), v[12:15].copy(),
                   v[15:18].copy())


@dataclass
class Wrench:
    """Force and torque about the wheel centre, world frame, acting on the wheel."""

    force_N: np.ndarray = field(default_factory=lambda: np.zeros(3))
    torque_Nm: np.ndarray = field(default_factory=lambda: np.zeros(3))

    def to_array(self) -> np.ndarray:
        return np.concatenate((self.force_N, self.torque_Nm)).astype(float)

    @classmethod
    def from_array(cls, values) -> "Wrench":
        v = np.asarray(values, dtype=float)
        if v.shape != (WRENCH_SIZE,):
            raise ValueError(f"a wrench needs {WRENCH_SIZE} floats, got shape {v.shape}")
        return cls(v[0:3].copy(), v[3:6].copy())


@dataclass
class StepResult:
    """What a slave returns from one step: the wrench held over [t_n, t_n+1) and its diagnostics."""

    wrench: Wrench
    # Values for the names the slave declared in ``diagnostic_names`` (SI units in the names).
    diagnostics: dict[str, float] = field(default_factory=dict)
