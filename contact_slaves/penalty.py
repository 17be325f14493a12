"""Penalty tier: a spring-damper on the wheel's penetration with regularised Coulomb friction.

Normal force F_n = max(0, k z + d dz/dt) along the contact normal (z: penetration of the lowest rim
point, from contact_slaves.geometry); friction F_t = -mu F_n v_t / sqrt(|v_t|^2 + v_reg^2) at the
contact point, v_t the tangential velocity of the rim point in contact.

Coupling: the wrench is held over [t_n, t_n+1) while the wheel moves, which on its own feeds energy
into a stiff spring (the force lags by h/2). The slave therefore evaluates the spring at the
mid-step penetration z + (dz/dt) h/2 predicted from the twist it was given; with zero damping the
energy then stays bounded (tests/test_penalty_rigid.py measures the drift).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from cosim.contract import StepResult, Wrench
from cosim.slave import ContactSlave

from .geometry import ContactFrame, slip_ratio


@dataclass(frozen=True)
class PenaltyParameters:
    stiffness_N_per_m: float = 2.0e5
    damping_N_s_per_m: float = 500.0
    friction_coefficient: float = 0.6
    friction_regularization_m_per_s: float = 0.02
    slip_speed_eps_m_per_s: float = 1e-3


def penalty_normal_force(penetration_m, penetration_rate_m_per_s, stiffness, damping):
    """Spring-damper normal force; never pulls (F_n >= 0)."""
    if penetration_m <= 0.0:
        return 0.0
    return max(0.0, stiffness * penetration_m + damping * penetration_rate_m_per_s)


def regularized_coulomb(normal_force_N, tangential_velocity, mu, v_reg):
    """Friction force vector opposing ``tangential_velocity``, magnitude -> mu F_n for |v| >> v_reg."""
    speed = math.sqrt(float(tangential_velocity.dot(tangential_velocity)))
    return -mu * normal_force_N * tangential_velocity / math.sqrt(speed * speed + v_reg * v_reg)


def contact_point_velocity(state, frame, radius_m):
    """Velocity of the rim point in contact and its lever arm from the centre."""
    lever = -(radius_m - frame.sinkage_m) * frame.e_z
    return state.velocity_m_per_s + np.cross(state.angular_velocity_rad_per_s, lever), lever


class PenaltySlave(ContactSlave):
    diagnostic_names = ("sinkage_m", "slip", "wheel_load_N", "friction_force_N")

    def __init__(self, params: PenaltyParameters | None = None):
        self.params = params or PenaltyParameters()

    def do_step(self, t_s, step_s, state):
        p, radius = self.params, self.wheel.radius_m
        frame = ContactFrame(state, radius, self.wheel.width_m, self.terrain)
        rate = -frame.v_normal
        mid_step_penetration = frame.sinkage_m + 0.5 * step_s * rate
        normal = penalty_normal_force(mid_step_penetration, rate, p.stiffness_N_per_m, p.damping_N_s_per_m)
        slip = slip_ratio(frame.spin_rad_per_s, radius, frame.v_forward, p.slip_speed_eps_m_per_s)
        if normal == 0.0:
            return StepResult(Wrench(), {"sinkage_m": max(frame.sinkage_m, 0.0), "slip": slip,
                                         "wheel_load_N": 0.0, "friction_force_N": 0.0})
        v_point, lever = contact_point_velocity(state, frame, radius)
        v_tangential = v_point - v_point.dot(frame.e_z) * frame.e_z
        friction = regularized_coulomb(normal, v_tangential, p.friction_coefficient,
                                       p.friction_regularization_m_per_s)
        force = normal * frame.e_z + friction
        return StepResult(Wrench(force, np.cross(lever, friction)), {
            "sinkage_m": frame.sinkage_m, "slip": slip, "wheel_load_N": normal,
            "friction_force_N": float(np.linalg.norm(friction))})
