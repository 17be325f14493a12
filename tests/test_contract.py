"""The pose->wrench contract: array round trips, the enforced lifecycle, checks on what slaves return."""
import math

import numpy as np
import pytest

from cosim import (ContactSlave, LifecycleError, SimulationError, SlaveProxy, SlaveStateNotSupported, StepResult,
                   WheelSpec, WheelState, Wrench)
from cosim.terrain import flat_terrain


def a_state(t=0.0):
    rotation = np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]])  # 90 deg about y
    return WheelState("w", t, np.array([1.0, 2.0, 3.0]), rotation, np.array([0.1, 0.2, 0.3]), np.array([0.0, 1.5, 0.0]))


def test_wheel_state_round_trips_through_plain_floats():
    state = a_state(0.25)
    values = state.to_array()
    assert values.shape == (18,) and values.dtype == float
    back = WheelState.from_array("w", 0.25, values.tolist())
    for name in ("position_m", "rotation", "velocity_m_per_s", "angular_velocity_rad_per_s"):
        np.testing.assert_array_equal(getattr(back, name), getattr(state, name))
    np.testing.assert_array_equal(back.axle, [0.0, 1.0, 0.0])  # the axle is body y, a column of rotation
    with pytest.raises(ValueError, match="18 floats"):
        WheelState.from_array("w", 0.0, np.zeros(17))


def test_wrench_round_trips_and_defaults_to_zero():
    w = Wrench(np.array([1.0, 2.0, 3.0]), np.array([4.0, 5.0, 6.0]))
    np.testing.assert_array_equal(Wrench.from_array(w.to_array()).to_array(), [1, 2, 3, 4, 5, 6])
    np.testing.assert_array_equal(Wrench().to_array(), np.zeros(6))


class Echo(ContactSlave):
    diagnostic_names = ("sinkage_m",)

    def __init__(self, wrench=None, diag=0.0):
        self.wrench, self.diag, self.calls = wrench, diag, []

    def start(self, t0_s):
        self.calls.append("start")

    def do_step(self, t_s, step_s, state):
        self.calls.append("do_step")
        return StepResult(self.wrench or Wrench(), {"sinkage_m": self.diag})

    def end(self):
        self.calls.append("end")


SPEC = WheelSpec("w", 0.125, 0.125, 2.0)
TERRAIN = flat_terrain((0.0, 1.0), (0.0, 1.0), 0.1)


def test_lifecycle_order_is_enforced():
    proxy = SlaveProxy("w", Echo())
    with pytest.raises(LifecycleError, match="do_step.*created"):
        proxy.do_step(0.0, 1e-3, a_state())
    with pytest.raises(LifecycleError, match="start"):
        proxy.start(0.0)
    proxy.setup(SPEC, TERRAIN)
    with pytest.raises(LifecycleError, match="setup"):
        proxy.setup(SPEC, TERRAIN)
    with pytest.raises(LifecycleError, match="do_step"):
        proxy.do_step(0.0, 1e-3, a_state())
    proxy.start(0.0)
    proxy.do_step(0.0, 1e-3, a_state())
    proxy.end()
    with pytest.raises(LifecycleError, match="ended"):
        proxy.do_step(1e-3, 1e-3, a_state())
    proxy.end()  # ending twice is harmless
    assert proxy.slave.calls == ["start", "do_step", "end"]


def test_get_set_state_only_for_slaves_that_can():
    proxy = SlaveProxy("w", Echo())
    proxy.setup(SPEC, TERRAIN)
    with pytest.raises(SlaveStateNotSupported, match="'w'"):
        proxy.get_state()

    class Saving(Echo):
        can_get_set_state = True

        def get_state(self):
            return {"diag": self.diag}

        def set_state(self, saved):
            self.diag = saved["diag"]

    saving = SlaveProxy("w", Saving(diag=0.5))
    saving.setup(SPEC, TERRAIN)
    saved = saving.get_state()
    saving.slave.diag = 9.0
    saving.set_state(saved)
    assert saving.slave.diag == 0.5


@pytest.mark.parametrize("bad", [math.nan, math.inf])
def test_non_finite_outputs_are_errors_naming_wheel_and_time(bad):
    proxy = SlaveProxy("front", Echo(Wrench(np.array([0.0, bad, 0.0]), np.zeros(3))), "echo")
    proxy.setup(SPEC, TERRAIN)
    proxy.start(0.0)
    with pytest.raises(SimulationError, match=r"'front'.*t=0.125 s"):
        proxy.do_step(0.125, 1e-3, a_state(0.125))
    diag = SlaveProxy("rear", Echo(diag=math.nan), "echo")
    diag.setup(SPEC, TERRAIN)
    diag.start(0.0)
    with pytest.raises(SimulationError, match=r"'rear'.*sinkage_m=nan.*t=0.5 s"):
        diag.do_step(0.5, 1e-3, a_state(0.5))
