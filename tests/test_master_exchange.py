"""The masters' side of the per-step exchange: states written in place, readings from the coordinate
vectors bit-identical to Exudyn's outputs, loads set only when they change, the pre-step time check."""
import numpy as np
import pytest

import exudyn as exu

from conftest import flat_rover

OUT = exu.OutputVariableType


def _flat_ground(x_m, y_m):
    return 0.0, np.array([0.0, 0.0, 1.0])


def _master(kind, **rig):
    from master import RoverParameters, SolverParameters, WheelParameters, build_rover
    from master.rig import RigParameters, build_rig

    if kind == "rig":
        params = RigParameters(radius_m=0.125, width_m=0.1, wheel_mass_kg=2.0, slider_mass_kg=5.0, vertical_load_N=70.0,
                               angular_velocity_rad_per_s=1.0, **rig)
        return build_rig(params, SolverParameters(), _flat_ground)
    wheels = (WheelParameters("front", (0.2, 0.0, -0.1)), WheelParameters("rear", (-0.2, 0.0, -0.1)))
    return build_rover(RoverParameters(wheels, planar=kind == "planar"), SolverParameters(), _flat_ground)


def _bits(value) -> bytes:
    return np.float64(value).tobytes()  # equal bits: equal value and sign of zero


@pytest.mark.parametrize("kind", ["3d", "planar", "rig"])
def test_wheel_states_are_the_same_objects_updated_in_place(kind):
    master = _master(kind)
    first = master.wheel_states(0.0)
    before = [state.copy() for state in first]
    arrays = [(s.position_m, s.rotation, s.velocity_m_per_s, s.angular_velocity_rad_per_s) for s in first]
    master.advance(0.0, 1e-3, 20, lambda n: None)
    later = master.wheel_states(0.02)
    assert all(a is b for a, b in zip(later, first)) and [s.time_s for s in later] == [0.02] * len(later)
    for state, kept, old in zip(later, arrays, before):
        assert all(now is then for now, then in zip(
            (state.position_m, state.rotation, state.velocity_m_per_s, state.angular_velocity_rad_per_s), kept))
        assert not np.array_equal(state.to_array(), old.to_array())  # the model fell for 20 ms: new values
        assert old.time_s == 0.0
    state = later[0]
    state.rotation[:] = 7.0  # a reader writing into a state does not change the next one
    np.testing.assert_array_equal(master.wheel_states(0.02)[0].to_array(), later[0].copy().to_array())
    assert np.all(np.abs(state.rotation) <= 1.0)
    master.end()


def _drive_readings_checker(mismatches, gains):
    class Check:
        def on_step(self, n, t_s, states, results, master):
            q_t = master.mbs.systemData.GetODE2Coordinates_t()
            for drive in master.drives:
                velocity = master.mbs.GetObjectOutput(drive.connector, OUT.Velocity)
                force = master.mbs.GetObjectOutput(drive.connector, OUT.Force)
                gains.append(drive.gain)
                if _bits(drive.relative_spin_from(q_t)) != _bits(-velocity):
                    mismatches.append(("spin", n, drive.relative_spin_from(q_t), -velocity))
                if _bits(drive.torque_on_wheel_from(q_t)) != _bits(force + drive.constant_torque):
                    mismatches.append(("torque", n, drive.torque_on_wheel_from(q_t), force + drive.constant_torque))

        def close(self, error):
            pass
    return Check()


@pytest.mark.parametrize("drive", [{"torque_limit_Nm": 2.0}, {"mode": "torque", "torque_Nm": 1.5}])
def test_planar_drive_readings_from_coordinates_are_bit_identical_to_exudyn_outputs(run_in, drive):
    data = flat_rover({"type": "bekker"}, end_time_s=1.0)
    data["rover"]["wheel_defaults"]["drive"].update(drive)
    mismatches, gains = [], []
    run_in(data, observers=[_drive_readings_checker(mismatches, gains)])
    assert len(gains) == 2 * 1001 and mismatches == []
    if "mode" not in drive:  # the cap was active at start-up and released later
        assert min(gains) < 200.0 and max(gains) == 200.0


@pytest.mark.parametrize("mode", ["slip", "towed"])
def test_rig_readings_from_multipliers_are_bit_identical_to_constraint_outputs(mode):
    from cosim.contract import Wrench

    master = _master("rig", mode=mode, passes=2, carriage_speed_m_per_s=0.1, drawbar_load_N=5.0)
    push = [Wrench(np.array([-3.0, 0.0, 60.0]), np.array([0.0, -1.2, 0.0])) for _ in master.wheel_ids]
    compared = []

    def compare(n):
        master.apply_wrenches(push)
        row, force = master.observe(), master.mbs.GetObjectOutput
        expected = {}
        for wid, spin, slider in zip(master.wheel_ids, master.spin_constraints, master.slider_constraints):
            expected[f"{wid}.drive_torque_Nm"] = force(spin, OUT.Force)
            expected[f"{wid}.rig_drawbar_N"] = force(slider, OUT.Force)
        if master.carriage_constraint is not None:
            expected["carriage.drawbar_N"] = force(master.carriage_constraint, OUT.Force)
        compared.append({k: (_bits(row[k]), _bits(v)) for k, v in expected.items()})

    master.advance(0.0, 1e-3, 200, compare)
    assert len(compared) == 200
    assert all(mine == exudyn for step in compared for mine, exudyn in step.values())
    assert master.observe()["pass1.drive_torque_Nm"] != 0.0
    master.end()


class _CountingSystem:
    """Stands in for the Exudyn system: counts SetLoadParameter calls, passes everything on."""

    def __init__(self, mbs):
        self.mbs, self.loads_set = mbs, []

    def SetLoadParameter(self, load, name, value):
        self.loads_set.append(load)
        self.mbs.SetLoadParameter(load, name, value)

    def __getattr__(self, name):
        return getattr(self.mbs, name)


@pytest.mark.parametrize("kind", ["3d", "planar"])
def test_a_load_is_set_only_when_its_wrench_changed_signed_zeros_included(kind):
    from cosim.contract import Wrench

    master = _master(kind)
    real = master.mbs
    counting = master.mbs = _CountingSystem(real)
    zero = [Wrench(np.zeros(3), np.zeros(3)) for _ in master.wheel_ids]
    master.apply_wrenches(zero)
    assert len(counting.loads_set) == 4  # the first call sets every load
    master.apply_wrenches([Wrench(np.zeros(3), np.zeros(3)) for _ in master.wheel_ids])
    assert len(counting.loads_set) == 4  # the same values: nothing set
    changed = [Wrench(np.zeros(3), np.array([0.0, -0.0, 0.0])), Wrench(np.array([1.0, 0.0, 2.0]), np.zeros(3))]
    master.apply_wrenches(changed)
    assert counting.loads_set[4:] == [master.torque_loads[0], master.force_loads[1]]
    torque = real.GetLoadParameter(master.torque_loads[0], "loadVector")
    force = real.GetLoadParameter(master.force_loads[1], "loadVector")
    if kind == "planar":  # world torque about y is minus Exudyn's z; world (x, z) is Exudyn's (x, y)
        assert _bits(torque[2]) == _bits(0.0) and list(force) == [1.0, 2.0, 0.0]
    else:
        assert _bits(torque[1]) == _bits(-0.0) and list(force) == [1.0, 0.0, 2.0]
    master.mbs = real
    master.end()


def test_the_pre_step_function_still_refuses_a_solver_step_other_than_the_counters():
    from cosim.errors import SimulationError

    master = _master("planar")
    settings = master._settings

    def halved_steps(t0_s, step_s, n_steps):
        s = settings(t0_s, step_s, n_steps)
        s.timeIntegration.numberOfSteps *= 2
        return s

    master._settings = halved_steps
    with pytest.raises(SimulationError, match=r"^Exudyn step ending at 0.0005 s differs from the step counter's "
                                              r"0.001 s"):
        master.advance(0.0, 1e-3, 5, lambda n: None)
    master.end()
