"""The fixed-step algorithm on a kinematic mock master (no Exudyn): step counter, order independence, terrain
commit, lifecycle."""
from __future__ import annotations

import gc

import numpy as np
import pytest

from cosim.contract import TERRAIN_WINDOW, LayerSpec, SlaveInfo, StepResult, Wrench
from cosim.errors import SimulationError, SolverError
from cosim.orchestrator import FixedStepOrchestrator
from cosim.slave import ContactSlave, SlaveProxy
from cosim.terrain import HeightField, flat_terrain

from mock_master import KinematicMaster


class RecordingSlave(ContactSlave):
    """Needs no terrain; logs its lifecycle calls and returns a wrench made from the state it was given."""

    def __init__(self, log, fail_at_step=None):
        self.log, self.fail_at_step, self.times_s = log, fail_at_step, []

    def setup(self, wheel, soil):
        super().setup(wheel, soil)
        self.log.append(("slave.setup", wheel.wheel_id))

    def start(self, t0_s):
        self.log.append(("slave.start", t0_s))

    def do_step(self, step):
        if len(self.times_s) == self.fail_at_step:
            raise RuntimeError(f"slave failed at t={step.t_s}")
        self.times_s.append(step.t_s)
        self.log.append(("slave.do_step", step.state.wheel_id))
        return StepResult(Wrench(np.array([step.state.position_m[0], 0.0, step.t_s]), np.zeros(3)))

    def end(self):
        self.log.append(("slave.end", self.wheel.wheel_id))


class DiggingSlave(ContactSlave):
    """Deforms its window by an amount that depends on the heights it sees, and keeps what it saw."""

    info = SlaveInfo(terrain=TERRAIN_WINDOW, window_layers=(LayerSpec("height"),), deforms_terrain=True)

    def __init__(self, rate):
        self.rate, self.seen = rate, []  # per step: (i0, j0, heights of the window)

    def do_step(self, step):
        window = step.window
        heights = window.layers["height"]
        self.seen.append((window.i0, window.j0, heights.copy()))
        delta = -self.rate * (1.0 + 7.3 * heights)
        return StepResult(Wrench(np.array([0.0, 0.0, float(heights.sum())]), np.zeros(3)), terrain_changes={"height": delta})


class LoggingTerrain(HeightField):
    def __init__(self, log, *args):
        super().__init__(*args)
        self.log = log

    def commit(self):
        self.log.append(("terrain.commit", None))
        super().commit()


class LoggingObserver:
    """Logs every step and keeps the times it saw and the error it was closed with."""

    def __init__(self, log):
        self.log, self.times_s, self.error = log, [], "not closed"

    def on_step(self, n, t_s, states, results, master):
        self.times_s.append(t_s)
        self.log.append(("observer.on_step", n))

    def close(self, error):
        self.log.append(("observer.close", None))
        self.error = error


def _rough_terrain(log=None) -> HeightField:
    heights = np.random.default_rng(7).normal(0.0, 0.01, (101, 51))
    return LoggingTerrain([] if log is None else log, 0.0, -0.5, 0.02, heights)


def _run_diggers(wheel_order, n_steps=20):
    """Two digging wheels 5 cm apart (their windows overlap), driving at 0.1 m/s."""
    starts = {"a": (1.0, 0.0, 0.1), "b": (1.05, 0.0, 0.1)}
    rates = {"a": 1e-4, "b": 3e-4}
    master = KinematicMaster({wid: starts[wid] for wid in wheel_order}, velocity_m_per_s=(0.1, 0.0, 0.0))
    slaves = {wid: DiggingSlave(rates[wid]) for wid in wheel_order}
    terrain = _rough_terrain()
    FixedStepOrchestrator(master, [SlaveProxy(wid, slaves[wid]) for wid in wheel_order], terrain, 0.01, n_steps).run()
    return master, slaves, terrain


# -- step counter ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("n_steps", [10**4, pytest.param(10**6, marks=pytest.mark.slow)])
def test_time_is_t0_plus_n_h_exactly_never_accumulated(n_steps):
    t0_s, h_s = 0.1, 0.001
    slave, observer = RecordingSlave([]), LoggingObserver([])
    master = KinematicMaster({"w": (1.0, 0.0, 0.2)})
    FixedStepOrchestrator(master, [SlaveProxy("w", slave)], flat_terrain((0.0, 2.0), (-1.0, 1.0), 0.5), h_s, n_steps,
                          t0_s=t0_s, observers=[observer]).run()
    expected = [t0_s + n * h_s for n in range(n_steps + 1)]
    assert slave.times_s == expected[:-1]  # every step's StepInput.t_s
    assert master.asked_times_s == expected  # the states asked for, the last one at t_N
    assert observer.times_s == expected
    accumulated = t0_s
    for _ in range(n_steps):
        accumulated += h_s
    assert accumulated != expected[-1]  # summing h would have drifted: the test can tell the two apart


def test_wrenches_applied_are_those_of_the_state_of_the_step():
    slave = RecordingSlave([])
    master = KinematicMaster({"w": (1.0, 0.0, 0.2)}, velocity_m_per_s=(0.5, 0.0, 0.0))
    FixedStepOrchestrator(master, [SlaveProxy("w", slave)], flat_terrain((0.0, 2.0), (-1.0, 1.0), 0.5), 0.01, 10).run()
    assert len(master.applied) == 10
    for n, applied in enumerate(master.applied):  # force x: the wheel's x at t_n; force z: t_n
        np.testing.assert_array_equal(applied["w"], [1.0 + 0.5 * (n * 0.01), 0.0, n * 0.01, 0.0, 0.0, 0.0])


# -- order independence and the terrain commit ------------------------------------------------------------------
def test_overlapping_deforming_wheels_give_identical_results_in_any_order():
    master_ab, slaves_ab, terrain_ab = _run_diggers(["a", "b"])
    master_ba, slaves_ba, terrain_ba = _run_diggers(["b", "a"])
    i0a, j0a, first_a = slaves_ab["a"].seen[0]
    i0b, j0b, first_b = slaves_ab["b"].seen[0]
    assert i0a < i0b < i0a + first_a.shape[0] and j0a == j0b  # the windows overlap
    for wid in ("a", "b"):
        assert [m[wid].tolist() for m in master_ab.applied] == [m[wid].tolist() for m in master_ba.applied]
    np.testing.assert_array_equal(terrain_ab.heights, terrain_ba.heights)
    assert not np.array_equal(terrain_ab.heights, terrain_ab.initial_heights)  # it was dug
    # the same deltas added in the other order do differ in the last bits: the commit order is what makes it
    h = first_a[i0b - i0a:, :]
    da, db = -1e-4 * (1.0 + 7.3 * h), -3e-4 * (1.0 + 7.3 * h)
    assert not np.array_equal((h + da) + db, (h + db) + da)


def test_a_slave_sees_the_terrain_committed_after_the_previous_step_never_a_siblings_staged_change():
    _, slaves, terrain = _run_diggers(["a", "b"], n_steps=5)
    heights = terrain.initial_heights.copy()  # the reference: both deltas of a step added after both stepped
    for n in range(5):
        deltas = []
        for wid in ("a", "b"):  # "a" < "b": the commit's order
            i0, j0, seen = slaves[wid].seen[n]
            np.testing.assert_array_equal(seen, heights[i0:i0 + seen.shape[0], j0:j0 + seen.shape[1]])
            deltas.append((i0, j0, -slaves[wid].rate * (1.0 + 7.3 * seen)))
        for i0, j0, delta in deltas:
            heights[i0:i0 + delta.shape[0], j0:j0 + delta.shape[1]] += delta
    np.testing.assert_array_equal(terrain.heights, heights)


def test_one_step_is_states_then_every_slave_then_one_commit_then_the_wrenches():
    log = []
    master = KinematicMaster({"a": (1.0, 0.0, 0.1), "b": (1.5, 0.0, 0.1)}, log=log)
    slaves = [SlaveProxy(wid, RecordingSlave(log)) for wid in master.wheel_ids]
    FixedStepOrchestrator(master, slaves, _rough_terrain(log), 0.01, 3, observers=[LoggingObserver(log)]).run()
    start = ["slave.setup", "slave.start", "slave.setup", "slave.start", "master.advance"]
    step = ["master.wheel_states", "slave.do_step", "slave.do_step", "terrain.commit", "master.apply_wrenches",
            "observer.on_step"]
    finish = ["master.wheel_states", "observer.on_step", "slave.end", "slave.end", "master.end", "observer.close"]
    assert [call for call, _ in log] == start + step * 3 + finish
    assert [wid for call, wid in log if call == "slave.do_step"] == ["a", "b"] * 3


# -- lifecycle ------------------------------------------------------------------------------------------------
def test_lifecycle_setup_start_steps_end_and_the_master_ends_last():
    log = []
    master = KinematicMaster({"a": (1.0, 0.0, 0.1)}, log=log)
    FixedStepOrchestrator(master, [SlaveProxy("a", RecordingSlave(log))], _rough_terrain(), 0.01, 4, t0_s=0.5).run()
    slave_calls = [entry for entry in log if entry[0].startswith("slave.")]
    assert slave_calls == [("slave.setup", "a"), ("slave.start", 0.5)] + [("slave.do_step", "a")] * 4 + [("slave.end", "a")]
    assert log[-1] == ("master.end", None) and master.ended == 1


@pytest.mark.parametrize("failure", ["slave", "master solver"])
def test_every_end_is_called_when_the_run_fails(failure):
    log = []
    master = KinematicMaster({"a": (1.0, 0.0, 0.1), "b": (1.5, 0.0, 0.1)}, log=log)
    slaves = [RecordingSlave(log, fail_at_step=2 if failure == "slave" and wid == "b" else None)
              for wid in master.wheel_ids]
    if failure == "master solver":
        def advance_then_fail(t0_s, step_s, n_steps, at_communication_point):
            KinematicMaster.advance(master, t0_s, step_s, 2, at_communication_point)
            raise SolverError("Exudyn solver failed at t=0.02 s (Newton did not converge)", 0.02)

        master.advance = advance_then_fail
    observer = LoggingObserver(log)
    orchestrator = FixedStepOrchestrator(master, [SlaveProxy(w, s) for w, s in zip(master.wheel_ids, slaves)],
                                         _rough_terrain(), 0.01, 10, observers=[observer])
    expected = RuntimeError if failure == "slave" else SimulationError
    said = (r"slave failed at t=0.02" if failure == "slave" else
            r"Exudyn solver failed at t=0.02 s \(Newton did not converge\); largest contact force on wheel 'b'")
    with pytest.raises(expected, match=said):
        orchestrator.run()
    assert [entry for entry in log if entry[0] == "slave.end"] == [("slave.end", "a"), ("slave.end", "b")]
    assert master.ended == 1 and log[-2:] == [("master.end", None), ("observer.close", None)]
    assert isinstance(observer.error, expected)


# -- observers on their own steps, the collector between steps ------------------------------------------------------
class PeriodicObserver(LoggingObserver):
    def __init__(self, log, every_n_steps, name):
        super().__init__(log)
        self.every_n_steps, self.name, self.steps = every_n_steps, name, []

    def on_step(self, n, t_s, states, results, master):
        self.steps.append(n)
        self.log.append((self.name, n))


def test_an_observer_is_called_only_on_its_steps_and_the_final_one_in_the_given_order():
    log = []
    master = KinematicMaster({"w": (1.0, 0.0, 0.2)})
    every3, every4, always = (PeriodicObserver(log, 3, "every3"), PeriodicObserver(log, 4, "every4"),
                              PeriodicObserver(log, 1, "always"))
    FixedStepOrchestrator(master, [SlaveProxy("w", RecordingSlave([]))], _rough_terrain(), 0.01, 10,
                          observers=[every4, always, every3]).run()
    assert every3.steps == [0, 3, 6, 9, 10] and every4.steps == [0, 4, 8, 10] and always.steps == list(range(11))
    assert [entry for entry in log if entry[1] in (0, 4, 10)] == [("every4", 0), ("always", 0), ("every3", 0),
                                                                 ("every4", 4), ("always", 4),
                                                                 ("every4", 10), ("always", 10), ("every3", 10)]


@pytest.mark.parametrize("every", [0, 2.5, "10"])
def test_a_bad_observer_period_is_refused_naming_the_observer(every):
    master = KinematicMaster({"w": (1.0, 0.0, 0.2)})
    orchestrator = FixedStepOrchestrator(master, [SlaveProxy("w", RecordingSlave([]))], _rough_terrain(), 0.01, 3,
                                         observers=[PeriodicObserver([], every, "bad")])
    with pytest.raises(ValueError, match="PeriodicObserver: every_n_steps must be an integer >= 1"):
        orchestrator.run()


class CollectorWatcher(LoggingObserver):
    """Notes, at every step, whether Python's automatic collector runs and how many objects are frozen."""

    def __init__(self):
        super().__init__([])
        self.seen = []

    def on_step(self, n, t_s, states, results, master):
        self.seen.append((gc.isenabled(), gc.get_freeze_count()))


@pytest.mark.parametrize("fail", [False, True])
def test_the_collector_is_paused_with_set_up_frozen_during_the_run_and_restored_after(fail):
    watcher = CollectorWatcher()
    master = KinematicMaster({"w": (1.0, 0.0, 0.2)})
    orchestrator = FixedStepOrchestrator(master, [SlaveProxy("w", RecordingSlave([], fail_at_step=5 if fail else None))],
                                         _rough_terrain(), 0.01, 10, observers=[watcher])
    assert gc.isenabled() and gc.get_freeze_count() == 0
    if fail:
        with pytest.raises(RuntimeError, match="slave failed"):
            orchestrator.run()
    else:
        orchestrator.run()
    during = watcher.seen[:5]
    assert all(not enabled and frozen > 1000 for enabled, frozen in during)
    assert gc.isenabled() and gc.get_freeze_count() == 0


def test_the_time_of_the_last_step_is_that_of_the_last_completed_step_or_t_n():
    master = KinematicMaster({"w": (1.0, 0.0, 0.2)})
    failing = FixedStepOrchestrator(master, [SlaveProxy("w", RecordingSlave([], fail_at_step=7))], _rough_terrain(),
                                    0.01, 10, t0_s=0.5)
    with pytest.raises(RuntimeError):
        failing.run()
    assert failing.steps_done == 7 and failing.time_of_last_step() == 0.5 + 6 * 0.01  # step 7 failed before its commit
    finished = FixedStepOrchestrator(KinematicMaster({"w": (1.0, 0.0, 0.2)}), [SlaveProxy("w", RecordingSlave([]))],
                                     _rough_terrain(), 0.01, 10, t0_s=0.5)
    finished.run()
    assert finished.time_of_last_step() == 0.5 + 10 * 0.01


def test_the_window_is_cut_anew_only_when_the_footprint_moves_onto_other_nodes():
    """The proxy keeps the window while the wheel's footprint covers the same nodes; the slave still sees every
    commit (checked by the digging test above), and a new window once the wheel has moved a node on."""
    windows = []

    class WindowKeeper(DiggingSlave):
        def do_step(self, step):
            windows.append((step.window, (step.window.i0, step.window.j0, step.window.shape)))
            return super().do_step(step)

    master = KinematicMaster({"a": (1.0, 0.0, 0.1)}, velocity_m_per_s=(0.5, 0.0, 0.0))  # 5 mm per step, 2 cm nodes
    FixedStepOrchestrator(master, [SlaveProxy("a", WindowKeeper(1e-4))], _rough_terrain(), 0.01, 20).run()
    assert windows[0][1][0] < windows[-1][1][0]  # it moved on by several nodes
    for (window, nodes), (previous, previous_nodes) in zip(windows[1:], windows):
        assert (window is previous) == (nodes == previous_nodes)
    assert len({id(w) for w, _ in windows}) <= len(windows) / 2
