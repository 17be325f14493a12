"""Rigid-body tier: non-penetrating contact with Coulomb friction and restitution.

Velocity-level impulses, expressed as a force held over the communication step h (the contract only
carries wrenches). At each step, if the wheel touches or would reach the surface within the step:

* normal: choose the force that turns the normal velocity v_n of the wheel into the target
  v+ = -e v_n on impact (|v_n| above ``resting_speed``) or into v+ = beta * penetration / h at rest
  (Baumgarte-style push-out), with F_n = F_n,prev + m_eff (v+ - v_n)/h. Carrying the previous force
  (warm start) absorbs the unknown other forces (gravity, chassis load): at rest F_n converges to the
  load and the wheel stops sinking;
* tangential: the same velocity-level update drives the contact-point slip velocity to zero, clipped
  to the Coulomb cone |F_t| <= mu F_n.

m_eff is the wheel's supported mass (WheelSpec.supported_mass_kg) unless given.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cosim.contract import StepResult, Wrench
from cosim.slave import ContactSlave

from .geometry import ContactFrame, cross3, slip_ratio
from .penalty import rim_point_velocity


@dataclass(frozen=True)
class RigidParameters:
    restitution: float = 0.3
    friction_coefficient: float = 0.6
    resting_speed_m_per_s: float = 0.05  # impacts slower than this do not bounce
    position_correction: float = 0.2  # beta: fraction of the penetration removed per step
    effective_mass_kg: float | None = None  # default: WheelSpec.supported_mass_kg
    slip_speed_eps_m_per_s: float = 1e-3


def target_normal_velocity(v_normal, penetration_m, step_s, restitution, resting_speed, beta):
    """Normal velocity the impulse aims for at the end of the step (positive = away from the soil)."""
    if v_normal < -resting_speed:
        return -restitution * v_normal
    return beta * max(penetration_m, 0.0) / step_s


def clip_to_friction_cone(tangential_force, normal_force, mu):
    magnitude = float(np.linalg.norm(tangential_force))
    limit = mu * normal_force
    return tangential_force if magnitude <= limit else tangential_force * (limit / magnitude)


class RigidSlave(ContactSlave):
    diagnostic_names = ("sinkage_m", "slip", "wheel_load_N", "friction_force_N")

    def __init__(self, params: RigidParameters | None = None):
        self.params = params or RigidParameters()

    def start(self, t0_s):
        self.mass_kg = self.params.effective_mass_kg or max(self.wheel.supported_mass_kg, self.wheel.mass_kg)
        # contact-point tangential mass: a spinning wheel yields at the rim (I = m R^2 / 2 -> m / 3)
        self.tangential_mass_kg = self.wheel.mass_kg / 3.0
        self.normal_force = 0.0
        self.tangential_force = np.zeros(3)

    def do_step(self, t_s, step_s, state):
        p, radius = self.params, self.wheel.radius_m
        frame = ContactFrame(state, radius, self.wheel.width_m, self.terrain)
        slip = slip_ratio(frame.spin_rad_per_s, radius, frame.v_forward, p.slip_speed_eps_m_per_s)
        predicted_gap = -frame.sinkage_m + frame.v_normal * step_s
        if predicted_gap > 0.0:  # free flight through the whole step
            self.normal_force, self.tangential_force = 0.0, np.zeros(3)
            return StepResult(Wrench(), {"sinkage_m": 0.0, "slip": slip, "wheel_load_N": 0.0,
                                         "friction_force_N": 0.0})
        target = target_normal_velocity(frame.v_normal, frame.sinkage_m, step_s, p.restitution,
                                        p.resting_speed_m_per_s, p.position_correction)
        impact = frame.v_normal < -p.resting_speed_m_per_s
        carried = 0.0 if impact else self.normal_force
        self.normal_force = max(0.0, carried + self.mass_kg * (target - frame.v_normal) / step_s)
        v_tangential, lever = rim_point_velocity(state.velocity_m_per_s, state.angular_velocity_rad_per_s, frame.e_z,
                                                 frame.sinkage_m, radius)
        wanted = self.tangential_force - self.tangential_mass_kg * v_tangential / step_s
        self.tangential_force = clip_to_friction_cone(wanted, self.normal_force, p.friction_coefficient)
        force = self.normal_force * frame.e_z + self.tangential_force
        return StepResult(Wrench(force, cross3(lever, self.tangential_force)), {
            "sinkage_m": max(frame.sinkage_m, 0.0), "slip": slip, "wheel_load_N": self.normal_force,
            "friction_force_N": float(np.linalg.norm(self.tangential_force))})
