"""Single-point Bekker tier against Bekker-Wong closed forms (Wong 2008, ch. 2 and 4)."""
import math

import numpy as np
import pytest
from scipy.optimize import brentq

from contact_slaves.bekker import (closed_form_static_sinkage, grouser_thrust, normal_load_pressure_only,
                                   wheel_arc_forces)
from cosim_app.config import soil_presets

from conftest import flat_rover

R, B, D = 0.125, 0.125, 0.25
SOILS = soil_presets()


def static_sinkage(load_N, soil):
    return brentq(lambda z: normal_load_pressure_only(z, R, B, soil.k_c_N_per_m_n1, soil.k_phi_N_per_m_n2, soil.n)
                  - load_N, 1e-8, R)


@pytest.mark.parametrize("soil_id, load_N", [("wong_dry_sand_LLL", 245.0), ("wong_dry_sand_LLL", 100.0),
                                             ("lunar_nominal_bekker", 100.0), ("lunar_nominal_bekker", 245.0),
                                             ("wong_LETE_sand", 500.0)])
def test_static_sinkage_matches_bekker_closed_form(soil_id, load_N):
    soil = SOILS[soil_id]
    closed = closed_form_static_sinkage(load_N, soil.k_c_N_per_m_n1, soil.k_phi_N_per_m_n2, soil.n, B, D)
    assert closed < D / 6  # where the closed form is valid
    assert static_sinkage(load_N, soil) == pytest.approx(closed, rel=0.05)


def test_compaction_resistance_matches_bekker():
    """Without shear, drawbar pull = -compaction resistance R_c = b k z0^(n+1)/(n+1) (Bekker), exactly."""
    soil = SOILS["paper_table1"]
    k = soil.k_c_N_per_m_n1 / B + soil.k_phi_N_per_m_n2
    for z0 in (0.005, 0.02, 0.05):
        pull, load, torque, _, _ = wheel_arc_forces(z0, 0.3, R, B, soil.k_c_N_per_m_n1, soil.k_phi_N_per_m_n2,
                                                    soil.n, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 1.0)
        assert -pull == pytest.approx(B * k * z0 ** (soil.n + 1) / (soil.n + 1), rel=2e-3)
        assert torque == pytest.approx(0.0, abs=1e-12)
        backwards = wheel_arc_forces(z0, 0.3, R, B, soil.k_c_N_per_m_n1, soil.k_phi_N_per_m_n2, soil.n, 0.0, 0.0,
                                     1.0, 0.0, 0.0, 0.0, 1.0, -1.0)[0]
        assert backwards == pytest.approx(-pull)  # the resistance opposes the travel


def test_characteristic_width_of_the_patch():
    """b = min(width, contact length): a short patch is stiffer than k_c/width says."""
    soil = SOILS["paper_table1"]
    z0 = 0.01
    length = R * math.sin(math.acos(1 - z0 / R))  # 0.048 m < width
    args = (R, B, soil.k_c_N_per_m_n1, soil.k_phi_N_per_m_n2, soil.n, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    width_b = wheel_arc_forces(z0, 0.0, *args, False)[1]
    patch_b = wheel_arc_forces(z0, 0.0, *args, True)[1]
    k = lambda b: soil.k_c_N_per_m_n1 / b + soil.k_phi_N_per_m_n2  # noqa: E731
    assert patch_b / width_b == pytest.approx(k(length) / k(B), rel=1e-9)


def test_fully_mobilised_cohesive_shear_torque():
    """Pure cohesion c, shear fully mobilised (K -> 0): T = R^2 b c (theta1 - theta2)."""
    c, z0 = 1500.0, 0.03
    theta1 = math.acos(1 - z0 / R)
    for rebound in (0.0, 0.5):
        _, _, torque, t1, t2 = wheel_arc_forces(z0, 0.9, R, B, 1e3, 1e5, 1.0, c, 0.0, 1e-9, 0.0, 0.0, rebound, 1.0, 1.0)
        assert t1 == pytest.approx(theta1) and t2 == pytest.approx(-rebound * theta1)
        assert torque == pytest.approx(R * R * B * c * (t1 - t2), rel=1e-9)


def test_drawbar_pull_and_torque_grow_with_slip():
    soil = SOILS["paper_table1"]
    args = (R, B, soil.k_c_N_per_m_n1, soil.k_phi_N_per_m_n2, soil.n, soil.cohesion_Pa, soil.friction_angle_rad,
            soil.shear_modulus_K_m, 0.0, 0.0, 0.0, 1.0, 1.0)
    results = [wheel_arc_forces(0.03, s, *args) for s in (0.0, 0.1, 0.3, 0.6, 0.9)]
    pulls, torques = [r[0] for r in results], [r[2] for r in results]
    assert all(b > a for a, b in zip(pulls, pulls[1:])) and all(b > a for a, b in zip(torques, torques[1:]))
    assert pulls[0] < 0 < pulls[-1]  # motion resistance at zero slip, net traction at high slip
    brake = wheel_arc_forces(0.03, -0.5, *args)
    assert brake[0] < pulls[0] and brake[2] < 0  # a braked wheel is pushed back and driven by the soil


def test_grouser_thrust_is_rankine_passive_pressure():
    """One grouser straight down, shear fully mobilised: b [gamma N (h^2 + 2dh)/2 + 2 c sqrt(N) h]."""
    phi, c, gamma, h, z0 = math.radians(30.0), 300.0, 1500 * 1.62, 0.01, 0.03
    n_phi = (1 + math.sin(phi)) / (1 - math.sin(phi))  # Rankine K_p = tan^2(45 + phi/2)
    theta1 = math.acos(1 - z0 / R)
    force, torque = grouser_thrust(z0, 0.0, 1.0, R, B, 1, h, theta1, 0.0, gamma, c, phi, 1e-9, 1.0)
    expected = B * (0.5 * gamma * n_phi * ((z0 + h) ** 2 - z0 ** 2) + 2 * c * math.sqrt(n_phi) * h)
    assert force == pytest.approx(expected, rel=1e-9)
    assert torque == pytest.approx(expected * (R + h / 2), rel=1e-9)
    # a grouser above the soil (behind the exit angle) does nothing
    assert grouser_thrust(z0, -0.5, 1.0, R, B, 1, h, theta1, 0.0, gamma, c, phi, 1e-9, 1.0) == (0.0, 0.0)


@pytest.mark.parametrize("soil_id, gravity", [("wong_dry_sand_LLL", 9.81), ("lunar_nominal_bekker", 3.71)])
def test_rover_settles_at_the_closed_form_sinkage(run_in, soil_id, gravity):
    """A parked rover (wheels held by the servo at zero speed) sinks to Bekker's z0 under W = m g / 2."""
    data = flat_rover({"type": "bekker", "grousers": False, "characteristic_width": "wheel_width"}, end_time_s=2.5,
                      gravity=gravity)
    data["terrain"]["soil"] = {"preset": soil_id}
    data["rover"]["wheel_defaults"]["drive"]["angular_velocity_rad_per_s"] = 0.0
    frame, summary = run_in(data)
    soil = SOILS[soil_id]
    load = 50.0 * gravity / 2
    closed = closed_form_static_sinkage(load, soil.k_c_N_per_m_n1, soil.k_phi_N_per_m_n2, soil.n, B, D)
    last = frame.iloc[-1]
    for wheel in ("front", "rear"):
        assert last[f"{wheel}.wheel_load_N"] == pytest.approx(load, rel=0.01)
        assert last[f"{wheel}.sinkage_m"] == pytest.approx(closed, rel=0.05)
    assert abs(last["chassis.vz_m_per_s"]) < 1e-4


def test_single_point_contact_follows_a_slope():
    """On a 20 deg ramp the contact normal tilts by 20 deg and the sinkage is measured along it."""
    from contact_slaves.geometry import wheel_contact
    from cosim.terrain import ramp_terrain

    terrain = ramp_terrain((0.0, 4.0), (-0.2, 0.2), 0.01, 1.0, 20.0)
    a = math.radians(20.0)
    x_c = 2.0
    depth = 0.02
    # centre placed so that the rim is `depth` below the plane, measured along the plane normal
    h_c = (x_c - 1.0) * math.tan(a) + (R - depth) / math.cos(a)
    sinkage, nx, ny, nz, px, py, pz, points = wheel_contact(x_c, 0.0, h_c, 0.0, 1.0, 0.0, R, B, terrain.heights,
                                                            terrain.x_min_m, terrain.y_min_m, terrain.spacing_m)
    assert points > 0
    assert sinkage == pytest.approx(depth, rel=1e-9)
    np.testing.assert_allclose([nx, ny, nz], [-math.sin(a), 0.0, math.cos(a)], atol=1e-12)
