"""Penalty and rigid tiers in a full co-simulation: energy conservation, restitution, resting contact."""
import numpy as np
import pytest

from contact_slaves import penalty
from contact_slaves.penalty import PenaltyParameters, PenaltySlave
from contact_slaves.rigid import RigidSlave
from cosim.contract import WheelSpec, WheelState
from cosim.slave import SlaveProxy
from cosim.terrain import flat_terrain

from conftest import flat_rover

SINKAGE = PenaltySlave.info.diagnostic_names.index("sinkage_m")  # the penalty and rigid tiers report the same

class MechanicalEnergy:
    """Kinetic + gravitational energy of chassis (translation) and wheels, plus the contact springs.

    Reads the world-frame wheel states and the master's chassis observation, so it works for the 3D
    and the planar master; the drop is symmetric, so the chassis does not pitch.
    """

    def __init__(self, stiffness_N_per_m=0.0):
        self.stiffness = stiffness_N_per_m
        self.rows = []  # (t, energy, front wheel vz)

    def on_step(self, n, t_s, states, results, master):
        p, g = master.params, master.params.gravity_m_per_s2
        chassis = master.observe()
        v = np.array([chassis["chassis.vx_m_per_s"], chassis["chassis.vy_m_per_s"], chassis["chassis.vz_m_per_s"]])
        energy = p.chassis_mass_kg * (0.5 * v.dot(v) + g * chassis["chassis.z_m"])
        for state, w in zip(states, p.wheels):
            v = state.velocity_m_per_s
            spin = state.angular_velocity_rad_per_s[1]
            energy += w.mass_kg * (0.5 * v.dot(v) + g * state.position_m[2])
            energy += 0.5 * (0.5 * w.mass_kg * w.radius_m ** 2) * spin ** 2
        for result in results or ():
            energy += 0.5 * self.stiffness * result.diagnostics[SINKAGE] ** 2
        self.rows.append((t_s, energy, states[0].velocity_m_per_s[2]))

    def close(self, error):
        pass


def dropped(contact, clearance_m, end_time_s, integrator="generalized_alpha"):
    data = flat_rover(contact, end_time_s=end_time_s, gravity="earth", clearance_m=clearance_m)
    data["rover"]["wheel_defaults"]["drive"] = {"mode": "free"}
    data["simulation"].update(integrator=integrator, record_every_steps=1)
    return data


@pytest.mark.parametrize("integrator", ["trapezoidal", "generalized_alpha"])
def test_undamped_penalty_drop_conserves_energy(run_in, integrator):
    """Five bounces of an undamped, frictionless penalty contact: energy stays within 0.5 %."""
    k = 2.0e5
    energy = MechanicalEnergy(k)
    data = dropped({"type": "penalty", "stiffness_N_per_m": k, "damping_N_s_per_m": 0.0, "friction_coefficient": 0.0},
                   0.03, 1.0, integrator)
    frame, _ = run_in(data, observers=[energy])
    e = np.array(energy.rows)[:, 1]
    assert (frame["front.wheel_load_N"] > 0).sum() > 100  # it really bounced (several contacts)
    assert np.ptp(e) / e[0] < 5e-3


def test_penalty_static_penetration_is_load_over_stiffness(run_in):
    k = 2.0e5
    data = dropped({"type": "penalty", "stiffness_N_per_m": k, "damping_N_s_per_m": 2000.0}, 0.0, 1.0)
    last = run_in(data)[0].iloc[-1]
    load = 50.0 * 9.81 / 2
    for wheel in ("front", "rear"):
        assert last[f"{wheel}.wheel_load_N"] == pytest.approx(load, rel=1e-3)
        assert last[f"{wheel}.sinkage_m"] == pytest.approx(load / k, rel=1e-2)


@pytest.mark.parametrize("restitution", [0.3, 0.6])
def test_rigid_drop_bounces_with_restitution_and_rests_without_sinking(run_in, restitution):
    energy = MechanicalEnergy()
    frame, _ = run_in(dropped({"type": "rigid", "restitution": restitution}, 0.05, 1.5), observers=[energy])
    vz = np.array(energy.rows)[:, 2]
    impact = int(np.argmin(vz[:300]))
    assert vz[impact] == pytest.approx(-np.sqrt(2 * 9.81 * 0.05), rel=0.02)  # free fall from 5 cm
    rebound = vz[impact:impact + 100].max()
    # measured 0.312 for e = 0.3 and 0.602 for e = 0.6 (about 10 steps per contact, gravity during it)
    assert rebound / -vz[impact] == pytest.approx(restitution, rel=0.08)
    last = frame.iloc[-1]
    assert abs(last["front.vz_m_per_s"]) < 1e-4 and abs(last["chassis.vz_m_per_s"]) < 1e-4
    # stated tolerance: penetration at rest <= g h^2 / 0.3^2 (0.11 mm on Earth at 1 ms) + 10 %
    tolerance = 9.81 * 1e-3 ** 2 / 0.3 ** 2 * 1.1
    assert frame["front.sinkage_m"].iloc[-100:].max() < tolerance
    assert frame["front.sinkage_m"].max() < 0.005  # and during the impact itself less than 5 mm


def braked_on_slope(contact, end_time_s):
    data = dropped(contact, 0.0, end_time_s)
    data["terrain"] = {"type": "ramp", "x_range_m": [0.0, 4.0], "y_range_m": [-0.2, 0.2], "spacing_m": 0.01,
                       "ramp_start_x_m": 0.0, "ramp_angle_deg": 20.0}
    data["rover"]["start_x_m"] = 2.0
    # wheels held at zero speed by a stiff servo (implicit in Exudyn, so any gain is stable)
    data["rover"]["wheel_defaults"]["drive"] = {"mode": "velocity", "angular_velocity_rad_per_s": 0.0,
                                                "servo_gain_Nm_s_per_rad": 1e5}
    return data


def test_rigid_friction_holds_a_parked_rover_on_a_slope(run_in):
    """Coulomb stick: a braked rover on a 20 deg slope with mu = 0.6 > tan 20 deg does not slide."""
    frame, _ = run_in(braked_on_slope({"type": "rigid", "friction_coefficient": 0.6}, 3.0))
    late = frame[frame["time_s"] > 2.0]
    assert late["chassis.vx_m_per_s"].abs().max() < 1e-4
    assert abs(late["chassis.x_m"].iloc[-1] - late["chassis.x_m"].iloc[0]) < 1e-4
    # the contact forces carry the whole weight: vertical sum m g, horizontal sum zero
    last = late.iloc[-1]
    assert last["front.force_z_N"] + last["rear.force_z_N"] == pytest.approx(50 * 9.81, rel=1e-3)
    assert last["front.force_x_N"] + last["rear.force_x_N"] == pytest.approx(0.0, abs=0.5)
    # friction / normal = tan 20 deg, inside the cone
    ratio = (last["front.friction_force_N"] + last["rear.friction_force_N"]) / (
        last["front.wheel_load_N"] + last["rear.wheel_load_N"])
    assert ratio == pytest.approx(np.tan(np.radians(20.0)), rel=1e-3)


def test_rigid_friction_slides_when_the_cone_is_too_narrow(run_in):
    """mu = 0.2 < tan 20 deg: a braked rover slides down, accelerating at about g (sin a - mu cos a)."""
    frame, _ = run_in(braked_on_slope({"type": "rigid", "friction_coefficient": 0.2}, 1.0))
    a = np.radians(20.0)
    expected = 9.81 * (np.sin(a) - 0.2 * np.cos(a))
    speed = np.hypot(frame["chassis.vx_m_per_s"], frame["chassis.vz_m_per_s"])
    window = frame["time_s"].between(0.4, 1.0)
    slope = np.polyfit(frame["time_s"][window], speed[window], 1)[0]
    assert slope == pytest.approx(expected, rel=0.05)


def resting_step(slave, depth_m, radius_m=0.125):
    """One proxy step of an upright wheel at rest, its rim ``depth_m`` below flat ground at z = 0."""
    proxy = SlaveProxy("w", slave)
    proxy.setup(WheelSpec("w", radius_m, 0.125, 2.0, 0, 0.0, 25.0, 9.81), flat_terrain((0.0, 2.0), (-0.2, 0.2), 0.01))
    proxy.start(0.0)
    state = WheelState("w", 0.0, np.array([1.0, 0.0, radius_m - depth_m]), np.eye(3), np.zeros(3), np.zeros(3))
    return proxy.do_step(0.0, 1e-3, state)


def test_penalty_wheel_at_rest_carries_stiffness_times_penetration():
    k, z = 1.5e5, 0.002
    result = resting_step(PenaltySlave(PenaltyParameters(stiffness_N_per_m=k)), z)
    np.testing.assert_allclose(result.wrench.force_N, [0.0, 0.0, k * z], rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(result.wrench.torque_Nm, 0.0, atol=1e-12)
    diagnostics = dict(zip(PenaltySlave.info.diagnostic_names, result.diagnostics))
    assert diagnostics["sinkage_m"] == pytest.approx(z, rel=1e-9)
    assert diagnostics["wheel_load_N"] == pytest.approx(k * z, rel=1e-9)
    assert diagnostics["friction_force_N"] == 0.0
    lifted = resting_step(PenaltySlave(), -0.001)  # 1 mm above the ground: nothing
    assert not lifted.wrench.to_array().any() and not lifted.diagnostics.any()


def test_penalty_packed_parameters_sit_at_their_named_indices():
    names = [name for name in dir(penalty) if name.startswith("P_")]
    assert sorted(getattr(penalty, name) for name in names) == list(range(len(penalty.PACKED_PARAMETERS)))
    params = PenaltyParameters(1.0e5, 300.0, 0.5, 0.03, 2e-3, 0.5)
    slave = PenaltySlave(params)
    slave.setup(WheelSpec("w", 0.2, 0.1, 3.0), None)
    values = {name: slave.packed[getattr(penalty, name)] for name in names}
    assert values == {"P_RADIUS": 0.2, "P_STIFFNESS": 1.0e5, "P_DAMPING": 300.0, "P_MU": 0.5, "P_V_REG": 0.03,
                      "P_EPS": 2e-3, "P_PREDICTION_STEPS": 0.5, "P_RIM_MASS": 1.0}


def test_rigid_wheel_at_rest_carries_its_contact_spring():
    result = resting_step(RigidSlave(), 1e-4)
    diagnostics = dict(zip(RigidSlave.info.diagnostic_names, result.diagnostics))
    assert diagnostics["sinkage_m"] == pytest.approx(1e-4, rel=1e-9)
    # at rest only the spring k = m_eff (stiffness_per_step / h)^2 acts, m_eff the supported 25 kg
    assert diagnostics["wheel_load_N"] == pytest.approx(25.0 * (0.3 / 1e-3) ** 2 * 1e-4, rel=1e-9)
    np.testing.assert_allclose(result.wrench.force_N, [0.0, 0.0, diagnostics["wheel_load_N"]], atol=1e-9)
