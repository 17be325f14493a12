"""benchmarks/bench_overhead.py's jitter section: the per-step clock, its summary figures and the collector switch."""
from __future__ import annotations

import contextlib
import gc
import importlib.util
from pathlib import Path

import numpy as np
import pytest

import cosim.orchestrator as orchestrator_module
from conftest import example, flat_rover

BENCH_PATH = Path(__file__).resolve().parents[1] / "benchmarks" / "bench_overhead.py"
_spec = importlib.util.spec_from_file_location("bench_overhead", BENCH_PATH)
bench = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(bench)


class FakeClock:
    """Returns the given readings one after the other."""

    def __init__(self, readings):
        self.readings = iter(readings)

    def __call__(self):
        return next(self.readings)


def test_percentiles_of_a_known_distribution():
    periods_s = np.concatenate((np.full(1000, 100e-6), np.full(5, 5e-3)))  # 5 slow steps of 1005
    figures = bench.percentiles_us(np.random.default_rng(1).permutation(periods_s))
    # sorted, p99.9 falls at index 0.999 * 1004 = 1003.0: among the five 5 ms steps
    assert figures == pytest.approx({"p50_us": 100.0, "p99_us": 100.0, "p99.9_us": 5000.0, "max_us": 5000.0,
                                     "above_limit": 5})
    assert bench.percentiles_us(np.array([0.5e-3, 1.0e-3, 1.5e-3]))["above_limit"] == 1  # 1 ms itself is in time


def test_percentiles_need_a_period():
    with pytest.raises(ValueError, match="no macro step period"):
        bench.percentiles_us(np.array([]))


def test_clock_periods_and_collections_charged_to_the_period_in_progress():
    # steps 0, 1, 2 at wall 10, 10.2, 10.5 s; the final call (n == n_steps) reads no clock
    clock = bench._StepWallClock(3, wall=FakeClock([10.0, 10.05, 10.07, 10.2, 10.5]),
                                 cpu=FakeClock([1.0, 1.1, 1.3]))
    clock.on_step(0, 0.0, (), (), None)
    clock.on_gc("start", {"generation": 0})  # after step 0's observers: in period 1
    clock.on_gc("stop", {"generation": 0})
    clock.on_step(1, 0.001, (), (), None)
    clock.on_step(2, 0.002, (), (), None)
    clock.on_step(3, 0.003, (), (), None)
    np.testing.assert_allclose(clock.periods_s(), [0.2, 0.3])
    np.testing.assert_allclose(clock.cpu_periods_s(), [0.1, 0.2])
    np.testing.assert_allclose(clock.gc_s, [0.0, 0.02, 0.0, 0.0])
    assert clock.gc_generation.tolist() == [-1, 0, -1, -1]


def test_largest_steps_are_step_numbers_longest_first():
    periods_s = np.array([1.0, 5.0, 2.0, 5.0, 3.0])  # periods of steps 1..5
    assert bench.largest_steps(periods_s, 3).tolist() == [2, 4, 5]


def test_causes_of_the_steps_above_the_limit():
    periods_s = np.array([0.2, 1.5, 3.0, 1.2]) * 1e-3  # steps 1..4: steps 2, 3, 4 above 1 ms
    cpu_s = np.array([0.2, 1.4, 0.3, 0.9]) * 1e-3
    gc_s = np.array([0.0, 0.1, 0.0, 0.2e-3, 0.0])  # by step number; step 1's collection is not above
    observers_s = np.array([0.0, 0.0, 0.1e-3, 0.6e-3, 0.0])
    assert bench.above_limit_causes(periods_s, cpu_s, gc_s, observers_s) == {
        "steps": 3, "cpu_above_limit": 1, "with_collection": 1, "observers_above_half_limit": 1}


def test_default_collector_switch_is_undone_also_after_an_error():
    policy = orchestrator_module.garbage_collected_between_steps, orchestrator_module.GC_EVERY_STEPS
    with pytest.raises(RuntimeError):
        with bench.python_default_collector():
            assert orchestrator_module.garbage_collected_between_steps is contextlib.nullcontext
            assert orchestrator_module.GC_EVERY_STEPS > 10 ** 12
            raise RuntimeError("inside")
    assert (orchestrator_module.garbage_collected_between_steps, orchestrator_module.GC_EVERY_STEPS) == policy


def short_rover(end_time_s: float) -> dict:
    data = example()
    data["simulation"]["end_time_s"] = end_time_s
    return data


@pytest.mark.parametrize("policy", list(bench.COLLECTORS))
def test_jitter_run_measures_every_period_of_the_loop(tmp_path, policy):
    figures = bench.jitter_run(short_rover(0.05), tmp_path, bench.COLLECTORS[policy])
    assert figures["steps"] == 49 and figures["stopped"] is None  # periods 1..49 of a 50-step run
    assert figures["wall"]["p50_us"] <= figures["wall"]["max_us"]
    assert figures["collections"]["gen 0"] == 1  # the orchestrator's collection at step 0, in either policy
    walls = [d["wall_us"] for d in figures["largest"]]
    assert walls == sorted(walls, reverse=True) and walls[0] == figures["wall"]["max_us"]
    assert gc.isenabled()


def test_jitter_run_reports_a_rover_leaving_the_terrain(tmp_path):
    # flat soil; the front wheel starts 1.5 cm before the terrain's end (x = 4 m), driving at about 0.1 m/s
    data = flat_rover({"type": "bekker"}, end_time_s=1.0, start_x_m=3.735)
    figures = bench.jitter_run(data, tmp_path, bench.COLLECTORS["collector paused (orchestrator)"])
    assert "left the terrain" in figures["stopped"]
    assert 0 < figures["steps"] < 999


def test_kernel_replays_are_warmed_up_untimed_first(monkeypatch, tmp_path):
    recorded = [(k * 1e-3, ()) for k in range(100)]
    calls = []
    monkeypatch.setattr(bench, "recorded_run", lambda data, out: recorded)
    monkeypatch.setattr(bench, "replay", lambda data, steps: calls.append(len(steps)) or {"steps": len(steps)})
    args = type("Args", (), {"end_time": 1.0, "record_time": 0.1, "repeats": 2})()
    replays = bench.kernel_runs(args, tmp_path)
    assert calls == [bench.WARM_UP_STEPS] * 2 + [100] * 4  # the warm-ups, then the timed repeats of both sources
    assert all(r == [{"steps": 100}] * 2 for r in replays.values())


# -- per-step components, the floor's primitives and the targets ----------------------------------------------
def test_span_marks_only_step_0_and_the_last_macro_step():
    seconds = {"slaves": 0.0}
    span = bench._Span(4, seconds, clock=FakeClock([10.0, 10.3]))
    assert span.every_n_steps == 3  # the orchestrator calls it at 0, 3 and the final 4
    for n, slaves_s in ((0, 0.1), (3, 0.25), (4, 0.4)):
        seconds["slaves"] = slaves_s
        span.on_step(n, n * 1e-3, (), (), None)
    assert span.marks == {0: (10.0, {"slaves": 0.1}), 3: (10.3, {"slaves": 0.25})}
    with pytest.raises(ValueError, match="1 steps"):
        bench._Span(1, seconds)


def test_components_total_and_rest_from_the_same_marks():
    start = (2.0, {"state read": 0.5, "slaves": 1.0})
    end = (2.006, {"state read": 0.501, "slaves": 1.003})  # 3 steps: 6 ms in all, 1 ms + 3 ms timed
    per_step = bench.span_per_step_us(start, end, 3)
    assert per_step == pytest.approx({"state read": 1000 / 3, "slaves": 1000.0, "rest": 2000 / 3, "total": 2000.0})


def test_instrumented_run_components_add_up_and_rest_holds_exudyn(tmp_path):
    per_step = bench.instrumented_run(short_rover(0.05), tmp_path)
    assert set(per_step) == {*bench.COMPONENTS, "rest", "total"}
    assert all(per_step[c] > 0 for c in ("state read", "drive update", "slaves", "loads", "observers"))
    assert sum(per_step[c] for c in (*bench.COMPONENTS, "rest")) == pytest.approx(per_step["total"])
    assert per_step["rest"] > 5.0  # Exudyn's integration of a step, on the same clock as the components


def test_counting_run_counts_loads_that_change_and_observer_calls(tmp_path):
    from cosim_app.plausibility import CHECK_EVERY_STEPS
    counts = bench.counting_run(bench.scenario_data("paper_rover.yaml", 0.05, floor=True), tmp_path)
    assert counts["loads set"] == 0.0  # the zero wrench never changes after the first step
    assert counts["wheels"] == 2 and counts["record_every_steps"] == 10
    # 50 steps: clock, recorder and motion at n = 0, 10, .., 40; tracks at 0; the guard at multiples of its
    # period; each of the five once more at the final step
    due = 3 * 5 + 1 + len(range(0, 50, CHECK_EVERY_STEPS)) + 5
    assert counts["observer calls"] == pytest.approx(due / 50)


def test_bare_kernels_are_the_calls_inside_the_slaves(tmp_path):
    for name in ("paper_rover.yaml", "scm_scm.yaml"):
        data = bench.scenario_data(name, 0.02)
        state = bench.recorded_run(data, tmp_path / name)[-1][1][0]
        scenario = bench.parsed(data)
        terrain = bench.build_terrain(scenario.terrain)
        master = bench.build_master(scenario, terrain)
        spec = master.wheel_specs()[0]
        master.end()
        proxy = bench.SlaveProxy(spec.wheel_id, bench.make_slave(scenario.wheels[0].contact))
        proxy.setup(spec, terrain)
        proxy.start(0.0)
        cut_s, kernel_s = bench.bare_kernel(proxy, state, 1e-3)
        out = proxy.slave._out if name == "paper_rover.yaml" else proxy.slave._result[1]
        bare = out[:6].copy()
        result = proxy.do_step(0.02, 1e-3, state)
        assert cut_s > 0 and kernel_s > 0
        np.testing.assert_array_equal(bare, result.wrench.to_array())  # bit for bit the slave's own call
        assert np.any(bare != 0.0)


PRIMITIVES = {"exudyn alone": 25.0, "pre-step callback": 1.5, "GetODE2Coordinates": 1.0, "GetODE2Coordinates_t": 1.1,
              "SetLoadParameter": 2.0, "SetObjectParameter": 3.0, "dispatch planar_states": 1.6,
              "dispatch contact_plane_into": 1.7, "dispatch bekker_wheel_step_into": 1.9, "dispatch finite_sum": 1.2,
              "process_time": 1.8, "master.observe": 14.0, "CSV row": 60.0}


def test_irreducible_shares_from_the_primitives():
    counts = {"loads set": 0.5, "gain changes": 0.25, "record_every_steps": 10}
    floor = bench.irreducible_us(PRIMITIVES, counts, wheels=2)
    assert floor == pytest.approx({"rest": 26.5, "state read": 3.7, "drive update": 1.1 + 0.75,
                                   "slaves": 2.4, "loads": 1.0, "observers": 6.18})
    bekker = bench.irreducible_us(PRIMITIVES, counts, wheels=2, kernels_us=20.0, plane=True)
    assert bekker["slaves"] == pytest.approx(2 * (1.2 + 1.7) + 20.0)


def test_target_verdicts():
    parts = {"slaves": 30.0, "rest": 40.0, "loads": 5.0}
    shares = {"slaves": 28.0, "rest": 26.0, "loads": 1.0}  # rest is 14 us above its share, slaves 2
    assert bench.target_verdict(1.9, 2.0, parts, shares, 25.0) == "met"
    assert bench.target_verdict(3.0, 2.5, parts, shares, 25.0) == \
        "not met: held by rest (40.0 us, irreducible 26.0 us); then loads (5.0 / 1.0), slaves (30.0 / 28.0)"
    assert bench.target_verdict(3.0, 2.5, {"rest": 40.0, "loads": 1.0}, shares, 25.0) == \
        "not met: held by rest (40.0 us, irreducible 26.0 us)"  # loads at its share: not named
    # the shares alone are 55 us = 2.2 x 25 us: above the target whatever the rest does
    assert bench.target_verdict(3.0, 2.1, parts, shares, 25.0) == \
        "not met: held by the irreducible work (lower bound x2.20), most of it slaves (28.0 us)"


def test_floor_and_targets_use_this_runs_figures():
    counts = {case: {"loads set": 0.0, "gain changes": 0.0, "observer calls": 0.3, "record_every_steps": 10,
                     "wheels": 2} for case in bench.COUNTED_CASES}
    components = {case: {"state read": 4.0, "slaves": 3.0, "rest": 30.0, "total": 37.0} for case in bench.TARGETS}
    results = {"ratios_to_exudyn_alone": {"(b) MBS floor": 1.5, "(c) bekker-bekker": 3.5, "(e) scm-scm": 20.0},
               "components_us_per_step": components,
               "kernels": {"(f) bekker-bekker kernels": {"per_wheel_us": {"front (BekkerSlave)": (20.0, 8.0, 2.0)}},
                           "(f) scm-scm kernels": {"per_wheel_us": {"front (ScmSlave)": (190.0, 150.0, 6.0),
                                                                    "rear (ScmSlave)": (170.0, 150.0, 6.0)}}}}
    figures = bench.floor_and_targets(results, PRIMITIVES, counts)
    bound = figures["irreducible_us_per_step"]["(b) MBS floor"]
    assert figures["floor_lower_bound_ratio"] == pytest.approx(sum(bound.values()) / 25.0)
    assert figures["floor_instrumented_ratio"] == pytest.approx(37.0 / 25.0)
    targets = figures["targets"]
    assert targets["(b) MBS floor <= 2 x (a)"] == (1.5, "met")
    assert targets["(c) bekker-bekker <= 3 x (a)"][1].startswith("not met: held by ")
    assert figures["irreducible_us_per_step"]["(e) scm-scm"]["slaves"] == pytest.approx(2 * 1.2 + 300.0)
    assert targets["(e) scm-scm <= 12 x (a)"][1].startswith("not met: held by the irreducible work")
    assert targets["SCM proxy front (ScmSlave) <= 1.2 x kernel"] == (  # 190 us of a 150 us kernel and a 6 us cut
        pytest.approx(190 / 150), "not met: held by the proxy's checks and staging, the slave's slip (34.0 us, "
                                  "irreducible 0.0 us); then window cut (6.0 / 0.0)")
    assert targets["SCM proxy rear (ScmSlave) <= 1.2 x kernel"] == (pytest.approx(170 / 150), "met")


def test_floor_primitives_are_measured_on_the_floor_model(tmp_path, monkeypatch):
    monkeypatch.setattr(bench, "PRIMITIVE_CALLS", 20)
    figures = bench.floor_primitives(bench.scenario_data("paper_rover.yaml", 0.05, floor=True), tmp_path, 1)
    assert set(figures) == set(PRIMITIVES)
    assert all(figures[k] > 0 for k in PRIMITIVES if k != "pre-step callback")
    assert figures["CSV row"] > figures["master.observe"]  # the row observes the master, then formats the text
    lines = (tmp_path / "row.csv").read_text().splitlines()
    assert lines[0].startswith("time_s,chassis.x_m") and len(lines) > 1
