"""Soil Contact Model (SCM): multi-point Bekker-Wong contact that deforms the shared terrain.

After Krenn & Hirzinger (ISTVS 2009, "SCM - a soil contact model for multi-body system simulations")
as the seed paper describes it; the formulation here is this project's own.

Per communication step, for the terrain nodes in a window around the wheel:

1. **Geometry.** A vertical ray through each node meets the wheel's lowest surface: the rim (cylinder of
   radius R, width b_w) or a grouser (a radial plate of height h_g and thickness t_g, at least one grid
   spacing thick so that a grouser tip is never lost between nodes). The axle is taken as horizontal
   (no camber); the wheel may yaw and pitch freely.
2. **Penetration and Bekker pressure.** A node is in contact when the body bottom z_b is below the
   current surface H: delta = H - z_b. Its total sinkage below the virgin surface is z = z_p + delta,
   with z_p the node's stored plastic sinkage. The soil answers elastically, p = K_e (delta + h d(delta)/dt)
   (K_e ``elastic_modulus_Pa_per_m``; predicted one step ahead, see "coupling"), up to the yield
   pressure p_y = (k_c/b + k_phi) z^n. Beyond it the node flows plastically: p = p_y, z_p grows by
   delta - p_y/K_e and the surface H drops by the same amount. Unloading and reloading are elastic, so a
   rut carries a second wheel with little extra sinkage (multipass). b is the smaller dimension of the
   contact patch (its extent along the wheel's forward and lateral directions), as in Bekker's plate
   law (from the patch's second moments: exact for a rectangle, smooth as nodes enter and leave).
   The elastic branch is damped (``elastic_damping_ratio`` of the wheel on its elastic patch); plastic
   flow is rate-free, as Bekker's law.
3. **Shear.** Each node accumulates the shear displacement j (horizontal, world) from the slip velocity
   of the wheel surface over it; tau = (c + p tan phi)(1 - exp(-|j|/K)) opposes it (Janosi-Hanamoto).
   j is reset when the node leaves contact.
4. **Forces.** Pressure acts along the wheel surface normal and shear along the surface, on the true
   area A/n_z of the node's projected area A = spacing^2; summed into force and torque about the
   centre. In the limit of a fine grid this is the Bekker arc integral of contact_slaves.bekker.
5. **Bulldozing.** The plastically displaced volume times ``bulldozing_flow_fraction`` is spread evenly
   over the ring of undisturbed nodes just outside the contact patch: front, sides, and rear while the
   wheel first sinks in, but not back into the rut it leaves behind (nodes already compacted are not
   in the ring). The rest is compaction. With the fraction 1 volume is conserved.
6. **Erosion.** Then, in the window and outside the contact patch, pairs of neighbouring nodes steeper
   than the soil's angle of repose exchange a quarter of the excess height per sweep (volume-exact,
   order-free Jacobi sweeps) until no slope exceeds it or ``erosion_iterations`` is reached.

All changes (heights, plastic sinkage, shear) are *staged* on the shared terrain and committed by the
orchestrator after every slave stepped, so wheels sharing the soil see the same state and results do
not depend on the wheel order. Per-step work is proportional to the window, not the terrain.

Coupling: the elastic branch is the stiff part (K_e times the patch area). Held over a 1 ms step it is
evaluated one step ahead from the twist (``prediction_steps``, as for the penalty tier), and K_e is
bounded every step: K_e A_patch <= m_eff (0.3/h)^2, the stiffest contact the step carries stably (as in
the rigid tier; about 1.9e8 Pa/m for the paper rover at 1 ms). Sub-stepping the slave was not needed.
tests/test_scm.py checks that a settled wheel does not chatter.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from cosim._jit import njit
from cosim.contract import StepResult, Wrench
from cosim.slave import ContactSlave
from cosim.terrain import SoilParameters

from .geometry import cross3, slip_ratio

LAYER_PLASTIC = "scm_plastic_sinkage_m"
LAYER_SHEAR_X = "scm_shear_x_m"
LAYER_SHEAR_Y = "scm_shear_y_m"

BODY_WHEEL = 0
BODY_PLATE = 1  # a flat rectangular plate (bevameter / plate-sinkage tests)

N_DIAGNOSTICS = 9
_UP = np.array([0.0, 0.0, 1.0])


@dataclass(frozen=True)
class ScmParameters:
    # Unloading/reloading stiffness. It must be well above Bekker's secant stiffness p/z, else the soil
    # stays on the elastic branch and sinks less than Bekker says (measured: 2e7 gave 0.67 mm instead
    # of 0.41 mm on LETE sand). Capped per step at m_eff (stiffness_per_step / h)^2 / A_patch for a stable
    # coupling (1.9e8 for the paper rover at 1 ms).
    elastic_modulus_Pa_per_m: float = 2.0e8
    stiffness_per_step: float = 0.3
    # damping ratio of the elastic branch (the wheel on its elastic patch, with m_eff); measured: the
    # 1.5e4 Pa s/m of a fixed coefficient left a parked rover ringing at +-4 % of its load
    elastic_damping_ratio: float = 0.5
    bulldozing: bool = True
    # Share of the plastically displaced volume moved to the rim; the rest is compaction (1: none, volume
    # conserved). Default 0.25: the seed paper's simulant is loose and highly compressible. Measured on
    # the paper rover: with 1.0 the wheel rides on its own bow wave (6.8 mm sinkage against 21.5 mm for
    # single-point Bekker on the same soil), with 0.25 it sinks 18.7 mm.
    bulldozing_flow_fraction: float = 0.25
    erosion: bool = True
    erosion_iterations: int = 30
    erosion_tolerance_m: float = 1e-5  # 0.03 deg of slope at a 1 cm grid
    margin_nodes: int = 6  # window margin beyond the footprint (ring + erosion); 4 left a pile steeper than repose at the window edge
    grouser_thickness_m: float = 0.005
    prediction_steps: float = 1.0
    slip_speed_eps_m_per_s: float = 0.02


# -- pure soil laws ------------------------------------------------------------------------------------
@njit
def node_pressure(delta, rate, plastic_sinkage, k_eq, n, elastic_modulus, elastic_damping, horizon):
    """Elasto-plastic Bekker response of one node.

    Returns (pressure_Pa, plastic_increment_m). The soil is a spring on the penetration,
    K_e (delta + horizon rate), up to the yield pressure k_eq (z_p + delta)^n; beyond it the node yields:
    p = p_y (Bekker's law is rate-free) and only the elastic part p_y/K_e of the penetration is kept.
    On the elastic branch the spring is damped (c_e rate), the damped pressure capped at p_y. Never
    negative.
    """
    yield_pressure = k_eq * (plastic_sinkage + delta) ** n
    spring = elastic_modulus * (delta + horizon * rate)
    if spring >= yield_pressure:
        return yield_pressure, max(0.0, delta - yield_pressure / elastic_modulus)
    return max(0.0, min(spring + elastic_damping * rate, yield_pressure)), 0.0


@njit
def janosi_shear(pressure, shear_displacement, cohesion, tan_phi, K):
    """Janosi-Hanamoto shear stress magnitude for a shear displacement |j|."""
    return (cohesion + pressure * tan_phi) * (1.0 - math.exp(-shear_displacement / K))


@njit
def erode(heights, movable, spacing, tan_repose, iterations, tolerance):
    """Slope-limit ``heights`` in place where ``movable``; returns the sweeps used.

    Stops when no neighbour pair exceeds the repose slope by more than ``tolerance`` (m of height).

    Each sweep computes, from the same state, the excess height of every neighbour pair steeper than
    the repose angle and moves a quarter of it downhill (a node has up to four neighbours, so it never
    gives away more than its excess). Volume is conserved exactly.
    """
    ni, nj = heights.shape
    limit = spacing * tan_repose
    flux = np.zeros((ni, nj))
    for sweep in range(iterations):
        flux[:, :] = 0.0
        worst = 0.0
        for i in range(ni):
            for j in range(nj):
                if not movable[i, j]:
                    continue
                if i + 1 < ni and movable[i + 1, j]:
                    diff = heights[i, j] - heights[i + 1, j]
                    excess = abs(diff) - limit
                    if excess > 0.0:
                        moved = 0.25 * math.copysign(excess, diff)
                        flux[i, j] -= moved
                        flux[i + 1, j] += moved
                        worst = max(worst, excess)
                if j + 1 < nj and movable[i, j + 1]:
                    diff = heights[i, j] - heights[i, j + 1]
                    excess = abs(diff) - limit
                    if excess > 0.0:
                        moved = 0.25 * math.copysign(excess, diff)
                        flux[i, j] -= moved
                        flux[i, j + 1] += moved
                        worst = max(worst, excess)
        if worst <= tolerance:
            return sweep
        heights += flux
    return iterations


# -- geometry -----------------------------------------------------------------------------------------
@njit
def _grouser_bands(spin_angle, count, radius, height, thickness):
    """Corners (u, w) of each grouser plate in the lower half of the wheel; u-range per grouser."""
    corners = np.empty((max(count, 1), 4, 2))
    u_range = np.empty((max(count, 1), 2))
    active = np.zeros(max(count, 1), dtype=np.bool_)
    for g in range(count):
        psi = (spin_angle + 2.0 * math.pi * g / count + math.pi) % (2.0 * math.pi) - math.pi
        s, c = math.sin(psi), math.cos(psi)
        if c <= 0.0:
            continue
        active[g] = True
        half = 0.5 * thickness
        for k, (radial, side) in enumerate(((radius, -half), (radius + height, -half),
                                             (radius + height, half), (radius, half))):
            corners[g, k, 0] = radial * s + side * c
            corners[g, k, 1] = -radial * c + side * s
        u_range[g, 0] = min(corners[g, 0, 0], corners[g, 1, 0], corners[g, 2, 0], corners[g, 3, 0])
        u_range[g, 1] = max(corners[g, 0, 0], corners[g, 1, 0], corners[g, 2, 0], corners[g, 3, 0])
    return corners, u_range, active


@njit
def _lowest_on_band(corners, u):
    """Lowest w where the vertical line at u crosses a quadrilateral (inf if it does not)."""
    lowest = math.inf
    for k in range(4):
        au, aw = corners[k, 0], corners[k, 1]
        bu, bw = corners[(k + 1) % 4, 0], corners[(k + 1) % 4, 1]
        if (au - u) * (bu - u) <= 0.0 and au != bu:
            lowest = min(lowest, aw + (u - au) * (bw - aw) / (bu - au))
    return lowest


# -- one step ---------------------------------------------------------------------------------------------
@njit
def scm_body_step(body, centre, rotation, velocity, omega, heights, initial_heights, plastic, shear_x, shear_y,
                  x_min, y_min, spacing, geometry, soil, model, step_s):
    """One SCM evaluation for a wheel (body 0) or a flat plate (body 1).

    geometry: wheel [radius, width, grouser count, grouser height, grouser thickness];
              plate [length along forward, width].
    soil: [k_c, k_phi, n, cohesion, tan phi, K, tan repose].
    model: [K_e, elastic damping ratio, bulldozing (0/1), flow fraction, erosion (0/1), erosion sweeps, margin nodes,
            prediction steps, erosion tolerance, effective mass (kg), stiffness per step].
    Returns (force, torque, diagnostics, i0, j0, d_height, d_plastic, d_shear_x, d_shear_y); the deltas
    cover the window [i0:i0+a, j0:j0+b]. Diagnostics: sinkage (deepest rim point over a node in contact
    below the undisturbed surface ``initial_heights``; grousers not counted), contact nodes, contact area, characteristic width b,
    displaced volume, bulldozed volume, erosion sweeps, vertical load, elastic modulus used.
    """
    nx, ny = heights.shape
    axle = rotation[:, 1]
    fx, fy = axle[1], -axle[0]  # forward = axle x z (horizontal)
    fnorm = math.sqrt(fx * fx + fy * fy)
    fx, fy = fx / fnorm, fy / fnorm
    ax, ay = -fy, fx  # horizontal lateral = z x forward
    if body == BODY_WHEEL:
        radius, width = geometry[0], geometry[1]
        half_length = radius + geometry[3]
        body_x = rotation[:, 0]
        spin_angle = math.atan2(body_x[0] * fx + body_x[1] * fy, -body_x[2])
        corners, u_range, active = _grouser_bands(spin_angle, int(geometry[2]), radius, geometry[3],
                                                  max(geometry[4], spacing))
    else:
        radius, width = 0.5 * geometry[0], geometry[1]
        half_length = radius
        corners, u_range, active = _grouser_bands(0.0, 0, 1.0, 0.0, 0.0)
    # window: the footprint's bounding box (forward half-length, lateral half-width) plus a margin
    reach_x = half_length * abs(fx) + 0.5 * width * abs(ax)
    reach_y = half_length * abs(fy) + 0.5 * width * abs(ay)
    margin = int(model[6]) + 1
    i0 = max(int(math.floor((centre[0] - reach_x - x_min) / spacing)) - margin, 0)
    i1 = min(int(math.ceil((centre[0] + reach_x - x_min) / spacing)) + margin + 1, nx)
    j0 = max(int(math.floor((centre[1] - reach_y - y_min) / spacing)) - margin, 0)
    j1 = min(int(math.ceil((centre[1] + reach_y - y_min) / spacing)) + margin + 1, ny)
    ni, nj = max(i1 - i0, 0), max(j1 - j0, 0)
    d_height = np.zeros((ni, nj))
    d_plastic = np.zeros((ni, nj))
    d_shear_x = np.zeros((ni, nj))
    d_shear_y = np.zeros((ni, nj))
    force = np.zeros(3)
    torque = np.zeros(3)
    diagnostics = np.zeros(N_DIAGNOSTICS)
    if ni == 0 or nj == 0:
        return force, torque, diagnostics, i0, j0, d_height, d_plastic, d_shear_x, d_shear_y

    # pass 1: body bottom over every node, contact and patch extent
    delta = np.zeros((ni, nj))
    in_contact = np.zeros((ni, nj), dtype=np.bool_)
    normal_u = np.zeros((ni, nj))
    normal_w = np.ones((ni, nj))
    point_u = np.zeros((ni, nj))
    point_l = np.zeros((ni, nj))
    point_w = np.zeros((ni, nj))
    rim_w = np.zeros((ni, nj))
    count = 0
    su = suu = sl = sll = 0.0
    for a in range(ni):
        x = x_min + (i0 + a) * spacing - centre[0]
        for b in range(nj):
            y = y_min + (j0 + b) * spacing - centre[1]
            u = x * fx + y * fy
            lateral = x * ax + y * ay
            if abs(lateral) > 0.5 * width:
                continue
            if body == BODY_PLATE and abs(u) > radius:
                continue
            if body == BODY_WHEEL:
                w = -math.sqrt(radius * radius - u * u) if abs(u) < radius else math.inf
                rim = w if w < math.inf else 0.0
                for g in range(active.size):
                    if active[g] and u_range[g, 0] <= u <= u_range[g, 1]:
                        w = min(w, _lowest_on_band(corners[g], u))
                if w == math.inf:
                    continue
                rho = math.sqrt(u * u + w * w)
                nu, nw = -u / rho, -w / rho  # towards the centre, in the wheel plane
            else:
                w, nu, nw = 0.0, 0.0, 1.0
                rim = 0.0
            depth = heights[i0 + a, j0 + b] - (centre[2] + w)
            if depth <= 0.0:
                continue
            in_contact[a, b] = True
            delta[a, b] = depth
            normal_u[a, b], normal_w[a, b] = nu, max(nw, 0.2)
            point_u[a, b], point_l[a, b], point_w[a, b] = u, lateral, w
            rim_w[a, b] = rim
            count += 1
            su += u
            suu += u * u
            sl += lateral
            sll += lateral * lateral

    # pass 2: pressure, shear, forces
    area = spacing * spacing
    characteristic = 0.0
    displaced = 0.0
    contact_nodes = 0
    if count > 0:
        # patch extent from its second moments: sqrt(12 var + dx^2) is exactly N dx for N nodes in a row,
        # and a node flickering at the edge moves it by a fraction of dx, not by dx (a bounding box would
        # make k_c/b jump and the load chatter)
        var_u = max(suu / count - (su / count) ** 2, 0.0)
        var_l = max(sll / count - (sl / count) ** 2, 0.0)
        length = math.sqrt(12.0 * var_u + spacing * spacing)
        breadth = math.sqrt(12.0 * var_l + spacing * spacing)
        characteristic = min(length, breadth)
        k_eq = soil[0] / characteristic + soil[1]
        patch_area = count * area
        elastic = min(model[0], model[9] * (model[10] / step_s) ** 2 / patch_area)
        elastic_damping = 2.0 * model[1] * math.sqrt(elastic * model[9] / patch_area)
        diagnostics[8] = elastic
        horizon = model[7] * step_s
        for a in range(ni):
            for b in range(nj):
                i, j = i0 + a, j0 + b
                if not in_contact[a, b]:
                    if shear_x[i, j] != 0.0 or shear_y[i, j] != 0.0:
                        d_shear_x[a, b] = -shear_x[i, j]
                        d_shear_y[a, b] = -shear_y[i, j]
                    continue
                contact_nodes += 1
                u, lateral, w = point_u[a, b], point_l[a, b], point_w[a, b]
                rx, ry, rz = u * fx + lateral * ax, u * fy + lateral * ay, w
                vx = velocity[0] + omega[1] * rz - omega[2] * ry
                vy = velocity[1] + omega[2] * rx - omega[0] * rz
                vz = velocity[2] + omega[0] * ry - omega[1] * rx
                nxw, nyw, nzw = normal_u[a, b] * fx, normal_u[a, b] * fy, normal_w[a, b]
                # penetration rate of the vertical ray: the surface z_b(u) moves with the centre; the
                # rim shape does not turn with the wheel (dz_b/du = -n_u/n_w)
                rate = -velocity[2] - (normal_u[a, b] / normal_w[a, b]) * (velocity[0] * fx + velocity[1] * fy)
                pressure, increment = node_pressure(delta[a, b], rate, plastic[i, j], k_eq, soil[2], elastic,
                                                    elastic_damping, horizon)
                if increment > 0.0:
                    d_plastic[a, b] = increment
                    d_height[a, b] = -increment
                    displaced += increment * area
                # shear displacement from the tangential slip of the surface over the node
                vn = vx * nxw + vy * nyw + vz * nzw
                jx = shear_x[i, j] + (vx - vn * nxw) * step_s
                jy = shear_y[i, j] + (vy - vn * nyw) * step_s
                d_shear_x[a, b] = jx - shear_x[i, j]
                d_shear_y[a, b] = jy - shear_y[i, j]
                j_mag = math.sqrt(jx * jx + jy * jy)
                true_area = area / nzw
                fx_n, fy_n, fz_n = pressure * nxw, pressure * nyw, pressure * nzw
                if j_mag > 0.0:
                    tau = janosi_shear(pressure, j_mag, soil[3], soil[4], soil[5])
                    tx, ty = -jx / j_mag, -jy / j_mag
                    tn = tx * nxw + ty * nyw
                    tx, ty, tz = tx - tn * nxw, ty - tn * nyw, -tn * nzw
                    t_norm = math.sqrt(tx * tx + ty * ty + tz * tz)
                    if t_norm > 0.0:
                        fx_n += tau * tx / t_norm
                        fy_n += tau * ty / t_norm
                        fz_n += tau * tz / t_norm
                fx_n *= true_area
                fy_n *= true_area
                fz_n *= true_area
                force[0] += fx_n
                force[1] += fy_n
                force[2] += fz_n
                torque[0] += ry * fz_n - rz * fy_n
                torque[1] += rz * fx_n - rx * fz_n
                torque[2] += rx * fy_n - ry * fx_n
                diagnostics[0] = max(diagnostics[0], initial_heights[i, j] - (centre[2] + rim_w[a, b]))

    # bulldozing: displaced soil to the ring just outside the patch
    bulldozed = 0.0
    if model[2] > 0.5 and displaced > 0.0:
        # the ring: nodes next to the patch, not in contact, never compacted: soil is pushed onto
        # undisturbed ground (front, sides, and at first the rear), not back into the rut just made
        ring = np.zeros((ni, nj), dtype=np.bool_)
        ring_count = 0
        for virgin_only in (True, False):  # fall back to any neighbour if no undisturbed one is left
            for a in range(ni):
                for b in range(nj):
                    if in_contact[a, b] or (virgin_only and plastic[i0 + a, j0 + b] > 0.0):
                        continue
                    for da in range(-1, 2):
                        for db in range(-1, 2):
                            aa, bb = a + da, b + db
                            if 0 <= aa < ni and 0 <= bb < nj and in_contact[aa, bb]:
                                ring[a, b] = True
                    if ring[a, b]:
                        ring_count += 1
            if ring_count > 0:
                break
        if ring_count > 0:
            bulldozed = model[3] * displaced
            lift = bulldozed / (ring_count * area)
            for a in range(ni):
                for b in range(nj):
                    if ring[a, b]:
                        d_height[a, b] += lift

    # erosion outside the patch
    sweeps = 0
    if model[4] > 0.5:
        local = heights[i0:i1, j0:j1] + d_height
        before = local.copy()
        movable = ~in_contact
        sweeps = erode(local, movable, spacing, soil[6], int(model[5]), model[8])
        d_height += local - before

    diagnostics[1] = contact_nodes
    diagnostics[2] = contact_nodes * area
    diagnostics[3] = characteristic
    diagnostics[4] = displaced
    diagnostics[5] = bulldozed
    diagnostics[6] = sweeps
    diagnostics[7] = force[2]
    return force, torque, diagnostics, i0, j0, d_height, d_plastic, d_shear_x, d_shear_y


def soil_vector(soil: SoilParameters) -> np.ndarray:
    return np.array([soil.k_c_N_per_m_n1, soil.k_phi_N_per_m_n2, soil.n, soil.cohesion_Pa,
                     math.tan(soil.friction_angle_rad), soil.shear_modulus_K_m, math.tan(soil.repose_angle_rad)])


def model_vector(params: ScmParameters, effective_mass_kg: float) -> np.ndarray:
    return np.array([params.elastic_modulus_Pa_per_m, params.elastic_damping_ratio, float(params.bulldozing),
                     params.bulldozing_flow_fraction, float(params.erosion), float(params.erosion_iterations),
                     float(params.margin_nodes), params.prediction_steps, params.erosion_tolerance_m,
                     effective_mass_kg, params.stiffness_per_step])


def stage_scm_changes(terrain, owner, i0, j0, d_height, d_plastic, d_shear_x, d_shear_y):
    """Stage one SCM step's changes on the shared terrain (applied at the orchestrator's commit)."""
    if d_height.size == 0:
        return
    terrain.stage_change(owner, "height", i0, j0, d_height)
    terrain.stage_change(owner, LAYER_PLASTIC, i0, j0, d_plastic)
    terrain.stage_change(owner, LAYER_SHEAR_X, i0, j0, d_shear_x)
    terrain.stage_change(owner, LAYER_SHEAR_Y, i0, j0, d_shear_y)


def scm_layers(terrain):
    """The SCM soil state on the terrain: plastic sinkage (float64), shear displacement (float32 x 2)."""
    return (terrain.layer(LAYER_PLASTIC), terrain.layer(LAYER_SHEAR_X, np.float32),
            terrain.layer(LAYER_SHEAR_Y, np.float32))


class ScmSlave(ContactSlave):
    """SCM contact of one wheel on the shared deformable terrain."""

    uses_soil = True

    diagnostic_names = ("sinkage_m", "slip", "wheel_load_N", "contact_area_m2", "contact_nodes",
                        "characteristic_width_m", "displaced_volume_m3", "bulldozed_volume_m3", "erosion_sweeps",
                        "elastic_modulus_Pa_per_m")

    def __init__(self, params: ScmParameters | None = None, soil: SoilParameters | None = None):
        self.params = params or ScmParameters()
        self.soil_override = soil

    def setup(self, wheel, terrain):
        super().setup(wheel, terrain)
        self.soil = self.soil_override or terrain.soil
        self.plastic, self.shear_x, self.shear_y = scm_layers(terrain)
        self.geometry = np.array([wheel.radius_m, wheel.width_m, float(wheel.grouser_count), wheel.grouser_height_m,
                                  self.params.grouser_thickness_m])
        self.soil_values = soil_vector(self.soil)
        self.model_values = model_vector(self.params, max(wheel.supported_mass_kg, wheel.mass_kg))
        self.owner = f"scm:{wheel.wheel_id}"

    def do_step(self, t_s, step_s, state):
        tr = self.terrain
        force, torque, diag, i0, j0, d_height, d_plastic, d_shear_x, d_shear_y = scm_body_step(
            BODY_WHEEL, state.position_m, state.rotation, state.velocity_m_per_s, state.angular_velocity_rad_per_s,
            tr.heights, tr.initial_heights, self.plastic, self.shear_x, self.shear_y, tr.x_min_m, tr.y_min_m,
            tr.spacing_m,
            self.geometry, self.soil_values, self.model_values, step_s)
        stage_scm_changes(tr, self.owner, i0, j0, d_height, d_plastic, d_shear_x, d_shear_y)
        axle = state.rotation[:, 1]
        spin = float(state.angular_velocity_rad_per_s.dot(axle))
        forward = cross3(axle, _UP)  # np.cross costs ~10 us per call, the compiled one ~1 us
        slip = slip_ratio(spin, self.wheel.radius_m, float(state.velocity_m_per_s.dot(forward)),
                          self.params.slip_speed_eps_m_per_s)
        sinkage, nodes, area, width, displaced, bulldozed, sweeps, load, elastic = diag.tolist()
        return StepResult(Wrench(force, torque), {
            "sinkage_m": sinkage, "slip": slip, "wheel_load_N": load, "contact_area_m2": area,
            "contact_nodes": nodes, "characteristic_width_m": width, "displaced_volume_m3": displaced,
            "bulldozed_volume_m3": bulldozed, "erosion_sweeps": sweeps, "elastic_modulus_Pa_per_m": elastic})
