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
