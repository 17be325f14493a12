"""Wheel-terrain contact geometry shared by the single-point tiers.

The wheel is a cylinder of radius R and width b. Its lower rim is sampled at a fan of angles around
the local "down" direction and at three positions across the width; every sample point below the
terrain surface is a contact point. As in the seed paper's single-point Bekker model, the contact is
then reduced to ONE evaluation: the surface points under the contact points and their normals are
averaged (weighted by penetration depth), giving a contact plane; the sinkage is the depth of the
rim's lowest point below that plane. On a plane (flat or ramp) this is exact; on a rut or a pile left
by an SCM wheel it follows the deformed surface.

Contact frame (all world coordinates): ``e_z`` the contact normal projected perpendicular to the axle,
``e_x = axle x e_z`` the wheel's forward (rolling) direction, ``axle`` the lateral direction.
"""
from __future__ import annotations

import math

import numpy as np

from cosim._jit import njit
from cosim.terrain import bilinear_surface

RIM_SAMPLE_ANGLES = 15  # over +-75 deg around "down"
RIM_SAMPLE_HALF_ANGLE_RAD = math.radians(75.0)
WIDTH_SAMPLE_FRACTIONS = (-0.4, 0.0, 0.4)  # of the width, from the wheel mid-plane
_ANGLES = [-RIM_SAMPLE_HALF_ANGLE_RAD + 2.0 * RIM_SAMPLE_HALF_ANGLE_RAD * k / (RIM_SAMPLE_ANGLES - 1)
           for k in range(RIM_SAMPLE_ANGLES)]
RIM_SAMPLE_COS = tuple(math.cos(a) for a in _ANGLES)  # compile-time constants of the kernel
RIM_SAMPLE_SIN = tuple(math.sin(a) for a in _ANGLES)


@njit
def _down_in_wheel_plane(ax, ay, az, nx, ny, nz):
    """Unit vector of -n projected perpendicular to the axle; (0,0,0) if the axle is along n."""
    dot = nx * ax + ny * ay + nz * az
    dx, dy, dz = -(nx - dot * ax), -(ny - dot * ay), -(nz - dot * az)
    norm = math.sqrt(dx * dx + dy * dy + dz * dz)
    if norm < 1e-9:
        return 0.0, 0.0, 0.0, 0.0
    return dx / norm, dy / norm, dz / norm, norm


@njit
def wheel_contact(cx, cy, cz, ax, ay, az, radius, width, heights, x_min, y_min, spacing):
    """Reduce the wheel-terrain contact to one plane.

    Returns (sinkage_m, nx, ny, nz, px, py, pz, n_points): the depth of the lowest rim point below the
    contact plane (negative: a gap), the plane's upward unit normal, a point of the plane (the mean
    surface point under the contact), and the number of rim samples in contact.
    """
    h0, nx, ny, nz = bilinear_surface(heights, x_min, y_min, spacing, cx, cy)
    dx, dy, dz, _ = _down_in_wheel_plane(ax, ay, az, nx, ny, nz)
    # forward direction in the wheel plane: axle x up
    fx, fy, fz = ay * (-dz) - az * (-dy), az * (-dx) - ax * (-dz), ax * (-dy) - ay * (-dx)
    wsum = 0.0
    sx = sy = sz = 0.0
    snx = sny = snz = 0.0
    count = 0
    for k in range(RIM_SAMPLE_ANGLES):
        c, s = RIM_SAMPLE_COS[k], RIM_SAMPLE_SIN[k]
        for w in WIDTH_SAMPLE_FRACTIONS:
            px = cx + radius * (c * dx + s * fx) + w * width * ax
            py = cy + radius * (c * dy + s * fy) + w * width * ay
            pz = cz + radius * (c * dz + s * fz) + w * width * az
            h, mx, my, mz = bilinear_surface(heights, x_min, y_min, spacing, px, py)
            depth = h - pz
            if depth > 0.0:
                wsum += depth
                sx += depth * px
                sy += depth * py
                sz += depth * h
                snx += depth * mx
                sny += depth * my
                snz += depth * mz
                count += 1
    if count > 0:
        norm = math.sqrt(snx * snx + sny * sny + snz * snz)
        nx, ny, nz = snx / norm, sny / norm, snz / norm
        px, py, pz = sx / wsum, sy / wsum, sz / wsum
    else:
        px, py, pz = cx, cy, h0
    _, _, _, perp = _down_in_wheel_plane(ax, ay, az, nx, ny, nz)
    height_of_centre = (cx - px) * nx + (cy - py) * ny + (cz - pz) * nz
    sinkage = radius * perp - height_of_centre
    return sinkage, nx, ny, nz, px, py, pz, count


@njit
def cross3(a, b):
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


@njit
def contact_kinematics(centre, axle, velocity, omega, radius, width, heights, x_min, y_min, spacing):
    """Contact plane plus the wheel's motion in the contact frame (one compiled call per step).

    Returns (sinkage_m, n_points, e_x, e_z, surface_point, v_forward, v_normal, v_lateral, spin).
    """
    sinkage, nx, ny, nz, px, py, pz, points = wheel_contact(
        centre[0], centre[1], centre[2], axle[0], axle[1], axle[2], radius, width, heights, x_min, y_min, spacing)
    dot = nx * axle[0] + ny * axle[1] + nz * axle[2]
    e_z = np.array([nx - dot * axle[0], ny - dot * axle[1], nz - dot * axle[2]])
    e_z /= math.sqrt(e_z[0] ** 2 + e_z[1] ** 2 + e_z[2] ** 2)
    e_x = cross3(axle, e_z)
    v_forward = velocity[0] * e_x[0] + velocity[1] * e_x[1] + velocity[2] * e_x[2]
    v_normal = velocity[0] * e_z[0] + velocity[1] * e_z[1] + velocity[2] * e_z[2]
    v_lateral = velocity[0] * axle[0] + velocity[1] * axle[1] + velocity[2] * axle[2]
    spin = omega[0] * axle[0] + omega[1] * axle[1] + omega[2] * axle[2]
    return sinkage, points, e_x, e_z, np.array([px, py, pz]), v_forward, v_normal, v_lateral, spin


@njit
def local_to_world_wrench(e_x, e_z, axle, forward_N, normal_N, lateral_N, spin_torque_Nm, lever_arm_m):
    """World force and torque about the centre from contact-frame components.

    ``spin_torque_Nm`` is about the axle; the lateral force acts ``lever_arm_m`` below the centre
    (along -e_z), so it also tilts the wheel about e_x.
    """
    force = forward_N * e_x + normal_N * e_z + lateral_N * axle
    torque = spin_torque_Nm * axle + cross3(-lever_arm_m * e_z, lateral_N * axle)
    return force, torque


class ContactFrame:
    """The contact plane of one step and the wheel's motion resolved in it (world coordinates)."""

    __slots__ = ("sinkage_m", "points", "e_x", "e_z", "axle", "surface_point", "v_forward", "v_normal",
                 "v_lateral", "spin_rad_per_s")

    def __init__(self, state, radius_m: float, width_m: float, terrain):
        self.axle = np.ascontiguousarray(state.rotation[:, 1])
        (self.sinkage_m, self.points, self.e_x, self.e_z, self.surface_point, self.v_forward, self.v_normal,
         self.v_lateral, self.spin_rad_per_s) = contact_kinematics(
            state.position_m, self.axle, state.velocity_m_per_s, state.angular_velocity_rad_per_s, radius_m,
            width_m, terrain.heights, terrain.x_min_m, terrain.y_min_m, terrain.spacing_m)


@njit
def slip_ratio(spin_rad_per_s, radius_m, v_forward, eps_m_per_s):
    """Longitudinal slip in [-1, 1]: (wR - v)/wR when driving, (wR - v)/v when braking (Wong)."""
    circumferential = spin_rad_per_s * radius_m
    reference = max(abs(circumferential), abs(v_forward), eps_m_per_s)
    return (circumferential - v_forward) / reference
